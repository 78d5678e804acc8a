"""Batched numpy kinematics of the KHR-1HV against Drake's own kinematics."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from drake_manifold.errors import InputError
from drake_manifold.humanoid.robot.kinematics import KHR1HVKinematics, PhaseTaskMap, sole_yaws
from drake_manifold.humanoid.robot.model import JOINT_NAMES, mirror_pose, nominal_pose
from drake_manifold.humanoid.skills.programs import (
    StepPoseProgram,
    SwingSkill,
    WeightShiftSkill,
    sole_yaw_jacobian,
)


@pytest.fixture(scope="module")
def kin():
    return KHR1HVKinematics()


@pytest.fixture(scope="module")
def program():
    return StepPoseProgram("left")


@pytest.fixture(scope="module")
def poses():
    rng = np.random.default_rng(0)
    return nominal_pose() + 0.3 * rng.standard_normal((12, 19))


@pytest.mark.parametrize("stance", ["left", "right"])
def test_relative_kinematics_and_jacobians_match_drake(kin, program, poses, stance):
    rel = kin.relative(poses, stance)
    for i, q in enumerate(poses):
        drake = program.relative_kinematics(q, stance)
        jp, jc, _ = program.relative_jacobians(q, stance)
        np.testing.assert_allclose(rel.p[i], drake["X_SO"].translation(), rtol=0, atol=1e-10)
        np.testing.assert_allclose(rel.R[i], drake["X_SO"].rotation().matrix(), rtol=0, atol=1e-10)
        np.testing.assert_allclose(rel.com[i], drake["com"], rtol=0, atol=1e-10)
        np.testing.assert_allclose(rel.Jp[i], jp, rtol=0, atol=1e-10)
        np.testing.assert_allclose(rel.Jc[i], jc, rtol=0, atol=1e-10)


def test_angular_jacobian_matches_finite_differences(kin, poses):
    q = poses[0]
    h = 1e-6
    R0 = kin.relative(q, "left").R[0]
    Jw = kin.relative(q, "left").Jw[0]
    for j in range(19):
        dq = np.zeros(19)
        dq[j] = h
        dR = (kin.relative(q + dq, "left").R[0] - kin.relative(q - dq, "left").R[0]) / (2 * h)
        W = dR @ R0.T  # skew(omega) in the stance-sole frame
        np.testing.assert_allclose([W[2, 1], W[0, 2], W[1, 0]], Jw[:, j], atol=1e-8)


@pytest.mark.parametrize("stance", ["left", "right"])
def test_task_maps_match_the_skills(poses, stance):
    for skill in (SwingSkill(stance), WeightShiftSkill(stance)):
        fast = PhaseTaskMap(skill.base_name, stance)
        np.testing.assert_allclose(fast.task_map(poses), skill.task_map(poses), atol=1e-10)
        for q in poses[:4]:
            np.testing.assert_allclose(fast.task_map(q), skill.task_map(q), atol=1e-10)
            np.testing.assert_allclose(fast.task_jacobian(q), skill.task_jacobian(q), atol=1e-10)
        batch = fast.task_jacobian(poses)
        assert batch.shape == (len(poses), 4, 19)
        np.testing.assert_allclose(batch[1], skill.task_jacobian(poses[1]), atol=1e-10)


def test_model_parameters_are_read_from_the_plant(kin, program):
    plant = program.plant
    context = plant.CreateDefaultContext()
    model = plant.GetModelInstanceByName("khr1hv")
    assert kin.total_mass == pytest.approx(plant.CalcTotalMass(context, [model]), rel=1e-12)
    for j, name in enumerate(JOINT_NAMES):
        joint = plant.GetJointByName(name, model)
        np.testing.assert_allclose(kin.axes[j], joint.revolute_axis())
        assert kin.masses[1 + j] == joint.child_body().default_mass()
    # A plant with an explicit floating joint (the skills' IK plant) gives the same values.
    other = KHR1HVKinematics(plant, model)
    q = nominal_pose() + 0.1
    np.testing.assert_allclose(other.relative(q, "left").p, kin.relative(q, "left").p, atol=1e-15)


def test_mirror_symmetry(kin, poses):
    left = kin.relative(poses, "left")
    right = kin.relative(mirror_pose(poses), "right")
    flip = np.array([1.0, -1.0, 1.0])
    np.testing.assert_allclose(right.p, left.p * flip, atol=1e-12)
    np.testing.assert_allclose(right.com, left.com * flip, atol=1e-12)
    # The yaw flips with y: the mirrored pose turns the other sole the other way.
    for kind, yaw in (("swing", 3), ("weight_shift", 2)):
        x_left, _ = kin.task(kind, poses, "left", jacobian=False)
        x_right, _ = kin.task(kind, mirror_pose(poses), "right", jacobian=False)
        np.testing.assert_allclose(x_right[:, yaw], -x_left[:, yaw], atol=1e-12)
        assert np.ptp(x_left[:, yaw]) > 0.1  # the poses do turn the sole


def test_shapes_and_bad_input(kin):
    q = nominal_pose()
    single = kin.relative(q, "left")
    assert single.p.shape == (1, 3) and single.Jp.shape == (1, 3, 19)
    assert kin.relative(q, "left", jacobians=False).Jp is None
    for kind in ("swing", "weight_shift"):
        x, J = kin.task(kind, np.stack([q, q]), "right")
        assert x.shape == (2, 4) and J.shape == (2, 4, 19)
    assert kin.body_transforms(q).shape == (19, 1, 4, 7)
    with pytest.raises(InputError):
        kin.relative(np.zeros(18), "left")
    with pytest.raises(InputError):
        kin.relative(q, "middle")
    with pytest.raises(InputError):
        kin.task("jump", q, "left")
    with pytest.raises(InputError):
        PhaseTaskMap("swing", "left").task_map(np.full(19, np.nan))


@pytest.mark.parametrize("stance", ["left", "right"])
def test_the_compiled_kernel_equals_the_numpy_path(poses, stance):
    """The compiled kinematics (numba) gives numpy's values and Jacobians to 1e-12, with
    and without each Jacobian, for one pose and a batch, and so do both phases' task maps
    (with the yaw) derived from them."""
    pytest.importorskip("numba")
    fast, slow = KHR1HVKinematics(compiled=True), KHR1HVKinematics(compiled=False)
    assert fast.compiled and not slow.compiled
    options = [
        {},
        {"jacobians": False},
        {"com_jacobian": False},
        {"angular_jacobian": False, "com_jacobian": False},
    ]
    for Q in (poses, poses[3]):
        for kwargs in options:
            a, b = fast.relative(Q, stance, **kwargs), slow.relative(Q, stance, **kwargs)
            for name in ("p", "R", "com", "Jp", "Jw", "Jc"):
                x, y = getattr(a, name), getattr(b, name)
                assert (x is None) == (y is None), name
                if x is not None:
                    np.testing.assert_allclose(x, y, rtol=0, atol=1e-12, err_msg=name)
        for kind, jacobian in itertools.product(("swing", "weight_shift"), (True, False)):
            for a, b in zip(
                fast.task(kind, Q, stance, jacobian),
                slow.task(kind, Q, stance, jacobian),
                strict=True,
            ):
                assert (a is None) == (b is None)
                if a is not None:
                    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


def test_the_kernel_switch_refuses_what_is_not_a_bool(kin):
    with pytest.raises(InputError, match="compiled must be"):
        kin.compiled = "yes"
    with pytest.raises(InputError, match="compiled must be"):
        KHR1HVKinematics(compiled=1)


@pytest.mark.parametrize("compiled", [False, True])
def test_the_yaw_and_its_jacobian_match_drake_and_finite_differences(program, poses, compiled):
    """The other sole's yaw in both task maps is Drake's ``atan2(R10, R00)`` of the relative
    rotation, and its Jacobian row equals the programs' exact formula and central finite
    differences of the yaw, on the numpy and the compiled paths."""
    if compiled:
        pytest.importorskip("numba")
    kin = KHR1HVKinematics(compiled=compiled)
    for stance in ("left", "right"):
        rel = kin.relative(poses, stance)
        yaw, dyaw = sole_yaws(rel.R, rel.Jw)
        sw, J_sw = kin.task("swing", poses, stance)
        ws, J_ws = kin.task("weight_shift", poses, stance)
        np.testing.assert_allclose(sw[:, 3], yaw, rtol=0, atol=1e-15)
        np.testing.assert_allclose(ws[:, 2], yaw, rtol=0, atol=1e-15)
        np.testing.assert_allclose(J_sw[:, 3], dyaw, rtol=0, atol=1e-12)
        np.testing.assert_allclose(J_ws[:, 2], dyaw, rtol=0, atol=1e-12)
        for i, q in enumerate(poses[:3]):
            R = program.relative_kinematics(q, stance)["X_SO"].rotation().matrix()
            _, _, drake_dyaw = program.relative_jacobians(q, stance)
            assert yaw[i] == pytest.approx(np.arctan2(R[1, 0], R[0, 0]), abs=1e-10)
            np.testing.assert_allclose(dyaw[i], drake_dyaw, rtol=0, atol=1e-10)
            np.testing.assert_allclose(
                dyaw[i], sole_yaw_jacobian(rel.R[i], rel.Jw[i]), rtol=0, atol=1e-12
            )
        h = 1e-6
        steps = h * np.eye(19)
        up = kin.task("swing", poses[0] + steps, stance, jacobian=False)[0][:, 3]
        down = kin.task("swing", poses[0] - steps, stance, jacobian=False)[0][:, 3]
        np.testing.assert_allclose((up - down) / (2 * h), J_sw[0, 3], atol=1e-8)
