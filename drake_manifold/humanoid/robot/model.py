"""The KHR-1HV humanoid model: loading, joint order, poses, mirror symmetry.

Conventions (also documented in ``sdf/khr1hv.sdf``):

- Frames: x forward, y left, z up. The floating base is the body ``torso``. The frames
  ``left_sole`` / ``right_sole`` sit at the centre of each sole's bottom surface, z up,
  x forward.
- Joint space of the skills: the 19 joint angles in :data:`JOINT_NAMES` order (radians),
  never Drake's full position vector (which also holds the floating base).
- Signs: yaw joints turn about +z, roll joints about +x, pitch joints and knees about +y,
  elbows about -y. So knees and elbows bend positive (one way only); a crouch has hip
  pitch < 0, knee > 0, ankle pitch < 0 (foot flat when hip + knee + ankle pitch = 0).
- Mirror symmetry about the torso's x-z plane: :func:`mirror_pose` swaps left and right and
  negates the roll and yaw joints. FK of a mirrored pose is the mirrored FK.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame, JointIndex, ModelInstanceIndex
from pydrake.systems.framework import Context

from drake_manifold.errors import InputError, as_array
from drake_manifold.io.resources import ConfigureParser, model_url

MODEL_FILE = "khr1hv.sdf"
GROUND_FILE = "ground.sdf"
TORSO_BODY = "torso"

_LEG = ("hip_yaw", "hip_roll", "hip_pitch", "knee", "ankle_pitch", "ankle_roll")
_ARM = ("shoulder_pitch", "shoulder_roll", "elbow")

#: The 19 joints of the skills' joint space, in this order.
JOINT_NAMES: tuple[str, ...] = (
    *(f"left_{j}" for j in _LEG),
    *(f"right_{j}" for j in _LEG),
    *(f"left_{j}" for j in _ARM),
    *(f"right_{j}" for j in _ARM),
    "head_yaw",
)
#: The 12 leg joints (left leg then right leg).
LEG_JOINTS: tuple[str, ...] = JOINT_NAMES[:12]
LEFT_LEG_JOINTS: tuple[str, ...] = JOINT_NAMES[0:6]
RIGHT_LEG_JOINTS: tuple[str, ...] = JOINT_NAMES[6:12]
ARM_JOINTS: tuple[str, ...] = JOINT_NAMES[12:18]
#: Joints whose angle changes sign under the left-right mirror map.
MIRROR_NEGATED_JOINTS: tuple[str, ...] = tuple(
    n for n in JOINT_NAMES if n.endswith(("_yaw", "_roll"))
)

#: Sole outline (m): 100 x 61 mm.
SOLE_LENGTH = 0.100
SOLE_WIDTH = 0.061
#: Radius of the four corner contact spheres of each sole (m); their centres are inset by it.
SOLE_SPHERE_RADIUS = 0.003
#: Half extents (x, y) of the rectangle of each sole's ground contact points (m): the
#: support polygon of one foot, in its sole frame.
SOLE_SUPPORT_HALF_EXTENTS = (
    SOLE_LENGTH / 2 - SOLE_SPHERE_RADIUS,
    SOLE_WIDTH / 2 - SOLE_SPHERE_RADIUS,
)
#: Lateral distance between the sole centres with zero hip and ankle roll (m).
NOMINAL_STANCE_WIDTH = 0.075


def _mirror_permutation() -> tuple[np.ndarray, np.ndarray]:
    index = {n: i for i, n in enumerate(JOINT_NAMES)}

    def partner(name: str) -> str:
        if name.startswith("left_"):
            return "right_" + name[5:]
        if name.startswith("right_"):
            return "left_" + name[6:]
        return name

    perm = np.array([index[partner(n)] for n in JOINT_NAMES])
    sign = np.array([-1.0 if n in MIRROR_NEGATED_JOINTS else 1.0 for n in JOINT_NAMES])
    return perm, sign


#: ``mirror_pose(q)[i] = MIRROR_SIGN[i] * q[MIRROR_PERMUTATION[i]]``.
MIRROR_PERMUTATION, MIRROR_SIGN = _mirror_permutation()


def mirror_pose(q: np.ndarray) -> np.ndarray:
    """The mirror image of pose(s) ``q`` about the torso's x-z plane.

    ``q``: ``(19,)`` or ``(N, 19)`` joint angles in :data:`JOINT_NAMES` order (radians).
    Swaps left and right joints and negates roll and yaw joints; an involution.
    """
    q = as_array(q, "q", (len(JOINT_NAMES),), allow_batch=True)
    return MIRROR_SIGN * q[..., MIRROR_PERMUTATION]


def mirror_position(p: np.ndarray) -> np.ndarray:
    """Mirror point(s) ``p`` (``(..., 3)`` or ``(..., 2)``, metres) about the x-z plane: y -> -y."""
    p = np.array(p, dtype=float)
    p[..., 1] *= -1.0
    return p


def nominal_pose() -> np.ndarray:
    """The nominal crouched standing pose, ``(19,)`` radians in :data:`JOINT_NAMES` order.

    Hip pitch -0.35, knee 0.70, ankle pitch -0.35 (soles flat), other leg joints 0; arms
    slightly out (shoulder roll +-0.15, elbow 0.3 flexed); head 0. Mirror-symmetric.
    """
    values = {
        "hip_yaw": 0.0,
        "hip_roll": 0.0,
        "hip_pitch": -0.35,
        "knee": 0.70,
        "ankle_pitch": -0.35,
        "ankle_roll": 0.0,
        "shoulder_pitch": 0.0,
        "elbow": 0.30,
    }
    q = np.zeros(len(JOINT_NAMES))
    for i, name in enumerate(JOINT_NAMES):
        side, _, joint = name.partition("_")
        if name == "head_yaw":
            q[i] = 0.0
        elif joint == "shoulder_roll":
            q[i] = 0.15 if side == "left" else -0.15
        else:
            q[i] = values[joint]
    return q


def add_khr1hv(plant: MultibodyPlant, parser: Parser | None = None) -> ModelInstanceIndex:
    """Add the KHR-1HV (floating torso, 19 actuated revolute joints) to an unfinalised plant.

    Parses ``package://drake_manifold/khr1hv.sdf`` with strict parsing.
    """
    parser = ConfigureParser(parser or Parser(plant))
    (model,) = parser.AddModels(url=model_url(MODEL_FILE))
    return model


def add_ground(plant: MultibodyPlant, parser: Parser | None = None) -> ModelInstanceIndex:
    """Add the static ground (top face at world z = 0, friction 1.0) to an unfinalised plant."""
    parser = ConfigureParser(parser or Parser(plant))
    (model,) = parser.AddModels(url=model_url(GROUND_FILE))
    return model


def joint_position_indices(plant: MultibodyPlant, model: ModelInstanceIndex) -> np.ndarray:
    """Indices into the plant's position vector of the joints of :data:`JOINT_NAMES`, ``(19,)``."""
    return np.array(
        [plant.GetJointByName(n, model).position_start() for n in JOINT_NAMES], dtype=int
    )


def joint_velocity_indices(plant: MultibodyPlant, model: ModelInstanceIndex) -> np.ndarray:
    """Indices into the plant's velocity vector of the joints of :data:`JOINT_NAMES`, ``(19,)``."""
    return np.array(
        [plant.GetJointByName(n, model).velocity_start() for n in JOINT_NAMES], dtype=int
    )


def actuator_joint_order(plant: MultibodyPlant, model: ModelInstanceIndex) -> np.ndarray:
    """``perm`` with ``q[perm]`` = joint angles in the model's actuator order, ``(19,)``.

    ``q`` is in :data:`JOINT_NAMES` order. The plant must be finalised (actuator indices are
    empty before ``Finalize()``).
    """
    index = {n: i for i, n in enumerate(JOINT_NAMES)}
    actuators = plant.GetJointActuatorIndices(model)
    if len(actuators) != len(JOINT_NAMES):
        raise InputError(
            f"expected {len(JOINT_NAMES)} actuators in the KHR-1HV model, found "
            f"{len(actuators)} (is the plant finalised?)"
        )
    return np.array([index[plant.get_joint_actuator(a).joint().name()] for a in actuators])


def desired_state(
    plant: MultibodyPlant,
    model: ModelInstanceIndex,
    q: np.ndarray,
    v: np.ndarray | None = None,
) -> np.ndarray:
    """The value ``[q_d; v_d]`` (``(38,)``, actuator order) for the plant's desired-state input.

    ``q``, ``v``: ``(19,)`` joint angles (rad) and rates (rad/s) in :data:`JOINT_NAMES` order;
    ``v`` defaults to zero.
    """
    q = as_array(q, "q", (len(JOINT_NAMES),))
    v = np.zeros_like(q) if v is None else as_array(v, "v", (len(JOINT_NAMES),))
    perm = actuator_joint_order(plant, model)
    return np.concatenate([q[perm], v[perm]])


def sole_frame(plant: MultibodyPlant, model: ModelInstanceIndex, side: str) -> Frame:
    """The ``left_sole`` or ``right_sole`` frame."""
    return plant.GetFrameByName(f"{_check_side(side)}_sole", model)


class SoleFrames:
    """Both sole frames of ``model`` in ``plant``, looked up by index at each use:
    ``frames["left"]`` is :func:`sole_frame` ``(plant, model, "left")``.

    Use it in what a system of the plant's own diagram keeps: a Python system that holds a
    Drake ``Frame`` or ``Body`` of such a plant (itself or through an object of its own)
    keeps the diagram alive for the rest of the process (docs/DESIGN.md §7); an index does
    not."""

    def __init__(self, plant: MultibodyPlant, model: ModelInstanceIndex):
        self._plant = plant
        self._index = {side: sole_frame(plant, model, side).index() for side in ("left", "right")}

    def __getitem__(self, side: str) -> Frame:
        return self._plant.get_frame(self._index[_check_side(side)])


def set_pose(
    plant: MultibodyPlant,
    context: Context,
    q: np.ndarray,
    stance: str = "left",
    X_WS: RigidTransform | None = None,  # Drake's monogram notation
    model: ModelInstanceIndex | None = None,
    *,
    position_indices: np.ndarray | None = None,
) -> RigidTransform:
    """Set the 19 joint angles ``q`` (rad, :data:`JOINT_NAMES` order) and place the torso so
    that the ``stance`` sole frame is at ``X_WS`` (default identity: flat on the ground at the
    world origin, x forward). Velocities are left unchanged. Returns the torso pose ``X_WB``.

    ``model`` defaults to the plant's model instance named ``khr1hv``;
    ``position_indices``, to :func:`joint_position_indices` of it (a caller that places
    many poses keeps them: the look-up by name is half the call).
    """
    q = as_array(q, "q", (len(JOINT_NAMES),))
    model = plant.GetModelInstanceByName("khr1hv") if model is None else model
    X_WS = RigidTransform() if X_WS is None else X_WS
    if position_indices is None:
        position_indices = joint_position_indices(plant, model)
    positions = plant.GetPositions(context).copy()
    positions[position_indices] = q
    plant.SetPositions(context, positions)
    torso = plant.GetBodyByName(TORSO_BODY, model)
    # The sole's pose relative to the torso depends on the joints only.
    X_BS = sole_frame(plant, model, stance).CalcPose(context, torso.body_frame())
    X_WB = X_WS @ X_BS.inverse()
    if torso.is_floating_base_body():
        plant.SetFloatingBaseBodyPoseInWorldFrame(context, torso, X_WB)
    else:
        # An explicit floating joint (e.g. the RpyFloatingJoint of the skills' IK plant).
        base_joint(plant, model).SetPose(context, X_WB)
    return X_WB


def base_joint(plant: MultibodyPlant, model: ModelInstanceIndex):
    """The joint between the world and the torso (a floating joint), after ``Finalize()``."""
    torso = plant.GetBodyByName(TORSO_BODY, model)
    for index in range(plant.num_joints()):
        joint = plant.get_joint(JointIndex(index))
        if joint.child_body().index() == torso.index():
            return joint
    raise InputError("the torso has no joint to the world (is the plant finalised?)")


def _check_side(side: str) -> str:
    if side not in ("left", "right"):
        raise InputError(f"side/stance must be 'left' or 'right', got {side!r}")
    return side


def other_side(side: str) -> str:
    """``"right"`` for ``"left"`` and vice versa."""
    return "right" if _check_side(side) == "left" else "left"
