"""A chart ``x -> q*(x)`` of a skill manifold from demos that carry the optimiser's sensitivity.

Each demo pose ``q_i = q*(x_i)`` can carry the exact tangent of the skill manifold there,
the sensitivity ``dq*/dx`` (``(D, d)``), from the program's KKT conditions at the demo or
from ``2 d`` extra warm-started solves at ``x_i ± h e_k``
(:func:`~drake_manifold.learning.sensitivities.demo_sensitivities`; either holds the
demo's active set).
:class:`SensitivityChart` interpolates values *and* sensitivities (Hermite interpolation
with a Gaussian kernel, shape parameter chosen by held-out error), then corrects each pose
so that its task value is the goal (damped Newton steps on the chart coordinate,
:meth:`SensitivityChart.correct`). Compared with a value-only regression from the same poses
it knows the manifold's tangent at every demo: the error shrinks most where the demos are
sparse and beyond the region of support. docs/DESIGN.md §13.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cached_property
from itertools import combinations_with_replacement

import numpy as np
from scipy.spatial import cKDTree

from drake_manifold.errors import InputError, UnreachableGoalError, as_array
from drake_manifold.learning._hermite import factor_hermite_system, solve_factored
from drake_manifold.learning.axis_scales import axis_factors, check_axis_scales, standard_scales
from drake_manifold.learning.base import PoseModel
from drake_manifold.skills.demos import DemoSet

__all__ = [
    "ChartPoses",
    "SensitivityChart",
    "chart_from_arrays",
    "chart_to_arrays",
    "held_out_rmse",
    "median_spacing",
]


# --------------------------------------------------------------------------------------
# The Gaussian Hermite interpolant
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Interpolant:
    """``s(z) = Σ_j a_j φ_j(z) + Σ_jk b_jk ∂φ_j/∂X_jk + c0 + z C`` with
    ``φ_j = exp(-eps2 |z - X_j|²)``: beyond the demos the Gaussians fade and the chart
    tends to its affine tail instead of to zero.

    Value and Jacobian are linear in the features ``φ_j``, ``r_jk φ_j`` and
    ``r_jk r_jl φ_j`` (``r = z - X_j``, ``k <= l``), with weights fixed at fit time. The
    features are formed from ``r`` itself, not expanded in powers of the centres, so that
    the large coefficients of a flat Gaussian do not cancel catastrophically. A feature
    block feeds few outputs (``r_k r_l φ`` only ``ds/dz_k`` and ``ds/dz_l``): the value is
    one product, and on large charts the Jacobian a few more that skip the zero blocks
    (:meth:`_fill_jacobian`, docs/DESIGN.md §13)."""

    centres: np.ndarray  # (n, d), scaled task coordinates
    value_weights: np.ndarray  # ((1 + d) n + 1 + d, D): rows a, 2ε² b_1, ..., 2ε² b_d, c0, C
    eps2: float

    @classmethod
    def fit(
        cls,
        X: np.ndarray,
        Q: np.ndarray,
        G: np.ndarray,
        eps2: float,
        ridge: float,
        keep_factor: bool = False,
        factor: tuple | None = None,
    ):
        """Through values ``Q`` ``(n, D)`` and gradients ``G`` ``(n, D, d)`` at ``X``, plus
        an affine tail ``c0 + z C`` (the saddle-point system of a conditionally positive
        definite interpolant: the kernel coefficients are orthogonal to affine functions).

        ``keep_factor`` keeps the system's factorisation on the result (``_factor``) for
        :meth:`with_tangents`, which solves the same system again; ``factor`` is such a
        factorisation of this ``X``, ``eps2`` and ``ridge``'s system (not formed again)."""
        n, d = X.shape
        D = Q.shape[1]
        rhs = np.concatenate([Q, G.transpose(0, 2, 1).reshape(-1, D), np.zeros((1 + d, D))])
        if factor is None:
            factor = factor_hermite_system(X, eps2, ridge)
        coef = solve_factored(factor, rhs)
        m = n * (1 + d)
        out = cls.from_coefficients(
            X, coef[:n], coef[n:m].reshape(n, d, D), coef[m], coef[m + 1 :], eps2
        )
        if keep_factor:
            object.__setattr__(out, "_factor", factor)  # a frozen dataclass
        return out

    @classmethod
    def from_coefficients(
        cls,
        X: np.ndarray,
        a: np.ndarray,
        b: np.ndarray,
        c0: np.ndarray,
        C: np.ndarray,
        eps2: float,
    ) -> _Interpolant:
        """The interpolant with centres ``X`` ``(n, d)``, kernel coefficients ``a``
        ``(n, D)`` and ``b`` ``(n, d, D)`` and tail ``c0`` ``(D,)``, ``C`` ``(d, D)``."""
        D = a.shape[1]
        kernel_b = 2.0 * eps2 * b.transpose(1, 0, 2).reshape(-1, D)  # ∂φ/∂X_k = 2ε² r_k φ
        return cls(X, np.concatenate([a, kernel_b, c0[None], C]), eps2)

    def with_tangents(self, ridge: float) -> _Interpolant:
        """An interpolant of ``D (1 + d)`` outputs on the same centres and shape: this one's
        values, then a Hermite interpolant of its Jacobian ``ds/dz`` (flattened ``(D, d)``)
        through that Jacobian and its second derivatives at the centres. Both come from the
        first-order features in one product, where the analytic Jacobian needs the
        second-order ones and several more products (docs/DESIGN.md §13.3); at the centres
        the tangents are the Jacobian itself, between them an interpolant of it."""
        n, d = self.centres.shape
        D = self.value_weights.shape[1]
        jacobian = self(self.centres, jacobian=True)[1].reshape(n, D * d)
        second = self.hessian(self.centres).reshape(n, D * d, d)
        # The same system as this interpolant's: its kept factorisation, if any, serves
        # once (it is the size of the system) and is dropped.
        factor = self.__dict__.pop("_factor", None)
        tangents = _Interpolant.fit(self.centres, jacobian, second, self.eps2, ridge, factor=factor)
        weights = np.concatenate([self.value_weights, tangents.value_weights], axis=1)
        return _Interpolant(self.centres, weights, self.eps2)

    def __call__(self, z: np.ndarray, jacobian: bool = False):
        """Values ``(m, D)`` at ``z`` ``(m, d)``; with ``jacobian``, also ``ds/dz``
        ``(m, D, d)``."""
        m, d = z.shape
        V = self.value_weights
        F = self._features(z, second_order=jacobian)
        if not jacobian:
            return F @ V
        out = np.empty((m, 1 + d, V.shape[1]))
        if self._zero_weights >= _BLOCK_PRODUCTS_MIN:
            np.matmul(F[:, : len(V)], V, out=out[:, 0])
            self._fill_jacobian(F, out[:, 1:])
        else:  # a small product: one call costs less than the zero blocks
            np.matmul(F, self._dense_weights, out=out.reshape(m, (1 + d) * V.shape[1]))
        return out[:, 0], out[:, 1:].transpose(0, 2, 1)

    def _features(self, z: np.ndarray, second_order: bool) -> np.ndarray:
        """The features ``(m, (1 + d) n + 1 + d)`` at ``z`` ``(m, d)``: ``φ``, ``r_1 φ``,
        ..., ``r_d φ`` (``n`` columns each), then the tail's ``1, z``; with
        ``second_order``, then ``r_k r_l φ`` (``k <= l``, ordered by ``k``, then ``l``)."""
        m, d = z.shape
        n = len(self.centres)
        kernel = (1 + d) * n
        width = kernel + 1 + d
        F = np.empty((m, width + (d * (d + 1) // 2 * n if second_order else 0)))
        # Per-direction (m, n) differences, written into one buffer: a broadcast (m, n, d)
        # array is several times slower at these sizes, and every fresh temporary costs.
        r = np.empty((d, m, n))
        for rk, zk, ck in zip(r, z.T, self._centre_columns, strict=True):
            np.subtract(zk[:, None], ck, out=rk)
        phi = F[:, :n]
        exponent = np.einsum("kij,kij->ij", r, r)
        exponent *= -self.eps2
        np.exp(exponent, out=phi)
        for k in range(d):
            np.multiply(r[k], phi, out=F[:, (1 + k) * n : (2 + k) * n])
        F[:, kernel] = 1.0
        F[:, kernel + 1 : width] = z
        if second_order:
            col = width
            for k in range(d):
                first_k = F[:, (1 + k) * n : (2 + k) * n]
                for l in range(k, d):
                    np.multiply(r[l], first_k, out=F[:, col : col + n])
                    col += n
        return F

    def _fill_jacobian(self, F: np.ndarray, jac: np.ndarray) -> None:
        """Write ``ds/dz_l`` into ``jac[:, l]`` (``jac`` ``(m, d, D)``, a view of the
        output) from the features ``F`` (:meth:`_features`, second order), one product per
        contiguous run of features with nonzero weights, all of them blocks of the value
        weights ``[a; c b_1; ...; c b_d; c0; C]`` (``c = 2ε²``): ``ds/dz_l = φ (c b_l)
        - c [(r_l φ) a + Σ_k (r_k r_l φ)(c b_k)] + C_l``, summed over the centres. The run
        ``r_k r_{k..d} φ`` feeds ``ds/dz_k`` in one product; each of its ``r_k r_l φ``
        (``l > k``) feeds ``ds/dz_l`` in one more."""
        n, d = self.centres.shape
        V = self.value_weights
        kernel_b = [V[(1 + k) * n : (2 + k) * n] for k in range(d)]  # c b_k
        for l in range(d):
            np.matmul(F[:, :n], kernel_b[l], out=jac[:, l])
        inner = np.empty_like(jac)  # the bracket, scaled by -c at the end
        for l in range(d):
            np.matmul(F[:, (1 + l) * n : (2 + l) * n], V[:n], out=inner[:, l])
        start = len(V)
        for k in range(d):
            run = F[:, start : start + (d - k) * n]
            inner[:, k] += run @ V[(1 + k) * n : (1 + d) * n]
            for l in range(k + 1, d):
                inner[:, l] += run[:, (l - k) * n : (l - k + 1) * n] @ kernel_b[k]
            start += (d - k) * n
        inner *= -2.0 * self.eps2
        jac += inner
        jac += V[(1 + d) * n + 1 :]

    @cached_property
    def _zero_weights(self) -> int:
        """The zero kernel entries of :attr:`_dense_weights` (multiply-adds per goal that the
        block products skip): ``n D`` times the zero blocks, ``(1 + d) (1 + d + d (d + 1) / 2)``
        blocks less the ``1 + 3 d + d²`` nonzero ones (19 of 40 for d = 3)."""
        n, d = self.centres.shape
        blocks = (1 + d) * (1 + d + d * (d + 1) // 2) - (1 + 3 * d + d * d)
        return n * self.value_weights.shape[1] * blocks

    @cached_property
    def _dense_weights(self) -> np.ndarray:
        """All of :meth:`_features`' second-order features to ``[s, ds/dz_1, ..., ds/dz_d]``
        ``(rows, (1 + d) D)`` in one matrix, zero blocks included (small charts), from the
        same value-weight blocks as :meth:`_fill_jacobian`."""
        n, d = self.centres.shape
        V = self.value_weights
        D = V.shape[1]
        c = 2.0 * self.eps2
        kernel_b = V[n : (1 + d) * n].reshape(d, n, D)  # c b_k
        value_rows = np.zeros((len(V), 1 + d, D))
        value_rows[:, 0] = V
        value_rows[:n, 1:] = kernel_b.transpose(1, 0, 2)
        for k in range(d):
            value_rows[(1 + k) * n : (2 + k) * n, 1 + k] = -c * V[:n]
        value_rows[(1 + d) * n, 1:] = V[(1 + d) * n + 1 :]  # the tail's 1: each slope C_l
        pair_rows = []
        for k in range(d):
            for l in range(k, d):
                rows = np.zeros((n, 1 + d, D))
                rows[:, 1 + k] -= c * kernel_b[l]
                if l != k:
                    rows[:, 1 + l] -= c * kernel_b[k]
                pair_rows.append(rows)
        return np.concatenate([value_rows, *pair_rows]).reshape(-1, (1 + d) * D)

    @cached_property
    def kernel_coefficients(self) -> tuple[np.ndarray, ...]:
        """``(centres, a, cb, c0, C)``, C-contiguous and read-only, centres last, for
        evaluating the chart centre by centre: ``s(z) = Σ_j φ_j (a_j + Σ_k r_jk cb_kj) + c0
        + z C`` with ``r_j = z - centres_j``; ``centres`` ``(d, n)``, ``a`` ``(D, n)``,
        ``cb`` ``(d, D, n)`` (``2ε² b``), ``c0`` ``(D,)``, ``C`` ``(d, D)`` (blocks of
        :attr:`value_weights`)."""
        n, d = self.centres.shape
        V = self.value_weights
        parts = (
            self.centres.T,
            V[:n].T,
            V[n : (1 + d) * n].reshape(d, n, -1).transpose(0, 2, 1),
            V[(1 + d) * n],
            V[(1 + d) * n + 1 :],
        )
        out = tuple(np.array(part, dtype=float, order="C") for part in parts)
        for part in out:
            part.setflags(write=False)
        return out

    @cached_property
    def centres_by_axis(self) -> np.ndarray:
        """The centres as one C-contiguous ``(d, n)`` array, read-only: a compiled loop over
        the centres of one axis then reads them in order."""
        out = np.ascontiguousarray(self.centres.T)
        out.setflags(write=False)
        return out

    @cached_property
    def _centre_columns(self) -> tuple[np.ndarray, ...]:
        """The centres' coordinates as contiguous ``(n,)`` columns (a strided column makes
        the per-direction differences slower)."""
        return tuple(np.ascontiguousarray(column) for column in self.centres.T)

    def hessian(self, z: np.ndarray) -> np.ndarray:
        """Second derivatives ``d²s/dz_k dz_l`` ``(m, D, d, d)`` at ``z`` ``(m, d)`` (the
        affine tail has none): linear in the features ``φ``, ``r_k φ``, ``r_k r_l φ`` and
        ``r_k r_l r_p φ`` (non-decreasing index tuples), one product with
        :attr:`_hessian_weights`, :data:`_HESSIAN_ROWS` rows of ``z`` at a time."""
        m, d = z.shape
        if m > _HESSIAN_ROWS:
            # At every centre of a 1440-demo chart the features alone would be 580 MB:
            # blocks of rows keep them in the cache, each row's arithmetic unchanged.
            blocks = [self.hessian(z[i : i + _HESSIAN_ROWS]) for i in range(0, m, _HESSIAN_ROWS)]
            return np.concatenate(blocks)
        r = [z[:, k, None] - self.centres[None, :, k] for k in range(d)]
        features = [np.exp(-self.eps2 * sum(rk * rk for rk in r))]
        for order in (1, 2, 3):
            for index in combinations_with_replacement(range(d), order):
                features.append(np.prod([r[k] for k in index], axis=0) * features[0])
        out = np.hstack(features) @ self._hessian_weights  # (m, pairs * D)
        out = out.reshape(m, -1, self.value_weights.shape[1])  # (m, pairs, D)
        H = np.empty((m, out.shape[2], d, d))
        for o, (k, l) in enumerate(combinations_with_replacement(range(d), 2)):
            H[:, :, k, l] = H[:, :, l, k] = out[:, o]
        return H

    @cached_property
    def _hessian_weights(self) -> np.ndarray:
        """Weights from :meth:`hessian`'s features to its ``(k <= l)`` second derivatives,
        from the kernel coefficients ``a``, ``b`` read back out of :attr:`value_weights`
        (``a`` = the ``φ`` rows, ``2ε² b_k`` = the ``r_k φ`` rows): with
        ``c = 2ε²``, ``d²s/dz_k dz_l = Σ_j [δ_kl (-c a - c² Σ_p b_p r_p) φ
        - c² (b_k r_l + b_l r_k) φ + c² a r_k r_l φ + c³ Σ_p b_p r_p r_k r_l φ]``."""
        n, d = self.centres.shape
        D = self.value_weights.shape[1]
        c = 2.0 * self.eps2
        a = self.value_weights[:n]
        b = [self.value_weights[(1 + k) * n : (2 + k) * n] / c for k in range(d)]
        monomials = [()] + [
            index for order in (1, 2, 3) for index in combinations_with_replacement(range(d), order)
        ]
        row = {index: i for i, index in enumerate(monomials)}
        pairs = list(combinations_with_replacement(range(d), 2))
        W = np.zeros((len(monomials), n, len(pairs), D))
        for o, (k, l) in enumerate(pairs):
            if k == l:
                W[row[()], :, o] -= c * a
                for p in range(d):
                    W[row[(p,)], :, o] -= c * c * b[p]
            W[row[(l,)], :, o] -= c * c * b[k]
            W[row[(k,)], :, o] -= c * c * b[l]
            W[row[(k, l)], :, o] += c * c * a
            for p in range(d):
                W[row[tuple(sorted((p, k, l)))], :, o] += c**3 * b[p]
        return W.reshape(len(monomials) * n, len(pairs) * D)


# --------------------------------------------------------------------------------------
# The chart
# --------------------------------------------------------------------------------------


@dataclass
class ChartPoses:
    """The chart's poses for a batch of goals, after the task correction.

    ``q`` ``(n, D)`` (radians); ``task_error`` ``(n,)``: ``|f(q) - goal|`` (task units);
    ``converged`` ``(n,)``: ``task_error <= goal_tolerance``; ``iterations``: Newton steps
    taken (the most over the batch)."""

    q: np.ndarray
    task_error: np.ndarray
    converged: np.ndarray
    iterations: int

    def raise_if_failed(self, goals: np.ndarray) -> ChartPoses:
        """Raise :class:`UnreachableGoalError` naming the first goal not met; else self."""
        if not self.converged.all():
            i = int(np.flatnonzero(~self.converged)[0])
            raise UnreachableGoalError(
                "the chart's correction does not meet goal "
                f"{np.array2string(goals[i], precision=5)}"
                f" (task error {self.task_error[i]:.3g}; {int((~self.converged).sum())} of "
                f"{len(goals)} goals missed): the Newton iteration on the chart stalled or ran "
                "out of steps"
            )
        return self


class SensitivityChart(PoseModel):
    """Hermite RBF chart ``x -> q`` through demo poses and sensitivities (see the module).

    ``fit(demos, sensitivities)``; ``sensitivities`` ``(N, D, d)`` from
    :func:`~drake_manifold.learning.sensitivities.demo_sensitivities`. The skill's batched
    ``task_map`` ``(N, D) -> (N, d)`` drives the task correction (:meth:`correct`: at most
    ``newton_steps`` damped Newton steps on the chart coordinate until
    ``|f(q) - goal| <= goal_tolerance``) and the pose-to-pose queries (the straight task
    line). ``on_failure``: ``"raise"`` (a goal the correction cannot meet raises
    :class:`UnreachableGoalError`) or ``"keep"`` (its closest pose is returned; the caller
    measures the task error, as the baseline comparison does). ``shape``: a shape
    parameter ``c`` fixed in advance (``epsilon = c / spacing``, the median nearest-demo
    distance in the chart coordinates): no selection, ``selection_`` empty and
    ``held_out_rmse_`` ``None``. ``axis_scales``: ``d`` positive factors on the length
    scale of each task axis. The chart coordinate of axis ``k`` is ``z_k = (x_k - mean_k) /
    (std_k * axis_scales[k])`` over the demos, so a factor above 1 makes the kernel wider
    along an axis over which the optimum bends little (None: all 1, every axis
    standardised; docs/DESIGN.md §13.3). Learnt: ``axis_scales_`` (the factors used),
    ``epsilon_``, ``held_out_rmse_``, ``selection_`` (per shape parameter: the
    interpolation and extrapolation held-out RMSE and their geometric mean, the score it is
    chosen by; both after the task correction when the task map takes batches), ``chart_``,
    ``spacing_`` (the demos' median nearest-neighbour distance in chart coordinates).
    """

    name = "sensitivity chart (demos + dq*/dx)"
    #: Whether ``chart_.with_tangents`` follows every fit (a subclass that fits tangents):
    #: ``fit`` then keeps the system's factorisation for it, which halves that second fit.
    _tangents_follow = False

    def __init__(
        self,
        task_map: Callable[[np.ndarray], np.ndarray],
        epsilon_grid: Sequence[float] = (0.03, 0.05, 0.1, 0.2, 0.3, 0.5),
        test_fraction: float = 0.2,
        ridge: float = 1e-10,
        newton_steps: int = 20,
        goal_tolerance: float = 1e-9,
        difference_step: float = 1e-6,
        on_failure: str = "raise",
        random_state: int = 0,
        shape: float | None = None,
        axis_scales: Sequence[float] | None = None,
    ):
        super().__init__(task_map)
        if shape is not None and not (np.isfinite(shape) and shape > 0):
            raise InputError(f"shape must be a positive number or None, got {shape!r}")
        self.shape = None if shape is None else float(shape)
        self.axis_scales = check_axis_scales(axis_scales)
        if on_failure not in ("raise", "keep"):
            raise InputError(f"on_failure must be 'raise' or 'keep', got {on_failure!r}")
        if not 0.0 < test_fraction < 1.0:
            raise InputError(f"test_fraction must be in (0, 1), got {test_fraction}")
        self.epsilon_grid = tuple(float(c) for c in epsilon_grid)
        self.test_fraction = float(test_fraction)
        self.ridge = float(ridge)
        self.newton_steps = int(newton_steps)
        self.goal_tolerance = float(goal_tolerance)
        self.difference_step = float(difference_step)
        self.on_failure = on_failure
        self.random_state = random_state

    def fit(self, demos: DemoSet, sensitivities: np.ndarray | None = None) -> SensitivityChart:
        if sensitivities is None:
            raise InputError("the chart needs the demos' sensitivities (demo_sensitivities)")
        G = as_array(sensitivities, "sensitivities", (len(demos), demos.joint_dim, demos.task_dim))
        self.x_mean_ = demos.x.mean(axis=0)
        self.axis_scales_ = axis_factors(self.axis_scales, demos.task_dim)
        self.x_scale_ = standard_scales(demos.x) * self.axis_scales_
        X = (demos.x - self.x_mean_) / self.x_scale_
        Gs = G * self.x_scale_  # dq / d(scaled x)
        spacing = median_spacing(X)
        self.spacing_ = spacing
        if self.shape is not None:
            # A shape parameter chosen before (e.g. shipped with the models): no selection.
            self.epsilon_, self.held_out_rmse_, self.selection_ = self.shape / spacing, None, []
            self.chart_ = _Interpolant.fit(
                X, demos.q, Gs, self.epsilon_**2, self.ridge, keep_factor=self._tangents_follow
            )
            self.task_dim_ = demos.task_dim
            return self
        folds = _selection_folds(X, self.test_fraction, self.random_state)
        self.task_dim_ = demos.task_dim
        corrected = self._batched_task_map(demos.q[:2])
        table = []
        for c in self.epsilon_grid:
            eps2 = (c / spacing) ** 2
            scores = {
                kind: (
                    self.corrected_held_out_rmse(X, demos, Gs, pairs, eps2)
                    if corrected
                    else held_out_rmse(X, demos.q, Gs, pairs, eps2, self.ridge)
                )
                for kind, pairs in folds.items()
                if pairs
            }
            score = float(np.sqrt(scores["interp"] * scores.get("extrap", scores["interp"])))
            table.append(
                {
                    "epsilon": c / spacing,
                    "held_out_rmse": _finite_or_none(scores["interp"]),
                    "held_out_extrap_rmse": _finite_or_none(scores.get("extrap", np.inf)),
                    "score": _finite_or_none(score),
                }
            )
        finite = [row for row in table if row["score"] is not None]
        if not finite:
            raise InputError("no shape parameter gives a well-posed Hermite system")
        best = min(finite, key=lambda row: row["score"])
        self.epsilon_, self.held_out_rmse_, self.selection_ = (
            best["epsilon"],
            best["held_out_rmse"],
            table,
        )
        self.chart_ = _Interpolant.fit(
            X, demos.q, Gs, best["epsilon"] ** 2, self.ridge, keep_factor=self._tangents_follow
        )
        self.task_dim_ = demos.task_dim
        return self

    def _batched_task_map(self, Q: np.ndarray) -> bool:
        """Whether the task map takes a batch of poses ``Q`` ``(2, D)`` to ``(2, d)`` (the
        correction needs one); a chart without one is scored on its raw values."""
        if self.task_map is None:
            return False
        try:
            return np.asarray(self.task_map(Q)).shape == (len(Q), self.task_dim_)
        except (TypeError, ValueError, IndexError):
            return False

    def corrected_held_out_rmse(
        self, X: np.ndarray, demos: DemoSet, Gs: np.ndarray, pairs, eps2: float
    ) -> float:
        """The held-out score of shape ``eps2`` (squared, in the chart coordinates ``X``
        ``(N, d)``): RMS joint error (radians, Euclidean per pose) at each ``(train, test)``
        pair's test demos of the interpolant fitted on its train demos, after the task
        correction a plan makes (:meth:`correct`, the generic one), pooled over ``pairs``;
        ``inf`` when a system is singular. Scoring the interpolant's raw values instead
        (:func:`held_out_rmse`, what a chart without a batched task map is scored by)
        counts the error along the task directions that the correction removes, and picks
        shapes whose corrected poses are worse (on a 7-DoF reach, 0.1 over 0.2: 6.5x the
        error, docs/DESIGN.md §14)."""
        fold = copy.copy(self)
        errors = []
        for train, test in pairs:
            try:
                fold.chart_ = _Interpolant.fit(
                    X[train], demos.q[train], Gs[train], eps2, self.ridge
                )
            except np.linalg.LinAlgError:
                return float("inf")
            poses = SensitivityChart.correct(fold, demos.x[test])
            errors.append(np.sum((poses.q - demos.q[test]) ** 2, axis=1))
        return float(np.sqrt(np.mean(np.concatenate(errors))))

    def _scaled(self, goals: np.ndarray) -> np.ndarray:
        if not hasattr(self, "chart_"):
            raise InputError("SensitivityChart is not fitted: call fit(demos, sensitivities)")
        goals = as_array(goals, "goals", (None, self.task_dim_))
        return (goals - self.x_mean_) / self.x_scale_

    @property
    def joint_dim(self) -> int:
        """``D``, the number of joints of the chart's poses (fitted charts only)."""
        if not hasattr(self, "chart_"):
            raise InputError("SensitivityChart is not fitted: call fit(demos, sensitivities)")
        return int(self.chart_.value_weights.shape[1])

    def chart_coordinates(self, goals: np.ndarray) -> np.ndarray:
        """The chart coordinates ``z`` ``(n, d)`` of task values ``goals`` ``(n, d)``: the
        task values standardised by the demos' mean and spread (dimensionless)."""
        return self._scaled(goals)

    def chart_poses(self, z: np.ndarray, jacobian: bool = False):
        """The chart's poses ``(n, D)`` (radians) at chart coordinates ``z`` ``(n, d)``, before
        any task correction; with ``jacobian``, also ``dq/dz`` ``(n, D, d)`` (analytic).
        ``z`` is not checked: this is the planners' inner loop."""
        return self.chart_(z, jacobian=jacobian)

    def chart_coefficients(self) -> tuple[tuple[np.ndarray, ...], float] | None:
        """The fitted chart for compiled evaluation: ``((centres, a, cb, c0, C), ε²)``, with
        ``q(z) = Σ_j exp(-ε² |r_j|²) (a_j + Σ_k r_jk cb_kj) + c0 + z C`` and
        ``r_j = z - centres_j`` in chart coordinates, centres last (shapes ``(d, n)``,
        ``(D, n)``, ``(d, D, n)``, ``(D,)``, ``(d, D)``); ``None`` when a subclass or an instance
        changes :meth:`chart_poses` or :meth:`chart_hessians` (its poses are not this
        formula)."""
        if not hasattr(self, "chart_"):
            raise InputError("SensitivityChart is not fitted: call fit(demos, sensitivities)")
        own = all(
            getattr(type(self), name) is getattr(SensitivityChart, name) and name not in vars(self)
            for name in ("chart_poses", "chart_hessians")
        )
        if not own or type(self.chart_) is not _Interpolant:
            return None
        return self.chart_.kernel_coefficients, float(self.chart_.eps2)

    def chart_hessians(self, z: np.ndarray) -> np.ndarray:
        """The chart's second derivatives ``d²q/dz_k dz_l`` ``(n, D, d, d)`` (radians per
        squared chart unit, analytic) at chart coordinates ``z`` ``(n, d)``, unchecked."""
        return self.chart_.hessian(z)

    def _task_jacobian(self, q: np.ndarray, tangent: np.ndarray) -> np.ndarray:
        """``d f(chart(z)) / dz`` ``(m, d, d)``: central differences of the task map along
        the chart's analytic tangent columns ``tangent`` ``(m, D, d)``, one batched call."""
        m, D, d = tangent.shape
        h = self.difference_step
        shifts = h * tangent.transpose(0, 2, 1)  # (m, d, D)
        probes = np.concatenate([q[:, None] + shifts, q[:, None] - shifts], axis=1)
        f = np.asarray(self.task_map(probes.reshape(-1, D))).reshape(m, 2 * d, d)
        return ((f[:, :d] - f[:, d:]) / (2 * h)).transpose(0, 2, 1)

    def correct(self, goals: np.ndarray) -> ChartPoses:
        """The chart's poses for ``goals`` ``(n, d)``, each moved along the chart until its
        task value is the goal.

        Damped Newton on the chart coordinate ``z``: the step solves
        ``(d f(chart)/dz) δ = goal - f(chart(z))`` and is halved (at most ``_HALVINGS``
        times) until the task error drops by a sufficient fraction (Armijo); a goal whose
        step cannot be made to decrease the error (the chart's image does not reach it)
        stops there, reported as not converged. Only the goals still above ``goal_tolerance`` are
        iterated: the work is vectorised over the rest of the batch."""
        z = self._scaled(goals)
        goals = np.asarray(goals, dtype=float)
        q, tangent = self.chart_(z, jacobian=True)
        residual = goals - self.task_map(q)
        error = np.linalg.norm(residual, axis=1)
        active = error > self.goal_tolerance
        steps = 0
        state = (z, q, residual, error)
        while steps < self.newton_steps and active.any():
            steps += 1
            rows = np.flatnonzero(active)
            step = np.zeros_like(z)
            step[rows] = _newton_step(self._task_jacobian(q[rows], tangent[rows]), residual[rows])
            stalled = self._line_search(goals, state, rows, step)
            active[stalled] = False  # no descent along the Newton direction
            active &= error > self.goal_tolerance
            if steps < self.newton_steps and active.any():
                again = np.flatnonzero(active)
                q[again], tangent[again] = self.chart_(z[again], jacobian=True)
        return ChartPoses(q, error, error <= self.goal_tolerance, steps)

    def _line_search(self, goals, state, rows: np.ndarray, step: np.ndarray) -> np.ndarray:
        """Backtrack ``z[rows] + alpha step[rows]`` (alpha = 1, 1/2, ...) until the task
        error drops (Armijo); updates ``state = (z, q, residual, error)`` in place for the
        rows that moved and returns the rows that never did."""
        z, q, residual, error = state
        pending, alpha = rows, 1.0
        for _ in range(_HALVINGS + 1):
            trial = z[pending] + alpha * step[pending]
            q_t = self.chart_(trial)
            residual_t = goals[pending] - self.task_map(q_t)
            error_t = np.linalg.norm(residual_t, axis=1)
            ok = error_t <= (1.0 - 1e-4 * alpha) * error[pending]  # False for NaN
            done = pending[ok]
            z[done], q[done], residual[done], error[done] = (
                trial[ok],
                q_t[ok],
                residual_t[ok],
                error_t[ok],
            )
            pending, alpha = pending[~ok], 0.5 * alpha
            if not len(pending):
                break
        return pending

    def plan_goals(self, goals: np.ndarray) -> np.ndarray:
        """Poses ``(n, D)`` for ``goals`` ``(n, d)`` (:meth:`correct`; with
        ``on_failure="raise"``, a goal not met raises :class:`UnreachableGoalError`)."""
        if self.newton_steps <= 0:
            return self.chart_(self._scaled(goals))
        poses = self.correct(goals)
        if self.on_failure == "raise":
            poses.raise_if_failed(np.asarray(goals, dtype=float))
        return poses.q

    def describe(self) -> dict:
        return {
            "epsilon": self.epsilon_,
            "axis_scales": self.axis_scales_.tolist(),
            "held_out_rmse_rad": self.held_out_rmse_,
            "kernel": "gaussian (Hermite)",
            "goal_tolerance": self.goal_tolerance,
        }


def median_spacing(X: np.ndarray) -> float:
    """The median distance from each of the points ``X`` ``(n, d)`` (chart coordinates) to
    its nearest other point: the unit of the shape parameter, ``epsilon = c / spacing``."""
    return float(np.median(cKDTree(X).query(X, k=2)[0][:, 1]))


def _selection_folds(X: np.ndarray, fraction: float, seed) -> dict[str, list]:
    """Held-out folds ``{"interp": [(train, test)], "extrap": [(train, test), ...]}`` of
    the scaled demo goals ``X`` ``(n, d)``: a random ``fraction`` (seed ``seed``), and,
    for extrapolation, each outer slab ``±z_k`` beyond the ``1 - fraction`` quantile in
    turn (the chart fitted on the rest must reach across it)."""
    order = np.random.default_rng(seed).permutation(len(X))
    n_test = max(1, int(round(fraction * len(X))))
    folds = {"interp": [(order[n_test:], order[:n_test])], "extrap": []}
    for k in range(X.shape[1]):
        for side in (1.0, -1.0):
            v = side * X[:, k]
            outer = v >= np.quantile(v, 1.0 - fraction)
            if 0 < outer.sum() < len(X):
                folds["extrap"].append((np.flatnonzero(~outer), np.flatnonzero(outer)))
    return folds


def held_out_rmse(
    X: np.ndarray,
    Q: np.ndarray,
    G: np.ndarray,
    pairs: Sequence[tuple[np.ndarray, np.ndarray]],
    eps2: float,
    ridge: float,
) -> float:
    """RMS joint error (radians) of the Gaussian Hermite interpolant (``eps2`` the squared
    shape parameter in the units of ``X`` ``(N, d)``, ``ridge`` its diagonal term) fitted
    on each ``(train, test)`` index pair's ``train`` demos (poses ``Q`` ``(N, D)``,
    sensitivities ``G`` ``(N, D, d)``) at its ``test`` demos, pooled over ``pairs``;
    ``inf`` when a system is singular. Wings that choose the shape parameter on folds of
    their own (the KHR-1HV's demo trajectories) score them with it."""
    errors = []
    for train, test in pairs:
        try:
            chart = _Interpolant.fit(X[train], Q[train], G[train], eps2, ridge)
        except np.linalg.LinAlgError:
            return float("inf")
        errors.append(np.sum((chart(X[test]) - Q[test]) ** 2, axis=1))
    return float(np.sqrt(np.mean(np.concatenate(errors))))


def _finite_or_none(value: float) -> float | None:
    return value if np.isfinite(value) else None


#: Zero weights per goal (:attr:`_Interpolant._zero_weights`) from which the Jacobian is
#: formed by block products (:meth:`_Interpolant._fill_jacobian`) instead of one dense
#: product: below it their extra calls cost more than the zero blocks. Measured: the arm's
#: chart (2 100) is faster with the one product, the KHR-1HV phase charts (159 600) with
#: the blocks, from a single goal on (docs/DESIGN.md §13).
_BLOCK_PRODUCTS_MIN = 20_000
#: Rows of ``z`` that :meth:`_Interpolant.hessian` evaluates at a time.
_HESSIAN_ROWS = 64

#: Step halvings of the line search before a goal counts as stalled.
_HALVINGS = 8


def _newton_step(jacobian: np.ndarray, residual: np.ndarray) -> np.ndarray:
    """``δ`` ``(m, d)`` with ``jacobian δ = residual`` per row (least squares where a
    Jacobian ``(m, d, d)`` is singular)."""
    try:
        return np.linalg.solve(jacobian, residual[..., None])[..., 0]
    except np.linalg.LinAlgError:
        return (np.linalg.pinv(jacobian) @ residual[..., None])[..., 0]


# --------------------------------------------------------------------------------------
# Files: a fitted chart as arrays (the skill manifold's file stores one)
# --------------------------------------------------------------------------------------

#: The constructor settings a stored chart keeps (its fitted state is in the arrays).
_CHART_SETTINGS = (
    "epsilon_grid",
    "test_fraction",
    "ridge",
    "newton_steps",
    "goal_tolerance",
    "difference_step",
    "on_failure",
    "random_state",
    "shape",
    "axis_scales",
)


def chart_to_arrays(chart: SensitivityChart) -> tuple[dict[str, np.ndarray], dict]:
    """A fitted chart's state: ``(arrays, meta)``, the arrays the interpolant's centres
    ``(n, d)`` (chart coordinates), weights and the task scaling, the meta JSON-ready
    (settings, shape parameter, selection table). :func:`chart_from_arrays` reads them."""
    if not hasattr(chart, "chart_"):
        raise InputError("SensitivityChart is not fitted: call fit(demos, sensitivities)")
    arrays = {
        "centres": chart.chart_.centres,
        "value_weights": chart.chart_.value_weights,
        "x_mean": chart.x_mean_,
        "x_scale": chart.x_scale_,
    }
    meta = {
        "settings": {name: getattr(chart, name) for name in _CHART_SETTINGS},
        "eps2": chart.chart_.eps2,
        "epsilon": chart.epsilon_,
        "spacing": chart.spacing_,
        "held_out_rmse": chart.held_out_rmse_,
        "selection": chart.selection_,
    }
    return arrays, meta


def chart_from_arrays(
    arrays: dict[str, np.ndarray],
    meta: dict,
    task_map: Callable[[np.ndarray], np.ndarray] | None,
    source: str = "chart",
) -> SensitivityChart:
    """The fitted chart that :func:`chart_to_arrays` stored, bound to ``task_map`` (the
    skill's batched task map; None: poses for chart coordinates only). Raises
    :class:`InputError` naming ``source`` when an entry is missing or the shapes disagree."""
    try:
        centres = np.asarray(arrays["centres"], dtype=float)
        weights = np.asarray(arrays["value_weights"], dtype=float)
        x_mean = np.asarray(arrays["x_mean"], dtype=float)
        x_scale = np.asarray(arrays["x_scale"], dtype=float)
        settings = dict(meta["settings"])
        eps2 = float(meta["eps2"])
        n, d = centres.shape
        if weights.ndim != 2 or len(weights) != (1 + d) * n + 1 + d:
            raise ValueError(f"weights {weights.shape} do not fit {n} centres in {d}-D")
        if x_mean.shape != (d,) or x_scale.shape != (d,):
            raise ValueError(f"the task scaling is not {d} numbers")
        settings["epsilon_grid"] = tuple(settings["epsilon_grid"])
        chart = SensitivityChart(task_map, **settings)
        chart.axis_scales_ = axis_factors(chart.axis_scales, d)
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{source}: not a stored sensitivity chart ({exc})") from exc
    chart.x_mean_, chart.x_scale_ = x_mean, x_scale
    chart.spacing_ = float(meta.get("spacing", float("nan")))
    chart.epsilon_ = float(meta.get("epsilon", np.sqrt(eps2)))
    chart.held_out_rmse_ = meta.get("held_out_rmse")
    chart.selection_ = list(meta.get("selection") or [])
    chart.chart_ = _Interpolant(centres, weights, eps2)
    chart.task_dim_ = d
    return chart
