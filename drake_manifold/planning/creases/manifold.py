"""Creased skill manifolds: skills whose active inequality constraints change across the region.

At an optimum of ``min J(q) s.t. f(q) = x, g(q) >= 0`` with active set ``A``, the pose
satisfies the KKT conditions ``∇J + J_fᵀλ + J_Aᵀμ = 0``, ``f = x``, ``g_A = 0``. Where ``A``
changes the manifold of optimal poses is continuous but its tangent jumps: a *crease*.
One smooth tangent model fitted across it is wrong on both sides (docs/DESIGN.md §10).
This module

* diagnoses: the active set of every demo (from the skill's ``constraint_margins``),
  how many distinct sets there are and which graph edges cross a switch
  (:func:`diagnose_creases`, :class:`CreaseWarning`);
* locates the switching surface exactly: the crease point on a task-space segment solves
  the KKT conditions of the smaller active set together with the switching constraint at
  zero (:func:`crease_point`);
* keeps constraints: via points are projected onto their active face with the task value
  held (:func:`project_to_face`);
* plans on a piecewise manifold, one LSML chart per active set
  (:class:`CreasedManifold`): a path is planned in every chart it passes through and the
  pieces join at exact crease points.

A skill used here provides ``task_map``, ``task_jacobian``, ``constraint_margins(q) ->
dict[str, float]`` (``>= 0`` feasible; without it the joint limits ``joint_lower``/
``joint_upper`` are the inequalities) and, for crease points and KKT residuals,
``cost_gradient(q) -> (D,)``.
"""

from __future__ import annotations

import os
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np
from scipy.linalg import lapack
from scipy.spatial import cKDTree

from drake_manifold.errors import DataFileError, InputError, as_array
from drake_manifold.io.files import load_npz, require_arrays, save_npz
from drake_manifold.planning.creases.joined import joined_planner, solve_joined_pieces
from drake_manifold.planning.geodesic import (
    GeodesicPlanner,
    GeodesicResult,
    TaskGoalResult,
    _identity,
    _resample,
    path_length,
)

#: Kind and format version of a saved :class:`CreasedManifold`.
CREASED_KIND = "creased_manifold"
CREASED_VERSION = 1
#: A margin at or below this counts as active (radians or metres); SNOPT's feasibility
#: tolerance is 1e-12, so active constraints of demos sit far below it.
ACTIVE_TOLERANCE = 1e-7
#: Step of the central differences of margins (joint units).
_FD_STEP = 1e-6
#: Tolerance of the face-projection Newton iteration (task and margin units).
_NEWTON_TOL = 1e-12
#: Residual at which the crease-point iteration stops: the finite-difference Jacobian's
#: noise floor is near 1e-10, and the next Newton step would be below 1e-10 rad.
_CREASE_TOL = 1e-10
#: A crease-point Newton step this short (joint units, and ``s``) is the last: the residual
#: after it is O(step²) (below 1e-14 on every step of the arm examples' queries, where
#: the next call would have met _CREASE_TOL).
_CREASE_LAST_STEP = 1e-7
#: Relative size of ``R``'s smallest diagonal entry below which a QR least-squares step
#: counts as rank-deficient (the crease point then falls back to the SVD).
_RANK_RTOL = 1e-10
#: A face-projection step below this (joint units) lets the next reuse its Jacobian.
_CHORD_RADIUS = 1e-4
#: Up to this many support demos, nearest-demo look-ups compare against every demo at once.
_BRUTE_FORCE_DEMOS = 256
#: Face-projection Newton steps all below this (joint units) are the last: the residual
#: after them is O(step²), far below _NEWTON_TOL, so the check that would follow is skipped
#: (the geodesic's via points on a face start ~1e-10 off it).
_LAST_PROJECTION_STEP = 1e-8
#: Difference step of the face projector's derivative (radians).
_FACE_FD_STEP = 1e-5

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
    skill, Q: np.ndarray, names: Sequence[str], step: float = _FACE_FD_STEP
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


def _cost_gradient(skill, q: np.ndarray) -> np.ndarray:
    grad = getattr(skill, "cost_gradient", None)
    if not callable(grad):
        raise InputError(
            f"skill {getattr(skill, 'name', skill)!r} has no cost_gradient(q): crease points "
            "and KKT residuals need the gradient of its cost"
        )
    return np.asarray(grad(q), dtype=float)


def _constraint_rows(skill, q: np.ndarray, active: Sequence[str]) -> np.ndarray:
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
    grad = _cost_gradient(skill, q)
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


def pose_active_sets(skill, Q: np.ndarray, tol: float = ACTIVE_TOLERANCE) -> list[ActiveSet]:
    """The active set of each pose of ``Q`` (``(N, D)``)."""
    Q = as_array(Q, "poses", (None, None))
    return [active_set(inequality_margins(skill, q), tol) for q in Q]


def diagnose_creases(
    skill, Q: np.ndarray, X: np.ndarray, edges: np.ndarray, tol: float = ACTIVE_TOLERANCE
) -> CreaseDiagnosis:
    """Active sets of the demo poses ``Q`` (``(N, D)``, task values ``X`` ``(N, d)``) and
    the edges of the neighbour graph ``edges`` (``(M, 2)``) that cross a switch."""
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
            "chart per active set instead (drake_manifold.planning.creases.manifold.learn_creased_manifold)"
        ),
        stacklevel=2,
    )
    return True


# --------------------------------------------------------------------------------------
# Exact crease points and face projection
# --------------------------------------------------------------------------------------


@dataclass
class CreasePoint:
    """Where a task-space segment ``x_a -> x_b`` crosses the switching surface.

    ``s``: position along the segment (0 at ``x_a``); ``x``: the task value; ``q`` the
    optimal pose there (``(D,)``), at which both adjacent charts agree; ``converged``
    whether the Newton iteration met its tolerance; ``residual`` its final residual
    (after a last step too short to evaluate again, the residual's first-order update).
    """

    s: float
    x: np.ndarray
    q: np.ndarray
    converged: bool
    residual: float
    iterations: int


def _spd_solve(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A⁻¹ B`` for batches of symmetric positive definite ``A`` (``(N, k, k)``, ``B``
    ``(N, k, m)``): a division for ``k = 1`` (LAPACK's batched call costs more in overhead
    than the arithmetic), ``np.linalg.solve`` otherwise (as fast as a closed form at
    ``k = 2``)."""
    if A.shape[1] == 1:
        return B / A
    return np.linalg.solve(A, B)


class _CreaseResidual:
    """The crease conditions on the segment ``x_a + s dx`` as a batched function of
    ``Z = (q, s)`` rows (``(N, D + 1)`` -> ``(N, d + |C| + 1 + D)``): the task, the margins
    of ``common`` and ``switching``, and the stationarity ``∇J - Gᵀν`` of the smaller set
    (``G`` the task Jacobian and the ``common`` margins' gradients, ``ν`` least squares).
    What does not change between Newton iterations is looked up once."""

    def __init__(self, skill, x_a, dx, common: Sequence[str], switching: str):
        self.skill, self.x_a, self.dx = skill, x_a, dx
        self.common = list(common)
        self.names = self.common + [switching]
        self.gradient = getattr(skill, "cost_gradient", None)
        if not callable(self.gradient):
            _cost_gradient(skill, x_a)  # raises the plain error
        self.batched = bool(getattr(skill, "cost_gradient_is_batched", False))

    def __call__(self, Z: np.ndarray) -> np.ndarray:
        skill = self.skill
        Q, s = Z[:, :-1], Z[:, -1]
        rows = task_jacobian_batch(skill, Q)
        if self.common:
            rows = np.concatenate([rows, margin_jacobian_batch(skill, Q, self.common)], axis=1)
        if self.batched:
            grad = np.asarray(self.gradient(Q), dtype=float)
        else:
            grad = np.stack([np.asarray(self.gradient(q), dtype=float) for q in Q])
        # Least-squares multipliers of grad = Gᵀν by the normal equations (G has full row
        # rank away from singular poses).
        rows_t = rows.transpose(0, 2, 1)
        nu = _spd_solve(rows @ rows_t, rows @ grad[:, :, None])
        stat = grad - (rows_t @ nu)[..., 0]
        out = np.empty((len(Z), self.x_a.size + len(self.names) + Q.shape[1]))
        d, k = self.x_a.size, self.x_a.size + len(self.names)
        np.subtract(skill.task_map(Q), self.x_a, out=out[:, :d])
        out[:, :d] -= s[:, None] * self.dx
        out[:, d:k] = margin_batch(skill, Q, self.names)
        out[:, k:] = stat
        return out


def _crease_residual(skill, Z, x_a, dx, common, switching):
    """Residuals ``(N, d + |C| + 1 + D)`` of the crease conditions at ``Z = (q, s)`` rows."""
    return _CreaseResidual(skill, x_a, dx, common, switching)(Z)


def _least_squares_step(jac: np.ndarray, r: np.ndarray) -> np.ndarray:
    """``argmin ‖jac·step + r‖`` (``jac`` ``(m, n)``): LAPACK's QR least squares
    (``dgels``, a microsecond where ``np.linalg.lstsq`` costs ten in overhead) when
    ``jac`` is well conditioned (``R``'s diagonal within ``1e10`` of its largest entry),
    else ``lstsq``'s SVD and its minimum-norm answer, as before."""
    m, n = jac.shape
    if m >= n:
        lqr, x, info = lapack.dgels(jac, -r[:, None])
        diag = np.abs(np.diagonal(lqr)[:n])
        if info == 0 and diag.min() > _RANK_RTOL * diag.max():
            return x[:n, 0]
    return np.linalg.lstsq(jac, -r, rcond=None)[0]


def crease_point(
    skill,
    x_a: np.ndarray,
    x_b: np.ndarray,
    common: Sequence[str],
    switching: str,
    q0: np.ndarray,
    s0: float,
    max_iter: int = 25,
) -> CreasePoint:
    """The crease point on ``x_a -> x_b`` where constraint ``switching`` starts or stops
    binding, the constraints ``common`` staying active.

    It solves the KKT conditions of the smaller set (stationarity with ``common`` only,
    i.e. the switching multiplier is 0) together with ``g_switching(q) = 0``, the task
    ``f(q) = x_a + s (x_b - x_a)``: ``D + 1`` unknowns ``(q, s)``, solved by Gauss-Newton
    from ``(q0, s0)``, e.g. a demo next to the switch. Its Jacobian comes from central
    differences, evaluated with the residual in one batched call per iteration. A step
    below ``_CREASE_LAST_STEP`` is taken as the last one without a further call; the
    residual reported is then its first-order update (error O(step²)).
    """
    x_a, x_b = np.asarray(x_a, float), np.asarray(x_b, float)
    dx = x_b - x_a
    residual = _CreaseResidual(skill, x_a, dx, common, switching)
    z = np.append(np.asarray(q0, dtype=float), float(s0))
    n = z.size
    # The point itself and its central-difference probes, as offsets of one batch.
    offsets = np.concatenate([np.zeros((1, n)), _FD_STEP * np.eye(n), -_FD_STEP * np.eye(n)])
    norm, best_z, step, alpha, it = np.inf, z, np.zeros(n), 1.0, 0
    # One batched residual call per iteration: the point itself and its difference probes.
    while it < max_iter:
        it += 1
        values = residual(z + offsets)
        r_norm = float(np.linalg.norm(values[0]))
        if not r_norm < norm:  # no decrease (or not finite): shorten the last step
            alpha *= 0.5
            if alpha < 1e-3:
                break
            z = best_z + alpha * step
            continue
        best_z, norm, alpha = z, r_norm, 1.0
        if norm <= _CREASE_TOL:
            break
        jac = ((values[1 : n + 1] - values[n + 1 :]) / (2 * _FD_STEP)).T
        step = _least_squares_step(jac, values[0])
        z = best_z + step
        if it < max_iter and float(np.abs(step).max()) <= _CREASE_LAST_STEP:
            # So short a Newton step lands within O(|step|²) ~ 1e-14 of a root: take it
            # without another residual call (the residual is its first-order update).
            best_z, norm = z, float(np.linalg.norm(values[0] + jac @ step))
            break
    z = best_z
    q, s = z[:-1], float(z[-1])
    # Finite differences floor the residual near 1e-10; accept what a demo's KKT check would.
    return CreasePoint(s, x_a + s * dx, q, bool(norm <= 1e-8), norm, it)


def project_to_face(
    skill, q: np.ndarray, names: Sequence[str], x: np.ndarray | None = None, max_iter: int = 10
) -> np.ndarray:
    """The pose nearest ``q`` with the inequalities ``names`` at zero margin and task value
    ``x`` (default ``f(q)``): Gauss-Newton with minimum-norm steps, ``(D,) -> (D,)``."""
    q = np.asarray(q, dtype=float)
    X = None if x is None else np.asarray(x, dtype=float)[None]
    return project_batch_to_face(skill, q[None], names, X, max_iter)[0]


def project_batch_to_face(
    skill, Q: np.ndarray, names: Sequence[str], X: np.ndarray | None = None, max_iter: int = 10
) -> np.ndarray:
    """:func:`project_to_face` for every pose of ``Q`` (``(N, D)``) at once, same ``names``;
    ``X`` (``(N, d)``) the task values to hold (default ``f(Q)``)."""
    Q = np.array(Q, dtype=float, copy=True)
    if not names or not len(Q):
        return Q
    names = list(names)
    task_now = None
    if X is None:
        # The task values to hold are the poses' own: the first residual's task part is 0.
        X = np.asarray(skill.task_map(Q), dtype=float)
        task_now = np.zeros_like(X)
    else:
        X = np.asarray(X, float)
    todo = np.arange(len(Q))  # the poses not yet on their face: converged ones stop moving
    inverse, small = None, None  # the last step's (pseudo-)inverse, and which steps were small
    for _ in range(max_iter):
        P = Q[todo]
        task = skill.task_map(P) - X[todo] if task_now is None else task_now
        task_now = None
        r = np.concatenate([task, margin_batch(skill, P, names)], axis=1)
        moving = np.max(np.abs(r), axis=1) > _NEWTON_TOL
        if not moving.any():
            break
        todo, P, r = todo[moving], P[moving], r[moving]
        chord = inverse is not None and bool(small[moving].all())
        if chord:
            # After a step below _CHORD_RADIUS the Jacobian has moved by as little: the
            # old inverse's (chord) step leaves an error of the two steps' product.
            inverse = inverse[moving]
        else:
            inverse = _step_inverse(
                np.concatenate(
                    [task_jacobian_batch(skill, P), margin_jacobian_batch(skill, P, names)], 1
                )
            )
        if inverse is None:  # more conditions than joints: least squares per pose
            rows = np.concatenate(
                [task_jacobian_batch(skill, P), margin_jacobian_batch(skill, P, names)], 1
            )
            step = np.stack([np.linalg.lstsq(a, b, rcond=None)[0] for a, b in zip(rows, r)])
        else:
            step = (inverse @ r[:, :, None])[..., 0]
        size = np.abs(step).max(axis=1)
        Q[todo] = P - step
        if not chord and size.max() <= _LAST_PROJECTION_STEP:
            # Newton steps this short leave O(step²) ~ 1e-16: the check would pass.
            break
        small = size <= _CHORD_RADIUS
    return Q


def _step_inverse(rows: np.ndarray) -> np.ndarray | None:
    """The minimum-norm Gauss-Newton step's matrix for condition Jacobians ``rows``
    (``(N, k, D)``): ``rows⁻¹`` when square, ``rowsᵀ (rows rowsᵀ)⁻¹`` when ``k < D``, None
    when ``k > D`` (no exact solution)."""
    k, D = rows.shape[1:]
    if k == D:
        return np.linalg.inv(rows)
    if k < D:
        rows_t = rows.transpose(0, 2, 1)
        return rows_t @ np.linalg.inv(rows @ rows_t)
    return None


def face_start(skill, chord: np.ndarray, names: Sequence[str]) -> np.ndarray:
    """A face piece's initial path: the interior points of ``chord`` (``(n, D)``) moved by
    one minimum-norm Gauss-Newton step ``-Gᵀ(GGᵀ)⁻¹ g`` onto the face of ``names`` (``g``
    their margins, ``G`` the gradients); the endpoints are kept.

    The task values are not held: moving only along the face normal keeps the chord's even
    spacing, and the geodesic from it needs fewer Newton iterations than from the chord
    projected with its task values held (8 % fewer on the keep-out arm's face pieces).
    """
    out = np.array(chord, dtype=float, copy=True)
    if len(out) <= 2 or not names:
        return out
    names = list(names)
    inner = out[1:-1]
    g = margin_batch(skill, inner, names)[:, :, None]  # (m, k, 1)
    G = margin_jacobian_batch(skill, inner, names)  # (m, k, D)
    inner -= (G.transpose(0, 2, 1) @ _spd_solve(G @ G.transpose(0, 2, 1), g))[..., 0]
    return out


def keep_constraints(
    skill, path: np.ndarray, active: Sequence[str], names: Sequence[str] | None = None
) -> np.ndarray:
    """Project every interior via point of ``path`` (``(n, D)``) onto the face of ``active``
    plus any inequality it violates, its task value held. Endpoints are kept; points
    already on their face (margins within the projection's tolerance) are not moved.
    ``names``: every inequality of the skill (default: from one margins call)."""
    out = np.array(path, dtype=float, copy=True)
    if len(out) <= 2:
        return out
    inner = out[1:-1]
    names = list(names) if names is not None else all_inequality_names(skill, out[0])
    if not names:
        return out
    margins = margin_batch(skill, inner, names)
    violated = margins < 0.0
    active = set(active)
    held = np.array([n in active for n in names], dtype=bool)
    on_face = ~violated[:, ~held].any(axis=1) & (np.abs(margins[:, held]) <= _NEWTON_TOL).all(1)
    moving = np.flatnonzero(~on_face)
    if not len(moving):
        return out
    # One batched projection per distinct set of constraints to hold (the chart's, plus
    # those a point violates); usually every moving point holds the same set.
    need = violated[moving] | held
    if (need == need[0]).all():
        groups = {tuple(need[0].tolist()): moving}
    else:
        groups = {}
        for i, row in zip(moving.tolist(), need.tolist()):
            groups.setdefault(tuple(row), []).append(i)
    for row, index in groups.items():
        key = tuple(sorted(n for n, v in zip(names, row) if v))
        if key:
            inner[index] = project_batch_to_face(skill, inner[index], key)
    out[1:-1] = inner
    return out


def all_inequality_names(skill, q: np.ndarray) -> list[str]:
    """Names of every inequality of the skill (from one margins call at ``q``)."""
    return list(inequality_margins(skill, q).keys())


def path_violation(skill, path: np.ndarray) -> float:
    """Largest inequality violation over the via points of ``path`` (``(n, D)``); 0 if none."""
    path = np.asarray(path, dtype=float)
    worst = margin_batch(skill, path, all_inequality_names(skill, path[0])).min()
    return max(0.0, -float(worst))


# --------------------------------------------------------------------------------------
# The piecewise manifold
# --------------------------------------------------------------------------------------


class FaceTangentField:
    """A chart's tangent field made exactly tangent to its active face.

    On a chart with active set ``A`` every optimal pose has ``g_A(q) = 0``, so the
    manifold's tangents lie in the null space of ``G = ∂g_A/∂q`` (``P = I - G⁺G`` projects
    onto it). Two cases (the planner's :class:`~drake_manifold.planning.geodesic.TangentField`):

    * the face has the manifold's dimension (``D - |A| = d``): the face *is* the manifold
      there, and ``H(q) = P(q) B`` (``B`` the face's tangent basis at ``q_ref``, a demo of
      the chart) spans its tangent space exactly; the learnt model is not needed;
    * otherwise ``H(q) = P(q) H_learnt(q)``: the learnt tangents with their components off
      the face removed.

    The Jacobian needs ``dG``: the skill's ``margin_hessians`` when it has them, else
    central differences of ``G`` (:func:`margin_hessian_batch`).
    """

    def __init__(self, field, skill, active: Sequence[str], q_ref: np.ndarray, d: int):
        self.field = field
        self.skill = skill
        self.active = list(active)
        q_ref = np.asarray(q_ref, dtype=float)
        self.exact = q_ref.size - len(self.active) == d
        self.basis = None
        if self.exact:
            G = margin_jacobian_batch(skill, q_ref[None], self.active)[0]
            self.basis = np.linalg.svd(G)[2][len(self.active) :].T  # (D, d), null space of G

    def _projector(self, Q: np.ndarray, G: np.ndarray | None = None):
        """``P = I - G⁺G`` (``(N, D, D)``) and ``G⁺ = Gᵀ(GGᵀ)⁻¹`` (``(N, D, k)``)."""
        G = margin_jacobian_batch(self.skill, Q, self.active) if G is None else G
        # G has full row rank on a face of independent constraints.
        if G.shape[1] == 1:  # one active constraint: GGᵀ is a number (LAPACK's call costs more)
            Gp = G.transpose(0, 2, 1) / np.sum(G * G, axis=2, keepdims=True)
        else:
            Gp = np.linalg.solve(G @ G.transpose(0, 2, 1), G).transpose(0, 2, 1)
        return _identity(Q.shape[1]) - Gp @ G, Gp

    def _raw(self, Q: np.ndarray) -> np.ndarray:
        return self.basis[None] if self.exact else self.field.tangent_basis(Q)

    def tangent_basis(self, Q: np.ndarray) -> np.ndarray:
        Q = np.asarray(Q, dtype=float)
        return self._projector(Q)[0] @ self._raw(Q)

    def tangent_basis_jacobian(self, Q: np.ndarray) -> np.ndarray:
        Q = np.asarray(Q, dtype=float)
        return self.tangent_basis_and_jacobian(Q, len(Q))[1]

    def tangent_basis_and_jacobian(
        self, Q: np.ndarray, n_jac: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """``H`` (``(N, D, d)``) at every pose of ``Q`` (``(N, D)``) and its Jacobian
        (``(n_jac, D, d, D)``) at the first ``n_jac``, sharing the margins' Jacobian and
        the projector between the two (the planner's fused call). One active constraint
        takes a closed form without the ``(N, D, D)`` projector
        (:meth:`_one_constraint_basis_and_jacobian`)."""
        Q = np.asarray(Q, dtype=float)
        if len(self.active) == 1:
            return self._one_constraint_basis_and_jacobian(Q, n_jac)
        return self._projected_basis_and_jacobian(Q, n_jac)

    def _projected_basis_and_jacobian(
        self, Q: np.ndarray, n_jac: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`tangent_basis_and_jacobian` for any number of active constraints."""
        N, D = Q.shape
        G = margin_jacobian_batch(self.skill, Q, self.active)
        P, Gp = self._projector(Q, G)
        raw = self._raw(Q)
        H = P @ raw
        # dP = -P dGᵀ G⁺ᵀ - G⁺ dG P, with dG/dq_b the margins' second derivatives.
        J = slice(0, n_jac)
        dG = margin_hessian_batch(self.skill, Q[J], self.active).transpose(0, 3, 1, 2)
        A = Gp[J, None] @ dG @ P[J, None]  # (n_jac, b, D, D)
        dP = -A - A.transpose(0, 1, 3, 2)
        raw_j = np.broadcast_to(raw, (N, D, raw.shape[2]))[J]
        dH = np.ascontiguousarray((dP @ raw_j[:, None]).transpose(0, 2, 3, 1))
        if not self.exact:
            d = raw.shape[2]
            dH_learnt = self._learnt_jacobian(Q[J], n_jac)
            dH += (P[J] @ dH_learnt.reshape(n_jac, D, d * D)).reshape(n_jac, D, d, D)
        return H, dH

    def _learnt_jacobian(self, Q: np.ndarray, n_jac: int) -> np.ndarray:
        fused = getattr(self.field, "tangent_basis_and_jacobian", None)
        if callable(fused):
            return fused(Q, n_jac)[1]  # (n_jac, D, d, D)
        return self.field.tangent_basis_jacobian(Q)

    def _one_constraint_basis_and_jacobian(
        self, Q: np.ndarray, n_jac: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`tangent_basis_and_jacobian` for one active constraint, gradient ``g``.

        With ``u = g/|g|²`` the projector is ``P = I - u gᵀ``, so ``H = R - u (gᵀR)`` (``R``
        the raw basis) and, with ``W = P ∇²g`` (column ``b``: ``P ∂g/∂q_b``),
        ``∂P/∂q_b = -(u W_bᵀ + W_b uᵀ)``, i.e. ``∂H/∂q_b = -(u (RᵀW_b)ᵀ + W_b (Rᵀu)ᵀ)``:
        broadcast products of ``(N, D)`` and ``(N, d, D)`` arrays where the general form
        multiplies ``(N, D, D, D)`` stacks (the arm's face pieces spent half their field
        time there). Equal to :meth:`_projected_basis_and_jacobian` to rounding (tested).
        """
        N, D = Q.shape
        g = margin_jacobian_batch(self.skill, Q, self.active)[:, 0]  # (N, D)
        inv_norm2 = 1.0 / np.einsum("na,na->n", g, g)
        u = g * inv_norm2[:, None]
        raw = self._raw(Q)  # (1, D, d) when exact, else (N, D, d)
        gR = g @ raw[0] if self.exact else np.einsum("na,nak->nk", g, raw)  # (N, d)
        H = raw - u[:, :, None] * gR[:, None, :]
        J = slice(0, n_jac)
        h = margin_hessian_batch(self.skill, Q[J], self.active)[:, 0]  # (n_jac, D, D)
        uJ = u[J]
        W = h - uJ[:, :, None] * np.einsum("na,nab->nb", g[J], h)[:, None, :]
        RtW = (raw[0].T @ W) if self.exact else raw[J].transpose(0, 2, 1) @ W  # (n_jac, d, D)
        Rtu = gR[J] * inv_norm2[J, None]  # (n_jac, d)
        dH = uJ[:, :, None, None] * RtW[:, None, :, :]
        dH += W[:, :, None, :] * Rtu[:, None, :, None]
        np.negative(dH, out=dH)
        if not self.exact:
            dH_learnt = self._learnt_jacobian(Q[J], n_jac)  # (n_jac, D, d, D)
            dH += (
                dH_learnt
                - uJ[:, :, None, None] * np.einsum("na,nakb->nkb", g[J], dH_learnt)[:, None]
            )
        return H, dH


@dataclass
class CreasedPath(GeodesicResult):
    """A path planned across creases (a :class:`GeodesicResult` with what it crossed).

    ``charts``: the active set of each piece in order; ``crossings``: the crease points
    joining them; ``reason`` (the base's field): why the plan did not converge (``""`` when
    it did).
    """

    charts: list[ActiveSet] = field(default_factory=list)
    crossings: list[CreasePoint] = field(default_factory=list)


@dataclass
class CreasedGoalResult(TaskGoalResult):
    """A task-goal pose found across creases; ``reason`` says why it failed, if it did."""

    charts: list[ActiveSet] = field(default_factory=list)
    crossings: list[CreasePoint] = field(default_factory=list)
    reason: str | None = None


class CreasedManifold:
    """One tangent chart per active set, joined along the switching surfaces.

    Args:
        skill: the skill (margins, task map and Jacobian, cost gradient).
        charts: active set -> fitted tangent model of that set's demos.
        support_q, support_x: ``(N, D)`` / ``(N, d)`` the training demos.
        labels: ``(N,)`` active set of each demo, as an index into ``active_sets``.
        active_sets: the distinct active sets of the demos.
        n_via: via points of a planned path (all pieces together).
        diagnosis: the :class:`CreaseDiagnosis` of the training demos.

    A query line through the task space is split where the nearest demos' active set
    changes; each switch is then solved exactly (:func:`crease_point`) and the path
    planned with the geodesic planner of each chart. A skill with one active set has one
    chart, and planning is exactly :class:`~drake_manifold.planning.geodesic.GeodesicPlanner`'s.
    """

    #: Samples of a task-space query line classified by the nearest demo.
    line_samples = 48

    def __init__(
        self,
        skill,
        charts: dict[ActiveSet, object],
        support_q: np.ndarray,
        support_x: np.ndarray,
        labels: np.ndarray,
        active_sets: list[ActiveSet],
        n_via: int = 30,
        diagnosis: CreaseDiagnosis | None = None,
        metadata: dict | None = None,
    ):
        if not charts:
            raise InputError("a creased manifold needs at least one chart")
        self.skill = skill
        self.charts = dict(charts)
        self.support_q = as_array(support_q, "support_q", (None, None))
        self.support_x = as_array(support_x, "support_x", (len(self.support_q), None))
        self.labels = np.asarray(labels, dtype=int).reshape(len(self.support_q))
        self.active_sets = [tuple(s) for s in active_sets]
        self.n_via = int(n_via)
        self.diagnosis = diagnosis
        self.metadata = dict(metadata or {})
        self._tree = cKDTree(self.support_x)
        self._support_columns = np.ascontiguousarray(self.support_x.T)  # (d, N)
        self._planners: dict[tuple[ActiveSet, int], GeodesicPlanner] = {}
        self._fields: dict[ActiveSet, object] = {}
        #: Pinned planners of multi-piece paths, by charts and via points per piece.
        self._joined: dict[tuple, object] = {}
        #: Every inequality of the skill, in its margins' order.
        self.inequality_names = all_inequality_names(skill, self.support_q[0])

    # --- where things are -------------------------------------------------------------
    def pose_chart(self, q: np.ndarray) -> ActiveSet:
        """The active set of pose ``q`` (``(D,)``) from the skill's margins."""
        return self.pose_charts(np.asarray(q, dtype=float)[None])[0]

    def pose_charts(self, Q: np.ndarray) -> list[ActiveSet]:
        """:meth:`pose_chart` of every pose of ``Q`` (``(N, D)``), in one margins call."""
        names = self.inequality_names
        rows = margin_batch(self.skill, Q, names).tolist()
        return [active_set(dict(zip(names, row))) for row in rows]

    def keep_constraints(self, path: np.ndarray, chart: ActiveSet) -> np.ndarray:
        """:func:`keep_constraints` with this manifold's skill and inequality names."""
        return keep_constraints(self.skill, path, chart, self.inequality_names)

    def goal_chart(self, x: np.ndarray) -> ActiveSet:
        """The active set of the demo nearest to task goal ``x``."""
        return self.active_sets[self.labels[self._nearest(np.asarray(x, float))]]

    def chart_field(self, chart: ActiveSet):
        """The tangent field planned on in ``chart``: the learnt model, projected onto the
        chart's active face when it has active constraints (:class:`FaceTangentField`)."""
        if chart not in self._fields:
            model = self.charts[chart]
            if chart:
                member = self.support_q[self.labels == self.active_sets.index(chart)]
                q_ref = member[np.argmin(np.linalg.norm(member - member.mean(0), axis=1))]
                model = FaceTangentField(model, self.skill, chart, q_ref, self.support_x.shape[1])
            self._fields[chart] = model
        return self._fields[chart]

    def planner(self, chart: ActiveSet, n_via: int) -> GeodesicPlanner:
        key = (chart, n_via)
        if key not in self._planners:
            self._planners[key] = GeodesicPlanner(self.chart_field(chart), n_via=n_via)
        return self._planners[key]

    def _chart_sequence(self, x_a, x_b, first: ActiveSet, last: ActiveSet):
        """Charts met along the segment ``x_a -> x_b`` and the brackets ``(s_lo, s_hi)`` of
        each switch, from the nearest demos; the end charts are the given ones."""
        s = _unit_samples(self.line_samples)
        idx = self._nearest(x_a[None] + s[:, None] * (x_b - x_a)[None])
        # Consecutive samples compared as label indices (the end charts, which may be no
        # demo's set, get their own), one comparison for the whole line.
        lab = self.labels[idx]
        lab[0] = self._set_index(first, -1)
        lab[-1] = self._set_index(last, -2 if last != first else lab[0])
        switches = (np.flatnonzero(lab[1:] != lab[:-1]) + 1).tolist()
        end = len(s) - 1
        charts = [first] + [last if k == end else self.active_sets[lab[k]] for k in switches]
        brackets = [(s[k - 1], s[k]) for k in switches]
        return charts, brackets

    def _nearest(self, x: np.ndarray):
        """Index of the support demo nearest to task value ``x`` (``(d,)``; an ``(M, d)``
        batch gives ``(M,)``): the k-d tree, or for up to ``_BRUTE_FORCE_DEMOS`` demos the
        same sums of squared differences, one task coordinate at a time, against every demo
        at once (a third of the tree's call overhead for one point at the arm's 100 demos,
        three quarters for a query line's 48)."""
        if len(self.support_x) > _BRUTE_FORCE_DEMOS:
            return self._tree.query(x)[1]
        x = np.asarray(x, float)
        P = x.reshape(-1, x.shape[-1])
        columns = self._support_columns
        diff = P[:, :1] - columns[0]
        dist2 = diff * diff
        for k in range(1, P.shape[1]):
            diff = P[:, k : k + 1] - columns[k]
            dist2 += diff * diff
        index = np.argmin(dist2, axis=1)
        return index if x.ndim > 1 else int(index[0])

    def _set_index(self, active: ActiveSet, missing: int) -> int:
        """Index of ``active`` in :attr:`active_sets`, ``missing`` if it is none of them."""
        try:
            return self.active_sets.index(active)
        except ValueError:
            return missing

    def _crossings(self, x_a, x_b, charts, brackets, strict_end: bool = True, ends=None):
        """Exact crease points of the switches in ``brackets``; returns the charts actually
        crossed (a guessed switch with no crease point is skipped, a switch and its undoing
        at one point cancel), the crease points and a failure reason (None on success).
        With ``strict_end`` the last chart must be ``charts[-1]`` (known from a pose);
        ``ends`` ``(2, D)``, the query's end poses, seed a last search for that switch."""
        out_charts, crossings, skipped = [charts[0]], [], []
        for b, (lo, hi) in zip(charts[1:], brackets):
            a = out_charts[-1]
            if a == b:
                continue
            diff = set(a) ^ set(b)
            if len(diff) != 1:
                return (
                    out_charts,
                    crossings,
                    (
                        f"the path switches {sorted(diff)} at once between charts {list(a)} and "
                        f"{list(b)}; only one constraint may switch at a crease"
                    ),
                )
            s0 = 0.5 * (lo + hi)
            switching = diff.pop()
            after = crossings[-1].s if crossings else 0.0
            common = sorted(set(a) & set(b))
            seeds = self._crease_seeds(x_a, x_b, s0, after, strict_end and b == charts[-1], ends)
            for seed, q0 in seeds:
                point = crease_point(self.skill, x_a, x_b, common, switching, q0, seed)
                if point.converged and after - 1e-9 <= point.s <= 1 + 1e-9:
                    break
            if not point.converged or not after - 1e-9 <= point.s <= 1 + 1e-9:
                # No crease on the segment here: the nearest-demo labels only guessed one.
                skipped.append(
                    f"{switching!r} near s = {s0:.3f} (KKT residual {point.residual:.2e}, "
                    f"s = {point.s:.3f})"
                )
                continue
            if crossings and abs(point.s - crossings[-1].s) < 1e-7 and len(out_charts) > 1:
                # The nearest-demo labels flickered at one crease: no piece in between.
                crossings.pop()
                out_charts.pop()
                continue
            crossings.append(point)
            out_charts.append(b)
        if strict_end and out_charts[-1] != charts[-1]:
            return (
                out_charts,
                crossings,
                (
                    f"the path must end in chart {list(charts[-1])} but no exact crease point "
                    f"into it was found on the task line (tried: {'; '.join(skipped)})"
                ),
            )
        return out_charts, crossings, None

    def _crease_seeds(self, x_a, x_b, s0: float, after: float, needed: bool, ends):
        """``(s, q0)`` starts of the crease-point search, lazily: the nearest demo at the
        guessed switch first; when the path needs this switch to end in the right chart,
        demos along the rest of the segment; last, with ``ends``, the straight joint line
        between the end poses there. Far beyond the region the nearest demos can lie
        nearer another root of the crease conditions (an extrapolated query whose every
        demo seed converged at s = 1.75, its crease at s = 0.35); the end poses are exact
        optimal poses of the query itself."""
        yield s0, self.support_q[self._nearest(x_a + s0 * (x_b - x_a))]
        if not needed:
            return
        spread = [after + f * (1.0 - after) for f in (0.1, 0.3, 0.5, 0.7, 0.9)]
        for s in spread:
            yield s, self.support_q[self._nearest(x_a + s * (x_b - x_a))]
        if ends is not None:
            for s in spread:
                yield s, (1.0 - s) * ends[0] + s * ends[1]

    def _missing_chart(self, charts) -> str | None:
        for c in charts:
            if c not in self.charts:
                return f"the path enters active set {list(c)}, for which no chart was learnt"
        return None

    # --- planning ---------------------------------------------------------------------
    def plan(self, q_start: np.ndarray, q_end: np.ndarray) -> CreasedPath:
        """Path ``(n_via, D)`` from ``q_start`` to ``q_end`` across any creases between them.

        Pieces are geodesics of each chart between consecutive crease points (via points
        shared in proportion to the pieces' joint-space chord lengths); every interior via
        point is projected onto its active face. Never raises on a planning failure:
        ``converged`` is False and ``reason`` says why.
        """
        t0 = time.perf_counter()
        skill = self.skill
        q_start = as_array(q_start, "q_start", (self.support_q.shape[1],))
        q_end = as_array(q_end, "q_end", (self.support_q.shape[1],))
        ends = np.stack([q_start, q_end])
        first, last = self.pose_charts(ends)
        x_a, x_b = np.asarray(skill.task_map(ends), float)
        charts, brackets = self._chart_sequence(x_a, x_b, first, last)
        reason = self._missing_chart(charts)
        crossings: list[CreasePoint] = []
        if reason is None:
            charts, crossings, reason = self._crossings(x_a, x_b, charts, brackets, ends=ends)
        if reason is not None:
            # No plan: the straight chord, its via points still moved onto the faces they
            # would violate, so that even a failed plan keeps the constraints.
            straight = self.keep_constraints(np.linspace(q_start, q_end, self.n_via), ())
            return CreasedPath(
                straight, path_length(straight), 0, False, float("nan"),
                time.perf_counter() - t0, reason, charts, crossings,
            )  # fmt: skip
        nodes = [q_start] + [c.q for c in crossings] + [q_end]
        counts = _share_via_points([np.linalg.norm(b - a) for a, b in zip(nodes, nodes[1:])],
                                   self.n_via)  # fmt: skip
        joined = self._joined_pieces(charts, nodes, counts)
        if joined is not None:
            return CreasedPath(
                joined[0], path_length(joined[0]), joined[1], True, joined[2],
                time.perf_counter() - t0, "", charts, crossings,
            )  # fmt: skip
        pieces, converged, residual, iterations, reason = [], True, 0.0, 0, None
        for k, (chart, a, b, n) in enumerate(zip(charts, nodes, nodes[1:], counts)):
            if n == 2 or np.array_equal(a, b):
                piece = np.linspace(a, b, n)
            else:
                # On a face, start from the chord's points moved onto the face (a straight
                # chord across a curved face can trap the Newton iteration): one
                # minimum-norm step along the margins' gradients (docs/DESIGN.md §10.6).
                start = face_start(skill, np.linspace(a, b, n), chart) if chart else None
                result = self.planner(chart, n).plan(a, b, initial_path=start)
                if not result.converged:
                    # Start again from the chart's own poses along the task line.
                    walk = self.planner(chart, n).reach_task_goal(
                        a, skill.task_map(b), skill.task_map, skill.task_jacobian, n_substeps=n
                    )
                    retry = self.planner(chart, n).plan(
                        a, b, initial_path=np.vstack([walk.poses, b[None]])
                    )
                    if retry.converged:
                        result = retry
                    elif walk.converged:
                        # No geodesic, but the walk itself lies on the chart: return it
                        # (resampled) rather than a diverged iterate; still not converged.
                        result.path = _resample(np.vstack([walk.poses, b[None]]), n)
                piece, iterations = result.path, iterations + result.iterations
                residual = max(residual, result.manifold_residual)
                if not result.converged and reason is None:
                    converged = False
                    reason = f"piece {k} in chart {list(chart)} did not converge"
                    reason += f" ({result.reason})" if result.reason else ""
            pieces.append(self.keep_constraints(piece, chart))
        path = np.vstack([pieces[0]] + [p[1:] for p in pieces[1:]])
        return CreasedPath(
            path, path_length(path), iterations, converged, residual,
            time.perf_counter() - t0, reason or "", charts, crossings,
        )  # fmt: skip

    def _joined_pieces(self, charts, nodes, counts):
        """The pieces solved as one pinned path (:mod:`drake_manifold.planning.creases.joined`),
        each projected onto its face: ``(path, iterations, residual)``, or None when there
        is one piece, a piece of zero length, or the joint solve did not converge (the
        pieces are then solved one by one). A two-point piece is its chord either way."""
        if len(charts) < 2 or max(counts) < 3:
            return None
        if any(np.array_equal(a, b) for a, b in zip(nodes, nodes[1:])):
            return None
        key = (tuple(charts), tuple(counts))
        if key not in self._joined:
            fields = [self.chart_field(c) for c in charts]
            self._joined[key] = joined_planner(fields, counts)
        starts = [
            face_start(self.skill, np.linspace(a, b, n), c) if c else None
            for c, a, b, n in zip(charts, nodes, nodes[1:], counts)
        ]
        solved = solve_joined_pieces(self._joined[key], nodes, counts, starts)
        if solved is None:
            return None
        Q, iterations, residual = solved
        offset = 0
        for chart, n in zip(charts, counts):
            Q[offset : offset + n] = self.keep_constraints(Q[offset : offset + n], chart)
            offset += n - 1
        return Q, iterations, residual

    def reach_task_goal(
        self,
        q_start: np.ndarray,
        x_goal: np.ndarray,
        task_map=None,
        task_jacobian=None,
        **kwargs,
    ) -> CreasedGoalResult:
        """The pose on the manifold with task value ``x_goal``, from ``q_start``, without the
        optimiser: jump to the exact crease points on the task line, then move along the
        last chart (:meth:`GeodesicPlanner.reach_task_goal`) and project onto its face.

        ``task_map``/``task_jacobian`` default to the skill's (same signature as the
        single-chart planner's); ``kwargs`` go to the last chart's reach.
        """
        t0 = time.perf_counter()
        skill = self.skill
        task_map = task_map or skill.task_map
        task_jacobian = task_jacobian or skill.task_jacobian
        q_start = as_array(q_start, "q_start", (self.support_q.shape[1],))
        x_goal = as_array(x_goal, "x_goal", (self.support_x.shape[1],))
        x_a = np.asarray(task_map(q_start), float)
        charts, brackets = self._chart_sequence(
            x_a, x_goal, self.pose_chart(q_start), self.goal_chart(x_goal)
        )
        reason = self._missing_chart(charts)
        crossings: list[CreasePoint] = []
        if reason is None:
            charts, crossings, reason = self._crossings(
                x_a, x_goal, charts, brackets, strict_end=False
            )
        if reason is not None:
            err = float(np.linalg.norm(task_map(q_start) - x_goal))
            return CreasedGoalResult(
                q_start, err, 0, False, q_start[None], time.perf_counter() - t0,
                charts, crossings, reason,
            )  # fmt: skip
        q = crossings[-1].q if crossings else q_start
        chart = charts[-1]
        planner = self.planner(chart, self.n_via)
        goal = planner.reach_task_goal(q, x_goal, task_map, task_jacobian, **kwargs)
        # The goal's chart was only guessed from the nearest demo: if the reached pose
        # violates a constraint of another chart, or has a negative multiplier, the line
        # crosses one more crease. Find it exactly and reach on from there.
        for _ in range(len(self.charts)):
            missed = self._missed_switch(goal.pose, chart) if goal.converged else None
            if missed is None:
                break
            switching, common, s0 = missed
            x_from = np.asarray(task_map(q), float)
            q0 = self.support_q[self._nearest(x_from + s0 * (x_goal - x_from))]
            point = crease_point(skill, x_from, x_goal, common, switching, q0, s0)
            new_chart = tuple(sorted(set(chart) ^ {switching}))
            if not point.converged or not 0.0 <= point.s <= 1.0 or new_chart not in self.charts:
                break
            crossings.append(point)
            charts.append(new_chart)
            q, chart = point.q, new_chart
            goal = self.planner(chart, self.n_via).reach_task_goal(
                q, x_goal, task_map, task_jacobian, **kwargs
            )
        pose = self.keep_constraints(np.stack([q, goal.pose, goal.pose]), chart)[1]
        err = float(np.linalg.norm(task_map(pose) - x_goal))
        tol = kwargs.get("tol", 1e-10)
        reason = None
        if not goal.converged:
            reason = _reach_failure_reason(self, goal, chart, x_goal)
        poses = np.vstack([q_start[None]] + [c.q[None] for c in crossings] + [goal.poses, pose])
        return CreasedGoalResult(
            pose, err, goal.iterations, bool(goal.converged and err <= tol), poses,
            time.perf_counter() - t0, charts, crossings, reason,
        )  # fmt: skip

    def _missed_switch(self, pose: np.ndarray, chart: ActiveSet):
        """``(constraint, common set, s guess)`` of a switch that ``pose``, reached in
        ``chart``, shows was missed: a violated inequality, or an active one whose
        multiplier has turned negative; None if the pose is a KKT point of ``chart``."""
        margins = dict(
            zip(self.inequality_names, margin_values(self.skill, pose, self.inequality_names))
        )
        violated = [n for n, v in margins.items() if v < -ACTIVE_TOLERANCE and n not in chart]
        if violated:
            return violated[0], list(chart), 0.5
        if chart:
            nu, _ = kkt_multipliers(self.skill, pose, list(chart))
            mu = nu[-len(chart) :]
            if mu.min() < 0.0:
                k = int(np.argmin(mu))
                return chart[k], [c for i, c in enumerate(chart) if i != k], 0.5
        return None

    # --- files ----------------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> Path:
        """One ``.npz`` (atomic, with a format version): every chart's model, the support
        demos with their active-set labels, the diagnosis and the metadata. Charts must be
        :class:`~drake_manifold.learning.lsml.TangentSpaceModel` s (anything with ``to_arrays``)."""
        arrays = {
            "support_q": self.support_q,
            "support_x": self.support_x,
            "labels": self.labels,
        }
        charts = []
        for k, (active, model) in enumerate(self.charts.items()):
            if not callable(getattr(model, "to_arrays", None)):
                raise InputError(
                    f"chart {list(active)} is a {type(model).__name__}, which cannot be saved "
                    "(no to_arrays); save needs TangentSpaceModel charts"
                )
            model_arrays, model_meta = model.to_arrays()
            arrays.update({f"chart{k}/{name}": v for name, v in model_arrays.items()})
            charts.append({"active_set": list(active), "model": model_meta})
        if self.diagnosis is not None:
            arrays["switching_edges"] = self.diagnosis.switching_edges
            arrays["switch_points"] = self.diagnosis.switch_points
        meta = {
            "skill": getattr(self.skill, "name", None),
            "n_via": self.n_via,
            "active_sets": [list(a) for a in self.active_sets],
            "charts": charts,
            "has_diagnosis": self.diagnosis is not None,
            "metadata": self.metadata,
        }
        return save_npz(path, CREASED_KIND, CREASED_VERSION, arrays, meta)

    @classmethod
    def load(cls, path: str | os.PathLike, skill) -> CreasedManifold:
        """Read a file written by :meth:`save` and bind it to ``skill``; refuses a file
        learnt for another skill, or one whose active sets are not the skill's
        inequalities (:class:`~drake_manifold.errors.DataFileError`)."""
        from drake_manifold.learning.lsml import TangentSpaceModel

        arrays, meta = load_npz(path, CREASED_KIND, CREASED_VERSION)
        require_arrays(path, arrays, ["support_q", "support_x", "labels"])
        name = getattr(skill, "name", None)
        if meta.get("skill") != name:
            raise DataFileError(
                f"{path}: a creased manifold of skill {meta.get('skill')!r}, expected {name!r}"
            )
        try:
            active_sets = [tuple(a) for a in meta["active_sets"]]
            charts = {}
            for k, entry in enumerate(meta["charts"]):
                prefix = f"chart{k}/"
                model_arrays = {
                    n[len(prefix) :]: v for n, v in arrays.items() if n.startswith(prefix)
                }
                charts[tuple(entry["active_set"])] = TangentSpaceModel.from_arrays(
                    model_arrays, entry["model"], source=str(path)
                )
            diagnosis = None
            if meta["has_diagnosis"]:
                require_arrays(path, arrays, ["switching_edges", "switch_points"])
                diagnosis = CreaseDiagnosis(
                    active_sets,
                    np.asarray(arrays["labels"], dtype=int),
                    np.asarray(arrays["switching_edges"], dtype=int).reshape(-1, 2),
                    np.asarray(arrays["switch_points"], dtype=float),
                )
            manifold = cls(
                skill, charts, arrays["support_q"], arrays["support_x"], arrays["labels"],
                active_sets, n_via=meta["n_via"], diagnosis=diagnosis,
                metadata=meta.get("metadata"),
            )  # fmt: skip
        except (KeyError, TypeError, InputError, ValueError) as exc:
            raise DataFileError(f"{path}: inconsistent creased-manifold file ({exc})") from exc
        unknown = sorted({n for a in active_sets for n in a} - set(manifold.inequality_names))
        if unknown:
            raise DataFileError(
                f"{path}: its active sets name {unknown}, which are not inequalities of "
                f"skill {name!r}"
            )
        return manifold

    def describe(self) -> dict:
        out = {
            "charts": [
                {
                    "active_set": list(s),
                    "n_demos": int(np.sum(self.labels == self.active_sets.index(s))),
                    "n_rbf": getattr(m, "n_rbf", None),
                    "reg": getattr(m, "reg", None),
                    "rbf_scale": getattr(m, "rbf_scale", None),
                    "held_out_error": getattr(m, "test_error_", None),
                }
                for s, m in self.charts.items()
            ]
        }
        if self.diagnosis is not None:
            out["diagnosis"] = self.diagnosis.describe(labels=False)
        return out


def _reach_failure_reason(manifold: CreasedManifold, goal, chart, x_goal) -> str:
    """Why a reach in one chart stopped short: singular J·H, or a goal outside the region."""
    skill = manifold.skill
    region = getattr(skill, "region", None)
    if region is not None and float(region.distance(x_goal)) > 0.0:
        where = f"goal lies {float(region.distance(x_goal)):.3g} outside the region of support"
    else:
        where = "goal lies inside the region of support"
    H = manifold.chart_field(chart).tangent_basis(goal.pose[None])[0]
    sv = np.linalg.svd(np.asarray(skill.task_jacobian(goal.pose)) @ H, compute_uv=False)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
    kind = "singular J·H" if cond > 1e6 else f"J·H condition number {cond:.3g}"
    return (
        f"reach stopped {goal.task_error:.3g} from the goal in chart {list(chart)}: {kind}; {where}"
    )


@lru_cache(maxsize=8)
def _unit_samples(n: int) -> np.ndarray:
    """``linspace(0, 1, n)``, read-only (the same on every query line)."""
    s = np.linspace(0.0, 1.0, n)
    s.setflags(write=False)
    return s


def _share_via_points(lengths: Sequence[float], n_via: int) -> list[int]:
    """Points per piece (each >= 2, sharing junctions) in proportion to ``lengths``, so that
    ``sum(n_k - 1) + 1 == n_via``."""
    k = len(lengths)
    segments = n_via - 1
    if segments < k:
        raise InputError(f"{n_via} via points cannot cover {k} pieces")
    lengths = np.maximum(np.asarray(lengths, float), 0.0)
    total = lengths.sum()
    share = np.full(k, segments / k) if total <= 0 else lengths / total * segments
    counts = np.maximum(1, np.floor(share).astype(int))
    while counts.sum() < segments:
        counts[np.argmax(share - counts)] += 1
    while counts.sum() > segments:
        counts[np.argmax(np.where(counts > 1, counts - share, -np.inf))] -= 1
    return (counts + 1).tolist()


# --------------------------------------------------------------------------------------
# Learning
# --------------------------------------------------------------------------------------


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
) -> CreasedManifold:
    """One chart per active set of the demos ``Q`` (``(N, D)``, task values ``X``).

    ``fit_chart(Q_chart, edges) -> model`` fits a tangent model (e.g. a closure over
    :func:`~drake_manifold.learning.lsml.select_model`) on one chart's demos and their own
    neighbour graph. Active sets with fewer than ``min_chart_demos`` demos get no chart (a
    path entering one reports it). The diagnosis is of the graph over all demos.
    """
    from drake_manifold.learning.graph import build_neighbourhood_graph

    Q = as_array(Q, "poses", (None, None))
    X = as_array(X, "task values", (len(Q), None))
    trajectory = np.asarray(trajectory, dtype=int).reshape(len(Q))
    graph = build_neighbourhood_graph(X, trajectory, k=k_neighbours)
    diagnosis = diagnose_creases(skill, Q, X, graph.edges)
    charts = {}
    for index, active in enumerate(diagnosis.active_sets):
        member = np.flatnonzero(diagnosis.labels == index)
        if len(member) < min_chart_demos:
            continue
        sub = build_neighbourhood_graph(X[member], trajectory[member], k=k_neighbours)
        charts[active] = fit_chart(Q[member], sub.edges)
    if not charts:
        raise InputError(
            f"no active set has {min_chart_demos} demos or more: {diagnosis.message()}"
        )
    return CreasedManifold(
        skill,
        charts,
        Q,
        X,
        diagnosis.labels,
        diagnosis.active_sets,
        n_via=n_via,
        diagnosis=diagnosis,
        metadata=metadata,
    )
