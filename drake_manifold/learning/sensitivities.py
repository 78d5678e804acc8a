"""The optimiser's sensitivities ``dq*/dx`` at demo poses: what a
:class:`~drake_manifold.learning.chart.SensitivityChart` interpolates beside the poses
(docs/DESIGN.md §13, §14). From the program's own KKT conditions where the skill can give
them (``optimum_sensitivity``: every :class:`~drake_manifold.skills.ik.DrakeIKSkill`), by
central differences of precise solves otherwise."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from drake_manifold.errors import InputError, OptimiserFailure
from drake_manifold.skills.constraints import pose_active_sets
from drake_manifold.skills.demos import DemoSet
from drake_manifold.skills.skill import Skill
from drake_manifold.utils.progress import progress

__all__ = ["demo_sensitivities", "sensitivity_method"]

#: How :func:`demo_sensitivities` differentiates the optimum.
SENSITIVITY_METHODS = ("auto", "kkt", "differences")


def demo_sensitivities(
    skill: Skill,
    demos: DemoSet,
    step: float | Sequence[float] = 1e-4,
    show_progress: bool = False,
    method: str = "auto",
) -> np.ndarray:
    """``dq*/dx`` ``(N, D, d)`` at every demo (radians or metres per task unit).

    ``method``:

    - ``"kkt"``: the skill's ``optimum_sensitivity(x, q)``, the implicit-function derivative
      of its program's KKT conditions with the demo's active set held (no solve; every
      :class:`~drake_manifold.skills.ik.DrakeIKSkill` has it). Raises :class:`InputError`
      for a skill without it or a demo where it gives None (its conditions do not
      determine the derivative).
    - ``"differences"``: central differences of the optimiser, warm-started at the demo
      pose (``step`` in task units: one for every axis, or ``(d,)`` one per axis). Every
      solve is a precise one (``skill.solve(..., precise=True)``), since the difference
      divides the two solves' scatter by ``2 step``. Where the optimiser refuses one side
      (a demo on the region's edge), or, for a skill with ``constraint_margins``, one
      side's optimum has another active set than the demo's (a demo within ``step`` of a
      crease, whose central difference would mix the two faces' slopes), the second-order
      one-sided difference from the other side, ``±(−3 q_i + 4 q(x_i ± h) − q(x_i ± 2h)) /
      2h``; when neither side can give one, the central difference of whatever the two
      sides solved, or with one side solved its own difference (one-sided, first order
      without its far point). Raises :class:`OptimiserFailure` naming the goal when
      neither side can be solved.
    - ``"auto"`` (default): ``"kkt"`` where the skill has it, differences for the demos
      where it gives None and for every demo of a skill without it.

    Both agree to about 1e-8 relative on the arms of the tests, on binding faces too; the
    KKT derivative takes about a fifteenth of the time (docs/DESIGN.md §14)."""
    if method not in SENSITIVITY_METHODS:
        raise InputError(f"method must be one of {SENSITIVITY_METHODS}, got {method!r}")
    steps = np.broadcast_to(np.asarray(step, dtype=float), (demos.task_dim,))
    if not np.all(np.isfinite(steps) & (steps > 0)):
        raise InputError(f"the difference step must be > 0 on every task axis, got {step!r}")
    kkt = method != "differences" and sensitivity_method(skill) == "kkt"
    if method == "kkt" and not kkt:
        raise InputError(f"{skill.name}: method 'kkt' needs a skill with optimum_sensitivity")
    out = np.empty((len(demos), demos.joint_dim, demos.task_dim))
    offsets = np.diag(steps)
    face_of = _face_of(skill)
    for i in progress(range(len(demos)), f"{skill.name} sensitivities", enabled=show_progress):
        derivative = skill.optimum_sensitivity(demos.x[i], demos.q[i]) if kkt else None
        if derivative is not None:
            out[i] = derivative
            continue
        if method == "kkt":
            raise InputError(
                f"{skill.name}: the KKT conditions at demo {i} (goal {demos.x[i].tolist()}) do "
                "not determine its sensitivity; use method 'auto' or 'differences'"
            )
        face = None if face_of is None else face_of(demos.q[i])
        for k in range(demos.task_dim):
            out[i, :, k] = _sensitivity_column(
                skill, demos.x[i], demos.q[i], offsets[k], float(steps[k]), face_of, face
            )
    return out


def sensitivity_method(skill: Skill) -> str:
    """What :func:`demo_sensitivities` uses by default for ``skill``: ``"kkt"`` for a skill
    with ``optimum_sensitivity`` (differences only at a demo it leaves undetermined), else
    ``"differences"``; recorded beside a fitted chart."""
    return "kkt" if callable(getattr(skill, "optimum_sensitivity", None)) else "differences"


def _face_of(skill: Skill):
    """``q -> active set`` of a skill with ``constraint_margins`` (its ``active_tol``), or
    None."""
    if not callable(getattr(skill, "constraint_margins", None)):
        return None
    return lambda q: pose_active_sets(skill, np.asarray(q, dtype=float)[None])[0]


def _sensitivity_column(skill: Skill, x, q, offset, step: float, face_of, face) -> np.ndarray:
    ends = [skill.solve(x + sign * offset, q, precise=True) for sign in (1, -1)]

    def on_face(pose) -> bool:
        return pose.success and (face_of is None or face_of(pose.q) == face)

    kept = [on_face(end) for end in ends]
    if all(kept):
        return (ends[0].q - ends[1].q) / (2 * step)
    fars = {}
    for sign, end, ok in zip((1, -1), ends, kept, strict=True):
        if ok:
            fars[sign] = skill.solve(x + 2 * sign * offset, end.q, precise=True)
            if on_face(fars[sign]):
                return sign * (-3 * q + 4 * end.q - fars[sign].q) / (2 * step)
    if all(end.success for end in ends):
        return (ends[0].q - ends[1].q) / (2 * step)
    # One side solved, off the demo's face or with its far point off it: that side's
    # difference, as the optimiser gives it.
    for sign, end in zip((1, -1), ends, strict=True):
        if end.success:
            if sign not in fars:
                fars[sign] = skill.solve(x + 2 * sign * offset, end.q, precise=True)
            far = fars[sign]
            if far.success:
                return sign * (-3 * q + 4 * end.q - far.q) / (2 * step)
            return sign * (end.q - q) / step
    ends[0].raise_if_failed()
    raise AssertionError("unreachable: a failed end raised")  # pragma: no cover


_ = OptimiserFailure  # raised through OptimalPose.raise_if_failed (documented above)
