"""The arm's §3.1 protocol on the creased example skills, beside the plain arm.

``variant`` names a skill: ``"none"`` (the plain arm), ``"joint_limit"``
(:class:`ArmJointLimitSkill`) or ``"keep_out"`` (:class:`ArmKeepOutSkill`). Demos, queries
and settings are the arm's (:class:`~drake_manifold.arm.experiment.ArmSettings`); the
model is one LSML chart per active set (:class:`~drake_manifold.CreasedManifold`),
selected per chart with the arm's grid.
"""

from __future__ import annotations

import time
import warnings
from functools import partial

import numpy as np

from drake_manifold.arm.constrained import ArmJointLimitSkill, ArmKeepOutSkill
from drake_manifold.arm.experiment import ArmSettings, evaluation_settings, learn_settings
from drake_manifold.arm.skill import ThreeLinkArmSkill
from drake_manifold.errors import (
    InputError,
    OptimiserFailure,
    OutsideSupportWarning,
    UnreachableGoalError,
)
from drake_manifold.evaluation.protocol import crease_summary, plan_query, summarise_queries
from drake_manifold.evaluation.queries import QUERY_KINDS, query_goals
from drake_manifold.pipeline import check_demos_for, fit_tangent_model, grid_goal_paths, make_demos
from drake_manifold.planning.creases.learn import learn_creased_manifold
from drake_manifold.planning.creases.manifold import CreasedManifold
from drake_manifold.planning.manifold import SkillManifold
from drake_manifold.skills.demos import DemoSet
from drake_manifold.utils.progress import progress

VARIANTS = {
    "none": ThreeLinkArmSkill,
    "joint_limit": ArmJointLimitSkill,
    "keep_out": ArmKeepOutSkill,
}


def skill_factory(variant: str, settings: ArmSettings):
    """A picklable factory of the ``variant`` skill with the settings' ``q_c``/region/solver."""
    if variant not in VARIANTS:
        raise InputError(f"variant must be one of {sorted(VARIANTS)}, got {variant!r}")
    return partial(VARIANTS[variant], np.array(settings.q_c), settings.region, settings.solver)


def generate_demos(
    settings: ArmSettings, variant: str, workers: int = 1, show_progress: bool = True
) -> DemoSet:
    """Optimal poses of the ``variant`` skill on the arm's task grid (rows warm-started)."""
    factory = skill_factory(variant, settings.check(learning=False))
    return make_demos(
        factory if workers > 1 else factory(),
        grid_goal_paths(settings.region, settings.grid_points),
        workers=workers,
        show_progress=show_progress,
        metadata={"seed": settings.seed, "grid_points": settings.grid_points},
    )


def _chart_fitter(settings: ArmSettings, tables: list):
    def fit(Q, edges):
        model, table = fit_tangent_model(
            Q, edges, len(ThreeLinkArmSkill.task_names), learn_settings(settings)
        )
        tables.append(table)
        return model

    return fit


def learn(demos: DemoSet, settings: ArmSettings, skill) -> CreasedManifold:
    """Subsample ``n_train`` poses (as the arm does), then one LSML chart per active set."""
    settings.check()
    check_demos_for(demos, skill)
    train = demos.subsample(settings.n_train, settings.seed)
    tables: list = []
    manifold = learn_creased_manifold(
        skill,
        train.q,
        train.x,
        train.trajectory,
        _chart_fitter(settings, tables),
        k_neighbours=settings.k_neighbours,
        n_via=settings.n_via,
        metadata={"settings": settings.to_dict(), "skill": skill.describe()},
    )
    manifold.metadata["selection"] = tables
    return manifold


def _chart_summary_manifold(manifold: CreasedManifold, settings: ArmSettings) -> SkillManifold:
    # summarise() reads one model's settings; give it the largest chart's and add the rest.
    active = manifold.active_sets[0]
    chart = manifold.charts.get(active) or next(iter(manifold.charts.values()))
    return SkillManifold(
        chart,
        manifold.support_q,
        manifold.support_x,
        settings.region,
        manifold.skill.name,
        n_via=settings.n_via,
        metadata={"settings": settings.to_dict(), "selection": None},
    )


def evaluate(
    manifold: CreasedManifold, settings: ArmSettings, show_progress: bool = True
) -> tuple[dict, dict[str, np.ndarray]]:
    """The arm's §3.1 protocol (same queries as :func:`drake_manifold.arm.evaluate`) on a
    creased manifold. Adds, per kind: the queries that cross a crease, their planning
    time beside the others', and the largest constraint violation along planned paths."""
    settings.check()
    protocol = evaluation_settings(settings)
    skill = manifold.skill
    planner = manifold.with_n_via(settings.n_via)
    kinds = QUERY_KINDS
    rows: dict[str, list[dict]] = {kind: [] for kind in kinds}
    shape = (settings.trials, settings.trajectories, settings.n_via, manifold.joint_dim)
    paths = {f"{kind}{tag}_paths": np.zeros(shape) for kind in kinds for tag in ("", "_goal")}
    jobs = [
        (t, kind, j)
        for t in range(settings.trials)
        for kind in kinds
        for j in range(settings.trajectories)
    ]
    goals = {
        (t, k): query_goals(skill, protocol, t, k) for t in range(settings.trials) for k in kinds
    }
    unreachable: list[dict] = []
    for trial, kind, j in progress(jobs, f"{skill.name} evaluate", enabled=show_progress):
        x_start, x_end = goals[trial, kind][j]
        try:
            with warnings.catch_warnings():
                # Extrapolation queries leave the region on purpose (as in evaluate_manifold).
                warnings.simplefilter("ignore", OutsideSupportWarning)
                result = plan_query(
                    skill, planner, x_start, x_end, protocol.reach_substeps, protocol.cold_starts
                )
        except (UnreachableGoalError, OptimiserFailure) as exc:
            # Reported, never averaged away: the summary lists every query it skipped.
            unreachable.append({"trial": trial, "kind": kind, "query": j, "error": str(exc)})
            continue
        paths[f"{kind}_paths"][trial, j] = result.pose_path
        paths[f"{kind}_goal_paths"][trial, j] = result.goal_path
        # plan_query adds, on a creased manifold, the crease points crossed and the
        # constraint violations along both paths.
        rows[kind].append({"trial": trial, **result.row})
    report = summarise_queries(rows, protocol, _chart_summary_manifold(manifold, settings), skill)
    report.update(crease_summary(rows))
    report["skipped_queries"] = unreachable
    report["settings"] = settings.to_dict()
    report["model"] = manifold.describe()
    report["model"]["selection"] = manifold.metadata.get("selection")
    return report, paths


def run_variant(
    settings: ArmSettings, variant: str, show_progress: bool = False
) -> tuple[dict, dict[str, np.ndarray], CreasedManifold]:
    """Demos → learn → evaluate for one variant; the report carries the stage times."""
    start = time.perf_counter()
    demos = generate_demos(settings, variant, show_progress=show_progress)
    skill = skill_factory(variant, settings)()
    manifold = learn(demos, settings, skill)
    learnt = time.perf_counter()
    report, paths = evaluate(manifold, settings, show_progress=show_progress)
    report["variant"] = variant
    report["demo_failures"] = len(demos.failures)
    report["learn_time_s"] = learnt - start
    report["evaluate_time_s"] = time.perf_counter() - learnt
    return report, paths, manifold


#: The bars for a creased skill, against the same skill without its constraint.
CREASE_BARS = {
    "interp_rmse_ratio": 10.0,
    "extrap_rmse_ratio": 10.0,
    "not_converged": 0,
    "crossing_time_ratio": 3.0,
    "violation_max": 1e-6,
    "speedup_median": 5.0,
}


def crease_bars(report: dict, plain: dict) -> dict[str, dict]:
    """Each bar of :data:`CREASE_BARS` for ``report`` (a creased variant) against ``plain``
    (the arm without the constraint, same settings, same run): value, bound, passed."""

    def ratio(key):
        return report[key] / plain[key] if plain[key] else float("inf")

    values = {
        "interp_rmse_ratio": (ratio("interp_rmse_mean"), False),
        "extrap_rmse_ratio": (ratio("extrap_rmse_mean"), False),
        "not_converged": (
            report["interp_not_converged"]
            + report["extrap_not_converged"]
            + len(report.get("skipped_queries", [])),
            False,
        ),
        "crossing_time_ratio": (report["crossing_time_ratio"], False),
        "violation_max": (report["violation_max"], False),
        "speedup_median": (report["speedup_median"], True),
    }
    out = {}
    for name, (value, at_least) in values.items():
        bound = CREASE_BARS[name]
        passed = value is not None and (value >= bound if at_least else value <= bound)
        out[name] = {"value": value, "bound": bound, "at_least": at_least, "passed": passed}
    return out


def compare_variants(
    settings: ArmSettings,
    variants: tuple[str, ...] = ("none", "joint_limit", "keep_out"),
    out_dir=None,
    show_progress: bool = False,
) -> dict:
    """Run every variant with the same settings (and queries) in one process; with
    ``out_dir`` write each report (JSON + planned paths), its manifold
    (``creases_<variant>_manifold.npz``, :meth:`CreasedManifold.save`) and
    ``creases_summary.json``.
    The summary holds each variant's headline numbers and, for the creased variants, the
    bars against ``"none"``; written last, it records the SHA-256 of every report JSON
    (``reports``), so that a summary beside reports of another run is detected."""
    from pathlib import Path

    from drake_manifold.evaluation.protocol import write_report
    from drake_manifold.io.files import sha256_of, write_json

    if "none" not in variants:
        raise InputError("compare_variants needs the 'none' variant to compare with")
    reports, files = {}, {}
    for variant in variants:
        report, paths, manifold = run_variant(settings, variant, show_progress=show_progress)
        reports[variant] = report
        if out_dir is not None:
            json_path, _ = write_report(report, paths, Path(out_dir) / f"creases_{variant}.json")
            files[variant] = {"name": json_path.name, "sha256": sha256_of(json_path)}
            manifold.save(Path(out_dir) / f"creases_{variant}_manifold.npz")
    summary = summarise_variants(reports, settings)
    if out_dir is not None:
        summary["reports"] = files
        write_json(Path(out_dir) / "creases_summary.json", summary)
    return summary


def summarise_variants(reports: dict[str, dict], settings: ArmSettings) -> dict:
    """Headline numbers of every variant's report and the bars of the creased ones against
    ``reports["none"]``."""
    headline = (
        "interp_rmse_mean", "extrap_rmse_mean", "interp_not_converged", "extrap_not_converged",
        "speedup_median", "planner_time_median_s", "optimiser_time_median_s",
        "crossing_time_ratio", "crossing_planner_time_median_s", "plain_planner_time_median_s",
        "interp_crossing_queries", "extrap_crossing_queries", "violation_max",
        "task_goal_violation_max", "task_goal_interp_rmse_mean", "task_goal_extrap_rmse_mean",
        "skipped_queries",
    )  # fmt: skip
    summary = {
        "settings": settings.to_dict(),
        "variants": {v: {k: r.get(k) for k in headline} for v, r in reports.items()},
        "bars": {v: crease_bars(r, reports["none"]) for v, r in reports.items() if v != "none"},
        "charts": {v: r["model"] for v, r in reports.items()},
    }
    return summary
