"""Newton steps on a face's first-order optimality conditions: via points of a creased path
moved from a learnt chart's pose to the optimum of their face (docs/DESIGN.md §10.14).

On a face where inequalities bind, the optimum bends with the constraint, and a chart
learnt from a grid of demos interpolates it worst there (on the 4-link fold arm's face its
LSML chart is up to 2e-3 rad off, its sensitivity chart up to 3e-2). The conditions
themselves are cheap to evaluate from what a skill already gives (its task map and
Jacobian, the margins and their gradients, the cost gradient), so a few Gauss-Newton steps
on them, batched over the via points, take a chart's pose to the optimum: from the LSML
chart's 2e-3 rad to 1e-8 in four steps."""

from __future__ import annotations

from collections.abc import Collection, Sequence

import numpy as np

from drake_manifold.errors import InputError
from drake_manifold.skills.constraints import (
    cost_gradient,
    margin_batch,
    margin_jacobian_batch,
    task_jacobian_batch,
)

__all__ = [
    "REFINE_STEPS",
    "binding_faces",
    "cost_gradients",
    "GOAL_CONDITIONS_TOL",
    "GOAL_TRACK_STEPS",
    "optimal_at_goal",
    "optimal_goal_pose",
    "optimal_on_face",
    "refine_on_faces",
    "refine_on_planned_faces",
    "spd_solve",
    "stationarity",
]

#: Steps of :func:`optimal_on_face`.
REFINE_STEPS = 4
#: Forward-difference step of the conditions' Jacobian (rad): its error, ~1e-7 relative,
#: only slows the steps' convergence near the optimum, where they are already small.
_FD_STEP = 1e-7
#: Steps all below this (rad) are the last: they leave O(step²) times the conditions' curvature
#: (about 1e-11 rad on the 4-link fold arm), so the check that would follow is skipped.
_LAST_STEP = 1e-6
#: How far below zero a refined point's margins may be (rounding: the skill's face holds them
#: to about 1e-12 once the steps converge).
_ROUNDING = 1e-9
#: Largest violation (margin units) of a refined pose that is put back on its face rather
#: than refused: a chord step's remainder, not a step that traded the face for stationarity
#: (those reach 1e-4 rad and more beyond the demos).
_NEAR_FACE = 1e-6
#: Largest norm of a face's optimality conditions at a task goal's pose that counts as the
#: face's optimum there (a converged refinement leaves about 1e-9).
GOAL_CONDITIONS_TOL = 1e-6
#: Equal task steps in which :func:`optimal_goal_pose` tracks a goal's optimum along its face.
GOAL_TRACK_STEPS = 8
#: With the stationarity differenced along the face only (``near_optimum``), a point has
#: converged when its step is at most ``_LAST_STEP`` and at most this fraction of its step
#: before (its error then shrinks at least that fast), or below ``_NEGLIGIBLE_STEP``.
_CONTRACTION = 1e-2
_NEGLIGIBLE_STEP = 1e-9


def cost_gradients(skill, Q: np.ndarray) -> np.ndarray:
    """``∇J`` at every pose of ``Q`` ``(N, D)``, shape ``(N, D)``: one call of the skill's
    ``cost_gradient`` when it takes batches (``cost_gradient_is_batched``), else pose by
    pose; :class:`~drake_manifold.errors.InputError` without one."""
    if getattr(skill, "cost_gradient_is_batched", False):
        return np.asarray(skill.cost_gradient(Q), dtype=float)
    return np.stack([cost_gradient(skill, q) for q in Q])


def spd_solve(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A⁻¹ B`` for batches of symmetric positive definite ``A`` (``(N, k, k)``, ``B``
    ``(N, k, m)``): a division for ``k = 1`` (LAPACK's batched call costs more in overhead
    than the arithmetic), ``np.linalg.solve`` otherwise (as fast as a closed form at
    ``k = 2``)."""
    if A.shape[1] == 1:
        return B / A
    return np.linalg.solve(A, B)


def stationarity(gradients: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """``∇J - Gᵀν`` ``(N, D)`` with the least-squares multipliers ``ν`` of ``∇J = Gᵀν``
    (normal equations; ``G`` = ``rows`` ``(N, k, D)`` of full row rank away from singular
    poses): zero at a KKT point of the constraints whose gradients ``rows`` holds."""
    rows_t = rows.transpose(0, 2, 1)
    nu = spd_solve(rows @ rows_t, rows @ gradients[:, :, None])
    return gradients - (rows_t @ nu)[..., 0]


def _constraint_rows(skill, Q: np.ndarray, names: list[str]) -> np.ndarray:
    """``(N, d + |A|, D)``: the task Jacobian and the gradients of the margins ``names``."""
    rows = task_jacobian_batch(skill, Q)
    if names:
        rows = np.concatenate([rows, margin_jacobian_batch(skill, Q, names)], axis=1)
    return rows


def _conditions(skill, Q: np.ndarray, X: np.ndarray, names: list[str]) -> np.ndarray:
    """``(N, d + |A| + D)``: ``f(Q) - X``, the margins of ``names`` and the stationarity on
    their face."""
    return _with_values(skill, Q, X, names, _stationarity_at(skill, Q, names)[1])


def _stationarity_at(skill, Q: np.ndarray, names: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """``(rows, stationarity)`` at ``Q``: :func:`_constraint_rows` and :func:`stationarity`."""
    rows = _constraint_rows(skill, Q, names)
    return rows, stationarity(cost_gradients(skill, Q), rows)


def _with_values(skill, Q, X, names, stationary, at_task=False) -> np.ndarray:
    """The conditions at ``Q`` from their ``stationary`` part ``(N, D)``; ``at_task``: ``X``
    is ``f(Q)`` itself, so the task rows are zero without mapping ``Q`` again."""
    return np.concatenate(
        [
            np.zeros_like(X) if at_task else np.asarray(skill.task_map(Q), dtype=float) - X,
            margin_batch(skill, Q, names) if names else np.empty((len(Q), 0)),
            stationary,
        ],
        axis=1,
    )


def _conditions_and_jacobian_t(
    skill, Q: np.ndarray, X: np.ndarray, names: list[str], at_task: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """The conditions at ``Q`` (:func:`_conditions`) and the transpose ``(N, D, d + |A| +
    D)`` of their Jacobian: the task and margin rows are their exact gradients; only the
    stationarity is differenced forwards, from every pose and its ``D`` probes in one
    batched evaluation of the gradients (the task map and the margins at the poses only)."""
    N, D = Q.shape
    probes = np.concatenate([np.zeros((1, D)), _FD_STEP * np.eye(D)])
    rows, stationary = _stationarity_at(skill, (Q[:, None] + probes).reshape(-1, D), names)
    rows, stationary = rows[:: D + 1], stationary.reshape(N, D + 1, D)
    residual = _with_values(skill, Q, X, names, stationary[:, 0], at_task)
    stationary_t = (stationary[:, 1:] - stationary[:, :1]) / _FD_STEP
    return residual, np.concatenate([rows.transpose(0, 2, 1), stationary_t], axis=2)


def _conditions_and_face_jacobian_t(
    skill, Q: np.ndarray, X: np.ndarray, names: list[str], at_task: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """As :func:`_conditions_and_jacobian_t`, the stationarity differenced only along the
    ``k = D - d - |A|`` directions ``n_j`` that keep the task and margin rows (the rows'
    null space, from their SVD): its Jacobian is taken as ``Σ_j (∂s/∂n_j) n_jᵀ``, which
    leaves out how a step across the rows moves the stationarity. From a pose on the face
    within ``e`` of the optimum that step is ``O(e²)`` and so is what is left out: ``k``
    probes a pose instead of ``D``, in a second batched evaluation after the pose's own."""
    N, D = Q.shape
    rows, stationary = _stationarity_at(skill, Q, names)
    m = rows.shape[1]
    # A pose whose rows are not finite gets no directions (its conditions are not finite
    # either, so it takes no step): LAPACK's SVD refuses the whole batch otherwise.
    finite = np.isfinite(rows).all(axis=(1, 2))
    free = np.zeros((N, D - m, D))
    free[finite] = np.linalg.svd(rows[finite])[2][:, m:, :]  # (N, k, D), orthonormal
    probes = (Q[:, None, :] + _FD_STEP * free).reshape(-1, D)
    along = _stationarity_at(skill, probes, names)[1].reshape(N, D - m, D) - stationary[:, None]
    stationary_t = free.transpose(0, 2, 1) @ (along / _FD_STEP)
    residual = _with_values(skill, Q, X, names, stationary, at_task)
    return residual, np.concatenate([rows.transpose(0, 2, 1), stationary_t], axis=2)


def optimal_on_face(
    skill,
    Q: np.ndarray,
    X: np.ndarray | None,
    active: Sequence[str],
    steps: int = REFINE_STEPS,
    near_optimum: bool = False,
) -> np.ndarray:
    """Poses ``Q`` ``(N, D)`` moved by up to ``steps`` Gauss-Newton steps onto the optimum of
    the face of ``active`` (inequalities held at zero margin) at task values ``X``
    ``(N, d)`` (None: the poses' own, ``f(Q)``, mapped once): the roots of ``f(q) = x``,
    ``g_A(q) = 0`` and the stationarity ``∇J = Gᵀν``. The conditions' Jacobian is taken
    once, at the start (:func:`_conditions_and_jacobian_t`: the constraints' exact
    gradients, the stationarity by forward differences), and serves every step (chord
    steps: each after the first multiplies the error by about the start's distance from the
    optimum, times the conditions' curvature). Returns the poses ``(N, D)``; a pose keeps
    the last of its iterates whose conditions decreased (its start if none did).

    ``near_optimum``: the poses start on the face close to its optimum (a sensitivity
    chart's poses, ~1e-6 rad off), so the stationarity is differenced along the face only
    (:func:`_conditions_and_face_jacobian_t`, ``D - d - |A|`` probes a pose instead of
    ``D``); a pose has converged when a step of at most 1e-6 rad is also at most a
    hundredth of the step before it (or below 1e-9). Otherwise a pose has converged when
    its last step was at most 1e-6 rad. A pose that has not is refined once more, from its
    best iterate, with the full Jacobian taken there: beyond the demos, where a chart's
    poses start far off, the chord steps of the start's Jacobian stall."""
    Q = np.array(Q, dtype=float, copy=True)
    at_task = X is None
    X = np.asarray(skill.task_map(Q) if at_task else X, dtype=float)
    names = list(active)
    best, converged = _chord_steps(skill, Q, X, names, steps, near_optimum, at_task)
    rows = np.flatnonzero(~converged)
    if len(rows):
        best[rows] = _chord_steps(skill, best[rows], X[rows], names, steps, False)[0]
    return best


def _chord_steps(skill, Q, X, names, steps, face_only, at_task=False):
    """:func:`optimal_on_face`'s chord steps from ``Q`` (changed in place; ``at_task``: ``X``
    is ``f(Q)``), with the stationarity differenced along the face only (``face_only``) or
    in every direction: the best iterates ``(N, D)`` and whether each pose converged
    (:func:`optimal_on_face`'s tests). With ``face_only`` a pose stops once it has
    converged; otherwise the steps stop once every pose's step is at most ``_LAST_STEP``."""
    jacobian = _conditions_and_face_jacobian_t if face_only else _conditions_and_jacobian_t
    residual, jac_t = jacobian(skill, Q, X, names, at_task)
    converged = np.zeros(len(Q), dtype=bool)
    try:
        solve = np.linalg.solve(jac_t @ jac_t.transpose(0, 2, 1), jac_t)  # (N, D, m)
    except np.linalg.LinAlgError:  # a singular pose: no step
        return Q, converged
    best, best_norm = Q.copy(), np.linalg.norm(residual, axis=1)
    moving = np.isfinite(best_norm)  # poses whose last step decreased the conditions
    last = np.full(len(Q), np.nan)  # each pose's last step (NaN: none yet)
    for _ in range(steps):
        step = (solve @ residual[:, :, None])[..., 0]
        size = np.abs(step).max(axis=1)
        Q[moving] -= step[moving]
        done = size <= _LAST_STEP
        if face_only:
            done &= (size <= _CONTRACTION * last) | (size <= _NEGLIGIBLE_STEP)
        done &= moving
        last[moving] = size[moving]
        if np.array_equal(done, moving):
            # O(step²) from the root: taken without another evaluation.
            best[moving] = Q[moving]
            converged |= moving
            break
        if face_only:  # a converged pose stops where it is
            best[done], converged[done] = Q[done], True
            moving &= ~done
        rows = np.flatnonzero(moving)
        residual[rows] = _conditions(skill, Q[rows], X[rows], names)
        norm = np.linalg.norm(residual[rows], axis=1)
        better = norm < best_norm[rows]
        best[rows[better]], best_norm[rows[better]] = Q[rows[better]], norm[better]
        moving[rows[~better]] = False
        if not moving.any():
            break
    if not face_only:
        converged = last <= _LAST_STEP
    return best, converged


def optimal_at_goal(
    skill, q: np.ndarray, x_goal: np.ndarray, active: Sequence[str], names: Sequence[str]
) -> tuple[np.ndarray, float]:
    """``(pose, task error)``: ``q`` (``(D,)``, near the optimum) moved to the optimum of the
    face of ``active`` at the task goal ``x_goal`` (``(d,)``) by :func:`optimal_on_face`
    with the conditions' Jacobian taken at ``q``, so that a pose a path's refinement left
    ~1e-9 off (its last chord step) lands within rounding; ``q`` and its error when the
    move would not lower the task error or would violate an inequality of ``names`` by
    more than rounding."""
    x_goal = np.asarray(x_goal, dtype=float)
    moved = optimal_on_face(skill, q[None], x_goal[None], list(active))
    moved, ok = _kept_on_face(skill, moved, x_goal[None], list(active), names, at_goals=True)
    errors = np.linalg.norm(
        np.asarray(skill.task_map(np.vstack([q[None], moved])), float) - x_goal, axis=1
    )
    if errors[1] < errors[0] and ok[0]:
        return moved[0], float(errors[1])
    return np.asarray(q, dtype=float), float(errors[0])


def optimal_goal_pose(
    skill,
    pose: np.ndarray,
    error: float,
    q_from: np.ndarray,
    x_goal: np.ndarray,
    active: Sequence[str],
    names: Sequence[str],
    tol: float,
) -> tuple[np.ndarray, float, float | None]:
    """``(pose, task error, off)``: a task goal's pose ``pose`` (``(D,)``, ``error`` from
    ``x_goal``) on the face of ``active``, landed on its optimum there. A pose more than
    ``tol`` off its goal first takes :func:`optimal_at_goal`; one whose optimality conditions
    are then still off by more than :data:`GOAL_CONDITIONS_TOL` (a refinement that started
    too far from the optimum, beyond the demos) is replaced by the optimum tracked along the
    face from ``q_from`` (an optimum on it, e.g. the last crease point) in
    :data:`GOAL_TRACK_STEPS` equal task steps, when every step converges and keeps the
    inequalities of ``names``. ``off``: None at the face's optimum, else the conditions'
    norm at the pose returned."""
    if error > tol:
        pose, error = optimal_at_goal(skill, pose, x_goal, active, names)
    off = _conditions_norm(skill, pose, x_goal, active)
    if off <= GOAL_CONDITIONS_TOL:
        return pose, error, None
    q, x_from = np.asarray(q_from, dtype=float), np.asarray(skill.task_map(q_from[None]), float)[0]
    for k in range(1, GOAL_TRACK_STEPS + 1):
        x = x_from + k / GOAL_TRACK_STEPS * (np.asarray(x_goal, dtype=float) - x_from)
        q = optimal_on_face(skill, q[None], x[None], list(active))[0]
        if _conditions_norm(skill, q, x, active) > GOAL_CONDITIONS_TOL:
            return pose, error, off
        if not _feasible(skill, q[None], names)[0]:
            return pose, error, off
    error = float(np.linalg.norm(np.asarray(skill.task_map(q[None]), float)[0] - x_goal))
    if error > tol:  # the last chord step's remainder, ~1e-9
        q, error = optimal_at_goal(skill, q, x_goal, active, names)
    return q, error, None


def _conditions_norm(skill, q: np.ndarray, x: np.ndarray, active: Sequence[str]) -> float:
    """The norm of the face's optimality conditions (:func:`_conditions`) at pose ``q``
    ``(D,)`` and task value ``x`` ``(d,)``."""
    residual = _conditions(skill, q[None], np.asarray(x, dtype=float)[None], list(active))
    return float(np.linalg.norm(residual[0]))


def _feasible(skill, Q: np.ndarray, names: Sequence[str]) -> np.ndarray:
    """``(N,)`` bool: whether each pose of ``Q`` violates no inequality of ``names`` by more
    than rounding (:data:`_ROUNDING`)."""
    return (margin_batch(skill, Q, list(names)) >= -_ROUNDING).all(axis=1)


def _kept_on_face(
    skill,
    Q: np.ndarray,
    held: np.ndarray,
    active: list[str],
    names: Sequence[str],
    at_goals: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """``(poses, feasible)`` for refined poses ``Q`` ``(N, D)``, each refined at the task
    value of the pose ``held[i]`` ``(N, D)`` (``at_goals``: ``held`` is those task values
    themselves, ``(N, d)``): each pose that :func:`_feasible` refuses but whose every margin
    is above ``-``:data:`_NEAR_FACE` (the remainder of a last chord step taken without
    another evaluation, ~1e-9 from far starts) first takes one minimum-norm Gauss-Newton
    step onto ``f(q) = x``, ``g_A(q) = 0`` (``A`` = ``active``), which leaves the
    remainder's square; then ``feasible`` says which poses :func:`_feasible` accepts."""
    worst = margin_batch(skill, Q, list(names)).min(axis=1, initial=np.inf)
    ok = worst >= -_ROUNDING  # as _feasible, from the margins read once
    rows = np.flatnonzero(~ok & (worst >= -_NEAR_FACE))
    if not len(rows):
        return Q, ok
    P = Q[rows]
    X = held[rows] if at_goals else np.asarray(skill.task_map(held[rows]), dtype=float)
    residual = np.concatenate(
        [np.asarray(skill.task_map(P), dtype=float) - X, margin_batch(skill, P, active)], axis=1
    )
    G = _constraint_rows(skill, P, active)
    G_t = G.transpose(0, 2, 1)
    try:
        step = (G_t @ spd_solve(G @ G_t, residual[:, :, None]))[..., 0]
    except np.linalg.LinAlgError:  # a singular pose: those stay refused
        return Q, ok
    Q = Q.copy()
    Q[rows] = P - step
    ok[rows] = _feasible(skill, Q[rows], names)
    return Q, ok


def refine_on_faces(
    skill,
    path: np.ndarray,
    names: Sequence[str],
    active_tol: float,
    task_dim: int,
    steps: int = REFINE_STEPS,
    near_faces: Collection[Collection[str]] = (),
) -> np.ndarray:
    """``path`` ``(n, D)`` (task values ``(n, task_dim)``) with each interior via point on a
    face (some inequality of ``names`` within ``active_tol`` of zero) moved to that face's
    optimum at its own task value (:func:`optimal_on_face`), one batch per face; the ends
    are the caller's. Points on a face whose binding inequalities and task leave the pose
    no freedom (``|A| + d >= D``) are left as they are: held on the face with their task
    value (the caller's projection), they already are its optimum. A refined point that
    violates an inequality (its face's included) by more than rounding (1e-9) keeps its
    pose: so does one whose steps did not converge. ``near_faces``: the faces (each its
    binding inequalities) whose points start near their optimum, planned on a sensitivity
    chart: refined with ``near_optimum``."""
    names = list(names)
    if len(path) <= 2 or not names or path.shape[1] - task_dim <= 1:
        return path  # no interior point, or no face with an inequality has freedom
    faces = binding_faces(skill, path[1:-1], names, active_tol)
    return refine_on_planned_faces(skill, path, faces, names, task_dim, steps, near_faces)[0]


def binding_faces(
    skill, Q: np.ndarray, names: Sequence[str], active_tol: float
) -> list[tuple[str, ...]]:
    """The face of each pose of ``Q`` ``(m, D)``: the inequalities of ``names`` whose margin
    is within ``active_tol`` of zero there, in the order of ``names`` (``()``: none)."""
    names = list(names)
    if not len(Q) or not names:
        return [() for _ in range(len(Q))]
    on = np.abs(margin_batch(skill, Q, names)) <= active_tol
    return [tuple(n for n, binds in zip(names, row) if binds) for row in on.tolist()]


def refine_on_planned_faces(
    skill,
    path: np.ndarray,
    faces: Sequence[Collection[str]],
    names: Sequence[str],
    task_dim: int,
    steps: int = REFINE_STEPS,
    near_faces: Collection[Collection[str]] = (),
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`refine_on_faces` with the face of each interior via point given: ``faces``
    (one per interior point, each the inequalities it binds; ``()``: none) instead of read
    from the margins, so that a point planned on a face may start off it by a chart's error
    (the steps hold its inequalities at zero margin). Returns the path and which interior
    points were moved to their optimum ``(n - 2,)`` bool; the others, the points with no
    inequality or no freedom on their face and those whose refinement was refused (not
    converged, or violating an inequality by more than rounding), keep their poses."""
    names = list(names)
    refined = np.zeros(max(len(path) - 2, 0), dtype=bool)
    free = path.shape[1] - task_dim  # the pose's freedom at a task value
    if len(path) <= 2 or not names or free <= 1:  # no face with an inequality has freedom
        return path, refined
    if len(faces) != len(path) - 2:
        raise InputError(f"faces: one per interior via point ({len(path) - 2}), got {len(faces)}")
    batches: dict[frozenset, list[int]] = {}  # one batch per face
    for i, face in enumerate(faces):
        if 0 < len(face) < free:  # otherwise face and task fix the pose: it is the optimum
            batches.setdefault(frozenset(face), []).append(i)
    if not batches:
        return path, refined
    inner = path[1:-1]
    out = path.copy()
    near = {frozenset(face) for face in near_faces}
    for face, rows in batches.items():
        active = [n for n in names if n in face]
        # At each point's own task value.
        poses = optimal_on_face(skill, inner[rows], None, active, steps, face in near)
        # Every inequality, the held ones too: far from the demos a step can trade a
        # violation of the face for a smaller stationarity residual.
        poses, ok = _kept_on_face(skill, poses, inner[rows], active, names)
        accepted = np.asarray(rows)[ok]
        out[1:-1][accepted] = poses[ok]
        refined[accepted] = True
    return out, refined
