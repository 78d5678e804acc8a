"""The walk bars: 20-step random walks with seeds 0-4 on the shipped manifolds.

Usage: python tools/walk_bars.py [--json walk_bars.json] [--sim default|fine|legacy]

Prints falls, the largest foothold error measured in the simulation, the median planning
time per step and the median real-time factor (simulated time / wall time of each walk's
simulation loop); exits 1 when a bar is missed. The real-time factor bar applies to the
default simulation settings only (the other presets are slower by design); the JSON gets
it beside the other bars.
"""

import argparse
import json
import sys

from drake_manifold import InputError
from drake_manifold.humanoid.sim import SIMULATION_PRESETS, walk_benchmark
from drake_manifold.io import write_json
from drake_manifold.utils import check_output_file

#: The walks' median real-time factor with the default simulation settings, at least.
REAL_TIME_FACTOR_BAR = 25.0


def real_time_factor_bar(result: dict, sim: str) -> dict:
    """``result`` (a ``walk_benchmark`` result) with the real-time factor bar of the
    ``sim`` preset: under ``bars`` (None for a preset other than ``"default"``) and, for
    the default preset, under ``passed``."""
    bar = REAL_TIME_FACTOR_BAR if sim == "default" else None
    result = dict(result, bars=dict(result["bars"], real_time_factor_median=bar))
    if bar is not None:
        passed = result["real_time_factor_median"] >= bar
        result["passed"] = dict(result["passed"], real_time_factor_median=bool(passed))
    return result


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", default="walk_bars.json", help="where to write the results")
    parser.add_argument(
        "--sim", choices=list(SIMULATION_PRESETS), default="default", help="simulation settings"
    )
    args = parser.parse_args()
    try:
        check_output_file(args.json, "--json")
    except InputError as exc:
        parser.error(str(exc))
    result = real_time_factor_bar(walk_benchmark(sim=args.sim), args.sim)
    write_json(args.json, result)
    keys = ["falls", "foothold_error_max_m", "planning_time_median_s", "real_time_factor_median"]
    print(json.dumps({k: result[k] for k in keys} | {"passed": result["passed"]}, indent=2))
    return 0 if all(result["passed"].values()) else 1


if __name__ == "__main__":
    sys.exit(main())
