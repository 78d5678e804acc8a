"""Figures of the creased arm skills: where the active set switches, and paths across it.

One PNG per creased variant: the demo goals coloured by active set with the exact crease
points between them (task space), and the same demos and planned paths in joint space,
each via point coloured by its own active set. One PNG comparing the three variants'
RMSE and speed-up from the comparison summary.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from drake_manifold.arm.creased import VARIANTS, generate_demos, skill_factory
from drake_manifold.arm.experiment import ArmSettings
from drake_manifold.errors import DataFileError
from drake_manifold.evaluation.protocol import SKILL_EVALUATION, load_report
from drake_manifold.io.files import read_json_object, sha256_of
from drake_manifold.learning.graph import build_neighbourhood_graph
from drake_manifold.planning.creases.faces import crease_point
from drake_manifold.skills.constraints import diagnose_creases, pose_active_sets

_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red")


def crease_points_from_demos(skill, demos) -> np.ndarray:
    """Exact crease points ``(M, 2)`` (metres) on the graph edges that cross a switch."""
    graph = build_neighbourhood_graph(demos.x, demos.trajectory, k=4)
    diagnosis = diagnose_creases(skill, demos.q, demos.x, graph.edges)
    points = []
    for i, j in diagnosis.switching_edges:
        a = diagnosis.active_sets[diagnosis.labels[i]]
        b = diagnosis.active_sets[diagnosis.labels[j]]
        diff = set(a) ^ set(b)
        if len(diff) != 1:
            continue
        p = crease_point(
            skill, demos.x[i], demos.x[j], sorted(set(a) & set(b)), diff.pop(), demos.q[i], 0.5
        )
        if p.converged and 0.0 <= p.s <= 1.0:
            points.append(p.x)
    return np.array(points).reshape(-1, 2)


def crossing_paths(skill, paths: np.ndarray, limit: int = 6) -> list[np.ndarray]:
    """Up to ``limit`` planned paths (``(n_via, 3)``) whose via points change active set."""
    out = []
    for path in paths.reshape(-1, *paths.shape[-2:]):
        if len(set(pose_active_sets(skill, path))) > 1:
            out.append(path)
        if len(out) == limit:
            break
    return out


def draw_crease_figure(
    out: Path, settings: ArmSettings, variant: str, paths: dict[str, np.ndarray]
) -> Path:
    """Task space and joint space of one creased variant with its crossing paths."""
    import matplotlib.pyplot as plt

    from drake_manifold.visualization.figures import save_figure

    skill = skill_factory(variant, settings)()
    demos = generate_demos(settings, variant, show_progress=False)
    sets = pose_active_sets(skill, demos.q)
    distinct = sorted(set(sets), key=len)
    creases = crease_points_from_demos(skill, demos)
    fig = plt.figure(figsize=(12, 5.2))
    ax = fig.add_subplot(1, 2, 1)
    ax3 = fig.add_subplot(1, 2, 2, projection="3d")
    for k, active in enumerate(distinct):
        member = np.array([s == active for s in sets])
        label = ", ".join(active) if active else "no constraint active"
        ax.scatter(*demos.x[member].T, s=6, color=_COLOURS[k], label=label)
        ax3.scatter(*demos.q[member].T, s=3, color=_COLOURS[k], alpha=0.4)
    ax.plot(*creases.T, "k.", ms=4, label="crease (exact, from the demos)")
    chosen = crossing_paths(skill, paths["interp_paths"])
    for n, path in enumerate(chosen):
        tip = skill.task_map(path)
        ax.plot(*tip.T, "-", color="0.2", lw=1.2, label="planned paths" if n == 0 else None)
        ax3.plot(*path.T, "-", color="0.1", lw=1.5)
        labels = pose_active_sets(skill, path)
        for k, active in enumerate(distinct):
            member = np.array([s == active for s in labels])
            ax.plot(*tip[member].T, "o", ms=3, color=_COLOURS[k], mec="k", mew=0.3)
            ax3.plot(*path[member].T, "o", ms=3, color=_COLOURS[k], mec="k", mew=0.3)
    ax.set_aspect("equal")
    ax.set_xlabel("tip x (m)")
    ax.set_ylabel("tip y (m)")
    ax.set_title(f"{skill.name}: demo goals by active set")
    ax.legend(loc="lower left", fontsize=7)
    ax3.set_xlabel("q1 (rad)")
    ax3.set_ylabel("q2 (rad)")
    ax3.set_zlabel("q3 (rad)")
    ax3.set_title("joint space: the creased manifold and paths across it", fontsize=10)
    fig.tight_layout()
    target = Path(out) / f"creases_{variant}.png"
    save_figure(fig, target)
    plt.close(fig)
    return target


def draw_comparison_figure(out: Path, summary: dict) -> Path:
    """Interpolation/extrapolation RMSE and speed-up of every variant (one run)."""
    import matplotlib.pyplot as plt

    from drake_manifold.visualization.figures import save_figure

    variants = list(summary["variants"])
    numbers = summary["variants"]
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    x = np.arange(len(variants))
    for ax, key, title in (
        (axes[0], "interp_rmse_mean", "interpolation RMSE (rad)"),
        (axes[1], "extrap_rmse_mean", "extrapolation RMSE (rad)"),
    ):
        ax.bar(x, [numbers[v][key] for v in variants], color=_COLOURS[: len(variants)])
        ax.set_yscale("log")
        ax.set_title(title)
    axes[2].bar(
        x, [numbers[v]["speedup_median"] for v in variants], color=_COLOURS[: len(variants)]
    )
    axes[2].axhline(5.0, color="k", ls="--", lw=1, label="bar 5x")
    axes[2].set_title("speed-up over the warm optimiser (median)")
    axes[2].legend(fontsize=8)
    for ax in axes:
        ax.set_xticks(x, [v.replace("_", " ") for v in variants])
    fig.tight_layout()
    target = Path(out) / "creases_comparison.png"
    save_figure(fig, target)
    plt.close(fig)
    return target


#: The variants every crease folder holds, and the summary numbers the comparison draws.
SUMMARY_VARIANTS = ("none", "joint_limit", "keep_out")
SUMMARY_KEYS = ("interp_rmse_mean", "extrap_rmse_mean", "speedup_median")
#: The creased variants that get a figure of their own.
CREASED_VARIANTS = ("joint_limit", "keep_out")


def draw_creases_figures(report_dir: Path, out: Path, settings: ArmSettings) -> list[Path]:
    """All crease figures from the reports ``compare_variants`` wrote to ``report_dir``.

    The summary and every report are read and checked first (:func:`load_crease_results`):
    nothing is drawn from an incomplete, mixed or foreign folder."""
    summary, paths = load_crease_results(report_dir)
    out = Path(out)
    written = [draw_comparison_figure(out, summary)]
    for variant in CREASED_VARIANTS:
        written.append(draw_crease_figure(out, settings, variant, paths[variant]))
    return written


def load_crease_results(report_dir: Path) -> tuple[dict, dict[str, dict[str, np.ndarray]]]:
    """``(summary, {variant: paths})`` of a folder written by ``compare_variants``.

    Raises :class:`DataFileError` naming the file when the summary lacks a variant or one
    of its numbers (:data:`SUMMARY_KEYS`), when a report is missing, of another skill or
    not one set with its paths, or when a report is not the one the summary was written
    with (an interrupted or concurrent run)."""
    report_dir = Path(report_dir)
    summary_path = report_dir / "creases_summary.json"
    summary = read_json_object(summary_path, "crease comparison")
    variants = summary.get("variants")
    if not isinstance(variants, dict) or not isinstance(summary.get("reports"), dict):
        raise DataFileError(
            f"{summary_path}: not a crease comparison summary (no variants or reports); "
            "run 'arm creases' without --figures-only"
        )
    for variant in SUMMARY_VARIANTS:
        numbers = variants.get(variant)
        bad = [
            k
            for k in SUMMARY_KEYS
            if not isinstance(numbers, dict)
            or isinstance(numbers.get(k), bool)
            or not isinstance(numbers.get(k), int | float)
        ]
        if bad:
            raise DataFileError(
                f"{summary_path}: no {', '.join(bad)} for variant {variant!r}; "
                "run 'arm creases' without --figures-only"
            )
    paths = {}
    for variant in CREASED_VARIANTS:
        json_path = report_dir / f"creases_{variant}.json"
        _, paths[variant] = load_report(
            json_path,
            ("interp_rmse_mean",),
            ("interp_paths",),
            what=f"{variant} crease report",
            kind=SKILL_EVALUATION,
            skill=VARIANTS[variant].name,
            joint_dim=3,
        )
        recorded = summary["reports"].get(variant)
        if not isinstance(recorded, dict) or recorded.get("sha256") != sha256_of(json_path):
            raise DataFileError(
                f"{summary_path} and {json_path} are not of one run (an interrupted or "
                "concurrent 'arm creases'); run it again without --figures-only"
            )
    return summary, paths
