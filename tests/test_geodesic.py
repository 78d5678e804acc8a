"""Tests of the geodesic planner on analytic tangent fields (no learnt model needed).

Fields used here:
* ``PlaneField``: a constant D x d basis: the manifolds are flat d-planes.
* ``SphereField``: columns (z, 0, -x) and (0, z, -y), orthogonal to q everywhere, so the
  leaves are the spheres |q| = const; a basis (not orthonormal) for z > 0.
* ``ScaledSphereField``: SphereField times a q-dependent invertible 2 x 2 mix: same spans,
  badly scaled and non-orthogonal columns.
* ``GraphField``: the graphs q[d:] = g(q[:d]) + c of a smooth g (curved, integrable).
* ``HeisenbergField``: span{(1, 0, a y), (0, 1, 0)}: not integrable, like a learnt field
  that is slightly inconsistent.
"""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.trajectories import PiecewisePolynomial

from drake_manifold.errors import InputError
from drake_manifold.planning.geodesic import (
    GeodesicPlanner,
    GeodesicResult,
    TangentField,
    TaskGoalResult,
    manifold_residual,
    path_length,
)

# ----------------------------------------------------------------------------- fields


class PlaneField:
    def __init__(self, basis: np.ndarray):
        self.basis = np.asarray(basis, dtype=float)

    def tangent_basis(self, Q):
        return np.broadcast_to(self.basis, (len(Q), *self.basis.shape)).copy()

    def tangent_basis_jacobian(self, Q):
        D, d = self.basis.shape
        return np.zeros((len(Q), D, d, D))


class SphereField:
    def tangent_basis(self, Q):
        Q = np.asarray(Q, dtype=float)
        x, y, z = Q.T
        H = np.zeros((len(Q), 3, 2))
        H[:, 0, 0], H[:, 2, 0] = z, -x
        H[:, 1, 1], H[:, 2, 1] = z, -y
        return H

    def tangent_basis_jacobian(self, Q):
        dH = np.zeros((len(Q), 3, 2, 3))
        dH[:, 0, 0, 2] = 1.0
        dH[:, 2, 0, 0] = -1.0
        dH[:, 1, 1, 2] = 1.0
        dH[:, 2, 1, 1] = -1.0
        return dH


class ScaledSphereField(SphereField):
    """H(q) A(q) with A = [[2 + x, 0.3 + y], [0.5 z, 1 + x^2]], invertible for |q| <= 1."""

    @staticmethod
    def _mix(Q):
        x, y, z = np.asarray(Q, dtype=float).T
        A = np.empty((len(Q), 2, 2))
        A[:, 0, 0], A[:, 0, 1] = 2.0 + x, 0.3 + y
        A[:, 1, 0], A[:, 1, 1] = 0.5 * z, 1.0 + x**2
        dA = np.zeros((len(Q), 2, 2, 3))
        dA[:, 0, 0, 0] = 1.0
        dA[:, 0, 1, 1] = 1.0
        dA[:, 1, 0, 2] = 0.5
        dA[:, 1, 1, 0] = 2.0 * x
        return A, dA

    def tangent_basis(self, Q):
        A, _ = self._mix(Q)
        return super().tangent_basis(Q) @ A

    def tangent_basis_jacobian(self, Q):
        H = super().tangent_basis(Q)
        dH = super().tangent_basis_jacobian(Q)
        A, dA = self._mix(Q)
        return np.einsum("nalb,nlk->nakb", dH, A) + np.einsum("nal,nlkb->nakb", H, dA)


class GraphField:
    """Leaves q[d:] = g(q[:d]) + c with g_a(u) = A_a sin(W_a . u)."""

    def __init__(self, D: int = 6, d: int = 2, seed: int = 0):
        rng = np.random.default_rng(seed)
        self.D, self.d = D, d
        self.A = 0.5 * rng.standard_normal(D - d)
        self.W = rng.standard_normal((D - d, d))

    def g(self, U):
        return self.A * np.sin(np.atleast_2d(U) @ self.W.T)

    def tangent_basis(self, Q):
        c = np.cos(Q[:, : self.d] @ self.W.T)
        H = np.zeros((len(Q), self.D, self.d))
        H[:, : self.d, :] = np.eye(self.d)
        H[:, self.d :, :] = (self.A * c)[:, :, None] * self.W[None]
        return H

    def tangent_basis_jacobian(self, Q):
        s = np.sin(Q[:, : self.d] @ self.W.T)
        dH = np.zeros((len(Q), self.D, self.d, self.D))
        dH[:, self.d :, :, : self.d] = (
            -(self.A * s)[:, :, None, None] * self.W[None, :, :, None] * self.W[None, :, None, :]
        )
        return dH

    def on_leaf(self, u, c):
        return np.concatenate([u, self.g(u)[0] + c])


class HeisenbergField:
    def __init__(self, a: float):
        self.a = a

    def tangent_basis(self, Q):
        H = np.zeros((len(Q), 3, 2))
        H[:, 0, 0] = 1.0
        H[:, 1, 1] = 1.0
        H[:, 2, 0] = self.a * Q[:, 1]
        return H

    def tangent_basis_jacobian(self, Q):
        dH = np.zeros((len(Q), 3, 2, 3))
        dH[:, 2, 0, 1] = self.a
        return dH


def sphere_point(polar_deg: float, azimuth_deg: float) -> np.ndarray:
    t, p = np.radians(polar_deg), np.radians(azimuth_deg)
    return np.array([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)])


def slerp(a: np.ndarray, b: np.ndarray, n: int) -> np.ndarray:
    omega = np.arccos(np.clip(a @ b, -1.0, 1.0))
    t = np.linspace(0.0, 1.0, n)[:, None]
    return (np.sin((1 - t) * omega) * a + np.sin(t * omega) * b) / np.sin(omega)


# ------------------------------------------------------------------- the test fields


@pytest.mark.parametrize(
    "field, D",
    [
        (SphereField(), 3),
        (ScaledSphereField(), 3),
        (GraphField(), 6),
        (HeisenbergField(0.3), 3),
    ],
)
def test_analytic_jacobians_of_the_test_fields_match_finite_differences(field, D):
    rng = np.random.default_rng(3)
    Q = 0.4 * rng.standard_normal((5, D))
    if D == 3:
        Q[:, 2] = np.abs(Q[:, 2]) + 0.3
    h = 1e-6
    numeric = np.empty((5, D, field.tangent_basis(Q).shape[2], D))
    for b in range(D):
        e = np.zeros(D)
        e[b] = h
        numeric[..., b] = (field.tangent_basis(Q + e) - field.tangent_basis(Q - e)) / (2 * h)
    np.testing.assert_allclose(field.tangent_basis_jacobian(Q), numeric, atol=1e-8)
    assert isinstance(field, TangentField)


# ------------------------------------------------------------------------ pose -> pose


def test_flat_manifold_gives_the_straight_equally_spaced_line():
    rng = np.random.default_rng(0)
    B = rng.standard_normal((5, 2)) * np.array([1.0, 3.0])  # non-orthonormal basis
    q0 = rng.standard_normal(5)
    q1 = q0 + B @ np.array([0.7, -0.4])
    result = GeodesicPlanner(PlaneField(B), n_via=17).plan(q0, q1)
    assert isinstance(result, GeodesicResult)
    assert result.converged
    assert result.path.shape == (17, 5)
    np.testing.assert_allclose(result.path, np.linspace(q0, q1, 17), atol=1e-9, rtol=0)
    assert np.array_equal(result.path[0], q0) and np.array_equal(result.path[-1], q1)
    assert result.length == pytest.approx(np.linalg.norm(q1 - q0), rel=1e-12)
    assert result.manifold_residual < 1e-12


@pytest.mark.parametrize("arc_deg", [2.0, 30.0, 90.0, 150.0])
def test_sphere_path_is_the_great_circle(arc_deg):
    a = sphere_point(arc_deg / 2, 20.0)
    b = sphere_point(arc_deg / 2, 200.0)  # over the pole: arc_deg apart
    result = GeodesicPlanner(SphereField(), n_via=30).plan(a, b)
    assert result.converged
    radius = np.linalg.norm(result.path, axis=1)
    assert np.max(np.abs(radius - 1.0)) < 1e-9
    np.testing.assert_allclose(result.path, slerp(a, b, 30), atol=1e-9, rtol=0)
    assert result.length == pytest.approx(29 * 2 * np.sin(np.radians(arc_deg) / 58), rel=1e-9)


def test_returned_residual_is_tiny_and_matches_the_module_function():
    field = SphereField()
    a, b = sphere_point(40, 0), sphere_point(50, 120)
    result = GeodesicPlanner(field).plan(a, b)
    assert result.manifold_residual < 1e-10
    assert manifold_residual(field, result.path) == pytest.approx(
        result.manifold_residual, abs=1e-13
    )
    # The chord itself leaves the sphere's tangent spaces: the residual sees that.
    chord = np.linspace(a, b, 30)
    assert manifold_residual(field, chord) > 1e-3
    assert path_length(result.path) == pytest.approx(result.length, rel=1e-14)


def test_non_orthonormal_scaled_basis_gives_the_same_path():
    a, b = sphere_point(60, 10), sphere_point(45, 170)
    plain = GeodesicPlanner(SphereField()).plan(a, b)
    scaled = GeodesicPlanner(ScaledSphereField()).plan(a, b)
    assert plain.converged and scaled.converged
    np.testing.assert_allclose(scaled.path, plain.path, atol=1e-9, rtol=0)
    assert scaled.manifold_residual < 1e-10


def test_curved_manifold_error_is_the_midpoint_discretisation_and_shrinks_as_h_squared():
    field = GraphField(D=6, d=2, seed=1)
    c = np.array([0.1, -0.2, 0.05, 0.3])
    a = field.on_leaf(np.array([-0.6, 0.2]), c)
    b = field.on_leaf(np.array([0.7, -0.5]), c)
    off = []
    for n in (30, 60):
        result = GeodesicPlanner(field, n_via=n).plan(a, b)
        assert result.converged
        off.append(np.max(np.abs(result.path[:, 2:] - field.g(result.path[:, :2]) - c)))
    assert off[0] < 1e-4
    assert off[1] < off[0] / 3.0  # second order in the segment length


def test_inconsistent_field_gives_a_compromise_not_a_detour():
    # The endpoint is off the field's "leaf" through the start (as with a learnt model).
    # An exact equality-constrained optimum would loop sideways to gain height; the planner
    # keeps the straight path and reports the inconsistency as the residual.
    result = GeodesicPlanner(HeisenbergField(0.1)).plan([0.0, 0.0, 0.0], [1.0, 0.0, 0.01])
    assert result.converged
    assert np.max(np.abs(result.path[:, 1])) < 1e-12
    assert result.manifold_residual == pytest.approx(0.01, rel=1e-3)


def test_warm_start_from_a_previous_path_converges_at_once():
    planner = GeodesicPlanner(SphereField())
    a, b = sphere_point(70, 0), sphere_point(70, 180)
    cold = planner.plan(a, b)
    warm = planner.plan(a, b, initial_path=cold.path)
    assert warm.converged and warm.iterations <= 1
    np.testing.assert_allclose(warm.path, cold.path, atol=1e-12)
    coarse = planner.plan(a, b, initial_path=cold.path[::4])  # 8 rows, resampled to 30
    assert coarse.converged and coarse.path.shape == (30, 3)
    np.testing.assert_allclose(coarse.path, cold.path, atol=1e-9)


def test_marching_initialisation_gives_the_same_path():
    a, b = sphere_point(80, 0), sphere_point(80, 170)
    linear = GeodesicPlanner(SphereField(), init="linear").plan(a, b)
    march = GeodesicPlanner(SphereField(), init="march").plan(a, b)
    assert linear.converged and march.converged
    np.testing.assert_allclose(march.path, linear.path, atol=1e-9)


def test_iteration_cap_reports_not_converged_with_a_finite_path():
    a, b = sphere_point(75, 0), sphere_point(75, 180)
    result = GeodesicPlanner(SphereField(), max_iter=1, init="linear").plan(a, b)
    assert not result.converged
    assert result.iterations == 1
    assert np.all(np.isfinite(result.path))
    assert np.array_equal(result.path[0], a) and np.array_equal(result.path[-1], b)
    assert np.isfinite(result.manifold_residual)


def test_coincident_endpoints_give_the_constant_path():
    q = sphere_point(30, 30)
    result = GeodesicPlanner(SphereField(), n_via=7).plan(q, q.copy())
    assert result.converged and result.length == 0.0 and result.manifold_residual == 0.0
    np.testing.assert_array_equal(result.path, np.repeat(q[None], 7, axis=0))
    trajectory = result.as_trajectory(2.0)
    np.testing.assert_allclose(trajectory.value(1.0).ravel(), q)


# ----------------------------------------------------------------------- trajectories


def test_as_trajectory_passes_through_the_via_points_in_the_given_time():
    a, b = sphere_point(50, 0), sphere_point(50, 150)
    result = GeodesicPlanner(SphereField(), n_via=12).plan(a, b)
    trajectory = result.as_trajectory(duration=3.0, start_time=1.5)
    assert isinstance(trajectory, PiecewisePolynomial)
    assert trajectory.start_time() == pytest.approx(1.5)
    assert trajectory.end_time() == pytest.approx(4.5)
    breaks = np.array(trajectory.get_segment_times())
    # Equally spaced via points, time proportional to arc length: equally spaced breaks.
    np.testing.assert_allclose(np.diff(breaks), 3.0 / 11, rtol=1e-9)
    for t, q in zip(breaks, result.path, strict=True):
        np.testing.assert_allclose(trajectory.value(t).ravel(), q, atol=1e-12)
    velocity = trajectory.derivative(1)
    np.testing.assert_allclose(velocity.value(1.5).ravel(), 0.0, atol=1e-12)
    np.testing.assert_allclose(velocity.value(4.5).ravel(), 0.0, atol=1e-12)
    for kind in ("pchip", "linear"):
        other = result.as_trajectory(3.0, kind=kind)
        np.testing.assert_allclose(other.value(3.0).ravel(), result.path[-1], atol=1e-12)
    with pytest.raises(InputError, match="duration"):
        result.as_trajectory(0.0)
    with pytest.raises(InputError, match="kind"):
        result.as_trajectory(1.0, kind="quintic")


# ------------------------------------------------------------------ pose -> task goal


def _xy(q):
    return q[:2].copy()


def _xy_jacobian(q):
    return np.eye(2, 3)


@pytest.mark.parametrize("field", [SphereField(), ScaledSphereField()])
def test_reach_task_goal_on_the_sphere(field):
    planner = GeodesicPlanner(field)
    q0 = sphere_point(35, 10)
    goal = np.array([-0.3, 0.45])
    result = planner.reach_task_goal(q0, goal, _xy, _xy_jacobian)
    assert isinstance(result, TaskGoalResult)
    assert result.converged
    assert result.task_error < 1e-9
    assert np.linalg.norm(_xy(result.pose) - goal) == pytest.approx(result.task_error)
    assert abs(np.linalg.norm(result.pose) - 1.0) < 1e-6
    assert result.poses.shape[1] == 3 and result.poses.shape[0] >= 21  # n_substeps = 20
    np.testing.assert_array_equal(result.poses[0], q0)
    np.testing.assert_array_equal(result.poses[-1], result.pose)
    assert np.max(np.abs(np.linalg.norm(result.poses, axis=1) - 1.0)) < 1e-6
    # The integration follows the straight task-space line from f(q0) to the goal.
    x0 = _xy(q0)
    u = (goal - x0) / np.linalg.norm(goal - x0)
    rel = result.poses[:, :2] - x0
    off_line = rel - np.outer(rel @ u, u)
    assert np.max(np.linalg.norm(off_line, axis=1)) < 1e-9
    assert np.all(np.diff(rel @ u) >= 0.0)  # monotone progress towards the goal
    # The pose reached is where the sphere meets the goal: z = sqrt(1 - |x|^2).
    assert result.pose[2] == pytest.approx(np.sqrt(1.0 - goal @ goal), abs=1e-6)


def test_reach_task_goal_reports_an_unreachable_goal_instead_of_raising():
    planner = GeodesicPlanner(SphereField())
    result = planner.reach_task_goal(sphere_point(30, 0), np.array([1.3, 0.2]), _xy, _xy_jacobian)
    assert not result.converged
    assert result.task_error > 0.1
    assert np.all(np.isfinite(result.pose))
    assert np.linalg.norm(_xy(result.pose) - [1.3, 0.2]) == pytest.approx(result.task_error)


def test_reach_task_goal_bad_input():
    planner = GeodesicPlanner(SphereField())
    q0 = sphere_point(30, 0)
    with pytest.raises(InputError, match="x_goal"):
        planner.reach_task_goal(q0, [np.nan, 0.0], _xy, _xy_jacobian)
    with pytest.raises(InputError, match="q_start"):
        planner.reach_task_goal(q0[:, None], [0.1, 0.0], _xy, _xy_jacobian)
    with pytest.raises(InputError, match="task_map"):
        planner.reach_task_goal(q0, [0.1, 0.0, 0.0], _xy, _xy_jacobian)
    with pytest.raises(InputError, match="task_jacobian"):
        planner.reach_task_goal(q0, [0.1, 0.0], _xy, lambda q: np.eye(2))
    with pytest.raises(InputError, match="n_substeps"):
        planner.reach_task_goal(q0, [0.1, 0.0], _xy, _xy_jacobian, n_substeps=0)


# --------------------------------------------------------------------------- bad input


def test_plan_bad_input_raises_input_error():
    planner = GeodesicPlanner(SphereField())
    a, b = sphere_point(30, 0), sphere_point(30, 90)
    with pytest.raises(InputError, match="q_end"):
        planner.plan(a, b[:2])
    with pytest.raises(InputError, match="q_start"):
        planner.plan(np.stack([a, a]), b)
    with pytest.raises(InputError, match="NaN"):
        planner.plan(a, [np.nan, 0.0, 1.0])
    with pytest.raises(InputError, match="initial_path"):
        planner.plan(a, b, initial_path=np.zeros((30, 2)))
    with pytest.raises(InputError, match="initial_path"):
        planner.plan(a, b, initial_path=np.full((30, 3), np.inf))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"n_via": 2}, "n_via"),
        ({"n_via": 10.5}, "n_via"),
        ({"max_iter": 0}, "max_iter"),
        ({"tol": -1.0}, "tol"),
        ({"tol": np.nan}, "tol"),
        ({"init": "spline"}, "init"),
    ],
)
def test_planner_bad_settings_raise_input_error(kwargs, match):
    with pytest.raises(InputError, match=match):
        GeodesicPlanner(SphereField(), **kwargs)


def test_field_without_the_protocol_or_with_wrong_shapes_raises_input_error():
    with pytest.raises(InputError, match="TangentField"):
        GeodesicPlanner(object())

    class WrongJacobian(SphereField):
        def tangent_basis_jacobian(self, Q):
            return np.zeros((len(Q), 3, 2))

    class WrongBasis(SphereField):
        def tangent_basis(self, Q):
            return np.zeros((len(Q), 4, 2))  # a 4-D field used with 3-D poses

    a, b = sphere_point(30, 0), sphere_point(30, 90)
    with pytest.raises(InputError, match="tangent_basis_jacobian"):
        GeodesicPlanner(WrongJacobian()).plan(a, b)
    with pytest.raises(InputError, match=r"tangent_basis must return shape \(N, 3, d\)"):
        GeodesicPlanner(WrongBasis()).plan(a, b)
    with pytest.raises(InputError, match="tangent_basis"):
        GeodesicPlanner(WrongBasis()).reach_task_goal(a, [0.1, 0.2], _xy, _xy_jacobian)


def test_field_returning_nan_is_an_error_not_a_nan_path():
    class NanField(SphereField):
        def tangent_basis(self, Q):
            return np.full((len(Q), 3, 2), np.nan)

    with pytest.raises(InputError, match="NaN"):
        GeodesicPlanner(NanField()).plan(sphere_point(30, 0), sphere_point(30, 90))


def test_auto_falls_back_to_marching_when_the_straight_line_leaves_the_support():
    class SupportedSphere(SphereField):
        """NaN inside |q| < 0.9, as a learnt field is meaningless far from its data."""

        def tangent_basis(self, Q):
            H = super().tangent_basis(Q)
            H[np.linalg.norm(Q, axis=1) < 0.9] = np.nan
            return H

    a, b = sphere_point(45, 0), sphere_point(45, 180)  # the chord dips to radius 0.71
    with pytest.raises(InputError, match="NaN"):
        GeodesicPlanner(SupportedSphere(), init="linear").plan(a, b)
    result = GeodesicPlanner(SupportedSphere()).plan(a, b)
    assert result.converged
    np.testing.assert_allclose(result.path, slerp(a, b, 30), atol=1e-9)
