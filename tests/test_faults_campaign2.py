"""Hostile input to ``walk`` and ``walks``: a campaign folder full of other files, a least
step the footholds cannot give, a server that mimics a Dask scheduler's first bytes, a
scheduler with no workers, a full disk, a huge seed list of long walks, recordings of seeds
outside the campaign, and Ctrl-C in a command that writes files. The campaign walks are
stand-ins (instant summaries), so each test takes seconds."""

from __future__ import annotations

import contextlib
import errno
import math
import socket
import struct
import threading
from pathlib import Path

import pytest
from campaign_stand_ins import SHORT, instant_walk

from drake_manifold.errors import InputError, WorkersLostError
from drake_manifold.humanoid.sim import campaign, campaign_folder
from drake_manifold.humanoid.sim.campaign import CampaignSettings, parse_seeds, run_campaign


@pytest.fixture
def instant(monkeypatch):
    monkeypatch.setattr(campaign, "_walk_job", instant_walk)


def _main(argv, capsys):
    from drake_manifold.cli.main import main

    code = main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


# --- the campaign folder ---------------------------------------------------------------------
def test_walks_into_a_folder_of_the_users_own_files_is_refused_and_overwrites_nothing(
    tmp_path, capsys, instant
):
    out = tmp_path / "u"
    out.mkdir()
    (out / "report.json").write_text("mine")
    (out / "notes.txt").write_text("mine too")
    code, _, err = _main(["walks", "--seeds", "0", "--steps", "1", "--out", str(out),
                          "--no-progress"], capsys)  # fmt: skip
    assert code == 1 and "not a campaign folder" in err and "campaign.json" in err
    assert "report.json" in err and "notes.txt" in err
    assert (out / "report.json").read_text() == "mine"
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt", "report.json"]


def test_walks_into_an_empty_folder_or_its_own_campaign_folder_runs(tmp_path, instant):
    out = tmp_path / "c"
    out.mkdir()
    run_campaign("0-1", out, SHORT, show_progress=False, figure=False)
    report = run_campaign("0-2", out, SHORT, show_progress=False, figure=False)
    assert report["walks"] == 3 and report["run"]["walks_skipped"] == 2


def test_recording_a_seed_outside_the_campaign_is_refused_naming_it(tmp_path, capsys, instant):
    out = tmp_path / "c"
    code, _, err = _main(["walks", "--seeds", "0", "--steps", "1", "--out", str(out),
                          "--record", "5", "--no-progress"], capsys)  # fmt: skip
    assert code == 1 and "seed(s) 5" in err and "its seeds: 0" in err
    assert not out.exists()


# --- a full disk -------------------------------------------------------------------------------
def test_a_full_disk_names_the_file_and_how_many_walks_are_kept(tmp_path, monkeypatch, instant):
    real_write = campaign_folder.write_atomic_bytes

    def write(path, data):
        if Path(path).name == "seed_000002.json":
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_write(path, data)

    monkeypatch.setattr(campaign_folder, "write_atomic_bytes", write)
    out = tmp_path / "c"
    with pytest.raises(OSError) as error:
        run_campaign("0-3", out, SHORT, show_progress=False, figure=False)
    message = str(error.value)
    assert error.value.errno == errno.ENOSPC
    assert str(out / "walks" / "seed_000002.json") in message and "No space left" in message
    assert f"2 of 4 walks are done and kept in {out / 'walks'}" in message
    assert "seeds left: 2-3" in message and "run the same command again" in message


# --- the seed limit's estimate -------------------------------------------------------------------
def test_the_seed_limit_estimates_the_time_of_walks_of_the_steps_asked_for():
    with pytest.raises(InputError) as six:
        parse_seeds("0-2000000")
    with pytest.raises(InputError) as hundred:
        parse_seeds("0-2000000", CampaignSettings(steps=100))
    assert "of 6 step(s)" in str(six.value) and "of 100 step(s)" in str(hundred.value)
    days = [float(str(e.value).split(" core-days")[0].rsplit(" ", 1)[-1]) for e in (six, hundred)]
    assert days[1] == pytest.approx(days[0] * 100 / 6, rel=0.01)
    with pytest.raises(InputError) as legacy:
        parse_seeds("0-2000000", CampaignSettings(steps=6, sim="legacy"))
    assert "legacy simulation's measured speed" in str(legacy.value)


# --- Dask -------------------------------------------------------------------------------------
class _HelloServer:
    """Sends ``struct.pack("<Q", 5) + b"hello"`` (a well-formed length, no Dask frames) to
    each connection, and keeps it open."""

    def __init__(self):
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.conns = []
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self):
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            self.conns.append(conn)
            conn.sendall(struct.pack("<Q", 5) + b"hello")

    def close(self):
        for conn in self.conns:
            conn.close()
        self.sock.close()


def test_a_server_that_sends_a_length_and_bytes_is_no_dask_scheduler(tmp_path, capsys):
    pytest.importorskip("distributed")
    server = _HelloServer()
    out = tmp_path / "c"
    try:
        code, _, err = _main(["walks", "--seeds", "0", "--steps", "1", "--out", str(out),
                              "--dask-scheduler", f"tcp://127.0.0.1:{server.port}"],
                             capsys)  # fmt: skip
    finally:
        server.close()
    assert code == 1 and "not a Dask scheduler" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1 and not out.exists()


def test_any_failure_of_the_dask_client_is_one_line(monkeypatch):
    pytest.importorskip("distributed")
    from drake_manifold.utils import parallel

    class Broken:
        def __init__(self, *args, **kwargs):
            raise struct.error("unpack_from requires a buffer of at least 8 bytes")

    monkeypatch.setattr(parallel, "probe_dask_scheduler", lambda address, timeout: address)
    with pytest.raises(InputError) as error:
        parallel._connect(Broken, "tcp://127.0.0.1:1")
    assert "not a Dask scheduler" in str(error.value) and "error" in str(error.value)


def test_a_scheduler_with_no_workers_says_so_at_once_and_at_the_end(tmp_path, monkeypatch, instant):
    distributed = pytest.importorskip("distributed")
    from drake_manifold.utils import parallel

    monkeypatch.setattr(parallel, "DASK_NO_WORKER_TIMEOUT_S", 1.0)
    notes = []
    out = tmp_path / "o5"
    with distributed.LocalCluster(
        n_workers=0, processes=False, protocol="tcp", dashboard_address=None
    ) as cluster:  # fmt: skip
        with pytest.raises(WorkersLostError) as error:
            run_campaign("0", out, SHORT, dask_scheduler=cluster.scheduler_address,
                         show_progress=False, figure=False, note=notes.append)  # fmt: skip
    assert any("has no workers" in n and "waiting up to 1 s" in n for n in notes), notes
    message = str(error.value)
    assert "had no worker within 1 s" in message and "gone" not in message
    assert "kept in" not in message and "none of the 1 walks is done" in message


# --- walk --min-step ---------------------------------------------------------------------------
@pytest.mark.parametrize("value", ["1", "0.06", "-1", "nan", "inf"])
def test_walk_refuses_a_least_step_it_cannot_give(tmp_path, capsys, value):
    json_path = tmp_path / "o.json"
    code, _, err = _main(["walk", "--steps", "1", "--min-step", value, "--json",
                          str(json_path), "--no-progress"], capsys)  # fmt: skip
    assert code == 1 and "min_step" in err and not json_path.exists(), err
    if value in ("1", "0.06"):
        assert "longest forward step" in err


def test_walk_wander_beside_a_goal_is_refused_before_the_walk(tmp_path, capsys):
    json_path = tmp_path / "o.json"
    code, _, err = _main(["walk", "--to", "0.3,0", "--wander", "--json", str(json_path),
                          "--no-progress"], capsys)  # fmt: skip
    assert code == 1 and "--wander shapes random steps" in err and not json_path.exists(), err


def test_a_wandering_scenario_refuses_a_least_forward_step():
    from drake_manifold.humanoid import WalkScenario

    with pytest.raises(InputError, match="wandering walk steps both ways"):
        WalkScenario(steps=2, wander=True, min_step=0.02)
    assert WalkScenario(steps=2, wander=True).wander


def test_random_footsteps_are_each_at_least_the_least_step_asked_for():
    from drake_manifold.humanoid import StepPlanner
    from drake_manifold.humanoid.planning.footsteps import random_footsteps

    planner = StepPlanner.default()
    steps = random_footsteps(planner, 8, 0, (0.0, 0.02), (0.0, -0.02), min_step=0.02)
    xs = [0.0, 0.0] + [s.target[0] for s in steps]
    assert min(b - a for a, b in zip(xs, xs[2:])) >= 0.02 - 1e-12
    with pytest.raises(InputError, match="longest forward step"):
        random_footsteps(planner, 1, 0, (0.0, 0.02), (0.0, -0.02), min_step=0.06)
    with pytest.raises(InputError, match="finite"):
        random_footsteps(planner, 1, 0, (0.0, 0.02), (0.0, -0.02), min_step=math.nan)


# --- Ctrl-C -----------------------------------------------------------------------------------
def test_ctrl_c_in_walk_names_the_files_it_wrote_or_says_none(tmp_path, capsys, monkeypatch):
    from drake_manifold.cli import walk

    json_path, html_path = tmp_path / "o.json", tmp_path / "o.html"

    def writes_json_then_stops(args):
        json_path.write_text("{}")
        raise KeyboardInterrupt

    monkeypatch.setattr(walk, "run", writes_json_then_stops)
    argv = ["walk", "--steps", "1", "--json", str(json_path), "--html", str(html_path)]
    code, _, err = _main(argv, capsys)
    assert code == 130 and f"wrote {json_path} (--json)" in err and str(html_path) not in err

    def stops(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(walk, "run", stops)
    json_path.unlink()
    code, _, err = _main(argv, capsys)
    assert code == 130 and "no output file was written" in err and str(html_path) in err
    assert "each file is written whole or not at all" not in err
    with contextlib.suppress(FileNotFoundError):
        json_path.unlink()
