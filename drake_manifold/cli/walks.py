"""``drake-manifold walks``: a campaign of random walks, one per seed, with its statistics."""

from __future__ import annotations

from pathlib import Path

from drake_manifold.cli._common import add_quiet, add_sim, print_json

#: The keys of a campaign report the command prints.
CAMPAIGN_REPORT_KEYS = ["walks", "falls", "refused", "fall_rate", "fall_rate_ci95", "run", "files"]


def add_commands(commands) -> None:
    """Register ``walks`` on the top-level subparsers."""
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
    # The text is parsed by the campaign's RecordPolicy (a bad one is an error of the run).
    walks.add_argument(
        "--record",
        default="none",
        metavar="WHICH",
        help="HTML recordings of: none (default), fell, all, or a seed list (3,7-9)",
    )
    add_sim(walks)
    add_quiet(walks)
    walks.set_defaults(run=run)


def run(args) -> int:
    """``walks``: exit 0 once the campaign's report is written (falls are statistics)."""
    from drake_manifold.humanoid.sim import CampaignSettings, run_campaign

    report = run_campaign(
        args.seeds,
        args.out,
        CampaignSettings(steps=args.steps, sim=args.sim),
        workers=args.workers,
        dask_scheduler=args.dask_scheduler,
        record=args.record,
        show_progress=not args.no_progress,
    )
    print_json(report, CAMPAIGN_REPORT_KEYS)
    return 0
