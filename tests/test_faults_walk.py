"""Walks and pushes that never lie, refuse bad input early and never end in a traceback.

Each test drives what a user did (a command line through ``main`` in-process, or the Python
API) and checks what must happen; the walk itself is replaced where the input must be
refused before it starts, so that a refusal that comes too late fails the test at once.
"""

import errno
import json
from types import SimpleNamespace

import numpy as np
import pytest
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.systems.framework import DiagramBuilder

from drake_manifold.cli.main import main
from drake_manifold.errors import DataFileError, InputError, UnreachableGoalError
from drake_manifold.humanoid.planning.footstep_files import load_footsteps
from drake_manifold.humanoid.planning.footsteps import footsteps_to_goal
from drake_manifold.humanoid.robot.model import add_khr1hv
from drake_manifold.humanoid.sim import walk
from drake_manifold.humanoid.sim._walk_summary import disturbance_summary
from drake_manifold.humanoid.sim.scenario import WalkScenario
from drake_manifold.humanoid.systems.diagram import WalkStart
from drake_manifold.humanoid.systems.disturbances import (
    ROBOT_MASS_KG,
    Push,
    PushSource,
)


def _walk_started(*args, **kwargs):
    raise AssertionError("the walk started despite a bad input")


@pytest.fixture
def no_walk(monkeypatch):
    monkeypatch.setattr(walk, "run_walk", _walk_started)
    monkeypatch.setattr(walk, "run_default_walk", _walk_started)


def _refused(argv, capsys, *needles):
    """Run ``drake-manifold ARGV``: exit 1 and one stderr line holding every needle."""
    assert main(argv) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("drake-manifold: error:") and "\n" not in err, err
    for needle in needles:
        assert needle in err, err
    return err


# --- outputs ------------------------------------------------------------------------------


def test_walk_with_one_file_for_json_and_html_is_refused_before_walking(tmp_path, no_walk, capsys):
    same = str(tmp_path / "out.json")
    _refused(["walk", "--json", same, "--html", same], capsys, "--json and --html", "same file")
    with pytest.raises(InputError, match="same file"):
        WalkScenario(html=same, json_path=same)


def test_walk_writing_its_summary_over_its_footsteps_file_is_refused(tmp_path, no_walk, capsys):
    plan = tmp_path / "plan.csv"
    plan.write_text("x,y\n0.02,-0.04\n")
    _refused(["walk", "--footsteps", str(plan), "--json", str(plan)], capsys, "overwrite")
    assert plan.read_text() == "x,y\n0.02,-0.04\n"


def test_a_recording_that_cannot_be_written_is_not_listed_in_the_kept_summary(
    tmp_path, monkeypatch
):
    """On a full disk the summary is kept and lists only itself, and the error names the
    recording."""

    def full_disk(path, data):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(walk, "write_atomic_bytes", full_disk)
    scenario = WalkScenario(html=tmp_path / "w.html", json_path=tmp_path / "w.json")
    summary = {"fell": False, "files": {}}
    viewer = SimpleNamespace(StaticHtml=lambda: "<html></html>")
    with pytest.raises(OSError, match=r"cannot write the recording .*w\.html"):
        walk.write_walk_outputs(summary, scenario, viewer)
    kept = json.loads((tmp_path / "w.json").read_text())
    assert kept["files"] == {"json": str(tmp_path / "w.json")}
    assert summary["files"] == kept["files"]


# --- pushes -------------------------------------------------------------------------------


def test_a_push_shorter_than_the_simulation_step_is_refused_with_the_shortest(no_walk, capsys):
    _refused(
        ["walk", "--steps", "1", "--push", "1.001:2000,0,0:0.002"],
        capsys,
        "0.002 s",
        "at least 0.01 s",
    )
    with pytest.raises(InputError, match="at least 0.001 s"):
        WalkScenario(steps=1, sim="legacy", pushes=[Push(1.0, (5.0, 0.0, 0.0), 0.0005)])


@pytest.fixture(scope="module")
def plant_4ms():
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(time_step=4e-3), builder)
    model = add_khr1hv(plant)
    plant.Finalize()
    return plant, model


def test_a_push_off_the_plant_steps_delivers_its_full_impulse(plant_4ms):
    """A 6 ms push from 1.001 s on a 4 ms plant: the forces the plant holds over its steps
    add up to the push's impulse (not 4 ms of it), and so do two overlapping pushes."""
    plant, model = plant_4ms
    pushes = [Push(1.001, (2000.0, 0.0, 0.0), 0.006), Push(1.0035, (0.0, 100.0, 0.0), 0.0101)]
    source = PushSource(plant=plant, model=model, pushes=pushes)
    context = source.CreateDefaultContext()
    port = source.GetOutputPort("spatial_forces")
    h = plant.time_step()
    impulse = np.zeros(3)
    for k in range(240, 265):  # 0.96 s .. 1.06 s
        context.SetTime(k * h)
        for applied in port.Eval(context):
            impulse += applied.F_Bq_W.translational() * h
    np.testing.assert_allclose(impulse, [2000.0 * 0.006, 100.0 * 0.0101, 0.0], rtol=1e-9)


def test_the_push_bounds_are_stated_for_the_robots_mass(plant_4ms):
    plant, model = plant_4ms
    assert plant.CalcTotalMass(plant.CreateDefaultContext(), [model]) == pytest.approx(
        ROBOT_MASS_KG
    )


@pytest.mark.parametrize(
    "argv, needles",
    [
        (["--push", "1:1e300,0,0"], ["at most 15500 N", "1000 g"]),
        (["--push", "1:2000,0,0"], ["at most 15.8 N s", "10 m/s", "200 N s"]),
        (["--pushes", "1", "--push-impulse", "1e300"], ["at most 15.8 N s", "10 m/s"]),
        (["--pushes", "1000000000", "--push-impulse", "0.5"], ["at most 1000 random pushes"]),
    ],
)
def test_absurd_pushes_are_refused_before_walking(argv, needles, no_walk, capsys):
    _refused(["walk", "--steps", "2", *argv], capsys, *needles)


def test_pushes_at_or_past_the_walks_end_are_refused_before_walking(no_walk, capsys):
    """A 1-step walk ends at 1.95 s (0.3 s settling, a 1.15 s step, 0.5 s final hold)."""
    for push in ("100:5,0,0", "1.95:5,0,0", "1.9:5,0,0"):
        _refused(["walk", "--steps", "1", "--push", push], capsys, "after the walk's end at 1.95 s")
    # One that ends exactly with the walk acts in full: accepted.
    WalkScenario(steps=1, pushes=[Push(1.85, (5.0, 0.0, 0.0), 0.1)])


def test_pushes_past_the_end_of_a_goal_walk_are_refused_once_its_steps_are_known():
    scenario = WalkScenario(goal=[0.05, 0.0], pushes=[Push(2.0, (5.0, 0.0, 0.0))])
    assert len(walk.walk_pushes(scenario, 2)) == 1  # 2 steps: the walk ends at 3.1 s
    with pytest.raises(InputError, match="after the walk's end at 1.95 s"):
        walk.walk_pushes(scenario, 1)


def test_random_pushes_all_end_within_a_walk_with_a_short_final_hold():
    scenario = WalkScenario(steps=1, final_hold=0.0, random_pushes=(200, 0.5))
    pushes = walk.walk_pushes(scenario, 1)
    assert len(pushes) == 200
    assert max(p.end_s for p in pushes) <= scenario.end_time(1) + 1e-12


def test_the_summary_lists_only_the_impulse_that_acted():
    """A walk that ended (a fall) at 0.9 s: the push of 0.8-1.0 s acted for 0.1 s, the one
    at 1.5 s never."""
    pushes = [Push(0.8, (0.0, 60.0, 0.0), 0.2), Push(1.5, (5.0, 0.0, 0.0))]
    out = disturbance_summary(pushes, SimpleNamespace(replans=[]), 0.9)
    (cut,) = out["pushes"]
    assert cut["duration_s"] == pytest.approx(0.1)
    assert cut["impulse_ns"] == pytest.approx(6.0)
    assert cut["scheduled_impulse_ns"] == pytest.approx(12.0)
    assert out["pushes_not_applied"] == [pushes[1].to_json()]


# --- steps and goals ----------------------------------------------------------------------


@pytest.fixture(scope="module")
def planner():
    from drake_manifold.humanoid.planning.step_planner import StepPlanner

    return StepPlanner.default()


def test_a_goal_farther_than_the_budget_allows_is_refused_before_planning(planner):
    start = WalkStart.default("left")
    with pytest.raises(UnreachableGoalError, match="countless steps"):
        footsteps_to_goal(planner, (1e308, 0.0), start.stance_xy, start.other_xy, "left", 1000)
    with pytest.raises(UnreachableGoalError, match=r"needs at least 47 steps.*budget of 40"):
        footsteps_to_goal(planner, (5.0, 0.0), start.stance_xy, start.other_xy, "left", 40)


@pytest.mark.parametrize(
    "argv, needles",
    [
        (["--to", "1e308,0", "--max-steps", "100000000"], ["max_steps", "at most 1000"]),
        (["--steps", "1000000000"], ["steps must be at most 1000"]),
        (["--steps", "3", "--to", "0.1,0"], ["--steps", "--to", "drop one"]),
        (["--min-step", "0.02", "--to", "0.1,0"], ["--min-step", "--to"]),
    ],
)
def test_step_counts_and_sources_that_cannot_be_walked_are_refused(argv, needles, no_walk, capsys):
    _refused(["walk", *argv], capsys, *needles)


def test_a_footsteps_file_with_more_steps_than_a_walk_takes_is_refused(tmp_path):
    plan = tmp_path / "long.csv"
    long = "".join(f"{0.02 * k:.2f},{(-1) ** (k + 1) * 0.04}\n" for k in range(1001))
    plan.write_text(long)
    with pytest.raises(InputError, match="at most 1000"):
        WalkScenario(footsteps_file=plan)
    # ... and when the file grew after the scenario was checked.
    plan.write_text("0.02,-0.04\n")
    scenario = WalkScenario(footsteps_file=plan)
    plan.write_text(long)
    with pytest.raises(InputError, match="at most 1000"):
        walk.walk_footsteps(scenario, planner=None)


@pytest.mark.parametrize(
    "data",
    [
        "x,y\n0.02,-0.04\n".encode("utf-16"),
        "x,y\n0.02,-0.04\n".encode("utf-16-le"),
        bytes(range(256)),
    ],
    ids=["utf-16", "utf-16-without-bom", "binary"],
)
def test_a_footsteps_file_that_is_not_utf8_text_is_named_and_refused(
    data, tmp_path, no_walk, capsys
):
    plan = tmp_path / "plan.csv"
    plan.write_bytes(data)
    with pytest.raises(DataFileError, match="plan.csv is not UTF-8 text"):
        load_footsteps(plan)
    _refused(["walk", "--footsteps", str(plan), "--json", str(tmp_path / "w.json")], capsys,
             "not UTF-8 text")  # fmt: skip


@pytest.mark.parametrize(
    "push, message",
    [
        ({"time_s": "soon", "force": [1.0, 0.0, 0.0]}, "push time must be a number"),
        ({"time_s": 1.0, "force": ["a", 0.0, 0.0]}, "3 finite components"),
        ({"time_s": 1.0, "force": [1.0, 0.0, 0.0], "duration_s": None}, "push duration must"),
    ],
)
def test_a_push_of_the_python_api_with_a_bad_field_is_an_input_error(push, message):
    with pytest.raises(InputError, match=message):
        WalkScenario(steps=1, pushes=[push])


# --- the second hostile pass over the walk ----------------------------------------------------


def test_a_figure_matplotlib_cannot_write_is_refused_before_walking(tmp_path, no_walk, capsys):
    figure = tmp_path / "top.jpg2"
    _refused(["walk", "--steps", "2", "--figure", str(figure)], capsys, "'.jpg2'", ".png")


def test_a_footsteps_json_with_an_unknown_key_or_a_huge_number_is_refused(tmp_path):
    typo = tmp_path / "typo.json"
    typo.write_text('{"footsteps": [{"target": [0.03, -0.045], "heading": 10}]}')
    with pytest.raises(DataFileError, match=r"unknown key\(s\) \['heading'\].*heading_deg"):
        load_footsteps(typo)
    huge = tmp_path / "huge.json"
    huge.write_text("[[1" + "0" * 400 + ", 0.0]]")
    with pytest.raises(DataFileError, match="footstep 0"):
        load_footsteps(huge)


def test_a_campaign_with_too_many_steps_leaves_no_folder(tmp_path, capsys):
    out = tmp_path / "poisoned"
    argv = ["walks", "--seeds", "0", "--steps", "1001", "--out", str(out), "--no-progress"]
    _refused(argv, capsys, "steps must be at most 1000")
    assert not out.exists()


def test_api_footholds_out_of_the_learnt_range_are_refused_before_simulating(planner):
    scenario = WalkScenario(footholds=[[0.09, -0.04]])  # 9 cm ahead: outside the ±5.5 cm box
    with pytest.raises(InputError, match="footstep 0.*outside the learnt footholds range"):
        walk.walk_footsteps(scenario, planner)


@pytest.mark.parametrize(
    "fields, message",
    [
        ({"goal": ["x", 0.0]}, "goal expects"),
        ({"goal": [0.3, float("nan")]}, "goal expects"),
        ({"reactive": "false"}, "reactive must be true or false"),
    ],
)
def test_api_scenario_fields_of_the_wrong_kind_are_input_errors(fields, message):
    with pytest.raises(InputError, match=message):
        WalkScenario(**fields)


def test_a_check_period_shorter_than_a_plant_step_is_refused():
    # 1e-6 s listed 2.3 million fall checks for a 2.3 s walk before it started.
    with pytest.raises(InputError, match="fall_check_period 1e-06 s is shorter than the plant"):
        walk.SimulationSettings(fall_check_period=1e-6)


def test_a_goal_behind_needs_no_equals_sign_on_the_command_line():
    from drake_manifold.cli.main import joined_signed_values

    assert joined_signed_values(["walk", "--to", "-0.3,0"]) == ["walk", "--to=-0.3,0"]
    assert joined_signed_values(["walk", "--to", "0.3,0"]) == ["walk", "--to", "0.3,0"]
    assert joined_signed_values(["walk", "--to", "--json"]) == ["walk", "--to", "--json"]


@pytest.mark.parametrize(
    "goal, most",
    [
        ((0.0, 0.1), 36),
        ((0.1, 0.1), 21),
        ((0.1, 0.1, np.radians(45)), 13),
        ((1.0, 0.5, np.pi / 2), 32),
    ],
)
def test_goals_to_the_side_are_walked_facing_them_when_that_is_shorter(planner, goal, most):
    # Side-stepping moves the soles about 2 mm a step in the learnt range, so a goal 10 cm to
    # the left is turned to, walked to and turned at (35 steps; 46 before, over the budget).
    start = WalkStart.default("left")
    steps = footsteps_to_goal(planner, goal, start.stance_xy, start.other_xy, "left", 40)
    assert len(steps) <= most


def test_a_wandering_walk_needs_no_step_count(tmp_path, no_walk, monkeypatch):
    # The default walk's forward minimum step is not imposed on a wandering one: it starts.
    monkeypatch.chdir(tmp_path)
    with pytest.raises(AssertionError, match="the walk started"):
        main(["walk", "--wander", "--json", "w.json", "--no-progress"])
