"""The KHR-1HV humanoid wing: the robot, its stepping skills, steps planned on the learnt
manifolds, and walks simulated as Drake diagrams.

Subpackages, in the pipeline's order: ``robot`` (the SDF model, batched kinematics, a
viewer), ``skills`` (task regions, the Drake stepping programs, demos and their
sensitivities), ``planning`` (phase charts, the step planner, footsteps, capture-point
re-planning), ``systems`` (the planner ``LeafSystem``, pushes, the walk diagram), ``sim``
(simulation settings, one walk, campaigns) and ``experiment`` (the paper's protocol,
baselines, figures, the push benchmark and capture analysis); ``shipped`` loads what the
package ships.

Importing this face is light: the simulation's names (walks, campaigns, diagrams, the planner
system and the viewer) load on first use, so reading :data:`JOINT_NAMES` does not start
Meshcat, joblib or Dask.
"""

from typing import TYPE_CHECKING

from drake_manifold._lazy import lazy_names
from drake_manifold.humanoid.planning.footstep_files import load_footsteps
from drake_manifold.humanoid.planning.footsteps import (
    Footstep,
    FootstepSource,
    check_footsteps_in_range,
    footsteps_from_targets,
    footsteps_to_goal,
    random_footsteps,
)
from drake_manifold.humanoid.planning.phase_chart import PhaseChart, phase_chart
from drake_manifold.humanoid.planning.step_planner import StepPlan, StepPlanner
from drake_manifold.humanoid.robot.model import (
    JOINT_NAMES,
    LEG_JOINTS,
    add_ground,
    add_khr1hv,
    joint_position_indices,
    mirror_pose,
    nominal_pose,
    set_pose,
)
from drake_manifold.humanoid.shipped import (
    load_default_demos,
    load_default_manifolds,
    load_default_sensitivities,
    shipped_phase_charts,
    write_sensitivities,
)
from drake_manifold.humanoid.skills.sensitivities import (
    PhaseSensitivities,
    load_sensitivities,
    phase_sensitivities,
)
from drake_manifold.humanoid.skills.task_space import (
    PHASES,
    mirror_goal,
    phase_region,
    smoothstep,
    swing_goals,
    weight_shift_goals,
)

if TYPE_CHECKING:
    from drake_manifold.humanoid.robot.view import view_khr1hv
    from drake_manifold.humanoid.sim.campaign import (
        CampaignSettings,
        RecordPolicy,
        compare_simulations,
        run_campaign,
    )
    from drake_manifold.humanoid.sim.scenario import WalkScenario, load_walk_scenario
    from drake_manifold.humanoid.sim.settings import SimulationSettings
    from drake_manifold.humanoid.sim.walk import run_default_walk, run_walk
    from drake_manifold.humanoid.systems.diagram import WalkHandles, WalkStart, build_walk_diagram
    from drake_manifold.humanoid.systems.disturbances import (
        Push,
        PushSource,
        parse_push,
        random_pushes,
    )
    from drake_manifold.humanoid.systems.planner import ManifoldStepPlanner
    from drake_manifold.humanoid.systems.planner_state import ReplanRecord

#: Names loaded on first use, by module (they pull in the simulation and Meshcat).
_LAZY = {
    "SimulationSettings": "drake_manifold.humanoid.sim.settings",
    "WalkScenario": "drake_manifold.humanoid.sim.scenario",
    "load_walk_scenario": "drake_manifold.humanoid.sim.scenario",
    "Push": "drake_manifold.humanoid.systems.disturbances",
    "PushSource": "drake_manifold.humanoid.systems.disturbances",
    "parse_push": "drake_manifold.humanoid.systems.disturbances",
    "random_pushes": "drake_manifold.humanoid.systems.disturbances",
    "view_khr1hv": "drake_manifold.humanoid.robot.view",
    "CampaignSettings": "drake_manifold.humanoid.sim.campaign",
    "RecordPolicy": "drake_manifold.humanoid.sim.campaign",
    "compare_simulations": "drake_manifold.humanoid.sim.campaign",
    "run_campaign": "drake_manifold.humanoid.sim.campaign",
    "run_default_walk": "drake_manifold.humanoid.sim.walk",
    "run_walk": "drake_manifold.humanoid.sim.walk",
    "WalkHandles": "drake_manifold.humanoid.systems.diagram",
    "WalkStart": "drake_manifold.humanoid.systems.diagram",
    "build_walk_diagram": "drake_manifold.humanoid.systems.diagram",
    "ManifoldStepPlanner": "drake_manifold.humanoid.systems.planner",
    "ReplanRecord": "drake_manifold.humanoid.systems.planner_state",
}

__getattr__, __dir__ = lazy_names(__name__, _LAZY, globals())

__all__ = [
    "CampaignSettings",
    "Footstep",
    "FootstepSource",
    "JOINT_NAMES",
    "LEG_JOINTS",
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
    "WalkScenario",
    "WalkStart",
    "view_khr1hv",
    "add_ground",
    "add_khr1hv",
    "build_walk_diagram",
    "check_footsteps_in_range",
    "compare_simulations",
    "footsteps_from_targets",
    "footsteps_to_goal",
    "joint_position_indices",
    "load_default_demos",
    "load_default_manifolds",
    "load_default_sensitivities",
    "load_footsteps",
    "load_sensitivities",
    "load_walk_scenario",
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
    "shipped_phase_charts",
    "smoothstep",
    "swing_goals",
    "weight_shift_goals",
    "write_sensitivities",
]
