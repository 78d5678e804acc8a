"""The Drake system of a KHR-1HV walk: the step planner on the learnt manifolds.

:class:`ManifoldStepPlanner` turns footsteps into desired joint states for the plant's PD
actuators, planning every step on the learnt skill manifolds alone
(:class:`~drake_manifold.humanoid.planning.step_planner.StepPlanner`; no optimiser in the loop). It
plans geodesic swings only when its step planner is told to (``swing_mode="geodesic"``).
Footstep sources are in :mod:`drake_manifold.humanoid.planning.footsteps`, the diagram in
:mod:`drake_manifold.humanoid.systems.diagram`. Why the system works as it does: docs/DESIGN.md §6.

Timing: step ``k`` (``k = 0, 1, ...``) starts at ``t_k = first_step_time + k T`` with
``T = weight_shift_duration + swing_duration + dwell_duration`` (weight shift, swing, then
a dwell holding the step's final pose); before ``t_0`` the initial pose is held
(docs/DESIGN.md §6.1). At each ``t_k`` the planner reads the plant's measured state and
plans step ``k`` to its world-frame target expressed in the measured stance-sole frame,
from the commanded pose (docs/DESIGN.md §6.2). The set-points carry the static-torque
feed-forward of :class:`ServoDroopCompensation` unless ``compensate_droop=False``
(docs/DESIGN.md §6.3); with ``reanchor=True`` each plan starts from the manifold's own pose
of the commanded pose's task value, the difference blended out over the weight shift as
``delta (1 - smoothstep)`` (docs/DESIGN.md §6.4).

The ``footsteps`` input is an abstract value: all the walk's footsteps, a ``tuple`` of
:class:`~drake_manifold.humanoid.planning.footsteps.Footstep` in order (entry ``k`` is taken at
``t_k``; a source may extend the tuple while the walk runs; docs/DESIGN.md §6.5).

With ``reactive=True`` a periodic update (100 Hz by default) compares the measured joint
angles with the plan and computes the measured capture point; past ``deviation_threshold``,
or with the capture point ``capture_margin`` outside the phase's support, the rest of the
phase is re-planned on the learnt manifolds from the measured pose's projection, toward the
same target or a learnt-range foothold near the capture point (not in the swing while the
planned touch-down's double support holds the capture point). Every re-plan is a
:class:`ReplanRecord` (docs/DESIGN.md §6.6).

Frames and units: world x forward, y left, z up (the ground is z = 0); metres, radians,
seconds. Joint vectors of 19 entries are in
:data:`~drake_manifold.humanoid.robot.model.JOINT_NAMES` order unless stated otherwise; the
``desired_state`` output is in the plant's *actuator* order.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable, ModelInstanceIndex
from pydrake.systems.framework import BasicVector, Context, LeafSystem, State
from pydrake.trajectories import PiecewisePolynomial

from drake_manifold.errors import DrakeManifoldError, InputError, as_array
from drake_manifold.humanoid.planning.reactive import (
    capture_foothold,
    capture_point,
    double_support_holds,
    outside_support,
    replan_swing,
    replan_weight_shift,
    support_box,
)
from drake_manifold.humanoid.robot.model import (
    JOINT_NAMES,
    TORSO_BODY,
    actuator_joint_order,
    joint_position_indices,
    joint_velocity_indices,
    other_side,
    set_pose,
    sole_frame,
)

if TYPE_CHECKING:
    from drake_manifold.humanoid.planning.step_planner import StepPlan, StepPlanner

__all__ = [
    "ManifoldStepPlanner",
    "PlannerState",
    "ReplanRecord",
    "ServoDroopCompensation",
    "StepRecord",
    "target_in_sole_frame",
]

_N = len(JOINT_NAMES)

#: Joint deviation from the plan (rad, any joint) that triggers a reactive re-plan: above
#: the tracking error of a walk without pushes (see docs/DESIGN.md §6.6).
DEFAULT_DEVIATION_THRESHOLD_RAD = 0.02
#: Capture-point distance outside the support (m) that triggers a new foothold (negative:
#: inside the support's edges; a walk without pushes keeps it within 3 mm of the stance
#: sole's centre line in the swing). Measured with -0.01 m: no gain on the pushes tried.
DEFAULT_CAPTURE_MARGIN_M = 0.01
#: Longest rest of a swing after a capture-point re-plan (s): land soon, on the new foothold.
DEFAULT_CAPTURE_SWING_S = 0.35
#: A capture-point foothold this close to the current target (m) is not a new target.
CAPTURE_TARGET_TOL_M = 0.005
#: Shortest time between two deviation re-plans (s): the servos need a moment to follow.
REPLAN_COOLDOWN_S = 0.1
#: No reactive re-plan this close to the end of a phase (s).
MIN_REPLAN_REMAINING_S = 0.06


# --------------------------------------------------------------------------------------
# The planner system
# --------------------------------------------------------------------------------------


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
        target_in_stance: ``(2,)`` the same target in the *measured* stance-sole frame
            (m): the goal given to the planner.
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

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict (arrays as lists)."""

        return {k: _to_json(v) for k, v in self.__dict__.items()}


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
            or None (see :class:`ServoDroopCompensation`).
        blend: the re-anchoring blend ``delta (1 - smoothstep)`` over the weight shift (19
            rows, rad), added to the trajectory, or None; ``blend_velocity`` its derivative.
        plan: the current :class:`~drake_manifold.humanoid.planning.step_planner.StepPlan` or None.
        records: one :class:`StepRecord` per boundary handled so far.
        stance: the current step's stance foot, or None.
        step_start: the current step's start time ``t_k`` (s).
        target: ``(2,)`` the current step's target (m, measured stance-sole frame), or None;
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


def target_in_sole_frame(X_WS: RigidTransform, target_world: np.ndarray) -> np.ndarray:
    """A world-frame ground target ``(2,)`` (m) in the sole frame ``X_WS``, ``(2,)`` (m).

    The target is taken at the sole's height (a foothold on the same ground), so a sole
    that sits a little into or above the ground, or is tilted slightly, does not shift it.
    """
    p_W = np.array([target_world[0], target_world[1], X_WS.translation()[2]])
    return (X_WS.inverse() @ p_W)[:2]


def _spline(path: np.ndarray, t0: float, duration: float) -> PiecewisePolynomial:
    """A C² cubic spline through the via points ``path`` ``(n, 19)`` at uniform times over
    ``[t0, t0 + duration]``, at rest at both ends (as the step planner's phases are)."""
    breaks = t0 + duration * np.linspace(0.0, 1.0, len(path))
    zero = np.zeros((path.shape[1], 1))
    return PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
        breaks, path.T.copy(), zero, zero
    )


def _yaw(X: RigidTransform) -> float:
    R = X.rotation().matrix()
    return float(np.arctan2(R[1, 0], R[0, 0]))


class ServoDroopCompensation:
    """Static torque feed-forward through the servos' position set-points.

    A PD servo only produces torque from a tracking error: holding a pose against gravity
    it sags by ``u / K_p`` (about 0.01 rad in the stance hip and ankle rolls of the
    KHR-1HV in single support, which puts the swing foot about 4 mm off). This computes,
    for a commanded pose ``q``, joint torques ``u`` (N m) that hold it in static
    equilibrium, and the set-point offset ``u / K_p`` (rad) that makes the servos deliver
    them without sagging.

    The robot is placed with the stance sole flat at the world origin (gravity -z). Static
    equilibrium: ``0 = tau_g + [0; u] + sum_i J_i^T F_i``, ``tau_g`` the plant's generalised
    gravity forces, ``J_i`` the spatial-velocity Jacobian (world frame) of sole ``i``'s
    frame and ``F_i = [moment; force]`` the ground wrench on it at the sole centre. The six
    floating-base rows fix the wrenches, the 19 joint rows give ``u``:

    - single support (``"single"``, the swing phase): the stance sole's wrench alone;
    - double support (``"double"``, the weight shift): the least-squares wrench pair with
      moments weighted by ``1 / MOMENT_ARM**2``: the weight is split between the soles by
      the lever rule with the centres of pressure at the sole centres (on a CoM path
      between the sole centres exactly so), as a stiff flat contact bears it.

    A servo-level correction from the robot model only: the motion itself still comes
    from the learnt manifolds.
    """

    #: Length (m) that makes moments comparable with forces in the double-support split.
    MOMENT_ARM = 0.05

    def __init__(self, plant: MultibodyPlant, model: ModelInstanceIndex):
        self._plant = plant
        self._model = model
        self._context = plant.CreateDefaultContext()
        self._soles = {side: sole_frame(plant, model, side) for side in ("left", "right")}
        torso = plant.GetBodyByName(TORSO_BODY, model)
        start = torso.floating_velocities_start_in_v()
        self._base_v = np.arange(start, start + 6)
        self._joint_v = joint_velocity_indices(plant, model)
        perm = actuator_joint_order(plant, model)
        kp = np.empty(_N)
        for a, j in zip(plant.GetJointActuatorIndices(model), perm, strict=True):
            kp[j] = plant.get_joint_actuator(a).get_controller_gains().p
        self.kp = kp  # (19,) N m / rad, JOINT_NAMES order
        w = np.array([1.0 / self.MOMENT_ARM**2] * 3 + [1.0] * 3)
        self._inverse_weights = np.concatenate([1.0 / w, 1.0 / w])

    def _jacobian(self, side: str) -> np.ndarray:
        world = self._plant.world_frame()
        return self._plant.CalcJacobianSpatialVelocity(
            self._context, JacobianWrtVariable.kV, self._soles[side], np.zeros(3), world, world
        )

    def torques(self, q: np.ndarray, stance: str, support: str = "single") -> np.ndarray:
        """Static joint torques ``(19,)`` (N m, JOINT_NAMES order) holding pose ``q`` on the
        ``stance`` sole (``support="single"``) or on both soles (``"double"``)."""
        q = as_array(q, "q", (_N,))
        if support not in ("single", "double"):
            raise InputError(f"support must be 'single' or 'double', got {support!r}")
        set_pose(self._plant, self._context, q, stance, model=self._model)
        tau_g = self._plant.CalcGravityGeneralizedForces(self._context)
        if support == "single":
            J = self._jacobian(stance)
            wrench = np.linalg.solve(J[:, self._base_v].T, -tau_g[self._base_v])
        else:
            J = np.vstack([self._jacobian(stance), self._jacobian(other_side(stance))])
            A = J[:, self._base_v].T  # (6, 12)
            AW = A * self._inverse_weights
            wrench = AW.T @ np.linalg.solve(AW @ A.T, -tau_g[self._base_v])
        return -(tau_g[self._joint_v] + J[:, self._joint_v].T @ wrench)

    def offsets(self, q: np.ndarray, stance: str, support: str = "single") -> np.ndarray:
        """Set-point offsets ``u / K_p`` ``(19,)`` (rad, JOINT_NAMES order) for pose ``q``."""
        return self.torques(q, stance, support) / self.kp


class ManifoldStepPlanner(LeafSystem):
    """Plans each step of a walk on the learnt manifolds and outputs the desired joint state.

    .. pydrake_system::

        name: ManifoldStepPlanner
        input_ports:
        - plant_state
        - footsteps
        output_ports:
        - desired_state

    Input ports:
        ``plant_state``: the plant's full state ``[q; v]`` (size ``nq + nv`` of ``plant``).
        ``footsteps`` (abstract): all the walk's footsteps, a ``tuple`` of
        :class:`~drake_manifold.humanoid.planning.footsteps.Footstep`; entry ``k`` is read at ``t_k``.

    Output port:
        ``desired_state``: ``[q_d; v_d]`` (size 38, the plant's actuator order; rad and
        rad/s) for the plant's ``get_desired_state_input_port(model)``. Its only
        prerequisites are time and the planner's abstract state.

    At ``t_k`` (see the module docstring) the planner measures the stance sole, expresses
    footstep ``k``'s world target in it and calls
    ``step_planner.plan_step(q_start, stance, target)`` with ``q_start`` the commanded pose
    (the previous plan's final pose). ``q_d(t) = plan.trajectory(t_k, ...)(t) + offset(t)``,
    ``v_d(t)`` the trajectory's derivative; ``offset`` is the servo droop feed-forward
    (:class:`ServoDroopCompensation`, zero with ``compensate_droop=False``). With
    ``reactive`` it also re-plans within a step (module docstring).

    Args (keyword-only):
        step_planner: the library planner on the learnt manifolds.
        plant: the (finalised) plant being controlled; private contexts of it serve to
            compute the measured sole poses and the feed-forward.
        model: the KHR-1HV model instance in ``plant``.
        q_initial: ``(19,)`` the initial commanded pose (held until ``first_step_time``).
        weight_shift_duration, swing_duration: duration of each phase (s, > 0).
        dwell_duration: time holding each step's final pose after the swing (s, >= 0).
        first_step_time: start of step 0 (s, > 0): the settling time.
        compensate_droop: add the static-torque set-point offsets.
        offset_samples: samples of the offsets per phase.
        reanchor: plan each step after the first from the manifold's own pose of the
            commanded pose's task value (``step_planner.initial_pose``) and blend the
            difference out over the weight shift, for planners whose chained plans drift
            in joint space (see the module docstring). Off: plan from the commanded pose.
        reactive: re-plan within a step from the measured state (module docstring).
        reactive_period: period of the reactive check (s, <= 0.01: >= 100 Hz).
        deviation_threshold: joint deviation from the plan that triggers a re-plan (rad).
        capture_margin: capture-point distance outside the support that triggers a new
            foothold (m; negative: that far inside the support's edges).
        capture_swing_duration: longest rest of a swing after a capture-point re-plan (s).

    The plan, the trajectories, the per-step records (measured sole poses, targets,
    planning time) and the re-plans live in one abstract state (:class:`PlannerState`);
    read them with :meth:`get_state`.
    """

    def __init__(
        self,
        *,
        step_planner: StepPlanner,
        plant: MultibodyPlant,
        model: ModelInstanceIndex,
        q_initial: np.ndarray,
        weight_shift_duration: float = 1.0,
        swing_duration: float = 1.0,
        dwell_duration: float = 0.2,
        first_step_time: float = 0.3,
        compensate_droop: bool = True,
        offset_samples: int = 9,
        reanchor: bool = False,
        reactive: bool = False,
        reactive_period: float = 0.01,
        deviation_threshold: float = DEFAULT_DEVIATION_THRESHOLD_RAD,
        capture_margin: float = DEFAULT_CAPTURE_MARGIN_M,
        capture_swing_duration: float = DEFAULT_CAPTURE_SWING_S,
    ):
        super().__init__()
        self._planner = step_planner
        self._plant = plant
        self._model = model
        self._q_initial = as_array(q_initial, "q_initial", (_N,)).copy()
        durations = {
            "weight_shift_duration": weight_shift_duration,
            "swing_duration": swing_duration,
            "first_step_time": first_step_time,
            "capture_swing_duration": capture_swing_duration,
            "deviation_threshold": deviation_threshold,
        }
        for name, value in durations.items():
            if not (np.isfinite(value) and value > 0):
                raise InputError(f"{name} must be a positive number, got {value}")
        if not (np.isfinite(dwell_duration) and dwell_duration >= 0):
            raise InputError(f"dwell_duration must be >= 0 s, got {dwell_duration}")
        if not (np.isfinite(capture_margin) and -0.025 <= capture_margin <= 0.05):
            raise InputError(f"capture_margin must be in [-0.025, 0.05] m, got {capture_margin}")
        if not (np.isfinite(reactive_period) and 0 < reactive_period <= 0.01):
            raise InputError(
                f"reactive_period must be in (0, 0.01] s (>= 100 Hz), got {reactive_period}"
            )
        if int(offset_samples) < 2:
            raise InputError(f"offset_samples must be >= 2, got {offset_samples}")
        self.weight_shift_duration = float(weight_shift_duration)
        self.swing_duration = float(swing_duration)
        self.dwell_duration = float(dwell_duration)
        self.first_step_time = float(first_step_time)
        self.step_period = self.weight_shift_duration + self.swing_duration + self.dwell_duration
        self.compensate_droop = bool(compensate_droop)
        self.offset_samples = int(offset_samples)
        self.reanchor = bool(reanchor)
        self.reactive = bool(reactive)
        self.reactive_period = float(reactive_period)
        self.deviation_threshold = float(deviation_threshold)
        self.capture_margin = float(capture_margin)
        self.capture_swing_duration = float(capture_swing_duration)

        # Kinematics of the measured state, in a private context of the plant.
        self._plant_context = plant.CreateDefaultContext()
        self._soles = {side: sole_frame(plant, model, side) for side in ("left", "right")}
        self._actuator_perm = actuator_joint_order(plant, model)
        self._joint_q = joint_position_indices(plant, model)
        self._nq = plant.num_positions()
        self._compensation = ServoDroopCompensation(plant, model)
        # The initial pose is double support (the split does not depend on which sole is
        # called the stance).
        offset0 = np.zeros(_N)
        if self.compensate_droop:
            offset0 = self._compensation.offsets(self._q_initial, "left", "double")

        self._state_port = self.DeclareVectorInputPort(
            "plant_state", plant.num_positions() + plant.num_velocities()
        )
        self._footstep_port = self.DeclareAbstractInputPort("footsteps", AbstractValue.Make(()))
        self._state_index = self.DeclareAbstractState(
            AbstractValue.Make(
                PlannerState(step=0, q_hold=self._q_initial.copy(), offset_hold=offset0)
            )
        )
        self.DeclareVectorOutputPort(
            "desired_state",
            2 * _N,
            self._calc_desired_state,
            prerequisites_of_calc={
                self.time_ticket(),
                self.abstract_state_ticket(self._state_index),
            },
        )
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            self.step_period, self.first_step_time, self._on_step_boundary
        )
        if self.reactive:
            # Half a period after the boundaries, so the two never coincide.
            self.DeclarePeriodicUnrestrictedUpdateEvent(
                self.reactive_period,
                self.first_step_time + 0.5 * self.reactive_period,
                self._on_reactive_tick,
            )

    # --- timing -----------------------------------------------------------------------
    def step_start_time(self, k: int) -> float:
        """``t_k``, the start time of step ``k`` (s)."""
        return self.first_step_time + k * self.step_period

    # --- state access -------------------------------------------------------------------
    def get_state(self, context: Context) -> PlannerState:
        """The planner's :class:`PlannerState` in ``context`` (this system's context)."""
        return context.get_abstract_state(int(self._state_index)).get_value()

    @staticmethod
    def planned_joint_state(planner_state: PlannerState, t: float):
        """``(q, v)`` of the commanded motion without the servo offset (the plan, plus the
        re-anchoring blend), each ``(19,)`` in JOINT_NAMES order (rad, rad/s), at time
        ``t`` (s); the held pose outside the trajectory."""
        traj = planner_state.trajectory
        if traj is None or t < traj.start_time() or t > traj.end_time():
            return planner_state.q_hold, np.zeros(_N)
        q, v = traj.value(t).ravel(), planner_state.velocity.value(t).ravel()
        blend = planner_state.blend
        if blend is not None and t <= blend.end_time():
            q = q + blend.value(t).ravel()
            v = v + planner_state.blend_velocity.value(t).ravel()
        return q, v

    @classmethod
    def desired_joint_state(cls, planner_state: PlannerState, t: float):
        """``(q_d, v_d)``: the plan plus the servo offset, each ``(19,)`` in JOINT_NAMES
        order (rad, rad/s), at time ``t`` (s)."""
        q, v = cls.planned_joint_state(planner_state, t)
        offset = planner_state.offset
        if offset is None or t < offset.start_time() or t > offset.end_time():
            return q + planner_state.offset_hold, v
        return q + offset.value(t).ravel(), v

    # --- ports ----------------------------------------------------------------------------
    def _calc_desired_state(self, context: Context, output: BasicVector) -> None:
        q, v = self.desired_joint_state(self.get_state(context), context.get_time())
        perm = self._actuator_perm
        output.SetFromVector(np.concatenate([q[perm], v[perm]]))

    def measured_sole_poses(self, plant_state: np.ndarray) -> dict[str, RigidTransform]:
        """World poses ``X_WS`` of both soles for a plant state ``[q; v]``."""
        self._plant.SetPositions(self._plant_context, np.asarray(plant_state)[: self._nq])
        return {s: f.CalcPoseInWorld(self._plant_context) for s, f in self._soles.items()}

    def weight_shift_task(self, q: np.ndarray, stance: str) -> tuple[np.ndarray, float]:
        """The weight-shift task value of a double-support pose ``q`` (``(19,)``):
        ``(foothold (2,), s)``: the other sole's centre in the ``stance``-sole frame (m) and
        the CoM ground projection's progress ``s = 1 - (c.o)/(o.o)`` from the other sole's
        centre (0) to the stance sole's (1)."""
        ctx = self._plant_context
        set_pose(self._plant, ctx, q, stance, model=self._model)
        X_WS = self._soles[stance].CalcPoseInWorld(ctx)
        o = (X_WS.inverse() @ self._soles[other_side(stance)].CalcPoseInWorld(ctx)).translation()
        c = X_WS.inverse() @ self._plant.CalcCenterOfMassPositionInWorld(ctx, [self._model])
        o, c = o[:2], c[:2]
        return o.copy(), float(1.0 - (c @ o) / (o @ o))

    def _offsets_over_step(self, traj, stance: str, t0: float):
        """Servo offsets sampled over the weight shift (double support) and the swing
        (single support on the stance sole): a first-order hold, and the last value."""
        n = self.offset_samples
        t_ws = t0 + self.weight_shift_duration
        times = np.concatenate(
            [
                np.linspace(t0, t_ws, n),
                np.linspace(t_ws, t_ws + self.swing_duration, n)[1:],
            ]
        )
        values = np.empty((len(times), _N))
        comp = self._compensation
        for i, t in enumerate(times):
            q = traj.value(t).ravel()
            values[i] = comp.offsets(q, stance, "double" if t < t_ws else "single")
        return PiecewisePolynomial.FirstOrderHold(times, values.T.copy()), values[-1]

    def _on_step_boundary(self, context: Context, state: State) -> None:
        current = self.get_state(context)
        k = current.step
        t = context.get_time()
        soles = self.measured_sole_poses(self._state_port.Eval(context))
        sole_positions = {s: X.translation().copy() for s, X in soles.items()}
        port = self._footstep_port
        footsteps = port.Eval(context) if port.HasValue(context) else ()
        # The commanded pose now: the previous plan's last pose (or the initial pose).
        q_start = np.array(current.q_hold, dtype=float)

        if k >= len(footsteps):
            # No step left: keep holding; only record the measured soles.
            record = StepRecord(k, t, None, None, None, None, sole_positions)
            new = PlannerState(
                step=k + 1,
                q_hold=q_start,
                offset_hold=current.offset_hold,
                records=(*current.records, record),
                replans=current.replans,
            )
        else:
            step = footsteps[k]
            X_WS = soles[step.stance]
            target = target_in_sole_frame(X_WS, step.xy)
            replans = current.replans
            if self.reactive:
                # After a reactive foothold the world targets may lie outside the learnt
                # range from where the robot stands: take the nearest foothold inside it.
                clipped = self._clip_to_learnt_range(target, step.stance)
                if np.linalg.norm(clipped - target) > 1e-9:
                    replans = (
                        *replans,
                        ReplanRecord(
                            t, k, "boundary", ("target_out_of_range",), 0.0, None, 0.0,
                            target.copy(), clipped, 0.0, 0.0, 0.0,
                        ),
                    )  # fmt: skip
                    target = clipped
            start = time.perf_counter()
            q_plan, blend, blend_velocity, drift, anchor_time = q_start, None, None, 0.0, 0.0
            if self.reanchor and current.plan is not None:
                foothold, s = self.weight_shift_task(q_start, step.stance)
                q_plan = np.asarray(self._planner.initial_pose(step.stance, foothold, s))
                delta = q_start - q_plan
                drift = float(np.max(np.abs(delta)))
                t_ws = t + self.weight_shift_duration
                zero = np.zeros((_N, 2))
                blend = PiecewisePolynomial.CubicHermite(
                    [t, t_ws], np.column_stack([delta, np.zeros(_N)]), zero
                )
                blend_velocity = blend.derivative(1)
                anchor_time = time.perf_counter() - start
            plan = self._planner.plan_step(q_plan, step.stance, target)
            elapsed = time.perf_counter() - start
            traj = plan.trajectory(t, self.weight_shift_duration, self.swing_duration)
            start = time.perf_counter()
            if self.compensate_droop:
                offset, offset_end = self._offsets_over_step(traj, step.stance, t)
            else:
                offset, offset_end = None, np.zeros(_N)
            compensation = time.perf_counter() - start
            record = StepRecord(
                step=k,
                time_s=t,
                stance=step.stance,
                target_world=step.xy,
                target_in_stance=np.asarray(target, dtype=float),
                stance_sole_pose=np.array([*X_WS.translation(), _yaw(X_WS)]),
                sole_positions=sole_positions,
                planning_time_s=elapsed,
                planner_time_s=float(plan.planner_time_s),
                weight_shift_time_s=float(plan.weight_shift.planner_time_s),
                swing_time_s=float(plan.swing.planner_time_s),
                compensation_time_s=compensation,
                warnings=tuple(str(w) for w in getattr(plan, "warnings", ())),
                reanchor_rad=drift,
                reanchor_time_s=anchor_time,
            )
            new = PlannerState(
                step=k + 1,
                q_hold=np.asarray(plan.final_pose, dtype=float).copy(),
                offset_hold=offset_end,
                trajectory=traj,
                velocity=traj.derivative(1),
                offset=offset,
                blend=blend,
                blend_velocity=blend_velocity,
                plan=plan,
                records=(*current.records, record),
                stance=step.stance,
                step_start=t,
                target=np.asarray(target, dtype=float).copy(),
                planned_target=np.asarray(target, dtype=float).copy(),
                replans=replans,
            )
        state.get_mutable_abstract_state(int(self._state_index)).set_value(new)

    # --- reactive re-planning ----------------------------------------------------------
    def _learnt_box(self, stance: str) -> tuple[np.ndarray, np.ndarray]:
        box = self._planner.footholds_range(stance)
        lower, upper = (box.lower, box.upper) if hasattr(box, "lower") else box
        return np.asarray(lower, dtype=float)[:2], np.asarray(upper, dtype=float)[:2]

    def _clip_to_learnt_range(self, target: np.ndarray, stance: str) -> np.ndarray:
        lower, upper = self._learnt_box(stance)
        return np.clip(np.asarray(target, dtype=float), lower, upper)

    def measured_balance(self, plant_state: np.ndarray, stance: str):
        """The measured CoM state in the ``stance``-sole frame: ``(capture point (2,),
        other sole centre (2,), CoM (3,))`` (m), from a plant state ``[q; v]``."""
        ctx = self._plant_context
        self._plant.SetPositionsAndVelocities(ctx, np.asarray(plant_state))
        models = [self._model]
        com = self._plant.CalcCenterOfMassPositionInWorld(ctx, models)
        v = self._plant.CalcCenterOfMassTranslationalVelocityInWorld(ctx, models)
        X_WS = self._soles[stance].CalcPoseInWorld(ctx)
        X_WO = self._soles[other_side(stance)].CalcPoseInWorld(ctx)
        X_SW = X_WS.inverse()
        com_S = X_SW @ com
        v_S = X_SW.rotation() @ v
        cp = capture_point(com_S, v_S, max(float(com_S[2]), 0.05))
        return cp, (X_SW @ X_WO).translation()[:2], com_S

    def _on_reactive_tick(self, context: Context, state: State) -> None:
        current = self.get_state(context)
        t = context.get_time()
        traj = current.trajectory
        if current.plan is None or traj is None or current.stance is None:
            return
        t_ws = current.step_start + self.weight_shift_duration
        if t < current.step_start or t > traj.end_time() - MIN_REPLAN_REMAINING_S:
            return
        phase = "weight_shift" if t < t_ws else "swing"
        if phase == "weight_shift" and t > t_ws - MIN_REPLAN_REMAINING_S:
            return
        x = self._state_port.Eval(context)
        q_measured = np.asarray(x)[self._joint_q]
        q_planned, _ = self.planned_joint_state(current, t)
        deviation = float(np.max(np.abs(q_measured - q_planned)))
        stance = current.stance
        cp, other, _ = self.measured_balance(x, stance)
        outside = outside_support(cp, support_box(phase, other))
        reasons, target = [], current.target
        # In the swing a capture point the planned touch-down's double support holds needs
        # no new foothold: landing as planned catches it (docs/DESIGN.md §6.6).
        if outside > self.capture_margin and not (
            phase == "swing" and double_support_holds(cp, current.target)
        ):
            candidate = capture_foothold(
                cp,
                current.planned_target,
                self._learnt_box(stance),
                inset=max(-self.capture_margin, 0.0),
            )
            if np.linalg.norm(candidate - current.target) > CAPTURE_TARGET_TOL_M:
                reasons.append("capture_point")
                target = candidate
        last = current.replans[-1].time_s if current.replans else -np.inf
        if deviation > self.deviation_threshold and t - last >= REPLAN_COOLDOWN_S:
            reasons.append("deviation")
        if not reasons:
            return
        try:
            new = self._replan(current, t, phase, q_measured, target, reasons)
        except DrakeManifoldError:
            return  # the manifold cannot carry it from here: keep the current plan
        record = new.replans[-1]
        record = ReplanRecord(
            **{**record.__dict__, "deviation_rad": deviation, "capture_point_m": cp,
               "capture_outside_m": outside}
        )  # fmt: skip
        new = replace(new, replans=(*current.replans, record))
        state.get_mutable_abstract_state(int(self._state_index)).set_value(new)

    def _replan(self, current, t, phase, q_measured, target, reasons) -> PlannerState:
        """The rest of the phase re-planned from the measured pose's projection onto the
        learnt manifold, toward ``target`` (stance-sole frame)."""
        stance = current.stance
        t_ws = current.step_start + self.weight_shift_duration
        start = time.perf_counter()
        if phase == "weight_shift" and np.linalg.norm(target - current.target) > 1e-9:
            # A new foothold: the whole rest of the step, from the projection.
            foothold, s = self.weight_shift_task(q_measured, stance)
            q_projected = np.asarray(
                self._planner.initial_pose(stance, foothold, float(np.clip(s, 0.0, 1.0)))
            )
            plan = self._planner.plan_step(q_projected, stance, target)
            elapsed = time.perf_counter() - start
            remaining = t_ws - t
            traj = plan.trajectory(t, remaining, self.swing_duration)
            q_end, projection = plan.final_pose, float(np.max(np.abs(q_measured - q_projected)))
        elif phase == "weight_shift":
            # The same foothold: the rest of the weight shift onto the planned lift-off.
            plan = current.plan
            shift = replan_weight_shift(self._planner, q_measured, stance, plan.swing.path[0])
            elapsed = time.perf_counter() - start
            remaining = t_ws - t
            traj = _spline(shift.path, t, remaining)
            traj.ConcatenateInTime(_spline(plan.swing.path, t_ws, self.swing_duration))
            q_end, projection = plan.final_pose, shift.projection_rad
        else:
            remaining = current.trajectory.end_time() - t
            if "capture_point" in reasons:
                remaining = min(remaining, self.capture_swing_duration)
            # Via points in proportion to the time left (the planner's spacing), at least 8.
            n_via = max(8, int(np.ceil(self._planner.n_via * remaining / self.swing_duration)))
            swing = replan_swing(self._planner, q_measured, stance, target, n_via=n_via)
            elapsed = time.perf_counter() - start
            traj = _spline(swing.path, t, remaining)
            plan, q_end, projection = current.plan, swing.path[-1], swing.projection_rad
        offset, offset_end = self._reactive_offsets(traj, stance, t, t_ws)
        record = ReplanRecord(
            t, current.step, phase, tuple(reasons), 0.0, None, 0.0,
            np.asarray(current.target, dtype=float).copy(), np.asarray(target, dtype=float),
            projection, elapsed, float(remaining),
        )  # fmt: skip
        return replace(
            current,
            q_hold=np.asarray(q_end, dtype=float).copy(),
            offset_hold=offset_end,
            trajectory=traj,
            velocity=traj.derivative(1),
            offset=offset,
            blend=None,
            blend_velocity=None,
            plan=plan,
            target=np.asarray(target, dtype=float).copy(),
            replans=(*current.replans, record),
        )

    def _reactive_offsets(self, traj, stance: str, t0: float, t_ws: float):
        """Servo offsets over a re-planned trajectory (double support before ``t_ws``)."""
        if not self.compensate_droop:
            return None, np.zeros(_N)
        times = np.linspace(t0, traj.end_time(), 2 * self.offset_samples - 1)
        values = np.array(
            [
                self._compensation.offsets(
                    traj.value(ti).ravel(), stance, "double" if ti < t_ws else "single"
                )
                for ti in times
            ]
        )
        return PiecewisePolynomial.FirstOrderHold(times, values.T.copy()), values[-1]
