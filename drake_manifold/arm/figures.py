"""The arm experiment's figures: analogues of the paper's Fig. 1 and Fig. 2 (PNG)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from drake_manifold.arm.experiment import ArmSettings, generate_demos, learn
from drake_manifold.evaluation.bars import PAPER_ARM
from drake_manifold.evaluation.protocol import SKILL_EVALUATION, load_report
from drake_manifold.planning.manifold import SkillManifold
from drake_manifold.skills.demos import DemoSet
from drake_manifold.visualization import figures as viz

#: The skill whose reports and manifolds the arm's figures draw (not a creased variant).
ARM_SKILL = "three_link_arm"
#: The files the arm's figures are written to, in their output folder.
ARM_FIGURE_FILES = {"fig1": "fig1_arm_manifold.png", "fig2": "fig2_arm_evaluation.png"}
#: What Fig. 2 needs of a report and of its planned paths.
ARM_REPORT_KEYS = (("interp_rmse_mean", "extrap_rmse_mean"), ("interp_paths", "extrap_paths"))


def draw_fig1(out: Path, demos: DemoSet, manifold: SkillManifold, settings: ArmSettings) -> Path:
    """Task-space samples, neighbourhood graph, joint-space manifold, learnt tangent field."""
    fig = viz.draw_manifold_figure(
        demos, manifold, "Learning the optimality manifold of a 3-link arm (cf. paper Fig. 1)"
    )
    return viz.save_figure(fig, out / ARM_FIGURE_FILES["fig1"])


def draw_fig2(
    out: Path, demos: DemoSet, report: dict, paths: dict[str, np.ndarray], settings: ArmSettings
) -> Path:
    """Sample interpolation/extrapolation paths in task space, RMSE bars (the paper's
    figures marked), time bars."""
    fig = viz.draw_evaluation_figure(
        report,
        paths,
        settings.skill(),
        grid_x=demos.x,
        reference={
            "interp": PAPER_ARM["interp_rmse_mean"],
            "extrap": PAPER_ARM["extrap_rmse_mean"],
        },
        title="3-link arm: geodesic paths on the learnt manifold vs the optimiser (cf. Fig. 2)",
    )
    return viz.save_figure(fig, out / ARM_FIGURE_FILES["fig2"])


def draw_arm_figures(
    out: Path,
    settings: ArmSettings,
    manifold: SkillManifold | None = None,
    demos: DemoSet | None = None,
    report: dict | None = None,
    paths: dict[str, np.ndarray] | None = None,
    manifold_path: Path | None = None,
    report_path: Path | None = None,
    show_progress: bool = True,
) -> list[Path]:
    """Draw Fig. 1 (and Fig. 2 when a report is given or found), computing what is missing.

    Every file given (``manifold_path``, ``report_path`` and its paths) is read and checked
    to be the plain arm's (:data:`ARM_SKILL`; 3 joints) before anything is computed or
    drawn: a :class:`DataFileError` names the file otherwise.
    """
    out = Path(out)
    if report is None and report_path is not None:
        report, paths = load_arm_report(report_path)
    if manifold is None and manifold_path:
        manifold = SkillManifold.load(manifold_path, ARM_SKILL)
    if demos is None:
        demos = generate_demos(settings, show_progress=show_progress)
    if manifold is None:
        manifold = learn(demos, settings)[0]
    written = [draw_fig1(out, demos, manifold, settings)]
    if report is not None and paths is not None:
        written.append(draw_fig2(out, demos, report, paths, settings))
    return written


def load_arm_report(report_path: Path) -> tuple[dict, dict[str, np.ndarray]]:
    """An ``arm evaluate`` report and its paths, refused (:class:`DataFileError`) unless it
    is one set, of the plain arm, with what Fig. 2 draws."""
    return load_report(
        report_path,
        *ARM_REPORT_KEYS,
        what="arm evaluation report",
        kind=SKILL_EVALUATION,
        skill=ARM_SKILL,
        joint_dim=3,
    )
