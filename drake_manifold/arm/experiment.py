"""The paper's §3 experiment on the 3-link arm: demos → graph → model → evaluation.

Each stage is a function of the previous stage's output and an :class:`ArmSettings`, so
the CLI, the notebooks and the tests run the same code.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from functools import partial

import numpy as np

from drake_manifold.arm.skill import (
    DEFAULT_EXTRAPOLATION_MARGIN,
    DEFAULT_Q_C,
    DEFAULT_REGION,
    ThreeLinkArmSkill,
)
from drake_manifold.creases import diagnose_creases, warn_if_creased
from drake_manifold.demos import DemoSet, collect_demo_set, solve_goal_paths
from drake_manifold.errors import InputError
from drake_manifold.evaluation import mean_std, path_optimality
from drake_manifold.geodesic import GeodesicPlanner
from drake_manifold.graph import build_neighbourhood_graph
from drake_manifold.lsml import TangentSpaceModel, select_model
from drake_manifold.manifold import SkillManifold
from drake_manifold.progress import progress
from drake_manifold.skill import TaskRegion

#: RK4 substeps of the task-goal reach (its step control refines where needed).
REACH_SUBSTEPS = 5

#: The paper's §3.1 figures (mean ± std of the optimality RMSE, radians).
PAPER_ARM = {
    "interp_rmse_mean": 1.8935e-4,
    "interp_rmse_std": 3.6013e-5,
    "extrap_rmse_mean": 6.84e-2,
    "extrap_rmse_std": 2.19e-2,
}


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

    def check(self) -> ArmSettings:
        """Raise :class:`InputError` for settings no experiment can run with."""
        minimum = {"grid_points": 2, "n_train": 2, "trials": 1, "trajectories": 1, "n_via": 3}
        for name, low in minimum.items():
            value = getattr(self, name)
            if not isinstance(value, int) or value < low:
                raise InputError(f"{name} must be an integer >= {low}, got {value!r}")
        if self.n_train > self.grid_points**2:
            raise InputError(
                f"n_train ({self.n_train}) exceeds the {self.grid_points**2} demo poses of a "
                f"{self.grid_points} x {self.grid_points} grid"
            )
        return self


def demo_goal_paths(settings: ArmSettings) -> list[np.ndarray]:
    """Rows of the task-space grid, each a goal path ``(grid_points, 2)`` in metres."""
    grid = settings.region.grid(settings.grid_points)
    return list(grid.reshape(settings.grid_points, settings.grid_points, 2))


def generate_demos(settings: ArmSettings, workers: int = 1, show_progress: bool = True) -> DemoSet:
    """Optimal poses on the task-space grid, each grid row solved warm-started along it."""
    skill = settings.check().skill()
    paths = demo_goal_paths(settings)
    factory = partial(ThreeLinkArmSkill, np.array(settings.q_c), settings.region, settings.solver)
    results = solve_goal_paths(
        factory,
        paths,
        [skill.q_c] * len(paths),
        workers=workers,
        desc="arm demos",
        show_progress=show_progress,
    )
    return collect_demo_set(
        results, skill, {"seed": settings.seed, "grid_points": settings.grid_points}
    )


def fit_tangent_model(
    q: np.ndarray, edges: np.ndarray, settings: ArmSettings
) -> tuple[TangentSpaceModel, list[dict]]:
    """Select and fit the arm's tangent model (``d = 2``) on poses ``q`` and graph ``edges``
    with the settings' grid, seed, restarts and iterations."""
    return select_model(
        q,
        edges,
        n_components=2,
        n_rbf_grid=settings.n_rbf_grid,
        reg_grid=settings.reg_grid,
        rbf_scale_grid=settings.rbf_scale_grid,
        random_state=settings.seed,
        n_restarts=settings.n_restarts,
        n_iter=settings.n_iter,
    )


def learn(
    demos: DemoSet, settings: ArmSettings, verbose: bool = False
) -> tuple[SkillManifold, list[dict]]:
    """Subsample ``n_train`` poses, build the graph, select and fit the tangent model."""
    settings.check()
    if (
        demos.joint_dim != 3
        or demos.task_dim != 2
        or demos.metadata.get("skill") != "three_link_arm"
    ):
        raise InputError(
            f"these demos are of skill {demos.metadata.get('skill')!r} ({demos.joint_dim} joints, "
            f"{demos.task_dim}-D task), not of the 3-link arm"
        )
    train = demos.subsample(settings.n_train, settings.seed)
    graph = build_neighbourhood_graph(train.x, train.trajectory, k=settings.k_neighbours)
    # One smooth model assumes one active set: say so plainly when the demos have more.
    creases = diagnose_creases(settings.skill(), train.q, train.x, graph.edges)
    warn_if_creased(creases, "the arm's one smooth tangent model")
    model, table = fit_tangent_model(train.q, graph.edges, settings)
    manifold = SkillManifold(
        model,
        train.q,
        train.x,
        settings.region,
        "three_link_arm",
        n_via=settings.n_via,
        warn_distance=0.0,
        metadata={
            "graph": {**graph.describe(), "edges": graph.edges.tolist()},
            "selection": table,
            "settings": settings.to_dict(),
            "active_sets": {k: v for k, v in creases.describe().items() if k != "labels"},
        },
    )
    return manifold, table


def _reachable_band_goals(
    skill: ThreeLinkArmSkill, rng: np.random.Generator, n: int, margin: float
) -> np.ndarray:
    out = np.empty((0, 2))
    while len(out) < n:
        band = skill.region.sample_band(rng, 4 * n, margin)
        # Keep clear of full stretch, where the optimal pose is singular.
        out = np.vstack([out, band[np.linalg.norm(band, axis=1) < 2.9]])
    return out[:n]


def query_goals(
    skill: ThreeLinkArmSkill, settings: ArmSettings, trial: int, kind: str
) -> np.ndarray:
    """``(trajectories, 2, 2)`` start/end goals of one trial (seeded by ``seed + trial``)."""
    rng = np.random.default_rng([settings.seed, trial, 0 if kind == "interp" else 1])
    n = 2 * settings.trajectories
    if kind == "interp":
        goals = skill.region.sample(rng, n)
    elif kind == "extrap":
        goals = _reachable_band_goals(skill, rng, n, settings.extrapolation_margin)
    else:
        raise InputError(f"query kind must be 'interp' or 'extrap', got {kind!r}")
    return goals.reshape(settings.trajectories, 2, 2)


@dataclass
class QueryResult:
    """One query planned both ways and compared with the optimiser.

    ``pose_path``: geodesic between the optimal start and end poses (the paper's protocol).
    ``goal_path``: from the optimal start pose to the task goal, the end pose found on the
    manifold without the optimiser, then the geodesic to it.
    """

    pose_path: np.ndarray
    goal_path: np.ndarray
    row: dict


def plan_query(
    skill: ThreeLinkArmSkill, planner: GeodesicPlanner, x_start: np.ndarray, x_end: np.ndarray
) -> QueryResult:
    """Plan one start/end query and time the planner and the optimiser on the same paths."""
    q_start = skill.solve(x_start).raise_if_failed().q
    q_end = skill.solve(x_end).raise_if_failed().q

    start = time.perf_counter()
    geodesic = planner.plan(q_start, q_end)
    pose_time = time.perf_counter() - start

    start = time.perf_counter()
    goal = planner.reach_task_goal(
        q_start, x_end, skill.task_map, skill.task_jacobian, n_substeps=REACH_SUBSTEPS
    )
    to_goal = planner.plan(q_start, goal.pose)
    goal_time = time.perf_counter() - start

    pose_opt = path_optimality(skill, geodesic.path, q_init=q_start)
    goal_opt = path_optimality(skill, to_goal.path, q_init=q_start, cold=False)
    row = {
        "rmse": pose_opt.rmse,
        "planner_time_s": pose_time,
        "optimiser_time_s": pose_opt.optimiser_time_s,
        "optimiser_cold_time_s": pose_opt.optimiser_cold_time_s,
        "optimiser_call_time_s": pose_opt.optimiser_call_time_s,
        "cold_mismatch": pose_opt.cold_mismatch,
        "converged": bool(geodesic.converged),
        "manifold_residual": geodesic.manifold_residual,
        "length": geodesic.length,
        "goal_rmse": goal_opt.rmse,
        "goal_planner_time_s": goal_time,
        "goal_optimiser_time_s": goal_opt.optimiser_time_s,
        "goal_converged": bool(goal.converged and to_goal.converged),
        "goal_task_error": goal.task_error,
        "goal_pose_error": float(np.linalg.norm(goal.pose - q_end)),
    }
    return QueryResult(geodesic.path, to_goal.path, row)


def evaluate(
    manifold: SkillManifold, settings: ArmSettings, show_progress: bool = True
) -> tuple[dict, dict[str, np.ndarray]]:
    """The §3.1 protocol: ``trials`` × ``trajectories`` interpolation and extrapolation
    queries; optimality RMSE and planner/optimiser time. Returns (report, path arrays):
    ``{interp,extrap}_paths`` and ``{interp,extrap}_goal_paths``, each of shape
    ``(trials, trajectories, n_via, 3)`` in radians."""
    settings.check()
    skill = settings.skill()
    planner = GeodesicPlanner(manifold.model, n_via=settings.n_via)
    kinds = ("interp", "extrap")
    rows: dict[str, list[dict]] = {kind: [] for kind in kinds}
    shape = (settings.trials, settings.trajectories, settings.n_via, 3)
    paths = {f"{kind}{tag}_paths": np.zeros(shape) for kind in kinds for tag in ("", "_goal")}
    goals = {
        (t, k): query_goals(skill, settings, t, k) for t in range(settings.trials) for k in kinds
    }
    jobs = [
        (t, kind, j)
        for t in range(settings.trials)
        for kind in kinds
        for j in range(settings.trajectories)
    ]
    for trial, kind, j in progress(jobs, "arm evaluate", enabled=show_progress):
        x_start, x_end = goals[trial, kind][j]
        result = plan_query(skill, planner, x_start, x_end)
        paths[f"{kind}_paths"][trial, j] = result.pose_path
        paths[f"{kind}_goal_paths"][trial, j] = result.goal_path
        rows[kind].append({"trial": trial, **result.row})
    return summarise(rows, settings, manifold), paths


def summarise(rows: dict[str, list[dict]], settings: ArmSettings, manifold: SkillManifold) -> dict:
    """Per-trial mean RMSE → mean ± std over trials (as the paper reports); time medians."""
    report: dict = {}
    for kind, entries in rows.items():
        for tag, key in (("", "rmse"), ("task_goal_", "goal_rmse")):
            per_trial = [
                np.mean([e[key] for e in entries if e["trial"] == t])
                for t in range(settings.trials)
            ]
            report[f"{tag}{kind}_rmse_mean"], report[f"{tag}{kind}_rmse_std"] = mean_std(per_trial)
            report[f"{tag}{kind}_rmse_max"] = float(max(e[key] for e in entries))
        report[f"{kind}_not_converged"] = int(sum(not e["converged"] for e in entries))
        report[f"task_goal_{kind}_not_converged"] = int(
            sum(not e["goal_converged"] for e in entries)
        )
    every = rows["interp"] + rows["extrap"]

    def column(key: str) -> np.ndarray:
        return np.array([e[key] for e in every])

    planner, warm = column("planner_time_s"), column("optimiser_time_s")
    goal_planner = column("goal_planner_time_s")
    report.update(
        planner_time_median_s=float(np.median(planner)),
        optimiser_time_median_s=float(np.median(warm)),
        optimiser_cold_time_median_s=float(np.median(column("optimiser_cold_time_s"))),
        speedup_median=float(np.median(warm / planner)),
        speedup_cold_median=float(np.median(column("optimiser_cold_time_s") / planner)),
        optimiser_call_time_median_s=float(np.median(column("optimiser_call_time_s"))),
        speedup_call_median=float(np.median(column("optimiser_call_time_s") / planner)),
        task_goal_planner_time_median_s=float(np.median(goal_planner)),
        task_goal_speedup_median=float(np.median(column("goal_optimiser_time_s") / goal_planner)),
        task_goal_error_max=float(column("goal_task_error").max()),
        task_goal_pose_error_max_rad=float(column("goal_pose_error").max()),
        manifold_residual_max=float(column("manifold_residual").max()),
        optimiser_cold_vs_warm_max_rad=float(column("cold_mismatch").max()),
        n_via_points=settings.n_via,
        q_c=list(settings.q_c),
        seeds={
            "seed": settings.seed,
            "training_subsample": f"default_rng({settings.seed})",
            "queries": "default_rng([seed, trial, 0 for interp / 1 for extrap])",
            "model_restarts": f"random_state={settings.seed}",
        },
        settings=settings.to_dict(),
        model_settings=manifold.metadata.get("settings"),
        model={
            "n_rbf": manifold.model.n_rbf,
            "reg": manifold.model.reg,
            "rbf_scale": manifold.model.rbf_scale,
            "train_error": manifold.model.train_error_,
            "held_out_error": manifold.model.test_error_,
            "selection": manifold.metadata.get("selection"),
        },
        protocol=(
            "Each query: start and end goals drawn in the region (interp) or in the band "
            "around it (extrap); start and end poses from the optimiser; the geodesic between "
            "them (the paper's protocol, *_rmse_*, planner_time); and, from the start pose to "
            "the end *task goal* found on the manifold without the optimiser (task_goal_*). "
            "RMSE: for every via point q_i, q*_i = optimiser(f(q_i)) warm-started along the "
            "path; sqrt(mean_i ||q_i - q*_i||^2) in radians; mean over each trial's queries, "
            "then mean and std over trials. Optimiser time: the time inside SNOPT/IPOPT's "
            "Solve calls over all via points of the path, warm (cold: each from q_c); "
            "optimiser_call_time also counts the library's checks around them."
        ),
        paper=PAPER_ARM,
    )
    return report
