"""What a user met bringing a robot of their own: model selection that stops on the edge of
its grid, figures of a 3-D task, the CLI's and the API's restarts."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.spatial import cKDTree

from drake_manifold.learning.selection import GridEdgeWarning, grid_edges, select_model
from drake_manifold.pipeline import LearnSettings


def _sphere_cap(n: int = 60, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Points on a cap of the unit sphere and their 5-nearest-neighbour pairs."""
    rng = np.random.default_rng(seed)
    z = rng.uniform(0.5, 1.0, n)
    azimuth = rng.uniform(0.0, 2 * np.pi, n)
    r = np.sqrt(1.0 - z**2)
    X = np.c_[r * np.cos(azimuth), r * np.sin(azimuth), z]
    _, idx = cKDTree(X).query(X, 6)
    pairs = np.c_[np.repeat(np.arange(n), 5), idx[:, 1:].ravel()]
    return X, np.unique(np.sort(pairs, axis=1), axis=0)


# --- model selection on the edge of its grid --------------------------------------------------
def test_selection_on_a_grid_edge_warns_and_records_which_way_to_extend():
    """A user selects over two RBF counts and one λ: whichever count wins sits on the edge of
    its grid, so selection warns naming n_rbf, its grid and the way to extend it, and the
    model records it; the one-value λ grid has no edge."""
    X, edges = _sphere_cap()
    with pytest.warns(GridEdgeWarning) as caught:
        model, table = select_model(
            X, edges, 2, n_rbf_grid=(4, 8), reg_grid=(1e-3,), random_state=0, n_restarts=2
        )
    best = min(table, key=lambda row: row["test_error"])
    assert model.n_rbf == best["n_rbf"]
    [edge] = model.grid_edges_
    upper = best["n_rbf"] == 8
    assert edge == {
        "parameter": "n_rbf",
        "value": best["n_rbf"],
        "grid": [4, 8],
        "edge": "largest" if upper else "smallest",
        "extend": "up" if upper else "down",
        "try": 12 if upper else 1,
    }
    messages = [str(w.message) for w in caught if w.category is GridEdgeWarning]
    assert len(messages) == 1
    assert "n_rbf" in messages[0] and "[4, 8]" in messages[0]
    assert f"extend the grid {'up' if upper else 'down'}" in messages[0]


def test_selection_inside_its_grids_or_on_one_value_grids_is_silent():
    """A choice strictly inside every grid, or grids of a single value, is no edge."""
    chosen = {"n_rbf": 20, "reg": 1e-3, "rbf_scale": 4.0}
    assert grid_edges(chosen, {"n_rbf": [10, 20, 30], "reg": [1e-3], "rbf_scale": [2, 4, 8]}) == []
    X, edges = _sphere_cap()
    with warnings.catch_warnings():
        warnings.simplefilter("error", GridEdgeWarning)
        model, _ = select_model(X, edges, 2, n_rbf_grid=(4,), reg_grid=(1e-3,), n_restarts=1)
    assert model.grid_edges_ == []


def test_edges_of_log_spaced_grids_suggest_the_next_decade():
    """The user's arm chose rbf_scale 8 of [2, 4, 8] and λ 1e-4 of [1e-4, 1e-3]."""
    chosen = {"n_rbf": 30, "reg": 1e-4, "rbf_scale": 8.0}
    found = grid_edges(
        chosen, {"n_rbf": [10, 20, 30], "reg": [1e-3, 1e-4], "rbf_scale": [2.0, 4.0, 8.0]}
    )
    assert [(e["parameter"], e["extend"]) for e in found] == [
        ("n_rbf", "up"),
        ("reg", "down"),
        ("rbf_scale", "up"),
    ]
    assert [e["try"] for e in found] == pytest.approx([40, 1e-5, 16.0])


# --- one default of restarts --------------------------------------------------------------------
def test_cli_learn_restarts_default_is_the_api_default():
    """``drake-manifold learn`` without ``--restarts`` fits with LearnSettings' restarts."""
    from drake_manifold.cli.main import build_parser

    args = build_parser().parse_args(
        ["learn", "--skill", "tests/arm7_skill.py:SevenDofReach", "--demos", "d.npz"]
    )
    assert args.restarts == LearnSettings().n_restarts


# --- figures of a 3-D task ----------------------------------------------------------------------
def _task_axis_labels(fig) -> set[str]:
    """The axis labels of the figure's 2-D (task-space) panels."""
    return {
        label
        for ax in fig.axes
        if getattr(ax, "name", "") != "3d"
        for label in (ax.get_xlabel(), ax.get_ylabel())
    }


def _reach_3d():
    """A 3-D task (hand_x, hand_y, hand_z) whose poses are a 4-joint lift of the goals."""
    from types import SimpleNamespace

    from drake_manifold.learning.lsml import TangentSpaceModel
    from drake_manifold.skills.demos import DemoSet
    from drake_manifold.skills.skill import TaskRegion

    g = np.linspace(0.0, 1.0, 4)
    x = np.stack(np.meshgrid(g, g, 2 * g, indexing="ij"), axis=-1).reshape(-1, 3)
    q = np.c_[x, np.sin(x.sum(axis=1))]
    trajectory = np.repeat(np.arange(16), 4)
    names = ("hand_x", "hand_y", "hand_z")
    demos = DemoSet(q, x, trajectory, metadata={"task_names": list(names)})
    edges = np.c_[np.arange(63), np.arange(1, 64)]
    model = TangentSpaceModel(3, n_rbf=4, n_restarts=1, n_iter=5, random_state=0).fit(q, edges)
    region = TaskRegion(np.zeros(3), np.array([1.0, 1.0, 2.0]))
    manifold = SimpleNamespace(
        support_q=q,
        support_x=x,
        metadata={"graph_edges": edges.tolist()},
        region=region,
        model=model,
        skill_name="reach_3d",
    )
    skill = SimpleNamespace(
        name="reach_3d", task_names=names, region=region, task_map=lambda p: p[..., :3]
    )
    return demos, manifold, skill


def test_figures_of_a_three_dimensional_task_show_every_task_axis():
    """A user's 7-DoF reach has hand_x, hand_y, hand_z: both figures must draw hand_z too,
    each task panel labelled from the task names."""
    from drake_manifold.visualization import figures as viz

    demos, manifold, skill = _reach_3d()
    fig = viz.draw_manifold_figure(demos, manifold)
    assert {"hand_x", "hand_y", "hand_z"} <= _task_axis_labels(fig)
    paths = {
        f"{kind}_paths": demos.q[None, :3, None].repeat(5, axis=2) for kind in ("interp", "extrap")
    }
    report = {
        "interp_rmse_mean": 1e-3,
        "interp_rmse_std": 1e-4,
        "extrap_rmse_mean": 1e-2,
        "extrap_rmse_std": 1e-3,
        "planner_time_median_s": 1e-3,
        "task_goal_planner_time_median_s": 2e-3,
        "optimiser_time_median_s": 1e-2,
        "n_via_points": 5,
    }
    fig = viz.draw_evaluation_figure(report, paths, skill, grid_x=demos.x)
    assert {"hand_x", "hand_y", "hand_z"} <= _task_axis_labels(fig)
    path_panels = [ax for ax in fig.axes if ax.get_xlabel().startswith("hand_")]
    assert {(ax.get_xlabel(), ax.get_ylabel()) for ax in path_panels} == {
        ("hand_x", "hand_y"),
        ("hand_x", "hand_z"),
    }
    import matplotlib.pyplot as plt

    plt.close("all")


def test_task_planes_cover_every_axis():
    """The panels' axis pairs show each task axis at least once, in ceil(d / 2) panels."""
    from drake_manifold.visualization.figures import task_planes

    assert task_planes(1) == task_planes(2) == [(0, 1)]
    assert task_planes(3) == [(0, 1), (0, 2)]
    for d in range(2, 8):
        planes = task_planes(d)
        assert {k for pair in planes for k in pair} == set(range(d))
        assert len(planes) == (d + 1) // 2


# --- the baselines' memory ----------------------------------------------------------------------
def test_chart_fit_of_many_demos_holds_one_copy_of_its_system():
    """``bench --baselines --skill`` on a 7-DoF arm's 1000 demos peaked at 619 MB in the
    sensitivity chart's Hermite fit, several copies of its (n (1 + d))² system at once:
    the fit must hold about one (here n = 300, d = 3: an 11.5 MB system)."""
    import tracemalloc

    from drake_manifold.learning.chart import _Interpolant

    rng = np.random.default_rng(0)
    n, d, D = 300, 3, 7
    X = rng.uniform(-1.7, 1.7, (n, d))
    Q, G = rng.normal(size=(n, D)), rng.normal(size=(n, D, d))
    system_bytes = (n * (1 + d) + 1 + d) ** 2 * 8
    tracemalloc.start()
    try:
        chart = _Interpolant.fit(X, Q, G, eps2=8.0, ridge=1e-10)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 1.5 * system_bytes, f"peak {peak / 2**20:.1f} MB"
    # Still the interpolant through the values.
    assert np.abs(chart(X) - Q).max() < 1e-4 * np.abs(Q).max()
