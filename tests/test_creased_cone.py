"""A creased manifold of a nonlinear inequality: the 7-DoF arm's hand kept within 0.55 rad
of pointing down (``arm7_skill.SevenDofConeReach``, binding on about half the box), with a
sensitivity chart on each face."""

import copy

import numpy as np
import pytest
from arm7_skill import SevenDofConeReach

from drake_manifold import CreasedManifold, LearnSettings, learn_creased, make_demos
from drake_manifold.errors import InputError
from drake_manifold.learning.sensitivities import demo_sensitivities
from drake_manifold.planning.creases import CHART_MARGIN_TOL, path_violation, pose_active_sets

SMALL = LearnSettings(
    n_rbf_grid=(20,), reg_grid=(1e-3,), rbf_scale_grid=(8.0,), n_restarts=1, n_via=30
)


@pytest.fixture(scope="module")
def cone():
    skill = SevenDofConeReach()
    demos = make_demos(skill, grid=6, show_progress=False)
    return skill, demos, learn_creased(demos, skill, SMALL)


def test_both_faces_plan_on_their_sensitivity_charts(cone):
    _, _, manifold = cone
    assert set(manifold.face_charts) == {(), ("hand_down",)}
    for entry in manifold.metadata["face_charts"]:
        assert entry["planner"] == "chart" and entry["chart_failed"] == 0
        assert entry["chart_rmse_rad"] < 0.1 * entry["lsml_rmse_rad"]


def test_a_bent_crossing_path_keeps_each_via_point_on_its_optimum_s_face(cone):
    """The geodesic from this start to this end crosses the switching surface away from
    the crease point on the straight task line: its via points there lie on the other
    face, and are planned there."""
    skill, _, manifold = cone
    q_start, q_end = (
        skill.solve(np.array(x)).raise_if_failed().q
        for x in ([0.931, -0.054, 0.775], [0.611, 0.152, 0.769])
    )
    path = manifold.plan(q_start, q_end)
    assert path.converged and path.crossings
    goals = skill.task_map(path.path)
    optimal = np.array([skill.solve(x, q, precise=True).q for x, q in zip(goals, path.path)])
    assert manifold.pose_charts(path.path) == pose_active_sets(skill, optimal)
    assert np.abs(path.path - optimal).max() < 1e-3
    assert path_violation(skill, path.path) <= 1e-9


def test_sensitivities_at_a_demo_beside_a_crease_stay_on_its_face(cone):
    """A demo just inside the free face: a central difference would mix the cone face's
    slope into its sensitivity; the one-sided difference from the free side is the free
    face's own."""
    skill, _, manifold = cone
    goals = np.array([[0.931, -0.054, 0.775], [0.611, 0.152, 0.769]])
    path = manifold.plan(*(skill.solve(x).q for x in goals))
    crossing = path.crossings[0]
    # A pose a hair onto the free side of the crease, along the query line (6e-5 m: the
    # cone's margin grows by 0.03 rad/m there, past its 1e-6 active tolerance; the
    # difference step, 1e-4 m, reaches back across the crease).
    free_end = goals[path.charts.index(())]
    direction = (free_end - crossing.x) / np.linalg.norm(free_end - crossing.x)
    x = crossing.x + 6e-5 * direction
    pose = skill.solve(x, crossing.q, precise=True).raise_if_failed()
    assert pose_active_sets(skill, pose.q[None]) == [()]
    from drake_manifold.skills.demos import DemoSet

    demo = DemoSet(pose.q[None], x[None], np.zeros(1, dtype=int))
    sensitivity = demo_sensitivities(skill, demo)[0]
    reference = manifold.face_charts[()]
    tangent = reference.chart_poses(reference.chart_coordinates(x[None]), jacobian=True)[1][0]
    tangent = tangent / reference.x_scale_
    assert np.abs(sensitivity - tangent).max() < 0.02 * np.abs(tangent).max()


def test_via_points_away_from_the_crease_keep_their_chart_poses(cone):
    """With a finite band only the via points near the crease are moved to their face's
    optimum; by default (an infinite band) every one is, and the two paths differ only
    where the chart's poses were kept, by the chart's error."""
    skill, _, manifold = cone
    q_start, q_end = (
        skill.solve(np.array(x)).raise_if_failed().q
        for x in ([0.95, 0.25, 0.6], [0.611, 0.152, 0.769])
    )
    assert manifold.crease_band == np.inf
    everywhere = manifold.plan(q_start, q_end)
    band = copy.copy(manifold)
    band.crease_band = 1.5
    banded = band.plan(q_start, q_end)
    assert banded.converged and everywhere.converged and banded.crossings
    assert path_violation(skill, everywhere.path) <= 1e-9
    assert path_violation(skill, banded.path) <= CHART_MARGIN_TOL
    moved = np.abs(banded.path - everywhere.path).max(axis=1)
    assert 0 < np.count_nonzero(moved) < len(moved) - 2
    assert moved.max() < 1e-3
    with pytest.raises(InputError, match="crease_band"):
        band.crease_band = float("nan")
    with pytest.raises(InputError, match="crease_band"):
        CreasedManifold(
            skill, manifold.charts, manifold.support_q, manifold.support_x, manifold.labels,
            manifold.active_sets, crease_band=-1.0,
        )  # fmt: skip


def test_the_cone_s_margins_in_a_batch_are_its_evaluator_s_pose_by_pose():
    """A nonlinear inequality's margins at many poses come from one vectorised evaluation
    of its Drake evaluator: the same values as the program's pose-by-pose margins."""
    skill = SevenDofConeReach()
    Q = skill.q_rest + 0.3 * np.random.default_rng(2).standard_normal((9, 7))
    names = ["hand_down", "joint_upper:joint2"]
    one_by_one = np.array([[skill.constraint_margins(q)[n] for n in names] for q in Q])
    np.testing.assert_allclose(skill.margin_array(Q, names), one_by_one, rtol=0, atol=1e-15)
    assert skill.margin_array(Q[:0], names).shape == (0, 2)


def test_the_cone_s_margin_gradients_in_a_batch_are_autodiff_s_pose_by_pose():
    """The batched AutoDiff of a nonlinear evaluator (one seeding and one read-out call for
    all poses) gives each pose's values and gradients as a pose-by-pose AutoDiff evaluation
    does, to the bit; an empty batch keeps the shapes."""
    from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
    from pydrake.multibody.inverse_kinematics import (
        AngleBetweenVectorsConstraint,
        PositionConstraint,
    )

    from drake_manifold.skills.program_rows import values_and_gradients

    skill = SevenDofConeReach()
    plant, world = skill.plant, skill.plant.world_frame()
    hand, context = plant.GetFrameByName("hand"), plant.CreateDefaultContext()
    evaluators = [
        AngleBetweenVectorsConstraint(plant, world, [0, 0, -1], hand, [1, 0, 0], 0, 0.55, context),
        PositionConstraint(plant, world, [0.5, 0, 0.5], [1, 0.3, 1], hand, [0, 0, 0], context),
    ]
    Q = skill.q_rest + 0.3 * np.random.default_rng(3).standard_normal((9, 7))
    for evaluator in evaluators:
        outs = [evaluator.Eval(InitializeAutoDiff(q)) for q in Q]
        values, gradients = values_and_gradients(evaluator.Eval, Q)
        assert np.array_equal(values, np.stack([ExtractValue(o).ravel() for o in outs]))
        assert np.array_equal(gradients, np.stack([ExtractGradient(o) for o in outs]))
        empty_values, empty_gradients = values_and_gradients(evaluator.Eval, Q[:0])
        m = values.shape[1]
        assert empty_values.shape == (0, m) and empty_gradients.shape == (0, m, 7)
