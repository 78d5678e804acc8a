"""Where a creased manifold's demos lie: the demo nearest a task value, and which via points
lie well inside their own face's demos, away from every other face's (docs/DESIGN.md §10.15).

A face's sensitivity chart is accurate where its demos surround a point and worst near the
crease, where they end: there the chart extrapolates a face whose optimum bends. With a
finite ``crease_band`` the creased planner moves only the via points near a crease (or
beyond their face's demos) to their face's exact optimum, and keeps the chart's poses
elsewhere, checked against the skill's inequalities (:meth:`DemoSupport.inside`): faster,
and less accurate by the chart's error. By default it moves every one, and only skips, for
the points far from every other face's demos (:data:`FACE_SWITCH_BAND`), the search for
another face their optimum might lie on: the same paths, less work.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from drake_manifold.errors import InputError

__all__ = [
    "CHART_MARGIN_TOL",
    "FACE_SWITCH_BAND",
    "DemoSupport",
    "check_crease_band",
    "on_interior_rows",
]

#: Up to this many demos :meth:`DemoSupport.nearest` sums squared differences against
#: every demo at once: below it a k-d tree's call overhead costs more.
_BRUTE_FORCE_DEMOS = 256

#: How far a sensitivity chart's pose that the creased planner keeps (a finite
#: ``crease_band``) may leave its face or violate an inequality (margin units); the chart's
#: own accuracy there is ~1e-8 rad. A pose beyond it is moved onto its face like one near a
#: crease.
CHART_MARGIN_TOL = 1e-7

#: A via point planned on a face's sensitivity chart among that face's demos and farther
#: than this many demo spacings from every other face's has its optimum on that face: the
#: creased planner does not look for another face for it (``on_optimal_faces``). On the
#: cone arm's 24 seed-0 queries the paths are the same to the bit from a band of 1 spacing
#: on (docs/DESIGN.md §10.15).
FACE_SWITCH_BAND = 2.0


class DemoSupport:
    """The support demos' task values ``x`` ``(N, d)`` and their active-set indices
    ``labels`` ``(N,)`` (``n_sets`` sets), with ``spacing``, the median distance from a
    demo to its nearest other demo (task units; 0 for a single demo)."""

    def __init__(self, x: np.ndarray, labels: np.ndarray, n_sets: int):
        self.x = np.asarray(x, dtype=float)
        self.labels = np.asarray(labels, dtype=int)
        self._tree = cKDTree(self.x)
        self._columns = np.ascontiguousarray(self.x.T)  # (d, N)
        self.spacing = (
            float(np.median(self._tree.query(self.x, k=2)[0][:, 1])) if len(self.x) > 1 else 0.0
        )
        self._set_trees = [
            cKDTree(self.x[self.labels == k]) if np.any(self.labels == k) else None
            for k in range(n_sets)
        ]

    def nearest(self, x: np.ndarray):
        """Index of the demo nearest to task value ``x`` (``(d,)``; an ``(M, d)`` batch
        gives ``(M,)``): the k-d tree, or for up to ``_BRUTE_FORCE_DEMOS`` demos the same
        sums of squared differences, one task coordinate at a time, against every demo at
        once (a third of the tree's call overhead for one point at the arm's 100 demos,
        three quarters for a query line's 48)."""
        if len(self.x) > _BRUTE_FORCE_DEMOS:
            return self._tree.query(x)[1]
        x = np.asarray(x, float)
        P = x.reshape(-1, x.shape[-1])
        diff = P[:, :1] - self._columns[0]
        dist2 = diff * diff
        for k in range(1, P.shape[1]):
            diff = P[:, k : k + 1] - self._columns[k]
            dist2 += diff * diff
        index = np.argmin(dist2, axis=1)
        return index if x.ndim > 1 else int(index[0])

    def inside(self, set_index: int, X: np.ndarray, band: float) -> np.ndarray:
        """``(M,)`` bool: which task values ``X`` ``(M, d)`` lie among the demos of set
        ``set_index`` (within one spacing of one) and farther than ``band`` spacings from
        every demo of the other sets. All False for a set without demos or an infinite
        ``band``."""
        own = self._set_trees[set_index] if 0 <= set_index < len(self._set_trees) else None
        if own is None or not np.isfinite(band) or not len(X):
            return np.zeros(len(X), dtype=bool)
        out = own.query(X, distance_upper_bound=self.spacing * (1 + 1e-9))[0] <= self.spacing
        reach = band * self.spacing
        for k, tree in enumerate(self._set_trees):
            if k != set_index and tree is not None and out.any():
                out &= tree.query(X, distance_upper_bound=reach * (1 + 1e-9))[0] > reach
        return out


def on_interior_rows(path: np.ndarray, rows: np.ndarray, function) -> np.ndarray:
    """``path`` ``(n, D)`` with its interior via points ``rows`` (indices into
    ``path[1:-1]``) replaced by ``function``'s: it is called on the path of the same ends
    through those points only, and must treat each interior point on its own (as the face
    projection, the face moves and the refinement do). The other points are kept; no
    ``rows``, no call; every interior point (``rows`` sorted, without repeats), the path
    itself is passed."""
    rows = np.asarray(rows, dtype=int)
    if len(rows) and len(rows) == len(path) - 2:  # every interior point: no framing
        return function(path)
    out = np.array(path, dtype=float, copy=True)
    if len(rows):
        framed = np.vstack([path[:1], path[1:-1][rows], path[-1:]])
        out[1:-1][rows] = function(framed)[1:-1]
    return out


def check_crease_band(band) -> float:
    """``band`` as a float: a number of demo spacings ``>= 0`` or ``inf``; raises
    :class:`~drake_manifold.errors.InputError` otherwise (NaN, negative, not a number)."""
    try:
        value = float(band)
    except (TypeError, ValueError):
        value = float("nan")
    if not value >= 0.0:
        raise InputError(
            f"crease_band must be a number of demo spacings >= 0 (or inf), got {band!r}"
        )
    return value
