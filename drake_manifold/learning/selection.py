"""Model selection of the LSML tangent model: a grid search by held-out error.

:func:`select_model` fits a :class:`~drake_manifold.learning.lsml.TangentSpaceModel` per
grid combination on the same held-out pairs and refits the best on all pairs. A chosen value
on the edge of its grid (the smallest or largest of two or more) is warned about with a
:class:`GridEdgeWarning` and recorded on the model (``grid_edges_``): the best value may lie
beyond the grid.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable
from typing import Any

import numpy as np

from drake_manifold.errors import InputError
from drake_manifold.learning.lsml import TangentSpaceModel
from drake_manifold.utils.progress import progress

__all__ = ["GridEdgeWarning", "grid_edges", "select_model"]

#: The grids :func:`select_model` searches, by the parameter each sets.
_GRIDS = ("n_rbf", "reg", "rbf_scale")


class GridEdgeWarning(UserWarning):
    """Model selection chose the smallest or largest value of a grid of two or more values,
    so the best value may lie beyond it: extend the grid that way and select again."""


def select_model(
    Q: np.ndarray,
    edges: np.ndarray,
    n_components: int,
    n_rbf_grid: Iterable[int] = (5, 10, 20),
    reg_grid: Iterable[float] = (1e-4, 1e-3, 1e-2),
    random_state: int | None = None,
    rbf_scale_grid: Iterable[float] | None = None,
    show_progress: bool = False,
    **kw: Any,
) -> tuple[TangentSpaceModel, list[dict[str, float]]]:
    """Grid-search ``n_rbf × reg (× rbf_scale)`` by held-out error; refit the best on all pairs.

    Every combination is fitted with the same seed, hence the same held-out pairs
    (``test_fraction``, default 0.2, must be > 0). ``rbf_scale_grid`` (default: only
    ``kw["rbf_scale"]`` or the model's default) adds the RBF width scale to the grid.
    ``show_progress``: a bar over the grid. ``kw`` are further :class:`TangentSpaceModel`
    parameters. Returns the best combination refitted
    on all pairs (its ``train_error_`` is on all pairs; its ``test_error_`` is the held-out
    error measured during selection; its ``grid_edges_`` the :func:`grid_edges` of the
    choice, each also warned about with a :class:`GridEdgeWarning`) and the table
    ``[{n_rbf, reg, rbf_scale, train_error, test_error}, …]`` in grid order.
    """
    for name in ("n_rbf", "reg", "n_components", "random_state"):
        if name in kw:
            raise InputError(f"select_model: pass {name} through its own argument, not **kw")
    test_fraction = kw.pop("test_fraction", 0.2)
    if not test_fraction > 0:
        raise InputError("select_model needs test_fraction > 0 to compare models")
    default_scale = kw.pop("rbf_scale", TangentSpaceModel(n_components).rbf_scale)
    scales = [default_scale] if rbf_scale_grid is None else list(rbf_scale_grid)
    if random_state is None:
        # One seed for the whole grid, so every combination sees the same held-out pairs.
        random_state = int(np.random.SeedSequence().generate_state(1)[0])
    grid = [(int(n), float(r), float(c)) for n in n_rbf_grid for r in reg_grid for c in scales]
    if not grid:
        raise InputError("select_model: n_rbf_grid, reg_grid and rbf_scale_grid must not be empty")
    table: list[dict[str, float]] = []
    for n_rbf, reg, scale in progress(
        grid, "LSML model selection", enabled=show_progress or bool(kw.get("verbose"))
    ):
        model = TangentSpaceModel(
            n_components,
            n_rbf=n_rbf,
            reg=reg,
            rbf_scale=scale,
            test_fraction=test_fraction,
            random_state=random_state,
            **kw,
        ).fit(Q, edges)
        table.append(
            {
                "n_rbf": n_rbf,
                "reg": reg,
                "rbf_scale": scale,
                "train_error": model.train_error_,
                "test_error": model.test_error_,
            }
        )
    best = min(range(len(table)), key=lambda i: table[i]["test_error"])
    final = TangentSpaceModel(
        n_components,
        n_rbf=table[best]["n_rbf"],
        reg=table[best]["reg"],
        rbf_scale=table[best]["rbf_scale"],
        test_fraction=0.0,
        random_state=random_state,
        **kw,
    ).fit(Q, edges)
    final.test_error_ = table[best]["test_error"]
    grids = {"n_rbf": n_rbf_grid, "reg": reg_grid, "rbf_scale": scales}
    final.grid_edges_ = grid_edges(table[best], {k: [row[k] for row in table] for k in grids})
    for edge in final.grid_edges_:
        warnings.warn(edge_message(edge), GridEdgeWarning, stacklevel=2)
    return final, table


def grid_edges(chosen: dict[str, float], grids: dict[str, Iterable[float]]) -> list[dict]:
    """The parameters of ``chosen`` (``{name: value}``) that sit on the edge of their grid in
    ``grids`` (``{name: values}``; a grid of fewer than two distinct values has no edge), in
    the order of ``grids``: ``[{"parameter", "value", "grid" (sorted, distinct), "edge"
    ("smallest" or "largest"), "extend" ("down" or "up"), "try" (a value one grid step
    beyond)}]``, JSON-ready. A step is the grid's last ratio for ``reg`` and ``rbf_scale``
    (log-spaced) and its last difference for ``n_rbf``."""
    edges = []
    for name, values in grids.items():
        grid = sorted({float(v) for v in values})
        value = float(chosen[name])
        if len(grid) < 2 or value not in (grid[0], grid[-1]):
            continue
        upper = value == grid[-1]
        inner = grid[-2] if upper else grid[1]
        if name == "n_rbf":
            beyond = max(1.0, value + (value - inner))
        else:
            beyond = value * (value / inner)
        as_number = int if name == "n_rbf" else float
        edges.append(
            {
                "parameter": name,
                "value": as_number(value),
                "grid": [as_number(v) for v in grid],
                "edge": "largest" if upper else "smallest",
                "extend": "up" if upper else "down",
                "try": as_number(beyond),
            }
        )
    return edges


def edge_message(edge: dict) -> str:
    """One line for a :func:`grid_edges` entry: the choice, its grid and which way to go."""
    grid = ", ".join(f"{v:g}" for v in edge["grid"])
    return (
        f"model selection chose {edge['parameter']} = {edge['value']:g}, the {edge['edge']} "
        f"of its grid [{grid}]: the best value may lie beyond it; extend the grid "
        f"{edge['extend']} (e.g. add {edge['try']:g}) and learn again"
    )
