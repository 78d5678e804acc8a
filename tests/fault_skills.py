"""A stand-in skill for the fault tests: each solve just sleeps, so that a test can kill
its workers in the middle of a run without paying for Drake programs."""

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
