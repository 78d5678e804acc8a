"""The campaign folder's guards: what may be a campaign's ``out``, which recordings may be
asked for, how a run is estimated, the files written with their names in any error, and the
line that says how to resume a stopped campaign.

Used by :mod:`~drake_manifold.humanoid.sim.campaign`; rationale: docs/DESIGN.md §11.3.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from pathlib import Path

from drake_manifold.errors import InputError
from drake_manifold.humanoid.sim.campaign_versions import seed_text
from drake_manifold.io.files import write_atomic_bytes

__all__ = [
    "check_campaign_folder",
    "check_record_seeds",
    "flatten_settings",
    "remove_stale_temporaries",
    "resume_text",
    "walk_seconds",
    "write_named",
]

#: Wall-clock seconds per step of a walk of the default simulation preset on one core
#: (measured: a 6-step ``drake-manifold walk`` with its diagram takes about 5 s on a loaded
#: core, so about 0.83 s a step).
WALK_SECONDS_PER_STEP = 5.0 / 6
#: How much slower than the default preset each measured preset walks (docs/results.md: the
#: ``bench`` walk row, 18.1 walks/min against legacy's 5.2).
PRESET_SLOWDOWN = {"default": 1.0, "legacy": 3.5}


def walk_seconds(steps: int, sim_name: str = "default") -> tuple[float, str]:
    """``(seconds, basis)``: the estimated wall-clock time of one walk of ``steps`` steps
    under the preset ``sim_name`` on one core, and a few words saying what it rests on (the
    default preset's speed for a preset whose own is not measured)."""
    slowdown = PRESET_SLOWDOWN.get(sim_name)
    basis = f"the {sim_name} simulation's measured speed"
    if slowdown is None:
        slowdown, basis = 1.0, f"the default simulation's speed; {sim_name}'s is not measured"
    return WALK_SECONDS_PER_STEP * max(int(steps), 1) * slowdown, basis


def check_campaign_folder(out: Path, manifest: str, writes: Sequence[str]) -> None:
    """Refuse an ``out`` that exists, is not empty and holds no ``manifest``: it is not a
    campaign folder, and the campaign would write ``writes`` (names in it) over what is
    there. The InputError names the folder and what it holds (the campaign's own names
    first)."""
    if not out.is_dir() or (out / manifest).exists():
        return
    held = sorted(p.name for p in out.iterdir())
    if not held:
        return
    clashes = [name for name in held if name in writes]
    shown = clashes + [name for name in held if name not in clashes]
    listed = ", ".join(shown[:5]) + (f" and {len(shown) - 5} more" if len(shown) > 5 else "")
    would = f" (the campaign would overwrite {', '.join(clashes)})" if clashes else ""
    raise InputError(
        f"{out} is not empty and holds no {manifest}, so it is not a campaign folder: it has "
        f"{listed}{would}; give a new or empty folder, or one a campaign made"
    )


def check_record_seeds(record_seeds: Iterable[int], seeds: Sequence[int]) -> None:
    """Refuse recordings asked for by seed (``--record 3,7``) of seeds the campaign does not
    walk, naming them and the campaign's seeds."""
    missing = sorted(set(record_seeds) - set(seeds))
    if missing:
        raise InputError(
            f"the recordings asked for are of seed(s) {seed_text(missing)}, which the "
            f"campaign does not walk (its seeds: {seed_text(seeds)}): record seeds among "
            "its own, or add them to the seeds"
        )


def write_named(path: Path, data: bytes) -> Path:
    """:func:`~drake_manifold.io.files.write_atomic_bytes`, with ``path`` as the filename of
    any OSError (a full disk's error names no file otherwise)."""
    try:
        return write_atomic_bytes(path, data)
    except OSError as exc:
        if exc.filename is None:
            raise OSError(exc.errno, exc.strerror or str(exc), os.fspath(path)) from exc
        raise


def resume_text(out: Path, walks_dir: str, seeds, todo, finished: set[int]) -> str:
    """How far a stopped campaign got and how to resume it: the walks kept (in
    ``out/walks_dir``), the seeds left, and to run the same command again."""
    left = [s for s in todo if s not in finished]
    kept = len(seeds) - len(left)
    if kept == 0:
        return (
            f"none of the {len(seeds)} walks is done (seeds left: {seed_text(left)}); run "
            "the same command again to start them"
        )
    return (
        f"{kept} of {len(seeds)} walks are done and kept in {out / walks_dir} (partial "
        f"results; seeds left: {seed_text(left) or 'none'}); run the same command again to "
        "resume (it skips the walks done)"
    )


def flatten_settings(settings: dict, prefix: str = "") -> dict:
    """Nested settings as one level, ``{"simulation.time_step_s": 0.01, ...}`` (to show
    which entries of two manifests differ)."""
    flat = {}
    for key, value in settings.items():
        if isinstance(value, dict):
            flat.update(flatten_settings(value, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = value
    return flat


def remove_stale_temporaries(out: Path, folders: Iterable[str]) -> None:
    """Delete the ``.seed_*.tmp`` files under ``out/folder`` for each of ``folders``."""
    # Left by a process killed in the middle of an atomic write (never a complete file).
    for folder in folders:
        for tmp in (out / folder).glob(".seed_*.tmp"):
            tmp.unlink(missing_ok=True)
