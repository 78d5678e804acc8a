"""Two far-apart clusters of demos: the graph still connects them (k grows) but says that
the data are disconnected; connected data stay quiet."""

import warnings

import numpy as np
import pytest

from drake_manifold.learning.graph import DisconnectedDataWarning, build_neighbourhood_graph


def test_two_far_clusters_warn_that_the_data_are_disconnected():
    rng = np.random.default_rng(0)
    x = np.vstack([rng.normal(0.0, 0.1, (20, 2)), rng.normal(10.0, 0.1, (20, 2))])
    with pytest.warns(DisconnectedDataWarning, match="data are disconnected.*2 separate"):
        graph = build_neighbourhood_graph(x, k=3)
    assert graph.is_connected() and graph.k > 3


def test_sparse_but_connected_data_do_not_warn():
    x = np.random.default_rng(1).uniform(0.0, 1.0, (200, 2))
    with warnings.catch_warnings():
        warnings.simplefilter("error", DisconnectedDataWarning)
        graph = build_neighbourhood_graph(x, k=1)
    assert graph.k > 1  # k did grow, for ordinary gaps
