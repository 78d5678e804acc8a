"""Time the shipped step planner: a whole step, the reactive re-plans and the warm optimiser.

Usage: python tools/step_speed.py [--steps 20] [--rounds 5] [--optimiser-steps 3]
       [--against DIR] [--json out.json]

The steps are ``--steps`` random steps of the left stance (start and target footholds
``(dx, dy, psi)`` uniform in the learnt box, seed 0, the start pose the planner's
double-support pose at ``s = 0``). A round plans each step (``StepPlanner.plan_step``, the
shipped default planner, chart mode), then re-plans the rest of its swing from its middle
via point and the rest of its weight shift from its middle via point, both disturbed by
0.01 rad noise (``replan_swing`` with half the via points, as the reactive planner
re-plans mid swing, and ``replan_weight_shift``). All of it under ``one_blas_thread``, as
walks run. Prints the median times (ms) over all rounds with ``os.getloadavg()`` before and
after each round, and the warm-started optimiser's time per step (every via point of both
phases solved at its task value, warm-started along the phase, ``path_optimality``) over
the first ``--optimiser-steps`` steps, with its ratio to the planner's median step. Beside
each wall time the thread's CPU time (``time.thread_time``): on a loaded machine the nearer
to an idle machine's wall time.

``--against DIR``: the same rounds also run in a second process on the package found in
``DIR`` (e.g. a checkout of an earlier commit, ``git worktree add DIR COMMIT``), the two
processes alternating round by round on the same steps, so that both see the same load;
prints both and the ratios ``DIR / this``. On a shared machine only such ratios compare.

``--kernel-reach``: instead of timing, what the charts' Gaussians reach at the planned via
points of the steps (docs/DESIGN.md §5.7): per phase the largest exponent ``eps2 |z - c|²``
over every (via point, centre) pair, so the smallest kernel value, and the share of pairs
whose kernel is above ``CUTOFF`` (what a cut-off there would keep); and the rounding of the
chart's own product, its poses and tangents at the first step's via points against the
same sums in long double (the floor below which no evaluation order is "the same").
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from drake_manifold import OutsideSupportWarning
from drake_manifold.io import write_json

KEYS = ("step", "swing_replan", "weight_shift_replan")
#: A kernel value (relative to its largest, 1) below which a centre adds nothing a double
#: resolves: the cut-off ``--kernel-reach`` judges.
CUTOFF = 1e-17


def make_jobs(planner, n: int, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    """``n`` steps ``(q_start, target)`` of the left stance in the learnt box of footholds
    ``(dx, dy, psi)``."""
    rng = np.random.default_rng(seed)
    box = planner.footholds_range("left")
    jobs = []
    for _ in range(n):
        start, target = rng.uniform(box.lower, box.upper, (2, len(box.lower)))
        jobs.append((planner.initial_pose("left", start, 0.0), target))
    return jobs


def one_round(planner, jobs) -> dict[str, list[float]]:
    """Wall times (s) of each job's step and re-plans, and the load before and after."""
    from drake_manifold.humanoid.planning import (
        replan_swing,
        replan_via_points,
        replan_weight_shift,
    )
    from drake_manifold.utils import one_blas_thread

    noise = 0.01 * np.random.default_rng(1).standard_normal((2, 19))
    n_via = replan_via_points(planner.n_via, 0.5)
    times: dict[str, list[float]] = {key: [] for key in (*KEYS, *(f"{k}_cpu" for k in KEYS))}

    def timed(key, function, *args):
        wall, cpu = time.perf_counter(), time.thread_time()
        out = function(*args)
        times[f"{key}_cpu"].append(time.thread_time() - cpu)
        times[key].append(time.perf_counter() - wall)
        return out

    load = [os.getloadavg()[0]]
    with one_blas_thread():
        for q_start, target in jobs:
            plan = timed("step", planner.plan_step, q_start, "left", target)
            mid = len(plan.swing.path) // 2
            q_swing = plan.swing.path[mid] + noise[0]
            timed("swing_replan", replan_swing, planner, q_swing, "left", target, n_via)
            q_shift = plan.weight_shift.path[mid] + noise[1]
            lift_off = plan.swing.path[0]
            timed("weight_shift_replan", replan_weight_shift, planner, q_shift, "left", lift_off)
    load.append(os.getloadavg()[0])
    return {**times, "load": load}


def _features(z, centres, eps2, dtype=float) -> np.ndarray:
    """The charts' first-order features ``(m, 5 n + 5)`` at ``z`` ``(m, 4)`` (``φ``,
    ``r_k φ``, then ``1, z``; ``r = z - centre``) in ``dtype``."""
    z, centres = np.asarray(z, dtype=dtype), np.asarray(centres, dtype=dtype)
    r = z[:, None, :] - centres[None, :, :]  # (m, n, 4)
    phi = np.exp(-dtype(eps2) * np.einsum("mnk,mnk->mn", r, r))
    blocks = [phi] + [r[:, :, k] * phi for k in range(z.shape[1])]
    return np.concatenate([*blocks, np.ones((len(z), 1), dtype=dtype), z], axis=1)


def kernel_reach(planner, jobs) -> dict:
    """Per phase: the largest exponent ``eps2 |z - c|²`` over the jobs' planned via points
    and the chart's centres, ``exp`` of it, the share of pairs above :data:`CUTOFF`, and
    the largest difference (rad, and rad per chart unit) of the chart's poses and tangents
    at the first job's via points from the same sums in long double."""
    out = {}
    for kind in ("weight_shift", "swing"):
        chart = planner.charts[kind]
        interpolant = chart.tangent_chart_
        centres, eps2 = interpolant.centres, float(interpolant.eps2)
        largest, kept, pairs = 0.0, 0, 0
        for k, (q_start, target) in enumerate(jobs):
            phase = getattr(planner.plan_step(q_start, "left", target), kind)
            z = chart.chart_coordinates(phase.task)
            exponent = eps2 * ((z[:, None, :] - centres[None, :, :]) ** 2).sum(axis=2)
            largest = max(largest, float(exponent.max()))
            kept += int(np.count_nonzero(np.exp(-exponent) > CUTOFF))
            pairs += exponent.size
            if k == 0:
                weights = interpolant.value_weights
                double = _features(z, centres, eps2) @ weights
                exact = _features(z, centres, eps2, np.longdouble) @ weights.astype(np.longdouble)
                rounding = float(np.abs(double - exact).max())
        out[kind] = {
            "centres": len(centres),
            "largest_exponent": largest,
            "smallest_kernel": float(np.exp(-largest)),
            "share_above_cutoff": kept / pairs,
            "product_rounding": rounding,
        }
    return out


def optimiser_times(planner, jobs) -> list[float]:
    """The warm-started optimiser's time (s) for every via point of each job's step."""
    from drake_manifold.evaluation import path_optimality
    from drake_manifold.humanoid.skills import SwingSkill, WeightShiftSkill

    skills = {"swing": SwingSkill("left"), "weight_shift": WeightShiftSkill("left")}
    out = []
    for q_start, target in jobs:
        plan = planner.plan_step(q_start, "left", target)
        out.append(
            sum(path_optimality(skills[p.name], p.path).optimiser_time_s for p in plan.phases)
        )
    return out


def _planner():
    from drake_manifold.humanoid import StepPlanner

    return StepPlanner.default()


def serve(steps: int) -> int:
    """Run one round per line read from stdin, printing each round's times as a JSON line."""
    planner = _planner()
    jobs = make_jobs(planner, steps)
    one_round(planner, jobs)  # warm-up
    print("ready", flush=True)
    for _ in sys.stdin:
        print(json.dumps(one_round(planner, jobs)), flush=True)
    return 0


def _other_process(directory: str, steps: int) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(Path(directory).resolve())}
    process = subprocess.Popen(
        [sys.executable, __file__, "--serve", "--steps", str(steps)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        env=env,
    )
    if process.stdout.readline().strip() != "ready":
        raise SystemExit(f"the process on {directory} did not start")
    return process


def _medians(rounds: list[dict]) -> dict[str, float]:
    """Median wall and thread CPU times (ms) over all rounds: on a loaded machine the CPU
    time (what the process itself computed) is the nearer to an idle machine's wall time."""
    return {
        f"{key}{kind}_median_ms": float(np.median([t for r in rounds for t in r[key + kind]])) * 1e3
        for key in KEYS
        for kind in ("", "_cpu")
    }


def timings(steps: int, rounds: int, optimiser_steps: int, against: str | None) -> dict:
    """Medians (ms) of this package's rounds (and ``against``'s), loads and the optimiser."""
    planner = _planner()
    jobs = make_jobs(planner, steps)
    other = _other_process(against, steps) if against else None
    mine, theirs = [], []
    try:
        one_round(planner, jobs)  # warm-up
        for r in range(rounds):
            order = ("this", "other") if r % 2 == 0 else ("other", "this")
            for who in order:
                if who == "this":
                    mine.append(one_round(planner, jobs))
                elif other is not None:
                    other.stdin.write("round\n")
                    other.stdin.flush()
                    theirs.append(json.loads(other.stdout.readline()))
    finally:
        if other is not None:
            other.stdin.close()
            other.wait(timeout=60)
    result = {"steps": steps, "rounds": rounds, "this": _medians(mine)}
    result["load_per_round"] = [r["load"] for r in mine]
    if against:
        result["against"] = {"dir": against, **_medians(theirs)}
        result["ratio_against_over_this"] = {
            key: result["against"][f"{key}_median_ms"] / result["this"][f"{key}_median_ms"]
            for key in (*KEYS, *(f"{k}_cpu" for k in KEYS))
        }
    if optimiser_steps > 0:
        optimiser = optimiser_times(planner, jobs[:optimiser_steps])
        median = float(np.median(optimiser)) * 1e3
        result["warm_optimiser_step_median_ms"] = median
        result["warm_optimiser_over_step"] = median / result["this"]["step_median_ms"]
    result["load_after"] = os.getloadavg()
    return result


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=20, help="random steps per round")
    parser.add_argument("--rounds", type=int, default=5, help="rounds over all steps")
    parser.add_argument(
        "--optimiser-steps", type=int, default=3, help="steps solved by the optimiser"
    )
    parser.add_argument("--against", default=None, help="a package tree to compare with")
    parser.add_argument("--json", default=None, help="also write the results here")
    parser.add_argument(
        "--kernel-reach", action="store_true", help="what the charts' kernels reach, no timing"
    )
    parser.add_argument("--serve", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    for name in ("steps", "rounds"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} must be >= 1")
    if args.optimiser_steps < 0:
        parser.error("--optimiser-steps must be >= 0")
    warnings.simplefilter("ignore", OutsideSupportWarning)
    if args.serve:
        return serve(args.steps)
    if args.kernel_reach:
        planner = _planner()
        result = {
            "steps": args.steps,
            "kernel_reach": kernel_reach(planner, make_jobs(planner, args.steps)),
        }
    else:
        result = timings(args.steps, args.rounds, args.optimiser_steps, args.against)
    print(json.dumps(result, indent=2))
    if args.json:
        write_json(args.json, {"settings": vars(args), **result})
    return 0


if __name__ == "__main__":
    sys.exit(main())  # its worker processes may import another copy of the package
