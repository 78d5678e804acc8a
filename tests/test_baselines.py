"""Baselines, the side-by-side comparison and stored benchmark runs.

The estimators are tested on a synthetic skill (no Drake); the arm comparison runs on a
small grid with loose ratio checks only; the --save/--compare round trip injects a
regression into a stored run.
"""

import json

import numpy as np
import pytest

import drake_manifold.bench as bench_face  # the face the command calls
from drake_manifold.baselines.comparison import PLANNER
from drake_manifold.baselines.models import (
    LinearJointBaseline,
    NearestDemoBaseline,
    ProMPBaseline,
    RegressionBaseline,
    fade_endpoints,
)
from drake_manifold.bench.runs import comparable_metrics, compare_runs, load_run, save_run
from drake_manifold.cli.main import main
from drake_manifold.errors import DataFileError, InputError
from drake_manifold.skills.demos import DemoSet


def _optimal(x):
    """A smooth synthetic 'optimal pose' map R^2 -> R^3."""
    x = np.atleast_2d(x)
    return np.stack([np.sin(x[:, 0]), x[:, 0] * x[:, 1], np.cos(x[:, 1]) + 0.1 * x[:, 0]], -1)


def _demos(n_rows=8, n_cols=10):
    g0, g1 = np.meshgrid(np.linspace(0, 1, n_cols), np.linspace(0, 1, n_rows))
    x = np.stack([g0.ravel(), g1.ravel()], -1)
    return DemoSet(_optimal(x), x, np.repeat(np.arange(n_rows), n_cols))


def test_regression_selects_by_held_out_error_and_interpolates():
    model = RegressionBaseline(random_state=3)
    assert model.fit(_demos()) is model
    assert {row["kernel"] for row in model.selection_} >= {"quintic", "gaussian"}
    assert model.held_out_rmse_ == min(
        r["held_out_rmse"] for r in model.selection_ if r["held_out_rmse"] is not None
    )
    goals = np.random.default_rng(0).uniform(0.1, 0.9, (20, 2))
    assert np.max(np.abs(model.plan_goals(goals) - _optimal(goals))) < 1e-3
    assert model.pose_for(goals[0]).shape == (3,)


def test_unfitted_and_bad_queries_are_clear_errors():
    with pytest.raises(InputError, match="not fitted"):
        RegressionBaseline().plan_goals(np.zeros((1, 2)))
    model = RegressionBaseline().fit(_demos())
    with pytest.raises(InputError):
        model.plan_goals(np.zeros((2, 5)))
    with pytest.raises(InputError, match="task_map"):
        model.plan_path(np.zeros(3), np.ones(3), 5)
    with pytest.raises(InputError, match="kernels"):
        RegressionBaseline(kernels=("bogus",))
    with pytest.raises(InputError, match="pose-to-pose"):
        LinearJointBaseline().fit().plan_goals(np.zeros((1, 2)))


def test_nearest_demo_first_order_corrections():
    # A linear task map x = A q: the J+ step is exact in task space.
    A = np.array([[1.0, 0.5, 0.0], [0.0, 1.0, 0.3]])
    demos = _demos()
    demos = DemoSet(demos.q, demos.q @ A.T, demos.trajectory)
    model = NearestDemoBaseline(lambda q: q @ A.T, lambda q: A).fit(demos)
    goal = demos.x[7] + np.array([0.01, -0.02])
    assert np.allclose(model.pose_for(goal) @ A.T, goal, atol=1e-12)
    exact = NearestDemoBaseline(
        tangent_map=lambda Q: np.broadcast_to(np.linalg.pinv(A), (len(Q), 3, 2)),
        correction="tangent",
    ).fit(demos)
    assert np.allclose(exact.pose_for(goal), model.pose_for(goal))
    with pytest.raises(InputError, match="task_jacobian"):
        NearestDemoBaseline()


def test_pose_to_pose_paths_start_and_end_at_the_query():
    demos = _demos()
    q0, q1 = demos.q[0], demos.q[-1]
    regression = RegressionBaseline(lambda Q: demos.x[[0, -1]])  # the ends' task values
    path = fade_endpoints(np.zeros((5, 3)), q0, q1)
    assert np.allclose(path[[0, -1]], [q0, q1])
    line = LinearJointBaseline().fit().plan_path(q0, q1, 7)
    assert np.allclose(line[3], 0.5 * (q0 + q1))
    promp = ProMPBaseline().fit(demos)
    for model in (promp, regression.fit(demos)):
        path = model.plan_path(q0, q1, 9)
        assert path.shape == (9, 3) and np.allclose(path[[0, -1]], [q0, q1])
    # Conditioned on a demo row's own ends, the ProMP stays near that row (its phase is the
    # arc length, the row's poses are uniform in x: not the same timing).
    row = demos.q[demos.trajectory == 2]
    assert np.abs(promp.plan_path(row[0], row[-1], len(row)) - row).max() < 0.1


@pytest.fixture(scope="module")
def arm_comparison():
    from drake_manifold.arm.baselines import compare_arm
    from drake_manifold.arm.experiment import ArmSettings

    settings = ArmSettings(seed=4, grid_points=12, n_train=50, trials=1, trajectories=2, n_via=12)
    settings.n_rbf_grid, settings.reg_grid, settings.rbf_scale_grid = (20,), (1e-3,), (8.0,)
    settings.n_restarts, settings.n_iter = 3, 40
    return compare_arm(settings, kinematic_trajopt_queries=1)


def test_arm_comparison_loose_ratios(arm_comparison):
    methods = arm_comparison["methods"]
    planner, regression = methods[PLANNER], methods["rbf regression"]
    line, promp = methods["joint-space line"], methods["ProMP (both ends)"]
    for kind in ("interp", "extrap"):
        # Both learnt models follow the optimiser far better than the joint-space line.
        assert planner[f"{kind}_rmse_mean"] < 0.5 * line[f"{kind}_rmse_mean"]
        assert regression[f"{kind}_rmse_mean"] < 0.5 * line[f"{kind}_rmse_mean"]
        assert planner[f"{kind}_rmse_mean"] < 0.5 * promp[f"{kind}_rmse_mean"]
    assert regression["time_ratio_to_regression"] == 1.0
    assert planner["time_ratio_to_regression"] > 0
    # The trajectory optimisation on the manifold constraint is accurate but slow.
    trajopt = methods["Drake KinematicTrajectoryOptimization"]
    assert trajopt["queries"] == 2 and trajopt["interp_rmse_mean"] < 1e-3
    assert trajopt["time_ratio_to_regression"] > planner["time_ratio_to_regression"]
    # The default planner is the chart geodesic; the paper's LSML geodesic is reported
    # beside it, not as a baseline, with its own bars.
    assert planner["details"]["planner"].startswith("ChartGeodesicPlanner")
    paper = methods["lsml geodesic (paper)"]
    assert paper["candidate"] and not planner["candidate"]
    assert "lsml geodesic (paper)" in arm_comparison["candidate_bars"]
    assert planner["interp_rmse_mean"] < 0.3 * paper["interp_rmse_mean"]
    assert set(arm_comparison["bars"]) == {
        "interp_rmse_below_learnt_baselines",
        "extrap_rmse_below_learnt_baselines",
        "time_ratio_to_regression",
    }
    json.dumps(arm_comparison, allow_nan=False)


def _fake_run(scale_rmse=1.0, scale_ratio=1.0):
    entry = {
        "learnt": True,
        "interp_rmse_mean": 1e-4 * scale_rmse,
        "extrap_rmse_mean": 1e-3,
        "time_median_s": float("nan"),
        "time_ratio_to_regression": 5.0 * scale_ratio,
        "goal_task_error_max": None,
        "violation_max": 0.0,
    }
    table = {"methods": {PLANNER: entry, "rbf regression": {**entry, "learnt": True}}, "bars": {}}
    return {"baselines": {"arm seed 0": table}, "passed": True, "quick": True, "seeds": [0]}


def test_save_and_compare_round_trip(tmp_path):
    path = save_run(tmp_path / "run.json", _fake_run(), {"quick": True})
    text = path.read_text()
    assert "NaN" not in text and json.loads(text)["drake_version"]
    stored = load_run(path)
    assert compare_runs(stored, _fake_run()) == []
    worse = compare_runs(stored, _fake_run(scale_rmse=2.0, scale_ratio=2.0))
    names = sorted(r.name for r in worse)
    assert names == [
        f"arm seed 0 / {PLANNER} / interp_rmse_mean",
        f"arm seed 0 / {PLANNER} / time_ratio_to_regression",
        "arm seed 0 / rbf regression / interp_rmse_mean",
    ]
    assert compare_runs(stored, _fake_run(scale_rmse=2.0), rmse_tolerance=1.5) == []
    assert "time_ratio_to_regression" in " ".join(comparable_metrics(stored))
    with pytest.raises(InputError, match="quick"):
        compare_runs(stored, {**_fake_run(), "quick": False})
    (tmp_path / "bad.json").write_text("{}")
    with pytest.raises(DataFileError, match="not a stored benchmark run"):
        load_run(tmp_path / "bad.json")


def test_bench_cli_save_then_compare_fails_on_injected_regression(tmp_path, capsys, monkeypatch):
    runs = iter([_fake_run(), _fake_run(), _fake_run(scale_rmse=3.0)])
    monkeypatch.setattr(
        bench_face, "run_baseline_benchmarks", lambda *a, **k: next(runs), raising=True
    )
    stored = tmp_path / "run.json"
    assert main(["bench", "--baselines", "--quick", "--save", str(stored)]) == 0
    assert main(["bench", "--baselines", "--quick", "--compare", str(stored)]) == 0
    assert "no regression" in capsys.readouterr().out
    assert main(["bench", "--baselines", "--quick", "--compare", str(stored)]) == 1
    out = capsys.readouterr().out
    assert f"REGRESSED arm seed 0 / {PLANNER} / interp_rmse_mean" in out
    assert main(["bench", "--baselines", "--compare", str(tmp_path / "missing.json")]) == 1


@pytest.mark.slow
def test_humanoid_comparison_loose_ratios():
    from drake_manifold.humanoid.experiment.baselines import compare_humanoid

    result = compare_humanoid(trials=1, seed=5)
    for phase in ("swing", "weight_shift"):
        methods = result["phases"][phase]["methods"]
        planner, line = methods[PLANNER], methods["joint-space line"]
        # The planner follows the optimiser far better than the joint-space line and
        # reaches its via-point goals to the planner's tolerance.
        assert planner["interp_rmse_mean"] < 0.5 * line["interp_rmse_mean"]
        assert planner["goal_task_error_max"] < 1e-6
        assert methods["rbf regression"]["time_ratio_to_regression"] == 1.0
        # The sensitivity chart is a candidate with its own bars, meeting its goals.
        chart = "sensitivity chart (demos + dq*/dx)"
        assert methods[chart]["candidate"] and methods[chart]["goal_task_error_max"] < 1e-8
        assert set(result["phases"][phase]["candidate_bars"]) == {chart}
    step = result["phases"]["step"]["methods"]
    assert step[PLANNER]["goal_task_error_max"] < 2e-3  # the foothold bar
    json.dumps(result, allow_nan=False)


def _jacobian_of_optimal(x):
    x = np.atleast_2d(x)
    zero = np.zeros(len(x))
    rows = [
        [np.cos(x[:, 0]), zero],
        [x[:, 1], x[:, 0]],
        [0.1 + zero, -np.sin(x[:, 1])],
    ]
    return np.stack([np.stack(r, -1) for r in rows], 1)  # (N, 3, 2)


def test_sensitivity_chart_uses_the_tangents():
    from drake_manifold.learning.chart import SensitivityChart

    # Sparse demos (4 x 4): values and exact tangents beat values alone.
    demos = _demos(4, 4)
    chart = SensitivityChart(None, newton_steps=0)  # no task correction: no task map
    chart.fit(demos, _jacobian_of_optimal(demos.x))
    goals = np.random.default_rng(1).uniform(0.05, 0.95, (30, 2))
    chart_error = np.abs(chart.plan_goals(goals) - _optimal(goals)).max()
    value_only = RegressionBaseline(random_state=0).fit(demos)
    assert chart_error < 0.2 * np.abs(value_only.plan_goals(goals) - _optimal(goals)).max()
    # At the demos the chart reproduces the poses (up to its ridge and conditioning).
    assert np.allclose(chart.plan_goals(demos.x), demos.q, atol=1e-4)
    # With Newton steps, every pose meets its task goal exactly. A skill whose task map is
    # x = A q: demo x = A q*(u), sensitivity dq/dx = (dq/du) (A dq/du)^-1; this A keeps
    # u -> x one-to-one on the square (a fold would make q*(x) two-valued).
    A = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    u = 0.8 * demos.x + 0.3  # away from u = 0, where dq/du loses rank
    dq_du = _jacobian_of_optimal(u)
    linear = DemoSet(_optimal(u), _optimal(u) @ A.T, demos.trajectory)
    exact = SensitivityChart(lambda q: np.atleast_2d(q) @ A.T, newton_steps=3)
    exact.fit(linear, dq_du @ np.linalg.inv(A @ dq_du))
    targets = _optimal(0.8 * goals + 0.3) @ A.T
    assert np.abs(exact.plan_goals(targets) @ A.T - targets).max() < 1e-9
    with pytest.raises(InputError, match="sensitivities"):
        SensitivityChart(lambda q: q).fit(demos)


def test_summary_counts_paths_without_ground_truth():
    from drake_manifold.baselines.comparison import (
        REFERENCE,
        Method,
        planner_bars,
        summarise_methods,
    )

    def row(method, query, rmse, time_s):
        return {
            "method": method,
            "query": query,
            "rmse": rmse,
            "time_s": time_s,
            "goal_task_error": None,
            "violation": 0.0,
        }

    rows = {
        kind: [
            {
                **row(PLANNER, 0, 1e-5, 2e-3),
                "optimiser_time_s": 1e-2,
                "optimiser_cold_time_s": None,
            },
            row(REFERENCE, 0, 2e-5, 1e-3),
            row("line", 0, None, 1e-4),
        ]
        for kind in ("interp", "extrap")
    }
    methods = [Method(PLANNER, None), Method(REFERENCE, None), Method("line", None)]
    summary = summarise_methods(rows, methods)
    line = summary["methods"]["line"]
    assert line["interp_rmse_mean"] is None and line["ground_truth_failures"] == 2
    assert summary["methods"][PLANNER]["time_ratio_to_regression"] == 2.0
    bars = planner_bars(summary, ("interp", "extrap"))
    assert bars["interp_rmse_below_learnt_baselines"]["best_baseline"] == REFERENCE
    assert all(b["passed"] for b in bars.values())
    assert summary["optimiser"]["cold_time_median_s"] is None
