"""The row checks of a recording: time going back, speeds and accelerations out of range, gaps and stops.

:func:`check_rows` checks a record's rows in SI units, refusing the first bad one by its
row, and cuts it into the pieces between its gaps and stops (with ``split_at_gaps``), each
with its position: the position column's, or the speed integrated from 0 at the record's
first row, through the stops (whose speed is logged) but not across a gap in time (whose
distance a speed does not give: the integral starts from 0 again after one). A held speed
is made smooth over each piece first (:mod:`.smoothing`); the rows are checked as logged.
:func:`check_length` refuses a record longer than :data:`MAX_LINE_LENGTH`.
"""
from __future__ import annotations

import warnings
from typing import NamedTuple

import numpy as np

from ..errors import DataFileError
from ..params import GRAVITY

__all__ = ["MIN_ROWS", "MIN_PIECE_LENGTH", "MAX_SPEED", "MAX_ACCELERATION", "GAP_FACTOR", "MIN_SPEED",
           "MAX_LINE_LENGTH", "Piece", "check_rows", "check_acceleration", "check_length", "length_units"]

#: Fewest data rows of a recording, and of a piece of one cut by ``split_at_gaps``.
MIN_ROWS = 16
#: Shortest piece (m) that ``split_at_gaps`` keeps.
MIN_PIECE_LENGTH = 2.0
#: Largest plausible speed (m/s, 540 km/h): above it the speed's units are almost surely wrong.
MAX_SPEED = 150.0
#: Default largest plausible |acceleration| (m s-2): 50 g.
MAX_ACCELERATION = 50 * GRAVITY
#: Default largest time step, as a multiple of the median step, before a step is a gap.
GAP_FACTOR = 1.5
#: Default slowest speed (m/s) that is not a stop.
MIN_SPEED = 1.0
#: Longest record (m) railmc reads, 2000 km (13 h at 150 km/h): beyond it the time's or the motion's units are
#: almost surely wrong (a time in ns read as s makes a record a billion times its length).
MAX_LINE_LENGTH = 2.0e6


class Piece(NamedTuple):
    """A stretch of a record between its gaps and stops, in SI units."""

    #: Its first and last data rows (0-based).
    first: int
    last: int
    #: Time (s), acceleration (m s-2), position (m) and speed (m/s) at its rows.
    t: np.ndarray
    a: np.ndarray
    x: np.ndarray
    v: np.ndarray
    #: Its lowest speed (m/s), at its rows and over its steps.
    v_min: float
    #: The data row (0-based) at which its position is that of the record's first row: 0, or with a speed column
    #: the first row after the last gap in time before the piece (the integral starts again there).
    origin: int = 0
    #: A speed column's smoothing (:func:`railmc.recording.smoothing.smooth_speed`): what was done, in words ("" for
    #: a position column), the steps of a held speed detected in the piece, and how far (m) the smoothing moved
    #: its positions from those of the speed as logged, at most and RMS over its rows.
    speed_note: str = ""
    speed_steps: int = 0
    shift_max: float = 0.0
    shift_rms: float = 0.0


def _first_true(mask) -> int | None:
    found = np.flatnonzero(mask)
    return int(found[0]) if found.size else None


def check_acceleration(a, max_acceleration: float, unit: str, where, what: str = "acceleration") -> None:
    """Refuse an acceleration column ``a`` (m s-2) beyond ``max_acceleration`` in magnitude, naming the first such
    row (``where(row)``), ``what`` the column is and the ``unit`` it was read in."""
    row = _first_true(np.abs(a) > max_acceleration)
    if row is not None:
        raise DataFileError(f"{where(row)}: {what} {a[row]:.6g} m s-2 is beyond max_acceleration = "
                            f"{max_acceleration:.6g} m s-2 ({max_acceleration / GRAVITY:.4g} g) in magnitude: "
                            f"check its units (read as {unit!r}) or raise max_acceleration=")


def check_rows(t, a, m, *, motion: str, units: dict, where, path, max_gap: float | None, min_speed: float,
               max_acceleration: float, split_at_gaps: bool, speed_smoothing: float = 0.0):
    """Check a record's rows and cut it into pieces (see the module).

    Parameters
    ----------
    t, a, m : numpy.ndarray
        Time (s), acceleration (m s-2) and the motion column (m/s or m) at each row.
    motion : {"speed", "position"}
        What ``m`` is.
    units : dict
        ``role -> (unit, factor to SI)`` as read, which the messages name.
    where : callable
        0-based data row -> the file and row as the messages name them.
    path : Path
        The file, as the messages name it.
    max_gap, min_speed, max_acceleration, split_at_gaps, speed_smoothing
        As :func:`railmc.read_recording` takes them (``max_gap`` None: :data:`GAP_FACTOR`
        x the median step; ``speed_smoothing`` in s, 0 for none). The rows are checked
        with the speed as logged; the positions are integrated from the smoothed one.

    Returns
    -------
    (float, float, list of Piece)
        The median time step (s), the largest step that is not a gap (s) and the pieces
        (one, the whole record, without ``split_at_gaps``).

    Raises
    ------
    DataFileError
        Naming the first row that breaks a check.
    """
    n = t.size
    if n < MIN_ROWS:
        raise DataFileError(f"{path}: {n} data row(s), fewer than the {MIN_ROWS} a recording needs")

    row = _first_true(np.diff(t) <= 0)
    if row is not None:
        raise DataFileError(f"{where(row + 1)}: time {t[row + 1]:.9g} s is not after the previous row's "
                            f"{t[row]:.9g} s: time must be strictly increasing (non-monotonic time)")
    steps = np.diff(t)
    step = float(np.median(steps))
    if motion == "speed":
        v = m
        row = _first_true(v < 0)
        if row is not None:
            raise DataFileError(f"{where(row)}: speed {v[row]:.6g} m/s is negative: a recording runs in the "
                                "direction of travel")
        low = v
    else:
        row = _first_true(np.diff(m) < 0)
        if row is not None:
            raise DataFileError(f"{where(row + 1)}: position {m[row + 1]:.9g} m is behind the previous row's "
                                f"{m[row]:.9g} m: the position must not decrease")
        v = np.gradient(m, t)
        segment = np.diff(m) / steps
        low = np.minimum(v, np.minimum(np.r_[segment, np.inf], np.r_[np.inf, segment]))
    row = _first_true(v > MAX_SPEED)
    if row is not None:
        what = "speed" if motion == "speed" else "speed (the position's time derivative)"
        raise DataFileError(f"{where(row)}: {what} {v[row]:.6g} m/s is above {MAX_SPEED:g} m/s "
                            f"({MAX_SPEED * 3.6:g} km/h): check the {motion}'s units (read as {units[motion][0]!r})")
    check_acceleration(a, max_acceleration, units["acceleration"][0], where)

    gap_limit = GAP_FACTOR * step if max_gap is None else max_gap
    gap_text = f"{GAP_FACTOR} x the median step {step:.6g} s" if max_gap is None else "given"
    gap = steps > gap_limit  # between rows i and i + 1
    stopped = low < min_speed
    if not split_at_gaps:
        first_gap, first_stop = _first_true(gap), _first_true(stopped)
        if first_gap is not None and (first_stop is None or first_gap + 1 <= first_stop):
            row = first_gap + 1
            raise DataFileError(f"{where(row)}: a gap of {steps[first_gap]:.6g} s since the previous row, more "
                                f"than max_gap = {gap_limit:.6g} s ({gap_text}): cut the record there with "
                                "split_at_gaps=True, or accept it with a larger max_gap=")
        if first_stop is not None:
            row = first_stop
            raise DataFileError(f"{where(row)}: speed {low[row]:.6g} m/s, below min_speed = {min_speed:g} m/s "
                                "(a stop): cut the record there with split_at_gaps=True, or lower min_speed=")
        spans = [(0, n - 1)]
    else:
        keep = ~stopped
        after_gap = np.r_[False, gap]
        starts = np.flatnonzero(keep & (np.r_[True, ~keep[:-1]] | after_gap))
        ends = np.flatnonzero(keep & (np.r_[~keep[1:], True] | np.r_[after_gap[1:], False]))
        spans = list(zip(starts.tolist(), ends.tolist()))

    if motion == "speed":
        from scipy.integrate import cumulative_trapezoid

        from .smoothing import smooth_speed

        # a held speed smoothed over each moving stretch (a piece's rows), the stops' rows kept as logged
        v_used, smoothed = v.copy(), {}
        for first, last in spans:
            smoothed[first] = smooth_speed(t[first:last + 1], v[first:last + 1], speed_smoothing)
            v_used[first:last + 1] = smoothed[first].speed
        # the distance from the first row, through the stops; a gap in time starts the integral again
        starts_at = np.r_[0, np.flatnonzero(gap) + 1] if split_at_gaps else np.zeros(1, dtype=int)
        x_all, x_logged = np.empty(n), np.empty(n)
        for a0, b0 in zip(starts_at, np.r_[starts_at[1:], n]):
            x_all[a0:b0] = cumulative_trapezoid(v_used[a0:b0], t[a0:b0], initial=0.0)
            x_logged[a0:b0] = cumulative_trapezoid(v[a0:b0], t[a0:b0], initial=0.0)

    pieces, dropped = [], []
    for first, last in spans:
        sl = slice(first, last + 1)
        tp, ap = t[sl], a[sl]
        origin = 0
        smoothing: dict = {}
        if motion == "speed":
            vp = v_used[sl]
            origin = int(starts_at[np.searchsorted(starts_at, first, side="right") - 1])
            xp = x_all[sl]
            v_min = float(vp.min())
            shift = xp - x_logged[sl]
            smoothing = dict(speed_note=smoothed[first].note, speed_steps=int(smoothed[first].steps.size),
                             shift_max=float(np.max(np.abs(shift))), shift_rms=float(np.sqrt(np.mean(shift**2))))
        else:
            xp = m[sl]
            if xp.size > 1:  # the piece's own speeds: at its rows, and over its steps
                vp = np.gradient(xp, tp)
                v_min = float(min(vp.min(), (np.diff(xp) / np.diff(tp)).min()))
            else:
                vp, v_min = np.zeros(1), 0.0
        if split_at_gaps and (xp.size < MIN_ROWS or xp[-1] - xp[0] < MIN_PIECE_LENGTH):
            dropped.append((first, last, xp[-1] - xp[0]))
            continue
        pieces.append(Piece(first, last, tp, ap, xp, vp, v_min, origin, **smoothing))
    if split_at_gaps and dropped:
        listed = ", ".join(f"{f + 1}-{last_row + 1} ({length:.3g} m)" for f, last_row, length in dropped)
        warnings.warn(f"{path}: dropped {len(dropped)} piece(s) shorter than {MIN_ROWS} rows or "
                      f"{MIN_PIECE_LENGTH:g} m between gaps and stops: data rows {listed}", stacklevel=3)
    if not pieces:
        raise DataFileError(f"{path}: no piece of at least {MIN_ROWS} rows and {MIN_PIECE_LENGTH:g} m between "
                            "its gaps and stops")
    return float(step), float(gap_limit), pieces


def check_length(length: float, duration: float, *, motion: str, units: dict, path) -> None:
    """Refuse a record longer than :data:`MAX_LINE_LENGTH`, naming the units that likely made it so.

    Parameters
    ----------
    length, duration : float
        The distance (m) and time (s) its pieces cover.
    motion, units, path
        As :func:`check_rows` takes them.
    """
    if length > MAX_LINE_LENGTH:
        raise DataFileError(f"{path}: the record covers {length / 1e3:.6g} km in {duration:.6g} s, more than the "
                            f"{MAX_LINE_LENGTH / 1e3:g} km of the longest line railmc reads: check "
                            f"{length_units(motion, units)}")


def length_units(motion: str, units: dict) -> str:
    """The units a record's length follows from, as read, for a message: the time's and the speed's, or the
    position's."""
    if motion == "speed":
        return f"the time's units (read as {units['time'][0]!r}) and the speed's (read as {units['speed'][0]!r})"
    return f"the position's units (read as {units['position'][0]!r})"
