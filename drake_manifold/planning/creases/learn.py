"""Learning a :class:`~drake_manifold.planning.creases.manifold.CreasedManifold` from demos:
one tangent chart (and optionally one sensitivity chart) per active set."""

from __future__ import annotations

import warnings

import numpy as np

from drake_manifold.errors import InputError, as_array
from drake_manifold.planning.creases.manifold import CreasedManifold
from drake_manifold.skills.constraints import active_tolerance, diagnose_creases

__all__ = ["UnchartedFaceWarning", "learn_creased_manifold"]


class UnchartedFaceWarning(UserWarning):
    """An active set of the demos got no chart (too few demos): no path can enter it."""


def learn_creased_manifold(
    skill,
    Q: np.ndarray,
    X: np.ndarray,
    trajectory: np.ndarray,
    fit_chart,
    k_neighbours: int = 6,
    n_via: int = 30,
    min_chart_demos: int = 8,
    metadata: dict | None = None,
    fit_face_chart=None,
) -> CreasedManifold:
    """One chart per active set of the demos ``Q`` (``(N, D)``, task values ``X``).

    ``fit_chart(Q_chart, edges) -> model`` fits a tangent model (e.g. a closure over
    ``drake_manifold.select_model``) on one chart's demos and their own
    neighbour graph. Active sets with fewer than ``min_chart_demos`` demos get no chart (a
    path entering one reports it). The diagnosis is of the graph over all demos.
    ``fit_face_chart(active_set, member) -> SensitivityChart | None`` (optional) fits the
    sensitivity chart of a charted set from the indices ``member`` of its demos in ``Q``.
    """
    from drake_manifold.learning.graph import build_neighbourhood_graph

    Q = as_array(Q, "poses", (None, None))
    X = as_array(X, "task values", (len(Q), None))
    trajectory = np.asarray(trajectory, dtype=int).reshape(len(Q))
    graph = build_neighbourhood_graph(X, trajectory, k=k_neighbours)
    diagnosis = diagnose_creases(skill, Q, X, graph.edges, tol=active_tolerance(skill))
    charts, face_charts = {}, {}
    for index, active in enumerate(diagnosis.active_sets):
        member = np.flatnonzero(diagnosis.labels == index)
        if len(member) < min_chart_demos:
            continue
        sub = build_neighbourhood_graph(X[member], trajectory[member], k=k_neighbours)
        charts[active] = fit_chart(Q[member], sub.edges)
        face = None if fit_face_chart is None else fit_face_chart(active, member)
        if face is not None:
            face_charts[active] = face
    if not charts:
        raise InputError(
            f"no active set has {min_chart_demos} demos or more: {diagnosis.message()}"
        )
    manifold = CreasedManifold(
        skill,
        charts,
        Q,
        X,
        diagnosis.labels,
        diagnosis.active_sets,
        n_via=n_via,
        diagnosis=diagnosis,
        # The graph of all demos, which the diagnosis read (the figures draw it).
        metadata={
            **(metadata or {}),
            "graph": graph.describe(),
            "graph_edges": graph.edges.tolist(),
        },
        face_charts=face_charts,
    )
    counts = np.bincount(diagnosis.labels, minlength=len(diagnosis.active_sets))
    missing = [
        f"{list(active)} ({n} demos)"
        for active, n in zip(diagnosis.active_sets, counts)
        if not manifold.has_chart(active)
    ]
    if missing:
        warnings.warn(
            f"{skill.name}: no chart for active set {', '.join(missing)}: a chart needs "
            f"{min_chart_demos} demos or more, and no path can be planned into a set without "
            "one; more demos (a finer grid) would chart it",
            UnchartedFaceWarning,
            stacklevel=2,
        )
    return manifold
