"""``drake-manifold bench``: the planner against the optimiser (and the learnt baselines) on
fixed seeds, a stored run to compare with, and the humanoid's push-recovery table.

Exit status: 1 when any bar fails (every ``FAIL`` line printed: a ratio, an RMSE, a baselines
or a candidate planner's bar), or (with ``--compare``) when one regressed beyond its
tolerance against the stored run.
"""

from __future__ import annotations

from pathlib import Path

from drake_manifold import InputError
from drake_manifold.cli._common import add_quiet, output_file, tolerance
from drake_manifold.utils import (
    check_distinct_files,
    check_output_file,
    non_negative_int,
    positive_int,
)

#: The push-recovery table: a benchmark of its own, run alone (it walks the humanoid).
WALK_PUSH = "walk-push"


def add_commands(commands) -> None:
    """Register ``bench`` on the top-level subparsers."""
    from drake_manifold.bench import BENCHMARKS

    bench = commands.add_parser(
        "bench",
        help="planner vs regression and optimiser: medians, ratios and RMSE against the bars",
        description="Times each planner, the regression and the warm optimiser side by side "
        "on the same queries and fixed seeds; exits 1 when a ratio or an RMSE falls short of "
        "its bar.",
    )
    bench.add_argument(
        "names",
        nargs="*",
        metavar="NAME",
        help=f"benchmarks to run (default all: {', '.join(BENCHMARKS)}); {WALK_PUSH}: the "
        "push-recovery table (slow; run on its own)",
    )
    bench.add_argument("--quick", action="store_true", help="small settings, loose bounds")
    bench.add_argument("--json", type=output_file, default=None, help="write the results (JSON)")
    bench.add_argument(
        "--seed",
        type=non_negative_int,
        default=None,
        help="query seed of every benchmark (default: each one's fixed seed)",
    )
    bench.add_argument(
        "--workers",
        type=positive_int,
        default=None,
        help="joblib processes of the walks benchmark's short campaign (default: 1 with "
        "--quick, else every CPU)",
    )
    add_quiet(bench)
    add_run_options(bench)
    bench.set_defaults(run=run)


def add_run_options(bench) -> None:
    """The baselines, user-skill and stored-run (save, compare, tolerances) options."""
    from drake_manifold.bench import DEFAULT_RATIO_TOLERANCE, DEFAULT_RMSE_TOLERANCE

    bench.add_argument(
        "--baselines",
        action="store_true",
        help="the planners against the learnt baselines (regression, nearest demo, ProMP, ...) "
        "on the same queries, on seeds 0, 1, 2 (quick: 0, the KHR-1HV one step of seed 5; --seed: "
        "that one); a progress bar per table",
    )
    bench.add_argument(
        "--skill",
        default=None,
        metavar="MODULE:CLASS",
        help="with --baselines: your skill instead of the shipped ones (needs --demos and "
        "--manifold, from 'demos' and 'learn')",
    )
    bench.add_argument("--demos", type=Path, default=None, help="--skill's demo file")
    bench.add_argument(
        "--manifold",
        type=Path,
        default=None,
        help="--skill's manifold file, smooth or creased ('learn' or 'learn --creased'; a "
        "creased one's own planner is the default row)",
    )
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
        type=tolerance,
        default=DEFAULT_RATIO_TOLERANCE,
        help=f"relative loss allowed on a time ratio (default {DEFAULT_RATIO_TOLERANCE})",
    )
    bench.add_argument(
        "--rmse-tolerance",
        type=tolerance,
        default=DEFAULT_RMSE_TOLERANCE,
        help=f"relative growth allowed on an RMSE (default {DEFAULT_RMSE_TOLERANCE})",
    )


def run(args) -> int:
    """``bench [NAME ...]``: the suite, the baselines tables or the push-recovery table."""
    from drake_manifold.bench import (
        BENCHMARKS,
        format_baselines,
        format_table,
        run_baseline_benchmarks,
        run_benchmarks,
        strict,
    )
    from drake_manifold.io import write_json

    # A name given twice is one benchmark, run once (in the order first given).
    args.names = list(dict.fromkeys(args.names))
    if WALK_PUSH in args.names:
        return run_walk_push(args)
    unknown = sorted(set(args.names) - set(BENCHMARKS))
    if unknown:
        known = sorted([*BENCHMARKS, WALK_PUSH])
        raise InputError(f"unknown benchmark(s) {unknown}; choose from {known}")
    stored = check_before_work(args)
    if args.skill is not None or args.demos is not None or args.manifold is not None:
        result = run_user_skill(args)
    elif getattr(args, "baselines", False):
        seeds = None if args.seed is None else (args.seed,)
        result = run_baseline_benchmarks(
            args.names or None, quick=args.quick, seeds=seeds, progress=not args.no_progress
        )
        print(format_baselines(result))
    else:
        result = run_benchmarks(
            args.names or None,
            quick=args.quick,
            seed=args.seed,
            progress=not args.no_progress,
            workers=args.workers,
        )
        print(format_table(result))
    if args.json:
        write_json(args.json, strict(result))
        print(f"wrote {args.json}")
    return finish_run(args, result, stored)


def run_user_skill(args) -> dict:
    """``bench --baselines --skill S --demos D --manifold M``: a user skill's table."""
    from drake_manifold.bench import format_baselines, run_skill_baselines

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


def check_before_work(args) -> dict | None:
    """Every option checked before the long work starts: the tolerances, the outputs
    (writable, none of them the same file or the stored run), and the stored run (read,
    its figures checked, its settings those of this run). Returns the stored run (or None)."""
    from drake_manifold.bench import (
        baseline_seeds,
        check_comparable,
        check_tolerance,
        load_run,
        planned_run,
    )

    for flag in ("--ratio-tolerance", "--rmse-tolerance"):
        check_tolerance(getattr(args, flag[2:].replace("-", "_")), flag)
    outputs = {"--save": getattr(args, "save", None), "--json": args.json}
    check_distinct_files(outputs, {"--compare": getattr(args, "compare", None)})
    for flag, path in outputs.items():
        if path is not None:
            check_output_file(path, flag)
    if getattr(args, "compare", None) is None:
        return None
    stored = load_run(args.compare)
    baselines = bool(getattr(args, "baselines", False))
    seeds = baseline_seeds(args.quick, None if args.seed is None else (args.seed,))
    check_comparable(stored, planned_run(args.quick, args.seed, seeds, baselines))
    settings = stored.get("settings") or {}
    for key, now in (("names", args.names), ("skill", args.skill)):
        if key in settings and settings[key] != now:
            raise InputError(
                f"--compare {args.compare} stores a run of {key} {settings[key]!r}, this run's "
                f"are {now!r}: rerun with the stored run's settings"
            )
    return stored


def finish_run(args, result: dict, stored: dict | None) -> int:
    """Store the run (``--save``) and give the exit status: the bars' verdict, or with a
    stored run the comparison's (1 naming every regression)."""
    from drake_manifold.bench import comparable_metrics, compare_runs, save_run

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
    old, new = comparable_metrics(stored), comparable_metrics(result)
    missing = sorted(set(old) - set(new))  # a row that vanished is no "no regression"
    print(
        f"compared with {args.compare} (ratio tolerance {args.ratio_tolerance:g}, "
        f"RMSE tolerance {args.rmse_tolerance:g}): {len(old) - len(missing)} of {len(old)} "
        "stored metrics, "
        + ("no regression" if not regressions else f"{len(regressions)} regression(s)")
    )
    for regression in regressions:
        print(f"REGRESSED {regression}")
    for name in missing:
        print(f"MISSING {name} (stored, not measured by this run)")
    return 1 if regressions or missing else 0


def run_walk_push(args) -> int:
    """``bench walk-push``: the push-recovery table (reactive vs per-step planner)."""
    from drake_manifold.humanoid.experiment import (
        QUICK_SETTINGS,
        format_push_table,
        push_benchmark,
    )

    if args.names != [WALK_PUSH]:
        raise InputError(f"run {WALK_PUSH} on its own: drake-manifold bench {WALK_PUSH}")
    ignored = [
        flag
        for flag in ("--compare", "--save", "--baselines", "--skill", "--demos", "--manifold")
        if getattr(args, flag[2:], None) not in (None, False)
    ]
    if ignored:
        raise InputError(
            f"bench {WALK_PUSH} takes --quick, --seed, --json and --no-progress; not {ignored}"
        )
    settings = dict(QUICK_SETTINGS) if args.quick else {}
    if args.seed is not None:
        settings["seeds"] = (args.seed,)
    result = push_benchmark(json_path=args.json, progress=not args.no_progress, **settings)
    print(format_push_table(result))
    if args.json:
        print(f"wrote {args.json}")
    return 0 if all(result["passed"].values()) else 1
