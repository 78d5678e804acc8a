"""The walk bars: 20-step random walks with seeds 0-4 on the shipped manifolds.

Usage: python tools/walk_bars.py [--json walk_bars.json] [--sim default|legacy]

Prints falls, the largest foothold error measured in the simulation, the median planning
time per step and the real-time factor; exits 1 when a bar is missed.
"""

import argparse
import json
import sys

from drake_manifold.humanoid.sim import walk_benchmark


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", default="walk_bars.json", help="where to write the results")
    parser.add_argument(
        "--sim", choices=["default", "legacy"], default="default", help="simulation settings"
    )
    args = parser.parse_args()
    result = walk_benchmark(json_path=args.json, sim=args.sim)
    keys = ["falls", "foothold_error_max_m", "planning_time_median_s", "real_time_factor_median"]
    print(json.dumps({k: result[k] for k in keys} | {"passed": result["passed"]}, indent=2))
    return 0 if all(result["passed"].values()) else 1


if __name__ == "__main__":
    sys.exit(main())
