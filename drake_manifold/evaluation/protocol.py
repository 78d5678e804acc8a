"""Accuracy and time of planned paths against the skill's optimiser (docs/DESIGN.md §3).

*Optimality RMSE* of a path ``{q_i}``: with ``q*_i = optimiser(f(q_i))``,
``sqrt(mean_i ||q_i - q*_i||^2)`` (Euclidean per via point, radians), and the per-joint
RMSE ``sqrt(mean_{i,j} (q_ij - q*_ij)^2)``. *Optimiser time for a trajectory*: solving at
every via point, warm-started from the previous one; cold starts (from the skill's default
guess) are timed too. The optimiser time counts only the solvers' own ``Solve`` calls
(:attr:`~drake_manifold.skills.skill.OptimalPose.solver_time_s`), not this library's input and
constraint checks around them, so that speed-ups are not flattered; the whole calls are
timed as well (``*_call_time_s``). Planner and optimiser always run in the same process on
the same queries.
"""

from __future__ import annotations

import time
import uuid
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drake_manifold.errors import (
    DataFileError,
    InputError,
    OptimiserFailure,
    UnreachableGoalError,
)
from drake_manifold.evaluation.queries import (
    QUERY_KINDS,
    EvaluationSettings,
    query_end_poses,
    query_goals,
)
from drake_manifold.io.files import load_npz, read_json_object, save_npz, sha256_of, write_json
from drake_manifold.io.provenance import machine_load
from drake_manifold.planning.creases.manifold import CreasedManifold
from drake_manifold.planning.geodesic import GeodesicPlanner, GeodesicResult
from drake_manifold.planning.manifold import LSML_PLANNER, OutsideSupportWarning
from drake_manifold.skills.constraints import path_violation
from drake_manifold.skills.skill import Skill, check_skill_outputs
from drake_manifold.utils.progress import progress


@dataclass
class PathOptimality:
    """A planned path compared with the optimiser at each of its via points.

    ``optimal``: ``(n, D)`` optimiser poses ``q*_i`` (warm-started chain), radians.
    ``rmse``: Euclidean RMSE over via points (radians); ``rmse_per_joint``: over all entries.
    ``optimiser_time_s``/``optimiser_cold_time_s``: total time inside the solvers over the via
    points (warm/cold); ``optimiser_call_time_s``: the whole warm ``solve`` calls.
    ``cold_mismatch``: largest ``||q*_warm - q*_cold||``, a check that both reach one branch.
    """

    optimal: np.ndarray
    rmse: float
    rmse_per_joint: float
    max_error: float
    optimiser_time_s: float
    optimiser_cold_time_s: float
    cold_mismatch: float
    optimiser_call_time_s: float


def path_optimality(
    skill: Skill, path: np.ndarray, q_init: np.ndarray | None = None, cold: bool = True
) -> PathOptimality:
    """Solve the optimiser at ``f(q_i)`` for every via point of ``path`` (``(n, D)``).

    Raises :class:`OptimiserFailure` naming the goal when any solve fails: a failed ground
    truth must not be averaged away.
    """
    goals = skill.task_map(path)
    start = time.perf_counter()
    warm = skill.solve_path(goals, q_init=path[0] if q_init is None else q_init)
    call_time = time.perf_counter() - start
    _raise_first_failure(warm)
    warm_time = _solver_time(warm)
    optimal = np.array([r.q for r in warm])
    cold_time, mismatch = float("nan"), float("nan")
    if cold:
        cold_results = skill.solve_path(goals, warm_start=False)
        _raise_first_failure(cold_results)
        cold_time = _solver_time(cold_results)
        cold_q = np.array([r.q for r in cold_results])
        mismatch = float(np.max(np.linalg.norm(cold_q - optimal, axis=1)))
    error = path - optimal
    per_point = np.linalg.norm(error, axis=1)
    return PathOptimality(
        optimal=optimal,
        rmse=float(np.sqrt(np.mean(per_point**2))),
        rmse_per_joint=float(np.sqrt(np.mean(error**2))),
        max_error=float(per_point.max()),
        optimiser_time_s=warm_time,
        optimiser_cold_time_s=cold_time,
        cold_mismatch=mismatch,
        optimiser_call_time_s=call_time,
    )


def _solver_time(results) -> float:
    return float(sum(r.solver_time_s for r in results))


def _raise_first_failure(results) -> None:
    for index, result in enumerate(results):
        if not result.success:
            raise OptimiserFailure(
                f"ground-truth optimiser failed at via point {index}, goal "
                f"{np.array2string(result.goal, precision=5)}: {result.status}",
                goal=result.goal,
                status=result.status,
            )


#: Kind and version of the ``.npz`` of planned paths that goes beside every report (its
#: metadata also records the ``report_id`` of its JSON: an added entry, readers of version 1
#: read it unchanged; the link is checked from the JSON's side).
PLANNED_PATHS_KIND = "planned_paths"
PLANNED_PATHS_VERSION = 1
#: The version of an evaluation report's JSON (its ``evaluation_report_version``). Version 2
#: records its kind (``report_kind``) and its paths file's SHA-256 (``paths_file``); reports
#: without that link (version 1) are refused: their paths cannot be shown to be theirs.
EVALUATION_REPORT_VERSION = 2
#: The ``report_kind`` of a report of :func:`evaluate_manifold` (any skill, the arm's).
SKILL_EVALUATION = "skill_evaluation"


def report_paths_file(json_path) -> Path:
    """The ``.npz`` of planned paths that belongs to the report ``json_path``: beside it,
    with the same stem (``r.json`` -> ``r.npz``)."""
    return Path(json_path).with_suffix(".npz")


def write_report(
    report: dict,
    paths: dict[str, np.ndarray],
    json_path,
    metadata: dict | None = None,
    kind: str = SKILL_EVALUATION,
) -> tuple[Path, Path]:
    """Write an evaluation report (JSON) and its ``.npz`` of planned paths as one set.

    The paths go first (atomically, tagged with a new ``report_id``), then the JSON
    (atomically), which records ``kind`` (``report_kind``), the id and the paths file's
    SHA-256 (``paths_file``). A failure between the two writes (a full disk, a kill) leaves
    a JSON that does not match the new paths file, which :func:`load_report` refuses.
    Returns ``(json_path, npz_path)``; raises :class:`InputError` when ``json_path`` ends in
    ``.npz`` (the report and its paths would be one file).
    """
    json_path = Path(json_path)
    npz_path = report_paths_file(json_path)
    if npz_path == json_path:
        raise InputError(
            f"a report cannot be named {json_path}: its paths go to {npz_path}; name it .json"
        )
    report_id = uuid.uuid4().hex
    npz = save_npz(
        npz_path,
        PLANNED_PATHS_KIND,
        PLANNED_PATHS_VERSION,
        paths,
        {"settings": report.get("settings", {}), **(metadata or {}), "report_id": report_id},
    )
    link = {"name": npz.name, "sha256": sha256_of(npz), "report_id": report_id}
    payload = {
        **report,
        "evaluation_report_version": EVALUATION_REPORT_VERSION,
        "report_kind": kind,
        "paths_file": link,
    }
    return write_json(json_path, payload), npz


def load_report(
    json_path,
    report_keys=(),
    path_keys=(),
    what: str = "evaluation report",
    kind: str | None = None,
    skill: str | None = None,
    joint_dim: int | None = None,
) -> tuple[dict, dict[str, np.ndarray]]:
    """Read a report written by :func:`write_report`: ``(report, paths)``, checked to be one
    set (the paths file's SHA-256 is the one the JSON records).

    ``kind`` (``report_kind``) and ``skill`` (the report's ``skill``): what the caller draws;
    a report of another kind or skill is a :class:`DataFileError` naming the file and
    ``what`` was expected. So is a report without ``report_keys``, paths without
    ``path_keys``, or (with ``joint_dim``) ``path_keys`` arrays whose last axis is not
    ``joint_dim`` joints. Reports written before the link existed are refused, as are
    newer formats.
    """
    json_path = Path(json_path)
    report = read_json_object(json_path, "report")
    version = report.get("evaluation_report_version")
    linked = version is not None
    if linked and (not isinstance(version, int) or version > EVALUATION_REPORT_VERSION):
        raise DataFileError(
            f"{json_path}: evaluation report version {version!r} is not supported (this "
            f"library reads version {EVALUATION_REPORT_VERSION}); upgrade drake-manifold"
        )
    if linked and kind is not None and report.get("report_kind") != kind:
        raise DataFileError(
            f"{json_path}: not an {what} (a {report.get('report_kind')!r} report, "
            f"{kind!r} expected)"
        )
    if linked and skill is not None and report.get("skill") != skill:
        raise DataFileError(
            f"{json_path}: not an {what} (a report of skill {report.get('skill')!r}, "
            f"{skill!r} expected)"
        )
    missing = [k for k in report_keys if k not in report]
    if missing:
        raise DataFileError(f"{json_path}: not an {what} (no {', '.join(missing)})")
    npz = report_paths_file(json_path)
    paths, _ = load_npz(npz, PLANNED_PATHS_KIND, PLANNED_PATHS_VERSION)
    _check_report_link(json_path, report, npz)
    missing = [k for k in path_keys if k not in paths]
    if missing:
        raise DataFileError(f"{npz}: not the paths of an {what} (no {', '.join(missing)})")
    for key in path_keys if joint_dim is not None else ():
        shape = paths[key].shape
        if len(shape) < 2 or shape[-1] != joint_dim:
            raise DataFileError(
                f"{npz}: {key} has shape {shape}, not paths of {joint_dim} joints; "
                f"not the paths of an {what}"
            )
    return report, paths


def _check_report_link(json_path: Path, report: dict, npz: Path) -> None:
    """Refuse a report whose paths file is not the one it was written with (by hash: a
    pair renamed together stays one set)."""
    link = report.get("paths_file")
    if report.get("evaluation_report_version") is None or not isinstance(link, dict):
        raise DataFileError(
            f"{json_path}: a report without the link to its paths file (written by an older "
            "drake-manifold, or by hand), so its paths cannot be checked to be its own; "
            "re-run the evaluation"
        )
    if link.get("sha256") != sha256_of(npz):
        raise DataFileError(
            f"{json_path} and {npz} are not one set: {npz.name} is not the paths file this "
            "report was written with (an interrupted or concurrent write, or a file copied "
            "in by hand); re-run the evaluation"
        )


def mean_std(values) -> tuple[float, float]:
    values = np.asarray(values, dtype=float)
    return float(np.mean(values)), float(np.std(values))


# --- the evaluation protocol, for any skill ------------------------------------------------
@dataclass
class QueryResult:
    """One query planned both ways and compared with the optimiser.

    ``pose_path``: geodesic between the optimal start and end poses (the paper's protocol).
    ``goal_path``: from the optimal start pose to the task goal, the end pose found on the
    manifold without the optimiser, then the geodesic to it. Both ``(n_via, D)``, radians.
    """

    pose_path: np.ndarray
    goal_path: np.ndarray
    row: dict


def plan_query(
    skill: Skill,
    planner: GeodesicPlanner,
    x_start: np.ndarray,
    x_end: np.ndarray,
    reach_substeps: int = 5,
    cold: bool = True,
    ends: tuple[np.ndarray, np.ndarray] | None = None,
) -> QueryResult:
    """Plan one start/end query and time the planner and the optimiser on the same paths.

    ``ends``: the optimal poses ``(D,)`` of ``x_start`` and ``x_end`` when already solved
    (another planner's row of the same query); :func:`query_end_poses` otherwise."""
    if ends is None:
        ends = query_end_poses(skill, x_start, x_end)
    q_start, q_end = ends

    start = time.perf_counter()
    geodesic = planner.plan(q_start, q_end)
    pose_time = time.perf_counter() - start

    start = time.perf_counter()
    goal = planner.reach_task_goal(
        q_start, x_end, skill.task_map, skill.task_jacobian, n_substeps=reach_substeps
    )
    to_goal = planner.plan(q_start, goal.pose)
    goal_time = time.perf_counter() - start

    pose_opt = path_optimality(skill, geodesic.path, q_init=q_start, cold=cold)
    goal_opt = path_optimality(skill, to_goal.path, q_init=q_start, cold=False)
    row = {
        "rmse": pose_opt.rmse,
        "planner_time_s": pose_time,
        "planner_inner_time_s": float(geodesic.solve_time_s),
        "optimiser_time_s": pose_opt.optimiser_time_s,
        "optimiser_cold_time_s": pose_opt.optimiser_cold_time_s,
        "optimiser_call_time_s": pose_opt.optimiser_call_time_s,
        "cold_mismatch": pose_opt.cold_mismatch,
        "converged": bool(geodesic.converged),
        "manifold_residual": geodesic.manifold_residual,
        "length": geodesic.length,
        "goal_rmse": goal_opt.rmse,
        "goal_planner_time_s": goal_time,
        "goal_optimiser_time_s": goal_opt.optimiser_time_s,
        "goal_converged": bool(goal.converged and to_goal.converged),
        "goal_task_error": goal.task_error,
        "goal_pose_error": float(np.linalg.norm(goal.pose - q_end)),
    }
    if isinstance(planner, CreasedManifold):
        row["crossings"] = len(geodesic.crossings)
        row["not_converged_reason"] = geodesic.reason
    if callable(getattr(skill, "constraint_margins", None)):
        row["violation"] = path_violation(skill, geodesic.path)
        row["goal_violation"] = path_violation(skill, to_goal.path)
    return QueryResult(geodesic.path, to_goal.path, row)


class ManifoldQueryPlanner:
    """One planner of a :class:`~drake_manifold.planning.manifold.SkillManifold` as
    :func:`plan_query` drives it: ``plan`` is the user's call ``manifold.plan`` (pose checks
    included, so that the time measured around it is the one a user sees; the result's
    ``solve_time_s`` is the inner planner's), ``reach_task_goal`` the user's
    ``manifold.reach``. Results read as :class:`GeodesicResult`; the chart geodesic's have
    ``manifold_residual`` NaN (it plans on the chart, not on the tangent field). Warnings
    pass through: :func:`evaluate_manifold` silences the extrapolation queries'
    :class:`~drake_manifold.planning.manifold.OutsideSupportWarning` around each query, not
    inside the timed calls."""

    def __init__(self, manifold, name: str, n_via: int):
        self.manifold, self.name, self.n_via = manifold, name, int(n_via)
        manifold.planner_for(name, self.n_via)  # built and warmed before any timing

    def plan(self, q_start: np.ndarray, q_end: np.ndarray) -> GeodesicResult:
        result = self.manifold.plan(q_start, q_end, planner=self.name, n_via=self.n_via)
        if isinstance(result, GeodesicResult):
            return result
        return GeodesicResult(
            result.path,
            result.length,
            result.iterations,
            result.converged,
            float("nan"),
            result.solve_time_s,
            result.reason,
        )

    def reach_task_goal(self, q_start, x_goal, task_map, task_jacobian, n_substeps: int = 5):
        extra = {"n_substeps": n_substeps} if self.name == LSML_PLANNER else {}
        return self.manifold.reach(q_start, x_goal, planner=self.name, **extra)


def query_planners(manifold, n_via: int) -> dict[str, ManifoldQueryPlanner]:
    """The manifold's default planner first, then the LSML geodesic beside it (when it is
    not the default): ``{name: ManifoldQueryPlanner}`` with ``n_via`` via points."""
    names = [manifold.default_planner] + [
        name for name in (LSML_PLANNER,) if name != manifold.default_planner
    ]
    return {name: ManifoldQueryPlanner(manifold, name, n_via) for name in names}


#: The per-query entries of a planner beside the default (prefixed with its name).
BESIDE_KEYS = (
    "rmse",
    "planner_time_s",
    "planner_inner_time_s",
    "optimiser_time_s",
    "converged",
    "goal_rmse",
    "goal_planner_time_s",
    "goal_optimiser_time_s",
    "goal_converged",
    "manifold_residual",
)


def plan_query_beside(
    skill: Skill,
    planners: dict,
    x_start: np.ndarray,
    x_end: np.ndarray,
    reach_substeps: int = 5,
    cold: bool = True,
) -> QueryResult:
    """:func:`plan_query` with the first of ``planners`` (the default; its paths and row),
    then with each other one on the same query (warm optimiser only), whose
    :data:`BESIDE_KEYS` join the row as ``"<name>_<key>"``."""
    (first, planner), *others = planners.items()
    result = plan_query(skill, planner, x_start, x_end, reach_substeps, cold)
    ends = (result.pose_path[0], result.pose_path[-1])  # the optimal end poses, kept exactly
    for name, other in others:
        row = plan_query(skill, other, x_start, x_end, reach_substeps, False, ends).row
        result.row.update({f"{name}_{key}": row[key] for key in BESIDE_KEYS})
    return result


def summarise_planners(
    rows: dict[str, list[dict]], planners: dict, descriptions: dict[str, str]
) -> dict:
    """The planners' part of a report: ``planner`` (the default's name), ``planners``
    (what each is, from ``descriptions``), the default's inner planner time beside the headline
    ``planner_time_median_s`` (the whole ``manifold.plan`` call, pose checks included), and
    per planner beside it ``{name: {interp/extrap RMSE means (rad), time medians (s),
    speedup vs the warm optimiser}}``."""
    every = rows["interp"] + rows["extrap"]
    (default, _), *others = planners.items()
    out: dict = {
        "planner": default,
        "planners": {name: descriptions[name] for name in planners},
        "planner_inner_time_median_s": _median(
            [e for e in every if e["converged"]], "planner_inner_time_s"
        ),
        "planner_timing": (
            "planner_time: the whole manifold.plan call (pose checks included); "
            "planner_inner_time: the planner's own solve_time_s"
        ),
    }
    for name, _ in others:
        entry = {}
        for kind in QUERY_KINDS:
            for tag, key in (("", "rmse"), ("task_goal_", "goal_rmse")):
                values = [e[f"{name}_{key}"] for e in rows[kind]]
                entry[f"{tag}{kind}_rmse_mean"] = float(np.mean(values)) if values else None
            entry[f"{kind}_not_converged"] = int(
                sum(not e[f"{name}_converged"] for e in rows[kind])
            )
        timed = [e for e in every if e[f"{name}_converged"]]  # as the default's: converged
        warm = np.array([e[f"{name}_optimiser_time_s"] for e in timed])
        time_s = np.array([e[f"{name}_planner_time_s"] for e in timed])
        entry.update(
            planner_time_median_s=_median(timed, f"{name}_planner_time_s"),
            planner_inner_time_median_s=_median(timed, f"{name}_planner_inner_time_s"),
            task_goal_planner_time_median_s=_median(
                [e for e in every if e[f"{name}_goal_converged"]], f"{name}_goal_planner_time_s"
            ),
            speedup_median=float(np.median(warm / time_s)) if timed else None,
            manifold_residual_max=_finite_max([e[f"{name}_manifold_residual"] for e in every])
            if every
            else None,
        )
        out[name] = entry
    return out


def _median(entries: list[dict], key: str) -> float | None:
    return float(np.median([e[key] for e in entries])) if entries else None


def evaluate_manifold(
    manifold,
    settings: EvaluationSettings | None = None,
    skill: Skill | None = None,
    show_progress: bool = True,
) -> tuple[dict, dict[str, np.ndarray]]:
    """The protocol on a learnt manifold: ``trials`` × ``trajectories`` interpolation and
    extrapolation queries; optimality RMSE; planner and optimiser time in the same run.

    ``skill``: the ground truth (default: the manifold's bound skill). Returns ``(report,
    paths)``: the JSON-ready report (:func:`summarise_queries`) and the path arrays
    ``{interp,extrap}_paths`` and ``{interp,extrap}_goal_paths``, each of shape
    ``(trials, trajectories, n_via, D)`` in radians.

    ``manifold``: a :class:`~drake_manifold.planning.manifold.SkillManifold` or a
    :class:`CreasedManifold` (planned on with its own crease planners, at ``settings.n_via``;
    its report adds :func:`crease_summary`'s keys and each chart's model, and the
    ``"creased-lsml"`` planner beside the default when some face has a sensitivity
    chart). For a skill with ``constraint_margins`` the report holds ``violation_max``
    and ``task_goal_violation_max``, the largest inequality violation along the planned
    paths.

    The paths and the headline (``*_rmse_*``, ``planner_time_median_s``: the whole
    ``manifold.plan`` call, pose checks included) are the manifold's default planner's
    (``report["planner"]``); ``planner_inner_time_median_s`` is its own solve time, and the
    LSML geodesic, when not the default, is reported beside it (``report["lsml"]``, its
    accuracy and time on the same queries vs the same warm optimiser;
    :func:`summarise_planners`).

    A query whose ground truth the optimiser cannot give (a start, end or via-point solve
    that fails or is out of reach) is left unscored: its paths are NaN, it is in no mean,
    and the report counts it (``unscored_queries``) with one entry per such query
    (``unscored_query_reasons``: ``kind``, ``trial``, ``query`` index, ``reason``). Raises
    :class:`OptimiserFailure` only when every query of a kind is unscored, and
    :class:`~drake_manifold.errors.SkillContractError` (before any query) when the skill's
    methods return the wrong shapes (:func:`~drake_manifold.skills.skill.check_skill_outputs`).
    """
    settings = (settings or EvaluationSettings()).check()
    skill = skill or manifold.skill
    if skill is None:
        raise InputError("evaluate_manifold needs the skill: bind it to the manifold or pass it")
    settings.check_size(skill.joint_dim)
    if (skill.name, skill.joint_dim, skill.task_dim) != (
        manifold.skill_name,
        manifold.joint_dim,
        manifold.task_dim,
    ):
        raise InputError(
            f"a manifold of {manifold.skill_name!r} cannot be evaluated on {skill.name!r}"
        )
    check_skill_outputs(skill)
    creased = isinstance(manifold, CreasedManifold)
    if creased:
        planners = {
            name: manifold.with_n_via(settings.n_via).with_planner(name)
            for name in manifold.planners
        }
    else:
        if manifold.skill is None:  # a manifold loaded without its skill plans to its goals
            manifold.bind(skill)
        planners = query_planners(manifold, settings.n_via)
    rows: dict[str, list[dict]] = {kind: [] for kind in QUERY_KINDS}
    shape = (settings.trials, settings.trajectories, settings.n_via, skill.joint_dim)
    paths = {f"{k}{tag}_paths": np.zeros(shape) for k in QUERY_KINDS for tag in ("", "_goal")}
    goals = {
        (t, k): query_goals(skill, settings, t, k)
        for t in range(settings.trials)
        for k in QUERY_KINDS
    }
    jobs = [
        (t, kind, j)
        for t in range(settings.trials)
        for kind in QUERY_KINDS
        for j in range(settings.trajectories)
    ]
    unscored: list[dict] = []
    wall_start, cpu_start = time.perf_counter(), time.process_time()
    for trial, kind, j in progress(jobs, f"{skill.name} evaluate", enabled=show_progress):
        x_start, x_end = goals[trial, kind][j]
        try:
            with warnings.catch_warnings():
                # Extrapolation queries leave the region on purpose; the report measures
                # them. Set here, around the query, so that no timed call pays for it.
                warnings.simplefilter("ignore", OutsideSupportWarning)
                result = plan_query_beside(
                    skill, planners, x_start, x_end, settings.reach_substeps, settings.cold_starts
                )
        except (OptimiserFailure, UnreachableGoalError) as exc:
            # A ground truth the optimiser cannot give leaves this query unscored (its paths
            # NaN), counted and explained in the report, instead of ending the evaluation.
            unscored.append({"kind": kind, "trial": trial, "query": j, "reason": str(exc)})
            for tag in ("", "_goal"):
                paths[f"{kind}{tag}_paths"][trial, j] = np.nan
            continue
        paths[f"{kind}_paths"][trial, j] = result.pose_path
        paths[f"{kind}_goal_paths"][trial, j] = result.goal_path
        rows[kind].append({"trial": trial, **result.row})
    for kind in QUERY_KINDS:
        if not rows[kind]:
            raise OptimiserFailure(
                f"{skill.name}: the ground truth failed on every one of the "
                f"{settings.trials * settings.trajectories} {kind} queries; first: "
                f"{next(u['reason'] for u in unscored if u['kind'] == kind)}"
            )
    report = summarise_queries(rows, settings, manifold, skill)
    if creased:
        report.update(crease_summary(rows))
    elif all("violation" in e for kind in QUERY_KINDS for e in rows[kind]):
        every = rows["interp"] + rows["extrap"]
        report["violation_max"] = float(max(e["violation"] for e in every))
        report["task_goal_violation_max"] = float(max(e["goal_violation"] for e in every))
    report["unscored_queries"] = len(unscored)
    report["unscored_query_reasons"] = unscored
    report.update(summarise_planners(rows, planners, manifold.planners))
    # How busy the machine was beside the timings (docs/DESIGN.md §3).
    run = (time.perf_counter() - wall_start, time.process_time() - cpu_start)
    report["machine"] = machine_load(run=run).to_dict()
    return report, paths


def summarise_queries(
    rows: dict[str, list[dict]], settings: EvaluationSettings, manifold, skill: Skill
) -> dict:
    """Per-trial mean RMSE → mean ± std over trials; time medians and ratios; worst errors."""
    report: dict = {"skill": skill.name}
    for kind, entries in rows.items():
        for tag, key in (("", "rmse"), ("task_goal_", "goal_rmse")):
            # A trial whose queries were all unscored has no mean to contribute.
            per_trial = [
                np.mean([e[key] for e in entries if e["trial"] == t])
                for t in range(settings.trials)
                if any(e["trial"] == t for e in entries)
            ]
            report[f"{tag}{kind}_rmse_mean"], report[f"{tag}{kind}_rmse_std"] = mean_std(per_trial)
            report[f"{tag}{kind}_rmse_max"] = float(max(e[key] for e in entries))
        report[f"{kind}_not_converged"] = int(sum(not e["converged"] for e in entries))
        report[f"task_goal_{kind}_not_converged"] = int(
            sum(not e["goal_converged"] for e in entries)
        )
    every = rows["interp"] + rows["extrap"]

    def column(key: str, only: str | None = None) -> np.ndarray:
        # Times of a failed plan (the chord, returned at once) are no plan's: ``only`` keeps
        # the queries whose plan (``converged``) or goal (``goal_converged``) converged.
        return np.array([e[key] for e in every if only is None or e[only]], dtype=float)

    def median(values: np.ndarray) -> float | None:
        return float(np.median(values)) if values.size else None

    planner, warm = column("planner_time_s", "converged"), column("optimiser_time_s", "converged")
    cold, call = (
        column("optimiser_cold_time_s", "converged"),
        column("optimiser_call_time_s", "converged"),
    )
    goal_planner = column("goal_planner_time_s", "goal_converged")
    goal_warm = column("goal_optimiser_time_s", "goal_converged")
    report.update(
        timed_queries=int(planner.size),
        planner_time_median_s=median(planner),
        optimiser_time_median_s=median(warm),
        optimiser_cold_time_median_s=median(cold) if settings.cold_starts else None,
        speedup_median=median(warm / planner),
        speedup_cold_median=median(cold / planner) if settings.cold_starts else None,
        optimiser_call_time_median_s=median(call),
        speedup_call_median=median(call / planner),
        task_goal_planner_time_median_s=median(goal_planner),
        task_goal_speedup_median=median(goal_warm / goal_planner),
        task_goal_error_max=float(column("goal_task_error").max()),
        task_goal_pose_error_max_rad=float(column("goal_pose_error").max()),
        manifold_residual_max=_finite_max(column("manifold_residual")),
        optimiser_cold_vs_warm_max_rad=float(column("cold_mismatch").max())
        if settings.cold_starts
        else None,
        n_via_points=settings.n_via,
        seeds={
            "seed": settings.seed,
            "queries": "default_rng([seed, trial, 0 for interp / 1 for extrap])",
        },
        evaluation_settings=settings.to_dict(),
        skill_settings=skill.describe(),
        model_settings=manifold.metadata.get("settings", manifold.metadata.get("learn_settings")),
        model=_model_summary(manifold),
        protocol=(
            "Each query: start and end goals drawn in the region (interp) or in the band "
            "around it (extrap, regular goals of the skill only); start and end poses from "
            "the optimiser; the geodesic between them (*_rmse_*, planner_time); and, from the "
            "start pose to the end *task goal* found on the manifold without the optimiser "
            "(task_goal_*). RMSE: for every via point q_i, q*_i = optimiser(f(q_i)) "
            "warm-started along the path; sqrt(mean_i ||q_i - q*_i||^2) in radians; mean over "
            "each trial's queries, then mean and std over trials. Optimiser time: the time "
            "inside the solvers' Solve calls over all via points of the path, warm (cold: "
            "each from the skill's default initial guess); optimiser_call_time also counts "
            "the library's checks around them. Times and speed-ups: medians over the queries "
            "whose plan converged (timed_queries; task goals: whose goal converged)."
        ),
    )
    return report


def _finite_max(values) -> float | None:
    """The largest of ``values``, or None when none is finite (a residual the chart geodesic
    does not have): reports stay strict JSON."""
    values = np.asarray(values, dtype=float)
    finite = values[np.isfinite(values)]
    return float(finite.max()) if finite.size else None


def _model_summary(manifold) -> dict:
    """The report's ``model`` entry: the tangent model's hyper-parameters and errors, or
    for a :class:`CreasedManifold` each chart's (``charts``) and the demos' diagnosis."""
    if isinstance(manifold, CreasedManifold):
        return {**manifold.describe(), "selection": manifold.metadata.get("selection")}
    return {
        "n_rbf": manifold.model.n_rbf,
        "reg": manifold.model.reg,
        "rbf_scale": manifold.model.rbf_scale,
        "train_error": manifold.model.train_error_,
        "held_out_error": manifold.model.test_error_,
        "selection": manifold.metadata.get("selection"),
    }


def crease_summary(rows: dict[str, list[dict]]) -> dict:
    """What a creased manifold's report adds (rows of :func:`plan_query` on a
    :class:`CreasedManifold`): per kind the queries that cross a crease
    (``<kind>_crossing_queries``), the median planner time of crossing and non-crossing
    queries and their ratio, the crossing queries that did not converge, the largest
    inequality violation along planned paths (``violation_max``, ``task_goal_violation_max``;
    the constraints' units) and why any plan did not converge (``not_converged_reasons``)."""
    every = [e for kind in rows for e in rows[kind]]
    crossing = [e for e in every if e["crossings"] > 0]
    plain = [e for e in every if e["crossings"] == 0]

    def median(entries, key):
        return float(np.median([e[key] for e in entries])) if entries else None

    out = {
        f"{kind}_crossing_queries": int(sum(e["crossings"] > 0 for e in rows[kind]))
        for kind in rows
    }
    t_cross, t_plain = median(crossing, "planner_time_s"), median(plain, "planner_time_s")
    out.update(
        crossing_planner_time_median_s=t_cross,
        plain_planner_time_median_s=t_plain,
        crossing_time_ratio=(t_cross / t_plain) if t_cross and t_plain else None,
        crossing_not_converged=int(sum(not e["converged"] for e in crossing)),
        violation_max=float(max(e["violation"] for e in every)),
        task_goal_violation_max=float(max(e["goal_violation"] for e in every)),
        not_converged_reasons=[e["not_converged_reason"] for e in every if not e["converged"]],
    )
    return out
