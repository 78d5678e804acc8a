"""Accuracy and time of planned paths against the skill's optimiser (docs/DESIGN.md §3).

*Optimality RMSE* of a path ``{q_i}``: with ``q*_i = optimiser(f(q_i))``,
``sqrt(mean_i ||q_i - q*_i||^2)`` (Euclidean per via point, radians), and the per-joint
RMSE ``sqrt(mean_{i,j} (q_ij - q*_ij)^2)``. *Optimiser time for a trajectory*: solving at
every via point, warm-started from the previous one; cold starts (from the skill's default
guess) are timed too. The optimiser time counts only the solvers' own ``Solve`` calls
(:attr:`~drake_manifold.skill.OptimalPose.solver_time_s`), not this library's input and
constraint checks around them, so that speed-ups are not flattered; the whole calls are
timed as well (``*_call_time_s``). Planner and optimiser always run in the same process on
the same queries.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drake_manifold.errors import DataFileError, OptimiserFailure
from drake_manifold.fileio import load_npz, save_npz, write_json
from drake_manifold.skill import Skill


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


#: Kind and version of the ``.npz`` of planned paths that goes beside every report.
PLANNED_PATHS_KIND = "planned_paths"
PLANNED_PATHS_VERSION = 1


def write_report(
    report: dict, paths: dict[str, np.ndarray], json_path, metadata: dict | None = None
) -> tuple[Path, Path]:
    """Write an evaluation report (JSON) and its companion ``.npz`` of planned paths."""
    json_path = Path(json_path)
    written = write_json(json_path, report)
    npz = save_npz(
        json_path.with_suffix(".npz"),
        PLANNED_PATHS_KIND,
        PLANNED_PATHS_VERSION,
        paths,
        {"settings": report.get("settings", {}), **(metadata or {})},
    )
    return written, npz


def load_report(
    json_path, report_keys=(), path_keys=(), what: str = "evaluation report"
) -> tuple[dict, dict[str, np.ndarray]]:
    """Read a report written by :func:`write_report`: ``(report, paths)``.

    ``report_keys`` and ``path_keys``: entries the caller needs (e.g. an arm report's
    ``interp_rmse_mean`` and ``interp_paths``); a report without them (of another skill, say)
    is a :class:`DataFileError` naming the file and ``what`` was expected.
    """
    json_path = Path(json_path)
    try:
        report = json.loads(json_path.read_text())
    except (OSError, ValueError) as exc:
        raise DataFileError(f"{json_path}: cannot read the report ({exc})") from exc
    if not isinstance(report, dict):
        raise DataFileError(f"{json_path}: not a report (a JSON object expected)")
    missing = [k for k in report_keys if k not in report]
    if missing:
        raise DataFileError(f"{json_path}: not an {what} (no {', '.join(missing)})")
    npz = json_path.with_suffix(".npz")
    paths, _ = load_npz(npz, PLANNED_PATHS_KIND, PLANNED_PATHS_VERSION)
    missing = [k for k in path_keys if k not in paths]
    if missing:
        raise DataFileError(f"{npz}: not the paths of an {what} (no {', '.join(missing)})")
    return report, paths


def mean_std(values) -> tuple[float, float]:
    values = np.asarray(values, dtype=float)
    return float(np.mean(values)), float(np.std(values))
