"""Walk campaigns: seeds, statistics, files, parallel runs on joblib and Dask, lost workers."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from drake_manifold.errors import InputError
from drake_manifold.humanoid.sim.campaign import (
    CampaignSettings,
    RecordPolicy,
    campaign_report,
    load_walks,
    parse_seeds,
    run_campaign,
    wilson_interval,
)
from drake_manifold.humanoid.sim.settings import SimulationSettings
from drake_manifold.humanoid.sim.walk import is_timing_key, without_timing
from drake_manifold.io.files import report_header
from drake_manifold.utils.parallel import run_jobs

#: Short walks keep the default run fast: one step (about 3 s simulated).
SHORT = CampaignSettings(steps=1)


# --- logic without the heavy stack -------------------------------------------------------
def test_parse_seeds_ranges_lists_and_errors():
    assert parse_seeds("0-3") == [0, 1, 2, 3]
    assert parse_seeds("5,1-2,2") == [1, 2, 5]
    assert parse_seeds([3, 1]) == [1, 3]
    for bad in ("", "3-1", "a", "-1", "1-"):
        with pytest.raises(InputError):
            parse_seeds(bad)


def test_record_policy():
    assert not RecordPolicy.parse(None).wants(0, {"fell": True, "error": None})
    fell = RecordPolicy.parse("fell")
    assert fell.wants(3, {"fell": True}) and not fell.up_front(3)
    assert not fell.wants(3, {"fell": False, "error": None})
    assert fell.wants(3, {"fell": False, "error": "refused"})
    seeds = RecordPolicy.parse("2,7-8")
    assert seeds.up_front(7) and not seeds.up_front(3)
    assert RecordPolicy.parse("all").up_front(123)
    with pytest.raises(InputError):
        RecordPolicy("sometimes")


def test_wilson_interval_known_values():
    low, high = wilson_interval(0, 10)
    assert low == 0.0 and high == pytest.approx(0.2775, abs=1e-4)
    low, high = wilson_interval(5, 10)
    assert (low, high) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    with pytest.raises(InputError):
        wilson_interval(3, 2)


def _summary(seed, fell=False, errors=(0.001, 0.002), tilt=3.0, planning=(0.004, 0.005)):
    return {
        "seed": seed,
        "fell": fell,
        "error": None,
        "steps_completed": len(errors),
        "steps_requested": 2,
        "foothold_errors_m": list(errors),
        "foothold_error_max_m": max(errors) if errors else float("nan"),
        "max_torso_tilt_deg": tilt,
        "planning_time_s": list(planning),
        "real_time_factor": 5.0,
    }


def test_campaign_report_statistics_and_strict_json():
    walks = [_summary(0), _summary(1, fell=True, errors=(), tilt=40.0), _summary(2, tilt=5.0)]
    report = campaign_report(walks, SHORT)
    assert report["walks"] == 3 and report["falls"] == 1
    assert report["fall_rate"] == pytest.approx(1 / 3)
    low, high = report["fall_rate_ci95"]
    assert low < 1 / 3 < high
    errors = report["foothold_error_m"]
    assert errors["n"] == 4 and errors["max"] == 0.002
    assert errors["quantiles"]["q50"] == pytest.approx(0.0015)
    assert report["max_torso_tilt_deg"]["quantiles"]["q50"] == 5.0
    assert (
        report["per_walk"][1]["foothold_error_max_m"]
        != report["per_walk"][1]["foothold_error_max_m"]
    )  # NaN in memory ...
    from drake_manifold.humanoid.sim.campaign import _strict_json_bytes

    text = _strict_json_bytes(report).decode()  # ... null on disk
    assert "NaN" not in text and json.loads(text)["per_walk"][1]["foothold_error_max_m"] is None


def test_timing_keys_are_the_wall_clock_ones():
    assert all(is_timing_key(k) for k in ("wall_time_s", "real_time_factor", "cpu_time_s"))
    assert all(is_timing_key(k) for k in ("planning_time_s", "planning_time_median_s"))
    assert not any(is_timing_key(k) for k in ("sim_time_s", "fall_time_s", "time_step_s"))
    nested = {"a": 1, "steps": [{"planner_time_s": 0.1, "x": 2}], "files": {"json": "x"}}
    assert without_timing(nested) == {"a": 1, "steps": [{"x": 2}]}


def test_simulation_presets():
    assert SimulationSettings.named("legacy").time_step == 1e-3
    assert SimulationSettings.named(None) == SimulationSettings.default()
    assert SimulationSettings.default().with_time_step(1e-3).name == "custom"
    for bad in ({"time_step": 0.0}, {"time_step": 0.05}, {"contact_approximation": "tamsi"}):
        with pytest.raises(InputError):
            SimulationSettings(**bad)
    with pytest.raises(InputError):
        SimulationSettings.named("fastest")


def test_a_folder_refuses_other_settings(tmp_path):
    from drake_manifold.humanoid.sim.campaign import _open_manifest

    _open_manifest(tmp_path, SHORT)
    _open_manifest(tmp_path, CampaignSettings(steps=1))  # the same settings: fine
    with pytest.raises(InputError, match="other settings"):
        _open_manifest(tmp_path, CampaignSettings(steps=2))
    with pytest.raises(InputError, match="other settings"):
        _open_manifest(tmp_path, CampaignSettings(steps=1, sim="legacy"))


def _die_once(marker: str, value: int) -> int:
    """A job that kills its worker process the first time it runs with value 2."""
    if value == 2 and not os.path.exists(marker):
        Path(marker).touch()
        os._exit(1)
    time.sleep(0.05)
    return value * 10


def test_run_jobs_reruns_the_jobs_of_a_killed_joblib_worker(tmp_path):
    marker = str(tmp_path / "died")
    jobs = [(marker, v) for v in range(5)]
    results = list(run_jobs(_die_once, jobs, workers=2, show_progress=False))
    assert os.path.exists(marker)  # a worker really died
    assert sorted(i for i, _ in results) == list(range(5))  # each job once, none lost
    assert dict(results) == {i: 10 * i for i in range(5)}


_KILL_MID_WRITE = """
import os, signal, sys
import drake_manifold.io.files as fileio
from drake_manifold.humanoid.sim.campaign import CampaignSettings, _write_walk
real_fdopen = os.fdopen
class Dying:
    def __init__(self, handle): self.handle = handle
    def __enter__(self): return self
    def __exit__(self, *exc): return False
    def write(self, data):
        self.handle.write(data[: len(data) // 2]); self.handle.flush()
        os.kill(os.getpid(), signal.SIGKILL)
fileio.os.fdopen = lambda fd, mode: Dying(real_fdopen(fd, mode))
summary = {"seed": 4, "fell": False, "steps": []}
_write_walk(__import__("pathlib").Path(sys.argv[1]), 4, CampaignSettings(steps=1), summary, None)
"""


def test_a_walk_killed_mid_write_leaves_no_half_file(tmp_path):
    from drake_manifold.humanoid.sim.campaign import WALKS_DIR, _open_manifest
    from drake_manifold.humanoid.sim.campaign_folder import remove_stale_temporaries

    _open_manifest(tmp_path, SHORT)
    proc = subprocess.run([sys.executable, "-c", _KILL_MID_WRITE, str(tmp_path)], check=False)
    assert proc.returncode == -signal.SIGKILL
    walks = tmp_path / "walks"
    assert not (walks / "seed_000004.json").exists()
    assert list(walks.glob(".seed_000004.json.*.tmp"))  # the half-written temporary
    assert load_walks(tmp_path) == {}
    remove_stale_temporaries(tmp_path, (WALKS_DIR,))
    assert not list(walks.iterdir())


# --- real walks ----------------------------------------------------------------------------
def _walk_cli_summary(tmp_path, seed: int, steps: int, sim: str | None = None) -> dict:
    from drake_manifold.cli.main import main

    path = tmp_path / f"single_{seed}.json"
    argv = ["walk", "--seed", str(seed), "--steps", str(steps), "--json", str(path)]
    main(argv + ["--no-progress"] + (["--sim", sim] if sim else []))
    data = json.loads(path.read_text())
    return {k: v for k, v in data.items() if k not in report_header()}


def _campaign_summaries(out: Path) -> dict[int, dict]:
    return {seed: without_timing(s) for seed, s in load_walks(out).items()}


@pytest.fixture(scope="module")
def short_campaign(tmp_path_factory):
    out = tmp_path_factory.mktemp("campaign")
    report = run_campaign("0-2", out, SHORT, workers=2, record="1", show_progress=False)
    return out, report


def test_campaign_files_report_and_figure(short_campaign):
    out, report = short_campaign
    assert report["walks"] == 3 and report["run"]["walks_run"] == 3
    assert report["falls"] == 0 and report["fall_rate_ci95"][0] == 0.0
    assert report["foothold_error_m"]["n"] == 3
    assert report["foothold_error_m"]["max"] <= 0.01
    on_disk = json.loads((out / "report.json").read_text())
    assert on_disk["settings"]["simulation"]["name"] == "default"
    assert on_disk["drake_version"] and on_disk["format_version"] == 1
    assert (out / "campaign.png").stat().st_size > 10_000
    assert sorted(p.name for p in (out / "recordings").iterdir()) == ["seed_000001.html"]
    assert report["per_walk"][1]["recording"].endswith("seed_000001.html")


def test_campaign_summaries_equal_single_walk_runs(short_campaign, tmp_path):
    out, _ = short_campaign
    campaign = _campaign_summaries(out)
    for seed in (0, 2):
        assert campaign[seed] == without_timing(_walk_cli_summary(tmp_path, seed, 1))


def test_a_rerun_skips_the_walks_done(short_campaign):
    out, _ = short_campaign
    before = {p.name: p.stat().st_mtime_ns for p in (out / "walks").iterdir()}
    report = run_campaign("0-3", out, SHORT, workers=1, record="1", show_progress=False)
    assert report["run"]["walks_run"] == 1 and report["run"]["walks_skipped"] == 3
    after = {p.name: p.stat().st_mtime_ns for p in (out / "walks").iterdir()}
    assert {k: after[k] for k in before} == before
    assert set(after) - set(before) == {"seed_000003.json"}
    with pytest.raises(InputError, match="other settings"):
        run_campaign("0-3", out, CampaignSettings(steps=2), show_progress=False)


def test_walks_cli(tmp_path, capsys):
    from drake_manifold.cli.main import main

    out = tmp_path / "cli"
    assert main(["walks", "--seeds", "5", "--steps", "1", "--out", str(out), "--no-progress"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["walks"] == 1 and printed["run"]["walks_run"] == 1
    assert (out / "walks" / "seed_000005.json").is_file()
    assert main(["walks", "--seeds", "9-2", "--out", str(out)]) == 1


# --- Dask ------------------------------------------------------------------------------------
@pytest.mark.slow
def test_a_local_dask_cluster_gives_the_same_walks(short_campaign, tmp_path):
    distributed = pytest.importorskip("distributed")
    out, _ = short_campaign
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        report = run_campaign(
            "0-2", tmp_path / "dask", SHORT, dask_scheduler=cluster.scheduler_address,
            show_progress=False,
        )  # fmt: skip
    assert report["run"]["dask_scheduler"] == cluster.scheduler_address
    assert _campaign_summaries(tmp_path / "dask") == {
        s: v for s, v in _campaign_summaries(out).items() if s <= 2
    }


def _start(argv: list[str], log: Path) -> subprocess.Popen:
    return subprocess.Popen(argv, stdout=log.open("w"), stderr=subprocess.STDOUT)


@pytest.mark.slow
def test_dask_campaign_survives_a_killed_worker(tmp_path):
    """A scheduler and two worker processes started here; one worker is killed while the
    campaign runs: every walk is still done once, with the results of a joblib run."""
    pytest.importorskip("distributed")
    # Through this interpreter: a venv's `dask` script may name another environment's Python.
    scheduler = [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1"]
    worker = [sys.executable, "-m", "distributed.cli.dask_worker", "--nthreads", "1"]
    port = 18786 + os.getpid() % 1000
    address = f"tcp://127.0.0.1:{port}"
    argv = [*scheduler, "--port", str(port), "--dashboard-address", ":0"]
    procs = [_start(argv, tmp_path / "scheduler.log")]
    try:
        for k in range(2):
            argv = [*worker, "--no-nanny", "--name", f"w{k}", address]
            procs.append(_start(argv, tmp_path / f"worker{k}.log"))
        from distributed import Client

        client = Client(address, timeout=60)
        client.wait_for_workers(2, timeout=120)
        out = tmp_path / "dask"
        result: dict = {}
        thread = threading.Thread(
            target=lambda: result.update(
                run_campaign("0-7", out, SHORT, dask_scheduler=client, show_progress=False)
            )
        )
        thread.start()
        deadline = time.time() + 600
        while not list((out / "walks").glob("seed_*.json")) and time.time() < deadline:
            assert thread.is_alive(), "the campaign ended before its first walk"
            time.sleep(0.2)
        procs[1].kill()  # one worker dies mid-campaign
        procs[1].wait()
        thread.join(timeout=900)
        assert not thread.is_alive()
        client.close()
        assert result["run"]["walks_run"] == 8 and result["walks"] == 8
        reference = tmp_path / "joblib"
        run_campaign("0-7", reference, SHORT, workers=2, show_progress=False)
        assert _campaign_summaries(out) == _campaign_summaries(reference)
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
                proc.wait(timeout=30)


# --- speed ---------------------------------------------------------------------------------
@pytest.mark.slow
def test_two_workers_are_at_least_1_7x_as_fast_as_one(tmp_path):
    """The parallel bar: seeds 0-39 on 2 workers at least 1.7x as fast as on 1 (6-step
    walks; needs two free cores: check ``uptime``), with identical summaries."""
    settings = CampaignSettings(steps=6)
    one = run_campaign("0-39", tmp_path / "one", settings, workers=1, show_progress=False)
    two = run_campaign("0-39", tmp_path / "two", settings, workers=2, show_progress=False)
    ratio = one["run"]["wall_time_s"] / two["run"]["wall_time_s"]
    print(f"workers 1: {one['run']['wall_time_s']:.1f} s, 2: {two['run']['wall_time_s']:.1f} s, "
          f"ratio {ratio:.2f}, load {os.getloadavg()}")  # fmt: skip
    assert _campaign_summaries(tmp_path / "one") == _campaign_summaries(tmp_path / "two")
    assert ratio >= 1.7
