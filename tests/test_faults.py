"""Faults of the parallel runs: every Dask worker gone, a killed
joblib run, bad worker counts and scheduler addresses."""

import os
import subprocess
import sys
import textwrap
import threading
import time
from functools import partial
from pathlib import Path

import numpy as np
import pytest

from drake_manifold.errors import InputError, WorkersLostError
from drake_manifold.skills.demos import solve_goal_paths
from drake_manifold.utils import parallel

sys.path.insert(0, str(Path(__file__).parent))
from fault_skills import SleepySkill  # noqa: E402

GOALS = [np.full((3, 2), float(i)) for i in range(6)]


def test_the_results_of_a_sleepy_run_are_the_goals():
    results = solve_goal_paths(partial(SleepySkill, 0.0), GOALS, show_progress=False)
    np.testing.assert_array_equal(results[4][2].q, GOALS[4][2])


def test_dask_fails_cleanly_once_every_worker_is_gone(monkeypatch):
    distributed = pytest.importorskip("distributed")
    monkeypatch.setattr(parallel, "DASK_NO_WORKER_TIMEOUT_S", 2.0)
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        with distributed.Client(cluster) as client:

            def kill_workers():
                time.sleep(1.0)
                cluster.scale(0)

            threading.Thread(target=kill_workers, daemon=True).start()
            start = time.monotonic()
            with pytest.raises(WorkersLostError, match="every Dask worker .* is gone"):
                solve_goal_paths(
                    partial(SleepySkill, 0.3), GOALS * 3, dask_scheduler=client,
                    show_progress=False,
                )  # fmt: skip
            assert time.monotonic() - start < 30.0


def test_a_finished_result_whose_worker_left_fails_cleanly_instead_of_waiting_forever():
    """A finished job's result lives on its worker: with the cluster scaled to nothing, the
    scheduler recomputes it and the future waits for a worker forever. The wait ends with
    WorkersLostError once the cluster has had no worker for the timeout."""

    class Scheduler:
        address = "tcp://127.0.0.1:8786"

    class NoWorkers:
        scheduler = Scheduler()

        def scheduler_info(self):
            return {"workers": {}}

    class RecomputedFuture:
        def result(self, timeout=None):
            time.sleep(timeout)
            raise TimeoutError

    start = time.monotonic()
    with pytest.raises(WorkersLostError, match="every Dask worker .* is gone"):
        parallel._future_result(NoWorkers(), RecomputedFuture(), 0.2, poll_s=0.05)
    assert time.monotonic() - start < 2.0


@pytest.mark.parametrize("address", ["not a url", "tcp://", "http//x:1"])
def test_a_bad_dask_address_is_a_clean_error(address):
    with pytest.raises(InputError, match="not of the form tcp://host:port"):
        solve_goal_paths(partial(SleepySkill, 0.0), GOALS, dask_scheduler=address)


def test_an_unreachable_dask_scheduler_is_a_clean_error(monkeypatch):
    pytest.importorskip("distributed")
    monkeypatch.setattr(parallel, "DASK_CONNECT_TIMEOUT_S", 1.0)
    with pytest.raises(InputError, match="cannot connect to the Dask scheduler"):
        solve_goal_paths(partial(SleepySkill, 0.0), GOALS, dask_scheduler="tcp://127.0.0.1:9")


@pytest.mark.parametrize("workers", [0, -1])
def test_zero_or_negative_workers_are_refused(workers):
    with pytest.raises(InputError, match="workers must be an integer >= 1"):
        solve_goal_paths(partial(SleepySkill, 0.0), GOALS, workers=workers)


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc")
def test_a_killed_joblib_run_leaves_no_orphan_workers(tmp_path):
    script = textwrap.dedent(
        f"""
        import sys
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from functools import partial
        import numpy as np
        from fault_skills import SleepySkill
        from drake_manifold.skills.demos import solve_goal_paths
        goals = [np.full((4, 2), float(i)) for i in range(60)]
        solve_goal_paths(partial(SleepySkill, 0.2), goals, workers=2, show_progress=False)
        """
    )
    env = {**os.environ, "FAULT_MARK_DIR": str(tmp_path)}
    run = subprocess.Popen([sys.executable, "-c", script], env=env)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(list(tmp_path.iterdir())) < 2:
        time.sleep(0.2)
    workers = {int(p.name) for p in tmp_path.iterdir()}
    try:
        assert len(workers) == 2 and all(_alive(w) for w in workers)
        run.kill()  # SIGKILL: the run gets no chance to clean up
        run.wait()
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline and any(_alive(w) for w in workers):
            time.sleep(0.2)
        assert not [w for w in workers if _alive(w)], "joblib workers outlived the killed run"
    finally:
        run.kill()
        for w in workers:  # never leave our own orphans behind, even when the test fails
            if _alive(w):
                os.kill(w, 9)
