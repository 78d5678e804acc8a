"""The rows and costs of a Drake program, read for batches of poses (what
:class:`~drake_manifold.skills.ik.DrakeIKSkill` derives its batched margins, margin
gradients and cost gradient from; docs/DESIGN.md §10.12)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.solvers import LinearConstraint, LinearCost, MathematicalProgram, QuadraticCost

__all__ = [
    "HESSIAN_STEP",
    "MarginLayout",
    "TASK_STEP",
    "ProgramRows",
    "block_values",
    "bounds_unchanged",
    "cost_block_gradient",
    "linear_matrix",
    "named_bound_entries",
    "values_and_gradients",
]


@dataclass
class ProgramRows:
    """The rows of one constraint binding: its name, decision-variable slots and bounds."""

    name: str
    binding: object
    slots: np.ndarray
    joint_limits: bool = False
    row_names: list[str] = field(default_factory=list)
    #: The dense ``A`` of a linear constraint (joint limits included), else None.
    linear: np.ndarray | None = None
    #: A program of the block's evaluator alone, on variables of its slots, and that binding:
    #: made at the first batch of values (:func:`block_values`).
    batch: tuple | None = field(default=None, repr=False, compare=False)


@dataclass
class MarginLayout:
    """Named margins compiled against the program's blocks: ``E`` entries ``side · (row -
    bound)`` sorted by name (``starts``: each name's first entry), a name's margin being the
    smallest of its entries."""

    blocks: list[int]
    curved: set[int]
    column: np.ndarray
    row: np.ndarray
    side: np.ndarray
    bound: np.ndarray
    starts: np.ndarray
    name_of: np.ndarray
    constant_rows: np.ndarray
    entries_of_block: dict[int, np.ndarray]
    #: When every margin is affine in the pose: ``(E, D)`` and ``(E,)`` of entry = rows·q + offset.
    pose_rows: np.ndarray | None = None
    offset: np.ndarray | None = None

    @classmethod
    def compile(
        cls, program_rows: list[ProgramRows], per_name: list[list], n_z: int
    ) -> MarginLayout:
        blocks = sorted({k for entries in per_name for k, *_ in entries})
        sizes = [len(program_rows[k].binding.evaluator().lower_bound()) for k in blocks]
        offset = dict(zip(blocks, np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(int)))
        flat = [(j, *e) for j, entries in enumerate(per_name) for e in entries]
        constant = np.zeros((len(flat), n_z))
        for e, (_, k, i, _, _) in enumerate(flat):
            A = program_rows[k].linear
            if A is not None:
                constant[e, program_rows[k].slots] = A[i]
        block_of = np.array([k for _, k, *_ in flat])
        return cls(
            blocks=blocks,
            curved={k for k in blocks if program_rows[k].linear is None},
            column=np.array([offset[k] + i for _, k, i, _, _ in flat], dtype=int),
            row=np.array([i for _, _, i, _, _ in flat], dtype=int),
            side=np.array([side for *_, side, _ in flat]),
            bound=np.array([bound for *_, bound in flat]),
            starts=np.concatenate([[0], np.cumsum([len(e) for e in per_name])[:-1]]).astype(int),
            name_of=np.array([j for j, *_ in flat], dtype=int),
            constant_rows=constant,
            entries_of_block={k: np.flatnonzero(block_of == k) for k in blocks},
        )

    def first_of_min(self, cand: np.ndarray, margins: np.ndarray) -> np.ndarray:
        """``(N, E)`` mask of each name's first entry equal to its margin: a name's
        gradient is that row's (the gradient of a min)."""
        hit = cand == margins[:, self.name_of]
        counts = np.cumsum(hit, axis=1)
        before = np.concatenate([np.zeros((len(cand), 1)), counts[:, self.starts[1:] - 1]], 1)
        return hit & (counts - before[:, self.name_of] == 1)

    @property
    def single(self) -> bool:
        """Every name has one entry (its margin is that entry)."""
        return len(self.starts) == len(self.side)


#: Difference step of the derived margins' second derivatives and of a subclass's
#: :meth:`DrakeIKSkill.program_values` Jacobian (radians or metres).
HESSIAN_STEP = 1e-5
#: Step of the task Jacobian's central differences (radians or metres): rounding error
#: ~1e-16/1e-6, truncation ~1e-12 for a task map of unit curvature.
TASK_STEP = 1e-6


def named_bound_entries(program_rows: list[ProgramRows], names) -> tuple[dict, list]:
    """The finite, non-equality bounds of the named inequalities ``names`` among
    ``program_rows``: ``{name: [(block, row, side, bound), ...]}`` (``side`` +1 for a lower
    bound, -1 for an upper; a joint limit's name is ``joint_lower:<joint>`` or
    ``joint_upper:<joint>``), and the snapshot ``[(evaluator, lower, upper)]`` of every
    binding with a row of one of those names, for :func:`bounds_unchanged`."""
    entries: dict[str, list] = {n: [] for n in names}
    snapshot = []
    for k, rows in enumerate(program_rows):
        evaluator = rows.binding.evaluator()
        lower = np.asarray(evaluator.lower_bound(), dtype=float)
        upper = np.asarray(evaluator.upper_bound(), dtype=float)
        row_names = rows.row_names or [rows.name]
        tags = ("lower", "upper") if rows.joint_limits else ("",)
        keys = {f"joint_{t}:{n}" if rows.joint_limits else n for n in row_names for t in tags}
        if keys & entries.keys():
            snapshot.append((evaluator, lower.copy(), upper.copy()))
        for i in np.flatnonzero(lower != upper):
            row_name = rows.row_names[i] if rows.row_names else rows.name
            for side, bound, tag in ((1.0, lower[i], "lower"), (-1.0, upper[i], "upper")):
                key = f"joint_{tag}:{row_name}" if rows.joint_limits else row_name
                if np.isfinite(bound) and key in entries:
                    entries[key].append((k, int(i), side, float(bound)))
    return entries, snapshot


def bounds_unchanged(snapshot: list) -> bool:
    """Whether every binding of ``snapshot`` (:func:`named_bound_entries`) still has the
    bounds recorded there."""
    return all(
        np.array_equal(evaluator.lower_bound(), lower)
        and np.array_equal(evaluator.upper_bound(), upper)
        for evaluator, lower, upper in snapshot
    )


def linear_matrix(evaluator) -> np.ndarray | None:
    """The dense ``A`` of a linear constraint (bounding boxes included), else None."""
    if isinstance(evaluator, LinearConstraint):
        return np.asarray(evaluator.GetDenseA(), dtype=float)
    return None


def block_values(rows: ProgramRows, Z: np.ndarray, jacobian: bool):
    """Values ``(N, m)`` of one constraint block at decision vectors ``Z`` (``(N, n_z)``) and,
    with ``jacobian``, their derivatives in the block's slots ``(N, m, n_slots)``."""
    Zb = Z[:, rows.slots]
    if rows.linear is not None:
        A = rows.linear
        return Zb @ A.T, (np.broadcast_to(A, (len(Z), *A.shape)) if jacobian else None)
    if not jacobian:
        return _batch_values(rows, Zb), None
    evaluator = rows.binding.evaluator()
    return values_and_gradients(evaluator.Eval, Zb)


def values_and_gradients(function, Zb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Values ``(N, m)`` and derivatives ``(N, m, n)`` of ``function`` (an evaluator's
    ``Eval``: an AutoDiff vector ``(n,)`` to ``(m,)``) at the rows of ``Zb`` ``(N, n)``,
    evaluated with AutoDiff row by row. The rows' AutoDiff inputs are made, and the
    outputs' values and gradients read, in one pydrake call each rather than one per row
    (the same numbers: AutoDiff's unit seeds and its derivatives are exact)."""
    N, n = Zb.shape
    if not N:
        m = function(InitializeAutoDiff(np.zeros(n))).size
        return np.empty((0, m)), np.empty((0, m, n))
    # Column j of the (n, N) input is row j of Zb, seeded with the unit derivatives e_0..e_n-1
    # (the seeds are given in column-major order of the input).
    inputs = InitializeAutoDiff(np.ascontiguousarray(Zb.T), np.tile(np.eye(n), (N, 1)))
    outputs = np.stack([np.asarray(function(inputs[:, j])).ravel() for j in range(N)])
    m = outputs.shape[1]
    # ExtractGradient reads the (m, N) outputs column-major: row j * m + i is output i of row j.
    return ExtractValue(outputs), ExtractGradient(outputs.T).reshape(N, m, n)


def _batch_values(rows: ProgramRows, Zb: np.ndarray) -> np.ndarray:
    """Values ``(N, m)`` of a nonlinear block at its slots' values ``Zb`` (``(N, n_slots)``):
    the evaluator's own ``Eval`` at every row, in one call of Drake's
    ``EvalBindingVectorized`` (its loop in C++: the same values as a Python loop over the
    rows, in a sixth of the time on the 7-DoF cone arm's 30 poses)."""
    if rows.batch is None:
        prog = MathematicalProgram()
        slots = prog.NewContinuousVariables(len(rows.slots))
        rows.batch = (prog, prog.AddConstraint(rows.binding.evaluator(), slots))
    prog, binding = rows.batch
    if not len(Zb):
        return np.empty((0, binding.evaluator().num_outputs()))
    return prog.EvalBindingVectorized(binding, np.ascontiguousarray(Zb.T)).T


def cost_block_gradient(evaluator, Zb: np.ndarray) -> np.ndarray:
    """Gradient ``(N, n_slots)`` of one cost at its variables' values ``Zb``: closed form
    for quadratic (``½zᵀQz + bᵀz``) and linear costs, AutoDiff pose by pose otherwise."""
    if isinstance(evaluator, QuadraticCost):
        Qm = np.asarray(evaluator.Q(), dtype=float)
        return Zb @ (0.5 * (Qm + Qm.T)) + np.asarray(evaluator.b(), dtype=float)
    if isinstance(evaluator, LinearCost):
        return np.broadcast_to(np.asarray(evaluator.a(), dtype=float), Zb.shape).copy()
    return values_and_gradients(evaluator.Eval, Zb)[1][:, 0, :]
