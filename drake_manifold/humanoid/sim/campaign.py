"""Walk campaigns: one random KHR-1HV walk per seed, in parallel, with statistics and a figure.

:func:`run_campaign` runs :func:`~drake_manifold.humanoid.sim.walk.run_walk` once per seed on
joblib processes or a Dask cluster (:func:`drake_manifold.utils.parallel.run_jobs`) and writes,
under ``out``:

- ``campaign.json``: the manifest (kind, format version, the campaign's settings); a later
  run with the same ``out`` must have the same settings (:class:`~drake_manifold.errors.InputError`
  otherwise), so one folder never mixes walks of different settings;
- ``walks/seed_NNNNNN.json``: each walk's summary as soon as it finishes (atomically, strict
  JSON), the same summary ``drake-manifold walk --seed N --steps S --json`` writes, with the
  software versions of the process that ran it (``software``); a re-run skips the seeds that
  have one, refuses walks made with other versions unless asked to keep them
  (:mod:`~drake_manifold.humanoid.sim.campaign_versions`), and runs again a file that lacks
  its seed or summary;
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

import contextlib
import os
import re
import tempfile
import time
import warnings
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from drake_manifold.errors import DataFileError, InputError, WorkersLostError
from drake_manifold.humanoid.planning.footsteps import check_step_count
from drake_manifold.humanoid.sim.campaign_folder import (
    check_campaign_folder,
    check_record_seeds,
    flatten_settings,
    remove_stale_temporaries,
    resume_text,
    walk_seconds,
    write_named,
)
from drake_manifold.humanoid.sim.campaign_versions import (
    check_versions,
    recorded_versions,
    seed_text,  # noqa: F401 - part of this module's namespace (tests read it here)
    software_sets,
    software_versions_here,
)
from drake_manifold.humanoid.sim.settings import SimulationSettings
from drake_manifold.io.files import (
    dumps_strict,
    read_json_object,
    report_header,
    strict_json,
    write_atomic_bytes,
)
from drake_manifold.utils import parallel
from drake_manifold.utils.parallel import cached, dask_client, run_jobs, usable_cores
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
#: Most walks whose paths the campaign figure draws.
PATHS_DRAWN = 12
#: Quantiles of the report's distributions.
QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)
#: Most seeds one campaign (or seed list) takes: about 58 core-days of 6-step walks.
MAX_SEEDS = 1_000_000
#: Memory a walk's summary holds in the calling process (bytes, measured with tracemalloc on
#: a 6-step summary, 21 kB): a base plus a part per step.
WALK_SUMMARY_BYTES = (3_000, 3_000)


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
        # Checked here, before a campaign folder records the settings (a walk would refuse
        # them only once running, the folder then holding settings no run can match).
        object.__setattr__(self, "steps", check_step_count(self.steps, "steps"))
        object.__setattr__(self, "sim", SimulationSettings.named(self.sim))

    def to_json(self) -> dict[str, Any]:
        """JSON-ready settings (the manifest's ``settings``)."""
        return {
            "steps": self.steps,
            "simulation": self.sim.to_json(),
            "planner": "StepPlanner.default() (shipped models, chart mode)",
            "walk": "run_walk defaults (random forward footholds, first stance left)",
        }


def parse_seeds(text: str | Iterable[int], settings: CampaignSettings | None = None) -> list[int]:
    """Seeds from ``"A-B"`` (inclusive), ``"3,5,9"`` or a mix (``"0-9,20-29"``), or from
    an iterable of ints. Returns sorted unique non-negative ints; raises InputError on bad
    input, and on more than :data:`MAX_SEEDS` seeds (counted before any range is expanded),
    with the time they would take as walks of ``settings`` (default: 6-step walks)."""
    if not isinstance(text, str):
        seeds = [int(s) for s in text]
    else:
        ranges = []
        for part in text.replace(" ", "").split(","):
            match = re.fullmatch(r"(\d+)(?:-(\d+))?", part)
            if not match:
                raise InputError(f"bad seed list {text!r}: use A-B, A,B,C or a mix (0-9,20)")
            first, last = int(match[1]), int(match[2] if match[2] is not None else match[1])
            if last < first:
                raise InputError(f"bad seed range {part!r}: {last} < {first}")
            ranges.append((first, last))
        _check_seed_count(sum(last - first + 1 for first, last in ranges), text, settings)
        seeds = [seed for first, last in ranges for seed in range(first, last + 1)]
    if not seeds or min(seeds) < 0:
        raise InputError(f"seeds must be a non-empty list of integers >= 0, got {text!r}")
    _check_seed_count(len(seeds), "the seed list", settings)
    return sorted(set(seeds))


def _check_seed_count(count: int, text: str, settings: CampaignSettings | None) -> None:
    if count > MAX_SEEDS:
        steps, sim = (6, "default") if settings is None else (settings.steps, settings.sim.name)
        seconds, basis = walk_seconds(steps, sim)
        raise InputError(
            f"seeds {text} are {count} walks; a campaign takes at most {MAX_SEEDS} (each walk "
            f"of {steps} step(s) takes about {seconds:.3g} s on one core, from {basis}: "
            f"{count} walks are about {count * seconds / 86400:.3g} core-days); split the "
            "seeds over several campaigns"
        )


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


def _walk_job(seed: int, settings: CampaignSettings, policy: RecordPolicy):
    """One walk in a worker: ``(summary, html or None, the worker's versions)``."""
    summary, html = campaign_walk(seed, settings, policy)
    return summary, html, software_versions_here()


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
            theirs = flatten_settings(manifest.get("settings") or {})
            mine = flatten_settings(wanted)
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


def _write_walk(
    out: Path, seed: int, settings: CampaignSettings, summary: dict, html, software=None
) -> dict:
    """Write one walk's files (recording first, so a summary never names a missing file),
    with the versions of the process that ran it (``software``, default this one's)."""
    summary = dict(summary, files={})
    if html is not None:
        summary["files"]["html"] = str(write_named(_recording_path(out, seed), html.encode()))
    path = _walk_path(out, seed)
    summary["files"]["json"] = str(path)
    payload = {"kind": WALK_KIND, "format_version": CAMPAIGN_FORMAT_VERSION, "seed": seed,
               "campaign_settings": settings.to_json(),
               "software": software or software_versions_here(), "summary": summary}  # fmt: skip
    write_named(path, _strict_json_bytes(payload))
    return summary


#: The summary entries a campaign's report reads (a walk file without them is run again).
SUMMARY_KEYS = ("seed", "fell", "steps_completed", "steps_requested", "foothold_errors_m",
                "foothold_error_max_m", "max_torso_tilt_deg", "planning_time_s",
                "real_time_factor")  # fmt: skip


def load_walks(out: str | os.PathLike, seeds: Iterable[int] | None = None) -> dict[int, dict]:
    """The walk summaries already written under ``out`` (``{seed: summary}``), for
    ``seeds`` (default all). A file that cannot be read, lacks the seed or a summary with
    :data:`SUMMARY_KEYS`, or whose settings differ from the manifest's, is left out with a
    warning (it will be run again)."""
    note = lambda text: warnings.warn(text, stacklevel=3)  # noqa: E731
    return {seed: summary for seed, (summary, _) in _load_records(Path(out), seeds, note).items()}


def _load_records(out: Path, seeds, note) -> dict[int, tuple[dict, dict]]:
    """``{seed: (summary, versions)}`` of the walk files under ``out``; ``note(text)`` is
    told of each file left out (one line, naming it)."""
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
            note(f"{exc}; the walk will be run again")
            continue
        if strict_json(data.get("campaign_settings")) != manifest["settings"]:
            note(f"{path}: other settings than the campaign's; the walk will be run again")
            continue
        seed, summary = data.get("seed"), data.get("summary")
        missing = [k for k in SUMMARY_KEYS if k not in summary] if isinstance(summary, dict) else []
        if not isinstance(seed, int) or path.name != _walk_path(out, seed).name:
            note(f"{path}: no seed, or not this file's; the walk will be run again")
        elif not isinstance(summary, dict) or missing or summary["seed"] != seed:
            what = (
                "no summary"
                if not isinstance(summary, dict)
                else (
                    f"its summary lacks {', '.join(missing)}"
                    if missing
                    else "another seed's summary"
                )
            )
            note(f"{path}: {what}; the walk will be run again")
        else:
            done[seed] = (summary, recorded_versions(data))
    return done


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
    allow_other_versions: bool = False,
    note: Callable[[str], None] | None = None,
    max_restarts: int = 3,
) -> dict[str, Any]:
    """Run one walk per seed (skipping those already in ``out``), then write the report and
    figure.

    Args:
        seeds: the seeds (see :func:`parse_seeds`).
        out: the campaign folder (created; see the module docstring for its files). Nothing
            is written there before the Dask scheduler (if any) has answered.
        settings: the :class:`CampaignSettings` (default: 20 steps, default simulation).
        workers: joblib worker processes (ignored with ``dask_scheduler``); at most one per
            walk to run and per usable CPU core start (the report's ``run`` records how many
            ran, and ``note`` is told why when fewer than asked).
        dask_scheduler: a Dask scheduler address (``tcp://host:8786``) or a
            ``distributed.Client``: run the walks there.
        record: a :class:`RecordPolicy` or its text (``"fell"``, ``"all"``, ``"3,7"``).
        show_progress: a progress bar over the walks.
        figure: draw ``campaign.png``.
        allow_other_versions: continue a campaign whose finished walks were made with other
            software versions (:data:`SOFTWARE_KEYS`) than this process's; refused otherwise.
            The report lists each set of versions with its seeds (``software``).
        note: told one-line notes (fewer workers than asked, walk files run again);
            default :func:`warnings.warn`.
        max_restarts: how many times a joblib pool whose worker process died is restarted
            (:func:`~drake_manifold.utils.parallel.run_jobs`) before the campaign stops.

    Returns:
        The report (:func:`campaign_report`), with ``run`` and ``files``.

    Raises:
        InputError: bad input, other settings or versions in ``out``, more walks than
            memory allows, no Dask scheduler at the address.
        WorkersLostError: the workers or the scheduler were lost; the message says which
            seeds are left (finished walks are kept: run again to resume).
        KeyboardInterrupt: Ctrl-C, its message saying where the finished walks are.
    """
    settings = settings or CampaignSettings()
    seeds = parse_seeds(seeds, settings)
    policy = record if isinstance(record, RecordPolicy) else RecordPolicy.parse(record)
    if policy.mode == "seeds":
        check_record_seeds(policy.seeds, seeds)
    if dask_scheduler is None and (isinstance(workers, bool) or not isinstance(workers, int)
                                   or workers < 1):  # fmt: skip
        raise InputError(f"workers must be an integer >= 1, got {workers!r}")
    _check_memory(len(seeds), settings.steps)
    note = note or (lambda text: warnings.warn(text, stacklevel=3))
    out = Path(out)
    check_campaign_folder(out, MANIFEST, (MANIFEST, WALKS_DIR, RECORDINGS_DIR, REPORT, FIGURE))
    client = contextlib.nullcontext() if dask_scheduler is None else dask_client(dask_scheduler)
    with client as client:
        out.mkdir(parents=True, exist_ok=True)
        _open_manifest(out, settings)
        remove_stale_temporaries(out, (WALKS_DIR, RECORDINGS_DIR))
        records = _load_records(out, seeds, note)
        check_versions(out, records, allow_other_versions)
        done = {seed: summary for seed, (summary, _) in records.items()}
        software = {seed: versions for seed, (_, versions) in records.items()}
        todo = [s for s in seeds if s not in done or _wants_recording(policy, s, done[s])]
        run = _run_info(workers, client, dask_scheduler, len(todo), note)
        run["walks_skipped"] = len(seeds) - len(todo)
        start = time.perf_counter()
        jobs = [(s, settings, policy) for s in todo]
        finished: set[int] = set()
        try:
            for index, (summary, html, versions) in run_jobs(
                _walk_job, jobs, run["workers"] or 1, client, "walks", show_progress, max_restarts
            ):
                seed = todo[index]
                done[seed] = _write_walk(out, seed, settings, summary, html, versions)
                software[seed] = versions
                finished.add(seed)
        except WorkersLostError as exc:
            raise WorkersLostError(f"{exc}. {_resume(out, seeds, todo, finished)}") from exc
        except KeyboardInterrupt:
            raise KeyboardInterrupt(_resume(out, seeds, todo, finished)) from None
        except OSError as exc:
            if exc.filename is None:
                raise
            # A full disk or a folder gone read-only: the walks written before are whole.
            raise OSError(exc.errno, f"cannot write {exc.filename} ({exc.strerror}); "
                          f"{_resume(out, seeds, todo, finished)}") from exc  # fmt: skip
    wall = time.perf_counter() - start
    run.update(wall_time_s=wall, walks_per_minute=60.0 * len(todo) / wall if todo and wall > 0
               else None)  # fmt: skip
    report = campaign_report([done[s] for s in seeds], settings, [software[s] for s in seeds])
    report["run"] = run
    report["files"] = {"manifest": str(out / MANIFEST), "walks": str(out / WALKS_DIR),
                       "report": str(out / REPORT)}  # fmt: skip
    if figure:
        report["files"]["figure"] = str(out / FIGURE)
        draw_campaign([done[s] for s in seeds], report, out / FIGURE)
    write_atomic_bytes(out / REPORT, _strict_json_bytes(report))
    return report


def _wants_recording(policy: RecordPolicy, seed: int, summary: dict) -> bool:
    return policy.wants(seed, summary) and not summary.get("files", {}).get("html")


def _check_memory(n_walks: int, steps: int) -> None:
    """Refuse more walks than half this machine's available memory holds as summaries."""
    base, per_step = WALK_SUMMARY_BYTES
    need = n_walks * (base + per_step * steps)
    available = _available_memory()
    if available is not None and need > available / 2:
        most = int(available / 2 // (base + per_step * steps))
        raise InputError(
            f"{n_walks} walks of {steps} step(s) would hold about {need / 1e9:.3g} GB of "
            f"summaries in memory, and {available / 1e9:.3g} GB is available (a campaign may "
            f"use half): at most {most} such walks here; split the seeds over several --out "
            "folders"
        )


def _available_memory() -> int | None:
    """Bytes of memory available to new work (Linux's MemAvailable; None if unknown)."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, ValueError, OSError):  # pragma: no cover - not POSIX
        return None


def _run_info(workers, client, dask_scheduler, n_todo: int, note) -> dict[str, Any]:
    """The report's ``run`` record of what runs the walks (``workers``: the processes that
    run them, 1 being this one); ``note`` is told when fewer run than were asked for, and
    why."""
    if client is not None:
        workers_now = len(client.scheduler_info().get("workers", {}))
        if workers_now == 0 and n_todo:
            address = getattr(client.scheduler, "address", dask_scheduler)
            note(f"the Dask scheduler at {address} has no workers: waiting up to "
                 f"{parallel.DASK_NO_WORKER_TIMEOUT_S:g} s for one to join (start one with: "
                 f"dask worker {address})")  # fmt: skip
        return {"walks_run": n_todo, "workers": None, "workers_asked": None,
                "dask_scheduler": str(getattr(client.scheduler, "address", dask_scheduler)),
                "dask_workers_at_start": workers_now}  # fmt: skip
    cores = usable_cores()
    ran = min(int(workers), n_todo, cores)  # 0: every walk was done already
    if 0 < ran < workers:
        why = (f"only {n_todo} walk(s) to run" if n_todo <= cores else
               f"this machine has {cores} usable CPU core(s): more processes than cores "
               "slow every walk down and each holds its own planner")  # fmt: skip
        note(f"{workers} workers asked, {ran} ran: {why}")
    return {"walks_run": n_todo, "workers": ran, "workers_asked": int(workers),
            "dask_scheduler": None}  # fmt: skip


def _resume(out: Path, seeds, todo, finished: set[int]) -> str:
    return resume_text(out, WALKS_DIR, seeds, todo, finished)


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
    """The values behind the report's distributions: ``foothold_error_m`` and
    ``heading_error_deg`` (every completed step of every walk; absolute heading errors),
    ``max_torso_tilt_deg``, ``real_time_factor`` and ``walking_speed_m_per_s`` (per walk),
    ``planning_time_s`` (every planned step). Walks summarised before headings and speeds
    were measured add none of those."""
    return {
        "foothold_error_m": [e for s in summaries for e in s["foothold_errors_m"]],
        "heading_error_deg": [e for s in summaries for e in s.get("heading_errors_deg", [])],
        "max_torso_tilt_deg": [s["max_torso_tilt_deg"] for s in summaries],
        "planning_time_s": [p for s in summaries for p in s["planning_time_s"]],
        "real_time_factor": [s["real_time_factor"] for s in summaries],
        "walking_speed_m_per_s": [s.get("walking_speed_m_per_s") for s in summaries],
    }


def campaign_report(
    summaries: Sequence[dict],
    settings: CampaignSettings,
    software: Sequence[dict | None] | None = None,
) -> dict[str, Any]:
    """The statistics of a campaign's walk summaries (one per seed), and with ``software``
    (each walk's versions, :data:`SOFTWARE_KEYS`) the versions each walk was made with.

    Returns a JSON-ready dict: ``settings``, ``seeds``, ``walks``, ``falls`` (walks that
    fell), ``refused`` (walks the planner stopped on a refused step), ``fall_rate`` and its
    95 % Wilson interval ``fall_rate_ci95``; distributions (``n``, ``mean``, ``min``,
    ``max``, ``quantiles`` q05..q95) of ``foothold_error_m`` and ``heading_error_deg``
    (every completed step of every walk, m and deg), ``max_torso_tilt_deg`` and
    ``walking_speed_m_per_s`` (per walk), ``planning_time_s`` (every planned step, wall
    clock) and ``real_time_factor`` (per walk, wall clock); ``per_walk`` (seed, fell, steps
    completed, largest foothold and heading errors, tilt, walking speed, error,
    recording); with
    ``software``, ``software``: one entry per distinct set of versions, most walks first,
    ``{"versions", "walks", "seeds"}`` (the report's own header names the versions that
    wrote it, which need not be the walks').
    """
    if not summaries:
        raise InputError("a campaign report needs at least one walk")
    if software is not None and len(software) != len(summaries):
        raise InputError(f"{len(software)} version records for {len(summaries)} walks")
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
                "heading_error_max_deg": s.get("heading_error_max_deg"),
                "max_torso_tilt_deg": s["max_torso_tilt_deg"],
                "walking_speed_m_per_s": s.get("walking_speed_m_per_s"),
                "error": s.get("error"),
                "recording": s.get("files", {}).get("html"),
            }
            for s in summaries
        ],
        **({} if software is None else {"software": software_sets(summaries, software)}),
    }


# --------------------------------------------------------------------------------------
# Figure
# --------------------------------------------------------------------------------------


def draw_campaign(summaries: Sequence[dict], report: dict, path: str | os.PathLike) -> Path:
    """The campaign figure: fall rate with its Wilson interval; the distributions of
    foothold error (mm), largest torso tilt per walk (deg), planning time per step (ms),
    heading error per step (deg) and walking speed per walk (mm/s), each a histogram with
    its median and 5-95 % band; and the walked paths from above (at most
    :data:`PATHS_DRAWN` walks, evenly spaced over the seeds). ``summaries`` are the walks'
    summaries, ``report`` their :func:`campaign_report`. Written atomically to ``path``."""
    from drake_manifold.visualization import figures as viz

    fig, axes = viz.figure(2, 4, size=(3.6, 3.2))
    axes = axes.ravel()
    viz.plot_rate_interval(axes[0], report["falls"], report["walks"], report["fall_rate_ci95"],
                           "falls (%)", "fall rate, 95 % Wilson CI")  # fmt: skip
    values = campaign_values(summaries)
    panels = [
        (axes[1], "foothold_error_m", 1e3, "foothold error (mm)", "landed sole vs target"),
        (axes[2], "max_torso_tilt_deg", 1.0, "largest torso tilt (deg)", "per walk"),
        (axes[3], "planning_time_s", 1e3, "planning time per step (ms)", "wall clock"),
        (axes[4], "heading_error_deg", 1.0, "heading error (deg)", "landed yaw vs heading"),
        (axes[5], "walking_speed_m_per_s", 1e3, "walking speed (mm/s)", "per walk"),
    ]
    for ax, key, scale, label, title in panels:
        viz.plot_distribution(ax, values[key], report[key], scale, label, title)
    axes[6].remove()
    axes[7].remove()
    paths = fig.add_subplot(2, 4, (7, 8))
    drawn = viz.plot_walk_paths(paths, summaries, PATHS_DRAWN)
    paths.set_title(f"walked paths from above ({drawn} of {len(summaries)} walks)")
    sim = report["settings"]["simulation"]
    fig.suptitle(
        f"{report['walks']} random walks of {report['settings']['steps']} step(s) "
        f"(seeds {min(report['seeds'])}-{max(report['seeds'])}; simulation "
        f"{sim['name']}: {sim['time_step_s'] * 1e3:g} ms {sim['contact_approximation'].upper()})",
        fontsize=10,
    )
    fig.tight_layout()
    return viz.save_figure(fig, path)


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
