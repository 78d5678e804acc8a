"""The KHR-1HV SDF model: structure, dimensions, inertias, mirror symmetry, PD standing."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.geometry import Box, Cylinder, Role
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, DiscreteContactApproximation
from pydrake.multibody.tree import RevoluteJoint
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from drake_manifold.humanoid.robot import model as M
from drake_manifold.humanoid.robot.model import (
    JOINT_NAMES,
    add_ground,
    add_khr1hv,
    desired_state,
    joint_position_indices,
    mirror_pose,
    nominal_pose,
    set_pose,
)

MIRROR = np.diag([1.0, -1.0, 1.0])


@pytest.fixture(scope="module")
def robot():
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    model = add_khr1hv(plant)
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    return plant, scene_graph, model, diagram, context


def _partner(name: str) -> str:
    if name.startswith("left_"):
        return "right_" + name[5:]
    if name.startswith("right_"):
        return "left_" + name[6:]
    return name


def test_loads_with_strict_parsing_and_has_19_actuated_revolute_joints(robot):
    plant, _, model, _, _ = robot
    # add_khr1hv parses with ConfigureParser, which turns strict parsing on: any warning
    # (unknown tag, missing namespace) would have raised.
    assert len(JOINT_NAMES) == 19 and len(set(JOINT_NAMES)) == 19
    actuated = {
        plant.get_joint_actuator(a).joint().name() for a in plant.GetJointActuatorIndices(model)
    }
    assert actuated == set(JOINT_NAMES)
    for name in JOINT_NAMES:
        assert isinstance(plant.GetJointByName(name, model), RevoluteJoint)
    torso = plant.GetBodyByName("torso", model)
    assert torso.is_floating_base_body()
    # 7 floating-base positions (quaternion + translation) + 19 joints.
    assert plant.num_positions(model) == 26
    assert plant.num_actuated_dofs(model) == 19


def test_actuators_gains_limits_like_the_servos(robot):
    plant, _, model, _, _ = robot
    for a in plant.GetJointActuatorIndices(model):
        actuator = plant.get_joint_actuator(a)
        assert actuator.has_controller(), actuator.name()
        gains = actuator.get_controller_gains()
        assert gains.p > 0 and gains.d > 0
        assert actuator.effort_limit() == pytest.approx(1.0)  # KRS-788HV ~ 0.98 N m
    for name in JOINT_NAMES:
        joint = plant.GetJointByName(name, model)
        lo, hi = joint.position_lower_limits()[0], joint.position_upper_limits()[0]
        assert -np.radians(135) - 1e-9 <= lo < hi <= np.radians(135) + 1e-9, name
        assert joint.velocity_upper_limits()[0] == pytest.approx(7.5)  # 0.14 s / 60 deg
    for side in ("left", "right"):
        knee = plant.GetJointByName(f"{side}_knee", model)
        assert knee.position_lower_limits()[0] == 0.0  # bends one way only
    q0 = nominal_pose()
    lower = np.array([plant.GetJointByName(n).position_lower_limits()[0] for n in JOINT_NAMES])
    upper = np.array([plant.GetJointByName(n).position_upper_limits()[0] for n in JOINT_NAMES])
    assert np.all(q0 > lower) and np.all(q0 < upper)


def test_mass_and_inertias_are_physically_valid(robot):
    plant, _, model, _, _ = robot
    bodies = [plant.get_body(i) for i in plant.GetBodyIndices(model)]
    total = sum(b.default_mass() for b in bodies)
    assert 1.2 <= total <= 1.7
    assert plant.CalcTotalMass(plant.CreateDefaultContext()) == pytest.approx(total)
    for body in bodies:
        inertia = body.default_spatial_inertia()
        assert inertia.IsPhysicallyValid(), body.name()
        moments = np.linalg.eigvalsh(inertia.CalcRotationalInertia().CopyToFullMatrix3())
        assert moments.min() > 0, body.name()
        a, b, c = np.sort(moments)
        assert a + b >= c * (1 - 1e-12), body.name()  # triangle inequality


def _visual_top_z(plant, scene_graph, model, diagram, context) -> float:
    """Highest point of all visual boxes and cylinders, world z (m)."""
    plant_context = plant.GetMyContextFromRoot(context)
    inspector = scene_graph.model_inspector()
    top = -np.inf
    for body_index in plant.GetBodyIndices(model):
        body = plant.get_body(body_index)
        X_WB = plant.EvalBodyPoseInWorld(plant_context, body)
        for gid in inspector.GetGeometries(
            plant.GetBodyFrameIdOrThrow(body_index), Role.kIllustration
        ):
            shape = inspector.GetShape(gid)
            X_WG = X_WB @ inspector.GetPoseInFrame(gid)
            if isinstance(shape, Box):
                half = np.array([shape.width(), shape.depth(), shape.height()]) / 2
            elif isinstance(shape, Cylinder):
                half = np.array([shape.radius(), shape.radius(), shape.length() / 2])
            else:
                continue
            corners = np.array(np.meshgrid(*[[-h, h] for h in half])).reshape(3, -1)
            top = max(
                top, (X_WG.rotation().matrix() @ corners).T[:, 2].max() + X_WG.translation()[2]
            )
    return top


def test_dimensions(robot):
    plant, scene_graph, model, diagram, context = robot
    plant_context = plant.GetMyMutableContextFromRoot(context)
    for q, name in [(np.zeros(19), "straight"), (nominal_pose(), "nominal crouch")]:
        set_pose(plant, plant_context, q, "left", RigidTransform([0, 0.0375, 0]))
        height = _visual_top_z(plant, scene_graph, model, diagram, context)
        assert 0.33 <= height <= 0.36, (name, height)
    set_pose(plant, plant_context, np.zeros(19), "left", RigidTransform())

    def origin(frame_name):
        return plant.GetFrameByName(frame_name, model).CalcPoseInWorld(plant_context).translation()

    for side in ("left", "right"):
        thigh = np.linalg.norm(origin(f"{side}_thigh") - origin(f"{side}_shank"))
        shank = np.linalg.norm(origin(f"{side}_shank") - origin(f"{side}_ankle_link"))
        assert thigh == pytest.approx(0.059, abs=1e-3)
        assert shank == pytest.approx(0.059, abs=1e-3)
        assert origin(f"{side}_ankle_link")[2] - origin(f"{side}_sole")[2] == pytest.approx(0.044)
    # Sole centres 7-8 cm apart with the legs straight, soles level at the same height.
    gap = origin("left_sole") - origin("right_sole")
    assert 0.07 <= gap[1] <= 0.08 and abs(gap[0]) < 1e-12 and abs(gap[2]) < 1e-12
    # The foot collision box is the 100 x 61 mm sole.
    inspector = scene_graph.model_inspector()
    foot = plant.GetBodyByName("left_foot", model)
    boxes = [
        inspector.GetShape(g)
        for g in inspector.GetGeometries(plant.GetBodyFrameIdOrThrow(foot.index()), Role.kProximity)
        if isinstance(inspector.GetShape(g), Box)
    ]
    assert [(b.width(), b.depth()) for b in boxes] == [(0.1, 0.061)]


def test_mirror_map_is_an_involution_and_keeps_the_nominal_pose(robot):
    rng = np.random.default_rng(0)
    q = rng.uniform(-1, 1, (5, 19))
    np.testing.assert_array_equal(mirror_pose(mirror_pose(q)), q)
    np.testing.assert_array_equal(mirror_pose(nominal_pose()), nominal_pose())
    plant, _, model, _, _ = robot
    for name, sign, source in zip(JOINT_NAMES, M.MIRROR_SIGN, M.MIRROR_PERMUTATION, strict=True):
        assert JOINT_NAMES[source] == _partner(name)
        assert (sign < 0) == name.endswith(("_roll", "_yaw"))
        # Limits of a joint and its mirror partner correspond under the map.
        joint = plant.GetJointByName(name, model)
        partner = plant.GetJointByName(JOINT_NAMES[source], model)
        lo, hi = partner.position_lower_limits()[0], partner.position_upper_limits()[0]
        expected = (lo, hi) if sign > 0 else (-hi, -lo)
        assert (joint.position_lower_limits()[0], joint.position_upper_limits()[0]) == expected


def test_fk_of_mirrored_pose_is_mirrored_fk(robot):
    plant, _, model, _, _ = robot
    context = plant.CreateDefaultContext()
    mirrored = plant.CreateDefaultContext()
    idx = joint_position_indices(plant, model)
    rng = np.random.default_rng(1)
    torso = plant.GetBodyByName("torso", model)
    for _ in range(5):
        q = rng.uniform(-0.8, 0.8, 19)
        for ctx, pose in [(context, q), (mirrored, mirror_pose(q))]:
            positions = plant.GetPositions(ctx)
            positions[idx] = pose
            plant.SetPositions(ctx, positions)
            plant.SetFloatingBaseBodyPoseInWorldFrame(ctx, torso, RigidTransform())
        for body_index in plant.GetBodyIndices(model):
            body = plant.get_body(body_index)
            partner = plant.GetBodyByName(_partner(body.name()), model)
            X = plant.EvalBodyPoseInWorld(context, body)
            Xm = plant.EvalBodyPoseInWorld(mirrored, partner)
            np.testing.assert_allclose(Xm.translation(), MIRROR @ X.translation(), atol=1e-12)
            np.testing.assert_allclose(
                Xm.rotation().matrix(), MIRROR @ X.rotation().matrix() @ MIRROR, atol=1e-12
            )
            assert partner.default_mass() == body.default_mass()
            I = body.default_spatial_inertia()
            Im = partner.default_spatial_inertia()
            np.testing.assert_allclose(Im.get_com(), MIRROR @ I.get_com(), atol=1e-15)
            np.testing.assert_allclose(
                Im.CalcRotationalInertia().CopyToFullMatrix3(),
                MIRROR @ I.CalcRotationalInertia().CopyToFullMatrix3() @ MIRROR,
                atol=1e-15,
            )
        for side, other in [("left", "right"), ("right", "left")]:
            X = plant.GetFrameByName(f"{side}_sole").CalcPoseInWorld(context)
            Xm = plant.GetFrameByName(f"{other}_sole").CalcPoseInWorld(mirrored)
            np.testing.assert_allclose(Xm.translation(), MIRROR @ X.translation(), atol=1e-12)
        np.testing.assert_allclose(
            plant.CalcCenterOfMassPositionInWorld(mirrored),
            MIRROR @ plant.CalcCenterOfMassPositionInWorld(context),
            atol=1e-12,
        )


def test_set_pose_places_the_stance_sole(robot):
    plant, _, model, _, _ = robot
    context = plant.CreateDefaultContext()
    X_WS = RigidTransform(RotationMatrix.MakeZRotation(0.3), [0.1, -0.2, 0.0])
    for stance in ("left", "right"):
        set_pose(plant, context, nominal_pose(), stance, X_WS)
        X = plant.GetFrameByName(f"{stance}_sole").CalcPoseInWorld(context)
        assert X.IsNearlyEqualTo(X_WS, 1e-12)
    set_pose(plant, context, nominal_pose(), "left")
    left = plant.GetFrameByName("left_sole").CalcPoseInWorld(context)
    right = plant.GetFrameByName("right_sole").CalcPoseInWorld(context)
    # Nominal crouch: both soles flat on the ground, 75 mm apart.
    np.testing.assert_allclose(right.translation(), [0, -0.075, 0], atol=1e-12)
    np.testing.assert_allclose(right.rotation().matrix(), np.eye(3), atol=1e-12)
    assert left.IsNearlyEqualTo(RigidTransform(), 1e-12)
    np.testing.assert_array_equal(
        plant.GetPositions(context)[joint_position_indices(plant, model)], nominal_pose()
    )
    # With the indices kept by the caller: the same placement, bit for bit.
    kept, fresh = plant.CreateDefaultContext(), plant.CreateDefaultContext()
    q = mirror_pose(nominal_pose()) + 0.01
    X_WB = set_pose(
        plant, kept, q, "right", X_WS, position_indices=joint_position_indices(plant, model)
    )
    assert X_WB.IsExactlyEqualTo(set_pose(plant, fresh, q, "right", X_WS))
    np.testing.assert_array_equal(plant.GetPositions(kept), plant.GetPositions(fresh))


def test_torso_height_and_tilt_by_name_and_by_index(robot):
    from drake_manifold.humanoid.sim import torso_height_and_tilt

    plant, _, model, _, _ = robot
    context = plant.CreateDefaultContext()
    tilted = RigidTransform(RotationMatrix.MakeXRotation(0.2), [0.0, 0.0, 0.0])
    set_pose(plant, context, nominal_pose(), "left", tilted)
    torso = plant.GetBodyByName(M.TORSO_BODY, model)
    height, tilt = torso_height_and_tilt(plant, context, model)
    assert (height, tilt) == torso_height_and_tilt(plant, context, model, torso.index())
    expected = torso.EvalPoseInWorld(context)
    assert height == expected.translation()[2]
    cos_tilt = expected.rotation().matrix()[2, 2]
    assert tilt == pytest.approx(np.degrees(np.arccos(cos_tilt)), abs=1e-12)
    assert 0.0 < tilt < 90.0


def test_legs_apart_in_the_nominal_pose():
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    add_khr1hv(plant)
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    set_pose(plant, plant.GetMyMutableContextFromRoot(context), nominal_pose())
    query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
    inspector = query.inspector()
    distances = []
    for pair in query.ComputeSignedDistancePairwiseClosestPoints(0.1):
        names = [inspector.GetName(inspector.GetFrameId(g)) for g in (pair.id_A, pair.id_B)]
        # Only left-versus-right pairs remain after the within-leg collision filters.
        assert sorted(n.split("::")[-1].split("_")[0] for n in names) == ["left", "right"]
        distances.append(pair.distance)
    assert distances and min(distances) > 0.01


def _simulate_standing(duration_s: float, time_step: float = 1e-3) -> dict:
    """PD holding the nominal pose on the ground; torso height and tilt over time.

    "Start" is t = 0: the pose is placed so that the left sole frame is at the world
    origin and, the nominal pose having both soles level at the same height, both soles'
    contact spheres just touch the ground (zero penetration). No settling time is excluded.
    """
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step)
    plant.set_discrete_contact_approximation(DiscreteContactApproximation.kSap)
    model = add_khr1hv(plant)
    add_ground(plant)
    plant.Finalize()
    builder.ExportInput(plant.get_desired_state_input_port(model), "desired_state")
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    q0 = nominal_pose()
    set_pose(plant, plant_context, q0, "left", RigidTransform([0, 0.0375, 0]))
    diagram.get_input_port(0).FixValue(context, desired_state(plant, model, q0))
    torso = plant.GetBodyByName("torso", model)

    def sample():
        X = plant.EvalBodyPoseInWorld(plant_context, torso)
        tilt = np.arccos(np.clip(X.rotation().matrix()[2, 2], -1.0, 1.0))
        return X.translation()[2], np.degrees(tilt)

    z0, _ = sample()
    heights, tilts = [], []
    simulator.Initialize()
    for k in range(1, int(round(duration_s / 0.01)) + 1):
        simulator.AdvanceTo(k * 0.01)
        z, tilt = sample()
        heights.append(z)
        tilts.append(tilt)
    q = plant.GetPositions(plant_context)[joint_position_indices(plant, model)]
    return {
        "z0": z0,
        "drift": np.max(np.abs(np.array(heights) - z0)),
        "tilt_deg": max(tilts),
        "joint_error_deg": np.degrees(np.max(np.abs(q - q0))),
    }


def test_pd_stands_for_5_seconds():
    """5 s, time step 1e-3, SAP: torso within 5 mm of its t = 0 height, level within 2 deg.

    (Measured: drift about 0.3 mm, tilt about 0.2 deg, about 1 s of wall time.)
    """
    result = _simulate_standing(5.0)
    assert result["drift"] < 0.005, result
    assert result["tilt_deg"] < 2.0, result
    assert result["joint_error_deg"] < 1.0, result


def test_viewer_writes_a_static_page_and_runs_the_sliders(tmp_path):
    from pydrake.geometry import Meshcat

    from drake_manifold.visualization.meshcat import available_models, view_model

    assert {"khr1hv", "ground", "three_link_arm"} <= set(available_models())
    meshcat = Meshcat()
    path = view_model("khr1hv", html=tmp_path / "khr1hv.html", meshcat=meshcat)
    text = path.read_text()
    # The scene (geometry messages, base64-encoded) makes the page larger than the
    # empty Meshcat page.
    assert "<html" in text.lower() and len(text) > len(Meshcat().StaticHtml()) + 20_000
    # The slider loop runs (and returns) for a bounded wall time.
    assert view_model("khr1hv", duration_s=0.2, meshcat=meshcat) is None


def test_a_second_view_on_the_same_meshcat_finds_the_first_views_sliders_gone(tmp_path):
    # With the collector off the first view's diagram is not freed when it returns (a
    # reference cycle, or a collection that has not run yet): its sliders must still go.
    import gc

    from pydrake.geometry import Meshcat

    from drake_manifold.visualization.meshcat import view_model

    meshcat = Meshcat()
    gc.disable()
    try:
        view_model("three_link_arm", html=tmp_path / "arm.html", meshcat=meshcat)
        assert view_model("three_link_arm", duration_s=0.05, meshcat=meshcat) is None
    finally:
        gc.enable()


def test_pages_share_one_emptied_meshcat_per_thread_and_kind():
    # A Meshcat drawn into by a walk's diagram is never freed, so pages reuse one per thread
    # (one for recordings, one for still pages) instead of leaving a server per page.
    import threading

    from pydrake.geometry import Sphere

    from drake_manifold.visualization.meshcat import page_meshcat

    page = page_meshcat()
    page.SetObject("/drake/ball", Sphere(0.1))
    page.AddButton("Stop")
    assert page_meshcat() is page and not page.HasPath("/drake/ball")
    with pytest.raises(RuntimeError):
        page.GetButtonClicks("Stop")  # deleted with the page's other controls
    recording = page_meshcat(recording=True)
    assert recording is not page and page_meshcat(recording=True) is recording
    other = []
    thread = threading.Thread(target=lambda: other.append(id(page_meshcat())))
    thread.start()
    thread.join()
    assert other and other[0] != id(page)
