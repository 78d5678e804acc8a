"""Optimal demonstrations of a skill: solving goal paths and storing the results.

A :class:`DemoSet` holds the optimal poses of a skill for sequences of task goals (demo
trajectories), the task values, which trajectory each pose belongs to, and every failed
solve (goal and solver status): failures are reported, never dropped silently.
"""

from __future__ import annotations

import hashlib
import multiprocessing
import os
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drake_manifold.errors import (
    DataFileError,
    DrakeManifoldError,
    InputError,
    OptimiserFailure,
    SkillContractError,
    WorkersLostError,
    as_array,
)
from drake_manifold.io.files import load_npz, require_arrays, save_npz
from drake_manifold.skills.skill import OptimalPose, Skill
from drake_manifold.utils.parallel import cached, run_jobs
from drake_manifold.utils.validation import check_workers

DEMO_SET_KIND = "demo_set"
DEMO_SET_VERSION = 1


@dataclass
class DemoSet:
    """Optimal poses of one skill.

    Attributes:
        q: ``(N, D)`` optimal poses (radians, the skill's joint order).
        x: ``(N, d)`` task values ``f(q)`` (the skill's task units).
        trajectory: ``(N,)`` int, the demo trajectory each pose belongs to; poses of one
            trajectory are stored consecutively in path order (temporal neighbours).
        failures: one dict per failed solve: ``goal``, ``status``, ``solver``, ``trajectory``,
            ``index`` (position along its trajectory).
        metadata: settings that produced the set (skill, solver, seed, ...).
        solve_time_s: ``(N,)`` solver wall time of each stored pose.
    """

    q: np.ndarray
    x: np.ndarray
    trajectory: np.ndarray
    failures: list[dict] = field(default_factory=list)
    metadata: dict = field(default_factory=dict)
    solve_time_s: np.ndarray | None = None

    def __post_init__(self):
        self.q = as_array(self.q, "demo poses q", (None, None))
        self.x = as_array(self.x, "demo task values x", (len(self.q), None))
        trajectory = np.asarray(self.trajectory)
        if not np.issubdtype(trajectory.dtype, np.integer):
            raise InputError(f"trajectory ids must be integers, got {trajectory.dtype}")
        self.trajectory = trajectory.astype(int).reshape(-1)
        if self.trajectory.shape != (len(self.q),):
            raise InputError(
                f"trajectory ids must have shape ({len(self.q)},), got {self.trajectory.shape}"
            )
        if self.solve_time_s is None:
            self.solve_time_s = np.full(len(self.q), np.nan)
        self.solve_time_s = np.asarray(self.solve_time_s, dtype=float).reshape(-1)
        if self.solve_time_s.shape != (len(self.q),):
            raise InputError(
                f"solve_time_s must have shape ({len(self.q)},), got {self.solve_time_s.shape}"
            )
        if not isinstance(self.failures, list) or not isinstance(self.metadata, dict):
            raise InputError("failures must be a list and metadata a dict")

    def __len__(self) -> int:
        return len(self.q)

    @property
    def joint_dim(self) -> int:
        return self.q.shape[1]

    @property
    def task_dim(self) -> int:
        return self.x.shape[1]

    @property
    def n_trajectories(self) -> int:
        return len(np.unique(self.trajectory))

    def digest(self) -> str:
        """SHA-256 of the goals and poses (the ``x`` and ``q`` bytes and shapes): what
        ``learn`` records in a manifold's metadata (``demos_digest``), so that a copied or
        re-saved file of the same demos matches and any other demo set does not."""
        digest = hashlib.sha256()
        for array in (self.x, self.q):
            array = np.ascontiguousarray(array, dtype=float)
            digest.update(str(array.shape).encode())
            digest.update(array.tobytes())
        return digest.hexdigest()

    def subset(self, index: np.ndarray) -> DemoSet:
        """The poses at ``index`` (kept in their stored order), same failures and metadata."""
        index = np.sort(np.asarray(index, dtype=int))
        return DemoSet(
            self.q[index],
            self.x[index],
            self.trajectory[index],
            list(self.failures),
            {**self.metadata, "subset_of": len(self)},
            self.solve_time_s[index],
        )

    def subsample(self, n: int, seed: int) -> DemoSet:
        """``n`` poses drawn without replacement with ``numpy.random.default_rng(seed)``."""
        if n > len(self):
            raise InputError(f"cannot subsample {n} poses from a set of {len(self)}")
        rng = np.random.default_rng(seed)
        subset = self.subset(rng.choice(len(self), size=n, replace=False))
        subset.metadata.update(subsample_n=n, subsample_seed=seed)
        return subset

    def save(self, path: str | os.PathLike) -> Path:
        """Write the set to one ``.npz`` (arrays + JSON metadata, format version), atomically."""
        return save_npz(
            path,
            DEMO_SET_KIND,
            DEMO_SET_VERSION,
            {
                "q": self.q,
                "x": self.x,
                "trajectory": self.trajectory,
                "solve_time_s": self.solve_time_s,
            },
            {"failures": self.failures, "metadata": self.metadata},
        )

    @classmethod
    def load(cls, path: str | os.PathLike) -> DemoSet:
        """Read a set written by :meth:`save`; raises DataFileError on a bad file."""
        arrays, meta = load_npz(path, DEMO_SET_KIND, DEMO_SET_VERSION)
        require_arrays(path, arrays, ["q", "x", "trajectory", "solve_time_s"])
        try:
            return cls(
                arrays["q"],
                arrays["x"],
                arrays["trajectory"],
                meta.get("failures", []),
                meta.get("metadata", {}),
                arrays["solve_time_s"],
            )
        except InputError as exc:
            raise DataFileError(f"{path}: inconsistent demo set ({exc})") from exc

    def summary(self) -> dict:
        """Counts and solver statistics, JSON-ready."""
        attempted = len(self) + len(self.failures)
        times = self.solve_time_s[np.isfinite(self.solve_time_s)]
        return {
            "poses": len(self),
            "trajectories": self.n_trajectories,
            "failures": len(self.failures),
            "success_rate": len(self) / attempted if attempted else float("nan"),
            "median_solve_time_s": float(np.median(times)) if len(times) else float("nan"),
        }


def failure_record(result: OptimalPose, trajectory: int, index: int) -> dict:
    """JSON-ready description of one failed solve."""
    return {
        "goal": np.asarray(result.goal).tolist(),
        "status": result.status,
        "solver": result.solver,
        "constraint_violation": float(result.constraint_violation),
        "trajectory": int(trajectory),
        "index": int(index),
    }


def solve_goal_path(
    skill: Skill, goals: np.ndarray, q_init: np.ndarray | None = None
) -> list[OptimalPose]:
    """Solve a goal path ``(n, d)`` warm-started along it (one demo trajectory)."""
    return skill.solve_path(goals, q_init=q_init, warm_start=True)


def cached_skill(factory: Callable[[], Skill]) -> Skill:
    """This thread's skill built by ``factory`` (built on first use, then reused; see
    :func:`drake_manifold.utils.parallel.cached`: Drake programs do not pickle, so workers get a
    factory, and one program is never solved from two threads at once). In a worker process
    the robot file's parser summary (:class:`~drake_manifold.io.robot_files.RobotFileWarning`)
    is not shown again: the process that started the run built the same skill and showed it
    once, and a worker's copy would print in Python's raw two-line format."""
    if multiprocessing.parent_process() is None:
        return cached(factory)
    from drake_manifold.io.robot_files import RobotFileWarning

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RobotFileWarning)
        return cached(factory)


def _solve_in_worker(
    factory: Callable[[], Skill], goals: np.ndarray, q_init: np.ndarray | None
) -> list[OptimalPose]:
    return solve_goal_path(cached_skill(factory), goals, q_init)


def solve_goal_paths(
    skill_factory: Callable[[], Skill] | Sequence[Callable[[], Skill]],
    goal_paths: Sequence[np.ndarray],
    initial_guesses: Sequence[np.ndarray | None] | None = None,
    workers: int = 1,
    dask_scheduler=None,
    desc: str = "demos",
    show_progress: bool = True,
) -> list[list[OptimalPose]]:
    """Solve many goal paths, each warm-started along itself, in parallel.

    ``skill_factory``: one picklable factory (a class or a ``functools.partial``) for every
    path, or one per path; each worker builds each skill once. Paths are independent, so
    the results are identical whatever ``workers`` is. With ``dask_scheduler`` (an address
    such as ``tcp://host:8786``, or a ``distributed.Client``) the paths run on a Dask cluster
    instead of joblib (both through :func:`drake_manifold.utils.parallel.run_jobs`: a killed
    worker's jobs are re-run; when every Dask worker is gone for
    :data:`~drake_manifold.utils.parallel.DASK_NO_WORKER_TIMEOUT_S` seconds,
    :class:`~drake_manifold.errors.WorkersLostError` is raised). Failed solves stay in the
    returned lists.
    """
    check_workers(workers)
    n = len(goal_paths)
    factories = list(skill_factory) if isinstance(skill_factory, Sequence) else [skill_factory] * n
    guesses = list(initial_guesses) if initial_guesses is not None else [None] * n
    if len(guesses) != n or len(factories) != n:
        raise InputError("initial_guesses and skill factories must have one entry per goal path")
    jobs = list(zip(factories, goal_paths, guesses))
    results: list = [None] * n
    try:
        for index, result in run_jobs(
            _solve_in_worker, jobs, max(int(workers), 1), dask_scheduler, desc, show_progress
        ):
            results[index] = result
    except DrakeManifoldError:
        raise
    except Exception as exc:
        if int(workers) <= 1 and dask_scheduler is None:
            raise  # in this process: the skill's own traceback is the useful one
        from concurrent.futures import BrokenExecutor

        if isinstance(exc, BrokenExecutor):  # loky's TerminatedWorkerError is one too
            raise WorkersLostError(f"{desc}: the worker pool broke: {_one_line(exc)}") from exc
        raise SkillContractError(f"{desc}: the skill raised in a worker: {_one_line(exc)}") from exc
    return results


def _one_line(exc: BaseException) -> str:
    """``Type: message`` of what went wrong in a worker: for a pool that broke on a job it
    could not unpickle, the worker's own last traceback line (e.g. a module it could not
    import), which is the cause a user can act on."""
    text = f"{type(exc).__name__}: {exc}"
    cause = exc.__cause__
    if cause is not None and type(cause).__name__ == "_RemoteTraceback":
        lines = [ln.strip() for ln in str(cause).strip().strip('"').splitlines() if ln.strip()]
        if lines:
            text = f"{text} ({lines[-1]})"
    return " ".join(text.split())


def collect_demo_set(
    results: Sequence[Sequence[OptimalPose]],
    skill: Skill,
    metadata: dict | None = None,
    trajectory_ids: Sequence[int] | None = None,
) -> DemoSet:
    """Assemble solved goal paths into a :class:`DemoSet`.

    Successful poses are stored with their task values ``f(q)``; each failure is recorded
    in ``failures`` with its goal and status.
    """
    ids = list(trajectory_ids) if trajectory_ids is not None else list(range(len(results)))
    q, x, traj, times, failures = [], [], [], [], []
    for tid, path in zip(ids, results):
        for index, result in enumerate(path):
            if result.success:
                q.append(result.q)
                traj.append(tid)
                times.append(result.solve_time_s)
            else:
                failures.append(failure_record(result, tid, index))
    if not q:
        if not results:
            raise InputError("no goal paths given")
        raise OptimiserFailure(
            f"every one of {len(failures)} solves failed; first: {failures[0]}",
            goal=np.asarray(failures[0]["goal"]),
            status=failures[0]["status"],
        )
    q = np.asarray(q)
    x = skill.task_map(q)
    meta = {**skill.describe(), **(metadata or {})}
    return DemoSet(q, x, np.asarray(traj), failures, meta, np.asarray(times))
