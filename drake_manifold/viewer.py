"""Show a shipped model in Meshcat with joint sliders, or write a static HTML page of it.

``view_model("khr1hv")`` shows the humanoid standing on the ground: the sliders set the 19
joint angles and the torso is placed so that the left sole stays flat on the ground (the
floating base has no sliders). Other shipped models (e.g. ``"three_link_arm"``) get one
slider per position with :class:`~pydrake.multibody.meshcat.JointSliders` directly.
"""

from __future__ import annotations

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
    add_khr1hv(plant)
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
    if html is not None:
        return _write_html(meshcat, html)

    # Sliders for the 19 joints only: a second plant with the torso welded to the world
    # holds exactly those positions (the floating base follows from the left sole).
    slider_plant = MultibodyPlant(0.0)
    model = add_khr1hv(slider_plant)
    slider_plant.WeldFrames(slider_plant.world_frame(), slider_plant.GetFrameByName("torso", model))
    slider_plant.Finalize()
    order = [slider_plant.GetJointByName(n, model).position_start() for n in JOINT_NAMES]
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


def _view_generic(meshcat: Meshcat, name: str, html, duration_s: float) -> Path | None:
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    ConfigureParser(Parser(plant)).AddModels(url=model_url(f"{name}.sdf"))
    plant.Finalize()
    _add_visualizer(builder, scene_graph, meshcat)
    sliders = builder.AddSystem(JointSliders(meshcat, plant))
    diagram = builder.Build()
    if html is not None:
        diagram.ForcedPublish(diagram.CreateDefaultContext())
        return _write_html(meshcat, html)
    print(f"Meshcat: {meshcat.web_url()}  (press Stop or Escape to quit)")
    sliders.Run(diagram, None if np.isinf(duration_s) else duration_s)
    return None
