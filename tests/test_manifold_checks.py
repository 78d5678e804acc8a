"""Off-manifold poses, bad model files and bad arguments of the manifold API: a warning or a
clean error naming the input."""

import json
import warnings
import zipfile

import numpy as np
import pytest

from drake_manifold.arm.experiment import ArmSettings, generate_demos, learn
from drake_manifold.errors import DataFileError, InputError
from drake_manifold.planning.manifold import OutsideSupportWarning, SkillManifold

SMALL = dict(grid_points=15, n_train=40, n_rbf_grid=(20,), reg_grid=(1e-4,), n_restarts=4)


@pytest.fixture(scope="module")
def arm():
    settings = ArmSettings(**SMALL)
    manifold, _ = learn(generate_demos(settings, show_progress=False), settings)
    skill = settings.skill()
    q_a = skill.solve(np.array([1.5, 1.0])).raise_if_failed().q
    q_b = skill.solve(np.array([0.8, 1.6])).raise_if_failed().q
    return settings, skill, manifold, q_a, q_b


def test_a_pose_slightly_off_the_manifold_warns_with_its_offset(arm):
    _, skill, manifold, q_a, q_b = arm
    with pytest.warns(OutsideSupportWarning, match="q_start lies 0.1.* rad off") as record:
        manifold.plan(q_a + [0.3, 0.0, 0.0], q_b)
    offset = [w.message.distance for w in record if "off the learnt" in str(w.message)]
    assert 0.05 < offset[0] < 0.3
    # The pose's own distance, not the nearest demo's (0.3 rad is < 10x the data spacing).
    assert float(manifold.support_distance(q_a + [0.3, 0, 0])) < 10 * manifold._support_spacing


def test_on_manifold_poses_stay_quiet(arm):
    settings, skill, manifold, q_a, q_b = arm
    poses = [skill.solve(x).q for x in settings.region.sample(np.random.default_rng(2), 60)]
    with warnings.catch_warnings():
        warnings.simplefilter("error", OutsideSupportWarning)
        for q in poses:
            manifold.check_pose(q, "q")
        manifold.plan(q_a, q_b)
    assert float(np.max(manifold.manifold_offset(np.array(poses)))) < 0.2 * (
        manifold.off_manifold_threshold
    )


def test_the_shipped_humanoid_demos_are_on_their_manifolds():
    from drake_manifold.humanoid.planning.step_planner import StepPlanner

    planner = StepPlanner.default()
    for manifold in (planner.swing_manifold, planner.weight_shift_manifold):
        offsets = manifold.manifold_offset(manifold.support_q[::7])
        assert offsets.max() < manifold.off_manifold_threshold


def test_plan_to_goal_without_a_jacobian_is_a_clean_error(arm):
    _, skill, manifold, q_a, _ = arm
    with pytest.raises(InputError, match="task_jacobian must be a function"):
        manifold.plan_to_goal(q_a, np.array([1.0, 1.0]), skill.task_map, None)


def test_tangent_basis_of_nan_raises(arm):
    manifold = arm[2]
    with pytest.raises(InputError, match="NaN"):
        manifold.model.tangent_basis(np.array([np.nan, 0.0, 0.0]))


def _rewrite(path, out, arrays=None, meta=None):
    """Copy a saved npz, changing arrays and metadata entries."""
    with np.load(path, allow_pickle=False) as data:
        content = {k: data[k] for k in data.files}
    metadata = json.loads(str(content["__metadata_json__"]))
    metadata.update(meta or {})
    content.update(arrays or {})
    content["__metadata_json__"] = np.array(json.dumps(metadata))
    np.savez(out, **content)
    return out


def test_bad_model_files_name_the_file(arm, tmp_path):
    manifold = arm[2]
    good = manifold.save(tmp_path / "m.npz")
    theta = manifold.model.theta_.copy()
    theta[0, 0, 0] = np.nan
    nan = _rewrite(good, tmp_path / "nan.npz", arrays={"model/theta": theta})
    with pytest.raises(DataFileError, match=r"nan\.npz: inconsistent model arrays"):
        SkillManifold.load(nan)
    warn = _rewrite(good, tmp_path / "warn.npz", meta={"warn_distance": float("nan")})
    with pytest.raises(DataFileError, match=r"warn\.npz.*warn_distance"):
        SkillManifold.load(warn)
    version = _rewrite(good, tmp_path / "v.npz", meta={"format_version": True})
    with pytest.raises(DataFileError, match=r"v\.npz: format version True"):
        SkillManifold.load(version)
    text = tmp_path / "report.npz"
    text.write_text('{"a": 1}')
    with pytest.raises(DataFileError, match="looks like JSON") as error:
        SkillManifold.load(text)
    assert "allow_pickle" not in str(error.value)
    truncated = tmp_path / "cut.npz"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(DataFileError, match="cut.npz: corrupt"):
        SkillManifold.load(truncated)
    assert zipfile.is_zipfile(good)
