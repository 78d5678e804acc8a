"""The 3-link arm with an inequality constraint that binds in part of the region.

Two example skills for creased manifolds (``docs/DESIGN.md``, "Creased manifolds"):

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

#: Lower limit of joint 1 of :class:`ArmJointLimitSkill` (radians).
JOINT1_LOWER = -0.27
#: The wall of :class:`ArmKeepOutSkill`: the wrist keeps to ``x <= KEEP_OUT_WALL_X`` (m).
KEEP_OUT_WALL_X = 1.72
#: Largest constraint violation of a solver exit that Newton steps may polish (metres).
POLISH_DISTANCE = 1e-6
#: Offsets from ``q_c`` of the restarts tried after a failed solve (radians).
RETRY_OFFSETS = (np.array([0.3, 0.0, 0.0]), np.array([0.0, 0.4, 0.0]), np.array([0.0, 0.0, -0.5]))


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

    #: Whether a cold start (no initial guess) tries the restarts and keeps the best.
    cold_multistart = False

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

    #: :meth:`cost_gradient` takes ``(N, 3)`` batches as well.
    cost_gradient_is_batched = True

    def cost_gradient(self, q: np.ndarray) -> np.ndarray:
        """Gradient of the cost ``||q - q_c||²``: ``(3,) -> (3,)`` or ``(N, 3) -> (N, 3)``."""
        return 2.0 * (np.asarray(q, dtype=float) - self.q_c)

    def margin_array(self, Q: np.ndarray, names: list[str]) -> np.ndarray:
        """Vectorised :meth:`inequality_margins`: ``(N, 3)`` poses -> ``(N, len(names))``."""
        Q = np.asarray(Q, dtype=float)
        columns = []
        extra = self.extra_margin_array(Q)
        for name in names:
            kind, _, joint = name.partition(":")
            if kind in ("joint_lower", "joint_upper") and joint in self.joint_names:
                j = self.joint_names.index(joint)
                if kind == "joint_lower":
                    columns.append(Q[:, j] - self.joint_lower[j])
                else:
                    columns.append(self.joint_upper[j] - Q[:, j])
            elif name in extra:
                columns.append(extra[name])
            else:
                raise InputError(f"{self.name} has no inequality named {name!r}")
        return np.stack(columns, axis=1) if columns else np.empty((len(Q), 0))

    def extra_margin_array(self, Q: np.ndarray) -> dict[str, np.ndarray]:
        """Vectorised :meth:`extra_margins`: name -> ``(N,)`` margins of ``(N, 3)`` poses."""
        return {}

    def margin_gradients(self, Q: np.ndarray, names: list[str]) -> np.ndarray:
        """``d margin / dq`` of ``names`` at ``(N, 3)`` poses, shape ``(N, len(names), 3)``."""
        Q = np.asarray(Q, dtype=float)
        extra = self.extra_margin_gradients(Q)
        out = np.zeros((len(Q), len(names), 3))
        for k, name in enumerate(names):
            kind, _, joint = name.partition(":")
            if kind in ("joint_lower", "joint_upper") and joint in self.joint_names:
                out[:, k, self.joint_names.index(joint)] = 1.0 if kind == "joint_lower" else -1.0
            elif name in extra:
                out[:, k] = extra[name]
            else:
                raise InputError(f"{self.name} has no inequality named {name!r}")
        return out

    def extra_margin_gradients(self, Q: np.ndarray) -> dict[str, np.ndarray]:
        """Gradients ``(N, 3)`` of :meth:`extra_margin_array`'s margins."""
        return {}

    def task_jacobians(self, Q: np.ndarray) -> np.ndarray:
        """``df/dq`` of ``(N, 3)`` poses, shape ``(N, 2, 3)``."""
        angles = np.cumsum(np.asarray(Q, dtype=float), axis=1)
        dx = -np.cumsum((LINK_LENGTH * np.sin(angles))[:, ::-1], axis=1)[:, ::-1]
        dy = np.cumsum((LINK_LENGTH * np.cos(angles))[:, ::-1], axis=1)[:, ::-1]
        return np.stack([dx, dy], axis=1)

    def stationarity_residual(self, q: np.ndarray) -> float:
        """First-order optimality residual with the active inequalities (radians)."""
        return kkt_residual(self, q, active_set(self.inequality_margins(q), ACTIVE_TOLERANCE))

    def _violation(self, q: np.ndarray, x: np.ndarray) -> float:
        worst = min(self.inequality_margins(q).values())
        return max(super()._violation(q, x), -worst, 0.0)

    def _solve(self, x: np.ndarray, q_init: np.ndarray | None) -> OptimalPose:
        result = super()._solve(x, q_init)
        if q_init is None and self.cold_multistart:
            # A keep-out region makes the problem non-convex: from q_c alone SNOPT can end
            # in a poor local optimum. A cold start takes the best of the restarts.
            for guess in RETRY_OFFSETS:
                other = super()._solve(x, self.q_c + guess)
                other.solver_time_s += result.solver_time_s
                if other.success and (not result.success or other.cost < result.cost - 1e-9):
                    result = other
                else:
                    result.solver_time_s = other.solver_time_s
        for guess in RETRY_OFFSETS if not result.success else ():
            # A constraint that cuts the joint space can leave SNOPT stuck infeasible from
            # one start; retry from nearby starts (their solver time is counted too).
            retry = super()._solve(x, self.q_c + guess)
            retry.solver_time_s += result.solver_time_s
            result = retry
            if result.success:
                result.status += " (after a restart)"
                break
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
    """The arm with joint 1 limited to ``q1 >= joint1_lower`` (radians)."""

    name = "three_link_arm_joint_limit"

    def __init__(
        self,
        q_c: np.ndarray = DEFAULT_Q_C,
        region: TaskRegion = DEFAULT_REGION,
        solver: str = "snopt",
        joint1_lower: float = JOINT1_LOWER,
    ):
        self.joint1_lower = float(joint1_lower)
        super().__init__(q_c, region, solver)
        self.joint_lower = self.joint_lower.copy()
        self.joint_lower[0] = max(self.joint_lower[0], self.joint1_lower)

    def build(self, ik, q) -> None:
        super().build(ik, q)
        ik.get_mutable_prog().AddBoundingBoxConstraint(self.joint1_lower, np.inf, q[0])

    def describe(self) -> dict:
        return {**super().describe(), "joint1_lower": self.joint1_lower}


class ArmKeepOutSkill(ConstrainedArmSkill):
    """The arm whose wrist keeps out of the half-plane ``x > wall_x`` (a wall, metres)."""

    name = "three_link_arm_keep_out"

    def __init__(
        self,
        q_c: np.ndarray = DEFAULT_Q_C,
        region: TaskRegion = DEFAULT_REGION,
        solver: str = "snopt",
        wall_x: float = KEEP_OUT_WALL_X,
    ):
        self.wall_x = float(wall_x)
        if not np.isfinite(self.wall_x):
            raise InputError(f"wall_x must be finite, got {wall_x}")
        super().__init__(q_c, region, solver)

    def build(self, ik, q) -> None:
        super().build(ik, q)
        # Drake's built-in position constraint on the wrist point: no Python callback.
        ik.AddPositionConstraint(
            self.plant.GetFrameByName("link3"),
            np.zeros(3),
            self.plant.world_frame(),
            np.array([-np.inf, -np.inf, -np.inf]),
            np.array([self.wall_x, np.inf, np.inf]),
        )

    def extra_margins(self, q: np.ndarray) -> dict[str, float]:
        return {k: float(v[0]) for k, v in self.extra_margin_array(np.asarray(q)[None]).items()}

    def extra_margin_array(self, Q: np.ndarray) -> dict[str, np.ndarray]:
        return {"keep_out:wrist_wall": self.wall_x - wrist_position(Q)[..., 0]}

    def extra_margin_gradients(self, Q: np.ndarray) -> dict[str, np.ndarray]:
        Q = np.asarray(Q, dtype=float)
        a1, a2 = Q[:, 0], Q[:, 0] + Q[:, 1]
        # -d(wrist x)/dq: joint 1 moves both links, joint 2 the second, joint 3 neither.
        grad = LINK_LENGTH * np.stack([np.sin(a1) + np.sin(a2), np.sin(a2), 0 * a1], -1)
        return {"keep_out:wrist_wall": grad}

    def describe(self) -> dict:
        return {**super().describe(), "wall_x": self.wall_x}
