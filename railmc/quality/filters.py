"""The filters of track quality: the level bands, the chord, and the anti-alias resampler in time.

Longitudinal level
    The bands of EN 13848-1, by wavelength: D1 3-25 m, D2 25-70 m, D3 70-150 m
    (:data:`LEVEL_BANDS`). Each is the profile band-passed over ``x`` by
    :func:`band_pass`: a Butterworth band-pass designed in cycles per metre on the sample
    spacing (``scipy.signal.butter(4, [1/25, 1/3], "bandpass", fs=1/spacing)`` for D1), run
    forward and backward by ``scipy.signal.sosfiltfilt``, so without phase shift. EN 13848-1
    defines its own filter for these bands; this one is an approximation of it, not a
    conforming implementation.

    - Response: the forward-backward pass applies the Butterworth's squared magnitude,
      1 in mid-band and 1/2 at each band edge, so two neighbouring bands share a wave at
      their common edge (their responses sum to 1 there).
    - Order 4 (:data:`BAND_FILTER_ORDER`; eight poles, sixteen through both passes): a wave
      in the middle of the neighbouring band keeps about 1 % (a 40 m wave in D1; order 2
      would keep 10 %), a 10 m wave keeps 4e-5 in D2. A higher order separates the bands
      more sharply but rings for longer near the ends.
    - Padding: odd (each end reflected through its end value, ``2 y0 - y(x0 + s)``), which
      keeps the level and the slope continuous where the record ends; as long as the
      filter's slowest pole takes to decay by 1e3 (about 90 m for D1, 410 m for D2, 1.15 km
      for D3, whatever the spacing), or the whole record when that is shorter. A longer
      pad lets the filter's start-up die out before the record begins.
    - Ends: the reflection flips the profile's curvature at each end, so within about one
      band's longest wavelength of either end the band-passed level carries an error of
      its own (up to tens of per cent of the local level at the very end, for a wave that
      does not end at a zero crossing); read those values with care.
    - Too short: a band is not computed (all NaN) when the record, ``x[-1] - x[0]``, is
      shorter than the band's longest wavelength: D3 needs 150 m, D2 70 m, D1 25 m.

Chord mid-ordinate (49 CFR 213.63)
    ``y(x) - (y(x - c) + y(x + c)) / 2`` of the profile as given (not band-passed), with
    ``c`` = 9.45 m (:data:`CHORD_HALF_LENGTH`: half the 62 ft chord, 18.9 m as the model
    specification rounds 18.8976 m) and ``y`` interpolated linearly where ``x +- c`` falls
    between samples; NaN where the chord runs off the record. Positive where the rail at
    ``x`` lies above the chord (a hump), negative in a dip.

Anti-alias resampling in time
    :func:`resample_in_time` reads samples at other times, first low-passed by a
    zero-phase Butterworth (:data:`ANTI_ALIAS_ORDER`) when a cut-off is given: the one
    filter of a recording put on its position grid (:func:`railmc.read_recording`, at
    :data:`ANTI_ALIAS_FRACTION` of the grid's lowest Nyquist rate in time) and of a
    logger's samples read at the model's steps by the inference.

scipy.signal is imported on first use, so that importing this module (and
:mod:`railmc.recording`, which passes :func:`resample_in_time` on) stays light.
"""
from __future__ import annotations

import functools
import math
import numbers

import numpy as np

__all__ = ["LEVEL_BANDS", "BAND_FILTER_ORDER", "CHORD_HALF_LENGTH", "ANTI_ALIAS_FRACTION", "ANTI_ALIAS_ORDER",
           "UNIFORM_STEPS", "band_pass", "chord_mid_ordinate", "resample_in_time"]

#: Longitudinal level bands of EN 13848-1: name -> (shortest, longest) wavelength (m).
LEVEL_BANDS = {"D1": (3.0, 25.0), "D2": (25.0, 70.0), "D3": (70.0, 150.0)}
#: Order of the Butterworth prototype of every band filter (scipy's ``N``).
BAND_FILTER_ORDER = 4
#: Half the 62 ft chord of 49 CFR 213.63 (m).
CHORD_HALF_LENGTH = 9.45
#: Anti-alias cut-off as a fraction of the position grid's lowest Nyquist rate in time.
ANTI_ALIAS_FRACTION = 0.8
#: Order of the anti-alias Butterworth low-pass (applied forward and backward: twice this in effect).
ANTI_ALIAS_ORDER = 8
#: Relative spread of the time steps (of the median step) above which samples are first
#: interpolated onto uniform time steps before the anti-alias filter.
UNIFORM_STEPS = 1e-6

# The pad lets the filter's start-up transient decay by this factor before the record begins.
_PAD_DECAY = 1e3


@functools.lru_cache(maxsize=64)
def _design(order: int, shortest_over_spacing: float, longest_over_spacing: float):
    """Second-order sections and pad length (samples) of a band, wavelengths in samples."""
    from scipy import signal

    nyquist_wavelength = 2.0
    low = 1.0 / longest_over_spacing
    if shortest_over_spacing <= nyquist_wavelength:
        sos = signal.butter(order, low, btype="highpass", fs=1.0, output="sos")
    else:
        sos = signal.butter(order, [low, 1.0 / shortest_over_spacing], btype="bandpass", fs=1.0, output="sos")
    poles = np.concatenate([np.roots(section[3:]) for section in sos])
    radius = float(np.abs(poles).max())
    pad = math.ceil(math.log(_PAD_DECAY) / -math.log(radius))
    return sos, pad


def band_pass(values, spacing: float, band, *, order: int = BAND_FILTER_ORDER) -> np.ndarray:
    """Zero-phase Butterworth band-pass of a uniformly sampled record, by wavelength.

    Parameters
    ----------
    values : array_like
        1-D finite samples.
    spacing : float
        Sample spacing (m; or s, with ``band`` in s, for a time signal), > 0.
    band : (float, float)
        ``(shortest, longest)`` wavelength kept, in the unit of ``spacing``,
        ``0 <= shortest < longest``. A ``shortest`` at or below the Nyquist wavelength
        (``2 spacing``) keeps everything down to it: a high-pass.
    order : int
        Order of the Butterworth prototype.

    Returns
    -------
    numpy.ndarray
        The band-passed record (same length); all NaN when the record, ``(n - 1) spacing``,
        is shorter than ``longest``, or when ``longest`` is at or below the Nyquist
        wavelength (the band lies beyond the sampling).
    """
    y = np.asarray(values, dtype=float)
    if y.ndim != 1:
        raise ValueError(f"values must be 1-D, got shape {y.shape}")
    if not np.all(np.isfinite(y)):
        raise ValueError(f"values have {int(np.count_nonzero(~np.isfinite(y)))} non-finite sample(s)")
    if not (isinstance(spacing, numbers.Real) and math.isfinite(spacing) and spacing > 0):
        raise ValueError(f"spacing must be a finite number > 0, got {spacing!r}")
    shortest, longest = (float(b) for b in band)
    if not (math.isfinite(longest) and 0.0 <= shortest < longest):
        raise ValueError(f"band must be (shortest, longest) wavelengths with 0 <= shortest < longest, got {band!r}")
    if (y.size - 1) * spacing < longest or longest <= 2.0 * spacing:
        return np.full(y.shape, np.nan)
    from scipy import signal

    sos, pad = _design(int(order), shortest / spacing, longest / spacing)
    return signal.sosfiltfilt(sos, y, padtype="odd", padlen=min(pad, y.size - 1))


def chord_mid_ordinate(values, x, half_chord: float = CHORD_HALF_LENGTH) -> np.ndarray:
    """Mid-ordinate of a chord of ``2 half_chord``: ``y(x) - (y(x - c) + y(x + c)) / 2``.

    Parameters
    ----------
    values : array_like
        1-D elevations (m).
    x : array_like
        Their positions (m), increasing.
    half_chord : float
        Half the chord, ``c`` (m).

    Returns
    -------
    numpy.ndarray
        The mid-ordinate (m) at every sample, ``y`` interpolated linearly between samples;
        NaN where ``x - c`` or ``x + c`` lies off the record.
    """
    y = np.asarray(values, dtype=float)
    x = np.asarray(x, dtype=float)
    if y.ndim != 1 or y.shape != x.shape:
        raise ValueError(f"values and x must be 1-D of one shape, got {y.shape} and {x.shape}")
    if x.size > 1 and not np.all(np.diff(x) > 0):
        raise ValueError("x must be increasing")
    behind = np.interp(x - half_chord, x, y)
    ahead = np.interp(x + half_chord, x, y)
    out = y - 0.5 * (behind + ahead)
    # x +- c is computed in floating point: a chord end within a micrometre of the record's
    # end sample is on the record
    tol = 1e-6
    out[(x - half_chord < x[0] - tol) | (x + half_chord > x[-1] + tol)] = np.nan
    return out


def resample_in_time(t, a, times, cutoff: float | None = None, step: float | None = None):
    """Samples ``a`` at times ``t`` (s) read at ``times`` by a cubic spline, first low-passed when ``cutoff`` is given.

    The low-pass is a Butterworth of order :data:`ANTI_ALIAS_ORDER` at ``cutoff`` Hz, run
    forward and backward (``scipy.signal.sosfiltfilt``), on the samples, or on a cubic
    spline of them at uniform steps when their steps vary by more than :data:`UNIFORM_STEPS`.
    ``step`` is the samples' typical step (s; default their median). Returns the values and
    the rate (Hz) of those uniform steps (None: the samples' own).
    """
    from scipy.interpolate import make_interp_spline
    from scipy.signal import butter, sosfiltfilt

    knots, values, uniform_rate = t, a, None
    if cutoff is not None:
        step = float(np.median(np.diff(t))) if step is None else float(step)
        rate = 1.0 / step
        if np.max(np.abs(np.diff(t) - step)) > UNIFORM_STEPS * step:
            m = int(math.ceil((t[-1] - t[0]) / step)) + 1
            knots = np.linspace(t[0], t[-1], m)
            values = make_interp_spline(t, a, k=3)(knots)
            rate = uniform_rate = (m - 1) / (t[-1] - t[0])
        sos = butter(ANTI_ALIAS_ORDER, cutoff, btype="low", fs=rate, output="sos")
        values = sosfiltfilt(sos, values, padlen=min(3 * (2 * len(sos) + 1), values.size - 1))
    return make_interp_spline(knots, values, k=3)(times), uniform_rate
