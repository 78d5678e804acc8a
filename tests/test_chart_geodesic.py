"""The chart geodesic: a discrete geodesic in chart coordinates (docs/DESIGN.md §13.1).

Logic on synthetic charts first (a plane, a cylinder whose geodesics are helices, a curved
graph), then the 3-link arm against the optimiser and the LSML geodesic."""

import numpy as np
import pytest

from drake_manifold.errors import InputError
from drake_manifold.learning.chart import SensitivityChart
from drake_manifold.planning.chart_geodesic import (
    ChartGeodesicPlanner,
    ChartGeodesicResult,
    _band_pattern,
    _gram_extremes,
)
from drake_manifold.skills.demos import DemoSet


def _grid(lower, upper, n):
    g0, g1 = np.meshgrid(np.linspace(lower[0], upper[0], n), np.linspace(lower[1], upper[1], n))
    return np.stack([g0.ravel(), g1.ravel()], -1), np.repeat(np.arange(n), n)


def _chart(pose, tangent, task_map, lower, upper, n=7):
    """A chart fitted on an ``n x n`` grid of exact poses ``pose(x)`` and sensitivities
    ``tangent(x)`` (``(N, D, d)``)."""
    x, rows = _grid(lower, upper, n)
    demos = DemoSet(pose(x), x, rows)
    return SensitivityChart(task_map, on_failure="keep").fit(demos, tangent(x))


# A cylinder of radius 1: x = (angle, height) -> q = (cos, sin, height). Its geodesics are
# helices, and a chord depends only on the angle and height steps, so the discrete geodesic
# has equal steps in both.
def _cylinder(x):
    return np.stack([np.cos(x[:, 0]), np.sin(x[:, 0]), x[:, 1]], -1)


def _cylinder_tangent(x):
    zero, one = np.zeros(len(x)), np.ones(len(x))
    columns = [
        np.stack([-np.sin(x[:, 0]), np.cos(x[:, 0]), zero], -1),
        np.stack([zero] * 2 + [one], -1),
    ]
    return np.stack(columns, -1)


def _cylinder_task(q):
    q = np.atleast_2d(q)
    return np.stack([np.arctan2(q[:, 1], q[:, 0]), q[:, 2]], -1)


# A curved graph over the task plane: q = (x0, x1, bump(x)).
def _bump(x):
    return np.stack([x[:, 0], x[:, 1], 0.6 * np.exp(-(x[:, 0] ** 2 + x[:, 1] ** 2))], -1)


def _bump_tangent(x):
    g = 0.6 * np.exp(-(x[:, 0] ** 2 + x[:, 1] ** 2))
    zero, one = np.zeros(len(x)), np.ones(len(x))
    columns = [
        np.stack([one, zero, -2 * x[:, 0] * g], -1),
        np.stack([zero, one, -2 * x[:, 1] * g], -1),
    ]
    return np.stack(columns, -1)


def _bump_task(q):
    return np.atleast_2d(q)[:, :2]


@pytest.fixture(scope="module")
def cylinder():
    return _chart(_cylinder, _cylinder_tangent, _cylinder_task, (0.0, 0.0), (1.6, 1.0))


@pytest.fixture(scope="module")
def bump():
    return _chart(_bump, _bump_tangent, _bump_task, (-1.5, -1.5), (1.5, 1.5), n=9)


def test_the_chart_hessian_is_the_derivative_of_its_jacobian(monkeypatch):
    from drake_manifold.learning.chart import _Interpolant

    X = _grid((-1.0, -1.0), (1.0, 1.0), 5)[0]
    rng = np.random.default_rng(1)
    chart = _Interpolant.fit(X, _bump(X), rng.normal(size=(25, 3, 2)), eps2=1.0, ridge=1e-12)
    z = rng.uniform(-3.0, 3.0, (10, 2))  # inside and far outside
    H = chart.hessian(z)
    h = 1e-5  # central differences of the analytic Jacobian: O(h²) off, and rounding / h
    numeric = np.stack(
        [(chart(z + h * e, True)[1] - chart(z - h * e, True)[1]) / (2 * h) for e in np.eye(2)], -1
    )
    assert H.shape == (10, 3, 2, 2) and np.allclose(H, H.transpose(0, 1, 3, 2))
    assert np.abs(H - numeric).max() < 1e-6 * np.abs(H).max()
    # Many rows are evaluated in blocks of rows, with the values of one block (the same bits
    # here and on the shipped phase charts; BLAS does not promise them in general).
    from drake_manifold.learning import chart as chart_module

    many = rng.uniform(-3.0, 3.0, (3 * chart_module._HESSIAN_ROWS + 5, 2))
    blocked = chart.hessian(many)
    monkeypatch.setattr(chart_module, "_HESSIAN_ROWS", len(many))
    assert np.allclose(blocked, chart.hessian(many), rtol=0, atol=1e-13 * np.abs(blocked).max())


@pytest.mark.parametrize("d", [1, 2, 3])
def test_gram_extremes_match_eigvalsh_and_see_lost_rank(d):
    T = np.random.default_rng(d).normal(size=(20, 4, d))
    T[0] *= 1e-9
    T[1, :, -1] = 2.0 * T[1, :, 0]  # collinear columns: rank d - 1 (0 for d = 1 after *0)
    if d == 1:
        T[1] = 0.0
    gram = T.transpose(0, 2, 1) @ T
    low, high = _gram_extremes(gram)
    values = np.linalg.eigvalsh(gram)
    assert np.allclose(high, values[:, -1], rtol=1e-12)
    assert np.allclose(low, np.maximum(values[:, 0], 0.0), rtol=1e-9, atol=1e-14 * high.max())
    assert low[1] <= 1e-14 * high[1]


def test_band_pattern_assembles_the_block_tridiagonal_matrix():
    m, d = 4, 2
    rng = np.random.default_rng(0)
    diag = rng.normal(size=(m, d, d))
    diag = diag + diag.transpose(0, 2, 1)
    sub = rng.normal(size=(m - 1, d, d))
    flat, order, shape = _band_pattern(m, d)
    abT = np.zeros(shape)
    abT.ravel()[flat] = np.concatenate([diag, sub]).reshape(-1)[order]
    ab = abT.T  # LAPACK's lower band storage: A[i, j] at ab[i - j, j]
    dense = np.zeros((m * d, m * d))
    for j in range(m):
        dense[j * d : (j + 1) * d, j * d : (j + 1) * d] = diag[j]
    for j in range(m - 1):
        dense[(j + 1) * d : (j + 2) * d, j * d : (j + 1) * d] = sub[j]
    for i in range(m * d):
        for j in range(max(0, i - shape[1] + 1), i + 1):
            assert ab[i - j, j] == dense[i, j]


def test_the_geodesic_on_a_cylinder_is_the_helix(cylinder):
    x_a, x_b = np.array([0.2, 0.1]), np.array([1.4, 0.9])
    q_a, q_b = _cylinder(np.stack([x_a, x_b]))
    result = ChartGeodesicPlanner(cylinder, n_via=15).plan(q_a, q_b)
    assert isinstance(result, ChartGeodesicResult) and result.converged, result.reason
    assert np.array_equal(result.path[0], q_a) and np.array_equal(result.path[-1], q_b)
    t = np.linspace(0.0, 1.0, 15)[:, None]
    helix = _cylinder((1 - t) * x_a + t * x_b)
    assert np.abs(result.path - helix).max() < 1e-5  # the chart's own error is ~1e-6
    assert np.allclose(result.task_path, _cylinder_task(result.path), atol=1e-12)
    assert np.isclose(result.length, np.linalg.norm(np.diff(result.path, axis=0), axis=1).sum())
    assert result.end_offset.shape == (2,) and result.end_offset.max() < 1e-6
    assert 1 <= result.iterations <= 6 and result.solve_time_s > 0


def test_on_a_curved_graph_the_geodesic_is_shorter_than_the_task_line_and_stationary(bump):
    q_a, q_b = _bump(np.array([[-1.0, -0.3], [1.1, 0.4]]))
    planner = ChartGeodesicPlanner(bump, n_via=25)
    result = planner.plan(q_a, q_b)
    # Gauss-Newton alone contracts slowly here (18 steps): the curvature term matters, and
    # the iteration switches to Newton's.
    assert result.converged and result.iterations <= 8, (result.iterations, result.reason)
    line = bump.plan_path(q_a, q_b, 25)  # the chart's straight task line
    length = np.linalg.norm(np.diff(line, axis=0), axis=1).sum()
    assert result.length < length - 1e-4  # it bends round the bump instead of over it
    # On the surface (the chart reproduces the exact graph to ~1e-4 here) ...
    assert np.abs(result.path - _bump(result.task_path)).max() < 1e-3
    # ... with no tangential force left: T_jᵀ (2 q_j - q_{j-1} - q_{j+1}) = 0 at every via
    # point, and equally spaced up to the curvature.
    z = bump.chart_coordinates(result.task_path[1:-1])
    _, T = bump.chart_poses(z, jacobian=True)
    second = 2 * result.path[1:-1] - result.path[:-2] - result.path[2:]
    assert np.abs(np.einsum("jak,ja->jk", T, second)).max() < 1e-9
    segments = np.linalg.norm(np.diff(result.path, axis=0), axis=1)
    assert segments.max() < 1.05 * segments.min()
    # The via poses are the chart's corrected poses at their own task values.
    corrected = bump.correct(result.task_path[1:-1])
    assert corrected.converged.all()
    assert np.abs(corrected.q - result.path[1:-1]).max() < 1e-8


def test_a_plane_gives_the_straight_joint_line():
    B = np.array([[1.0, 0.5], [-0.3, 1.0], [0.2, 0.7]])

    def plane(x):
        return x @ B.T + np.array([0.1, -0.2, 0.3])

    A = np.linalg.pinv(B)  # the task map of the plane's points
    chart = _chart(
        plane,
        lambda x: np.repeat(B[None], len(x), axis=0),
        lambda q: (np.atleast_2d(q) - np.array([0.1, -0.2, 0.3])) @ A.T,
        (0.0, 0.0),
        (1.0, 1.0),
        n=4,
    )
    q_a, q_b = plane(np.array([[0.1, 0.9], [0.8, 0.2]]))
    result = ChartGeodesicPlanner(chart, n_via=9).plan(q_a, q_b)
    t = np.linspace(0.0, 1.0, 9)[:, None]
    assert result.converged and np.abs(result.path - ((1 - t) * q_a + t * q_b)).max() < 1e-9


def test_an_end_pose_off_the_chart_is_kept_and_measured(cylinder):
    q_a, q_b = _cylinder(np.array([[0.3, 0.2], [1.2, 0.8]]))
    off = q_a * 1.01  # 1 cm radially outwards: normal to the cylinder
    result = ChartGeodesicPlanner(cylinder, n_via=10).plan(off, q_b)
    assert result.converged and np.array_equal(result.path[0], off)
    assert np.isclose(result.end_offset[0], 0.01, rtol=1e-3) and result.end_offset[1] < 1e-6
    assert np.abs(result.path[1:-1] - _cylinder(result.task_path[1:-1])).max() < 1e-5


def test_a_chart_without_tangents_is_reported_not_solved():
    # A chart through one pose with zero sensitivities: dq/dz = 0 everywhere (up to
    # rounding), so the path energy does not depend on the via points.
    x, rows = _grid((0.0, 0.0), (1.0, 1.0), 4)
    flat = DemoSet(np.tile([0.3, -0.2, 0.5], (len(x), 1)), x, rows)
    chart = SensitivityChart(_bump_task, on_failure="keep").fit(flat, np.zeros((len(x), 3, 2)))
    q_a, q_b = np.array([0.2, 0.3, 0.5]), np.array([0.7, 0.6, 0.5])
    result = ChartGeodesicPlanner(chart, n_via=6).plan(q_a, q_b)
    assert not result.converged and "lost rank" in result.reason
    assert np.isnan(result.end_offset).all()  # no tangent to measure a normal against
    assert np.array_equal(result.path[[0, -1]], np.stack([q_a, q_b]))
    assert np.all(np.isfinite(result.path))


def test_coincident_ends_a_capped_iteration_and_bad_input(cylinder):
    q_a, q_b = _cylinder(np.array([[0.2, 0.1], [1.4, 0.9]]))
    planner = ChartGeodesicPlanner(cylinder, n_via=7)
    same = planner.plan(q_a, q_a)
    assert same.converged and same.length == 0.0 and np.array_equal(same.path, np.tile(q_a, (7, 1)))
    capped = ChartGeodesicPlanner(cylinder, n_via=7, max_iter=1).plan(q_a, q_b)
    assert not capped.converged and "within 1 Gauss-Newton" in capped.reason
    assert np.all(np.isfinite(capped.path)) and np.array_equal(capped.path[-1], q_b)
    with pytest.raises(InputError, match="q_start"):
        planner.plan(q_a[:2], q_b)
    with pytest.raises(InputError, match="NaN"):
        planner.plan(q_a, np.array([np.nan, 0.0, 0.0]))
    with pytest.raises(InputError, match="n_via"):
        ChartGeodesicPlanner(cylinder, n_via=2)
    with pytest.raises(InputError, match="tol"):
        ChartGeodesicPlanner(cylinder, tol=0.0)
    with pytest.raises(InputError, match="SensitivityChart"):
        ChartGeodesicPlanner(object())
    with pytest.raises(InputError, match="not fitted"):
        ChartGeodesicPlanner(SensitivityChart(_cylinder_task))
    wrong = SensitivityChart(lambda q: np.atleast_2d(q)[:, :1]).fit(
        DemoSet(_cylinder(_grid((0, 0), (1, 1), 4)[0]), *_grid((0, 0), (1, 1), 4)),
        _cylinder_tangent(_grid((0, 0), (1, 1), 4)[0]),
    )
    with pytest.raises(InputError, match="task_map must return shape"):
        ChartGeodesicPlanner(wrong).plan(q_a, q_b)


# --------------------------------------------------------------------------------------
# The 3-link arm: against the optimiser, the chart's task line and the LSML geodesic
# --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def arm():
    from drake_manifold.arm.experiment import ArmSettings, generate_demos, learn
    from drake_manifold.learning.sensitivities import demo_sensitivities

    settings = ArmSettings(grid_points=12, n_train=80, n_rbf_grid=(20,), reg_grid=(1e-4,))
    settings.n_restarts = 4
    skill = settings.skill()
    demos = generate_demos(settings, show_progress=False)
    manifold, _ = learn(demos, settings)
    train = demos.subsample(settings.n_train, settings.seed)
    chart = SensitivityChart(skill.task_map, on_failure="keep").fit(
        train, demo_sensitivities(skill, train)
    )
    goals = np.array([[0.75, 0.8], [1.7, 1.55], [0.7, 1.65], [1.6, 0.7]])
    poses = np.array([skill.solve(x).raise_if_failed().q for x in goals])
    return skill, manifold, chart, poses


def test_on_the_arm_the_chart_geodesic_is_short_optimal_and_agrees_with_the_lsml_one(arm):
    from drake_manifold.evaluation.protocol import path_optimality
    from drake_manifold.planning.geodesic import GeodesicPlanner

    skill, manifold, chart, poses = arm
    planner = ChartGeodesicPlanner(chart, n_via=30)
    lsml = GeodesicPlanner(manifold.model, n_via=30)
    for q_a, q_b in ((poses[0], poses[1]), (poses[2], poses[3])):
        result = planner.plan(q_a, q_b)
        assert result.converged, result.reason
        assert result.path.shape == (30, 3) and result.task_path.shape == (30, 2)
        line = chart.plan_path(q_a, q_b, 30)
        assert result.length < np.linalg.norm(np.diff(line, axis=0), axis=1).sum() - 1e-3
        # Every via point is the optimiser's pose for its own task value.
        truth = path_optimality(skill, result.path, q_init=q_a, cold=False)
        assert truth.max_error < 2e-6 and truth.rmse < 1e-6
        # The paper's geodesic on the learnt tangent field: the same path, within its own
        # distance from the optimiser.
        paper = lsml.plan(q_a, q_b)
        paper_error = path_optimality(skill, paper.path, q_init=q_a, cold=False).max_error
        assert np.abs(result.path - paper.path).max() < 2 * paper_error + 1e-6
        assert np.allclose(skill.task_map(result.path), result.task_path, atol=1e-12)
    trajectory = result.as_trajectory(2.0)
    assert np.allclose(trajectory.value(2.0).ravel(), poses[3])


# --------------------------------------------------------------------------------------
# The compiled iteration (numba, optional) against the numpy one
# --------------------------------------------------------------------------------------


def _same_result(a: ChartGeodesicResult, b: ChartGeodesicResult, atol: float = 1e-9) -> None:
    """Two plans of the same query agree: same outcome, paths to ``atol`` rad."""
    assert (a.converged, a.iterations, a.reason) == (b.converged, b.iterations, b.reason)
    assert np.abs(a.path - b.path).max() <= atol
    assert np.abs(a.task_path - b.task_path).max() <= atol
    assert abs(a.length - b.length) <= atol
    assert np.allclose(a.end_offset, b.end_offset, rtol=0.0, atol=atol, equal_nan=True)


def _both_planners(chart, **kwargs):
    pytest.importorskip("numba")
    return (
        ChartGeodesicPlanner(chart, compiled=False, **kwargs),
        ChartGeodesicPlanner(chart, compiled=True, **kwargs),
    )


def test_the_compiled_planner_plans_the_numpy_planners_paths(cylinder, bump):
    # The bump's strongly curved surface switches the iteration to Newton's (its curvature
    # term compiled too); the cylinder's helices converge by Gauss-Newton.
    queries = {
        "cylinder": (cylinder, _cylinder(np.array([[0.2, 0.1], [1.4, 0.9]]))),
        "bump": (bump, _bump(np.array([[-1.2, -0.3], [1.2, 0.4]]))),
        "bump, off the surface": (bump, _bump(np.array([[-1.0, 0.9], [0.8, -1.1]])) + 0.01),
    }
    for name, (chart, (q_a, q_b)) in queries.items():
        numpy_planner, compiled_planner = _both_planners(chart, n_via=25)
        expected, result = numpy_planner.plan(q_a, q_b), compiled_planner.plan(q_a, q_b)
        assert expected.converged, name
        _same_result(expected, result)
    assert ChartGeodesicPlanner(bump, n_via=25).plan(q_a, q_b).iterations == result.iterations


def test_the_compiled_planner_reports_the_numpy_planners_failures(cylinder):
    # Ends 1 % off the surface: the first steps are well above the chart's rounding (from
    # ends on it the straight task line is the helix already, and the steps are rounding).
    q_a, q_b = _cylinder(np.array([[0.2, 0.1], [1.4, 0.9]])) * np.array([[1.01], [0.99]])
    capped = _both_planners(cylinder, n_via=7, max_iter=1)
    _same_result(capped[0].plan(q_a, q_b), capped[1].plan(q_a, q_b))
    _same_result(capped[0].plan(q_a, q_a), capped[1].plan(q_a, q_a))
    x, rows = _grid((0.0, 0.0), (1.0, 1.0), 4)
    flat = DemoSet(np.tile([0.3, -0.2, 0.5], (len(x), 1)), x, rows)
    chart = SensitivityChart(_bump_task, on_failure="keep").fit(flat, np.zeros((len(x), 3, 2)))
    numpy_planner, compiled_planner = _both_planners(chart, n_via=6)
    q_a, q_b = np.array([0.2, 0.3, 0.5]), np.array([0.7, 0.6, 0.5])
    expected, result = numpy_planner.plan(q_a, q_b), compiled_planner.plan(q_a, q_b)
    assert not result.converged and "lost rank" in result.reason
    _same_result(expected, result, atol=1e-6)  # a stalled iterate: as far as the chart's rounding


def test_compiled_true_refuses_a_chart_whose_poses_are_its_own(cylinder):
    pytest.importorskip("numba")
    calls = []

    class Counted(SensitivityChart):
        def chart_poses(self, z, jacobian=False):
            calls.append(len(z))
            return super().chart_poses(z, jacobian)

    counted = Counted(_cylinder_task, on_failure="keep")
    counted.__dict__.update(vars(cylinder))
    with pytest.raises(InputError, match="changes chart_poses"):
        ChartGeodesicPlanner(counted, compiled=True)
    with pytest.raises(InputError, match="compiled must be"):
        ChartGeodesicPlanner(cylinder, compiled="yes")
    # By default such a chart is planned on by the numpy path, through its own poses.
    q_a, q_b = _cylinder(np.array([[0.2, 0.1], [1.4, 0.9]]))
    result = ChartGeodesicPlanner(counted, n_via=7).plan(q_a, q_b)
    assert calls and result.converged
    _same_result(ChartGeodesicPlanner(cylinder, n_via=7, compiled=False).plan(q_a, q_b), result)


def test_on_the_arm_the_compiled_planner_plans_the_numpy_planners_paths(arm):
    _, _, chart, poses = arm
    numpy_planner, compiled_planner = _both_planners(chart, n_via=30)
    for q_a, q_b in ((poses[0], poses[1]), (poses[2], poses[3]), (poses[1], poses[2])):
        _same_result(numpy_planner.plan(q_a, q_b), compiled_planner.plan(q_a, q_b))
