"""numba behind one function, for every loop the package compiles.

numba is optional (the ``fast`` extra). Each compiled loop sits beside the numpy code it
replaces and is tested equal to it; without numba its caller takes the numpy path. numba's
own import takes about 0.4 s of CPU, so it is imported on first use, not with the package.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from functools import cache
from types import ModuleType

__all__ = ["compile_if_available", "kernel_module", "numba_available", "numba_kernel"]


@cache
def _njit():
    try:
        from numba import njit
    except ImportError:
        return None
    return njit


def numba_available() -> bool:
    """Whether numba is installed (imported on the first call)."""
    return _njit() is not None


@cache
def numba_kernel(function: Callable, *, fastmath: frozenset[str] = frozenset()) -> Callable | None:
    """``function`` compiled by numba's ``njit`` (``nogil``), or ``None`` without numba.

    The machine code is cached on disk: the first compile takes seconds, a later process
    loads it in about 0.1 s. Where no cache location is writable (a read-only install
    without a writable home), it is compiled once per process instead. ``fastmath``: numba's
    fast-math flags, e.g. ``{"reassoc", "contract"}`` so that a sum over many terms
    vectorises (without ``"nnan"``/``"ninf"``, NaN and inf keep their meaning). One
    compiled function per ``(function, fastmath)``, made on the first call."""
    njit = _njit()
    if njit is None:
        return None
    options = {"nogil": True, "fastmath": set(fastmath)} if fastmath else {"nogil": True}
    try:
        return njit(cache=True, **options)(function)
    except RuntimeError:  # no writable cache location
        return njit(**options)(function)


def compile_if_available(function: Callable) -> Callable:
    """A decorator: :func:`numba_kernel` of ``function``, or ``function`` itself without
    numba (plain Python, far too slow for use: its callers check :func:`numba_available`
    and take their numpy path)."""
    return numba_kernel(function) or function


@cache
def kernel_module(name: str) -> ModuleType | None:
    """The module ``name`` of compiled loops (a planner's private kernels, whose functions
    are decorated with :func:`compile_if_available`), imported on first use, or ``None``
    without numba: its caller then takes its numpy path."""
    return importlib.import_module(name) if numba_available() else None
