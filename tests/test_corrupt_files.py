"""A corrupt file in every reader is a DataFileError naming the file, and a full disk while
writing leaves no partial file."""

import errno
import json
import shutil

import numpy as np
import pytest

import drake_manifold.bench as bench  # the face the command calls
from drake_manifold.cli.main import main
from drake_manifold.errors import DataFileError
from drake_manifold.evaluation.protocol import load_report, write_report
from drake_manifold.humanoid.experiment.protocol import load_models
from drake_manifold.humanoid.shipped import DEFAULT_DEMO_FILES, DEFAULT_MODEL_FILES
from drake_manifold.humanoid.skills.stepping import DEMOS_MANIFEST, load_step_demos
from drake_manifold.io import files as fileio
from drake_manifold.learning.lsml import TangentSpaceModel
from drake_manifold.planning.manifold import SkillManifold
from drake_manifold.skills.demos import DemoSet


def _corruptions(good: bytes):
    return {
        "truncated": good[: len(good) // 2],
        "garbage": b"\x00\x01 not a file of ours",
        "json": b'{"kind": "demo_set"}',
        "empty": b"",
    }


@pytest.fixture(scope="module")
def shipped(tmp_path_factory):
    """Copies of the shipped humanoid files, as a demo folder and a model folder."""
    from importlib.resources import files

    data = files("drake_manifold.data")
    root = tmp_path_factory.mktemp("shipped")
    (root / "demos").mkdir()
    (root / "models").mkdir()
    for kind, name in DEFAULT_DEMO_FILES.items():
        shutil.copy(data / name, root / "demos" / f"{kind}.npz")
    for name in DEFAULT_MODEL_FILES.values():
        shutil.copy(data / name, root / "models" / name)
    return root


def _readers(shipped):
    manifold = shipped / "models" / DEFAULT_MODEL_FILES["swing"]
    model_file = shipped / "model.npz"
    if not model_file.exists():
        SkillManifold.load(manifold).model.save(model_file)
    return {
        "DemoSet.load": (shipped / "demos" / "swing.npz", DemoSet.load),
        "SkillManifold.load": (manifold, SkillManifold.load),
        "TangentSpaceModel.load": (model_file, TangentSpaceModel.load),
        "load_step_demos": (
            shipped / "demos" / "weight_shift.npz",
            lambda _: load_step_demos(shipped / "demos"),
        ),
        "load_models": (manifold, lambda _: load_models(shipped / "models")),
    }


@pytest.mark.parametrize("kind", ["truncated", "garbage", "json", "empty"])
@pytest.mark.parametrize(
    "reader",
    ["DemoSet.load", "SkillManifold.load", "TangentSpaceModel.load", "load_step_demos",
     "load_models"],
)  # fmt: skip
def test_every_npz_reader_names_a_corrupt_file(shipped, reader, kind):
    path, read = _readers(shipped)[reader]
    read(path)  # the intact file loads
    good = path.read_bytes()
    try:
        path.write_bytes(_corruptions(good)[kind])
        with pytest.raises(DataFileError, match=path.name):
            read(path)
    finally:
        path.write_bytes(good)


def test_a_corrupt_manifest_and_report_are_named(tmp_path):
    from drake_manifold.humanoid.skills.stepping import write_step_demos

    write_step_demos(tmp_path / "d", n_steps=1, n_via=3, progress=False)
    (tmp_path / "d" / DEMOS_MANIFEST).write_text("{ truncated")
    with pytest.raises(DataFileError, match="demos_manifest.json: cannot read the"):
        load_step_demos(tmp_path / "d")
    report, _ = write_report({"a": 1}, {"p": np.zeros(2)}, tmp_path / "r.json")
    report.write_text("[1, 2")
    with pytest.raises(DataFileError, match=r"r\.json: cannot read"):
        load_report(report)
    report.write_text("[1, 2]")
    with pytest.raises(DataFileError, match=r"r\.json: not a report"):
        load_report(report)
    report.write_text(json.dumps({"a": 1}))
    (tmp_path / "r.npz").write_bytes(b"PK\x03\x04 broken zip")
    with pytest.raises(DataFileError, match=r"r\.npz: corrupt"):
        load_report(report)


def test_a_full_disk_is_a_clean_error_and_leaves_no_partial_file(tmp_path, monkeypatch, capsys):
    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(bench, "run_benchmarks", lambda *a, **k: {"rows": [], "passed": True})
    monkeypatch.setattr(bench, "format_table", lambda r: "table")
    monkeypatch.setattr(fileio.os, "fsync", full)
    assert main(["bench", "--json", str(tmp_path / "b.json")]) == 1
    assert "No space left on device" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
