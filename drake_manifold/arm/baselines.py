"""The arm's planners against the baselines, on the §3.1 queries.

:func:`compare_arm` learns the manifold as :func:`~drake_manifold.arm.experiment.learn`
does, fits every baseline of :mod:`drake_manifold.baselines.models` on the same ``n_train`` demo
poses (the ProMP, which needs whole trajectories, on the grid rows they were drawn from),
and compares all of them on the same interpolation and extrapolation queries
(:func:`~drake_manifold.evaluation.protocol.query_goals`). The default planner is the chart
geodesic (:mod:`drake_manifold.planning.chart_geodesic`, docs/DESIGN.md §13.1); the paper's LSML
geodesic is reported beside it as :data:`PAPER_GEODESIC`.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from drake_manifold.arm.experiment import ArmSettings, evaluation_settings, generate_demos, learn
from drake_manifold.arm.skill import LINK_LENGTH, ThreeLinkArmSkill
from drake_manifold.baselines.comparison import (
    PLANNER,
    Method,
    baseline_method,
)
from drake_manifold.baselines.models import KinematicTrajOptBaseline
from drake_manifold.baselines.skill import (
    chart_geodesic_method,
    compare_on_queries,
    learnt_baselines,
)
from drake_manifold.errors import InputError
from drake_manifold.learning.chart import SensitivityChart
from drake_manifold.learning.sensitivities import demo_sensitivities
from drake_manifold.planning.geodesic import GeodesicPlanner
from drake_manifold.planning.manifold import SkillManifold
from drake_manifold.skills.demos import DemoSet


def stationarity_constraint(q_c: np.ndarray):
    """The arm's optimality condition as a Drake constraint on ``q`` ``(3,)``: the offset
    ``q - q_c`` has no component along the task Jacobian's null space ``n = J₁ × J₂``,
    ``n(q)·(q − q_c) = 0`` (with no limit active, the optimal poses are exactly its
    solutions near the demos: the skill manifold). Evaluates with floats and AutoDiffXd."""
    from pydrake.math import cos, sin
    from pydrake.solvers import MathematicalProgram

    q_c = np.asarray(q_c, dtype=float)

    def residual(q):
        angles = [q[0], q[0] + q[1], q[0] + q[1] + q[2]]
        s = [LINK_LENGTH * sin(a) for a in angles]
        c = [LINK_LENGTH * cos(a) for a in angles]
        jx = np.array([-(s[0] + s[1] + s[2]), -(s[1] + s[2]), -s[2]])
        jy = np.array([c[0] + c[1] + c[2], c[1] + c[2], c[2]])
        n = np.cross(jx, jy)
        return np.array([np.dot(n, q - q_c)])

    prog = MathematicalProgram()
    z = prog.NewContinuousVariables(3, "q")
    binding = prog.AddConstraint(residual, np.zeros(1), np.zeros(1), z)
    return binding.evaluator()  # shared: it outlives the scratch program


#: The paper's planner (the geodesic on the LSML tangent model), reported beside the default.
PAPER_GEODESIC = "lsml geodesic (paper)"


def arm_methods(
    skill: ThreeLinkArmSkill,
    manifold: SkillManifold,
    train: DemoSet,
    rows: DemoSet,
    n_via: int,
    seed: int,
    kinematic_trajopt_queries: int = 2,
) -> list[Method]:
    """The default planner first (:data:`~drake_manifold.baselines.comparison.PLANNER`: the
    :class:`~drake_manifold.planning.chart_geodesic.ChartGeodesicPlanner` on a
    :class:`~drake_manifold.learning.chart.SensitivityChart` of the ``train`` poses and their
    optimiser sensitivities), then every baseline fitted on ``train`` (ProMP on ``rows``,
    the demo trajectories); beside them, not as baselines, the paper's geodesic on the LSML
    tangent model ``manifold`` (:data:`PAPER_GEODESIC`) and the chart's straight task line;
    last, Drake's trajectory optimisation (seconds per query) on the first
    ``kinematic_trajopt_queries`` queries of each kind only (0: left out)."""
    # A goal the chart's correction cannot meet is kept, not raised: the comparison records
    # its task error (goal error column) instead of losing the whole run.
    chart = SensitivityChart(skill.task_map, on_failure="keep", random_state=seed)
    chart.fit(train, demo_sensitivities(skill, train))
    baselines, left_out = learnt_baselines(skill, manifold.model, train, rows, seed)
    if left_out:
        raise InputError(f"the arm comparison needs every baseline: {left_out}")
    paper = GeodesicPlanner(manifold.model, n_via=n_via)
    methods = [chart_geodesic_method(chart, n_via, PLANNER)]
    methods += [baseline_method(b, n_via) for b in baselines]
    methods += [
        Method(
            PAPER_GEODESIC,
            lambda q0, q1: paper.plan(q0, q1).path,
            None,
            True,
            {"planner": "GeodesicPlanner on the LSML tangent model"},
            candidate=True,
        ),
        replace(baseline_method(chart, n_via), candidate=True),
    ]
    if kinematic_trajopt_queries > 0:
        trajopt = KinematicTrajOptBaseline(
            skill.joint_lower, skill.joint_upper, stationarity_constraint(skill.q_c)
        ).fit()
        methods.append(baseline_method(trajopt, n_via, kinematic_trajopt_queries))
    return methods


def compare_arm(
    settings: ArmSettings,
    demos: DemoSet | None = None,
    kinematic_trajopt_queries: int = 2,
    show_progress: bool = False,
) -> dict:
    """Learn (demos generated unless given), fit the baselines, compare on
    ``settings.trials`` × ``settings.trajectories`` queries per kind; JSON-ready result with
    the per-method table, the bars and the regression's selection."""
    settings.check()
    skill = settings.skill()
    demos = demos if demos is not None else generate_demos(settings, show_progress=False)
    manifold, _ = learn(demos, settings)
    train = demos.subsample(settings.n_train, settings.seed)
    methods = arm_methods(
        skill, manifold, train, demos, settings.n_via, settings.seed, kinematic_trajopt_queries
    )
    summary = compare_on_queries(
        skill, methods, evaluation_settings(settings), show_progress=show_progress
    )
    summary.update(
        skill="three_link_arm",
        n_via=settings.n_via,
        n_train=settings.n_train,
        units={"rmse": "rad", "goal_task_error": "m", "violation": "rad"},
    )
    return summary
