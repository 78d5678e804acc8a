"""What a creased plan checks of the poses and goals it is given, and why a reach stopped
(docs/DESIGN.md §10.6): an end pose that breaks one of the skill's inequalities is refused
(no path of optima starts there); an end pose far from every demo and a task goal beyond
the learnt region warn, as a smooth manifold's do."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial import cKDTree

from drake_manifold.errors import InputError
from drake_manifold.planning._path_ops import check_int, check_positive
from drake_manifold.planning._support_warnings import (
    FAR_FROM_DEMOS,
    warn_beyond_region,
    warn_far_from_demos,
)
from drake_manifold.skills.constraints import ActiveSet, active_set, margin_batch

__all__ = [
    "END_VIOLATION_TOL",
    "EndChecks",
    "checked_reach_options",
    "reach_failure_reason",
]

#: Largest violation (margin units) of an inequality at a path's end pose: beyond it the pose
#: is not one of the skill's optima (the optimiser keeps them to about 1e-9).
END_VIOLATION_TOL = 1e-6


class EndChecks:
    """The checks of a creased manifold's query ends, over its demo poses ``support_q``
    ``(N, D)`` (their joint-space tree and median spacing, built once)."""

    def __init__(self, manifold, support_q: np.ndarray):
        self.manifold = manifold
        self._tree = cKDTree(support_q)
        self.spacing = (
            float(np.median(self._tree.query(support_q, k=2)[0][:, 1]))
            if len(support_q) > 1
            else 0.0
        )

    def charts(self, Q: np.ndarray, labels: Sequence[str]) -> list[ActiveSet]:
        """The active sets of the end poses ``Q`` ``(N, D)`` (``labels``: their argument
        names), from one margins call; :class:`InputError` naming the pose and inequality
        when one is violated by more than :data:`END_VIOLATION_TOL`, and an
        :class:`~drake_manifold.errors.OutsideSupportWarning` for a pose farther than
        :data:`FAR_FROM_DEMOS` spacings from every demo."""
        manifold = self.manifold
        names = manifold.inequality_names
        rows = margin_batch(manifold.skill, Q, names)
        for label, row in zip(labels, rows):
            worst = int(np.argmin(row))
            if row[worst] < -END_VIOLATION_TOL:
                raise InputError(
                    f"{manifold.skill_name}: {label} violates {names[worst]!r} by "
                    f"{-row[worst]:.3g}: a path on the manifold starts and ends at poses that "
                    "keep the skill's inequalities, such as the optimiser's (skill.solve)"
                )
        for label, distance in zip(labels, self._tree.query(Q)[0]):
            if self.spacing > 0.0 and distance > FAR_FROM_DEMOS * self.spacing:
                warn_far_from_demos(manifold.skill_name, label, distance, self.spacing)
        return [active_set(dict(zip(names, row)), manifold.active_tol) for row in rows.tolist()]

    def goal(self, x: np.ndarray) -> None:
        """An :class:`~drake_manifold.errors.OutsideSupportWarning` when task goal ``x``
        ``(d,)`` lies beyond the skill's region (more than rounding): the reach extrapolates."""
        region = self.manifold.region
        distance = float(region.distance(x))
        if distance > 1e-9 * max(1.0, float(np.max(region.upper - region.lower))):
            warn_beyond_region(self.manifold.skill_name, x, distance, region)


def checked_reach_options(options: dict) -> dict:
    """The keyword arguments of a creased reach (those of
    :meth:`~drake_manifold.planning.geodesic.GeodesicPlanner.reach_task_goal`: ``n_substeps``
    >= 1, ``tol`` > 0, ``max_iter`` >= 0), checked whichever chart the goal lies in;
    :class:`InputError` for another name or a bad value."""
    unknown = sorted(set(options) - {"n_substeps", "tol", "max_iter"})
    if unknown:
        raise InputError(
            f"unknown reach option(s) {unknown}; the options are n_substeps, tol and max_iter"
        )
    checks = {
        "n_substeps": lambda v: check_int(v, "n_substeps", minimum=1),
        "tol": lambda v: check_positive(v, "tol"),
        "max_iter": lambda v: check_int(v, "max_iter", minimum=0),
    }
    return {name: checks[name](value) for name, value in options.items()}


def reach_failure_reason(manifold, goal, chart: ActiveSet, x_goal: np.ndarray) -> str:
    """Why a reach in one chart stopped short: singular J·H, or a goal outside the region."""
    skill = manifold.skill
    region = getattr(skill, "region", None)
    distance = 0.0 if region is None else float(region.distance(x_goal))
    if distance > 0.0:
        where = f"goal lies {distance:.3g} outside the region of support"
    else:
        where = "goal lies inside the region of support"
    H = manifold.chart_field(chart).tangent_basis(goal.pose[None])[0]
    sv = np.linalg.svd(np.asarray(skill.task_jacobian(goal.pose)) @ H, compute_uv=False)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
    kind = "singular J·H" if cond > 1e6 else f"J·H condition number {cond:.3g}"
    return (
        f"reach stopped {goal.task_error:.3g} from the goal in chart {list(chart)}: {kind}; {where}"
    )
