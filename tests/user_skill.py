"""A skill defined outside the package, as a user would: a planar 4-link arm (D = 4, d = 2)
with its own posture cost and one named inequality, on :class:`DrakeIKSkill`."""

import numpy as np
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from drake_manifold import DrakeIKSkill, TaskRegion

LENGTHS = (0.5, 0.4, 0.3, 0.2)


def planar_arm_sdf(lengths) -> str:
    """An SDFormat model of a planar arm: revolute joints about z, links along x."""
    inertia = "<ixx>1e-3</ixx><iyy>1e-3</iyy><izz>1e-3</izz><ixy>0</ixy><ixz>0</ixz><iyz>0</iyz>"
    parts, parent, x0 = [], "world", 0.0
    for i, length in enumerate(lengths, 1):
        parts.append(
            f'<link name="link{i}"><pose>{x0} 0 0 0 0 0</pose><inertial>'
            f"<pose>{length / 2} 0 0 0 0 0</pose><mass>1</mass><inertia>{inertia}</inertia>"
            f'</inertial></link><joint name="joint{i}" type="revolute"><parent>{parent}</parent>'
            f"<child>link{i}</child><axis><xyz>0 0 1</xyz><limit><lower>-2.6</lower>"
            "<upper>2.6</upper></limit></axis></joint>"
        )
        parent, x0 = f"link{i}", x0 + length
    tip = f'<frame name="tip" attached_to="{parent}"><pose>{lengths[-1]} 0 0 0 0 0</pose></frame>'
    return f'<sdf version="1.9"><model name="arm">{"".join(parts)}{tip}</model></sdf>'


class PlanarFourLink(DrakeIKSkill):
    name = "planar_four_link"
    task_names = ("tip_x", "tip_y")
    region = TaskRegion(np.array([0.6, 0.3]), np.array([1.0, 0.7]))
    q_rest = np.array([0.3, 0.6, 0.6, 0.3])
    fold_limit = 2.4  # q2 + q3 <= fold_limit (rad)

    def __init__(self):
        plant = MultibodyPlant(0.0)
        Parser(plant).AddModelsFromString(planar_arm_sdf(LENGTHS), "sdf")
        plant.Finalize()
        super().__init__(plant)

    def build(self, ik, q):
        tip, inf = self.plant.GetFrameByName("tip"), np.inf
        self.goal = ik.AddPositionConstraint(
            tip, np.zeros(3), self.plant.world_frame(), [0, 0, -inf], [0, 0, inf]
        )
        prog = ik.get_mutable_prog()
        prog.AddQuadraticErrorCost(np.diag([1.0, 1.0, 2.0, 4.0]), self.q_rest, q)
        self.name_inequality(prog.AddLinearConstraint(q[1] + q[2] <= self.fold_limit), "fold")

    def set_goal(self, x):
        self.goal.evaluator().set_bounds([x[0], x[1], -np.inf], [x[0], x[1], np.inf])

    def task_map(self, q):
        angles = np.cumsum(q, axis=-1)
        return np.stack([np.cos(angles) @ LENGTHS, np.sin(angles) @ LENGTHS], axis=-1)

    def task_jacobian(self, q):
        angles = np.cumsum(q)
        dx = -np.cumsum((LENGTHS * np.sin(angles))[::-1])[::-1]
        dy = np.cumsum((LENGTHS * np.cos(angles))[::-1])[::-1]
        return np.stack([dx, dy])

    def default_initial_guess(self, x):
        return self.q_rest.copy()

    def is_reachable(self, x):
        return float(np.linalg.norm(x)) <= sum(LENGTHS)

    def is_regular_goal(self, x):
        return float(np.linalg.norm(x)) < 0.95 * sum(LENGTHS)


class FoldedFourLink(PlanarFourLink):
    """The same arm with the fold inequality binding (active at the optimum)."""

    name = "folded_four_link"
    fold_limit = 0.5


class PartFoldedFourLink(PlanarFourLink):
    """The planar 4-link arm whose fold bound ``q2 + q3 <= 1.9`` binds on about half of
    the task region (the optima there would fold further)."""

    name = "part_folded_four_link"
    fold_limit = 1.9
