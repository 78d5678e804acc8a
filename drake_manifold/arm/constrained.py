"""The 3-link arm with an inequality constraint that binds in part of the region.

Two example skills for creased manifolds (``docs/DESIGN.md``, "Creased manifolds"):

* :class:`ArmJointLimitSkill`: joint 3 limited to ``q3 <= 1.4 rad``; about half of the
  default demo grid's unconstrained optima have ``q3 > 1.4``, so the limit binds there.
* :class:`ArmKeepOutSkill`: the wrist (the origin of link 3, the end of link 2) keeps at
  least 0.4 m from the point ``(2.0, 0.4)`` m of the world plane: a keep-out disc that
  about 40 % of the unconstrained optima would enter.

Each adds its constraint to the Drake :class:`InverseKinematics` program in one method,
``build(ik, q)``, and gives a cheap numpy check of every inequality of the skill,
``inequality_margins(q)`` (``>= 0`` feasible; joint limits named ``joint_lower:<joint>`` /
``joint_upper:<joint>``), the cost gradient, and records each solve's active set and KKT
residual in ``OptimalPose.details`` (``"active_set"``, ``"kkt_residual"``).
"""

from __future__ import annotations

import numpy as np

from drake_manifold.arm.skill import (
    DEFAULT_Q_C,
    DEFAULT_REGION,
    LINK_LENGTH,
    STATIONARITY_TOLERANCE,
    TASK_TOLERANCE,
    ThreeLinkArmSkill,
)
from drake_manifold.creases import ACTIVE_TOLERANCE, active_set, kkt_residual, project_to_face
from drake_manifold.errors import InputError
from drake_manifold.skill import OptimalPose, TaskRegion

#: Upper limit of joint 3 of :class:`ArmJointLimitSkill` (radians).
JOINT3_UPPER = 1.4
#: Keep-out disc of :class:`ArmKeepOutSkill`: centre (metres, world plane) and radius (m).
KEEP_OUT_CENTRE = np.array([2.0, 0.4])
KEEP_OUT_RADIUS = 0.4
#: Largest constraint violation of a solver exit that Newton steps may polish (metres).
POLISH_DISTANCE = 1e-6


def wrist_position(q: np.ndarray) -> np.ndarray:
    """Closed-form wrist (link 3 origin) position ``(x, y)`` in metres of poses ``(..., 3)``."""
    q = np.asarray(q, dtype=float)
    a1, a2 = q[..., 0], q[..., 0] + q[..., 1]
    return LINK_LENGTH * np.stack([np.cos(a1) + np.cos(a2), np.sin(a1) + np.sin(a2)], -1)


class ConstrainedArmSkill(ThreeLinkArmSkill):
    """The arm skill plus extra inequality constraints added in :meth:`build`.

    Subclasses override :meth:`build` (calling ``super().build``) and
    :meth:`extra_margins`; everything else (margins of the joint limits, active sets, the
    KKT residual used to accept SNOPT's precision-limit exits) is shared.
    """

    def _build_program(self) -> None:
        super()._build_program()
        self.build(self._ik, self._q)

    def build(self, ik, q) -> None:
        """Add the skill's extra costs/constraints to ``ik`` (decision variables ``q``)."""

    def extra_margins(self, q: np.ndarray) -> dict[str, float]:
        """Margins of the constraints :meth:`build` adds (``>= 0`` feasible)."""
        return {}

    def inequality_margins(self, q: np.ndarray) -> dict[str, float]:
        """Every inequality of the skill at pose ``q`` (``(3,)``, radians): name -> margin
        (radians for joint limits, metres for the others), ``>= 0`` when satisfied."""
        q = np.asarray(q, dtype=float)
        if q.shape != (3,):
            raise InputError(f"inequality margins take one arm pose of shape (3,), got {q.shape}")
        out = {}
        for name, lo, hi, value in zip(self.joint_names, self.joint_lower, self.joint_upper, q):
            out[f"joint_lower:{name}"] = float(value - lo)
            out[f"joint_upper:{name}"] = float(hi - value)
        out.update(self.extra_margins(q))
        return out

    def cost_gradient(self, q: np.ndarray) -> np.ndarray:
        """Gradient of the cost ``||q - q_c||²`` at ``q``, shape ``(3,)``."""
        return 2.0 * (np.asarray(q, dtype=float) - self.q_c)

    def stationarity_residual(self, q: np.ndarray) -> float:
        """First-order optimality residual with the active inequalities (radians)."""
        return kkt_residual(self, q, active_set(self.inequality_margins(q), ACTIVE_TOLERANCE))

    def _violation(self, q: np.ndarray, x: np.ndarray) -> float:
        worst = min(self.inequality_margins(q).values())
        return max(super()._violation(q, x), -worst, 0.0)

    def _solve(self, x: np.ndarray, q_init: np.ndarray | None) -> OptimalPose:
        result = super()._solve(x, q_init)
        active = active_set(self.inequality_margins(result.q), ACTIVE_TOLERANCE)
        if not result.success and result.constraint_violation <= POLISH_DISTANCE:
            self._polish(result, x, active)
        result.details["active_set"] = list(active)
        result.details["kkt_residual"] = kkt_residual(self, result.q, active)
        return result

    def _polish(self, result: OptimalPose, x: np.ndarray, active) -> None:
        # With a bound or distance constraint active SNOPT can stop ~1e-8 m off the goal
        # (its feasibility tolerance is relative). Newton steps on f(q) = x and g_A(q) = 0
        # finish the job; the pose is accepted only if it is then feasible and KKT.
        q = project_to_face(self, result.q, active, x)
        violation = self._violation(q, x)
        if violation <= TASK_TOLERANCE and kkt_residual(self, q, active) <= STATIONARITY_TOLERANCE:
            result.q, result.constraint_violation, result.success = q, violation, True
            result.cost = float(np.sum((q - self.q_c) ** 2))
            result.status += " (polished onto the active constraints)"


class ArmJointLimitSkill(ConstrainedArmSkill):
    """The arm with joint 3 limited to ``q3 <= joint3_upper`` (radians)."""

    name = "three_link_arm_joint_limit"

    def __init__(
        self,
        q_c: np.ndarray = DEFAULT_Q_C,
        region: TaskRegion = DEFAULT_REGION,
        solver: str = "snopt",
        joint3_upper: float = JOINT3_UPPER,
    ):
        self.joint3_upper = float(joint3_upper)
        super().__init__(q_c, region, solver)
        self.joint_upper = self.joint_upper.copy()
        self.joint_upper[2] = min(self.joint_upper[2], self.joint3_upper)

    def build(self, ik, q) -> None:
        super().build(ik, q)
        ik.get_mutable_prog().AddBoundingBoxConstraint(-np.inf, self.joint3_upper, q[2])

    def describe(self) -> dict:
        return {**super().describe(), "joint3_upper": self.joint3_upper}


class ArmKeepOutSkill(ConstrainedArmSkill):
    """The arm whose wrist keeps ``radius`` metres away from ``centre`` (world plane)."""

    name = "three_link_arm_keep_out"

    def __init__(
        self,
        q_c: np.ndarray = DEFAULT_Q_C,
        region: TaskRegion = DEFAULT_REGION,
        solver: str = "snopt",
        centre: np.ndarray = KEEP_OUT_CENTRE,
        radius: float = KEEP_OUT_RADIUS,
    ):
        self.centre = np.asarray(centre, dtype=float).reshape(2)
        self.radius = float(radius)
        if not self.radius > 0:
            raise InputError(f"keep-out radius must be positive, got {radius}")
        super().__init__(q_c, region, solver)

    def build(self, ik, q) -> None:
        super().build(ik, q)
        # Drake's built-in distance constraint between the wrist and a world point: no
        # Python callback in the solver loop.
        ik.AddPointToPointDistanceConstraint(
            self.plant.GetFrameByName("link3"),
            np.zeros(3),
            self.plant.world_frame(),
            np.array([self.centre[0], self.centre[1], 0.0]),
            self.radius,
            np.inf,
        )

    def extra_margins(self, q: np.ndarray) -> dict[str, float]:
        distance = float(np.linalg.norm(wrist_position(q) - self.centre))
        return {"keep_out:wrist_disc": distance - self.radius}

    def describe(self) -> dict:
        return {**super().describe(), "centre": self.centre.tolist(), "radius": self.radius}
