"""The chart geodesic's iteration compiled in one function (optional: numba).

:func:`compiled_solve` runs the same damped Gauss-Newton / Newton iteration as
:meth:`~drake_manifold.planning.chart_geodesic.ChartGeodesicPlanner._solve` (same steps, same
tests, same constants), with the chart's value, Jacobian and second derivatives summed
centre by centre instead of formed from feature matrices, and the block-tridiagonal normal
equations solved by a banded Cholesky written out (LAPACK's ``dpbtf2`` order);
:func:`compiled_plan` wraps it with the straight task line, the end offsets and the path
length, so that a query is one call. Summation orders differ from the numpy path's BLAS
products, so the two agree to the chart's rounding, not bit for bit (on the arm, whose
kernel weights reach 5e4, chart values within 1e-10 rad and planned paths within 6e-12).

On the arm a path costs about 4 chart evaluations of 28-30 via points x 100 centres: the
numpy path spends most of its time in the array calls around them, this one in the
evaluations themselves (18 µs each against numpy's 105 µs, with the exponentials
vectorised: :func:`exp_nonpositive`; docs/DESIGN.md §13.1 has the measurement). numba is
optional (the ``fast`` extra); without it the planner runs the numpy path and does not
load this module (:func:`~drake_manifold.utils.kernel_module`). The first call compiles
(about 8 s of CPU) and caches the machine code next to this module (``__pycache__``), or in
the user's cache where that is read-only (:func:`~drake_manifold.utils.numba_kernel`; once
per process where neither is writable).

Private to :mod:`drake_manifold.planning`.
"""

from __future__ import annotations

import math

import numpy as np

from drake_manifold.utils.kernels import compile_if_available, numba_kernel

_compiled = compile_if_available


def _reduction(function):
    """Compiled with reassociation allowed (sums over the centres vectorise; no other fast
    math: NaN and inf keep their meaning)."""
    return numba_kernel(function, fastmath=frozenset({"reassoc", "contract"})) or function


#: Status codes of :func:`compiled_solve`.
CONVERGED, SINGULAR, NOT_FINITE, STALLED, CAPPED = 0, 1, 2, 3, 4


@_reduction
def chart_values(Z, X, A, CB, c0, C, eps2, Q, T):
    """Chart poses ``Q`` ``(m, D)`` and Jacobians ``T`` ``(m, D, d)`` (written in place) at
    chart coordinates ``Z`` ``(m, d)``, from the chart's coefficients ``X`` ``(d, n)``,
    ``A`` ``(D, n)``, ``CB`` ``(d, D, n)``, ``c0`` ``(D,)``, ``C`` ``(d, D)``:
    ``s(z) = Σ_j φ_j u_j + c0 + z C`` with ``φ_j = exp(-ε² |z - X_j|²)``,
    ``u_j = A_j + Σ_k r_jk CB_kj`` (``r = z - X_j``, ``CB = 2ε² b``), so
    ``ds/dz_l = Σ_j φ_j (CB_lj - 2ε² r_jl u_j) + C_l``. Each sum over the centres is one
    loop over contiguous ``(n,)`` rows (vectorised); the layout is
    :meth:`~drake_manifold.learning.chart.SensitivityChart.chart_coefficients`'."""
    m, d = Z.shape
    D, n = A.shape
    c = 2.0 * eps2
    R = np.empty((d, n))
    phi = np.empty(n)
    pu = np.empty(n)
    for i in range(m):
        _kernel_rows(Z[i], X, eps2, R, phi, pu)
        for a in range(D):
            # One loop over the centres per term (none nested in another): they vectorise.
            for j in range(n):
                pu[j] = A[a, j]
            for k in range(d):
                for j in range(n):
                    pu[j] += R[k, j] * CB[k, a, j]
            value = 0.0
            for j in range(n):
                pu[j] *= phi[j]
                value += pu[j]
            Q[i, a] = c0[a] + value + _dot(Z[i], C[:, a])
            for k in range(d):
                slope = 0.0
                for j in range(n):
                    slope += phi[j] * CB[k, a, j] - c * R[k, j] * pu[j]
                T[i, a, k] = C[k, a] + slope


@_compiled
def _kernel_rows(z, X, eps2, R, phi, scratch):
    """``R`` ``(d, n)`` = ``z - X_j`` per direction and ``phi`` ``(n,)`` the Gaussians
    (``scratch`` ``(n,)`` is overwritten)."""
    d, n = X.shape
    for j in range(n):
        phi[j] = 0.0
    for k in range(d):
        for j in range(n):
            R[k, j] = z[k] - X[k, j]
            phi[j] += R[k, j] * R[k, j]
    for j in range(n):
        phi[j] *= -eps2
    exp_nonpositive(phi, scratch)


_MAGIC = 6755399441055744.0  # 1.5 · 2^52: adding it rounds to an integer in the low bits
_MAGIC_BITS = 0x4338000000000000  # its bit pattern
_INV_LN2 = 1.4426950408889634
_LN2_HI = 6.93147180369123816490e-01  # ln 2 in two parts (Cody-Waite): k · hi is exact
_LN2_LO = 1.90821492927058770002e-10
_TAYLOR = tuple(1.0 / math.factorial(i) for i in range(14))


@_compiled
def exp_nonpositive(x, scratch):
    """``x`` ``(n,)`` (all <= 0 or NaN) replaced by ``exp(x)`` within 1 ulp of libm's, in
    loops that vectorise (libm's ``exp`` is a call per element, and most of a chart
    evaluation's time): ``exp(x) = 2^k exp(r)``, ``k = round(x / ln 2)``, ``|r| <= ln 2 / 2``,
    ``exp(r)`` by its Taylor polynomial of degree 13 (remainder below 1e-17), ``2^k`` built
    from its exponent bits in ``scratch`` ``(n,)``. Below -708 the result is
    ``exp(-708)`` (3e-308) instead of a subnormal or 0 (also for -inf); NaN stays NaN.
    Compiled without fast math: the rounding to an integer must not be reassociated away."""
    t0, t1, t2, t3, t4, t5, t6, t7, t8, t9, t10, t11, t12, t13 = _TAYLOR
    n = x.size
    for j in range(n):
        v = x[j]
        if v < -708.0:
            v = -708.0
        t = v * _INV_LN2 + _MAGIC
        scratch[j] = t
        k = t - _MAGIC
        r = (v - k * _LN2_HI) - k * _LN2_LO
        p = t13 * r + t12
        p = p * r + t11
        p = p * r + t10
        p = p * r + t9
        p = p * r + t8
        p = p * r + t7
        p = p * r + t6
        p = p * r + t5
        p = p * r + t4
        p = p * r + t3
        p = p * r + t2
        p = p * r + t1
        x[j] = p * r + t0
    bits = scratch.view(np.int64)
    for j in range(n):
        bits[j] = (bits[j] - _MAGIC_BITS + 1023) << 52
    for j in range(n):
        x[j] *= scratch[j]


@_compiled
def _dot(x, y):
    s = 0.0
    for k in range(len(x)):
        s += x[k] * y[k]
    return s


@_reduction
def chart_curvature(Z, X, A, CB, eps2, W, out):
    """``out[i] = Σ_a W[i, a] d²s_a/dz dz`` ``(m, d, d)`` at ``Z`` ``(m, d)`` (the affine
    tail has none; :func:`chart_values`' layout):
    ``d²(φ u)/dz_k dz_l = c φ (c r_k r_l u - δ_kl u - r_k CB_l - r_l CB_k)``, ``c = 2ε²``,
    weighted by the path's second differences ``W`` ``(m, D)``."""
    m, d = Z.shape
    D, n = A.shape
    c = 2.0 * eps2
    R = np.empty((d, n))
    phi = np.empty(n)
    scratch = np.empty(n)
    for i in range(m):
        _kernel_rows(Z[i], X, eps2, R, phi, scratch)
        for k in range(d):
            for l in range(d):
                s = 0.0
                for j in range(n):
                    wu = 0.0
                    wk = 0.0
                    wl = 0.0
                    for a in range(D):
                        u = A[a, j]
                        for p in range(d):
                            u += R[p, j] * CB[p, a, j]
                        wu += W[i, a] * u
                        wk += W[i, a] * CB[k, a, j]
                        wl += W[i, a] * CB[l, a, j]
                    h = c * R[k, j] * R[l, j] * wu - R[k, j] * wl - R[l, j] * wk
                    if k == l:
                        h -= wu
                    s += c * phi[j] * h
                out[i, k, l] = s


@_compiled
def _segments(Q, ends, delta):
    """``delta`` ``(m + 1, D)`` = the segments of the path ``ends[0], Q, ends[1]``; returns
    the path energy ``½ Σ |delta|²``."""
    m, D = Q.shape
    energy = 0.0
    for a in range(D):
        delta[0, a] = Q[0, a] - ends[0, a]
        delta[m, a] = ends[1, a] - Q[m - 1, a]
        energy += delta[0, a] * delta[0, a] + delta[m, a] * delta[m, a]
    for i in range(1, m):
        for a in range(D):
            delta[i, a] = Q[i, a] - Q[i - 1, a]
            energy += delta[i, a] * delta[i, a]
    return 0.5 * energy


@_compiled
def _normal_matrix(T, band):
    """The Gauss-Newton matrix in lower band storage ``band[i, t] = A[i, i - t]``
    (``kd = 2d - 1``): ``2 T_jᵀ T_j`` on the diagonal blocks, ``-T_{j+1}ᵀ T_j`` below."""
    m, D, d = T.shape
    band[:] = 0.0
    for j in range(m):
        for p in range(d):
            for q in range(p + 1):
                s = 0.0
                for a in range(D):
                    s += T[j, a, p] * T[j, a, q]
                band[j * d + p, p - q] = 2.0 * s
        if j + 1 < m:
            for p in range(d):
                for q in range(d):
                    s = 0.0
                    for a in range(D):
                        s += T[j + 1, a, p] * T[j, a, q]
                    band[(j + 1) * d + p, d + p - q] = -s


@_compiled
def banded_cholesky_solve(band, rhs, kd, x):
    """Solve ``A x = rhs`` for ``A`` in lower band storage ``band`` ``(N, kd + 1)``
    (overwritten by its Cholesky factor). Returns LAPACK's ``info``: 0, or ``i`` when the
    leading minor of order ``i`` is not positive definite (``x`` then undefined)."""
    N = len(rhs)
    for i in range(N):
        lo = max(0, i - kd)
        for k in range(lo, i + 1):
            s = band[i, i - k]
            for p in range(lo, k):
                s -= band[i, i - p] * band[k, k - p]
            if k == i:
                if not s > 0.0:  # NaN too
                    return i + 1
                band[i, 0] = math.sqrt(s)
            else:
                band[i, i - k] = s / band[k, 0]
    for i in range(N):
        s = rhs[i]
        for p in range(max(0, i - kd), i):
            s -= band[i, i - p] * x[p]
        x[i] = s / band[i, 0]
    for i in range(N - 1, -1, -1):
        s = x[i]
        for p in range(i + 1, min(N, i + kd + 1)):
            s -= band[p, p - i] * x[p]
        x[i] = s / band[i, 0]
    return 0


@_compiled
def _gradient(T, delta, second, rhs):
    """``second`` ``(m, D)`` = the second differences ``Δ_{j-1} - Δ_j``; ``rhs`` ``(m d,)``
    = ``-T_jᵀ second_j`` (the normal equations' right side)."""
    m, D, d = T.shape
    for j in range(m):
        for a in range(D):
            second[j, a] = delta[j, a] - delta[j + 1, a]
        for k in range(d):
            s = 0.0
            for a in range(D):
                s += T[j, a, k] * second[j, a]
            rhs[j * d + k] = -s


@_compiled
def _step_move(T, x, move):
    """``move`` ``(m, D)`` = ``T_j δ_j`` (the via poses' first-order move); returns its
    ∞-norm (NaN when not finite)."""
    m, D, d = T.shape
    largest = 0.0
    for j in range(m):
        for a in range(D):
            s = 0.0
            for k in range(d):
                s += T[j, a, k] * x[j * d + k]
            move[j, a] = s
            if not math.isfinite(s):
                largest = math.nan
            elif abs(s) > largest:
                largest = abs(s)
    return largest


@_compiled
def compiled_solve(
    Z, Q, T, ends, X, A, CB, c0, C, eps2, thresh, max_iter, max_backtracks, slow, rounding
):
    """The planner's iteration from interior chart coordinates ``Z`` ``(m, d)``, poses ``Q``
    ``(m, D)`` and Jacobians ``T`` ``(m, D, d)`` there, between ``ends`` ``(2, D)``, on the
    chart ``(X, A, CB, c0, C, eps2)`` (:func:`chart_values`). Returns ``(Q, T, iterations,
    status, info, move)``: ``status`` one of :data:`CONVERGED` (``Q`` the converged path),
    :data:`SINGULAR` (``info`` LAPACK's), :data:`NOT_FINITE`, :data:`STALLED` (``move`` the
    last step's ∞-norm, ``T`` the last iterate's Jacobians) or :data:`CAPPED`."""
    m, D, d = T.shape
    N, kd = m * d, 2 * d - 1
    Z, Q, T = Z.copy(), Q.copy(), T.copy()
    delta = np.empty((m + 1, D))
    second = np.empty((m, D))
    rhs = np.empty(N)
    x = np.empty(N)
    band = np.empty((N, kd + 1))
    move = np.empty((m, D))
    curvature = np.empty((m, d, d))
    Z_try, Q_try, T_try = np.empty_like(Z), np.empty_like(Q), np.empty_like(T)
    delta_try = np.empty_like(delta)
    energy = _segments(Q, ends, delta)
    newton, last_move, full = False, math.inf, False
    for it in range(1, max_iter + 1):
        _gradient(T, delta, second, rhs)
        info = 1
        if newton:
            # The exact Hessian adds the curvature term; where it is indefinite,
            # Gauss-Newton's matrix steps in.
            chart_curvature(Z, X, A, CB, eps2, second, curvature)
            _normal_matrix(T, band)
            for j in range(m):
                for p in range(d):
                    for q in range(p + 1):
                        band[j * d + p, p - q] += curvature[j, p, q]
            info = banded_cholesky_solve(band, rhs, kd, x)
        if info != 0:
            _normal_matrix(T, band)
            info = banded_cholesky_solve(band, rhs, kd, x)
        if info != 0:
            return Q, T, it, SINGULAR, info, 0.0
        move_norm = _step_move(T, x, move)
        if not math.isfinite(move_norm):
            return Q, T, it, NOT_FINITE, 0, move_norm
        ratio = move_norm / last_move
        newton = newton or ratio > slow
        last_move = move_norm
        settled = move_norm * max(ratio, move_norm)
        if move_norm <= thresh or (full and ratio < slow and settled != 0.0 and settled <= thresh):
            Q += move
            return Q, T, it, CONVERGED, 0, move_norm
        predicted = 0.0
        for i in range(N):
            predicted += rhs[i] * x[i]
        floor = predicted <= rounding * energy
        alpha, accepted = 1.0, False
        for _ in range(max_backtracks + 1):
            for j in range(m):
                for k in range(d):
                    Z_try[j, k] = Z[j, k] + alpha * x[j * d + k]
            chart_values(Z_try, X, A, CB, c0, C, eps2, Q_try, T_try)
            energy_try = _segments(Q_try, ends, delta_try)
            if energy_try < energy or (floor and energy_try <= energy * (1 + rounding)):
                accepted = True
                break
            alpha *= 0.5
        if not accepted:
            return Q, T, it, STALLED, 0, move_norm
        Z, Z_try = Z_try, Z
        Q, Q_try = Q_try, Q
        T, T_try = T_try, T
        delta, delta_try = delta_try, delta
        energy = energy_try
        full = alpha == 1.0
    return Q, T, max_iter, CAPPED, 0, 0.0


@_compiled
def line_start(z_ends, ends, scale, X, A, CB, c0, C, eps2, Z, Q, T, offsets):
    """The planner's start: ``Z`` ``(n, d)`` the straight line from ``z_ends[0]`` to
    ``z_ends[1]`` (``linspace`` weights), the chart's ``Q`` ``(n, D)`` and ``T``
    ``(n, D, d)`` on it (:func:`chart_values`) and ``offsets`` ``(2,)`` the distances of
    ``ends`` ``(2, D)`` from the chart's surface (the part of ``end - q(z_end)`` normal to
    ``T(z_end)``; NaN where ``T`` lost rank: its smallest singular value at most
    ``1e-8 · max(scale, largest)``), for ``d <= 2`` only (else left as they are). Returns
    whether ``Q`` and ``T`` are finite."""
    n, d = Z.shape
    D = Q.shape[1]
    step = 1.0 / (n - 1)
    for i in range(n):
        t = i * step if i < n - 1 else 1.0
        for k in range(d):
            Z[i, k] = (1.0 - t) * z_ends[0, k] + t * z_ends[1, k]
    chart_values(Z, X, A, CB, c0, C, eps2, Q, T)
    for i in range(n):
        for a in range(D):
            if not math.isfinite(Q[i, a]):
                return False
            for k in range(d):
                if not math.isfinite(T[i, a, k]):
                    return False
    if d > 2:
        return True
    gram = np.empty((d, d))
    rhs = np.empty(d)
    for e in range(2):
        row = 0 if e == 0 else n - 1
        offset = ends[e] - Q[row]
        for p in range(d):
            rhs[p] = _dot(T[row, :, p], offset)
            for q in range(d):
                gram[p, q] = _dot(T[row, :, p], T[row, :, q])
        if d == 1:
            low = high = gram[0, 0]
            coeff0, coeff1 = rhs[0] / gram[0, 0], 0.0
        else:  # closed form, as chart_geodesic._gram_extremes and gram_inverse have it
            half = 0.5 * (gram[0, 0] + gram[1, 1])
            det = gram[0, 0] * gram[1, 1] - gram[0, 1] * gram[1, 0]
            high = half + math.sqrt(max(half * half - det, 0.0))
            low = max(det, 0.0) / max(high, 1e-300) if high > 0.0 else 0.0
            coeff0 = (gram[1, 1] * rhs[0] - gram[0, 1] * rhs[1]) / det
            coeff1 = (gram[0, 0] * rhs[1] - gram[1, 0] * rhs[0]) / det
        if math.sqrt(low) <= 1e-8 * max(scale, math.sqrt(high)):
            offsets[e] = math.nan
            continue
        normal = 0.0
        for a in range(D):
            r = offset[a] - T[row, a, 0] * coeff0
            if d == 2:
                r -= T[row, a, 1] * coeff1
            normal += r * r
        offsets[e] = math.sqrt(normal)
    return True


@_compiled
def path_length(path):
    """Σ of the Euclidean segment lengths of ``path`` ``(n, D)``."""
    n, D = path.shape
    total = 0.0
    for i in range(1, n):
        s = 0.0
        for a in range(D):
            s += (path[i, a] - path[i - 1, a]) ** 2
        total += math.sqrt(s)
    return total


#: Status of :func:`compiled_plan` beyond :func:`compiled_solve`'s: the chart is not finite
#: on the straight task line, or the ends coincide (the constant path).
LINE_NOT_FINITE, COINCIDENT = 5, 6


@_compiled
def compiled_plan(
    z_ends, ends, tol, X, A, CB, c0, C, eps2, n, max_iter, max_backtracks, slow, rounding
):
    """The planner's whole query in one call: the straight line between the chart
    coordinates ``z_ends`` ``(2, d)`` of the ends ``(2, D)``, :func:`line_start` on it and
    :func:`compiled_solve` from it (threshold ``tol · max(1, |q_end - q_start|)``). Returns
    ``(path (n, D), T, line_ends, offsets (2,), scale, iterations, status, info, move,
    length)``: ``path`` the ends and the last interior iterate, ``T`` its Jacobians,
    ``line_ends`` ``(Q, T)`` of the line's first and last points (for the end offsets when
    ``d > 2``), ``scale`` ``|Δq| / |Δz|``, ``length`` the path's; ``status`` also
    :data:`LINE_NOT_FINITE` and :data:`COINCIDENT` (then ``path`` is undefined)."""
    d = z_ends.shape[1]
    D = ends.shape[1]
    span_q, span_z, same = 0.0, 0.0, True
    for a in range(D):
        span_q += (ends[1, a] - ends[0, a]) ** 2
        same = same and ends[1, a] == ends[0, a]
    for k in range(d):
        span_z += (z_ends[1, k] - z_ends[0, k]) ** 2
    span_q, span_z = math.sqrt(span_q), math.sqrt(span_z)
    scale = span_q / span_z if span_z > 0.0 else 0.0
    Z, Q, T = np.empty((n, d)), np.empty((n, D)), np.empty((n, D, d))
    offsets = np.full(2, math.nan)
    path = np.empty((n, D))
    finite = line_start(z_ends, ends, scale, X, A, CB, c0, C, eps2, Z, Q, T, offsets)
    line_ends = (np.stack((Q[0], Q[-1])), np.stack((T[0], T[-1])))
    if not finite:
        return path, T, line_ends, offsets, scale, 0, LINE_NOT_FINITE, 0, 0.0, 0.0
    if same:
        return path, T, line_ends, offsets, scale, 0, COINCIDENT, 0, 0.0, 0.0
    thresh = tol * max(1.0, span_q)
    inner, T_inner, iterations, status, info, move = compiled_solve(
        Z[1:-1].copy(),
        Q[1:-1].copy(),
        T[1:-1].copy(),
        ends,
        X,
        A,
        CB,
        c0,
        C,
        eps2,
        thresh,
        max_iter,
        max_backtracks,
        slow,
        rounding,
    )
    path[0] = ends[0]
    path[1:-1] = inner
    path[-1] = ends[1]
    length = path_length(path)
    return path, T_inner, line_ends, offsets, scale, iterations, status, info, move, length
