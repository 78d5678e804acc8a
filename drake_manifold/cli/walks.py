"""``drake-manifold walks``: a campaign of random walks, one per seed, with its statistics."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from drake_manifold import InputError
from drake_manifold.cli._common import add_quiet, add_sim, print_json
from drake_manifold.utils import check_dask_address, check_output_dir, positive_int

#: The keys of a campaign report the command prints.
CAMPAIGN_REPORT_KEYS = ["walks", "falls", "refused", "fall_rate", "fall_rate_ci95", "run", "files"]


def dask_address(text: str) -> str:
    """``argparse`` type of ``--dask-scheduler``: ``[scheme://]host:port``, port 1..65535."""
    try:
        return check_dask_address(text)
    except InputError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from exc


def record_choice(text: str):
    """``argparse`` type of ``--record``: none, fell, all or a seed list (a RecordPolicy)."""
    from drake_manifold.humanoid import RecordPolicy

    try:
        return RecordPolicy.parse(text)
    except InputError as exc:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not one of none, fell, all or a seed list such as 3,7-9 ({exc})"
        ) from exc


def add_commands(commands) -> None:
    """Register ``walks`` on the top-level subparsers."""
    walks = commands.add_parser(
        "walks",
        help="a campaign of random walks, one per seed, in parallel, with statistics",
        description="Run one random walk per seed on joblib workers or a Dask cluster; write "
        "each walk's summary to OUT/walks/ as it finishes, then OUT/report.json (fall rate "
        "with its Wilson interval, foothold error, tilt and planning-time quantiles) and "
        "OUT/campaign.png. A re-run with the same --out skips the walks already done; one "
        "made with other software versions than the walks done is refused unless "
        "--allow-other-versions. Ctrl-C keeps the walks done.",
    )
    walks.add_argument("--seeds", required=True, help="seeds: A-B, A,B,C or a mix (0-9,20)")
    walks.add_argument("--steps", type=int, default=20, help="random steps per walk (default 20)")
    where = walks.add_mutually_exclusive_group()
    where.add_argument(
        "--workers",
        type=positive_int,
        default=1,
        help="parallel joblib workers (at most one per walk to run and per CPU core start)",
    )
    where.add_argument(
        "--dask-scheduler",
        type=dask_address,
        default=None,
        metavar="ADDRESS",
        help="Dask scheduler (tcp://host:8786)",
    )
    walks.add_argument("--out", type=Path, required=True, help="campaign folder")
    walks.add_argument(
        "--record",
        type=record_choice,
        default="none",
        metavar="WHICH",
        help="HTML recordings of: none (default), fell, all, or a seed list (3,7-9)",
    )
    walks.add_argument(
        "--allow-other-versions",
        action="store_true",
        help="continue a campaign whose walks were made with other software versions (the "
        "report lists each set of versions with its seeds)",
    )
    add_sim(walks)
    add_quiet(walks)
    walks.set_defaults(run=run)


def note(text: str) -> None:
    """A one-line note of the campaign on stderr."""
    print(f"drake-manifold: note: {text}", file=sys.stderr)


def run(args) -> int:
    """``walks``: exit 0 once the campaign's report is written (falls are statistics)."""
    from drake_manifold.humanoid.sim import CampaignSettings, run_campaign

    check_output_dir(args.out, "--out")
    report = run_campaign(
        args.seeds,
        args.out,
        CampaignSettings(steps=args.steps, sim=args.sim),
        workers=args.workers,
        dask_scheduler=args.dask_scheduler,
        record=args.record,
        show_progress=not args.no_progress,
        allow_other_versions=args.allow_other_versions,
        note=note,
    )
    print_json(report, CAMPAIGN_REPORT_KEYS)
    return 0
