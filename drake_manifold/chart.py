"""A chart ``x -> q*(x)`` of a skill manifold from demos that carry the optimiser's sensitivity.

Each demo pose ``q_i = q*(x_i)`` can carry the exact tangent of the skill manifold there,
the sensitivity ``dq*/dx`` (``(D, d)``), from ``2 d`` extra warm-started solves at
``x_i ± h e_k`` (:func:`demo_sensitivities`; central differences, valid where the
optimiser's active set stays the same on both sides). :class:`SensitivityChart` interpolates
values *and* sensitivities (Hermite interpolation with a Gaussian kernel, shape parameter
chosen by held-out error), then corrects each pose so that its task value is the goal
(Newton steps on ``x`` through the chart). Compared with a value-only regression from the
same poses it knows the manifold's tangent at every demo: the error shrinks most where
the demos are sparse and beyond the region of support.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from scipy.linalg import cho_factor, cho_solve
from scipy.spatial import cKDTree

from drake_manifold.baselines import Baseline, fade_endpoints
from drake_manifold.demos import DemoSet
from drake_manifold.errors import InputError, OptimiserFailure, as_array
from drake_manifold.progress import progress
from drake_manifold.skill import Skill

__all__ = ["SensitivityChart", "demo_sensitivities"]


def demo_sensitivities(
    skill: Skill, demos: DemoSet, step: float = 1e-4, show_progress: bool = False
) -> np.ndarray:
    """``dq*/dx`` ``(N, D, d)`` at every demo by central differences of the optimiser,
    warm-started at the demo pose (``step`` in task units). Raises
    :class:`OptimiserFailure` naming the goal when a solve fails."""
    out = np.empty((len(demos), demos.joint_dim, demos.task_dim))
    eye = np.eye(demos.task_dim) * step
    for i in progress(range(len(demos)), f"{skill.name} sensitivities", enabled=show_progress):
        for k in range(demos.task_dim):
            ends = [skill.solve(demos.x[i] + sign * eye[k], demos.q[i]) for sign in (1, -1)]
            for end in ends:
                end.raise_if_failed()
            out[i, :, k] = (ends[0].q - ends[1].q) / (2 * step)
    return out


def _kernel_blocks(X, Y, eps2):
    """Gaussian kernel ``phi`` ``(n, m)`` and the differences ``r = X_i - Y_j`` ``(n, m, d)``."""
    r = X[:, None, :] - Y[None, :, :]
    return np.exp(-eps2 * np.sum(r**2, axis=-1)), r


class SensitivityChart(Baseline):
    """Hermite RBF chart ``x -> q`` through demo poses and sensitivities (see the module).

    ``fit(demos, sensitivities)``; ``sensitivities`` ``(N, D, d)`` from
    :func:`demo_sensitivities`. The skill's batched ``task_map`` ``(N, D) -> (N, d)``
    drives the task correction (``newton_steps`` Newton steps on the chart coordinate, the
    chart's task Jacobian by central differences of step ``difference_step`` along the
    chart) and the pose-to-pose queries (the straight task line). Learnt:
    ``epsilon_``, ``held_out_rmse_``, ``selection_``.
    """

    name = "sensitivity chart (demos + dq*/dx)"

    def __init__(
        self,
        task_map: Callable[[np.ndarray], np.ndarray],
        epsilon_grid: Sequence[float] = (0.03, 0.05, 0.1, 0.2, 0.3, 0.5),
        test_fraction: float = 0.2,
        ridge: float = 1e-10,
        newton_steps: int = 2,
        difference_step: float = 1e-6,
        random_state: int = 0,
    ):
        super().__init__(task_map)
        self.epsilon_grid = tuple(float(c) for c in epsilon_grid)
        self.test_fraction = float(test_fraction)
        self.ridge = float(ridge)
        self.newton_steps = int(newton_steps)
        self.difference_step = float(difference_step)
        self.random_state = random_state

    # --- the Hermite system -----------------------------------------------------------
    def _system(self, X, eps2):
        n, d = X.shape
        phi, r = _kernel_blocks(X, X, eps2)
        A = np.empty((n * (1 + d), n * (1 + d)))
        A[:n, :n] = phi
        grad = 2 * eps2 * r * phi[..., None]  # d phi / d y_k at (x_i, x_j)
        A[:n, n:] = grad.reshape(n, n * d)
        A[n:, :n] = -grad.transpose(0, 2, 1).reshape(n * d, n)
        hess = 2 * eps2 * np.eye(d)[None, None] - 4 * eps2**2 * r[..., :, None] * r[..., None, :]
        hess = hess * phi[..., None, None]  # (i, j, l, k)
        A[n:, n:] = hess.transpose(0, 2, 1, 3).reshape(n * d, n * d)
        return A + self.ridge * np.eye(len(A))

    def _solve(self, X, Q, G, eps2):
        rhs = np.concatenate([Q, G.transpose(0, 2, 1).reshape(-1, Q.shape[1])])
        return cho_solve(cho_factor(self._system(X, eps2)), rhs)

    def _evaluate(self, Xq, X, coef, eps2, jacobian=False):
        """Chart values ``(m, D)`` at ``Xq`` ``(m, d)`` (and the Jacobians ``(m, D, d)``):
        one matrix product per output, the coefficients stacked by derivative direction."""
        d = X.shape[1]
        phi = np.exp(-eps2 * ((Xq[:, None, :] - X[None, :, :]) ** 2).sum(axis=-1))
        r = [Xq[:, k, None] - X[None, :, k] for k in range(d)]
        two = 2 * eps2
        value = np.hstack([phi] + [two * rk * phi for rk in r]) @ coef
        if not jacobian:
            return value
        jac = np.empty((len(Xq), coef.shape[1], d))
        for l in range(d):
            blocks = [-two * r[l] * phi] + [
                ((two if k == l else 0.0) - two * two * r[k] * r[l]) * phi for k in range(d)
            ]
            jac[:, :, l] = np.hstack(blocks) @ coef
        return value, jac

    def _stack(self, coef, n, d):
        """Reorder ``[a; b_(j,k)]`` (the system's order) to ``[a; b_(:,1); ...; b_(:,d)]``."""
        b = coef[n:].reshape(n, d, -1)
        return np.vstack([coef[:n]] + [b[:, k] for k in range(d)])

    def fit(self, demos: DemoSet, sensitivities: np.ndarray | None = None) -> SensitivityChart:
        if sensitivities is None:
            raise InputError("the chart needs the demos' sensitivities (demo_sensitivities)")
        G = as_array(sensitivities, "sensitivities", (len(demos), demos.joint_dim, demos.task_dim))
        self.x_mean_ = demos.x.mean(axis=0)
        spread = demos.x.std(axis=0)
        self.x_scale_ = np.where(spread > 0, spread, 1.0)
        X = (demos.x - self.x_mean_) / self.x_scale_
        Gs = G * self.x_scale_  # dq / d(scaled x)
        spacing = float(np.median(cKDTree(X).query(X, k=2)[0][:, 1]))
        order = np.random.default_rng(self.random_state).permutation(len(X))
        n_test = max(1, int(round(self.test_fraction * len(X))))
        test, train = order[:n_test], order[n_test:]
        table = []
        for c in self.epsilon_grid:
            eps2 = (c / spacing) ** 2
            try:
                coef = self._stack(
                    self._solve(X[train], demos.q[train], Gs[train], eps2), len(train), X.shape[1]
                )
                error = self._evaluate(X[test], X[train], coef, eps2) - demos.q[test]
                rmse = float(np.sqrt(np.mean(np.sum(error**2, axis=1))))
            except np.linalg.LinAlgError:
                rmse = float("inf")
            table.append(
                {"epsilon": c / spacing, "held_out_rmse": rmse if np.isfinite(rmse) else None}
            )
        finite = [row for row in table if row["held_out_rmse"] is not None]
        if not finite:
            raise InputError("no shape parameter gives a well-posed Hermite system")
        best = min(finite, key=lambda row: row["held_out_rmse"])
        self.epsilon_, self.held_out_rmse_, self.selection_ = (
            best["epsilon"],
            best["held_out_rmse"],
            table,
        )
        self.X_, self.eps2_ = X, best["epsilon"] ** 2
        self.coef_ = self._stack(self._solve(X, demos.q, Gs, self.eps2_), len(X), X.shape[1])
        self.task_dim_ = demos.task_dim
        return self

    def plan_goals(self, goals: np.ndarray) -> np.ndarray:
        if not hasattr(self, "coef_"):
            raise InputError("SensitivityChart is not fitted: call fit(demos, sensitivities)")
        goals = as_array(goals, "goals", (None, self.task_dim_))
        z = (goals - self.x_mean_) / self.x_scale_
        for _ in range(self.newton_steps):
            q, dq = self._evaluate(z, self.X_, self.coef_, self.eps2_, jacobian=True)
            # Move the chart coordinate so that f(chart(z)) = goal: a d x d Newton system,
            # d f(chart)/dz by central differences of the batched task map along dq.
            h = self.difference_step
            J = np.stack(
                [
                    (self.task_map(q + h * dq[:, :, l]) - self.task_map(q - h * dq[:, :, l]))
                    / (2 * h)
                    for l in range(self.task_dim_)
                ],
                axis=-1,
            )
            residual = goals - self.task_map(q)
            trial = z + np.linalg.solve(J, residual[..., None])[..., 0]
            # Keep a step only where it brings the task value closer to the goal: far
            # outside the demos the chart's Newton iteration can diverge.
            closer = np.linalg.norm(
                goals - self.task_map(self._evaluate(trial, *self._fit)), axis=1
            )
            better = closer < np.linalg.norm(residual, axis=1)
            z = np.where(better[:, None], trial, z)
        return self._evaluate(z, *self._fit)

    @property
    def _fit(self):
        return self.X_, self.coef_, self.eps2_

    def plan_path(self, q_start: np.ndarray, q_end: np.ndarray, n_via: int) -> np.ndarray:
        x0, x1 = self.task_map(np.stack([q_start, q_end]))
        t = np.linspace(0.0, 1.0, n_via)[:, None]
        return fade_endpoints(self.plan_goals((1.0 - t) * x0 + t * x1), q_start, q_end)

    def describe(self) -> dict:
        return {
            "epsilon": self.epsilon_,
            "held_out_rmse_rad": self.held_out_rmse_,
            "kernel": "gaussian (Hermite)",
        }


_ = OptimiserFailure  # raised through OptimalPose.raise_if_failed (documented above)
