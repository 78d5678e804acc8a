"""The paper's §3 experiment on the 3-link arm: demos → graph → model → evaluation.

A thin user of the generic chain (:mod:`drake_manifold.pipeline`,
:func:`drake_manifold.evaluation.protocol.evaluate_manifold`): each stage is a function of the
previous stage's output and an :class:`ArmSettings`, so the CLI, the notebooks and the tests
run the same code; the paper's figures (:data:`PAPER_ARM`) go into this report only.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from functools import partial

import numpy as np

from drake_manifold.arm.skill import (
    DEFAULT_EXTRAPOLATION_MARGIN,
    DEFAULT_Q_C,
    DEFAULT_REGION,
    ThreeLinkArmSkill,
)
from drake_manifold.errors import InputError
from drake_manifold.evaluation.bars import PAPER_ARM
from drake_manifold.evaluation.protocol import evaluate_manifold
from drake_manifold.evaluation.queries import EvaluationSettings
from drake_manifold.pipeline import LearnSettings, grid_goal_paths, learn_manifold, make_demos
from drake_manifold.planning.manifold import SkillManifold
from drake_manifold.skills.demos import DemoSet
from drake_manifold.skills.skill import TaskRegion
from drake_manifold.utils.validation import check_result_size, check_seed

#: RK4 substeps of the task-goal reach (its step control refines where needed).
REACH_SUBSTEPS = 5


@dataclass
class ArmSettings:
    """Every setting of the arm experiment (recorded in reports)."""

    q_c: list[float] = field(default_factory=lambda: DEFAULT_Q_C.tolist())
    region_lower: list[float] = field(default_factory=lambda: DEFAULT_REGION.lower.tolist())
    region_upper: list[float] = field(default_factory=lambda: DEFAULT_REGION.upper.tolist())
    grid_points: int = 30
    n_train: int = 100
    seed: int = 0
    k_neighbours: int = 6
    n_rbf_grid: tuple[int, ...] = (10, 20, 30)
    reg_grid: tuple[float, ...] = (1e-4, 1e-3)
    rbf_scale_grid: tuple[float, ...] = (2.0, 4.0, 8.0)
    n_restarts: int = 25
    n_iter: int = 50
    n_via: int = 30
    trials: int = 10
    trajectories: int = 50
    extrapolation_margin: float = DEFAULT_EXTRAPOLATION_MARGIN
    solver: str = "snopt"

    @property
    def region(self) -> TaskRegion:
        return TaskRegion(np.array(self.region_lower), np.array(self.region_upper))

    def skill(self) -> ThreeLinkArmSkill:
        return ThreeLinkArmSkill(np.array(self.q_c), self.region, self.solver)

    def to_dict(self) -> dict:
        return asdict(self)

    def check(self, learning: bool = True) -> ArmSettings:
        """Raise :class:`InputError` for settings no experiment can run with (``learning``
        False: only what making the demos needs; ``n_train`` is checked against the demos
        when learning)."""
        check_seed(self.seed)
        minimum = {"grid_points": 2, "n_train": 2, "trials": 1, "trajectories": 1, "n_via": 3}
        for name, low in minimum.items():
            value = getattr(self, name)
            if not isinstance(value, int) or value < low:
                raise InputError(f"{name} must be an integer >= {low}, got {value!r}")
        check_result_size(
            (4, self.trials, self.trajectories, self.n_via, 3), "the evaluation's planned paths"
        )
        if learning and self.n_train > self.grid_points**2:
            raise InputError(
                f"n_train ({self.n_train}) exceeds the {self.grid_points**2} demo poses of a "
                f"{self.grid_points} x {self.grid_points} grid"
            )
        return self


def evaluation_settings(settings: ArmSettings) -> EvaluationSettings:
    """The generic protocol's settings of this arm experiment."""
    return EvaluationSettings(
        trials=settings.trials,
        trajectories=settings.trajectories,
        n_via=settings.n_via,
        seed=settings.seed,
        extrapolation_margin=settings.extrapolation_margin,
        reach_substeps=REACH_SUBSTEPS,
    )


def learn_settings(settings: ArmSettings) -> LearnSettings:
    """The generic chain's learning settings of this arm experiment (every goal outside the
    region warns). No chart: this is the paper's experiment, whose manifold plans with the
    LSML geodesic; the arm's comparison (``arm bench --baselines``) fits the chart geodesic
    and makes it the default there (docs/DESIGN.md §13.1)."""
    return LearnSettings.from_settings(settings, warn_distance=0.0, chart=False)


def generate_demos(settings: ArmSettings, workers: int = 1, show_progress: bool = True) -> DemoSet:
    """Optimal poses on the task-space grid, each grid row solved warm-started along it
    from ``q_c``."""
    skill = settings.check(learning=False).skill()
    factory = partial(ThreeLinkArmSkill, np.array(settings.q_c), settings.region, settings.solver)
    return make_demos(
        factory if workers > 1 else skill,
        grid_goal_paths(settings.region, settings.grid_points),
        workers=workers,
        show_progress=show_progress,
        metadata={"seed": settings.seed, "grid_points": settings.grid_points},
    )


def learn(
    demos: DemoSet, settings: ArmSettings, verbose: bool = False
) -> tuple[SkillManifold, list[dict]]:
    """Subsample ``n_train`` poses, build the graph, select and fit the tangent model
    (:func:`~drake_manifold.pipeline.learn_manifold`); returns the bound manifold and the
    selection table."""
    settings.check(learning=False)
    manifold = learn_manifold(
        demos, settings.skill(), learn_settings(settings), metadata={"settings": settings.to_dict()}
    )
    return manifold, manifold.metadata["selection"]


def evaluate(
    manifold: SkillManifold, settings: ArmSettings, show_progress: bool = True
) -> tuple[dict, dict[str, np.ndarray]]:
    """The §3.1 protocol (:func:`~drake_manifold.evaluation.protocol.evaluate_manifold`) on the arm,
    with the paper's figures beside it. Returns (report, path arrays of shape
    ``(trials, trajectories, n_via, 3)``, radians)."""
    settings.check()
    report, paths = evaluate_manifold(
        manifold, evaluation_settings(settings), settings.skill(), show_progress=show_progress
    )
    report["seeds"].update(
        training_subsample=f"default_rng({settings.seed})",
        model_restarts=f"random_state={settings.seed}",
    )
    report.update(q_c=list(settings.q_c), settings=settings.to_dict(), paper=PAPER_ARM)
    return report, paths
