"""What the push bars ask of a stepping planner: the capture analysis of the push table.

Usage: python tools/push_capturability.py [--table out/walk_push.json] [--seed 0]
       [--factors 1 1.5 2] [--delays 0.1 0.2] [--json out/push_capturability.json]
       [--figure docs/fig6_push_capturability.png]
       python tools/push_capturability.py --limits [--seed 0] [--walk-seeds 0 1 2 3 4]
       [--iterations 3] [--phases ...] [--directions ...] [--json out/push_capture.json]

With --limits: per cell (phase x direction) the largest push impulse one capture step
inside the learnt region captures (measured on the walk of --seed), then the reactive
walk's survived impulse beside it on each of --walk-seeds (the first probe at the limit
itself) and the bar: every cell one learnt step captures is survived on every seed.

For each cell of the push table (``drake-manifold bench walk-push --json``; without
``--table`` the table is measured here for ``--seed`` alone, about 4 minutes), a push of
each factor times the per-step planner's survived impulse is simulated. The capture point
just after the push is classified (``drake_manifold.humanoid.experiment.capturability``): no step
needed, a capture step in the learnt range, one within the swing skill's reach, none within
one step; past the stance sole's outer edge, a side step of the stance foot, or outward
where not even that lands within the reach. Prints the table and the counts; writes the
JSON with the settings and software versions; with --figure, a top view of the capture
points beside the soles, the learnt range and the reach, and the verdict counts.
"""

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from drake_manifold import DrakeManifoldError  # noqa: E402
from drake_manifold.humanoid.experiment import (  # noqa: E402
    VERDICTS,
    format_capturability,
    format_capture_table,
    push_capturability,
    push_capture_limits,
    push_versus_capture,
)
from drake_manifold.humanoid.robot import SOLE_SUPPORT_HALF_EXTENTS  # noqa: E402
from drake_manifold.utils import check_distinct_files, check_output_file, run_tool  # noqa: E402
from drake_manifold.visualization import save_figure  # noqa: E402

CM = 100.0
COLOURS = dict(
    zip(VERDICTS, ("tab:green", "yellowgreen", "tab:blue", "tab:orange", "tab:purple", "tab:red"))
)
MARKERS = ("o", "^", "s", "D")


def _box(ax, lower, upper, **style) -> None:
    lower, upper = CM * np.asarray(lower), CM * np.asarray(upper)
    ax.add_patch(Rectangle(lower, *(upper - lower), **style))


def draw_figure(result: dict, path: Path) -> Path:
    """The capture points just after each push, coloured by the first delay's verdict,
    beside the stance sole, the nominal swing sole, the learnt range and the reach (top
    view, left-stance frame, cm); and the verdict counts per factor and delay."""
    fig, (top, bars) = plt.subplots(1, 2, figsize=(13, 5.5), width_ratios=(1.1, 1))
    half = np.asarray(SOLE_SUPPORT_HALF_EXTENTS)
    _box(top, -half, half, fc="0.85", ec="0.3", label="stance sole (contact points)")
    nominal = np.array([0.0, -0.08])
    _box(top, nominal - half, nominal + half, fill=False, ec="0.5", ls="-", label="swing sole")
    learnt, reach = result["learnt_range"], result["reach"]
    _box(top, learnt["lower"], learnt["upper"], fill=False, ec="tab:green", ls="--", lw=1.5,
         label="learnt footholds range")  # fmt: skip
    _box(top, reach["lower"], reach["upper"], fill=False, ec="tab:blue", ls=":", lw=1.5,
         label="swing skill's reach (probed)")  # fmt: skip
    factors = result["settings"]["factors"]
    delay = result["settings"]["delays_s"][0]
    for row in result["rows"]:
        cp = CM * np.asarray(row["capture_point_m"])
        marker = MARKERS[factors.index(row["factor"]) % len(MARKERS)]
        top.plot(*cp, marker, color=COLOURS[row["needs"][0]["verdict"]], ms=7, mec="k", mew=0.4)
    for k, factor in enumerate(factors):
        marker = MARKERS[k % len(MARKERS)]
        top.plot([], [], marker, color="w", mec="k", label=f"{factor:g}x impulse")
    for verdict in VERDICTS:
        top.plot([], [], "s", color=COLOURS[verdict], label=f"{verdict} (after {delay:g} s)")
    top.set(xlabel="x forward (cm)", ylabel="y left (cm)", aspect="equal",
            title="Capture points just after the push (stance-sole frame)")  # fmt: skip
    top.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    keys = list(result["counts"])
    bottom = np.zeros(len(keys))
    for verdict in VERDICTS:
        counts = np.array([result["counts"][k][verdict] for k in keys])
        bars.bar(keys, counts, bottom=bottom, color=COLOURS[verdict], label=verdict)
        bottom += counts
    bars.set(ylabel="cells", title="Where a capture step must land, per push and touch-down delay")
    bars.tick_params(axis="x", labelrotation=30, labelsize=8)
    fig.suptitle(
        "What pushes beyond the per-step planner's survived impulse need "
        f"(seed {result['settings']['seed']}, linear inverted pendulum)"
    )
    fig.tight_layout()
    return save_figure(fig, path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--table", type=Path, default=None, help="a bench walk-push JSON")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--factors", type=float, nargs="+", default=[1.0, 1.5, 2.0])
    parser.add_argument("--delays", type=float, nargs="+", default=[0.1, 0.2])
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--figure", type=Path, default=None, help="write the figure here")
    parser.add_argument("--limits", action="store_true", help="the capturable-limit table")
    parser.add_argument("--walk-seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--iterations", type=int, default=3)
    parser.add_argument("--phases", nargs="+", default=None)
    parser.add_argument("--directions", nargs="+", default=None)
    args = parser.parse_args()
    if args.limits:
        _limits_table(args)
        return
    table = None
    if args.table is not None:
        try:
            table = json.loads(args.table.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise SystemExit(f"error: {args.table} is not a walk-push table: {exc}") from None
    try:
        for out in (args.json, args.figure):
            if out is not None:
                check_output_file(out)
        check_distinct_files(
            {"--json": args.json, "--figure": args.figure}, {"--table": args.table}
        )
        result = push_capturability(
            table, factors=args.factors, delays=args.delays, seed=args.seed, json_path=args.json
        )
    except DrakeManifoldError as exc:
        raise SystemExit(f"error: {exc}") from None
    print(format_capturability(result))
    if args.figure is not None:
        print(f"figure: {draw_figure(result, args.figure)}")


def _limits_table(args: argparse.Namespace) -> None:
    """The --limits mode: the capturable limits, then the reactive walk beside them."""
    try:
        if args.json is not None:
            check_output_file(args.json)
        limits = push_capture_limits(args.phases, args.directions, seed=args.seed)
        table = push_versus_capture(
            limits, seeds=args.walk_seeds, iterations=args.iterations, json_path=args.json
        )
    except DrakeManifoldError as exc:
        raise SystemExit(f"error: {exc}") from None
    print(format_capture_table(table))


if __name__ == "__main__":
    raise SystemExit(run_tool(main))
