"""The whole-reach walk bars: random walks that turn, a walk to a goal and heading, a straight
metre at speed, on the shipped manifolds and the default walk settings.

Usage: python tools/reach_bars.py [--seeds 0-4] [--steps 20] [--wander] [--json reach_bars.json]

- Random walks (``--steps`` each, one per seed): no fall, every foothold within 1 cm and every
  heading within 1 degree of its footstep, and the footsteps span at least 10 cm of step
  length (the swing sole's distance ahead of the stance sole, along the stance sole's
  heading) and 30 degrees of heading over the walk. The random steps go forward, or with
  ``--wander`` both ways over the whole learnt range (``WalkScenario(wander=True)``).
- ``walk --to 1.0,0.5,90``: no fall, ends within 2 cm and 3 degrees of the goal, in no more
  than 1.5x the steps of the reference plan: the distance over the longest step the learnt
  region allows plus the turn over the largest turn a step allows (both rounded up).
- ``walk --to 1.0,0``: no fall, at least 4 cm/s of simulated time (from the first step's start
  to the last step's end).

Prints one line per walk and a JSON of every figure, the bars and whether each holds (with
the machine load and the software versions); exits 1 when a bar is missed.
"""

from __future__ import annotations

import argparse
import json
import math

from drake_manifold.humanoid import StepPlanner, WalkScenario, run_walk
from drake_manifold.io import machine_load, software_versions, write_json
from drake_manifold.utils import run_tool

BARS = {
    "foothold_error_max_m": 0.01,
    "heading_error_max_deg": 1.0,
    "step_length_span_m": 0.10,
    "heading_span_deg": 30.0,
    "goal_error_m": 0.02,
    "goal_heading_error_deg": 3.0,
    "goal_steps_ratio": 1.5,
    "straight_speed_m_per_s": 0.04,
}
GOAL = (1.0, 0.5, 90.0)
STRAIGHT = (1.0, 0.0)


def _seeds(text: str) -> list[int]:
    """``FIRST-LAST`` (or one seed) as its seeds; an ``argparse`` error for anything else,
    a reversed range included (it would measure no walk and pass every bar)."""
    first, _, last = text.partition("-")
    try:
        seeds = list(range(int(first), int(last or first) + 1))
    except ValueError:
        raise argparse.ArgumentTypeError(f"seeds are FIRST-LAST, got {text!r}") from None
    if not seeds or seeds[0] < 0:
        raise argparse.ArgumentTypeError(
            f"seeds are FIRST-LAST with 0 <= FIRST <= LAST, got {text!r}"
        )
    return seeds


def reference_steps(planner: StepPlanner, goal: tuple[float, float, float]) -> int:
    """Steps of the reference plan to ``goal`` ``(x, y, heading_deg)`` from the start (the
    origin, heading 0): the distance over the longest forward step (the largest dx of the
    learnt footholds box) plus the turn (to face the goal, then to the heading) over the
    largest yaw a step allows, each rounded up."""
    box = planner.footholds_range("left")
    step, turn = float(box.upper[0]), float(max(abs(box.lower[2]), abs(box.upper[2])))
    x, y, heading = goal
    facing = math.atan2(y, x)
    turning = abs(facing) + abs(math.radians(heading) - facing)
    return math.ceil(math.hypot(x, y) / step) + math.ceil(turning / turn)


def _walk(scenario: WalkScenario) -> dict:
    summary = run_walk(scenario, progress=False)
    return {
        "fell": bool(summary["fell"]),
        "steps": summary["steps_completed"],
        "foothold_error_max_m": summary["foothold_error_max_m"],
        "heading_error_max_deg": summary["heading_error_max_deg"],
        "step_length_span_m": summary["step_length_span_m"],
        "heading_span_deg": summary["heading_span_deg"],
        "walking_speed_m_per_s": summary["walking_speed_m_per_s"],
        "goal": summary.get("goal"),
        "real_time_factor": summary["real_time_factor"],
    }


def measure(seeds: list[int], steps: int, wander: bool = False) -> dict:
    planner = StepPlanner.default()
    out: dict = {"random": {}, "bars": BARS}
    for seed in seeds:
        out["random"][seed] = row = _walk(WalkScenario(steps=steps, seed=seed, wander=wander))
        print(f"random walk seed {seed}: {json.dumps(row)}", flush=True)
    goal = _walk(WalkScenario(goal=list(GOAL[:2]), goal_heading_deg=GOAL[2]))
    goal["reference_steps"] = reference_steps(planner, GOAL)
    out["goal"] = goal
    print(f"walk --to {GOAL}: {json.dumps(goal)}", flush=True)
    out["straight"] = straight = _walk(WalkScenario(goal=list(STRAIGHT)))
    print(f"walk --to {STRAIGHT}: {json.dumps(straight)}", flush=True)
    return out


def verdicts(result: dict) -> dict[str, bool]:
    random, goal, straight = list(result["random"].values()), result["goal"], result["straight"]

    def every(key: str, at_most: bool) -> bool:
        bar = BARS[key]
        return all((r[key] <= bar) if at_most else (r[key] >= bar) for r in random)

    passed = {
        "random: no fall": not any(r["fell"] for r in random),
        "random: footholds within 1 cm": every("foothold_error_max_m", at_most=True),
        "random: headings within 1 deg": every("heading_error_max_deg", at_most=True),
        "random: step lengths span 10 cm": every("step_length_span_m", at_most=False),
        "random: headings span 30 deg": every("heading_span_deg", at_most=False),
        "goal: no fall": not goal["fell"],
        "goal: within 2 cm": goal["goal"]["error_m"] <= BARS["goal_error_m"],
        "goal: within 3 deg": goal["goal"]["heading_error_deg"] <= BARS["goal_heading_error_deg"],
        "goal: steps": goal["steps"] <= BARS["goal_steps_ratio"] * goal["reference_steps"],
        "straight: no fall": not straight["fell"],
        "straight: 4 cm/s": straight["walking_speed_m_per_s"] >= BARS["straight_speed_m_per_s"],
    }
    return {k: bool(v) for k, v in passed.items()}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=_seeds, default="0-4", help="random walk seeds, FIRST-LAST")
    parser.add_argument("--steps", type=int, default=20, help="steps of each random walk")
    parser.add_argument(
        "--wander", action="store_true", help="random steps both ways over the learnt range"
    )
    parser.add_argument("--json", default="reach_bars.json", help="where to write the results")
    args = parser.parse_args()
    result = measure(args.seeds, args.steps, args.wander)
    result["passed"] = verdicts(result)
    result["machine"] = machine_load().to_dict()
    result["software"] = software_versions()
    result["settings"] = vars(args)
    write_json(args.json, json.loads(json.dumps(result, default=float)))
    print(json.dumps(result["passed"], indent=2))
    print("machine:", json.dumps(result["machine"]))
    return 0 if all(result["passed"].values()) else 1


if __name__ == "__main__":
    raise SystemExit(run_tool(main))
