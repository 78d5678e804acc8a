"""The humanoid's task spaces: regions, mirroring, goal paths; and the step planner's imports.

Pure numpy: nothing here builds a Drake program."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from drake_manifold.errors import InputError
from drake_manifold.humanoid.skills.task_space import (
    FOOTHOLD_NAMES,
    MIN_CLEARANCE,
    PHASES,
    REACH_LOWER_LEFT,
    REACH_UPPER_LEFT,
    SWING_APEX,
    SWING_REGION_LEFT,
    TASK_NAMES,
    WEIGHT_SHIFT_REGION_LEFT,
    YAW_INDEX,
    check_stance,
    foothold_of,
    foothold_region,
    mirror_goal,
    mirror_region,
    mirror_task,
    phase_region,
    region_for,
    smoothstep,
    step_goal_paths,
    swing_goals,
    weight_shift_goals,
)

START, GOAL = np.array([0.01, -0.08, 0.1]), np.array([-0.02, -0.072, -0.15])


def test_smoothstep_ends_middle_and_clipping():
    t = np.array([-1.0, 0.0, 0.25, 0.5, 1.0, 2.0])
    np.testing.assert_allclose(smoothstep(t), [0.0, 0.0, 0.15625, 0.5, 1.0, 1.0])
    h = 1e-6  # zero slope at both ends
    assert smoothstep(h) < 1e-11 and 1.0 - smoothstep(1.0 - h) < 1e-11
    assert np.all(np.diff(smoothstep(np.linspace(0, 1, 50))) > 0)


def test_weight_shift_line_keeps_the_foot_planted_and_turned():
    ws = weight_shift_goals(START, 20)
    assert ws.shape == (20, 4)
    np.testing.assert_array_equal(ws[:, :3], np.tile(START, (20, 1)))
    assert ws[0, 3] == 0.0 and ws[-1, 3] == 1.0 and np.all(np.diff(ws[:, 3]) > 0)
    part = weight_shift_goals(START, 7, s_start=0.4)
    assert part[0, 3] == 0.4 and abs(part[-1, 3] - 1.0) < 1e-15
    with pytest.raises(InputError, match="dx, dy, psi"):
        weight_shift_goals(START[:2], 7)


def test_swing_arc_lands_exactly_with_its_apex_and_turns_along_the_smoothstep():
    sw = swing_goals(START, GOAL, 21)
    assert sw.shape == (21, 4)
    np.testing.assert_array_equal(sw[0], [START[0], START[1], 0.0, START[2]])
    np.testing.assert_array_equal(sw[-1], [GOAL[0], GOAL[1], 0.0, GOAL[2]])
    assert sw[10, 2] == pytest.approx(SWING_APEX) and SWING_APEX == 0.022
    assert sw[:, 2].max() >= MIN_CLEARANCE and np.all(sw[1:-1, 2] > 0)
    # Horizontal progress and the yaw's are the smoothstep of time.
    ramp = smoothstep(np.linspace(0, 1, 21))
    move = GOAL[:2] - START[:2]
    progress = (sw[:, :2] - START[:2]) @ move / np.sum(move**2)
    np.testing.assert_allclose(progress, ramp, atol=1e-12)
    np.testing.assert_allclose(sw[:, 3], START[2] + (GOAL[2] - START[2]) * ramp, atol=1e-15)
    low = swing_goals(START, GOAL, 21, apex=0.015)
    assert low[10, 2] == pytest.approx(0.015)


def test_step_goal_paths_meet_between_phases():
    footholds = np.array([[START, GOAL], [GOAL, START]])
    paths = step_goal_paths(footholds, 9)
    assert set(paths) == set(PHASES) and PHASES == ("weight_shift", "swing")
    for ws, sw in zip(paths["weight_shift"], paths["swing"], strict=True):
        assert ws.shape == sw.shape == (9, 4)
        # The end of the weight shift (s = 1, sole down) is the swing's lift-off, turned
        # the same.
        np.testing.assert_array_equal(
            foothold_of(ws[-1], "weight_shift"), foothold_of(sw[0], "swing")
        )
        assert ws[-1, 3] == 1.0 and sw[0, 2] == 0.0
    with pytest.raises(InputError, match="n_steps, 2, 3"):
        step_goal_paths(np.zeros((2, 2, 2)), 9)
    with pytest.raises(InputError, match="n_via"):
        swing_goals(START, GOAL, 1)


def test_mirroring_negates_y_and_the_yaw_of_every_kind():
    ws = np.array([0.01, -0.08, 0.2, 0.5])
    sw = np.array([0.01, -0.08, 0.02, 0.2])
    np.testing.assert_array_equal(mirror_goal(ws, "weight_shift"), [0.01, 0.08, -0.2, 0.5])
    np.testing.assert_array_equal(mirror_goal(sw, "swing"), [0.01, 0.08, 0.02, -0.2])
    for x, kind in ((ws, "weight_shift"), (sw, "swing"), (START, "foothold")):
        np.testing.assert_array_equal(mirror_task(mirror_task(x, kind), kind), x)
    np.testing.assert_array_equal(mirror_task(START, "foothold"), [0.01, 0.08, -0.1])
    assert mirror_goal(np.zeros((4, 4)), "swing").shape == (4, 4)
    with pytest.raises(InputError):
        mirror_goal([0.0, 0.0, 0.0], "swing")
    with pytest.raises(InputError, match="kind"):
        mirror_task(sw, "jump")
    with pytest.raises(TypeError):
        mirror_task(sw)  # the kind is required: the yaw sits in a different column


def test_regions_mirror_with_their_yaw_axis():
    assert region_for(SWING_REGION_LEFT, "left", "swing") is SWING_REGION_LEFT
    right = phase_region("swing", "right")
    flip = np.array([1.0, -1.0, 1.0, -1.0])
    np.testing.assert_array_equal(
        right.lower, np.minimum(SWING_REGION_LEFT.lower * flip, SWING_REGION_LEFT.upper * flip)
    )
    np.testing.assert_array_equal(
        right.upper, np.maximum(SWING_REGION_LEFT.lower * flip, SWING_REGION_LEFT.upper * flip)
    )
    assert right.upper[1] > 0 and right.lower[3] == -SWING_REGION_LEFT.upper[3]
    back = mirror_region(right, "swing")
    np.testing.assert_array_equal(back.lower, SWING_REGION_LEFT.lower)
    np.testing.assert_array_equal(back.upper, SWING_REGION_LEFT.upper)
    ws_right = phase_region("weight_shift", "right")
    assert ws_right.lower[2] == -WEIGHT_SHIFT_REGION_LEFT.upper[2]
    assert ws_right.lower[3] == WEIGHT_SHIFT_REGION_LEFT.lower[3]  # s is not mirrored
    # The footholds of both phases' regions are one box.
    for kind, region in (("swing", SWING_REGION_LEFT), ("weight_shift", WEIGHT_SHIFT_REGION_LEFT)):
        box = foothold_region(region, kind)
        assert box.lower.shape == (3,)
        np.testing.assert_array_equal(box.lower, foothold_region(SWING_REGION_LEFT).lower)
        np.testing.assert_array_equal(box.upper, foothold_region(SWING_REGION_LEFT).upper)
        assert np.all(box.lower >= REACH_LOWER_LEFT) and np.all(box.upper <= REACH_UPPER_LEFT)
    assert FOOTHOLD_NAMES[YAW_INDEX["foothold"]] == "yaw"
    assert TASK_NAMES["swing"][YAW_INDEX["swing"]] == "swing_yaw"
    assert TASK_NAMES["weight_shift"][YAW_INDEX["weight_shift"]] == "yaw"
    assert phase_region("weight_shift") is WEIGHT_SHIFT_REGION_LEFT
    assert check_stance("right") == "right"
    with pytest.raises(InputError, match="stance"):
        check_stance("middle")
    with pytest.raises(InputError, match="phase"):
        phase_region("jump")


def test_step_planner_imports_neither_the_drake_programs_nor_the_demo_generator():
    code = (
        "import sys, json\n"
        "import drake_manifold.humanoid.planning.step_planner\n"
        "print(json.dumps(sorted(sys.modules)))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    modules = set(json.loads(out))
    assert "drake_manifold.humanoid.planning.step_planner" in modules
    assert "drake_manifold.humanoid.skills.task_space" in modules
    assert "drake_manifold.humanoid.skills.programs" not in modules
    assert "drake_manifold.humanoid.skills.stepping" not in modules
    # Drake's IK programs stay out too (pydrake.solvers itself comes with
    # pydrake.systems.framework, which the walk systems need).
    assert "pydrake.multibody.inverse_kinematics" not in modules
