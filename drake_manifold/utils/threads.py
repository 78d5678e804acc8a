"""BLAS limited to one thread where results must not depend on the process that computes them.

OpenBLAS splits a product between threads above a size threshold, and a split product rounds
differently in the last bit on some processors. The planner's products (a walk's steps, the
phase charts, the LSML fit) sit around that threshold, so a walk computed in a campaign worker
(one BLAS thread) would differ from the same walk in a two-thread process. Under one thread
both are the same, and on a shared two-core machine the second thread only waited for a core.
"""

from __future__ import annotations

from contextlib import AbstractContextManager
from functools import cache

__all__ = ["one_blas_thread"]


@cache
def _controller():
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


def one_blas_thread() -> AbstractContextManager:
    """A context in which BLAS uses one thread. The controller is made once per process:
    entering its limit costs ~10 µs, where ``threadpool_limits`` inspects the loaded
    libraries on every call (~1 ms)."""
    return _controller().limit(limits=1, user_api="blas")
