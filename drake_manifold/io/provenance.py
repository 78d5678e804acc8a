"""How busy the machine was: load average, CPUs and a calibration ratio, beside timings.

Planning times and real-time factors depend on how many other processes share the CPUs: on
a busy 2-core machine the same walk plans 2-3x slower than on a quiet one. Every summary
that reports timings (walk JSON, ``drake-manifold bench``) carries :func:`machine_load` so a
reader can tell a slow machine from a slow planner.

The calibration runs one fixed single-threaded numpy workload (``repeats`` LU solves and
matrix products, about 30 ms of CPU) and divides its wall time by the CPU time this thread
got for it: ``calibration_ratio`` is about 1 on a quiet machine and 3 when the process had
a CPU only a third of the time, so that short timings taken around it are typically up to
that many times longer than a quiet machine's. Both times come from the same run, so the
ratio needs no reference machine; ``calibration_wall_s`` compares machines.

The BLAS library and the kernel it chose for this processor are recorded too
(``blas``): the same planner on the same machine ran a KHR-1HV step 4-12 % faster with
OpenBLAS's AVX-512 kernels than with the AVX2 ones that ``OPENBLAS_CORETYPE=Haswell``
forces, so a reader comparing runs needs to know which one ran.

The calibration is a snapshot. A caller that timed a long run also passes that run's wall
and process CPU time (``run=(wall_s, cpu_s)``): ``run_ratio`` = wall / CPU is then the same
measure over the whole run (e.g. a walk's real-time factor would be about ``run_ratio``
times higher on a quiet machine, for a single-threaded run).
"""

from __future__ import annotations

import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from drake_manifold._version import __version__
from drake_manifold.utils.threads import one_blas_thread

__all__ = [
    "BLAS_OVERRIDES",
    "MachineLoad",
    "blas_in_use",
    "format_machine_load",
    "machine_load",
    "software_versions",
]

#: Size of the calibration workload (an LU solve and a matrix product of this order).
CALIBRATION_SIZE = 120


@dataclass(frozen=True)
class MachineLoad:
    """The machine's load when timings were taken.

    Attributes:
        cpus: CPUs this process may run on.
        load_average: 1-, 5- and 15-minute load averages (``os.getloadavg``; None where the
            platform has none). Above ``cpus``, processes wait for a CPU.
        calibration_wall_s: wall time of the calibration workload (s).
        calibration_cpu_s: CPU time this thread spent on it (s).
        calibration_ratio: wall / CPU time (dimensionless, about 1 on a quiet machine).
        repeats: repetitions of the workload.
        run_wall_s, run_cpu_s, run_ratio: the caller's timed run (wall time, this process's
            CPU time, their ratio), or None.
        blas: the BLAS libraries loaded (:func:`blas_in_use`; empty when none is known).
    """

    cpus: int
    load_average: list[float] | None
    calibration_wall_s: float
    calibration_cpu_s: float
    calibration_ratio: float
    repeats: int
    run_wall_s: float | None = None
    run_cpu_s: float | None = None
    run_ratio: float | None = None
    blas: list[dict] = field(default_factory=list)

    def to_dict(self) -> dict:
        return asdict(self)


#: Environment variables that override OpenBLAS's choice of kernel or its cache sizes.
BLAS_OVERRIDES = ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE")


def blas_in_use() -> list[dict]:
    """The BLAS libraries loaded in this process, from threadpoolctl (numpy's and scipy's
    wheels each carry their own OpenBLAS): per library ``for`` (the package whose wheel
    holds it, e.g. ``"numpy"``; its file name where none does), ``library`` (e.g.
    ``"openblas"``), ``version``, ``kernel`` (the processor architecture it chose, e.g.
    ``"SkylakeX"``; None where the library does not say) and ``threads``; the environment's
    overrides of the kernel (:data:`BLAS_OVERRIDES`) are in each entry's ``overrides``."""
    from threadpoolctl import threadpool_info

    overrides = {k: os.environ[k] for k in BLAS_OVERRIDES if k in os.environ}
    out = []
    for info in threadpool_info():
        if info.get("user_api") != "blas":
            continue
        path = Path(str(info.get("filepath", "")))
        owner = (
            path.parent.name.removesuffix(".libs")
            if path.parent.name.endswith(".libs")
            else path.name
        )
        out.append(
            {
                "for": owner,
                "library": str(info.get("internal_api")),
                "version": None if info.get("version") is None else str(info["version"]),
                "kernel": None if info.get("architecture") is None else str(info["architecture"]),
                "threads": int(info.get("num_threads", 1)),
                "overrides": dict(overrides),
            }
        )
    return out


def _cpu_count() -> int:
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def _workload(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.solve(a, b @ b.T).sum())


def machine_load(repeats: int = 40, run: tuple[float, float] | None = None) -> MachineLoad:
    """Measure the load average, the CPUs and the calibration ratio (about 30 ms on a quiet
    machine; BLAS limited to one thread when ``threadpoolctl`` is installed).

    ``run``: ``(wall_s, cpu_s)`` of the caller's timed run (``time.perf_counter`` and
    ``time.process_time`` differences), recorded with their ratio."""
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    rng = np.random.default_rng(0)
    n = CALIBRATION_SIZE
    a = rng.standard_normal((n, n)) + n * np.eye(n)
    b = rng.standard_normal((n, n))
    with one_blas_thread():
        _workload(a, b)  # warm-up (allocation, BLAS dispatch)
        wall0, cpu0 = time.perf_counter(), time.thread_time()
        for _ in range(repeats):
            _workload(a, b)
        wall, cpu = time.perf_counter() - wall0, time.thread_time() - cpu0
    try:
        load = [round(float(v), 2) for v in os.getloadavg()]
    except (AttributeError, OSError):  # pragma: no cover - not on Windows
        load = None
    run_wall, run_cpu = (None, None) if run is None else (float(run[0]), float(run[1]))
    return MachineLoad(
        run_wall_s=run_wall,
        run_cpu_s=run_cpu,
        run_ratio=run_wall / run_cpu if run_cpu else None,
        cpus=_cpu_count(),
        load_average=load,
        calibration_wall_s=float(wall),
        calibration_cpu_s=float(cpu),
        calibration_ratio=float(max(wall / cpu, 1.0)) if cpu > 0 else 1.0,
        repeats=int(repeats),
        blas=blas_in_use(),
    )


def format_machine_load(load: MachineLoad | dict) -> str:
    """One line for a terminal: CPUs, load averages and the calibration ratio."""
    data = load.to_dict() if isinstance(load, MachineLoad) else load
    averages = data.get("load_average")
    shown = "n/a" if averages is None else " / ".join(f"{v:.2f}" for v in averages)
    line = (
        f"machine: {data['cpus']} CPUs, load average {shown} (1/5/15 min), calibration ratio "
        f"{data['calibration_ratio']:.2f} (wall / CPU time of a fixed workload; 1 = quiet)"
    )
    if data.get("run_ratio") is not None:
        line += f", whole run {data['run_ratio']:.2f}"
    libraries = data.get("blas") or []
    if libraries:
        line += "; BLAS " + ", ".join(
            f"{b['for']}: {b['library']} {b.get('version') or ''}".rstrip()
            + (f" {b['kernel']}" if b.get("kernel") else "")
            for b in libraries
        )
        overrides = libraries[0].get("overrides") or {}
        line += "".join(f", {k}={v}" for k, v in overrides.items())
    return line


def software_versions() -> dict[str, str]:
    """The versions a report was made with: ``python``, ``drake`` (the PyPI wheel's, or
    pydrake's own for a source build) and ``drake_manifold``."""
    import platform
    from importlib.metadata import PackageNotFoundError, version

    try:
        drake = version("drake")
    except PackageNotFoundError:
        try:
            import pydrake

            drake = getattr(pydrake, "__version__", "unknown")
        except ImportError:
            drake = "unknown"
    return {"python": platform.python_version(), "drake": drake, "drake_manifold": __version__}
