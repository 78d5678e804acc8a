"""Creased manifolds of a user's own skill (a DrakeIKSkill written as the README shows):
learnt, evaluated and planned on through the API and the CLI, with no code beyond the
skill's program."""

import json
import types
import warnings
from pathlib import Path

import numpy as np
import pytest
from user_skill import PartFoldedFourLink, PlanarFourLink

from drake_manifold import (
    CreasedManifold,
    CreaseWarning,
    EvaluationSettings,
    LearnSettings,
    OutsideSupportWarning,
    SkillManifold,
    UnchartedFaceWarning,
    evaluate_manifold,
    learn_creased,
    learn_manifold,
    load_manifold,
    make_demos,
)
from drake_manifold.cli.main import main
from drake_manifold.errors import DataFileError, InputError
from drake_manifold.planning.creases import path_violation

SPEC = f"{Path(__file__).resolve()}:PartFoldedFourLink"
SMALL_LEARN = LearnSettings(
    n_rbf_grid=(10, 20), reg_grid=(1e-4,), rbf_scale_grid=(8.0,), n_restarts=2, n_via=12
)
#: A start goal where the fold bound binds and an end goal where it does not.
FOLDED_GOAL, OPEN_GOAL = np.array([0.62, 0.32]), np.array([0.95, 0.65])


@pytest.fixture(scope="module")
def creased():
    skill = PartFoldedFourLink()
    demos = make_demos(skill, grid=8, show_progress=False)
    return skill, demos, learn_creased(demos, skill, SMALL_LEARN)


def test_learn_creased_gives_one_chart_per_active_set_of_a_user_skill(creased):
    skill, demos, manifold = creased
    assert isinstance(manifold, CreasedManifold) and manifold.skill is skill
    assert set(manifold.charts) == {(), ("fold",)}
    assert len(manifold.metadata["selection"]) == 2
    assert [s["active_set"] for s in manifold.metadata["selected"]] == [
        list(a) for a in manifold.charts
    ]
    # The graph of all demos that the diagnosis read, for the figures' graph panel.
    edges = np.asarray(manifold.metadata["graph_edges"])
    assert edges.shape[1] == 2 and edges.max() < len(demos) and len(edges) >= len(demos)


def test_plan_to_goal_crosses_the_fold_crease_and_keeps_the_bound(creased):
    skill, _, manifold = creased
    q_start = skill.solve(FOLDED_GOAL).raise_if_failed().q
    assert manifold.pose_chart(q_start) == ("fold",)
    path, goal = manifold.plan_to_goal(q_start, OPEN_GOAL)
    assert goal.converged and np.linalg.norm(skill.task_map(goal.pose) - OPEN_GOAL) < 1e-8
    assert path.converged and len(path.crossings) == 1
    assert path_violation(skill, path.path) <= 1e-9
    np.testing.assert_allclose(goal.pose, skill.solve(OPEN_GOAL).q, atol=1e-3)


def test_evaluate_manifold_runs_the_protocol_on_a_creased_manifold(creased):
    _, _, manifold = creased
    settings = EvaluationSettings(trials=1, trajectories=3, n_via=12)
    report, paths = evaluate_manifold(manifold, settings, show_progress=False)
    assert paths["interp_paths"].shape == (1, 3, 12, 4)
    assert report["interp_not_converged"] == report["extrap_not_converged"] == 0
    assert report["violation_max"] <= 1e-6 and report["task_goal_violation_max"] <= 1e-6
    assert report["interp_crossing_queries"] + report["extrap_crossing_queries"] >= 1
    assert [c["active_set"] for c in report["model"]["charts"]] == [[], ["fold"]]
    assert report["planner"] == "creased" and "interp_rmse_mean" in report["creased-lsml"]
    assert report["interp_rmse_mean"] < 0.01


def test_a_face_with_too_few_demos_is_named_at_learning_and_its_paths_are_not_timed(creased):
    # Five fold demos: no chart for the fold face. Learning says so; the tangent field there
    # (what the figures draw) is the nearest charted demo's; the plans into the fold fail
    # with that reason, and the evaluation times only the plans that converged.
    skill, demos, full = creased
    fold = np.flatnonzero(full.labels == full.active_sets.index(("fold",)))
    keep = np.concatenate([np.flatnonzero(full.labels != full.labels[fold[0]]), fold[:5]])
    with pytest.warns(UnchartedFaceWarning, match=r"\['fold'\] \(5 demos\)"):
        manifold = learn_creased(demos.subset(keep), skill, SMALL_LEARN)
    assert list(manifold.charts) == [()]
    q_fold = skill.solve(FOLDED_GOAL).raise_if_failed().q
    basis = manifold.tangent_basis(q_fold[None])
    np.testing.assert_array_equal(basis, full.chart_field(()).tangent_basis(q_fold[None]))
    settings = EvaluationSettings(trials=1, trajectories=4, n_via=12)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        report, _ = evaluate_manifold(manifold, settings, show_progress=False)
    failed = report["interp_not_converged"] + report["extrap_not_converged"]
    assert failed >= 1 and report["timed_queries"] == 8 - failed
    assert np.isfinite(report["speedup_median"])


def test_a_creased_plan_refuses_an_infeasible_end_and_warns_beyond_its_demos(creased):
    skill, _, manifold = creased
    q_fold = skill.solve(FOLDED_GOAL).raise_if_failed().q
    q_open = skill.solve(OPEN_GOAL).raise_if_failed().q
    past = q_fold + [0.0, 0.3, 0.3, 0.0]  # 0.6 rad past the fold bound
    with pytest.raises(InputError, match=r"q_start violates 'fold' by 0\.6"):
        manifold.plan(past, q_open)
    with pytest.raises(InputError, match=r"q_start violates 'fold'"):
        manifold.reach_task_goal(past, OPEN_GOAL)
    with pytest.warns(OutsideSupportWarning, match="outside the learnt region"):
        manifold.reach_task_goal(q_open, np.array([1.2, 0.2]))
    far = q_open + [0.0, -1.5, 0.0, 1.5]  # feasible, far from every demo pose
    with pytest.warns(OutsideSupportWarning, match="from the nearest demo pose"):
        manifold.plan(far, q_open)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an end inside the region, among the demos: silent
        assert manifold.plan(q_fold, q_open).converged


@pytest.mark.parametrize("goal", [OPEN_GOAL, FOLDED_GOAL])  # a charted face, the fold face
@pytest.mark.parametrize(
    "options, message",
    [({"bogus": 1}, "unknown reach option"), ({"n_substeps": -3}, "n_substeps must be >= 1")],
)
def test_reach_options_are_checked_whichever_face_the_goal_is_on(creased, goal, options, message):
    skill, _, manifold = creased
    q_start = skill.solve(OPEN_GOAL).raise_if_failed().q
    with pytest.raises(InputError, match=message):
        manifold.reach_task_goal(q_start, goal, **options)
    with pytest.raises(InputError, match=message):
        manifold.plan_to_goal(q_start, goal, **options)


def test_each_face_plans_with_the_planner_that_wins_its_checks(creased):
    skill, _, manifold = creased
    entries = {tuple(e["active_set"]): e for e in manifold.metadata["face_charts"]}
    assert set(entries) == {(), ("fold",)}
    for active, entry in entries.items():
        assert entry["checks"] > 0
        chart_wins = entry["planner"] == "chart"
        assert (active in manifold.face_charts) == chart_wins
        if chart_wins:
            assert entry["chart_failed"] <= entry["lsml_failed"]
            assert entry["chart_rmse_rad"] < entry["lsml_rmse_rad"]
    # The free face's chart interpolates the optimiser's poses and their sensitivities:
    # it wins there by far (the fold's face bends too sharply between its 37 demos).
    assert entries[()]["planner"] == "chart"
    assert entries[()]["chart_rmse_rad"] < 0.1 * entries[()]["lsml_rmse_rad"]
    assert set(manifold.planners) == {"creased", "creased-lsml"}


def test_the_default_planner_plans_the_free_face_on_its_chart(creased):
    skill, _, manifold = creased
    a, b = (skill.solve(np.array(x)).raise_if_failed().q for x in ([0.9, 0.6], [0.98, 0.45]))
    assert manifold.pose_charts(np.stack([a, b])) == [(), ()]
    errors = {}
    for name in manifold.planners:
        path = manifold.with_planner(name).plan(a, b)
        assert path.converged and not path.crossings
        truth = [
            skill.solve(x, q).raise_if_failed().q
            for x, q in zip(skill.task_map(path.path), path.path)
        ]
        errors[name] = np.abs(np.array(truth) - path.path).max()
    assert np.isnan(manifold.plan(a, b).manifold_residual)  # a chart geodesic: no field
    assert errors["creased"] < 0.5 * errors["creased-lsml"]
    with pytest.raises(InputError, match="unknown creased planner 'chart'"):
        manifold.with_planner("chart")


def test_a_face_no_demo_lies_on_is_planned_on_when_it_fixes_the_pose(creased):
    # Beyond the region (y < 0.3) the fold and joint 3's upper limit bind together: no demo
    # has that active set, but with D - d = 2 inequalities binding the face is the manifold.
    skill, _, manifold = creased
    both, goal = ("fold", "joint_upper:joint3"), np.array([0.48, 0.22])
    start, end = (skill.solve(x).raise_if_failed().q for x in (FOLDED_GOAL, goal))
    assert manifold.pose_chart(end) == both and both not in manifold.charts
    assert manifold.has_chart(both) and not manifold.has_chart((*both, "joint_lower:joint2"))
    for path in (manifold.plan(start, end), manifold.plan(end, start)):
        assert path.converged and set(path.charts) == {("fold",), both}
        assert path_violation(skill, path.path) <= 1e-9
        truth = [
            skill.solve(x, q).raise_if_failed().q
            for x, q in zip(skill.task_map(path.path), path.path)
        ]
        assert np.abs(np.array(truth) - path.path).max() < 1e-7


def test_a_missing_chart_of_a_face_with_freedom_is_the_stated_reason(creased):
    skill, _, manifold = creased
    crippled = CreasedManifold(
        skill, {(): manifold.charts[()]}, manifold.support_q, manifold.support_x,
        manifold.labels, manifold.active_sets, n_via=manifold.n_via,
    )  # fmt: skip
    assert not crippled.has_chart(("fold",))  # one bound of D - d = 2 leaves freedom
    q_a, q_b = (skill.solve(x).raise_if_failed().q for x in (FOLDED_GOAL, OPEN_GOAL))
    result = crippled.plan(q_a, q_b)
    assert not result.converged and "no chart was learnt" in result.reason


def test_the_default_planner_moves_the_fold_face_points_to_their_optima(creased):
    skill, _, manifold = creased
    path = manifold.plan(*(skill.solve(x).raise_if_failed().q for x in (FOLDED_GOAL, OPEN_GOAL)))
    lsml = manifold.with_planner("creased-lsml").plan(path.path[0], path.path[-1])
    assert path.converged and lsml.converged
    errors = {}
    for name, planned in (("creased", path.path), ("creased-lsml", lsml.path)):
        on_fold = np.array([c == ("fold",) for c in manifold.pose_charts(planned)])
        assert on_fold[1:-1].any()
        truth = np.array(
            [
                skill.solve(x, q).raise_if_failed().q
                for x, q in zip(skill.task_map(planned), planned)
            ]
        )
        errors[name] = np.abs(truth - planned)[on_fold].max()
    # The LSML chart of the fold's face is 1e-4 off; Newton steps on the face's optimality
    # conditions take its points to the optimiser's.
    assert errors["creased-lsml"] > 1e-5
    assert errors["creased"] < 1e-7


def test_saved_face_charts_plan_the_same_paths(creased, tmp_path):
    skill, _, manifold = creased
    loaded = load_manifold(manifold.save(tmp_path / "m.npz"), skill)
    assert set(loaded.face_charts) == set(manifold.face_charts)
    q_start = skill.solve(FOLDED_GOAL).raise_if_failed().q
    q_end = skill.solve(OPEN_GOAL).raise_if_failed().q
    np.testing.assert_allclose(
        loaded.plan(q_start, q_end).path, manifold.plan(q_start, q_end).path, atol=1e-12
    )
    # A manifold without face charts (a version-1 file's) plans its pieces with LSML; its
    # default refines the via points on the fold face, the LSML planner does not.
    plain = CreasedManifold(
        skill, manifold.charts, manifold.support_q, manifold.support_x, manifold.labels,
        manifold.active_sets, n_via=manifold.n_via,
    )  # fmt: skip
    assert list(plain.planners) == ["creased", "creased-lsml"]
    np.testing.assert_allclose(
        plain.with_planner("creased-lsml").plan(q_start, q_end).path,
        manifold.with_planner("creased-lsml").plan(q_start, q_end).path,
        atol=1e-12,
    )


def test_a_copy_keeps_its_own_planner_and_face_charts(creased, tmp_path):
    skill, _, manifold = creased
    lsml = manifold.with_planner("creased-lsml")
    assert (manifold.default_planner, lsml.default_planner) == ("creased", "creased-lsml")
    assert list(lsml.planners) == ["creased-lsml", "creased"]
    assert load_manifold(lsml.save(tmp_path / "lsml.npz"), skill).default_planner == "creased-lsml"
    report, _ = evaluate_manifold(
        lsml, EvaluationSettings(trials=1, trajectories=2, n_via=12), show_progress=False
    )
    assert report["planner"] == "creased-lsml" and "creased" in report
    copy = manifold.with_n_via(20)
    copy.drop_face_chart(())
    assert () in manifold.face_charts and () not in copy.face_charts


def test_load_manifold_reads_either_kind_of_file(creased, tmp_path):
    skill, demos, manifold = creased
    creased_file = manifold.save(tmp_path / "creased.npz")
    assert isinstance(load_manifold(creased_file, skill), CreasedManifold)
    with pytest.warns(CreaseWarning, match="3 active set|2 active set"):
        plain = learn_manifold(demos, skill, SMALL_LEARN)
    plain_file = plain.save(tmp_path / "plain.npz")
    assert isinstance(load_manifold(plain_file, skill), SkillManifold)
    with pytest.raises(DataFileError, match="expected 'planar_four_link'"):
        load_manifold(creased_file, PlanarFourLink())

    # The same name, but its bound called otherwise: the file names an unknown inequality.
    class Renamed(PlanarFourLink):
        name = skill.name

        def build(self, ik, q):
            tip, inf = self.plant.GetFrameByName("tip"), np.inf
            self.goal = ik.AddPositionConstraint(
                tip, np.zeros(3), self.plant.world_frame(), [0, 0, -inf], [0, 0, inf]
            )
            bend = ik.get_mutable_prog().AddLinearConstraint(q[1] + q[2] <= self.fold_limit)
            self.name_inequality(bend, "bend")

    unfolded = Renamed()
    with pytest.raises(DataFileError, match=r"name \['fold'\], which are not inequalities"):
        CreasedManifold.load(creased_file, unfolded)
    # The same name, but three joints: the skill is named as the mismatch, not the file.
    three = types.SimpleNamespace(name=skill.name, joint_dim=3, task_dim=2)
    with pytest.raises(DataFileError, match="4 joints and a 2-D task, but skill .* has 3 joints"):
        CreasedManifold.load(creased_file, three)
    (tmp_path / "demos.npz").write_bytes(demos.save(tmp_path / "d.npz").read_bytes())
    with pytest.raises(DataFileError, match="holds a 'demo_set'"):
        load_manifold(tmp_path / "demos.npz", skill)


def test_cli_learns_evaluates_and_plans_a_creased_manifold(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["demos", "--skill", SPEC, "--grid", "6", "--out", "d", "--no-progress"]) == 0
    demos = "d/part_folded_four_link_demos.npz"
    learn = ["learn", "--skill", SPEC, "--demos", demos, "--out", "d", "--creased"]
    small = ["--n-rbf", "10", "--reg", "1e-4", "--rbf-scale", "8", "--restarts", "2"]
    assert main([*learn, *small, "--n-via", "12", "--no-progress"]) == 0
    manifold = "d/part_folded_four_link_manifold.npz"
    evaluate = ["evaluate", "--skill", SPEC, "--manifold", manifold, "--json", "r/report.json"]
    assert main([*evaluate, "--trials", "1", "--trajectories", "2", "--n-via", "12"]) == 0
    report = json.loads((tmp_path / "r/report.json").read_text())
    assert report["violation_max"] <= 1e-6 and "crossing_planner_time_median_s" in report
    capsys.readouterr()
    plan = ["plan", "--skill", SPEC, "--manifold", manifold, "--out", "p.npz"]
    assert main([*plan, "--start", "0.62", "0.32", "--goal", "0.95", "0.65"]) == 0
    printed = capsys.readouterr().out
    summary = json.loads(printed[: printed.rindex("}") + 1])
    assert summary["converged"] and summary["crossings"] == 1 and summary["violation"] <= 1e-9
    assert (tmp_path / "p.npz").is_file()
    figures = ["figures", "--skill", SPEC, "--demos", demos, "--manifold", manifold]
    assert main([*figures, "--report", "r/report.json", "--out", "f"]) == 0
    for name in ("manifold", "evaluation"):
        assert (tmp_path / f"f/part_folded_four_link_{name}.png").stat().st_size > 10_000


def test_plan_refuses_a_goal_of_the_wrong_size(creased, tmp_path, capsys):
    skill, _, manifold = creased
    path = manifold.save(tmp_path / "m.npz")
    plan = ["plan", "--skill", SPEC, "--manifold", str(path), "--start", "0.62", "0.32"]
    assert main([*plan, "--goal", "0.9"]) == 1
    assert "--goal needs 2 finite numbers (tip_x, tip_y), got 0.9" in capsys.readouterr().err
    plan[-2] = "nan"  # the start, named as the start
    assert main([*plan, "--goal", "0.9", "0.5"]) == 1
    assert "--start needs 2 finite numbers (tip_x, tip_y), got nan 0.32" in capsys.readouterr().err


@pytest.mark.slow
def test_arm_creases_runs_the_protocol_on_a_user_skill(tmp_path, capsys):
    out = tmp_path / "c"
    args = ["arm", "creases", "--skill", SPEC, "--grid", "6", "--trials", "1"]
    assert main([*args, "--trajectories", "2", "--out", str(out), "--no-progress"]) == 0
    report = json.loads((out / "part_folded_four_link_creased.json").read_text())
    assert report["violation_max"] <= 1e-6
    assert (out / "part_folded_four_link_creased_manifold.npz").is_file()


def test_only_the_refined_faces_lsml_geodesic_stops_early(creased):
    """On the fold face the default planner moves every via point to the face's optimum
    afterwards, so its LSML geodesic stops at the looser step; the free face, and every face
    of the planner without that step, keep the geodesic planner's own tolerance."""
    from drake_manifold.planning.creases.manifold import (
        CREASED_LSML_PLANNER,
        REFINED_FACE_GEODESIC_TOL,
    )
    from drake_manifold.planning.geodesic import GeodesicPlanner

    _, _, manifold = creased
    default_tol = GeodesicPlanner(manifold.chart_field(()), n_via=12).tol
    assert manifold.planner(("fold",), 12).tol == REFINED_FACE_GEODESIC_TOL > default_tol
    assert manifold.planner((), 12).tol == default_tol
    lsml = manifold.with_planner(CREASED_LSML_PLANNER)
    assert lsml.planner(("fold",), 12).tol == default_tol


def test_fold_face_points_go_to_the_refinement_unprojected(creased, monkeypatch):
    # The fold piece's LSML poses are refined on their face without a projection first. A
    # point whose refinement is refused is projected and refined as before: the same optimum.
    import drake_manifold.planning.creases.manifold as creased_module

    skill, _, manifold = creased
    ends = [skill.solve(x).raise_if_failed().q for x in (FOLDED_GOAL, OPEN_GOAL)]
    deferred = manifold.plan(*ends).path
    refine, calls = creased_module.refine_on_planned_faces, []

    def refuse_first(skill, path, faces, *args, **kwargs):
        calls.append(len(path))
        if len(calls) == 1:  # every point of the first call refused
            return path, np.zeros(len(path) - 2, dtype=bool)
        return refine(skill, path, faces, *args, **kwargs)

    monkeypatch.setattr(creased_module, "refine_on_planned_faces", refuse_first)
    refused = manifold.plan(*ends)
    assert len(calls) > 1 and refused.converged
    np.testing.assert_allclose(refused.path, deferred, atol=1e-9)
    assert path_violation(skill, refused.path) <= 1e-9


def test_a_loaded_manifold_is_warmed_by_a_plan_across_its_crease(creased, tmp_path, monkeypatch):
    # The first plan of a process loads the compiled kernels (half a second against a few
    # milliseconds); load plans once across the crease and once to a goal instead, quietly.
    skill, _, manifold = creased
    path = manifold.save(tmp_path / "m.npz")
    plans, goals = [], []
    plan, to_goal = CreasedManifold.plan, CreasedManifold.plan_to_goal

    def counted(self, q_start, q_end):
        result = plan(self, q_start, q_end)
        plans.append(result)
        return result

    def counted_goal(self, q_start, x_goal, **kwargs):
        goals.append(x_goal)
        return to_goal(self, q_start, x_goal, **kwargs)

    monkeypatch.setattr(CreasedManifold, "plan", counted)
    monkeypatch.setattr(CreasedManifold, "plan_to_goal", counted_goal)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_manifold(path, skill)
    assert len(goals) == 1 and len(plans) >= 2  # the warm-up's path, then the goal's
    assert plans[0].converged and len(plans[0].charts) == 2
    # A manifold with a single demo has no path to warm up on.
    CreasedManifold(skill, manifold.charts, manifold.support_q[:1], manifold.support_x[:1],
                    manifold.labels[:1], manifold.active_sets).warm()  # fmt: skip
