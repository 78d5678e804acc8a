"""The walk planner's abstract state and its records, shared by the planner system
(:mod:`~drake_manifold.humanoid.systems.planner`) and its reactive controller
(:mod:`~drake_manifold.humanoid.systems.reactive_control`).

- :class:`PlannerState`: the plan, its trajectories and every record so far; replaced, never
  mutated, at each step boundary and re-plan.
- :class:`StepRecord`: what the planner measured and planned at the start of one step.
- :class:`ReplanRecord`: one reactive re-plan within a step.

Frames and units: world x forward, y left, z up; metres, radians, seconds. Joint vectors of
19 entries are in :data:`~drake_manifold.humanoid.robot.model.JOINT_NAMES` order.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from drake_manifold.humanoid.robot.model import JOINT_NAMES

if TYPE_CHECKING:
    from pydrake.trajectories import PiecewisePolynomial

    from drake_manifold.humanoid.planning.step_planner import StepPlan

__all__ = ["PlannerState", "ReplanRecord", "StepRecord"]

_N = len(JOINT_NAMES)


def _to_json(v):
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, dict):
        return {k: _to_json(x) for k, x in v.items()}
    if isinstance(v, tuple):
        return [_to_json(x) for x in v]
    if isinstance(v, np.floating | np.integer):
        return v.item()
    return v


@dataclass(frozen=True)
class StepRecord:
    """What the planner measured and planned at the start of one step (world frame unless
    stated). A boundary with no footstep left records only the measured soles (the other
    fields are None / NaN).

    Attributes:
        step: step index ``k``.
        time_s: the step's start time ``t_k`` (s).
        stance: stance foot of the step.
        target_world: ``(2,)`` target of the swing sole's centre (m).
        target_in_stance: ``(3,)`` the same target and heading in the *measured*
            stance-sole frame, the foothold ``(dx, dy, psi)`` (m, m, rad): the goal given to
            the planner.
        stance_sole_pose: ``(x, y, z, yaw)`` of the measured stance sole (m, rad).
        sole_positions: ``{"left": (3,), "right": (3,)}`` measured sole-centre positions
            (m) at ``t_k``: for ``k >= 1`` the previous step's touchdown (after the dwell).
        planning_time_s: wall time of the step's planning (s): ``StepPlanner.plan_step``
            plus the re-anchoring ``StepPlanner.initial_pose`` (``reanchor_time_s``).
        planner_time_s: the planner's own reported time (``StepPlan.planner_time_s``, s).
        weight_shift_time_s, swing_time_s: the planner's time per phase (s).
        compensation_time_s: wall time of the servo droop feed-forward (s).
        warnings: the planner's warnings for this step (``StepPlan.warnings``, e.g. a
            target outside the learnt region).
        reanchor_rad: ``max |q_start - q_anchor|`` (rad), the drift of the commanded pose
            from the manifold's pose of the same task value, blended out over the weight
            shift (0 without re-anchoring).
        reanchor_time_s: wall time of the re-anchoring (s), part of ``planning_time_s``.
        target_heading_rad: the footstep's world heading of the swing sole (rad), None
            where no footstep was left (so that the record stays strict JSON).
    """

    step: int
    time_s: float
    stance: str | None
    target_world: np.ndarray | None
    target_in_stance: np.ndarray | None
    stance_sole_pose: np.ndarray | None
    sole_positions: dict[str, np.ndarray]
    planning_time_s: float = float("nan")
    planner_time_s: float = float("nan")
    weight_shift_time_s: float = float("nan")
    swing_time_s: float = float("nan")
    compensation_time_s: float = float("nan")
    warnings: tuple[str, ...] = ()
    reanchor_rad: float = 0.0
    reanchor_time_s: float = 0.0
    target_heading_rad: float | None = None

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict (arrays as lists)."""

        return {k: _to_json(v) for k, v in self.__dict__.items()}


@dataclass(frozen=True)
class ReplanRecord:
    """One reactive re-plan within a step (stance-sole frame unless stated).

    Attributes:
        time_s: when (s).
        step: the step index ``k``.
        phase: ``"weight_shift"`` or ``"swing"``, or ``"boundary"`` (a target moved into
            the learnt range at the start of a step).
        reasons: why: ``"deviation"`` (measured joints off the plan), ``"capture_point"``
            (the capture point outside the support), ``"target_out_of_range"``.
        deviation_rad: ``max |q_measured - q_planned|`` over the joints (rad).
        capture_point_m: ``(2,)`` the measured capture point (m), or None.
        capture_outside_m: its distance outside the support (m).
        target_before_m, target_after_m: ``(2,)`` the step's target before and after (m).
        projection_rad: ``max |q_measured - q_projected|`` (rad), the measured pose's
            distance from its projection onto the learnt manifold.
        planning_time_s: wall time of the re-plan (s), projection included, servo
            feed-forward excluded.
        remaining_s: the re-planned rest of the phase (s).
    """

    time_s: float
    step: int
    phase: str
    reasons: tuple[str, ...]
    deviation_rad: float
    capture_point_m: np.ndarray | None
    capture_outside_m: float
    target_before_m: np.ndarray
    target_after_m: np.ndarray
    projection_rad: float
    planning_time_s: float
    remaining_s: float

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict (arrays as lists)."""
        return {k: _to_json(v) for k, v in self.__dict__.items()}


@dataclass(frozen=True)
class PlannerState:
    """The planner's abstract state (replaced, never mutated, at each step boundary and
    re-plan; ``copy.deepcopy`` returns the object itself, so its arrays and trajectories must
    not be changed in place).

    Attributes:
        step: index of the next step to plan (= number of boundaries handled).
        q_hold: ``(19,)`` planned pose held outside the trajectory's time span (rad).
        offset_hold: ``(19,)`` servo set-point offset added to ``q_hold`` (rad).
        trajectory: the current step's planned joint trajectory (19 rows, JOINT_NAMES
            order, rad), or None while holding.
        velocity: its time derivative (rad/s), or None.
        offset: servo set-point offsets over the step (19 rows, rad; first-order hold),
            or None (see :class:`~drake_manifold.humanoid.systems.planner.ServoDroopCompensation`).
        blend: the re-anchoring blend ``delta (1 - smoothstep)`` over the weight shift (19
            rows, rad), added to the trajectory, or None; ``blend_velocity`` its derivative.
        plan: the current :class:`~drake_manifold.humanoid.planning.step_planner.StepPlan`
            or None.
        records: one :class:`StepRecord` per boundary handled so far.
        stance: the current step's stance foot, or None.
        step_start: the current step's start time ``t_k`` (s).
        target: ``(3,)`` the current step's foothold ``(dx, dy, psi)`` (m, m, rad; measured
            stance-sole frame), or None;
            ``planned_target`` the one planned at ``t_k`` (before any reactive change).
        replans: every reactive re-plan so far (:class:`ReplanRecord`).
    """

    step: int
    q_hold: np.ndarray
    offset_hold: np.ndarray
    trajectory: PiecewisePolynomial | None = None
    velocity: PiecewisePolynomial | None = None
    offset: PiecewisePolynomial | None = None
    blend: PiecewisePolynomial | None = None
    blend_velocity: PiecewisePolynomial | None = None
    plan: StepPlan | None = None
    records: tuple[StepRecord, ...] = field(default_factory=tuple)
    stance: str | None = None
    step_start: float = float("nan")
    target: np.ndarray | None = None
    planned_target: np.ndarray | None = None
    replans: tuple[ReplanRecord, ...] = field(default_factory=tuple)

    def __deepcopy__(self, memo: dict) -> PlannerState:
        # Never mutated, only replaced, so a copy may share it. Drake copies the abstract
        # state for every unrestricted update, i.e. at each 100 Hz reactive check; a deep
        # copy of the plans and trajectories cost more than the check itself
        # (docs/DESIGN.md §6.6).
        return self

    def planned_joint_state(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``(q, v)`` of the commanded motion without the servo offset (the plan, plus the
        re-anchoring blend), each ``(19,)`` in JOINT_NAMES order (rad, rad/s), at time
        ``t`` (s); the held pose outside the trajectory."""
        traj = self.trajectory
        if traj is None or t < traj.start_time() or t > traj.end_time():
            return self.q_hold, np.zeros(_N)
        q, v = traj.value(t).ravel(), self.velocity.value(t).ravel()
        blend = self.blend
        if blend is not None and t <= blend.end_time():
            q = q + blend.value(t).ravel()
            v = v + self.blend_velocity.value(t).ravel()
        return q, v

    def desired_joint_state(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``(q_d, v_d)``: the plan plus the servo offset, each ``(19,)`` in JOINT_NAMES
        order (rad, rad/s), at time ``t`` (s)."""
        q, v = self.planned_joint_state(t)
        offset = self.offset
        if offset is None or t < offset.start_time() or t > offset.end_time():
            return q + self.offset_hold, v
        return q + offset.value(t).ravel(), v
