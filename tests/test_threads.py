"""The two-thread chart product: the same bits on one thread and two, and after a fork."""

import multiprocessing
import threading

import numpy as np
import pytest

from drake_manifold.errors import InputError
from drake_manifold.utils import one_blas_thread, threads


def _filler(values: np.ndarray, calls: list | None = None):
    def fill(F, a, b):
        if calls is not None:
            calls.append((a, b, threading.get_ident()))
        F[a:b] = values[a:b]

    return fill


@pytest.fixture
def product():
    rng = np.random.default_rng(0)
    weights = np.asfortranarray(rng.standard_normal((1205, 95)))
    return rng.standard_normal((31, 1205)), weights


@pytest.fixture
def restore_threads():
    before = threads.product_threads()
    yield
    threads.set_product_threads(before)


@pytest.mark.parametrize("rows", [1, 2, 7, 30, 31])
def test_one_and_two_threads_give_the_same_bits(product, rows, restore_threads):
    F, W = product
    out = {}
    with one_blas_thread():
        for count in (1, 2):
            threads.set_product_threads(count)
            out[count] = threads.split_product(_filler(F[:rows]), rows, W)
        whole = F[:rows] @ W
    assert np.array_equal(out[1], out[2])
    # Not promised by BLAS, but true of the kernels here: whole blocks of columns.
    np.testing.assert_allclose(out[2], whole, rtol=0, atol=1e-12 * np.abs(whole).max())


def test_two_threads_fill_half_the_rows_each(product, restore_threads):
    F, W = product
    calls = []
    threads.set_product_threads(2)
    threads.split_product(_filler(F, calls), len(F), W)
    assert sorted((a, b) for a, b, _ in calls) == [(0, 15), (15, 31)]
    assert len({ident for _, _, ident in calls}) == 2


def test_the_column_split_is_a_whole_number_of_blocks(product, restore_threads):
    F, W = product
    threads.set_product_threads(1)
    out = threads.split_product(_filler(F), len(F), W)
    split = threads.COLUMN_BLOCK * round(W.shape[1] / (2 * threads.COLUMN_BLOCK))
    assert split == 48
    assert np.array_equal(out[:, :split], F @ W[:, :split])
    assert np.array_equal(out[:, split:], F @ W[:, split:])


def test_narrow_weights_are_not_split(restore_threads):
    rng = np.random.default_rng(1)
    F, W = rng.standard_normal((6, 40)), rng.standard_normal((40, 5))
    calls = []
    threads.set_product_threads(2)
    out = threads.split_product(_filler(F, calls), 6, W)
    assert [(a, b) for a, b, _ in calls] == [(0, 6)]
    assert np.array_equal(out, F @ W)


def test_thread_count_is_checked():
    with pytest.raises(InputError, match="1 or 2"):
        threads.set_product_threads(3)


def _product_in_child(queue):
    rng = np.random.default_rng(0)
    W = np.asfortranarray(rng.standard_normal((300, 64)))
    F = rng.standard_normal((8, 300))
    queue.put(threads.split_product(_filler(F), 8, W).sum())


@pytest.mark.skipif("fork" not in multiprocessing.get_all_start_methods(), reason="no fork")
def test_a_forked_child_makes_its_own_helper(restore_threads):
    threads.set_product_threads(2)
    rng = np.random.default_rng(0)
    W = np.asfortranarray(rng.standard_normal((300, 64)))
    F = rng.standard_normal((8, 300))
    expected = threads.split_product(_filler(F), 8, W).sum()  # the parent's helper exists
    context = multiprocessing.get_context("fork")
    queue = context.Queue()
    child = context.Process(target=_product_in_child, args=(queue,))
    child.start()
    child.join(timeout=60)
    assert child.exitcode == 0, "the forked child hung or failed on the product"
    assert queue.get(timeout=5) == expected


def test_after_interpreter_shutdown_the_product_runs_on_this_thread(
    product, restore_threads, monkeypatch
):
    class ShutDown:
        def submit(self, *args, **kwargs):
            raise RuntimeError("cannot schedule new futures after interpreter shutdown")

    F, W = product
    threads.set_product_threads(1)
    expected = threads.split_product(_filler(F), len(F), W)
    threads.set_product_threads(2)
    monkeypatch.setattr(threads, "_helper_thread", ShutDown)
    np.testing.assert_array_equal(threads.split_product(_filler(F), len(F), W), expected)
