"""How a walk is simulated: :class:`SimulationSettings` (time step, contact, check periods).

Three named presets:

- ``"default"`` (:meth:`SimulationSettings.default`): the fast settings of every walk unless
  asked otherwise (10 ms steps);
- ``"fine"`` (:meth:`SimulationSettings.fine`): 4 ms steps, the default before the 10 ms one;
- ``"legacy"`` (:meth:`SimulationSettings.legacy`): the settings of the first walks (1 ms
  steps), kept so that the presets can be compared in one run (``drake-manifold bench
  walks``, ``--sim legacy``).

docs/DESIGN.md §11.1-11.2 has the profile and the measurements behind the default.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Any

from drake_manifold.errors import InputError

__all__ = ["CONTACT_APPROXIMATIONS", "SIMULATION_PRESETS", "SimulationSettings"]

#: MultibodyPlant discrete contact approximations that support the plant's PD-controlled
#: actuators (all are solved by SAP; TAMSI does not do implicit PD control).
CONTACT_APPROXIMATIONS = ("sap", "similar", "lagged")


@dataclass(frozen=True)
class SimulationSettings:
    """Settings of a walk's simulation (they change the simulated motion only through the
    time step, the contact approximation and the near-rigid threshold; the others change
    what is checked or drawn).

    Attributes:
        name: the preset this came from (``"default"``, ``"fine"``, ``"legacy"``) or
            ``"custom"``.
        time_step: the plant's discrete time step (s).
        contact_approximation: MultibodyPlant's ``discrete_contact_approximation`` (one of
            :data:`CONTACT_APPROXIMATIONS`).
        near_rigid_threshold: SAP's near-rigid threshold (MultibodyPlant's
            ``sap_near_rigid_threshold``, in [0, 1]): SAP softens a contact stiffer than its
            step resolves to a time scale of about this times ``time_step``; 0.1 at 10 ms
            keeps the contact of the 1 ms steps (1.0: Drake's default).
        fall_check_period: how often the simulation loop checks for a fall (s); a fall is
            detected at most this late.
        log_period: period of the plant-state log (the CoM trace, tilt and height, s).
        publish_period: Meshcat publishing (and recording frame) period (s); only used
            when the walk is drawn or recorded.
    """

    name: str = "default"
    time_step: float = 1e-2
    contact_approximation: str = "sap"
    near_rigid_threshold: float = 0.1
    fall_check_period: float = 0.05
    log_period: float = 0.02
    publish_period: float = 1.0 / 32.0

    def __post_init__(self):
        for key in ("time_step", "fall_check_period", "log_period", "publish_period"):
            value = getattr(self, key)
            if not isinstance(value, (int, float)) or not value > 0 or value != value:
                raise InputError(f"simulation {key} must be a positive number (s), got {value!r}")
        beta = self.near_rigid_threshold
        if not isinstance(beta, (int, float)) or not 0.0 <= beta <= 1.0:
            raise InputError(f"near_rigid_threshold must be a number in [0, 1], got {beta!r}")
        if self.contact_approximation not in CONTACT_APPROXIMATIONS:
            raise InputError(
                f"contact_approximation must be one of {CONTACT_APPROXIMATIONS}, got "
                f"{self.contact_approximation!r}"
            )
        if self.time_step > 0.01:
            # Coarser steps still walk, but the stance sole turns more under the robot and
            # turned steps land over 1 deg off their headings (docs/DESIGN.md §11.2).
            raise InputError(
                f"time_step {self.time_step} s is too coarse: above 0.01 s turned steps land "
                "more than 1 degree off their headings"
            )
        for key in ("fall_check_period", "log_period", "publish_period"):
            # Shorter than a plant step, a period only multiplies its callbacks (a 1e-6 s
            # check period lists 2.3 million checks for a 2.3 s walk before it starts).
            if getattr(self, key) < self.time_step:
                raise InputError(
                    f"simulation {key} {getattr(self, key)!r} s is shorter than the plant's "
                    f"time_step {self.time_step!r} s; give at least one step"
                )

    @classmethod
    def default(cls) -> SimulationSettings:
        """The fast default: 10 ms SAP steps with the contact of 1 ms steps (near-rigid
        threshold 0.1), a fall check every 0.05 s."""
        return cls()

    @classmethod
    def fine(cls) -> SimulationSettings:
        """The default before the 10 ms one: 4 ms SAP steps (Drake's near-rigid threshold
        1.0), a fall check every 0.05 s."""
        return cls(name="fine", time_step=4e-3, near_rigid_threshold=1.0)

    @classmethod
    def legacy(cls) -> SimulationSettings:
        """The first walks' settings: 1 ms SAP steps (Drake's near-rigid threshold 1.0), a
        fall check every 0.05 s."""
        return cls(name="legacy", time_step=1e-3, near_rigid_threshold=1.0, fall_check_period=0.05)

    @classmethod
    def named(cls, name: str | SimulationSettings | None) -> SimulationSettings:
        """A preset by name (a :data:`SIMULATION_PRESETS` key: ``"default"``, ``"fine"`` or
        ``"legacy"``); settings pass through; None is the default."""
        if name is None:
            return cls.default()
        if isinstance(name, SimulationSettings):
            return name
        if name not in SIMULATION_PRESETS:
            raise InputError(f"unknown simulation settings {name!r}; choose from "
                             f"{sorted(SIMULATION_PRESETS)}")  # fmt: skip
        return getattr(cls, SIMULATION_PRESETS[name])()

    def with_time_step(self, time_step: float) -> SimulationSettings:
        """A copy with another time step (named ``"custom"`` unless it is unchanged)."""
        if float(time_step) == self.time_step:
            return self
        return replace(self, name="custom", time_step=float(time_step))

    def to_json(self) -> dict[str, Any]:
        """The settings as a JSON-ready dict (times in s, keys suffixed ``_s``)."""
        data = asdict(self)
        return {
            "name": data["name"],
            "time_step_s": data["time_step"],
            "contact_approximation": data["contact_approximation"],
            "near_rigid_threshold": data["near_rigid_threshold"],
            "fall_check_period_s": data["fall_check_period"],
            "log_period_s": data["log_period"],
            "publish_period_s": data["publish_period"],
        }


#: Preset names and the constructor of each.
SIMULATION_PRESETS = {"default": "default", "fine": "fine", "legacy": "legacy"}
