"""The learnt phase manifolds as the step planner places its via points on them (left
stance): :class:`PhaseModel` (the demo anchors, their transport along the manifold, the
chart's poses and the projection onto the task values), :func:`shepard_weights`, the
tolerances of every via point and :class:`PlanningError`, raised when a manifold cannot
carry a plan.

Shared by :mod:`~drake_manifold.humanoid.planning.step_planner` and
:mod:`~drake_manifold.humanoid.planning.reactive`; the method is in docs/DESIGN.md §5.2.
Shapes and units: poses ``(n, 19)`` joint angles (rad,
:data:`~drake_manifold.humanoid.robot.model.JOINT_NAMES` order); task values ``(n, 4)`` in the
stance-sole frame: swing ``(px, py, pz, psi)``, weight shift ``(dx, dy, psi, s)`` (m, rad,
and the dimensionless ``s``); footholds ``(dx, dy, psi)``, compared by distance with the yaw
scaled by :data:`~drake_manifold.humanoid.skills.task_space.YAW_LENGTH_M`.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.spatial import cKDTree

from drake_manifold.errors import InputError
from drake_manifold.humanoid.robot.kinematics import KHR1HVKinematics, phase_task_from
from drake_manifold.humanoid.robot.model import JOINT_NAMES
from drake_manifold.humanoid.skills.task_space import YAW_INDEX, YAW_LENGTH_M, smoothstep
from drake_manifold.planning.manifold import SkillManifold
from drake_manifold.utils.kernels import numba_kernel

__all__ = ["ACCEPT_TOL", "TASK_TOL", "PhaseModel", "PlanningError", "shepard_weights"]

_D = len(JOINT_NAMES)
#: The task dimension of both phases.
_K = 4

#: Task-space tolerance of every planned via point (m, rad, and units of ``s``).
TASK_TOL = 1e-9
#: Largest task error (m, or units of ``s``) accepted when the projection stalls short of
#: :data:`TASK_TOL`; beyond it the plan is refused (:class:`PlanningError`).
ACCEPT_TOL = 1e-7


class PlanningError(InputError):
    """The learnt manifold could not carry a plan (a query far outside the demos)."""


def shepard_weights(dist: np.ndarray) -> np.ndarray:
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


class PhaseModel:
    """What the planner precomputes for one phase manifold (left stance): the demo poses
    ``q`` ``(N, 19)``, their task values ``x`` ``(N, 4)`` and the tangent map
    ``G = H (J H)⁻¹`` ``(N, 19, 4)`` (joint change per unit task change along the learnt
    manifold) at each of them; for the weight shift also one cubic spline in ``s`` (column
    3) per demo trajectory (a fixed foothold ``(dx, dy, psi)``) of ``q`` and ``G``. Nearest
    demos are found with the yaw scaled by ``YAW_LENGTH_M`` (:attr:`metric`, m per task
    unit)."""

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
        if self.q.ndim != 2 or self.x.ndim != 2 or self.q.shape[1] != _D or self.x.shape[1] != _K:
            raise InputError(
                f"{kind} manifold: expected 19-D poses and 4-D task values, got "
                f"{self.q.shape[1]} and {self.x.shape[1]}"
            )
        self.G = self.tangent_map(self.q)
        self._ramps: dict[int, np.ndarray] = {}
        #: Metres per task unit for the nearest-demo search: the yaw counts as far as it
        #: moves the sole's toe (``YAW_LENGTH_M``).
        self.metric = np.ones(_K)
        self.metric[YAW_INDEX[kind]] = YAW_LENGTH_M
        if kind == "swing":
            self.tree = cKDTree(self.x * self.metric)
            return
        # Weight shift: the demo trajectories, each at one foothold, s from 0 to 1.
        if trajectory is None:
            raise InputError("the weight-shift manifold needs the demos' trajectory ids")
        trajectory = np.asarray(trajectory, dtype=int)
        footholds, self.splines = [], []
        for t in np.unique(trajectory):
            idx = np.flatnonzero(trajectory == t)
            idx = idx[np.argsort(self.x[idx, 3])]
            if len(idx) < 4:
                continue
            footholds.append(self.x[idx, :3].mean(axis=0))
            values = np.concatenate([self.q[idx], self.G[idx].reshape(len(idx), -1)], axis=1)
            self.splines.append(CubicSpline(self.x[idx, 3], values, bc_type="natural"))
        # The splines' breakpoints (T, P) and power-form coefficients (T, 4, P - 1, 95) as
        # arrays, for the compiled evaluation of several at once (_spline_values).
        self._spline_breaks = self._spline_coefficients = None
        if len({len(spline.x) for spline in self.splines}) == 1:
            self._spline_breaks = np.array([spline.x for spline in self.splines])
            self._spline_coefficients = np.ascontiguousarray([sp.c for sp in self.splines])
        if len(footholds) <= n_anchors:
            raise InputError(
                f"the weight-shift manifold has {len(footholds)} demo trajectories; "
                f"n_anchors={n_anchors} needs at least {n_anchors + 1}"
            )
        #: The demo trajectories' footholds ``(dx, dy, psi)`` ``(T, 3)``.
        self.footholds = np.array(footholds)
        self._foothold_metric = self.metric[:3]
        self._scaled_footholds = self.footholds * self._foothold_metric

    # --- kinematics on the learnt manifold ---------------------------------------------
    def task_and_jacobian(self, Q: np.ndarray):
        return self.kinematics.task(self.kind, Q, "left", jacobian=True)

    def task(self, Q: np.ndarray) -> np.ndarray:
        return self.kinematics.task(self.kind, Q, "left", jacobian=False)[0]

    def tangent_map(self, Q: np.ndarray, J: np.ndarray | None = None) -> np.ndarray:
        """``G = H (J H)⁻¹`` ``(N, 19, 4)`` at poses ``Q`` ``(N, 19)``."""
        if J is None:
            _, J = self.task_and_jacobian(Q)
        H = self.field.tangent_basis(Q)
        return H @ np.linalg.inv(J @ H)

    # --- anchors -------------------------------------------------------------------------
    def anchors(self, X: np.ndarray):
        """Demo anchors of task values ``X`` ``(n, 4)``: poses ``(n, K, 19)``, their task
        values ``(n, K, 4)``, tangent maps ``(n, K, 19, 4)``, weights ``(n, K)`` and the
        distance (m, the yaw scaled by :attr:`metric`) to the nearest anchor ``(n,)``."""
        K = self.n_anchors
        n = len(X)
        if self.kind == "swing":
            dist, idx = self.tree.query(X * self.metric, k=K + 1)
            idx = idx[:, :K]
            return self.q[idx], self.x[idx], self.G[idx], shepard_weights(dist), dist[:, 0]
        # Weight shift: the K trajectories of the nearest footholds, all at each via
        # point's s (the footholds of one phase are all the same).
        foot = X[:, :3].mean(axis=0) * self._foothold_metric
        dist = np.linalg.norm(self._scaled_footholds - foot, axis=1)
        order = np.argsort(dist)[: K + 1]
        weights = np.broadcast_to(shepard_weights(dist[order]), (n, K))
        s = X[:, 3]
        kernel = numba_kernel(_spline_values) if self.kinematics.compiled else None
        if kernel is not None and self._spline_breaks is not None:
            values = np.empty((n, K, self._spline_coefficients.shape[-1]))
            kernel(self._spline_breaks, self._spline_coefficients, order[:K], s, values)
        else:
            values = np.stack([self.splines[j](s) for j in order[:K]], axis=1)  # (n, K, 95)
        A = values[..., :_D]
        GA = values[..., _D:].reshape(n, K, _D, _K)
        XA = np.empty((n, K, _K))
        XA[..., :3] = self.footholds[order[:K]]
        XA[..., 3] = s[:, None]
        return A, XA, GA, weights, np.full(n, dist[order[0]])

    def transport(self, X: np.ndarray):
        """Poses on the learnt manifold for task values ``X`` ``(n, 4)``, moved along the
        manifold from the demo anchors and blended. Returns ``Q`` ``(n, 19)``, the tangent
        maps ``G`` ``(n, 19, 4)`` and Jacobians ``J`` ``(n, 4, 19)`` near ``Q``, and the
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
        A, XA, GA = A.reshape(n * K, _D), XA.reshape(n * K, _K), GA.reshape(n * K, _D, _K)
        Xr = np.repeat(X, K, axis=0)
        dx = (Xr - XA)[:, :, None]
        q1 = A + (GA @ dx)[:, :, 0]
        f1, J1 = self.task_and_jacobian(q1)
        kernel = numba_kernel(_transported) if self.kinematics.compiled else None
        if kernel is not None:  # the same steps as one loop: a dozen small numpy calls fewer
            Q, G, J = np.empty((n, _D)), np.empty((n, _D, _K)), np.empty((n, _K, _D))
            H = self.field.tangent_basis(q1)
            kernel(A, GA, dx[:, :, 0], q1, f1, J1, H, Xr, W, Q, G, J)
            return Q, G, J, dist
        G1 = self.tangent_map(q1, J1)
        q2 = A + 0.5 * ((GA + G1) @ dx)[:, :, 0]
        r = Xr - f1 - (J1 @ (q2 - q1)[:, :, None])[:, :, 0]
        q3 = q2 + (G1 @ r[:, :, None])[:, :, 0]
        Wf = W.reshape(n, K, 1)
        Q = np.sum(Wf * q3.reshape(n, K, _D), axis=1)
        G = np.sum(Wf[..., None] * G1.reshape(n, K, _D, _K), axis=1)
        J = np.sum(Wf[..., None] * J1.reshape(n, K, _K, _D), axis=1)
        return Q, G, J, dist

    def place(self, X: np.ndarray, chart=None):
        """Poses for task values ``X`` ``(n, 4)``: :meth:`transport` from the demo anchors,
        or with ``chart`` :meth:`from_chart`; same returns, but no anchor distance
        (``None``) from the chart."""
        if chart is None:
            return self.transport(X)
        return (*self.from_chart(chart, X), None)

    def from_chart(self, chart, X: np.ndarray):
        """Poses for task values ``X`` ``(n, 4)`` from a sensitivity chart of this phase:
        ``Q`` ``(n, 19)``, the chart's tangent maps ``G`` ``(n, 19, 4)`` and the task
        Jacobians ``J`` ``(n, 4, 19)`` at ``Q``, as :meth:`transport` returns them. The poses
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
        chord steps ``q ← q + G (x − f(q))`` with the tangent maps ``G`` ``(n, 19, 4)`` of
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
        return phase_task_from(self.kind, rel, jacobian)

    def path(
        self,
        X: np.ndarray,
        tol: float,
        q_first: np.ndarray | None = None,
        q_last: np.ndarray | None = None,
        chart=None,
    ):
        """Via points on the manifold for the task path ``X`` ``(n, 4)``: transported from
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
        for the task path ``X`` ``(n, 4)``.

        With ``q_first``/``q_last`` the path starts/ends exactly there: the difference
        between the given pose and the manifold's own pose of ``X[0]``/``X[-1]`` is faded
        out along the path (only its part normal to the manifold, so the task values
        stay), and the fixed ends are not moved by the projection."""
        Q, G, J, dist = placed
        Q = Q.copy()
        n = len(X)
        ramp = self._ramps.get(n)
        if ramp is None:  # fixed by n: made once (the planner's n_via, a re-plan's)
            ramp = self._ramps[n] = smoothstep(np.linspace(0.0, 1.0, n))
            ramp.flags.writeable = False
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


def _transported(A, GA, dx, q1, f1, J1, H, Xr, W, Q, G, J):
    """:meth:`PhaseModel.transport` after its kinematics, one anchor at a time (compiled by
    :func:`~drake_manifold.utils.numba_kernel`): per anchor row ``a``
    (``n K`` rows, ``K`` anchors of each of ``n`` task values) the tangent map
    ``G1 = H (J1 H)⁻¹`` (Gauss-Jordan elimination with partial pivoting; a singular
    ``J1 H`` gives non-finite poses, which the projection refuses), the Heun point
    ``q2 = A + (GA + G1) dx / 2``, its correction ``q3 = q2 + G1 (Xr - f1 - J1 (q2 - q1))``,
    and into ``Q`` ``(n, D)``, ``G`` ``(n, D, k)`` and ``J`` ``(n, k, D)`` the sums of
    ``q3``, ``G1`` and ``J1`` over each task value's anchors weighted by ``W`` ``(n, K)``."""
    n, K = W.shape
    D, k = H.shape[1], H.shape[2]
    M = np.empty((k, 2 * k))
    G1 = np.empty((D, k))
    q2 = np.empty(D)
    r = np.empty(k)
    Q[:] = 0.0
    G[:] = 0.0
    J[:] = 0.0
    for a in range(n * K):
        for i in range(k):
            for j in range(k):
                total = 0.0
                for c in range(D):
                    total += J1[a, i, c] * H[a, c, j]
                M[i, j] = total
                M[i, k + j] = 1.0 if i == j else 0.0
        for c in range(k):
            pivot = c
            for i in range(c + 1, k):
                if abs(M[i, c]) > abs(M[pivot, c]):
                    pivot = i
            if pivot != c:
                for j in range(2 * k):
                    M[c, j], M[pivot, j] = M[pivot, j], M[c, j]
            scale = 1.0 / M[c, c]
            for j in range(2 * k):
                M[c, j] *= scale
            for i in range(k):
                if i != c:
                    factor = M[i, c]
                    for j in range(2 * k):
                        M[i, j] -= factor * M[c, j]
        for c in range(D):
            for j in range(k):
                total = 0.0
                for i in range(k):
                    total += H[a, c, i] * M[i, k + j]
                G1[c, j] = total
        for c in range(D):
            total = 0.0
            for j in range(k):
                total += (GA[a, c, j] + G1[c, j]) * dx[a, j]
            q2[c] = A[a, c] + 0.5 * total
        for i in range(k):
            total = 0.0
            for c in range(D):
                total += J1[a, i, c] * (q2[c] - q1[a, c])
            r[i] = Xr[a, i] - f1[a, i] - total
        t, w = a // K, W[a // K, a % K]
        for c in range(D):
            total = 0.0
            for j in range(k):
                total += G1[c, j] * r[j]
                G[t, c, j] += w * G1[c, j]
            Q[t, c] += w * (q2[c] + total)
        for i in range(k):
            for c in range(D):
                J[t, i, c] += w * J1[a, i, c]


def _spline_values(breaks, coefficients, rows, s, out):
    """The cubic splines ``rows`` of breakpoints ``breaks`` ``(T, P)`` and power-form
    coefficients ``coefficients`` ``(T, 4, P - 1, V)`` (``scipy.interpolate.CubicSpline.c``)
    at ``s`` ``(n,)`` into ``out`` ``(n, len(rows), V)``, as scipy evaluates them (the same
    interval, extrapolated beyond the ends, and the same sums: ``c3 + c2 h + c1 h² + c0 h³``
    with ``h`` the distance from the interval's start, so the same values bit for bit);
    compiled by :func:`~drake_manifold.utils.numba_kernel`."""
    P = breaks.shape[1]
    V = coefficients.shape[3]
    for k in range(len(rows)):
        t = rows[k]
        for m in range(len(s)):
            x = s[m]
            i = 0
            while i < P - 2 and breaks[t, i + 1] <= x:
                i += 1
            h = x - breaks[t, i]
            h2 = h * h
            h3 = h2 * h
            for v in range(V):
                value = coefficients[t, 3, i, v] + coefficients[t, 2, i, v] * h
                value = value + coefficients[t, 1, i, v] * h2
                out[m, k, v] = value + coefficients[t, 0, i, v] * h3
