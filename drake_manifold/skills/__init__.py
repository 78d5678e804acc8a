"""Stage 1, skills and their demos: the :class:`Skill` contract, :class:`DrakeIKSkill`
(a skill from a Drake program), optimal demos along goal paths (``demos``) and the facts of
a skill's inequality constraints: margins, active sets, KKT multipliers, the crease
diagnosis of a demo set (``constraints``).
"""

from drake_manifold.skills.constraints import (
    ACTIVE_TOLERANCE,
    ActiveSet,
    CreaseDiagnosis,
    CreaseWarning,
    active_set,
    all_inequality_names,
    cost_gradient,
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
from drake_manifold.skills.demos import (
    DEMO_SET_KIND,
    DEMO_SET_VERSION,
    DemoSet,
    cached_skill,
    collect_demo_set,
    failure_record,
    solve_goal_path,
    solve_goal_paths,
)
from drake_manifold.skills.ik import (
    SNOPT_INFO_CANNOT_IMPROVE,
    ConstraintRows,
    DrakeIKSkill,
)
from drake_manifold.skills.skill import (
    OptimalPose,
    Skill,
    TaskRegion,
    check_skill_outputs,
)

__all__ = [
    "ACTIVE_TOLERANCE",
    "ActiveSet",
    "ConstraintRows",
    "CreaseDiagnosis",
    "CreaseWarning",
    "DEMO_SET_KIND",
    "DEMO_SET_VERSION",
    "DemoSet",
    "DrakeIKSkill",
    "OptimalPose",
    "SNOPT_INFO_CANNOT_IMPROVE",
    "Skill",
    "TaskRegion",
    "active_set",
    "all_inequality_names",
    "cached_skill",
    "check_skill_outputs",
    "collect_demo_set",
    "cost_gradient",
    "diagnose_creases",
    "failure_record",
    "inequality_margins",
    "kkt_multipliers",
    "kkt_residual",
    "margin_batch",
    "margin_hessian_batch",
    "margin_jacobian",
    "margin_jacobian_batch",
    "margin_values",
    "path_violation",
    "pose_active_sets",
    "solve_goal_path",
    "solve_goal_paths",
    "task_jacobian_batch",
    "warn_if_creased",
]
