"""Bars and paper figures live in drake_manifold.evaluation.bars, and every user takes them
from there."""

from __future__ import annotations

import ast
import json
from pathlib import Path

from drake_manifold.evaluation import bars


def test_bars_module_is_pure_data():
    tree = ast.parse(Path(bars.__file__).read_text())
    imports = [n for n in ast.walk(tree) if isinstance(n, ast.Import | ast.ImportFrom)]
    assert [getattr(n, "module", None) for n in imports] == ["__future__"]
    for name in bars.__all__:
        assert isinstance(getattr(bars, name), dict | float)


def test_quick_bars_are_looser_versions_of_the_full_ones():
    for full, quick in (
        (bars.ARM_BARS, bars.ARM_QUICK_BARS),
        (bars.HUMANOID_BARS, bars.HUMANOID_QUICK_BARS),
    ):
        assert set(full) == set(quick)
        for key, bound in full.items():
            if key == "speedup_median":
                assert 1.0 < quick[key] <= bound
            else:
                assert quick[key] == bound
    # The accuracy bars are the paper's figures (the arm's interpolation one rounded up).
    assert bars.HUMANOID_BARS["swing_rmse_deg_mean"] == bars.PAPER_HUMANOID["swing_rmse_deg"]
    assert bars.PAPER_ARM["interp_rmse_mean"] <= bars.ARM_BARS["interp_rmse_mean"] < 2e-4
    json.dumps([getattr(bars, name) for name in bars.__all__])  # strict JSON in reports


def test_the_modules_use_the_bars_from_one_place():
    from drake_manifold.arm import experiment as arm_experiment
    from drake_manifold.bench import planners as bench
    from drake_manifold.humanoid.experiment import protocol as humanoid_experiment
    from drake_manifold.humanoid.sim import walk

    assert bench.ARM_BARS is bars.ARM_BARS and bench.ARM_QUICK_BARS is bars.ARM_QUICK_BARS
    assert bench.HUMANOID_BARS is bars.HUMANOID_BARS is humanoid_experiment.BARS
    assert bench.HUMANOID_QUICK_BARS is bars.HUMANOID_QUICK_BARS
    assert humanoid_experiment.PAPER_HUMANOID is bars.PAPER_HUMANOID
    assert arm_experiment.PAPER_ARM is bars.PAPER_ARM
    assert walk.FOOTHOLD_ERROR_BAR_M == bars.WALK_FOOTHOLD_ERROR_BAR_M
    assert walk.PLANNING_TIME_BAR_S == bars.WALK_PLANNING_TIME_BAR_S
