"""The moves of :meth:`drake_manifold.GeodesicPlanner.reach_task_goal`: RK4 along the
straight task-space line on a tangent field, then capped Newton corrections.

Private to :mod:`drake_manifold.planning` (the geodesic planner uses it).
"""

from __future__ import annotations

import numpy as np

from drake_manifold.errors import InputError
from drake_manifold.planning._path_ops import call_basis

# An RK4 step is accepted when its embedded error estimate is below this fraction of the
# step's length.
_RK_RTOL = 1e-5


class TaskReach:
    """The moves of ``GeodesicPlanner.reach_task_goal`` for one field and task map.

    ``dx`` is the task dimension, ``D`` the joint dimension; :meth:`value` and
    :meth:`jacobian` raise :class:`InputError` when the task map or its Jacobian returns
    the wrong shape.
    """

    def __init__(self, field, task_map, task_jacobian, dx: int, D: int) -> None:
        self.field, self.task_map, self.task_jacobian = field, task_map, task_jacobian
        self.dx, self.D = dx, D

    def value(self, q: np.ndarray) -> np.ndarray:
        """f(q), (dx,)."""
        return task_value(self.task_map, q, self.dx)

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """J(q) = df/dq, (dx, D)."""
        return task_jacobian_value(self.task_jacobian, q, self.dx, self.D)

    def move(self, p: np.ndarray, e: np.ndarray) -> np.ndarray | None:
        """H(p) (J(p) H(p))⁺ e: the smallest tangent move whose task change is e.

        Returns None where it is undefined (non-finite pose, basis or Jacobian)."""
        if not np.all(np.isfinite(p)):
            return None
        H = call_basis(self.field, p[None], self.D)[0]
        JH = self.jacobian(p) @ H
        if not np.all(np.isfinite(JH)):
            return None
        try:
            if JH.shape[0] == JH.shape[1]:
                # The usual square case, cheaper than lstsq; near-singular J H gives a
                # huge move, which the step control rejects.
                coeff = np.linalg.solve(JH, e)
            else:
                coeff = np.linalg.lstsq(JH, e, rcond=None)[0]
        except np.linalg.LinAlgError:
            return None
        v = H @ coeff
        return v if np.all(np.isfinite(v)) else None

    def integrate(
        self, q: np.ndarray, delta: np.ndarray, n_substeps: int, poses: list
    ) -> tuple[np.ndarray, bool, float]:
        """RK4 along ``dq/ds = move(q, delta)`` over s ∈ [0, 1] with step control.

        Appends every accepted pose to ``poses``. Returns the last pose, whether the line
        was followed to s = 1 (False when the step had to shrink below
        ``1/(4096 n_substeps)`` or a move was undefined at the start) and the length
        (joint units) of the last accepted step.
        """
        h_max = 1.0 / n_substeps
        h_min = h_max / 4096.0
        h = h_max
        s = 0.0
        last_len = 0.0
        k1 = self.move(q, delta)
        reached = k1 is not None
        while reached and s < 1.0:
            h = min(h, 1.0 - s)
            trial = self._rk4_step(q, k1, h, delta)
            if trial is not None:
                q_new, k5, length, err = trial
                if err <= _RK_RTOL * length or err == 0.0:
                    s = 1.0 if 1.0 - (s + h) < 1e-12 else s + h
                    q, k1, last_len = q_new, k5, length
                    poses.append(q.copy())
                    if err < _RK_RTOL * length / 32.0:
                        h = min(2.0 * h, h_max)  # error ∝ h⁴: doubling stays within bounds
                    continue
            h *= 0.5
            if h < h_min:
                reached = False  # the manifold does not carry the line further
        return q, reached, last_len

    def _rk4_step(self, q, k1, h, delta):
        """One classical RK4 step of length h from q (velocity k1 there).

        Returns ``(q_new, k5, length, err)`` with k5 the velocity at q_new, ``length``
        = h‖k1‖ and ``err`` = (h/6)‖k4 - k5‖ the embedded error estimate; None when a
        stage's move is undefined."""
        k2 = self.move(q + 0.5 * h * k1, delta)
        k3 = None if k2 is None else self.move(q + 0.5 * h * k2, delta)
        k4 = None if k3 is None else self.move(q + h * k3, delta)
        if k4 is None:
            return None
        q_new = q + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        k5 = self.move(q_new, delta)
        if k5 is None:
            return None
        length = h * float(np.linalg.norm(k1))
        err = (h / 6.0) * float(np.linalg.norm(k4 - k5))
        return q_new, k5, length, err

    def correct(self, q, x_goal, err_vec, err, tol, max_iter, cap, poses):
        """Newton corrections ``q ← q + α move(q, x_goal - f(q))`` while ``err > tol``.

        Each step is capped at ``cap`` (joint units) and halved until the task error
        decreases; stops when no step decreases it. Appends every accepted pose to
        ``poses``. Returns ``(q, err, iterations)``.
        """
        iterations = 0
        while err > tol and iterations < max_iter:
            iterations += 1
            step = self.move(q, err_vec)
            if step is None:
                break
            found = self._line_search(q, step, x_goal, err, cap)
            if found is None:
                break  # no descent along the manifold: goal unreachable from here
            q, err_vec, err = found
            poses.append(q.copy())
        return q, err, iterations

    def _line_search(self, q, step, x_goal, err, cap):
        """``(q_try, e_try, ‖e_try‖)`` of the first of 30 halvings of the capped step that
        lowers the task error below ``err``; None if none does."""
        norm = float(np.linalg.norm(step))
        alpha = min(1.0, cap / norm) if norm > 0.0 else 1.0
        for _ in range(30):
            q_try = q + alpha * step
            e_try = x_goal - self.value(q_try)
            n_try = float(np.linalg.norm(e_try))
            if np.isfinite(n_try) and n_try < err:
                return q_try, e_try, n_try
            alpha *= 0.5
        return None


def task_value(task_map, q: np.ndarray, dx: int) -> np.ndarray:
    """``task_map(q)`` as a float (dx,) array; InputError for any other shape."""
    value = np.asarray(task_map(q), dtype=float)
    if value.shape != (dx,):
        raise InputError(f"task_map must return shape ({dx},) like x_goal, got {value.shape}")
    return value


def task_jacobian_value(task_jacobian, q: np.ndarray, dx: int, D: int) -> np.ndarray:
    """``task_jacobian(q)`` as a float (dx, D) array; InputError for any other shape."""
    value = np.asarray(task_jacobian(q), dtype=float)
    if value.shape != (dx, D):
        raise InputError(f"task_jacobian must return shape ({dx}, {D}), got {value.shape}")
    return value
