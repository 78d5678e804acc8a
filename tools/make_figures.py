"""Regenerate the figures of the README and docs/results.md (docs/*.png) from fresh evaluations.

Usage: python tools/make_figures.py [--out docs] [--arm-trials 10] [--humanoid-steps 50]
"""

import argparse
from pathlib import Path

from drake_manifold.arm import ArmSettings, draw_arm_figures, evaluate, generate_demos, learn
from drake_manifold.humanoid.experiment import HumanoidSettings, draw_humanoid_figures, run
from drake_manifold.utils import run_tool


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("docs"))
    parser.add_argument("--arm-trials", type=int, default=10)
    parser.add_argument("--humanoid-steps", type=int, default=50)
    args = parser.parse_args()

    settings = ArmSettings(trials=args.arm_trials)
    demos = generate_demos(settings)
    manifold, _ = learn(demos, settings)
    report, paths = evaluate(manifold, settings)
    for path in draw_arm_figures(args.out, settings, manifold, demos, report, paths):
        print(f"wrote {path}")

    humanoid = HumanoidSettings(trials=args.humanoid_steps)
    report_path = args.out / "humanoid_report.json"
    run(humanoid, trials=args.humanoid_steps, json_path=report_path)
    for path in draw_humanoid_figures(args.out, humanoid, report_path=report_path):
        print(f"wrote {path}")
    report_path.unlink()
    report_path.with_suffix(".npz").unlink()


if __name__ == "__main__":
    raise SystemExit(run_tool(main))
