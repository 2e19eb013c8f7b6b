"""This machine's limits: the memory checked before a job allocates what it cannot hold, and BLAS threads.

Small dense and banded solves run on one BLAS thread (:func:`blas_threads_for`): OpenBLAS's
threads on a matrix of a few hundred or thousand rows cost more in hand-overs than they
save, and when another process also computes (another numpy user, a study's workers) they
wait on each other at every call. Measured (``benchmarks/blas_threads.py``, 2 cores shared
with other jobs, medians of 5): ``railmc.infer`` of 50 m by least squares took 0.85 s on one
thread and 6.2 s on numpy's default two, 2.5 s against 8.9 s with another numpy process
running beside it; nearly all of the difference was its banded Cholesky factorisations
(``scipy.linalg.cholesky_banded``, up to 1800 unknowns and 240 lags), 0.3 s each on two
threads against 6 ms on one.
"""
from __future__ import annotations

import contextlib
from collections.abc import Iterator

__all__ = ["MEMORY_SHARE", "SMALL_MATRIX_SIZE", "check_memory", "blas_threads_for"]

#: Share of the available memory a job may plan to use.
MEMORY_SHARE = 0.8
#: Rows (unknowns) up to which a solve's matrices are small: :func:`blas_threads_for` runs them on one BLAS thread.
#: Measured on 2 cores shared with other jobs (``benchmarks/blas_threads.py --sizes``, medians of 5), a dense
#: normal matrix's product, Cholesky factor and inverse (the dense least squares' work) took 2.2, 3.2 and 1.5
#: times as long on two threads as on one at 1000, 2000 and 4000 unknowns, and 3.3, 1.4 and 0.85 times with
#: another numpy process beside it (an earlier run: 6.8, 1.7, 1.4 and 3.1, 1.0, 1.1): the threads' hand-overs
#: shrink against the cubic work as the matrix grows, break even about 4000, and beyond it BLAS keeps its own
#: threads. Every default conjugate-gradient solve lies below it (its largest matrices:
#: ``LSParams.dense_unknowns`` = 2000 and ``search_unknowns`` = 1800). 0 leaves BLAS its own threads everywhere.
SMALL_MATRIX_SIZE = 4000


def check_memory(n_bytes: float, what: str) -> None:
    """Refuse (ValueError) a job whose estimated memory exceeds what this machine has free.

    Parameters
    ----------
    n_bytes : float
        The job's estimated peak memory (bytes).
    what : str
        The job, as the message names it.
    """
    import psutil

    available = psutil.virtual_memory().available
    if n_bytes > MEMORY_SHARE * available:
        raise ValueError(f"{what} would need about {n_bytes / 2**30:.3g} GiB, more than this machine has free "
                         f"({available / 2**30:.3g} GiB)")


@contextlib.contextmanager
def blas_threads_for(size: int) -> Iterator[None]:
    """Run the block on one BLAS thread if its largest matrix has at most :data:`SMALL_MATRIX_SIZE` rows.

    As scikit-learn does, by :func:`threadpoolctl.threadpool_limits` (``limits=1``,
    ``user_api="blas"``), which restores the threads on leaving; a larger matrix keeps
    BLAS's own threads. One thread gives the results a study's workers give (Dask's worker
    processes start with ``OPENBLAS_NUM_THREADS=1``), bitwise: BLAS's threads split its
    sums differently and move the last bits (1e-11 m in a 50 m estimate).

    The limit is the process's: threads of one process that solve side by side share it,
    and the first to leave restores BLAS's threads for all (their speed changes, not
    their validity).

    Parameters
    ----------
    size : int
        The rows (unknowns) of the largest matrix the block factors or multiplies.
    """
    if SMALL_MATRIX_SIZE <= 0 or size > SMALL_MATRIX_SIZE:
        yield
        return
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        yield
