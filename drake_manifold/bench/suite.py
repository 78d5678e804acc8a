"""Planner-versus-optimiser benchmarks: medians, ratios and RMSE against their bars.

``drake-manifold bench`` and ``pytest -m benchmark`` run :func:`run_benchmarks` with the
full settings; the default test suite runs the ``quick`` variant with loose bounds, so CI
catches regressions without the full cost. Every row times the planner and its references
side by side in one process, on the same queries and fixed seeds: the arm and humanoid
planners against the regression and the warm optimiser (:mod:`~drake_manifold.bench.planners`),
the creased arms against the optimiser, the walk simulation against its legacy settings and
a short campaign's throughput (walks per hour with N workers).
"""

from __future__ import annotations

import math
import platform
import time
from collections.abc import Callable
from dataclasses import asdict

from drake_manifold.bench.planners import bench_arm, bench_humanoid
from drake_manifold.bench.rows import BenchRow, check
from drake_manifold.io.provenance import machine_load
from drake_manifold.utils.progress import progress as progress_bar

#: Loose bounds of the quick creased-arm run (the full run uses the crease bars,
#: ``drake_manifold.arm.creased.CREASE_BARS``).
CREASE_QUICK_BARS = {
    "interp_rmse_ratio": 10.0,
    "extrap_rmse_ratio": 10.0,
    "not_converged": 1,
    "crossing_time_ratio": 5.0,
    "violation_max": 1e-6,
    "speedup_median": 1.5,
}


def bench_creases(quick: bool = False, seed: int = 0, progress: bool = False) -> list[BenchRow]:
    """The arm's protocol on the joint-limit and keep-out arms (one chart per active set)
    against the plain arm, same queries, one run (quick: 1 trial of 8 queries per kind;
    ``progress`` shows the demo and evaluation bars)."""
    from drake_manifold.arm.creased import CREASE_BARS, compare_variants
    from drake_manifold.arm.experiment import ArmSettings

    settings = ArmSettings(seed=seed)
    if quick:
        settings.grid_points, settings.trials, settings.trajectories = 16, 1, 8
        settings.n_rbf_grid, settings.reg_grid, settings.rbf_scale_grid = (20,), (1e-3,), (8.0,)
        settings.n_restarts = 4  # the quick bars keep wide margins (RMSE ratios 0.2-2.9 of 10)
    summary = compare_variants(settings, show_progress=progress)
    bounds = CREASE_QUICK_BARS if quick else CREASE_BARS
    rows = []
    for variant, label in (("joint_limit", "joint limit"), ("keep_out", "keep-out wall")):
        numbers = summary["variants"][variant]
        checks = {}
        for name, bar in summary["bars"][variant].items():
            value = bar["value"]
            checks[name] = check(
                float("inf") if value is None else value, bounds[name], bar["at_least"]
            )
        rows.append(
            BenchRow(
                f"arm + {label} (creased)",
                numbers["planner_time_median_s"],
                numbers["optimiser_time_median_s"],
                numbers["speedup_median"],
                numbers["interp_rmse_mean"],
                "rad",
                checks,
            )
        )
    return rows


#: The walk-simulation bars: the default simulation at least 3x faster than the
#: legacy one (2x in the quick run), the walks standing, footholds within 1 cm.
WALK_BARS = {"speedup": 3.0, "foothold_error_max_m": 0.01, "falls": 0}
WALK_QUICK_BARS = {**WALK_BARS, "speedup": 2.0}


def bench_walks(
    quick: bool = False, seed: int = 0, progress: bool = False, workers: int | None = None
) -> list[BenchRow]:
    """Random walks under the default and the legacy simulation settings, interleaved in
    one run (quick: 1 walk of 3 steps; full: seeds ``seed..seed+2``, 6 steps; ``progress``
    is accepted like the other benchmarks' and shows nothing more: each walk is short),
    then a short campaign's throughput (:func:`bench_campaign`).

    The first row: the "planner" column is the default settings' simulation CPU time per
    walk, the "optimiser" column the legacy settings', the ratio their speedup, the "RMSE"
    the largest distance between a landed sole under the two settings (m). The checks carry
    walks per minute and the real-time factor of both (bound: the legacy value)."""
    from drake_manifold.humanoid.sim.campaign import compare_simulations

    seeds = [seed] if quick else [seed, seed + 1, seed + 2]
    result = compare_simulations(seeds, steps=3 if quick else 6, show_progress=False)
    new, old = result["presets"]["default"], result["presets"]["legacy"]
    bars = WALK_QUICK_BARS if quick else WALK_BARS
    checks = {
        "speedup": check(new["speedup"], bars["speedup"], True),
        "foothold_error_max_m": check(
            new["foothold_error_max_m"], bars["foothold_error_max_m"], False
        ),
        "falls": check(float(new["falls"]), float(bars["falls"]), False),
        "walks_per_minute": check(new["walks_per_minute"], old["walks_per_minute"], True),
        "real_time_factor": check(
            new["real_time_factor_median"], old["real_time_factor_median"], True
        ),
    }
    return [
        BenchRow(
            "walk simulation, default vs legacy",
            new["sim_cpu_time_s"] / len(seeds),
            old["sim_cpu_time_s"] / len(seeds),
            new["speedup"],
            new["landed_difference_max_m"]
            if new["landed_difference_max_m"] is not None
            else float("nan"),
            "m",
            checks,
            notes=(
                f"walks/min {new['walks_per_minute']:.1f} (legacy {old['walks_per_minute']:.1f}), "
                f"real-time factor {new['real_time_factor_median']:.2f} (legacy "
                f"{old['real_time_factor_median']:.2f}), {result['steps']}-step walks, "
                f"seeds {seeds}"
            ),
        ),
        bench_campaign(quick, seed, workers),
    ]


#: The short campaign of :func:`bench_campaign`: (walks per worker, steps per walk).
CAMPAIGN_QUICK = (2, 2)
CAMPAIGN_FULL = (2, 6)


def bench_campaign(quick: bool = False, seed: int = 0, workers: int | None = None) -> BenchRow:
    """A short walk campaign's throughput on this machine: walks per hour with ``workers``
    joblib processes (default: 1 quick, else every CPU), :data:`CAMPAIGN_QUICK` or
    :data:`CAMPAIGN_FULL` (walks per worker, steps per walk), seeds from ``seed``, in a
    temporary folder (no figure). The row: the "planner" column is the campaign's wall time
    per walk (worker start-up included), the "RMSE" the largest foothold error (m); no
    optimiser. Bars: no fall, footholds within the walk bar."""
    import tempfile

    from drake_manifold.humanoid.sim.campaign import CampaignSettings, run_campaign

    if workers is None:
        workers = 1 if quick else _cpu_count()
    per_worker, steps = CAMPAIGN_QUICK if quick else CAMPAIGN_FULL
    seeds = list(range(seed, seed + per_worker * workers))
    with tempfile.TemporaryDirectory(prefix="drake_manifold_bench_") as out:
        report = run_campaign(
            seeds, out, CampaignSettings(steps=steps), workers, show_progress=False, figure=False
        )
    wall = report["run"]["wall_time_s"]
    errors = [w["foothold_error_max_m"] for w in report["per_walk"]]
    # A walk with no completed step has no foothold error: the falls bar fails it.
    foothold = max((e for e in errors if e is not None and math.isfinite(e)), default=0.0)
    per_hour = 3600.0 * len(seeds) / wall
    checks = {
        "falls": check(float(report["falls"]), float(WALK_BARS["falls"]), False),
        "foothold_error_max_m": check(foothold, WALK_BARS["foothold_error_max_m"], False),
    }
    return BenchRow(
        f"walk campaign, {workers} worker{'s' if workers > 1 else ''}",
        wall / len(seeds),
        float("nan"),
        float("nan"),
        foothold,
        "m",
        checks,
        notes=f"{per_hour:.0f} walks/hour on this machine ({len(seeds)} walks of {steps} steps, "
        f"seeds {seeds[0]}..{seeds[-1]}, {workers} worker{'s' if workers > 1 else ''})",
    )


BENCHMARKS: dict[str, Callable[..., list[BenchRow]]] = {
    "arm": bench_arm,
    "humanoid": bench_humanoid,
    "creases": bench_creases,
    "walks": bench_walks,
}


def run_benchmarks(
    names: list[str] | None = None,
    quick: bool = False,
    seed: int | None = None,
    progress: bool = False,
    workers: int | None = None,
) -> dict:
    """Run the named benchmarks (default: all); return a JSON-ready result with settings.

    ``seed``: the query seed of every benchmark (default: each one's own fixed seed);
    ``progress``: progress bars on stderr; ``workers``: the campaign's processes in
    ``walks`` (:func:`bench_campaign`)."""
    rows: list[BenchRow] = []
    wall_start, cpu_start = time.perf_counter(), time.process_time()
    for name in progress_bar(names or list(BENCHMARKS), desc="bench", enabled=progress):
        kwargs = {} if seed is None else {"seed": seed}
        if name == "walks" and workers is not None:
            kwargs["workers"] = workers
        rows.extend(BENCHMARKS[name](quick=quick, progress=progress, **kwargs))
    return {
        "rows": [asdict(r) | {"passed": r.passed} for r in rows],
        "passed": all(r.passed for r in rows),
        "quick": quick,
        "seed": seed,
        "workers": workers,
        "machine": {
            "python": platform.python_version(),
            "processor": platform.processor() or platform.machine(),
            "cpus": _cpu_count(),
            "load": machine_load(
                run=(time.perf_counter() - wall_start, time.process_time() - cpu_start)
            ).to_dict(),
        },
    }


def _cpu_count() -> int:
    import os

    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
