"""Stored benchmark runs: ``drake-manifold bench --save run.json`` and ``--compare run.json``.

A run (a :func:`~drake_manifold.bench.suite.run_benchmarks` and/or
:func:`~drake_manifold.bench.baselines.run_baseline_benchmarks` result) is saved as strict
JSON (NaN and infinities written as ``null``) with the software versions and its settings.
:func:`comparable_metrics` flattens a run into named metrics, each with the direction that
counts as better; :func:`compare_runs` lists every metric that regressed beyond its
tolerance against a stored run:

- an **RMSE** (lower is better) regresses when ``new > old · (1 + rmse_tolerance)``;
- a **ratio** regresses when a speed-up (optimiser time over planner time, higher is
  better) falls below ``old · (1 − ratio_tolerance)``, or when the planner's time over the
  regression's (lower is better) rises above ``old · (1 + ratio_tolerance)``.

Only ratios measured in one run are compared, never absolute times: machines differ.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from drake_manifold.baselines.comparison import PLANNER
from drake_manifold.errors import DataFileError, InputError
from drake_manifold.io.files import read_json_object, write_json

RUN_KIND = "benchmark_run"
RUN_VERSION = 1
#: Default tolerances (relative): timings are noisy on shared machines, RMSEs are not.
DEFAULT_RATIO_TOLERANCE = 0.5
DEFAULT_RMSE_TOLERANCE = 0.25
#: RMSEs below this (the unit of the metric) are at the solvers' tolerances: never a regression.
RMSE_FLOOR = 1e-9


@dataclass(frozen=True)
class Metric:
    """A named figure of a run; ``higher_is_better`` for speed-ups, else lower."""

    name: str
    value: float
    kind: str  # "rmse" or "ratio"
    higher_is_better: bool = False


@dataclass(frozen=True)
class Regression:
    """A metric that got worse than its stored value by more than the tolerance."""

    name: str
    old: float
    new: float
    limit: float

    def __str__(self) -> str:
        return f"{self.name}: {self.new:.4g} (stored {self.old:.4g}, limit {self.limit:.4g})"


def strict(value):
    """``value`` with every NaN/infinite float replaced by ``None`` (strict JSON)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): strict(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [strict(v) for v in value]
    if hasattr(value, "item") and getattr(value, "ndim", 1) == 0:
        return strict(value.item())
    return value


def save_run(path, result: dict, settings: dict | None = None) -> Path:
    """Write ``result`` as a stored run (strict JSON, versions from the report header)."""
    payload = strict({"kind": RUN_KIND, "run_version": RUN_VERSION, **result})
    payload["settings"] = strict(settings or {})
    json.dumps(payload, allow_nan=False)  # strict JSON or a clear error here, not later
    return write_json(path, payload)


def load_run(path) -> dict:
    """Read a run written by :func:`save_run`; a clean :class:`DataFileError` otherwise."""
    path = Path(path)
    run = read_json_object(path, "stored benchmark run", RUN_KIND)
    if run.get("run_version") != RUN_VERSION:
        raise DataFileError(
            f"{path}: stored run version {run.get('run_version')!r}, this version reads "
            f"{RUN_VERSION}"
        )
    return run


def comparable_metrics(run: dict) -> dict[str, Metric]:
    """The run's RMSEs and ratios by name (``None`` values left out)."""
    out: list[Metric] = []
    for row in run.get("rows", []):
        out.append(Metric(f"{row['name']} / rmse", row["rmse"], "rmse"))
        out.append(Metric(f"{row['name']} / speed-up", row["ratio"], "ratio", True))
    for title, table in run.get("baselines", {}).items():
        for method, entry in table["methods"].items():
            for key, value in entry.items():
                if key.endswith("_rmse_mean"):
                    out.append(Metric(f"{title} / {method} / {key}", value, "rmse"))
            if method == PLANNER:
                out.append(
                    Metric(
                        f"{title} / {method} / time_ratio_to_regression",
                        entry["time_ratio_to_regression"],
                        "ratio",
                    )
                )
    return {m.name: m for m in out if m.value is not None}


def compare_runs(
    stored: dict,
    current: dict,
    ratio_tolerance: float = DEFAULT_RATIO_TOLERANCE,
    rmse_tolerance: float = DEFAULT_RMSE_TOLERANCE,
) -> list[Regression]:
    """Every metric of ``stored`` that ``current`` has and that regressed beyond its
    tolerance. Raises :class:`InputError` when the runs are not comparable (other quick
    flag or seeds) or share no metric."""
    for name, value in (("ratio_tolerance", ratio_tolerance), ("rmse_tolerance", rmse_tolerance)):
        if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
            raise InputError(f"{name} must be a finite number >= 0, got {value!r}")
    for key in ("quick", "seed", "seeds"):
        if stored.get(key) != current.get(key):
            raise InputError(
                f"the runs differ in {key!r} ({stored.get(key)!r} stored, {current.get(key)!r} "
                "now): rerun with the stored run's settings"
            )
    old, new = comparable_metrics(stored), comparable_metrics(current)
    shared = sorted(set(old) & set(new))
    if not shared:
        raise InputError("the runs share no metric: compare runs of the same benchmarks")
    out = []
    for name in shared:
        before, after = old[name], new[name]
        if before.kind == "rmse":
            limit = max(before.value * (1.0 + rmse_tolerance), RMSE_FLOOR)
            worse = after.value > limit
        elif before.higher_is_better:
            limit = before.value * (1.0 - ratio_tolerance)
            worse = after.value < limit
        else:
            limit = before.value * (1.0 + ratio_tolerance)
            worse = after.value > limit
        if worse:
            out.append(Regression(name, before.value, after.value, limit))
    return out
