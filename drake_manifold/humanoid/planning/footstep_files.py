"""Footstep files: the footholds of a walk read from a CSV or JSON file
(:func:`load_footsteps`), headings in degrees.

Frames and units: world x forward, y left, z up; metres; headings in degrees in the files,
radians in the :class:`~drake_manifold.humanoid.planning.footsteps.Footstep` they become.
"""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path

from drake_manifold.errors import DataFileError, InputError
from drake_manifold.humanoid.planning.footsteps import Footstep, check_alternating
from drake_manifold.humanoid.robot.model import other_side

__all__ = ["load_footsteps"]


def load_footsteps(
    path: str | os.PathLike, first_stance: str = "left"
) -> tuple[tuple[Footstep, ...], list[str]]:
    """Read footholds from a CSV or JSON file.

    CSV: ``x,y[,stance][,heading_deg]`` per row (world, m; ``left``/``right``; the swing
    sole's world heading at touchdown in DEGREES, 0 facing world +x, 0 when left out), with
    or without a first line naming the columns (``x``, ``y``, optionally ``stance`` and
    ``heading_deg``, in any order; without it a third or fourth cell that is a number is the
    heading); blank lines are skipped, a UTF-8 byte-order mark is dropped, a row with extra
    cells is refused; rows are numbered by their line in the file. JSON: a list of ``[x,
    y]``, ``[x, y, heading_deg]`` or ``{"target": [x, y], "stance": ..., "heading_deg":
    ...}``, or an object with such a list under ``"footsteps"``. Without stances they
    alternate from ``first_stance``. Returns the
    footsteps and, per step, where it came from (``"row N of FILE"``/``"entry N of FILE"``).
    Raises :class:`~drake_manifold.errors.DataFileError` for an unreadable or malformed
    file, naming the row.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise DataFileError(f"cannot read the footsteps file {path}: {exc}") from None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = None
    # A NUL is no character of a text file; UTF-16 text of ASCII is full of them.
    if text is None or "\x00" in text:
        raise DataFileError(
            f"the footsteps file {path} is not UTF-8 text (a CSV or JSON file saved as "
            "UTF-8; UTF-16 and binary files are refused): save it as UTF-8"
        )
    if path.suffix.lower() == ".json":
        entries, label = _json_entries(text, path), "entry"
    else:
        entries, label = _csv_entries(text, path), "row"
    if not entries:
        raise DataFileError(f"{path}: no footsteps")
    stance, steps, rows = first_stance, [], []
    for k, (xy, given, number, degrees) in enumerate(entries):
        row = f"{label} {number} of {path.name}"
        try:
            heading = math.radians(degrees) if degrees is not None else 0.0
            step = Footstep(given or stance, (float(xy[0]), float(xy[1])), heading)
        except (InputError, TypeError, ValueError, IndexError, OverflowError) as exc:
            raise DataFileError(f"{path}: footstep {k} ({row}): {exc}") from None
        steps.append(step)
        rows.append(row)
        stance = other_side(step.stance)
    try:
        check_alternating(steps)
    except InputError as exc:
        raise DataFileError(f"{path}: {exc}") from None
    return tuple(steps), rows


def _csv_entries(text: str, path: Path) -> list:
    """``(xy, stance or None, line number, heading_deg or None)`` per footstep row of a
    CSV text.

    Rows are ``x,y[,stance][,heading_deg]``; a first line naming the columns (``x``, ``y``
    and optionally ``stance`` and ``heading_deg``, in any order) is a header, and a line of
    numbers is the first footstep (its third or fourth cell, a number, the heading). A
    UTF-8 byte-order mark is dropped; blank lines are skipped but counted, so that a row's
    number is its line in the file. A row with more cells than the columns is refused.
    """
    numbered = [
        (n, line) for n, line in enumerate(text.lstrip("\ufeff").splitlines(), 1) if line.strip()
    ]
    if not numbered:
        return []
    columns = ("x", "y", "stance", "heading_deg")
    header = False
    first = [cell.strip().lower() for cell in next(csv.reader([numbered[0][1]]))]
    if not _is_number(first[0]):
        if (
            not {"x", "y"} <= set(first)
            or not set(first) <= set(columns)
            or len(set(first)) < len(first)
        ):
            raise DataFileError(
                f"{path}: row {numbered[0][0]}: the CSV header needs columns x and y "
                f"(and optionally stance and heading_deg), got {','.join(first)!r}"
            )
        columns, numbered, header = tuple(first), numbered[1:], True
    out = []
    for n, line in numbered:
        cells = [cell.strip() for cell in next(csv.reader([line]))]
        if len(cells) > len(columns) or len(cells) < 2:
            raise DataFileError(
                f"{path}: row {n}: expected {','.join(columns)} ({len(columns)} columns at "
                f"most, x and y needed), got {len(cells)}: {line.strip()!r}"
            )
        if header:
            row = dict(zip(columns, cells, strict=False))
        else:
            row = {"x": cells[0], "y": cells[1]}
            for cell in cells[2:]:
                key = "heading_deg" if _is_number(cell) else "stance"
                if key in row:
                    raise DataFileError(
                        f"{path}: row {n}: expected x,y[,stance][,heading_deg], got "
                        f"{line.strip()!r}"
                    )
                row[key] = cell
        if "x" not in row or "y" not in row:
            raise DataFileError(f"{path}: row {n}: x and y are missing in {line.strip()!r}")
        try:
            xy = (float(row["x"]), float(row["y"]))
        except ValueError:
            raise DataFileError(
                f"{path}: row {n}: x and y must be numbers, got {row['x']!r}, {row['y']!r}"
            ) from None
        degrees = None
        if row.get("heading_deg"):
            if not _is_number(row["heading_deg"]):
                raise DataFileError(
                    f"{path}: row {n}: heading_deg must be a number (degrees), got "
                    f"{row['heading_deg']!r}"
                )
            degrees = float(row["heading_deg"])
        out.append((xy, row.get("stance") or None, n, degrees))
    return out


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _json_entries(text: str, path: Path) -> list:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise DataFileError(f"{path}: not JSON: {exc}") from None
    if isinstance(data, dict):
        data = data.get("footsteps")
    if not isinstance(data, list):
        raise DataFileError(f"{path}: expected a list of footholds (or {{'footsteps': [...]}})")
    out = []
    number = lambda v: isinstance(v, int | float) and not isinstance(v, bool)  # noqa: E731
    for n, entry in enumerate(data):
        stance, degrees = None, None
        if isinstance(entry, dict):
            unknown = sorted(set(entry) - {"target", "stance", "heading_deg"})
            if unknown:
                raise DataFileError(
                    f"{path}: entry {n}: unknown key(s) {unknown}; a footstep's keys are "
                    "target, stance and heading_deg"
                )
            stance, degrees = entry.get("stance"), entry.get("heading_deg")
            entry = entry.get("target")
            if degrees is not None and not number(degrees):
                raise DataFileError(
                    f"{path}: entry {n}: heading_deg must be a number (degrees), got {degrees!r}"
                )
        elif isinstance(entry, list) and len(entry) == 3:
            entry, degrees = entry[:2], entry[2]
            if not number(degrees):
                raise DataFileError(
                    f"{path}: entry {n}: the heading (degrees) must be a number, got {degrees!r}"
                )
        if not (isinstance(entry, list) and len(entry) == 2):
            raise DataFileError(
                f"{path}: entry {n}: expected [x, y] or [x, y, heading_deg], got {entry!r}"
            )
        if not all(number(v) for v in entry):
            raise DataFileError(f"{path}: entry {n}: x and y must be numbers, got {entry!r}")
        out.append((entry, stance, n, degrees))
    return out
