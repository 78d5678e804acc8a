"""Independent jobs in parallel: joblib on this machine, Dask on a cluster, one interface.

:func:`run_jobs` runs ``func(*args)`` for every ``args`` of a job list and yields
``(index, result)`` as each job finishes (in completion order, so a caller can save each
result at once and show progress). Jobs must be independent: a job's result may depend only
on its arguments, never on which worker runs it or in what order.

A lost worker never loses or duplicates a job: Dask's scheduler re-runs the tasks of a
worker that died; on joblib, a crashed worker process ends the pool (``TerminatedWorkerError``)
and :func:`run_jobs` re-runs the jobs that had not yet been yielded in a fresh pool. Each
index is yielded exactly once. When the work cannot go on (the joblib restart budget is
spent, every Dask worker is gone, or the scheduler is), :func:`run_jobs` raises
:class:`~drake_manifold.errors.WorkersLostError` saying so and how many jobs were not done;
the results yielded before stay valid.

A Dask scheduler address is probed before ``distributed.Client`` sees it
(:func:`probe_dask_scheduler`): a port that answers another protocol (a dashboard's HTTP, an
SSH banner) or nothing is refused within seconds, instead of a client that waits forever or
reads a banner as a message length.

Drake objects do not pickle, so jobs pass picklable factories and workers build (then
reuse) their own objects with :func:`cached`.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import struct
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any, TypeVar

from drake_manifold.errors import InputError, WorkersLostError
from drake_manifold.utils.progress import progress
from drake_manifold.utils.threads import set_product_threads, usable_cores
from drake_manifold.utils.validation import check_dask_address

__all__ = ["cached", "dask_client", "probe_dask_scheduler", "run_jobs", "usable_cores"]

T = TypeVar("T")

#: Seconds a Dask run waits with no worker left before it gives up (WorkersLostError).
DASK_NO_WORKER_TIMEOUT_S = 60.0
#: Seconds to wait for a Dask scheduler to answer a connection.
DASK_CONNECT_TIMEOUT_S = 10.0
#: Largest first message a Dask scheduler sends (its handshake is a few hundred bytes).
DASK_HANDSHAKE_MAX_BYTES = 1 << 20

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
        workers: joblib processes on this machine (1: in this process, in order); never
            more processes than jobs start.
        dask_scheduler: run on a Dask cluster instead: a scheduler address such as
            ``tcp://host:8786`` (probed first, :func:`probe_dask_scheduler`), or a
            ``distributed.Client``.
        desc, show_progress: the progress bar (one tick per finished job).
        max_restarts: how many times a crashed joblib pool is restarted for the jobs it
            had not finished (Dask's scheduler does its own re-runs).

    Every index is yielded at most once, and exactly once unless the run stops. An exception
    raised by a job propagates; :class:`~drake_manifold.errors.WorkersLostError` when the
    joblib pool crashed more than ``max_restarts`` times or the Dask cluster went away.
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
    with parallel_config(backend="loky", initializer=_worker_setup):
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
                except TerminatedWorkerError as exc:
                    restarts += 1
                    if restarts > max_restarts:
                        raise WorkersLostError(
                            f"a worker process died {restarts} time(s) (killed, or out of "
                            f"memory) and the restart budget of {max_restarts} restart(s) is "
                            f"spent: {len(pending)} of {len(jobs)} jobs were not done"
                        ) from exc
                    # The pool died with a worker: run what it had not delivered in a new pool.
                    continue
        finally:
            _stop_joblib_workers()


_PARENT_WATCH: list[int] = []


def _worker_setup() -> None:
    """In a joblib worker: leave Ctrl-C to the parent (which stops the pool; a terminal
    sends SIGINT to every process of its group, and each worker would print its own
    traceback), exit with the parent, and split no product between threads (the workers
    already fill the CPUs; the results are the same, utils/threads.py)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _exit_with_parent()
    set_product_threads(1)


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


# --- Dask ----------------------------------------------------------------------------------
def _client_class():
    try:
        from distributed import Client
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise InputError(
            "a Dask scheduler needs dask.distributed: pip install 'drake-manifold[dask]'"
        ) from exc
    return Client


@contextlib.contextmanager
def dask_client(scheduler) -> Iterator[Any]:
    """A ``distributed.Client`` of ``scheduler`` (an address, probed first with
    :func:`probe_dask_scheduler`, or a client, used as it is), closed on exit if made
    here. Raises :class:`~drake_manifold.errors.InputError` naming the address when no Dask
    scheduler answers there within :data:`DASK_CONNECT_TIMEOUT_S` seconds."""
    client_class = _client_class()
    if isinstance(scheduler, client_class):
        yield scheduler
        return
    client = _connect(client_class, scheduler)
    try:
        yield client
    finally:
        client.close()


def _run_dask(func, jobs, scheduler) -> Iterator[tuple[int, Any]]:
    from distributed.client import FutureCancelledError
    from distributed.utils import CancelledError

    with dask_client(scheduler) as client:
        address = _scheduler_address(client, scheduler)
        futures = [client.submit(_indexed, i, func, job, pure=False) for i, job in enumerate(jobs)]
        seen: set[int] = set()
        completed = _completed(client, futures, DASK_NO_WORKER_TIMEOUT_S)
        while True:
            try:
                future = next(completed, None)
                if future is not None and future.status == "cancelled":
                    raise FutureCancelledError(future.key, "cancelled")
            except (CancelledError, OSError) as exc:
                # The scheduler went away (killed, or the network): every future is cancelled.
                raise WorkersLostError(
                    f"lost the Dask scheduler at {address} ({_last_line(exc)}); "
                    f"{len(jobs) - len(seen)} of {len(jobs)} jobs were not done"
                ) from exc
            if future is None:
                return
            # A job's own exception propagates as it is.
            index, result = _future_result(client, future, DASK_NO_WORKER_TIMEOUT_S)
            if index not in seen:
                seen.add(index)
                yield index, result


def _future_result(client, future, no_worker_timeout: float, poll_s: float = 1.0):
    """``future.result()`` of a finished future, or WorkersLostError once the cluster has had
    no worker for ``no_worker_timeout`` seconds while waiting: a result held by a worker that
    left is computed again, which waits for a worker forever."""
    since: float | None = None
    while True:
        try:
            return future.result(timeout=poll_s)
        except TimeoutError:
            pass
        if client.scheduler_info().get("workers"):
            since = None
        elif since is None:
            since = time.monotonic()
        elif time.monotonic() - since > no_worker_timeout:
            raise WorkersLostError(
                f"every Dask worker of {client.scheduler.address} is gone and none came back "
                f"within {no_worker_timeout:g} s, with a finished job's result on one of them "
                "(start workers and run again)"
            )


def _last_line(exc: BaseException) -> str:
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    reasons = [line for line in lines if "reason" in line.lower() and ":" in line]
    return (reasons or lines or [type(exc).__name__])[-1]


def _scheduler_address(client, given) -> str:
    try:
        return str(client.scheduler.address)
    except AttributeError:  # pragma: no cover - a client without a scheduler comm
        return str(given)


def _connect(client_class, address):
    """A Dask client of the scheduler at ``address``; InputError naming it when there is none."""
    import dask

    address = probe_dask_scheduler(address, DASK_CONNECT_TIMEOUT_S)
    # The client's own connection timeout, for the part of the handshake the probe skips.
    timeout = f"{DASK_CONNECT_TIMEOUT_S:g}s"
    try:
        with dask.config.set({"distributed.comm.timeouts.connect": timeout}):
            return client_class(address, timeout=DASK_CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError) as exc:
        raise InputError(
            f"cannot connect to the Dask scheduler at {address!r}: {_last_line(exc)}"
        ) from exc
    except Exception as exc:
        # distributed raises whatever its decoder hits on a server that only looks like one.
        raise InputError(
            f"the server at {address} is not a Dask scheduler: a Dask client could not "
            f"connect ({type(exc).__name__}: {_last_line(exc)})"
        ) from exc


def probe_dask_scheduler(address: str, timeout_s: float = DASK_CONNECT_TIMEOUT_S) -> str:
    """Check that a Dask scheduler answers at ``address`` (within ``timeout_s`` seconds in
    all): the address checked by :func:`~drake_manifold.utils.validation.check_dask_address`
    and returned stripped, or :class:`~drake_manifold.errors.InputError` saying what is
    there instead (nothing, a closed port, a server that waits for a request such as a
    dashboard's HTTP, or another protocol's banner).

    A ``tcp://`` (or scheme-less) scheduler speaks first on a new connection: an 8-byte
    little-endian length, then that many bytes of handshake. The probe reads it with the
    timeout, refuses a length over :data:`DASK_HANDSHAKE_MAX_BYTES`, and decodes the
    handshake as distributed does (its frames, then a message that must be a dict). ``tls://``, ``ws://``
    and ``wss://`` addresses are checked to accept a TCP connection (their handshake needs
    the client's encryption or HTTP upgrade); ``inproc://`` and ``ucx://`` are not probed.
    """
    address = check_dask_address(address)
    scheme, _, rest = address.rpartition("://")
    scheme = scheme or "tcp"
    if scheme in ("inproc", "ucx"):
        return address
    host, _, port = rest.rpartition(":")
    host = host.strip("[]")
    deadline = time.monotonic() + timeout_s
    try:
        sock = socket.create_connection((host, int(port)), timeout=timeout_s)
    except TimeoutError as exc:
        raise InputError(
            f"no answer from {address} within {timeout_s:g} s (is the host up, a firewall in "
            "the way?); give the address of a running Dask scheduler"
        ) from exc
    except OSError as exc:
        raise InputError(
            f"cannot connect to the Dask scheduler at {address} ({exc.strerror or exc}); start "
            "one (dask scheduler) or give its address (its port is 8786 unless set otherwise)"
        ) from exc
    with sock:
        if scheme != "tcp":
            return address
        prelude = _read_exactly(sock, 8, deadline)
        if prelude is None or len(prelude) < 8:
            what = "closed the connection" if prelude is not None else "sent nothing"
            raise InputError(
                f"the server at {address} {what} within {timeout_s:g} s: not a Dask scheduler "
                "(an HTTP server such as the Dask dashboard, port 8787, waits for a request; "
                "the scheduler's port is 8786 unless set otherwise)"
            )
        (length,) = struct.unpack("<Q", prelude)
        if not 0 < length <= DASK_HANDSHAKE_MAX_BYTES:
            raise InputError(
                f"the server at {address} is not a Dask scheduler: it speaks another protocol "
                f"(it sent {prelude!r})"
            )
        body = _read_exactly(sock, length, deadline)
        if body is None or len(body) < length:
            raise InputError(
                f"the server at {address} sent a truncated Dask handshake within "
                f"{timeout_s:g} s: not a working Dask scheduler"
            )
        problem = _handshake_problem(sock, body, deadline)
        if problem:
            raise InputError(
                f"the server at {address} is not a Dask scheduler: its first message is no "
                f"Dask handshake ({problem})"
            )
    return address


def _handshake_problem(sock: socket.socket, body: bytes, deadline: float) -> str | None:
    """Why ``body`` (the first message's frames, read after its length) is no Dask
    handshake, or None when distributed decodes it to a dict; frames announced beyond
    ``body`` are read from ``sock`` before ``deadline``."""
    try:
        from distributed.protocol.core import loads
        from distributed.protocol.utils import unpack_frames
    except ImportError:  # pragma: no cover - the client would fail to import as well
        return None
    try:
        frames, missing = unpack_frames(body, partial=True)
        frames = list(frames)
        for size in missing:
            if size > DASK_HANDSHAKE_MAX_BYTES:
                return f"it announces a frame of {size} bytes"
            frame = _read_exactly(sock, size, deadline) or b""
            if len(frame) < size:
                return "its frames end early"
            frames.append(memoryview(frame))
        message = loads(frames, deserialize=False)
    except Exception as exc:  # any decoding failure: struct, msgpack, pickle errors
        return f"{type(exc).__name__}: {_last_line(exc)}"
    return None if isinstance(message, dict) else f"it decodes to a {type(message).__name__}"


def _read_exactly(sock: socket.socket, n: int, deadline: float) -> bytes | None:
    """Up to ``n`` bytes from ``sock`` before ``deadline`` (``time.monotonic``): fewer if the
    peer closed the connection, ``None`` if it sent nothing at all before the deadline."""
    data = b""
    while len(data) < n:
        left = deadline - time.monotonic()
        if left <= 0:
            return data or None
        sock.settimeout(left)
        try:
            chunk = sock.recv(n - len(data))
        except TimeoutError:
            return data or None
        except OSError:
            return data
        if not chunk:
            return data
        data += chunk
    return data


def _completed(client, futures, no_worker_timeout: float, poll_s: float = 1.0):
    """Yield ``futures`` as they finish; raise WorkersLostError once the cluster has had no
    worker for ``no_worker_timeout`` seconds (the scheduler would wait for one forever)."""
    from distributed import wait

    pending = set(futures)
    since: float | None = None
    had_worker = bool(client.scheduler_info().get("workers"))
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
            since, had_worker = None, True
        elif since is None:
            since = time.monotonic()
        elif time.monotonic() - since > no_worker_timeout:
            client.cancel(list(pending))
            if not had_worker:
                raise WorkersLostError(
                    f"the Dask scheduler at {client.scheduler.address} had no worker within "
                    f"{no_worker_timeout:g} s; {len(pending)} of {len(futures)} jobs were not "
                    f"done (start workers: dask worker {client.scheduler.address})"
                )
            raise WorkersLostError(
                f"every Dask worker of {client.scheduler.address} is gone and none came back "
                f"within {no_worker_timeout:g} s; {len(pending)} of {len(futures)} jobs were "
                "not done (start workers and run again)"
            )
