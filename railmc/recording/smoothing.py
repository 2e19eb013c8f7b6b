"""A logger's held speed made smooth before the positions are integrated from it.

An odometer updates the speed a few times a second (1-10 Hz) and the logger holds the last
value between updates, each with noise of its own. Integrated as it is, that staircase puts
a kink in the positions at every update, a jump of the speed (of the noise, up to tenths of
m/s) that the inference's model follows step by step, and it lags the speed by half an
update period (measured, ``benchmarks/speed_smoothing.py``: the inferred D1 band's error
1.26 times that of the true speed, the positions up to 0.54 m off; smoothed, 0.82 times
and 0.18 m). :func:`smooth_speed` reads such a speed as the logger gave it and returns a
smooth one to integrate instead:

1. the steps: the rows at which the value changes. A speed is *held* when its runs of
   equal values are at least :data:`HELD_ROWS` rows long (the median run); one that
   changes at nearly every row (the logger's own rate, a simulation's) or never (a constant
   speed) is returned as it is, bitwise;
2. each held value is taken as the speed at its update, the instant it appears (mid-way
   between the row before the change and the row of it; the stretch's first and last rows
   hold its first and last values), and the speed made linear in time between the updates:
   the staircase's lag is gone, and an update that did not come (a dropout, the value held
   longer) is bridged by the line between its neighbours;
3. that line is smoothed by a zero-phase Gaussian kernel in time of standard deviation
   ``smoothing`` (s), cut at :data:`KERNEL_REACH` of them (the rows taken as evenly spaced,
   which the gap check holds to within 1.5 x the median step). Beyond each end the line is
   extended by a straight line fitted over its first (last) ``2 x smoothing`` s, so that a
   steady acceleration passes unbiased up to the ends. The result is kept within the
   speeds logged, so the speed stays above the stretch's slowest (> 0 between stops) and the
   positions, its trapezoidal integral as :func:`railmc.read_recording` integrates any
   speed, increase.

:func:`railmc.read_recording` smooths each moving stretch of a record on its own (a piece
between gaps and stops: the stops' rows are integrated as logged), and reports what it did.

What it assumes: the train's acceleration is bounded, ``|a| <=`` :data:`TRAIN_ACCELERATION`
(1 m s-2: service braking and traction), and changes little within ``smoothing``. The
kernel then moves the speed by about ``smoothing**2 / 2`` times its second time derivative
and the positions by at most ``smoothing**2 x`` :data:`TRAIN_ACCELERATION` (0.25 m at the
default 0.5 s), slowly along the record; the line between updates of period T is within
``T**2 / 8`` times the speed's second derivative. The noise of the held values integrates
into the positions as a random walk, ``noise x sqrt(T t)`` after t seconds (0.17 m after
28 s at 10 Hz and 0.1 m/s), a wave as long as the record that no smoothing can take out;
the smoothing takes out the noise's jumps from update to update, which is what the
inference suffers from. A held value that is the mean speed over the period before its
update (an odometer counting pulses over it) is the speed half a period earlier than this
takes it for: its positions then lag by half a period times the change of speed since the
record's start.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

__all__ = ["SPEED_SMOOTHING", "TRAIN_ACCELERATION", "HELD_ROWS", "KERNEL_REACH", "SmoothedSpeed", "speed_steps",
           "smooth_speed"]

#: Default standard deviation (s) of the Gaussian kernel in time that smooths a held speed: five updates of a
#: 10 Hz odometer. Measured (``benchmarks/speed_smoothing.py``: 1 km of FRA class 5 at 110-150 km/h, a 10 Hz
#: odometer of 0.1 m/s noise) at 0.25, 0.5 and 1 s: the inferred D1 band's RMS error 0.25, 0.21 and 0.25 mm
#: (0.32 with the speed as logged, 0.25 with the true speed), the positions within 0.14, 0.18 and 0.67 m of the
#: truth (0.54 as logged); on a smooth analytic speed (``tests/test_speed_smoothing.py``) the speed's RMS error
#: 0.038, 0.034 and 0.060 m/s (0.11 as logged). Longer lengths round off the speed's corners, shorter ones pass
#: more of the noise.
SPEED_SMOOTHING = 0.5
#: The bound (m s-2) on the train's acceleration that the smoothing assumes: its positions move by at most
#: ``smoothing**2`` times it.
TRAIN_ACCELERATION = 1.0
#: The kernel is cut this many standard deviations either side.
KERNEL_REACH = 4.0
#: Shortest median run of equal values (rows) of a held speed: a speed whose values change more often is the
#: logger's own, left as it is.
HELD_ROWS = 2


class SmoothedSpeed(NamedTuple):
    """What :func:`smooth_speed` made of a speed."""

    #: The speed (m/s) at the rows: the smoothed one, or the one given (the same array) when nothing was smoothed.
    speed: np.ndarray
    #: The steps detected: the rows (0-based) at which a held value changes (empty when nothing was smoothed).
    steps: np.ndarray
    #: What was done, in words (the recording's ``speed_smoothing`` attribute).
    note: str


def _extended(t: np.ndarray, v: np.ndarray, at: np.ndarray) -> np.ndarray:
    """The least-squares line through ``(t, v)`` at the times ``at``."""
    slope, intercept = np.polyfit(t - t[0], v, 1)
    return intercept + slope * (at - t[0])


def speed_steps(v: np.ndarray) -> tuple[np.ndarray, bool]:
    """The rows at which ``v`` changes value, and whether it is held (its median run at least :data:`HELD_ROWS`)."""
    steps = np.flatnonzero(np.diff(v) != 0) + 1
    if steps.size == 0:
        return steps, False
    runs = np.diff(np.r_[0, steps, v.size])
    return steps, bool(np.median(runs) >= HELD_ROWS)


def smooth_speed(t: np.ndarray, v: np.ndarray, smoothing: float) -> SmoothedSpeed:
    """A held speed made smooth, as the module says; any other speed, or ``smoothing`` 0, as it is.

    Parameters
    ----------
    t : numpy.ndarray
        The rows' times (s), strictly increasing, with no gap.
    v : numpy.ndarray
        The speed (m/s, >= 0) at the rows, as logged.
    smoothing : float
        The Gaussian kernel's standard deviation in time (s), >= 0; 0 leaves the speed as it is.
    """
    if smoothing == 0:
        return SmoothedSpeed(v, np.zeros(0, dtype=int), "off (speed_smoothing = 0): the speed integrated as logged")
    steps, held = speed_steps(v)
    if steps.size == 0:
        return SmoothedSpeed(v, steps[:0], "none: the speed is constant")
    if not held:
        return SmoothedSpeed(v, steps[:0], "none: the speed changes at nearly every row (not held)")
    from scipy.ndimage import gaussian_filter1d

    # each held value at its update, mid-way between the rows either side of the change
    at = np.r_[t[0], 0.5 * (t[steps - 1] + t[steps]), t[-1]]
    values = np.r_[v[0], v[steps], v[-1]]
    line = np.interp(t, at, values)
    rows = smoothing / float(np.median(np.diff(t)))
    # beyond each end the line fitted over the end's first 2 x smoothing, so that a steady acceleration passes
    # the kernel unbiased up to the ends; the result kept within the speeds logged (> 0: the positions increase)
    pad = int(math.ceil(KERNEL_REACH * rows)) + 1
    reach = max(2, min(t.size, int(math.ceil(2.0 * rows)) + 1))
    ends = [_extended(t[:reach], line[:reach], t[0] - (t[1] - t[0]) * np.arange(pad, 0, -1)),
            _extended(t[-reach:], line[-reach:], t[-1] + (t[-1] - t[-2]) * np.arange(1, pad + 1))]
    padded = np.concatenate([ends[0], line, ends[1]])
    speed = gaussian_filter1d(padded, rows, mode="nearest", truncate=KERNEL_REACH)[pad:pad + t.size]
    speed = np.clip(speed, v.min(), v.max())
    period = float(np.median(np.diff(at[1:-1]))) if steps.size > 1 else float("nan")
    note = (f"{steps.size} steps of a held speed (median {period:.3g} s apart): each value taken at its update, "
            f"the speed linear in time between updates, then a zero-phase Gaussian of {smoothing:g} s (standard "
            "deviation) in time; positions its trapezoidal integral (railmc.recording.smoothing)")
    return SmoothedSpeed(speed, steps, note)
