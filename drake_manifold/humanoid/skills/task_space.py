"""The task spaces of the KHR-1HV's stepping skills: regions, mirroring and goal paths.

Pure numpy: the Drake programs (:mod:`drake_manifold.humanoid.skills.programs`), the demo generator
(:mod:`drake_manifold.humanoid.skills.stepping`) and the step planner
(:mod:`drake_manifold.humanoid.planning.step_planner`) all take their task-space definitions from
here, so the planner needs neither of the first two (docs/DESIGN.md §5.6).

Task values live in the STANCE-sole frame (x forward, y left, z up; metres):

- **swing** ``x = (px, py, pz)``: the swing sole's position;
- **weight shift** ``x = (dx, dy, s)``: the other sole at ``(dx, dy)`` on the ground and
  ``s`` (dimensionless) the CoM ground projection's progress from the other sole's centre
  (``s = 0``) to the stance sole's (``s = 1``).

Everything is defined for the LEFT stance (the right foot steps, so ``y < 0``); the right
stance is its mirror image, ``y -> -y`` for both skills (:func:`mirror_task`).
"""

from __future__ import annotations

import numpy as np

from drake_manifold.errors import InputError, as_array
from drake_manifold.skills.skill import TaskRegion

__all__ = [
    "MAX_CLEARANCE",
    "MIN_CLEARANCE",
    "PHASES",
    "REACH_LOWER_LEFT",
    "REACH_S",
    "REACH_UPPER_LEFT",
    "STANCES",
    "SWING_APEX",
    "SWING_REGION_LEFT",
    "WEIGHT_SHIFT_REGION_LEFT",
    "check_stance",
    "mirror_goal",
    "mirror_region",
    "mirror_task",
    "phase_region",
    "region_for",
    "smoothstep",
    "step_goal_paths",
    "swing_goals",
    "weight_shift_goals",
]

#: The phases of a step, in the order they run: shift the weight onto the stance foot, then
#: swing the other foot.
PHASES: tuple[str, str] = ("weight_shift", "swing")
#: The stance feet.
STANCES: tuple[str, str] = ("left", "right")

# --- regions of support (where the demos' goals were drawn) -------------------------------
#: Swing, left stance (right foot swings), metres in the left-sole frame: step length
#: dx in [-3, 3] cm (so steps of 0-6 cm between start and goal footholds), sole centres
#: 7-9 cm apart laterally (the soles are 61 mm wide: the inner edges stay >= 9 mm apart),
#: swing height z in [0, 3] cm. No turning (the swing sole is yaw-aligned).
SWING_REGION_LEFT = TaskRegion(np.array([-0.03, -0.09, 0.0]), np.array([0.03, -0.07, 0.03]))
#: Weight shift, left stance: the right sole at (dx, dy) (m) as for the swing, s in [0, 1].
WEIGHT_SHIFT_REGION_LEFT = TaskRegion(np.array([-0.03, -0.09, 0.0]), np.array([0.03, -0.07, 1.0]))
_REGIONS_LEFT = {"swing": SWING_REGION_LEFT, "weight_shift": WEIGHT_SHIFT_REGION_LEFT}

# --- reach (beyond it a goal is refused as unreachable) ------------------------------------
#: Box (m, left-sole frame; y mirrored for the right stance) of other-sole positions the
#: legs can reach: step length ``|dx|`` <= 10 cm, lateral distance 5-16 cm, swing height -5 mm to
#: 8 cm. Goals inside it may still be infeasible; the skills report those as solver failures.
REACH_LOWER_LEFT = np.array([-0.10, -0.16, -0.005])
REACH_UPPER_LEFT = np.array([0.10, -0.05, 0.08])
#: Range of the weight-shift fraction ``s`` that counts as reachable (dimensionless).
REACH_S = (-0.5, 1.5)

# --- the swing arc ---------------------------------------------------------------------------
#: Apex (m) of the demos' swing arc above the ground: 2.2 cm.
SWING_APEX = 0.022
#: The smallest swing-foot apex the demos and the planner accept (m); with it the sole
#: clears the ground by at least 1.5 cm.
MIN_CLEARANCE = 0.015
#: The largest swing apex the planner accepts (m).
MAX_CLEARANCE = 0.05


def check_stance(stance: str) -> str:
    """``stance`` itself if it is ``"left"`` or ``"right"``, else an :class:`InputError`."""
    if stance not in STANCES:
        raise InputError(f"stance must be 'left' or 'right', got {stance!r}")
    return stance


def mirror_task(x: np.ndarray) -> np.ndarray:
    """A copy of task values or footholds ``x`` (``(..., k)``, ``k >= 2``) with y -> -y: the
    same goal for the other stance foot (swing and weight shift alike; ``s`` unchanged)."""
    x = np.array(x, dtype=float)
    x[..., 1] *= -1.0
    return x


def mirror_goal(x: np.ndarray) -> np.ndarray:
    """A goal ``(3,)`` or goals ``(N, 3)`` of the other stance's skill: y -> -y (checked
    input, :class:`InputError` for other shapes or NaN)."""
    return mirror_task(as_array(x, "goal x", (3,), allow_batch=True))


def mirror_region(region: TaskRegion) -> TaskRegion:
    """The box ``region`` with its y axis mirrored (its bounds swap)."""
    lo, hi = mirror_task(region.lower), mirror_task(region.upper)
    return TaskRegion(np.minimum(lo, hi), np.maximum(lo, hi))


def region_for(region_left: TaskRegion, stance: str) -> TaskRegion:
    """A left-stance region for ``stance``: itself for ``"left"``, mirrored for ``"right"``."""
    return region_left if check_stance(stance) == "left" else mirror_region(region_left)


def phase_region(phase: str, stance: str = "left") -> TaskRegion:
    """The region of support of ``phase`` (``"swing"`` or ``"weight_shift"``) for ``stance``."""
    if phase not in _REGIONS_LEFT:
        raise InputError(f"phase must be one of {PHASES}, got {phase!r}")
    return region_for(_REGIONS_LEFT[phase], stance)


def smoothstep(t: np.ndarray) -> np.ndarray:
    """``3 t^2 - 2 t^3`` of ``t`` clipped to [0, 1]: from 0 to 1 with zero slope at both ends
    (same shape as ``t``)."""
    t = np.clip(np.asarray(t, dtype=float), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def weight_shift_goals(start: np.ndarray, n_via: int, s_start: float = 0.0) -> np.ndarray:
    """The weight shift's task line, ``(n_via, 3)``: ``(dx0, dy0, s)`` with the other sole
    planted at ``start`` ``(2,)`` (m) and ``s = s_start + (1 - s_start) smoothstep(t)`` for
    ``t`` uniform in [0, 1]: from ``s_start`` onto the stance foot (``s = 1``)."""
    _check_n_via(n_via)
    s = s_start + (1.0 - s_start) * smoothstep(np.linspace(0.0, 1.0, n_via))
    return np.column_stack([np.full(n_via, start[0]), np.full(n_via, start[1]), s])


def swing_goals(
    start: np.ndarray, goal: np.ndarray, n_via: int, apex: float = SWING_APEX
) -> np.ndarray:
    """The swing arc, ``(n_via, 3)`` (m): from lift-off at ``(start, 0)`` to touch-down at
    ``(goal, 0)`` (footholds ``(2,)``), horizontal progress ``smoothstep(t)`` and height
    ``apex sin(pi t)`` for ``t`` uniform in [0, 1]. Both ends are exactly the footholds on
    the ground."""
    _check_n_via(n_via)
    t = np.linspace(0.0, 1.0, n_via)
    s = smoothstep(t)[:, None]
    # (1 - s) a + s b: exactly the footholds at both ends.
    xy = (1.0 - s) * np.asarray(start, dtype=float)[None, :] + s * np.asarray(goal)[None, :]
    z = apex * np.sin(np.pi * t)
    z[0] = z[-1] = 0.0
    return np.column_stack([xy, z])


def step_goal_paths(
    footholds: np.ndarray, n_via: int, apex: float = SWING_APEX
) -> dict[str, list[np.ndarray]]:
    """The goal paths of every step's phases, ``{"weight_shift": [...], "swing": [...]}``:
    one ``(n_via, 3)`` array per step, for ``footholds`` ``(n_steps, 2, 2)`` (``[i, 0]`` the
    start and ``[i, 1]`` the goal ``(dx, dy)`` of step ``i``, m, left-sole frame). The
    weight shift starts at ``s = 0``."""
    footholds = np.asarray(footholds, dtype=float)
    if footholds.ndim != 3 or footholds.shape[1:] != (2, 2):
        raise InputError(f"footholds must have shape (n_steps, 2, 2), got {footholds.shape}")
    return {
        "weight_shift": [weight_shift_goals(start, n_via) for start, _ in footholds],
        "swing": [swing_goals(start, goal, n_via, apex) for start, goal in footholds],
    }


def _check_n_via(n_via: int) -> None:
    if isinstance(n_via, bool) or not isinstance(n_via, int | np.integer) or n_via < 2:
        raise InputError(f"n_via must be an integer >= 2, got {n_via!r}")
