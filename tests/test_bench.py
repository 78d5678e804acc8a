"""Planner-versus-optimiser regression suite: quick by default, full with -m benchmark."""

import json

import pytest

from drake_manifold.bench.suite import format_table, run_benchmarks
from drake_manifold.cli.main import main


def _assert_rows_pass(result):
    for row in result["rows"]:
        for name, check in row["checks"].items():
            assert check["passed"], f"{row['name']}: {name} = {check['value']:.3g}, bar {check}"
    assert result["passed"]


def test_quick_benchmarks_meet_loose_bounds():
    result = run_benchmarks(quick=True)
    _assert_rows_pass(result)
    table = format_table(result)
    assert "ratio" in table and "calibration ratio" in table  # the machine's load beside
    assert result["machine"]["load"]["calibration_ratio"] >= 1.0


def test_bench_cli_writes_json(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["bench", "arm", "--quick", "--json", str(out)]) == 0
    assert "arm geodesic" in capsys.readouterr().out
    assert json.loads(out.read_text())["quick"] is True


@pytest.mark.benchmark
def test_full_benchmarks_meet_the_bars():
    _assert_rows_pass(run_benchmarks(quick=False))
