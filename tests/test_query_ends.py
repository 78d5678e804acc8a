"""A query's end poses are the better of the optimiser's cold solve and its solve continued
from the other end (``query_end_poses``), so that a cold solve stuck in a worse local
optimum does not hand the planner an end its ground truth never reaches."""

import numpy as np
import pytest

from drake_manifold.errors import OptimiserFailure
from drake_manifold.evaluation import EvaluationSettings, query_end_poses, query_goals
from drake_manifold.skills.skill import OptimalPose


class _TwoBranches:
    """A 1-D stub optimiser with two local optima at every goal, ``q = x`` (cost 1) and
    ``q = x + 10`` (cost ``2 + x``): warm starts stay on their branch; cold solves land on
    the first one below ``x = 0.5`` and on the second above it (or fail, ``fail_cold``)."""

    def __init__(self, fail_cold: bool = False):
        self.fail_cold = fail_cold

    def solve(self, x, q_init=None):
        x = float(np.asarray(x)[0])
        second = x > 0.5 if q_init is None else float(q_init[0]) - x > 5.0
        success = not (self.fail_cold and q_init is None)
        q, cost = (x + 10.0, 2.0 + x) if second else (x, 1.0)
        return OptimalPose(
            np.array([x]), np.array([q]), success, "stub", "ok" if success else "failed",
            cost, 0.0, 0.0, solver_time_s=0.0,
        )  # fmt: skip


def test_a_cold_end_in_a_worse_optimum_is_replaced_by_the_continued_one():
    q_start, q_end = query_end_poses(_TwoBranches(), np.array([0.2]), np.array([0.8]))
    assert q_start[0] == 0.2  # its cold solve is the better optimum: kept
    assert q_end[0] == 0.8  # cold: 10.8 at cost 2.8; continued from the start: cost 1


def test_ends_on_one_branch_keep_their_cold_poses():
    q_start, q_end = query_end_poses(_TwoBranches(), np.array([0.1]), np.array([0.3]))
    assert (q_start[0], q_end[0]) == (0.1, 0.3)


def test_a_failed_cold_end_is_an_optimiser_failure():
    with pytest.raises(OptimiserFailure, match="failed"):
        query_end_poses(_TwoBranches(fail_cold=True), np.array([0.1]), np.array([0.3]))


def test_the_4_link_arms_query_between_two_branches_ends_on_the_continued_one():
    from test_user_creases import PartFoldedFourLink

    skill = PartFoldedFourLink()
    # Seed 2's 23rd extrapolation query: its cold end pose lies on another branch.
    settings = EvaluationSettings(trials=4, trajectories=50)
    x_start, x_end = query_goals(skill, settings, 2, "extrap")[22]
    cold = skill.solve(x_end)
    q_start, q_end = query_end_poses(skill, x_start, x_end)
    continued = skill.solve(x_end, q_start)
    assert continued.cost < cold.cost - 0.5  # 7.32 against 8.00
    np.testing.assert_array_equal(q_end, continued.q)
    assert np.linalg.norm(cold.q - q_end) > 1.0
    np.testing.assert_array_equal(q_start, skill.solve(x_start).q)
