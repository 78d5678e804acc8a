"""Which foothold a push needs: the linear inverted pendulum's capture analysis of a measured
push, set against the learnt footholds range and the swing skill's own reach.

The push benchmark (:mod:`~drake_manifold.humanoid.experiment.push_bench`) says how large a
push each planner survives. This module says why, and what a stepping planner could survive at best:

- :func:`diverged_capture_point`: the instantaneous capture point after ``delay`` seconds
  when the centre of pressure stays at the support point nearest it (the best an ankle
  can do): ``cp(T) = p + (cp - p) exp(omega T)``.
- :func:`capturing_foothold`: the swing sole's centre nearest the planned foothold at which
  the double support after touch-down (the hull of both soles' contact rectangles)
  contains a capture point: a support containing the capture point stops the motion.
- :func:`foothold_verdict`: where a capture step must land: in the ``"learnt range"``,
  within the skill's ``"reach"`` only, or ``"beyond one step"``. A capture point past
  the stance sole's outer edge, where no foothold of the swing foot can follow, needs a
  ``"side step"`` of the stance foot once the other foot carries the weight, or is
  ``"outward"`` when not even that lands within the reach; one that stays in the present
  support needs ``"no step"``.
- :func:`touchdown_reach`: the box of touch-down footholds the swing skill's optimiser
  solves (its reach pre-check lifted), found outward from the nominal foothold.
- :func:`measure_push`: one per-step walk with one push; the CoM state and the capture
  point in the stance-sole frame after the push's end (:func:`measured_at`: a push in the
  weight shift at the lift-off, the walk's own double support carrying it until then).
- :func:`push_capturability`: for each cell of a push table, pushes of ``factor`` times
  the per-step planner's survived impulse, measured and classified for each touch-down
  delay after the measurement.
- :func:`push_capture_limits` (:func:`capture_limit`, :func:`touchdown_delay`): per cell
  (phase x direction), the largest push impulse that one capture step inside the learnt
  region (footholds ``(dx, dy, psi)``) captures, touching down when the reactive planner's
  capture step would (in the weight shift after a whole swing; the planned foothold only
  when the push ends too close to the touch-down for a re-plan).

Frames and units: the stance-sole frame of the pushed step (x forward, y left), left
stance (a right stance is mirrored), metres, seconds, newton seconds. See
docs/DESIGN.md §6.9.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from drake_manifold.errors import DrakeManifoldError, InputError, as_array
from drake_manifold.humanoid.experiment import push_bench
from drake_manifold.humanoid.planning.reactive import (
    CONTACT_HALF_EXTENTS,
    GRAVITY,
    as_box,
    capturing_foothold,
    support_box,
    yaw_range,
)
from drake_manifold.humanoid.skills.task_space import YAW_LENGTH_M
from drake_manifold.humanoid.systems.disturbances import Push
from drake_manifold.io.files import write_json
from drake_manifold.io.provenance import software_versions
from drake_manifold.utils.progress import progress as progress_bar
from drake_manifold.utils.validation import check_seed

if TYPE_CHECKING:
    from drake_manifold.humanoid.planning.step_planner import StepPlanner

__all__ = [
    "CAPTURED",
    "VERDICTS",
    "PushMeasurement",
    "capture_limit",
    "capturing_foothold",
    "diverged_capture_point",
    "foothold_verdict",
    "format_capturability",
    "measure_push",
    "measured_at",
    "push_capturability",
    "push_capture_limits",
    "to_stance_frame",
    "touchdown_delay",
    "touchdown_reach",
]

#: The verdicts of :func:`foothold_verdict`, from the least to the most demanding.
VERDICTS = ("no step", "learnt range", "reach", "beyond one step", "side step", "outward")


def diverged_capture_point(
    cp: np.ndarray, support: tuple[np.ndarray, np.ndarray], omega: float, delay: float
) -> np.ndarray:
    """The capture point ``(2,)`` (m) ``delay`` s later, the centre of pressure held at the
    point of the ``support`` box ``(lower, upper)`` nearest ``cp`` (``(2,)``, m);
    ``omega`` (1/s) the pendulum's. A capture point inside the support stays put."""
    cp = as_array(cp, "capture point", (2,))
    lower, upper = (np.asarray(b, dtype=float)[:2] for b in support)
    if not (np.isfinite(omega) and omega > 0 and np.isfinite(delay) and delay >= 0):
        raise InputError(f"need omega > 0 and delay >= 0, got {omega}, {delay}")
    cop = np.clip(cp, lower, upper)
    return cop + (cp - cop) * np.exp(float(omega) * float(delay))


def foothold_verdict(
    cp: np.ndarray,
    planned: np.ndarray,
    learnt: tuple[np.ndarray, np.ndarray],
    reach: tuple[np.ndarray, np.ndarray],
    omega: float,
    delay: float,
    swing_down: bool = False,
    yaw: float = 0.0,
) -> tuple[str, np.ndarray | None]:
    """Where a capture step for the capture point ``cp`` (``(2,)``, m, left stance: the
    swing sole at y < 0) outside the present support must land: ``(verdict, foothold)``.

    "learnt range" / "reach": the nearest capturing foothold (:func:`capturing_foothold`,
    position ``(2,)``) of the swing foot inside the ``learnt`` range, the sole turned by
    ``yaw`` (rad, a heading within the learnt yaws), else inside the ``reach`` box with the
    soles parallel (both ``(lower, upper)``, their first two entries the position box, m;
    the reach is the box :func:`touchdown_reach` probed along its axes). "beyond one step":
    neither holds one.

    Past the stance sole's outer edge (y > its half width) no foothold of the swing foot
    can follow ``cp``: the legs cannot cross. The one way left is a side step of the
    stance foot once the swing foot carries the weight. The swing foot lands at
    ``planned`` after ``delay`` s (already down when ``swing_down``, as in the weight
    shift), then the stance foot steps for another ``delay`` s while the centre of
    pressure stays on the swing sole (``omega``, 1/s). "side step": the stance foot's
    capturing foothold lies within the reach mirrored about the swing sole; the foothold
    returned is that one. "outward": not even that.
    """
    cp = as_array(cp, "capture point", (2,))
    planned = as_array(planned, "planned foothold", (2,))
    if cp[1] <= CONTACT_HALF_EXTENTS[1]:
        for verdict, box, psi in (("learnt range", learnt, yaw), ("reach", reach, 0.0)):
            foothold = capturing_foothold(cp, planned, box, yaw=psi)
            if foothold is not None:
                return verdict, foothold
        return "beyond one step", None
    sole = (-CONTACT_HALF_EXTENTS, CONTACT_HALF_EXTENTS)  # one sole's contact rectangle
    if not swing_down:
        cp = diverged_capture_point(cp, sole, omega, delay)
    # From the swing sole: the capture point runs on, then the stance foot must hold it.
    relative = diverged_capture_point(cp - planned, sole, omega, delay)
    lower, upper = as_box(reach, "reach")
    mirrored = (np.array([lower[0], -upper[1]]), np.array([upper[0], -lower[1]]))
    foothold = capturing_foothold(relative, -planned, mirrored)
    if foothold is None:
        return "outward", None
    return "side step", foothold + planned


def touchdown_reach(
    resolution: float = 0.005,
    nominal: tuple[float, float] = (0.0, -0.08),
    yaw_resolution: float | None = None,
) -> dict[str, Any]:
    """The swing skill's touch-down reach (left stance), measured with its own optimiser.

    From the nominal foothold ``(dx, dy, 0)`` (m, m, rad), touch-down goals ``(dx, dy, 0,
    psi)`` are solved outward, each warm-started from the last, with the skill's reach
    pre-check lifted, until a solve fails: first along the yaw (+psi, -psi) at the nominal
    position, in steps of ``yaw_resolution`` rad (default ``resolution / YAW_LENGTH_M``, a
    yaw moving the toe by ``resolution``; in ``[0.005, 0.5]``), then along +x, -x, -y (wider)
    and +y (narrower) in ``resolution`` steps (m), at psi = 0 and at each of the two yaw
    limits found.

    Returns ``{"lower": [dx, dy, psi], "upper": [dx, dy, psi]`` (the last solved footholds
    in each direction: the position ones at psi = 0, m, m, rad), ``"at_yaw"`` (per yaw
    limit: ``{"yaw_rad", "lower": [dx, dy], "upper": [dx, dy]}``), ``"resolution_m"``,
    ``"yaw_resolution_rad"``, ``"solves"}``.
    """
    from drake_manifold.humanoid.skills.programs import SwingSkill

    class _ReachProbe(SwingSkill):
        def is_reachable(self, x: np.ndarray) -> bool:
            return True

    if not (np.isfinite(resolution) and 0.001 <= resolution <= 0.05):
        raise InputError(f"resolution must be in [0.001, 0.05] m, got {resolution}")
    yaw_step = float(resolution) / YAW_LENGTH_M if yaw_resolution is None else yaw_resolution
    if not (np.isfinite(yaw_step) and 0.005 <= yaw_step <= 0.5):
        raise InputError(f"yaw_resolution must be in [0.005, 0.5] rad, got {yaw_step}")
    skill = _ReachProbe("left")
    start = np.array([*nominal, 0.0, 0.0])
    q_start = skill.solve(start).raise_if_failed().q
    counter = [1]

    def walk(goal0, q0, axis, step, limit):
        # Outward along one axis until a solve fails (or ``limit`` from the start).
        goal, q = goal0.copy(), q0
        while True:
            trial = goal.copy()
            trial[axis] += step
            result = skill.solve(trial, q)
            counter[0] += 1
            if not result.success or abs(trial[axis] - goal0[axis]) > limit:
                return goal, q
            goal, q = trial, result.q

    yaw_ends = {sign: walk(start, q_start, 3, sign * yaw_step, np.pi / 2) for sign in (1, -1)}

    def positions(goal0, q0):
        last = {}
        for name, axis, sign in (("+x", 0, 1), ("-x", 0, -1), ("+y", 1, 1), ("-y", 1, -1)):
            last[name] = float(walk(goal0, q0, axis, sign * resolution, 0.5)[0][axis])
        # Rounded: the steps' sums carry float noise in the last digits.
        return [round(last["-x"], 9), round(last["-y"], 9)], [
            round(last["+x"], 9),
            round(last["+y"], 9),
        ]

    lower, upper = positions(start, q_start)
    at_yaw = []
    for sign in (-1, 1):
        goal, q = yaw_ends[sign]
        lo, hi = positions(goal, q)
        at_yaw.append({"yaw_rad": round(float(goal[3]), 9), "lower": lo, "upper": hi})
    return {
        "lower": [*lower, at_yaw[0]["yaw_rad"]],
        "upper": [*upper, at_yaw[1]["yaw_rad"]],
        "at_yaw": at_yaw,
        "resolution_m": float(resolution),
        "yaw_resolution_rad": yaw_step,
        "solves": counter[0],
    }


@dataclass(frozen=True)
class PushMeasurement:
    """The measured state just after a push (left-stance frame of the pushed step: the
    stance sole at the origin, a right stance mirrored; m, m/s, s).

    Attributes:
        fell, error: the walk's verdicts (fallen; a refused step's message or None).
        time_s: the first logged time at or after the push's end.
        com: ``(3,)`` the CoM then (z above the stance sole).
        com_velocity: ``(3,)`` its velocity (forward difference over the next log period).
        omega: ``sqrt(g / z)`` (1/s).
        capture_point: ``(2,)`` ``com + v / omega``.
        planned: ``(2,)`` the step's target foothold.
        other_sole: ``(2,)`` where the swing sole stood when the step began.
        stance: the pushed step's stance foot.
    """

    fell: bool
    error: str | None
    time_s: float
    com: np.ndarray
    com_velocity: np.ndarray
    omega: float
    capture_point: np.ndarray
    planned: np.ndarray
    other_sole: np.ndarray
    stance: str


def to_stance_frame(
    points: np.ndarray, sole_pose: Sequence[float], stance: str, vectors: bool = False
) -> np.ndarray:
    """World points (or ``vectors``: velocities) ``(..., 3)`` in the left-stance frame of a
    stance sole at ``sole_pose`` ``(x, y, z, yaw)`` (m, rad): rotated by ``-yaw`` about z,
    with y negated for ``stance="right"`` (so the swing side is always y < 0)."""
    x, y, z, yaw = (float(v) for v in sole_pose)
    c, s = np.cos(yaw), np.sin(yaw)
    rotation = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    p = np.asarray(points, dtype=float)
    local = (p if vectors else p - np.array([x, y, z])) @ rotation.T
    return local * [1.0, -1.0, 1.0] if stance == "right" else local


def measure_push(
    push: Push,
    seed: int,
    planner: StepPlanner,
    steps: int = 2,
    push_step: int = 0,
    at_s: float | None = None,
    **walk_kwargs: Any,
) -> PushMeasurement:
    """Walk ``steps`` random steps (``seed``) with the per-step planner and one ``push`` in
    step ``push_step``; the :class:`PushMeasurement` at the first logged sample at or after
    ``at_s`` (s, default ``push.end_s``; not before it). Raises
    :class:`~drake_manifold.errors.DrakeManifoldError` when the log ends within one period of
    that time (a walk that fell before it)."""
    _, summary = push_bench.push_survives(
        push, False, seed, steps, planner, keep_trace=True, **walk_kwargs
    )
    t = np.asarray(summary["trace"]["time_s"])
    com = np.asarray(summary["trace"]["com_m"])
    at = push.end_s if at_s is None else max(float(at_s), push.end_s)
    i = int(np.searchsorted(t, at - 1e-9))
    if i + 1 >= len(t):
        raise DrakeManifoldError(
            f"the walk's log ends at {t[-1]:.3f} s, before {at:.3f} s (the push ends at "
            f"{push.end_s:.3f} s) plus one log period: nothing to measure after the push"
        )
    step = summary["steps"][push_step]
    pose, stance = step["stance_sole_pose_xyz_yaw"], step["stance"]
    com_s = to_stance_frame(com[i], pose, stance)
    v_s = to_stance_frame((com[i + 1] - com[i]) / (t[i + 1] - t[i]), pose, stance, vectors=True)
    mirror = np.array([1.0, -1.0]) if stance == "right" else np.ones(2)
    if push_step == 0:  # the walk's start foothold, in the (real) stance-sole frame
        other = mirror * np.asarray(summary["settings"]["start"]["foothold"], dtype=float)[:2]
    else:  # the swing foot stood where the previous step's stance sole was
        previous = summary["steps"][push_step - 1]["stance_sole_pose_xyz_yaw"]
        other = to_stance_frame(np.asarray(previous[:3]), pose, stance)[:2]
    omega = float(np.sqrt(GRAVITY / max(com_s[2], 0.05)))
    return PushMeasurement(
        fell=bool(summary["fell"]),
        error=summary["error"],
        time_s=float(t[i]),
        com=com_s,
        com_velocity=v_s,
        omega=omega,
        capture_point=com_s[:2] + v_s[:2] / omega,
        # The position of the (dx, dy, psi) target: the pendulum's analysis is planar.
        planned=mirror * np.asarray(step["target_in_stance_m"], dtype=float)[:2],
        other_sole=other,
        stance=stance,
    )


def _is_push_table(table: Any) -> bool:
    try:
        cells, settings = table["cells"], table["settings"]
        steps, push_step = int(settings["steps"]), int(settings["push_step"])
        return (
            0 <= push_step < steps
            and len(cells) > 0
            and all(
                c["phase"] in {name for name, _, _ in push_bench.PHASES}
                and c["direction"] in push_bench.DIRECTIONS
                and 0 < float(c["per_step_median_ns"]) < np.inf
                for c in cells
            )
        )
    except (KeyError, TypeError, ValueError):
        return False


def push_capturability(
    table: dict[str, Any] | None = None,
    factors: Sequence[float] = (1.0, 1.5, 2.0),
    delays: Sequence[float] = (0.1, 0.2),
    seed: int = 0,
    planner: StepPlanner | None = None,
    reach: dict[str, Any] | None = None,
    json_path: str | os.PathLike | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """The capture analysis of a push table (see the module docstring).

    Args:
        table: a :func:`~drake_manifold.humanoid.experiment.push_bench.push_benchmark`
            result; None: it is measured here for ``seed`` alone (all phases and
            directions, the bench's default bracket, a few minutes).
        factors: pushes of these multiples of each cell's per-step survived impulse (median
            over the table's seeds); 1 is the survived impulse, the push bars ask for 1.5
            and 2.
        delays: touch-down delays (s) at which a capturing foothold is sought, after the
            measurement (:func:`measured_at`: the push's end in the swing, the lift-off in
            the weight shift).
        seed: the walk's seed for the measurements (the walk's default schedule, as the
            bench's: :func:`~drake_manifold.humanoid.experiment.push_bench.walk_timing`).
        planner: the step planner (default ``StepPlanner.default()``).
        reach: a :func:`touchdown_reach` result (measured here when None).
        json_path: also write the result here (strict JSON).

    Returns ``rows`` (per cell and factor: the impulse, the walk's fall and error, the CoM
    state and capture point when measured (``measured_at_s``), the step's planned
    foothold and the other sole's start, and per delay the diverged capture point,
    the capturing foothold and its verdict), ``counts`` (per factor and delay, how many
    cells fall in each verdict), ``learnt_range``, ``reach``, ``settings``, ``software``.
    """
    from drake_manifold.humanoid.planning.step_planner import StepPlanner

    factors = [float(f) for f in factors]
    delays = [float(d) for d in delays]
    _check_arguments(table, factors, delays, seed)
    planner = planner or StepPlanner.default()
    if table is None:
        table = push_bench.push_benchmark(seeds=(seed,), planner=planner, progress=progress)
    settings = table["settings"]
    box = planner.footholds_range("left")
    learnt = (np.asarray(box.lower, dtype=float), np.asarray(box.upper, dtype=float))
    reach = reach or touchdown_reach()
    reach_box = (np.asarray(reach["lower"]), np.asarray(reach["upper"]))
    timing = push_bench.walk_timing()
    jobs = [(cell, f) for cell in table["cells"] for f in factors]
    rows = [
        _cell_row(cell, factor, delays, seed, planner, settings, timing, learnt, reach_box)
        for cell, factor in progress_bar(jobs, desc="capturability", enabled=progress)
    ]
    result = {
        "rows": rows,
        "counts": _verdict_counts(rows, factors, delays),
        "learnt_range": {"lower": learnt[0].tolist(), "upper": learnt[1].tolist()},
        "reach": reach,
        "settings": {
            "factors": factors,
            "delays_s": delays,
            "seed": int(seed),
            "table_settings": settings,
            "support_half_extents_m": CONTACT_HALF_EXTENTS.tolist(),
            "model": "linear inverted pendulum, centre of pressure at the nearest support point",
        },
        "software": software_versions(),
    }
    if json_path is not None:
        write_json(json_path, result)
    return result


def _check_arguments(
    table: dict[str, Any] | None, factors: list[float], delays: list[float], seed: int
) -> None:
    """:func:`push_capturability`'s arguments checked (InputError)."""
    if not factors or any(not (np.isfinite(f) and f > 0) for f in factors):
        raise InputError(f"factors must be positive, got {factors}")
    if not delays or any(not (np.isfinite(d) and d >= 0) for d in delays):
        raise InputError(f"delays must be >= 0 s, got {delays}")
    check_seed(seed)
    if table is not None and not _is_push_table(table):
        raise InputError(
            "table must be a push_benchmark result: cells with phase, direction and a "
            "finite per_step_median_ns > 0, and settings with 0 <= push_step < steps"
        )


def _cell_row(
    cell: dict[str, Any],
    factor: float,
    delays: list[float],
    seed: int,
    planner: StepPlanner,
    settings: dict[str, Any],
    timing: Any,
    learnt: tuple[np.ndarray, np.ndarray],
    reach_box: tuple[np.ndarray, np.ndarray],
) -> dict[str, Any]:
    """One row of :func:`push_capturability`: the push of ``factor`` times the ``cell``'s
    per-step survived impulse (N s), measured once, and its verdict per delay (s)."""
    impulse = factor * cell["per_step_median_ns"]
    unit = np.array([*push_bench.DIRECTIONS[cell["direction"]], 0.0])
    t = push_bench.push_time(cell["phase"], settings["push_step"], timing)
    force = impulse / push_bench.PUSH_DURATION_S * unit
    push = Push(t, tuple(force), push_bench.PUSH_DURATION_S)
    at = measured_at(cell["phase"], settings["push_step"], timing)
    m = measure_push(push, seed, planner, settings["steps"], settings["push_step"], at)
    part = {name: part for name, part, _ in push_bench.PHASES}[cell["phase"]]
    return {
        "phase": cell["phase"],
        "direction": cell["direction"],
        "factor": factor,
        "impulse_ns": float(impulse),
        "fell": m.fell,
        "error": m.error,
        "measured_at_s": m.time_s,
        "planned_foothold_m": m.planned.tolist(),
        "other_sole_m": m.other_sole.tolist(),
        "com_m": m.com.tolist(),
        "com_velocity_m_s": m.com_velocity.tolist(),
        "omega_per_s": m.omega,
        "capture_point_m": m.capture_point.tolist(),
        "needs": [_need(m, part, delay, learnt, reach_box) for delay in delays],
    }


def _need(
    m: PushMeasurement,
    part: str,
    delay: float,
    learnt: tuple[np.ndarray, np.ndarray],
    reach_box: tuple[np.ndarray, np.ndarray],
) -> dict[str, Any]:
    """The foothold a push measured as ``m`` needs for a step that touches down ``delay`` s
    later, the swing foot up until then (``m`` measured in the swing, or at the lift-off of
    a push in the weight shift, ``part``): the capture point diverged from the stance
    sole, the capturing foothold (m, or None) and its verdict. A touch-down less than
    :data:`~drake_manifold.humanoid.systems.reactive_control.MIN_REPLAN_REMAINING_S` after a
    swing's push leaves no time for a re-plan: the planned foothold is the only one."""
    from drake_manifold.humanoid.systems.reactive_control import MIN_REPLAN_REMAINING_S

    support, planned = support_box("swing", contact=True), m.planned
    if part == "swing" and delay < MIN_REPLAN_REMAINING_S:
        learnt = tuple(np.r_[planned, bound[2:]] for bound in learnt)
    cp_t = diverged_capture_point(m.capture_point, support, m.omega, delay)
    inside = bool(np.all(cp_t >= support[0]) and np.all(cp_t <= support[1]))
    # The learnt heading nearest parallel soles: the largest turned-sole support.
    yaw_lo, yaw_hi = yaw_range(learnt)
    verdict, foothold = (
        ("no step", None)
        if inside
        else foothold_verdict(
            # The side step starts from the capture point at the push's end.
            cp_t if cp_t[1] <= CONTACT_HALF_EXTENTS[1] else m.capture_point,
            planned,
            learnt,
            reach_box,
            m.omega,
            delay,
            yaw=float(np.clip(0.0, yaw_lo, yaw_hi)),
        )
    )
    return {
        "delay_s": delay,
        "capture_point_m": cp_t.tolist(),
        "foothold_m": None if foothold is None else foothold.tolist(),
        "verdict": verdict,
    }


def _verdict_counts(
    rows: list[dict[str, Any]], factors: list[float], delays: list[float]
) -> dict[str, dict[str, int]]:
    """Per factor and delay, how many rows need each of :data:`VERDICTS`."""
    return {
        f"x{factor:g} after {delay:g} s": {
            v: sum(
                1
                for r in rows
                if r["factor"] == factor
                for n in r["needs"]
                if n["delay_s"] == delay and n["verdict"] == v
            )
            for v in VERDICTS
        }
        for factor in factors
        for delay in delays
    }


#: The verdicts of :func:`foothold_verdict` that one step inside the learnt region captures.
CAPTURED = ("no step", "learnt range")


def touchdown_delay(phase: str, timing: dict[str, float] | None = None) -> float:
    """The time (s) from a push's measurement (:func:`measured_at`) to the touch-down of a
    capture step, for a push in ``phase`` (a
    :data:`~drake_manifold.humanoid.experiment.push_bench.PHASES` name) on the walk's
    schedule ``timing`` (:func:`~drake_manifold.humanoid.experiment.push_bench.walk_timing`;
    default the walk's own), as the reactive planner lands it: in the swing the rest of the
    swing after the push, at most its capture swing
    (:data:`~drake_manifold.humanoid.systems.reactive_control.DEFAULT_CAPTURE_SWING_S`); in
    the weight shift a whole swing after the lift-off (a new foothold there re-plans the
    rest of the step)."""
    from drake_manifold.humanoid.systems.reactive_control import DEFAULT_CAPTURE_SWING_S

    part, rest, timing = _push_part(phase, timing)
    return min(rest, DEFAULT_CAPTURE_SWING_S) if part == "swing" else timing["swing"]


def measured_at(phase: str, push_step: int, timing: dict[str, float] | None = None) -> float:
    """When (s, walk time) the capture analysis measures a push in ``phase`` of step
    ``push_step``: at its end in the swing; in the weight shift at the lift-off, so that the
    walk itself carries it through the rest of the double support, where the weight shift
    moves the centre of pressure (a pendulum left alone there would not shift the weight)."""
    part, _, timing = _push_part(phase, timing)
    if part == "swing":
        return push_bench.push_time(phase, push_step, timing) + push_bench.PUSH_DURATION_S
    return timing["settle"] + push_step * timing["period"] + timing["weight_shift"]


def _push_part(phase: str, timing: dict[str, float] | None) -> tuple[str, float, dict[str, float]]:
    """``(part, rest, timing)``: the part of the step a push in ``phase`` lands in, the time
    (s, at least 0) left of it at the push's end, and the schedule used (``timing``, or the
    walk's own)."""
    table = {name: (part, frac) for name, part, frac in push_bench.PHASES}
    if phase not in table:
        raise InputError(f"unknown phase {phase!r}; choose from {sorted(table)}")
    timing = timing or push_bench.walk_timing()
    part, frac = table[phase]
    return part, max((1.0 - frac) * timing[part] - push_bench.PUSH_DURATION_S, 0.0), timing


def capture_limit(
    quiet: PushMeasurement,
    pushed: PushMeasurement,
    impulse_ns: float,
    part: str,
    delay: float,
    learnt: tuple[np.ndarray, np.ndarray],
    max_impulse_ns: float = 3.0,
    resolution_ns: float = 0.005,
) -> float:
    """The largest impulse (N s, a multiple of ``resolution_ns`` up to ``max_impulse_ns``)
    whose push one capture step inside the ``learnt`` region (``(lower, upper)`` footholds
    ``(dx, dy, psi)``) captures: every impulse up to it has a verdict in :data:`CAPTURED`
    after ``delay`` s in the phase ``part`` (``"weight_shift"`` or ``"swing"``).

    The capture point at the push's end is taken linear in the impulse (the linear
    inverted pendulum's velocity jump ``J / m``): through the ``quiet`` walk's (no push)
    and the ``pushed`` one's (``impulse_ns`` > 0, same walk and push time and direction);
    the rest of the state is the quiet walk's."""
    if not (np.isfinite(impulse_ns) and impulse_ns > 0):
        raise InputError(f"the measured impulse must be > 0 N s, got {impulse_ns}")
    if not (0 < resolution_ns <= max_impulse_ns and np.isfinite(max_impulse_ns)):
        raise InputError(
            f"need 0 < resolution_ns <= max_impulse_ns, got {resolution_ns}, {max_impulse_ns}"
        )
    slope = (pushed.capture_point - quiet.capture_point) / float(impulse_ns)
    steps = int(np.floor(max_impulse_ns / resolution_ns + 1e-9))
    for k in range(steps + 1):
        j = k * resolution_ns
        m = replace(quiet, capture_point=quiet.capture_point + j * slope)
        if _need(m, part, delay, learnt, learnt)["verdict"] not in CAPTURED:
            return max(k - 1, 0) * resolution_ns if k else 0.0
    return steps * resolution_ns


def push_capture_limits(
    phases: Sequence[str] | None = None,
    directions: Sequence[str] | None = None,
    seed: int = 0,
    planner: StepPlanner | None = None,
    probe_ns: float = 0.3,
    refinements: int = 1,
    max_impulse_ns: float = 3.0,
    resolution_ns: float = 0.005,
    steps: int = 2,
    push_step: int = 0,
    json_path: str | os.PathLike | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Per cell (phase x direction), the largest push impulse (N s) that one capture step
    inside the LEARNT region captures, found on measured pushes (:func:`_cell_limit`).

    Per phase the quiet walk (``seed``, no push) is measured at the push's end (a quiet
    walk not captured gives 0); per cell a push of ``probe_ns``, then ``refinements``
    pushes at the limit of the linear model through the last measurement
    (:func:`capture_limit`), then a bisection of measured pushes to ``resolution_ns``.
    A push is captured when its measured capture point has a verdict in :data:`CAPTURED`
    after the touch-down delay (:func:`touchdown_delay`); a walk that falls during the push
    is not. The capture point is not linear in the impulse: the stance foot resists a small
    push, so a line through a small probe overstates the limit many times.

    Returns ``cells`` (``phase``, ``direction``, ``limit_ns`` (the largest measured push
    captured, or 0), ``capped`` (the limit is ``max_impulse_ns``), ``delay_s``,
    ``measured`` (each push: ``impulse_ns``, ``captured``, ``capture_point_m`` or None when
    it fell during the push)), ``learnt_range`` (3-D footholds box), ``settings``,
    ``software``; also written to ``json_path`` (strict JSON)."""
    from drake_manifold.humanoid.planning.step_planner import StepPlanner

    phases = list(phases or [p[0] for p in push_bench.PHASES])
    directions = list(directions or push_bench.DIRECTIONS)
    bad = [d for d in directions if d not in push_bench.DIRECTIONS]
    if bad:
        raise InputError(f"unknown direction(s) {bad}; choose from {list(push_bench.DIRECTIONS)}")
    check_seed(seed)
    if not (np.isfinite(probe_ns) and probe_ns > 0) or int(refinements) < 0:
        raise InputError(f"need probe_ns > 0 and refinements >= 0, got {probe_ns}, {refinements}")
    if not (0 < resolution_ns <= max_impulse_ns and np.isfinite(max_impulse_ns)):
        raise InputError(
            f"need 0 < resolution_ns <= max_impulse_ns, got {resolution_ns}, {max_impulse_ns}"
        )
    planner = planner or StepPlanner.default()
    box = planner.footholds_range("left")
    learnt = (np.asarray(box.lower, dtype=float), np.asarray(box.upper, dtype=float))
    timing = push_bench.walk_timing()
    parts = {name: part for name, part, _ in push_bench.PHASES}

    def measure(phase, direction, impulse):
        unit = np.array([*push_bench.DIRECTIONS[direction], 0.0])
        t = push_bench.push_time(phase, push_step, timing)
        force = impulse / push_bench.PUSH_DURATION_S * unit
        push = Push(t, tuple(force), push_bench.PUSH_DURATION_S)
        return measure_push(
            push, seed, planner, steps, push_step, measured_at(phase, push_step, timing)
        )

    quiet = {phase: measure(phase, directions[0], 0.0) for phase in phases}
    cells = []
    jobs = [(p, d) for p in phases for d in directions]
    for phase, direction in progress_bar(jobs, desc="capture limits", enabled=progress):
        part, delay = parts[phase], touchdown_delay(phase, timing)
        limit, measured = _cell_limit(
            lambda j, p=phase, d=direction: measure(p, d, j),
            quiet[phase], (part, delay, learnt),
            float(probe_ns), int(refinements), float(max_impulse_ns), float(resolution_ns),
        )  # fmt: skip
        cells.append(
            {
                "phase": phase,
                "direction": direction,
                "limit_ns": float(limit),
                "capped": bool(limit >= max_impulse_ns - 1e-12),
                "delay_s": float(delay),
                "measured": measured,
            }
        )
    result = {
        "cells": cells,
        "learnt_range": {"lower": learnt[0].tolist(), "upper": learnt[1].tolist()},
        "quiet_capture_point_m": {p: m.capture_point.tolist() for p, m in quiet.items()},
        "settings": {
            "seed": int(seed),
            "probe_ns": float(probe_ns),
            "refinements": int(refinements),
            "max_impulse_ns": float(max_impulse_ns),
            "resolution_ns": float(resolution_ns),
            "steps": int(steps),
            "push_step": int(push_step),
            "captured_verdicts": list(CAPTURED),
            "model": "linear inverted pendulum, centre of pressure at the nearest support "
            "point; the limit bisected on measured pushes (a fall during the push is not "
            "captured)",
        },
        "software": software_versions(),
    }
    if json_path is not None:
        write_json(json_path, result)
    return result


def _cell_limit(
    measure,
    quiet: PushMeasurement,
    analysis: tuple[str, float, tuple[np.ndarray, np.ndarray]],
    probe_ns: float,
    refinements: int,
    max_impulse_ns: float,
    resolution_ns: float,
) -> tuple[float, list[dict[str, Any]]]:
    """One cell of :func:`push_capture_limits`: ``(limit (N s), measured pushes)``.

    ``measure(j)`` is the :class:`PushMeasurement` of a push of ``j`` N s (raising
    :class:`~drake_manifold.errors.DrakeManifoldError` when the walk falls during it);
    ``analysis`` is ``(part, delay, learnt)`` for :func:`_need`. The verdict is taken
    monotone in the impulse: the limit is the bracket's low end, a measured captured push
    within ``resolution_ns`` of the smallest measured one that is not (or
    ``max_impulse_ns`` when that push is captured)."""
    part, delay, learnt = analysis
    measured: list[dict[str, Any]] = []
    if _need(quiet, part, delay, learnt, learnt)["verdict"] not in CAPTURED:
        return 0.0, measured
    lo, hi, last = 0.0, None, (0.0, quiet)

    def probe(j):
        nonlocal lo, hi, last
        try:
            m = measure(j)
        except DrakeManifoldError:  # it falls during the push: not captured
            m = None
        ok = m is not None and _need(m, part, delay, learnt, learnt)["verdict"] in CAPTURED
        cp = None if m is None else m.capture_point.tolist()
        measured.append({"impulse_ns": float(j), "captured": bool(ok), "capture_point_m": cp})
        if m is not None and j > 0:
            last = (j, m)
        lo, hi = (max(lo, j), hi) if ok else (lo, j if hi is None else min(hi, j))

    probe(min(probe_ns, max_impulse_ns))
    for _ in range(refinements):
        if last[0] <= 0:
            break
        guess = capture_limit(quiet, last[1], last[0], part, delay, learnt, max_impulse_ns,
                              resolution_ns)  # fmt: skip
        top = max_impulse_ns if hi is None else hi
        if not lo + resolution_ns < guess < top - resolution_ns:
            break
        probe(guess)
    if hi is None and lo < max_impulse_ns:
        probe(max_impulse_ns)
    while hi is not None and hi - lo > resolution_ns:
        probe(0.5 * (lo + hi))
    return (max_impulse_ns if hi is None else lo), measured


def format_capturability(result: dict[str, Any]) -> str:
    """The analysis as a table: per cell and factor, the capture point at the push's end
    and, per delay, the foothold needed (cm, stance-sole frame) and its verdict."""
    delays = result["settings"]["delays_s"]
    head = f"{'phase':13s} {'dir':>3s} {'x':>4s} {'N s':>6s} {'cp at end (cm)':>15s}"
    head += "".join(f"  {'foothold after ' + format(d, 'g') + ' s (cm)':>34s}" for d in delays)
    lines = [head, "-" * len(head)]
    for r in result["rows"]:
        cp = np.asarray(r["capture_point_m"]) * 100
        line = (
            f"{r['phase']:13s} {r['direction']:>3s} {r['factor']:4.1f} {r['impulse_ns']:6.3f} "
            f"{cp[0]:7.1f},{cp[1]:6.1f}"
        )
        for n in r["needs"]:
            f = n["foothold_m"]
            where = "" if f is None else f"{100 * f[0]:6.1f},{100 * f[1]:6.1f} "
            line += f"  {where + n['verdict']:>34s}"
        lines.append(line)
    lo, hi = result["learnt_range"]["lower"], result["learnt_range"]["upper"]
    rlo, rhi = result["reach"]["lower"], result["reach"]["upper"]
    lines.append(
        f"learnt range dx {100 * lo[0]:.1f}..{100 * hi[0]:.1f} cm, dy {100 * lo[1]:.1f}.."
        f"{100 * hi[1]:.1f} cm; the swing skill reaches dx {100 * rlo[0]:.1f}..{100 * rhi[0]:.1f}"
        f" cm, dy {100 * rlo[1]:.1f}..{100 * rhi[1]:.1f} cm"
    )
    for key, count in result["counts"].items():
        lines.append(f"{key}: " + ", ".join(f"{v} {n}" for v, n in count.items()))
    return "\n".join(lines)
