"""The KHR-1HV's view for :func:`drake_manifold.visualization.view_model` (the CLI registers
it).

The humanoid stands on the ground: the sliders set the 19 joint angles and the torso is
placed so that the left sole stays flat on the ground (the floating base has no sliders).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.math import RigidTransform
from pydrake.multibody.meshcat import JointSliders
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.framework import DiagramBuilder

from drake_manifold.humanoid.robot.model import (
    JOINT_NAMES,
    NOMINAL_STANCE_WIDTH,
    add_ground,
    add_khr1hv,
    nominal_pose,
    set_pose,
)
from drake_manifold.visualization.meshcat import (
    POLL_PERIOD_S,
    add_visualizer,
    aim_camera_at_box,
    model_box,
    write_html,
)


def view_khr1hv(meshcat: Meshcat, html, duration_s: float) -> Path | None:
    """The KHR-1HV in its nominal crouch on the ground; sliders for the 19 joints, the
    torso placed so that the left sole stays flat (see
    :func:`drake_manifold.visualization.view_model`)."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    model = add_khr1hv(plant)
    add_ground(plant)
    plant.Finalize()
    add_visualizer(builder, scene_graph, meshcat)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    # Left sole flat at y = +half stance width, so the robot stands centred on the origin.
    X_WS = RigidTransform([0.0, NOMINAL_STANCE_WIDTH / 2, 0.0])

    def show(q: np.ndarray) -> None:
        set_pose(plant, plant_context, q, "left", X_WS)
        diagram.ForcedPublish(context)

    show(nominal_pose())
    aim_camera_at_box(meshcat, *model_box(plant, scene_graph, context, [model]), view="front")
    if html is not None:
        return write_html(meshcat, html)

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
