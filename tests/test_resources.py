"""The machine's limits: BLAS threads for small solves."""
import numpy as np
from threadpoolctl import threadpool_info, threadpool_limits

from railmc import resources
from railmc.resources import SMALL_MATRIX_SIZE, blas_threads_for


def blas_threads() -> set[int]:
    return {p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"}


def test_small_matrices_run_on_one_blas_thread_and_the_threads_come_back():
    np.ones(1) @ np.ones(1)  # numpy's BLAS loaded
    with threadpool_limits(limits=2, user_api="blas"):
        assert blas_threads() == {2}
        with blas_threads_for(SMALL_MATRIX_SIZE):
            assert blas_threads() == {1}
        assert blas_threads() == {2}
        with blas_threads_for(SMALL_MATRIX_SIZE + 1):  # a large matrix keeps BLAS's own threads
            assert blas_threads() == {2}


def test_a_size_of_zero_leaves_blas_its_threads(monkeypatch):
    monkeypatch.setattr(resources, "SMALL_MATRIX_SIZE", 0)
    with threadpool_limits(limits=2, user_api="blas"), blas_threads_for(10):
        assert blas_threads() == {2}
