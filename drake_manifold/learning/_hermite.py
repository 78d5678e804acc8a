"""The Hermite RBF system of the sensitivity charts: the saddle-point matrix of a Gaussian
Hermite interpolant, its factorisation and back substitution (docs/DESIGN.md §13). Shared
by :mod:`drake_manifold.learning.chart`'s interpolants."""

from __future__ import annotations

import warnings

import numpy as np
from scipy.linalg import LinAlgWarning
from scipy.linalg.lapack import get_lapack_funcs


def factor_hermite_system(X: np.ndarray, eps2: float, ridge: float) -> tuple:
    """The Bunch-Kaufman factorisation (LAPACK ``?sytrf``) of :func:`hermite_system`, for
    :func:`solve_factored`: what ``scipy.linalg.solve(assume_a="sym")`` computes, kept so
    that a second right-hand side costs a back substitution, not a factorisation."""
    # The system is symmetric, so its transpose is the same matrix in the Fortran order
    # LAPACK factors in place: no copy of it.
    system = hermite_system(X, eps2, ridge).T
    sytrf, sytrf_lwork = get_lapack_funcs(("sytrf", "sytrf_lwork"), (system,))
    # The optimal work size: the default (minimal) one runs the unblocked algorithm.
    lwork = max(1, int(sytrf_lwork(system.shape[0], lower=0)[0]))
    lu, ipiv, info = sytrf(system, lwork=lwork, lower=0, overwrite_a=True)
    if info < 0:
        raise ValueError(f"LAPACK sytrf: argument {-info} is invalid")
    if info > 0:
        raise np.linalg.LinAlgError("the Hermite system is singular")
    return lu, ipiv


def solve_factored(factor: tuple, rhs: np.ndarray) -> np.ndarray:
    """The solution of a factored Hermite system for ``rhs`` ``(m, k)`` (``?sytrs``)."""
    lu, ipiv = factor
    (sytrs,) = get_lapack_funcs(("sytrs",), (lu,))
    with warnings.catch_warnings():
        # Flat Gaussians are ill-conditioned by nature: the ridge regularises them and the
        # held-out error judges the result.
        warnings.simplefilter("ignore", LinAlgWarning)
        coef, info = sytrs(lu, ipiv, rhs, lower=0)
    if info != 0 or not np.all(np.isfinite(coef)):
        raise np.linalg.LinAlgError("the Hermite system is singular")
    return coef


def hermite_system(X: np.ndarray, eps2: float, ridge: float) -> np.ndarray:
    """The symmetric saddle-point matrix ``(m + 1 + d, m + 1 + d)``, ``m = n (1 + d)``, of
    the Gaussian ``exp(-eps2 |x - y|²)`` Hermite interpolant at centres ``X`` ``(n, d)``:
    values, then the derivative functionals ordered ``(centre, direction)``, ``ridge`` on
    their diagonal, bordered by the affine tail ``[1, x]`` (whose derivative functionals see
    the slope only). Built block by block into the one array (``n × n`` temporaries), since
    at a thousand demos of a 3-D task the matrix alone is 128 MB."""
    n, d = X.shape
    m = n * (1 + d)
    S = np.zeros((m + 1 + d, m + 1 + d))
    phi = np.zeros((n, n))
    rk, rl, block = np.empty((n, n)), np.empty((n, n)), np.empty((n, n))
    for k in range(d):
        np.subtract(X[:, None, k], X[None, :, k], out=rk)
        phi += rk * rk
    phi *= -eps2
    np.exp(phi, out=phi)
    S[:n, :n] = phi
    for k in range(d):
        np.subtract(X[:, None, k], X[None, :, k], out=rk)  # x_i - x_j along k
        np.multiply(rk, phi, out=block)
        block *= 2 * eps2  # d phi / d y_k at (x_i, x_j)
        S[:n, n + k : m : d] = block
        S[n + k : m : d, :n] = -block
        for l in range(k, d):
            np.subtract(X[:, None, l], X[None, :, l], out=rl)
            np.multiply(rk, rl, out=block)
            block *= -4 * eps2**2
            if l == k:
                block += 2 * eps2
            block *= phi
            S[n + l : m : d, n + k : m : d] = block
            if l != k:
                S[n + k : m : d, n + l : m : d] = block
    S.flat[: m * len(S) : len(S) + 1] += ridge
    S[:n, m] = S[m, :n] = 1.0
    S[:n, m + 1 :] = X
    S[m + 1 :, :n] = X.T
    for k in range(d):
        S[n + k : m : d, m + 1 + k] = S[m + 1 + k, n + k : m : d] = 1.0
    return S
