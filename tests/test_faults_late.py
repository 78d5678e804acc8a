"""Hostile input to the skill, evaluate, figures, learn, demos and bench commands: outputs
that would replace another file, counts too large to run, bad tolerances, repeated
benchmark names, a write that fails, and figures drawn from files that do not belong
together. Each is refused (or reported) in one line before the work starts."""

import textwrap

import numpy as np
import pytest
from fault_skills import tiny_skill_source

from drake_manifold import DemoSet
from drake_manifold.cli.main import main
from drake_manifold.io import save_npz, write_json

TINY_SKILL = tiny_skill_source("0.5 * (x[0] + x[1]) ** 2")
LEARN = ["--n-rbf", "6", "--reg", "1e-3", "--rbf-scale", "4", "--restarts", "1", "--no-chart"]


@pytest.fixture
def tiny(tmp_path):
    path = tmp_path / "tiny_skill.py"
    path.write_text(textwrap.dedent(TINY_SKILL))
    return f"{path}:Tiny"


def demos_of(tiny, tmp_path, grid, capsys):
    out = tmp_path / f"grid{grid}"
    assert (
        main(["demos", "--skill", tiny, "--grid", str(grid), "--out", str(out), "--no-progress"])
        == 0
    )
    capsys.readouterr()
    return out / "tiny_demos.npz"


def manifold_of(tiny, demos, tmp_path, capsys, name):
    out = tmp_path / name
    command = ["learn", "--skill", tiny, "--demos", str(demos), "--out", str(out), *LEARN]
    assert main([*command, "--n-via", "5", "--no-progress"]) == 0, capsys.readouterr().err
    capsys.readouterr()
    return out / "tiny_manifold.npz"


def refused(capsys, command, *words):
    """``command`` exits 1 (or 2, a usage error) with one line naming ``words``."""
    try:
        status = main(command)
    except SystemExit as exc:
        status = exc.code
    err = capsys.readouterr().err
    assert status in (1, 2), err
    assert "Traceback" not in err
    for word in words:
        assert word in err, err
    return err


def test_evaluate_json_beside_a_demo_set_of_the_same_name_is_refused(tiny, tmp_path, capsys):
    """`evaluate --json X.json` where X.npz is a demo set: refused naming --json; X.npz kept."""
    demos = demos_of(tiny, tmp_path, 3, capsys)
    manifold = manifold_of(tiny, demos, tmp_path, capsys, "m")
    report = demos.with_suffix(".json")
    before = demos.read_bytes()
    command = ["evaluate", "--skill", tiny, "--manifold", str(manifold), "--json", str(report)]
    refused(capsys, [*command, "--trials", "1", "--trajectories", "1"], "--json", str(demos))
    assert demos.read_bytes() == before
    assert len(DemoSet.load(demos)) == 9


@pytest.mark.parametrize("grid", ["100000", "99999999999999999999"])
def test_demos_with_a_huge_grid_is_refused_before_work(tiny, tmp_path, capsys, grid):
    """`demos --grid 100000` (or 10**20) is refused with the size limit, no traceback."""
    out = str(tmp_path / "o")
    refused(capsys, ["demos", "--skill", tiny, "--grid", grid, "--out", out], "--grid", "limit")


def test_the_task_grid_refuses_a_count_numpy_cannot_hold():
    """``TaskRegion.grid(10**20)`` is an InputError, not an OverflowError."""
    from drake_manifold import InputError, TaskRegion

    with pytest.raises(InputError, match="limit"):
        TaskRegion(np.zeros(2), np.ones(2)).grid(10**20)
    with pytest.raises(InputError, match="limit"):
        TaskRegion(np.zeros(2), np.ones(2)).grid(100000)


def test_arm_demos_with_a_huge_grid_is_refused(tmp_path, capsys):
    """`arm demos --grid 99999999999999999999` is refused with the limit, before any solve."""
    command = ["arm", "demos", "--grid", "99999999999999999999", "--out", str(tmp_path)]
    refused(capsys, command, "--grid", "limit")


@pytest.mark.parametrize("option", ["--trials", "--trajectories", "--n-via"])
def test_evaluate_with_a_huge_count_is_refused(tiny, tmp_path, capsys, option):
    """`evaluate --trials 1000000000` (and the others): refused with the size limit."""
    manifold = tmp_path / "missing_manifold.npz"
    command = ["evaluate", "--skill", tiny, "--manifold", str(manifold), option, "1000000000"]
    refused(capsys, [*command, "--json", str(tmp_path / "r.json")], "limit")


@pytest.mark.parametrize("option", ["--steps", "--via"])
def test_humanoid_demos_with_a_huge_count_is_refused(tmp_path, capsys, option):
    """`humanoid demos --steps 1000000000` (or --via): refused at once with the limit."""
    refused(capsys, ["humanoid", "demos", option, "1000000000", "--out", str(tmp_path)], "limit")


@pytest.mark.parametrize(
    ("option", "value", "word"),
    [("--restarts", "100000000", "1000"), ("--n-via", "1000000000", "limit")],
)
def test_learn_with_a_huge_count_is_refused(tiny, tmp_path, capsys, option, value, word):
    """`learn --restarts 100000000` says the bound and why; `--n-via 1000000000` the limit."""
    demos = demos_of(tiny, tmp_path, 3, capsys)
    command = ["learn", "--skill", tiny, "--demos", str(demos), "--out", str(tmp_path / "m")]
    refused(capsys, [*command, option, value], word)
    assert not (tmp_path / "m" / "tiny_manifold.npz").exists()


def test_learn_demos_given_a_folder_says_it_is_a_folder(tiny, tmp_path, capsys):
    """`learn --demos .` says the path is a folder, not that there is no such file."""
    command = ["learn", "--skill", tiny, "--demos", str(tmp_path), "--out", str(tmp_path / "m")]
    err = refused(capsys, command, "folder")
    assert "no such file" not in err


@pytest.mark.parametrize("value", ["nan", "inf", "-5"])
@pytest.mark.parametrize("compare", [False, True])
def test_bench_refuses_a_bad_tolerance_when_parsing(tmp_path, capsys, value, compare, monkeypatch):
    """`bench arm --quick --ratio-tolerance nan` (with or without --compare): a usage error,
    before any benchmark runs."""
    import drake_manifold.bench as bench

    monkeypatch.setattr(bench, "run_benchmarks", lambda *a, **k: pytest.fail("benchmark ran"))
    extra = ["--compare", str(tmp_path / "stored.json")] if compare else []
    for flag in ("--ratio-tolerance", "--rmse-tolerance"):
        with pytest.raises(SystemExit) as usage:
            main(["bench", "arm", "--quick", flag, value, *extra])
        assert usage.value.code == 2
        assert flag in capsys.readouterr().err


def test_bench_runs_a_benchmark_named_twice_once(capsys, monkeypatch):
    """`bench arm arm --quick` runs the arm benchmark once."""
    import drake_manifold.bench as bench

    calls = []

    def fake(names, **kwargs):
        calls.append(list(names))
        raise SystemExit(0)

    monkeypatch.setattr(bench, "run_benchmarks", fake)
    with pytest.raises(SystemExit):
        main(["bench", "arm", "arm", "--quick", "--no-progress"])
    assert calls == [["arm"]]


def test_figures_refuses_demos_the_manifold_was_not_learnt_from(tiny, tmp_path, capsys):
    """`figures --demos <grid 4> --manifold <learnt from grid 3>` is refused naming both,
    and the same demos draw."""
    demos3 = demos_of(tiny, tmp_path, 3, capsys)
    demos4 = demos_of(tiny, tmp_path, 4, capsys)
    manifold = manifold_of(tiny, demos3, tmp_path, capsys, "m3")
    out = tmp_path / "fig"
    command = ["figures", "--skill", tiny, "--manifold", str(manifold), "--out", str(out)]
    refused(capsys, [*command, "--demos", str(demos4)], "--demos", "--manifold")
    assert not out.exists() or not list(out.iterdir())
    assert main([*command, "--demos", str(demos3)]) == 0


def test_figures_refuses_a_report_of_another_manifold(tiny, tmp_path, capsys):
    """`figures --report <evaluated on manifold A> --manifold B` is refused."""
    demos = demos_of(tiny, tmp_path, 3, capsys)
    first = manifold_of(tiny, demos, tmp_path, capsys, "a")
    second = manifold_of(tiny, demos, tmp_path, capsys, "b")
    report = tmp_path / "report.json"
    evaluate = ["evaluate", "--skill", tiny, "--manifold", str(first), "--json", str(report)]
    assert (
        main([*evaluate, "--trials", "1", "--trajectories", "2", "--n-via", "5", "--no-progress"])
        == 0
    )
    capsys.readouterr()
    command = ["figures", "--skill", tiny, "--demos", str(demos), "--report", str(report)]
    command += ["--out", str(tmp_path / "fig")]
    refused(capsys, [*command, "--manifold", str(second)], "--report", "--manifold")
    assert main([*command, "--manifold", str(first)]) == 0


def test_a_write_that_fails_names_the_file_and_what_was_kept(tmp_path, monkeypatch):
    """A full disk or a file-size limit while writing names the file and says the
    previous file is unchanged (or that none was written)."""
    import errno
    import os

    import drake_manifold.io.files as files

    target = tmp_path / "demo.npz"
    save_npz(target, "demo_set", 1, {"a": np.zeros(3)})
    before = target.read_bytes()

    def full(fd):
        raise OSError(errno.EFBIG, os.strerror(errno.EFBIG))

    monkeypatch.setattr(files.os, "fsync", full)
    with pytest.raises(OSError, match="cannot write .*demo.npz.*unchanged") as caught:
        save_npz(target, "demo_set", 1, {"a": np.ones(3)})
    assert caught.value.errno == errno.EFBIG
    assert target.read_bytes() == before
    with pytest.raises(OSError, match="new.json.*no file was written"):
        write_json(tmp_path / "new.json", {"a": 1})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demo.npz"]
