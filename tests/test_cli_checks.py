"""The command line refuses bad input before any work, with a clean message naming it."""

import errno
import time

import numpy as np
import pytest

from drake_manifold.cli.main import main
from drake_manifold.evaluation.protocol import write_report
from drake_manifold.utils import validation as checks


def _no_work(*args, **kwargs):
    raise AssertionError("the command started work despite a bad output")


@pytest.fixture
def no_walk(monkeypatch):
    from drake_manifold.humanoid.sim import walk

    monkeypatch.setattr(walk, "run_walk", _no_work)
    monkeypatch.setattr(walk, "run_default_walk", _no_work)


def test_walk_refuses_a_bad_html_before_simulating(tmp_path, no_walk, capsys):
    ok = tmp_path / "ok.json"
    assert main(["walk", "--html", "/proc/x.html", "--json", str(ok)]) == 1
    assert "/proc/x.html" in capsys.readouterr().err
    assert not ok.exists()


@pytest.mark.parametrize(
    "argv, message",
    [
        (["walk", "--json", "{dir}"], "is a directory"),
        (["view", "--html", "{dir}"], "is a directory"),
        (["bench", "--json", "{dir}"], "is a directory"),
        (["arm", "evaluate", "--json", "{dir}"], "is a directory"),
        (["humanoid", "evaluate", "--json", "{dir}"], "is a directory"),
        (["humanoid", "demos", "--out", "/proc/demos"], "not writable"),
        (["humanoid", "learn", "--out", "/proc/models"], "not writable"),
        (["humanoid", "figures", "--out", "{file}/figures"], "is a file"),
        (["arm", "demos", "--out", "{file}"], "is not a folder"),
        (["arm", "learn", "--out", "/proc/arm"], "not writable"),
        (["arm", "figures", "--out", "/proc/figs"], "not writable"),
        (["arm", "run", "--out", "/proc/run"], "not writable"),
    ],
)
def test_every_command_checks_its_outputs_first(argv, message, tmp_path, monkeypatch, capsys):
    # The faces the commands call.
    import drake_manifold.arm as arm
    import drake_manifold.humanoid.experiment as humanoid
    from drake_manifold.humanoid.sim import walk

    for module, name in [
        (arm, "generate_demos"),
        (arm, "evaluate"),
        (humanoid, "run"),
        (humanoid, "regenerate_default_models"),
        (walk, "run_walk"),
        (walk, "run_default_walk"),
    ]:
        monkeypatch.setattr(module, name, _no_work)
    file = tmp_path / "a_file"
    file.write_text("x")
    argv = [a.format(dir=tmp_path, file=file) for a in argv]
    start = time.monotonic()
    assert main([*argv, "--no-progress"] if argv[0] not in ("view", "bench") else argv) == 1
    assert message in capsys.readouterr().err
    assert time.monotonic() - start < 10.0


def test_a_read_only_location_is_refused(tmp_path, monkeypatch):
    # Root ignores permission bits, so the read-only file system is simulated.
    def read_only(*args, **kwargs):
        raise OSError(errno.EROFS, "Read-only file system")

    monkeypatch.setattr(checks.tempfile, "mkstemp", read_only)
    with pytest.raises(checks.InputError, match="not writable.*Read-only file system"):
        checks.check_output_file(tmp_path / "report.json", "--json")


def test_a_missing_parent_is_fine_and_nothing_is_created(tmp_path):
    target = tmp_path / "a" / "b" / "report.json"
    assert checks.check_output_file(target) == target
    assert not (tmp_path / "a").exists() and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "argv",
    [["walk"], ["humanoid", "demos"], ["arm", "evaluate"], ["bench"], ["arm", "demos"]],
)
def test_negative_seeds_are_usage_errors(argv, capsys):
    with pytest.raises(SystemExit) as done:
        main([*argv, "--seed", "-1"])
    assert done.value.code == 2
    assert "--seed: must be an integer >= 0, got -1" in capsys.readouterr().err


@pytest.mark.parametrize("workers", ["0", "-1"])
@pytest.mark.parametrize("argv", [["humanoid", "demos"], ["humanoid", "learn"], ["arm", "demos"]])
def test_zero_or_negative_workers_are_usage_errors(argv, workers, capsys):
    with pytest.raises(SystemExit) as done:
        main([*argv, "--workers", workers])
    assert done.value.code == 2
    assert "--workers: must be an integer >= 1" in capsys.readouterr().err


@pytest.mark.parametrize(
    "group, title", [("humanoid", "humanoid commands"), ("arm", "arm commands")]
)
def test_a_bare_command_group_prints_its_own_help(group, title, capsys):
    assert main([group]) == 2
    out = capsys.readouterr().out
    assert f"usage: drake-manifold {group}" in out and title in out


def test_a_bad_dask_address_is_a_clean_error(tmp_path, capsys):
    argv = ["humanoid", "demos", "--out", str(tmp_path), "--dask-scheduler", "not a url"]
    assert main(argv) == 1
    assert "'not a url' is not of the form tcp://host:port" in capsys.readouterr().err


def test_a_huge_evaluation_fails_fast_with_its_size(tmp_path, capsys):
    argv = ["arm", "evaluate", "--trials", "1000000000", "--json", str(tmp_path / "r.json")]
    start = time.monotonic()
    assert main(argv) == 1
    assert "GiB" in capsys.readouterr().err and time.monotonic() - start < 10.0


def test_small_arm_grids_run_and_n_train_is_checked_against_the_file(tmp_path, capsys):
    assert main(["arm", "demos", "--grid", "3", "--out", str(tmp_path), "--no-progress"]) == 0
    demos = tmp_path / "arm_demos.npz"
    capsys.readouterr()
    argv = ["arm", "learn", "--demos", str(demos), "--n-train", "1000", "--out", str(tmp_path)]
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert f"exceeds the 9 poses in {demos}" in err and "30 x 30" not in err


def _fake_report(tmp_path, name, report, paths):
    return write_report(report, paths, tmp_path / f"{name}.json")[0]


def test_figures_refuse_a_report_of_the_other_skill_before_drawing(tmp_path, capsys):
    arm = _fake_report(
        tmp_path,
        "arm",
        {"interp_rmse_mean": 1e-4, "extrap_rmse_mean": 1e-2},
        {"interp_paths": np.zeros((1, 1, 3, 3)), "extrap_paths": np.zeros((1, 1, 3, 3))},
    )
    humanoid = _fake_report(
        tmp_path,
        "hum",
        {"swing_rmse_deg_mean": 0.1, "weight_shift_rmse_deg_mean": 0.05},
        {"swing_tasks": np.zeros((1, 3, 3)), "stance_right": np.zeros(1, dtype=bool)},
    )
    out = tmp_path / "figs"
    assert main(["humanoid", "figures", "--report", str(arm), "--out", str(out)]) == 1
    assert "not an humanoid evaluation report" in capsys.readouterr().err
    argv = ["arm", "figures", "--report", str(humanoid), "--out", str(out), "--no-progress"]
    assert main(argv) == 1
    assert "not an arm evaluation report" in capsys.readouterr().err
    assert not out.exists() or not list(out.iterdir())


def test_a_json_file_given_as_npz_says_so(tmp_path, capsys):
    fake = tmp_path / "swing.npz"
    fake.write_text('{"not": "an npz"}')
    assert main(["arm", "learn", "--demos", str(fake), "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert "looks like JSON" in err and "allow_pickle" not in err


def test_the_api_refuses_negative_seeds_and_huge_humanoid_evaluations():
    from drake_manifold.errors import InputError
    from drake_manifold.humanoid.experiment.protocol import HumanoidSettings, evaluate
    from drake_manifold.humanoid.sim.scenario import WalkScenario
    from drake_manifold.humanoid.sim.walk import run_walk
    from drake_manifold.humanoid.skills.stepping import generate_step_demos

    with pytest.raises(InputError, match="seed must be an integer >= 0"):
        generate_step_demos(n_steps=1, seed=-1)

    class Planner:
        n_via = 30

    with pytest.raises(InputError, match="seed must be an integer >= 0"):
        run_walk(WalkScenario(steps=1, seed=-1), planner=Planner())
    with pytest.raises(InputError, match="GiB"):
        evaluate(Planner(), HumanoidSettings(), trials=10**9)


def test_check_distinct_files_refuses_collisions(tmp_path):
    """Two outputs that are one file (also through a symlink) or an output that is an input
    are refused naming both; distinct files, also beside an input, pass."""
    from drake_manifold.errors import InputError
    from drake_manifold.utils import check_distinct_files

    models = tmp_path / "models"
    models.mkdir()
    (models / "m.npz").write_bytes(b"x")
    check_distinct_files({"--json": tmp_path / "r.json", "--html": tmp_path / "r.html"})
    with pytest.raises(InputError, match="--html and --json are the same file"):
        check_distinct_files({"--json": tmp_path / "r.json", "--html": tmp_path / "./r.json"})
    with pytest.raises(InputError, match="would overwrite --manifold"):
        check_distinct_files({"--json": models / "m.npz"}, {"--manifold": models / "m.npz"})
    check_distinct_files({"--json": models / "new.json"}, {"--models' manifold": models / "m.npz"})
    (tmp_path / "link.npz").symlink_to(models / "m.npz")
    with pytest.raises(InputError, match="would overwrite"):
        check_distinct_files({"--json": tmp_path / "link.npz"}, {"--manifold": models / "m.npz"})


def test_walk_to_a_goal_and_heading_passes_the_heading_in_degrees(monkeypatch, capsys):
    """``walk --to 0.3,0.1,30``: the walk's scenario ends at (0.3, 0.1) facing 30 degrees;
    ``--to 0.3,0.1`` keeps the start's heading; a heading that is no number is refused."""
    from drake_manifold.humanoid.sim import walk

    seen = []

    def capture(scenario, **kwargs):
        seen.append(scenario)
        return {"fell": False, "error": None, "files": {}}

    monkeypatch.setattr(walk, "run_walk", capture)
    monkeypatch.setattr("drake_manifold.cli.walk.walk_line", lambda summary: "")
    assert main(["walk", "--to", "0.3,0.1,30", "--no-progress"]) == 0
    assert seen[-1].goal == [0.3, 0.1] and seen[-1].goal_heading_deg == 30.0
    assert seen[-1].goal_pose()[2] == pytest.approx(np.radians(30.0))
    assert main(["walk", "--to", "0.3,0.1", "--no-progress"]) == 0
    assert seen[-1].goal_heading_deg is None
    capsys.readouterr()
    assert main(["walk", "--to", "0.3,0.1,east", "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "--to expects X,Y" in err and "HEADING_DEG" in err and len(seen) == 2
