"""The crease planner's fast paths equal the formulas they replace (docs/DESIGN.md §10.11)."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from drake_manifold.planning._path_ops import share_via_points
from drake_manifold.planning.creases.faces import (
    FaceTangentField,
    _CreaseResidual,
    _least_squares_step,
    crease_point,
    face_start,
    project_batch_to_face,
)
from drake_manifold.planning.creases.optimality import spd_solve
from drake_manifold.skills.constraints import (
    ACTIVE_TOLERANCE,
    active_set,
    inequality_margins,
    margin_batch,
    margin_jacobian_batch,
    task_jacobian_batch,
)


def test_small_spd_solve_equals_numpy():
    rng = np.random.default_rng(0)
    for k in (1, 2, 3):
        M = rng.normal(size=(7, k, k))
        A = M @ M.transpose(0, 2, 1) + 0.1 * np.eye(k)
        B = rng.normal(size=(7, k, 2))
        np.testing.assert_allclose(spd_solve(A, B), np.linalg.solve(A, B), rtol=1e-12)


def test_least_squares_step_equals_lstsq():
    rng = np.random.default_rng(1)
    jac, r = rng.normal(size=(6, 4)), rng.normal(size=6)
    np.testing.assert_allclose(
        _least_squares_step(jac, r), np.linalg.lstsq(jac, -r, rcond=None)[0], rtol=1e-12
    )
    jac[:, 3] = jac[:, 2]  # rank-deficient: lstsq's minimum-norm answer
    np.testing.assert_allclose(
        _least_squares_step(jac, r), np.linalg.lstsq(jac, -r, rcond=None)[0], atol=1e-12
    )


class LinearField:
    """A made-up tangent field ``H(q) = M + T q`` (``(3, 1)``; not a face): for the
    projected (non-exact) face field."""

    def __init__(self):
        rng = np.random.default_rng(2)
        self.M, self.T = rng.normal(size=(3, 1)), 0.3 * rng.normal(size=(3, 1, 3))

    def tangent_basis(self, Q):
        return self.M[None] + np.einsum("akb,nb->nak", self.T, Q)

    def tangent_basis_jacobian(self, Q):
        return np.broadcast_to(self.T, (len(Q), 3, 1, 3)).copy()


arm = pytest.importorskip("drake_manifold.arm.constrained")


@pytest.mark.parametrize("d", [2, 1])  # the exact face field, then a projected learnt one
def test_one_constraint_face_field_equals_the_general_projector(d):
    skill = arm.ArmKeepOutSkill()
    q = skill.solve(np.array([1.8, 1.2])).raise_if_failed().q
    field = FaceTangentField(LinearField(), skill, [arm.WALL], q, d)
    assert field.exact == (d == 2)
    Q = q + np.random.default_rng(3).normal(scale=0.05, size=(9, 3))
    H, dH = field.tangent_basis_and_jacobian(Q, 5)
    H_ref, dH_ref = field._projected_basis_and_jacobian(Q, 5)
    np.testing.assert_allclose(H, H_ref, atol=1e-14)
    np.testing.assert_allclose(dH, dH_ref, atol=1e-13)
    np.testing.assert_allclose(H, field.tangent_basis(Q), atol=1e-14)


def _old_crease_residual(skill, Z, x_a, dx, common, switching):
    # The formulas as they were before the fast path: generic helpers, np.linalg.solve.
    Q, s = Z[:, :-1], Z[:, -1]
    rows = task_jacobian_batch(skill, Q)
    if common:
        rows = np.concatenate([rows, margin_jacobian_batch(skill, Q, list(common))], axis=1)
    grad = skill.cost_gradient(Q)
    nu = np.linalg.solve(rows @ rows.transpose(0, 2, 1), rows @ grad[:, :, None])
    stat = grad - (rows.transpose(0, 2, 1) @ nu)[..., 0]
    task = skill.task_map(Q) - (x_a[None] + s[:, None] * dx[None])
    return np.concatenate([task, margin_batch(skill, Q, list(common) + [switching]), stat], 1)


@pytest.mark.parametrize("common", [[], ["joint_upper:joint2"]])
def test_crease_residual_equals_the_old_formulas(common):
    skill = arm.ArmKeepOutSkill()
    x_a, dx = np.array([1.7, 1.0]), np.array([0.3, 0.2])
    Z = np.random.default_rng(4).uniform(-1.0, 1.0, size=(9, 4))
    args = (skill, Z, x_a, dx, common, arm.WALL)
    np.testing.assert_allclose(
        _CreaseResidual(*args[:1], *args[2:])(Z), _old_crease_residual(*args), atol=1e-13
    )


def test_crease_point_on_the_wall_is_a_kkt_point_on_the_face():
    skill = arm.ArmKeepOutSkill()
    x_a, x_b = np.array([1.0, 1.5]), np.array([1.9, 1.1])  # free, then on the wall
    q0 = skill.solve(0.5 * (x_a + x_b)).raise_if_failed().q
    point = crease_point(skill, x_a, x_b, [], arm.WALL, q0, 0.5)
    assert point.converged and point.iterations <= 8 and 0.0 < point.s < 1.0
    free = skill.solve(point.x).raise_if_failed().q
    np.testing.assert_allclose(point.q, free, atol=1e-7)
    assert abs(skill.margin_array(point.q[None], [arm.WALL])[0, 0]) <= 1e-10


def test_face_start_moves_only_along_the_face_normal():
    skill = arm.ArmKeepOutSkill()
    q_a = skill.solve(np.array([1.8, 1.2])).raise_if_failed().q
    q_b = skill.solve(np.array([1.9, 0.9])).raise_if_failed().q
    chord = np.linspace(q_a, q_b, 8)
    start = face_start(skill, chord, [arm.WALL])
    np.testing.assert_array_equal(start[[0, -1]], chord[[0, -1]])
    before = np.abs(margin_batch(skill, chord[1:-1], [arm.WALL])).max()
    after = np.abs(margin_batch(skill, start[1:-1], [arm.WALL])).max()
    assert before > 1e-4 and after < 3 * before**2  # one Newton step: quadratically closer
    G = margin_jacobian_batch(skill, chord[1:-1], [arm.WALL])[:, 0]
    moved = start[1:-1] - chord[1:-1]
    np.testing.assert_allclose(np.cross(moved, G), 0.0, atol=1e-15)  # along the normal
    # A joint limit is linear: one step lands on it exactly.
    limit = arm.ArmJointLimitSkill()
    on = face_start(limit, chord, [arm.JOINT1_LIMIT])
    np.testing.assert_allclose(on[1:-1, 0], limit.bound, atol=1e-15)


def _old_projection(skill, Q, names, max_iter=10):
    # The minimum-norm Gauss-Newton projection as it was (rowsᵀ (rows rowsᵀ)⁻¹ r).
    Q = np.array(Q, dtype=float)
    X = skill.task_map(Q)
    for _ in range(max_iter):
        r = np.concatenate([skill.task_map(Q) - X, margin_batch(skill, Q, names)], axis=1)
        rows = np.concatenate(
            [task_jacobian_batch(skill, Q), margin_jacobian_batch(skill, Q, names)], axis=1
        )
        w = np.linalg.solve(rows @ rows.transpose(0, 2, 1), r[:, :, None])
        Q = Q - (rows.transpose(0, 2, 1) @ w)[..., 0]
    return Q


@pytest.mark.parametrize("max_iter", [1, 10])
def test_square_face_projection_equals_the_minimum_norm_step(max_iter):
    skill = arm.ArmKeepOutSkill()
    q_a = skill.solve(np.array([1.8, 1.2])).raise_if_failed().q
    q_b = skill.solve(np.array([1.9, 0.9])).raise_if_failed().q
    chord = np.linspace(q_a, q_b, 8)
    np.testing.assert_allclose(
        project_batch_to_face(skill, chord, [arm.WALL], max_iter=max_iter),
        _old_projection(skill, chord, [arm.WALL], max_iter),
        atol=1e-13,
    )


def _old_chart_sequence(manifold, x_a, x_b, first, last):
    # The per-sample loop as it was.
    s = np.linspace(0.0, 1.0, manifold.line_samples)
    idx = cKDTree(manifold.support_x).query(x_a[None] + s[:, None] * (x_b - x_a)[None])[1]
    sets = [manifold.active_sets[manifold.labels[i]] for i in idx]
    sets[0], sets[-1] = first, last
    charts, brackets = [sets[0]], []
    for k in range(1, len(sets)):
        if sets[k] != charts[-1]:
            charts.append(sets[k])
            brackets.append((s[k - 1], s[k]))
    return charts, brackets


def test_chart_sequence_and_pose_charts_equal_the_per_sample_forms():
    from drake_manifold.planning.creases.manifold import CreasedManifold

    skill = arm.ArmKeepOutSkill()
    rng = np.random.default_rng(5)
    X = rng.uniform([1.2, 0.4], [2.2, 1.6], size=(60, 2))
    Q = np.array([skill.solve(x).raise_if_failed().q for x in X])
    margins = margin_batch(skill, Q, [arm.WALL])[:, 0]
    labels = (margins <= ACTIVE_TOLERANCE).astype(int)
    sets = [(), (arm.WALL,)]
    manifold = CreasedManifold(skill, {(): None}, Q, X, labels, sets)
    odd = ("joint_lower:joint1",)  # an end chart no demo has
    for _ in range(30):
        x_a, x_b = rng.uniform([1.2, 0.4], [2.2, 1.6], size=(2, 2))
        for first, last in [((), ()), (sets[1], ()), ((), sets[1]), (odd, ()), (odd, odd)]:
            assert manifold._chart_sequence(x_a, x_b, first, last) == _old_chart_sequence(
                manifold, x_a, x_b, first, last
            )
    assert manifold.pose_charts(Q) == [active_set(inequality_margins(skill, q)) for q in Q]
    assert manifold.pose_charts(Q) == [sets[i] for i in labels]


def test_a_last_short_step_is_the_point_the_next_evaluation_would_accept(monkeypatch):
    import drake_manifold.planning.creases.faces as faces

    skill = arm.ArmKeepOutSkill()
    x_a, x_b = np.array([1.0, 1.5]), np.array([1.9, 1.1])  # free, then on the wall
    q0 = skill.solve(0.5 * (x_a + x_b)).raise_if_failed().q
    fast = crease_point(skill, x_a, x_b, [], arm.WALL, q0, 0.5)
    assert 0.0 < fast.s < 1.0
    monkeypatch.setattr(faces, "_CREASE_LAST_STEP", 0.0)  # every step evaluated again
    slow = crease_point(skill, x_a, x_b, [], arm.WALL, q0, 0.5)
    assert fast.converged and slow.converged and fast.iterations == slow.iterations - 1
    np.testing.assert_array_equal(fast.q, slow.q)
    assert fast.s == slow.s
    true = np.linalg.norm(
        _CreaseResidual(skill, x_a, x_b - x_a, [], arm.WALL)(np.append(fast.q, fast.s)[None])
    )
    assert true <= 1e-10 and fast.residual <= 1e-10


# --- the pieces of a path solved as one pinned Newton system ---------------------------------


class ConstantField:
    """``H(q) = value`` everywhere (for checking which field a row is sent to)."""

    def __init__(self, value):
        self.value = float(value)

    def tangent_basis(self, Q):
        return np.full((len(Q), 3, 1), self.value)

    def tangent_basis_jacobian(self, Q):
        return np.full((len(Q), 3, 1, 3), self.value)


def test_piecewise_field_sends_each_row_to_its_piece():
    from drake_manifold.planning.creases.joined import PiecewiseField

    field = PiecewiseField([ConstantField(1.0), ConstantField(2.0)], [4, 3])  # n = 6
    Z = np.zeros((5 + 4, 3))  # 5 segment midpoints, then the 4 interior via points
    H, dH = field.tangent_basis_and_jacobian(Z, 5)
    # Segments 0-2 and via points 1-3 (3: the junction) are piece 0's.
    np.testing.assert_array_equal(H[:, 0, 0], [1, 1, 1, 2, 2, 1, 1, 1, 2])
    np.testing.assert_array_equal(dH[:, 0, 0, 0], [1, 1, 1, 2, 2])
    assert field.tangent_basis_jacobian(Z).shape == (9, 3, 1, 3)
    with pytest.raises(ValueError, match="n_jac"):
        field.tangent_basis_and_jacobian(Z, 3)


def _keep_out_manifold():
    from drake_manifold.arm.creased import generate_demos, learn, skill_factory
    from drake_manifold.arm.experiment import ArmSettings

    settings = ArmSettings(grid_points=12, n_train=70, trials=1, trajectories=4, n_restarts=4)
    settings.n_rbf_grid, settings.reg_grid, settings.rbf_scale_grid = (10,), (1e-3,), (8.0,)
    demos = generate_demos(settings, "keep_out", show_progress=False)
    skill = skill_factory("keep_out", settings)()
    return skill, learn(demos, settings, skill)


def test_joined_pieces_equal_the_pieces_solved_one_by_one(monkeypatch):
    skill, manifold = _keep_out_manifold()
    rng = np.random.default_rng(6)
    crossing = 0
    for _ in range(12):
        x_a, x_b = skill.region.sample(rng, 2)
        q_a, q_b = skill.solve(x_a).raise_if_failed().q, skill.solve(x_b).raise_if_failed().q
        joined = manifold.plan(q_a, q_b)
        if not joined.crossings:
            continue
        crossing += 1
        with monkeypatch.context() as m:
            m.setattr(manifold, "_joined_pieces", lambda *args: None)  # the piece-by-piece loop
            alone = manifold.plan(q_a, q_b)
        assert joined.converged and alone.converged
        np.testing.assert_allclose(joined.path, alone.path, atol=1e-12)
        assert joined.manifold_residual == pytest.approx(alone.manifold_residual, abs=1e-12)
        # The junctions are the crease points exactly: pinned points never move.
        nodes = [q_a] + [c.q for c in joined.crossings] + [q_b]
        lengths = [np.linalg.norm(b - a) for a, b in zip(nodes, nodes[1:])]
        junctions = np.cumsum([c - 1 for c in share_via_points(lengths, manifold.n_via)])[:-1]
        for j, point in zip(junctions, joined.crossings):
            np.testing.assert_array_equal(joined.path[j], point.q)
    assert crossing >= 3


def test_a_projection_from_just_off_the_face_takes_one_unchecked_step():
    skill = arm.ArmKeepOutSkill()
    q_a = skill.solve(np.array([1.8, 1.2])).raise_if_failed().q
    q_b = skill.solve(np.array([1.9, 0.9])).raise_if_failed().q
    on = _old_projection(skill, np.linspace(q_a, q_b, 8), [arm.WALL])
    near = on + 1e-10 * np.random.default_rng(7).normal(size=on.shape)  # a geodesic's points
    projected = project_batch_to_face(skill, near, [arm.WALL])
    np.testing.assert_allclose(projected, _old_projection(skill, near, [arm.WALL]), atol=1e-15)
    assert np.abs(margin_batch(skill, projected, [arm.WALL])).max() <= 1e-14
    np.testing.assert_allclose(skill.task_map(projected), skill.task_map(near), atol=1e-14)


# --- what a DrakeIKSkill derives from its own program -----------------------------------


def _folded_arm(fold_limit=1.9, **attributes):
    from user_skill import PlanarFourLink

    return type("FoldArm", (PlanarFourLink,), {"fold_limit": fold_limit, **attributes})()


def test_a_drake_ik_skill_gives_batched_margins_and_gradients_from_its_program():
    skill = _folded_arm()
    Q = np.random.default_rng(3).uniform(-1.0, 1.0, (6, 4))
    names = list(skill.constraint_margins(Q[0]))
    assert "fold" in names and "joint_upper:joint2" in names
    expected = np.array([[skill.constraint_margins(q)[n] for n in names] for q in Q])
    np.testing.assert_allclose(skill.margin_array(Q, names), expected, atol=1e-15)
    # The gradients are exact: those of the fold row q2 + q3 and of the joint limits.
    gradients = skill.margin_gradients(Q, names)
    assert gradients.shape == (6, len(names), 4)
    np.testing.assert_array_equal(gradients[:, names.index("fold")], [[0, -1, -1, 0]] * 6)
    np.testing.assert_array_equal(
        gradients[:, names.index("joint_lower:joint3")], [[0, 0, 1, 0]] * 6
    )
    assert not skill.margin_hessians(Q, names).any()
    # The batched margins are what the crease code reads (no per-pose constraint_margins).
    np.testing.assert_allclose(margin_batch(skill, Q, names), expected, atol=1e-15)


def test_compiled_margins_outlive_a_solve_only_while_their_bounds_stay():
    """A plan between two solves compiles its margins once: a solve whose goal moves no
    inequality keeps the compiled layout; one whose goal moves the fold bound drops it,
    and the margins follow the new bound."""

    class MovingFold(type(_folded_arm())):
        def build(self, ik, q):
            super().build(ik, q)
            self.fold_binding = self.ik.get_mutable_prog().linear_constraints()[-1]

        def set_goal(self, x):
            super().set_goal(x)
            if len(x) and x[1] > 0.6:  # a goal that also loosens the fold bound
                self.fold_binding.evaluator().UpdateUpperBound([2.2])
            else:
                self.fold_binding.evaluator().UpdateUpperBound([1.9])

    skill = MovingFold()
    Q = np.random.default_rng(5).uniform(-1.0, 1.0, (4, 4))
    names = ["fold"]
    before = margin_batch(skill, Q, names)
    layout = skill._program_margin_layout(tuple(names))
    skill.solve(np.array([0.8, 0.5]))
    assert skill._program_margin_layout(tuple(names)) is layout
    np.testing.assert_array_equal(margin_batch(skill, Q, names), before)
    skill.solve(np.array([0.8, 0.65]))
    assert skill._program_margin_layout(tuple(names)) is not layout
    np.testing.assert_allclose(margin_batch(skill, Q, names), before + 0.3, atol=1e-12)


def test_a_drake_ik_skill_gives_its_cost_gradient_for_one_pose_and_a_batch():
    skill = _folded_arm()
    Q = np.random.default_rng(4).uniform(-1.0, 1.0, (5, 4))
    # The skill's cost: (q - q_rest)ᵀ diag(1, 1, 2, 4) (q - q_rest).
    expected = 2.0 * (Q - skill.q_rest) * np.array([1.0, 1.0, 2.0, 4.0])
    np.testing.assert_allclose(skill.cost_gradient(Q), expected, rtol=1e-12)
    np.testing.assert_allclose(skill.cost_gradient(Q[0]), expected[0], rtol=1e-12)
    assert skill.cost_gradient_is_batched
    pose = skill.solve(np.array([0.62, 0.32])).raise_if_failed()
    assert pose.details["active_set"] == ["fold"]
    # At the optimum the gradient is balanced by the task and the fold multipliers.
    from drake_manifold.skills.constraints import kkt_residual

    assert kkt_residual(skill, pose.q, ["fold"]) < 1e-7


def test_a_user_helper_named_like_a_private_word_is_not_shadowed_by_the_base():
    def _rows(self):
        return "the user's rows"

    def _costs(self):
        return "the user's costs"

    skill = _folded_arm(_rows=_rows, _costs=_costs)
    assert skill._rows() == "the user's rows" and skill._costs() == "the user's costs"
    assert skill.solve(np.array([0.8, 0.5])).success


def test_active_sets_use_the_skills_active_tol():
    from drake_manifold.planning.creases.manifold import CreasedManifold
    from drake_manifold.skills.constraints import pose_active_sets

    skill = _folded_arm(active_tol=1e-3)
    q = np.array([0.3, 1.0, 0.8995, 0.2])  # fold margin 5e-4: within the skill's active_tol
    assert pose_active_sets(skill, q[None]) == [("fold",)]
    Q = np.stack([q, q + [0.0, -0.1, -0.1, 0.0]])
    manifold = CreasedManifold(skill, {(): object()}, Q, skill.task_map(Q), [0, 0], [()])
    assert manifold.pose_charts(Q) == [("fold",), ()]


@pytest.mark.parametrize("by_differences", [None, True, False])
def test_a_drake_ik_skill_batches_its_task_jacobian(by_differences):
    skill = _folded_arm(task_jacobian_by_differences=by_differences)
    Q = np.random.default_rng(5).uniform(-1.0, 1.0, (7, 4))
    expected = np.stack([skill.task_jacobian(q) for q in Q])
    np.testing.assert_allclose(skill.task_jacobians(Q), expected, atol=1e-8)
    np.testing.assert_allclose(task_jacobian_batch(skill, Q), expected, atol=1e-8)
    if by_differences is not None:
        assert skill._program_task_choice is by_differences


class _FoldingLine:
    """A 1-D stub skill whose optimum ``q = (x, 0)`` folds onto ``q = (x, 1)`` past
    ``x = 0`` (a face ``("fold",)``, margin ``0.5 - q[1]``) and which cannot solve below
    ``x = -5e-4``: a demo at ``x = 0`` has its ``+`` side on the other face and its ``-``
    side out of reach."""

    name = "folding_line"
    active_tol = 1e-6

    def solve(self, x, q_init=None, precise=False):
        from drake_manifold.skills.skill import OptimalPose

        x = np.asarray(x, dtype=float)
        q = np.array([x[0], 1.0 if x[0] > 0 else 0.0])
        ok = bool(x[0] > -5e-4)
        return OptimalPose(x, q, ok, "stub", "solved" if ok else "out of reach", 0.0, 0.0, 0.0)

    def constraint_margins(self, q):
        return {"fold": 0.5 - float(np.asarray(q)[1])}


def test_a_sensitivity_with_one_side_off_its_face_and_the_other_unsolved_is_one_sided():
    from drake_manifold.learning.sensitivities import demo_sensitivities
    from drake_manifold.skills.demos import DemoSet

    demo = DemoSet(np.array([[0.0, 0.0]]), np.array([[0.0]]), np.zeros(1, dtype=int))
    sensitivity = demo_sensitivities(_FoldingLine(), demo, step=1e-3)[0]
    # Only the + side solved (onto the fold's face): its own second-order one-sided
    # difference, (-3 q(0) + 4 q(h) - q(2h)) / 2h. It raised OptimiserFailure before.
    np.testing.assert_allclose(sensitivity[:, 0], [1.0, 1500.0])
