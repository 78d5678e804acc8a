"""Outputs that never overwrite each other or an input, reports that stay one set with their
paths, and figures that check every input before drawing anything."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from drake_manifold.cli.main import main
from drake_manifold.errors import DataFileError, InputError
from drake_manifold.evaluation.protocol import load_report, write_report

ARM = "drake_manifold.arm:ThreeLinkArmSkill"


@pytest.fixture(scope="module")
def arm_files(tmp_path_factory):
    """A tiny real arm demo set and manifold on disk: ``(demos, manifold)`` paths."""
    from drake_manifold.arm import ArmSettings, generate_demos, learn

    settings = ArmSettings(
        grid_points=4,
        n_train=16,
        n_rbf_grid=(5,),
        reg_grid=(1e-3,),
        rbf_scale_grid=(4.0,),
        n_restarts=1,
    )
    folder = tmp_path_factory.mktemp("arm")
    demos = generate_demos(settings, show_progress=False)
    manifold, _ = learn(demos, settings)
    return demos.save(folder / "demos.npz"), manifold.save(folder / "manifold.npz")


def _arm_report(path, skill="three_link_arm", joints=3):
    """A report in the protocol's shape (what the figures draw), one trial of two paths."""
    report = {
        "skill": skill,
        "interp_rmse_mean": 1e-4,
        "interp_rmse_std": 1e-5,
        "extrap_rmse_mean": 1e-2,
        "extrap_rmse_std": 1e-3,
        "planner_time_median_s": 1e-3,
        "task_goal_planner_time_median_s": 2e-3,
        "optimiser_time_median_s": 1e-1,
        "n_via_points": 3,
    }
    q = np.tile(np.linspace(0.1, 0.5, joints), (1, 2, 3, 1))
    paths = {"interp_paths": q, "extrap_paths": q}
    return write_report(report, paths, path)[0]


def _no_demos_made(monkeypatch):
    """Making the arm's demos fails the test: a refusal must come before that work."""

    def refuse(*args, **kwargs):
        raise AssertionError("demos were made before the inputs were checked")

    monkeypatch.setattr("drake_manifold.arm.figures.generate_demos", refuse)


# --- outputs that collide with each other or with an input ----------------------------------
def test_evaluate_refuses_a_json_whose_paths_would_overwrite_the_manifold(
    arm_files, tmp_path, capsys
):
    """``evaluate --manifold M.npz --json M.json``: M.npz is kept, the command says why."""
    manifold = tmp_path / "m.npz"
    shutil.copy(arm_files[1], manifold)
    before = manifold.read_bytes()
    argv = ["evaluate", "--skill", ARM, "--manifold", str(manifold)]
    argv += ["--json", str(tmp_path / "m.json")]
    assert main([*argv, "--trials", "1", "--trajectories", "1", "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "the paths of --json" in err and "would overwrite --manifold" in err
    assert manifold.read_bytes() == before


def test_arm_evaluate_refuses_a_json_whose_paths_would_overwrite_the_manifold(
    arm_files, tmp_path, capsys
):
    manifold = tmp_path / "m.npz"
    shutil.copy(arm_files[1], manifold)
    before = manifold.read_bytes()
    argv = ["arm", "evaluate", "--manifold", str(manifold), "--json", str(tmp_path / "m.json")]
    assert main([*argv, "--trials", "1", "--trajectories", "1", "--no-progress"]) == 1
    assert "would overwrite --manifold" in capsys.readouterr().err
    assert manifold.read_bytes() == before


def test_a_json_named_npz_is_refused_as_one_file_with_its_paths(arm_files, tmp_path, capsys):
    """``--json r.npz`` would put the report and its paths in one file: refused up front."""
    argv = ["arm", "evaluate", "--manifold", str(arm_files[1]), "--json", str(tmp_path / "r.npz")]
    assert main([*argv, "--trials", "1", "--trajectories", "1", "--no-progress"]) == 1
    assert "names the report's JSON; give a .json name" in capsys.readouterr().err
    assert not (tmp_path / "r.npz").exists()
    with pytest.raises(InputError, match="its paths go to"):
        write_report({"a": 1}, {"p": np.zeros(2)}, tmp_path / "r.npz")


def test_humanoid_evaluate_refuses_a_json_into_the_models_folder(tmp_path, capsys):
    """``humanoid evaluate --models D --json D/khr1hv_swing_manifold.json`` would replace
    that folder's swing manifold with the planned paths."""
    models = tmp_path / "models"
    models.mkdir()
    argv = ["humanoid", "evaluate", "--models", str(models), "--trials", "1", "--no-progress"]
    assert main([*argv, "--json", str(models / "khr1hv_swing_manifold.json")]) == 1
    assert "would overwrite --models' khr1hv_swing_manifold.npz" in capsys.readouterr().err


def test_learn_refuses_to_write_the_manifold_over_its_demos(arm_files, tmp_path, capsys):
    demos = tmp_path / "three_link_arm_manifold.npz"
    shutil.copy(arm_files[0], demos)
    argv = ["learn", "--skill", ARM, "--demos", str(demos), "--out", str(tmp_path)]
    assert main([*argv, "--restarts", "1", "--n-rbf", "5", "--reg", "1e-3"]) == 1
    assert "would overwrite --demos" in capsys.readouterr().err
    argv = ["arm", "learn", "--demos", str(tmp_path / "arm_manifold.npz"), "--out", str(tmp_path)]
    shutil.copy(arm_files[0], tmp_path / "arm_manifold.npz")
    assert main([*argv, "--n-train", "4", "--no-progress"]) == 1
    assert "would overwrite --demos" in capsys.readouterr().err


def test_view_refuses_an_html_page_over_its_model_file(tmp_path, capsys):
    model = tmp_path / "robot.urdf"
    model.write_text("<robot name='r'><link name='a'/></robot>")
    assert main(["view", str(model), "--html", str(model)]) == 1
    assert "would overwrite the model file" in capsys.readouterr().err
    assert "<robot" in model.read_text()


# --- figures check the report's skill and shape before drawing ------------------------------
def test_figures_refuse_the_report_of_another_skill_before_drawing(arm_files, tmp_path, capsys):
    """``figures --skill A --report <B's report>`` draws nothing and names both skills."""
    report = _arm_report(tmp_path / "keep_out.json", skill="three_link_arm_keep_out")
    out = tmp_path / "figs"
    demos, manifold = arm_files
    argv = ["figures", "--skill", ARM, "--demos", str(demos), "--manifold", str(manifold)]
    assert main([*argv, "--report", str(report), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "'three_link_arm_keep_out'" in err and "'three_link_arm' expected" in err
    assert not out.exists() or not list(out.iterdir())


def test_figures_refuse_paths_of_another_joint_count_before_drawing(arm_files, tmp_path, capsys):
    """A report whose paths have 2 joints, for a 3-joint skill: refused, no figure left."""
    report = _arm_report(tmp_path / "r.json", joints=2)
    out = tmp_path / "figs"
    demos, manifold = arm_files
    argv = ["figures", "--skill", ARM, "--demos", str(demos), "--manifold", str(manifold)]
    assert main([*argv, "--report", str(report), "--out", str(out)]) == 1
    assert "not paths of 3 joints" in capsys.readouterr().err
    assert not out.exists() or not list(out.iterdir())


def test_figures_of_a_matching_report_draw_both_figures(arm_files, tmp_path, capsys):
    report = _arm_report(tmp_path / "r.json")
    out = tmp_path / "figs"
    demos, manifold = arm_files
    argv = ["figures", "--skill", ARM, "--demos", str(demos), "--manifold", str(manifold)]
    assert main([*argv, "--report", str(report), "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == [
        "three_link_arm_evaluation.png",
        "three_link_arm_manifold.png",
    ]


def test_arm_figures_refuse_a_keep_out_report_before_any_work(tmp_path, capsys, monkeypatch):
    _no_demos_made(monkeypatch)
    report = _arm_report(tmp_path / "keep_out.json", skill="three_link_arm_keep_out")
    out = tmp_path / "figs"
    assert main(["arm", "figures", "--report", str(report), "--out", str(out)]) == 1
    assert "not an arm evaluation report" in capsys.readouterr().err
    assert not out.exists()


# --- a report and its paths are one set ------------------------------------------------------
def test_a_report_beside_the_paths_of_another_run_is_refused(tmp_path, monkeypatch, capsys):
    """A full disk while the second report's JSON is written leaves the first JSON beside
    the second run's paths: reading the pair refuses it, and so do the figures."""
    json_path = _arm_report(tmp_path / "r.json")
    load_report(json_path)

    def full(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr("drake_manifold.evaluation.protocol.write_json", full)
    with pytest.raises(OSError):
        _arm_report(tmp_path / "r.json", joints=3)
    monkeypatch.undo()
    with pytest.raises(DataFileError, match="are not one set"):
        load_report(json_path)
    _no_demos_made(monkeypatch)
    assert main(["arm", "figures", "--report", str(json_path), "--out", str(tmp_path / "f")]) == 1
    assert "are not one set" in capsys.readouterr().err


def test_a_report_pair_renamed_together_still_reads(tmp_path):
    json_path = _arm_report(tmp_path / "r.json")
    json_path.rename(tmp_path / "s.json")
    (tmp_path / "r.npz").rename(tmp_path / "s.npz")
    report, paths = load_report(tmp_path / "s.json", path_keys=("interp_paths",))
    assert report["skill"] == "three_link_arm" and paths["interp_paths"].shape == (1, 2, 3, 3)


def test_a_report_without_the_link_to_its_paths_is_refused_clearly(tmp_path):
    """A report of the earlier format (no hash of its paths) cannot be shown to be one set."""
    json_path = _arm_report(tmp_path / "r.json")
    old = json.loads(json_path.read_text())
    for key in ("evaluation_report_version", "report_kind", "paths_file"):
        old.pop(key)
    json_path.write_text(json.dumps(old))
    with pytest.raises(DataFileError, match="without the link to its paths file"):
        load_report(json_path)


# --- arm creases --figures-only -----------------------------------------------------------------
def test_creases_figures_only_of_an_empty_summary_is_a_one_line_error(tmp_path, capsys):
    (tmp_path / "creases_summary.json").write_text("{}")
    assert main(["arm", "creases", "--figures-only", "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert "not a crease comparison summary" in err and len(err.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["creases_summary.json"]


def _crease_folder(folder):
    """A folder as ``compare_variants`` writes it (reports, then the summary naming them)."""
    from drake_manifold.io.files import sha256_of, write_json

    numbers = {"interp_rmse_mean": 1e-4, "extrap_rmse_mean": 1e-2, "speedup_median": 9.0}
    files = {}
    for variant in ("joint_limit", "keep_out"):
        path = _arm_report(folder / f"creases_{variant}.json", skill=f"three_link_arm_{variant}")
        files[variant] = {"name": path.name, "sha256": sha256_of(path)}
    summary = {"variants": dict.fromkeys(("none", "joint_limit", "keep_out"), numbers)}
    write_json(folder / "creases_summary.json", {**summary, "reports": files})


def test_creases_figures_only_refuse_a_summary_beside_reports_of_another_run(
    tmp_path, capsys, monkeypatch
):
    """A run killed after rewriting a report, before its summary: the old summary does not
    describe the new report, and nothing is drawn."""
    from drake_manifold.arm.crease_figures import load_crease_results

    _crease_folder(tmp_path)
    summary, paths = load_crease_results(tmp_path)
    assert sorted(paths) == ["joint_limit", "keep_out"]
    _arm_report(tmp_path / "creases_keep_out.json", skill="three_link_arm_keep_out")

    def refuse(*args, **kwargs):
        raise AssertionError("a figure was drawn before the folder was checked")

    monkeypatch.setattr("drake_manifold.arm.crease_figures.draw_comparison_figure", refuse)
    assert main(["arm", "creases", "--figures-only", "--out", str(tmp_path)]) == 1
    assert "are not of one run" in capsys.readouterr().err


def test_demos_refuse_to_overwrite_the_skill_file(tmp_path, capsys):
    """``demos --skill F.py:Class --out DIR`` whose demo file is F.py (through a link) is
    refused before any solve, and F.py is left as it was."""
    from pathlib import Path

    source = (Path(__file__).parent / "user_skill.py").read_text()
    skill = tmp_path / "skill.py"
    skill.write_text(source)
    (tmp_path / "planar_four_link_demos.npz").symlink_to(skill)
    assert main(["demos", "--skill", f"{skill}:PlanarFourLink", "--out", str(tmp_path)]) == 1
    assert "would overwrite --skill" in capsys.readouterr().err
    assert skill.read_text() == source
