"""Stand-in skills for the fault tests, without Drake programs: one whose solves just sleep,
so that a test can kill its workers in the middle of a run, and the source of a tiny exact
skill for a test to write to a file (:func:`tiny_skill_source`)."""

import os
import time
from pathlib import Path

import numpy as np

from drake_manifold.skills.skill import OptimalPose


class SleepySkill:
    """``solve_path`` returns the goals themselves as poses, ``delay`` seconds per goal."""

    def __init__(self, delay: float = 0.2):
        self.delay = delay

    def solve_path(self, goals, q_init=None, warm_start=True):
        mark = os.environ.get("FAULT_MARK_DIR")
        if mark:  # tells a test which processes are solving
            Path(mark, str(os.getpid())).touch()
        out = []
        for goal in np.asarray(goals, dtype=float):
            time.sleep(self.delay)
            out.append(
                OptimalPose(
                    goal=goal,
                    q=goal.copy(),
                    success=True,
                    solver="sleep",
                    status="ok",
                    cost=0.0,
                    solve_time_s=self.delay,
                    constraint_violation=0.0,
                )
            )
        return out


def tiny_skill_source(third_joint: str, extra: str = "") -> str:
    """The source of ``Tiny``, a skill without Drake (so that workers start fast and a CLI
    chain runs in seconds), for a test to write to a file: D = 3, d = 2, q*(x) = (x0, x1,
    ``third_joint``), a Python expression in ``x``; ``extra``: more source after the class
    (subclasses with faults)."""
    return f"""
import numpy as np
from drake_manifold import OptimalPose, Skill, TaskRegion


class Tiny(Skill):
    name = "tiny"
    joint_names = ("a", "b", "c")
    task_names = ("x0", "x1")
    joint_lower = np.full(3, -2.0)
    joint_upper = np.full(3, 2.0)
    region = TaskRegion(np.zeros(2), np.ones(2))

    def task_map(self, q):
        return np.asarray(q, dtype=float)[..., :2]

    def task_jacobian(self, q):
        return np.eye(2, 3)

    def _solve(self, x, q_init):
        q = np.array([x[0], x[1], {third_joint}])
        return OptimalPose(x, q, True, "exact", "ok", 0.0, 0.0, 0.0, solver_time_s=0.0)
{extra}"""
