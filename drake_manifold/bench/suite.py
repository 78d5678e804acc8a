"""Planner-versus-optimiser benchmarks: medians, ratios and RMSE against their bars.

``drake-manifold bench`` and ``pytest -m benchmark`` run :func:`run_benchmarks` with the
full settings; the default test suite runs the ``quick`` variant with loose bounds, so CI
catches regressions without the full cost. Every row times the planner and the optimiser
side by side in one process, on the same queries and fixed seeds.
"""

from __future__ import annotations

import platform
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

from drake_manifold.evaluation.bars import (
    ARM_BARS,
    ARM_QUICK_BARS,
    HUMANOID_BARS,
    HUMANOID_QUICK_BARS,
)
from drake_manifold.io.provenance import format_machine_load, machine_load
from drake_manifold.utils.progress import progress as progress_bar


@dataclass
class BenchRow:
    """One benchmark line: a skill's planner and optimiser medians and accuracy."""

    name: str
    planner_median_s: float
    optimiser_median_s: float
    ratio: float
    rmse: float
    rmse_unit: str
    checks: dict[str, dict] = field(default_factory=dict)
    #: Extra measurements printed under the row (e.g. walks per minute).
    notes: str = ""

    @property
    def passed(self) -> bool:
        return all(c["passed"] for c in self.checks.values())


def _check(value: float, bound: float, at_least: bool) -> dict:
    passed = value >= bound if at_least else value <= bound
    return {"value": value, "bound": bound, "kind": ">=" if at_least else "<=", "passed": passed}


def bench_arm(quick: bool = False, seed: int = 0, progress: bool = False) -> list[BenchRow]:
    """The arm's §3.1 protocol (quick: 1 trial of 10 queries per kind, a coarser grid);
    ``progress`` shows the demo and evaluation bars."""
    from drake_manifold.arm.experiment import ArmSettings, evaluate, generate_demos, learn

    settings = ArmSettings(seed=seed)
    if quick:
        settings.grid_points, settings.trials, settings.trajectories = 20, 1, 10
        settings.n_rbf_grid, settings.reg_grid, settings.rbf_scale_grid = (20,), (1e-3,), (8.0,)
    manifold, _ = learn(generate_demos(settings, show_progress=progress), settings)
    report, _ = evaluate(manifold, settings, show_progress=progress)
    bars = ARM_QUICK_BARS if quick else ARM_BARS
    checks = {
        "interp_rmse_mean": _check(report["interp_rmse_mean"], bars["interp_rmse_mean"], False),
        "extrap_rmse_mean": _check(report["extrap_rmse_mean"], bars["extrap_rmse_mean"], False),
        "speedup_median": _check(report["speedup_median"], bars["speedup_median"], True),
    }
    return [
        BenchRow(
            "arm geodesic (pose→pose)",
            report["planner_time_median_s"],
            report["optimiser_time_median_s"],
            report["speedup_median"],
            report["interp_rmse_mean"],
            "rad",
            checks,
        ),
        BenchRow(
            "arm pose→task goal",
            report["task_goal_planner_time_median_s"],
            report["optimiser_time_median_s"],
            report["task_goal_speedup_median"],
            report["task_goal_interp_rmse_mean"],
            "rad",
        ),
    ]


def bench_humanoid(quick: bool = False, seed: int = 1, progress: bool = False) -> list[BenchRow]:
    """Random steps planned on the shipped manifolds vs the optimiser (quick: 4 steps);
    ``progress`` shows the evaluation bars."""
    from drake_manifold.humanoid.experiment.protocol import HumanoidSettings, run

    trials = 4 if quick else 50
    report = run(
        HumanoidSettings(trials=trials, eval_seed=seed), trials=trials, show_progress=progress
    )
    bars = HUMANOID_QUICK_BARS if quick else HUMANOID_BARS
    step_checks = {
        "foothold_error_m_max": _check(
            report["foothold_error_m_max"], bars["foothold_error_m_max"], False
        ),
        "com_margin_m_min": _check(report["com_margin_m_min"], bars["com_margin_m_min"], True),
        "speedup_median": _check(report["speedup_median"], bars["speedup_median"], True),
    }
    rows = []
    for phase in ("swing", "weight_shift"):
        planner = report[f"{phase}_planner_time_median_s"]
        optimiser = report[f"{phase}_optimiser_time_median_s"]
        key = f"{phase}_rmse_deg_mean"
        rows.append(
            BenchRow(
                f"KHR-1HV {phase.replace('_', ' ')} phase",
                planner,
                optimiser,
                optimiser / planner,
                report[key],
                "deg",
                {key: _check(report[key], bars[key], False)},
            )
        )
    geodesic = run(
        HumanoidSettings(trials=trials, eval_seed=seed, swing_mode="geodesic"),
        trials=trials,
        show_progress=progress,
    )
    rows.append(
        BenchRow(
            "KHR-1HV swing phase, geodesic mode",
            geodesic["swing_planner_time_median_s"],
            geodesic["swing_optimiser_time_median_s"],
            geodesic["swing_optimiser_time_median_s"] / geodesic["swing_planner_time_median_s"],
            geodesic["swing_rmse_deg_mean"],
            "deg",
            {
                "swing_rmse_deg_mean": _check(
                    geodesic["swing_rmse_deg_mean"], bars["swing_rmse_deg_mean"], False
                )
            },
        )
    )
    rows.append(
        BenchRow(
            "KHR-1HV whole step",
            report["planner_step_time_median_s"],
            report["optimiser_step_time_median_s"],
            report["speedup_median"],
            max(report["swing_rmse_deg_mean"], report["weight_shift_rmse_deg_mean"]),
            "deg",
            step_checks,
        )
    )
    return rows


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
        settings.n_restarts = 10
    summary = compare_variants(settings, show_progress=progress)
    bounds = CREASE_QUICK_BARS if quick else CREASE_BARS
    rows = []
    for variant, label in (("joint_limit", "joint limit"), ("keep_out", "keep-out wall")):
        numbers = summary["variants"][variant]
        checks = {}
        for name, bar in summary["bars"][variant].items():
            value = bar["value"]
            checks[name] = _check(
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


def bench_walks(quick: bool = False, seed: int = 0, progress: bool = False) -> list[BenchRow]:
    """Random walks under the default and the legacy simulation settings, interleaved in
    one run (quick: 1 walk of 3 steps; full: seeds ``seed..seed+2``, 6 steps; ``progress``
    is accepted like the other benchmarks' and shows nothing more: each walk is short).

    One row: the "planner" column is the default settings' simulation CPU time per walk,
    the "optimiser" column the legacy settings', the ratio their speedup, the "RMSE" the
    largest distance between a landed sole under the two settings (m). The checks carry
    walks per minute and the real-time factor of both (bound: the legacy value)."""
    from drake_manifold.humanoid.sim.campaign import compare_simulations

    seeds = [seed] if quick else [seed, seed + 1, seed + 2]
    result = compare_simulations(seeds, steps=3 if quick else 6, show_progress=False)
    new, old = result["presets"]["default"], result["presets"]["legacy"]
    bars = WALK_QUICK_BARS if quick else WALK_BARS
    checks = {
        "speedup": _check(new["speedup"], bars["speedup"], True),
        "foothold_error_max_m": _check(
            new["foothold_error_max_m"], bars["foothold_error_max_m"], False
        ),
        "falls": _check(float(new["falls"]), float(bars["falls"]), False),
        "walks_per_minute": _check(new["walks_per_minute"], old["walks_per_minute"], True),
        "real_time_factor": _check(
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
        )
    ]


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
) -> dict:
    """Run the named benchmarks (default: all); return a JSON-ready result with settings.

    ``seed``: the query seed of every benchmark (default: each one's own fixed seed);
    ``progress``: progress bars on stderr."""
    rows: list[BenchRow] = []
    wall_start, cpu_start = time.perf_counter(), time.process_time()
    for name in progress_bar(names or list(BENCHMARKS), desc="bench", enabled=progress):
        kwargs = {} if seed is None else {"seed": seed}
        rows.extend(BENCHMARKS[name](quick=quick, progress=progress, **kwargs))
    return {
        "rows": [asdict(r) | {"passed": r.passed} for r in rows],
        "passed": all(r.passed for r in rows),
        "quick": quick,
        "seed": seed,
        "machine": {
            "python": platform.python_version(),
            "processor": platform.processor() or platform.machine(),
            "cpus": _cpu_count(),
            "load": machine_load(
                run=(time.perf_counter() - wall_start, time.process_time() - cpu_start)
            ).to_dict(),
        },
    }


def format_table(result: dict) -> str:
    """The benchmark rows as a fixed-width text table."""
    header = (
        f"{'benchmark':34s} {'planner':>10s} {'optimiser':>10s} {'ratio':>8s} {'RMSE':>12s}  bars"
    )
    lines = [header, "-" * len(header)]
    for row in result["rows"]:
        failed = [k for k, c in row["checks"].items() if not c["passed"]]
        verdict = "-" if not row["checks"] else ("ok" if not failed else "FAIL " + ",".join(failed))
        lines.append(
            f"{row['name']:34s} {row['planner_median_s'] * 1e3:8.2f}ms "
            f"{row['optimiser_median_s'] * 1e3:8.2f}ms {row['ratio']:7.1f}x "
            f"{row['rmse']:9.2e} {row['rmse_unit']:3s} {verdict}"
        )
        if row.get("notes"):
            lines.append(f"    {row['notes']}")
    if "load" in result.get("machine", {}):
        lines.append(format_machine_load(result["machine"]["load"]))
    return "\n".join(lines)


def _cpu_count() -> int:
    import os

    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
