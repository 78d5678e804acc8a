"""A walk campaign on a local Dask cluster: one random KHR-1HV walk per seed, run on two
Dask worker processes, with the fall rate and its 95 % Wilson interval.

    python examples/campaign_on_dask.py [--seeds 0-9] [--steps 6] [--quick] [--out out/campaign]

Needs dask.distributed (``pip install -e ".[dask]"``). Point ``run_campaign`` at a real
cluster by passing its scheduler address (``tcp://host:8786``) instead of the local one.
Writes ``OUT/walks/seed_NNNNNN.json`` per walk, ``OUT/report.json`` and ``OUT/campaign.png``;
a re-run with the same ``--out`` runs only the missing seeds.
"""

import argparse
from pathlib import Path

from distributed import Client, LocalCluster

from drake_manifold.humanoid import CampaignSettings, run_campaign


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/campaign"))
    parser.add_argument("--seeds", default="0-9", help="one walk per seed: A-B, A,B,C or a mix")
    parser.add_argument("--steps", type=int, default=6, help="random steps per walk")
    parser.add_argument("--quick", action="store_true", help="seeds 0-1, one step each")
    args = parser.parse_args()
    seeds, steps = ("0-1", 1) if args.quick else (args.seeds, args.steps)

    # Processes, one thread each: a walk holds a Drake diagram, and two walks then run at once.
    with (
        LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
        as cluster,
        Client(cluster) as client,
    ):  # fmt: skip
        workers = len(client.scheduler_info()["workers"])
        report = run_campaign(
            seeds, args.out, CampaignSettings(steps=steps), dask_scheduler=client,
            show_progress=False,
        )  # fmt: skip

    low, high = report["fall_rate_ci95"]
    print(f"{report['walks']} walks of {steps} steps on {workers} Dask workers: "
          f"{report['falls']} fell, fall rate {100 * report['fall_rate']:.0f} % "
          f"(95 % Wilson interval {100 * low:.1f}-{100 * high:.1f} %)")  # fmt: skip
    foothold = report["foothold_error_m"]
    print(f"foothold error: median {1e3 * foothold['quantiles']['q50']:.2f} mm, "
          f"max {1e3 * foothold['max']:.2f} mm")  # fmt: skip
    print(f"wrote {', '.join(str(v) for v in report['files'].values())}")


if __name__ == "__main__":
    main()
