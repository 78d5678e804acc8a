"""The step planner against the baselines, on the same random steps (both phases, whole steps).

Every baseline is fitted on the shipped left-stance demos of each phase (the demos the
shipped manifolds were learnt from); right-stance queries are mirrored, as the planner
does. Each step is planned by the
:class:`~drake_manifold.humanoid.planning.StepPlanner` first; then, on the planner's own
task path of each phase (the same via-point goals), the goal models
(:class:`~drake_manifold.RegressionBaseline`, :class:`~drake_manifold.NearestDemoBaseline`)
give a pose per via point, and the pose-to-pose models
(:class:`~drake_manifold.LinearJointBaseline`, :class:`~drake_manifold.ProMPBaseline`) a path
between the planner's end poses of the phase. Every path is compared with the optimiser at
every via point (per-joint RMSE in degrees, docs/DESIGN.md §3), and with the phase skill's
constraints at the via-point goals.

The candidate planner :class:`~drake_manifold.humanoid.planning.phase_chart.PhaseChart` (a
sensitivity chart per phase, fitted on the same demos and their optimiser sensitivities
``dq*/dx``, :mod:`~drake_manifold.humanoid.skills.sensitivities`) answers the same via-point goals;
it is reported beside the planner with its own bars (``candidate_bars``), not as a rival.

Queries: ``"interp"`` steps have both footholds uniform in the learnt footholds box of the
stance; ``"extrap"`` steps both in the band up to :data:`EXTRAPOLATION_BAND_M` outside it
(the planner refuses beyond 10 mm).
"""

from __future__ import annotations

import time
import warnings

import numpy as np

from drake_manifold.baselines.comparison import PLANNER, planner_bars, summarise_methods
from drake_manifold.baselines.models import (
    LinearJointBaseline,
    NearestDemoBaseline,
    ProMPBaseline,
    RegressionBaseline,
    learnt_tangent_map,
)
from drake_manifold.errors import InputError, OptimiserFailure, UnreachableGoalError
from drake_manifold.evaluation.protocol import path_optimality
from drake_manifold.humanoid.experiment.protocol import PHASES
from drake_manifold.humanoid.planning.phase_chart import phase_chart, shipped_chart_parameters
from drake_manifold.humanoid.planning.step_planner import StepPlanner
from drake_manifold.humanoid.robot.model import mirror_pose
from drake_manifold.humanoid.shipped import load_default_demos, load_default_sensitivities
from drake_manifold.humanoid.skills.programs import (
    SwingSkill,
    WeightShiftSkill,
    constraint_violations,
)
from drake_manifold.humanoid.skills.sensitivities import PhaseSensitivities
from drake_manifold.humanoid.skills.task_space import YAW_LENGTH_M, mirror_task
from drake_manifold.planning.manifold import OutsideSupportWarning
from drake_manifold.skills.demos import DemoSet
from drake_manifold.skills.skill import TaskRegion
from drake_manifold.utils.progress import progress

#: Extrapolation queries: footholds at most this far outside the learnt box (m).
EXTRAPOLATION_BAND_M = 0.008
_SKILLS = {"swing": SwingSkill, "weight_shift": WeightShiftSkill}
#: Metres per unit of each foothold coordinate (dx, dy, yaw), for the extrapolation band.
_FOOTHOLD_METRES = np.array([1.0, 1.0, YAW_LENGTH_M])


def phase_baselines(kind: str, demos: DemoSet, planner: StepPlanner, seed: int = 0) -> list:
    """The baselines of one phase, fitted on its left-stance demos."""
    skill = _SKILLS[kind]("left")
    manifold = planner.swing_manifold if kind == "swing" else planner.weight_shift_manifold
    tangent = learnt_tangent_map(manifold.model, skill.task_jacobian)
    return [
        RegressionBaseline(skill.task_map, random_state=seed).fit(demos),
        NearestDemoBaseline(skill.task_map, skill.task_jacobian).fit(demos),
        NearestDemoBaseline(skill.task_map, tangent_map=tangent, correction="tangent").fit(demos),
        LinearJointBaseline().fit(demos),
        ProMPBaseline().fit(demos),
    ]


def phase_candidates(
    kind: str,
    demos: DemoSet,
    sensitivities: PhaseSensitivities,
    seed: int = 0,
    chart_parameters: dict | None = None,
) -> list:
    """The candidate planners of one phase: its sensitivity chart, fitted at
    ``chart_parameters`` (``shape`` and ``axis_scales``; default the shipped chart's,
    :func:`~drake_manifold.humanoid.planning.phase_chart.shipped_chart_parameters`: one
    fit, where the selection takes 10-20 minutes a phase). A goal the chart's correction
    cannot meet is kept (the goal error column shows it), not raised."""
    parameters = chart_parameters or shipped_chart_parameters(kind)
    return [
        phase_chart(kind, demos, sensitivities, random_state=seed, on_failure="keep", **parameters)
    ]


def step_goals(
    planner: StepPlanner, kind: str, trials: int, seed: int
) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """``trials`` steps ``(stance, start, target)``, stances alternating from the left."""
    rng = np.random.default_rng([seed, 0 if kind == "interp" else 1])
    out = []
    for k in range(trials):
        stance = "left" if k % 2 == 0 else "right"
        box = planner.footholds_range(stance)
        if kind == "interp":
            start, target = box.sample(rng, 2)
        elif kind == "extrap":
            # The band in metres, the yaw counted by the toe's motion (as the planner's
            # foothold checks count it).
            scaled = TaskRegion(box.lower * _FOOTHOLD_METRES, box.upper * _FOOTHOLD_METRES)
            band = scaled.sample_band(rng, 40, EXTRAPOLATION_BAND_M)
            band = band[scaled.distance(band) <= EXTRAPOLATION_BAND_M] / _FOOTHOLD_METRES
            start, target = band[:2]
        else:
            raise InputError(f"query kind must be 'interp' or 'extrap', got {kind!r}")
        out.append((stance, start, target))
    return out


def _violation_along(skill, path: np.ndarray, goals: np.ndarray) -> float:
    return max(
        constraint_violations(skill.check_constraints(q, x))[0]
        for q, x in zip(path, goals, strict=True)
    )


def _baseline_phase_path(baseline, phase, right: bool) -> tuple[np.ndarray, float, bool]:
    """The baseline's path for one planned phase (stance frame) and its time."""
    goals = mirror_task(phase.task, phase.name) if right else phase.task
    ends = mirror_pose(phase.path[[0, -1]]) if right else phase.path[[0, -1]]
    start = time.perf_counter()
    if "goals" in baseline.answers:
        path = baseline.plan_goals(goals)
    else:
        path = baseline.plan_path(ends[0], ends[1], len(phase.path))
    elapsed = time.perf_counter() - start
    return (mirror_pose(path) if right else path), elapsed, "goals" in baseline.answers


def compare_humanoid(
    trials: int = 10,
    seed: int = 1,
    planner: StepPlanner | None = None,
    demos: dict[str, DemoSet] | None = None,
    kinds: tuple[str, ...] = ("interp", "extrap"),
    show_progress: bool = False,
    sensitivities: dict[str, PhaseSensitivities] | None = None,
    candidates: bool = True,
) -> dict:
    """Plan ``trials`` steps per query kind with the planner (default: the shipped one) and
    every baseline (and, with ``candidates``, the candidate planners of
    :func:`phase_candidates`, on ``sensitivities`` of the demos; default: the shipped
    ones); JSON-ready per-phase and whole-step tables, the bars and the candidates' bars."""
    planner = planner or StepPlanner.default()
    demos = demos or load_default_demos()
    baselines = {kind: phase_baselines(kind, demos[kind], planner, seed) for kind in PHASES}
    if candidates:
        sensitivities = sensitivities or load_default_sensitivities(demos)
        for kind in PHASES:
            baselines[kind] += phase_candidates(kind, demos[kind], sensitivities[kind], seed)
    names = [PLANNER] + [b.name for b in baselines["swing"]]
    skills = {(kind, st): _SKILLS[kind](st) for kind in PHASES for st in ("left", "right")}
    rows = {kind: {q: [] for q in kinds} for kind in (*PHASES, "step")}
    skipped: list[dict] = []
    jobs = [(q, k, g) for q in kinds for k, g in enumerate(step_goals(planner, q, trials, seed))]
    for query_kind, k, (stance, start_foothold, target) in progress(
        jobs, "humanoid baselines", enabled=show_progress
    ):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", OutsideSupportWarning)
            q_start = planner.initial_pose(stance, start_foothold, 0.0)
            plan = planner.plan_step(q_start, stance, target)
        right = stance == "right"
        try:
            truth = {
                phase.name: path_optimality(
                    skills[phase.name, stance], phase.path, q_init=phase.path[0], cold=False
                )
                for phase in plan.phases
            }
        except (OptimiserFailure, UnreachableGoalError) as exc:
            # No ground truth for the planner's own path (the optimiser fails beyond the
            # region): the step is left out for every method, and counted.
            skipped.append({"kind": query_kind, "query": k, "reason": str(exc)})
            continue
        step = {name: {"time_s": 0.0, "rmse_deg": 0.0, "violation": 0.0} for name in names}
        step[PLANNER]["time_s"] = plan.planner_time_s
        final = {}
        for phase in plan.phases:
            skill = skills[phase.name, stance]
            candidates = [(PLANNER, phase.path, phase.planner_time_s, True)]
            for baseline in baselines[phase.name]:
                path, elapsed, goals = _baseline_phase_path(baseline, phase, right)
                candidates.append((baseline.name, path, elapsed, goals))
            for index, (name, path, elapsed, goals) in enumerate(candidates):
                task_error = np.linalg.norm(skill.task_map(path) - phase.task, axis=1)
                row = {
                    "method": name,
                    "query": k,
                    "rmse": None,
                    "rmse_deg": None,
                    "time_s": elapsed,
                    "goal_task_error": float(task_error.max()) if goals else None,
                    "violation": _violation_along(skill, path, phase.task),
                }
                try:
                    opt = (
                        truth[phase.name]
                        if index == 0
                        else path_optimality(skill, path, q_init=phase.path[0], cold=False)
                    )
                    row.update(rmse=opt.rmse, rmse_deg=float(np.degrees(opt.rmse_per_joint)))
                except (OptimiserFailure, UnreachableGoalError) as exc:
                    row["ground_truth_failure"] = str(exc)  # no ground truth: not averaged
                if index == 0:
                    row["optimiser_time_s"] = opt.optimiser_time_s
                    row["optimiser_cold_time_s"] = None
                rows[phase.name][query_kind].append(row)
                if name != PLANNER:
                    step[name]["time_s"] += elapsed
                if row["rmse_deg"] is None or step[name]["rmse_deg"] is None:
                    step[name]["rmse_deg"] = None
                else:
                    step[name]["rmse_deg"] = max(step[name]["rmse_deg"], row["rmse_deg"])
                step[name]["violation"] = max(step[name]["violation"], row["violation"])
                if phase.name == "swing":
                    final[name] = path[-1]
        for name in names:
            foothold = skills["swing", stance].task_map(final[name])
            rows["step"][query_kind].append(
                {
                    "method": name,
                    "query": k,
                    **step[name],
                    "goal_task_error": float(
                        np.linalg.norm(foothold - [target[0], target[1], 0.0, target[2]])
                    ),
                }
            )
    if not all(rows["step"][q] for q in kinds):
        raise InputError(f"no step of some query kind had a ground truth: {skipped}")
    result = _summarise(rows, names, baselines, trials, seed, kinds)
    result["skipped_steps"] = skipped
    return result


def _summarise(rows, names, baselines, trials, seed, kinds) -> dict:
    learnt = {PLANNER: True} | {b.name: b.learnt for b in baselines["swing"]}
    candidates = {b.name for b in baselines["swing"] if getattr(b, "candidate", False)}
    details = {
        kind: {b.name: b.describe() for b in baselines[kind] if hasattr(b, "describe")}
        for kind in PHASES
    }

    class _M:  # the (name, learnt, details) summarise_methods reads
        def __init__(self, name, kind):
            self.name, self.learnt = name, learnt[name]
            self.candidate = name in candidates
            self.details = details.get(kind, {}).get(name, {})

    out: dict = {"skill": "khr1hv", "trials": trials, "seed": seed, "phases": {}}
    for kind in (*PHASES, "step"):
        methods = [_M(n, kind) for n in names]
        if kind == "step":
            summary = _summarise_step(rows["step"], methods)
        else:
            summary = summarise_methods(rows[kind], methods, rmse_key="rmse_deg")
            summary["bars"] = planner_bars(summary, kinds)
            summary["candidate_bars"] = {
                name: planner_bars(summary, kinds, planner=name) for name in sorted(candidates)
            }
        out["phases"][kind] = summary
    out["units"] = {
        "rmse": "deg (per joint)",
        "goal_task_error": "m (phases: largest task error at the via-point goals; step: "
        "foothold error)",
        "violation": "largest constraint violation along the path (m or rad)",
    }
    return out


def _summarise_step(rows: dict[str, list[dict]], methods) -> dict:
    """Whole steps: time median (both phases), worst per-joint RMSE, foothold error."""
    table = {}
    every = [r for kind in rows for r in rows[kind]]
    for method in methods:
        mine = [r for r in every if r["method"] == method.name]
        entry = {"learnt": method.learnt, "candidate": method.candidate}
        for kind in rows:
            values = [
                r["rmse_deg"]
                for r in rows[kind]
                if r["method"] == method.name and r["rmse_deg"] is not None
            ]
            entry[f"{kind}_rmse_mean"] = float(np.mean(values)) if values else None
            entry[f"{kind}_rmse_max"] = float(np.max(values)) if values else None
        entry["ground_truth_failures"] = sum(r["rmse_deg"] is None for r in mine)
        entry["time_median_s"] = float(np.median([r["time_s"] for r in mine]))
        entry["goal_task_error_max"] = float(np.max([r["goal_task_error"] for r in mine]))
        entry["violation_max"] = float(np.max([r["violation"] for r in mine]))
        table[method.name] = entry
    regression = [r["time_s"] for r in every if r["method"] == "rbf regression"]
    for method in methods:
        mine = [r["time_s"] for r in every if r["method"] == method.name]
        table[method.name]["time_ratio_to_regression"] = float(
            np.median(np.array(mine) / np.array(regression))
        )
    return {"methods": table}
