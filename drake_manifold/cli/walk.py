"""``drake-manifold walk``: one random (or steered) walk of the KHR-1HV as a Drake diagram.

The walk itself is ``drake_manifold.humanoid.sim.walk``; it is called through that module
object (``walk.run_walk``, ``walk.run_default_walk``) so that a caller may replace them.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from drake_manifold import InputError
from drake_manifold.cli._common import (
    add_quiet,
    add_seed,
    add_sim,
    output_file,
    print_json,
)
from drake_manifold.utils import check_output_file

#: The keys of a walk summary the command prints (those the summary has).
WALK_SUMMARY_KEYS = [
    "steps_completed",
    "fell",
    "foothold_error_max_m",
    "max_torso_tilt_deg",
    "real_time_factor",
    "planning_time_median_s",
    "pushes",
    "replan_count",
    "replan_time_median_s",
    "goal",
    "footholds_planned",
    "error",
    "machine",
    "html",
    "json",
]

#: What each kind of written file is, for the ``wrote`` lines.
FILE_KINDS = {
    "html": "the Meshcat recording: open it in a browser",
    "json": "the walk summary",
}


def add_commands(commands) -> None:
    """Register ``walk`` on the top-level subparsers."""
    from drake_manifold.humanoid.planning import PHASE_MODELS

    walk = commands.add_parser(
        "walk",
        help="random walk of the KHR-1HV as a Drake diagram (the main job)",
        description="Simulate a walk planned on the shipped learnt manifolds. With no options: "
        "a short default walk writing walk.html and walk.json to the current folder.",
    )
    walk.add_argument("--steps", type=int, default=None, help="number of random steps")
    walk.add_argument("--meshcat", action="store_true", help="live Meshcat server (prints URL)")
    walk.add_argument(
        "--html", type=output_file, default=None, help="write a self-contained recording"
    )
    walk.add_argument(
        "--json", type=output_file, default=None, help="write the walk summary (JSON)"
    )
    add_steering(walk)
    walk.add_argument(
        "--phase-model",
        choices=PHASE_MODELS,
        default="chart",
        help="how each phase's via points are placed: 'chart' (default), the phase's "
        "sensitivity chart; 'anchors', transported from the learnt manifold's demo anchors",
    )
    add_sim(walk)
    add_seed(walk)
    add_quiet(walk)
    walk.set_defaults(run=run)


def add_steering(walk: argparse.ArgumentParser) -> None:
    """The walk's pushes, reactive re-planning, goal and footstep-file options."""
    walk.add_argument(
        "--push",
        action="append",
        default=[],
        metavar="T:FX,FY,FZ[:DURATION]",
        help="a torso push at T s with force (FX, FY, FZ) N (world), 0.1 s unless given; "
        "repeatable",
    )
    walk.add_argument("--pushes", type=int, default=0, help="number of random pushes (--seed)")
    walk.add_argument(
        "--push-impulse", type=float, default=None, help="impulse of each random push (N s)"
    )
    walk.add_argument(
        "--reactive",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="re-plan within a step from the measured state (default off)",
    )
    goal = walk.add_mutually_exclusive_group()
    goal.add_argument("--to", default=None, metavar="X,Y", help="walk to this goal (m, world)")
    goal.add_argument(
        "--footsteps", type=Path, default=None, help="walk the footholds of a CSV or JSON file"
    )
    walk.add_argument(
        "--max-steps", type=int, default=None, help="step budget of --to (default 40)"
    )


def walk_options(args) -> dict:
    """run_walk keywords from the steering options (checked before any simulation)."""
    from drake_manifold.humanoid.sim import walk

    options: dict = {"pushes": walk.parse_pushes(args.push)}
    if args.pushes or args.push_impulse is not None:
        options["random_pushes"] = walk.check_random_pushes(args.pushes, args.push_impulse)
    if args.reactive is not None:
        options["reactive"] = args.reactive
    if args.to is not None:
        options["goal"] = walk.parse_xy(args.to, "--to")
    if args.max_steps is not None:
        if args.to is None:
            raise InputError("--max-steps is the step budget of --to X,Y")
        options["max_steps"] = args.max_steps
    if args.footsteps is not None:
        options["footsteps_file"] = args.footsteps
    return options


def run(args) -> int:
    """``walk``: exit 0 for a finished walk, 1 when the robot fell or the walk stopped."""
    from drake_manifold.humanoid import WalkScenario
    from drake_manifold.humanoid.sim import walk

    options = walk_options(args)
    planner = None
    if args.phase_model != "chart":
        from drake_manifold.humanoid import StepPlanner

        planner = StepPlanner.default(phase_model=args.phase_model)
    steered = bool(options["pushes"]) or len(options) > 1 or planner is not None or bool(args.sim)
    default_walk = args.steps is None and not (args.meshcat or args.html or args.json or steered)
    # Refuse a bad output before simulating: nothing is lost, and the user fixes one path.
    if default_walk:
        check_output_file(Path(walk.DEFAULT_HTML), "--html")
        check_output_file(Path(walk.DEFAULT_JSON), "--json")
    for option, path in (("--html", args.html), ("--json", args.json)):
        if path is not None:
            check_output_file(path, option)
    if default_walk:
        summary = walk.run_default_walk(".", progress=not args.no_progress)
    else:
        scenario = WalkScenario(
            steps=walk.DEFAULT_STEPS if args.steps is None else args.steps,
            seed=args.seed,
            html=args.html,
            json_path=args.json,
            sim=args.sim,
            **options,
        )
        summary = walk.run_walk(
            scenario, meshcat=args.meshcat, planner=planner, progress=not args.no_progress
        )
    print_json(summary, WALK_SUMMARY_KEYS)
    print_files(summary.get("files", {}))
    if summary.get("error"):
        print(f"drake-manifold: walk stopped: {summary['error']}", file=sys.stderr)
    return 1 if summary.get("fell") or summary.get("error") else 0


def print_files(files: dict) -> None:
    """A ``wrote PATH (what it is)`` line per file of a walk summary's ``files``."""
    for kind, path in files.items():
        print(f"wrote {Path(path).resolve()} ({FILE_KINDS.get(kind, kind)})")
