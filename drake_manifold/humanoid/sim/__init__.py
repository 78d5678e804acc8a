"""Simulating walks: simulation settings (``settings``), a walk as data (``scenario``), one
walk and its summary (``walk``), and campaigns of many walks in parallel (``campaign``).
"""

from drake_manifold.humanoid.sim.campaign import (
    CAMPAIGN_FORMAT_VERSION,
    CampaignSettings,
    RecordPolicy,
    campaign_report,
    campaign_values,
    campaign_walk,
    compare_simulations,
    draw_campaign,
    load_walks,
    parse_seeds,
    run_campaign,
    wilson_interval,
)
from drake_manifold.humanoid.sim.scenario import (
    DEFAULT_MIN_STEP_M,
    RandomPushes,
    ScenarioPush,
    WalkScenario,
    load_walk_scenario,
)
from drake_manifold.humanoid.sim.settings import (
    CONTACT_APPROXIMATIONS,
    SIMULATION_PRESETS,
    SimulationSettings,
)
from drake_manifold.humanoid.sim.walk import (
    DEFAULT_HTML,
    DEFAULT_JSON,
    DEFAULT_STEPS,
    FallMonitor,
    is_timing_key,
    run_default_walk,
    run_walk,
    torso_height_and_tilt,
    walk_benchmark,
    without_timing,
)

__all__ = [
    "DEFAULT_MIN_STEP_M",
    "CAMPAIGN_FORMAT_VERSION",
    "CONTACT_APPROXIMATIONS",
    "CampaignSettings",
    "DEFAULT_HTML",
    "DEFAULT_JSON",
    "DEFAULT_STEPS",
    "FallMonitor",
    "RandomPushes",
    "RecordPolicy",
    "SIMULATION_PRESETS",
    "ScenarioPush",
    "SimulationSettings",
    "WalkScenario",
    "campaign_report",
    "campaign_values",
    "campaign_walk",
    "compare_simulations",
    "draw_campaign",
    "is_timing_key",
    "load_walk_scenario",
    "load_walks",
    "parse_seeds",
    "run_campaign",
    "run_default_walk",
    "run_walk",
    "torso_height_and_tilt",
    "walk_benchmark",
    "wilson_interval",
    "without_timing",
]
