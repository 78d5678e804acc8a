"""The geodesic pieces of a path across creases solved as one Newton system.

A path across ``K - 1`` creases is ``K`` geodesics, one per chart, joined at fixed crease
points (docs/DESIGN.md §10.6). Solved one by one, every piece pays the geodesic planner's
per-iteration overhead, which at the arm's sizes (D = 3, ~15 via points a piece) is most of
an iteration's cost. Here the pieces are one path of ``n_via`` points whose junctions are
*pinned*: each segment and via point is evaluated in its own piece's chart
(:class:`PiecewiseField`) and each junction's rows of the Newton system are replaced by
``step = 0`` (:class:`PinnedGeodesicPlanner`). The free via points then satisfy exactly
their own piece's fixed-point equations (a via point's equations involve only its two
segments and neighbours), so the solution is the pieces' solutions; only the iterates are
shared, and one linearisation of the whole path costs about what one of a piece did
(docs/DESIGN.md §10.11).

Callers fall back to solving the pieces one by one when this does not converge.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from drake_manifold.planning._path_ops import (
    FieldNotFinite,
    identity,
    line_weights,
    spacing_violation,
)
from drake_manifold.planning.creases.faces import face_start
from drake_manifold.planning.geodesic import GeodesicPlanner


class PiecewiseField:
    """The tangent field of a path made of pieces in different charts.

    Args:
        fields: the tangent field of each piece (``K`` of them).
        counts: via points of each piece, junctions shared: ``n = sum(counts) - K + 1``.

    Rows of the planner's evaluation points ``Z`` (its ``n - 1`` segment midpoints, then
    its ``n - 2`` interior via points) go to the field of their piece; a junction via
    point goes to the piece before it (its rows are pinned, see
    :class:`PinnedGeodesicPlanner`). Only the planner's fused call is provided.
    """

    def __init__(self, fields: Sequence, counts: Sequence[int]):
        self.fields = list(fields)
        segments = np.repeat(np.arange(len(counts)), [c - 1 for c in counts])
        self.n_segments = len(segments)
        # Interior via point j (1..n-2) ends segment j - 1.
        vias = segments[:-1]
        self._rows = []
        for k in range(len(self.fields)):
            mid = np.flatnonzero(segments == k)
            via = self.n_segments + np.flatnonzero(vias == k)
            self._rows.append((np.concatenate([mid, via]), len(mid)))

    def tangent_basis_and_jacobian(self, Z: np.ndarray, n_jac: int):
        """``H`` at every row of ``Z`` and its Jacobian at the first ``n_jac``, which the
        planner asks for at the midpoints (``n_jac = n - 1``) or everywhere."""
        N = len(Z)
        if n_jac not in (self.n_segments, N):
            raise ValueError(f"n_jac must be {self.n_segments} or {N}, got {n_jac}")
        H_all = dH_all = None
        for field, (rows, n_mid) in zip(self.fields, self._rows):
            n_own = n_mid if n_jac == self.n_segments else len(rows)
            H, dH = _fused(field, Z[rows], n_own)
            if H_all is None:
                H_all = np.empty((N,) + H.shape[1:])
                dH_all = np.empty((n_jac,) + dH.shape[1:])
            H_all[rows] = H
            dH_all[rows[:n_own]] = dH
        return H_all, dH_all

    def tangent_basis(self, Z: np.ndarray) -> np.ndarray:
        return self.tangent_basis_and_jacobian(Z, self.n_segments)[0]

    def tangent_basis_jacobian(self, Z: np.ndarray) -> np.ndarray:
        return self.tangent_basis_and_jacobian(Z, len(Z))[1]


def _fused(field, Z: np.ndarray, n_jac: int):
    fused = getattr(field, "tangent_basis_and_jacobian", None)
    if callable(fused):
        return fused(Z, n_jac)
    return field.tangent_basis(Z), field.tangent_basis_jacobian(Z[:n_jac])


class PinnedGeodesicPlanner(GeodesicPlanner):
    """A :class:`~drake_manifold.planning.geodesic.GeodesicPlanner` whose via points ``pinned``
    (indices into the path, ``1..n-2``) do not move.

    Each pinned point's fixed-point residual is zeroed and its block row and column of the
    banded Newton Jacobian become the identity's, so the system splits into the free
    stretches between pins and the step at a pin is exactly 0.
    """

    def __init__(self, field, n_via: int, pinned: Sequence[int]):
        super().__init__(field, n_via=n_via, init="linear")
        self.pinned = [int(j) - 1 for j in pinned]  # rows of the interior points

    def _linearise(self, Q, D, jacobian):
        F, blocks, seg = super()._linearise(Q, D, jacobian)
        m = F.shape[0]
        F[self.pinned] = 0.0
        if blocks is not None:
            # The band pattern's order: diagonal (m), upper (m-1: row j, column j+1),
            # lower (m-1: row j+1, column j) blocks.
            K = blocks.reshape(3 * m - 2, D, D)
            upper, lower = K[m : 2 * m - 1], K[2 * m - 1 :]
            for j in self.pinned:
                K[j] = identity(D)
                for k in (j - 1, j):  # the blocks coupling j to its neighbours
                    if 0 <= k < m - 1:
                        upper[k] = 0.0
                        lower[k] = 0.0
        return F, blocks, seg


def joined_planner(fields: Sequence, counts: Sequence[int]) -> PinnedGeodesicPlanner:
    """The pinned planner of a path whose pieces lie in ``fields`` with ``counts`` via
    points each (junctions shared); reusable for every path with these charts and counts."""
    counts = [int(c) for c in counts]
    junctions = np.cumsum([c - 1 for c in counts])[:-1].tolist()
    n = sum(counts) - len(counts) + 1
    return PinnedGeodesicPlanner(PiecewiseField(fields, counts), n, junctions)


def solve_joined_pieces(
    planner: PinnedGeodesicPlanner, nodes: Sequence[np.ndarray], counts, starts
):
    """The geodesic pieces between consecutive ``nodes`` (``K + 1`` poses ``(D,)``), with
    ``counts`` via points each, solved as one pinned path by ``planner``
    (:func:`joined_planner` of the pieces' charts and ``counts``).

    ``starts``: each piece's initial path ``(counts[k], D)``, or None for its chord (the
    planner's linear start). Returns ``(path (n, D), iterations, manifold_residual)`` when
    the joint solve converged with every piece's via points evenly spaced, else None (the
    caller then solves the pieces one by one). The tolerance is the strictest piece's.
    """
    n, D = planner.n_via, len(nodes[0])
    path, offset = np.empty((n, D)), 0
    for a, b, c, start in zip(nodes, nodes[1:], counts, starts):
        if start is None:
            t, one_minus_t = line_weights(c)
            start = one_minus_t * a + t * b
        path[offset : offset + c] = start
        path[offset], path[offset + c - 1] = a, b
        offset += c - 1
    scale = min(max(1.0, float(np.linalg.norm(b - a))) for a, b in zip(nodes, nodes[1:]))
    try:
        Q, converged, _, residual, iterations = planner._solve(path, D, scale)
    except FieldNotFinite:
        return None
    if not converged:
        return None
    offset = 0
    for c in counts:
        if spacing_violation(Q[offset : offset + c]):
            return None
        offset += c - 1
    return Q, iterations, residual


def joined_pieces(
    skill,
    planners: dict,
    field_of: Callable,
    keep: Callable[[np.ndarray, tuple], np.ndarray],
    charts: Sequence[tuple],
    nodes: Sequence[np.ndarray],
    counts: Sequence[int],
):
    """The pieces of a path in ``charts`` between consecutive ``nodes`` (``counts`` via points
    each) solved as one pinned path, each then kept on its face by ``keep(piece, chart)``:
    ``(path, iterations, residual)``, or None when there is one piece, a piece of zero
    length, or the joint solve did not converge (the caller then solves the pieces one by
    one). ``planners``: a cache of :func:`joined_planner` by charts and counts, filled here;
    ``field_of(chart)``: a chart's tangent field. Each piece on a face starts from its chord
    moved onto the face (:func:`~drake_manifold.planning.creases.faces.face_start`)."""
    if len(charts) < 2 or max(counts) < 3:
        return None
    if any(np.array_equal(a, b) for a, b in zip(nodes, nodes[1:])):
        return None
    key = (tuple(charts), tuple(counts))
    if key not in planners:
        planners[key] = joined_planner([field_of(c) for c in charts], counts)
    starts = [
        face_start(skill, np.linspace(a, b, n), c) if c else None
        for c, a, b, n in zip(charts, nodes, nodes[1:], counts)
    ]
    solved = solve_joined_pieces(planners[key], nodes, counts, starts)
    if solved is None:
        return None
    Q, iterations, residual = solved
    offset = 0
    for chart, n in zip(charts, counts):
        Q[offset : offset + n] = keep(Q[offset : offset + n], chart)
        offset += n - 1
    return Q, iterations, residual
