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
from typing import TYPE_CHECKING

import numpy as np
from scipy.linalg import lapack

from drake_manifold.errors import InputError, as_array
from drake_manifold.planning._path_ops import (
    FieldNotFinite,
    Segments,
    TangentField,
    band_pattern,
    call_basis,
    call_jacobian,
    check_basis,
    check_int,
    check_positive,
    contract_rows,
    line_weights,
    path_operator,
    projector_parts,
    resample,
    spacing_violation,
)
from drake_manifold.planning._task_reach import TaskReach
from drake_manifold.utils.kernels import kernel_module

if TYPE_CHECKING:  # pydrake is heavy to import; only as_trajectory needs it
    from collections.abc import Callable

    from pydrake.trajectories import PiecewisePolynomial

# Chord steps (reusing the factorised Jacobian) are allowed while the path has moved less
# than this times max(1, |q_end - q_start|) since the factorisation.
_REUSE_RADIUS = 1e-3

#: Most joints at which the default planner takes the compiled linearisation: its loops
#: beat the numpy path's batched products at 3 joints (1.6-1.7x a plan) and 7 (1.3x), and
#: lose to them at the KHR-1HV's 19 (0.94x; docs/DESIGN.md §2.3).
COMPILED_MAX_JOINTS = 12

__all__ = [
    "COMPILED_MAX_JOINTS",
    "GeodesicPlanner",
    "GeodesicResult",
    "TangentField",
    "TaskGoalResult",
    "manifold_residual",
    "path_length",
]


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


def _linearise_kernel():
    """:mod:`~drake_manifold.planning._geodesic_kernel` when numba is installed, else
    ``None`` (:func:`~drake_manifold.utils.kernel_module`)."""
    return kernel_module("drake_manifold.planning._geodesic_kernel")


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
    H = call_basis(field, mids, path.shape[1])
    # Orthonormal basis of span H from the SVD; rank decided relative to the largest value.
    U, s, _ = np.linalg.svd(H, full_matrices=False)
    rank_ok = s > s[:, :1] * 1e-12
    U = U * rank_ok[:, None, :]
    dk = delta[keep]
    normal = dk - np.einsum("nak,nk->na", U, np.einsum("nak,na->nk", U, dk))
    return float(np.max(np.linalg.norm(normal, axis=1) / norms[keep]))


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
        compiled: the linearisation after each field call compiled by numba (the ``fast``
            extra; :mod:`~drake_manifold.planning._geodesic_kernel`): ``None`` (default) when
            numba is installed and the joints are at most :data:`COMPILED_MAX_JOINTS`,
            ``True`` to require it, ``False`` for the numpy path. Both linearise to rounding
            alike, so they plan the same paths within ``tol`` (the field stays numpy;
            docs/DESIGN.md §2.3).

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
        compiled: bool | None = None,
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
        self.n_via = check_int(n_via, "n_via", minimum=3)
        self.max_iter = check_int(max_iter, "max_iter", minimum=1)
        self.tol = check_positive(tol, "tol")
        if init not in ("auto", "linear", "march"):
            raise InputError(f"init must be 'auto', 'linear' or 'march', got {init!r}")
        self.init = init
        self.max_backtracks = check_int(max_backtracks, "max_backtracks", minimum=0)
        if compiled not in (None, True, False):
            raise InputError(f"compiled must be None, True or False, got {compiled!r}")
        # numba is imported only for a planner that may compile (its import takes ~0.4 s).
        self._compiles = compiled is not False and _linearise_kernel() is not None
        if compiled and not self._compiles:
            raise InputError("compiled=True needs numba: pip install 'drake-manifold[fast]'")
        self.compiled = compiled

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
            except FieldNotFinite as exc:
                first_error = first_error or exc
                continue
            total_iter += iters
            reason = "" if conv else f"no fixed point within {self.max_iter} Newton iterations"
            if conv:
                reason = spacing_violation(Q)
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
            Q = resample(initial_path, n)
        elif kind == "linear":
            t, one_minus_t = line_weights(n)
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
            H = call_basis(self.field, p[None], D)
            if not np.all(np.isfinite(H)):
                raise FieldNotFinite("tangent basis not finite during the march")
            IP = projector_parts(H)[2]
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
        idx, k, ab_shape = band_pattern(m, D)
        F, blocks, seg = self._linearise(Q, D, True)  # FieldNotFinite: unusable start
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
                except FieldNotFinite:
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
            check_basis(H, Z.shape[0], D)
        else:
            H = call_basis(self.field, Z, D)
            dH = call_jacobian(self.field, Z[:n_jac], D, H.shape[2])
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
        Y = path_operator(n) @ Q
        Z, delta, half_delta, g = Y[: S + m], Y[S + m : 2 * S + m], Y[2 * S + m : 3 * S + m], Y[-m:]
        H, dH = self._basis_and_jacobian(Z, D, S + m if jacobian else S)
        if self._compiles and (self.compiled or D <= COMPILED_MAX_JOINTS):
            return self._linearise_compiled(H, dH, delta, g, jacobian)
        d = H.shape[2]
        Hp, P, IP = projector_parts(H)
        dHt = dH.transpose(0, 3, 1, 2)  # dHt[n, b, a, k] = dH[n, a, k, b]

        # --- segments: r_i = (I - P̄_i) Δ_i and its exact Jacobian (first derivatives of H).
        Hps, IPs, dHts = Hp[:S], IP[:S], dHt[:S]
        half_eps = Hps @ half_delta[:, :, None]  # ½ε_i = H̄⁺ Δ_i / 2, (S, d, 1)
        r = (IPs @ delta[:, :, None])[..., 0]
        # ½Gᵀ, G = d(H ε)/dq̄ at fixed ε
        half_Gt = (dHts.reshape(S, D * D, d) @ half_eps).reshape(S, D, D)
        MrT = contract_rows(dHts, r)  # Mrᵀ (S, D, d), Mr = Σ_a r_a dH[a]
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
            raise FieldNotFinite("tangent field returned NaN/inf")
        seg = Segments(r, delta, IPs, Ct)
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
        BT = contract_rows(dHtp, b)  # Bᵀ (m, D, d)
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

    def _linearise_compiled(self, H, dH, delta, g, jacobian):
        """:meth:`_linearise`'s returns from the field's ``H`` and ``dH`` by the compiled
        :func:`~drake_manifold.planning._geodesic_kernel.linearise` (new arrays each call, so
        that a rejected trial step leaves the accepted linearisation intact)."""
        kernel = _linearise_kernel()
        S, D = delta.shape
        m = g.shape[0]
        F = np.empty((m, D))
        blocks = np.empty((3 * m - 2 if jacobian else 0, D, D))
        r, IPs, Ct = np.empty((S, D)), np.empty((S, D, D)), np.empty((S, D, D))
        status = kernel.linearise(
            np.ascontiguousarray(H), np.ascontiguousarray(dH), np.ascontiguousarray(delta),
            np.ascontiguousarray(g), jacobian, F, blocks, r, IPs, Ct,
        )  # fmt: skip
        if status == kernel.RANK_LOST:
            raise FieldNotFinite("tangent basis lost rank")
        if status != kernel.OK:
            raise FieldNotFinite("tangent field returned NaN/inf")
        return F, (blocks.reshape(-1) if jacobian else None), Segments(r, delta, IPs, Ct)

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
        n_substeps = check_int(n_substeps, "n_substeps", minimum=1)
        max_iter = check_int(max_iter, "max_iter", minimum=0)
        tol = check_positive(tol, "tol")
        reach = TaskReach(self.field, task_map, task_jacobian, x_goal.shape[0], D)
        x0 = reach.value(q)
        reach.jacobian(q)  # a wrong Jacobian shape raises InputError now
        poses = [q.copy()]
        q, reached, last_len = reach.integrate(q, x_goal - x0, n_substeps, poses)
        err_vec = x_goal - reach.value(q)
        err = float(np.linalg.norm(err_vec))
        iterations = 0
        if reached:
            cap = max(last_len, 1e-12)
            q, err, iterations = reach.correct(q, x_goal, err_vec, err, tol, max_iter, cap, poses)
        return TaskGoalResult(
            pose=q,
            task_error=err,
            iterations=iterations,
            converged=bool(reached and err <= tol),
            poses=np.asarray(poses),
            solve_time_s=time.perf_counter() - t0,
        )
