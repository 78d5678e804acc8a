"""Check or rewrite the tables of docs/results.md from the JSON files a run wrote.

Usage:
    python tools/results.py --check bench=out/bench.json [walk-push=out/walk_push.json]
    python tools/results.py --write bench=out/bench.json

A table of docs/results.md stands between ``<!-- results:NAME -->`` and
``<!-- /results:NAME -->`` as the fenced text its command prints: ``bench`` is the table of
``drake-manifold bench --json F``, ``walk-push`` the one of ``drake-manifold bench walk-push
--json F``. ``--check`` exits 1 when a table differs from the one the file gives, naming
the first differing line; ``--write`` puts the file's table in its place (atomically).
Both print the run's machine load (CPUs, load averages, calibration ratio) where the file
records it.
"""

from __future__ import annotations

import argparse
import re
from collections.abc import Callable
from pathlib import Path

from drake_manifold.io import format_machine_load, read_json_object, write_atomic_bytes
from drake_manifold.utils import run_tool

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "docs" / "results.md"


def _bench_table(result: dict) -> str:
    from drake_manifold.bench import format_table

    return format_table(result)


def _push_table(result: dict) -> str:
    from drake_manifold.humanoid.experiment import format_push_table

    return format_push_table(result)


#: Each table's name and how its run's JSON becomes the printed table.
TABLES: dict[str, Callable[[dict], str]] = {"bench": _bench_table, "walk-push": _push_table}


def machine_line(result: dict) -> str:
    """The run's machine load as the bench prints it, or a note that the file has none."""
    load = (
        result.get("machine", {}).get("load") if isinstance(result.get("machine"), dict) else None
    )
    return format_machine_load(load) if load else "machine: load not recorded in this file"


def section(text: str, name: str) -> re.Match:
    """The ``name`` table of a results document: group 2 of the match is the fenced text
    between its markers. Exits with a one-line message when the markers are missing."""
    key = re.escape(name)
    pattern = rf"(<!-- results:{key} -->\n```\n)(.*?)(```\n<!-- /results:{key} -->)"
    match = re.search(pattern, text, flags=re.S)
    if match is None:
        raise SystemExit(
            f"results.py: {RESULTS.name} has no table between the results:{name} markers"
        )
    return match


def update(text: str, name: str, table: str) -> str:
    """``text`` with the ``name`` table replaced by ``table`` (fenced, between its markers)."""
    match = section(text, name)
    return text[: match.start(2)] + table.rstrip("\n") + "\n" + text[match.end(2) :]


def first_difference(old: str, new: str) -> str | None:
    """The first line where two tables differ, as ``line N: 'old' != 'new'``; None if equal."""
    a, b = old.rstrip("\n").splitlines(), new.rstrip("\n").splitlines()
    for k in range(max(len(a), len(b))):
        x = a[k] if k < len(a) else "<missing>"
        y = b[k] if k < len(b) else "<missing>"
        if x != y:
            return f"line {k + 1}: {x!r} != {y!r}"
    return None


def _pairs(values: list[str]) -> list[tuple[str, Path]]:
    pairs = []
    for value in values:
        name, sep, file = value.partition("=")
        if not sep or name not in TABLES or not file:
            raise SystemExit(
                f"results.py: expected NAME=FILE with NAME in {sorted(TABLES)}, got {value!r}"
            )
        pairs.append((name, Path(file)))
    return pairs


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    mode = parser.add_mutually_exclusive_group(required=True)
    mode.add_argument("--check", nargs="+", metavar="NAME=FILE", help="compare the tables")
    mode.add_argument("--write", nargs="+", metavar="NAME=FILE", help="rewrite the tables")
    parser.add_argument("--results", type=Path, default=RESULTS, help="the results document")
    args = parser.parse_args(argv)
    text = args.results.read_text(encoding="utf-8")
    new_text, differing = text, []
    for name, file in _pairs(args.check or args.write):
        result = read_json_object(file, f"{name} run's results")
        table = TABLES[name](result)
        print(f"{name} ({file}): {machine_line(result)}")
        difference = first_difference(section(new_text, name).group(2), table)
        if difference:
            differing.append(f"{name}: {difference}")
        new_text = update(new_text, name, table)
    if args.write:
        if new_text != text:
            write_atomic_bytes(args.results, new_text.encode("utf-8"))
        print(f"wrote {args.results}" if new_text != text else f"{args.results} unchanged")
        return 0
    for line in differing:
        print(f"differs: {line}")
    return 1 if differing else 0


if __name__ == "__main__":
    raise SystemExit(run_tool(main))
