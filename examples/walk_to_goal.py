"""A KHR-1HV walk to a goal on the ground: footsteps planned within the learnt range from
the start to ``--goal X,Y[,HEADING_DEG]`` (m, world frame: x forward, y left; the heading
the robot ends facing, degrees from +x, default its start's), turning toward the goal, each
step planned on the learnt manifolds and simulated with contact.

    python examples/walk_to_goal.py [--goal 0.3,0.1,30] [--quick] [--out out/walk_to_goal]

``--quick`` walks to a goal 5 cm ahead. Prints the footholds, where the robot ended and
how far from the goal; writes the summary to ``OUT/walk_to_goal.json``. A goal beyond the
step budget (``--max-steps``) is refused before the simulation.
"""

import argparse
from pathlib import Path

from drake_manifold.humanoid import WalkScenario, run_walk


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/walk_to_goal"))
    parser.add_argument(
        "--goal", default="0.3,0.1,30", help="X,Y in metres (world frame)[,HEADING_DEG]"
    )
    parser.add_argument("--max-steps", type=int, default=40)
    parser.add_argument("--quick", action="store_true", help="a goal 5 cm ahead")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    goal = [0.05, 0.0] if args.quick else [float(v) for v in args.goal.split(",")]
    if len(goal) not in (2, 3):
        parser.error(f"--goal takes X,Y[,HEADING_DEG], got {args.goal!r}")

    scenario = WalkScenario(
        goal=goal[:2],
        goal_heading_deg=goal[2] if len(goal) == 3 else None,
        max_steps=args.max_steps,
        json_path=args.out / "walk_to_goal.json",
    )
    summary = run_walk(scenario, progress=False)

    for step in summary["steps"]:
        (x, y), error_m = step["target_world_m"], step.get("foothold_error_m")
        landed = "not landed" if error_m is None else f"landed {1e3 * error_m:.2f} mm off"
        print(f"step {step['step'] + 1}, {step['stance']} stance: ({x:+.3f}, {y:+.3f}) m, {landed}")
    reached, error = summary["goal"]["reached_m"], summary["goal"]["error_m"]
    heading = summary["goal"]["reached_heading_deg"]
    print(f"goal {goal}, reached ({reached[0]:.4f}, {reached[1]:.4f}) m facing {heading:.1f} deg: "
          f"{1e3 * error:.2f} mm off; fell: {summary['fell']}")  # fmt: skip
    print(f"wrote {summary['files']['json']}")


if __name__ == "__main__":
    main()
