"""The KHR-1HV humanoid wing: model, stepping skills and demos, step planner, walk diagrams.

Modules: ``model`` (the SDF robot), ``task_space`` (the stepping skills' regions, mirroring
and goal paths, pure numpy), ``skills`` (the Drake stepping programs), ``stepping``
(demo generation), ``kinematics`` (batched numpy kinematics), ``step_planner`` (steps
planned on the learnt manifolds), ``footsteps``, ``disturbances`` (torso pushes),
``reactive`` (capture point, re-planning within a step), ``systems`` (the planner
LeafSystem), ``diagram`` (the walk's Drake diagram), ``simulation`` (its settings), ``walk``
(simulation and summary), ``campaign`` (many walks in parallel, with statistics) and
``push_bench`` (the push-recovery benchmark), ``capturability`` (what a push needs of a
capture step); ``sensitivities`` (the optimiser's ``dq*/dx``
at the demos) and ``phase_chart`` (the candidate sensitivity chart of a phase).
"""

from drake_manifold.humanoid.campaign import (
    CampaignSettings,
    RecordPolicy,
    compare_simulations,
    run_campaign,
)
from drake_manifold.humanoid.diagram import WalkHandles, WalkStart, build_walk_diagram
from drake_manifold.humanoid.disturbances import Push, PushSource, parse_push, random_pushes
from drake_manifold.humanoid.footsteps import (
    Footstep,
    FootstepSource,
    check_footsteps_in_range,
    footsteps_from_targets,
    footsteps_to_goal,
    load_footsteps,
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
from drake_manifold.humanoid.phase_chart import PhaseChart, phase_chart
from drake_manifold.humanoid.sensitivities import (
    PhaseSensitivities,
    load_default_sensitivities,
    load_sensitivities,
    phase_sensitivities,
    write_sensitivities,
)
from drake_manifold.humanoid.simulation import SimulationSettings
from drake_manifold.humanoid.step_planner import StepPlan, StepPlanner
from drake_manifold.humanoid.systems import ManifoldStepPlanner, ReplanRecord
from drake_manifold.humanoid.task_space import (
    PHASES,
    mirror_goal,
    phase_region,
    smoothstep,
    swing_goals,
    weight_shift_goals,
)
from drake_manifold.humanoid.view import view_khr1hv
from drake_manifold.humanoid.walk import run_default_walk, run_walk
from drake_manifold.viewer import register_view

register_view("khr1hv", view_khr1hv)

__all__ = [
    "JOINT_NAMES",
    "LEG_JOINTS",
    "CampaignSettings",
    "Footstep",
    "FootstepSource",
    "ManifoldStepPlanner",
    "PHASES",
    "PhaseChart",
    "PhaseSensitivities",
    "Push",
    "PushSource",
    "RecordPolicy",
    "ReplanRecord",
    "SimulationSettings",
    "StepPlan",
    "StepPlanner",
    "WalkHandles",
    "WalkStart",
    "add_ground",
    "add_khr1hv",
    "build_walk_diagram",
    "check_footsteps_in_range",
    "compare_simulations",
    "footsteps_from_targets",
    "footsteps_to_goal",
    "joint_position_indices",
    "load_default_sensitivities",
    "load_footsteps",
    "load_sensitivities",
    "mirror_goal",
    "mirror_pose",
    "nominal_pose",
    "parse_push",
    "phase_chart",
    "phase_region",
    "phase_sensitivities",
    "random_footsteps",
    "random_pushes",
    "run_campaign",
    "run_default_walk",
    "run_walk",
    "set_pose",
    "smoothstep",
    "swing_goals",
    "weight_shift_goals",
    "write_sensitivities",
]
