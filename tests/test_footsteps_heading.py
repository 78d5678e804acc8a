"""Footsteps with a heading: random walks that turn, goal walks that end facing a heading,
and footstep files with headings (pure generators, on a stand-in planner whose footholds
range comes from the skills' task space)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drake_manifold.errors import DataFileError, InputError, UnreachableGoalError
from drake_manifold.humanoid.planning.footstep_files import load_footsteps
from drake_manifold.humanoid.planning.footsteps import (
    Footstep,
    check_footsteps_in_range,
    footholds_box,
    footsteps_to_goal,
    inverse_foothold,
    random_footsteps,
)
from drake_manifold.humanoid.skills.task_space import (
    SWING_REGION_LEFT,
    YAW_LENGTH_M,
    foothold_region,
    region_for,
)

START = ((0.0, 0.04), (0.0, -0.04))


class RangePlanner:
    """Only what the footstep generators ask of a StepPlanner: its 3-D footholds range."""

    def footholds_range(self, stance):
        return region_for(foothold_region(SWING_REGION_LEFT, "swing"), stance, "foothold")


@pytest.fixture
def planner():
    return RangePlanner()


def test_a_footstep_keeps_its_heading_wrapped():
    step = Footstep("left", (0.1, -0.04), 3 * math.pi / 2)
    assert step.heading == pytest.approx(-math.pi / 2)
    assert Footstep("left", (0, 0), -math.pi).heading == pytest.approx(math.pi)
    with pytest.raises(InputError, match="heading must be finite"):
        Footstep("left", (0, 0), math.nan)


@pytest.mark.parametrize("seed", range(5))
def test_a_twenty_step_random_walk_turns_and_travels(planner, seed):
    """20 random steps on seeds 0-4 turn through at least 30 degrees and carry the feet at
    least 10 cm from the start; every step, and the next step's start, is in range."""
    steps = random_footsteps(planner, 20, seed, *START)
    headings = np.unwrap([0.0] + [s.heading for s in steps])
    assert math.degrees(headings.max() - headings.min()) >= 30.0
    end = 0.5 * (steps[-1].xy + steps[-2].xy)
    assert np.hypot(*end) >= 0.10
    check_footsteps_in_range(planner, steps, *START)
    assert random_footsteps(planner, 20, seed, *START) == steps


def _step_lengths(steps, start):
    """Each footstep's dx (m): its target ahead of the stance sole, along the sole's heading."""
    feet = {"left": np.array([*start[0], 0.0]), "right": np.array([*start[1], 0.0])}
    lengths = []
    for step in steps:
        stance = feet[step.stance]
        lengths.append((step.xy - stance[:2]) @ [math.cos(stance[2]), math.sin(stance[2])])
        feet[step.swing] = step.pose
    return np.array(lengths)


@pytest.mark.parametrize("seed", range(5))
def test_a_wandering_random_walk_reaches_both_ends_of_the_step_lengths(planner, seed):
    """20 steps drawn both ways with half of them the longest: the step lengths span the
    footholds range's dx less its margins, forward and backward, and all stay in range."""
    lower, upper = footholds_box(planner, "left")
    steps = random_footsteps(planner, 20, seed, *START, forward=False, long_steps=0.5)
    lengths = _step_lengths(steps, START)
    assert lengths.max() == pytest.approx(upper[0] - 0.003)
    assert lengths.min() == pytest.approx(lower[0] + 0.003)
    check_footsteps_in_range(planner, steps, *START)
    uniform = random_footsteps(planner, 20, seed, *START, forward=False)
    assert np.ptp(_step_lengths(uniform, START)) < np.ptp(lengths)


def test_long_steps_must_be_a_fraction(planner):
    for bad in (-0.1, 1.5, math.nan, "half", True):
        with pytest.raises(InputError, match="long_steps must be a fraction"):
            random_footsteps(planner, 2, 0, *START, long_steps=bad)


def test_random_forward_steps_go_forward_along_the_stance_sole(planner):
    steps = random_footsteps(planner, 12, 3, *START, min_step=0.02)
    feet = {"left": np.array([0.0, 0.04, 0.0]), "right": np.array([0.0, -0.04, 0.0])}
    for step in steps:
        stance = feet[step.stance]
        d = step.xy - stance[:2]
        forward = d @ [math.cos(stance[2]), math.sin(stance[2])]
        assert forward >= 0.02 - 1e-12
        feet[step.swing] = step.pose


def test_a_goal_walk_to_a_heading_is_near_the_longest_step_count(planner):
    """To (1.0, 0.5) facing 90 degrees: at most 1.5x the steps of a walk that turns to the
    goal, walks and turns to the heading always at the range's longest step and turn."""
    goal = (1.0, 0.5, math.radians(90))
    steps = footsteps_to_goal(planner, goal, *START, max_steps=200)
    check_footsteps_in_range(planner, steps, *START)
    lower, upper = footholds_box(planner, "left")
    margin = 0.003
    stride = upper[0] - margin
    turn_step = upper[2] - margin / YAW_LENGTH_M
    bearing = math.atan2(0.5, 1.0)
    turn = abs(bearing) + abs(goal[2] - bearing)
    reference = math.ceil(math.hypot(1.0, 0.5) / stride) + math.ceil(turn / turn_step)
    assert len(steps) <= 1.5 * reference
    assert steps[-1].heading == pytest.approx(goal[2]) and steps[-2].heading == pytest.approx(
        goal[2]
    )
    centre = 0.5 * (steps[-1].xy + steps[-2].xy)
    np.testing.assert_allclose(centre, goal[:2], atol=1.5e-3)


def test_a_goal_walk_without_heading_keeps_facing_forward(planner):
    steps = footsteps_to_goal(planner, (0.3, 0.05), *START)
    # The plan ends with both soles within 1 mm of their places, the yaw scaled.
    yaw_tolerance = 1e-3 / YAW_LENGTH_M
    assert abs(steps[-1].heading) <= yaw_tolerance and abs(steps[-2].heading) <= yaw_tolerance
    with pytest.raises(UnreachableGoalError, match="turns it at most"):
        footsteps_to_goal(planner, (0.0, 0.0, math.pi), *START, max_steps=3)


def test_a_turned_footstep_out_of_range_is_refused_naming_the_step(planner):
    steps = (Footstep("left", (0.0, -0.04), math.radians(40)),)
    with pytest.raises(InputError, match=r"footstep 0: .* deg .* outside the learnt"):
        check_footsteps_in_range(planner, steps, *START)


def test_the_next_step_starts_in_range_or_the_plan_is_refused(planner):
    """A long turned step whose stance sole, seen from the landed sole, leaves the range."""
    lower, upper = footholds_box(planner, "left")
    corners = np.array(
        [[upper[0], dy, yaw] for dy in (lower[1], upper[1]) for yaw in (lower[2], upper[2])]
    )
    f = corners[np.argmin(inverse_foothold(corners)[:, 1])]
    assert inverse_foothold(f)[1] < footholds_box(planner, "right")[0][1] - 5e-4
    heading = float(f[2])
    steps = (
        Footstep("left", (f[0], 0.04 + f[1]), heading),
        Footstep("right", (f[0] + 0.04, 0.04), heading),
    )
    with pytest.raises(InputError, match="where the next step starts"):
        check_footsteps_in_range(planner, steps, *START)


def test_footstep_files_carry_headings_in_degrees(tmp_path):
    csv = tmp_path / "plan.csv"
    csv.write_text("x,y,heading_deg\n0.02,-0.04,10\n0.04,0.04,-5\n")
    steps, _ = load_footsteps(csv)
    assert [round(math.degrees(s.heading), 9) for s in steps] == [10.0, -5.0]
    bare = tmp_path / "bare.csv"
    bare.write_text("0.02,-0.04,left,10\n0.04,0.04,20\n")
    assert [round(math.degrees(s.heading), 9) for s in load_footsteps(bare)[0]] == [10, 20]
    js = tmp_path / "plan.json"
    js.write_text('[[0.02, -0.04, 10], {"target": [0.04, 0.04], "heading_deg": -5}]')
    assert load_footsteps(js)[0] == steps
    bad = tmp_path / "bad.json"
    bad.write_text('[{"target": [0.02, -0.04], "heading_deg": "east"}]')
    with pytest.raises(DataFileError, match="heading_deg must be a number"):
        load_footsteps(bad)
    worse = tmp_path / "worse.csv"
    worse.write_text("x,y,heading_deg\n0.02,-0.04,east\n")
    with pytest.raises(DataFileError, match="row 2: heading_deg must be a number"):
        load_footsteps(worse)
