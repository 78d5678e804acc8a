"""The Drake system of a KHR-1HV walk: the step planner on the learnt manifolds.

:class:`ManifoldStepPlanner` turns footsteps into desired joint states for the plant's PD
actuators, planning every step on the learnt skill manifolds alone
(:class:`~drake_manifold.humanoid.planning.step_planner.StepPlanner`; no optimiser in the
loop). It plans geodesic swings only when its step planner is told to
(``swing_mode="geodesic"``). Footstep sources are in
:mod:`drake_manifold.humanoid.planning.footsteps`, the diagram in
:mod:`drake_manifold.humanoid.systems.diagram`, the abstract state and its records in
:mod:`drake_manifold.humanoid.systems.planner_state`. Why the system works as it does:
docs/DESIGN.md §6.

Timing: step ``k`` (``k = 0, 1, ...``) starts at ``t_k = first_step_time + k T`` with
``T = weight_shift_duration + swing_duration + dwell_duration`` (weight shift, swing, then
a dwell holding the step's final pose); before ``t_0`` the initial pose is held
(docs/DESIGN.md §6.1). At each ``t_k`` the planner reads the plant's measured state and
plans step ``k`` to its world-frame target and heading expressed in the measured stance-sole
frame (a foothold ``(dx, dy, psi)``, :func:`target_in_sole_frame`), from the commanded
pose (docs/DESIGN.md §6.2). The set-points carry the static-torque feed-forward of
:class:`ServoDroopCompensation` unless ``compensate_droop=False`` (docs/DESIGN.md §6.3);
with ``reanchor=True`` each plan starts from the manifold's own pose of the commanded pose's
task value (the other sole's foothold ``(dx, dy, psi)`` and ``s``), the difference blended
out over the weight shift as ``delta (1 - smoothstep)`` (docs/DESIGN.md §6.4).

The ``footsteps`` input is an abstract value: all the walk's footsteps, a ``tuple`` of
:class:`~drake_manifold.humanoid.planning.footsteps.Footstep` in order (entry ``k`` is taken
at ``t_k``; a source may extend the tuple while the walk runs; docs/DESIGN.md §6.5).

With ``reactive=True`` a periodic update (100 Hz by default) measures the joint angles and
the capture point and hands them to the
:class:`~drake_manifold.humanoid.systems.reactive_control.ReactiveController`: past
``deviation_threshold``, or with the capture point ``capture_margin`` outside the phase's
support, the rest of the phase is re-planned on the learnt manifolds from the measured
pose's projection, toward the same target or a learnt-range foothold near the capture point
(not in the swing while the planned touch-down's double support holds the capture point).
Every re-plan is a :class:`~drake_manifold.humanoid.systems.planner_state.ReplanRecord`
(docs/DESIGN.md §6.6).

Frames and units: world x forward, y left, z up (the ground is z = 0); metres, radians,
seconds. Joint vectors of 19 entries are in
:data:`~drake_manifold.humanoid.robot.model.JOINT_NAMES` order unless stated otherwise; the
``desired_state`` output is in the plant's *actuator* order.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable, ModelInstanceIndex
from pydrake.systems.framework import (
    BasicVector,
    Context,
    InputPort,
    LeafSystem,
    OutputPort,
    State,
)
from pydrake.trajectories import PiecewisePolynomial

from drake_manifold.errors import InputError, as_array
from drake_manifold.humanoid.planning.reactive import capture_point
from drake_manifold.humanoid.robot.model import (
    JOINT_NAMES,
    TORSO_BODY,
    SoleFrames,
    actuator_joint_order,
    joint_position_indices,
    joint_velocity_indices,
    other_side,
    set_pose,
)
from drake_manifold.humanoid.skills.task_space import sole_yaw, wrap_angle
from drake_manifold.humanoid.systems.planner_state import PlannerState, ReplanRecord, StepRecord
from drake_manifold.humanoid.systems.reactive_control import (
    DEFAULT_CAPTURE_MARGIN_M,
    DEFAULT_CAPTURE_SWING_S,
    DEFAULT_DEVIATION_THRESHOLD_RAD,
    ReactiveController,
)

if TYPE_CHECKING:
    from drake_manifold.humanoid.planning.footsteps import Footstep
    from drake_manifold.humanoid.planning.step_planner import StepPlanner

__all__ = [
    "ManifoldStepPlanner",
    "ServoDroopCompensation",
    "desired_joint_states",
    "target_in_sole_frame",
]

_N = len(JOINT_NAMES)


def target_in_sole_frame(
    X_WS: RigidTransform, target_world: np.ndarray, heading: float = 0.0
) -> np.ndarray:
    """A world-frame ground target ``(2,)`` (m) and the swing sole's world heading
    ``heading`` (rad) as a foothold ``(dx, dy, psi)`` ``(3,)`` (m, m, rad) in the sole frame
    ``X_WS``: ``psi = wrap_angle(heading - yaw(X_WS))``, the yaw the planner turns the
    swing sole by relative to the stance sole.

    The target is taken at the sole's height (a foothold on the same ground), so a sole
    that sits a little into or above the ground, or is tilted slightly, does not shift it.
    """
    p_W = np.array([target_world[0], target_world[1], X_WS.translation()[2]])
    d = (X_WS.inverse() @ p_W)[:2]
    return np.array([d[0], d[1], wrap_angle(float(heading) - _yaw(X_WS))])


def _yaw(X: RigidTransform) -> float:
    """The yaw (rad) of a sole frame: its x axis' ground projection (``sole_yaw``)."""
    return sole_yaw(X.rotation().matrix())


def desired_joint_states(state: PlannerState, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:meth:`PlannerState.desired_joint_state` at each of ``times`` (``(n,)``, s) in one
    evaluation per trajectory: ``(q_d, v_d)``, each ``(n, 19)`` (rad, rad/s, JOINT_NAMES
    order), bit for bit the values of evaluating each time alone."""
    times = np.asarray(times, dtype=float)
    n = len(times)
    q = np.broadcast_to(state.q_hold, (n, _N)).copy()
    v = np.zeros((n, _N))
    traj = state.trajectory
    if traj is not None and n:
        on = (times >= traj.start_time()) & (times <= traj.end_time())
        if on.any():
            ts = times[on]
            q_on, v_on = traj.vector_values(ts).T, state.velocity.vector_values(ts).T
            blend = state.blend
            if blend is not None:
                near = ts <= blend.end_time()
                if near.any():
                    q_on[near] = q_on[near] + blend.vector_values(ts[near]).T
                    v_on[near] = v_on[near] + state.blend_velocity.vector_values(ts[near]).T
            q[on], v[on] = q_on, v_on
    offset = np.broadcast_to(state.offset_hold, (n, _N)).copy()
    if state.offset is not None and n:
        inside = (times >= state.offset.start_time()) & (times <= state.offset.end_time())
        if inside.any():
            offset[inside] = state.offset.vector_values(times[inside]).T
    return q + offset, v


class ServoDroopCompensation:
    """Static torque feed-forward through the servos' position set-points.

    A PD servo only produces torque from a tracking error: holding a pose against gravity
    it sags by ``u / K_p`` (about 0.01 rad in the stance hip and ankle rolls of the
    KHR-1HV in single support, which puts the swing foot about 4 mm off). This computes,
    for a commanded pose ``q``, joint torques ``u`` (N m) that hold it in static
    equilibrium, and the set-point offset ``u / K_p`` (rad) that makes the servos deliver
    them without sagging.

    The robot is placed with the stance sole flat at the world origin (gravity -z). Static
    equilibrium: ``0 = tau_g + [0; u] + sum_i J_i^T F_i``, ``tau_g`` the plant's generalised
    gravity forces, ``J_i`` the spatial-velocity Jacobian (world frame) of sole ``i``'s
    frame and ``F_i = [moment; force]`` the ground wrench on it at the sole centre. The six
    floating-base rows fix the wrenches, the 19 joint rows give ``u``:

    - single support (``"single"``, the swing phase): the stance sole's wrench alone;
    - double support (``"double"``, the weight shift): the least-squares wrench pair with
      moments weighted by ``1 / MOMENT_ARM**2``: the weight is split between the soles by
      the lever rule with the centres of pressure at the sole centres (on a CoM path
      between the sole centres exactly so), as a stiff flat contact bears it.

    A servo-level correction from the robot model only: the motion itself still comes
    from the learnt manifolds.
    """

    #: Length (m) that makes moments comparable with forces in the double-support split.
    MOMENT_ARM = 0.05

    def __init__(self, plant: MultibodyPlant, model: ModelInstanceIndex):
        self._plant = plant
        self._model = model
        self._context = plant.CreateDefaultContext()
        self._soles = SoleFrames(plant, model)
        torso = plant.GetBodyByName(TORSO_BODY, model)
        start = torso.floating_velocities_start_in_v()
        self._base_v = slice(start, start + 6)
        self._joint_v = joint_velocity_indices(plant, model)
        self._joint_q = joint_position_indices(plant, model)
        perm = actuator_joint_order(plant, model)
        kp = np.empty(_N)
        for a, j in zip(plant.GetJointActuatorIndices(model), perm, strict=True):
            kp[j] = plant.get_joint_actuator(a).get_controller_gains().p
        self.kp = kp  # (19,) N m / rad, JOINT_NAMES order
        w = np.array([1.0 / self.MOMENT_ARM**2] * 3 + [1.0] * 3)
        self._inverse_weights = np.concatenate([1.0 / w, 1.0 / w])

    def _jacobian(self, side: str) -> np.ndarray:
        world = self._plant.world_frame()
        return self._plant.CalcJacobianSpatialVelocity(
            self._context, JacobianWrtVariable.kV, self._soles[side], np.zeros(3), world, world
        )

    def torques(self, q: np.ndarray, stance: str, support: str = "single") -> np.ndarray:
        """Static joint torques ``(19,)`` (N m, JOINT_NAMES order) holding pose ``q`` on the
        ``stance`` sole (``support="single"``) or on both soles (``"double"``)."""
        q = as_array(q, "q", (_N,))
        if support not in ("single", "double"):
            raise InputError(f"support must be 'single' or 'double', got {support!r}")
        set_pose(
            self._plant, self._context, q, stance, model=self._model, position_indices=self._joint_q
        )
        tau_g = self._plant.CalcGravityGeneralizedForces(self._context)
        if support == "single":
            J = self._jacobian(stance)
            wrench = np.linalg.solve(J[:, self._base_v].T, -tau_g[self._base_v])
        else:
            J = np.vstack([self._jacobian(stance), self._jacobian(other_side(stance))])
            A = J[:, self._base_v].T  # (6, 12)
            AW = A * self._inverse_weights
            wrench = AW.T @ np.linalg.solve(AW @ A.T, -tau_g[self._base_v])
        return -(tau_g[self._joint_v] + J[:, self._joint_v].T @ wrench)

    def offsets(self, q: np.ndarray, stance: str, support: str = "single") -> np.ndarray:
        """Set-point offsets ``u / K_p`` ``(19,)`` (rad, JOINT_NAMES order) for pose ``q``."""
        return self.torques(q, stance, support) / self.kp


class ManifoldStepPlanner(LeafSystem):
    """Plans each step of a walk on the learnt manifolds and outputs the desired joint state.

    .. pydrake_system::

        name: ManifoldStepPlanner
        input_ports:
        - plant_state
        - footsteps
        output_ports:
        - desired_state

    Input ports:
        ``plant_state``: the plant's full state ``[q; v]`` (size ``nq + nv`` of ``plant``).
        ``footsteps`` (abstract): all the walk's footsteps, a ``tuple`` of
        :class:`~drake_manifold.humanoid.planning.footsteps.Footstep`; entry ``k`` is read
        at ``t_k``.

    Output port:
        ``desired_state``: ``[q_d; v_d]`` (size 38, the plant's actuator order; rad and
        rad/s) for the plant's ``get_desired_state_input_port(model)``. Its only
        prerequisites are time and the planner's abstract state.

    At ``t_k`` (see the module docstring) the planner measures the stance sole, expresses
    footstep ``k``'s world target and heading in it (the foothold ``(dx, dy, psi)``,
    :func:`target_in_sole_frame`) and calls
    ``step_planner.plan_step(q_start, stance, target)`` with ``q_start`` the commanded pose
    (the previous plan's final pose). ``q_d(t) = plan.trajectory(t_k, ...)(t) + offset(t)``,
    ``v_d(t)`` the trajectory's derivative; ``offset`` is the servo droop feed-forward
    (:class:`ServoDroopCompensation`, zero with ``compensate_droop=False``). With
    ``reactive`` a :class:`~drake_manifold.humanoid.systems.reactive_control.ReactiveController`
    also re-plans within a step (module docstring).

    Keyword Args:
        step_planner: the library planner on the learnt manifolds.
        plant: the (finalised) plant being controlled; private contexts of it serve to
            compute the measured sole poses and the feed-forward.
        model: the KHR-1HV model instance in ``plant``.
        q_initial: ``(19,)`` the initial commanded pose (held until ``first_step_time``).
        weight_shift_duration, swing_duration: duration of each phase (s, > 0).
        dwell_duration: time holding each step's final pose after the swing (s, >= 0).
        first_step_time: start of step 0 (s, > 0): the settling time.
        compensate_droop: add the static-torque set-point offsets.
        offset_samples: samples of the offsets per phase.
        reanchor: plan each step after the first from the manifold's own pose of the
            commanded pose's task value (``step_planner.initial_pose``) and blend the
            difference out over the weight shift, for planners whose chained plans drift
            in joint space (see the module docstring). Off: plan from the commanded pose.
        reactive: re-plan within a step from the measured state (module docstring).
        reactive_period, deviation_threshold, capture_margin, capture_swing_duration: the
            reactive controller's ``period`` (s, <= 0.01: >= 100 Hz), joint deviation that
            triggers a re-plan (rad), capture-point distance outside the support that
            triggers a new foothold (m; negative: that far inside the support's edges) and
            longest rest of a swing after a capture-point re-plan (s); see
            :class:`~drake_manifold.humanoid.systems.reactive_control.ReactiveController`.

    The plan, the trajectories, the per-step records (measured sole poses, targets,
    planning time) and the re-plans live in one abstract state (:class:`PlannerState`);
    read them with :meth:`get_state`.
    """

    def __init__(
        self,
        *,
        step_planner: StepPlanner,
        plant: MultibodyPlant,
        model: ModelInstanceIndex,
        q_initial: np.ndarray,
        weight_shift_duration: float = 1.0,
        swing_duration: float = 1.0,
        dwell_duration: float = 0.2,
        first_step_time: float = 0.3,
        compensate_droop: bool = True,
        offset_samples: int = 9,
        reanchor: bool = False,
        reactive: bool = False,
        reactive_period: float = 0.01,
        deviation_threshold: float = DEFAULT_DEVIATION_THRESHOLD_RAD,
        capture_margin: float = DEFAULT_CAPTURE_MARGIN_M,
        capture_swing_duration: float = DEFAULT_CAPTURE_SWING_S,
    ):
        super().__init__()
        self._planner = step_planner
        self._plant = plant
        self._model = model
        self._q_initial = as_array(q_initial, "q_initial", (_N,)).copy()
        for name, value in (
            ("weight_shift_duration", weight_shift_duration),
            ("swing_duration", swing_duration),
            ("first_step_time", first_step_time),
        ):
            if not (np.isfinite(value) and value > 0):
                raise InputError(f"{name} must be a positive number, got {value}")
        if not (np.isfinite(dwell_duration) and dwell_duration >= 0):
            raise InputError(f"dwell_duration must be >= 0 s, got {dwell_duration}")
        self.weight_shift_duration = float(weight_shift_duration)
        self.swing_duration = float(swing_duration)
        self.dwell_duration = float(dwell_duration)
        self.first_step_time = float(first_step_time)
        self.step_period = self.weight_shift_duration + self.swing_duration + self.dwell_duration
        self.compensate_droop = bool(compensate_droop)
        self.offset_samples = int(offset_samples)
        self.reanchor = bool(reanchor)
        self.reactive = bool(reactive)

        # Kinematics of the measured state, in a private context of the plant.
        self._plant_context = plant.CreateDefaultContext()
        self._soles = SoleFrames(plant, model)
        self._actuator_perm = actuator_joint_order(plant, model)
        self._joint_q = joint_position_indices(plant, model)
        self._nq = plant.num_positions()
        self._compensation = ServoDroopCompensation(plant, model)
        # The desired-state table of one planner state: (state, first step index, rows).
        self._time_step = float(plant.time_step())
        self._desired_table: tuple[PlannerState, int, np.ndarray] | None = None
        # Built (and its settings checked) whether or not it runs.
        self._reactive = ReactiveController(
            step_planner=step_planner,
            weight_shift_duration=weight_shift_duration,
            swing_duration=swing_duration,
            weight_shift_task=self.weight_shift_task,
            compensation=self._compensation if self.compensate_droop else None,
            offset_samples=offset_samples,
            period=reactive_period,
            deviation_threshold=deviation_threshold,
            capture_margin=capture_margin,
            capture_swing_duration=capture_swing_duration,
        )
        self._declare_ports_and_events()

    def _declare_ports_and_events(self) -> None:
        plant = self._plant
        # The initial pose is double support (the split does not depend on which sole is
        # called the stance).
        offset0 = np.zeros(_N)
        if self.compensate_droop:
            offset0 = self._compensation.offsets(self._q_initial, "left", "double")
        self._state_port = self.DeclareVectorInputPort(
            "plant_state", plant.num_positions() + plant.num_velocities()
        )
        self._footstep_port = self.DeclareAbstractInputPort("footsteps", AbstractValue.Make(()))
        self._state_index = self.DeclareAbstractState(
            AbstractValue.Make(
                PlannerState(step=0, q_hold=self._q_initial.copy(), offset_hold=offset0)
            )
        )
        self._desired_state_port = self.DeclareVectorOutputPort(
            "desired_state",
            2 * _N,
            self._calc_desired_state,
            prerequisites_of_calc={
                self.time_ticket(),
                self.abstract_state_ticket(self._state_index),
            },
        )
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            self.step_period, self.first_step_time, self._on_step_boundary
        )
        if self.reactive:
            # Half a period after the boundaries, so the two never coincide.
            self.DeclarePeriodicUnrestrictedUpdateEvent(
                self.reactive_period,
                self.first_step_time + 0.5 * self.reactive_period,
                self._on_reactive_tick,
            )

    # --- ports ----------------------------------------------------------------------------
    def get_plant_state_input_port(self) -> InputPort:
        """The ``plant_state`` input port (the plant's ``[q; v]``)."""
        return self._state_port

    def get_footsteps_input_port(self) -> InputPort:
        """The abstract ``footsteps`` input port (a tuple of footsteps)."""
        return self._footstep_port

    def get_desired_state_output_port(self) -> OutputPort:
        """The ``desired_state`` output port (``[q_d; v_d]``, actuator order)."""
        return self._desired_state_port

    # --- the reactive controller's settings ---------------------------------------------
    @property
    def reactive_controller(self) -> ReactiveController:
        """The :class:`~drake_manifold.humanoid.systems.reactive_control.ReactiveController`
        the periodic check delegates to (built even when ``reactive`` is off)."""
        return self._reactive

    @property
    def reactive_period(self) -> float:
        """Period of the reactive check (s)."""
        return self._reactive.period

    @property
    def deviation_threshold(self) -> float:
        """Joint deviation from the plan that triggers a reactive re-plan (rad)."""
        return self._reactive.deviation_threshold

    @property
    def capture_margin(self) -> float:
        """Capture-point distance outside the support that triggers a new foothold (m)."""
        return self._reactive.capture_margin

    @property
    def capture_swing_duration(self) -> float:
        """Longest rest of a swing after a capture-point re-plan (s)."""
        return self._reactive.capture_swing_duration

    # --- timing -----------------------------------------------------------------------
    def step_start_time(self, k: int) -> float:
        """``t_k``, the start time of step ``k`` (s)."""
        return self.first_step_time + k * self.step_period

    # --- state access -------------------------------------------------------------------
    def get_state(self, context: Context) -> PlannerState:
        """The planner's :class:`PlannerState` in ``context`` (this system's context)."""
        return context.get_abstract_state(int(self._state_index)).get_value()

    @staticmethod
    def planned_joint_state(planner_state: PlannerState, t: float):
        """``(q, v)`` of the commanded motion without the servo offset (the plan, plus the
        re-anchoring blend), each ``(19,)`` in JOINT_NAMES order (rad, rad/s), at time
        ``t`` (s); the held pose outside the trajectory."""
        return planner_state.planned_joint_state(t)

    @staticmethod
    def desired_joint_state(planner_state: PlannerState, t: float):
        """``(q_d, v_d)``: the plan plus the servo offset, each ``(19,)`` in JOINT_NAMES
        order (rad, rad/s), at time ``t`` (s)."""
        return planner_state.desired_joint_state(t)

    def _calc_desired_state(self, context: Context, output: BasicVector) -> None:
        # The plant evaluates this once per step, at t = k * time_step: a row of the table
        # of the planner state in effect (built once per state, when first evaluated) is
        # the same value as evaluating the trajectories there (docs/DESIGN.md §11.2).
        state, t = self.get_state(context), context.get_time()
        table = self._desired_table
        if table is None or table[0] is not state:
            table = self._desired_table = self._tabulate(state, t)
        _, k0, rows = table
        if self._time_step > 0.0:
            k = round(t / self._time_step) - k0
            if 0 <= k < len(rows) and (k + k0) * self._time_step == t:
                output.SetFromVector(rows[k])
                return
        q, v = state.desired_joint_state(t)
        perm = self._actuator_perm
        output.SetFromVector(np.concatenate([q[perm], v[perm]]))

    def _tabulate(self, state: PlannerState, t: float) -> tuple[PlannerState, int, np.ndarray]:
        """``(state, k0, rows)``: ``rows[i]`` (``(n, 38)``, actuator order) the desired state
        of ``state`` at the plant step time ``(k0 + i) * time_step`` from the first step at
        or after ``t`` (s) over one step period; no rows for a continuous plant."""
        dt = self._time_step
        if dt <= 0.0:
            return state, 0, np.empty((0, 2 * _N))
        k0 = int(np.ceil(t / dt - 1e-9))
        times = (k0 + np.arange(int(np.ceil(self.step_period / dt)) + 2)) * dt
        q, v = desired_joint_states(state, times)
        perm = self._actuator_perm
        return state, k0, np.hstack([q[:, perm], v[:, perm]])

    # --- kinematics of the measured state --------------------------------------------------
    def measured_sole_poses(self, plant_state: np.ndarray) -> dict[str, RigidTransform]:
        """World poses ``X_WS`` of both soles for a plant state ``[q; v]``."""
        self._plant.SetPositions(self._plant_context, np.asarray(plant_state)[: self._nq])
        return {s: self._soles[s].CalcPoseInWorld(self._plant_context) for s in ("left", "right")}

    def weight_shift_task(self, q: np.ndarray, stance: str) -> tuple[np.ndarray, float]:
        """The weight-shift task value of a double-support pose ``q`` (``(19,)``):
        ``(foothold (3,), s)``: the other sole's foothold ``(dx, dy, psi)`` in the
        ``stance``-sole frame (m, m, rad; ``psi`` its yaw about the stance sole's z axis)
        and the CoM ground projection's progress ``s = 1 - (c.o)/(o.o)`` from the other
        sole's centre (0) to the stance sole's (1), ``o = (dx, dy)``."""
        ctx = self._plant_context
        set_pose(self._plant, ctx, q, stance, model=self._model)
        X_WS = self._soles[stance].CalcPoseInWorld(ctx)
        X_SO = X_WS.inverse() @ self._soles[other_side(stance)].CalcPoseInWorld(ctx)
        c = X_WS.inverse() @ self._plant.CalcCenterOfMassPositionInWorld(ctx, [self._model])
        o, c = X_SO.translation()[:2], c[:2]
        foothold = np.array([o[0], o[1], sole_yaw(X_SO.rotation().matrix())])
        return foothold, float(1.0 - (c @ o) / (o @ o))

    def measured_balance(self, plant_state: np.ndarray, stance: str):
        """The measured CoM state in the ``stance``-sole frame: ``(capture point (2,),
        other sole centre (2,), CoM (3,))`` (m), from a plant state ``[q; v]``."""
        ctx = self._plant_context
        self._plant.SetPositionsAndVelocities(ctx, np.asarray(plant_state))
        models = [self._model]
        com = self._plant.CalcCenterOfMassPositionInWorld(ctx, models)
        v = self._plant.CalcCenterOfMassTranslationalVelocityInWorld(ctx, models)
        X_WS = self._soles[stance].CalcPoseInWorld(ctx)
        X_WO = self._soles[other_side(stance)].CalcPoseInWorld(ctx)
        X_SW = X_WS.inverse()
        com_S = X_SW @ com
        v_S = X_SW.rotation() @ v
        cp = capture_point(com_S, v_S, max(float(com_S[2]), 0.05))
        return cp, (X_SW @ X_WO).translation()[:2], com_S

    # --- per-step planning ------------------------------------------------------------------
    def _offsets_over_step(self, traj, stance: str, t0: float):
        """Servo offsets sampled over the weight shift (double support from ``t0``) and the
        swing (single support on the stance sole): a first-order hold, and the last value."""
        n = self.offset_samples
        t_ws = t0 + self.weight_shift_duration
        times = np.concatenate(
            [
                np.linspace(t0, t_ws, n),
                np.linspace(t_ws, t_ws + self.swing_duration, n)[1:],
            ]
        )
        values = np.empty((len(times), _N))
        comp = self._compensation
        for i, t in enumerate(times):
            q = traj.value(t).ravel()
            values[i] = comp.offsets(q, stance, "double" if t < t_ws else "single")
        return PiecewisePolynomial.FirstOrderHold(times, values.T.copy()), values[-1]

    def _reanchored(self, q_start: np.ndarray, stance: str, t: float):
        """The re-anchored start of a step at ``t`` (s): ``(q_plan, blend, blend_velocity,
        drift (rad))``, the manifold's own pose of ``q_start``'s task value and the blend
        of the difference over the weight shift."""
        foothold, s = self.weight_shift_task(q_start, stance)
        q_plan = np.asarray(self._planner.initial_pose(stance, foothold, s))
        delta = q_start - q_plan
        t_ws = t + self.weight_shift_duration
        zero = np.zeros((_N, 2))
        blend = PiecewisePolynomial.CubicHermite(
            [t, t_ws], np.column_stack([delta, np.zeros(_N)]), zero
        )
        return q_plan, blend, blend.derivative(1), float(np.max(np.abs(delta)))

    def _on_step_boundary(self, context: Context, state: State) -> None:
        current = self.get_state(context)
        k = current.step
        t = context.get_time()
        soles = self.measured_sole_poses(self._state_port.Eval(context))
        sole_positions = {s: X.translation().copy() for s, X in soles.items()}
        port = self._footstep_port
        footsteps = port.Eval(context) if port.HasValue(context) else ()
        if k >= len(footsteps):
            # No step left: keep holding (the commanded pose); only record the measured soles.
            record = StepRecord(k, t, None, None, None, None, sole_positions)
            new = PlannerState(
                step=k + 1,
                q_hold=np.array(current.q_hold, dtype=float),
                offset_hold=current.offset_hold,
                records=(*current.records, record),
                replans=current.replans,
            )
        else:
            new = self._plan_step_at(current, t, footsteps[k], soles, sole_positions)
        state.get_mutable_abstract_state(int(self._state_index)).set_value(new)

    def _plan_step_at(
        self,
        current: PlannerState,
        t: float,
        step: Footstep,
        soles: dict[str, RigidTransform],
        sole_positions: dict[str, np.ndarray],
    ) -> PlannerState:
        """The state after planning footstep ``step`` (step ``current.step``) at ``t`` (s)
        from the measured soles ``soles`` (world poses)."""
        k = current.step
        X_WS = soles[step.stance]
        target = target_in_sole_frame(X_WS, step.xy, step.heading)
        replans = current.replans
        if self.reactive:
            boundary: ReplanRecord | None
            target, boundary = self._reactive.boundary_target(t, k, target, step.stance)
            if boundary is not None:
                replans = (*replans, boundary)
        # The commanded pose now: the previous plan's last pose (or the initial pose).
        q_start = np.array(current.q_hold, dtype=float)
        start = time.perf_counter()
        q_plan, blend, blend_velocity, drift, anchor_time = q_start, None, None, 0.0, 0.0
        if self.reanchor and current.plan is not None:
            q_plan, blend, blend_velocity, drift = self._reanchored(q_start, step.stance, t)
            anchor_time = time.perf_counter() - start
        plan = self._planner.plan_step(q_plan, step.stance, target)
        elapsed = time.perf_counter() - start
        traj = plan.trajectory(t, self.weight_shift_duration, self.swing_duration)
        start = time.perf_counter()
        if self.compensate_droop:
            offset, offset_end = self._offsets_over_step(traj, step.stance, t)
        else:
            offset, offset_end = None, np.zeros(_N)
        compensation = time.perf_counter() - start
        record = StepRecord(
            step=k,
            time_s=t,
            stance=step.stance,
            target_world=step.xy,
            target_heading_rad=step.heading,
            target_in_stance=np.asarray(target, dtype=float),
            stance_sole_pose=np.array([*X_WS.translation(), _yaw(X_WS)]),
            sole_positions=sole_positions,
            planning_time_s=elapsed,
            planner_time_s=float(plan.planner_time_s),
            weight_shift_time_s=float(plan.weight_shift.planner_time_s),
            swing_time_s=float(plan.swing.planner_time_s),
            compensation_time_s=compensation,
            warnings=tuple(str(w) for w in getattr(plan, "warnings", ())),
            reanchor_rad=drift,
            reanchor_time_s=anchor_time,
        )
        return PlannerState(
            step=k + 1,
            q_hold=np.asarray(plan.final_pose, dtype=float).copy(),
            offset_hold=offset_end,
            trajectory=traj,
            velocity=traj.derivative(1),
            offset=offset,
            blend=blend,
            blend_velocity=blend_velocity,
            plan=plan,
            records=(*current.records, record),
            stance=step.stance,
            step_start=t,
            target=np.asarray(target, dtype=float).copy(),
            planned_target=np.asarray(target, dtype=float).copy(),
            replans=replans,
        )

    # --- reactive re-planning -------------------------------------------------------------
    def _on_reactive_tick(self, context: Context, state: State) -> None:
        current = self.get_state(context)
        t = context.get_time()
        phase = self._reactive.phase_at(current, t)
        if phase is None:
            return
        x = self._state_port.Eval(context)
        q_measured = np.asarray(x)[self._joint_q]
        cp, other, _ = self.measured_balance(x, current.stance)
        new = self._reactive.react(current, t, phase, q_measured, cp, other)
        if new is not None:
            state.get_mutable_abstract_state(int(self._state_index)).set_value(new)
