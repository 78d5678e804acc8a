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
import os
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any, TypeVar

from drake_manifold.errors import InputError, WorkersLostError
from drake_manifold.utils.progress import progress
from drake_manifold.utils.validation import check_dask_address

__all__ = ["cached", "run_jobs"]

T = TypeVar("T")

#: Seconds a Dask run waits with no worker left before it gives up (WorkersLostError).
DASK_NO_WORKER_TIMEOUT_S = 60.0
#: Seconds to wait for a Dask scheduler to answer a connection.
DASK_CONNECT_TIMEOUT_S = 10.0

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
    from joblib import Parallel, delayed, parallel_config
    from joblib.externals.loky.process_executor import TerminatedWorkerError

    pending = dict(enumerate(jobs))
    restarts = 0
    # Each new worker watches this process from its start and exits when it is killed.
    with parallel_config(backend="loky", initializer=_exit_with_parent):
        try:
            while pending:
                parallel = Parallel(
                    n_jobs=min(workers, len(pending)), return_as="generator_unordered"
                )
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
        finally:
            _stop_joblib_workers()


_PARENT_WATCH: list[int] = []


def _exit_with_parent(period_s: float = 0.5) -> None:
    """In a joblib worker: exit as soon as the process that started it is gone (killed),
    instead of idling on as an orphan until loky's five-minute idle timeout."""
    if _PARENT_WATCH:
        return
    parent = os.getppid()
    _PARENT_WATCH.append(parent)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(period_s)
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def _stop_joblib_workers() -> None:
    """Kill loky's idle worker processes now: otherwise they linger for five minutes after
    the run (and after an interrupted one), holding a Drake program or diagram each."""
    from joblib.externals.loky import get_reusable_executor

    get_reusable_executor().shutdown(wait=False, kill_workers=True)


def _run_dask(func, jobs, scheduler) -> Iterator[tuple[int, Any]]:
    try:
        from distributed import Client
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise InputError(
            "a Dask scheduler needs dask.distributed: pip install 'drake-manifold[dask]'"
        ) from exc
    client = scheduler if isinstance(scheduler, Client) else _connect(Client, scheduler)
    try:
        futures = [client.submit(_indexed, i, func, job, pure=False) for i, job in enumerate(jobs)]
        seen: set[int] = set()
        for future in _completed(client, futures, DASK_NO_WORKER_TIMEOUT_S):
            index, result = future.result()
            if index not in seen:
                seen.add(index)
                yield index, result
    finally:
        if client is not scheduler:
            client.close()


def _connect(client_class, address):
    """A Dask client of the scheduler at ``address``; InputError naming it when there is none."""
    address = check_dask_address(address)
    try:
        return client_class(address, timeout=DASK_CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as exc:
        raise InputError(f"cannot connect to the Dask scheduler at {address!r}: {exc}") from exc


def _completed(client, futures, no_worker_timeout: float, poll_s: float = 1.0):
    """Yield ``futures`` as they finish; raise WorkersLostError once the cluster has had no
    worker for ``no_worker_timeout`` seconds (the scheduler would wait for one forever)."""
    from distributed import wait

    pending = set(futures)
    since: float | None = None
    while pending:
        try:
            done, pending = wait(pending, timeout=poll_s, return_when="FIRST_COMPLETED")
        except TimeoutError:
            done = set()
        yield from done
        if done or not pending:
            since = None
            continue
        if client.scheduler_info().get("workers"):
            since = None
        elif since is None:
            since = time.monotonic()
        elif time.monotonic() - since > no_worker_timeout:
            client.cancel(list(pending))
            raise WorkersLostError(
                f"every Dask worker of {client.scheduler.address} is gone and none came back "
                f"within {no_worker_timeout:g} s; {len(pending)} of {len(futures)} jobs were "
                "not done (start workers and run again)"
            )
