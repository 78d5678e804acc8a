"""The inequality constraints of a skill, as facts of its poses.

At an optimum of ``min J(q) s.t. f(q) = x, g(q) >= 0`` with active set ``A``, the pose
satisfies the KKT conditions ``∇J + J_fᵀλ + J_Aᵀμ = 0``, ``f = x``, ``g_A = 0``. Where ``A``
changes across the task region the manifold of optimal poses has a *crease*
(docs/DESIGN.md §10). This module gives, for any skill:

* the inequality margins at a pose and their batched Jacobians and Hessians
  (:func:`inequality_margins`, :func:`margin_batch`, :func:`margin_jacobian_batch`,
  :func:`margin_hessian_batch`) and the batched task Jacobian;
* active sets (:func:`active_set`, :func:`pose_active_sets`) and the KKT multipliers and
  residual of a pose (:func:`kkt_multipliers`, :func:`kkt_residual`);
* the diagnosis of a set of demos: how many distinct active sets there are and which
  neighbour-graph edges cross a switch (:func:`diagnose_creases`, :class:`CreaseWarning`).

A skill used here provides ``task_map``, ``task_jacobian``, ``constraint_margins(q) ->
dict[str, float]`` (``>= 0`` feasible; without it the joint limits ``joint_lower``/
``joint_upper`` are the inequalities) and, for KKT residuals, ``cost_gradient(q) -> (D,)``.
Optional batched hooks make the crease planner fast: ``margin_array(Q, names)``,
``margin_gradients(Q, names)``, ``margin_hessians(Q, names)``, ``task_jacobians(Q)`` and a
``cost_gradient`` that takes ``(N, D)`` (``cost_gradient_is_batched = True``). Every
:class:`~drake_manifold.skills.ik.DrakeIKSkill` derives all but ``task_jacobians`` from its
own program. A skill's ``active_tol`` decides what is active (:func:`active_tolerance`).
Learning and planning use these facts (``drake_manifold.learn_creased_manifold``).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from drake_manifold.errors import InputError, as_array

__all__ = [
    "ACTIVE_TOLERANCE",
    "ActiveSet",
    "CreaseDiagnosis",
    "CreaseWarning",
    "active_set",
    "active_tolerance",
    "all_inequality_names",
    "cost_gradient",
    "diagnose_creases",
    "inequality_margins",
    "kkt_multipliers",
    "kkt_residual",
    "margin_batch",
    "margin_hessian_batch",
    "margin_jacobian",
    "margin_jacobian_batch",
    "margin_values",
    "path_violation",
    "pose_active_sets",
    "task_jacobian_batch",
    "warn_if_creased",
]

#: A margin at or below this counts as active (radians or metres); SNOPT's feasibility
#: tolerance is 1e-12, so active constraints of demos sit far below it.
ACTIVE_TOLERANCE = 1e-7
#: Step of the central differences of margins (joint units).
_FD_STEP = 1e-6
#: Difference step of the margins' second derivatives (radians): the face projector's
#: derivative.
_HESSIAN_FD_STEP = 1e-5

#: The names of the active inequalities of a pose, sorted.
ActiveSet = tuple[str, ...]


class CreaseWarning(UserWarning):
    """One smooth model is fitted across demos whose active constraint sets differ."""


# --------------------------------------------------------------------------------------
# Margins, active sets, KKT
# --------------------------------------------------------------------------------------


def inequality_margins(skill, q: np.ndarray) -> dict[str, float]:
    """The skill's inequality margins at pose ``q`` (``(D,)``): name -> margin, ``>= 0`` ok.

    Uses ``skill.constraint_margins`` (every :class:`~drake_manifold.skills.ik.DrakeIKSkill` has
    it) when the skill has it, else its joint limits
    (``joint_lower:<joint>``/``joint_upper:<joint>``, radians).
    """
    own = getattr(skill, "constraint_margins", None)
    if callable(own):
        return own(q)
    q = np.asarray(q, dtype=float)
    out = {}
    for name, lo, hi, value in zip(skill.joint_names, skill.joint_lower, skill.joint_upper, q):
        out[f"joint_lower:{name}"] = float(value - lo)
        out[f"joint_upper:{name}"] = float(hi - value)
    return out


def active_tolerance(skill, tol: float | None = None) -> float:
    """The margin at or below which an inequality of ``skill`` is active: ``tol`` when
    given, else the skill's ``active_tol`` (every DrakeIKSkill has one), else
    :data:`ACTIVE_TOLERANCE`."""
    if tol is not None:
        return float(tol)
    return float(getattr(skill, "active_tol", ACTIVE_TOLERANCE))


def active_set(margins: dict[str, float], tol: float = ACTIVE_TOLERANCE) -> ActiveSet:
    """Sorted names of the inequalities with margin ``<= tol``."""
    return tuple(sorted(name for name, value in margins.items() if value <= tol))


def margin_values(skill, q: np.ndarray, names: Sequence[str]) -> np.ndarray:
    """The margins of ``names`` at ``q`` as an array ``(len(names),)``."""
    return margin_batch(skill, np.asarray(q, dtype=float)[None], names)[0]


def margin_batch(skill, Q: np.ndarray, names: Sequence[str]) -> np.ndarray:
    """Margins of ``names`` at every pose of ``Q`` (``(N, D)``), shape ``(N, len(names))``.

    Uses the skill's vectorised ``margin_array(Q, names)`` when it has one (the planner's
    hot loop), else one ``constraint_margins`` call per pose.
    """
    Q = np.asarray(Q, dtype=float)
    fast = getattr(skill, "margin_array", None)
    if callable(fast):
        return np.asarray(fast(Q, list(names)), dtype=float).reshape(len(Q), len(names))
    out = np.empty((len(Q), len(names)))
    for i, q in enumerate(Q):
        margins = inequality_margins(skill, q)
        out[i] = [margins[n] for n in names]
    return out


def margin_jacobian(skill, q: np.ndarray, names: Sequence[str]) -> np.ndarray:
    """``d g_names / dq`` by central differences, shape ``(len(names), D)``."""
    return margin_jacobian_batch(skill, np.asarray(q, dtype=float)[None], names)[0]


def margin_jacobian_batch(skill, Q: np.ndarray, names: Sequence[str]) -> np.ndarray:
    """``d g_names / dq`` at every pose of ``Q`` (``(N, D)``), shape ``(N, len(names), D)``:
    the skill's ``margin_gradients(Q, names)`` when it has one, else central differences
    in one batched margin call."""
    Q = np.asarray(Q, dtype=float)
    N, D = Q.shape
    fast = getattr(skill, "margin_gradients", None)
    if callable(fast):
        return np.asarray(fast(Q, list(names)), dtype=float).reshape(N, len(names), D)
    steps = _FD_STEP * np.eye(D)
    probes = np.concatenate([Q[:, None] + steps[None], Q[:, None] - steps[None]], axis=1)
    values = margin_batch(skill, probes.reshape(-1, D), names).reshape(N, 2, D, len(names))
    return ((values[:, 0] - values[:, 1]) / (2 * _FD_STEP)).transpose(0, 2, 1)


def margin_hessian_batch(
    skill, Q: np.ndarray, names: Sequence[str], step: float = _HESSIAN_FD_STEP
) -> np.ndarray:
    """``d² g_names / dq²`` at every pose of ``Q`` (``(N, D)``), shape
    ``(N, len(names), D, D)`` (``[n, k, i, b] = ∂²g_k / ∂q_i ∂q_b``): the skill's
    ``margin_hessians(Q, names)`` when it has one, else central differences of
    :func:`margin_jacobian_batch` with ``step`` (radians)."""
    Q = np.asarray(Q, dtype=float)
    N, D = Q.shape
    fast = getattr(skill, "margin_hessians", None)
    if callable(fast):
        return np.asarray(fast(Q, list(names)), dtype=float).reshape(N, len(names), D, D)
    steps = step * np.eye(D)
    probes = np.concatenate([Q[:, None] + steps, Q[:, None] - steps], axis=1)
    G = margin_jacobian_batch(skill, probes.reshape(-1, D), names).reshape(N, 2, D, -1, D)
    return ((G[:, 0] - G[:, 1]) / (2 * step)).transpose(0, 2, 3, 1)


def task_jacobian_batch(skill, Q: np.ndarray) -> np.ndarray:
    """``J(q)`` at every pose of ``Q`` (``(N, D)``), shape ``(N, d, D)`` (the skill's
    vectorised ``task_jacobians`` when it has one)."""
    Q = np.asarray(Q, dtype=float)
    fast = getattr(skill, "task_jacobians", None)
    if callable(fast):
        return np.asarray(fast(Q), dtype=float)
    return np.stack([np.asarray(skill.task_jacobian(q), dtype=float) for q in Q])


def cost_gradient(skill, q: np.ndarray) -> np.ndarray:
    """``∇J(q)`` (``(D,)``) from the skill's ``cost_gradient``; :class:`InputError` when the
    skill has none (crease points and KKT residuals need it)."""
    grad = getattr(skill, "cost_gradient", None)
    if not callable(grad):
        raise InputError(
            f"skill {getattr(skill, 'name', skill)!r} has no cost_gradient(q): crease points "
            "and KKT residuals need the gradient of its cost"
        )
    return np.asarray(grad(q), dtype=float)


def _constraint_rows(skill, q: np.ndarray, active: Sequence[str]) -> np.ndarray:
    """The task Jacobian stacked on the margins' gradients of ``active``, ``(d + |A|, D)``."""
    rows = [np.asarray(skill.task_jacobian(q), dtype=float)]
    if active:
        rows.append(margin_jacobian(skill, q, active))
    return np.vstack(rows)


def kkt_multipliers(skill, q: np.ndarray, active: Sequence[str]) -> tuple[np.ndarray, float]:
    """Least-squares multipliers ``ν = (λ, μ_A)`` of ``∇J = J_fᵀλ + J_Aᵀμ`` at ``q``.

    With margins ``g >= 0`` an optimum has ``μ >= 0``. Returns ``(ν, residual)``, the
    residual ``‖∇J - Gᵀν‖`` being the first-order optimality error (cost units per radian).
    """
    rows = _constraint_rows(skill, q, active)
    grad = cost_gradient(skill, q)
    nu = np.linalg.lstsq(rows.T, grad, rcond=None)[0]
    return nu, float(np.linalg.norm(grad - rows.T @ nu))


def kkt_residual(skill, q: np.ndarray, active: Sequence[str]) -> float:
    """``‖∇J - J_fᵀλ - J_Aᵀμ‖`` with the best multipliers: 0 at a KKT point with set ``A``."""
    return kkt_multipliers(skill, q, active)[1]


# --------------------------------------------------------------------------------------
# Diagnosis
# --------------------------------------------------------------------------------------


@dataclass
class CreaseDiagnosis:
    """Active sets of a set of demo poses and where they switch.

    Attributes:
        active_sets: the distinct active sets, most frequent first.
        labels: ``(N,)`` index into ``active_sets`` of each demo pose.
        switching_edges: ``(M, 2)`` neighbour-graph edges whose ends have different sets.
        switch_points: ``(M, d)`` task-space midpoints of those edges (task units).
    """

    active_sets: list[ActiveSet]
    labels: np.ndarray
    switching_edges: np.ndarray
    switch_points: np.ndarray

    @property
    def n_active_sets(self) -> int:
        return len(self.active_sets)

    @property
    def counts(self) -> list[int]:
        return np.bincount(self.labels, minlength=self.n_active_sets).tolist()

    @property
    def has_creases(self) -> bool:
        return self.n_active_sets > 1

    def message(self) -> str:
        """One plain sentence per finding."""
        parts = [
            f"{c} poses with {'{' + ', '.join(s) + '}' if s else 'no constraint'} active"
            for s, c in zip(self.active_sets, self.counts)
        ]
        text = f"{self.n_active_sets} active set(s): " + "; ".join(parts)
        if self.has_creases:
            text += (
                f". {len(self.switching_edges)} neighbour edges cross a switch of the active "
                "set: the manifold has a crease there"
            )
        return text

    def describe(self, labels: bool = True) -> dict:
        """JSON-ready summary (the per-pose labels too with ``labels``)."""
        return {
            "n_active_sets": self.n_active_sets,
            "active_sets": [list(s) for s in self.active_sets],
            "counts": self.counts,
            **({"labels": self.labels.tolist()} if labels else {}),
            "switching_edges": self.switching_edges.tolist(),
            "switch_points": self.switch_points.tolist(),
        }


def pose_active_sets(skill, Q: np.ndarray, tol: float | None = None) -> list[ActiveSet]:
    """The active set of each pose of ``Q`` (``(N, D)``), with :func:`active_tolerance`
    (the skill's ``active_tol`` unless ``tol`` is given), from one batched margins call."""
    Q = as_array(Q, "poses", (None, None))
    tol = active_tolerance(skill, tol)
    names = all_inequality_names(skill, Q[0]) if len(Q) else []
    rows = margin_batch(skill, Q, names).tolist() if names else [[] for _ in Q]
    return [active_set(dict(zip(names, row)), tol) for row in rows]


def diagnose_creases(
    skill, Q: np.ndarray, X: np.ndarray, edges: np.ndarray, tol: float | None = None
) -> CreaseDiagnosis:
    """Active sets of the demo poses ``Q`` (``(N, D)``, task values ``X`` ``(N, d)``) and
    the edges of the neighbour graph ``edges`` (``(M, 2)``) that cross a switch (active:
    margin at most :func:`active_tolerance` of the skill, or ``tol``)."""
    Q = as_array(Q, "poses", (None, None))
    X = as_array(X, "task values", (len(Q), None))
    edges = np.asarray(edges, dtype=int).reshape(-1, 2)
    sets = pose_active_sets(skill, Q, tol)
    distinct = sorted(set(sets), key=lambda s: (-sets.count(s), s))
    index = {s: i for i, s in enumerate(distinct)}
    labels = np.array([index[s] for s in sets], dtype=int)
    crossing = edges[labels[edges[:, 0]] != labels[edges[:, 1]]] if len(edges) else edges
    points = 0.5 * (X[crossing[:, 0]] + X[crossing[:, 1]]) if len(crossing) else np.empty((0, 2))
    return CreaseDiagnosis(distinct, labels, crossing, points.reshape(-1, X.shape[1]))


def warn_if_creased(diagnosis: CreaseDiagnosis, what: str = "one smooth tangent model") -> bool:
    """Warn (:class:`CreaseWarning`) when ``what`` is fitted across a switch; True if so."""
    if not diagnosis.has_creases:
        return False
    warnings.warn(
        CreaseWarning(
            f"{what} is fitted across a switch of the active constraints ({diagnosis.message()})."
            " It assumes a smooth manifold and will be inaccurate near the crease; learn one "
            "chart per active set instead (drake_manifold.learn_creased, or "
            "drake-manifold learn --creased)"
        ),
        stacklevel=2,
    )
    return True


def all_inequality_names(skill, q: np.ndarray) -> list[str]:
    """Names of every inequality of the skill (from one margins call at ``q``)."""
    return list(inequality_margins(skill, q).keys())


def path_violation(skill, path: np.ndarray) -> float:
    """Largest inequality violation over the via points of ``path`` (``(n, D)``); 0 if none."""
    path = np.asarray(path, dtype=float)
    worst = margin_batch(skill, path, all_inequality_names(skill, path[0])).min()
    return max(0.0, -float(worst))
