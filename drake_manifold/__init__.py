"""drake-manifold: learn skill manifolds from optimal Drake demos, plan geodesics on them.

Pipeline (one module per stage, data flowing one way)::

    skill (ik: DrakeIKSkill) -> demos -> graph -> lsml (tangent model) -> geodesic (planner)
          -> manifold -> evaluation -> viz

``pipeline`` chains them for any skill (``make_demos``, ``learn_manifold``), and
``evaluation.evaluate_manifold`` runs the evaluation protocol.

The package root is the generic library; each robot is a wing that uses it
(:mod:`drake_manifold.arm`, :mod:`drake_manifold.humanoid`). See the README for the method
and the API by example, and ``docs/DESIGN.md`` for the design rationale.
"""

from drake_manifold._version import __version__
from drake_manifold.baselines.models import (
    KinematicTrajOptBaseline,
    LinearJointBaseline,
    NearestDemoBaseline,
    ProMPBaseline,
    RegressionBaseline,
)
from drake_manifold.baselines.skill import compare_skill
from drake_manifold.errors import (
    DataFileError,
    DrakeManifoldError,
    InputError,
    OptimiserFailure,
    SkillContractError,
    UnreachableGoalError,
)
from drake_manifold.evaluation.protocol import PathOptimality, evaluate_manifold, path_optimality
from drake_manifold.evaluation.queries import EvaluationSettings
from drake_manifold.learning.graph import (
    DisconnectedDataWarning,
    NeighbourhoodGraph,
    build_neighbourhood_graph,
)
from drake_manifold.learning.lsml import TangentSpaceModel
from drake_manifold.learning.selection import GridEdgeWarning, select_model
from drake_manifold.pipeline import (
    LearnSettings,
    check_demos_for,
    grid_goal_paths,
    learn_creased,
    learn_manifold,
    load_manifold,
    load_skill,
    make_demos,
)
from drake_manifold.planning.chart_geodesic import ChartGeodesicPlanner, ChartGeodesicResult
from drake_manifold.planning.creases.learn import UnchartedFaceWarning, learn_creased_manifold
from drake_manifold.planning.creases.manifold import CreasedManifold
from drake_manifold.planning.geodesic import GeodesicPlanner, GeodesicResult, TaskGoalResult
from drake_manifold.planning.manifold import OutsideSupportWarning, SkillManifold
from drake_manifold.skills.constraints import CreaseWarning, diagnose_creases
from drake_manifold.skills.demos import DemoSet, solve_goal_paths
from drake_manifold.skills.ik import DrakeIKSkill
from drake_manifold.skills.skill import OptimalPose, Skill, TaskRegion, check_skill_outputs
from drake_manifold.utils.parallel import run_jobs

__all__ = [
    "ChartGeodesicPlanner",
    "ChartGeodesicResult",
    "CreaseWarning",
    "CreasedManifold",
    "DataFileError",
    "DemoSet",
    "DisconnectedDataWarning",
    "DrakeIKSkill",
    "DrakeManifoldError",
    "EvaluationSettings",
    "GeodesicPlanner",
    "GeodesicResult",
    "GridEdgeWarning",
    "InputError",
    "LearnSettings",
    "KinematicTrajOptBaseline",
    "LinearJointBaseline",
    "NearestDemoBaseline",
    "NeighbourhoodGraph",
    "OptimalPose",
    "OptimiserFailure",
    "OutsideSupportWarning",
    "PathOptimality",
    "ProMPBaseline",
    "RegressionBaseline",
    "Skill",
    "SkillManifold",
    "TangentSpaceModel",
    "TaskGoalResult",
    "TaskRegion",
    "UnchartedFaceWarning",
    "SkillContractError",
    "UnreachableGoalError",
    "__version__",
    "build_neighbourhood_graph",
    "check_demos_for",
    "check_skill_outputs",
    "compare_skill",
    "diagnose_creases",
    "learn_creased_manifold",
    "evaluate_manifold",
    "grid_goal_paths",
    "learn_creased",
    "learn_manifold",
    "load_manifold",
    "load_skill",
    "make_demos",
    "path_optimality",
    "run_jobs",
    "select_model",
    "solve_goal_paths",
]
