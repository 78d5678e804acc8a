"""The walk's Drake systems: the planner ``LeafSystem`` (``planner``), its abstract state
and records (``planner_state``) and the reactive controller it delegates to within a step
(``reactive_control``), torso pushes (``disturbances``) and the diagram that wires them to
the plant (``diagram``).
"""

from drake_manifold.humanoid.systems.diagram import (
    AddPushSource,
    AddStateLogger,
    AddStepPlanner,
    AddWalkPlant,
    AddWalkVisualizer,
    SetInitialPose,
    WalkHandles,
    WalkStart,
    aim_camera,
    build_walk_diagram,
    draw_com_trace,
    draw_targets,
)
from drake_manifold.humanoid.systems.disturbances import (
    DEFAULT_PUSH_DURATION_S,
    Push,
    PushSource,
    draw_push_arrows,
    parse_push,
    random_pushes,
)
from drake_manifold.humanoid.systems.planner import (
    ManifoldStepPlanner,
    ServoDroopCompensation,
    target_in_sole_frame,
)
from drake_manifold.humanoid.systems.planner_state import PlannerState, ReplanRecord, StepRecord
from drake_manifold.humanoid.systems.reactive_control import ReactiveController

__all__ = [
    "AddPushSource",
    "AddStateLogger",
    "AddStepPlanner",
    "AddWalkPlant",
    "AddWalkVisualizer",
    "SetInitialPose",
    "DEFAULT_PUSH_DURATION_S",
    "ManifoldStepPlanner",
    "PlannerState",
    "Push",
    "PushSource",
    "ReactiveController",
    "ReplanRecord",
    "ServoDroopCompensation",
    "StepRecord",
    "WalkHandles",
    "WalkStart",
    "aim_camera",
    "build_walk_diagram",
    "draw_com_trace",
    "draw_push_arrows",
    "draw_targets",
    "parse_push",
    "random_pushes",
    "target_in_sole_frame",
]
