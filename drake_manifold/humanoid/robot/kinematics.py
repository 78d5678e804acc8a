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

The task maps of the skills follow (docs/DESIGN.md §3.1): swing ``x = p``; weight shift
``x = (p_x, p_y, 1 - (c·o)/(o·o))`` with ``o = p_xy``, ``c = com_xy``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from drake_manifold.errors import InputError, as_array
from drake_manifold.humanoid.robot.model import JOINT_NAMES, TORSO_BODY, other_side

__all__ = [
    "KHR1HVKinematics",
    "PhaseTaskMap",
    "RelativeKinematics",
    "default_kinematics",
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
    """

    def __init__(self, plant=None, model=None):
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
        T = self._forward(self._check(Q))  # internal order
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
        """Task values ``(N, 3)`` and Jacobians ``(N, 3, 19)`` (or ``None``) of a phase skill.

        ``kind``: ``"swing"`` (the other sole's position, m) or ``"weight_shift"``
        (``(dx, dy, s)``), both in the ``stance``-sole frame.
        """
        if kind not in ("swing", "weight_shift"):
            raise InputError(f"kind must be 'swing' or 'weight_shift', got {kind!r}")
        rel = self.relative(
            Q,
            stance,
            jacobians=jacobian,
            com_jacobian=kind == "weight_shift",
            angular_jacobian=False,
        )
        if kind == "swing":
            return rel.p, rel.Jp
        if kind == "weight_shift":
            return weight_shift_task_from(rel, jacobian)
        raise InputError(f"kind must be 'swing' or 'weight_shift', got {kind!r}")


def weight_shift_task_from(
    rel: RelativeKinematics, jacobian: bool = True
) -> tuple[np.ndarray, np.ndarray | None]:
    """``(dx, dy, s)`` ``(N, 3)`` and its Jacobian ``(N, 3, 19)`` from relative kinematics:
    ``s = 1 - (c·o)/(o·o)``, ``o`` the other sole's and ``c`` the CoM's ground projection."""
    o, c = rel.p[:, :2], rel.com[:, :2]
    oo = np.einsum("na,na->n", o, o)
    co = np.einsum("na,na->n", c, o)
    x = np.column_stack([o, 1.0 - co / oo])
    if not jacobian:
        return x, None
    jo, jc = rel.Jp[:, :2], rel.Jc[:, :2]
    d_co = np.einsum("naj,na->nj", jc, o) + np.einsum("naj,na->nj", jo, c)
    d_oo = 2.0 * np.einsum("naj,na->nj", jo, o)
    ds = -(d_co * oo[:, None] - co[:, None] * d_oo) / (oo**2)[:, None]
    return x, np.concatenate([jo, ds[:, None, :]], axis=1)


@cache
def default_kinematics() -> KHR1HVKinematics:
    """One shared :class:`KHR1HVKinematics` of the packaged model (built on first use)."""
    return KHR1HVKinematics()


class PhaseTaskMap:
    """The task map of one phase skill (``kind``, ``stance``) on batched kinematics.

    ``task_map(q)``: ``(19,) -> (3,)`` or ``(N, 19) -> (N, 3)``; ``task_jacobian(q)``:
    ``(19,) -> (3, 19)`` or ``(N, 19) -> (N, 3, 19)``. Same values as the skills'
    ``task_map``/``task_jacobian`` (Drake), much faster.
    """

    def __init__(self, kind: str, stance: str, kinematics: KHR1HVKinematics | None = None):
        if kind not in ("swing", "weight_shift"):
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
