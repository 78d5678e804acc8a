"""The optimiser's sensitivities ``dq*/dx`` at demo poses, by central differences of
precise solves: what a :class:`~drake_manifold.learning.chart.SensitivityChart` interpolates
beside the poses (docs/DESIGN.md §13, §14)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from drake_manifold.errors import InputError, OptimiserFailure
from drake_manifold.skills.demos import DemoSet
from drake_manifold.skills.skill import Skill
from drake_manifold.utils.progress import progress

__all__ = ["demo_sensitivities"]


def demo_sensitivities(
    skill: Skill,
    demos: DemoSet,
    step: float | Sequence[float] = 1e-4,
    show_progress: bool = False,
) -> np.ndarray:
    """``dq*/dx`` ``(N, D, d)`` at every demo by central differences of the optimiser,
    warm-started at the demo pose (``step`` in task units: one for every axis, or ``(d,)``
    one per axis). Every solve is a precise one (``skill.solve(..., precise=True)``), since
    the difference divides the two solves' scatter by ``2 step``. Where the optimiser
    refuses one side (a demo on the region's edge, or where an inequality starts to bind),
    the second-order one-sided difference from the other side,
    ``±(−3 q_i + 4 q(x_i ± h) − q(x_i ± 2h)) / 2h``. Raises
    :class:`OptimiserFailure` naming the goal when neither side can be solved."""
    steps = np.broadcast_to(np.asarray(step, dtype=float), (demos.task_dim,))
    if not np.all(np.isfinite(steps) & (steps > 0)):
        raise InputError(f"the difference step must be > 0 on every task axis, got {step!r}")
    out = np.empty((len(demos), demos.joint_dim, demos.task_dim))
    offsets = np.diag(steps)
    for i in progress(range(len(demos)), f"{skill.name} sensitivities", enabled=show_progress):
        for k in range(demos.task_dim):
            out[i, :, k] = _sensitivity_column(
                skill, demos.x[i], demos.q[i], offsets[k], float(steps[k])
            )
    return out


def _sensitivity_column(skill: Skill, x, q, offset: np.ndarray, step: float) -> np.ndarray:
    ends = [skill.solve(x + sign * offset, q, precise=True) for sign in (1, -1)]
    if all(end.success for end in ends):
        return (ends[0].q - ends[1].q) / (2 * step)
    for sign, end in zip((1, -1), ends, strict=True):
        if end.success:
            far = skill.solve(x + 2 * sign * offset, end.q, precise=True)
            if far.success:
                return sign * (-3 * q + 4 * end.q - far.q) / (2 * step)
    ends[0 if not ends[0].success else 1].raise_if_failed()
    raise AssertionError("unreachable: a failed end raised")  # pragma: no cover


_ = OptimiserFailure  # raised through OptimalPose.raise_if_failed (documented above)
