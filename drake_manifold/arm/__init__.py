"""The planar 3-link arm wing: the paper's section 3 redundancy-resolution skill.

``skill`` holds the Drake skill, ``experiment`` the paper's protocol on it, ``figures`` the
Fig. 1/2 analogues.
"""

from drake_manifold.arm.baselines import compare_arm
from drake_manifold.arm.constrained import ArmJointLimitSkill, ArmKeepOutSkill
from drake_manifold.arm.crease_figures import draw_creases_figures
from drake_manifold.arm.creased import compare_variants
from drake_manifold.arm.experiment import ArmSettings, evaluate, generate_demos, learn
from drake_manifold.arm.figures import ARM_FIGURE_FILES, draw_arm_figures
from drake_manifold.arm.skill import DEFAULT_Q_C, ThreeLinkArmSkill, tip_position

__all__ = [
    "ARM_FIGURE_FILES",
    "ArmJointLimitSkill",
    "ArmKeepOutSkill",
    "ArmSettings",
    "DEFAULT_Q_C",
    "ThreeLinkArmSkill",
    "compare_arm",
    "compare_variants",
    "draw_creases_figures",
    "draw_arm_figures",
    "evaluate",
    "generate_demos",
    "learn",
    "tip_position",
]
