"""The optimum's sensitivity ``dq*/dx`` from a Drake program's own KKT conditions: the part
of :class:`~drake_manifold.skills.ik.DrakeIKSkill` that differentiates its optimal pose in the
goal (docs/DESIGN.md §14), in a module of its own so that ``ik.py`` stays one job."""

from __future__ import annotations

from typing import ClassVar

import numpy as np

#: Largest KKT residual ``||∇J − Gᵀλ||`` (cost units per decision unit) at which a pose counts
#: as the optimum whose derivative the KKT conditions give: a demo from SNOPT's default
#: tolerances sits near 1e-9 to 1e-8.
KKT_POINT_TOL = 1e-6
#: Singular values of the KKT matrix below this times its largest span its null space: the
#: directions the conditions leave free (a decision variable no cost or held row reaches, such
#: as a plant position outside the pose; dependent active rows).
KKT_SINGULAR_RTOL = 1e-10
#: Largest residual of the KKT solve, relative to its right-hand side, for which that side
#: counts as in the matrix's range.
KKT_RANGE_RTOL = 1e-8
#: Largest pose component (decision units) of a free direction that still leaves the pose's
#: derivative determined.
KKT_FREE_POSE_TOL = 1e-8


class OptimumSensitivity:
    """``optimum_sensitivity`` for a :class:`~drake_manifold.skills.ik.DrakeIKSkill`."""

    #: Central-difference step (decision units) of the Lagrangian's gradient, whose
    #: differences give its Hessian; error about 1e-10 relative.
    sensitivity_hessian_step: ClassVar[float] = 1e-5
    #: Central-difference step (task units) of the goal in the program's bounds and functions
    #: at a fixed decision vector (no solve; exact where ``set_goal`` moves bounds linearly).
    sensitivity_goal_step: ClassVar[float] = 1e-4

    def optimum_sensitivity(self, x: np.ndarray, q: np.ndarray) -> np.ndarray | None:
        """``dq*/dx`` ``(D, d)`` (radians or metres per task unit) at the optimal pose ``q``
        ``(D,)`` of goal ``x`` ``(d,)``, from the program's KKT conditions with the
        equality rows and the inequality rows active at ``q`` (margin within
        :attr:`active_tol`) held: the implicit-function derivative of the optimum on the
        face ``q`` lies on, which central differences of precise solves approach. No
        solve: the Lagrangian's Hessian comes from central differences of its gradient
        (``2 n_z`` AutoDiff evaluations of the bindings), its dependence on the goal from
        ``set_goal`` at ``x ± step`` with the decision vector fixed, so a ``set_goal``
        that moves costs as well as bounds is followed.

        Returns None when those conditions do not determine it: ``q`` is not a KKT point
        to :data:`KKT_POINT_TOL`, an active inequality's multiplier has the wrong sign, or
        a direction the KKT matrix leaves free moves the pose (dependent active rows, a
        cost flat along the face). The caller then differences solves."""
        x = np.asarray(x, dtype=float)
        z = self.program_values(np.asarray(q, dtype=float))
        try:
            self._program_set_goal(x)
            rows = self.evaluate_rows(z, jacobian=True)
            active, _ = self._program_active_rows(rows)
            held = (rows.equality & np.isfinite(rows.lower)) | (active != 0)
            sides = np.where(active[held] == -1, -1.0, 1.0)  # +1: at a lower bound or equal
            G = rows.jacobian[held]
            gradient = self._program_cost_gradient(z)
            multipliers, *_ = np.linalg.lstsq(G.T, gradient, rcond=None)
            scale = max(1.0, float(np.linalg.norm(gradient)))
            if np.linalg.norm(gradient - G.T @ multipliers) > KKT_POINT_TOL * scale:
                return None
            inequality = ~rows.equality[held]
            if np.any(sides[inequality] * multipliers[inequality] < -KKT_POINT_TOL * scale):
                return None
            hessian = self._program_lagrangian_hessian(z, held, sides, multipliers)
            in_goal = self._program_kkt_goal_derivative(x, z, held, sides, multipliers)
        finally:
            self._program_set_goal(x)
        n, m = len(z), len(G)
        return self._program_pose_derivative(
            np.block([[hessian, -G.T], [G, np.zeros((m, m))]]), -in_goal, n
        )

    def _program_pose_derivative(self, kkt: np.ndarray, rhs: np.ndarray, n: int):
        """The pose part ``(D, d)`` of ``kkt⁻¹ rhs`` (the decision vector's first ``n``
        entries), or None when ``rhs`` is not in ``kkt``'s range or a free direction of
        ``kkt`` moves the pose."""
        U, S, Vt = np.linalg.svd(kkt)
        rank = int(np.sum(S > KKT_SINGULAR_RTOL * S[0]))
        solution = Vt[:rank].T @ ((U[:, :rank].T @ rhs) / S[:rank, None])
        if np.abs(kkt @ solution - rhs).max() > KKT_RANGE_RTOL * max(1.0, np.abs(rhs).max()):
            return None
        free = Vt[rank:, :n]
        if len(free) and max(np.abs(self.pose_from(v)).max() for v in free) > KKT_FREE_POSE_TOL:
            return None
        return np.stack([self.pose_from(column) for column in solution[:n].T], axis=1)

    # --- internals --------------------------------------------------------------------------
    def _program_set_goal(self, x: np.ndarray) -> None:
        """``set_goal`` as a solve makes it (the layouts whose bounds moved forgotten)."""
        self.set_goal(x)
        self._program_forget_moved_bounds()

    def _program_held_conditions(self, z, held, sides, multipliers) -> np.ndarray:
        """The held KKT conditions at ``z`` for the current goal, ``(n_z + m,)``: the
        Lagrangian's gradient ``∇J − Gᵀλ``, then each held row's value minus its bound."""
        rows = self.evaluate_rows(z, jacobian=True)
        stationarity = self._program_cost_gradient(z) - rows.jacobian[held].T @ multipliers
        bound = np.where(sides > 0, rows.lower[held], rows.upper[held])
        return np.concatenate([stationarity, rows.value[held] - bound])

    def _program_lagrangian_hessian(self, z, held, sides, multipliers) -> np.ndarray:
        """The Lagrangian's Hessian ``(n_z, n_z)`` in the decision vector, symmetrised."""
        h, n = self.sensitivity_hessian_step, len(z)
        hessian = np.empty((n, n))
        for i in range(n):
            probe = np.zeros(n)
            probe[i] = h
            plus = self._program_held_conditions(z + probe, held, sides, multipliers)
            minus = self._program_held_conditions(z - probe, held, sides, multipliers)
            hessian[:, i] = (plus[:n] - minus[:n]) / (2 * h)
        return 0.5 * (hessian + hessian.T)

    def _program_kkt_goal_derivative(self, x, z, held, sides, multipliers) -> np.ndarray:
        """``∂/∂x`` of the held KKT conditions at the fixed decision vector ``z``:
        ``(n_z + m, d)``, by central differences of ``set_goal``."""
        step = self.sensitivity_goal_step
        columns = []
        for k in range(len(x)):
            at = []
            for sign in (1.0, -1.0):
                goal = x.copy()
                goal[k] += sign * step
                self._program_set_goal(goal)
                at.append(self._program_held_conditions(z, held, sides, multipliers))
            columns.append((at[0] - at[1]) / (2 * step))
        return np.stack(columns, axis=1)
