"""Planners and baselines side by side on the same pose-to-pose queries of any skill.

:func:`compare_pose_queries` plans every query with every method (the manifold's planner
and the :mod:`~drake_manifold.baselines.models`), times each one, and compares each path with the
skill's optimiser at every via point (:func:`~drake_manifold.evaluation.protocol.path_optimality`,
docs/DESIGN.md §3). :func:`summarise_methods` turns the rows into the table docs/results.md and
``drake-manifold bench --baselines`` show: optimality RMSE (mean and max), task error of the
pose each method gives for the end goal, largest constraint violation along the path,
median time, and the median ratio of each method's time to the regression's on the same
queries.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from drake_manifold.baselines.models import Baseline
from drake_manifold.errors import InputError, OptimiserFailure, UnreachableGoalError
from drake_manifold.evaluation.protocol import path_optimality
from drake_manifold.evaluation.queries import query_end_poses
from drake_manifold.skills.skill import Skill
from drake_manifold.utils.progress import progress

#: The method every time ratio is taken against (its name in the results).
REFERENCE = "rbf regression"
#: The name of the manifold's own planner in the results.
PLANNER = "manifold planner"


@dataclass
class Method:
    """One way to answer a pose-to-pose query.

    ``plan(q_start, q_end) -> (n_via, D)``: the path (radians). ``pose_for(x) -> (D,)``:
    the pose for one task goal, or ``None`` for pose-only methods. ``learnt``: learnt from
    the demos (the accuracy bars compare the planner with these). ``max_queries``: run on
    only the first this many queries of each kind (for a method too slow for all).
    ``candidate``: a planner beside the default one, not a baseline (one proposed in its
    place, or one it replaced, e.g. the paper's): left out of the default planner's rivals;
    its own bars are reported beside.
    """

    name: str
    plan: Callable[[np.ndarray, np.ndarray], np.ndarray]
    pose_for: Callable[[np.ndarray], np.ndarray] | None = None
    learnt: bool = True
    details: dict = field(default_factory=dict)
    max_queries: int | None = None
    candidate: bool = False


def baseline_method(baseline: Baseline, n_via: int, max_queries: int | None = None) -> Method:
    """A fitted :class:`~drake_manifold.baselines.models.Baseline` as a :class:`Method`."""
    goals = "goals" in baseline.answers
    return Method(
        baseline.name,
        lambda q0, q1: baseline.plan_path(q0, q1, n_via),
        baseline.pose_for if goals else None,
        baseline.learnt,
        baseline.describe() if hasattr(baseline, "describe") else {},
        max_queries,
    )


def joint_limit_violation(skill: Skill, path: np.ndarray) -> float:
    """Largest excursion of ``path`` ``(n, D)`` beyond the skill's joint limits (rad, >= 0)."""
    excess = np.maximum(skill.joint_lower - path, path - skill.joint_upper)
    return float(max(0.0, excess.max()))


def compare_pose_queries(
    skill: Skill,
    methods: list[Method],
    queries: dict[str, np.ndarray],
    violation: Callable[[np.ndarray], float] | None = None,
    show_progress: bool = False,
) -> dict[str, list[dict]]:
    """Every method on every query; one row per (kind, query, method).

    ``queries``: ``{kind: (m, 2, d)}`` start and end task goals (e.g. ``"interp"``,
    ``"extrap"``). The query poses are the optimiser's for those goals. ``violation(path)``
    (default :func:`joint_limit_violation`) is the largest constraint violation along a
    path. The first method's paths are also compared with cold-started optimiser runs.
    Returns ``{kind: [row, ...]}``, each row with ``method``, ``query``, ``rmse`` (rad),
    ``time_s``, ``goal_task_error`` (task units, ``None`` for pose-only methods),
    ``violation`` and, for the first method, ``optimiser_time_s`` and
    ``optimiser_cold_time_s``.
    """
    if not methods:
        raise InputError("compare at least one method")
    violation = violation or (lambda path: joint_limit_violation(skill, path))
    out: dict[str, list[dict]] = {kind: [] for kind in queries}
    jobs = [(kind, j) for kind, goals in queries.items() for j in range(len(goals))]
    for kind, j in progress(jobs, f"{skill.name} baselines", enabled=show_progress):
        x_start, x_end = queries[kind][j]
        q_start, q_end = query_end_poses(skill, x_start, x_end)
        for index, method in enumerate(methods):
            if method.max_queries is not None and j >= method.max_queries:
                continue
            start = time.perf_counter()
            path = np.asarray(method.plan(q_start, q_end), dtype=float)
            elapsed = time.perf_counter() - start
            first = index == 0
            row = {
                "method": method.name,
                "query": j,
                "time_s": elapsed,
                "goal_task_error": None,
                "violation": violation(path),
            }
            try:
                opt = path_optimality(skill, path, q_init=q_start, cold=first)
            except (OptimiserFailure, UnreachableGoalError) as exc:
                # A path whose task values the optimiser cannot solve has no ground truth:
                # counted and reported, never averaged in as a number.
                row.update(rmse=None, rmse_per_joint=None, ground_truth_failure=str(exc))
                out[kind].append(row)
                continue
            row.update(rmse=opt.rmse, rmse_per_joint=opt.rmse_per_joint)
            if method.pose_for is not None:
                pose = np.asarray(method.pose_for(x_end), dtype=float)
                row["goal_task_error"] = float(np.linalg.norm(skill.task_map(pose) - x_end))
            if first:
                row["optimiser_time_s"] = opt.optimiser_time_s
                row["optimiser_cold_time_s"] = opt.optimiser_cold_time_s
            out[kind].append(row)
    return out


def summarise_methods(
    rows: dict[str, list[dict]], methods: list[Method], rmse_key: str = "rmse"
) -> dict:
    """Per method: ``{kind}_rmse_mean``/``_max`` (of ``rmse_key``), ``time_median_s``,
    ``time_ratio_to_regression`` (median over queries of its time over the regression's on
    the same query; ``None`` without a regression), ``goal_task_error_max``,
    ``violation_max`` and ``ground_truth_failures`` (paths the optimiser could not solve
    at some via point: left out of the RMSE); plus the optimiser's warm and cold medians
    on the first method's paths."""
    table: dict[str, dict] = {}
    kinds = list(rows)
    every = [r for kind in kinds for r in rows[kind]]
    keyed = {(kind, r["query"], r["method"]): r for kind in kinds for r in rows[kind]}
    for method in methods:
        mine = [r for r in every if r["method"] == method.name]
        entry: dict = {
            "learnt": method.learnt,
            "candidate": getattr(method, "candidate", False),
            "details": method.details,
        }
        for kind in kinds:
            values = [
                r[rmse_key]
                for r in rows[kind]
                if r["method"] == method.name and r[rmse_key] is not None
            ]
            entry[f"{kind}_rmse_mean"] = float(np.mean(values)) if values else None
            entry[f"{kind}_rmse_max"] = float(np.max(values)) if values else None
        entry["ground_truth_failures"] = sum(r.get("rmse") is None for r in mine)
        entry["queries"] = len(mine)
        entry["time_median_s"] = float(np.median([r["time_s"] for r in mine]))
        ratios = [
            r["time_s"] / keyed[kind, r["query"], REFERENCE]["time_s"]
            for kind in kinds
            for r in rows[kind]
            if r["method"] == method.name and (kind, r["query"], REFERENCE) in keyed
        ]
        entry["time_ratio_to_regression"] = float(np.median(ratios)) if ratios else None
        goal = [r["goal_task_error"] for r in mine if r["goal_task_error"] is not None]
        entry["goal_task_error_max"] = float(np.max(goal)) if goal else None
        entry["violation_max"] = float(np.max([r["violation"] for r in mine]))
        table[method.name] = entry
    first = [r for r in every if "optimiser_time_s" in r]
    cold = [r["optimiser_cold_time_s"] for r in first if r["optimiser_cold_time_s"] is not None]
    optimiser = {
        "warm_time_median_s": float(np.median([r["optimiser_time_s"] for r in first])),
        "cold_time_median_s": float(np.median(cold)) if cold else None,
    }
    return {
        "methods": table,
        "optimiser": optimiser,
        "queries": {k: len(rows[k]) // len(methods) for k in kinds},
    }


def planner_bars(
    summary: dict, kinds: tuple[str, ...], max_time_ratio: float = 10.0, planner: str = PLANNER
) -> dict:
    """The comparison bars on one summary: ``planner``'s RMSE below every learnt baseline's
    (candidate planners are not baselines) for each kind, and its time at most
    ``max_time_ratio`` × the regression's."""
    methods = summary["methods"]
    mine = methods[planner]
    checks = {}
    for kind in kinds:
        key = f"{kind}_rmse_mean"
        rivals = {
            n: m[key]
            for n, m in methods.items()
            if n not in (planner, PLANNER)
            and m["learnt"]
            and not m.get("candidate")
            and m[key] is not None
        }
        best = min(rivals, key=rivals.get) if rivals else None
        checks[f"{kind}_rmse_below_learnt_baselines"] = {
            "value": mine[key],
            "bound": rivals[best] if best else None,
            "best_baseline": best,
            "kind": "<",
            "passed": mine[key] is not None and (best is None or mine[key] < rivals[best]),
        }
    ratio = mine["time_ratio_to_regression"]
    checks["time_ratio_to_regression"] = {
        "value": ratio,
        "bound": max_time_ratio,
        "kind": "<=",
        "passed": ratio is not None and ratio <= max_time_ratio,
    }
    return checks
