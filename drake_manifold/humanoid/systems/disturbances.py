"""Pushes on the KHR-1HV's torso: the :class:`Push` record, its CLI spelling, random pushes,
and :class:`PushSource`, the system that applies them to the plant.

A push is a constant world-frame force on the torso (applied at the torso body's origin)
over ``[time_s, time_s + duration_s)``; its impulse is ``|force| * duration`` (N s), at most
:data:`MAX_PUSH_IMPULSE_NS` and its force at most :data:`MAX_PUSH_FORCE_N`.
:class:`PushSource` outputs the pushes as a list of ``ExternallyAppliedSpatialForce`` for
``plant.get_applied_spatial_force_input_port()``; on a discrete plant each push's force is
averaged over the plant step, so that the plant (which holds its input over a step) receives
every push's full impulse whatever its start and duration;
:func:`draw_push_arrows` draws them in Meshcat (an arrow pointing along the force, at the
torso, visible while the push is active), live and in a recording.

Frames and units: world x forward, y left, z up; newtons, seconds, metres.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Cylinder, Meshcat, MeshcatAnimation, Rgba, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce, MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.systems.framework import Context, LeafSystem

from drake_manifold.errors import InputError
from drake_manifold.humanoid.robot.model import TORSO_BODY
from drake_manifold.utils.callbacks import weak_method

__all__ = [
    "DEFAULT_PUSH_DURATION_S",
    "MAX_PUSHES",
    "MAX_PUSH_FORCE_N",
    "MAX_PUSH_IMPULSE_NS",
    "Push",
    "PushSource",
    "draw_push_arrows",
    "parse_push",
    "random_pushes",
]

#: Duration of a push when its spec gives none (s).
DEFAULT_PUSH_DURATION_S = 0.1
#: The KHR-1HV's mass (kg, the sum of the SDF's links; a test checks it against the plant):
#: the push bounds below are in terms of what they would do to it.
ROBOT_MASS_KG = 1.58
#: Largest impulse of a push (N s): one that changes the whole robot's velocity by 10 m/s
#: (36 km/h). No push near it can be survived (the push benchmarks' are below 1 N s), and
#: beyond it the contact solver is asked for states no walk has.
MAX_PUSH_IMPULSE_NS = ROBOT_MASS_KG * 10.0
#: Largest force of a push (N): one that accelerates the whole robot at 1000 g.
MAX_PUSH_FORCE_N = ROBOT_MASS_KG * 9.81 * 1000.0
#: Most pushes in one walk: :class:`PushSource` visits each push at every plant step and the
#: recording draws each as its own arrow, so a walk's cost grows with their number (1000
#: pushes add about 1 ms per plant step); 1000 is one every 2 ms of a 1-step walk.
MAX_PUSHES = 1000
#: Arrow length per newton in Meshcat (m/N), and its bounds (m).
ARROW_M_PER_N = 0.01
ARROW_LENGTH_BOUNDS_M = (0.03, 0.25)


@dataclass(frozen=True)
class Push:
    """A constant world-frame force on the torso.

    Attributes:
        time_s: start time (s, >= 0).
        force: ``(fx, fy, fz)`` (N, world frame).
        duration_s: how long it acts (s, > 0).
    """

    time_s: float
    force: tuple[float, float, float]
    duration_s: float = DEFAULT_PUSH_DURATION_S

    def __post_init__(self):
        try:
            force = np.asarray(self.force, dtype=float).ravel()
        except (TypeError, ValueError):
            force = np.full(1, np.nan)
        if force.shape != (3,) or not np.all(np.isfinite(force)):
            raise InputError(f"a push force needs 3 finite components (N), got {self.force!r}")
        t, d = _seconds(self.time_s, "time"), _seconds(self.duration_s, "duration")
        if not (np.isfinite(t) and t >= 0.0):
            raise InputError(f"a push time must be >= 0 s, got {self.time_s!r}")
        if not (np.isfinite(d) and d > 0.0):
            raise InputError(f"a push duration must be > 0 s, got {self.duration_s!r}")
        scale = float(np.max(np.abs(force)))  # no overflow for a force near the float limit
        magnitude = scale * float(np.linalg.norm(force / scale)) if scale > 0.0 else 0.0
        if magnitude > MAX_PUSH_FORCE_N:
            raise InputError(
                f"a push force is at most {MAX_PUSH_FORCE_N:.0f} N (1000 g on the robot's "
                f"{ROBOT_MASS_KG} kg), got {magnitude:.4g} N"
            )
        if magnitude * d > MAX_PUSH_IMPULSE_NS:
            raise InputError(
                f"a push impulse is at most {MAX_PUSH_IMPULSE_NS:.1f} N s (it would change the "
                f"whole {ROBOT_MASS_KG} kg robot's velocity by 10 m/s), got "
                f"{magnitude * d:.4g} N s ({magnitude:.4g} N for {d:g} s)"
            )
        object.__setattr__(self, "force", tuple(float(f) for f in force))
        object.__setattr__(self, "time_s", t)
        object.__setattr__(self, "duration_s", d)

    @property
    def end_s(self) -> float:
        """End time (s)."""
        return self.time_s + self.duration_s

    @property
    def impulse(self) -> float:
        """``|force| * duration`` (N s)."""
        return float(np.linalg.norm(self.force) * self.duration_s)

    def active(self, t: float) -> bool:
        """Whether the push acts at time ``t`` (s)."""
        return self.time_s <= t < self.end_s

    def overlap(self, t0: float, t1: float) -> float:
        """How long (s) the push acts within ``[t0, t1)``."""
        return max(0.0, min(t1, self.end_s) - max(t0, self.time_s))

    def to_json(self) -> dict:
        return {
            "time_s": self.time_s,
            "force_n": list(self.force),
            "duration_s": self.duration_s,
            "impulse_ns": self.impulse,
        }


def _seconds(value: object, what: str) -> float:
    """A push's time or duration as a float (s); an :class:`InputError` for a non-number."""
    if isinstance(value, bool):
        raise InputError(f"a push {what} must be a number of seconds, got {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise InputError(f"a push {what} must be a number of seconds, got {value!r}") from None


_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_SPEC = re.compile(rf"^({_NUMBER}):({_NUMBER}),({_NUMBER}),({_NUMBER})(?::({_NUMBER}))?$")


def parse_push(spec: str) -> Push:
    """A :class:`Push` from its CLI spelling ``T:FX,FY,FZ[:DURATION]`` (s, N, N, N, s), e.g.
    ``1.8:0,5,0`` or ``2.5:8,0,0:0.05``; the duration defaults to
    :data:`DEFAULT_PUSH_DURATION_S`. Raises :class:`InputError` naming the spec."""
    match = _SPEC.match(str(spec).replace(" ", ""))
    if match is None:
        raise InputError(
            f"bad push {spec!r}: expected T:FX,FY,FZ[:DURATION] (seconds, newtons), e.g. "
            "1.8:0,5,0 or 2.5:8,0,0:0.05"
        )
    t, fx, fy, fz, d = match.groups()
    try:
        duration = float(d or DEFAULT_PUSH_DURATION_S)
        return Push(float(t), (float(fx), float(fy), float(fz)), duration)
    except InputError as exc:
        raise InputError(f"bad push {spec!r}: {exc}") from None


def random_pushes(
    n: int,
    impulse: float,
    rng: np.random.Generator | int,
    t_range: tuple[float, float],
    duration_s: float = DEFAULT_PUSH_DURATION_S,
) -> tuple[Push, ...]:
    """``n`` horizontal pushes of the given ``impulse`` (N s), each in a uniformly random
    direction and starting at a uniformly random time in ``t_range`` (s), sorted by time.

    ``rng``: a seeded ``numpy.random.Generator`` or an int seed.
    """
    if isinstance(n, bool) or int(n) != n or n < 0:
        raise InputError(f"the number of pushes must be an integer >= 0, got {n!r}")
    if not (np.isfinite(impulse) and impulse > 0):
        raise InputError(f"the push impulse must be > 0 N s, got {impulse!r}")
    if n > MAX_PUSHES:
        raise InputError(f"at most {MAX_PUSHES} pushes, got {n}")
    lo, hi = (float(v) for v in t_range)
    if not (0.0 <= lo <= hi):
        raise InputError(f"bad push time range {t_range}")
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    times = np.sort(rng.uniform(lo, hi, int(n)))
    angles = rng.uniform(-np.pi, np.pi, int(n))
    magnitude = float(impulse) / float(duration_s)
    return tuple(
        Push(float(t), (magnitude * np.cos(a), magnitude * np.sin(a), 0.0), duration_s)
        for t, a in zip(times, angles, strict=True)
    )


class PushSource(LeafSystem):
    """Applies scheduled pushes to the torso.

    .. pydrake_system::

        name: PushSource
        output_ports:
        - spatial_forces

    Output port ``spatial_forces`` (abstract): a ``list`` of
    ``ExternallyAppliedSpatialForce`` on the torso body (at its origin, world-frame force),
    one per push acting in the plant step ``[t, t + h)`` that starts at the context's time
    ``t`` (empty when none), for ``plant.get_applied_spatial_force_input_port()``. It
    depends on time only. On a discrete plant (``h = plant.time_step() > 0``) each force is
    the push's mean over that step (``force * overlap / h``): the plant holds its input
    over the step, so the momentum it receives is each push's full impulse, also for a push
    that does not start or end on a step (a push shorter than a step is spread over it). On
    a continuous plant it is the force of each push active at ``t``.

    Args:
        plant: the plant with the robot (finalised).
        model: the robot's model instance.
        pushes: the pushes (any order).
    """

    def __init__(self, *, plant: MultibodyPlant, model: ModelInstanceIndex, pushes: Sequence[Push]):
        super().__init__()
        self.pushes: tuple[Push, ...] = tuple(sorted(pushes, key=lambda p: p.time_s))
        if not all(isinstance(p, Push) for p in self.pushes):
            raise InputError("PushSource needs a sequence of Push")
        if len(self.pushes) > MAX_PUSHES:
            raise InputError(f"at most {MAX_PUSHES} pushes, got {len(self.pushes)}")
        self._body_index = plant.GetBodyByName(TORSO_BODY, model).index()
        #: The plant's step (s); 0 for a continuous plant.
        self.time_step = float(plant.time_step())
        self.DeclareAbstractOutputPort(
            "spatial_forces",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            weak_method(self._calc),
            prerequisites_of_calc={self.time_ticket()},
        )

    def step_forces(self, t: float) -> list[np.ndarray]:
        """The force ``(3,)`` (N, world) of each push acting in the plant step that starts at
        ``t`` (s): its mean over the step on a discrete plant, its force at ``t`` on a
        continuous one (see the class docstring)."""
        h = self.time_step
        out = []
        for push in self.pushes:
            if push.time_s > t + h:
                break  # sorted by start: no later push acts in this step
            if h > 0.0:
                share = push.overlap(t, t + h) / h
                if share > 0.0:
                    out.append(share * np.asarray(push.force))
            elif push.active(t):
                out.append(np.asarray(push.force))
        return out

    def active_force(self, t: float) -> np.ndarray:
        """The total push force ``(3,)`` (N, world) applied in the plant step that starts at
        time ``t`` (s)."""
        return np.sum(self.step_forces(t), axis=0) if self.pushes else np.zeros(3)

    def _calc(self, context: Context, value: AbstractValue) -> None:
        forces = []
        for force in self.step_forces(context.get_time()):
            applied = ExternallyAppliedSpatialForce()
            applied.body_index = self._body_index
            applied.p_BoBq_B = np.zeros(3)
            applied.F_Bq_W = SpatialForce(np.zeros(3), force)
            forces.append(applied)
        value.set_value(forces)


# --------------------------------------------------------------------------------------
# Drawing
# --------------------------------------------------------------------------------------

_ARROW_COLOUR = Rgba(0.9, 0.1, 0.1, 0.9)


def _arrow_pose(origin: np.ndarray, force: np.ndarray) -> tuple[RigidTransform, float]:
    """Pose of an arrow whose tip is at ``origin`` and which points along ``force``
    (Meshcat cylinders are along their z axis), and its length (m)."""
    magnitude = float(np.linalg.norm(force))
    lo, hi = ARROW_LENGTH_BOUNDS_M
    length = float(np.clip(ARROW_M_PER_N * magnitude, lo, hi))
    direction = np.asarray(force) / max(magnitude, 1e-12)
    R = RotationMatrix.MakeFromOneVector(direction, 2)
    # The shaft ends at the torso: the push comes from outside.
    return RigidTransform(R, np.asarray(origin) - 0.5 * length * direction), length


def draw_push_arrows(
    meshcat: Meshcat,
    pushes: Sequence[Push],
    times: np.ndarray,
    torso_positions: np.ndarray,
    recording: MeshcatAnimation | None = None,
    path: str = "/drake/walk/pushes",
) -> None:
    """Draw each push as a red arrow ending at the torso and pointing along the force,
    shown only while the push is active.

    ``times`` ``(N,)`` (s) and ``torso_positions`` ``(N, 3)`` (m, world) sample the torso's
    path (e.g. the walk's state log). Into ``recording`` (the visualizer's animation) the
    arrows go frame by frame; without one, the live scene shows the last sample.
    """
    meshcat.Delete(path)
    times = np.asarray(times, dtype=float)
    torso_positions = np.asarray(torso_positions, dtype=float).reshape(-1, 3)
    for k, push in enumerate(pushes):
        name = f"{path}/{k:02d}"
        _, length = _arrow_pose(np.zeros(3), np.asarray(push.force))
        meshcat.SetObject(f"{name}/shaft", Cylinder(0.004, length), _ARROW_COLOUR)
        meshcat.SetObject(f"{name}/tail", Sphere(0.008), _ARROW_COLOUR)
        meshcat.SetTransform(f"{name}/tail", RigidTransform([0.0, 0.0, -0.5 * length]))
        meshcat.SetProperty(name, "visible", False)
        if not len(times):
            continue
        if recording is None:
            i = int(np.clip(np.searchsorted(times, push.time_s), 0, len(times) - 1))
            meshcat.SetTransform(name, _arrow_pose(torso_positions[i], push.force)[0])
            continue
        # Only the samples of the push's window (and the one after, to hide it): the cost of
        # drawing a walk's pushes grows with their durations, not with their number times the
        # walk's length.
        first = int(np.searchsorted(times, push.time_s, side="left"))
        last = int(np.searchsorted(times, push.end_s, side="left"))
        shown = None
        if first > 0:
            # Hidden from the start: an animation holds its first key before it.
            recording.SetProperty(recording.frame(float(times[0])), name, "visible", False)
            shown = False
        for i in range(first, min(last + 1, len(times))):
            t = float(times[i])
            frame = recording.frame(t)
            active = push.active(t)
            if active:
                recording.SetTransform(frame, name, _arrow_pose(torso_positions[i], push.force)[0])
            if active != shown:
                recording.SetProperty(frame, name, "visible", active)
                shown = active
