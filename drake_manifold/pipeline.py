"""The generic chain, for any skill, D and d: demos → graph → model selection → manifold.

- :func:`grid_goal_paths` / :func:`make_demos`: optimal demos along goal paths (each
  warm-started along itself), by default the rows of a task-space grid over the region;
- :func:`learn_manifold`: subsample, neighbourhood graph, model selection (or a refit with
  given hyper-parameters), fit, and the sensitivity chart of the training poses
  (:func:`fit_manifold_chart`, the default planner's); returns a
  :class:`~drake_manifold.planning.manifold.SkillManifold` bound to its skill.

The evaluation protocol on a learnt manifold is ``drake_manifold.evaluate_manifold``; the
figures are in :mod:`drake_manifold.visualization.figures`. The arm and humanoid experiments
are thin users of this chain.
"""

from __future__ import annotations

import time
import warnings
import weakref
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from functools import partial
from pathlib import Path

import numpy as np

from drake_manifold.baselines.skill import one_active_set
from drake_manifold.errors import DataFileError, DrakeManifoldError, InputError, OptimiserFailure
from drake_manifold.io.files import load_npz
from drake_manifold.learning.chart import SensitivityChart
from drake_manifold.learning.graph import NeighbourhoodGraph, build_neighbourhood_graph
from drake_manifold.learning.lsml import TangentSpaceModel
from drake_manifold.learning.selection import select_model
from drake_manifold.learning.sensitivities import demo_sensitivities, sensitivity_method
from drake_manifold.planning.creases.face_charts import face_planner_checks
from drake_manifold.planning.creases.learn import learn_creased_manifold
from drake_manifold.planning.creases.manifold import (
    CREASED_KIND,
    CREASED_VERSION,
    CreasedManifold,
)
from drake_manifold.planning.manifold import SkillManifold
from drake_manifold.skills.constraints import (
    ACTIVE_TOLERANCE,
    CreaseDiagnosis,
    diagnose_creases,
    warn_if_creased,
)
from drake_manifold.skills.demos import DemoSet, collect_demo_set, solve_goal_path, solve_goal_paths
from drake_manifold.skills.skill import Skill, TaskRegion, check_skill_outputs, grid_counts
from drake_manifold.utils.progress import progress
from drake_manifold.utils.validation import check_result_size


# --- demos ----------------------------------------------------------------------------------
def grid_goal_paths(region: TaskRegion, points_per_axis: int | tuple[int, ...]) -> list[np.ndarray]:
    """The rows of a regular task-space grid over ``region``: goal paths along the last task
    axis, each ``(points_per_axis[-1], d)`` (task units)."""
    counts = grid_counts(points_per_axis, region.dim)
    grid = region.grid(counts)
    return list(grid.reshape(-1, counts[-1], region.dim))


def make_demos(
    skill: Skill | Callable[[], Skill],
    goal_paths: Sequence[np.ndarray] | None = None,
    grid: int | tuple[int, ...] = 10,
    initial_guesses: Sequence[np.ndarray | None] | None = None,
    workers: int = 1,
    show_progress: bool = True,
    metadata: dict | None = None,
) -> DemoSet:
    """Optimal demos of ``skill`` along ``goal_paths`` (default: :func:`grid_goal_paths`
    of its region with ``grid`` points per axis), each path warm-started along itself from
    ``initial_guesses`` (default: the skill's cold start). Failed solves are recorded in
    the demo set's ``failures``.

    ``skill``: a skill (solved in this process) or, for ``workers > 1``, a picklable factory
    (the class, or a ``functools.partial``), since Drake programs do not pickle. A skill
    built by :func:`load_skill` may be given with ``workers > 1`` too: each worker loads it
    again from its spec (a ``path/file.py:Class`` spec by its absolute path).

    The skill's outputs are checked once, before any solve
    (:func:`~drake_manifold.skills.skill.check_skill_outputs`).
    """
    instance = skill if isinstance(skill, Skill) else None
    if instance is None and not callable(skill):
        raise InputError(f"skill must be a Skill or a factory of one, got {skill!r}")
    if instance is not None and workers > 1:
        spec = _loaded_spec(instance)
        if spec is None:
            raise InputError("workers > 1 needs a picklable skill factory (e.g. the class)")
        skill, probe, instance = partial(load_skill, spec), instance, None
    else:
        probe = instance or skill()
    if isinstance(probe, Skill):
        check_skill_outputs(probe)
    paths = grid_goal_paths(probe.region, grid) if goal_paths is None else list(goal_paths)
    paths = [np.asarray(p, dtype=float).reshape(-1, probe.task_dim) for p in paths]
    guesses = list(initial_guesses) if initial_guesses is not None else [None] * len(paths)
    if instance is not None:
        if len(guesses) != len(paths):
            raise InputError("initial_guesses must have one entry per goal path")
        jobs = list(zip(paths, guesses))
        results = [
            solve_goal_path(instance, goals, guess)
            for goals, guess in progress(jobs, f"{probe.name} demos", enabled=show_progress)
        ]
    else:
        results = solve_goal_paths(
            skill,
            paths,
            guesses,
            workers=workers,
            desc=f"{probe.name} demos",
            show_progress=show_progress,
        )
    return collect_demo_set(results, probe, metadata)


# --- learning -------------------------------------------------------------------------------
#: The most restarts per fit :meth:`LearnSettings.check` accepts: each restart refits every
#: model-selection candidate (time linear in it); 40x the default of 25.
MAX_RESTARTS = 1000


@dataclass
class LearnSettings:
    """How :func:`learn_manifold` turns demos into a manifold (recorded in its metadata).

    ``n_train``: poses subsampled from the demos (seed ``seed``; None: all). Graph:
    ``k_neighbours`` task-space neighbours (grown until connected) plus temporal ones, on
    the task values scaled per axis by ``task_scale`` (None: unscaled). Model selection:
    ``n_rbf_grid`` × ``reg_grid`` × ``rbf_scale_grid`` by held-out error (``test_fraction``
    of the pairs), ``n_restarts`` restarts of ``n_iter`` sweeps, seed ``model_seed`` (None:
    ``seed``). Manifold: ``n_via`` via points per path, queries warn beyond
    ``warn_distance`` outside the region (task units). ``chart``: also fit the sensitivity
    chart of the training poses (with their sensitivities ``dq*/dx``), whose geodesic is
    then the manifold's default planner (docs/DESIGN.md §14), on at most ``chart_poses`` of
    them (a subsample with ``seed``; None: all): its fit grows with the cube of the poses
    and its plans with their number, and a few hundred already reach the optimiser's
    precision.
    """

    n_train: int | None = None
    seed: int = 0
    k_neighbours: int = 6
    task_scale: tuple[float, ...] | None = None
    n_rbf_grid: tuple[int, ...] = (10, 20, 30)
    reg_grid: tuple[float, ...] = (1e-4, 1e-3)
    rbf_scale_grid: tuple[float, ...] = (2.0, 4.0, 8.0)
    test_fraction: float = 0.2
    n_restarts: int = 25
    n_iter: int = 50
    model_seed: int | None = None
    n_via: int = 30
    warn_distance: float = 0.0
    chart: bool = True
    chart_poses: int | None = 400

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_settings(cls, settings, **overrides) -> LearnSettings:
        """The fields of an experiment's settings (any object) that share these names, then
        ``overrides``."""
        values = {
            name: getattr(settings, name)
            for name in cls.__dataclass_fields__
            if hasattr(settings, name)
        }
        values.update(overrides)
        for name in ("n_rbf_grid", "reg_grid", "rbf_scale_grid", "task_scale"):
            if values.get(name) is not None:
                values[name] = tuple(values[name])
        if values.get("task_scale") is not None:
            values["task_scale"] = tuple(float(v) for v in values["task_scale"])
        return cls(**values)

    def check(self) -> LearnSettings:
        """Raise :class:`InputError` for settings no model can be learnt with."""
        if self.n_train is not None and (not isinstance(self.n_train, int) or self.n_train < 2):
            raise InputError(f"n_train must be None or an integer >= 2, got {self.n_train!r}")
        if not isinstance(self.k_neighbours, int) or self.k_neighbours < 1:
            raise InputError(f"k_neighbours must be an integer >= 1, got {self.k_neighbours!r}")
        if not 0.0 < self.test_fraction < 1.0:
            raise InputError(f"test_fraction must be in (0, 1), got {self.test_fraction}")
        if not (self.n_rbf_grid and self.reg_grid and self.rbf_scale_grid):
            raise InputError("the model-selection grids must not be empty")
        if not isinstance(self.n_via, int) or self.n_via < 3:
            raise InputError(f"n_via must be an integer >= 3, got {self.n_via!r}")
        check_result_size((self.n_via, 1), f"a planned path of n_via={self.n_via} via points")
        restarts = self.n_restarts
        if not isinstance(restarts, int) or isinstance(restarts, bool):
            raise InputError(f"n_restarts must be an integer, got {restarts!r}")
        if not 1 <= restarts <= MAX_RESTARTS:
            raise InputError(
                f"n_restarts must be from 1 to {MAX_RESTARTS}, got {restarts}: each restart "
                "refits every candidate of the model-selection grid, so the time grows with "
                f"it (the default is {LearnSettings.n_restarts})"
            )
        if self.chart_poses is not None and (
            not isinstance(self.chart_poses, int) or self.chart_poses < 2
        ):
            raise InputError(
                f"chart_poses must be None or an integer >= 2, got {self.chart_poses!r}"
            )
        return self


def check_demos_for(demos: DemoSet, skill: Skill) -> DemoSet:
    """Refuse demos of another skill (by name and dimensions)."""
    name = demos.metadata.get("skill")
    if name != skill.name or (demos.joint_dim, demos.task_dim) != (skill.joint_dim, skill.task_dim):
        raise InputError(
            f"these demos are of skill {name!r} ({demos.joint_dim} joints, {demos.task_dim}-D "
            f"task), not of {skill.name!r} ({skill.joint_dim} joints, {skill.task_dim}-D task)"
        )
    return demos


def check_learnt_from(demos: DemoSet, manifold, demos_name: str, manifold_name: str) -> None:
    """Refuse ``demos`` other than those ``manifold`` was learnt from (its metadata's
    ``demos_digest``, which ``learn`` records; a manifold without one is not checked):
    a table or figure of the two would mix two demo sets. ``*_name``: how the message names
    each (e.g. the command-line option and file)."""
    learnt_from = (getattr(manifold, "metadata", None) or {}).get("demos_digest")
    if learnt_from is not None and learnt_from != demos.digest():
        raise InputError(
            f"{demos_name} are not the demos {manifold_name} was learnt from; give the demo "
            "file given to 'learn'"
        )


def neighbourhood_graph(demos: DemoSet, settings: LearnSettings) -> NeighbourhoodGraph:
    """Task-space (scaled by ``settings.task_scale``) plus temporal neighbourhood graph."""
    scale = np.ones(demos.task_dim) if settings.task_scale is None else settings.task_scale
    scale = np.asarray(scale, dtype=float)
    if scale.shape != (demos.task_dim,) or np.any(scale <= 0):
        raise InputError(f"task_scale must be {demos.task_dim} positive numbers, got {scale}")
    return build_neighbourhood_graph(demos.x * scale, demos.trajectory, k=settings.k_neighbours)


def fit_tangent_model(
    q: np.ndarray,
    edges: np.ndarray,
    d: int,
    settings: LearnSettings,
    hyper: dict | None = None,
    show_progress: bool = False,
) -> tuple[TangentSpaceModel, list[dict]]:
    """Select (or, with ``hyper`` = ``{"n_rbf", "reg", "rbf_scale"[, "test_error"]}``, only
    refit) the tangent model of dimension ``d`` on poses ``q`` and graph ``edges``
    (``show_progress``: a bar over the selection's grid)."""
    seed = settings.seed if settings.model_seed is None else settings.model_seed
    fit = {"n_restarts": settings.n_restarts, "n_iter": settings.n_iter}
    if hyper is None:
        return select_model(
            q,
            edges,
            n_components=d,
            n_rbf_grid=settings.n_rbf_grid,
            reg_grid=settings.reg_grid,
            rbf_scale_grid=settings.rbf_scale_grid,
            random_state=seed,
            test_fraction=settings.test_fraction,
            show_progress=show_progress,
            **fit,
        )
    try:
        model = TangentSpaceModel(
            d,
            n_rbf=int(hyper["n_rbf"]),
            reg=float(hyper["reg"]),
            rbf_scale=float(hyper["rbf_scale"]),
            test_fraction=0.0,
            random_state=seed,
            **fit,
        ).fit(q, edges)
    except KeyError as exc:
        raise InputError(f"hyper needs n_rbf, reg and rbf_scale; missing {exc}") from exc
    model.test_error_ = float(hyper.get("test_error", float("nan")))
    return model, []


def learn_manifold(
    demos: DemoSet,
    skill: Skill,
    selection: LearnSettings | None = None,
    hyper: dict | None = None,
    metadata: dict | None = None,
    show_progress: bool = False,
) -> SkillManifold:
    """Subsample, build the graph, select and fit the tangent model: the skill's manifold.

    Returns a :class:`SkillManifold` bound to ``skill``, whose ``metadata`` holds the graph
    (``"graph"``, ``"graph_edges"``), the trajectory ids of its poses (``"trajectory"``), the
    selection table (``"selection"``, empty with ``hyper``), the chosen hyper-parameters
    (``"selected"``), ``"learn_time_s"``, the settings (``"learn_settings"``), for a
    skill with ``constraint_margins`` the demos' active sets and where they switch
    (``"active_sets"``, see :func:`diagnose_active_sets`), the sensitivity chart's
    provenance or why there is none (``"chart"``, :func:`fit_manifold_chart`; with
    ``settings.chart``) and ``metadata``. ``show_progress``: a bar over the model selection.
    """
    settings = (selection or LearnSettings()).check()
    check_demos_for(demos, skill)
    check_skill_outputs(skill)
    train = demos
    if settings.n_train is not None:
        if settings.n_train > len(demos):
            raise InputError(f"n_train ({settings.n_train}) exceeds the {len(demos)} demo poses")
        train = demos.subsample(settings.n_train, settings.seed)
    graph = neighbourhood_graph(train, settings)
    creases = diagnose_active_sets(train, skill, graph)
    start = time.perf_counter()
    model, table = fit_tangent_model(
        train.q, graph.edges, skill.task_dim, settings, hyper, show_progress
    )
    learn_time = time.perf_counter() - start
    selected = {
        "n_rbf": int(model.n_rbf),
        "reg": float(model.reg),
        "rbf_scale": float(model.rbf_scale),
        "train_error": float(model.train_error_),
        "test_error": float(model.test_error_),
        "grid_edges": list(getattr(model, "grid_edges_", [])),
    }
    chart, chart_info = (None, {"left_out": "not asked for (LearnSettings.chart=False)"})
    if settings.chart:
        chart, chart_info = fit_manifold_chart(skill, train, settings.seed, settings.chart_poses)
    return SkillManifold(
        model,
        train.q,
        train.x,
        skill.region,
        skill.name,
        n_via=settings.n_via,
        warn_distance=settings.warn_distance,
        metadata={
            "trajectory": train.trajectory.tolist(),
            "graph": graph.describe(),
            "graph_edges": graph.edges.tolist(),
            "selection": table,
            "selected": selected,
            "learn_time_s": learn_time,
            "learn_settings": settings.to_dict(),
            **({} if creases is None else {"active_sets": creases.describe(labels=False)}),
            "chart": chart_info,
            **(metadata or {}),
        },
        skill=skill,
        chart=chart,
    )


def fit_manifold_chart(
    skill: Skill, train: DemoSet, seed: int = 0, max_poses: int | None = None
) -> tuple[SensitivityChart | None, dict]:
    """The :class:`~drake_manifold.learning.chart.SensitivityChart` of the training poses with
    their exact sensitivities ``dq*/dx``
    (:func:`~drake_manifold.learning.sensitivities.demo_sensitivities`: from the program's
    KKT conditions for a Drake skill, ``2 d`` warm-started solves per pose otherwise), on
    the poses of the most frequent active set
    (:func:`~drake_manifold.baselines.skill.one_active_set`), at most ``max_poses`` of them
    (a subsample with ``seed``; None: all). Returns ``(chart, info)``:
    ``info`` JSON-ready (poses, poses left out on other active sets, fit time). A skill
    that cannot give its sensitivities (a failed solve) or whose ``task_map`` is not
    batched ``(N, D) -> (N, d)`` gets ``(None, {"left_out": why})`` and a one-line
    :class:`UserWarning`: its manifold plans with the LSML geodesic."""
    chart_train = one_active_set(skill, train)
    chart, info = fit_sensitivity_chart(skill, chart_train, seed, max_poses, "the manifold")
    if chart is not None:
        info["other_active_set_poses"] = int(chart_train.metadata.get("other_active_set_poses", 0))
    return chart, info


def fit_sensitivity_chart(
    skill: Skill,
    poses: DemoSet,
    seed: int = 0,
    max_poses: int | None = None,
    planned_by: str = "the manifold",
) -> tuple[SensitivityChart | None, dict]:
    """The :class:`~drake_manifold.learning.chart.SensitivityChart` of ``poses`` (demos on one
    active set) with their sensitivities, on at most ``max_poses`` of them (a subsample with
    ``seed``). Returns ``(chart, info)`` as :func:`fit_manifold_chart` does; when the
    skill cannot give the sensitivities, ``(None, {"left_out": why})`` and one
    :class:`UserWarning` saying that ``planned_by`` plans with the LSML geodesic."""
    start = time.perf_counter()
    if max_poses is not None and len(poses) > max_poses:
        poses = poses.subsample(max_poses, seed)
    try:
        probe = np.asarray(skill.task_map(poses.q[:2]))
        if probe.shape != (min(2, len(poses)), skill.task_dim):
            raise InputError(
                f"its task_map returns {probe.shape} for 2 poses, not (2, {skill.task_dim}): "
                "the chart geodesic needs a batched task map"
            )
        chart = SensitivityChart(skill.task_map, random_state=seed)
        chart.fit(poses, demo_sensitivities(skill, poses))
    except (OptimiserFailure, InputError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        warnings.warn(
            f"{skill.name}: no sensitivity chart ({reason}); {planned_by} plans with the "
            "LSML geodesic",
            UserWarning,
            stacklevel=3,
        )
        return None, {"left_out": reason}
    return chart, {
        "poses": len(poses),
        "epsilon": chart.epsilon_,
        "held_out_rmse_rad": chart.held_out_rmse_,
        "sensitivities": sensitivity_method(skill),
        "fit_time_s": time.perf_counter() - start,
    }


def diagnose_active_sets(
    demos: DemoSet, skill: Skill, graph: NeighbourhoodGraph
) -> CreaseDiagnosis | None:
    """The active inequality sets of the demo poses and the graph edges that cross a switch
    (``drake_manifold.diagnose_creases``, from the skill's ``constraint_margins`` with its
    ``active_tol``); warns with a ``drake_manifold.CreaseWarning`` when there is more than
    one set, since one smooth model is then fitted across a crease (docs/DESIGN.md §10.2).
    None for a skill without ``constraint_margins``."""
    if not callable(getattr(skill, "constraint_margins", None)):
        return None
    tol = getattr(skill, "active_tol", ACTIVE_TOLERANCE)
    diagnosis = diagnose_creases(skill, demos.q, demos.x, graph.edges, tol=tol)
    warn_if_creased(diagnosis, f"{skill.name}'s one smooth tangent model")
    return diagnosis


# --- a user's skill by name -----------------------------------------------------------------
def load_skill(spec: str) -> Skill:
    """The skill named by ``spec``: ``"package.module:ClassName"`` or ``"path/file.py:ClassName"``,
    built with no arguments. Raises :class:`InputError` with what went wrong."""
    module_name, sep, class_name = str(spec).partition(":")
    if not sep or not module_name or not class_name.isidentifier():
        raise InputError(f"--skill must look like package.module:ClassName, got {spec!r}")
    if module_name.endswith(".py"):
        # Absolute, so that a worker (or a later call from another folder) finds the file.
        module_name = str(Path(module_name).resolve())
    module = _import_skill_module(module_name)
    cls = getattr(module, class_name, None)
    if cls is None:
        raise InputError(f"{module_name} has no {class_name!r}")
    if not (isinstance(cls, type) and issubclass(cls, Skill)):
        raise InputError(f"{spec} is not a Skill subclass")
    try:
        skill = cls()
    except DrakeManifoldError:
        raise
    except Exception as exc:
        raise InputError(
            f"{spec}() failed: {type(exc).__name__}: {exc} (a --skill class is built with no "
            "arguments)"
        ) from exc
    try:
        _LOADED_SPECS[skill] = f"{module_name}:{class_name}"
    except TypeError:  # an unhashable skill: make_demos then asks for a factory
        pass
    return skill


#: The spec each skill :func:`load_skill` built was loaded from, so that :func:`make_demos`
#: can give its workers the spec to load it again (Drake programs do not pickle). Weak: a
#: freed skill leaves no entry.
_LOADED_SPECS: weakref.WeakKeyDictionary[Skill, str] = weakref.WeakKeyDictionary()


def _loaded_spec(skill: Skill) -> str | None:
    """The spec :func:`load_skill` built ``skill`` from (None: not built by it)."""
    try:
        return _LOADED_SPECS.get(skill)
    except TypeError:
        return None


def _import_skill_module(name: str):
    import importlib
    import importlib.util
    import sys
    from pathlib import Path

    if name.endswith(".py"):
        path = Path(name)
        if not path.is_file():
            raise InputError(f"no such skill file: {path}")
        spec = importlib.util.spec_from_file_location(path.stem, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[path.stem] = module
        try:
            spec.loader.exec_module(module)
        except Exception as exc:
            sys.modules.pop(path.stem, None)
            raise InputError(f"cannot import {path}: {type(exc).__name__}: {exc}") from exc
        return module
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        # The console script does not put the working folder on the path; a user's module
        # next to them should still be found.
        if exc.name != name.split(".")[0] or "" in sys.path or str(Path.cwd()) in sys.path:
            raise InputError(f"cannot import the skill module {name!r} ({exc})") from exc
        sys.path.insert(0, str(Path.cwd()))
        try:
            return importlib.import_module(name)
        except ModuleNotFoundError as again:
            sys.path.remove(str(Path.cwd()))
            raise InputError(f"cannot import the skill module {name!r} ({again})") from again
    except Exception as exc:
        raise InputError(f"cannot import {name}: {type(exc).__name__}: {exc}") from exc


def learn_creased(
    demos: DemoSet,
    skill: Skill,
    selection: LearnSettings | None = None,
    metadata: dict | None = None,
    min_chart_demos: int = 8,
    show_progress: bool = False,
) -> CreasedManifold:
    """A creased manifold of any skill: one tangent chart per active set of the demos
    (docs/DESIGN.md §10), each selected and fitted as :func:`learn_manifold` does its one
    model, on that set's demos and their own neighbour graph; with ``selection.chart``
    also each set's sensitivity chart (:func:`fit_sensitivity_chart`, on at most
    ``chart_poses`` of its demos), kept where its poses beat the LSML chart's against the
    optimiser at midpoints of the set's demos
    (:func:`~drake_manifold.planning.creases.face_charts.face_planner_checks`): there its
    chart geodesics are the default planner.

    Takes the same settings as :func:`learn_manifold` (``task_scale`` and ``warn_distance``
    aside; a chart's RBF grid keeps the sizes up to its number of demos); active sets use
    the skill's ``active_tol``. Active sets with fewer than
    ``min_chart_demos`` demos get no chart. ``metadata`` of the result: ``"selection"``
    (one selection table per chart, in chart order), ``"selected"`` (each chart's active
    set and hyper-parameters), ``"face_charts"`` (each sensitivity chart's provenance, or
    why there is none), ``"learn_time_s"``, ``"learn_settings"``, ``"trajectory"`` and
    ``metadata``. ``show_progress``: a bar over each chart's model selection.
    """
    settings = (selection or LearnSettings()).check()
    check_demos_for(demos, skill)
    check_skill_outputs(skill)
    if not callable(getattr(skill, "constraint_margins", None)):
        raise InputError(
            f"{skill.name} has no constraint_margins(q): a creased manifold needs the skill's "
            "inequalities (every DrakeIKSkill has them)"
        )
    train = demos
    if settings.n_train is not None:
        if settings.n_train > len(demos):
            raise InputError(f"n_train ({settings.n_train}) exceeds the {len(demos)} demo poses")
        train = demos.subsample(settings.n_train, settings.seed)
    tables: list = []

    def fit(Q, edges):
        # A chart can have fewer demos than the largest RBF grid value: it needs as many
        # distinct poses as RBF centres, so its grid keeps only the sizes its demos allow.
        n = len(np.unique(Q, axis=0))
        grid = tuple(k for k in settings.n_rbf_grid if k <= n) or (min(settings.n_rbf_grid + (n,)),)
        chart = replace(settings, n_rbf_grid=grid)
        model, table = fit_tangent_model(Q, edges, skill.task_dim, chart, None, show_progress)
        tables.append(table)
        return model

    face_info: list[dict] = []

    def fit_face(active, member):
        if not settings.chart:
            return None
        chart, info = fit_sensitivity_chart(
            skill, train.subset(member), settings.seed, settings.chart_poses,
            f"active set {list(active)}",
        )  # fmt: skip
        face_info.append({"active_set": list(active), **info})
        return chart

    start = time.perf_counter()
    manifold = learn_creased_manifold(
        skill,
        train.q,
        train.x,
        train.trajectory,
        fit,
        k_neighbours=settings.k_neighbours,
        n_via=settings.n_via,
        min_chart_demos=min_chart_demos,
        fit_face_chart=fit_face,
    )
    for entry in face_info:
        active = tuple(entry["active_set"])
        if active in manifold.face_charts:
            entry.update(face_planner_checks(manifold, active, seed=settings.seed))
            if entry["planner"] != "chart":
                manifold.drop_face_chart(active)
    manifold.metadata.update(
        face_charts=face_info
        if settings.chart
        else {"left_out": "not asked for (LearnSettings.chart=False)"},
        trajectory=train.trajectory.tolist(),
        selection=tables,
        selected=[
            {
                "active_set": list(active),
                "n_rbf": int(model.n_rbf),
                "reg": float(model.reg),
                "rbf_scale": float(model.rbf_scale),
                "train_error": float(model.train_error_),
                "test_error": float(model.test_error_),
            }
            for active, model in manifold.charts.items()
        ],
        learn_time_s=time.perf_counter() - start,
        learn_settings=settings.to_dict(),
        **(metadata or {}),
    )
    manifold.warm()
    return manifold


def load_manifold(path, skill: Skill) -> SkillManifold | CreasedManifold:
    """The manifold in ``path`` bound to ``skill``, by the file's kind: a
    :class:`SkillManifold` (from :func:`learn_manifold`) or a :class:`CreasedManifold`
    (from :func:`learn_creased`). A file of another kind or skill raises
    :class:`~drake_manifold.errors.DataFileError`."""
    try:
        load_npz(path, CREASED_KIND, CREASED_VERSION)
    except DataFileError:
        # Not a creased manifold: the plain reader says what the file holds instead.
        return SkillManifold.load(path, skill=skill)
    return CreasedManifold.load(path, skill)


__all__ = [
    "LearnSettings",
    "check_demos_for",
    "diagnose_active_sets",
    "fit_manifold_chart",
    "fit_sensitivity_chart",
    "fit_tangent_model",
    "grid_goal_paths",
    "learn_creased",
    "learn_manifold",
    "load_manifold",
    "load_skill",
    "make_demos",
    "neighbourhood_graph",
]
