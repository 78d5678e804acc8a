"""The machine-load record beside every timing: load average, CPUs, calibration ratio."""

import json

import pytest

from drake_manifold.io import provenance as machine
from drake_manifold.io.provenance import MachineLoad, format_machine_load, machine_load


def test_machine_load_is_measured_and_strict_json():
    load = machine_load(repeats=5)
    assert isinstance(load, MachineLoad)
    assert load.cpus >= 1 and load.repeats == 5
    assert load.calibration_cpu_s > 0 and load.calibration_wall_s > 0
    assert load.calibration_ratio >= 1.0
    assert load.load_average is None or len(load.load_average) == 3
    json.dumps(load.to_dict(), allow_nan=False)
    line = format_machine_load(load.to_dict())
    assert f"{load.cpus} CPUs" in line and "calibration ratio" in line


def test_calibration_ratio_is_wall_over_cpu_time(monkeypatch):
    # A process that got the CPU a quarter of the time: 4 s of wall time for 1 s of CPU.
    walls, cpus = iter([10.0, 14.0]), iter([2.0, 3.0])
    monkeypatch.setattr(machine.time, "perf_counter", lambda: next(walls))
    monkeypatch.setattr(machine.time, "thread_time", lambda: next(cpus))
    load = machine_load(repeats=2)
    assert load.calibration_wall_s == pytest.approx(4.0)
    assert load.calibration_cpu_s == pytest.approx(1.0)
    assert load.calibration_ratio == pytest.approx(4.0)
    assert "calibration ratio 4.00" in format_machine_load(load)
    assert load.run_ratio is None


def test_a_timed_run_is_recorded_with_its_ratio():
    load = machine_load(repeats=2, run=(6.0, 2.0))
    assert (load.run_wall_s, load.run_cpu_s, load.run_ratio) == (6.0, 2.0, 3.0)
    assert "whole run 3.00" in format_machine_load(load)


def test_bad_repeats_is_an_error():
    with pytest.raises(ValueError, match="repeats"):
        machine_load(repeats=0)


def test_figures_of_timings_carry_the_machine_note():
    import matplotlib.pyplot as plt

    from drake_manifold.visualization import figures as viz

    fig = plt.figure()
    viz.machine_note(fig, {"speedup_median": 9.0})  # a report without a machine record
    assert not fig.texts
    viz.machine_note(fig, {"machine": machine_load(repeats=2, run=(3.0, 1.0)).to_dict()})
    assert "wall/CPU time ratio of 3.0" in fig.texts[0].get_text()
    plt.close(fig)


def test_the_blas_libraries_and_their_kernel_are_recorded(monkeypatch):
    import numpy as np

    np.ones((2, 2)) @ np.ones((2, 2))  # numpy's BLAS is loaded
    monkeypatch.setenv("OPENBLAS_CORETYPE", "Haswell")
    load = machine_load(repeats=2)
    libraries = load.to_dict()["blas"]
    assert libraries and any(b["for"] == "numpy" for b in libraries)
    for b in libraries:
        assert b["library"] and b["threads"] >= 1
        assert b["overrides"].get("OPENBLAS_CORETYPE") == "Haswell"
    line = format_machine_load(load)
    assert "; BLAS " in line and "numpy: " in line
    assert "OPENBLAS_CORETYPE=Haswell" in line
    json.dumps(load.to_dict(), allow_nan=False)


def test_a_record_without_blas_still_formats():
    old = machine_load(repeats=2).to_dict()
    del old["blas"]  # a report written before the BLAS was recorded
    assert "BLAS" not in format_machine_load(old)
