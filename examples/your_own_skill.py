"""Your own skill: a planar 4-link arm (D = 4 joints, d = 2 task coordinates, the tip's x, y)
written here as a :class:`drake_manifold.DrakeIKSkill` with a posture cost of its own. Its
optimal demos come from its Drake program; its manifold is learnt from them; a geodesic is
planned on it between two optimal poses and checked against the optimiser at every via
point (accuracy and time).

    python examples/your_own_skill.py [--quick] [--seed 0] [--out out/your_own_skill]

Prints the comparison; writes the learnt manifold to ``OUT/planar_four_link_manifold.npz``.
"""

import argparse
import time
from pathlib import Path

import numpy as np
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from drake_manifold import DrakeIKSkill, LearnSettings, TaskRegion, learn_manifold, make_demos
from drake_manifold.evaluation import path_optimality

LENGTHS = np.array([0.5, 0.4, 0.3, 0.2])  # link lengths (m)
INERTIA = "<mass>1</mass><inertia><ixx>1e-3</ixx><iyy>1e-3</iyy><izz>1e-3</izz></inertia>"


def planar_arm_sdf() -> str:
    """An SDFormat arm: revolute joints about z, each link along x from the one before."""
    body, parent, x0 = "", "world", 0.0
    for i, length in enumerate(LENGTHS, 1):
        body += (
            f'<link name="l{i}"><pose>{x0} 0 0 0 0 0</pose><inertial>{INERTIA}</inertial></link>'
            f'<joint name="j{i}" type="revolute"><parent>{parent}</parent><child>l{i}</child>'
            "<axis><xyz>0 0 1</xyz><limit><lower>-2.6</lower><upper>2.6</upper></limit></axis>"
            "</joint>"
        )
        parent, x0 = f"l{i}", x0 + length
    tip = f'<frame name="tip" attached_to="{parent}"><pose>{LENGTHS[-1]} 0 0 0 0 0</pose></frame>'
    return f'<sdf version="1.9"><model name="arm">{body}{tip}</model></sdf>'


class PlanarFourLink(DrakeIKSkill):
    """The tip at the goal ``(x, y)`` (m) at the least weighted distance from a rest pose."""

    name = "planar_four_link"
    task_names = ("tip_x", "tip_y")
    region = TaskRegion(np.array([0.6, 0.3]), np.array([1.0, 0.7]))
    q_rest = np.array([0.3, 0.6, 0.6, 0.3])

    def __init__(self):
        plant = MultibodyPlant(0.0)
        Parser(plant).AddModelsFromString(planar_arm_sdf(), "sdf")
        plant.Finalize()
        super().__init__(plant)

    def build(self, ik, q):  # called once: the program's costs and constraints
        tip, world, inf = self.plant.GetFrameByName("tip"), self.plant.world_frame(), np.inf
        self.goal = ik.AddPositionConstraint(tip, np.zeros(3), world, [0, 0, -inf], [0, 0, inf])
        weights = np.diag([1.0, 1.0, 2.0, 4.0])
        ik.get_mutable_prog().AddQuadraticErrorCost(weights, self.q_rest, q)

    def set_goal(self, x):
        self.goal.evaluator().set_bounds([x[0], x[1], -np.inf], [x[0], x[1], np.inf])

    def task_map(self, q):  # (..., 4) rad -> (..., 2) m
        angles = np.cumsum(q, axis=-1)
        return np.stack([np.cos(angles) @ LENGTHS, np.sin(angles) @ LENGTHS], axis=-1)

    def task_jacobian(self, q):  # (4,) rad -> (2, 4) m/rad
        angles = np.cumsum(q)
        dx = -np.cumsum((LENGTHS * np.sin(angles))[::-1])[::-1]
        return np.stack([dx, np.cumsum((LENGTHS * np.cos(angles))[::-1])[::-1]])

    def default_initial_guess(self, x):
        return self.q_rest.copy()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/your_own_skill"))
    parser.add_argument("--seed", type=int, default=0, help="training subsample and model fit")
    parser.add_argument("--quick", action="store_true", help="fewer demos, a smaller search")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)

    skill = PlanarFourLink()
    demos = make_demos(skill, grid=8 if args.quick else 12, show_progress=False)
    settings = LearnSettings(
        n_train=50 if args.quick else 100, seed=args.seed, n_rbf_grid=(10, 20),
        reg_grid=(1e-3,), rbf_scale_grid=(4.0, 8.0), n_restarts=3 if args.quick else 10,
    )  # fmt: skip
    manifold = learn_manifold(demos, skill, settings)
    chosen = manifold.metadata["selected"]  # the hyper-parameters of least held-out error
    print(f"learnt on {settings.n_train} of {len(demos)} demos: {chosen['n_rbf']} RBFs, "
          f"reg {chosen['reg']:g}, width scale {chosen['rbf_scale']:g}")  # fmt: skip

    q_start, q_end = skill.solve([0.65, 0.35]).q, skill.solve([0.95, 0.65]).q
    times = []
    for _ in range(5):  # the median of a few plans: the first one also warms the caches
        start = time.perf_counter()
        geodesic = manifold.plan(q_start, q_end)  # GeodesicResult: path (30, 4) rad
        times.append(time.perf_counter() - start)
    plan_s = float(np.median(times))
    truth = path_optimality(skill, geodesic.path, cold=False)  # the optimiser at each via point
    solve_s = truth.optimiser_time_s
    print(f"geodesic of {len(geodesic.path)} via points, converged: {geodesic.converged}")
    print(f"optimality RMSE against the optimiser: {truth.rmse:.2e} rad")
    print(f"planning {1e3 * plan_s:.1f} ms, optimiser (warm-started, time inside SNOPT) "
          f"{1e3 * solve_s:.1f} ms: {solve_s / plan_s:.1f}x")  # fmt: skip
    print(f"wrote {manifold.save(args.out / f'{skill.name}_manifold.npz')}")


if __name__ == "__main__":
    main()
