"""Time the sensitivity chart's evaluation with its Jacobian: the block-sparse products
(``chart._Interpolant``) against the previous single dense product, interleaved in one process.

Usage: python tools/chart_eval_timing.py [--repeats 400] [--arm-queries 20] [--json out.json]

On the shipped KHR-1HV phase charts (30 goals from the demos' own task values) it times
``chart_poses(z, jacobian=True)``, cold and warm, under the one-BLAS-thread limit the phase
chart applies (the chart's correction takes its tangents from ``tangent_chart_`` since
docs/DESIGN.md §13.3, which this layout does not touch: ``tools/step_timing.py`` times
that); on the arm (seed 0, the
bench's chart and 30 via points) the chart geodesic's ``plan`` per path. Prints medians,
ratios (dense / block-sparse) and the largest difference of the two evaluations
(docs/DESIGN.md §13).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from functools import cached_property

import numpy as np

from drake_manifold.io.files import report_header, write_json
from drake_manifold.learning.chart import SensitivityChart, _Interpolant, demo_sensitivities


class DenseInterpolant(_Interpolant):
    """The same interpolant evaluated as before: every feature ``φ``, ``r_k φ``,
    ``r_k r_l φ`` (k <= l) and ``[1, z]`` in one matrix, one product with the dense
    ``(n (1 + d + d (d + 1) / 2) + 1 + d, (1 + d) D)`` weights, zero blocks included."""

    @classmethod
    def like(cls, chart: _Interpolant) -> DenseInterpolant:
        return cls(chart.centres, chart.value_weights, chart.eps2)

    @cached_property
    def _dense_weights(self) -> np.ndarray:
        n, d = self.centres.shape
        V = self.value_weights
        D = V.shape[1]
        c = 2.0 * self.eps2
        a, b = V[:n], V[n : (1 + d) * n].reshape(d, n, D) / c
        pairs = [(k, l) for k in range(d) for l in range(k, d)]
        W = np.zeros((1 + d + len(pairs), n, 1 + d, D))
        W[0, :, 0] = a
        W[0, :, 1:] = c * b.transpose(1, 0, 2)
        for k in range(d):
            W[1 + k, :, 0] = c * b[k]
            W[1 + k, :, 1 + k] = -c * a
        for row, (k, l) in enumerate(pairs, start=1 + d):
            W[row, :, 1 + l] -= c * c * b[k]
            if k != l:
                W[row, :, 1 + k] -= c * c * b[l]
        tail = np.zeros((1 + d, 1 + d, D))
        C = V[(1 + d) * n + 1 :]
        tail[0, 0], tail[0, 1:], tail[1:, 0] = V[(1 + d) * n], C, C
        return np.vstack([W.reshape(-1, (1 + d) * D), tail.reshape(1 + d, -1)])

    def __call__(self, z: np.ndarray, jacobian: bool = False):
        if not jacobian:
            return super().__call__(z)
        m, d = z.shape
        n = len(self.centres)
        blocks = 1 + d + d * (d + 1) // 2
        F = np.empty((m, blocks * n + 1 + d))
        r = [zk[:, None] - ck for zk, ck in zip(z.T, self._centre_columns, strict=True)]
        phi = F[:, :n]
        np.exp(-self.eps2 * sum(rk * rk for rk in r), out=phi)
        for k in range(d):
            np.multiply(r[k], phi, out=F[:, (1 + k) * n : (2 + k) * n])
        col = 1 + d
        for k in range(d):
            for l in range(k, d):
                np.multiply(
                    r[k], F[:, (1 + l) * n : (2 + l) * n], out=F[:, col * n : (col + 1) * n]
                )
                col += 1
        F[:, blocks * n] = 1.0
        F[:, blocks * n + 1 :] = z
        out = (F @ self._dense_weights).reshape(m, 1 + d, -1)
        return out[:, 0], out[:, 1:].transpose(0, 2, 1)


def interleaved(calls: dict, repeats: int, burst: int = 1) -> dict:
    """Median wall time (s) of each of ``calls`` (name -> function), taking turns
    ``repeats`` times, each turn ``burst`` calls in a row (1: every call follows the other
    method's, its weights evicted from the cache; 10: most calls find them warm)."""
    times = {name: [] for name in calls}
    for _ in range(repeats):
        for name, call in calls.items():
            for _ in range(burst):
                t0 = time.perf_counter()
                call()
                times[name].append(time.perf_counter() - t0)
    return {name: float(np.median(t)) for name, t in times.items()}


def _extended(chart: _Interpolant, z: np.ndarray):
    """Value and Jacobian of ``chart`` at ``z`` from its coefficients in extended precision
    (``np.longdouble``), the dense formula: the yardstick of both evaluations' rounding."""
    L = np.longdouble
    n, d = chart.centres.shape
    V = chart.value_weights.astype(L)
    eps2, z, X = L(chart.eps2), z.astype(L), chart.centres.astype(L)
    c = 2 * eps2
    a, cb = V[:n], V[n : (1 + d) * n].reshape(d, n, -1)
    r = z[:, None, :] - X[None]
    phi = np.exp(-eps2 * np.sum(r * r, axis=-1))
    value = phi @ a + sum((r[..., k] * phi) @ cb[k] for k in range(d))
    value = value + V[(1 + d) * n] + z @ V[(1 + d) * n + 1 :]
    jac = [
        phi @ cb[l]
        - c * ((r[..., l] * phi) @ a)
        - c * sum((r[..., k] * r[..., l] * phi) @ cb[k] for k in range(d))
        + V[(1 + d) * n + 1 + l]
        for l in range(d)
    ]
    return value, np.stack(jac, axis=-1)


def _difference(chart: _Interpolant, z: np.ndarray) -> dict:
    """Largest differences, relative to the largest entry: block-sparse against dense, and
    each against the extended-precision evaluation (their rounding)."""
    new, old = chart(z, jacobian=True), DenseInterpolant.like(chart)(z, jacobian=True)
    exact = _extended(chart, z)

    def rel(x, y):
        return float(np.abs(x - y).max() / np.abs(y).max())

    out = {}
    for i, part in enumerate(("value", "jacobian")):
        out[part] = {
            "block_sparse_vs_dense": rel(new[i], old[i]),
            "dense_vs_extended": rel(old[i], exact[i]),
            "block_sparse_vs_extended": rel(new[i], exact[i]),
        }
    return out


def _timing_row(times: dict, sizes: dict, difference: dict) -> dict:
    return {
        **sizes,
        "dense_ms": 1e3 * times["dense"],
        "block_sparse_ms": 1e3 * times["block_sparse"],
        "ratio": times["dense"] / times["block_sparse"],
        "difference": difference,
    }


def _swapped(chart: SensitivityChart, interpolant: _Interpolant, call):
    """``call`` with ``chart`` evaluating through ``interpolant``."""

    def run():
        chart.chart_ = interpolant
        call()

    return run


def phase_rows(chart, goals: np.ndarray, repeats: int) -> dict:
    """``chart_poses(z, jacobian=True)`` (one BLAS thread, cold and warm)
    of one phase chart, dense against block-sparse."""
    from drake_manifold.humanoid.planning.phase_chart import _one_blas_thread

    z = chart.chart_coordinates(goals)
    new, dense = chart.chart_, DenseInterpolant.like(chart.chart_)
    n, d = new.centres.shape
    sizes = {"n": n, "d": d, "D": chart.joint_dim, "m": len(z)}
    out = {}
    for name, call, burst in [
        ("chart_poses_jacobian", lambda: chart.chart_poses(z, jacobian=True), 1),
        ("chart_poses_jacobian_warm", lambda: chart.chart_poses(z, jacobian=True), 10),
    ]:
        calls = {"dense": _swapped(chart, dense, call), "block_sparse": _swapped(chart, new, call)}
        with _one_blas_thread():
            times = interleaved(calls, repeats // burst, burst)
        out[name] = _timing_row(times, sizes, {})
    chart.chart_ = new
    out["chart_poses_jacobian"]["difference"] = _difference(new, z)
    return out


def humanoid_rows(repeats: int) -> dict:
    """Per phase (the shipped demos and sensitivities): :func:`phase_rows` on 30 goals
    drawn (seed 0) from the phase's demos."""
    from drake_manifold.humanoid.planning.phase_chart import phase_chart
    from drake_manifold.humanoid.shipped import load_default_demos, load_default_sensitivities

    demos = load_default_demos()
    sens = load_default_sensitivities(demos)
    out = {}
    for kind in ("swing", "weight_shift"):
        chart = phase_chart(kind, demos[kind], sens[kind])
        rows = np.random.default_rng(0).choice(len(demos[kind]), 30, replace=False)
        out[kind] = phase_rows(chart, demos[kind].x[rows], repeats)
    return out


def arm_row(queries: int, repeats: int) -> dict:
    """The arm's chart geodesic (the bench's chart: seed 0, its training demos and
    sensitivities, 30 via points) per path on the first ``queries`` interpolation and
    extrapolation queries of trial 0."""
    from drake_manifold.arm.experiment import ArmSettings, evaluation_settings, generate_demos
    from drake_manifold.evaluation.protocol import query_goals
    from drake_manifold.planning.chart_geodesic import ChartGeodesicPlanner

    settings = ArmSettings(seed=0)
    skill = settings.skill()
    train = generate_demos(settings, show_progress=False).subsample(settings.n_train, 0)
    chart = SensitivityChart(skill.task_map, on_failure="keep", random_state=0)
    chart.fit(train, demo_sensitivities(skill, train))
    planner = ChartGeodesicPlanner(chart, n_via=settings.n_via)
    ends = []
    for kind in ("interp", "extrap"):
        goals = query_goals(skill, evaluation_settings(settings), 0, kind)[:queries]
        ends += [[skill.solve(x).raise_if_failed().q for x in pair] for pair in goals]
    new, dense = chart.chart_, DenseInterpolant.like(chart.chart_)

    def plan_all():
        for q0, q1 in ends:
            planner.plan(q0, q1)

    calls = {
        "dense": _swapped(chart, dense, plan_all),
        "block_sparse": _swapped(chart, new, plan_all),
    }
    times = interleaved(calls, repeats)
    chart.chart_ = new
    per_path = {name: t / len(ends) for name, t in times.items()}
    n, d = new.centres.shape
    z = chart.chart_coordinates(skill.task_map(np.array(ends).reshape(-1, skill.joint_dim)))
    sizes = {"n": n, "d": d, "D": chart.joint_dim, "m": settings.n_via - 2, "paths": len(ends)}
    return _timing_row(per_path, sizes, _difference(new, z))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=400, help="interleaved repeats (humanoid)")
    parser.add_argument("--arm-queries", type=int, default=20, help="arm queries per kind")
    parser.add_argument("--arm-repeats", type=int, default=15, help="repeats of the arm's paths")
    parser.add_argument("--json", default=None, help="also write the results here")
    args = parser.parse_args()
    result = {
        **report_header(),
        "settings": vars(args),
        "humanoid": humanoid_rows(args.repeats),
        "arm_chart_geodesic_per_path": arm_row(args.arm_queries, args.arm_repeats),
    }
    print(
        json.dumps(
            {k: v for k, v in result.items() if k in ("humanoid", "arm_chart_geodesic_per_path")},
            indent=2,
        )
    )
    if args.json:
        write_json(args.json, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
