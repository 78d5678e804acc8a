"""The exact crease points where a creased plan's straight task line crosses from one
active set to the next (docs/DESIGN.md §10.5, §10.6), from the switches that the nearest
demos' labels guess along it."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from drake_manifold.planning.creases.faces import CreasePoint, crease_point
from drake_manifold.skills.constraints import ActiveSet, kkt_multipliers, margin_values

__all__ = ["line_crossings", "missed_switch"]


def line_crossings(
    skill,
    nearest: Callable[[np.ndarray], int],
    support_q: np.ndarray,
    x_a: np.ndarray,
    x_b: np.ndarray,
    charts: list[ActiveSet],
    brackets: list[tuple[float, float]],
    strict_end: bool = True,
    ends: np.ndarray | None = None,
) -> tuple[list[ActiveSet], list[CreasePoint], str | None]:
    """The exact crease points of the switches between consecutive ``charts`` on the task
    line ``x_a -> x_b`` (``(d,)`` each), switch ``k`` guessed within ``brackets[k]`` (line
    parameters ``s``); each search starts from the support pose ``support_q[nearest(x)]``
    ``(N, D)`` at a task value ``x`` on the line. Returns ``(charts, crease points,
    reason)``: the charts actually crossed (a guessed switch with no crease point is
    skipped, a switch and its undoing at one point cancel) and a failure reason (None on
    success). With ``strict_end`` the last chart must be ``charts[-1]`` (known from a
    pose); ``ends`` ``(2, D)``, the query's end poses, seed a last search for that
    switch."""
    out_charts, crossings, skipped = [charts[0]], [], []
    for b, (lo, hi) in zip(charts[1:], brackets):
        a = out_charts[-1]
        if a == b:
            continue
        diff = set(a) ^ set(b)
        if len(diff) != 1:
            return (
                out_charts,
                crossings,
                (
                    f"the path switches {sorted(diff)} at once between charts {list(a)} and "
                    f"{list(b)}; only one constraint may switch at a crease"
                ),
            )
        s0 = 0.5 * (lo + hi)
        switching = diff.pop()
        after = crossings[-1].s if crossings else 0.0
        common = sorted(set(a) & set(b))
        seeds = _crease_seeds(
            nearest, support_q, x_a, x_b, s0, after, strict_end and b == charts[-1], ends
        )
        for seed, q0 in seeds:
            point = crease_point(skill, x_a, x_b, common, switching, q0, seed)
            if point.converged and after - 1e-9 <= point.s <= 1 + 1e-9:
                break
        if not point.converged or not after - 1e-9 <= point.s <= 1 + 1e-9:
            # No crease on the segment here: the nearest-demo labels only guessed one.
            skipped.append(
                f"{switching!r} near s = {s0:.3f} (KKT residual {point.residual:.2e}, "
                f"s = {point.s:.3f})"
            )
            continue
        if crossings and abs(point.s - crossings[-1].s) < 1e-7 and len(out_charts) > 1:
            # The nearest-demo labels flickered at one crease: no piece in between.
            crossings.pop()
            out_charts.pop()
            continue
        crossings.append(point)
        out_charts.append(b)
    if strict_end and out_charts[-1] != charts[-1]:
        return (
            out_charts,
            crossings,
            (
                f"the path must end in chart {list(charts[-1])} but no exact crease point "
                f"into it was found on the task line (tried: {'; '.join(skipped)})"
            ),
        )
    return out_charts, crossings, None


def _crease_seeds(nearest, support_q, x_a, x_b, s0: float, after: float, needed: bool, ends):
    """``(s, q0)`` starts of the crease-point search, lazily: the nearest demo at the
    guessed switch first; when the path needs this switch to end in the right chart,
    demos along the rest of the segment; last, with ``ends``, the straight joint line
    between the end poses there. Far beyond the region the nearest demos can lie
    nearer another root of the crease conditions (an extrapolated query whose every
    demo seed converged at s = 1.75, its crease at s = 0.35); the end poses are exact
    optimal poses of the query itself."""
    yield s0, support_q[nearest(x_a + s0 * (x_b - x_a))]
    if not needed:
        return
    spread = [after + f * (1.0 - after) for f in (0.1, 0.3, 0.5, 0.7, 0.9)]
    for s in spread:
        yield s, support_q[nearest(x_a + s * (x_b - x_a))]
    if ends is not None:
        for s in spread:
            yield s, (1.0 - s) * ends[0] + s * ends[1]


def missed_switch(
    skill, pose: np.ndarray, chart: ActiveSet, names: Sequence[str], active_tol: float
) -> tuple[str, list[str], float] | None:
    """``(constraint, common set, s guess)`` of a switch that ``pose`` (``(D,)``), reached in
    ``chart``, shows was missed: a violated inequality of ``names`` (margin below
    ``-active_tol``), or an active one whose multiplier has turned negative; None if the
    pose is a KKT point of ``chart``."""
    margins = dict(zip(names, margin_values(skill, pose, list(names))))
    violated = [n for n, v in margins.items() if v < -active_tol and n not in chart]
    if violated:
        return violated[0], list(chart), 0.5
    if chart:
        nu, _ = kkt_multipliers(skill, pose, list(chart))
        mu = nu[-len(chart) :]
        if mu.min() < 0.0:
            k = int(np.argmin(mu))
            return chart[k], [c for i, c in enumerate(chart) if i != k], 0.5
    return None
