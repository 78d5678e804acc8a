"""The walk planner's reactive controller: capture-point checks and re-planning within a step.

:class:`ReactiveController` is a plain Python object that the planner system
(:class:`~drake_manifold.humanoid.systems.planner.ManifoldStepPlanner`) delegates to with
``reactive=True``. At each periodic check (100 Hz by default) the system measures the plant
and hands the controller the measured joint angles and capture point; the controller
compares them with the plan in the system's
:class:`~drake_manifold.humanoid.systems.planner_state.PlannerState` and, past
``deviation_threshold`` or with the capture point ``capture_margin`` outside the phase's
support, re-plans the rest of the phase on the learnt manifolds from the measured pose's
projection (:func:`~drake_manifold.humanoid.planning.reactive.replan_swing`,
:func:`~drake_manifold.humanoid.planning.reactive.replan_weight_shift`), toward the same
target or a learnt-range foothold near the capture point. In the swing a capture point
that the planned touch-down's double support holds keeps the foothold and the timing.
Every re-plan is a :class:`~drake_manifold.humanoid.systems.planner_state.ReplanRecord`;
why the rules are as they are: docs/DESIGN.md §6.6.

The controller touches no plant: the measured weight-shift task of a pose and the servo
feed-forward come in as a callable and a compensation object, so it runs on stand-ins.

Frames and units: the measured stance-sole frame (x forward, y left), metres, radians,
seconds; joint vectors ``(19,)`` in :data:`~drake_manifold.humanoid.robot.model.JOINT_NAMES`
order.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace
from typing import TYPE_CHECKING, Protocol

import numpy as np
from pydrake.trajectories import PiecewisePolynomial

from drake_manifold.errors import DrakeManifoldError, InputError
from drake_manifold.humanoid.planning.reactive import (
    as_foothold,
    capture_foothold,
    double_support_holds,
    foothold_distance,
    outside_support,
    replan_swing,
    replan_via_points,
    replan_weight_shift,
    support_box,
)
from drake_manifold.humanoid.robot.model import JOINT_NAMES
from drake_manifold.humanoid.systems.planner_state import PlannerState, ReplanRecord

if TYPE_CHECKING:
    from drake_manifold.humanoid.planning.step_planner import StepPlanner

__all__ = [
    "CAPTURE_TARGET_TOL_M",
    "DEFAULT_CAPTURE_MARGIN_M",
    "DEFAULT_CAPTURE_SWING_S",
    "DEFAULT_DEVIATION_THRESHOLD_RAD",
    "MIN_REPLAN_REMAINING_S",
    "REPLAN_COOLDOWN_S",
    "ReactiveController",
]

_N = len(JOINT_NAMES)

#: Joint deviation from the plan (rad, any joint) that triggers a reactive re-plan: above
#: the tracking error of a walk without pushes, which on the default 0.6 s / 0.45 s phases
#: peaks at 0.030 rad (a knee late in the swing; 20-step walks of seeds 0-4), so a quiet
#: walk re-plans nothing (see docs/DESIGN.md §6.6).
DEFAULT_DEVIATION_THRESHOLD_RAD = 0.05
#: Capture-point distance outside the support (m) that triggers a new foothold (negative:
#: inside the support's edges; a walk without pushes keeps it within 3 mm of the stance
#: sole's centre line in the swing). Measured with -0.01 m: no gain on the pushes tried.
DEFAULT_CAPTURE_MARGIN_M = 0.01
#: Longest rest of a swing after a capture-point re-plan (s): land soon, on the new foothold.
DEFAULT_CAPTURE_SWING_S = 0.35
#: A capture-point foothold this close to the current target (m; the yaw counted as
#: :data:`~drake_manifold.humanoid.skills.task_space.YAW_LENGTH_M` per radian) is not a new
#: target.
CAPTURE_TARGET_TOL_M = 0.005
#: Shortest time between two deviation re-plans (s): the servos need a moment to follow.
REPLAN_COOLDOWN_S = 0.1
#: No reactive re-plan this close to the end of a phase (s).
MIN_REPLAN_REMAINING_S = 0.06


class Compensation(Protocol):
    """What the controller needs of the servo feed-forward
    (:class:`~drake_manifold.humanoid.systems.planner.ServoDroopCompensation`)."""

    def offsets(self, q: np.ndarray, stance: str, support: str = "single") -> np.ndarray: ...


def _spline(path: np.ndarray, t0: float, duration: float) -> PiecewisePolynomial:
    """A C² cubic spline through the via points ``path`` ``(n, 19)`` at uniform times over
    ``[t0, t0 + duration]``, at rest at both ends (as the step planner's phases are)."""
    breaks = t0 + duration * np.linspace(0.0, 1.0, len(path))
    zero = np.zeros((path.shape[1], 1))
    return PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
        breaks, path.T.copy(), zero, zero
    )


class ReactiveController:
    """Re-plans the rest of a phase from the measured state (module docstring).

    Keyword Args:
        step_planner: the library planner on the learnt manifolds (its ``footholds_range``,
            ``initial_pose``, ``plan_step`` and ``n_via``; the re-plans use its phase
            manifolds).
        weight_shift_duration, swing_duration: the system's phase durations (s, > 0).
        weight_shift_task: ``(q, stance) -> (foothold (2,), s)``, the weight-shift task
            value of a double-support pose ``q`` ``(19,)`` (m, stance-sole frame; the CoM's
            progress ``s``): the system's plant kinematics.
        compensation: the servo feed-forward (``offsets(q, stance, support)``, rad), or None
            for none.
        offset_samples: samples of the offsets per phase (>= 2).
        period: period of the check (s, in ``(0, 0.01]``: >= 100 Hz).
        deviation_threshold: joint deviation from the plan that triggers a re-plan (rad, > 0).
        capture_margin: capture-point distance outside the support that triggers a new
            foothold (m, in ``[-0.025, 0.05]``; negative: that far inside the support's edges).
        capture_swing_duration: longest rest of a swing after a capture-point re-plan (s, > 0).
    """

    def __init__(
        self,
        *,
        step_planner: StepPlanner,
        weight_shift_duration: float,
        swing_duration: float,
        weight_shift_task: Callable[[np.ndarray, str], tuple[np.ndarray, float]],
        compensation: Compensation | None = None,
        offset_samples: int = 9,
        period: float = 0.01,
        deviation_threshold: float = DEFAULT_DEVIATION_THRESHOLD_RAD,
        capture_margin: float = DEFAULT_CAPTURE_MARGIN_M,
        capture_swing_duration: float = DEFAULT_CAPTURE_SWING_S,
    ):
        positive = {
            "weight_shift_duration": weight_shift_duration,
            "swing_duration": swing_duration,
            "capture_swing_duration": capture_swing_duration,
            "deviation_threshold": deviation_threshold,
        }
        for name, value in positive.items():
            if not (np.isfinite(value) and value > 0):
                raise InputError(f"{name} must be a positive number, got {value}")
        if not (np.isfinite(capture_margin) and -0.025 <= capture_margin <= 0.05):
            raise InputError(f"capture_margin must be in [-0.025, 0.05] m, got {capture_margin}")
        if not (np.isfinite(period) and 0 < period <= 0.01):
            raise InputError(f"reactive_period must be in (0, 0.01] s (>= 100 Hz), got {period}")
        if int(offset_samples) < 2:
            raise InputError(f"offset_samples must be >= 2, got {offset_samples}")
        self._planner = step_planner
        self._weight_shift_task = weight_shift_task
        self._compensation = compensation
        self.weight_shift_duration = float(weight_shift_duration)
        self.swing_duration = float(swing_duration)
        self.offset_samples = int(offset_samples)
        self.period = float(period)
        self.deviation_threshold = float(deviation_threshold)
        self.capture_margin = float(capture_margin)
        self.capture_swing_duration = float(capture_swing_duration)

    # --- the learnt range ---------------------------------------------------------------
    def learnt_box(self, stance: str) -> tuple[np.ndarray, np.ndarray]:
        """``(lower, upper)`` ``(3,)`` (m, m, rad, ``stance``-sole frame) of the learnt
        footholds ``(dx, dy, psi)``; a planner whose range has positions alone has yaw 0."""
        box = self._planner.footholds_range(stance)
        lower, upper = (box.lower, box.upper) if hasattr(box, "lower") else box
        return as_foothold(lower, "learnt range"), as_foothold(upper, "learnt range")

    def clip_to_learnt_range(self, target: np.ndarray, stance: str) -> np.ndarray:
        """The foothold ``(3,)`` nearest ``target`` (``(3,)`` ``(dx, dy, psi)``, or ``(2,)``:
        yaw 0; m, m, rad) inside :meth:`learnt_box`."""
        lower, upper = self.learnt_box(stance)
        return np.clip(as_foothold(target, "target"), lower, upper)

    def boundary_target(
        self, t: float, step: int, target: np.ndarray, stance: str
    ) -> tuple[np.ndarray, ReplanRecord | None]:
        """Step ``step``'s target ``(3,)`` (m, m, rad, measured stance-sole frame; a ``(2,)``
        one has yaw 0) at its start
        ``t`` (s): after a reactive foothold the world targets may lie outside the learnt
        range from where the robot stands, so the nearest foothold inside it is taken.
        Returns ``(target, record)``, the record None when the target stays."""
        clipped = self.clip_to_learnt_range(target, stance)
        if foothold_distance(clipped, target) <= 1e-9:
            return target, None
        record = ReplanRecord(
            t, step, "boundary", ("target_out_of_range",), 0.0, None, 0.0,
            as_foothold(target, "target"), clipped, 0.0, 0.0, 0.0,
        )  # fmt: skip
        return clipped, record

    # --- the periodic check ---------------------------------------------------------------
    def phase_at(self, current: PlannerState, t: float) -> str | None:
        """The phase to check at time ``t`` (s): ``"weight_shift"`` or ``"swing"``, or None
        when no re-plan may start (holding, before the step, or within
        :data:`MIN_REPLAN_REMAINING_S` of a phase's end)."""
        traj = current.trajectory
        if current.plan is None or traj is None or current.stance is None:
            return None
        t_ws = current.step_start + self.weight_shift_duration
        if t < current.step_start or t > traj.end_time() - MIN_REPLAN_REMAINING_S:
            return None
        phase = "weight_shift" if t < t_ws else "swing"
        if phase == "weight_shift" and t > t_ws - MIN_REPLAN_REMAINING_S:
            return None
        return phase

    def react(
        self,
        current: PlannerState,
        t: float,
        phase: str,
        q_measured: np.ndarray,
        capture_point: np.ndarray,
        other_sole: np.ndarray,
    ) -> PlannerState | None:
        """The state after the check at ``t`` (s) in ``phase`` (:meth:`phase_at`), or None
        when the plan stays.

        Args:
            current: the system's state.
            q_measured: ``(19,)`` the measured joint angles (rad).
            capture_point: ``(2,)`` the measured capture point (m, stance-sole frame).
            other_sole: ``(2,)`` the other sole's measured centre (m, stance-sole frame).

        A capture point ``capture_margin`` outside the phase's support moves the target to
        :func:`~drake_manifold.humanoid.planning.reactive.capture_foothold` (``(3,)``: the
        position toward the capture point, the planned heading; unless in the swing the
        planned touch-down's double support holds it, or the move is within
        :data:`CAPTURE_TARGET_TOL_M`); a deviation above ``deviation_threshold`` at least
        :data:`REPLAN_COOLDOWN_S` after the last re-plan re-plans toward the same target.
        A re-plan the manifold cannot carry keeps the current plan.
        """
        q_planned, _ = current.planned_joint_state(t)
        deviation = float(np.max(np.abs(q_measured - q_planned)))
        stance, cp = current.stance, capture_point
        outside = outside_support(cp, support_box(phase, other_sole))
        reasons, target = [], current.target
        # In the swing a capture point the planned touch-down's double support holds needs
        # no new foothold: landing as planned catches it (docs/DESIGN.md §6.6).
        if outside > self.capture_margin and not (
            phase == "swing" and double_support_holds(cp, current.target)
        ):
            candidate = capture_foothold(
                cp,
                current.planned_target,
                self.learnt_box(stance),
                inset=max(-self.capture_margin, 0.0),
            )
            if foothold_distance(candidate, current.target) > CAPTURE_TARGET_TOL_M:
                reasons.append("capture_point")
                target = candidate
        last = current.replans[-1].time_s if current.replans else -np.inf
        if deviation > self.deviation_threshold and t - last >= REPLAN_COOLDOWN_S:
            reasons.append("deviation")
        if not reasons:
            return None
        try:
            new = self.replan(current, t, phase, q_measured, target, reasons)
        except DrakeManifoldError:
            return None  # the manifold cannot carry it from here: keep the current plan
        record = new.replans[-1]
        record = ReplanRecord(
            **{**record.__dict__, "deviation_rad": deviation, "capture_point_m": cp,
               "capture_outside_m": outside}
        )  # fmt: skip
        return replace(new, replans=(*current.replans, record))

    # --- re-planning ----------------------------------------------------------------------
    def replan(
        self,
        current: PlannerState,
        t: float,
        phase: str,
        q_measured: np.ndarray,
        target: np.ndarray,
        reasons: list[str],
    ) -> PlannerState:
        """The rest of the phase re-planned from the measured pose's projection onto the
        learnt manifold, toward ``target`` ``(3,)`` ``(dx, dy, psi)`` (m, m, rad,
        stance-sole frame), recorded with
        ``reasons`` (the record's measurements left at zero for :meth:`react`).

        In the weight shift a new target re-plans the whole rest of the step; the same
        target re-plans the weight shift onto the planned lift-off. In the swing the rest of
        the swing lands at ``target``, within ``capture_swing_duration`` for a capture-point
        re-plan. Raises :class:`~drake_manifold.errors.DrakeManifoldError` when the manifold
        cannot carry it."""
        stance = current.stance
        t_ws = current.step_start + self.weight_shift_duration
        start = time.perf_counter()
        if phase == "weight_shift" and foothold_distance(target, current.target) > 1e-9:
            # A new foothold: the whole rest of the step, from the projection.
            foothold, s = self._weight_shift_task(q_measured, stance)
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
            n_via = replan_via_points(self._planner.n_via, remaining / self.swing_duration)
            swing = replan_swing(self._planner, q_measured, stance, target, n_via=n_via)
            elapsed = time.perf_counter() - start
            traj = _spline(swing.path, t, remaining)
            plan, q_end, projection = current.plan, swing.path[-1], swing.projection_rad
        offset, offset_end = self.offsets(traj, stance, t, t_ws)
        record = ReplanRecord(
            t, current.step, phase, tuple(reasons), 0.0, None, 0.0,
            as_foothold(current.target, "target"), as_foothold(target, "target"),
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

    def offsets(
        self, traj: PiecewisePolynomial, stance: str, t0: float, t_ws: float
    ) -> tuple[PiecewisePolynomial | None, np.ndarray]:
        """Servo offsets over a re-planned trajectory from ``t0`` to its end (double support
        before ``t_ws``, s): a first-order hold (19 rows, rad) and its last value ``(19,)``;
        ``(None, zeros)`` without compensation."""
        if self._compensation is None:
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
