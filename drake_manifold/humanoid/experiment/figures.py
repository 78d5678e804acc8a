"""The humanoid experiment's figures: analogues of the paper's Fig. 3 and Fig. 4 (PNG).

- Fig. 3: the demonstrations in task space — the swing-sole paths of the demonstrated
  steps in 3-D for both swing legs (left stance: the right foot swings; right stance: its
  mirror image) and the neighbourhood graphs (task-space plus temporal neighbours) of the
  swing and the weight-shift phase. Units: cm (and the weight-shift fraction ``s``).
- Fig. 4: planned swing trajectories in task space for both swing legs (random, unseen
  footholds of an evaluation), the per-joint optimality RMSE of both phases against the
  optimiser (the paper's 0.12° / 0.06° marked), and the planning time of a whole step
  against the optimiser's (log axis).

Functions take the data (demos, manifolds, an evaluation report and its paths) and only
draw; :func:`draw_humanoid_figures` computes what is missing.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from mpl_toolkits.mplot3d.art3d import Line3DCollection

from drake_manifold.evaluation.bars import PAPER_HUMANOID
from drake_manifold.evaluation.protocol import load_report
from drake_manifold.humanoid.experiment.protocol import (
    HUMANOID_EVALUATION,
    HumanoidSettings,
    evaluate,
    neighbourhood_graph,
    planner_options,
)
from drake_manifold.humanoid.planning.step_planner import StepPlanner
from drake_manifold.humanoid.shipped import load_default_demos
from drake_manifold.planning.manifold import SkillManifold
from drake_manifold.skills.demos import DemoSet
from drake_manifold.visualization import figures as viz

CM = 100.0
#: The files the humanoid's figures are written to, in their output folder.
HUMANOID_FIGURE_FILES = {"fig3": "fig3_humanoid_demos.png", "fig4": "fig4_humanoid_evaluation.png"}
#: What Fig. 4 needs of a report and of its planned paths.
HUMANOID_REPORT_KEYS = (
    ("swing_rmse_deg_mean", "weight_shift_rmse_deg_mean"),
    ("swing_tasks", "stance_right"),
)
PHASE_KEYS = ("swing", "weight_shift")


def _swing_paths(demos: DemoSet) -> list[np.ndarray]:
    """Swing-sole positions ``(n, 3)`` of each demonstrated swing, in cm (the yaw left out)."""
    return [CM * demos.x[demos.trajectory == t, :3] for t in np.unique(demos.trajectory)]


def _draw_paths_3d(ax, paths: list[np.ndarray], title: str, mirror: bool = False) -> None:
    for path in paths:
        p = path * np.array([1.0, -1.0 if mirror else 1.0, 1.0])
        (line,) = ax.plot(p[:, 0], p[:, 1], p[:, 2], lw=1.0)
        ax.scatter(*p[0], s=8, color=line.get_color(), marker="o", depthshade=False)
        ax.scatter(*p[-1], s=10, color=line.get_color(), marker="s", depthshade=False)
    ax.set(xlabel="x [cm]", ylabel="y [cm]", zlabel="z [cm]", title=title)
    viz.sparse_ticks_3d(ax)


def _draw_graph_3d(ax, points: np.ndarray, edges: np.ndarray, labels, title: str) -> None:
    segments = points[edges]
    ax.add_collection(Line3DCollection(segments, colors="0.45", linewidths=0.3))
    ax.scatter(*points.T, s=3, c="tab:blue", depthshade=False)
    for axis, (lo, hi) in zip("xyz", zip(points.min(0), points.max(0), strict=True), strict=True):
        pad = 0.05 * (hi - lo + 1e-9)
        getattr(ax, f"set_{axis}lim")(lo - pad, hi + pad)
    ax.set(xlabel=labels[0], ylabel=labels[1], zlabel=labels[2], title=title)


def draw_fig3(
    out: Path,
    demos: dict[str, DemoSet],
    settings: HumanoidSettings,
    manifolds: dict[str, SkillManifold] | None = None,
) -> Path:
    """Demonstrated swing paths (both legs) and both phases' neighbourhood graphs."""
    fig, axes = viz.new_3d_figure(4, size=(5.2, 4.8))
    swing_paths = _swing_paths(demos["swing"])
    _draw_paths_3d(axes[0], swing_paths, "(a) Right-leg swings (left stance)")
    _draw_paths_3d(axes[1], swing_paths, "(b) Left-leg swings (right stance)", mirror=True)
    for ax, kind, title in (
        (axes[2], "swing", "(c) Swing: neighbourhood graph"),
        (axes[3], "weight_shift", "(d) Weight shift: neighbourhood graph"),
    ):
        manifold = (manifolds or {}).get(kind)
        if manifold is not None and "graph_edges" in manifold.metadata:
            edges = np.asarray(manifold.metadata["graph_edges"], dtype=int)
        else:
            edges = neighbourhood_graph(demos[kind], kind, settings).edges
        x = demos[kind].x
        # Three of the four task coordinates (the yaw left out).
        if kind == "swing":
            points, labels = CM * x[:, :3], ("x [cm]", "y [cm]", "z [cm]")
        else:
            points = np.column_stack([CM * x[:, :2], x[:, 3]])
            labels = ("dx [cm]", "dy [cm]", "s")
        _draw_graph_3d(ax, points, edges, labels, f"{title}\n{len(edges)} pairs")
    fig.suptitle(
        f"KHR-1HV: {demos['swing'].n_trajectories} demonstrated steps in task space "
        "(cf. paper Fig. 3; 19-D poses, shown through forward kinematics)",
        y=1.04,
    )
    return viz.save_figure(fig, Path(out) / HUMANOID_FIGURE_FILES["fig3"])


def draw_fig4(out: Path, report: dict, paths: dict[str, np.ndarray], max_paths: int = 12) -> Path:
    """Planned swings (both legs), RMSE bars per phase, step planning time (log axis)."""
    fig = viz.plt.figure(figsize=(24, 5.5))
    ax_a = fig.add_subplot(1, 4, 1, projection="3d")
    ax_b = fig.add_subplot(1, 4, 2, projection="3d")
    ax_c = fig.add_subplot(1, 4, 3)
    ax_d = fig.add_subplot(1, 4, 4)
    right = np.asarray(paths["stance_right"], dtype=bool)
    tasks = np.asarray(paths["swing_tasks"])
    # Right stance: the left leg swings. Positions only (the yaw left out).
    left_swings = [CM * t[:, :3] for t in tasks[right][:max_paths]]
    right_swings = [CM * t[:, :3] for t in tasks[~right][:max_paths]]
    _draw_paths_3d(ax_a, right_swings, "(a) Planned right-leg swings (left stance)")
    _draw_paths_3d(ax_b, left_swings, "(b) Planned left-leg swings (right stance)")
    means = [report["swing_rmse_deg_mean"], report["weight_shift_rmse_deg_mean"]]
    # Whiskers from the smallest to the largest step's RMSE (a log axis cannot show mean - std
    # when std > mean).
    lows = [report.get(f"{k}_rmse_deg_min", m) for k, m in zip(PHASE_KEYS, means, strict=True)]
    highs = [report[f"{k}_rmse_deg_max"] for k in PHASE_KEYS]
    whiskers = np.array([np.subtract(means, lows), np.subtract(highs, means)])
    viz.plot_bars(
        ax_c,
        ["swing", "weight shift"],
        means,
        whiskers,
        "per-joint optimality RMSE [deg]",
        f"(c) RMSE against the optimiser ({report['trials']} steps; min-max)",
        reference={
            "swing": PAPER_HUMANOID["swing_rmse_deg"],
            "weight shift": PAPER_HUMANOID["weight_shift_rmse_deg"],
        },
    )
    phases = {"chart": "phase charts", "anchors": "demo anchors"}
    label = phases[report.get("planner", {}).get("phase_model", "anchors")]
    if report.get("settings", {}).get("swing_mode") == "geodesic":
        label += ",\ngeodesic swing"
    labels = [f"step planner\n({label})", "optimiser\nwarm"]
    values = [report["planner_step_time_median_s"], report["optimiser_step_time_median_s"]]
    if report.get("optimiser_cold_step_time_median_s"):
        labels.append("optimiser\ncold")
        values.append(report["optimiser_cold_step_time_median_s"])
    viz.plot_bars(
        ax_d,
        labels,
        values,
        None,
        "median time per step (both phases) [s]",
        f"(d) Planning a step: {report['speedup_median']:.0f}x faster "
        f"({report['n_via_points']} via points/phase)",
    )
    fig.subplots_adjust(wspace=0.35)
    fig.suptitle(
        "KHR-1HV: steps planned without the optimiser, against it (cf. paper Fig. 4)",
        y=1.02,
    )
    viz.machine_note(fig, report)
    return viz.save_figure(fig, Path(out) / HUMANOID_FIGURE_FILES["fig4"])


def draw_humanoid_figures(
    out: str | Path,
    settings: HumanoidSettings | None = None,
    planner: StepPlanner | None = None,
    demos: dict[str, DemoSet] | None = None,
    report: dict | None = None,
    paths: dict[str, np.ndarray] | None = None,
    report_path: str | Path | None = None,
    trials: int = 10,
    show_progress: bool = True,
) -> list[Path]:
    """Draw Fig. 3 and Fig. 4 into ``out``.

    Defaults: the shipped demos and planner; the report from ``report_path`` (the JSON of
    :func:`~drake_manifold.humanoid.experiment.protocol.write_report` and its ``.npz``), otherwise a
    fresh evaluation of ``trials`` steps.
    """
    settings = settings or HumanoidSettings()
    out = Path(out)
    if report is None and report_path is not None:
        # Read (and check) before any work: a wrong report must not leave Fig. 3 behind.
        report, paths = load_report(
            report_path,
            *HUMANOID_REPORT_KEYS,
            what="humanoid evaluation report",
            kind=HUMANOID_EVALUATION,
        )
    demos = demos or load_default_demos()
    planner = planner or StepPlanner.default(**planner_options(settings))
    manifolds = {"swing": planner.swing_manifold, "weight_shift": planner.weight_shift_manifold}
    written = [draw_fig3(out, demos, settings, manifolds)]
    if report is None:
        report, paths = evaluate(planner, settings, trials=trials, show_progress=show_progress)
    written.append(draw_fig4(out, report, paths))
    return written
