"""Footsteps of a KHR-1HV walk: the :class:`Footstep` record, random and user-given
footstep sequences, and :class:`FootstepSource`, the system that feeds them to the planner.

The planner's ``footsteps`` input is an abstract value: the walk's footsteps, a ``tuple``
of :class:`Footstep` in order (the planner takes entry ``k`` at the start of step ``k``;
a source may extend the tuple while the walk runs). :func:`random_footsteps` draws random
forward steps within the planner's range; :func:`footsteps_from_targets` wraps a user's
list of world footholds.

Frames and units: world x forward, y left, z up (the ground is z = 0); metres, radians.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import Context, LeafSystem

from drake_manifold.errors import InputError, as_array
from drake_manifold.humanoid.model import (
    JOINT_NAMES,
    other_side,
)

if TYPE_CHECKING:
    from drake_manifold.humanoid.step_planner import StepPlanner

__all__ = [
    "Footstep",
    "FootstepSource",
    "footsteps_from_targets",
    "random_footsteps",
]

_N = len(JOINT_NAMES)


# --------------------------------------------------------------------------------------
# Footsteps
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Footstep:
    """One step of a walk.

    Attributes:
        stance: ``"left"`` or ``"right"``: the foot that stays down and takes the weight;
            the other foot swings.
        target: ``(x, y)`` (m), the world-frame position of the swing sole's centre at
            touchdown (the ground is z = 0).
    """

    stance: str
    target: tuple[float, float]

    def __post_init__(self):
        if self.stance not in ("left", "right"):
            raise InputError(f"stance must be 'left' or 'right', got {self.stance!r}")
        xy = as_array(self.target, "footstep target", (2,))
        if not np.all(np.isfinite(xy)):
            raise InputError(f"footstep target must be finite, got {xy}")
        object.__setattr__(self, "target", (float(xy[0]), float(xy[1])))

    @property
    def swing(self) -> str:
        """The side of the swing foot."""
        return other_side(self.stance)

    @property
    def xy(self) -> np.ndarray:
        """The target as a ``(2,)`` array (m, world)."""
        return np.array(self.target)


def _check_alternating(footsteps: Sequence[Footstep]) -> None:
    for k in range(1, len(footsteps)):
        if footsteps[k].stance == footsteps[k - 1].stance:
            raise InputError(
                f"footsteps {k - 1} and {k} both stand on the {footsteps[k].stance} foot; a "
                "walk alternates stances (the swing foot of one step is the stance of the next)"
            )


def footsteps_from_targets(
    targets: Iterable[Sequence[float]], first_stance: str = "left"
) -> tuple[Footstep, ...]:
    """Footsteps for a user's list of world footholds ``[(x, y), ...]`` (m), stances
    alternating from ``first_stance`` (so the first target is for the other foot).

    Returns a ``tuple`` of :class:`Footstep`.
    """
    stance = first_stance
    out = []
    for xy in targets:
        out.append(Footstep(stance, tuple(as_array(xy, "foothold", (2,)))))
        stance = other_side(stance)
    if not out:
        raise InputError("the footstep list is empty")
    return tuple(out)


def random_footsteps(
    planner: StepPlanner,
    n_steps: int,
    rng: np.random.Generator | int,
    stance_xy: Sequence[float],
    other_xy: Sequence[float],
    first_stance: str = "left",
    forward: bool = True,
    margin: float = 0.003,
    min_step: float = 0.0,
) -> tuple[Footstep, ...]:
    """Random footsteps of a walk, alternating stances from ``first_stance``.

    Each target is drawn uniformly in ``planner.footholds_range(stance)`` (a box with
    ``lower``/``upper`` or a ``(lower, upper)`` pair: the swing sole's
    centre in the stance-sole frame, assumed x-forward: the walk does not turn) shrunk by
    ``margin`` (m) on every side, so that a stance foot that lands a few millimetres off its
    target still leaves the next target inside the learnt range. With ``forward`` the step's
    dx (in the stance-sole frame) is drawn in ``[max(lower, 0), upper]``: every step puts the
    swing foot level with or ahead of the stance foot, so the walk progresses; ``min_step``
    (m) raises that lower bound (e.g. 0.02: every foot moves 4-5 cm per step), never past
    the range's upper bound.

    Args:
        planner: gives the valid range of targets.
        n_steps: number of steps (>= 1).
        rng: a seeded ``numpy.random.Generator``, or an int seed for one.
        stance_xy: ``(2,)`` world position (m) of the first stance sole's centre.
        other_xy: ``(2,)`` world position (m) of the other (first swing) sole's centre.
        first_stance: stance foot of step 0.
        forward: draw non-negative step lengths.
        margin: inset (m) of the sampling box inside the planner's range.
        min_step: with ``forward``, the smallest dx (m) of a step in the stance-sole frame.

    Returns:
        ``tuple`` of ``n_steps`` :class:`Footstep`; step ``k``'s stance foot stands on step
        ``k - 1``'s target.
    """
    if int(n_steps) < 1:
        raise InputError(f"n_steps must be >= 1, got {n_steps}")
    rng = np.random.default_rng(rng) if not isinstance(rng, np.random.Generator) else rng
    feet = {first_stance: as_array(stance_xy, "stance_xy", (2,))}
    feet[other_side(first_stance)] = as_array(other_xy, "other_xy", (2,))
    stance = first_stance
    out = []
    for _ in range(int(n_steps)):
        lower, upper = _bounds(planner.footholds_range(stance))
        lower, upper = lower + margin, upper - margin
        if forward:
            lower[0] = min(max(lower[0], 0.0, float(min_step)), upper[0])
        if np.any(upper < lower):
            raise InputError(f"the footholds range {lower}..{upper} is empty after the margin")
        rel = rng.uniform(lower, upper)
        target = feet[stance] + rel
        out.append(Footstep(stance, (target[0], target[1])))
        feet[other_side(stance)] = target
        stance = other_side(stance)
    return tuple(out)


def _bounds(box) -> tuple[np.ndarray, np.ndarray]:
    """``(lower, upper)`` ``(2,)`` of a footholds range: a ``TaskRegion`` or a pair."""
    lower, upper = (box.lower, box.upper) if hasattr(box, "lower") else box
    return np.array(lower, dtype=float)[:2], np.array(upper, dtype=float)[:2]


class FootstepSource(LeafSystem):
    """A constant source of a walk's footsteps.

    Output port ``footstep_target`` (abstract): the ``tuple`` of :class:`Footstep` given at
    construction (step ``k`` is entry ``k``). It depends on nothing, so it is computed once.
    """

    def __init__(self, footsteps: Sequence[Footstep]):
        super().__init__()
        self.footsteps: tuple[Footstep, ...] = tuple(footsteps)
        if not self.footsteps or not all(isinstance(f, Footstep) for f in self.footsteps):
            raise InputError("FootstepSource needs a non-empty sequence of Footstep")
        _check_alternating(self.footsteps)
        self.DeclareAbstractOutputPort(
            "footstep_target",
            lambda: AbstractValue.Make(self.footsteps),
            self._calc,
            prerequisites_of_calc={self.nothing_ticket()},
        )

    def _calc(self, context: Context, value: AbstractValue) -> None:
        value.set_value(self.footsteps)
