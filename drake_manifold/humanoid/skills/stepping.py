"""Optimal quasi-static stepping demos of the KHR-1HV (the paper's section 4 training data).

Each random step (left stance: the right foot steps) has two phases, each a smooth
task-space path (:func:`~drake_manifold.humanoid.skills.task_space.step_goal_paths`) solved pose by
pose, warm-started along the path:

1. **Weight shift** (:class:`~drake_manifold.humanoid.skills.programs.WeightShiftSkill`): both soles
   down, the right sole at the start foothold ``(dx0, dy0)``; ``s`` goes 0 -> 1 along
   ``smoothstep``: the CoM moves from the right sole's centre onto the left sole's.
2. **Swing** (:class:`~drake_manifold.humanoid.skills.programs.SwingSkill`): the right sole moves
   from the start foothold ``(dx0, dy0, psi0)`` to the goal foothold ``(dx1, dy1, psi1)``,
   horizontally and in yaw along ``smoothstep`` and lifted on the arc ``z = apex sin(pi t)``
   (apex 2.2 cm, so the foot clears the ground by at least 1.5 cm).

The last weight-shift pose and the first swing pose solve the same program with the same
goal, so the phases meet (checked and reported as ``phase_continuity_rad``). Right-stance
demos follow by the model's mirror symmetry: :func:`mirror_demo_set`.

Footholds are drawn uniformly (seeded ``numpy`` Generator) in the region of support
(:data:`~drake_manifold.humanoid.skills.task_space.SWING_REGION_LEFT`): the start and the goal
foothold of a step independently, position and yaw.

Every phase is an independent job (a deterministic warm-start chain from the nominal
crouch), run in this process, with joblib (``workers``) or on a Dask cluster
(``dask_scheduler``): the results are the same whatever runs them.
"""

from __future__ import annotations

import os
import uuid
import warnings
from functools import partial
from pathlib import Path

import numpy as np

from drake_manifold.errors import DataFileError, InputError
from drake_manifold.humanoid.robot.model import mirror_pose
from drake_manifold.humanoid.skills.programs import (
    SwingSkill,
    WeightShiftSkill,
    constraint_violations,
)
from drake_manifold.humanoid.skills.task_space import (
    DEMO_STEPS,
    DEMO_VIA_POINTS,
    MIN_CLEARANCE,
    PHASES,
    SWING_APEX,
    SWING_REGION_LEFT,
    TASK_NAMES,
    foothold_region,
    mirror_task,
    step_goal_paths,
)
from drake_manifold.io.files import verify_file_set, write_file_set, write_json
from drake_manifold.skills.demos import (
    DemoSet,
    cached_skill,
    collect_demo_set,
    solve_goal_path,
    solve_goal_paths,
)
from drake_manifold.skills.skill import OptimalPose
from drake_manifold.utils.validation import check_seed

#: The manifest that :func:`write_step_demos` writes last into a demo folder.
DEMOS_MANIFEST = "demos_manifest.json"
#: What identifies one generation run in demo files without a run id (older files).
_RUN_KEYS = ("generator", "n_steps", "seed", "n_via", "swing_apex_m", "footholds")
_SKILLS = {"swing": SwingSkill, "weight_shift": WeightShiftSkill}


#: The chance that a demo foothold's coordinate is drawn on one of the box's two faces
#: instead of inside (each face half of it): the chart's error is largest near the demos'
#: boundary, and uniform draws leave the box's edges and corners sparse.
FACE_FRACTION = 0.5


def sample_footholds(n_steps: int, rng: np.random.Generator) -> np.ndarray:
    """Start and goal footholds of ``n_steps`` steps, shape ``(n_steps, 2, 3)``: ``[i, 0]`` the
    start and ``[i, 1]`` the goal ``(dx, dy, psi)`` (m, m, rad) of the right sole in the
    left-sole frame, in the swing region's footholds box: each coordinate uniform, except
    that with probability :data:`FACE_FRACTION` it is the box's lower or upper bound. At most
    two coordinates of a foothold lie on faces (one of three drawn there is drawn inside
    again), so no two footholds coincide: the charts' Hermite systems need distinct demos."""
    box = foothold_region(SWING_REGION_LEFT)
    shape = (n_steps, 2, 3)
    values = rng.uniform(box.lower, box.upper, size=shape)
    on_face = rng.uniform(size=shape) < FACE_FRACTION
    face = np.where(rng.uniform(size=shape) < 0.5, box.lower, box.upper)
    inside_again = rng.integers(0, 3, size=shape[:2])
    corner = on_face.all(axis=-1)
    on_face[corner, inside_again[corner]] = False
    return np.where(on_face, face, values)


def demo_goals(demos: DemoSet) -> np.ndarray:
    """The goal of each stored pose of a set made by :func:`generate_step_demos`, ``(N, 4)``
    (left stance), rebuilt from the footholds in its metadata; failed solves skipped."""
    meta = demos.metadata
    paths = step_goal_paths(meta["footholds"], meta["n_via"], meta["swing_apex_m"])
    failed = {(f["trajectory"], f["index"]) for f in demos.failures}
    goals = [
        goal
        for step, path in enumerate(paths[meta["phase"]])
        for index, goal in enumerate(path)
        if (step, index) not in failed
    ]
    return np.asarray(goals).reshape(-1, 4)


# --- workers -------------------------------------------------------------------------------
def phase_skill_factory(kind: str, stance: str = "left"):
    """Picklable factory of a phase's skill, for :func:`~drake_manifold.solve_goal_paths`."""
    return partial(_SKILLS[kind], stance)


def solve_phase(kind: str, goals: np.ndarray, stance: str = "left") -> list[OptimalPose]:
    """Solve one phase's goal path ``(n, 4)``: a cold start (nominal crouch) at the first via
    point, then each via point warm-started from the previous solution. Failures stay in
    the list."""
    return solve_goal_path(cached_skill(phase_skill_factory(kind, stance)), goals)


# --- the demos -------------------------------------------------------------------------------
def generate_step_demos(
    n_steps: int = DEMO_STEPS,
    seed: int = 0,
    n_via: int = DEMO_VIA_POINTS,
    workers: int = 1,
    dask_scheduler=None,
    progress: bool = True,  # noqa: A002 - the documented keyword
    apex: float = SWING_APEX,
) -> dict[str, DemoSet]:
    """Optimal stepping demos: ``{"swing": DemoSet, "weight_shift": DemoSet}`` (left stance).

    ``n_steps`` random steps (footholds from ``numpy.random.default_rng(seed)``), each a
    weight-shift and a swing phase of ``n_via`` via points; ``trajectory`` in each set is the
    step index. ``workers`` > 1 runs the phases with joblib; ``dask_scheduler`` (an address
    such as ``"tcp://host:8786"`` or a ``distributed.Client``) on a Dask cluster instead.
    The poses do not depend on either. ``progress`` shows a progress bar.

    Metadata of each set: the generation settings, footholds, solver statistics (median
    solve time per pose, cold and warm; median optimiser time per phase; success rates)
    and ``phase_continuity_rad``, the largest joint difference between each step's last
    weight-shift pose and its first swing pose.
    """
    if n_steps < 1 or n_via < 2:
        raise InputError(f"need n_steps >= 1 and n_via >= 2, got {n_steps}, {n_via}")
    if not MIN_CLEARANCE <= apex <= SWING_REGION_LEFT.upper[2]:
        raise InputError(
            f"apex {apex} m must be in [{MIN_CLEARANCE}, {SWING_REGION_LEFT.upper[2]}]"
        )
    check_seed(seed)
    footholds = sample_footholds(n_steps, np.random.default_rng(seed))
    goal_paths = step_goal_paths(footholds, n_via, apex)
    jobs = [(kind, goal_paths[kind][i]) for i in range(n_steps) for kind in PHASES]
    results = solve_goal_paths(
        [phase_skill_factory(kind) for kind, _ in jobs],
        [goals for _, goals in jobs],
        workers=workers,
        dask_scheduler=dask_scheduler,
        desc="stepping demos",
        show_progress=progress,
    )
    by_kind = {kind: results[k :: len(PHASES)] for k, kind in enumerate(PHASES)}

    settings = {
        "generator": "drake_manifold.humanoid.skills.stepping.generate_step_demos",
        "n_steps": n_steps,
        "seed": seed,
        "n_via": n_via,
        "swing_apex_m": apex,
        "footholds": footholds.tolist(),
        "stance": "left",
        "right_stance": "mirror_demo_set (mirror symmetry)",
        # Ties the phases of one run together: readers refuse a mix of two runs.
        "run_id": uuid.uuid4().hex,
    }
    stats = {kind: _statistics(paths) for kind, paths in by_kind.items()}
    all_paths = [p for paths in by_kind.values() for p in paths]
    stats["all"] = _statistics(all_paths)
    continuity = phase_continuity(by_kind["weight_shift"], by_kind["swing"])
    sets = {}
    for kind in ("swing", "weight_shift"):
        meta = {
            **settings,
            "phase": kind,
            "solver_statistics": stats[kind],
            "solver_statistics_all_phases": stats["all"],
            "phase_continuity_rad": continuity,
        }
        sets[kind] = collect_demo_set(
            by_kind[kind], cached_skill(phase_skill_factory(kind)), meta, list(range(n_steps))
        )
        if sets[kind].failures:
            first = sets[kind].failures[0]
            warnings.warn(
                f"{kind}: {len(sets[kind].failures)} of {n_steps * n_via} solves failed "
                f"(kept in DemoSet.failures); first: goal {first['goal']}: {first['status']}",
                stacklevel=2,
            )
    return sets


def _statistics(paths: list[list[OptimalPose]]) -> dict:
    times = np.array([r.solve_time_s for p in paths for r in p])
    cold = np.array([p[0].solve_time_s for p in paths])
    warm = np.array([r.solve_time_s for p in paths for r in p[1:]])
    per_phase = np.array([sum(r.solve_time_s for r in p) for p in paths])
    ok = np.array([r.success for p in paths for r in p])
    solvers = [r.solver for p in paths for r in p if r.success]
    return {
        "poses": int(ok.size),
        "successes": int(ok.sum()),
        "success_rate": float(ok.mean()),
        "median_solve_time_per_pose_s": float(np.median(times)),
        "median_cold_start_solve_time_s": float(np.median(cold)),
        "median_warm_start_solve_time_s": float(np.median(warm)) if warm.size else float("nan"),
        "median_time_per_phase_s": float(np.median(per_phase)),
        "ipopt_fallbacks": int(sum(s == "ipopt" for s in solvers)),
        "max_constraint_violation": float(max(r.constraint_violation for p in paths for r in p)),
    }


def phase_continuity(
    weight_shift_paths: list[list[OptimalPose]], swing_paths: list[list[OptimalPose]]
) -> float:
    """Largest ``max |q_ws_end - q_swing_start|`` (rad) over the steps (NaN if none solved)."""
    gaps = [
        float(np.max(np.abs(ws[-1].q - sw[0].q)))
        for ws, sw in zip(weight_shift_paths, swing_paths, strict=True)
        if ws[-1].success and sw[0].success
    ]
    return max(gaps) if gaps else float("nan")


def mirror_demo_set(demos: DemoSet) -> DemoSet:
    """The right-stance demo set of a left-stance one (or back): poses mirrored with
    :func:`~drake_manifold.humanoid.robot.model.mirror_pose`, task values and failure goals with
    y -> -y and yaw -> -yaw. Exact, by the model's mirror symmetry."""
    kind = demos.metadata.get("phase")
    if kind not in _SKILLS:
        raise InputError(f"demo set has no known phase in its metadata: {kind!r}")
    x = mirror_task(demos.x, kind)
    failures = [{**f, "goal": mirror_task(f["goal"], kind).tolist()} for f in demos.failures]
    stance = demos.metadata.get("stance", "left")
    meta = {**demos.metadata, "stance": "right" if stance == "left" else "left"}
    meta["mirrored_from"] = stance
    for key in ("skill",):
        if key in meta:
            meta[key] = str(meta[key]).replace(f"_{stance}_stance", f"_{meta['stance']}_stance")
    return DemoSet(
        mirror_pose(demos.q), x, demos.trajectory.copy(), failures, meta, demos.solve_time_s
    )


def check_demo_constraints(
    demos: DemoSet, goals: np.ndarray | None = None, stance: str | None = None
) -> dict:
    """Re-check every pose of a demo set against every constraint of its skill.

    ``goals`` ``(N, 4)``: the goal of each pose (default: :func:`demo_goals` when the
    metadata has the footholds, else the poses' own task values ``x``). ``stance`` defaults
    to the set's metadata. Returns the worst margins over the set and the violated
    constraints' names.
    """
    kind = demos.metadata.get("phase")
    if kind not in _SKILLS:
        raise InputError(f"demo set has no known phase in its metadata: {kind!r}")
    stance = stance or demos.metadata.get("stance", "left")
    if goals is None:
        if "footholds" in demos.metadata and stance == "left":
            goals = demo_goals(demos)
        else:
            goals = demos.x
    skill = cached_skill(phase_skill_factory(kind, stance))
    worst: dict[str, float] = {}
    violated: set[str] = set()
    for q, x in zip(demos.q, goals, strict=True):
        margins = skill.check_constraints(q, x)
        violated.update(constraint_violations(margins)[1])
        for key, value in margins.items():
            lower_is_worse = (
                key.endswith("margin_m") or key.endswith("margin_rad") or (key == "leg_distance_m")
            )
            if key not in worst:
                worst[key] = value
            else:
                worst[key] = min(worst[key], value) if lower_is_worse else max(worst[key], value)
    return {"worst": worst, "violated": sorted(violated)}


def write_step_demos(out_dir: str | os.PathLike, **kwargs) -> dict:
    """Generate the demos (keyword arguments of :func:`generate_step_demos`) and write
    ``swing.npz``, ``weight_shift.npz`` (left stance, :class:`DemoSet` files) and
    ``summary.json`` to ``out_dir`` as one set (:func:`~drake_manifold.io.files.write_file_set`,
    manifest :data:`DEMOS_MANIFEST` last). Returns the summary."""
    out = Path(out_dir)
    sets = generate_step_demos(**kwargs)
    run_id = sets["swing"].metadata["run_id"]
    summary = {"files": {}, "run_id": run_id, "phase_continuity_rad": None}
    writers = {}
    for kind, demos in sets.items():
        writers[f"{kind}.npz"] = demos.save
        summary["files"][kind] = str(out / f"{kind}.npz")
        summary[kind] = {**demos.summary(), **demos.metadata["solver_statistics"]}
        summary["phase_continuity_rad"] = demos.metadata["phase_continuity_rad"]
    summary["all_phases"] = sets["swing"].metadata["solver_statistics_all_phases"]
    writers["summary.json"] = partial(_write_summary, summary)
    write_file_set(out, writers, DEMOS_MANIFEST, run_id, "humanoid stepping demos")
    return summary


def _write_summary(summary: dict, path: Path) -> Path:
    return write_json(path, summary)


def load_step_demos(folder: str | os.PathLike) -> dict[str, DemoSet]:
    """Read the ``swing.npz`` and ``weight_shift.npz`` of a folder written by
    :func:`write_step_demos`: ``{"swing": DemoSet, "weight_shift": DemoSet}``.

    Raises :class:`DataFileError` naming the file when a file holds another phase or other
    data (e.g. arm demos), when the folder's manifest does not list these exact files (an
    interrupted write), or when the two files come from different generation runs.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise DataFileError(f"{folder}: no such demo folder")
    names = {kind: f"{kind}.npz" for kind in ("swing", "weight_shift")}
    verify_file_set(folder, DEMOS_MANIFEST, list(names.values()))
    sets = {kind: DemoSet.load(folder / name) for kind, name in names.items()}
    for kind, demos in sets.items():
        check_phase(demos, kind, folder / names[kind])
    check_one_run(sets["swing"], sets["weight_shift"], folder)
    return sets


def check_phase(demos: DemoSet, kind: str, source: str | os.PathLike = "demo set") -> None:
    """Raise :class:`DataFileError` naming ``source`` unless ``demos`` are demos of the
    humanoid's ``kind`` phase (their metadata's ``phase``, joint count and task coordinates:
    files from before the yaw joined the task are refused with what to do)."""
    phase = demos.metadata.get("phase")
    if phase != kind or demos.joint_dim != 19:
        raise DataFileError(
            f"{source}: holds demos of skill {demos.metadata.get('skill')!r} (phase {phase!r}, "
            f"{demos.joint_dim} joints), not of the KHR-1HV {kind!r} phase"
        )
    if demos.task_dim != len(TASK_NAMES[kind]):
        raise DataFileError(
            f"{source}: holds {kind} demos with {demos.task_dim} task coordinates, made before "
            f"the sole's yaw joined the task ({', '.join(TASK_NAMES[kind])}); regenerate them "
            "with 'drake-manifold humanoid demos'"
        )


def check_one_run(swing: DemoSet, weight_shift: DemoSet, source: str | os.PathLike) -> None:
    """Raise :class:`DataFileError` unless both phases come from one generation run (same
    run id; for files without one, the same generation settings and footholds)."""
    a, b = swing.metadata, weight_shift.metadata
    keys = ("run_id",) if "run_id" in a or "run_id" in b else _RUN_KEYS
    differ = [k for k in keys if a.get(k) != b.get(k)]
    if differ:
        raise DataFileError(
            f"{source}: swing and weight-shift demos come from different generation runs "
            f"({', '.join(differ)} differ); regenerate both with 'humanoid demos'"
        )
