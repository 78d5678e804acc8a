"""Every bar and every paper figure the project measures itself against, in one place.

A *paper figure* is a number that Havoutis & Ramamoorthy (2013) report; a *bar* is a
bound the project holds itself to (full runs: ``drake-manifold bench``, ``pytest -m
benchmark``, ``humanoid evaluate``, the walk benchmark), or the looser bound of a quick
variant that the default test suite runs so that CI catches regressions cheaply. Reports
copy the dictionaries they were judged by (``report["bars"]``, ``report["paper"]``).

Units are in the key names and comments: RMSE of the arm in radians (Euclidean per via
point, docs/DESIGN.md §3), of the humanoid in degrees per joint, speed-ups as the median
ratio optimiser time / planner time measured in the same run, lengths in metres, times in
seconds. "At most" bars end in ``_mean``/``_max``, "at least" bars in ``_min`` or are
speed-ups.

Pure data: this module imports nothing.
"""

from __future__ import annotations

__all__ = [
    "ARM_BARS",
    "ARM_QUICK_BARS",
    "HUMANOID_BARS",
    "HUMANOID_QUICK_BARS",
    "PAPER_ARM",
    "PAPER_HUMANOID",
    "WALK_FOOTHOLD_ERROR_BAR_M",
    "WALK_PLANNING_TIME_BAR_S",
]

# --- the paper's figures --------------------------------------------------------------------
#: The paper's §3.1 figures for the 3-link arm: mean ± std over 10 trials of the optimality
#: RMSE (rad) of 50 random geodesics, inside the region of support of the demos (interp)
#: and in a band beyond it (extrap).
PAPER_ARM = {
    "interp_rmse_mean": 1.8935e-4,  # rad
    "interp_rmse_std": 3.6013e-5,  # rad
    "extrap_rmse_mean": 6.84e-2,  # rad
    "extrap_rmse_std": 2.19e-2,  # rad
}
#: The paper's §4.1 figures for the KHR-1HV: mean per-joint optimality RMSE of each phase
#: (degrees) and the time to plan one step with the geodesic planner (mean ± std, s) and
#: with the optimiser (about two minutes, s).
PAPER_HUMANOID = {
    "swing_rmse_deg": 0.12,  # deg
    "weight_shift_rmse_deg": 0.06,  # deg
    "planner_step_time_s_mean": 1.5552,  # s
    "planner_step_time_s_std": 0.4785,  # s
    "optimiser_step_time_s": 120.0,  # s
}

# --- the arm ----------------------------------------------------------------------------------
#: Bars of the arm experiment (§3.1 protocol;
#: checked by ``drake-manifold bench arm``): the paper's mean RMSE inside the region
#: (rounded up to 1.9e-4 rad) and beyond it, and a planner at least 5x faster than the
#: warm-started optimiser (median ratio, same run).
ARM_BARS = {
    "interp_rmse_mean": 1.9e-4,  # rad, at most
    "extrap_rmse_mean": PAPER_ARM["extrap_rmse_mean"],  # rad, at most
    "speedup_median": 5.0,  # ratio, at least
}
#: The quick variant (1 trial of 10 queries, coarser model grid) in the default test suite:
#: the same accuracy bars, a looser speed-up (short runs time noisily).
ARM_QUICK_BARS = {**ARM_BARS, "speedup_median": 3.0}

# --- the KHR-1HV step planner --------------------------------------------------------------
#: Bars of the humanoid experiment (checked by ``humanoid evaluate`` and
#: ``drake-manifold bench humanoid``): the paper's per-joint RMSE of each phase, the
#: touch-down foothold within 2 mm of its target, the CoM ground projection at least 5 mm
#: inside the support polygon along every planned path, and a whole step planned at least
#: 50x faster than the warm-started optimiser solves its via points (median ratio).
HUMANOID_BARS = {
    "swing_rmse_deg_mean": PAPER_HUMANOID["swing_rmse_deg"],  # deg, at most
    "weight_shift_rmse_deg_mean": PAPER_HUMANOID["weight_shift_rmse_deg"],  # deg, at most
    "foothold_error_m_max": 0.002,  # m, at most
    "com_margin_m_min": 0.005,  # m, at least
    "speedup_median": 50.0,  # ratio, at least
}
#: The quick variant (4 steps) in the default test suite: a looser speed-up only.
HUMANOID_QUICK_BARS = {**HUMANOID_BARS, "speedup_median": 10.0}

# --- the KHR-1HV walk -------------------------------------------------------------------------
#: Largest distance (m) between a touch-down measured in the simulation and its target over
#: 20-step random walks on 5 seeds: 1 cm.
WALK_FOOTHOLD_ERROR_BAR_M = 0.01
#: Median wall time (s) to plan one step inside the walk's planner system over the same
#: walks: 10 ms.
WALK_PLANNING_TIME_BAR_S = 0.010
