"""The LSML geodesic's linearisation after its field call, compiled (optional: numba).

:func:`linearise` computes what :meth:`~drake_manifold.planning.geodesic.GeodesicPlanner.
_linearise` computes from the tangent bases ``H`` and their Jacobians ``dH`` at a path's
midpoints and via points: the fixed-point residual, the block-tridiagonal Jacobian and the
segments' state, in loops over the segments and via points instead of about forty batched
numpy calls on ``(N, D, D)`` arrays, whose call overhead is most of a linearisation at
``D`` of 3 to 7. The arithmetic is the numpy path's, term by term, with the sums in another
order: the two agree to rounding (tested to 1e-12 relative). The field itself (the LSML
model, a face's projection, a user's field) stays numpy. Without numba the planner keeps
the numpy path and does not load this module (:func:`~drake_manifold.utils.kernel_module`).

Private to :mod:`drake_manifold.planning`.
"""

from __future__ import annotations

import numpy as np

from drake_manifold.utils.kernels import compile_if_available

#: Status codes of :func:`linearise`.
OK, RANK_LOST, NOT_FINITE = 0, 1, 2

_compiled = compile_if_available


@_compiled
def _projector(H, Hp, P, IP) -> bool:
    """``H⁺ = (HᵀH)⁻¹Hᵀ`` ``(d, D)``, ``P = H H⁺`` and ``I - P`` ``(D, D)`` of one basis
    ``H`` ``(D, d)`` into the given arrays; False when ``HᵀH`` is not positive definite (a
    basis that lost rank, or NaN). ``d <= 2`` by the adjugate, as ``gram_inverse`` does;
    larger ``d`` by Gauss-Jordan elimination with partial pivoting."""
    D, d = H.shape
    gram = np.empty((d, d))
    for a in range(d):
        for b in range(d):
            total = 0.0
            for k in range(D):
                total += H[k, a] * H[k, b]
            gram[a, b] = total
    inv = np.empty((d, d))
    if d == 1:
        if not gram[0, 0] > 0.0:
            return False
        inv[0, 0] = 1.0 / gram[0, 0]
    elif d == 2:
        det = gram[0, 0] * gram[1, 1] - gram[0, 1] * gram[0, 1]
        if not det > 0.0:
            return False
        inv[0, 0], inv[1, 1] = gram[1, 1] / det, gram[0, 0] / det
        inv[0, 1], inv[1, 0] = -gram[1, 0] / det, -gram[0, 1] / det
    else:
        work = gram.copy()
        for a in range(d):
            for b in range(d):
                inv[a, b] = 1.0 if a == b else 0.0
        for c in range(d):
            pivot = c
            for a in range(c + 1, d):
                if abs(work[a, c]) > abs(work[pivot, c]):
                    pivot = a
            if not abs(work[pivot, c]) > 0.0:
                return False
            for b in range(d):
                work[c, b], work[pivot, b] = work[pivot, b], work[c, b]
                inv[c, b], inv[pivot, b] = inv[pivot, b], inv[c, b]
            scale = work[c, c]
            for b in range(d):
                work[c, b] /= scale
                inv[c, b] /= scale
            for a in range(d):
                if a != c:
                    factor = work[a, c]
                    for b in range(d):
                        work[a, b] -= factor * work[c, b]
                        inv[a, b] -= factor * inv[c, b]
    for a in range(d):
        for k in range(D):
            total = 0.0
            for b in range(d):
                total += inv[a, b] * H[k, b]
            Hp[a, k] = total
    for i in range(D):
        for j in range(D):
            total = 0.0
            for a in range(d):
                total += H[i, a] * Hp[a, j]
            P[i, j] = total
            IP[i, j] = (1.0 if i == j else 0.0) - total
    return True


@_compiled
def linearise(H, dH, delta, g, jacobian, F, blocks, r, IPs, Ct) -> int:
    """The linearisation of a path of ``n`` points from its field values, in place.

    Inputs: ``H`` ``(S + m, D, d)`` at the ``S = n - 1`` segment midpoints then the
    ``m = n - 2`` interior via points; ``dH`` ``(S + m, D, d, D)`` (or ``(S, ...)`` without
    ``jacobian``), ``dH[p, a, k, b] = ∂H[a, k] / ∂q_b``; the segments ``delta`` ``(S, D)``
    and second differences ``g`` ``(m, D)``. Outputs: the residual ``F`` ``(m, D)``, with
    ``jacobian`` the blocks ``(3m - 2, D, D)`` (diagonal, upper, lower), and the segments'
    ``r`` ``(S, D)``, ``I - P̄`` ``(S, D, D)`` and ``Cᵀ`` ``(S, D, D)``. Returns
    :data:`OK`, :data:`RANK_LOST` (a basis lost rank) or :data:`NOT_FINITE` (the residual
    is not finite). The formulas are :meth:`GeodesicPlanner._linearise`'s."""
    S, D = delta.shape
    m = g.shape[0]
    d = H.shape[2]
    Hp = np.empty((S + m, d, D))
    P = np.empty((S + m, D, D))
    IP = np.empty((S + m, D, D))
    for p in range(S + m):
        if not _projector(H[p], Hp[p], P[p], IP[p]):
            return RANK_LOST
    V = np.empty((S, D, D))
    Ctr = np.empty((S, D))
    for i in range(S):
        _segment(i, Hp, IP, dH, delta, r, V, Ct, Ctr)
        IPs[i] = IP[i]
    x = np.empty((m, D))
    finite = 0.0
    for j in range(m):
        for a in range(D):
            x[j, a] = g[j, a] - (r[j, a] - r[j + 1, a] - Ctr[j, a] - Ctr[j + 1, a])
        for a in range(D):
            total = 0.0
            for b in range(D):
                total += IP[S + j, a, b] * x[j, b]
            F[j, a] = g[j, a] - total
            finite += F[j, a]
    if not np.isfinite(finite):
        return NOT_FINITE
    if jacobian:
        _blocks(Hp, P, IP, dH, g, F, x, V, Ct, blocks)
    return OK


@_compiled
def _segment(i, Hp, IP, dH, delta, r, V, Ct, Ctr) -> None:
    """Segment ``i``'s terms: ``r_i = (I - P̄) Δ_i``, ``V = ½ Gᵀ (I - P̄)`` (``½ G`` the
    basis' derivative along ``H̄⁺ Δ_i / 2``), ``Cᵀ = V + ½ Mrᵀ H̄⁺`` (``Mr = Σ_a r_a dH[a]``)
    and ``Cᵀ r_i``, into row ``i`` of the given arrays."""
    D = delta.shape[1]
    d = Hp.shape[1]
    half_eps = np.empty(d)
    half_Gt = np.empty((D, D))
    MrT = np.empty((D, d))
    for k in range(d):
        total = 0.0
        for a in range(D):
            total += Hp[i, k, a] * (0.5 * delta[i, a])
        half_eps[k] = total
    for a in range(D):
        total = 0.0
        for b in range(D):
            total += IP[i, a, b] * delta[i, b]
        r[i, a] = total
    for b in range(D):
        for a in range(D):
            total = 0.0
            for k in range(d):
                total += dH[i, a, k, b] * half_eps[k]
            half_Gt[b, a] = total
        for k in range(d):
            total = 0.0
            for a in range(D):
                total += r[i, a] * dH[i, a, k, b]
            MrT[b, k] = total
    for b in range(D):
        for c in range(D):
            total = 0.0
            for a in range(D):
                total += half_Gt[b, a] * IP[i, a, c]
            V[i, b, c] = total
            total = 0.0
            for k in range(d):
                total += MrT[b, k] * Hp[i, k, c]
            Ct[i, b, c] = 0.5 * total + V[i, b, c]
    for b in range(D):
        total = 0.0
        for c in range(D):
            total += Ct[i, b, c] * r[i, c]
        Ctr[i, b] = total


@_compiled
def _blocks(Hp, P, IP, dH, g, F, x, V, Ct, blocks) -> None:
    """The Jacobian's blocks (diagonal, upper, lower) into ``blocks``: the Gauss-Newton
    blocks of ``½ err_M`` (``U = Cᵀ C + (I - P̄)``, ``X = V + Vᵀ``) and the exact
    derivative of the via points' projectors, as :meth:`GeodesicPlanner._linearise` builds
    them."""
    S, D = V.shape[0], V.shape[1]
    m = g.shape[0]
    d = Hp.shape[1]
    U = np.empty((S, D, D))
    for i in range(S):
        for b in range(D):
            for c in range(D):
                total = 0.0
                for k in range(D):
                    total += Ct[i, b, k] * Ct[i, c, k]
                U[i, b, c] = total
    Hup = np.empty((max(m - 1, 0), D, D))
    for j in range(m - 1):
        i = j + 1
        for b in range(D):
            for c in range(D):
                Hup[j, b, c] = U[i, b, c] - IP[i, b, c] + V[i, c, b] - V[i, b, c]
    Hdiag = np.empty((D, D))
    a_vec = np.empty(d)
    BT = np.empty((D, d))
    for j in range(m):
        p = S + j
        for b in range(D):
            for c in range(D):
                lo = U[j, b, c] + IP[j, b, c] - (V[j, b, c] + V[j, c, b])
                hi = U[j + 1, b, c] + IP[j + 1, b, c] + (V[j + 1, b, c] + V[j + 1, c, b])
                Hdiag[b, c] = lo + hi
        for k in range(d):
            total = 0.0
            for a in range(D):
                total += Hp[p, k, a] * x[j, a]
            a_vec[k] = total
        for b in range(D):
            for c in range(D):
                # Aᵀ transposed: A[b, c] = Σ_k dH[p, c, k, b] a_k.
                total = 0.0
                for k in range(d):
                    total += dH[p, b, k, c] * a_vec[k]
                Hdiag[b, c] += total
            for k in range(d):
                total = 0.0
                for a in range(D):
                    total += (g[j, a] - F[j, a]) * dH[p, a, k, b]
                BT[b, k] = total
        for b in range(D):
            for c in range(D):
                total = 0.0
                for a in range(D):
                    total += IP[p, b, a] * Hdiag[a, c]
                extra = 0.0
                for k in range(d):
                    extra += BT[c, k] * Hp[p, k, b]
                blocks[j, b, c] = total + extra + (P[p, b, c] + P[p, b, c])
    for j in range(m - 1):
        p = S + j
        for b in range(D):
            for c in range(D):
                total = 0.0
                for a in range(D):
                    total += IP[p, b, a] * Hup[j, a, c]
                blocks[m + j, b, c] = total - P[p, b, c]
                total = 0.0
                for a in range(D):
                    total += Hup[j, c, a] * IP[p + 1, a, b]
                blocks[2 * m - 1 + j, b, c] = total - P[p + 1, b, c]
