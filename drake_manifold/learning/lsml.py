"""Tangent-space model of a skill manifold: Locally Smooth Manifold Learning (LSML).

Dollár, Rabaud & Belongie (NIPS 2006, ICML 2007), as used by Havoutis & Ramamoorthy (2013).
The model, its training and the reasons for its details are in docs/DESIGN.md §2.1. Poses
``q ∈ R^D`` (radians) lie on a ``d``-dimensional manifold. The model learns a field of
tangent bases ``H(q) ∈ R^{D×d}``, linear in its parameters::

    H(q) = [Θ¹ φ(q), …, Θ^d φ(q)],   Θ^k ∈ R^{D×f},   theta_[k] = Θ^k,

from neighbour pairs ``(i, j)`` of a graph: the displacement ``Δ_ij = q_j − q_i`` should lie in
the span of ``H`` at the midpoint ``x̄_ij = (q_i + q_j) / 2``. Only ``span H`` is meaningful.

Features ``φ(q) ∈ R^f``: ``n_rbf`` Gaussian RBFs ``exp(−‖q − c‖² / w)`` with centres from a
seeded k-means++ on the data and widths ``w = rbf_scale × (squared distance from the centre to
its nearest other centre)``; with ``linear_features`` they are followed by the affine terms
``[1, (q − offset_) / scale_]`` (``offset_`` the data mean, ``scale_`` the scalar RMS distance
of the data to it). RBF values below ``exp(−80)`` are exactly 0.

Training objective over the ``M`` training pairs, in the pair coordinates
``α_p = ε_p / ‖Δ_p‖``::

    J = 1/M Σ_p ‖H(x̄_p) α_p − Δ_p/‖Δ_p‖‖²        data term = mean ‖Hε − Δ‖² / ‖Δ‖²
      + reg · 1/M Σ_p ‖H(q_i) − H(q_j)‖_F²       LSML smoothness over the same pairs
      + 1e-8 · (1/M Σ_p ‖α_p‖² + ‖θ‖²)            ridges, for numerical safety only

minimised by alternating least squares; ``J`` never increases (``loss_history_``). Restarts
start from graph-aligned local frames (0), the principal ``d``-plane (1), then alternately a
random plane and random parameters; the lowest ``J`` is kept, and held-out pairs
(``test_fraction``) give ``test_error_``. :meth:`TangentSpaceModel.fit` limits BLAS to one
thread while it runs when ``threadpoolctl`` is installed (docs/DESIGN.md §2.1, "Speed").
The grid search over ``n_rbf``, ``reg`` and ``rbf_scale`` is ``drake_manifold.select_model``
(``learning.selection``).
"""

from __future__ import annotations

import math
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from drake_manifold.errors import DataFileError, DrakeManifoldError, InputError, as_array
from drake_manifold.io.files import load_npz, require_arrays, save_npz
from drake_manifold.learning._als import AlsProblem
from drake_manifold.utils.threads import one_blas_thread

__all__ = ["NotFittedError", "TangentSpaceModel"]

FILE_KIND = "tangent_space_model"
FORMAT_VERSION = 1

_MIN_EDGE = 1e-12  # normalised edge length below which a pair carries no direction
_RBF_CUTOFF = 80.0  # RBF features with exponent beyond this are exactly 0
# OpenBLAS runs a GEMM on one thread when m·n·k is at most 65536·4 (interface/gemm.c).
_GEMM_ONE_THREAD = 65536 * 4

_PARAM_NAMES = (
    "n_components",
    "n_rbf",
    "rbf_scale",
    "reg",
    "n_restarts",
    "n_iter",
    "test_fraction",
    "linear_features",
    "random_state",
    "verbose",
)


class NotFittedError(DrakeManifoldError, RuntimeError):
    """A :class:`TangentSpaceModel` was used before :meth:`~TangentSpaceModel.fit` or ``load``."""


class TangentSpaceModel:
    """LSML tangent-space model ``H(q) ∈ R^{D×d}`` (scikit-learn estimator conventions).

    Parameters
    ----------
    n_components:
        Manifold dimension ``d`` (number of tangent basis vectors), ``1 ≤ d ≤ D``.
    n_rbf:
        Number of Gaussian RBF features (k-means centres). 0 leaves only the affine terms
        (requires ``linear_features``).
    rbf_scale:
        RBF width factor: ``w = rbf_scale × squared distance to the nearest other centre``.
    reg:
        Weight ``λ`` of the LSML smoothness regulariser (see the module docstring and
        docs/DESIGN.md §2.1).
    n_restarts, n_iter:
        Restarts of the alternating least squares (how each starts: module docstring) and
        sweeps per restart. The restart with the lowest training objective is kept.
    test_fraction:
        Fraction of the pairs held out (seeded) to measure ``test_error_``; 0 trains on all.
    linear_features:
        Append ``[1, (q − offset_)/scale_]`` to the RBFs so that ``H`` extrapolates linearly.
    random_state:
        Seed for k-means, the held-out split and the restarts; a given seed gives identical
        results. ``None`` draws fresh entropy.
    verbose:
        Print the final objective of each restart to stderr.

    Attributes
    ----------
    centres_ : (n_rbf, D)
        RBF centres, radians (this and every attribute below: after :meth:`fit`).
    widths_ : (n_rbf,)
        RBF widths ``w``, radians².
    theta_ : (d, D, f)
        coefficients, ``H(q)[:, k] = theta_[k] @ φ(q)``.
    offset_ : (D,)
        data mean.
    scale_ : float
        RMS distance of the data to it (radians).
    joint_dim_ : int
        ``D``.
    n_features_ : int
        ``f``.
    train_error_, test_error_ : float
        :meth:`loss` on the training and held-out pairs (``test_error_`` is NaN when
        nothing was held out).
    loss_history_ : (n_sweeps,)
        training objective ``J`` after each sweep of the best restart (non-increasing; at
        most ``n_iter`` long, shorter if ``J`` stalled at round-off).
    restart_objectives_ : (n_restarts,)
        final ``J`` of every restart.
    best_restart_, n_pairs_train_, n_pairs_test_ : int
    fit_time_ : float
        seconds.
    """

    def __init__(
        self,
        n_components: int,
        n_rbf: int = 10,
        rbf_scale: float = 2.0,
        reg: float = 1e-3,
        n_restarts: int = 25,
        n_iter: int = 50,
        test_fraction: float = 0.2,
        linear_features: bool = True,
        random_state: int | None = None,
        verbose: bool = False,
    ):
        self.n_components = n_components
        self.n_rbf = n_rbf
        self.rbf_scale = rbf_scale
        self.reg = reg
        self.n_restarts = n_restarts
        self.n_iter = n_iter
        self.test_fraction = test_fraction
        self.linear_features = linear_features
        self.random_state = random_state
        self.verbose = verbose
        self._W: np.ndarray | None = None

    # ------------------------------------------------------------------ sklearn plumbing

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """Hyper-parameters as a dict (``deep`` is accepted for scikit-learn compatibility)."""
        return {name: getattr(self, name) for name in _PARAM_NAMES}

    def set_params(self, **params: Any) -> TangentSpaceModel:
        """Set hyper-parameters by name; returns ``self``."""
        for name, value in params.items():
            if name not in _PARAM_NAMES:
                raise InputError(f"unknown TangentSpaceModel parameter {name!r}")
            setattr(self, name, value)
        return self

    def __repr__(self) -> str:
        defaults = TangentSpaceModel(0).get_params()
        shown = [f"n_components={self.n_components!r}"] + [
            f"{k}={v!r}"
            for k, v in self.get_params().items()
            if k != "n_components" and v != defaults[k]
        ]
        return f"TangentSpaceModel({', '.join(shown)})"

    # ------------------------------------------------------------------ fitting

    def fit(self, Q: np.ndarray, edges: np.ndarray) -> TangentSpaceModel:
        """Learn the tangent field from points ``Q`` (N, D) and neighbour pairs ``edges`` (M, 2).

        ``edges`` holds integer indices into ``Q``, ``i != j``, each undirected pair once.
        Pairs of coincident points carry no direction and are dropped with a warning.
        Returns ``self``.
        """
        t_start = time.perf_counter()
        self._check_params()
        self._W = None  # a failed refit must not leave a half-updated model usable
        Q = as_array(Q, "Q", shape=(None, None))
        n_points, dim = Q.shape
        d = int(self.n_components)
        if d > dim:
            raise InputError(f"n_components={d} exceeds the dimension of the data D={dim}")
        if n_points < 2:
            raise InputError(f"Q must hold at least 2 points, got {n_points}")
        edges = _check_edges(edges, n_points)

        seeds = np.random.SeedSequence(self.random_state).spawn(3)
        rng_kmeans, rng_split, rng_init = (np.random.default_rng(s) for s in seeds)

        offset = Q.mean(axis=0)
        scale = float(np.sqrt(np.mean(np.sum((Q - offset) ** 2, axis=1))))
        if scale == 0.0:
            raise InputError("all points of Q coincide; there is no manifold to learn")
        Qn = (Q - offset) / scale

        n_rbf = int(self.n_rbf)
        if n_rbf > 0:
            n_distinct = len(np.unique(Qn, axis=0))
            if n_distinct < n_rbf:
                raise InputError(
                    f"n_rbf={n_rbf} RBF centres need at least as many distinct points, "
                    f"Q has {n_distinct}"
                )
            centres_n = _kmeans(Qn, n_rbf, rng_kmeans)
            widths_n = _rbf_widths(Qn, centres_n, float(self.rbf_scale))
        else:
            centres_n = np.zeros((0, dim))
            widths_n = np.zeros(0)

        self.joint_dim_ = dim
        self.offset_ = offset
        self.scale_ = scale
        self.centres_ = offset + scale * centres_n
        self.widths_ = widths_n * scale**2
        self.n_features_ = n_rbf + (1 + dim if self.linear_features else 0)
        self._prepare_features()

        edges = _drop_zero_edges(Qn, edges, warn=True)
        n_pairs = len(edges)
        n_test = int(round(float(self.test_fraction) * n_pairs)) if self.test_fraction > 0 else 0
        if self.test_fraction > 0:
            n_test = min(max(n_test, 1), n_pairs - 1)
        if n_pairs - n_test < 1 or (self.test_fraction > 0 and n_test < 1):
            raise InputError(
                f"need at least {2 if self.test_fraction > 0 else 1} usable pairs "
                f"(test_fraction={self.test_fraction}), got {n_pairs}"
            )
        order = rng_split.permutation(n_pairs)
        test_edges, train_edges = edges[order[:n_test]], edges[order[n_test:]]

        problem = AlsProblem(self._phi_n, float(self.reg), Qn, train_edges, d)
        objectives = np.empty(int(self.n_restarts))
        with one_blas_thread():
            best = self._restarts(problem, rng_init, objectives)

        self.best_restart_, self.theta_, history = best
        self.loss_history_ = np.asarray(history)
        self.restart_objectives_ = objectives
        self._prepare_theta()
        self.n_pairs_train_ = len(train_edges)
        self.n_pairs_test_ = len(test_edges)
        self.train_error_ = self._pair_loss(Qn, train_edges)
        self.test_error_ = self._pair_loss(Qn, test_edges) if n_test else float("nan")
        self.fit_time_ = time.perf_counter() - t_start
        return self

    def _restarts(
        self, problem: AlsProblem, rng: np.random.Generator, objectives: np.ndarray
    ) -> tuple[int, np.ndarray, list[float]]:
        best = None
        for r in range(int(self.n_restarts)):
            alpha = problem.initial_coordinates(r, rng)
            theta, history = problem.run(alpha, int(self.n_iter))
            objectives[r] = history[-1]
            if self.verbose:
                print(
                    f"LSML restart {r + 1}/{self.n_restarts}: objective {history[-1]:.6g}",
                    file=sys.stderr,
                )
            if best is None or history[-1] < objectives[best[0]]:
                best = (r, theta, history)
        return best

    def _check_params(self) -> None:
        def integer(name: str, low: int) -> None:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
                raise InputError(f"{name} must be an integer >= {low}, got {value!r}")

        integer("n_components", 1)
        integer("n_rbf", 0)
        integer("n_restarts", 1)
        integer("n_iter", 1)
        for name, positive in (("rbf_scale", True), ("reg", False)):
            value = getattr(self, name)
            ok = isinstance(value, int | float | np.floating | np.integer) and math.isfinite(value)
            if not ok or (value <= 0 if positive else value < 0):
                raise InputError(
                    f"{name} must be a finite number {'>' if positive else '>='} 0, got {value!r}"
                )
        if not (isinstance(self.test_fraction, int | float) and 0 <= self.test_fraction < 1):
            raise InputError(f"test_fraction must lie in [0, 1), got {self.test_fraction!r}")
        if self.n_rbf == 0 and not self.linear_features:
            raise InputError("the model has no features: set n_rbf > 0 or linear_features=True")

    # ------------------------------------------------------------------ evaluation

    def tangent_basis(self, Q: np.ndarray) -> np.ndarray:
        """Tangent basis ``H(q)``: (D,) -> (D, d); (N, D) -> (N, D, d).

        Columns span the tangent space; they are neither orthonormal nor of fixed length
        (orthonormalise with ``np.linalg.qr`` if needed). NaN or inf in ``Q`` raise
        :class:`InputError` (one cheap check of the small input, never of the output).
        """
        q, single = self._fast_input(Q)
        if not np.isfinite(q).all():
            raise InputError("Q contains NaN or infinite values")
        H = (self._phi_n((q - self.offset_) * self._inv_scale) @ self._W).reshape(
            q.shape[0], self.joint_dim_, self.n_components
        )
        return H[0] if single else H

    def tangent_basis_jacobian(self, Q: np.ndarray) -> np.ndarray:
        """``dH[n, a, k] / dq[n, b]``: (N, D) -> (N, D, d, D); (D,) -> (D, d, D). Per radian."""
        q, single = self._fast_input(Q)
        qn = (q - self.offset_) * self._inv_scale
        dH = self._basis_jacobian(qn, self._phi_n(qn)).copy()  # C order, like H
        return dH[0] if single else dH

    def tangent_basis_and_jacobian(
        self, Q: np.ndarray, n_jacobian: int | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """``H(q)`` at all points and ``dH/dq`` at the first ``n_jacobian``, from one feature
        evaluation (what a Newton step of the geodesic planner needs).

        ``Q`` (N, D) -> H (N, D, d) and dH (n_jacobian, D, d, D) (default ``n_jacobian = N``;
        0 gives an empty dH); a single point (D,) gives (D, d) and (D, d, D). The values are
        those of :meth:`tangent_basis` and :meth:`tangent_basis_jacobian` up to rounding; dH
        is a strided view (its memory is laid out as (n, b, a, k)). NaN or inf in ``Q``
        raise :class:`InputError`.
        """
        q, single = self._fast_input(Q)
        if not np.isfinite(q).all():
            raise InputError("Q contains NaN or infinite values")
        n = q.shape[0]
        n_jac = n if n_jacobian is None else int(n_jacobian)
        if not 0 <= n_jac <= n:
            raise InputError(f"n_jacobian must lie in [0, {n}], got {n_jacobian!r}")
        qn = (q - self.offset_) * self._inv_scale
        phi = self._phi_n(qn)
        H = (phi @ self._W).reshape(n, self.joint_dim_, self.n_components)
        dH = self._basis_jacobian(qn[:n_jac], phi[:n_jac])
        return (H[0], dH[0]) if single else (H, dH)

    def features(self, Q: np.ndarray) -> np.ndarray:
        """Feature vectors ``φ(q)``: (N, D) -> (N, f) (also (D,) -> (f,)), dimensionless."""
        q, single = self._checked_input(Q)
        phi = self._phi_n((q - self.offset_) * self._inv_scale)
        return phi[0] if single else phi

    def feature_jacobian(self, Q: np.ndarray) -> np.ndarray:
        """``dφ[n, f] / dq[n, b]``: (N, D) -> (N, f, D) (also (D,) -> (f, D)), per radian."""
        q, single = self._checked_input(Q)
        J = self._phi_jacobian_n((q - self.offset_) * self._inv_scale)
        return J[0] if single else J

    def loss(self, Q: np.ndarray, edges: np.ndarray) -> float:
        """LSML data term of pairs ``edges`` (M, 2) of points ``Q`` (N, D), dimensionless.

        ``mean_p min_ε ‖H(x̄_p) ε − Δ_p‖² / ‖Δ_p‖²``: each pair's residual is normalised by its
        own squared length ``‖Δ_p‖² = ‖q_j − q_i‖²``, so the value is the mean squared sine of
        the angle between an edge and the tangent space at its midpoint (0 = perfect, 1 =
        orthogonal). The minimum over ``ε`` is unpenalised. Pairs of coincident points are
        skipped.
        """
        self._require_fitted()
        Q = as_array(Q, "Q", shape=(None, self.joint_dim_))
        edges = _check_edges(edges, len(Q))
        Qn = (Q - self.offset_) * self._inv_scale
        return self._pair_loss(Qn, _drop_zero_edges(Qn, edges, warn=False))

    def score(self, Q: np.ndarray, edges: np.ndarray) -> float:
        """``-loss(Q, edges)`` (scikit-learn convention: higher is better)."""
        return -self.loss(Q, edges)

    # ------------------------------------------------------------------ persistence

    def save(self, path: str | Path) -> Path:
        """Write the model to ``path`` (``.npz`` appended if missing); returns the path."""
        arrays, metadata = self.to_arrays()
        return save_npz(path, FILE_KIND, FORMAT_VERSION, arrays, metadata)

    @classmethod
    def load(cls, path: str | Path) -> TangentSpaceModel:
        """Read a model written by :meth:`save`. Raises DataFileError for a bad file."""
        arrays, meta = load_npz(path, FILE_KIND, FORMAT_VERSION)
        return cls.from_arrays(arrays, meta, source=str(path))

    def to_arrays(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """The fitted model as arrays plus JSON-able metadata, e.g. to embed in another file.

        :meth:`from_arrays` inverts it; :meth:`save` writes exactly these.
        """
        self._require_fitted()
        arrays = {
            "centres": self.centres_,
            "widths": self.widths_,
            "theta": self.theta_,
            "offset": self.offset_,
            "loss_history": self.loss_history_,
            "restart_objectives": self.restart_objectives_,
        }
        metadata = {
            "model_format_version": FORMAT_VERSION,
            "params": self.get_params(),
            "scale": self.scale_,
            "joint_dim": self.joint_dim_,
            "n_features": self.n_features_,
            "train_error": _json_float(self.train_error_),
            "test_error": _json_float(self.test_error_),
            "best_restart": self.best_restart_,
            "n_pairs_train": self.n_pairs_train_,
            "n_pairs_test": self.n_pairs_test_,
            "fit_time": self.fit_time_,
        }
        return arrays, metadata

    @classmethod
    def from_arrays(
        cls, arrays: dict[str, np.ndarray], meta: dict[str, Any], source: str = "model arrays"
    ) -> TangentSpaceModel:
        """Rebuild a model from :meth:`to_arrays` output; DataFileError names ``source``."""
        version = meta.get("model_format_version")
        if not isinstance(version, int) or not 1 <= version <= FORMAT_VERSION:
            raise DataFileError(
                f"{source}: tangent-space model format version {version!r} is not supported "
                f"(this library reads versions 1 to {FORMAT_VERSION})"
            )
        names = ["centres", "widths", "theta", "offset", "loss_history", "restart_objectives"]
        require_arrays(source, arrays, names)
        if not isinstance(meta.get("params"), dict):
            raise DataFileError(f"{source}: malformed model metadata (no parameter table)")
        try:
            model = cls(**{k: meta["params"][k] for k in _PARAM_NAMES})
            model.scale_ = float(meta["scale"])
            model.joint_dim_ = int(meta["joint_dim"])
            model.n_features_ = int(meta["n_features"])
            model.train_error_ = _from_json_float(meta["train_error"])
            model.test_error_ = _from_json_float(meta["test_error"])
            model.best_restart_ = int(meta["best_restart"])
            model.n_pairs_train_ = int(meta["n_pairs_train"])
            model.n_pairs_test_ = int(meta["n_pairs_test"])
            model.fit_time_ = float(meta["fit_time"])
        except (KeyError, TypeError, ValueError) as exc:
            raise DataFileError(
                f"{source}: incomplete or malformed model metadata ({exc})"
            ) from exc
        model.centres_ = np.asarray(arrays["centres"], dtype=float)
        model.widths_ = np.asarray(arrays["widths"], dtype=float)
        model.theta_ = np.asarray(arrays["theta"], dtype=float)
        model.offset_ = np.asarray(arrays["offset"], dtype=float)
        model.loss_history_ = np.asarray(arrays["loss_history"], dtype=float)
        model.restart_objectives_ = np.asarray(arrays["restart_objectives"], dtype=float)
        problems = _array_problems(model)
        if problems:
            raise DataFileError(f"{source}: inconsistent model arrays: {'; '.join(problems)}")
        model._prepare_features()
        model._prepare_theta()
        return model

    # ------------------------------------------------------------------ internals

    def _prepare_features(self) -> None:
        # Precomputed, normalised-coordinate quantities for the hot path.
        self._inv_scale = 1.0 / self.scale_
        self._cn = (self.centres_ - self.offset_) * self._inv_scale
        self._cn_sq = np.sum(self._cn**2, axis=1)
        self._cn_m2t = np.ascontiguousarray(-2.0 * self._cn.T)
        self._inv_w = self.scale_**2 / self.widths_
        self._neg_inv_w = -self._inv_w

    def _prepare_theta(self) -> None:
        # W[f, a*d + k] = theta[k, a, f], so that phi @ W reshapes straight to (N, D, d).
        f, dim = self.n_features_, self.joint_dim_
        m = self._cn.shape[0]
        W = np.ascontiguousarray(self.theta_.transpose(2, 1, 0).reshape(f, -1))
        # The basis Jacobian as ONE product (see _basis_jacobian): row f < m of _jac_W is
        # [W_f, cn_f[0] W_f, ..., cn_f[D-1] W_f]; with linear features a row m (it meets
        # the constant feature 1) holds minus their constant derivative, [0, -W_lin / scale].
        dd = W.shape[1]
        linear = bool(self.linear_features)
        jac_W = np.zeros((m + linear, dd * (1 + dim)))
        jac_W[:m, :dd] = W[:m]
        jac_W[:m, dd:] = (self._cn[:, :, None] * W[:m, None, :]).reshape(m, dim * dd)
        # Per-feature factors c_f of the product: dφ_f/dq = c_f φ_f (q̂ - ĉ_f) for the RBFs.
        jac_w = -2.0 * self._inv_scale * self._inv_w
        if linear:
            jac_W[m, dd:] = -(W[m + 1 :] * self._inv_scale).reshape(-1)
            jac_w = np.append(jac_w, 1.0)
        self._jac_W, self._jac_w = jac_W, jac_w
        self._W = W

    def _require_fitted(self) -> None:
        if getattr(self, "_W", None) is None:
            raise NotFittedError(
                "this TangentSpaceModel is not fitted yet: call fit(Q, edges) or "
                "TangentSpaceModel.load(path) first"
            )

    def _fast_input(self, Q) -> tuple[np.ndarray, bool]:
        if self._W is None:
            self._require_fitted()
        q = np.asarray(Q, dtype=float)
        if q.ndim == 1:
            q = q[None]
            single = True
        else:
            single = False
        if q.ndim != 2 or q.shape[1] != self.joint_dim_:
            raise InputError(
                f"Q must have shape ({self.joint_dim_},) or (N, {self.joint_dim_}), "
                f"got {np.shape(Q)}"
            )
        return q, single

    def _checked_input(self, Q) -> tuple[np.ndarray, bool]:
        self._require_fitted()
        q = as_array(Q, "Q", shape=(self.joint_dim_,), allow_batch=True)
        return (q[None], True) if q.ndim == 1 else (q, False)

    def _phi_n(self, qn: np.ndarray) -> np.ndarray:
        """Features of normalised points ``qn`` (N, D) -> (N, f)."""
        n, m = qn.shape[0], self._cn.shape[0]
        phi = np.empty((n, self.n_features_))
        if m:
            # Expanded squared distance: one matmul instead of an (N, m, D) temporary.
            arg = qn @ self._cn_m2t  # -2 q̂·ĉ
            arg += self._cn_sq
            arg += np.einsum("na,na->n", qn, qn)[:, None]
            np.maximum(arg, 0.0, out=arg)
            arg *= self._neg_inv_w  # minus the exponent
            rbf = phi[:, :m]
            np.exp(arg, out=rbf)
            # Far tails would underflow to subnormal products inside BLAS, which run ~20×
            # slower; a cut at exp(-80) ≈ 2e-35 is far below any effect on H.
            rbf[arg < -_RBF_CUTOFF] = 0.0
        if self.linear_features:
            phi[:, m] = 1.0
            phi[:, m + 1 :] = qn
        return phi

    def _phi_jacobian_n(self, qn: np.ndarray) -> np.ndarray:
        """``dφ/dq`` (original units) at normalised points ``qn`` (N, D) -> (N, f, D)."""
        n, dim = qn.shape
        m = self._cn.shape[0]
        J = np.zeros((n, self.n_features_, dim))
        if m:
            diff = qn[:, None, :] - self._cn[None]
            arg = np.sum(diff**2, axis=2) * self._inv_w
            rbf = np.exp(-arg)
            rbf[arg > _RBF_CUTOFF] = 0.0
            J[:, :m] = (-2.0 * self._inv_scale) * (rbf * self._inv_w)[:, :, None] * diff
        if self.linear_features:
            J[:, m + 1 :] = np.eye(dim) * self._inv_scale
        return J

    def _basis_jacobian(self, qn: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """``dH/dq`` (N, D, d, D), per radian, at normalised points ``qn`` (N, D) with features
        ``phi`` (N, f); a strided view of an (N, b, a, k) array.

        ``dH[n, a, k, b] = Σ_f W[f, ak] c_nf (q̂_nb - ĉ_fb) + L[b, ak]`` (c the RBF's derivative
        factor, L the linear features' constant part) is computed as
        ``q̂_nb (c W)_n,ak - (c [ĉ W; -L])_n,b,ak``: one GEMM over the RBFs instead of N
        small products and no (N, n_rbf, D) difference array; this is what makes the
        geodesic planner's Newton iteration cheap.
        """
        n, dim = qn.shape
        d = self.n_components
        dd = dim * d
        jac_W = self._jac_W
        c = phi[:, : jac_W.shape[0]] * self._jac_w  # (n, m [+ 1]): the constant feature's 1
        # In row blocks small enough for OpenBLAS to stay on one thread: at D ~ 20 one
        # threaded GEMM ran several times slower on a busy 2-core machine than the blocks.
        rows = max(1, _GEMM_ONE_THREAD // jac_W.size)
        if rows >= n:
            T = c @ jac_W  # (n, dd + D dd)
        else:
            T = np.empty((n, jac_W.shape[1]))
            for i in range(0, n, rows):
                np.matmul(c[i : i + rows], jac_W, out=T[i : i + rows])
        dHt = qn[:, :, None] * T[:, None, :dd]
        dHt -= T[:, dd:].reshape(n, dim, dd)
        return dHt.reshape(n, dim, dim, d).transpose(0, 2, 3, 1)

    def _pair_loss(self, Qn: np.ndarray, edges: np.ndarray) -> float:
        """Mean squared sine between each edge and span H(midpoint); edges already clean."""
        qi, qj = Qn[edges[:, 0]], Qn[edges[:, 1]]
        delta = qj - qi
        u = delta / np.linalg.norm(delta, axis=1, keepdims=True)
        H = (self._phi_n(0.5 * (qi + qj)) @ self._W).reshape(len(u), self.joint_dim_, -1)
        # SVD rather than normal equations: H may be rank deficient far from the data.
        U, s, _ = np.linalg.svd(H, full_matrices=False)
        keep = s > 1e-10 * np.maximum(s[:, :1], np.finfo(float).tiny)
        U = U * keep[:, None, :]
        proj = np.einsum("pak,pa->pk", U, u)
        residual = u - np.einsum("pak,pk->pa", U, proj)
        return float(np.mean(np.sum(residual**2, axis=1)))


# ---------------------------------------------------------------------- helpers


def _array_problems(model: TangentSpaceModel) -> list[str]:
    """What is wrong with a rebuilt model's arrays (empty when nothing): each wrong shape
    with the shape expected, each array holding NaN or inf with how many such entries."""
    dim, f, d = model.joint_dim_, model.n_features_, model.n_components
    expected_f = model.n_rbf + (1 + dim if model.linear_features else 0)
    problems = []
    if f != expected_f:
        problems.append(f"n_features {f}, expected {expected_f} for n_rbf={model.n_rbf}")
    expected = {
        "theta": (d, dim, f),
        "centres": (model.n_rbf, dim),
        "widths": (model.n_rbf,),
        "offset": (dim,),
    }
    for name, shape in expected.items():
        array = getattr(model, f"{name}_")
        if array.shape != shape:
            problems.append(f"{name} has shape {array.shape}, expected {shape}")
        bad = int(np.size(array) - np.count_nonzero(np.isfinite(array)))
        if bad:
            problems.append(f"{name} holds {bad} non-finite value{'s' if bad > 1 else ''}")
    widths = model.widths_[np.isfinite(model.widths_)]
    if np.any(widths <= 0):
        problems.append(f"widths holds {int(np.sum(widths <= 0))} non-positive value(s)")
    if not (np.isfinite(model.scale_) and model.scale_ > 0):
        problems.append(f"scale {model.scale_} is not a positive number")
    return problems


def _check_edges(edges, n_points: int) -> np.ndarray:
    """Validate neighbour pairs (M, 2) of indices into ``n_points`` points; returns int64."""
    try:
        e = np.asarray(edges)
    except (TypeError, ValueError) as exc:
        raise InputError(f"edges must be an (M, 2) integer array ({exc})") from exc
    if e.ndim != 2 or e.shape[1] != 2:
        raise InputError(f"edges must have shape (M, 2), got {e.shape}")
    if e.shape[0] == 0:
        raise InputError("edges is empty: need at least one neighbour pair")
    if not np.issubdtype(e.dtype, np.integer):
        integral = (
            np.issubdtype(e.dtype, np.floating)
            and np.all(np.isfinite(e))
            and np.all(e == np.round(e))
        )
        if not integral:
            raise InputError(f"edges must hold integer point indices, got dtype {e.dtype}")
    e = e.astype(np.int64)
    bad = np.flatnonzero(np.any((e < 0) | (e >= n_points), axis=1))
    if bad.size:
        r = bad[0]
        raise InputError(
            f"edges index out of range: Q has {n_points} points (indices 0..{n_points - 1}) "
            f"but {bad.size} pair(s) fall outside, e.g. row {r}: ({e[r, 0]}, {e[r, 1]})"
        )
    loops = np.flatnonzero(e[:, 0] == e[:, 1])
    if loops.size:
        r = loops[0]
        raise InputError(
            f"edges contains {loops.size} self-loop(s) (i == j), e.g. row {r}: "
            f"({e[r, 0]}, {e[r, 1]})"
        )
    return e


def _drop_zero_edges(Qn: np.ndarray, edges: np.ndarray, warn: bool) -> np.ndarray:
    length = np.linalg.norm(Qn[edges[:, 1]] - Qn[edges[:, 0]], axis=1)
    keep = length > _MIN_EDGE
    if warn and not np.all(keep):
        warnings.warn(
            f"{np.count_nonzero(~keep)} pair(s) join coincident points and were ignored",
            stacklevel=3,
        )
    if not np.any(keep):
        raise InputError("every pair in edges joins two coincident points")
    return edges[keep]


def _kmeans(X: np.ndarray, k: int, rng: np.random.Generator, max_iter: int = 100) -> np.ndarray:
    """Seeded k-means++ then Lloyd iterations; deterministic for a given ``rng`` state."""
    n = len(X)
    centres = np.empty((k, X.shape[1]))
    centres[0] = X[rng.integers(n)]
    d2 = np.sum((X - centres[0]) ** 2, axis=1)
    for c in range(1, k):
        # Already chosen points have d2 == 0, so with >= k distinct points centres are distinct.
        centres[c] = X[rng.choice(n, p=d2 / d2.sum())]
        d2 = np.minimum(d2, np.sum((X - centres[c]) ** 2, axis=1))
    for _ in range(max_iter):
        sq = np.sum(X**2, axis=1)[:, None] + np.sum(centres**2, axis=1) - 2.0 * X @ centres.T
        labels = np.argmin(sq, axis=1)
        counts = np.bincount(labels, minlength=k)
        sums = np.zeros_like(centres)
        np.add.at(sums, labels, X)
        new = centres.copy()
        filled = counts > 0  # an emptied cluster keeps its previous centre
        new[filled] = sums[filled] / counts[filled, None]
        if np.array_equal(new, centres):
            break
        centres = new
    return centres


def _rbf_widths(X: np.ndarray, centres: np.ndarray, rbf_scale: float) -> np.ndarray:
    """``rbf_scale ×`` squared distance of each centre to its nearest other centre."""
    if len(centres) == 1:
        # No other centre: use the mean squared distance of the data to the single centre.
        nearest = np.array([np.mean(np.sum((X - centres[0]) ** 2, axis=1))])
    else:
        sq = np.sum((centres[:, None, :] - centres[None, :, :]) ** 2, axis=2)
        np.fill_diagonal(sq, np.inf)
        nearest = sq.min(axis=1)
    # Coincident centres (only possible from an emptied cluster) would give zero widths.
    floor = 1e-6 * max(float(np.median(nearest)), 1e-12)
    return rbf_scale * np.maximum(nearest, floor)


def _json_float(value: float) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


def _from_json_float(value: float | None) -> float:
    return float("nan") if value is None else float(value)
