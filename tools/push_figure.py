"""The pushed-walk figure of docs/results.md: one push on the reactive and the per-step planner.

Usage: python tools/push_figure.py [--push 1.75:10,0,0] [--seed 7] [--steps 2]
       [--out out/fig5_walk_push.png] [--html out/walk_push.html]

The README's figure is regenerated with ``--out docs/fig5_walk_push.png``; by default the
figure goes to out/ (ignored by git), so that a run leaves the tracked figure alone.

Draws the torso tilt and the CoM's ground path of both walks, the push interval shaded and
the reactive re-plans marked; writes the reactive walk's Meshcat recording (push arrow
included) with --html.
"""

import argparse
import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from drake_manifold.humanoid import (  # noqa: E402
    StepPlanner,
    WalkScenario,
    parse_push,
    run_walk,
)
from drake_manifold.io import write_atomic_bytes  # noqa: E402
from drake_manifold.utils import run_tool  # noqa: E402

#: Where the figure goes by default (the docs' copy needs an explicit --out).
DEFAULT_OUT = Path("out/fig5_walk_push.png")


def build_parser() -> argparse.ArgumentParser:
    """The tool's options (defaults: the README figure's walk, written to out/)."""
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        allow_abbrev=False,
    )
    parser.add_argument("--push", default="1.75:10,0,0", help="the push, T:FX,FY,FZ[:D]")
    parser.add_argument("--seed", type=int, default=7, help="seed of the random footsteps")
    parser.add_argument("--steps", type=int, default=2, help="random steps of each walk")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="the figure (PNG)")
    parser.add_argument("--html", type=Path, default=None, help="the reactive walk's recording")
    return parser


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    push = parse_push(args.push)
    planner = StepPlanner.default()
    runs = {}
    for name, reactive in (("reactive", True), ("per-step", False)):
        scenario = WalkScenario(
            steps=args.steps,
            seed=args.seed,
            pushes=[push],
            reactive=reactive,
            keep_trace=True,
            html=args.html if reactive else None,
        )
        runs[name] = run_walk(scenario, planner=planner, progress=False)
    fig, (ax_tilt, ax_path) = plt.subplots(1, 2, figsize=(11, 4))
    colours = {"reactive": "tab:green", "per-step": "tab:red"}
    for name, summary in runs.items():
        trace = summary["trace"]
        verdict = f"fell at {summary['fall_time_s']:.2f} s" if summary["fell"] else "recovered"
        label = f"{name}: {verdict}"
        ax_tilt.plot(trace["time_s"], trace["torso_tilt_deg"], color=colours[name], label=label)
        com = np.asarray(trace["com_m"])
        ax_path.plot(com[:, 0], com[:, 1], color=colours[name], label=label)
        for replan in summary["replans"]:
            ax_tilt.axvline(replan["time_s"], color=colours[name], lw=0.5, alpha=0.4)
    ax_tilt.axvspan(push.time_s, push.end_s, color="0.8", label=f"push {push.impulse:.2f} N s")
    ax_tilt.axhline(30.0, color="k", ls=":", lw=0.8, label="fall (30°)")
    ax_tilt.set(xlabel="time (s)", ylabel="torso tilt (deg)", ylim=(0, 40))
    ax_tilt.legend(fontsize=8)
    ax_path.set(xlabel="x (m)", ylabel="y (m)", title="CoM ground path")
    ax_path.axis("equal")
    ax_path.legend(fontsize=8)
    force = ", ".join(f"{f:g}" for f in push.force)
    fig.suptitle(f"Torso push ({force}) N for {push.duration_s:g} s at t = {push.time_s:g} s")
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    print(f"wrote {write_atomic_bytes(args.out, buffer.getvalue())}")
    for name, summary in runs.items():
        print(name, "fell" if summary["fell"] else "recovered", len(summary["replans"]), "re-plans")


if __name__ == "__main__":
    raise SystemExit(run_tool(main))
