"""The shipped phase charts are fitted once per user and machine, then read from a cache.

Small charts (4 demo trajectories of each shipped phase, well under a second to fit) stand
in for the shipped ones: the loaders of ``humanoid.shipped`` are patched to return them, and
the cache folder is a temporary one (``DRAKE_MANIFOLD_CACHE``).
"""

from __future__ import annotations

import time
import warnings

import numpy as np
import pytest

from drake_manifold.errors import InputError
from drake_manifold.humanoid import shipped
from drake_manifold.humanoid.planning.phase_chart import PhaseChart, phase_chart
from drake_manifold.humanoid.skills.sensitivities import PhaseSensitivities, demos_fingerprint
from drake_manifold.humanoid.skills.task_space import PHASES
from drake_manifold.io.cache import CACHE_ENV, ENTRIES_KEPT, CacheWarning, cache_folder
from drake_manifold.io.files import load_npz, save_npz


@pytest.fixture(scope="module")
def small_sets():
    """Per phase: 4 of the shipped demo trajectories (spread over the footholds) and their
    shipped sensitivities, fingerprinted as a set of their own."""
    demos = shipped.load_default_demos()
    sens = shipped.load_default_sensitivities(demos)
    out_demos, out_sens = {}, {}
    for kind in PHASES:
        d = demos[kind]
        keep = np.isin(d.trajectory, np.unique(d.trajectory)[::25])
        index = np.flatnonzero(keep)
        out_demos[kind] = d.subset(index)
        s = sens[kind]
        meta = {**s.metadata, "demos_sha256": demos_fingerprint(out_demos[kind])}
        out_sens[kind] = PhaseSensitivities(kind, s.G[index], s.asymmetry[index], meta)
    return out_demos, out_sens


@pytest.fixture
def small_shipped(small_sets, monkeypatch, tmp_path):
    """``shipped_phase_charts`` (uncached in the process) on the small sets, with a
    temporary cache folder; returns the function, the folder and a count of fits."""
    demos, sens = small_sets
    monkeypatch.setattr(shipped, "load_default_demos", lambda: demos)
    monkeypatch.setattr(shipped, "load_default_sensitivities", lambda d=None: sens)
    fits = []

    def counted(kind, *args, **kwargs):
        fits.append(kind)
        return phase_chart(kind, *args, **kwargs)

    monkeypatch.setattr(shipped, "phase_chart", counted)
    folder = tmp_path / "cache"
    monkeypatch.setenv(CACHE_ENV, str(folder))
    return shipped.shipped_phase_charts.__wrapped__, folder, fits


def _goals(chart: PhaseChart) -> np.ndarray:
    """Goals inside the demos' box and beyond it on every axis (task units)."""
    rng = np.random.default_rng(3)
    inside = chart.x_mean_ + rng.uniform(-1.0, 1.0, (6, 4)) * chart.x_scale_
    beyond = chart.x_mean_ + np.diag([2.5, -2.5, 2.5, -2.5]) * chart.x_scale_
    return np.vstack([inside, beyond])


def _answers(chart: PhaseChart) -> list[np.ndarray]:
    """Everything the planners ask of a chart, at :func:`_goals` and at via points that
    share their foothold (the weight shift's separable evaluation)."""
    goals = _goals(chart)
    shared = np.repeat(goals[:1], 5, axis=0)
    shared[:, -1] = np.linspace(chart.x_mean_[-1] - 1.5, chart.x_mean_[-1] + 1.5, 5)
    out = []
    for x in (goals, shared):
        z = chart.chart_coordinates(x)
        poses, tangents, J = chart.poses_and_tangents(x)
        out += [chart.chart_poses(z), *chart.chart_poses(z, jacobian=True)]
        out += [*chart.chart_poses_and_tangents(z), poses.q, poses.task_error, tangents, J]
        out += list(chart.first_step(x))
    return out


def _entries(folder, kind: str) -> list:
    """The cache files of phase ``kind`` in ``folder``, oldest first."""
    stem = shipped.CHART_CACHE_FILES[kind].removesuffix(".npz")
    return sorted(folder.glob(f"{stem}.*.npz"), key=lambda path: path.stat().st_mtime)


def _same_bits(a: list[np.ndarray], b: list[np.ndarray]) -> bool:
    return len(a) == len(b) and all(
        x.shape == y.shape and x.tobytes() == y.tobytes() for x, y in zip(a, b, strict=True)
    )


@pytest.mark.parametrize("kind", PHASES)
def test_a_stored_phase_chart_answers_as_the_fitted_one_bit_for_bit(kind, small_sets, tmp_path):
    """A user stores a fitted chart's arrays in an .npz and reads them back: the chart
    gives the same poses, tangents and corrections to the last bit, inside the demos' box
    and beyond it."""
    demos, sens = small_sets
    fitted = phase_chart(kind, demos[kind], sens[kind], shape=0.1)
    arrays, meta = fitted.fitted_arrays()
    path = save_npz(tmp_path / "chart.npz", "phase_chart", 1, arrays, meta)
    loaded = PhaseChart.from_fitted(*load_npz(path, "phase_chart", 1))
    assert (loaded.separable_ is None) == (fitted.separable_ is None) == (kind == "swing")
    assert _same_bits(_answers(loaded), _answers(fitted))
    assert loaded.describe() == fitted.describe()


def test_a_damaged_stored_chart_is_refused_in_one_line(small_sets):
    demos, sens = small_sets
    arrays, meta = phase_chart("swing", demos["swing"], sens["swing"], shape=0.1).fitted_arrays()
    bad = dict(arrays, tangent_weights=arrays["tangent_weights"][:, :-1])
    with pytest.raises(InputError, match="not a stored phase chart"):
        PhaseChart.from_fitted(bad, meta)
    with pytest.raises(InputError, match="not a stored phase chart"):
        PhaseChart.from_fitted({k: v for k, v in arrays.items() if k != "box_lower"}, meta)
    with pytest.raises(InputError, match="PhaseChart is not fitted"):
        PhaseChart("swing").fitted_arrays()


def test_the_shipped_charts_are_fitted_once_then_read_from_the_cache(small_shipped):
    """The first planner of a user fits the charts and stores them; the next process reads
    them (no fit) and plans the same poses bit for bit."""
    charts_of, folder, fits = small_shipped
    first = charts_of()
    assert sorted(fits) == sorted(PHASES)
    assert all(len(_entries(folder, kind)) == 1 for kind in PHASES)
    assert len(list(folder.iterdir())) == len(PHASES)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        second = charts_of()
    assert sorted(fits) == sorted(PHASES)  # no fit the second time
    for kind in PHASES:
        assert _same_bits(_answers(second[kind]), _answers(first[kind]))


def test_a_cached_chart_of_other_demos_or_versions_is_refitted_beside_it(
    small_shipped, small_sets, monkeypatch
):
    charts_of, folder, fits = small_shipped
    charts_of()
    (old,) = _entries(folder, "swing")
    old_key = load_npz(old, shipped.CHART_CACHE_KIND, 1)[1]["cache_key"]
    # Other sensitivities (the same demos): the swing is refitted, the weight shift is not.
    demos, sens = small_sets
    other = dict(sens)
    s = sens["swing"]
    other["swing"] = PhaseSensitivities("swing", s.G * (1 + 1e-9), s.asymmetry, s.metadata)
    monkeypatch.setattr(shipped, "load_default_sensitivities", lambda d=None: other)
    fits.clear()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a stale entry is no warning
        charts_of()
    assert fits == ["swing"]
    assert old in _entries(folder, "swing")  # kept for the install that made it
    new_keys = {
        load_npz(p, shipped.CHART_CACHE_KIND, 1)[1]["cache_key"] for p in _entries(folder, "swing")
    }
    assert len(new_keys) == 2 and old_key in new_keys
    # Another numpy (the platform's fingerprint): both refitted.
    real = shipped.platform_fingerprint
    monkeypatch.setattr(shipped, "platform_fingerprint", lambda: {**real(), "numpy": "0.0"})
    fits.clear()
    charts_of()
    assert sorted(fits) == sorted(PHASES)


def test_installs_sharing_the_cache_each_keep_their_entry_up_to_a_limit(small_shipped, monkeypatch):
    """Installs with other numpy versions (two virtual environments, say) alternate
    without refitting; beyond :data:`ENTRIES_KEPT` installs the least recently used entry
    goes."""
    charts_of, folder, fits = small_shipped
    real = shipped.platform_fingerprint

    def install(k: int):
        time.sleep(0.02)  # file times tick at a few milliseconds
        monkeypatch.setattr(shipped, "platform_fingerprint", lambda: {**real(), "numpy": f"{k}"})
        fits.clear()
        charts_of()
        return sorted(fits)

    assert install(0) == install(1) == sorted(PHASES)
    assert install(0) == install(1) == []
    for k in range(2, ENTRIES_KEPT + 1):  # install 0 is now the least recently used
        assert install(k) == sorted(PHASES)
    assert all(len(_entries(folder, kind)) == ENTRIES_KEPT for kind in PHASES)
    assert install(1) == []
    assert install(0) == sorted(PHASES)


@pytest.mark.parametrize("damage", ["garbage", "truncated", "foreign", "tampered"])
def test_a_damaged_cache_entry_is_refitted_with_one_warning(small_shipped, damage):
    """A corrupt, truncated, foreign or tampered cache file costs one warning line and a
    fit, never a traceback, and is replaced by a good entry."""
    charts_of, folder, fits = small_shipped
    first = charts_of()
    (path,) = _entries(folder, "weight_shift")
    if damage == "garbage":
        path.write_bytes(b"not an archive")
    elif damage == "truncated":
        path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    elif damage == "foreign":
        save_npz(path, "demo_set", 1, {"q": np.zeros(3)})
    else:
        arrays, meta = load_npz(path, shipped.CHART_CACHE_KIND, 1)
        arrays["box_upper"] = arrays["box_lower"] - 1.0
        save_npz(path, shipped.CHART_CACHE_KIND, 1, arrays, meta)
    fits.clear()
    with pytest.warns(CacheWarning) as caught:
        again = charts_of()
    assert len(caught) == 1 and "\n" not in str(caught[0].message)
    assert fits == ["weight_shift"]
    assert _same_bits(_answers(again["weight_shift"]), _answers(first["weight_shift"]))
    fits.clear()
    charts_of()
    assert fits == []  # the entry was replaced


def test_an_unwritable_cache_folder_leaves_the_charts_in_memory_with_one_warning(
    small_shipped, tmp_path, monkeypatch
):
    charts_of, _, fits = small_shipped
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    monkeypatch.setenv(CACHE_ENV, str(blocker / "cache"))
    with pytest.warns(CacheWarning, match="cannot store the cache entry") as caught:
        charts = charts_of()
    assert len(caught) == 1 and sorted(charts) == sorted(PHASES)
    assert sorted(fits) == sorted(PHASES)


def test_the_cache_can_be_turned_off_and_defaults_to_the_user_cache(
    small_shipped, tmp_path, monkeypatch
):
    charts_of, folder, fits = small_shipped
    monkeypatch.setenv(CACHE_ENV, "OFF")
    assert cache_folder() is None
    charts_of()
    charts_of()
    assert len(fits) == 2 * len(PHASES) and not folder.exists()
    monkeypatch.delenv(CACHE_ENV)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_folder() == tmp_path / "xdg" / "drake-manifold"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache_folder() == tmp_path / "home" / ".cache" / "drake-manifold"
    monkeypatch.setenv(CACHE_ENV, "~/elsewhere")
    assert cache_folder() == tmp_path / "home" / "elsewhere"


@pytest.mark.slow
def test_the_shipped_charts_read_from_the_cache_are_the_fitted_ones(tmp_path, monkeypatch):
    """The real shipped charts (about 10 s a phase to fit): fitted and stored in a fresh
    cache, then read back in place of a fit, they answer the same to the last bit."""
    monkeypatch.setenv(CACHE_ENV, str(tmp_path))
    fitted = shipped.shipped_phase_charts.__wrapped__()
    monkeypatch.setattr(shipped, "phase_chart", None)  # a fit now would fail
    loaded = shipped.shipped_phase_charts.__wrapped__()
    for kind in PHASES:
        assert _same_bits(_answers(loaded[kind]), _answers(fitted[kind]))
