"""The commands for any skill: ``demos``, ``learn``, ``evaluate`` and ``figures``, each with
``--skill MODULE:CLASS`` naming the user's :class:`~drake_manifold.Skill` subclass."""

from __future__ import annotations

import argparse
from pathlib import Path

from drake_manifold import (
    DemoSet,
    EvaluationSettings,
    InputError,
    LearnSettings,
    check_demos_for,
    evaluate_manifold,
    learn_creased,
    learn_manifold,
    load_manifold,
    load_skill,
    make_demos,
)
from drake_manifold.cli._common import (
    add_query_counts,
    add_quiet,
    add_seed,
    check_grid_size,
    check_report_paths_free,
    dumps,
    print_json,
    print_wrote,
    report_files,
    write_protocol_report,
)
from drake_manifold.evaluation import load_report
from drake_manifold.io import sha256_of
from drake_manifold.pipeline import check_learnt_from
from drake_manifold.utils import (
    check_distinct_files,
    check_output_dir,
    check_output_file,
    positive_int,
    skill_file,
)


def add_skill_option(parser: argparse.ArgumentParser) -> None:
    """``--skill MODULE:CLASS`` (required): the user's skill, as :func:`load_skill` reads it."""
    parser.add_argument(
        "--skill",
        required=True,
        metavar="MODULE:CLASS",
        help="your Skill subclass, e.g. mypackage.skills:PlanarArm or path/to/file.py:PlanarArm "
        "(built with no arguments)",
    )


def skill_command(commands, name: str, help_text: str, run) -> argparse.ArgumentParser:
    """A top-level command on a user skill, with ``--skill`` and ``--no-progress``."""
    parser = commands.add_parser(name, help=f"{help_text} (--skill MODULE:CLASS)")
    add_skill_option(parser)
    add_quiet(parser)
    parser.set_defaults(run=run)
    return parser


def add_commands(commands) -> None:
    """Register ``demos``, ``learn``, ``evaluate`` and ``figures`` on the top-level subparsers."""
    demos = skill_command(
        commands, "demos", "optimal demos of your skill on a task-space grid", run_demos
    )
    demos.add_argument("--grid", type=int, default=10, help="grid points per task axis")
    demos.add_argument("--out", type=Path, default=Path("out"), help="output folder")
    demos.add_argument("--workers", type=positive_int, default=1, help="parallel joblib workers")

    learn = skill_command(
        commands, "learn", "graph + model selection + fit: your skill's manifold", run_learn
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
    learn.add_argument(
        "--restarts",
        type=int,
        default=LearnSettings.n_restarts,
        help="restarts per fit (default %(default)s, LearnSettings' own)",
    )
    learn.add_argument("--n-via", type=int, default=30, help="via points of planned paths")
    learn.add_argument(
        "--no-chart",
        action="store_true",
        help="skip the sensitivity chart (the optimiser's dq*/dx at every training pose): "
        "the manifold then plans with the LSML geodesic instead of the chart geodesic",
    )
    learn.add_argument(
        "--chart-poses",
        type=positive_int,
        default=LearnSettings.chart_poses,
        help="training poses the sensitivity chart is fitted on, at most (a seeded subsample)",
    )
    learn.add_argument(
        "--creased",
        action="store_true",
        help="one chart per active set of the demos' inequalities, joined at exact crease "
        "points (for a skill whose active constraints change across the region; the other "
        "commands read either kind of manifold file)",
    )
    add_seed(learn)

    evaluate = skill_command(
        commands,
        "evaluate",
        "interpolation/extrapolation queries vs the optimiser",
        run_evaluate,
    )
    evaluate.add_argument("--manifold", type=Path, required=True, help="manifold (from 'learn')")
    add_query_counts(evaluate)
    evaluate.add_argument(
        "--json", type=Path, default=Path("report.json"), help="report (paths beside it, .npz)"
    )
    add_seed(evaluate)

    add_plan_command(commands)

    figures = skill_command(commands, "figures", "manifold and evaluation figures", run_figures)
    figures.add_argument("--demos", type=Path, required=True, help="demo file (from 'demos')")
    figures.add_argument("--manifold", type=Path, required=True, help="manifold (from 'learn')")
    figures.add_argument("--report", type=Path, default=None, help="report (.json with its .npz)")
    figures.add_argument("--out", type=Path, default=Path("out/figures"), help="output folder")


def run_demos(args) -> int:
    """``demos``: the skill's optimal demos on a grid, to OUT/<skill>_demos.npz."""
    skill = load_skill(args.skill)
    check_grid_size(args.grid, skill.task_dim)
    out = check_output_file(args.out / f"{skill.name}_demos.npz", "--out")
    check_distinct_files({"the demos in --out": out}, {"--skill": skill_file(args.skill)})
    # With --workers, each worker loads the skill again from --skill (make_demos).
    demos = make_demos(
        skill,
        grid=args.grid,
        workers=args.workers,
        show_progress=not args.no_progress,
        metadata={"skill_spec": args.skill, "grid_points": args.grid},
    )
    print(f"wrote {demos.save(out)}: {dumps(demos.summary())}")
    return 0


def run_learn(args) -> int:
    """``learn``: model selection and fit, to OUT/<skill>_manifold.npz."""
    skill = load_skill(args.skill)
    out = check_output_file(args.out / f"{skill.name}_manifold.npz", "--out")
    check_distinct_files(
        {"the manifold in --out": out}, {"--demos": args.demos, "--skill": skill_file(args.skill)}
    )
    settings = LearnSettings(
        n_train=args.n_train,
        seed=args.seed,
        k_neighbours=args.k,
        n_rbf_grid=tuple(args.n_rbf),
        reg_grid=tuple(args.reg),
        rbf_scale_grid=tuple(args.rbf_scale),
        n_restarts=args.restarts,
        n_via=args.n_via,
        chart=not args.no_chart,
        chart_poses=args.chart_poses,
    )
    learn = learn_creased if args.creased else learn_manifold
    settings.check()
    demos = DemoSet.load(args.demos)
    metadata = {"skill_spec": args.skill, "demos_digest": demos.digest()}
    manifold = learn(demos, skill, settings, metadata=metadata, show_progress=not args.no_progress)
    print(f"wrote {manifold.save(out)}: {dumps(manifold.metadata['selected'])}")
    default = manifold.default_planner
    print(f"default planner: {default} ({manifold.planners[default]})")
    return 0


def run_evaluate(args) -> int:
    """``evaluate``: the evaluation protocol, to the ``--json`` report (paths beside it)."""
    settings = EvaluationSettings(
        trials=args.trials, trajectories=args.trajectories, n_via=args.n_via, seed=args.seed
    ).check()
    check_output_file(args.json, "--json")
    check_distinct_files(
        report_files(args.json, "--json"),
        {"--manifold": args.manifold, "--skill": skill_file(args.skill)},
    )
    check_report_paths_free(args.json, "--json")
    skill = load_skill(args.skill)
    manifold = load_manifold(args.manifold, skill)
    manifold_sha256 = sha256_of(args.manifold)
    report, paths = evaluate_manifold(manifold, settings, show_progress=not args.no_progress)
    report["skill_spec"] = args.skill
    report["manifold_sha256"] = manifold_sha256
    status = write_protocol_report(report, paths, args.json)
    # The planner the headline is of, its own time beside the whole call's, and the
    # planners reported beside it.
    beside = [name for name in report.get("planners", {}) if name != report.get("planner")]
    print_json(report, ["planner", "planner_inner_time_median_s", *beside])
    return status


def add_plan_command(commands) -> None:
    """``plan``: from the optimal pose at a start goal to a task goal on a manifold file."""
    plan = skill_command(
        commands,
        "plan",
        "plan from the optimal pose at --start to the task goal --goal on a manifold "
        "(plain or creased), without the optimiser",
        run_plan,
    )
    plan.add_argument("--manifold", type=Path, required=True, help="manifold (from 'learn')")
    plan.add_argument(
        "--start", type=float, nargs="+", required=True, help="start task goal (d numbers)"
    )
    plan.add_argument("--goal", type=float, nargs="+", required=True, help="task goal (d numbers)")
    plan.add_argument("--out", type=Path, default=None, help="the planned path (.npz)")


def run_plan(args) -> int:
    """``plan``: ``plan_to_goal`` on the manifold file; prints the path's summary (JSON)
    and with ``--out`` writes the path. Exits 1 when the path did not converge."""
    import time

    import numpy as np

    from drake_manifold.io import save_npz
    from drake_manifold.planning.creases import path_violation

    if args.out is not None:
        check_output_file(args.out, "--out")
        check_distinct_files(
            {"the path in --out": args.out},
            {"--manifold": args.manifold, "--skill": skill_file(args.skill)},
        )
    skill = load_skill(args.skill)
    for flag, value in (("--start", args.start), ("--goal", args.goal)):
        if len(value) != skill.task_dim or not np.all(np.isfinite(value)):
            raise InputError(
                f"{flag} needs {skill.task_dim} finite numbers ({', '.join(skill.task_names)}), "
                f"got {' '.join(str(v) for v in value)}"
            )
    manifold = load_manifold(args.manifold, skill)
    q_start = skill.solve(np.array(args.start)).raise_if_failed().q
    start = time.perf_counter()
    path, goal = manifold.plan_to_goal(q_start, np.array(args.goal))
    elapsed = time.perf_counter() - start
    summary = {
        "skill": skill.name,
        "converged": bool(path.converged),
        "planner_time_s": elapsed,
        "task_error": float(goal.task_error),
        "length": float(path.length),
        "crossings": len(getattr(path, "crossings", [])),
        "violation": path_violation(skill, path.path)
        if callable(getattr(skill, "constraint_margins", None))
        else None,
        "reason": getattr(path, "reason", "") or "",
    }
    print(dumps(summary))
    if args.out is not None:
        arrays = {"path": path.path, "goal_pose": goal.pose}
        print_wrote([save_npz(args.out, "planned_path", 1, arrays, summary)])
    return 0 if path.converged else 1


#: What the evaluation figure needs of a report and of its planned paths.
FIGURE_REPORT_KEYS = (
    "interp_rmse_mean",
    "interp_rmse_std",
    "extrap_rmse_mean",
    "extrap_rmse_std",
    "planner_time_median_s",
    "task_goal_planner_time_median_s",
    "optimiser_time_median_s",
    "n_via_points",
)
FIGURE_PATH_KEYS = ("interp_paths", "extrap_paths")


def run_figures(args) -> int:
    """``figures``: the manifold figure, and the evaluation figure with ``--report``. Every
    input is read and checked against the skill before any figure is written."""
    from drake_manifold.visualization import (
        draw_evaluation_figure,
        draw_manifold_figure,
        save_figure,
    )

    check_output_dir(args.out, "--out")
    skill = load_skill(args.skill)
    targets = {
        "the manifold figure in --out": args.out / f"{skill.name}_manifold.png",
        "the evaluation figure in --out": args.out / f"{skill.name}_evaluation.png"
        if args.report is not None
        else None,
    }
    check_distinct_files(
        targets,
        {
            "--demos": args.demos,
            "--manifold": args.manifold,
            **report_files(args.report, "--report"),
            "--skill": skill_file(args.skill),
        },
    )
    demos = check_demos_for(DemoSet.load(args.demos), skill)
    manifold = load_manifold(args.manifold, skill)
    if (manifold.joint_dim, manifold.task_dim) != (skill.joint_dim, skill.task_dim):
        raise InputError(
            f"{args.manifold}: a manifold of {manifold.joint_dim} joints and a "
            f"{manifold.task_dim}-D task, but {skill.name} has {skill.joint_dim} joints and a "
            f"{skill.task_dim}-D task; learn it again"
        )
    report = paths = None
    if args.report is not None:
        report, paths = load_report(
            args.report,
            FIGURE_REPORT_KEYS,
            FIGURE_PATH_KEYS,
            what=f"evaluation report of {skill.name}",
            skill=skill.name,
            joint_dim=skill.joint_dim,
        )
    check_figure_inputs(args, demos, manifold, report)
    fig = draw_manifold_figure(demos, manifold)
    written = [save_figure(fig, targets["the manifold figure in --out"])]
    if report is not None:
        fig = draw_evaluation_figure(report, paths, skill, grid_x=demos.x)
        written.append(save_figure(fig, targets["the evaluation figure in --out"]))
    print_wrote(written)
    return 0


def check_figure_inputs(args, demos: DemoSet, manifold, report: dict | None) -> None:
    """Refuse ``--demos`` other than those the ``--manifold`` was learnt from, and a
    ``--report`` evaluated on another manifold file: the figures would draw two sets. Files
    written before these records existed (no ``demos_digest`` / ``manifold_sha256``) are
    not checked."""
    check_learnt_from(demos, manifold, f"--demos {args.demos}", f"--manifold {args.manifold}")
    evaluated_on = None if report is None else report.get("manifold_sha256")
    if evaluated_on is not None and evaluated_on != sha256_of(args.manifold):
        raise InputError(
            f"--report {args.report} evaluates another manifold file than --manifold "
            f"{args.manifold}; give the manifold given to 'evaluate'"
        )
