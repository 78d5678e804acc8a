"""Quasi-static stepping skills of the KHR-1HV: leg swing and weight shift (d = 4 each).

Both skills solve the *same* Drake program (:class:`StepPoseProgram`), only with different
constraint values, so that the phases of a step meet without jumps:

    min_q  J(q) = (q_j - q_nom)^T W (q_j - q_nom) + rpy_torso^T W_t rpy_torso
    s.t.   stance sole flat at the world origin (6 equalities),
           other sole level at p, turned by psi, in the stance-sole frame (6 equalities),
           CoM ground projection at c (2 equalities, a ComInPolyhedronConstraint),
           left-leg / right-leg signed distance >= LEG_DISTANCE_MIN,
           joint limits.

``q_j`` are the 19 joint angles (:data:`~drake_manifold.humanoid.robot.model.JOINT_NAMES`), the
floating base (an ``RpyFloatingJoint`` here, so no unit-quaternion constraint is needed; the
torso stays near upright, far from the gimbal lock) is a decision variable of the program but
not part of a skill's pose: everything is relative to the stance sole.

- **Swing** ``x = (p, psi)`` (m, rad), the swing sole's position in the stance-sole frame
  and its yaw about the stance sole's z axis; ``c`` = the stance sole centre (0, 0).
- **Weight shift** ``x = (dx, dy, psi, s)``: ``p = (dx, dy, 0)``, the other sole flat on
  the ground, turned by ``psi``; ``c = (1 - s) (dx, dy)``, the fraction ``s`` of the way
  from the OTHER sole's
  centre (s = 0) to the STANCE sole's centre (s = 1). "Stance" is the foot that carries the
  weight at the end of the shift and stays down during the following swing.

So swing(dx, dy, 0, psi) and weight shift(dx, dy, psi, 1) are one and the same program
(tested). The
CoM is constrained in both programs, so the cost has no CoM term (it would be constant).

Cost weights (dimensionless cost, weights in 1/rad^2): :data:`JOINT_COST_WEIGHTS` per joint
(legs 1, arms 2 so the arms balance only a little, head 10 so it stays straight ahead) and
:data:`TORSO_COST_WEIGHTS` on the torso's roll and pitch relative to the stance sole and on
its yaw relative to the soles' mean heading, ``psi / 2`` in the stance-sole frame (30, 30,
3: upright first; over the regions the torso then stays within about 3 degrees of upright
and 5 degrees of the soles' mean heading). Measured from the mean heading, the cost is the
same whichever sole is the stance one, so that in double support the weight shift onto one
foot (s = 1) and the next step's weight shift away from it (s = 0) are one optimum: the
steps of a walk meet exactly, as the phases of a step do. The nominal pose is
:func:`~drake_manifold.humanoid.robot.model.nominal_pose`.

Stance foot: the program is built for the LEFT stance. Right-stance skills use the model's
exact mirror symmetry: the goal is mirrored (y -> -y, psi -> -psi, s unchanged), the
left-stance program
is solved and the pose mirrored back with :func:`~drake_manifold.humanoid.robot.model.mirror_pose`.
Their task maps and constraint checks use the right-foot kinematics directly.
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import CollisionFilterDeclaration, GeometrySet, Role, Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.inverse_kinematics import ComPositionConstraint, InverseKinematics
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.multibody.tree import JacobianWrtVariable, RpyFloatingJoint
from pydrake.systems.framework import DiagramBuilder
from scipy.spatial import ConvexHull

from drake_manifold.errors import InputError, as_array
from drake_manifold.humanoid.robot.model import (
    JOINT_NAMES,
    SOLE_SUPPORT_HALF_EXTENTS,
    TORSO_BODY,
    add_khr1hv,
    joint_position_indices,
    joint_velocity_indices,
    mirror_pose,
    nominal_pose,
    other_side,
    set_pose,
)
from drake_manifold.humanoid.skills.task_space import (
    REACH_LOWER_LEFT,
    REACH_S,
    REACH_UPPER_LEFT,
    REACH_Z,
    SWING_REGION_LEFT,
    TASK_NAMES,
    WEIGHT_SHIFT_REGION_LEFT,
    foothold_of,
    mirror_task,
    region_for,
    sole_yaw,
    sole_yaw_jacobian,
    wrap_angle,
)
from drake_manifold.skills.ik import DrakeIKSkill
from drake_manifold.skills.skill import OptimalPose, TaskRegion

# --- tolerances of the check on every returned pose -------------------------------------
#: Foothold position error (m): ``|p(q) - p_goal|``.
FOOTHOLD_TOL = 1e-6
#: Sole orientation error (rad): tilt of the other sole relative to the stance sole, and
#: its yaw's difference from the goal's.
SOLE_ANGLE_TOL = 1e-5
#: CoM ground projection error (m): ``|c(q) - c_goal|``.
COM_TOL = 1e-6
#: Smallest allowed signed distance between left-leg and right-leg collision geometry (m).
LEG_DISTANCE_MIN = 0.005
#: The CoM ground projection must be at least this far inside the support polygon (m).
COM_SUPPORT_MARGIN_MIN = 0.01
#: Allowed violation of the joint limits (rad).
JOINT_LIMIT_TOL = 1e-7

# --- solver settings ------------------------------------------------------------------------
#: SNOPT major optimality / feasibility tolerances: tight, so that the optimal pose is
#: reproducible and a smooth function of the goal.
SNOPT_OPTIMALITY_TOL = 1e-9
SNOPT_FEASIBILITY_TOL = 1e-10
IPOPT_TOL = 1e-10

# --- cost -------------------------------------------------------------------------------
#: Weight (1/rad^2) of each joint's deviation from the nominal pose, by joint kind.
JOINT_COST_WEIGHTS = {
    "hip_yaw": 1.0,
    "hip_roll": 1.0,
    "hip_pitch": 1.0,
    "knee": 1.0,
    "ankle_pitch": 1.0,
    "ankle_roll": 1.0,
    "shoulder_pitch": 2.0,
    "shoulder_roll": 2.0,
    "elbow": 2.0,
    "head_yaw": 10.0,
}
#: Weights (1/rad^2) of the torso's roll, pitch and yaw relative to the stance sole.
TORSO_COST_WEIGHTS = (30.0, 30.0, 3.0)

# Lever arms (m) of the points that fix a sole's orientation: a point on its x axis fixes
# yaw and pitch, a point on its y axis fixes roll.
_LEVER_X = 0.05
_LEVER_Y = 0.03


class StepPoseProgram:
    """The quasi-static pose program shared by both stepping skills, for one stance foot.

    Holds the program's model (the KHR-1HV on an ``RpyFloatingJoint``, in a diagram with
    its SceneGraph for the leg-distance constraint), adds the program's constraints and
    costs to an InverseKinematics (:meth:`add_to`, called by the skills'
    :meth:`~drake_manifold.skills.ik.DrakeIKSkill.build`) and moves its goal bounds
    (:meth:`set_targets`). Solving is :class:`~drake_manifold.skills.ik.DrakeIKSkill`'s job. Also
    hosts the kinematics used by the skills' task maps and checks (a separate plant context,
    so checks never disturb the program's context).
    """

    def __init__(self, stance: str = "left"):
        if stance not in ("left", "right"):
            raise InputError(f"stance must be 'left' or 'right', got {stance!r}")
        self.stance = stance
        self.other = other_side(stance)
        builder = DiagramBuilder()
        self.plant, self.scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
        self.model = add_khr1hv(self.plant)
        self.plant.AddJoint(
            RpyFloatingJoint(
                "base", self.plant.world_frame(), self.plant.GetFrameByName(TORSO_BODY)
            )
        )
        self.plant.Finalize()
        self._exclude_sole_spheres_from_distance()
        self.diagram = builder.Build()
        self._context = self.diagram.CreateDefaultContext()
        self.plant_context = self.plant.GetMyMutableContextFromRoot(self._context)
        # Separate contexts for the kinematics of task maps and checks.
        self._check_context = self.diagram.CreateDefaultContext()
        self._check_plant_context = self.plant.GetMyMutableContextFromRoot(self._check_context)
        self._check_sg_context = self.scene_graph.GetMyContextFromRoot(self._check_context)

        self.q_index = joint_position_indices(self.plant, self.model)
        self.v_index = joint_velocity_indices(self.plant, self.model)
        self.stance_sole = self.plant.GetFrameByName(f"{stance}_sole", self.model)
        self.other_sole = self.plant.GetFrameByName(f"{self.other}_sole", self.model)
        self.joint_lower = self.plant.GetPositionLowerLimits()[self.q_index]
        self.joint_upper = self.plant.GetPositionUpperLimits()[self.q_index]
        self.q_nominal = nominal_pose()
        self.joint_weights = np.array(
            [
                JOINT_COST_WEIGHTS[n.removeprefix("left_").removeprefix("right_")]
                for n in JOINT_NAMES
            ]
        )
        self._leg_geometry = self._leg_geometry_sides()

    # --- construction ---------------------------------------------------------------------
    def _exclude_sole_spheres_from_distance(self) -> None:
        # The corner spheres lie inside their foot box's footprint, so the foot boxes bound
        # the feet's distance; dropping the spheres from the leg-distance pairs keeps the
        # distance constraint cheap (9 pairs instead of 49). Ground contact is not modelled
        # here (there is no ground in this plant).
        inspector = self.scene_graph.model_inspector()
        spheres, others = [], []
        for gid in inspector.GetAllGeometryIds(Role.kProximity):
            (spheres if isinstance(inspector.GetShape(gid), Sphere) else others).append(gid)
        declaration = CollisionFilterDeclaration().ExcludeWithin(GeometrySet(spheres))
        declaration.ExcludeBetween(GeometrySet(spheres), GeometrySet(others))
        self.scene_graph.collision_filter_manager().Apply(declaration)

    def _leg_geometry_sides(self) -> dict:
        inspector = self.scene_graph.model_inspector()
        sides = {}
        for gid in inspector.GetAllGeometryIds(Role.kProximity):
            body = self.plant.GetBodyFromFrameId(inspector.GetFrameId(gid))
            sides[gid] = body.name().split("_")[0]
        return sides

    def add_to(self, ik: InverseKinematics, q, name_inequality) -> None:
        """Add the program's constraints and costs to ``ik`` (built on :attr:`plant` and
        :attr:`plant_context`; ``q`` its position variables). ``name_inequality(binding,
        name)`` names the inequality constraints. The goal bounds start at zero."""
        plant, world = self.plant, self.plant.world_frame()
        prog = ik.get_mutable_prog()
        inf = np.inf
        zero = np.zeros(3)
        # Stance sole flat at the origin, x forward: exactly 6 independent equalities
        # (origin 3, a point on its x axis: y and z, a point on its y axis: z), which keeps
        # the constraint Jacobian full rank (an orientation constraint with a zero angle
        # bound would be degenerate at the solution).
        ik.AddPositionConstraint(self.stance_sole, zero, world, zero, zero)
        ik.AddPositionConstraint(
            self.stance_sole, [_LEVER_X, 0, 0], world, [-inf, 0, 0], [inf, 0, 0]
        )
        ik.AddPositionConstraint(
            self.stance_sole, [0, _LEVER_Y, 0], world, [-inf, -inf, 0], [inf, inf, 0]
        )
        # Other sole level at p and turned by psi, in the stance-sole frame: its origin, the
        # y and z of a point on its x axis and the z of a point on its y axis (bounds per
        # solve, set_targets).
        self._other_origin = ik.AddPositionConstraint(
            self.other_sole, zero, self.stance_sole, zero, zero
        ).evaluator()
        self._other_x = ik.AddPositionConstraint(
            self.other_sole, [_LEVER_X, 0, 0], self.stance_sole, [-inf, 0, 0], [inf, 0, 0]
        ).evaluator()
        self._other_y = ik.AddPositionConstraint(
            self.other_sole, [0, _LEVER_Y, 0], self.stance_sole, [-inf, -inf, 0], [inf, inf, 0]
        ).evaluator()
        # CoM ground projection (x, y in the stance-sole frame) at c. A ComPositionConstraint
        # ties 3 extra variables r to the CoM, whose x, y bounds move per solve (the bounds of
        # a ComInPolyhedronConstraint cannot be updated from Python).
        self.com_vars = prog.NewContinuousVariables(3, "com")
        prog.AddConstraint(
            ComPositionConstraint(plant, None, self.stance_sole, self.plant_context),
            np.concatenate([q, self.com_vars]),
        )
        self._com = prog.AddBoundingBoxConstraint(
            np.zeros(2), np.zeros(2), self.com_vars[:2]
        ).evaluator()
        # Legs apart (smooth penalty formulation; pairs beyond bound + offset do not count).
        name_inequality(
            ik.AddMinimumDistanceLowerBoundConstraint(LEG_DISTANCE_MIN, 0.01), "legs_apart"
        )
        # Cost: deviation from the nominal crouch, torso upright and facing the soles' mean
        # heading (its yaw target moves with the goal, set_targets).
        prog.AddQuadraticErrorCost(np.diag(self.joint_weights), self.q_nominal, q[self.q_index])
        base = plant.GetJointByName("base", self.model)
        rpy = q[base.position_start() : base.position_start() + 3]
        self._torso_cost = prog.AddQuadraticErrorCost(
            np.diag(TORSO_COST_WEIGHTS), np.zeros(3), rpy
        ).evaluator()
        self._q_slots = prog.FindDecisionVariableIndices(q)
        self._com_slots = prog.FindDecisionVariableIndices(self.com_vars)
        self._num_vars = prog.num_vars()

    def set_targets(self, p_other: np.ndarray, yaw: float, com_xy: np.ndarray) -> None:
        """Move the goal bounds: the other sole at ``p_other`` (``(3,)``, m, stance-sole
        frame), level and turned by ``yaw`` (rad, about the stance sole's z axis, within
        90 degrees of 0), the CoM ground projection at ``com_xy`` (``(2,)``, m)."""
        p = np.asarray(p_other, dtype=float)
        c = np.asarray(com_xy, dtype=float)
        inf = np.inf
        self._other_origin.set_bounds(p, p)
        # The x-axis point's y fixes the yaw (its x is left free: fixing both would repeat
        # the origin's constraint and make the Jacobian rank deficient).
        y_lever = p[1] + _LEVER_X * np.sin(yaw)
        self._other_x.set_bounds([-inf, y_lever, p[2]], [inf, y_lever, p[2]])
        self._other_y.set_bounds([-inf, -inf, p[2]], [inf, inf, p[2]])
        self._com.set_bounds(c, c)
        # (r - r_d)^T W (r - r_d) = 1/2 r^T (2 W) r + (-2 W r_d)^T r + r_d^T W r_d.
        weights = np.diag(TORSO_COST_WEIGHTS)
        target = np.array([0.0, 0.0, 0.5 * yaw])
        self._torso_cost.UpdateCoefficients(
            2.0 * weights, -2.0 * weights @ target, float(target @ weights @ target)
        )

    def program_values(self, q: np.ndarray) -> np.ndarray:
        """The decision vector for joint angles ``q`` (``(19,)``): the plant positions with
        the stance sole at the origin, and the CoM variables at that pose's CoM."""
        z = np.zeros(self._num_vars)
        z[self._q_slots] = self.full_positions(q)
        z[self._com_slots] = self.plant.CalcCenterOfMassPositionInWorld(self._check_plant_context)
        return z

    # --- poses --------------------------------------------------------------------------------
    def full_positions(self, q: np.ndarray) -> np.ndarray:
        """Plant positions (base + joints) with joint angles ``q`` and the stance sole at the
        origin, ``(25,)``."""
        self._set_joints(q)
        set_pose(self.plant, self._check_plant_context, q, self.stance, model=self.model)
        return self.plant.GetPositions(self._check_plant_context).copy()

    # --- kinematics (separate context) --------------------------------------------------------
    def _set_joints(self, q: np.ndarray) -> None:
        # Always the same base pose (identity), so that results do not depend, even in the
        # last bits, on what this object computed before: solves are then reproducible
        # whichever worker runs them after whichever other job.
        positions = np.zeros(self.plant.num_positions())
        positions[self.q_index] = q
        self.plant.SetPositions(self._check_plant_context, positions)

    def relative_kinematics(self, q: np.ndarray, stance: str) -> dict:
        """Other-sole pose and CoM relative to the ``stance`` sole for joint angles ``q``.

        Returns ``X_SO`` (RigidTransform), ``com`` (``(3,)``, m, stance-sole frame).
        """
        self._set_joints(q)
        ctx = self._check_plant_context
        stance_frame = self.plant.GetFrameByName(f"{stance}_sole", self.model)
        other_frame = self.plant.GetFrameByName(f"{other_side(stance)}_sole", self.model)
        X_WS = stance_frame.CalcPoseInWorld(ctx)
        X_SO = other_frame.CalcPose(ctx, stance_frame)
        com = X_WS.inverse() @ self.plant.CalcCenterOfMassPositionInWorld(ctx)
        return {"X_SO": X_SO, "com": com}

    def relative_jacobians(
        self, q: np.ndarray, stance: str
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(dp/dq, dcom/dq, dyaw/dq)``, shapes ``(3, 19)``, ``(3, 19)`` and ``(19,)``: the
        other sole's origin, the CoM and the other sole's yaw (:func:`sole_yaw`) in the
        ``stance``-sole frame, differentiated with respect to the 19 joint angles."""
        self._set_joints(q)
        stance_frame = self.plant.GetFrameByName(f"{stance}_sole", self.model)
        other_frame = self.plant.GetFrameByName(f"{other_side(stance)}_sole", self.model)
        # Revolute joints: v = qdot, so the joint columns of the kV Jacobians are d/dq.
        spatial = self.plant.CalcJacobianSpatialVelocity(
            self._check_plant_context,
            JacobianWrtVariable.kV,
            other_frame,
            np.zeros(3),
            stance_frame,
            stance_frame,
        )[:, self.v_index]
        jc = self.plant.CalcJacobianCenterOfMassTranslationalVelocity(
            self._check_plant_context, JacobianWrtVariable.kV, stance_frame, stance_frame
        )
        R = other_frame.CalcPose(self._check_plant_context, stance_frame).rotation().matrix()
        return spatial[3:], jc[:, self.v_index], sole_yaw_jacobian(R, spatial[:3])

    def leg_distance(self, q: np.ndarray, max_distance: float = 1.0) -> float:
        """Smallest signed distance (m) between left-leg and right-leg collision geometry."""
        self._set_joints(q)
        query = self.scene_graph.get_query_output_port().Eval(self._check_sg_context)
        best = np.inf
        for pair in query.ComputeSignedDistancePairwiseClosestPoints(max_distance):
            if self._leg_geometry[pair.id_A] != self._leg_geometry[pair.id_B]:
                best = min(best, pair.distance)
        return float(best)


def support_polygon_margin(points_xy: np.ndarray, c: np.ndarray) -> float:
    """Signed distance (m) of ``c`` (``(2,)``) inside the convex hull of ``points_xy``
    (``(n, 2)``): positive inside, the distance to the nearest edge."""
    hull = ConvexHull(points_xy)
    # equations: [n, b] with unit outward normals n and n.x + b <= 0 inside.
    return float(np.min(-(hull.equations[:, :2] @ c + hull.equations[:, 2])))


def _sole_corners(X=None) -> np.ndarray:
    hx, hy = SOLE_SUPPORT_HALF_EXTENTS
    corners = np.array([[hx, hy, 0], [hx, -hy, 0], [-hx, -hy, 0], [-hx, hy, 0]], dtype=float)
    if X is None:
        return corners[:, :2]
    return (X @ corners.T).T[:, :2]


class _SteppingSkill(DrakeIKSkill):
    """What the swing and weight-shift skills share; subclasses define the task.

    A :class:`~drake_manifold.skills.ik.DrakeIKSkill` on the left-stance :class:`StepPoseProgram`
    (right-stance skills solve it by mirror symmetry). Its own constraint checks
    (:meth:`check_constraints`, in physical units) run on every returned pose.
    """

    joint_names = JOINT_NAMES
    _region_left: TaskRegion
    snopt_options = {
        "Major optimality tolerance": SNOPT_OPTIMALITY_TOL,
        "Major feasibility tolerance": SNOPT_FEASIBILITY_TOL,
        "Major iterations limit": 2000,
    }
    # The fallback is for the rare SNOPT failure near a feasible goal; max_iter bounds its
    # time on infeasible goals.
    ipopt_options = {"tol": IPOPT_TOL, "print_level": 0, "max_iter": 500}
    # The task error and the goal constraints are checked by check_constraints, in their own
    # units and tolerances (the weight-shift fraction s has no metric of its own).
    task_tolerance = None
    constraint_tolerance = FOOTHOLD_TOL
    # The shipped demos were made without accepting SNOPT's info 41 (IPOPT takes over).
    kkt_tolerance = None
    # The shipped sensitivities were differenced from SNOPT's solves. IPOPT's (12 ms a
    # solve) differ from them by up to 2.6e-3 (median 3e-6) but move the bench's swing RMSE
    # only from 1.00717e-3 to 1.00670e-3 deg: the 1440-demo charts are limited by their
    # interpolation, not by the solves' scatter, so the shipped ones stay reproducible.
    precise_solver = "snopt"

    def __init__(self, stance: str = "left"):
        if stance not in ("left", "right"):
            raise InputError(f"stance must be 'left' or 'right', got {stance!r}")
        self.stance = stance
        self.other = other_side(stance)
        # Always the left-stance program: right-stance skills solve by mirror symmetry.
        self.program = StepPoseProgram("left")
        self.region = region_for(self._region_left, stance, self.base_name)
        self.name = f"{self.base_name}_{stance}_stance"
        super().__init__(self.program.plant, self.program.plant_context)

    def build(self, ik, q) -> None:
        """The stepping program (:meth:`StepPoseProgram.add_to`)."""
        self.program.add_to(ik, q, self.name_inequality)

    def set_goal(self, x: np.ndarray) -> None:
        """Goal ``x`` of the LEFT-stance program (right-stance goals arrive mirrored)."""
        p, yaw, com = self._targets(x)
        self.program.set_targets(p, yaw, com)

    def program_values(self, q: np.ndarray) -> np.ndarray:
        return self.program.program_values(q)

    def initial_values(self, q_guess: np.ndarray) -> np.ndarray:
        return self.program.program_values(
            np.clip(q_guess, self.program.joint_lower, self.program.joint_upper)
        )

    def check_solution(self, q, x, z) -> tuple[list[str], dict]:
        """:meth:`check_constraints` of the left-stance program's pose ``q`` for goal ``x``."""
        margins = self._margins(q, x, "left")
        return constraint_violations(margins)[1], {"margins": margins}

    base_name = "step"

    # --- the task (subclasses) -------------------------------------------------------------
    def _targets(self, x: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
        """Other-sole position ``(3,)`` (m), yaw (rad) and CoM ground projection ``(2,)`` (m)
        for goal ``x``, in this skill's stance-sole frame."""
        raise NotImplementedError

    def _task_from(self, p: np.ndarray, yaw: float, com: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _task_jacobian_from(self, p, com, jp, jc, jyaw) -> np.ndarray:
        raise NotImplementedError

    def _support_points(self, X_SO: RigidTransform) -> np.ndarray:
        raise NotImplementedError

    # --- Skill interface --------------------------------------------------------------------
    def task_map(self, q: np.ndarray) -> np.ndarray:
        """Task value of pose(s) ``q``: ``(19,) -> (4,)`` or ``(N, 19) -> (N, 4)``."""
        q = self.check_pose(q)
        if q.ndim == 1:
            kin = self.program.relative_kinematics(q, self.stance)
            X_SO = kin["X_SO"]
            yaw = sole_yaw(X_SO.rotation().matrix())
            return self._task_from(X_SO.translation(), yaw, kin["com"])
        return np.array([self.task_map(qi) for qi in q]).reshape(len(q), self.task_dim)

    def task_jacobian(self, q: np.ndarray) -> np.ndarray:
        """``df/dq`` at one pose ``q`` (``(19,)``), shape ``(4, 19)`` (units of x per rad)."""
        q = as_array(q, "q", (self.joint_dim,))
        kin = self.program.relative_kinematics(q, self.stance)
        jp, jc, jyaw = self.program.relative_jacobians(q, self.stance)
        return self._task_jacobian_from(kin["X_SO"].translation(), kin["com"], jp, jc, jyaw)

    def is_reachable(self, x: np.ndarray) -> bool:
        """False for goals far beyond the leg's reach
        (:data:`~drake_manifold.humanoid.skills.task_space.REACH_LOWER_LEFT`)."""
        kind = self.base_name
        x_left = mirror_task(x, kind) if self.stance == "right" else np.asarray(x, dtype=float)
        foothold = foothold_of(x_left, kind)
        p, _, _ = self._targets(x_left)
        ok = bool(np.all(foothold >= REACH_LOWER_LEFT) and np.all(foothold <= REACH_UPPER_LEFT))
        ok = ok and REACH_Z[0] <= p[2] <= REACH_Z[1]
        if self.task_names[-1] == "s":
            ok = ok and REACH_S[0] <= x_left[3] <= REACH_S[1]
        return ok

    def default_initial_guess(self, x: np.ndarray) -> np.ndarray:
        """The nominal crouch (cold start), ``(19,)``."""
        return nominal_pose()

    def _solve(self, x: np.ndarray, q_init: np.ndarray | None) -> OptimalPose:
        guess = self.default_initial_guess(x) if q_init is None else q_init
        if self.stance == "left":
            return self._with_violation(self.solve_program(x, guess))
        pose = self.solve_program(mirror_task(x, self.base_name), mirror_pose(guess))
        # Back to the right stance: the pose mirrored, re-checked with right-foot kinematics.
        pose.goal = np.array(x, dtype=float)
        pose.q = mirror_pose(pose.q)
        margins = self.check_constraints(pose.q, x)
        violated = pose.details["program_violated"] + constraint_violations(margins)[1]
        pose.details["margins"] = margins
        # The KKT residual is mirror-invariant; the active set names the left-stance
        # program's constraints (joint names as in that program).
        pose.details["active_set_of"] = "the left-stance program this pose mirrors"
        pose.success = bool(pose.details["solver_accepted"] and not violated)
        pose.status = (
            pose.details["solver_status"]
            if pose.details["solver_accepted"]
            else (f"solver {pose.solver}: {pose.details['solver_status']}")
        )
        if violated:
            pose.status += "; violated: " + ", ".join(violated)
        return self._with_violation(pose)

    def _with_violation(self, pose: OptimalPose) -> OptimalPose:
        # The largest violation in the checks' own units (m, rad), program rows included.
        own = constraint_violations(pose.details["margins"])[0]
        pose.constraint_violation = max(pose.constraint_violation, own)
        return pose

    def check_constraints(self, q: np.ndarray, x: np.ndarray) -> dict:
        """Margins of every constraint of the program for pose ``q`` (``(19,)``) and goal ``x``.

        Keys: ``sole_tilt_rad`` (other sole versus stance sole), ``sole_yaw_rad`` (its yaw's
        difference from the goal's),
        ``foothold_error_m``, ``com_error_m`` (CoM ground projection versus its goal),
        ``com_support_margin_m`` (distance of the CoM projection inside the support polygon:
        the stance sole's contact rectangle when swinging, the hull of both soles when
        shifting weight), ``leg_distance_m`` (left-versus-right legs) and
        ``joint_limit_margin_rad`` (negative when a limit is exceeded). The stance sole is
        flat at the origin by construction (poses are relative to it).
        """
        q = as_array(q, "q", (self.joint_dim,))
        x = as_array(x, "goal x", (self.task_dim,))
        return self._margins(q, x, self.stance)

    def _margins(self, q: np.ndarray, x: np.ndarray, stance: str) -> dict:
        kin = self.program.relative_kinematics(q, stance)
        X_SO = kin["X_SO"]
        p_goal, yaw_goal, c_goal = self._targets(x)
        R = X_SO.rotation().matrix()
        com_xy = kin["com"][:2]
        return {
            # atan2 of the z axes' cross and dot products: accurate near zero tilt.
            "sole_tilt_rad": float(np.arctan2(np.hypot(R[0, 2], R[1, 2]), R[2, 2])),
            "sole_yaw_rad": abs(wrap_angle(sole_yaw(R) - yaw_goal)),
            "foothold_error_m": float(np.linalg.norm(X_SO.translation() - p_goal)),
            "com_error_m": float(np.linalg.norm(com_xy - c_goal)),
            "com_support_margin_m": support_polygon_margin(self._support_points(X_SO), com_xy),
            "leg_distance_m": self.program.leg_distance(q),
            "joint_limit_margin_rad": float(
                np.min(np.minimum(q - self.joint_lower, self.joint_upper - q))
            ),
        }

    def describe(self) -> dict:
        return {
            **super().describe(),
            "stance": self.stance,
            "right_stance_by": "mirror symmetry (mirror_pose, goal y -> -y, yaw -> -yaw)",
            "nominal_pose": nominal_pose().tolist(),
            "joint_cost_weights": self.program.joint_weights.tolist(),
            "torso_cost_weights_rpy": list(TORSO_COST_WEIGHTS),
            "torso_yaw_target": "the soles' mean heading (psi / 2 in the stance-sole frame)",
            "solver": "snopt (ipopt fallback)",
            "com_constraint": "ComPositionConstraint + bounds on its x, y variables",
            "snopt_optimality_tol": SNOPT_OPTIMALITY_TOL,
            "snopt_feasibility_tol": SNOPT_FEASIBILITY_TOL,
            "tolerances": {
                "foothold_m": FOOTHOLD_TOL,
                "sole_angle_rad": SOLE_ANGLE_TOL,
                "com_m": COM_TOL,
                "leg_distance_min_m": LEG_DISTANCE_MIN,
                "com_support_margin_min_m": COM_SUPPORT_MARGIN_MIN,
                "joint_limit_rad": JOINT_LIMIT_TOL,
            },
        }


def constraint_violations(margins: dict) -> tuple[float, list[str]]:
    """Largest violation (in the constraint's own unit) and the names of the violated
    constraints, for a :meth:`check_constraints` result."""
    excess = {
        "sole orientation": max(margins["sole_tilt_rad"], margins["sole_yaw_rad"]) - SOLE_ANGLE_TOL,
        "foothold": margins["foothold_error_m"] - FOOTHOLD_TOL,
        "CoM position": margins["com_error_m"] - COM_TOL,
        "CoM support margin": COM_SUPPORT_MARGIN_MIN - margins["com_support_margin_m"],
        "leg distance": LEG_DISTANCE_MIN - 1e-9 - margins["leg_distance_m"],
        "joint limits": -margins["joint_limit_margin_rad"] - JOINT_LIMIT_TOL,
    }
    violated = [name for name, e in excess.items() if e > 0]
    raw = {
        "sole orientation": max(margins["sole_tilt_rad"], margins["sole_yaw_rad"]),
        "foothold": margins["foothold_error_m"],
        "CoM position": margins["com_error_m"],
        "CoM support margin": max(0.0, COM_SUPPORT_MARGIN_MIN - margins["com_support_margin_m"]),
        "leg distance": max(0.0, LEG_DISTANCE_MIN - margins["leg_distance_m"]),
        "joint limits": max(0.0, -margins["joint_limit_margin_rad"]),
    }
    return float(max(raw.values())), violated


class SwingSkill(_SteppingSkill):
    """Leg swing: task ``x = (px, py, pz, psi)``, the swing sole's position (m) and yaw (rad)
    in the stance-sole frame.

    The stance sole is flat at the origin, the swing sole level at ``(px, py, pz)`` and
    turned by ``psi``, the CoM ground projection at the stance sole's centre. Region of
    support (left stance): :data:`~drake_manifold.humanoid.skills.task_space.SWING_REGION_LEFT`;
    for ``stance="right"`` the same with y and psi negated.
    """

    base_name = "swing"
    task_names = TASK_NAMES["swing"]
    _region_left = SWING_REGION_LEFT

    def _targets(self, x):
        x = np.asarray(x, dtype=float)
        return x[:3].copy(), float(x[3]), np.zeros(2)

    def _task_from(self, p, yaw, com):
        return np.array([p[0], p[1], p[2], yaw])

    def _task_jacobian_from(self, p, com, jp, jc, jyaw):
        return np.vstack([jp, jyaw])

    def _support_points(self, X_SO):
        return _sole_corners()


class WeightShiftSkill(_SteppingSkill):
    """Weight shift: task ``x = (dx, dy, psi, s)``, both soles flat on the ground.

    ``(dx, dy)`` (m) is the other sole's position in the stance-sole frame, ``psi`` (rad) its
    yaw; ``s`` places the
    CoM ground projection at ``(1 - s) (dx, dy)``: the fraction ``s`` of the way from the
    other sole's centre (s = 0) to the stance sole's centre (s = 1). The task map measures
    ``s`` as the CoM projection's progress along that segment. Region of support (left
    stance): :data:`~drake_manifold.humanoid.skills.task_space.WEIGHT_SHIFT_REGION_LEFT`; for
    ``stance="right"`` y and psi negated.
    """

    base_name = "weight_shift"
    task_names = TASK_NAMES["weight_shift"]
    _region_left = WEIGHT_SHIFT_REGION_LEFT

    def _targets(self, x):
        x = np.asarray(x, dtype=float)
        return np.array([x[0], x[1], 0.0]), float(x[2]), (1.0 - x[3]) * x[:2]

    def _task_from(self, p, yaw, com):
        o, c = np.asarray(p[:2]), np.asarray(com[:2])
        return np.array([o[0], o[1], yaw, 1.0 - (c @ o) / (o @ o)])

    def _task_jacobian_from(self, p, com, jp, jc, jyaw):
        o, c = p[:2], com[:2]
        jo, jcx = jp[:2], jc[:2]
        oo = o @ o
        # s = 1 - (c.o)/(o.o)
        ds = -((jcx.T @ o + jo.T @ c) * oo - (c @ o) * 2.0 * (jo.T @ o)) / oo**2
        return np.vstack([jo, jyaw, ds])

    def _support_points(self, X_SO):
        return np.vstack([_sole_corners(), _sole_corners(X_SO)])


__all__ = [
    "COM_SUPPORT_MARGIN_MIN",
    "COM_TOL",
    "FOOTHOLD_TOL",
    "JOINT_LIMIT_TOL",
    "LEG_DISTANCE_MIN",
    "SOLE_ANGLE_TOL",
    "StepPoseProgram",
    "SwingSkill",
    "WeightShiftSkill",
    "constraint_violations",
    "support_polygon_margin",
]
