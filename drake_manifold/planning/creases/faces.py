"""Faces of a creased manifold: exact crease points, projection onto an active face and the
face's tangent field.

* The crease point on a task-space segment solves the KKT conditions of the smaller active
  set together with the switching constraint at zero (:func:`crease_point`), so both
  adjacent charts agree there.
* Via points are projected onto their active face with the task value held
  (:func:`project_to_face`, :func:`project_batch_to_face`, :func:`keep_constraints`);
  :func:`face_start` moves a chord onto a face as a geodesic's initial path.
* :class:`FaceTangentField` makes a chart's tangent field exactly tangent to its face.

The skill's constraint facts (margins, their derivatives, KKT multipliers) come from
:mod:`drake_manifold.skills.constraints`; the planner on these pieces is
``drake_manifold.CreasedManifold`` (docs/DESIGN.md §10).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.linalg import lapack

from drake_manifold.planning._path_ops import identity
from drake_manifold.planning.creases.optimality import cost_gradients, spd_solve, stationarity
from drake_manifold.skills.constraints import (
    all_inequality_names,
    cost_gradient,
    margin_batch,
    margin_hessian_batch,
    margin_jacobian_batch,
    task_jacobian_batch,
)

__all__ = [
    "CreasePoint",
    "FaceTangentField",
    "crease_point",
    "face_start",
    "keep_constraints",
    "project_batch_to_face",
    "project_to_face",
]

#: Step of the forward differences of the crease conditions (joint units, and ``s``): their
#: O(step) error only slows the Gauss-Newton steps near the root (the residual is exact),
#: and they cost ``D + 2`` rows a step where central ones cost ``2 D + 3``.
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
#: Face-projection Newton steps all below this (joint units) are the last: the residual
#: after them is O(step²), far below _NEWTON_TOL, so the check that would follow is skipped
#: (the geodesic's via points on a face start ~1e-10 off it).
_LAST_PROJECTION_STEP = 1e-8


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
        if not callable(getattr(skill, "cost_gradient", None)):
            cost_gradient(skill, x_a)  # raises the plain error

    def __call__(self, Z: np.ndarray) -> np.ndarray:
        skill = self.skill
        Q, s = Z[:, :-1], Z[:, -1]
        rows = task_jacobian_batch(skill, Q)
        if self.common:
            rows = np.concatenate([rows, margin_jacobian_batch(skill, Q, self.common)], axis=1)
        stat = stationarity(cost_gradients(skill, Q), rows)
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
    from ``(q0, s0)``, e.g. a demo next to the switch. Its Jacobian comes from forward
    differences in the pose, evaluated with the residual in one batched call per
    iteration; in ``s`` it is exact (only the task rows depend on ``s``: ``-dx``). A step
    below ``_CREASE_LAST_STEP`` is taken as the last one without a further call; the
    residual reported is then its first-order update (error O(step²)).
    """
    x_a, x_b = np.asarray(x_a, float), np.asarray(x_b, float)
    dx = x_b - x_a
    residual = _CreaseResidual(skill, x_a, dx, common, switching)
    z = np.append(np.asarray(q0, dtype=float), float(s0))
    n = z.size
    # The point itself and its forward-difference probes in the pose, as offsets of one batch.
    offsets = np.concatenate([np.zeros((1, n)), _FD_STEP * np.eye(n)[:-1]])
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
        jac = np.empty((values.shape[1], n))
        jac[:, :-1] = ((values[1:] - values[0]) / _FD_STEP).T
        jac[:, -1] = 0.0
        jac[: dx.size, -1] = -dx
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
    inner -= (G.transpose(0, 2, 1) @ spd_solve(G @ G.transpose(0, 2, 1), g))[..., 0]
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


# --------------------------------------------------------------------------------------
# The face's tangent field
# --------------------------------------------------------------------------------------


class FaceTangentField:
    """A chart's tangent field made exactly tangent to its active face.

    On a chart with active set ``A`` every optimal pose has ``g_A(q) = 0``, so the
    manifold's tangents lie in the null space of ``G = ∂g_A/∂q`` (``P = I - G⁺G`` projects
    onto it). Two cases (the planner's ``drake_manifold.planning.TangentField``):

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
        return identity(Q.shape[1]) - Gp @ G, Gp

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
        raw, dH_learnt = self._raw_and_jacobian(Q, n_jac)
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
            dH += (P[J] @ dH_learnt.reshape(n_jac, D, d * D)).reshape(n_jac, D, d, D)
        return H, dH

    def _raw_and_jacobian(self, Q: np.ndarray, n_jac: int):
        """The raw basis (``(1, D, d)`` when exact, else the learnt ``(N, D, d)``) and the
        learnt basis's Jacobian at the first ``n_jac`` poses (``(n_jac, D, d, D)``; None
        when exact): one fused call of the learnt field when it has one."""
        if self.exact:
            return self._raw(Q), None
        fused = getattr(self.field, "tangent_basis_and_jacobian", None)
        if callable(fused):
            raw, jac = fused(Q, n_jac)
            return np.asarray(raw, dtype=float), np.asarray(jac, dtype=float)
        return self._raw(Q), self.field.tangent_basis_jacobian(Q[:n_jac])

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
        raw, dH_learnt = self._raw_and_jacobian(Q, n_jac)  # raw (1, D, d) when exact
        gR = g @ raw[0] if self.exact else (g[:, None, :] @ raw)[:, 0]  # (N, d)
        H = raw - u[:, :, None] * gR[:, None, :]
        J = slice(0, n_jac)
        h = margin_hessian_batch(self.skill, Q[J], self.active)[:, 0]  # (n_jac, D, D)
        uJ = u[J]
        if h.any():
            W = h - uJ[:, :, None] * np.einsum("na,nab->nb", g[J], h)[:, None, :]
            RtW = (raw[0].T @ W) if self.exact else raw[J].transpose(0, 2, 1) @ W
            Rtu = gR[J] * inv_norm2[J, None]  # (n_jac, d)
            dH = uJ[:, :, None, None] * RtW[:, None, :, :]
            dH += W[:, :, None, :] * Rtu[:, None, :, None]
            np.negative(dH, out=dH)
        elif not self.exact:  # a linear margin (a DrakeIKSkill's linear row): P is constant
            return H, dH_learnt - uJ[:, :, None, None] * _along(g[J], dH_learnt)
        else:
            return H, np.zeros((n_jac, D, raw.shape[2], D))
        if not self.exact:
            dH += dH_learnt - uJ[:, :, None, None] * _along(g[J], dH_learnt)
        return H, dH


def _along(g: np.ndarray, dH: np.ndarray) -> np.ndarray:
    """``gᵀ dH`` over the first joint axis: ``g`` ``(n, D)``, ``dH`` ``(n, D, d, D)`` ->
    ``(n, 1, d, D)`` (one matrix product; ``einsum`` costs more in overhead here)."""
    n, D, d, _ = dH.shape
    return (g[:, None, :] @ dH.reshape(n, D, d * D)).reshape(n, 1, d, D)
