"""A walk as data: :class:`WalkScenario`, loaded from YAML with Drake's typed loader.

Every knob of a walk that is data lives here (the footstep source, the phase durations,
the pushes, the planner's options, the simulation settings, what is recorded), so that a
walk can be written down, versioned and replayed::

    scenario = WalkScenario.from_yaml('''
    steps: 3
    seed: 7
    pushes:
    - {time_s: 1.8, force: [0.0, 5.0, 0.0]}
    reactive: true
    sim: legacy
    ''')
    summary = run_walk(scenario)  # drake_manifold.humanoid.sim.walk

The objects that are not data (a Meshcat, the step planner, a progress bar) are
:func:`~drake_manifold.humanoid.sim.walk.run_walk`'s arguments instead. Field names are
the keyword names of the walk's summary ``settings``; defaults are those of the embedded
walk. World frame: x forward, y left, z up; metres, seconds, newtons.

(This module keeps its annotations evaluated, not postponed: Drake's YAML loader reads the
dataclass fields' types.)
"""

import dataclasses
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from pydrake.common.yaml import yaml_dump, yaml_load, yaml_load_typed

from drake_manifold.errors import InputError
from drake_manifold.humanoid.planning.footstep_files import load_footsteps
from drake_manifold.humanoid.planning.footsteps import (
    DEFAULT_MAX_STEPS,
    MAX_WALK_STEPS,
    check_min_step,
    check_step_count,
)
from drake_manifold.humanoid.sim.settings import SimulationSettings
from drake_manifold.humanoid.systems.diagram import (
    DEFAULT_DWELL,
    DEFAULT_FINAL_HOLD,
    DEFAULT_PHASE_DURATIONS,
    DEFAULT_SETTLE,
)
from drake_manifold.humanoid.systems.disturbances import (
    DEFAULT_PUSH_DURATION_S,
    MAX_PUSH_IMPULSE_NS,
    MAX_PUSHES,
    ROBOT_MASS_KG,
    Push,
)
from drake_manifold.utils.validation import check_distinct_files, check_seed, is_whole_number

__all__ = [
    "DEFAULT_MIN_STEP_M",
    "DEFAULT_REACTIVE",
    "DEFAULT_STEPS",
    "MAX_WALK_STEPS",
    "RandomPushes",
    "ScenarioPush",
    "WalkScenario",
    "check_random_pushes",
    "load_walk_scenario",
]

#: The embedded default walk's number of steps.
DEFAULT_STEPS = 6
#: ... each swing foot landing at least 2.2 cm ahead of the stance foot (up to the learnt
#: range's end, less the sampling margin), so that every foot moves at least 4.4 cm per
#: step and the default walk covers at least 13 cm instead of stepping in place.
DEFAULT_MIN_STEP_M = 0.022
#: Reactive re-planning within a step is off by default: on the push benchmark (seeds 0-4)
#: it survives the same impulse as the per-step planner in all 16 cells, no more
#: (docs/DESIGN.md §6.6).
DEFAULT_REACTIVE = False


def check_random_pushes(n: int, impulse: float | None) -> tuple[int, float]:
    """``(n, impulse)`` of random pushes, checked: ``1 <= n <=``
    :data:`~drake_manifold.humanoid.systems.disturbances.MAX_PUSHES` needs an impulse in
    ``(0,`` :data:`~drake_manifold.humanoid.systems.disturbances.MAX_PUSH_IMPULSE_NS` ``]``
    (N s)."""
    if not is_whole_number(n) or n < 0:
        raise InputError(f"the number of random pushes must be an integer >= 0, got {n!r}")
    if n > MAX_PUSHES:
        raise InputError(
            f"at most {MAX_PUSHES} random pushes, got {n}: each push is visited at every plant "
            "step and drawn as its own arrow, so a walk's time and memory grow with their number"
        )
    if impulse is None:
        raise InputError("random pushes need an impulse (--push-impulse, N s)")
    if n < 1:
        raise InputError("--push-impulse needs --pushes N (N >= 1)")
    ok = isinstance(impulse, (int, float, np.number)) and not isinstance(impulse, bool)
    if not (ok and np.isfinite(impulse) and impulse > 0):
        raise InputError(f"the push impulse must be > 0 N s, got {impulse!r}")
    if impulse > MAX_PUSH_IMPULSE_NS:
        raise InputError(
            f"the push impulse is at most {MAX_PUSH_IMPULSE_NS:.1f} N s (it would change the "
            f"whole {ROBOT_MASS_KG} kg robot's velocity by 10 m/s), got {impulse:.4g} N s"
        )
    return int(n), float(impulse)


@dataclass
class ScenarioPush:
    """One push on the torso, as data (a
    :class:`~drake_manifold.humanoid.systems.disturbances.Push` once checked).

    Attributes:
        time_s: start time (s, >= 0).
        force: ``[fx, fy, fz]`` (N, world frame).
        duration_s: how long it acts (s, > 0).
    """

    time_s: float = 0.0
    force: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    duration_s: float = DEFAULT_PUSH_DURATION_S

    @classmethod
    def from_push(cls, push: Push) -> "ScenarioPush":
        return cls(push.time_s, list(push.force), push.duration_s)

    def to_push(self) -> Push:
        """The checked :class:`Push` (an :class:`InputError` names a bad field)."""
        return Push(self.time_s, tuple(self.force), self.duration_s)


def _scenario_push(push: object) -> ScenarioPush:
    """A push given as a :class:`ScenarioPush`, a :class:`Push` or a mapping of the
    :class:`ScenarioPush` fields, as a :class:`ScenarioPush`."""
    if isinstance(push, ScenarioPush):
        return push
    if isinstance(push, Push):
        return ScenarioPush.from_push(push)
    if isinstance(push, Mapping):
        unknown = sorted(set(push) - {"time_s", "force", "duration_s"})
        if unknown:
            raise InputError(
                f"pushes: unknown field(s) {unknown}; a push has time_s, force, duration_s"
            )
        return ScenarioPush(**push)
    raise InputError(
        f"pushes: each push is a Push, a ScenarioPush or a mapping of time_s, force and "
        f"duration_s, got {type(push).__name__}"
    )


@dataclass
class RandomPushes:
    """``n`` horizontal pushes of ``impulse`` (N s, 0.1 s each) at random times during the
    steps and in random directions, drawn from the walk's seed."""

    n: int = 0
    impulse: float | None = None


def _finite_angle(value: Any, what: str) -> float:
    ok = isinstance(value, (int, float, np.number)) and not isinstance(value, bool)
    if not (ok and np.isfinite(value)):
        raise InputError(f"{what} must be a finite angle in degrees, got {value!r}")
    return float(value)


def _finite(value: Any, what: str, low: float, strict: bool) -> float:
    ok = isinstance(value, (int, float, np.number)) and not isinstance(value, bool)
    ok = ok and bool(np.isfinite(value)) and (value > low if strict else value >= low)
    if not ok:
        raise InputError(f"{what} must be a number {'>' if strict else '>='} {low}, got {value!r}")
    return float(value)


@dataclass
class WalkScenario:
    """Everything a walk is, as data (see the module docstring for a YAML example).

    Footstep source (at most one of ``footholds``, ``goal``, ``footsteps_file``; random
    steps otherwise):

        steps, seed, wander, min_step: ``steps`` random steps drawn with ``seed``
            (``numpy.random.default_rng(seed)``;
            :func:`~drake_manifold.humanoid.planning.footsteps.random_footsteps`): each at
            least ``min_step`` (m) forward in the stance-sole frame; with ``wander`` they
            step either way over the whole learnt range instead, a fraction
            :data:`~drake_manifold.humanoid.planning.footsteps.WANDER_LONG_STEPS` of them
            the longest forward or backward step it allows, so that a walk covers the
            region's step lengths (``min_step`` must then be 0).
        footholds: ``[[x, y], ...]`` or ``[[x, y, heading_deg], ...]`` (m, m, degrees;
            world) for the swing sole of each step (its heading at touchdown, 0 facing world
            +x, 0 when left out), stances alternating from ``first_stance``.
        goal, goal_heading_deg, max_steps: walk to ``[x, y]`` (m, world) in at most
            ``max_steps`` steps and end facing ``goal_heading_deg`` (degrees, world; None:
            the heading the robot starts with, world +x)
            (:func:`~drake_manifold.humanoid.planning.footsteps.footsteps_to_goal`; the
            walk passes it :meth:`goal_pose`). A field added with a default, as every field
            of the scenario: a scenario written without it reads back as the same walk.
        footsteps_file: the footholds of a CSV or JSON file
            (:func:`~drake_manifold.humanoid.planning.footstep_files.load_footsteps`), read when
            the scenario is checked (a bad file is refused then) and again by the walk.
        first_stance: stance foot of the first step (``"left"``/``"right"``); the walk starts
            from :meth:`~drake_manifold.humanoid.systems.diagram.WalkStart.default`.

    ``steps``, ``wander`` and ``min_step`` shape the random steps only (another source
    ignores them; the command line refuses them beside ``--to``/``--footsteps``). A walk has at most
    :data:`MAX_WALK_STEPS` steps, whatever their source.

    Timing (s): ``phase_durations`` ``[weight_shift, swing]``, ``dwell_duration``,
    ``settle_duration``, ``final_hold`` (see
    :func:`~drake_manifold.humanoid.systems.diagram.build_walk_diagram`).

    Disturbances: ``pushes`` (:class:`ScenarioPush`; a
    :class:`~drake_manifold.humanoid.systems.disturbances.Push` is taken too) and
    ``random_pushes`` (:class:`RandomPushes`, or ``(n, impulse)``); at most
    :data:`~drake_manifold.humanoid.systems.disturbances.MAX_PUSHES` in all. Each push lasts
    at least one plant step (the simulation's ``time_step``: a shorter one could not be
    applied) and acts within the walk (it ends by :meth:`end_time`; a push cut by the walk's
    end is refused, before the walk, so that every push listed acts in full unless the
    robot falls or the planner stops the walk first).

    Planner options: ``reactive`` (re-plan within a step from the measured state),
    ``compensate_droop`` (servo droop feed-forward), ``reanchor`` (re-anchor the start poses
    on the manifold).

    Simulation: ``sim``, a preset name (``"default"``, ``"legacy"``) or a
    :class:`~drake_manifold.humanoid.sim.settings.SimulationSettings` (in YAML: a mapping
    of its fields); ``time_step`` (s) overrides its time step; ``realtime_rate`` is the
    simulator's target real-time rate (None: as fast as possible; a live Meshcat defaults
    to 1).

    Recording: ``html`` (a self-contained Meshcat recording), ``json_path`` (the summary),
    two different files, neither the ``footsteps_file``; ``keep_trace`` (also return the
    logged CoM and tilt trace).

    Construction normalises tuples to lists and checks every field (:meth:`validate`);
    a bad field raises an :class:`~drake_manifold.errors.InputError` naming it.
    """

    steps: int = DEFAULT_STEPS
    seed: int = 0
    wander: bool = False
    min_step: float = 0.0
    footholds: list[list[float]] | None = None
    goal: list[float] | None = None
    goal_heading_deg: float | None = None
    max_steps: int = DEFAULT_MAX_STEPS
    footsteps_file: Path | None = None
    first_stance: str = "left"
    phase_durations: list[float] = field(default_factory=lambda: list(DEFAULT_PHASE_DURATIONS))
    dwell_duration: float = DEFAULT_DWELL
    settle_duration: float = DEFAULT_SETTLE
    final_hold: float = DEFAULT_FINAL_HOLD
    pushes: list[ScenarioPush] = field(default_factory=list)
    random_pushes: RandomPushes | None = None
    reactive: bool = DEFAULT_REACTIVE
    compensate_droop: bool = True
    reanchor: bool = False
    sim: str | SimulationSettings = "default"
    time_step: float | None = None
    realtime_rate: float | None = None
    html: Path | None = None
    json_path: Path | None = None
    keep_trace: bool = False

    def __post_init__(self):
        self.normalise()
        self.validate()

    def normalise(self) -> None:
        """Python spellings to the data form: tuples to lists, :class:`Push` to
        :class:`ScenarioPush`, ``(n, impulse)`` to :class:`RandomPushes`, None ``sim`` to
        ``"default"``, path strings to :class:`~pathlib.Path`."""
        self.pushes = [_scenario_push(p) for p in self.pushes]
        if isinstance(self.random_pushes, (tuple, list)):
            self.random_pushes = RandomPushes(*self.random_pushes)
        if self.sim is None:
            self.sim = "default"
        self.phase_durations = list(self.phase_durations)
        if self.goal is not None:
            self.goal = list(self.goal)
        if self.footholds is not None:
            self.footholds = [list(f) for f in self.footholds]
        for key in ("footsteps_file", "html", "json_path"):
            if getattr(self, key) is not None:
                setattr(self, key, Path(getattr(self, key)))

    def validate(self) -> "WalkScenario":
        """Check every field (the checks of the walk before any simulation); returns self.

        Raises:
            InputError: naming the field and what it expects.
        """
        if self.first_stance not in ("left", "right"):
            raise InputError(f"stance must be 'left' or 'right', got {self.first_stance!r}")
        sources = [self.goal, self.footsteps_file, self.footholds]
        if sum(s is not None for s in sources) > 1:
            raise InputError("give at most one of goal, footsteps_file and footholds")
        if self.source == "random":
            check_step_count(self.steps, "steps")
            check_seed(self.seed)
            check_min_step(self.min_step)
            if not isinstance(self.wander, (bool, np.bool_)):
                raise InputError(f"wander must be true or false, got {self.wander!r}")
            if self.wander and self.min_step > 0:
                raise InputError(
                    f"min_step {self.min_step:g} m shapes forward random steps, and a "
                    "wandering walk steps both ways: give one of them"
                )
        if self.footholds is not None:
            check_step_count(len(self.footholds), "the number of footholds")
        if self.source == "goal":
            check_step_count(self.max_steps, "max_steps")
        if self.footsteps_file is not None:
            # Read now, so that a bad file is refused before the planner loads; the walk
            # reads it again (it may have changed since).
            footsteps, _ = load_footsteps(self.footsteps_file, self.first_stance)
            check_step_count(len(footsteps), f"the number of footsteps in {self.footsteps_file}")
        if self.goal is not None and (
            len(self.goal) != 2
            or not all(isinstance(v, int | float | np.number) and np.isfinite(v) for v in self.goal)
            or any(isinstance(v, bool) for v in self.goal)
        ):
            raise InputError(
                f"goal expects [x, y], two finite numbers in metres, got {self.goal!r}"
            )
        if not isinstance(self.reactive, (bool, np.bool_)):
            raise InputError(f"reactive must be true or false, got {self.reactive!r}")
        if self.goal_heading_deg is not None:
            if self.goal is None:
                raise InputError("goal_heading_deg is the heading at the goal: it needs a goal")
            _finite_angle(self.goal_heading_deg, "goal_heading_deg")
        for k, foothold in enumerate(self.footholds or ()):
            if len(foothold) not in (2, 3):
                raise InputError(
                    f"footholds: foothold {k} expects [x, y] or [x, y, heading_deg] (m, m, "
                    f"degrees), got {foothold!r}"
                )
        check_distinct_files(
            {"html": self.html, "json_path": self.json_path},
            {"footsteps_file": self.footsteps_file},
        )
        if len(self.phase_durations) != 2:
            raise InputError(
                f"phase_durations expects [weight_shift, swing] (s), got {self.phase_durations!r}"
            )
        for d in self.phase_durations:
            _finite(d, "a phase duration (s)", 0.0, strict=True)
        for name in ("dwell_duration", "settle_duration", "final_hold"):
            _finite(getattr(self, name), f"{name} (s)", 0.0, strict=False)
        if self.realtime_rate is not None:
            _finite(self.realtime_rate, "realtime_rate", 0.0, strict=False)
        sim = self.simulation()
        pushes = self.push_list()
        n_random = 0
        if self.random_pushes is not None:
            n_random = check_random_pushes(self.random_pushes.n, self.random_pushes.impulse)[0]
        if len(pushes) + n_random > MAX_PUSHES:
            raise InputError(
                f"at most {MAX_PUSHES} pushes in a walk, got {len(pushes)} + {n_random} random"
            )
        for k, push in enumerate(pushes):
            if push.duration_s < sim.time_step * (1.0 - 1e-9):
                raise InputError(
                    f"pushes: push {k} at {push.time_s:g} s lasts {push.duration_s:g} s, less "
                    f"than one step of the simulation ({sim.time_step:g} s), which could not "
                    f"apply it; give it at least {sim.time_step:g} s (the same impulse: "
                    f"{push.impulse / sim.time_step:.4g} N for {sim.time_step:g} s)"
                )
        if self.source in ("random", "footholds"):
            n = int(self.steps) if self.source == "random" else len(self.footholds)
            self.check_pushes_within(n)
        return self

    def step_period(self) -> float:
        """One step's duration (s): weight shift, swing and dwell."""
        return float(sum(self.phase_durations) + self.dwell_duration)

    def end_time(self, n_steps: int) -> float:
        """When a walk of ``n_steps`` steps is over (s): the settling, the steps and the
        final hold (as :func:`~drake_manifold.humanoid.systems.diagram.build_walk_diagram`
        times it)."""
        return float(self.settle_duration + n_steps * self.step_period() + self.final_hold)

    def check_pushes_within(self, n_steps: int) -> None:
        """Refuse a scheduled push that does not end by :meth:`end_time` of ``n_steps``
        steps (an :class:`InputError` naming the push and the walk's timing)."""
        end = self.end_time(n_steps)
        for k, push in enumerate(self.push_list()):
            if push.end_s > end + 1e-9:
                raise InputError(
                    f"pushes: push {k} at {push.time_s:g} s for {push.duration_s:g} s ends at "
                    f"{push.end_s:g} s, after the walk's end at {end:g} s (settle "
                    f"{self.settle_duration:g} s + {n_steps} step(s) x {self.step_period():g} s "
                    f"+ final hold {self.final_hold:g} s); a push must act within the walk"
                )

    @property
    def source(self) -> str:
        """Where the footsteps come from: ``"goal"``, ``"file"``, ``"footholds"`` or
        ``"random"``."""
        if self.goal is not None:
            return "goal"
        if self.footsteps_file is not None:
            return "file"
        if self.footholds is not None:
            return "footholds"
        return "random"

    def goal_pose(self) -> tuple[float, ...] | None:
        """The goal for :func:`~drake_manifold.humanoid.planning.footsteps.footsteps_to_goal`:
        ``(x, y)`` (m), or ``(x, y, heading)`` (m, m, rad) with a ``goal_heading_deg``;
        None without a goal."""
        if self.goal is None:
            return None
        xy = (float(self.goal[0]), float(self.goal[1]))
        if self.goal_heading_deg is None:
            return xy
        return (*xy, float(np.radians(self.goal_heading_deg)))

    def simulation(self) -> SimulationSettings:
        """The :class:`SimulationSettings` of ``sim``, with ``time_step`` if given."""
        sim = SimulationSettings.named(self.sim)
        if self.time_step is not None:
            sim = sim.with_time_step(self.time_step)
        return sim

    def push_list(self) -> tuple[Push, ...]:
        """The scheduled pushes (without the random ones), checked."""
        return tuple(p.to_push() for p in self.pushes)

    # ----------------------------------------------------------------------------------
    # YAML
    # ----------------------------------------------------------------------------------

    @classmethod
    def from_yaml(cls, source: str | os.PathLike, child_name: str | None = None) -> "WalkScenario":
        """A scenario from a YAML file (a path, or a one-line string ending in ``.yaml`` or
        ``.yml``) or from YAML text; see :func:`load_walk_scenario`."""
        if isinstance(source, os.PathLike) or (
            "\n" not in source and source.strip().endswith((".yaml", ".yml"))
        ):
            return load_walk_scenario(filename=source, child_name=child_name)
        return load_walk_scenario(data=source, child_name=child_name)

    def to_dict(self) -> dict[str, Any]:
        """The scenario as plain data (paths as strings; ``sim`` a preset name or a
        mapping of its fields): what :meth:`from_yaml` reads back."""
        data = dataclasses.asdict(self)
        if isinstance(self.sim, SimulationSettings):
            data["sim"] = dataclasses.asdict(self.sim)
        for key in ("footsteps_file", "html", "json_path"):
            if data[key] is not None:
                data[key] = str(data[key])
        return data

    def to_yaml(self) -> str:
        """The scenario as YAML text (:meth:`to_dict`); ``from_yaml(s.to_yaml()) == s``."""
        return yaml_dump(self.to_dict())


def load_walk_scenario(
    *,
    filename: str | os.PathLike | None = None,
    data: str | None = None,
    child_name: str | None = None,
    defaults: WalkScenario | None = None,
) -> WalkScenario:
    """Load a :class:`WalkScenario` from a YAML ``filename`` or ``data`` text (exactly one)
    with ``pydrake.common.yaml.yaml_load_typed``: fields missing from the YAML keep
    ``defaults``' (default ``WalkScenario()``); ``child_name`` reads the mapping under that
    key of the document instead of its root.

    Raises:
        InputError: a missing file, bad YAML, an unknown field, a value of the wrong type or
            a field out of range, naming the source and the field.
    """
    if (filename is None) == (data is None):
        raise InputError("load_walk_scenario needs exactly one of filename and data")
    where = f"walk scenario {str(filename)!r}" if filename is not None else "walk scenario"
    if filename is not None:
        path = Path(filename)
        if not path.is_file():
            raise InputError(f"{where}: no such file")
        data = path.read_text()
    try:
        raw = yaml_load(data=data) if data.strip() else {}
    except yaml.YAMLError as exc:
        raise InputError(f"{where} is not valid YAML: {exc}") from None
    if child_name is not None:
        if not isinstance(raw, dict) or child_name not in raw:
            raise InputError(f"{where} has no scenario named {child_name!r}")
        raw = raw[child_name]
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise InputError(f"{where} must be a mapping of field: value, got {type(raw).__name__}")
    raw = dict(raw)
    sim = _simulation_from_yaml(raw.pop("sim"), where) if isinstance(raw.get("sim"), dict) else None
    defaults = WalkScenario() if defaults is None else defaults
    try:
        scenario = yaml_load_typed(
            schema=WalkScenario, data=yaml_dump(raw) if raw else "{}", defaults=defaults
        )
    except (RuntimeError, ValueError, TypeError) as exc:
        raise InputError(f"{where}: {exc}") from None
    if sim is not None:
        scenario.sim = sim
    try:
        scenario.normalise()
        return scenario.validate()
    except InputError as exc:
        raise InputError(f"{where}: {exc}") from None


def _simulation_from_yaml(fields: dict, where: str) -> SimulationSettings:
    """``sim`` given as a mapping of :class:`SimulationSettings` fields."""
    fields = {k: v for k, v in fields.items() if k != "_tag"}
    known = {f.name for f in dataclasses.fields(SimulationSettings)}
    unknown = sorted(set(fields) - known)
    if unknown:
        raise InputError(f"{where}: sim has unknown fields {unknown}; known: {sorted(known)}")
    fields.setdefault("name", "custom")
    try:
        return SimulationSettings(**fields)
    except InputError as exc:
        raise InputError(f"{where}: {exc}") from None
