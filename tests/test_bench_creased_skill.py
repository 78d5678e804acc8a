"""``bench --baselines --skill`` on a user's creased manifold (``learn --creased``): the
creased manifold's own planner against every learnt baseline, by API and by the CLI."""

import json
from pathlib import Path

import numpy as np
import pytest

from drake_manifold.baselines.comparison import PLANNER
from drake_manifold.baselines.skill import CHART_GEODESIC, LSML_GEODESIC, compare_skill
from drake_manifold.cli.main import main
from drake_manifold.evaluation.queries import EvaluationSettings
from drake_manifold.pipeline import LearnSettings, learn_creased, load_skill, make_demos
from drake_manifold.planning.creases import CreasedManifold

#: The planar 4-link arm whose fold bound ``q2 + q3 <= 1.9`` binds on about half of the
#: task region: two active sets, one crease.
SPEC = f"{Path(__file__).with_name('test_user_creases.py')}:PartFoldedFourLink"
SMALL_LEARN = LearnSettings(
    n_rbf_grid=(10, 20), reg_grid=(1e-4,), rbf_scale_grid=(8.0,), n_restarts=2, n_via=12
)
FEW = EvaluationSettings(trials=1, trajectories=2, n_via=12)


@pytest.fixture(scope="module")
def creased():
    skill = load_skill(SPEC)
    demos = make_demos(skill, grid=6, show_progress=False)
    with pytest.warns(UserWarning):  # a small RBF grid: its edge is chosen
        manifold = learn_creased(demos, skill, SMALL_LEARN)
    assert set(manifold.charts) == {(), ("fold",)}
    return skill, demos, manifold


def test_a_creased_manifold_is_compared_with_every_baseline_on_the_same_queries(creased):
    """The user compares the creased manifold they learnt: its own planner is the first
    row, every baseline is fitted on all its faces' poses, the smooth candidates on one
    active set (and say so), and the table is strict JSON."""
    skill, demos, manifold = creased
    table = compare_skill(manifold, demos, seeds=(0,), settings=FEW)[0]
    methods = table["methods"]
    assert list(methods)[0] == PLANNER
    own = methods[PLANNER]
    assert own["details"]["training_poses"] == len(manifold.support_q)
    assert [c["active_set"] for c in own["details"]["charts"]] == [[], ["fold"]]
    assert {"rbf regression", "nearest demo + tangent step", "joint-space line"} <= set(methods)
    assert all(m["queries"] == 4 for m in methods.values())  # 2 interp + 2 extrap each
    # The creased plan keeps the fold bound (its own checks), and the tally says how many
    # of its paths crossed the crease.
    assert own["violation_max"] <= 1e-6 and own["goal_task_error_max"] <= 1e-8
    tally = table["creased_planner"]
    assert tally["plans"] == 4 and tally["not_converged"] == 0
    assert set(table["bars"]) == {
        "interp_rmse_below_learnt_baselines",
        "extrap_rmse_below_learnt_baselines",
        "time_ratio_to_regression",
    }
    assert table["bars"]["interp_rmse_below_learnt_baselines"]["passed"]
    for name in (LSML_GEODESIC, CHART_GEODESIC):
        details = methods[name]["details"]
        assert methods[name]["candidate"] and "cannot span a crease" in details["note"]
        assert details["chart_poses"] + details["other_active_set_poses"] == len(demos)
        assert details["other_active_set_poses"] >= 1
    assert methods[LSML_GEODESIC]["details"]["active_set"] in ([], ["fold"])
    json.dumps(table, allow_nan=False)


def test_cli_bench_refuses_a_manifold_file_of_neither_kind(creased, tmp_path, capsys):
    """Giving the demo file as --manifold: one line naming both kinds the bench reads."""
    _, demos, _ = creased
    demos_path = demos.save(tmp_path / "d.npz")
    args = ["bench", "--baselines", "--skill", SPEC, "--demos", str(demos_path)]
    assert main([*args, "--manifold", str(demos_path), "--quick", "--no-progress"]) == 1
    err = capsys.readouterr().err.strip()
    assert "holds a 'demo_set', expected a 'skill_manifold' or a 'creased_manifold'" in err
    assert len(err.splitlines()) == 1


def test_cli_bench_runs_the_table_on_a_creased_manifold_file(creased, tmp_path, capsys):
    """``bench --baselines --skill S --demos D --manifold creased.npz --quick``: the table
    is printed with the creased planner first, written as strict JSON with the versions,
    and the exit status is the bars' verdict."""
    _, demos, manifold = creased
    demos_path = demos.save(tmp_path / "d.npz")
    manifold_path = manifold.save(tmp_path / "creased.npz")
    assert isinstance(CreasedManifold.load(manifold_path, creased[0]), CreasedManifold)
    args = ["bench", "--baselines", "--skill", SPEC, "--demos", str(demos_path)]
    args += ["--manifold", str(manifold_path), "--quick", "--no-progress"]
    code = main([*args, "--json", str(tmp_path / "r.json")])
    out = capsys.readouterr().out
    assert "part_folded_four_link seed 0" in out and "crossed a crease" in out
    run = json.loads((tmp_path / "r.json").read_text())
    assert "drake_version" in run and "numpy_version" in run
    table = run["baselines"]["part_folded_four_link seed 0"]
    assert list(table["methods"])[0] == PLANNER
    failed = [k for k, c in table["bars"].items() if not c["passed"]]
    assert code == (1 if failed else 0)
    assert all(f"bar {k}: {PLANNER}" in out and "FAIL" in out for k in failed)
    assert np.isfinite(table["optimiser"]["warm_time_median_s"])


def test_cli_bench_refuses_demos_the_manifold_was_not_learnt_from(creased, tmp_path, capsys):
    """The baselines would be fitted on other demos than the manifold's: refused before any
    work, as ``figures`` refuses them."""
    import copy

    _, demos, manifold = creased
    recorded = copy.copy(manifold)
    recorded.metadata = {**manifold.metadata, "demos_digest": demos.digest()}  # as 'learn' does
    manifold_path = recorded.save(tmp_path / "creased.npz")
    other_path = demos.subset(np.arange(len(demos) - 1)).save(tmp_path / "other.npz")
    args = ["bench", "--baselines", "--skill", SPEC, "--demos", str(other_path)]
    args += ["--manifold", str(manifold_path), "--quick", "--no-progress"]
    assert main([*args, "--json", str(tmp_path / "r.json")]) == 1
    assert "are not the demos --manifold" in capsys.readouterr().err
    assert not (tmp_path / "r.json").exists()
