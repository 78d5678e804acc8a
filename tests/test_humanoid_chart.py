"""The KHR-1HV demo sensitivities (files, loader errors) and the phase sensitivity chart.

The file and summary logic runs on synthetic data; the chart is fitted on the shipped demos
with one shape parameter (about a second) and compared with the optimiser on a few goals.
"""

from __future__ import annotations

from importlib.resources import files

import numpy as np
import pytest

from drake_manifold.baselines.comparison import PLANNER
from drake_manifold.errors import DataFileError, InputError
from drake_manifold.humanoid.planning.phase_chart import (
    SHIPPED_AXIS_SCALES,
    SHIPPED_SHAPES,
    shipped_chart_parameters,
)
from drake_manifold.humanoid.shipped import DEFAULT_SENSITIVITY_FILES, load_default_sensitivities
from drake_manifold.humanoid.skills.sensitivities import (
    SENSITIVITY_KIND,
    SENSITIVITY_VERSION,
    PhaseSensitivities,
    demos_fingerprint,
    load_sensitivities,
)
from drake_manifold.humanoid.skills.task_space import mirror_task
from drake_manifold.io.files import save_npz
from drake_manifold.skills.demos import DemoSet


def _demos(n=5, seed=0) -> DemoSet:
    rng = np.random.default_rng(seed)
    return DemoSet(rng.normal(size=(n, 19)), rng.normal(size=(n, 4)), np.zeros(n, dtype=int))


def _sensitivities(demos: DemoSet, kind="swing") -> PhaseSensitivities:
    G = np.arange(len(demos) * 76, dtype=float).reshape(len(demos), 19, 4)
    meta = {"demos_sha256": demos_fingerprint(demos), "difference_steps": [1e-4] * 4}
    return PhaseSensitivities(kind, G, np.zeros((len(demos), 4)), meta)


def test_sensitivity_file_round_trip(tmp_path):
    demos = _demos()
    path = _sensitivities(demos).save(tmp_path / "s.npz")
    back = load_sensitivities(path, "swing", demos)
    assert np.array_equal(back.G, np.arange(5 * 76, dtype=float).reshape(5, 19, 4))
    assert back.metadata["difference_steps"] == [1e-4] * 4


def test_sensitivity_loader_refuses_wrong_files(tmp_path):
    demos = _demos()
    path = _sensitivities(demos).save(tmp_path / "s.npz")
    with pytest.raises(DataFileError, match="'swing' phase, not of 'weight_shift'"):
        load_sensitivities(path, "weight_shift")
    with pytest.raises(DataFileError, match="other demos"):
        load_sensitivities(path, "swing", _demos(seed=1))
    with pytest.raises(DataFileError, match="do not fit 6 demos"):
        load_sensitivities(path, "swing", _demos(n=6))
    demo_file = demos.save(tmp_path / "demos.npz")
    with pytest.raises(DataFileError, match="expected a 'demo_sensitivities'"):
        load_sensitivities(demo_file, "swing")
    newer = save_npz(
        tmp_path / "new.npz", SENSITIVITY_KIND, 99, {"G": np.zeros((1, 19, 3))}, {"phase": "swing"}
    )
    with pytest.raises(DataFileError, match="format version 99"):
        load_sensitivities(newer, "swing")
    bad = save_npz(
        tmp_path / "bad.npz",
        SENSITIVITY_KIND,
        SENSITIVITY_VERSION,
        {"G": np.zeros((2, 18, 4)), "asymmetry": np.zeros((2, 4))},
        {"phase": "swing"},
    )
    with pytest.raises(DataFileError, match="inconsistent sensitivity file"):
        load_sensitivities(bad, "swing")
    old = save_npz(
        tmp_path / "old.npz",
        SENSITIVITY_KIND,
        1,
        {"G": np.zeros((2, 19, 3)), "asymmetry": np.zeros((2, 3))},
        {"phase": "swing"},
    )
    with pytest.raises(DataFileError, match="3-D stepping tasks"):
        load_sensitivities(old, "swing")
    with pytest.raises(InputError, match="phase"):
        load_sensitivities(path, "walk")


def test_shipped_sensitivities_belong_to_the_shipped_demos():
    from drake_manifold.humanoid.shipped import load_default_demos

    demos = load_default_demos()
    shipped = load_default_sensitivities(demos)
    for kind, sens in shipped.items():
        assert sens.G.shape == (len(demos[kind]), 19, 4) and np.all(np.isfinite(sens.G))
        checks = sens.metadata["checks"]
        # Measured when they were made: the active set never changes within the step and
        # the one-sided differences agree to well under a percent of the derivative.
        assert checks["demos_whose_active_set_changes_within_the_step"] == 0
        assert checks["inconsistent_demos"] == 0
        assert sens.metadata["drake_version"] and sens.metadata["phase"] == kind
    swapped = files("drake_manifold.data") / DEFAULT_SENSITIVITY_FILES["weight_shift"]
    with pytest.raises(DataFileError, match="not of 'swing'"):
        load_sensitivities(swapped, "swing")


def test_candidate_is_reported_beside_the_planner_not_as_a_rival():
    from drake_manifold.humanoid.experiment.baselines import _summarise

    class _Model:
        def __init__(self, name, candidate=False):
            self.name, self.learnt, self.candidate = name, True, candidate

    names = [PLANNER, "rbf regression", "chart"]
    rmse = {PLANNER: 2.0, "rbf regression": 3.0, "chart": 1.0}
    time = {PLANNER: 5.0, "rbf regression": 1.0, "chart": 20.0}

    def row(name, kind, k):
        return {
            "method": name,
            "query": k,
            "rmse": rmse[name],
            "rmse_deg": rmse[name],
            "time_s": time[name],
            "goal_task_error": 0.0,
            "violation": 0.0,
            **({"optimiser_time_s": 1.0, "optimiser_cold_time_s": None} if name == PLANNER else {}),
        }

    kinds = ("interp", "extrap")
    phase = {kind: [row(n, kind, k) for k in range(2) for n in names] for kind in kinds}
    step = {kind: [{**row(n, kind, k)} for k in range(2) for n in names] for kind in kinds}
    rows = {"swing": phase, "weight_shift": phase, "step": step}
    models = [_Model("rbf regression"), _Model("chart", candidate=True)]
    out = _summarise(rows, names, {"swing": models, "weight_shift": models}, 2, 0, kinds)
    swing = out["phases"]["swing"]
    # The planner's rival is the regression only; the chart has its own bars.
    assert swing["bars"]["interp_rmse_below_learnt_baselines"]["best_baseline"] == "rbf regression"
    assert swing["bars"]["interp_rmse_below_learnt_baselines"]["passed"]
    chart_bars = swing["candidate_bars"]["chart"]
    assert chart_bars["interp_rmse_below_learnt_baselines"]["passed"]
    assert chart_bars["time_ratio_to_regression"]["value"] == 20.0
    assert not chart_bars["time_ratio_to_regression"]["passed"]
    assert swing["methods"]["chart"]["candidate"]
    assert out["phases"]["step"]["methods"]["chart"]["candidate"]


# --- the chart on the shipped demos ----------------------------------------------------------
@pytest.fixture(scope="module")
def swing_chart():
    """The shipped swing chart (fitted at its shape, or read from the chart cache) and the
    shipped demos."""
    from drake_manifold.humanoid.shipped import load_default_demos, shipped_phase_charts

    return shipped_phase_charts()["swing"], load_default_demos()


@pytest.fixture(scope="module")
def plain_swing_chart(swing_chart):
    """The swing chart fitted here at the shipped shape without the Taylor continuation
    beyond the demos box (one fit of the 1440-pose chart for the tests that compare one)."""
    from drake_manifold.humanoid.planning.phase_chart import phase_chart

    _, demos = swing_chart
    sens = load_default_sensitivities(demos)["swing"]
    return phase_chart(
        "swing", demos["swing"], sens, extension="none", **shipped_chart_parameters("swing")
    )


def test_phase_chart_refuses_other_sensitivities(swing_chart):
    from drake_manifold.humanoid.planning.phase_chart import PhaseChart

    _, demos = swing_chart
    sens = load_default_sensitivities(demos)
    with pytest.raises(InputError, match="'weight_shift' phase for a 'swing' chart"):
        PhaseChart("swing").fit(demos["swing"], sens["weight_shift"])
    with pytest.raises(DataFileError, match="other demos"):
        PhaseChart("weight_shift").fit(demos["swing"], sens["weight_shift"])
    with pytest.raises(InputError, match="correction"):
        PhaseChart("swing", correction="exact")


def _between_demos(d: DemoSet, count: int, seed: int, neighbour: int):
    """``count`` random demos (indices) and the midpoints of their task values with their
    ``neighbour``-th nearest demo's: goals between the demo arcs."""
    i = np.random.default_rng(seed).choice(len(d), count, replace=False)
    j = np.argsort(np.linalg.norm(d.x[:, None] - d.x[None, i], axis=2), axis=0)[neighbour]
    return i, 0.5 * (d.x[i] + d.x[j])


def test_phase_chart_meets_goals_and_matches_the_optimiser(swing_chart):
    from drake_manifold.humanoid.skills.programs import SwingSkill

    chart, demos = swing_chart
    d = demos["swing"]
    i, goals = _between_demos(d, 4, seed=3, neighbour=5)
    poses, tangents, jacobians = chart.poses_and_tangents(goals)
    assert poses.converged.all() and poses.task_error.max() <= 1e-9
    assert tangents.shape == (4, 19, 4)
    # The Jacobians are the task map's, at the chart's pose before its ~1e-5 rad correction.
    _, exact = chart.phase_map.task_and_jacobian(poses.q)
    assert np.abs(jacobians - exact).max() < 1e-3 * np.abs(exact).max()
    # One unchecked chord step (the step planner's, which checks on its own) lands there too.
    q1, tangents1, jacobians1 = chart.first_step(goals)
    assert np.abs(q1 - poses.q).max() < 1e-9
    assert np.array_equal(tangents1, tangents) and np.array_equal(jacobians1, jacobians)
    skill = SwingSkill("left")
    for goal, q, qi in zip(goals, poses.q, d.q[i], strict=True):
        optimum = skill.solve(goal, qi).raise_if_failed().q
        assert np.abs(q - optimum).max() < 1e-3  # rad; the regression misses by more
    # The tangent is the optimiser's sensitivity at a demo.
    _, at_demo, _ = chart.poses_and_tangents(d.x[i[:1]])
    sens = load_default_sensitivities(demos)["swing"].G[i[0]]
    # Within the ridge's smoothing of the Hermite fit: 1.4e-3 on the shipped d = 4 demos.
    assert np.abs(at_demo[0] - sens).max() < 2e-3 * np.abs(sens).max()


def test_the_chart_tangents_interpolate_its_jacobian_in_one_product(swing_chart):
    chart, demos = swing_chart
    d = demos["swing"]
    i, between = _between_demos(d, 6, seed=5, neighbour=3)
    z_demo = chart.chart_coordinates(d.x[i])
    z_between = chart.chart_coordinates(between)
    for z, tolerance in ((z_demo, 1e-4), (z_between, 1e-3)):
        q, jacobian = chart.chart_poses(z, jacobian=True)
        q_t, tangents = chart.chart_poses_and_tangents(z)
        assert tangents.shape == jacobian.shape == (len(z), 19, 4)
        assert np.abs(q_t - q).max() < 1e-7
        assert np.abs(tangents - jacobian).max() < tolerance * np.abs(jacobian).max()
    # Beyond the box: the same Taylor continuation, on the tangents.
    z_out = z_between.copy()
    z_out[:, 1] = chart.box_lower_[1] - 0.3
    q, jacobian = chart.chart_poses(z_out, jacobian=True)
    q_t, tangents = chart.chart_poses_and_tangents(z_out)
    assert np.abs(q_t - q).max() < 2e-4  # rad: the tangents' error times the distance (1.1e-4)
    assert np.abs(tangents - jacobian).max() < 1e-2 * np.abs(jacobian).max()
    assert not np.allclose(q_t, chart.chart_(np.clip(z_out, chart.box_lower_, chart.box_upper_)))


def test_beyond_the_demos_box_the_chart_continues_by_its_taylor_polynomial(
    swing_chart, plain_swing_chart
):
    from drake_manifold.humanoid.skills.programs import SwingSkill

    chart, demos = swing_chart
    d, plain = demos["swing"], plain_swing_chart
    assert chart.extension == "taylor" and plain.describe()["extension"] == "none"
    # Continuous with a continuous derivative across the box face.
    z_face = chart.chart_coordinates(d.x[:1]).copy()
    z_face[0, 1] = chart.box_lower_[1]
    q_face, J_face = chart.chart_poses(z_face, jacobian=True)
    outward = z_face - np.array([[0.0, 1e-7, 0.0, 0.0]])
    q_out, J_out = chart.chart_poses(outward, jacobian=True)
    assert np.allclose(q_out, q_face - 1e-7 * J_face[:, :, 1], atol=1e-12)
    assert np.allclose(J_out, J_face, atol=1e-5)
    assert np.array_equal(chart.chart_poses(z_face), plain.chart_poses(z_face))
    # Without the continuation, goals beyond the box get the analytic Jacobian: the tangent
    # interpolant tends to its own affine tail out there.
    far = z_face - np.array([[0.0, 3.0, 0.0, 0.0]])
    for got, want in zip(plain.chart_poses_and_tangents(far), plain.chart_poses(far, True)):
        assert np.array_equal(got, want)
    # On the ground 5-8 mm beyond the widest demonstrated stance, where the interpolant's
    # own continuation is further off the optimiser, the polynomial is closer.
    widest = d.x[:, 1].min()
    goals = np.array(
        [
            [0.015, widest - 0.008, 0.0, 0.05],
            [-0.004, widest - 0.006, 0.0, 0.0],
            [0.028, widest - 0.007, 0.0, -0.1],
        ]
    )
    assert np.all(chart.chart_coordinates(goals)[:, 1] < chart.box_lower_[1])
    skill = SwingSkill("left")
    errors = {}
    for name, model in (("taylor", chart), ("none", plain)):
        q = model.correct(goals).q
        truth = np.array([skill.solve(g, p).raise_if_failed().q for g, p in zip(goals, q)])
        errors[name] = np.degrees(np.sqrt(np.mean((q - truth) ** 2, axis=1)))
    assert np.all(errors["taylor"] < errors["none"]) and errors["taylor"].max() < 0.1, errors


def test_mirrored_queries_answer_the_right_stance(swing_chart):
    from drake_manifold.humanoid.experiment.baselines import _baseline_phase_path
    from drake_manifold.humanoid.planning.step_planner import PhasePlan
    from drake_manifold.humanoid.robot.kinematics import PhaseTaskMap

    chart, demos = swing_chart
    left = demos["swing"].x[10:13] + np.array([0.001, 0.0005, 0.0, 0.01])
    left[:, 3] += 0.05  # turned steps: the yaw is mirrored too
    right = mirror_task(left, "swing")
    assert np.all(right[:, 3] == -left[:, 3])
    phase = PhasePlan("swing", "right", np.zeros((3, 19)), right, 0.0)
    path, _, goals = _baseline_phase_path(chart, phase, right=True)
    assert goals
    assert np.allclose(PhaseTaskMap("swing", "right").task_map(path), right, atol=1e-9)


def test_a_fixed_shape_fits_the_chart_of_that_shape_without_selection(
    swing_chart, plain_swing_chart
):
    """A fit at a fixed shape selects nothing, and gives the shipped chart's poses (which
    the shipped planner may have read from the chart cache) bit for bit inside the demos
    box, where the continuation beyond it plays no part."""
    from drake_manifold.humanoid.planning.phase_chart import PhaseChart

    shipped, demos = swing_chart
    fixed = plain_swing_chart
    assert fixed.epsilon_ == shipped.epsilon_
    assert fixed.selection_ == [] and fixed.held_out_rmse_ is None
    assert fixed.describe()["selection"] == "fixed shape"
    x = demos["swing"].x
    goals = 0.9 * x[5:8] + 0.1 * x.mean(axis=0)  # between demos, inside the box
    z = shipped.chart_coordinates(goals)
    assert np.all((z >= shipped.box_lower_) & (z <= shipped.box_upper_))
    assert np.array_equal(fixed.correct(goals).q, shipped.correct(goals).q)
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(InputError, match="shape must be a positive number"):
            PhaseChart("swing", shape=bad)


@pytest.mark.slow  # the held-out selection refits the 1440-pose chart for every fold
def test_a_selection_over_one_shape_is_the_fixed_shape_fit():
    from drake_manifold.humanoid.planning.phase_chart import phase_chart
    from drake_manifold.humanoid.shipped import load_default_demos

    demos = load_default_demos()
    sens = load_default_sensitivities(demos)["swing"]
    shape, axis_scales = SHIPPED_SHAPES["swing"], SHIPPED_AXIS_SCALES["swing"]
    selected = phase_chart(
        "swing", demos["swing"], sens, epsilon_grid=(shape,), axis_scales=axis_scales
    )
    fixed = phase_chart("swing", demos["swing"], sens, shape=shape, axis_scales=axis_scales)
    assert fixed.epsilon_ == selected.epsilon_
    goals = demos["swing"].x[5:8] + 1e-3
    assert np.allclose(fixed.correct(goals).q, selected.correct(goals).q, atol=1e-12)


@pytest.mark.slow  # 10-20 minutes a phase on the 1440 shipped demos
@pytest.mark.parametrize("kind", ["swing", "weight_shift"])
def test_the_shipped_shapes_are_the_ones_the_selection_picks(kind):
    """The shipped planner fits its charts at SHIPPED_SHAPES and SHIPPED_AXIS_SCALES; the
    trajectory selection on the shipped demos and sensitivities (seed 0: the shape grid,
    then the axis scales' coordinate search) must still pick them."""
    from drake_manifold.humanoid.planning.phase_chart import PhaseChart, _score
    from drake_manifold.humanoid.shipped import load_default_demos

    demos = load_default_demos()[kind]
    sens = load_default_sensitivities()[kind]
    table = PhaseChart(kind)._trajectory_selection(demos, sens.G)
    best = min(table, key=_score)
    assert best["c"] == pytest.approx(SHIPPED_SHAPES[kind], rel=1e-3)
    assert best["axis_scales"] == pytest.approx(list(SHIPPED_AXIS_SCALES[kind]), rel=1e-3)
    unit = [row for row in table if row["axis_scales"] == [1.0] * 4]
    assert best["held_out_trajectory_rmse"] < min(r["held_out_trajectory_rmse"] for r in unit)


# --- the step planner's chart mode ------------------------------------------------------------
@pytest.fixture(scope="module")
def chart_planner():
    """The shipped planner (chart mode, the default) and the same in anchor mode."""
    from drake_manifold.humanoid.planning.step_planner import StepPlanner

    return StepPlanner.default(), StepPlanner.default(phase_model="anchors")


def test_the_shipped_planner_is_in_chart_mode(chart_planner):
    from drake_manifold.humanoid.planning.step_planner import StepPlanner

    planner, anchors = chart_planner
    assert anchors.charts is None
    assert {k: c.shape for k, c in planner.charts.items()} == SHIPPED_SHAPES
    assert {k: c.axis_scales for k, c in planner.charts.items()} == SHIPPED_AXIS_SCALES
    with pytest.raises(InputError, match="phase_model must be one of"):
        StepPlanner.default(phase_model="charts")


@pytest.mark.parametrize("stance", ["left", "right"])
def test_chart_mode_meets_footholds_and_the_optimiser(chart_planner, stance):
    from drake_manifold.evaluation.protocol import path_optimality
    from drake_manifold.humanoid.skills.programs import SwingSkill, WeightShiftSkill

    planner, default = chart_planner
    box = planner.footholds_range(stance)
    start, target = box.sample(np.random.default_rng(7), 2)
    q0 = default.initial_pose(stance, start, 0.0)
    plan = planner.plan_step(q0, stance, target)
    assert np.array_equal(plan.weight_shift.path[0], q0)
    assert np.array_equal(plan.weight_shift.path[-1], plan.swing.path[0])
    swing = SwingSkill(stance)
    assert target.shape == (3,) and plan.target_foothold.shape == (3,)
    foothold = swing.task_map(plan.final_pose)
    assert np.linalg.norm(foothold - [target[0], target[1], 0.0, target[2]]) < 1e-9
    skills = {"swing": swing, "weight_shift": WeightShiftSkill(stance)}
    for phase in plan.phases:
        # A few via points against the optimiser (warm-started at the plan's own pose).
        few = phase.path[[0, 7, 15, 22, -1]]
        opt = path_optimality(skills[phase.name], few, q_init=few[0], cold=False)
        assert np.degrees(opt.rmse_per_joint) < 0.01  # the regression misses by 0.03-0.06
        assert np.allclose(skills[phase.name].task_map(phase.path), phase.task, atol=1e-9)


def test_chart_mode_refuses_wrong_charts(chart_planner):
    from drake_manifold.humanoid.planning.step_planner import StepPlanner

    planner, _ = chart_planner
    with pytest.raises(InputError, match="'swing' and 'weight_shift'"):
        StepPlanner.default(charts={"swing": planner.charts["swing"]})
    swapped = {"swing": planner.charts["weight_shift"], "weight_shift": planner.charts["swing"]}
    with pytest.raises(InputError, match="PhaseChart of the 'swing' phase"):
        StepPlanner.default(charts=swapped)


def test_regenerated_sensitivities_reproduce_the_shipped_ones(tmp_path, capsys):
    from drake_manifold.cli.main import main
    from drake_manifold.humanoid.shipped import (
        load_default_demos,
        load_sensitivity_folder,
        write_sensitivities,
    )

    demos = load_default_demos()
    index = np.array([0, 57, 213])
    few = {kind: d.subset(index) for kind, d in demos.items()}
    summary = write_sensitivities(tmp_path, few, show_progress=False)
    assert summary["swing"]["solver_statistics"]["solves"] == 3 * 8  # 2 d per demo
    back = load_sensitivity_folder(tmp_path, few)
    shipped = load_default_sensitivities(demos)
    for kind in back:
        assert np.allclose(back[kind].G, shipped[kind].G[index], rtol=1e-6, atol=1e-6)
    (tmp_path / "khr1hv_swing_sensitivities.npz").write_bytes(b"")
    with pytest.raises(DataFileError):
        load_sensitivity_folder(tmp_path, few)
    with pytest.raises(SystemExit):
        main(["humanoid", "sensitivities", "--help"])
    assert "--demos" in capsys.readouterr().out


def test_walk_offers_both_phase_models(capsys):
    from drake_manifold.cli.main import main

    with pytest.raises(SystemExit):
        main(["walk", "--help"])
    assert "--phase-model {chart,anchors}" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["walk", "--phase-model", "geodesic"])
    assert "invalid choice: 'geodesic'" in capsys.readouterr().err


@pytest.mark.parametrize("kind", ["swing", "weight_shift"])
def test_the_compiled_chart_features_give_the_numpy_poses_and_tangents(kind):
    """With the compiled kinematics the shipped chart's features are numpy's to two ulps
    (numpy's own ``exp`` of exponents whose sums of squares may round the other way, and
    ``r φ`` carries that ulp), so its poses and
    tangents (inside its box and beyond it, the Taylor continuation) are numpy's within
    what such a change of the features can move them through the weights (``|F| |W|``
    times two ulps, elementwise: the flat Gaussians' weights reach 1e7 and cancel), and its
    first chord step from the same chart poses is numpy's to 1e-12."""
    pytest.importorskip("numba")
    from drake_manifold.humanoid.planning.phase_chart import _chord_step, _first_order_features
    from drake_manifold.humanoid.shipped import shipped_phase_charts
    from drake_manifold.utils import numba_kernel

    chart = shipped_phase_charts()[kind]
    kinematics = chart.phase_map.kinematics
    interpolant = chart.tangent_chart_
    rng = np.random.default_rng(3)
    span = chart.box_upper_ - chart.box_lower_
    z = chart.box_lower_ + span * rng.uniform(-0.2, 1.2, (40, len(span)))
    assert len(span) == 4
    features = interpolant._features(z, False)
    compiled = np.empty_like(features)
    _first_order_features(z, interpolant.centres_by_axis, interpolant.eps2, compiled)
    np.testing.assert_allclose(compiled, features, rtol=4.5e-16, atol=0)

    ulp_reach = 4.5e-16 * (np.abs(features) @ np.abs(interpolant.value_weights))
    assert ulp_reach.max() > 1e-12  # the bound is the weights', not a tolerance of 1e-12
    saved = kinematics.compiled
    try:
        kinematics.compiled = True
        fast = chart.chart_poses_and_tangents(z)
        kinematics.compiled = False
        slow = chart.chart_poses_and_tangents(z)
        goals = z * chart.x_scale_ + chart.x_mean_  # the task values at z
        q, dq_dz, f, J, A = chart._chart_and_jacobians(goals)
    finally:
        kinematics.compiled = saved
    for a, b in zip(fast, slow, strict=True):
        assert np.all(np.abs(a - b) <= 1e-12 + ulp_reach_of(chart, z, a.shape, ulp_reach))

    stepped, G = q.copy(), np.empty_like(dq_dz)
    numba_kernel(_chord_step)(stepped, dq_dz, f, J, goals, np.asarray(chart.x_scale_), G)
    expected = q + (dq_dz @ np.linalg.solve(A, (goals - f)[..., None]))[..., 0]
    np.testing.assert_allclose(stepped, expected, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(G, dq_dz / chart.x_scale_[None, None, :])


def ulp_reach_of(chart, z, shape, ulp_reach):
    """``ulp_reach`` (the interpolant's outputs, poses then tangents) at ``z``, shaped as
    :meth:`chart_poses_and_tangents`'s poses ``(n, 19)`` or tangents ``(n, 19, 4)``; beyond
    the box the continuation's outputs are sums of the box point's and the mirror point's,
    so the bound there is taken as the largest over the points, doubled."""
    D = chart.joint_dim
    inside = np.all((z >= chart.box_lower_) & (z <= chart.box_upper_), axis=1)
    reach = np.where(inside[:, None], ulp_reach, 2 * ulp_reach.max(axis=0))
    part = reach[:, :D] if len(shape) == 2 else reach[:, D:].reshape(len(z), D, -1)
    return part


def test_a_grid_chart_is_evaluated_by_its_separable_sums():
    """An interpolant on a grid of centres (trajectories at one leading point, all at the
    same last coordinates) gives the dense product's values at goals sharing their leading
    coordinates, one or several groups of them; centres that are no grid get no
    separable form."""
    from drake_manifold.humanoid.planning.phase_chart import _SeparableChart
    from drake_manifold.learning.chart import _Interpolant

    rng = np.random.default_rng(0)
    lead, last = rng.normal(size=(7, 3)), np.linspace(-1.0, 1.0, 5)
    centres = np.array([[*f, s] for f in lead for s in last])[rng.permutation(35)]
    weights = rng.normal(size=(5 * 35 + 5, 3))
    interpolant = _Interpolant(centres, weights, 0.3)
    separable = _SeparableChart.of(interpolant)
    z = np.column_stack([np.tile(rng.normal(size=3), (6, 1)), np.linspace(-1.2, 1.2, 6)])
    np.testing.assert_allclose(separable(z), interpolant(z), rtol=0, atol=1e-12)
    two = np.vstack([z, z + [0.3, 0.0, -0.2, 0.1]])
    np.testing.assert_allclose(separable(two), interpolant(two), rtol=0, atol=1e-12)
    assert separable(rng.normal(size=(9, 4))) is None  # more groups than MAX_GROUPS
    moved = centres.copy()
    moved[0, 0] += 1e-3
    assert _SeparableChart.of(_Interpolant(moved, weights, 0.3)) is None


def test_the_weight_shift_chart_fits_its_demos_on_their_grid():
    """Demo task values within GRID_TOL of a grid (a weight shift's: one foothold per
    trajectory, the same values of s) are fitted on the grid; other demos unchanged."""
    from drake_manifold.humanoid.planning.phase_chart import GRID_TOL, _snapped_to_grid

    rng = np.random.default_rng(1)
    foothold = rng.normal(size=(4, 3))
    s = np.linspace(0.0, 1.0, 6)
    grid = np.array([[*f, v] for f in foothold for v in s])
    noisy = grid + rng.uniform(-0.1, 0.1, grid.shape) * GRID_TOL
    demos = DemoSet(rng.normal(size=(24, 19)), noisy, np.repeat(np.arange(4), 6))
    snapped = _snapped_to_grid(demos)
    assert np.abs(snapped.x - grid).max() < 0.2 * GRID_TOL
    assert len(np.unique(snapped.x[:, :3], axis=0)) == 4 and len(np.unique(snapped.x[:, 3])) == 6
    assert snapped.q is demos.q
    swing_like = DemoSet(demos.q, rng.normal(size=(24, 4)), demos.trajectory)
    assert _snapped_to_grid(swing_like) is swing_like
    off = DemoSet(demos.q, grid.copy(), demos.trajectory)
    off.x[0, 0] += 1e3 * GRID_TOL  # one pose off its trajectory's foothold
    assert _snapped_to_grid(off) is off


def test_the_shipped_weight_shift_chart_is_separable_and_so_is_its_planning():
    """The shipped weight-shift chart evaluates a weight shift's via points by its separable
    sums: the dense product's poses to its rounding floor (the flat Gaussians' weights
    cancel), and the step planner's weight shifts on them."""
    from drake_manifold.humanoid.shipped import shipped_phase_charts

    chart = shipped_phase_charts()["weight_shift"]
    assert chart.separable_ is not None and shipped_phase_charts()["swing"].separable_ is None
    box_lo, box_hi = chart.x_mean_ - chart.x_scale_, chart.x_mean_ + chart.x_scale_
    goals = np.tile(0.5 * (box_lo + box_hi), (30, 1))
    goals[:, 3] = np.linspace(0.0, 1.0, 30)
    z = chart.chart_coordinates(goals)
    fast = chart.chart_poses_and_tangents(z)
    separable, chart.separable_ = chart.separable_, None
    try:
        dense = chart.chart_poses_and_tangents(z)
    finally:
        chart.separable_ = separable
    np.testing.assert_allclose(fast[0], dense[0], rtol=0, atol=1e-5)
    np.testing.assert_allclose(fast[1], dense[1], rtol=0, atol=1e-5 * np.abs(dense[1]).max())
