"""Step planning for the KHR-1HV on the learnt swing and weight-shift manifolds.

:class:`StepPlanner` plans a step onto a ``stance`` foot from a double-support pose: a
weight-shift phase (the other foot planted, the CoM moving onto the stance foot along the
task line of :func:`~drake_manifold.humanoid.skills.task_space.weight_shift_goals`), then a swing
phase (the other foot on the arc of :func:`~drake_manifold.humanoid.skills.task_space.swing_goals`,
touching down exactly at the target). Each phase is planned on its own learnt ``d = 4``
:class:`~drake_manifold.planning.manifold.SkillManifold` (learnt for the LEFT stance; the right
stance by mirror symmetry), every via point found on the manifold from the nearest demo
poses. The Drake optimiser is never called. The method and its reasons are in
docs/DESIGN.md §5: the via points in docs/DESIGN.md §5.2, how the phases are joined in
docs/DESIGN.md §5.4.

Shapes and units: poses ``(19,)`` or ``(n, 19)`` joint angles (rad,
:data:`~drake_manifold.humanoid.robot.model.JOINT_NAMES` order); footholds ``(3,)``
``(dx, dy, psi)``, the swing sole's centre (m) and yaw (rad) in the stance-sole frame;
task values ``(n, 4)`` in the stance-sole frame (swing ``(px, py, pz, psi)``, weight shift
``(dx, dy, psi, s)``: m, rad, and the dimensionless ``s``); times in seconds. Footholds are
compared by distance with the yaw scaled by
:data:`~drake_manifold.humanoid.skills.task_space.YAW_LENGTH_M` (m per rad).
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from drake_manifold.errors import InputError, UnreachableGoalError, as_array
from drake_manifold.humanoid.planning._phase_model import TASK_TOL, PhaseModel, PlanningError
from drake_manifold.humanoid.planning.phase_chart import phase_chart
from drake_manifold.humanoid.robot.kinematics import (
    KHR1HVKinematics,
    default_kinematics,
    phase_task_from,
)
from drake_manifold.humanoid.robot.model import JOINT_NAMES, mirror_pose
from drake_manifold.humanoid.shipped import (
    load_default_demos,
    load_default_manifolds,
    load_default_sensitivities,
    shipped_phase_charts,
)
from drake_manifold.humanoid.skills.task_space import (
    MAX_CLEARANCE,
    MIN_CLEARANCE,
    REACH_LOWER_LEFT,
    REACH_UPPER_LEFT,
    SWING_APEX,
    YAW_LENGTH_M,
    check_stance,
    foothold_region,
    mirror_task,
    region_for,
    smoothstep,
)
from drake_manifold.planning.geodesic import GeodesicPlanner
from drake_manifold.planning.manifold import OutsideSupportWarning, SkillManifold
from drake_manifold.skills.skill import TaskRegion

if TYPE_CHECKING:
    from pydrake.trajectories import PiecewisePolynomial

__all__ = [
    "PHASE_MODELS",
    "PhasePlan",
    "PlanningError",  # raised by the planner; defined beside the phase models
    "StepPlan",
    "StepPlanner",
    "SWING_MODES",
]

_D = len(JOINT_NAMES)

#: A start pose this far (rad, joint-space norm) from the manifold's own pose at its task
#: value warns, and beyond the maximum is refused: from the full-stance nominal crouch,
#: 0.6 rad off, the weight shift would miss the optimum by about 0.6 deg per joint.
START_OFFSET_WARN_RAD = 0.02
START_OFFSET_MAX_RAD = 0.2
#: Footholds this far outside the learnt region (m; a yaw beyond it counts
#: ``YAW_LENGTH_M`` m per rad) are refused. Measured swing error per joint against the
#: optimiser on the yaw-free demos: 0.005-0.015 deg at 5 mm outside, up to 0.05 deg at
#: 10 mm, 0.13 deg at 15 mm and 1.9 deg at 20 mm (laterally outwards).
MAX_EXTRAPOLATION_M = 0.01

#: How the swing phase is planned (see :class:`StepPlanner`).
SWING_MODES = ("anchors", "geodesic")
#: How :meth:`StepPlanner.default` places each phase's via points.
PHASE_MODELS = ("chart", "anchors")

#: The other sole counts as "down" in a start pose when its height and tilt relative to the
#: stance sole are below these (m, rad).
SOLE_DOWN_HEIGHT_TOL = 2e-3
SOLE_DOWN_TILT_TOL = 2e-2
#: Demo anchors blended per via point, per phase.
N_ANCHORS = {"swing": 2, "weight_shift": 3}


# --------------------------------------------------------------------------------------
# Plans
# --------------------------------------------------------------------------------------


@dataclass
class PhasePlan:
    """One planned phase of a step.

    ``name``: ``"weight_shift"`` or ``"swing"``; ``stance``: ``"left"``/``"right"``;
    ``path`` ``(n, 19)`` joint angles (rad, :data:`~drake_manifold.humanoid.robot.model.JOINT_NAMES`
    order); ``task`` ``(n, 4)`` the phase skill's task values along it (stance-sole frame:
    swing ``(px, py, pz, psi)``, weight shift ``(dx, dy, psi, s)``); ``planner_time_s``
    wall time of this phase;
    ``anchor_distance`` the largest task-space distance from a via point to its nearest demo
    anchor (m, the yaw scaled by ``YAW_LENGTH_M``; for the weight shift the foothold's
    distance to the nearest demo foothold),
    ``None`` in chart mode, which moves no anchors (a goal beyond the learnt region is
    reported by :class:`~drake_manifold.planning.manifold.OutsideSupportWarning`, with its
    distance).
    """

    name: str
    stance: str
    path: np.ndarray
    task: np.ndarray
    planner_time_s: float
    anchor_distance: float | None = None


@dataclass
class StepPlan:
    """A planned step: weight shift onto ``stance``, then the swing of the other foot.

    ``start_foothold``/``target_foothold`` ``(3,)``: the swing sole's foothold
    ``(dx, dy, psi)`` in the stance-sole frame (m, m, rad) before and after the step.
    ``planner_time_s``: wall time of the whole :meth:`StepPlanner.plan_step` call.
    """

    stance: str
    start_foothold: np.ndarray
    target_foothold: np.ndarray
    weight_shift: PhasePlan
    swing: PhasePlan
    planner_time_s: float
    warnings: list[str] = field(default_factory=list)

    @property
    def phases(self) -> tuple[PhasePlan, PhasePlan]:
        return (self.weight_shift, self.swing)

    @property
    def final_pose(self) -> np.ndarray:
        """The pose after touch-down, ``(19,)`` rad: both soles down, the CoM over the stance
        sole (on the weight-shift manifold of the other stance with ``s = 0``)."""
        return self.swing.path[-1].copy()

    @property
    def path(self) -> np.ndarray:
        """Both phases' via points back to back, ``(2n - 1, 19)`` (the shared pose once)."""
        return np.vstack([self.weight_shift.path, self.swing.path[1:]])

    def trajectory(
        self, start_time: float, weight_shift_duration: float, swing_duration: float
    ) -> PiecewisePolynomial:
        """The step as a 19-D joint trajectory (rad, :data:`JOINT_NAMES` order).

        The weight shift runs over ``[start_time, start_time + weight_shift_duration]``, the
        swing right after it. Each phase is a C² cubic spline through its via points at
        uniformly spaced times, with zero velocity at both ends of each phase (so at the
        phase boundaries). The via points are spaced along ``smoothstep`` in the task, so
        the motion starts and stops gently.
        """
        from pydrake.trajectories import PiecewisePolynomial

        for name, value in (
            ("start_time", start_time),
            ("weight_shift_duration", weight_shift_duration),
            ("swing_duration", swing_duration),
        ):
            if not np.isfinite(value):
                raise InputError(f"{name} must be finite, got {value}")
        if weight_shift_duration <= 0 or swing_duration <= 0:
            raise InputError(
                "phase durations must be positive, got "
                f"{weight_shift_duration} and {swing_duration}"
            )
        t0 = float(start_time)
        pieces = []
        for phase, duration in (
            (self.weight_shift, float(weight_shift_duration)),
            (self.swing, float(swing_duration)),
        ):
            n = len(phase.path)
            breaks = t0 + duration * np.linspace(0.0, 1.0, n)
            breaks[-1] = t0 + duration
            zero = np.zeros((_D, 1))
            pieces.append(
                PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
                    breaks, phase.path.T.copy(), zero, zero
                )
            )
            t0 = breaks[-1]
        trajectory = pieces[0]
        trajectory.ConcatenateInTime(pieces[1])
        return trajectory


# --------------------------------------------------------------------------------------
# The planner
# --------------------------------------------------------------------------------------


def _foothold_text(foothold: np.ndarray) -> str:
    """A foothold ``(dx, dy, psi)`` as ``dx 0.0100 m, dy -0.0850 m, yaw 5.0 deg`` for the
    planner's messages (a step beyond the learnt region formats three of them, and
    ``np.array2string`` takes ~50 µs each)."""
    return (
        f"dx {foothold[0]:.4f} m, dy {foothold[1]:.4f} m, yaw {math.degrees(foothold[2]):.1f} deg"
    )


def _outside(foothold: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> float:
    """Distance (m) of ``foothold`` ``(dx, dy, psi)`` outside the box ``[lower, upper]``,
    the yaw's part scaled by ``YAW_LENGTH_M`` (0 inside), as ``TaskRegion.distance``
    computes a box distance."""
    total = 0.0
    for k in range(3):
        gap = max(lower[k] - foothold[k], 0.0) + max(foothold[k] - upper[k], 0.0)
        if k == 2:
            gap *= YAW_LENGTH_M
        total += gap * gap
    return math.sqrt(total)


def _as_foothold(value, name: str) -> np.ndarray:
    """``value`` as a foothold ``(3,)``: a ``(2,)`` one gets ``psi = 0`` (soles parallel)."""
    value = np.asarray(value, dtype=float)
    if value.shape == (2,):
        value = np.append(value, 0.0)
    return as_array(value, name, (3,))


def _check_charts(charts: dict | None) -> dict | None:
    """``charts`` checked: ``None``, or a fitted chart of each phase under its name."""
    if charts is None:
        return None
    if not isinstance(charts, dict) or set(charts) != {"swing", "weight_shift"}:
        raise InputError("charts must map 'swing' and 'weight_shift' to their phase charts")
    for kind, chart in charts.items():
        fitted = hasattr(chart, "chart_") and hasattr(chart, "tangent_chart_")
        if getattr(chart, "kind", None) != kind or not fitted:
            raise InputError(
                f"charts[{kind!r}] must be a fitted PhaseChart of the {kind!r} phase, got "
                f"{type(chart).__name__}"
            )
    return dict(charts)


class StepPlanner:
    """Plans steps of the KHR-1HV on the learnt swing and weight-shift manifolds.

    Args:
        swing, weight_shift: the left-stance phase manifolds (learnt by
            :func:`drake_manifold.humanoid.experiment.protocol.learn`); right-stance steps are
            planned by mirror symmetry. The weight-shift manifold's metadata must hold the
            demo trajectory id of each support pose (``metadata["trajectory"]``).
        n_via: via points per phase (endpoints included, >= 3).
        clearance: apex of the swing sole's arc above the ground (m), in [0.015, 0.05].
        n_anchors: demo anchors blended per via point (>= 1): one number for both phases or
            a mapping ``{"swing": k, "weight_shift": k}`` (default :data:`N_ANCHORS`).
        kinematics: batched kinematics (default: the packaged model's).
        swing_mode: ``"anchors"`` (default): every swing via point transported from the demo
            anchors; ``"geodesic"``: the paper's method, geodesics on the learnt swing
            manifold (:class:`~drake_manifold.planning.geodesic.GeodesicPlanner`) from lift-off to
            the apex pose and from there to touch-down, the three waypoint poses found from
            the anchors. Both are accurate far beyond the bars; the geodesic mode costs about
            3x the planning time (see the humanoid report's ``geodesic_swing`` section).
        charts: ``None`` (default) or ``{"swing": chart, "weight_shift": chart}``, fitted
            :class:`~drake_manifold.humanoid.planning.phase_chart.PhaseChart` s of the phases: the
            via points of each phase are then the chart's poses on the planner's task path
            (docs/DESIGN.md §13.4), joined and projected as the anchored ones are. See
            :meth:`with_charts`.

    No optimiser is used; the method is described in docs/DESIGN.md §5.
    """

    def __init__(
        self,
        swing: SkillManifold,
        weight_shift: SkillManifold,
        n_via: int = 30,
        clearance: float = SWING_APEX,
        n_anchors: int | dict[str, int] | None = None,
        kinematics: KHR1HVKinematics | None = None,
        swing_mode: str = "anchors",
        charts: dict | None = None,
    ):
        if swing_mode not in SWING_MODES:
            raise InputError(f"swing_mode must be one of {SWING_MODES}, got {swing_mode!r}")
        if n_anchors is None:
            n_anchors = dict(N_ANCHORS)
        elif not isinstance(n_anchors, dict):
            n_anchors = {"swing": n_anchors, "weight_shift": n_anchors}
        if set(n_anchors) != {"swing", "weight_shift"}:
            raise InputError(
                f"n_anchors needs the keys 'swing' and 'weight_shift', got {n_anchors}"
            )
        checks = [("n_via", n_via, 3)] + [(f"n_anchors[{k!r}]", v, 1) for k, v in n_anchors.items()]
        for name, value, low in checks:
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
                raise InputError(f"{name} must be an integer >= {low}, got {value!r}")
        clearance = float(clearance)
        if not np.isfinite(clearance) or not MIN_CLEARANCE <= clearance <= MAX_CLEARANCE:
            raise InputError(
                f"clearance must be in [{MIN_CLEARANCE}, {MAX_CLEARANCE}] m, got {clearance}"
            )
        self.n_via = int(n_via)
        self.clearance = clearance
        self.n_anchors = {k: int(v) for k, v in n_anchors.items()}
        self.kinematics = kinematics or default_kinematics()
        self.swing_manifold = swing
        self.weight_shift_manifold = weight_shift
        #: The phase models (left stance) the via points are placed on, by phase name
        #: (``"swing"``, ``"weight_shift"``): the demo anchors, the charts' poses and the
        #: projection (also the reactive re-plans', :mod:`.reactive`).
        self.phases = {
            kind: PhaseModel(
                kind,
                manifold,
                self.kinematics,
                self.n_anchors[kind],
                manifold.metadata.get("trajectory"),
            )
            for kind, manifold in (("swing", swing), ("weight_shift", weight_shift))
        }
        self.swing_mode = swing_mode
        self.charts = _check_charts(charts)
        # The goal paths' profiles along the via points, fixed by n_via and the clearance:
        # the same arithmetic as swing_goals/weight_shift_goals, done once.
        t = np.linspace(0.0, 1.0, self.n_via)
        self._ramp = smoothstep(t)
        self._arc = self.clearance * np.sin(np.pi * t)
        self._arc[0] = self._arc[-1] = 0.0
        self._box = foothold_region(swing.region, "swing")
        # Lift-off -> apex and apex -> touch-down, sharing the apex via point.
        self._apex = (self.n_via - 1) // 2
        self._geodesic_halves = (
            GeodesicPlanner(swing.model, n_via=self._apex + 1),
            GeodesicPlanner(swing.model, n_via=self.n_via - self._apex),
        )

    @classmethod
    def default(cls, phase_model: str = "chart", **kwargs) -> StepPlanner:
        """The planner on the shipped default models (``drake_manifold/data``), no training.

        ``phase_model``: ``"chart"`` (default): each phase's via points from the shipped
        phase charts (:func:`~drake_manifold.humanoid.shipped.shipped_phase_charts`,
        fitted on the shipped demos and sensitivities at their selected shape, about a
        second once per process; docs/DESIGN.md §13.4); ``"anchors"``: transported from the demo
        anchors of the learnt manifolds (§5.2). ``kwargs`` go to the constructor
        (``n_via``, ``clearance``, ``n_anchors``, ``swing_mode``; ``charts`` overrides the
        shipped ones)."""
        if phase_model not in PHASE_MODELS:
            raise InputError(f"phase_model must be one of {PHASE_MODELS}, got {phase_model!r}")
        manifolds = load_default_manifolds()
        if phase_model == "chart" and "charts" not in kwargs:
            kwargs["charts"] = shipped_phase_charts()
        return cls(manifolds["swing"], manifolds["weight_shift"], **kwargs)

    @classmethod
    def with_charts(
        cls, demos: dict | None = None, sensitivities: dict | None = None, **kwargs
    ) -> StepPlanner:
        """The shipped planner (:meth:`default`) in chart mode: each phase's via points
        from a :class:`~drake_manifold.humanoid.planning.phase_chart.PhaseChart` fitted on
        ``demos`` and their ``sensitivities`` (default: the shipped ones, which the
        shipped models were learnt from), with the chart's own selection of its shape and
        axis scales (10-20 minutes a phase at 1440 demos, with a progress bar; the shipped
        charts' choice is recorded in ``phase_chart.shipped_chart_parameters``). ``kwargs``
        go to the constructor."""
        demos = demos or load_default_demos()
        sensitivities = sensitivities or load_default_sensitivities(demos)
        charts = {k: phase_chart(k, demos[k], sensitivities[k]) for k in ("swing", "weight_shift")}
        return cls.default(charts=charts, **kwargs)

    # --- ranges ------------------------------------------------------------------------
    def footholds_range(self, stance: str) -> TaskRegion:
        """The box of target footholds ``(dx, dy, psi)`` (m, m, rad, ``stance``-sole frame)
        that the swing manifold was learnt on (its region of support): valid, accurate
        targets."""
        return region_for(self._box, stance, "foothold")

    def check_foothold(self, foothold: np.ndarray, what: str, notes: list[str]) -> None:
        """Check a foothold ``foothold`` ``(3,)`` ``(dx, dy, psi)`` (m, m, rad) in LEFT-stance
        coordinates (mirror a right-stance one first): an
        :class:`~drake_manifold.errors.UnreachableGoalError` outside the robot's reach
        (``REACH_LOWER_LEFT``/``REACH_UPPER_LEFT``), a :class:`PlanningError` beyond
        :data:`MAX_EXTRAPOLATION_M` outside the learnt region (distances with the yaw scaled
        by ``YAW_LENGTH_M``), and a warning
        (:class:`~drake_manifold.planning.manifold.OutsideSupportWarning`, with the
        distance; its message also appended to ``notes``) outside the learnt region.
        ``what`` names the foothold in the messages (e.g. ``"target"``)."""
        reach = _outside(foothold, REACH_LOWER_LEFT, REACH_UPPER_LEFT)
        if not reach == 0.0:  # also NaN
            lo, hi = REACH_LOWER_LEFT, REACH_UPPER_LEFT
            raise UnreachableGoalError(
                f"{what} foothold ({_foothold_text(foothold)}; left-stance frame, y and yaw "
                f"mirrored for the right stance) is {reach * 1000:.1f} mm out of the robot's "
                f"reach: dx in [{lo[0]}, {hi[0]}] m, dy in [{lo[1]}, {hi[1]}] m, yaw in "
                f"[{math.degrees(lo[2]):.0f}, {math.degrees(hi[2]):.0f}] deg"
            )
        box = self._box
        distance = _outside(foothold, box.lower, box.upper)
        if distance <= min(MAX_EXTRAPOLATION_M, self.swing_manifold.warn_distance):
            return  # inside (or at) the learnt region: no message to format
        outside = (
            f"{what} foothold ({_foothold_text(foothold)}; left-stance frame) lies "
            f"{distance * 1000:.1f} mm outside the learnt footholds "
            f"[{_foothold_text(box.lower)} .. {_foothold_text(box.upper)}] (a yaw counts "
            f"{YAW_LENGTH_M * 1000:.0f} mm per rad)"
        )
        if distance > MAX_EXTRAPOLATION_M:
            raise PlanningError(
                f"{outside}, beyond the {MAX_EXTRAPOLATION_M * 1000:.0f} mm the manifold "
                "extrapolates accurately; learn from demos that cover it"
            )
        if distance > self.swing_manifold.warn_distance:
            message = f"{outside}: the plan extrapolates the manifold"
            notes.append(message)
            warnings.warn(OutsideSupportWarning(message, distance), stacklevel=3)

    def _check_start_on_manifold(self, q0: np.ndarray, own: np.ndarray, notes: list[str]) -> None:
        """Compare the start pose ``q0`` with ``own``, the manifold's own pose at its task
        value: a start far off the manifold makes the whole weight shift inaccurate. In
        chart mode that pose is the weight-shift chart's first via point after its one
        chord step (inside the box within ~1e-10 rad of the projected one, far below the
        warning's 0.02 rad), which the weight shift places anyway, so the check comes after
        the swing is planned; with the anchors, the double-support pose
        (:meth:`initial_pose`), before anything is planned."""
        offset = float(np.linalg.norm(q0 - own))
        if offset > START_OFFSET_MAX_RAD:
            raise PlanningError(
                f"q_start is {offset:.3g} rad from the learnt weight-shift manifold at its own "
                f"task value (more than {START_OFFSET_MAX_RAD} rad): start from a pose on the "
                "manifold, e.g. StepPlanner.initial_pose() or a previous plan's final pose"
            )
        if offset > START_OFFSET_WARN_RAD:
            message = (
                f"q_start is {offset:.3g} rad from the learnt weight-shift manifold at its own "
                "task value; the weight shift fades the offset out"
            )
            notes.append(message)
            warnings.warn(OutsideSupportWarning(message, offset), stacklevel=3)

    # --- poses -------------------------------------------------------------------------
    def initial_pose(self, stance: str, foothold: np.ndarray, s: float = 0.5) -> np.ndarray:
        """A double-support pose ``(19,)`` (rad) on the weight-shift manifold of ``stance``:
        the other sole at ``foothold`` ``(dx, dy, psi)`` (``(3,)``, m, m, rad, or ``(2,)``
        with ``psi = 0``; ``stance``-sole frame), the CoM the fraction ``s`` of the way from
        the other sole's centre to the stance sole's.

        Found on the phase charts (chart mode) or on the learnt manifold from the nearest
        demo poses (no optimiser); start a walk from it, or re-anchor a commanded pose on it.
        """
        stance = check_stance(stance)
        foothold = _as_foothold(foothold, "foothold")
        s = float(as_array(s, "s", ()))
        if not -0.5 <= s <= 1.5:
            raise InputError(f"s must be in [-0.5, 1.5], got {s}")
        left = mirror_task(foothold, "foothold") if stance == "right" else foothold
        self.check_foothold(left, "initial", [])
        q = self._double_support_pose(left, s)
        return mirror_pose(q) if stance == "right" else q

    def _double_support_pose(self, foothold: np.ndarray, s: float) -> np.ndarray:
        """Left-stance weight-shift pose at ``(foothold (3,), s)``.

        The end ``s = 1`` of the weight shift is a pose of the swing manifold (the same
        program, exactly): the swing pose with the sole down at the foothold. The swing
        manifold is learnt from demos that move across the footholds, so its poses there are
        the more accurate; the weight-shift pose at ``s`` is corrected by the difference
        there (its normal part, weight ``s``). The other end, ``s = 0``, is the mirrored
        swing pose of the swapped feet only for parallel soles: the torso's cost is relative
        to the stance sole, so a turned sole changes the optimum. In chart mode every pose
        comes from the phase charts, the same way.
        """
        sw, ws = self.phases["swing"], self.phases["weight_shift"]
        charts = self.charts or {}
        dx, dy, psi = (float(v) for v in foothold)
        end, _, _, _ = sw.place(np.array([[dx, dy, 0.0, psi]]), charts.get("swing"))
        X = np.array([[dx, dy, psi, v] for v in (s, 1.0)])
        T, G, J, _ = ws.place(X, charts.get("weight_shift"))
        w = float(np.clip(s, 0.0, 1.0))
        delta = end[0] - T[1]
        q = T[0] + w * (delta - G[0] @ (J[0] @ delta))
        Q, _ = ws.project(q[None], X[:1], G[:1], TASK_TOL, slice(0, 1))
        return Q[0]

    # --- steps ---------------------------------------------------------------------------
    def _geodesic_swing(self, anchored: np.ndarray, notes: list[str]) -> np.ndarray:
        """Geodesics on the learnt swing manifold through the anchored lift-off, apex and
        touch-down poses of ``anchored`` (``(n_via, 19)``, rad); same shape out."""
        a = self._apex
        first, second = (
            planner.plan(anchored[i], anchored[j], initial_path=anchored[i : j + 1])
            for planner, (i, j) in zip(self._geodesic_halves, ((0, a), (a, self.n_via - 1)))
        )
        for half in (first, second):
            if not half.converged:
                notes.append(
                    f"swing geodesic did not converge in {half.iterations} iterations "
                    f"(manifold residual {half.manifold_residual:.2g})"
                )
        return np.vstack([first.path, second.path[1:]])

    def _swing_goals(self, start: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """:func:`~drake_manifold.humanoid.skills.task_space.swing_goals` of this planner's
        ``n_via`` and clearance from the foothold ``start`` to ``goal`` (``(3,)`` each),
        ``(n_via, 4)`` ``(px, py, pz, psi)``, from the profiles made once."""
        X = np.empty((self.n_via, 4))
        s = self._ramp[:, None]
        moved = (1.0 - s) * start[None, :] + s * goal[None, :]
        X[:, :2] = moved[:, :2]
        X[:, 2] = self._arc
        X[:, 3] = moved[:, 2]
        return X

    def _weight_shift_goals(self, start: np.ndarray, s_start: float) -> np.ndarray:
        """:func:`~drake_manifold.humanoid.skills.task_space.weight_shift_goals` of this
        planner's ``n_via`` at the foothold ``start`` ``(3,)``, ``(n_via, 4)``
        ``(dx, dy, psi, s)``, from the profile made once."""
        X = np.empty((self.n_via, 4))
        X[:, :3] = start[None, :]
        X[:, 3] = s_start + (1.0 - s_start) * self._ramp
        return X

    def plan_step(self, q_start: np.ndarray, stance: str, target: np.ndarray) -> StepPlan:
        """Plan a step onto ``stance``: shift the weight onto it, swing the other foot to
        ``target`` and set it down.

        Args:
            q_start: ``(19,)`` current commanded pose (rad), both soles down, on the
                weight-shift manifold of ``stance`` (any ``s``).
            stance: ``"left"`` or ``"right"``, the foot that carries the weight.
            target: ``(3,)`` the swing sole's foothold ``(dx, dy, psi)`` after the step
                (m, m, rad) in the stance-sole frame; ``(2,)`` means ``psi = 0`` (the
                soles parallel).

        Raises :class:`~drake_manifold.errors.InputError` for bad shapes, NaN or a start pose
        whose soles are not both down, and :class:`~drake_manifold.errors.UnreachableGoalError`
        for a foothold out of reach; warns
        (:class:`~drake_manifold.planning.manifold.OutsideSupportWarning`, with the distance) for
        footholds outside the learnt region.
        """
        t_start = time.perf_counter()
        q_start = as_array(q_start, "q_start", (_D,))
        stance = check_stance(stance)
        target = _as_foothold(target, "target")
        right = stance == "right"
        q0 = mirror_pose(q_start) if right else q_start
        goal = mirror_task(target, "foothold") if right else target
        notes: list[str] = []

        # The start pose: both soles down.
        ws, sw = self.phases["weight_shift"], self.phases["swing"]
        rel = self.kinematics.relative(q0, "left", jacobians=False)
        height = float(rel.p[0, 2])
        tilt = float(np.arctan2(np.hypot(rel.R[0, 0, 2], rel.R[0, 1, 2]), rel.R[0, 2, 2]))
        if abs(height) > SOLE_DOWN_HEIGHT_TOL or tilt > SOLE_DOWN_TILT_TOL:
            raise InputError(
                f"q_start must have both soles on the ground: the {'left' if right else 'right'}"
                f" sole is {height * 1000:.1f} mm above and tilted {np.degrees(tilt):.2f} deg "
                f"relative to the {stance} sole"
            )
        x_ws0 = phase_task_from("weight_shift", rel, False)[0][0]
        start = x_ws0[:3].copy()
        self.check_foothold(start, "start", notes)
        self.check_foothold(goal, "target", notes)
        charts = self.charts or {}
        if not charts:
            self._check_start_on_manifold(q0, self._double_support_pose(start, x_ws0[3]), notes)

        # The swing first: lift-off at the start foothold (the weight fully on the stance
        # foot), along the demos' arc, touch-down exactly at the target.
        t0 = time.perf_counter()
        X_sw = self._swing_goals(start, goal)
        Q_sw, rel_sw, d_sw = sw.path(X_sw, TASK_TOL, chart=charts.get("swing"))
        if self.swing_mode == "geodesic":
            Q_sw = self._geodesic_swing(Q_sw, notes)
            rel_sw = self.kinematics.relative(Q_sw, "left", jacobians=False)
        t1 = time.perf_counter()

        # Then the weight shift from q_start: (dx0, dy0, psi0, s) with s -> 1, the other
        # foot planted, ending exactly at the swing's lift-off pose.
        X_ws = self._weight_shift_goals(start, float(x_ws0[3]))
        placed = ws.place(X_ws, charts.get("weight_shift"))
        if charts:  # the chart's own pose at the start's task value: the first via point
            self._check_start_on_manifold(q0, placed[0][0], notes)
        Q_ws, rel_ws, d_ws = ws.join(placed, X_ws, TASK_TOL, q_first=q0, q_last=Q_sw[0])
        t2 = time.perf_counter()
        f_ws = phase_task_from("weight_shift", rel_ws, False)[0]
        f_sw = phase_task_from("swing", rel_sw, False)[0]

        phases = []
        for name, Q, f, dist, elapsed in (
            ("weight_shift", Q_ws, f_ws, d_ws, t2 - t1),
            ("swing", Q_sw, f_sw, d_sw, t1 - t0),
        ):
            if right:
                Q, f = mirror_pose(Q), mirror_task(f, name)
            anchor = None if dist is None else float(np.max(dist))
            phases.append(PhasePlan(name, stance, Q, f, elapsed, anchor))
        start_out = mirror_task(start, "foothold") if right else start
        return StepPlan(
            stance,
            start_out,
            target.copy(),
            phases[0],
            phases[1],
            time.perf_counter() - t_start,
            notes,
        )
