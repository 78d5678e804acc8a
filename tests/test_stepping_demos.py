"""Stepping demos of the KHR-1HV: constraints on every pose, clearance, phase continuity,
identical results serially, with joblib workers and on a local Dask cluster."""

from __future__ import annotations

import numpy as np
import pytest

from drake_manifold.humanoid.robot.model import mirror_pose
from drake_manifold.humanoid.skills.programs import SwingSkill
from drake_manifold.humanoid.skills.stepping import (
    check_demo_constraints,
    demo_goals,
    generate_step_demos,
    mirror_demo_set,
    write_step_demos,
)
from drake_manifold.humanoid.skills.task_space import MIN_CLEARANCE
from drake_manifold.skills.demos import DemoSet

SMALL = {"n_steps": 2, "seed": 7, "n_via": 8, "progress": False}


@pytest.fixture(scope="module")
def demos():
    return generate_step_demos(**SMALL)


def test_sets_hold_every_pose_and_statistics(demos):
    assert set(demos) == {"swing", "weight_shift"}
    for kind, demo in demos.items():
        assert isinstance(demo, DemoSet)
        assert demo.q.shape == (2 * 8, 19) and demo.x.shape == (16, 4)
        np.testing.assert_array_equal(demo.trajectory, np.repeat([0, 1], 8))
        assert demo.failures == []
        stats = demo.metadata["solver_statistics"]
        assert stats["success_rate"] == 1.0
        assert stats["median_solve_time_per_pose_s"] > 0
        assert stats["median_time_per_phase_s"] > stats["median_solve_time_per_pose_s"]
        assert demo.metadata["phase"] == kind and demo.metadata["stance"] == "left"


def test_every_pose_meets_every_constraint(demos):
    for kind, demo in demos.items():
        report = check_demo_constraints(demo)
        assert report["violated"] == [], (kind, report)
        assert report["worst"]["foothold_error_m"] < 1e-6
        assert report["worst"]["com_support_margin_m"] >= 0.01
        assert report["worst"]["leg_distance_m"] >= 0.005
        np.testing.assert_allclose(demo.x, demo_goals(demo), atol=1e-6)


def test_swing_clearance_and_phase_continuity(demos):
    swing, shift = demos["swing"], demos["weight_shift"]
    for step in range(2):
        z = swing.x[swing.trajectory == step, 2]
        assert z.max() >= MIN_CLEARANCE and abs(z[0]) < 1e-6 and abs(z[-1]) < 1e-6
        q_ws = shift.q[shift.trajectory == step]
        q_sw = swing.q[swing.trajectory == step]
        # Lift-off: the weight shift's last pose is the swing's first (to 1e-3 rad).
        assert np.max(np.abs(q_ws[-1] - q_sw[0])) < 1e-3
        np.testing.assert_allclose(shift.x[shift.trajectory == step][[0, -1], 3], [0, 1], atol=1e-6)
    assert swing.metadata["phase_continuity_rad"] < 1e-5


def test_same_results_with_two_joblib_workers(demos):
    parallel = generate_step_demos(**SMALL, workers=2)
    for kind in demos:
        np.testing.assert_allclose(parallel[kind].q, demos[kind].q, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(parallel[kind].trajectory, demos[kind].trajectory)


def test_same_results_on_a_local_dask_cluster(demos):
    distributed = pytest.importorskip("distributed")
    # processes=False: the two workers are threads of this process (fast to start); each
    # thread builds its own skills.
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        # An address, as the CLI's --dask-scheduler gives it.
        on_dask = generate_step_demos(**SMALL, dask_scheduler=cluster.scheduler_address)
    for kind in demos:
        np.testing.assert_allclose(on_dask[kind].q, demos[kind].q, rtol=0, atol=1e-12)


def test_right_stance_by_mirror_symmetry(demos):
    right = mirror_demo_set(demos["swing"])
    assert right.metadata["stance"] == "right"
    np.testing.assert_array_equal(right.q, mirror_pose(demos["swing"].q))
    skill = SwingSkill("right")
    np.testing.assert_allclose(skill.task_map(right.q), right.x, atol=1e-9)
    assert check_demo_constraints(right)["violated"] == []


def test_write_and_reload(tmp_path):
    summary = write_step_demos(tmp_path, n_steps=1, seed=1, n_via=5, progress=False)
    for kind in ("swing", "weight_shift"):
        loaded = DemoSet.load(tmp_path / f"{kind}.npz")
        assert len(loaded) == 5 and loaded.metadata["phase"] == kind
        assert summary[kind]["success_rate"] == 1.0
    assert (tmp_path / "summary.json").is_file()
    assert summary["phase_continuity_rad"] < 1e-5
