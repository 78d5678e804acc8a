"""A 7-DoF arm skill as a user writes it for a robot of their own: the arm comes from a URDF
with STL meshes and a mimic gripper (shipped as ``models_dir() / "seven_dof_arm"``), loaded with
:func:`drake_manifold.io.add_robot_file`; the task is the hand's position (d = 3) in a box in
front of the robot, under a weighted posture cost and the URDF's joint limits."""

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable

from drake_manifold import DrakeIKSkill, TaskRegion
from drake_manifold.io import add_robot_file, models_dir

PACKAGE = models_dir() / "seven_dof_arm"


class SevenDofReach(DrakeIKSkill):
    name = "seven_dof_reach"
    task_names = ("hand_x", "hand_y", "hand_z")
    region = TaskRegion(np.array([0.6, -0.3, 0.5]), np.array([1.0, 0.3, 1.0]))
    q_rest = np.array([0.0, 0.6, 0.0, 1.2, 0.0, 0.6, 0.0])
    weights = np.array([1.0, 1.0, 2.0, 1.0, 2.0, 4.0, 4.0])

    def __init__(self):
        plant = MultibodyPlant(0.0)
        add_robot_file(
            plant,
            PACKAGE / "urdf" / "seven_dof_arm.urdf",
            package_paths={"seven_dof_arm": PACKAGE},
            weld_base="base_link",
            locked_joints=["finger_left_joint"],
        )
        plant.Finalize()
        self._context = plant.CreateDefaultContext()
        self._hand = plant.GetFrameByName("hand")
        super().__init__(plant, self._context)

    def build(self, ik, q):
        inf = np.inf
        self.goal = ik.AddPositionConstraint(
            self._hand, np.zeros(3), self.plant.world_frame(), [-inf] * 3, [inf] * 3
        )
        ik.get_mutable_prog().AddQuadraticErrorCost(np.diag(self.weights), self.q_rest, q)

    def set_goal(self, x):
        self.goal.evaluator().set_bounds(x, x)

    def default_initial_guess(self, x):
        return self.q_rest.copy()

    def task_map(self, q):
        q = np.asarray(q, dtype=float)
        if q.ndim == 2:
            return np.stack([self.task_map(row) for row in q])
        self.plant.SetPositions(self._context, q)
        return self._hand.CalcPoseInWorld(self._context).translation().copy()

    def task_jacobian(self, q):
        self.plant.SetPositions(self._context, np.asarray(q, dtype=float))
        return self.plant.CalcJacobianTranslationalVelocity(
            self._context,
            JacobianWrtVariable.kQDot,
            self._hand,
            np.zeros(3),
            self.plant.world_frame(),
            self.plant.world_frame(),
        )


class SevenDofConeReach(SevenDofReach):
    """The same reach with the hand's x axis kept within :attr:`cone` rad of pointing down
    (an ``AddAngleBetweenVectorsConstraint``, named ``"hand_down"``): the unconstrained
    optima point it 17–52° from down over the box, so 0.55 rad binds on about half of it."""

    name = "seven_dof_cone_reach"
    cone = 0.55

    def build(self, ik, q):
        super().build(ik, q)
        down = ik.AddAngleBetweenVectorsConstraint(
            self.plant.world_frame(), [0.0, 0.0, -1.0], self._hand, [1.0, 0.0, 0.0], 0.0, self.cone
        )
        self.name_inequality(down, "hand_down")
