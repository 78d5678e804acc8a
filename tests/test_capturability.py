"""The capture analysis of pushes: the pendulum's geometry without the heavy stack, then one
measured push and the swing skill's reach."""

from __future__ import annotations

import json

import numpy as np
import pytest

from drake_manifold.errors import InputError
from drake_manifold.humanoid.experiment.capturability import (
    VERDICTS,
    PushMeasurement,
    capture_limit,
    capturing_foothold,
    diverged_capture_point,
    foothold_verdict,
    format_capturability,
    measure_push,
    measured_at,
    push_capturability,
    to_stance_frame,
    touchdown_delay,
    touchdown_reach,
)
from drake_manifold.humanoid.experiment.push_bench import walk_timing
from drake_manifold.humanoid.robot.model import SOLE_SUPPORT_HALF_EXTENTS
from drake_manifold.humanoid.systems.diagram import WalkStart
from drake_manifold.humanoid.systems.disturbances import Push

H = np.asarray(SOLE_SUPPORT_HALF_EXTENTS)
SOLE = (-H, H)
LEARNT = (np.array([-0.03, -0.09]), np.array([0.03, -0.07]))
REACH = (np.array([-0.12, -0.13]), np.array([0.11, -0.07]))
PLANNED = np.array([0.0, -0.08])


def test_the_capture_point_diverges_from_the_nearest_support_point():
    inside = np.array([0.01, 0.0])
    np.testing.assert_allclose(diverged_capture_point(inside, SOLE, 7.0, 0.3), inside)
    ahead = np.array([H[0] + 0.01, 0.0])
    out = diverged_capture_point(ahead, SOLE, 7.0, 0.1)
    np.testing.assert_allclose(out, [H[0] + 0.01 * np.exp(0.7), 0.0])
    np.testing.assert_allclose(diverged_capture_point(ahead, SOLE, 7.0, 0.0), ahead)
    with pytest.raises(InputError):
        diverged_capture_point(ahead, SOLE, 0.0, 0.1)
    with pytest.raises(InputError):
        diverged_capture_point(ahead, SOLE, 7.0, -0.1)


def _in_double_support(cp, foothold) -> bool:
    """Brute force: is cp a convex combination of a point of each sole's rectangle?"""
    lam = np.linspace(0.0, 1.0, 4001)[:, None]
    a_lo, a_hi = -H * (1 - lam), H * (1 - lam)
    b_lo, b_hi = lam * (foothold - H), lam * (foothold + H)
    return bool(np.any(np.all((cp >= a_lo + b_lo - 1e-9) & (cp <= a_hi + b_hi + 1e-9), axis=1)))


def test_the_capturing_foothold_puts_the_capture_point_in_the_double_support():
    # Already between the soles: the planned foothold holds it.
    np.testing.assert_allclose(capturing_foothold([0.0, -0.04], PLANNED), PLANNED)
    # Wider than the planned foothold: move outward just far enough.
    f = capturing_foothold([0.0, -0.12], PLANNED)
    np.testing.assert_allclose(f, [0.0, -0.12 + H[1]], atol=1e-12)
    # Ahead of the stance sole and to the swing side: a forward step, nearest the plan.
    cp = np.array([0.08, -0.05])
    f = capturing_foothold(cp, PLANNED)
    assert _in_double_support(cp, f)
    for k in (0.05, 0.5):  # nearer the planned foothold: no longer holds it
        assert not _in_double_support(cp, f + k * (PLANNED - f))
    # Confined to a box that cannot hold it: None.
    assert capturing_foothold(cp, PLANNED, LEARNT) is None
    assert _in_double_support(cp, capturing_foothold(cp, PLANNED, REACH))


def test_verdicts_say_where_the_capture_step_must_land():
    def verdict(cp, delay=0.1, **kw):
        return foothold_verdict(cp, PLANNED, LEARNT, REACH, 7.0, delay, **kw)

    assert verdict([0.0, -0.1])[0] == "learnt range"
    kind, f = verdict([0.0, -0.14])
    assert kind == "reach" and LEARNT[0][1] > f[1] >= REACH[0][1]
    assert verdict([0.0, -0.3]) == ("beyond one step", None)
    # Past the stance sole's outer edge the stance foot must side-step once the swing foot
    # carries the weight. With the centre of pressure 8 cm inward the capture point runs
    # fast: a quick step (20 ms) reaches it, one of 0.1 s does not.
    kind, f = verdict([0.0, H[1] + 0.001], delay=0.02)
    assert kind == "side step" and f[1] > 0.0  # the stance foot steps outward
    assert f[1] - PLANNED[1] <= -REACH[0][1] + 1e-12  # within the mirrored reach
    assert verdict([0.0, H[1] + 0.001]) == ("outward", None)
    assert verdict([0.0, 0.035], delay=0.05, swing_down=True)[0] == "side step"
    with pytest.raises(InputError, match="within"):
        capturing_foothold([0.0, 0.0], PLANNED, within=(0.0, 1.0, 2.0))
    with pytest.raises(InputError, match="samples"):
        capturing_foothold([0.0, 0.0], PLANNED, samples=1)


def test_a_capture_step_within_the_learnt_yaws_counts_its_turned_sole():
    """A learnt region whose yaws exclude parallel soles lands the capture step turned: its
    smaller axis-aligned support no longer holds a capture point at the parallel sole's
    edge, which then needs the reach."""
    cp = np.array([0.0, -0.08 - H[1] - 0.005])  # just beyond the learnt sole's outer edge
    wide = (np.array([-0.03, -0.09, 0.2]), np.array([0.03, -0.08, 0.3]))
    kind, f = foothold_verdict(cp, PLANNED, wide, REACH, 7.0, 0.0)
    assert kind == "learnt range"
    kind, f = foothold_verdict(cp, PLANNED, wide, REACH, 7.0, 0.0, yaw=0.2)
    # The parallel sole of the reach holds it with its outer contact edge.
    assert kind == "reach" and f[1] == pytest.approx(cp[1] + H[1])


def _measurement(cp, planned=PLANNED, other=(0.0, -0.08)):
    return PushMeasurement(
        fell=False, error=None, time_s=1.0, com=np.array([*cp, 0.2]),
        com_velocity=np.zeros(3), omega=7.0, capture_point=np.asarray(cp, dtype=float),
        planned=np.asarray(planned, dtype=float), other_sole=np.asarray(other, dtype=float),
        stance="left",
    )  # fmt: skip


def test_the_capture_limit_is_the_largest_impulse_one_learnt_step_captures():
    """A push toward the swing foot in the swing moves the capture point 10 cm per N s: it
    is captured as long as some learnt foothold's double support holds it at touch-down."""
    learnt = (np.array([-0.03, -0.09, -0.2]), np.array([0.03, -0.08, 0.2]))
    quiet, pushed = _measurement([0.0, 0.0]), _measurement([0.0, -0.1])
    limit = capture_limit(quiet, pushed, 1.0, "swing", 0.1, learnt, resolution_ns=0.01)
    assert 0.0 < limit < 3.0

    # By hand: the capture point diverges for 0.1 s from the stance sole's edge, then the
    # widest learnt foothold's outer contact edge must hold it.
    def diverged(j):
        return diverged_capture_point(np.array([0.0, -0.1 * j]), SOLE, 7.0, 0.1)

    assert diverged(limit)[1] >= learnt[0][1] - H[1] - 1e-12
    assert diverged(limit + 0.01)[1] < learnt[0][1] - H[1]
    # A wider learnt region captures more; a later touch-down less.
    wider = (learnt[0] - [0.0, 0.02, 0.0], learnt[1])
    assert capture_limit(quiet, pushed, 1.0, "swing", 0.1, wider, resolution_ns=0.01) > limit
    assert capture_limit(quiet, pushed, 1.0, "swing", 0.3, learnt, resolution_ns=0.01) < limit
    # The same capture point from half the impulse: twice the slope, half the limit.
    half = capture_limit(quiet, pushed, 0.5, "swing", 0.1, learnt, resolution_ns=0.01)
    assert half == pytest.approx(limit / 2, abs=0.01)
    # Away from the swing foot no foothold can follow past the stance sole's outer edge.
    outward = _measurement([0.0, 0.1])
    assert capture_limit(quiet, outward, 1.0, "swing", 0.1, learnt, resolution_ns=0.01) < 0.3
    with pytest.raises(InputError, match="impulse"):
        capture_limit(quiet, pushed, 0.0, "swing", 0.1, learnt)
    with pytest.raises(InputError, match="resolution"):
        capture_limit(quiet, pushed, 1.0, "swing", 0.1, learnt, resolution_ns=0.0)


def test_a_push_ending_just_before_touch_down_is_caught_by_the_planned_foothold_only():
    # No re-plan starts within MIN_REPLAN_REMAINING_S of the touch-down, so a wider learnt
    # region captures no more; earlier in the swing it does.
    learnt = (np.array([-0.03, -0.09, -0.2]), np.array([0.03, -0.08, 0.2]))
    wider = (learnt[0] - [0.0, 0.02, 0.0], learnt[1])
    quiet, pushed = _measurement([0.0, 0.0]), _measurement([0.0, -0.1])
    late = [capture_limit(quiet, pushed, 1.0, "swing", 0.01, box) for box in (learnt, wider)]
    assert late[0] == late[1] > 0
    early = [capture_limit(quiet, pushed, 1.0, "swing", 0.1, box) for box in (learnt, wider)]
    assert early[1] > early[0]


def test_a_weight_shift_push_needs_the_foothold_after_a_whole_swing():
    """Measured at the lift-off, the capture point just inside the swing foot's side of the
    stance sole's edge runs on for a whole swing (0.45 s here): the push is captured while
    the widest learnt foothold's outer contact edge holds it at touch-down."""
    learnt = (np.array([-0.03, -0.09, -0.2]), np.array([0.03, -0.08, 0.2]))
    quiet = _measurement([0.0, -H[1] - 0.002])
    pushed = _measurement([0.0, -H[1] - 0.012])  # 1 cm further per N s
    limit = capture_limit(quiet, pushed, 1.0, "weight_shift", 0.45, learnt, resolution_ns=0.001)
    by_hand = (0.09 / np.exp(7.0 * 0.45) - 0.002) / 0.01
    assert limit == pytest.approx(by_hand, abs=0.0011)
    # The same capture point half a swing before touch-down is captured further out.
    assert capture_limit(quiet, pushed, 1.0, "weight_shift", 0.2, learnt) > limit


def test_the_capture_step_touches_down_when_the_reactive_planner_lands_it():
    timing = walk_timing()
    from drake_manifold.humanoid.systems.reactive_control import DEFAULT_CAPTURE_SWING_S

    assert touchdown_delay("late_swing", timing) == pytest.approx(0.25 * timing["swing"] - 0.1)
    assert touchdown_delay("early_swing", timing) == pytest.approx(
        min(0.85 * timing["swing"] - 0.1, DEFAULT_CAPTURE_SWING_S)
    )
    # In the weight shift a new foothold re-plans the rest of the step: a whole swing after
    # the lift-off, where the push is measured.
    assert touchdown_delay("weight_shift", timing) == pytest.approx(timing["swing"])
    lift_off = timing["settle"] + timing["period"] + timing["weight_shift"]
    assert measured_at("weight_shift", 1, timing) == pytest.approx(lift_off)
    assert measured_at("mid_swing", 1, timing) == pytest.approx(
        lift_off + 0.45 * timing["swing"] + 0.1
    )
    with pytest.raises(InputError, match="phase"):
        touchdown_delay("jump", timing)


def test_world_points_go_to_the_left_stance_frame():
    pose = (1.0, 2.0, 0.0, np.pi / 2)  # stance sole at (1, 2), facing +y
    ahead_world = np.array([1.0, 2.1, 0.2])
    np.testing.assert_allclose(
        to_stance_frame(ahead_world, pose, "left"), [0.1, 0, 0.2], atol=1e-12
    )
    right_of_it = np.array([1.05, 2.0, 0.0])  # world +x is the sole's right
    np.testing.assert_allclose(
        to_stance_frame(right_of_it, pose, "left"), [0, -0.05, 0], atol=1e-12
    )
    # A right stance is mirrored: the sole's left (the swing side) becomes y < 0.
    left_of_it = np.array([0.95, 2.0, 0.0])
    np.testing.assert_allclose(
        to_stance_frame(left_of_it, pose, "right"), [0, -0.05, 0], atol=1e-12
    )
    velocity = np.array([0.0, 0.3, 0.0])
    np.testing.assert_allclose(
        to_stance_frame(velocity, pose, "right", vectors=True), [0.3, 0.0, 0.0], atol=1e-12
    )


@pytest.fixture(scope="module")
def planner():
    from drake_manifold.humanoid.planning.step_planner import StepPlanner

    return StepPlanner.default()


def test_a_measured_forward_push_moves_the_capture_point_forward(planner):
    from drake_manifold.humanoid.experiment.push_bench import push_time

    t = push_time("mid_swing", 0, walk_timing())  # on the walk's own schedule
    quiet = measure_push(Push(t, (0.0, 0.0, 0.0), 0.1), 0, planner)
    pushed = measure_push(Push(t, (6.0, 0.0, 0.0), 0.1), 0, planner)
    assert quiet.stance == pushed.stance == "left" and not pushed.fell
    assert t + 0.1 <= pushed.time_s <= t + 0.1 + 0.02  # the first sample after the push
    np.testing.assert_allclose(pushed.other_sole, WalkStart.default().foothold)
    box = planner.footholds_range("left")
    assert box.lower[1] <= pushed.planned[1] <= box.upper[1]
    assert 6.0 < pushed.omega < 9.0 and 0.1 < pushed.com[2] < 0.2
    assert pushed.com_velocity[0] > 0.1 > abs(quiet.com_velocity[0])
    assert pushed.capture_point[0] > quiet.capture_point[0] + 0.02


def test_push_capturability_classifies_each_cell_and_writes_strict_json(planner, tmp_path):
    table = {
        "cells": [
            {"phase": "mid_swing", "direction": "+y", "per_step_median_ns": 0.375},
            {"phase": "mid_swing", "direction": "-y", "per_step_median_ns": 0.5},
        ],
        "settings": {"steps": 2, "push_step": 0},
    }
    result = push_capturability(
        table,
        factors=(1.5,),
        delays=(0.1,),
        planner=planner,
        reach={
            "lower": list(REACH[0]),
            "upper": list(REACH[1]),
            "resolution_m": 0.005,
            "solves": 0,
        },
        json_path=tmp_path / "cap.json",
        progress=False,
    )
    rows = {r["direction"]: r for r in result["rows"]}
    # Away from the swing foot in single support: past the stance sole's outer edge.
    assert rows["+y"]["capture_point_m"][1] > H[1]
    assert rows["+y"]["needs"][0]["verdict"] in ("side step", "outward")
    assert rows["-y"]["capture_point_m"][1] < 0.0
    assert rows["-y"]["needs"][0]["verdict"] in VERDICTS[:4]
    assert sum(result["counts"]["x1.5 after 0.1 s"].values()) == 2
    assert json.loads((tmp_path / "cap.json").read_text())["rows"][0]["impulse_ns"] == 0.5625
    assert "outward" in format_capturability(result)
    for bad in ({"factors": (0.0,)}, {"delays": (-0.1,)}, {"seed": -1}):
        with pytest.raises(InputError):
            push_capturability(table, planner=planner, progress=False, **bad)
    late = {"steps": 2, "push_step": 2}
    for broken in (
        {"cells": []},
        {"cells": [{"phase": "jump"}], "settings": table["settings"]},
        {"cells": table["cells"], "settings": late},
        {"cells": [{**table["cells"][0], "per_step_median_ns": np.inf}], "settings": late},
    ):
        with pytest.raises(InputError, match="push_benchmark result"):
            push_capturability(broken, planner=planner, progress=False)


def test_the_swing_skill_reaches_beyond_the_learnt_range():
    from drake_manifold.humanoid.skills.task_space import SWING_REGION_LEFT, foothold_region

    learnt = foothold_region(SWING_REGION_LEFT, "swing")
    reach = touchdown_reach(resolution=0.02, yaw_resolution=0.1)
    lower, upper = np.asarray(reach["lower"]), np.asarray(reach["upper"])
    assert lower.shape == upper.shape == (3,)  # (dx, dy, psi)
    assert np.all(lower <= learnt.lower) and np.all(upper[[0, 2]] >= learnt.upper[[0, 2]])
    assert upper[1] <= -0.06  # the legs do not cross
    # At the yaw limits the position reach is measured too, from the turned sole.
    assert [a["yaw_rad"] for a in reach["at_yaw"]] == [lower[2], upper[2]]
    for at in reach["at_yaw"]:
        assert np.all(np.asarray(at["lower"]) <= np.asarray(at["upper"]))
    with pytest.raises(InputError):
        touchdown_reach(resolution=0.0)
    with pytest.raises(InputError, match="yaw_resolution"):
        touchdown_reach(yaw_resolution=2.0)


def test_the_capture_limits_follow_the_measured_pushes_not_a_line(monkeypatch):
    """The stance foot resists a small push, so the capture point hardly moves below
    0.5 N s and then runs 10 cm per N s toward the swing side; above 1.2 N s the walk falls
    during the push. The limit is the largest measured push whose capture point one learnt
    step holds, not the line through the small probe (which would reach 3 N s), and a push
    the walk falls under is never inside it."""
    from drake_manifold.errors import DrakeManifoldError
    from drake_manifold.humanoid.experiment import capturability

    def cp_of(j):
        return np.array([0.0, -0.1 * max(j - 0.5, 0.0) - 0.001 * j])

    measured = []

    def stand_in(push, seed, planner, steps=2, push_step=0, at_s=None, **kwargs):
        j = push.impulse
        measured.append(j)
        if j > 1.2:
            raise DrakeManifoldError("the walk's log ends before the push's end")
        return _measurement(cp_of(j), planned=(0.0, -0.085), other=(0.0, -0.085))

    class Planner:
        def footholds_range(self, stance):
            from types import SimpleNamespace

            return SimpleNamespace(lower=[-0.05, -0.09, -0.2], upper=[0.05, -0.08, 0.2])

    monkeypatch.setattr(capturability, "measure_push", stand_in)
    result = capturability.push_capture_limits(
        ["mid_swing"], ["-y"], planner=Planner(), resolution_ns=0.01, progress=False
    )
    (cell,) = result["cells"]
    # By hand: above 0.5 N s the capture point is the line from cp_of(0.5).
    learnt = (np.array([-0.05, -0.09, -0.2]), np.array([0.05, -0.08, 0.2]))
    base, later = (_measurement(cp_of(j), other=(0.0, -0.085)) for j in (0.5, 1.5))
    expected = 0.5 + capture_limit(base, later, 1.0, "swing", cell["delay_s"], learnt,
                                   resolution_ns=0.001)  # fmt: skip
    limit = cell["limit_ns"]
    assert 0.5 < limit < 1.2 and not cell["capped"]
    assert expected - 0.01 - 1e-9 <= limit <= expected + 1e-9
    assert any(abs(m["impulse_ns"] - limit) < 1e-9 for m in cell["measured"])  # measured
    assert len(measured) <= 16
