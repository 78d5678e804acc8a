"""What a walk shows: touch-down heading errors, the walked path's numbers, the top view
(walk_path.png), the campaign's walked-paths panel and the footprints in the recording."""

from __future__ import annotations

import json
from types import SimpleNamespace

import matplotlib.pyplot as plt
import numpy as np
import pytest
from campaign_stand_ins import SHORT, turning_steps, walk_summary

from drake_manifold.errors import InputError
from drake_manifold.humanoid.sim._walk_summary import step_summary
from drake_manifold.humanoid.sim.campaign import campaign_report, draw_campaign
from drake_manifold.humanoid.sim.scenario import WalkScenario
from drake_manifold.humanoid.sim.walk import draw_walk_path, write_walk_outputs
from drake_manifold.visualization.figures import plot_walk_path, sole_outline
from drake_manifold.visualization.meshcat import FOOT_RGBA, draw_footprints

PNG = b"\x89PNG\r\n\x1a\n"


def _records(footsteps, landed_yaw_deg):
    """Boundary records of a walk whose soles landed on their targets: step ``k`` starts at
    ``1 + 2.2 k`` s and the record after it holds the landed soles."""
    soles = {"left": np.array([0.0, 0.04, 0.0]), "right": np.array([0.0, -0.04, 0.0])}
    records = []
    for k in range(len(footsteps) + 1):
        records.append(SimpleNamespace(step=k, time_s=1.0 + 2.2 * k, stance="left",
                                       sole_positions={s: p.copy() for s, p in soles.items()},
                                       target_in_stance=np.zeros(2), stance_sole_pose=np.zeros(4),
                                       planning_time_s=0.004, planner_time_s=0.003,
                                       weight_shift_time_s=0.001, swing_time_s=0.002,
                                       compensation_time_s=0.0, warnings=(), reanchor_rad=0.0,
                                       reanchor_time_s=0.0))  # fmt: skip
        if k < len(footsteps):
            soles[footsteps[k].swing] = np.array([*footsteps[k].target, 0.0])
    records[-1].stance = None
    yaws = {round(1.0 + 2.2 * (k + 1), 6): np.radians(y) for k, y in enumerate(landed_yaw_deg)}
    return records, lambda t, side: yaws[round(t, 6)]


def _step_summary(footsteps, landed_yaw_deg):
    records, yaw_at = _records(footsteps, landed_yaw_deg)
    handles = SimpleNamespace(footsteps=footsteps, planner=SimpleNamespace(
        weight_shift_duration=0.6, swing_duration=0.8))  # fmt: skip
    final = records[-1].sole_positions
    return step_summary(handles, records, final, False, None, None, 10.0, 1.0, yaw_at)


def test_a_walk_reports_each_touch_down_heading_error_against_its_footstep_heading():
    """A user walking turned footsteps reads, per step, the landed sole's heading against
    the footstep's, wrapped (179 deg asked, -179 deg landed is 2 deg off, not 358)."""
    footsteps = turning_steps(3, 0.0)
    footsteps[0].heading, footsteps[1].heading = np.radians(10.0), np.radians(179.0)
    summary = _step_summary(footsteps, [12.5, -179.0, -0.5])
    errors = [s["heading_error_deg"] for s in summary["steps"]]
    assert errors == pytest.approx([2.5, 2.0, -0.5])
    assert summary["heading_errors_deg"] == pytest.approx([2.5, 2.0, 0.5])
    assert summary["heading_error_max_deg"] == pytest.approx(2.5)
    assert summary["steps"][1]["target_heading_deg"] == pytest.approx(179.0)
    assert summary["steps"][0]["landed_at_s"] == pytest.approx(3.2)


def test_each_step_reports_how_far_its_stance_sole_tipped_over_its_own_window():
    """``stance_sole_tilt_max_deg`` of step ``k`` is the stance sole's tilt over the time
    from step ``k``'s boundary to step ``k + 1``'s (a push that rocks the robot onto a sole
    edge shows there); without a tilt log the field is left out."""
    footsteps = turning_steps(3, 0.0)
    records, yaw_at = _records(footsteps, [0.0, 0.0, 0.0])
    handles = SimpleNamespace(footsteps=footsteps, planner=SimpleNamespace(
        weight_shift_duration=0.6, swing_duration=0.8))  # fmt: skip
    asked = []

    def tilt_max(t0, t1, side):
        asked.append((round(t0, 6), round(t1, 6), side))
        return 10.0 * len(asked)

    final = records[-1].sole_positions
    summary = step_summary(handles, records, final, False, None, None, 10.0, 1.0, yaw_at,
                           tilt_max)  # fmt: skip
    assert [s["stance_sole_tilt_max_deg"] for s in summary["steps"]] == [10.0, 20.0, 30.0]
    assert asked == [(1.0, 3.2, "left"), (3.2, 5.4, "right"), (5.4, 7.6, "left")]
    plain = _step_summary(footsteps, [0.0, 0.0, 0.0])
    assert all("stance_sole_tilt_max_deg" not in s for s in plain["steps"])


def test_a_turning_walk_reports_its_path_length_turn_spans_and_speed():
    """Six footsteps turning 15 deg each, 3 cm ahead of the stance sole: the summary says
    the walk turned 90 deg, headings spanned 0..90 deg, every step was 3 cm long, and gives
    the path length and the speed of the mid-feet over the simulated time."""
    summary = walk_summary(0, steps=6, turn_deg=15.0)
    assert summary["heading_change_deg"] == pytest.approx(90.0)
    assert summary["heading_range_deg"] == pytest.approx([0.0, 90.0])
    assert summary["heading_span_deg"] == pytest.approx(90.0)
    assert summary["step_length_range_m"] == pytest.approx([0.03, 0.03])
    assert summary["step_length_span_m"] == pytest.approx(0.0, abs=1e-12)
    planned = np.asarray(summary["path"]["planned_mid_feet_m"])
    assert len(planned) == 7
    steps = np.linalg.norm(np.diff(planned, axis=0), axis=1)
    assert summary["path_length_m"] == pytest.approx(steps.sum(), abs=1e-4)
    mid = np.asarray(summary["path"]["mid_feet_m"])
    assert summary["walking_speed_m_per_s"] == pytest.approx(
        np.linalg.norm(mid[-1] - mid[0]) / (6 * 2.2), rel=1e-3
    )
    assert summary["walking_speed_m_per_s"] > 0.005
    json.dumps(summary, allow_nan=False)  # strict JSON


def test_headings_are_unwrapped_so_a_full_turn_counts_as_360_degrees():
    """A walk that turns on the spot past 180 deg reports the whole turn, not a wrap."""
    summary = walk_summary(0, steps=12, turn_deg=30.0)
    assert summary["heading_change_deg"] == pytest.approx(360.0)
    assert summary["heading_span_deg"] == pytest.approx(360.0)


def test_a_sole_outline_is_100_by_61_mm_along_its_heading():
    outline = sole_outline(1.0, 2.0, 90.0, (0.100, 0.061))
    assert outline.shape == (5, 2) and np.allclose(outline[0], outline[-1])
    assert np.ptp(outline[:, 1]) == pytest.approx(0.100)  # the length runs along +y
    assert np.ptp(outline[:, 0]) == pytest.approx(0.061)
    assert outline[:4].mean(axis=0) == pytest.approx([1.0, 2.0])


def test_the_top_view_draws_each_landed_footprint_at_its_measured_pose():
    """The footprints a reader sees are the measured touch-down poses, turned by the
    measured heading (not the target's)."""
    summary = walk_summary(0, steps=4, turn_deg=20.0)
    fig, ax = plt.subplots()
    plot_walk_path(ax, summary)
    drawn = [p.get_xy() for p in ax.patches]
    for entry in summary["steps"]:
        x, y = entry["landed_world_m"][:2]
        want = sole_outline(x, y, entry["landed_heading_deg"], (0.100, 0.061))
        assert any(len(d) >= 4 and np.allclose(d[:4], want[:4], atol=1e-9) for d in drawn)
    assert ax.get_aspect() == 1.0
    plt.close(fig)


def test_draw_walk_path_writes_a_png_and_refuses_a_summary_without_a_path(tmp_path):
    out = draw_walk_path(walk_summary(3, steps=6, turn_deg=10.0), tmp_path / "walk_path.png")
    assert out.read_bytes().startswith(PNG) and out.stat().st_size > 10_000
    with pytest.raises(InputError, match="no walked path"):
        draw_walk_path({"steps": []}, tmp_path / "old.png")
    assert not (tmp_path / "old.png").exists()


def test_a_walk_writes_its_top_view_with_its_summary_and_lists_it(tmp_path):
    """A walk written to a folder leaves walk.json and walk_path.png together; the summary
    on disk lists the figure."""
    summary = walk_summary(0, steps=3, turn_deg=10.0)
    scenario = WalkScenario(steps=3, json_path=tmp_path / "walk.json")
    write_walk_outputs(summary, scenario, None, tmp_path / "walk_path.png")
    assert (tmp_path / "walk_path.png").read_bytes().startswith(PNG)
    on_disk = json.loads((tmp_path / "walk.json").read_text())
    assert on_disk["files"]["figure"] == str(tmp_path / "walk_path.png")


def test_a_top_view_that_cannot_be_written_names_it_and_keeps_the_summary(tmp_path):
    summary = walk_summary(0, steps=2)
    scenario = WalkScenario(steps=2, json_path=tmp_path / "walk.json")
    blocked = tmp_path / "walk_path.png"
    blocked.mkdir()  # a folder where the figure should go
    with pytest.raises(OSError, match=r"cannot write the top view .*walk_path.png.*was written"):
        write_walk_outputs(summary, scenario, None, blocked)
    assert "figure" not in json.loads((tmp_path / "walk.json").read_text())["files"]


def test_the_campaign_reports_heading_errors_and_speed_and_draws_the_walked_paths(tmp_path):
    walks = [walk_summary(seed, steps=4, turn_deg=5.0 * seed) for seed in range(3)]
    report = campaign_report(walks, SHORT)
    assert report["heading_error_deg"]["n"] == 12
    assert report["heading_error_deg"]["max"] == pytest.approx(0.2)
    assert report["walking_speed_m_per_s"]["n"] == 3
    assert report["per_walk"][0]["heading_error_max_deg"] == pytest.approx(0.2)
    old = {k: v for k, v in walks[0].items() if k not in ("heading_errors_deg", "path")}
    assert campaign_report([old], SHORT)["heading_error_deg"]["n"] == 0  # older walk files
    out = draw_campaign(walks, report, tmp_path / "campaign.png")
    assert out.read_bytes().startswith(PNG)


class _Recorder:
    """A stand-in Meshcat that records what is drawn."""

    def __init__(self):
        self.objects, self.transforms, self.deleted = {}, {}, []

    def Delete(self, path):
        self.deleted.append(path)

    def SetObject(self, path, shape, rgba):
        self.objects[path] = (shape, rgba)

    def SetTransform(self, path, X):
        self.transforms[path] = X


def test_the_recording_draws_each_target_footprint_turned_to_its_heading():
    viewer = _Recorder()
    footsteps = turning_steps(3, 30.0)
    poses = [(*f.target, f.heading) for f in footsteps]
    draw_footprints(viewer, "/walk/targets", poses, (0.1, 0.061),
                    [FOOT_RGBA[f.swing] for f in footsteps], ["a", "b", "c"])  # fmt: skip
    assert viewer.deleted == ["/walk/targets"]
    X = viewer.transforms["/walk/targets/c"]
    R = X.rotation().matrix()
    assert np.degrees(np.arctan2(R[1, 0], R[0, 0])) == pytest.approx(90.0)
    assert X.translation()[:2] == pytest.approx(footsteps[2].target)
    with pytest.raises(InputError, match="one colour"):
        draw_footprints(viewer, "/x", poses, (0.1, 0.061), [])
