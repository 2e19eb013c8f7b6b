"""BLAS threads on small solves: ``railmc.infer`` of 50 m with railmc's one-thread limit and without it.

Run: ``python benchmarks/blas_threads.py [--repeat 5] [--sizes 1000 2000 4000]``, with BLAS's own
threads (no ``OPENBLAS_NUM_THREADS=1`` or the like in the environment: the script refuses to
run where BLAS has one thread already, as there is nothing to compare).

Least squares runs its solves on one BLAS thread when their matrices are small
(:func:`railmc.resources.blas_threads_for`, :data:`railmc.resources.SMALL_MATRIX_SIZE`); "without"
sets that size to 0 for the run, which leaves BLAS its own threads, as before the limit. The
50 m case (FRA class 4, 3 % noise, the default conjugate-gradient least squares) is timed
with and without, the two interleaved run by run, first on the machine as it is ("quiet"),
then beside a competing numpy process (a subprocess multiplying 1500 x 1500 matrices on
BLAS's own threads, as another user's numpy would). Prints the medians and their ratios
against the limited quiet run of the same invocation, then whether the estimates agree
bitwise: with and without the limit, and with the limit against a process started with
``OPENBLAS_NUM_THREADS=1`` (as Dask's workers are).

``--sizes N ...`` also times the dense least squares' own work at N unknowns, the normal
matrix ``G^T G`` of an (N + 500) x N matrix, its Cholesky factor and its inverse, on one
thread and on BLAS's own, quiet and beside the competing process: what sets
:data:`~railmc.resources.SMALL_MATRIX_SIZE`.
"""
from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _timing import timed

#: The competing process: numpy multiplying large matrices for ever, on BLAS's own threads.
COMPETITOR = ("import numpy as np\n"
              "a = np.random.default_rng(0).random((1500, 1500))\n"
              "while True:\n"
              "    a @ a\n")
#: The same 50 m case in a process of its own, its estimate saved to argv[1].
ONE_THREAD_RUN = ("import sys\nimport numpy as np\nimport railmc\n"
                  "m = railmc.add_noise(railmc.simulate(railmc.fra_profile(50.0, track_class=4, seed=1)), 0.03, "
                  "seed=1)\n"
                  "np.save(sys.argv[1], railmc.infer(m)['inferred_profile'].values)\n")


def blas_threads() -> int:
    from threadpoolctl import threadpool_info

    return max((p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"), default=1)


@contextlib.contextmanager
def competing(busy: bool):
    """A competing numpy process while the block runs (if ``busy``), ended by its own id afterwards."""
    if not busy:
        yield
        return
    process = subprocess.Popen([sys.executable, "-c", COMPETITOR])
    time.sleep(2.0)  # its matrices made, its multiplications running
    try:
        yield
    finally:
        process.kill()
        process.wait()


@contextlib.contextmanager
def limit(on: bool):
    """railmc's one-thread limit on small solves as it is (``on``), or lifted (size 0)."""
    from railmc import resources

    saved = resources.SMALL_MATRIX_SIZE
    resources.SMALL_MATRIX_SIZE = saved if on else 0
    try:
        yield
    finally:
        resources.SMALL_MATRIX_SIZE = saved


def timed_pair(fn, repeat: int) -> dict[bool, float]:
    """Median wall time (s) of ``fn`` with the limit and without, the two interleaved run by run."""
    times: dict[bool, list[float]] = {True: [], False: []}
    for _ in range(repeat):
        for on in (True, False):
            with limit(on):
                t0 = time.perf_counter()
                fn()
                times[on].append(time.perf_counter() - t0)
    return {on: statistics.median(ts) for on, ts in times.items()}


def dense_work(n: int):
    """The dense least squares' BLAS work at ``n`` unknowns: ``G^T G``, its Cholesky factor and its inverse."""
    import scipy.linalg as sla

    G = np.random.default_rng(0).standard_normal((n + 500, n))

    def run():
        factor = sla.cho_factor(G.T @ G + np.eye(n), check_finite=False)
        sla.cho_solve(factor, np.eye(n), check_finite=False)

    return run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--sizes", type=int, nargs="*", default=[],
                        help="also time the dense solve's BLAS work at these unknowns")
    args = parser.parse_args()

    from threadpoolctl import threadpool_limits

    import railmc
    from railmc.resources import SMALL_MATRIX_SIZE

    threads = blas_threads()
    if threads < 2:
        sys.exit("benchmarks/blas_threads.py: error: BLAS has one thread in this process (OPENBLAS_NUM_THREADS or "
                 "the like set?): run it with BLAS's own threads")
    measured = railmc.add_noise(railmc.simulate(railmc.fra_profile(50.0, track_class=4, seed=1)), 0.03, seed=1)
    estimates = {}
    for on in (True, False):  # warm: the kernels loaded, and each one's estimate
        with limit(on):
            estimates[on] = railmc.infer(measured)["inferred_profile"].values
    medians = {}
    for busy in (False, True):
        with competing(busy):
            pair = timed_pair(lambda: railmc.infer(measured), args.repeat)
        medians.update({(busy, on): t for on, t in pair.items()})
    with tempfile.TemporaryDirectory() as tmp:
        saved = Path(tmp) / "one_thread.npy"
        env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
        subprocess.run([sys.executable, "-c", ONE_THREAD_RUN, str(saved)], env=env, check=True)
        worker = np.load(saved)

    base = medians[(False, True)]
    print(f"railmc BLAS threads benchmark: infer of 50 m (FRA class 4, 3 % noise, least squares), BLAS's own "
          f"{threads} threads, one thread up to {SMALL_MATRIX_SIZE} unknowns; medians of {args.repeat}, "
          "ratios against the limited quiet run")
    for busy in (False, True):
        for on in (True, False):
            t = medians[(busy, on)]
            print(f"  {'beside a numpy process' if busy else 'quiet':24s} {'one thread' if on else 'own threads':12s}"
                  f" {t:7.2f} s   {t / base:6.2f}x")
    for name, other in (("without the limit", estimates[False]), ("a one-thread process", worker)):
        same = np.array_equal(estimates[True], other, equal_nan=True)
        difference = float(np.nanmax(np.abs(estimates[True] - other)))
        print(f"  estimate with the limit vs {name:22s} {'bitwise the same' if same else 'differs'}"
              f"{'' if same else f' (by at most {difference:.2g} m)'}")

    if args.sizes:
        print("dense normal matrix, Cholesky factor and inverse (s; ratio own threads / one thread)")
        for n in args.sizes:
            work = dense_work(n)
            work()
            row = []
            for busy in (False, True):
                with competing(busy):
                    own = timed(work, args.repeat)
                    with threadpool_limits(limits=1, user_api="blas"):
                        one = timed(work, args.repeat)
                row.append(f"{'beside numpy' if busy else 'quiet'}: one {one:7.3f} own {own:7.3f} "
                           f"({own / one:5.2f}x)")
            print(f"  n = {n:5d}   " + "   ".join(row))


if __name__ == "__main__":
    main()
