"""``drake-manifold walk``: one random (or steered) walk of the KHR-1HV as a Drake diagram.

The walk itself is ``drake_manifold.humanoid.sim.walk``; it is called through that module
object (``walk.run_walk``, ``walk.run_default_walk``) so that a caller may replace them.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from drake_manifold import InputError
from drake_manifold.cli._common import (
    add_quiet,
    add_seed,
    add_sim,
    dumps,
    output_file,
)
from drake_manifold.utils import check_distinct_files, check_output_file, positive_int

#: What each kind of written file is, for the ``wrote`` line.
FILE_KINDS = {"html": "recording: open it in a browser", "json": "summary"}


def add_commands(commands) -> None:
    """Register ``walk`` on the top-level subparsers."""
    from drake_manifold.humanoid.planning import PHASE_MODELS
    from drake_manifold.humanoid.sim import (
        DEFAULT_HTML,
        DEFAULT_JSON,
        DEFAULT_MIN_STEP_M,
        DEFAULT_STEPS,
        MAX_WALK_STEPS,
    )

    walk = commands.add_parser(
        "walk",
        help="random walk of the KHR-1HV as a Drake diagram (the main job)",
        description="Simulate a walk planned on the shipped learnt manifolds; --seed chooses "
        f"the random footsteps. With no --steps, --html, --json, --meshcat or steering option: "
        f"the default walk ({DEFAULT_STEPS} steps forward), writing {DEFAULT_HTML} and "
        f"{DEFAULT_JSON} to the current folder. Prints what happened in one line and where "
        "the files are (--print-json: the whole summary). Exit 1 when the robot fell or the "
        "walk stopped.",
    )
    walk.add_argument(
        "--steps",
        type=positive_int,
        default=None,
        help=f"number of random steps (default {DEFAULT_STEPS}), at most "
        f"{MAX_WALK_STEPS}; not with --to or --footsteps (they give the steps)",
    )
    walk.add_argument(
        "--min-step",
        type=float,
        default=None,
        metavar="M",
        help=f"least forward step of the random steps (m; default {DEFAULT_MIN_STEP_M} "
        "without --steps, as the default walk; 0 with --steps, the steps 'walks' draws)",
    )
    walk.add_argument(
        "--wander",
        action="store_true",
        help="random steps both ways over the whole learnt range, half of them its longest "
        "forward or backward step (default: forward steps); not with --min-step",
    )
    walk.add_argument("--meshcat", action="store_true", help="live Meshcat server (prints URL)")
    walk.add_argument(
        "--html", type=output_file, default=None, help="write a self-contained recording"
    )
    walk.add_argument(
        "--json", type=output_file, default=None, help="write the walk summary (JSON)"
    )
    walk.add_argument(
        "--figure",
        type=output_file,
        default=None,
        help="draw the walked path from above, with the footprints (PNG)",
    )
    walk.add_argument(
        "--print-json",
        action="store_true",
        help="print the walk's summary as JSON instead of its one-line account",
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
    walk.set_defaults(run=run, outputs=output_files)


def add_steering(walk: argparse.ArgumentParser) -> None:
    """The walk's pushes, reactive re-planning, goal and footstep-file options (their help
    gives the library's bounds)."""
    from drake_manifold.humanoid.sim import MAX_PUSH_IMPULSE_NS, MAX_PUSHES, MAX_WALK_STEPS

    walk.add_argument(
        "--push",
        action="append",
        default=[],
        metavar="T:FX,FY,FZ[:DURATION]",
        help="a torso push at T s with force (FX, FY, FZ) N (world), 0.1 s unless given; "
        "it lasts at least one simulation step (10 ms unless --sim says otherwise) and ends by the "
        "walk's end; repeatable",
    )
    walk.add_argument(
        "--pushes",
        type=int,
        default=0,
        help=f"number of random pushes (--seed; at most {MAX_PUSHES})",
    )
    walk.add_argument(
        "--push-impulse",
        type=float,
        default=None,
        help=f"impulse of each random push (N s; at most {MAX_PUSH_IMPULSE_NS:.1f}, "
        "10 m/s on the robot's mass)",
    )
    walk.add_argument(
        "--reactive",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="re-plan within a step from the measured state (default off)",
    )
    goal = walk.add_mutually_exclusive_group()
    goal.add_argument(
        "--to",
        default=None,
        metavar="X,Y[,HEADING_DEG]",
        help="walk to this goal (m, world) and end facing HEADING_DEG (degrees, world; 0 faces "
        "+x as the robot starts, the default)",
    )
    goal.add_argument(
        "--footsteps",
        type=Path,
        default=None,
        help="walk the footholds of a CSV (x,y[,stance][,heading_deg]) or JSON file ([x, y], "
        "[x, y, heading_deg] or {target, stance, heading_deg}); headings in degrees, world",
    )
    walk.add_argument(
        "--max-steps",
        type=int,
        default=None,
        help=f"step budget of --to (default 40; at most {MAX_WALK_STEPS})",
    )


def walk_options(args) -> dict:
    """run_walk keywords from the steering options (checked before any simulation)."""
    from drake_manifold.humanoid.sim import walk

    shaping = ("--steps", args.steps), ("--min-step", args.min_step), ("--wander", args.wander)
    for option, value in shaping:
        given = "--to" if args.to is not None else "--footsteps" if args.footsteps else None
        if value not in (None, False) and given is not None:
            raise InputError(
                f"{option} shapes random steps; {given} gives the walk's own steps: drop one"
            )
    options: dict = {"pushes": walk.parse_pushes(args.push)}
    if args.pushes or args.push_impulse is not None:
        options["random_pushes"] = walk.check_random_pushes(args.pushes, args.push_impulse)
    if args.reactive is not None:
        options["reactive"] = args.reactive
    if args.to is not None:
        options["goal"], heading = parse_goal(args.to)
        if heading is not None:
            options["goal_heading_deg"] = heading
    if args.max_steps is not None:
        if args.to is None:
            raise InputError("--max-steps is the step budget of --to X,Y")
        options["max_steps"] = args.max_steps
    if args.footsteps is not None:
        options["footsteps_file"] = args.footsteps
    return options


def parse_goal(text: str) -> tuple[list[float], float | None]:
    """``"X,Y[,HEADING_DEG]"`` as ``([x, y], heading_deg or None)``, finite floats (m, m,
    degrees); an :class:`InputError` naming ``--to`` otherwise."""
    parts = str(text).split(",")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) not in (2, 3) or not all(math.isfinite(v) for v in values):
        raise InputError(
            f"--to expects X,Y in metres and optionally HEADING_DEG in degrees (e.g. 0.3,0.05 "
            f"or 0.3,0.1,30), got {text!r}"
        )
    return values[:2], (values[2] if len(values) == 3 else None)


def is_default_walk(args, options: dict) -> bool:
    """Whether ``args`` ask for the default walk (no option that shapes or steers the walk
    or names an output; ``options``: :func:`walk_options`)."""
    steered = bool(options["pushes"]) or len(options) > 1 or args.phase_model != "chart"
    steered = steered or bool(args.sim) or args.min_step is not None or args.wander
    named = args.html or args.json or args.figure
    return args.steps is None and not (args.meshcat or named or steered)


def output_files(args) -> dict[str, Path]:
    """The files this walk writes, ``{option: path}`` (the default walk's three files, named
    by their options), for the interruption's message."""
    from drake_manifold.humanoid.sim import walk

    try:
        default_walk = is_default_walk(args, walk_options(args))
    except InputError:
        default_walk = False
    if default_walk:
        return {
            "--html": Path(walk.DEFAULT_HTML),
            "--json": Path(walk.DEFAULT_JSON),
            "--figure": Path(walk.DEFAULT_FIGURE),
        }
    chosen = (("--html", args.html), ("--json", args.json), ("--figure", args.figure))
    return {option: path for option, path in chosen if path is not None}


def run(args) -> int:
    """``walk``: exit 0 for a finished walk, 1 when the robot fell or the walk stopped."""
    from drake_manifold.humanoid import WalkScenario
    from drake_manifold.humanoid.sim import walk

    options = walk_options(args)
    planner = None
    if args.phase_model != "chart":
        from drake_manifold.humanoid import StepPlanner

        planner = StepPlanner.default(phase_model=args.phase_model)
    default_walk = is_default_walk(args, options)
    # Refuse a bad output before simulating: nothing is lost, and the user fixes one path.
    if default_walk:
        check_output_file(Path(walk.DEFAULT_HTML), "--html")
        check_output_file(Path(walk.DEFAULT_JSON), "--json")
        check_output_file(Path(walk.DEFAULT_FIGURE), "--figure")
    outputs = {"--html": args.html, "--json": args.json, "--figure": args.figure}
    for option, path in outputs.items():
        if path is not None:
            check_output_file(path, option)
    if args.figure is not None:
        from drake_manifold.visualization.figures import check_figure_file

        check_figure_file(args.figure, "--figure")
    check_distinct_files(outputs, {"--footsteps": args.footsteps})
    if default_walk:
        summary = walk.run_default_walk(".", progress=not args.no_progress, seed=args.seed)
    else:
        min_step = args.min_step
        if min_step is None:  # the default walk's forward steps: no other walk has them
            random = args.to is None and args.footsteps is None
            default = random and args.steps is None and not args.wander
            min_step = walk.DEFAULT_MIN_STEP_M if default else 0.0
        scenario = WalkScenario(
            steps=walk.DEFAULT_STEPS if args.steps is None else args.steps,
            seed=args.seed,
            wander=args.wander,
            min_step=min_step,
            html=args.html,
            json_path=args.json,
            sim=args.sim,
            **options,
        )
        summary = walk.run_walk(
            scenario,
            meshcat=args.meshcat,
            planner=planner,
            progress=not args.no_progress,
            figure=args.figure,
        )
    if args.print_json:
        print(dumps(summary))
    else:
        print(walk_line(summary))
        print(files_line(summary.get("files", {})))
    if summary.get("error"):
        print(f"drake-manifold: walk stopped: {summary['error']}", file=sys.stderr)
    return 1 if summary.get("fell") or summary.get("error") else 0


def walk_line(summary: dict) -> str:
    """What happened, in one line: ``walk (seed 0): 6 of 6 steps, no fall, footholds within
    0.77 mm, 2.4x real time`` (then the goal, the pushes and re-plans where there were)."""
    seed = summary.get("seed")
    head = "walk" if seed is None else f"walk (seed {seed})"
    done, asked = summary.get("steps_completed", 0), summary.get("steps_requested")
    parts = [f"{done} steps" if asked in (None, done) else f"{done} of {asked} steps"]
    if summary.get("fell"):
        when = summary.get("fall_time_s")
        reason = summary.get("fall_reason")
        parts.append(
            "FELL" + (f" at {when:.2f} s" if when is not None else "")
            + (f" ({reason})" if reason else "")
        )  # fmt: skip
    else:
        parts.append("no fall")
    error = summary.get("foothold_error_max_m")
    if error is not None and error == error:  # NaN: no step was completed
        parts.append(f"footholds within {error * 1e3:.2f} mm")
    rtf = summary.get("real_time_factor")
    if rtf is not None and rtf == rtf:
        parts.append(f"{rtf:.1f}x real time")
    goal = summary.get("goal")
    if isinstance(goal, dict) and goal.get("error_m") is not None:
        parts.append(f"{goal['error_m'] * 1e3:.2f} mm from the goal")
        if goal.get("heading_error_deg") is not None:
            parts.append(f"{goal['heading_error_deg']:.2f} deg off its heading")
    if summary.get("pushes"):
        parts.append(f"{len(summary['pushes'])} push(es)")
    if summary.get("replan_count"):
        parts.append(f"{summary['replan_count']} re-plans")
    if summary.get("error"):
        parts.append("stopped (see below)")
    return f"{head}: " + ", ".join(parts)


def files_line(files: dict) -> str:
    """Where the files are: ``wrote walk.html (recording), walk.json (summary)``, or that
    none was written and how to ask for them."""
    if not files:
        return "no files written (use --json F / --html F)"
    return "wrote " + ", ".join(
        f"{Path(path)} ({FILE_KINDS.get(kind, kind)})" for kind, path in files.items()
    )
