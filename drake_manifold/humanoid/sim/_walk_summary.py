"""The parts of a walk's summary computed from its simulation (for :mod:`.walk`): the torso's
height and tilt, the logged trace, the per-step results, the goal and the disturbances.

World frame: x forward, y left, z up; metres, degrees for tilts, seconds.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Context

from drake_manifold.humanoid.robot.model import TORSO_BODY
from drake_manifold.humanoid.systems.diagram import WalkHandles

#: A landed sole is "down" when its centre is at most this high (m).
TOUCHDOWN_HEIGHT_M = 0.003


def torso_height_and_tilt(plant: MultibodyPlant, plant_context: Context, model) -> tuple:
    """``(height m, tilt deg)`` of the torso: its origin's z and the angle of its z axis
    from the world's vertical."""
    X = plant.EvalBodyPoseInWorld(plant_context, plant.GetBodyByName(TORSO_BODY, model))
    tilt = np.degrees(np.arccos(np.clip(X.rotation().matrix()[2, 2], -1.0, 1.0)))
    return float(X.translation()[2]), float(tilt)


def goal_summary(goal, final_soles) -> dict[str, Any] | None:
    """Where the walk ended against its goal: the soles' midpoint (m, world)."""
    if goal is None:
        return None
    middle = 0.5 * (final_soles["left"][:2] + final_soles["right"][:2])
    return {
        "goal_m": [float(g) for g in goal],
        "reached_m": middle.tolist(),
        "error_m": float(np.linalg.norm(middle - np.asarray(goal, dtype=float))),
    }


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


def step_summary(
    handles: WalkHandles, records, final_soles, fell, fall_reason, fall_time, sim_time, wall
) -> dict[str, Any]:
    """The per-step part of a walk's summary: steps completed, foothold errors (measured at
    the next step's boundary, or at the end after a refused step), planning times, the fall
    and the simulated and wall time (s)."""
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
        "plan_step_time_median_s": median([r.planner_time_s for r in planned]),
        "reanchor_time_median_s": median([r.reanchor_time_s for r in planned[1:]]),
        "reanchor_max_rad": float(max((r.reanchor_rad for r in planned), default=0.0)),
        "planner_warnings": sum(len(r.warnings) for r in planned),
        "sim_time_s": float(sim_time),
        "wall_time_s": float(wall),
        "real_time_factor": float(sim_time / wall) if wall > 0 else float("nan"),
        "steps": steps_out,
    }


def median(values) -> float:
    """The median, NaN for no values."""
    return float(np.median(values)) if len(values) else float("nan")
