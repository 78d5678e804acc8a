"""BLAS limited to one thread where results must not depend on the process that computes them.

OpenBLAS splits a product between threads above a size threshold, and a split product rounds
differently in the last bit on some processors. The planner's products (a walk's steps, the
phase charts, the LSML fit) sit around that threshold, so a walk computed in a campaign worker
(one BLAS thread) would differ from the same walk in a two-thread process. Under one thread
both are the same, and on a shared two-core machine the second thread only waited for a core.

The phase charts' one large product is split between two threads here instead
(:func:`split_product`), by rows and columns fixed by its shape, so that every process sums
each entry the same way whatever its thread count.
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor
from contextlib import AbstractContextManager
from functools import cache

import numpy as np

from drake_manifold.errors import InputError

__all__ = [
    "COLUMN_BLOCK",
    "one_blas_thread",
    "product_threads",
    "set_product_threads",
    "split_product",
    "usable_cores",
]


@cache
def _controller():
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


def one_blas_thread() -> AbstractContextManager:
    """A context in which BLAS uses one thread. The controller is made once per process:
    entering its limit costs ~10 µs, where ``threadpool_limits`` inspects the loaded
    libraries on every call (~1 ms)."""
    return _controller().limit(limits=1, user_api="blas")


#: The column split of :func:`split_product` is a multiple of this: BLAS kernels work on
#: blocks of 4 to 16 columns, and a split inside a block sums some entries in another order
#: (measured here: a split at 47 of 95 columns changes the last bit for odd row counts, one
#: at 48 does not).
COLUMN_BLOCK = 16


def usable_cores() -> int:
    """The CPU cores this process may run on (its affinity mask where the OS has one)."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except (AttributeError, OSError):  # pragma: no cover - macOS, Windows
        return max(os.cpu_count() or 1, 1)


_product_threads = 2 if usable_cores() > 1 else 1
_helper: ThreadPoolExecutor | None = None
_helper_lock = threading.Lock()


def product_threads() -> int:
    """How many threads :func:`split_product` uses in this process (1 or 2)."""
    return _product_threads


def set_product_threads(threads: int) -> None:
    """How many threads :func:`split_product` uses in this process: 2 (the default on a
    machine with two or more usable CPUs) or 1 (the same two halves one after the other,
    so the same bits). A campaign's worker processes take 1: they already fill the CPUs."""
    global _product_threads
    if threads not in (1, 2):
        raise InputError(f"product threads must be 1 or 2, got {threads!r}")
    _product_threads = threads


def _helper_thread() -> ThreadPoolExecutor:
    global _helper
    if _helper is None:
        with _helper_lock:
            if _helper is None:
                _helper = ThreadPoolExecutor(1, thread_name_prefix="drake-manifold-product")
    return _helper


def _forget_helper() -> None:  # a forked child has the pool object but not its thread
    global _helper
    _helper = None


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_helper)


def split_product(fill, rows: int, weights: np.ndarray) -> np.ndarray:
    """``F @ weights`` ``(rows, n)`` for features ``F`` ``(rows, k)`` that ``fill(F, a, b)``
    writes (rows ``a:b``), on two threads (:func:`set_product_threads`): each fills half of
    the rows, then each multiplies all rows by its share of the columns of ``weights``
    ``(k, n)`` (column-major, so that each share is contiguous), split after a multiple of
    :data:`COLUMN_BLOCK`. ``fill`` and the products must release the GIL (a compiled
    ``nogil`` loop, numpy's BLAS); BLAS's own threads stay as the caller set them
    (:func:`one_blas_thread`). Weights of at most :data:`COLUMN_BLOCK` columns, or one row:
    one product on this thread.

    The result does not depend on the thread count: one thread computes the same two
    products in turn, reading the weights once as two threads do. Here it is also the one
    product's, bit for bit: the shipped steps plan the same poses (docs/DESIGN.md §5.7)."""
    n = weights.shape[1]
    F = np.empty((rows, weights.shape[0]))
    split = COLUMN_BLOCK * round(n / (2 * COLUMN_BLOCK))
    if rows < 2 or not 0 < split < n:
        fill(F, 0, rows)
        return F @ weights
    out = np.empty((rows, n))
    pool = _helper_thread() if _product_threads == 2 else None
    try:
        job = None if pool is None else pool.submit(fill, F, rows // 2, rows)
    except RuntimeError:  # the interpreter is shutting down: no new threads
        job = None
    if job is None:
        fill(F, 0, rows)
        out[:, :split] = F @ weights[:, :split]
        out[:, split:] = F @ weights[:, split:]
        return out
    fill(F, 0, rows // 2)
    job.result()
    job = pool.submit(np.matmul, F, weights[:, split:])
    out[:, :split] = F @ weights[:, :split]
    out[:, split:] = job.result()
    return out
