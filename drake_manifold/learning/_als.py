"""The alternating least squares of the LSML fit and its starting frames.

Private to :mod:`drake_manifold.learning`: :meth:`drake_manifold.TangentSpaceModel.fit`
builds one :class:`AlsProblem` on its training pairs and runs it from several starts.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg
import scipy.sparse
import scipy.sparse.csgraph
import scipy.spatial

_RIDGE = 1e-8  # on ||θ||², keeps the Cholesky factorisable when features are collinear
_ALPHA_RIDGE = 1e-8  # on mean ||α||², keeps each α-solve well posed where H is degenerate


class AlsProblem:
    """Precomputed training pairs and the alternating least squares on them.

    Args:
        features: the model's features of normalised points, (N, D) -> (N, f).
        reg: weight of the smoothness penalty (the model's ``reg``), >= 0.
        Qn: (N, D) normalised points; edges: (M, 2) clean training pairs into them.
        d: the manifold's dimension.
    """

    def __init__(self, features, reg: float, Qn: np.ndarray, edges: np.ndarray, d: int):
        qi, qj = Qn[edges[:, 0]], Qn[edges[:, 1]]
        delta = qj - qi
        length = np.linalg.norm(delta, axis=1)
        self.d = d
        self.dim = Qn.shape[1]
        self.m = len(edges)
        self.u = delta / length[:, None]
        self.phi = features(0.5 * (qi + qj))
        self.f = self.phi.shape[1]
        self.reg = float(reg)
        # Smoothness Gram: Σ_e δφ δφᵀ / M with δφ = φ(q_i) − φ(q_j).
        dphi = features(qi) - features(qj)
        self.g_phi = dphi.T @ dphi / self.m
        self.penalty = self.reg * np.kron(np.eye(d), self.g_phi) + _RIDGE * np.eye(d * self.f)
        self.pca_plane = np.linalg.svd(Qn - Qn.mean(axis=0), full_matrices=False)[2][:d].T
        point_frames = aligned_frames(Qn, edges, d)
        self.frames = 0.5 * (point_frames[edges[:, 0]] + point_frames[edges[:, 1]])

    def midpoint_bases(self, theta: np.ndarray) -> np.ndarray:
        """``H(x̄_p)ᵀ`` for all pairs, (M, d, D)."""
        return (self.phi @ theta.reshape(self.d * self.dim, self.f).T).reshape(
            self.m, self.d, self.dim
        )

    def alpha_step(self, Ht: np.ndarray) -> np.ndarray:
        """Per pair ``(HᵀH + γI) α = Hᵀu``, batched: (M, d, D) -> (M, d)."""
        hth = Ht @ Ht.transpose(0, 2, 1) + _ALPHA_RIDGE * np.eye(self.d)
        htu = Ht @ self.u[:, :, None]
        return np.linalg.solve(hth, htu)[:, :, 0]

    def theta_step(self, alpha: np.ndarray) -> np.ndarray:
        """D regressions sharing one Gram over ``z = α ⊗ φ``: (M, d) -> θ (d, D, f)."""
        d, dim, f = self.d, self.dim, self.f
        Z = (alpha[:, :, None] * self.phi[:, None, :]).reshape(self.m, d * f)
        gram = Z.T @ Z / self.m + self.penalty
        rhs = Z.T @ self.u / self.m
        theta_t = scipy.linalg.cho_solve(scipy.linalg.cho_factor(gram), rhs)  # (d f, D)
        return theta_t.T.reshape(dim, d, f).transpose(1, 0, 2)

    def initial_coordinates(self, restart: int, rng: np.random.Generator) -> np.ndarray:
        """Starting pair coordinates α (M, d) for one restart.

        Restart 0 reads α off aligned local tangent frames, restart 1 off the data's principal
        d-plane (the manifold as a graph over it); later ones alternate a random d-plane and
        a random θ. Starts from planes or frames are free of points where H loses rank, which
        ALS cannot remove afterwards; frames also suit closed curves, which are no graph over
        any line.
        """
        if restart == 0:
            return np.einsum("pak,pa->pk", self.frames, self.u)
        if restart == 1:
            return self.u @ self.pca_plane
        if restart % 2 == 0:
            return self.u @ random_plane(rng, self.dim, self.d)
        theta = rng.standard_normal((self.d, self.dim, self.f)) / math.sqrt(self.f)
        return self.alpha_step(self.midpoint_bases(theta))

    def run(self, alpha: np.ndarray, n_iter: int) -> tuple[np.ndarray, list[float]]:
        """ALS from coordinates ``alpha`` (M, d); returns θ (d, D, f) and J after each sweep."""
        theta = self.theta_step(alpha)
        Ht = self.midpoint_bases(theta)
        history = [self.objective(theta, Ht, alpha)]
        previous = None
        step = 1.0
        for _ in range(1, n_iter):
            alpha = self.alpha_step(Ht)
            if previous is not None:
                # Plain ALS crawls along narrow valleys; try a longer step along the last
                # change of θ and keep it only if it lowers J, so J stays monotone.
                current = self.objective(theta, Ht, alpha)
                trial = theta + step * (theta - previous)
                Ht_trial = self.midpoint_bases(trial)
                alpha_trial = self.alpha_step(Ht_trial)
                if self.objective(trial, Ht_trial, alpha_trial) < current:
                    theta, alpha = trial, alpha_trial
                    step = min(2.0 * step, 16.0)
                else:
                    step = 1.0
            previous = theta
            theta = self.theta_step(alpha)
            Ht = self.midpoint_bases(theta)
            history.append(self.objective(theta, Ht, alpha))
            if history[-2] - history[-1] <= 1e-13 * abs(history[-2]):
                break  # converged to round-off; further sweeps cannot help
        return np.ascontiguousarray(theta), history

    def objective(self, theta: np.ndarray, Ht: np.ndarray, alpha: np.ndarray) -> float:
        residual = (alpha[:, None, :] @ Ht)[:, 0, :] - self.u
        data = np.sum(residual**2) / self.m
        flat = theta.reshape(-1, self.f)
        smooth = np.sum((flat @ self.g_phi) * flat)
        return float(
            data
            + self.reg * smooth
            + _ALPHA_RIDGE * np.sum(alpha**2) / self.m
            + _RIDGE * np.sum(theta**2)
        )


def aligned_frames(Qn: np.ndarray, edges: np.ndarray, d: int) -> np.ndarray:
    """Local tangent frames (N, D, d) of the graph, rotated to agree along a BFS tree.

    Each point's frame is the top-d eigenvectors of the sum of u uᵀ over its unit edge
    directions u. Frames are aligned to their BFS parent by orthogonal Procrustes, one tree
    level at a time; on curved 2-D+ manifolds, branches can still meet misaligned (holonomy),
    which ALS then has to sort out.
    """
    n, dim = Qn.shape
    delta = Qn[edges[:, 1]] - Qn[edges[:, 0]]
    u = delta / np.linalg.norm(delta, axis=1, keepdims=True)
    outer = u[:, :, None] * u[:, None, :]
    scatter = np.zeros((n, dim, dim))
    np.add.at(scatter, edges[:, 0], outer)
    np.add.at(scatter, edges[:, 1], outer)
    frames = np.linalg.eigh(scatter)[1][:, :, ::-1][:, :, :d].copy()

    graph = scipy.sparse.coo_matrix(
        (np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n)
    ).tocsr()
    n_comp, labels = scipy.sparse.csgraph.connected_components(graph, directed=False)
    degree = np.bincount(edges.ravel(), minlength=n)
    done = np.zeros(n, dtype=bool)
    depth = np.zeros(n, dtype=int)
    # Largest piece first, so that the others are bridged onto the bulk of the data.
    for c in np.argsort(-np.bincount(labels, minlength=n_comp), kind="stable"):
        members = np.flatnonzero(labels == c)
        if len(members) == 1 and degree[members[0]] == 0:
            continue  # a point in no pair: its frame is never used
        if done.any():
            # No edge links the pieces of a disconnected graph, so nothing else would make
            # their orientations agree: align each to its nearest already aligned point.
            anchors = np.flatnonzero(done)
            dist, idx = scipy.spatial.cKDTree(Qn[anchors]).query(Qn[members])
            k = int(np.argmin(dist))
            root = int(members[k])
            procrustes_align(frames, np.array([root]), anchors[idx[k : k + 1]])
        else:
            root = int(members[0])
        order, pred = scipy.sparse.csgraph.breadth_first_order(
            graph, root, directed=False, return_predecessors=True
        )
        depth[root] = 0
        for node in order[1:]:
            depth[node] = depth[pred[node]] + 1
        for level in range(1, int(depth[order].max()) + 1):
            nodes = order[depth[order] == level]
            procrustes_align(frames, nodes, pred[nodes])
        done[members] = True
    return frames


def procrustes_align(frames: np.ndarray, nodes: np.ndarray, targets: np.ndarray) -> None:
    """Rotate ``frames[nodes]`` in place (within their span) to best match ``frames[targets]``."""
    left, _, right = np.linalg.svd(frames[nodes].transpose(0, 2, 1) @ frames[targets])
    frames[nodes] = frames[nodes] @ (left @ right)


def random_plane(rng: np.random.Generator, dim: int, d: int) -> np.ndarray:
    """A uniformly random orthonormal (dim, d) basis (QR of a Gaussian, sign-fixed)."""
    q, r = np.linalg.qr(rng.standard_normal((dim, d)))
    return q * np.sign(np.diag(r))
