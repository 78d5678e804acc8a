"""The KHR-1HV robot: its SDF model and joint order (``model``), batched numpy kinematics
(``kinematics``) and a Meshcat viewer (``view``).
"""

from typing import TYPE_CHECKING

from drake_manifold._lazy import lazy_names
from drake_manifold.humanoid.robot.kinematics import (
    KHR1HVKinematics,
    PhaseTaskMap,
    RelativeKinematics,
    default_kinematics,
    weight_shift_task_from,
)
from drake_manifold.humanoid.robot.model import (
    ARM_JOINTS,
    GROUND_FILE,
    JOINT_NAMES,
    LEFT_LEG_JOINTS,
    LEG_JOINTS,
    MIRROR_NEGATED_JOINTS,
    MODEL_FILE,
    NOMINAL_STANCE_WIDTH,
    RIGHT_LEG_JOINTS,
    SOLE_LENGTH,
    SOLE_SPHERE_RADIUS,
    SOLE_SUPPORT_HALF_EXTENTS,
    SOLE_WIDTH,
    TORSO_BODY,
    SoleFrames,
    actuator_joint_order,
    add_ground,
    add_khr1hv,
    base_joint,
    desired_state,
    joint_position_indices,
    joint_velocity_indices,
    mirror_pose,
    mirror_position,
    nominal_pose,
    other_side,
    set_pose,
    sole_frame,
)

if TYPE_CHECKING:
    from drake_manifold.humanoid.robot.view import view_khr1hv

#: Names loaded on first use (matplotlib, Meshcat).
_LAZY = {
    "view_khr1hv": "drake_manifold.humanoid.robot.view",
}
__getattr__, __dir__ = lazy_names(__name__, _LAZY, globals())

__all__ = [
    "ARM_JOINTS",
    "GROUND_FILE",
    "JOINT_NAMES",
    "KHR1HVKinematics",
    "LEFT_LEG_JOINTS",
    "LEG_JOINTS",
    "MIRROR_NEGATED_JOINTS",
    "MODEL_FILE",
    "NOMINAL_STANCE_WIDTH",
    "PhaseTaskMap",
    "RIGHT_LEG_JOINTS",
    "RelativeKinematics",
    "SOLE_LENGTH",
    "SOLE_SPHERE_RADIUS",
    "SOLE_SUPPORT_HALF_EXTENTS",
    "SOLE_WIDTH",
    "TORSO_BODY",
    "actuator_joint_order",
    "add_ground",
    "add_khr1hv",
    "base_joint",
    "default_kinematics",
    "desired_state",
    "joint_position_indices",
    "joint_velocity_indices",
    "mirror_pose",
    "mirror_position",
    "nominal_pose",
    "other_side",
    "set_pose",
    "SoleFrames",
    "sole_frame",
    "view_khr1hv",
    "weight_shift_task_from",
]
