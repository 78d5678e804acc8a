"""End-to-end arm pipeline on small settings: demos → graph → model → evaluation → figures."""

import json

import numpy as np
import pytest

from drake_manifold.arm.experiment import ArmSettings, evaluate, generate_demos, learn
from drake_manifold.cli.main import main
from drake_manifold.errors import DataFileError
from drake_manifold.evaluation.bars import ARM_BARS, ARM_QUICK_BARS
from drake_manifold.planning.manifold import OutsideSupportWarning, SkillManifold

SMALL = dict(
    grid_points=15,
    n_rbf_grid=(20,),
    reg_grid=(1e-4,),
    n_restarts=4,
    trials=2,
    trajectories=4,
)


@pytest.fixture(scope="module")
def pipeline():
    settings = ArmSettings(**SMALL)
    demos = generate_demos(settings, show_progress=False)
    manifold, table = learn(demos, settings)
    return settings, demos, manifold, table


def test_demos_cover_the_grid(pipeline):
    settings, demos, _, _ = pipeline
    assert len(demos) == settings.grid_points**2 and not demos.failures
    assert demos.n_trajectories == settings.grid_points


def test_evaluation_report(pipeline):
    settings, _, manifold, _ = pipeline
    report, paths = evaluate(manifold, settings, show_progress=False)
    for key in (
        "interp_rmse_mean",
        "interp_rmse_std",
        "extrap_rmse_mean",
        "extrap_rmse_std",
        "planner_time_median_s",
        "optimiser_time_median_s",
        "speedup_median",
        "n_via_points",
        "q_c",
        "seeds",
        "settings",
    ):
        assert key in report
    # The paper's interpolation figure is 1.9e-4 rad; even this small model beats it.
    assert report["interp_rmse_mean"] < ARM_BARS["interp_rmse_mean"]
    assert report["interp_rmse_mean"] < report["extrap_rmse_mean"] < ARM_BARS["extrap_rmse_mean"]
    # Loose: the planner is faster than the warm-started optimiser on the same paths.
    assert report["speedup_median"] > ARM_QUICK_BARS["speedup_median"]
    assert paths["interp_paths"].shape == (2, 4, settings.n_via, 3)
    assert report["task_goal_error_max"] < 1e-8


def test_manifold_round_trip_and_wrong_skill(pipeline, tmp_path):
    _, _, manifold, _ = pipeline
    path = manifold.save(tmp_path / "m.npz")
    back = SkillManifold.load(path, skill_name="three_link_arm")
    q = manifold.support_q[:5]
    np.testing.assert_allclose(back.model.tangent_basis(q), manifold.model.tangent_basis(q))
    with pytest.raises(DataFileError, match="expected 'khr1hv_swing'"):
        SkillManifold.load(path, skill_name="khr1hv_swing")


def test_far_goal_warns_with_distance(pipeline):
    settings, _, manifold, _ = pipeline
    skill = settings.skill()
    q0 = manifold.support_q[0]
    with pytest.warns(OutsideSupportWarning, match="outside the learnt region") as record:
        manifold.reach(q0, np.array([0.3, 2.4]), skill.task_map, skill.task_jacobian)
    assert record[0].message.distance == pytest.approx(np.hypot(0.3, 0.6), rel=1e-6)


def test_cli_pipeline_writes_reports_and_figures(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["arm", "demos", "--grid", "12", "--out", "d", "--no-progress"]) == 0
    # 40 training poses: this checks the command; tests/test_lsml.py checks the model.
    learn = ["arm", "learn", "--demos", "d/arm_demos.npz", "--out", "d", "--n-train", "40"]
    assert main([*learn, "--no-progress"]) == 0
    (tmp_path / "r").mkdir()  # a --json file goes into an existing folder
    assert (
        main(
            [
                "arm",
                "evaluate",
                "--manifold",
                "d/arm_manifold.npz",
                "--trials",
                "1",
                "--trajectories",
                "2",
                "--json",
                "r/report.json",
                "--no-progress",
            ]
        )
        == 0
    )
    report = json.loads((tmp_path / "r/report.json").read_text())
    assert report["settings"]["trials"] == 1
    assert (tmp_path / "r/report.npz").is_file()
    assert (
        main(
            [
                "arm",
                "figures",
                "--manifold",
                "d/arm_manifold.npz",
                "--report",
                "r/report.json",
                "--out",
                "f",
                "--no-progress",
            ]
        )
        == 0
    )
    assert (tmp_path / "f/fig1_arm_manifold.png").stat().st_size > 10_000
    assert (tmp_path / "f/fig2_arm_evaluation.png").stat().st_size > 10_000


@pytest.mark.parametrize(
    "argv, message",
    [
        (["arm", "evaluate", "--trials", "0"], "trials must be an integer >= 1"),
        (["arm", "evaluate", "--n-via", "2"], "n_via must be an integer >= 3"),
        (["arm", "demos", "--grid", "-2"], "--grid must be >= 2"),
        (["arm", "learn", "--demos", "missing.npz"], "no such file"),
    ],
)
def test_cli_rejects_bad_arguments(argv, message, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main([*argv, "--no-progress"]) == 1
    assert message in capsys.readouterr().err


def test_demos_of_another_skill_are_refused(tmp_path):
    from importlib.resources import files

    from drake_manifold.errors import InputError
    from drake_manifold.skills.demos import DemoSet

    humanoid = DemoSet.load(files("drake_manifold.data") / "khr1hv_swing_demos.npz")
    with pytest.raises(InputError, match="not of .three_link_arm."):
        learn(humanoid, ArmSettings(**SMALL))


def test_cli_reports_bad_model_file(tmp_path, capsys):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"garbage")
    assert main(["arm", "evaluate", "--manifold", str(bad), "--trials", "1"]) == 1
    assert "corrupt or unreadable" in capsys.readouterr().err
