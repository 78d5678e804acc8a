"""Campaigns and parallel runs under faults: other software versions on resume, damaged walk
files, bad Dask addresses, lost workers and schedulers, huge seed lists, more workers than
walks, bad options and Ctrl-C. The walks are stand-ins (instant summaries), so each test
takes seconds."""

from __future__ import annotations

import contextlib
import json
import os
import socket
import threading
import time

import pytest
from campaign_stand_ins import SHORT, instant_walk

from drake_manifold.errors import InputError, WorkersLostError
from drake_manifold.humanoid.sim import campaign
from drake_manifold.humanoid.sim.campaign import CampaignSettings, run_campaign
from drake_manifold.humanoid.sim.campaign_versions import software_versions_here


def _slow_walk(seed, settings, policy):
    time.sleep(0.2)
    return instant_walk(seed, settings, policy)


def _walk_that_kills_seed_3(seed, settings, policy):
    """Seed 3 kills the worker process that runs it, every time."""
    if seed == 3:
        os._exit(1)
    time.sleep(0.05)
    return instant_walk(seed, settings, policy)


def _walk_interrupted_at_seed_2(seed, settings, policy):
    if seed == 2:
        raise KeyboardInterrupt
    return instant_walk(seed, settings, policy)


@pytest.fixture
def instant(monkeypatch):
    monkeypatch.setattr(campaign, "_walk_job", instant_walk)


def _run(out, seeds="0-2", **kwargs):
    kwargs.setdefault("show_progress", False)
    kwargs.setdefault("figure", False)
    return run_campaign(seeds, out, SHORT, **kwargs)


def _main(argv, capsys):
    from drake_manifold.cli.main import main

    try:
        code = main(argv)
    except KeyboardInterrupt:
        pytest.fail("Ctrl-C escaped the command as a traceback")
    captured = capsys.readouterr()
    return code, captured.out, captured.err


# --- versions ------------------------------------------------------------------------------
def test_resuming_with_other_versions_is_refused_unless_allowed_and_reported_honestly(
    tmp_path, instant
):
    out = tmp_path / "c"
    _run(out, "0-1")
    path = out / "walks" / "seed_000000.json"
    data = json.loads(path.read_text())
    assert data["software"] == software_versions_here()  # each walk records its versions
    data["software"]["drake"] = "0.0.1"  # as if made with another Drake
    path.write_text(json.dumps(data))
    with pytest.raises(InputError, match=r"other software \(seeds 0: drake 0.0.1"):
        _run(out, "0-2")
    assert not (out / "walks" / "seed_000002.json").exists()
    report = _run(out, "0-2", allow_other_versions=True)
    sets = {s["seeds"]: s["versions"]["drake"] for s in report["software"]}
    assert sets == {"1-2": software_versions_here()["drake"], "0": "0.0.1"}
    assert json.loads((out / "report.json").read_text())["software"] == report["software"]


# --- damaged walk files ----------------------------------------------------------------------
@pytest.mark.parametrize("drop", ["summary", "seed"])
def test_a_walk_file_without_its_summary_or_seed_is_run_again_with_a_note(tmp_path, instant, drop):
    out = tmp_path / "c"
    _run(out)
    path = out / "walks" / "seed_000001.json"
    data = json.loads(path.read_text())
    del data[drop]
    path.write_text(json.dumps(data))
    notes: list[str] = []
    report = _run(out, note=notes.append)
    assert report["run"]["walks_run"] == 1 and report["walks"] == 3
    assert len(notes) == 1 and str(path) in notes[0] and "run again" in notes[0]
    assert "summary" in json.loads(path.read_text())


# --- Dask addresses -------------------------------------------------------------------------
class _Server:
    """A TCP server on a free local port that sends ``banner`` to each connection (or
    nothing, like an HTTP server waiting for a request) and keeps it open."""

    def __init__(self, banner: bytes = b""):
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.banner, self.conns = banner, []
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self):
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            self.conns.append(conn)
            if self.banner:
                conn.sendall(self.banner)

    def close(self):
        for conn in self.conns:
            conn.close()
        self.sock.close()


@pytest.mark.parametrize(
    "banner, message",
    [(b"", "sent nothing"), (b"SSH-2.0-OpenSSH_9.6\r\n", "another protocol")],
)
@pytest.mark.parametrize("command", ["walks", "humanoid demos"])
def test_a_dask_address_that_is_no_scheduler_fails_fast_and_writes_nothing(
    tmp_path, capsys, monkeypatch, banner, message, command
):
    from drake_manifold.utils import parallel

    monkeypatch.setattr(parallel, "DASK_CONNECT_TIMEOUT_S", 2.0)
    server = _Server(banner)
    out = tmp_path / "c"
    argv = [*command.split(), "--out", str(out), "--no-progress"]
    argv += ["--seeds", "0", "--steps", "1"] if command == "walks" else ["--steps", "2"]
    try:
        start = time.monotonic()
        code, _, err = _main(argv + ["--dask-scheduler", f"127.0.0.1:{server.port}"], capsys)
        elapsed = time.monotonic() - start
    finally:
        server.close()
    assert code == 1 and message in err and "not a Dask scheduler" in err
    assert elapsed < 15
    if command == "walks":
        assert not out.exists()


def test_a_closed_port_is_refused_naming_the_address(tmp_path, capsys):
    with socket.create_server(("127.0.0.1", 0)) as sock:
        port = sock.getsockname()[1]
    out = tmp_path / "c"
    argv = [
        "walks",
        "--seeds",
        "0",
        "--out",
        str(out),
        "--dask-scheduler",
        f"tcp://127.0.0.1:{port}",
    ]
    code, _, err = _main(argv, capsys)
    assert code == 1 and f"127.0.0.1:{port}" in err and "cannot connect" in err
    assert not out.exists()


def test_a_real_scheduler_passes_the_probe_and_runs_the_walks(tmp_path, instant):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, protocol="tcp",
        dashboard_address=None,
    ) as cluster:  # fmt: skip
        assert cluster.scheduler_address.startswith("tcp://")
        report = _run(tmp_path / "c", "0-2", dask_scheduler=cluster.scheduler_address)
    assert report["walks"] == 3 and report["run"]["dask_workers_at_start"] == 1


def test_a_port_out_of_range_is_a_usage_error(tmp_path, capsys):
    out = tmp_path / "c"
    with pytest.raises(SystemExit) as exit_:
        _main(
            ["walks", "--seeds", "0", "--out", str(out), "--dask-scheduler", "tcp://h:99999"],
            capsys,
        )
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "--dask-scheduler" in err and "1..65535" in err and not out.exists()


# --- options ---------------------------------------------------------------------------------
def test_walks_out_an_existing_file_names_out(tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("x")
    code, _, err = _main(["walks", "--seeds", "0", "--out", str(afile)], capsys)
    assert code == 1 and "--out" in err and "not a folder" in err and "Errno" not in err


def test_a_bad_record_names_the_option_and_its_choices(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_:
        _main(["walks", "--seeds", "0", "--out", str(tmp_path / "c"), "--record", "FELL"], capsys)
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and "--record" in err and "none, fell, all" in err


def test_a_huge_seed_range_is_refused_at_once_with_the_limits(tmp_path, capsys):
    out = tmp_path / "c"
    code, _, err = _main(["walks", "--seeds", "0-99999999999999", "--out", str(out)], capsys)
    assert code == 1 and "at most 1000000" in err and "core-days" in err
    assert not out.exists()


def test_more_walks_than_memory_holds_are_refused_with_the_numbers(tmp_path, monkeypatch):
    monkeypatch.setattr(campaign, "_available_memory", lambda: 2 * 10**9)
    with pytest.raises(InputError, match=r"about 1.2 GB .* 2 GB is available.* at most 166666"):
        run_campaign("0-199999", tmp_path / "c", CampaignSettings(steps=1), show_progress=False)
    assert not (tmp_path / "c").exists()


def test_more_workers_than_walks_says_so_and_records_what_ran(tmp_path, instant, monkeypatch):
    monkeypatch.setattr(campaign, "usable_cores", lambda: 8)
    notes: list[str] = []
    report = _run(tmp_path / "c", "0", workers=1000, note=notes.append)
    assert notes == ["1000 workers asked, 1 ran: only 1 walk(s) to run"]
    assert report["run"]["workers"] == 1 and report["run"]["workers_asked"] == 1000
    report = _run(tmp_path / "c", "0", workers=1000, note=notes.append)  # nothing left to run
    assert report["run"]["walks_run"] == 0 and report["run"]["workers"] == 0 and len(notes) == 1


def test_more_workers_than_cores_says_so(tmp_path, instant, monkeypatch):
    monkeypatch.setattr(campaign, "usable_cores", lambda: 1)
    notes: list[str] = []
    report = _run(tmp_path / "c", "0-2", workers=4, note=notes.append)
    assert notes and notes[0].startswith("4 workers asked, 1 ran: this machine has 1 usable CPU")
    assert report["run"]["workers"] == 1


# --- lost workers and schedulers -------------------------------------------------------------
def _killed_worker_campaign(tmp_path, monkeypatch, max_restarts: int) -> None:
    monkeypatch.setattr(campaign, "_walk_job", _walk_that_kills_seed_3)
    monkeypatch.setattr(campaign, "usable_cores", lambda: 2)
    out = tmp_path / "c"
    with pytest.raises(WorkersLostError) as error:
        _run(out, "0-5", workers=2, max_restarts=max_restarts)
    message = str(error.value)
    assert f"died {max_restarts + 1} time(s)" in message
    assert f"restart budget of {max_restarts} restart(s) is spent" in message
    done = sorted(int(p.stem[5:]) for p in (out / "walks").glob("seed_*.json"))
    assert 3 not in done and f"{len(done)} of 6 walks are done and kept" in message
    left = campaign.seed_text(set(range(6)) - set(done))
    assert f"seeds left: {left})" in message and "run the same command again" in message


def test_a_worker_killed_past_the_restart_budget_says_which_seeds_are_left(tmp_path, monkeypatch):
    _killed_worker_campaign(tmp_path, monkeypatch, max_restarts=0)


@pytest.mark.slow
def test_a_worker_killed_four_times_spends_the_default_budget_of_three(tmp_path, monkeypatch):
    _killed_worker_campaign(tmp_path, monkeypatch, max_restarts=3)


def test_a_scheduler_killed_mid_campaign_keeps_the_walks_done(tmp_path, monkeypatch):
    distributed = pytest.importorskip("distributed")
    monkeypatch.setattr(campaign, "_walk_job", _slow_walk)
    out = tmp_path / "c"
    cluster = distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
    )

    def kill_the_scheduler():
        while len(list((out / "walks").glob("seed_*.json"))) < 2:
            time.sleep(0.05)
        cluster.sync(cluster.scheduler.close)

    threading.Thread(target=kill_the_scheduler, daemon=True).start()
    try:
        with pytest.raises(WorkersLostError) as error:
            _run(out, "0-19", dask_scheduler=cluster.scheduler_address)
    finally:
        # Its worker waits half a minute for the dead scheduler otherwise.
        with contextlib.suppress(TimeoutError):
            cluster.close(timeout=1)
    message = str(error.value)
    done = len(list((out / "walks").glob("seed_*.json")))
    assert "lost the Dask scheduler" in message and "scheduler-connection-lost" in message
    assert f"{done} of 20 walks are done and kept in {out / 'walks'}" in message
    assert "run the same command again" in message


# --- Ctrl-C -----------------------------------------------------------------------------------
def test_ctrl_c_in_a_campaign_says_where_its_partial_results_are(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(campaign, "_walk_job", _walk_interrupted_at_seed_2)
    out = tmp_path / "c"
    code, _, err = _main(["walks", "--seeds", "0-4", "--out", str(out), "--no-progress"], capsys)
    assert code == 130 and len(err.strip().splitlines()) == 1, err
    assert err.startswith("drake-manifold: interrupted; 2 of 5 walks are done and kept in")
    assert "seeds left: 2-4" in err and "Traceback" not in err


def test_ctrl_c_in_any_command_is_one_line_and_status_130(capsys, monkeypatch):
    from drake_manifold.cli import walk

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(walk, "run", interrupted)
    code, _, err = _main(["walk", "--seed", "0", "--steps", "1"], capsys)
    assert code == 130 and err.startswith("drake-manifold: interrupted; partial results")
    assert len(err.strip().splitlines()) == 1
