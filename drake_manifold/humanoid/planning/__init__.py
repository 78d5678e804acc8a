"""Planning steps on the learnt manifolds: phase charts (``phase_chart``), the step planner
(``step_planner``, on the phase models of the private ``_phase_model``), footstep sources
(``footsteps``) and capture-point re-planning (``reactive``).
"""

from drake_manifold.humanoid.planning._phase_model import PlanningError
from drake_manifold.humanoid.planning.footstep_files import load_footsteps
from drake_manifold.humanoid.planning.footsteps import (
    Footstep,
    FootstepSource,
    check_footsteps_in_range,
    footsteps_from_targets,
    footsteps_to_goal,
    random_footsteps,
)
from drake_manifold.humanoid.planning.phase_chart import (
    CHORD_STEPS,
    SHIPPED_AXIS_SCALES,
    SHIPPED_SHAPES,
    TRAJECTORY_FOLDS,
    PhaseChart,
    phase_chart,
    shipped_chart_parameters,
)
from drake_manifold.humanoid.planning.reactive import (
    CONTACT_HALF_EXTENTS,
    GRAVITY,
    SwingReplan,
    WeightShiftReplan,
    as_box,
    capture_foothold,
    capture_point,
    capturing_foothold,
    double_support_holds,
    outside_support,
    replan_swing,
    replan_via_points,
    replan_weight_shift,
    support_box,
)
from drake_manifold.humanoid.planning.step_planner import (
    PHASE_MODELS,
    SWING_MODES,
    PhasePlan,
    StepPlan,
    StepPlanner,
)

__all__ = [
    "PHASE_MODELS",
    "SWING_MODES",
    "CHORD_STEPS",
    "CONTACT_HALF_EXTENTS",
    "Footstep",
    "FootstepSource",
    "GRAVITY",
    "PhaseChart",
    "PhasePlan",
    "PlanningError",
    "SHIPPED_AXIS_SCALES",
    "SHIPPED_SHAPES",
    "StepPlan",
    "StepPlanner",
    "SwingReplan",
    "TRAJECTORY_FOLDS",
    "WeightShiftReplan",
    "as_box",
    "capture_foothold",
    "capture_point",
    "capturing_foothold",
    "check_footsteps_in_range",
    "double_support_holds",
    "footsteps_from_targets",
    "footsteps_to_goal",
    "load_footsteps",
    "outside_support",
    "phase_chart",
    "shipped_chart_parameters",
    "random_footsteps",
    "replan_swing",
    "replan_via_points",
    "replan_weight_shift",
    "support_box",
]
