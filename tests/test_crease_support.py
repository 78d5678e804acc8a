"""Where a creased manifold's demos lie (``planning.creases.support``): numpy and scipy only."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from drake_manifold.errors import InputError
from drake_manifold.planning.creases.support import (
    DemoSupport,
    check_crease_band,
    on_interior_rows,
)


def _grid_support(n: int = 10):
    # A square grid of demos, spacing 0.1, whose left half is set 0 and right half set 1:
    # the crease runs between x = 0.4 and x = 0.5.
    g = np.linspace(0.0, 0.9, n)
    X = np.array([(a, b) for a in g for b in g])
    labels = (X[:, 0] > 0.45).astype(int)
    return X, labels


@pytest.mark.parametrize("n", [10, 20])  # 100 demos compared at once, 400 through the tree
def test_nearest_is_the_k_d_tree_s_nearest_demo(n):
    X, labels = _grid_support(n)
    support = DemoSupport(X, labels, 2)
    probes = np.random.default_rng(0).uniform(-0.2, 1.1, size=(200, 2))
    np.testing.assert_array_equal(support.nearest(probes), cKDTree(X).query(probes)[1])
    assert support.nearest(probes[3]) == cKDTree(X).query(probes[3])[1]
    assert support.spacing == pytest.approx(0.9 / (n - 1))


def test_inside_keeps_points_among_their_own_demos_and_away_from_the_crease():
    X, labels = _grid_support()
    support = DemoSupport(X, labels, 2)
    points = np.array(
        [
            [0.10, 0.50],  # deep in set 0
            [0.35, 0.50],  # 1.5 spacings from set 1's first demos at x = 0.5
            [0.42, 0.50],  # 0.8 spacings from them
            [-0.3, 0.50],  # 3 spacings beyond set 0's demos
        ]
    )
    np.testing.assert_array_equal(support.inside(0, points, 1.0), [True, True, False, False])
    np.testing.assert_array_equal(support.inside(0, points, 2.0), [True, False, False, False])
    np.testing.assert_array_equal(support.inside(0, points, 0.0), [True, True, True, False])
    # An infinite band, or a set without demos: every point is moved exactly.
    assert not support.inside(0, points, np.inf).any()
    assert not DemoSupport(X, labels, 3).inside(2, points, 1.0).any()
    assert support.inside(0, np.empty((0, 2)), 1.0).shape == (0,)


def test_on_interior_rows_changes_only_the_rows_given_and_frames_them_by_the_ends():
    path = np.arange(12.0).reshape(6, 2)
    seen = []

    def double(framed):
        seen.append(framed.copy())
        return 2.0 * framed

    out = on_interior_rows(path, np.array([0, 2]), double)
    np.testing.assert_array_equal(seen[0], path[[0, 1, 3, 5]])
    expected = path.copy()
    expected[[1, 3]] *= 2.0
    np.testing.assert_array_equal(out, expected)
    assert on_interior_rows(path, np.array([], dtype=int), double) is not path
    assert len(seen) == 1  # no rows, no call
    # Every interior point: the function gets the path itself.
    np.testing.assert_array_equal(on_interior_rows(path, np.arange(4), double), 2.0 * path)
    assert seen[-1] is not None and np.array_equal(seen[-1], path) and len(seen) == 2


def test_a_crease_band_is_a_non_negative_number_of_spacings():
    assert check_crease_band(2) == 2.0 and check_crease_band(np.inf) == np.inf
    for bad in (-1.0, float("nan"), "wide", None):
        with pytest.raises(InputError, match="crease_band"):
            check_crease_band(bad)
