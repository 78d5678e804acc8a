"""The optimiser's sensitivities ``dq*/dx`` at the shipped KHR-1HV demos (docs/DESIGN.md §13.2).

Each left-stance demo pose ``q_i = q*(x_i)`` of a phase gets the derivative of the phase
program's optimum with respect to its goal, ``dq*/dx`` ``(19, 4)`` (rad per task unit: per
metre for the sole and foothold coordinates, per radian of yaw, per unit of the weight-shift
fraction ``s``), by :func:`~drake_manifold.learning.sensitivities.demo_sensitivities`: ``2 d = 8``
warm-started solves per demo at ``x_i ± h_k e_k``, central differences. The step ``h_k`` is
per task axis (:data:`DIFFERENCE_STEPS`): 0.1 mm on the metric axes, ``2e-3`` rad on the yaw
(0.1 mm at the sole's toe) and ``2e-3`` on ``s`` (0.1 mm at the planner's 5 cm per unit of
``s``), where the solver's noise and the truncation error balance.

Central differences are the derivative only where the program's active set is the same on
both sides of ``x_i``. Every solve's active set is recorded and compared with the demo's
own, and the one-sided differences ``(q(x + h) - q_i) / h`` and ``(q_i - q(x - h)) / h`` are
compared (their difference is ``h q''`` where the optimum is smooth, of the order of the
derivative itself at a kink): :attr:`PhaseSensitivities.asymmetry`.

Files: one ``.npz`` per phase (:meth:`PhaseSensitivities.save`, kind
:data:`SENSITIVITY_KIND`), shipped beside the demos (:data:`DEFAULT_SENSITIVITY_FILES`),
tied to their demo set by a hash of its poses and task values; :func:`write_sensitivities`
regenerates both (``drake-manifold humanoid sensitivities``).
"""

from __future__ import annotations

import hashlib
import os
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drake_manifold.errors import DataFileError, InputError, as_array
from drake_manifold.humanoid.skills.task_space import PHASES
from drake_manifold.io.files import (
    load_npz,
    report_header,
    require_arrays,
    save_npz,
)
from drake_manifold.learning.sensitivities import demo_sensitivities
from drake_manifold.skills.demos import DemoSet
from drake_manifold.skills.skill import OptimalPose

__all__ = [
    "DIFFERENCE_STEPS",
    "SENSITIVITY_KIND",
    "PhaseSensitivities",
    "demos_fingerprint",
    "load_sensitivities",
    "phase_sensitivities",
]

SENSITIVITY_KIND = "demo_sensitivities"
#: Format 2: four task axes (the sole's yaw added); format 1 files (three axes) are refused.
SENSITIVITY_VERSION = 2
#: Central-difference step per task axis (task units). Measured on the shipped demos: on
#: the swing, the truncation error is ~0.03 (rad/m) at 1 mm and ~3e-4 at 0.1 mm, the
#: solver's noise ~1e-3 at 0.05 mm; on the weight shift's ``s`` the noise is ~3e-4
#: (rad per unit s) at a step of 3e-4 and below 2e-5 from 1e-3 to 3e-3.
#: The yaw's step moves the sole's toe (5 cm from its centre) by 0.1 mm, as on the metric axes.
DIFFERENCE_STEPS = {
    "swing": (1e-4, 1e-4, 1e-4, 2e-3),
    "weight_shift": (1e-4, 1e-4, 2e-3, 2e-3),
}
#: A demo's differences count as inconsistent (a kink: the active set changes within
#: ``±h``) when the one-sided differences of an axis differ by more than this fraction of
#: that axis's largest sensitivity entry.
KINK_FRACTION = 0.05
_JOINTS, _TASK = 19, 4


def demos_fingerprint(demos: DemoSet) -> str:
    """SHA-256 of a demo set's poses and task values (float64 bytes): which demos a
    sensitivity file belongs to."""
    digest = hashlib.sha256()
    for array in (demos.q, demos.x):
        digest.update(np.ascontiguousarray(array, dtype=np.float64).tobytes())
    return digest.hexdigest()


@dataclass
class PhaseSensitivities:
    """``dq*/dx`` at every demo of one phase (left stance).

    ``kind``: ``"swing"`` or ``"weight_shift"``; ``G`` ``(N, 19, 4)``: rad per task unit;
    ``asymmetry`` ``(N, 4)``: per demo and task axis, the largest joint difference between
    the forward and the backward one-sided difference (rad per task unit; ``h |q''|``
    where the optimum is smooth; NaN where one side failed and the difference is
    one-sided); ``metadata``: settings, checks, solver statistics and
    software versions (JSON-ready), ``demos_sha256`` the :func:`demos_fingerprint` of the
    demos they were computed at.
    """

    kind: str
    G: np.ndarray
    asymmetry: np.ndarray
    metadata: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.kind not in PHASES:
            raise InputError(f"phase must be one of {PHASES}, got {self.kind!r}")
        self.G = as_array(self.G, "sensitivities G", (None, _JOINTS, _TASK))
        # NaN marks a one-sided difference (one side of the step failed): allowed here.
        self.asymmetry = np.asarray(self.asymmetry, dtype=float)
        if self.asymmetry.shape != (len(self.G), _TASK):
            raise InputError(
                f"asymmetry must have shape ({len(self.G)}, {_TASK}), got {self.asymmetry.shape}"
            )

    def __len__(self) -> int:
        return len(self.G)

    def check_demos(self, demos: DemoSet, source: str | os.PathLike = "sensitivities") -> None:
        """Raise :class:`DataFileError` naming ``source`` unless these are the sensitivities
        of exactly ``demos`` (same count and shapes, same fingerprint)."""
        if self.G.shape != (len(demos), demos.joint_dim, demos.task_dim):
            raise DataFileError(
                f"{source}: sensitivities of shape {self.G.shape} do not fit {len(demos)} demos "
                f"of {demos.joint_dim} joints and {demos.task_dim} task coordinates"
            )
        expected = self.metadata.get("demos_sha256")
        if expected != demos_fingerprint(demos):
            raise DataFileError(
                f"{source}: computed at other demos than these (demo fingerprint "
                f"{str(expected)[:12]}..., these demos {demos_fingerprint(demos)[:12]}...); "
                "regenerate them with 'drake-manifold humanoid sensitivities'"
            )

    def save(self, path: str | os.PathLike) -> Path:
        """One ``.npz`` (arrays, metadata JSON, format version), written atomically."""
        return save_npz(
            path,
            SENSITIVITY_KIND,
            SENSITIVITY_VERSION,
            {"G": self.G, "asymmetry": self.asymmetry},
            {"phase": self.kind, "metadata": self.metadata},
        )


def load_sensitivities(
    path: str | os.PathLike, kind: str, demos: DemoSet | None = None
) -> PhaseSensitivities:
    """Read a file written by :meth:`PhaseSensitivities.save`; with ``demos``, check that it
    belongs to them (:meth:`PhaseSensitivities.check_demos`). Raises
    :class:`DataFileError` naming the file for another kind of file, another phase, a newer
    format, wrong shapes, non-finite values or other demos."""
    if kind not in PHASES:
        raise InputError(f"phase must be one of {PHASES}, got {kind!r}")
    arrays, meta = load_npz(path, SENSITIVITY_KIND, SENSITIVITY_VERSION)
    if meta.get("format_version") != SENSITIVITY_VERSION:
        raise DataFileError(
            f"{path}: sensitivities of format {meta.get('format_version')}, made for the "
            "3-D stepping tasks before the sole's yaw joined them; regenerate them with "
            "'drake-manifold humanoid sensitivities'"
        )
    require_arrays(path, arrays, ["G", "asymmetry"])
    if meta.get("phase") != kind:
        raise DataFileError(
            f"{path}: holds sensitivities of the {meta.get('phase')!r} phase, not of {kind!r}"
        )
    try:
        out = PhaseSensitivities(kind, arrays["G"], arrays["asymmetry"], meta.get("metadata", {}))
    except InputError as exc:
        raise DataFileError(f"{path}: inconsistent sensitivity file ({exc})") from exc
    if demos is not None:
        out.check_demos(demos, path)
    return out


# --- computing them --------------------------------------------------------------------
class _Recorder:
    """The phase skill, keeping every solve it makes (``poses``) and the first one at each
    goal (``by_goal``, keyed by the goal's bytes)."""

    def __init__(self, skill, steps: np.ndarray):
        self.skill, self.name = skill, skill.name
        self.offsets = np.diag(steps)  # the same arithmetic as demo_sensitivities' steps
        self.poses: list[OptimalPose] = []
        self.by_goal: dict[bytes, OptimalPose] = {}

    def solve(
        self, x: np.ndarray, q_init: np.ndarray | None = None, *, precise: bool = False
    ) -> OptimalPose:
        x = np.asarray(x, dtype=float)
        pose = self.skill.solve(x, q_init, precise=precise)
        self.poses.append(pose)
        self.by_goal.setdefault(x.tobytes(), pose)
        return pose

    def ends(self, x: np.ndarray, k: int) -> list[OptimalPose | None]:
        """The solves at ``x ± h_k e_k``, ``None`` where none was made."""
        return [self.by_goal.get((x + sign * self.offsets[k]).tobytes()) for sign in (1, -1)]


def phase_sensitivities(
    kind: str,
    demos: DemoSet,
    steps: tuple[float, ...] | None = None,
    show_progress: bool = False,
) -> PhaseSensitivities:
    """``dq*/dx`` at every left-stance demo of phase ``kind`` (8 warm-started solves per demo,
    :func:`~drake_manifold.learning.sensitivities.demo_sensitivities`), with the active-set
    and one-sided-difference checks of the module docstring in the metadata. ``steps``: per
    task axis (default :data:`DIFFERENCE_STEPS`). Warns when a demo's differences are
    inconsistent; raises :class:`~drake_manifold.errors.OptimiserFailure` naming the goal
    when a solve fails."""
    # The Drake programs are imported here only: loading the files needs none of them.
    from drake_manifold.humanoid.skills.programs import SwingSkill, WeightShiftSkill
    from drake_manifold.humanoid.skills.stepping import check_phase

    check_phase(demos, kind, f"the {kind} demos")
    if demos.metadata.get("stance", "left") != "left":
        raise InputError(f"the {kind} demos must be left-stance demos (mirror them back)")
    h = np.asarray(steps if steps is not None else DIFFERENCE_STEPS[kind], dtype=float)
    if h.shape != (_TASK,) or not np.all(np.isfinite(h)) or np.any(h <= 0):
        raise InputError(f"steps must be {_TASK} positive numbers, got {steps!r}")
    skill = {"swing": SwingSkill, "weight_shift": WeightShiftSkill}[kind]("left")
    recorder = _Recorder(skill, h)
    start = time.perf_counter()
    # Differences: the recorded solves are the consistency checks below.
    G = demo_sensitivities(
        recorder, demos, step=h, show_progress=show_progress, method="differences"
    )
    elapsed = time.perf_counter() - start
    ends = [[recorder.ends(demos.x[i], k) for k in range(_TASK)] for i in range(len(demos))]
    asymmetry = np.full((len(demos), _TASK), np.nan)  # NaN: a one-sided difference only
    for i, axes in enumerate(ends):
        for k, (up, down) in enumerate(axes):
            if up is not None and down is not None and up.success and down.success:
                forward = (up.q - demos.q[i]) / h[k]
                backward = (demos.q[i] - down.q) / h[k]
                asymmetry[i, k] = np.max(np.abs(forward - backward))
    checks = _consistency(skill, demos, ends, recorder.poses, G, asymmetry)
    if checks["inconsistent_demos"]:
        warnings.warn(
            f"{kind}: {checks['inconsistent_demos']} demos have one-sided differences that "
            "disagree (an active-set change within the step?): see the metadata's checks",
            stacklevel=2,
        )
    times = np.array([p.solver_time_s for p in recorder.poses])
    metadata = {
        **report_header(),
        "generator": "drake_manifold.humanoid.skills.sensitivities.phase_sensitivities",
        "method": "central differences of the optimiser, 2 d warm-started solves per demo "
        "(drake_manifold.learning.sensitivities.demo_sensitivities)",
        "phase": kind,
        "skill": skill.name,
        "stance": "left",
        "units": "rad per task unit (m for the sole and foothold coordinates, 1 for s)",
        "task_names": list(skill.task_names),
        "difference_steps": h.tolist(),
        "n_demos": len(demos),
        "demos_sha256": demos_fingerprint(demos),
        "demos_run_id": demos.metadata.get("run_id"),
        "checks": checks,
        "solver_statistics": {
            "solves": len(recorder.poses),
            "ipopt_fallbacks": int(sum(p.solver == "ipopt" for p in recorder.poses)),
            "median_solver_time_s": float(np.median(times)),
            "wall_time_s": elapsed,
        },
    }
    return PhaseSensitivities(kind, G, asymmetry, metadata)


def _consistency(skill, demos: DemoSet, ends, poses: list[OptimalPose], G, asymmetry) -> dict:
    """The checks of the module docstring, JSON-ready: active sets at the demos and at
    every successful ``±h`` solve (``ends[i][k]``), and the one-sided differences'
    disagreement relative to each axis's largest sensitivity (NaN where one side failed
    and the difference was one-sided: counted apart)."""
    own = [skill.kkt(skill.program_values(q))["active_set"] for q in demos.q]
    changed = [
        i
        for i, axes in enumerate(ends)
        if any(
            p is not None and p.success and p.details["active_set"] != own[i]
            for pair in axes
            for p in pair
        )
    ]
    seen = [n for s in own for n in s] + [n for p in poses for n in p.details["active_set"]]
    names = sorted(set(seen))
    scale = np.max(np.abs(G), axis=1)  # (N, 3): largest entry per axis
    relative = asymmetry / np.where(scale > 0, scale, 1.0)
    one_sided = ~np.isfinite(relative)
    relative = np.where(one_sided, 0.0, relative)
    bad = np.flatnonzero(np.any(relative > KINK_FRACTION, axis=1))
    return {
        "one_sided_differences": int(one_sided.sum()),
        "demos_with_active_inequalities": int(sum(bool(s) for s in own)),
        "demos_whose_active_set_changes_within_the_step": len(changed),
        "active_set_changes_at": changed[:20],
        "active_inequalities_seen": names,
        "asymmetry_relative_max": float(relative.max()),
        "asymmetry_relative_median": float(np.median(relative)),
        "asymmetry_max_per_axis": np.where(one_sided, 0.0, asymmetry).max(axis=0).tolist(),
        "kink_fraction": KINK_FRACTION,
        "inconsistent_demos": int(len(bad)),
        "inconsistent_at": bad[:20].tolist(),
    }
