"""A skill defined outside the package (tests/user_skill.py) through the generic chain: API
and CLI, demos → learn → evaluate → figures; and the DrakeIKSkill base's contract (KKT
residual with an active inequality, SNOPT info 41, solver time)."""

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from user_skill import FoldedFourLink, PlanarFourLink

from drake_manifold import OptimalPose, Skill, SkillManifold, TaskRegion
from drake_manifold.cli.main import main
from drake_manifold.errors import InputError, SkillContractError
from drake_manifold.evaluation.protocol import evaluate_manifold
from drake_manifold.evaluation.queries import EvaluationSettings
from drake_manifold.pipeline import LearnSettings, learn_manifold, load_skill, make_demos
from drake_manifold.visualization import figures as viz

SPEC = f"{Path(__file__).with_name('user_skill.py')}:PlanarFourLink"
SMALL_LEARN = LearnSettings(
    n_rbf_grid=(10,), reg_grid=(1e-3,), rbf_scale_grid=(4.0,), n_restarts=2, n_via=10
)
SMALL_EVAL = EvaluationSettings(trials=1, trajectories=2, n_via=10)


@pytest.fixture(scope="module")
def chain():
    skill = PlanarFourLink()
    demos = make_demos(skill, grid=8, show_progress=False)
    manifold = learn_manifold(demos, skill, SMALL_LEARN)
    return skill, demos, manifold


def test_api_chain_on_a_user_skill(chain, tmp_path):
    skill, demos, manifold = chain
    assert len(demos) == 64 and not demos.failures and demos.joint_dim == 4
    assert manifold.skill is skill and manifold.model.n_components == 2
    # Bound: task goals need no callables.
    q0 = manifold.support_q[0]
    path, goal = manifold.plan_to_goal(q0, np.array([0.8, 0.5]))
    assert goal.converged and np.linalg.norm(skill.task_map(goal.pose) - [0.8, 0.5]) < 1e-6
    report, paths = evaluate_manifold(manifold, SMALL_EVAL, show_progress=False)
    assert paths["interp_paths"].shape == (1, 2, 10, 4)
    assert report["skill"] == "planar_four_link" and "paper" not in report
    assert report["interp_rmse_mean"] < report["extrap_rmse_mean"]
    assert report["interp_rmse_mean"] < 0.05
    # Planner and optimiser timed in the same run (no bound: a tiny program solves fast).
    assert report["planner_time_median_s"] > 0 and report["optimiser_time_median_s"] > 0
    fig = viz.draw_evaluation_figure(report, paths, skill, grid_x=demos.x)
    assert viz.save_figure(fig, tmp_path / "e.png").stat().st_size > 10_000
    fig = viz.draw_manifold_figure(demos, manifold)
    assert viz.save_figure(fig, tmp_path / "m.png").stat().st_size > 10_000


def test_learn_without_the_chart_plans_with_the_lsml_geodesic(tmp_path, monkeypatch, capsys):
    """learn --no-chart skips the sensitivity solves; the manifold says which planner it has."""
    monkeypatch.chdir(tmp_path)
    assert main(["demos", "--skill", SPEC, "--grid", "5", "--out", "d", "--no-progress"]) == 0
    learn = ["learn", "--skill", SPEC, "--demos", "d/planar_four_link_demos.npz", "--out", "d"]
    small = ["--n-rbf", "10", "--reg", "1e-3", "--rbf-scale", "4", "--restarts", "2"]
    assert main([*learn, *small, "--n-via", "10", "--no-chart", "--no-progress"]) == 0
    assert "default planner: lsml (LSML geodesic" in capsys.readouterr().out
    loaded = SkillManifold.load("d/planar_four_link_manifold.npz", skill=PlanarFourLink())
    assert loaded.chart is None and loaded.default_planner == "lsml"


def test_loaded_manifold_binds_its_skill(chain, tmp_path):
    skill, _, manifold = chain
    path = manifold.save(tmp_path / "m.npz")
    unbound = SkillManifold.load(path)
    with pytest.raises(InputError, match="not bound"):
        unbound.reach(manifold.support_q[0], np.array([0.8, 0.5]))
    bound = SkillManifold.load(path, skill=skill)
    assert bound.reach(manifold.support_q[0], np.array([0.8, 0.5])).converged
    with pytest.raises(InputError, match="cannot bind"):
        unbound.bind(FoldedFourLink())


def test_cli_chain_on_a_user_skill(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["demos", "--skill", SPEC, "--grid", "7", "--out", "d", "--no-progress"]) == 0
    learn = ["learn", "--skill", SPEC, "--demos", "d/planar_four_link_demos.npz", "--out", "d"]
    small = ["--n-rbf", "10", "--reg", "1e-3", "--rbf-scale", "4", "--restarts", "2"]
    capsys.readouterr()
    assert main([*learn, *small, "--n-via", "10", "--no-progress"]) == 0
    assert "default planner: chart (chart geodesic" in capsys.readouterr().out
    manifold = "d/planar_four_link_manifold.npz"
    evaluate = ["evaluate", "--skill", SPEC, "--manifold", manifold, "--json", "r/report.json"]
    assert main([*evaluate, "--trials", "1", "--trajectories", "2", "--n-via", "10"]) == 0
    assert '"lsml": {' in capsys.readouterr().out
    report = json.loads((tmp_path / "r/report.json").read_text())
    assert report["skill"] == "planar_four_link" and report["evaluation_settings"]["trials"] == 1
    # The headline is the default planner's whole call; the LSML geodesic's row is beside.
    assert report["planner"] == "chart" and report["lsml"]["interp_rmse_mean"] > 0
    assert report["planner_inner_time_median_s"] <= report["planner_time_median_s"]
    figures = ["figures", "--skill", SPEC, "--demos", "d/planar_four_link_demos.npz"]
    assert main([*figures, "--manifold", manifold, "--report", "r/report.json", "--out", "f"]) == 0
    for name in ("manifold", "evaluation"):
        assert (tmp_path / f"f/planar_four_link_{name}.png").stat().st_size > 10_000


@pytest.mark.parametrize(
    "spec, message",
    [
        ("no_colon", "must look like package.module:ClassName"),
        ("no_such_module_xyz:Arm", "cannot import the skill module"),
        ("json:JSONDecoder", "is not a Skill subclass"),
        ("drake_manifold.skills.skill:Nope", "has no 'Nope'"),
        ("drake_manifold.skills.skill:Skill", "failed"),
        ("missing/file.py:Arm", "no such skill file"),
    ],
)
def test_cli_rejects_a_bad_skill_spec(spec, message, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["demos", "--skill", spec, "--no-progress"]) == 1
    assert message in capsys.readouterr().err
    with pytest.raises(InputError):
        load_skill(spec)


def test_kkt_residual_accounts_for_an_active_inequality():
    skill = FoldedFourLink()
    pose = skill.solve(np.array([0.6, 0.4])).raise_if_failed()
    assert pose.details["active_set"] == ["fold"]
    assert skill.constraint_margins(pose.q)["fold"] == pytest.approx(0.0, abs=1e-8)
    assert pose.details["kkt_residual"] < 1e-7 and pose.details["kkt_dual_violation"] == 0.0
    # Projecting off the task Jacobian alone (no inequality) leaves a large residual.
    jac = skill.task_jacobian(pose.q)
    gradient = np.diag([1.0, 1.0, 2.0, 4.0]) @ (pose.q - skill.q_rest)
    assert np.linalg.norm(gradient - np.linalg.pinv(jac) @ jac @ gradient) > 1e-2
    # Free of the inequality, the residual is the arm's ||(I - J⁺J)(q - q_c)|| form.
    arm = PlanarFourLink()
    free = arm.solve(np.array([0.8, 0.5]))
    assert free.details["active_set"] == [] and free.details["kkt_residual"] < 1e-7
    jac = arm.task_jacobian(free.q)
    gradient = np.diag([1.0, 1.0, 2.0, 4.0]) @ (free.q - arm.q_rest)
    projected = np.linalg.norm(gradient - np.linalg.pinv(jac) @ jac @ gradient)
    assert free.details["kkt_residual"] == pytest.approx(projected, rel=1e-3, abs=1e-12)


def _snopt_result(z, info=41):
    return SimpleNamespace(
        get_x_val=lambda: z,
        get_solver_details=lambda: SimpleNamespace(info=info),
        get_solution_result=lambda: SimpleNamespace(__str__=lambda self: "kIterationLimit"),
        is_success=lambda: False,
        get_optimal_cost=lambda: 0.0,
    )


def _off_optimum(skill, q, x, step=0.05):
    """A pose with the same tip as ``q`` but moved along the task null space."""
    jac = skill.task_jacobian(q)
    q = q + step * np.linalg.svd(jac)[2][-1]
    for _ in range(20):
        q = q - np.linalg.pinv(skill.task_jacobian(q)) @ (skill.task_map(q) - x)
    return q


def test_snopt_info_41_counts_only_at_a_kkt_point():
    skill, x = PlanarFourLink(), np.array([0.6, 0.4])
    pose = skill.solve(x).raise_if_failed()
    skill.set_goal(x)
    at_optimum = skill._outcome("snopt", _snopt_result(skill.program_values(pose.q)), x)
    assert at_optimum["accepted"] and at_optimum["success"]
    moved = skill.program_values(_off_optimum(skill, pose.q, x))
    assert not skill._outcome("snopt", _snopt_result(moved), x)["accepted"]
    assert not skill._outcome("snopt", _snopt_result(moved, info=1), x)["accepted"]
    skill.kkt_tolerance = None
    assert not skill._outcome("snopt", _snopt_result(skill.program_values(pose.q)), x)["accepted"]


class _Sloppy(Skill):
    name = "sloppy"
    joint_names = ("a",)
    task_names = ("x",)
    joint_lower, joint_upper = np.array([-1.0]), np.array([1.0])
    region = TaskRegion(np.array([0.0]), np.array([1.0]))

    def __init__(self, returns):
        self.returns = returns

    def task_map(self, q):
        return np.asarray(q, float)

    def task_jacobian(self, q):
        return np.eye(1)

    def _solve(self, x, q_init):
        if self.returns == "dict":
            return {"q": x}
        time_s = {"unset": None, "nan": float("nan")}[self.returns]
        return OptimalPose(x, x, True, "none", "ok", 0.0, 0.0, 0.0, solver_time_s=time_s)


@pytest.mark.parametrize("returns", ["unset", "nan", "dict"])
def test_skill_contract_errors(returns):
    with pytest.raises(SkillContractError):
        _Sloppy(returns).solve(np.array([0.5]))


def test_help_shows_the_contract():
    from drake_manifold import DrakeIKSkill

    assert "_solve(x, q_init)" in Skill.__doc__ and "solver_time_s" in Skill.__doc__
    for name in ("build", "set_goal", "task_map", "task_jacobian", "region", "active_set"):
        assert name in DrakeIKSkill.__doc__


@pytest.mark.parametrize("dim", [1, 2, 4, 6])
def test_joint_space_panels_for_any_dimension(dim, tmp_path):
    rng = np.random.default_rng(0)
    q = rng.normal(size=(40, dim))
    bases = rng.normal(size=(40, dim, 2))
    fig = viz.plt.figure()
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)
    for ax in (ax3, ax2):
        viz.plot_joint_manifold(ax, q, q[:10], "joints")
        viz.plot_tangent_field(ax, q, bases)
    assert ax3.get_zlabel() or dim < 3
    assert viz.save_figure(fig, tmp_path / "f.png").stat().st_size > 5_000
    assert len(viz.projection_joints(q)) == min(dim, 3)
