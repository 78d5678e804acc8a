"""The pose-model base that the learnt models and the baselines share.

A :class:`PoseModel` is learnt from a :class:`~drake_manifold.skills.demos.DemoSet` with
``fit(demos)`` (which returns ``self``; learnt attributes end in ``_``) and answers two kinds
of query, the same the manifold answers:

- **task goals** (:meth:`PoseModel.plan_goals`, ``(n, d) -> (n, D)``): a pose for each goal;
- **pose to pose** (:meth:`PoseModel.plan_path`, ``q_start, q_end -> (n_via, D)``): a path
  between two optimal poses, by default along the straight task-space line between their
  task values with the end-point errors faded out (:func:`fade_endpoints`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable

import numpy as np

from drake_manifold.errors import InputError
from drake_manifold.skills.demos import DemoSet

__all__ = ["PoseModel", "check_fitted", "fade_endpoints", "learnt_tangent_map"]


def fade_endpoints(path: np.ndarray, q_start: np.ndarray, q_end: np.ndarray) -> np.ndarray:
    """``path`` ``(n, D)`` moved so that it starts at ``q_start`` and ends at ``q_end``: the
    end-point offsets are blended out linearly along the via points."""
    t = np.linspace(0.0, 1.0, len(path))[:, None]
    return path + (1.0 - t) * (q_start - path[0]) + t * (q_end - path[-1])


def learnt_tangent_map(
    model, task_jacobian: Callable[[np.ndarray], np.ndarray]
) -> Callable[[np.ndarray], np.ndarray]:
    """``Q (N, D) -> G (N, D, d)``, ``G = H (J H)⁻¹``: the joint change per unit task change
    along a learnt tangent model ``model`` (``tangent_basis`` ``(N, D) -> (N, D, d)``), with
    ``task_jacobian`` ``(D,) -> (d, D)`` the skill's."""

    def tangent_map(Q: np.ndarray) -> np.ndarray:
        H = model.tangent_basis(Q)
        J = np.array([task_jacobian(q) for q in Q])
        return H @ np.linalg.inv(J @ H)

    return tangent_map


def check_fitted(estimator, attribute: str) -> None:
    if not hasattr(estimator, attribute):
        raise InputError(f"{type(estimator).__name__} is not fitted: call fit(demos) first")


class PoseModel(ABC):
    """A model of the skill learnt from demos, queried like the manifold (the base of the
    sensitivity chart and of every baseline).

    Subclasses set ``name`` and ``answers`` (``{"goals", "poses"}`` or ``{"poses"}``).
    ``task_map`` ``(N, D) -> (N, d)`` is the skill's task map; the goal models need it for
    pose-to-pose queries.
    """

    name: str = "baseline"
    answers: frozenset[str] = frozenset({"goals", "poses"})
    #: Whether the baseline is learnt from the demos (the accuracy bars compare with these).
    learnt: bool = True

    def __init__(self, task_map: Callable[[np.ndarray], np.ndarray] | None = None):
        self.task_map = task_map

    @abstractmethod
    def fit(self, demos: DemoSet) -> PoseModel:
        """Learn from ``demos``; returns ``self``."""

    def plan_goals(self, goals: np.ndarray) -> np.ndarray:
        """Poses ``(n, D)`` (radians) for task goals ``goals`` ``(n, d)``."""
        raise InputError(f"{self.name} answers pose-to-pose queries only")

    def pose_for(self, x: np.ndarray) -> np.ndarray:
        """The pose ``(D,)`` for one task goal ``x`` ``(d,)``."""
        return self.plan_goals(np.asarray(x, dtype=float)[None])[0]

    def plan_path(self, q_start: np.ndarray, q_end: np.ndarray, n_via: int) -> np.ndarray:
        """A path ``(n_via, D)`` from ``q_start`` to ``q_end`` (both ``(D,)``, radians).

        Goal models: their poses along the straight task line between the end poses' task
        values, end-point errors faded out (:func:`fade_endpoints`)."""
        if self.task_map is None:
            raise InputError(f"{self.name} needs the skill's task_map for pose-to-pose queries")
        if n_via < 2:
            raise InputError(f"n_via must be >= 2, got {n_via}")
        x0, x1 = self.task_map(np.stack([q_start, q_end]))
        t = np.linspace(0.0, 1.0, n_via)[:, None]
        return fade_endpoints(self.plan_goals((1.0 - t) * x0 + t * x1), q_start, q_end)
