"""Walks of the KHR-1HV as Drake diagrams: builder, short walks, summary, HTML recording."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
from screenshots import (
    changed_pixel_fraction,
    changed_pixels,
    filled_height_fraction,
    screenshot,
)

from drake_manifold.errors import InputError
from drake_manifold.evaluation.bars import WALK_FOOTHOLD_ERROR_BAR_M, WALK_PLANNING_TIME_BAR_S
from drake_manifold.humanoid.planning.footsteps import footsteps_from_targets, random_footsteps
from drake_manifold.humanoid.planning.step_planner import StepPlanner
from drake_manifold.humanoid.robot.model import actuator_joint_order, sole_frame
from drake_manifold.humanoid.sim.scenario import WalkScenario
from drake_manifold.humanoid.sim.settings import SIMULATION_PRESETS, SimulationSettings
from drake_manifold.humanoid.sim.walk import (
    DEFAULT_HTML,
    DEFAULT_JSON,
    run_walk,
    walk_benchmark,
    walk_footsteps,
)
from drake_manifold.humanoid.systems.diagram import WalkStart, build_walk_diagram

#: The CI walk's foothold tolerance (m): the walk bar.
FOOTHOLD_TOL = WALK_FOOTHOLD_ERROR_BAR_M


@pytest.fixture(scope="module")
def planner():
    return StepPlanner.default()


@pytest.fixture(scope="module")
def short_walk(planner, tmp_path_factory):
    from drake_manifold.visualization.meshcat import page_meshcat

    out = tmp_path_factory.mktemp("walk")
    viewer = page_meshcat()
    scenario = WalkScenario(steps=3, seed=1, html=out / "walk.html", json_path=out / "walk.json")
    summary = run_walk(scenario, planner=planner, meshcat=viewer, progress=False)
    # The same recording with the robot hidden: the reference for the robot's pixels.
    viewer.SetProperty("/drake/visualizer/khr1hv", "visible", False)
    (out / "walk_robot_hidden.html").write_text(viewer.StaticHtml())
    return summary, out


def test_build_walk_diagram_starts_on_the_ground(planner):
    start = WalkStart.default("right")
    steps = random_footsteps(planner, 2, 0, start.stance_xy, start.other_xy, "right")
    diagram, handles = build_walk_diagram(planner, steps)
    context = diagram.CreateDefaultContext()
    plant, model = handles.plant, handles.model
    plant_context = plant.GetMyContextFromRoot(context)
    for side, xy in (("right", start.stance_xy), ("left", start.other_xy)):
        X = sole_frame(plant, model, side).CalcPoseInWorld(plant_context)
        np.testing.assert_allclose(X.translation(), [*xy, 0.0], atol=2e-3)
        assert X.rotation().matrix()[2, 2] > np.cos(0.02)
    # Connected: the plant's PD input is driven by the planner (held initial pose at t = 0).
    desired = plant.get_desired_state_input_port(model).Eval(plant_context)
    perm = actuator_joint_order(plant, model)
    q0 = handles.q_initial
    assert desired.shape == (38,)
    np.testing.assert_allclose(desired[19:], 0.0)
    assert np.max(np.abs(desired[:19] - q0[perm])) < 0.05  # the plan plus a small offset
    assert handles.visualizer is None and handles.end_time > handles.planner.step_start_time(2)
    with pytest.raises(Exception, match="starts on the left"):
        build_walk_diagram(planner, steps, start=WalkStart.default("left"))


def test_short_walk_does_not_fall_and_lands_on_target(short_walk, planner):
    summary, _ = short_walk
    assert summary["fell"] is False, summary["fall_reason"]
    assert summary["steps_completed"] == summary["steps_requested"] == 3
    assert len(summary["foothold_errors_m"]) == 3
    assert summary["foothold_error_max_m"] <= FOOTHOLD_TOL
    assert summary["all_touched_down"]
    assert summary["max_torso_tilt_deg"] < 30.0
    assert summary["min_torso_height_m"] > 0.12
    assert len(summary["planning_time_s"]) == 3
    # Times are the benchmark's business (slow test); here only that they were recorded.
    assert np.all(np.isfinite(summary["planning_time_s"]))
    assert summary["seed"] == 1 and summary["settings"]["steps"] == 3
    _, footsteps = walk_footsteps(WalkScenario(steps=3, seed=1), planner)
    for step, footstep in zip(summary["steps"], footsteps, strict=True):
        assert step["planned"] and step["touched_down"]
        # The planner got the target in the measured stance-sole frame: the swing foot's
        # world target seen from the measured stance sole (the feet land within
        # millimetres, so the stance frame is within millimetres of its own target), and
        # the footstep's heading relative to the measured (possibly turned) stance sole.
        x, y, _, yaw = step["stance_sole_pose_xyz_yaw"]
        c, s = np.cos(yaw), np.sin(yaw)
        offset = np.asarray(step["target_world_m"]) - [x, y]
        relative = np.array([c * offset[0] + s * offset[1], -s * offset[0] + c * offset[1]])
        # The sole's small tilt (well under 1 mrad) is left out of ``relative``.
        np.testing.assert_allclose(step["target_in_stance_m"][:2], relative, atol=5e-5)
        psi = np.angle(np.exp(1j * (footstep.heading - yaw)))
        assert step["target_in_stance_m"][2] == pytest.approx(psi, abs=1e-9)


def test_summary_json_is_written(short_walk):
    summary, out = short_walk
    loaded = json.loads((out / "walk.json").read_text())
    for key in (
        "steps_completed",
        "fell",
        "foothold_errors_m",
        "max_torso_tilt_deg",
        "real_time_factor",
        "planning_time_s",
        "planning_time_median_s",
        "seed",
        "settings",
    ):
        assert key in loaded
    assert loaded["foothold_errors_m"] == pytest.approx(summary["foothold_errors_m"])
    assert loaded["files"]["html"].endswith("walk.html")
    # The machine's load beside the timings.
    assert loaded["machine"]["cpus"] >= 1 and loaded["machine"]["calibration_ratio"] >= 1.0


def test_html_recording_shows_the_scene_in_headless_chromium(short_walk, tmp_path):
    from pydrake.geometry import Meshcat

    _, out = short_walk
    html = out / "walk.html"
    text = html.read_text()
    assert "<html" in text.lower() and len(text) > 100_000  # self-contained (scripts inlined)
    # Reference: an empty Meshcat scene (background gradient, grid, axes), rendered alike.
    empty = tmp_path / "empty.html"
    empty.write_text(Meshcat().StaticHtml())
    screenshot(empty, tmp_path / "empty.png", tmp_path)
    screenshot(html, tmp_path / "walk.png", tmp_path)
    # The robot, the ground and the footholds fill a good part of the view (measured: about
    # 60 % of the pixels differ from the empty scene).
    assert changed_pixel_fraction(tmp_path / "walk.png", tmp_path / "empty.png") > 0.15
    # The robot alone spans at least a third of the frame's height.
    screenshot(out / "walk_robot_hidden.html", tmp_path / "hidden.png", tmp_path)
    robot = changed_pixels(tmp_path / "walk.png", tmp_path / "hidden.png")
    assert filled_height_fraction(robot) >= 1 / 3


def test_walk_on_a_user_list_of_footholds(planner):
    start = WalkStart.default("left")
    targets = [(0.015, -0.04), (0.03, 0.04)]
    summary = run_walk(WalkScenario(footholds=targets), planner=planner, progress=False)
    assert not summary["fell"] and summary["steps_completed"] == 2
    assert summary["seed"] is None
    assert [s["target_world_m"] for s in summary["steps"]] == [list(t) for t in targets]
    assert summary["foothold_error_max_m"] <= FOOTHOLD_TOL
    assert footsteps_from_targets(targets)[0].stance == start.stance


def _landed_yaws_deg(summary: dict, footsteps) -> tuple[np.ndarray, np.ndarray]:
    """``(measured, planned)`` world yaws (deg) of each landed swing sole: the stance sole of
    step ``k + 1`` measured at its start against footstep ``k``'s heading."""
    measured = [np.degrees(s["stance_sole_pose_xyz_yaw"][3]) for s in summary["steps"][1:]]
    planned = [np.degrees(f.heading) for f in footsteps[: len(measured)]]
    return np.array(measured), np.array(planned)


@pytest.mark.slow
def test_a_random_walk_turns_and_does_not_fall(planner):
    """Six random steps (seed 0) turn the walk: no fall, and each landed sole's measured
    yaw is its footstep's heading within 2 degrees."""
    scenario = WalkScenario(steps=6, seed=0, min_step=0.022)
    summary = run_walk(scenario, planner=planner, progress=False)
    assert not summary["fell"] and summary["steps_completed"] == 6, summary.get("fall_reason")
    _, footsteps = walk_footsteps(scenario, planner)
    measured, planned = _landed_yaws_deg(summary, footsteps)
    assert np.ptp(planned) > 5.0  # the walk turns
    np.testing.assert_allclose(measured, planned, atol=2.0)


@pytest.mark.slow
def test_a_walk_to_a_goal_ends_there_facing_the_heading(planner):
    """``walk --to 0.3,0.1,30``: no fall, the soles' midpoint within 1 cm of the goal and
    the last landed soles facing 30 degrees within 2."""
    scenario = WalkScenario(goal=[0.3, 0.1], goal_heading_deg=30.0)
    summary = run_walk(scenario, planner=planner, progress=False)
    assert not summary["fell"] and summary["error"] is None, summary.get("fall_reason")
    assert summary["goal"]["error_m"] <= 0.01
    _, footsteps = walk_footsteps(scenario, planner)
    assert footsteps[-1].heading == pytest.approx(np.radians(30.0))
    measured, planned = _landed_yaws_deg(summary, footsteps)
    np.testing.assert_allclose(measured, planned, atol=2.0)


def test_default_walk_writes_walk_html_and_json_to_the_current_folder(
    planner, tmp_path, monkeypatch
):
    from drake_manifold.humanoid.sim import walk

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(walk, "DEFAULT_STEPS", 2)  # keep CI short; same code path
    monkeypatch.setattr(StepPlanner, "default", classmethod(lambda cls: planner))
    summary = walk.run_default_walk(progress=False)
    assert (tmp_path / DEFAULT_HTML).is_file() and (tmp_path / DEFAULT_JSON).is_file()
    assert summary["steps_completed"] == 2 and not summary["fell"]


@pytest.mark.slow
def test_bars_five_seeds_twenty_steps(planner, tmp_path):
    """The walk bars: 5 seeds x 20 steps, no fall, footholds within 1 cm, median
    planning time <= 10 ms (run with ``pytest -m slow tests/test_walk.py``)."""
    result = walk_benchmark(planner=planner, json_path=tmp_path / "bars.json", progress=False)
    print(
        json.dumps({k: v for k, v in result.items() if k != "runs"}, indent=2),
    )
    assert result["falls"] == 0
    assert result["steps_completed"] == [20] * 5
    assert result["foothold_error_max_m"] <= WALK_FOOTHOLD_ERROR_BAR_M
    assert result["planning_time_median_s"] <= WALK_PLANNING_TIME_BAR_S
    assert all(result["passed"].values())


def test_a_refused_step_stops_the_walk_and_is_reported(planner):
    from drake_manifold.errors import UnreachableGoalError

    class Refusing:
        """The shipped planner, refusing its second step."""

        def __init__(self, inner):
            self.inner, self.calls = inner, 0

        def __getattr__(self, name):
            return getattr(self.inner, name)

        def plan_step(self, q_start, stance, target):
            self.calls += 1
            if self.calls == 2:
                raise UnreachableGoalError("out of reach (test)")
            return self.inner.plan_step(q_start, stance, target)

    summary = run_walk(WalkScenario(steps=3), planner=Refusing(planner), progress=False)
    assert "UnreachableGoalError: out of reach (test)" in summary["error"]
    assert not summary["fell"]
    # The first step landed before the refusal and is measured.
    assert summary["steps_completed"] == 1
    assert summary["foothold_errors_m"][0] <= FOOTHOLD_TOL


def test_the_default_simulation_steps_at_10_ms_and_the_former_4_ms_is_the_fine_preset():
    """A walk's default plant step is 10 ms; the former default, 4 ms SAP steps, stays
    available by name (``--sim fine``) beside the first walks' 1 ms."""
    assert SimulationSettings.default().time_step == 0.01
    assert WalkScenario().simulation() == SimulationSettings.default()
    fine = SimulationSettings.named("fine")
    assert (fine.name, fine.time_step, fine.contact_approximation) == ("fine", 4e-3, "sap")
    # The former default had Drake's near-rigid threshold; 10 ms steps keep 1 ms contact.
    assert fine.near_rigid_threshold == SimulationSettings.legacy().near_rigid_threshold == 1.0
    assert SimulationSettings.default().near_rigid_threshold == 0.1
    assert SimulationSettings.default().to_json()["near_rigid_threshold"] == 0.1
    with pytest.raises(InputError, match=r"near_rigid_threshold must be a number in \[0, 1\]"):
        SimulationSettings(near_rigid_threshold=2.0)
    assert fine.fall_check_period == SimulationSettings.default().fall_check_period
    assert list(SIMULATION_PRESETS) == ["default", "fine", "legacy"]
    assert WalkScenario(sim="fine").simulation() == fine


def _walk_bars_tool():
    path = Path(__file__).resolve().parent.parent / "tools" / "walk_bars.py"
    spec = importlib.util.spec_from_file_location("walk_bars_tool", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_walk_bars_judge_the_median_real_time_factor_of_the_default_settings():
    """tools/walk_bars.py fails the default settings' walks below a median real-time factor
    of 25 and passes them at or above it; the slower presets get no such bar."""
    tool = _walk_bars_tool()
    result = {"real_time_factor_median": 24.9, "bars": {"foothold_error_m": 0.01},
              "passed": {"no_fall": True}}  # fmt: skip
    slow = tool.real_time_factor_bar(result, "default")
    assert slow["passed"] == {"no_fall": True, "real_time_factor_median": False}
    assert slow["bars"]["real_time_factor_median"] == tool.REAL_TIME_FACTOR_BAR == 25.0
    fast = tool.real_time_factor_bar(dict(result, real_time_factor_median=25.0), "default")
    assert fast["passed"]["real_time_factor_median"] is True
    legacy = tool.real_time_factor_bar(result, "legacy")
    assert legacy["passed"] == {"no_fall": True}
    assert legacy["bars"]["real_time_factor_median"] is None
    assert result["passed"] == {"no_fall": True}  # the input is left as it was


def test_walk_bars_fail_a_walk_that_lands_a_sole_more_than_a_degree_off_its_heading():
    """tools/walk_bars.py judges the landed soles' headings (at most 1 degree off) and gives
    the median real-time factor in the simulation loop's CPU time beside the wall time's."""
    tool = _walk_bars_tool()
    runs = [{"heading_error_max_deg": 0.4, "sim_time_s": 20.0, "cpu_time_s": 1.0},
            {"heading_error_max_deg": 1.2, "sim_time_s": 20.0, "cpu_time_s": 0.5},
            {"heading_error_max_deg": 0.7, "sim_time_s": 20.0, "cpu_time_s": 2.0}]  # fmt: skip
    result = {"runs": runs, "bars": {"foothold_error_m": 0.01}, "passed": {"no_fall": True}}
    off = tool.heading_bar(result)
    assert off["passed"] == {"no_fall": True, "headings_within_1deg": False}
    assert off["heading_error_max_deg"] == 1.2 and off["bars"]["heading_error_deg"] == 1.0
    assert off["real_time_factor_cpu_median"] == 20.0
    within = tool.heading_bar(dict(result, runs=runs[::2]))
    assert within["passed"]["headings_within_1deg"] is True
