"""Every JSON the project writes is strict JSON : NaN and inf are written
as null, so that strict parsers (JavaScript's JSON.parse) read them; the walk summary's
maximum tilt covers its fall reason's tilt (item 11)."""

import json
import re

import numpy as np
import pytest

import drake_manifold.bench as bench  # the face the command calls
from drake_manifold.cli.main import main
from drake_manifold.errors import InputError
from drake_manifold.evaluation.protocol import load_report, write_report
from drake_manifold.io import files as fileio


def _reject(constant):
    raise ValueError(f"non-strict JSON constant {constant}")


def strict_load(path):
    return json.loads(path.read_text(), parse_constant=_reject)


def test_write_json_writes_null_for_nan_and_inf(tmp_path):
    path = fileio.write_json(
        tmp_path / "r.json",
        {"a": float("nan"), "b": [np.float64("inf"), 1.5], "c": np.array([np.nan, 2.0])},
    )
    data = strict_load(path)
    assert data["a"] is None and data["b"] == [None, 1.5] and data["c"] == [None, 2.0]


def test_what_json_cannot_hold_is_refused_naming_the_entry(tmp_path):
    with pytest.raises(InputError, match=r"payload\['settings'\]\['f'\].*object"):
        fileio.write_json(tmp_path / "r.json", {"settings": {"f": object()}})
    assert not (tmp_path / "r.json").exists()


def test_npz_metadata_is_strict(tmp_path):
    path = fileio.save_npz(tmp_path / "m.npz", "k", 1, {"a": np.zeros(2)}, {"x": float("nan")})
    with np.load(path) as data:
        meta = json.loads(str(data["__metadata_json__"]), parse_constant=_reject)
    assert meta["x"] is None


def test_a_report_with_nan_round_trips_strictly(tmp_path):
    report = {"rmse": float("nan"), "settings": {"cold": None}, "rows": [{"t": np.nan}]}
    json_path, _ = write_report(report, {"paths": np.zeros((1, 2))}, tmp_path / "r.json")
    assert strict_load(json_path)["rmse"] is None
    assert load_report(json_path)[0]["rows"] == [{"t": None}]


def test_bench_json_is_strict(tmp_path, monkeypatch, capsys):
    result = {"rows": [], "passed": True, "ratio": float("nan"), "settings": {}}
    monkeypatch.setattr(bench, "run_benchmarks", lambda *a, **k: result)
    monkeypatch.setattr(bench, "format_table", lambda r: "table")
    assert main(["bench", "--json", str(tmp_path / "b.json")]) == 0
    assert strict_load(tmp_path / "b.json")["ratio"] is None


def test_demo_summary_and_manifest_are_strict(tmp_path, capsys):
    argv = ["humanoid", "demos", "--steps", "1", "--via", "3", "--out", str(tmp_path)]
    assert main([*argv, "--no-progress"]) == 0
    json.loads(capsys.readouterr().out, parse_constant=_reject)
    for name in ("summary.json", "demos_manifest.json"):
        strict_load(tmp_path / name)


def test_a_falling_walk_writes_strict_json_and_a_consistent_max_tilt(tmp_path, monkeypatch):
    from drake_manifold.humanoid.sim import walk
    from drake_manifold.humanoid.sim.scenario import WalkScenario

    monkeypatch.setattr(walk, "FALL_TILT_DEG", 0.5)  # "falls" at once: a short simulation
    scenario = WalkScenario(steps=1, seed=0, json_path=tmp_path / "w.json")
    summary = walk.run_walk(scenario, progress=False)
    loaded = strict_load(tmp_path / "w.json")
    assert loaded["fell"] and "torso tilt" in loaded["fall_reason"]
    reason_tilt = float(re.search(r"torso tilt ([\d.]+) deg", summary["fall_reason"]).group(1))
    assert summary["max_torso_tilt_deg"] >= reason_tilt - 0.05
