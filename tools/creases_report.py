"""The creased-manifold comparison: the plain arm, the joint-limit arm and the keep-out arm
with the arm's evaluation protocol in one run, reports and the figures of docs/results.md.

Usage: python tools/creases_report.py [--out docs] [--trials 10]
"""

import argparse
from pathlib import Path

from drake_manifold.arm import ArmSettings, compare_variants
from drake_manifold.io import dumps_strict
from drake_manifold.utils import run_tool


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("out/creases"))
    parser.add_argument("--trials", type=int, default=10)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    summary = compare_variants(
        ArmSettings(trials=args.trials), out_dir=args.out, show_progress=True
    )
    print(dumps_strict({"variants": summary["variants"], "bars": summary["bars"]}, indent=1))


if __name__ == "__main__":
    raise SystemExit(run_tool(main))
