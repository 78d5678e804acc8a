"""Creased manifolds: diagnosis, exact crease points, face projection, piecewise planning."""

import warnings

import numpy as np
import pytest
from scipy.spatial import cKDTree

from drake_manifold.errors import InputError
from drake_manifold.planning._path_ops import share_via_points
from drake_manifold.planning.creases.crossings import line_crossings
from drake_manifold.planning.creases.faces import (
    FaceTangentField,
    crease_point,
    keep_constraints,
    project_to_face,
)
from drake_manifold.skills.constraints import (
    CreaseWarning,
    active_set,
    diagnose_creases,
    kkt_multipliers,
    margin_hessian_batch,
    margin_jacobian_batch,
    path_violation,
    warn_if_creased,
)


class ToySkill:
    """min ||q||² s.t. q1 + q2 = x, q2 <= u: the optimum is (x/2, x/2) up to x = 2u, then
    (x - u, u). Closed form, no Drake."""

    name = "toy"
    joint_names = ("a", "b")
    u = 0.5

    def task_map(self, q):
        q = np.asarray(q, float)
        return q.sum(axis=-1, keepdims=True)

    def task_jacobian(self, q):
        return np.ones((1, 2))

    def constraint_margins(self, q):
        return {"upper:b": float(self.u - q[1])}

    def cost_gradient(self, q):
        return 2.0 * np.asarray(q, float)

    def optimum(self, x):
        return np.array([x / 2, x / 2]) if x <= 2 * self.u else np.array([x - self.u, self.u])


def test_active_set_and_diagnosis_find_the_switching_edges():
    skill = ToySkill()
    xs = np.linspace(0.0, 2.0, 11)
    Q = np.array([skill.optimum(x) for x in xs])
    edges = np.stack([np.arange(10), np.arange(1, 11)], axis=1)
    diagnosis = diagnose_creases(skill, Q, xs[:, None], edges)
    assert diagnosis.n_active_sets == 2
    assert sorted(diagnosis.counts) == [5, 6]  # x = 1.0 sits on the crease (margin 0)
    assert diagnosis.switching_edges.tolist() == [[4, 5]]
    np.testing.assert_allclose(diagnosis.switch_points, [[0.9]])
    assert active_set({"a": 0.0, "b": 1e-3, "c": -1.0}) == ("a", "c")
    with pytest.warns(CreaseWarning, match="2 active set"):
        assert warn_if_creased(diagnosis)


def test_one_active_set_does_not_warn():
    skill = ToySkill()
    Q = np.array([skill.optimum(x) for x in (0.1, 0.2, 0.3)])
    diagnosis = diagnose_creases(skill, Q, Q.sum(1, keepdims=True), np.array([[0, 1], [1, 2]]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert not warn_if_creased(diagnosis)


def test_crease_point_is_exact():
    skill = ToySkill()
    point = crease_point(skill, np.array([0.2]), np.array([1.8]), [], "upper:b", [0.3, 0.3], 0.2)
    assert point.converged
    np.testing.assert_allclose(point.x, [1.0], atol=1e-10)
    np.testing.assert_allclose(point.q, [0.5, 0.5], atol=1e-10)
    assert point.s == pytest.approx(0.5, abs=1e-10)


def test_kkt_multiplier_is_positive_on_the_active_side_only():
    skill = ToySkill()
    nu, residual = kkt_multipliers(skill, skill.optimum(1.6), ["upper:b"])
    assert residual < 1e-12 and nu[1] > 0
    nu, _ = kkt_multipliers(
        skill, project_to_face(skill, skill.optimum(0.6), ["upper:b"]), ["upper:b"]
    )
    assert nu[1] < 0  # pushing q2 up to the limit below the crease is not optimal


def test_projection_holds_the_task_and_meets_the_face():
    skill = ToySkill()
    q = project_to_face(skill, np.array([0.3, 0.9]), ["upper:b"])
    np.testing.assert_allclose(q, [0.7, 0.5], atol=1e-12)
    assert path_violation(skill, np.array([[0.0, 0.6], q])) == pytest.approx(0.1)


def test_via_points_are_shared_by_length():
    assert share_via_points([1.0, 1.0], 31) == [16, 16]
    counts = share_via_points([3.0, 0.01, 1.0], 30)
    assert sum(c - 1 for c in counts) == 29 and min(counts) >= 2
    with pytest.raises(InputError):
        share_via_points([1.0] * 5, 4)


# --- the Drake arm skills -------------------------------------------------------------------

arm = pytest.importorskip("drake_manifold.arm.creased")
from drake_manifold.arm.constrained import (  # noqa: E402
    ArmJointLimitSkill,
    ArmKeepOutSkill,
    wrist_position,
)
from drake_manifold.arm.experiment import ArmSettings  # noqa: E402
from drake_manifold.arm.skill import ThreeLinkArmSkill  # noqa: E402
from drake_manifold.planning.geodesic import GeodesicPlanner  # noqa: E402


def small_settings() -> ArmSettings:
    settings = ArmSettings(grid_points=12, n_train=70, trials=1, trajectories=4, n_restarts=4)
    settings.n_rbf_grid, settings.reg_grid, settings.rbf_scale_grid = (10,), (1e-3,), (8.0,)
    return settings


@pytest.fixture(scope="module")
def joint_limit():
    settings = small_settings()
    demos = arm.generate_demos(settings, "joint_limit", show_progress=False)
    skill = arm.skill_factory("joint_limit", settings)()
    return skill, arm.learn(demos, settings, skill), demos


def test_constrained_skills_record_active_sets_and_keep_their_constraints():
    skill = ArmKeepOutSkill()
    # Where the plain arm's wrist would cross the wall the keep-out binds.
    result = skill.solve(np.array([1.8, 1.2])).raise_if_failed()
    assert result.details["active_set"] == ["wrist_wall"]
    assert result.details["kkt_residual"] < 1e-6
    assert wrist_position(result.q)[0] <= skill.bound + 1e-9
    limited = ArmJointLimitSkill().solve(np.array([1.2, 1.2])).raise_if_failed()
    assert limited.q[0] >= -0.27 - 1e-9


@pytest.mark.parametrize("skill_class", [ThreeLinkArmSkill, ArmJointLimitSkill, ArmKeepOutSkill])
def test_numpy_margins_equal_the_drake_programs(skill_class):
    # The planner's vectorised margins must be the Drake program's own inequalities.
    skill = skill_class()
    Q = np.random.default_rng(4).uniform(-1.5, 1.5, size=(6, 3))
    names = list(skill.constraint_margins(Q[0]))
    # Six joint limits, and the constrained skills' own constraint.
    assert len(names) == (6 if skill_class is ThreeLinkArmSkill else 7)
    drake = np.array([[skill.constraint_margins(q)[n] for n in names] for q in Q])
    np.testing.assert_allclose(skill.margin_array(Q, names), drake, atol=1e-12)


def test_learn_manifold_warns_across_a_crease(joint_limit):
    from drake_manifold.arm.experiment import learn_settings
    from drake_manifold.pipeline import learn_manifold

    skill, _, demos = joint_limit
    with pytest.warns(CreaseWarning, match="joint1_lower"):
        smooth = learn_manifold(demos, skill, learn_settings(small_settings()))
    assert smooth.metadata["active_sets"]["n_active_sets"] == 2


def test_an_exit_just_outside_the_limit_ends_exactly_on_it():
    # SNOPT stops here 1e-8 rad below the limit, above the re-check's tolerance: the pose is
    # either polished onto the limit or IPOPT's, which runs without bound relaxation for a
    # skill that re-checks to 1e-9 (docs/DESIGN.md §9); either way it is on the limit.
    skill = ArmJointLimitSkill()
    q_start = skill.solve(np.array([1.78941079, 0.35604918])).raise_if_failed().q
    result = skill.solve(np.array([1.75554, 0.37068]), q_init=q_start).raise_if_failed()
    assert result.details["active_set"] == ["joint1_lower"]
    assert result.constraint_violation <= 1e-12 and result.details["kkt_residual"] < 1e-9
    assert "polished" in result.status or result.solver == "ipopt"


def test_keep_out_margin_gradients_match_differences():
    skill = ArmKeepOutSkill()
    Q = np.random.default_rng(3).uniform(-1.0, 1.0, size=(5, 3))
    names = ["wrist_wall", "joint_upper:joint2", "joint_lower:joint3"]

    class Plain:  # the same margins without the analytic gradients
        margin_array = skill.margin_array

    np.testing.assert_allclose(
        skill.margin_gradients(Q, names), margin_jacobian_batch(Plain(), Q, names), atol=1e-8
    )


@pytest.mark.parametrize("skill_class", [ThreeLinkArmSkill, ArmKeepOutSkill, ArmJointLimitSkill])
def test_margin_hessians_match_differences_of_the_gradients(skill_class):
    skill = skill_class()
    Q = np.random.default_rng(4).uniform(-1.0, 1.0, size=(5, 3))
    names = list(skill.constraint_margins(Q[0]))  # joint limits and the extra constraint

    class Plain:  # the same gradients without the analytic Hessians
        margin_gradients = skill.margin_gradients

    analytic = skill.margin_hessians(Q, names)
    np.testing.assert_allclose(analytic, margin_hessian_batch(Plain(), Q, names), atol=1e-8)
    np.testing.assert_array_equal(analytic, analytic.transpose(0, 1, 3, 2))
    with pytest.raises(InputError, match="no inequality named"):
        skill.margin_hessians(Q, ["elbow_height"])


def test_keep_constraints_leaves_points_on_their_face_alone():
    skill = ArmKeepOutSkill()
    q_a = skill.solve(np.array([1.8, 1.2])).raise_if_failed().q
    q_b = skill.solve(np.array([1.9, 1.0])).raise_if_failed().q
    names = list(skill.constraint_margins(q_a))
    path = np.linspace(q_a, q_b, 6)  # the chord leaves the wall's face between the ends
    kept = keep_constraints(skill, path, ["wrist_wall"], names)
    assert np.abs(skill.margin_array(kept, ["wrist_wall"])).max() <= 1e-12
    np.testing.assert_allclose(skill.task_map(kept), skill.task_map(path), atol=1e-12)
    np.testing.assert_array_equal(keep_constraints(skill, kept, ["wrist_wall"], names), kept)


def test_learnt_charts_one_per_active_set(joint_limit):
    skill, manifold, _ = joint_limit
    assert set(manifold.charts) == {(), ("joint1_lower",)}
    assert manifold.diagnosis.has_creases and len(manifold.diagnosis.switching_edges) > 0


def test_path_across_the_crease_is_optimal_and_feasible(joint_limit):
    skill, manifold, _ = joint_limit
    q_a = skill.solve(np.array([0.9, 1.5])).raise_if_failed().q  # joint 1 free
    q_b = skill.solve(np.array([1.2, 1.2])).raise_if_failed().q  # joint 1 at its limit
    result = manifold.plan(q_a, q_b)
    assert result.converged, result.reason
    assert len(result.crossings) >= 1 and result.charts[0] == ()
    assert result.path.shape == (manifold.n_via, 3)
    assert path_violation(skill, result.path) <= 1e-9
    optimal = np.array([skill.solve(x).q for x in skill.task_map(result.path)])
    assert np.sqrt(np.mean(np.sum((result.path - optimal) ** 2, axis=1))) < 2e-3
    crossing = result.crossings[0]
    np.testing.assert_allclose(skill.solve(crossing.x).q, crossing.q, atol=1e-7)


def test_task_goal_across_the_crease(joint_limit):
    skill, manifold, _ = joint_limit
    q_a = skill.solve(np.array([0.9, 1.5])).raise_if_failed().q
    goal = np.array([1.2, 1.2])
    result = manifold.reach_task_goal(q_a, goal, skill.task_map, skill.task_jacobian)
    assert result.converged, result.reason
    assert result.task_error <= 1e-10 and len(result.crossings) >= 1
    np.testing.assert_allclose(result.pose, skill.solve(goal).q, atol=1e-6)


def test_single_active_set_plans_exactly_like_the_smooth_planner(joint_limit):
    skill, manifold, _ = joint_limit
    q_a = skill.solve(np.array([0.8, 1.4])).raise_if_failed().q
    q_b = skill.solve(np.array([0.9, 1.7])).raise_if_failed().q
    assert manifold.pose_chart(q_a) == manifold.pose_chart(q_b) == ()
    result = manifold.plan(q_a, q_b)
    if result.crossings:
        pytest.skip("the nearest demos put this pair across the crease")
    plain = GeodesicPlanner(manifold.charts[()], n_via=manifold.n_via).plan(q_a, q_b)
    np.testing.assert_array_equal(result.path, plain.path)


def test_a_face_that_fixes_the_pose_plans_without_its_chart(joint_limit):
    # On the 3-link arm one binding limit leaves the pose no freedom (D - d = 1): the face
    # is the manifold there, and its own tangents plan it as its chart would.
    skill, manifold, _ = joint_limit
    charts = {(): manifold.charts[()]}
    crippled = type(manifold)(
        skill, charts, manifold.support_q, manifold.support_x, manifold.labels,
        manifold.active_sets, n_via=manifold.n_via,
    )  # fmt: skip
    q_a = skill.solve(np.array([0.9, 1.5])).raise_if_failed().q
    q_b = skill.solve(np.array([1.2, 1.2])).raise_if_failed().q
    full, result = manifold.plan(q_a, q_b), crippled.plan(q_a, q_b)
    assert len(set(full.charts)) == 2 and full.converged
    assert result.converged and result.charts == full.charts
    np.testing.assert_allclose(result.path, full.path, rtol=0, atol=1e-12)


def test_face_field_is_tangent_to_the_keep_out_face_and_its_jacobian_is_right():
    skill = ArmKeepOutSkill()
    q = skill.solve(np.array([1.8, 1.2])).raise_if_failed().q
    field = FaceTangentField(None, skill, ["wrist_wall"], q, 2)
    assert field.exact
    Q = q[None] + np.array([[0.0, 0.0, 0.0], [0.01, -0.02, 0.03]])
    H = field.tangent_basis(Q)
    normal = skill.margin_gradients(Q, ["wrist_wall"])
    np.testing.assert_allclose(normal @ H, 0.0, atol=1e-12)
    h = 1e-6
    numeric = np.stack(
        [
            (field.tangent_basis(Q + h * e) - field.tangent_basis(Q - h * e)) / (2 * h)
            for e in np.eye(3)
        ],
        axis=-1,
    )
    np.testing.assert_allclose(field.tangent_basis_jacobian(Q), numeric, atol=1e-6)
    H_fused, dH_fused = field.tangent_basis_and_jacobian(Q, 1)  # the planner's one call
    # The fused call does the same arithmetic in another order: equal to rounding (BLAS
    # kernels differ between processors in the last bit).
    np.testing.assert_allclose(H_fused, H, rtol=0, atol=1e-14)
    np.testing.assert_allclose(dH_fused, field.tangent_basis_jacobian(Q[:1]), rtol=0, atol=1e-12)


@pytest.mark.slow
def test_compare_variants_meets_the_accuracy_and_feasibility_bars(tmp_path):
    summary = arm.compare_variants(small_settings(), out_dir=tmp_path)
    for variant in ("joint_limit", "keep_out"):
        bars = summary["bars"][variant]
        assert bars["violation_max"]["passed"]
        assert bars["interp_rmse_ratio"]["passed"], bars
    assert (tmp_path / "creases_summary.json").exists()


def test_creases_cli_without_reports_is_a_clean_error(tmp_path, capsys):
    from drake_manifold.cli.main import main

    assert main(["arm", "creases", "--out", str(tmp_path), "--figures-only"]) == 1
    assert "cannot read the crease comparison" in capsys.readouterr().err


def test_plain_arm_learns_the_same_single_chart_as_the_smooth_pipeline():
    from drake_manifold.arm.experiment import generate_demos, learn

    settings = small_settings()
    demos = generate_demos(settings, show_progress=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error", CreaseWarning)
        smooth, _ = learn(demos, settings)
    creased = arm.learn(demos, settings, settings.skill())
    assert list(creased.charts) == [()]
    assert smooth.metadata["active_sets"]["n_active_sets"] == 1
    ours, _ = creased.charts[()].to_arrays()
    theirs, _ = smooth.model.to_arrays()
    assert all(np.array_equal(ours[k], theirs[k]) for k in theirs)


def test_a_saved_creased_manifold_plans_the_same_paths(joint_limit, tmp_path):
    skill, manifold, _ = joint_limit
    path = manifold.save(tmp_path / "creased.npz")
    loaded = type(manifold).load(path, skill)
    assert set(loaded.charts) == set(manifold.charts)
    assert loaded.diagnosis.describe() == manifold.diagnosis.describe()
    q_a = skill.solve(np.array([0.9, 1.5])).raise_if_failed().q
    q_b = skill.solve(np.array([1.2, 1.2])).raise_if_failed().q
    np.testing.assert_array_equal(loaded.plan(q_a, q_b).path, manifold.plan(q_a, q_b).path)


def test_a_creased_manifold_file_for_another_skill_is_refused(joint_limit, tmp_path):
    from drake_manifold.errors import DataFileError

    skill, manifold, _ = joint_limit
    path = manifold.save(tmp_path / "creased.npz")
    with pytest.raises(DataFileError, match="expected 'three_link_arm_keep_out'"):
        type(manifold).load(path, ArmKeepOutSkill())
    path.write_bytes(path.read_bytes()[:100])
    with pytest.raises(DataFileError, match="corrupt"):
        type(manifold).load(path, skill)


def test_a_far_extrapolated_crossing_is_found_from_the_end_poses(joint_limit):
    # Far beyond the region (the 10-trial protocol's one failing query): every demo seed
    # of the crease-point search converges to another root of the crease conditions, at
    # s = 1.75; the straight joint line between the query's end poses finds the crease.
    skill, manifold, _ = joint_limit
    x_a, x_b = np.array([0.30232837, 0.31258126]), np.array([0.42301072, 0.60923073])
    ends = np.stack([skill.solve(x_a).q, skill.solve(x_b).q])
    charts, brackets = manifold._chart_sequence(x_a, x_b, *manifold.pose_charts(ends))
    assert charts == [(), ("joint1_lower",)]
    nearest = cKDTree(manifold.support_x).query  # the manifold's own look-up, as a tree
    reason = line_crossings(
        skill, lambda x: nearest(x)[1], manifold.support_q, x_a, x_b, charts, brackets
    )[2]
    assert "no exact crease point" in reason and "s = 1.746" in reason
    path = manifold.plan(*ends)
    assert path.converged, path.reason
    (crossing,) = path.crossings
    assert 0.3 < crossing.s < 0.4 and crossing.residual < 1e-8
    margins = skill.constraint_margins(crossing.q)
    assert abs(margins["joint1_lower"]) < 1e-9
