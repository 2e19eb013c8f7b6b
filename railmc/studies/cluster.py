"""The Dask side of studies: the client, the worker set-up and the chunked map.

The runner and the sensitivity analysis share these. A study runs on a
:class:`distributed.LocalCluster` of this machine by default (worker processes, one thread
each, so that Numba and BLAS do not compete) or on an existing scheduler. Work is split
into parts, the data every part needs is scattered once, the same function runs on every
part, and the results come back as they finish, tagged with their part.

Kept free of railmc's heavy imports: the plugin must set ``NUMBA_CACHE_DIR`` before any
kernel module is imported on the worker, since Numba fixes a function's cache location
when the function is decorated.
"""
from __future__ import annotations

import contextlib
import logging
import os
import signal
import socket
import sys
import tempfile
import threading
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import TypeVar

from distributed.diagnostics.plugin import WorkerPlugin

from .progress import Progress

__all__ = ["CONNECT_TIMEOUT", "MAX_LOCAL_WORKERS", "check_workers", "local_workers", "client_for",
           "TORNADO_CALLBACK_LOGGER", "InterruptedSyncFilter", "scatter", "map_parts", "RailmcWorkerPlugin",
           "worker_cache_dir", "warm_up"]

#: Most worker processes of the local cluster by default (one per core up to this).
MAX_LOCAL_WORKERS = 8
#: Seconds to wait for an existing scheduler before giving up.
CONNECT_TIMEOUT = 10.0

T = TypeVar("T")


def check_workers(workers) -> int | None:
    """The number of local worker processes: None (one per core, up to 8) or an int >= 1."""
    if workers is None:
        return None
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    return workers


def local_workers(workers: int | None = None) -> int:
    """The worker processes of the local cluster: ``workers``, or one per core up to :data:`MAX_LOCAL_WORKERS`."""
    return workers or min(os.cpu_count() or 1, MAX_LOCAL_WORKERS)


@contextlib.contextmanager
def client_for(client=None, scheduler: str | None = None, workers: int | None = None,
               connect_timeout: float = CONNECT_TIMEOUT):
    """The Dask client to use: the given one, one connected to a scheduler, or a local cluster.

    An unreachable scheduler raises :class:`ConnectionError` naming its address after
    ``connect_timeout`` seconds. The cluster is set up with :class:`RailmcWorkerPlugin`. A
    KeyboardInterrupt in the block leaves no traceback of distributed's on stderr: the
    :class:`InterruptedSyncFilter` is put on tornado's callback logger first.
    """
    from distributed import Client, LocalCluster

    n = check_workers(workers)
    _drop_interrupted_sync_tracebacks()
    if client is not None:
        client.register_plugin(RailmcWorkerPlugin())
        yield client
        return
    if scheduler:
        try:
            c = Client(scheduler, timeout=connect_timeout)
        except (OSError, TimeoutError, ValueError) as exc:
            raise ConnectionError(f"cannot reach the Dask scheduler at {scheduler} within {connect_timeout:g} s "
                                  f"({type(exc).__name__})") from None
        with c:
            c.register_plugin(RailmcWorkerPlugin())
            yield c
        return
    n = local_workers(n)
    with _workers_ignore_ctrl_c():
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                               silence_logs=logging.ERROR)
    with cluster, Client(cluster) as c:
        c.register_plugin(RailmcWorkerPlugin())
        yield c


#: The logger of tornado's event loop, which logs an exception raised by a callback (``IOLoop._run_callback``).
TORNADO_CALLBACK_LOGGER = "tornado.application"


class InterruptedSyncFilter(logging.Filter):
    """Drops the traceback that distributed's ``sync`` leaves when interrupted before its coroutine has started.

    ``distributed.utils.sync`` waits in this thread for a coroutine on the client's event loop;
    a KeyboardInterrupt in that wait puts a ``cancel`` of the coroutine's future on the loop.
    When the interrupt comes before the loop has started the coroutine, ``cancel`` reads a
    variable not yet bound and fails with a NameError, which tornado logs on
    :data:`TORNADO_CALLBACK_LOGGER` ("Exception in callback", with its traceback): on the
    command line a screen of traceback under the one line of the interruption. There was
    nothing to cancel, so the record says nothing; this filter drops it, and only it (a
    NameError raised in a function ``cancel`` of ``distributed/utils.py``).
    """

    def filter(self, record: logging.LogRecord) -> bool:
        exc = record.exc_info[1] if record.exc_info else None
        if not isinstance(exc, NameError):
            return True
        tb = exc.__traceback__
        while tb is not None and tb.tb_next is not None:
            tb = tb.tb_next
        if tb is None:
            return True
        code = tb.tb_frame.f_code
        return not (code.co_name == "cancel" and Path(code.co_filename).parts[-2:] == ("distributed", "utils.py"))


_SYNC_FILTER = InterruptedSyncFilter()


def _drop_interrupted_sync_tracebacks() -> None:
    """Put :class:`InterruptedSyncFilter` on tornado's callback logger (once), for the rest of the process.

    Before any interrupt, not when one comes: the loop runs in its own thread and may run sync's
    ``cancel`` before this thread has unwound the interrupt to an ``except``, and for a client
    given, after the block. The record dropped comes of an interrupt alone and tells nothing.
    """
    logger = logging.getLogger(TORNADO_CALLBACK_LOGGER)
    if _SYNC_FILTER not in logger.filters:
        logger.addFilter(_SYNC_FILTER)


@contextlib.contextmanager
def _workers_ignore_ctrl_c():
    """Start worker processes with SIGINT ignored (they inherit it), so that Ctrl-C reaches only this process.

    A terminal sends SIGINT to its whole process group; the workers would die printing
    tracebacks while this process is still writing. Here the interrupt stops the run and
    the cluster's shutdown ends the workers.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def scatter(client, *data):
    """Send each object once to every worker; returns one future per object."""
    return client.scatter(list(data), broadcast=True)


def map_parts(client, fn: Callable[..., T], shared: Sequence, parts: Sequence, *, key: str | None = None,
              progress: Progress | None = None) -> Iterator[tuple[int, T | BaseException]]:
    """Run ``fn(*shared, part)`` for every part on the cluster; yield ``(index, result)`` as they finish.

    ``shared`` holds scattered futures (see :func:`scatter`) or small objects; a part that
    raises on its worker yields the exception as its result, so one bad part does not stop
    the others (and counts as failed for ``progress(done, failed, total)``, a
    :data:`~railmc.studies.progress.Progress`). ``key`` names the tasks on the dashboard.
    """
    from distributed import as_completed

    futures = {client.submit(fn, *shared, part, pure=False, retries=0,
                             key=f"{key}-{k}" if key else None): k for k, part in enumerate(parts)}
    failed = 0
    for done, fut in enumerate(as_completed(futures), 1):
        try:
            result = fut.result()
        except Exception as exc:  # the worker itself failed (e.g. it died): hand the error back
            result = exc
        failed += isinstance(result, BaseException)
        if progress is not None:
            progress(done, failed, len(futures))
        yield futures[fut], result
        fut.release()


def worker_cache_dir(name) -> Path:
    """A persistent Numba cache directory for one worker of this host (reused across runs)."""
    safe = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in str(name))
    return Path(tempfile.gettempdir()) / "railmc-numba" / f"{socket.gethostname()}-{safe}"


def warm_up() -> None:
    """Load (or compile) every Numba kernel with a tiny run."""
    import numpy as np

    from ..model.irregularity import fra_profile
    from ..params import SimulationParams
    from ..simulation import simulate

    fra_profile(2.0, seed=0)
    simulate(np.zeros(3), spacing=0.5, sim=SimulationParams(speed=10.0), duration=0.01)


class RailmcWorkerPlugin(WorkerPlugin):
    """Gives each worker its own Numba cache directory, then warms the kernels up."""

    name = "railmc-worker-setup"

    def setup(self, worker):
        cache = worker_cache_dir(worker.name)
        cache.mkdir(parents=True, exist_ok=True)
        os.environ["NUMBA_CACHE_DIR"] = str(cache)
        if "numba" in sys.modules:
            from numba.core import config

            config.reload_config()
        warm_up()
