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
  regression's (lower is better; a suite row's ``regression_ratio``, a baselines table's
  ``time_ratio_to_regression``) rises above ``old · (1 + ratio_tolerance)``.

Each regression is named by its row (or table and method) and metric.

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
    """Read a run written by :func:`save_run` and check every figure :func:`compare_runs`
    reads (:func:`check_run`); a clean :class:`DataFileError` otherwise."""
    path = Path(path)
    run = read_json_object(path, "stored benchmark run", RUN_KIND)
    if run.get("run_version") != RUN_VERSION:
        raise DataFileError(
            f"{path}: stored run version {run.get('run_version')!r}, this version reads "
            f"{RUN_VERSION}"
        )
    return check_run(run, path)


#: The keys of a suite row that :func:`comparable_metrics` reads (``None`` allowed for the
#: figures: a NaN stored as strict JSON), and the optional ones it reads when present.
ROW_KEYS = ("rmse", "ratio")
OPTIONAL_ROW_KEYS = ("regression_ratio",)


def _is_figure(value) -> bool:
    # A bare NaN or Infinity (not strict JSON) would make every comparison false: no check.
    number = isinstance(value, int | float) and not isinstance(value, bool)
    return value is None or (number and math.isfinite(value))


def check_run(run: dict, path="the stored run") -> dict:
    """``run`` if every figure :func:`comparable_metrics` reads is there and a number (or
    ``None``): each suite row's ``name``, ``rmse`` and ``ratio`` (``regression_ratio`` when
    present), each baselines table's ``methods`` with their ``*_rmse_mean`` figures and the
    planner's ``time_ratio_to_regression``. Raises :class:`DataFileError` naming the row
    (or table) and the key, so a bad stored run is refused before the benchmark runs."""
    rows = run.get("rows", [])
    if not isinstance(rows, list):
        raise DataFileError(f"{path}: 'rows' must be a list of benchmark rows")
    for index, row in enumerate(rows):
        if not isinstance(row, dict) or not isinstance(row.get("name"), str):
            raise DataFileError(f"{path}: row {index + 1} has no 'name' (a benchmark's name)")
        for key in ROW_KEYS + OPTIONAL_ROW_KEYS:
            if key not in row and key in ROW_KEYS:
                raise DataFileError(f"{path}: row {row['name']!r} has no {key!r}")
            if not _is_figure(row.get(key)):
                raise DataFileError(
                    f"{path}: row {row['name']!r} has {key!r} = {row[key]!r}, not a number"
                )
    tables = run.get("baselines", {})
    if not isinstance(tables, dict):
        raise DataFileError(f"{path}: 'baselines' must map table names to tables")
    for title, table in tables.items():
        methods = table.get("methods") if isinstance(table, dict) else None
        if not isinstance(methods, dict):
            raise DataFileError(f"{path}: baselines table {title!r} has no 'methods'")
        for method, entry in methods.items():
            if not isinstance(entry, dict):
                raise DataFileError(f"{path}: {title!r} / {method!r} is not a table row")
            keys = [k for k in entry if k.endswith("_rmse_mean")]
            if method == PLANNER:
                keys.append("time_ratio_to_regression")
            for key in keys:
                if key not in entry:
                    raise DataFileError(f"{path}: {title!r} / {method!r} has no {key!r}")
                if not _is_figure(entry[key]):
                    raise DataFileError(
                        f"{path}: {title!r} / {method!r} has {key!r} = {entry[key]!r}, not a number"
                    )
    return run


def check_tolerance(value, name: str = "ratio_tolerance") -> float:
    """``value`` as a float if it is a finite number >= 0; :class:`InputError` naming
    ``name`` otherwise (NaN, infinities, negatives)."""
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    if not (ok and math.isfinite(value) and value >= 0):
        raise InputError(f"{name} must be a finite number >= 0, got {value!r}")
    return float(value)


#: What two runs must share to be compared: the ``--quick`` flag and the seeds.
IDENTITY_KEYS = ("quick", "seed", "seeds")


def planned_run(quick: bool, seed: int | None = None, seeds=None, baselines: bool = False) -> dict:
    """The settings a run will have, in the form :func:`check_comparable` reads (a run
    without its figures): so a stored run is checked against them before the work."""
    if baselines:
        return {"quick": quick, "seeds": list(seeds), "baselines": {}}
    return {"quick": quick, "seed": seed, "rows": []}


def check_comparable(stored: dict, current: dict) -> None:
    """Raise :class:`InputError` unless ``stored`` and ``current`` (a run, or a
    :func:`planned_run`) are of the same kind (suite rows or baselines tables) and have
    the same ``quick`` flag and seeds."""
    kind = "baselines" if "baselines" in current else "rows" if "rows" in current else None
    if kind is not None and kind not in stored:
        what = {"baselines": "a --baselines run", "rows": "a run without --baselines"}
        raise InputError(
            f"the stored run is not {what[kind]}: rerun with the stored run's settings "
            f"({'with' if kind == 'rows' else 'without'} --baselines)"
        )
    for key in IDENTITY_KEYS:
        if stored.get(key) != current.get(key):
            raise InputError(
                f"the runs differ in {key!r} ({stored.get(key)!r} stored, {current.get(key)!r} "
                "now): rerun with the stored run's settings"
            )


def comparable_metrics(run: dict) -> dict[str, Metric]:
    """The run's RMSEs and ratios by name (``None`` values left out): per suite row its
    ``rmse``, its speed-up and (when measured) its time over the regression's."""
    out: list[Metric] = []
    for row in run.get("rows", []):
        out.append(Metric(f"{row['name']} / rmse", row["rmse"], "rmse"))
        out.append(Metric(f"{row['name']} / speed-up", row["ratio"], "ratio", True))
        if row.get("regression_ratio") is not None:
            out.append(
                Metric(f"{row['name']} / time over regression", row["regression_ratio"], "ratio")
            )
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
    check_tolerance(ratio_tolerance, "ratio_tolerance")
    check_tolerance(rmse_tolerance, "rmse_tolerance")
    check_comparable(stored, current)
    check_run(current, "the current run")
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
        # A figure that was measured before and is NaN now is lost, never "not worse".
        worse = worse or not math.isfinite(after.value)
        if worse:
            out.append(Regression(name, before.value, after.value, limit))
    return out
