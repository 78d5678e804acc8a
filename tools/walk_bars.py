"""The walk bars: 20-step random walks with seeds 0-4 on the shipped manifolds.

Usage: python tools/walk_bars.py [--json walk_bars.json] [--sim default|fine|legacy]

Prints falls, the largest foothold and heading errors measured in the simulation, the
median planning time per step and the median real-time factor (simulated time / wall time
of each walk's simulation loop), with the median real-time factor in the loop's CPU time
and the machine's load averages beside it (on a shared machine the wall time depends on the
others' load, the CPU time much less); exits 1 when a bar is missed. The real-time factor
bar applies to the default simulation settings only (the other presets are slower by
design); the JSON gets it beside the other bars.
"""

import argparse
import json
import os

import numpy as np

from drake_manifold import InputError
from drake_manifold.humanoid.sim import SIMULATION_PRESETS, walk_benchmark
from drake_manifold.io import write_json
from drake_manifold.utils import check_output_file, run_tool

#: The walks' median real-time factor with the default simulation settings, at least.
REAL_TIME_FACTOR_BAR = 25.0
#: Largest heading error of a landed sole against its footstep's heading (deg), at most.
HEADING_ERROR_BAR_DEG = 1.0


def heading_bar(result: dict) -> dict:
    """``result`` (a ``walk_benchmark`` result) with ``heading_error_max_deg`` (the largest
    over its walks), its bar under ``bars`` and ``passed["headings_within_1deg"]``, and
    ``real_time_factor_cpu_median`` (the median over the walks of simulated time / CPU time
    of the simulation loop)."""
    runs = result["runs"]
    worst = max((r["heading_error_max_deg"] for r in runs), default=float("nan"))
    cpu = [r["sim_time_s"] / r["cpu_time_s"] for r in runs if r["cpu_time_s"] > 0]
    return dict(
        result,
        heading_error_max_deg=float(worst),
        real_time_factor_cpu_median=float(np.median(cpu)) if cpu else float("nan"),
        bars=dict(result["bars"], heading_error_deg=HEADING_ERROR_BAR_DEG),
        passed=dict(result["passed"], headings_within_1deg=bool(worst <= HEADING_ERROR_BAR_DEG)),
    )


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
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", default="walk_bars.json", help="where to write the results")
    parser.add_argument(
        "--sim", choices=list(SIMULATION_PRESETS), default="default", help="simulation settings"
    )
    args = parser.parse_args()
    try:
        check_output_file(args.json, "--json")
    except InputError as exc:
        parser.error(str(exc))
    result = heading_bar(real_time_factor_bar(walk_benchmark(sim=args.sim), args.sim))
    result["load_average_after"] = list(os.getloadavg())
    write_json(args.json, result)
    keys = [
        "falls",
        "foothold_error_max_m",
        "heading_error_max_deg",
        "planning_time_median_s",
        "real_time_factor_median",
        "real_time_factor_cpu_median",
        "load_average_after",
    ]
    print(json.dumps({k: result[k] for k in keys} | {"passed": result["passed"]}, indent=2))
    return 0 if all(result["passed"].values()) else 1


if __name__ == "__main__":
    raise SystemExit(run_tool(main))
