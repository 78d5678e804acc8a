"""Which planner each face of a creased manifold uses (its sensitivity chart's geodesic or
its LSML chart's, chosen by their errors against the optimiser at held-out task values),
and on which face each via point of a planned path lies (docs/DESIGN.md §10.13).

A face's sensitivity chart interpolates the optimal poses of that face's demos with the
optimiser's ``dq*/dx``; where the face's optimum bends sharply between demos (near a
singular configuration) it can lose to the face-projected LSML field. So each face is
checked at the midpoints of neighbouring demos on it: the optimiser solves each midpoint
(warm-started at the demo), and both planners reach that task value from the demo; the
one with the smaller RMSE plans on that face.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.spatial import cKDTree

from drake_manifold.errors import InputError, UnreachableGoalError
from drake_manifold.learning.chart import SensitivityChart
from drake_manifold.planning.chart_geodesic import chart_reach
from drake_manifold.skills.constraints import ActiveSet, margin_batch, pose_active_sets

__all__ = [
    "CREASED_LSML_PLANNER",
    "CREASED_PLANNER",
    "PLANNER_DESCRIPTIONS",
    "check_face_charts",
    "checked_planner",
    "face_planner_checks",
    "on_optimal_faces",
]

#: The default planner of a creased manifold: chart geodesics on the faces with a
#: sensitivity chart, LSML geodesics on the others.
CREASED_PLANNER = "creased"
#: The paper's tangent fields on every face.
CREASED_LSML_PLANNER = "creased-lsml"
#: What each planner of a creased manifold is.
PLANNER_DESCRIPTIONS = {
    CREASED_PLANNER: "chart geodesics on each active set's sensitivity chart (LSML geodesics "
    "where a set has none), joined at exact crease points, the via points on a face where "
    "inequalities bind moved to its optimum (Newton steps on its optimality conditions)",
    CREASED_LSML_PLANNER: "LSML geodesics in each active set's tangent chart, joined at exact "
    "crease points",
}


def checked_planner(name: str) -> str:
    """``name`` when it is a creased planner's; :class:`InputError` otherwise."""
    if name not in PLANNER_DESCRIPTIONS:
        raise InputError(
            f"unknown creased planner {name!r}; the planners are {sorted(PLANNER_DESCRIPTIONS)}"
        )
    return name


def check_face_charts(face_charts, charts: dict, joint_dim: int, task_dim: int) -> dict:
    """``face_charts`` (None: none) after checking that each is a fitted
    :class:`SensitivityChart` of ``joint_dim`` joints and ``task_dim`` task axes, bound to
    a task map, on an active set that has a tangent chart; raises :class:`InputError`."""
    out = dict(face_charts or {})
    for active, chart in out.items():
        if active not in charts:
            raise InputError(
                f"a sensitivity chart for active set {list(active)}, which has no chart"
            )
        if not isinstance(chart, SensitivityChart) or not hasattr(chart, "chart_"):
            raise InputError(
                f"the face chart of {list(active)} must be a fitted SensitivityChart, got "
                f"{type(chart).__name__}"
            )
        if (chart.joint_dim, chart.task_dim_) != (joint_dim, task_dim) or chart.task_map is None:
            raise InputError(
                f"the face chart of {list(active)} must map the skill's {joint_dim} joints to "
                f"its {task_dim} task axes and be bound to its task map"
            )
    return out


def face_planner_checks(manifold, active: ActiveSet, checks: int = 20, seed=0) -> dict:
    """Both planners of ``manifold`` (a :class:`~drake_manifold.planning.creases.manifold.
    CreasedManifold` with a sensitivity chart on ``active``) against the optimiser at up
    to ``checks`` midpoints of neighbouring demos of that face whose optimum stays on it.
    Returns ``{"checks", "chart_rmse_rad", "lsml_rmse_rad", "chart_failed",
    "lsml_failed", "planner"}``: RMSE per joint (radians) over the poses each planner
    reached, the reaches that did not converge, and ``planner`` ``"chart"`` when the
    chart failed no more often and its RMSE is the smaller, else ``"lsml"`` (also when no
    midpoint could be checked)."""
    skill = manifold.skill
    member = np.flatnonzero(manifold.labels == manifold.active_sets.index(active))
    X, Q = manifold.support_x[member], manifold.support_q[member]
    order = np.random.default_rng(seed).permutation(len(member))
    nearest = cKDTree(X).query(X, k=2)[1][:, 1] if len(member) > 1 else np.zeros(1, int)
    face = manifold.face_charts[active]
    lsml = manifold.with_planner(CREASED_LSML_PLANNER)
    # The chart's own reach (no LSML fallback, which the manifold's reach would take).
    planners = {
        "chart": lambda q, x: chart_reach(face, q, x),
        "lsml": lsml.reach_task_goal,
    }
    errors: dict[str, list[np.ndarray]] = {name: [] for name in planners}
    failed = dict.fromkeys(planners, 0)
    done = 0
    for i in order[: 4 * checks]:
        if done >= checks:
            break
        x_mid = 0.5 * (X[i] + X[nearest[i]])
        try:
            truth = skill.solve(x_mid, Q[i])
        except UnreachableGoalError:
            continue
        if not truth.success or tuple(pose_active_sets(skill, truth.q[None])[0]) != active:
            continue
        done += 1
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for name, reach in planners.items():
                reached = reach(Q[i], x_mid)
                if reached.converged:
                    errors[name].append(reached.pose - truth.q)
                else:
                    failed[name] += 1
    rmse = {
        name: float(np.sqrt(np.mean(np.square(e)))) if e else None for name, e in errors.items()
    }
    wins = (
        done > 0
        and rmse["chart"] is not None
        and failed["chart"] <= failed["lsml"]
        and (rmse["lsml"] is None or rmse["chart"] < rmse["lsml"])
    )
    return {
        "checks": done,
        "chart_rmse_rad": rmse["chart"],
        "lsml_rmse_rad": rmse["lsml"],
        "chart_failed": failed["chart"],
        "lsml_failed": failed["lsml"],
        "planner": "chart" if wins else "lsml",
    }


def on_optimal_faces(
    manifold, path: np.ndarray, planned: list, unprojected: np.ndarray | None = None
) -> np.ndarray:
    """``path`` ``(n, D)`` of ``manifold`` (a :class:`~drake_manifold.planning.creases.manifold.
    CreasedManifold`) with each interior via point moved to the face its optimum
    lies on: the first face (fewest active inequalities first) whose sensitivity
    chart's pose at the point's task value violates none of the other inequalities by
    more than the skill's ``active_tol``, then kept on that face. ``planned``: the
    active set each interior point was planned on (None: a crease point, kept), whose
    own pose stands for its chart's; ``unprojected`` ``(n, D)``: the same path before its
    pieces were kept on their faces (default ``path``), whose margins decide whether that
    pose is feasible (a point the projection moved onto another inequality was not). A
    piece's geodesic bends in task space, so it can cross the switching surface away from
    the crease point found on the straight task line; its via points there lie on the other
    face (docs/DESIGN.md §10.13).
    Unchanged with fewer than two face charts in use; a point no face accepts keeps
    its planned pose."""
    faces = manifold.charted_faces()
    if len(faces) < 2 or len(path) <= 2:
        return path
    out = path.copy()
    inner = out[1:-1]  # a view: rows written here are the path's
    names = manifold.inequality_names
    planned_poses = inner if unprojected is None else np.asarray(unprojected)[1:-1]
    planned_margins = margin_batch(manifold.skill, planned_poses, names)
    planned = list(planned)  # this function's record of each point's face; the caller's stays
    open_rows = np.array([p is not None for p in planned], dtype=bool)
    moved = np.zeros(len(inner), dtype=bool)
    X = None
    for face in faces:
        others = np.array([n not in face for n in names], dtype=bool)
        on_face = np.array([p == face for p in planned], dtype=bool)
        own, rest = np.flatnonzero(open_rows & on_face), np.flatnonzero(open_rows & ~on_face)
        ok_own = (planned_margins[own][:, others] >= -manifold.active_tol).all(axis=1)
        open_rows[own[ok_own]] = False
        if len(rest):
            if X is None:
                X = np.asarray(manifold.skill.task_map(inner), dtype=float)
            poses = manifold.face_charts[face].correct(X[rest])
            margins = margin_batch(manifold.skill, poses.q, names)[:, others]
            accepted = poses.converged & (margins >= -manifold.active_tol).all(axis=1)
            rows = rest[accepted]
            inner[rows] = poses.q[accepted]
            open_rows[rows], moved[rows] = False, True
            for row in rows:
                planned[row] = face
    for face in faces:
        rows = np.flatnonzero(moved & np.array([p == face for p in planned], dtype=bool))
        if len(rows):
            framed = np.vstack([out[:1], inner[rows], out[-1:]])
            inner[rows] = manifold.keep_constraints(framed, face)[1:-1]
    return out
