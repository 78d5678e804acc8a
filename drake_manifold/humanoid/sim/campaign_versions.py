"""The software versions of a walk campaign's walks, and seed lists as text.

Every walk file records the versions (:data:`SOFTWARE_KEYS`) of the process that ran it (a
Dask worker's own). A campaign resumed with other versions than its finished walks' is
refused unless asked to continue (:func:`check_versions`); its report then lists each set of
versions with its seeds (:func:`software_sets`), so no walk is labelled with versions it was
not made with. Rationale: docs/DESIGN.md §11.3.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from drake_manifold.errors import InputError
from drake_manifold.io.files import dumps_strict

__all__ = [
    "SOFTWARE_KEYS",
    "check_versions",
    "other_versions",
    "recorded_versions",
    "seed_text",
    "software_sets",
    "software_versions_here",
]

#: The versions recorded with every walk, and compared when a campaign is resumed.
SOFTWARE_KEYS = ("drake_manifold", "drake", "python", "numpy")


def software_versions_here() -> dict[str, str | None]:
    """The versions (:data:`SOFTWARE_KEYS`) of this process: a walk records its worker's."""
    from drake_manifold.io.provenance import software_versions

    return {**software_versions(), "numpy": np.__version__}


def recorded_versions(data: dict) -> dict[str, str | None]:
    """A walk file's versions: its ``software``, or (a file written before walks recorded
    theirs) the versions of its header, which only knows drake-manifold, drake and numpy."""
    software = data.get("software")
    if isinstance(software, dict):
        return {k: software.get(k) for k in SOFTWARE_KEYS}
    header = {"drake_manifold": "drake_manifold_version", "drake": "drake_version",
              "numpy": "numpy_version"}  # fmt: skip
    return {k: data.get(header[k]) if k in header else None for k in SOFTWARE_KEYS}


def other_versions(recorded: dict, here: dict) -> dict[str, tuple]:
    """``{key: (recorded, here)}`` where a walk's versions differ from this process's (a
    version the file does not know counts as different)."""
    return {k: (recorded.get(k), here.get(k)) for k in SOFTWARE_KEYS
            if recorded.get(k) != here.get(k)}  # fmt: skip


def check_versions(out: Path, records: dict[int, tuple[dict, dict]], allow: bool) -> None:
    """Refuse to continue a campaign whose walks were made with other versions, unless
    ``allow`` (the report then lists each set of versions with its seeds)."""
    here = software_versions_here()
    other = {seed: other_versions(v, here) for seed, (_, v) in records.items()}
    other = {seed: diff for seed, diff in other.items() if diff}
    if other and not allow:
        diffs = {f"{k} {a} (this run {b})" for d in other.values() for k, (a, b) in d.items()}
        raise InputError(
            f"{out} holds {len(other)} walk(s) made with other software (seeds "
            f"{seed_text(other)}: {'; '.join(sorted(diffs))}); to continue anyway and report "
            "each set of versions with its seeds, pass allow_other_versions=True "
            "(--allow-other-versions), or use another --out"
        )


def seed_text(seeds: Iterable[int]) -> str:
    """Seeds as the shortest ``A-B,C`` text (:func:`parse_seeds` reads it back)."""
    runs: list[list[int]] = []
    for seed in sorted(set(seeds)):
        if runs and seed == runs[-1][1] + 1:
            runs[-1][1] = seed
        else:
            runs.append([seed, seed])
    return ",".join(f"{a}" if a == b else f"{a}-{b}" for a, b in runs)


def software_sets(summaries: Sequence[dict], software: Sequence[dict | None]) -> list[dict]:
    sets: dict[str, dict] = {}
    for summary, versions in zip(summaries, software):
        versions = {k: (versions or {}).get(k) for k in SOFTWARE_KEYS}
        entry = sets.setdefault(dumps_strict(versions), {"versions": versions, "seeds": []})
        entry["seeds"].append(summary["seed"])
    ordered = sorted(sets.values(), key=lambda e: (-len(e["seeds"]), e["seeds"][0]))
    return [{"versions": e["versions"], "walks": len(e["seeds"]), "seeds": seed_text(e["seeds"])}
            for e in ordered]  # fmt: skip
