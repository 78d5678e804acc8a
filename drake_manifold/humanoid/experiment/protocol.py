"""The paper's §4 experiment on the KHR-1HV: demos → graphs → manifolds → step planner → evaluation.

Each stage is a function of the previous stage's output and a :class:`HumanoidSettings`, so
the CLI, the notebooks and the tests run the same code (as :mod:`drake_manifold.arm.experiment`
does for the arm):

- :func:`generate_demos`: 20 random optimal steps (:mod:`drake_manifold.humanoid.skills.stepping`),
  each split into a weight-shift and a swing phase (left stance).
- :func:`learn`: one d = 3 :class:`~drake_manifold.SkillManifold` per phase, from a
  task-space plus temporal neighbourhood graph; the number of RBFs and λ chosen by held-out
  error (``drake_manifold.select_model``); the selection tables are returned.
- :func:`evaluate`: random steps (start and target footholds within the demonstrated range,
  alternating stance feet) planned by :class:`~drake_manifold.humanoid.planning.StepPlanner`
  and compared with the optimiser at every via point (docs/DESIGN.md §3): optimality RMSE
  per phase, foothold error, constraint margins along every path, planner and optimiser time.
- :func:`regenerate_default_models`: the models shipped in ``drake_manifold/data``.

Graph metric (task space): metres for the foothold and swing-sole coordinates (isotropic:
the footholds are as far apart in dx as in dy, and an anisotropic scaling starves the graph
of edges along the shorter axis), and :attr:`HumanoidSettings.weight_shift_s_metres` metres
per unit of the weight-shift fraction ``s``. Joint space is left in radians: per-joint
standardisation would blow up the joints that hardly move (head, elbows; the head yaw not at
all) and drown the leg joints that carry the manifold's geometry.
"""

from __future__ import annotations

import time
import uuid
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from drake_manifold import pipeline
from drake_manifold.errors import DataFileError, InputError
from drake_manifold.evaluation import protocol as evaluation
from drake_manifold.evaluation.bars import HUMANOID_BARS as BARS
from drake_manifold.evaluation.bars import PAPER_HUMANOID
from drake_manifold.evaluation.protocol import mean_std, path_optimality
from drake_manifold.humanoid.planning.step_planner import StepPlanner
from drake_manifold.humanoid.robot.model import JOINT_NAMES
from drake_manifold.humanoid.shipped import (
    DEFAULT_DEMO_FILES,
    DEFAULT_MODEL_FILES,
)
from drake_manifold.humanoid.skills.programs import (
    LEG_DISTANCE_MIN,
    SwingSkill,
    WeightShiftSkill,
    constraint_violations,
    wrap_angle,
)
from drake_manifold.humanoid.skills.stepping import check_one_run, check_phase, generate_step_demos
from drake_manifold.humanoid.skills.task_space import (
    DEMO_STEPS,
    DEMO_VIA_POINTS,
    PHASES,
    TASK_NAMES,
    YAW_LENGTH_M,
)
from drake_manifold.io.files import verify_file_set, write_file_set
from drake_manifold.io.provenance import machine_load
from drake_manifold.learning.graph import NeighbourhoodGraph
from drake_manifold.pipeline import LearnSettings, learn_manifold
from drake_manifold.planning.manifold import SkillManifold
from drake_manifold.skills.demos import DemoSet
from drake_manifold.utils.progress import progress
from drake_manifold.utils.validation import check_result_size

#: The manifest that :func:`regenerate_default_models` writes last into its folder.
MODELS_MANIFEST = "models_manifest.json"
_SKILLS = {"swing": SwingSkill, "weight_shift": WeightShiftSkill}


@dataclass
class HumanoidSettings:
    """Every setting of the humanoid experiment (recorded in models and reports).

    Demos: ``n_steps`` random steps from ``seed``, ``n_via_demo`` via points per phase.
    Graph: ``swing_k_neighbours`` / ``weight_shift_k_neighbours`` task-space neighbours to
    start with (grown until connected), plus the temporal neighbours; the weight shift's
    ``s`` counts ``weight_shift_s_metres`` metres per unit. Model selection:
    ``n_rbf_grid`` × ``reg_grid`` × ``rbf_scale_grid`` by held-out error
    (``test_fraction`` of the pairs, seed ``model_seed``), ``n_restarts`` restarts of
    ``n_iter`` sweeps each. Planner: ``n_via`` via points per phase, swing apex
    ``clearance`` (m), ``swing_mode`` (see :class:`StepPlanner`). Evaluation: ``trials``
    random steps from ``eval_seed``, stance feet alternating from ``first_stance``;
    ``cold_starts`` also times the optimiser cold.
    """

    seed: int = 0
    n_steps: int = DEMO_STEPS
    n_via_demo: int = DEMO_VIA_POINTS
    swing_k_neighbours: int = 6
    weight_shift_k_neighbours: int = 12
    weight_shift_s_metres: float = 0.2
    n_rbf_grid: tuple[int, ...] = (10, 20, 40)
    reg_grid: tuple[float, ...] = (1e-4, 1e-3, 1e-2)
    rbf_scale_grid: tuple[float, ...] = (2.0,)
    test_fraction: float = 0.2
    n_restarts: int = 3
    n_iter: int = 300
    model_seed: int = 0
    n_via: int = 30
    clearance: float = 0.022
    swing_mode: str = "anchors"
    trials: int = 50
    eval_seed: int = 1
    first_stance: str = "left"
    cold_starts: bool = True
    warn_distance: float = 0.005
    extra: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, values: dict) -> HumanoidSettings:
        known = {k: v for k, v in values.items() if k in cls.__dataclass_fields__}
        for key in ("n_rbf_grid", "reg_grid", "rbf_scale_grid"):
            if key in known:
                known[key] = tuple(known[key])
        return cls(**known)

    def task_scale(self, kind: str) -> np.ndarray:
        """Per-axis scale of the task values for the neighbourhood graph (to metres): the
        yaw by :data:`~drake_manifold.humanoid.skills.task_space.YAW_LENGTH_M` per radian,
        ``s`` by ``weight_shift_s_metres`` per unit."""
        if kind == "swing":
            return np.array([1.0, 1.0, 1.0, YAW_LENGTH_M])
        return np.array([1.0, 1.0, YAW_LENGTH_M, self.weight_shift_s_metres])


# --- demos --------------------------------------------------------------------------------
def generate_demos(
    settings: HumanoidSettings,
    workers: int = 1,
    dask_scheduler=None,
    show_progress: bool = True,
) -> dict[str, DemoSet]:
    """Optimal stepping demos ``{"swing": DemoSet, "weight_shift": DemoSet}`` (left stance)."""
    return generate_step_demos(
        n_steps=settings.n_steps,
        seed=settings.seed,
        n_via=settings.n_via_demo,
        workers=workers,
        dask_scheduler=dask_scheduler,
        progress=show_progress,
    )


# --- learning -----------------------------------------------------------------------------
def learn_settings(kind: str, settings: HumanoidSettings) -> LearnSettings:
    """The generic chain's learning settings of one phase: every demo pose, the task-space
    graph scaled to metres (see the module docstring), the phase's neighbour count. No
    chart: the humanoid's phase charts are fitted on their own, with the shipped
    sensitivities (docs/DESIGN.md §13.3)."""
    k = settings.swing_k_neighbours if kind == "swing" else settings.weight_shift_k_neighbours
    return LearnSettings.from_settings(
        settings, n_train=None, k_neighbours=k, task_scale=settings.task_scale(kind), chart=False
    )


def neighbourhood_graph(
    demos: DemoSet, kind: str, settings: HumanoidSettings
) -> NeighbourhoodGraph:
    """Task-space (scaled, see the module docstring) plus temporal neighbourhood graph."""
    return pipeline.neighbourhood_graph(demos, learn_settings(kind, settings))


def learn_phase(
    demos: DemoSet,
    kind: str,
    settings: HumanoidSettings,
    hyper: dict | None = None,
) -> tuple[SkillManifold, list[dict]]:
    """Learn one phase's manifold from its demos (:func:`~drake_manifold.pipeline.learn_manifold`).

    Without ``hyper`` the number of RBFs, λ and the RBF scale are selected on the settings'
    grids by held-out error; with ``hyper`` (``{"n_rbf", "reg", "rbf_scale"}``, e.g. a
    shipped model's choice) the model is only refitted, which reproduces the selected
    model exactly (same seed, same pairs). Returns the manifold (bound to the left-stance
    skill) and the selection table (empty with ``hyper``).
    """
    if kind not in _SKILLS:
        raise InputError(f"kind must be 'swing' or 'weight_shift', got {kind!r}")
    if demos.metadata.get("stance", "left") != "left":
        raise InputError("learn from left-stance demos (the right stance is their mirror)")
    try:
        check_phase(demos, kind)
    except DataFileError as exc:
        raise InputError(str(exc)) from exc
    manifold = learn_manifold(
        demos,
        _SKILLS[kind]("left"),
        learn_settings(kind, settings),
        hyper=hyper,
        metadata={
            "phase": kind,
            "settings": settings.to_dict(),
            "demos": {
                k: demos.metadata.get(k)
                for k in (
                    "generator",
                    "n_steps",
                    "seed",
                    "n_via",
                    "swing_apex_m",
                    "stance",
                    "run_id",
                )
            },
        },
    )
    return manifold, manifold.metadata["selection"]


def learn(demos: dict[str, DemoSet], settings: HumanoidSettings) -> dict:
    """Both phase manifolds: ``{"swing": SkillManifold, "weight_shift": SkillManifold,
    "selection": {"swing": table, "weight_shift": table}}`` (tables: one row per grid
    point, ``n_rbf``, ``reg``, ``rbf_scale``, ``train_error``, ``test_error``)."""
    out: dict = {"selection": {}}
    for kind in PHASES:
        out[kind], out["selection"][kind] = learn_phase(demos[kind], kind, settings)
    return out


def planner_from(learnt: dict, settings: HumanoidSettings) -> StepPlanner:
    """The step planner on learnt manifolds (a :func:`learn` result)."""
    return StepPlanner(learnt["swing"], learnt["weight_shift"], **planner_options(settings))


def planner_options(settings: HumanoidSettings) -> dict:
    """The :class:`StepPlanner` keyword arguments that ``settings`` fixes."""
    return {
        "n_via": settings.n_via,
        "clearance": settings.clearance,
        "swing_mode": settings.swing_mode,
    }


def regenerate_default_models(
    out_dir: str | Path,
    settings: HumanoidSettings | None = None,
    demos: dict[str, DemoSet] | None = None,
    workers: int = 1,
    show_progress: bool = True,
) -> dict:
    """Generate the demos (unless given), learn both manifolds and write the four default
    files (:data:`~drake_manifold.humanoid.shipped.DEFAULT_MODEL_FILES`,
    :data:`DEFAULT_DEMO_FILES`) to ``out_dir``. Copy them to ``drake_manifold/data`` to
    replace the shipped ones. Returns the written paths and the selection tables."""
    settings = settings or HumanoidSettings()
    out = Path(out_dir)
    if demos is None:
        demos = generate_demos(settings, workers=workers, show_progress=show_progress)
    for kind in PHASES:
        check_phase(demos[kind], kind, f"the {kind} demos")
    check_one_run(demos["swing"], demos["weight_shift"], "the demos")
    learnt = learn(demos, settings)
    writers = {}
    for kind in PHASES:
        writers[DEFAULT_MODEL_FILES[kind]] = learnt[kind].save
        writers[DEFAULT_DEMO_FILES[kind]] = demos[kind].save
    run_id = uuid.uuid4().hex
    paths = write_file_set(out, writers, MODELS_MANIFEST, run_id, "humanoid phase manifolds")
    written = {}
    for kind in PHASES:
        written[f"{kind}_manifold"] = str(paths[DEFAULT_MODEL_FILES[kind]])
        written[f"{kind}_demos"] = str(paths[DEFAULT_DEMO_FILES[kind]])
    return {
        "files": written,
        "selection": learnt["selection"],
        "selected": {k: learnt[k].metadata["selected"] for k in PHASES},
    }


def models_folder_files(folder: str | Path | None = None) -> dict[str, Path]:
    """``{file name: path}`` of every file of a models folder: the set that
    :func:`regenerate_default_models` writes and :func:`load_models` reads (both manifolds,
    their demos, the manifest). ``None``: the shipped files (package ``drake_manifold.data``;
    no manifest). For checking that outputs do not overwrite them."""
    names = [*DEFAULT_MODEL_FILES.values(), *DEFAULT_DEMO_FILES.values()]
    if folder is None:
        from importlib import resources

        data = Path(str(resources.files("drake_manifold.data")))
        return {name: data / name for name in names}
    return {name: Path(folder) / name for name in [*names, MODELS_MANIFEST]}


def load_models(folder: str | Path) -> dict[str, SkillManifold]:
    """The two phase manifolds of a folder written by :func:`regenerate_default_models`:
    ``{"swing": SkillManifold, "weight_shift": SkillManifold}``.

    Raises :class:`DataFileError` naming the file when a file holds another skill or phase
    (e.g. the two files swapped), when the folder's manifest does not list these exact files
    (an interrupted write), or when the two were learnt from different demo runs.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise DataFileError(f"{folder}: no such model folder")
    verify_file_set(folder, MODELS_MANIFEST, [DEFAULT_MODEL_FILES[k] for k in PHASES])
    models = {
        kind: SkillManifold.load(folder / DEFAULT_MODEL_FILES[kind], f"{kind}_left_stance")
        for kind in PHASES
    }
    for kind, manifold in models.items():
        check_phase_manifold(manifold, kind, folder / DEFAULT_MODEL_FILES[kind])
    runs = {k: (m.metadata.get("demos") or {}).get("run_id") for k, m in models.items()}
    if runs["swing"] != runs["weight_shift"]:
        raise DataFileError(
            f"{folder}: the swing and weight-shift manifolds were learnt from different demo "
            f"runs ({runs['swing']} and {runs['weight_shift']}); relearn both with "
            "'humanoid learn'"
        )
    return models


def check_phase_manifold(manifold: SkillManifold, kind: str, source: str | Path) -> None:
    """Raise :class:`DataFileError` naming ``source`` unless ``manifold`` has the ``kind``
    phase's task coordinates (a manifold learnt before the sole's yaw joined the task has
    three)."""
    names = TASK_NAMES[kind]
    if manifold.region.dim != len(names):
        raise DataFileError(
            f"{source}: a {kind} manifold with {manifold.region.dim} task coordinates, learnt "
            f"before the sole's yaw joined the task ({', '.join(names)}); relearn it with "
            "'drake-manifold humanoid learn'"
        )


# --- evaluation ---------------------------------------------------------------------------
def step_queries(planner: StepPlanner, settings: HumanoidSettings, trials: int) -> list[dict]:
    """The random steps of an evaluation (seeded by ``eval_seed``): stance feet alternating
    from ``first_stance``; start and target footholds uniform in the learnt footholds box
    of that stance."""
    rng = np.random.default_rng(settings.eval_seed)
    first = settings.first_stance
    if first not in ("left", "right"):
        raise InputError(f"first_stance must be 'left' or 'right', got {first!r}")
    other = "right" if first == "left" else "left"
    queries = []
    for k in range(trials):
        stance = first if k % 2 == 0 else other
        box = planner.footholds_range(stance)
        start, target = box.sample(rng, 2)
        queries.append({"stance": stance, "start": start, "target": target})
    return queries


def _constraints_along(skill, phase) -> dict:
    worst: dict[str, float] = {}
    violated: set[str] = set()
    lower_worse = ("com_support_margin_m", "leg_distance_m", "joint_limit_margin_rad")
    for q, x in zip(phase.path, phase.task, strict=True):
        margins = skill.check_constraints(q, x)
        violated.update(constraint_violations(margins)[1])
        for key, value in margins.items():
            if key not in worst:
                worst[key] = value
            elif key in lower_worse:
                worst[key] = min(worst[key], value)
            else:
                worst[key] = max(worst[key], value)
    return {"worst": worst, "violated_at_optimiser_tolerances": sorted(violated)}


def evaluate(
    planner: StepPlanner,
    settings: HumanoidSettings,
    trials: int | None = None,
    show_progress: bool = True,
) -> tuple[dict, dict[str, np.ndarray]]:
    """Plan ``trials`` random steps and compare them with the optimiser (docs/DESIGN.md §3).

    Per step: the start pose is the planner's double-support pose at the start foothold
    with the CoM over the other foot (``s = 0``, :meth:`StepPlanner.initial_pose`); the
    whole step is planned; every via point of both phases is solved by the optimiser at
    its task value, warm-started along the phase from its first pose (and cold, from the
    nominal crouch, when ``settings.cold_starts``). Planner and optimiser run in this
    process on the same steps. Returns the JSON-ready report and the arrays of every
    planned path (for the companion ``.npz``).
    """
    trials = settings.trials if trials is None else int(trials)
    if trials < 1:
        raise InputError(f"trials must be >= 1, got {trials}")
    check_result_size((6, trials, planner.n_via, 19), "the evaluation's planned paths")
    skills = {(kind, st): _SKILLS[kind](st) for kind in PHASES for st in ("left", "right")}
    queries = step_queries(planner, settings, trials)
    n = planner.n_via
    paths = {
        "weight_shift_paths": np.zeros((trials, n, 19)),
        "swing_paths": np.zeros((trials, n, 19)),
        "weight_shift_tasks": np.zeros((trials, n, 4)),
        "swing_tasks": np.zeros((trials, n, 4)),
        "weight_shift_optimal": np.zeros((trials, n, 19)),
        "swing_optimal": np.zeros((trials, n, 19)),
        "start_footholds": np.zeros((trials, 3)),
        "target_footholds": np.zeros((trials, 3)),
        "stance_right": np.zeros(trials, dtype=bool),
    }
    rows = []
    wall_start, cpu_start = time.perf_counter(), time.process_time()
    for k, query in enumerate(progress(queries, "humanoid evaluate", enabled=show_progress)):
        stance = query["stance"]
        q_start = planner.initial_pose(stance, query["start"], 0.0)
        plan = planner.plan_step(q_start, stance, query["target"])
        row = {
            "stance": stance,
            "start": query["start"].tolist(),
            "target": query["target"].tolist(),
            "planner_step_time_s": plan.planner_time_s,
            "warnings": list(plan.warnings),
        }
        optimiser, optimiser_cold = 0.0, 0.0
        for phase in plan.phases:
            skill = skills[phase.name, stance]
            result = path_optimality(skill, phase.path, cold=settings.cold_starts)
            optimiser += result.optimiser_time_s
            optimiser_cold += result.optimiser_cold_time_s
            name = phase.name
            row[f"{name}_rmse_deg"] = float(np.degrees(result.rmse_per_joint))
            row[f"{name}_rmse_rad"] = result.rmse
            row[f"{name}_max_error_rad"] = result.max_error
            row[f"{name}_cold_mismatch_rad"] = result.cold_mismatch
            row[f"{name}_planner_time_s"] = phase.planner_time_s
            row[f"{name}_optimiser_time_s"] = result.optimiser_time_s
            row[f"{name}_constraints"] = _constraints_along(skill, phase)
            paths[f"{name}_paths"][k] = phase.path
            paths[f"{name}_tasks"][k] = phase.task
            paths[f"{name}_optimal"][k] = result.optimal
        final = skills["swing", stance].task_map(plan.final_pose)
        target = query["target"]
        row["foothold_error_m"] = float(np.linalg.norm(final[:3] - [target[0], target[1], 0.0]))
        row["heading_error_deg"] = float(np.degrees(abs(wrap_angle(final[3] - target[2]))))
        row["swing_apex_m"] = float(plan.swing.task[:, 2].max())
        row["phase_gap_rad"] = float(
            np.max(np.abs(plan.weight_shift.path[-1] - plan.swing.path[0]))
        )
        row["optimiser_step_time_s"] = optimiser
        row["optimiser_cold_step_time_s"] = optimiser_cold
        row["speedup"] = optimiser / plan.planner_time_s
        paths["start_footholds"][k] = query["start"]
        paths["target_footholds"][k] = query["target"]
        paths["stance_right"][k] = stance == "right"
        rows.append(row)
    report = summarise(rows, settings, planner)
    # How busy the machine was beside the timings.
    run = (time.perf_counter() - wall_start, time.process_time() - cpu_start)
    report["machine"] = machine_load(run=run).to_dict()
    return report, paths


def summarise(rows: list[dict], settings: HumanoidSettings, planner: StepPlanner) -> dict:
    """The report: means/std/max of the per-step figures, time medians, worst margins."""
    report: dict = {}
    for name in ("swing", "weight_shift"):
        deg = [r[f"{name}_rmse_deg"] for r in rows]
        rad = [r[f"{name}_rmse_rad"] for r in rows]
        report[f"{name}_rmse_deg_mean"], report[f"{name}_rmse_deg_std"] = mean_std(deg)
        report[f"{name}_rmse_deg_max"] = float(max(deg))
        report[f"{name}_rmse_deg_min"] = float(min(deg))
        mismatch = [r[f"{name}_cold_mismatch_rad"] for r in rows]
        # Warm- against cold-started ground truth (NaN without cold starts): one branch.
        report[f"{name}_cold_mismatch_rad_max"] = (
            float(np.max(mismatch)) if settings.cold_starts else None
        )
        report[f"{name}_rmse_rad_mean"], report[f"{name}_rmse_rad_std"] = mean_std(rad)
        report[f"{name}_rmse_rad_max"] = float(max(rad))
        report[f"{name}_planner_time_median_s"] = float(
            np.median([r[f"{name}_planner_time_s"] for r in rows])
        )
        report[f"{name}_optimiser_time_median_s"] = float(
            np.median([r[f"{name}_optimiser_time_s"] for r in rows])
        )
        worst = [r[f"{name}_constraints"]["worst"] for r in rows]
        report[f"{name}_constraints"] = {
            "com_support_margin_m_min": float(min(w["com_support_margin_m"] for w in worst)),
            "com_error_m_max": float(max(w["com_error_m"] for w in worst)),
            "sole_tilt_rad_max": float(max(w["sole_tilt_rad"] for w in worst)),
            "sole_yaw_rad_max": float(max(w["sole_yaw_rad"] for w in worst)),
            "foothold_error_m_max": float(max(w["foothold_error_m"] for w in worst)),
            "leg_distance_m_min": float(min(w["leg_distance_m"] for w in worst)),
            "joint_limit_margin_rad_min": float(min(w["joint_limit_margin_rad"] for w in worst)),
            "violated_at_optimiser_tolerances": sorted(
                {
                    v
                    for r in rows
                    for v in r[f"{name}_constraints"]["violated_at_optimiser_tolerances"]
                }
            ),
        }
    planner_t = np.array([r["planner_step_time_s"] for r in rows])
    optimiser_t = np.array([r["optimiser_step_time_s"] for r in rows])
    cold_t = np.array([r["optimiser_cold_step_time_s"] for r in rows])
    margins = [report[f"{n}_constraints"] for n in ("swing", "weight_shift")]
    report.update(
        foothold_error_m_max=float(max(r["foothold_error_m"] for r in rows)),
        foothold_error_m_mean=float(np.mean([r["foothold_error_m"] for r in rows])),
        heading_error_deg_max=float(max(r["heading_error_deg"] for r in rows)),
        com_margin_m_min=float(min(m["com_support_margin_m_min"] for m in margins)),
        leg_distance_m_min=float(min(m["leg_distance_m_min"] for m in margins)),
        joint_limit_margin_rad_min=float(min(m["joint_limit_margin_rad_min"] for m in margins)),
        sole_tilt_rad_max=float(max(m["sole_tilt_rad_max"] for m in margins)),
        planted_foot_error_m_max=report["weight_shift_constraints"]["foothold_error_m_max"],
        swing_apex_m_min=float(min(r["swing_apex_m"] for r in rows)),
        phase_gap_rad_max=float(max(r["phase_gap_rad"] for r in rows)),
        planner_step_time_median_s=float(np.median(planner_t)),
        planner_step_time_max_s=float(np.max(planner_t)),
        optimiser_step_time_median_s=float(np.median(optimiser_t)),
        optimiser_cold_step_time_median_s=float(np.median(cold_t))
        if settings.cold_starts
        else None,
        speedup_median=float(np.median(optimiser_t / planner_t)),
        speedup_cold_median=float(np.median(cold_t / planner_t)) if settings.cold_starts else None,
        trials=len(rows),
        stances={s: sum(r["stance"] == s for r in rows) for s in ("left", "right")},
        n_via_points=planner.n_via,
        warnings=sorted({w for r in rows for w in r["warnings"]}),
        seeds={
            # The evaluated models' own demo and model seeds are in models[*]["learnt_with"].
            "demo_seed": settings.seed,
            "model_seed": settings.model_seed,
            "eval_seed": settings.eval_seed,
            "query_seeds": "numpy default_rng(eval_seed): per step 2 footholds in footholds_range",
        },
        settings=settings.to_dict(),
        models={
            kind: {
                "selected": m.metadata.get("selected", {}),
                "selection": m.metadata.get("selection", []),
                "graph": m.metadata.get("graph", {}),
                "learnt_with": m.metadata.get("settings"),
            }
            for kind, m in (
                ("swing", planner.swing_manifold),
                ("weight_shift", planner.weight_shift_manifold),
            )
        },
        planner={
            "n_via": planner.n_via,
            "clearance_m": planner.clearance,
            "n_anchors": planner.n_anchors,
            "swing_mode": planner.swing_mode,
            "phase_model": "chart" if planner.charts else "anchors",
        },
        bars=BARS,
        paper=PAPER_HUMANOID,
        steps=rows,
    )
    report["bars_met"] = {
        "swing_rmse_deg_mean": report["swing_rmse_deg_mean"] <= BARS["swing_rmse_deg_mean"],
        "weight_shift_rmse_deg_mean": report["weight_shift_rmse_deg_mean"]
        <= BARS["weight_shift_rmse_deg_mean"],
        "foothold_error_m_max": report["foothold_error_m_max"] <= BARS["foothold_error_m_max"],
        "com_margin_m_min": report["com_margin_m_min"] >= BARS["com_margin_m_min"],
        "speedup_median": report["speedup_median"] >= BARS["speedup_median"],
        "leg_distance": report["leg_distance_m_min"] >= LEG_DISTANCE_MIN - 1e-6,
        "joint_limits": report["joint_limit_margin_rad_min"] >= 0.0,
    }
    return report


#: The ``report_kind`` of a humanoid step evaluation's report.
HUMANOID_EVALUATION = "humanoid_step_evaluation"


def write_report(
    report: dict, paths: dict[str, np.ndarray], json_path: str | Path
) -> tuple[Path, Path]:
    """Write the report (JSON) and its ``.npz`` of planned paths beside it, as one set
    (:func:`drake_manifold.evaluation.protocol.write_report`, kind :data:`HUMANOID_EVALUATION`)."""
    return evaluation.write_report(
        report, paths, json_path, {"joint_names": list(JOINT_NAMES)}, kind=HUMANOID_EVALUATION
    )


def run(
    settings: HumanoidSettings | None = None,
    planner: StepPlanner | None = None,
    trials: int | None = None,
    json_path: str | Path | None = None,
    show_progress: bool = True,
) -> dict:
    """Evaluate the default (shipped) planner or a given one; optionally write the report."""
    settings = settings or HumanoidSettings()
    if planner is None:
        planner = StepPlanner.default(**planner_options(settings))
    report, paths = evaluate(planner, settings, trials=trials, show_progress=show_progress)
    if json_path is not None:
        write_report(report, paths, json_path)
    return report
