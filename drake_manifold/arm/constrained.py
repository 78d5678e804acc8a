"""The 3-link arm with an inequality constraint that binds in part of the region.

Two example skills for creased manifolds (docs/DESIGN.md §10):

* :class:`ArmJointLimitSkill`: joint 1 limited to ``q1 >= -0.27 rad``; about half of the
  default demo grid's unconstrained optima have ``q1 < -0.27``, so the limit binds there.
  (A limit that stops the arm folding, such as ``q3 <= 1.4``, also binds there but makes
  part of the extrapolation band unreachable; a base-joint limit keeps it reachable.)
* :class:`ArmKeepOutSkill`: the wrist (the origin of link 3, the end of link 2) keeps out
  of the half-plane ``x > 1.72`` m of the world plane (a wall), which about 40 % of the
  default grid's unconstrained optima would enter. (A keep-out *disc* was tried first: it
  splits the wrist's feasible positions into two homotopy classes, so warm-started demos
  jump between two families of local optima, a discontinuity rather than a crease.)

Each adds its constraint to the Drake :class:`InverseKinematics` program in one method,
``build(ik, q)``, named with ``name_inequality``; the
:class:`~drake_manifold.skills.ik.DrakeIKSkill` base then records each solve's active set and KKT
residual in ``OptimalPose.details`` (``"active_set"``, ``"kkt_residual"``) and gives
``constraint_margins(q)`` (``>= 0`` feasible; joint limits ``joint_lower:<joint>`` /
``joint_upper:<joint>``). The skills add only the vectorised numpy margins, their
gradients and the cost gradient the planner's hot loops need.
"""

from __future__ import annotations

import numpy as np

from drake_manifold.arm.skill import (
    DEFAULT_Q_C,
    DEFAULT_REGION,
    LINK_LENGTH,
    ThreeLinkArmSkill,
)
from drake_manifold.errors import InputError
from drake_manifold.planning.creases.faces import project_to_face
from drake_manifold.skills.constraints import ACTIVE_TOLERANCE, active_set
from drake_manifold.skills.ik import DrakeIKSkill
from drake_manifold.skills.skill import OptimalPose, TaskRegion

#: Lower limit of joint 1 of :class:`ArmJointLimitSkill` (radians).
JOINT1_LOWER = -0.27
#: The wall of :class:`ArmKeepOutSkill`: the wrist keeps to ``x <= KEEP_OUT_WALL_X`` (m).
KEEP_OUT_WALL_X = 1.72
#: Largest violation of an accepted solver exit that Newton steps may polish (rad or m).
POLISH_DISTANCE = 1e-6
#: Name of :class:`ArmJointLimitSkill`'s limit in active sets and margins.
JOINT1_LIMIT = "joint1_lower"
#: Name of :class:`ArmKeepOutSkill`'s wall in active sets and margins.
WALL = "wrist_wall"


def wrist_position(q: np.ndarray) -> np.ndarray:
    """Closed-form wrist (link 3 origin) position ``(x, y)`` in metres of poses ``(..., 3)``."""
    q = np.asarray(q, dtype=float)
    a1, a2 = q[..., 0], q[..., 0] + q[..., 1]
    return LINK_LENGTH * np.stack([np.cos(a1) + np.cos(a2), np.sin(a1) + np.sin(a2)], -1)


class ConstrainedArmSkill(ThreeLinkArmSkill):
    """The arm skill plus extra inequality constraints added in :meth:`build`.

    The :class:`~drake_manifold.skills.ik.DrakeIKSkill` base records every solve's active set and
    KKT residual and gives :meth:`constraint_margins` (from the Drake program itself).
    ``bound``: the one number of the subclass's constraint (default :attr:`default_bound`).
    Subclasses add their constraint in :meth:`build` (calling ``super().build``, naming it
    with :meth:`name_inequality`) and give its vectorised numpy margin, gradient and Hessian
    (:meth:`extra_margin_array`, :meth:`extra_margin_gradients`,
    :meth:`extra_margin_hessians`; the arm base's ``margin_array`` and friends add the joint
    limits): the planner's hot loops
    project thousands of via points onto a face, where a Drake evaluation per pose would
    dominate the time. A test checks the two margins agree.
    """

    #: The default of the constraint's one number and its name in reports (subclasses).
    default_bound: float = 0.0
    bound_name: str = "bound"

    def __init__(
        self,
        q_c: np.ndarray = DEFAULT_Q_C,
        region: TaskRegion = DEFAULT_REGION,
        solver: str = "snopt",
        bound: float | None = None,
    ):
        self.bound = float(self.default_bound if bound is None else bound)
        if not np.isfinite(self.bound):
            raise InputError(f"{self.name}: the constraint's bound must be finite, got {bound}")
        super().__init__(q_c, region, solver)

    def describe(self) -> dict:
        return {**super().describe(), self.bound_name: self.bound}

    #: Bounds held to SNOPT's minor feasibility tolerance too (the base's options).
    snopt_options = DrakeIKSkill.snopt_options
    #: Same threshold as the crease module's, so demo and planner active sets agree.
    active_tol = ACTIVE_TOLERANCE

    def solve_program(self, x: np.ndarray, q_guess: np.ndarray) -> OptimalPose:
        """The base's solve, then a Newton finish of an accepted exit just outside a bound."""
        result = super().solve_program(x, q_guess)
        if not result.success and result.details.get("solver_accepted"):
            self._polish(result, x)
        return result

    def _polish(self, result: OptimalPose, x: np.ndarray) -> None:
        # With a bound active SNOPT can report success ~1e-8 outside it, above the re-check's
        # 1e-9. Newton steps on f(q) = x, g_A(q) = 0 finish the job; the pose is accepted
        # only if the program's own rows then hold and its KKT residual confirms optimality.
        if result.constraint_violation > POLISH_DISTANCE:
            return
        active = active_set(self.constraint_margins(result.q), POLISH_DISTANCE)
        q = project_to_face(self, result.q, active, x)
        z = self.program_values(q)
        rows = self.evaluate_rows(z, jacobian=True)
        kkt = self.kkt(z, rows)
        violation = max(float(np.linalg.norm(self.task_map(q) - x)), rows.violation)
        if violation > self.constraint_tolerance or kkt["residual"] > self.kkt_tolerance:
            return
        result.status = (
            f"{result.details['solver_status']} (polished onto the active constraints from a "
            f"violation of {result.constraint_violation:.1e})"
        )
        result.q, result.constraint_violation, result.success = q, violation, True
        result.cost = float(np.sum((q - self.q_c) ** 2))
        result.details.update(
            kkt_residual=kkt["residual"],
            kkt_dual_violation=kkt["dual_violation"],
            active_set=kkt["active_set"],
        )


class ArmJointLimitSkill(ConstrainedArmSkill):
    """The arm with joint 1 limited to ``q1 >= bound`` (radians, default
    :data:`JOINT1_LOWER`)."""

    name = "three_link_arm_joint_limit"

    default_bound, bound_name = JOINT1_LOWER, "joint1_lower"

    def build(self, ik, q) -> None:
        super().build(ik, q)
        limit = ik.get_mutable_prog().AddBoundingBoxConstraint(self.bound, np.inf, q[0])
        self.name_inequality(limit, JOINT1_LIMIT)

    def extra_margin_array(self, Q: np.ndarray) -> dict[str, np.ndarray]:
        return {JOINT1_LIMIT: np.asarray(Q, dtype=float)[:, 0] - self.bound}

    def extra_margin_gradients(self, Q: np.ndarray) -> dict[str, np.ndarray]:
        grad = np.zeros((len(Q), 3))
        grad[:, 0] = 1.0
        return {JOINT1_LIMIT: grad}

    def extra_margin_hessians(self, Q: np.ndarray) -> dict[str, np.ndarray]:
        return {JOINT1_LIMIT: np.zeros((len(Q), 3, 3))}


class ArmKeepOutSkill(ConstrainedArmSkill):
    """The arm whose wrist keeps out of the half-plane ``x > bound`` (a wall, metres,
    default :data:`KEEP_OUT_WALL_X`)."""

    name = "three_link_arm_keep_out"

    default_bound, bound_name = KEEP_OUT_WALL_X, "wall_x"

    def build(self, ik, q) -> None:
        super().build(ik, q)
        # Drake's built-in position constraint on the wrist point: no Python callback.
        wall = ik.AddPositionConstraint(
            self.plant.GetFrameByName("link3"),
            np.zeros(3),
            self.plant.world_frame(),
            np.array([-np.inf, -np.inf, -np.inf]),
            np.array([self.bound, np.inf, np.inf]),
        )
        self.name_inequality(wall, WALL)

    def extra_margin_array(self, Q: np.ndarray) -> dict[str, np.ndarray]:
        Q = np.asarray(Q, dtype=float)
        wrist_x = LINK_LENGTH * (np.cos(Q[:, 0]) + np.cos(Q[:, 0] + Q[:, 1]))
        return {WALL: self.bound - wrist_x}

    def extra_margin_gradients(self, Q: np.ndarray) -> dict[str, np.ndarray]:
        Q = np.asarray(Q, dtype=float)
        # -d(wrist x)/dq: joint 1 moves both links, joint 2 the second, joint 3 neither.
        grad = np.zeros((len(Q), 3))
        np.sin(Q[:, 0] + Q[:, 1], out=grad[:, 1])
        grad[:, 0] = np.sin(Q[:, 0]) + grad[:, 1]
        grad *= LINK_LENGTH
        return {WALL: grad}

    def extra_margin_hessians(self, Q: np.ndarray) -> dict[str, np.ndarray]:
        Q = np.asarray(Q, dtype=float)
        c1, c2 = np.cos(Q[:, 0]), np.cos(Q[:, 0] + Q[:, 1])
        hess = np.zeros((len(Q), 3, 3))
        hess[:, 0, 0] = c1 + c2
        hess[:, 0, 1] = hess[:, 1, 0] = hess[:, 1, 1] = c2
        return {WALL: LINK_LENGTH * hess}
