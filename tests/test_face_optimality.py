"""Newton steps on a face's optimality conditions, on a small skill with a known optimum (no
Drake): the poses converge to it, the pose's freedom decides what is refined, and a refined
point that would break another inequality keeps its pose."""

import numpy as np
import pytest
from scipy.optimize import minimize

from drake_manifold import InputError
from drake_manifold.planning.creases.optimality import (
    binding_faces,
    cost_gradients,
    optimal_at_goal,
    optimal_on_face,
    refine_on_faces,
    refine_on_planned_faces,
    stationarity,
)

TARGET = np.array([0.3, -0.2, 0.5])


class BentPlane:
    """Three joints, the task ``x = sin(q0) + q1`` (d = 1), the cost ``|q - TARGET|² / 2`` and
    two inequalities: ``tilt = q2 - q0 >= 0`` and ``cap = 2 - q1 >= 0``."""

    task_dim = 1
    cost_gradient_is_batched = True
    names = ("tilt", "cap")

    def task_map(self, Q):
        Q = np.atleast_2d(Q)
        return (np.sin(Q[:, 0]) + Q[:, 1])[:, None]

    def task_jacobians(self, Q):
        J = np.zeros((len(Q), 1, 3))
        J[:, 0, 0], J[:, 0, 1] = np.cos(Q[:, 0]), 1.0
        return J

    def cost_gradient(self, Q):
        return np.asarray(Q) - TARGET

    def margin_array(self, Q, names):
        values = {"tilt": Q[:, 2] - Q[:, 0], "cap": 2.0 - Q[:, 1]}
        return np.stack([values[n] for n in names], axis=1)

    def margin_gradients(self, Q, names):
        rows = {"tilt": [-1.0, 0.0, 1.0], "cap": [0.0, -1.0, 0.0]}
        return np.broadcast_to(np.array([rows[n] for n in names]), (len(Q), len(names), 3))


def _optimum_on_tilt(x: float) -> np.ndarray:
    """The optimum with ``tilt`` held at zero and the task at ``x`` (SLSQP, tight)."""
    skill = BentPlane()
    result = minimize(
        lambda q: 0.5 * np.sum((q - TARGET) ** 2),
        np.array([0.0, x, 0.0]),
        jac=lambda q: q - TARGET,
        constraints=[
            {"type": "eq", "fun": lambda q: skill.task_map(q)[0] - x},
            {"type": "eq", "fun": lambda q: [q[2] - q[0]]},
        ],
        method="SLSQP",
        options={"ftol": 1e-15, "maxiter": 200},
    )
    assert result.success
    return result.x


def _on_face(x: float, offset: float) -> np.ndarray:
    """A pose on the tilt face with task value ``x``, ``offset`` along the face from its
    optimum (the error a chart leaves)."""
    q = _optimum_on_tilt(x).copy()
    q[0] += offset
    q[2] = q[0]
    q[1] = x - np.sin(q[0])
    return q


def test_stationarity_vanishes_at_the_optimum_and_not_beside_it():
    skill = BentPlane()
    q = _optimum_on_tilt(0.4)[None]
    rows = np.concatenate([skill.task_jacobians(q), skill.margin_gradients(q, ["tilt"])], 1)
    assert np.abs(stationarity(cost_gradients(skill, q), rows)).max() < 1e-7
    beside = _on_face(0.4, 1e-3)[None]
    rows = np.concatenate(
        [skill.task_jacobians(beside), skill.margin_gradients(beside, ["tilt"])], 1
    )
    assert np.abs(stationarity(cost_gradients(skill, beside), rows)).max() > 1e-4


def test_newton_steps_reach_the_face_optimum():
    skill = BentPlane()
    xs = np.array([0.1, 0.4, 0.7])
    start = np.stack([_on_face(x, 3e-3) for x in xs])
    truth = np.stack([_optimum_on_tilt(x) for x in xs])
    refined = optimal_on_face(skill, start, xs[:, None], ["tilt"])
    assert np.abs(start - truth).max() > 1e-3
    assert np.abs(refined - truth).max() < 1e-8
    assert np.abs(skill.task_map(refined)[:, 0] - xs).max() < 1e-10
    assert np.abs(refined[:, 2] - refined[:, 0]).max() < 1e-10


class CountingPlane(BentPlane):
    """:class:`BentPlane` counting the poses its task map is evaluated at (``valued``) and
    its cost gradient (``graded``: once per stationarity evaluation)."""

    def __init__(self):
        self.valued = self.graded = 0

    def task_map(self, Q):
        self.valued += len(np.atleast_2d(Q))
        return super().task_map(Q)

    def cost_gradient(self, Q):
        self.graded += len(np.atleast_2d(Q))
        return super().cost_gradient(Q)


def test_the_conditions_jacobian_evaluates_no_task_map_at_its_probes():
    # Its task and margin rows are their gradients; only the stationarity is differenced,
    # so a skill that maps poses one by one pays for the map at the poses alone. From 1e-7
    # off the first step converges and is taken without another evaluation.
    skill = CountingPlane()
    xs = np.array([0.1, 0.4, 0.7])
    start = np.stack([_on_face(x, 1e-7) for x in xs])
    refined = optimal_on_face(skill, start, xs[:, None], ["tilt"])
    assert skill.valued == len(xs)  # the start's conditions only, no probe's
    assert np.abs(refined - np.stack([_optimum_on_tilt(x) for x in xs])).max() < 1e-8


def test_a_goal_pose_left_near_its_optimum_lands_on_the_goal():
    # A pose 1e-9 off the goal's optimum along the face and in the task (what a path's last
    # chord step leaves) is moved onto it; a move that would break an inequality is refused.
    goal = np.array([0.4])
    near = _on_face(0.4, 1e-9)
    near[1] += 1e-9
    pose, error = optimal_at_goal(BentPlane(), near, goal, ["tilt"], BentPlane.names)
    assert abs(BentPlane().task_map(pose)[0, 0] - 0.4) == error and error < 1e-14
    assert np.abs(pose - _optimum_on_tilt(0.4)).max() < 1e-8

    class Capped(BentPlane):
        def margin_array(self, Q, names):
            return super().margin_array(Q, names) - 10.0 * (np.array(names) == "cap")

    kept, kept_error = optimal_at_goal(Capped(), near, goal, ["tilt"], BentPlane.names)
    np.testing.assert_array_equal(kept, near)
    assert kept_error == abs(BentPlane().task_map(near)[0, 0] - 0.4) > 1e-10


def test_near_the_optimum_the_face_directions_suffice():
    # From a chart's distance (1e-5 along the face) the stationarity differenced along the
    # face's one free direction reaches the optimum as the full Jacobian does, with one probe
    # a pose instead of three.
    xs = np.array([0.1, 0.4, 0.7])
    start = np.stack([_on_face(x, 1e-5) for x in xs])
    truth = np.stack([_optimum_on_tilt(x) for x in xs])
    near, full = CountingPlane(), CountingPlane()
    by_face = optimal_on_face(near, start, xs[:, None], ["tilt"], near_optimum=True)
    by_all = optimal_on_face(full, start, xs[:, None], ["tilt"])
    assert np.abs(by_face - truth).max() < 1e-8
    assert np.abs(by_face - by_all).max() < 1e-12
    assert near.graded < full.graded


def test_chord_steps_that_stall_far_from_the_optimum_start_again_from_their_best():
    # 0.2 rad along the face four chord steps of the start's Jacobian end about 1e-6 off:
    # those poses are refined once more with the full Jacobian taken at their best iterate,
    # with either Jacobian for the first steps.
    xs = np.array([0.1, 0.4, 0.7])
    start = np.stack([_on_face(x, 0.2) for x in xs])
    truth = np.stack([_optimum_on_tilt(x) for x in xs])
    for near_optimum in (False, True):
        refined = optimal_on_face(
            BentPlane(), start, xs[:, None], ["tilt"], near_optimum=near_optimum
        )
        assert np.abs(refined - truth).max() < 1e-8


class HolePlane(BentPlane):
    """:class:`BentPlane` whose margin gradients are not finite at ``q0 > 0.45`` (a skill's
    evaluation that fails at some pose)."""

    def margin_gradients(self, Q, names):
        rows = np.array(super().margin_gradients(Q, names))
        rows[np.atleast_2d(Q)[:, 0] > 0.45] = np.nan
        return rows


def test_a_pose_with_non_finite_conditions_is_left_and_the_others_refined():
    xs = np.array([0.1, 0.7])  # the optimum at x = 0.7 has q0 > 0.45, at 0.1 not
    start = np.stack([_on_face(x, 1e-5) for x in xs])
    for near_optimum in (False, True):
        refined = optimal_on_face(
            HolePlane(), start, xs[:, None], ["tilt"], near_optimum=near_optimum
        )
        np.testing.assert_array_equal(refined[1], start[1])
        assert np.abs(refined[0] - _optimum_on_tilt(0.1)).max() < 1e-8


def test_no_step_makes_a_pose_worse():
    skill = BentPlane()
    q = _optimum_on_tilt(0.4)[None]
    np.testing.assert_allclose(optimal_on_face(skill, q, np.array([[0.4]]), ["tilt"]), q, atol=1e-9)


def test_refine_moves_face_points_only():
    skill = BentPlane()
    free = np.array([0.0, 0.2, 0.5])  # tilt 0.5: no inequality binds
    on_tilt = _on_face(0.4, 3e-3)
    path = np.stack([free, on_tilt, free, free])
    out = refine_on_faces(skill, path, BentPlane.names, active_tol=1e-9, task_dim=1)
    np.testing.assert_array_equal(out[[0, 2, 3]], path[[0, 2, 3]])
    assert np.abs(out[1] - _optimum_on_tilt(0.4)).max() < 1e-8


def test_a_face_that_fixes_the_pose_is_left_alone():
    q = np.array([0.3, 2.0, 0.3])  # tilt and cap both bind: with the task, no freedom left
    path = np.stack([q, q, q])
    out = refine_on_faces(BentPlane(), path, BentPlane.names, active_tol=1e-9, task_dim=1)
    assert out is path


class CappedPlane(BentPlane):
    """:class:`BentPlane` with the cap at ``q1 <= -0.06``: the tilt face's optimum at
    ``x = 0.4`` (``q1 = -0.050``) breaks it, a pose 0.03 rad along the face does not."""

    def margin_array(self, Q, names):
        values = {"tilt": Q[:, 2] - Q[:, 0], "cap": -0.06 - Q[:, 1]}
        return np.stack([values[n] for n in names], axis=1)


def test_a_refined_point_that_breaks_another_inequality_keeps_its_pose():
    start = _on_face(0.4, 3e-2)
    path = np.stack([start, start, start])
    out = refine_on_faces(CappedPlane(), path, BentPlane.names, active_tol=1e-9, task_dim=1)
    np.testing.assert_array_equal(out, path)
    # Without the cap the same point is refined.
    free = refine_on_faces(BentPlane(), path, BentPlane.names, active_tol=1e-9, task_dim=1)
    assert np.abs(free[1] - _optimum_on_tilt(0.4)).max() < 1e-8


def _off_face(x: float, offset: float, off: float) -> np.ndarray:
    """:func:`_on_face` moved ``off`` across the tilt face (its margin ``off``), the task
    value held: a chart's pose, not yet projected onto the face."""
    q = _on_face(x, offset)
    q[2] += off
    return q


def test_a_point_planned_on_a_face_is_refined_from_off_it():
    # A chart's pose 1e-6 off its face and 1e-5 along it: with its face given, the steps
    # hold the face as well as reaching its optimum, with either Jacobian; read from the
    # margins, the face is missed at a tolerance below the offset and nothing moves.
    xs = [0.1, 0.4, 0.7]
    free = np.array([0.0, 0.2, 0.5])
    path = np.stack([free] + [_off_face(x, 1e-5, 1e-6) for x in xs] + [free])
    truth = np.stack([_optimum_on_tilt(x) for x in xs])
    names, faces = BentPlane.names, [("tilt",)] * len(xs)
    assert binding_faces(BentPlane(), path[1:-1], names, 1e-9) == [()] * len(xs)
    for near in ((), [("tilt",)]):
        out, refined = refine_on_planned_faces(BentPlane(), path, faces, names, 1, near_faces=near)
        assert refined.all()
        assert np.abs(out[1:-1] - truth).max() < 1e-8
    np.testing.assert_array_equal(refine_on_faces(BentPlane(), path, names, 1e-9, 1), path)


def test_a_planned_point_whose_refinement_is_refused_is_reported():
    start = _off_face(0.4, 3e-2, 1e-6)
    path = np.stack([start, start, start])
    out, refined = refine_on_planned_faces(CappedPlane(), path, [("tilt",)], BentPlane.names, 1)
    assert not refined.any()
    np.testing.assert_array_equal(out, path)


def test_planned_faces_are_one_per_interior_point():
    q = _on_face(0.4, 0.0)
    with pytest.raises(InputError, match="one per interior via point"):
        refine_on_planned_faces(BentPlane(), np.stack([q, q, q]), [], BentPlane.names, 1)


def test_at_their_own_task_values_the_poses_are_mapped_once_less():
    xs = np.array([0.1, 0.4, 0.7])
    start = np.stack([_on_face(x, 1e-5) for x in xs])
    given, own = CountingPlane(), CountingPlane()
    X = given.task_map(start)
    given.valued = 0
    by_values = optimal_on_face(given, start, X, ["tilt"], near_optimum=True)
    by_own = optimal_on_face(own, start, None, ["tilt"], near_optimum=True)
    np.testing.assert_array_equal(by_own, by_values)
    assert own.valued == given.valued  # its one mapping of the start replaces the conditions'


@pytest.mark.parametrize("off", [2e-9, 1e-3])
def test_a_refined_point_left_just_off_its_face_is_put_back_on_it(monkeypatch, off):
    # The last chord step, taken without another evaluation, can leave a far start's
    # refined pose a few 1e-9 past its own face: projected back onto it, not refused. A pose
    # farther off is a step that traded the face for stationarity: refused.
    import drake_manifold.planning.creases.optimality as optimality

    x, truth = 0.4, _optimum_on_tilt(0.4)
    past_face = truth - [0.0, 0.0, off]  # tilt margin -off, the task value held
    monkeypatch.setattr(optimality, "optimal_on_face", lambda *args, **kw: past_face[None])
    start = _on_face(x, 3e-2)
    path = np.stack([start, start, start])
    out, refined = refine_on_planned_faces(BentPlane(), path, [("tilt",)], BentPlane.names, 1)
    if off > 1e-6:
        assert not refined.any()
        np.testing.assert_array_equal(out, path)
        return
    assert refined.all()
    assert np.abs(out[1] - truth).max() < 1e-8
    assert BentPlane().margin_array(out[1:2], ["tilt"])[0, 0] >= -1e-15
    assert abs(BentPlane().task_map(out[1])[0, 0] - x) < 1e-15


def test_a_goal_pose_far_from_its_optimum_is_tracked_there_along_the_face():
    # A goal pose on its task value but 0.6 rad along the face from the optimum (a reach far
    # beyond the demos): the optimum is tracked from an optimum of the face at another task
    # value instead; where the tracking breaks another inequality, the pose is kept and
    # reported off the conditions.
    from drake_manifold.planning.creases.optimality import optimal_goal_pose

    x, far = 0.4, _on_face(0.4, 0.6)
    q_from = _optimum_on_tilt(0.1)
    pose, error, off = optimal_goal_pose(
        BentPlane(), far, 0.0, q_from, np.array([x]), ["tilt"], BentPlane.names, 1e-10
    )
    assert off is None and error < 1e-12
    assert np.abs(pose - _optimum_on_tilt(x)).max() < 1e-8
    pose, error, off = optimal_goal_pose(
        CappedPlane(), far, 0.0, q_from, np.array([x]), ["tilt"], BentPlane.names, 1e-10
    )
    np.testing.assert_array_equal(pose, far)
    assert off is not None and off > 1e-2
