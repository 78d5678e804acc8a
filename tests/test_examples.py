"""The scripts in ``examples/`` run as a user runs them: each as its own process from a
fresh working folder, ``--quick``, its outputs in ``--out``; nothing is written beside the
scripts, into the working folder or anywhere in the repository."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


#: No example may change the repository (tests/conftest.py).
pytestmark = pytest.mark.usefixtures("unchanged_work_tree")


def run_example(name: str, tmp_path: Path, *args: str) -> tuple[str, Path]:
    """Run ``examples/<name>.py --quick --out OUT`` from an empty folder; return its stdout
    and ``OUT``, after checking its exit status and the empty folder (the module's fixture
    checks the repository)."""
    cwd, out = tmp_path / "cwd", tmp_path / "out"
    cwd.mkdir()
    env = dict(os.environ, MPLBACKEND="Agg")
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    done = subprocess.run(
        [sys.executable, str(EXAMPLES / f"{name}.py"), "--quick", "--out", str(out), *args],
        cwd=cwd, env=env, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    assert list(cwd.iterdir()) == [], "an example wrote into its working folder"
    return done.stdout, out


def test_every_example_is_tested_and_documented():
    scripts = sorted(p.stem for p in EXAMPLES.glob("*.py"))
    tested = {
        "benchmark_comparison", "campaign_on_dask", "walk_to_goal", "walk_with_pushes",
        "your_own_skill",
    }  # fmt: skip
    assert set(scripts) == tested
    for name in scripts:
        source = (EXAMPLES / f"{name}.py").read_text()
        assert f"python examples/{name}.py" in source, f"{name}: the docstring says how to run it"
        assert "--out" in source and "--quick" in source


def test_your_own_skill(tmp_path):
    stdout, out = run_example("your_own_skill", tmp_path, "--seed", "1")
    assert "converged: True" in stdout
    rmse = float(stdout.split("optimality RMSE against the optimiser: ")[1].split()[0])
    assert rmse < 1e-3
    with np.load(out / "planar_four_link_manifold.npz") as saved:
        assert saved["support_q"].shape[1] == 4


def test_benchmark_comparison(tmp_path):
    stdout, out = run_example("benchmark_comparison", tmp_path)
    result = json.loads((out / "comparison.json").read_text())
    methods = result["methods"]
    assert {"manifold planner", "rbf regression", "joint-space line"} <= set(methods)
    for name in methods:
        assert name in stdout
    assert "x faster" in stdout and "best learnt baseline" in stdout
    assert result["optimiser"]["warm_time_median_s"] > 0


def test_walk_with_pushes(tmp_path):
    stdout, out = run_example("walk_with_pushes", tmp_path)
    summary = json.loads((out / "walk_push.json").read_text())
    assert summary["settings"]["reactive"] is True
    assert [p["force_n"] for p in summary["pushes"]] == [[6.0, 0.0, 0.0]]
    assert summary["steps_completed"] == 2 and not summary["fell"]
    assert (out / "walk_push.html").stat().st_size > 100_000
    assert f"{summary['replan_count']} re-plans" in stdout


def test_walk_to_goal(tmp_path):
    stdout, out = run_example("walk_to_goal", tmp_path)
    summary = json.loads((out / "walk_to_goal.json").read_text())
    assert summary["goal"]["goal_m"] == [0.05, 0.0]
    assert summary["goal"]["error_m"] < 0.01 and not summary["fell"]
    assert stdout.count(" stance: ") == summary["steps_completed"] >= 1


@pytest.mark.slow
def test_campaign_on_dask(tmp_path):
    pytest.importorskip("distributed")
    stdout, out = run_example("campaign_on_dask", tmp_path)
    report = json.loads((out / "report.json").read_text())
    assert report["seeds"] == [0, 1] and report["walks"] == 2
    assert "on 2 Dask workers" in stdout and "Wilson interval" in stdout
    assert sorted(p.name for p in (out / "walks").iterdir()) == [
        "seed_000000.json", "seed_000001.json",
    ]  # fmt: skip
    assert (out / "campaign.png").stat().st_size > 0


def test_the_work_tree_check_sees_a_new_file():
    from conftest import work_tree_status

    before = work_tree_status()
    if before is None:
        pytest.skip("not in a git checkout")
    probe = ROOT / "tests" / "probe_untracked.txt"
    try:
        probe.write_text("written by a test")
        assert work_tree_status() != before
    finally:
        probe.unlink()
