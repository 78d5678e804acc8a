"""Simulating a KHR-1HV walk and summarising it: :func:`run_walk`, :func:`run_default_walk`.

:func:`run_walk` builds the diagram (:mod:`drake_manifold.humanoid.systems.diagram`), simulates a
walk and returns its summary (``fell``, foothold errors measured in the simulation, torso
tilt, real-time factor, planning time per step, ...); it can keep a live Meshcat, write a
self-contained HTML recording (target footholds and the centre-of-mass trace drawn) and a
JSON summary. :func:`run_default_walk` is the embedded default of ``drake-manifold walk``
with no options.

In a notebook::

    from pydrake.geometry import Meshcat
    from pydrake.systems.analysis import Simulator
    from drake_manifold.humanoid import StepPlanner, WalkStart, build_walk_diagram, random_footsteps

    planner, start = StepPlanner.default(), WalkStart.default("left")
    steps = random_footsteps(planner, 6, 0, start.stance_xy, start.other_xy, start.stance)
    diagram, handles = build_walk_diagram(planner, steps, meshcat=Meshcat(), start=start)
    Simulator(diagram).AdvanceTo(handles.end_time)

World frame: x forward, y left, z up, the ground at z = 0; metres, radians, seconds.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from pydrake.geometry import (
    Meshcat,
)
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Context

from drake_manifold.errors import DrakeManifoldError, InputError
from drake_manifold.evaluation.bars import WALK_FOOTHOLD_ERROR_BAR_M as FOOTHOLD_ERROR_BAR_M
from drake_manifold.evaluation.bars import WALK_PLANNING_TIME_BAR_S as PLANNING_TIME_BAR_S
from drake_manifold.humanoid.planning.footsteps import (
    DEFAULT_MAX_STEPS,
    check_footsteps_in_range,
    footsteps_from_targets,
    footsteps_to_goal,
    load_footsteps,
    random_footsteps,
)
from drake_manifold.humanoid.robot.model import (
    TORSO_BODY,
    sole_frame,
)
from drake_manifold.humanoid.sim.settings import SimulationSettings
from drake_manifold.humanoid.systems.diagram import (
    DEFAULT_DWELL,
    DEFAULT_FINAL_HOLD,
    DEFAULT_PHASE_DURATIONS,
    DEFAULT_SETTLE,
    WalkHandles,
    WalkStart,
    build_walk_diagram,
    draw_com_trace,
)
from drake_manifold.humanoid.systems.disturbances import Push, draw_push_arrows, parse_push
from drake_manifold.humanoid.systems.disturbances import random_pushes as random_push_list
from drake_manifold.io.files import write_atomic_bytes, write_json
from drake_manifold.io.provenance import machine_load
from drake_manifold.utils.progress import progress as progress_bar
from drake_manifold.utils.validation import check_seed
from drake_manifold.visualization.meshcat import page_meshcat

if TYPE_CHECKING:
    from drake_manifold.humanoid.planning.step_planner import StepPlanner

__all__ = [
    "DEFAULT_HTML",
    "DEFAULT_JSON",
    "DEFAULT_STEPS",
    "run_default_walk",
    "is_timing_key",
    "run_walk",
    "torso_height_and_tilt",
    "walk_benchmark",
    "without_timing",
]


#: The embedded default walk: number of steps and output files (current folder).
DEFAULT_STEPS = 6
#: ... each swing foot landing 2.2-2.7 cm ahead of the stance foot (the learnt range ends at
#: 3 cm, less the sampling margin), so that every foot moves about 5 cm per step and the
#: default walk covers about 15 cm instead of stepping in place.
DEFAULT_MIN_STEP_M = 0.022
DEFAULT_HTML = "walk.html"
DEFAULT_JSON = "walk.json"
#: Reactive re-planning within a step is off by default: on the push benchmark (seeds 0-4)
#: it survives the same impulse as the per-step planner in all 16 cells, no more
#: (docs/DESIGN.md §6.6).
DEFAULT_REACTIVE = False
#: The robot has fallen when its torso origin is below this height (m) ...
FALL_HEIGHT_M = 0.12
#: ... or the torso's z axis is tilted more than this from the vertical (degrees).
FALL_TILT_DEG = 30.0
#: A landed sole is "down" when its centre is at most this high (m).
TOUCHDOWN_HEIGHT_M = 0.003
#: How often the legacy simulation loop checked for a fall (s); the period in use is
#: ``SimulationSettings.fall_check_period``.
FALL_CHECK_PERIOD_S = 0.05
#: Summary keys that hold simulated (not wall-clock) times or settings although they
#: mention time.
_SIMULATED_TIME_KEYS = frozenset({"sim_time_s", "fall_time_s", "time_step_s"})


# --------------------------------------------------------------------------------------
# Simulation
# --------------------------------------------------------------------------------------


def torso_height_and_tilt(plant: MultibodyPlant, plant_context: Context, model) -> tuple:
    """``(height m, tilt deg)`` of the torso: its origin's z and the angle of its z axis
    from the world's vertical."""
    X = plant.EvalBodyPoseInWorld(plant_context, plant.GetBodyByName(TORSO_BODY, model))
    tilt = np.degrees(np.arccos(np.clip(X.rotation().matrix()[2, 2], -1.0, 1.0)))
    return float(X.translation()[2]), float(tilt)


def run_walk(
    steps: int = DEFAULT_STEPS,
    seed: int = 0,
    meshcat: bool | Meshcat = False,
    html: str | os.PathLike | None = None,
    json_path: str | os.PathLike | None = None,
    footholds: Sequence[Sequence[float]] | None = None,
    phase_durations: tuple[float, float] = DEFAULT_PHASE_DURATIONS,
    progress: bool = True,
    planner: StepPlanner | None = None,
    first_stance: str = "left",
    time_step: float | None = None,
    dwell_duration: float = DEFAULT_DWELL,
    settle_duration: float = DEFAULT_SETTLE,
    final_hold: float = DEFAULT_FINAL_HOLD,
    realtime_rate: float | None = None,
    wait: bool | None = None,
    compensate_droop: bool = True,
    reanchor: bool = False,
    pushes: Sequence[Push] = (),
    reactive: bool = DEFAULT_REACTIVE,
    random_pushes: tuple[int, float] | None = None,
    goal: Sequence[float] | None = None,
    max_steps: int = DEFAULT_MAX_STEPS,
    footsteps_file: str | os.PathLike | None = None,
    keep_trace: bool = False,
    sim: SimulationSettings | str | None = None,
    min_step: float = 0.0,
) -> dict[str, Any]:
    """Simulate a walk of the KHR-1HV and return its summary.

    Args:
        steps: number of random steps (ignored when ``footholds`` is given).
        seed: seed of the random footholds (``numpy.random.default_rng(seed)``).
        meshcat: True: start a Meshcat server, print its URL, run at ``realtime_rate``
            (default 1) and, after the walk, replay it there and (``wait``, default True)
            wait for Ctrl-C. A Meshcat object: draw into it (no waiting). False: none
            (unless ``html`` needs one).
        html: write a self-contained HTML recording of the walk here (Meshcat's
            ``StaticHtml``), with the target footholds and the CoM trace drawn.
        json_path: write the summary here (JSON).
        footholds: a user's list of world footholds ``[(x, y), ...]`` (m) for the swing
            sole of each step, stances alternating from ``first_stance`` (the walk starts
            from :meth:`WalkStart.default`: stance sole at ``(0, +-0.04)``).
        phase_durations: ``(weight_shift, swing)`` durations (s).
        progress: show a progress bar (one tick per step).
        planner: the step planner (default ``StepPlanner.default()``, the shipped models).
        first_stance: stance foot of the first step.
        time_step: plant time step (s); overrides ``sim``'s.
        dwell_duration, settle_duration, final_hold: see :func:`build_walk_diagram`.
        realtime_rate: target real-time rate of the simulator (None: as fast as possible;
            a live Meshcat defaults to 1).
        wait: after a live-Meshcat walk, block until Ctrl-C.
        compensate_droop, reanchor: options of the
            :class:`~drake_manifold.humanoid.systems.planner.ManifoldStepPlanner` (servo droop
            feed-forward; re-anchoring the start poses on the manifold).
        pushes: torso pushes (:class:`~drake_manifold.humanoid.systems.disturbances.Push`), drawn
            as arrows in the recording.
        reactive: re-plan within a step from the measured state (the planner's option).
        random_pushes: ``(n, impulse)``: also ``n`` horizontal pushes of ``impulse`` (N s,
            0.1 s each) at random times during the steps and in random directions, drawn
            with ``seed``.
        goal: ``(x, y)`` (m, world): walk there (:func:`footsteps_to_goal`, at most
            ``max_steps`` steps; refused before the simulation when out of reach).
        footsteps_file: walk the footholds of this CSV or JSON file
            (:func:`~drake_manifold.humanoid.planning.footsteps.load_footsteps`); footholds outside
            the learnt range are refused before the simulation, naming the step.
        keep_trace: also return ``trace``: the logged ``time_s`` ``(N,)``, ``com_m``
            ``(N, 3)`` (world) and ``torso_tilt_deg`` ``(N,)``.
        sim: the :class:`~drake_manifold.humanoid.sim.settings.SimulationSettings` or a
            preset name (``"default"``, ``"legacy"``); None: the default.
        min_step: smallest forward dx (m) of a random step in the stance-sole frame (see
            :func:`~drake_manifold.humanoid.planning.footsteps.random_footsteps`).

    Returns:
        The summary dict: ``steps_requested``, ``steps_completed``, ``fell`` (and
        ``fall_reason``, ``fall_time_s``), ``foothold_errors_m`` (per step: the landed swing
        sole's centre against its target, horizontal, world, measured in the simulation
        ``dwell_duration`` after the swing), ``foothold_error_max_m``,
        ``max_torso_tilt_deg``, ``min_torso_height_m``, ``real_time_factor`` (simulated /
        wall time of the simulation), ``cpu_time_s`` (this thread's CPU time in the
        simulation loop), ``planning_time_s`` (per step), its median and max,
        ``error`` (None, or why the planner refused a step: the walk stops there),
        ``steps`` (per-step details), ``seed``, ``settings``, ``files``; ``pushes`` (each
        push), ``replans`` (each reactive re-plan: time, reasons, deviation, planning
        time, targets) with ``replan_count`` and ``replan_time_median_s``. The wall-clock
        fields (which vary from run to run) are those :func:`is_timing_key` names;
        :func:`without_timing` drops them.
    """
    pushes = tuple(pushes)
    sim = SimulationSettings.named(sim)
    if time_step is not None:
        sim = sim.with_time_step(time_step)
    if planner is None:
        from drake_manifold.humanoid.planning.step_planner import StepPlanner

        planner = StepPlanner.default()
    start = WalkStart.default(first_stance)
    sources = [goal is not None, footsteps_file is not None, footholds is not None]
    if sum(sources) > 1:
        raise InputError("give at most one of goal, footsteps_file and footholds")
    if goal is not None:
        footsteps = footsteps_to_goal(
            planner, goal, start.stance_xy, start.other_xy, first_stance, max_steps
        )
    elif footsteps_file is not None:
        footsteps, rows = load_footsteps(footsteps_file, first_stance)
        if footsteps[0].stance != first_stance:
            start = WalkStart.default(footsteps[0].stance)
            first_stance = start.stance
        check_footsteps_in_range(planner, footsteps, start.stance_xy, start.other_xy, rows)
    elif footholds is not None:
        footsteps = footsteps_from_targets(footholds, first_stance)
    else:
        if int(steps) < 1:
            raise InputError(f"steps must be >= 1, got {steps}")
        check_seed(seed)
        footsteps = random_footsteps(
            planner, int(steps), np.random.default_rng(seed), start.stance_xy, start.other_xy,
            first_stance, min_step=min_step,
        )  # fmt: skip

    if random_pushes is not None:
        n, impulse = check_random_pushes(*random_pushes)
        period = sum(phase_durations) + dwell_duration
        window = (settle_duration, settle_duration + len(footsteps) * period)
        pushes = tuple(sorted(
            (*pushes, *random_push_list(n, impulse, np.random.default_rng([seed, 1]), window)),
            key=lambda p: p.time_s,
        ))  # fmt: skip

    live = meshcat is True or isinstance(meshcat, Meshcat)
    viewer: Meshcat | None = None
    if isinstance(meshcat, Meshcat):
        viewer = meshcat
    elif meshcat is True:
        viewer = Meshcat()
    elif html is not None:
        viewer = page_meshcat()  # only for the recording: no server log line
    if meshcat is True:
        print(f"Meshcat: {viewer.web_url()}", flush=True)
        if realtime_rate is None:
            realtime_rate = 1.0
    if viewer is not None:
        viewer.Delete()

    diagram, handles = build_walk_diagram(
        planner,
        footsteps,
        meshcat=viewer,
        time_step=sim.time_step,
        phase_durations=phase_durations,
        dwell_duration=dwell_duration,
        settle_duration=settle_duration,
        final_hold=final_hold,
        start=start,
        compensate_droop=compensate_droop,
        reanchor=reanchor,
        pushes=pushes,
        reactive=reactive,
        log_period=sim.log_period,
        publish_period=sim.publish_period,
        contact_approximation=sim.contact_approximation,
    )
    simulator = Simulator(diagram)
    if realtime_rate:
        simulator.set_target_realtime_rate(float(realtime_rate))
    context = simulator.get_mutable_context()
    plant, model = handles.plant, handles.model
    plant_context = plant.GetMyContextFromRoot(context)
    recording = handles.visualizer is not None and (html is not None or meshcat is True)
    if recording:
        handles.visualizer.StartRecording(set_transforms_while_recording=live)

    simulator.Initialize()
    fell, fall_reason, fall_time = False, None, None
    height0, _ = torso_height_and_tilt(plant, plant_context, model)
    boundaries = [handles.planner.step_start_time(k) for k in range(1, len(footsteps) + 1)]
    boundaries[-1] = handles.end_time
    wall_start, cpu_start = time.perf_counter(), time.thread_time()
    bar = progress_bar(range(len(footsteps)), desc="walk", enabled=progress)
    error = None
    checked_tilts, checked_heights = [], []  # the fall checks' own samples, kept
    try:
        for k in bar:
            t_end = boundaries[k]
            while context.get_time() < t_end - 1e-9:
                simulator.AdvanceTo(min(t_end, context.get_time() + sim.fall_check_period))
                height, tilt = torso_height_and_tilt(plant, plant_context, model)
                checked_tilts.append(tilt)
                checked_heights.append(height)
                if height < FALL_HEIGHT_M or tilt > FALL_TILT_DEG:
                    fell, fall_time = True, context.get_time()
                    fall_reason = (
                        f"torso height {height:.3f} m < {FALL_HEIGHT_M} m"
                        if height < FALL_HEIGHT_M
                        else f"torso tilt {tilt:.1f} deg > {FALL_TILT_DEG} deg"
                    )
                    break
            if fell:
                break
        # One more tick so that the boundary event at the end of the last step (which only
        # measures the landed soles) has run.
        if not fell:
            simulator.AdvanceTo(handles.end_time + 1e-3)
    except DrakeManifoldError as exc:
        # A step the planner refused (e.g. a target out of reach): stop and report it.
        error = f"t = {context.get_time():.3f} s: {type(exc).__name__}: {exc}"
    wall = time.perf_counter() - wall_start
    cpu = time.thread_time() - cpu_start
    sim_time = context.get_time()

    planner_context = handles.planner.GetMyContextFromRoot(context)
    records = handles.planner.get_state(planner_context).records
    log = handles.state_log.FindLog(context)
    com, heights, tilts = _trace(plant, model, log.data())

    final_soles = {
        side: sole_frame(plant, model, side).CalcPoseInWorld(plant_context).translation()
        for side in ("left", "right")
    }
    summary = _summarise(
        handles, records, final_soles, fell, fall_reason, fall_time, sim_time, wall
    )
    summary["error"] = error
    # CPU time of this thread in the simulation loop: unlike the wall time, it does not
    # grow when other processes share the cores (benchmarks compare it).
    summary["cpu_time_s"] = float(cpu)
    # How busy the machine was beside the timings (planning time, real-time factor).
    summary["machine"] = machine_load(run=(wall, cpu)).to_dict()
    summary.update(_disturbance_summary(pushes, handles.planner.get_state(planner_context)))
    # The logged trace is sampled more sparsely than the fall checks: the extremes cover both,
    # so a fall's tilt is never above the summary's maximum.
    extreme_tilts = np.append(tilts, checked_tilts)
    extreme_heights = np.append(heights, checked_heights)
    summary["max_torso_tilt_deg"] = (
        float(np.max(extreme_tilts)) if len(extreme_tilts) else float("nan")
    )
    summary["min_torso_height_m"] = (
        float(np.min(extreme_heights)) if len(extreme_heights) else float("nan")
    )
    summary["initial_torso_height_m"] = height0
    if keep_trace:
        summary["trace"] = {
            "time_s": log.sample_times().tolist(),
            "com_m": com.tolist(),
            "torso_tilt_deg": tilts.tolist(),
        }
    summary["seed"] = int(seed) if footholds is None else None
    summary["goal"] = _goal_summary(goal, final_soles)
    summary["footholds_planned"] = [
        {"step": k, "stance": f.stance, "target_world_m": list(f.target)}
        for k, f in enumerate(footsteps)
    ]
    summary["settings"] = {
        "steps": len(footsteps),
        "footholds": (
            "user list"
            if footholds is not None
            else f"goal {list(map(float, goal))}"
            if goal is not None
            else f"file {footsteps_file}"
            if footsteps_file is not None
            else "random (forward)"
        ),  # fmt: skip
        "min_step_m": None if footholds is not None else float(min_step),
        "first_stance": first_stance,
        "phase_durations_s": [float(d) for d in phase_durations],
        "dwell_duration_s": float(dwell_duration),
        "settle_duration_s": float(settle_duration),
        "final_hold_s": float(final_hold),
        "time_step_s": float(sim.time_step),
        "contact": f"discrete, {sim.contact_approximation.upper()}",
        "simulation": sim.to_json(),
        "realtime_rate": realtime_rate,
        "start": asdict(start),
        "fall_height_m": FALL_HEIGHT_M,
        "fall_tilt_deg": FALL_TILT_DEG,
        "planner": type(planner).__module__ + "." + type(planner).__name__,
        "planner_n_via": getattr(planner, "n_via", None),
        "swing_clearance_m": getattr(planner, "clearance", None),
        "compensate_droop": bool(compensate_droop),
        "reanchor": bool(reanchor),
        "reactive": bool(reactive),
    }
    summary["files"] = {}

    if viewer is not None:
        draw_com_trace(viewer, com)
        if pushes:
            draw_push_arrows(
                viewer,
                pushes,
                log.sample_times(),
                _torso_positions(plant, model, log.data()),
                handles.visualizer.get_mutable_recording() if recording else None,
            )
    if recording:
        handles.visualizer.StopRecording()
        handles.visualizer.PublishRecording()
    # The summary first: if the recording cannot be written (a full disk), it is kept.
    if html is not None:
        summary["files"]["html"] = str(Path(html))
    if json_path is not None:
        summary["files"]["json"] = str(Path(json_path))
        write_json(json_path, summary)
    if html is not None:
        write_atomic_bytes(html, viewer.StaticHtml().encode())
    if meshcat is True:
        summary["meshcat_url"] = viewer.web_url()
        if wait is None or wait:
            print(f"Meshcat: {viewer.web_url()} (replay with the animation controls; Ctrl-C quits)")
            try:
                while True:
                    time.sleep(1.0)
            except KeyboardInterrupt:
                pass
    return summary


def parse_pushes(specs: Sequence[str]) -> tuple[Push, ...]:
    """Pushes from their CLI spellings ``T:FX,FY,FZ[:DURATION]`` (see
    :func:`~drake_manifold.humanoid.systems.disturbances.parse_push`)."""
    return tuple(parse_push(spec) for spec in specs)


def check_random_pushes(n: int, impulse: float | None) -> tuple[int, float]:
    """``(n, impulse)`` of random pushes, checked: ``n >= 1`` needs an impulse > 0 (N s)."""
    if isinstance(n, bool) or int(n) != n or n < 0:
        raise InputError(f"the number of random pushes must be an integer >= 0, got {n!r}")
    if impulse is None:
        raise InputError("random pushes need an impulse (--push-impulse, N s)")
    if n < 1:
        raise InputError("--push-impulse needs --pushes N (N >= 1)")
    if not (np.isfinite(impulse) and impulse > 0):
        raise InputError(f"the push impulse must be > 0 N s, got {impulse}")
    return int(n), float(impulse)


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


def _goal_summary(goal, final_soles) -> dict[str, Any] | None:
    """Where the walk ended against its goal: the soles' midpoint (m, world)."""
    if goal is None:
        return None
    middle = 0.5 * (final_soles["left"][:2] + final_soles["right"][:2])
    return {
        "goal_m": [float(g) for g in goal],
        "reached_m": middle.tolist(),
        "error_m": float(np.linalg.norm(middle - np.asarray(goal, dtype=float))),
    }


def _disturbance_summary(pushes, planner_state) -> dict[str, Any]:
    """The pushes and the reactive re-plans of a walk (JSON-ready)."""
    replans = [r.to_json() for r in planner_state.replans]
    timed = [r["planning_time_s"] for r in replans if r["phase"] != "boundary"]
    return {
        "pushes": [p.to_json() for p in pushes],
        "replans": replans,
        "replan_count": len(timed),
        "replan_time_median_s": _median(timed),
    }


def _torso_positions(plant: MultibodyPlant, model, data: np.ndarray) -> np.ndarray:
    """Torso origin positions ``(N, 3)`` (m, world) of a state log ``(nx, N)``."""
    ctx = plant.CreateDefaultContext()
    torso = plant.GetBodyByName(TORSO_BODY, model)
    nq = plant.num_positions()
    out = []
    for x in np.asarray(data).T:
        plant.SetPositions(ctx, x[:nq])
        out.append(torso.EvalPoseInWorld(ctx).translation())
    return np.asarray(out).reshape(-1, 3)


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


def _trace(plant: MultibodyPlant, model, data: np.ndarray):
    """CoM positions ``(N, 3)``, torso heights ``(N,)`` and tilts ``(N,)`` (deg) of a
    state log ``(nx, N)``."""
    ctx = plant.CreateDefaultContext()
    nq = plant.num_positions()
    com, heights, tilts = [], [], []
    for x in np.asarray(data).T:
        plant.SetPositions(ctx, x[:nq])
        com.append(plant.CalcCenterOfMassPositionInWorld(ctx, [model]))
        h, t = torso_height_and_tilt(plant, ctx, model)
        heights.append(h)
        tilts.append(t)
    return np.asarray(com).reshape(-1, 3), np.asarray(heights), np.asarray(tilts)


def _summarise(
    handles: WalkHandles, records, final_soles, fell, fall_reason, fall_time, sim_time, wall
):
    footsteps = handles.footsteps
    planner = handles.planner
    swing_end = planner.weight_shift_duration + planner.swing_duration
    by_step = {r.step: r for r in records}
    steps_out = []
    errors = []
    completed = 0
    for k, step in enumerate(footsteps):
        rec = by_step.get(k)
        after = by_step.get(k + 1)  # measured at the next boundary: after touchdown + dwell
        entry: dict[str, Any] = {
            "step": k,
            "stance": step.stance,
            "target_world_m": list(step.target),
            "planned": rec is not None and rec.stance is not None,
        }
        if rec is not None and rec.stance is not None:
            entry["target_in_stance_m"] = rec.target_in_stance.tolist()
            entry["stance_sole_pose_xyz_yaw"] = rec.stance_sole_pose.tolist()
            entry["planning_time_s"] = rec.planning_time_s
            entry["planner_time_s"] = rec.planner_time_s
            entry["weight_shift_planner_time_s"] = rec.weight_shift_time_s
            entry["swing_planner_time_s"] = rec.swing_time_s
            entry["compensation_time_s"] = rec.compensation_time_s
            entry["planner_warnings"] = list(rec.warnings)
            entry["reanchor_rad"] = rec.reanchor_rad
            entry["reanchor_time_s"] = rec.reanchor_time_s
        landed = None
        if after is not None:
            landed = after.sole_positions[step.swing]
        elif not fell and rec is not None and sim_time >= rec.time_s + swing_end:
            # The walk stopped (a refused step) after this touchdown: measure it now.
            landed = final_soles[step.swing]
        if landed is not None:
            error = float(np.linalg.norm(landed[:2] - step.xy))
            entry["landed_world_m"] = landed.tolist()
            entry["foothold_error_m"] = error
            entry["touched_down"] = bool(abs(landed[2]) <= TOUCHDOWN_HEIGHT_M)
            measured_at = after.time_s if after is not None else sim_time
            if not (fell and fall_time is not None and fall_time <= measured_at):
                errors.append(error)
                completed += 1
        steps_out.append(entry)
    planned = [r for r in records if r.stance is not None]
    planning = [r.planning_time_s for r in planned]
    return {
        "steps_requested": len(footsteps),
        "steps_completed": completed,
        "fell": bool(fell),
        "fall_reason": fall_reason,
        "fall_time_s": fall_time,
        "foothold_errors_m": errors,
        "foothold_error_max_m": float(max(errors)) if errors else float("nan"),
        "foothold_error_mean_m": float(np.mean(errors)) if errors else float("nan"),
        "all_touched_down": all(s.get("touched_down", False) for s in steps_out[:completed]),
        "planning_time_s": planning,
        "planning_time_median_s": float(np.median(planning)) if planning else float("nan"),
        "planning_time_max_s": float(np.max(planning)) if planning else float("nan"),
        "plan_step_time_median_s": _median([r.planner_time_s for r in planned]),
        "reanchor_time_median_s": _median([r.reanchor_time_s for r in planned[1:]]),
        "reanchor_max_rad": float(max((r.reanchor_rad for r in planned), default=0.0)),
        "planner_warnings": sum(len(r.warnings) for r in planned),
        "sim_time_s": float(sim_time),
        "wall_time_s": float(wall),
        "real_time_factor": float(sim_time / wall) if wall > 0 else float("nan"),
        "steps": steps_out,
    }


def _median(values) -> float:
    return float(np.median(values)) if len(values) else float("nan")


def run_default_walk(out_dir: str | os.PathLike = ".", progress: bool = True) -> dict[str, Any]:
    """The embedded default walk (``drake-manifold walk`` with no options): the shipped
    models, :data:`DEFAULT_STEPS` random forward steps of at least
    :data:`DEFAULT_MIN_STEP_M` (seed 0), writing :data:`DEFAULT_HTML` and
    :data:`DEFAULT_JSON` to ``out_dir``. Returns the summary."""
    out = Path(out_dir)
    return run_walk(
        steps=DEFAULT_STEPS,
        seed=0,
        min_step=DEFAULT_MIN_STEP_M,
        html=out / DEFAULT_HTML,
        json_path=out / DEFAULT_JSON,
        progress=progress,
    )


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

    ``kwargs`` go to :func:`run_walk` (e.g. ``phase_durations``). Returns (and with
    ``json_path`` writes) ``falls``, ``foothold_error_max_m``, ``planning_time_median_s``
    (over every step of every walk), ``real_time_factor_min``/``_median``, ``passed``
    (per bar) and ``runs`` (each walk's summary without its per-step details).
    """
    if planner is None:
        from drake_manifold.humanoid.planning.step_planner import StepPlanner

        planner = StepPlanner.default()
    runs = []
    for seed in seeds:
        summary = run_walk(steps=steps, seed=seed, planner=planner, progress=progress, **kwargs)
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
