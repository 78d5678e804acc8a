"""Demo and model folders are written as one set, and their readers refuse a mixed one: wrong
phases, two runs mixed, a write interrupted between files."""

import errno
import os
import shutil
import subprocess
import sys
import textwrap

import pytest

from drake_manifold.cli.main import main
from drake_manifold.errors import DataFileError, InputError
from drake_manifold.humanoid.experiment.protocol import (
    HumanoidSettings,
    learn_phase,
    load_models,
    regenerate_default_models,
)
from drake_manifold.humanoid.skills import stepping
from drake_manifold.humanoid.skills.stepping import load_step_demos, write_step_demos
from drake_manifold.io import files as fileio

TINY = dict(n_rbf_grid=(5,), reg_grid=(1e-3,), n_restarts=1, n_iter=10)
NAMES = ("swing.npz", "weight_shift.npz", "summary.json")


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Two demo folders of two generation runs (2 steps of 5 via points each)."""
    root = tmp_path_factory.mktemp("runs")
    for name, seed in (("a", 1), ("b", 2)):
        write_step_demos(root / name, n_steps=2, seed=seed, n_via=5, progress=False)
    return root


def _copy(runs, name, tmp_path):
    target = tmp_path / name
    shutil.copytree(runs / name, target)
    return target


def _bytes(folder):
    return {n: (folder / n).read_bytes() for n in NAMES}


def test_a_complete_folder_loads(runs):
    sets = load_step_demos(runs / "a")
    assert sets["swing"].metadata["phase"] == "swing"
    assert sets["swing"].metadata["run_id"] == sets["weight_shift"].metadata["run_id"]


def test_swapped_phase_files_are_refused_naming_the_file(runs, tmp_path):
    folder = _copy(runs, "a", tmp_path)
    (folder / "demos_manifest.json").unlink()  # as an old folder without a manifest
    swing, shift = folder / "swing.npz", folder / "weight_shift.npz"
    swing.rename(tmp_path / "x")
    shift.rename(swing)
    (tmp_path / "x").rename(shift)
    with pytest.raises(DataFileError, match=r"swing\.npz: holds demos of skill 'weight_shift"):
        load_step_demos(folder)
    assert main(["humanoid", "learn", "--demos", str(folder), "--out", str(tmp_path / "L")]) == 1
    assert not (tmp_path / "L").exists()


def test_swapped_files_break_the_manifest(runs, tmp_path):
    folder = _copy(runs, "a", tmp_path)
    shutil.copy(folder / "swing.npz", folder / "weight_shift.npz")
    with pytest.raises(DataFileError, match="a mixed set of files: weight_shift.npz"):
        load_step_demos(folder)


def test_two_runs_mixed_are_refused(runs, tmp_path):
    folder = _copy(runs, "a", tmp_path)
    (folder / "demos_manifest.json").unlink()
    shutil.copy(runs / "b" / "weight_shift.npz", folder / "weight_shift.npz")
    with pytest.raises(DataFileError, match="different generation runs"):
        load_step_demos(folder)


def test_arm_demos_are_refused(tmp_path):
    from drake_manifold.arm.experiment import ArmSettings, generate_demos

    arm = generate_demos(ArmSettings(grid_points=3), show_progress=False)
    for name in ("swing", "weight_shift"):
        arm.save(tmp_path / f"{name}.npz")
    with pytest.raises(DataFileError, match="three_link_arm.*not of the KHR-1HV 'swing' phase"):
        load_step_demos(tmp_path)
    with pytest.raises(InputError, match="not of the KHR-1HV 'swing' phase"):
        learn_phase(arm, "swing", HumanoidSettings(**TINY))


def _crash_on_second_rename(monkeypatch):
    """Make the second rename of a file into place raise KeyboardInterrupt, standing for
    the kill: nothing after it runs (temporary files are written by renames too)."""
    real = os.replace
    calls = []

    def crash(src, dst):
        if not os.path.basename(dst).startswith("."):  # a rename into place
            calls.append(dst)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(src, dst)

    monkeypatch.setattr(fileio.os, "replace", crash)


def _full_disk_on_second_write(monkeypatch):
    """Make the second file write fail with ENOSPC."""
    real = fileio.write_atomic_bytes
    calls = []

    def full_disk(path, data):
        calls.append(path)
        if len(calls) == 2:
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        return real(path, data)

    monkeypatch.setattr(fileio, "write_atomic_bytes", full_disk)


def test_a_failed_write_keeps_the_old_set(runs, tmp_path, monkeypatch):
    """A full disk while writing the second file: the old set stays whole and loads."""
    folder = _copy(runs, "a", tmp_path)
    before = _bytes(folder)
    sets = load_step_demos(runs / "b")
    monkeypatch.setattr(stepping, "generate_step_demos", lambda **_: sets)
    _full_disk_on_second_write(monkeypatch)
    code = main(["humanoid", "demos", "--out", str(folder), "--no-progress"])
    assert code == 1
    assert _bytes(folder) == before
    assert not [p for p in os.listdir(folder) if p.startswith(".")]  # no temporary left
    load_step_demos(folder)


def test_a_crash_between_the_renames_is_refused(runs, tmp_path, monkeypatch):
    """Killed after the first file was renamed into place: the readers refuse the mix."""
    folder = _copy(runs, "a", tmp_path)
    sets = load_step_demos(runs / "b")
    monkeypatch.setattr(stepping, "generate_step_demos", lambda **_: sets)
    _crash_on_second_rename(monkeypatch)
    with pytest.raises(KeyboardInterrupt):
        write_step_demos(folder)
    monkeypatch.undo()
    with pytest.raises(DataFileError, match="different generation runs"):
        load_step_demos(folder)


def test_killed_process_leaves_old_or_new_set(runs, tmp_path):
    """A real kill (os._exit) of 'humanoid demos' in the middle of writing its files."""
    folder = _copy(runs, "a", tmp_path)
    before = _bytes(folder)
    script = textwrap.dedent(
        f"""
        import os, sys
        from drake_manifold.io import files as fileio
        from drake_manifold.cli.main import main
        from drake_manifold.humanoid.skills import stepping
        sets = stepping.load_step_demos({str(runs / "b")!r})
        stepping.generate_step_demos = lambda **_: sets
        real, calls = fileio.write_atomic_bytes, []
        def dying(path, data):
            calls.append(path)
            if len(calls) == 2:
                os._exit(9)
            return real(path, data)
        fileio.write_atomic_bytes = dying
        sys.exit(main(["humanoid", "demos", "--out", {str(folder)!r}, "--no-progress"]))
        """
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, timeout=120)
    assert done.returncode == 9, done.stderr.decode()
    assert _bytes(folder) == before
    load_step_demos(folder)


@pytest.fixture(scope="module")
def model_folder(runs, tmp_path_factory):
    out = tmp_path_factory.mktemp("models")
    settings = HumanoidSettings(**TINY)
    regenerate_default_models(out, settings, demos=load_step_demos(runs / "a"), show_progress=False)
    return out


def test_learnt_models_load_and_swaps_are_refused(model_folder, tmp_path):
    assert set(load_models(model_folder)) == {"swing", "weight_shift"}
    folder = tmp_path / "m"
    shutil.copytree(model_folder, folder)
    (folder / "models_manifest.json").unlink()
    swing, shift = folder / "khr1hv_swing_manifold.npz", folder / "khr1hv_weight_shift_manifold.npz"
    swing.rename(tmp_path / "x")
    shift.rename(swing)
    (tmp_path / "x").rename(shift)
    with pytest.raises(
        DataFileError, match=r"khr1hv_(swing|weight_shift)_manifold\.npz: a manifold of skill"
    ):
        load_models(folder)
    code = main(["humanoid", "evaluate", "--models", str(folder), "--json", str(tmp_path / "r")])
    assert code == 1


def test_a_failed_learn_write_keeps_the_old_models(runs, model_folder, tmp_path, monkeypatch):
    folder = tmp_path / "m"
    shutil.copytree(model_folder, folder)
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    _full_disk_on_second_write(monkeypatch)
    with pytest.raises(OSError, match="No space left"):
        regenerate_default_models(
            folder, HumanoidSettings(**TINY), load_step_demos(runs / "b"), show_progress=False
        )
    monkeypatch.undo()
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before
    load_models(folder)


def test_a_learn_killed_between_renames_is_refused(runs, model_folder, tmp_path, monkeypatch):
    folder = tmp_path / "m"
    shutil.copytree(model_folder, folder)
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    _crash_on_second_rename(monkeypatch)
    with pytest.raises(KeyboardInterrupt):
        regenerate_default_models(
            folder, HumanoidSettings(**TINY), load_step_demos(runs / "b"), show_progress=False
        )
    monkeypatch.undo()
    # The first new file is in place, the manifest is gone: the reader sees the mix.
    assert not (folder / "models_manifest.json").exists()
    names = ("khr1hv_swing_manifold.npz", "khr1hv_weight_shift_manifold.npz")
    unchanged = [(folder / name).read_bytes() == before[name] for name in names]
    assert sorted(unchanged) == [False, True]  # one phase renamed into place, one old
    with pytest.raises(DataFileError, match="different demo runs"):
        load_models(folder)
