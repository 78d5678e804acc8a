"""The spring-back figure of docs/results.md: lateral pushes toward the swing foot, traced.

Usage: python tools/push_trace.py [--seed 0] [--mid-swing 0.25 0.35 0.67]
       [--weight-shift 0.5 0.75] [--out out/fig_push_spring_back.png] [--json out.json]

Each impulse (N s) is one 0.1 s torso push in the -y direction (toward the swing foot of the
first step, a left stance) in mid swing or in the weight shift of that step, on a 2-step
reactive walk of ``--seed`` at the default settings. The figure draws the CoM's lateral
position (world y, cm) over time beside the stance sole's contact edges, the push shaded
and each fall marked; the JSON holds, per walk, the fall, the CoM's lateral extremes within
1 s of the push, the first step's landing, how far its stance sole tipped and the re-plans,
with the settings (the software versions head the report). The docs' copy is regenerated with
``--out docs/fig_push_spring_back.png``; by default the figure goes to out/ (ignored by git),
so that a run leaves the tracked figure alone.
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from drake_manifold.humanoid import StepPlanner, WalkScenario, run_walk  # noqa: E402
from drake_manifold.humanoid.experiment import DIRECTIONS, push_time, walk_timing  # noqa: E402
from drake_manifold.humanoid.robot import SOLE_SUPPORT_HALF_EXTENTS  # noqa: E402
from drake_manifold.humanoid.sim import ScenarioPush  # noqa: E402
from drake_manifold.humanoid.systems import DEFAULT_PUSH_DURATION_S as PUSH_DURATION_S  # noqa: E402
from drake_manifold.io import write_json  # noqa: E402
from drake_manifold.utils import check_output_file, run_tool  # noqa: E402
from drake_manifold.visualization import save_figure  # noqa: E402

DEFAULT_OUT = Path("out/fig_push_spring_back.png")
#: The CoM's extremes are taken over this long from the push's start (s): the pushed step.
WINDOW_S = 1.0
CM = 100.0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        allow_abbrev=False,
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the random footsteps")
    parser.add_argument(
        "--mid-swing", type=float, nargs="*", default=[0.25, 0.35, 0.67], help="impulses (N s)"
    )
    parser.add_argument(
        "--weight-shift", type=float, nargs="*", default=[0.5, 0.75], help="impulses (N s)"
    )
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="the figure (PNG)")
    parser.add_argument("--json", type=Path, default=None, help="the traces' summary (JSON)")
    return parser


def traced_walk(planner: StepPlanner, seed: int, phase: str, impulse: float) -> dict:
    """One 2-step reactive walk with a -y push of ``impulse`` (N s) in ``phase`` of step 0:
    the time (s) and CoM (m, world) trace, and what the summary says of the push."""
    start = push_time(phase, 0, walk_timing())
    force = [impulse / PUSH_DURATION_S * c for c in (*DIRECTIONS["-y"], 0.0)]
    push = ScenarioPush(time_s=start, force=force, duration_s=PUSH_DURATION_S)
    scenario = WalkScenario(steps=2, seed=seed, reactive=True, pushes=[push], keep_trace=True)
    summary = run_walk(scenario, planner=planner, progress=False)
    time_s = np.asarray(summary["trace"]["time_s"])
    com = np.asarray(summary["trace"]["com_m"])
    after = (time_s >= start) & (time_s <= start + WINDOW_S)
    first = summary["steps"][0]
    return {
        "phase": phase,
        "impulse_ns": impulse,
        "push_start_s": start,
        "fell": summary["fell"],
        "fall_time_s": summary["fall_time_s"],
        "fall_reason": summary["fall_reason"],
        "com_y_min_after_push_m": float(com[after, 1].min()),
        "com_y_max_after_push_m": float(com[after, 1].max()),
        "stance_sole_y_m": float(first["stance_sole_pose_xyz_yaw"][1]),
        "first_step_touched_down": first.get("touched_down"),
        "first_step_landed_height_m": first.get("landed_world_m", [None] * 3)[2],
        "first_step_stance_sole_tilt_max_deg": first.get("stance_sole_tilt_max_deg"),
        "replans": [[r["time_s"], r["phase"], list(r["reasons"])] for r in summary["replans"]],
        "time_s": time_s.tolist(),
        "com_y_m": com[:, 1].tolist(),
    }


def draw(walks: list[dict], out: Path) -> Path:
    """Two panels (mid swing, weight shift): CoM y over time, the stance sole's edges."""
    phases = [p for p in ("mid_swing", "weight_shift") if any(w["phase"] == p for w in walks)]
    fig, axes = plt.subplots(1, len(phases), figsize=(6.0 * len(phases), 4.2), squeeze=False)
    half = SOLE_SUPPORT_HALF_EXTENTS[1]
    for ax, phase in zip(axes[0], phases):
        mine = [w for w in walks if w["phase"] == phase]
        centre = mine[0]["stance_sole_y_m"]
        for edge, name in ((centre - half, "inner"), (centre + half, "outer")):
            ax.axhline(CM * edge, color="0.4", ls="--", lw=1)
            ax.text(0.02, CM * edge, f" stance sole's {name} edge", va="bottom", fontsize=8,
                    transform=ax.get_yaxis_transform())  # fmt: skip
        start = mine[0]["push_start_s"]
        ax.axvspan(start, start + PUSH_DURATION_S, color="tab:red", alpha=0.15, label="push")
        timing = walk_timing()
        lift_off = timing["settle"] + timing["weight_shift"]
        for t_mark, name in ((lift_off, "lift-off"), (lift_off + timing["swing"], "touch-down")):
            ax.axvline(t_mark, color="0.6", ls=":", lw=1)
            ax.text(t_mark, 0.98, f" planned {name}", rotation=90, va="top", fontsize=7,
                    color="0.4", transform=ax.get_xaxis_transform())  # fmt: skip
        for w in mine:
            t, y = np.asarray(w["time_s"]), CM * np.asarray(w["com_y_m"])
            shown = (t >= start - 0.4) & (t <= start + 1.2)
            verdict = f"falls at {w['fall_time_s']:.2f} s" if w["fell"] else "stands"
            (line,) = ax.plot(t[shown], y[shown], label=f"{w['impulse_ns']:.2f} N s: {verdict}")
            if w["fell"]:
                k = int(np.argmin(np.abs(t - w["fall_time_s"])))
                ax.plot(t[k], y[k], "x", color=line.get_color(), ms=9, mew=2)
        ax.set_title(f"-y push in the {phase.replace('_', ' ')} (toward the swing foot)")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("CoM lateral position, world y (cm)")
        ax.legend(fontsize=8, loc="lower right")
    fig.suptitle(
        "The falls come after a spring-back over the stance sole's outer edge, not over the "
        "inner one",
        fontsize=10,
    )
    return save_figure(fig, out)


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    check_output_file(args.out, "--out")
    if args.json is not None:
        check_output_file(args.json, "--json")
    planner = StepPlanner.default()
    jobs = [("mid_swing", i) for i in args.mid_swing] + [
        ("weight_shift", i) for i in args.weight_shift
    ]
    walks = []
    for phase, impulse in jobs:
        walk = traced_walk(planner, args.seed, phase, impulse)
        walks.append(walk)
        print(
            f"{phase:12s} {impulse:5.2f} N s: "
            + (f"falls at {walk['fall_time_s']:.2f} s" if walk["fell"] else "stands")
            + f"; CoM y within {WINDOW_S:g} s of the push "
            f"{CM * walk['com_y_min_after_push_m']:.1f} to "
            f"{CM * walk['com_y_max_after_push_m']:.1f} cm (stance sole centre "
            f"{CM * walk['stance_sole_y_m']:.2f} cm, tipped up to "
            f"{walk['first_step_stance_sole_tilt_max_deg']:.1f} deg)"
        )
    print(f"wrote {draw(walks, args.out)}")
    if args.json is not None:
        settings = {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()}
        report = {"settings": settings, "walks": walks}
        print(f"wrote {write_json(args.json, report)}")


if __name__ == "__main__":
    raise SystemExit(run_tool(main))
