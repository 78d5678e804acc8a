"""A user skill's manifold against the baselines (drake_manifold.baselines.skill), by API
and by ``bench --baselines --skill``; stored runs compare with themselves."""

import json
import re
from pathlib import Path

import numpy as np
import pytest
from user_skill import PlanarFourLink

from drake_manifold.baselines.comparison import PLANNER
from drake_manifold.baselines.skill import (
    LSML_GEODESIC,
    compare_skill,
    manifold_training_set,
    one_active_set,
    skill_violation,
)
from drake_manifold.cli.main import main
from drake_manifold.errors import InputError
from drake_manifold.evaluation.queries import EvaluationSettings
from drake_manifold.pipeline import LearnSettings, learn_manifold, make_demos
from drake_manifold.planning.manifold import SkillManifold

SPEC = f"{Path(__file__).with_name('user_skill.py')}:PlanarFourLink"
SMALL_LEARN = LearnSettings(
    n_rbf_grid=(10,), reg_grid=(1e-3,), rbf_scale_grid=(4.0,), n_restarts=2, n_via=10
)
FEW = EvaluationSettings(trials=1, trajectories=3, n_via=10)


@pytest.fixture(scope="module")
def chain():
    skill = PlanarFourLink()
    demos = make_demos(skill, grid=7, show_progress=False)
    with pytest.warns(UserWarning):  # the fold binds at a corner of the region: a crease
        manifold = learn_manifold(demos, skill, SMALL_LEARN)
    return skill, demos, manifold


def test_the_planner_and_every_baseline_on_the_same_queries(chain):
    _, demos, manifold = chain
    tables = compare_skill(manifold, demos, seeds=(0, 1), settings=FEW)
    assert sorted(tables) == [0, 1]
    table = tables[0]
    methods = table["methods"]
    assert list(methods)[0] == PLANNER
    assert {"rbf regression", "joint-space line"} <= set(methods)
    assert all(m["queries"] == 6 for m in methods.values())  # 3 interp + 3 extrap each
    assert set(table["bars"]) == {
        "interp_rmse_below_learnt_baselines",
        "extrap_rmse_below_learnt_baselines",
        "time_ratio_to_regression",
    }
    # The manifold's paths stay on it; the joint-space line cuts across it.
    assert methods[PLANNER]["interp_rmse_mean"] < methods["joint-space line"]["interp_rmse_mean"]
    # The planner is the chart geodesic on the manifold's chart, fitted on the poses of one
    # active set; the LSML geodesic and the chart's straight line are candidates beside it.
    charts = [n for n, m in methods.items() if m["candidate"]]
    assert charts == [LSML_GEODESIC, "sensitivity chart (demos + dq*/dx)"]
    assert list(table["candidate_bars"]) == charts and not table["left_out"]
    fitted = methods[PLANNER]["details"]
    assert fitted["chart_poses"] + fitted["other_active_set_poses"] == len(manifold.support_q)
    assert fitted["other_active_set_poses"] >= 1  # the fold's corner
    assert methods[PLANNER]["interp_rmse_mean"] < methods[LSML_GEODESIC]["interp_rmse_mean"]
    # The seeds draw different queries from the same fitted methods.
    assert tables[0]["methods"][PLANNER] != tables[1]["methods"][PLANNER]
    json.dumps(table, allow_nan=False)


def test_the_training_set_is_the_manifolds_support(chain):
    _, _, manifold = chain
    train = manifold_training_set(manifold)
    np.testing.assert_array_equal(train.q, manifold.support_q)
    assert len(np.unique(train.trajectory)) > 1  # the trajectory ids came along


def test_the_chart_is_fitted_on_the_most_frequent_active_set(chain):
    skill, _, manifold = chain
    train = manifold_training_set(manifold)
    subset = one_active_set(skill, train)
    margins = [min(skill.constraint_margins(q)["fold"], 1.0) for q in subset.q]
    assert min(margins) > 1e-6  # the fold binds on none of them
    assert len(subset) + subset.metadata["other_active_set_poses"] == len(train)


def test_violation_counts_joint_limits_and_named_inequalities():
    skill = PlanarFourLink()
    violation = skill_violation(skill)
    inside = np.array([[0.3, 0.6, 0.6, 0.3]] * 2)
    assert violation(inside) == 0.0
    folded = inside.copy()
    folded[1, 1:3] = 1.3  # q2 + q3 = 2.6 > 2.4: the fold is violated by 0.2 rad
    assert violation(folded) == pytest.approx(0.2, abs=1e-9)
    beyond = inside.copy()
    beyond[0, 0] = 2.7  # 0.1 rad past the joint limit
    assert violation(beyond) == pytest.approx(0.1, abs=1e-9)


def test_bad_input_is_refused(chain, tmp_path):
    skill, demos, manifold = chain
    unbound = SkillManifold.load(manifold.save(tmp_path / "m.npz"))
    with pytest.raises(InputError, match="bind the manifold"):
        compare_skill(unbound, demos)
    with pytest.raises(InputError, match="at least one query seed"):
        compare_skill(manifold, demos, seeds=())
    wrong = demos.subset(np.arange(5))
    wrong.q = wrong.q[:, :3]
    with pytest.raises(InputError, match="not of the manifold's skill"):
        compare_skill(manifold, wrong)


def test_cli_bench_on_a_user_skill_saves_and_compares(chain, tmp_path, capsys):
    skill, demos, manifold = chain
    demos_path = demos.save(tmp_path / "d.npz")
    manifold_path = manifold.save(tmp_path / "m.npz")
    args = ["bench", "--baselines", "--skill", SPEC, "--demos", str(demos_path)]
    args += ["--manifold", str(manifold_path), "--quick", "--no-progress"]
    code = main([*args, "--save", str(tmp_path / "run.json")])
    out = capsys.readouterr().out
    assert "planar_four_link seed 0" in out and "bar interp_rmse_below_learnt_baselines" in out
    assert code in (0, 1)  # the bars decide; the table is printed either way
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["settings"]["skill"] == SPEC
    assert main([*args, "--compare", str(tmp_path / "run.json")]) in (0, 1)
    assert "compared with" in capsys.readouterr().out


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--skill", SPEC], "missing: \\['--demos', '--manifold', '--baselines'\\]"),
        (["arm", "--baselines", "--skill", SPEC, "--demos", "d", "--manifold", "m"], "names"),
    ],
)
def test_cli_user_skill_bench_needs_its_files(extra, message, capsys):
    assert main(["bench", *extra, "--no-progress"]) == 1
    assert re.search(message, capsys.readouterr().err)
