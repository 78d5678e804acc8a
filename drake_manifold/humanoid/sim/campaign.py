"""Walk campaigns: one random KHR-1HV walk per seed, in parallel, with statistics and a figure.

:func:`run_campaign` runs :func:`~drake_manifold.humanoid.sim.walk.run_walk` once per seed on
joblib processes or a Dask cluster (:func:`drake_manifold.utils.parallel.run_jobs`) and writes,
under ``out``:

- ``campaign.json``: the manifest (kind, format version, the campaign's settings); a later
  run with the same ``out`` must have the same settings (:class:`~drake_manifold.errors.InputError`
  otherwise), so one folder never mixes walks of different settings;
- ``walks/seed_NNNNNN.json``: each walk's summary as soon as it finishes (atomically, strict
  JSON), the same summary ``drake-manifold walk --seed N --steps S --json`` writes; a re-run
  skips the seeds that have one;
- ``recordings/seed_NNNNNN.html``: Meshcat recordings of the walks asked for
  (:class:`RecordPolicy`);
- ``report.json`` (:func:`campaign_report`) and ``campaign.png`` (:func:`draw_campaign`).

A walk's result depends only on its seed and settings (the planner and simulation are
deterministic and each walk builds its own diagram), so the summaries, apart from the
wall-clock fields (:func:`~drake_manifold.humanoid.sim.walk.is_timing_key`), are the same
whatever the worker count. All files are written by the calling process, so Dask workers on
other machines need no shared folder. Rationale: docs/DESIGN.md §11.3.
"""

from __future__ import annotations

import os
import re
import tempfile
import time
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from drake_manifold.errors import DataFileError, InputError
from drake_manifold.humanoid.sim.settings import SimulationSettings
from drake_manifold.io.files import (
    dumps_strict,
    read_json_object,
    report_header,
    strict_json,
    write_atomic_bytes,
)
from drake_manifold.utils.parallel import cached, run_jobs
from drake_manifold.utils.progress import progress as progress_bar

__all__ = [
    "CAMPAIGN_FORMAT_VERSION",
    "CampaignSettings",
    "RecordPolicy",
    "campaign_report",
    "campaign_values",
    "campaign_walk",
    "compare_simulations",
    "draw_campaign",
    "load_walks",
    "parse_seeds",
    "run_campaign",
    "wilson_interval",
]

CAMPAIGN_KIND = "walk_campaign"
WALK_KIND = "campaign_walk"
REPORT_KIND = "walk_campaign_report"
#: Version of the manifest, per-walk and report files (readers refuse newer ones).
CAMPAIGN_FORMAT_VERSION = 1
MANIFEST = "campaign.json"
WALKS_DIR = "walks"
RECORDINGS_DIR = "recordings"
REPORT = "report.json"
FIGURE = "campaign.png"
#: Quantiles of the report's distributions.
QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)


# --------------------------------------------------------------------------------------
# Settings and inputs
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CampaignSettings:
    """What every walk of a campaign shares (the seed is the only thing that varies).

    Attributes:
        steps: random steps per walk (>= 1).
        sim: the :class:`~drake_manifold.humanoid.sim.settings.SimulationSettings`.

    The walks use the shipped step planner (``StepPlanner.default()``) and
    :func:`~drake_manifold.humanoid.sim.walk.run_walk`'s defaults otherwise.
    """

    steps: int = 20
    sim: SimulationSettings = field(default_factory=SimulationSettings.default)

    def __post_init__(self):
        if not isinstance(self.steps, (int, np.integer)) or int(self.steps) < 1:
            raise InputError(f"steps must be an integer >= 1, got {self.steps!r}")
        object.__setattr__(self, "steps", int(self.steps))
        object.__setattr__(self, "sim", SimulationSettings.named(self.sim))

    def to_json(self) -> dict[str, Any]:
        """JSON-ready settings (the manifest's ``settings``)."""
        return {
            "steps": self.steps,
            "simulation": self.sim.to_json(),
            "planner": "StepPlanner.default() (shipped models, chart mode)",
            "walk": "run_walk defaults (random forward footholds, first stance left)",
        }


def parse_seeds(text: str | Iterable[int]) -> list[int]:
    """Seeds from ``"A-B"`` (inclusive), ``"3,5,9"`` or a mix (``"0-9,20-29"``), or from
    an iterable of ints. Returns sorted unique non-negative ints; raises InputError on bad
    input."""
    if not isinstance(text, str):
        seeds = [int(s) for s in text]
    else:
        seeds = []
        for part in text.replace(" ", "").split(","):
            match = re.fullmatch(r"(\d+)(?:-(\d+))?", part)
            if not match:
                raise InputError(f"bad seed list {text!r}: use A-B, A,B,C or a mix (0-9,20)")
            first, last = int(match[1]), int(match[2] if match[2] is not None else match[1])
            if last < first:
                raise InputError(f"bad seed range {part!r}: {last} < {first}")
            seeds.extend(range(first, last + 1))
    if not seeds or min(seeds) < 0:
        raise InputError(f"seeds must be a non-empty list of integers >= 0, got {text!r}")
    return sorted(set(seeds))


@dataclass(frozen=True)
class RecordPolicy:
    """Which walks get a Meshcat HTML recording.

    Attributes:
        mode: ``"none"``, ``"all"``, ``"fell"`` (the walks that fell or stopped on a refused
            step) or ``"seeds"``.
        seeds: the seeds to record with ``mode="seeds"``.

    A ``"fell"`` walk is simulated again with the recording on (walks are deterministic,
    so it is the same walk); the others are recorded on their first run.
    """

    mode: str = "none"
    seeds: frozenset[int] = frozenset()

    def __post_init__(self):
        if self.mode not in ("none", "all", "fell", "seeds"):
            raise InputError(f"record mode must be none, all, fell or seeds, got {self.mode!r}")

    @classmethod
    def parse(cls, text: str | None) -> RecordPolicy:
        """``None``/``"none"``, ``"all"``, ``"fell"`` or a seed list (``"3,7-9"``)."""
        if text is None or text in ("none", "all", "fell"):
            return cls(text or "none")
        return cls("seeds", frozenset(parse_seeds(text)))

    def up_front(self, seed: int) -> bool:
        """Record this walk on its first run."""
        return self.mode == "all" or (self.mode == "seeds" and seed in self.seeds)

    def wants(self, seed: int, summary: dict) -> bool:
        """Whether this walk (with its summary) should have a recording."""
        return self.up_front(seed) or (self.mode == "fell" and _failed(summary))


def _failed(summary: dict) -> bool:
    return bool(summary.get("fell")) or summary.get("error") is not None


# --------------------------------------------------------------------------------------
# One walk (in a worker)
# --------------------------------------------------------------------------------------


def _default_planner():
    from drake_manifold.humanoid.planning.step_planner import StepPlanner

    return StepPlanner.default()


def campaign_walk(
    seed: int, settings: CampaignSettings, policy: RecordPolicy
) -> tuple[dict, str | None]:
    """Run one campaign walk in this process: ``(summary, html or None)``.

    The summary is :func:`~drake_manifold.humanoid.sim.walk.run_walk`'s for ``seed`` and
    ``settings`` (its ``files`` empty: the caller writes the files); ``html`` is the
    recording's page when ``policy`` asks for one. The planner is built once per worker
    thread."""
    from drake_manifold.humanoid.sim.scenario import WalkScenario
    from drake_manifold.humanoid.sim.walk import run_walk

    planner = cached(_default_planner)

    def walk(html: Path | None) -> dict:
        scenario = WalkScenario(steps=settings.steps, seed=seed, sim=settings.sim, html=html)
        summary = run_walk(scenario, planner=planner, progress=False)
        summary["files"] = {}
        return summary

    if not policy.up_front(seed):
        summary = walk(None)
        if not policy.wants(seed, summary):
            return summary, None
    with tempfile.TemporaryDirectory(prefix="drake_manifold_walk_") as tmp:
        html = Path(tmp) / "walk.html"
        summary = walk(html)
        return summary, html.read_text()


# --------------------------------------------------------------------------------------
# Files
# --------------------------------------------------------------------------------------


def _strict_json_bytes(payload: dict) -> bytes:
    text = dumps_strict({**report_header(), **payload}, indent=2)
    return (text + "\n").encode()


def _walk_path(out: Path, seed: int) -> Path:
    return out / WALKS_DIR / f"seed_{seed:06d}.json"


def _recording_path(out: Path, seed: int) -> Path:
    return out / RECORDINGS_DIR / f"seed_{seed:06d}.html"


def _read_json(path: Path, kind: str) -> dict:
    data = read_json_object(path, f"{kind!r} file", kind)
    version = data.get("format_version")
    if not isinstance(version, int) or not 1 <= version <= CAMPAIGN_FORMAT_VERSION:
        raise DataFileError(
            f"{path}: format version {version!r} is not supported (this library reads 1 to "
            f"{CAMPAIGN_FORMAT_VERSION})"
        )
    return data


def _open_manifest(out: Path, settings: CampaignSettings) -> None:
    """Write the manifest of a new campaign folder, or check an existing one's settings."""
    path = out / MANIFEST
    wanted = strict_json(settings.to_json())
    if path.exists():
        manifest = _read_json(path, CAMPAIGN_KIND)
        if manifest.get("settings") != wanted:
            theirs = _flatten(manifest.get("settings") or {})
            mine = _flatten(wanted)
            diff = {k: (theirs.get(k), mine.get(k)) for k in sorted(set(theirs) | set(mine))
                    if theirs.get(k) != mine.get(k)}  # fmt: skip
            raise InputError(
                f"{out} holds a campaign with other settings (theirs, these: {diff}); use "
                "another --out, or the same settings to continue it"
            )
        return
    payload = {"kind": CAMPAIGN_KIND, "format_version": CAMPAIGN_FORMAT_VERSION,
               "settings": wanted}  # fmt: skip
    write_atomic_bytes(path, _strict_json_bytes(payload))


def _flatten(settings: dict, prefix: str = "") -> dict[str, Any]:
    flat = {}
    for key, value in settings.items():
        if isinstance(value, dict):
            flat.update(_flatten(value, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = value
    return flat


def _write_walk(out: Path, seed: int, settings: CampaignSettings, summary: dict, html) -> dict:
    """Write one walk's files (recording first, so a summary never names a missing file)."""
    summary = dict(summary, files={})
    if html is not None:
        summary["files"]["html"] = str(
            write_atomic_bytes(_recording_path(out, seed), html.encode())
        )
    path = _walk_path(out, seed)
    summary["files"]["json"] = str(path)
    payload = {"kind": WALK_KIND, "format_version": CAMPAIGN_FORMAT_VERSION, "seed": seed,
               "campaign_settings": settings.to_json(), "summary": summary}  # fmt: skip
    write_atomic_bytes(path, _strict_json_bytes(payload))
    return summary


def load_walks(out: str | os.PathLike, seeds: Iterable[int] | None = None) -> dict[int, dict]:
    """The walk summaries already written under ``out`` (``{seed: summary}``), for
    ``seeds`` (default all). A file that cannot be read, or whose settings differ from the
    manifest's, is left out with a warning (it will be run again)."""
    out = Path(out)
    manifest = _read_json(out / MANIFEST, CAMPAIGN_KIND)
    paths = (
        [_walk_path(out, s) for s in seeds]
        if seeds is not None
        else sorted((out / WALKS_DIR).glob("seed_*.json"))
    )
    done = {}
    for path in paths:
        if not path.exists():
            continue
        try:
            data = _read_json(path, WALK_KIND)
        except DataFileError as exc:
            warnings.warn(f"{exc}; the walk will be run again", stacklevel=2)
            continue
        if strict_json(data.get("campaign_settings")) != manifest["settings"]:
            warnings.warn(f"{path}: other settings than the campaign's; run again", stacklevel=2)
            continue
        done[int(data["seed"])] = data["summary"]
    return done


def _remove_stale_temporaries(out: Path) -> None:
    # Left by a process killed in the middle of an atomic write (never a complete file).
    for folder in (out / WALKS_DIR, out / RECORDINGS_DIR):
        for tmp in folder.glob(".seed_*.tmp"):
            tmp.unlink(missing_ok=True)


# --------------------------------------------------------------------------------------
# The campaign
# --------------------------------------------------------------------------------------


def run_campaign(
    seeds: str | Iterable[int],
    out: str | os.PathLike,
    settings: CampaignSettings | None = None,
    workers: int = 1,
    dask_scheduler=None,
    record: RecordPolicy | str | None = None,
    show_progress: bool = True,
    figure: bool = True,
) -> dict[str, Any]:
    """Run one walk per seed (skipping those already in ``out``), then write the report and
    figure.

    Args:
        seeds: the seeds (see :func:`parse_seeds`).
        out: the campaign folder (created; see the module docstring for its files).
        settings: the :class:`CampaignSettings` (default: 20 steps, default simulation).
        workers: joblib worker processes (ignored with ``dask_scheduler``).
        dask_scheduler: a Dask scheduler address (``tcp://host:8786``) or a
            ``distributed.Client``: run the walks there.
        record: a :class:`RecordPolicy` or its text (``"fell"``, ``"all"``, ``"3,7"``).
        show_progress: a progress bar over the walks.
        figure: draw ``campaign.png``.

    Returns:
        The report (:func:`campaign_report`), with ``files``.
    """
    seeds = parse_seeds(seeds)
    settings = settings or CampaignSettings()
    policy = record if isinstance(record, RecordPolicy) else RecordPolicy.parse(record)
    if dask_scheduler is None and (not isinstance(workers, int) or workers < 1):
        raise InputError(f"workers must be an integer >= 1, got {workers!r}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _open_manifest(out, settings)
    _remove_stale_temporaries(out)

    done = load_walks(out, seeds)
    todo = [
        s for s in seeds
        if s not in done or (policy.wants(s, done[s]) and not done[s].get("files", {}).get("html"))
    ]  # fmt: skip
    skipped = len(seeds) - len(todo)
    start = time.perf_counter()
    jobs = [(s, settings, policy) for s in todo]
    for index, (summary, html) in run_jobs(
        campaign_walk, jobs, workers, dask_scheduler, "walks", show_progress
    ):
        seed = todo[index]
        done[seed] = _write_walk(out, seed, settings, summary, html)
    wall = time.perf_counter() - start

    report = campaign_report([done[s] for s in seeds], settings)
    report["run"] = {
        "walks_run": len(todo),
        "walks_skipped": skipped,
        "workers": None if dask_scheduler is not None else int(workers),
        "dask_scheduler": None if dask_scheduler is None else str(dask_scheduler),
        "wall_time_s": wall,
        "walks_per_minute": 60.0 * len(todo) / wall if todo and wall > 0 else None,
    }
    report["files"] = {"manifest": str(out / MANIFEST), "walks": str(out / WALKS_DIR),
                       "report": str(out / REPORT)}  # fmt: skip
    if figure:
        report["files"]["figure"] = str(out / FIGURE)
        draw_campaign([done[s] for s in seeds], report, out / FIGURE)
    write_atomic_bytes(out / REPORT, _strict_json_bytes(report))
    return report


# --------------------------------------------------------------------------------------
# Statistics
# --------------------------------------------------------------------------------------


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """The Wilson score interval ``(low, high)`` of a binomial proportion (scipy's
    ``binomtest(...).proportion_ci(method="wilson")``)."""
    from scipy.stats import binomtest

    if n < 1 or not 0 <= successes <= n:
        raise InputError(f"need 0 <= successes <= n and n >= 1, got {successes}/{n}")
    ci = binomtest(int(successes), int(n)).proportion_ci(confidence, method="wilson")
    return float(ci.low), float(ci.high)


def _distribution(values: Sequence[float]) -> dict[str, Any]:
    """``n``, ``mean``, ``min``, ``max`` and the :data:`QUANTILES` of ``values`` (None
    when empty)."""
    v = np.asarray([x for x in values if x is not None and np.isfinite(x)], dtype=float)
    if not len(v):
        return {"n": 0, "mean": None, "min": None, "max": None, "quantiles": None}
    return {
        "n": int(len(v)),
        "mean": float(v.mean()),
        "min": float(v.min()),
        "max": float(v.max()),
        "quantiles": {f"q{round(q * 100):02d}": float(np.quantile(v, q)) for q in QUANTILES},
    }


def campaign_values(summaries: Sequence[dict]) -> dict[str, list[float]]:
    """The values behind the report's distributions: ``foothold_error_m`` (every completed
    step of every walk), ``max_torso_tilt_deg`` and ``real_time_factor`` (per walk),
    ``planning_time_s`` (every planned step)."""
    return {
        "foothold_error_m": [e for s in summaries for e in s["foothold_errors_m"]],
        "max_torso_tilt_deg": [s["max_torso_tilt_deg"] for s in summaries],
        "planning_time_s": [p for s in summaries for p in s["planning_time_s"]],
        "real_time_factor": [s["real_time_factor"] for s in summaries],
    }


def campaign_report(summaries: Sequence[dict], settings: CampaignSettings) -> dict[str, Any]:
    """The statistics of a campaign's walk summaries (one per seed).

    Returns a JSON-ready dict: ``settings``, ``seeds``, ``walks``, ``falls`` (walks that
    fell), ``refused`` (walks the planner stopped on a refused step), ``fall_rate`` and its
    95 % Wilson interval ``fall_rate_ci95``; distributions (``n``, ``mean``, ``min``,
    ``max``, ``quantiles`` q05..q95) of ``foothold_error_m`` (every completed step of every
    walk, m), ``max_torso_tilt_deg`` (per walk), ``planning_time_s`` (every planned step,
    wall clock) and ``real_time_factor`` (per walk, wall clock); ``per_walk`` (seed,
    fell, steps completed, largest foothold error, tilt, error, recording).
    """
    if not summaries:
        raise InputError("a campaign report needs at least one walk")
    n = len(summaries)
    falls = sum(bool(s["fell"]) for s in summaries)
    low, high = wilson_interval(falls, n)
    return {
        "kind": REPORT_KIND,
        "format_version": CAMPAIGN_FORMAT_VERSION,
        "settings": settings.to_json(),
        "seeds": [s["seed"] for s in summaries],
        "walks": n,
        "falls": falls,
        "refused": sum(s.get("error") is not None for s in summaries),
        "fall_rate": falls / n,
        "fall_rate_ci95": [low, high],
        "steps_completed": int(sum(s["steps_completed"] for s in summaries)),
        "steps_requested": int(sum(s["steps_requested"] for s in summaries)),
        **{key: _distribution(v) for key, v in campaign_values(summaries).items()},
        "per_walk": [
            {
                "seed": s["seed"],
                "fell": bool(s["fell"]),
                "steps_completed": s["steps_completed"],
                "foothold_error_max_m": s["foothold_error_max_m"],
                "max_torso_tilt_deg": s["max_torso_tilt_deg"],
                "error": s.get("error"),
                "recording": s.get("files", {}).get("html"),
            }
            for s in summaries
        ],
    }


# --------------------------------------------------------------------------------------
# Figure
# --------------------------------------------------------------------------------------


def draw_campaign(summaries: Sequence[dict], report: dict, path: str | os.PathLike) -> Path:
    """The campaign figure: fall rate with its Wilson interval, and the distributions of
    foothold error (mm), largest torso tilt per walk (deg) and planning time per step (ms),
    each a histogram with its median and 5-95 % band. ``summaries`` are the walks'
    summaries, ``report`` their :func:`campaign_report`. Written atomically to ``path``."""
    from drake_manifold.visualization import figures as viz

    fig, axes = viz.figure(1, 4, size=(3.6, 3.2))
    _draw_fall_rate(axes[0], report)
    values = campaign_values(summaries)
    panels = [
        (axes[1], "foothold_error_m", 1e3, "foothold error (mm)", "landed sole vs target"),
        (axes[2], "max_torso_tilt_deg", 1.0, "largest torso tilt (deg)", "per walk"),
        (axes[3], "planning_time_s", 1e3, "planning time per step (ms)", "wall clock"),
    ]
    for ax, key, scale, label, title in panels:
        _draw_distribution(ax, values[key], report[key], scale, label, title)
    sim = report["settings"]["simulation"]
    fig.suptitle(
        f"{report['walks']} random walks of {report['settings']['steps']} step(s) "
        f"(seeds {min(report['seeds'])}-{max(report['seeds'])}; simulation "
        f"{sim['name']}: {sim['time_step_s'] * 1e3:g} ms {sim['contact_approximation'].upper()})",
        fontsize=10,
    )
    fig.tight_layout()
    return viz.save_figure(fig, path)


def _draw_fall_rate(ax, report: dict) -> None:
    rate, (low, high) = report["fall_rate"], report["fall_rate_ci95"]
    ax.bar([0], [100 * rate], width=0.5, color="tab:red", alpha=0.7)
    ax.errorbar([0], [100 * rate], yerr=[[100 * (rate - low)], [100 * (high - rate)]],
                color="k", capsize=8)  # fmt: skip
    ax.set(xlim=(-1, 1), ylim=(0, max(10.0, 100 * high * 1.3)), xticks=[], ylabel="falls (%)",
           title="fall rate, 95 % Wilson CI")  # fmt: skip
    ax.text(0, 100 * high, f"{report['falls']}/{report['walks']}\n[{100 * low:.1f}, "
            f"{100 * high:.1f}] %", ha="center", va="bottom", fontsize=9)  # fmt: skip


def _draw_distribution(ax, values, dist: dict, scale: float, label: str, title: str) -> None:
    values = np.asarray([v for v in values if v is not None and np.isfinite(v)]) * scale
    if len(values):
        ax.hist(values, bins=30, color="tab:blue", alpha=0.75)
    if dist["quantiles"] is not None:
        q = dist["quantiles"]
        ax.axvspan(q["q05"] * scale, q["q95"] * scale, color="0.85", zorder=0, label="5-95 %")
        ax.axvline(q["q50"] * scale, color="k", lw=1.2, label=f"median {q['q50'] * scale:.3g}")
        ax.legend(fontsize=8, loc="upper right")
    ax.set(xlabel=label, ylabel="count", title=f"{title} (n = {dist['n']})")


# --------------------------------------------------------------------------------------
# Simulation settings side by side
# --------------------------------------------------------------------------------------


def compare_simulations(
    seeds: Sequence[int] = (0, 1),
    steps: int = 6,
    presets: Sequence[str | SimulationSettings] = ("default", "legacy"),
    show_progress: bool = True,
) -> dict[str, Any]:
    """The same walks under each simulation preset, interleaved seed by seed in this
    process (so that the load of a shared machine hits all presets alike).

    Returns a JSON-ready dict: per preset (by name) ``walks_per_minute`` (whole walks:
    diagram, planning, simulation and summary, wall clock), ``real_time_factor_median``
    (simulated / wall time of the simulation loop), ``sim_cpu_time_s`` (total CPU time of
    the simulation loops), ``falls``, ``foothold_error_max_m``, ``max_torso_tilt_deg``;
    ``speedup`` (the simulation CPU time of the reference, the last preset, over this
    preset's) and ``landed_difference_max_m`` (the
    largest horizontal distance between a step's landed sole under a preset and under the
    reference, over every step both completed).
    """
    from drake_manifold.humanoid.sim.scenario import WalkScenario
    from drake_manifold.humanoid.sim.walk import run_walk

    sims = [SimulationSettings.named(p) for p in presets]
    if len({s.name for s in sims}) != len(sims):
        raise InputError("compare_simulations needs presets with distinct names")
    planner = cached(_default_planner)
    runs: dict[str, list[tuple[dict, float]]] = {s.name: [] for s in sims}
    jobs = [(seed, sim) for seed in seeds for sim in sims]
    for seed, sim in progress_bar(jobs, "walks", enabled=show_progress):
        start = time.perf_counter()
        scenario = WalkScenario(steps=steps, seed=seed, sim=sim)
        summary = run_walk(scenario, planner=planner, progress=False)
        runs[sim.name].append((summary, time.perf_counter() - start))
    reference = sims[-1].name
    result: dict[str, Any] = {
        "seeds": [int(s) for s in seeds],
        "steps": int(steps),
        "reference": reference,
        "presets": {},
    }
    ref_cpu = sum(s["cpu_time_s"] for s, _ in runs[reference])
    for sim in sims:
        summaries = [s for s, _ in runs[sim.name]]
        walls = [w for _, w in runs[sim.name]]
        errors = [e for s in summaries for e in s["foothold_errors_m"]]
        cpu = sum(s["cpu_time_s"] for s in summaries)
        result["presets"][sim.name] = {
            "simulation": sim.to_json(),
            "walks_per_minute": 60.0 * len(walls) / sum(walls),
            "real_time_factor_median": float(np.median([s["real_time_factor"] for s in summaries])),
            "sim_cpu_time_s": cpu,
            "sim_wall_time_s": float(sum(s["wall_time_s"] for s in summaries)),
            "speedup": ref_cpu / cpu if cpu > 0 else None,
            "falls": int(sum(s["fell"] for s in summaries)),
            "steps_completed": int(sum(s["steps_completed"] for s in summaries)),
            "foothold_error_max_m": float(max(errors)) if errors else None,
            "max_torso_tilt_deg": float(max(s["max_torso_tilt_deg"] for s in summaries)),
            "landed_difference_max_m": _landed_difference(summaries, runs[reference]),
        }
    return result


def _landed_difference(summaries: Sequence[dict], reference: Sequence[tuple[dict, float]]):
    gaps = []
    for mine, (ref, _) in zip(summaries, reference):
        for a, b in zip(mine["steps"], ref["steps"]):
            if "landed_world_m" in a and "landed_world_m" in b:
                gap = np.subtract(a["landed_world_m"][:2], b["landed_world_m"][:2])
                gaps.append(float(np.linalg.norm(gap)))
    return max(gaps) if gaps else None
