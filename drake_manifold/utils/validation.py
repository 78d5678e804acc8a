"""Checks made before long work starts: output locations, seeds, worker counts, sizes and
Dask addresses. Each raises :class:`~drake_manifold.errors.InputError` naming the input, so a
command fails in a second instead of after minutes of work (or with a traceback).

The command line uses these for every command; the library's functions use them at their
boundaries.
"""

from __future__ import annotations

import argparse
import os
import re
import tempfile
from collections.abc import Mapping
from pathlib import Path

from drake_manifold.errors import InputError

#: Largest block of float64 result arrays a run may allocate up front (bytes).
MAX_RESULT_BYTES = 2 * 1024**3


def check_output_file(path: str | os.PathLike, name: str = "output file") -> Path:
    """Fail now if a file cannot be written at ``path`` later.

    Refuses a path that is an existing directory and a location that cannot be written
    (read-only file system or folder, ``/proc``, a parent that is a file); missing parent
    folders are fine (they are created on writing). Writes nothing but a probe that it
    removes at once.
    """
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{name} {path} is a directory; give a file name")
    _check_writable_folder(path.parent, f"{name} {path}")
    return path


def check_output_dir(path: str | os.PathLike, name: str = "output folder") -> Path:
    """Fail now if files cannot be written into the folder ``path`` later (it may not exist
    yet; an existing file of that name is refused)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(f"{name} {path} exists and is not a folder")
    _check_writable_folder(path, f"{name} {path}")
    return path


def _check_writable_folder(folder: Path, what: str) -> None:
    existing = folder
    while not existing.exists():
        if existing.parent == existing:
            break
        existing = existing.parent
    if not existing.is_dir():
        raise InputError(f"cannot write {what}: {existing} is a file, not a folder")
    try:
        # A real probe: os.access is wrong for root, read-only mounts and /proc.
        fd, probe = tempfile.mkstemp(prefix=".drake-manifold-probe-", dir=existing)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise InputError(f"cannot write {what}: {existing} is not writable ({exc})") from exc


def skill_file(spec: str) -> Path | None:
    """The file a skill spec ``path/file.py:Class`` reads (None for ``module:Class``): an
    input that no output may overwrite."""
    module = str(spec).partition(":")[0]
    return Path(module) if module.endswith(".py") else None


def check_distinct_files(
    outputs: Mapping[str, str | os.PathLike | None],
    inputs: Mapping[str, str | os.PathLike | None] | None = None,
) -> None:
    """Fail now if two outputs are one file, or an output is one of the inputs.

    ``outputs`` and ``inputs`` map what a file is to the command's user (``"--json"``,
    ``"the paths of --json"``, ``"--manifold"``) to its path; ``None`` entries are skipped.
    A command that reads several files of a folder lists each of them (writing a new file
    beside them is fine). Paths are compared resolved (symlinks, ``..``), and existing files
    also by inode (hard links).
    """
    seen: list[tuple[str, Path]] = []
    for label, raw in outputs.items():
        if raw is None:
            continue
        path = Path(raw)
        for other_label, other in seen:
            if _same_file(path, other):
                raise InputError(
                    f"{label} and {other_label} are the same file ({path}); "
                    "give each output its own name"
                )
        seen.append((label, path))
    for in_label, raw in (inputs or {}).items():
        if raw is None:
            continue
        source = Path(raw)
        for label, path in seen:
            if _same_file(path, source):
                raise InputError(
                    f"{label} {path} would overwrite {in_label} ({source}); write it elsewhere"
                )


def _same_file(a: Path, b: Path) -> bool:
    if a.resolve() == b.resolve():
        return True
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def is_whole_number(value) -> bool:
    """Whether ``value`` is a whole number (an int, or a number equal to one, such as ``3.0``
    or a numpy integer), not a bool; False for anything ``int()`` refuses (NaN, inf, text)."""
    try:
        return not isinstance(value, bool) and int(value) == value
    except (TypeError, ValueError, OverflowError):
        return False


def check_seed(seed, name: str = "seed") -> int:
    """A seed for ``numpy.random.default_rng``: an integer >= 0."""
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(f"{name} must be an integer >= 0, got {seed!r}")
    return seed


def check_workers(workers, name: str = "workers") -> int:
    """A number of parallel workers: an integer >= 1 (1: in this process)."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InputError(
            f"{name} must be an integer >= 1 (1 runs in this process), got {workers!r}"
        )
    return workers


def check_result_size(shape: tuple[int, ...], name: str) -> None:
    """Refuse result arrays of float64 ``shape`` larger than :data:`MAX_RESULT_BYTES`."""
    n_bytes = 8
    for size in shape:
        n_bytes *= int(size)
    if n_bytes > MAX_RESULT_BYTES:
        raise InputError(
            f"{name} of shape {tuple(int(s) for s in shape)} would take "
            f"{n_bytes / 1024**3:.3g} GiB (limit {MAX_RESULT_BYTES / 1024**3:.0f} GiB); "
            "ask for fewer"
        )


_DASK_ADDRESS = re.compile(
    r"^(?:(?:tcp|tls|ws|wss|ucx)://)?[^\s/]+:\d{1,5}$"  # host:port, with a scheme or not
    r"|^inproc://\S+$"  # an in-process cluster's address
)


def check_dask_address(address: str) -> str:
    """A Dask scheduler address such as ``tcp://host:8786`` (scheme optional, a port from 1
    to 65535 needed), returned stripped. Checks the text only; whether a scheduler answers
    there is :func:`drake_manifold.utils.parallel.probe_dask_scheduler`'s business."""
    if not isinstance(address, str) or not _DASK_ADDRESS.match(address.strip()):
        raise InputError(
            f"dask scheduler address {address!r} is not of the form tcp://host:port "
            "(e.g. tcp://127.0.0.1:8786)"
        )
    address = address.strip()
    if not address.startswith("inproc://"):
        port = int(address.rpartition(":")[2])
        if not 1 <= port <= 65535:
            raise InputError(
                f"dask scheduler address {address!r}: port {port} is not in 1..65535 "
                "(a scheduler listens on 8786 unless set otherwise)"
            )
    return address


# --- argparse types: bad values become usage errors naming the option -----------------------
def non_negative_int(text: str) -> int:
    """``argparse`` type of an integer >= 0 (seeds)."""
    value = _int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {text}")
    return value


def positive_int(text: str) -> int:
    """``argparse`` type of an integer >= 1 (worker counts)."""
    value = _int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text}")
    return value


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from exc
