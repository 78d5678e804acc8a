"""The geodesic planner's fast path against reference formulas (docs/DESIGN.md §2.3, "Speed").

The Newton linearisation was rearranged for speed (one fused LSML call for H and dH, closed-form
Gram inverses, contractions on dH's transposed layout, the last manifold residual from the
linearisation). These tests pin its results to the straightforward formulas: the model's
fused call against its separate calls and the feature Jacobian, F and the Jacobian blocks
against a plain dense re-derivation, and whole plans against the same plans through the bare
:class:`~drake_manifold.planning.geodesic.TangentField` protocol.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from drake_manifold.errors import InputError
from drake_manifold.learning.lsml import TangentSpaceModel
from drake_manifold.planning._path_ops import FieldNotFinite, gram_inverse
from drake_manifold.planning.geodesic import GeodesicPlanner, manifold_residual


def sphere_data(n: int = 120, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Points on a unit-sphere cap and their undirected 10-nearest-neighbour pairs."""
    rng = np.random.default_rng(seed)
    z = rng.uniform(np.cos(np.pi / 3), 1.0, n)
    azimuth = rng.uniform(0.0, 2 * np.pi, n)
    r = np.sqrt(1.0 - z**2)
    X = np.c_[r * np.cos(azimuth), r * np.sin(azimuth), z]
    _, idx = cKDTree(X).query(X, 11)
    pairs = np.c_[np.repeat(np.arange(n), 10), idx[:, 1:].ravel()]
    return X, np.unique(np.sort(pairs, axis=1), axis=0)


@pytest.fixture(scope="module")
def models() -> dict[str, TangentSpaceModel]:
    X, edges = sphere_data()
    kw = {"n_restarts": 3, "random_state": 0}
    return {
        "rbf+linear": TangentSpaceModel(2, n_rbf=10, **kw).fit(X, edges),
        "rbf only": TangentSpaceModel(2, n_rbf=10, linear_features=False, **kw).fit(X, edges),
        "linear only": TangentSpaceModel(2, n_rbf=0, **kw).fit(X, edges),
    }


class ProtocolOnly:
    """A field seen only through the two TangentField methods (no fused call)."""

    def __init__(self, field):
        self.field = field

    def tangent_basis(self, Q):
        return self.field.tangent_basis(Q)

    def tangent_basis_jacobian(self, Q):
        return self.field.tangent_basis_jacobian(Q)


class TwistedGraphField:
    """Graphs q[3:] = A sin(W q[:3]) in R^6 (d = 3, so the Gram inverse is LAPACK's), with a
    q-dependent mix of the columns so that the basis is neither orthonormal nor constant."""

    def __init__(self, seed: int = 0):
        rng = np.random.default_rng(seed)
        self.A = 0.5 * rng.standard_normal(3)
        self.W = rng.standard_normal((3, 3))

    def tangent_basis(self, Q):
        Q = np.asarray(Q, dtype=float)
        c = np.cos(Q[:, :3] @ self.W.T)
        H = np.zeros((len(Q), 6, 3))
        H[:, :3] = np.eye(3)
        H[:, 3:] = (self.A * c)[:, :, None] * self.W[None]
        H[:, :, 0] *= (1.5 + Q[:, 3])[:, None]
        return H

    def tangent_basis_jacobian(self, Q, h: float = 1e-6):
        Q = np.asarray(Q, dtype=float)
        cols = [
            (self.tangent_basis(Q + h * e) - self.tangent_basis(Q - h * e)) / (2 * h)
            for e in np.eye(6)
        ]
        return np.stack(cols, axis=-1)


def reference_linearisation(field, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """F (m, D) and the dense Jacobian (mD, mD) by the plain formulas of docs/DESIGN.md §2.3."""
    n, D = Q.shape
    S, m = n - 1, n - 2
    Z = np.concatenate([0.5 * (Q[1:] + Q[:-1]), Q[1:-1]])
    H = field.tangent_basis(Z)
    dH = field.tangent_basis_jacobian(Z)
    Hp = np.linalg.pinv(H)
    IP = np.eye(D) - H @ Hp
    delta = Q[1:] - Q[:-1]
    eps = np.einsum("ska,sa->sk", Hp[:S], delta)
    r = np.einsum("sab,sb->sa", IP[:S], delta)
    G = np.einsum("sk,sakb->sab", eps, dH[:S])
    Mr = np.einsum("sa,sakb->skb", r, dH[:S])
    C = 0.5 * (IP[:S] @ G + Hp[:S].transpose(0, 2, 1) @ Mr)
    Jp, Jm = IP[:S] - C, -IP[:S] - C  # dr_i/dq_{i+1}, dr_i/dq_i
    gM = np.einsum("sab,sa->sb", Jp[:-1], r[:-1]) + np.einsum("sab,sa->sb", Jm[1:], r[1:])
    g = 2.0 * Q[1:-1] - Q[:-2] - Q[2:]
    x = g - gM
    IPp, Pp, Hpp = IP[S:], np.eye(D) - IP[S:], Hp[S:]
    F = g - np.einsum("jab,jb->ja", IPp, x)
    # Gauss-Newton Hessian of ½ err_M, block tridiagonal.
    Hd = np.einsum("sab,sac->sbc", Jp[:-1], Jp[:-1]) + np.einsum("sab,sac->sbc", Jm[1:], Jm[1:])
    Hu = np.einsum("sab,sac->sbc", Jm[1:-1], Jp[1:-1])  # block (j, j+1): segment j+1
    a = np.einsum("jka,ja->jk", Hpp, x)
    b = np.einsum("jab,jb->ja", IPp, x)
    A = np.einsum("jk,jakb->jab", a, dH[S:])
    B = np.einsum("ja,jakb->jkb", b, dH[S:])
    K = np.zeros((m * D, m * D))
    for j in range(m):
        rows = slice(j * D, (j + 1) * D)
        K[rows, rows] = IPp[j] @ (Hd[j] + A[j]) + 2.0 * Pp[j] + Hpp[j].T @ B[j]
        if j + 1 < m:
            up = slice((j + 1) * D, (j + 2) * D)
            K[rows, up] = IPp[j] @ Hu[j] - Pp[j]
            K[up, rows] = IPp[j + 1] @ Hu[j].T - Pp[j + 1]
    return F, K


def dense_from_blocks(blocks: np.ndarray, m: int, D: int) -> np.ndarray:
    b = blocks.reshape(3 * m - 2, D, D)
    K = np.zeros((m * D, m * D))
    for j in range(m):
        K[j * D : (j + 1) * D, j * D : (j + 1) * D] = b[j]
    for j in range(m - 1):
        K[j * D : (j + 1) * D, (j + 1) * D : (j + 2) * D] = b[m + j]
        K[(j + 1) * D : (j + 2) * D, j * D : (j + 1) * D] = b[2 * m - 1 + j]
    return K


class CurveField:
    """The helix-like curve q(u) = (u, sin u, u² / 2) in R^3 (d = 1), its unnormalised tangent
    as the basis."""

    def on_curve(self, u: float) -> np.ndarray:
        return np.r_[u, np.sin(u), 0.5 * u * u]

    def tangent_basis(self, Q):
        u = Q[:, 0]
        return np.stack([np.ones_like(u), np.cos(u), u], axis=1)[:, :, None]

    def tangent_basis_jacobian(self, Q):
        dH = np.zeros((len(Q), 3, 1, 3))
        dH[:, 1, 0, 0] = -np.sin(Q[:, 0])
        dH[:, 2, 0, 0] = 1.0
        return dH


def bent_path(q0: np.ndarray, q1: np.ndarray, n: int, bend: np.ndarray) -> np.ndarray:
    t = np.linspace(0.0, 1.0, n)[:, None]
    return (1 - t) * q0 + t * q1 + np.sin(np.pi * t) * bend


# ------------------------------------------------------------------------- the LSML model


@pytest.mark.parametrize("kind", ["rbf+linear", "rbf only", "linear only"])
def test_fused_basis_and_jacobian_equal_the_separate_calls(models, kind):
    model = models[kind]
    rng = np.random.default_rng(3)
    Q = sphere_data(12, seed=5)[0] + 0.05 * rng.standard_normal((12, 3))
    Q[-1] = [2.0, -1.0, 0.0]  # far outside the data too
    H, dH = model.tangent_basis_and_jacobian(Q)
    np.testing.assert_allclose(H, model.tangent_basis(Q), rtol=0, atol=1e-15)
    np.testing.assert_allclose(dH, model.tangent_basis_jacobian(Q), rtol=0, atol=1e-14)
    # Independently, through the feature Jacobian: dH[n, a, k, b] = Σ_f θ[k, a, f] dφ[n, f, b].
    reference = np.einsum("kaf,nfb->nakb", model.theta_, model.feature_jacobian(Q))
    np.testing.assert_allclose(dH, reference, rtol=0, atol=1e-13)
    H5, dH5 = model.tangent_basis_and_jacobian(Q, 5)
    assert dH5.shape == (5, 3, 2, 3)
    np.testing.assert_array_equal(H5, H)
    np.testing.assert_allclose(dH5, dH[:5], rtol=0, atol=1e-15)
    assert model.tangent_basis_and_jacobian(Q, 0)[1].shape == (0, 3, 2, 3)
    h1, dh1 = model.tangent_basis_and_jacobian(Q[2])
    assert h1.shape == (3, 2) and dh1.shape == (3, 2, 3)
    np.testing.assert_allclose(dh1, dH[2], rtol=0, atol=1e-15)


def test_fused_call_rejects_bad_input(models):
    model = models["rbf+linear"]
    with pytest.raises(InputError, match="NaN"):
        model.tangent_basis_and_jacobian(np.array([[0.0, np.nan, 1.0]]))
    with pytest.raises(InputError, match="n_jacobian"):
        model.tangent_basis_and_jacobian(np.zeros((2, 3)), 3)
    with pytest.raises(InputError, match="shape"):
        model.tangent_basis_and_jacobian(np.zeros((2, 4)))


# ------------------------------------------------------------------------- the linearisation


@pytest.mark.parametrize("d", [1, 2, 3, 4])
def test_gram_inverse_matches_lapack_and_refuses_lost_rank(d):
    H = np.random.default_rng(d).standard_normal((7, 6, d))
    gram = H.transpose(0, 2, 1) @ H
    np.testing.assert_allclose(gram_inverse(gram), np.linalg.inv(gram), rtol=1e-12, atol=0)
    H[3, :, 0] = 0.0 if d == 1 else H[3, :, 1]  # a basis that lost rank
    with pytest.raises(FieldNotFinite):
        gram_inverse(H.transpose(0, 2, 1) @ H)


@pytest.mark.parametrize("which", ["lsml", "lsml protocol", "twisted d=3"])
def test_linearisation_matches_the_dense_reference(models, which):
    if which == "twisted d=3":
        field = TwistedGraphField()
        q0, q1 = np.r_[0.1, -0.2, 0.3, 0.0, 0.0, 0.0], np.r_[0.6, 0.3, -0.1, 0.0, 0.0, 0.0]
        q0[3:], q1[3:] = field.A * np.sin(field.W @ q0[:3]), field.A * np.sin(field.W @ q1[:3])
        bend = 0.05 * np.r_[1.0, -0.5, 0.2, 0.3, 0.1, -0.4]
    else:
        field = models["rbf+linear"] if which == "lsml" else ProtocolOnly(models["rbf+linear"])
        q0, q1 = np.r_[0.3, 0.1, 0.95], np.r_[-0.2, 0.5, 0.84]
        bend = np.r_[0.02, -0.03, 0.05]
    Q = bent_path(q0, q1, 9, bend)
    planner = GeodesicPlanner(field, n_via=9)
    D = Q.shape[1]
    F, blocks, seg = planner._linearise(Q, D, True)
    F_ref, K_ref = reference_linearisation(field, Q)
    scale = np.abs(K_ref).max()
    np.testing.assert_allclose(F, F_ref, rtol=0, atol=1e-13 * max(1.0, np.abs(F_ref).max()))
    np.testing.assert_allclose(dense_from_blocks(blocks, 7, D), K_ref, rtol=0, atol=1e-12 * scale)
    F2, none, seg2 = planner._linearise(Q, D, False)  # residual only: same F
    assert none is None
    np.testing.assert_array_equal(F2, F)
    assert seg2.residual() == pytest.approx(manifold_residual(field, Q), rel=1e-10)
    # The residual after a small step, from the linearisation, equals a fresh evaluation.
    step = 1e-7 * np.random.default_rng(0).standard_normal((7, D))
    moved = Q.copy()
    moved[1:-1] += step
    assert seg.residual_after(step) == pytest.approx(manifold_residual(field, moved), rel=1e-6)


@pytest.mark.parametrize("which", ["lsml", "twisted d=3", "curve d=1"])
def test_the_compiled_linearisation_equals_the_numpy_one(models, which):
    """The compiled linearisation (numba) gives the numpy path's residual, Jacobian blocks and
    segments to rounding, with and without the Jacobian, for d = 1, 2 and 3 (the Gram
    inverse's three branches); whole plans are the same to rounding, in as many iterations."""
    pytest.importorskip("numba")
    if which == "twisted d=3":
        field = TwistedGraphField()
        q0, q1 = np.r_[0.1, -0.2, 0.3, 0.0, 0.0, 0.0], np.r_[0.6, 0.3, -0.1, 0.0, 0.0, 0.0]
        q0[3:], q1[3:] = field.A * np.sin(field.W @ q0[:3]), field.A * np.sin(field.W @ q1[:3])
    elif which == "curve d=1":
        field = CurveField()
        q0, q1 = field.on_curve(-0.4), field.on_curve(0.7)
    else:
        field = models["rbf+linear"]
        q0, q1 = np.r_[0.3, 0.1, 0.95], np.r_[-0.2, 0.5, 0.84]
        q0, q1 = q0 / np.linalg.norm(q0), q1 / np.linalg.norm(q1)
    D = len(q0)
    bend = 0.05 * np.sin(np.arange(1, D + 1))
    Q = bent_path(q0, q1, 9, bend)
    fast = GeodesicPlanner(field, n_via=9, compiled=True)
    plain = GeodesicPlanner(field, n_via=9, compiled=False)
    for jacobian in (True, False):
        got, want = fast._linearise(Q, D, jacobian), plain._linearise(Q, D, jacobian)
        F, blocks, seg = got
        F_ref, blocks_ref, seg_ref = want
        scale = max(1.0, np.abs(F_ref).max())
        np.testing.assert_allclose(F, F_ref, rtol=0, atol=1e-13 * scale)
        if jacobian:
            tol = 1e-12 * np.abs(blocks_ref).max()
            np.testing.assert_allclose(blocks, blocks_ref, rtol=0, atol=tol)
        else:
            assert blocks is None and blocks_ref is None
        for name in ("r", "IP", "Ct", "delta"):
            ref = getattr(seg_ref, name)
            tol = 1e-12 * max(1.0, np.abs(ref).max())
            np.testing.assert_allclose(getattr(seg, name), ref, rtol=0, atol=tol)
    a, b = fast.plan(q0, q1), plain.plan(q0, q1)
    assert a.converged and b.converged and a.iterations == b.iterations
    np.testing.assert_allclose(a.path, b.path, rtol=0, atol=1e-12)


def test_the_default_planner_keeps_the_numpy_linearisation_above_the_joint_cap(monkeypatch):
    """Above COMPILED_MAX_JOINTS the default (compiled=None) linearises with numpy, where
    its batched products beat the compiled loops; compiled=True still takes the kernel."""
    pytest.importorskip("numba")
    from drake_manifold.planning.geodesic import COMPILED_MAX_JOINTS

    D = COMPILED_MAX_JOINTS + 1
    field = GraphLeafField(D)
    Q = bent_path(field.on_leaf(-0.3), field.on_leaf(0.4), 9, 0.01 * np.sin(np.arange(D)))
    calls = []
    real = GeodesicPlanner._linearise_compiled
    monkeypatch.setattr(
        GeodesicPlanner,
        "_linearise_compiled",
        lambda self, *a: calls.append(1) or real(self, *a),
    )
    GeodesicPlanner(field, n_via=9)._linearise(Q, D, True)
    assert calls == []
    GeodesicPlanner(field, n_via=9, compiled=True)._linearise(Q, D, True)
    assert calls == [1]


class GraphLeafField:
    """The graph q[1:] = a sin(w q[0]) in R^D (d = 1): a curve in many joints."""

    def __init__(self, D: int):
        self.a, self.w = np.linspace(0.2, 0.6, D - 1), np.linspace(0.5, 1.5, D - 1)

    def on_leaf(self, u: float) -> np.ndarray:
        return np.r_[u, self.a * np.sin(self.w * u)]

    def tangent_basis(self, Q):
        u = Q[:, :1]
        return np.concatenate([np.ones_like(u), self.a * self.w * np.cos(self.w * u)], 1)[
            :, :, None
        ]

    def tangent_basis_jacobian(self, Q):
        u = Q[:, 0]
        dH = np.zeros((len(Q), Q.shape[1], 1, Q.shape[1]))
        dH[:, 1:, 0, 0] = -self.a * self.w**2 * np.sin(np.outer(u, self.w))
        return dH


def test_the_compiled_linearisation_refuses_a_basis_that_lost_rank():
    pytest.importorskip("numba")

    class Flat(CurveField):
        def tangent_basis(self, Q):
            return 0.0 * super().tangent_basis(Q)

    field = Flat()
    Q = bent_path(field.on_curve(-0.4), field.on_curve(0.7), 9, np.r_[0.01, 0.02, -0.01])
    for compiled in (True, False):
        with pytest.raises(FieldNotFinite, match="lost rank"):
            GeodesicPlanner(field, n_via=9, compiled=compiled)._linearise(Q, 3, True)
    with pytest.raises(InputError, match="compiled must be None, True or False"):
        GeodesicPlanner(field, compiled="yes")


# ------------------------------------------------------------------------- whole plans


def test_plans_through_the_fused_call_equal_plans_through_the_protocol(models):
    model = models["rbf+linear"]
    fast, plain = GeodesicPlanner(model, n_via=20), GeodesicPlanner(ProtocolOnly(model), n_via=20)
    assert fast._fused is not None and plain._fused is None
    ends = [
        (np.r_[0.3, 0.1, 0.95], np.r_[-0.2, 0.5, 0.84]),
        (np.r_[0.5, -0.3, 0.81], np.r_[-0.4, -0.4, 0.82]),
    ]
    for q0, q1 in ends:
        q0, q1 = q0 / np.linalg.norm(q0), q1 / np.linalg.norm(q1)
        a, b = fast.plan(q0, q1), plain.plan(q0, q1)
        assert a.converged and b.converged
        assert a.iterations == b.iterations
        np.testing.assert_allclose(a.path, b.path, rtol=0, atol=1e-12)
        # The reported residual (from the last linearisation) is that of the returned path.
        assert a.manifold_residual == pytest.approx(manifold_residual(model, a.path), rel=1e-8)
        assert b.manifold_residual == pytest.approx(a.manifold_residual, rel=1e-8)
