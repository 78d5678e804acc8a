"""A walk as data: WalkScenario's YAML, its checks, and the walk it drives (with the fall
monitor)."""

from __future__ import annotations

import pytest

from drake_manifold.errors import InputError
from drake_manifold.humanoid.planning.step_planner import StepPlanner
from drake_manifold.humanoid.sim.scenario import (
    RandomPushes,
    ScenarioPush,
    WalkScenario,
    load_walk_scenario,
)
from drake_manifold.humanoid.sim.settings import SimulationSettings
from drake_manifold.humanoid.sim.walk import fall_check_times, run_walk, without_timing
from drake_manifold.humanoid.systems.disturbances import Push


@pytest.fixture(scope="module")
def planner():
    return StepPlanner.default()


def test_a_scenario_round_trips_its_yaml(tmp_path):
    scenario = WalkScenario(
        steps=3,
        seed=7,
        min_step=0.01,
        phase_durations=(0.9, 1.1),
        pushes=[Push(1.8, (0.0, 5.0, 0.0)), ScenarioPush(2.5, [8.0, 0.0, 0.0], 0.05)],
        random_pushes=(2, 0.3),
        reactive=True,
        sim="legacy",
        html="out/walk.html",
        keep_trace=True,
    )
    assert scenario.random_pushes == RandomPushes(2, 0.3)
    assert scenario.push_list()[0] == Push(1.8, (0.0, 5.0, 0.0))
    assert WalkScenario.from_yaml(scenario.to_yaml()) == scenario
    path = tmp_path / "walk.yaml"
    path.write_text(scenario.to_yaml())
    assert WalkScenario.from_yaml(path) == scenario
    assert WalkScenario.from_yaml(str(path)) == scenario
    # Fields left out keep the defaults; a scenario can sit under a key of a larger file.
    assert WalkScenario.from_yaml("seed: 3") == WalkScenario(seed=3)
    assert WalkScenario.from_yaml("") == WalkScenario()
    nested = load_walk_scenario(data="short: {steps: 2, goal: [0.1, 0.0]}", child_name="short")
    assert nested.steps == 2 and nested.goal == [0.1, 0.0] and nested.source == "goal"


def test_simulation_settings_by_preset_or_by_fields():
    custom = WalkScenario.from_yaml("sim: {time_step: 0.002, contact_approximation: similar}")
    assert custom.simulation() == SimulationSettings(
        name="custom", time_step=0.002, contact_approximation="similar"
    )
    assert WalkScenario.from_yaml(custom.to_yaml()) == custom
    assert WalkScenario(sim="legacy", time_step=0.002).simulation().time_step == 0.002
    assert WalkScenario(sim=None).simulation() == SimulationSettings.default()


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("steps: [1", "not valid YAML"),
        ("- 1", "mapping of field: value"),
        ("stride: 3", r"unknown to the schema"),
        ("steps: many", "walk scenario"),
        ("realtime_rate: true", "realtime_rate"),
        ("steps: 0", "steps must be >= 1"),
        ("seed: -1", "seed must be an integer >= 0"),
        ("first_stance: middle", "stance must be 'left' or 'right'"),
        ("goal: [0.1, 0]\nfootholds: [[0.02, -0.04]]", "at most one of goal"),
        ("phase_durations: [1.0]", "weight_shift, swing"),
        ("dwell_duration: -0.1", "dwell_duration"),
        ("pushes: [{time_s: -1, force: [1, 0, 0]}]", "push time must be >= 0"),
        ("pushes: [{time_s: 1, force: [1, 0]}]", "3 finite components"),
        ("random_pushes: {n: 2}", "need an impulse"),
        ("sim: fast", "unknown simulation settings"),
        ("sim: {time_step: 0.5}", "too coarse"),
        ("sim: {step: 0.001}", "sim has unknown fields"),
        ("time_step: 0", "positive number"),
        ("goal_heading_deg: 30", "needs a goal"),
        ("goal: [0.3, 0.1]\ngoal_heading_deg: .nan", "finite angle in degrees"),
        ("footholds: [[0.02, -0.04, 10, 1]]", r"\[x, y\] or \[x, y, heading_deg\]"),
    ],
)
def test_bad_yaml_and_bad_fields_are_clear_input_errors(text, match):
    with pytest.raises(InputError, match=match):
        WalkScenario.from_yaml(text)


def test_a_goal_with_a_heading_round_trips_and_older_scenarios_keep_facing_forward():
    """A goal heading (degrees in the scenario) reaches the goal walk in radians; a scenario
    written before the field existed reads back as the same walk, facing forward."""
    scenario = WalkScenario(goal=(0.3, 0.1), goal_heading_deg=30.0, footholds=None)
    assert WalkScenario.from_yaml(scenario.to_yaml()) == scenario
    x, y, heading = scenario.goal_pose()
    assert (x, y) == (0.3, 0.1) and heading == pytest.approx(0.5235987755982988)
    old = WalkScenario.from_yaml("goal: [0.3, 0.1]")
    assert old.goal_heading_deg is None and old.goal_pose() == (0.3, 0.1)
    turned = WalkScenario.from_yaml("footholds: [[0.02, -0.04, 15], [0.04, 0.04]]")
    assert turned.footholds == [[0.02, -0.04, 15.0], [0.04, 0.04]]


def test_bad_sources_are_input_errors(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        WalkScenario.from_yaml(tmp_path / "missing.yaml")
    with pytest.raises(InputError, match="no scenario named 'long'"):
        load_walk_scenario(data="short: {steps: 2}", child_name="long")
    with pytest.raises(InputError, match="exactly one of filename and data"):
        load_walk_scenario()
    with pytest.raises(InputError, match="steps must be >= 1"):
        WalkScenario(steps=0)
    scenario = WalkScenario()
    scenario.seed = -2  # changed after construction: run_walk checks it again
    with pytest.raises(InputError, match="seed must be an integer >= 0"):
        run_walk(scenario, planner=object())


def test_the_fall_checks_keep_the_first_walks_schedule():
    first, second = fall_check_times([0.12, 0.2], 0.05)
    assert first == pytest.approx([0.05, 0.1, 0.12]) and second == pytest.approx([0.17, 0.2])
    assert first[-1] == 0.12 and second[-1] == 0.2  # each step's end exactly


def test_a_scenario_walk_is_the_walk_of_its_fields(planner):
    """The YAML-driven walk and the one built from the same fields in Python are one walk
    (every summary field but the wall-clock ones)."""
    from_yaml = WalkScenario.from_yaml("steps: 2\nseed: 4\nmin_step: 0.022\nsim: default")
    from_fields = WalkScenario(steps=2, seed=4, min_step=0.022)
    a = without_timing(run_walk(from_yaml, planner=planner, progress=False))
    b = without_timing(run_walk(from_fields, planner=planner, progress=False))
    assert a == b
    assert not a["fell"] and a["steps_completed"] == 2
    assert a["settings"]["min_step_m"] == 0.022 and a["seed"] == 4


def test_the_fall_monitor_stops_a_pushed_walk(planner):
    """A hard sideways push in the first weight shift: the monitor ends the walk at the
    first fall check after the fall, with the summary's fall fields (the pre-scenario walk
    fell at 0.90 s on this push)."""
    scenario = WalkScenario(steps=2, seed=0, pushes=[Push(0.8, (0.0, 60.0, 0.0), 0.2)])
    summary = run_walk(scenario, planner=planner, progress=False)
    assert summary["fell"] is True and summary["error"] is None
    assert summary["fall_time_s"] == pytest.approx(0.9)
    assert summary["sim_time_s"] == summary["fall_time_s"]
    assert summary["steps_completed"] == 0 and summary["foothold_errors_m"] == []
    assert "torso" in summary["fall_reason"]
    assert summary["max_torso_tilt_deg"] > 30.0 or summary["min_torso_height_m"] < 0.12
    # The fall at 0.9 s cut the push: the summary lists the 0.1 s (6 N s) that acted.
    (push,) = summary["pushes"]
    assert push["duration_s"] == pytest.approx(0.1) and push["impulse_ns"] == pytest.approx(6.0)
    assert push["scheduled_duration_s"] == 0.2 and summary["pushes_not_applied"] == []


def test_pushes_given_as_mappings_are_read_and_bad_ones_named():
    scenario = WalkScenario(pushes=[{"time_s": 1.75, "force": [6.0, 0.0, 0.0]}])
    (push,) = scenario.push_list()
    assert push.time_s == 1.75 and tuple(push.force) == (6.0, 0.0, 0.0)
    with pytest.raises(InputError, match="unknown field"):
        WalkScenario(pushes=[{"time": 1.75, "force": [6.0, 0.0, 0.0]}])
    with pytest.raises(InputError, match="each push is"):
        WalkScenario(pushes=[1.75])
