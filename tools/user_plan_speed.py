"""Time a user's learnt manifold against the warm optimiser on the same paths: the pose-to-pose
``SkillManifold.plan`` and the pose-to-goal ``plan_to_goal``, the calls a user makes (their
input and pose checks included), with their accuracy.

Usage: python tools/user_plan_speed.py --skill MODULE:CLASS --manifold FILE
       [--queries 20] [--seed 0] [--json out.json]

The queries (seeded): ``plan`` between two training poses of the manifold drawn at random,
``plan_to_goal`` from a training pose to a task goal drawn uniformly in the skill's region.
Each call is timed once after a warm-up call; the optimiser's time is the whole
``skill.solve_path`` call on the planned path's task values, warm-started along it from its
first pose (what a user would otherwise run). Prints the median times (ms), the median of the
per-query ratios optimiser / planner, each path's RMSE against those optimal poses (rad,
Euclidean per via point) and the machine's load; ``--json`` writes them with the software
versions (docs/DESIGN.md §14).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from drake_manifold import load_manifold, load_skill
from drake_manifold.io import format_machine_load, machine_load, write_json
from drake_manifold.utils import (
    check_distinct_files,
    check_output_file,
    non_negative_int,
    run_tool,
    skill_file,
)


def _timed(call, *args):
    start = time.perf_counter()
    out = call(*args)
    return time.perf_counter() - start, out


def _optimiser(skill, path: np.ndarray) -> tuple[float, float]:
    """The warm optimiser's whole ``solve_path`` time on ``path``'s task values (s) and the
    path's RMSE against its poses (rad)."""
    elapsed, poses = _timed(skill.solve_path, skill.task_map(path), path[0])
    if not all(p.success for p in poses):
        raise SystemExit(f"the optimiser failed on a planned path: {poses[0].status}")
    optimal = np.array([p.q for p in poses])
    return elapsed, float(np.sqrt(np.mean(np.sum((path - optimal) ** 2, axis=1))))


def measure(skill_spec: str, manifold_file: str, queries: int, seed: int) -> dict:
    """The timings and accuracies of the module docstring, as a JSON-ready dict."""
    skill = load_skill(skill_spec)
    manifold = load_manifold(manifold_file, skill)
    rng = np.random.default_rng(seed)
    support = manifold.support_q
    lower, upper = skill.region.lower, skill.region.upper
    pairs = [rng.choice(len(support), 2, replace=False) for _ in range(queries)]
    goals = lower + (upper - lower) * rng.uniform(size=(queries, skill.task_dim))
    manifold.plan(support[pairs[0][0]], support[pairs[0][1]])  # warm-up
    manifold.plan_to_goal(support[pairs[0][0]], goals[0])
    rows = {"plan": [], "plan_to_goal": []}
    for (a, b), goal in zip(pairs, goals, strict=True):
        elapsed, path = _timed(manifold.plan, support[a], support[b])
        rows["plan"].append((elapsed, *_optimiser(skill, path.path)))
        elapsed, (path, _) = _timed(manifold.plan_to_goal, support[a], goal)
        rows["plan_to_goal"].append((elapsed, *_optimiser(skill, path.path)))
    out = {
        "skill": skill.name,
        "manifold": str(manifold_file),
        "planner": manifold.default_planner,
        "queries": queries,
        "seed": seed,
        "calls": {},
        "machine": machine_load().to_dict(),
    }
    for call, values in rows.items():
        planner, optimiser, rmse = (np.array(v) for v in zip(*values, strict=True))
        out["calls"][call] = {
            "planner_median_ms": 1e3 * float(np.median(planner)),
            "optimiser_median_ms": 1e3 * float(np.median(optimiser)),
            "speedup_median": float(np.median(optimiser / planner)),
            "rmse_median_rad": float(np.median(rmse)),
            "rmse_max_rad": float(rmse.max()),
        }
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--skill", required=True, help="MODULE:CLASS or path/file.py:CLASS")
    parser.add_argument("--manifold", required=True, help="the skill's manifold file")
    parser.add_argument("--queries", type=int, default=20)
    parser.add_argument("--seed", type=non_negative_int, default=0)
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    if args.queries < 1:
        parser.error("--queries must be at least 1")
    if args.json:
        check_output_file(args.json, "--json")
        inputs = {"--manifold": args.manifold, "--skill": skill_file(args.skill)}
        check_distinct_files({"--json": args.json}, inputs)
    result = measure(args.skill, args.manifold, args.queries, args.seed)
    print(f"{result['skill']} ({result['planner']} planner), {args.queries} queries:")
    print(f"{'call':<14}{'planner':>10}{'optimiser':>11}{'speed-up':>10}{'RMSE':>11}")
    for call, row in result["calls"].items():
        print(
            f"{call:<14}{row['planner_median_ms']:>8.2f}ms{row['optimiser_median_ms']:>9.2f}ms"
            f"{row['speedup_median']:>9.1f}x{row['rmse_median_rad']:>11.2e}"
        )
    print(format_machine_load(result["machine"]))
    if args.json:
        print(f"wrote {write_json(args.json, result)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(run_tool(main))
