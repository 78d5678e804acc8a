"""The push-recovery benchmark: the largest torso impulse a walk survives, per step phase and
push direction, for the reactive planner and the per-step planner, same seeds and pushes.

For each seed (the random footsteps' seed), phase (weight shift, early, mid and late swing
of step ``push_step``) and direction (+x, -x, +y, -y, world), the push force ``F`` of
duration :data:`PUSH_DURATION_S` is bisected on ``[0, max_force]``: a walk survives when it
does not fall and the planner refuses no step. The survived impulse is ``F * duration`` at
the bracket's low end (0 when even the first probe falls). Both planners see the same
walks and the same pushes. :func:`push_benchmark` returns the table with medians over seeds,
the ratios reactive / per-step and their median over cells; :func:`format_push_table`
prints it. :func:`push_versus_capture` (printed by :func:`format_capture_table`) sets the
reactive walk's survived impulse beside the capture analysis' limit per cell (the largest
impulse one step inside the learnt region captures,
:func:`~drake_manifold.humanoid.experiment.capturability.push_capture_limits`). See
docs/DESIGN.md §6.7.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from drake_manifold.errors import InputError
from drake_manifold.humanoid.systems.disturbances import Push
from drake_manifold.io.files import write_json
from drake_manifold.io.provenance import software_versions
from drake_manifold.utils.progress import progress as progress_bar

__all__ = [
    "DIRECTIONS",
    "PHASES",
    "PUSH_BARS",
    "QUICK_SETTINGS",
    "format_capture_table",
    "format_push_table",
    "push_benchmark",
    "push_versus_capture",
    "push_survives",
    "push_time",
    "replan_timing",
    "walk_timing",
]

#: Push duration (s).
PUSH_DURATION_S = 0.1
#: Phases: (name, phase of the step, fraction of that phase at the push's start).
PHASES = (
    ("weight_shift", "weight_shift", 0.5),
    ("early_swing", "swing", 0.15),
    ("mid_swing", "swing", 0.45),
    ("late_swing", "swing", 0.75),
)
#: Push directions (world, unit vectors).
DIRECTIONS = {"+x": (1.0, 0.0), "-x": (-1.0, 0.0), "+y": (0.0, 1.0), "-y": (0.0, -1.0)}
#: The push bars: the reactive planner survives at least 1.5x the per-step planner's impulse
#: in every phase and direction, and 2x in the median cell.
PUSH_BARS = {"ratio_min": 1.5, "ratio_median": 2.0}
#: The quick version (tests, ``bench walk-push --quick``): one seed, a sagittal push in
#: mid swing, a coarse bracket.
QUICK_SETTINGS = {
    "seeds": (0,),
    "phases": ("mid_swing",),
    "directions": ("+x",),
    "max_force": 24.0,
    "iterations": 3,
}
#: The planners compared: summary name -> ``reactive`` option.
PLANNERS = {"reactive": True, "per_step": False}


def walk_timing(**walk_kwargs: Any) -> dict[str, float]:
    """The walk's schedule (s) for :func:`push_time`: ``settle``, ``period`` (one step),
    ``weight_shift`` and ``swing``, from the
    :class:`~drake_manifold.humanoid.sim.scenario.WalkScenario` fields ``phase_durations``,
    ``settle_duration`` and ``dwell_duration`` (defaults where absent)."""
    from drake_manifold.humanoid.systems.diagram import (
        DEFAULT_DWELL,
        DEFAULT_PHASE_DURATIONS,
        DEFAULT_SETTLE,
    )

    ws, sw = walk_kwargs.get("phase_durations", DEFAULT_PHASE_DURATIONS)
    return {
        "settle": walk_kwargs.get("settle_duration", DEFAULT_SETTLE),
        "period": ws + sw + walk_kwargs.get("dwell_duration", DEFAULT_DWELL),
        "weight_shift": ws,
        "swing": sw,
    }


def push_time(phase: str, push_step: int, walk_timing: dict[str, float]) -> float:
    """Start time (s) of a push in ``phase`` (a :data:`PHASES` name) of step ``push_step``."""
    table = {name: (part, frac) for name, part, frac in PHASES}
    if phase not in table:
        raise InputError(f"unknown phase {phase!r}; choose from {sorted(table)}")
    part, frac = table[phase]
    t_k = walk_timing["settle"] + push_step * walk_timing["period"]
    if part == "weight_shift":
        return t_k + frac * walk_timing["weight_shift"]
    return t_k + walk_timing["weight_shift"] + frac * walk_timing["swing"]


def push_survives(
    push: Push, reactive: bool, seed: int, steps: int, planner, **walk_kwargs: Any
) -> tuple[bool, dict[str, Any]]:
    """Simulate a random walk (``seed``, ``steps``) with one ``push``; ``(survived,
    summary)``: survived = no fall and no refused step. ``walk_kwargs`` are more
    :class:`~drake_manifold.humanoid.sim.scenario.WalkScenario` fields."""
    from drake_manifold.humanoid.sim.scenario import WalkScenario
    from drake_manifold.humanoid.sim.walk import run_walk

    scenario = WalkScenario(steps=steps, seed=seed, pushes=[push], reactive=reactive, **walk_kwargs)
    summary = run_walk(scenario, planner=planner, progress=False)
    return (not summary["fell"] and not summary["error"]), summary


def _bisect(survives, max_force: float, iterations: int) -> tuple[float, list[dict]]:
    """Largest survived force on ``[0, max_force]`` after ``iterations`` probes (the first
    at ``max_force``); returns it and the probes."""
    lo, hi, probes = 0.0, float(max_force), []
    force = hi
    for _ in range(int(iterations)):
        ok = survives(force)
        probes.append({"force_n": force, "survived": bool(ok)})
        if ok:
            lo = force
            if force >= hi:
                break
        else:
            hi = force
        force = 0.5 * (lo + hi)
    return lo, probes


def push_benchmark(
    seeds: Sequence[int] = (0, 1, 2, 3, 4),
    phases: Sequence[str] | None = None,
    directions: Sequence[str] | None = None,
    max_force: float = 40.0,
    iterations: int = 6,
    steps: int = 2,
    push_step: int = 0,
    planner=None,
    json_path: str | os.PathLike | None = None,
    progress: bool = True,
    **walk_kwargs: Any,
) -> dict[str, Any]:
    """The push-recovery table (see the module docstring).

    Args:
        seeds: seeds of the random walks (one walk per seed, the same for both planners).
        phases, directions: subsets of :data:`PHASES` names and :data:`DIRECTIONS` keys.
        max_force: top of the bisection bracket (N).
        iterations: probes per bisection (resolution ``max_force / 2**(iterations - 1)``).
        steps: steps of each walk (the push lands in step ``push_step``).
        planner: the step planner (default ``StepPlanner.default()``).
        json_path: also write the result here (strict JSON).
        walk_kwargs: more :class:`~drake_manifold.humanoid.sim.scenario.WalkScenario` fields.

    Returns a dict with ``cells`` (per phase and direction: each planner's survived impulse
    per seed and its median (N s), the ratio of the medians), ``ratio_min``,
    ``ratio_median``, ``passed`` against :data:`PUSH_BARS`, ``settings`` and ``software``.
    """
    if planner is None:
        from drake_manifold.humanoid.planning.step_planner import StepPlanner

        planner = StepPlanner.default()
    phases = list(phases or [p[0] for p in PHASES])
    directions = list(directions or DIRECTIONS)
    bad = [d for d in directions if d not in DIRECTIONS]
    if bad:
        raise InputError(f"unknown direction(s) {bad}; choose from {list(DIRECTIONS)}")
    if not (0 <= push_step < steps):
        raise InputError(f"push_step must be in [0, {steps}), got {push_step}")
    timing = walk_timing(**walk_kwargs)
    jobs = [(p, d, s) for p in phases for d in directions for s in seeds]
    replan_times: list[float] = []
    cells: dict[str, dict[str, Any]] = {}
    for phase, direction, seed in progress_bar(jobs, desc="walk-push", enabled=progress):
        t = push_time(phase, push_step, timing)
        unit = np.array([*DIRECTIONS[direction], 0.0])
        cell = cells.setdefault(
            f"{phase} {direction}",
            {"phase": phase, "direction": direction, "push_time_s": {}, "probes": {}},
        )
        cell["push_time_s"][str(seed)] = t
        for name, reactive in PLANNERS.items():

            def survives(force, reactive=reactive, t=t, seed=seed, unit=unit):
                push = Push(t, tuple(force * unit), PUSH_DURATION_S)
                ok, summary = push_survives(push, reactive, seed, steps, planner, **walk_kwargs)
                replan_times.extend(
                    r["planning_time_s"] for r in summary["replans"] if r["phase"] != "boundary"
                )
                return ok

            force, probes = _bisect(survives, max_force, iterations)
            cell.setdefault(name, []).append(force * PUSH_DURATION_S)
            cell["probes"].setdefault(name, []).append({"seed": int(seed), "probes": probes})
    ratios = []
    for cell in cells.values():
        for name in PLANNERS:
            cell[f"{name}_median_ns"] = float(np.median(cell[name]))
        base = cell["per_step_median_ns"]
        ratio = cell["reactive_median_ns"] / base if base > 0 else None
        cell["ratio"] = ratio
        ratios.append(np.inf if ratio is None and cell["reactive_median_ns"] > 0 else ratio or 0.0)
    finite = [r for r in ratios if np.isfinite(r)]
    result = {
        "cells": list(cells.values()),
        "ratio_min": float(min(ratios)) if ratios and np.isfinite(min(ratios)) else None,
        "ratio_median": float(np.median(ratios)) if finite else None,
        "replans": len(replan_times),
        "replan_time_median_s": float(np.median(replan_times)) if replan_times else None,
        "replan_timing": replan_timing(planner),
        "bars": PUSH_BARS,
        "settings": {
            "seeds": [int(s) for s in seeds],
            "phases": phases,
            "directions": directions,
            "max_force_n": float(max_force),
            "iterations": int(iterations),
            "resolution_ns": float(max_force) / 2 ** (int(iterations) - 1) * PUSH_DURATION_S,
            "push_duration_s": PUSH_DURATION_S,
            "steps": int(steps),
            "push_step": int(push_step),
        },
        "software": software_versions(),
    }
    result["passed"] = {
        "ratio_min": result["ratio_min"] is not None
        and result["ratio_min"] >= PUSH_BARS["ratio_min"],
        "ratio_median": result["ratio_median"] is not None
        and result["ratio_median"] >= PUSH_BARS["ratio_median"],
    }
    if json_path is not None:
        write_json(json_path, result)
    return result


def _bisect_from(survives, start: float, max_force: float, iterations: int):
    """Largest survived force on ``[0, max_force]`` after ``iterations`` probes, the first
    at ``start``; returns it, whether ``start`` survived, and the probes."""
    lo, hi, probes = 0.0, float(max_force), []
    force = float(start)
    for _ in range(int(iterations)):
        ok = survives(force)
        probes.append({"force_n": force, "survived": bool(ok)})
        lo, hi = (force, hi) if ok else (lo, force)
        if ok and force >= hi:
            break
        force = 0.5 * (lo + hi)
    return lo, bool(probes[0]["survived"]), probes


def push_versus_capture(
    limits: dict[str, Any],
    seeds: Sequence[int] = (0, 1, 2, 3, 4),
    iterations: int = 3,
    max_force: float = 40.0,
    planner=None,
    json_path: str | os.PathLike | None = None,
    progress: bool = True,
    **walk_kwargs: Any,
) -> dict[str, Any]:
    """Per cell of ``limits`` (a
    :func:`~drake_manifold.humanoid.experiment.capturability.push_capture_limits` result),
    the reactive walk's survived impulse (N s) on each seed, beside the cell's capturable
    limit.

    The force is bisected on ``[0, max_force]`` (N) with ``iterations`` probes, the first
    at the limit itself, so whether the walk survives the limit is measured exactly; a
    cell whose limit is 0 (no push one learnt step captures) starts at ``max_force / 2``.
    The walks are the limits' (``steps``, ``push_step``; random footsteps of each seed).

    Returns ``cells`` (``phase``, ``direction``, ``limit_ns``, ``survived_ns`` per seed,
    ``median_ns``, ``survives_limit`` per seed, ``at_least_limit``: every seed survives
    it), ``passed`` (the bar: every cell with a limit > 0 has ``at_least_limit``),
    ``limits`` (the ``limits``' ``cells`` and ``learnt_range``), ``settings``,
    ``software``; also written to ``json_path`` (strict JSON)."""
    try:
        cells_in = [(c["phase"], c["direction"], float(c["limit_ns"])) for c in limits["cells"]]
        steps, push_step = int(limits["settings"]["steps"]), int(limits["settings"]["push_step"])
    except (KeyError, TypeError, ValueError):
        raise InputError("limits must be a push_capture_limits result") from None
    if not cells_in or any(d not in DIRECTIONS or not limit >= 0 for _, d, limit in cells_in):
        raise InputError("limits must be a push_capture_limits result with cells")
    if int(iterations) < 1 or not (np.isfinite(max_force) and max_force > 0):
        raise InputError(f"need iterations >= 1 and max_force > 0, got {iterations}, {max_force}")
    if planner is None:
        from drake_manifold.humanoid.planning.step_planner import StepPlanner

        planner = StepPlanner.default()
    timing = walk_timing(**walk_kwargs)
    jobs = [(cell, seed) for cell in cells_in for seed in seeds]
    out: dict[str, dict[str, Any]] = {}
    for (phase, direction, limit), seed in progress_bar(
        jobs, desc="push vs capture", enabled=progress
    ):
        t = push_time(phase, push_step, timing)
        unit = np.array([*DIRECTIONS[direction], 0.0])
        cell = out.setdefault(
            f"{phase} {direction}",
            {"phase": phase, "direction": direction, "limit_ns": limit, "survived_ns": [],
             "survives_limit": [], "probes": []},
        )  # fmt: skip

        def survives(force, t=t, seed=seed, unit=unit):
            push = Push(t, tuple(force * unit), PUSH_DURATION_S)
            return push_survives(push, True, seed, steps, planner, **walk_kwargs)[0]

        start = min(limit / PUSH_DURATION_S, max_force) if limit > 0 else 0.5 * max_force
        force, ok, probes = _bisect_from(survives, start, max_force, iterations)
        cell["survived_ns"].append(force * PUSH_DURATION_S)
        cell["survives_limit"].append(ok if limit > 0 else True)
        cell["probes"].append({"seed": int(seed), "probes": probes})
    for cell in out.values():
        cell["median_ns"] = float(np.median(cell["survived_ns"]))
        cell["at_least_limit"] = bool(all(cell["survives_limit"]))
    result = {
        "cells": list(out.values()),
        "passed": all(c["at_least_limit"] for c in out.values() if c["limit_ns"] > 0),
        "settings": {
            "seeds": [int(s) for s in seeds],
            "iterations": int(iterations),
            "max_force_n": float(max_force),
            "push_duration_s": PUSH_DURATION_S,
            "steps": steps,
            "push_step": push_step,
            "limits_settings": limits.get("settings"),
        },
        # The analysis itself (each cell's measured pushes, the learnt range), so that the
        # written table stands on its own.
        "limits": {k: limits[k] for k in ("cells", "learnt_range") if k in limits},
        "software": software_versions(),
    }
    if json_path is not None:
        write_json(json_path, result)
    return result


def format_capture_table(result: dict[str, Any]) -> str:
    """:func:`push_versus_capture` as a table: per cell the capturable limit, the reactive
    walk's survived impulse (median and range over seeds, N s) and whether every seed
    survives the limit; then the bar."""
    header = (
        f"{'phase':14s} {'dir':>4s} {'limit':>8s} {'reactive':>9s} {'min..max':>13s} "
        f"{'survives limit':>15s}"
    )
    lines = [header, "-" * len(header)]
    for c in result["cells"]:
        got = np.asarray(c["survived_ns"])
        verdict = f"{sum(c['survives_limit'])}/{len(got)} " + (
            "yes" if c["at_least_limit"] else "NO"
        )
        if c["limit_ns"] <= 0:
            verdict = "no learnt step"
        lines.append(
            f"{c['phase']:14s} {c['direction']:>4s} {c['limit_ns']:6.3f}Ns {c['median_ns']:7.3f}Ns"
            f" {got.min():5.3f}..{got.max():5.3f} {verdict:>15s}"
        )
    seeds = result["settings"]["seeds"]
    lines.append(
        f"bar (every cell one learnt step captures is survived on all {len(seeds)} seeds "
        f"{seeds}): {'passed' if result['passed'] else 'NOT passed'}"
    )
    return "\n".join(lines)


def replan_timing(planner, n: int = 20, seed: int = 0) -> dict[str, Any]:
    """Median wall times (s) of a reactive swing re-plan, a reactive weight-shift re-plan
    and a whole step (``plan_step``) in one run, from ``n`` random steps (``seed``): each
    re-plan starts from a pose of the step's plan offset by 0.01 rad noise (a measured
    pose off the manifold), mid phase, the swing with the via points of the half left."""
    import time

    from drake_manifold.humanoid.planning.reactive import (
        replan_swing,
        replan_via_points,
        replan_weight_shift,
    )

    rng = np.random.default_rng(seed)
    box = planner.footholds_range("left")
    times: dict[str, list[float]] = {"swing_replan": [], "weight_shift_replan": [], "step": []}
    for _ in range(int(n)):
        # Footholds (dx, dy, psi) anywhere in the learnt range, turned ones too.
        start, target = rng.uniform(box.lower, box.upper, (2, len(box.lower)))
        q0 = planner.initial_pose("left", start, 0.5)
        t0 = time.perf_counter()
        plan = planner.plan_step(q0, "left", target)
        times["step"].append(time.perf_counter() - t0)
        mid = len(plan.swing.path) // 2
        noise = 0.01 * rng.standard_normal((2, 19))
        # Mid swing the planner system re-plans the remaining half with half the via points.
        n_via = replan_via_points(planner.n_via, 0.5)
        swing = replan_swing(planner, plan.swing.path[mid] + noise[0], "left", target, n_via)
        times["swing_replan"].append(swing.planner_time_s)
        shift = replan_weight_shift(
            planner, plan.weight_shift.path[mid] + noise[1], "left", plan.swing.path[0]
        )
        times["weight_shift_replan"].append(shift.planner_time_s)
    out = {f"{k}_median_s": float(np.median(v)) for k, v in times.items()}
    out["swing_replan_vs_step"] = out["swing_replan_median_s"] / out["step_median_s"]
    out["n"] = int(n)
    return out


def format_push_table(result: dict[str, Any]) -> str:
    """The table: per phase and direction, the median survived impulse (N s) of each planner
    and their ratio; then the minimum and median ratio against the bars."""
    header = f"{'phase':14s} {'dir':>4s} {'per-step':>10s} {'reactive':>10s} {'ratio':>7s}"
    lines = [header, "-" * len(header)]
    for cell in result["cells"]:
        ratio = cell["ratio"]
        text = "inf" if ratio is None and cell["reactive_median_ns"] > 0 else f"{ratio or 0:.2f}"
        lines.append(
            f"{cell['phase']:14s} {cell['direction']:>4s} {cell['per_step_median_ns']:8.3f}Ns "
            f"{cell['reactive_median_ns']:8.3f}Ns {text:>7s}"
        )

    def fmt(v):
        return "n/a" if v is None else f"{v:.2f}"

    settings = result["settings"]
    timing = result.get("replan_timing")
    if timing:
        lines.append(
            f"re-plan (median of {timing['n']}, one run): swing "
            f"{timing['swing_replan_median_s'] * 1e3:.2f} ms, weight shift "
            f"{timing['weight_shift_replan_median_s'] * 1e3:.2f} ms; whole step "
            f"{timing['step_median_s'] * 1e3:.2f} ms"
        )
    lines.append(
        f"ratio min {fmt(result['ratio_min'])} (bar {PUSH_BARS['ratio_min']}), median "
        f"{fmt(result['ratio_median'])} (bar {PUSH_BARS['ratio_median']}); seeds "
        f"{settings['seeds']}, resolution {settings['resolution_ns']:.3f} N s"
    )
    return "\n".join(lines)
