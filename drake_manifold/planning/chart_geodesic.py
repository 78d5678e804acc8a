"""Geodesics on a sensitivity chart: a ``(n - 2) d`` problem instead of ``(n - 2) D``.

A fitted :class:`~drake_manifold.learning.chart.SensitivityChart` is a chart ``z -> q(z)`` of the
skill manifold: ``z`` is the task value in the chart's scaled coordinates, ``q(z)`` the
pose, and the chart's analytic Jacobian ``T(z) = dq/dz`` ``(D, d)`` spans the tangent space.
:meth:`ChartGeodesicPlanner.plan` finds the discrete geodesic between two poses as the
interior chart coordinates ``z_1 … z_{n-2}`` that minimise the path energy

    ½ Σ_i |q_{i+1} - q_i|²,  q_i = q(z_i) inside, q_0 = q_start and q_{n-1} = q_end,

i.e. the pull-back metric ``Tᵀ T`` does the work of the joint-space metric. Gauss-Newton: the
residuals ``q_{i+1} - q_i`` are linear in the via poses, so the normal matrix is
block-tridiagonal with ``d x d`` blocks, ``2 T_jᵀ T_j`` on the diagonal and ``-T_jᵀ T_{j+1}``
beside it, symmetric positive definite while every ``T_j`` has full rank; LAPACK's banded
Cholesky (``dpbsv``, bandwidth ``2d - 1``) solves it. The term it drops, the chart's
second derivatives weighted by the path's second differences, is as large as the matrix's
smallest eigenvalue (both ``O(1/n²)``): on the arm the steps still shrink by 30× or more
(2–6 steps from the straight task line), but where the surface is strongly curved they
shrink slowly, and a step that shrinks by less than 10× switches the iteration to Newton's
with the chart's analytic second derivatives (a matrix that is then not positive definite
falls back to Gauss-Newton's for that step).

The via poses are chart poses ``q(z_i)``: their task values ``x_i = f(q(z_i))`` are what
they are, and the chart's own correction
(:meth:`~drake_manifold.learning.chart.SensitivityChart.correct`, which moves along the same chart
surface) at ``x_i`` returns the same pose, so no correction is needed. The end rows are
exactly the given poses, as :class:`~drake_manifold.planning.geodesic.GeodesicPlanner` keeps them;
``end_offset`` says how far they are from the chart's surface.
docs/DESIGN.md §13.1.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np
from scipy.linalg import lapack

from drake_manifold.errors import InputError, as_array
from drake_manifold.learning.chart import SensitivityChart
from drake_manifold.planning._path_ops import (
    check_int,
    check_positive,
    gram_inverse,
    line_weights,
)
from drake_manifold.planning.geodesic import GeodesicResult, TaskGoalResult
from drake_manifold.utils.kernels import kernel_module

if TYPE_CHECKING:
    from pydrake.trajectories import PiecewisePolynomial

__all__ = ["ChartGeodesicPlanner", "ChartGeodesicResult", "chart_reach"]


@dataclass
class ChartGeodesicResult:
    """A geodesic between two poses on a sensitivity chart.

    Attributes:
        path: ``(n, D)`` via points (radians); the first and last rows are exactly the given
            poses, the others chart poses (on the chart's surface).
        task_path: ``(n, d)`` the task values ``f(path_i)`` (task units).
        length: Σ of the Euclidean segment lengths (radians).
        iterations: Gauss-Newton (or Newton) iterations spent.
        converged: True when a step moved every via pose by less than
            ``tol · max(1, |q_end - q_start|)`` (∞-norm, radians) before the iteration
            cap, or when the contraction seen predicts the next one below it; else ``path``
            is the last iterate (finite, exact ends) and ``reason`` says why.
        end_offset: ``(2,)`` distance (radians) of ``q_start`` and ``q_end`` from the chart's
            surface: the part of ``q - q(z)`` normal to the chart's tangent at the chart
            pose ``q(z)`` of the end's task value (first order in the chart's task error).
            About the chart's error for optimal end poses; larger when an end pose is off
            the manifold (the first or last segment then leaves the surface by that much).
            NaN where the chart's tangent has lost rank.
        solve_time_s: wall-clock time of the whole ``plan`` call, seconds.
        reason: why ``converged`` is False (``""`` when converged).
    """

    path: np.ndarray
    task_path: np.ndarray
    length: float
    iterations: int
    converged: bool
    end_offset: np.ndarray
    solve_time_s: float
    reason: str = ""

    def as_trajectory(
        self, duration: float, start_time: float = 0.0, kind: str = "cubic"
    ) -> PiecewisePolynomial:
        """The path as a timed Drake trajectory, time proportional to arc length: the same
        time law and ``kind`` options as :meth:`GeodesicResult.as_trajectory`, which reads
        only ``path``."""
        return GeodesicResult.as_trajectory(self, duration, start_time, kind)  # type: ignore[arg-type]


class ChartGeodesicPlanner:
    """Pose-to-pose geodesics on a fitted :class:`~drake_manifold.learning.chart.SensitivityChart`
    (the module docstring has the method).

    Args:
        chart: a fitted chart whose ``task_map`` ``(N, D) -> (N, d)`` is the skill's.
        n_via: via points of a path, ends included (>= 3).
        max_iter: iteration cap (Gauss-Newton or Newton steps).
        tol: a step that moves every via pose by at most ``tol · max(1, |q_end - q_start|)``
            (radians, ∞-norm) ends the iteration (it is taken, to first order), and so does
            one whose successor the contraction predicts below that. The chart's
            own rounding puts a floor near 1e-10 rad under it (docs/DESIGN.md §13.1).
        max_backtracks: step halvings tried when a step does not lower the path energy.
        compiled: run the iteration compiled by numba (the ``fast`` extra;
            :mod:`~drake_manifold.planning._chart_kernel`): ``None`` (default) when numba is
            installed and the chart's poses are the :class:`SensitivityChart` formula (not a
            subclass's), ``True`` to require it, ``False`` for the numpy path. Both give the
            same paths to the chart's rounding (docs/DESIGN.md §13.1).

    The planner keeps no state between calls except cached index patterns, so one instance
    can be shared.
    """

    def __init__(
        self,
        chart: SensitivityChart,
        n_via: int = 30,
        max_iter: int = 20,
        tol: float = 1e-8,
        max_backtracks: int = 12,
        compiled: bool | None = None,
    ) -> None:
        if not isinstance(chart, SensitivityChart):
            raise InputError(f"chart must be a SensitivityChart, got {type(chart).__name__}")
        if not hasattr(chart, "chart_"):
            raise InputError("the chart is not fitted: call fit(demos, sensitivities) first")
        if chart.task_map is None:
            raise InputError("the chart needs the skill's task_map for pose-to-pose queries")
        self.chart = chart
        self.n_via = check_int(n_via, "n_via", minimum=3)
        self.max_iter = check_int(max_iter, "max_iter", minimum=1)
        self.tol = check_positive(tol, "tol")
        self.max_backtracks = check_int(max_backtracks, "max_backtracks", minimum=0)
        if compiled not in (None, True, False):
            raise InputError(f"compiled must be None, True or False, got {compiled!r}")
        if compiled and _kernel() is None:
            raise InputError("compiled=True needs numba: pip install 'drake-manifold[fast]'")
        if compiled and chart.chart_coefficients() is None:
            raise InputError(
                f"compiled=True needs the SensitivityChart's own poses; {type(chart).__name__} "
                "changes chart_poses or chart_hessians"
            )
        self.compiled = compiled

    def plan(self, q_start: np.ndarray, q_end: np.ndarray) -> ChartGeodesicResult:
        """The geodesic from ``q_start`` to ``q_end`` (both ``(D,)``, radians), ends fixed.

        The initial path is the chart's image of the straight task line between
        ``f(q_start)`` and ``f(q_end)``. Coincident ends give the constant path (converged,
        length 0). ``converged`` False is reported, never raised. Raises
        :class:`InputError` for bad shapes or non-finite poses, when the task map returns
        the wrong shape, or when the chart's poses on the initial path are not finite.
        """
        t0 = time.perf_counter()
        chart = self.chart
        D, d = chart.joint_dim, chart.task_dim_
        q_start = _checked_pose(q_start, "q_start", D)
        q_end = _checked_pose(q_end, "q_end", D)
        n = self.n_via
        ends = np.stack([q_start, q_end])
        x_ends = np.asarray(chart.task_map(ends), dtype=float)
        if x_ends.shape != (2, d):
            raise InputError(f"the chart's task_map must return shape (2, {d}), got {x_ends.shape}")
        compiled = self._compiled_chart()
        if compiled is not None:
            return self._plan_compiled(compiled, ends, x_ends, t0)
        z_ends = chart.chart_coordinates(x_ends)
        t, one_minus_t = line_weights(n)
        Z = one_minus_t * z_ends[0] + t * z_ends[1]
        Q, T = chart.chart_poses(Z, jacobian=True)
        if not (np.all(np.isfinite(Q)) and np.all(np.isfinite(T))):
            raise InputError(_LINE_NOT_FINITE)
        scale = _path_scale(ends, z_ends)
        offset = _normal_offsets(ends, Q[[0, -1]], T[[0, -1]], scale)
        if np.array_equal(q_start, q_end):
            path, task_path = np.repeat(ends[:1], n, axis=0), np.repeat(x_ends[:1], n, axis=0)
            return ChartGeodesicResult(
                path, task_path, 0.0, 0, True, offset, time.perf_counter() - t0
            )
        Q, iterations, converged, reason = self._solve(Z[1:-1], Q[1:-1], T[1:-1], ends, scale)
        path = np.concatenate([ends[:1], Q, ends[1:]])
        return ChartGeodesicResult(
            path=path,
            task_path=np.concatenate([x_ends[:1], chart.task_map(Q), x_ends[1:]]),
            length=float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()),
            iterations=iterations,
            converged=converged,
            end_offset=offset,
            solve_time_s=time.perf_counter() - t0,
            reason=reason,
        )

    def _plan_compiled(self, compiled, ends, x_ends, t0) -> ChartGeodesicResult:
        """:meth:`plan` from the checked ``ends`` ``(2, D)`` and their task values
        ``x_ends`` ``(2, d)`` (shape checked), in one call of the compiled kernel
        (:func:`~drake_manifold.planning._chart_kernel.compiled_plan`)."""
        kernel, coefficients, eps2 = compiled
        n, d = self.n_via, x_ends.shape[1]
        if not np.isfinite(x_ends).all():
            self.chart.chart_coordinates(x_ends)  # raises its InputError
        z_ends = (x_ends - self.chart.x_mean_) / self.chart.x_scale_  # chart_coordinates
        path, T, line_ends, offset, scale, iterations, status, info, move, length = (
            kernel.compiled_plan(
                z_ends,
                ends,
                self.tol,
                *coefficients,
                eps2,
                n,
                self.max_iter,
                self.max_backtracks,
                _SLOW_CONTRACTION,
                _ROUNDING,
            )
        )
        if status == kernel.LINE_NOT_FINITE:
            raise InputError(_LINE_NOT_FINITE)
        if d > 2:  # the kernel's closed forms cover d <= 2
            offset = _normal_offsets(ends, line_ends[0], line_ends[1], scale)
        if status == kernel.COINCIDENT:
            path, task_path = np.repeat(ends[:1], n, axis=0), np.repeat(x_ends[:1], n, axis=0)
            return ChartGeodesicResult(
                path, task_path, 0.0, 0, True, offset, time.perf_counter() - t0
            )
        task_path = np.empty((n, d))
        task_path[0], task_path[1:-1], task_path[-1] = (
            x_ends[0],
            self.chart.task_map(path[1:-1]),
            x_ends[1],
        )
        reason = ""
        if status == kernel.SINGULAR:
            reason = _singular_reason(info, d)
        elif status == kernel.NOT_FINITE:
            reason = "the Gauss-Newton step is not finite"
        elif status == kernel.STALLED:
            thresh = self.tol * max(1.0, float(np.linalg.norm(ends[1] - ends[0])))
            reason = _rank_reason(T, scale) or _stall_reason(self.max_backtracks, move, thresh)
        elif status == kernel.CAPPED:
            reason = f"no convergence within {self.max_iter} Gauss-Newton iterations"
        return ChartGeodesicResult(
            path=path,
            task_path=task_path,
            length=length,
            iterations=iterations,
            converged=status == kernel.CONVERGED,
            end_offset=offset,
            solve_time_s=time.perf_counter() - t0,
            reason=reason,
        )

    def _compiled_chart(self):
        """``(kernel module, chart coefficients, ε²)`` when this call runs compiled (see
        ``compiled``), else ``None``."""
        if self.compiled is False:
            return None
        kernel = _kernel()
        coefficients = None if kernel is None else self.chart.chart_coefficients()
        if coefficients is None:
            if self.compiled:  # the chart changed since the planner was made
                raise InputError("compiled=True needs numba and the SensitivityChart's own poses")
            return None
        return kernel, coefficients[0], coefficients[1]

    def _solve(self, Z, Q, T, ends, scale):
        """Damped Gauss-Newton (Newton's once it contracts slowly) on the path energy over the
        interior chart coordinates ``Z`` ``(m, d)``, from the
        poses ``Q`` ``(m, D)`` and tangents ``T`` ``(m, D, d)`` there, between the fixed
        ``ends`` ``(2, D)``; ``scale``: :func:`_path_scale`. Returns ``(Q, iterations,
        converged, reason)``."""
        m, _, d = T.shape
        index, order, shape = _band_pattern(m, d)
        thresh = self.tol * max(1.0, float(np.linalg.norm(ends[1] - ends[0])))
        delta = _segments(Q, ends)
        energy = 0.5 * float(np.einsum("ia,ia->", delta, delta))
        newton, last_move, full = False, np.inf, False
        for it in range(1, self.max_iter + 1):
            # Normal equations of min ½|r + J s|², r the segments: Jᵀr_j = T_jᵀ(Δ_{j-1} - Δ_j).
            Tt = T.transpose(0, 2, 1)
            second = delta[:-1] - delta[1:]  # w_j = 2 q_j - q_{j-1} - q_{j+1}
            rhs = -(Tt @ second[:, :, None]).reshape(-1, 1)
            blocks = np.concatenate([2.0 * (Tt @ T), -(Tt[1:] @ T[:-1])])
            step, info = None, 0
            if newton:
                # The energy's exact Hessian adds Σ_a w_ja d²q_a/dz² to each diagonal block;
                # away from a minimum it may be indefinite, and Gauss-Newton steps in.
                curvature = np.einsum("ja,jakl->jkl", second, self.chart.chart_hessians(Z))
                step, info = _banded_solve(blocks, curvature, rhs, index, order, shape)
            if step is None or info != 0:
                step, info = _banded_solve(blocks, None, rhs, index, order, shape)
            if info != 0:
                return Q, it, False, _singular_reason(info, d)
            step = step.reshape(m, d)
            move = (T @ step[:, :, None])[..., 0]  # the via poses' first-order move
            move_norm = float(np.abs(move).max())
            if not math.isfinite(move_norm):
                return Q, it, False, "the Gauss-Newton step is not finite"
            ratio = move_norm / last_move  # 0 on the first step
            # Gauss-Newton drops the curvature term: where it matters the contraction is slow.
            newton = newton or ratio > _SLOW_CONTRACTION
            last_move = move_norm
            # Below the tolerance the first-order move is exact to O(step²): no new chart
            # evaluation. So is a step whose successor, at the contraction just seen after a
            # full step, would be below the tolerance (and whose square is).
            settled = full and ratio < _SLOW_CONTRACTION and move_norm * max(ratio, move_norm)
            if move_norm <= thresh or (settled and settled <= thresh):
                return Q + move, it, True, ""
            # The model's predicted decrease, ½ sᵀ(-Jᵀr); below the energy's rounding the
            # energy cannot confirm a step, and the model is trusted.
            floor = float(rhs[:, 0] @ step.reshape(-1)) <= _ROUNDING * energy
            alpha = 1.0
            for _ in range(self.max_backtracks + 1):
                Z_try = Z + alpha * step
                Q_try, T_try = self.chart.chart_poses(Z_try, jacobian=True)
                delta_try = _segments(Q_try, ends)
                energy_try = 0.5 * float(np.einsum("ia,ia->", delta_try, delta_try))
                if energy_try < energy or (floor and energy_try <= energy * (1 + _ROUNDING)):
                    break
                alpha *= 0.5
            else:
                reason = _rank_reason(T, scale) or _stall_reason(
                    self.max_backtracks, move_norm, thresh
                )
                return Q, it, False, reason
            Z, Q, T, delta, energy = Z_try, Q_try, T_try, delta_try, energy_try
            full = alpha == 1.0
        reason = f"no convergence within {self.max_iter} Gauss-Newton iterations"
        return Q, self.max_iter, False, reason


def chart_reach(
    chart: SensitivityChart,
    q_start: np.ndarray,
    x_goal: np.ndarray,
    polish: Callable[[np.ndarray], np.ndarray] | None = None,
) -> TaskGoalResult:
    """The chart's pose for task goal ``x_goal`` ``(d,)`` (its corrected pose,
    :meth:`~drake_manifold.learning.chart.SensitivityChart.correct`) as a reach from
    ``q_start`` ``(D,)``: ``poses`` is the start and the goal pose, ``task_error`` and
    ``converged`` the correction's. ``polish(pose) -> pose`` (e.g. moving it onto a face
    the skill's inequalities require) is applied to the corrected pose."""
    t0 = time.perf_counter()
    poses = chart.correct(np.asarray(x_goal, dtype=float)[None])
    pose = poses.q[0] if polish is None else polish(poses.q[0])
    return TaskGoalResult(
        pose=pose,
        task_error=float(poses.task_error[0]),
        iterations=int(poses.iterations),
        converged=bool(poses.converged[0]),
        poses=np.stack([q_start, pose]),
        solve_time_s=time.perf_counter() - t0,
    )


def _checked_pose(q, name: str, D: int) -> np.ndarray:
    """``q`` as a finite float ``(D,)`` array; :func:`~drake_manifold.errors.as_array`'s
    checks and errors, with a float array of the right shape let through at the cost of one
    finiteness test (the planner's boundary is part of its time)."""
    if type(q) is np.ndarray and q.dtype == np.float64 and q.shape == (D,):
        if np.isfinite(q).all():
            return q
    return as_array(q, name, (D,))


def _kernel():
    """:mod:`~drake_manifold.planning._chart_kernel` when numba is installed, else ``None``
    (:func:`~drake_manifold.utils.kernel_module`)."""
    return kernel_module("drake_manifold.planning._chart_kernel")


_LINE_NOT_FINITE = (
    "the chart's poses along the straight task line between f(q_start) and f(q_end) are not finite"
)

#: Gauss-Newton steps shrinking by less than this factor switch the iteration to Newton's.
_SLOW_CONTRACTION = 0.1


def _banded_solve(blocks, curvature, rhs, index, order, shape):
    """Solve the symmetric block-tridiagonal system ``blocks`` (diagonal ``(m, d, d)`` then
    sub-diagonal ``(m - 1, d, d)``, stacked), plus ``curvature`` ``(m, d, d)`` on the
    diagonal when given, for ``rhs`` ``(m d, 1)`` by banded Cholesky. Returns
    ``(solution, info)``; ``info > 0``: not positive definite."""
    if curvature is not None:
        blocks = blocks.copy()
        blocks[: len(curvature)] += curvature
    abT = np.zeros(shape)
    abT.ravel()[index] = blocks.reshape(-1)[order]
    _, step, info = lapack.dpbsv(abT.T, rhs, lower=1, overwrite_ab=True)
    return step, info


#: Relative rounding level of the path energy (a sum of ~n squares of rounded differences).
_ROUNDING = 1e-12


def _normal_offsets(
    ends: np.ndarray, poses: np.ndarray, tangents: np.ndarray, scale: float
) -> np.ndarray:
    """``(2,)`` distances (radians) of the end poses from the chart's surface: the part of
    ``end - q(z)`` normal to the chart's tangent ``T(z)`` ``(D, d)`` at the chart pose
    ``q(z)`` of the end's task value (first order in the chart's own task error); NaN where
    ``T`` has lost rank (as :func:`_rank_lost` decides, ``scale`` the path's)."""
    offset = ends - poses
    Tt = tangents.transpose(0, 2, 1)
    gram = Tt @ tangents
    low, high = _gram_extremes(gram)
    lost = np.sqrt(low) <= 1e-8 * np.maximum(scale, np.sqrt(high))
    if lost.all():
        return np.full(len(ends), np.nan)
    gram[lost] = np.eye(gram.shape[1])  # the row is NaN below; keep the inverse finite
    coeff = gram_inverse(gram) @ (Tt @ offset[:, :, None])
    normal = np.linalg.norm(offset - (tangents @ coeff)[..., 0], axis=1)
    return np.where(lost, np.nan, normal)


def _gram_extremes(gram: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Smallest and largest eigenvalues ``(N,)`` of symmetric ``(N, d, d)`` Gram matrices:
    closed form for ``d <= 2`` (the smallest as ``det / largest``, free of cancellation;
    an SVD costs as much as the rest of the end offsets), ``eigvalsh`` beyond."""
    d = gram.shape[1]
    if d == 1:
        return gram[:, 0, 0], gram[:, 0, 0]
    if d == 2:
        half = 0.5 * (gram[:, 0, 0] + gram[:, 1, 1])
        det = gram[:, 0, 0] * gram[:, 1, 1] - gram[:, 0, 1] * gram[:, 1, 0]
        high = half + np.sqrt(np.maximum(half * half - det, 0.0))
        return np.where(high > 0.0, np.maximum(det, 0.0) / np.maximum(high, 1e-300), 0.0), high
    values = np.linalg.eigvalsh(gram)
    return np.maximum(values[:, 0], 0.0), values[:, -1]


def _segments(Q: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """The ``(m + 1, D)`` segments ``q_{i+1} - q_i`` of the path ``ends[0], Q, ends[1]``."""
    delta = np.empty((len(Q) + 1, Q.shape[1]))
    delta[0] = Q[0] - ends[0]
    np.subtract(Q[1:], Q[:-1], out=delta[1:-1])
    delta[-1] = ends[1] - Q[-1]
    return delta


def _stall_reason(halvings: int, move: float, thresh: float) -> str:
    return (
        f"no decrease of the path energy along the Gauss-Newton step after {halvings} "
        f"halvings (the step moves a via pose by {move:.3g} rad, above the tolerance "
        f"{thresh:.3g})"
    )


def _path_scale(ends: np.ndarray, z_ends: np.ndarray) -> float:
    """The path's own scale of ``dq/dz``: ``|q_end - q_start| / |z_end - z_start|`` (radians
    per chart unit; 0 for coincident ends)."""
    span = float(np.linalg.norm(z_ends[1] - z_ends[0]))
    return float(np.linalg.norm(ends[1] - ends[0])) / span if span > 0.0 else 0.0


def _rank_lost(T: np.ndarray, scale: float) -> np.ndarray:
    """``(m,)``: whether each chart Jacobian ``T_j`` ``(D, d)`` has (nearly) lost rank, its
    smallest singular value at most ``1e-8`` times ``scale`` or its largest one (an SVD
    per matrix: for diagnoses, not for every step)."""
    values = np.linalg.svd(T, compute_uv=False)
    return values[:, -1] <= 1e-8 * np.maximum(scale, values[:, 0])


def _rank_reason(T: np.ndarray, scale: float) -> str:
    """Why the iteration failed if some ``T_j`` lost rank (``""`` otherwise)."""
    lost = np.flatnonzero(_rank_lost(T, scale))
    if not len(lost):
        return ""
    return (
        f"the chart's Jacobian lost rank at via point {lost[0] + 1} ({len(lost)} of {len(T)} "
        "via points): the chart does not span the manifold's tangent there"
    )


def _singular_reason(info: int, d: int) -> str:
    return (
        "the Gauss-Newton matrix is not positive definite (leading minor "
        f"{info}, at via point {(info - 1) // d + 1}): the chart's Jacobian lost rank there"
    )


@lru_cache(maxsize=32)
def _band_pattern(m: int, d: int) -> tuple[np.ndarray, np.ndarray, tuple[int, int]]:
    """Where the stacked blocks ``[diagonal (m, d, d), sub-diagonal (m - 1, d, d)]`` of the
    normal matrix go in LAPACK's lower band storage (``A[i, j]`` at ``ab[i - j, j]``,
    bandwidth ``kd = 2d - 1``): ``(flat, order, shape)`` with
    ``abT.ravel()[flat] = blocks.ravel()[order]`` for the C-ordered transpose ``abT`` of
    shape ``shape = (m d, kd + 1)`` (``abT.T`` is the Fortran-ordered ``ab`` that ``dpbsv``
    takes without a copy). The diagonal blocks' upper triangles are left out."""
    kd = 2 * d - 1
    a, b = np.meshgrid(np.arange(d), np.arange(d), indexing="ij")
    lower = a >= b
    block = np.arange(m)[:, None] * d
    sub = np.arange(m - 1)[:, None] * d
    rows = np.concatenate([(block + a[lower]).ravel(), (sub + d + a.ravel()).ravel()])
    cols = np.concatenate([(block + b[lower]).ravel(), (sub + b.ravel()).ravel()])
    flat = cols * (kd + 1) + (rows - cols)
    order = np.concatenate(
        [
            (np.arange(m)[:, None] * d * d + (a * d + b)[lower]).ravel(),
            m * d * d + np.arange((m - 1) * d * d),
        ]
    )
    flat.setflags(write=False)
    order.setflags(write=False)
    return flat, order, (m * d, kd + 1)
