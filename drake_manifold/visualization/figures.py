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

from drake_manifold.errors import InputError  # noqa: E402
from drake_manifold.io.files import write_atomic_bytes  # noqa: E402
from drake_manifold.skills.skill import TaskRegion  # noqa: E402
from drake_manifold.utils.validation import check_output_file  # noqa: E402

GRID_STYLE = {"s": 4, "c": "0.6", "alpha": 0.6, "linewidths": 0}


def check_figure_file(path: str | os.PathLike, name: str = "figure") -> Path:
    """``path`` after checking, before any work, that a figure can be saved there: a
    writable file (:func:`~drake_manifold.utils.validation.check_output_file`) whose suffix
    names a format matplotlib writes (none: PNG); :class:`InputError` otherwise."""
    path = check_output_file(path, name)
    formats = Figure().canvas.get_supported_filetypes()
    if path.suffix and path.suffix.lstrip(".").lower() not in formats:
        raise InputError(
            f"{name} {path}: matplotlib cannot write {path.suffix!r} figures; give one of "
            f"{', '.join('.' + f for f in sorted(formats))}"
        )
    return path


def save_figure(fig: Figure, path: str | os.PathLike, dpi: int = 120) -> Path:
    """Save ``fig`` (format from the suffix, e.g. ``.png`` or ``.svg``) and close it."""
    path = Path(path)
    buffer = io.BytesIO()
    fig.savefig(buffer, format=path.suffix.lstrip(".") or "png", dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return write_atomic_bytes(path, buffer.getvalue())


#: A pair of task axes a task-space panel shows (indices into the task coordinates).
TaskAxes = tuple[int, int]

#: Axis names of a task without ``task_names``.
_DEFAULT_TASK_LABELS = ("x [m]", "y [m]", "z [m]")


def task_planes(d: int) -> list[TaskAxes]:
    """The pairs of task axes the task panels of a ``d``-dimensional task show, so that every
    axis is seen: ``(0, 1)`` first, then ``(2, 3)``, ``(4, 5)``, …, an odd last axis paired
    with axis 0 (d = 3: ``[(0, 1), (0, 2)]``, i.e. x–y and x–z). ``d <= 2``: ``[(0, 1)]``
    (a 1-D task is drawn against a zero second coordinate)."""
    if d < 1:
        raise InputError(f"a task has at least one axis, got d = {d}")
    planes = [(0, 1)]
    for k in range(2, d, 2):
        planes.append((k, k + 1) if k + 1 < d else (0, k))
    return planes


def _draw_region(
    ax, region: TaskRegion, label: str = "region of support", axes: TaskAxes = (0, 1)
) -> None:
    lo, hi = _plane(region.lower, axes), _plane(region.upper, axes)
    ax.add_patch(
        Rectangle(lo, *(hi - lo), fill=False, ls="--", ec="tab:green", lw=1.2, label=label)
    )


def _plane(x: np.ndarray, axes: TaskAxes = (0, 1)) -> np.ndarray:
    """The task coordinates ``axes`` of ``x`` (``(..., d)``, giving ``(..., 2)``); an axis
    beyond ``d`` (the second of a 1-D task) is zero."""
    x = np.asarray(x, dtype=float)
    columns = [x[..., k] if k < x.shape[-1] else np.zeros(x.shape[:-1]) for k in axes]
    return np.stack(columns, axis=-1)


def _task_labels(labels: tuple[str, ...] | None, axes: TaskAxes = (0, 1)) -> dict:
    labels = tuple(labels or _DEFAULT_TASK_LABELS)

    def name(k: int) -> str:
        if k < len(labels):
            return labels[k]
        # A 1-D task's missing second axis stays unlabelled.
        return "" if k == 1 and len(labels) == 1 else f"task axis {k + 1}"

    return {"xlabel": name(axes[0]), "ylabel": name(axes[1])}


def _plane_title(title: str, labels: tuple[str, ...] | None, axes: TaskAxes, d: int) -> str:
    """``title`` naming the axes shown when the task has more than two."""
    if d <= 2:
        return title
    names = _task_labels(labels, axes)
    return f"{title}\n({names['xlabel']} – {names['ylabel']})"


def plot_task_samples(
    ax,
    grid_x: np.ndarray,
    train_x: np.ndarray,
    region: TaskRegion,
    labels: tuple[str, ...] | None = None,
    title: str = "(a) Task space",
    axes: TaskAxes = (0, 1),
    legend: bool = True,
) -> None:
    """Task-space grid (grey) and training goals (blue) on the task axes ``axes`` (default
    the first two; :func:`task_planes` gives the pairs that show every axis)."""
    grid_x, train_x = _plane(grid_x, axes), _plane(train_x, axes)
    ax.scatter(grid_x[:, 0], grid_x[:, 1], **GRID_STYLE, label="optimal-pose grid")
    ax.scatter(train_x[:, 0], train_x[:, 1], s=14, c="tab:blue", label="training points")
    _draw_region(ax, region, axes=axes)
    ax.set(**_task_labels(labels, axes), title=title, aspect="equal")
    if legend:
        ax.legend(loc="lower left", fontsize=7)


def plot_graph(
    ax,
    points: np.ndarray,
    edges: np.ndarray,
    title: str = "(b) Neighbourhood graph",
    labels: tuple[str, ...] | None = None,
    axes: TaskAxes = (0, 1),
) -> None:
    """Neighbour pairs drawn between ``points`` (``(N, d)``, task space) on the task axes
    ``axes`` (default the first two)."""
    points = _plane(points, axes)
    segments = points[np.asarray(edges, dtype=int)]
    from matplotlib.collections import LineCollection

    ax.add_collection(LineCollection(segments, colors="0.4", linewidths=0.6))
    ax.scatter(points[:, 0], points[:, 1], s=10, c="tab:blue", zorder=3)
    ax.set(**_task_labels(labels, axes), title=title, aspect="equal")
    ax.autoscale_view()


def projection_joints(q: np.ndarray, n: int = 3) -> np.ndarray:
    """The joints a joint-space panel shows: all when ``D <= n``, else the ``n`` joints that
    move most over poses ``q`` (``(N, D)``; largest standard deviation), in joint order."""
    q = np.asarray(q, dtype=float)
    if q.shape[1] <= n:
        return np.arange(q.shape[1])
    return np.sort(np.argsort(q.std(axis=0))[::-1][:n])


def _is_3d(ax) -> bool:
    return getattr(ax, "name", "") == "3d"


def _joint_axes(ax, joints: np.ndarray, joint_names, title: str) -> None:
    names = [
        f"{joint_names[j]} [rad]" if joint_names is not None else f"q{j + 1} [rad]" for j in joints
    ]
    keys = ("xlabel", "ylabel", "zlabel")[: len(names) if _is_3d(ax) else 2]
    ax.set(**dict(zip(keys, names)), title=title)
    if _is_3d(ax):
        sparse_ticks_3d(ax)


def _columns(q: np.ndarray, joints: np.ndarray, ax) -> list[np.ndarray]:
    """The coordinates to scatter: 3 on 3-D axes, 2 on 2-D axes (a zero one when D = 1)."""
    cols = [q[:, j] for j in joints[: 3 if _is_3d(ax) else 2]]
    while len(cols) < (3 if _is_3d(ax) else 2):
        cols.append(np.zeros(len(q)))
    return cols


def plot_joint_manifold(
    ax,
    grid_q: np.ndarray,
    train_q: np.ndarray,
    title: str,
    joints: np.ndarray | None = None,
    joint_names: tuple[str, ...] | None = None,
) -> None:
    """Optimal poses in joint space: grid grey, training blue, radians. Any ``D``: on 3-D
    axes three joints, on 2-D axes a pair (default :func:`projection_joints`)."""
    grid_q, train_q = np.atleast_2d(grid_q), np.atleast_2d(train_q)
    joints = projection_joints(grid_q, 3 if _is_3d(ax) else 2) if joints is None else joints
    joints = np.asarray(joints, dtype=int)
    ax.scatter(*_columns(grid_q, joints, ax), **GRID_STYLE)
    extra = {"depthshade": False} if _is_3d(ax) else {}
    ax.scatter(*_columns(train_q, joints, ax), s=10, c="tab:blue", **extra)
    _joint_axes(ax, joints, joint_names, title)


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
    joints: np.ndarray | None = None,
    joint_names: tuple[str, ...] | None = None,
    title: str = "(d) Learnt tangent space",
) -> None:
    """Tangent bases ``(N, D, d)`` at poses ``(N, D)``, projected on the shown joints (see
    :func:`plot_joint_manifold`): first column blue, second green."""
    q, bases = np.atleast_2d(q), np.asarray(bases, dtype=float)
    joints = projection_joints(q, 3 if _is_3d(ax) else 2) if joints is None else joints
    joints = np.asarray(joints, dtype=int)
    ax.scatter(*_columns(q, joints, ax), **GRID_STYLE)
    for k, colour in enumerate(["tab:blue", "tab:green"][: bases.shape[2]]):
        v = bases[:, :, k] / np.linalg.norm(bases[:, :, k], axis=1, keepdims=True)
        if _is_3d(ax):
            ax.quiver(
                *_columns(q, joints, ax),
                *_columns(v, joints, ax),
                length=length,
                color=colour,
                linewidth=0.6,
            )
        else:
            x, y = _columns(q, joints, ax)
            u, w = _columns(v, joints, ax)
            ax.quiver(
                x,
                y,
                u * length,
                w * length,
                color=colour,
                angles="xy",
                scale_units="xy",
                scale=1.0,
                width=0.003,
            )
    _joint_axes(ax, joints, joint_names, title)


def plot_task_paths(
    ax,
    paths_x: list[np.ndarray],
    region: TaskRegion,
    grid_x: np.ndarray | None,
    title: str,
    labels: tuple[str, ...] | None = None,
    axes: TaskAxes = (0, 1),
) -> None:
    """Planned paths in task space on the task axes ``axes`` (default the first two),
    endpoints marked."""
    if grid_x is not None:
        grid_x = _plane(grid_x, axes)
        ax.scatter(grid_x[:, 0], grid_x[:, 1], **GRID_STYLE)
    _draw_region(ax, region, axes=axes)
    for path in paths_x:
        path = _plane(path, axes)
        (line,) = ax.plot(path[:, 0], path[:, 1], lw=1.2)
        ax.plot(*path[0], "o", ms=3, color=line.get_color())
        ax.plot(*path[-1], "s", ms=3, color=line.get_color())
    ax.set(**_task_labels(labels, axes), title=title, aspect="equal")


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
    report's ``machine`` record, :mod:`drake_manifold.io.provenance`), so that times from a busy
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


# --- the generic chain's figures (any skill, D and d) ----------------------------------------
def draw_manifold_figure(demos, manifold, title: str | None = None) -> Figure:
    """Task-space samples, neighbourhood graph, joint-space manifold, learnt tangent field
    of a learnt :class:`~drake_manifold.planning.manifold.SkillManifold` and its demos (joint-space
    panels: the three joints that move most when ``D > 3``; task panels: one row per pair
    of :func:`task_planes`, so a task of ``d >= 3`` shows every axis, named by the demos'
    ``task_names``)."""
    train_q, train_x = manifold.support_q, manifold.support_x
    graph = manifold.metadata.get("graph", {})
    edges = np.asarray(manifold.metadata.get("graph_edges", graph.get("edges", [])), dtype=int)
    names = demos.metadata.get("joint_names")
    labels = tuple(demos.metadata.get("task_names") or ()) or None
    three_d = demos.joint_dim >= 3
    planes = task_planes(demos.task_dim)
    fig = plt.figure(figsize=(20, 5 * len(planes)))
    grid = fig.add_gridspec(len(planes), 4, hspace=0.4)
    for row, axes in enumerate(planes):
        plot_task_samples(
            fig.add_subplot(grid[row, 0]),
            demos.x,
            train_x,
            manifold.region,
            labels,
            _plane_title("(a) Task space", labels, axes, demos.task_dim),
            axes=axes,
            legend=row == 0,
        )
        plot_graph(
            fig.add_subplot(grid[row, 1]),
            train_x,
            edges.reshape(-1, 2),
            _plane_title("(b) Neighbourhood graph", labels, axes, demos.task_dim),
            labels=labels,
            axes=axes,
        )
    kw = {"projection": "3d"} if three_d else {}
    ax_c, ax_d = fig.add_subplot(grid[:, 2], **kw), fig.add_subplot(grid[:, 3], **kw)
    joints = projection_joints(demos.q, 3 if three_d else 2)
    panel = "(c) Optimality manifold in joint space"
    if demos.joint_dim > len(joints):
        panel += f"\n(the {len(joints)} of {demos.joint_dim} joints that move most)"
    plot_joint_manifold(ax_c, demos.q, train_q, panel, joints, names)
    every = max(1, len(demos.q) // 250)
    grid_q = demos.q[::every]
    plot_tangent_field(
        ax_d, grid_q, manifold.model.tangent_basis(grid_q), joints=joints, joint_names=names
    )
    fig.suptitle(title or f"The learnt optimality manifold of {manifold.skill_name}")
    return fig


def draw_evaluation_figure(
    report: dict,
    paths: dict[str, np.ndarray],
    skill,
    grid_x: np.ndarray | None = None,
    reference: dict[str, float] | None = None,
    title: str | None = None,
) -> Figure:
    """Sample interpolation/extrapolation paths in task space (``skill.task_map`` of the
    planned paths), optimality RMSE bars (with ``reference`` = ``{"interp": ...,
    "extrap": ...}`` markers, e.g. a paper's), and median planning times, from an
    :func:`~drake_manifold.evaluation.protocol.evaluate_manifold` report and its paths. The
    path panels take one row per pair of :func:`task_planes`, so that a task of ``d >= 3``
    shows every axis (named by ``skill.task_names``)."""
    labels = tuple(f"{n}" for n in skill.task_names)
    planes = task_planes(len(labels))
    fig = plt.figure(figsize=(20, 4.5 * len(planes)))
    grid = fig.add_gridspec(len(planes), 4, hspace=0.4)
    for column, kind, panel in [
        (0, "interp", "(a) Interpolation: within the support"),
        (1, "extrap", "(b) Extrapolation: beyond the support"),
    ]:
        sample = [skill.task_map(p) for p in paths[f"{kind}_paths"][0][:10]]
        for row, axes in enumerate(planes):
            plot_task_paths(
                fig.add_subplot(grid[row, column]),
                sample,
                skill.region,
                grid_x,
                _plane_title(panel, labels, axes, len(labels)),
                labels,
                axes=axes,
            )
    bar_axes = fig.add_subplot(grid[:, 2]), fig.add_subplot(grid[:, 3])
    plot_bars(
        bar_axes[0],
        ["interp", "extrap"],
        [report["interp_rmse_mean"], report["extrap_rmse_mean"]],
        [report["interp_rmse_std"], report["extrap_rmse_std"]],
        "optimality RMSE [rad]",
        "(c) RMSE against the optimiser",
        reference=reference,
    )
    times = {
        "geodesic\npose→pose": report["planner_time_median_s"],
        "geodesic\npose→goal": report["task_goal_planner_time_median_s"],
        "optimiser\nwarm": report["optimiser_time_median_s"],
        "optimiser\ncold": report.get("optimiser_cold_time_median_s"),
    }
    times = {k: v for k, v in times.items() if v is not None}
    plot_bars(
        bar_axes[1],
        list(times),
        list(times.values()),
        None,
        "median time per trajectory [s]",
        f"(d) Planning time ({report['n_via_points']} via points)",
    )
    fig.suptitle(title or f"{skill.name}: geodesic paths on the learnt manifold vs the optimiser")
    machine_note(fig, report)
    return fig


# --- a walk's path from above (a walk summary's ``steps`` and ``path``) -----------------------
#: Colours of the left and right soles in the top views of walks.
FOOT_COLOURS = {"left": "tab:blue", "right": "tab:orange"}


def sole_outline(x: float, y: float, heading_deg: float, size) -> np.ndarray:
    """The closed outline ``(5, 2)`` (m) of a sole rectangle ``size = (length, width)`` (m)
    centred at ``(x, y)`` with its length along ``heading_deg`` (deg, from world +x)."""
    length, width = float(size[0]), float(size[1])
    corners = 0.5 * np.array([[1, 1], [-1, 1], [-1, -1], [1, -1], [1, 1]]) * (length, width)
    h = np.radians(heading_deg)
    rotation = np.array([[np.cos(h), -np.sin(h)], [np.sin(h), np.cos(h)]])
    return corners @ rotation.T + (x, y)


def _footprint(ax, x, y, heading_deg, size, colour, filled: bool, **kwargs) -> None:
    """One sole from above: filled (measured) or dashed outline (target); a filled one
    gets a tick from its centre to its toe, so that its heading reads unambiguously."""
    outline = sole_outline(x, y, heading_deg, size)
    if filled:
        # Light fills with solid edges: consecutive soles overlap (steps are shorter than
        # a sole), and each outline must stay readable through the others.
        ax.fill(outline[:, 0], outline[:, 1], color=colour, alpha=0.3, lw=0, **kwargs)
        ax.plot(outline[:, 0], outline[:, 1], color=colour, lw=0.9)
        h = np.radians(heading_deg)
        toe = (x + 0.5 * size[0] * np.cos(h), y + 0.5 * size[0] * np.sin(h))
        ax.plot([x, toe[0]], [y, toe[1]], color="k", lw=0.6)
    else:
        ax.plot(outline[:, 0], outline[:, 1], color=colour, lw=0.9, ls="--", **kwargs)


def _walk_path_of(summary: dict) -> dict:
    path = summary.get("path")
    if not isinstance(path, dict) or "mid_feet_m" not in path:
        raise InputError(
            "the walk summary has no walked path ('path'): it was made by a version that "
            "did not record it; run the walk again"
        )
    return path


def plot_walk_path(
    ax, summary: dict, *, targets: bool = True, com: bool = True, legend: bool = True
) -> None:
    """Draw a walk from above into ``ax`` from its summary (``run_walk``'s): the start soles
    (grey), the measured touch-down footprints (filled, left blue, right orange, a tick to
    the toe), with ``targets`` the footsteps' target footprints (dashed outlines), the
    mid-feet path (black, measured: at the start and after each completed step), with
    ``com`` the CoM's ground track (green), start (circle) and end (square, a red cross
    after a fall). World x/y in metres, equal axes. An :class:`InputError` for a summary
    without a walked path."""
    path = _walk_path_of(summary)
    size = path["sole_size_m"]
    for x, y, h in path["start_soles"].values():
        _footprint(ax, x, y, h, size, "0.55", True)
    for entry in summary.get("steps", []):
        swing = "right" if entry["stance"] == "left" else "left"
        if targets:
            tx, ty = entry["target_world_m"][:2]
            _footprint(ax, tx, ty, entry.get("target_heading_deg", 0.0), size,
                       FOOT_COLOURS[swing], False)  # fmt: skip
        if "landed_world_m" in entry:
            lx, ly = entry["landed_world_m"][:2]
            _footprint(ax, lx, ly, entry.get("landed_heading_deg", 0.0), size,
                       FOOT_COLOURS[swing], True)  # fmt: skip
    if com and path.get("com_xy_m"):
        track = np.asarray(path["com_xy_m"])
        ax.plot(track[:, 0], track[:, 1], color="tab:green", lw=1.0, label="CoM (ground)")
    mid = np.asarray(path["mid_feet_m"]).reshape(-1, 2)
    if len(mid):
        ax.plot(mid[:, 0], mid[:, 1], "k.-", lw=1.0, ms=3, label="mid-feet")
        ax.plot(*mid[0], "o", color="k", mfc="w", ms=7, label="start")
        fell = bool(summary.get("fell"))
        ax.plot(*mid[-1], "X" if fell else "s", color="tab:red" if fell else "k", ms=7,
                label="end (fell)" if fell else "end")  # fmt: skip
    if legend:
        handles = [
            plt.Rectangle((0, 0), 1, 1, color=FOOT_COLOURS["left"], alpha=0.5, label="left"),
            plt.Rectangle((0, 0), 1, 1, color=FOOT_COLOURS["right"], alpha=0.5, label="right"),
        ]
        if targets:
            handles.append(plt.Line2D([], [], color="0.3", ls="--", label="targets"))
        ax.legend(handles=[*handles, *ax.get_legend_handles_labels()[0]], fontsize=7,
                  loc="best")  # fmt: skip
    ax.set(xlabel="x (m)", ylabel="y (m)", aspect="equal")
    ax.grid(True, lw=0.3, alpha=0.5)


def _walk_caption(summary: dict) -> str:
    """One line of what a walk did: steps, distance, turn, speed and its largest errors."""

    def number(key: str, scale: float = 1.0, fmt: str = ".1f") -> str:
        value = summary.get(key)
        return "n/a" if value is None or value != value else format(value * scale, fmt)

    done, asked = summary.get("steps_completed", 0), summary.get("steps_requested", 0)
    return (
        f"{done}/{asked} steps{', FELL' if summary.get('fell') else ''}; path "
        f"{number('path_length_m', 1e2)} cm, turn {number('heading_change_deg')} deg, "
        f"speed {number('walking_speed_m_per_s', 1e3)} mm/s\n"
        f"touch-down error <= {number('foothold_error_max_m', 1e3, '.2f')} mm, "
        f"heading error <= {number('heading_error_max_deg', 1.0, '.2f')} deg"
    )


def draw_walk_path_figure(summary: dict, title: str | None = None) -> Figure:
    """The top view of one walk (:func:`plot_walk_path`) with a caption of its steps, path
    length, turn, walking speed and largest touch-down and heading errors."""
    path = _walk_path_of(summary)
    points = np.vstack([np.asarray(path["mid_feet_m"]).reshape(-1, 2),
                        np.asarray(path["planned_mid_feet_m"]).reshape(-1, 2)])  # fmt: skip
    extent = np.ptp(points, axis=0) + 0.25
    scale = 9.0 / max(extent)
    fig, ax = plt.subplots(figsize=(max(4.0, extent[0] * scale), max(3.5, extent[1] * scale)))
    plot_walk_path(ax, summary)
    seed = summary.get("seed")
    head = title or ("walk" if seed is None else f"walk (seed {seed})") + " from above"
    ax.set_title(f"{head}\n{_walk_caption(summary)}", fontsize=9)
    fig.tight_layout()
    return fig


def plot_walk_paths(ax, summaries, max_walks: int = 12) -> int:
    """The walked paths of several walks from above into ``ax`` (a campaign's): at most
    ``max_walks`` of the summaries that have a walked path, evenly spaced over them in
    order, each its mid-feet path and touch-down footprints (no targets, no CoM), ends
    marked. Returns how many were drawn."""
    drawable = [s for s in summaries if isinstance(s.get("path"), dict)]
    if not drawable:
        ax.text(0.5, 0.5, "no walked paths recorded", ha="center", va="center",
                transform=ax.transAxes, fontsize=9, color="0.4")  # fmt: skip
        ax.set(xticks=[], yticks=[])
        return 0
    picks = np.unique(np.linspace(0, len(drawable) - 1, min(max_walks, len(drawable))).round())
    for i in picks.astype(int):
        plot_walk_path(ax, drawable[i], targets=False, com=False, legend=False)
    return len(picks)


# --- statistics panels (campaigns) ------------------------------------------------------------
def plot_rate_interval(ax, count: int, n: int, interval, ylabel: str, title: str) -> None:
    """A rate ``count / n`` as a bar (%) with its confidence ``interval`` ``(low, high)``
    (fractions) as error bars, ``count/n`` and the interval written above."""
    rate, (low, high) = count / n, interval
    ax.bar([0], [100 * rate], width=0.5, color="tab:red", alpha=0.7)
    ax.errorbar([0], [100 * rate], yerr=[[100 * (rate - low)], [100 * (high - rate)]],
                color="k", capsize=8)  # fmt: skip
    ax.set(xlim=(-1, 1), ylim=(0, max(10.0, 100 * high * 1.3)), xticks=[], ylabel=ylabel,
           title=title)  # fmt: skip
    ax.text(0, 100 * high, f"{count}/{n}\n[{100 * low:.1f}, {100 * high:.1f}] %",
            ha="center", va="bottom", fontsize=9)  # fmt: skip


def plot_distribution(ax, values, dist: dict, scale: float, label: str, title: str) -> None:
    """A histogram of ``values`` times ``scale`` (None and NaN left out) with the median and
    the 5-95 % band of ``dist`` (``n`` and ``quantiles`` ``q05``/``q50``/``q95``, or None)."""
    values = np.asarray([v for v in values if v is not None and np.isfinite(v)]) * scale
    if len(values):
        ax.hist(values, bins=30, color="tab:blue", alpha=0.75)
    if dist["quantiles"] is not None:
        q = dist["quantiles"]
        ax.axvspan(q["q05"] * scale, q["q95"] * scale, color="0.85", zorder=0, label="5-95 %")
        ax.axvline(q["q50"] * scale, color="k", lw=1.2, label=f"median {q['q50'] * scale:.3g}")
        ax.legend(fontsize=8, loc="upper right")
    ax.set(xlabel=label, ylabel="count", title=f"{title} (n = {dist['n']})")
