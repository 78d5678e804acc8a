"""Stand-ins for a campaign's walks, shared by the campaign fault tests: a walk that returns
its summary at once, so that a campaign's bookkeeping is tested without simulating."""

from drake_manifold.humanoid.sim.campaign import CampaignSettings
from drake_manifold.humanoid.sim.campaign_versions import software_versions_here

#: The settings of the stand-in walks: one step.
SHORT = CampaignSettings(steps=1)


def walk_summary(seed: int) -> dict:
    """A one-step walk's summary with the keys a campaign's report reads."""
    return {
        "seed": seed, "fell": False, "error": None, "steps_completed": 1,
        "steps_requested": 1, "foothold_errors_m": [0.001], "foothold_error_max_m": 0.001,
        "max_torso_tilt_deg": 2.0, "planning_time_s": [0.004], "real_time_factor": 4.0,
        "files": {},
    }  # fmt: skip


def instant_walk(seed, settings, policy):
    """A stand-in for a walk: its summary at once, with this process's versions."""
    return walk_summary(seed), None, software_versions_here()
