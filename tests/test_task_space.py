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
    MIN_CLEARANCE,
    PHASES,
    SWING_APEX,
    SWING_REGION_LEFT,
    WEIGHT_SHIFT_REGION_LEFT,
    check_stance,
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

START, GOAL = np.array([0.01, -0.08]), np.array([-0.02, -0.072])


def test_smoothstep_ends_middle_and_clipping():
    t = np.array([-1.0, 0.0, 0.25, 0.5, 1.0, 2.0])
    np.testing.assert_allclose(smoothstep(t), [0.0, 0.0, 0.15625, 0.5, 1.0, 1.0])
    h = 1e-6  # zero slope at both ends
    assert smoothstep(h) < 1e-11 and 1.0 - smoothstep(1.0 - h) < 1e-11
    assert np.all(np.diff(smoothstep(np.linspace(0, 1, 50))) > 0)


def test_weight_shift_line_keeps_the_foot_planted():
    ws = weight_shift_goals(START, 20)
    np.testing.assert_array_equal(ws[:, :2], np.tile(START, (20, 1)))
    assert ws[0, 2] == 0.0 and ws[-1, 2] == 1.0 and np.all(np.diff(ws[:, 2]) > 0)
    part = weight_shift_goals(START, 7, s_start=0.4)
    assert part[0, 2] == 0.4 and abs(part[-1, 2] - 1.0) < 1e-15


def test_swing_arc_lands_exactly_with_its_apex():
    sw = swing_goals(START, GOAL, 21)
    np.testing.assert_array_equal(sw[0], [*START, 0.0])
    np.testing.assert_array_equal(sw[-1], [*GOAL, 0.0])
    assert sw[10, 2] == pytest.approx(SWING_APEX) and SWING_APEX == 0.022
    assert sw[:, 2].max() >= MIN_CLEARANCE and np.all(sw[1:-1, 2] > 0)
    # Horizontal progress is the smoothstep of time, along the straight line.
    progress = (sw[:, :2] - START) @ (GOAL - START) / np.sum((GOAL - START) ** 2)
    np.testing.assert_allclose(progress, smoothstep(np.linspace(0, 1, 21)), atol=1e-12)
    low = swing_goals(START, GOAL, 21, apex=0.015)
    assert low[10, 2] == pytest.approx(0.015)


def test_step_goal_paths_meet_between_phases():
    footholds = np.array([[START, GOAL], [GOAL, START]])
    paths = step_goal_paths(footholds, 9)
    assert set(paths) == set(PHASES) and PHASES == ("weight_shift", "swing")
    for ws, sw in zip(paths["weight_shift"], paths["swing"], strict=True):
        assert ws.shape == sw.shape == (9, 3)
        # The end of the weight shift (s = 1, sole down) is the swing's lift-off.
        np.testing.assert_array_equal(ws[-1, :2], sw[0, :2])
        assert ws[-1, 2] == 1.0 and sw[0, 2] == 0.0
    with pytest.raises(InputError, match="n_steps, 2, 2"):
        step_goal_paths(np.zeros((2, 2)), 9)
    with pytest.raises(InputError, match="n_via"):
        swing_goals(START, GOAL, 1)


def test_mirroring_and_regions():
    x = np.array([0.01, -0.08, 0.5])
    np.testing.assert_array_equal(mirror_goal(x), [0.01, 0.08, 0.5])
    np.testing.assert_array_equal(mirror_task(mirror_task(x)), x)
    np.testing.assert_array_equal(mirror_task(START), [0.01, 0.08])
    assert mirror_goal(np.zeros((4, 3))).shape == (4, 3)
    with pytest.raises(InputError):
        mirror_goal([0.0, 0.0])
    assert region_for(SWING_REGION_LEFT, "left") is SWING_REGION_LEFT
    right = phase_region("swing", "right")
    np.testing.assert_array_equal(right.lower, [-0.03, 0.07, 0.0])
    np.testing.assert_array_equal(right.upper, [0.03, 0.09, 0.03])
    back = mirror_region(right)
    np.testing.assert_array_equal(back.lower, SWING_REGION_LEFT.lower)
    np.testing.assert_array_equal(back.upper, SWING_REGION_LEFT.upper)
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
