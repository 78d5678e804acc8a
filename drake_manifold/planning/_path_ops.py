"""Shared internals of the path planners: the tangent-field protocol and its checked calls,
the batched projector arithmetic, the path's linear operators, banded-Jacobian patterns,
resampling and argument checks.

Private to :mod:`drake_manifold.planning`: the LSML geodesic planner
(:mod:`~drake_manifold.planning.geodesic`), the chart geodesic planner and the crease
planners use these; the public face is ``drake_manifold.planning``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache
from typing import Protocol, runtime_checkable

import numpy as np

from drake_manifold.errors import InputError

# A solved path's segments may differ in length by at most this fraction of their median
# (a fixed point has equally spaced via points up to the curvature's O(h²)): a longer one
# tunnels across the manifold between two branches near the cut locus.
_SPACING_RTOL = 0.25

_ADJUGATE_SIGNS = np.array([[1.0, -1.0], [-1.0, 1.0]])


@runtime_checkable
class TangentField(Protocol):
    """What the planner needs from a tangent-space model H(q) of a d-dimensional manifold."""

    def tangent_basis(self, Q: np.ndarray) -> np.ndarray:
        """(N, D) points → (N, D, d): columns span the tangent space; not orthonormal in general."""
        ...

    def tangent_basis_jacobian(self, Q: np.ndarray) -> np.ndarray:
        """(N, D) points → (N, D, d, D): ``dH[n, a, k] / dq[n, b]``."""
        ...


class FieldNotFinite(Exception):
    """The field returned NaN/inf or a singular basis at some iterate (handled internally)."""


def call_basis(field: TangentField, Z: np.ndarray, D: int) -> np.ndarray:
    H = np.asarray(field.tangent_basis(Z), dtype=float)
    check_basis(H, Z.shape[0], D)
    return H


def check_basis(H: np.ndarray, N: int, D: int) -> None:
    if H.ndim != 3 or H.shape[:2] != (N, D) or not 1 <= H.shape[2] < D:
        raise InputError(
            f"field.tangent_basis must return shape (N, {D}, d) with 1 <= d < {D} for "
            f"{N} points, got {H.shape}"
        )


def call_jacobian(field: TangentField, Z: np.ndarray, D: int, d: int) -> np.ndarray:
    dH = np.asarray(field.tangent_basis_jacobian(Z), dtype=float)
    if dH.shape != (Z.shape[0], D, d, D):
        raise InputError(
            f"field.tangent_basis_jacobian must return shape ({Z.shape[0]}, {D}, {d}, {D}), "
            f"got {dH.shape}"
        )
    return dH


def projector_parts(H: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(N, D, d) bases → pseudo-inverses H⁺ (N, d, D), projectors P = H H⁺ and normal
    projectors I - P (both (N, D, D)).

    Raises :class:`FieldNotFinite` where a basis has lost rank (or is not finite).
    """
    Ht = np.ascontiguousarray(H.transpose(0, 2, 1))  # batched products run faster on it
    Hp = gram_inverse(Ht @ H) @ Ht
    P = H @ Hp
    return Hp, P, identity(H.shape[1]) - P


def gram_inverse(gram: np.ndarray) -> np.ndarray:
    """Inverses of (N, d, d) symmetric Gram matrices HᵀH.

    d ≤ 2 in closed form (the adjugate over the determinant: a few array operations, where
    LAPACK's batched inverse costs tens of microseconds in call overhead alone at N ~ 60);
    larger d by ``np.linalg.inv``. A determinant that is not positive (a basis that lost
    rank, or NaN) raises :class:`FieldNotFinite`.
    """
    d = gram.shape[1]
    if d == 1:
        det = gram[:, 0, 0]
        if not (det > 0.0).all():
            raise FieldNotFinite("tangent basis lost rank")
        return 1.0 / gram
    if d == 2:
        g00, g01, g11 = gram[:, 0, 0], gram[:, 0, 1], gram[:, 1, 1]
        det = g00 * g11 - g01 * g01
        if not (det > 0.0).all():
            raise FieldNotFinite("tangent basis lost rank")
        inv = gram[:, ::-1, ::-1] * _ADJUGATE_SIGNS  # [[g11, -g10], [-g01, g00]]
        inv /= det[:, None, None]
        return inv
    try:
        return np.linalg.inv(gram)
    except np.linalg.LinAlgError as exc:
        raise FieldNotFinite("tangent basis lost rank") from exc


def contract_rows(dHt: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``out[n, b, k] = Σ_a v[n, a] dHt[n, b, a, k]`` for dHt (N, D, D, d), v (N, D).

    As one batched (D, D·d) @ (D·d, d) product with the block matrix v ⊗ I_d: broadcasting a
    row vector against dHt instead costs N·D tiny products (slow at D ~ 20).
    """
    N, D, _, d = dHt.shape
    kron = (v[:, :, None, None] * identity(d)).reshape(N, D * d, d)
    return dHt.reshape(N, D, D * d) @ kron


@lru_cache(maxsize=16)
def identity(D: int) -> np.ndarray:
    """Read-only D × D identity (the hot loop must not allocate one per call)."""
    eye = np.eye(D)
    eye.setflags(write=False)
    return eye


class Segments:
    """The segments of one linearised path: r_i = (I - P̄_i) Δ_i, Δ_i, I - P̄_i and Cᵀ_i.

    Enough for the path's manifold residual, and for the residual after a final Newton step
    below the tolerance without another field call (see :meth:`residual_after`).
    """

    __slots__ = ("Ct", "IP", "delta", "r")

    def __init__(self, r: np.ndarray, delta: np.ndarray, IP: np.ndarray, Ct: np.ndarray):
        self.r, self.delta, self.IP, self.Ct = r, delta, IP, Ct

    def residual(self) -> float:
        """max_i ‖r_i‖ / ‖Δ_i‖ (see ``drake_manifold.GeodesicResult.manifold_residual``)."""
        return max_ratio(self.r, self.delta)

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
        return max_ratio(r, self.delta + ds)


@lru_cache(maxsize=64)
def line_weights(n: int) -> tuple[np.ndarray, np.ndarray]:
    """``t = linspace(0, 1, n)`` and ``1 - t`` as read-only (n, 1) columns."""
    t = np.linspace(0.0, 1.0, n)[:, None]
    one_minus_t = 1.0 - t
    t.setflags(write=False)
    one_minus_t.setflags(write=False)
    return t, one_minus_t


@lru_cache(maxsize=64)
def path_operator(n: int) -> np.ndarray:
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
def band_pattern(m: int, D: int) -> tuple[np.ndarray, int, tuple[int, int]]:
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


def max_ratio(r: np.ndarray, delta: np.ndarray) -> float:
    """max_i ‖r_i‖ / ‖Δ_i‖ over the segments; a zero-length segment (r = 0 there) counts 0."""
    ratio2 = np.einsum("sa,sa->s", r, r) / np.maximum(np.einsum("sa,sa->s", delta, delta), 1e-300)
    return math.sqrt(float(ratio2.max()))


def spacing_violation(path: np.ndarray) -> str:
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


def resample(path: np.ndarray, n: int) -> np.ndarray:
    """(k, D) polyline → (n, D) points equally spaced in arc length (copy if k == n)."""
    if path.shape[0] == n:
        return path.copy()
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0.0:
        return np.repeat(path[:1], n, axis=0)
    targets = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(targets, s, path[:, a]) for a in range(path.shape[1])], axis=1)


def check_int(value, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise InputError(f"{name} must be an integer, got {type(value).__name__}")
    if value < minimum:
        raise InputError(f"{name} must be >= {minimum}, got {value}")
    return int(value)


def check_positive(value, name: str) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a number, got {type(value).__name__}") from exc
    if not np.isfinite(value) or value <= 0.0:
        raise InputError(f"{name} must be a positive finite number, got {value}")
    return value


def share_via_points(lengths: Sequence[float], n_via: int) -> list[int]:
    """Points per piece (each >= 2, sharing junctions) in proportion to ``lengths``, so that
    ``sum(n_k - 1) + 1 == n_via``."""
    k = len(lengths)
    segments = n_via - 1
    if segments < k:
        raise InputError(f"{n_via} via points cannot cover {k} pieces")
    lengths = np.maximum(np.asarray(lengths, float), 0.0)
    total = lengths.sum()
    share = np.full(k, segments / k) if total <= 0 else lengths / total * segments
    counts = np.maximum(1, np.floor(share).astype(int))
    while counts.sum() < segments:
        counts[np.argmax(share - counts)] += 1
    while counts.sum() > segments:
        counts[np.argmax(np.where(counts > 1, counts - share, -np.inf))] -= 1
    return (counts + 1).tolist()


@lru_cache(maxsize=8)
def unit_samples(n: int) -> np.ndarray:
    """``linspace(0, 1, n)``, read-only (the same on every call)."""
    s = np.linspace(0.0, 1.0, n)
    s.setflags(write=False)
    return s
