"""The task spaces of the KHR-1HV's stepping skills: regions, mirroring and goal paths.

Pure numpy: the Drake programs (:mod:`drake_manifold.humanoid.skills.programs`), the demo generator
(:mod:`drake_manifold.humanoid.skills.stepping`) and the step planner
(:mod:`drake_manifold.humanoid.planning.step_planner`) all take their task-space definitions from
here, so the planner needs neither of the first two (docs/DESIGN.md §5.6).

Task values live in the STANCE-sole frame (x forward, y left, z up; metres, radians):

- **swing** ``x = (px, py, pz, psi)``: the swing sole's position and its yaw ``psi`` (rad,
  about the stance sole's z axis; 0 when the soles point the same way);
- **weight shift** ``x = (dx, dy, psi, s)``: the other sole at ``(dx, dy)`` on the ground,
  turned by ``psi``, and ``s`` (dimensionless) the CoM ground projection's progress from
  the other sole's centre (``s = 0``) to the stance sole's (``s = 1``).

A **foothold** is ``(dx, dy, psi)``: where the other sole stands on the ground, relative to
the stance sole. Everything is defined for the LEFT stance (the right foot steps, so
``y < 0``); the right stance is its mirror image, ``y -> -y`` and ``psi -> -psi`` for both
skills (:func:`mirror_task`).
"""

from __future__ import annotations

import numpy as np

from drake_manifold.errors import InputError, as_array
from drake_manifold.skills.skill import TaskRegion

__all__ = [
    "DEMO_STEPS",
    "DEMO_VIA_POINTS",
    "FOOTHOLD_NAMES",
    "MAX_CLEARANCE",
    "MIN_CLEARANCE",
    "PHASES",
    "REACH_LOWER_LEFT",
    "REACH_S",
    "REACH_UPPER_LEFT",
    "REACH_Z",
    "STANCES",
    "SWING_APEX",
    "SWING_REGION_LEFT",
    "TASK_NAMES",
    "WEIGHT_SHIFT_REGION_LEFT",
    "YAW_INDEX",
    "YAW_LENGTH_M",
    "check_stance",
    "foothold_of",
    "foothold_region",
    "mirror_goal",
    "mirror_region",
    "mirror_task",
    "phase_region",
    "region_for",
    "smoothstep",
    "sole_yaw",
    "sole_yaw_jacobian",
    "step_goal_paths",
    "swing_goals",
    "weight_shift_goals",
    "wrap_angle",
]

#: The phases of a step, in the order they run: shift the weight onto the stance foot, then
#: swing the other foot.
PHASES: tuple[str, str] = ("weight_shift", "swing")
#: The stance feet.
STANCES: tuple[str, str] = ("left", "right")
#: The task coordinates of each phase, in order.
TASK_NAMES = {
    "swing": ("swing_x", "swing_y", "swing_z", "swing_yaw"),
    "weight_shift": ("dx", "dy", "yaw", "s"),
}
#: The coordinates of a foothold ``(dx, dy, psi)`` (m, m, rad).
FOOTHOLD_NAMES = ("dx", "dy", "yaw")
#: Where the yaw ``psi`` sits in each kind of task value (``"foothold"``: ``(dx, dy, psi)``).
YAW_INDEX = {"swing": 3, "weight_shift": 2, "foothold": 2}
#: The length (m) that turns a yaw into a distance where footholds are compared: the sole's
#: half-length, so a yaw of ``psi`` rad counts as far as it moves the toe (``0.05 psi`` m).
YAW_LENGTH_M = 0.05

# --- regions of support (where the demos' goals were drawn) -------------------------------
_DEG = np.pi / 180.0
#: Swing, left stance (right foot swings), in the left-sole frame: step length
#: dx in [-5.5, 5.5] cm (so steps of up to 11 cm between start and goal footholds), sole centres
#: 8-9 cm apart laterally, swing height z in [0, 3] cm, yaw psi in [-12, 12] degrees. Inside
#: it no inequality of the program binds (the optimum is smooth); the joint limits bound it
#: (docs/DESIGN.md §4.6): the swing ankle's roll (0.6 rad) and the swing-side shoulder's roll
#: (0.05 rad) reach their limits at wider or longer steps, and turned by 12 degrees the
#: soles' inner corners stay >= 9 mm apart at the closest spacing.
SWING_REGION_LEFT = TaskRegion(
    np.array([-0.055, -0.09, 0.0, -12.0 * _DEG]), np.array([0.055, -0.08, 0.03, 12.0 * _DEG])
)
#: Weight shift, left stance: the right sole at (dx, dy, psi) as for the swing, s in [0, 1].
WEIGHT_SHIFT_REGION_LEFT = TaskRegion(
    np.array([-0.055, -0.09, -12.0 * _DEG, 0.0]), np.array([0.055, -0.08, 12.0 * _DEG, 1.0])
)
_REGIONS_LEFT = {"swing": SWING_REGION_LEFT, "weight_shift": WEIGHT_SHIFT_REGION_LEFT}

# --- reach (beyond it a goal is refused as unreachable) ------------------------------------
#: Box of other-sole footholds ``(dx, dy, psi)`` (m, m, rad; left-sole frame, y and psi
#: mirrored for the right stance) the legs can reach: step length ``|dx|`` <= 14 cm, lateral
#: distance 5-17 cm, yaw within 45 degrees. Goals inside it may still be infeasible; the
#: skills report those as solver failures.
REACH_LOWER_LEFT = np.array([-0.14, -0.17, -45.0 * _DEG])
REACH_UPPER_LEFT = np.array([0.14, -0.05, 45.0 * _DEG])
#: Range of the swing height (m) that counts as reachable.
REACH_Z = (-0.005, 0.08)
#: Range of the weight-shift fraction ``s`` that counts as reachable (dimensionless).
REACH_S = (-0.5, 1.5)

# --- the shipped demos ---------------------------------------------------------------------
#: Random steps of the shipped demos (and the default of every demo generator): at d = 4
#: over the region above, the count the planner's accuracy needs (docs/DESIGN.md §4.6).
DEMO_STEPS = 120
#: Via points per phase of the shipped demos.
DEMO_VIA_POINTS = 12

# --- the swing arc ---------------------------------------------------------------------------
#: Apex (m) of the demos' swing arc above the ground: 2.2 cm.
SWING_APEX = 0.022
#: The smallest swing-foot apex the demos and the planner accept (m); with it the sole
#: clears the ground by at least 1.5 cm.
MIN_CLEARANCE = 0.015
#: The largest swing apex the planner accepts (m).
MAX_CLEARANCE = 0.05


def sole_yaw(R: np.ndarray) -> float:
    """The yaw (rad) of a sole frame with rotation ``R`` (``(3, 3)``) in another sole's frame:
    the angle of its x axis' ground projection, ``atan2(R[1, 0], R[0, 0])``."""
    return float(np.arctan2(R[1, 0], R[0, 0]))


def sole_yaw_jacobian(R: np.ndarray, Jw: np.ndarray) -> np.ndarray:
    """``d(sole_yaw)/dq`` ``(n,)`` from the sole's rotation ``R`` and its angular-velocity
    Jacobian ``Jw`` ``(3, n)``, both in the reference frame: with ``dR = [w]x R``,
    ``dyaw = w_z - R[2, 0] (w_x R[0, 0] + w_y R[1, 0]) / (R[0, 0]^2 + R[1, 0]^2)``."""
    r00, r10, r20 = R[0, 0], R[1, 0], R[2, 0]
    return Jw[2] - r20 * (Jw[0] * r00 + Jw[1] * r10) / (r00 * r00 + r10 * r10)


def wrap_angle(angle: float) -> float:
    """``angle`` (rad) wrapped into ``(-pi, pi]``."""
    return float(np.pi - np.mod(np.pi - angle, 2.0 * np.pi))


def check_stance(stance: str) -> str:
    """``stance`` itself if it is ``"left"`` or ``"right"``, else an :class:`InputError`."""
    if stance not in STANCES:
        raise InputError(f"stance must be 'left' or 'right', got {stance!r}")
    return stance


def mirror_task(x: np.ndarray, kind: str) -> np.ndarray:
    """A copy of task values or footholds ``x`` (``(..., k)``) of ``kind`` (``"swing"``,
    ``"weight_shift"`` or ``"foothold"``) with ``y -> -y`` and ``psi -> -psi``: the same goal
    for the other stance foot (``z`` and ``s`` unchanged)."""
    if kind not in YAW_INDEX:
        raise InputError(f"kind must be one of {tuple(YAW_INDEX)}, got {kind!r}")
    x = np.array(x, dtype=float)
    x[..., 1] *= -1.0
    x[..., YAW_INDEX[kind]] *= -1.0
    return x


def mirror_goal(x: np.ndarray, kind: str) -> np.ndarray:
    """A goal ``(4,)`` or goals ``(N, 4)`` of the other stance's ``kind`` skill: y and psi
    negated (checked input, :class:`InputError` for other shapes or NaN)."""
    return mirror_task(as_array(x, "goal x", (4,), allow_batch=True), kind)


def mirror_region(region: TaskRegion, kind: str) -> TaskRegion:
    """The box ``region`` of ``kind`` values with its y and yaw axes mirrored (their bounds
    swap)."""
    lo, hi = mirror_task(region.lower, kind), mirror_task(region.upper, kind)
    return TaskRegion(np.minimum(lo, hi), np.maximum(lo, hi))


def region_for(region_left: TaskRegion, stance: str, kind: str) -> TaskRegion:
    """A left-stance region of ``kind`` values for ``stance``: itself for ``"left"``,
    mirrored for ``"right"``."""
    return region_left if check_stance(stance) == "left" else mirror_region(region_left, kind)


def phase_region(phase: str, stance: str = "left") -> TaskRegion:
    """The region of support of ``phase`` (``"swing"`` or ``"weight_shift"``) for ``stance``."""
    if phase not in _REGIONS_LEFT:
        raise InputError(f"phase must be one of {PHASES}, got {phase!r}")
    return region_for(_REGIONS_LEFT[phase], stance, phase)


def foothold_of(x: np.ndarray, kind: str) -> np.ndarray:
    """The foothold ``(dx, dy, psi)`` part of task values ``x`` (``(..., 4)``) of ``kind``."""
    x = np.asarray(x, dtype=float)
    return x[..., [0, 1, YAW_INDEX[kind]]]


def foothold_region(region: TaskRegion, kind: str = "swing") -> TaskRegion:
    """The box of footholds ``(dx, dy, psi)`` of a ``kind`` region of support."""
    return TaskRegion(foothold_of(region.lower, kind), foothold_of(region.upper, kind))


def smoothstep(t: np.ndarray) -> np.ndarray:
    """``3 t^2 - 2 t^3`` of ``t`` clipped to [0, 1]: from 0 to 1 with zero slope at both ends
    (same shape as ``t``)."""
    t = np.clip(np.asarray(t, dtype=float), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def weight_shift_goals(start: np.ndarray, n_via: int, s_start: float = 0.0) -> np.ndarray:
    """The weight shift's task line, ``(n_via, 4)``: ``(dx0, dy0, psi0, s)`` with the other
    sole planted at the foothold ``start`` ``(3,)`` (m, m, rad) and
    ``s = s_start + (1 - s_start) smoothstep(t)`` for ``t`` uniform in [0, 1]: from
    ``s_start`` onto the stance foot (``s = 1``)."""
    _check_n_via(n_via)
    start = _foothold(start, "start")
    s = s_start + (1.0 - s_start) * smoothstep(np.linspace(0.0, 1.0, n_via))
    return np.column_stack([np.tile(start, (n_via, 1)), s])


def swing_goals(
    start: np.ndarray, goal: np.ndarray, n_via: int, apex: float = SWING_APEX
) -> np.ndarray:
    """The swing arc, ``(n_via, 4)``: from lift-off at the foothold ``start`` to touch-down
    at ``goal`` (``(3,)`` each: m, m, rad), position and yaw progressing along
    ``smoothstep(t)`` and height ``apex sin(pi t)`` (m) for ``t`` uniform in [0, 1]. Both
    ends are exactly the footholds on the ground."""
    _check_n_via(n_via)
    start, goal = _foothold(start, "start"), _foothold(goal, "goal")
    t = np.linspace(0.0, 1.0, n_via)
    s = smoothstep(t)[:, None]
    # (1 - s) a + s b: exactly the footholds at both ends.
    moved = (1.0 - s) * start[None, :] + s * goal[None, :]
    z = apex * np.sin(np.pi * t)
    z[0] = z[-1] = 0.0
    return np.column_stack([moved[:, :2], z, moved[:, 2]])


def step_goal_paths(
    footholds: np.ndarray, n_via: int, apex: float = SWING_APEX
) -> dict[str, list[np.ndarray]]:
    """The goal paths of every step's phases, ``{"weight_shift": [...], "swing": [...]}``:
    one ``(n_via, 4)`` array per step, for ``footholds`` ``(n_steps, 2, 3)`` (``[i, 0]`` the
    start and ``[i, 1]`` the goal ``(dx, dy, psi)`` of step ``i``, m, m, rad, left-sole
    frame). The weight shift starts at ``s = 0``."""
    footholds = np.asarray(footholds, dtype=float)
    if footholds.ndim != 3 or footholds.shape[1:] != (2, 3):
        raise InputError(f"footholds must have shape (n_steps, 2, 3), got {footholds.shape}")
    return {
        "weight_shift": [weight_shift_goals(start, n_via) for start, _ in footholds],
        "swing": [swing_goals(start, goal, n_via, apex) for start, goal in footholds],
    }


def _foothold(value: np.ndarray, what: str) -> np.ndarray:
    value = np.asarray(value, dtype=float)
    if value.shape != (3,):
        raise InputError(f"{what} foothold must be (dx, dy, psi), shape (3,), got {value.shape}")
    return value


def _check_n_via(n_via: int) -> None:
    if isinstance(n_via, bool) or not isinstance(n_via, int | np.integer) or n_via < 2:
        raise InputError(f"n_via must be an integer >= 2, got {n_via!r}")
