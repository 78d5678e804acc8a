"""``drake-manifold arm ...``: the planar 3-link arm skill (the paper's §3): demos, learning,
the evaluation protocol, figures, the whole pipeline, and the creased variants."""

from __future__ import annotations

import sys
from pathlib import Path

from drake_manifold import DemoSet, InputError, SkillManifold
from drake_manifold.cli._common import (
    add_query_counts,
    add_quiet,
    add_seed,
    add_workers,
    check_grid_size,
    check_report_paths_free,
    dumps,
    output_file,
    own_help,
    print_json,
    print_wrote,
    report_files,
    write_protocol_report,
)
from drake_manifold.utils import check_distinct_files, check_output_dir, check_output_file


def add_commands(commands) -> None:
    """Register ``arm`` and its subcommands on the top-level subparsers."""
    arm = commands.add_parser("arm", help="the planar 3-link arm skill (the paper's §3)")
    own_help(arm)
    sub = arm.add_subparsers(title="arm commands")
    add_demos(sub)
    add_learn(sub)
    add_evaluate(sub)
    add_figures(sub)
    add_run(sub)
    add_creases(sub)


def add_demos(sub) -> None:
    """``arm demos``: optimal poses on a task-space grid."""
    demos = sub.add_parser("demos", help="optimal poses on a task-space grid (Drake SNOPT)")
    demos.add_argument("--out", type=Path, default=Path("out/arm"), help="output folder")
    demos.add_argument("--grid", type=int, default=30, help="grid points per task axis")
    add_workers(demos)
    add_seed(demos)
    add_quiet(demos)
    demos.set_defaults(run=run_demos)


def add_learn(sub) -> None:
    """``arm learn``: the neighbourhood graph and the tangent model."""
    learn = sub.add_parser("learn", help="neighbourhood graph + LSML tangent model")
    learn.add_argument(
        "--demos",
        type=Path,
        default=Path("out/arm/arm_demos.npz"),
        help="demo set from 'arm demos' (.npz)",
    )
    learn.add_argument("--out", type=Path, default=Path("out/arm"), help="output folder")
    learn.add_argument("--n-train", type=int, default=100, help="training poses to subsample")
    add_seed(learn)
    add_quiet(learn)
    learn.set_defaults(run=run_learn)


def add_evaluate(sub) -> None:
    """``arm evaluate``: the §3.1 protocol against the optimiser."""
    evaluate = sub.add_parser("evaluate", help="the §3.1 protocol: RMSE and time vs the optimiser")
    evaluate.add_argument(
        "--manifold",
        type=Path,
        default=None,
        help="learnt manifold (.npz); default: make demos and learn first",
    )
    add_query_counts(evaluate)
    evaluate.add_argument(
        "--json",
        type=output_file,
        default=Path("report.json"),
        help="report path; the paths go beside it as .npz",
    )
    add_seed(evaluate)
    add_quiet(evaluate)
    evaluate.set_defaults(run=run_evaluate)


def add_figures(sub) -> None:
    """``arm figures``: the paper's Fig. 1 and Fig. 2 analogues."""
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
    add_seed(figures)
    add_quiet(figures)
    figures.set_defaults(run=run_figures)


def add_run(sub) -> None:
    """``arm run``: the whole pipeline."""
    run = sub.add_parser("run", help="the whole arm pipeline: demos, learn, evaluate, figures")
    run.add_argument("--out", type=Path, default=Path("out/arm"), help="output folder")
    run.add_argument(
        "--trials",
        type=int,
        default=2,
        help="evaluation trials: each a batch of queries with new goals (as 'arm evaluate')",
    )
    add_seed(run)
    add_quiet(run)
    run.set_defaults(run=run_pipeline)


def add_creases(sub) -> None:
    """``arm creases``: the creased arms beside the plain one."""
    creases = sub.add_parser(
        "creases",
        help="the arm with a joint limit and with a keep-out wall (creased manifolds) beside "
        "the plain arm: evaluate all three, check the bars, draw the figures",
    )
    creases.add_argument(
        "--out", type=Path, default=Path("out/creases"), help="reports and figures (%(default)s)"
    )
    creases.add_argument(
        "--trials",
        type=int,
        default=2,
        help="trials: each 50 queries per kind with new goals (default %(default)s)",
    )
    creases.add_argument(
        "--figures-only", action="store_true", help="redraw the figures from the reports in --out"
    )
    creases.add_argument(
        "--skill",
        default=None,
        metavar="MODULE:CLASS",
        help="your skill instead of the arm's variants: its demos on a --grid, a creased "
        "manifold and the evaluation protocol, into --out (<skill>_creased_*.{npz,json})",
    )
    creases.add_argument("--grid", type=int, default=10, help="grid points per task axis (--skill)")
    creases.add_argument(
        "--trajectories", type=int, default=50, help="queries per trial and kind (--skill)"
    )
    add_seed(creases)
    add_quiet(creases)
    creases.set_defaults(run=run_creases)


def run_creases(args) -> int:
    # The arm face does not export the creased variants' runners: their own modules do.
    from drake_manifold.arm import compare_variants, draw_creases_figures

    if args.skill is not None:
        return run_skill_creases(args)
    settings = arm_settings(args, trials=args.trials).check()
    check_output_dir(args.out, "--out")
    args.out.mkdir(parents=True, exist_ok=True)
    if not args.figures_only:
        summary = compare_variants(settings, out_dir=args.out, show_progress=not args.no_progress)
        print(dumps({"variants": summary["variants"], "bars": summary["bars"]}))
    print_wrote(draw_creases_figures(args.out, args.out, settings))
    return 0


def run_skill_creases(args) -> int:
    """``arm creases --skill``: demos → creased manifold → evaluation of the user's skill."""
    from drake_manifold import (
        EvaluationSettings,
        LearnSettings,
        evaluate_manifold,
        learn_creased,
        load_skill,
        make_demos,
    )
    from drake_manifold.utils import skill_file

    if args.figures_only:
        raise InputError("--figures-only draws the arm's variants; it takes no --skill")
    settings = EvaluationSettings(
        trials=args.trials, trajectories=args.trajectories, seed=args.seed
    ).check()
    check_output_dir(args.out, "--out")
    skill = load_skill(args.skill)
    check_grid_size(args.grid, skill.task_dim)
    stem = args.out / f"{skill.name}_creased"
    targets = {
        "the demos in --out": Path(f"{stem}_demos.npz"),
        "the manifold in --out": Path(f"{stem}_manifold.npz"),
        **report_files(Path(f"{stem}.json"), "the report in --out"),
    }
    check_distinct_files(targets, {"--skill": skill_file(args.skill)})
    args.out.mkdir(parents=True, exist_ok=True)
    show = not args.no_progress
    demos = make_demos(skill, grid=args.grid, show_progress=show)
    demos.save(targets["the demos in --out"])
    manifold = learn_creased(demos, skill, LearnSettings(seed=args.seed))
    manifold.save(targets["the manifold in --out"])
    report, paths = evaluate_manifold(manifold, settings, show_progress=show)
    report["skill_spec"] = args.skill
    print_wrote([targets["the demos in --out"], targets["the manifold in --out"]])
    return write_protocol_report(report, paths, Path(f"{stem}.json"))


def arm_settings(args, **overrides):
    """The arm's settings seeded by ``--seed``, with these fields overridden."""
    from drake_manifold.arm import ArmSettings

    settings = ArmSettings(seed=args.seed)
    for key, value in overrides.items():
        setattr(settings, key, value)
    return settings


def run_demos(args) -> int:
    from drake_manifold.arm import generate_demos

    check_grid_size(args.grid, 2)
    check_output_dir(args.out, "--out")
    settings = arm_settings(args, grid_points=args.grid)
    demos = generate_demos(settings, workers=args.workers, show_progress=not args.no_progress)
    path = demos.save(args.out / "arm_demos.npz")
    print(f"wrote {path}: {dumps(demos.summary())}")
    for failure in demos.failures:
        print(f"  failed goal {failure['goal']}: {failure['status']}", file=sys.stderr)
    return 0


def run_learn(args) -> int:
    from drake_manifold.arm import learn

    check_output_dir(args.out, "--out")
    check_distinct_files(
        {"the manifold in --out": args.out / "arm_manifold.npz"}, {"--demos": args.demos}
    )
    demos = DemoSet.load(args.demos)
    if args.n_train > len(demos):
        raise InputError(f"--n-train {args.n_train} exceeds the {len(demos)} poses in {args.demos}")
    manifold, table = learn(demos, arm_settings(args, n_train=args.n_train))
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


def arm_manifold(args, settings):
    """``(manifold, demos)``: the ``--manifold`` file (demos None), or demos made and learnt."""
    from drake_manifold.arm import generate_demos, learn

    if getattr(args, "manifold", None):
        return SkillManifold.load(args.manifold, skill_name="three_link_arm"), None
    demos = generate_demos(settings, show_progress=not args.no_progress)
    return learn(demos, settings)[0], demos


def settings_of(manifold, settings):
    """The loaded manifold's own training settings, with this run's evaluation settings."""
    from drake_manifold.arm import ArmSettings

    trained = ArmSettings(**manifold.metadata.get("settings", {}))
    for key in ("trials", "trajectories", "n_via", "seed"):
        setattr(trained, key, getattr(settings, key))
    return trained


def run_evaluate(args) -> int:
    from drake_manifold.arm import evaluate

    settings = arm_settings(
        args, trials=args.trials, trajectories=args.trajectories, n_via=args.n_via
    )
    settings.check()
    check_output_file(args.json, "--json")
    check_distinct_files(report_files(args.json, "--json"), {"--manifold": args.manifold})
    check_report_paths_free(args.json, "--json")
    manifold, _ = arm_manifold(args, settings)
    if args.manifold:
        settings = settings_of(manifold, settings)
    report, paths = evaluate(manifold, settings, show_progress=not args.no_progress)
    return write_protocol_report(report, paths, args.json)


def run_figures(args) -> int:
    from drake_manifold.arm import ARM_FIGURE_FILES, draw_arm_figures

    check_output_dir(args.out, "--out")
    figures = {"fig1": ARM_FIGURE_FILES["fig1"]}
    if args.report is not None:
        figures["fig2"] = ARM_FIGURE_FILES["fig2"]
    check_distinct_files(
        {f"{name} in --out": args.out / file for name, file in figures.items()},
        {"--manifold": args.manifold, **report_files(args.report, "--report")},
    )
    settings = arm_settings(args)
    written = draw_arm_figures(
        args.out,
        settings,
        manifold_path=args.manifold,
        report_path=args.report,
        show_progress=not args.no_progress,
    )
    print_wrote(written)
    return 0


def run_pipeline(args) -> int:
    from drake_manifold.arm import draw_arm_figures, evaluate
    from drake_manifold.evaluation import write_report

    check_output_dir(args.out, "--out")
    # Checked now: the evaluation comes after minutes of demos and learning.
    settings = arm_settings(args, trials=args.trials).check()
    manifold, demos = arm_manifold(args, settings)
    demos.save(args.out / "arm_demos.npz")
    manifold.save(args.out / "arm_manifold.npz")
    report, paths = evaluate(manifold, settings, show_progress=not args.no_progress)
    write_report(report, paths, args.out / "report.json")
    draw_arm_figures(
        args.out / "figures", settings, manifold=manifold, demos=demos, report=report, paths=paths
    )
    print_json(report, ["interp_rmse_mean", "extrap_rmse_mean", "speedup_median"])
    print(f"outputs in {args.out}")
    return 0
