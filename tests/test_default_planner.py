"""A user's skill plans with the chart geodesic by default (the sensitivity chart fitted by
learn_manifold and stored with the manifold), the LSML geodesic by name; the user's call
costs about what the planner inside it does, from the first call on."""

import time
import warnings
from dataclasses import replace

import numpy as np
import pytest
from user_skill import PlanarFourLink

from drake_manifold import ChartGeodesicResult, GeodesicResult, SkillManifold
from drake_manifold.baselines.comparison import PLANNER
from drake_manifold.baselines.skill import LSML_GEODESIC, compare_skill
from drake_manifold.errors import InputError, OptimiserFailure
from drake_manifold.evaluation.protocol import evaluate_manifold, path_optimality
from drake_manifold.evaluation.queries import EvaluationSettings
from drake_manifold.io.files import load_npz, save_npz
from drake_manifold.pipeline import LearnSettings, learn_manifold, make_demos

SMALL_LEARN = LearnSettings(
    n_rbf_grid=(10,), reg_grid=(1e-3,), rbf_scale_grid=(4.0,), n_restarts=2, n_via=10
)


@pytest.fixture(scope="module")
def chain():
    skill = PlanarFourLink()
    demos = make_demos(skill, grid=8, show_progress=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the one demo on the fold face warns of a crease
        manifold = learn_manifold(demos, skill, SMALL_LEARN)
    q_a = skill.solve(np.array([0.7, 0.4])).raise_if_failed().q
    q_b = skill.solve(np.array([0.9, 0.6])).raise_if_failed().q
    return skill, demos, manifold, q_a, q_b


def test_a_learnt_skill_plans_with_the_chart_geodesic_and_keeps_the_lsml_one_by_name(chain):
    skill, _, manifold, q_a, q_b = chain
    assert manifold.default_planner == "chart" and set(manifold.planners) == {"chart", "lsml"}
    assert manifold.metadata["chart"]["poses"] == 63  # one active set: the fold pose left out
    assert manifold.metadata["chart"]["sensitivities"] == "kkt"  # from the program, no solve
    chart_path = manifold.plan(q_a, q_b)
    lsml_path = manifold.plan(q_a, q_b, planner="lsml")
    assert isinstance(chart_path, ChartGeodesicResult) and chart_path.converged
    assert isinstance(lsml_path, GeodesicResult) and lsml_path.converged
    chart_rmse = path_optimality(skill, chart_path.path, cold=False).rmse
    lsml_rmse = path_optimality(skill, lsml_path.path, cold=False).rmse
    assert chart_rmse < 1e-4 and chart_rmse < lsml_rmse / 10
    with pytest.raises(InputError, match="no planner 'rrt'"):
        manifold.plan(q_a, q_b, planner="rrt")


def test_plan_to_goal_takes_the_keyword_arguments_of_plan_and_reach(chain):
    skill, _, manifold, q_a, _ = chain
    goal_x = np.array([0.85, 0.55])
    path, goal = manifold.plan_to_goal(q_a, goal_x, planner="lsml", n_substeps=10, n_via=12)
    assert goal.converged and path.path.shape == (12, 4) and isinstance(path, GeodesicResult)
    path, goal = manifold.plan_to_goal(q_a, goal_x)
    assert isinstance(path, ChartGeodesicResult) and goal.converged
    assert np.linalg.norm(skill.task_map(path.path[-1]) - goal_x) < 1e-8
    with pytest.raises(InputError, match="'chart' planner takes no keyword arguments; got tol"):
        manifold.plan_to_goal(q_a, goal_x, tol=1e-6)
    with pytest.raises(InputError, match="takes initial_path, max_iter, n_substeps, tol; got x"):
        manifold.plan_to_goal(q_a, goal_x, planner="lsml", x=1)


def test_a_saved_manifold_keeps_its_chart_and_binds_it_on_load(chain, tmp_path):
    skill, _, manifold, q_a, q_b = chain
    path = manifold.save(tmp_path / "m.npz")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a current file loads without a word
        loaded = SkillManifold.load(path, skill=skill)
    assert loaded.default_planner == "chart"
    np.testing.assert_array_equal(loaded.plan(q_a, q_b).path, manifold.plan(q_a, q_b).path)
    unbound = SkillManifold.load(path)
    assert unbound.default_planner == "lsml" and unbound.chart is not None
    with pytest.raises(InputError, match="bind its skill for the chart geodesic"):
        unbound.plan(q_a, q_b, planner="chart")


def test_an_older_file_without_a_chart_plans_with_lsml_and_says_so_once(chain, tmp_path):
    skill, _, manifold, q_a, q_b = chain
    arrays, meta = load_npz(manifold.save(tmp_path / "new.npz"), "skill_manifold", 2)
    arrays = {k: v for k, v in arrays.items() if not k.startswith("chart/")}
    meta = {k: v for k, v in meta.items() if k not in ("kind", "format_version", "chart")}
    old = save_npz(tmp_path / "old.npz", "skill_manifold", 1, arrays, meta)
    with pytest.warns(UserWarning, match="no sensitivity chart: it plans with the LSML") as said:
        loaded = SkillManifold.load(old, skill=skill)
        loaded.plan(q_a, q_b)
        loaded.plan(q_a, q_b)
    assert len([w for w in said if "sensitivity chart" in str(w.message)]) == 1
    assert loaded.default_planner == "lsml" and isinstance(loaded.plan(q_a, q_b), GeodesicResult)


def test_a_skill_without_sensitivities_keeps_the_lsml_geodesic_and_says_so(chain, monkeypatch):
    skill, demos, _, _, _ = chain

    def refuse(skill, demos, **_):
        raise OptimiserFailure("the optimiser failed at goal [0.6 0.3]: infeasible")

    monkeypatch.setattr("drake_manifold.pipeline.demo_sensitivities", refuse)
    with pytest.warns(UserWarning, match=r"no sensitivity chart \(the optimiser failed") as said:
        manifold = learn_manifold(demos, skill, SMALL_LEARN)
    assert len([w for w in said if "sensitivity chart" in str(w.message)]) == 1
    assert manifold.default_planner == "lsml" and set(manifold.planners) == {"lsml"}
    assert "infeasible" in manifold.metadata["chart"]["left_out"]


def _first_and_later_plan_times(manifold_file, skill, q_a, q_b, planner=None):
    loaded = SkillManifold.load(manifold_file, skill=skill)
    times = []
    for _ in range(4):
        start = time.perf_counter()
        loaded.plan(q_a, q_b, planner=planner)
        times.append(time.perf_counter() - start)
    return times[0], times[1:]


@pytest.mark.parametrize("planner", [None, "lsml"])
def test_the_first_plan_after_loading_costs_what_the_others_do(chain, tmp_path, planner):
    skill, _, manifold, q_a, q_b = chain
    path = manifold.save(tmp_path / "m.npz")
    # Five loads: on a shared machine any single call may be preempted for a time slice;
    # a first call that pays for set-up is slow in every load.
    runs = [_first_and_later_plan_times(path, skill, q_a, q_b, planner) for _ in range(5)]
    first = min(run[0] for run in runs)
    later = float(np.median([t for run in runs for t in run[1]]))
    assert first < 3.0 * later


@pytest.mark.parametrize("planner", ["chart", "lsml"])
def test_the_pose_checks_cost_little_beside_the_planner(chain, planner):
    _, _, manifold, q_a, q_b = chain
    ratios = []
    for _ in range(15):  # 30 via points, the default of a learnt manifold
        start = time.perf_counter()
        result = manifold.plan(q_a, q_b, planner=planner, n_via=30)
        ratios.append((time.perf_counter() - start) / result.solve_time_s)
    # The bar is 1.3 (measured 1.27 chart, 1.16 LSML on the 4-link arm at 0.16 / 1.8 ms a
    # plan); the test allows noise on a loaded machine.
    assert float(np.median(ratios)) <= 1.5


def test_evaluate_reports_the_default_planner_and_the_lsml_geodesic_beside(chain):
    _, _, manifold, _, _ = chain
    settings = EvaluationSettings(trials=1, trajectories=2, n_via=10, cold_starts=False)
    report, paths = evaluate_manifold(manifold, settings, show_progress=False)
    assert report["planner"] == "chart" and set(report["planners"]) == {"chart", "lsml"}
    lsml = report["lsml"]
    assert report["interp_rmse_mean"] < lsml["interp_rmse_mean"] / 10
    assert report["planner_inner_time_median_s"] <= report["planner_time_median_s"]
    assert lsml["planner_inner_time_median_s"] <= lsml["planner_time_median_s"]
    assert lsml["speedup_median"] > 0 and paths["interp_paths"].shape == (1, 2, 10, 4)


def test_the_skill_bench_rows_the_default_planner_and_the_lsml_geodesic(chain):
    _, demos, manifold, _, _ = chain
    settings = EvaluationSettings(trials=1, trajectories=2, n_via=10)
    summary = compare_skill(manifold, demos, settings=settings)[0]
    methods = summary["methods"]
    assert "chart geodesic" in methods[PLANNER]["details"]["planner"]
    assert methods[LSML_GEODESIC]["candidate"] and not methods[PLANNER]["candidate"]
    assert methods[PLANNER]["interp_rmse_mean"] < methods[LSML_GEODESIC]["interp_rmse_mean"]
    assert LSML_GEODESIC in summary["candidate_bars"]


def test_the_chart_is_fitted_on_at_most_chart_poses_training_poses(chain):
    """The chart's fit grows with the cube of its poses: ``chart_poses`` caps them with a
    seeded subsample, the same on every run, and the capped chart still plans."""
    skill, demos, _, q_a, q_b = chain
    settings = replace(SMALL_LEARN, chart_poses=24)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        capped = learn_manifold(demos, skill, settings)
        again = learn_manifold(demos, skill, settings)
    assert capped.metadata["chart"]["poses"] == 24 == len(capped.chart.chart_.centres)
    np.testing.assert_array_equal(capped.plan(q_a, q_b).path, again.plan(q_a, q_b).path)
    with pytest.raises(InputError, match="chart_poses"):
        learn_manifold(demos, skill, replace(SMALL_LEARN, chart_poses=1))


def test_a_path_that_leaves_an_inequality_of_a_creased_manifold_warns_once(chain, tmp_path):
    """The 4-link arm's demos have two active sets (one demo on the fold face): a path of
    its smooth manifold that runs into the fold is moved back onto it, and the first such
    path warns (a CreaseWarning naming the creased learning); a path that keeps it does
    not."""
    from drake_manifold import CreaseWarning, load_manifold
    from drake_manifold.skills.constraints import path_violation

    skill, _, manifold, q_a, q_b = chain
    fresh = load_manifold(manifold.save(tmp_path / "manifold.npz"), skill)
    assert fresh.metadata["active_sets"]["n_active_sets"] == 2
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        inside = fresh.plan(q_a, q_b)
        assert path_violation(skill, inside.path) <= 1e-6
        assert not [w for w in seen if issubclass(w.category, CreaseWarning)]
        into_fold, _ = fresh.plan_to_goal(q_a, np.array([0.55, 0.3]))
        fresh.plan_to_goal(q_a, np.array([0.5, 0.3]))
    # The smooth chart runs into the fold; the returned path is moved back onto it.
    assert path_violation(skill, fresh.planner.plan(q_a, into_fold.path[-1]).path) > 1e-2
    assert path_violation(skill, into_fold.path) <= 1e-9
    crease = [w for w in seen if issubclass(w.category, CreaseWarning)]
    assert len(crease) == 1
    assert "violates the skill's inequalities" in str(crease[0].message)
    assert "learn --creased" in str(crease[0].message)


def test_feasible_path_moves_only_points_beyond_the_rounding_of_a_face(chain):
    """A via point 1e-10 past the fold bound (the optimiser's own rounding on a face) is
    left as it is; one 1e-4 past it is moved onto the bound, its task value held."""
    from drake_manifold.planning.manifold import FEASIBILITY_TOL
    from drake_manifold.skills.constraints import margin_batch

    skill, _, manifold, q_a, q_b = chain
    for excess, moved in ((0.1 * FEASIBILITY_TOL, False), (1e-4, True)):
        q = np.array([0.1, 1.2, 1.2 + excess, 0.3])  # q2 + q3 = 2.4 + excess
        path = np.stack([q_a, q, q_b])
        feasible = manifold.feasible_path(path)
        assert (feasible is not path) == moved
        margin = margin_batch(skill, feasible[1:2], ["fold"])[0, 0]
        assert margin >= -FEASIBILITY_TOL
        np.testing.assert_allclose(skill.task_map(feasible[1]), skill.task_map(q), atol=1e-10)
