"""Reacting within a step: the capture point, its foothold, and the rest of a phase
re-planned on the learnt manifold from a measured pose.

- :func:`capture_point`: ``x_cp = x_com + v / omega``, ``omega = sqrt(g / z)`` (the linear
  inverted pendulum's instantaneous capture point; z the CoM height above the stance sole).
- :func:`support_box` / :func:`outside_support`: the support region of a phase in the
  stance-sole frame (the stance sole alone in the swing, the box around both soles in the
  weight shift) and how far a point lies outside it.
- :func:`capture_foothold`: the foothold ``(dx, dy, psi)`` within the learnt range nearest
  the capture point (the one that best restores balance: a support that contains the
  capture point stops the motion), keeping the lateral spacing of the planned one when the
  capture point is between the feet, and its heading.
- :data:`CONTACT_HALF_EXTENTS` and :func:`as_box`: one sole's contact rectangle and a
  checked ``(lower, upper)`` box, for the capture analysis
  (:mod:`~drake_manifold.humanoid.experiment.capturability`).
- :func:`replan_swing`: the rest of a swing from the measured pose's projection onto the
  learnt swing manifold (the manifold's own pose at the measured swing-sole position and
  yaw) to a (possibly new) target foothold ``(dx, dy, psi)``, every via point placed on the
  manifold from the demos, as the step planner places its own (no optimiser);
  :func:`replan_weight_shift` the same for the rest of a weight shift.

Frames and units: the stance-sole frame (x forward, y left, z up), metres, seconds;
joint vectors ``(19,)`` in :data:`~drake_manifold.humanoid.robot.model.JOINT_NAMES` order (rad).
See docs/DESIGN.md §6.6 for the rationale.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from drake_manifold.errors import InputError, as_array
from drake_manifold.humanoid.planning._phase_model import TASK_TOL
from drake_manifold.humanoid.robot.kinematics import phase_task_from
from drake_manifold.humanoid.robot.model import (
    SOLE_LENGTH,
    SOLE_SUPPORT_HALF_EXTENTS,
    SOLE_WIDTH,
    mirror_pose,
)
from drake_manifold.humanoid.skills.task_space import YAW_LENGTH_M, mirror_task, smoothstep

if TYPE_CHECKING:
    from drake_manifold.humanoid.planning.step_planner import StepPlanner

__all__ = [
    "CONTACT_HALF_EXTENTS",
    "GRAVITY",
    "SwingReplan",
    "WeightShiftReplan",
    "as_box",
    "as_foothold",
    "capture_foothold",
    "capture_point",
    "capturing_foothold",
    "double_support_holds",
    "foothold_distance",
    "outside_support",
    "replan_swing",
    "replan_via_points",
    "replan_weight_shift",
    "support_box",
    "turned_half_extents",
    "yaw_range",
]

#: Gravity (m/s^2).
GRAVITY = 9.81
#: Fewest via points of a re-planned rest of a swing.
MIN_REPLAN_VIA = 8
#: Half extents (m) of one sole's contact rectangle: where the centre of pressure can be.
CONTACT_HALF_EXTENTS = np.asarray(SOLE_SUPPORT_HALF_EXTENTS, dtype=float)


def capture_point(com: np.ndarray, com_velocity: np.ndarray, height: float) -> np.ndarray:
    """The instantaneous capture point ``(2,)`` (m): ``com[:2] + com_velocity[:2] / omega``
    with ``omega = sqrt(GRAVITY / height)`` (``height`` the CoM height above the support,
    m, > 0). Positions and velocity in one frame (m, m/s)."""
    com = as_array(com, "com", (3,)) if np.size(com) == 3 else as_array(com, "com", (2,))
    v = np.asarray(com_velocity, dtype=float).ravel()[:2]
    if not (np.isfinite(height) and height > 0):
        raise InputError(f"the CoM height must be > 0 m, got {height}")
    omega = np.sqrt(GRAVITY / float(height))
    return np.asarray(com[:2], dtype=float) + v / omega


def support_box(
    phase: str, other_sole: np.ndarray | None = None, contact: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """``(lower, upper)`` ``(2,)`` (m, stance-sole frame) of the support region: the stance
    sole's outline (``phase="swing"``), or the box around both soles' outlines
    (``"weight_shift"``, ``other_sole`` ``(2,)`` the other sole's centre). ``contact``:
    the soles' contact rectangles instead of their outlines (where the centre of pressure
    can be)."""
    half = CONTACT_HALF_EXTENTS if contact else np.array([SOLE_LENGTH, SOLE_WIDTH]) / 2.0
    lower, upper = -half, half.copy()
    if phase == "weight_shift":
        if other_sole is None:
            raise InputError("the weight-shift support needs the other sole's centre")
        o = as_array(other_sole, "other_sole", (2,))
        lower, upper = np.minimum(lower, o - half), np.maximum(upper, o + half)
    elif phase != "swing":
        raise InputError(f"phase must be 'swing' or 'weight_shift', got {phase!r}")
    return lower, upper


def outside_support(point: np.ndarray, box: tuple[np.ndarray, np.ndarray]) -> float:
    """Signed distance (m) of ``point`` ``(2,)`` outside the box ``(lower, upper)``:
    positive outside, negative inside (minus the distance to the nearest edge)."""
    lower, upper = (np.asarray(b, dtype=float) for b in box)
    p = np.asarray(point, dtype=float)[:2]
    outside = np.maximum(lower - p, 0.0) + np.maximum(p - upper, 0.0)
    if np.any(outside > 0.0):
        return float(np.linalg.norm(outside))
    return -float(np.min(np.concatenate([p - lower, upper - p])))


def turned_half_extents(yaw: float = 0.0) -> np.ndarray:
    """Half extents ``(2,)`` (m) of the largest axis-aligned rectangle, centred and with the
    contact rectangle's proportions, inside a sole's contact rectangle
    (:data:`CONTACT_HALF_EXTENTS`) turned by ``yaw`` (rad) about its centre: the support a
    turned sole surely offers in the stance-sole frame (the contact rectangle itself at
    ``yaw = 0``; smaller, never larger, when turned).

    Its corner ``k (a, b)`` lies in the turned rectangle when ``k (a c + b s) <= a`` and
    ``k (a s + b c) <= b`` (``c = cos|yaw|``, ``s = sin|yaw|``)."""
    if not np.isfinite(yaw):
        raise InputError(f"the sole's yaw must be finite, got {yaw}")
    a, b = CONTACT_HALF_EXTENTS
    c, s = abs(np.cos(yaw)), abs(np.sin(yaw))
    k = min(1.0, a / (a * c + b * s), b / (a * s + b * c))
    return k * CONTACT_HALF_EXTENTS


def capturing_foothold(
    cp: np.ndarray,
    planned: np.ndarray,
    within: tuple[np.ndarray, np.ndarray] | None = None,
    samples: int = 2001,
    yaw: float = 0.0,
) -> np.ndarray | None:
    """The swing sole's centre ``(2,)`` (m) nearest ``planned`` (``(2,)``, or a foothold
    ``(3,)`` whose position is used), inside the box ``within`` (``(lower, upper)``, its
    first two entries the position box; None: anywhere), at which the double support after
    touch-down contains the capture point ``cp`` (``(2,)``); None when no such foothold is
    inside ``within``.

    The double support is the convex hull of the stance sole's contact rectangle (at the
    origin) and the swing sole's (at the foothold ``f``, turned by ``yaw`` rad: its
    axis-aligned inner rectangle :func:`turned_half_extents`, so a foothold found holds the
    capture point, and at ``yaw = 0`` exactly the sole's). ``cp`` lies in it when
    ``cp = (1 - lam) a + lam b`` for some ``lam`` in ``[0, 1]``, ``a`` in the stance
    rectangle and ``b`` in the swing one. For a fixed ``lam > 0`` that leaves a box of
    feasible ``f`` per axis, ``[(cp - (1 - lam) h) / lam - g, (cp + (1 - lam) h) / lam + g]``
    (``h``, ``g`` the stance and swing half extents); the nearest ``f`` over ``samples``
    values of ``lam`` is returned (``lam = 1``: the swing sole alone holds ``cp``).
    """
    cp = as_array(cp, "capture point", (2,))
    planned = _position(planned, "planned foothold")
    if int(samples) < 2:
        raise InputError(f"samples must be >= 2, got {samples}")
    h, g = CONTACT_HALF_EXTENTS, turned_half_extents(yaw)
    lam = np.linspace(1.0, 0.0, int(samples), endpoint=False)[:, None]
    lower = (cp - (1.0 - lam) * h) / lam - g
    upper = (cp + (1.0 - lam) * h) / lam + g
    if within is not None:
        box_lower, box_upper = as_box(within, "within")
        lower, upper = np.maximum(lower, box_lower), np.minimum(upper, box_upper)
    feasible = np.all(lower <= upper, axis=1)
    if not np.any(feasible):
        return None
    candidates = np.clip(planned, lower[feasible], upper[feasible])
    return candidates[np.argmin(np.linalg.norm(candidates - planned, axis=1))]


def double_support_holds(cp: np.ndarray, foothold: np.ndarray) -> bool:
    """Whether the double support with the swing sole at ``foothold`` (``(2,)`` m, or
    ``(3,)`` ``(dx, dy, psi)``: turned by ``psi`` rad) holds the capture point ``cp``
    (``(2,)``, m): ``cp`` inside the convex hull of both soles' contact rectangles (the
    stance one at the origin, the swing one turned about its centre), to 1e-12 m."""
    cp = as_array(cp, "capture point", (2,))
    f = as_foothold(foothold, "foothold")
    corners = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]]) * CONTACT_HALF_EXTENTS
    c, s = np.cos(f[2]), np.sin(f[2])
    turned = f[:2] + corners @ np.array([[c, s], [-s, c]])
    hull = _convex_hull(np.vstack([corners, turned]))
    edges = np.roll(hull, -1, axis=0) - hull
    to_cp = cp - hull
    # Counter-clockwise hull: cp is inside when it is left of (or on) every edge.
    cross = edges[:, 0] * to_cp[:, 1] - edges[:, 1] * to_cp[:, 0]
    lengths = np.linalg.norm(edges, axis=1)
    return bool(np.all(cross >= -1e-12 * lengths))


def _convex_hull(points: np.ndarray) -> np.ndarray:
    """The convex hull ``(k, 2)`` of ``points`` ``(n, 2)``, counter-clockwise (monotone
    chain; collinear points dropped)."""
    pts = sorted(map(tuple, np.asarray(points, dtype=float)))

    def half(seq):
        out: list[tuple[float, float]] = []
        for p in seq:
            while len(out) >= 2:
                (ax, ay), (bx, by) = out[-2], out[-1]
                if (bx - ax) * (p[1] - ay) - (by - ay) * (p[0] - ax) > 0.0:
                    break
                out.pop()
            out.append(p)
        return out[:-1]

    return np.array(half(pts) + half(pts[::-1]))


def as_foothold(foothold: np.ndarray, what: str) -> np.ndarray:
    """``foothold`` as a ``(3,)`` ``(dx, dy, psi)`` (m, m, rad): a ``(2,)`` position gets
    ``psi = 0`` (soles parallel); :class:`~drake_manifold.errors.InputError` naming ``what``
    for other shapes or NaN."""
    f = np.asarray(foothold, dtype=float).reshape(-1)
    if f.shape == (2,):
        f = np.append(f, 0.0)
    return as_array(f, what, (3,))


def _position(foothold: np.ndarray, what: str) -> np.ndarray:
    """The position ``(2,)`` of a ``(2,)`` or ``(3,)`` foothold (checked)."""
    return as_foothold(foothold, what)[:2]


def as_box(box, name: str) -> tuple[np.ndarray, np.ndarray]:
    """``box`` as a ``(lower, upper)`` pair of ``(2,)`` arrays (m; the first two entries of
    each bound: the position part of a foothold box), ``lower <= upper``;
    :class:`~drake_manifold.errors.InputError` naming ``name`` otherwise."""
    try:
        lower, upper = (np.asarray(b, dtype=float).reshape(-1)[:2] for b in box)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a (lower, upper) pair of (2,) arrays") from None
    if lower.shape != (2,) or upper.shape != (2,) or not np.all(lower <= upper):
        raise InputError(f"{name} must be a (lower, upper) pair of (2,) arrays, lower <= upper")
    return lower, upper


def yaw_range(box) -> tuple[float, float]:
    """The yaw bounds ``(lower, upper)`` (rad) of a foothold box ``(lower, upper)`` of
    ``(3,)`` ``(dx, dy, psi)``; ``(0, 0)`` for a box of positions ``(2,)`` alone (soles
    parallel). :class:`~drake_manifold.errors.InputError` when ``lower > upper``."""
    lower, upper = (np.asarray(b, dtype=float).reshape(-1) for b in box)
    if lower.size < 3 or upper.size < 3:
        return 0.0, 0.0
    if not (np.isfinite(lower[2]) and np.isfinite(upper[2]) and lower[2] <= upper[2]):
        raise InputError(f"the yaw range must be finite with lower <= upper, got {box}")
    return float(lower[2]), float(upper[2])


def capture_foothold(
    cp: np.ndarray,
    planned: np.ndarray,
    box: tuple[np.ndarray, np.ndarray],
    gain: float = 1.0,
    inset: float = 0.0,
) -> np.ndarray:
    """The foothold ``(3,)`` ``(dx, dy, psi)`` (m, m, rad, stance-sole frame) within the
    learnt range ``box`` (``(lower, upper)`` of ``(3,)`` footholds, or of ``(2,)``
    positions: yaw 0) that best restores balance for the capture point ``cp`` ``(2,)``;
    ``planned`` is the planned foothold (``(3,)``, or ``(2,)``: yaw 0).

    Position: the swing sole's centre goes where the capture point is, moved from the
    planned foothold by ``gain`` times the capture point's excess beyond the stance sole in
    each axis (so a capture point still within the stance sole's span in an axis keeps the
    planned coordinate: a lateral push does not shorten the step, a sagittal one does not
    narrow it), then clipped to the learnt range. ``inset`` (m) shrinks the stance sole's
    span first (the capture point's excess counts from that far inside the sole's edges).

    Heading: the planned one, clipped to the learnt yaw range. The capture point fixes
    where the sole's centre must go, not how it is turned; the footsteps after this one are
    laid out from the planned heading, and a turn changes the support only through the
    sole's turned outline (its corners move by a few millimetres at the learnt yaws), so
    the heading stays as planned.
    """
    cp = as_array(cp, "capture point", (2,))
    planned = as_foothold(planned, "planned foothold")
    lower, upper = as_box(box, "the learnt range")
    yaw_lo, yaw_hi = yaw_range(box)
    half = np.array([SOLE_LENGTH, SOLE_WIDTH]) / 2.0 - float(inset)
    excess = np.maximum(cp - half, 0.0) + np.minimum(cp + half, 0.0)
    # Laterally the swing foot is on one side: only an excess towards it moves the step
    # (the other side is the stance foot's own; crossing the legs is outside the range).
    if excess[1] * planned[1] < 0.0:
        excess[1] = 0.0
    target = np.clip(planned[:2] + gain * excess, lower, upper)
    return np.array([target[0], target[1], np.clip(planned[2], yaw_lo, yaw_hi)])


def foothold_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Distance (m) between two footholds (``(2,)`` or ``(3,)``; a ``(2,)`` one has yaw 0),
    the yaw difference counted as
    :data:`~drake_manifold.humanoid.skills.task_space.YAW_LENGTH_M` per radian."""
    d = as_foothold(a, "foothold") - as_foothold(b, "foothold")
    d[2] *= YAW_LENGTH_M
    return float(np.linalg.norm(d))


@dataclass
class SwingReplan:
    """The rest of a swing re-planned from a measured pose (stance-sole frame).

    Attributes:
        path: ``(n, 19)`` via points (rad), from the projection of the measured pose onto
            the swing manifold to touch-down at ``target``.
        task: ``(n, 4)`` the swing sole's ``(px, py, pz, psi)`` along it (m, rad).
        measured_task: ``(4,)`` the measured pose's swing-sole position and yaw (m, rad).
        projection_rad: ``max |q_measured - path[0]|`` (rad): how far the measured pose
            was from the manifold's pose at its own task value.
        planner_time_s: wall time (s).
    """

    path: np.ndarray
    task: np.ndarray
    measured_task: np.ndarray
    projection_rad: float
    planner_time_s: float


def _swing_phase(planner: StepPlanner):
    # The planner's swing manifold, its demo anchors and kinematics (left stance).
    return planner.phases["swing"]


def replan_via_points(n_via: int, fraction_left: float) -> int:
    """Via points of a re-plan of the rest of a swing: the planner's spacing (``n_via`` over
    the whole swing) on the ``fraction_left`` of the swing's time still to go (in [0, 1]),
    rounded up, and at least :data:`MIN_REPLAN_VIA` (a mid-swing re-plan of a 30-point
    swing: 15)."""
    return max(MIN_REPLAN_VIA, int(np.ceil(n_via * float(fraction_left))))


def replan_swing(
    planner: StepPlanner,
    q_measured: np.ndarray,
    stance: str,
    target: np.ndarray,
    n_via: int | None = None,
) -> SwingReplan:
    """Re-plan the rest of a swing on the learnt swing manifold.

    Args:
        planner: the step planner (its swing manifold, demos and kinematics).
        q_measured: ``(19,)`` the measured joint angles (rad), swing foot in the air.
        stance: ``"left"`` or ``"right"``.
        target: ``(3,)`` touch-down foothold ``(dx, dy, psi)`` (m, m, rad, stance-sole
            frame); ``(2,)`` means ``psi = 0``.
        n_via: via points (default: the planner's).

    The swing-sole position and yaw ``x_m`` of ``q_measured`` is its task value; the path
    runs from the manifold's pose at ``x_m`` horizontally and in yaw along ``smoothstep`` to
    the target while the height goes from ``x_m``'s to the ground, or follows an arc of at
    most the planner's clearance where that is higher (a foot still low with far to go: half
    the distance left, the yaw counted ``YAW_LENGTH_M`` m per rad), touch-down exactly at
    ``(dx, dy, 0, psi)``. The sole therefore never rises above the larger of its measured
    height and the clearance, the height of the demonstrated swings. Raises
    :class:`~drake_manifold.humanoid.planning.step_planner.PlanningError` when the
    manifold cannot carry it.
    """
    start_time = time.perf_counter()
    q_measured = as_array(q_measured, "q_measured", (19,))
    target = np.asarray(target, dtype=float)
    if target.shape == (2,):
        target = np.append(target, 0.0)
    target = as_array(target, "target", (3,))
    right = stance == "right"
    q = mirror_pose(q_measured) if right else q_measured
    goal = mirror_task(target, "foothold") if right else target
    planner.check_foothold(goal, "re-planned target", [])
    sw = _swing_phase(planner)
    x_m = sw.task(q[None])[0]
    n = int(n_via or planner.n_via)
    tau = np.linspace(0.0, 1.0, n)
    ss = smoothstep(tau)
    X = np.empty((n, 4))
    X[:, :2] = (1.0 - ss)[:, None] * x_m[:2] + ss[:, None] * goal[:2]
    X[:, 3] = (1.0 - ss) * x_m[3] + ss * goal[2]
    left = goal - x_m[[0, 1, 3]]
    travel = float(np.hypot(np.hypot(left[0], left[1]), YAW_LENGTH_M * left[2]))
    arc = min(planner.clearance, 0.5 * travel) * np.sin(np.pi * tau)
    # The larger of the two, not their sum: a sum lifts the sole above the demonstrated
    # arcs (up to 3.4 cm from mid-swing), where the manifold is extrapolated (0.1 deg off).
    X[:, 2] = np.maximum(np.maximum(x_m[2], 0.0) * (1.0 - ss), arc)
    X[-1] = [goal[0], goal[1], 0.0, goal[2]]
    Q, rel, _ = sw.path(X, TASK_TOL)
    task = phase_task_from("swing", rel, False)[0]
    if right:
        Q, task = mirror_pose(Q), mirror_task(task, "swing")
        x_m = mirror_task(x_m, "swing")
    return SwingReplan(
        path=Q,
        task=task,
        measured_task=x_m,
        projection_rad=float(np.max(np.abs(q_measured - Q[0]))),
        planner_time_s=time.perf_counter() - start_time,
    )


@dataclass
class WeightShiftReplan:
    """The rest of a weight shift re-planned from a measured pose (stance-sole frame).

    Attributes:
        path: ``(n, 19)`` via points (rad), from the projection of the measured pose onto
            the weight-shift manifold to the given lift-off pose.
        measured_task: ``(4,)`` the measured ``(dx, dy, psi, s)`` (m, m, rad, 1).
        projection_rad: ``max |q_measured - path[0]|`` (rad).
        planner_time_s: wall time (s).
    """

    path: np.ndarray
    measured_task: np.ndarray
    projection_rad: float
    planner_time_s: float


def replan_weight_shift(
    planner: StepPlanner,
    q_measured: np.ndarray,
    stance: str,
    q_lift_off: np.ndarray,
    n_via: int | None = None,
) -> WeightShiftReplan:
    """Re-plan the rest of a weight shift on the learnt weight-shift manifold: from the
    manifold's pose at the measured task value ``(dx, dy, psi, s)`` of ``q_measured``
    (``(19,)``, rad) along ``s -> 1`` (``smoothstep``, the other foot planted) to ``q_lift_off``
    (``(19,)``, the planned swing's first pose, which the path ends at exactly)."""
    start_time = time.perf_counter()
    q_measured = as_array(q_measured, "q_measured", (19,))
    q_lift_off = as_array(q_lift_off, "q_lift_off", (19,))
    right = stance == "right"
    q = mirror_pose(q_measured) if right else q_measured
    q_end = mirror_pose(q_lift_off) if right else q_lift_off
    ws = planner.phases["weight_shift"]
    rel = planner.kinematics.relative(q, "left", jacobians=False)
    x_m = phase_task_from("weight_shift", rel, False)[0][0]
    x_m[3] = float(np.clip(x_m[3], 0.0, 1.0))
    n = int(n_via or planner.n_via)
    ss = smoothstep(np.linspace(0.0, 1.0, n))
    X = np.empty((n, 4))
    X[:, :3] = x_m[:3]
    X[:, 3] = x_m[3] + (1.0 - x_m[3]) * ss
    Q, _, _ = ws.path(X, TASK_TOL, q_last=q_end)
    if right:
        Q = mirror_pose(Q)
        x_m = mirror_task(x_m, "weight_shift")
    return WeightShiftReplan(
        path=Q,
        measured_task=x_m,
        projection_rad=float(np.max(np.abs(q_measured - Q[0]))),
        planner_time_s=time.perf_counter() - start_time,
    )
