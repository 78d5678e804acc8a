"""Shared utilities of every stage: parameter validation, parallel jobs, progress bars, BLAS
threads and the two-thread chart product, optional numba kernels, callbacks that Drake
systems hand to C++, and how a script of ``tools/`` ends on an error."""

from drake_manifold.utils.callbacks import (
    weak_method,
)
from drake_manifold.utils.kernels import (
    compile_if_available,
    kernel_module,
    numba_available,
    numba_kernel,
)
from drake_manifold.utils.parallel import (
    cached,
    run_jobs,
)
from drake_manifold.utils.progress import (
    progress,
)
from drake_manifold.utils.threads import (
    one_blas_thread,
    product_threads,
    set_product_threads,
    split_product,
)
from drake_manifold.utils.tools import run_tool
from drake_manifold.utils.validation import (
    MAX_RESULT_BYTES,
    check_dask_address,
    check_distinct_files,
    check_output_dir,
    check_output_file,
    check_result_size,
    check_seed,
    check_workers,
    non_negative_int,
    positive_int,
    skill_file,
)

__all__ = [
    "MAX_RESULT_BYTES",
    "cached",
    "check_dask_address",
    "check_distinct_files",
    "check_output_dir",
    "check_output_file",
    "check_result_size",
    "check_seed",
    "check_workers",
    "compile_if_available",
    "kernel_module",
    "non_negative_int",
    "numba_available",
    "numba_kernel",
    "one_blas_thread",
    "positive_int",
    "product_threads",
    "progress",
    "run_jobs",
    "run_tool",
    "set_product_threads",
    "skill_file",
    "split_product",
    "weak_method",
]
