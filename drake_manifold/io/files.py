"""Versioned, atomically written files: one ``.npz`` holding arrays plus JSON metadata.

Every file carries ``kind`` (what it holds, e.g. ``"demo_set"``) and ``format_version``.
Readers refuse other kinds and newer versions with a :class:`DataFileError` that names the
file, so that a stale or foreign file never loads as silently wrong data.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from drake_manifold.errors import DataFileError, InputError

_METADATA_KEY = "__metadata_json__"


def _default_file_mode() -> int:
    # mkstemp creates 0600 files; saved results should get the usual 0666 & ~umask.
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def write_atomic_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file and ``os.replace``.

    A failed write (a full disk, a file-size limit, no permission) raises an
    :class:`OSError` of the same errno whose message names ``path`` and what was kept (the
    previous file unchanged, or no file): the temporary file is removed."""
    path = Path(path)
    existed = path.exists()
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, _default_file_mode())
        os.replace(tmp, path)
    except OSError as exc:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
        kept = "the previous file is unchanged" if existed else "no file was written there"
        reason = exc.strerror or str(exc)
        message = f"cannot write {path} ({reason}); {kept}"
        error = type(exc)(exc.errno, message) if exc.errno is not None else OSError(message)
        raise error from exc
    except BaseException:
        if tmp is not None:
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


def strict_json(value: Any, where: str = "value") -> Any:
    """``value`` made strictly JSON-writable: numpy arrays and scalars become lists and
    Python numbers, paths strings, tuples lists, and NaN/inf ``None`` (JSON ``null``: strict
    parsers such as JavaScript's ``JSON.parse`` reject a bare ``NaN``). Raises
    :class:`InputError` naming the entry (``where``) for anything else."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    elif isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if value is None or isinstance(value, bool | int | str):
        return value
    if isinstance(value, dict):
        out = {}
        for key, item in value.items():
            if not isinstance(key, str | int | float | bool) and key is not None:
                raise InputError(f"cannot write {where}: key {key!r} is not a JSON key")
            out[str(key) if not isinstance(key, str) else key] = strict_json(
                item, f"{where}[{key!r}]"
            )
        return out
    if isinstance(value, list | tuple):
        return [strict_json(item, f"{where}[{i}]") for i, item in enumerate(value)]
    raise InputError(f"cannot write {where} to JSON: {type(value).__name__} is not JSON data")


def dumps_strict(payload: Any, indent: int | None = None) -> str:
    """Strict JSON text of ``payload`` (see :func:`strict_json`); never a bare NaN."""
    return json.dumps(strict_json(payload, "payload"), indent=indent, allow_nan=False)


def write_json(path: str | os.PathLike, payload: dict[str, Any]) -> Path:
    """Write a JSON report atomically (indented, numpy values converted, NaN/inf as
    ``null``), headed by :func:`report_header`."""
    text = dumps_strict({**report_header(), **payload}, indent=2)
    return write_atomic_bytes(path, (text + "\n").encode())


def read_json_object(path: str | os.PathLike, what: str, kind: str | None = None) -> dict:
    """The JSON object in file ``path``; a :class:`DataFileError` naming the file and ``what``
    it should hold when it cannot be read, is not JSON, is not an object, or (with ``kind``)
    has another ``"kind"`` entry."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise DataFileError(f"{path}: cannot read the {what} ({exc})") from exc
    if not isinstance(data, dict):
        raise DataFileError(f"{path}: not a {what} (a JSON object expected)")
    if kind is not None and data.get("kind") != kind:
        raise DataFileError(f"{path}: not a {what} (kind {kind!r} expected)")
    return data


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
    np.savez_compressed(buffer, **{_METADATA_KEY: np.array(dumps_strict(meta))}, **arrays)
    return write_atomic_bytes(path, buffer.getvalue())


def load_npz(
    path: str | os.PathLike, kind: str, max_version: int
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Load a file written by :func:`save_npz`, checking its kind and format version."""
    path = Path(path)
    if path.is_dir():
        raise DataFileError(f"{path}: a folder, not a file; give the {kind} file in it")
    if not path.is_file():
        raise DataFileError(f"{path}: no such file")
    if not zipfile.is_zipfile(path):
        raise DataFileError(
            f"{path}: corrupt or unreadable file: not an .npz archive ({_file_looks_like(path)})"
        )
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
    if (
        not isinstance(version, int)
        or isinstance(version, bool)
        or version < 1
        or version > max_version
    ):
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


def _file_looks_like(path: Path) -> str:
    """A guess at what a non-zip file is, for error messages."""
    with open(path, "rb") as handle:
        head = handle.read(64).lstrip()
    if head[:1] in (b"{", b"["):
        return "it looks like JSON text"
    if head.startswith(b"\x93NUMPY"):
        return "it is a single-array .npy file"
    if not head:
        return "it is empty"
    return "it is not a zip archive"


# --- complete sets of files ----------------------------------------------------------------
FILE_SET_KIND = "file_set"
FILE_SET_VERSION = 1


def sha256_of(path: str | os.PathLike) -> str:
    """Hex SHA-256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def write_file_set(
    folder: str | os.PathLike,
    writers: dict[str, Callable[[Path], Any]],
    manifest: str,
    run_id: str,
    description: str = "",
) -> dict[str, Path]:
    """Write a set of files that belong together, then a manifest listing them, last.

    ``writers`` maps each file name to a function that writes that file at the path it is
    given. Every file is first written under a hidden temporary name; only when all of them
    are complete are they renamed into place, and the manifest (``manifest``: their names,
    SHA-256 hashes and ``run_id``) is written after the renames. A failure while writing
    (a full disk, a crash) leaves the previous set untouched; a crash between the renames
    leaves files that no longer match the manifest, which :func:`verify_file_set` refuses.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    staged: dict[str, Path] = {}
    try:
        for name, write in writers.items():
            temp = folder / f".{run_id}.{name}"
            write(temp)
            staged[name] = temp
        hashes = {name: sha256_of(temp) for name, temp in staged.items()}
        (folder / manifest).unlink(missing_ok=True)
        for name, temp in staged.items():
            os.replace(temp, folder / name)
    except BaseException:
        for temp in staged.values():
            temp.unlink(missing_ok=True)
        for name in writers:
            (folder / f".{run_id}.{name}").unlink(missing_ok=True)
        raise
    write_json(
        folder / manifest,
        {
            "kind": FILE_SET_KIND,
            "format_version": FILE_SET_VERSION,
            "description": description,
            "run_id": run_id,
            "files": {name: {"sha256": digest} for name, digest in hashes.items()},
        },
    )
    return {name: folder / name for name in writers}


def verify_file_set(folder: str | os.PathLike, manifest: str, names: list[str]) -> str | None:
    """Check that ``names`` in ``folder`` are the files its ``manifest`` lists, unchanged.

    Returns the set's run id, or ``None`` when the folder has no manifest (a folder written
    before manifests existed, or assembled by hand: the caller then checks the files' own
    run ids). Raises :class:`DataFileError` for a corrupt manifest or a mixed set.
    """
    folder = Path(folder)
    path = folder / manifest
    if not path.exists():
        return None
    meta = read_json_object(path, "drake-manifold manifest", FILE_SET_KIND)
    if not isinstance(meta.get("files"), dict):
        raise DataFileError(f"{path}: not a drake-manifold manifest (no file list)")
    for name in names:
        entry = meta["files"].get(name)
        if not isinstance(entry, dict) or "sha256" not in entry:
            raise DataFileError(f"{path}: does not list {name}; the folder is not one set")
        target = folder / name
        if not target.is_file():
            raise DataFileError(f"{target}: no such file (listed in {path})")
        if sha256_of(target) != entry["sha256"]:
            raise DataFileError(
                f"{folder}: a mixed set of files: {name} is not the file of run "
                f"{meta.get('run_id')} that {manifest} lists (an interrupted or concurrent "
                "write, or a file copied in by hand); regenerate the folder"
            )
    return str(meta.get("run_id"))
