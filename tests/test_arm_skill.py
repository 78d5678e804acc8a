import logging

import numpy as np
import pytest

from drake_manifold.arm.skill import ThreeLinkArmSkill, tip_position
from drake_manifold.errors import InputError, OptimiserFailure, UnreachableGoalError


@pytest.fixture(scope="module")
def skill():
    return ThreeLinkArmSkill()


def test_closed_form_task_map_matches_plant_kinematics(skill):
    rng = np.random.default_rng(1)
    for q in rng.uniform(-np.pi, np.pi, size=(20, 3)):
        np.testing.assert_allclose(tip_position(q), skill.plant_task_map(q), atol=1e-12)


def test_task_jacobian_matches_finite_differences(skill):
    q = np.array([0.2, -0.7, 1.1])
    eps = 1e-6
    numeric = np.stack(
        [
            (skill.task_map(q + eps * e) - skill.task_map(q - eps * e)) / (2 * eps)
            for e in np.eye(3)
        ],
        axis=1,
    )
    np.testing.assert_allclose(skill.task_jacobian(q), numeric, atol=1e-8)


def test_batched_kinematics_equal_the_per_pose_ones(skill):
    Q = np.random.default_rng(2).uniform(-np.pi, np.pi, size=(9, 3))
    np.testing.assert_allclose(tip_position(Q), [tip_position(q) for q in Q], atol=1e-15)
    np.testing.assert_allclose(
        skill.task_jacobians(Q), [skill.task_jacobian(q) for q in Q], atol=1e-15
    )
    np.testing.assert_allclose(skill.cost_gradient(Q), 2.0 * (Q - skill.q_c), atol=0)


def test_optimiser_meets_the_goal_to_1e_8(skill):
    for x in skill.region.grid(4):
        result = skill.solve(x)
        assert result.success, result.status
        assert np.linalg.norm(skill.task_map(result.q) - x) < 1e-8
        assert np.all(result.q >= skill.joint_lower) and np.all(result.q <= skill.joint_upper)


def test_optimiser_is_optimal_against_restarts(skill):
    x = np.array([1.3, 0.9])
    best = skill.solve(x)
    rng = np.random.default_rng(0)
    for q0 in rng.uniform(-np.pi, np.pi, size=(8, 3)):
        other = skill.solve(x, q0)
        if other.success:
            assert other.cost >= best.cost - 1e-9


def test_unreachable_goal_is_refused(skill):
    with pytest.raises(UnreachableGoalError, match="out of the robot's reach"):
        skill.solve([3.5, 0.0])


@pytest.mark.parametrize(
    "goal, message",
    [([np.nan, 1.0], "NaN"), ([1.0, 1.0, 1.0], r"shape \(2,\)"), ("a", "numeric")],
)
def test_bad_goals_get_clear_errors(skill, goal, message):
    with pytest.raises(InputError, match=message):
        skill.solve(goal)


class _FlakySkill(ThreeLinkArmSkill):
    """The arm, with the solver made to fail above y = 1.5 m (to test failure reporting)."""

    def _solve(self, x, q_init):
        result = super()._solve(x, q_init)
        if x[1] > 1.5:
            result.success, result.status = False, "kIterationLimit (forced)"
        return result


def test_failed_demo_solves_are_reported_not_dropped():
    from drake_manifold.skills.demos import collect_demo_set, solve_goal_paths

    goals = [np.array([[1.0, 1.0], [1.0, 1.6], [1.0, 1.2]])]
    results = solve_goal_paths(_FlakySkill, goals, show_progress=False)
    demos = collect_demo_set(results, _FlakySkill())
    assert len(demos) == 2
    assert demos.failures == [
        {
            "goal": [1.0, 1.6],
            "status": "kIterationLimit (forced)",
            "solver": "snopt",
            "constraint_violation": pytest.approx(0.0, abs=1e-9),
            "trajectory": 0,
            "index": 1,
        }
    ]
    with pytest.raises(OptimiserFailure, match=r"goal \[1\.  1\.6\]"):
        results[0][1].raise_if_failed()


def test_task_map_checks_shapes(skill):
    with pytest.raises(InputError, match=r"shape \(3,\) or \(N, 3\)"):
        skill.task_map(np.zeros(5))
    with pytest.raises(InputError, match="one arm pose"):
        skill.task_jacobian(np.zeros((2, 3)))


def test_an_iteration_limited_fallback_is_recorded_not_printed(caplog):
    class Capped(ThreeLinkArmSkill):  # both solvers stop after one iteration
        ipopt_options = {"tol": 1e-14, "max_iter": 1}
        snopt_options = {"Major iterations limit": 1}

    skill = Capped(solver="ipopt")
    with caplog.at_level("WARNING", logger="drake"):
        result = skill.solve_program(np.array([1.2, 1.0]), np.array([2.0, -1.0, 0.5]))
    assert not result.success
    assert result.details["attempts"][0] == "ipopt: kIterationLimit (info 1)"
    assert not [r for r in caplog.records if "IPOPT terminated" in r.getMessage()]
    logging.getLogger("drake").warning("IPOPT terminated after exceeding the maximum, outside")
    assert any("outside" in r.getMessage() for r in caplog.records)  # only inside a solve
