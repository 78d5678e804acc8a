"""Tests of the LSML tangent-space model on manifolds whose tangent spaces are known."""

from __future__ import annotations

import contextlib
import warnings

import numpy as np
import pytest
from scipy.linalg import subspace_angles
from scipy.spatial import cKDTree

from drake_manifold.errors import DataFileError, InputError
from drake_manifold.io.files import load_npz, save_npz
from drake_manifold.learning.lsml import NotFittedError, TangentSpaceModel
from drake_manifold.learning.selection import select_model

# ---------------------------------------------------------------------- known manifolds


def knn_edges(X: np.ndarray, k: int) -> np.ndarray:
    """Undirected k-nearest-neighbour pairs (i < j), each once."""
    _, idx = cKDTree(X).query(X, k + 1)
    i = np.repeat(np.arange(len(X)), k)
    j = idx[:, 1:].ravel()
    return np.unique(np.sort(np.c_[i, j], axis=1), axis=0)


def sphere_cap(rng: np.random.Generator, n: int, max_polar: float = np.pi / 3) -> np.ndarray:
    """Uniform points on the unit sphere within ``max_polar`` of the north pole."""
    z = rng.uniform(np.cos(max_polar), 1.0, n)
    azimuth = rng.uniform(0.0, 2 * np.pi, n)
    r = np.sqrt(1.0 - z**2)
    return np.c_[r * np.cos(azimuth), r * np.sin(azimuth), z]


def sphere_tangents(X: np.ndarray) -> np.ndarray:
    """Orthonormal tangent bases (N, 3, 2) of the unit sphere: the complement of the normal."""
    return np.stack([np.linalg.svd(x[None])[2][1:].T for x in X])


def max_and_mean_angle(model: TangentSpaceModel, X: np.ndarray, T: np.ndarray):
    """Largest principal angle between span H(x) and the true tangent space, per point."""
    H = model.tangent_basis(X)
    angles = np.array([subspace_angles(h, t).max() for h, t in zip(H, T)])
    return angles.max(), angles.mean()


@pytest.fixture(scope="module")
def sphere():
    rng = np.random.default_rng(0)
    X = sphere_cap(rng, 100)
    edges = knn_edges(X, 10)
    X_test = sphere_cap(np.random.default_rng(1), 200, max_polar=np.pi / 3 - 0.05)
    return X, edges, X_test


@pytest.fixture(scope="module")
def sphere_model(sphere):
    X, edges, _ = sphere
    return TangentSpaceModel(2, n_rbf=10, random_state=0).fit(X, edges)


# ---------------------------------------------------------------------- tangent recovery


def test_plane_tangent_recovered_and_extrapolates():
    rng = np.random.default_rng(2)
    basis = np.linalg.qr(rng.standard_normal((3, 2)))[0]
    X = rng.uniform(-1, 1, (80, 2)) @ basis.T + np.array([0.3, -0.2, 0.5])
    model = TangentSpaceModel(2, n_rbf=8, random_state=0).fit(X, knn_edges(X, 8))

    inside = rng.uniform(-1, 1, (50, 2)) @ basis.T
    outside = rng.uniform(2, 3, (50, 2)) * rng.choice([-1, 1], (50, 2)) @ basis.T
    for points in (inside, outside):
        angle_max, _ = max_and_mean_angle(model, points, np.repeat(basis[None], 50, axis=0))
        assert angle_max < 1e-3
    assert model.train_error_ < 1e-8 and model.test_error_ < 1e-8


def test_sphere_cap_tangent_planes(sphere, sphere_model):
    X, _, X_test = sphere
    H = sphere_model.tangent_basis(X_test)
    T = sphere_tangents(X_test)
    angles = np.array([subspace_angles(h, t).max() for h, t in zip(H, T, strict=True)])
    interior = np.arccos(X_test[:, 2]) < np.radians(50)  # the cap ends at 60 degrees
    # Measured: mean 0.008 rad, 0.017 inside 50 degrees, 0.07 near the rim (fewer edges).
    assert angles.mean() < 0.015, angles.mean()
    assert angles[interior].max() < 0.05, angles[interior].max()
    assert angles.max() < 0.15, angles.max()
    assert sphere_model.test_error_ < 1e-4


def test_full_circle_tangent_lines():
    # A closed curve is a graph over no line, so this needs the aligned-frame restart.
    rng = np.random.default_rng(3)
    t = rng.uniform(0, 2 * np.pi, 60)
    X = np.c_[np.cos(t), np.sin(t)]
    model = TangentSpaceModel(1, n_rbf=5, random_state=0).fit(X, knn_edges(X, 4))
    s = rng.uniform(0, 2 * np.pi, 100)
    T = np.c_[-np.sin(s), np.cos(s)][:, :, None]
    angle_max, angle_mean = max_and_mean_angle(model, np.c_[np.cos(s), np.sin(s)], T)
    assert angle_mean < 0.01 and angle_max < 0.05, (angle_mean, angle_max)


def test_helix_tangent_lines():
    rng = np.random.default_rng(4)
    t = rng.uniform(0, 4 * np.pi, 80)
    X = np.c_[np.cos(t), np.sin(t), 0.3 * t]
    model = TangentSpaceModel(1, n_rbf=10, random_state=0).fit(X, knn_edges(X, 4))
    s = rng.uniform(0.3, 4 * np.pi - 0.3, 100)
    T = np.c_[-np.sin(s), np.cos(s), np.full_like(s, 0.3)][:, :, None]
    angle_max, angle_mean = max_and_mean_angle(model, np.c_[np.cos(s), np.sin(s), 0.3 * s], T)
    assert angle_mean < 0.02 and angle_max < 0.1, (angle_mean, angle_max)


# ---------------------------------------------------------------------- optimisation


def test_als_sweeps_never_increase_the_objective(sphere, sphere_model):
    history = sphere_model.loss_history_
    assert len(history) > 1
    assert np.all(np.diff(history) <= 1e-12 * np.abs(history[:-1]))
    # Same check across every restart kind, with a reg large enough to matter.
    X, edges, _ = sphere
    model = TangentSpaceModel(2, n_rbf=5, reg=0.1, n_restarts=4, n_iter=30, random_state=1)
    model.fit(X, edges)
    assert np.all(np.diff(model.loss_history_) <= 1e-12 * np.abs(model.loss_history_[:-1]))
    assert model.restart_objectives_.shape == (4,)
    assert model.loss_history_[-1] == model.restart_objectives_.min()
    assert model.restart_objectives_[model.best_restart_] == model.restart_objectives_.min()


def test_fit_is_deterministic_for_a_seed(sphere):
    X, edges, X_test = sphere
    a = TangentSpaceModel(2, n_rbf=6, n_restarts=3, n_iter=10, random_state=7).fit(X, edges)
    b = TangentSpaceModel(2, n_rbf=6, n_restarts=3, n_iter=10, random_state=7).fit(X, edges)
    np.testing.assert_array_equal(a.centres_, b.centres_)
    np.testing.assert_array_equal(a.theta_, b.theta_)
    assert a.test_error_ == b.test_error_


def test_learned_attributes_and_shapes(sphere, sphere_model):
    X, edges, X_test = sphere
    m = sphere_model
    f = 10 + 1 + 3
    assert m.n_features_ == f and m.joint_dim_ == 3
    assert m.centres_.shape == (10, 3) and m.widths_.shape == (10,) and np.all(m.widths_ > 0)
    assert m.theta_.shape == (2, 3, f)
    assert m.n_pairs_test_ == round(0.2 * len(edges))
    assert m.n_pairs_train_ + m.n_pairs_test_ == len(edges)
    assert m.features(X_test).shape == (200, f)
    assert m.feature_jacobian(X_test[:4]).shape == (4, f, 3)
    assert m.tangent_basis(X_test[0]).shape == (3, 2)
    assert m.tangent_basis_jacobian(X_test[0]).shape == (3, 2, 3)
    np.testing.assert_allclose(m.tangent_basis(X_test[:5])[2], m.tangent_basis(X_test[2]))
    # H = Θ φ, with theta_ laid out (d, D, f).
    phi = m.features(X_test[:5])
    np.testing.assert_allclose(m.tangent_basis(X_test[:5]), np.einsum("kaf,nf->nak", m.theta_, phi))
    assert m.score(X, edges) == -m.loss(X, edges)
    assert 0.0 <= m.loss(X, edges) < 1e-3
    assert repr(m) == "TangentSpaceModel(n_components=2, random_state=0)"
    assert repr(TangentSpaceModel(1, n_rbf=5)) == "TangentSpaceModel(n_components=1, n_rbf=5)"


def test_linear_features_can_be_switched_off(sphere):
    X, edges, _ = sphere
    m = TangentSpaceModel(2, n_rbf=10, linear_features=False, n_restarts=3, random_state=0)
    m.fit(X, edges)
    assert m.n_features_ == 10
    # Far from every centre all RBFs vanish, and so does H: why linear features are default.
    assert np.abs(m.tangent_basis(np.array([30.0, 0.0, 0.0]))).max() == 0.0


# ---------------------------------------------------------------------- derivatives


def central_difference(fn, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    columns = [(fn(q + h * e) - fn(q - h * e)) / (2 * h) for e in np.eye(q.size)]
    return np.stack(columns, axis=-1)


def test_jacobians_match_finite_differences(sphere, sphere_model):
    _, _, X_test = sphere
    m = sphere_model
    points = np.vstack([X_test[:4], [[0.0, 0.0, 1.5]], [[2.0, -1.0, 0.0]]])  # also outside
    dH = m.tangent_basis_jacobian(points)
    dphi = m.feature_jacobian(points)
    for n, q in enumerate(points):
        np.testing.assert_allclose(dH[n], central_difference(m.tangent_basis, q), atol=1e-7)
        np.testing.assert_allclose(dphi[n], central_difference(m.features, q), atol=1e-7)
    np.testing.assert_allclose(m.tangent_basis_jacobian(points[1]), dH[1])


# ---------------------------------------------------------------------- persistence


def test_save_load_round_trip(tmp_path, sphere, sphere_model):
    _, _, X_test = sphere
    path = sphere_model.save(tmp_path / "model")
    assert path.suffix == ".npz" and path.is_file()
    loaded = TangentSpaceModel.load(path)
    np.testing.assert_array_equal(loaded.tangent_basis(X_test), sphere_model.tangent_basis(X_test))
    np.testing.assert_array_equal(
        loaded.tangent_basis_jacobian(X_test[:3]), sphere_model.tangent_basis_jacobian(X_test[:3])
    )
    assert loaded.get_params() == sphere_model.get_params()
    for name in ("train_error_", "test_error_", "best_restart_", "n_features_", "joint_dim_"):
        assert getattr(loaded, name) == getattr(sphere_model, name), name
    np.testing.assert_array_equal(loaded.loss_history_, sphere_model.loss_history_)
    np.testing.assert_array_equal(loaded.centres_, sphere_model.centres_)


def test_to_arrays_from_arrays_embeds_a_model(sphere, sphere_model):
    _, _, X_test = sphere
    arrays, meta = sphere_model.to_arrays()
    copy = TangentSpaceModel.from_arrays(arrays, meta)
    np.testing.assert_array_equal(copy.tangent_basis(X_test), sphere_model.tangent_basis(X_test))
    with pytest.raises(DataFileError, match="manifold.npz: tangent-space model format version 9"):
        TangentSpaceModel.from_arrays(arrays, {**meta, "model_format_version": 9}, "manifold.npz")


def test_round_trip_keeps_nan_test_error(tmp_path, sphere):
    X, edges, _ = sphere
    m = TangentSpaceModel(2, n_rbf=4, n_restarts=2, n_iter=5, test_fraction=0.0, random_state=0)
    m.fit(X, edges)
    assert np.isnan(m.test_error_) and m.n_pairs_test_ == 0
    assert np.isnan(TangentSpaceModel.load(m.save(tmp_path / "m.npz")).test_error_)


def test_corrupt_file_raises_data_file_error(tmp_path):
    path = tmp_path / "broken.npz"
    path.write_bytes(b"this is not a zip archive")
    with pytest.raises(DataFileError, match="corrupt"):
        TangentSpaceModel.load(path)
    with pytest.raises(DataFileError, match="no such file"):
        TangentSpaceModel.load(tmp_path / "missing.npz")


def test_wrong_kind_file_raises_data_file_error(tmp_path):
    path = save_npz(tmp_path / "demos.npz", "demo_set", 1, {"q": np.zeros((2, 3))})
    with pytest.raises(DataFileError, match="'demo_set'.*expected a 'tangent_space_model'"):
        TangentSpaceModel.load(path)


def test_wrong_version_file_raises_data_file_error(tmp_path, sphere_model):
    path = sphere_model.save(tmp_path / "model.npz")
    arrays, meta = load_npz(path, "tangent_space_model", 1)
    meta.pop("kind")
    meta.pop("format_version")
    newer = save_npz(tmp_path / "newer.npz", "tangent_space_model", 2, arrays, meta)
    with pytest.raises(DataFileError, match="format version 2 is not supported"):
        TangentSpaceModel.load(newer)


def test_inconsistent_model_file_raises_data_file_error(tmp_path, sphere_model):
    path = sphere_model.save(tmp_path / "model.npz")
    arrays, meta = load_npz(path, "tangent_space_model", 1)
    meta.pop("kind")
    meta.pop("format_version")
    arrays["theta"] = arrays["theta"][:, :, :-1]
    bad = save_npz(tmp_path / "bad.npz", "tangent_space_model", 1, arrays, meta)
    with pytest.raises(DataFileError, match="inconsistent model arrays"):
        TangentSpaceModel.load(bad)
    del arrays["widths"]
    missing = save_npz(tmp_path / "missing.npz", "tangent_space_model", 1, arrays, meta)
    with pytest.raises(DataFileError, match="missing arrays"):
        TangentSpaceModel.load(missing)


# ---------------------------------------------------------------------- bad input


def test_bad_points_and_edges_raise_input_error(sphere):
    X, edges, _ = sphere
    model = TangentSpaceModel(2, n_rbf=5, n_restarts=1, n_iter=2)
    bad_q = X.copy()
    bad_q[3, 1] = np.nan
    with pytest.raises(InputError, match="Q contains NaN"):
        model.fit(bad_q, edges)
    with pytest.raises(InputError, match=r"Q must have shape \(N, N\)"):
        model.fit(X[:, 0], edges)
    with pytest.raises(InputError, match=r"edges must have shape \(M, 2\), got \(10, 3\)"):
        model.fit(X, np.zeros((10, 3), dtype=int))
    with pytest.raises(InputError, match=r"out of range: Q has 100 points.*row 1: \(0, 100\)"):
        model.fit(X, np.array([[0, 1], [0, 100]]))
    with pytest.raises(InputError, match="out of range"):
        model.fit(X, np.array([[-1, 2]]))
    with pytest.raises(InputError, match=r"self-loop.*\(4, 4\)"):
        model.fit(X, np.array([[0, 1], [4, 4]]))
    with pytest.raises(InputError, match="integer point indices"):
        model.fit(X, np.array([[0.0, 1.5]]))
    with pytest.raises(InputError, match="edges is empty"):
        model.fit(X, np.zeros((0, 2), dtype=int))


def test_bad_hyper_parameters_and_too_little_data(sphere):
    X, edges, _ = sphere
    with pytest.raises(InputError, match="n_components=4 exceeds"):
        TangentSpaceModel(4).fit(X, edges)
    with pytest.raises(InputError, match="n_components must be an integer >= 1"):
        TangentSpaceModel(0).fit(X, edges)
    with pytest.raises(InputError, match="test_fraction"):
        TangentSpaceModel(2, test_fraction=1.0).fit(X, edges)
    with pytest.raises(InputError, match="reg must be"):
        TangentSpaceModel(2, reg=-1.0).fit(X, edges)
    with pytest.raises(InputError, match="no features"):
        TangentSpaceModel(2, n_rbf=0, linear_features=False).fit(X, edges)
    with pytest.raises(InputError, match="n_rbf=10 RBF centres need at least as many distinct"):
        TangentSpaceModel(2, n_rbf=10).fit(X[:6], knn_edges(X[:6], 3))
    with pytest.raises(InputError, match="need at least 2 usable pairs"):
        TangentSpaceModel(2, n_rbf=2).fit(X[:3], np.array([[0, 1]]))
    with pytest.raises(InputError, match="coincident"), pytest.warns(UserWarning):
        TangentSpaceModel(1, n_rbf=1).fit(np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0]]), [[0, 1]])


def test_coincident_pairs_are_dropped_with_a_warning(sphere):
    X, edges, _ = sphere
    Xd = np.vstack([X, X[:1]])  # point 100 duplicates point 0
    with pytest.warns(UserWarning, match="1 pair"):
        m = TangentSpaceModel(2, n_rbf=5, n_restarts=2, n_iter=5, random_state=0)
        m.fit(Xd, np.vstack([edges, [[0, 100]]]))
    assert m.n_pairs_train_ + m.n_pairs_test_ == len(edges)


def test_unfitted_model_and_wrong_query_shape(sphere_model):
    model = TangentSpaceModel(2)
    for call in (model.tangent_basis, model.tangent_basis_jacobian, model.features):
        with pytest.raises(NotFittedError, match="not fitted yet"):
            call(np.zeros(3))
    with pytest.raises(NotFittedError):
        model.save("never.npz")
    with pytest.raises(InputError, match=r"Q must have shape \(3,\) or \(N, 3\), got \(2, 4\)"):
        sphere_model.tangent_basis(np.zeros((2, 4)))
    with pytest.raises(InputError, match="Q contains NaN"):
        sphere_model.features(np.array([np.nan, 0.0, 0.0]))


# ---------------------------------------------------------------------- model selection


def test_select_model_picks_lowest_held_out_error(sphere):
    X, edges, X_test = sphere
    model, table = select_model(
        X, edges, 2, n_rbf_grid=(4, 8), reg_grid=(1e-3, 1.0), random_state=0, n_restarts=4
    )
    assert [(row["n_rbf"], row["reg"]) for row in table] == [
        (4, 1e-3),
        (4, 1.0),
        (8, 1e-3),
        (8, 1.0),
    ]
    assert all(
        set(row) == {"n_rbf", "reg", "rbf_scale", "train_error", "test_error"} for row in table
    )
    best = min(table, key=lambda row: row["test_error"])
    assert (model.n_rbf, model.reg) == (best["n_rbf"], best["reg"])
    assert best["reg"] == 1e-3  # reg = 1 flattens H over a sphere
    assert model.test_error_ == best["test_error"]
    assert model.n_pairs_train_ == len(edges)  # refitted on all pairs
    angle_max, angle_mean = max_and_mean_angle(model, X_test, sphere_tangents(X_test))
    assert angle_mean < 0.02
    with pytest.raises(InputError, match="test_fraction > 0"):
        select_model(X, edges, 2, test_fraction=0.0)


def test_fit_runs_under_one_blas_thread(monkeypatch, sphere):
    from drake_manifold.learning import lsml

    calls = []

    def one_blas_thread():
        calls.append("limit")
        return contextlib.nullcontext()

    monkeypatch.setattr(lsml, "one_blas_thread", one_blas_thread)
    X, edges, _ = sphere
    TangentSpaceModel(2, n_rbf=3, n_restarts=1, n_iter=2, random_state=0).fit(X, edges)
    assert calls == ["limit"]


def test_one_blas_thread_limits_blas_and_restores_it():
    from threadpoolctl import threadpool_info

    from drake_manifold.utils import one_blas_thread

    def blas_threads():
        return {p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"}

    before = blas_threads()
    with one_blas_thread():
        assert blas_threads() == {1}
    assert blas_threads() == before


def test_select_model_shows_a_bar_over_its_grid_when_asked(sphere, monkeypatch, capsys):
    X, edges, _ = sphere
    monkeypatch.delenv("DRAKE_MANIFOLD_NO_PROGRESS", raising=False)
    kwargs = dict(n_rbf_grid=(4,), reg_grid=(1e-3, 1.0), random_state=0, n_restarts=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        select_model(X, edges, 2, **kwargs)
        assert "LSML model selection" not in capsys.readouterr().err
        select_model(X, edges, 2, show_progress=True, **kwargs)
    assert "LSML model selection" in capsys.readouterr().err
