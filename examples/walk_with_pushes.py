"""A KHR-1HV walk pushed on the torso, with reactive re-planning on.

The walk's forward footsteps are random (``--seed``); a push of ``--push-force`` newtons
forward acts for 0.1 s in the first step's weight shift. The planner system re-plans within the
step, on the learnt manifolds only, whenever the measured joints leave the plan or the
capture point leaves the support. The summary (fall, foothold errors, tilt, every push and
re-plan) is printed; a self-contained Meshcat recording (the push drawn as a red arrow)
and the summary JSON are written.

    python examples/walk_with_pushes.py [--quick] [--seed 7] [--out out/walk_with_pushes]

Open ``OUT/walk_push.html`` in a browser to replay the walk.
"""

import argparse
from pathlib import Path

from drake_manifold.humanoid import Push, WalkScenario, run_walk
from drake_manifold.humanoid.sim import DEFAULT_MIN_STEP_M


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/walk_with_pushes"))
    parser.add_argument("--seed", type=int, default=7, help="the random footsteps")
    parser.add_argument("--steps", type=int, default=6)
    parser.add_argument("--push-force", type=float, default=6.0, help="N, forward, for 0.1 s")
    parser.add_argument("--quick", action="store_true", help="two steps")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)

    scenario = WalkScenario(
        steps=2 if args.quick else args.steps,
        seed=args.seed,
        min_step=DEFAULT_MIN_STEP_M,  # forward steps of 2.2-4.7 cm, as `drake-manifold walk`
        pushes=[Push(time_s=0.6, force=(args.push_force, 0.0, 0.0), duration_s=0.1)],
        reactive=True,
        html=args.out / "walk_push.html",
        json_path=args.out / "walk_push.json",
    )
    summary = run_walk(scenario, progress=False)

    print(f"fell: {summary['fell']}  steps: {summary['steps_completed']}/{scenario.steps}")
    print(f"largest foothold error {1e3 * summary['foothold_error_max_m']:.2f} mm, "
          f"torso tilt {summary['max_torso_tilt_deg']:.1f} deg")  # fmt: skip
    for push in summary["pushes"]:
        print(f"push at {push['time_s']:.2f} s: {push['force_n']} N, {push['impulse_ns']:.2f} N s")
    for replan in summary["replans"]:
        print(f"  re-plan at {replan['time_s']:.3f} s ({replan['phase']}): {replan['reasons']}")
    print(f"{summary['replan_count']} re-plans; wrote {', '.join(summary['files'].values())}")


if __name__ == "__main__":
    main()
