"""A learnt skill manifold: tangent model + the demo poses it was learnt from + its region.

:class:`SkillManifold` is what users plan with. It owns two planners: the paper's LSML
geodesic on the learnt tangent model (``"lsml"``), and, when the manifold carries a
:class:`~drake_manifold.learning.chart.SensitivityChart` of its training poses with their
exact sensitivities, the chart geodesic (``"chart"``,
:class:`~drake_manifold.planning.chart_geodesic.ChartGeodesicPlanner`), then the default
(docs/DESIGN.md §14). It knows where its data are, so that it warns (with the distance)
when a query lies far outside the region of support instead of silently extrapolating.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from drake_manifold.errors import (
    DataFileError,
    DrakeManifoldError,
    InputError,
    OutsideSupportWarning,
    as_array,
)
from drake_manifold.io.files import load_npz, require_arrays, save_npz
from drake_manifold.learning.chart import SensitivityChart, chart_from_arrays, chart_to_arrays
from drake_manifold.learning.lsml import TangentSpaceModel
from drake_manifold.planning._support_warnings import (
    FAR_FROM_DEMOS,
    warn_beyond_region,
    warn_far_from_demos,
)
from drake_manifold.planning.chart_geodesic import (
    ChartGeodesicPlanner,
    ChartGeodesicResult,
    chart_reach,
)
from drake_manifold.planning.creases.faces import keep_constraints
from drake_manifold.planning.geodesic import (
    GeodesicPlanner,
    GeodesicResult,
    TaskGoalResult,
    path_length,
)
from drake_manifold.skills.constraints import (
    CreaseWarning,
    all_inequality_names,
    margin_batch,
)
from drake_manifold.skills.skill import Skill, TaskRegion

MANIFOLD_KIND = "skill_manifold"
#: Version 2 adds the sensitivity chart (``chart/...`` arrays, ``"chart"`` metadata);
#: version 1 files load and plan with the LSML geodesic.
MANIFOLD_VERSION = 2
#: The planners' names (:attr:`SkillManifold.planners`).
CHART_PLANNER = "chart"
LSML_PLANNER = "lsml"
PLANNER_DESCRIPTIONS = {
    CHART_PLANNER: "chart geodesic on the sensitivity chart of the training poses (demos + dq*/dx)",
    LSML_PLANNER: "LSML geodesic on the learnt tangent model",
}
#: Keyword arguments of the LSML geodesic's plan and reach (the chart geodesic takes none).
_PLAN_KWARGS = frozenset({"initial_path"})
_REACH_KWARGS = frozenset({"n_substeps", "tol", "max_iter"})
#: A pose warns as off the manifold when :meth:`SkillManifold.manifold_offset` exceeds
#: ``max(OFF_MANIFOLD_MIN_RAD, OFF_MANIFOLD_FACTOR * the model's own leave-one-out offset)``.
OFF_MANIFOLD_MIN_RAD = 0.01
OFF_MANIFOLD_FACTOR = 20.0
#: Midpoint steps of the tangent flow that projects a pose onto the manifold.
_PROJECTION_STEPS = 6
#: A manifold learnt across a crease warns (once) when a planned path violates one of the
#: skill's inequalities by more than this (the rows' own units: radians for joint bounds).
PATH_VIOLATION_WARN = 1e-6
#: A planned via point that violates one of the skill's inequalities by more than this (the
#: rows' units) is moved onto its face (:meth:`SkillManifold.feasible_path`): the chart's
#: poses on a face the demos hold sit within about 1e-10 of it on either side, which is
#: the optimiser's own rounding, not a violation.
FEASIBILITY_TOL = 1e-9


class SkillManifold:
    """Plans on the learnt manifold of one skill, bound to that skill.

    A manifold bound to its :class:`~drake_manifold.skills.skill.Skill` (``skill=`` here, in
    :meth:`load`, or :meth:`bind`) plans to task goals with the skill's own task map and
    Jacobian: ``plan_to_goal(q, x)``, ``reach(q, x)``. An unbound one (e.g. loaded without
    its skill) still plans pose to pose (:meth:`plan`); for task goals pass the callables.

    Args:
        model: a fitted :class:`~drake_manifold.learning.lsml.TangentSpaceModel` (``H_θ``).
        support_q: ``(N, D)`` training poses (radians).
        support_x: ``(N, d)`` their task values.
        region: the task-space box the training goals came from.
        skill_name: the skill the data came from (checked when loading for a skill).
        n_via: via points of planned paths.
        warn_distance: task-space distance outside ``region`` beyond which queries warn
            (task units; ``0`` warns for any goal outside the region).
        metadata: JSON-ready provenance (graph, model selection, settings).
        skill: the skill to bind (see :meth:`bind`).
        chart: a fitted :class:`~drake_manifold.learning.chart.SensitivityChart` on the
            training poses (``D`` joints, ``d`` task axes); bound to a skill, its chart
            geodesic is the default planner (:attr:`default_planner`).

    The planners are built and warmed (one plan) when the manifold is built or bound, so
    that the first call costs what the others do.
    """

    def __init__(
        self,
        model: TangentSpaceModel,
        support_q: np.ndarray,
        support_x: np.ndarray,
        region: TaskRegion,
        skill_name: str,
        n_via: int = 30,
        warn_distance: float = 0.0,
        metadata: dict | None = None,
        skill: Skill | None = None,
        chart: SensitivityChart | None = None,
    ):
        self.model = model
        self.support_q = as_array(support_q, "support_q", (None, None))
        self.support_x = as_array(support_x, "support_x", (len(self.support_q), None))
        self.region = region
        self.skill_name = skill_name
        self.n_via = int(n_via)
        self.warn_distance = float(warn_distance)
        if not np.isfinite(self.warn_distance) or self.warn_distance < 0:
            raise InputError(f"warn_distance must be a finite number >= 0, got {warn_distance!r}")
        self.metadata = dict(metadata or {})
        self.chart = _checked_chart(chart, self.joint_dim, self.task_dim)
        self._planners: dict[tuple[str, int], GeodesicPlanner | ChartGeodesicPlanner] = {}
        self._tree = cKDTree(self.support_q)
        self._support_sq = np.einsum("ij,ij->i", self.support_q, self.support_q)
        self._support_t2 = np.ascontiguousarray(-2.0 * self.support_q.T)  # (D, N)
        self._off_threshold: float | None = None
        self._support_spacing = float(np.median(self._tree.query(self.support_q, k=2)[0][:, 1]))
        self.skill: Skill | None = None
        self._crease_warned = False
        self._crease_columns: list[int] | None = None  # set by bind
        #: The bound skill's inequalities, in its margins' order (none without margins).
        self._inequality_names: list[str] = []
        if skill is not None:
            self.bind(skill)
        else:
            self.planner_for()

    @property
    def planner(self) -> GeodesicPlanner | ChartGeodesicPlanner:
        """The default planner itself (:meth:`planner_for`)."""
        return self.planner_for()

    def bind(self, skill: Skill) -> SkillManifold:
        """Bind the skill whose manifold this is (same name and dimensions); returns self."""
        if skill.name != self.skill_name:
            raise InputError(f"a manifold of skill {self.skill_name!r} cannot bind {skill.name!r}")
        if (skill.joint_dim, skill.task_dim) != (self.joint_dim, self.task_dim):
            raise InputError(
                f"{skill.name}: the skill has D={skill.joint_dim}, d={skill.task_dim}; the "
                f"manifold D={self.joint_dim}, d={self.task_dim}"
            )
        self.skill = skill
        self._inequality_names = (
            all_inequality_names(skill, self.support_q[0])
            if callable(getattr(skill, "constraint_margins", None))
            else []
        )
        self._crease_columns = self._crease_check_columns()
        if self.chart is not None:
            # The chart's pose-to-pose plans need the skill's own (batched) task map.
            self.chart.task_map = skill.task_map
            self._planners = {k: v for k, v in self._planners.items() if k[0] != CHART_PLANNER}
        for name in self.planners:
            self.planner_for(name)
        return self

    def _task_functions(self, task_map, task_jacobian) -> tuple[Callable, Callable]:
        if task_map is None and task_jacobian is None:
            if self.skill is None:
                raise InputError(
                    f"{self.skill_name}: this manifold is not bound to its skill; call "
                    "manifold.bind(skill) (or pass task_map and task_jacobian)"
                )
            return self.skill.task_map, self.skill.task_jacobian
        if task_map is None or task_jacobian is None:
            missing = "task_map" if task_map is None else "task_jacobian"
            raise InputError(
                f"{missing} must be a function of a pose (D,), got NoneType (pass both "
                "task_map and task_jacobian, or neither for the bound skill's)"
            )
        return task_map, task_jacobian

    @property
    def joint_dim(self) -> int:
        return self.support_q.shape[1]

    @property
    def task_dim(self) -> int:
        return self.support_x.shape[1]

    # --- where a query is -----------------------------------------------------------------
    def support_distance(self, q: np.ndarray) -> np.ndarray:
        """Joint-space distance (radians) of each pose (``(D,)`` or ``(N, D)``) to the nearest
        training pose."""
        q = as_array(q, "q", (self.joint_dim,), allow_batch=True)
        return self._tree.query(np.atleast_2d(q))[0].reshape(q.shape[:-1])

    def check_goal(self, x: np.ndarray) -> float:
        """Task-space distance of goal ``x`` to the region; warns when beyond ``warn_distance``."""
        x = as_array(x, "x", (self.task_dim,))
        distance = float(self.region.distance(x))
        if distance > self.warn_distance:
            warn_beyond_region(self.skill_name, x, distance, self.region)
        return distance

    def project(self, q: np.ndarray) -> np.ndarray:
        """The point of the learnt manifold nearest to each pose ``(D,)`` or ``(N, D)``.

        Flows from the nearest training pose along the learnt tangent spaces towards ``q``
        (midpoint steps ``p += P_H(p + P_H(p) v / 2) v``, ``v = q - p``) until ``q - p`` is
        normal to the manifold: the foot of the perpendicular, found through the model only.
        """
        q = as_array(q, "q", (self.joint_dim,), allow_batch=True)
        target = np.atleast_2d(q)
        p = self.support_q[self._tree.query(target)[1]]
        for _ in range(_PROJECTION_STEPS):
            v = target - p
            p = p + self._tangent_part(p + 0.5 * self._tangent_part(p, v), v)
        return p.reshape(q.shape)

    def manifold_offset(self, q: np.ndarray) -> np.ndarray:
        """Distance (radians) of each pose from the learnt manifold: ``‖q - project(q)‖``."""
        q = as_array(q, "q", (self.joint_dim,), allow_batch=True)
        return np.linalg.norm(np.atleast_2d(q) - np.atleast_2d(self.project(q)), axis=1).reshape(
            q.shape[:-1]
        )

    @property
    def off_manifold_threshold(self) -> float:
        """The offset (rad) beyond which a pose warns: ``OFF_MANIFOLD_FACTOR`` times the
        largest offset of a training pose projected from its nearest other training pose
        (the model's own inconsistency at the data spacing), at least
        ``OFF_MANIFOLD_MIN_RAD``."""
        if self._off_threshold is None:
            other = self._tree.query(self.support_q, k=2)[1][:, 1]
            p, target = self.support_q[other], self.support_q
            for _ in range(_PROJECTION_STEPS):
                v = target - p
                p = p + self._tangent_part(p + 0.5 * self._tangent_part(p, v), v)
            loo = float(np.max(np.linalg.norm(target - p, axis=1)))
            self._off_threshold = max(OFF_MANIFOLD_MIN_RAD, OFF_MANIFOLD_FACTOR * loo)
        return self._off_threshold

    def _tangent_part(self, points: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``P_H(points) v`` row by row (orthogonal projection onto the tangent spaces)."""
        basis = np.linalg.qr(self.model.tangent_basis(points))[0]
        return np.einsum("nij,nj->ni", basis, np.einsum("nji,nj->ni", basis, v))

    def check_pose(self, q: np.ndarray, name: str) -> np.ndarray:
        """Validate a pose; warn when it lies off the learnt manifold (its own distance from
        the manifold, :meth:`manifold_offset`, beyond :attr:`off_manifold_threshold`) or far
        (≫ the data's spacing) from every demo."""
        q = as_array(q, name, (self.joint_dim,))
        offset = float(self.manifold_offset(q))
        if offset > self.off_manifold_threshold:
            warnings.warn(
                OutsideSupportWarning(
                    f"{self.skill_name}: {name} lies {offset:.3g} rad off the learnt manifold "
                    f"(warning beyond {self.off_manifold_threshold:.3g} rad): paths from it are "
                    "inaccurate; start from a pose on the manifold",
                    offset,
                ),
                stacklevel=3,
            )
        distance = float(self.support_distance(q))
        if distance > FAR_FROM_DEMOS * self._support_spacing:
            warn_far_from_demos(self.skill_name, name, distance, self._support_spacing)
        return q

    # --- planners -------------------------------------------------------------------------
    @property
    def planners(self) -> dict[str, str]:
        """``{name: what it is}`` of the planners this manifold can use now: ``"lsml"``
        always, ``"chart"`` with a sensitivity chart and a bound skill (its task map)."""
        names = {LSML_PLANNER: PLANNER_DESCRIPTIONS[LSML_PLANNER]}
        if self.chart is not None and self.skill is not None:
            names[CHART_PLANNER] = PLANNER_DESCRIPTIONS[CHART_PLANNER]
        return names

    @property
    def default_planner(self) -> str:
        """The planner :meth:`plan`, :meth:`reach` and :meth:`plan_to_goal` use unless told:
        ``"chart"`` (the chart geodesic) when there is a chart and the skill is bound, else
        ``"lsml"`` (the LSML geodesic). docs/DESIGN.md §14."""
        return CHART_PLANNER if CHART_PLANNER in self.planners else LSML_PLANNER

    def planner_for(self, name: str | None = None, n_via: int | None = None):
        """The planner ``name`` (default :attr:`default_planner`) with ``n_via`` via points
        (default the manifold's): a :class:`GeodesicPlanner` or a
        :class:`ChartGeodesicPlanner`, built and warmed once (a first plan pays for cached
        patterns and lazily formed weights; the warm-up plan does instead)."""
        name = self.default_planner if name is None else name
        n_via = self.n_via if n_via is None else int(n_via)
        cached = self._planners.get((name, n_via))
        if cached is not None:  # plan's hot path: a planner is only cached once valid
            return cached
        if name not in self.planners:
            raise InputError(
                f"{self.skill_name}: no planner {name!r} on this manifold (it has "
                f"{', '.join(map(repr, self.planners))}"
                + (
                    "; bind its skill for the chart geodesic)"
                    if name == CHART_PLANNER and self.chart is not None
                    else ")"
                )
            )
        key = (name, n_via)
        if key not in self._planners:
            if name == CHART_PLANNER:
                planner = ChartGeodesicPlanner(self.chart, n_via=n_via)
            else:
                planner = GeodesicPlanner(self.model, n_via=n_via)
            self._planners[key] = planner
            self._warm(planner)
            if name == LSML_PLANNER and self.skill is not None and self.chart is None:
                self.off_manifold_threshold  # noqa: B018 - formed now, not in a first plan
        return self._planners[key]

    def _warm(self, planner) -> None:
        """One plan between two training poses, so that the user's first call costs what the
        others do; its result is discarded (a failing warm-up leaves the failure to the
        user's own call, where it is reported with the user's poses)."""
        if len(self.support_q) < 2:
            return
        far = int(np.argmax(np.linalg.norm(self.support_q - self.support_q[0], axis=1)))
        try:
            planner.plan(self.support_q[0], self.support_q[far])
            if isinstance(planner, ChartGeodesicPlanner):
                # The Newton steps' second derivatives and the goal correction form their
                # weights on first use, which a smooth warm-up path may not reach.
                chart = planner.chart
                chart.chart_hessians(chart.chart_coordinates(self.support_x[:1]))
                chart.correct(self.support_x[:1])
        except DrakeManifoldError:
            pass

    def _chart_threshold(self) -> float:
        """The chart's off-surface offset (rad) beyond which a pose warns:
        ``OFF_MANIFOLD_FACTOR`` times the chart's held-out error, at least
        ``OFF_MANIFOLD_MIN_RAD``."""
        held_out = self.chart.held_out_rmse_ if self.chart is not None else None
        return max(OFF_MANIFOLD_MIN_RAD, OFF_MANIFOLD_FACTOR * float(held_out or 0.0))

    def _warn_poses(self, q: np.ndarray, names, offsets, threshold: float) -> None:
        """The two warnings of :meth:`check_pose` for poses ``q`` ``(k, D)`` with their
        offsets from the manifold ``(k,)`` (NaN: unknown, no warning)."""
        # |s - q|² = |s|² - 2 s·q + |q|², one small product: for the two ends of a path
        # this is several times cheaper than a tree query, and only compared with
        # 10× the data's spacing, so its rounding does not matter.
        nearest = q @ self._support_t2
        nearest += self._support_sq
        least = nearest.min(axis=1).tolist()
        for name, offset, pose, square in zip(names, offsets, q, least, strict=True):
            distance = max(square + float(pose @ pose), 0.0) ** 0.5
            if offset > threshold:
                warnings.warn(
                    OutsideSupportWarning(
                        f"{self.skill_name}: {name} lies {offset:.3g} rad off the learnt "
                        f"manifold (warning beyond {threshold:.3g} rad): paths from it are "
                        "inaccurate; start from a pose on the manifold",
                        float(offset),
                    ),
                    stacklevel=4,
                )
            if distance > 10.0 * self._support_spacing:
                warnings.warn(
                    OutsideSupportWarning(
                        f"{self.skill_name}: {name} is {distance:.3g} rad from the nearest "
                        f"training pose (data spacing {self._support_spacing:.3g} rad): far "
                        "outside the learnt manifold",
                        float(distance),
                    ),
                    stacklevel=4,
                )

    def _chart_offsets(self, q: np.ndarray) -> np.ndarray:
        """``(k,)`` distances (rad) of poses ``q`` ``(k, D)`` from the chart's surface: the
        part of ``q - q(z)`` normal to the chart's tangent at the chart pose of ``f(q)``."""
        chart = self.chart
        poses, tangents = chart.chart_poses(
            chart.chart_coordinates(chart.task_map(q)), jacobian=True
        )
        offset = (q - poses)[:, :, None]
        Tt = tangents.transpose(0, 2, 1)
        try:
            coeff = np.linalg.solve(Tt @ tangents, Tt @ offset)
        except np.linalg.LinAlgError:  # a tangent that lost rank: its least-squares part
            coeff = np.linalg.pinv(tangents) @ offset
        return np.linalg.norm((offset - tangents @ coeff)[..., 0], axis=1)

    def _offsets(self, q: np.ndarray) -> tuple[np.ndarray, float]:
        """``(offsets (k,), threshold)`` of poses ``q`` ``(k, D)`` for the planners' checks:
        with a bound chart, the distances from the chart's surface (one batched evaluation,
        the more accurate manifold; :meth:`_chart_threshold`), else :meth:`manifold_offset`
        against :attr:`off_manifold_threshold`."""
        if CHART_PLANNER in self.planners:
            return self._chart_offsets(q), self._chart_threshold()
        return self.manifold_offset(q), self.off_manifold_threshold

    # --- planning -------------------------------------------------------------------------
    def plan(
        self,
        q_start: np.ndarray,
        q_end: np.ndarray,
        planner: str | None = None,
        n_via: int | None = None,
        **kwargs,
    ) -> GeodesicResult | ChartGeodesicResult:
        """Geodesic between two poses (``(D,)`` each, radians) on the learnt manifold.

        ``planner``: a name of :attr:`planners` (default :attr:`default_planner`); ``n_via``:
        via points (default the manifold's). ``kwargs`` go to the LSML geodesic
        (``initial_path``); the chart geodesic takes none. Both ends are checked (one
        batched check; the chart geodesic measures their offsets while planning) and warn
        as :meth:`check_pose` does. Interior via points that violate one of the skill's
        inequalities are moved onto its face, their task values held (:meth:`feasible_path`).
        Returns the planner's result: ``path`` ``(n_via, D)``,
        ``length``, ``converged``, ``reason``, ``solve_time_s`` (the inner planner's time).
        """
        name = self.default_planner if planner is None else planner
        if kwargs:
            _check_kwargs(name, kwargs, _PLAN_KWARGS, "plan")
        inner = self.planner_for(name, n_via)
        if name == CHART_PLANNER:
            # The chart geodesic checks both poses itself, keeps them as its path's ends and
            # measures their offsets from the chart while planning.
            result = inner.plan(q_start, q_end)
            ends = result.path[[0, -1]]
            self._warn_poses(ends, ("q_start", "q_end"), result.end_offset, self._chart_threshold())
        else:
            ends = np.stack(
                [
                    as_array(q_start, "q_start", (self.joint_dim,)),
                    as_array(q_end, "q_end", (self.joint_dim,)),
                ]
            )
            self._warn_poses(ends, ("q_start", "q_end"), *self._offsets(ends))
            result = inner.plan(ends[0], ends[1], **kwargs)
        margins = self._interior_margins(result.path)
        self._warn_if_path_leaves_inequalities(margins)
        feasible = self.feasible_path(result.path, margins)
        if feasible is not result.path:
            result.path, result.length = feasible, path_length(feasible)
        return result

    def _interior_margins(self, path: np.ndarray) -> np.ndarray | None:
        """The margins ``(n - 2, m)`` of the bound skill's inequalities
        (``_inequality_names``) at the interior via points of ``path`` (one batched call);
        None for a skill without inequalities."""
        if not self._inequality_names:
            return None
        return margin_batch(self.skill, path[1:-1], self._inequality_names)

    def feasible_path(self, path: np.ndarray, margins: np.ndarray | None = None) -> np.ndarray:
        """``path`` ``(n, D)`` with every interior via point that violates one of the bound
        skill's inequalities moved onto its face, its task value held
        (:func:`~drake_manifold.planning.creases.faces.keep_constraints`; the ends are the
        caller's): a smooth model extrapolates past where an inequality starts to bind
        (docs/DESIGN.md §10.8). ``path`` itself when no point violates one by more than
        :data:`FEASIBILITY_TOL`. ``margins``:
        those of the interior points, if already computed (one batched call otherwise)."""
        if margins is None:
            margins = self._interior_margins(path)
        if margins is None or (margins >= -FEASIBILITY_TOL).all():
            return path
        return keep_constraints(self.skill, path, (), self._inequality_names)

    def feasible_pose(self, q: np.ndarray) -> np.ndarray:
        """Pose ``q`` ``(D,)`` moved onto the face of any of the bound skill's inequalities it
        violates, its task value held (:meth:`feasible_path`'s step for one pose)."""
        return self.feasible_path(np.stack([q, q, q]))[1]

    def _crease_check_columns(self) -> list[int] | None:
        """The columns of :meth:`_interior_margins` that :meth:`_warn_if_path_leaves_inequalities`
        reads: the inequalities active at some training demo of a manifold whose demos had
        more than one active set (``metadata["active_sets"]``); None for any other."""
        info = self.metadata.get("active_sets")
        if not isinstance(info, dict) or int(info.get("n_active_sets", 1)) < 2:
            return None
        names = sorted({name for active in info.get("active_sets", []) for name in active})
        columns = [self._inequality_names.index(n) for n in names if n in self._inequality_names]
        return columns or None

    def _warn_if_path_leaves_inequalities(self, margins: np.ndarray | None) -> None:
        """One :class:`~drake_manifold.skills.constraints.CreaseWarning` per manifold when a
        planned path's interior ``margins`` (:meth:`_interior_margins`) show it violates an
        inequality that is active at some training demo by more than
        :data:`PATH_VIOLATION_WARN` (:meth:`_crease_check_columns`): one smooth model does
        not follow an inequality that starts to bind along a path (docs/DESIGN.md §10.2)."""
        columns = self._crease_columns
        if self._crease_warned or margins is None or columns is None:
            return
        violation = float(max(0.0, -margins[:, columns].min(initial=0.0)))
        if violation > PATH_VIOLATION_WARN:
            self._crease_warned = True
            info = self.metadata["active_sets"]
            names = [self._inequality_names[c] for c in columns]
            warnings.warn(
                f"{self.skill_name}: a planned path violates the skill's inequalities "
                f"{names} by {violation:.3g} (its via points are moved back onto them, "
                "which is feasible but not optimal): this manifold was learnt across a crease "
                f"({info['n_active_sets']} active sets) and one smooth model does not follow "
                "it; learn one chart per active set (drake-manifold learn --creased, "
                "drake_manifold.learn_creased). Further paths of this manifold are not checked.",
                CreaseWarning,
                stacklevel=3,
            )

    def reach(
        self,
        q_start: np.ndarray,
        x_goal: np.ndarray,
        task_map: Callable[[np.ndarray], np.ndarray] | None = None,
        task_jacobian: Callable[[np.ndarray], np.ndarray] | None = None,
        planner: str | None = None,
        **kwargs,
    ) -> TaskGoalResult:
        """The pose on the manifold whose task value is ``x_goal``, without the optimiser.

        The LSML geodesic's (``planner="lsml"``) moves from ``q_start`` along the learnt
        tangent spaces (``kwargs``: ``n_substeps``, ``tol``, ``max_iter``); the chart's
        (the default with a chart) is the chart's pose for ``x_goal``, corrected along the
        chart until its task value is the goal, then moved onto the face of any of the
        skill's inequalities it violates (task value held). The task map and Jacobian default to the
        bound skill's; other task functions plan with the LSML geodesic (the chart knows
        only its skill's task map)."""
        return self._reach(q_start, x_goal, task_map, task_jacobian, planner, kwargs, True)

    def _reach(self, q_start, x_goal, task_map, task_jacobian, planner, kwargs, check_start):
        own = task_map is None and task_jacobian is None
        task_map, task_jacobian = self._task_functions(task_map, task_jacobian)
        for what, function in (("task_map", task_map), ("task_jacobian", task_jacobian)):
            if not callable(function):
                raise InputError(
                    f"{what} must be a function of a pose (D,), got {type(function).__name__}"
                )
        name = planner or (self.default_planner if own else LSML_PLANNER)
        _check_kwargs(name, kwargs, _REACH_KWARGS, "reach")
        q_start = as_array(q_start, "q_start", (self.joint_dim,))
        x_goal = as_array(x_goal, "x_goal", (self.task_dim,))
        self.check_goal(x_goal)
        if name == CHART_PLANNER:
            self.planner_for(name)  # refuses an unbound manifold
            if check_start:
                self._warn_poses(q_start[None], ("q_start",), *self._offsets(q_start[None]))
            return chart_reach(self.chart, q_start, x_goal, self.feasible_pose)
        if check_start:
            self._warn_poses(q_start[None], ("q_start",), *self._offsets(q_start[None]))
        return self.planner_for(LSML_PLANNER).reach_task_goal(
            q_start, x_goal, task_map, task_jacobian, **kwargs
        )

    def nearest_support_pose(self, x: np.ndarray) -> np.ndarray:
        """The training pose whose task value is nearest to ``x`` (a start for :meth:`reach`)."""
        x = as_array(x, "x", (self.task_dim,))
        return self.support_q[np.argmin(np.linalg.norm(self.support_x - x, axis=1))]

    def plan_to_goal(
        self,
        q_start: np.ndarray,
        x_goal: np.ndarray,
        task_map: Callable[[np.ndarray], np.ndarray] | None = None,
        task_jacobian: Callable[[np.ndarray], np.ndarray] | None = None,
        planner: str | None = None,
        n_via: int | None = None,
        **kwargs,
    ) -> tuple[GeodesicResult | ChartGeodesicResult, TaskGoalResult]:
        """Pose → task goal: :meth:`reach` the goal pose, then :meth:`plan` the geodesic to
        it, with the same planner (task map and Jacobian: the bound skill's unless given).
        ``kwargs``: :meth:`plan`'s and :meth:`reach`'s (``initial_path``; ``n_substeps``,
        ``tol``, ``max_iter``), each passed where it belongs. ``q_start`` is checked once."""
        own = task_map is None and task_jacobian is None
        name = planner or (self.default_planner if own else LSML_PLANNER)
        _check_kwargs(name, kwargs, _PLAN_KWARGS | _REACH_KWARGS, "plan_to_goal")
        reach_kwargs = {k: v for k, v in kwargs.items() if k in _REACH_KWARGS}
        goal = self._reach(q_start, x_goal, task_map, task_jacobian, name, reach_kwargs, False)
        if not goal.converged:
            raise InputError(
                f"{self.skill_name}: could not reach task goal {x_goal} along the manifold "
                f"(task error {goal.task_error:.3g})"
            )
        plan_kwargs = {k: v for k, v in kwargs.items() if k in _PLAN_KWARGS}
        return self.plan(q_start, goal.pose, name, n_via, **plan_kwargs), goal

    # --- files ----------------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> Path:
        """One ``.npz``: the model's state, the sensitivity chart's (if any), the support
        data and the settings (atomic)."""
        model_arrays, model_meta = self.model.to_arrays()
        arrays = {f"model/{k}": v for k, v in model_arrays.items()}
        arrays.update(support_q=self.support_q, support_x=self.support_x)
        chart_meta = None
        if self.chart is not None:
            chart_arrays, chart_meta = chart_to_arrays(self.chart)
            arrays.update({f"chart/{k}": v for k, v in chart_arrays.items()})
        meta = {
            "skill": self.skill_name,
            "n_via": self.n_via,
            "warn_distance": self.warn_distance,
            "region_lower": self.region.lower.tolist(),
            "region_upper": self.region.upper.tolist(),
            "model": model_meta,
            "chart": chart_meta,
            "metadata": self.metadata,
        }
        return save_npz(path, MANIFOLD_KIND, MANIFOLD_VERSION, arrays, meta)

    @classmethod
    def load(
        cls, path: str | os.PathLike, skill_name: str | None = None, skill: Skill | None = None
    ) -> SkillManifold:
        """Read a manifold; with ``skill_name`` (or ``skill``), refuse one learnt for another
        skill; with ``skill``, bind it. A file without a sensitivity chart (format 1, or a
        skill that gave no sensitivities) plans with the LSML geodesic; loaded with its
        skill, a format-1 file says so once (:class:`UserWarning`)."""
        if skill is not None:
            skill_name = skill.name
        arrays, meta = load_npz(path, MANIFOLD_KIND, MANIFOLD_VERSION)
        require_arrays(path, arrays, ["support_q", "support_x"])
        if skill_name is not None and meta.get("skill") != skill_name:
            raise DataFileError(
                f"{path}: a manifold of skill {meta.get('skill')!r}, expected {skill_name!r}"
            )
        model_arrays = {k[6:]: v for k, v in arrays.items() if k.startswith("model/")}
        chart_arrays = {k[6:]: v for k, v in arrays.items() if k.startswith("chart/")}
        try:
            model = TangentSpaceModel.from_arrays(model_arrays, meta["model"], source=str(path))
            chart = None
            if meta.get("chart") is not None:
                chart = chart_from_arrays(chart_arrays, meta["chart"], None, source=str(path))
            region = TaskRegion(np.array(meta["region_lower"]), np.array(meta["region_upper"]))
            manifold = cls(
                model,
                arrays["support_q"],
                arrays["support_x"],
                region,
                meta["skill"],
                n_via=meta["n_via"],
                warn_distance=meta["warn_distance"],
                metadata=meta.get("metadata"),
                chart=chart,
            )
        except (KeyError, InputError, ValueError) as exc:
            raise DataFileError(f"{path}: inconsistent manifold file ({exc})") from exc
        if skill is not None:
            try:
                manifold.bind(skill)
            except InputError as exc:
                raise DataFileError(f"{path}: {exc}") from exc
            if meta.get("format_version", 1) < 2:
                warnings.warn(
                    f"{path}: a manifold file of format {meta.get('format_version')} has no "
                    "sensitivity chart: it plans with the LSML geodesic (learn it again for "
                    "the chart geodesic)",
                    UserWarning,
                    stacklevel=2,
                )
        return manifold


def _checked_chart(chart, joint_dim: int, task_dim: int) -> SensitivityChart | None:
    """``chart`` if it is a fitted sensitivity chart of ``joint_dim`` joints and
    ``task_dim`` task axes (None passes); else :class:`InputError`."""
    if chart is None:
        return None
    if not isinstance(chart, SensitivityChart) or not hasattr(chart, "chart_"):
        raise InputError(f"chart must be a fitted SensitivityChart, got {type(chart).__name__}")
    if (chart.joint_dim, chart.task_dim_) != (joint_dim, task_dim):
        raise InputError(
            f"the chart has D={chart.joint_dim}, d={chart.task_dim_}; the manifold "
            f"D={joint_dim}, d={task_dim}"
        )
    return chart


def _check_kwargs(planner: str, kwargs: dict, accepted: frozenset, verb: str) -> None:
    """Refuse keyword arguments that ``planner``'s ``verb`` does not take (the chart
    geodesic takes none), naming them and what is accepted."""
    allowed = accepted if planner == LSML_PLANNER else frozenset()
    unknown = sorted(set(kwargs) - allowed)
    if unknown:
        takes = ", ".join(sorted(allowed)) if allowed else "no keyword arguments"
        raise InputError(
            f"{verb} with the {planner!r} planner takes {takes}; got {', '.join(unknown)}"
        )
