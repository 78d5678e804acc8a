"""One benchmark line (:class:`BenchRow`), its bar checks and the table ``drake-manifold bench``
prints.

A row puts a planner beside its two references, timed in the same process on the same
queries: the regression (the strongest simple baseline, scipy's RBF regression of ``q*(x)``
asked for the same task points) and the warm-started optimiser (the same path's via points
solved, warm-started along it). Times are of the call a user makes (its input checks
included); the ratios are medians over the queries of the per-query ratios, so they are
comparable across machines where the absolute times are not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from drake_manifold.io.provenance import format_machine_load


@dataclass
class BenchRow:
    """One benchmark line.

    ``planner_median_s``, ``optimiser_median_s``, ``regression_median_s``: median times (s)
    of the planner, the warm optimiser and the regression on the same queries (``None`` or
    NaN where a row has no such reference); ``ratio``: median optimiser time over planner
    time (the speed-up, higher is better); ``regression_ratio``: median planner time over
    the regression's (lower is better); ``rmse`` in ``rmse_unit`` against the optimiser;
    ``checks``: the bars (see :func:`check`); ``notes``: extra figures printed under it.
    """

    name: str
    planner_median_s: float
    optimiser_median_s: float
    ratio: float
    rmse: float
    rmse_unit: str
    checks: dict[str, dict] = field(default_factory=dict)
    #: Extra measurements printed under the row (e.g. walks per hour).
    notes: str = ""
    regression_median_s: float | None = None
    regression_ratio: float | None = None

    @property
    def passed(self) -> bool:
        return all(c["passed"] for c in self.checks.values())


def check(value: float, bound: float, at_least: bool) -> dict:
    """A bar: ``value >= bound`` (``at_least``) or ``value <= bound``; NaN never passes."""
    passed = bool(value >= bound if at_least else value <= bound)
    return {"value": value, "bound": bound, "kind": ">=" if at_least else "<=", "passed": passed}


def median_ratio(numerators, denominators) -> float:
    """The median over queries of ``numerator / denominator`` (NaN for no query)."""
    a, b = np.asarray(numerators, dtype=float), np.asarray(denominators, dtype=float)
    return float(np.median(a / b)) if len(a) else float("nan")


def _ms(value) -> str:
    if value is None or not math.isfinite(value):
        return f"{'-':>10s}"
    return f"{value * 1e3:8.2f}ms"


def _x(value, width: int = 7) -> str:
    if value is None or not math.isfinite(value):
        return f"{'-':>{width + 1}s}"
    return f"{value:{width}.{2 if value < 10 else 1}f}x"


def format_table(result: dict) -> str:
    """The benchmark rows as a fixed-width text table: planner, regression and optimiser
    medians, the planner's time over the regression's (``/regr``), the optimiser's over the
    planner's (``speed-up``), the RMSE and the bars; then the machine's load."""
    header = (
        f"{'benchmark':36s} {'planner':>10s} {'regression':>10s} {'optimiser':>10s} "
        f"{'/regr':>8s} {'speed-up':>8s} {'RMSE':>12s}  bars"
    )
    lines = [header, "-" * len(header)]
    for row in result["rows"]:
        failed = [k for k, c in row["checks"].items() if not c["passed"]]
        verdict = "-" if not row["checks"] else ("ok" if not failed else "FAIL " + ",".join(failed))
        rmse = row["rmse"]
        rmse_text = "-" if rmse is None or not math.isfinite(rmse) else f"{rmse:9.2e}"
        lines.append(
            f"{row['name']:36s} {_ms(row['planner_median_s'])} "
            f"{_ms(row.get('regression_median_s'))} {_ms(row['optimiser_median_s'])} "
            f"{_x(row.get('regression_ratio'))} {_x(row['ratio'])} "
            f"{rmse_text:>9s} {row['rmse_unit']:3s} {verdict}"
        )
        if row.get("notes"):
            lines.append(f"    {row['notes']}")
    if "load" in result.get("machine", {}):
        lines.append(format_machine_load(result["machine"]["load"]))
    return "\n".join(lines)
