"""Time the shipped step planner's phases and steps on the bench's queries, the chart's
tangent interpolant against its analytic Jacobian, interleaved in one process.

Usage: python tools/step_timing.py [--rounds 3] [--seeds 0 1 2] [--json out.json]

The queries are ``drake-manifold bench --baselines``'s (10 interpolation and 10
extrapolation steps per seed, :func:`~drake_manifold.humanoid.experiment.step_goals`). Before
every step an 8 MB copy evicts the caches, as the optimiser's solves do between the bench's
steps. Each round plans every step twice, once per mode, in alternating order:
``tangents`` (the shipped planner: poses and tangents from one product,
``PhaseChart.chart_poses_and_tangents``) and ``analytic`` (the same planner with the
chart's analytic Jacobian in their place). Prints the median phase and step times (ms) per
query kind, the ratios analytic / tangents and, per kind, the largest difference of the
planned paths (rad) (docs/DESIGN.md §13.3). All 60 steps are timed, also the 3-4 per seed
that the bench leaves out for want of an optimiser's ground truth.
"""

from __future__ import annotations

import argparse
import json
import warnings

import numpy as np

from drake_manifold import OutsideSupportWarning
from drake_manifold.io import write_json
from drake_manifold.utils import positive_int, run_tool

MODES = ("tangents", "analytic")


def _analytic(chart):
    """``chart.chart_poses_and_tangents`` answered by the analytic Jacobian instead."""
    return lambda z: chart.chart_poses(z, jacobian=True)


def plan_in_mode(planner, mode: str, job):
    """One step of ``job`` ``(stance, q_start, target)`` with the charts in ``mode``."""
    for chart in planner.charts.values():
        if mode == "analytic":
            chart.chart_poses_and_tangents = _analytic(chart)
        else:
            chart.__dict__.pop("chart_poses_and_tangents", None)
    stance, q_start, target = job
    return planner.plan_step(q_start, stance, target)


def _jobs(planner, seeds: list[int]) -> list[tuple[str, tuple]]:
    """The bench's steps as ``(kind, (stance, q_start, target))``."""
    from drake_manifold.humanoid.experiment import step_goals

    jobs = []
    for kind in ("interp", "extrap"):
        for seed in seeds:
            for stance, start, target in step_goals(planner, kind, 10, seed):
                jobs.append((kind, (stance, planner.initial_pose(stance, start, 0.0), target)))
    return jobs


def _rounds(planner, jobs: list, rounds: int) -> tuple[dict, dict]:
    """Phase and step times (s) per mode and ``phase/kind``, and per kind the largest path
    difference between the modes (rad)."""
    source, scratch = np.ones(1_000_000), np.empty(1_000_000)
    times: dict = {mode: {} for mode in MODES}
    difference = {"interp": 0.0, "extrap": 0.0}
    for r in range(rounds):
        for kind, job in jobs:
            paths = {}
            for mode in MODES if r % 2 == 0 else MODES[::-1]:
                np.copyto(scratch, source)
                plan = plan_in_mode(planner, mode, job)
                paths[mode] = plan.path
                for phase in plan.phases:
                    key = f"{phase.name}/{kind}"
                    times[mode].setdefault(key, []).append(phase.planner_time_s)
                times[mode].setdefault(f"step/{kind}", []).append(plan.planner_time_s)
            step_difference = np.abs(paths["tangents"] - paths["analytic"]).max()
            difference[kind] = max(difference[kind], float(step_difference))
    return times, difference


def timings(rounds: int, seeds: list[int]) -> dict:
    """Median times (ms) per mode, their ratios and the largest path difference."""
    from drake_manifold.humanoid import StepPlanner

    planner = StepPlanner.default()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", OutsideSupportWarning)
            jobs = _jobs(planner, seeds)
            times, difference = _rounds(planner, jobs, rounds)
    finally:  # the shipped charts are shared by the whole process
        for chart in planner.charts.values():
            chart.__dict__.pop("chart_poses_and_tangents", None)
    medians = {
        mode: {key: float(np.median(v)) * 1e3 for key, v in sorted(rows.items())}
        for mode, rows in times.items()
    }
    tangents, analytic = medians["tangents"], medians["analytic"]
    return {
        "median_ms": medians,
        "ratio_analytic_over_tangents": {key: analytic[key] / tangents[key] for key in tangents},
        "steps": len(jobs),
        "largest_path_difference_rad": difference,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=positive_int, default=3, help="rounds over all steps")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="query seeds")
    parser.add_argument("--json", default=None, help="also write the results here")
    args = parser.parse_args()
    result = timings(args.rounds, args.seeds)
    print(json.dumps(result, indent=2))
    if args.json:
        write_json(args.json, {"settings": vars(args), **result})
    return 0


if __name__ == "__main__":
    raise SystemExit(run_tool(main))
