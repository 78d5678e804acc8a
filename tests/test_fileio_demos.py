import json
import zipfile

import numpy as np
import pytest

from drake_manifold.errors import DataFileError
from drake_manifold.io.files import load_npz, save_npz, write_json
from drake_manifold.skills.demos import DemoSet


def _demo_set():
    rng = np.random.default_rng(0)
    return DemoSet(
        rng.normal(size=(12, 3)),
        rng.normal(size=(12, 2)),
        np.repeat([0, 1, 2], 4),
        failures=[{"goal": [9.0, 9.0], "status": "kInfeasibleConstraints", "trajectory": 1}],
        metadata={"seed": 3},
    )


def test_demo_set_round_trip(tmp_path):
    demos = _demo_set()
    path = demos.save(tmp_path / "d.npz")
    back = DemoSet.load(path)
    np.testing.assert_array_equal(back.q, demos.q)
    np.testing.assert_array_equal(back.trajectory, demos.trajectory)
    assert back.failures == demos.failures
    assert back.metadata["seed"] == 3
    assert back.summary()["failures"] == 1
    assert not list(tmp_path.glob(".*tmp*")), "temporary files left behind"
    assert path.stat().st_mode & 0o044, "saved files must be readable by others (umask 022)"


def test_subsample_is_seeded():
    demos = _demo_set()
    a, b = demos.subsample(5, seed=1), demos.subsample(5, seed=1)
    np.testing.assert_array_equal(a.q, b.q)
    assert len(a) == 5


def test_corrupt_file(tmp_path):
    path = tmp_path / "bad.npz"
    path.write_bytes(b"not a zip file at all")
    with pytest.raises(DataFileError, match="corrupt or unreadable"):
        DemoSet.load(path)


def test_wrong_version_and_kind(tmp_path):
    path = save_npz(tmp_path / "v.npz", "demo_set", 99, {"q": np.zeros((1, 1))})
    with pytest.raises(DataFileError, match="format version 99 is not supported"):
        DemoSet.load(path)
    path = save_npz(tmp_path / "k.npz", "tangent_space_model", 1, {"q": np.zeros((1, 1))})
    with pytest.raises(DataFileError, match="expected a 'demo_set'"):
        DemoSet.load(path)
    with pytest.raises(DataFileError, match="no such file"):
        load_npz(tmp_path / "missing.npz", "demo_set", 1)


def test_plain_npz_without_metadata(tmp_path):
    path = tmp_path / "plain.npz"
    np.savez(path, q=np.zeros(3))
    assert zipfile.is_zipfile(path)
    with pytest.raises(DataFileError, match="not a drake-manifold file"):
        DemoSet.load(path)


def test_write_json_converts_numpy(tmp_path):
    path = write_json(tmp_path / "r.json", {"a": np.float64(1.5), "b": np.arange(3)})
    report = json.loads(path.read_text())
    assert report["a"] == 1.5 and report["b"] == [0, 1, 2]
    assert report["report_format_version"] == 1 and report["drake_version"]


@pytest.mark.parametrize(
    "arrays, meta, message",
    [
        ({"trajectory": np.array([0.5] * 12)}, {}, "trajectory ids must be integers"),
        ({"solve_time_s": np.zeros(3)}, {}, "solve_time_s must have shape"),
        ({}, {"failures": "none"}, "failures must be a list"),
    ],
)
def test_malformed_demo_files(tmp_path, arrays, meta, message):
    demos = _demo_set()
    content = {
        "q": demos.q,
        "x": demos.x,
        "trajectory": demos.trajectory,
        "solve_time_s": demos.solve_time_s,
        **arrays,
    }
    path = save_npz(tmp_path / "m.npz", "demo_set", 1, content, {"failures": [], **meta})
    with pytest.raises(DataFileError, match=message):
        DemoSet.load(path)
