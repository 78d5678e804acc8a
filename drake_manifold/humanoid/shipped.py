"""What the package ships for the KHR-1HV, and the loaders for it: the demo sets, the learnt
manifolds, the optimiser's sensitivities at the demos and the phase charts fitted on them
(package ``drake_manifold.data``, left stance; right-stance steps use the mirror).

Every module that needs shipped data reads it here; nothing here plans or simulates.
"""

from __future__ import annotations

import os
import uuid
from functools import cache
from importlib import resources
from pathlib import Path

from drake_manifold.errors import DataFileError
from drake_manifold.humanoid.planning.phase_chart import SHIPPED_SHAPES, PhaseChart, phase_chart
from drake_manifold.humanoid.skills.sensitivities import (
    PhaseSensitivities,
    load_sensitivities,
    phase_sensitivities,
)
from drake_manifold.humanoid.skills.task_space import PHASES
from drake_manifold.io.files import verify_file_set, write_file_set
from drake_manifold.planning.manifold import SkillManifold
from drake_manifold.skills.demos import DemoSet

__all__ = [
    "DEFAULT_DEMO_FILES",
    "DEFAULT_MODEL_FILES",
    "DEFAULT_SENSITIVITY_FILES",
    "SENSITIVITIES_MANIFEST",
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
    :data:`SHIPPED_SHAPES` (fitted once per process; read-only once fitted, so shared)."""
    demos = load_default_demos()
    sensitivities = load_default_sensitivities(demos)
    return {
        kind: phase_chart(kind, demos[kind], sensitivities[kind], shape=SHIPPED_SHAPES[kind])
        for kind in PHASES
    }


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
