"""A user's skill that misbehaves, and ground truths that fail: demos in parallel workers from
a skill file or module, skill methods returning wrong shapes or NaN, a manifold file with a
NaN in its model, and evaluations whose optimiser misses some queries."""

import gc
import json
import textwrap

import numpy as np
import pytest
from fault_skills import tiny_skill_source
from user_skill import FoldedFourLink, PlanarFourLink

from drake_manifold.cli.main import main
from drake_manifold.errors import DataFileError, SkillContractError
from drake_manifold.evaluation.protocol import evaluate_manifold
from drake_manifold.evaluation.queries import EvaluationSettings
from drake_manifold.learning.lsml import TangentSpaceModel
from drake_manifold.pipeline import LearnSettings, learn_manifold, load_skill, make_demos
from drake_manifold.skills.skill import OptimalPose, Skill, TaskRegion, check_skill_outputs

SMALL_LEARN = LearnSettings(
    n_rbf_grid=(10,), reg_grid=(1e-3,), rbf_scale_grid=(4.0,), n_restarts=2, n_via=10
)

# A skill without Drake: q*(x) = (x0, x1, (x0 + x1) / 2), and two with faults.
TINY_SKILL = tiny_skill_source(
    "0.5 * (x[0] + x[1])",
    """

class Raising(Tiny):
    def _solve(self, x, q_init):
        raise RuntimeError("the solver exploded")


class WrongShape(Tiny):
    def task_map(self, q):
        return np.asarray(q, dtype=float)  # (D,) instead of (d,)
""",
)


@pytest.fixture
def tiny_file(tmp_path):
    (tmp_path / "skills").mkdir()
    path = tmp_path / "skills" / "tiny_user_skill.py"
    path.write_text(textwrap.dedent(TINY_SKILL))
    return path


def test_demos_in_workers_load_a_skill_file(tiny_file, tmp_path, monkeypatch, capsys):
    """`demos --skill path/file.py:Class --workers 2`, the file in a folder the workers
    could not import it from: they load it by its path, and the demos are the skill's."""
    monkeypatch.chdir(tmp_path)
    spec = f"{tiny_file.parent.name}/{tiny_file.name}:Tiny"  # relative to the working folder
    out = tmp_path / "out"
    command = ["demos", "--skill", spec, "--grid", "3", "--workers", "2", "--out", str(out)]
    assert main([*command, "--no-progress"]) == 0, capsys.readouterr().err
    arrays = np.load(out / "tiny_demos.npz")
    np.testing.assert_allclose(arrays["q"][:, 2], arrays["q"][:, :2].mean(axis=1))
    assert len(arrays["x"]) == 9 and len(set(arrays["trajectory"])) == 3


def test_a_skill_raising_in_a_worker_is_a_one_line_error(tiny_file, tmp_path, capsys):
    """The skill raises inside the parallel workers: the command fails with one line naming
    the exception, no traceback."""
    spec = f"{tiny_file}:Raising"
    command = ["demos", "--skill", spec, "--grid", "3", "--workers", "2", "--out", str(tmp_path)]
    gc.collect()  # what earlier tests left to finalise warns now, not inside the command
    capsys.readouterr()
    assert main([*command, "--no-progress"]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "RuntimeError: the solver exploded" in err
    assert "worker" in err


def test_a_skill_whose_task_map_has_the_wrong_shape_is_refused_before_any_solve(
    tiny_file, tmp_path, capsys
):
    """task_map returns (D,) for a pose instead of (d,): one message naming the skill, the
    method, the shape it returned and the shape expected; no demo file."""
    spec = f"{tiny_file}:WrongShape"
    assert main(["demos", "--skill", spec, "--grid", "3", "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "'tiny'" in err and "task_map" in err and "(3,)" in err and "(2,)" in err
    assert not (tmp_path / "tiny_demos.npz").exists()
    with pytest.raises(SkillContractError, match=r"task_map.*shape \(3,\), expected shape \(2,\)"):
        make_demos(load_skill(spec), grid=3, show_progress=False)


class _Skill(Skill):
    """A 1-D line skill whose methods can be made to misbehave one at a time."""

    name = "line"
    joint_names = ("a", "b")
    task_names = ("x",)
    joint_lower = np.array([-2.0, -2.0])
    joint_upper = np.array([2.0, 2.0])
    region = TaskRegion(np.array([0.0]), np.array([1.0]))

    def __init__(self, fault=None):
        self.fault = fault

    def task_map(self, q):
        q = np.asarray(q, dtype=float)
        if self.fault == "batch" and q.ndim == 2:
            return q[:, 0]  # (N,) instead of (N, 1)
        return q[..., :1]

    def task_jacobian(self, q):
        return np.array([[np.nan if self.fault == "jacobian" else 1.0, 0.0]])

    def constraint_margins(self, q):
        return {"box": float("nan") if self.fault == "margins" else 1.0}

    def _solve(self, x, q_init):
        q = np.array([x[0], 0.5 * x[0]])
        if self.fault == "pose":
            q = q[:1]
        if self.fault == "nan_pose":
            q = np.array([np.nan, 0.0])
        return OptimalPose(x, q, True, "exact", "ok", 0.0, 0.0, 0.0, solver_time_s=0.0)


@pytest.mark.parametrize(
    "fault, message",
    [
        (
            "batch",
            r"task_map\(q\) for q of shape \(2, D\) returned shape \(2,\), expected shape "
            r"\(2, 1\)",
        ),
        ("jacobian", r"task_jacobian\(q\) returned 1 NaN or infinite value"),
        ("margins", r"constraint_margins\(q\) returned nan for 'box'"),
    ],
)
def test_skill_methods_returning_bad_values_are_named(fault, message):
    """A batch task map of the wrong shape, a NaN Jacobian, a NaN margin: the check names
    the skill and the method, and solving refuses the skill before its first solve."""
    with pytest.raises(SkillContractError, match=r"skill 'line' \(_Skill\): " + message):
        check_skill_outputs(_Skill(fault))
    with pytest.raises(SkillContractError, match=message):
        _Skill(fault).solve(np.array([0.5]))


@pytest.mark.parametrize(
    "fault, message",
    [
        ("pose", r"_solve returned a pose of shape \(1,\), expected \(2,\)"),
        ("nan_pose", "_solve returned a successful pose with NaN"),
    ],
)
def test_a_solve_returning_a_bad_pose_is_a_contract_error(fault, message):
    """_solve returns a pose of the wrong length, or a 'successful' NaN pose."""
    with pytest.raises(SkillContractError, match=message):
        _Skill(fault).solve(np.array([0.5]))


def test_a_nan_in_a_model_array_is_named_with_its_count(tmp_path):
    """A manifold model file with one NaN in theta: the error says theta holds one
    non-finite value (not a list of shapes that are all right)."""
    rng = np.random.default_rng(0)
    t = rng.uniform(-1, 1, 40)
    q = np.stack([t, 0.5 * t, t**2], axis=1)
    order = np.argsort(t)
    edges = np.stack([order[:-1], order[1:]], axis=1)
    model = TangentSpaceModel(1, n_rbf=4, n_restarts=1, n_iter=5, random_state=0).fit(q, edges)
    arrays, meta = model.to_arrays()
    arrays["theta"] = arrays["theta"].copy()
    arrays["theta"][0, 0, 0] = np.nan
    arrays["widths"] = arrays["widths"][:-1]
    with pytest.raises(DataFileError, match="theta holds 1 non-finite value") as error:
        TangentSpaceModel.from_arrays(arrays, meta, source="m.npz")
    assert "widths has shape (3,), expected (4,)" in str(error.value)
    assert "centres" not in str(error.value)


def test_ipopt_poses_on_a_binding_inequality_pass_the_recheck():
    """IPOPT solves a goal where the fold inequality binds: its pose must meet the base's
    own 1e-9 re-check, so that the first solver's answer is kept (no relaxed bound)."""
    skill = FoldedFourLink()
    skill.solver_name = "ipopt"  # IPOPT first, SNOPT the fallback
    pose = skill.solve(np.array([0.68178, 0.38398]))
    assert pose.success and pose.solver == "ipopt", pose.details["attempts"]
    assert len(pose.details["attempts"]) == 1
    assert skill.constraint_margins(pose.q)["fold"] >= -1e-9
    assert skill.describe()["ipopt_options"]["bound_relax_factor"] == 0.0


@pytest.fixture(scope="module")
def folded():
    skill = FoldedFourLink()
    demos = make_demos(skill, grid=6, show_progress=False)
    return skill, learn_manifold(demos, skill, SMALL_LEARN)


def test_an_evaluation_of_the_folded_skill_scores_every_query(folded):
    """The folded 4-link skill, 10 queries of each kind: SNOPT stops at its precision limit
    on some via points and IPOPT takes over; the evaluation completes and scores them all."""
    _, manifold = folded
    settings = EvaluationSettings(trials=1, trajectories=10, n_via=10, cold_starts=False)
    report, paths = evaluate_manifold(manifold, settings, show_progress=False)
    assert report["unscored_queries"] == 0 and report["unscored_query_reasons"] == []
    assert np.all(np.isfinite(paths["interp_paths"]))
    assert report["interp_rmse_mean"] < report["extrap_rmse_mean"]


class FarRefused(PlanarFourLink):
    """The planar arm whose optimiser refuses goals beyond tip_x = 1.04 (a failed ground
    truth on some extrapolation queries, none inside the region)."""

    def check_solution(self, q, x, z):
        return (["tip_x beyond 1.04"] if x[0] > 1.04 else []), {}


@pytest.mark.filterwarnings("ignore::drake_manifold.skills.constraints.CreaseWarning")
def test_an_evaluation_with_failed_ground_truths_completes_and_counts_them():
    """Some queries' optimiser solves fail: they are left unscored, counted with their
    reasons in the report, their paths NaN, and the other queries scored."""
    skill = FarRefused()
    manifold = learn_manifold(make_demos(skill, grid=5, show_progress=False), skill, SMALL_LEARN)
    settings = EvaluationSettings(trials=2, trajectories=4, n_via=8, cold_starts=False)
    report, paths = evaluate_manifold(manifold, settings, show_progress=False)
    unscored = report["unscored_query_reasons"]
    assert 0 < report["unscored_queries"] == len(unscored) < 8
    assert {u["kind"] for u in unscored} == {"extrap"}
    assert all("tip_x beyond 1.04" in u["reason"] for u in unscored)
    for u in unscored:
        assert np.all(np.isnan(paths["extrap_paths"][u["trial"], u["query"]]))
    assert np.isfinite(report["extrap_rmse_mean"]) and np.isfinite(report["interp_rmse_mean"])
    assert np.all(np.isfinite(paths["interp_paths"]))
    json.dumps(report, allow_nan=False)  # the report stays strict JSON


def test_demos_along_a_path_with_an_unreachable_goal_record_it_and_go_on():
    """A demo goal path passes a goal out of the arm's reach: that goal is a recorded
    failure with its reason, and the other goals of the path are solved."""
    skill = PlanarFourLink()
    path = np.array([[0.8, 0.5], [2.0, 0.0], [0.8, 0.6]])
    demos = make_demos(skill, goal_paths=[path], show_progress=False)
    assert len(demos) == 2 and len(demos.failures) == 1
    assert (
        demos.failures[0]["index"] == 1
        and "out of the robot's reach" in demos.failures[0]["status"]
    )
    np.testing.assert_allclose(demos.x, path[[0, 2]], atol=1e-8)
