"""The arm experiment's figures: analogues of the paper's Fig. 1 and Fig. 2 (PNG)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from drake_manifold import viz
from drake_manifold.arm.experiment import PAPER_ARM, ArmSettings, generate_demos, learn
from drake_manifold.arm.skill import tip_position
from drake_manifold.demos import DemoSet
from drake_manifold.evaluation import load_report
from drake_manifold.manifold import SkillManifold


def draw_fig1(out: Path, demos: DemoSet, manifold: SkillManifold, settings: ArmSettings) -> Path:
    """Task-space samples, neighbourhood graph, joint-space manifold, learnt tangent field."""
    train_q, train_x = manifold.support_q, manifold.support_x
    edges = np.asarray(manifold.metadata["graph"]["edges"], dtype=int)
    fig = viz.plt.figure(figsize=(20, 5))
    ax_a = fig.add_subplot(1, 4, 1)
    ax_b = fig.add_subplot(1, 4, 2)
    ax_c = fig.add_subplot(1, 4, 3, projection="3d")
    ax_d = fig.add_subplot(1, 4, 4, projection="3d")
    viz.plot_task_samples(ax_a, demos.x, train_x, manifold.region)
    viz.plot_graph(ax_b, train_x, edges)
    viz.plot_joint_manifold(ax_c, demos.q, train_q, "(c) Optimality manifold in joint space")
    every = max(1, len(demos.q) // 250)
    grid_q = demos.q[::every]
    viz.plot_tangent_field(ax_d, grid_q, manifold.model.tangent_basis(grid_q))
    fig.suptitle("Learning the optimality manifold of a 3-link arm (cf. paper Fig. 1)")
    return viz.save_figure(fig, out / "fig1_arm_manifold.png")


def draw_fig2(
    out: Path, demos: DemoSet, report: dict, paths: dict[str, np.ndarray], settings: ArmSettings
) -> Path:
    """Sample interpolation/extrapolation paths in task space, RMSE bars, time bars."""
    fig, axes = viz.figure(1, 4, size=(5, 4.5))
    for ax, kind, title in [
        (axes[0], "interp", "(a) Interpolation: within the support"),
        (axes[1], "extrap", "(b) Extrapolation: beyond the support"),
    ]:
        sample = paths[f"{kind}_paths"][0][:10]
        viz.plot_task_paths(ax, [tip_position(p) for p in sample], settings.region, demos.x, title)
    viz.plot_bars(
        axes[2],
        ["interp", "extrap"],
        [report["interp_rmse_mean"], report["extrap_rmse_mean"]],
        [report["interp_rmse_std"], report["extrap_rmse_std"]],
        "optimality RMSE [rad]",
        "(c) RMSE against the optimiser",
        reference={
            "interp": PAPER_ARM["interp_rmse_mean"],
            "extrap": PAPER_ARM["extrap_rmse_mean"],
        },
    )
    viz.plot_bars(
        axes[3],
        ["geodesic\npose→pose", "geodesic\npose→goal", "optimiser\nwarm", "optimiser\ncold"],
        [
            report["planner_time_median_s"],
            report["task_goal_planner_time_median_s"],
            report["optimiser_time_median_s"],
            report["optimiser_cold_time_median_s"],
        ],
        None,
        "median time per trajectory [s]",
        f"(d) Planning time ({settings.n_via} via points)",
    )
    fig.suptitle("3-link arm: geodesic paths on the learnt manifold vs the optimiser (cf. Fig. 2)")
    viz.machine_note(fig, report)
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
    if demos is None:
        demos = generate_demos(settings, show_progress=show_progress)
    if manifold is None:
        manifold = (
            SkillManifold.load(manifold_path, "three_link_arm")
            if manifold_path
            else learn(demos, settings)[0]
        )
    written = [draw_fig1(out, demos, manifold, settings)]
    if report is None and report_path is not None:
        report, paths = load_report(report_path)
    if report is not None and paths is not None:
        written.append(draw_fig2(out, demos, report, paths, settings))
    return written
