import numpy as np
import pytest

from drake_manifold.errors import InputError
from drake_manifold.learning.graph import DisconnectedDataWarning, build_neighbourhood_graph


def test_graph_is_symmetric_unique_and_connected():
    rng = np.random.default_rng(0)
    x = rng.uniform(size=(60, 2))
    graph = build_neighbourhood_graph(x, k=4)
    assert graph.is_connected()
    edges = graph.edges
    assert np.all(edges[:, 0] < edges[:, 1])
    assert len(np.unique(edges, axis=0)) == len(edges)
    assert graph.degrees().min() >= 4


def test_temporal_neighbours_join_consecutive_poses():
    x = np.stack([np.linspace(0, 1, 10), np.zeros(10)], axis=1)
    x = np.vstack([x, x + [0, 5]])  # two far-apart trajectories
    traj = np.repeat([0, 1], 10)
    with pytest.warns(DisconnectedDataWarning, match="2 separate clusters"):
        graph = build_neighbourhood_graph(x, traj, k=1)
    pairs = {tuple(e) for e in graph.edges}
    assert all((i, i + 1) in pairs for i in range(9))
    assert graph.temporal_edges == 18
    assert graph.is_connected()  # k grew until the two clusters joined
    assert graph.k > 1


def test_neighbours_come_from_task_space():
    # Two points near in task space are neighbours whatever their other coordinates.
    x = np.array([[0.0, 0.0], [0.01, 0.0], [1.0, 0.0], [1.01, 0.0]])
    with pytest.warns(DisconnectedDataWarning):  # two pairs 1 apart, 100x their own edge
        graph = build_neighbourhood_graph(x, k=1)
    assert (0, 1) in {tuple(e) for e in graph.edges}


def test_bad_input():
    with pytest.raises(InputError, match="NaN"):
        build_neighbourhood_graph(np.array([[0.0, np.nan], [1.0, 1.0]]))
    with pytest.raises(InputError, match="trajectory must have shape"):
        build_neighbourhood_graph(np.zeros((3, 2)) + np.arange(3)[:, None], np.zeros(2))
