"""The ``drake-manifold`` command line: a thin layer over the library.

Every subcommand has ``--help``; those that draw random numbers take ``--seed``; long
work shows progress bars on stderr.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import warnings
from pathlib import Path

from drake_manifold.errors import DrakeManifoldError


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


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="drake-manifold",
        description="Learn skill manifolds from optimal Drake demos and plan geodesics on them.",
    )
    commands = parser.add_subparsers(title="commands")
    _add_walk(commands)
    _add_arm(commands)
    _add_humanoid(commands)
    _add_view(commands)
    _add_bench(commands)
    return parser


# --- shared pieces -----------------------------------------------------------------------
def _seed(parser: argparse.ArgumentParser, default: int = 0) -> None:
    parser.add_argument(
        "--seed", type=int, default=default, help=f"random seed (default {default})"
    )


def _quiet(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--no-progress", action="store_true", help="hide progress bars")


def _print_json(payload: dict, keys: list[str]) -> None:
    print(json.dumps({k: payload[k] for k in keys if k in payload}, indent=2))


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
    walk.add_argument("--html", type=Path, default=None, help="write a self-contained recording")
    walk.add_argument("--json", type=Path, default=None, help="write the walk summary (JSON)")
    _seed(walk)
    _quiet(walk)
    walk.set_defaults(run=_walk)


def _walk(args) -> int:
    from drake_manifold.humanoid import walk

    if args.steps is None and not (args.meshcat or args.html or args.json):
        summary = walk.run_default_walk(".", progress=not args.no_progress)
    else:
        summary = walk.run_walk(
            steps=walk.DEFAULT_STEPS if args.steps is None else args.steps,
            seed=args.seed,
            meshcat=args.meshcat,
            html=args.html,
            json_path=args.json,
            progress=not args.no_progress,
        )
    _print_json(summary, WALK_SUMMARY_KEYS)
    if summary.get("error"):
        print(f"drake-manifold: walk stopped: {summary['error']}", file=sys.stderr)
    return 1 if summary.get("fell") or summary.get("error") else 0


WALK_SUMMARY_KEYS = [
    "steps_completed",
    "fell",
    "foothold_error_max_m",
    "max_torso_tilt_deg",
    "real_time_factor",
    "planning_time_median_s",
    "error",
    "html",
    "json",
]


# --- view --------------------------------------------------------------------------------
def _add_view(commands) -> None:
    view = commands.add_parser("view", help="show a shipped model in Meshcat with joint sliders")
    view.add_argument("model", nargs="?", default="khr1hv", help="khr1hv or three_link_arm")
    view.add_argument("--html", type=Path, default=None, help="write a static page instead")
    view.set_defaults(run=_view)


def _view(args) -> int:
    from drake_manifold.viewer import view_model

    path = view_model(args.model, html=args.html)
    if path is not None:
        print(f"wrote {path}")
    return 0


# --- bench -------------------------------------------------------------------------------
def _add_bench(commands) -> None:
    from drake_manifold.bench import BENCHMARKS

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
        help=f"benchmarks to run (default all: {', '.join(BENCHMARKS)})",
    )
    bench.add_argument("--quick", action="store_true", help="small settings, loose bounds")
    bench.add_argument("--json", type=Path, default=None, help="write the results (JSON)")
    bench.add_argument(
        "--seed",
        type=int,
        default=None,
        help="query seed of every benchmark (default: each one's fixed seed)",
    )
    bench.set_defaults(run=_bench)


def _bench(args) -> int:
    from drake_manifold.bench import BENCHMARKS, format_table, run_benchmarks
    from drake_manifold.errors import InputError
    from drake_manifold.fileio import write_json

    unknown = sorted(set(args.names) - set(BENCHMARKS))
    if unknown:
        raise InputError(f"unknown benchmark(s) {unknown}; choose from {sorted(BENCHMARKS)}")
    result = run_benchmarks(args.names or None, quick=args.quick, seed=args.seed)
    print(format_table(result))
    if args.json:
        write_json(args.json, result)
        print(f"wrote {args.json}")
    return 0 if result["passed"] else 1


# --- humanoid ----------------------------------------------------------------------------
def _add_humanoid(commands) -> None:
    humanoid = commands.add_parser("humanoid", help="the KHR-1HV stepping skills (paper §4)")
    sub = humanoid.add_subparsers(title="humanoid commands")

    demos = sub.add_parser("demos", help="optimal stepping demos (swing and weight shift)")
    demos.add_argument("--steps", type=int, default=20, help="demonstrated steps")
    demos.add_argument("--via", type=int, default=20, help="via points per phase")
    demos.add_argument("--out", type=Path, default=Path("out/humanoid"), help="output folder")
    demos.add_argument("--workers", type=int, default=1, help="parallel joblib workers")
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
    learn.add_argument("--workers", type=int, default=1, help="parallel workers for the demos")
    _seed(learn)
    _quiet(learn)
    learn.set_defaults(run=_humanoid_learn)

    evaluate = sub.add_parser(
        "evaluate", help="random steps planned on the manifolds vs the optimiser (paper §4)"
    )
    evaluate.add_argument("--trials", type=int, default=50, help="random steps")
    evaluate.add_argument(
        "--json",
        type=Path,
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

    figures = sub.add_parser("figures", help="the paper's Fig. 3 and Fig. 4 analogues (PNG)")
    figures.add_argument("--out", type=Path, default=Path("out/humanoid/figures"))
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
        help="plan the swing by demo-anchor transport (default) or by geodesics",
    )


def _humanoid_settings(args):
    from drake_manifold.humanoid.experiment import HumanoidSettings

    settings = HumanoidSettings(swing_mode=getattr(args, "swing_mode", "anchors"))
    if hasattr(args, "trials"):
        settings.trials, settings.eval_seed = args.trials, args.seed
    else:
        settings.seed = args.seed
    return settings


def _humanoid_learn(args) -> int:
    from drake_manifold.demos import DemoSet
    from drake_manifold.humanoid.experiment import regenerate_default_models

    demos = None
    if args.demos is not None:
        demos = {k: DemoSet.load(args.demos / f"{k}.npz") for k in ("swing", "weight_shift")}
    result = regenerate_default_models(
        args.out,
        _humanoid_settings(args),
        demos=demos,
        workers=args.workers,
        show_progress=not args.no_progress,
    )
    print(json.dumps({"files": result["files"], "selected": result["selected"]}, indent=2))
    return 0


def _humanoid_planner(args, settings):
    from drake_manifold.humanoid.experiment import planner_options
    from drake_manifold.humanoid.step_planner import DEFAULT_MODEL_FILES, StepPlanner
    from drake_manifold.manifold import SkillManifold

    if args.models is None:
        return None
    swing, shift = (
        SkillManifold.load(args.models / DEFAULT_MODEL_FILES[k]) for k in ("swing", "weight_shift")
    )
    return StepPlanner(swing, shift, **planner_options(settings))


def _humanoid_evaluate(args) -> int:
    from drake_manifold.humanoid.experiment import run

    settings = _humanoid_settings(args)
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
    from drake_manifold.humanoid.figures import draw_humanoid_figures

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
    from drake_manifold.humanoid.stepping import write_step_demos

    summary = write_step_demos(
        args.out,
        n_steps=args.steps,
        seed=args.seed,
        n_via=args.via,
        workers=args.workers,
        dask_scheduler=args.dask_scheduler,
        progress=not args.no_progress,
    )
    print(json.dumps(summary, indent=2))
    return 0


# --- arm ---------------------------------------------------------------------------------
def _add_arm(commands) -> None:
    arm = commands.add_parser("arm", help="the planar 3-link arm skill (the paper's §3)")
    sub = arm.add_subparsers(title="arm commands")

    demos = sub.add_parser("demos", help="optimal poses on a task-space grid (Drake SNOPT)")
    demos.add_argument("--out", type=Path, default=Path("out/arm"), help="output folder")
    demos.add_argument("--grid", type=int, default=30, help="grid points per task axis")
    demos.add_argument("--workers", type=int, default=1, help="parallel joblib workers")
    _seed(demos)
    _quiet(demos)
    demos.set_defaults(run=_arm_demos)

    learn = sub.add_parser("learn", help="neighbourhood graph + LSML tangent model")
    learn.add_argument("--demos", type=Path, default=Path("out/arm/arm_demos.npz"))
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
    evaluate.add_argument("--trials", type=int, default=10)
    evaluate.add_argument("--trajectories", type=int, default=50, help="queries per trial and kind")
    evaluate.add_argument("--n-via", type=int, default=30, help="via points per path")
    evaluate.add_argument(
        "--json",
        type=Path,
        default=Path("report.json"),
        help="report path; the paths go beside it as .npz",
    )
    _seed(evaluate)
    _quiet(evaluate)
    evaluate.set_defaults(run=_arm_evaluate)

    figures = sub.add_parser("figures", help="the paper's Fig. 1 and Fig. 2 analogues (PNG)")
    figures.add_argument("--out", type=Path, default=Path("out/arm/figures"))
    figures.add_argument(
        "--report",
        type=Path,
        default=None,
        help="evaluation report (.json, with its .npz) for Fig. 2",
    )
    figures.add_argument("--manifold", type=Path, default=None)
    _seed(figures)
    _quiet(figures)
    figures.set_defaults(run=_arm_figures)

    run = sub.add_parser("run", help="the whole arm pipeline: demos, learn, evaluate, figures")
    run.add_argument("--out", type=Path, default=Path("out/arm"))
    run.add_argument("--trials", type=int, default=2)
    _seed(run)
    _quiet(run)
    run.set_defaults(run=_arm_run)

    creases = sub.add_parser(
        "creases",
        help="the arm with a joint limit and with a keep-out wall (creased manifolds) beside "
        "the plain arm: evaluate all three, check the bars, draw the figures",
    )
    creases.add_argument("--out", type=Path, default=Path("out/creases"))
    creases.add_argument("--trials", type=int, default=2)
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
    args.out.mkdir(parents=True, exist_ok=True)
    if not args.figures_only:
        summary = compare_variants(settings, out_dir=args.out, show_progress=not args.no_progress)
        print(json.dumps({"variants": summary["variants"], "bars": summary["bars"]}, indent=2))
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

    settings = _arm_settings(args, grid_points=args.grid)
    demos = generate_demos(settings, workers=args.workers, show_progress=not args.no_progress)
    path = demos.save(args.out / "arm_demos.npz")
    print(f"wrote {path}: {json.dumps(demos.summary())}")
    for failure in demos.failures:
        print(f"  failed goal {failure['goal']}: {failure['status']}", file=sys.stderr)
    return 0


def _arm_learn(args) -> int:
    from drake_manifold.arm.experiment import learn
    from drake_manifold.demos import DemoSet

    demos = DemoSet.load(args.demos)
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
    from drake_manifold.manifold import SkillManifold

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


def _writable(path: Path) -> Path:
    """Fail now, not after a long run, when ``path``'s folder cannot be written."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if not os.access(path.parent, os.W_OK):
        raise PermissionError(f"cannot write to {path.parent}")
    return path


def _arm_evaluate(args) -> int:
    from drake_manifold.arm.experiment import evaluate
    from drake_manifold.evaluation import write_report

    settings = _arm_settings(
        args, trials=args.trials, trajectories=args.trajectories, n_via=args.n_via
    )
    settings.check()
    _writable(args.json)
    manifold, _ = _arm_manifold(args, settings)
    if args.manifold:
        settings = _settings_of(manifold, settings)
    report, paths = evaluate(manifold, settings, show_progress=not args.no_progress)
    write_report(report, paths, args.json)
    _print_json(
        report,
        [
            "interp_rmse_mean",
            "interp_rmse_std",
            "extrap_rmse_mean",
            "extrap_rmse_std",
            "planner_time_median_s",
            "optimiser_time_median_s",
            "speedup_median",
        ],
    )
    print(f"wrote {args.json} and {args.json.with_suffix('.npz')}")
    return 0


def _arm_figures(args) -> int:
    from drake_manifold.arm.figures import draw_arm_figures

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
    from drake_manifold.evaluation import write_report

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


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
