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
from drake_manifold.humanoid.skills.task_space import (
    REACH_LOWER_LEFT,
    REACH_UPPER_LEFT,
    SWING_REGION_LEFT,
    TASK_NAMES,
    WEIGHT_SHIFT_REGION_LEFT,
    mirror_goal,
    mirror_region,
)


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
        assert skill.task_dim == 4
        assert np.all(skill.joint_lower < nominal_pose())
        assert np.all(nominal_pose() < skill.joint_upper)
        json.dumps(skill.describe())
    assert swing.task_names == TASK_NAMES["swing"] == ("swing_x", "swing_y", "swing_z", "swing_yaw")
    assert shift.task_names == TASK_NAMES["weight_shift"] == ("dx", "dy", "yaw", "s")
    np.testing.assert_array_equal(swing.region.lower, SWING_REGION_LEFT.lower)
    np.testing.assert_array_equal(shift.region.upper, WEIGHT_SHIFT_REGION_LEFT.upper)
    right = SwingSkill("right")
    mirrored = mirror_region(SWING_REGION_LEFT, "swing")
    np.testing.assert_array_equal(right.region.lower, mirrored.lower)
    np.testing.assert_array_equal(right.region.upper, mirrored.upper)
    assert right.region.lower[3] == -SWING_REGION_LEFT.upper[3] < 0.0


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
        assert jacobian.shape == (4, 19)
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
        assert mapped.shape == (2, 4)
        np.testing.assert_allclose(mapped[0], skill.task_map(q), atol=1e-15)


def test_phases_meet_at_touch_down_and_lift_off(swing, shift):
    """swing(dx, dy, 0, psi) and weight shift(dx, dy, psi, s=1) are the same program, so
    the same pose (to 1e-6 rad), also with the sole turned.

    Lift-off: the weight shift ends at the start foothold, where the swing begins;
    touch-down: the swing ends at the goal foothold, the pose from which the next weight
    shift (of the other stance) starts. Each solved independently, cold or warm.
    """
    rng = np.random.default_rng(4)
    lo, hi = SWING_REGION_LEFT.lower, SWING_REGION_LEFT.upper
    footholds = rng.uniform(lo[[0, 1, 3]], hi[[0, 1, 3]], size=(4, 3))
    footholds[0, 2] = hi[3]  # the most turned sole of the region, both ways
    footholds[1, 2] = lo[3]
    for dx, dy, psi in footholds:
        lift_off = shift.solve([dx, dy, psi, 1.0])
        swing_start = swing.solve([dx, dy, 0.0, psi])
        swing_warm = swing.solve([dx, dy, 0.0, psi], q_init=swing.solve([dx, dy, 0.02, psi]).q)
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
        for axis in range(4):
            goals = np.repeat(centre[None], 41, axis=0)
            goals[:, axis] = np.linspace(skill.region.lower[axis], skill.region.upper[axis], 41)
            path = skill.solve_path(goals)
            assert all(r.success for r in path)
            q = np.array([r.q for r in path])
            steps = np.linalg.norm(np.diff(q, axis=0), axis=1)
            assert steps.max() < 2.0 * np.median(steps), (skill.name, axis)
            # The pose's rate of change along the axis (rad per task unit): at most 50 rad/m,
            # 3 rad/rad of yaw and 3 rad per unit of s (measured: 39, 1.3 and 2.1).
            name = skill.task_names[axis]
            limit = 3.0 if name in ("yaw", "swing_yaw", "s") else 50.0
            rate = steps.max() / (goals[1, axis] - goals[0, axis])
            assert rate < limit, (skill.name, name, rate)
            second = np.linalg.norm(np.diff(q, 2, axis=0), axis=1)
            assert second.max() < 0.25 * steps.max(), (skill.name, axis)
            for k in (0, 20, 40):
                cold = skill.solve(goals[k])
                assert np.max(np.abs(cold.q - q[k])) < 1e-6


def test_right_stance_is_the_mirror_image_of_a_turned_step(swing, shift):
    """A right-stance goal with y and the yaw negated solves to the mirrored pose of the
    left-stance goal, and its task map reads the mirrored goal (the yaw negated too)."""
    for left, right, kind, x in [
        (swing, SwingSkill("right"), "swing", np.array([0.012, -0.085, 0.017, 0.15])),
        (shift, WeightShiftSkill("right"), "weight_shift", np.array([-0.02, -0.083, -0.1, 0.3])),
    ]:
        a = left.solve(x)
        mirrored = mirror_goal(x, kind)
        assert (
            mirrored[1] == -x[1]
            and mirrored[right.task_names.index("swing_yaw" if kind == "swing" else "yaw")]
            == -x[3 if kind == "swing" else 2]
        )
        b = right.solve(mirrored)
        _assert_all_constraints(right, b)
        np.testing.assert_allclose(b.q, mirror_pose(a.q), atol=1e-12)
        np.testing.assert_allclose(right.task_map(b.q), mirrored, atol=1e-9)
        np.testing.assert_allclose(left.task_map(a.q), x, atol=1e-9)
        assert right.name.endswith("right_stance")


def test_weight_shift_moves_the_com_between_the_sole_centres(shift):
    x_other = np.array([0.02, -0.085])
    psi = 0.8 * WEIGHT_SHIFT_REGION_LEFT.upper[2]
    for s in (0.0, 0.5, 1.0):
        result = shift.solve([*x_other, psi, s])
        _assert_all_constraints(shift, result)
        kin = shift.program.relative_kinematics(result.q, "left")
        np.testing.assert_allclose(kin["com"][:2], (1 - s) * x_other, atol=1e-9)
        np.testing.assert_allclose(kin["X_SO"].translation(), [*x_other, 0.0], atol=1e-9)
        R = kin["X_SO"].rotation().matrix()
        assert np.arctan2(R[1, 0], R[0, 0]) == pytest.approx(psi, abs=1e-6)


def test_unreachable_goals_raise_and_infeasible_goals_report_their_constraint(swing, shift):
    with pytest.raises(UnreachableGoalError):
        swing.solve([0.3, -0.08, 0.0, 0.0])
    with pytest.raises(UnreachableGoalError):
        shift.solve([0.0, -0.08, 0.0, 3.0])
    with pytest.raises(UnreachableGoalError):
        swing.solve([0.0, 0.08, 0.0, 0.0])  # the right foot cannot swing to the left of the left
    with pytest.raises(UnreachableGoalError):  # turned beyond the reach box's yaw
        swing.solve([0.0, -0.085, 0.0, REACH_UPPER_LEFT[2] + 0.1])
    with pytest.raises(UnreachableGoalError):
        shift.solve([0.0, -0.085, REACH_LOWER_LEFT[2] - 0.1, 0.5])
    # Within reach but the soles would overlap: no pose keeps the legs 5 mm apart and the
    # sole at the goal. The status names the solver outcome and the constraints the last
    # iterate violates (which ones depends on where the solver gave up).
    result = swing.solve([0.0, -0.058, 0.0, 0.0])
    assert not result.success
    assert "solver" in result.status and "violated: " in result.status
    assert result.constraint_violation > 0


def test_check_constraints_reports_margins_of_any_pose(swing):
    margins = swing.check_constraints(nominal_pose(), [0.0, -0.075, 0.0, 0.0])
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


def test_check_constraints_measures_the_yaw_against_the_goals(swing):
    """A pose with parallel soles meets a yaw-0 goal and misses a turned goal by its yaw."""
    q = swing.solve([0.0, -0.085, 0.0, 0.0]).q
    assert swing.check_constraints(q, [0.0, -0.085, 0.0, 0.0])["sole_yaw_rad"] < 1e-6
    turned = swing.check_constraints(q, [0.0, -0.085, 0.0, 0.1])
    assert turned["sole_yaw_rad"] == pytest.approx(0.1, abs=1e-6)
    assert "sole orientation" in constraint_violations(turned)[1]
