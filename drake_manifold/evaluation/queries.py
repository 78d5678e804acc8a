"""The evaluation protocol's queries (docs/DESIGN.md §3.4): its settings, the start and end
goals of each trial (inside the region or in the band around it, seeded) and the optimal
poses of a query's two ends."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from drake_manifold.errors import InputError
from drake_manifold.skills.skill import Skill
from drake_manifold.utils.validation import check_result_size

__all__ = [
    "END_POSE_COST_RTOL",
    "QUERY_KINDS",
    "EvaluationSettings",
    "query_end_poses",
    "query_goals",
]


#: The kinds of query: start and end goals inside the region, or in the band around it.
QUERY_KINDS = ("interp", "extrap")


@dataclass
class EvaluationSettings:
    """The evaluation protocol's settings (recorded in reports).

    ``trials`` × ``trajectories`` queries of each kind, ``n_via`` via points per path, seed
    ``seed`` (queries of trial ``t``: ``default_rng([seed, t, 0 interp / 1 extrap])``).
    Extrapolation goals lie outside the region but within ``extrapolation_margin`` of it
    (task units, per axis; None: a third of the region's extent), among the skill's
    :meth:`~drake_manifold.skills.skill.Skill.is_regular_goal` goals. ``reach_substeps``: RK4
    substeps of the task-goal reach. ``cold_starts``: also time the optimiser cold.
    """

    trials: int = 10
    trajectories: int = 50
    n_via: int = 30
    seed: int = 0
    extrapolation_margin: float | list[float] | None = None
    reach_substeps: int = 5
    cold_starts: bool = True

    def to_dict(self) -> dict:
        return asdict(self)

    def check(self) -> EvaluationSettings:
        minimum = {"trials": 1, "trajectories": 1, "n_via": 3, "reach_substeps": 1}
        for name, low in minimum.items():
            value = getattr(self, name)
            if not isinstance(value, int) or value < low:
                raise InputError(f"{name} must be an integer >= {low}, got {value!r}")
        # The four path arrays of (trials, trajectories, n_via, D), checked at D = 1 here
        # (no skill yet) and at the skill's D by evaluate_manifold.
        self.check_size(1)
        return self

    def check_size(self, joint_dim: int) -> None:
        """:class:`InputError` when the evaluation's planned paths (four float64 arrays of
        ``(trials, trajectories, n_via, joint_dim)``) would exceed the result-size limit."""
        check_result_size(
            (4, self.trials, self.trajectories, self.n_via, joint_dim),
            "the evaluation's planned paths",
        )

    def margin(self, skill: Skill) -> np.ndarray:
        """The extrapolation band's width per task axis."""
        if self.extrapolation_margin is None:
            return (skill.region.upper - skill.region.lower) / 3.0
        margin = np.broadcast_to(np.asarray(self.extrapolation_margin, float), (skill.task_dim,))
        if np.any(margin <= 0):
            raise InputError(f"extrapolation_margin must be positive, got {margin}")
        return margin


def query_goals(skill: Skill, settings: EvaluationSettings, trial: int, kind: str) -> np.ndarray:
    """``(trajectories, 2, d)`` start/end goals of one trial and kind (seeded, see
    :class:`EvaluationSettings`)."""
    if kind not in QUERY_KINDS:
        raise InputError(f"query kind must be one of {QUERY_KINDS}, got {kind!r}")
    rng = np.random.default_rng([settings.seed, trial, QUERY_KINDS.index(kind)])
    n = 2 * settings.trajectories
    if kind == "interp":
        goals = skill.region.sample(rng, n)
    else:
        goals = _regular_band_goals(skill, rng, n, settings.margin(skill))
    return goals.reshape(settings.trajectories, 2, skill.task_dim)


def _regular_band_goals(
    skill: Skill, rng: np.random.Generator, n: int, margin: np.ndarray, max_rounds: int = 100
) -> np.ndarray:
    out = np.empty((0, skill.task_dim))
    for _ in range(max_rounds):
        band = skill.region.sample_band(rng, 4 * n, margin)
        keep = np.array([skill.is_regular_goal(x) for x in band], dtype=bool)
        out = np.vstack([out, band[keep]])
        if len(out) >= n:
            return out[:n]
    raise InputError(
        f"{skill.name}: too few regular goals (is_regular_goal) in the extrapolation band of "
        f"width {margin}; narrow it"
    )


#: Relative cost gain at which a query end's warm solve replaces its cold one (another optimum).
END_POSE_COST_RTOL = 1e-6


def query_end_poses(
    skill: Skill, x_start: np.ndarray, x_end: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The optimal poses ``(D,)`` of a query's ends ``x_start`` and ``x_end`` (``(d,)``):
    at each end the optimiser's cold solve, or its solve warm-started at the other end's
    cold pose when that one costs less (by more than :data:`END_POSE_COST_RTOL`).

    A cold solve can stop in a worse local optimum than the branch the other end lies
    on; the query's ground truth, the optimiser continued from the start along the path
    (:func:`path_optimality`), then ends on another pose than the one the planner was
    given, and no continuous path of optima joins the two. Raises
    :class:`~drake_manifold.errors.OptimiserFailure` when a cold solve fails."""
    goals = (x_start, x_end)
    cold = [skill.solve(x).raise_if_failed() for x in goals]
    ends = []
    for x, own, other in zip(goals, cold, cold[::-1]):
        warm = skill.solve(x, other.q)
        better = own.cost - END_POSE_COST_RTOL * max(1.0, abs(own.cost))
        ends.append(warm.q if warm.success and warm.cost < better else own.q)
    return ends[0], ends[1]
