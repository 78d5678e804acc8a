"""The walk's Drake systems: footsteps, the footstep source, the manifold step planner."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.trajectories import PiecewisePolynomial

from drake_manifold.errors import InputError
from drake_manifold.humanoid.planning.footsteps import (
    Footstep,
    FootstepSource,
    foothold_in_sole_frame,
    footsteps_from_targets,
    random_footsteps,
)
from drake_manifold.humanoid.robot.model import (
    JOINT_NAMES,
    actuator_joint_order,
    add_ground,
    add_khr1hv,
    desired_state,
    joint_position_indices,
    set_pose,
)
from drake_manifold.humanoid.skills.task_space import YAW_LENGTH_M
from drake_manifold.humanoid.systems.planner import (
    ManifoldStepPlanner,
    ServoDroopCompensation,
    target_in_sole_frame,
)
from drake_manifold.humanoid.systems.planner_state import PlannerState
from drake_manifold.humanoid.systems.reactive_control import (
    MIN_REPLAN_REMAINING_S,
    ReactiveController,
)

N = len(JOINT_NAMES)
#: Short phases for the logic tests: weight shift, swing, dwell, first step time (s).
_DURATIONS = dict(
    weight_shift_duration=0.4, swing_duration=0.6, dwell_duration=0.1, first_step_time=0.2
)


# --- a stand-in planner for the system's own logic (the library planner is tested below) --
@dataclass(frozen=True)
class _Phase:
    planner_time_s: float = 1e-4


@dataclass
class _Plan:
    q_start: np.ndarray
    target: np.ndarray
    stance: str
    planner_time_s: float = 2e-4
    weight_shift: _Phase = field(default_factory=_Phase)
    swing: _Phase = field(default_factory=_Phase)

    @property
    def final_pose(self) -> np.ndarray:
        return self.q_start + 0.1 * self.target[0] + 0.01

    def trajectory(self, start_time, weight_shift_duration, swing_duration):
        end = start_time + weight_shift_duration + swing_duration
        samples = np.column_stack([self.q_start, self.final_pose])
        return PiecewisePolynomial.FirstOrderHold([start_time, end], samples)


class _StubPlanner:
    """Records its calls; plans a straight line from q_start to final_pose."""

    def __init__(self):
        self.calls = []

    def footholds_range(self, stance):
        sign = 1.0 if stance == "left" else -1.0
        lo, hi = np.array([-0.03, -0.09 * sign, -0.2]), np.array([0.03, -0.07 * sign, 0.2])
        return np.minimum(lo, hi), np.maximum(lo, hi)

    def plan_step(self, q_start, stance, target):
        self.calls.append((np.array(q_start), stance, np.array(target)))
        return _Plan(np.array(q_start), np.array(target), stance)

    def initial_pose(self, stance, foothold, s=0.5):
        self.anchors = getattr(self, "anchors", []) + [(stance, np.array(foothold), s)]
        return np.full(N, 0.02) + foothold[0] + 0.001 * s


@pytest.fixture(scope="module")
def plant_and_model():
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(time_step=1e-3), builder)
    model = add_khr1hv(plant)
    add_ground(plant)
    plant.Finalize()
    return plant, model


def _state_with_sole_at(plant, model, q, stance, X_WS):
    ctx = plant.CreateDefaultContext()
    set_pose(plant, ctx, q, stance, X_WS, model=model)
    return plant.GetPositionsAndVelocities(ctx)


def _run_planner_alone(system, x_plant, footsteps, t_end):
    context = system.CreateDefaultContext()
    system.GetInputPort("plant_state").FixValue(context, x_plant)
    system.GetInputPort("footsteps").FixValue(context, tuple(footsteps))
    simulator = Simulator(system, context)
    simulator.AdvanceTo(t_end)
    return simulator, context


# --- footsteps ----------------------------------------------------------------------------
def test_footstep_validates_and_alternation_is_enforced():
    with pytest.raises(InputError):
        Footstep("middle", (0.0, 0.0))
    with pytest.raises(InputError):
        Footstep("left", (np.nan, 0.0))
    step = Footstep("left", np.array([0.01, -0.04]))
    assert step.swing == "right" and step.target == (0.01, -0.04)
    steps = footsteps_from_targets([(0.02, -0.04), (0.04, 0.04)], first_stance="left")
    assert [s.stance for s in steps] == ["left", "right"]
    with pytest.raises(InputError, match="alternates"):
        FootstepSource([Footstep("left", (0, 0)), Footstep("left", (0, 0))])
    with pytest.raises(InputError):
        footsteps_from_targets([])


def test_random_footsteps_are_seeded_in_range_and_go_forward():
    planner = _StubPlanner()
    kwargs = dict(stance_xy=(0.0, 0.04), other_xy=(0.0, -0.04), first_stance="left")
    a = random_footsteps(planner, 12, 7, **kwargs)
    b = random_footsteps(planner, 12, np.random.default_rng(7), **kwargs)
    c = random_footsteps(planner, 12, 8, **kwargs)
    assert a == b and a != c
    feet = {"left": np.array([0.0, 0.04, 0.0]), "right": np.array([0.0, -0.04, 0.0])}
    inset = 0.003 * np.array([1.0, 1.0, 1.0 / YAW_LENGTH_M])
    for k, step in enumerate(a):
        assert step.stance == ("left" if k % 2 == 0 else "right")
        # The foothold in the stance sole's frame (x along its heading), yaw relative.
        rel = foothold_in_sole_frame(feet[step.stance], step.pose)
        lo, hi = planner.footholds_range(step.stance)
        assert np.all(rel >= lo + inset - 1e-12) and np.all(rel <= hi - inset + 1e-12)
        assert rel[0] >= 0.0  # forward progress
        feet[step.swing] = step.pose
    assert feet["left"][0] > 0.05 and feet["right"][0] > 0.05
    assert len({s.heading for s in a}) > 1  # the walk turns


def test_footstep_source_outputs_the_footsteps():
    steps = footsteps_from_targets([(0.02, -0.04), (0.04, 0.04)])
    source = FootstepSource(steps)
    context = source.CreateDefaultContext()
    assert source.GetOutputPort("footsteps").Eval(context) == steps


def test_target_in_sole_frame_uses_the_sole_pose():
    X_WS = RigidTransform(RollPitchYaw(0, 0, np.pi / 2), [1.0, 2.0, 0.001])
    # A point 1 cm along world +x is 1 cm along the sole's -y (the sole faces world +y); a
    # swing sole facing world +x is turned -90 degrees from it, one facing -y +180.
    np.testing.assert_allclose(
        target_in_sole_frame(X_WS, [1.01, 2.0]), [0.0, -0.01, -np.pi / 2], atol=1e-12
    )
    np.testing.assert_allclose(
        target_in_sole_frame(X_WS, [1.0, 2.02], np.pi / 2 + 0.1), [0.02, 0.0, 0.1], atol=1e-12
    )
    assert target_in_sole_frame(X_WS, [1.0, 2.0], -np.pi / 2)[2] == pytest.approx(np.pi)


# --- the planner system (logic, with the stand-in planner) ---------------------------------
def test_planner_system_ports_and_prerequisites(plant_and_model):
    plant, model = plant_and_model
    system = ManifoldStepPlanner(
        step_planner=_StubPlanner(), plant=plant, model=model, q_initial=np.zeros(N)
    )
    assert system.GetInputPort("plant_state").size() == plant.num_multibody_states()
    assert system.GetOutputPort("desired_state").size() == 2 * N
    assert system.num_abstract_states() == 1
    # Narrow prerequisites: the output does not depend on the inputs (no algebraic loop).
    assert not system.HasDirectFeedthrough(0, 0)
    assert not system.HasDirectFeedthrough(1, 0)


def test_planner_system_replans_from_the_measured_stance_sole(plant_and_model):
    plant, model = plant_and_model
    stub = _StubPlanner()
    q0 = np.linspace(-0.1, 0.1, N)
    system = ManifoldStepPlanner(
        step_planner=stub, plant=plant, model=model, q_initial=q0, **_DURATIONS,
        compensate_droop=False, reanchor=False,
    )  # fmt: skip
    # The robot stands with its left sole yawed by 0.1 rad, 2 mm off the nominal spot.
    X_WS = RigidTransform(RollPitchYaw(0, 0, 0.1), [0.002, 0.041, 0.0])
    x = _state_with_sole_at(plant, model, q0, "left", X_WS)
    # The first swing sole lands turned 30 degrees in the world, the second 20.
    steps = footsteps_from_targets([(0.02, -0.04, 30.0), (0.04, 0.04, 20.0)])
    # Before the first step: hold q0.
    context = system.CreateDefaultContext()
    system.GetInputPort("plant_state").FixValue(context, x)
    perm = actuator_joint_order(plant, model)
    np.testing.assert_array_equal(
        system.GetOutputPort("desired_state").Eval(context), np.concatenate([q0[perm], 0 * q0])
    )
    _, context = _run_planner_alone(system, x, steps, 0.2 + 1.1 + 0.5)
    assert len(stub.calls) == 2
    q_start, stance, target = stub.calls[0]
    np.testing.assert_array_equal(q_start, q0)
    assert stance == "left"
    np.testing.assert_allclose(
        target, target_in_sole_frame(X_WS, steps[0].xy, steps[0].heading), atol=1e-12
    )
    # The yaw asked of the planner is relative to the measured (turned) stance sole.
    assert target[2] == pytest.approx(np.radians(30.0) - 0.1)
    # The second step starts from the first plan's final (commanded) pose, stance right,
    # the target expressed in the measured right sole.
    q_start, stance, target = stub.calls[1]
    first_final = _Plan(q0, stub.calls[0][2], "left").final_pose
    np.testing.assert_array_equal(q_start, first_final)
    assert stance == "right"
    X_WR = system.measured_sole_poses(x)["right"]
    np.testing.assert_allclose(
        target, target_in_sole_frame(X_WR, steps[1].xy, steps[1].heading), atol=1e-12
    )
    records = system.get_state(context).records
    assert records[1].target_heading_rad == pytest.approx(np.radians(20.0))
    np.testing.assert_allclose(records[1].target_in_stance, target, atol=1e-12)
    assert [r.step for r in records] == [0, 1]
    assert records[0].planning_time_s >= 0 and records[0].planner_time_s == 2e-4
    np.testing.assert_allclose(records[0].stance_sole_pose, [0.002, 0.041, 0.0, 0.1], atol=1e-12)


def test_the_weight_shift_task_measures_a_turned_other_sole(plant_and_model):
    """A double-support pose whose right hip is yawed: the task gives the right sole's
    yaw in the left sole's frame (the foothold's third entry), and s as before."""
    plant, model = plant_and_model
    system = ManifoldStepPlanner(
        step_planner=_StubPlanner(), plant=plant, model=model, q_initial=np.zeros(N)
    )
    q = np.zeros(N)
    q[JOINT_NAMES.index("right_hip_yaw")] = 0.2
    foothold, s = system.weight_shift_task(q, "left")
    ctx = plant.CreateDefaultContext()
    set_pose(plant, ctx, q, "left", model=model)
    soles = system.measured_sole_poses(plant.GetPositionsAndVelocities(ctx))
    X_SO = soles["left"].inverse() @ soles["right"]
    R = X_SO.rotation().matrix()
    assert foothold.shape == (3,) and abs(foothold[2]) > 0.1
    assert foothold[2] == pytest.approx(np.arctan2(R[1, 0], R[0, 0]), abs=1e-12)
    np.testing.assert_allclose(foothold[:2], X_SO.translation()[:2], atol=1e-12)
    assert 0.0 <= s <= 1.0


def test_planner_state_is_shared_by_copies_and_replaced_by_updates(plant_and_model):
    import copy

    plant, model = plant_and_model
    q0 = np.linspace(-0.1, 0.1, N)
    system = ManifoldStepPlanner(
        step_planner=_StubPlanner(), plant=plant, model=model, q_initial=q0, **_DURATIONS,
        compensate_droop=False, reanchor=False,
    )  # fmt: skip
    x = _state_with_sole_at(plant, model, q0, "left", RigidTransform([0.0, 0.04, 0.0]))
    steps = footsteps_from_targets([(0.02, -0.04)])
    initial = system.get_state(system.CreateDefaultContext())
    # Never mutated, so a copy (Drake's, at every unrestricted update) may share it.
    assert copy.deepcopy(initial) is initial
    _, context = _run_planner_alone(system, x, steps, 0.2 + 1.1)
    planned = system.get_state(context)
    assert planned is not initial and planned.step == 1 and initial.step == 0
    assert initial.plan is None and initial.records == ()


def test_planner_system_output_follows_the_plan_in_actuator_order(plant_and_model):
    plant, model = plant_and_model
    stub = _StubPlanner()
    q0 = np.linspace(-0.1, 0.1, N)
    system = ManifoldStepPlanner(
        step_planner=stub, plant=plant, model=model, q_initial=q0, weight_shift_duration=0.5,
        swing_duration=0.5, dwell_duration=0.2, first_step_time=0.3, compensate_droop=False,
    )  # fmt: skip
    x = _state_with_sole_at(plant, model, q0, "left", RigidTransform([0, 0.04, 0]))
    steps = footsteps_from_targets([(0.02, -0.04)])
    simulator, context = _run_planner_alone(system, x, steps, 0.3 + 1e-9)
    plan = _Plan(q0, stub.calls[0][2], "left")
    traj = plan.trajectory(0.3, 0.5, 0.5)
    perm = actuator_joint_order(plant, model)
    for t in (0.35, 0.8, 1.2):
        simulator.AdvanceTo(t)
        out = system.GetOutputPort("desired_state").Eval(context)
        q = traj.value(t).ravel()
        v = traj.EvalDerivative(t, 1).ravel()
        np.testing.assert_allclose(out, np.concatenate([q[perm], v[perm]]), atol=1e-12)
    # The dwell and after the last step: hold the final pose at rest.
    simulator.AdvanceTo(2.0)
    out = system.GetOutputPort("desired_state").Eval(context)
    np.testing.assert_allclose(out, desired_state(plant, model, plan.final_pose), atol=1e-12)
    # The boundary after the last step records the measured soles only.
    records = system.get_state(context).records
    assert records[-1].stance is None and set(records[-1].sole_positions) == {"left", "right"}


def test_the_desired_state_at_the_plant_steps_is_tabulated_once_per_plan(
    plant_and_model, monkeypatch
):
    """The plant evaluates the desired state at its step times k * time_step: there the
    output comes from a table made once per planner state, bit for bit the plan's value
    (trajectory, re-anchoring blend and servo offsets), without evaluating the plan per
    step; between step times it is evaluated directly."""
    from drake_manifold.humanoid.systems.planner import desired_joint_states

    plant, model = plant_and_model
    q0 = np.linspace(-0.1, 0.1, N)
    system = ManifoldStepPlanner(
        step_planner=_StubPlanner(), plant=plant, model=model, q_initial=q0,
        reanchor=True, **_DURATIONS,
    )  # fmt: skip
    x = _state_with_sole_at(plant, model, q0, "left", RigidTransform([0, 0.04, 0]))
    steps = footsteps_from_targets([(0.02, -0.04), (0.03, 0.04)])
    simulator, context = _run_planner_alone(system, x, steps, 0.2 + 1.1 + 1e-9)
    state = system.get_state(context)
    assert state.blend is not None and state.offset is not None
    calls = []
    exact = PlannerState.desired_joint_state
    monkeypatch.setattr(
        PlannerState, "desired_joint_state", lambda self, t: calls.append(t) or exact(self, t)
    )
    perm = actuator_joint_order(plant, model)
    dt = plant.time_step()
    grid = [k * dt for k in range(1301, 2400, 37)]
    for t in grid:
        simulator.AdvanceTo(t)
        q, v = exact(system.get_state(context), t)
        out = system.GetOutputPort("desired_state").Eval(context)
        assert np.array_equal(out, np.concatenate([q[perm], v[perm]]))
    assert calls == []
    simulator.AdvanceTo(grid[-1] + 0.4 * dt)
    system.GetOutputPort("desired_state").Eval(context)
    assert len(calls) == 1
    # The batch evaluation is bit for bit the evaluation at each time, in every part of a
    # step (held pose before it, blend, weight shift, swing, dwell).
    times = np.linspace(1.0, 2.6, 97)
    q, v = desired_joint_states(state, times)
    for i, t in enumerate(times):
        q_t, v_t = exact(state, t)
        assert np.array_equal(q[i], q_t) and np.array_equal(v[i], v_t)


def test_reanchoring_plans_from_the_manifold_pose_and_blends_continuously(plant_and_model):
    plant, model = plant_and_model
    stub = _StubPlanner()
    q0 = np.linspace(-0.1, 0.1, N)
    system = ManifoldStepPlanner(
        step_planner=stub, plant=plant, model=model, q_initial=q0, **_DURATIONS,
        compensate_droop=False, reanchor=True,
    )  # fmt: skip
    x = _state_with_sole_at(plant, model, q0, "left", RigidTransform([0, 0.04, 0]))
    steps = footsteps_from_targets([(0.02, -0.04), (0.04, 0.04)])
    t1 = system.step_start_time(1)
    simulator, context = _run_planner_alone(system, x, steps, t1 - 1e-3)
    q_commanded = system.desired_joint_state(system.get_state(context), t1)[0]
    simulator.AdvanceTo(t1 + 1e-9)
    # The first step plans from q0 itself; the second from the stub's manifold pose of the
    # commanded pose's weight-shift task (right stance).
    assert len(stub.anchors) == 1 and stub.anchors[0][0] == "right"
    foothold, s = system.weight_shift_task(q_commanded, "right")
    np.testing.assert_allclose(stub.anchors[0][1], foothold, atol=1e-12)
    assert stub.anchors[0][2] == pytest.approx(s)
    np.testing.assert_allclose(
        stub.calls[1][0], stub.initial_pose("right", foothold, s), atol=1e-12
    )
    state = system.get_state(context)
    assert state.records[1].reanchor_rad == pytest.approx(
        np.max(np.abs(q_commanded - stub.calls[1][0]))
    )
    # Continuous: at t_1 the command is still the previous pose, at rest ...
    q, v = system.desired_joint_state(state, t1)
    np.testing.assert_allclose(q, q_commanded, atol=1e-12)
    plan_v = state.velocity.value(t1).ravel()
    np.testing.assert_allclose(v, plan_v, atol=1e-12)
    # ... and from the end of the weight shift on, the plan alone.
    t_ws = t1 + 0.4
    q, _ = system.desired_joint_state(state, t_ws + 0.1)
    np.testing.assert_allclose(q, state.trajectory.value(t_ws + 0.1).ravel(), atol=1e-12)


# --- the reactive controller, on stand-ins (no plant) --------------------------------------
class _ConstantOffsets:
    def offsets(self, q, stance, support="single"):
        return np.full(N, 0.001 if support == "double" else 0.002)


def _reactive_setup(compensation=None):
    stub = _StubPlanner()
    tasks = []

    def weight_shift_task(q, stance):
        tasks.append((np.array(q), stance))
        return np.array([0.0, -0.08, 0.0]), 0.7

    controller = ReactiveController(
        step_planner=stub, weight_shift_duration=0.4, swing_duration=0.6,
        weight_shift_task=weight_shift_task, compensation=compensation,
    )  # fmt: skip
    q0 = np.linspace(-0.1, 0.1, N)
    target = np.array([0.0, -0.08, 0.1])  # the swing sole turned 0.1 rad
    plan = _Plan(q0, target, "left")
    traj = plan.trajectory(0.2, 0.4, 0.6)
    state = PlannerState(
        step=1, q_hold=plan.final_pose, offset_hold=np.zeros(N), trajectory=traj,
        velocity=traj.derivative(1), plan=plan, stance="left", step_start=0.2,
        target=target, planned_target=target,
    )  # fmt: skip
    return controller, stub, tasks, state


def test_reactive_controller_checks_only_within_a_phase():
    controller, _, _, state = _reactive_setup()
    assert controller.phase_at(PlannerState(0, np.zeros(N), np.zeros(N)), 0.5) is None
    assert controller.phase_at(state, 0.1) is None  # before the step
    assert controller.phase_at(state, 0.3) == "weight_shift"
    assert controller.phase_at(state, 0.6 - MIN_REPLAN_REMAINING_S / 2) is None
    assert controller.phase_at(state, 0.9) == "swing"
    assert controller.phase_at(state, 1.2 - MIN_REPLAN_REMAINING_S / 2) is None


def test_reactive_controller_keeps_a_plan_that_holds():
    controller, stub, _, state = _reactive_setup()
    q_planned, _ = state.planned_joint_state(0.3)
    assert (
        controller.react(state, 0.3, "weight_shift", q_planned, np.zeros(2), state.target[:2])
        is None
    )
    assert stub.calls == []


def test_reactive_controller_moves_the_foothold_toward_the_capture_point():
    controller, stub, tasks, state = _reactive_setup(_ConstantOffsets())
    t = 0.3
    q_measured, _ = state.planned_joint_state(t)
    cp = np.array([0.2, 0.0])  # far ahead of both soles
    new = controller.react(state, t, "weight_shift", q_measured, cp, state.target[:2])
    # A new foothold in the weight shift: the rest of the step re-planned from the
    # projection of the measured pose's weight-shift task, to the front of the learnt range.
    np.testing.assert_array_equal(tasks[0][0], q_measured)
    ((q_start, stance, target),) = stub.calls
    np.testing.assert_allclose(q_start, stub.initial_pose("left", np.array([0.0, -0.08, 0.0]), 0.7))
    assert stance == "left"
    # The capture step keeps the planned step's yaw (inside the learnt yaws).
    np.testing.assert_allclose(target, [0.03, -0.08, 0.1])
    np.testing.assert_allclose(new.target, [0.03, -0.08, 0.1])
    np.testing.assert_allclose(new.planned_target, state.target)  # the step's own stays
    (record,) = new.replans
    assert record.phase == "weight_shift" and record.reasons == ("capture_point",)
    assert record.deviation_rad == 0.0 and record.capture_outside_m > 0.0
    np.testing.assert_array_equal(record.capture_point_m, cp)
    assert record.remaining_s == pytest.approx(0.6 - t)
    # The servo offsets follow the new trajectory: the swing's at its end.
    np.testing.assert_allclose(new.offset_hold, np.full(N, 0.002))
    assert new.offset.end_time() == pytest.approx(new.trajectory.end_time())


def test_reactive_controller_clips_a_boundary_target_into_the_learnt_range():
    controller, _, _, _ = _reactive_setup()
    target, record = controller.boundary_target(2.0, 3, np.array([0.05, -0.08, 0.3]), "left")
    np.testing.assert_allclose(target, [0.03, -0.08, 0.2])  # the yaw clipped too
    assert record.phase == "boundary" and record.reasons == ("target_out_of_range",)
    np.testing.assert_allclose(record.target_before_m, [0.05, -0.08, 0.3])
    inside = np.array([0.01, -0.08, -0.1])
    assert controller.boundary_target(2.0, 3, inside, "left") == (inside, None)
    with pytest.raises(InputError, match="capture_margin"):
        ReactiveController(
            step_planner=_StubPlanner(), weight_shift_duration=0.4, swing_duration=0.6,
            weight_shift_task=lambda q, stance: (np.zeros(3), 0.5), capture_margin=0.1,
        )  # fmt: skip


# --- servo droop compensation -------------------------------------------------------------
def _hold_pose(q, stance, X_WS, compensate, support="double", duration=1.0):
    builder = DiagramBuilder()
    config = MultibodyPlantConfig(time_step=1e-3, discrete_contact_approximation="sap")
    plant, _ = AddMultibodyPlant(config, builder)
    model = add_khr1hv(plant)
    add_ground(plant)
    plant.Finalize()
    offsets = np.zeros(N)
    if compensate:
        comp = ServoDroopCompensation(plant, model)
        offsets = comp.offsets(q, stance, support)
    builder.ExportInput(plant.get_desired_state_input_port(model), "desired_state")
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    set_pose(plant, plant_context, q, stance, X_WS, model=model)
    diagram.get_input_port(0).FixValue(context, desired_state(plant, model, q + offsets))
    simulator.AdvanceTo(duration)
    measured = plant.GetPositions(plant_context)[joint_position_indices(plant, model)]
    return float(np.max(np.abs(measured - q)))


def test_droop_compensation_removes_most_of_the_servo_sag():
    from drake_manifold.humanoid.robot.model import nominal_pose

    q = nominal_pose()
    X_WS = RigidTransform([0, 0.0375, 0])
    sag = _hold_pose(q, "left", X_WS, compensate=False)
    compensated = _hold_pose(q, "left", X_WS, compensate=True)
    print(sag, compensated)
    assert sag > 2e-3  # the PD servos sag by milliradians under the weight
    assert compensated < 0.3 * sag


def test_droop_torques_are_a_static_equilibrium(plant_and_model):
    from drake_manifold.humanoid.robot.model import mirror_pose, nominal_pose

    plant, model = plant_and_model
    comp = ServoDroopCompensation(plant, model)
    q = nominal_pose()
    u_left = comp.torques(q, "left", "single")
    np.testing.assert_allclose(mirror_pose(u_left), comp.torques(q, "right", "single"), atol=1e-9)
    # Double support does not depend on which sole is called the stance, and the
    # symmetric pose gets symmetric torques.
    u = comp.torques(q, "left", "double")
    np.testing.assert_allclose(u, comp.torques(q, "right", "double"), atol=1e-9)
    np.testing.assert_allclose(mirror_pose(u), u, atol=1e-9)
    assert np.all(np.abs(u_left) < 1.0) and np.all(np.abs(u) < 1.0)  # within 1 N m
    with pytest.raises(InputError):
        comp.torques(q, "left", "triple")


# --- the planner system against the library planner ----------------------------------------
@pytest.fixture(scope="module")
def step_planner():
    from drake_manifold.humanoid.planning.step_planner import StepPlanner

    return StepPlanner.default()


def test_planner_system_gives_the_library_planners_output(plant_and_model, step_planner):
    plant, model = plant_and_model
    q0 = step_planner.initial_pose("left", np.array([0.005, -0.08]), 0.5)
    # The measured left sole is a little off and turned: the target is taken relative to it.
    X_WS = RigidTransform(RollPitchYaw(0, 0, 0.03), [0.004, 0.042, 0.0003])
    x = _state_with_sole_at(plant, model, q0, "left", X_WS)
    steps = footsteps_from_targets([(0.02, -0.038)], "left")
    durations = dict(weight_shift_duration=0.8, swing_duration=1.0, dwell_duration=0.2)
    perm = actuator_joint_order(plant, model)

    expected_target = target_in_sole_frame(X_WS, steps[0].xy)
    plan = step_planner.plan_step(q0, "left", expected_target)
    traj = plan.trajectory(0.3, 0.8, 1.0)
    times = (0.31, 0.55, 1.1, 1.6, 2.1, 2.4)

    # Without the servo offsets: the library plan, in actuator order. The target from the
    # measured sole differs from expected_target by rounding, and the planner's task
    # correction stops at 1e-9 (task units): the two plans agree to ~1e-8 rad, not to 1e-16.
    system = ManifoldStepPlanner(
        step_planner=step_planner, plant=plant, model=model, q_initial=q0, **durations,
        first_step_time=0.3, compensate_droop=False,
    )  # fmt: skip
    simulator, context = _run_planner_alone(system, x, steps, 0.3 + 1e-9)
    record = system.get_state(context).records[0]
    np.testing.assert_allclose(record.target_in_stance, expected_target, atol=1e-12)
    for t in times:
        simulator.AdvanceTo(t)
        out = system.GetOutputPort("desired_state").Eval(context)
        t_plan = min(t, traj.end_time())
        q = traj.value(t_plan).ravel()
        v = traj.EvalDerivative(t_plan, 1).ravel() if t <= traj.end_time() else 0 * q
        np.testing.assert_allclose(out[:19], q[perm], atol=1e-7)
        np.testing.assert_allclose(out[19:], v[perm], atol=1e-6)
    np.testing.assert_allclose(system.get_state(context).q_hold, plan.final_pose, atol=1e-7)

    # With them: the plan plus the static-torque offsets (double support in the weight
    # shift, single support from the lift-off on), at the offsets' sample times.
    system = ManifoldStepPlanner(
        step_planner=step_planner, plant=plant, model=model, q_initial=q0, **durations,
        first_step_time=0.3,
    )  # fmt: skip
    simulator, context = _run_planner_alone(system, x, steps, 0.3 + 1e-9)
    comp = ServoDroopCompensation(plant, model)
    t_sample = np.linspace(0.3, 1.1, system.offset_samples)[1]
    for t, support in ((t_sample, "double"), (1.1, "single"), (2.1, "single"), (2.4, "single")):
        simulator.AdvanceTo(t)
        out = system.GetOutputPort("desired_state").Eval(context)
        q = traj.value(min(t, traj.end_time())).ravel()
        expected = q + comp.offsets(q, "left", support)
        np.testing.assert_allclose(out[:19], expected[perm], atol=1e-7)


# --- the walk's plant and its parts -------------------------------------------------------
def test_the_walk_plant_uses_point_contact_and_computes_outputs_only_when_asked():
    """The walk's plant: point contact (the SDFs have no hydroelastic properties, so that is
    what Drake's default falls back to, without a hydroelastic query per step), output
    ports computed when evaluated, not sampled (and so computed) at every step, and a
    contact as stiff at 10 ms steps as at 1 ms."""
    from pydrake.multibody.plant import ContactModel

    from drake_manifold.humanoid.systems.diagram import AddWalkPlant

    builder = DiagramBuilder()
    plant, _, model = AddWalkPlant(builder=builder, time_step=0.01)
    assert plant.time_step() == 0.01
    assert plant.get_contact_model() == ContactModel.kPoint
    assert not plant.has_sampled_output_ports()
    # SAP's near-rigid threshold keeps the contact time scale of 1 ms steps (Drake's 1.0 at
    # 1 ms), unless given.
    assert plant.get_sap_near_rigid_threshold() == pytest.approx(0.1)
    for time_step, given, expected in ((1e-3, None, 1.0), (4e-3, None, 0.25), (0.01, 0.5, 0.5)):
        other, _, _ = AddWalkPlant(
            builder=DiagramBuilder(), time_step=time_step, near_rigid_threshold=given
        )
        assert other.get_sap_near_rigid_threshold() == pytest.approx(expected)
    # The contact results are still there when asked for: the straight-legged robot with
    # both soles 1 mm into the ground touches it with their eight corner spheres.
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyContextFromRoot(context)
    set_pose(plant, plant_context, np.zeros(N), "left", RigidTransform([0, 0.04, -1e-3]))
    contacts = plant.get_contact_results_output_port().Eval(plant_context)
    assert contacts.num_point_pair_contacts() == 8


def test_a_walk_without_pushes_has_no_push_source_and_one_with_pushes_has_one(step_planner):
    """A walk built with no pushes leaves the plant's force input unconnected (no Python
    source evaluated at every plant step); pushes add a push source; ``pushes=None``
    exports the input."""
    from drake_manifold.humanoid.systems.diagram import WalkStart, build_walk_diagram
    from drake_manifold.humanoid.systems.disturbances import Push

    start = WalkStart.default("left")
    steps = random_footsteps(step_planner, 1, 0, start.stance_xy, start.other_xy, "left")
    names = lambda diagram: {s.get_name() for s in diagram.GetSystems()}  # noqa: E731

    diagram, handles = build_walk_diagram(step_planner, steps, pushes=())
    assert handles.push_source is None and "push_source" not in names(diagram)
    assert diagram.num_input_ports() == 0
    diagram, handles = build_walk_diagram(step_planner, steps, pushes=[Push(0.5, (3.0, 0, 0))])
    assert handles.push_source is not None and "push_source" in names(diagram)
    diagram, handles = build_walk_diagram(step_planner, steps, pushes=None)
    assert handles.push_source is None
    assert diagram.GetInputPort("applied_spatial_force") is not None


# --- lifetimes: a built walk is freed with its last reference --------------------------------
def _drake_frees_python_systems() -> bool:
    """Whether this drake frees a diagram's Python ``LeafSystem`` once the diagram is gone
    (drake 1.51 never does; 1.58 does)."""
    import gc
    import weakref

    from pydrake.systems.framework import LeafSystem

    class Empty(LeafSystem):
        pass

    builder = DiagramBuilder()
    probe = weakref.ref(builder.AddSystem(Empty()))
    builder.Build()
    del builder
    gc.collect()
    return probe() is None


def test_weak_method_calls_through_and_keeps_nothing_alive():
    import gc
    import weakref

    from drake_manifold.utils import weak_method

    class Counter:
        def __init__(self):
            self.calls = []

        def add(self, *args):
            self.calls.append(args)
            return len(self.calls)

    counter = Counter()
    call = weak_method(counter.add)
    assert call(1, "a") == 1 and counter.calls == [(1, "a")]
    alive = weakref.ref(counter)
    del counter
    gc.collect()
    assert alive() is None
    with pytest.raises(ReferenceError, match="Counter.add"):
        call(2)


@pytest.mark.skipif(
    not _drake_frees_python_systems(), reason="this drake keeps every Python LeafSystem alive"
)
def test_a_built_reactive_walk_with_pushes_is_freed_with_its_diagram(step_planner):
    """No callback, frame or body held by the walk's Python systems keeps the diagram alive:
    walks run one after another in a process (campaigns) do not accumulate."""
    import gc
    import weakref

    from drake_manifold.humanoid.systems.diagram import WalkStart, build_walk_diagram
    from drake_manifold.humanoid.systems.disturbances import Push

    start = WalkStart.default("left")
    steps = random_footsteps(step_planner, 1, 0, start.stance_xy, start.other_xy, "left")
    diagram, handles = build_walk_diagram(
        step_planner, steps, pushes=[Push(0.4, (3.0, 0, 0))], reactive=True
    )
    simulator = Simulator(diagram)
    simulator.AdvanceTo(0.45)
    parts = [handles.planner, handles.footstep_source, handles.push_source, handles.plant]
    alive = [weakref.ref(part) for part in parts]
    del diagram, handles, simulator, parts
    gc.collect()
    assert [ref() is None for ref in alive] == [True] * 4
