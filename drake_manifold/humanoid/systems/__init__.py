"""The walk's Drake systems: the planner ``LeafSystem`` (``planner``), torso pushes
(``disturbances``) and the diagram that wires them to the plant (``diagram``).
"""

from drake_manifold.humanoid.systems.diagram import (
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
    PlannerState,
    ReplanRecord,
    ServoDroopCompensation,
    StepRecord,
    target_in_sole_frame,
)

__all__ = [
    "DEFAULT_PUSH_DURATION_S",
    "ManifoldStepPlanner",
    "PlannerState",
    "Push",
    "PushSource",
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
