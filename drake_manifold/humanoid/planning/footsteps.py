"""Footsteps of a KHR-1HV walk: the :class:`Footstep` record, random and user-given
footstep sequences, and :class:`FootstepSource`, the system that feeds them to the planner.

The planner's ``footsteps`` input is an abstract value: the walk's footsteps, a ``tuple``
of :class:`Footstep` in order (the planner takes entry ``k`` at the start of step ``k``;
a source may extend the tuple while the walk runs). :func:`random_footsteps` draws random
forward steps within the planner's range; :func:`footsteps_from_targets` wraps a user's
list of world footholds; :func:`footsteps_to_goal` plans a sequence that brings the robot to
a goal on the ground; :func:`load_footsteps` reads a CSV or JSON file of footholds and
:func:`check_footsteps_in_range` refuses footholds outside the learnt range, naming the step.

Frames and units: world x forward, y left, z up (the ground is z = 0); metres, radians.
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import Context, LeafSystem

from drake_manifold.errors import DataFileError, InputError, UnreachableGoalError, as_array
from drake_manifold.humanoid.robot.model import (
    JOINT_NAMES,
    other_side,
)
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
    "load_footsteps",
    "random_footsteps",
]

#: Step budget of :func:`footsteps_to_goal`.
DEFAULT_MAX_STEPS = 40
#: Most steps of one walk (and largest step budget). A step is 2.2 s simulated by default,
#: so 1000 steps are 2200 s: about 4 min at the walk's 10x real time on a quiet machine
#: (docs/results.md), a 45 MB plant-state log (51 numbers every 20 ms) and a recording of
#: 70,000 frames. Longer walks are campaigns of walks.
MAX_WALK_STEPS = 1000
#: Lateral spacing of the soles' centres where a goal walk stops (m).
GOAL_STANCE_WIDTH_M = 0.08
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
    (m) raises that lower bound (e.g. 0.02: every foot moves 4-5 cm per step). A
    ``min_step`` that is not finite, negative, or longer than the longest forward step the
    range allows (its upper dx less ``margin``) is refused, so every step is at least
    ``min_step`` long.

    Args:
        planner: gives the valid range of targets.
        n_steps: number of steps (>= 1).
        rng: a seeded ``numpy.random.Generator``, or an int seed for one.
        stance_xy: ``(2,)`` world position (m) of the first stance sole's centre.
        other_xy: ``(2,)`` world position (m) of the other (first swing) sole's centre.
        first_stance: stance foot of step 0.
        forward: draw non-negative step lengths.
        margin: inset (m) of the sampling box inside the planner's range.
        min_step: with ``forward``, the smallest dx (m) of a step in the stance-sole frame,
            in ``[0, longest forward step]`` (0: no least step).

    Returns:
        ``tuple`` of ``n_steps`` :class:`Footstep`; step ``k``'s stance foot stands on step
        ``k - 1``'s target.

    Raises:
        InputError: ``n_steps < 1``, or a ``min_step`` out of range (naming the range).
    """
    if int(n_steps) < 1:
        raise InputError(f"n_steps must be >= 1, got {n_steps}")
    min_step = check_min_step(min_step)
    rng = np.random.default_rng(rng) if not isinstance(rng, np.random.Generator) else rng
    feet = {first_stance: as_array(stance_xy, "stance_xy", (2,))}
    feet[other_side(first_stance)] = as_array(other_xy, "other_xy", (2,))
    stance = first_stance
    out = []
    for _ in range(int(n_steps)):
        lower, upper = _bounds(planner.footholds_range(stance))
        lower, upper = lower + margin, upper - margin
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

    The walk ends with both soles' centres :data:`GOAL_STANCE_WIDTH_M` apart, side by side
    around ``goal`` ``(x, y)`` (m, world; the robot does not turn). Each step puts the swing
    sole as close to its final place as the learnt footholds range of the stance foot
    (shrunk by ``margin``, m) allows; the plan stops when both soles are at their final
    places (within 1 mm).

    Raises :class:`~drake_manifold.errors.UnreachableGoalError` when that takes more than
    ``max_steps`` steps (at most :data:`MAX_WALK_STEPS`), before planning a step when the
    goal's distance alone needs more (:func:`goal_steps_lower_bound`);
    :class:`~drake_manifold.errors.InputError` for a bad goal or budget.
    """
    goal = as_array(goal, "goal", (2,))
    if not np.all(np.isfinite(goal)):
        raise InputError(f"the goal must be finite, got {goal}")
    max_steps = check_step_count(max_steps, "max_steps")
    feet = {first_stance: as_array(stance_xy, "stance_xy", (2,)).copy()}
    feet[other_side(first_stance)] = as_array(other_xy, "other_xy", (2,)).copy()
    half = 0.5 * GOAL_STANCE_WIDTH_M
    final = {"left": goal + [0.0, half], "right": goal - [0.0, half]}
    needed, reach = goal_steps_lower_bound(planner, feet, final)
    if needed > max_steps:
        count = f"at least {math.ceil(needed)}" if np.isfinite(needed) else "countless"
        raise UnreachableGoalError(
            f"the goal {goal.tolist()} m needs {count} steps, more than the budget of "
            f"{max_steps} (a budget is at most {MAX_WALK_STEPS}): a step puts the swing sole "
            f"at most {reach * 100:.1f} cm from the stance sole in the learnt footholds "
            f"range, and {_distance_text(needed * reach)}; give a nearer goal"
        )
    stance, out = first_stance, []
    while not all(np.linalg.norm(feet[s] - final[s]) <= 1e-3 for s in feet):
        if len(out) >= int(max_steps):
            raise UnreachableGoalError(
                f"the goal {goal.tolist()} m cannot be reached within {int(max_steps)} steps "
                f"in the learnt footholds range (each step puts the swing sole at most "
                f"{_max_stride(planner, stance, margin) * 100:.1f} cm ahead of the stance "
                "sole); give a nearer goal or more steps"
            )
        lower, upper = _bounds(planner.footholds_range(stance))
        swing = other_side(stance)
        rel = np.clip(final[swing] - feet[stance], lower + margin, upper - margin)
        feet[swing] = feet[stance] + rel
        out.append(Footstep(stance, (feet[swing][0], feet[swing][1])))
        stance = swing
    if not out:
        raise InputError(f"the robot already stands at the goal {goal.tolist()} m")
    return tuple(out)


def goal_steps_lower_bound(planner: StepPlanner, feet: dict, final: dict) -> tuple[float, float]:
    """``(n, reach)``: at least ``n`` steps bring the soles at ``feet`` to ``final`` (side:
    ``(2,)`` m, world), where ``reach`` (m) is the farthest a swing sole lands from its
    stance sole in the learnt footholds ranges (their farthest corner).

    Why: a step moves one sole to within ``reach`` of the other, so the soles' greatest
    distance from the start's farthest sole grows by at most ``reach`` a step; ``n`` is the
    distance still to cover over ``reach`` (``inf`` for an overflowing distance)."""
    reach = 0.0
    for side in ("left", "right"):
        lower, upper = _bounds(planner.footholds_range(side))
        corners = np.maximum(np.abs(lower), np.abs(upper))
        reach = max(reach, float(np.hypot(*corners)))
    origin = feet["left"]
    start = max(float(np.hypot(*(feet[s] - origin))) for s in feet)
    with np.errstate(over="ignore"):
        far = max(float(np.hypot(*(final[s] - origin))) for s in final)
    return max(0.0, far - start) / reach, reach


def _distance_text(metres: float) -> str:
    if np.isfinite(metres):
        return f"the goal is {metres:.3g} m beyond the feet"
    return "the goal's distance overflows a float"


def _max_stride(planner: StepPlanner, stance: str, margin: float) -> float:
    lower, upper = _bounds(planner.footholds_range(stance))
    return float(max(abs(lower[0]), abs(upper[0])) - margin)


def check_footsteps_in_range(
    planner: StepPlanner,
    footsteps: Sequence[Footstep],
    stance_xy: Sequence[float],
    other_xy: Sequence[float],
    rows: Sequence[str] | None = None,
) -> None:
    """Refuse footsteps whose target lies outside the learnt footholds range of its stance
    foot (relative to where that foot will stand: the start or its previous target), with
    an :class:`~drake_manifold.errors.InputError` naming the step (and ``rows[k]``, where
    it came from, e.g. ``"row 4 of plan.csv"``)."""
    if not footsteps:
        raise InputError("the footstep list is empty")
    _check_alternating(footsteps)
    first = footsteps[0].stance
    feet = {first: as_array(stance_xy, "stance_xy", (2,))}
    feet[other_side(first)] = as_array(other_xy, "other_xy", (2,))
    for k, step in enumerate(footsteps):
        lower, upper = _bounds(planner.footholds_range(step.stance))
        rel = step.xy - feet[step.stance]
        excess = np.maximum(lower - rel, 0.0) + np.maximum(rel - upper, 0.0)
        if np.any(excess > RANGE_TOL_M):
            where = f" ({rows[k]})" if rows is not None else ""
            raise InputError(
                f"footstep {k}{where}: target {list(step.target)} m is "
                f"{np.array2string(rel, precision=4)} m from the {step.stance} sole, "
                f"{float(np.linalg.norm(excess)) * 1000:.1f} mm outside the learnt footholds "
                f"range {np.array2string(lower, precision=3)}.."
                f"{np.array2string(upper, precision=3)} m (stance-sole frame)"
            )
        feet[step.swing] = step.xy


def load_footsteps(
    path: str | os.PathLike, first_stance: str = "left"
) -> tuple[tuple[Footstep, ...], list[str]]:
    """Read footholds from a CSV or JSON file.

    CSV: ``x,y[,stance]`` per row (world, m; ``left``/``right``), with or without a first
    line naming the columns (``x,y[,stance]`` in any order); blank lines are skipped, a
    UTF-8 byte-order mark is dropped, a row with extra cells is refused; rows are numbered
    by their line in the file. JSON: a list of ``[x, y]`` or of
    ``{"target": [x, y], "stance": ...}``, or an object with such a list under
    ``"footsteps"``. Without stances they alternate from ``first_stance``. Returns the
    footsteps and, per step, where it came from (``"row N of FILE"``/``"entry N of FILE"``).
    Raises :class:`~drake_manifold.errors.DataFileError` for an unreadable or malformed
    file, naming the row.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise DataFileError(f"cannot read the footsteps file {path}: {exc}") from None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = None
    # A NUL is no character of a text file; UTF-16 text of ASCII is full of them.
    if text is None or "\x00" in text:
        raise DataFileError(
            f"the footsteps file {path} is not UTF-8 text (a CSV or JSON file saved as "
            "UTF-8; UTF-16 and binary files are refused): save it as UTF-8"
        )
    if path.suffix.lower() == ".json":
        entries, label = _json_entries(text, path), "entry"
    else:
        entries, label = _csv_entries(text, path), "row"
    if not entries:
        raise DataFileError(f"{path}: no footsteps")
    stance, steps, rows = first_stance, [], []
    for k, (xy, given, number) in enumerate(entries):
        row = f"{label} {number} of {path.name}"
        try:
            step = Footstep(given or stance, (float(xy[0]), float(xy[1])))
        except (InputError, TypeError, ValueError, IndexError) as exc:
            raise DataFileError(f"{path}: footstep {k} ({row}): {exc}") from None
        steps.append(step)
        rows.append(row)
        stance = other_side(step.stance)
    try:
        _check_alternating(steps)
    except InputError as exc:
        raise DataFileError(f"{path}: {exc}") from None
    return tuple(steps), rows


def _csv_entries(text: str, path: Path) -> list:
    """``(xy, stance or None, line number)`` per footstep row of a CSV text.

    Rows are ``x,y[,stance]``; a first line naming the columns (``x``, ``y`` and optionally
    ``stance``, in any order) is a header, and a line of numbers is the first footstep. A
    UTF-8 byte-order mark is dropped; blank lines are skipped but counted, so that a row's
    number is its line in the file. A row with more cells than the columns is refused.
    """
    numbered = [
        (n, line) for n, line in enumerate(text.lstrip("\ufeff").splitlines(), 1) if line.strip()
    ]
    if not numbered:
        return []
    columns = ("x", "y", "stance")
    first = [cell.strip().lower() for cell in next(csv.reader([numbered[0][1]]))]
    if not _is_number(first[0]):
        if (
            not {"x", "y"} <= set(first)
            or not set(first) <= set(columns)
            or len(set(first)) < len(first)
        ):
            raise DataFileError(
                f"{path}: row {numbered[0][0]}: the CSV header needs columns x and y "
                f"(and optionally stance), got {','.join(first)!r}"
            )
        columns, numbered = tuple(first), numbered[1:]
    out = []
    for n, line in numbered:
        cells = [cell.strip() for cell in next(csv.reader([line]))]
        if len(cells) > len(columns) or len(cells) < 2:
            raise DataFileError(
                f"{path}: row {n}: expected {','.join(columns)} ({len(columns)} columns at "
                f"most, x and y needed), got {len(cells)}: {line.strip()!r}"
            )
        row = dict(zip(columns, cells, strict=False))
        if "x" not in row or "y" not in row:
            raise DataFileError(f"{path}: row {n}: x and y are missing in {line.strip()!r}")
        try:
            xy = (float(row["x"]), float(row["y"]))
        except ValueError:
            raise DataFileError(
                f"{path}: row {n}: x and y must be numbers, got {row['x']!r}, {row['y']!r}"
            ) from None
        out.append((xy, row.get("stance") or None, n))
    return out


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _json_entries(text: str, path: Path) -> list:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise DataFileError(f"{path}: not JSON: {exc}") from None
    if isinstance(data, dict):
        data = data.get("footsteps")
    if not isinstance(data, list):
        raise DataFileError(f"{path}: expected a list of footholds (or {{'footsteps': [...]}})")
    out = []
    for n, entry in enumerate(data):
        stance = None
        if isinstance(entry, dict):
            stance, entry = entry.get("stance"), entry.get("target")
        if not (isinstance(entry, list) and len(entry) == 2):
            raise DataFileError(f"{path}: entry {n}: expected [x, y], got {entry!r}")
        if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in entry):
            raise DataFileError(f"{path}: entry {n}: x and y must be numbers, got {entry!r}")
        out.append((entry, stance, n))
    return out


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
        _check_alternating(self.footsteps)
        self.DeclareAbstractOutputPort(
            "footsteps",
            lambda: AbstractValue.Make(self.footsteps),
            self._calc,
            prerequisites_of_calc={self.nothing_ticket()},
        )

    def _calc(self, context: Context, value: AbstractValue) -> None:
        value.set_value(self.footsteps)
