"""Pushes, reactive re-planning, footsteps to a goal and from files, the push benchmark."""

from __future__ import annotations

import json

import numpy as np
import pytest
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.systems.framework import DiagramBuilder

from drake_manifold.cli.main import main
from drake_manifold.errors import DataFileError, InputError, UnreachableGoalError
from drake_manifold.humanoid.planning.footstep_files import load_footsteps
from drake_manifold.humanoid.planning.footsteps import (
    check_footsteps_in_range,
    footsteps_from_targets,
    footsteps_to_goal,
)
from drake_manifold.humanoid.planning.reactive import (
    capture_foothold,
    capture_point,
    double_support_holds,
    outside_support,
    replan_swing,
    replan_via_points,
    replan_weight_shift,
    support_box,
)
from drake_manifold.humanoid.planning.step_planner import StepPlanner
from drake_manifold.humanoid.robot.model import add_ground, add_khr1hv
from drake_manifold.humanoid.sim.scenario import WalkScenario
from drake_manifold.humanoid.sim.walk import run_walk
from drake_manifold.humanoid.systems.diagram import WalkStart
from drake_manifold.humanoid.systems.disturbances import Push, PushSource, parse_push, random_pushes
from drake_manifold.io.files import write_json
from drake_manifold.skills import ik as ik_module
from drake_manifold.skills.skill import Skill

START = WalkStart.default("left")


@pytest.fixture(scope="module")
def planner():
    return StepPlanner.default()


@pytest.fixture
def no_optimiser(monkeypatch):
    """Every path to the Drake optimiser raises: planning must use the manifolds alone."""

    class _Refused:
        def __init__(self, *args, **kwargs):
            raise AssertionError("the optimiser was called")

    def refuse(*args, **kwargs):
        raise AssertionError("the optimiser was called")

    # The solvers live in the IK skill base (drake_manifold.skills.ik) that every Drake skill uses.
    monkeypatch.setattr(ik_module, "SnoptSolver", _Refused)
    monkeypatch.setattr(ik_module, "IpoptSolver", _Refused)
    monkeypatch.setattr(Skill, "solve", refuse)
    monkeypatch.setattr(Skill, "solve_path", refuse)


# --- pushes ---------------------------------------------------------------------------------
def test_push_specs_parse_and_bad_ones_are_clear_errors():
    push = parse_push("1.8:0,5,0")
    assert push == Push(1.8, (0.0, 5.0, 0.0), 0.1) and push.impulse == pytest.approx(0.5)
    assert parse_push("2.5:-8,0,1e-1:0.05").duration_s == 0.05
    for bad in ("1.8:0,5", "x:0,0,0", "1.8:0,5,0:", "1.8:0,5,0:0", "-1:1,0,0", "1.8:nan,0,0"):
        with pytest.raises(InputError, match="bad push"):
            parse_push(bad)
    assert not push.active(1.79) and push.active(1.8) and not push.active(1.901)


def test_random_pushes_are_seeded_with_the_impulse():
    a = random_pushes(4, 0.6, 3, (0.3, 5.0))
    assert a == random_pushes(4, 0.6, np.random.default_rng(3), (0.3, 5.0))
    assert a != random_pushes(4, 0.6, 4, (0.3, 5.0))
    assert all(p.impulse == pytest.approx(0.6) and p.force[2] == 0.0 for p in a)
    assert [p.time_s for p in a] == sorted(p.time_s for p in a)
    with pytest.raises(InputError):
        random_pushes(2, -1.0, 0, (0.0, 1.0))


def test_push_source_outputs_the_active_forces_on_the_torso():
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(time_step=1e-3), builder)
    model = add_khr1hv(plant)
    add_ground(plant)
    plant.Finalize()
    source = PushSource(plant=plant, model=model, pushes=[Push(1.0, (3.0, -2.0, 0.0), 0.2)])
    context = source.CreateDefaultContext()
    port = source.GetOutputPort("spatial_forces")
    assert port.Eval(context) == []
    context.SetTime(1.1)
    (force,) = port.Eval(context)
    assert force.body_index == plant.GetBodyByName("torso", model).index()
    np.testing.assert_allclose(force.F_Bq_W.translational(), [3.0, -2.0, 0.0])
    np.testing.assert_allclose(source.active_force(1.25), 0.0)


# --- capture point and footholds ---------------------------------------------------------------
def test_capture_point_uses_omega_of_the_com_height():
    cp = capture_point(np.array([0.01, 0.0, 0.2]), np.array([0.14, -0.07, 0.0]), 0.2)
    omega = np.sqrt(9.81 / 0.2)
    assert omega == pytest.approx(7.0, abs=0.01)
    np.testing.assert_allclose(cp, [0.01 + 0.14 / omega, -0.07 / omega])
    with pytest.raises(InputError):
        capture_point(np.zeros(3), np.zeros(3), 0.0)


def test_support_and_capture_foothold():
    swing = support_box("swing")
    assert outside_support([0.0, 0.0], swing) == pytest.approx(-0.0305)  # inside: negative
    assert outside_support([0.08, 0.0], swing) == pytest.approx(0.03)
    both = support_box("weight_shift", np.array([0.0, -0.08]))
    assert outside_support([0.0, -0.06], both) < 0.0
    box = (np.array([-0.03, -0.09]), np.array([0.03, -0.07]))
    planned = np.array([0.01, -0.08])
    # Inside the stance sole: keep the plan. Ahead: step forward, within the learnt range.
    # A planned foothold of positions alone has the soles parallel (yaw 0).
    np.testing.assert_allclose(capture_foothold([0.0, 0.0], planned, box), [*planned, 0.0])
    np.testing.assert_allclose(capture_foothold([0.065, 0.0], planned, box), [0.025, -0.08, 0])
    np.testing.assert_allclose(capture_foothold([0.2, 0.0], planned, box), [0.03, -0.08, 0])
    # Towards the swing side: wider; away from it: the plan's width (no crossing).
    np.testing.assert_allclose(capture_foothold([0.0, -0.05], planned, box), [0.01, -0.09, 0])
    np.testing.assert_allclose(capture_foothold([0.0, 0.05], planned, box), [*planned, 0.0])
    # Between the stance sole and the planned foothold: landing as planned holds it.
    assert double_support_holds([0.0, -0.04], planned)
    assert not double_support_holds([0.08, 0.0], planned)
    assert not double_support_holds([0.0, 0.05], planned)  # past the stance sole's edge
    # From 1 cm inside the sole's edges the excess counts (the planner's default trigger).
    np.testing.assert_allclose(
        capture_foothold([0.0, -0.03], planned, box, inset=0.01), [0.01, -0.0895, 0.0]
    )


def test_a_capture_step_keeps_the_planned_heading_within_the_learnt_yaws():
    """A pushed robot that planned a turned step moves the foothold toward the capture
    point and keeps the heading, clipped to the learnt yaw range."""
    box = (np.array([-0.03, -0.09, -0.2]), np.array([0.03, -0.07, 0.2]))
    turned = np.array([0.01, -0.08, 0.15])
    np.testing.assert_allclose(capture_foothold([0.065, 0.0], turned, box), [0.025, -0.08, 0.15])
    np.testing.assert_allclose(
        capture_foothold([0.065, 0.0], [0.01, -0.08, 0.5], box), [0.025, -0.08, 0.2]
    )
    np.testing.assert_allclose(
        capture_foothold([0.0, 0.0], [0.01, -0.08, -0.5], box), [0.01, -0.08, -0.2]
    )
    with pytest.raises(InputError, match="planned foothold"):
        capture_foothold([0.0, 0.0], [0.01, -0.08, 0.0, 1.0], box)
    with pytest.raises(InputError, match="yaw range"):
        capture_foothold([0.0, 0.0], turned, (box[0], np.array([0.03, -0.07, -0.3])))


def test_a_turned_touch_down_holds_what_its_turned_sole_covers():
    """The double support of a turned swing sole is the hull of its turned outline: a
    capture point just beyond the parallel sole's toe but under the turned sole's corner
    is held, and one beside the parallel sole's toe, uncovered once it turns, is not."""
    from drake_manifold.humanoid.planning.reactive import CONTACT_HALF_EXTENTS as H

    f = np.array([0.0, -0.08])
    psi = 0.3
    c, s = np.cos(psi), np.sin(psi)
    corner = f + np.array([[c, -s], [s, c]]) @ (H * [1, -1])  # the turned front-right corner
    assert corner[0] > H[0]  # ahead of both parallel soles' toes
    beyond = corner - np.array([0.001, 0.0])
    assert double_support_holds(beyond, [*f, psi])
    assert not double_support_holds(beyond, f)
    toe = f + np.array([H[0] - 0.001, -H[1] + 0.001])  # the parallel sole's outer toe corner
    assert double_support_holds(toe, f) and not double_support_holds(toe, [*f, psi])


def test_a_swing_replan_keeps_the_planner_spacing_on_the_time_left():
    """The planner system, the bench and the timing tools re-plan the rest of a swing on
    the planner's via-point spacing over the time left, rounded up, at least 8."""
    assert replan_via_points(30, 0.5) == 15
    assert replan_via_points(30, 0.51) == 16
    assert replan_via_points(30, 1.0) == 30
    assert replan_via_points(30, 0.1) == replan_via_points(30, 0.0) == 8


def test_reactive_replans_stay_on_the_manifold_without_the_optimiser(planner, no_optimiser):
    q0 = planner.initial_pose("right", np.array([0.0, 0.08]), 0.5)
    plan = planner.plan_step(q0, "right", np.array([0.02, 0.08]))
    mid = len(plan.swing.path) // 2
    # A measured pose a little off the plan, mid swing: the rest goes to a new target.
    q_measured = plan.swing.path[mid] + 0.01 * np.sin(np.arange(19))
    target = np.array([0.03, 0.085])
    swing = replan_swing(planner, q_measured, "right", target)
    np.testing.assert_allclose(swing.task[-1], [*target, 0.0, 0.0], atol=1e-7)
    np.testing.assert_allclose(swing.task[0], swing.measured_task, atol=1e-6)
    assert np.all(swing.task[:, 2] >= -1e-7)
    assert 0.0 < swing.projection_rad < 0.05
    assert np.max(np.abs(np.diff(swing.path, axis=0))) < 0.1  # smooth
    # The weight shift: from the measured pose's projection onto the planned lift-off.
    q_ws = plan.weight_shift.path[5] + 0.005
    shift = replan_weight_shift(planner, q_ws, "right", plan.swing.path[0])
    np.testing.assert_array_equal(shift.path[-1], plan.swing.path[0])
    assert shift.measured_task[3] == pytest.approx(plan.weight_shift.task[5, 3], abs=0.05)


def test_a_replanned_swing_stays_as_low_as_the_demonstrated_swings(planner):
    """From mid-swing of a long step, the rest of the swing to its target keeps the sole at
    or below its measured height and the planner's clearance (the demonstrated arcs' apex),
    where the manifold holds the optimiser's poses."""
    from drake_manifold.humanoid.skills.programs import SwingSkill

    q0 = planner.initial_pose("left", np.array([-0.045, -0.085, -0.15]), 0.0)
    target = np.array([0.045, -0.085, 0.15])
    plan = planner.plan_step(q0, "left", target)
    q_mid = plan.swing.path[len(plan.swing.path) // 2]
    swing = replan_swing(planner, q_mid, "left", target)
    ceiling = max(swing.measured_task[2], planner.clearance)
    assert swing.task[:, 2].max() <= ceiling + 1e-7
    skill = SwingSkill("left")
    for k in (5, 10, 15):
        optimum = skill.solve(swing.task[k], swing.path[k]).raise_if_failed().q
        assert np.degrees(np.abs(swing.path[k] - optimum).max()) < 0.02


# --- footsteps to a goal and from files ---------------------------------------------------------
def test_footsteps_to_goal_stay_in_range_and_end_at_the_goal(planner):
    steps = footsteps_to_goal(planner, (0.3, 0.05), START.stance_xy, START.other_xy)
    check_footsteps_in_range(planner, steps, START.stance_xy, START.other_xy)
    last = {s.swing: s.xy for s in steps}
    np.testing.assert_allclose(0.5 * (last["left"] + last["right"]), [0.3, 0.05], atol=1e-3)
    with pytest.raises(UnreachableGoalError, match="within 40 steps"):
        footsteps_to_goal(planner, (3.0, 0.0), START.stance_xy, START.other_xy)
    with pytest.raises(UnreachableGoalError, match="within 5 steps"):
        footsteps_to_goal(planner, (0.3, 0.05), START.stance_xy, START.other_xy, max_steps=5)


def test_unreachable_goal_is_refused_before_the_simulation(planner, monkeypatch, capsys):
    from drake_manifold.humanoid.sim import walk

    def no_simulation(*args, **kwargs):
        raise AssertionError("the simulation was built")

    monkeypatch.setattr(walk, "build_walk_diagram", no_simulation)
    with pytest.raises(UnreachableGoalError):
        run_walk(WalkScenario(goal=(2.0, 0.5)), planner=planner, progress=False)
    assert main(["walk", "--to", "2,0.5", "--no-progress"]) == 1
    assert "cannot be reached" in capsys.readouterr().err
    assert main(["walk", "--to", "0.3", "--no-progress"]) == 1
    assert "X,Y" in capsys.readouterr().err


def test_footstep_files_with_bad_rows_are_refused_naming_the_row(planner, tmp_path):
    good = tmp_path / "plan.csv"
    good.write_text("x,y\n0.02,-0.04\n0.04,0.04\n")
    steps, rows = load_footsteps(good)
    assert steps == footsteps_from_targets([(0.02, -0.04), (0.04, 0.04)])
    assert rows[1] == "row 3 of plan.csv"
    check_footsteps_in_range(planner, steps, START.stance_xy, START.other_xy, rows)
    cases = {
        "nan.csv": ("x,y\n0.02,-0.04\nabc,0.04\n", DataFileError, "row 3"),
        "cols.csv": ("a,b\n0.02,-0.04\n", DataFileError, "columns x and y"),
        "stance.csv": ("x,y,stance\n0.02,-0.04,left\n0.04,0.04,left\n", DataFileError, "both"),
        "bad.json": ('{"footsteps": [[0.02, -0.04], [0.04]]}', DataFileError, "entry 1"),
        "text.json": ("[[0.02, -0.04], [0.04, true]]", DataFileError, "numbers"),
    }
    for name, (text, error, match) in cases.items():
        (tmp_path / name).write_text(text)
        with pytest.raises(error, match=match):
            load_footsteps(tmp_path / name)
    # A foothold outside the learnt range: step 2 (row 4) is 10 cm ahead of the left sole.
    far = tmp_path / "far.csv"
    far.write_text("x,y\n0.02,-0.04\n0.04,0.04\n0.14,-0.04\n")
    steps, rows = load_footsteps(far)
    with pytest.raises(InputError, match=r"footstep 2 \(row 4 of far.csv\).*outside the learnt"):
        check_footsteps_in_range(planner, steps, START.stance_xy, START.other_xy, rows)
    assert main(["walk", "--footsteps", str(far), "--no-progress"]) == 1
    js = tmp_path / "plan.json"
    js.write_text(json.dumps([{"target": [0.02, -0.04]}, {"target": [0.04, 0.04]}]))
    assert load_footsteps(js)[0] == steps[:2]


#: The phase durations and dwell the push times below were chosen for (1 s phases; the
#: default walk is faster).
FORMER_TIMING = {"phase_durations": [1.0, 1.0], "dwell_duration": 0.2}


# --- walks with pushes ------------------------------------------------------------------------
@pytest.fixture(scope="module")
def pushed_walks(planner):
    """One step (seed 7) pushed at mid swing (1.03 s on the default schedule): 0.3 N s
    outwards is recovered, 1.0 N s forwards falls (its capture point leaves the planned
    touch-down's double support, so the reactive planner moves the foothold first)."""
    fields = dict(steps=1, seed=7, final_hold=0.6, reactive=True)
    soft = WalkScenario(pushes=[Push(1.03, (0.0, 3.0, 0.0))], **fields)
    hard = WalkScenario(pushes=[Push(1.03, (10.0, 0.0, 0.0))], **fields)
    return (
        run_walk(soft, planner=planner, progress=False),
        run_walk(hard, planner=planner, progress=False),
    )


def test_a_soft_push_is_recovered(pushed_walks, tmp_path):
    soft, _ = pushed_walks
    assert soft["fell"] is False and soft["error"] is None
    assert soft["steps_completed"] == 1
    assert soft["pushes"] == [Push(1.03, (0.0, 3.0, 0.0)).to_json()]
    assert soft["settings"]["reactive"] is True
    assert soft["max_torso_tilt_deg"] > 1.0  # the push did move the robot
    path = write_json(tmp_path / "walk.json", soft)
    assert json.loads(path.read_text(), parse_constant=None)["pushes"] == soft["pushes"]


def test_a_hard_push_falls_and_is_reported(pushed_walks):
    _, hard = pushed_walks
    assert hard["fell"] is True
    assert hard["fall_time_s"] > 1.03 and "torso" in hard["fall_reason"]
    assert hard["steps_completed"] == 0
    # The reactive planner saw it and re-planned on the manifolds (recorded in the summary).
    assert hard["replan_count"] >= 1
    replan = hard["replans"][0]
    assert replan["time_s"] >= 1.03 and replan["phase"] == "swing"
    assert set(replan["reasons"]) <= {"capture_point", "deviation"}
    assert replan["planning_time_s"] > 0 and replan["capture_point_m"] is not None


def test_a_reactive_walk_without_pushes_walks_as_the_per_step_one(planner):
    """A reactive walk with no push triggers no re-plan and stands, as the per-step walk
    does (seed 1, 2 steps: the shipped phases track to within about 0.031 rad at lift-off,
    so a threshold below that re-planned the quiet walk and it fell by torso tilt)."""
    reactive = run_walk(WalkScenario(steps=2, seed=1, reactive=True), planner=planner,
                        progress=False)  # fmt: skip
    assert reactive["fell"] is False and reactive["error"] is None
    assert reactive["replan_count"] == 0


def test_an_inward_push_in_early_swing_lands_as_planned(planner):
    """Toward the swing foot the planned touch-down's double support holds the capture
    point, so the reactive planner keeps the foothold and the timing. Before that rule it
    moved the foothold out and landed within 0.35 s, and the landing threw the robot
    over the stance sole (seed 0, 0.75 N s). On the 1 ms reference contact: this push is at
    the edge of what the robot survives, and there the outcome depends on the contact's
    discretisation (the 10 ms default falls, 4 ms and 1 ms do not; docs/DESIGN.md §11.2)."""
    push = Push(1.45, (0.0, -7.5, 0.0))
    scenario = WalkScenario(
        steps=2, seed=0, pushes=[push], reactive=True, sim="legacy", **FORMER_TIMING
    )
    walk = run_walk(scenario, planner=planner, progress=False)
    assert walk["fell"] is False and walk["error"] is None
    assert walk["max_torso_tilt_deg"] > 10.0  # a real push
    assert not any("capture_point" in r["reasons"] for r in walk["replans"])


def test_walk_cli_pushes_and_random_pushes(tmp_path, capsys):
    assert main(["walk", "--push", "1.8:0,5", "--no-progress"]) == 1
    assert "T:FX,FY,FZ" in capsys.readouterr().err
    assert main(["walk", "--push-impulse", "0.3", "--no-progress"]) == 1
    assert "--pushes" in capsys.readouterr().err


# --- the push-recovery benchmark ----------------------------------------------------------------
def test_quick_push_benchmark_brackets_the_survived_impulse(planner, tmp_path):
    from drake_manifold.humanoid.experiment.push_bench import format_push_table, push_benchmark

    result = push_benchmark(
        seeds=(7,),
        phases=("mid_swing",),
        directions=("+y",),
        max_force=24.0,
        iterations=2,
        steps=1,
        planner=planner,
        json_path=tmp_path / "push.json",
        progress=False,
        final_hold=0.4,
    )
    (cell,) = result["cells"]
    for name in ("reactive", "per_step"):
        (run,) = cell["probes"][name]
        probes = run["probes"]
        # 24 N falls (1.5 N s sideways at mid swing); the survived force is the bracket's
        # low end: 12 N if that probe survived, else 0.
        assert probes[0] == {"force_n": 24.0, "survived": False}
        assert cell[f"{name}_median_ns"] == pytest.approx(1.2 if probes[1]["survived"] else 0.0)
    text = format_push_table(result)
    assert "mid_swing" in text and "ratio min" in text
    saved = json.loads((tmp_path / "push.json").read_text())
    assert saved["settings"]["iterations"] == 2 and "passed" in saved


def test_the_push_table_sets_the_reactive_walk_beside_the_capture_limit(monkeypatch):
    """Per cell the reactive walk is pushed first with the capturable limit itself: the
    table says on how many seeds it survives it, and the bar holds only when every cell
    one learnt step captures is survived on every seed."""
    from drake_manifold.humanoid.experiment import push_bench

    survived = {("mid_swing", 0): 0.9, ("mid_swing", 1): 0.5, ("late_swing", 0): 0.2,
                ("late_swing", 1): 0.2}  # fmt: skip
    seen = []

    def stand_in(push, reactive, seed, steps, planner, **kwargs):
        phase = "mid_swing" if push.time_s < 2.0 else "late_swing"
        seen.append((phase, seed, push.impulse, reactive, steps))
        return push.impulse <= survived[phase, seed] + 1e-9, {}

    monkeypatch.setattr(push_bench, "push_survives", stand_in)
    limits = {
        "cells": [
            {"phase": "mid_swing", "direction": "+x", "limit_ns": 0.6},
            {"phase": "late_swing", "direction": "-y", "limit_ns": 0.0},
        ],
        "settings": {"steps": 2, "push_step": 0},
    }
    result = push_bench.push_versus_capture(
        limits, seeds=(0, 1), iterations=3, planner=object(), progress=False
    )
    mid, late = result["cells"]
    assert [p["probes"][0]["force_n"] for p in mid["probes"]] == pytest.approx([6.0, 6.0])
    assert mid["survives_limit"] == [True, False] and not mid["at_least_limit"]
    assert mid["survived_ns"][0] >= 0.6 > mid["survived_ns"][1]
    assert late["survives_limit"] == [True, True]  # no learnt step captures: no bar
    assert result["passed"] is False
    assert result["limits"]["cells"] == limits["cells"]  # the table carries its analysis
    assert all(r and steps == 2 for _, _, _, r, steps in seen)  # the reactive walk
    text = push_bench.format_capture_table(result)
    assert "1/2 NO" in text and "no learnt step" in text and "NOT passed" in text
    survived["mid_swing", 1] = 0.7
    again = push_bench.push_versus_capture(
        limits, seeds=(0, 1), iterations=2, planner=object(), progress=False
    )
    assert again["passed"] is True
    with pytest.raises(InputError, match="push_capture_limits"):
        push_bench.push_versus_capture({"cells": []}, planner=object())


@pytest.mark.benchmark
@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="the reactive planner survives the same impulse as the per-step planner in all "
    "16 cells (ratio 1.0 at 0.125 N s, docs/results.md), against bars of 1.5x in every cell "
    "and 2x in the median one; strict, so a planner that meets them turns this red",
)
def test_full_push_benchmark_meets_the_bars(planner):
    from drake_manifold.humanoid.experiment.push_bench import format_push_table, push_benchmark

    result = push_benchmark(planner=planner, progress=False)
    print(format_push_table(result))
    assert result["passed"]["ratio_min"], result["ratio_min"]
    assert result["passed"]["ratio_median"], result["ratio_median"]


def test_bench_walk_push_cli_passes_its_options(monkeypatch, capsys):
    import drake_manifold.humanoid.experiment as experiment  # the face the command calls
    from drake_manifold.cli.main import main

    seen = {}

    def fake_benchmark(**kwargs):
        seen.update(kwargs)
        return {"passed": {"ratio_min": False, "ratio_median": True}}

    monkeypatch.setattr(experiment, "push_benchmark", fake_benchmark)
    monkeypatch.setattr(experiment, "format_push_table", lambda result: "the table")
    assert main(["bench", "walk-push", "--no-progress", "--seed", "3"]) == 1
    assert seen["progress"] is False and seen["seeds"] == (3,) and seen["json_path"] is None
    assert "the table" in capsys.readouterr().out
