"""The KHR-1HV walk as a Drake diagram: :func:`build_walk_diagram` and its Meshcat drawing.

:func:`build_walk_diagram` composes one ``Add*`` function per part (each adds its systems
to a ``DiagramBuilder`` and wires them, keyword arguments only, like Drake's
``AddToBuilder``): :func:`AddWalkPlant` (plant, scene graph, ground, robot),
:func:`AddStepPlanner` (footstep source and planner), :func:`AddPushSource`,
:func:`AddStateLogger` and :func:`AddWalkVisualizer`.

::

    footstep source ──footsteps──► ManifoldStepPlanner ──desired_state──► plant
                                          ▲                                 │
                                          └──────────── plant_state ────────┘
                                                                   (+ SceneGraph, Meshcat)

The plant is discrete (``time_step``, SAP, point contact) with the KHR-1HV of ``sdf/`` on
the ground; its joints are PD servos (gains in the SDF) driven through
``plant.get_desired_state_input_port(model)``. The walk starts in double support
(:class:`WalkStart`): by default the first stance sole's centre at ``(0, +-0.04)`` and the
other sole 8 cm beside it.

World frame: x forward, y left, z up, the ground at z = 0; metres, radians, seconds.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from pydrake.geometry import (
    Meshcat,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    Rgba,
    Role,
    SceneGraph,
)
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, VectorLogSink

from drake_manifold.errors import InputError
from drake_manifold.humanoid.planning.footsteps import (
    Footstep,
    FootstepSource,
)
from drake_manifold.humanoid.robot.model import (
    SOLE_LENGTH,
    SOLE_WIDTH,
    add_ground,
    add_khr1hv,
    set_pose,
)
from drake_manifold.humanoid.systems.disturbances import Push, PushSource
from drake_manifold.humanoid.systems.planner import ManifoldStepPlanner

if TYPE_CHECKING:
    from drake_manifold.humanoid.planning.step_planner import StepPlanner

__all__ = [
    "AddPushSource",
    "AddStateLogger",
    "AddStepPlanner",
    "AddWalkPlant",
    "AddWalkVisualizer",
    "SetInitialPose",
    "WalkHandles",
    "WalkStart",
    "aim_camera",
    "build_walk_diagram",
    "draw_com_trace",
    "draw_targets",
]


#: Lateral spacing of the soles' centres where a walk starts (m): the middle of the learnt
#: spacings (8-9 cm), so the first step's start foothold is not on the region's edge.
START_STANCE_WIDTH_M = 0.085
#: Default phase durations (s): weight shift, swing. A step takes 1.15 s with the dwell, so
#: the longest steps (5.2 cm) walk at 4.1 cm/s; shorter weight shifts (0.4-0.45 s) fall, and
#: the swing sole's heading error grows with the pace: 0.55 s / 0.4 s landed long turned
#: steps up to 1.4 degrees off their heading (docs/DESIGN.md §6.1).
DEFAULT_PHASE_DURATIONS = (0.6, 0.45)
#: Default time holding each step's final pose after the swing (s).
DEFAULT_DWELL = 0.1
#: Default settling time before the first step (s).
DEFAULT_SETTLE = 0.3
#: Default time standing after the last step (s).
DEFAULT_FINAL_HOLD = 0.5
#: Height of the standing KHR-1HV's illustration geometry (m, top of the head), for the
#: camera.
ROBOT_HEIGHT_M = 0.34


@dataclass(frozen=True)
class WalkStart:
    """The initial double-support stance of a walk.

    Attributes:
        stance: the stance foot of the first step.
        stance_xy: ``(x, y)`` world position (m) of that sole's centre.
        foothold: ``(dx, dy)`` (m) of the other sole's centre in the stance-sole frame.
        s: weight-shift fraction of the initial pose (0: CoM over the other sole, 1: over
            the stance sole).
    """

    stance: str = "left"
    stance_xy: tuple[float, float] = (0.0, 0.5 * START_STANCE_WIDTH_M)
    foothold: tuple[float, float] = (0.0, -START_STANCE_WIDTH_M)
    s: float = 0.5

    @classmethod
    def default(cls, stance: str = "left") -> WalkStart:
        """Soles :data:`START_STANCE_WIDTH_M` apart, centred on the world's x axis, facing
        +x; CoM in the middle."""
        sign = 1.0 if stance == "left" else -1.0
        if stance not in ("left", "right"):
            raise InputError(f"stance must be 'left' or 'right', got {stance!r}")
        half = 0.5 * START_STANCE_WIDTH_M
        return cls(stance, (0.0, half * sign), (0.0, -START_STANCE_WIDTH_M * sign), 0.5)

    @property
    def other_xy(self) -> np.ndarray:
        """World position (m) of the other sole's centre, ``(2,)`` (the soles are x-aligned)."""
        return np.asarray(self.stance_xy) + np.asarray(self.foothold)


@dataclass
class WalkHandles:
    """The parts of a built walk diagram.

    Attributes:
        plant, scene_graph, model: the MultibodyPlant, its SceneGraph, the KHR-1HV instance.
        planner: the :class:`~drake_manifold.humanoid.systems.planner.ManifoldStepPlanner`.
        footstep_source: the :class:`~drake_manifold.humanoid.systems.planner.FootstepSource`.
        footsteps: the walk's footsteps (world targets).
        visualizer: the MeshcatVisualizer, or None.
        meshcat: the Meshcat it draws into, or None.
        state_log: a VectorLogSink of the plant state ``[q; v]`` every ``log_period``.
        start: the :class:`WalkStart`.
        q_initial: ``(19,)`` the initial joint angles (rad, JOINT_NAMES order); the plant's
            default positions put them on the ground (the diagram's default context is the
            walk's initial state).
        end_time: the time (s) at which the walk is over (after the final hold).
        push_source: the :class:`~drake_manifold.humanoid.systems.disturbances.PushSource`, or
            None when there are no pushes (with ``pushes=None`` the diagram exports
            ``applied_spatial_force``).
    """

    plant: MultibodyPlant
    scene_graph: SceneGraph
    model: ModelInstanceIndex
    planner: ManifoldStepPlanner
    footstep_source: FootstepSource
    footsteps: tuple[Footstep, ...]
    visualizer: MeshcatVisualizer | None
    meshcat: Meshcat | None
    state_log: VectorLogSink
    start: WalkStart
    q_initial: np.ndarray
    end_time: float
    push_source: PushSource | None = None


def build_walk_diagram(
    planner: StepPlanner,
    footsteps: Sequence[Footstep],
    meshcat: Meshcat | None = None,
    time_step: float = 1e-3,
    phase_durations: tuple[float, float] = DEFAULT_PHASE_DURATIONS,
    dwell_duration: float = DEFAULT_DWELL,
    settle_duration: float = DEFAULT_SETTLE,
    final_hold: float = DEFAULT_FINAL_HOLD,
    start: WalkStart | None = None,
    log_period: float = 0.02,
    publish_period: float = 1.0 / 32.0,
    compensate_droop: bool = True,
    reanchor: bool = False,
    pushes: Sequence[Push] | None = None,
    reactive: bool = False,
    contact_approximation: str = "sap",
    near_rigid_threshold: float | None = None,
) -> tuple[Diagram, WalkHandles]:
    """Build the walk diagram: plant (discrete SAP, ground contact), planner, footstep source.

    Args:
        planner: the learnt step planner (e.g. ``StepPlanner.default()``).
        footsteps: the walk's footsteps (world targets, stances alternating); the first
            one's stance must be ``start.stance``.
        meshcat: draw into this Meshcat (a MeshcatVisualizer of the illustration geometry,
            published every ``publish_period`` s) and show the target footholds; None: no
            visualisation.
        time_step: the plant's discrete time step (s).
        phase_durations: ``(weight_shift, swing)`` durations of every step (s).
        dwell_duration: time holding each step's final pose after the swing (s).
        settle_duration: time standing in the initial pose before the first step (s).
        final_hold: time standing after the last step (s), counted in ``end_time``.
        start: the initial stance (default :meth:`WalkStart.default` of the first stance).
        log_period: period (s) of the plant-state log (``handles.state_log``).
        publish_period: Meshcat publishing (and recording frame) period (s).
        compensate_droop, reanchor, reactive: options of the
            :class:`~drake_manifold.humanoid.systems.planner.ManifoldStepPlanner`.
        pushes: torso pushes (:class:`~drake_manifold.humanoid.systems.disturbances.Push`) applied
            by a :class:`~drake_manifold.humanoid.systems.disturbances.PushSource` into the plant's
            applied-spatial-force input; empty: no source and no force. None: that input is
            exported instead as the diagram's ``applied_spatial_force`` port (a list of
            ``ExternallyAppliedSpatialForce``; leave it unconnected for no forces).
        contact_approximation: the plant's discrete contact approximation (``"sap"``,
            ``"similar"`` or ``"lagged"``; see
            :class:`~drake_manifold.humanoid.sim.settings.SimulationSettings`).
        near_rigid_threshold: SAP's near-rigid threshold (see :func:`AddWalkPlant`).

    Returns:
        ``(diagram, handles)``; ``diagram.CreateDefaultContext()`` is the initial state (the
        initial pose, from ``planner.initial_pose``, with the stance sole flat on the ground).
    """
    footsteps = tuple(footsteps)
    if not footsteps:
        raise InputError("a walk needs at least one footstep")
    start = start or WalkStart.default(footsteps[0].stance)
    if footsteps[0].stance != start.stance:
        raise InputError(
            f"the first footstep stands on the {footsteps[0].stance} foot but the walk starts "
            f"on the {start.stance} foot"
        )
    weight_shift_duration, swing_duration = (float(d) for d in phase_durations)

    builder = DiagramBuilder()
    plant, scene_graph, model = AddWalkPlant(
        builder=builder,
        time_step=time_step,
        contact_approximation=contact_approximation,
        near_rigid_threshold=near_rigid_threshold,
    )
    q_initial = SetInitialPose(plant=plant, model=model, planner=planner, start=start)
    source, step_planner = AddStepPlanner(
        builder=builder,
        plant=plant,
        model=model,
        planner=planner,
        footsteps=footsteps,
        q_initial=q_initial,
        weight_shift_duration=weight_shift_duration,
        swing_duration=swing_duration,
        dwell_duration=dwell_duration,
        first_step_time=settle_duration,
        compensate_droop=compensate_droop,
        reanchor=reanchor,
        reactive=reactive,
    )
    push_source = AddPushSource(builder=builder, plant=plant, model=model, pushes=pushes)
    state_log = AddStateLogger(builder=builder, plant=plant, log_period=log_period)
    visualizer = None
    if meshcat is not None:
        visualizer = AddWalkVisualizer(
            builder=builder,
            scene_graph=scene_graph,
            meshcat=meshcat,
            footsteps=footsteps,
            start=start,
            publish_period=publish_period,
        )

    diagram = builder.Build()
    diagram.set_name("khr1hv_walk")
    end_time = step_planner.step_start_time(len(footsteps)) + float(final_hold)
    handles = WalkHandles(
        plant=plant,
        scene_graph=scene_graph,
        model=model,
        planner=step_planner,
        footstep_source=source,
        footsteps=footsteps,
        visualizer=visualizer,
        meshcat=meshcat,
        state_log=state_log,
        start=start,
        q_initial=q_initial,
        end_time=end_time,
        push_source=push_source,
    )
    return diagram, handles


# --------------------------------------------------------------------------------------
# The parts of the diagram
# --------------------------------------------------------------------------------------


def AddWalkPlant(
    *,
    builder: DiagramBuilder,
    time_step: float = 1e-3,
    contact_approximation: str = "sap",
    near_rigid_threshold: float | None = None,
) -> tuple[MultibodyPlant, SceneGraph, ModelInstanceIndex]:
    """Add the walk's plant and scene graph to ``builder``: a discrete MultibodyPlant
    (``time_step`` s, ``contact_approximation``, point contact, output ports computed when
    evaluated) with the KHR-1HV on the ground, finalised.

    ``near_rigid_threshold`` is SAP's (in [0, 1]): SAP softens a contact stiffer than its
    step resolves to a time scale of about this times ``time_step``. None: ``min(1, 1 ms /
    time_step)``, the time scale of 1 ms steps with Drake's default 1.0 (0.1 at 10 ms).
    Returns ``(plant, scene_graph, model)``, ``model`` the robot's instance."""
    if near_rigid_threshold is None:
        near_rigid_threshold = min(1.0, 1e-3 / time_step)
    config = MultibodyPlantConfig(
        time_step=time_step,
        discrete_contact_approximation=contact_approximation,
        # With Drake's 1.0 a 10 ms step makes the soles' contact soft: the stance sole sinks
        # 1.9 mm and rolls about 3 degrees on its edge spheres (0.2 mm and flat at 1 ms).
        sap_near_rigid_threshold=float(near_rigid_threshold),
        # The SDFs declare no hydroelastic properties, so Drake's default
        # "hydroelastic_with_fallback" ends in point contact anyway, after a hydroelastic
        # query per step; "point" is the same contact without that query.
        contact_model="point",
        # Sampled output ports make every step compute every output (reaction forces,
        # contact results) to store it; the walk reads only the state, so the outputs are
        # computed when someone evaluates them (about 6 % of a plant step, docs/DESIGN.md
        # §11.1).
        use_sampled_output_ports=False,
    )
    plant, scene_graph = AddMultibodyPlant(config, builder)
    model = add_khr1hv(plant)
    add_ground(plant)
    plant.Finalize()
    return plant, scene_graph, model


def SetInitialPose(
    *, plant: MultibodyPlant, model: ModelInstanceIndex, planner: StepPlanner, start: WalkStart
) -> np.ndarray:
    """Make the planner's double-support pose of ``start`` (stance sole flat on the ground
    at ``start.stance_xy``) the plant's default positions; returns its joint angles
    ``(19,)`` (rad, JOINT_NAMES order)."""
    q_initial = np.asarray(
        planner.initial_pose(start.stance, np.asarray(start.foothold, dtype=float), start.s),
        dtype=float,
    )
    scratch = plant.CreateDefaultContext()
    X_WS = RigidTransform([start.stance_xy[0], start.stance_xy[1], 0.0])
    set_pose(plant, scratch, q_initial, start.stance, X_WS, model=model)
    plant.SetDefaultPositions(plant.GetPositions(scratch))
    return q_initial


def AddStepPlanner(
    *,
    builder: DiagramBuilder,
    plant: MultibodyPlant,
    model: ModelInstanceIndex,
    planner: StepPlanner,
    footsteps: Sequence[Footstep],
    q_initial: np.ndarray,
    **options,
) -> tuple[FootstepSource, ManifoldStepPlanner]:
    """Add the footstep source and the
    :class:`~drake_manifold.humanoid.systems.planner.ManifoldStepPlanner` (``options``: its
    keyword arguments after ``q_initial``, e.g. ``weight_shift_duration``) and wire them:
    footsteps into the planner, the plant state into it, its desired state into the
    plant's PD servos. Returns ``(source, step_planner)``."""
    source = builder.AddNamedSystem("footstep_source", FootstepSource(footsteps))
    step_planner = builder.AddNamedSystem(
        "manifold_step_planner",
        ManifoldStepPlanner(
            step_planner=planner, plant=plant, model=model, q_initial=q_initial, **options
        ),
    )
    builder.Connect(source.GetOutputPort("footsteps"), step_planner.GetInputPort("footsteps"))
    builder.Connect(plant.get_state_output_port(), step_planner.GetInputPort("plant_state"))
    builder.Connect(
        step_planner.GetOutputPort("desired_state"), plant.get_desired_state_input_port(model)
    )
    return source, step_planner


def AddPushSource(
    *,
    builder: DiagramBuilder,
    plant: MultibodyPlant,
    model: ModelInstanceIndex,
    pushes: Sequence[Push] | None,
) -> PushSource | None:
    """Add a :class:`~drake_manifold.humanoid.systems.disturbances.PushSource` of
    ``pushes`` into the plant's applied-spatial-force input and return it; with
    ``pushes=None``, export that input as the diagram's ``applied_spatial_force`` port
    instead and return None. With no pushes (an empty sequence) nothing is added and the
    input stays unconnected (no force), and None is returned: a source of no force would
    still be evaluated in Python at every plant step."""
    if pushes is None:
        builder.ExportInput(plant.get_applied_spatial_force_input_port(), "applied_spatial_force")
        return None
    if len(pushes) == 0:
        return None
    push_source = builder.AddNamedSystem(
        "push_source", PushSource(plant=plant, model=model, pushes=pushes)
    )
    builder.Connect(
        push_source.GetOutputPort("spatial_forces"),
        plant.get_applied_spatial_force_input_port(),
    )
    return push_source


def AddStateLogger(
    *, builder: DiagramBuilder, plant: MultibodyPlant, log_period: float = 0.02
) -> VectorLogSink:
    """Add ``plant_state_log``, a VectorLogSink of the plant state ``[q; v]`` every
    ``log_period`` s."""
    state_log = LogVectorOutput(plant.get_state_output_port(), builder, log_period)
    state_log.set_name("plant_state_log")
    return state_log


def AddWalkVisualizer(
    *,
    builder: DiagramBuilder,
    scene_graph: SceneGraph,
    meshcat: Meshcat,
    footsteps: Sequence[Footstep],
    start: WalkStart,
    publish_period: float = 1.0 / 32.0,
) -> MeshcatVisualizer:
    """Add a MeshcatVisualizer of the illustration geometry (published every
    ``publish_period`` s), draw the target footholds and aim the camera at the walk."""
    params = MeshcatVisualizerParams(role=Role.kIllustration, publish_period=publish_period)
    visualizer = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat, params)
    draw_targets(meshcat, footsteps)
    aim_camera(meshcat, footsteps, start)
    return visualizer


# --------------------------------------------------------------------------------------
# Drawing
# --------------------------------------------------------------------------------------


def draw_targets(
    meshcat: Meshcat, footsteps: Sequence[Footstep], path: str = "/drake/walk"
) -> None:
    """Draw each footstep's target sole outline (a thin box, 1 mm above the ground, turned
    to the footstep's heading; blue for the left foot, orange for the right) under
    ``{path}/targets`` (:func:`~drake_manifold.visualization.meshcat.draw_footprints`)."""
    from drake_manifold.visualization.meshcat import FOOT_RGBA, draw_footprints

    draw_footprints(
        meshcat,
        f"{path}/targets",
        [(*step.target, step.heading) for step in footsteps],
        (SOLE_LENGTH, SOLE_WIDTH),
        [FOOT_RGBA[step.swing] for step in footsteps],
        [f"{k:03d}_{step.swing}" for k, step in enumerate(footsteps)],
    )


def aim_camera(meshcat: Meshcat, footsteps: Sequence[Footstep], start: WalkStart) -> None:
    """Point the Meshcat camera at the walk from the front left and above, close enough that
    the box around every sole outline (start and targets), up to the robot's height, fills
    most of the view (:func:`~drake_manifold.visualization.meshcat.aim_camera_at_box`)."""
    from drake_manifold.visualization.meshcat import aim_camera_at_box

    points = np.vstack([np.asarray(start.stance_xy), start.other_xy, *[f.xy for f in footsteps]])
    # A turned sole's outline reaches at most its half-diagonal from its centre.
    half_sole = np.full(2, np.hypot(SOLE_LENGTH, SOLE_WIDTH) / 2)
    lower = np.append(points.min(axis=0) - half_sole, 0.0)
    upper = np.append(points.max(axis=0) + half_sole, ROBOT_HEIGHT_M)
    aim_camera_at_box(meshcat, lower, upper, view="front", fill=0.8)


def draw_com_trace(meshcat: Meshcat, com: np.ndarray, path: str = "/drake/walk") -> None:
    """Draw the centre-of-mass trace ``com`` (``(N, 3)``, m, world) and its ground
    projection under ``{path}/com_trace`` and ``{path}/com_ground_trace``."""
    com = np.asarray(com, dtype=float)
    if len(com) < 2:
        return
    meshcat.SetLine(f"{path}/com_trace", com.T.copy(), 3.0, Rgba(0.1, 0.7, 0.2, 1.0))
    ground = com.copy()
    ground[:, 2] = 0.001
    meshcat.SetLine(f"{path}/com_ground_trace", ground.T.copy(), 2.0, Rgba(0.1, 0.5, 0.1, 1.0))
