"""A :class:`~drake_manifold.planning.creases.manifold.CreasedManifold` as one ``.npz``: what
its ``save`` writes and its ``load`` reads."""

from __future__ import annotations

import os

import numpy as np

from drake_manifold.errors import DataFileError, InputError
from drake_manifold.io.files import load_npz, require_arrays
from drake_manifold.learning.chart import chart_from_arrays, chart_to_arrays
from drake_manifold.skills.constraints import CreaseDiagnosis, all_inequality_names

__all__ = [
    "CREASED_KIND",
    "CREASED_VERSION",
    "creased_contents",
    "creased_description",
    "read_creased_parts",
]

#: Kind and format version of a saved creased manifold (2: with the faces' sensitivity
#: charts; a version-1 file plans every piece on its LSML charts).
CREASED_KIND = "creased_manifold"
CREASED_VERSION = 2


def creased_contents(manifold) -> tuple[dict[str, np.ndarray], dict]:
    """``(arrays, meta)`` of ``manifold``: the support demos and their labels, each LSML
    chart's model under ``chart{k}/``, each face's sensitivity chart under ``face{k}/``,
    the diagnosis, and the JSON-ready meta. Raises :class:`InputError` for a chart that
    cannot be stored (no ``to_arrays``)."""
    arrays = {
        "support_q": manifold.support_q,
        "support_x": manifold.support_x,
        "labels": manifold.labels,
    }
    charts = []
    for k, (active, model) in enumerate(manifold.charts.items()):
        if not callable(getattr(model, "to_arrays", None)):
            raise InputError(
                f"chart {list(active)} is a {type(model).__name__}, which cannot be saved "
                "(no to_arrays); save needs TangentSpaceModel charts"
            )
        model_arrays, model_meta = model.to_arrays()
        arrays.update({f"chart{k}/{name}": v for name, v in model_arrays.items()})
        charts.append({"active_set": list(active), "model": model_meta})
    faces = []
    for k, (active, chart) in enumerate(manifold.face_charts.items()):
        chart_arrays, chart_meta = chart_to_arrays(chart)
        arrays.update({f"face{k}/{name}": v for name, v in chart_arrays.items()})
        faces.append({"active_set": list(active), "chart": chart_meta})
    if manifold.diagnosis is not None:
        arrays["switching_edges"] = manifold.diagnosis.switching_edges
        arrays["switch_points"] = manifold.diagnosis.switch_points
    meta = {
        "skill": getattr(manifold.skill, "name", None),
        "n_via": manifold.n_via,
        "active_sets": [list(a) for a in manifold.active_sets],
        "charts": charts,
        "face_charts": faces,
        "planner": manifold.planner_name,
        "has_diagnosis": manifold.diagnosis is not None,
        "metadata": manifold.metadata,
    }
    return arrays, meta


def read_creased_parts(path: str | os.PathLike, skill) -> dict:
    """The constructor's arguments (all but ``skill``) stored in ``path`` by
    :func:`creased_contents`, the face charts bound to ``skill``'s task map. Raises
    :class:`DataFileError` for a file of another kind, version or skill, an inconsistent
    one, or one whose active sets name inequalities the skill does not have."""
    from drake_manifold.learning.lsml import TangentSpaceModel

    arrays, meta = load_npz(path, CREASED_KIND, CREASED_VERSION)
    require_arrays(path, arrays, ["support_q", "support_x", "labels"])
    name = getattr(skill, "name", None)
    if meta.get("skill") != name:
        raise DataFileError(
            f"{path}: a creased manifold of skill {meta.get('skill')!r}, expected {name!r}"
        )
    dims = (np.shape(arrays["support_q"])[-1], np.shape(arrays["support_x"])[-1])
    own = (getattr(skill, "joint_dim", None), getattr(skill, "task_dim", None))
    if dims != own:
        raise DataFileError(
            f"{path}: a creased manifold of {dims[0]} joints and a {dims[1]}-D task, but skill "
            f"{name!r} has {own[0]} joints and a {own[1]}-D task: a skill of that name, not "
            "the one it was learnt for"
        )

    def entries(prefix: str) -> dict[str, np.ndarray]:
        return {n[len(prefix) :]: v for n, v in arrays.items() if n.startswith(prefix)}

    try:
        active_sets = [tuple(a) for a in meta["active_sets"]]
        _check_inequalities(path, active_sets, skill, arrays["support_q"][0])
        charts = {
            tuple(entry["active_set"]): TangentSpaceModel.from_arrays(
                entries(f"chart{k}/"), entry["model"], source=str(path)
            )
            for k, entry in enumerate(meta["charts"])
        }
        face_charts = {
            tuple(entry["active_set"]): chart_from_arrays(
                entries(f"face{k}/"), entry["chart"], skill.task_map, source=f"{path} face{k}"
            )
            for k, entry in enumerate(meta.get("face_charts", []))
        }
        diagnosis = None
        if meta["has_diagnosis"]:
            require_arrays(path, arrays, ["switching_edges", "switch_points"])
            diagnosis = CreaseDiagnosis(
                active_sets,
                np.asarray(arrays["labels"], dtype=int),
                np.asarray(arrays["switching_edges"], dtype=int).reshape(-1, 2),
                np.asarray(arrays["switch_points"], dtype=float),
            )
        return {
            "charts": charts,
            "support_q": arrays["support_q"],
            "support_x": arrays["support_x"],
            "labels": arrays["labels"],
            "active_sets": active_sets,
            "n_via": meta["n_via"],
            "diagnosis": diagnosis,
            "metadata": meta.get("metadata"),
            "face_charts": face_charts,
            "planner": meta.get("planner", "creased"),
        }
    except (KeyError, TypeError, InputError, ValueError) as exc:
        raise DataFileError(f"{path}: inconsistent creased-manifold file ({exc})") from exc


def _check_inequalities(path, active_sets, skill, q: np.ndarray) -> None:
    """:class:`DataFileError` when ``active_sets`` name inequalities that ``skill`` (its
    margins at pose ``q``) does not have."""
    unknown = sorted({n for a in active_sets for n in a} - set(all_inequality_names(skill, q)))
    if unknown:
        raise DataFileError(
            f"{path}: its active sets name {unknown}, which are not inequalities of "
            f"skill {skill.name!r}"
        )


def creased_description(manifold) -> dict:
    """What a :class:`~drake_manifold.planning.creases.manifold.CreasedManifold` is, for
    reports (strict JSON): per chart its active set, demo count and hyper-parameters
    (``n_rbf``, ``reg``, ``rbf_scale``, ``held_out_error``, None for a model without them),
    the planner's name, each face chart's :meth:`describe` with its active set, and the
    diagnosis without its per-demo labels."""
    out = {
        "charts": [
            {
                "active_set": list(s),
                "n_demos": int(np.sum(manifold.labels == manifold.active_sets.index(s))),
                "n_rbf": getattr(m, "n_rbf", None),
                "reg": getattr(m, "reg", None),
                "rbf_scale": getattr(m, "rbf_scale", None),
                "held_out_error": getattr(m, "test_error_", None),
            }
            for s, m in manifold.charts.items()
        ]
    }
    out["planner"] = manifold.planner_name
    out["face_charts"] = [
        {"active_set": list(s), **chart.describe()} for s, chart in manifold.face_charts.items()
    ]
    if manifold.diagnosis is not None:
        out["diagnosis"] = manifold.diagnosis.describe(labels=False)
    return out
