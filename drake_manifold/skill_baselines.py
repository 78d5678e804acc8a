"""Any skill's learnt manifold against the baselines, through the generic pipeline.

:func:`compare_skill` takes a manifold from :func:`~drake_manifold.pipeline.learn_manifold`
(bound to its skill) and the demo set it was learnt from, fits every learnt baseline of
:mod:`drake_manifold.baselines` on the manifold's own training poses (the ProMP, which
needs whole trajectories, on the demo set's trajectories), and compares them with the
geodesic planner on the evaluation protocol's interpolation and extrapolation queries
(:func:`~drake_manifold.evaluation.query_goals`), path by path against the optimiser.
The :class:`~drake_manifold.chart.SensitivityChart` on the same poses with their exact
sensitivities (``2 d`` extra solves per training pose) is reported beside the planner as
a candidate. Drake's ``KinematicTrajectoryOptimization`` is left out here: it needs the
skill's optimality as a constraint, which only the arm wing writes down.

``drake-manifold bench --baselines --skill MODULE:CLASS --demos D --manifold M`` runs it.
docs/DESIGN.md §12.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from drake_manifold.baselines import (
    LinearJointBaseline,
    NearestDemoBaseline,
    ProMPBaseline,
    RegressionBaseline,
    learnt_tangent_map,
)
from drake_manifold.chart import SensitivityChart, demo_sensitivities
from drake_manifold.comparison import (
    PLANNER,
    Method,
    baseline_method,
    compare_pose_queries,
    joint_limit_violation,
    planner_bars,
    summarise_methods,
)
from drake_manifold.demos import DemoSet
from drake_manifold.errors import InputError, OptimiserFailure
from drake_manifold.evaluation import EvaluationSettings, query_goals
from drake_manifold.geodesic import GeodesicPlanner
from drake_manifold.manifold import SkillManifold
from drake_manifold.skill import Skill

__all__ = ["compare_skill", "manifold_training_set", "skill_methods", "skill_violation"]


def manifold_training_set(manifold: SkillManifold) -> DemoSet:
    """The poses the manifold was learnt from (its support), with their trajectory ids
    (all one trajectory when the manifold's metadata does not record them)."""
    ids = manifold.metadata.get("trajectory")
    trajectory = np.zeros(len(manifold.support_q), dtype=int) if ids is None else np.asarray(ids)
    return DemoSet(manifold.support_q, manifold.support_x, trajectory)


def skill_violation(skill: Skill) -> Callable[[np.ndarray], float]:
    """``path (n, D) -> float``: the largest violation along a path of the skill's joint
    limits and, for a skill with ``constraint_margins`` (every
    :class:`~drake_manifold.ik.DrakeIKSkill`), of its named inequalities (rad or m, >= 0)."""
    margins = getattr(skill, "constraint_margins", None)

    def violation(path: np.ndarray) -> float:
        worst = joint_limit_violation(skill, path)
        if margins is not None:
            worst = max(worst, max(-min(margins(q).values(), default=0.0) for q in path))
        return float(max(0.0, worst))

    return violation


def skill_methods(
    manifold: SkillManifold,
    train: DemoSet,
    trajectories: DemoSet,
    n_via: int,
    seed: int = 0,
    chart: bool = True,
) -> tuple[list[Method], dict[str, str]]:
    """The geodesic planner first, then every learnt baseline fitted on ``train`` (the
    ProMP on ``trajectories``), then the chart candidate (``chart``). Returns the methods
    and ``{method: why it was left out}``: the ProMP without movement_primitives, the
    chart when the optimiser fails at a sensitivity step."""
    skill = manifold.skill
    planner = GeodesicPlanner(manifold.model, n_via=n_via)
    tangent_map = learnt_tangent_map(manifold.model, skill.task_jacobian)
    baselines = [
        RegressionBaseline(skill.task_map, random_state=seed).fit(train),
        NearestDemoBaseline(skill.task_map, skill.task_jacobian).fit(train),
        NearestDemoBaseline(skill.task_map, tangent_map=tangent_map, correction="tangent").fit(
            train
        ),
        LinearJointBaseline().fit(train),
    ]
    left_out: dict[str, str] = {}
    try:
        baselines.append(ProMPBaseline().fit(trajectories))
    except InputError as exc:
        if "movement_primitives" not in str(exc):
            raise
        left_out[ProMPBaseline.name] = str(exc)
    methods = [Method(PLANNER, lambda q0, q1: planner.plan(q0, q1).path, None, True)]
    methods += [baseline_method(b, n_via) for b in baselines]
    if chart:
        candidate = SensitivityChart(skill.task_map, on_failure="keep", random_state=seed)
        try:
            candidate.fit(train, demo_sensitivities(skill, train))
        except OptimiserFailure as exc:
            # Central differences need a solve on both sides of every training pose; at
            # the region's edge or on a constraint the optimiser may refuse one.
            left_out[candidate.name] = f"no sensitivities: {exc}"
        else:
            methods.append(replace(baseline_method(candidate, n_via), candidate=True))
    return methods, left_out


def compare_skill(
    manifold: SkillManifold,
    demos: DemoSet,
    seeds: tuple[int, ...] = (0,),
    settings: EvaluationSettings | None = None,
    chart: bool = True,
    show_progress: bool = False,
) -> dict[int, dict]:
    """The planner and the baselines, fitted once, on each query seed's
    ``settings.trials`` × ``settings.trajectories`` queries of each kind (default: 1 × 12,
    ``n_via`` the manifold's; ``settings.seed`` is replaced by each seed). ``demos``: the
    set the manifold was learnt from (checked against the manifold's skill); its
    trajectories train the ProMP. Returns ``{seed: summary}``, each JSON-ready: the
    per-method table (RMSE in rad, the skill's task units for the goal error), the
    optimiser's medians, the bars and ``left_out`` (methods that could not be fitted, and
    why)."""
    skill = getattr(manifold, "skill", None)
    if skill is None:
        raise InputError("bind the manifold to its skill first (SkillManifold.load(path, skill))")
    if demos.joint_dim != manifold.joint_dim or demos.task_dim != manifold.task_dim:
        raise InputError(
            f"the demos (D={demos.joint_dim}, d={demos.task_dim}) are not of the manifold's "
            f"skill {skill.name!r} (D={manifold.joint_dim}, d={manifold.task_dim})"
        )
    if not seeds:
        raise InputError("compare on at least one query seed")
    settings = (
        settings or EvaluationSettings(trials=1, trajectories=12, n_via=manifold.n_via)
    ).check()
    methods, left_out = skill_methods(
        manifold, manifold_training_set(manifold), demos, settings.n_via, seeds[0], chart
    )
    return {
        seed: _compare_on_queries(skill, methods, replace(settings, seed=seed), show_progress)
        | {"left_out": left_out}
        for seed in seeds
    }


def _compare_on_queries(
    skill: Skill, methods: list[Method], settings: EvaluationSettings, show_progress: bool
) -> dict:
    queries = {
        kind: np.concatenate(
            [query_goals(skill, settings, t, kind) for t in range(settings.trials)]
        )
        for kind in ("interp", "extrap")
    }
    rows = compare_pose_queries(
        skill, methods, queries, violation=skill_violation(skill), show_progress=show_progress
    )
    summary = summarise_methods(rows, methods)
    summary.update(
        skill=skill.name,
        seed=settings.seed,
        settings=settings.to_dict(),
        bars=planner_bars(summary, ("interp", "extrap")),
        candidate_bars={
            m.name: planner_bars(summary, ("interp", "extrap"), planner=m.name)
            for m in methods
            if m.candidate
        },
        units={"rmse": "rad", "goal_task_error": "task units", "violation": "rad or m"},
    )
    return summary
