"""The chart interpolant's block-sparse evaluation against the formula it implements
(docs/DESIGN.md §13): value and Jacobian from the same coefficients, computed densely here."""

import numpy as np
import pytest

from drake_manifold.learning import chart as chart_module
from drake_manifold.learning.chart import _Interpolant


def _dense(X, a, b, c0, C, eps2, z):
    """``s(z) = Σ_j a_j φ_j + 2ε² Σ_jk b_jk r_jk φ_j + c0 + z C`` and its Jacobian
    ``(m, D, d)``, straight from the (m, n, d) differences."""
    c = 2.0 * eps2
    r = z[:, None, :] - X[None]
    phi = np.exp(-eps2 * np.sum(r * r, axis=-1))
    value = phi @ a + c * np.einsum("mnk,mn,nkD->mD", r, phi, b) + c0 + z @ C
    jac = (
        c * np.einsum("mn,nlD->mDl", phi, b)
        - c * np.einsum("mnl,mn,nD->mDl", r, phi, a)
        - c * c * np.einsum("mnk,mnl,mn,nkD->mDl", r, r, phi, b)
        + C.T[None]
    )
    return value, jac


@pytest.fixture(params=["block products", "one product"])
def layout(request, monkeypatch):
    """Both ways of forming the Jacobian, whatever the sizes: the block products (large
    charts) and the single product with the zero blocks (small ones)."""
    minimum = 0 if request.param == "block products" else float("inf")
    monkeypatch.setattr(chart_module, "_BLOCK_PRODUCTS_MIN", minimum)
    return request.param


@pytest.mark.parametrize("d", [1, 2, 3])
@pytest.mark.parametrize("m", [1, 9])
def test_value_and_jacobian_match_the_dense_formula(d, m, layout):
    rng = np.random.default_rng(10 * d + m)
    n, D, eps2 = 17, 5, 0.7
    X = rng.normal(size=(n, d))
    a, b = rng.normal(size=(n, D)), rng.normal(size=(n, d, D))
    c0, C = rng.normal(size=D), rng.normal(size=(d, D))
    chart = _Interpolant.from_coefficients(X, a, b, c0, C, eps2)
    z = np.concatenate([rng.normal(size=(m - m // 3, d)), rng.uniform(-6, 6, (m // 3, d))])
    value, jac = chart(z, jacobian=True)
    ref_value, ref_jac = _dense(X, a, b, c0, C, eps2, z)
    assert value.shape == (m, D) and jac.shape == (m, D, d)
    assert np.abs(value - ref_value).max() <= 1e-12 * np.abs(ref_value).max()
    assert np.abs(jac - ref_jac).max() <= 1e-12 * np.abs(ref_jac).max()
    # The value-only call: the same features, its own product.
    assert np.abs(chart(z) - value).max() <= 1e-13 * np.abs(ref_value).max()


def test_a_fitted_chart_reads_its_coefficients_back_in_the_same_layout(layout):
    # fit() goes through from_coefficients: the value weights are [a; 2ε² b_k; c0; C].
    rng = np.random.default_rng(3)
    X = np.stack(np.meshgrid(np.linspace(-1, 1, 4), np.linspace(-1, 1, 3)), -1).reshape(-1, 2)
    Q, G = rng.normal(size=(12, 4)), rng.normal(size=(12, 4, 2))
    chart = _Interpolant.fit(X, Q, G, eps2=2.0, ridge=1e-12)
    n, d, D = 12, 2, 4
    V = chart.value_weights
    assert V.shape == ((1 + d) * n + 1 + d, D)
    a, b = V[:n], V[n : (1 + d) * n].reshape(d, n, D).transpose(1, 0, 2) / (2 * chart.eps2)
    z = rng.uniform(-2, 2, (6, 2))
    value, jac = chart(z, jacobian=True)
    ref_value, ref_jac = _dense(X, a, b, V[(1 + d) * n], V[(1 + d) * n + 1 :], chart.eps2, z)
    assert np.abs(value - ref_value).max() <= 1e-9 * np.abs(ref_value).max()
    assert np.abs(jac - ref_jac).max() <= 1e-9 * np.abs(ref_jac).max()
    assert np.abs(chart(X) - Q).max() < 1e-6  # still the Hermite interpolant of the data


def test_an_empty_batch_gives_empty_values_and_jacobians(layout):
    rng = np.random.default_rng(5)
    X = rng.normal(size=(8, 3))
    chart = _Interpolant.from_coefficients(
        X, rng.normal(size=(8, 2)), rng.normal(size=(8, 3, 2)), np.zeros(2), np.eye(3, 2), 0.5
    )
    value, jac = chart(np.zeros((0, 3)), jacobian=True)
    assert (
        value.shape == (0, 2) and jac.shape == (0, 2, 3) and chart(np.zeros((0, 3))).shape == (0, 2)
    )


def _kernel():
    pytest.importorskip("numba")
    from drake_manifold.planning import _chart_kernel

    return _chart_kernel


@pytest.mark.parametrize("d", [1, 2, 3])
def test_the_compiled_chart_evaluation_matches_the_dense_formula(d):
    kernel = _kernel()
    rng = np.random.default_rng(d)
    n, D, m, eps2 = 17, 5, 9, 0.7
    X = rng.normal(size=(n, d))
    a, b = rng.normal(size=(n, D)), rng.normal(size=(n, d, D))
    c0, C = rng.normal(size=D), rng.normal(size=(d, D))
    chart = _Interpolant.from_coefficients(X, a, b, c0, C, eps2)
    z = rng.normal(scale=1.5, size=(m, d))
    Q, T = np.empty((m, D)), np.empty((m, D, d))
    kernel.chart_values(z, *chart.kernel_coefficients, eps2, Q, T)
    value, jac = _dense(X, a, b, c0, C, eps2, z)
    assert np.abs(Q - value).max() < 1e-12 * max(1.0, np.abs(value).max())
    assert np.abs(T - jac).max() < 1e-12 * max(1.0, np.abs(jac).max())
    W = rng.normal(size=(m, D))
    curvature = np.empty((m, d, d))
    kernel.chart_curvature(z, *chart.kernel_coefficients[:3], eps2, W, curvature)
    expected = np.einsum("ja,jakl->jkl", W, chart.hessian(z))
    assert np.abs(curvature - expected).max() < 1e-12 * max(1.0, np.abs(expected).max())


def test_the_compiled_banded_cholesky_solves_and_reports_lapacks_minor():
    from scipy.linalg import lapack

    kernel = _kernel()
    rng = np.random.default_rng(3)
    N, kd = 12, 3
    full = np.zeros((N, N))
    for i in range(N):
        for k in range(max(0, i - kd), i + 1):
            full[i, k] = full[k, i] = rng.normal()
    full += 8.0 * np.eye(N)  # diagonally dominant: positive definite
    band = np.array(
        [[full[i, i - t] if i - t >= 0 else 0.0 for t in range(kd + 1)] for i in range(N)]
    )
    rhs, x = rng.normal(size=N), np.empty(N)
    assert kernel.banded_cholesky_solve(band.copy(), rhs, kd, x) == 0
    assert np.allclose(full @ x, rhs, atol=1e-12)
    indefinite = band.copy()
    indefinite[5, 0] = -1.0
    ab = np.zeros((kd + 1, N))
    for i in range(N):
        for t in range(kd + 1):
            if i - t >= 0:
                ab[t, i - t] = indefinite[i, t]
    info = lapack.dpbsv(ab, rhs[:, None], lower=1)[2]
    assert kernel.banded_cholesky_solve(indefinite, rhs, kd, x) == info > 0


def test_the_compiled_exponential_is_within_one_ulp_of_numpys_and_keeps_nan():
    kernel = _kernel()
    x = -np.random.default_rng(5).uniform(0.0, 708.0, 20_000)
    x[:6] = [0.0, -1e-300, -0.5 * np.log(2.0), -np.log(2.0), -708.0, -1e-9]
    out = x.copy()
    kernel.exp_nonpositive(out, np.empty_like(x))
    expected = np.exp(x)
    assert (np.abs(out - expected) <= np.spacing(expected)).all()
    edge = np.array([np.nan, -np.inf, -800.0])
    kernel.exp_nonpositive(edge, np.empty(3))
    assert np.isnan(edge[0]) and np.allclose(edge[1:], np.exp(-708.0), rtol=1e-15)
