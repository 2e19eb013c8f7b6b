"""What every sub-command shares: the parser class, errors and exit codes, argument types,
output checks, the progress bar and the checks of the cluster options."""
from __future__ import annotations

import argparse
import math
import sys
from contextlib import contextmanager
from pathlib import Path

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
#: The exit status after the reader of railmc's output closed its pipe (128 + SIGPIPE, as a shell reports it).
EXIT_BROKEN_PIPE = 141

#: Suffixes of recording files (``railmc simulate --out`` writes one, ``infer`` and ``survey`` read one).
RECORDING_SUFFIXES = (".csv", ".parquet")


class UsageError(Exception):
    """Bad input from the user: reported on stderr with exit status 2."""


class Interrupted(Exception):
    """Ctrl-C, with the line that says what was kept."""


class Parser(argparse.ArgumentParser):
    """argparse with its errors on one line (no usage block), exit status 2."""

    def error(self, message):
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}")
    return value


def number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None


def positive(text: str) -> float:
    """A finite number > 0."""
    value = number(text)
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return value


def non_negative(text: str) -> float:
    """A finite number >= 0."""
    value = number(text)
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text!r}")
    return value


def finite(text: str) -> float:
    """A finite number."""
    value = number(text)
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return value


def speeds(text: str) -> list[float]:
    wrong = f"must be a speed in km/h or speeds separated by commas, got {text!r}"
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(wrong) from None
    if not values:
        raise argparse.ArgumentTypeError(wrong)
    return values


def flag(dest: str) -> str:
    """The command-line flag of an argument's ``dest``."""
    return "--" + dest.replace("_", "-")


def given(args, dest: str) -> bool:
    """Whether an option was given: its default is None (or False for a switch) whenever it can be left out."""
    return getattr(args, dest, None) not in (None, False)


def refuse_given(args, dests, why: str) -> None:
    """Refuse the options of ``dests`` that were given, naming them and saying ``why`` they do not apply."""
    wrong = [flag(dest) for dest in dests if given(args, dest)]
    if wrong:
        raise UsageError(f"{', '.join(wrong)}: {why}")


def check_out(path, overwrite: bool, protect=()) -> None:
    from ..io import check_output_path

    try:
        check_output_path(path, overwrite=overwrite, protect=protect)
    except FileExistsError as exc:
        raise UsageError(str(exc)) from None


def is_recording_file(path) -> bool:
    """A recording by its suffix (.csv, .parquet), or a NetCDF file that is not a railmc simulation."""
    suffix = Path(path).suffix.lower()
    if suffix in RECORDING_SUFFIXES:
        return True
    if suffix == ".nc" and Path(path).is_file():
        import xarray as xr

        try:
            with xr.open_dataset(path, engine="netcdf4") as ds:
                return "sim" not in ds.attrs
        except Exception:
            return False
    return False


def add_cluster_args(p, *, connect_timeout: bool = True) -> None:
    """``--scheduler``, ``--workers`` and (unless told not to) ``--connect-timeout``."""
    p.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler (default: a local cluster)")
    p.add_argument("--workers", type=positive_int, default=None,
                   help="worker processes of the local cluster (default: cores)")
    if connect_timeout:
        p.add_argument("--connect-timeout", type=number, default=None, metavar="SECONDS",
                       help="how long to wait for --scheduler (default 10 s)")


def cluster_options(args) -> dict:
    """``scheduler``, ``workers`` and ``connect_timeout`` for a job; refuse a flag the chosen cluster does not take."""
    from ..studies.cluster import CONNECT_TIMEOUT

    if given(args, "scheduler"):
        refuse_given(args, ("workers",), "the number of local workers: the workers are those of --scheduler")
    else:
        refuse_given(args, ("connect_timeout",), "how long to wait for --scheduler, and none is given")
    timeout = getattr(args, "connect_timeout", None)
    return {"scheduler": args.scheduler, "workers": args.workers,
            "connect_timeout": CONNECT_TIMEOUT if timeout is None else timeout}


class BarProgress:
    """A job's progress callback onto a rich bar: called as ``(done, total)`` or ``(done, failed, total)``.

    A :class:`~railmc.studies.progress.RunEstimate` set as ``estimate`` before the ``done = 0``
    call is printed once above the bar, as a log's start line says it
    (``"segments: 10 to run on 2 workers, estimated ..."``).
    """

    def __init__(self, prog, task, description: str):
        self.estimate = None
        self._prog, self._task, self._description = prog, task, description

    def __call__(self, done, *rest):
        from ..studies.progress import start_text

        *failed, total = rest
        if done == 0 and self.estimate is not None:
            self._prog.console.print(f"{self._description}: {start_text(total, self.estimate)}", markup=False,
                                     highlight=False)
            self.estimate = None
        self._prog.update(self._task, completed=done, total=total, **({"failed": failed[0]} if failed else {}))


def dashboard_callback(link) -> None:
    print(f"Dask dashboard: {link}", flush=True)


@contextmanager
def progress_bar(description: str, failed: bool = False):
    """The job's progress on stderr: yields the job's progress callback.

    On a terminal, a rich progress bar (cleared at the end); otherwise (a log, a pipe) plain
    lines of a :class:`railmc.studies.progress.ProgressLog`: how many parts will run, then a
    line per finished part, at most one every
    :data:`~railmc.studies.progress.LOG_INTERVAL` seconds (and always the first and the
    last), with the time elapsed and left. Either says at the start the run's estimated time
    when the job gives one (a line's: :func:`railmc.studies.line.estimate_line_time`).
    """
    if not sys.stderr.isatty():
        from ..studies.progress import ProgressLog

        yield ProgressLog(description)
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    columns = [TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn()]
    if failed:
        columns.append(TextColumn("{task.fields[failed]} failed"))
    with Progress(*columns, TimeRemainingColumn(), console=Console(stderr=True), transient=True) as prog:
        yield BarProgress(prog, prog.add_task(description, total=None, failed=0), description)


def load_study(path):
    from ..studies.spec import StudyError
    from ..studies.spec import load_study as load

    try:
        return load(path)
    except StudyError as exc:
        raise UsageError(str(exc)) from None


def stored_line(path, what: str = "cases") -> str:
    """The line printed on Ctrl-C: how much of the store is kept."""
    from ..studies.store import count_status

    try:
        if what == "segments":
            from ..studies.line import open_line

            status = [str(v) for v in open_line(path)["status"].values]
            counts = {"ok": status.count("ok"), "other": len(status) - status.count("ok")}
        else:
            counts = count_status(path)
    except Exception:  # the store was not created yet
        return f"interrupted before {path} was created: nothing written"
    total = sum(counts.values())
    return f"interrupted: {counts['ok']} of {total} {what} stored in {path}; continue with --resume"
