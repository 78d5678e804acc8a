"""Time the arm's chart geodesic, numpy and compiled, against the RBF regression on the same
task points, interleaved in one process.

Usage: python tools/arm_speed.py [--seed 0] [--queries 12] [--rounds 5] [--n-via 30]
       [--lsml] [--json out.json]

The arm is the bench's (``ArmSettings(seed=...)``: 100 training poses of the 30 x 30 demo
grid, their optimiser sensitivities, the chart and the regression fitted as
``drake-manifold bench arm --baselines`` fits them); the queries are the evaluation
protocol's first ``--queries`` interpolation and extrapolation pairs of trial 0, their end
poses the optimiser's. Each round times, per query and in alternating order, one
``ChartGeodesicPlanner.plan`` call in each mode (``numpy``: ``compiled=False``, the
iteration as it was; ``compiled``: numba) and the regression's ``plan_goals`` on the
compiled path's ``task_path`` (its 30 task points; ``rbf call``: the bare scipy
``RBFInterpolator`` call on them, scaled beforehand); with ``--lsml`` also the paper's LSML
geodesic (``GeodesicPlanner`` on the learnt manifold, minutes to learn). Before every call
an 8 MB copy evicts the caches, as the optimiser's solves do between the bench's queries.
Prints the median time per mode (ms), the median of the per-query ratios to the regression
and to the bare call, the largest path difference between the modes (rad), both modes'
interpolation and extrapolation RMSE against the optimiser (rad) and the load average
before and after (docs/DESIGN.md §13.1). Needs numba (the ``fast`` extra).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from drake_manifold import (
    ChartGeodesicPlanner,
    EvaluationSettings,
    GeodesicPlanner,
    RegressionBaseline,
    path_optimality,
)
from drake_manifold.arm import ArmSettings, generate_demos, learn
from drake_manifold.evaluation import query_goals
from drake_manifold.io import write_json
from drake_manifold.learning import SensitivityChart, demo_sensitivities
from drake_manifold.utils import check_output_file, run_tool

_EVICT = np.ones(1 << 20)  # 8 MB


def _timed(function, *args):
    """``(seconds, function(*args))``, the caches evicted before."""
    _EVICT.copy()
    start = time.perf_counter()
    out = function(*args)
    return time.perf_counter() - start, out


def _setup(seed: int, n_via: int, queries: int, lsml: bool):
    settings = ArmSettings(seed=seed, n_via=n_via)
    skill = settings.skill()
    demos = generate_demos(settings, show_progress=False)
    train = demos.subsample(settings.n_train, settings.seed)
    chart = SensitivityChart(skill.task_map, on_failure="keep", random_state=seed)
    chart.fit(train, demo_sensitivities(skill, train))
    regression = RegressionBaseline(skill.task_map, random_state=seed).fit(train)
    paper = GeodesicPlanner(learn(demos, settings)[0].model, n_via=n_via) if lsml else None
    evaluation = EvaluationSettings(
        trajectories=queries, n_via=n_via, seed=seed, extrapolation_margin=0.4
    )
    jobs = []
    for kind in ("interp", "extrap"):
        for x_a, x_b in query_goals(skill, evaluation, 0, kind):
            ends = [skill.solve(x).raise_if_failed().q for x in (x_a, x_b)]
            jobs.append((kind, ends[0], ends[1]))
    return skill, chart, regression, paper, jobs


def measure(seed: int, n_via: int, queries: int, rounds: int, lsml: bool) -> dict:
    """The timings, ratios and accuracies described in the module docstring."""
    skill, chart, regression, paper, jobs = _setup(seed, n_via, queries, lsml)
    planners = {
        "numpy": ChartGeodesicPlanner(chart, n_via=n_via, compiled=False),
        "compiled": ChartGeodesicPlanner(chart, n_via=n_via, compiled=True),
    }
    planners["compiled"].plan(jobs[0][1], jobs[0][2])  # compiles (or loads the cache)
    load_before = os.getloadavg()
    names = (*planners, "regression", "rbf call", *(["lsml"] if lsml else []))
    times = {name: [] for name in names}
    paths = {name: [None] * len(jobs) for name in planners}
    for r in range(rounds):
        for j, (_, q_a, q_b) in enumerate(jobs):
            order = list(planners) if (r + j) % 2 == 0 else list(planners)[::-1]
            for name in order:
                elapsed, result = _timed(planners[name].plan, q_a, q_b)
                times[name].append(elapsed)
                paths[name][j] = result
            goals = paths["compiled"][j].task_path
            times["regression"].append(_timed(regression.plan_goals, goals)[0])
            scaled = (goals - regression.x_mean_) / regression.x_scale_
            times["rbf call"].append(_timed(regression.interpolator_, scaled)[0])
            if paper is not None:
                times["lsml"].append(_timed(paper.plan, q_a, q_b)[0])
    load_after = os.getloadavg()
    regression_times = np.array(times["regression"])
    out = {
        "seed": seed,
        "n_via": n_via,
        "queries_per_kind": queries,
        "rounds": rounds,
        "load_average_before": list(load_before),
        "load_average_after": list(load_after),
        "median_ms": {name: 1e3 * float(np.median(t)) for name, t in times.items()},
        "median_ratio_to_regression": {
            name: float(np.median(np.array(t) / regression_times))
            for name, t in times.items()
            if name != "regression"
        },
        "median_ratio_to_rbf_call": {
            name: float(np.median(np.array(times[name]) / np.array(times["rbf call"])))
            for name in planners
        },
        "numpy_over_compiled": float(
            np.median(np.array(times["numpy"]) / np.array(times["compiled"]))
        ),
        "max_path_difference_rad": max(
            float(np.abs(a.path - b.path).max())
            for a, b in zip(paths["numpy"], paths["compiled"], strict=True)
        ),
        "rmse_rad": {},
    }
    for name, results in paths.items():
        for kind in ("interp", "extrap"):
            errors = [
                np.linalg.norm(
                    res.path - path_optimality(skill, res.path, q_init=q_a, cold=False).optimal,
                    axis=1,
                )
                for (k, q_a, _), res in zip(jobs, results, strict=True)
                if k == kind
            ]
            rmse = float(np.sqrt(np.mean(np.concatenate(errors) ** 2)))
            out["rmse_rad"][f"{name} {kind}"] = rmse
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--queries", type=int, default=12, help="queries per kind")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--n-via", type=int, default=30)
    parser.add_argument("--lsml", action="store_true", help="also time the LSML geodesic")
    parser.add_argument("--json", help="also write the figures to this JSON file")
    args = parser.parse_args(argv)
    for name, value, least in (("--queries", args.queries, 1), ("--rounds", args.rounds, 1)):
        if value < least:
            parser.error(f"{name} must be at least {least}")
    if args.n_via < 3:
        parser.error("--n-via must be at least 3")
    if args.json:
        check_output_file(args.json, "--json")  # before the timing, not after it
    out = measure(args.seed, args.n_via, args.queries, args.rounds, args.lsml)
    print(f"load average before {out['load_average_before']}, after {out['load_average_after']}")
    for name, ms in out["median_ms"].items():
        ratio = out["median_ratio_to_regression"].get(name)
        beside = "" if ratio is None else f"  ({ratio:.2f}x the regression)"
        print(f"{name:>10}: {ms:.3f} ms{beside}")
    for name, ratio in out["median_ratio_to_rbf_call"].items():
        print(f"{name:>10}: {ratio:.2f}x the bare RBFInterpolator call on the same points")
    print(f"numpy / compiled: {out['numpy_over_compiled']:.2f}")
    print(f"largest path difference numpy vs compiled: {out['max_path_difference_rad']:.2e} rad")
    for key, rmse in out["rmse_rad"].items():
        print(f"RMSE {key}: {rmse:.3e} rad")
    if args.json:
        write_json(args.json, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(run_tool(main))
