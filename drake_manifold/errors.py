"""Exceptions raised by drake-manifold, the warning it gives for a query beyond its learnt
region, and the input checks that raise them.

Every check turns bad input into one clear message naming the argument, instead of a
traceback from deep inside numpy or Drake.
"""

from __future__ import annotations

import numpy as np


class DrakeManifoldError(Exception):
    """Base class of every error this library raises on purpose."""


class InputError(DrakeManifoldError, ValueError):
    """An argument has the wrong shape, holds NaN/inf, or is otherwise malformed."""


class UnreachableGoalError(DrakeManifoldError, ValueError):
    """A task-space goal that the robot cannot reach at all."""


class OptimiserFailure(DrakeManifoldError, RuntimeError):
    """The skill's optimiser did not return a feasible optimal pose for a goal."""

    def __init__(self, message: str, goal: np.ndarray | None = None, status: str = ""):
        super().__init__(message)
        self.goal = None if goal is None else np.asarray(goal, dtype=float)
        self.status = status


class SkillContractError(DrakeManifoldError, TypeError):
    """A Skill subclass broke the contract of :class:`~drake_manifold.skills.skill.Skill` (e.g. its
    ``_solve`` did not return an OptimalPose or left ``solver_time_s`` unset)."""


class WorkersLostError(DrakeManifoldError, RuntimeError):
    """Every parallel worker is gone (killed, or the cluster shut down) before the work ended."""


class DataFileError(DrakeManifoldError, OSError):
    """A saved dataset or model file is missing, corrupt, of another kind or version."""


class OutsideSupportWarning(UserWarning):
    """A query lies outside the region the manifold was learnt from; carries the distance."""

    def __init__(self, message: str, distance: float):
        super().__init__(message)
        self.distance = distance


def as_array(
    value,
    name: str,
    shape: tuple[int | None, ...] | None = None,
    allow_batch: bool = False,
) -> np.ndarray:
    """Return ``value`` as a finite float array of the given shape.

    ``shape`` entries of ``None`` match any size. With ``allow_batch`` the array may also carry
    one extra leading batch axis, e.g. ``(D,)`` or ``(N, D)``.
    """
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be numeric, got {type(value).__name__}") from exc
    if shape is not None:
        candidates = [tuple(shape)]
        if allow_batch:
            candidates.append((None, *shape))
        if not any(_shape_matches(array.shape, c) for c in candidates):
            wanted = " or ".join(_shape_text(c) for c in candidates)
            raise InputError(f"{name} must have shape {wanted}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise InputError(f"{name} contains NaN or infinite values")
    return array


def _shape_matches(actual: tuple[int, ...], wanted: tuple[int | None, ...]) -> bool:
    return len(actual) == len(wanted) and all(w is None or a == w for a, w in zip(actual, wanted))


def _shape_text(shape: tuple[int | None, ...]) -> str:
    return (
        "("
        + ", ".join("N" if s is None else str(s) for s in shape)
        + ("," if len(shape) == 1 else "")
        + ")"
    )
