"""Step planning for the KHR-1HV on the learnt swing and weight-shift manifolds.

:class:`StepPlanner` plans a step onto a ``stance`` foot from a double-support pose: a
weight-shift phase (the other foot planted, the CoM moving onto the stance foot along the
task line of :func:`~drake_manifold.humanoid.skills.task_space.weight_shift_goals`), then a swing
phase (the other foot on the arc of :func:`~drake_manifold.humanoid.skills.task_space.swing_goals`,
touching down exactly at the target). Each phase is planned on its own learnt ``d = 3``
:class:`~drake_manifold.planning.manifold.SkillManifold` (learnt for the LEFT stance; the right
stance by mirror symmetry), every via point found on the manifold from the nearest demo
poses. The Drake optimiser is never called. The method and its reasons are in
docs/DESIGN.md §5: the via points in docs/DESIGN.md §5.2, how the phases are joined in
docs/DESIGN.md §5.4.

Shapes and units: poses ``(19,)`` or ``(n, 19)`` joint angles (rad,
:data:`~drake_manifold.humanoid.robot.model.JOINT_NAMES` order); footholds ``(2,)``, the swing
sole's centre in the stance-sole frame (m); task values ``(n, 3)`` in the stance-sole frame
(m, and the dimensionless ``s`` for the weight shift); times in seconds.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.spatial import cKDTree

from drake_manifold.errors import InputError, UnreachableGoalError, as_array
from drake_manifold.humanoid.planning.phase_chart import phase_chart
from drake_manifold.humanoid.robot.kinematics import (
    KHR1HVKinematics,
    default_kinematics,
    weight_shift_task_from,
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
    check_stance,
    mirror_task,
    smoothstep,
    swing_goals,
    weight_shift_goals,
)
from drake_manifold.planning.geodesic import GeodesicPlanner
from drake_manifold.planning.manifold import OutsideSupportWarning, SkillManifold
from drake_manifold.skills.skill import TaskRegion

if TYPE_CHECKING:
    from pydrake.trajectories import PiecewisePolynomial

__all__ = [
    "PhasePlan",
    "PlanningError",
    "StepPlan",
    "StepPlanner",
]

_D = len(JOINT_NAMES)

#: A start pose this far (rad, joint-space norm) from the manifold's own pose at its task
#: value warns, and beyond the maximum is refused: from the full-stance nominal crouch,
#: 0.6 rad off, the weight shift would miss the optimum by about 0.6 deg per joint.
START_OFFSET_WARN_RAD = 0.02
START_OFFSET_MAX_RAD = 0.2
#: Footholds this far outside the learnt region (m) are refused. Measured swing error per
#: joint against the optimiser: 0.005-0.015 deg at 5 mm outside, up to 0.05 deg at 10 mm,
#: 0.13 deg at 15 mm and 1.9 deg at 20 mm (laterally outwards).
MAX_EXTRAPOLATION_M = 0.01

#: How the swing phase is planned (see :class:`StepPlanner`).
SWING_MODES = ("anchors", "geodesic")
#: How :meth:`StepPlanner.default` places each phase's via points.
PHASE_MODELS = ("chart", "anchors")

#: Task-space scale used to find the nearest demo pose of a task value: metres for the
#: foothold/swing-sole coordinates and this many metres per unit of ``s``.
S_METRES = 0.05
#: The other sole counts as "down" in a start pose when its height and tilt relative to the
#: stance sole are below these (m, rad).
SOLE_DOWN_HEIGHT_TOL = 2e-3
SOLE_DOWN_TILT_TOL = 2e-2
#: Task-space tolerance of every planned via point (m, and units of ``s``).
TASK_TOL = 1e-9
#: Largest task error (m, or units of ``s``) accepted when the projection stalls short of
#: :data:`TASK_TOL`; beyond it the plan is refused (:class:`PlanningError`).
ACCEPT_TOL = 1e-7
#: Demo anchors blended per via point, per phase.
N_ANCHORS = {"swing": 2, "weight_shift": 3}


class PlanningError(InputError):
    """The learnt manifold could not carry a plan (a query far outside the demos)."""


# --------------------------------------------------------------------------------------
# Plans
# --------------------------------------------------------------------------------------


@dataclass
class PhasePlan:
    """One planned phase of a step.

    ``name``: ``"weight_shift"`` or ``"swing"``; ``stance``: ``"left"``/``"right"``;
    ``path`` ``(n, 19)`` joint angles (rad, :data:`~drake_manifold.humanoid.robot.model.JOINT_NAMES`
    order); ``task`` ``(n, 3)`` the phase skill's task values along it (stance-sole frame:
    metres, and ``s`` for the weight shift); ``planner_time_s`` wall time of this phase;
    ``anchor_distance`` the largest task-space distance from a via point to its nearest demo
    anchor (m; for the weight shift the foothold's distance to the nearest demo foothold),
    ``None`` in chart mode, which moves no anchors (a goal beyond the learnt region is
    reported by :class:`~drake_manifold.planning.manifold.OutsideSupportWarning`, with its distance).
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

    ``start_foothold``/``target_foothold`` ``(2,)``: the swing-sole centre in the stance-sole
    frame (m) before and after the step. ``planner_time_s``: wall time of the whole
    :meth:`StepPlanner.plan_step` call.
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


def _shepard_weights(dist: np.ndarray) -> np.ndarray:
    """Weights ``(..., K)`` of the ``K`` nearest of ``K + 1`` neighbours at distances ``dist``
    ``(..., K + 1)`` (sorted): ``∝ 1/d_j − 1/d_{K+1}``, normalised. They vanish as a neighbour
    becomes as far as the (K+1)-th, so they vary continuously with the query; a neighbour
    at distance 0 takes all the weight."""
    d = np.maximum(dist, 1e-15)
    w = (d[..., -1:] - d[..., :-1]) / (d[..., :-1] * d[..., -1:])
    total = w.sum(axis=-1, keepdims=True)
    flat = total[..., 0] <= 0.0  # all K + 1 equidistant: equal weights
    w[flat] = 1.0
    return w / w.sum(axis=-1, keepdims=True)


class _PhaseModel:
    """What the planner precomputes for one phase manifold (left stance): the demo poses
    ``q`` ``(N, 19)``, their task values ``x`` ``(N, 3)`` and the tangent map
    ``G = H (J H)⁻¹`` ``(N, 19, 3)`` (joint change per unit task change along the learnt
    manifold) at each of them; for the weight shift also one cubic spline in ``s`` per demo
    trajectory (a fixed foothold) of ``q`` and ``G``."""

    def __init__(
        self,
        kind: str,
        manifold: SkillManifold,
        kinematics: KHR1HVKinematics,
        n_anchors: int,
        trajectory: np.ndarray | None,
    ):
        self.kind = kind
        self.manifold = manifold
        self.field = manifold.model
        self.kinematics = kinematics
        self.n_anchors = n_anchors
        self.q = np.asarray(manifold.support_q, dtype=float)
        self.x = np.asarray(manifold.support_x, dtype=float)
        if self.q.shape[1] != _D or self.x.shape[1] != 3:
            raise InputError(
                f"{kind} manifold: expected 19-D poses and 3-D task values, got "
                f"{self.q.shape[1]} and {self.x.shape[1]}"
            )
        self.G = self.tangent_map(self.q)
        if kind == "swing":
            self.tree = cKDTree(self.x)
            return
        # Weight shift: the demo trajectories, each at one foothold, s from 0 to 1.
        if trajectory is None:
            raise InputError("the weight-shift manifold needs the demos' trajectory ids")
        trajectory = np.asarray(trajectory, dtype=int)
        footholds, self.splines = [], []
        for t in np.unique(trajectory):
            idx = np.flatnonzero(trajectory == t)
            idx = idx[np.argsort(self.x[idx, 2])]
            if len(idx) < 4:
                continue
            footholds.append(self.x[idx, :2].mean(axis=0))
            values = np.concatenate([self.q[idx], self.G[idx].reshape(len(idx), -1)], axis=1)
            self.splines.append(CubicSpline(self.x[idx, 2], values, bc_type="natural"))
        if len(footholds) <= n_anchors:
            raise InputError(
                f"the weight-shift manifold has {len(footholds)} demo trajectories; "
                f"n_anchors={n_anchors} needs at least {n_anchors + 1}"
            )
        self.footholds = np.array(footholds)

    # --- kinematics on the learnt manifold ---------------------------------------------
    def task_and_jacobian(self, Q: np.ndarray):
        return self.kinematics.task(self.kind, Q, "left", jacobian=True)

    def task(self, Q: np.ndarray) -> np.ndarray:
        return self.kinematics.task(self.kind, Q, "left", jacobian=False)[0]

    def tangent_map(self, Q: np.ndarray, J: np.ndarray | None = None) -> np.ndarray:
        """``G = H (J H)⁻¹`` ``(N, 19, 3)`` at poses ``Q`` ``(N, 19)``."""
        if J is None:
            _, J = self.task_and_jacobian(Q)
        H = self.field.tangent_basis(Q)
        return H @ np.linalg.inv(J @ H)

    # --- anchors -------------------------------------------------------------------------
    def anchors(self, X: np.ndarray):
        """Demo anchors of task values ``X`` ``(n, 3)``: poses ``(n, K, 19)``, their task
        values ``(n, K, 3)``, tangent maps ``(n, K, 19, 3)``, weights ``(n, K)`` and the
        distance (task units) to the nearest anchor ``(n,)``."""
        K = self.n_anchors
        n = len(X)
        if self.kind == "swing":
            dist, idx = self.tree.query(X, k=K + 1)
            idx = idx[:, :K]
            return self.q[idx], self.x[idx], self.G[idx], _shepard_weights(dist), dist[:, 0]
        # Weight shift: the K trajectories of the nearest footholds, all at each via
        # point's s (the footholds of one phase are all the same).
        foot = X[:, :2].mean(axis=0)
        dist = np.linalg.norm(self.footholds - foot, axis=1)
        order = np.argsort(dist)[: K + 1]
        weights = np.broadcast_to(_shepard_weights(dist[order]), (n, K))
        s = X[:, 2]
        values = np.stack([self.splines[j](s) for j in order[:K]], axis=1)  # (n, K, 76)
        A = values[..., :_D]
        GA = values[..., _D:].reshape(n, K, _D, 3)
        XA = np.empty((n, K, 3))
        XA[..., :2] = self.footholds[order[:K]]
        XA[..., 2] = s[:, None]
        return A, XA, GA, weights, np.full(n, dist[order[0]])

    def transport(self, X: np.ndarray):
        """Poses on the learnt manifold for task values ``X`` ``(n, 3)``, moved along the
        manifold from the demo anchors and blended. Returns ``Q`` ``(n, 19)``, the tangent
        maps ``G`` ``(n, 19, 3)`` and Jacobians ``J`` ``(n, 3, 19)`` near ``Q``, and the
        distance to the nearest anchor ``(n,)``.

        Each anchor ``a`` (task value ``x_a``, tangent map ``G_a``) is moved to ``x`` with
        one Heun step of ``dq/dλ = G(q) (x − x_a)`` (trapezoidal: ``G`` at ``a`` and at the
        Euler point ``q₁ = a + G_a Δx``), then corrected onto ``f(q) = x`` with the
        linearisation at ``q₁``: one batched kinematics and tangent evaluation for all
        anchors.
        """
        n = len(X)
        A, XA, GA, W, dist = self.anchors(X)
        K = A.shape[1]
        A, XA, GA = A.reshape(n * K, _D), XA.reshape(n * K, 3), GA.reshape(n * K, _D, 3)
        Xr = np.repeat(X, K, axis=0)
        dx = (Xr - XA)[:, :, None]
        q1 = A + (GA @ dx)[:, :, 0]
        f1, J1 = self.task_and_jacobian(q1)
        G1 = self.tangent_map(q1, J1)
        q2 = A + 0.5 * ((GA + G1) @ dx)[:, :, 0]
        r = Xr - f1 - (J1 @ (q2 - q1)[:, :, None])[:, :, 0]
        q3 = q2 + (G1 @ r[:, :, None])[:, :, 0]
        Wf = W.reshape(n, K, 1)
        Q = np.sum(Wf * q3.reshape(n, K, _D), axis=1)
        G = np.sum(Wf[..., None] * G1.reshape(n, K, _D, 3), axis=1)
        J = np.sum(Wf[..., None] * J1.reshape(n, K, 3, _D), axis=1)
        return Q, G, J, dist

    def place(self, X: np.ndarray, chart=None):
        """Poses for task values ``X`` ``(n, 3)``: :meth:`transport` from the demo anchors,
        or with ``chart`` :meth:`from_chart`; same returns, but no anchor distance
        (``None``) from the chart."""
        if chart is None:
            return self.transport(X)
        return (*self.from_chart(chart, X), None)

    def from_chart(self, chart, X: np.ndarray):
        """Poses for task values ``X`` ``(n, 3)`` from a sensitivity chart of this phase:
        ``Q`` ``(n, 19)``, the chart's tangent maps ``G`` ``(n, 19, 3)`` and the task
        Jacobians ``J`` ``(n, 3, 19)`` at ``Q``, as :meth:`transport` returns them. The poses
        are the chart's after one chord step
        (:meth:`~drake_manifold.humanoid.planning.phase_chart.PhaseChart.first_step`), checked by
        :meth:`project` (which moves them on or refuses them beyond :data:`ACCEPT_TOL`)."""
        return chart.first_step(X)

    def project(
        self,
        Q: np.ndarray,
        X: np.ndarray,
        G: np.ndarray,
        tol: float,
        free: slice,
    ):
        """Move the poses ``Q[free]`` along the manifold onto their task values ``X[free]``:
        chord steps ``q ← q + G (x − f(q))`` with the tangent maps ``G`` ``(n, 19, 3)`` of
        the transport (the poses are already within ~1e-6 of their task values), then full
        Newton steps with fresh tangent maps if the chord steps stall. Returns the poses and
        their relative kinematics (no Jacobians)."""
        Q = Q.copy()
        rel = self.kinematics.relative(Q, "left", jacobians=False)
        previous = np.inf
        for _ in range(6):
            err = X[free] - self._task_from(rel, False)[0][free]
            norm = float(np.max(np.abs(err), initial=0.0))
            if norm <= tol:
                break
            if norm > 0.1 * previous:
                _, J = self.task_and_jacobian(Q[free])
                G = G.copy()
                G[free] = self.tangent_map(Q[free], J)
            previous = norm
            Q[free] += (G[free] @ err[:, :, None])[:, :, 0]
            rel = self.kinematics.relative(Q, "left", jacobians=False)
        else:
            err = X[free] - self._task_from(rel, False)[0][free]
            norm = float(np.max(np.abs(err), initial=0.0))
        if not norm <= ACCEPT_TOL:
            raise PlanningError(
                f"{self.kind}: the via points could not be placed on the learnt manifold (task "
                f"error {norm:.3g} after projection); the query is too far from the demos"
            )
        return Q, rel

    def _task_from(self, rel, jacobian: bool):
        if self.kind == "swing":
            return rel.p, rel.Jp
        return weight_shift_task_from(rel, jacobian)

    def path(
        self,
        X: np.ndarray,
        tol: float,
        q_first: np.ndarray | None = None,
        q_last: np.ndarray | None = None,
        chart=None,
    ):
        """Via points on the manifold for the task path ``X`` ``(n, 3)``: transported from
        the demo anchors, or, with ``chart`` (a fitted
        :class:`~drake_manifold.humanoid.planning.phase_chart.PhaseChart` of this phase), the
        chart's poses (:meth:`from_chart`); then :meth:`join`, which returns the via points
        ``(n, 19)``, the relative kinematics at them and the distance to the nearest demo
        anchor of each via point ``(n,)`` (``None`` with ``chart``)."""
        return self.join(self.place(X, chart), X, tol, q_first, q_last)

    def join(
        self,
        placed: tuple,
        X: np.ndarray,
        tol: float,
        q_first: np.ndarray | None = None,
        q_last: np.ndarray | None = None,
    ):
        """The via points of :meth:`path` from the poses ``placed`` (:meth:`place`'s returns)
        for the task path ``X`` ``(n, 3)``.

        With ``q_first``/``q_last`` the path starts/ends exactly there: the difference
        between the given pose and the manifold's own pose of ``X[0]``/``X[-1]`` is faded
        out along the path (only its part normal to the manifold, so the task values
        stay), and the fixed ends are not moved by the projection."""
        Q, G, J, dist = placed
        Q = Q.copy()
        n = len(X)
        ramp = smoothstep(np.linspace(0.0, 1.0, n))
        start, stop = 0, n
        for q_end, weight, index in ((q_first, 1.0 - ramp, 0), (q_last, ramp, n - 1)):
            if q_end is None:
                continue
            delta = q_end - Q[index]
            normal = delta[None, :] - (G @ (J @ delta)[:, :, None])[:, :, 0]  # (n, 19)
            Q += weight[:, None] * normal
            Q[index] = q_end
        if q_first is not None:
            start = 1
        if q_last is not None:
            stop = n - 1
        Q, rel = self.project(Q, X, G, tol, slice(start, stop))
        return Q, rel, dist


def _metres(values: np.ndarray) -> str:
    """``values`` as ``[a, b]`` to 0.1 mm, for the planner's messages: a step beyond the
    learnt region formats three of them, and ``np.array2string`` takes ~50 µs each."""
    return "[" + ", ".join(f"{v:.4f}" for v in values) + "]"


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
        self._phases = {
            kind: _PhaseModel(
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
        shipped models were learnt from). Fitting takes a few seconds per phase.
        ``kwargs`` go to the constructor."""
        demos = demos or load_default_demos()
        sensitivities = sensitivities or load_default_sensitivities(demos)
        charts = {k: phase_chart(k, demos[k], sensitivities[k]) for k in ("swing", "weight_shift")}
        return cls.default(charts=charts, **kwargs)

    # --- ranges ------------------------------------------------------------------------
    def footholds_range(self, stance: str) -> TaskRegion:
        """The box of target footholds ``(dx, dy)`` (m, ``stance``-sole frame) that the swing
        manifold was learnt on (its region of support): valid, accurate targets."""
        region = self.swing_manifold.region
        lo, hi = region.lower[:2].copy(), region.upper[:2].copy()
        if check_stance(stance) == "right":
            lo, hi = mirror_task(hi), mirror_task(lo)
            lo, hi = np.minimum(lo, hi), np.maximum(lo, hi)
        return TaskRegion(lo, hi)

    def _check_foothold(self, foothold: np.ndarray, what: str, notes: list[str]) -> None:
        """``foothold`` ``(2,)`` in LEFT-stance coordinates: an error beyond the robot's reach,
        a warning (with the distance) outside the learnt region."""
        p = np.array([foothold[0], foothold[1], 0.0])
        where = f"{what} foothold {_metres(foothold)} m (left-stance frame"
        if np.any(p < REACH_LOWER_LEFT) or np.any(p > REACH_UPPER_LEFT):
            raise UnreachableGoalError(
                f"{where}; y mirrored for the right stance) is out of the robot's reach: dx in "
                f"[{REACH_LOWER_LEFT[0]}, {REACH_UPPER_LEFT[0]}], dy in "
                f"[{REACH_LOWER_LEFT[1]}, {REACH_UPPER_LEFT[1]}]"
            )
        region = self.swing_manifold.region
        box = TaskRegion(region.lower[:2], region.upper[:2])
        distance = float(box.distance(foothold))
        outside = (
            f"{where}) lies {distance * 1000:.1f} mm outside the learnt footholds "
            f"[{_metres(box.lower)} .. {_metres(box.upper)}] m"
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
        the other sole at ``foothold`` ``(2,)`` (m, ``stance``-sole frame), the CoM the
        fraction ``s`` of the way from the other sole's centre to the stance sole's.

        Found on the phase charts (chart mode) or on the learnt manifold from the nearest
        demo poses (no optimiser); start a walk from it, or re-anchor a commanded pose on it.
        """
        stance = check_stance(stance)
        foothold = as_array(foothold, "foothold", (2,))
        s = float(as_array(s, "s", ()))
        if not -0.5 <= s <= 1.5:
            raise InputError(f"s must be in [-0.5, 1.5], got {s}")
        left = mirror_task(foothold) if stance == "right" else foothold
        self._check_foothold(left, "initial", [])
        q = self._double_support_pose(left, s)
        return mirror_pose(q) if stance == "right" else q

    def _double_support_pose(self, foothold: np.ndarray, s: float) -> np.ndarray:
        """Left-stance weight-shift pose at ``(foothold, s)``.

        Both ends of the weight shift are poses of the swing manifold (the same program,
        exactly): ``s = 1`` is the swing pose with the sole down at the foothold, ``s = 0``
        the mirror image of the swing pose at ``(-dx, dy, 0)`` (the CoM over the other sole
        with the feet swapped). The swing manifold is learnt from demos that move across the
        footholds, so its poses there are the more accurate; the weight-shift pose at ``s``
        is corrected by the differences at both ends (normal parts, weights ``1 - s`` and
        ``s``). In chart mode every pose comes from the phase charts, the same way.
        """
        sw, ws = self._phases["swing"], self._phases["weight_shift"]
        charts = self.charts or {}
        ends, _, _, _ = sw.place(
            np.array([[-foothold[0], foothold[1], 0.0], [foothold[0], foothold[1], 0.0]]),
            charts.get("swing"),
        )
        E = (mirror_pose(ends[0]), ends[1])  # s = 0, s = 1
        X = np.array([[foothold[0], foothold[1], v] for v in (0.0, s, 1.0)])
        T, G, J, _ = ws.place(X, charts.get("weight_shift"))
        w = float(np.clip(s, 0.0, 1.0))
        q = T[1].copy()
        for weight, end, pose in ((1.0 - w, E[0], T[0]), (w, E[1], T[2])):
            delta = end - pose
            q += weight * (delta - G[1] @ (J[1] @ delta))
        Q, _ = ws.project(q[None], X[1:2], G[1:2], TASK_TOL, slice(0, 1))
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

    def plan_step(self, q_start: np.ndarray, stance: str, target: np.ndarray) -> StepPlan:
        """Plan a step onto ``stance``: shift the weight onto it, swing the other foot to
        ``target`` and set it down.

        Args:
            q_start: ``(19,)`` current commanded pose (rad), both soles down, on the
                weight-shift manifold of ``stance`` (any ``s``).
            stance: ``"left"`` or ``"right"``, the foot that carries the weight.
            target: ``(2,)`` the swing sole's new centre (m) in the stance-sole frame.

        Raises :class:`~drake_manifold.errors.InputError` for bad shapes, NaN or a start pose
        whose soles are not both down, and :class:`~drake_manifold.errors.UnreachableGoalError`
        for a foothold out of reach; warns
        (:class:`~drake_manifold.planning.manifold.OutsideSupportWarning`, with the distance) for
        footholds outside the learnt region.
        """
        t_start = time.perf_counter()
        q_start = as_array(q_start, "q_start", (_D,))
        stance = check_stance(stance)
        target = as_array(target, "target", (2,))
        right = stance == "right"
        q0 = mirror_pose(q_start) if right else q_start
        goal = mirror_task(target) if right else target
        notes: list[str] = []

        # The start pose: both soles down.
        ws, sw = self._phases["weight_shift"], self._phases["swing"]
        rel = self.kinematics.relative(q0, "left", jacobians=False)
        height = float(rel.p[0, 2])
        tilt = float(np.arctan2(np.hypot(rel.R[0, 0, 2], rel.R[0, 1, 2]), rel.R[0, 2, 2]))
        if abs(height) > SOLE_DOWN_HEIGHT_TOL or tilt > SOLE_DOWN_TILT_TOL:
            raise InputError(
                f"q_start must have both soles on the ground: the {'left' if right else 'right'}"
                f" sole is {height * 1000:.1f} mm above and tilted {np.degrees(tilt):.2f} deg "
                f"relative to the {stance} sole"
            )
        x_ws0 = weight_shift_task_from(rel, False)[0][0]
        start = x_ws0[:2].copy()
        self._check_foothold(start, "start", notes)
        self._check_foothold(goal, "target", notes)
        charts = self.charts or {}
        if not charts:
            self._check_start_on_manifold(q0, self._double_support_pose(start, x_ws0[2]), notes)

        # The swing first: lift-off at the start foothold (the weight fully on the stance
        # foot), along the demos' arc, touch-down exactly at the target.
        t0 = time.perf_counter()
        X_sw = swing_goals(start, goal, self.n_via, self.clearance)
        Q_sw, rel_sw, d_sw = sw.path(X_sw, TASK_TOL, chart=charts.get("swing"))
        if self.swing_mode == "geodesic":
            Q_sw = self._geodesic_swing(Q_sw, notes)
            rel_sw = self.kinematics.relative(Q_sw, "left", jacobians=False)
        t1 = time.perf_counter()

        # Then the weight shift from q_start: (dx0, dy0, s) with s -> 1, the other foot
        # planted, ending exactly at the swing's lift-off pose.
        X_ws = weight_shift_goals(start, self.n_via, float(x_ws0[2]))
        placed = ws.place(X_ws, charts.get("weight_shift"))
        if charts:  # the chart's own pose at the start's task value: the first via point
            self._check_start_on_manifold(q0, placed[0][0], notes)
        Q_ws, rel_ws, d_ws = ws.join(placed, X_ws, TASK_TOL, q_first=q0, q_last=Q_sw[0])
        t2 = time.perf_counter()
        f_ws = weight_shift_task_from(rel_ws, False)[0]
        f_sw = rel_sw.p

        phases = []
        for name, Q, f, dist, elapsed in (
            ("weight_shift", Q_ws, f_ws, d_ws, t2 - t1),
            ("swing", Q_sw, f_sw, d_sw, t1 - t0),
        ):
            if right:
                Q, f = mirror_pose(Q), mirror_task(f)
            anchor = None if dist is None else float(np.max(dist))
            phases.append(PhasePlan(name, stance, Q, f, elapsed, anchor))
        start_out = mirror_task(start) if right else start
        return StepPlan(
            stance,
            start_out,
            target.copy(),
            phases[0],
            phases[1],
            time.perf_counter() - t_start,
            notes,
        )
