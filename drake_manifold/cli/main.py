"""The ``drake-manifold`` command line: a thin layer over the library.

Every subcommand has ``--help``; those that draw random numbers take ``--seed``; long
work shows progress bars on stderr.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

from drake_manifold.errors import DrakeManifoldError
from drake_manifold.errors import InputError as DrakeManifoldInputError
from drake_manifold.utils import validation as checks


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not hasattr(args, "run"):
        parser.print_help()
        return 2
    warnings.simplefilter("default")
    try:
        return int(args.run(args) or 0)
    except (DrakeManifoldError, OSError) as exc:
        print(f"drake-manifold: error: {exc}", file=sys.stderr)
        return 1


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows each option's default, except where there is none (None, a flag's False) or
    the help text already says it."""

    def _get_help_string(self, action):
        if action.default is None or action.default is False or "default" in (action.help or ""):
            return action.help
        return super()._get_help_string(action)


class _Parser(argparse.ArgumentParser):
    """Every (sub)command's parser shows the defaults in its help."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", _HelpFormatter)
        super().__init__(*args, **kwargs)


def version_text() -> str:
    """``drake-manifold X (drake Y, Python Z)``: the package's and Drake's versions."""
    from drake_manifold.io.provenance import software_versions

    v = software_versions()
    return f"drake-manifold {v['drake_manifold']} (drake {v['drake']}, Python {v['python']})"


def output_file(value: str) -> Path:
    """An ``--html``/``--json`` path: its folder must exist (a typo must not create one)."""
    path = Path(value)
    folder = path.parent
    if not folder.is_dir():
        raise argparse.ArgumentTypeError(f"folder {str(folder)!r} does not exist (create it first)")
    return path  # a folder or an unwritable place: checks.check_output_file, before the work


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="drake-manifold",
        description="Learn skill manifolds from optimal Drake demos and plan geodesics on them.",
    )
    parser.add_argument("--version", action="version", version=version_text())
    commands = parser.add_subparsers(title="commands")
    _add_walk(commands)
    _add_walks(commands)
    _add_arm(commands)
    _add_humanoid(commands)
    _add_view(commands)
    _add_bench(commands)
    _add_user_skill(commands)
    return parser


# --- shared pieces -----------------------------------------------------------------------
def _seed(parser: argparse.ArgumentParser, default: int = 0) -> None:
    parser.add_argument(
        "--seed",
        type=checks.non_negative_int,
        default=default,
        help=f"random seed, an integer >= 0 (default {default})",
    )


def _workers(parser: argparse.ArgumentParser, text: str = "parallel joblib workers") -> None:
    parser.add_argument(
        "--workers", type=checks.positive_int, default=1, help=f"{text} (default 1: serial)"
    )


def _own_help(parser: argparse.ArgumentParser) -> None:
    """A command group given no subcommand prints its own help, not the top-level one."""

    def show(_args) -> int:
        parser.print_help()
        return 2

    parser.set_defaults(run=show)


def _quiet(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--no-progress", action="store_true", help="hide progress bars")


#: The keys of an evaluation-protocol report (arm or any skill) that the CLI prints.
PROTOCOL_REPORT_KEYS = [
    "interp_rmse_mean",
    "interp_rmse_std",
    "extrap_rmse_mean",
    "extrap_rmse_std",
    "planner_time_median_s",
    "optimiser_time_median_s",
    "speedup_median",
]


def _write_protocol_report(report: dict, paths: dict, json_path: Path) -> int:
    """Write an evaluation-protocol report and its paths, print its headline numbers."""
    from drake_manifold.evaluation.protocol import write_report

    write_report(report, paths, json_path)
    _print_json(report, PROTOCOL_REPORT_KEYS)
    print(f"wrote {json_path} and {json_path.with_suffix('.npz')}")
    return 0


def _print_json(payload: dict, keys: list[str]) -> None:
    print(_dumps({k: payload[k] for k in keys if k in payload}))


def _dumps(payload) -> str:
    from drake_manifold.io.files import dumps_strict

    return dumps_strict(payload, indent=2)


# --- walk --------------------------------------------------------------------------------
def _add_walk(commands) -> None:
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
    _walk_steering(walk)
    walk.add_argument(
        "--phase-model",
        choices=("chart", "anchors"),
        default="chart",
        help="how each phase's via points are placed: 'chart' (default), the phase's "
        "sensitivity chart; 'anchors', transported from the learnt manifold's demo anchors",
    )
    _sim(walk)
    _seed(walk)
    _quiet(walk)
    walk.set_defaults(run=_walk)


def _walk_steering(walk) -> None:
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


def _walk_options(args) -> dict:
    """run_walk keywords from the steering options (checked before any simulation)."""
    from drake_manifold.errors import InputError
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


def _walk(args) -> int:
    from drake_manifold.humanoid.sim import walk

    options = _walk_options(args)
    if args.phase_model != "chart":
        from drake_manifold.humanoid.planning.step_planner import StepPlanner

        options["planner"] = StepPlanner.default(phase_model=args.phase_model)
    steered = bool(options["pushes"]) or len(options) > 1 or bool(args.sim)
    default_walk = args.steps is None and not (args.meshcat or args.html or args.json or steered)
    # Refuse a bad output before simulating: nothing is lost, and the user fixes one path.
    if default_walk:
        checks.check_output_file(Path(walk.DEFAULT_HTML), "--html")
        checks.check_output_file(Path(walk.DEFAULT_JSON), "--json")
    for option, path in (("--html", args.html), ("--json", args.json)):
        if path is not None:
            checks.check_output_file(path, option)
    if default_walk:
        summary = walk.run_default_walk(".", progress=not args.no_progress)
    else:
        summary = walk.run_walk(
            steps=walk.DEFAULT_STEPS if args.steps is None else args.steps,
            seed=args.seed,
            meshcat=args.meshcat,
            html=args.html,
            json_path=args.json,
            progress=not args.no_progress,
            **options,
            sim=args.sim,
        )
    _print_json(summary, WALK_SUMMARY_KEYS)
    _print_written(summary.get("files", {}))
    if summary.get("error"):
        print(f"drake-manifold: walk stopped: {summary['error']}", file=sys.stderr)
    return 1 if summary.get("fell") or summary.get("error") else 0


_FILE_KINDS = {
    "html": "the Meshcat recording: open it in a browser",
    "json": "the walk summary",
}


def _print_written(files: dict) -> None:
    for kind, path in files.items():
        print(f"wrote {Path(path).resolve()} ({_FILE_KINDS.get(kind, kind)})")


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


def _sim(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--sim",
        choices=["default", "legacy"],
        default=None,
        help="simulation settings: default (4 ms steps) or legacy (the first walks' 1 ms)",
    )


# --- walks -------------------------------------------------------------------------------
def _add_walks(commands) -> None:
    walks = commands.add_parser(
        "walks",
        help="a campaign of random walks, one per seed, in parallel, with statistics",
        description="Run one random walk per seed on joblib workers or a Dask cluster; write "
        "each walk's summary to OUT/walks/ as it finishes, then OUT/report.json (fall rate "
        "with its Wilson interval, foothold error, tilt and planning-time quantiles) and "
        "OUT/campaign.png. A re-run with the same --out skips the walks already done.",
    )
    walks.add_argument("--seeds", required=True, help="seeds: A-B, A,B,C or a mix (0-9,20)")
    walks.add_argument("--steps", type=int, default=20, help="random steps per walk (default 20)")
    where = walks.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=1, help="parallel joblib workers")
    where.add_argument(
        "--dask-scheduler", default=None, metavar="ADDRESS", help="Dask scheduler (tcp://host:8786)"
    )
    walks.add_argument("--out", type=Path, required=True, help="campaign folder")
    walks.add_argument(
        "--record",
        default="none",
        metavar="WHICH",
        help="HTML recordings of: none (default), fell, all, or a seed list (3,7-9)",
    )
    _sim(walks)
    _quiet(walks)
    walks.set_defaults(run=_walks)


def _walks(args) -> int:
    from drake_manifold.humanoid.sim.campaign import CampaignSettings, run_campaign

    report = run_campaign(
        args.seeds,
        args.out,
        CampaignSettings(steps=args.steps, sim=args.sim),
        workers=args.workers,
        dask_scheduler=args.dask_scheduler,
        record=args.record,
        show_progress=not args.no_progress,
    )
    keys = ["walks", "falls", "refused", "fall_rate", "fall_rate_ci95", "run", "files"]
    _print_json(report, keys)
    return 0


# --- view --------------------------------------------------------------------------------
def _add_view(commands) -> None:
    view = commands.add_parser(
        "view", help="show a shipped or user model in Meshcat with joint sliders"
    )
    view.add_argument(
        "model", nargs="?", default="khr1hv", help="a shipped model's name or a .sdf/.urdf file"
    )
    view.add_argument("--html", type=output_file, default=None, help="write a static page instead")
    view.set_defaults(run=_view)


def _view(args) -> int:
    from drake_manifold.arm import DEFAULT_Q_C
    from drake_manifold.humanoid import view_khr1hv
    from drake_manifold.visualization import register_pose, register_view, view_model

    # The wings' views of their shipped robots: the humanoid's own page, the planar arm seen
    # from above in its convenience pose (not a line edge-on).
    register_view("khr1hv", view_khr1hv)
    register_pose("three_link_arm", "top", DEFAULT_Q_C)

    if args.html is not None:
        checks.check_output_file(args.html, "--html")
    path = view_model(args.model, html=args.html)
    if path is not None:
        print(f"wrote {path}")
    return 0


# --- bench -------------------------------------------------------------------------------
def _add_bench(commands) -> None:
    from drake_manifold.bench.suite import BENCHMARKS

    bench = commands.add_parser(
        "bench",
        help="planner vs optimiser: medians, ratios and RMSE against the bars",
        description="Times the planner and the optimiser side by side on fixed seeds; exits 1 "
        "when a ratio or an RMSE falls short of its bar.",
    )
    bench.add_argument(
        "names",
        nargs="*",
        metavar="NAME",
        help=f"benchmarks to run (default all: {', '.join(BENCHMARKS)}); walk-push: the "
        "push-recovery table (slow; run on its own)",
    )
    bench.add_argument("--quick", action="store_true", help="small settings, loose bounds")
    bench.add_argument("--json", type=output_file, default=None, help="write the results (JSON)")
    bench.add_argument(
        "--seed",
        type=checks.non_negative_int,
        default=None,
        help="query seed of every benchmark (default: each one's fixed seed)",
    )
    _quiet(bench)
    _add_bench_runs(bench)
    bench.set_defaults(run=_bench)


def _add_bench_runs(bench) -> None:
    from drake_manifold.bench.runs import DEFAULT_RATIO_TOLERANCE, DEFAULT_RMSE_TOLERANCE

    bench.add_argument(
        "--baselines",
        action="store_true",
        help="the planners against the learnt baselines (regression, nearest demo, ProMP, ...) "
        "on the same queries, on seeds 0, 1, 2 (quick: 0; --seed: that one)",
    )
    bench.add_argument(
        "--skill",
        default=None,
        metavar="MODULE:CLASS",
        help="with --baselines: your skill instead of the shipped ones (needs --demos and "
        "--manifold, from 'demos' and 'learn')",
    )
    bench.add_argument("--demos", type=Path, default=None, help="--skill's demo file")
    bench.add_argument("--manifold", type=Path, default=None, help="--skill's manifold file")
    bench.add_argument("--save", type=Path, default=None, help="store this run (strict JSON)")
    bench.add_argument(
        "--compare",
        type=Path,
        default=None,
        metavar="RUN.json",
        help="compare with a stored run: exit 1 naming every ratio or RMSE that regressed "
        "beyond its tolerance (the exit status then reflects the comparison only)",
    )
    bench.add_argument(
        "--ratio-tolerance",
        type=float,
        default=DEFAULT_RATIO_TOLERANCE,
        help=f"relative loss allowed on a time ratio (default {DEFAULT_RATIO_TOLERANCE})",
    )
    bench.add_argument(
        "--rmse-tolerance",
        type=float,
        default=DEFAULT_RMSE_TOLERANCE,
        help=f"relative growth allowed on an RMSE (default {DEFAULT_RMSE_TOLERANCE})",
    )


def _bench(args) -> int:
    from drake_manifold.bench.suite import BENCHMARKS, format_table, run_benchmarks
    from drake_manifold.errors import InputError
    from drake_manifold.io.files import write_json

    if "walk-push" in args.names:
        return _bench_walk_push(args)
    unknown = sorted(set(args.names) - set(BENCHMARKS))
    if unknown:
        known = sorted([*BENCHMARKS, "walk-push"])
        raise InputError(f"unknown benchmark(s) {unknown}; choose from {known}")
    if args.json:
        checks.check_output_file(args.json, "--json")
    stored = _stored_run(args)
    if args.skill is not None or args.demos is not None or args.manifold is not None:
        result = _bench_user_skill(args)
    elif getattr(args, "baselines", False):
        from drake_manifold.bench.baselines import format_baselines, run_baseline_benchmarks

        seeds = None if args.seed is None else (args.seed,)
        result = run_baseline_benchmarks(args.names or None, quick=args.quick, seeds=seeds)
        print(format_baselines(result))
    else:
        result = run_benchmarks(
            args.names or None, quick=args.quick, seed=args.seed, progress=not args.no_progress
        )
        print(format_table(result))
    if args.json:
        from drake_manifold.bench.runs import strict

        write_json(args.json, strict(result))
        print(f"wrote {args.json}")
    return _finish_bench_run(args, result, stored)


def _bench_user_skill(args) -> dict:
    """``bench --baselines --skill S --demos D --manifold M``: a user skill's table."""
    from drake_manifold.bench.baselines import format_baselines, run_skill_baselines
    from drake_manifold.errors import InputError

    given = {"--skill": args.skill, "--demos": args.demos, "--manifold": args.manifold}
    missing = [flag for flag, value in given.items() if value is None]
    missing += [] if args.baselines else ["--baselines"]
    if missing or args.names:
        raise InputError(
            "a user skill's bench is 'bench --baselines --skill MODULE:CLASS --demos D "
            f"--manifold M' with no benchmark names; missing: {missing or 'none'}"
            + (f", names given: {args.names}" if args.names else "")
        )
    seeds = None if args.seed is None else (args.seed,)
    result = run_skill_baselines(args.skill, args.demos, args.manifold, args.quick, seeds)
    print(format_baselines(result))
    return result


def _stored_run(args) -> dict | None:
    """The run to compare with, read (and checked) before the long work starts."""
    if getattr(args, "compare", None) is None:
        return None
    from drake_manifold.bench.runs import load_run

    return load_run(args.compare)


def _finish_bench_run(args, result: dict, stored: dict | None) -> int:
    from drake_manifold.bench.runs import compare_runs, save_run

    if getattr(args, "save", None) is not None:
        settings = {
            "names": args.names,
            "quick": args.quick,
            "seed": args.seed,
            "baselines": args.baselines,
            **{
                name: None if getattr(args, name) is None else str(getattr(args, name))
                for name in ("skill", "demos", "manifold")
            },
        }
        print(f"wrote {save_run(args.save, result, settings)}")
    if stored is None:
        return 0 if result["passed"] else 1
    regressions = compare_runs(stored, result, args.ratio_tolerance, args.rmse_tolerance)
    print(
        f"compared with {args.compare} (ratio tolerance {args.ratio_tolerance:g}, "
        f"RMSE tolerance {args.rmse_tolerance:g}): "
        + ("no regression" if not regressions else f"{len(regressions)} regression(s)")
    )
    for regression in regressions:
        print(f"REGRESSED {regression}")
    return 1 if regressions else 0


def _bench_walk_push(args) -> int:
    """``bench walk-push``: the push-recovery table (reactive vs per-step planner)."""
    from drake_manifold.errors import InputError
    from drake_manifold.humanoid.experiment.push_bench import (
        QUICK_SETTINGS,
        format_push_table,
        push_benchmark,
    )

    if args.names != ["walk-push"]:
        raise InputError("run walk-push on its own: drake-manifold bench walk-push")
    settings = dict(QUICK_SETTINGS) if args.quick else {}
    if args.seed is not None:
        settings["seeds"] = (args.seed,)
    result = push_benchmark(json_path=args.json, progress=not args.no_progress, **settings)
    print(format_push_table(result))
    if args.json:
        print(f"wrote {args.json}")
    return 0 if all(result["passed"].values()) else 1


# --- humanoid ----------------------------------------------------------------------------
def _add_humanoid(commands) -> None:
    humanoid = commands.add_parser("humanoid", help="the KHR-1HV stepping skills (paper §4)")
    _own_help(humanoid)
    sub = humanoid.add_subparsers(title="humanoid commands")

    demos = sub.add_parser("demos", help="optimal stepping demos (swing and weight shift)")
    demos.add_argument("--steps", type=int, default=20, help="demonstrated steps")
    demos.add_argument("--via", type=int, default=20, help="via points per phase")
    demos.add_argument("--out", type=Path, default=Path("out/humanoid"), help="output folder")
    _workers(demos)
    demos.add_argument(
        "--dask-scheduler",
        default=None,
        metavar="ADDRESS",
        help="run the solves on a Dask cluster (e.g. tcp://host:8786)",
    )
    _seed(demos)
    _quiet(demos)
    demos.set_defaults(run=_humanoid_demos)

    learn = sub.add_parser(
        "learn",
        help="regenerate the default swing and weight-shift manifolds (model selection)",
        description="Learn both phase manifolds (demos made first unless --demos is given) "
        "and write the four default files; copy them to drake_manifold/data to ship them.",
    )
    learn.add_argument(
        "--demos",
        type=Path,
        default=None,
        help="folder with swing.npz and weight_shift.npz (from 'humanoid demos')",
    )
    learn.add_argument("--out", type=Path, default=Path("out/humanoid"), help="output folder")
    _workers(learn, "parallel workers for the demos")
    _seed(learn)
    _quiet(learn)
    learn.set_defaults(run=_humanoid_learn)

    evaluate = sub.add_parser(
        "evaluate", help="random steps planned on the manifolds vs the optimiser (paper §4)"
    )
    evaluate.add_argument("--trials", type=int, default=50, help="random steps")
    evaluate.add_argument(
        "--json",
        type=output_file,
        default=Path("report.json"),
        help="report path; the planned paths go beside it as .npz",
    )
    evaluate.add_argument(
        "--models",
        type=Path,
        default=None,
        help="folder with khr1hv_{swing,weight_shift}_manifold.npz (default: the shipped models)",
    )
    _swing_mode(evaluate)
    _seed(evaluate, default=1)
    _quiet(evaluate)
    evaluate.set_defaults(run=_humanoid_evaluate)

    sensitivities = sub.add_parser(
        "sensitivities",
        help="the optimiser's sensitivities dq*/dx at the demos (for the sensitivity chart)",
        description="Six warm-started solves per demo pose (central differences), with "
        "active-set and one-sided-difference checks; writes khr1hv_{swing,weight_shift}"
        "_sensitivities.npz. Copy them to drake_manifold/data to ship them.",
    )
    sensitivities.add_argument(
        "--demos",
        type=Path,
        default=None,
        help="folder with swing.npz and weight_shift.npz (default: the shipped demos)",
    )
    sensitivities.add_argument(
        "--out", type=Path, default=Path("out/humanoid"), help="output folder"
    )
    _quiet(sensitivities)
    sensitivities.set_defaults(run=_humanoid_sensitivities)

    figures = sub.add_parser("figures", help="the paper's Fig. 3 and Fig. 4 analogues (PNG)")
    figures.add_argument(
        "--out", type=Path, default=Path("out/humanoid/figures"), help="output folder"
    )
    figures.add_argument(
        "--report",
        type=Path,
        default=None,
        help="evaluation report (.json, with its .npz); default: 10 new steps",
    )
    _swing_mode(figures)
    _seed(figures, default=1)
    _quiet(figures)
    figures.set_defaults(run=_humanoid_figures)


def _swing_mode(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--swing-mode",
        choices=["anchors", "geodesic"],
        default="anchors",
        help="plan the swing by demo-anchor transport or by geodesics",
    )


def _humanoid_settings(args):
    from drake_manifold.humanoid.experiment.protocol import HumanoidSettings

    settings = HumanoidSettings(swing_mode=getattr(args, "swing_mode", "anchors"))
    if hasattr(args, "trials"):
        settings.trials, settings.eval_seed = args.trials, args.seed
    else:
        settings.seed = args.seed
    return settings


def _humanoid_learn(args) -> int:
    from drake_manifold.humanoid.experiment.protocol import regenerate_default_models
    from drake_manifold.humanoid.skills.stepping import load_step_demos

    checks.check_output_dir(args.out, "--out")
    demos = None if args.demos is None else load_step_demos(args.demos)
    result = regenerate_default_models(
        args.out,
        _humanoid_settings(args),
        demos=demos,
        workers=args.workers,
        show_progress=not args.no_progress,
    )
    print(_dumps({"files": result["files"], "selected": result["selected"]}))
    return 0


def _humanoid_planner(args, settings):
    from drake_manifold.humanoid.experiment.protocol import load_models, planner_options
    from drake_manifold.humanoid.planning.step_planner import StepPlanner

    if args.models is None:
        return None
    models = load_models(args.models)
    return StepPlanner(models["swing"], models["weight_shift"], **planner_options(settings))


def _humanoid_evaluate(args) -> int:
    from drake_manifold.humanoid.experiment.protocol import run

    settings = _humanoid_settings(args)
    checks.check_output_file(args.json, "--json")
    report = run(
        settings,
        planner=_humanoid_planner(args, settings),
        trials=args.trials,
        json_path=args.json,
        show_progress=not args.no_progress,
    )
    _print_json(report, HUMANOID_REPORT_KEYS)
    print(f"wrote {args.json} and {args.json.with_suffix('.npz')}")
    return 0


HUMANOID_REPORT_KEYS = [
    "swing_rmse_deg_mean",
    "weight_shift_rmse_deg_mean",
    "foothold_error_m_max",
    "com_margin_m_min",
    "planner_step_time_median_s",
    "optimiser_step_time_median_s",
    "speedup_median",
]


def _humanoid_figures(args) -> int:
    from drake_manifold.humanoid.experiment.figures import draw_humanoid_figures

    checks.check_output_dir(args.out, "--out")
    written = draw_humanoid_figures(
        args.out,
        _humanoid_settings(args),
        report_path=args.report,
        show_progress=not args.no_progress,
    )
    for path in written:
        print(f"wrote {path}")
    return 0


def _humanoid_demos(args) -> int:
    from drake_manifold.humanoid.skills.stepping import write_step_demos

    checks.check_output_dir(args.out, "--out")
    if args.dask_scheduler is not None:
        checks.check_dask_address(args.dask_scheduler)
    summary = write_step_demos(
        args.out,
        n_steps=args.steps,
        seed=args.seed,
        n_via=args.via,
        workers=args.workers,
        dask_scheduler=args.dask_scheduler,
        progress=not args.no_progress,
    )
    print(_dumps(summary))
    return 0


def _humanoid_sensitivities(args) -> int:
    from drake_manifold.humanoid.shipped import write_sensitivities
    from drake_manifold.humanoid.skills.stepping import load_step_demos

    checks.check_output_dir(args.out, "--out")
    demos = None if args.demos is None else load_step_demos(args.demos)
    result = write_sensitivities(args.out, demos, show_progress=not args.no_progress)
    print(_dumps(result))
    return 0


# --- arm ---------------------------------------------------------------------------------
def _add_arm(commands) -> None:
    arm = commands.add_parser("arm", help="the planar 3-link arm skill (the paper's §3)")
    _own_help(arm)
    sub = arm.add_subparsers(title="arm commands")

    demos = sub.add_parser("demos", help="optimal poses on a task-space grid (Drake SNOPT)")
    demos.add_argument("--out", type=Path, default=Path("out/arm"), help="output folder")
    demos.add_argument("--grid", type=int, default=30, help="grid points per task axis")
    _workers(demos)
    _seed(demos)
    _quiet(demos)
    demos.set_defaults(run=_arm_demos)

    learn = sub.add_parser("learn", help="neighbourhood graph + LSML tangent model")
    learn.add_argument(
        "--demos",
        type=Path,
        default=Path("out/arm/arm_demos.npz"),
        help="demo set from 'arm demos' (.npz)",
    )
    learn.add_argument("--out", type=Path, default=Path("out/arm"), help="output folder")
    learn.add_argument("--n-train", type=int, default=100, help="training poses to subsample")
    _seed(learn)
    _quiet(learn)
    learn.set_defaults(run=_arm_learn)

    evaluate = sub.add_parser("evaluate", help="the §3.1 protocol: RMSE and time vs the optimiser")
    evaluate.add_argument(
        "--manifold",
        type=Path,
        default=None,
        help="learnt manifold (.npz); default: make demos and learn first",
    )
    evaluate.add_argument("--trials", type=int, default=10, help="independent trials")
    evaluate.add_argument("--trajectories", type=int, default=50, help="queries per trial and kind")
    evaluate.add_argument("--n-via", type=int, default=30, help="via points per path")
    evaluate.add_argument(
        "--json",
        type=output_file,
        default=Path("report.json"),
        help="report path; the paths go beside it as .npz",
    )
    _seed(evaluate)
    _quiet(evaluate)
    evaluate.set_defaults(run=_arm_evaluate)

    figures = sub.add_parser("figures", help="the paper's Fig. 1 and Fig. 2 analogues (PNG)")
    figures.add_argument("--out", type=Path, default=Path("out/arm/figures"), help="output folder")
    figures.add_argument(
        "--report",
        type=Path,
        default=None,
        help="evaluation report (.json, with its .npz) for Fig. 2",
    )
    figures.add_argument(
        "--manifold",
        type=Path,
        default=None,
        help="learnt manifold (.npz); default: make demos and learn first",
    )
    _seed(figures)
    _quiet(figures)
    figures.set_defaults(run=_arm_figures)

    run = sub.add_parser("run", help="the whole arm pipeline: demos, learn, evaluate, figures")
    run.add_argument("--out", type=Path, default=Path("out/arm"), help="output folder")
    run.add_argument("--trials", type=int, default=2, help="evaluation trials")
    _seed(run)
    _quiet(run)
    run.set_defaults(run=_arm_run)

    creases = sub.add_parser(
        "creases",
        help="the arm with a joint limit and with a keep-out wall (creased manifolds) beside "
        "the plain arm: evaluate all three, check the bars, draw the figures",
    )
    creases.add_argument(
        "--out", type=Path, default=Path("out/creases"), help="reports and figures (%(default)s)"
    )
    creases.add_argument(
        "--trials", type=int, default=2, help="trials of 50 queries per kind (default %(default)s)"
    )
    creases.add_argument(
        "--figures-only", action="store_true", help="redraw the figures from the reports in --out"
    )
    _seed(creases)
    _quiet(creases)
    creases.set_defaults(run=_arm_creases)


def _arm_creases(args) -> int:
    from drake_manifold.arm.crease_figures import draw_creases_figures
    from drake_manifold.arm.creased import compare_variants

    settings = _arm_settings(args, trials=args.trials).check()
    checks.check_output_dir(args.out, "--out")
    args.out.mkdir(parents=True, exist_ok=True)
    if not args.figures_only:
        summary = compare_variants(settings, out_dir=args.out, show_progress=not args.no_progress)
        print(_dumps({"variants": summary["variants"], "bars": summary["bars"]}))
    for path in draw_creases_figures(args.out, args.out, settings):
        print(f"wrote {path}")
    return 0


def _arm_settings(args, **overrides):
    from drake_manifold.arm.experiment import ArmSettings

    settings = ArmSettings(seed=args.seed)
    for key, value in overrides.items():
        setattr(settings, key, value)
    return settings


def _arm_demos(args) -> int:
    from drake_manifold.arm.experiment import generate_demos

    checks.check_output_dir(args.out, "--out")
    settings = _arm_settings(args, grid_points=args.grid)
    demos = generate_demos(settings, workers=args.workers, show_progress=not args.no_progress)
    path = demos.save(args.out / "arm_demos.npz")
    print(f"wrote {path}: {_dumps(demos.summary())}")
    for failure in demos.failures:
        print(f"  failed goal {failure['goal']}: {failure['status']}", file=sys.stderr)
    return 0


def _arm_learn(args) -> int:
    from drake_manifold.arm.experiment import learn
    from drake_manifold.skills.demos import DemoSet

    checks.check_output_dir(args.out, "--out")
    demos = DemoSet.load(args.demos)
    if args.n_train > len(demos):
        from drake_manifold.errors import InputError

        raise InputError(f"--n-train {args.n_train} exceeds the {len(demos)} poses in {args.demos}")
    manifold, table = learn(demos, _arm_settings(args, n_train=args.n_train))
    path = manifold.save(args.out / "arm_manifold.npz")
    for row in table:
        print(
            f"  n_rbf={row['n_rbf']:3d} reg={row['reg']:.0e} rbf_scale={row['rbf_scale']:g}"
            f"  train {row['train_error']:.3e}"
            f"  held-out {row['test_error']:.3e}"
        )
    m = manifold.model
    print(
        f"wrote {path}: n_rbf={m.n_rbf} reg={m.reg:g} rbf_scale={m.rbf_scale:g} "
        f"held-out error {m.test_error_:.3e}"
    )
    return 0


def _arm_manifold(args, settings):
    from drake_manifold.arm.experiment import generate_demos, learn
    from drake_manifold.planning.manifold import SkillManifold

    if getattr(args, "manifold", None):
        return SkillManifold.load(args.manifold, skill_name="three_link_arm"), None
    demos = generate_demos(settings, show_progress=not args.no_progress)
    return learn(demos, settings)[0], demos


def _settings_of(manifold, settings):
    """The loaded manifold's own training settings, with this run's evaluation settings."""
    from drake_manifold.arm.experiment import ArmSettings

    trained = ArmSettings(**manifold.metadata.get("settings", {}))
    for key in ("trials", "trajectories", "n_via", "seed"):
        setattr(trained, key, getattr(settings, key))
    return trained


def _arm_evaluate(args) -> int:
    from drake_manifold.arm.experiment import evaluate

    settings = _arm_settings(
        args, trials=args.trials, trajectories=args.trajectories, n_via=args.n_via
    )
    settings.check()
    checks.check_output_file(args.json, "--json")
    manifold, _ = _arm_manifold(args, settings)
    if args.manifold:
        settings = _settings_of(manifold, settings)
    report, paths = evaluate(manifold, settings, show_progress=not args.no_progress)
    return _write_protocol_report(report, paths, args.json)


def _arm_figures(args) -> int:
    from drake_manifold.arm.figures import draw_arm_figures

    checks.check_output_dir(args.out, "--out")
    settings = _arm_settings(args)
    written = draw_arm_figures(
        args.out,
        settings,
        manifold_path=args.manifold,
        report_path=args.report,
        show_progress=not args.no_progress,
    )
    for path in written:
        print(f"wrote {path}")
    return 0


def _arm_run(args) -> int:
    from drake_manifold.arm.experiment import evaluate
    from drake_manifold.arm.figures import draw_arm_figures
    from drake_manifold.evaluation.protocol import write_report

    checks.check_output_dir(args.out, "--out")
    settings = _arm_settings(args, trials=args.trials)
    manifold, demos = _arm_manifold(args, settings)
    demos.save(args.out / "arm_demos.npz")
    manifold.save(args.out / "arm_manifold.npz")
    report, paths = evaluate(manifold, settings, show_progress=not args.no_progress)
    write_report(report, paths, args.out / "report.json")
    draw_arm_figures(
        args.out / "figures", settings, manifold=manifold, demos=demos, report=report, paths=paths
    )
    _print_json(report, ["interp_rmse_mean", "extrap_rmse_mean", "speedup_median"])
    print(f"outputs in {args.out}")
    return 0


# --- any skill: demos, learn, evaluate, figures --skill package.module:ClassName ----------
def _skill_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--skill",
        required=True,
        metavar="MODULE:CLASS",
        help="your Skill subclass, e.g. mypackage.skills:PlanarArm or path/to/file.py:PlanarArm "
        "(built with no arguments)",
    )


def _skill_command(commands, name: str, help_text: str, run) -> argparse.ArgumentParser:
    parser = commands.add_parser(name, help=f"{help_text} (--skill MODULE:CLASS)")
    _skill_option(parser)
    _quiet(parser)
    parser.set_defaults(run=run)
    return parser


def _add_user_skill(commands) -> None:
    demos = _skill_command(
        commands, "demos", "optimal demos of your skill on a task-space grid", _skill_demos
    )
    demos.add_argument("--grid", type=int, default=10, help="grid points per task axis")
    demos.add_argument("--out", type=Path, default=Path("out"), help="output folder")
    demos.add_argument(
        "--workers", type=checks.positive_int, default=1, help="parallel joblib workers"
    )

    learn = _skill_command(
        commands, "learn", "graph + model selection + fit: your skill's manifold", _skill_learn
    )
    learn.add_argument("--demos", type=Path, required=True, help="demo file (from 'demos')")
    learn.add_argument("--out", type=Path, default=Path("out"), help="output folder")
    learn.add_argument("--n-train", type=int, default=None, help="poses to subsample (all)")
    learn.add_argument("--k", type=int, default=6, help="task-space neighbours of the graph")
    learn.add_argument("--n-rbf", type=int, nargs="+", default=[10, 20, 30], help="RBF grid")
    learn.add_argument("--reg", type=float, nargs="+", default=[1e-4, 1e-3], help="λ grid")
    learn.add_argument(
        "--rbf-scale", type=float, nargs="+", default=[2.0, 4.0, 8.0], help="RBF scale grid"
    )
    learn.add_argument("--restarts", type=int, default=10, help="restarts per fit")
    learn.add_argument("--n-via", type=int, default=30, help="via points of planned paths")
    _seed(learn)

    evaluate = _skill_command(
        commands,
        "evaluate",
        "interpolation/extrapolation queries vs the optimiser",
        _skill_evaluate,
    )
    evaluate.add_argument("--manifold", type=Path, required=True, help="manifold (from 'learn')")
    evaluate.add_argument("--trials", type=int, default=10, help="independent trials")
    evaluate.add_argument("--trajectories", type=int, default=50, help="queries per trial and kind")
    evaluate.add_argument("--n-via", type=int, default=30, help="via points per path")
    evaluate.add_argument(
        "--json", type=Path, default=Path("report.json"), help="report (paths beside it, .npz)"
    )
    _seed(evaluate)

    figures = _skill_command(commands, "figures", "manifold and evaluation figures", _skill_figures)
    figures.add_argument("--demos", type=Path, required=True, help="demo file (from 'demos')")
    figures.add_argument("--manifold", type=Path, required=True, help="manifold (from 'learn')")
    figures.add_argument("--report", type=Path, default=None, help="report (.json with its .npz)")
    figures.add_argument("--out", type=Path, default=Path("out/figures"), help="output folder")


def _skill_demos(args) -> int:
    from drake_manifold.pipeline import load_skill, make_demos

    skill = load_skill(args.skill)
    if args.grid < 2:
        raise DrakeManifoldInputError(f"--grid must be >= 2, got {args.grid}")
    out = checks.check_output_file(args.out / f"{skill.name}_demos.npz", "--out")
    source = type(skill) if args.workers > 1 else skill
    demos = make_demos(
        source,
        grid=args.grid,
        workers=args.workers,
        show_progress=not args.no_progress,
        metadata={"skill_spec": args.skill, "grid_points": args.grid},
    )
    print(f"wrote {demos.save(out)}: {_dumps(demos.summary())}")
    return 0


def _skill_learn(args) -> int:
    from drake_manifold.pipeline import LearnSettings, learn_manifold, load_skill
    from drake_manifold.skills.demos import DemoSet

    skill = load_skill(args.skill)
    out = checks.check_output_file(args.out / f"{skill.name}_manifold.npz", "--out")
    settings = LearnSettings(
        n_train=args.n_train,
        seed=args.seed,
        k_neighbours=args.k,
        n_rbf_grid=tuple(args.n_rbf),
        reg_grid=tuple(args.reg),
        rbf_scale_grid=tuple(args.rbf_scale),
        n_restarts=args.restarts,
        n_via=args.n_via,
    )
    manifold = learn_manifold(
        DemoSet.load(args.demos), skill, settings, metadata={"skill_spec": args.skill}
    )
    print(f"wrote {manifold.save(out)}: {_dumps(manifold.metadata['selected'])}")
    return 0


def _skill_evaluate(args) -> int:
    from drake_manifold.evaluation.protocol import EvaluationSettings, evaluate_manifold
    from drake_manifold.pipeline import load_skill
    from drake_manifold.planning.manifold import SkillManifold

    settings = EvaluationSettings(
        trials=args.trials, trajectories=args.trajectories, n_via=args.n_via, seed=args.seed
    ).check()
    checks.check_output_file(args.json, "--json")
    skill = load_skill(args.skill)
    manifold = SkillManifold.load(args.manifold, skill=skill)
    report, paths = evaluate_manifold(manifold, settings, show_progress=not args.no_progress)
    report["skill_spec"] = args.skill
    return _write_protocol_report(report, paths, args.json)


def _skill_figures(args) -> int:
    from drake_manifold.evaluation.protocol import load_report
    from drake_manifold.pipeline import check_demos_for, load_skill
    from drake_manifold.planning.manifold import SkillManifold
    from drake_manifold.skills.demos import DemoSet
    from drake_manifold.visualization import figures as viz

    checks.check_output_dir(args.out, "--out")
    skill = load_skill(args.skill)
    demos = check_demos_for(DemoSet.load(args.demos), skill)
    manifold = SkillManifold.load(args.manifold, skill=skill)
    fig = viz.draw_manifold_figure(demos, manifold)
    written = [viz.save_figure(fig, args.out / f"{skill.name}_manifold.png")]
    if args.report is not None:
        report, paths = load_report(args.report)
        fig = viz.draw_evaluation_figure(report, paths, skill, grid_x=demos.x)
        written.append(viz.save_figure(fig, args.out / f"{skill.name}_evaluation.png"))
    for path in written:
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
