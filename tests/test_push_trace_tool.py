"""``tools/push_trace.py``: its figure from made-up traces, and one real traced walk (a push
small enough that the robot stands)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

TOOLS = Path(__file__).resolve().parent.parent / "tools"


@pytest.fixture(scope="module")
def tool():
    spec = importlib.util.spec_from_file_location("push_trace_tool", TOOLS / "push_trace.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _walk(phase: str, impulse: float, fell: bool) -> dict:
    t = np.linspace(0.0, 2.0, 201)
    y = 0.0425 + (0.05 * np.clip(t - 1.2, 0.0, None) if fell else 0.0)
    return {
        "phase": phase, "impulse_ns": impulse, "push_start_s": 1.1, "fell": fell,
        "fall_time_s": 1.9 if fell else None, "stance_sole_y_m": 0.0425,
        "time_s": t.tolist(), "com_y_m": np.broadcast_to(y, t.shape).tolist(),
    }  # fmt: skip


def test_the_figure_draws_one_panel_per_phase_traced(tool, tmp_path):
    walks = [_walk("mid_swing", 0.25, False), _walk("mid_swing", 0.35, True)]
    out = tool.draw(walks, tmp_path / "one.png")
    assert out.stat().st_size > 10_000
    walks.append(_walk("weight_shift", 0.5, False))
    assert tool.draw(walks, tmp_path / "two.png").stat().st_size > out.stat().st_size


def test_a_traced_walk_reports_the_push_and_the_stance_sole(tool):
    from drake_manifold.humanoid import StepPlanner

    walk = tool.traced_walk(StepPlanner.default(), 0, "mid_swing", 0.1)
    assert not walk["fell"] and walk["first_step_touched_down"]
    assert abs(walk["stance_sole_y_m"] - 0.0425) < 0.005
    # A small push leaves the stance sole flat on the ground (within a few degrees).
    assert 0.0 <= walk["first_step_stance_sole_tilt_max_deg"] < 3.0
    # The CoM stays inside the stance sole's outer contact edge (and then moves on to the
    # next stance, toward -y).
    assert walk["com_y_max_after_push_m"] < walk["stance_sole_y_m"] + 0.0275
    assert walk["com_y_min_after_push_m"] < 0.0
    assert len(walk["time_s"]) == len(walk["com_y_m"]) > 100
