"""``drake-manifold humanoid ...``: the KHR-1HV stepping skills (the paper's §4): demos,
learning the phase manifolds, the optimiser's sensitivities, evaluation and figures."""

from __future__ import annotations

import argparse
from pathlib import Path

from drake_manifold.cli._common import (
    add_quiet,
    add_seed,
    add_workers,
    check_report_paths_free,
    dumps,
    output_file,
    own_help,
    print_json,
    print_wrote,
    report_files,
)
from drake_manifold.humanoid.skills import DEMO_STEPS, DEMO_VIA_POINTS
from drake_manifold.utils import (
    check_dask_address,
    check_distinct_files,
    check_output_dir,
    check_output_file,
    check_result_size,
)

#: The keys of a humanoid evaluation report that ``humanoid evaluate`` prints.
HUMANOID_REPORT_KEYS = [
    "swing_rmse_deg_mean",
    "weight_shift_rmse_deg_mean",
    "foothold_error_m_max",
    "com_margin_m_min",
    "planner_step_time_median_s",
    "optimiser_step_time_median_s",
    "speedup_median",
]


def add_commands(commands) -> None:
    """Register ``humanoid`` and its subcommands on the top-level subparsers."""
    humanoid = commands.add_parser("humanoid", help="the KHR-1HV stepping skills (paper §4)")
    own_help(humanoid)
    sub = humanoid.add_subparsers(title="humanoid commands")
    add_demos(sub)
    add_learn(sub)
    add_evaluate(sub)
    add_sensitivities(sub)
    add_figures(sub)


def add_demos(sub) -> None:
    """``humanoid demos``: optimal stepping demos of both phases."""
    demos = sub.add_parser("demos", help="optimal stepping demos (swing and weight shift)")
    demos.add_argument(
        "--steps", type=int, default=DEMO_STEPS, help="demonstrated steps (%(default)s shipped)"
    )
    demos.add_argument(
        "--via",
        type=int,
        default=DEMO_VIA_POINTS,
        help="via points per phase (%(default)s shipped)",
    )
    demos.add_argument("--out", type=Path, default=Path("out/humanoid"), help="output folder")
    add_workers(demos)
    demos.add_argument(
        "--dask-scheduler",
        default=None,
        metavar="ADDRESS",
        help="run the solves on a Dask cluster (e.g. tcp://host:8786)",
    )
    add_seed(demos)
    add_quiet(demos)
    demos.set_defaults(run=run_demos)


def add_learn(sub) -> None:
    """``humanoid learn``: the default phase manifolds, with model selection."""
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
    add_workers(learn, "parallel workers for the demos")
    add_seed(learn)
    add_quiet(learn)
    learn.set_defaults(run=run_learn)


#: Why ``humanoid evaluate/figures`` default to seed 1 (every other ``--seed`` is 0).
EVAL_SEED_WHY = (
    ": the protocol's evaluation seed, HumanoidSettings.eval_seed; the demos are drawn with "
    "seed 0, and docs/results.md reports the steps of seed 1"
)


def add_evaluate(sub) -> None:
    """``humanoid evaluate``: random steps, planner against optimiser."""
    evaluate = sub.add_parser(
        "evaluate", help="random steps planned on the manifolds vs the optimiser (paper §4)"
    )
    evaluate.add_argument(
        "--trials",
        type=int,
        default=50,
        help="trials: each a random step (start and target footholds) planned on the "
        "manifolds and solved by the optimiser",
    )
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
    add_swing_mode(evaluate)
    add_seed(evaluate, default=1, what="seed of the random steps", why=EVAL_SEED_WHY)
    add_quiet(evaluate)
    evaluate.set_defaults(run=run_evaluate)


def add_sensitivities(sub) -> None:
    """``humanoid sensitivities``: the optimiser's dq*/dx at the demos."""
    sensitivities = sub.add_parser(
        "sensitivities",
        help="the optimiser's sensitivities dq*/dx at the demos (for the sensitivity chart)",
        description="Eight warm-started precise solves per demo pose (central differences "
        "along the four task axes), with active-set and one-sided-difference checks; "
        "writes khr1hv_{swing,weight_shift}_sensitivities.npz. Copy them to "
        "drake_manifold/data to ship them.",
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
    add_quiet(sensitivities)
    sensitivities.set_defaults(run=run_sensitivities)


def add_figures(sub) -> None:
    """``humanoid figures``: the paper's Fig. 3 and Fig. 4 analogues."""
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
    add_swing_mode(figures)
    add_seed(figures, default=1, what="seed of the random steps", why=EVAL_SEED_WHY)
    add_quiet(figures)
    figures.set_defaults(run=run_figures)


def add_swing_mode(parser: argparse.ArgumentParser) -> None:
    from drake_manifold.humanoid.planning import SWING_MODES

    parser.add_argument(
        "--swing-mode",
        choices=SWING_MODES,
        default="anchors",
        help="plan the swing by demo-anchor transport or by geodesics",
    )


def humanoid_settings(args):
    """The protocol's settings from the options: ``--seed`` seeds the evaluation's queries
    where there are ``--trials``, else the demos."""
    from drake_manifold.humanoid.experiment import HumanoidSettings

    settings = HumanoidSettings(swing_mode=getattr(args, "swing_mode", "anchors"))
    if hasattr(args, "trials"):
        settings.trials, settings.eval_seed = args.trials, args.seed
    else:
        settings.seed = args.seed
    return settings


def step_demo_files(folder) -> dict:
    """The files ``load_step_demos(folder)`` reads, labelled as ``--demos``' (none: None)."""
    from drake_manifold.humanoid.skills import DEMOS_MANIFEST

    if folder is None:
        return {}
    return {f"--demos' {n}": folder / n for n in ("swing.npz", "weight_shift.npz", DEMOS_MANIFEST)}


def run_learn(args) -> int:
    from drake_manifold.humanoid.experiment import models_folder_files, regenerate_default_models
    from drake_manifold.humanoid.skills import load_step_demos

    check_output_dir(args.out, "--out")
    check_distinct_files(
        {f"{name} in --out": path for name, path in models_folder_files(args.out).items()},
        step_demo_files(args.demos),
    )
    demos = None if args.demos is None else load_step_demos(args.demos)
    result = regenerate_default_models(
        args.out,
        humanoid_settings(args),
        demos=demos,
        workers=args.workers,
        show_progress=not args.no_progress,
    )
    print(dumps({"files": result["files"], "selected": result["selected"]}))
    return 0


def models_planner(args, settings):
    """A step planner on the manifolds in ``--models``, or None (the shipped ones)."""
    from drake_manifold.humanoid import StepPlanner
    from drake_manifold.humanoid.experiment import load_models, planner_options

    if args.models is None:
        return None
    models = load_models(args.models)
    return StepPlanner(models["swing"], models["weight_shift"], **planner_options(settings))


def run_evaluate(args) -> int:
    from drake_manifold.humanoid.experiment import models_folder_files, run

    settings = humanoid_settings(args)
    check_output_file(args.json, "--json")
    where = "the shipped" if args.models is None else "--models'"
    models = models_folder_files(args.models)
    check_distinct_files(
        report_files(args.json, "--json"),
        {f"{where} {name}": path for name, path in models.items()},
    )
    check_report_paths_free(args.json, "--json")
    report = run(
        settings,
        planner=models_planner(args, settings),
        trials=args.trials,
        json_path=args.json,
        show_progress=not args.no_progress,
    )
    print_json(report, HUMANOID_REPORT_KEYS)
    print(f"wrote {' and '.join(str(p) for p in report_files(args.json, '--json').values())}")
    return 0


def run_figures(args) -> int:
    from drake_manifold.humanoid.experiment import HUMANOID_FIGURE_FILES, draw_humanoid_figures

    check_output_dir(args.out, "--out")
    check_distinct_files(
        {f"{name} in --out": args.out / file for name, file in HUMANOID_FIGURE_FILES.items()},
        report_files(args.report, "--report"),
    )
    written = draw_humanoid_figures(
        args.out,
        humanoid_settings(args),
        report_path=args.report,
        show_progress=not args.no_progress,
    )
    print_wrote(written)
    return 0


def run_demos(args) -> int:
    from drake_manifold.humanoid.skills import write_step_demos

    # Two phases of --steps demos, each --via poses of the robot's 19 joints.
    check_result_size((2, args.steps, args.via, 19), "the demos' poses (--steps x --via)")
    check_output_dir(args.out, "--out")
    if args.dask_scheduler is not None:
        check_dask_address(args.dask_scheduler)
    summary = write_step_demos(
        args.out,
        n_steps=args.steps,
        seed=args.seed,
        n_via=args.via,
        workers=args.workers,
        dask_scheduler=args.dask_scheduler,
        progress=not args.no_progress,
    )
    print(dumps(summary))
    return 0


def run_sensitivities(args) -> int:
    from drake_manifold.humanoid import write_sensitivities
    from drake_manifold.humanoid.skills import load_step_demos

    check_output_dir(args.out, "--out")
    demos = None if args.demos is None else load_step_demos(args.demos)
    result = write_sensitivities(args.out, demos, show_progress=not args.no_progress)
    print(dumps(result))
    return 0
