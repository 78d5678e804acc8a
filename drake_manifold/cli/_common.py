"""What every command group of the command line shares: the parser and its help format, the
common options (``--seed``, ``--workers``, ``--no-progress``, ``--sim``), output-file checks,
JSON printing and the clean handling of the library's errors.

Library imports that pull in the simulation or Meshcat stay inside the functions, so that
importing the command line (``drake_manifold.cli.version_text``) stays light.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from drake_manifold import DrakeManifoldError, InputError
from drake_manifold.utils import non_negative_int, positive_int


def run_command(args: argparse.Namespace) -> int:
    """Run a parsed command: its exit status, or 1 with a one-line message on stderr when the
    library refuses the input or a file (no traceback)."""
    try:
        return int(args.run(args) or 0)
    except (DrakeManifoldError, OSError) as exc:
        print(f"drake-manifold: error: {exc}", file=sys.stderr)
        return 1


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows each option's default, except where there is none (None, a flag's False) or
    the help text already says it."""

    def _get_help_string(self, action):
        if action.default is None or action.default is False or "default" in (action.help or ""):
            return action.help
        return super()._get_help_string(action)


class Parser(argparse.ArgumentParser):
    """Every (sub)command's parser shows the defaults in its help and takes options only by
    their full names (``--step`` is not ``--steps``: an abbreviation could silently become
    another option when options are added)."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def parse_known_args(self, args=None, namespace=None):
        """As argparse's, but a subcommand refuses an unknown option itself, so that the
        error shows that subcommand's usage (argparse leaves it to the top-level parser,
        whose usage does not name the subcommand's options)."""
        namespace, extras = super().parse_known_args(args, namespace)
        if extras and self.is_subcommand:
            self.error(f"unrecognized arguments: {' '.join(extras)}")
        return namespace, extras

    #: True for every parser made by ``add_parser`` (the top-level parser sets it False).
    is_subcommand = True


def output_file(value: str) -> Path:
    """An output file's path (``--html``, ``--json``, ...). Every command follows one rule:
    a missing parent folder is created when the file is written (atomically); a parent that
    is a file, or a place that cannot be written, is refused by ``check_output_file`` before
    the work starts, naming the option."""
    if not value.strip():
        raise argparse.ArgumentTypeError("an empty path; give a file name")
    return Path(value)


def add_seed(
    parser: argparse.ArgumentParser, default: int = 0, what: str = "random seed", why: str = ""
) -> None:
    """``--seed``: 0 by default; a command with another default says why (``why``)."""
    parser.add_argument(
        "--seed",
        type=non_negative_int,
        default=default,
        help=f"{what}, an integer >= 0 (default {default}{why})",
    )


def add_query_counts(parser: argparse.ArgumentParser) -> None:
    """``--trials``, ``--trajectories`` and ``--n-via`` of an evaluation-protocol command."""
    parser.add_argument(
        "--trials",
        type=int,
        default=10,
        help="trials: each --trajectories interpolation and extrapolation queries (new goals "
        "per trial); the report's RMSE is the mean and std over trials",
    )
    parser.add_argument("--trajectories", type=int, default=50, help="queries per trial and kind")
    parser.add_argument("--n-via", type=int, default=30, help="via points per path")


def add_workers(parser: argparse.ArgumentParser, text: str = "parallel joblib workers") -> None:
    parser.add_argument(
        "--workers", type=positive_int, default=1, help=f"{text} (default 1: serial)"
    )


def add_quiet(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--no-progress", action="store_true", help="hide progress bars")


def add_sim(parser: argparse.ArgumentParser) -> None:
    """``--sim PRESET``: the simulation settings of a walk (None: the library's default)."""
    from drake_manifold.humanoid.sim import SIMULATION_PRESETS

    parser.add_argument(
        "--sim",
        choices=list(SIMULATION_PRESETS),
        default=None,
        help="simulation settings: default (10 ms steps), fine (the former 4 ms) or legacy "
        "(the first walks' 1 ms)",
    )


def own_help(parser: argparse.ArgumentParser) -> None:
    """A command group given no subcommand prints its own help, not the top-level one."""

    def show(_args) -> int:
        parser.print_help()
        return 2

    parser.set_defaults(run=show)


#: The keys of an evaluation-protocol report (arm or any skill) that the CLI prints.
PROTOCOL_REPORT_KEYS = [
    "interp_rmse_mean",
    "interp_rmse_std",
    "extrap_rmse_mean",
    "extrap_rmse_std",
    "planner_time_median_s",
    "optimiser_time_median_s",
    "speedup_median",
    "interp_not_converged",
    "extrap_not_converged",
    "unscored_queries",
]


def report_files(json_path: Path | None, option: str) -> dict[str, Path | None]:
    """A report's two files (the JSON at ``json_path`` and its planned paths beside it,
    ``<stem>.npz``), labelled for ``check_distinct_files`` by the ``option`` naming it."""
    if json_path is not None and Path(json_path).suffix.lower() == ".npz":
        raise InputError(
            f"{option} {json_path} names the report's JSON; give a .json name (the planned "
            "paths are written beside it as <name>.npz)"
        )
    npz = None if json_path is None else Path(json_path).with_suffix(".npz")
    return {option: json_path, f"the paths of {option}": npz}


def check_report_paths_free(json_path: Path | None, option: str) -> None:
    """Refuse a report ``json_path`` whose paths file (``<stem>.npz`` beside it) exists and
    is not an earlier report's planned paths (a demo set, a manifold, a file of the user's):
    writing the report would replace it. Reads the existing file's kind only."""
    from drake_manifold import DataFileError, InputError
    from drake_manifold.evaluation import PLANNED_PATHS_KIND, PLANNED_PATHS_VERSION
    from drake_manifold.io import load_npz

    npz = None if json_path is None else Path(json_path).with_suffix(".npz")
    if npz is None or not npz.exists():
        return
    try:
        load_npz(npz, PLANNED_PATHS_KIND, PLANNED_PATHS_VERSION)
    except DataFileError as exc:
        raise InputError(
            f"{option} {json_path} would overwrite {npz}, which is not a report's planned "
            f"paths ({exc}); give {option} another name"
        ) from exc


def check_grid_size(grid: int, task_dim: int, option: str = "--grid") -> None:
    """Refuse ``option`` (points per task axis) below 2, or so large that the grid's
    ``grid ** task_dim`` goals alone would pass the result-size limit (counted in Python
    integers: no overflow, no huge array), before any demo is solved."""
    from drake_manifold import InputError
    from drake_manifold.utils import check_result_size

    if grid < 2:
        raise InputError(f"{option} must be >= 2, got {grid}")
    check_result_size((grid**task_dim, task_dim), f"{option} {grid}: a task grid")


def bounded_int(low: int, high: int, why: str):
    """``argparse`` type of an integer in ``low..high``; the refusal says ``why`` the bound."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from exc
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(
                f"must be an integer from {low} to {high} ({why}), got {text}"
            )
        return value

    parse.__name__ = "integer"
    return parse


def tolerance(text: str) -> float:
    """``argparse`` type of a tolerance: a finite number >= 0 (no NaN, no infinity)."""
    import math

    try:
        value = float(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from exc
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text}")
    return value


def write_protocol_report(report: dict, paths: dict, json_path: Path) -> int:
    """Write an evaluation-protocol report and its paths, print its headline numbers."""
    from drake_manifold.evaluation import write_report

    written, npz = write_report(report, paths, json_path)
    print_json(report, PROTOCOL_REPORT_KEYS)
    print(f"wrote {written} and {npz}")
    return 0


def print_json(payload: dict, keys: list[str]) -> None:
    """Print the given keys of ``payload`` (those it has, in this order) as strict JSON."""
    print(dumps({k: payload[k] for k in keys if k in payload}))


def dumps(payload) -> str:
    """Strict JSON (NaN and inf as null), indented by two."""
    from drake_manifold.io import dumps_strict

    return dumps_strict(payload, indent=2)


def print_wrote(paths) -> None:
    """One ``wrote PATH`` line per written file."""
    for path in paths:
        print(f"wrote {path}")
