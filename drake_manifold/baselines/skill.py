"""Any skill's learnt manifold against the baselines, through the generic pipeline.

:func:`compare_skill` takes a manifold from :func:`~drake_manifold.pipeline.learn_manifold`
(bound to its skill) and the demo set it was learnt from, fits every learnt baseline of
:mod:`drake_manifold.baselines.models` on the manifold's own training poses (the ProMP, which
needs whole trajectories, on the demo set's trajectories), and compares them with the
geodesic planner on the evaluation protocol's interpolation and extrapolation queries
(:func:`~drake_manifold.evaluation.protocol.query_goals`), path by path against the optimiser.
The planner row is the manifold's default planner: the geodesic
(:class:`~drake_manifold.planning.chart_geodesic.ChartGeodesicPlanner`) on the
:class:`~drake_manifold.learning.chart.SensitivityChart` that ``learn_manifold`` fitted on the
training poses with their exact sensitivities, with the paper's LSML geodesic and the
chart's straight task line beside it as candidates; its bar is that it beats every learnt
baseline inside and beyond the region. A manifold without a chart (an older file) is
planned with the LSML geodesic, and a chart fitted here is the candidate. Drake's
``KinematicTrajectoryOptimization`` is left out here: it needs the
skill's optimality as a constraint, which only the arm wing writes down.

``drake-manifold bench --baselines --skill MODULE:CLASS --demos D --manifold M`` runs it.
docs/DESIGN.md §12.
"""

from __future__ import annotations

import copy
import warnings
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from drake_manifold.baselines.comparison import (
    PLANNER,
    Method,
    baseline_method,
    compare_pose_queries,
    joint_limit_violation,
    planner_bars,
    summarise_methods,
)
from drake_manifold.baselines.models import (
    Baseline,
    LinearJointBaseline,
    NearestDemoBaseline,
    ProMPBaseline,
    RegressionBaseline,
    learnt_tangent_map,
)
from drake_manifold.errors import InputError, OptimiserFailure, OutsideSupportWarning
from drake_manifold.evaluation.queries import EvaluationSettings, query_goals
from drake_manifold.learning.chart import SensitivityChart
from drake_manifold.learning.lsml import TangentSpaceModel
from drake_manifold.learning.sensitivities import demo_sensitivities
from drake_manifold.planning.chart_geodesic import ChartGeodesicPlanner
from drake_manifold.planning.creases.manifold import CreasedManifold
from drake_manifold.planning.geodesic import GeodesicPlanner
from drake_manifold.planning.manifold import (
    CHART_PLANNER,
    LSML_PLANNER,
    PLANNER_DESCRIPTIONS,
    SkillManifold,
)
from drake_manifold.skills.constraints import ACTIVE_TOLERANCE, pose_active_sets
from drake_manifold.skills.demos import DemoSet
from drake_manifold.skills.skill import Skill

__all__ = [
    "CHART_GEODESIC",
    "LSML_GEODESIC",
    "CreasedPlan",
    "chart_candidates",
    "chart_geodesic_method",
    "compare_on_queries",
    "compare_skill",
    "creased_methods",
    "learnt_baselines",
    "manifold_training_set",
    "one_active_set",
    "one_face",
    "skill_methods",
    "skill_violation",
]


def manifold_training_set(manifold: SkillManifold) -> DemoSet:
    """The poses the manifold was learnt from (its support), with their trajectory ids
    (all one trajectory when the manifold's metadata does not record them)."""
    ids = manifold.metadata.get("trajectory")
    trajectory = np.zeros(len(manifold.support_q), dtype=int) if ids is None else np.asarray(ids)
    return DemoSet(manifold.support_q, manifold.support_x, trajectory)


def skill_violation(skill: Skill) -> Callable[[np.ndarray], float]:
    """``path (n, D) -> float``: the largest violation along a path of the skill's joint
    limits and, for a skill with ``constraint_margins`` (every
    :class:`~drake_manifold.skills.ik.DrakeIKSkill`), of its named inequalities (rad or m, >= 0)."""
    margins = getattr(skill, "constraint_margins", None)

    def violation(path: np.ndarray) -> float:
        worst = joint_limit_violation(skill, path)
        if margins is not None:
            worst = max(worst, max(-min(margins(q).values(), default=0.0) for q in path))
        return float(max(0.0, worst))

    return violation


def learnt_baselines(
    skill: Skill,
    model: TangentSpaceModel | CreasedManifold,
    train: DemoSet,
    trajectories: DemoSet,
    seed: int = 0,
) -> tuple[list[Baseline], dict[str, str]]:
    """Every learnt baseline fitted on ``train`` (the ProMP on ``trajectories``, the
    tangent step along ``model``: the manifold's tangent model, or a creased manifold's
    piecewise field). Returns them and
    ``{baseline: why it was left out}`` (the ProMP without movement_primitives)."""
    tangent_map = learnt_tangent_map(model, skill.task_jacobian)
    baselines: list[Baseline] = [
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
    return baselines, left_out


def one_active_set(skill: Skill, demos: DemoSet) -> DemoSet:
    """The demos on the most frequent active inequality set of a skill with
    ``constraint_margins`` (all of them otherwise): one smooth chart cannot span a crease,
    and a single demo on another face, with its kinked sensitivity, spoils a Gaussian
    Hermite chart everywhere (docs/DESIGN.md §12). The subset's metadata says which set
    it kept (``"active_set"``, a list of inequality names) and how many poses were left
    out (``"other_active_set_poses"``)."""
    if not callable(getattr(skill, "constraint_margins", None)):
        return demos
    sets = pose_active_sets(skill, demos.q, getattr(skill, "active_tol", ACTIVE_TOLERANCE))
    return _most_frequent_set(demos, sets)


def _most_frequent_set(demos: DemoSet, sets: list[tuple[str, ...]]) -> DemoSet:
    """The demos whose active set (``sets``, one per demo) is the most frequent one (ties:
    by name), with the set and the number of poses left out in the subset's metadata."""
    common = sorted(set(sets), key=lambda s: (-sets.count(s), s))[0]
    keep = np.array([s == common for s in sets])
    subset = demos.subset(np.flatnonzero(keep))
    subset.metadata["other_active_set_poses"] = int((~keep).sum())
    subset.metadata["active_set"] = list(common)
    return subset


def chart_geodesic_method(chart: SensitivityChart, n_via: int, name: str) -> Method:
    """The :class:`~drake_manifold.planning.chart_geodesic.ChartGeodesicPlanner` on ``chart`` as a
    :class:`~drake_manifold.baselines.comparison.Method` named ``name``: pose-to-pose paths are its
    geodesics, the pose for a goal the chart's corrected pose."""
    planner = ChartGeodesicPlanner(chart, n_via=n_via)
    details = {
        **chart.describe(),
        "planner": "ChartGeodesicPlanner on the sensitivity chart",
        "tol_rad": planner.tol,
    }
    return Method(name, lambda q0, q1: planner.plan(q0, q1).path, chart.pose_for, True, details)


#: The candidate rows of a user skill's comparison: the chart geodesic and the chart's
#: straight task line, both on the sensitivity chart of the manifold's training poses
#: (the chart geodesic is the ``PLANNER`` row when the manifold carries the chart).
CHART_GEODESIC = "chart geodesic (demos + dq*/dx)"
#: The paper's LSML geodesic on the manifold's tangent model, a named row beside the
#: default planner when the default is the chart geodesic.
LSML_GEODESIC = "LSML geodesic (paper)"


def skill_methods(
    manifold: SkillManifold,
    train: DemoSet,
    trajectories: DemoSet,
    n_via: int,
    seed: int = 0,
    chart: bool = True,
) -> tuple[list[Method], dict[str, str]]:
    """The manifold's default planner first (``PLANNER``: the chart geodesic on the
    manifold's own sensitivity chart when it has one, else the LSML geodesic), then every
    learnt baseline (:func:`learnt_baselines`), then the candidates: with a chart in the
    manifold, the LSML geodesic (:data:`LSML_GEODESIC`) and the chart's straight task line;
    without one and with ``chart``, a :class:`~drake_manifold.learning.chart.SensitivityChart`
    fitted here on ``train`` (its geodesic, :data:`CHART_GEODESIC`, and its straight task
    line). Returns the methods and ``{method: why it was left out}``: the ProMP without
    movement_primitives, the charts when the optimiser fails at a sensitivity step."""
    skill = manifold.skill
    baselines, left_out = learnt_baselines(skill, manifold.model, train, trajectories, seed)
    lsml = GeodesicPlanner(manifold.model, n_via=n_via)
    lsml_plan = Method(PLANNER, _path_of(lsml), None, True)
    if manifold.default_planner == CHART_PLANNER:
        # Scored like every baseline: a goal the correction misses keeps its closest pose.
        own = copy.copy(manifold.chart)
        own.on_failure = "keep"
        fitted = manifold.metadata.get("chart", {})
        details = {
            **own.describe(),
            "planner": PLANNER_DESCRIPTIONS[CHART_PLANNER],
            "chart_poses": fitted.get("poses", len(own.chart_.centres)),
            "other_active_set_poses": fitted.get("other_active_set_poses", 0),
        }
        default = _kept_feasible(
            manifold, replace(chart_geodesic_method(own, n_via, PLANNER), details=details)
        )
        methods = [default, *(baseline_method(b, n_via) for b in baselines)]
        methods.append(
            replace(
                lsml_plan,
                name=LSML_GEODESIC,
                candidate=True,
                details={"planner": PLANNER_DESCRIPTIONS[LSML_PLANNER]},
            )
        )
        methods.append(replace(baseline_method(own, n_via), candidate=True))
        return methods, left_out
    methods = [lsml_plan, *(baseline_method(b, n_via) for b in baselines)]
    if chart:
        methods += chart_candidates(skill, one_active_set(skill, train), n_via, seed, left_out)
    return methods, left_out


def _kept_feasible(manifold: SkillManifold, method: Method) -> Method:
    """``method`` with its paths and goal poses kept on the skill's inequalities as the
    manifold's own ``plan`` and ``reach`` keep them (:meth:`SkillManifold.feasible_path`)."""
    plan, pose_for = method.plan, method.pose_for

    def feasible_plan(q_start: np.ndarray, q_end: np.ndarray) -> np.ndarray:
        return manifold.feasible_path(plan(q_start, q_end))

    def feasible_pose(x: np.ndarray) -> np.ndarray:
        return manifold.feasible_pose(pose_for(x))

    return replace(method, plan=feasible_plan, pose_for=feasible_pose)


def chart_candidates(
    skill: Skill, chart_train: DemoSet, n_via: int, seed: int, left_out: dict[str, str]
) -> list[Method]:
    """The candidate rows of a :class:`~drake_manifold.learning.chart.SensitivityChart` fitted
    here on ``chart_train`` (the poses of one active set, :func:`one_active_set`, whose
    metadata it reports): its geodesic (:data:`CHART_GEODESIC`) and its straight task line,
    each with the poses it was fitted on in its details. When the optimiser fails at a
    sensitivity step both are left out: named in ``left_out`` (updated in place) with why,
    and none returned."""
    candidate = SensitivityChart(skill.task_map, on_failure="keep", random_state=seed)
    try:
        candidate.fit(chart_train, demo_sensitivities(skill, chart_train))
    except OptimiserFailure as exc:
        for name in (CHART_GEODESIC, candidate.name):
            left_out[name] = f"no sensitivities: {exc}"
        return []
    fitted_on = {
        "chart_poses": len(chart_train),
        "other_active_set_poses": chart_train.metadata.get("other_active_set_poses", 0),
    }
    if "active_set" in chart_train.metadata:
        fitted_on["active_set"] = chart_train.metadata["active_set"]
    return [
        replace(method, candidate=True, details=method.details | fitted_on)
        for method in (
            chart_geodesic_method(candidate, n_via, CHART_GEODESIC),
            baseline_method(candidate, n_via),
        )
    ]


class CreasedPlan:
    """A :class:`~drake_manifold.planning.creases.manifold.CreasedManifold`'s own planner as a
    :class:`~drake_manifold.baselines.comparison.Method`'s ``plan`` and ``pose_for``.

    ``self(q_start, q_end) -> (n_via, D)``: the path of :meth:`CreasedManifold.plan` (the
    call a user makes, every via point kept on its active face), radians; it tallies the
    plans, those that crossed a crease and those that did not converge (with the reason),
    which :meth:`tally` reports and clears. ``pose_for(x) -> (D,)``: the pose
    :meth:`CreasedManifold.reach_task_goal` reaches for task goal ``x`` from the training
    demo nearest to it in the task space (a goal it misses keeps its closest pose, which
    the goal error column shows)."""

    def __init__(self, manifold: CreasedManifold, n_via: int):
        self.manifold = manifold.with_n_via(n_via)
        self._plans = self._crossing = 0
        self._reasons: list[str] = []

    def __call__(self, q_start: np.ndarray, q_end: np.ndarray) -> np.ndarray:
        with warnings.catch_warnings():
            # The comparison's extrapolation queries lie beyond the region by design.
            warnings.simplefilter("ignore", OutsideSupportWarning)
            result = self.manifold.plan(q_start, q_end)
        self._plans += 1
        self._crossing += bool(result.crossings)
        if not result.converged:
            self._reasons.append(result.reason or "did not converge")
        return result.path

    def pose_for(self, x: np.ndarray) -> np.ndarray:
        manifold = self.manifold
        x = np.asarray(x, dtype=float)
        nearest = int(np.argmin(np.linalg.norm(manifold.support_x - x, axis=1)))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", OutsideSupportWarning)
            return manifold.reach_task_goal(manifold.support_q[nearest], x).pose

    def tally(self) -> dict:
        """``{"plans", "crossing_plans", "not_converged", "reasons"}`` since the last call
        (``reasons``: the distinct reasons, at most 5), then cleared."""
        reasons = list(dict.fromkeys(self._reasons))[:5]
        out = {
            "plans": self._plans,
            "crossing_plans": self._crossing,
            "not_converged": len(self._reasons),
            "reasons": reasons,
        }
        self._plans = self._crossing = 0
        self._reasons = []
        return out


def one_face(manifold: CreasedManifold, demos: DemoSet) -> DemoSet:
    """:func:`one_active_set` by the creased manifold's own active sets
    (:meth:`~drake_manifold.planning.creases.manifold.CreasedManifold.pose_charts`: the
    skill's named inequalities, or its joint limits without ``constraint_margins``): the
    demos on the most frequent one (ties: by name), with the same metadata."""
    return _most_frequent_set(demos, manifold.pose_charts(demos.q))


def creased_methods(
    manifold: CreasedManifold,
    train: DemoSet,
    trajectories: DemoSet,
    n_via: int,
    seed: int = 0,
    chart: bool = True,
) -> tuple[list[Method], dict[str, str]]:
    """:func:`skill_methods` for a creased manifold: its own planner first (``PLANNER``, a
    :class:`CreasedPlan`), then every learnt baseline fitted on ``train`` (all its faces'
    poses; the tangent step along the manifold's piecewise tangent field), then the smooth
    candidates, which cannot span a crease and are fitted on the poses of ``train``'s most
    frequent active set only (their details name the set and the poses left out): the
    LSML geodesic on the manifold's own chart of that set (:data:`LSML_GEODESIC`) and,
    with ``chart``, the sensitivity chart's rows (:func:`chart_candidates`). Returns the
    methods and ``{method: why it was left out}``."""
    skill = manifold.skill
    baselines, left_out = learnt_baselines(skill, manifold, train, trajectories, seed)
    own = CreasedPlan(manifold, n_via)
    details = {
        "planner": manifold.planners[manifold.default_planner],
        "pose_for": "reach_task_goal from the nearest training demo",
        "charts": [
            {"active_set": list(s), "poses": int(np.sum(manifold.labels == i))}
            for i, s in enumerate(manifold.active_sets)
            if s in manifold.charts
        ],
        "training_poses": len(train),
    }
    methods = [Method(PLANNER, own, own.pose_for, True, details)]
    methods += [baseline_method(b, n_via) for b in baselines]
    common = one_face(manifold, train)
    active = tuple(common.metadata["active_set"])
    fitted_on = {
        "active_set": list(active),
        "chart_poses": len(common),
        "other_active_set_poses": common.metadata["other_active_set_poses"],
        "note": "a smooth chart cannot span a crease: fitted on one active set's poses",
    }
    if active in manifold.charts:
        lsml = GeodesicPlanner(manifold.charts[active], n_via=n_via)
        row = {"planner": PLANNER_DESCRIPTIONS[LSML_PLANNER], **fitted_on}
        methods.append(Method(LSML_GEODESIC, _path_of(lsml), details=row, candidate=True))
    else:
        left_out[LSML_GEODESIC] = f"the manifold has no chart of active set {list(active)}"
    if chart:
        methods += [
            replace(m, details=m.details | {"note": fitted_on["note"]})
            for m in chart_candidates(skill, common, n_via, seed, left_out)
        ]
    return methods, left_out


def _path_of(planner: GeodesicPlanner) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """``planner.plan``'s path ``(n_via, D)`` between two poses, as a method's ``plan``."""
    return lambda q_start, q_end: planner.plan(q_start, q_end).path


def compare_skill(
    manifold: SkillManifold | CreasedManifold,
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
    trajectories train the ProMP. ``manifold``: a :class:`SkillManifold` (its methods:
    :func:`skill_methods`) or a creased manifold (:func:`creased_methods`). Returns
    ``{seed: summary}``, each JSON-ready: the per-method table (RMSE in rad, the skill's
    task units for the goal error), the optimiser's medians, the bars and ``left_out``
    (methods that could not be fitted, and why); a creased manifold's summaries add
    ``creased_planner`` (:meth:`CreasedPlan.tally` of that seed's queries)."""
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
    build = creased_methods if isinstance(manifold, CreasedManifold) else skill_methods
    methods, left_out = build(
        manifold, manifold_training_set(manifold), demos, settings.n_via, seeds[0], chart
    )
    own = methods[0].plan if isinstance(methods[0].plan, CreasedPlan) else None
    tables = {}
    for seed in seeds:
        table = compare_on_queries(
            skill,
            methods,
            replace(settings, seed=seed),
            violation=skill_violation(skill),
            show_progress=show_progress,
        )
        tables[seed] = table | {"left_out": left_out}
        if own is not None:
            tables[seed]["creased_planner"] = own.tally()
    return tables


def compare_on_queries(
    skill: Skill,
    methods: list[Method],
    settings: EvaluationSettings,
    violation: Callable[[np.ndarray], float] | None = None,
    show_progress: bool = False,
) -> dict:
    """``methods`` (the default planner first) on the protocol's interpolation and
    extrapolation queries of ``settings`` (:func:`~drake_manifold.evaluation.protocol.query_goals`),
    scored path by path against the optimiser
    (:func:`~drake_manifold.baselines.comparison.compare_pose_queries`, ``violation`` its constraint
    check): the :func:`~drake_manifold.baselines.comparison.summarise_methods` table with the seed,
    the settings, the default planner's bars and each candidate's."""
    queries = {
        kind: np.concatenate(
            [query_goals(skill, settings, t, kind) for t in range(settings.trials)]
        )
        for kind in ("interp", "extrap")
    }
    rows = compare_pose_queries(
        skill, methods, queries, violation=violation, show_progress=show_progress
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
