"""The one numba entry point of the package (no Drake): compiled kernels equal to their
Python, one per function and flags, a per-process compile where no cache is writable, and
plain Python (or ``None``) without numba."""

import numpy as np
import pytest

from drake_manifold.utils import kernels
from drake_manifold.utils.kernels import (
    compile_if_available,
    kernel_module,
    numba_available,
    numba_kernel,
)


def _weighted_sum(x, w):
    total = 0.0
    for i in range(x.shape[0]):
        total += x[i] * w[i]
    return total


class _FakeNjit:
    """Records the options it is called with; refuses ``cache=True`` like numba does
    where no cache location is writable."""

    def __init__(self, refuse_cache: bool):
        self.refuse_cache, self.calls = refuse_cache, []

    def __call__(self, **options):
        self.calls.append(options)
        if options.get("cache") and self.refuse_cache:
            raise RuntimeError("cannot cache function: no locator available")
        return lambda function: ("compiled", function, options)


@pytest.fixture
def fake_numba(monkeypatch):
    def install(refuse_cache: bool = False) -> _FakeNjit:
        fake = _FakeNjit(refuse_cache)
        monkeypatch.setattr(kernels, "_njit", lambda: fake)
        numba_kernel.cache_clear()
        return fake

    yield install
    numba_kernel.cache_clear()


def test_a_kernel_computes_what_its_python_does():
    pytest.importorskip("numba")
    x, w = np.linspace(0.0, 1.0, 7), np.arange(7.0)
    compiled = numba_kernel(_weighted_sum)
    assert numba_available() and compiled is not _weighted_sum
    assert compiled(x, w) == pytest.approx(_weighted_sum(x, w), rel=1e-15)


def test_one_kernel_per_function_and_flags(fake_numba):
    fake = fake_numba()
    plain = numba_kernel(_weighted_sum)
    assert numba_kernel(_weighted_sum) is plain  # made once
    fast = numba_kernel(_weighted_sum, fastmath=frozenset({"reassoc"}))
    assert fast is not plain and fast[2]["fastmath"] == {"reassoc"}
    assert [c.get("cache") for c in fake.calls] == [True, True]
    assert all(c["nogil"] for c in fake.calls)


def test_without_a_writable_cache_the_kernel_is_compiled_per_process(fake_numba):
    fake = fake_numba(refuse_cache=True)
    compiled = numba_kernel(_weighted_sum)
    assert compiled[0] == "compiled" and "cache" not in compiled[2]
    assert [c.get("cache") for c in fake.calls] == [True, None]


def test_without_numba_callers_get_none_or_the_python(monkeypatch):
    monkeypatch.setattr(kernels, "_njit", lambda: None)
    numba_kernel.cache_clear()
    try:
        assert not numba_available()
        assert numba_kernel(_weighted_sum) is None
        assert compile_if_available(_weighted_sum) is _weighted_sum
        kernel_module.cache_clear()
        assert kernel_module("drake_manifold.planning._geodesic_kernel") is None
    finally:
        numba_kernel.cache_clear()
        kernel_module.cache_clear()


def test_a_kernel_module_is_loaded_once_with_numba():
    pytest.importorskip("numba")
    kernel_module.cache_clear()
    module = kernel_module("drake_manifold.planning._geodesic_kernel")
    assert module is not None and hasattr(module, "linearise")
    assert kernel_module("drake_manifold.planning._geodesic_kernel") is module
