"""What a researcher would try first: simple models learnt from the same optimal demos.

Every baseline follows scikit-learn's conventions: ``fit(demos)`` learns from a
:class:`~drake_manifold.skills.demos.DemoSet` and returns ``self``; learnt attributes end in ``_``.
Two kinds of query, the same the manifold answers:

- **task goals** (:meth:`Baseline.plan_goals`, ``(n, d) -> (n, D)``): a pose for each goal;
  :meth:`Baseline.pose_for` is the one-goal form;
- **pose to pose** (:meth:`Baseline.plan_path`, ``q_start, q_end -> (n_via, D)``): a path
  between two optimal poses. A goal model plans it along the straight task-space line
  between ``f(q_start)`` and ``f(q_end)``, with its own end-point errors faded out linearly
  so the path starts and ends exactly at the query poses.

The baselines (docs/DESIGN.md §12):

- :class:`RegressionBaseline`: ``q*(x)`` by :class:`scipy.interpolate.RBFInterpolator`, the
  kernel and shape parameter chosen by held-out error (as the manifold's model is);
- :class:`NearestDemoBaseline`: the nearest demo pose plus a first-order correction, either
  ``J(q)⁺ (x − x_nn)`` (the task Jacobian's pseudo-inverse) or along a learnt tangent map;
- :class:`LinearJointBaseline`: the straight line in joint space (pose to pose only);
- :class:`ProMPBaseline`: a probabilistic movement primitive (``movement_primitives``, the
  optional ``peers`` extra) learnt from the demo trajectories, conditioned on both ends;
- :class:`KinematicTrajOptBaseline`: Drake's
  :class:`~pydrake.planning.KinematicTrajectoryOptimization` on the same pose-to-pose query,
  with the skill's manifold constraint at the via points (for scale: it is an optimiser).

The optimiser itself, warm- and cold-started, is measured by
:func:`~drake_manifold.evaluation.protocol.path_optimality` on every path.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import RBFInterpolator
from scipy.spatial import cKDTree

from drake_manifold.errors import InputError, as_array
from drake_manifold.learning.base import PoseModel, check_fitted, fade_endpoints, learnt_tangent_map
from drake_manifold.skills.demos import DemoSet

#: The baselines' name for the shared pose-model base.
Baseline = PoseModel

__all__ = [
    "Baseline",
    "KinematicTrajOptBaseline",
    "LinearJointBaseline",
    "NearestDemoBaseline",
    "ProMPBaseline",
    "RBF_KERNELS",
    "RegressionBaseline",
    "fade_endpoints",
    "learnt_tangent_map",
]

#: Kernels tried by :class:`RegressionBaseline` (scipy's names). The first three are
#: polyharmonic (no shape parameter); the others are tried at every ``epsilon_grid`` value.
RBF_KERNELS = (
    "thin_plate_spline",
    "cubic",
    "quintic",
    "gaussian",
    "multiquadric",
    "inverse_multiquadric",
)
_SCALE_FREE = {"linear", "thin_plate_spline", "cubic", "quintic"}


# --------------------------------------------------------------------------------------
# Direct regression
# --------------------------------------------------------------------------------------


@dataclass
class RegressionCandidate:
    """One row of the regression's selection table: held-out RMS joint error (radians)."""

    kernel: str
    epsilon: float
    held_out_rmse: float


class RegressionBaseline(Baseline):
    """``q*(x)`` by radial basis function interpolation of the demos (scipy).

    The task values are standardised per axis (by the demos' spread) before the kernel sees
    them. Every kernel of ``kernels`` is scored on a random held-out ``test_fraction`` of the
    demos (seed ``random_state``); the scale-dependent kernels at ``epsilon = c / h`` for
    each ``c`` in ``epsilon_grid``, ``h`` the median nearest-neighbour spacing of the
    standardised goals. The best is refitted on all the demos.

    Learnt: ``kernel_``, ``epsilon_``, ``held_out_rmse_``, ``selection_`` (list of
    :class:`RegressionCandidate` as dicts), ``interpolator_``.
    """

    name = "rbf regression"

    def __init__(
        self,
        task_map: Callable[[np.ndarray], np.ndarray] | None = None,
        kernels: Sequence[str] = RBF_KERNELS,
        epsilon_grid: Sequence[float] = (0.1, 0.3, 1.0, 3.0),
        test_fraction: float = 0.2,
        neighbors: int | None = None,
        random_state: int = 0,
    ):
        super().__init__(task_map)
        unknown = set(kernels) - set(RBF_KERNELS) - {"linear"}
        if unknown or not kernels:
            raise InputError(f"kernels must be among {RBF_KERNELS}, got {list(kernels)}")
        if not 0.0 < test_fraction < 1.0:
            raise InputError(f"test_fraction must be in (0, 1), got {test_fraction}")
        self.kernels = tuple(kernels)
        self.epsilon_grid = tuple(float(c) for c in epsilon_grid)
        self.test_fraction = float(test_fraction)
        self.neighbors = neighbors
        self.random_state = random_state

    def _scaled(self, x: np.ndarray) -> np.ndarray:
        return (x - self.x_mean_) / self.x_scale_

    def _interpolator(self, x, q, kernel: str, epsilon: float) -> RBFInterpolator:
        return RBFInterpolator(
            x, q, kernel=kernel, epsilon=epsilon, neighbors=self.neighbors, degree=None
        )

    def fit(self, demos: DemoSet) -> RegressionBaseline:
        x, q = demos.x, demos.q
        n_test = int(round(self.test_fraction * len(x)))
        if len(x) - n_test < 2 * x.shape[1] + 2 or n_test < 1:
            raise InputError(f"{len(x)} demos are too few to select a regression by held-out error")
        self.x_mean_ = x.mean(axis=0)
        spread = x.std(axis=0)
        self.x_scale_ = np.where(spread > 0, spread, 1.0)
        xs = self._scaled(x)
        spacing = float(np.median(cKDTree(xs).query(xs, k=2)[0][:, 1]))
        order = np.random.default_rng(self.random_state).permutation(len(x))
        test, train = order[:n_test], order[n_test:]
        table: list[RegressionCandidate] = []
        for kernel in self.kernels:
            grid = (1.0,) if kernel in _SCALE_FREE else [c / spacing for c in self.epsilon_grid]
            for epsilon in grid:
                try:
                    model = self._interpolator(xs[train], q[train], kernel, epsilon)
                    error = model(xs[test]) - q[test]
                    rmse = float(np.sqrt(np.mean(np.sum(error**2, axis=1))))
                except (np.linalg.LinAlgError, ValueError):
                    rmse = float("inf")  # a singular kernel matrix: not a candidate
                table.append(RegressionCandidate(kernel, float(epsilon), rmse))
        best = min(table, key=lambda row: row.held_out_rmse)
        if not np.isfinite(best.held_out_rmse):
            raise InputError("no RBF kernel could interpolate these demos")
        self.kernel_, self.epsilon_, self.held_out_rmse_ = (
            best.kernel,
            best.epsilon,
            best.held_out_rmse,
        )
        self.selection_ = [
            {
                **vars(row),
                "held_out_rmse": row.held_out_rmse if np.isfinite(row.held_out_rmse) else None,
            }
            for row in table
        ]
        self.interpolator_ = self._interpolator(xs, q, self.kernel_, self.epsilon_)
        self.joint_dim_, self.task_dim_ = q.shape[1], x.shape[1]
        return self

    def plan_goals(self, goals: np.ndarray) -> np.ndarray:
        check_fitted(self, "interpolator_")
        goals = as_array(goals, "goals", (None, self.task_dim_))
        return self.interpolator_(self._scaled(goals))

    def describe(self) -> dict:
        check_fitted(self, "interpolator_")
        return {
            "kernel": self.kernel_,
            "epsilon": self.epsilon_,
            "held_out_rmse_rad": self.held_out_rmse_,
            "test_fraction": self.test_fraction,
            "random_state": self.random_state,
            "candidates": len(self.selection_),
        }


# --------------------------------------------------------------------------------------
# Nearest demo with a first-order correction
# --------------------------------------------------------------------------------------


class NearestDemoBaseline(Baseline):
    """The nearest demo pose (in standardised task space) plus a first-order move.

    ``correction="jacobian"``: ``q = q_nn + J(q_nn)⁺ (x − x_nn)`` with ``task_jacobian``
    ``(D,) -> (d, D)`` the skill's (the smallest joint move with that task change; it
    leaves the manifold at second order and by the difference between the pseudo-inverse and
    the manifold's tangent). ``correction="tangent"``: ``q = q_nn + G(q_nn) (x − x_nn)``
    with ``tangent_map`` ``(N, D) -> (N, D, d)`` a learnt tangent map ``dq/dx`` (e.g.
    ``H (J H)⁻¹`` of a tangent-space model). The corrections at the demos are computed once.

    Learnt: ``q_``, ``x_``, ``step_`` ``(N, D, d)``, ``tree_``.
    """

    def __init__(
        self,
        task_map: Callable[[np.ndarray], np.ndarray] | None = None,
        task_jacobian: Callable[[np.ndarray], np.ndarray] | None = None,
        tangent_map: Callable[[np.ndarray], np.ndarray] | None = None,
        correction: str = "jacobian",
    ):
        super().__init__(task_map)
        if correction not in ("jacobian", "tangent"):
            raise InputError(f"correction must be 'jacobian' or 'tangent', got {correction!r}")
        if correction == "jacobian" and task_jacobian is None:
            raise InputError("the Jacobian correction needs the skill's task_jacobian")
        if correction == "tangent" and tangent_map is None:
            raise InputError("the tangent correction needs a tangent_map")
        self.task_jacobian = task_jacobian
        self.tangent_map = tangent_map
        self.correction = correction
        self.name = f"nearest demo + {'J⁺' if correction == 'jacobian' else 'tangent'} step"

    def fit(self, demos: DemoSet) -> NearestDemoBaseline:
        self.q_, self.x_ = demos.q.copy(), demos.x.copy()
        spread = self.x_.std(axis=0)
        self.x_scale_ = np.where(spread > 0, spread, 1.0)
        self.tree_ = cKDTree(self.x_ / self.x_scale_)
        if self.correction == "jacobian":
            self.step_ = np.array([np.linalg.pinv(self.task_jacobian(q)) for q in self.q_])
        else:
            self.step_ = np.asarray(self.tangent_map(self.q_), dtype=float)
        return self

    def plan_goals(self, goals: np.ndarray) -> np.ndarray:
        check_fitted(self, "tree_")
        goals = as_array(goals, "goals", (None, self.x_.shape[1]))
        _, index = self.tree_.query(goals / self.x_scale_)
        delta = goals - self.x_[index]
        return self.q_[index] + np.einsum("nij,nj->ni", self.step_[index], delta)


# --------------------------------------------------------------------------------------
# Pose-to-pose models
# --------------------------------------------------------------------------------------


class LinearJointBaseline(Baseline):
    """The straight line in joint space between the query poses (learns nothing)."""

    name = "joint-space line"
    answers = frozenset({"poses"})
    learnt = False

    def fit(self, demos: DemoSet | None = None) -> LinearJointBaseline:
        self.fitted_ = True
        return self

    def plan_path(self, q_start: np.ndarray, q_end: np.ndarray, n_via: int) -> np.ndarray:
        t = np.linspace(0.0, 1.0, n_via)[:, None]
        return (1.0 - t) * np.asarray(q_start) + t * np.asarray(q_end)


def _require_movement_primitives():
    try:
        from movement_primitives.promp import ProMP
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise InputError(
            "the ProMP baseline needs movement_primitives: pip install 'drake-manifold[peers]'"
        ) from exc
    return ProMP


class ProMPBaseline(Baseline):
    """A ProMP learnt from the demo trajectories, conditioned on both query poses.

    Each demo trajectory (poses of one ``trajectory`` id, in stored order; at least 3) is
    one demonstration, its phase the normalised cumulative joint-space arc length in
    ``[0, 1]`` (resampled on a common phase grid). ``n_weights_per_dim`` Gaussian basis
    functions per joint, weights fitted per demo by ridge regression (``ridge``), their
    mean and covariance (plus ``ridge · I``) the weight distribution; the conditioning
    pins the mean at phase 0 and 1 with covariance ``condition_variance · I`` (rad²). The
    planned path is the conditioned mean at ``n_via`` uniform phases, its small end-point
    errors faded out (:func:`fade_endpoints`).

    Learnt: ``promp_`` (``movement_primitives.promp.ProMP``), ``n_demos_``.
    """

    name = "ProMP (both ends)"
    answers = frozenset({"poses"})

    def __init__(
        self, n_weights_per_dim: int = 10, condition_variance: float = 1e-8, ridge: float = 1e-8
    ):
        super().__init__(None)
        self.ridge = float(ridge)
        self.n_weights_per_dim = int(n_weights_per_dim)
        self.condition_variance = float(condition_variance)

    def fit(self, demos: DemoSet) -> ProMPBaseline:
        ProMP = _require_movement_primitives()
        times, poses = [], []
        for t in np.unique(demos.trajectory):
            q = demos.q[demos.trajectory == t]
            if len(q) < 3:
                continue
            arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))])
            if arc[-1] <= 0:
                continue
            times.append(arc / arc[-1])
            poses.append(q)
        if len(poses) < 2:
            raise InputError("the ProMP needs at least 2 demo trajectories of 3 or more poses")
        length = min(len(p) for p in poses)
        # movement_primitives takes equal-length demos: resample each on a common phase.
        phase = np.linspace(0.0, 1.0, length)
        ys = np.array(
            [
                [np.interp(phase, s, q[:, j]) for j in range(q.shape[1])]
                for s, q in zip(times, poses)
            ]
        )
        promp = ProMP(n_dims=demos.joint_dim, n_weights_per_dim=self.n_weights_per_dim)
        # Per-demo ridge weights (Paraschos et al.'s fit) rather than the library's EM
        # imitate(), which takes minutes for 19 joints; the basis is the library's own.
        phi = promp._rbfs_1d_sequence(phase)  # (n_weights_per_dim, n_steps)
        gram = phi @ phi.T + self.ridge * np.eye(len(phi))
        weights = np.linalg.solve(gram, phi @ ys.reshape(-1, length).T).T
        weights = weights.reshape(len(ys), -1)  # joint-major, as the library orders them
        cov = np.cov(weights, rowvar=False) + self.ridge * np.eye(weights.shape[1])
        self.promp_ = promp.from_weight_distribution(weights.mean(axis=0), cov)
        self.n_demos_ = len(ys)
        return self

    def plan_path(self, q_start: np.ndarray, q_end: np.ndarray, n_via: int) -> np.ndarray:
        check_fitted(self, "promp_")
        cov = self.condition_variance * np.eye(len(q_start))
        conditioned = self.promp_.condition_position(q_start, cov, 0.0, 1.0)
        conditioned = conditioned.condition_position(q_end, cov, 1.0, 1.0)
        # The conditioned mean misses the ends by up to ~1e-3 rad: faded out like the others.
        mean = conditioned.mean_trajectory(np.linspace(0.0, 1.0, n_via))
        return fade_endpoints(mean, np.asarray(q_start), np.asarray(q_end))


# --------------------------------------------------------------------------------------
# Drake's kinematic trajectory optimisation
# --------------------------------------------------------------------------------------


class KinematicTrajOptBaseline(Baseline):
    """:class:`pydrake.planning.KinematicTrajectoryOptimization` on a pose-to-pose query.

    A B-spline path of ``num_control_points`` control points from ``q_start`` to ``q_end``
    (unit duration) of least length, within ``joint_lower``/``joint_upper`` (``(D,)``, rad),
    with ``via_constraint`` (a Drake ``Constraint`` on ``q``, e.g. the skill's optimality
    condition, which defines its manifold) imposed at the ``n_via - 2`` interior via points.
    Solved from the straight joint-space line. It answers the query exactly up to the
    solver's tolerances at those points, and costs an optimisation: it is here for scale.
    The last solve's status is ``last_status_``.
    """

    name = "Drake KinematicTrajectoryOptimization"
    answers = frozenset({"poses"})
    learnt = False

    def __init__(
        self,
        joint_lower: np.ndarray,
        joint_upper: np.ndarray,
        via_constraint=None,
        num_control_points: int = 12,
    ):
        super().__init__(None)
        self.joint_lower = np.asarray(joint_lower, dtype=float)
        self.joint_upper = np.asarray(joint_upper, dtype=float)
        self.via_constraint = via_constraint
        self.num_control_points = int(num_control_points)

    def fit(self, demos: DemoSet | None = None) -> KinematicTrajOptBaseline:
        self.fitted_ = True
        return self

    def plan_path(self, q_start: np.ndarray, q_end: np.ndarray, n_via: int) -> np.ndarray:
        from pydrake.planning import KinematicTrajectoryOptimization
        from pydrake.solvers import Solve
        from pydrake.trajectories import BsplineTrajectory

        D = len(q_start)
        trajopt = KinematicTrajectoryOptimization(D, self.num_control_points, spline_order=4)
        trajopt.AddPathLengthCost(1.0)
        trajopt.AddPositionBounds(self.joint_lower, self.joint_upper)
        trajopt.AddDurationConstraint(1.0, 1.0)
        trajopt.AddPathPositionConstraint(q_start, q_start, 0.0)
        trajopt.AddPathPositionConstraint(q_end, q_end, 1.0)
        s = np.linspace(0.0, 1.0, n_via)
        if self.via_constraint is not None:
            for si in s[1:-1]:
                trajopt.AddPathPositionConstraint(self.via_constraint, float(si))
        line = LinearJointBaseline().plan_path(q_start, q_end, self.num_control_points)
        guess = BsplineTrajectory(trajopt.basis(), [row[:, None] for row in line])
        trajopt.SetInitialGuess(guess)
        result = Solve(trajopt.prog())
        self.last_status_ = str(result.get_solution_result()).split(".")[-1]
        traj = trajopt.ReconstructTrajectory(result)
        path = np.array([traj.value(float(si)).ravel() for si in s * traj.end_time()])
        return path
