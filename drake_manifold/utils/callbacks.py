"""Callbacks that a Python Drake system hands to C++ without keeping itself alive.

A callback that C++ holds is a reference Python's garbage collector cannot see. When it is
a bound method of the system that declares it, the system, and with it its diagram, can
never be freed: every walk built in a process would stay in memory (docs/DESIGN.md §7).
:func:`weak_method` calls the method through a weak reference instead, so the system
lives exactly as long as its diagram holds it.
"""

from __future__ import annotations

import weakref
from collections.abc import Callable
from typing import Any

__all__ = ["weak_method"]


def weak_method(method: Callable[..., Any]) -> Callable[..., Any]:
    """A function that calls the bound ``method`` with its arguments through a
    :class:`weakref.WeakMethod`: it keeps neither the method's object nor its function
    alive. Called after the object is gone, it raises :class:`ReferenceError` (a Drake
    callback is only called while its system exists)."""
    ref = weakref.WeakMethod(method)
    name = getattr(method, "__qualname__", repr(method))

    def call(*args: Any) -> Any:
        bound = ref()
        if bound is None:
            raise ReferenceError(f"{name} was called after its object was freed")
        return bound(*args)

    call.__qualname__ = call.__name__ = f"weak({name})"
    return call
