"""Simulating a KHR-1HV walk and summarising it: :func:`run_walk`, :func:`run_default_walk`.

:func:`run_walk` builds the diagram (:mod:`drake_manifold.humanoid.systems.diagram`) of a
:class:`~drake_manifold.humanoid.sim.scenario.WalkScenario`, simulates the walk (a
:class:`FallMonitor` ends it on a fall) and returns its summary (``fell``, foothold errors
measured in the simulation, torso tilt, real-time factor, planning time per step, ...); it
can keep a live Meshcat, write a self-contained HTML recording (target footholds and the
centre-of-mass trace drawn) and a JSON summary. :func:`run_default_walk` is the embedded
default of ``drake-manifold walk`` with no options.

In a notebook::

    from pydrake.geometry import Meshcat
    from pydrake.systems.analysis import Simulator
    from drake_manifold.humanoid import StepPlanner, WalkStart, build_walk_diagram, random_footsteps

    planner, start = StepPlanner.default(), WalkStart.default("left")
    steps = random_footsteps(planner, 6, 0, start.stance_xy, start.other_xy, start.stance)
    diagram, handles = build_walk_diagram(planner, steps, meshcat=Meshcat(), start=start)
    Simulator(diagram).AdvanceTo(handles.end_time)

or, the whole walk from its :class:`~drake_manifold.humanoid.sim.scenario.WalkScenario`::

    from drake_manifold.humanoid.sim import WalkScenario, run_walk

    summary = run_walk(WalkScenario(steps=6, seed=0, html="walk.html"), meshcat=Meshcat())

World frame: x forward, y left, z up, the ground at z = 0; metres, radians, seconds.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Context, Diagram, EventStatus

from drake_manifold.errors import DrakeManifoldError, InputError
from drake_manifold.evaluation.bars import WALK_FOOTHOLD_ERROR_BAR_M as FOOTHOLD_ERROR_BAR_M
from drake_manifold.evaluation.bars import WALK_PLANNING_TIME_BAR_S as PLANNING_TIME_BAR_S
from drake_manifold.humanoid.planning.footstep_files import load_footsteps
from drake_manifold.humanoid.planning.footsteps import (
    MAX_WALK_STEPS,
    WANDER_LONG_STEPS,
    Footstep,
    check_footsteps_in_range,
    check_step_count,
    footsteps_from_targets,
    footsteps_to_goal,
    random_footsteps,
)
from drake_manifold.humanoid.robot.model import TORSO_BODY, sole_frame
from drake_manifold.humanoid.sim._walk_summary import (
    disturbance_summary,
    goal_summary,
    path_summary,
    sole_tilts_over,
    sole_yaws_at,
    state_trace,
    step_summary,
    torso_height_and_tilt,
    torso_positions,
)
from drake_manifold.humanoid.sim.scenario import (
    DEFAULT_MIN_STEP_M,
    DEFAULT_REACTIVE,
    DEFAULT_STEPS,
    WalkScenario,
    check_random_pushes,
)
from drake_manifold.humanoid.sim.settings import SimulationSettings
from drake_manifold.humanoid.skills.task_space import sole_yaw
from drake_manifold.humanoid.systems.diagram import (
    WalkHandles,
    WalkStart,
    build_walk_diagram,
    draw_com_trace,
)
from drake_manifold.humanoid.systems.disturbances import (
    DEFAULT_PUSH_DURATION_S,
    MAX_PUSH_IMPULSE_NS,
    MAX_PUSHES,
    Push,
    draw_push_arrows,
    parse_push,
)
from drake_manifold.humanoid.systems.disturbances import random_pushes as random_push_list
from drake_manifold.io.files import write_atomic_bytes, write_json
from drake_manifold.io.provenance import machine_load
from drake_manifold.utils.progress import progress as progress_bar
from drake_manifold.utils.threads import one_blas_thread
from drake_manifold.visualization.meshcat import page_meshcat

if TYPE_CHECKING:
    from drake_manifold.humanoid.planning.step_planner import StepPlanner

__all__ = [
    "DEFAULT_FIGURE",
    "DEFAULT_HTML",
    "DEFAULT_JSON",
    "DEFAULT_MIN_STEP_M",
    "DEFAULT_REACTIVE",
    "DEFAULT_STEPS",
    "FallMonitor",
    "MAX_PUSHES",
    "MAX_PUSH_IMPULSE_NS",
    "MAX_WALK_STEPS",
    "WalkRun",
    "check_random_pushes",
    "draw_walk_path",
    "fall_check_times",
    "run_default_walk",
    "is_timing_key",
    "parse_pushes",
    "parse_xy",
    "run_walk",
    "simulate_walk",
    "summarise_walk",
    "torso_height_and_tilt",
    "walk_benchmark",
    "without_timing",
]


#: The embedded default walk's output files (current folder); its steps and step length
#: are :data:`DEFAULT_STEPS` and :data:`DEFAULT_MIN_STEP_M` (of the scenario module).
DEFAULT_HTML = "walk.html"
DEFAULT_JSON = "walk.json"
#: The top view of the walked path written beside them (:func:`draw_walk_path`).
DEFAULT_FIGURE = "walk_path.png"
#: The robot has fallen when its torso origin is below this height (m) ...
FALL_HEIGHT_M = 0.12
#: ... or the torso's z axis is tilted more than this from the vertical (degrees).
FALL_TILT_DEG = 30.0
#: How often the first walks' simulation checked for a fall (s); the period in use is
#: ``SimulationSettings.fall_check_period``.
FALL_CHECK_PERIOD_S = 0.05
#: Summary keys that hold simulated (not wall-clock) times or settings although they
#: mention time.
_SIMULATED_TIME_KEYS = frozenset({"sim_time_s", "fall_time_s", "time_step_s"})


# --------------------------------------------------------------------------------------
# Simulation
# --------------------------------------------------------------------------------------


def run_walk(
    scenario: WalkScenario | None = None,
    *,
    meshcat: bool | Meshcat | None = None,
    planner: StepPlanner | None = None,
    progress: bool = True,
    wait: bool | None = None,
    figure: str | os.PathLike | None = None,
) -> dict[str, Any]:
    """Simulate the walk of a :class:`~drake_manifold.humanoid.sim.scenario.WalkScenario`
    and return its summary.

    Args:
        scenario: the walk as data (footsteps, timing, pushes, planner options, simulation
            settings, recording); None: ``WalkScenario()``, a :data:`DEFAULT_STEPS`-step
            random walk with seed 0 (checked again here: a scenario changed after its
            construction is refused before the simulation).
        meshcat: True: start a Meshcat server, print its URL, run at the scenario's
            ``realtime_rate`` (default 1) and, after the walk, replay it there and
            (``wait``, default True) wait for Ctrl-C. A Meshcat object: draw into it (no
            waiting). None/False: none (unless the scenario's ``html`` needs one).
        planner: the step planner (default ``StepPlanner.default()``, the shipped models).
        progress: show a progress bar (one tick per step).
        wait: after a walk on a Meshcat server started here, block until Ctrl-C.
        figure: write the top view of the walked path (:func:`draw_walk_path`, PNG) there,
            with the summary and the recording (:func:`write_walk_outputs`).

    Returns:
        The summary dict: ``steps_requested``, ``steps_completed``, ``fell`` (and
        ``fall_reason``, ``fall_time_s``), ``foothold_errors_m`` (per step: the landed swing
        sole's centre against its target, horizontal, world, measured in the simulation
        ``dwell_duration`` after the swing), ``foothold_error_max_m``,
        ``heading_errors_deg`` and ``heading_error_max_deg`` (the landed sole's yaw against
        its footstep's heading), the walked path (``path_length_m``, ``heading_change_deg``,
        step-length and heading spans, ``walking_speed_m_per_s``, ``path``, the top view's
        data), ``max_torso_tilt_deg``, ``min_torso_height_m``, ``real_time_factor``
        (simulated / wall time of the simulation), ``cpu_time_s`` (this thread's CPU time in the
        simulation loop), ``planning_time_s`` (per step), its median and max,
        ``error`` (None, or why the planner refused a step: the walk stops there),
        ``steps`` (per-step details, among them ``stance_sole_tilt_max_deg``: how far the
        step's stance sole tipped onto an edge, about 1 deg in a walk without pushes),
        ``seed``, ``settings``, ``files`` (only the files
        written); ``pushes`` (each push that acted, with the duration and impulse that
        acted) and ``pushes_not_applied`` (those the walk ended before), ``replans``
        (each reactive re-plan: time, reasons, deviation, planning time, targets) with
        ``replan_count`` and ``replan_time_median_s``; ``trace`` with the scenario's
        ``keep_trace``. The wall-clock fields (which vary from run to run)
        are those :func:`is_timing_key` names; :func:`without_timing` drops them.
    """
    scenario = WalkScenario() if scenario is None else scenario.validate()
    # Planning and simulating under one BLAS thread make the same walk in any process, a
    # campaign worker's or this one (utils/threads.py).
    with one_blas_thread():
        if planner is None:
            from drake_manifold.humanoid.planning.step_planner import StepPlanner

            planner = StepPlanner.default()
        summary, viewer = _simulate_and_summarise(scenario, planner, meshcat, progress, figure)
    if meshcat is True:
        summary["meshcat_url"] = viewer.web_url()
        if wait is None or wait:
            _wait_for_ctrl_c(viewer)
    return summary


def _simulate_and_summarise(
    scenario: WalkScenario,
    planner: StepPlanner,
    meshcat: bool | Meshcat | None,
    progress: bool,
    figure: str | os.PathLike | None = None,
) -> tuple[dict[str, Any], Meshcat | None]:
    """Build, simulate, summarise and write one walk: its summary and the Meshcat it drew in
    (None without one)."""
    start, footsteps = walk_footsteps(scenario, planner)
    pushes = walk_pushes(scenario, len(footsteps))
    viewer, realtime_rate = _open_viewer(meshcat, scenario)
    sim = scenario.simulation()
    diagram, handles = walk_diagram(scenario, planner, start, footsteps, pushes, viewer)
    live = meshcat is True or isinstance(meshcat, Meshcat)
    recording = handles.visualizer is not None and (scenario.html is not None or meshcat is True)
    if recording:
        handles.visualizer.StartRecording(set_transforms_while_recording=live)
    run = simulate_walk(diagram, handles, sim, realtime_rate, progress)
    summary = summarise_walk(scenario, planner, handles, run, pushes, realtime_rate)
    if viewer is not None:
        _draw_walk(viewer, handles, run, pushes, recording)
    write_walk_outputs(summary, scenario, viewer, figure)
    return summary, viewer


# --------------------------------------------------------------------------------------
# The parts of a walk
# --------------------------------------------------------------------------------------


def walk_footsteps(
    scenario: WalkScenario, planner: StepPlanner
) -> tuple[WalkStart, tuple[Footstep, ...]]:
    """The walk's start and footsteps from the scenario's footstep source (random steps, a
    goal, a file or explicit footholds); a file whose first row names the other stance
    starts on that foot. Targets out of the planner's reach are refused here, before any
    simulation (an :class:`InputError` naming the step)."""
    first_stance = scenario.first_stance
    start = WalkStart.default(first_stance)
    source = scenario.source
    if source == "goal":
        footsteps = footsteps_to_goal(
            planner, scenario.goal_pose(), start.stance_xy, start.other_xy, first_stance,
            scenario.max_steps,
        )  # fmt: skip
    elif source == "file":
        footsteps, rows = load_footsteps(scenario.footsteps_file, first_stance)
        check_step_count(len(footsteps), f"the number of footsteps in {scenario.footsteps_file}")
        if footsteps[0].stance != first_stance:
            start = WalkStart.default(footsteps[0].stance)
        check_footsteps_in_range(planner, footsteps, start.stance_xy, start.other_xy, rows)
    elif source == "footholds":
        footsteps = footsteps_from_targets(scenario.footholds, first_stance)
        check_footsteps_in_range(planner, footsteps, start.stance_xy, start.other_xy)
    else:
        footsteps = random_footsteps(
            planner, int(scenario.steps), np.random.default_rng(scenario.seed),
            start.stance_xy, start.other_xy, first_stance, forward=not scenario.wander,
            min_step=scenario.min_step,
            long_steps=WANDER_LONG_STEPS if scenario.wander else 0.0,
        )  # fmt: skip
    return start, tuple(footsteps)


def walk_pushes(scenario: WalkScenario, n_steps: int) -> tuple[Push, ...]:
    """The scenario's pushes and, with ``random_pushes``, the random ones drawn from
    ``numpy.random.default_rng([seed, 1])`` over the steps' window (after the settling,
    before the final hold; each ends by the walk's end), sorted by start time. A scheduled
    push that would not end by the walk's end (``scenario.end_time(n_steps)``) is refused
    here, before any simulation (an :class:`InputError` naming it)."""
    scenario.check_pushes_within(n_steps)
    pushes = scenario.push_list()
    if scenario.random_pushes is None:
        return pushes
    n, impulse = check_random_pushes(scenario.random_pushes.n, scenario.random_pushes.impulse)
    settle = scenario.settle_duration
    latest = scenario.end_time(n_steps) - DEFAULT_PUSH_DURATION_S
    window = (settle, max(settle, min(settle + n_steps * scenario.step_period(), latest)))
    drawn = random_push_list(n, impulse, np.random.default_rng([scenario.seed, 1]), window)
    return tuple(sorted((*pushes, *drawn), key=lambda p: p.time_s))


def walk_diagram(
    scenario: WalkScenario,
    planner: StepPlanner,
    start: WalkStart,
    footsteps: Sequence[Footstep],
    pushes: Sequence[Push],
    viewer: Meshcat | None,
) -> tuple[Diagram, WalkHandles]:
    """The scenario's walk diagram
    (:func:`~drake_manifold.humanoid.systems.diagram.build_walk_diagram`) with its timing,
    planner options and simulation settings, drawn into ``viewer`` (or not, for None)."""
    sim = scenario.simulation()
    return build_walk_diagram(
        planner,
        footsteps,
        meshcat=viewer,
        time_step=sim.time_step,
        phase_durations=tuple(scenario.phase_durations),
        dwell_duration=scenario.dwell_duration,
        settle_duration=scenario.settle_duration,
        final_hold=scenario.final_hold,
        start=start,
        compensate_droop=scenario.compensate_droop,
        reanchor=scenario.reanchor,
        pushes=pushes,
        reactive=scenario.reactive,
        log_period=sim.log_period,
        publish_period=sim.publish_period,
        contact_approximation=sim.contact_approximation,
        near_rigid_threshold=sim.near_rigid_threshold,
    )


def _open_viewer(
    meshcat: bool | Meshcat | None, scenario: WalkScenario
) -> tuple[Meshcat | None, float | None]:
    """The Meshcat to draw into (a server started for ``meshcat=True``, a page-only one
    when only the recording needs it, or None) and the simulator's real-time rate."""
    realtime_rate = scenario.realtime_rate
    viewer: Meshcat | None = None
    if isinstance(meshcat, Meshcat):
        viewer = meshcat
    elif meshcat is True:
        viewer = Meshcat()
    elif scenario.html is not None:
        viewer = page_meshcat(recording=True)  # only for the recording: no server log line
    if meshcat is True:
        print(f"Meshcat: {viewer.web_url()}", flush=True)
        if realtime_rate is None:
            realtime_rate = 1.0
    if viewer is not None:
        viewer.Delete()
    return viewer, realtime_rate


def fall_check_times(boundaries: Sequence[float], period: float) -> list[list[float]]:
    """The times (s) of the fall checks, per step: every ``period`` from the previous
    step's end, and at the step's end ``boundaries[k]`` (the checks of the first walks'
    simulation loop, which advanced the simulator to each of them)."""
    times, t = [], 0.0
    for t_end in boundaries:
        step = []
        while t < t_end - 1e-9:
            t = min(t_end, t + period)
            step.append(t)
        times.append(step)
    return times


class FallMonitor:
    """A Simulator monitor (``simulator.set_monitor(monitor)``) that ends the simulation when
    the robot has fallen: the torso origin below :data:`FALL_HEIGHT_M` or its z axis tilted
    more than :data:`FALL_TILT_DEG` from the vertical.

    It checks at the given ``check_times`` (s, increasing) only, the first time the
    simulator reaches each (advance the simulator to each of them for the check to see the
    state at that time), and keeps each check's torso ``heights`` (m) and ``tilts`` (deg).
    After a fall: ``fell``, ``fall_time`` (the check's time, s) and ``fall_reason``.
    """

    def __init__(self, system, plant: MultibodyPlant, model, check_times: Sequence[float]):
        self._system, self._plant, self._model = system, plant, model
        self._torso = plant.GetBodyByName(TORSO_BODY, model).index()
        self._times = list(check_times)
        self._next = 0
        self.heights: list[float] = []
        self.tilts: list[float] = []
        self.fell, self.fall_time, self.fall_reason = False, None, None

    def __call__(self, root_context: Context) -> EventStatus:
        t = root_context.get_time()
        if self.fell or self._next >= len(self._times) or t < self._times[self._next]:
            return EventStatus.Succeeded()
        self._next += 1
        plant_context = self._plant.GetMyContextFromRoot(root_context)
        height, tilt = torso_height_and_tilt(self._plant, plant_context, self._model, self._torso)
        self.heights.append(height)
        self.tilts.append(tilt)
        if height < FALL_HEIGHT_M:
            self.fall_reason = f"torso height {height:.3f} m < {FALL_HEIGHT_M} m"
        elif tilt > FALL_TILT_DEG:
            self.fall_reason = f"torso tilt {tilt:.1f} deg > {FALL_TILT_DEG} deg"
        else:
            return EventStatus.Succeeded()
        self.fell, self.fall_time = True, t
        return EventStatus.ReachedTermination(self._system, self.fall_reason)


@dataclass
class WalkRun:
    """What a simulated walk left.

    Attributes:
        simulator: the Simulator (its context: the walk's last state).
        monitor: the :class:`FallMonitor` (its checks' samples, the fall).
        error: why the planner refused a step (the walk stopped there), or None.
        sim_time: the simulated time reached (s).
        wall, cpu: wall-clock and this thread's CPU time of the simulation loop (s).
        initial_height: the torso height of the initial state (m).
        log: the plant-state log (a ``VectorLog`` of ``[q; v]``).
        com, heights, tilts: at the log's sample times, the CoM ``(N, 3)`` (m, world), the
            torso height ``(N,)`` (m) and tilt ``(N,)`` (deg).
    """

    simulator: Simulator
    monitor: FallMonitor
    error: str | None
    sim_time: float
    wall: float
    cpu: float
    initial_height: float
    log: Any
    com: np.ndarray
    heights: np.ndarray
    tilts: np.ndarray


def simulate_walk(
    diagram: Diagram,
    handles: WalkHandles,
    sim: SimulationSettings,
    realtime_rate: float | None,
    progress: bool,
) -> WalkRun:
    """Simulate the walk step by step (one progress tick per step) until its end, a fall
    (:class:`FallMonitor`, checked every ``sim.fall_check_period``) or a step the planner
    refuses (a :class:`~drake_manifold.errors.DrakeManifoldError`: the walk stops there)."""
    simulator = Simulator(diagram)
    if realtime_rate:
        simulator.set_target_realtime_rate(float(realtime_rate))
    plant, model, n = handles.plant, handles.model, len(handles.footsteps)
    boundaries = [handles.planner.step_start_time(k) for k in range(1, n + 1)]
    boundaries[-1] = handles.end_time
    checks = fall_check_times(boundaries, sim.fall_check_period)
    monitor = FallMonitor(diagram, plant, model, [t for step in checks for t in step])
    simulator.set_monitor(monitor)
    simulator.Initialize()
    context = simulator.get_context()
    height0, _ = torso_height_and_tilt(plant, plant.GetMyContextFromRoot(context), model)
    wall_start, cpu_start = time.perf_counter(), time.thread_time()
    error = None
    try:
        for k in progress_bar(range(n), desc="walk", enabled=progress):
            for t in checks[k]:
                simulator.AdvanceTo(t)
                if monitor.fell:
                    break
            if monitor.fell:
                break
        # One more tick: the last step's boundary event (it measures the landed soles) runs.
        if not monitor.fell:
            simulator.AdvanceTo(handles.end_time + 1e-3)
    except DrakeManifoldError as exc:
        # A step the planner refused (e.g. a target out of reach): stop and report it.
        error = f"t = {context.get_time():.3f} s: {type(exc).__name__}: {exc}"
    wall = time.perf_counter() - wall_start
    cpu = time.thread_time() - cpu_start
    log = handles.state_log.FindLog(context)
    com, heights, tilts = state_trace(plant, model, log.data())
    return WalkRun(
        simulator, monitor, error, context.get_time(), wall, cpu, height0, log, com, heights,
        tilts,
    )  # fmt: skip


def summarise_walk(
    scenario: WalkScenario,
    planner: StepPlanner,
    handles: WalkHandles,
    run: WalkRun,
    pushes: Sequence[Push],
    realtime_rate: float | None,
) -> dict[str, Any]:
    """The walk's summary (see :func:`run_walk`) from its simulation."""
    context = run.simulator.get_context()
    plant, model, monitor = handles.plant, handles.model, run.monitor
    plant_context = plant.GetMyContextFromRoot(context)
    planner_state = handles.planner.get_state(handles.planner.GetMyContextFromRoot(context))
    final_poses = {
        side: sole_frame(plant, model, side).CalcPoseInWorld(plant_context)
        for side in ("left", "right")
    }
    final_soles = {side: X.translation() for side, X in final_poses.items()}
    final_yaws = {side: sole_yaw(X.rotation().matrix()) for side, X in final_poses.items()}
    times, data = run.log.sample_times(), run.log.data()
    summary = step_summary(
        handles, planner_state.records, final_soles, monitor.fell, monitor.fall_reason,
        monitor.fall_time, run.sim_time, run.wall, sole_yaws_at(plant, model, times, data),
        sole_tilts_over(plant, model, times, data),
    )  # fmt: skip
    first = planner_state.records[0] if planner_state.records else None
    summary.update(
        path_summary(
            _start_soles(handles.start), handles.footsteps, summary["steps"],
            summary["steps_completed"],
            None if first is None else (first.sole_positions, first.time_s), run.com, times,
        )
    )  # fmt: skip
    summary["error"] = run.error
    # CPU time of this thread in the simulation loop: unlike the wall time, it does not
    # grow when other processes share the cores (benchmarks compare it).
    summary["cpu_time_s"] = float(run.cpu)
    # How busy the machine was beside the timings (planning time, real-time factor).
    summary["machine"] = machine_load(run=(run.wall, run.cpu)).to_dict()
    summary.update(disturbance_summary(pushes, planner_state, run.sim_time))
    # The logged trace is sampled more sparsely than the fall checks: the extremes cover both,
    # so a fall's tilt is never above the summary's maximum.
    extreme_tilts = np.append(run.tilts, monitor.tilts)
    extreme_heights = np.append(run.heights, monitor.heights)
    summary["max_torso_tilt_deg"] = (
        float(np.max(extreme_tilts)) if len(extreme_tilts) else float("nan")
    )
    summary["min_torso_height_m"] = (
        float(np.min(extreme_heights)) if len(extreme_heights) else float("nan")
    )
    summary["initial_torso_height_m"] = run.initial_height
    if scenario.keep_trace:
        summary["trace"] = {
            "time_s": run.log.sample_times().tolist(),
            "com_m": run.com.tolist(),
            "torso_tilt_deg": run.tilts.tolist(),
        }
    summary["seed"] = int(scenario.seed) if scenario.footholds is None else None
    summary["goal"] = goal_summary(scenario.goal_pose(), final_soles, final_yaws)
    summary["footholds_planned"] = [
        {"step": k, "stance": f.stance, "target_world_m": list(f.target),
         "heading_deg": float(np.degrees(f.heading))}
        for k, f in enumerate(handles.footsteps)
    ]  # fmt: skip
    summary["settings"] = _settings_summary(scenario, planner, handles, realtime_rate)
    summary["files"] = {}
    return summary


def _start_soles(start: WalkStart) -> dict[str, tuple[float, float, float]]:
    """The planned start soles ``{side: (x, y, heading)}`` (m, m, rad) of a walk."""
    heading = 0.0  # a walk starts facing world +x (WalkStart)
    other = "right" if start.stance == "left" else "left"
    return {
        start.stance: (*map(float, start.stance_xy), heading),
        other: (*map(float, start.other_xy), heading),
    }


def _settings_summary(
    scenario: WalkScenario,
    planner: StepPlanner,
    handles: WalkHandles,
    realtime_rate: float | None,
) -> dict[str, Any]:
    """The summary's ``settings``: what the walk was (JSON-ready)."""
    s, sim = scenario, scenario.simulation()
    footholds = {
        "footholds": "user list",
        "goal": f"goal {list(map(float, s.goal or ()))}",
        "file": f"file {s.footsteps_file}",
        "random": "random (wander)" if s.wander else "random (forward)",
    }[s.source]
    return {
        "steps": len(handles.footsteps),
        "footholds": footholds,
        "min_step_m": None if s.footholds is not None else float(s.min_step),
        "first_stance": handles.start.stance,
        "phase_durations_s": [float(d) for d in s.phase_durations],
        "dwell_duration_s": float(s.dwell_duration),
        "settle_duration_s": float(s.settle_duration),
        "final_hold_s": float(s.final_hold),
        "time_step_s": float(sim.time_step),
        "contact": f"discrete, {sim.contact_approximation.upper()}",
        "simulation": sim.to_json(),
        "realtime_rate": realtime_rate,
        "start": asdict(handles.start),
        "fall_height_m": FALL_HEIGHT_M,
        "fall_tilt_deg": FALL_TILT_DEG,
        "planner": type(planner).__module__ + "." + type(planner).__name__,
        "planner_n_via": getattr(planner, "n_via", None),
        "swing_clearance_m": getattr(planner, "clearance", None),
        "compensate_droop": bool(s.compensate_droop),
        "reanchor": bool(s.reanchor),
        "reactive": bool(s.reactive),
    }


def _draw_walk(
    viewer: Meshcat, handles: WalkHandles, run: WalkRun, pushes, recording: bool
) -> None:
    """Draw the CoM trace and the push arrows (into the recording too); publish the
    recording."""
    draw_com_trace(viewer, run.com)
    if pushes:
        draw_push_arrows(
            viewer,
            pushes,
            run.log.sample_times(),
            torso_positions(handles.plant, handles.model, run.log.data()),
            handles.visualizer.get_mutable_recording() if recording else None,
        )
    if recording:
        handles.visualizer.StopRecording()
        handles.visualizer.PublishRecording()


def write_walk_outputs(
    summary: dict[str, Any], scenario: WalkScenario, viewer, figure=None
) -> None:
    """Write the summary (``json_path``), the recording (``html``) and the top view of the
    walked path (``figure``, :func:`draw_walk_path`), each atomically, recording in
    ``summary["files"]`` only the files written.

    The summary is written first, so that it is kept if another file cannot be written (a
    full disk); it is written again, listing the others, once they are.

    Raises:
        OSError: a file could not be written, naming it (and the summary kept, if it was).
    """
    if scenario.json_path is not None:
        summary["files"]["json"] = str(Path(scenario.json_path))
        write_json(scenario.json_path, summary)
    outputs = []
    if scenario.html is not None:
        page = viewer.StaticHtml().encode()
        outputs.append(("html", "recording", scenario.html, lambda p: write_atomic_bytes(p, page)))
    if figure is not None:
        outputs.append(("figure", "top view", figure, lambda p: draw_walk_path(summary, p)))
    for kind, what, path, write in outputs:
        try:
            write(path)
        except OSError as exc:
            kept = f" (the summary {scenario.json_path} was written)" if scenario.json_path else ""
            raise OSError(
                exc.errno, f"cannot write the {what} {path}: {exc.strerror or exc}{kept}"
            ) from None
        summary["files"][kind] = str(Path(path))
    if outputs and scenario.json_path is not None:
        write_json(scenario.json_path, summary)


def draw_walk_path(summary: dict[str, Any], path: str | os.PathLike) -> Path:
    """Write the top view of a walk from its summary (:func:`run_walk`'s, or a summary
    file's) to ``path`` (PNG, atomically): start soles, measured touch-down footprints
    (100 x 61 mm, left blue, right orange), target footprints (dashed), mid-feet path, CoM
    ground track, start and end; equal axes in metres; captioned with the path length,
    turn, walking speed and the largest touch-down and heading errors
    (:func:`~drake_manifold.visualization.figures.draw_walk_path_figure`)."""
    from drake_manifold.visualization.figures import draw_walk_path_figure, save_figure

    return save_figure(draw_walk_path_figure(summary), path)


def _wait_for_ctrl_c(viewer: Meshcat) -> None:
    print(f"Meshcat: {viewer.web_url()} (replay with the animation controls; Ctrl-C quits)")
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass


def parse_pushes(specs: Sequence[str]) -> tuple[Push, ...]:
    """Pushes from their CLI spellings ``T:FX,FY,FZ[:DURATION]`` (see
    :func:`~drake_manifold.humanoid.systems.disturbances.parse_push`)."""
    return tuple(parse_push(spec) for spec in specs)


def parse_xy(text: str, what: str) -> tuple[float, float]:
    """``"X,Y"`` as two finite floats (m); an :class:`InputError` naming ``what``."""
    parts = str(text).split(",")
    try:
        xy = tuple(float(p) for p in parts)
    except ValueError:
        xy = ()
    if len(xy) != 2 or not np.all(np.isfinite(xy)):
        raise InputError(f"{what} expects X,Y in metres (e.g. 0.3,0.05), got {text!r}")
    return xy


def is_timing_key(key: str) -> bool:
    """Whether a summary key holds a wall-clock measurement (which varies from run to run):
    ``wall_time_s``, ``real_time_factor`` and every planning/planner/compensation/re-anchor
    time (``*time*`` keys other than the simulated ``sim_time_s``, ``fall_time_s`` and the
    ``time_step_s`` setting), and ``machine`` (the machine's load at the time)."""
    if key in ("real_time_factor", "machine"):
        return True
    return "time" in key and key not in _SIMULATED_TIME_KEYS


def without_timing(summary: Any) -> Any:
    """A walk summary (or any part of it) without its wall-clock fields
    (:func:`is_timing_key`) and its ``files`` (where it was written), recursively: what
    depends only on the walk's seed and settings."""
    if isinstance(summary, dict):
        return {
            k: without_timing(v)
            for k, v in summary.items()
            if not is_timing_key(k) and k != "files"
        }
    if isinstance(summary, list):
        return [without_timing(v) for v in summary]
    return summary


def run_default_walk(
    out_dir: str | os.PathLike = ".", progress: bool = True, seed: int = 0
) -> dict[str, Any]:
    """The embedded default walk (``drake-manifold walk [--seed S]``): the shipped models,
    :data:`DEFAULT_STEPS` random forward steps of at least :data:`DEFAULT_MIN_STEP_M` drawn
    with ``seed`` (0: the walk whose numbers the docs give), writing :data:`DEFAULT_HTML`,
    :data:`DEFAULT_JSON` and :data:`DEFAULT_FIGURE` to ``out_dir``. Returns the summary (its
    ``seed`` is ``seed``)."""
    out = Path(out_dir)
    scenario = WalkScenario(
        steps=DEFAULT_STEPS,
        seed=seed,
        min_step=DEFAULT_MIN_STEP_M,
        html=out / DEFAULT_HTML,
        json_path=out / DEFAULT_JSON,
    )
    return run_walk(scenario, progress=progress, figure=out / DEFAULT_FIGURE)


def walk_benchmark(
    seeds: Sequence[int] = (0, 1, 2, 3, 4),
    steps: int = 20,
    planner: StepPlanner | None = None,
    json_path: str | os.PathLike | None = None,
    progress: bool = True,
    **kwargs: Any,
) -> dict[str, Any]:
    """Random walks of ``steps`` steps, one per seed, against the walk bars (no fall, footholds
    within 1 cm, median planning time per step at most 10 ms).

    ``kwargs`` are :class:`~drake_manifold.humanoid.sim.scenario.WalkScenario` fields
    (e.g. ``phase_durations``, ``sim``) shared by every walk. Returns (and with
    ``json_path`` writes) ``falls``, ``foothold_error_max_m``, ``planning_time_median_s``
    (over every step of every walk), ``real_time_factor_min``/``_median``, ``passed``
    (per bar) and ``runs`` (each walk's summary without its per-step details).
    """
    if planner is None:
        from drake_manifold.humanoid.planning.step_planner import StepPlanner

        planner = StepPlanner.default()
    runs = []
    for seed in seeds:
        scenario = WalkScenario(steps=steps, seed=seed, **kwargs)
        summary = run_walk(scenario, planner=planner, progress=progress)
        runs.append({k: v for k, v in summary.items() if k != "steps"})
    errors = [e for r in runs for e in r["foothold_errors_m"]]
    planning = [p for r in runs for p in r["planning_time_s"]]
    rtf = [r["real_time_factor"] for r in runs]
    result = {
        "seeds": [int(s) for s in seeds],
        "steps": int(steps),
        "falls": int(sum(r["fell"] for r in runs)),
        "steps_completed": [r["steps_completed"] for r in runs],
        "foothold_error_max_m": float(max(errors)) if errors else float("nan"),
        "foothold_error_mean_m": float(np.mean(errors)) if errors else float("nan"),
        "max_torso_tilt_deg": float(max(r["max_torso_tilt_deg"] for r in runs)),
        "planning_time_median_s": float(np.median(planning)) if planning else float("nan"),
        "planning_time_max_s": float(np.max(planning)) if planning else float("nan"),
        "real_time_factor_min": float(min(rtf)),
        "real_time_factor_median": float(np.median(rtf)),
        "machine": machine_load().to_dict(),
        "bars": {
            "foothold_error_m": FOOTHOLD_ERROR_BAR_M,
            "planning_time_median_s": PLANNING_TIME_BAR_S,
        },
    }
    result["passed"] = {
        "no_fall": result["falls"] == 0 and all(c == steps for c in result["steps_completed"]),
        "footholds_within_1cm": bool(errors)
        and result["foothold_error_max_m"] <= FOOTHOLD_ERROR_BAR_M,
        "planning_time_median": result["planning_time_median_s"] <= PLANNING_TIME_BAR_S,
    }
    result["runs"] = runs
    if json_path is not None:
        write_json(json_path, result)
    return result
