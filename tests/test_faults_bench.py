"""``drake-manifold bench``: every option checked before the benchmark runs.

A stored run with missing figures, a ``--save`` path that cannot be written, a stored run
of other settings (seed, ``--quick``), a tolerance that is not a number >= 0, and outputs
that would overwrite each other or the stored run are refused at once (exit 1, one line
naming the option or the row), before minutes of benchmarking are spent.
"""

from __future__ import annotations

import json

import pytest

import drake_manifold.bench as bench_face  # the face the command calls
from drake_manifold.bench.runs import save_run
from drake_manifold.cli.main import main


def _row(name="arm chart geodesic", **extra) -> dict:
    row = {
        "name": name,
        "planner_median_s": 0.001,
        "optimiser_median_s": 0.01,
        "ratio": 10.0,
        "rmse": 1e-5,
        "rmse_unit": "rad",
        "checks": {},
        "notes": "",
        "passed": True,
    }
    return {**row, **extra}


def _suite_run(quick=True, seed=None) -> dict:
    return {"rows": [_row()], "passed": True, "quick": quick, "seed": seed}


@pytest.fixture
def no_work(monkeypatch):
    """The benchmarks themselves: calling one fails the test (the checks come first)."""

    def refuse(*args, **kwargs):
        raise AssertionError("the benchmark ran before its options were checked")

    for name in ("run_benchmarks", "run_baseline_benchmarks", "run_skill_baselines"):
        monkeypatch.setattr(bench_face, name, refuse, raising=True)


def _stored(tmp_path, run: dict, name="stored.json"):
    return save_run(tmp_path / name, run, {"quick": run.get("quick")})


def test_compare_with_a_stored_run_missing_a_rows_rmse_fails_before_the_work(
    tmp_path, capsys, no_work
):
    """The user compares with a stored run whose row has no ``rmse``: exit 1 naming the
    row and the missing key, before the benchmark runs (not a KeyError after it)."""
    run = _suite_run()
    del run["rows"][0]["rmse"]
    stored = _stored(tmp_path, run)
    assert main(["bench", "arm", "--quick", "--compare", str(stored)]) == 1
    err = capsys.readouterr().err
    assert "arm chart geodesic" in err and "'rmse'" in err and str(stored) in err


@pytest.mark.parametrize("key", ["ratio", "name"])
def test_compare_with_a_stored_row_missing_another_key_fails_before_the_work(
    tmp_path, capsys, no_work, key
):
    run = _suite_run()
    del run["rows"][0][key]
    stored = _stored(tmp_path, run)
    assert main(["bench", "arm", "--quick", "--compare", str(stored)]) == 1
    assert repr(key) in capsys.readouterr().err


def test_compare_with_a_stored_row_whose_rmse_is_text_fails_before_the_work(
    tmp_path, capsys, no_work
):
    run = _suite_run()
    run["rows"][0]["rmse"] = "small"
    stored = _stored(tmp_path, run)
    assert main(["bench", "arm", "--quick", "--compare", str(stored)]) == 1
    assert "'rmse'" in capsys.readouterr().err


def test_compare_with_a_stored_baselines_table_missing_its_ratio_fails_before_the_work(
    tmp_path, capsys, no_work
):
    entry = {"interp_rmse_mean": 1e-5, "extrap_rmse_mean": 1e-3}  # no time ratio
    run = {
        "baselines": {"arm seed 0": {"methods": {"manifold planner": entry}}},
        "passed": True,
        "quick": True,
        "seeds": [0],
    }
    stored = _stored(tmp_path, run)
    assert main(["bench", "--baselines", "--quick", "--compare", str(stored)]) == 1
    err = capsys.readouterr().err
    assert "arm seed 0" in err and "time_ratio_to_regression" in err


def test_save_into_a_folder_that_is_a_file_fails_before_the_work(tmp_path, capsys, no_work):
    """``--save`` under a file: exit 1 naming ``--save`` at once, not a temporary file
    after eight minutes of ``--baselines``."""
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    target = blocker / "run.json"
    assert main(["bench", "--baselines", "--quick", "--save", str(target)]) == 1
    err = capsys.readouterr().err
    assert "--save" in err and ".tmp" not in err


def test_save_onto_a_directory_fails_before_the_work(tmp_path, capsys, no_work):
    assert main(["bench", "arm", "--quick", "--save", str(tmp_path)]) == 1
    assert "--save" in capsys.readouterr().err


@pytest.mark.parametrize(
    "stored_settings, argv, word",
    [
        ({"quick": True, "seed": None}, ["--seed", "3"], "seed"),
        ({"quick": True, "seed": 3}, [], "seed"),
        ({"quick": False, "seed": None}, [], "quick"),
    ],
)
def test_compare_with_a_run_of_other_settings_fails_before_the_work(
    tmp_path, capsys, no_work, stored_settings, argv, word
):
    stored = _stored(tmp_path, _suite_run(**stored_settings))
    assert main(["bench", "arm", "--quick", *argv, "--compare", str(stored)]) == 1
    err = capsys.readouterr().err
    assert repr(word) in err and "rerun" in err


def test_compare_baselines_with_other_seeds_fails_before_the_work(tmp_path, capsys, no_work):
    run = {"baselines": {}, "passed": True, "quick": True, "seeds": [0]}
    stored = _stored(tmp_path, run)
    argv = ["bench", "--baselines", "--quick", "--seed", "2", "--compare", str(stored)]
    assert main(argv) == 1
    assert "'seeds'" in capsys.readouterr().err


def test_compare_a_baselines_run_with_a_suite_run_fails_before_the_work(tmp_path, capsys, no_work):
    stored = _stored(tmp_path, _suite_run())
    assert main(["bench", "--baselines", "--quick", "--compare", str(stored)]) == 1
    assert "--baselines" in capsys.readouterr().err


@pytest.mark.parametrize("flag", ["--ratio-tolerance", "--rmse-tolerance"])
@pytest.mark.parametrize("value", ["nan", "inf", "-1"])
def test_a_tolerance_that_is_not_a_number_at_least_0_fails_before_the_work(
    tmp_path, capsys, no_work, flag, value
):
    stored = _stored(tmp_path, _suite_run())
    argv = ["bench", "arm", "--quick", "--compare", str(stored), f"{flag}={value}"]
    with pytest.raises(SystemExit) as usage:  # a usage error, before the work
        main(argv)
    assert usage.value.code == 2
    assert flag in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv",
    [
        ["--save", "{a}", "--compare", "{a}"],
        ["--save", "{a}", "--json", "{a}"],
        ["--json", "{a}", "--compare", "{a}"],
    ],
)
def test_outputs_that_overwrite_each_other_or_the_stored_run_are_refused(
    tmp_path, capsys, no_work, argv
):
    """``--save`` and ``--json`` naming one file, or either naming the ``--compare`` run:
    refused before the work (the stored run or one of the outputs would be lost)."""
    stored = _stored(tmp_path, _suite_run())
    before = stored.read_text()
    argv = [a.replace("{a}", str(stored)) for a in argv]
    assert main(["bench", "arm", "--quick", *argv]) == 1
    err = capsys.readouterr().err
    assert "same file" in err or "would overwrite --compare" in err
    assert stored.read_text() == before


def test_a_good_stored_run_still_compares(tmp_path, capsys, monkeypatch):
    """The checks refuse nothing a comparable run has: the same settings compare cleanly."""
    monkeypatch.setattr(bench_face, "run_benchmarks", lambda *a, **k: _suite_run(), raising=True)
    monkeypatch.setattr(bench_face, "format_table", lambda result: "table", raising=True)
    stored = _stored(tmp_path, _suite_run())
    out = tmp_path / "new.json"
    argv = ["bench", "arm", "--quick", "--compare", str(stored), "--save", str(out)]
    assert main(argv) == 0
    assert "no regression" in capsys.readouterr().out
    assert json.loads(out.read_text())["quick"] is True


def test_a_stored_run_with_a_bare_nan_is_refused_before_the_work(tmp_path, capsys, no_work):
    """A bare ``NaN`` (not strict JSON) made every comparison false: a silent pass."""
    stored = _stored(tmp_path, _suite_run())
    stored.write_text(stored.read_text().replace('"rmse": 1e-05', '"rmse": NaN'))
    assert main(["bench", "arm", "--quick", "--compare", str(stored)]) == 1
    assert "rmse" in capsys.readouterr().err


def test_a_stored_run_of_other_benchmarks_is_refused_before_the_work(tmp_path, capsys, no_work):
    stored = save_run(tmp_path / "s.json", _suite_run(), {"quick": True, "names": ["arm"]})
    assert main(["bench", "walks", "--quick", "--compare", str(stored)]) == 1
    assert "stores a run of names ['arm'], this run's are ['walks']" in capsys.readouterr().err


def test_a_stored_metric_this_run_lacks_fails_the_comparison(tmp_path, capsys, monkeypatch):
    """A planner row that vanished (or was renamed) is not "no regression"."""
    monkeypatch.setattr(bench_face, "run_benchmarks", lambda *a, **k: _suite_run(), raising=True)
    monkeypatch.setattr(bench_face, "format_table", lambda result: "table", raising=True)
    two_rows = {**_suite_run(), "rows": [_row(), _row("humanoid step planner")]}
    stored = _stored(tmp_path, two_rows)
    assert main(["bench", "arm", "--quick", "--compare", str(stored)]) == 1
    out = capsys.readouterr().out
    assert "2 of 4 stored metrics, no regression" in out
    assert "MISSING humanoid step planner / rmse" in out


def test_walk_push_refuses_the_options_it_does_not_take(tmp_path, capsys, monkeypatch):
    from drake_manifold.humanoid import experiment

    def refuse(*args, **kwargs):
        raise AssertionError("the push table ran")

    monkeypatch.setattr(experiment, "push_benchmark", refuse)
    argv = ["bench", "walk-push", "--quick", "--save", str(tmp_path / "s.json")]
    assert main(argv) == 1
    assert "takes --quick, --seed, --json and --no-progress; not ['--save']" in (
        capsys.readouterr().err
    )
