"""The sensitivity chart of a KHR-1HV phase: ``x -> q*(x)`` from the demos and their ``dq*/dx``.

:class:`PhaseChart` is a :class:`~drake_manifold.learning.chart.SensitivityChart` of one phase
(left stance), fitted on the shipped demos and their optimiser sensitivities
(:mod:`drake_manifold.humanoid.skills.sensitivities`), with the phase's batched kinematics
(:class:`~drake_manifold.humanoid.robot.kinematics.PhaseTaskMap`) as its task map. What it adds
for the humanoid (docs/DESIGN.md §13.3):

- the shape parameter is chosen by the held-out error of whole demo trajectories
  (:data:`TRAJECTORY_FOLDS` folds, each a set of demo trajectories held out and predicted
  from the rest), which is what a step query asks: a new foothold between or beyond the
  demonstrated ones. The generic selection's outer slabs also hold out the ends of the
  weight shift's ``s`` range, which no step query extrapolates to, and there chose a
  kernel that extrapolates the footholds badly;
- with it, a factor on each task axis's length scale
  (:mod:`drake_manifold.learning.axis_scales`), chosen by a coordinate search on the same
  score: standardising every axis by its spread makes the kernel as narrow along the
  swing's 1 cm of sideways foothold as along its 11 cm forward, and the factors make the
  held-out error 44x (swing) and 240x (weight shift) smaller;
- the task correction uses the kinematics' analytic task Jacobian: ``A = J(q) T`` at
  the chart's first pose, then chord steps ``q <- q + T A⁻¹ (x - f(q))`` along the
  chart's tangents ``T`` there (each one batched task map), instead of the generic damped
  Newton iteration with a finite-difference Jacobian and a chart evaluation per step. The
  tangents ``T`` come with the poses from one product: a Hermite interpolant of the
  chart's Jacobian ``dq/dz`` through its values and second derivatives at the demos
  (:meth:`PhaseChart.chart_poses_and_tangents`, within about 2e-3 of ``dq/dz`` in the box),
  which costs about two thirds of the analytic Jacobian;
- beyond the demos' bounding box (grown by :data:`BOX_MARGIN`), the chart's second-order
  Taylor polynomial at the nearest box point (``extension="taylor"``,
  :meth:`PhaseChart.chart_poses`): 5-8 mm beyond the widest stance it is 0.01-0.02 deg per
  joint off the optimiser where the interpolant's own continuation is 0.1-0.2 deg;
- :meth:`PhaseChart.poses_and_tangents`: the poses with their tangent maps
  ``dq/dx = T diag(1 / scale)`` ``(n, 19, 4)`` and task Jacobians, which the step
  planner's chart mode (its default) needs to join the phases, and
  :meth:`PhaseChart.first_step`, the same after one unchecked chord step;
- a chart on a grid of demos (the weight shift's: every trajectory at one foothold, all at
  the same values of ``s``) is fitted on the exact grid and evaluates goals that share
  their foothold (a weight shift's via points) by separable sums (:class:`_SeparableChart`,
  about 10x faster than the dense product on the shipped demos);
- :func:`shipped_phase_charts`: both phases' charts on the shipped demos and
  sensitivities, at the shapes and axis scales the selection picks there
  (:func:`shipped_chart_parameters`).

Right-stance queries are answered by mirror symmetry by the caller
(:func:`~drake_manifold.humanoid.robot.model.mirror_pose`, goal ``y -> -y`` and
``psi -> -psi``), as for every other model learnt from the left-stance demos.
"""

from __future__ import annotations

import inspect

import numpy as np

from drake_manifold.errors import InputError, as_array
from drake_manifold.humanoid.robot.kinematics import KHR1HVKinematics, PhaseTaskMap
from drake_manifold.humanoid.skills.sensitivities import PhaseSensitivities
from drake_manifold.humanoid.skills.task_space import PHASES
from drake_manifold.learning.axis_scales import axis_factors, search_axis_scales, standard_scales
from drake_manifold.learning.chart import (
    ChartPoses,
    SensitivityChart,
    chart_from_arrays,
    chart_to_arrays,
    median_spacing,
)
from drake_manifold.skills.demos import DemoSet
from drake_manifold.utils.kernels import numba_kernel
from drake_manifold.utils.progress import progress
from drake_manifold.utils.threads import one_blas_thread, split_product

__all__ = [
    "CHORD_STEPS",
    "SHIPPED_AXIS_SCALES",
    "SHIPPED_SHAPES",
    "TRAJECTORY_FOLDS",
    "PhaseChart",
    "phase_chart",
    "shipped_chart_parameters",
]

#: Chord steps of the task correction before a goal counts as not met.
CHORD_STEPS = 6
#: How the chart continues beyond the demos' bounding box (see :meth:`PhaseChart.chart_poses`).
EXTENSIONS = ("taylor", "none")
#: The box beyond which the Taylor continuation takes over: the demos' bounding box grown
#: by this fraction of their median nearest-neighbour spacing (chart coordinates), within
#: which the interpolant itself is as good as inside. It keeps the swing's apex (2.2 cm,
#: 0.08 mm above the highest demo) on the interpolant.
BOX_MARGIN = 0.1
#: Task values of demos (task units) this close count as one grid value: the demos'
#: task values are measured, within ~1e-11 of their goals.
GRID_TOL = 1e-9
#: Folds of whole demo trajectories for the shape parameter's selection.
TRAJECTORY_FOLDS = 5
#: The shape parameter ``c`` per phase that the trajectory selection picks on the shipped
#: demos and sensitivities (seed 0; a test re-runs the selection and compares), so that the
#: shipped planner fits its charts without re-running it (one fit a phase, with its tangents,
#: instead of the selection's 180-495 fold fits; the fitted charts are then cached,
#: docs/DESIGN.md §13.3).
SHIPPED_SHAPES = {"swing": 0.1, "weight_shift": 0.0355}
#: The factors on each task axis's length scale (swing ``(px, py, pz, psi)``, weight shift
#: ``(dx, dy, psi, s)``) that the same selection's coordinate search picks with
#: :data:`SHIPPED_SHAPES`, rounded to four digits (a test re-runs it and compares).
SHIPPED_AXIS_SCALES = {
    "swing": (0.1859, 1.0, 0.3644, 1.0),
    "weight_shift": (1.0, 12.47, 4.545, 0.3644),
}


def shipped_chart_parameters(kind: str) -> dict:
    """The keywords of phase ``kind``'s shipped chart, ``shape`` and ``axis_scales``
    (:data:`SHIPPED_SHAPES`, :data:`SHIPPED_AXIS_SCALES`): a fit with them selects nothing."""
    if kind not in PHASES:
        raise InputError(f"phase must be one of {PHASES}, got {kind!r}")
    return {"shape": SHIPPED_SHAPES[kind], "axis_scales": SHIPPED_AXIS_SCALES[kind]}


class PhaseChart(SensitivityChart):
    """:class:`~drake_manifold.learning.chart.SensitivityChart` of phase ``kind`` (left stance).

    ``kind``: ``"swing"`` or ``"weight_shift"``; ``kinematics``: batched kinematics
    (default: the packaged model's); ``correction``: ``"chord"`` (default: the analytic
    Jacobian once, then chord steps on the chart, see the module) or ``"newton"`` (the
    generic damped Newton correction of the base class). Other keywords go to
    :class:`~drake_manifold.learning.chart.SensitivityChart`. ``fit(demos, sensitivities)`` takes a
    :class:`~drake_manifold.humanoid.skills.sensitivities.PhaseSensitivities` of the same phase
    (checked against the demos) or a plain ``(N, 19, 4)`` array.
    """

    #: A planner, not a baseline (the step planner's chart mode is built on it): the
    #: comparison reports the chart on its own beside the planner, with its own bars.
    candidate = True

    def __init__(
        self,
        kind: str,
        kinematics: KHR1HVKinematics | None = None,
        correction: str = "chord",
        extension: str = "taylor",
        **kwargs,
    ):
        if kind not in PHASES:
            raise InputError(f"phase must be one of {PHASES}, got {kind!r}")
        if correction not in ("chord", "newton"):
            raise InputError(f"correction must be 'chord' or 'newton', got {correction!r}")
        if extension not in EXTENSIONS:
            raise InputError(f"extension must be one of {EXTENSIONS}, got {extension!r}")
        self.kind = kind
        self.correction = correction
        self.extension = extension
        self.phase_map = PhaseTaskMap(kind, "left", kinematics)
        super().__init__(self._task_values, **kwargs)
        if correction == "newton":
            self.name = "sensitivity chart (demos + dq*/dx, Newton)"

    _tangents_follow = True  # _fit_chart fits the tangents on the value's system

    def _task_values(self, Q: np.ndarray) -> np.ndarray:
        return self.phase_map.kinematics.task(self.kind, Q, "left", jacobian=False)[0]

    def fit(self, demos: DemoSet, sensitivities=None) -> PhaseChart:
        if isinstance(sensitivities, PhaseSensitivities):
            if sensitivities.kind != self.kind:
                raise InputError(
                    f"sensitivities of the {sensitivities.kind!r} phase for a {self.kind!r} chart"
                )
            sensitivities.check_demos(demos, f"the {self.kind} sensitivities")
            sensitivities = sensitivities.G
        if sensitivities is None:
            raise InputError("the chart needs the demos' sensitivities (phase_sensitivities)")
        G = as_array(sensitivities, "sensitivities", (len(demos), demos.joint_dim, demos.task_dim))
        if self.shape is not None:  # chosen before (the shipped charts): no selection
            self.trajectory_selection_ = []
            return self._fit_chart(demos, G)
        self.trajectory_selection_ = self._trajectory_selection(demos, G)
        best = min(self.trajectory_selection_, key=_score)
        if best["held_out_trajectory_rmse"] is None:
            raise InputError("no shape parameter gives a well-posed Hermite system")
        grid, axis_scales = self.epsilon_grid, self.axis_scales
        self.epsilon_grid, self.axis_scales = (best["c"],), tuple(best["axis_scales"])
        try:
            self._fit_chart(demos, G)
        finally:
            self.epsilon_grid, self.axis_scales = grid, axis_scales
        return self

    def _trajectory_selection(self, demos: DemoSet, G: np.ndarray) -> list[dict]:
        """The held-out trajectory scores (:func:`_trajectory_scorer`) of every shape
        parameter ``c`` of ``epsilon_grid`` at the given ``axis_scales``; without given
        ones, then the coordinate search of the axis factors and ``c`` from the grid's best
        (:func:`~drake_manifold.learning.axis_scales.search_axis_scales`). Rows of ``c``,
        ``axis_scales`` and ``held_out_trajectory_rmse`` (rad; None: a singular system),
        in the order scored."""
        score = _trajectory_scorer(self, demos, G)
        factors = axis_factors(self.axis_scales, demos.task_dim)
        grid = progress(self.epsilon_grid, f"{self.kind} chart: shape grid")
        with one_blas_thread():
            table = [_row(c, factors, score(c, factors)) for c in grid]
            start = min(table, key=_score)
            if self.axis_scales is not None or start["held_out_trajectory_rmse"] is None:
                return table
            search = search_axis_scales(score, start["c"], demos.task_dim, show_progress=True)
        return table + [_row(r["c"], r["axis_scales"], r["score"]) for r in search.table[1:]]

    def _fit_chart(self, demos: DemoSet, G: np.ndarray) -> PhaseChart:
        # A grid of task values (the weight shift's) within GRID_TOL is fitted as the exact
        # grid: the chart is then separable (_SeparableChart). Its flat Gaussians cancel,
        # so centres moved by 1e-12 after the fit would move its poses by 1e-3 rad; moved
        # before it, its poses move by about the task change times the slope (~1e-11 rad).
        demos = _snapped_to_grid(demos)
        # One BLAS thread: the same weights in every process, whatever its threads (a walk
        # in a campaign worker equals the same walk here; utils/threads.py).
        with one_blas_thread():
            super().fit(demos, G)
            z = self.chart_coordinates(demos.x)
            margin = BOX_MARGIN * self.spacing_
            self.box_lower_, self.box_upper_ = z.min(axis=0) - margin, z.max(axis=0) + margin
            # Derived from chart_: refit it whenever chart_ changes.
            self.tangent_chart_ = _column_major(self.chart_.with_tangents(self.ridge))
            self.separable_ = _SeparableChart.of(self.tangent_chart_)
            self.first_step(demos.x[:1])  # load (or compile) the kernels now
        return self

    def settings(self) -> dict:
        """What this chart's fit depends on besides its demos and sensitivities (JSON-ready):
        its constructor's settings (the kinematics aside: the fit does not use them) and
        this module's constants that enter the fit (:data:`BOX_MARGIN`, :data:`GRID_TOL`,
        :data:`TRAJECTORY_FOLDS`). A cache of fitted charts keys on it."""
        base = inspect.signature(SensitivityChart.__init__).parameters
        own = {name: getattr(self, name) for name in base if name not in ("self", "task_map")}
        own["epsilon_grid"] = list(own["epsilon_grid"])
        return {
            "class": type(self).__name__,
            "kind": self.kind,
            "correction": self.correction,
            "extension": self.extension,
            **own,
            "box_margin": BOX_MARGIN,
            "grid_tol": GRID_TOL,
            "trajectory_folds": TRAJECTORY_FOLDS,
        }

    def fitted_arrays(self) -> tuple[dict[str, np.ndarray], dict]:
        """The fitted chart as ``(arrays, meta)`` for :meth:`from_fitted`: the base chart's
        (:func:`~drake_manifold.learning.chart.chart_to_arrays`: centres ``(n, 4)``, value
        weights ``(5 n + 5, 19)``, task scaling) plus the tangent interpolant's weights
        ``(5 n + 5, 95)``, the grown box ``(4,)`` twice (chart coordinates); the meta
        JSON-ready (:meth:`settings`, shape parameter, selection tables). Everything else a
        fit sets is derived from these (the separable evaluator) or is settings."""
        if not hasattr(self, "tangent_chart_"):
            raise InputError("PhaseChart is not fitted: call fit(demos, sensitivities)")
        arrays, meta = chart_to_arrays(self)
        arrays = {
            **arrays,
            "tangent_weights": self.tangent_chart_.value_weights,
            "box_lower": self.box_lower_,
            "box_upper": self.box_upper_,
        }
        meta = {
            **meta,
            "phase_chart": self.settings(),
            "trajectory_selection": self.trajectory_selection_,
        }
        return arrays, meta

    @classmethod
    def from_fitted(
        cls,
        arrays: dict[str, np.ndarray],
        meta: dict,
        kinematics: KHR1HVKinematics | None = None,
        source: str = "phase chart",
    ) -> PhaseChart:
        """The chart that :meth:`fitted_arrays` stored, with ``kinematics`` (default: the
        packaged model's): its poses, tangents and corrections are those of the chart that
        was stored, bit for bit. Raises :class:`InputError` naming ``source`` when an entry
        is missing or the shapes disagree."""
        try:
            own = dict(meta["phase_chart"])
            weights = np.array(arrays["value_weights"], dtype=float, order="C")
            tangents = np.array(arrays["tangent_weights"], dtype=float, order="C")
            lower = np.array(arrays["box_lower"], dtype=float)
            upper = np.array(arrays["box_upper"], dtype=float)
            if own.get("class") != cls.__name__:
                raise ValueError(f"a {own.get('class')!r}, not a {cls.__name__}")
            base = chart_from_arrays(arrays, meta, None, source)
            D, d = weights.shape[1], base.task_dim_
            if tangents.shape != (len(weights), D * (1 + d)) or not np.array_equal(
                tangents[:, :D], weights
            ):
                raise ValueError(f"tangent weights {tangents.shape} do not match the chart's")
            if lower.shape != (d,) or upper.shape != (d,) or not np.all(lower <= upper):
                raise ValueError(f"the box is not two ordered {d}-vectors")
            chart = cls(
                own["kind"],
                kinematics,
                own["correction"],
                own["extension"],
                **meta["settings"],
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"{source}: not a stored phase chart ({exc})") from exc
        # The base chart's fitted state (attributes ending in "_"), then this class's.
        vars(chart).update({k: v for k, v in vars(base).items() if k.endswith("_")})
        chart.trajectory_selection_ = list(meta.get("trajectory_selection") or [])
        chart.box_lower_, chart.box_upper_ = lower, upper
        centres = chart.chart_.centres
        chart.tangent_chart_ = _column_major(
            type(chart.chart_)(centres, tangents, chart.chart_.eps2)
        )
        chart.separable_ = _SeparableChart.of(chart.tangent_chart_)
        chart.first_step(chart.x_mean_[None])  # load (or compile) the kernels now, as fit does
        return chart

    def chart_poses(self, z: np.ndarray, jacobian: bool = False):
        """The chart's poses ``(n, 19)`` at chart coordinates ``z`` ``(n, 4)`` (and ``dq/dz``
        ``(n, 19, 4)``). With ``extension="taylor"``, beyond the demos' bounding box
        (``box_lower_``/``box_upper_``, grown by :data:`BOX_MARGIN`) the chart's
        second-order Taylor polynomial at the nearest point ``b`` of the box, its second
        derivative along ``h = z - b`` taken from the Jacobian at the mirror point ``b - h``
        inside: ``q(b) + (q'(b) + Δ / 2) h`` with ``Δ = q'(b) - q'(b - h)``, and its
        derivative ``q'(b) + Δ`` (docs/DESIGN.md §13.3). The interpolant's own continuation
        there bends towards its affine tail."""
        if self.extension == "none":
            return super().chart_poses(z, jacobian)
        inside, rows = self._box_rows(z)
        if not len(rows):
            return super().chart_poses(z, jacobian)
        # One evaluation for the box points and the mirror points.
        points = _with_mirror_points(z, inside, rows)
        q, dq_dz = self._continued(z, inside, rows, super().chart_poses(points, jacobian=True))
        return (q, dq_dz) if jacobian else q

    def chart_poses_and_tangents(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The chart's poses ``(n, 19)`` at chart coordinates ``z`` ``(n, 4)`` and its tangents
        ``(n, 19, 4)``: the Hermite interpolant of ``dq/dz`` (``tangent_chart_``, through
        the chart's Jacobian and second derivatives at the demos) in place of the analytic
        ``dq/dz``, both from one product. On the shipped charts the tangents are within
        6e-4 of ``dq/dz`` (relative; 1e-4 typical) on the bench's goals between the demos
        (at most 2.4e-3 on uniform samples of the swing's box, far from any demo), and the
        poses the same to 1e-8 rad. Beyond the box, the same Taylor polynomial as
        :meth:`chart_poses` with the tangents as its derivatives: its poses differ by the
        tangents' error times the distance (up to 3e-4 rad on the bench's extrapolated
        goals), and its slope steps by the tangents' error at the box's faces. With
        ``extension="none"``, goals beyond the box get the analytic Jacobian (the tangent
        interpolant tends to its own affine tail there, where the chart's slope tends to a
        constant)."""
        inside, rows = self._box_rows(z)
        if not len(rows):
            return self._poses_and_tangents_at(z)
        if self.extension == "none":
            return super().chart_poses(z, jacobian=True)
        at_box = self._poses_and_tangents_at(_with_mirror_points(z, inside, rows))
        return self._continued(z, inside, rows, at_box)

    def _poses_and_tangents_at(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``tangent_chart_``'s poses ``(n, 19)`` and tangents ``(n, 19, 4)`` at ``z``: its
        features, then one product with its weights. With the compiled kinematics
        (``phase_map.kinematics.compiled``) the features come from two compiled loops
        around numpy's ``exp`` (:func:`_first_order_features`: numpy's own features to two
        ulps, bit for bit on the shipped charts here, without numpy's dozen passes over
        ``(n, 1440)`` arrays), and both are split between two threads
        (:func:`~drake_manifold.utils.threads.split_product`, the same values bit for bit). On a
        chart whose demos form a grid in the last coordinate (the weight shift's: every
        demo trajectory at one foothold, all at the same values of ``s``), goals sharing
        their other coordinates (a weight shift's via points) are evaluated by
        :class:`_SeparableChart`, the same sums in another order."""
        D = self.joint_dim
        separable = getattr(self, "separable_", None)
        out = None if separable is None else separable(z)
        if out is not None:
            return out[:, :D], out[:, D:].reshape(len(z), D, -1)
        interpolant = self.tangent_chart_
        if not self.phase_map.kinematics.compiled:
            out = interpolant(z)
        else:
            centres, eps2 = interpolant.centres_by_axis, interpolant.eps2
            z = np.ascontiguousarray(z, dtype=float)

            def fill(F, a, b):
                _first_order_features(z[a:b], centres, eps2, F[a:b])

            W = interpolant.value_weights
            out = split_product(fill, len(z), W)
        return out[:, :D], out[:, D:].reshape(len(z), D, -1)

    def _box_rows(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``z`` clipped to the grown box, and the rows that lie beyond it."""
        inside = np.clip(z, self.box_lower_, self.box_upper_)
        return inside, np.flatnonzero(np.any(inside != z, axis=1))

    @staticmethod
    def _continued(z, inside, rows, evaluated) -> tuple[np.ndarray, np.ndarray]:
        """The Taylor continuation from the poses and derivatives ``evaluated`` at the box
        points ``inside`` and then at the mirror points of ``rows`` (see :meth:`chart_poses`)."""
        q, dq_dz = evaluated
        m = len(z)
        h = (z - inside)[rows]
        q, dq_dz, bend = q[:m], dq_dz[:m], dq_dz[rows] - dq_dz[m:]
        q[rows] += np.einsum("mDk,mk->mD", dq_dz[rows] + 0.5 * bend, h)
        dq_dz[rows] += bend
        return q, dq_dz

    def describe(self) -> dict:
        return {
            **super().describe(),
            "selection": "held-out demo trajectories" if self.shape is None else "fixed shape",
            "shape": self.shape,
            "trajectory_selection": self.trajectory_selection_,
            "correction": self.correction,
            "extension": self.extension,
            "tangents": "Hermite interpolant of dq/dz (values and second derivatives at the demos)",
        }

    def correct(self, goals: np.ndarray) -> ChartPoses:
        """The chart's poses for ``goals`` ``(n, 4)`` (left stance), each moved along the
        chart until its task value is the goal (see the module; ``"newton"``: the base
        class's correction)."""
        if self.correction == "newton":
            return super().correct(goals)
        return self._chord(goals)[0]

    def poses_and_tangents(self, goals: np.ndarray) -> tuple[ChartPoses, np.ndarray, np.ndarray]:
        """:meth:`correct`'s poses, the chart's tangent map ``dq/dx`` ``(n, 19, 4)`` (rad per
        task unit) at the goals and the task Jacobian ``(n, 4, 19)`` at the chart's pose
        before the correction (which moves it by ~1e-5 rad: ample for projecting a joint
        offset onto the tangent space, see ``_phase_model.PhaseModel.path``)."""
        return self._chord(goals)

    def first_step(self, goals: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The chart's poses ``(n, 19)`` for ``goals`` ``(n, 4)`` after one chord step, its
        tangent maps and task Jacobians as :meth:`poses_and_tangents` returns them, the
        step's result not checked: one task map fewer, for callers that check the task
        values themselves (the step planner's projection, which also refuses a goal the
        step leaves too far off)."""
        with one_blas_thread():
            goals = np.asarray(goals, dtype=float)
            kernel = numba_kernel(_chord_step) if self.phase_map.kinematics.compiled else None
            if kernel is not None:  # the same step as one loop: five numpy calls fewer
                q, dq_dz = self.chart_poses_and_tangents(self.chart_coordinates(goals))
                f, J = self.phase_map.task_and_jacobian(q)
                G = np.empty_like(dq_dz)
                kernel(q, dq_dz, f, J, goals, np.asarray(self.x_scale_, dtype=float), G)
                return q, G, J
            q, dq_dz, f, J, A = self._chart_and_jacobians(goals)
            q += (dq_dz @ np.linalg.solve(A, (goals - f)[..., None]))[..., 0]
        return q, dq_dz / self.x_scale_[None, None, :], J

    def _chart_and_jacobians(self, goals: np.ndarray):
        """The chart's poses and tangents (:meth:`chart_poses_and_tangents`) at ``goals``,
        their task values and Jacobians, and ``A = J dq/dz`` ``(n, 4, 4)``:
        ``d f(chart(z)) / dz``."""
        q, dq_dz = self.chart_poses_and_tangents(self.chart_coordinates(goals))
        f, J = self.phase_map.task_and_jacobian(q)
        return q, dq_dz, f, J, J @ dq_dz

    def _chord(self, goals: np.ndarray) -> tuple[ChartPoses, np.ndarray, np.ndarray]:
        with one_blas_thread():
            return self._chord_steps(goals)

    def _chord_steps(self, goals: np.ndarray) -> tuple[ChartPoses, np.ndarray, np.ndarray]:
        goals = np.asarray(goals, dtype=float)
        q, dq_dz, f, J, A = self._chart_and_jacobians(goals)
        residual = goals - f
        error = np.linalg.norm(residual, axis=1)
        active = error > self.goal_tolerance
        steps = 0
        while steps < min(self.newton_steps, CHORD_STEPS) and active.any():
            steps += 1
            rows = np.flatnonzero(active)
            delta = np.linalg.solve(A[rows], residual[rows][..., None])  # (m, 4, 1)
            # Along the chart's tangent at its first pose: the steps are ~1e-5 in z, so
            # the pose leaves the chart by the curvature term only (~1e-10 rad), and no
            # second evaluation of the chart is needed.
            q_new = q[rows] + (dq_dz[rows] @ delta)[..., 0]
            r_new = goals[rows] - self._task_values(q_new)
            e_new = np.linalg.norm(r_new, axis=1)
            # A chord step that does not shrink the error (the chart's image does not reach
            # the goal, or the first Jacobian is too far off) is not taken: that goal stops.
            better = e_new < error[rows]  # False for NaN
            moved = rows[better]
            q[moved], residual[moved], error[moved] = (
                q_new[better],
                r_new[better],
                e_new[better],
            )
            active[rows[~better]] = False
            active &= error > self.goal_tolerance
        tangents = dq_dz / self.x_scale_[None, None, :]
        return ChartPoses(q, error, error <= self.goal_tolerance, steps), tangents, J


def _column_major(interpolant):
    """``interpolant`` with its weights stored column-major: the product of the swing's
    ``(30, 7205)`` features with its ``(7205, 95)`` weights takes 10 % less time that way
    (the same BLAS kernel; the same values bit for bit, measured on the shipped steps)."""
    weights = np.asfortranarray(interpolant.value_weights)
    return type(interpolant)(interpolant.centres, weights, interpolant.eps2)


def _first_order_features(z, centres_by_axis, eps2, F) -> None:
    """The first-order features ``(m, (1 + d) n + 1 + d)`` of a ``d``-D interpolant with
    centres ``centres_by_axis`` ``(d, n)`` (one row per axis) at ``z`` ``(m, d)`` into
    ``F``: ``φ``, ``r_1 φ``, ..., ``r_d φ`` (``n`` columns each, ``r = z - centre``,
    ``φ = exp(-eps2 |r|²)``), then ``1, z`` (the tail), in the interpolant's own order and
    arithmetic. Two compiled loops (:func:`_gaussian_exponents`,
    :func:`_first_order_products`) around numpy's own ``exp`` of the exponents, so the
    Gaussians are numpy's wherever the exponents are (numpy's ``exp`` is SIMD: one compiled
    loop calling the C library's per element took six times as long, docs/DESIGN.md §5.7).
    Only the compiled kinematics' planners call it (it needs numba)."""
    n = centres_by_axis.shape[1]
    numba_kernel(_gaussian_exponents)(z, centres_by_axis, eps2, F)
    phi = F[:, :n]
    np.exp(phi, out=phi)
    numba_kernel(_first_order_products)(z, centres_by_axis, F)


def _gaussian_exponents(z, centres_by_axis, eps2, F):
    """``-eps2 |z_i - c_j|²`` into ``F[i, j]`` (``j < n``), the squares summed axis by axis
    from zero as the interpolant sums them; compiled by
    :func:`~drake_manifold.utils.numba_kernel` (the loop over the
    centres of one axis is contiguous, so it vectorises)."""
    m, d = z.shape
    n = centres_by_axis.shape[1]
    for i in range(m):
        for j in range(n):
            F[i, j] = 0.0
        for k in range(d):
            zk = z[i, k]
            for j in range(n):
                r = zk - centres_by_axis[k, j]
                F[i, j] += r * r
        for j in range(n):
            F[i, j] *= -eps2


def _first_order_products(z, centres_by_axis, F):
    """With ``φ`` in ``F[:, :n]``: ``r_k φ`` into its ``k``-th block of ``n`` columns and
    the tail ``1, z`` into the last ``1 + d``; compiled like :func:`_gaussian_exponents`."""
    m, d = z.shape
    n = centres_by_axis.shape[1]
    for i in range(m):
        for k in range(d):
            zk = z[i, k]
            base = (1 + k) * n
            for j in range(n):
                F[i, base + j] = (zk - centres_by_axis[k, j]) * F[i, j]
        F[i, (1 + d) * n] = 1.0
        for k in range(d):
            F[i, (1 + d) * n + 1 + k] = z[i, k]


def _chord_step(q, dq_dz, f, J, goals, x_scale, G):
    """:meth:`PhaseChart.first_step`'s chord step in place, one goal at a time (compiled
    by :func:`~drake_manifold.utils.numba_kernel`): ``q += T A⁻¹ (x -
    f)`` with ``T = dq_dz[i]`` ``(19, d)`` and ``A = J[i] T`` ``(d, d)`` (Gaussian
    elimination with partial pivoting; a singular ``A`` gives non-finite poses, which the
    caller's task check refuses), and ``G = T / x_scale``."""
    D = q.shape[1]
    d = dq_dz.shape[2]
    A = np.empty((d, d + 1))
    delta = np.empty(d)
    for i in range(q.shape[0]):
        for a in range(d):
            for b in range(d):
                total = 0.0
                for j in range(D):
                    total += J[i, a, j] * dq_dz[i, j, b]
                A[a, b] = total
            A[a, d] = goals[i, a] - f[i, a]
        for c in range(d):
            pivot = c
            for a in range(c + 1, d):
                if abs(A[a, c]) > abs(A[pivot, c]):
                    pivot = a
            if pivot != c:
                for b in range(d + 1):
                    A[c, b], A[pivot, b] = A[pivot, b], A[c, b]
            for a in range(c + 1, d):
                factor = A[a, c] / A[c, c]
                for b in range(c, d + 1):
                    A[a, b] -= factor * A[c, b]
        for c in range(d - 1, -1, -1):
            total = A[c, d]
            for b in range(c + 1, d):
                total -= A[c, b] * delta[b]
            delta[c] = total / A[c, c]
        for j in range(D):
            step = 0.0
            for b in range(d):
                step += dq_dz[i, j, b] * delta[b]
                G[i, j, b] = dq_dz[i, j, b] / x_scale[b]
            q[i, j] += step


class _SeparableChart:
    """A Gaussian interpolant (``learning.chart``'s, value weights ``V``) whose centres are a
    grid: ``T`` points ``L_t`` of the first ``d - 1`` coordinates times ``I`` values
    ``σ_i`` of the last. At goals ``z_k = (f, s_k)`` sharing ``f`` the Gaussian factors,
    ``φ_ti(z_k) = A_t B_ki`` with ``A_t = exp(-ε² |f - L_t|²)`` and
    ``B_ki = exp(-ε² (s_k - σ_i)²)``, and so do its first-order features, so the product
    ``F V`` (``(m, (1 + d) T I)`` times ``((1 + d) T I, K)``) becomes sums over ``t`` once
    (``d T`` by ``I K``) and over ``i`` per goal (``m`` by ``I``): about 25 times fewer
    operations on the weight shift's shipped chart (its values to rounding: ~1e-10 rad,
    the flat Gaussians' weights cancel)."""

    #: More distinct leading coordinates than this among the goals: the dense product.
    MAX_GROUPS = 4

    def __init__(self, lead, last, lead_weights, last_weights, tail, eps2):
        self.lead, self.last = lead, last  # (T, d - 1), (I,)
        self.lead_weights = lead_weights  # (d T, I K): the φ block, then r_1 .. r_{d-1}
        self.last_weights = last_weights  # (T, I K): the r_d block
        self.tail = tail  # (1 + d, K): c0, then C
        self.eps2 = eps2

    @classmethod
    def of(cls, interpolant) -> _SeparableChart | None:
        """The separable form of ``interpolant``, or ``None`` when its centres are no grid."""
        centres = interpolant.centres
        n, d = centres.shape
        lead, t_index = np.unique(centres[:, :-1], axis=0, return_inverse=True)
        last, i_index = np.unique(centres[:, -1], return_inverse=True)
        t_index, i_index = t_index.ravel(), i_index.ravel()
        T, I = len(lead), len(last)
        slot = t_index * I + i_index
        if d < 2 or T < 2 or T * I != n or len(np.unique(slot)) != n:
            return None
        V = interpolant.value_weights
        K = V.shape[1]
        blocks = V[: (1 + d) * n].reshape(1 + d, n, K)[:, np.argsort(slot)]
        blocks = blocks.reshape(1 + d, T, I * K)
        return cls(
            lead,
            last,
            np.ascontiguousarray(blocks[:d].reshape(d * T, I * K)),
            np.ascontiguousarray(blocks[d]),
            V[(1 + d) * n :].copy(),
            float(interpolant.eps2),
        )

    def __call__(self, z: np.ndarray) -> np.ndarray | None:
        """The interpolant's values ``(m, K)`` at ``z`` ``(m, d)``, or ``None`` when the goals
        have more than :attr:`MAX_GROUPS` distinct leading coordinates."""
        head = z[:, :-1]
        if np.all(head == head[0]):
            return self._group(head[0], z)
        leads, group = np.unique(head, axis=0, return_inverse=True)
        if len(leads) > self.MAX_GROUPS:
            return None
        out = np.empty((len(z), self.tail.shape[1]))
        group = group.ravel()
        for g, lead in enumerate(leads):
            rows = np.flatnonzero(group == g)
            out[rows] = self._group(lead, z[rows])
        return out

    def _group(self, f: np.ndarray, z: np.ndarray) -> np.ndarray:
        r = f[None, :] - self.lead  # (T, d - 1)
        A = np.exp(np.einsum("tk,tk->t", r, r) * -self.eps2)
        coefficients = np.concatenate([A, (A[:, None] * r).T.ravel()])
        I = len(self.last)
        P = (coefficients @ self.lead_weights).reshape(I, -1)
        P_last = (A @ self.last_weights).reshape(I, -1)
        rs = z[:, -1:] - self.last[None, :]  # (m, I)
        B = np.exp(rs * rs * -self.eps2)
        out = B @ P + (B * rs) @ P_last
        out += self.tail[0]
        out += z @ self.tail[1:]
        return out


def _snapped_to_grid(demos: DemoSet) -> DemoSet:
    """``demos`` with task values on their grid when they form one within :data:`GRID_TOL`:
    every trajectory at one value of the first ``d - 1`` coordinates (their mean) and the
    last coordinate from one set of values shared by all (the means of its clusters), each
    (trajectory, value) once. Otherwise ``demos`` itself."""
    x = demos.x
    ids, t_index = np.unique(demos.trajectory, return_inverse=True)
    t_index = t_index.ravel()
    lead = np.array([x[t_index == t, :-1].mean(axis=0) for t in range(len(ids))])
    values = np.sort(x[:, -1])
    starts = np.flatnonzero(np.diff(values) > GRID_TOL) + 1
    last = np.array([c.mean() for c in np.split(values, starts)])
    i_index = np.abs(x[:, -1, None] - last[None, :]).argmin(axis=1)
    slots = t_index * len(last) + i_index
    grid = np.column_stack([lead[t_index], last[i_index]])
    if (
        len(ids) < 2
        or len(ids) * len(last) != len(x)
        or len(np.unique(slots)) != len(x)
        or np.abs(grid - x).max() > GRID_TOL
    ):
        return demos
    return DemoSet(
        demos.q, grid, demos.trajectory, demos.failures, demos.metadata, demos.solve_time_s
    )


def _with_mirror_points(z: np.ndarray, inside: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """The box points ``inside`` of ``z``, then the mirror points ``b - h`` of ``rows``."""
    return np.vstack([inside, 2.0 * inside[rows] - z[rows]])


def _trajectory_scorer(chart: PhaseChart, demos: DemoSet, G: np.ndarray):
    """``score(c, factors)``: the RMS joint error (rad) at the held-out demos of the chart
    fitted without each fold of whole demo trajectories (:data:`TRAJECTORY_FOLDS`, drawn
    with ``chart.random_state``), after the task correction, pooled; ``c`` the shape
    parameter (``epsilon = c / spacing`` in the chart coordinates), ``factors`` the axis
    scales ``(d,)``; ``inf`` for a singular system."""
    ids = np.random.default_rng(chart.random_state).permutation(np.unique(demos.trajectory))
    folds = min(TRAJECTORY_FOLDS, len(ids))
    if folds < 2:
        raise InputError("the chart's selection needs demos of at least 2 trajectories")
    pairs = []
    for k in range(folds):
        held = np.isin(demos.trajectory, ids[k::folds])
        pairs.append((np.flatnonzero(~held), np.flatnonzero(held)))
    fold = SensitivityChart(chart._task_values, ridge=chart.ridge, on_failure="keep")
    fold.x_mean_, fold.task_dim_ = demos.x.mean(axis=0), demos.task_dim
    standard = standard_scales(demos.x)

    def score(c: float, factors: np.ndarray) -> float:
        fold.x_scale_ = standard * factors
        X = (demos.x - fold.x_mean_) / fold.x_scale_
        eps2 = (c / median_spacing(X)) ** 2
        return fold.corrected_held_out_rmse(X, demos, G * fold.x_scale_, pairs, eps2)

    return score


def _row(c: float, factors, rmse: float) -> dict:
    """A row of the trajectory selection's table (JSON-ready)."""
    finite = rmse is not None and np.isfinite(rmse)
    return {
        "c": float(c),
        "axis_scales": [float(f) for f in factors],
        "held_out_trajectory_rmse": float(rmse) if finite else None,
    }


def _score(row: dict) -> float:
    value = row["held_out_trajectory_rmse"]
    return np.inf if value is None else value


def phase_chart(
    kind: str,
    demos: DemoSet,
    sensitivities: PhaseSensitivities | np.ndarray,
    random_state: int = 0,
    kinematics: KHR1HVKinematics | None = None,
    **kwargs,
) -> PhaseChart:
    """A fitted :class:`PhaseChart` of phase ``kind`` on its left-stance ``demos``."""
    chart = PhaseChart(kind, kinematics, random_state=random_state, **kwargs)
    return chart.fit(demos, sensitivities)
