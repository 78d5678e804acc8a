"""tools/results.py: the tables of docs/results.md checked and rewritten from a run's JSON."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("results_tool", ROOT / "tools" / "results.py")
results_tool = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(results_tool)

LOAD = {
    "cpus": 2,
    "load_average": [0.5, 0.6, 0.7],
    "calibration_wall_s": 0.03,
    "calibration_cpu_s": 0.03,
    "calibration_ratio": 1.0,
    "repeats": 40,
    "run_wall_s": None,
    "run_cpu_s": None,
    "run_ratio": None,
}


def _run(planner_s: float) -> dict:
    row = {
        "name": "arm geodesic (pose→pose)",
        "planner_median_s": planner_s,
        "optimiser_median_s": 0.01075,
        "ratio": 0.01075 / planner_s,
        "rmse": 1.35e-5,
        "rmse_unit": "rad",
        "checks": {},
        "notes": "",
        "passed": True,
    }
    return {"rows": [row], "passed": True, "quick": False, "seed": None, "machine": {"load": LOAD}}


@pytest.fixture
def doc(tmp_path):
    text = (
        "# Results\n\n<!-- results:bench -->\n```\nold table\n```\n<!-- /results:bench -->\nEnd.\n"
    )
    path = tmp_path / "results.md"
    path.write_text(text, encoding="utf-8")
    run = tmp_path / "bench.json"
    run.write_text(json.dumps(_run(0.00089)), encoding="utf-8")
    return path, run


def test_check_finds_a_stale_table_and_write_replaces_it(doc, capsys):
    path, run = doc
    args = ["--results", str(path)]
    assert results_tool.main(["--check", f"bench={run}", *args]) == 1
    out = capsys.readouterr().out
    assert "calibration ratio 1.00" in out and "differs: bench: line 1: 'old table'" in out
    assert results_tool.main(["--write", f"bench={run}", *args]) == 0
    text = path.read_text(encoding="utf-8")
    assert "old table" not in text and "0.89ms" in text and "calibration ratio 1.00" in text
    assert text.startswith("# Results\n") and text.endswith("<!-- /results:bench -->\nEnd.\n")
    assert results_tool.main(["--check", f"bench={run}", *args]) == 0
    run.write_text(json.dumps(_run(0.00120)), encoding="utf-8")
    assert results_tool.main(["--check", f"bench={run}", *args]) == 1
    assert "1.20ms" in capsys.readouterr().out


def test_bad_arguments_and_missing_markers_are_refused(doc, tmp_path):
    path, run = doc
    with pytest.raises(SystemExit, match="NAME=FILE"):
        results_tool.main(["--check", f"nope={run}", "--results", str(path)])
    bare = tmp_path / "bare.md"
    bare.write_text("no markers\n", encoding="utf-8")
    with pytest.raises(SystemExit, match="results:bench markers"):
        results_tool.main(["--check", f"bench={run}", "--results", str(bare)])


def test_the_results_document_has_the_marked_tables():
    text = results_tool.RESULTS.read_text(encoding="utf-8")
    for name in results_tool.TABLES:
        assert results_tool.section(text, name).group(2).strip()


def test_a_file_without_machine_load_says_so():
    assert "not recorded" in results_tool.machine_line({"rows": []})
    assert "calibration ratio 1.00" in results_tool.machine_line({"machine": {"load": LOAD}})
