"""Footsteps of a KHR-1HV walk: the :class:`Footstep` record, random and user-given
footstep sequences, and :class:`FootstepSource`, the system that feeds them to the planner.

The planner's ``footsteps`` input is an abstract value: the walk's footsteps, a ``tuple``
of :class:`Footstep` in order (the planner takes entry ``k`` at the start of step ``k``;
a source may extend the tuple while the walk runs). A footstep is a world target and the
swing sole's world heading. :func:`random_footsteps` draws random steps that turn (forward
only, or wandering both ways) within the planner's range; :func:`footsteps_from_targets`
wraps a user's list of world footholds; :func:`footsteps_to_goal` plans a sequence that
brings the robot to a goal on the ground, facing a heading; and
:func:`check_footsteps_in_range` refuses footholds outside the learnt range, naming the
step. :mod:`~drake_manifold.humanoid.planning.footstep_files` reads footholds from a CSV or
JSON file.

Frames and units: world x forward, y left, z up (the ground is z = 0); metres, radians.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import partial
from typing import TYPE_CHECKING

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import Context, LeafSystem

from drake_manifold.errors import InputError, UnreachableGoalError, as_array
from drake_manifold.humanoid.robot.model import (
    JOINT_NAMES,
    other_side,
)
from drake_manifold.humanoid.skills.task_space import YAW_LENGTH_M, wrap_angle
from drake_manifold.utils.callbacks import weak_method
from drake_manifold.utils.validation import is_whole_number

if TYPE_CHECKING:
    from drake_manifold.humanoid.planning.step_planner import StepPlanner

__all__ = [
    "MAX_WALK_STEPS",
    "Footstep",
    "FootstepSource",
    "check_footsteps_in_range",
    "check_step_count",
    "footsteps_from_targets",
    "footsteps_to_goal",
    "random_footsteps",
]

#: Step budget of :func:`footsteps_to_goal`.
DEFAULT_MAX_STEPS = 40
#: Most steps of one walk (and largest step budget). A step is 2.2 s simulated by default,
#: so 1000 steps are 2200 s: about 4 min at the walk's 10x real time on a quiet machine
#: (docs/results.md), a 45 MB plant-state log (51 numbers every 20 ms) and a recording of
#: 70,000 frames. Longer walks are campaigns of walks.
MAX_WALK_STEPS = 1000
#: Tolerance (m) of a given foothold on the learnt range's edge.
RANGE_TOL_M = 5e-4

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
        heading: the world yaw (rad) of the swing sole at touchdown (0: facing world +x,
            as the robot starts), finite, stored wrapped into ``(-pi, pi]``.
    """

    stance: str
    target: tuple[float, float]
    heading: float = 0.0

    def __post_init__(self):
        if self.stance not in ("left", "right"):
            raise InputError(f"stance must be 'left' or 'right', got {self.stance!r}")
        xy = as_array(self.target, "footstep target", (2,))
        if not np.all(np.isfinite(xy)):
            raise InputError(f"footstep target must be finite, got {xy}")
        heading = self.heading
        if isinstance(heading, bool) or not isinstance(heading, int | float | np.number):
            raise InputError(f"footstep heading must be a number (rad), got {heading!r}")
        if not math.isfinite(heading):
            raise InputError(f"footstep heading must be finite (rad), got {heading!r}")
        object.__setattr__(self, "target", (float(xy[0]), float(xy[1])))
        object.__setattr__(self, "heading", wrap_angle(float(heading)))

    @property
    def swing(self) -> str:
        """The side of the swing foot."""
        return other_side(self.stance)

    @property
    def xy(self) -> np.ndarray:
        """The target as a ``(2,)`` array (m, world)."""
        return np.array(self.target)

    @property
    def pose(self) -> np.ndarray:
        """``(x, y, heading)`` of the swing sole at touchdown, ``(3,)`` (m, m, rad; world)."""
        return np.array([*self.target, self.heading])


def sole_pose(pose: Sequence[float], what: str) -> np.ndarray:
    """A sole's ground pose ``(x, y, heading)`` ``(3,)`` (m, m, rad; world) from ``(x, y)``
    (heading 0: facing world +x) or ``(x, y, heading)``; an :class:`InputError` naming
    ``what`` for another shape or a value that is not finite."""
    p = np.asarray(pose, dtype=float).ravel() if _numeric(pose) else None
    if p is None or p.shape not in ((2,), (3,)) or not np.all(np.isfinite(p)):
        raise InputError(f"{what} must be (x, y) or (x, y, heading) (m, m, rad), got {pose!r}")
    # The heading wrapped to (-pi, pi]: unwrapped, a huge one rounds the yaw errors away.
    return np.array([p[0], p[1], wrap_angle(float(p[2])) if len(p) == 3 else 0.0])


def _numeric(value: object) -> bool:
    try:
        return np.asarray(value, dtype=float) is not None
    except (TypeError, ValueError):
        return False


def _rotation(heading: float) -> np.ndarray:
    c, s = math.cos(heading), math.sin(heading)
    return np.array([[c, -s], [s, c]])


def foothold_in_sole_frame(stance_pose: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """The ground pose ``pose`` ``(3,)`` (world ``(x, y, heading)``) as a foothold
    ``(dx, dy, psi)`` ``(3,)`` (m, m, rad) in the frame of a sole at ``stance_pose`` (world
    ``(x, y, heading)``): x forward along that sole's heading, ``psi`` wrapped into
    ``(-pi, pi]``. The planar counterpart of
    :func:`~drake_manifold.humanoid.systems.planner.target_in_sole_frame`."""
    d = _rotation(stance_pose[2]).T @ (np.asarray(pose[:2]) - stance_pose[:2])
    return np.array([d[0], d[1], wrap_angle(float(pose[2] - stance_pose[2]))])


def pose_of_foothold(stance_pose: np.ndarray, foothold: np.ndarray) -> np.ndarray:
    """The world ground pose ``(x, y, heading)`` ``(3,)`` of a foothold ``(dx, dy, psi)``
    of a sole at ``stance_pose``: the inverse of :func:`foothold_in_sole_frame`."""
    p = stance_pose[:2] + _rotation(stance_pose[2]) @ np.asarray(foothold[:2])
    return np.array([p[0], p[1], wrap_angle(float(stance_pose[2] + foothold[2]))])


def inverse_foothold(foothold: np.ndarray) -> np.ndarray:
    """Where the stance sole stands seen from the sole at ``foothold`` ``(dx, dy, psi)``
    (``(..., 3)``): the foothold the next step's weight shift starts from, ``(..., 3)``."""
    f = np.asarray(foothold, dtype=float)
    c, s = np.cos(f[..., 2]), np.sin(f[..., 2])
    dx, dy = f[..., 0], f[..., 1]
    return np.stack([-(c * dx + s * dy), s * dx - c * dy, -f[..., 2]], axis=-1)


def check_min_step(min_step: object, what: str = "min_step") -> float:
    """``min_step`` (m) as a float, finite and >= 0 (0: no least step); an
    :class:`InputError` naming ``what`` otherwise. The upper bound depends on the planner's
    footholds range and is checked by :func:`random_footsteps`."""
    try:
        value = float(min_step)
    except (TypeError, ValueError):
        value = math.nan
    if isinstance(min_step, bool) or not math.isfinite(value) or value < 0:
        raise InputError(f"{what} must be a finite length >= 0 m, got {min_step!r}")
    return value


def check_step_count(n: object, what: str) -> int:
    """``n`` as a number of steps, an integer in ``[1,`` :data:`MAX_WALK_STEPS` ``]``; an
    :class:`InputError` naming ``what`` otherwise."""
    if not is_whole_number(n) or n < 1:
        raise InputError(f"{what} must be >= 1 (a whole number), got {n!r}")
    if n > MAX_WALK_STEPS:
        raise InputError(
            f"{what} must be at most {MAX_WALK_STEPS}, got {int(n)}: a walk's time and memory "
            f"grow with its steps ({MAX_WALK_STEPS} steps simulate 2200 s, about 4 min at 10x "
            "real time, with a 45 MB state log); walk longer as several walks"
        )
    return int(n)


def check_alternating(footsteps: Sequence[Footstep]) -> None:
    for k in range(1, len(footsteps)):
        if footsteps[k].stance == footsteps[k - 1].stance:
            raise InputError(
                f"footsteps {k - 1} and {k} both stand on the {footsteps[k].stance} foot; a "
                "walk alternates stances (the swing foot of one step is the stance of the next)"
            )


def footsteps_from_targets(
    targets: Iterable[Sequence[float]], first_stance: str = "left"
) -> tuple[Footstep, ...]:
    """Footsteps for a user's list of world footholds ``[(x, y[, heading_deg]), ...]`` (m,
    m, DEGREES as in footstep files and scenarios; heading 0 when left out), stances
    alternating from ``first_stance`` (so the first target is for the other foot).

    Returns a ``tuple`` of :class:`Footstep`.
    """
    stance = first_stance
    out = []
    for xy in targets:
        entry = np.asarray(xy, dtype=float).ravel() if _numeric(xy) else None
        if entry is None or entry.shape not in ((2,), (3,)):
            raise InputError(f"a foothold is (x, y) or (x, y, heading_deg), got {xy!r}")
        heading = math.radians(entry[2]) if len(entry) == 3 else 0.0
        out.append(Footstep(stance, (entry[0], entry[1]), heading))
        stance = other_side(stance)
    if not out:
        raise InputError("the footstep list is empty")
    return tuple(out)


#: Mean run (steps) of a random walk's turn one way: each yaw is drawn on the run's side of
#: the range, the side flipping with probability ``1 / TURN_RUN_STEPS`` after each step once
#: the headings span :data:`WANDER_DEG`, so headings wander instead of averaging out (20
#: steps span 32-75 deg on seeds 0-199 with the current region).
TURN_RUN_STEPS = 8
WANDER_DEG = 30.0
#: Fraction of a wandering random walk's steps taken at the longest step length, forward or
#: backward (``random_footsteps(long_steps=...)``): with uniform lengths alone a 20-step walk
#: often misses the ends of the range, and the ends are where a walk is hardest to track.
WANDER_LONG_STEPS = 0.5


def footholds_box(planner: StepPlanner, stance: str) -> tuple[np.ndarray, np.ndarray]:
    """``(lower, upper)`` ``(3,)`` of ``planner.footholds_range(stance)`` (a ``TaskRegion`` or
    a pair) of footholds ``(dx, dy, psi)`` (m, m, rad); one without the yaw is refused."""
    box = planner.footholds_range(stance)
    lower, upper = (box.lower, box.upper) if hasattr(box, "lower") else box
    lower, upper = np.array(lower, dtype=float).ravel(), np.array(upper, dtype=float).ravel()
    if lower.shape != (3,) or upper.shape != (3,):
        raise InputError(
            f"the planner's footholds range must be 3-D (dx, dy, psi), got {lower.size} "
            "coordinates: a planner learnt before the sole's yaw joined the stepping tasks"
        )
    return lower, upper


def _inset(lower: np.ndarray, upper: np.ndarray, margin: float):
    """The box shrunk by ``margin`` m, the yaw by ``margin / YAW_LENGTH_M`` rad."""
    inset = margin * np.array([1.0, 1.0, 1.0 / YAW_LENGTH_M])
    return lower + inset, upper - inset


def _in_box(f: np.ndarray, lower: np.ndarray, upper: np.ndarray):
    """Whether footholds ``f`` ``(..., 3)`` lie in the box."""
    return np.all((f >= lower) & (f <= upper), axis=-1)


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
    long_steps: float = 0.0,
) -> tuple[Footstep, ...]:
    """Random footsteps of a walk that turns and meanders, stances alternating from
    ``first_stance``.

    Each step's foothold ``(dx, dy, psi)`` is drawn uniformly in the planner's 3-D
    ``footholds_range(stance)`` (in the stance sole's frame: x forward along its heading),
    shrunk by ``margin`` (m) on every side and the yaw by ``margin / YAW_LENGTH_M`` (rad),
    so that a stance foot that lands a few millimetres off its target still leaves the next
    target inside the learnt range. Two conditions shape the draw:

    - the yaw lies on the side of the current turn (the first turn lasts until the headings
      span :data:`WANDER_DEG`, then the side flips with probability ``1 / TURN_RUN_STEPS``
      after each step), so headings wander;
    - the stance sole, seen from the landed swing sole, lies in the shrunk range of the
      next step's stance (:func:`inverse_foothold`): the next step's weight shift starts
      inside the learnt range too (a turned step moves it sideways). A draw that misses is
      drawn again (uniform on the intersection).

    With ``forward`` the step's dx is drawn in ``[max(lower, 0, min_step), upper]``: every
    step puts the swing foot level with or ahead of the stance foot along the stance sole's
    heading, so the walk progresses (``min_step``, m, e.g. 0.02). A ``min_step`` that is not
    finite, negative, or longer than the longest forward step the range allows (its upper
    dx less ``margin``) is refused.

    ``long_steps`` is the fraction of steps (in [0, 1]) whose dx is the longest the shrunk
    range allows: forward, the upper dx; without ``forward``, the upper or the lower dx (the
    longest backward step) with equal chance. The others are drawn as above. With
    ``long_steps`` of 0.5 and no ``forward`` a walk of 20 steps reaches both ends of the
    step lengths (unless no fit leaves the next step in range: then the step is drawn as
    the others are).

    Args:
        planner: gives the valid range of footholds (``footholds_range``).
        n_steps: number of steps (>= 1).
        rng: a seeded ``numpy.random.Generator``, or an int seed for one.
        stance_xy: the first stance sole's ``(x, y)`` (m, world; heading 0) or ``(x, y,
            heading)`` (m, m, rad).
        other_xy: the other (first swing) sole's, the same way.
        first_stance: stance foot of step 0.
        forward: draw non-negative step lengths.
        margin: inset (m) of the sampling box inside the planner's range.
        min_step: with ``forward``, the smallest dx (m) of a step in the stance-sole frame.
        long_steps: fraction of steps at the longest dx (see above).

    Returns:
        ``tuple`` of ``n_steps`` :class:`Footstep` (world targets and headings); step
        ``k``'s stance foot stands on step ``k - 1``'s target.

    Raises:
        InputError: ``n_steps < 1``, a ``min_step`` out of range (naming the range), a
            ``long_steps`` outside [0, 1], or a range with no foothold left after the margin.
    """
    if not is_whole_number(n_steps) or int(n_steps) < 1:
        raise InputError(f"n_steps must be >= 1, got {n_steps}")
    min_step = check_min_step(min_step)
    long_steps = check_long_steps(long_steps)
    rng = np.random.default_rng(rng) if not isinstance(rng, np.random.Generator) else rng
    feet = {first_stance: sole_pose(stance_xy, "stance_xy")}
    feet[other_side(first_stance)] = sole_pose(other_xy, "other_xy")
    stance, out = first_stance, []
    turn = 1.0 if rng.random() < 0.5 else -1.0
    headings = [feet[first_stance][2]]  # unwrapped
    long_ends = [0, 0]  # long steps taken forward, backward
    for _ in range(int(n_steps)):
        lower, upper = _inset(*footholds_box(planner, stance), margin)
        if forward:
            if min_step > upper[0]:
                raise InputError(
                    f"min_step {min_step:g} m is longer than the longest forward step the "
                    f"{stance} stance's footholds range allows ({upper[0]:.4f} m, "
                    f"{margin:g} m inside its edge): give at most {upper[0]:.4f}"
                )
            lower[0] = max(lower[0], 0.0, min_step)
        if np.any(upper < lower):
            raise InputError(f"the footholds range {lower}..{upper} is empty after the margin")
        swing = other_side(stance)
        next_box = _inset(*footholds_box(planner, swing), margin)
        rel = None
        if long_steps > 0.0 and rng.random() < long_steps:
            backward = _long_step_backward(rng, forward, long_ends)
            dx = lower[0] if backward else upper[0]
            rel = _draw_foothold(rng, lower, upper, next_box, turn, dx=dx, strict=False)
            if rel is not None:
                long_ends[int(backward)] += 1
        if rel is None:
            rel = _draw_foothold(rng, lower, upper, next_box, turn)
        feet[swing] = pose_of_foothold(feet[stance], rel)
        out.append(Footstep(stance, (feet[swing][0], feet[swing][1]), feet[swing][2]))
        stance = swing
        headings.append(headings[-1] + rel[2])
        spanned = math.degrees(max(headings) - min(headings)) >= WANDER_DEG
        if spanned and rng.random() < 1.0 / TURN_RUN_STEPS:
            turn = -turn
    return tuple(out)


def _long_step_backward(rng: np.random.Generator, forward: bool, long_ends: list) -> bool:
    """Whether a long step goes to the backward end: never for a forward walk, else the
    end taken fewer times so far (``long_ends``: forward, backward counts; a tie is a coin
    toss), so that a short walk reaches both."""
    if forward:
        return False
    if long_ends[0] != long_ends[1]:
        return long_ends[1] < long_ends[0]
    return bool(rng.random() < 0.5)


def check_long_steps(long_steps: object) -> float:
    """``long_steps`` as a float in [0, 1] (the fraction of a random walk's steps at the
    longest step length); anything else is refused with an :class:`InputError`."""
    ok = _numeric(long_steps) and not isinstance(long_steps, (bool, np.bool_))
    ok = ok and np.ndim(long_steps) == 0 and 0.0 <= float(long_steps) <= 1.0
    if not ok:
        raise InputError(f"long_steps must be a fraction in [0, 1], got {long_steps!r}")
    return float(long_steps)


def _draw_foothold(
    rng,
    lower,
    upper,
    next_box,
    turn: float,
    tries: int = 20,
    dx: float | None = None,
    strict: bool = True,
) -> np.ndarray | None:
    """A foothold in the box ``lower..upper`` whose inverse lies in ``next_box``: the yaw
    uniform on the side ``turn`` (+1: left, -1: right; the whole yaw range when that side
    is empty), then ``(dx, dy)`` uniform among those that fit with it (50 draws a yaw), the
    dx fixed at ``dx`` (m) when given. The yaw is drawn first so that the narrow fit of long
    turned steps does not make large turns rare. When ``tries`` yaws find none: an
    :class:`InputError` if ``strict``, else None."""
    lo, hi = lower.copy(), upper.copy()
    if turn > 0 and hi[2] > 0:
        lo[2] = max(lo[2], 0.0)
    elif turn < 0 and lo[2] < 0:
        hi[2] = min(hi[2], 0.0)
    for _ in range(tries):
        f = rng.uniform(lo, hi, size=(50, 3))
        f[:, 2] = f[0, 2]
        if dx is not None:
            f[:, 0] = dx
        ok = _in_box(inverse_foothold(f), *next_box)
        if np.any(ok):
            return f[np.argmax(ok)]
    if not strict:
        return None
    raise InputError(
        f"no foothold in the range {lower}..{upper} leaves the stance sole inside the next "
        "step's range: the footholds range is too narrow for the margin"
    )


def goal_stance_width(planner: StepPlanner) -> float:
    """Spacing (m) of the soles' centres where a goal walk stops: the middle of the
    footholds range's lateral extent (both stances), so that either sole can stand there."""
    boxes = [footholds_box(planner, side) for side in ("left", "right")]
    return float(np.mean([0.5 * (abs(lo[1]) + abs(hi[1])) for lo, hi in boxes]))


def footsteps_to_goal(
    planner: StepPlanner,
    goal: Sequence[float],
    stance_xy: Sequence[float],
    other_xy: Sequence[float],
    first_stance: str = "left",
    max_steps: int = DEFAULT_MAX_STEPS,
    margin: float = 0.003,
) -> tuple[Footstep, ...]:
    """Footsteps within the learnt range that bring the robot to ``goal`` on the ground.

    ``goal`` is ``(x, y)`` (m, world) or ``(x, y, heading)`` (m, m, rad): the walk ends with
    both soles facing ``heading`` (default: the soles' heading at the start, their mean),
    side by side around ``(x, y)``, their centres :func:`goal_stance_width` apart. Each step
    takes the foothold in the stance foot's footholds range (shrunk by ``margin``, m, the
    yaw by ``margin / YAW_LENGTH_M``; its stance sole seen from it inside the next step's
    range too, :func:`inverse_foothold`) nearest the swing sole's final place, with the yaw
    scaled by :data:`YAW_LENGTH_M`: the longest steps the range allows toward the goal,
    the sole turned as far as it allows to face the goal (or away from it, walking backward,
    when the goal lies behind the stance sole) until the goal is within
    :data:`APPROACH_STEPS` longest steps, then to the final heading (turning in place, the
    yaw weighted by :data:`TURN_WEIGHT_M`).
    The plan stops when both soles are at their final poses (within 1 mm, the yaw scaled).

    Raises :class:`~drake_manifold.errors.UnreachableGoalError` when that takes more than
    ``max_steps`` steps (at most :data:`MAX_WALK_STEPS`), before planning a step when the
    goal's distance or turn alone needs more (:func:`goal_steps_lower_bound`);
    :class:`~drake_manifold.errors.InputError` for a bad goal or budget.
    """
    given = sole_pose(goal, "the goal")
    max_steps = check_step_count(max_steps, "max_steps")
    feet = {first_stance: sole_pose(stance_xy, "stance_xy")}
    feet[other_side(first_stance)] = sole_pose(other_xy, "other_xy")
    heading = given[2] if len(np.ravel(goal)) == 3 else _mean_heading(feet)
    goal = np.array([given[0], given[1], heading])
    final = _final_poses(goal[:2], heading, goal_stance_width(planner))
    needed, reach, turn = goal_steps_lower_bound(planner, feet, final)
    if needed > max_steps:
        count = f"at least {math.ceil(needed)}" if np.isfinite(needed) else "countless"
        raise UnreachableGoalError(
            f"the goal {_goal_text(goal)} needs {count} steps, more than the budget of "
            f"{max_steps} (a budget is at most {MAX_WALK_STEPS}): a step puts the swing sole "
            f"at most {reach * 100:.1f} cm from the stance sole and turns it at most "
            f"{math.degrees(turn):.1f} deg in the learnt footholds range, and "
            f"{_distance_text(feet, final)}; give a nearer goal"
        )
    boxes = {side: _inset(*footholds_box(planner, side), margin) for side in ("left", "right")}
    stride = min(float(boxes[s][1][0]) for s in boxes)
    # Turning to the final heading only near the goal walks far goals with the longest steps;
    # a goal a few strides to the side is nearer walked to facing it and turned at.
    walk = partial(_goal_walk, boxes=boxes, turn=turn, max_steps=max_steps)
    plans = [
        walk(dict(feet), final, goal, first_stance, approach=steps * stride)
        for steps in (APPROACH_STEPS, NEAR_APPROACH_STEPS)
    ]
    plans.append(
        _turn_walk_turn(walk, dict(feet), final, goal, first_stance, goal_stance_width(planner))
    )
    plans = [plan for plan in plans if plan is not None and len(plan) <= max_steps]
    if not plans:
        raise UnreachableGoalError(
            f"the goal {_goal_text(goal)} cannot be reached within {int(max_steps)} steps "
            f"in the learnt footholds range (each step puts the swing sole at most "
            f"{stride * 100:.1f} cm ahead of the stance sole and turns it at most "
            f"{math.degrees(turn):.1f} deg); give a nearer goal or more steps"
        )
    out = min(plans, key=len)
    if not out:
        raise InputError(f"the robot already stands at the goal {_goal_text(goal)}")
    return tuple(out)


def _turn_walk_turn(walk, feet: dict, final: dict, goal: np.ndarray, stance: str, width: float):
    """The other plan :func:`footsteps_to_goal` weighs: turn in place to face the goal (or
    away from it, to walk backward, whichever turns less), walk to it facing so, then turn in
    place to its heading, each leg a :func:`_goal_walk` to side-by-side soles; None when a
    leg exceeds the budget."""
    mid = 0.5 * (feet["left"][:2] + feet["right"][:2])
    bearing = math.atan2(goal[1] - mid[1], goal[0] - mid[0])
    if abs(wrap_angle(bearing - _mean_heading(feet))) > 0.5 * math.pi:
        bearing = wrap_angle(bearing + math.pi)
    legs = [(mid, bearing), (goal[:2], bearing), (goal[:2], goal[2])]
    out: list[Footstep] = []
    for k, (xy, heading) in enumerate(legs):
        place = final if k == len(legs) - 1 else _final_poses(np.asarray(xy), heading, width)
        steps = walk(feet, place, np.array([*xy, heading]), stance, approach=math.inf)
        if steps is None:
            return None
        out += steps
        stance = other_side(steps[-1].stance) if steps else stance
    return out


def _goal_walk(
    feet: dict, final: dict, goal: np.ndarray, stance: str, approach: float,
    boxes: dict, turn: float, max_steps: int,
) -> list[Footstep] | None:  # fmt: skip
    """:func:`footsteps_to_goal`'s steps from the soles ``feet`` to their ``final`` poses,
    facing the goal's bearing until the soles' midpoint is within ``approach`` (m) of it,
    then its heading; None when that takes more than ``max_steps`` steps."""
    heading, out, near = goal[2], [], False
    while not all(_pose_distance(feet[s], final[s]) <= 1e-3 for s in feet):
        if len(out) >= int(max_steps):
            return None
        swing = other_side(stance)
        mid = 0.5 * (feet["left"][:2] + feet["right"][:2])
        bearing = math.atan2(goal[1] - mid[1], goal[0] - mid[0])
        if abs(wrap_angle(bearing - feet[stance][2])) > 0.5 * math.pi:
            # The range steps as far back as forward: walk backward rather than turn round.
            bearing = wrap_angle(bearing + math.pi)
        # Once near, stay near: the bearing of a goal close by swings about.
        near = near or np.hypot(*(goal[:2] - mid)) <= approach
        wanted = np.array([*final[swing][:2], heading if near else bearing])
        misaligned = abs(wrap_angle(wanted[2] - feet[stance][2])) > 0.5 * turn
        weight = TURN_WEIGHT_M if near or misaligned else YAW_LENGTH_M
        rel = _nearest_foothold(feet[stance], wanted, boxes[stance], boxes[swing], weight)
        feet[swing] = pose_of_foothold(feet[stance], rel)
        out.append(Footstep(stance, (feet[swing][0], feet[swing][1]), feet[swing][2]))
        stance = swing
    return out


#: Weight (m/rad) of the heading in the choice of a goal walk's footholds near the goal:
#: large, so that the soles turn to the final heading as fast as the range allows and the
#: feet then close in on their places (with :data:`YAW_LENGTH_M` a sole turned away from
#: its place creeps sideways in the narrow lateral range instead).
TURN_WEIGHT_M = 1.0
#: A goal walk turns to the final heading within this many of its longest steps of the
#: goal: there, turning in place; farther, the soles' lateral range (about 1 cm) leaves a
#: sole turned early creeping sideways to its place.
APPROACH_STEPS = 1.5
#: A second plan turns to the final heading only within this many longest steps of the goal
#: (the shorter plan is walked: at 0.3 m diagonally it saves two steps).
NEAR_APPROACH_STEPS = 0.25


def _goal_text(goal: np.ndarray) -> str:
    return f"({goal[0]:g}, {goal[1]:g}) m heading {math.degrees(goal[2]):g} deg"


def _mean_heading(feet: dict) -> float:
    return float(np.angle(sum(np.exp(1j * f[2]) for f in feet.values())))


def _final_poses(xy: np.ndarray, heading: float, width: float) -> dict[str, np.ndarray]:
    left = _rotation(heading) @ np.array([0.0, 0.5 * width])
    return {
        "left": np.array([*(xy + left), heading]),
        "right": np.array([*(xy - left), heading]),
    }


def _pose_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Distance (m) of two ground poses, the yaw scaled by :data:`YAW_LENGTH_M`."""
    return float(np.hypot(np.hypot(*(a[:2] - b[:2])), YAW_LENGTH_M * wrap_angle(a[2] - b[2])))


def _nearest_foothold(
    stance: np.ndarray, wanted: np.ndarray, box, next_box, weight: float
) -> np.ndarray:
    """The foothold ``(3,)`` in ``box`` whose inverse lies in ``next_box`` nearest the world
    pose ``wanted`` ``(3,)`` (the yaw scaled by ``weight``, m/rad): the wanted one when it
    fits, else the best of the box clipped to it and a 15 x 7 x 15 grid of the box."""
    lower, upper = box
    target = foothold_in_sole_frame(stance, wanted)
    clipped = np.clip(target, lower, upper)
    if np.allclose(clipped, target) and _in_box(inverse_foothold(target), *next_box):
        return target
    axes = [np.linspace(lower[i], upper[i], n) for i, n in enumerate((15, 7, 15))]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    yaws = np.unique(np.concatenate([axes[2], [clipped[2]]]))
    extra = np.column_stack([np.repeat(clipped[None, :2], len(yaws), 0), yaws])
    candidates = np.vstack([extra, grid])
    candidates = candidates[_in_box(inverse_foothold(candidates), *next_box)]
    if not len(candidates):
        raise InputError("no foothold of the range leaves the stance sole in the next range")
    scale = np.array([1.0, 1.0, weight])
    cost = np.sum(((candidates - target) * scale) ** 2, axis=1)
    return candidates[int(np.argmin(cost))]


def goal_steps_lower_bound(
    planner: StepPlanner, feet: dict, final: dict
) -> tuple[float, float, float]:
    """``(n, reach, turn)``: at least ``n`` steps bring the soles at ``feet`` to ``final``
    (side: ``(2,)`` or ``(3,)`` ground pose, m and rad, world), where ``reach`` (m) is the
    farthest a swing sole lands from its stance sole in the learnt footholds ranges (their
    farthest corner) and ``turn`` (rad) the most it turns from the stance sole's heading.

    Why: a step moves one sole to within ``reach`` of the other, so the soles' greatest
    distance from the start's farthest sole grows by at most ``reach`` a step; and it turns
    one sole to within ``turn`` of the other's heading, so the smaller of the soles'
    heading errors shrinks by at most ``turn`` a step. ``n`` is the larger of the distance
    still to cover over ``reach`` and that heading error over ``turn`` (``inf`` for an
    overflowing distance)."""
    reach, turn = 0.0, 0.0
    for side in ("left", "right"):
        lower, upper = footholds_box(planner, side)
        corners = np.maximum(np.abs(lower), np.abs(upper))
        reach = max(reach, float(np.hypot(corners[0], corners[1])))
        turn = max(turn, float(corners[2]))
    origin = np.asarray(feet["left"][:2], dtype=float)
    start = max(float(np.hypot(*(np.asarray(feet[s][:2]) - origin))) for s in feet)
    with np.errstate(over="ignore", invalid="ignore"):
        far = max(float(np.hypot(*(np.asarray(final[s][:2]) - origin))) for s in final)
    n = max(0.0, far - start) / reach
    if all(len(feet[s]) == 3 and len(final[s]) == 3 for s in ("left", "right")):
        error = min(abs(wrap_angle(final[s][2] - feet[s][2])) for s in ("left", "right"))
        n = max(n, error / turn if turn > 0 else (math.inf if error > 0 else 0.0))
    return n, reach, turn


def _distance_text(feet: dict, final: dict) -> str:
    origin = np.asarray(feet["left"][:2])
    with np.errstate(over="ignore", invalid="ignore"):
        metres = max(float(np.hypot(*(np.asarray(final[s][:2]) - origin))) for s in final)
    turn = min(abs(wrap_angle(final[s][2] - feet[s][2])) for s in ("left", "right"))
    if np.isfinite(metres):
        return f"the goal is {metres:.3g} m away and {math.degrees(turn):.0f} deg around"
    return "the goal's distance overflows a float"


def check_footsteps_in_range(
    planner: StepPlanner,
    footsteps: Sequence[Footstep],
    stance_xy: Sequence[float],
    other_xy: Sequence[float],
    rows: Sequence[str] | None = None,
) -> None:
    """Refuse footsteps whose foothold ``(dx, dy, psi)`` lies outside the learnt footholds
    range of its stance foot (relative to where that foot will stand: the start or its
    previous target and heading), or, for a step another step follows, whose stance sole
    seen from the landed sole (:func:`inverse_foothold`, where the next weight shift
    starts) lies outside the next stance's range: an
    :class:`~drake_manifold.errors.InputError` naming the step (and ``rows[k]``, where it
    came from, e.g. ``"row 4 of plan.csv"``) and the distance outside the box with the yaw
    scaled by :data:`YAW_LENGTH_M`. ``stance_xy``/``other_xy``: ``(x, y)`` or ``(x, y,
    heading)`` (m, m, rad)."""
    if not footsteps:
        raise InputError("the footstep list is empty")
    check_alternating(footsteps)
    first = footsteps[0].stance
    feet = {first: sole_pose(stance_xy, "stance_xy")}
    feet[other_side(first)] = sole_pose(other_xy, "other_xy")
    for k, step in enumerate(footsteps):
        rel = foothold_in_sole_frame(feet[step.stance], step.pose)
        checks = [(rel, step.stance, "target", "")]
        if k + 1 < len(footsteps):
            next_start = ", where the next step starts,"
            checks.append((inverse_foothold(rel), step.swing, f"{step.stance} sole", next_start))
        for foothold, side, seen, note in checks:
            lower, upper = footholds_box(planner, side)
            excess = np.maximum(lower - foothold, 0.0) + np.maximum(foothold - upper, 0.0)
            excess *= [1.0, 1.0, YAW_LENGTH_M]
            if np.any(excess > RANGE_TOL_M):
                where = f" ({rows[k]})" if rows is not None else ""
                raise InputError(
                    f"footstep {k}{where}: the {seen} at {_foothold_text(foothold)}{note} from "
                    f"the {side} sole is {float(np.linalg.norm(excess)) * 1000:.1f} mm outside "
                    f"the learnt footholds range {_foothold_text(lower)}.."
                    f"{_foothold_text(upper)} (stance-sole frame; the yaw counted at "
                    f"{YAW_LENGTH_M:g} m/rad)"
                )
        feet[step.swing] = step.pose


def _foothold_text(f: np.ndarray) -> str:
    return f"({f[0]:.4f}, {f[1]:.4f}) m {math.degrees(f[2]):.1f} deg"


class FootstepSource(LeafSystem):
    """A constant source of a walk's footsteps.

    .. pydrake_system::

        name: FootstepSource
        output_ports:
        - footsteps

    Output port ``footsteps`` (abstract): all the walk's footsteps, the ``tuple`` of
    :class:`Footstep` given at construction (step ``k`` is entry ``k``). It depends on
    nothing, so it is computed once.
    """

    def __init__(self, footsteps: Sequence[Footstep]):
        super().__init__()
        self.footsteps: tuple[Footstep, ...] = tuple(footsteps)
        if not self.footsteps or not all(isinstance(f, Footstep) for f in self.footsteps):
            raise InputError("FootstepSource needs a non-empty sequence of Footstep")
        check_alternating(self.footsteps)
        footsteps = self.footsteps  # the allocator must not hold the system (weak_method)
        self.DeclareAbstractOutputPort(
            "footsteps",
            lambda: AbstractValue.Make(footsteps),
            weak_method(self._calc),
            prerequisites_of_calc={self.nothing_ticket()},
        )

    def _calc(self, context: Context, value: AbstractValue) -> None:
        value.set_value(self.footsteps)
