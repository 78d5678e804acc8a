"""The KHR-1HV humanoid wing: model, stepping skills and demos, step planner, walk diagrams.

Modules: ``model`` (the SDF robot), ``skills`` (the Drake stepping programs), ``stepping``
(demo generation), ``kinematics`` (batched numpy kinematics), ``step_planner`` (steps
planned on the learnt manifolds), ``footsteps``, ``systems`` (the planner LeafSystem),
``diagram`` (the walk's Drake diagram) and ``walk`` (simulation and summary).
"""

from drake_manifold.humanoid.baselines import compare_humanoid
from drake_manifold.humanoid.diagram import WalkHandles, WalkStart, build_walk_diagram
from drake_manifold.humanoid.footsteps import (
    Footstep,
    FootstepSource,
    footsteps_from_targets,
    random_footsteps,
)
from drake_manifold.humanoid.model import (
    JOINT_NAMES,
    LEG_JOINTS,
    add_ground,
    add_khr1hv,
    joint_position_indices,
    mirror_pose,
    nominal_pose,
    set_pose,
)
from drake_manifold.humanoid.step_planner import StepPlan, StepPlanner
from drake_manifold.humanoid.systems import GeodesicStepPlanner
from drake_manifold.humanoid.walk import run_default_walk, run_walk

__all__ = [
    "JOINT_NAMES",
    "LEG_JOINTS",
    "Footstep",
    "FootstepSource",
    "GeodesicStepPlanner",
    "StepPlan",
    "StepPlanner",
    "WalkHandles",
    "WalkStart",
    "add_ground",
    "add_khr1hv",
    "build_walk_diagram",
    "compare_humanoid",
    "footsteps_from_targets",
    "joint_position_indices",
    "mirror_pose",
    "nominal_pose",
    "random_footsteps",
    "run_default_walk",
    "run_walk",
    "set_pose",
]
