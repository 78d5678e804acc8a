"""Running a script of ``tools/`` as the command line runs a command: the library's own
errors (bad input, unreadable files, an optimiser that failed) end it with one line on
stderr naming the script, not a traceback (docs/DESIGN.md §8)."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

from drake_manifold.errors import DrakeManifoldError

__all__ = ["run_tool"]


def run_tool(main: Callable[[], int | None]) -> int:
    """The exit status of ``main()`` (None: 0), or 1 after printing ``<script>: error:
    <message>`` when it raises a :class:`~drake_manifold.errors.DrakeManifoldError`."""
    try:
        return int(main() or 0)
    except DrakeManifoldError as exc:
        print(f"{Path(sys.argv[0]).name}: error: {exc}", file=sys.stderr)
        return 1
