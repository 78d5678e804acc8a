"""A skill whose optimiser is a Drake InverseKinematics program: the solver plumbing, once.

:class:`DrakeIKSkill` owns everything a skill solved by Drake shares: SNOPT with IPOPT as
the fallback and their tolerances, when SNOPT's "info 41" counts as a success, the time
inside the solvers' ``Solve`` calls, the re-check of every returned pose against every
constraint of the program, the active inequality set and the KKT optimality residual. A
new skill writes only its model, its costs and constraints (:meth:`DrakeIKSkill.build`),
how a goal moves the goal constraint's bounds (:meth:`DrakeIKSkill.set_goal`), its task map
and Jacobian, and its region. Rationale: docs/DESIGN.md §9.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.solvers import IpoptSolver, LinearCost, QuadraticCost, SnoptSolver, SolverOptions

from drake_manifold.errors import InputError
from drake_manifold.skills._kkt_sensitivity import OptimumSensitivity
from drake_manifold.skills.program_rows import (
    HESSIAN_STEP,
    TASK_STEP,
    MarginLayout,
    ProgramRows,
    block_values,
    bounds_unchanged,
    cost_block_gradient,
    linear_matrix,
    named_bound_entries,
)
from drake_manifold.skills.skill import OptimalPose, Skill

if TYPE_CHECKING:  # imported when a skill is built: planners need not load Drake's IK
    from pydrake.multibody.inverse_kinematics import InverseKinematics

#: SNOPT's "current point cannot be improved" exit (a precision limit, not a failure per se).
SNOPT_INFO_CANNOT_IMPROVE = 41

#: IPOPT's default ``bound_relax_factor``: it relaxes every bound and inequality by this
#: (relative to ``max(1, |bound|)``) and may return a pose that far outside a binding one.
IPOPT_DEFAULT_BOUND_RELAX = 1e-8


@dataclass
class ConstraintRows:
    """Every constraint row of the program evaluated at one decision vector ``z``.

    ``value``/``lower``/``upper``: ``(m,)``; ``jacobian``: ``(m, n_z)`` (only when asked);
    ``names``: the row's constraint name (joint-limit rows: the joint's name).
    """

    value: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    names: list[str]
    joint_limit: np.ndarray
    jacobian: np.ndarray | None = None

    @property
    def equality(self) -> np.ndarray:
        return self.lower == self.upper

    @property
    def violation(self) -> float:
        """Largest bound violation over every row (0 when all hold), in the rows' units."""
        if not len(self.value):
            return 0.0
        gap = np.maximum(self.lower - self.value, self.value - self.upper)
        return float(max(np.max(gap), 0.0))


def _recorded_solver_failures(record: logging.LogRecord) -> bool:
    """Drops Drake's "IPOPT terminated after exceeding the maximum iteration limit" line:
    every attempt's status is in the returned pose (``details["attempts"]``), and a sweep of
    hard goals would otherwise print it once per goal."""
    return not record.getMessage().startswith("IPOPT terminated after exceeding the maximum")


class DrakeIKSkill(OptimumSensitivity, Skill):
    """A skill solved by a Drake :class:`~pydrake.multibody.inverse_kinematics.InverseKinematics`.

    **What a subclass writes** (everything else is this class's job):

    - class attributes ``name`` (str), ``task_names`` (length ``d``) and ``region``
      (:class:`~drake_manifold.skills.skill.TaskRegion`); optionally ``joint_names`` (the pose's
      ``D`` joints, default: every one-position joint of the plant in position order);
    - ``__init__`` builds its plant and calls ``super().__init__(plant)`` (a finalized
      ``MultibodyPlant``; pass ``plant_context`` when the plant lives in a diagram, e.g.
      for distance constraints);
    - :meth:`build` ``(ik, q)``: add the costs and constraints (called once, when the
      program is built; ``ik`` is the InverseKinematics, ``q`` its position variables).
      Name the inequality constraints with :meth:`name_inequality` so that active sets and
      margins say which is which;
    - :meth:`set_goal` ``(x)``: move the goal constraint's bounds to goal ``x`` (``(d,)``);
    - :meth:`task_map` ``(q)`` and :meth:`task_jacobian` ``(q)`` (see :class:`Skill`).

    Optional hooks: :meth:`program_values` (the full decision vector for a pose, when the
    program has variables besides the pose, e.g. a floating base), :meth:`initial_values`
    (the warm start), :meth:`check_solution` (extra checks on every returned pose),
    :meth:`default_initial_guess`, :meth:`is_reachable`.

    **What this class does on every solve**: set the goal, warm-start, run the solvers in
    order (``solver`` first, the other as fallback; SNOPT options :attr:`snopt_options`,
    IPOPT options :attr:`ipopt_options`), time only their ``Solve`` calls
    (``solver_time_s``), and re-check the returned pose: every constraint row of the
    program within :attr:`constraint_tolerance`, the task error ``||f(q) - x||`` within
    :attr:`task_tolerance`, and :meth:`check_solution`. A solve is a success when the solver
    reports success, or when SNOPT stops with info 41 ("cannot be improved") and the KKT
    residual is at most :attr:`kkt_tolerance` (``None``: never), and the re-check passes.

    Every returned :class:`~drake_manifold.skills.skill.OptimalPose` carries in ``details``:

    - ``"kkt_residual"`` (float): the first-order optimality residual. With ``g`` the
      gradient of the cost in the decision variables and ``A`` the Jacobian of the equality
      rows and of the ACTIVE inequality rows, ``||(I - A⁺A) g|| / 2``: the part of the
      cost gradient no multiplier can balance. Halved so that a cost ``||q - q_c||²`` under
      an equality ``f(q) = x`` and no active inequality gives ``||(I - J⁺J)(q - q_c)||``.
    - ``"kkt_dual_violation"`` (float): how negative the least-squares multipliers of the
      active inequalities are (0 when every active inequality pushes the right way).
    - ``"active_set"`` (sorted list of str): the inequality constraints whose margin is at
      most :attr:`active_tol` at the solution; joint limits are named
      ``"joint_lower:<joint>"`` / ``"joint_upper:<joint>"``, other inequalities by the
      name given to :meth:`name_inequality` (unnamed ones by their evaluator's class).
    - ``"attempts"`` (list of str): each solver tried, its status and its info code.

    :meth:`constraint_margins` ``(q)`` gives every inequality's margin (``>= 0`` feasible).

    **Derived from the program** (nothing for a subclass to write; the crease planner and
    the sensitivity chart use them, docs/DESIGN.md §10.12, §14): the batched margins
    :meth:`margin_array`, their gradients :meth:`margin_gradients` and Hessians
    :meth:`margin_hessians`, the cost gradient :meth:`cost_gradient` in the pose (``(D,)`` or
    ``(N, D)``) and the optimum's ``dq*/dx`` :meth:`optimum_sensitivity`, all read from the
    program's own bindings: linear constraints and quadratic/linear costs in closed form
    over a whole batch, any other binding with Drake's AutoDiff evaluation.
    :attr:`active_tol` decides active sets here and in the crease code.

    **Names that are the base's** (a subclass must not assign or redefine them): the
    attributes ``plant``, ``plant_context``, ``solver_name``, ``ik``, ``q_vars``, ``prog``,
    ``pose_index`` (``joint_names``, ``joint_lower``, ``joint_upper`` may be set as class
    attributes), the methods above and below, and every private name starting with
    ``_program_`` (besides ``_solve``, ``_solve_precise`` and ``_outcome``). A subclass's
    own private helpers may use any other name.
    """

    #: SNOPT options (tight, so that the optimal pose is reproducible and smooth in ``x``;
    #: SNOPT holds linear constraints and bounds to its *minor* feasibility tolerance).
    snopt_options: ClassVar[dict] = {
        "Major optimality tolerance": 1e-10,
        "Major feasibility tolerance": 1e-12,
        "Minor feasibility tolerance": 1e-12,
    }
    #: IPOPT options (the fallback). Unless they set ``bound_relax_factor``, IPOPT runs
    #: without bound relaxation when :attr:`constraint_tolerance` is tighter than IPOPT's
    #: default relaxation (see :meth:`effective_ipopt_options`).
    ipopt_options: ClassVar[dict] = {"tol": 1e-12}
    #: The solver a precise solve runs first (``solve(..., precise=True)``, which the
    #: sensitivities' central differences use): IPOPT's Newton steps meet its ``tol``, so
    #: its poses repeat to ~1e-12 rad from different warm starts, where SNOPT's stop
    #: within ~1e-8 of each other (docs/DESIGN.md §14).
    precise_solver: ClassVar[str] = "ipopt"
    #: Largest accepted task error ``||f(q) - x||`` (task units; None: left to
    #: :meth:`check_solution`).
    task_tolerance: float | None = 1e-9
    #: Largest accepted violation of any constraint row of the program (the rows' units).
    constraint_tolerance: float = 1e-9
    #: Largest KKT residual with which SNOPT's info 41 counts as a success (None: never).
    kkt_tolerance: float | None = 1e-7
    #: Inequality rows with a margin up to this are active (the rows' units).
    active_tol: float = 1e-6

    def __init__(self, plant, plant_context=None, *, solver: str = "snopt"):
        if solver not in ("snopt", "ipopt"):
            raise InputError(f"solver must be 'snopt' or 'ipopt', got {solver!r}")
        if not plant.is_finalized():
            raise InputError("DrakeIKSkill needs a finalized MultibodyPlant")
        self.plant = plant
        self.plant_context = plant_context or plant.CreateDefaultContext()
        self.solver_name = solver
        #: True inside a precise solve (:meth:`_solve_precise`): :attr:`precise_solver` first.
        self._program_precise = False
        self._program_set_joints()
        from pydrake.multibody.inverse_kinematics import InverseKinematics

        self.ik = InverseKinematics(plant, self.plant_context, with_joint_limits=True)
        self.q_vars = self.ik.q()
        self.prog = self.ik.get_mutable_prog()
        # Keep the evaluators alive: pybind11 then hands back the same Python objects, so
        # bindings can be recognised by identity.
        self._program_limit_evaluators = [
            b.evaluator() for b in self.prog.bounding_box_constraints()
        ]
        self._program_inequality_names: list[tuple[object, str]] = []
        #: Compiled margins by requested names, the cost's affine gradient ("cost") and the
        #: decision vector of the zero pose ("z0"); after every solve's set_goal only the
        #: margin layouts whose bindings kept their bounds stay (:attr:`_program_layout_bounds`).
        self._program_layouts: dict = {}
        #: Per margin layout, ``(evaluator, lower, upper)`` of the bindings it was compiled from.
        self._program_layout_bounds: dict = {}
        #: Whether :meth:`task_jacobians` differences the task map (decided at first use).
        self._program_task_choice: bool | None = None
        self.build(self.ik, self.q_vars)
        self._program_q_slots = self.prog.FindDecisionVariableIndices(self.q_vars)
        self._program_pose_columns = np.asarray(self._program_q_slots)[self.pose_index]
        self._program_rows = self._program_collect_rows()
        self._program_costs = [
            (b, np.asarray(self.prog.FindDecisionVariableIndices(b.variables())))
            for b in self.prog.GetAllCosts()
        ]
        self._program_solvers = self._program_make_solvers()

    # --- what a subclass writes -------------------------------------------------------------
    def build(self, ik: InverseKinematics, q) -> None:
        """Add the skill's costs and constraints to ``ik`` (``q``: its position variables).

        Called once, from ``__init__``. Keep the goal constraint's binding (``self.goal =
        ik.AddPositionConstraint(...)``) for :meth:`set_goal`.
        """
        raise NotImplementedError(f"{type(self).__name__} must define build(self, ik, q)")

    def set_goal(self, x: np.ndarray) -> None:
        """Move the goal constraint's bounds to the checked goal ``x`` (``(d,)``)."""
        raise NotImplementedError(f"{type(self).__name__} must define set_goal(self, x)")

    # --- helpers for build ------------------------------------------------------------------
    def name_inequality(self, binding, name: str):
        """Name an inequality constraint binding (for ``active_set`` and margins); returns it."""
        if not name or ":" in name:
            raise InputError(f"inequality names must be non-empty without ':', got {name!r}")
        binding.evaluator().set_description(name)
        self._program_inequality_names.append((binding.evaluator(), name))
        return binding

    # --- optional hooks ---------------------------------------------------------------------
    def program_values(self, q: np.ndarray) -> np.ndarray:
        """The program's decision vector for pose ``q`` (``(D,)``): the plant's default
        positions with the pose's joints set; other variables 0. Override when the program
        has variables whose values follow from the pose (e.g. a floating base)."""
        z = np.zeros(self.prog.num_vars())
        positions = self.plant.GetDefaultPositions().copy()
        positions[self.pose_index] = q
        z[self._program_q_slots] = positions
        return z

    def initial_values(self, q_guess: np.ndarray) -> np.ndarray:
        """The solvers' initial decision vector for the warm start ``q_guess`` (``(D,)``)."""
        return self.program_values(q_guess)

    def check_solution(self, q: np.ndarray, x: np.ndarray, z: np.ndarray) -> tuple[list[str], dict]:
        """Extra checks of a returned pose: ``(names of violated checks, details)``."""
        return [], {}

    # --- Skill interface --------------------------------------------------------------------
    def _solve(self, x: np.ndarray, q_init: np.ndarray | None) -> OptimalPose:
        guess = self.default_initial_guess(x) if q_init is None else q_init
        return self.solve_program(x, guess)

    def _solve_precise(self, x: np.ndarray, q_init: np.ndarray | None) -> OptimalPose:
        """:meth:`_solve` (a subclass's own, if it has one) with :attr:`precise_solver` run
        first and the other solver as fallback."""
        self._program_precise = True
        try:
            return self._solve(x, q_init)
        finally:
            self._program_precise = False

    def solve_program(self, x: np.ndarray, q_guess: np.ndarray) -> OptimalPose:
        """One solve of the program for goal ``x`` warm-started at ``q_guess`` (no input
        checks and no call timing: :meth:`Skill.solve` adds those): :attr:`solver_name`
        first (:attr:`precise_solver` in a precise solve), the other as fallback."""
        self.set_goal(x)
        self._program_forget_moved_bounds()
        z0 = self.initial_values(q_guess)
        attempts, solver_time = [], 0.0
        drake_log = logging.getLogger("drake")
        drake_log.addFilter(_recorded_solver_failures)
        try:
            for name in self._program_solver_order():
                start = time.perf_counter()
                result = self._program_solvers[name].Solve(self.prog, z0, self._program_options)
                solver_time += time.perf_counter() - start
                outcome = self._outcome(name, result, x)
                attempts.append(outcome)
                if outcome["success"]:
                    break
        finally:
            drake_log.removeFilter(_recorded_solver_failures)
        outcome = attempts[-1]
        return OptimalPose(
            goal=np.array(x, dtype=float),
            q=outcome["q"],
            success=outcome["success"],
            solver=outcome["solver"],
            status=outcome["status"],
            cost=outcome["cost"],
            solve_time_s=float("nan"),
            constraint_violation=outcome["violation"],
            details={
                "kkt_residual": outcome["kkt"]["residual"],
                "kkt_dual_violation": outcome["kkt"]["dual_violation"],
                "active_set": outcome["kkt"]["active_set"],
                "solver_accepted": outcome["accepted"],
                "solver_status": outcome["solver_status"],
                "attempts": [a["summary"] for a in attempts],
                **outcome["check_details"],
            },
            solver_time_s=solver_time,
        )

    def constraint_margins(self, q: np.ndarray) -> dict[str, float]:
        """Margin of every inequality of the program at pose ``q`` (``(D,)``): ``>= 0`` when
        it holds. Joint limits as ``"joint_lower:<joint>"``/``"joint_upper:<joint>"``
        (radians or metres), other inequalities by name (the smallest over their rows)."""
        q = self.check_pose(q)
        return self._program_inequality_margins(self.evaluate_rows(self.program_values(q)))

    def kkt(self, z: np.ndarray, rows: ConstraintRows | None = None) -> dict:
        """KKT residual, multiplier-sign violation and active set at decision vector ``z``
        (``rows``: :meth:`evaluate_rows` at ``z`` with Jacobians, when already computed)."""
        rows = rows if rows is not None else self.evaluate_rows(z, jacobian=True)
        active, names = self._program_active_rows(rows)
        gradient = self._program_cost_gradient(z)
        eq = rows.equality & np.isfinite(rows.lower)
        # Sign each active row so that its multiplier must be >= 0: at a lower bound the
        # cost gradient points into the row's gradient, at an upper bound against it.
        sign = np.where(active == 1, 1.0, -1.0)
        ineq = active != 0
        matrix = np.vstack([rows.jacobian[eq], sign[ineq, None] * rows.jacobian[ineq]])
        if len(matrix):
            multipliers, *_ = np.linalg.lstsq(matrix.T, gradient, rcond=None)
            residual = gradient - matrix.T @ multipliers
            dual = multipliers[int(eq.sum()) :]
        else:
            residual, dual = gradient, np.zeros(0)
        return {
            "residual": float(np.linalg.norm(residual) / 2.0),
            "dual_violation": float(max(0.0, -dual.min())) if dual.size else 0.0,
            "active_set": sorted(set(names)),
        }

    def evaluate_rows(self, z: np.ndarray, jacobian: bool = False) -> ConstraintRows:
        """Every constraint row of the program at decision vector ``z`` (``(n_z,)``)."""
        values, lowers, uppers, names, limit, jacs = [], [], [], [], [], []
        for rows in self._program_rows:
            evaluator = rows.binding.evaluator()
            zb = z[rows.slots]
            if jacobian:
                out = evaluator.Eval(InitializeAutoDiff(zb))
                value = ExtractValue(out).ravel()
                local = ExtractGradient(out).reshape(len(value), len(zb))
                full = np.zeros((len(value), len(z)))
                np.add.at(full.T, rows.slots, local.T)
                jacs.append(full)
            else:
                value = np.asarray(evaluator.Eval(zb), dtype=float).ravel()
            values.append(value)
            lowers.append(np.asarray(evaluator.lower_bound(), dtype=float))
            uppers.append(np.asarray(evaluator.upper_bound(), dtype=float))
            names.extend(rows.row_names or [rows.name] * len(value))
            limit.extend([rows.joint_limits] * len(value))
        cat = (lambda a: np.concatenate(a)) if values else (lambda a: np.zeros(0))
        return ConstraintRows(
            cat(values),
            cat(lowers),
            cat(uppers),
            names,
            np.array(limit, dtype=bool),
            np.vstack(jacs) if jacobian and jacs else (np.zeros((0, len(z))) if jacobian else None),
        )

    def pose_from(self, z: np.ndarray) -> np.ndarray:
        """The pose ``(D,)`` in a decision vector ``z``."""
        return np.asarray(z)[self._program_q_slots][self.pose_index].copy()

    def describe(self) -> dict:
        return {
            **super().describe(),
            "solver": self.solver_name,
            "fallback": [s for s in self._program_solver_order() if s != self.solver_name],
            "precise_solver": self.precise_solver,
            "snopt_options": dict(self.snopt_options),
            "ipopt_options": self.effective_ipopt_options(),
            "task_tolerance": self.task_tolerance,
            "constraint_tolerance": self.constraint_tolerance,
            "kkt_tolerance_for_snopt_info_41": self.kkt_tolerance,
        }

    # --- derived from the program, for the crease planner's batched loops -----------------
    #: :meth:`cost_gradient` takes ``(N, D)`` batches as well (the crease code reads this).
    cost_gradient_is_batched: ClassVar[bool] = True

    def cost_gradient(self, q: np.ndarray) -> np.ndarray:
        """Gradient of the program's total cost in the pose: ``(D,) -> (D,)`` or ``(N, D) ->
        (N, D)`` (cost units per radian or metre). Quadratic and linear costs in closed
        form over the whole batch, any other cost with AutoDiff one pose at a time; chained
        through :meth:`program_values` (its Jacobian by central differences when a subclass
        overrides it)."""
        Q, single = self._program_pose_batch(q)
        affine = self._program_cost_affine()
        if affine is not None:
            grad = Q @ affine[0] + affine[1]
            return grad[0] if single else grad
        Z = self._program_values_batch(Q)
        grad_z = np.zeros_like(Z)
        for binding, slots in self._program_costs:
            grad_z[:, slots] += cost_block_gradient(binding.evaluator(), Z[:, slots])
        grad = self._program_to_pose(grad_z[:, None, :], Q)[:, 0]
        return grad[0] if single else grad

    #: How :meth:`task_jacobians` batches: ``None`` decides once, at its first call, for
    #: central differences of the (batched) ``task_map`` when they agree with
    #: ``task_jacobian`` to 1e-7 (relative) there and take less time than calling it pose by
    #: pose; ``True``/``False`` force either.
    task_jacobian_by_differences: ClassVar[bool | None] = None

    def task_jacobians(self, Q: np.ndarray) -> np.ndarray:
        """``J(q)`` at every pose of ``Q`` (``(N, D)``), shape ``(N, d, D)``: the skill's
        ``task_jacobian`` pose by pose, or central differences of one batched ``task_map``
        call (step 1e-6; error ~1e-10) when :attr:`task_jacobian_by_differences` says so."""
        Q, _ = self._program_pose_batch(Q)
        if self._program_task_by_differences(Q[0]):
            return self._program_task_differences(Q)
        return np.stack([np.asarray(self.task_jacobian(q), dtype=float) for q in Q])

    def _program_task_differences(self, Q: np.ndarray) -> np.ndarray:
        N, D = Q.shape
        steps = TASK_STEP * np.eye(D)
        probes = np.concatenate([Q[:, None] + steps, Q[:, None] - steps], axis=1)
        F = np.asarray(self.task_map(probes.reshape(-1, D)), dtype=float).reshape(N, 2, D, -1)
        return ((F[:, 0] - F[:, 1]) / (2 * TASK_STEP)).transpose(0, 2, 1)

    def _program_task_by_differences(self, q: np.ndarray) -> bool:
        if self._program_task_choice is None:
            forced = self.task_jacobian_by_differences
            self._program_task_choice = (
                bool(forced) if forced is not None else self._program_task_differences_pay(q)
            )
        return self._program_task_choice

    def _program_task_differences_pay(self, q: np.ndarray) -> bool:
        """Whether differences of ``task_map`` agree with ``task_jacobian`` at ``q`` and are
        the faster of the two on a batch of 16 poses."""
        exact = np.asarray(self.task_jacobian(q), dtype=float)
        try:
            differences = self._program_task_differences(q[None])[0]
        except (TypeError, ValueError):  # a task map that takes no batch of this size
            return False
        if differences.shape != exact.shape or np.max(np.abs(differences - exact)) > 1e-7 * max(
            1.0, float(np.max(np.abs(exact)))
        ):
            return False
        batch = np.repeat(q[None], 16, axis=0)
        start = time.perf_counter()
        self._program_task_differences(batch)
        by_differences = time.perf_counter() - start
        start = time.perf_counter()
        for pose in batch:
            self.task_jacobian(pose)
        return by_differences < time.perf_counter() - start

    def margin_array(self, Q: np.ndarray, names: list[str]) -> np.ndarray:
        """:meth:`constraint_margins` of ``names`` at every pose of ``Q`` (``(N, D)``), shape
        ``(N, len(names))``: linear rows (joint limits included) in one matrix product,
        other rows evaluated pose by pose. Unknown names raise :class:`InputError`."""
        return self._program_margins(Q, names, jacobian=False)[0]

    def margin_gradients(self, Q: np.ndarray, names: list[str]) -> np.ndarray:
        """``d margin / dq`` of ``names`` at every pose of ``Q``, shape ``(N, len(names), D)``:
        exact (constant for linear rows, AutoDiff for the others); a name with several rows
        takes the gradient of the row whose margin is smallest."""
        return self._program_margins(Q, names, jacobian=True)[1]

    def margin_hessians(self, Q: np.ndarray, names: list[str]) -> np.ndarray:
        """``d² margin / dq²`` of ``names``, shape ``(N, len(names), D, D)``: zero for linear
        rows (when :meth:`program_values` is the base's, so that the margins are linear
        in the pose), central differences of :meth:`margin_gradients` otherwise."""
        Q, _ = self._program_pose_batch(Q)
        names = list(names)
        N, D = Q.shape
        out = np.zeros((N, len(names), D, D))
        curved = [k for k, n in enumerate(names) if not self._program_margin_is_linear(n)]
        if curved:
            sub = [names[k] for k in curved]
            steps = HESSIAN_STEP * np.eye(D)
            probes = np.concatenate([Q[:, None] + steps, Q[:, None] - steps], axis=1)
            G = self.margin_gradients(probes.reshape(-1, D), sub).reshape(N, 2, D, len(sub), D)
            out[:, curved] = ((G[:, 0] - G[:, 1]) / (2 * HESSIAN_STEP)).transpose(0, 2, 3, 1)
        return out

    def _program_pose_batch(self, q) -> tuple[np.ndarray, bool]:
        Q = np.asarray(q, dtype=float)
        single = Q.ndim == 1
        if single:
            Q = Q[None]
        if Q.ndim != 2 or Q.shape[1] != self.joint_dim:
            raise InputError(
                f"{self.name}: poses must be ({self.joint_dim},) or (N, {self.joint_dim}), "
                f"got {np.shape(q)}"
            )
        return Q, single

    def _program_cost_affine(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``(H, g)`` with ``∇J(q) = q H + g`` when every cost is quadratic or linear and
        :meth:`program_values` is the base's (cached until the next solve), else None."""
        if "cost" not in self._program_layouts:
            evaluators = [b.evaluator() for b, _ in self._program_costs]
            affine = None
            if self._program_values_default() and all(
                isinstance(e, (QuadraticCost, LinearCost)) for e in evaluators
            ):
                n_z = self.prog.num_vars()
                M, c = np.zeros((n_z, n_z)), np.zeros(n_z)
                for evaluator, (_, slots) in zip(evaluators, self._program_costs):
                    if isinstance(evaluator, QuadraticCost):
                        Qm = np.asarray(evaluator.Q(), dtype=float)
                        M[np.ix_(slots, slots)] += 0.5 * (Qm + Qm.T)
                        c[slots] += np.asarray(evaluator.b(), dtype=float)
                    else:
                        c[slots] += np.asarray(evaluator.a(), dtype=float)
                pose = self._program_pose_columns
                z0 = self._program_values_batch(np.zeros((1, self.joint_dim)))[0]
                affine = (M[np.ix_(pose, pose)].T.copy(), (M @ z0 + c)[pose])
            self._program_layouts["cost"] = affine
        return self._program_layouts["cost"]

    def _program_values_default(self) -> bool:
        return type(self).program_values is DrakeIKSkill.program_values

    def _program_values_batch(self, Q: np.ndarray) -> np.ndarray:
        """:meth:`program_values` of every pose of ``Q``: ``(N, n_z)``."""
        if self._program_values_default():
            if "z0" not in self._program_layouts:
                self._program_layouts["z0"] = self.program_values(np.zeros(self.joint_dim))
            Z = np.empty((len(Q), self.prog.num_vars()))
            Z[:] = self._program_layouts["z0"]
            Z[:, self._program_pose_columns] = Q
            return Z
        return np.stack([self.program_values(q) for q in Q])

    def _program_to_pose(self, grad_z: np.ndarray, Q: np.ndarray) -> np.ndarray:
        """Gradients in the decision vector ``(N, k, n_z)`` -> in the pose ``(N, k, D)``."""
        if self._program_values_default():
            return grad_z[:, :, self._program_pose_columns]
        D = Q.shape[1]
        steps = HESSIAN_STEP * np.eye(D)
        plus = self._program_values_batch((Q[:, None] + steps).reshape(-1, D))
        minus = self._program_values_batch((Q[:, None] - steps).reshape(-1, D))
        dz_dq = ((plus - minus) / (2 * HESSIAN_STEP)).reshape(len(Q), D, -1)  # (N, D, n_z)
        return np.einsum("nkz,ndz->nkd", grad_z, dz_dq)

    def _program_forget_moved_bounds(self) -> None:
        """After ``set_goal``: drop the cost's and the zero pose's entries and every margin
        layout whose bindings' bounds moved (``set_goal`` may move any bound; nothing else
        does). A plan between solves then compiles its margins once, not after every solve."""
        bounds = self._program_layout_bounds
        kept = [key for key, snapshot in bounds.items() if bounds_unchanged(snapshot)]
        self._program_layouts = {key: self._program_layouts[key] for key in kept}
        self._program_layout_bounds = {key: bounds[key] for key in kept}

    def _program_margin_layout(self, names: tuple[str, ...]) -> MarginLayout:
        """The compiled entries of ``names``, kept until a solve's ``set_goal`` moves the
        bounds of a binding they were compiled from."""
        layout = self._program_layouts.get(names)
        if layout is not None:
            return layout
        entries, snapshot = named_bound_entries(self._program_rows, names)
        missing = [n for n, e in entries.items() if not e]
        if missing:
            raise InputError(f"{self.name}: no inequality named {missing} in its program")
        layout = MarginLayout.compile(
            self._program_rows, [entries[n] for n in names], self.prog.num_vars()
        )
        if self._program_values_default() and not layout.curved:
            # Every margin is affine in the pose: side · (A z0 - bound) + side · A_pose q.
            z0 = self._program_values_batch(np.zeros((1, self.joint_dim)))[0]
            rows = layout.constant_rows
            layout.pose_rows = layout.side[:, None] * rows[:, self._program_pose_columns]
            layout.offset = layout.side * (rows @ z0 - layout.bound)
        self._program_layouts[names] = layout
        self._program_layout_bounds[names] = snapshot
        return layout

    def _program_margin_is_linear(self, name: str) -> bool:
        if not self._program_values_default():
            return False
        return not self._program_margin_layout((name,)).curved

    def _program_margins(self, Q, names, jacobian: bool):
        """``(margins (N, n), gradients (N, n, D) or None)`` of ``names`` at poses ``Q``."""
        Q, _ = self._program_pose_batch(Q)
        layout = self._program_margin_layout(tuple(names))
        N = len(Q)
        if layout.pose_rows is not None:
            cand = Q @ layout.pose_rows.T + layout.offset  # (N, E)
            if layout.single:
                if not jacobian:
                    return cand, None
                return cand, np.repeat(layout.pose_rows[None], N, axis=0)
            margins = np.minimum.reduceat(cand, layout.starts, axis=1)
            if not jacobian:
                return margins, None
            first = layout.first_of_min(cand, margins)
            grads = np.add.reduceat(first[:, :, None] * layout.pose_rows, layout.starts, axis=1)
            return margins, grads
        Z = self._program_values_batch(Q)
        values, grads = [], []
        for k in layout.blocks:
            value, grad = block_values(self._program_rows[k], Z, jacobian and k in layout.curved)
            values.append(value)
            grads.append(grad)
        V = np.concatenate(values, axis=1) if len(values) > 1 else values[0]
        cand = layout.side * (V[:, layout.column] - layout.bound)  # (N, E)
        margins = np.minimum.reduceat(cand, layout.starts, axis=1)
        if not jacobian:
            return margins, None
        weight = layout.first_of_min(cand, margins) * layout.side
        rows_z = np.broadcast_to(layout.constant_rows, (N, *layout.constant_rows.shape))
        if layout.curved:
            rows_z = rows_z.copy()
            for k, grad in zip(layout.blocks, grads):
                if grad is not None:
                    at = layout.entries_of_block[k]
                    full = np.zeros((N, len(at), Z.shape[1]))
                    full[:, :, self._program_rows[k].slots] = grad[:, layout.row[at]]
                    rows_z[:, at] = full
        grad_z = np.add.reduceat(weight[:, :, None] * rows_z, layout.starts, axis=1)
        return margins, self._program_to_pose(grad_z, Q)

    # --- internals --------------------------------------------------------------------------
    def _program_set_joints(self) -> None:
        plant = self.plant
        by_start = {}
        for index in plant.GetJointIndices():
            joint = plant.get_joint(index)
            if joint.num_positions() == 1:
                by_start[joint.position_start()] = joint.name()
        if not hasattr(self, "joint_names") or self.joint_names is None:
            self.joint_names = tuple(by_start[k] for k in sorted(by_start))
        try:
            self.pose_index = np.array(
                [plant.GetJointByName(n).position_start() for n in self.joint_names], dtype=int
            )
        except RuntimeError as exc:
            raise InputError(
                f"{type(self).__name__}: joint_names not in the plant ({exc})"
            ) from exc
        self._program_position_names = {start: name for start, name in by_start.items()}
        if not hasattr(self, "joint_lower"):
            self.joint_lower = plant.GetPositionLowerLimits()[self.pose_index]
        if not hasattr(self, "joint_upper"):
            self.joint_upper = plant.GetPositionUpperLimits()[self.pose_index]

    def _program_collect_rows(self) -> list[ProgramRows]:
        out = []
        for binding in self.prog.GetAllConstraints():
            slots = np.asarray(self.prog.FindDecisionVariableIndices(binding.variables()))
            evaluator = binding.evaluator()
            if any(evaluator is e for e in self._program_limit_evaluators):
                positions = [list(self._program_q_slots).index(s) for s in slots]
                names = [self._program_position_names.get(p, f"position{p}") for p in positions]
                out.append(
                    ProgramRows(
                        "joint_limits", binding, slots, True, names, linear_matrix(evaluator)
                    )
                )
                continue
            given = [n for e, n in self._program_inequality_names if e is evaluator]
            name = given[0] if given else evaluator.get_description()
            out.append(
                ProgramRows(
                    name or type(evaluator).__name__,
                    binding,
                    slots,
                    linear=linear_matrix(evaluator),
                )
            )
        return out

    def _program_active_rows(self, rows: ConstraintRows) -> tuple[np.ndarray, list[str]]:
        """Per row: +1 active at its lower bound, -1 at its upper bound, 0 not active."""
        finite_lo, finite_hi = np.isfinite(rows.lower), np.isfinite(rows.upper)
        inequality = ~rows.equality
        at_lower = inequality & finite_lo & (rows.value - rows.lower <= self.active_tol)
        at_upper = inequality & finite_hi & (rows.upper - rows.value <= self.active_tol) & ~at_lower
        active = at_lower.astype(int) - at_upper.astype(int)
        names = []
        for i in np.flatnonzero(active):
            if rows.joint_limit[i]:
                names.append(f"joint_{'lower' if active[i] == 1 else 'upper'}:{rows.names[i]}")
            else:
                names.append(rows.names[i])
        return active, names

    def _program_inequality_margins(self, rows: ConstraintRows) -> dict[str, float]:
        margins: dict[str, float] = {}
        for i in np.flatnonzero(~rows.equality):
            sides = []
            if np.isfinite(rows.lower[i]):
                sides.append(("lower", rows.value[i] - rows.lower[i]))
            if np.isfinite(rows.upper[i]):
                sides.append(("upper", rows.upper[i] - rows.value[i]))
            for side, margin in sides:
                key = f"joint_{side}:{rows.names[i]}" if rows.joint_limit[i] else rows.names[i]
                margins[key] = float(min(margin, margins.get(key, np.inf)))
        return margins

    def _program_cost_gradient(self, z: np.ndarray) -> np.ndarray:
        gradient = np.zeros(len(z))
        for binding, slots in self._program_costs:
            out = binding.evaluator().Eval(InitializeAutoDiff(z[slots]))
            np.add.at(gradient, slots, ExtractGradient(out).reshape(-1))
        return gradient

    def _outcome(self, name: str, result, x: np.ndarray) -> dict:
        z = result.get_x_val()
        q = self.pose_from(z)
        details = result.get_solver_details()
        info = getattr(details, "info", getattr(details, "status", None))
        status = str(result.get_solution_result()).split(".")[-1]
        rows = self.evaluate_rows(z, jacobian=True)
        task_error = float(np.linalg.norm(self.task_map(q) - x))
        kkt = self.kkt(z, rows)
        precision_limit = (
            name == "snopt"
            and info == SNOPT_INFO_CANNOT_IMPROVE
            and self.kkt_tolerance is not None
            and kkt["residual"] <= self.kkt_tolerance
        )
        accepted = bool(result.is_success() or precision_limit)
        program_violated = []
        if self.task_tolerance is not None and task_error > self.task_tolerance:
            program_violated.append(
                f"task error {task_error:.2e} (tolerance {self.task_tolerance:g})"
            )
        if rows.violation > self.constraint_tolerance:
            gap = np.maximum(rows.lower - rows.value, rows.value - rows.upper)
            program_violated.append(
                f"constraint {rows.names[int(np.argmax(gap))]} by {rows.violation:.2e}"
            )
        checked, check_details = self.check_solution(q, x, z)
        violated = program_violated + list(checked)
        text = status if accepted else f"solver {name}: {status}"
        if violated:
            text += "; violated: " + ", ".join(violated)
        return {
            "q": q,
            "z": z,
            "solver": name,
            "solver_status": status,
            "status": text,
            "accepted": accepted,
            "success": accepted and not violated,
            "cost": float(result.get_optimal_cost()),
            "violation": max(task_error, rows.violation),
            "kkt": kkt,
            "check_details": {**check_details, "program_violated": program_violated},
            "summary": f"{name}: {status} (info {None if info is None else int(info)})",
        }

    def _program_solver_order(self) -> list[str]:
        first = self.precise_solver if self._program_precise else self.solver_name
        order = [first] + [s for s in ("snopt", "ipopt") if s != first]
        return [s for s in order if self._program_solvers[s].available()]

    def effective_ipopt_options(self) -> dict:
        """The options IPOPT is run with: :attr:`ipopt_options`, plus ``bound_relax_factor``
        0 when they do not set it and :attr:`constraint_tolerance` is below
        :data:`IPOPT_DEFAULT_BOUND_RELAX`. Otherwise IPOPT's pose on a binding inequality can
        miss it by the relaxation and fail the re-check, so that a good solve counts as a
        failure (docs/DESIGN.md §9)."""
        options = dict(self.ipopt_options)
        if (
            "bound_relax_factor" not in options
            and self.constraint_tolerance < IPOPT_DEFAULT_BOUND_RELAX
        ):
            options["bound_relax_factor"] = 0.0
        return options

    def _program_make_solvers(self) -> dict:
        solvers = {"snopt": SnoptSolver(), "ipopt": IpoptSolver()}
        self._program_options = SolverOptions()
        for key, value in self.snopt_options.items():
            self._program_options.SetOption(SnoptSolver.id(), key, value)
        for key, value in self.effective_ipopt_options().items():
            self._program_options.SetOption(IpoptSolver.id(), key, value)
        if not any(s.available() for s in solvers.values()):
            raise InputError("neither SNOPT nor IPOPT is available in this Drake build")
        return solvers


__all__ = [
    "ConstraintRows",
    "DrakeIKSkill",
    "IPOPT_DEFAULT_BOUND_RELAX",
    "SNOPT_INFO_CANNOT_IMPROVE",
]
