"""What the package ships for the KHR-1HV, and the loaders for it: the demo sets, the learnt
manifolds, the optimiser's sensitivities at the demos and the phase charts fitted on them
(package ``drake_manifold.data``, left stance; right-stance steps use the mirror). The
fitted charts are kept in the user's cache folder (:mod:`drake_manifold.io.cache`).

Every module that needs shipped data reads it here; nothing here plans or simulates.
"""

from __future__ import annotations

import hashlib
import os
import uuid
import warnings
from functools import cache
from importlib import resources
from pathlib import Path

import numpy as np

from drake_manifold.errors import DataFileError, InputError
from drake_manifold.humanoid.planning.phase_chart import (
    PhaseChart,
    phase_chart,
    shipped_chart_parameters,
)
from drake_manifold.humanoid.skills.sensitivities import (
    PhaseSensitivities,
    demos_fingerprint,
    load_sensitivities,
    phase_sensitivities,
)
from drake_manifold.humanoid.skills.task_space import PHASES
from drake_manifold.io.cache import (
    CacheWarning,
    cache_key,
    platform_fingerprint,
    read_cached,
    write_cached,
)
from drake_manifold.io.files import verify_file_set, write_file_set
from drake_manifold.planning.manifold import SkillManifold
from drake_manifold.skills.demos import DemoSet

__all__ = [
    "CHART_CACHE_FILES",
    "CHART_CACHE_KIND",
    "CHART_CACHE_VERSION",
    "DEFAULT_DEMO_FILES",
    "DEFAULT_MODEL_FILES",
    "DEFAULT_SENSITIVITY_FILES",
    "SENSITIVITIES_MANIFEST",
    "chart_cache_key",
    "load_default_demos",
    "load_default_manifolds",
    "load_default_sensitivities",
    "load_sensitivity_folder",
    "shipped_phase_charts",
    "write_sensitivities",
]

#: The shipped demo sets (package ``drake_manifold.data``), left stance.
DEFAULT_DEMO_FILES = {
    "swing": "khr1hv_swing_demos.npz",
    "weight_shift": "khr1hv_weight_shift_demos.npz",
}
#: The shipped default models (package ``drake_manifold.data``).
DEFAULT_MODEL_FILES = {
    "swing": "khr1hv_swing_manifold.npz",
    "weight_shift": "khr1hv_weight_shift_manifold.npz",
}
#: The shipped files (package ``drake_manifold.data``), one per phase, left stance.
DEFAULT_SENSITIVITY_FILES = {
    "swing": "khr1hv_swing_sensitivities.npz",
    "weight_shift": "khr1hv_weight_shift_sensitivities.npz",
}
#: The manifest :func:`write_sensitivities` writes last into its folder.
SENSITIVITIES_MANIFEST = "sensitivities_manifest.json"
#: The cache entries of :func:`shipped_phase_charts`, one per phase, in the user's cache
#: folder (:func:`~drake_manifold.io.cache.cache_folder`).
CHART_CACHE_FILES = {kind: f"khr1hv_{kind}_phase_chart.npz" for kind in PHASES}
#: The kind and format version of a cached phase chart (:meth:`PhaseChart.fitted_arrays`).
CHART_CACHE_KIND = "phase_chart_cache"
CHART_CACHE_VERSION = 1


def load_default_demos() -> dict[str, DemoSet]:
    """The demo sets shipped with the package (those the default models were learnt from)."""
    data = resources.files("drake_manifold.data")
    out = {}
    for kind, name in DEFAULT_DEMO_FILES.items():
        with resources.as_file(data / name) as path:
            out[kind] = DemoSet.load(path)
    return out


def load_default_manifolds() -> dict[str, SkillManifold]:
    """The shipped learnt manifolds ``{"swing": ..., "weight_shift": ...}`` (left stance)."""
    data = resources.files("drake_manifold.data")
    out = {}
    for kind, name in DEFAULT_MODEL_FILES.items():
        with resources.as_file(data / name) as path:
            out[kind] = SkillManifold.load(path, f"{kind}_left_stance")
    return out


def load_default_sensitivities(
    demos: dict[str, DemoSet] | None = None,
) -> dict[str, PhaseSensitivities]:
    """The shipped sensitivities ``{"swing": ..., "weight_shift": ...}``, checked against the
    shipped demos (or ``demos``)."""
    if demos is None:
        demos = load_default_demos()
    data = resources.files("drake_manifold.data")
    out = {}
    for kind, name in DEFAULT_SENSITIVITY_FILES.items():
        with resources.as_file(data / name) as path:
            out[kind] = load_sensitivities(path, kind, demos[kind])
    return out


@cache
def shipped_phase_charts() -> dict[str, PhaseChart]:
    """The charts of both phases on the shipped demos and sensitivities, at
    :func:`shipped_chart_parameters` (read-only once made, so shared within a process).

    Each is read from the user's cache (:data:`CHART_CACHE_FILES` in
    :func:`~drake_manifold.io.cache.cache_folder`; ``DRAKE_MANIFOLD_CACHE=off`` disables
    it) when an entry there was stored under the same key (:func:`chart_cache_key`), else
    fitted (about 10 s a phase) and stored: a loaded chart gives the fitted chart's poses
    bit for bit. A damaged entry is refitted and overwritten, an unwritable folder leaves
    the charts in memory (one :class:`~drake_manifold.io.cache.CacheWarning` each)."""
    demos = load_default_demos()
    sensitivities = load_default_sensitivities(demos)
    charts, store = {}, True
    for kind in PHASES:
        key = chart_cache_key(kind, demos[kind], sensitivities[kind])
        charts[kind] = _cached_chart(kind, key)
        if charts[kind] is None:
            charts[kind] = phase_chart(
                kind, demos[kind], sensitivities[kind], **shipped_chart_parameters(kind)
            )
            # One warning for an unwritable folder, not one per phase.
            store = store and _store_chart(kind, key, charts[kind])
    return charts


def chart_cache_key(kind: str, demos: DemoSet, sensitivities: PhaseSensitivities) -> str:
    """The key a cached shipped chart of phase ``kind`` is stored under: the SHA-256 of
    what its fit depends on, the demos' and sensitivities' contents (SHA-256 each), the
    shape parameter, the chart's settings (:meth:`PhaseChart.settings`), the cache's format
    version and the platform (:func:`~drake_manifold.io.cache.platform_fingerprint`:
    package, numpy and scipy versions, CPU)."""
    G = np.ascontiguousarray(sensitivities.G, dtype=np.float64)
    parameters = shipped_chart_parameters(kind)
    settings = PhaseChart(kind, random_state=0, **parameters).settings()
    return cache_key(
        {
            "demos_sha256": demos_fingerprint(demos),
            "sensitivities_sha256": hashlib.sha256(G.tobytes()).hexdigest(),
            "sensitivities_shape": list(G.shape),
            "shape": parameters["shape"],
            "settings": settings,
            "format_version": CHART_CACHE_VERSION,
            "platform": platform_fingerprint(),
        }
    )


def _cached_chart(kind: str, key: str) -> PhaseChart | None:
    """The cached chart of ``kind`` stored under ``key``, or ``None`` (none, stale or
    damaged: then one warning)."""
    entry = read_cached(CHART_CACHE_FILES[kind], CHART_CACHE_KIND, CHART_CACHE_VERSION, key)
    if entry is None:
        return None
    arrays, meta = entry
    try:
        return PhaseChart.from_fitted(arrays, meta, source=CHART_CACHE_FILES[kind])
    except InputError as exc:
        warnings.warn(
            CacheWarning(f"ignoring a cached phase chart: {exc}; fitting it again"), stacklevel=3
        )
        return None


def _store_chart(kind: str, key: str, chart: PhaseChart) -> bool:
    """Store ``chart`` under ``key``; whether the cache took it (or is off)."""
    arrays, meta = chart.fitted_arrays()
    name = CHART_CACHE_FILES[kind]
    return write_cached(name, CHART_CACHE_KIND, CHART_CACHE_VERSION, key, arrays, meta) is not None


def write_sensitivities(
    out_dir: str | os.PathLike,
    demos: dict[str, DemoSet] | None = None,
    show_progress: bool = True,
) -> dict:
    """Compute both phases' sensitivities at ``demos`` (default: the shipped demos) and
    write :data:`DEFAULT_SENSITIVITY_FILES` to ``out_dir`` as one set (manifest
    :data:`SENSITIVITIES_MANIFEST` last). Copy the two ``.npz`` to ``drake_manifold/data``
    to ship them. Returns the paths and each phase's checks and solver statistics."""
    if demos is None:
        demos = load_default_demos()
    computed = {
        kind: phase_sensitivities(kind, demos[kind], show_progress=show_progress) for kind in PHASES
    }
    writers = {DEFAULT_SENSITIVITY_FILES[k]: computed[k].save for k in PHASES}
    paths = write_file_set(
        out_dir, writers, SENSITIVITIES_MANIFEST, uuid.uuid4().hex, "humanoid demo sensitivities"
    )
    return {
        "files": {k: str(paths[DEFAULT_SENSITIVITY_FILES[k]]) for k in PHASES},
        **{
            k: {
                "checks": computed[k].metadata["checks"],
                "solver_statistics": computed[k].metadata["solver_statistics"],
            }
            for k in PHASES
        },
    }


def load_sensitivity_folder(
    folder: str | os.PathLike, demos: dict[str, DemoSet]
) -> dict[str, PhaseSensitivities]:
    """Both phases' files of a folder written by :func:`write_sensitivities`, checked
    against its manifest and against ``demos``."""
    folder = Path(folder)
    if not folder.is_dir():
        raise DataFileError(f"{folder}: no such sensitivity folder")
    names = [DEFAULT_SENSITIVITY_FILES[k] for k in PHASES]
    verify_file_set(folder, SENSITIVITIES_MANIFEST, names)
    return {
        k: load_sensitivities(folder / DEFAULT_SENSITIVITY_FILES[k], k, demos[k]) for k in PHASES
    }
