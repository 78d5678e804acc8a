"""The simple models a researcher tries first (``models``), and the side-by-side comparison of
the planner, the baselines and the optimiser on the same queries (``comparison``, ``skill``).
"""

from drake_manifold.baselines.comparison import (
    PLANNER,
    REFERENCE,
    Method,
    baseline_method,
    compare_pose_queries,
    joint_limit_violation,
    planner_bars,
    summarise_methods,
)
from drake_manifold.baselines.models import (
    RBF_KERNELS,
    Baseline,
    KinematicTrajOptBaseline,
    LinearJointBaseline,
    NearestDemoBaseline,
    ProMPBaseline,
    RegressionBaseline,
    fade_endpoints,
    learnt_tangent_map,
)
from drake_manifold.baselines.skill import (
    CHART_GEODESIC,
    chart_geodesic_method,
    compare_on_queries,
    compare_skill,
    learnt_baselines,
    manifold_training_set,
    one_active_set,
    skill_methods,
    skill_violation,
)

__all__ = [
    "Baseline",
    "CHART_GEODESIC",
    "KinematicTrajOptBaseline",
    "LinearJointBaseline",
    "Method",
    "NearestDemoBaseline",
    "PLANNER",
    "ProMPBaseline",
    "RBF_KERNELS",
    "REFERENCE",
    "RegressionBaseline",
    "baseline_method",
    "chart_geodesic_method",
    "compare_on_queries",
    "compare_pose_queries",
    "compare_skill",
    "fade_endpoints",
    "joint_limit_violation",
    "learnt_baselines",
    "learnt_tangent_map",
    "manifold_training_set",
    "one_active_set",
    "planner_bars",
    "skill_methods",
    "skill_violation",
    "summarise_methods",
]
