"""Where the KHR-1HV's stepping program reaches, and where its optimum is smooth.

Two measurements, with the skills' own optimiser (the reach pre-check lifted):

- ``--grid``: for each yaw and lateral spacing of a grid, warm-started chains of footholds
  outward along dx from dx = 0 (both signs) until a solve fails, for the swing on the
  ground (z = 0), at the top of its arc (z = 3 cm) and the weight shift's start (s = 0).
  Per row it prints the dx range solved and the dx range whose pose keeps every joint at
  least ``--joint-margin`` rad inside its limits: beyond it an inequality binds and the
  optimum has a crease, which the planner's charts cannot carry.
- ``--box DX DY_LOW DY_HIGH YAW_DEG``: a candidate region (dx in [-DX, DX] m, dy in
  [DY_LOW, DY_HIGH] m, yaw in [-YAW_DEG, YAW_DEG]): its 27 corner/face/centre footholds and
  ``--samples`` random ones, each reached by a 5-solve chain from the box's centre, with the
  smallest joint-limit margin (rad) and leg distance (m) over them and the footholds where
  they occur.

``--json FILE`` writes the rows, the settings and the software versions (strict JSON).
About 6 minutes for the default grid, 1 minute for a box, on one core.

    python tools/stepping_reach.py --box 0.05 -0.09 -0.08 12
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

from drake_manifold.humanoid.skills import SwingSkill, WeightShiftSkill
from drake_manifold.io import software_versions, write_json
from drake_manifold.utils import run_tool

_DEG = np.pi / 180.0
_YAWS = (-35, -30, -25, -20, -15, -10, 0, 10, 15, 20, 25, 30, 35)
_SPACINGS = (-0.14, -0.13, -0.12, -0.11, -0.10, -0.09, -0.085, -0.08, -0.075, -0.07)
_DX = (0.0, 0.02, 0.04, 0.06, 0.08, 0.10, 0.12)


class _Swing(SwingSkill):
    def is_reachable(self, x: np.ndarray) -> bool:
        return True


class _WeightShift(WeightShiftSkill):
    def is_reachable(self, x: np.ndarray) -> bool:
        return True


def _probes() -> dict:
    """Per probe name: the skill and the goal of a foothold ``(dx, dy, yaw_rad)``."""
    swing, shift = _Swing("left"), _WeightShift("left")
    return {
        "swing z=0": (swing, lambda f: [f[0], f[1], 0.0, f[2]]),
        "swing z=3cm": (swing, lambda f: [f[0], f[1], 0.03, f[2]]),
        "weight shift s=0": (shift, lambda f: [f[0], f[1], f[2], 0.0]),
    }


def _margins(pose) -> tuple[float, float]:
    m = pose.details["margins"]
    return float(m["joint_limit_margin_rad"]), float(m["leg_distance_m"])


def grid(joint_margin: float) -> list[dict]:
    rows = []
    for name, (skill, goal) in _probes().items():
        for yaw in _YAWS:
            for dy in _SPACINGS:
                solved, smooth = [], []
                for sign in (1.0, -1.0):
                    q = None
                    for dx in _DX:
                        pose = skill.solve(np.array(goal((sign * dx, dy, yaw * _DEG))), q)
                        if not pose.success:
                            break
                        q = pose.q
                        solved.append(sign * dx)
                        if _margins(pose)[0] >= joint_margin:
                            smooth.append(sign * dx)
                rows.append(_grid_row(name, yaw, dy, solved, smooth))
        print(f"{name}: done", file=sys.stderr, flush=True)
    return rows


def _grid_row(name: str, yaw: float, dy: float, solved: list, smooth: list) -> dict:
    def span(values):
        return [min(values), max(values)] if values else None

    return {
        "probe": name,
        "yaw_deg": yaw,
        "dy_m": dy,
        "dx_solved_m": span(solved),
        "dx_smooth_m": span(smooth),
    }


def box(dx: float, dy_low: float, dy_high: float, yaw_deg: float, samples: int) -> list[dict]:
    rng = np.random.default_rng(0)
    lo = np.array([-dx, dy_low, -yaw_deg * _DEG])
    hi = np.array([dx, dy_high, yaw_deg * _DEG])
    centre = 0.5 * (lo + hi)
    points = [np.array(p) for p in np.array(np.meshgrid(*zip(lo, centre, hi))).reshape(3, -1).T]
    points += list(rng.uniform(lo, hi, size=(samples, 3)))
    rows = []
    for name, (skill, goal) in _probes().items():
        q_centre = skill.solve(np.array(goal(centre))).raise_if_failed().q
        worst_joint, worst_leg, failed = (np.inf, None), (np.inf, None), 0
        for point in points:
            q, pose = q_centre, None
            for t in np.linspace(0.2, 1.0, 5):
                pose = skill.solve(np.array(goal(centre + t * (point - centre))), q)
                if not pose.success:
                    break
                q = pose.q
            if not pose.success:
                failed += 1
                continue
            joint, leg = _margins(pose)
            foothold = [point[0], point[1], point[2] / _DEG]
            worst_joint = min(worst_joint, (joint, foothold), key=lambda w: w[0])
            worst_leg = min(worst_leg, (leg, foothold), key=lambda w: w[0])
        rows.append(
            {
                "probe": name,
                "footholds": len(points),
                "failed": failed,
                "joint_limit_margin_rad_min": worst_joint[0],
                "at_foothold_m_m_deg": worst_joint[1],
                "leg_distance_m_min": worst_leg[0],
                "leg_distance_at_m_m_deg": worst_leg[1],
            }
        )
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--grid", action="store_true", help="the reach grid")
    parser.add_argument(
        "--box", nargs=4, type=float, metavar=("DX", "DY_LOW", "DY_HIGH", "YAW_DEG")
    )
    parser.add_argument("--samples", type=int, default=40, help="random footholds of --box")
    parser.add_argument("--joint-margin", type=float, default=0.01, help="rad, for --grid")
    parser.add_argument("--json", default=None, help="write the rows here")
    args = parser.parse_args(argv)
    if not args.grid and args.box is None:
        parser.error("give --grid or --box")
    if args.box is not None and not all(math.isfinite(v) for v in args.box):
        parser.error(f"--box takes four finite numbers, got {args.box}")
    out = {"settings": vars(args), "software": software_versions()}
    if args.grid:
        out["grid"] = grid(args.joint_margin)
        for row in out["grid"]:
            print(json.dumps(row))
    if args.box is not None:
        out["box"] = box(*args.box, samples=args.samples)
        for row in out["box"]:
            print(json.dumps(row))
    if args.json:
        write_json(args.json, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(run_tool(main))
