"""Show a shipped model in Meshcat with joint sliders, or write a static HTML page of it.

``view_model("khr1hv")`` shows the humanoid standing on the ground: the sliders set the 19
joint angles and the torso is placed so that the left sole stays flat on the ground (the
floating base has no sliders). Other shipped models (e.g. ``"three_link_arm"``) get one
slider per position with :class:`~pydrake.multibody.meshcat.JointSliders` directly.
"""

from __future__ import annotations

import html as html_lib
import logging
import os
import time
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams, Role
from pydrake.math import RigidTransform
from pydrake.multibody.meshcat import JointSliders
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.framework import DiagramBuilder

from drake_manifold.errors import InputError
from drake_manifold.fileio import write_atomic_bytes
from drake_manifold.models import ConfigureParser, model_url, models_dir

#: How often the KHR-1HV viewer polls its sliders (s).
POLL_PERIOD_S = 0.05


def page_meshcat() -> Meshcat:
    """A Meshcat for writing static pages: Drake's "Meshcat listening for connections at
    http://localhost:..." log line is not shown, since nobody is meant to connect."""
    logger = logging.getLogger("drake")
    level = logger.level
    logger.setLevel(max(level, logging.WARNING))
    try:
        return Meshcat()
    finally:
        logger.setLevel(level)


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
) -> Path | None:
    """Show model ``name`` in Meshcat with joint sliders, or write a static page.

    With ``html`` the scene (KHR-1HV in its nominal crouch on the ground) is written with
    ``Meshcat.StaticHtml()`` to that file, whose path is returned. Otherwise the URL is
    printed and the sliders run for ``duration_s`` seconds of wall time or until the
    Meshcat "Stop" button (or Escape) is pressed; returns None.
    """
    if name not in available_models():
        raise InputError(f"unknown model {name!r}; shipped models: {available_models()}")
    meshcat = meshcat or (page_meshcat() if html is not None else Meshcat())
    if name == "khr1hv":
        return _view_khr1hv(meshcat, html, duration_s)
    return _view_generic(meshcat, name, html, duration_s)


def _add_visualizer(builder, scene_graph, meshcat) -> None:
    MeshcatVisualizer.AddToBuilder(
        builder, scene_graph, meshcat, MeshcatVisualizerParams(role=Role.kIllustration)
    )


def _write_html(meshcat: Meshcat, html) -> Path:
    return write_atomic_bytes(html, meshcat.StaticHtml().encode())


def _view_khr1hv(meshcat: Meshcat, html, duration_s: float) -> Path | None:
    from drake_manifold.humanoid.model import (
        JOINT_NAMES,
        NOMINAL_STANCE_WIDTH,
        add_ground,
        add_khr1hv,
        nominal_pose,
        set_pose,
    )

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    model = add_khr1hv(plant)
    add_ground(plant)
    plant.Finalize()
    _add_visualizer(builder, scene_graph, meshcat)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    # Left sole flat at y = +half stance width, so the robot stands centred on the origin.
    X_WS = RigidTransform([0.0, NOMINAL_STANCE_WIDTH / 2, 0.0])  # noqa: N806

    def show(q: np.ndarray) -> None:
        set_pose(plant, plant_context, q, "left", X_WS)
        diagram.ForcedPublish(context)

    show(nominal_pose())
    aim_camera_at_box(meshcat, *model_box(plant, scene_graph, context, [model]), view="front")
    if html is not None:
        return _write_html(meshcat, html)

    # Sliders for the 19 joints only: a second plant with the torso welded to the world
    # holds exactly those positions (the floating base follows from the left sole).
    slider_plant = MultibodyPlant(0.0)
    slider_model = add_khr1hv(slider_plant)
    slider_plant.WeldFrames(
        slider_plant.world_frame(), slider_plant.GetFrameByName("torso", slider_model)
    )
    slider_plant.Finalize()
    order = [slider_plant.GetJointByName(n, slider_model).position_start() for n in JOINT_NAMES]
    initial = np.zeros(slider_plant.num_positions())
    initial[order] = nominal_pose()
    sliders = JointSliders(meshcat, slider_plant, initial_value=initial)
    slider_context = sliders.CreateDefaultContext()
    meshcat.AddButton("Stop", "Escape")
    print(f"Meshcat: {meshcat.web_url()}  (press Stop or Escape to quit)")
    deadline = time.monotonic() + duration_s
    last = None
    try:
        while time.monotonic() < deadline and meshcat.GetButtonClicks("Stop") == 0:
            q = sliders.get_output_port().Eval(slider_context)[order]
            if last is None or np.any(q != last):
                show(q)
                last = q
            time.sleep(POLL_PERIOD_S)
    finally:
        meshcat.DeleteButton("Stop")
        sliders.Delete()
    return None


def _generic_view(name: str) -> tuple[str, np.ndarray | None]:
    """Camera view and initial positions of a shipped model other than the KHR-1HV: the
    planar arm is seen from above in its convenience pose ``q_c`` (bent, not a line)."""
    if name == "three_link_arm":
        from drake_manifold.arm.skill import DEFAULT_Q_C

        return "top", DEFAULT_Q_C
    return "front", None


def _view_generic(meshcat: Meshcat, name: str, html, duration_s: float) -> Path | None:
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    models = ConfigureParser(Parser(plant)).AddModels(url=model_url(f"{name}.sdf"))
    plant.Finalize()
    _add_visualizer(builder, scene_graph, meshcat)
    view, q_initial = _generic_view(name)
    sliders = builder.AddSystem(JointSliders(meshcat, plant, initial_value=q_initial))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    if q_initial is not None:
        plant.SetPositions(plant.GetMyMutableContextFromRoot(context), q_initial)
    aim_camera_at_box(meshcat, *model_box(plant, scene_graph, context, models), view=view, fill=0.7)
    if html is not None:
        diagram.ForcedPublish(context)
        return _write_html(meshcat, html)
    print(f"Meshcat: {meshcat.web_url()}  (press Stop or Escape to quit)")
    sliders.Run(diagram, None if np.isinf(duration_s) else duration_s)
    return None
