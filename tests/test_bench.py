"""Planner-versus-optimiser regression suite: quick by default, full with -m benchmark."""

import json

import pytest

import drake_manifold.bench as bench_face  # the face the command calls
from drake_manifold.bench import BenchRow, format_table, run_benchmarks, save_run
from drake_manifold.cli.main import build_parser, main


def _assert_rows_pass(result):
    for row in result["rows"]:
        for name, check in row["checks"].items():
            assert check["passed"], f"{row['name']}: {name} = {check['value']:.3g}, bar {check}"
    assert result["passed"]


#: The rows that put a planner beside the regression and the warm optimiser.
PLANNER_ROWS = (
    "arm chart geodesic (30 via)",
    "arm LSML geodesic (30 via)",
    "KHR-1HV swing phase",
    "KHR-1HV weight shift phase",
    "KHR-1HV whole step",
    "KHR-1HV swing phase, geodesic mode",
    "KHR-1HV reactive swing re-plan",
)


@pytest.fixture(scope="module")
def quick_run():
    """``run_benchmarks(quick=True)`` once, and the rows each benchmark returned, by name
    (the command's test prints the arm's again rather than measuring them twice)."""
    from drake_manifold.bench import suite

    returned = {}

    def keeping(name, benchmark):
        def run(**kwargs):
            returned[name] = benchmark(**kwargs)
            return returned[name]

        return run

    with pytest.MonkeyPatch.context() as patch:
        for name, benchmark in list(suite.BENCHMARKS.items()):
            patch.setitem(suite.BENCHMARKS, name, keeping(name, benchmark))
        result = run_benchmarks(quick=True)
    return result, returned


def test_quick_benchmarks_meet_loose_bounds(quick_run):
    result, _ = quick_run
    _assert_rows_pass(result)
    table = format_table(result)
    assert "ratio" in table and "calibration ratio" in table  # the machine's load beside
    assert result["machine"]["load"]["calibration_ratio"] >= 1.0
    rows = {row["name"]: row for row in result["rows"]}
    for name in PLANNER_ROWS:
        row = rows[name]
        # One run, the same queries: every planner row has both references and both ratios.
        assert row["regression_median_s"] > 0 and row["optimiser_median_s"] > 0, name
        assert row["ratio"] > 1.0, name  # loose: the planner beats the optimiser
        assert 0.0 < row["regression_ratio"] < 1e4, name
    step = rows["KHR-1HV whole step"]
    phases = [rows["KHR-1HV swing phase"], rows["KHR-1HV weight shift phase"]]
    # The whole step's regression is both phases' (medians: loosely their sum).
    assert step["regression_median_s"] >= 0.5 * max(p["regression_median_s"] for p in phases)
    campaign = next(row for row in result["rows"] if row["name"].startswith("walk campaign"))
    assert "walks/hour" in campaign["notes"] and campaign["planner_median_s"] > 0
    for header in ("planner", "regression", "optimiser", "/regr", "speed-up"):
        assert header in table.splitlines()[0]


def test_bench_cli_writes_json(tmp_path, capsys, monkeypatch, quick_run):
    from drake_manifold.bench import suite

    arm_rows = quick_run[1]["arm"]
    seen = []
    monkeypatch.setitem(suite.BENCHMARKS, "arm", lambda **kwargs: seen.append(kwargs) or arm_rows)
    out = tmp_path / "bench.json"
    assert main(["bench", "arm", "--quick", "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "arm chart geodesic" in printed and "arm LSML geodesic" in printed
    assert "load average" in printed  # the machine's load beside the table
    assert seen == [{"quick": True, "progress": True}]  # the arm's quick run, measured above
    stored = json.loads(out.read_text())
    assert stored["quick"] is True
    assert all(row["regression_ratio"] > 0 for row in stored["rows"])


def _row(name: str, regression_ratio: float | None, ratio: float = 20.0) -> dict:
    row = BenchRow(name, 0.001, 0.02, ratio, 1e-6, "rad", regression_median_s=0.0002,
                   regression_ratio=regression_ratio)  # fmt: skip
    return {**row.__dict__, "passed": True}


def _suite(*rows) -> dict:
    return {"rows": list(rows), "passed": True, "quick": True, "seed": None}


def test_compare_fails_naming_the_row_whose_time_over_the_regression_grew(
    tmp_path, capsys, monkeypatch
):
    """The user compares with a stored run: the speed-up against the optimiser held, but
    the planner now takes twice its stored multiple of the regression's time: exit 1
    naming that row (absolute times are not compared, ratios measured in one run are)."""
    name = "arm chart geodesic (30 via)"
    stored = save_run(tmp_path / "run.json", _suite(_row(name, 4.0), _row("other", 4.0)))
    now = _suite(_row(name, 8.0), _row("other", 4.4))
    monkeypatch.setattr(bench_face, "run_benchmarks", lambda *a, **k: now, raising=True)
    assert main(["bench", "arm", "--quick", "--compare", str(stored)]) == 1
    out = capsys.readouterr().out
    assert f"REGRESSED {name} / time over regression: 8" in out
    assert "REGRESSED other" not in out  # within the tolerance
    assert (
        main(["bench", "arm", "--quick", "--compare", str(stored), "--ratio-tolerance", "1.5"]) == 0
    )


def test_compare_reads_stored_runs_without_the_regression_ratio(tmp_path, capsys, monkeypatch):
    """A run stored before the regression column (rows without it) still compares."""
    old = _row("arm chart geodesic (30 via)", None)
    del old["regression_ratio"], old["regression_median_s"]
    stored = save_run(tmp_path / "run.json", _suite(old))
    now = _suite(_row("arm chart geodesic (30 via)", 50.0))
    monkeypatch.setattr(bench_face, "run_benchmarks", lambda *a, **k: now, raising=True)
    assert main(["bench", "arm", "--quick", "--compare", str(stored)]) == 0
    assert "no regression" in capsys.readouterr().out


def test_the_table_shows_a_dash_where_a_row_has_no_reference():
    row = {**_row("walk campaign, 1 worker", None), "optimiser_median_s": float("nan")}
    row["ratio"] = float("nan")
    line = format_table({"rows": [row]}).splitlines()[2]
    assert "nan" not in line and line.split()[4:9] == ["1.00ms", "0.20ms", "-", "-", "-"]


def test_bench_workers_option_is_checked():
    assert build_parser().parse_args(["bench", "walks", "--workers", "2"]).workers == 2
    with pytest.raises(SystemExit):
        build_parser().parse_args(["bench", "walks", "--workers", "0"])


@pytest.mark.benchmark
def test_full_benchmarks_meet_the_bars():
    _assert_rows_pass(run_benchmarks(quick=False))
