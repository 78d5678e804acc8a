"""Neighbourhood graph of demo poses: task-space neighbours plus temporal neighbours.

As in the paper (and ST-Isomap), neighbours come from distances in *task* space, not joint
space, plus the consecutive poses along each demo trajectory. The graph is symmetric and
connected: ``k`` grows until it is.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from drake_manifold.errors import InputError, as_array


class DisconnectedDataWarning(UserWarning):
    """The demos form separate clusters: the graph joins them only by long edges."""


#: A joining edge longer than this many median k-NN edges means the data are disconnected.
_JOIN_FACTOR = 5.0


@dataclass(frozen=True)
class NeighbourhoodGraph:
    """Undirected neighbour pairs of ``N`` poses.

    Attributes:
        edges: ``(M, 2)`` int, each undirected pair ``(i, j)`` once with ``i < j``.
        n_points: ``N``.
        k: the number of task-space neighbours per point that made the graph connected.
        temporal_edges: how many of the edges join consecutive poses of a trajectory.
    """

    edges: np.ndarray
    n_points: int
    k: int
    temporal_edges: int

    @property
    def n_edges(self) -> int:
        return len(self.edges)

    def degrees(self) -> np.ndarray:
        """Number of neighbours of each point, shape ``(N,)``."""
        return np.bincount(self.edges.ravel(), minlength=self.n_points)

    def is_connected(self) -> bool:
        return _n_components(self.edges, self.n_points) == 1

    def describe(self) -> dict:
        return {
            "n_points": self.n_points,
            "n_edges": self.n_edges,
            "k": self.k,
            "temporal_edges": self.temporal_edges,
            "mean_degree": float(self.degrees().mean()),
        }


def build_neighbourhood_graph(
    task_values: np.ndarray,
    trajectory: np.ndarray | None = None,
    k: int = 6,
    max_k: int | None = None,
    temporal: bool = True,
) -> NeighbourhoodGraph:
    """Neighbour pairs from task-space kNN plus temporal neighbours, forced connected.

    Args:
        task_values: ``(N, d)`` task values ``f(q_i)`` of the poses.
        trajectory: ``(N,)`` trajectory id of each pose; poses of one trajectory are in path
            order, and consecutive ones become neighbours. ``None``: no temporal edges.
        k: task-space neighbours per point to start with.
        max_k: give up (InputError) when the graph is still disconnected at this ``k``.
    """
    x = as_array(task_values, "task_values", (None, None))
    n = len(x)
    if n < 2:
        raise InputError(f"a neighbourhood graph needs at least 2 points, got {n}")
    if k < 1:
        raise InputError(f"k must be at least 1, got {k}")
    temporal_pairs = np.empty((0, 2), dtype=int)
    if temporal and trajectory is not None:
        trajectory = np.asarray(trajectory).reshape(-1)
        if trajectory.shape != (n,):
            raise InputError(f"trajectory must have shape ({n},), got {trajectory.shape}")
        same = np.flatnonzero(trajectory[1:] == trajectory[:-1])
        temporal_pairs = np.stack([same, same + 1], axis=1)
    tree = cKDTree(x)
    max_k = n - 1 if max_k is None else min(max_k, n - 1)
    k = min(k, n - 1)
    k_start = k
    initial_labels = None
    while True:
        _, neighbours = tree.query(x, k=k + 1)
        rows = np.repeat(np.arange(n), k)
        knn_pairs = np.stack([rows, neighbours[:, 1:].ravel()], axis=1)
        edges = _unique_undirected(np.vstack([knn_pairs, temporal_pairs]))
        if _n_components(edges, n) == 1:
            if initial_labels is not None:
                _warn_if_clusters(x, edges, initial_labels, k_start, k)
            temporal_count = len(_unique_undirected(temporal_pairs)) if len(temporal_pairs) else 0
            return NeighbourhoodGraph(edges, n, k, temporal_count)
        if initial_labels is None:
            initial_labels = _labels(edges, n)
        if k >= max_k:
            raise InputError(
                f"the neighbourhood graph is still disconnected with k={k}: the demos form "
                "separate clusters in task space"
            )
        k += 1


def _warn_if_clusters(
    x: np.ndarray, edges: np.ndarray, labels: np.ndarray, k_start: int, k: int
) -> None:
    """Warn when the edges that joined the components at ``k_start`` are all much longer
    than the graph's typical edge: the data are separate clusters, not one manifold."""
    lengths = np.linalg.norm(x[edges[:, 0]] - x[edges[:, 1]], axis=1)
    joining = labels[edges[:, 0]] != labels[edges[:, 1]]
    typical = float(np.median(lengths[~joining])) if np.any(~joining) else 0.0
    shortest = float(lengths[joining].min())
    if shortest > _JOIN_FACTOR * typical:
        warnings.warn(
            DisconnectedDataWarning(
                f"the data are disconnected: at k={k_start} the neighbourhood graph has "
                f"{labels.max() + 1} separate clusters, joined at k={k} only by edges of task "
                f"distance >= {shortest:.3g} ({shortest / max(typical, 1e-300):.0f}x the median "
                f"edge {typical:.3g}); a manifold learnt across the gap is not supported by "
                "data there"
            ),
            stacklevel=3,
        )


def _labels(edges: np.ndarray, n: int) -> np.ndarray:
    data = np.ones(len(edges))
    adjacency = coo_matrix((data, (edges[:, 0], edges[:, 1])), shape=(n, n))
    return connected_components(adjacency, directed=False)[1]


def _unique_undirected(pairs: np.ndarray) -> np.ndarray:
    pairs = np.sort(np.asarray(pairs, dtype=int).reshape(-1, 2), axis=1)
    pairs = pairs[pairs[:, 0] != pairs[:, 1]]
    return np.unique(pairs, axis=0)


def _n_components(edges: np.ndarray, n: int) -> int:
    data = np.ones(len(edges))
    adjacency = coo_matrix((data, (edges[:, 0], edges[:, 1])), shape=(n, n))
    return connected_components(adjacency, directed=False)[0]
