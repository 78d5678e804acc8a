"""A learnt skill manifold: tangent model + the demo poses it was learnt from + its region.

:class:`SkillManifold` is what users plan with. It owns a geodesic planner on the learnt
tangent model and knows where its data are, so that it warns (with the distance) when a
query lies far outside the region of support instead of silently extrapolating.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from drake_manifold.errors import DataFileError, InputError, as_array
from drake_manifold.io.files import load_npz, require_arrays, save_npz
from drake_manifold.learning.lsml import TangentSpaceModel
from drake_manifold.planning.geodesic import GeodesicPlanner, GeodesicResult, TaskGoalResult
from drake_manifold.skills.skill import Skill, TaskRegion

MANIFOLD_KIND = "skill_manifold"
MANIFOLD_VERSION = 1
#: A pose warns as off the manifold when :meth:`SkillManifold.manifold_offset` exceeds
#: ``max(OFF_MANIFOLD_MIN_RAD, OFF_MANIFOLD_FACTOR * the model's own leave-one-out offset)``.
OFF_MANIFOLD_MIN_RAD = 0.01
OFF_MANIFOLD_FACTOR = 20.0
#: Midpoint steps of the tangent flow that projects a pose onto the manifold.
_PROJECTION_STEPS = 6


class OutsideSupportWarning(UserWarning):
    """A query lies outside the region the manifold was learnt from; carries the distance."""

    def __init__(self, message: str, distance: float):
        super().__init__(message)
        self.distance = distance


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
        self.planner = GeodesicPlanner(model, n_via=self.n_via)
        self._tree = cKDTree(self.support_q)
        self._off_threshold: float | None = None
        self._support_spacing = float(np.median(self._tree.query(self.support_q, k=2)[0][:, 1]))
        self.skill: Skill | None = None
        if skill is not None:
            self.bind(skill)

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
            warnings.warn(
                OutsideSupportWarning(
                    f"{self.skill_name}: goal {np.array2string(np.asarray(x), precision=4)} lies "
                    f"{distance:.4g} outside the learnt region of support "
                    f"[{self.region.lower} .. {self.region.upper}]; the plan extrapolates",
                    distance,
                ),
                stacklevel=3,
            )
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
        if distance > 10.0 * self._support_spacing:
            warnings.warn(
                OutsideSupportWarning(
                    f"{self.skill_name}: {name} is {distance:.3g} rad from the nearest training "
                    f"pose (data spacing {self._support_spacing:.3g} rad): far outside the "
                    "learnt manifold",
                    distance,
                ),
                stacklevel=3,
            )
        return q

    # --- planning -------------------------------------------------------------------------
    def plan(self, q_start: np.ndarray, q_end: np.ndarray, **kwargs) -> GeodesicResult:
        """Geodesic between two poses (``(D,)`` each) on the learnt manifold."""
        q_start = self.check_pose(q_start, "q_start")
        q_end = self.check_pose(q_end, "q_end")
        return self.planner.plan(q_start, q_end, **kwargs)

    def reach(
        self,
        q_start: np.ndarray,
        x_goal: np.ndarray,
        task_map: Callable[[np.ndarray], np.ndarray] | None = None,
        task_jacobian: Callable[[np.ndarray], np.ndarray] | None = None,
        **kwargs,
    ) -> TaskGoalResult:
        """The pose on the manifold whose task value is ``x_goal``, found from ``q_start``
        by moving along the manifold (no optimiser). The task map and Jacobian default to
        the bound skill's."""
        task_map, task_jacobian = self._task_functions(task_map, task_jacobian)
        for what, function in (("task_map", task_map), ("task_jacobian", task_jacobian)):
            if not callable(function):
                raise InputError(
                    f"{what} must be a function of a pose (D,), got {type(function).__name__}"
                )
        q_start = self.check_pose(q_start, "q_start")
        x_goal = as_array(x_goal, "x_goal", (self.task_dim,))
        self.check_goal(x_goal)
        return self.planner.reach_task_goal(q_start, x_goal, task_map, task_jacobian, **kwargs)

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
    ) -> tuple[GeodesicResult, TaskGoalResult]:
        """Pose → task goal: find the goal pose on the manifold, then the geodesic to it
        (task map and Jacobian: the bound skill's unless given)."""
        goal = self.reach(q_start, x_goal, task_map, task_jacobian)
        if not goal.converged:
            raise InputError(
                f"{self.skill_name}: could not reach task goal {x_goal} along the manifold "
                f"(task error {goal.task_error:.3g})"
            )
        return self.planner.plan(np.asarray(q_start, float), goal.pose), goal

    # --- files ----------------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> Path:
        """One ``.npz``: the model's state, the support data and the settings (atomic)."""
        model_arrays, model_meta = self.model.to_arrays()
        arrays = {f"model/{k}": v for k, v in model_arrays.items()}
        arrays.update(support_q=self.support_q, support_x=self.support_x)
        meta = {
            "skill": self.skill_name,
            "n_via": self.n_via,
            "warn_distance": self.warn_distance,
            "region_lower": self.region.lower.tolist(),
            "region_upper": self.region.upper.tolist(),
            "model": model_meta,
            "metadata": self.metadata,
        }
        return save_npz(path, MANIFOLD_KIND, MANIFOLD_VERSION, arrays, meta)

    @classmethod
    def load(
        cls, path: str | os.PathLike, skill_name: str | None = None, skill: Skill | None = None
    ) -> SkillManifold:
        """Read a manifold; with ``skill_name`` (or ``skill``), refuse one learnt for another
        skill; with ``skill``, bind it."""
        if skill is not None:
            skill_name = skill.name
        arrays, meta = load_npz(path, MANIFOLD_KIND, MANIFOLD_VERSION)
        require_arrays(path, arrays, ["support_q", "support_x"])
        if skill_name is not None and meta.get("skill") != skill_name:
            raise DataFileError(
                f"{path}: a manifold of skill {meta.get('skill')!r}, expected {skill_name!r}"
            )
        model_arrays = {k[6:]: v for k, v in arrays.items() if k.startswith("model/")}
        try:
            model = TangentSpaceModel.from_arrays(model_arrays, meta["model"], source=str(path))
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
            )
        except (KeyError, InputError, ValueError) as exc:
            raise DataFileError(f"{path}: inconsistent manifold file ({exc})") from exc
        if skill is not None:
            try:
                manifold.bind(skill)
            except InputError as exc:
                raise DataFileError(f"{path}: {exc}") from exc
        return manifold
