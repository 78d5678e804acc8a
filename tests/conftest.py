import gc
import os
import shutil
import subprocess
from pathlib import Path

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("DRAKE_MANIFOLD_NO_PROGRESS", "1")

ROOT = Path(__file__).resolve().parents[1]
#: The default run's marker expression (pyproject.toml's addopts).
DEFAULT_MARKERS = "not slow and not benchmark"


def pytest_configure(config) -> None:
    """In an xdist controller, import the package before any worker reports: the controller
    re-creates each warning a worker records by importing its category's module, from one
    thread per worker, and two first imports of the package at once can each meet the other's
    half-initialised modules ("cannot import name ... from partially initialized module").
    A run in one process, and a worker, skip it."""
    if hasattr(config, "workerinput") or not config.getoption("numprocesses", None):
        return
    import drake_manifold  # noqa: F401


def pytest_xdist_auto_num_workers(config) -> int:
    """Worker processes of ``-n auto`` (the default options): two for the default run on a
    machine with two or more usable cores, none (one process) for a run that selects other
    markers: the slow and benchmark tests time what they measure, and a second worker would
    take the core their planners and campaigns use."""
    if config.getoption("markexpr") != DEFAULT_MARKERS:
        return 0
    # drake_manifold.utils.threads.usable_cores counts the same, but importing it here
    # would load Drake in the controller process (about a second) for three lines.
    affinity = getattr(os, "sched_getaffinity", None)  # not on macOS and Windows
    cores = len(affinity(0)) if affinity is not None else os.cpu_count() or 1
    return 2 if cores > 1 else 0


def work_tree_status() -> str | None:
    """``git status --porcelain --untracked-files=all`` of the repository (None without git
    or outside a checkout): what a command left behind shows up here."""
    if shutil.which("git") is None:
        return None
    result = subprocess.run(
        ["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=all"],
        capture_output=True,
        text=True,
    )
    return result.stdout if result.returncode == 0 else None


@pytest.fixture(autouse=True, scope="module")
def _collect_garbage_on_the_main_thread():
    """Collects a test file's garbage when it ends, on the main thread. Drake objects a test
    left in reference cycles (a Meshcat and the diagram that holds it) must be destroyed on
    the thread that made them; left to a later collection they may be freed on a Dask
    cluster's event-loop thread, which aborted a worker process."""
    yield
    gc.collect()


@pytest.fixture
def unchanged_work_tree():
    """Fails the test when it changed the work tree: a file written into the repository,
    tracked or not (ignored files aside)."""
    before = work_tree_status()
    yield
    after = work_tree_status()
    assert after == before, f"the work tree changed:\n{after}"
