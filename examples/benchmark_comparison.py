"""The planner against the optimiser and the learnt baselines, on the same queries: the
3-link arm's manifold is learnt, the baselines (a direct regression ``x -> q*(x)``, the
nearest demo plus a first-order step, the joint-space line, a ProMP) are fitted on the same
training poses, and every method answers the same pose-to-pose queries inside and beyond
the region, each path scored by the optimiser at every via point.

    python examples/benchmark_comparison.py [--quick] [--seed 0] [--out out/benchmark]

Prints each method's mean optimality RMSE and median time, the planner's speed-up over the
warm-started optimiser and its RMSE ratio to the best learnt baseline; writes the whole
result to ``OUT/comparison.json``. ``drake-manifold bench --baselines`` is the full version.
"""

import argparse
from pathlib import Path

from drake_manifold.arm import ArmSettings, compare_arm
from drake_manifold.io import write_json


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/benchmark"))
    parser.add_argument("--seed", type=int, default=0, help="training subsample and queries")
    parser.add_argument("--quick", action="store_true", help="fewer demos and queries")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    settings = ArmSettings(
        grid_points=12 if args.quick else 20, n_train=60 if args.quick else 100, seed=args.seed,
        n_rbf_grid=(20,), reg_grid=(1e-3,), rbf_scale_grid=(8.0,), n_restarts=3,
        trials=1, trajectories=4 if args.quick else 12,
    )  # fmt: skip
    result = compare_arm(settings, kinematic_trajopt_queries=0)

    print(f"{'method':36s} {'interp RMSE':>12s} {'extrap RMSE':>12s} {'time':>9s}")
    for name, row in result["methods"].items():
        print(f"{name:36s} {row['interp_rmse_mean']:12.2e} {row['extrap_rmse_mean']:12.2e} "
              f"{1e3 * row['time_median_s']:7.2f}ms")  # fmt: skip
    planner = result["methods"]["manifold planner"]
    optimiser = result["optimiser"]["warm_time_median_s"]
    print(f"optimiser (warm, inside SNOPT) median {1e3 * optimiser:.2f} ms per path: "
          f"planner {optimiser / planner['time_median_s']:.1f}x faster")  # fmt: skip
    for kind in ("interp", "extrap"):
        bar = result["bars"][f"{kind}_rmse_below_learnt_baselines"]
        print(f"{kind}: best learnt baseline {bar['best_baseline']!r}, RMSE ratio "
              f"baseline / planner {bar['bound'] / bar['value']:.1f}")  # fmt: skip
    print(f"planner time / regression time (median): {planner['time_ratio_to_regression']:.2f}")
    print(f"wrote {write_json(args.out / 'comparison.json', result)}")  # atomic, strict JSON


if __name__ == "__main__":
    main()
