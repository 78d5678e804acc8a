"""The humanoid experiment: a small evaluation with its report, the figures, and the shipped
models against a regeneration from the shipped demos."""

from __future__ import annotations

import json

import numpy as np
import pytest

from drake_manifold.evaluation.bars import HUMANOID_BARS as BARS
from drake_manifold.evaluation.protocol import PLANNED_PATHS_KIND
from drake_manifold.humanoid.experiment.figures import draw_humanoid_figures
from drake_manifold.humanoid.experiment.protocol import (
    HumanoidSettings,
    evaluate,
    learn_phase,
    neighbourhood_graph,
    regenerate_default_models,
    write_report,
)
from drake_manifold.humanoid.planning.step_planner import StepPlanner
from drake_manifold.humanoid.shipped import (
    DEFAULT_DEMO_FILES,
    DEFAULT_MODEL_FILES,
    load_default_demos,
)
from drake_manifold.humanoid.skills.programs import LEG_DISTANCE_MIN
from drake_manifold.humanoid.skills.task_space import MIN_CLEARANCE
from drake_manifold.io.files import load_npz
from drake_manifold.planning.manifold import SkillManifold

REPORT_KEYS = {
    "swing_rmse_deg_mean",
    "weight_shift_rmse_deg_mean",
    "swing_rmse_rad_mean",
    "weight_shift_rmse_rad_mean",
    "foothold_error_m_max",
    "com_margin_m_min",
    "planner_step_time_median_s",
    "optimiser_step_time_median_s",
    "speedup_median",
    "settings",
    "seeds",
    "steps",
    "bars_met",
}


@pytest.fixture(scope="module")
def planner():
    return StepPlanner.default()


@pytest.fixture(scope="module")
def small_run(planner):
    settings = HumanoidSettings(trials=3, cold_starts=False)
    return settings, *evaluate(planner, settings, show_progress=False)


def test_small_evaluation_report(small_run):
    settings, report, paths = small_run
    assert REPORT_KEYS <= set(report)
    assert report["trials"] == 3 and len(report["steps"]) == 3
    assert [s["stance"] for s in report["steps"]] == ["left", "right", "left"]
    assert report["settings"]["eval_seed"] == settings.eval_seed
    assert report["seeds"]["demo_seed"] == settings.seed
    json.dumps(report)
    # The bars, on 3 steps (the 50-step figures are in the README / final report).
    assert report["swing_rmse_deg_mean"] <= BARS["swing_rmse_deg_mean"]
    assert report["weight_shift_rmse_deg_mean"] <= BARS["weight_shift_rmse_deg_mean"]
    assert report["foothold_error_m_max"] <= BARS["foothold_error_m_max"]
    assert report["com_margin_m_min"] >= BARS["com_margin_m_min"]
    assert report["leg_distance_m_min"] >= LEG_DISTANCE_MIN - 1e-6
    assert report["joint_limit_margin_rad_min"] >= 0.0
    assert report["swing_apex_m_min"] >= MIN_CLEARANCE
    assert report["planner_step_time_median_s"] < report["optimiser_step_time_median_s"]
    assert paths["swing_paths"].shape == (3, 30, 19)
    assert paths["weight_shift_optimal"].shape == (3, 30, 19)
    np.testing.assert_array_equal(paths["stance_right"], [False, True, False])


def test_report_files_and_figures(small_run, tmp_path, planner):
    _, report, paths = small_run
    json_path, npz_path = write_report(report, paths, tmp_path / "report.json")
    assert json.loads(json_path.read_text())["trials"] == 3
    arrays, _ = load_npz(npz_path, PLANNED_PATHS_KIND, 1)
    np.testing.assert_array_equal(arrays["swing_paths"], paths["swing_paths"])
    written = draw_humanoid_figures(tmp_path / "fig", planner=planner, report_path=json_path)
    assert [p.name for p in written] == ["fig3_humanoid_demos.png", "fig4_humanoid_evaluation.png"]
    for path in written:
        assert path.stat().st_size > 20_000


def test_settings_round_trip():
    settings = HumanoidSettings(trials=7, n_rbf_grid=(5, 10))
    again = HumanoidSettings.from_dict(json.loads(json.dumps(settings.to_dict())))
    assert again == settings


def _shipped():
    planner = StepPlanner.default()
    return {"swing": planner.swing_manifold, "weight_shift": planner.weight_shift_manifold}


def _max_sine(a: np.ndarray, b: np.ndarray) -> float:
    """Largest sine of the principal angles between the spans of bases ``(N, D, d)``."""
    qa, qb = np.linalg.qr(a)[0], np.linalg.qr(b)[0]
    residual = qb - qa @ (qa.transpose(0, 2, 1) @ qb)
    return float(np.linalg.norm(residual, axis=1).max())


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["swing", "weight_shift"])
def test_regenerated_model_agrees_with_the_shipped_one(kind):
    """Refit the selected model from the shipped demos with the shipped settings and seed:
    the same tangent spaces at every demo pose (the full selection: the slow test below).
    Slow: a refit on the 1440 poses of a phase takes 15-30 s."""
    shipped = _shipped()[kind]
    demos = load_default_demos()[kind]
    settings = HumanoidSettings.from_dict(shipped.metadata["settings"])
    np.testing.assert_array_equal(shipped.support_q, demos.q)
    graph = neighbourhood_graph(demos, kind, settings)
    np.testing.assert_array_equal(graph.edges, shipped.metadata["graph_edges"])
    again, _ = learn_phase(demos, kind, settings, hyper=shipped.metadata["selected"])
    H_shipped = shipped.model.tangent_basis(demos.q)
    H_again = again.model.tangent_basis(demos.q)
    assert _max_sine(H_shipped, H_again) < 1e-6


@pytest.mark.slow
def test_full_regeneration_reproduces_the_selection(tmp_path):
    shipped = _shipped()
    settings = HumanoidSettings.from_dict(shipped["swing"].metadata["settings"])
    result = regenerate_default_models(
        tmp_path, settings, demos=load_default_demos(), show_progress=False
    )
    for kind in ("swing", "weight_shift"):
        again = SkillManifold.load(tmp_path / DEFAULT_MODEL_FILES[kind])
        assert (tmp_path / DEFAULT_DEMO_FILES[kind]).is_file()
        table, expected = result["selection"][kind], shipped[kind].metadata["selection"]
        assert [(r["n_rbf"], r["reg"], r["rbf_scale"]) for r in table] == [
            (r["n_rbf"], r["reg"], r["rbf_scale"]) for r in expected
        ]
        for key in ("train_error", "test_error"):
            np.testing.assert_allclose(
                [r[key] for r in table], [r[key] for r in expected], rtol=1e-6
            )
        assert again.metadata["selected"]["n_rbf"] == shipped[kind].metadata["selected"]["n_rbf"]
        q = shipped[kind].support_q
        sine = _max_sine(shipped[kind].model.tangent_basis(q), again.model.tangent_basis(q))
        assert sine < 1e-6
