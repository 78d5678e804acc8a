"""A length scale per task axis for the Gaussian charts: the factors, their checks, and the
coordinate search that picks them by a held-out score.

A chart standardises each task axis by the demos' spread, so one kernel width serves axes
of any unit. That treats an axis along which the optimum bends little (the KHR-1HV swing's
1 cm of sideways foothold) like one along which it bends much (its 11 cm forward): a factor
per axis on the length scale corrects it. :func:`search_axis_scales` chooses the factors and
the shape parameter together by a held-out score (docs/DESIGN.md §13.3).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from drake_manifold.errors import InputError
from drake_manifold.utils.progress import progress

__all__ = [
    "AXIS_SEARCH_GAIN",
    "AXIS_SEARCH_STEP",
    "AxisScaleSearch",
    "axis_factors",
    "check_axis_scales",
    "search_axis_scales",
    "standard_scales",
]

#: The factor of the search's first moves (each later round takes its square root).
AXIS_SEARCH_STEP = 1.4
#: A move is taken when its score is below this fraction of the best so far (0.5 % better),
#: so that the search does not wander on the score's rounding.
AXIS_SEARCH_GAIN = 0.995


def check_axis_scales(axis_scales: Sequence[float] | None) -> tuple[float, ...] | None:
    """``axis_scales`` as a tuple of positive finite floats (or None); anything else is
    refused with an :class:`InputError`. Their count is checked against the demos' task
    dimension at fit (:func:`axis_factors`)."""
    if axis_scales is None:
        return None
    try:
        factors = np.asarray(axis_scales, dtype=float)
    except (TypeError, ValueError):
        factors = None
    if factors is None or factors.ndim != 1 or not np.all(np.isfinite(factors) & (factors > 0)):
        raise InputError(
            f"axis_scales must be positive numbers, one per task axis, or None, got {axis_scales!r}"
        )
    return tuple(float(f) for f in factors)


def axis_factors(axis_scales: tuple[float, ...] | None, task_dim: int) -> np.ndarray:
    """The ``(task_dim,)`` factors of ``axis_scales`` (ones for None); a count that is not
    ``task_dim`` is refused with an :class:`InputError`."""
    if axis_scales is None:
        return np.ones(task_dim)
    if len(axis_scales) != task_dim:
        raise InputError(
            f"axis_scales has {len(axis_scales)} factors for a {task_dim}-D task: give one per "
            "task axis"
        )
    return np.asarray(axis_scales, dtype=float)


def standard_scales(x: np.ndarray) -> np.ndarray:
    """Each task axis's standard deviation over the demo goals ``x`` ``(N, d)`` (task
    units), 1 for an axis the demos do not vary along."""
    spread = x.std(axis=0)
    return np.where(spread > 0, spread, 1.0)


@dataclass(frozen=True)
class AxisScaleSearch:
    """What :func:`search_axis_scales` found: the shape parameter ``shape``, the factors
    ``axis_scales`` ``(d,)``, their ``score`` and every evaluation in order (``table``: rows
    of ``c``, ``axis_scales`` and ``score``, ``None`` for a singular system)."""

    shape: float
    axis_scales: tuple[float, ...]
    score: float
    table: list[dict] = field(default_factory=list)


def search_axis_scales(
    score: Callable[[float, np.ndarray], float],
    shape: float,
    task_dim: int,
    step: float = AXIS_SEARCH_STEP,
    min_step: float = 1.1,
    max_rounds: int = 8,
    show_progress: bool = False,
) -> AxisScaleSearch:
    """Coordinate search of the shape parameter and the axis factors that minimise
    ``score(c, factors)`` (a held-out error; ``inf`` for a singular system), from ``shape``
    and factors of 1.

    Each round tries, for every axis and then for ``c``, a move by ``1 / step`` and by
    ``step`` and keeps moving that way while the score drops below
    :data:`AXIS_SEARCH_GAIN` times the best; a round that moves nothing halves ``log
    step``, and the search ends when ``step`` falls below ``min_step`` or after
    ``max_rounds`` rounds. Deterministic: the same score gives the same path. When
    ``c`` is relative to the demos' spacing in the chart coordinates, a common factor on
    every axis leaves the score unchanged, so only the factors' ratios mean anything.
    ``show_progress``: a bar on stderr counting the scores.
    """
    if not (np.isfinite(step) and step > min_step > 1.0):
        raise InputError(f"the search needs step > min_step > 1, got {step} and {min_step}")
    table: list[dict] = []
    seen: dict[tuple, float] = {}
    # The number of scores is not known in advance: the bar counts them.
    bar = progress(None, "axis scales (held-out scores)", enabled=show_progress)

    def scored(c: float, factors: np.ndarray) -> float:
        key = (round(c, 12), *np.round(factors, 12))
        if key not in seen:
            value = float(score(c, factors))
            seen[key] = value
            finite = value if np.isfinite(value) else None
            table.append({"c": c, "axis_scales": factors.tolist(), "score": finite})
            bar.update(1)
        return seen[key]

    try:
        return _search(scored, shape, task_dim, step, min_step, max_rounds, table)
    finally:
        bar.close()


def _search(scored, shape, task_dim, step, min_step, max_rounds, table) -> AxisScaleSearch:
    """The rounds of :func:`search_axis_scales` on its memoised score ``scored``."""
    c, factors = float(shape), np.ones(task_dim)
    best = scored(c, factors)
    moves = [*range(task_dim), "c"]
    for _ in range(max_rounds):
        moved = False
        for move in moves:
            for f in (1.0 / step, step):
                while True:
                    c_new, f_new = (
                        (c * f, factors) if move == "c" else (c, _times(factors, move, f))
                    )
                    value = scored(c_new, f_new)
                    if not value < AXIS_SEARCH_GAIN * best:
                        break
                    best, c, factors, moved = value, c_new, f_new, True
        if not moved:
            step = float(np.sqrt(step))
            if step < min_step:
                break
    return AxisScaleSearch(c, tuple(float(f) for f in factors), best, table)


def _times(factors: np.ndarray, axis: int, f: float) -> np.ndarray:
    """``factors`` with axis ``axis``'s multiplied by ``f`` (a copy)."""
    out = factors.copy()
    out[axis] *= f
    return out
