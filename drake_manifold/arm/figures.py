"""The arm experiment's figures: analogues of the paper's Fig. 1 and Fig. 2 (PNG)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from drake_manifold.arm.experiment import ArmSettings, generate_demos, learn
from drake_manifold.evaluation.bars import PAPER_ARM
from drake_manifold.evaluation.protocol import load_report
from drake_manifold.planning.manifold import SkillManifold
from drake_manifold.skills.demos import DemoSet
from drake_manifold.visualization import figures as viz

#: What Fig. 2 needs of a report and of its planned paths.
ARM_REPORT_KEYS = (("interp_rmse_mean", "extrap_rmse_mean"), ("interp_paths", "extrap_paths"))


def draw_fig1(out: Path, demos: DemoSet, manifold: SkillManifold, settings: ArmSettings) -> Path:
    """Task-space samples, neighbourhood graph, joint-space manifold, learnt tangent field."""
    fig = viz.draw_manifold_figure(
        demos, manifold, "Learning the optimality manifold of a 3-link arm (cf. paper Fig. 1)"
    )
    return viz.save_figure(fig, out / "fig1_arm_manifold.png")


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
    return viz.save_figure(fig, out / "fig2_arm_evaluation.png")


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
    """Draw Fig. 1 (and Fig. 2 when a report is given or found), computing what is missing."""
    out = Path(out)
    if report is None and report_path is not None:
        # Read (and check) before any work: a wrong report must not leave Fig. 1 behind.
        report, paths = load_report(report_path, *ARM_REPORT_KEYS, what="arm evaluation report")
    if demos is None:
        demos = generate_demos(settings, show_progress=show_progress)
    if manifold is None:
        manifold = (
            SkillManifold.load(manifold_path, "three_link_arm")
            if manifold_path
            else learn(demos, settings)[0]
        )
    written = [draw_fig1(out, demos, manifold, settings)]
    if report is not None and paths is not None:
        written.append(draw_fig2(out, demos, report, paths, settings))
    return written
