"""Creased manifolds: skills whose active inequality constraints change across the task region.

The planner on one chart per active set (``manifold``), crease points, face projection and
the face's tangent field (``faces``), the pieces of a path solved as one system (``joined``),
via points moved to their face's optimum (``optimality``), the crease points of a task line
and the switches a reach missed (``crossings``), and where the demos lie (``support``);
the skill's constraint facts it re-exports live in :mod:`drake_manifold.skills.constraints`.
"""

from drake_manifold.planning.creases.crossings import line_crossings, missed_switch
from drake_manifold.planning.creases.faces import (
    CreasePoint,
    FaceTangentField,
    crease_point,
    face_start,
    keep_constraints,
    project_batch_to_face,
    project_to_face,
)
from drake_manifold.planning.creases.joined import (
    PiecewiseField,
    PinnedGeodesicPlanner,
    joined_pieces,
    joined_planner,
    solve_joined_pieces,
)
from drake_manifold.planning.creases.learn import UnchartedFaceWarning, learn_creased_manifold
from drake_manifold.planning.creases.manifold import (
    CREASED_KIND,
    CREASED_LSML_PLANNER,
    CREASED_PLANNER,
    CREASED_VERSION,
    CreasedGoalResult,
    CreasedManifold,
    CreasedPath,
)
from drake_manifold.planning.creases.optimality import (
    binding_faces,
    optimal_at_goal,
    optimal_on_face,
    refine_on_faces,
    refine_on_planned_faces,
)
from drake_manifold.planning.creases.support import (
    CHART_MARGIN_TOL,
    FACE_SWITCH_BAND,
    DemoSupport,
    check_crease_band,
    on_interior_rows,
)
from drake_manifold.skills.constraints import (
    ACTIVE_TOLERANCE,
    CreaseDiagnosis,
    CreaseWarning,
    active_set,
    all_inequality_names,
    diagnose_creases,
    inequality_margins,
    kkt_multipliers,
    kkt_residual,
    margin_batch,
    margin_hessian_batch,
    margin_jacobian,
    margin_jacobian_batch,
    margin_values,
    path_violation,
    pose_active_sets,
    task_jacobian_batch,
    warn_if_creased,
)

__all__ = [
    "ACTIVE_TOLERANCE",
    "CHART_MARGIN_TOL",
    "CREASED_KIND",
    "CREASED_LSML_PLANNER",
    "CREASED_PLANNER",
    "CREASED_VERSION",
    "CreaseDiagnosis",
    "CreasePoint",
    "CreaseWarning",
    "CreasedGoalResult",
    "CreasedManifold",
    "CreasedPath",
    "DemoSupport",
    "FACE_SWITCH_BAND",
    "FaceTangentField",
    "PiecewiseField",
    "PinnedGeodesicPlanner",
    "UnchartedFaceWarning",
    "active_set",
    "all_inequality_names",
    "binding_faces",
    "check_crease_band",
    "crease_point",
    "diagnose_creases",
    "face_start",
    "inequality_margins",
    "joined_pieces",
    "joined_planner",
    "keep_constraints",
    "kkt_multipliers",
    "kkt_residual",
    "learn_creased_manifold",
    "line_crossings",
    "margin_batch",
    "margin_hessian_batch",
    "margin_jacobian",
    "margin_jacobian_batch",
    "margin_values",
    "missed_switch",
    "on_interior_rows",
    "optimal_at_goal",
    "optimal_on_face",
    "path_violation",
    "pose_active_sets",
    "project_batch_to_face",
    "project_to_face",
    "refine_on_faces",
    "refine_on_planned_faces",
    "solve_joined_pieces",
    "task_jacobian_batch",
    "warn_if_creased",
]
