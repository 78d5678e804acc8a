"""The planar 3-link arm skill of the paper's section 3: redundancy resolution.

Joint space: ``q = (joint1, joint2, joint3)`` in radians, ``D = 3``. Task space: the tip's
``(x, y)`` position in the world plane, metres (unit-length links), ``d = 2``. The skill's
optimal pose for a goal ``x`` is ``argmin ||q - q_c||^2  s.t.  f(q) = x`` within the joint
limits, solved by a Drake :class:`~pydrake.multibody.inverse_kinematics.InverseKinematics`
program (a built-in position constraint and a quadratic error cost, no Python callbacks).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from drake_manifold.errors import InputError, as_array
from drake_manifold.io.resources import ConfigureParser, model_url
from drake_manifold.skills.ik import DrakeIKSkill
from drake_manifold.skills.skill import TaskRegion

#: Convenience pose of the redundancy resolution (radians).
DEFAULT_Q_C = np.array([0.3, 0.8, 0.8])
#: Region of support: the task-space box the training goals are drawn from (metres).
DEFAULT_REGION = TaskRegion(np.array([0.6, 0.6]), np.array([1.8, 1.8]))
#: Width of the extrapolation band around the region (metres); every goal in it is reachable.
DEFAULT_EXTRAPOLATION_MARGIN = 0.4
#: Tolerance on ``||f(q*) - x||`` for a solve to count as a success (metres).
TASK_TOLERANCE = 1e-9
#: Largest accepted first-order optimality residual, see ``stationarity_residual`` (radians).
STATIONARITY_TOLERANCE = 1e-7
LINK_LENGTH = 1.0
_LINK_LENGTHS = np.full(3, LINK_LENGTH)
_LINK_LENGTHS.setflags(write=False)
#: Goals fair to evaluate on stay this close to the base (metres): clear of full stretch.
REGULAR_REACH = 2.9


def tip_position(q: np.ndarray) -> np.ndarray:
    """Closed-form tip position ``(x, y)`` (metres) of poses ``(..., 3)`` (radians).

    Equal to the MultibodyPlant's forward kinematics (tested); used in the planner's hot
    loop, where a plant context per call would dominate the time.
    """
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (3,):
        raise InputError(f"arm poses must have shape (3,) or (N, 3), got {q.shape}")
    angles = q.cumsum(axis=-1)
    # The cosines and sines in one buffer, summed with the link lengths by one product: at
    # N ~ 30 the calls cost more than the arithmetic, and np.sum's reductions most.
    trig = np.empty(q.shape[:-1] + (2, 3))
    np.cos(angles, out=trig[..., 0, :])
    np.sin(angles, out=trig[..., 1, :])
    return trig @ _LINK_LENGTHS


def build_arm_plant() -> tuple[MultibodyPlant, object]:
    """A finalized continuous MultibodyPlant of ``sdf/three_link_arm.sdf`` and its context."""
    plant = MultibodyPlant(time_step=0.0)
    parser = ConfigureParser(Parser(plant))
    parser.AddModelsFromUrl(model_url("three_link_arm.sdf"))
    plant.Finalize()
    return plant, plant.CreateDefaultContext()


@dataclass(frozen=True)
class _MarginLayout:
    """Columns of a margin list: joint limits ``sign * q[joint] + offset``, then extras."""

    names: tuple[str, ...]
    limit_columns: np.ndarray
    limit_joints: np.ndarray
    signs: np.ndarray
    offsets: np.ndarray
    extra: tuple[tuple[int, str], ...]


class ThreeLinkArmSkill(DrakeIKSkill):
    """Redundancy resolution ``min ||q - q_c||^2 s.t. tip(q) = x`` for the planar 3-link arm.

    A :class:`~drake_manifold.skills.ik.DrakeIKSkill`: the program is built once (:meth:`build`);
    each solve only moves the tip position constraint's bounds (:meth:`set_goal`).

    Args:
        q_c: ``(3,)`` convenience pose, radians.
        region: task-space box of the training goals (metres).
        solver: ``"snopt"`` (default) or ``"ipopt"``; the other one is the fallback.
    """

    name = "three_link_arm"
    joint_names = ("joint1", "joint2", "joint3")
    task_names = ("tip_x", "tip_y")
    snopt_options = {"Major optimality tolerance": 1e-10, "Major feasibility tolerance": 1e-12}
    ipopt_options = {"tol": 1e-12}
    task_tolerance = TASK_TOLERANCE
    constraint_tolerance = TASK_TOLERANCE
    kkt_tolerance = STATIONARITY_TOLERANCE

    def __init__(
        self,
        q_c: np.ndarray = DEFAULT_Q_C,
        region: TaskRegion = DEFAULT_REGION,
        solver: str = "snopt",
    ):
        self.q_c = as_array(q_c, "q_c", (3,))
        self.region = region
        plant, context = build_arm_plant()
        self._tip = plant.GetFrameByName("tip")
        super().__init__(plant, context, solver=solver)
        self._context = self.plant_context

    def build(self, ik: InverseKinematics, q) -> None:
        """Tip at the goal (x, y; z free) and the quadratic cost ``||q - q_c||²``."""
        self.goal = ik.AddPositionConstraint(
            self._tip,
            np.zeros(3),
            self.plant.world_frame(),
            np.array([0.0, 0.0, -np.inf]),
            np.array([0.0, 0.0, np.inf]),
        )
        ik.get_mutable_prog().AddQuadraticErrorCost(np.eye(3), self.q_c, q)

    def set_goal(self, x: np.ndarray) -> None:
        bound = np.array([x[0], x[1], 0.0])
        free_z = np.array([0.0, 0.0, np.inf])
        self.goal.evaluator().set_bounds(bound - free_z, bound + free_z)

    # --- task map -------------------------------------------------------------------------
    def task_map(self, q: np.ndarray) -> np.ndarray:
        """Tip position ``(x, y)`` in metres: ``(3,) -> (2,)`` or ``(N, 3) -> (N, 2)``."""
        return tip_position(q)

    def task_jacobian(self, q: np.ndarray) -> np.ndarray:
        """``df/dq``, shape ``(2, 3)`` for one pose ``(3,)``."""
        q = np.asarray(q, dtype=float)
        if q.shape != (3,):
            raise InputError(f"the task Jacobian takes one arm pose of shape (3,), got {q.shape}")
        angles = np.cumsum(q)
        # Joint k moves every link from k on: reverse cumulative sums of the link terms.
        dx = -np.cumsum((LINK_LENGTH * np.sin(angles))[::-1])[::-1]
        dy = np.cumsum((LINK_LENGTH * np.cos(angles))[::-1])[::-1]
        return np.stack([dx, dy])

    # --- vectorised inequalities, for the crease planner's hot loops (docs/DESIGN.md §10) ---
    #: :meth:`cost_gradient` takes ``(N, 3)`` batches as well.
    cost_gradient_is_batched = True

    def cost_gradient(self, q: np.ndarray) -> np.ndarray:
        """Gradient of the cost ``||q - q_c||²``: ``(3,) -> (3,)`` or ``(N, 3) -> (N, 3)``."""
        return 2.0 * (np.asarray(q, dtype=float) - self.q_c)

    def margin_array(self, Q: np.ndarray, names: list[str]) -> np.ndarray:
        """Vectorised :meth:`constraint_margins` of ``names``: ``(N, 3)`` poses ->
        ``(N, len(names))`` (radians for joint limits, metres for the others)."""
        Q = np.asarray(Q, dtype=float)
        layout = self._margin_layout(names)
        out = np.empty((len(Q), len(layout.names)))
        if len(layout.limit_joints):
            out[:, layout.limit_columns] = Q[:, layout.limit_joints] * layout.signs + layout.offsets
        if layout.extra:
            extra = self.extra_margin_array(Q)
            for k, name in layout.extra:
                out[:, k] = extra[name]
        return out

    def margin_gradients(self, Q: np.ndarray, names: list[str]) -> np.ndarray:
        """``d margin / dq`` of ``names`` at ``(N, 3)`` poses, shape ``(N, len(names), 3)``."""
        Q = np.asarray(Q, dtype=float)
        layout = self._margin_layout(names)
        out = np.zeros((len(Q), len(layout.names), 3))
        if len(layout.limit_joints):
            out[:, layout.limit_columns, layout.limit_joints] = layout.signs
        if layout.extra:
            extra = self.extra_margin_gradients(Q)
            for k, name in layout.extra:
                out[:, k] = extra[name]
        return out

    def _margin_layout(self, names: list[str]) -> _MarginLayout:
        """Which of ``names`` are joint limits (column, joint, sign, offset) and which are
        the extra constraints; cached per name list, it is the same in every hot loop."""
        key = tuple(names)
        cache = self.__dict__.setdefault("_margin_layouts", {})
        if key not in cache:
            extra_names = set(self.extra_margin_array(np.zeros((1, 3))))
            columns, joints, signs, offsets, extra = [], [], [], [], []
            for k, name in enumerate(key):
                joint, lower = self._joint_limit(name)
                if joint is not None:
                    columns.append(k)
                    joints.append(joint)
                    signs.append(1.0 if lower else -1.0)
                    offsets.append(-self.joint_lower[joint] if lower else self.joint_upper[joint])
                elif name in extra_names:
                    extra.append((k, name))
                else:
                    raise InputError(f"{self.name} has no inequality named {name!r}")
            cache[key] = _MarginLayout(
                key, np.array(columns, int), np.array(joints, int), np.array(signs),
                np.array(offsets, float), tuple(extra),
            )  # fmt: skip
        return cache[key]

    def margin_hessians(self, Q: np.ndarray, names: list[str]) -> np.ndarray:
        """``d² margin / dq²`` of ``names`` at ``(N, 3)`` poses, shape ``(N, len(names), 3, 3)``
        (joint limits are linear: zero)."""
        Q = np.asarray(Q, dtype=float)
        extra = self.extra_margin_hessians(Q)
        out = np.zeros((len(Q), len(names), 3, 3))
        for k, name in enumerate(names):
            if name in extra:
                out[:, k] = extra[name]
            elif self._joint_limit(name)[0] is None:
                raise InputError(f"{self.name} has no inequality named {name!r}")
        return out

    def _joint_limit(self, name: str) -> tuple[int | None, bool]:
        kind, _, joint = name.partition(":")
        if kind in ("joint_lower", "joint_upper") and joint in self.joint_names:
            return self.joint_names.index(joint), kind == "joint_lower"
        return None, False

    def extra_margin_array(self, Q: np.ndarray) -> dict[str, np.ndarray]:
        """Margins of the constraints :meth:`build` adds: name -> ``(N,)`` at ``(N, 3)``."""
        return {}

    def extra_margin_gradients(self, Q: np.ndarray) -> dict[str, np.ndarray]:
        """Gradients ``(N, 3)`` of :meth:`extra_margin_array`'s margins."""
        return {}

    def extra_margin_hessians(self, Q: np.ndarray) -> dict[str, np.ndarray]:
        """Hessians ``(N, 3, 3)`` of :meth:`extra_margin_array`'s margins."""
        return {}

    def task_jacobians(self, Q: np.ndarray) -> np.ndarray:
        """``df/dq`` of ``(N, 3)`` poses, shape ``(N, 2, 3)``."""
        angles = np.cumsum(np.asarray(Q, dtype=float), axis=1)
        # Joint k moves every link from k on: reverse cumulative sums of the link terms.
        out = np.empty((len(angles), 2, 3))
        np.cumsum(np.sin(angles)[:, ::-1], axis=1, out=out[:, 0, ::-1])
        np.cumsum(np.cos(angles)[:, ::-1], axis=1, out=out[:, 1, ::-1])
        out[:, 0] *= -LINK_LENGTH
        out[:, 1] *= LINK_LENGTH
        return out

    def plant_task_map(self, q: np.ndarray) -> np.ndarray:
        """The tip position from the MultibodyPlant's kinematics (checks :meth:`task_map`)."""
        self.plant.SetPositions(self._context, np.asarray(q, dtype=float))
        X_WT: RigidTransform = self._tip.CalcPoseInWorld(self._context)
        return X_WT.translation()[:2]

    def is_reachable(self, x: np.ndarray) -> bool:
        return float(np.linalg.norm(x)) <= 3.0 * LINK_LENGTH

    def is_regular_goal(self, x: np.ndarray) -> bool:
        """Clear of full stretch (``|x| < REGULAR_REACH``), where the optimal pose is singular."""
        return float(np.linalg.norm(x)) < REGULAR_REACH

    def default_initial_guess(self, x: np.ndarray) -> np.ndarray:
        return self.q_c.copy()

    def stationarity_residual(self, q: np.ndarray) -> float:
        """``||(I - J⁺J)(q - q_c)||``: the first-order optimality residual (radians) when no
        joint limit is active (then it equals ``details["kkt_residual"]``, which also accounts
        for active limits).

        At such an optimum ``q - q_c`` lies in the row space of the task Jacobian, so its
        null-space component vanishes.
        """
        jacobian = self.task_jacobian(q)
        offset = q - self.q_c
        return float(np.linalg.norm(offset - np.linalg.pinv(jacobian) @ (jacobian @ offset)))

    def describe(self) -> dict:
        return {**super().describe(), "q_c": self.q_c.tolist()}
