"""The skill abstraction: a Drake model, a task map, an optimiser and a task-space region.

A *skill* is the family of poses an expensive optimiser returns for the goals ``x`` of a
task. Those poses form a ``d``-dimensional manifold in the ``D``-dimensional joint space
(``d = task_dim``, ``D = joint_dim``). Everything downstream (demos, graph, tangent model,
planner, evaluation) only talks to this interface, so a new robot or task is a new
:class:`Skill` subclass, with no change to the library's internals.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from drake_manifold.errors import (
    InputError,
    OptimiserFailure,
    SkillContractError,
    UnreachableGoalError,
    as_array,
)
from drake_manifold.utils.validation import check_result_size


@dataclass(frozen=True)
class TaskRegion:
    """An axis-aligned box of task-space goals: the region of support of a skill's demos.

    ``lower``/``upper`` have shape ``(d,)`` in the task map's units (metres for positions).
    """

    lower: np.ndarray
    upper: np.ndarray

    def __post_init__(self):
        lower = as_array(self.lower, "region lower", (None,))
        upper = as_array(self.upper, "region upper", lower.shape)
        if np.any(upper < lower):
            raise InputError(f"region upper {upper} below lower {lower}")
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)

    @property
    def dim(self) -> int:
        return self.lower.size

    def contains(self, x: np.ndarray, tol: float = 1e-12) -> np.ndarray:
        """Whether each goal of ``x`` (shape ``(d,)`` or ``(N, d)``) lies in the box."""
        x = np.asarray(x, dtype=float)
        return np.all((x >= self.lower - tol) & (x <= self.upper + tol), axis=-1)

    def distance(self, x: np.ndarray) -> np.ndarray:
        """Euclidean distance of each goal of ``x`` to the box (0 inside)."""
        x = np.asarray(x, dtype=float)
        gap = np.maximum(self.lower - x, 0.0) + np.maximum(x - self.upper, 0.0)
        return np.linalg.norm(gap, axis=-1)

    def grid(self, points_per_axis: int | tuple[int, ...]) -> np.ndarray:
        """Regular grid over the box, shape ``(prod(points_per_axis), d)``; last axis fastest.

        ``points_per_axis``: one integer >= 1 for every axis, or one per axis. Raises
        :class:`InputError` for other counts and for a grid whose ``(N, d)`` float64 goals
        would exceed :data:`~drake_manifold.utils.validation.MAX_RESULT_BYTES` (checked in
        Python integers, before any array is made)."""
        counts = grid_counts(points_per_axis, self.dim)
        axes = [np.linspace(lo, hi, n) for lo, hi, n in zip(self.lower, self.upper, counts)]
        return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, self.dim)

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` goals drawn uniformly in the box, shape ``(n, d)``."""
        return rng.uniform(self.lower, self.upper, size=(n, self.dim))

    def sample_band(
        self, rng: np.random.Generator, n: int, margin: np.ndarray | float
    ) -> np.ndarray:
        """``n`` goals outside the box but inside the box grown by ``margin`` per axis."""
        margin = np.broadcast_to(np.asarray(margin, dtype=float), (self.dim,))
        grown = TaskRegion(self.lower - margin, self.upper + margin)
        out = np.empty((0, self.dim))
        while len(out) < n:
            candidates = grown.sample(rng, 4 * n)
            out = np.vstack([out, candidates[~self.contains(candidates)]])
        return out[:n]


def grid_counts(points_per_axis, dim: int) -> tuple[int, ...]:
    """``points_per_axis`` (one count, or ``dim`` counts) as ``dim`` Python integers >= 1;
    :class:`InputError` for anything else and for a grid of more goals than
    :func:`~drake_manifold.utils.validation.check_result_size` allows for ``(N, dim)``
    float64 (a count such as 10**20 is refused here, not by a numpy overflow)."""
    values = np.ravel(np.asarray(points_per_axis, dtype=object)).tolist()
    if len(values) == 1:
        values = values * dim
    ok = all(isinstance(v, int | np.integer) and not isinstance(v, bool) for v in values)
    if len(values) != dim or not ok or min(values) < 1:
        raise InputError(
            f"points_per_axis must be one integer >= 1 or {dim} of them, got {points_per_axis!r}"
        )
    counts = tuple(int(v) for v in values)
    total = 1
    for count in counts:
        total *= count
    check_result_size((total, dim), f"a task grid of {' x '.join(map(str, counts))} goals")
    return counts


@dataclass
class OptimalPose:
    """What the optimiser returned for one goal.

    ``q``: shape ``(D,)``, joint positions in the skill's joint order (radians).
    ``constraint_violation``: the largest violation of any constraint, checked on ``q``.
    ``solve_time_s``: wall time of the whole :meth:`Skill.solve` call (checks included);
    ``solver_time_s``: the time spent inside the solvers' ``Solve`` calls alone (fallbacks
    included), the fair figure to compare a planner with.
    """

    goal: np.ndarray
    q: np.ndarray
    success: bool
    solver: str
    status: str
    cost: float
    solve_time_s: float
    constraint_violation: float
    details: dict = field(default_factory=dict)
    #: Must be filled by the skill's ``_solve`` (None is a contract error, see Skill.solve).
    solver_time_s: float | None = None

    def raise_if_failed(self) -> OptimalPose:
        if not self.success:
            goal = np.array2string(self.goal, precision=5)
            raise OptimiserFailure(
                f"optimiser ({self.solver}) failed for goal {goal}: {self.status}"
                f" (constraint violation {self.constraint_violation:.3g})",
                goal=self.goal,
                status=self.status,
            )
        return self


class Skill(ABC):
    """A robot skill: task map ``f: R^D -> R^d``, optimiser ``x -> q*(x)``, task region.

    **The contract.** Subclasses set ``name``, ``joint_names`` (length ``D``),
    ``task_names`` (length ``d``), ``joint_lower``/``joint_upper`` (``(D,)``, radians) and
    ``region`` (a :class:`TaskRegion`), and implement:

    - ``task_map(q)``: ``(D,) -> (d,)`` and ``(N, D) -> (N, d)``;
    - ``task_jacobian(q)``: ``(D,) -> (d, D)``;
    - ``_solve(x, q_init)``: run the optimiser for one already checked goal ``x``
      (``(d,)``), warm-started at ``q_init`` (``(D,)`` or None: a cold start). It must
      return an :class:`OptimalPose`, decide ``success`` itself (the solver's verdict AND a
      re-check of the returned pose against the constraints), and fill
      ``solver_time_s`` with the time spent inside the solvers (an :class:`OptimalPose`
      whose ``solver_time_s`` is left unset or NaN makes :meth:`solve` raise
      :class:`~drake_manifold.errors.SkillContractError`). :meth:`solve` fills
      ``solve_time_s`` (the whole call).

    Optional: :meth:`is_reachable` (goals that cannot be reached at all), :meth:`is_regular_goal`
    (goals fair to evaluate on: reachable and clear of singular poses),
    :meth:`default_initial_guess`, :meth:`describe`.

    A skill solved by a Drake InverseKinematics program gets all of ``_solve`` from
    :class:`~drake_manifold.skills.ik.DrakeIKSkill`, whose docstring lists what is left to write.
    """

    name: str
    joint_names: tuple[str, ...]
    task_names: tuple[str, ...]
    joint_lower: np.ndarray
    joint_upper: np.ndarray
    region: TaskRegion

    @property
    def joint_dim(self) -> int:
        """``D``, the dimension of joint space."""
        return len(self.joint_names)

    @property
    def task_dim(self) -> int:
        """``d``, the dimension of the task space and of the skill manifold."""
        return len(self.task_names)

    @abstractmethod
    def task_map(self, q: np.ndarray) -> np.ndarray:
        """Task value ``f(q)``: ``(D,) -> (d,)`` or ``(N, D) -> (N, d)``."""

    @abstractmethod
    def task_jacobian(self, q: np.ndarray) -> np.ndarray:
        """``J(q) = df/dq``, shape ``(d, D)`` for one pose ``(D,)``."""

    @abstractmethod
    def _solve(self, x: np.ndarray, q_init: np.ndarray | None) -> OptimalPose:
        """Run the optimiser for one checked goal ``x`` of shape ``(d,)``."""

    def is_reachable(self, x: np.ndarray) -> bool:
        """Cheap necessary check that goal ``x`` can be reached at all (default: always)."""
        return True

    def is_regular_goal(self, x: np.ndarray) -> bool:
        """Whether goal ``x`` (``(d,)``) is fair to evaluate a planner on: reachable, and its
        optimal pose clear of singular configurations (e.g. an arm at full stretch). The
        evaluation draws its extrapolation goals among these. Default: :meth:`is_reachable`.
        """
        return self.is_reachable(x)

    def default_initial_guess(self, x: np.ndarray) -> np.ndarray:
        """Initial guess for a cold start, shape ``(D,)``."""
        return 0.5 * (self.joint_lower + self.joint_upper)

    def _solve_precise(self, x: np.ndarray, q_init: np.ndarray | None) -> OptimalPose:
        """:meth:`_solve` run to the optimiser's tightest tolerance, for one checked goal
        ``x`` ``(d,)`` (what ``solve(..., precise=True)`` calls). Default: :meth:`_solve`
        itself; a skill whose everyday solver stops short of that (SNOPT's poses scatter
        by ~1e-8 rad between warm starts) overrides it, as
        :class:`~drake_manifold.skills.ik.DrakeIKSkill` does."""
        return self._solve(x, q_init)

    def solve(
        self, x: np.ndarray, q_init: np.ndarray | None = None, *, precise: bool = False
    ) -> OptimalPose:
        """The optimal pose for task goal ``x`` (shape ``(d,)``), warm-started at ``q_init``.

        ``precise``: solve to the optimiser's tightest tolerance (:meth:`_solve_precise`),
        as the sensitivities' central differences need: a difference of two solves ``2h``
        apart carries their scatter divided by ``2h`` (docs/DESIGN.md §14).

        Raises :class:`~drake_manifold.errors.UnreachableGoalError` for goals that cannot be
        reached; a solver failure is reported in the returned ``success``/``status`` (call
        :meth:`OptimalPose.raise_if_failed` to turn it into an exception).
        """
        x = as_array(x, "goal x", (self.task_dim,))
        if not getattr(self, "_outputs_checked", False):
            check_skill_outputs(self)
        if q_init is not None:
            q_init = as_array(q_init, "q_init", (self.joint_dim,))
        if not self.is_reachable(x):
            raise UnreachableGoalError(f"{self.name}: goal {x} is out of the robot's reach")
        start = time.perf_counter()
        result = (self._solve_precise if precise else self._solve)(x, q_init)
        elapsed = time.perf_counter() - start
        if not isinstance(result, OptimalPose):
            raise SkillContractError(
                f"{type(self).__name__}._solve must return an OptimalPose, "
                f"got {type(result).__name__}"
            )
        if result.solver_time_s is None or not np.isfinite(result.solver_time_s):
            raise SkillContractError(
                f"{type(self).__name__}._solve left OptimalPose.solver_time_s unset "
                f"({result.solver_time_s}): fill it with the time inside the solvers"
            )
        _check_pose_result(self, result)
        result.solve_time_s = elapsed
        return result

    def solve_path(
        self, goals: np.ndarray, q_init: np.ndarray | None = None, warm_start: bool = True
    ) -> list[OptimalPose]:
        """Solve each goal of ``goals`` (``(n, d)``) in order, warm-starting from the previous
        solution when ``warm_start``. Failures stay in the list (never dropped): a goal out
        of reach (:meth:`is_reachable`) is a failed pose (``success`` False, ``solver``
        ``"none"``, ``q`` NaN, its status the reason), so that one such goal does not end a
        long run of paths."""
        goals = as_array(goals, "goals", (None, self.task_dim))
        out: list[OptimalPose] = []
        guess = q_init
        for x in goals:
            try:
                result = self.solve(x, guess if warm_start else q_init)
            except UnreachableGoalError as exc:
                result = _unreachable_pose(self, x, str(exc))
            out.append(result)
            if result.success and warm_start:
                guess = result.q
        return out

    def check_pose(self, q: np.ndarray, name: str = "q") -> np.ndarray:
        """Validate a pose (``(D,)``) or poses (``(N, D)``) of this skill's joint space."""
        return as_array(q, name, (self.joint_dim,), allow_batch=True)

    def describe(self) -> dict:
        """JSON-ready description of the skill's settings, for reports and data files."""
        return {
            "skill": self.name,
            "joint_names": list(self.joint_names),
            "task_names": list(self.task_names),
            "region_lower": self.region.lower.tolist(),
            "region_upper": self.region.upper.tolist(),
        }


def _contract(skill, method: str, got, expected: str) -> SkillContractError:
    return SkillContractError(
        f"skill {getattr(skill, 'name', '?')!r} ({type(skill).__name__}): {method} returned "
        f"{got}, expected {expected}"
    )


def _checked_output(skill, method: str, value, shape: tuple[int, ...]) -> np.ndarray:
    """``value`` as a float array of ``shape`` with finite entries, else SkillContractError."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise _contract(
            skill, method, f"a {type(value).__name__}", f"an array of shape {shape}"
        ) from None
    if array.shape != shape:
        raise _contract(skill, method, f"shape {array.shape}", f"shape {shape}")
    bad = int(array.size - np.count_nonzero(np.isfinite(array)))
    if bad:
        raise _contract(skill, method, f"{bad} NaN or infinite value(s)", "finite values")
    return array


def check_skill_outputs(skill: Skill) -> Skill:
    """Check once, before any long run, that ``skill``'s methods return what the
    :class:`Skill` contract says, at one pose: its cold start for the centre of its region.

    Checked: ``joint_lower``/``joint_upper`` ``(D,)``, ``region`` of dimension ``d``,
    ``default_initial_guess(x)`` ``(D,)``, ``task_map`` ``(D,) -> (d,)`` and ``(2, D) ->
    (2, d)``, ``task_jacobian`` ``(d, D)``, and, when the skill has it,
    ``constraint_margins(q)`` a dict of names to numbers (none NaN); all finite. Raises
    :class:`~drake_manifold.errors.SkillContractError` naming the skill, the method, what it
    returned and what was expected; returns ``skill``. Marks the skill checked, so that
    :meth:`Skill.solve` does not check it again.
    """
    d, dim = skill.task_dim, skill.joint_dim
    _checked_output(skill, "joint_lower", skill.joint_lower, (dim,))
    _checked_output(skill, "joint_upper", skill.joint_upper, (dim,))
    region = getattr(skill, "region", None)
    if not isinstance(region, TaskRegion):
        raise _contract(skill, "region", f"a {type(region).__name__}", "a TaskRegion")
    if region.dim != d:
        raise _contract(skill, "region", f"a {region.dim}-D region", f"{d}-D (len(task_names))")
    centre = 0.5 * (region.lower + region.upper)
    q = _checked_output(
        skill, "default_initial_guess(x)", skill.default_initial_guess(centre), (dim,)
    )
    _checked_output(skill, "task_map(q) for q of shape (D,)", skill.task_map(q), (d,))
    batch = np.stack([q, q])
    _checked_output(skill, "task_map(q) for q of shape (2, D)", skill.task_map(batch), (2, d))
    _checked_output(skill, "task_jacobian(q)", skill.task_jacobian(q), (d, dim))
    margins_of = getattr(skill, "constraint_margins", None)
    if callable(margins_of):
        margins = margins_of(q)
        if not isinstance(margins, dict):
            raise _contract(skill, "constraint_margins(q)", f"a {type(margins).__name__}", "a dict")
        for name, value in margins.items():
            if not isinstance(value, (int, float, np.floating, np.integer)) or np.isnan(value):
                raise _contract(
                    skill, "constraint_margins(q)", f"{value!r} for {name!r}", "a number (not NaN)"
                )
    skill._outputs_checked = True
    return skill


def _check_pose_result(skill: Skill, result: OptimalPose) -> None:
    """What every solve must return: a pose ``(D,)``; finite pose and cost when a success."""
    q = np.asarray(result.q, dtype=float) if result.q is not None else np.zeros(0)
    if q.shape != (skill.joint_dim,):
        raise _contract(skill, "_solve", f"a pose of shape {q.shape}", f"({skill.joint_dim},)")
    if result.success:
        if not np.all(np.isfinite(q)):
            raise _contract(skill, "_solve", "a successful pose with NaN or inf", "finite values")
        if not np.isfinite(result.cost):
            raise _contract(skill, "_solve", f"a successful pose of cost {result.cost}", "finite")


def _unreachable_pose(skill: Skill, x: np.ndarray, reason: str) -> OptimalPose:
    nan = float("nan")
    q = np.full(skill.joint_dim, nan)
    return OptimalPose(x, q, False, "none", reason, nan, 0.0, nan, solver_time_s=0.0)
