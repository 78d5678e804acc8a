"""The ``drake-manifold`` command line: a thin layer over the library.

Every subcommand has ``--help``; those that draw random numbers take ``--seed``; long
work shows progress bars on stderr. Each command group is a module of this package
(``walk``, ``walks``, ``arm``, ``humanoid``, ``view``, ``bench``, and ``skill`` for the
commands on any skill); ``_common`` holds what they share.
"""

from __future__ import annotations

import argparse
import sys
import warnings

from drake_manifold.cli import arm, bench, humanoid, skill, view, walk, walks
from drake_manifold.cli._common import Parser, run_command

#: The exit status of a command stopped by Ctrl-C (128 + SIGINT, as a shell reports it).
INTERRUPTED = 130


def main(argv: list[str] | None = None) -> int:
    """Run ``drake-manifold ARGV``: the exit status (0 done, 1 refused or failed a bar,
    2 a usage error or no command, 130 stopped by Ctrl-C: one line on stderr says so and
    where the partial results are, no traceback)."""
    args = None
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if not hasattr(args, "run"):
            parser.print_help()
            return 2
        with warnings.catch_warnings():
            warnings.simplefilter("default")
            warnings.showwarning = show_warning
            return run_command(args)
    except KeyboardInterrupt as exc:
        print(f"drake-manifold: interrupted; {interrupted_text(exc, args)}", file=sys.stderr)
        return INTERRUPTED


def show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """A library warning on the command line: one line, ``drake-manifold: warning: ...``
    (the message says what to do; the source line of the library that raised it does not)."""
    text = " ".join(str(message).split())
    print(f"drake-manifold: warning: {text} [{category.__name__}]", file=file or sys.stderr)


def interrupted_text(exc: KeyboardInterrupt, args) -> str:
    """Where a stopped command's partial results are: the interruption's own message (a
    campaign names its folder and the seeds left), else the command's output folder."""
    if exc.args and str(exc.args[0]).strip():
        return str(exc.args[0]).strip()
    out = getattr(args, "out", None)
    where = f" in {out}" if out is not None else ""
    return f"partial results, if any, are{where}: each file is written whole or not at all"


def version_text() -> str:
    """``drake-manifold X (drake Y, Python Z)``: the package's and Drake's versions."""
    from drake_manifold.io import software_versions

    v = software_versions()
    return f"drake-manifold {v['drake_manifold']} (drake {v['drake']}, Python {v['python']})"


def build_parser() -> argparse.ArgumentParser:
    """The parser of every command, in the order ``--help`` lists them."""
    parser = Parser(
        prog="drake-manifold",
        description="Learn skill manifolds from optimal Drake demos and plan geodesics on them.",
    )
    parser.is_subcommand = False
    parser.add_argument("--version", action="version", version=version_text())
    commands = parser.add_subparsers(title="commands")
    for group in (walk, walks, arm, humanoid, view, bench, skill):
        group.add_commands(commands)
    return parser


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
