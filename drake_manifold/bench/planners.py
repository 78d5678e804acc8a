"""The planners against the regression and the warm optimiser, in one run on the same queries.

Every row times the call a user makes (input checks included) and, on the same query, the
regression (:class:`~drake_manifold.baselines.models.RegressionBaseline`, scipy's RBF regression
of ``q*(x)`` fitted on the same demo poses, asked for the planner's own task points) and the
optimiser (each via point of the planner's path solved, warm-started along it; the whole
``solve`` calls, :attr:`~drake_manifold.evaluation.protocol.PathOptimality.optimiser_call_time_s`).
The ratios are medians of the per-query ratios.

- :func:`bench_arm`: the chart geodesic (the default planner) and the paper's LSML geodesic,
  30 via points, on the §3.1 interpolation and extrapolation queries.
- :func:`bench_humanoid`: random KHR-1HV steps of the default step planner: each phase and
  the whole step (both phases; the regression's time is the sum over the phases), the swing
  in geodesic mode, and the reactive re-plan of the rest of a swing from mid-swing.
"""

from __future__ import annotations

import time
import warnings

import numpy as np

from drake_manifold.bench.rows import BenchRow, check, median_ratio
from drake_manifold.evaluation.bars import (
    ARM_BARS,
    ARM_QUICK_BARS,
    HUMANOID_BARS,
    HUMANOID_QUICK_BARS,
)
from drake_manifold.evaluation.protocol import path_optimality
from drake_manifold.evaluation.queries import query_end_poses, query_goals
from drake_manifold.planning.manifold import OutsideSupportWarning
from drake_manifold.utils.progress import progress as progress_bar


def _timed(call, *args):
    start = time.perf_counter()
    out = call(*args)
    return out, time.perf_counter() - start


class _Samples:
    """Per-query times of one row (planner, regression, optimiser) and its RMSEs by kind."""

    def __init__(self):
        self.planner, self.regression, self.optimiser = [], [], []
        self.rmse: dict[str, list[float]] = {}

    def add(self, planner: float, regression: float, optimiser: float, rmse: float, kind: str):
        self.planner.append(planner)
        self.regression.append(regression)
        self.optimiser.append(optimiser)
        self.rmse.setdefault(kind, []).append(rmse)

    def rmse_mean(self, kind: str | None = None) -> float:
        values = self.rmse.get(kind, []) if kind else [v for vs in self.rmse.values() for v in vs]
        return float(np.mean(values)) if values else float("nan")

    def row(self, name: str, unit: str, checks: dict, rmse: float | None = None, notes=""):
        return BenchRow(
            name,
            float(np.median(self.planner)),
            float(np.median(self.optimiser)),
            self.speedup,
            self.rmse_mean() if rmse is None else rmse,
            unit,
            checks,
            notes,
            regression_median_s=float(np.median(self.regression)),
            regression_ratio=self.regression_ratio,
        )

    @property
    def speedup(self) -> float:
        return median_ratio(self.optimiser, self.planner)

    @property
    def regression_ratio(self) -> float:
        return median_ratio(self.planner, self.regression)


def _arm_setup(quick: bool, seed: int, progress: bool):
    """The arm's skill, settings, planners (by row name) and regression, as a user builds
    them: demos, the LSML manifold, the sensitivity chart and the regression, all on the
    same ``n_train`` demo poses."""
    from drake_manifold.arm.experiment import ArmSettings, generate_demos, learn
    from drake_manifold.baselines.models import RegressionBaseline
    from drake_manifold.learning.chart import SensitivityChart
    from drake_manifold.learning.sensitivities import demo_sensitivities
    from drake_manifold.planning.chart_geodesic import ChartGeodesicPlanner

    settings = ArmSettings(seed=seed)
    if quick:
        settings.grid_points, settings.trials, settings.trajectories = 20, 1, 10
        settings.n_rbf_grid, settings.reg_grid, settings.rbf_scale_grid = (20,), (1e-3,), (8.0,)
    skill = settings.skill()
    demos = generate_demos(settings, show_progress=progress)
    manifold, _ = learn(demos, settings)
    train = demos.subsample(settings.n_train, settings.seed)
    chart = SensitivityChart(skill.task_map, on_failure="keep", random_state=seed)
    chart.fit(train, demo_sensitivities(skill, train))
    regression = RegressionBaseline(skill.task_map, random_state=seed).fit(train)
    chart_planner = ChartGeodesicPlanner(chart, n_via=settings.n_via)
    planners = {
        f"arm chart geodesic ({settings.n_via} via)": chart_planner.plan,
        f"arm LSML geodesic ({settings.n_via} via)": manifold.plan,
    }
    return skill, settings, planners, regression


def bench_arm(quick: bool = False, seed: int = 0, progress: bool = False) -> list[BenchRow]:
    """The arm's chart geodesic (the default planner) and LSML geodesic (the paper's), 30
    via points each, against the regression on the same 30 task points and the warm
    optimiser on the same path, on the §3.1 queries (quick: 1 trial of 10 queries per kind,
    a coarser demo grid). RMSE: Euclidean per via point (rad), interpolation queries; the
    bars: interpolation and extrapolation RMSE and the speed-up. The time ratio to the
    regression has no bar here (``bench --baselines`` has one, against the regression's
    whole pose-to-pose call); ``--compare`` fails when it grows."""
    from drake_manifold.arm.experiment import evaluation_settings

    skill, settings, planners, regression = _arm_setup(quick, seed, progress)
    evaluation = evaluation_settings(settings)
    samples = {name: _Samples() for name in planners}
    jobs = [
        (kind, goals)
        for kind in ("interp", "extrap")
        for trial in range(settings.trials)
        for goals in query_goals(skill, evaluation, trial, kind)
    ]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OutsideSupportWarning)  # extrapolation: expected
        for kind, (x_start, x_end) in progress_bar(jobs, "bench arm", enabled=progress):
            q_start, q_end = query_end_poses(skill, x_start, x_end)
            for name, plan in planners.items():
                result, planner_time = _timed(plan, q_start, q_end)
                task_points = skill.task_map(result.path)
                _, regression_time = _timed(regression.plan_goals, task_points)
                truth = path_optimality(skill, result.path, q_init=q_start, cold=False)
                samples[name].add(
                    planner_time, regression_time, truth.optimiser_call_time_s, truth.rmse, kind
                )
    bars = ARM_QUICK_BARS if quick else ARM_BARS
    rows = []
    for name, s in samples.items():
        checks = {
            "interp_rmse_mean": check(s.rmse_mean("interp"), bars["interp_rmse_mean"], False),
            "extrap_rmse_mean": check(s.rmse_mean("extrap"), bars["extrap_rmse_mean"], False),
            "speedup_median": check(s.speedup, bars["speedup_median"], True),
        }
        notes = f"extrapolation RMSE {s.rmse_mean('extrap'):.2e} rad"
        rows.append(s.row(name, "rad", checks, rmse=s.rmse_mean("interp"), notes=notes))
    return rows


# --- the humanoid -------------------------------------------------------------------------


def _humanoid_setup(seed: int):
    """The default step planner, the same planner in geodesic swing mode (the same charts),
    the phase skills by (phase, stance) and a regression per phase on the shipped demos."""
    from drake_manifold.baselines.models import RegressionBaseline
    from drake_manifold.humanoid.planning.step_planner import StepPlanner
    from drake_manifold.humanoid.shipped import load_default_demos
    from drake_manifold.humanoid.skills.programs import SwingSkill, WeightShiftSkill

    planner = StepPlanner.default()
    geodesic = StepPlanner.default(swing_mode="geodesic", charts=planner.charts)
    kinds = {"swing": SwingSkill, "weight_shift": WeightShiftSkill}
    skills = {(k, st): cls(st) for k, cls in kinds.items() for st in ("left", "right")}
    demos = load_default_demos()
    regressions = {
        k: RegressionBaseline(skills[k, "left"].task_map, random_state=seed).fit(demos[k])
        for k in kinds
    }
    return planner, geodesic, skills, regressions


def _regression_time(regression, task: np.ndarray, right: bool, kind: str) -> float:
    """The regression's time for the task points of a ``kind`` phase (stance frame; a right
    stance's are mirrored into the left-stance frame the demos are in, y and yaw, as the
    planner does)."""
    from drake_manifold.humanoid.skills.task_space import mirror_task

    goals = mirror_task(task, kind) if right else task
    return _timed(regression.plan_goals, goals)[1]


def _com_margin(skill, path: np.ndarray, task: np.ndarray) -> float:
    return min(skill.check_constraints(q, x)["com_support_margin_m"] for q, x in zip(path, task))


def bench_humanoid(quick: bool = False, seed: int = 1, progress: bool = False) -> list[BenchRow]:
    """Random KHR-1HV steps (quick: 4, else 50; seed ``seed``) planned by the default step
    planner (chart mode): per phase and for the whole step (the ``plan_step`` call; the
    regression per phase, summed; the optimiser on both phases), the swing in geodesic
    mode, and the reactive re-plan of the rest of the swing (``replan_swing``) from the
    planned mid-swing pose to the same target. RMSE per joint (deg) against the warm
    optimiser; the bars: each phase's RMSE, the foothold error, the CoM margin and the
    whole step's speed-up."""
    from drake_manifold.humanoid.experiment.protocol import HumanoidSettings, step_queries
    from drake_manifold.humanoid.planning.reactive import replan_swing, replan_via_points

    planner, geodesic, skills, regressions = _humanoid_setup(seed)
    trials = 4 if quick else 50
    queries = step_queries(planner, HumanoidSettings(eval_seed=seed), trials)
    names = ("weight_shift", "swing", "step", "geodesic swing", "re-plan")
    samples = {name: _Samples() for name in names}
    footholds, margins = [], []

    def truth(skill, path):
        opt = path_optimality(skill, path, cold=False)
        return opt.optimiser_call_time_s, float(np.degrees(opt.rmse_per_joint))

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OutsideSupportWarning)
        for query in progress_bar(queries, "bench humanoid", enabled=progress):
            stance, target = query["stance"], query["target"]
            right = stance == "right"
            q_start = planner.initial_pose(stance, query["start"], 0.0)
            plan, step_time = _timed(planner.plan_step, q_start, stance, target)
            step = [0.0, 0.0, 0.0]  # regression, optimiser, worst RMSE
            for phase in plan.phases:
                skill = skills[phase.name, stance]
                regression = _regression_time(
                    regressions[phase.name], phase.task, right, phase.name
                )
                optimiser, rmse = truth(skill, phase.path)
                samples[phase.name].add(phase.planner_time_s, regression, optimiser, rmse, "")
                step = [step[0] + regression, step[1] + optimiser, max(step[2], rmse)]
                margins.append(_com_margin(skill, phase.path, phase.task))
            samples["step"].add(step_time, *step, "")
            final = skills["swing", stance].task_map(plan.final_pose)
            footholds.append(float(np.linalg.norm(final[:3] - [target[0], target[1], 0.0])))

            swing = geodesic.plan_step(q_start, stance, target).swing
            regression = _regression_time(regressions["swing"], swing.task, right, "swing")
            optimiser, rmse = truth(skills["swing", stance], swing.path)
            samples["geodesic swing"].add(swing.planner_time_s, regression, optimiser, rmse, "")

            q_mid = plan.swing.path[len(plan.swing.path) // 2]
            # With the via points the planner system gives the half of the swing left.
            n_via = replan_via_points(planner.n_via, 0.5)
            replan, replan_time = _timed(replan_swing, planner, q_mid, stance, target, n_via)
            regression = _regression_time(regressions["swing"], replan.task, right, "swing")
            optimiser, rmse = truth(skills["swing", stance], replan.path)
            samples["re-plan"].add(replan_time, regression, optimiser, rmse, "")
    bars = HUMANOID_QUICK_BARS if quick else HUMANOID_BARS

    def rmse_bar(name: str, key: str) -> dict:
        return {key: check(samples[name].rmse_mean(), bars[key], False)}

    step_checks = {
        "foothold_error_m_max": check(max(footholds), bars["foothold_error_m_max"], False),
        "com_margin_m_min": check(min(margins), bars["com_margin_m_min"], True),
        "speedup_median": check(samples["step"].speedup, bars["speedup_median"], True),
    }
    worst = max(samples["swing"].rmse_mean(), samples["weight_shift"].rmse_mean())
    return [
        samples["swing"].row(
            "KHR-1HV swing phase", "deg", rmse_bar("swing", "swing_rmse_deg_mean")
        ),
        samples["weight_shift"].row(
            "KHR-1HV weight shift phase",
            "deg",
            rmse_bar("weight_shift", "weight_shift_rmse_deg_mean"),
        ),
        samples["step"].row(
            "KHR-1HV whole step",
            "deg",
            step_checks,
            rmse=worst,
            notes=f"{trials} steps, footholds within {max(footholds) * 1e3:.3f} mm, "
            f"CoM margin >= {min(margins) * 1e3:.1f} mm",
        ),
        samples["geodesic swing"].row(
            "KHR-1HV swing phase, geodesic mode",
            "deg",
            rmse_bar("geodesic swing", "swing_rmse_deg_mean"),
        ),
        samples["re-plan"].row(
            "KHR-1HV reactive swing re-plan",
            "deg",
            rmse_bar("re-plan", "swing_rmse_deg_mean"),
            notes="the rest of the swing from the planned mid-swing pose, to the same target, "
            "on the via points the planner system takes for the half left",
        ),
    ]
