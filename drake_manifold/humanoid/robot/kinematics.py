"""Batched numpy forward kinematics of the KHR-1HV, read from the Drake plant.

:class:`KHR1HVKinematics` computes, for a whole batch of poses ``Q`` (``(N, 19)``, radians,
:data:`~drake_manifold.humanoid.robot.model.JOINT_NAMES` order), the other sole and the centre of
mass relative to the stance sole, with analytic Jacobians, in a few vectorised numpy
operations per level of the kinematic tree. Every joint, body, mass and frame is read from a
finalised :class:`~pydrake.multibody.plant.MultibodyPlant` (by default a fresh one built from
``sdf/khr1hv.sdf``); only revolute joints are supported. Why and how (the Jacobian formulas):
docs/DESIGN.md §4.5. The tests compare all of it with Drake's own kinematics to 1e-10.

Frames and outputs (all relative to the STANCE sole frame ``S``: origin at the centre of
the stance sole's bottom surface, x forward, y left, z up; ``O`` is the other sole):

- ``p`` ``(N, 3)``: position of ``O``'s origin in ``S`` (m), with ``Jp = dp/dq`` ``(N, 3, 19)``
  (m/rad);
- ``R`` ``(N, 3, 3)``: orientation ``R_SO``, with ``Jw`` ``(N, 3, 19)``: the angular velocity
  of ``O`` relative to ``S``, expressed in ``S``, per unit joint rate (dimensionless);
- ``com`` ``(N, 3)``: whole-body centre of mass in ``S`` (m), with ``Jc`` ``(N, 3, 19)``.

The task maps of the skills follow (docs/DESIGN.md §3.1), with the other sole's yaw
``psi = atan2(R10, R00)`` (:func:`sole_yaws`): swing ``x = (p, psi)``; weight shift
``x = (p_x, p_y, psi, 1 - (c·o)/(o·o))`` with ``o = p_xy``, ``c = com_xy``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from drake_manifold.errors import InputError, as_array
from drake_manifold.humanoid.robot.model import JOINT_NAMES, TORSO_BODY, other_side
from drake_manifold.utils.kernels import numba_kernel

__all__ = [
    "KHR1HVKinematics",
    "compiled_kernel",
    "PhaseTaskMap",
    "RelativeKinematics",
    "default_kinematics",
    "phase_task_from",
    "sole_yaws",
    "weight_shift_task_from",
]

_D = len(JOINT_NAMES)


@dataclass
class RelativeKinematics:
    """Other sole and CoM relative to the stance sole for a batch of ``N`` poses.

    ``p`` ``(N, 3)`` m, ``R`` ``(N, 3, 3)``, ``com`` ``(N, 3)`` m, all in the stance-sole frame;
    ``Jp``, ``Jw``, ``Jc`` ``(N, 3, 19)`` their Jacobians w.r.t. the 19 joint angles (``None``
    when not requested). See the module docstring.
    """

    p: np.ndarray
    R: np.ndarray
    com: np.ndarray
    Jp: np.ndarray | None = None
    Jw: np.ndarray | None = None
    Jc: np.ndarray | None = None
    #: Computed by the compiled kernel: the task maps derived from it
    #: (:func:`phase_task_from`) run compiled too.
    compiled: bool = False


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of ``(..., 3)`` arrays (cheaper than ``np.cross`` here)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def _skew(a: np.ndarray) -> np.ndarray:
    x, y, z = a
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


class KHR1HVKinematics:
    """Batched forward kinematics of the 19 joints of the KHR-1HV (see the module docstring).

    Args:
        plant: a finalised MultibodyPlant holding the KHR-1HV (floating torso or an explicit
            floating joint). Default: a fresh plant from ``sdf/khr1hv.sdf``.
        model: the KHR-1HV's model instance in ``plant`` (default: the one named ``khr1hv``).
        compiled: ``None`` (default): the compiled kernel (:func:`compiled_kernel`) when
            numba is installed (the ``fast`` extra), else numpy; ``True``: the kernel (an
            :class:`InputError` without numba); ``False``: numpy. Both give the same values
            to ~1e-15; the kernel computes :meth:`relative` of 30 poses in ~10 µs where
            numpy takes ~0.3 ms, most of it the overhead of numpy calls on tiny arrays.
    """

    def __init__(self, plant=None, model=None, compiled: bool | None = None):
        if plant is None:
            from pydrake.multibody.plant import MultibodyPlant

            from drake_manifold.humanoid.robot.model import add_khr1hv

            plant = MultibodyPlant(0.0)
            model = add_khr1hv(plant)
            plant.Finalize()
        if not plant.is_finalized():
            raise InputError("KHR1HVKinematics needs a finalised MultibodyPlant")
        if model is None:
            model = plant.GetModelInstanceByName("khr1hv")
        self._read_plant(plant, model)
        if compiled is not None and not isinstance(compiled, bool):
            raise InputError(f"compiled must be None, True or False, got {compiled!r}")
        kernel = compiled_kernel() if compiled is not False else None
        if compiled and kernel is None:
            raise InputError("compiled=True needs numba (pip install 'drake-manifold[fast]')")
        self._kernel = kernel
        self._kernel_args = {side: self._stance_arguments(side) for side in ("left", "right")}
        if kernel is not None:  # load (or compile) the kernels now, not in the first plan
            self.task("weight_shift", np.zeros((1, _D)), "left")

    @property
    def compiled(self) -> bool:
        """Whether :meth:`relative` runs the compiled kernel (else numpy). Settable: ``False``
        switches to numpy (e.g. to compare the two), ``True`` back to the kernel (an
        :class:`InputError` without numba)."""
        return self._kernel is not None

    @compiled.setter
    def compiled(self, value: bool) -> None:
        if not isinstance(value, bool):
            raise InputError(f"compiled must be True or False, got {value!r}")
        kernel = compiled_kernel() if value else None
        if value and kernel is None:
            raise InputError("compiled=True needs numba (pip install 'drake-manifold[fast]')")
        self._kernel = kernel

    def _stance_arguments(self, stance: str) -> tuple:
        """The model's arrays the kernel reads for ``stance``, in its argument order."""
        st, ot = self._sole[stance], self._sole[other_side(stance)]
        parent = np.full(_D, -1, dtype=np.int64)
        for k, (a, b) in enumerate(self._bounds):
            if k:
                parent[a:b] = (
                    np.arange(self._bounds[k - 1][0], self._bounds[k - 1][0] + b - a)
                    if self._chains
                    else self._level_parents[k]
                )
        return (
            self._coeff_i.reshape(_D, 3, 4, 7).copy(),
            parent,
            self._order.astype(np.int64),
            self._masses_i.copy(),
            self._subtree_total_i.copy(),
            np.asarray(self._torso_moment, dtype=float),
            self.total_mass,
            np.ascontiguousarray(st["A"]),
            np.ascontiguousarray(ot["A"]),
            st["joint_i"],
            ot["joint_i"],
            st["sign_i"][:, 0, 0].copy(),
            st["chain_i"][:, 0, 0].copy(),
        )

    # --- construction from the plant ------------------------------------------------------
    def _read_plant(self, plant, model) -> None:
        torso = plant.GetBodyByName(TORSO_BODY, model)
        joints = [plant.GetJointByName(n, model) for n in JOINT_NAMES]
        child_of = {}  # body index -> joint number
        for j, joint in enumerate(joints):
            if joint.type_name() != "revolute":
                raise InputError(f"joint {joint.name()} is {joint.type_name()}, not revolute")
            child_of[int(joint.child_body().index())] = j
        n_bodies_model = len(plant.GetBodyIndices(model))
        if n_bodies_model != _D + 1:
            raise InputError(
                f"the model has {n_bodies_model} bodies; expected the torso plus one child "
                f"body per joint ({_D + 1})"
            )
        parent = np.full(_D, -1, dtype=int)  # joint number of the parent body's joint
        for j, joint in enumerate(joints):
            body = int(joint.parent_body().index())
            if body == int(torso.index()):
                parent[j] = -1
            elif body in child_of:
                parent[j] = child_of[body]
            else:
                raise InputError(
                    f"joint {joint.name()} hangs from {joint.parent_body().name()}, which is "
                    "neither the torso nor the child of one of the 19 joints"
                )
        depth = np.zeros(_D, dtype=int)
        ancestors = np.zeros((_D, _D))  # ancestors[j, k]: joint k moves joint j's child
        for j in range(_D):
            k = j
            while k >= 0:
                ancestors[j, k] = 1.0
                depth[j] += k != j
                k = parent[k]
        self.parent = parent
        self.depth = depth
        self.levels = [np.flatnonzero(depth == k) for k in range(int(depth.max()) + 1)]

        # Fixed frame poses and axes. The axis is expressed in F (and in M: M rotates
        # about it).
        A_PF = np.zeros((_D, 4, 4))
        A_MC = np.zeros((_D, 4, 4))  # X_MC = X_CM^-1
        axis_M = np.zeros((_D, 3))
        self.axes = np.zeros((_D, 3))
        for j, joint in enumerate(joints):
            A_PF[j] = joint.frame_on_parent().GetFixedPoseInBodyFrame().GetAsMatrix4()
            A_MC[j] = joint.frame_on_child().GetFixedPoseInBodyFrame().inverse().GetAsMatrix4()
            axis = np.asarray(joint.revolute_axis(), dtype=float)
            self.axes[j] = axis_M[j] = axis / np.linalg.norm(axis)
        K = np.zeros((_D, 4, 4))
        K[:, :3, :3] = [_skew(a) for a in axis_M]
        # X_PC(q) = X_PF X_FM(q) X_MC, X_FM = I + sin(q) K + (1 - cos(q)) K² (Rodrigues): an
        # affine function of (1, sin q, 1 - cos q) with constant 4x4 coefficients.
        coeff = np.stack([A_PF @ M @ A_MC for M in (np.eye(4)[None], K, K @ K)], axis=1)

        # Bodies: 0 the torso, 1 + j the child of joint j.
        self.masses = np.array(
            [torso.default_mass()] + [jt.child_body().default_mass() for jt in joints]
        )
        self.body_com = np.array(
            [torso.default_com()] + [jt.child_body().default_com() for jt in joints]
        )
        if not np.all(np.isfinite(self.masses)) or np.any(self.masses < 0):
            raise InputError("every body of the KHR-1HV needs a finite, non-negative mass")
        self.total_mass = float(self.masses.sum())
        # Three homogeneous columns carried along with each child body's pose: the joint
        # axis (a direction), the joint origin (M's origin) and the body's CoM, in C.
        X_CM = np.linalg.inv(A_MC)
        V = np.zeros((_D, 4, 3))
        V[:, :3, 0] = np.einsum("jab,jb->ja", X_CM[:, :3, :3], axis_M)
        V[:, :3, 1] = X_CM[:, :3, 3]
        V[:, 3, 1] = 1.0
        V[:, :3, 2] = self.body_com[1:]
        V[:, 3, 2] = 1.0
        # Coefficients (19, 3, 28): row k of joint j gives the flattened 4x7 block
        # [X_PC | X_PC V] for the k-th of (1, sin q, 1 - cos q).
        ext = np.concatenate([coeff, coeff @ V[:, None]], axis=3)  # (19, 3, 4, 7)
        self._coeff = np.ascontiguousarray(ext.reshape(_D, 3, 28))
        # Subtree masses: joint k moves child body j when ancestors[j, k].
        self._subtree_mass = (ancestors * self.masses[1:, None]).T.copy()  # (19 joints, 19)
        self._subtree_total = self._subtree_mass.sum(axis=1)
        self._torso_moment = self.masses[0] * self.body_com[0]

        # Sole frames: their foot body's joint, fixed pose, and the chain of joints to them.
        self._sole = {}
        for side in ("left", "right"):
            frame = plant.GetFrameByName(f"{side}_sole", model)
            body = int(frame.body().index())
            if body not in child_of:
                raise InputError(f"{side}_sole is not attached to a joint's child body")
            j = child_of[body]
            self._sole[side] = {
                "joint": j,
                "A": frame.GetFixedPoseInBodyFrame().GetAsMatrix4(),
                "chain": ancestors[j].copy(),
            }
        # Sign of each joint's effect on the other sole seen from the stance sole: + on the
        # other leg's chain, - on the stance leg's, 0 elsewhere.
        for side in ("left", "right"):
            sign = self._sole[other_side(side)]["chain"] - self._sole[side]["chain"]
            self._sole[side]["sign"] = sign
        self._internal_order(coeff_ext=self._coeff)

    def _internal_order(self, coeff_ext: np.ndarray) -> None:
        """Order the joints level by level (``order[i]`` is the joint at internal index
        ``i``) so that, when the tree is a set of chains, the parents of each level are a
        prefix of the previous level: the forward pass then composes whole slices."""
        order: list[int] = list(self.levels[0])
        bounds = [(0, len(order))]
        chains = True
        for k in range(1, len(self.levels)):
            prev = order[bounds[-1][0] : bounds[-1][1]]
            level = sorted(self.levels[k], key=lambda j: prev.index(self.parent[j]))
            parents = [prev.index(self.parent[j]) for j in level]
            chains = chains and parents == list(range(len(level)))
            bounds.append((len(order), len(order) + len(level)))
            order.extend(level)
        self._order = np.array(order)
        self._position = np.argsort(self._order)  # joint -> internal index
        self._bounds = bounds
        self._chains = chains
        # Parents of each level as internal indices (used when the tree is not chains).
        self._level_parents = [
            self._position[self.parent[self._order[a:b]]] if k else None
            for k, (a, b) in enumerate(bounds)
        ]
        o = self._order
        self._coeff_i = np.ascontiguousarray(coeff_ext[o])
        self._masses_i = self.masses[1:][o]
        self._subtree_mass_i = self._subtree_mass[np.ix_(o, o)]
        self._subtree_total_i = self._subtree_total[o]
        for sole in self._sole.values():
            sole["joint_i"] = int(self._position[sole["joint"]])
            sole["chain_i"] = sole["chain"][o][:, None, None]
            sole["sign_i"] = sole["sign"][o][:, None, None]

    # --- forward kinematics -----------------------------------------------------------------
    def _check(self, Q) -> np.ndarray:
        q = np.asarray(Q, dtype=float)
        if q.ndim == 1:
            q = q[None]
        if q.ndim != 2 or q.shape[1] != _D:
            raise InputError(f"poses must have shape ({_D},) or (N, {_D}), got {np.shape(Q)}")
        return q

    def _forward(self, q: np.ndarray) -> np.ndarray:
        """:meth:`body_transforms` in the internal joint order (``self._order``)."""
        n = q.shape[0]
        basis = np.empty((_D, n, 3))
        basis[:, :, 0] = 1.0
        qt = q.T[self._order]
        np.sin(qt, out=basis[:, :, 1])
        np.cos(qt, out=basis[:, :, 2])
        np.subtract(1.0, basis[:, :, 2], out=basis[:, :, 2])
        local = (basis @ self._coeff_i).reshape(_D, n, 4, 7)  # X_PC(q) [I | V]
        T = np.empty_like(local)
        for k, (a, b) in enumerate(self._bounds):
            if k == 0:
                T[a:b] = local[a:b]
            elif self._chains:
                pa = self._bounds[k - 1][0]
                np.matmul(T[pa : pa + b - a, :, :, :4], local[a:b], out=T[a:b])
            else:
                T[a:b] = T[self._level_parents[k], :, :, :4] @ local[a:b]
        return T

    def body_transforms(self, Q: np.ndarray) -> np.ndarray:
        """Poses of every joint's child body in the TORSO frame, JOINT-major:
        ``(19, N, 4, 7)`` for poses ``Q`` ``(N, 19)`` (rad), in :data:`JOINT_NAMES` order.

        ``[j, n, :, :4]`` is the homogeneous transform of joint ``j``'s child body
        (translations in m); columns 4, 5, 6 are homogeneous vectors in the torso frame:
        the joint's axis (direction, last entry 0), the joint's origin and the child body's
        CoM (points, m).
        """
        return self._forward(self._check(Q))[self._position]

    def body_poses(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Poses in the TORSO frame of every joint's child body for poses ``Q`` ``(N, 19)``.

        Returns ``R`` ``(N, 19, 3, 3)`` and ``p`` ``(N, 19, 3)`` (m) of the child body of each
        joint (in :data:`JOINT_NAMES` order), and each joint's axis ``(N, 19, 3)`` and origin
        ``(N, 19, 3)`` (m), both in the torso frame.
        """
        T = self.body_transforms(Q).transpose(1, 0, 2, 3)
        return T[..., :3, :3], T[..., :3, 3], T[..., :3, 4], T[..., :3, 5]

    def relative(
        self,
        Q: np.ndarray,
        stance: str,
        jacobians: bool = True,
        com_jacobian: bool = True,
        angular_jacobian: bool = True,
    ) -> RelativeKinematics:
        """The other sole and the CoM relative to the ``stance`` sole, for poses ``Q``
        (``(N, 19)`` or ``(19,)``; a single pose gives arrays with a leading axis of 1).

        ``jacobians`` False skips all Jacobians; ``com_jacobian``/``angular_jacobian`` False
        skip ``Jc``/``Jw`` (left ``None``)."""
        if stance not in ("left", "right"):
            raise InputError(f"stance must be 'left' or 'right', got {stance!r}")
        if self._kernel is not None:
            return self._relative_compiled(
                self._check(Q),
                stance,
                jacobians,
                jacobians and com_jacobian,
                jacobians and angular_jacobian,
            )
        return self._relative_numpy(
            self._check(Q), stance, jacobians, com_jacobian, angular_jacobian
        )

    def _relative_compiled(self, q, stance, jacobians, com_jacobian, angular_jacobian):
        n = q.shape[0]
        p, R, com = np.empty((n, 3)), np.empty((n, 3, 3)), np.empty((n, 3))
        Jp = np.empty((n, 3, _D)) if jacobians else _NO_JACOBIAN
        Jc = np.empty((n, 3, _D)) if com_jacobian else _NO_JACOBIAN
        Jw = np.empty((n, 3, _D)) if angular_jacobian else _NO_JACOBIAN
        self._kernel(
            np.ascontiguousarray(q),
            *self._kernel_args[stance],
            p,
            R,
            com,
            jacobians,
            com_jacobian,
            angular_jacobian,
            Jp,
            Jc,
            Jw,
        )
        return RelativeKinematics(
            p,
            R,
            com,
            Jp=Jp if jacobians else None,
            Jw=Jw if angular_jacobian else None,
            Jc=Jc if com_jacobian else None,
            compiled=True,
        )

    def _relative_numpy(self, Q, stance, jacobians, com_jacobian, angular_jacobian):
        T = self._forward(Q)  # internal order
        st, ot = self._sole[stance], self._sole[other_side(stance)]
        T_TS = T[st["joint_i"], :, :, :4] @ st["A"]  # (N, 4, 4)
        T_TO = T[ot["joint_i"], :, :, :4] @ ot["A"]
        R_ST = T_TS[:, :3, :3].transpose(0, 2, 1)
        p_TS = T_TS[:, :3, 3]
        p_TO = T_TO[:, :3, 3]
        coms = T[:, :, :3, 6]  # (19, N, 3)
        com_T = self._torso_moment + np.tensordot(self._masses_i, coms, axes=(0, 0))
        com_T /= self.total_mass
        rel = RelativeKinematics(
            (R_ST @ (p_TO - p_TS)[:, :, None])[:, :, 0],
            R_ST @ T_TO[:, :3, :3],
            (R_ST @ (com_T - p_TS)[:, :, None])[:, :, 0],
        )
        if not jacobians:
            return rel
        axis = T[:, :, :3, 4]  # (19, N, 3)
        origin = T[:, :, :3, 5]
        back = self._position  # internal -> JOINT_NAMES columns
        # Other sole: sign_j a_j x (p_O - o_j).
        jp = _cross(axis, p_TO - origin)
        jp *= st["sign_i"]
        rel.Jp = (R_ST @ jp.transpose(1, 2, 0))[:, :, back]
        if com_jacobian:
            # CoM: a_j x (S_j - m_j o_j) / M - [j in stance leg] a_j x (c - o_j), with S_j
            # the mass moment of joint j's subtree.
            moment = np.tensordot(self._subtree_mass_i, coms, axes=(1, 0))  # (19, N, 3)
            lever = moment - self._subtree_total_i[:, None, None] * origin
            lever /= self.total_mass
            lever -= st["chain_i"] * (com_T - origin)
            jc = _cross(axis, lever)
            rel.Jc = (R_ST @ jc.transpose(1, 2, 0))[:, :, back]
        if angular_jacobian:
            rel.Jw = (R_ST @ (axis * st["sign_i"]).transpose(1, 2, 0))[:, :, back]
        return rel

    # --- task maps of the skills ------------------------------------------------------------
    def task(
        self, kind: str, Q: np.ndarray, stance: str, jacobian: bool = True
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Task values ``(N, 4)`` and Jacobians ``(N, 4, 19)`` (or ``None``) of a phase skill.

        ``kind``: ``"swing"`` (``(px, py, pz, psi)``: the other sole's position, m, and yaw,
        rad) or ``"weight_shift"`` (``(dx, dy, psi, s)``), both in the ``stance``-sole frame
        (:func:`phase_task_from`).
        """
        if kind not in _KINDS:
            raise InputError(f"kind must be 'swing' or 'weight_shift', got {kind!r}")
        rel = self.relative(
            Q,
            stance,
            jacobians=jacobian,
            com_jacobian=kind == "weight_shift",
            angular_jacobian=True,
        )
        return phase_task_from(kind, rel, jacobian)


#: The placeholder for a Jacobian the compiled kernel is not asked for (one array type).
_NO_JACOBIAN = np.empty((0, 3, _D))


def _relative_kernel(
    q, coeff, parent, order, masses, subtree_total, torso_moment, total_mass,
    A_st, A_ot, st_joint, ot_joint, sign, chain, p_out, R_out, com_out,
    jacobians, com_jacobian, angular_jacobian, Jp, Jc, Jw,
):  # fmt: skip
    """:meth:`KHR1HVKinematics.relative` for poses ``q`` ``(N, 19)`` into the given outputs,
    one pose at a time, as numba compiles it (:func:`compiled_kernel`). The same formulas as
    the numpy path (docs/DESIGN.md §4.5), in the internal joint order; only the top three
    rows of each ``[X | X V]`` block are formed (the fourth is ``[0 0 0 1 0 1 1]``), and
    the subtree mass moments are summed from the leaves up."""
    n = q.shape[0]
    D = coeff.shape[0]
    T = np.empty((D, 3, 7))
    moment = np.empty((D, 3))
    R_TS = np.empty((3, 3))
    R_TO = np.empty((3, 3))
    p_TS = np.empty(3)
    p_TO = np.empty(3)
    com_T = np.empty(3)
    v = np.empty(3)
    w = np.empty(3)
    for i in range(n):
        for j in range(D):
            angle = q[i, order[j]]
            s = np.sin(angle)
            c = 1.0 - np.cos(angle)
            pj = parent[j]
            for a in range(3):
                for b in range(7):
                    T[j, a, b] = coeff[j, 0, a, b] + s * coeff[j, 1, a, b] + c * coeff[j, 2, a, b]
            if pj >= 0:
                # X_TC = X_TP X_PC: rows a of the parent times the local block, whose
                # fourth row is the homogeneous [0 0 0 1 0 1 1].
                for b in range(7):
                    l0 = T[j, 0, b]
                    l1 = T[j, 1, b]
                    l2 = T[j, 2, b]
                    h = 0.0 if b < 3 or b == 4 else 1.0
                    for a in range(3):
                        w[a] = T[pj, a, 0] * l0 + T[pj, a, 1] * l1 + T[pj, a, 2] * l2
                        w[a] += T[pj, a, 3] * h
                    for a in range(3):
                        T[j, a, b] = w[a]
        for a in range(3):
            for b in range(3):
                R_TS[a, b] = T[st_joint, a, 0] * A_st[0, b] + T[st_joint, a, 1] * A_st[1, b]
                R_TS[a, b] += T[st_joint, a, 2] * A_st[2, b]
                R_TO[a, b] = T[ot_joint, a, 0] * A_ot[0, b] + T[ot_joint, a, 1] * A_ot[1, b]
                R_TO[a, b] += T[ot_joint, a, 2] * A_ot[2, b]
            p_TS[a] = T[st_joint, a, 0] * A_st[0, 3] + T[st_joint, a, 1] * A_st[1, 3]
            p_TS[a] += T[st_joint, a, 2] * A_st[2, 3] + T[st_joint, a, 3]
            p_TO[a] = T[ot_joint, a, 0] * A_ot[0, 3] + T[ot_joint, a, 1] * A_ot[1, 3]
            p_TO[a] += T[ot_joint, a, 2] * A_ot[2, 3] + T[ot_joint, a, 3]
        for a in range(3):
            total = 0.0
            for j in range(D):
                total += masses[j] * T[j, a, 6]
            com_T[a] = (torso_moment[a] + total) / total_mass
        for a in range(3):
            p_out[i, a] = 0.0
            com_out[i, a] = 0.0
            for b in range(3):
                p_out[i, a] += R_TS[b, a] * (p_TO[b] - p_TS[b])
                com_out[i, a] += R_TS[b, a] * (com_T[b] - p_TS[b])
                R_out[i, a, b] = 0.0
                for k in range(3):
                    R_out[i, a, b] += R_TS[k, a] * R_TO[k, b]
        if not jacobians:
            continue
        if com_jacobian:
            for j in range(D):
                for a in range(3):
                    moment[j, a] = masses[j] * T[j, a, 6]
            for j in range(D - 1, -1, -1):  # children come after their parents
                if parent[j] >= 0:
                    for a in range(3):
                        moment[parent[j], a] += moment[j, a]
        for j in range(D):
            col = order[j]
            ax0, ax1, ax2 = T[j, 0, 4], T[j, 1, 4], T[j, 2, 4]
            o0, o1, o2 = T[j, 0, 5], T[j, 1, 5], T[j, 2, 5]
            d0, d1, d2 = p_TO[0] - o0, p_TO[1] - o1, p_TO[2] - o2
            v[0] = (ax1 * d2 - ax2 * d1) * sign[j]
            v[1] = (ax2 * d0 - ax0 * d2) * sign[j]
            v[2] = (ax0 * d1 - ax1 * d0) * sign[j]
            for a in range(3):
                Jp[i, a, col] = R_TS[0, a] * v[0] + R_TS[1, a] * v[1] + R_TS[2, a] * v[2]
            if com_jacobian:
                l0 = (moment[j, 0] - subtree_total[j] * o0) / total_mass
                l1 = (moment[j, 1] - subtree_total[j] * o1) / total_mass
                l2 = (moment[j, 2] - subtree_total[j] * o2) / total_mass
                l0 -= chain[j] * (com_T[0] - o0)
                l1 -= chain[j] * (com_T[1] - o1)
                l2 -= chain[j] * (com_T[2] - o2)
                w[0] = ax1 * l2 - ax2 * l1
                w[1] = ax2 * l0 - ax0 * l2
                w[2] = ax0 * l1 - ax1 * l0
                for a in range(3):
                    Jc[i, a, col] = R_TS[0, a] * w[0] + R_TS[1, a] * w[1] + R_TS[2, a] * w[2]
            if angular_jacobian:
                for a in range(3):
                    Jw[i, a, col] = (R_TS[0, a] * ax0 + R_TS[1, a] * ax1 + R_TS[2, a] * ax2) * sign[
                        j
                    ]


def compiled_kernel():
    """The compiled kinematics kernel (:func:`~drake_manifold.utils.numba_kernel` of the
    relative kinematics), or ``None`` without numba."""
    return numba_kernel(_relative_kernel)


_KINDS = ("swing", "weight_shift")


def sole_yaws(R: np.ndarray, Jw: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    """The other sole's yaw ``psi`` ``(N,)`` (rad) in the stance-sole frame from its
    rotations ``R`` ``(N, 3, 3)``: ``atan2(R10, R00)``, the angle of its x axis' ground
    projection; with the angular Jacobians ``Jw`` ``(N, 3, 19)`` also ``dpsi/dq``
    ``(N, 19)``: ``Jw_z - R20 (Jw_x R00 + Jw_y R10) / (R00² + R10²)`` (exact, as
    :func:`~drake_manifold.humanoid.skills.task_space.sole_yaw_jacobian`)."""
    r00, r10, r20 = R[:, 0, 0], R[:, 1, 0], R[:, 2, 0]
    yaw = np.arctan2(r10, r00)
    if Jw is None:
        return yaw, None
    scale = (r20 / (r00 * r00 + r10 * r10))[:, None]
    return yaw, Jw[:, 2] - scale * (Jw[:, 0] * r00[:, None] + Jw[:, 1] * r10[:, None])


def phase_task_from(
    kind: str, rel: RelativeKinematics, jacobian: bool = True
) -> tuple[np.ndarray, np.ndarray | None]:
    """The task values ``(N, 4)`` and Jacobians ``(N, 4, 19)`` (or ``None``) of phase
    ``kind`` from relative kinematics (with ``Jw``, and for the weight shift ``Jc``, when
    ``jacobian``): swing ``(px, py, pz, psi)``, weight shift ``(dx, dy, psi, s)``
    (:func:`weight_shift_task_from`), ``psi`` from :func:`sole_yaws`."""
    if kind == "weight_shift":
        return weight_shift_task_from(rel, jacobian)
    if kind != "swing":
        raise InputError(f"kind must be 'swing' or 'weight_shift', got {kind!r}")
    if jacobian and rel.Jw is None:
        raise InputError("the swing task's Jacobian needs the angular Jacobian Jw")
    if rel.compiled:
        return _compiled_task(False, rel, jacobian)
    yaw, dyaw = sole_yaws(rel.R, rel.Jw if jacobian else None)
    x = np.column_stack([rel.p, yaw])
    if not jacobian:
        return x, None
    return x, np.concatenate([rel.Jp, dyaw[:, None, :]], axis=1)


def weight_shift_task_from(
    rel: RelativeKinematics, jacobian: bool = True
) -> tuple[np.ndarray, np.ndarray | None]:
    """``(dx, dy, psi, s)`` ``(N, 4)`` and its Jacobian ``(N, 4, 19)`` from relative
    kinematics (with ``Jp``, ``Jw`` and ``Jc`` when ``jacobian``): ``s = 1 - (c·o)/(o·o)``,
    ``o`` the other sole's and ``c`` the CoM's ground projection, ``psi`` the other sole's
    yaw (:func:`sole_yaws`)."""
    if jacobian and (rel.Jc is None or rel.Jw is None):
        raise InputError("the weight shift's Jacobian needs the CoM and angular Jacobians")
    if rel.compiled:
        return _compiled_task(True, rel, jacobian)
    o, c = rel.p[:, :2], rel.com[:, :2]
    oo = np.einsum("na,na->n", o, o)
    co = np.einsum("na,na->n", c, o)
    yaw, dyaw = sole_yaws(rel.R, rel.Jw if jacobian else None)
    x = np.column_stack([o, yaw, 1.0 - co / oo])
    if not jacobian:
        return x, None
    jo, jc = rel.Jp[:, :2], rel.Jc[:, :2]
    d_co = np.einsum("naj,na->nj", jc, o) + np.einsum("naj,na->nj", jo, c)
    d_oo = 2.0 * np.einsum("naj,na->nj", jo, o)
    ds = -(d_co * oo[:, None] - co[:, None] * d_oo) / (oo**2)[:, None]
    return x, np.concatenate([jo, dyaw[:, None, :], ds[:, None, :]], axis=1)


def _compiled_task(weight_shift: bool, rel: RelativeKinematics, jacobian: bool):
    """:func:`phase_task_from` by the compiled :func:`_task_kernel`."""
    n = len(rel.p)
    x = np.empty((n, 4))
    J = np.empty((n, 4, _D)) if jacobian else _NO_JACOBIAN
    jp = rel.Jp if jacobian else _NO_JACOBIAN
    jw = rel.Jw if jacobian else _NO_JACOBIAN
    jc = rel.Jc if jacobian and weight_shift else _NO_JACOBIAN
    numba_kernel(_task_kernel)(weight_shift, rel.p, rel.R, rel.com, jp, jw, jc, jacobian, x, J)
    return x, (J if jacobian else None)


def _task_kernel(weight_shift, p, R, com, Jp, Jw, Jc, jacobian, x, J):
    """:func:`phase_task_from` into ``x`` ``(N, 4)`` and ``J`` ``(N, 4, 19)``, one pose at a
    time (compiled by :func:`~drake_manifold.utils.numba_kernel`): the swing's
    ``(px, py, pz, psi)`` or, with ``weight_shift``, ``(dx, dy, psi, s)``."""
    for i in range(p.shape[0]):
        r00, r10, r20 = R[i, 0, 0], R[i, 1, 0], R[i, 2, 0]
        yaw = np.arctan2(r10, r00)
        scale = r20 / (r00 * r00 + r10 * r10)
        o0, o1 = p[i, 0], p[i, 1]
        c0, c1 = com[i, 0], com[i, 1]
        oo = o0 * o0 + o1 * o1
        co = c0 * o0 + c1 * o1
        x[i, 0], x[i, 1] = o0, o1
        if weight_shift:
            x[i, 2], x[i, 3] = yaw, 1.0 - co / oo
        else:
            x[i, 2], x[i, 3] = p[i, 2], yaw
        if not jacobian:
            continue
        for j in range(Jp.shape[2]):
            jo0, jo1 = Jp[i, 0, j], Jp[i, 1, j]
            dyaw = Jw[i, 2, j] - scale * (Jw[i, 0, j] * r00 + Jw[i, 1, j] * r10)
            J[i, 0, j], J[i, 1, j] = jo0, jo1
            if weight_shift:
                d_co = (Jc[i, 0, j] * o0 + Jc[i, 1, j] * o1) + (jo0 * c0 + jo1 * c1)
                d_oo = 2.0 * (jo0 * o0 + jo1 * o1)
                J[i, 2, j] = dyaw
                J[i, 3, j] = -(d_co * oo - co * d_oo) / (oo * oo)
            else:
                J[i, 2, j] = Jp[i, 2, j]
                J[i, 3, j] = dyaw


@cache
def default_kinematics() -> KHR1HVKinematics:
    """One shared :class:`KHR1HVKinematics` of the packaged model (built on first use)."""
    return KHR1HVKinematics()


class PhaseTaskMap:
    """The task map of one phase skill (``kind``, ``stance``) on batched kinematics.

    ``task_map(q)``: ``(19,) -> (4,)`` or ``(N, 19) -> (N, 4)``; ``task_jacobian(q)``:
    ``(19,) -> (4, 19)`` or ``(N, 19) -> (N, 4, 19)``. Same values as the skills'
    ``task_map``/``task_jacobian`` (Drake), much faster.
    """

    def __init__(self, kind: str, stance: str, kinematics: KHR1HVKinematics | None = None):
        if kind not in _KINDS:
            raise InputError(f"kind must be 'swing' or 'weight_shift', got {kind!r}")
        if stance not in ("left", "right"):
            raise InputError(f"stance must be 'left' or 'right', got {stance!r}")
        self.kind = kind
        self.stance = stance
        self.kinematics = kinematics or default_kinematics()

    def task_map(self, q: np.ndarray) -> np.ndarray:
        q = as_array(q, "q", (_D,), allow_batch=True)
        x, _ = self.kinematics.task(self.kind, q, self.stance, jacobian=False)
        return x[0] if q.ndim == 1 else x

    def task_jacobian(self, q: np.ndarray) -> np.ndarray:
        q = as_array(q, "q", (_D,), allow_batch=True)
        _, J = self.kinematics.task(self.kind, q, self.stance, jacobian=True)
        return J[0] if q.ndim == 1 else J

    def task_and_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Both at once for ``(N, 19)`` poses (no input checks: the planner's hot path)."""
        return self.kinematics.task(self.kind, q, self.stance, jacobian=True)
