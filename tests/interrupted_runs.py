"""railmc's CLI run in a subprocess, to be killed or interrupted part-way: the kill-and-resume tests' helpers."""
from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np


@contextlib.contextmanager
def cli_in_subprocess(*argv) -> Iterator[subprocess.Popen]:
    """``python -m railmc.cli *argv`` in a session of its own, killed with its processes if still running at the end.

    Its own session makes it a process group: a signal to the group reaches the Dask workers it
    starts too, as a Ctrl-C in a terminal would. Its stderr is a pipe (text), its stdout dropped.
    """
    proc = subprocess.Popen([sys.executable, "-m", "railmc.cli", *map(str, argv)], start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        yield proc
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def wait_for_ok(proc: subprocess.Popen, open_store: Callable, path: Path, n_ok: int,
                deadline: float = 120.0) -> np.ndarray | None:
    """Poll the store at path until n_ok of its entries' status are "ok": that mask, or None if the run ended first.

    open_store opens the store (``open_results``, ``open_line``); None too when deadline seconds pass.
    """
    deadline = time.time() + deadline
    while time.time() < deadline and proc.poll() is None:
        try:
            status = open_store(path)["status"].values.astype(str)
        except Exception:  # not created yet, or a chunk being written
            time.sleep(0.02)
            continue
        if (status == "ok").sum() >= n_ok:
            return status == "ok"
        time.sleep(0.02)
    return None


def kill_once_ok(proc: subprocess.Popen, open_store: Callable, path: Path, n_ok: int) -> np.ndarray | None:
    """SIGKILL to the run's process group once n_ok entries are "ok" (see wait_for_ok); the mask seen, or None."""
    ok = wait_for_ok(proc, open_store, path, n_ok)
    if ok is not None:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    return ok
