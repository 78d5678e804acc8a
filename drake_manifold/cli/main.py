"""The ``drake-manifold`` command line: a thin layer over the library.

Every subcommand has ``--help``; those that draw random numbers take ``--seed``; long
work shows progress bars on stderr. Each command group is a module of this package
(``walk``, ``walks``, ``arm``, ``humanoid``, ``view``, ``bench``, and ``skill`` for the
commands on any skill); ``_common`` holds what they share.
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings
from pathlib import Path

from drake_manifold.cli import arm, bench, humanoid, skill, view, walk, walks
from drake_manifold.cli._common import Parser, output_file, run_command

#: The exit status of a command stopped by Ctrl-C (128 + SIGINT, as a shell reports it).
INTERRUPTED = 130
#: Options whose value may start with a minus sign (``walk --to -0.3,0``: a goal behind the
#: robot), which argparse would otherwise read as an option of its own.
SIGNED_VALUE_OPTIONS = ("--to",)


def main(argv: list[str] | None = None) -> int:
    """Run ``drake-manifold ARGV``: the exit status (0 done, 1 refused or failed a bar,
    2 a usage error or no command, 130 stopped by Ctrl-C: one line on stderr says so and
    where the partial results are, no traceback)."""
    args, before = None, {}
    try:
        parser = build_parser()
        args = parser.parse_args(joined_signed_values(sys.argv[1:] if argv is None else argv))
        if not hasattr(args, "run"):
            parser.print_help()
            return 2
        before = file_states(output_files(parser, args))
        with warnings.catch_warnings():
            warnings.simplefilter("default")
            warnings.showwarning = show_warning
            return run_command(args)
    except KeyboardInterrupt as exc:
        text = interrupted_text(exc, args, before)
        print(f"drake-manifold: interrupted; {text}", file=sys.stderr)
        return INTERRUPTED


def joined_signed_values(argv: list[str]) -> list[str]:
    """``argv`` with each option of :data:`SIGNED_VALUE_OPTIONS` followed by a value that
    starts with a minus sign and a digit joined to it (``--to -0.3,0`` -> ``--to=-0.3,0``)."""
    out: list[str] = []
    for arg in argv:
        value = arg[1:2]
        if (
            out
            and out[-1] in SIGNED_VALUE_OPTIONS
            and arg.startswith("-")
            and (value.isdigit() or value == ".")
        ):
            out[-1] = f"{out[-1]}={arg}"
        else:
            out.append(arg)
    return out


def show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """A library warning on the command line: one line, ``drake-manifold: warning: ...``
    (the message says what to do; the source line of the library that raised it does not)."""
    text = " ".join(str(message).split())
    print(f"drake-manifold: warning: {text} [{category.__name__}]", file=file or sys.stderr)


def interrupted_text(exc: KeyboardInterrupt, args, before: dict | None = None) -> str:
    """Where a stopped command's partial results are: the interruption's own message (a
    campaign names its folder and the seeds left), else the command's output folder, else
    which of its output files (``before``: :func:`file_states` at its start) it wrote."""
    if exc.args and str(exc.args[0]).strip():
        return str(exc.args[0]).strip()
    out = getattr(args, "out", None)
    if out is not None:
        return f"partial results, if any, are in {out}: each file is written whole or not at all"
    if not before:
        return "partial results: none (the command was given no output file)"
    after = file_states({option: path for option, (path, _) in before.items()})
    wrote = [f"{path} ({option})" for option, (path, state) in after.items()
             if state is not None and state != before[option][1]]  # fmt: skip
    if not wrote:
        files = ", ".join(
            f"{option} {path}" for option, (path, _) in before.items() if option[0] == "-"
        )
        return f"partial results: none, no output file was written ({files})"
    return f"partial results: wrote {', '.join(wrote)}, each whole; no other output file"


def output_files(parser: argparse.ArgumentParser, args) -> dict[str, Path]:
    """The output files given to the parsed command (``{option: path}``): its options of
    type ``output_file`` (and the planned paths a JSON report writes beside it, ``.npz``),
    or the files its own ``outputs(args)`` default names (the default walk's)."""
    if callable(getattr(args, "outputs", None)):
        return dict(args.outputs(args))
    command = _parsed_command(parser, args)
    files: dict[str, Path] = {}
    for action in command._actions if command is not None else ():
        path = getattr(args, action.dest, None)
        if action.type is output_file and path is not None and action.option_strings:
            option = action.option_strings[-1]
            files[option] = Path(path)
            if Path(path).suffix == ".json":
                files[f"the paths of {option}"] = Path(path).with_suffix(".npz")
    return files


def _parsed_command(parser: argparse.ArgumentParser, args):
    """The (sub)command parser that parsed ``args``: the one whose ``run`` default is
    ``args.run`` and whose options are all in ``args``."""
    given = vars(args)
    for action in parser._actions:
        for sub in getattr(action, "choices", None) or ():
            child = action.choices[sub] if isinstance(action.choices, dict) else None
            if not isinstance(child, argparse.ArgumentParser):
                continue
            found = _parsed_command(child, args)
            if found is not None:
                return found
    dests = [a.dest for a in parser._actions if a.dest != argparse.SUPPRESS]
    if parser.get_default("run") is given.get("run") and all(d in given for d in dests):
        return parser
    return None


def file_states(files: dict[str, Path]) -> dict[str, tuple[Path, tuple | None]]:
    """``{option: (path, (size, mtime_ns) or None when absent)}`` of ``files``."""
    states = {}
    for option, path in files.items():
        try:
            stat = os.stat(path)
            states[option] = (path, (stat.st_size, stat.st_mtime_ns))
        except OSError:
            states[option] = (path, None)
    return states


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
