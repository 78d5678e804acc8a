"""A per-user cache of derived files: results that are slow to compute, cheap to store and
fully determined by a key (e.g. the shipped phase charts fitted on the shipped demos).

The folder is ``$DRAKE_MANIFOLD_CACHE`` when set (``off`` disables the cache), else
``$XDG_CACHE_HOME/drake-manifold`` (``~/.cache/drake-manifold`` when unset). An entry is one
``.npz`` (:func:`~drake_manifold.io.files.save_npz`, no pickle, written atomically) holding
its key, in a file named after the entry and its key (:func:`entry_path`), so that installs
sharing the folder (another numpy, another virtual environment) each keep their own
entry: :func:`read_cached` returns an entry only when its kind, format version and key all
match, and :func:`write_cached` keeps the :data:`ENTRIES_KEPT` most recently used entries of
a name, removing older ones. The cache is an optimisation: a corrupt or unreadable entry, or
a folder that cannot be written, costs a :class:`CacheWarning` (one line) and the
computation, never an error.
"""

from __future__ import annotations

import hashlib
import os
import platform
import re
import warnings
import zipfile
import zlib
from pathlib import Path

import numpy as np

from drake_manifold._version import __version__
from drake_manifold.errors import DataFileError
from drake_manifold.io.files import dumps_strict, load_npz, save_npz

__all__ = [
    "CACHE_ENV",
    "ENTRIES_KEPT",
    "CacheWarning",
    "cache_folder",
    "cache_key",
    "entry_path",
    "platform_fingerprint",
    "read_cached",
    "write_cached",
]

#: The environment variable naming the cache folder; ``off`` (any case) disables the cache.
CACHE_ENV = "DRAKE_MANIFOLD_CACHE"
#: Entries of one name kept side by side (one per install that shares the folder: a
#: shipped phase chart's entry is about 6 MB); beyond them the least recently used go.
ENTRIES_KEPT = 4
#: Hex digits of the key in an entry's file name: enough to tell installs apart (the whole
#: key is stored in the entry and checked on reading).
_KEY_DIGITS = 16
#: The largest format version read: every version is read, so that an entry of another
#: version (another install sharing the folder) counts as stale, not as unreadable.
_ANY_VERSION = 2**31 - 1
#: What reading a damaged entry can raise beyond the reader's own errors: an archive's
#: members are decompressed (and their checksums checked) only when read.
_UNREADABLE = (DataFileError, OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error)


class CacheWarning(UserWarning):
    """A cache entry could not be read or written: the result is computed instead."""


def cache_folder() -> Path | None:
    """The cache folder (see the module), or ``None`` when ``DRAKE_MANIFOLD_CACHE=off``."""
    value = os.environ.get(CACHE_ENV, "").strip()
    if value.lower() == "off":
        return None
    if value:
        return Path(value).expanduser()
    root = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(root) / "drake-manifold"


def platform_fingerprint() -> dict:
    """What a deterministic floating-point computation may differ by between installs and
    machines (JSON-ready): the package's, numpy's and scipy's versions, the CPU
    architecture and, where the platform reports it, the CPU model (BLAS kernels are chosen
    per CPU model)."""
    import scipy

    return {
        "drake_manifold": __version__,
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "machine": platform.machine(),
        "cpu": _cpu_model(),
    }


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as handle:
            for line in handle:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def cache_key(parts: dict) -> str:
    """The SHA-256 (hex) of ``parts`` (JSON-ready; strings such as content digests,
    numbers, settings) in a canonical JSON form: equal for equal parts."""
    text = dumps_strict(_sorted(parts))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _sorted(value):
    if isinstance(value, dict):
        return {str(k): _sorted(value[k]) for k in sorted(value, key=str)}
    if isinstance(value, (list, tuple)):
        return [_sorted(v) for v in value]
    return value


def entry_path(folder: Path, name: str, key: str) -> Path:
    """The file of cache entry ``name`` (``stem.npz``) stored under ``key`` in ``folder``:
    ``stem.<the key's first 16 hex digits>.npz``."""
    stem, suffix = os.path.splitext(name)
    return folder / f"{stem}.{key[:_KEY_DIGITS]}{suffix}"


def read_cached(
    name: str, kind: str, version: int, key: str
) -> tuple[dict[str, np.ndarray], dict] | None:
    """The arrays and metadata of cache entry ``name`` (a file name in :func:`cache_folder`)
    stored under ``key`` when it holds a ``kind`` of format ``version``; else ``None``: no
    cache, no entry, a stale entry (another version, or another key of the same digits), or
    an unreadable one (then with one :class:`CacheWarning`). An entry read counts as used
    (its modification time is set to now), for :func:`write_cached`'s pruning."""
    folder = cache_folder()
    if folder is None:
        return None
    path = entry_path(folder, name, key)
    if not path.exists():
        return None
    try:
        arrays, meta = load_npz(path, kind, _ANY_VERSION)
    except _UNREADABLE as exc:
        _warn(f"ignoring the cache entry {path}: {_reason(exc)}; computing it again")
        return None
    if meta.get("format_version") != version or meta.get("cache_key") != key:
        return None
    try:
        os.utime(path)
    except OSError:  # a read-only cache still serves its entries
        pass
    return arrays, meta


def write_cached(
    name: str,
    kind: str,
    version: int,
    key: str,
    arrays: dict[str, np.ndarray],
    metadata: dict,
) -> Path | None:
    """Store ``arrays`` and ``metadata`` (JSON-ready) as cache entry ``name`` under ``key``
    (:func:`entry_path`), atomically, replacing an entry of the same key; then remove the
    entries of ``name`` beyond the :data:`ENTRIES_KEPT` most recently used. Returns its
    path, or ``None`` when the cache is off or the folder cannot be written (then with one
    :class:`CacheWarning`)."""
    folder = cache_folder()
    if folder is None:
        return None
    try:
        path = save_npz(
            entry_path(folder, name, key), kind, version, arrays, {**metadata, "cache_key": key}
        )
    except OSError as exc:
        _warn(
            f"cannot store the cache entry in {folder} ({_reason(exc)}); continuing without "
            f"it (set {CACHE_ENV} to a writable folder, or to 'off')"
        )
        return None
    _prune(folder, name, path)
    return path


def _prune(folder: Path, name: str, kept: Path) -> None:
    """Remove the entries of ``name`` beyond the :data:`ENTRIES_KEPT` most recently used
    (``kept``, just written, always stays). Another process may remove or replace the same
    files meanwhile: what is gone is skipped. A file ``name`` itself (where earlier
    releases kept their one entry) is left to them."""
    stem, suffix = os.path.splitext(name)
    pattern = re.compile(rf"{re.escape(stem)}\.[0-9a-f]{{{_KEY_DIGITS}}}{re.escape(suffix)}")
    try:
        paths = list(folder.iterdir())
    except OSError:
        return
    entries = []
    for path in paths:
        if path != kept and pattern.fullmatch(path.name):
            try:
                entries.append((path.stat().st_mtime, path))
            except OSError:
                continue
    entries.sort(reverse=True)
    for _, path in entries[ENTRIES_KEPT - 1 :]:
        try:
            path.unlink()
        except OSError:  # gone already, or not ours to remove: the cache stays usable
            pass


def _reason(exc: Exception) -> str:
    return " ".join(str(exc).split())


def _warn(text: str) -> None:
    warnings.warn(CacheWarning(text), stacklevel=3)
