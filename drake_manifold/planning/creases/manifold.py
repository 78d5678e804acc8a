"""Creased skill manifolds: one tangent chart per active set, joined at exact crease points.

Where the active inequality constraints of a skill's optima change across the task region,
the manifold of optimal poses is continuous but its tangent jumps: a *crease*. One smooth
tangent model fitted across it is wrong on both sides (docs/DESIGN.md §10). This module
plans on a piecewise manifold, one LSML chart per active set (:class:`CreasedManifold`): a
path is planned in every chart it passes through and the pieces join at exact crease points
(:func:`~drake_manifold.planning.creases.faces.crease_point`), every via point kept on its
active face. Where a face also has a sensitivity chart (its demos' poses and the optimiser's
``dq*/dx`` there, :class:`~drake_manifold.learning.chart.SensitivityChart`), its pieces are
chart geodesics (:class:`~drake_manifold.planning.chart_geodesic.ChartGeodesicPlanner`): the
default planner, ``"creased"``; ``"creased-lsml"`` plans every piece on the LSML charts.
:func:`~drake_manifold.planning.creases.learn.learn_creased_manifold` learns one from demos.

The skill's constraint facts (margins, active sets, KKT multipliers, the diagnosis of a demo
set) are in :mod:`drake_manifold.skills.constraints`; crease points, face projection and the
face's tangent field in :mod:`drake_manifold.planning.creases.faces`.

A skill used here provides ``task_map``, ``task_jacobian``, ``constraint_margins(q) ->
dict[str, float]`` (``>= 0`` feasible; without it the joint limits ``joint_lower``/
``joint_upper`` are the inequalities) and, for crease points, ``cost_gradient(q) -> (D,)``.
"""

from __future__ import annotations

import contextlib
import copy
import math
import os
import time
import warnings
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import numpy as np

from drake_manifold.errors import DataFileError, DrakeManifoldError, InputError, as_array
from drake_manifold.io.files import save_npz
from drake_manifold.learning.chart import SensitivityChart
from drake_manifold.planning._path_ops import resample, share_via_points, unit_samples
from drake_manifold.planning.chart_geodesic import ChartGeodesicPlanner, chart_reach
from drake_manifold.planning.creases.crossings import line_crossings, missed_switch
from drake_manifold.planning.creases.ends import (
    EndChecks,
    checked_reach_options,
    reach_failure_reason,
)
from drake_manifold.planning.creases.face_charts import (
    CREASED_LSML_PLANNER,
    CREASED_PLANNER,
    PLANNER_DESCRIPTIONS,
    check_face_charts,
    checked_planner,
    on_optimal_faces,
)
from drake_manifold.planning.creases.faces import (
    CreasePoint,
    FaceTangentField,
    crease_point,
    face_start,
    keep_constraints,
)
from drake_manifold.planning.creases.files import (
    CREASED_KIND,
    CREASED_VERSION,
    creased_contents,
    creased_description,
    read_creased_parts,
)
from drake_manifold.planning.creases.joined import joined_pieces
from drake_manifold.planning.creases.optimality import (
    binding_faces,
    optimal_goal_pose,
    refine_on_planned_faces,
)
from drake_manifold.planning.creases.support import (
    CHART_MARGIN_TOL,
    FACE_SWITCH_BAND,
    DemoSupport,
    check_crease_band,
    on_interior_rows,
)
from drake_manifold.planning.geodesic import (
    GeodesicPlanner,
    GeodesicResult,
    TaskGoalResult,
    path_length,
)
from drake_manifold.skills.constraints import (
    ActiveSet,
    CreaseDiagnosis,
    active_set,
    active_tolerance,
    all_inequality_names,
    margin_batch,
)

__all__ = [
    "CREASED_KIND",
    "CREASED_LSML_PLANNER",
    "CREASED_PLANNER",
    "CREASED_VERSION",
    "CreasedGoalResult",
    "CreasedManifold",
    "CreasedPath",
    "REFINED_FACE_GEODESIC_TOL",
]

#: The LSML geodesic's Newton-step tolerance on a face whose via points are then moved to
#: its optimum: the LSML chart is 1e-4-2e-3 rad off there (docs/DESIGN.md §10.14).
REFINED_FACE_GEODESIC_TOL = 1e-6


@dataclass
class CreasedPath(GeodesicResult):
    """A path planned across creases (a :class:`GeodesicResult` with what it crossed).

    ``charts``: the active set of each piece in order; ``crossings``: the crease points
    joining them; ``reason`` (the base's field): why the plan did not converge (``""`` when
    it did).
    """

    charts: list[ActiveSet] = field(default_factory=list)
    crossings: list[CreasePoint] = field(default_factory=list)


@dataclass
class CreasedGoalResult(TaskGoalResult):
    """A task-goal pose found across creases; ``reason`` says why it failed, if it did."""

    charts: list[ActiveSet] = field(default_factory=list)
    crossings: list[CreasePoint] = field(default_factory=list)
    reason: str | None = None


class CreasedManifold:
    """One tangent chart per active set, joined along the switching surfaces.

    Args:
        skill: the skill (margins, task map and Jacobian, cost gradient).
        charts: active set -> fitted tangent model of that set's demos.
        support_q, support_x: ``(N, D)`` / ``(N, d)`` the training demos.
        labels: ``(N,)`` active set of each demo, as an index into ``active_sets``.
        active_sets: the distinct active sets of the demos.
        n_via: via points of a planned path (all pieces together).
        diagnosis: the :class:`CreaseDiagnosis` of the training demos.
        face_charts: active set -> fitted
            :class:`~drake_manifold.learning.chart.SensitivityChart` of that set's demos
            (bound to the skill's task map), for the sets that have one.
        planner: :data:`CREASED_PLANNER` (default) or :data:`CREASED_LSML_PLANNER`
            (:meth:`with_planner`).
        crease_band: width, in median demo spacings, of the band beside a crease (from the
            other faces' demos) whose via points a piece planned on a sensitivity chart moves
            onto its face and to the face's optimum, as it does those beyond its own face's
            demos; the others keep the chart's poses (within :data:`CHART_MARGIN_TOL` of the
            inequalities): faster, less accurate by the chart's error. Default ``inf``: every
            via point, as on a face planned on its LSML chart (docs/DESIGN.md §10.15).

    A query line through the task space is split where the nearest demos' active set
    changes; each switch is then solved exactly (:func:`crease_point`) and the path
    planned piece by piece: with a face's sensitivity chart its chart geodesic, otherwise
    the geodesic planner of its tangent chart. A skill with one active set has one chart,
    and planning is exactly that chart's planner's.
    """

    #: Samples of a task-space query line classified by the nearest demo.
    line_samples = 48

    def __init__(
        self,
        skill,
        charts: dict[ActiveSet, object],
        support_q: np.ndarray,
        support_x: np.ndarray,
        labels: np.ndarray,
        active_sets: list[ActiveSet],
        n_via: int = 30,
        diagnosis: CreaseDiagnosis | None = None,
        metadata: dict | None = None,
        face_charts: dict[ActiveSet, SensitivityChart] | None = None,
        planner: str = CREASED_PLANNER,
        crease_band: float = math.inf,
    ):
        if not charts:
            raise InputError("a creased manifold needs at least one chart")
        self.skill = skill
        self.charts = dict(charts)
        self.support_q = as_array(support_q, "support_q", (None, None))
        self.support_x = as_array(support_x, "support_x", (len(self.support_q), None))
        self.labels = np.asarray(labels, dtype=int).reshape(len(self.support_q))
        self.active_sets = [tuple(s) for s in active_sets]
        self.n_via = int(n_via)
        self.diagnosis = diagnosis
        self.metadata = dict(metadata or {})
        self.face_charts = check_face_charts(
            face_charts, self.charts, self.support_q.shape[1], self.support_x.shape[1]
        )
        self.planner_name = checked_planner(planner)
        self._support = DemoSupport(self.support_x, self.labels, len(self.active_sets))
        self.crease_band = crease_band
        self._planners: dict[tuple[ActiveSet, int, bool], GeodesicPlanner] = {}
        self._chart_planners: dict[tuple[ActiveSet, int], ChartGeodesicPlanner] = {}
        self._fields: dict[ActiveSet, object] = {}
        #: Pinned planners of multi-piece paths, by charts and via points per piece.
        self._joined: dict[tuple, object] = {}
        #: Every inequality of the skill, in its margins' order.
        self.inequality_names = all_inequality_names(skill, self.support_q[0])
        #: A margin at or below this is active: the skill's ``active_tol``.
        self.active_tol = active_tolerance(skill)
        # The default planner refines face points (:meth:`_refined`) given a cost gradient.
        self._refines = callable(getattr(skill, "cost_gradient", None))
        self._ends = EndChecks(self, self.support_q)

    @property
    def crease_band(self) -> float:
        """Width, in median demo spacings, of the band beside a crease whose via points a
        sensitivity chart's piece moves to its face's optimum (``inf``, the default: every
        one; see the constructor). Settable; raises :class:`InputError` below 0 or NaN."""
        return self._crease_band

    @crease_band.setter
    def crease_band(self, band: float) -> None:
        self._crease_band = check_crease_band(band)

    @property
    def default_planner(self) -> str:
        """The planner :meth:`plan` and :meth:`reach_task_goal` use (:meth:`with_planner`),
        named as :class:`~drake_manifold.planning.manifold.SkillManifold` names its own."""
        return self.planner_name

    @property
    def planners(self) -> dict[str, str]:
        """The planners by name, this manifold's own first, with what each is (the LSML one
        only when some face has a sensitivity chart or the skill has a cost gradient:
        otherwise the two are the same)."""
        both = self.face_charts or self._refines or self.planner_name == CREASED_LSML_PLANNER
        names = [CREASED_PLANNER, CREASED_LSML_PLANNER] if both else [CREASED_PLANNER]
        names.sort(key=lambda name: name != self.planner_name)
        return {name: PLANNER_DESCRIPTIONS[name] for name in names}

    def with_planner(self, name: str) -> CreasedManifold:
        """This manifold planning with the planner ``name`` (one of :attr:`planners`; itself
        when it already does; otherwise a copy sharing its charts and caches)."""
        name = checked_planner(name)
        if name == self.planner_name:
            return self
        other = copy.copy(self)
        other.planner_name = name
        return other

    def drop_face_chart(self, chart: ActiveSet) -> None:
        """Plan ``chart``'s face on its LSML chart from now on (its sensitivity chart lost
        its checks, :func:`~drake_manifold.planning.creases.face_charts.face_planner_checks`)."""
        # New containers: copies (with_planner, with_n_via) keep theirs.
        self.face_charts = {k: v for k, v in self.face_charts.items() if k != chart}
        self._chart_planners = {k: v for k, v in self._chart_planners.items() if k[0] != chart}

    def face_chart(self, chart: ActiveSet) -> SensitivityChart | None:
        """The sensitivity chart this manifold's planner uses on ``chart``'s face (None: the
        LSML chart's geodesic plans there)."""
        if self.planner_name == CREASED_LSML_PLANNER:
            return None
        return self.face_charts.get(chart)

    def charted_faces(self) -> list[ActiveSet]:
        """The active sets whose faces this planner plans on their sensitivity charts,
        fewest active inequalities first."""
        return sorted((c for c in self.face_charts if self.face_chart(c) is not None), key=len)

    # --- what the generic tools read of a manifold -------------------------------------
    @property
    def skill_name(self) -> str:
        return self.skill.name

    @property
    def joint_dim(self) -> int:
        return int(self.support_q.shape[1])

    @property
    def task_dim(self) -> int:
        return int(self.support_x.shape[1])

    @property
    def region(self):
        """The skill's task region (what the figures draw)."""
        return self.skill.region

    @property
    def model(self) -> CreasedManifold:
        """The manifold as a tangent model (:meth:`tangent_basis`), for the tools that draw
        one model's tangent field."""
        return self

    def tangent_basis(self, Q: np.ndarray) -> np.ndarray:
        """``(N, D, d)`` tangent basis at every pose of ``Q`` (``(N, D)``): the field of
        the pose's own chart (:meth:`chart_field`), or, when its active set has none, of the
        chart of the nearest demo whose set has one."""
        Q = as_array(Q, "poses", (None, self.joint_dim))
        charts = self.pose_charts(Q)
        X = np.asarray(self.skill.task_map(Q), float).reshape(len(Q), -1)
        sets = [a for a in self.active_sets if self.has_chart(a)]
        usable = np.isin(self.labels, [self.active_sets.index(a) for a in sets])
        out = np.empty((len(Q), self.joint_dim, self.task_dim))
        for chart in set(charts):
            at = np.array([c == chart for c in charts])
            if self.has_chart(chart):
                out[at] = self.chart_field(chart).tangent_basis(Q[at])
                continue
            for i in np.flatnonzero(at):
                gap = np.linalg.norm(self.support_x[usable] - X[i], axis=1)
                own = self.active_sets[self.labels[usable][np.argmin(gap)]]
                out[i] = self.chart_field(own).tangent_basis(Q[i : i + 1])[0]
        return out

    def with_n_via(self, n_via: int) -> CreasedManifold:
        """This manifold planning paths of ``n_via`` via points (itself when it already
        does; otherwise a copy sharing its charts and its planners' caches)."""
        if int(n_via) == self.n_via:
            return self
        if int(n_via) < 3:
            raise InputError(f"n_via must be >= 3, got {n_via}")
        other = copy.copy(self)
        other.n_via = int(n_via)
        return other

    # --- where things are -------------------------------------------------------------
    def pose_chart(self, q: np.ndarray) -> ActiveSet:
        """The active set of pose ``q`` (``(D,)``) from the skill's margins."""
        return self.pose_charts(np.asarray(q, dtype=float)[None])[0]

    def pose_charts(self, Q: np.ndarray) -> list[ActiveSet]:
        """:meth:`pose_chart` of every pose of ``Q`` (``(N, D)``), in one margins call."""
        names = self.inequality_names
        rows = margin_batch(self.skill, Q, names).tolist()
        return [active_set(dict(zip(names, row)), self.active_tol) for row in rows]

    def keep_constraints(self, path: np.ndarray, chart: ActiveSet) -> np.ndarray:
        """:func:`keep_constraints` with this manifold's skill and inequality names."""
        return keep_constraints(self.skill, path, chart, self.inequality_names)

    def goal_chart(self, x: np.ndarray) -> ActiveSet:
        """The active set of the demo nearest to task goal ``x``."""
        return self.active_sets[self.labels[self._support.nearest(np.asarray(x, float))]]

    def chart_field(self, chart: ActiveSet):
        """The tangent field planned on in ``chart``: the learnt model, projected onto the
        chart's active face when it has active constraints (:class:`FaceTangentField`); on
        a face that fixes the pose at each task value, the face's own tangents (learnt or
        not: :meth:`has_chart`)."""
        if chart not in self._fields:
            model = self.charts.get(chart)
            if chart:
                q_ref = self._reference_pose(chart)
                model = FaceTangentField(model, self.skill, chart, q_ref, self.task_dim)
            self._fields[chart] = model
        return self._fields[chart]

    def has_chart(self, chart: ActiveSet) -> bool:
        """Whether paths can be planned in active set ``chart``: it has a learnt chart, or
        its face fixes the pose at each task value (``D - d`` inequalities bind), so that
        the face is the manifold there and its tangents need no demos (docs/DESIGN.md
        §10.6)."""
        return chart in self.charts or 0 < len(chart) == self.joint_dim - self.task_dim

    def _reference_pose(self, chart: ActiveSet) -> np.ndarray:
        """The demo nearest the mean of ``chart``'s demos, or of the demos binding the most
        of its inequalities (and no other) when none binds them all: where its face's
        tangent basis is taken."""
        shared = [len(a) if set(a) <= set(chart) else -1 for a in self.active_sets]
        member = self.support_q[np.asarray(shared)[self.labels] == max(shared)]
        return member[np.argmin(np.linalg.norm(member - member.mean(0), axis=1))]

    def planner(self, chart: ActiveSet, n_via: int) -> GeodesicPlanner:
        """The LSML geodesic planner of ``chart``'s tangent field with ``n_via`` via points,
        stopping at :data:`REFINED_FACE_GEODESIC_TOL` on a face whose via points
        :meth:`_refined` then moves to their optimum (binding inequalities that leave the
        pose freedom at a task value)."""
        refined = self._refines_face(chart)
        key = (chart, n_via, refined)
        if key not in self._planners:
            options = {"tol": REFINED_FACE_GEODESIC_TOL} if refined else {}
            field = self.chart_field(chart)
            self._planners[key] = GeodesicPlanner(field, n_via=n_via, **options)
        return self._planners[key]

    def chart_planner(self, chart: ActiveSet, n_via: int) -> ChartGeodesicPlanner:
        """The chart geodesic planner of ``chart``'s sensitivity chart with ``n_via`` via
        points; raises :class:`InputError` when the face has none."""
        key = (chart, n_via)
        if key not in self._chart_planners:
            face = self.face_charts.get(chart)
            if face is None:
                raise InputError(f"active set {list(chart)} has no sensitivity chart")
            self._chart_planners[key] = ChartGeodesicPlanner(face, n_via=n_via)
        return self._chart_planners[key]

    def _chart_sequence(self, x_a, x_b, first: ActiveSet, last: ActiveSet):
        """Charts met along the segment ``x_a -> x_b`` and the brackets ``(s_lo, s_hi)`` of
        each switch, from the nearest demos; the end charts are the given ones."""
        s = unit_samples(self.line_samples)
        idx = self._support.nearest(x_a[None] + s[:, None] * (x_b - x_a)[None])
        # Consecutive samples compared as label indices (the end charts, which may be no
        # demo's set, get their own), one comparison for the whole line.
        lab = self.labels[idx]
        lab[0] = self._set_index(first, -1)
        lab[-1] = self._set_index(last, -2 if last != first else lab[0])
        switches = (np.flatnonzero(lab[1:] != lab[:-1]) + 1).tolist()
        end = len(s) - 1
        charts = [first] + [last if k == end else self.active_sets[lab[k]] for k in switches]
        brackets = [(s[k - 1], s[k]) for k in switches]
        return charts, brackets

    def _set_index(self, active: ActiveSet, missing: int) -> int:
        """Index of ``active`` in :attr:`active_sets`, ``missing`` if it is none of them."""
        try:
            return self.active_sets.index(active)
        except ValueError:
            return missing

    def _missing_chart(self, charts) -> str | None:
        for c in charts:
            if not self.has_chart(c):
                return f"the path enters active set {list(c)}, for which no chart was learnt"
        return None

    # --- planning ---------------------------------------------------------------------
    def plan(self, q_start: np.ndarray, q_end: np.ndarray) -> CreasedPath:
        """Path ``(n_via, D)`` from ``q_start`` to ``q_end`` across any creases between them.

        Pieces are geodesics of each chart between consecutive crease points (via points
        shared in proportion to the pieces' joint-space chord lengths); every interior via
        point is projected onto its active face and, with the default planner, moved to the
        face's optimum; with a finite :attr:`crease_band`, those a sensitivity chart planned
        away from the creases keep its poses. Never raises on a planning failure:
        ``converged`` is False and ``reason`` says why.
        """
        t0 = time.perf_counter()
        skill = self.skill
        q_start = as_array(q_start, "q_start", (self.support_q.shape[1],))
        q_end = as_array(q_end, "q_end", (self.support_q.shape[1],))
        ends = np.stack([q_start, q_end])
        first, last = self._ends.charts(ends, ("q_start", "q_end"))
        x_a, x_b = np.asarray(skill.task_map(ends), float)
        charts, brackets = self._chart_sequence(x_a, x_b, first, last)
        reason = self._missing_chart(charts)
        crossings: list[CreasePoint] = []
        if reason is None:
            charts, crossings, reason = line_crossings(
                self.skill, self._support.nearest, self.support_q, x_a, x_b, charts, brackets,
                ends=ends,
            )  # fmt: skip
        if reason is not None:
            # No plan: the straight chord, its via points still moved onto the faces they
            # would violate, so that even a failed plan keeps the constraints.
            straight = self.keep_constraints(np.linspace(q_start, q_end, self.n_via), ())
            return CreasedPath(
                straight, path_length(straight), 0, False, float("nan"),
                time.perf_counter() - t0, reason, charts, crossings,
            )  # fmt: skip
        nodes = [q_start] + [c.q for c in crossings] + [q_end]
        counts = share_via_points([np.linalg.norm(b - a) for a, b in zip(nodes, nodes[1:])],
                                   self.n_via)  # fmt: skip
        if not any(self.face_chart(c) is not None for c in charts):
            joined = self._joined_pieces(charts, nodes, counts)
            if joined is not None:
                path = self._refined(joined[0])
                return CreasedPath(
                    path, path_length(path), joined[1], True, joined[2],
                    time.perf_counter() - t0, "", charts, crossings,
                )  # fmt: skip
        # Chart poses kept (a finite band) or the face check restricted (two face charts):
        # otherwise every via point takes every exact stage, as the planner always did.
        two_faces = len(self.charted_faces()) > 1
        selective = two_faces or math.isfinite(self.crease_band)
        pieces, raw, kept_rows, settled_rows = [], [], [], []
        residual, iterations, reason = float("nan"), 0, None
        for k, (chart, a, b, n) in enumerate(zip(charts, nodes, nodes[1:], counts)):
            piece, task_path = self._plan_piece(chart, a, b, n)
            iterations += piece.iterations
            residual = float(np.fmax(residual, piece.manifold_residual))
            if not piece.converged and reason is None:
                reason = f"piece {k} in chart {list(chart)} did not converge"
                reason += f" ({piece.reason})" if piece.reason else ""
            raw.append(piece.path)
            # A piece whose points the refinement holds on its face is not projected first.
            unprojected = self._refines_face(chart)
            if not selective:
                pieces.append(
                    piece.path if unprojected else self.keep_constraints(piece.path, chart)
                )
                continue
            kept, settled = self._piece_rows(chart, piece.path, task_path, two_faces)
            kept_rows += [kept, [False]]  # then the crease point ending the piece
            settled_rows += [settled, [False]]
            keep = partial(self.keep_constraints, chart=chart)
            rows = np.flatnonzero(~kept)
            pieces.append(piece.path if unprojected else on_interior_rows(piece.path, rows, keep))
        path = np.vstack([pieces[0]] + [p[1:] for p in pieces[1:]])
        planned_path = np.vstack([raw[0]] + [p[1:] for p in raw[1:]])
        # The chart of each interior via point's piece (None: a crease point, on both).
        planned: list[ActiveSet | None] = []
        for chart, piece in zip(charts, pieces):
            planned += [chart] * (len(piece) - 2) + [None]
        planned = planned[:-1]
        if not selective:
            path = self._refined(on_optimal_faces(self, path, planned, planned_path), planned)
        else:
            kept, settled = np.concatenate(kept_rows)[:-1], np.concatenate(settled_rows)[:-1]
            switching = np.flatnonzero(~kept & ~settled)
            moved = partial(
                self._on_optimal_faces, planned=planned, raw=planned_path, rows=switching
            )
            before, path = path, on_interior_rows(path, switching, moved)
            # A point moved to another face was projected onto it there.
            stays = ~np.any(path[1:-1] != before[1:-1], axis=1)
            planned = [p if still else None for p, still in zip(planned, stays)]
            rows = np.flatnonzero(~kept)
            refine = partial(self._refined, planned=[planned[i] for i in rows])
            path = on_interior_rows(path, rows, refine)
        return CreasedPath(
            path, path_length(path), iterations, reason is None, residual,
            time.perf_counter() - t0, reason or "", charts, crossings,
        )  # fmt: skip

    @property
    def _refining(self) -> bool:
        """Whether this planner moves face points to their optimum (:meth:`_refined`)."""
        return self.planner_name == CREASED_PLANNER and self._refines

    def _refines_face(self, chart: ActiveSet) -> bool:
        """Whether this planner moves the points of ``chart``'s face to its optimum (it binds
        an inequality and leaves the pose freedom); a piece there is not projected first,
        the refinement holds it on the face (docs/DESIGN.md §10.8)."""
        return self._refining and 0 < len(chart) < self.joint_dim - self.task_dim

    def _refined(self, path: np.ndarray, planned: list | None = None) -> np.ndarray:
        """``path`` with its interior via points on a face where inequalities bind moved to
        the face's optimum (:func:`~drake_manifold.planning.creases.optimality.
        refine_on_planned_faces`): the default planner's last step, for a skill with a
        cost gradient. A chart interpolates the optimum worst there (docs/DESIGN.md §10.14).
        ``planned``: per interior point, the face of a piece left unprojected
        (:meth:`_refines_face`), else None (the face is read from its margins)."""
        if not self._refining or self.joint_dim - self.task_dim <= 1:
            return path  # no face with an inequality leaves the pose freedom
        skill, names, d = self.skill, self.inequality_names, self.task_dim
        planned = planned if planned is not None else [None] * (len(path) - 2)
        late = np.array([p is not None and self._refines_face(p) for p in planned], bool)
        read = iter(binding_faces(skill, path[1:-1][~late], names, self.active_tol))
        faces = [p if deferred else next(read) for p, deferred in zip(planned, late)]
        charted = self.charted_faces()
        path, refined = refine_on_planned_faces(skill, path, faces, names, d, near_faces=charted)
        for face in {faces[i] for i in np.flatnonzero(late & ~refined)}:
            # Refused from its unprojected pose: projected, then refined as any other point.
            rows = np.flatnonzero(late & ~refined & [f == face for f in faces])
            path = on_interior_rows(path, rows, partial(self.keep_constraints, chart=face))
            path = on_interior_rows(path, rows, self._refined)
        return path

    def _piece_rows(self, chart: ActiveSet, piece: np.ndarray, task_path, two_faces: bool):
        """``(kept, settled)``, each ``(n - 2,)`` bool, of the interior via points of a
        ``piece`` ``(n, D)`` planned on ``chart``'s sensitivity chart (task values
        ``task_path`` ``(n, d)``; None: planned on its LSML chart, all False).

        ``settled`` (only with ``two_faces``, two face charts in use): among the face's demos
        and farther than :data:`FACE_SWITCH_BAND` spacings from every other face's
        (:meth:`DemoSupport.inside`), so their optimum is on this face and
        :func:`on_optimal_faces` need not look. ``kept``: the same with :attr:`crease_band`
        (none by default) and margins within :data:`CHART_MARGIN_TOL` of the face and of
        feasibility: they keep their chart poses (docs/DESIGN.md §10.15)."""
        none = np.zeros(len(piece) - 2, dtype=bool)
        if task_path is None or not len(none):
            return none, none
        index, X = self._set_index(chart, -1), task_path[1:-1]
        settled = self._support.inside(index, X, FACE_SWITCH_BAND) if two_faces else none
        kept = self._support.inside(index, X, self.crease_band)
        rows = np.flatnonzero(kept)
        if len(rows):
            margins = margin_batch(self.skill, piece[1:-1][rows], self.inequality_names)
            held = np.array([name in chart for name in self.inequality_names], dtype=bool)
            tol = CHART_MARGIN_TOL
            ok = (margins >= -tol).all(axis=1) & (np.abs(margins[:, held]) <= tol).all(axis=1)
            kept[rows[~ok]] = False
        return kept, settled

    def _on_optimal_faces(self, framed, planned, raw, rows) -> np.ndarray:
        """The interior via points ``rows`` of a planned path, ``framed`` by its ends, moved to
        the face their optimum lies on (:func:`on_optimal_faces`; ``planned`` the chart of
        every interior point, ``raw`` the path before its pieces were kept on their faces)."""
        unprojected = raw[np.concatenate([[0], rows + 1, [len(raw) - 1]])]
        return on_optimal_faces(self, framed, [planned[i] for i in rows], unprojected)

    def _plan_piece(self, chart: ActiveSet, a: np.ndarray, b: np.ndarray, n: int):
        """One piece ``(n, D)`` from ``a`` to ``b`` in ``chart``: ``(result, task_path)``, a
        :class:`GeodesicResult` (``manifold_residual`` NaN for a chart geodesic) and its
        task values ``(n, d)`` or None. The face's chart geodesic when it has a sensitivity
        chart and it converges (with its task values), otherwise the LSML geodesic of its
        tangent chart (None)."""
        if n == 2 or np.array_equal(a, b):
            chord = np.linspace(a, b, n)
            return GeodesicResult(chord, path_length(chord), 0, True, float("nan"), 0.0), None
        if self.face_chart(chart) is not None:
            result = self.chart_planner(chart, n).plan(a, b)
            if result.converged:
                return GeodesicResult(
                    result.path, result.length, result.iterations, True, float("nan"),
                    result.solve_time_s,
                ), result.task_path  # fmt: skip
        skill = self.skill
        # On a face, start from the chord's points moved onto the face (a straight chord
        # across a curved face can trap the Newton iteration): one minimum-norm step along
        # the margins' gradients (docs/DESIGN.md §10.6).
        start = face_start(skill, np.linspace(a, b, n), chart) if chart else None
        result = self.planner(chart, n).plan(a, b, initial_path=start)
        if result.converged:
            return result, None
        # Start again from the chart's own poses along the task line.
        walk = self.planner(chart, n).reach_task_goal(
            a, skill.task_map(b), skill.task_map, skill.task_jacobian, n_substeps=n
        )
        retry = self.planner(chart, n).plan(a, b, initial_path=np.vstack([walk.poses, b[None]]))
        if retry.converged:
            return retry, None
        if walk.converged:
            # No geodesic, but the walk itself lies on the chart: return it (resampled)
            # rather than a diverged iterate; still not converged.
            result.path = resample(np.vstack([walk.poses, b[None]]), n)
        return result, None

    def _joined_pieces(self, charts, nodes, counts):
        """The pieces solved as one pinned path, each projected onto its face, or None."""
        return joined_pieces(
            self.skill, self._joined, self.chart_field, self.keep_constraints, charts, nodes,
            counts,
        )  # fmt: skip

    def reach_task_goal(
        self,
        q_start: np.ndarray,
        x_goal: np.ndarray,
        task_map=None,
        task_jacobian=None,
        **kwargs,
    ) -> CreasedGoalResult:
        """The pose on the manifold with task value ``x_goal``, from ``q_start``, without the
        optimiser: jump to the exact crease points on the task line, then move along the
        last chart (its sensitivity chart corrected to the goal, or
        :meth:`GeodesicPlanner.reach_task_goal` on its LSML chart) and project onto its face.

        ``task_map``/``task_jacobian`` default to the skill's (same signature as the
        single-chart planner's); ``kwargs`` go to the last chart's reach.
        """
        t0 = time.perf_counter()
        skill = self.skill
        kwargs = checked_reach_options(kwargs)
        own = task_map in (None, skill.task_map) and task_jacobian in (None, skill.task_jacobian)
        task_map = task_map or skill.task_map
        task_jacobian = task_jacobian or skill.task_jacobian
        q_start = as_array(q_start, "q_start", (self.support_q.shape[1],))
        x_goal = as_array(x_goal, "x_goal", (self.support_x.shape[1],))
        x_a = np.asarray(task_map(q_start), float)
        self._ends.goal(x_goal)
        first = self._ends.charts(q_start[None], ("q_start",))[0]
        charts, brackets = self._chart_sequence(x_a, x_goal, first, self.goal_chart(x_goal))
        reason = self._missing_chart(charts)
        crossings: list[CreasePoint] = []
        if reason is None:
            charts, crossings, reason = line_crossings(
                self.skill, self._support.nearest, self.support_q, x_a, x_goal, charts,
                brackets, strict_end=False,
            )  # fmt: skip
        if reason is not None:
            err = float(np.linalg.norm(task_map(q_start) - x_goal))
            return CreasedGoalResult(
                q_start, err, 0, False, q_start[None], time.perf_counter() - t0,
                charts, crossings, reason,
            )  # fmt: skip
        q = crossings[-1].q if crossings else q_start
        chart = charts[-1]
        reach = (task_map, task_jacobian, own, kwargs)
        goal = self._reach_in(chart, q, x_goal, *reach)
        # The goal's chart was only guessed from the nearest demo: if the reached pose
        # violates a constraint of another chart, or has a negative multiplier, the line
        # crosses one more crease. Find it exactly and reach on from there.
        for _ in range(len(self.charts)):
            if not goal.converged:
                break
            missed = missed_switch(skill, goal.pose, chart, self.inequality_names, self.active_tol)
            if missed is None:
                break
            switching, common, s0 = missed
            x_from = np.asarray(task_map(q), float)
            q0 = self.support_q[self._support.nearest(x_from + s0 * (x_goal - x_from))]
            point = crease_point(skill, x_from, x_goal, common, switching, q0, s0)
            new_chart = tuple(sorted(set(chart) ^ {switching}))
            if not point.converged or not 0.0 <= point.s <= 1.0 or not self.has_chart(new_chart):
                break
            crossings.append(point)
            charts.append(new_chart)
            q, chart = point.q, new_chart
            goal = self._reach_in(chart, q, x_goal, *reach)
        pose = self._refined(self.keep_constraints(np.stack([q, goal.pose, goal.pose]), chart))[1]
        err = float(np.linalg.norm(task_map(pose) - x_goal))
        face = self.face_chart(chart) if own else None
        tol = kwargs.get("tol", 1e-10 if face is None else max(1e-10, face.goal_tolerance))
        off, landed = None, goal.converged
        if own and self._refines_face(chart):  # at its face's optimum, tracked there if need be
            names = self.inequality_names
            pose, err, off = optimal_goal_pose(skill, pose, err, q, x_goal, chart, names, tol)
            landed = off is None
        reason = None
        if not landed and not goal.converged:
            reason = reach_failure_reason(self, goal, chart, x_goal)
        elif not landed:  # far from the demos, and the optimum not tracked along the face
            reason = f"the goal pose is {off:.3g} off face {list(chart)}'s optimality conditions"
        elif err > tol:  # reached in its chart, then moved off the goal onto the face
            reason = f"the pose kept on face {list(chart)} is {err:.3g} from the goal"
        poses = np.vstack([q_start[None]] + [c.q[None] for c in crossings] + [goal.poses, pose])
        return CreasedGoalResult(
            pose, err, goal.iterations, bool(landed and err <= tol), poses,
            time.perf_counter() - t0, charts, crossings, reason,
        )  # fmt: skip

    def _reach_in(self, chart, q, x_goal, task_map, task_jacobian, own: bool, kwargs):
        """The pose with task value ``x_goal`` on ``chart``'s face from ``q``: the face's
        sensitivity chart corrected to the goal when it has one, the task functions are the
        skill's own (``own``; the chart knows only its skill's task map) and the correction
        converges; otherwise the LSML chart's :meth:`GeodesicPlanner.reach_task_goal`
        (``kwargs`` passed on)."""
        face = self.face_chart(chart) if own else None
        if face is not None:
            reached = chart_reach(face, q, x_goal)
            if reached.converged:
                return reached
        return self.planner(chart, self.n_via).reach_task_goal(
            q, x_goal, task_map, task_jacobian, **kwargs
        )

    def plan_to_goal(
        self, q_start: np.ndarray, x_goal: np.ndarray, **kwargs
    ) -> tuple[CreasedPath, CreasedGoalResult]:
        """Pose → task goal across creases: the goal pose on the manifold
        (:meth:`reach_task_goal`, ``kwargs`` passed on), then the path to it (:meth:`plan`).
        Raises :class:`InputError` naming why when the goal cannot be reached."""
        goal = self.reach_task_goal(q_start, x_goal, **kwargs)
        if not goal.converged:
            raise InputError(
                f"{self.skill_name}: could not reach task goal {np.asarray(x_goal).tolist()} "
                f"along the creased manifold (task error {goal.task_error:.3g}"
                + (f"; {goal.reason})" if goal.reason else ")")
            )
        return self.plan(np.asarray(q_start, float), goal.pose), goal

    # --- files ----------------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> Path:
        """One ``.npz`` (atomic, with a format version): every chart's model, the faces'
        sensitivity charts, the support demos with their active-set labels, the diagnosis
        and the metadata (:func:`~drake_manifold.planning.creases.files.creased_contents`).
        Charts must be :class:`~drake_manifold.learning.lsml.TangentSpaceModel` s (anything
        with ``to_arrays``)."""
        return save_npz(path, CREASED_KIND, CREASED_VERSION, *creased_contents(self))

    @classmethod
    def load(cls, path: str | os.PathLike, skill) -> CreasedManifold:
        """Read a file written by :meth:`save` and bind it to ``skill``; refuses a file
        learnt for another skill, or one whose active sets are not the skill's
        inequalities (:class:`~drake_manifold.errors.DataFileError`). A version-1 file has
        no sensitivity charts: every piece is planned on its LSML charts."""
        parts = read_creased_parts(path, skill)
        try:
            manifold = cls(skill, **parts)
        except (KeyError, TypeError, InputError, ValueError) as exc:
            raise DataFileError(f"{path}: inconsistent creased-manifold file ({exc})") from exc
        manifold.warm()
        return manifold

    def warm(self) -> None:
        """Plan once between two training poses (across a crease where the demos have one) and
        to the second's task value, so that the user's first call costs what the others do
        (a process's first plan loads the compiled kernels, about half a second); results,
        warnings and planning errors are left out. :meth:`load`, ``learn_creased`` call it."""
        labels, Q, X = self.labels, self.support_q, self.support_x
        other = np.flatnonzero(labels != labels[0])
        far = other if len(other) else np.arange(1, len(Q))
        if len(far):
            j = int(far[np.argmax(np.linalg.norm(X[far] - X[0], axis=1))])
            with warnings.catch_warnings(), contextlib.suppress(DrakeManifoldError):
                warnings.simplefilter("ignore")
                self.plan(Q[0], Q[j])
                self.plan_to_goal(Q[0], X[j])

    def describe(self) -> dict:
        """The manifold's charts, planner, face charts and diagnosis
        (:func:`~drake_manifold.planning.creases.files.creased_description`)."""
        return creased_description(self)
