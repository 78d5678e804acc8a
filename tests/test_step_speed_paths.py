"""The step planner's compiled paths against the numpy algorithm they replace: the anchor
transport's tail and the weight shift's spline evaluation (``humanoid/planning/_phase_model.py``)
and the re-plans built on them, on fixed random steps; references computed here, so they hold
for any shipped data."""

from __future__ import annotations

import importlib.util
import warnings
from pathlib import Path

import numpy as np
import pytest

from drake_manifold import OutsideSupportWarning
from drake_manifold.humanoid import StepPlanner
from drake_manifold.humanoid.planning import replan_swing, replan_weight_shift
from drake_manifold.humanoid.planning._phase_model import _spline_values, _transported
from drake_manifold.utils import numba_kernel

pytest.importorskip("numba")

TOOLS = Path(__file__).resolve().parent.parent / "tools"


@pytest.fixture(scope="module")
def planner():
    return StepPlanner.default()


def _steps(planner, n: int, seed: int):
    """``n`` random left-stance steps ``(q_start, target)`` in the learnt box of footholds,
    drawn as ``tools/step_speed.py`` draws the steps it times (its ``make_jobs``)."""
    spec = importlib.util.spec_from_file_location("step_speed_tool", TOOLS / "step_speed.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    return tool.make_jobs(planner, n, seed)


def test_the_compiled_splines_are_scipys_bit_for_bit(planner):
    """The weight shift's demo splines evaluated by the compiled loop, inside, at and beyond
    their breakpoints, are scipy's values exactly."""
    ws = planner.phases["weight_shift"]
    assert ws._spline_breaks is not None
    rows = np.array([0, len(ws.splines) // 2, len(ws.splines) - 1])
    s = np.concatenate(
        [np.random.default_rng(0).uniform(-0.2, 1.2, 50), ws._spline_breaks[rows[1]]]
    )
    out = np.empty((len(s), len(rows), ws._spline_coefficients.shape[-1]))
    numba_kernel(_spline_values)(ws._spline_breaks, ws._spline_coefficients, rows, s, out)
    assert np.array_equal(out, np.stack([ws.splines[j](s) for j in rows], axis=1))


@pytest.mark.parametrize("kind", ["swing", "weight_shift"])
def test_the_compiled_transport_is_the_numpy_one(planner, kind):
    """Given the same anchors and kinematics, the compiled transport tail (tangent maps
    ``H (J H)⁻¹``, Heun point, correction, blend) gives the numpy steps' poses, tangent maps
    and Jacobians to 1e-12."""
    model = planner.phases[kind]
    rng = np.random.default_rng(1)
    X = model.x[rng.choice(len(model.x), 8, replace=False)] + rng.normal(0.0, 2e-3, (8, 4))
    n = len(X)
    A, XA, GA, W, _ = model.anchors(X)
    K = A.shape[1]
    A, XA, GA = A.reshape(n * K, 19), XA.reshape(n * K, 4), GA.reshape(n * K, 19, 4)
    Xr = np.repeat(X, K, axis=0)
    dx = Xr - XA
    q1 = A + (GA @ dx[:, :, None])[:, :, 0]
    f1, J1 = model.task_and_jacobian(q1)
    Q, G, J = np.empty((n, 19)), np.empty((n, 19, 4)), np.empty((n, 4, 19))
    numba_kernel(_transported)(A, GA, dx, q1, f1, J1, model.field.tangent_basis(q1), Xr, W, Q, G, J)
    G1 = model.tangent_map(q1, J1)
    q2 = A + 0.5 * ((GA + G1) @ dx[:, :, None])[:, :, 0]
    q3 = q2 + (G1 @ (Xr - f1 - (J1 @ (q2 - q1)[:, :, None])[:, :, 0])[:, :, None])[:, :, 0]
    Wf = np.asarray(W).reshape(n, K, 1)
    np.testing.assert_allclose(Q, (Wf * q3.reshape(n, K, 19)).sum(axis=1), rtol=0, atol=1e-12)
    want_G = (Wf[..., None] * G1.reshape(n, K, 19, 4)).sum(axis=1)
    np.testing.assert_allclose(G, want_G, rtol=0, atol=1e-12)
    want_J = (Wf[..., None] * J1.reshape(n, K, 4, 19)).sum(axis=1)
    np.testing.assert_allclose(J, want_J, rtol=0, atol=1e-12)


def test_the_compiled_replans_are_the_numpy_ones(planner):
    """A mid-swing and a mid-weight-shift re-plan of fixed random steps, disturbed by 0.01
    rad, are the same with the compiled paths as on numpy (the algorithm they replace) to
    1e-9 rad, and end exactly at their given ends."""
    kinematics = planner.kinematics
    noise = 0.01 * np.random.default_rng(2).standard_normal((2, 19))
    saved = kinematics.compiled
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OutsideSupportWarning)
        cases = []
        for q_start, target in _steps(planner, 4, seed=3):
            plan = planner.plan_step(q_start, "left", target)
            mid = len(plan.swing.path) // 2
            cases.append(
                (
                    plan.swing.path[mid] + noise[0],
                    target,
                    plan.weight_shift.path[mid] + noise[1],
                    plan.swing.path[0],
                )
            )
        paths = {}
        try:
            for compiled in (True, False):
                kinematics.compiled = compiled
                paths[compiled] = [
                    path
                    for q_swing, target, q_shift, lift_off in cases
                    for path in (
                        replan_swing(planner, q_swing, "left", target, 15).path,
                        replan_weight_shift(planner, q_shift, "left", lift_off).path,
                    )
                ]
        finally:
            kinematics.compiled = saved
    for fast, slow in zip(paths[True], paths[False], strict=True):
        np.testing.assert_allclose(fast, slow, rtol=0, atol=1e-9)
    for (_, _, _, lift_off), fast in zip(cases, paths[True][1::2], strict=True):
        assert np.array_equal(fast[-1], lift_off)
