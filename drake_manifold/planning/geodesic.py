"""Geodesic paths on a learnt skill manifold (docs/DESIGN.md §2.3, paper §2.2).

A tangent model ``H(q)`` (any object with the :class:`TangentField` methods, e.g. the LSML
model) gives, at every joint-space point ``q`` (D,), a (D, d) matrix whose columns span the
manifold's tangent space there. This module plans on that model without the optimiser:

* :meth:`GeodesicPlanner.plan` — pose → pose. The path ``q_1 … q_n`` (endpoints fixed) is
  pulled onto the manifold and shortened. It is the paper's fixed point, solved by Newton's
  method instead of gradient descent. At every interior via point ``q_j``

  - the component of ``∇_j err_M`` *normal* to the manifold vanishes, with
    ``err_M = Σ_i ‖(I - P_H(q̄_i)) (q_{i+1} - q_i)‖²`` (``q̄_i`` the segment's midpoint,
    ``P_H`` the orthogonal projector onto span H): the segments lie in the tangent spaces
    at their midpoints;
  - the component of ``∇_j ½Σ‖q_{i+1} - q_i‖²`` *parallel* to the manifold vanishes: the
    path is as short as the manifold lets it be, and the points are equally spaced.

  With an exact (integrable) tangent field the first condition drives ``err_M`` to zero
  (rounding level), so the result is the discrete geodesic. A learnt field is never exactly
  integrable; then this formulation settles on the least-squares compromise instead of
  bending the path to force every segment exactly into its tangent space (an
  equality-constrained optimum can only do that by exploiting the field's
  non-integrability, i.e. by making detours).

* :meth:`GeodesicPlanner.reach_task_goal` — pose → task-space goal:
  ``q ← q + H(q) (J(q) H(q))⁺ (x - f(q))`` integrated with RK4 along the straight task-space
  line, then Newton-corrected.

Newton iteration. Unknowns are the (n-2)·D interior coordinates; each iteration makes ONE
batched field evaluation (midpoints and via points stacked): the field's optional
``tangent_basis_and_jacobian(Q, n_jacobian)`` when it has one (the LSML model does: H and
dH from one feature evaluation), else one call each to ``tangent_basis`` and
``tangent_basis_jacobian``. It forms the block-tridiagonal Jacobian with batched numpy and
solves it with LAPACK's banded LU (``dgbtrf``/``dgbtrs``; the band pattern is cached per
(n, D)). Only first derivatives of ``H`` are used (the dropped terms are proportional to
err_M's residual and vanish at an exact solution), so the convergence is quadratic for
exact fields and fast-linear for inconsistent learnt ones. Near convergence the
factorisation is reused. How the arithmetic is arranged for speed: docs/DESIGN.md §2.3.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np
from scipy.linalg import lapack

from drake_manifold.errors import InputError, as_array

if TYPE_CHECKING:  # pydrake is heavy to import; only as_trajectory needs it
    from collections.abc import Callable

    from pydrake.trajectories import PiecewisePolynomial

# Chord steps (reusing the factorised Jacobian) are allowed while the path has moved less
# than this times max(1, |q_end - q_start|) since the factorisation.
_REUSE_RADIUS = 1e-3
# reach_task_goal accepts an RK4 step when its embedded error estimate is below this fraction
# of the step's length.
_RK_RTOL = 1e-5
# A solved path's segments may differ in length by at most this fraction of their median
# (a fixed point has equally spaced via points up to the curvature's O(h²)): a longer one
# tunnels across the manifold between two branches near the cut locus.
_SPACING_RTOL = 0.25

_ADJUGATE_SIGNS = np.array([[1.0, -1.0], [-1.0, 1.0]])

__all__ = [
    "GeodesicPlanner",
    "GeodesicResult",
    "TangentField",
    "TaskGoalResult",
    "manifold_residual",
    "path_length",
]


@runtime_checkable
class TangentField(Protocol):
    """What the planner needs from a tangent-space model H(q) of a d-dimensional manifold."""

    def tangent_basis(self, Q: np.ndarray) -> np.ndarray:
        """(N, D) points → (N, D, d): columns span the tangent space; not orthonormal in general."""
        ...

    def tangent_basis_jacobian(self, Q: np.ndarray) -> np.ndarray:
        """(N, D) points → (N, D, d, D): ``dH[n, a, k] / dq[n, b]``."""
        ...


# --------------------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------------------


@dataclass
class GeodesicResult:
    """A planned path on the manifold.

    Attributes:
        path: (n, D) via points; the first and last rows are exactly the given endpoints.
            Joint units (radians).
        length: Σ of the Euclidean segment lengths, joint units.
        iterations: Newton iterations spent (over all initialisation attempts).
        converged: True when a Newton step fell below ``tol · max(1, ‖q_end - q_start‖)``
            before the iteration cap. False otherwise; ``path`` is then the last finite
            iterate (never NaN) and still has the exact endpoints. Converged means the fixed
            point was found with equally spaced via points (segment lengths within 25 % of
            their median; otherwise a segment tunnels across the manifold, e.g. near the cut
            locus), not that the field is consistent: check ``manifold_residual``.
        manifold_residual: max over segments of ``‖(I - P_H(q̄_i)) Δ_i‖ / ‖Δ_i‖``: the sine of
            the angle between a segment and the tangent space at its midpoint. Rounding level
            (~1e-15) for the sphere and for flat manifolds; O(h²) on other curved exact fields
            (the midpoint rule's own error, h the segment length); for a learnt field it
            measures how inconsistent the field is between the two endpoints.
        solve_time_s: wall-clock time of the whole ``plan`` call, seconds.
        reason: why ``converged`` is False (``""`` when converged).
    """

    path: np.ndarray
    length: float
    iterations: int
    converged: bool
    manifold_residual: float
    solve_time_s: float
    reason: str = ""

    def as_trajectory(
        self, duration: float, start_time: float = 0.0, kind: str = "cubic"
    ) -> PiecewisePolynomial:
        """The path as a timed Drake trajectory, time proportional to arc length.

        Break ``i`` is at ``start_time + duration · s_i / length`` (``s_i`` the arc length to
        via point ``i``), so a constant-speed traversal of the polyline is the time law.

        Args:
            duration: total time, seconds, > 0.
            start_time: time of the first via point, seconds.
            kind: ``"cubic"`` (default): C² cubic spline through the via points with zero
                velocity at both ends (starts and stops at rest; speed ramps up over the first
                and last segment). ``"pchip"``: Drake's ``CubicShapePreserving`` (C¹, no
                overshoot between via points), also with zero end velocities.
                ``"linear"``: first-order hold (exactly the polyline).

        Returns:
            ``PiecewisePolynomial`` with D rows, defined on ``[start_time, start_time + duration]``,
            that passes through every via point at its break.
        """
        from pydrake.trajectories import PiecewisePolynomial

        duration = float(duration)
        start_time = float(start_time)
        if not np.isfinite(duration) or duration <= 0.0:
            raise InputError(f"duration must be a positive number of seconds, got {duration}")
        if not np.isfinite(start_time):
            raise InputError(f"start_time must be finite, got {start_time}")
        path = np.asarray(self.path, dtype=float)
        seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
        total = float(seg.sum())
        if total <= 0.0:
            # Constant path: any increasing breaks will do; keep them uniform.
            weights = np.ones_like(seg)
        else:
            # Drake needs strictly increasing breaks, so a zero-length segment gets a sliver.
            weights = np.maximum(seg, 1e-12 * total)
        breaks = start_time + duration * np.concatenate([[0.0], np.cumsum(weights)]) / weights.sum()
        breaks[-1] = start_time + duration  # exact end time despite rounding
        samples = path.T.copy()  # Drake wants one column per sample
        zero = np.zeros((path.shape[1], 1))
        if kind == "cubic":
            return PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
                breaks, samples, zero, zero
            )
        if kind == "pchip":
            return PiecewisePolynomial.CubicShapePreserving(breaks, samples, True)
        if kind == "linear":
            return PiecewisePolynomial.FirstOrderHold(breaks, samples)
        raise InputError(f"kind must be 'cubic', 'pchip' or 'linear', got {kind!r}")


@dataclass
class TaskGoalResult:
    """A pose on the manifold for a task-space goal.

    Attributes:
        pose: (D,) the final pose (radians).
        task_error: ``‖f(pose) - x_goal‖`` in task units (e.g. metres).
        iterations: Newton-correction iterations after the RK4 integration.
        converged: True when ``task_error <= tol``.
        poses: (k, D) the poses along the way: ``poses[0]`` is ``q_start``, then one row per
            RK4 step, then one row per accepted Newton correction; ``poses[-1]`` is ``pose``.
        solve_time_s: wall-clock time, seconds.
    """

    pose: np.ndarray
    task_error: float
    iterations: int
    converged: bool
    poses: np.ndarray
    solve_time_s: float


# --------------------------------------------------------------------------------------
# Module functions
# --------------------------------------------------------------------------------------


def path_length(path: np.ndarray) -> float:
    """Σ of the Euclidean segment lengths of a (n, D) polyline, in its units."""
    path = as_array(path, "path", (None, None))
    if path.shape[0] < 2:
        return 0.0
    return _length(path)


def _length(path: np.ndarray) -> float:
    """path_length of a checked (n >= 2, D) float array (the planner's own results)."""
    return float(np.linalg.norm(path[1:] - path[:-1], axis=1).sum())


def manifold_residual(field: TangentField, path: np.ndarray) -> float:
    """How far a polyline leaves the tangent field: max over segments of ``sin`` of its angle
    to the tangent space at its midpoint, ``‖(I - P_H(q̄_i)) Δ_i‖ / ‖Δ_i‖`` (dimensionless).

    Zero-length segments are skipped. ``path`` is (n, D) with n ≥ 2. Uses an SVD-based
    projector, so it also works where the basis is badly conditioned.
    """
    path = as_array(path, "path", (None, None))
    if path.shape[0] < 2:
        raise InputError(f"path must have at least 2 rows, got {path.shape[0]}")
    delta = np.diff(path, axis=0)
    norms = np.linalg.norm(delta, axis=1)
    keep = norms > 0.0
    if not np.any(keep):
        return 0.0
    mids = 0.5 * (path[1:] + path[:-1])[keep]
    H = _call_basis(field, mids, path.shape[1])
    # Orthonormal basis of span H from the SVD; rank decided relative to the largest value.
    U, s, _ = np.linalg.svd(H, full_matrices=False)
    rank_ok = s > s[:, :1] * 1e-12
    U = U * rank_ok[:, None, :]
    dk = delta[keep]
    normal = dk - np.einsum("nak,nk->na", U, np.einsum("nak,na->nk", U, dk))
    return float(np.max(np.linalg.norm(normal, axis=1) / norms[keep]))


# --------------------------------------------------------------------------------------
# Field evaluation helpers
# --------------------------------------------------------------------------------------


class _FieldNotFinite(Exception):
    """The field returned NaN/inf or a singular basis at some iterate (handled internally)."""


def _call_basis(field: TangentField, Z: np.ndarray, D: int) -> np.ndarray:
    H = np.asarray(field.tangent_basis(Z), dtype=float)
    _check_basis(H, Z.shape[0], D)
    return H


def _check_basis(H: np.ndarray, N: int, D: int) -> None:
    if H.ndim != 3 or H.shape[:2] != (N, D) or not 1 <= H.shape[2] < D:
        raise InputError(
            f"field.tangent_basis must return shape (N, {D}, d) with 1 <= d < {D} for "
            f"{N} points, got {H.shape}"
        )


def _call_jacobian(field: TangentField, Z: np.ndarray, D: int, d: int) -> np.ndarray:
    dH = np.asarray(field.tangent_basis_jacobian(Z), dtype=float)
    if dH.shape != (Z.shape[0], D, d, D):
        raise InputError(
            f"field.tangent_basis_jacobian must return shape ({Z.shape[0]}, {D}, {d}, {D}), "
            f"got {dH.shape}"
        )
    return dH


def _projector_parts(H: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(N, D, d) bases → pseudo-inverses H⁺ (N, d, D), projectors P = H H⁺ and normal
    projectors I - P (both (N, D, D)).

    Raises :class:`_FieldNotFinite` where a basis has lost rank (or is not finite).
    """
    Ht = np.ascontiguousarray(H.transpose(0, 2, 1))  # batched products run faster on it
    Hp = _gram_inverse(Ht @ H) @ Ht
    P = H @ Hp
    return Hp, P, _identity(H.shape[1]) - P


def _gram_inverse(gram: np.ndarray) -> np.ndarray:
    """Inverses of (N, d, d) symmetric Gram matrices HᵀH.

    d ≤ 2 in closed form (the adjugate over the determinant: a few array operations, where
    LAPACK's batched inverse costs tens of microseconds in call overhead alone at N ~ 60);
    larger d by ``np.linalg.inv``. A determinant that is not positive (a basis that lost
    rank, or NaN) raises :class:`_FieldNotFinite`.
    """
    d = gram.shape[1]
    if d == 1:
        det = gram[:, 0, 0]
        if not (det > 0.0).all():
            raise _FieldNotFinite("tangent basis lost rank")
        return 1.0 / gram
    if d == 2:
        g00, g01, g11 = gram[:, 0, 0], gram[:, 0, 1], gram[:, 1, 1]
        det = g00 * g11 - g01 * g01
        if not (det > 0.0).all():
            raise _FieldNotFinite("tangent basis lost rank")
        inv = gram[:, ::-1, ::-1] * _ADJUGATE_SIGNS  # [[g11, -g10], [-g01, g00]]
        inv /= det[:, None, None]
        return inv
    try:
        return np.linalg.inv(gram)
    except np.linalg.LinAlgError as exc:
        raise _FieldNotFinite("tangent basis lost rank") from exc


def _contract_rows(dHt: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``out[n, b, k] = Σ_a v[n, a] dHt[n, b, a, k]`` for dHt (N, D, D, d), v (N, D).

    As one batched (D, D·d) @ (D·d, d) product with the block matrix v ⊗ I_d: broadcasting a
    row vector against dHt instead costs N·D tiny products (slow at D ~ 20).
    """
    N, D, _, d = dHt.shape
    kron = (v[:, :, None, None] * _identity(d)).reshape(N, D * d, d)
    return dHt.reshape(N, D, D * d) @ kron


@lru_cache(maxsize=16)
def _identity(D: int) -> np.ndarray:
    """Read-only D × D identity (the hot loop must not allocate one per call)."""
    eye = np.eye(D)
    eye.setflags(write=False)
    return eye


class _Segments:
    """The segments of one linearised path: r_i = (I - P̄_i) Δ_i, Δ_i, I - P̄_i and Cᵀ_i.

    Enough for the path's manifold residual, and for the residual after a final Newton step
    below the tolerance without another field call (see :meth:`residual_after`).
    """

    __slots__ = ("Ct", "IP", "delta", "r")

    def __init__(self, r: np.ndarray, delta: np.ndarray, IP: np.ndarray, Ct: np.ndarray):
        self.r, self.delta, self.IP, self.Ct = r, delta, IP, Ct

    def residual(self) -> float:
        """max_i ‖r_i‖ / ‖Δ_i‖ (see :attr:`GeodesicResult.manifold_residual`)."""
        return _max_ratio(self.r, self.delta)

    def residual_after(self, step: np.ndarray) -> float:
        """The residual once the interior via points moved by ``step`` (m, D).

        r is updated with its exact first derivatives, dr_i = (I-P̄_i)(s_{i+1} - s_i)
        - C_i (s_{i+1} + s_i): the error is O(‖step‖²), i.e. ~1e-20 after a step below the
        Newton tolerance, far below the rounding of r itself.
        """
        full = np.zeros((step.shape[0] + 2, step.shape[1]))
        full[1:-1] = step
        ds = full[1:] - full[:-1]
        ss = full[1:] + full[:-1]
        r = self.r + (self.IP @ ds[:, :, None])[..., 0] - (ss[:, None, :] @ self.Ct)[:, 0, :]
        return _max_ratio(r, self.delta + ds)


@lru_cache(maxsize=64)
def _line_weights(n: int) -> tuple[np.ndarray, np.ndarray]:
    """``t = linspace(0, 1, n)`` and ``1 - t`` as read-only (n, 1) columns."""
    t = np.linspace(0.0, 1.0, n)[:, None]
    one_minus_t = 1.0 - t
    t.setflags(write=False)
    one_minus_t.setflags(write=False)
    return t, one_minus_t


@lru_cache(maxsize=64)
def _path_operator(n: int) -> np.ndarray:
    """(4n - 7, n) matrix that maps a path Q (n, D) to its stacked linear pieces.

    Rows: the n - 1 segment midpoints ½(q_i + q_{i+1}), the n - 2 interior via points, the
    n - 1 segments Δ_i = q_{i+1} - q_i, the same halved, and the n - 2 second differences
    g_j = 2q_j - q_{j-1} - q_{j+1}: one matrix product instead of a dozen small array
    operations per linearisation. The weights are powers of two, so the midpoints, Δ and ½Δ
    are exactly the elementwise values.
    """
    S, m = n - 1, n - 2
    L = np.zeros((3 * S + 2 * m, n))
    i, j = np.arange(S), np.arange(m)
    L[i, i] = L[i, i + 1] = 0.5
    L[S + j, j + 1] = 1.0
    L[S + m + i, i], L[S + m + i, i + 1] = -1.0, 1.0
    L[2 * S + m + i, i], L[2 * S + m + i, i + 1] = -0.5, 0.5
    L[3 * S + m + j, j], L[3 * S + m + j, j + 1], L[3 * S + m + j, j + 2] = -1.0, 2.0, -1.0
    L.setflags(write=False)
    return L


@lru_cache(maxsize=64)
def _band_pattern(m: int, D: int) -> tuple[np.ndarray, int, tuple[int, int]]:
    """Flat indices into LAPACK band storage for the block-tridiagonal Jacobian.

    Built once per (number of interior points m, D) and cached: the hot loop then scatters
    the stacked blocks ``[diag (m), upper (m-1), lower (m-1)]`` with one fancy assignment.
    dgbtrf storage: ``A[i, j]`` lives at ``ab[kl + ku + i - j, j]`` with ``kl = ku = 2D - 1``.
    The indices address the C-ordered transpose ``abT`` of shape (N, 3k + 1), so that
    ``abT.T`` is the Fortran-ordered ``ab`` LAPACK takes without a copy.
    """
    N = m * D
    k = 2 * D - 1
    a = np.arange(D)
    rows_in, cols_in = np.meshgrid(a, a, indexing="ij")
    blocks = [np.arange(m), np.arange(m - 1), np.arange(m - 1)]
    row_off = [blocks[0], blocks[1], blocks[2] + 1]
    col_off = [blocks[0], blocks[1] + 1, blocks[2]]
    idx = []
    for ro, co in zip(row_off, col_off, strict=True):
        i = ro[:, None, None] * D + rows_in[None]
        j = co[:, None, None] * D + cols_in[None]
        idx.append((j * (3 * k + 1) + 2 * k + i - j).ravel())
    flat = np.concatenate(idx)
    flat.setflags(write=False)
    return flat, k, (N, 3 * k + 1)


# --------------------------------------------------------------------------------------
# The planner
# --------------------------------------------------------------------------------------


class GeodesicPlanner:
    """Plans geodesics on the manifold described by a :class:`TangentField`.

    Args:
        field: the tangent model; ``tangent_basis`` (N, D) → (N, D, d) and
            ``tangent_basis_jacobian`` (N, D) → (N, D, d, D).
        n_via: number of via points of a planned path, endpoints included (≥ 3).
        max_iter: Newton iteration cap per initialisation attempt.
        tol: convergence tolerance: the Newton step (∞-norm) must fall below
            ``tol · max(1, ‖q_end - q_start‖)`` (joint units).
        init: initial path. ``"linear"``: straight line between the endpoints (fastest; the
            Newton iteration pulls it onto the manifold). ``"march"``: walk from ``q_start``
            towards ``q_end`` along the tangent projection of ``q_end - q`` (follows the
            manifold; costs 2(n-2) single-point field calls). ``"auto"`` (default): linear,
            and if that does not converge, march and solve again.
        max_backtracks: step halvings tried when a Newton step does not reduce the residual.

    Callers should know:
        * Both endpoints must lie on the manifold (in the field's region of support). If the
          field cannot connect them exactly (a learnt field never is exactly integrable), the
          result is still a converged, short path, and ``manifold_residual`` tells how far its
          segments are from the tangent spaces.
        * ``converged`` False is reported, never raised; the path is then the best finite
          iterate. Non-finite field values on every initial path raise :class:`InputError`.
        * Time is dominated by one evaluation of the basis and its Jacobian on
          2n - 3 points per iteration (3-5 iterations from a straight-line start), plus a
          banded solve of size (n-2)·D. Pass the previous path as ``initial_path`` when
          re-planning nearby.
        * The planner keeps no state between calls except a cache of index patterns, so one
          instance can be shared.
    """

    def __init__(
        self,
        field: TangentField,
        n_via: int = 30,
        max_iter: int = 50,
        tol: float = 1e-10,
        init: str = "auto",
        max_backtracks: int = 12,
    ) -> None:
        if not (
            callable(getattr(field, "tangent_basis", None))
            and callable(getattr(field, "tangent_basis_jacobian", None))
        ):
            raise InputError(
                "field must provide tangent_basis(Q) and tangent_basis_jacobian(Q) "
                f"(the TangentField protocol), got {type(field).__name__}"
            )
        self.field = field
        # Optional fast path of a field (the LSML model has it): H and dH from one call.
        fused = getattr(field, "tangent_basis_and_jacobian", None)
        self._fused = fused if callable(fused) else None
        self.n_via = _check_int(n_via, "n_via", minimum=3)
        self.max_iter = _check_int(max_iter, "max_iter", minimum=1)
        self.tol = _check_positive(tol, "tol")
        if init not in ("auto", "linear", "march"):
            raise InputError(f"init must be 'auto', 'linear' or 'march', got {init!r}")
        self.init = init
        self.max_backtracks = _check_int(max_backtracks, "max_backtracks", minimum=0)

    # ---------------------------------------------------------------- pose -> pose
    def plan(
        self,
        q_start: np.ndarray,
        q_end: np.ndarray,
        initial_path: np.ndarray | None = None,
    ) -> GeodesicResult:
        """Geodesic from ``q_start`` to ``q_end`` (both (D,), radians), endpoints fixed.

        Args:
            q_start, q_end: (D,) endpoint poses, which should lie on the manifold.
            initial_path: optional (k, D) warm start, k ≥ 2 (e.g. a previous result's path).
                It is resampled by arc length to ``n_via`` points if k differs, and its first
                and last rows are replaced by ``q_start`` and ``q_end``. If it does not
                converge, a marching start is tried too (unless ``init="linear"``).

        Returns:
            :class:`GeodesicResult` with ``n_via`` via points. Coincident endpoints give the
            constant path (converged, length 0). Raises :class:`InputError` on bad shapes or
            non-finite input, when the field returns wrong shapes, or when it returns NaN/inf
            (or a rank-deficient basis) on every initial path tried.
        """
        t0 = time.perf_counter()
        q_start = as_array(q_start, "q_start", (None,))
        D = q_start.shape[0]
        if D < 2:
            raise InputError(f"q_start must have at least 2 coordinates, got {D}")
        q_end = as_array(q_end, "q_end", (D,))
        n = self.n_via
        scale = max(1.0, float(np.linalg.norm(q_end - q_start)))

        if initial_path is not None:
            initial_path = as_array(initial_path, "initial_path", (None, D))
            if initial_path.shape[0] < 2:
                raise InputError(
                    f"initial_path must have at least 2 rows, got {initial_path.shape[0]}"
                )

        if np.array_equal(q_start, q_end):
            path = np.repeat(q_start[None], n, axis=0)
            return GeodesicResult(path, 0.0, 0, True, 0.0, time.perf_counter() - t0)

        attempts: list[str]
        if initial_path is not None:
            attempts = ["given", "march"] if self.init != "linear" else ["given"]
        elif self.init == "auto":
            attempts = ["linear", "march"]
        else:
            attempts = [self.init]

        best: tuple | None = None  # (|F|, path, conv, resid, reason)
        total_iter = 0
        first_error: Exception | None = None
        for attempt in attempts:
            try:
                Q0 = self._initial_path(attempt, q_start, q_end, n, D, initial_path)
                Q, conv, fnorm, resid, iters = self._solve(Q0, D, scale)
            except _FieldNotFinite as exc:
                first_error = first_error or exc
                continue
            total_iter += iters
            reason = "" if conv else f"no fixed point within {self.max_iter} Newton iterations"
            if conv:
                reason = _spacing_violation(Q)
                conv = not reason
            if best is None or (conv and not best[2]) or (conv == best[2] and fnorm < best[0]):
                best = (fnorm, Q, conv, resid, reason)
            if conv:
                break
        if best is None:
            raise InputError(
                "the tangent field returned NaN/inf or a rank-deficient basis on every initial "
                f"path between q_start and q_end ({first_error}); are the endpoints inside the "
                "field's region of support?"
            )
        _, Q, conv, resid, reason = best
        return GeodesicResult(
            path=Q,
            length=_length(Q),
            iterations=total_iter,
            converged=conv,
            manifold_residual=resid,
            solve_time_s=time.perf_counter() - t0,
            reason=reason,
        )

    def _initial_path(self, kind, q_start, q_end, n, D, initial_path):
        if kind == "given":
            Q = _resample(initial_path, n)
        elif kind == "linear":
            t, one_minus_t = _line_weights(n)
            Q = one_minus_t * q_start + t * q_end
        else:
            Q = self._march(q_start, q_end, n, D)
        Q[0] = q_start
        Q[-1] = q_end
        return Q

    def _march(self, q_start, q_end, n, D):
        """Walk along the manifold towards q_end: midpoint-rule steps along P_H (q_end - q).

        Each step covers 1/(steps left) of the remaining straight distance, so the walk
        re-aims at q_end every step and the last segment absorbs the accumulated drift.
        """
        Q = np.empty((n, D))
        Q[0] = q_start
        q = q_start.copy()

        dist = float(np.linalg.norm(q_end - q_start))

        def direction(p):
            H = _call_basis(self.field, p[None], D)
            if not np.all(np.isfinite(H)):
                raise _FieldNotFinite("tangent basis not finite during the march")
            IP = _projector_parts(H)[2]
            to_go = q_end - p
            v = to_go - IP[0] @ to_go
            nv = np.linalg.norm(v)
            if nv > 1e-14 * dist:
                return v / nv
            # Tangent projection vanishing: q_end lies straight "above" p; aim directly.
            nt = np.linalg.norm(to_go)
            return to_go / nt if nt > 0.0 else np.zeros_like(p)

        for k in range(1, n - 1):
            step = np.linalg.norm(q_end - q) / (n - k)
            half = q + 0.5 * step * direction(q)
            q = q + step * direction(half)
            Q[k] = q
        Q[-1] = q_end
        return Q

    def _solve(self, Q, D, scale):
        """Damped Newton on the fixed-point equations. Returns (Q, converged, |F|, resid, it).

        Near convergence the banded LU of the last Jacobian is reused (chord steps) while the
        path has moved less than ``_REUSE_RADIUS · scale`` since it was factorised and each
        chord step still contracts well; a chord step then needs only the residual F, not
        the Jacobian, which saves most of an iteration's cost.
        """
        n = Q.shape[0]
        m = n - 2
        idx, k, ab_shape = _band_pattern(m, D)
        F, blocks, seg = self._linearise(Q, D, True)  # _FieldNotFinite: unusable start
        fnorm = float(np.abs(F).max())
        thresh = self.tol * scale
        radius = _REUSE_RADIUS * scale
        lu = piv = None
        moved = np.inf  # distance moved since the factorisation in use
        stale = False
        it = 0
        while it < self.max_iter:
            it += 1
            chord = lu is not None and moved <= radius and not stale
            if not chord:
                if blocks is None:
                    F, blocks, seg = self._linearise(Q, D, True)
                abT = np.zeros(ab_shape)
                abT.ravel()[idx] = blocks
                lu, piv, info = lapack.dgbtrf(abT.T, k, k, overwrite_ab=True)
                if info != 0:
                    break  # singular Jacobian: report the last iterate, not converged
                moved = 0.0
                stale = False
            step, info = lapack.dgbtrs(lu, k, k, -F.reshape(-1, 1), piv)
            step = step.reshape(m, D)
            step_norm = float(np.abs(step).max())  # NaN if the step is not finite
            if info != 0 or not math.isfinite(step_norm):
                break
            if step_norm <= thresh:
                # A step below tolerance: the fixed point is reached to rounding. Take it and
                # skip a whole re-linearisation; only the manifold residual is refreshed.
                Q = Q.copy()
                Q[1:-1] += step
                return Q, True, fnorm, seg.residual_after(step), it
            # The Jacobian at the new point is needed unless the next step can be a chord step.
            need_jac = moved + step_norm > radius
            alpha = 1.0
            accepted = False
            for _ in range(self.max_backtracks + 1):
                Q_try = Q.copy()
                Q_try[1:-1] += alpha * step
                try:
                    F_try, blocks_try, seg_try = self._linearise(Q_try, D, need_jac)
                    f_try = float(np.abs(F_try).max())
                except _FieldNotFinite:
                    f_try = np.inf  # stepped outside the field's domain: shorten the step
                # Accept any decrease (or a residual already at the tolerance).
                if f_try < fnorm or f_try <= thresh:
                    accepted = True
                    break
                if chord:
                    break  # a failing chord step: refactorise rather than shorten it
                alpha *= 0.5
            if not accepted:
                if chord:
                    stale = True
                    continue
                break
            if chord and f_try > 0.25 * fnorm:
                stale = True  # slow contraction with the old Jacobian: refactorise next time
            Q, F, blocks, seg = Q_try, F_try, blocks_try, seg_try
            fnorm = f_try
            moved += alpha * step_norm
        return Q, False, fnorm, seg.residual(), it

    def _basis_and_jacobian(self, Z, D, n_jac):
        """H (N, D, d) at the points Z (N, D) and dH (n_jac, D, d, D) at the first n_jac.

        One call of the field's ``tangent_basis_and_jacobian`` when it has one (the LSML
        model: one feature evaluation for both), else one call of each protocol method.
        """
        if self._fused is not None:
            H, dH = self._fused(Z, n_jac)
            H, dH = np.asarray(H, dtype=float), np.asarray(dH, dtype=float)
            _check_basis(H, Z.shape[0], D)
        else:
            H = _call_basis(self.field, Z, D)
            dH = _call_jacobian(self.field, Z[:n_jac], D, H.shape[2])
        if dH.shape != (n_jac, D, H.shape[2], D):
            raise InputError(
                f"the field's basis Jacobian must have shape ({n_jac}, {D}, {H.shape[2]}, {D}), "
                f"got {dH.shape}"
            )
        return H, dH

    def _linearise(self, Q, D, jacobian):
        """Fixed-point residual F (m, D), stacked Jacobian blocks, and the segments' state.

        With ``jacobian`` False the blocks are None and the tangent-basis Jacobian is only
        evaluated at the midpoints (F needs it there, the via-point part only for K).

        F_j = ∇_j ½err_M + P_j (g_j - ∇_j ½err_M), g_j = 2q_j - q_{j-1} - q_{j+1}: the normal
        part is the normal part of the err_M gradient, the tangent part is the tangent part of
        the length gradient. The Jacobian uses Gauss-Newton for err_M (terms ∝ residual
        times second derivatives of H dropped: they vanish at an exact solution) and the exact
        derivative of the projector P_j. The algebra below is arranged to use as few batched
        (N, D, D) products as possible (they dominate the cost for D ~ 20) and as few numpy
        calls as possible (their overhead dominates for D ~ 3). Contractions of dH use its
        (n, b, a, k) transpose, the layout the LSML model computes.
        """
        n = Q.shape[0]
        S = n - 1
        m = n - 2
        # Midpoints and via points (the field's points), Δ_i, ½Δ_i and g_j in one product.
        Y = _path_operator(n) @ Q
        Z, delta, half_delta, g = Y[: S + m], Y[S + m : 2 * S + m], Y[2 * S + m : 3 * S + m], Y[-m:]
        H, dH = self._basis_and_jacobian(Z, D, S + m if jacobian else S)
        d = H.shape[2]
        Hp, P, IP = _projector_parts(H)
        dHt = dH.transpose(0, 3, 1, 2)  # dHt[n, b, a, k] = dH[n, a, k, b]

        # --- segments: r_i = (I - P̄_i) Δ_i and its exact Jacobian (first derivatives of H).
        Hps, IPs, dHts = Hp[:S], IP[:S], dHt[:S]
        half_eps = Hps @ half_delta[:, :, None]  # ½ε_i = H̄⁺ Δ_i / 2, (S, d, 1)
        r = (IPs @ delta[:, :, None])[..., 0]
        # ½Gᵀ, G = d(H ε)/dq̄ at fixed ε
        half_Gt = (dHts.reshape(S, D * D, d) @ half_eps).reshape(S, D, D)
        MrT = _contract_rows(dHts, r)  # Mrᵀ (S, D, d), Mr = Σ_a r_a dH[a]
        # dr/dq̄ = -(I-P̄) G - H̄⁺ᵀ Mr; each segment end moves q̄ by half, so with
        # C = ½((I-P̄) G + H̄⁺ᵀ Mr): dr/dq_{i+1} = (I-P̄) - C, dr/dq_i = -(I-P̄) - C.
        # Built as Cᵀ = V + ½ Mrᵀ H̄⁺ with V = ½ Gᵀ (I-P̄) = ((I-P̄) C)ᵀ (because (I-P̄) H̄⁺ᵀ = 0).
        V = half_Gt @ IPs
        Ct = MrT @ Hps
        Ct *= 0.5
        Ct += V
        Ctr = (Ct @ r[:, :, None])[..., 0]  # Cᵀ r
        gM = r[:-1] - r[1:] - Ctr[:-1] - Ctr[1:]  # Jpᵀ r from segment j-1, Jmᵀ r from j

        # --- via points: F = g - (I-P) x with x = g - gM, i.e. gM + P (g - gM).
        IPp = IP[S:]
        x = g - gM
        F = g - (IPp @ x[:, :, None])[..., 0]
        if not math.isfinite(float(F.sum())):  # NaN/inf anywhere in H or dH ends up in F
            raise _FieldNotFinite("tangent field returned NaN/inf")
        seg = _Segments(r, delta, IPs, Ct)
        if not jacobian:
            return F, None, seg

        # Gauss-Newton pieces of ½ err_M: JpᵀJp, JmᵀJm, JmᵀJp (Jp = dr/dq_{i+1}, Jm = dr/dq_i).
        C = np.ascontiguousarray(Ct.transpose(0, 2, 1))
        U = C.transpose(0, 2, 1) @ C  # CᵀC (faster with the transposed operand first)
        Vt = V.transpose(0, 2, 1)  # (I-P̄) C
        Hup = U[1:-1] - IPs[1:-1]  # block (j, j+1) = -(I-P̄) + (I-P̄)C - Cᵀ(I-P̄) + CᵀC
        Hup += Vt[1:-1]
        Hup -= V[1:-1]
        U += IPs
        X = V + Vt
        Hdiag = U[:-1] - X[:-1]
        Hdiag += U[1:]
        Hdiag += X[1:]

        # --- via-point rows of the Jacobian.
        Hpp, dHtp, Pp = Hp[S:], dHt[S:], P[S:]
        # Exact projector derivative: (dP[v]) x = (I-P) A v + H⁺ᵀ B v.
        a = Hpp @ x[:, :, None]  # (m, d, 1)
        b = g - F  # = (I-P) x
        At = (dHtp.reshape(m, D * D, d) @ a).reshape(m, D, D)  # Aᵀ
        BT = _contract_rows(dHtp, b)  # Bᵀ (m, D, d)
        # K_jj = (I-P_j)(Hdiag + A) + 2 P_j + H⁺ᵀ B; K_j,j±1 = (I-P_j) H_j,j±1 - P_j.
        # Written straight into one buffer in the band pattern's order (diag, upper, lower):
        # concatenating (N, D, D) temporaries cost more than the products themselves.
        blocks = np.empty((3 * m - 2, D, D))
        Kd, Ku, Kl = blocks[:m], blocks[m : 2 * m - 1], blocks[2 * m - 1 :]
        Hdiag += At.transpose(0, 2, 1)
        np.matmul(IPp, Hdiag, out=Kd)
        Kd += (BT @ Hpp).transpose(0, 2, 1)
        Pp2 = Pp + Pp
        Kd += Pp2
        np.matmul(IPp[:-1], Hup, out=Ku)
        Ku -= Pp[:-1]
        np.matmul(Hup, IPp[1:], out=Kl.transpose(0, 2, 1))  # (I-P) Hupᵀ = (Hup (I-P))ᵀ
        Kl -= Pp[1:]
        return F, blocks.reshape(-1), seg

    # ---------------------------------------------------------------- pose -> task goal
    def reach_task_goal(
        self,
        q_start: np.ndarray,
        x_goal: np.ndarray,
        task_map: Callable[[np.ndarray], np.ndarray],
        task_jacobian: Callable[[np.ndarray], np.ndarray],
        n_substeps: int = 20,
        tol: float = 1e-10,
        max_iter: int = 20,
    ) -> TaskGoalResult:
        """A pose on the manifold whose task value is ``x_goal``, without the optimiser.

        Moves along the manifold with ``dq/ds = H(q) (J(q) H(q))⁺ (x_goal - f(q_start))``,
        s ∈ [0, 1], so that f(q) follows the straight task-space line, with classical RK4
        steps of at most ``1/n_substeps``; then Newton corrections
        ``q ← q + H(q) (J(q) H(q))⁺ (x_goal - f(q))`` until ``‖f(q) - x_goal‖ ≤ tol``.

        Step control: every RK4 step is checked with the free embedded estimate
        ``(h/6)‖k4 - k5‖`` (k5 = velocity at the new pose, reused as the next k1) and halved
        when it exceeds 1e-5 of the step length. This matters at the edge of the manifold's
        reach: there J H becomes singular, dq/ds blows up, and a fixed-step integrator would
        jump off the manifold while still landing f(q) on the line. If the step has to shrink
        below ``1/(4096 n_substeps)`` the goal is reported unreachable (no Newton phase). The
        Newton corrections are capped at the last step's length, because a pose that needs a
        large correction is not a refinement of the integration.

        Args:
            q_start: (D,) start pose on the manifold, radians.
            x_goal: (m,) task-space goal, task units.
            task_map: f, (D,) → (m,).
            task_jacobian: J = df/dq, (D,) → (m, D).
            n_substeps: number of RK4 steps over the line when none needs halving (≥ 1).
            tol: task-space tolerance of the Newton correction, task units.
            max_iter: Newton-correction iteration cap.

        Returns:
            :class:`TaskGoalResult`. When the goal cannot be reached (out of reach, task
            singularity, field leaves its support) ``converged`` is False and ``task_error``
            says how far off the returned pose (the last good one) is; nothing is raised.
            :class:`InputError` is raised for bad shapes, NaN, or a task map / Jacobian of
            the wrong shape.
        """
        t0 = time.perf_counter()
        q = as_array(q_start, "q_start", (None,)).copy()
        D = q.shape[0]
        x_goal = as_array(x_goal, "x_goal", (None,))
        n_substeps = _check_int(n_substeps, "n_substeps", minimum=1)
        max_iter = _check_int(max_iter, "max_iter", minimum=0)
        tol = _check_positive(tol, "tol")
        dx = x_goal.shape[0]

        def f(p):
            return _task_value(task_map, p, dx)

        def move(p, e):
            """H(p) (J(p) H(p))⁺ e: the smallest tangent move whose task change is e.

            Returns None where it is undefined (non-finite pose, basis or Jacobian)."""
            if not np.all(np.isfinite(p)):
                return None
            H = _call_basis(self.field, p[None], D)[0]
            JH = _task_jac(task_jacobian, p, dx, D) @ H
            if not np.all(np.isfinite(JH)):
                return None
            try:
                if JH.shape[0] == JH.shape[1]:
                    # The usual square case, cheaper than lstsq; near-singular J H gives a
                    # huge move, which the step control rejects.
                    coeff = np.linalg.solve(JH, e)
                else:
                    coeff = np.linalg.lstsq(JH, e, rcond=None)[0]
            except np.linalg.LinAlgError:
                return None
            v = H @ coeff
            return v if np.all(np.isfinite(v)) else None

        x0 = f(q)
        _task_jac(task_jacobian, q, dx, D)  # a wrong Jacobian shape raises InputError now
        delta = x_goal - x0
        poses = [q.copy()]
        h_max = 1.0 / n_substeps
        h_min = h_max / 4096.0
        h = h_max
        s = 0.0
        last_len = 0.0
        k1 = move(q, delta)
        reached = k1 is not None
        while reached and s < 1.0:
            h = min(h, 1.0 - s)
            k2 = move(q + 0.5 * h * k1, delta)
            k3 = None if k2 is None else move(q + 0.5 * h * k2, delta)
            k4 = None if k3 is None else move(q + h * k3, delta)
            q_new = k5 = None
            if k4 is not None:
                q_new = q + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
                k5 = move(q_new, delta)
            if k5 is not None:
                length = h * float(np.linalg.norm(k1))
                err = (h / 6.0) * float(np.linalg.norm(k4 - k5))
                if err <= _RK_RTOL * length or err == 0.0:
                    s = 1.0 if 1.0 - (s + h) < 1e-12 else s + h
                    q, k1, last_len = q_new, k5, length
                    poses.append(q.copy())
                    if err < _RK_RTOL * length / 32.0:
                        h = min(2.0 * h, h_max)  # error ∝ h⁴: doubling stays within bounds
                    continue
            h *= 0.5
            if h < h_min:
                reached = False  # the manifold does not carry the line further

        err_vec = x_goal - f(q)
        err = float(np.linalg.norm(err_vec))
        iterations = 0
        if reached:
            cap = max(last_len, 1e-12)
            while err > tol and iterations < max_iter:
                iterations += 1
                step = move(q, err_vec)
                if step is None:
                    break
                norm = float(np.linalg.norm(step))
                alpha = min(1.0, cap / norm) if norm > 0.0 else 1.0
                improved = False
                for _ in range(30):
                    q_try = q + alpha * step
                    e_try = x_goal - f(q_try)
                    n_try = float(np.linalg.norm(e_try))
                    if np.isfinite(n_try) and n_try < err:
                        improved = True
                        break
                    alpha *= 0.5
                if not improved:
                    break  # no descent along the manifold: goal unreachable from here
                q, err_vec, err = q_try, e_try, n_try
                poses.append(q.copy())
        return TaskGoalResult(
            pose=q,
            task_error=err,
            iterations=iterations,
            converged=bool(reached and err <= tol),
            poses=np.asarray(poses),
            solve_time_s=time.perf_counter() - t0,
        )


# --------------------------------------------------------------------------------------
# Small helpers
# --------------------------------------------------------------------------------------


def _task_value(task_map, q: np.ndarray, dx: int) -> np.ndarray:
    value = np.asarray(task_map(q), dtype=float)
    if value.shape != (dx,):
        raise InputError(f"task_map must return shape ({dx},) like x_goal, got {value.shape}")
    return value


def _task_jac(task_jacobian, q: np.ndarray, dx: int, D: int) -> np.ndarray:
    value = np.asarray(task_jacobian(q), dtype=float)
    if value.shape != (dx, D):
        raise InputError(f"task_jacobian must return shape ({dx}, {D}), got {value.shape}")
    return value


def _max_ratio(r: np.ndarray, delta: np.ndarray) -> float:
    """max_i ‖r_i‖ / ‖Δ_i‖ over the segments; a zero-length segment (r = 0 there) counts 0."""
    ratio2 = np.einsum("sa,sa->s", r, r) / np.maximum(np.einsum("sa,sa->s", delta, delta), 1e-300)
    return math.sqrt(float(ratio2.max()))


def _spacing_violation(path: np.ndarray) -> str:
    """Why a solved path's via points are not equally spaced (``""`` when they are)."""
    seg = np.sort(np.linalg.norm(path[1:] - path[:-1], axis=1))
    half = seg.size // 2  # the median, as np.median computes it, without its overhead
    median = float(seg[half] if seg.size % 2 else 0.5 * (seg[half - 1] + seg[half]))
    spread = float(seg[-1] - seg[0])
    if median > 0.0 and spread <= _SPACING_RTOL * median:
        return ""
    seg = np.linalg.norm(path[1:] - path[:-1], axis=1)
    worst = int(np.argmax(np.abs(seg - median)))
    return (
        f"via points not equally spaced: segment {worst} is {seg[worst] / max(median, 1e-300):.3g}"
        " times the median segment (the path tunnels across the manifold, e.g. between two "
        "nearly equally short geodesics)"
    )


def _resample(path: np.ndarray, n: int) -> np.ndarray:
    """(k, D) polyline → (n, D) points equally spaced in arc length (copy if k == n)."""
    if path.shape[0] == n:
        return path.copy()
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0.0:
        return np.repeat(path[:1], n, axis=0)
    targets = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(targets, s, path[:, a]) for a in range(path.shape[1])], axis=1)


def _check_int(value, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise InputError(f"{name} must be an integer, got {type(value).__name__}")
    if value < minimum:
        raise InputError(f"{name} must be >= {minimum}, got {value}")
    return int(value)


def _check_positive(value, name: str) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a number, got {type(value).__name__}") from exc
    if not np.isfinite(value) or value <= 0.0:
        raise InputError(f"{name} must be a positive finite number, got {value}")
    return value
