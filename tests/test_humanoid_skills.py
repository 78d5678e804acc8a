"""The KHR-1HV swing and weight-shift skills: optimiser, constraints, smoothness, mirror."""

from __future__ import annotations

import json

import numpy as np
import pytest

from drake_manifold.errors import UnreachableGoalError
from drake_manifold.humanoid.robot.model import JOINT_NAMES, mirror_pose, nominal_pose
from drake_manifold.humanoid.skills.programs import (
    COM_SUPPORT_MARGIN_MIN,
    COM_TOL,
    FOOTHOLD_TOL,
    LEG_DISTANCE_MIN,
    SOLE_ANGLE_TOL,
    SwingSkill,
    WeightShiftSkill,
    constraint_violations,
)
from drake_manifold.humanoid.skills.task_space import mirror_goal


@pytest.fixture(scope="module")
def swing():
    return SwingSkill("left")


@pytest.fixture(scope="module")
def shift():
    return WeightShiftSkill("left")


def _assert_all_constraints(skill, result):
    assert result.success, result.status
    m = skill.check_constraints(result.q, result.goal)
    assert m == result.details["margins"]
    assert m["foothold_error_m"] <= FOOTHOLD_TOL
    assert m["com_error_m"] <= COM_TOL
    assert max(m["sole_tilt_rad"], m["sole_yaw_rad"]) <= SOLE_ANGLE_TOL
    assert m["com_support_margin_m"] >= COM_SUPPORT_MARGIN_MIN
    assert m["leg_distance_m"] >= LEG_DISTANCE_MIN - 1e-9
    assert m["joint_limit_margin_rad"] >= -1e-7
    assert constraint_violations(m)[1] == []


def test_interface(swing, shift):
    for skill in (swing, shift):
        assert skill.joint_names == JOINT_NAMES and skill.joint_dim == 19
        assert skill.task_dim == 3
        assert np.all(skill.joint_lower < nominal_pose())
        assert np.all(nominal_pose() < skill.joint_upper)
        json.dumps(skill.describe())
    assert swing.task_names == ("swing_x", "swing_y", "swing_z")
    assert shift.task_names == ("dx", "dy", "s")
    np.testing.assert_allclose(swing.region.lower, [-0.03, -0.09, 0.0])
    np.testing.assert_allclose(swing.region.upper, [0.03, -0.07, 0.03])
    np.testing.assert_allclose(shift.region.lower, [-0.03, -0.09, 0.0])
    np.testing.assert_allclose(shift.region.upper, [0.03, -0.07, 1.0])
    right = SwingSkill("right")
    np.testing.assert_allclose(right.region.lower, [-0.03, 0.07, 0.0])
    np.testing.assert_allclose(right.region.upper, [0.03, 0.09, 0.03])


def test_every_goal_on_a_grid_of_the_region_solves_within_all_constraints(swing, shift):
    for skill in (swing, shift):
        times = []
        for x in skill.region.grid(3):
            result = skill.solve(x)
            _assert_all_constraints(skill, result)
            np.testing.assert_allclose(skill.task_map(result.q), x, atol=1e-6)
            times.append((result.solver_time_s, result.solve_time_s))
        # Cold starts from the nominal crouch (about 5 ms here): the solver's share of each
        # call is measured and can only be a part of it.
        assert all(0 < solver <= whole for solver, whole in times)


def test_task_map_and_jacobian_match_finite_differences(swing, shift):
    rng = np.random.default_rng(3)
    for skill in (swing, shift, SwingSkill("right"), WeightShiftSkill("right")):
        x = skill.region.sample(rng, 1)[0]
        q = skill.solve(x).q + rng.normal(0, 0.02, 19)
        jacobian = skill.task_jacobian(q)
        assert jacobian.shape == (3, 19)
        eps = 1e-6
        numeric = np.column_stack(
            [
                (skill.task_map(q + eps * e) - skill.task_map(q - eps * e)) / (2 * eps)
                for e in np.eye(19)
            ]
        )
        np.testing.assert_allclose(jacobian, numeric, atol=1e-8)
        batch = np.stack([q, q + 0.01])
        mapped = skill.task_map(batch)
        assert mapped.shape == (2, 3)
        np.testing.assert_allclose(mapped[0], skill.task_map(q), atol=1e-15)


def test_phases_meet_at_touch_down_and_lift_off(swing, shift):
    """swing(dx, dy, 0) and weight shift(dx, dy, s=1) are the same pose (to 1e-3 rad).

    Lift-off: the weight shift ends at the start foothold, where the swing begins;
    touch-down: the swing ends at the goal foothold, the pose from which the next weight
    shift (of the other stance) starts. Each solved independently, cold or warm.
    """
    rng = np.random.default_rng(4)
    for dx, dy in rng.uniform([-0.03, -0.09], [0.03, -0.07], size=(4, 2)):
        lift_off = shift.solve([dx, dy, 1.0])
        swing_start = swing.solve([dx, dy, 0.0])
        swing_warm = swing.solve([dx, dy, 0.0], q_init=swing.solve([dx, dy, 0.02]).q)
        for result in (lift_off, swing_start, swing_warm):
            assert result.success
        assert np.max(np.abs(lift_off.q - swing_start.q)) < 1e-6
        assert np.max(np.abs(lift_off.q - swing_warm.q)) < 1e-6
        assert lift_off.cost == pytest.approx(swing_start.cost, rel=1e-9)


def test_optimal_pose_is_a_smooth_function_of_the_goal(swing, shift):
    """Fine sweeps along each task axis: consecutive poses change by an amount proportional
    to the goal step (no jumps), the second differences stay small (no kinks), and a cold
    start lands on the same pose as the warm-started sweep (one solution branch)."""
    for skill in (swing, shift):
        centre = 0.5 * (skill.region.lower + skill.region.upper)
        for axis in range(3):
            goals = np.repeat(centre[None], 41, axis=0)
            goals[:, axis] = np.linspace(skill.region.lower[axis], skill.region.upper[axis], 41)
            path = skill.solve_path(goals)
            assert all(r.success for r in path)
            q = np.array([r.q for r in path])
            steps = np.linalg.norm(np.diff(q, axis=0), axis=1)
            assert steps.max() < 2.0 * np.median(steps), (skill.name, axis)
            assert steps.max() < 0.05  # rad per goal step (0.5-1.5 mm or 0.025 in s)
            second = np.linalg.norm(np.diff(q, 2, axis=0), axis=1)
            assert second.max() < 0.25 * steps.max(), (skill.name, axis)
            for k in (0, 20, 40):
                cold = skill.solve(goals[k])
                assert np.max(np.abs(cold.q - q[k])) < 1e-6


def test_right_stance_is_the_mirror_image(swing, shift):
    for left, right, x in [
        (swing, SwingSkill("right"), np.array([0.012, -0.081, 0.017])),
        (shift, WeightShiftSkill("right"), np.array([-0.02, -0.075, 0.3])),
    ]:
        a = left.solve(x)
        b = right.solve(mirror_goal(x))
        _assert_all_constraints(right, b)
        np.testing.assert_allclose(b.q, mirror_pose(a.q), atol=1e-12)
        np.testing.assert_allclose(right.task_map(b.q), mirror_goal(x), atol=1e-9)
        assert right.name.endswith("right_stance")


def test_weight_shift_moves_the_com_between_the_sole_centres(shift):
    x_other = np.array([0.02, -0.08])
    for s in (0.0, 0.5, 1.0):
        result = shift.solve([*x_other, s])
        _assert_all_constraints(shift, result)
        kin = shift.program.relative_kinematics(result.q, "left")
        np.testing.assert_allclose(kin["com"][:2], (1 - s) * x_other, atol=1e-9)
        np.testing.assert_allclose(kin["X_SO"].translation(), [*x_other, 0.0], atol=1e-9)


def test_unreachable_goals_raise_and_infeasible_goals_report_their_constraint(swing, shift):
    with pytest.raises(UnreachableGoalError):
        swing.solve([0.3, -0.08, 0.0])
    with pytest.raises(UnreachableGoalError):
        shift.solve([0.0, -0.08, 3.0])
    with pytest.raises(UnreachableGoalError):
        swing.solve([0.0, 0.08, 0.0])  # the right foot cannot swing to the left of the left
    # Within reach but the soles would overlap: no pose keeps the legs 5 mm apart and the
    # sole at the goal. The status names the solver outcome and the constraints the last
    # iterate violates (which ones depends on where the solver gave up).
    result = swing.solve([0.0, -0.058, 0.0])
    assert not result.success
    assert "solver" in result.status and "violated: " in result.status
    assert result.constraint_violation > 0


def test_check_constraints_reports_margins_of_any_pose(swing):
    margins = swing.check_constraints(nominal_pose(), [0.0, -0.075, 0.0])
    assert set(margins) == {
        "sole_tilt_rad",
        "sole_yaw_rad",
        "foothold_error_m",
        "com_error_m",
        "com_support_margin_m",
        "leg_distance_m",
        "joint_limit_margin_rad",
    }
    # The nominal crouch has both soles flat at 75 mm, but its CoM sits between the feet,
    # not over the stance sole: the CoM constraint is violated, the others hold.
    assert margins["foothold_error_m"] < 1e-12 and margins["sole_tilt_rad"] < 1e-12
    assert margins["com_error_m"] > 0.03
    assert constraint_violations(margins)[1] == ["CoM position", "CoM support margin"]
