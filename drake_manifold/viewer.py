"""Show a shipped or user model in Meshcat with joint sliders, or write a static HTML page.

``view_model(name)`` takes a shipped model's name (``"three_link_arm"``, ``"khr1hv"``, ...)
or the path of a user's ``.sdf``/``.urdf`` file: one slider per position with
:class:`~pydrake.multibody.meshcat.JointSliders`. A wing may register a view of its own
for a model name (:func:`register_view`): the humanoid wing (``import
drake_manifold.humanoid``) registers the KHR-1HV standing on the ground with sliders for its
19 joints only.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams, Role
from pydrake.multibody.meshcat import JointSliders
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from drake_manifold.errors import InputError
from drake_manifold.fileio import write_atomic_bytes
from drake_manifold.models import ConfigureParser, model_url, models_dir

#: How often a polling viewer (e.g. the KHR-1HV's) reads its sliders (s).
POLL_PERIOD_S = 0.05

#: Views registered by the wings, by model name: ``view(meshcat, html, duration_s)``.
_VIEWS: dict[str, Callable] = {}


def register_view(name: str, view: Callable) -> None:
    """Show model ``name`` with ``view(meshcat, html, duration_s) -> Path | None`` instead of
    the generic sliders (a wing registers its robot's view when it is imported)."""
    _VIEWS[name] = view


def available_models() -> list[str]:
    """Names of the shipped models that :func:`view_model` can show."""
    return sorted(p.stem for p in models_dir().glob("*.sdf"))


def view_model(
    name: str = "khr1hv",
    html: str | os.PathLike | None = None,
    duration_s: float = float("inf"),
    meshcat: Meshcat | None = None,
) -> Path | None:
    """Show model ``name`` (a shipped model's name or a ``.sdf``/``.urdf`` file) in Meshcat
    with joint sliders, or write a static page.

    With ``html`` the scene is written with ``Meshcat.StaticHtml()`` to that file, whose
    path is returned. Otherwise the URL is printed and the sliders run for ``duration_s``
    seconds of wall time or until the Meshcat "Stop" button (or Escape) is pressed; returns
    None. A view registered for ``name`` (:func:`register_view`) is used when there is one.
    """
    path = Path(name)
    if path.suffix in (".sdf", ".urdf"):
        if not path.is_file():
            raise InputError(f"no such model file: {path}")
        url = None
    elif name in available_models():
        url = model_url(f"{name}.sdf")
    else:
        raise InputError(
            f"unknown model {name!r}; shipped models: {available_models()}, or give an "
            ".sdf/.urdf file"
        )
    meshcat = meshcat or Meshcat()
    if name in _VIEWS:
        return _VIEWS[name](meshcat, html, duration_s)
    return _view_generic(meshcat, url, path, html, duration_s)


def add_visualizer(builder, scene_graph, meshcat) -> None:
    """A MeshcatVisualizer of the illustration geometry."""
    MeshcatVisualizer.AddToBuilder(
        builder, scene_graph, meshcat, MeshcatVisualizerParams(role=Role.kIllustration)
    )


def write_html(meshcat: Meshcat, html) -> Path:
    """Write Meshcat's static page to ``html`` (atomically) and say so."""
    path = write_atomic_bytes(html, meshcat.StaticHtml().encode())
    print(f"wrote {path}")
    return path


def _view_generic(meshcat: Meshcat, url, path: Path, html, duration_s: float) -> Path | None:
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    parser = ConfigureParser(Parser(plant))
    try:
        parser.AddModels(url=url) if url else parser.AddModels(str(path))
    except RuntimeError as exc:
        raise InputError(f"cannot parse {url or path}: {exc}") from exc
    plant.Finalize()
    add_visualizer(builder, scene_graph, meshcat)
    sliders = builder.AddSystem(JointSliders(meshcat, plant))
    diagram = builder.Build()
    if html is not None:
        diagram.ForcedPublish(diagram.CreateDefaultContext())
        return write_html(meshcat, html)
    print(f"Meshcat: {meshcat.web_url()}  (press Stop or Escape to quit)")
    sliders.Run(diagram, None if np.isinf(duration_s) else duration_s)
    return None
