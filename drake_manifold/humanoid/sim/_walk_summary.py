"""The parts of a walk's summary computed from its simulation (for :mod:`.walk`): the torso's
height and tilt, the logged trace, the per-step results (touch-down position and heading),
the walked path, the goal and the disturbances.

World frame: x forward, y left, z up; metres, degrees for tilts and headings (a heading is
a sole's yaw about the world z axis, 0 = facing world +x), seconds of simulated time.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.framework import Context

from drake_manifold.humanoid.robot.model import SOLE_LENGTH, SOLE_WIDTH, TORSO_BODY, SoleFrames
from drake_manifold.humanoid.skills.task_space import wrap_angle
from drake_manifold.humanoid.systems.diagram import WalkHandles

#: A landed sole is "down" when its centre is at most this high (m).
TOUCHDOWN_HEIGHT_M = 0.003
#: Spacing (s, simulated) of the CoM ground track kept in a summary's ``path``.
PATH_COM_PERIOD_S = 0.1


def torso_height_and_tilt(
    plant: MultibodyPlant, plant_context: Context, model, torso: BodyIndex | None = None
) -> tuple[float, float]:
    """``(height m, tilt deg)`` of the torso: its origin's z and the angle of its z axis
    from the world's vertical. ``torso``: its body's index, when the caller kept it (the
    fall checks run at 100 Hz; a look-up by name costs as much as the pose)."""
    body = plant.GetBodyByName(TORSO_BODY, model) if torso is None else plant.get_body(torso)
    X = plant.EvalBodyPoseInWorld(plant_context, body)
    # Scalar math: numpy's clip and arccos on one number cost several times the pose.
    cos_tilt = min(1.0, max(-1.0, float(X.rotation().matrix()[2, 2])))
    return float(X.translation()[2]), math.degrees(math.acos(cos_tilt))


def goal_summary(goal, final_soles, final_yaws=None) -> dict[str, Any] | None:
    """Where the walk ended against its goal ``(x, y)`` (m, world) or ``(x, y, heading)``
    (heading in rad): the soles' midpoint (m, world) and its distance to the goal; with
    ``final_yaws`` (``{side: rad}``, the soles' world yaws), the heading they end at (their
    mean direction) and its error against the goal's heading (deg; the start's heading, 0,
    when the goal has none)."""
    if goal is None:
        return None
    goal = [float(g) for g in goal]
    middle = 0.5 * (final_soles["left"][:2] + final_soles["right"][:2])
    out = {
        "goal_m": goal[:2],
        "reached_m": middle.tolist(),
        "error_m": float(np.linalg.norm(middle - np.asarray(goal[:2], dtype=float))),
    }
    if final_yaws is not None:
        target = goal[2] if len(goal) > 2 else 0.0
        yaws = np.array([final_yaws["left"], final_yaws["right"]])
        heading = float(np.angle(np.exp(1j * yaws).sum()))
        out["goal_heading_deg"] = float(np.degrees(target))
        out["reached_heading_deg"] = float(np.degrees(heading))
        out["heading_error_deg"] = abs(_heading_error_deg(heading, target))
    return out


def disturbance_summary(pushes, planner_state, sim_time: float) -> dict[str, Any]:
    """The pushes and the reactive re-plans of a walk (JSON-ready).

    ``pushes`` lists what acted before the simulation ended at ``sim_time`` (s): each push
    that started (``time_s``, ``force_n``, and the ``duration_s`` and ``impulse_ns`` that
    acted; one cut by a fall or a stopped walk also has ``scheduled_duration_s`` and
    ``scheduled_impulse_ns``); ``pushes_not_applied`` the scheduled pushes that never
    started (:meth:`Push.to_json`)."""
    replans = [r.to_json() for r in planner_state.replans]
    timed = [r["planning_time_s"] for r in replans if r["phase"] != "boundary"]
    acted, not_applied = [], []
    for push in pushes:
        entry = push.to_json()
        duration = push.overlap(push.time_s, float(sim_time))
        if duration <= 0.0:
            not_applied.append(entry)
            continue
        if duration < push.duration_s - 1e-12:
            entry["scheduled_duration_s"] = entry["duration_s"]
            entry["scheduled_impulse_ns"] = entry["impulse_ns"]
            entry["duration_s"] = duration
            entry["impulse_ns"] = float(np.linalg.norm(push.force) * duration)
        acted.append(entry)
    return {
        "pushes": acted,
        "pushes_not_applied": not_applied,
        "replans": replans,
        "replan_count": len(timed),
        "replan_time_median_s": median(timed),
    }


def torso_positions(plant: MultibodyPlant, model, data: np.ndarray) -> np.ndarray:
    """Torso origin positions ``(N, 3)`` (m, world) of a state log ``(nx, N)``."""
    ctx = plant.CreateDefaultContext()
    torso = plant.GetBodyByName(TORSO_BODY, model)
    nq = plant.num_positions()
    out = []
    for x in np.asarray(data).T:
        plant.SetPositions(ctx, x[:nq])
        out.append(torso.EvalPoseInWorld(ctx).translation())
    return np.asarray(out).reshape(-1, 3)


def state_trace(plant: MultibodyPlant, model, data: np.ndarray):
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


def _sole_rotations(
    plant: MultibodyPlant, model, data: np.ndarray
) -> Callable[[int, str], np.ndarray]:
    """``rotation(i, side)``: the world rotation matrix ``(3, 3)`` of the ``side`` sole in
    sample ``i`` of a plant-state log (states ``(nx, N)``)."""
    ctx = plant.CreateDefaultContext()
    nq = plant.num_positions()
    data = np.asarray(data)
    frames = SoleFrames(plant, model)

    def rotation(i: int, side: str) -> np.ndarray:
        plant.SetPositions(ctx, data[:nq, i])
        return frames[side].CalcPoseInWorld(ctx).rotation().matrix()

    return rotation


def sole_yaws_at(
    plant: MultibodyPlant, model, sample_times: np.ndarray, data: np.ndarray
) -> Callable[[float, str], float]:
    """``yaw_at(t, side)``: the world yaw (rad) of the ``side`` sole in the last sample of a
    plant-state log (times ``(N,)`` s, states ``(nx, N)``) at or before ``t`` (the first
    sample before it)."""
    times = np.asarray(sample_times, dtype=float)
    rotation = _sole_rotations(plant, model, data)

    def yaw_at(t: float, side: str) -> float:
        R = rotation(max(int(np.searchsorted(times, t + 1e-9, side="right")) - 1, 0), side)
        return float(np.arctan2(R[1, 0], R[0, 0]))

    return yaw_at


def sole_tilts_over(
    plant: MultibodyPlant, model, sample_times: np.ndarray, data: np.ndarray
) -> Callable[[float, float, str], float]:
    """``tilt_max(t0, t1, side)``: the largest tilt (deg) of the ``side`` sole's z axis from
    the vertical over the samples of a plant-state log (times ``(N,)`` s, states
    ``(nx, N)``) in ``[t0, t1]`` (s; 0 when none is): how far a sole rocked onto an edge
    (a flat sole on the ground is within a fraction of a degree)."""
    times = np.asarray(sample_times, dtype=float)
    rotation = _sole_rotations(plant, model, data)

    def tilt_max(t0: float, t1: float, side: str) -> float:
        samples = np.flatnonzero((times >= t0) & (times <= t1))
        cosines = [rotation(i, side)[2, 2] for i in samples]
        return float(np.degrees(np.arccos(np.clip(min(cosines, default=1.0), -1.0, 1.0))))

    return tilt_max


def _heading_error_deg(landed_rad: float, target_rad: float) -> float:
    """The signed heading error (deg) of a landed sole, wrapped into (-180, 180]."""
    return float(np.degrees(wrap_angle(landed_rad - target_rad)))


def step_summary(
    handles: WalkHandles, records, final_soles, fell, fall_reason, fall_time, sim_time, wall,
    yaw_at: Callable[[float, str], float],
    tilt_max: Callable[[float, float, str], float] | None = None,
) -> dict[str, Any]:  # fmt: skip
    """The per-step part of a walk's summary: steps completed, foothold errors and heading
    errors (measured at the next step's boundary, or at the end after a refused step;
    ``yaw_at(t, side)`` gives a sole's measured world yaw, rad, at simulated time ``t``),
    planning times, the fall and the simulated and wall time (s). With ``tilt_max``
    (:func:`sole_tilts_over`), each planned step also gets ``stance_sole_tilt_max_deg``:
    how far its stance sole tipped from flat between the step's start and the next one's
    (or the walk's end).

    Per step (``steps``): ``target_world_m`` and ``target_heading_deg`` (the footstep),
    and once measured ``landed_world_m`` (the swing sole's centre, m), ``landed_at_s``
    (when, simulated), ``landed_heading_deg``, ``foothold_error_m`` (horizontal distance
    to the target) and ``heading_error_deg`` (landed minus target heading, signed, in
    (-180, 180]). ``heading_errors_deg`` lists their absolute values over the completed
    steps, ``heading_error_max_deg`` the largest."""
    footsteps = handles.footsteps
    planner = handles.planner
    swing_end = planner.weight_shift_duration + planner.swing_duration
    by_step = {r.step: r for r in records}
    steps_out = []
    errors, heading_errors = [], []
    completed = 0
    for k, step in enumerate(footsteps):
        rec = by_step.get(k)
        after = by_step.get(k + 1)  # measured at the next boundary: after touchdown + dwell
        entry: dict[str, Any] = {
            "step": k,
            "stance": step.stance,
            "target_world_m": list(step.target),
            "target_heading_deg": float(np.degrees(step.heading)),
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
            if tilt_max is not None:
                t_end = after.time_s if after is not None else sim_time
                entry["stance_sole_tilt_max_deg"] = tilt_max(rec.time_s, t_end, step.stance)
        landed = None
        if after is not None:
            landed = after.sole_positions[step.swing]
        elif not fell and rec is not None and sim_time >= rec.time_s + swing_end:
            # The walk stopped (a refused step) after this touchdown: measure it now.
            landed = final_soles[step.swing]
        if landed is not None:
            error = float(np.linalg.norm(landed[:2] - step.xy))
            measured_at = float(after.time_s if after is not None else sim_time)
            yaw = yaw_at(measured_at, step.swing)
            heading_error = _heading_error_deg(yaw, step.heading)
            entry["landed_world_m"] = landed.tolist()
            entry["landed_at_s"] = measured_at
            entry["landed_heading_deg"] = float(np.degrees(yaw))
            entry["foothold_error_m"] = error
            entry["heading_error_deg"] = heading_error
            entry["touched_down"] = bool(abs(landed[2]) <= TOUCHDOWN_HEIGHT_M)
            if not (fell and fall_time is not None and fall_time <= measured_at):
                errors.append(error)
                heading_errors.append(abs(heading_error))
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
        "heading_errors_deg": heading_errors,
        "heading_error_max_deg": float(max(heading_errors)) if heading_errors else float("nan"),
        # None when no step completed: "every step landed" says nothing of zero steps.
        "all_touched_down": (
            all(s.get("touched_down", False) for s in steps_out[:completed]) if completed else None
        ),
        "planning_time_s": planning,
        "planning_time_median_s": float(np.median(planning)) if planning else float("nan"),
        "planning_time_max_s": float(np.max(planning)) if planning else float("nan"),
        "plan_step_time_median_s": median([r.planner_time_s for r in planned]),
        "reanchor_time_median_s": median([r.reanchor_time_s for r in planned[1:]]),
        "reanchor_max_rad": float(max((r.reanchor_rad for r in planned), default=0.0)),
        "planner_warnings": sum(len(r.warnings) for r in planned),
        "sim_time_s": float(sim_time),
        "wall_time_s": float(wall),
        "real_time_factor": float(sim_time / wall) if wall > 0 else float("nan"),
        "steps": steps_out,
    }


def path_summary(
    start_soles: dict[str, Sequence[float]],
    footsteps: Sequence,
    steps: list[dict[str, Any]],
    completed: int,
    measured_start: tuple[dict[str, np.ndarray], float] | None,
    com: np.ndarray,
    times: np.ndarray,
) -> dict[str, Any]:
    """The walked path of a walk's summary (JSON-ready).

    Args:
        start_soles: ``{"left": (x, y, heading), "right": ...}`` the planned start soles
            (m, m, rad).
        footsteps: the walk's footsteps (``stance``, ``target`` (x, y) m, ``heading`` rad).
        steps: the summary's per-step entries (:func:`step_summary`); each gets
            ``step_length_m``, the target's distance ahead of the planned stance sole
            along that sole's heading (m).
        completed: the steps completed (the first ``completed`` entries).
        measured_start: ``(soles {side: (3,)} m, t0 s)``, the soles measured at the first
            step's start, or None (no step started).
        com: ``(N, 3)`` CoM positions (m) at the log's ``times`` ``(N,)`` (s).

    Returns:
        Over the footsteps (planned): ``path_length_m`` (the polyline through the soles'
        midpoint at the start and after each footstep), ``heading_change_deg`` (the last
        footstep's heading minus the start heading, turns counted: headings are unwrapped
        step to step), ``heading_range_deg`` ``[min, max]`` and ``heading_span_deg`` of
        the start heading and the footsteps' (unwrapped), ``step_length_range_m`` and
        ``step_length_span_m``. Measured: ``walking_speed_m_per_s``, the distance between
        the soles' midpoints at the first step's start and after the last completed
        step over the simulated time between them (NaN before a completed step); and
        ``path``, what a top view draws: ``sole_size_m`` (length, width), ``start_soles``
        ``{side: [x, y, heading_deg]}``, ``planned_mid_feet_m`` and ``mid_feet_m`` (the
        measured midpoints at the start and after each completed step) as ``[[x, y],
        ...]``, ``com_xy_m`` (the CoM's ground track every :data:`PATH_COM_PERIOD_S`).
    """
    feet = {side: np.asarray(pose, dtype=float)[:3].copy() for side, pose in start_soles.items()}
    heading = float(feet[footsteps[0].stance][2]) if footsteps else 0.0
    headings, lengths = [heading], []
    planned = [0.5 * (feet["left"][:2] + feet["right"][:2])]
    for step, entry in zip(footsteps, steps):
        x, y, h = feet[step.stance]
        ahead = float(np.dot(np.asarray(step.target) - (x, y), (np.cos(h), np.sin(h))))
        entry["step_length_m"] = ahead
        lengths.append(ahead)
        heading += wrap_angle(step.heading - heading)
        headings.append(heading)
        feet[step.swing] = np.array([*step.target, step.heading])
        planned.append(0.5 * (feet["left"][:2] + feet["right"][:2]))
    planned = np.asarray(planned)
    headings_deg = np.degrees(headings)
    measured, speed = [], float("nan")
    if measured_start is not None:
        soles, t0 = measured_start
        last = {side: np.asarray(p, dtype=float)[:2] for side, p in soles.items()}
        measured.append(0.5 * (last["left"] + last["right"]))
        for step, entry in zip(footsteps[:completed], steps[:completed]):
            last[step.swing] = np.asarray(entry["landed_world_m"][:2], dtype=float)
            measured.append(0.5 * (last["left"] + last["right"]))
        if completed:
            duration = steps[completed - 1]["landed_at_s"] - t0
            speed = float(np.linalg.norm(measured[-1] - measured[0]) / duration)
    times = np.asarray(times, dtype=float)
    keep = _every(times, PATH_COM_PERIOD_S)
    return {
        "path_length_m": float(np.sum(np.linalg.norm(np.diff(planned, axis=0), axis=1))),
        "heading_change_deg": float(headings_deg[-1] - headings_deg[0]),
        "heading_range_deg": [float(headings_deg.min()), float(headings_deg.max())],
        "heading_span_deg": float(np.ptp(headings_deg)),
        "step_length_range_m": [min(lengths), max(lengths)] if lengths else None,
        "step_length_span_m": float(np.ptp(lengths)) if lengths else float("nan"),
        "walking_speed_m_per_s": speed,
        "path": {
            "sole_size_m": [SOLE_LENGTH, SOLE_WIDTH],
            "start_soles": {
                side: [float(p[0]), float(p[1]), float(np.degrees(p[2]))]
                for side, p in sorted(start_soles.items())
            },
            "planned_mid_feet_m": np.round(planned, 5).tolist(),
            "mid_feet_m": np.round(np.asarray(measured).reshape(-1, 2), 5).tolist(),
            "com_xy_m": np.round(np.asarray(com)[keep, :2], 5).reshape(-1, 2).tolist(),
        },
    }


def _every(times: np.ndarray, period: float) -> np.ndarray:
    """Indices of the samples at ``times`` (s, sorted) at least ``period`` apart, the first
    and the last kept."""
    keep, next_t = [], -np.inf
    for i, t in enumerate(times):
        if t >= next_t - 1e-9:
            keep.append(i)
            next_t = t + period
    if len(times) and keep[-1] != len(times) - 1:
        keep.append(len(times) - 1)
    return np.asarray(keep, dtype=int)


def median(values) -> float:
    """The median, NaN for no values."""
    return float(np.median(values)) if len(values) else float("nan")
