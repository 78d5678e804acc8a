"""Show a shipped or user model in Meshcat with joint sliders, or write a static HTML page.

``view_model(name)`` takes a shipped model's name (``"three_link_arm"``, ``"khr1hv"``, ...)
or the path of a user's ``.sdf``/``.urdf`` file: one slider per position with
:class:`~pydrake.multibody.meshcat.JointSliders`, the camera aimed so that the model fills
the view (:func:`aim_camera_at_box`). How a robot is shown can be registered explicitly: a
view of its own (:func:`register_view`; the CLI registers the KHR-1HV standing on the
ground with sliders for its 19 joints only) or a camera direction and initial pose for the
generic view (:func:`register_pose`; the CLI shows the planar arm from above, bent).
Pages written for reading (``html``) come from :func:`page_meshcat`, which logs no server
line, and :func:`srcdoc_iframe` embeds such a page in a notebook.
"""

from __future__ import annotations

import html as html_lib
import logging
import os
import threading
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np
from pydrake.geometry import (
    Box,
    Meshcat,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    Rgba,
    Role,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.meshcat import JointSliders
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from drake_manifold.errors import InputError
from drake_manifold.io.files import write_atomic_bytes
from drake_manifold.io.resources import ConfigureParser, model_url, models_dir
from drake_manifold.io.robot_files import add_robot_file

#: How often a polling viewer (e.g. the KHR-1HV's) reads its sliders (s).
POLL_PERIOD_S = 0.05

#: Views registered by the wings, by model name: ``view(meshcat, html, duration_s)``.
_VIEWS: dict[str, Callable] = {}
#: Camera direction and initial positions of the generic view, by model name.
_POSES: dict[str, tuple[str, np.ndarray | None]] = {}


def register_view(name: str, view: Callable) -> None:
    """Show model ``name`` with ``view(meshcat, html, duration_s) -> Path | None`` instead of
    the generic sliders (the CLI registers the wings' robots before it shows one)."""
    _VIEWS[name] = view


def register_pose(name: str, view: str = "front", q_initial=None) -> None:
    """Show model ``name`` in the generic view from ``view`` (``"front"`` or ``"top"``, see
    :func:`aim_camera_at_box`) at positions ``q_initial`` (the plant's position order;
    None: the model's defaults)."""
    if view not in ("front", "top"):
        raise InputError(f"view must be 'front' or 'top', got {view!r}")
    _POSES[name] = (view, None if q_initial is None else np.asarray(q_initial, dtype=float))


#: Each thread's page Meshcats (:func:`page_meshcat`), by whether they carry a recording.
_pages = threading.local()


def page_meshcat(recording: bool = False) -> Meshcat:
    """The calling thread's Meshcat for writing static pages, emptied for the new page (its
    scene and controls deleted; each page aims its own camera). Drake's "Meshcat listening
    for connections at http://localhost:..." log line is not shown, since nobody is meant
    to connect. ``recording``: the page will carry an animation (a walk's recording), which
    replaces the last one; such pages have a Meshcat of their own, since a Meshcat keeps its
    last animation.

    One per thread, not one per page: drake 1.51 never frees a diagram with Python systems
    (a walk's planner), nor the Meshcat it draws into, so a new Meshcat per page kept a
    server (thread and port) for every recording, until the ports 7000–7999 ran out;
    and a Meshcat may only be destroyed on the thread that made it (docs/DESIGN.md §7)."""
    pages = getattr(_pages, "by_kind", None)
    if pages is None:
        pages = _pages.by_kind = {}
    meshcat = pages.get(bool(recording))
    if meshcat is not None:
        meshcat.Delete()
        meshcat.DeleteAddedControls()
        return meshcat
    logger = logging.getLogger("drake")
    level = logger.level
    logger.setLevel(max(level, logging.WARNING))
    try:
        meshcat = pages[bool(recording)] = Meshcat()
    finally:
        logger.setLevel(level)
    return meshcat


def srcdoc_iframe(page: str, height_px: int = 480) -> str:
    """An ``<iframe>`` holding the self-contained HTML ``page`` (e.g. ``Meshcat.StaticHtml()``)
    in its ``srcdoc``, so a notebook cell's output plays a Meshcat recording in place and an
    executed notebook keeps it (display it with ``IPython.display.HTML``)."""
    if int(height_px) < 1:
        raise InputError(f"height_px must be >= 1, got {height_px}")
    escaped = html_lib.escape(page, quote=True)
    return (
        f'<iframe srcdoc="{escaped}" width="100%" height="{int(height_px)}" '
        'style="border: none" title="Meshcat recording"></iframe>'
    )


#: Vertical field of view of Meshcat's default perspective camera (degrees).
MESHCAT_FOV_DEG = 75.0
#: Direction from the target to the camera of the "front" view: front left, from above.
FRONT_VIEW = np.array([0.55, 0.75, 0.45]) / np.linalg.norm([0.55, 0.75, 0.45])


def model_box(plant, scene_graph, root_context, models) -> tuple[np.ndarray, np.ndarray]:
    """World-frame axis-aligned box ``(lower, upper)`` (each ``(3,)``, m) around the
    illustration geometry of the model instances ``models`` in ``root_context`` (the
    corners of each geometry's oriented bounding box)."""
    query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(root_context))
    signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
    corners = []
    for model in models:
        for index in plant.GetBodyIndices(model):
            for geometry in plant.GetVisualGeometriesForBody(plant.get_body(index)):
                obb = query.ComputeObbInWorld(geometry)
                if obb is not None:
                    corners.extend(obb.pose().multiply(s * obb.half_width()) for s in signs)
    if not corners:
        raise InputError("the models have no illustration geometry to aim the camera at")
    corners = np.asarray(corners)
    return corners.min(axis=0), corners.max(axis=0)


def aim_camera_at_box(
    meshcat: Meshcat,
    lower,
    upper,
    view: str = "front",
    fill: float = 0.6,
    aspect: float = 4 / 3,
) -> np.ndarray:
    """Point Meshcat's camera at the box ``lower``..``upper`` (world, m) so that it fills
    about ``fill`` of the view's height (in a window of width/height ``aspect`` or wider).

    ``view="front"``: from the front left and above (:data:`FRONT_VIEW`), the box's
    bounding sphere filling ``fill`` of the height. ``view="top"``: from straight above
    (world x to the right, y up the screen), its x-y extent filling ``fill`` of the height
    or of the width, whichever binds. Returns the camera position ``(3,)``.
    """
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    if lower.shape != (3,) or upper.shape != (3,) or np.any(upper < lower):
        raise InputError(f"need a box with lower <= upper, each (3,); got {lower}, {upper}")
    if not 0 < fill <= 1:
        raise InputError(f"fill must be in (0, 1], got {fill}")
    centre = 0.5 * (lower + upper)
    tan_half = np.tan(np.radians(MESHCAT_FOV_DEG) / 2)
    if view == "front":
        radius = 0.5 * float(np.linalg.norm(upper - lower))
        camera = centre + radius / (fill * tan_half) * FRONT_VIEW
    elif view == "top":
        width, height = upper[0] - lower[0], upper[1] - lower[1]
        distance = max(height / (2 * fill * tan_half), width / (2 * fill * tan_half * aspect))
        # A hair towards -y: looking exactly along -z leaves "up" undefined.
        camera = np.array([centre[0], centre[1] - 1e-3 * distance, upper[2] + distance])
    else:
        raise InputError(f"view must be 'front' or 'top', got {view!r}")
    meshcat.SetCameraPose(camera, centre)
    return camera


def available_models() -> list[str]:
    """Names of the shipped models that :func:`view_model` can show."""
    return sorted(p.stem for p in models_dir().glob("*.sdf"))


def view_model(
    name: str = "khr1hv",
    html: str | os.PathLike | None = None,
    duration_s: float = float("inf"),
    meshcat: Meshcat | None = None,
    *,
    package_paths: Mapping[str, str | os.PathLike] | None = None,
    weld_base: str | None = None,
) -> Path | None:
    """Show model ``name`` (a shipped model's name or a ``.sdf``/``.urdf`` file) in Meshcat
    with joint sliders, or write a static page.

    A user's file is loaded with :func:`drake_manifold.io.add_robot_file`: ``package_paths``
    resolve its ``package://`` URIs, ``weld_base`` names the link welded to the world, STL
    meshes are converted.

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
    if url and (package_paths or weld_base):
        raise InputError(
            f"{name} is a shipped model: package paths and welds are for a user's file"
        )
    meshcat = meshcat or (page_meshcat() if html is not None else Meshcat())
    if name in _VIEWS:
        return _VIEWS[name](meshcat, html, duration_s)
    robot = {"package_paths": package_paths, "weld_base": weld_base}
    return _view_generic(meshcat, url, path, html, duration_s, robot)


def add_visualizer(builder, scene_graph, meshcat) -> None:
    """A MeshcatVisualizer of the illustration geometry."""
    MeshcatVisualizer.AddToBuilder(
        builder, scene_graph, meshcat, MeshcatVisualizerParams(role=Role.kIllustration)
    )


def write_html(meshcat: Meshcat, html) -> Path:
    """Write Meshcat's static page to ``html`` (atomically); returns its path."""
    return write_atomic_bytes(html, meshcat.StaticHtml().encode())


def _view_generic(
    meshcat: Meshcat, url, path: Path, html, duration_s: float, robot: dict
) -> Path | None:
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    if url:
        models = ConfigureParser(Parser(plant)).AddModels(url=url)
    else:
        models = add_robot_file(plant, path, **robot).models
    plant.Finalize()
    add_visualizer(builder, scene_graph, meshcat)
    view, q_initial = _POSES.get(path.stem if url else str(path), ("front", None))
    if q_initial is not None and q_initial.shape != (plant.num_positions(),):
        q_initial = None
    sliders = builder.AddSystem(JointSliders(meshcat, plant, initial_value=q_initial))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    if q_initial is not None:
        plant.SetPositions(plant.GetMyMutableContextFromRoot(context), q_initial)
    aim_camera_at_box(meshcat, *model_box(plant, scene_graph, context, models), view=view, fill=0.7)
    # The sliders leave the (caller's) Meshcat on return, not whenever the diagram happens
    # to be collected: a second view on the same Meshcat would find their names taken.
    try:
        if html is not None:
            diagram.ForcedPublish(context)
            return write_html(meshcat, html)
        print(f"Meshcat: {meshcat.web_url()}  (press Stop or Escape to quit)")
        sliders.Run(diagram, None if np.isinf(duration_s) else duration_s)
        return None
    finally:
        sliders.Delete()


#: Colours of the left and right soles' footprints (the walk's target footholds).
FOOT_RGBA = {"left": Rgba(0.15, 0.45, 0.95, 0.55), "right": Rgba(0.95, 0.35, 0.15, 0.55)}


def draw_footprints(
    meshcat: Meshcat,
    path: str,
    poses,
    size,
    colours: Sequence,
    names: Sequence[str] | None = None,
) -> None:
    """Draw flat footprints on the ground: one thin box (1 mm high, its top 1 mm above the
    ground) per pose, replacing what was under ``path``.

    Args:
        poses: ``(n, 3)`` ``(x, y, heading)`` of each footprint's centre (m, m, rad: the
            yaw of its length about the world z axis, 0 = along world +x).
        size: ``(length, width)`` of a footprint (m).
        colours: one ``pydrake.geometry.Rgba`` per footprint.
        names: each footprint's name under ``path`` (default its index, ``000``, ...).
    """
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    if len(colours) != len(poses) or (names is not None and len(names) != len(poses)):
        raise InputError(f"need one colour (and name) per footprint: {len(poses)} footprints")
    meshcat.Delete(path)
    box = Box(float(size[0]), float(size[1]), 0.001)
    for k, ((x, y, heading), colour) in enumerate(zip(poses, colours)):
        name = f"{path}/{names[k] if names is not None else f'{k:03d}'}"
        meshcat.SetObject(name, box, colour)
        meshcat.SetTransform(name, RigidTransform(RotationMatrix.MakeZRotation(heading),
                                                  [x, y, 0.0005]))  # fmt: skip
