"""The KHR-1HV step planner on the shipped manifolds: touch-down, clearance, continuity,
optimality at a few via points, timing law, mirror symmetry and bad input.

Footholds are ``(dx, dy, psi)`` placed by fractions of the learnt box (the regions are read
from ``task_space``, never written here). ``python tests/test_step_planner.py`` rewrites
``tests/data/step_planner_reference.npz`` from the shipped planner (see
:func:`reference_arrays`)."""

from __future__ import annotations

import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from drake_manifold.errors import InputError, UnreachableGoalError
from drake_manifold.evaluation.bars import HUMANOID_BARS
from drake_manifold.humanoid.planning.step_planner import PhasePlan, StepPlan, StepPlanner
from drake_manifold.humanoid.robot.model import mirror_pose
from drake_manifold.humanoid.skills.programs import SwingSkill, WeightShiftSkill
from drake_manifold.humanoid.skills.task_space import (
    MIN_CLEARANCE,
    REACH_UPPER_LEFT,
    SWING_REGION_LEFT,
    YAW_LENGTH_M,
    foothold_region,
    mirror_task,
    region_for,
)
from drake_manifold.planning.manifold import OutsideSupportWarning

#: The learnt footholds ``(dx, dy, psi)`` (left stance).
BOX = foothold_region(SWING_REGION_LEFT, "swing")


def _at(*fractions: float) -> np.ndarray:
    """The left-stance foothold at ``fractions`` of the learnt box per axis (0 lower, 1
    upper; beyond them outside)."""
    return BOX.lower + np.array(fractions) * (BOX.upper - BOX.lower)


START = _at(0.62, 0.7, 0.65)  # turned inwards...
TARGET = _at(0.31, 0.3, 0.2)  # ...and outwards


@pytest.fixture(scope="module")
def planner():
    return StepPlanner.default()


@pytest.fixture(scope="module")
def skills():
    return {
        (kind, stance): cls(stance)
        for kind, cls in (("swing", SwingSkill), ("weight_shift", WeightShiftSkill))
        for stance in ("left", "right")
    }


def _mirror(foothold):
    return mirror_task(foothold, "foothold")


def _down(foothold):
    """The swing task value ``(px, py, 0, psi)`` of the sole down at ``foothold``."""
    return np.array([foothold[0], foothold[1], 0.0, foothold[2]])


@pytest.fixture(scope="module")
def plans(planner):
    out = {}
    for stance, start, target in (
        ("left", START, TARGET),
        ("right", _mirror(START), _mirror(TARGET)),
    ):
        q0 = planner.initial_pose(stance, start, 0.0)
        out[stance] = (q0, planner.plan_step(q0, stance, target))
    return out


def test_default_loads_the_shipped_models(planner):
    assert planner.n_via == 30 and planner.clearance == pytest.approx(0.022)
    for manifold in (planner.swing_manifold, planner.weight_shift_manifold):
        assert manifold.joint_dim == 19 and manifold.task_dim == 4
        assert manifold.model.n_components == 4
        assert manifold.metadata["selected"]["n_rbf"] in manifold.model.get_params().values()
    for stance in ("left", "right"):
        box, want = planner.footholds_range(stance), region_for(BOX, stance, "foothold")
        assert box.lower.shape == (3,)
        np.testing.assert_allclose(box.lower, want.lower)
        np.testing.assert_allclose(box.upper, want.upper)
    right = planner.footholds_range("right")
    assert right.lower[1] > 0 and right.lower[2] == -BOX.upper[2]


@pytest.mark.parametrize("stance", ["left", "right"])
def test_step_touches_down_at_the_target_with_clearance(plans, skills, stance):
    q0, plan = plans[stance]
    assert isinstance(plan, StepPlan) and plan.stance == stance
    target = TARGET if stance == "left" else _mirror(TARGET)
    for phase in plan.phases:
        assert isinstance(phase, PhasePlan) and phase.stance == stance
        assert phase.path.shape == (30, 19) and phase.task.shape == (30, 4)
        assert phase.planner_time_s > 0
    assert [p.name for p in plan.phases] == ["weight_shift", "swing"]
    # Touch-down: Drake's forward kinematics of the final pose against the target.
    final = skills["swing", stance].task_map(plan.final_pose)
    assert np.linalg.norm(final - _down(target)) <= HUMANOID_BARS["foothold_error_m_max"]
    assert np.linalg.norm(final - _down(target)) <= 1e-8  # in fact to the solver tolerance
    np.testing.assert_allclose(plan.target_foothold, target)
    np.testing.assert_allclose(plan.start_foothold, START if stance == "left" else _mirror(START))
    # Clearance: the swing sole rises at least 1.5 cm; it is down at both ends. It turns
    # from the start's yaw to the target's.
    sw = skills["swing", stance].task_map(plan.swing.path)
    z = sw[:, 2]
    assert z.max() >= MIN_CLEARANCE
    assert abs(z[0]) < 1e-6 and abs(z[-1]) < 1e-8
    assert sw[0, 3] == pytest.approx(plan.start_foothold[2], abs=1e-8)
    np.testing.assert_allclose(plan.swing.task, sw, atol=1e-10)
    # Weight shift: the other foot stays planted (and turned), the CoM moves onto the
    # stance foot.
    ws = skills["weight_shift", stance].task_map(plan.weight_shift.path)
    np.testing.assert_allclose(ws[:, :3], np.tile(ws[0, :3], (30, 1)), atol=1e-8)
    np.testing.assert_allclose(ws[0, :3], plan.start_foothold, atol=1e-8)
    # Ends: exactly the start pose (s = 0) and the swing's lift-off pose, whose CoM is over the
    # stance sole centre to the manifold's accuracy (micrometres: s within 1e-4).
    assert ws[0, 3] == pytest.approx(0.0, abs=1e-8) and ws[-1, 3] == pytest.approx(1.0, abs=1e-4)
    np.testing.assert_allclose(plan.weight_shift.task, ws, atol=1e-10)
    # Continuity: from the commanded pose, phases meeting exactly.
    np.testing.assert_array_equal(plan.weight_shift.path[0], q0)
    np.testing.assert_array_equal(plan.weight_shift.path[-1], plan.swing.path[0])
    steps = np.linalg.norm(np.diff(plan.path, axis=0), axis=1)
    assert steps.max() < 0.2  # rad per via point: no jumps


@pytest.mark.parametrize("stance", ["left", "right"])
def test_paths_lie_on_the_optimal_manifold(plans, skills, stance):
    """The optimiser at a few via points, warm-started from the planned pose: a loose bound
    (the evaluation measures the full RMSE against the paper's 0.12 / 0.06 degrees)."""
    _, plan = plans[stance]
    for phase in plan.phases:
        skill = skills[phase.name, stance]
        errors = []
        for i in (3, 12, 20, 27):
            result = skill.solve(phase.task[i], phase.path[i])
            assert result.success, result.status
            errors.append(phase.path[i] - result.q)
        rmse_deg = np.degrees(np.sqrt(np.mean(np.square(errors))))
        assert rmse_deg < 0.1, (phase.name, rmse_deg)


def test_right_stance_is_the_mirror_of_the_left(plans):
    (_, left), (_, right) = plans["left"], plans["right"]
    for a, b in zip(left.phases, right.phases, strict=True):
        np.testing.assert_allclose(b.path, mirror_pose(a.path), atol=1e-9)


def test_trajectory_passes_the_via_points_and_rests_at_the_phase_boundaries(plans):
    _, plan = plans["left"]
    traj = plan.trajectory(2.0, 0.8, 1.2)
    assert traj.rows() == 19 and traj.cols() == 1
    assert traj.start_time() == pytest.approx(2.0) and traj.end_time() == pytest.approx(4.0)
    np.testing.assert_allclose(traj.value(2.0).ravel(), plan.weight_shift.path[0], atol=1e-12)
    np.testing.assert_allclose(traj.value(2.8).ravel(), plan.swing.path[0], atol=1e-12)
    np.testing.assert_allclose(traj.value(4.0).ravel(), plan.final_pose, atol=1e-12)
    velocity = traj.derivative(1)
    for t in (2.0, 2.8, 4.0):
        assert np.abs(velocity.value(t)).max() < 1e-9
    mid = 2.8 + 1.2 * 10 / 29
    np.testing.assert_allclose(traj.value(mid).ravel(), plan.swing.path[10], atol=1e-12)
    with pytest.raises(InputError):
        plan.trajectory(0.0, 0.0, 1.0)


def test_initial_pose_is_on_the_weight_shift_manifold(planner, skills):
    for stance, foothold in (("left", START), ("right", _mirror(START))):
        for s in (0.0, 0.4, 1.0):
            q = planner.initial_pose(stance, foothold, s)
            x = skills["weight_shift", stance].task_map(q)
            np.testing.assert_allclose(x, [*foothold, s], atol=1e-8)
            truth = skills["weight_shift", stance].solve(x, q)
            assert np.degrees(np.abs(truth.q - q).max()) < 0.1
    np.testing.assert_allclose(
        planner.initial_pose("right", _mirror(START), 0.3),
        mirror_pose(planner.initial_pose("left", START, 0.3)),
        atol=1e-12,
    )


def test_chained_steps_alternate_stance_without_drift(planner, skills):
    q = planner.initial_pose("left", START, 0.0)
    targets = [TARGET, _mirror(_at(0.8, 0.5, 0.9)), _at(0.5, 0.9, 0.4)]
    for stance, target in zip(("left", "right", "left"), targets, strict=True):
        plan = planner.plan_step(q, stance, target)
        q = plan.final_pose
        x = skills["swing", stance].task_map(q)
        np.testing.assert_allclose(x, _down(target), atol=1e-8)
    # The final pose is the manifold's own pose of that touch-down: no accumulated error.
    truth = skills["swing", "left"].solve(_down(targets[-1]), q)
    assert np.degrees(np.sqrt(np.mean((truth.q - q) ** 2))) < 0.02


def test_planning_is_much_faster_than_the_optimiser(planner, plans, skills):
    """A loose ratio, measured side by side on the same step (the bar is 50x, measured by
    the benchmark over 50 steps)."""
    q0, plan = plans["left"]
    times = [planner.plan_step(q0, "left", TARGET).planner_time_s for _ in range(5)]
    start = time.perf_counter()
    for phase in plan.phases:
        skills[phase.name, "left"].solve_path(phase.task, q_init=phase.path[0])
    optimiser = time.perf_counter() - start
    assert optimiser / np.median(times) > 10.0


def test_bad_input(planner, plans):
    q0, _ = plans["left"]
    middle = _at(0.5, 0.5, 0.5)
    with pytest.raises(UnreachableGoalError, match="out of the robot's reach"):
        planner.plan_step(q0, "left", [0.3, middle[1]])
    with pytest.raises(UnreachableGoalError):
        planner.plan_step(q0, "left", [0.0, -middle[1]])  # the right foot left of the left one
    with pytest.raises(UnreachableGoalError, match=r"yaw 63\.0 deg.*yaw in \[-45, 45\] deg"):
        planner.plan_step(q0, "left", [0.0, middle[1], REACH_UPPER_LEFT[2] + np.radians(18.0)])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        plan = planner.plan_step(q0, "left", [BOX.upper[0] + 0.008, middle[1], 0.0])
    outside = [w.message for w in caught if isinstance(w.message, OutsideSupportWarning)]
    assert outside and outside[0].distance == pytest.approx(0.008)
    assert "8.0 mm outside" in str(outside[0]) and plan.warnings
    # A yaw beyond the learnt ones counts YAW_LENGTH_M per rad: 0.1 rad is 5 mm.
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        plan = planner.plan_step(q0, "left", [middle[0], middle[1], BOX.upper[2] + 0.1])
    outside = [w.message for w in caught if isinstance(w.message, OutsideSupportWarning)]
    assert outside and outside[0].distance == pytest.approx(0.1 * YAW_LENGTH_M)
    assert "5.0 mm outside" in str(outside[0]) and "yaw" in str(outside[0])
    # A (2,) target is a foothold with the soles parallel.
    flat = planner.plan_step(q0, "left", TARGET[:2])
    np.testing.assert_array_equal(flat.target_foothold, [*TARGET[:2], 0.0])
    with pytest.raises(InputError, match="NaN"):
        planner.plan_step(q0, "left", [np.nan, -0.08, 0.0])
    with pytest.raises(InputError, match="shape"):
        planner.plan_step(q0, "left", [0.0, -0.08, 0.0, 0.0])
    with pytest.raises(InputError, match="shape"):
        planner.plan_step(q0[:18], "left", TARGET)
    with pytest.raises(InputError, match="stance"):
        planner.plan_step(q0, "both", TARGET)
    with pytest.raises(InputError, match="both soles"):
        lifted = planner.plan_step(q0, "left", TARGET).swing.path[15]
        planner.plan_step(lifted, "left", TARGET)
    with pytest.raises(InputError):
        planner.initial_pose("left", START, 3.0)
    with pytest.raises(InputError):
        StepPlanner(planner.swing_manifold, planner.weight_shift_manifold, n_via=2)
    with pytest.raises(InputError):
        StepPlanner(planner.swing_manifold, planner.weight_shift_manifold, clearance=0.005)


def test_geodesic_swing_mode_plans_on_the_manifold(skills):
    """The paper's variant: geodesics on the learnt swing manifold through the anchored
    lift-off, apex and touch-down poses."""
    planner = StepPlanner.default(swing_mode="geodesic")
    q0 = planner.initial_pose("left", START, 0.0)
    plan = planner.plan_step(q0, "left", TARGET)
    skill = skills["swing", "left"]
    z = skill.task_map(plan.swing.path)[:, 2]
    assert z.max() >= MIN_CLEARANCE and z[1:-1].min() > 0.0  # lifted clear between the ends
    final = skill.task_map(plan.final_pose)
    assert np.linalg.norm(final - _down(TARGET)) <= 1e-8
    np.testing.assert_array_equal(plan.weight_shift.path[-1], plan.swing.path[0])
    errors = [
        plan.swing.path[i] - skill.solve(plan.swing.task[i], plan.swing.path[i]).q
        for i in (5, 14, 24)
    ]
    assert np.degrees(np.sqrt(np.mean(np.square(errors)))) < 0.05
    with pytest.raises(InputError, match="swing_mode must be one of"):
        StepPlanner.default(swing_mode="teleport")


def test_start_pose_off_the_manifold_warns_or_is_refused(planner):
    from drake_manifold.humanoid.planning.step_planner import PlanningError
    from drake_manifold.humanoid.robot.model import nominal_pose

    with pytest.warns(OutsideSupportWarning, match="rad from the learnt weight-shift manifold"):
        planner.plan_step(nominal_pose(), "left", TARGET)
    with pytest.raises(PlanningError, match="more than 0.2 rad"):
        planner.plan_step(np.zeros(19), "left", TARGET)


def test_far_extrapolation_is_refused(planner, plans):
    from drake_manifold.humanoid.planning.step_planner import PlanningError

    q0, _ = plans["left"]
    far = _at(0.5, 0.5, 0.5)
    far[1] = BOX.lower[1] - 0.03
    with pytest.raises(PlanningError, match="30.0 mm outside the learnt footholds"):
        planner.plan_step(q0, "left", far)
    turned = _at(0.5, 0.5, 0.5)
    turned[2] = BOX.lower[2] - 0.3  # 15 mm at the toe
    with pytest.raises(PlanningError, match="15.0 mm outside the learnt footholds"):
        planner.plan_step(q0, "left", turned)


# --- results unchanged by the planner's speed-ups ----------------------------------------

#: Steps ``(stance, start, target)`` (footholds ``(dx, dy, psi)``, stance-sole frame): between
#: the demos, at the learnt box's corners and beyond it (the chart's Taylor continuation).
REFERENCE_STEPS = (
    ("left", START, TARGET),
    ("right", _mirror(START), _mirror(TARGET)),
    ("left", _at(0, 0, 0), _at(1, 1, 1)),
    ("left", _at(0.5, 0.2, 0.5), _at(1.07, -0.4, 1.1)),
)
REFERENCE_FILE = Path(__file__).parent / "data" / "step_planner_reference.npz"


def reference_arrays() -> dict[str, np.ndarray]:
    """Every 4th via point of the shipped planner's steps :data:`REFERENCE_STEPS` (chart
    mode, and the first two with the anchors) and of a swing and a weight-shift re-plan
    from a disturbed pose mid phase. ``tests/data/step_planner_reference.npz`` holds them
    as the planner computed them on the shipped data, written by running this module
    (``python tests/test_step_planner.py``, one BLAS thread, the numpy kinematics): any
    later change of the planner that moves its plans shows against it."""
    from drake_manifold.humanoid.planning.reactive import replan_swing, replan_weight_shift
    from drake_manifold.utils import one_blas_thread

    out = {}
    with one_blas_thread(), warnings.catch_warnings():
        warnings.simplefilter("ignore", OutsideSupportWarning)
        for mode, steps in (("chart", REFERENCE_STEPS), ("anchors", REFERENCE_STEPS[:2])):
            planner = StepPlanner.default(mode)
            for i, (stance, start, target) in enumerate(steps):
                q0 = planner.initial_pose(stance, np.array(start), 0.0)
                plan = planner.plan_step(q0, stance, np.array(target))
                out[f"{mode}{i}_start"] = q0
                out[f"{mode}{i}_path"] = plan.path[::4]
                out[f"{mode}{i}_task"] = np.vstack([p.task for p in plan.phases])[::4]
                if mode == "anchors":
                    continue
                q_swing = plan.swing.path[15] + 0.01 * np.sin(np.arange(19))
                swing = replan_swing(planner, q_swing, stance, np.array(target), 15)
                out[f"{mode}{i}_replan_swing"] = swing.path[::2]
                q_shift = plan.weight_shift.path[15] + 0.01 * np.cos(np.arange(19))
                shift = replan_weight_shift(planner, q_shift, stance, plan.swing.path[0])
                out[f"{mode}{i}_replan_weight_shift"] = shift.path[::4]
    return out


@pytest.fixture
def numpy_kinematics():
    """The shared kinematics on its numpy path for one test (then as it was)."""
    from drake_manifold.humanoid.robot.kinematics import default_kinematics

    kinematics = default_kinematics()
    compiled = kinematics.compiled
    kinematics.compiled = False
    yield kinematics
    kinematics.compiled = compiled


def _assert_reference(actual: dict, joint_atol: float, task_atol: float) -> None:
    expected = np.load(REFERENCE_FILE)
    assert sorted(actual) == sorted(expected.files)
    for key in expected.files:
        atol = task_atol if key.endswith("_task") else joint_atol
        np.testing.assert_allclose(actual[key], expected[key], rtol=0, atol=atol, err_msg=key)


def test_the_planned_steps_and_replans_are_those_of_the_reference_planner(numpy_kinematics):
    """On the numpy kinematics, steps and re-plans planned now are those the planner
    planned before its speed-up (stored arrays): task values to 2e-9 (each plan meets its
    goals to the chord step's 1e-9) and joint angles to 5e-6 rad. The joint bound is the
    charts' fit on another processor: OpenBLAS picks its kernels by processor, the fit's
    dense Hermite solve (weights up to 1e7 that cancel) rounds differently, and the charts'
    poses move by up to 2.0e-6 rad (measured on an AMD EPYC with OpenBLAS's Haswell kernels
    against the machine the reference was planned on; on that machine, 1.4e-9 rad), an
    order below the planner's error against the optimiser (about 2e-5 rad)."""
    _assert_reference(reference_arrays(), 5e-6, 2e-9)


def test_the_compiled_kinematics_plan_the_numpy_steps_to_the_charts_rounding():
    """With the compiled kinematics (its values within ~1e-15 of numpy's, the charts'
    features within two ulps) the task values of every via point are numpy's to 2e-9 and
    the joint angles to 1e-6 rad: the charts' outputs move by up to ~4e-7 rad when a goal
    or a feature moves by an ulp (their flat Gaussians' weights cancel)."""
    from drake_manifold.humanoid.robot.kinematics import default_kinematics

    kinematics = default_kinematics()
    saved = kinematics.compiled
    try:
        kinematics.compiled = False
        slow = reference_arrays()
        kinematics.compiled = True
        fast = reference_arrays()
    finally:
        kinematics.compiled = saved
    assert sorted(fast) == sorted(slow)
    for key, value in slow.items():
        atol = 2e-9 if key.endswith("_task") else 1e-6
        np.testing.assert_allclose(fast[key], value, rtol=0, atol=atol, err_msg=key)


def test_the_reactive_replans_use_the_planners_public_phases_and_foothold_check(planner):
    """A re-planned target beyond the robot's reach is refused by the planner's own
    foothold check, and the re-plans place their via points on ``planner.phases``."""
    from drake_manifold.humanoid.planning.reactive import replan_swing

    assert set(planner.phases) == {"swing", "weight_shift"}
    with pytest.raises(UnreachableGoalError, match="re-planned target foothold"):
        planner.check_foothold(np.array([0.5, -0.08, 0.0]), "re-planned target", [])
    q0 = planner.initial_pose("left", START, 0.0)
    plan = planner.plan_step(q0, "left", TARGET)
    with pytest.raises(UnreachableGoalError, match="re-planned target"):
        replan_swing(planner, plan.swing.path[15], "left", np.array([0.5, -0.08, 0.0]))


def test_a_turned_swing_replan_lands_turned_and_mirrors(planner, skills):
    """A swing re-planned mid-air to a turned target touches down at its position and yaw,
    for both stances, the right stance the mirror of the left."""
    from drake_manifold.humanoid.planning.reactive import replan_swing

    q0 = planner.initial_pose("left", START, 0.0)
    plan = planner.plan_step(q0, "left", TARGET)
    new = _at(0.6, 0.4, 0.9)
    left = replan_swing(planner, plan.swing.path[12], "left", new)
    right = replan_swing(planner, mirror_pose(plan.swing.path[12]), "right", _mirror(new))
    assert left.task.shape == (30, 4) and left.measured_task.shape == (4,)
    np.testing.assert_allclose(left.task[-1], _down(new), atol=1e-9)
    np.testing.assert_allclose(
        skills["swing", "left"].task_map(left.path[-1]), _down(new), atol=1e-9
    )
    np.testing.assert_allclose(right.path, mirror_pose(left.path), atol=1e-9)
    np.testing.assert_allclose(right.task, mirror_task(left.task, "swing"), atol=1e-9)
    np.testing.assert_allclose(right.measured_task, mirror_task(left.measured_task, "swing"))


def _write_reference() -> None:
    """Rewrite :data:`REFERENCE_FILE` from the shipped planner, atomically (the numpy
    kinematics, as the reference test plans)."""
    import io

    from drake_manifold.humanoid.robot.kinematics import default_kinematics
    from drake_manifold.io.files import write_atomic_bytes

    default_kinematics().compiled = False
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **reference_arrays())
    print(write_atomic_bytes(REFERENCE_FILE, buffer.getvalue()))


if __name__ == "__main__":
    _write_reference()
