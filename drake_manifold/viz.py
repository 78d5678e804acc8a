"""Figures (matplotlib, PNG/SVG) of skills, manifolds, plans and evaluation reports.

Functions take plain arrays and return the :class:`~matplotlib.figure.Figure`; ``save_figure``
writes it. Nothing here runs a solver or a planner: the data are computed upstream.
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import matplotlib

if not os.environ.get("DISPLAY") and "MPLBACKEND" not in os.environ:
    matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from drake_manifold.fileio import write_atomic_bytes  # noqa: E402
from drake_manifold.skill import TaskRegion  # noqa: E402

GRID_STYLE = {"s": 4, "c": "0.6", "alpha": 0.6, "linewidths": 0}


def save_figure(fig: Figure, path: str | os.PathLike, dpi: int = 120) -> Path:
    """Save ``fig`` (format from the suffix, e.g. ``.png`` or ``.svg``) and close it."""
    path = Path(path)
    buffer = io.BytesIO()
    fig.savefig(buffer, format=path.suffix.lstrip(".") or "png", dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return write_atomic_bytes(path, buffer.getvalue())


def _draw_region(ax, region: TaskRegion, label: str = "region of support") -> None:
    lo, hi = region.lower[:2], region.upper[:2]
    ax.add_patch(
        Rectangle(lo, *(hi - lo), fill=False, ls="--", ec="tab:green", lw=1.2, label=label)
    )


def plot_task_samples(
    ax, grid_x: np.ndarray, train_x: np.ndarray, region: TaskRegion, title: str = "(a) Task space"
) -> None:
    """Task-space grid (grey) and training goals (blue), metres."""
    ax.scatter(grid_x[:, 0], grid_x[:, 1], **GRID_STYLE, label="optimal-pose grid")
    ax.scatter(train_x[:, 0], train_x[:, 1], s=14, c="tab:blue", label="training points")
    _draw_region(ax, region)
    ax.set(xlabel="x [m]", ylabel="y [m]", title=title, aspect="equal")
    ax.legend(loc="lower left", fontsize=7)


def plot_graph(
    ax, points: np.ndarray, edges: np.ndarray, title: str = "(b) Neighbourhood graph"
) -> None:
    """Neighbour pairs drawn between ``points`` (``(N, 2)``, task space)."""
    segments = points[edges][:, :, :2]
    from matplotlib.collections import LineCollection

    ax.add_collection(LineCollection(segments, colors="0.4", linewidths=0.6))
    ax.scatter(points[:, 0], points[:, 1], s=10, c="tab:blue", zorder=3)
    ax.set(xlabel="x [m]", ylabel="y [m]", title=title, aspect="equal")
    ax.autoscale_view()


def plot_joint_manifold(ax, grid_q: np.ndarray, train_q: np.ndarray, title: str) -> None:
    """Optimal poses in joint space (3-D axes): grid grey, training blue, radians."""
    ax.scatter(*grid_q.T, **GRID_STYLE)
    ax.scatter(*train_q.T, s=10, c="tab:blue", depthshade=False)
    ax.set(xlabel="q1 [rad]", ylabel="q2 [rad]", zlabel="q3 [rad]", title=title)
    sparse_ticks_3d(ax)


def sparse_ticks_3d(ax, n: int = 5) -> None:
    """At most about ``n`` plain tick labels per axis of a 3-D plot (the default locator
    crowds them, and a near-constant axis gets an unreadable offset such as
    ``1e-9 - 7.9999999``)."""
    from matplotlib.ticker import MaxNLocator

    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(n))
        formatter = axis.get_major_formatter()
        if hasattr(formatter, "set_useOffset"):
            formatter.set_useOffset(False)


def plot_tangent_field(
    ax,
    q: np.ndarray,
    bases: np.ndarray,
    length: float = 0.08,
    title: str = "(d) Learnt tangent space",
) -> None:
    """Tangent bases ``(N, 3, 2)`` at poses ``(N, 3)``: first column blue, second green."""
    ax.scatter(*q.T, **GRID_STYLE)
    for k, colour in enumerate(["tab:blue", "tab:green"][: bases.shape[2]]):
        v = bases[:, :, k] / np.linalg.norm(bases[:, :, k], axis=1, keepdims=True)
        ax.quiver(*q.T, *v.T, length=length, color=colour, linewidth=0.6)
    ax.set(xlabel="q1 [rad]", ylabel="q2 [rad]", zlabel="q3 [rad]", title=title)
    sparse_ticks_3d(ax)


def plot_task_paths(
    ax, paths_x: list[np.ndarray], region: TaskRegion, grid_x: np.ndarray | None, title: str
) -> None:
    """Planned paths in task space (metres), endpoints marked."""
    if grid_x is not None:
        ax.scatter(grid_x[:, 0], grid_x[:, 1], **GRID_STYLE)
    _draw_region(ax, region)
    for path in paths_x:
        (line,) = ax.plot(path[:, 0], path[:, 1], lw=1.2)
        ax.plot(*path[0, :2], "o", ms=3, color=line.get_color())
        ax.plot(*path[-1, :2], "s", ms=3, color=line.get_color())
    ax.set(xlabel="x [m]", ylabel="y [m]", title=title, aspect="equal")


def plot_bars(
    ax,
    labels: list[str],
    values: list[float],
    errors: list[float] | None,
    ylabel: str,
    title: str,
    reference: dict[str, float] | None = None,
    log: bool = True,
) -> None:
    """Bar chart (log axis by default) with optional reference markers (e.g. the paper)."""
    x = np.arange(len(labels))
    ax.bar(x, values, yerr=errors, capsize=4, color=plt.cm.tab10(np.arange(len(labels))))
    if reference:
        for i, label in enumerate(labels):
            if label in reference:
                ax.plot([i - 0.4, i + 0.4], [reference[label]] * 2, "k--", lw=1.2)
        ax.plot([], [], "k--", label="paper")
        ax.legend(fontsize=7)
    ax.set_xticks(x, labels)
    # Each value is written above its bar's whisker, and the axis leaves room above the
    # highest label and reference line so that none touches the title.
    upper = np.asarray(values, dtype=float)
    if errors is not None:
        whiskers = np.asarray(errors, dtype=float)
        upper = upper + (whiskers[1] if whiskers.ndim == 2 else whiskers)
    for i, value in enumerate(values):
        ax.annotate(
            f"{value:.2g}",
            (i, upper[i]),
            ha="center",
            va="bottom",
            fontsize=8,
            xytext=(0, 2),
            textcoords="offset points",
        )
    top = max([*upper, *(reference or {}).values()])
    if log:
        ax.set_yscale("log")
        ax.set_ylim(bottom=min(v for v in values if v > 0) / 4, top=top * 4)
    else:
        ax.set_ylim(top=top * 1.15)
    ax.set(ylabel=ylabel, title=title)


def machine_note(fig: Figure, report: dict) -> None:
    """Under a figure of timings, the machine's load while they were measured (the
    report's ``machine`` record, :mod:`drake_manifold.machine`), so that times from a busy
    machine are not read as a quiet one's. Nothing when the report has none."""
    load = report.get("machine") or {}
    ratio = load.get("run_ratio") or load.get("calibration_ratio")
    if ratio is None:
        return
    fig.text(
        0.5,
        -0.04,
        f"Timed with {load.get('cpus', '?')} CPUs at a wall/CPU time ratio of {ratio:.1f} "
        "(1 = a quiet machine): absolute times are about that many times a quiet machine's; "
        "the ratios between bars hold.",
        ha="center",
        fontsize=9,
        color="0.3",
    )


def figure(nrows: int = 1, ncols: int = 1, size: tuple[float, float] = (6, 5), **kwargs) -> tuple:
    """``plt.subplots`` with a consistent size per panel."""
    return plt.subplots(nrows, ncols, figsize=(size[0] * ncols, size[1] * nrows), **kwargs)


def new_3d_figure(ncols: int = 1, size: tuple[float, float] = (6, 5)) -> tuple[Figure, list]:
    fig = plt.figure(figsize=(size[0] * ncols, size[1]))
    axes = [fig.add_subplot(1, ncols, i + 1, projection="3d") for i in range(ncols)]
    return fig, axes
