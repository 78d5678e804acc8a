"""Versioned, atomically written files: one ``.npz`` holding arrays plus JSON metadata.

Every file carries ``kind`` (what it holds, e.g. ``"demo_set"``) and ``format_version``.
Readers refuse other kinds and newer versions with a :class:`DataFileError` that names the
file, so that a stale or foreign file never loads as silently wrong data.
"""

from __future__ import annotations

import io
import json
import os
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from drake_manifold.errors import DataFileError

_METADATA_KEY = "__metadata_json__"


def _default_file_mode() -> int:
    # mkstemp creates 0600 files; saved results should get the usual 0666 & ~umask.
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def write_atomic_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file and ``os.replace``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, _default_file_mode())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


REPORT_FORMAT_VERSION = 1


def report_header() -> dict[str, Any]:
    """What every JSON report starts with: its format version and the software versions."""
    from importlib.metadata import PackageNotFoundError, version

    def installed(name: str) -> str | None:
        try:
            return version(name)
        except PackageNotFoundError:
            return None

    return {
        "report_format_version": REPORT_FORMAT_VERSION,
        "drake_manifold_version": installed("drake-manifold"),
        "drake_version": installed("drake"),
        "numpy_version": np.__version__,
    }


def write_json(path: str | os.PathLike, payload: dict[str, Any]) -> Path:
    """Write a JSON report atomically (indented, numpy scalars converted), headed by
    :func:`report_header`."""
    text = json.dumps({**report_header(), **payload}, indent=2, default=_json_default)
    return write_atomic_bytes(path, (text + "\n").encode())


def save_npz(
    path: str | os.PathLike,
    kind: str,
    format_version: int,
    arrays: dict[str, np.ndarray],
    metadata: dict[str, Any] | None = None,
) -> Path:
    """Save ``arrays`` and ``metadata`` to one compressed ``.npz``, atomically."""
    meta = {"kind": kind, "format_version": int(format_version), **(metadata or {})}
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_suffix(path.suffix + ".npz") if path.suffix else path.with_suffix(".npz")
    # Compressed in memory, then one atomic write: a reader never sees a partial file.
    buffer = io.BytesIO()
    np.savez_compressed(
        buffer, **{_METADATA_KEY: np.array(json.dumps(meta, default=_json_default))}, **arrays
    )
    return write_atomic_bytes(path, buffer.getvalue())


def load_npz(
    path: str | os.PathLike, kind: str, max_version: int
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Load a file written by :func:`save_npz`, checking its kind and format version."""
    path = Path(path)
    if not path.is_file():
        raise DataFileError(f"{path}: no such file")
    try:
        with np.load(path, allow_pickle=False) as data:
            if _METADATA_KEY not in data.files:
                raise DataFileError(f"{path}: not a drake-manifold file (no metadata)")
            meta = json.loads(str(data[_METADATA_KEY]))
            arrays = {k: data[k] for k in data.files if k != _METADATA_KEY}
    except DataFileError:
        raise
    except (OSError, ValueError, zipfile.BadZipFile, EOFError, json.JSONDecodeError) as exc:
        raise DataFileError(f"{path}: corrupt or unreadable file ({exc})") from exc
    if not isinstance(meta, dict):
        raise DataFileError(f"{path}: corrupt metadata (not a JSON object)")
    if meta.get("kind") != kind:
        raise DataFileError(f"{path}: holds a {meta.get('kind')!r}, expected a {kind!r}")
    version = meta.get("format_version")
    if not isinstance(version, int) or version < 1 or version > max_version:
        raise DataFileError(
            f"{path}: format version {version!r} is not supported (this library reads "
            f"versions 1 to {max_version}); regenerate the file or upgrade drake-manifold"
        )
    return arrays, meta


def require_arrays(
    path: str | os.PathLike, arrays: dict[str, np.ndarray], names: list[str]
) -> None:
    """Raise :class:`DataFileError` if any of ``names`` is missing from a loaded file."""
    missing = [n for n in names if n not in arrays]
    if missing:
        raise DataFileError(f"{path}: missing arrays {missing}")


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"cannot write {type(value).__name__} to JSON")


def json_safe(value: Any) -> Any:
    """``value`` made strict-JSON-ready, recursively: non-finite floats (NaN, +-inf) become
    None (JSON ``null``), numpy arrays and scalars become lists and Python numbers, paths
    become strings, tuples become lists."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return None
    if isinstance(value, Path):
        return str(value)
    return value
