"""Stand-ins for a campaign's walks, shared by the campaign fault tests: a walk that returns
its summary at once, so that a campaign's bookkeeping is tested without simulating."""

import numpy as np

from drake_manifold.humanoid.sim._walk_summary import path_summary
from drake_manifold.humanoid.sim.campaign import CampaignSettings
from drake_manifold.humanoid.sim.campaign_versions import software_versions_here

#: The settings of the stand-in walks: one step.
SHORT = CampaignSettings(steps=1)


class Step:
    """A footstep as a walk summary reads it: stance, world target (m), heading (rad)."""

    def __init__(self, stance: str, target, heading: float):
        self.stance, self.target, self.heading = stance, tuple(target), float(heading)
        self.swing = "right" if stance == "left" else "left"
        self.xy = np.array(self.target)


def turning_steps(n: int, turn_deg: float, ahead: float = 0.03, width: float = 0.08) -> list:
    """``n`` alternating footsteps from the soles at ``(0, +-width/2)``: each lands
    ``ahead`` (m) in front of the stance sole and ``width`` beside it (in the stance sole's
    frame) and turns ``turn_deg`` from it."""
    feet = {"left": np.array([0.0, width / 2, 0.0]), "right": np.array([0.0, -width / 2, 0.0])}
    steps, stance = [], "left"
    for _ in range(n):
        x, y, h = feet[stance]
        side = 1.0 if stance == "right" else -1.0  # the swing sole's side of the stance sole
        offset = np.array([ahead, side * width])
        rotation = np.array([[np.cos(h), -np.sin(h)], [np.sin(h), np.cos(h)]])
        step = Step(stance, np.array([x, y]) + rotation @ offset, h + np.radians(turn_deg))
        steps.append(step)
        feet[step.swing] = np.array([*step.target, step.heading])
        stance = step.swing
    return steps


def walk_summary(seed: int, steps: int = 1, turn_deg: float = 0.0) -> dict:
    """A walk's summary with the keys a campaign's report reads: ``steps`` footsteps
    turning ``turn_deg`` each, landed 1 mm beside and 0.2 deg off their targets, one step
    per 2.2 s from t = 1 s."""
    footsteps = turning_steps(steps, turn_deg)
    entries = [
        {"step": k, "stance": f.stance, "target_world_m": list(f.target),
         "target_heading_deg": float(np.degrees(f.heading)), "planned": True,
         "landed_world_m": [f.target[0], f.target[1] + 0.001, 0.0],
         "landed_at_s": 1.0 + 2.2 * (k + 1),
         "landed_heading_deg": float(np.degrees(f.heading)) + 0.2, "foothold_error_m": 0.001,
         "heading_error_deg": 0.2}
        for k, f in enumerate(footsteps)
    ]  # fmt: skip
    summary = {
        "seed": seed, "fell": False, "error": None, "steps_completed": steps,
        "steps_requested": steps, "foothold_errors_m": [0.001] * steps,
        "foothold_error_max_m": 0.001, "heading_errors_deg": [0.2] * steps,
        "heading_error_max_deg": 0.2, "max_torso_tilt_deg": 2.0,
        "planning_time_s": [0.004] * steps, "real_time_factor": 4.0, "files": {},
        "steps": entries,
    }  # fmt: skip
    start = {"left": (0.0, 0.04, 0.0), "right": (0.0, -0.04, 0.0)}
    measured = ({side: np.array([*xy[:2], 0.0]) for side, xy in start.items()}, 1.0)
    times = np.arange(0.0, 1.0 + 2.2 * steps, 0.02)
    com = np.zeros((len(times), 3))
    summary.update(path_summary(start, footsteps, entries, steps, measured, com, times))
    return summary


def instant_walk(seed, settings, policy):
    """A stand-in for a walk: its summary at once, with this process's versions."""
    return walk_summary(seed), None, software_versions_here()
