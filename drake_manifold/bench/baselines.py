"""``drake-manifold bench --baselines``: the planners and the baselines side by side.

:func:`run_baseline_benchmarks` runs :func:`~drake_manifold.arm.baselines.compare_arm` and
:func:`~drake_manifold.humanoid.experiment.compare_humanoid` on each seed, in one process,
on the same queries, and collects the comparison bars (the default planner's interpolation and
extrapolation RMSE below every learnt baseline's; its time at most
:data:`MAX_TIME_RATIO` × the regression's). :func:`format_baselines` prints the tables.
"""

from __future__ import annotations

from drake_manifold.baselines.comparison import PLANNER

#: The planner may take at most this many times the regression's time (median ratio).
MAX_TIME_RATIO = 10.0
#: Seeds of the full run (the quick run uses the first).
SEEDS = (0, 1, 2)
#: Random KHR-1HV steps per query kind and seed (quick: 2). Three were too few: one step
#: whose start lies 6 mm outside the learnt box decided a whole cell's mean.
HUMANOID_TRIALS = 10
#: The quick run's KHR-1HV steps per query kind, on :data:`QUICK_HUMANOID_SEED` unless a seed
#: is given. Seed 0's first extrapolated step has no ground truth (the optimiser stops at its
#: iteration limit at the start foothold), so a quick run on seed 0 had no extrapolation
#: table at all; seed 5's first steps of both kinds have one.
HUMANOID_QUICK_TRIALS = 1
QUICK_HUMANOID_SEED = 5


def baseline_seeds(quick: bool = False, seeds: tuple[int, ...] | None = None) -> tuple[int, ...]:
    """The seeds a baselines run records: ``seeds`` if given, else :data:`SEEDS` (quick:
    its first)."""
    return tuple(seeds) if seeds is not None else (SEEDS[:1] if quick else SEEDS)


def _arm_settings(seed: int, quick: bool):
    from drake_manifold.arm.experiment import ArmSettings

    settings = ArmSettings(seed=seed)
    settings.trials, settings.trajectories = 1, (6 if quick else 12)
    if quick:
        settings.grid_points = 20
        settings.n_rbf_grid, settings.reg_grid, settings.rbf_scale_grid = (20,), (1e-3,), (8.0,)
    return settings


def _arm_table(seed: int, quick: bool, demos, progress: bool = False) -> dict:
    from drake_manifold.arm.baselines import compare_arm

    settings = _arm_settings(seed, quick)
    return compare_arm(
        settings, demos, kinematic_trajopt_queries=1 if quick else 2, show_progress=progress
    )


def _humanoid_tables(seed: int, quick: bool, progress: bool = False) -> dict:
    from drake_manifold.humanoid.experiment.baselines import compare_humanoid

    trials = HUMANOID_QUICK_TRIALS if quick else HUMANOID_TRIALS
    result = compare_humanoid(trials=trials, seed=seed, show_progress=progress)
    skipped = len(result["skipped_steps"])  # no ground truth for the planner's own path
    return {
        f"KHR-1HV {phase.replace('_', ' ')}": {**table, "skipped_steps": skipped}
        for phase, table in result["phases"].items()
    }


def run_baseline_benchmarks(
    names: list[str] | None = None,
    quick: bool = False,
    seeds: tuple[int, ...] | None = None,
    progress: bool = True,
) -> dict:
    """``{"baselines": {table name: summary}, "passed": bool, ...}`` for the named skills
    (``"arm"``, ``"humanoid"``; default both) on each seed (default :data:`SEEDS`, quick:
    the first; the humanoid's quick tables use :data:`QUICK_HUMANOID_SEED`). Each summary is
    a :func:`~drake_manifold.baselines.comparison.summarise_methods`
    table with its ``bars`` (none for whole steps: the bars are per phase) and its
    candidates' ``candidate_bars``; ``passed`` is :func:`all_bars_passed` (every bar of
    the default planners). ``progress``: a bar per table on stderr (with one
    inside each table's queries)."""
    from drake_manifold.utils.progress import progress as progress_bar

    names = names or ["arm", "humanoid"]
    given_seeds = seeds is not None
    seeds = baseline_seeds(quick, seeds)
    tables: dict[str, dict] = {}
    arm_demos = None
    if "arm" in names:
        from drake_manifold.arm.experiment import generate_demos

        # The demo grid does not depend on the seed (the training subsample does).
        arm_demos = generate_demos(_arm_settings(seeds[0], quick), show_progress=progress)
    jobs = [(seed, name) for seed in seeds for name in ("arm", "humanoid") if name in names]
    if quick and not given_seeds:
        jobs = [(QUICK_HUMANOID_SEED if name == "humanoid" else s, name) for s, name in jobs]
    for seed, name in progress_bar(jobs, "bench --baselines", enabled=progress):
        if name == "arm":
            tables[f"arm seed {seed}"] = _arm_table(seed, quick, arm_demos, progress)
        else:
            for title, table in _humanoid_tables(seed, quick, progress).items():
                tables[f"{title} seed {seed}"] = table
    result = {"baselines": tables, "quick": quick, "seeds": list(seeds)}
    return {**result, "passed": all_bars_passed(result)}


def all_bars_passed(result: dict) -> bool:
    """Whether every bar of the default planners passed (each table's ``bars``, which
    :func:`format_baselines` prints as ``ok`` or ``FAIL``, so a ``FAIL`` line and exit
    status 0 never go together). The candidates' ``candidate_bars`` (the paper's LSML
    geodesic beside a chart default, ...) are reported beside, as ``ok`` or ``short``: a
    planner that is not the default cannot fail the run."""
    return all(
        check["passed"]
        for table in result["baselines"].values()
        for check in table.get("bars", {}).values()
    )


def run_skill_baselines(
    spec: str, demos_path, manifold_path, quick: bool = False, seeds: tuple[int, ...] | None = None
) -> dict:
    """:func:`run_baseline_benchmarks`'s result for a user skill (``MODULE:CLASS``, see
    :func:`~drake_manifold.pipeline.load_skill`), its demo file and the manifold learnt
    from it, smooth or creased (``learn`` or ``learn --creased``, read by its file's kind):
    :func:`~drake_manifold.baselines.skill.compare_skill` on each query seed (6 queries per
    kind quick, else 12). A file of neither kind raises
    :class:`~drake_manifold.errors.DataFileError` naming both."""
    from drake_manifold.baselines.skill import compare_skill
    from drake_manifold.evaluation.queries import EvaluationSettings
    from drake_manifold.pipeline import check_demos_for, check_learnt_from, load_skill
    from drake_manifold.skills.demos import DemoSet

    skill = load_skill(spec)
    demos = check_demos_for(DemoSet.load(demos_path), skill)
    manifold = load_either_manifold(manifold_path, skill)
    check_learnt_from(demos, manifold, f"--demos {demos_path}", f"--manifold {manifold_path}")
    seeds = baseline_seeds(quick, seeds)
    settings = EvaluationSettings(trials=1, trajectories=6 if quick else 12, n_via=manifold.n_via)
    per_seed = compare_skill(manifold, demos, seeds, settings)
    tables = {f"{skill.name} seed {seed}": table for seed, table in per_seed.items()}
    result = {"baselines": tables, "quick": quick, "seeds": list(seeds)}
    return {**result, "passed": all_bars_passed(result)}


def load_either_manifold(path, skill):
    """:func:`~drake_manifold.pipeline.load_manifold` (a smooth or a creased manifold, by the
    file's kind), whose refusal of a file of another kind names both kinds it reads."""
    from drake_manifold.errors import DataFileError
    from drake_manifold.pipeline import load_manifold
    from drake_manifold.planning.creases.manifold import CREASED_KIND
    from drake_manifold.planning.manifold import MANIFOLD_KIND

    try:
        return load_manifold(path, skill)
    except DataFileError as exc:
        # The smooth reader's refusal names only its own kind; this one reads two.
        expected = f", expected a {MANIFOLD_KIND!r}"
        message = str(exc)
        if not message.endswith(expected):
            raise
        raise DataFileError(
            f"{message[: -len(expected)]}, expected a {MANIFOLD_KIND!r} or a {CREASED_KIND!r} "
            "('learn' or 'learn --creased' writes one)"
        ) from exc


def format_baselines(result: dict) -> str:
    """One fixed-width table per skill and seed: RMSE, goal error, violation, time, ratio."""
    lines = []
    for title, table in result["baselines"].items():
        unit = "deg" if title.startswith("KHR") else "rad"
        lines += [
            "",
            f"{title} (RMSE per {'joint, deg' if unit == 'deg' else 'via point, rad'})",
            f"{'method':38s} {'interp':>9s} {'extrap':>9s} {'goal err':>9s} {'violation':>9s} "
            f"{'time':>10s} {'x regr.':>8s}",
        ]
        for name, m in table["methods"].items():
            goal = m["goal_task_error_max"]
            ratio = m["time_ratio_to_regression"]
            lines.append(
                f"{name:38s} {_num(m['interp_rmse_mean'], '9.2e')} "
                f"{_num(m['extrap_rmse_mean'], '9.2e')} "
                f"{'-' if goal is None else f'{goal:.2e}':>9s} {m['violation_max']:9.1e} "
                f"{m['time_median_s'] * 1e3:8.3f}ms "
                f"{'-' if ratio is None else f'{ratio:.2f}':>8s}"
            )
        if "optimiser" in table:
            o = table["optimiser"]
            cold = o["cold_time_median_s"]
            lines.append(
                f"{'optimiser on the planner path (warm / cold)':38s} "
                f"{o['warm_time_median_s'] * 1e3:.2f}ms / "
                f"{'-' if cold is None else f'{cold * 1e3:.2f}ms'}"
            )
        for name, why in table.get("left_out", {}).items():
            lines.append(f"{name:38s} left out: {why}")
        if "creased_planner" in table:
            tally = table["creased_planner"]
            lines.append(
                f"{PLANNER} (creased): {tally['crossing_plans']} of {tally['plans']} paths "
                f"crossed a crease, {tally['not_converged']} did not converge"
                + (f" ({'; '.join(tally['reasons'])})" if tally["reasons"] else "")
            )
        groups = [(PLANNER, table.get("bars", {}))] + list(table.get("candidate_bars", {}).items())
        for who, bars in groups:
            missed = "FAIL" if who == PLANNER else "short (a candidate's, not a bar of the run)"
            for key, check in bars.items():
                best = check.get("best_baseline")
                extra = f" (best baseline: {best})" if best else ""
                bound = check["bound"]
                lines.append(
                    f"  bar {key}: {who} {check['value']:.3g} {check['kind']} "
                    f"{'-' if bound is None else f'{bound:.3g}'}{extra}: "
                    f"{'ok' if check['passed'] else missed}"
                )
    return "\n".join(lines)


def _num(value, spec: str) -> str:
    """``value`` formatted with ``spec``, or a dash for a missing figure."""
    return "–" if value is None else format(value, spec)


def markdown_baselines(result: dict, title: str) -> str:
    """One table of a run as Markdown (the form of docs/results.md): RMSE mean per kind,
    largest goal error and violation, median time and the median ratio to the regression's time."""
    table = result["baselines"][title]
    unit = "deg" if title.startswith("KHR") else "rad"
    lines = [
        f"| {title} | interp RMSE ({unit}) | extrap RMSE ({unit}) | goal error | violation "
        "| time | × regression |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, m in table["methods"].items():
        goal, ratio = m["goal_task_error_max"], m["time_ratio_to_regression"]
        lines.append(
            f"| {name} | {_num(m['interp_rmse_mean'], '.2e')} | "
            f"{_num(m['extrap_rmse_mean'], '.2e')} | "
            f"{'–' if goal is None else f'{goal:.1e}'} | {m['violation_max']:.1e} | "
            f"{m['time_median_s'] * 1e3:.2f} ms | {'–' if ratio is None else f'{ratio:.2f}'} |"
        )
    return "\n".join(lines)
