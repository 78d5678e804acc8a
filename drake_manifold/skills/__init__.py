"""Stage 1, skills and their demos: the :class:`Skill` contract, :class:`DrakeIKSkill`
(a skill from a Drake program) and optimal demos along goal paths (``demos``).
"""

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
)

__all__ = [
    "ConstraintRows",
    "DEMO_SET_KIND",
    "DEMO_SET_VERSION",
    "DemoSet",
    "DrakeIKSkill",
    "OptimalPose",
    "SNOPT_INFO_CANNOT_IMPROVE",
    "Skill",
    "TaskRegion",
    "cached_skill",
    "collect_demo_set",
    "failure_record",
    "solve_goal_path",
    "solve_goal_paths",
]
