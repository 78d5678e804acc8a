"""Independent jobs in parallel: joblib on this machine, Dask on a cluster, one interface.

:func:`run_jobs` runs ``func(*args)`` for every ``args`` of a job list and yields
``(index, result)`` as each job finishes (in completion order, so a caller can save each
result at once and show progress). Jobs must be independent: a job's result may depend only
on its arguments, never on which worker runs it or in what order.

A lost worker never loses or duplicates a job: Dask's scheduler re-runs the tasks of a
worker that died; on joblib, a crashed worker process ends the pool (``TerminatedWorkerError``)
and :func:`run_jobs` re-runs the jobs that had not yet been yielded in a fresh pool. Each
index is yielded exactly once.

Drake objects do not pickle, so jobs pass picklable factories and workers build (then
reuse) their own objects with :func:`cached`.
"""

from __future__ import annotations

import json
import threading
from collections.abc import Callable, Iterator, Sequence
from typing import Any, TypeVar

from drake_manifold.errors import InputError
from drake_manifold.progress import progress

__all__ = ["cached", "run_jobs"]

T = TypeVar("T")

# Per thread as well as per process: a Dask worker (or a LocalCluster(processes=False)) runs
# jobs in threads, and one Drake program or diagram must never be used from two threads at once.
_LOCAL = threading.local()


def cached(factory: Callable[[], T]) -> T:
    """This thread's object built by ``factory`` (built on first use, then reused).

    ``factory`` is keyed by its qualified name and (for a ``functools.partial``) its
    arguments' reprs, so equal partials share one object."""
    cache = getattr(_LOCAL, "objects", None)
    if cache is None:
        cache = _LOCAL.objects = {}
    key = factory_key(factory)
    if key not in cache:
        cache[key] = factory()
    return cache[key]


def factory_key(factory: Callable[[], Any]) -> str:
    """A string naming ``factory`` (a callable or a ``functools.partial``) and its arguments."""
    func = getattr(factory, "func", factory)
    args = getattr(factory, "args", ())
    keywords = getattr(factory, "keywords", {})
    name = f"{getattr(func, '__module__', '')}.{getattr(func, '__qualname__', repr(func))}"
    return name + json.dumps([repr(a) for a in args] + sorted(map(repr, keywords.items())))


def run_jobs(
    func: Callable[..., T],
    jobs: Sequence[tuple],
    workers: int = 1,
    dask_scheduler=None,
    desc: str = "jobs",
    show_progress: bool = True,
    max_restarts: int = 3,
) -> Iterator[tuple[int, T]]:
    """Run ``func(*jobs[i])`` for every ``i``; yield ``(i, result)`` as each finishes.

    Args:
        func: a picklable (module-level) function.
        jobs: one argument tuple per job (picklable).
        workers: joblib processes on this machine (1: in this process, in order).
        dask_scheduler: run on a Dask cluster instead: a scheduler address such as
            ``tcp://host:8786``, or a ``distributed.Client``.
        desc, show_progress: the progress bar (one tick per finished job).
        max_restarts: how many times a crashed joblib pool is restarted for the jobs it
            had not finished (Dask's scheduler does its own re-runs).

    Every index is yielded exactly once. An exception raised by a job propagates.
    """
    jobs = list(jobs)
    if int(workers) < 1:
        raise InputError(f"workers must be >= 1, got {workers}")
    if dask_scheduler is not None:
        results = _run_dask(func, jobs, dask_scheduler)
    elif int(workers) == 1 or len(jobs) <= 1:
        results = ((i, func(*job)) for i, job in enumerate(jobs))
    else:
        results = _run_joblib(func, jobs, int(workers), max_restarts)
    yield from progress(results, desc, total=len(jobs), enabled=show_progress)


def _indexed(index: int, func: Callable[..., T], args: tuple) -> tuple[int, T]:
    return index, func(*args)


def _run_joblib(func, jobs, workers: int, max_restarts: int) -> Iterator[tuple[int, Any]]:
    from joblib import Parallel, delayed
    from joblib.externals.loky.process_executor import TerminatedWorkerError

    pending = dict(enumerate(jobs))
    restarts = 0
    while pending:
        parallel = Parallel(n_jobs=min(workers, len(pending)), return_as="generator_unordered")
        calls = [delayed(_indexed)(i, func, job) for i, job in pending.items()]
        try:
            for index, result in parallel(calls):
                if pending.pop(index, None) is not None:
                    yield index, result
        except TerminatedWorkerError:
            restarts += 1
            if restarts > max_restarts:
                raise
            # The pool died with a worker: run what it had not delivered in a new pool.
            continue


def _run_dask(func, jobs, scheduler) -> Iterator[tuple[int, Any]]:
    try:
        from distributed import Client, as_completed
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise InputError(
            "a Dask scheduler needs dask.distributed: pip install 'drake-manifold[dask]'"
        ) from exc
    client = scheduler if isinstance(scheduler, Client) else Client(scheduler)
    try:
        futures = [client.submit(_indexed, i, func, job, pure=False) for i, job in enumerate(jobs)]
        seen: set[int] = set()
        for future in as_completed(futures):
            index, result = future.result()
            if index not in seen:
                seen.add(index)
                yield index, result
    finally:
        if client is not scheduler:
            client.close()
