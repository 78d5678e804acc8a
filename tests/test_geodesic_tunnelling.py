"""Near the cut locus the geodesic must not tunnel: on exact tangent fields
of a cylinder and a flat torus, a path that jumps across in one segment is not converged
(with its reason), and the default planner finds the equally spaced geodesic instead."""

import numpy as np
import pytest

from drake_manifold.planning.geodesic import GeodesicPlanner


class CylinderField:
    """The unit cylinder x² + y² = 1 in R³: H = [(-y, x, 0), (0, 0, 1)] (exact)."""

    def tangent_basis(self, Q):
        H = np.zeros((len(Q), 3, 2))
        H[:, 0, 0], H[:, 1, 0], H[:, 2, 1] = -Q[:, 1], Q[:, 0], 1.0
        return H

    def tangent_basis_jacobian(self, Q):
        J = np.zeros((len(Q), 3, 2, 3))
        J[:, 0, 0, 1], J[:, 1, 0, 0] = -1.0, 1.0
        return J

    @staticmethod
    def point(a, b):
        return np.array([np.cos(a), np.sin(a), b])


class FlatTorusField:
    """The flat torus (cos a, sin a, cos b, sin b) in R⁴ (exact)."""

    def tangent_basis(self, Q):
        H = np.zeros((len(Q), 4, 2))
        H[:, 0, 0], H[:, 1, 0] = -Q[:, 1], Q[:, 0]
        H[:, 2, 1], H[:, 3, 1] = -Q[:, 3], Q[:, 2]
        return H

    def tangent_basis_jacobian(self, Q):
        J = np.zeros((len(Q), 4, 2, 4))
        J[:, 0, 0, 1], J[:, 1, 0, 0] = -1.0, 1.0
        J[:, 2, 1, 3], J[:, 3, 1, 2] = -1.0, 1.0
        return J

    @staticmethod
    def point(a, b):
        return np.array([np.cos(a), np.sin(a), np.cos(b), np.sin(b)])


def _queries(field, n=20, seed=0):
    """Endpoints almost opposite (just short of π apart): two nearly equal geodesics."""
    rng = np.random.default_rng(seed)
    torus = isinstance(field, FlatTorusField)
    out = []
    for _ in range(n):
        a0, b0 = rng.uniform(0, 2 * np.pi, 2)
        da, db = np.pi - rng.uniform(0.001, 0.05, 2)
        db = db if torus else rng.uniform(-0.3, 0.3)
        start = field.point(a0, b0 if torus else 0.0)
        end = field.point(a0 + da, b0 + db if torus else db)
        out.append((start, end, float(np.hypot(da, db))))
    return out


def _spacing(path):
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    return seg.max() / np.median(seg)


@pytest.mark.parametrize("field", [CylinderField(), FlatTorusField()], ids=["cylinder", "torus"])
def test_a_tunnelling_path_is_not_converged(field):
    planner = GeodesicPlanner(field, n_via=20, init="linear")
    flagged = 0
    for start, end, _ in _queries(field):
        result = planner.plan(start, end)
        if _spacing(result.path) > 1.25:
            assert not result.converged and result.reason
            flagged += "not equally spaced" in result.reason
        else:
            assert result.converged == (result.reason == "")
    # Before the check these reported converged=True with a residual of 1e-13.
    assert flagged >= 5


@pytest.mark.parametrize("field", [CylinderField(), FlatTorusField()], ids=["cylinder", "torus"])
def test_the_default_planner_finds_the_geodesic_near_the_cut_locus(field):
    planner = GeodesicPlanner(field, n_via=20)
    converged = 0
    for start, end, distance in _queries(field):
        result = planner.plan(start, end)
        if not result.converged:
            assert result.reason  # honest, never a short cut reported as converged
            continue
        converged += 1
        assert result.manifold_residual < 1e-9 and _spacing(result.path) < 1.01
        # The polyline of 19 chords is a little shorter than the geodesic, never 29-78 %.
        assert 0.99 * distance < result.length <= distance + 1e-9
    assert converged >= 18
