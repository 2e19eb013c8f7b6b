"""Repeatability of repeated passes of one line, as the standards measure a measuring system.

EN 13848-2 validates a track geometry measuring system by repeated runs compared per 200 m
(statistics, transfer and coherence functions); the US rule for track geometry measurement
systems (49 CFR 213.333) asks that repeated runs agree within 1/8 in (3.2 mm). Given each
pass's own profile on a common frame (:func:`railmc.infer_passes`' ``pass_profile``), per
segment of the line (from the fused profile's first inferred sample) and over the passes
whose settled stretch covers it:

- ``D1_std`` and ``D1_max`` (the D1 band's standard deviation and mean-to-peak, as the survey's)
  of each pass: their mean, and their range (largest minus smallest) between the passes;
- ``max_difference``: the largest difference between two passes' D1-band profiles at one
  position (the level a geometry car reports), and whether it is within ``tolerance``;
- ``coherence_D1``, ``coherence_D2``: the magnitude-squared coherence between the passes'
  profiles (:func:`scipy.signal.coherence`, Welch windows of the band's longest wavelength,
  half overlapping, at least :data:`MIN_WINDOWS` of them), averaged over the band's
  wavelengths and over the pairs of passes: 1 where the passes agree, about ``S / (S + N)`` for
  a signal S read with independent errors N.

A pass covers a segment where its D1 band is defined over :data:`MIN_COVER` of it: its settled
stretch less :data:`EDGE` at either end (the band filter's transients).

Lengths are in mm, as ``segments.csv``'s.
"""
from __future__ import annotations

import itertools
import math

import numpy as np
import pandas as pd
import xarray as xr

from .filters import LEVEL_BANDS, band_pass
from .profile import uniform_spacing
from .segments import cut_segments

__all__ = ["REPEATABILITY_TOLERANCE", "COHERENCE_BANDS", "MIN_COVER", "EDGE", "MIN_WINDOWS", "REPEATABILITY_COLUMNS",
           "pass_repeatability"]

#: 49 CFR 213.333: repeated runs of a geometry measurement system agree within 1/8 in (m).
REPEATABILITY_TOLERANCE = 3.175e-3
#: The bands whose coherence is given.
COHERENCE_BANDS = ("D1", "D2")
#: The share of a segment a pass's settled stretch must cover to be compared there.
MIN_COVER = 0.95
#: What is left out at either end of each pass's settled stretch (m): the D1 band filter's transients reach this
#: far (the band's longest wavelength).
EDGE = LEVEL_BANDS["D1"][1]
#: The fewest Welch windows (half overlapping) a coherence is estimated from; a shorter segment gives none (NaN).
MIN_WINDOWS = 4
#: The columns of :func:`pass_repeatability`.
REPEATABILITY_COLUMNS = ("segment_start", "segment_end", "passes", "D1_std_mean", "D1_std_range", "D1_max_mean",
                         "D1_max_range", "max_difference", "within_tolerance",
                         *(f"coherence_{b}" for b in COHERENCE_BANDS))
_MM = 1e3


def _band_of_finite(values: np.ndarray, spacing: float, band) -> np.ndarray:
    """The band-passed values over their finite section, NaN elsewhere (a pass is finite on one stretch) and within
    :data:`EDGE` of its ends, where the filter's start and end transients lie."""
    out = np.full(values.shape, np.nan)
    finite = np.flatnonzero(np.isfinite(values))
    if finite.size < 2:
        return out
    a, b = finite[0], finite[-1] + 1
    out[a:b] = band_pass(values[a:b], spacing, band)
    edge = int(round(EDGE / spacing))
    out[a:min(a + edge, b)] = np.nan
    out[max(b - edge, a):b] = np.nan
    return out


def _coherence(p: np.ndarray, q: np.ndarray, spacing: float, band) -> float:
    from scipy import signal

    n = int(round(band[1] / spacing))
    if p.size < MIN_WINDOWS * n // 2 + n // 2:  # fewer windows than that: the coherence of too few is near 1 anyway
        return math.nan
    f, c = signal.coherence(p, q, fs=1.0 / spacing, nperseg=n, noverlap=n // 2, detrend="linear")
    inside = (f >= 1.0 / band[1] - 1e-12) & (f <= 1.0 / band[0] + 1e-12)
    return float(np.mean(c[inside])) if inside.any() else math.nan


def pass_repeatability(passes: xr.Dataset, *, segment_length: float = 200.0,
                       tolerance: float = REPEATABILITY_TOLERANCE) -> pd.DataFrame:
    """Per segment, how the passes' own profiles agree (see the module).

    Parameters
    ----------
    passes : xarray.Dataset
        :func:`railmc.infer_passes`' result: ``pass_profile`` over (``pass``, ``x``) (m, NaN
        outside each pass's settled stretch) and ``inferred_profile`` over ``x``.
    segment_length : float
        Of the segments (m), from the fused profile's first inferred sample.
    tolerance : float
        The largest pass-to-pass difference (m) a segment is within (:data:`REPEATABILITY_TOLERANCE`).

    Returns
    -------
    pandas.DataFrame
        One row per segment, the columns of :data:`REPEATABILITY_COLUMNS` (lengths in mm;
        NaN where fewer than two passes cover the segment).
    """
    if not isinstance(passes, xr.Dataset) or "pass_profile" not in passes or "inferred_profile" not in passes:
        raise ValueError("passes must be railmc.infer_passes' result (pass_profile over pass and x, "
                         "inferred_profile)")
    if not (isinstance(tolerance, (int, float)) and math.isfinite(tolerance) and tolerance > 0):
        raise ValueError(f"tolerance must be a finite length > 0 (m), got {tolerance!r}")
    x = np.asarray(passes["x"].values, dtype=float)
    spacing = uniform_spacing(x)
    if spacing is None:
        raise ValueError("passes' x must be uniformly spaced")
    profiles = np.asarray(passes["pass_profile"].transpose("pass", "x").values, dtype=float)
    fused = np.asarray(passes["inferred_profile"].values, dtype=float)
    inferred = np.flatnonzero(np.isfinite(fused))
    if inferred.size < 2:
        raise ValueError("passes' inferred_profile has fewer than two finite elevations")
    start = int(inferred[0])
    seg = cut_segments(x[start:inferred[-1] + 1], segment_length)
    d1 = np.array([_band_of_finite(p, spacing, LEVEL_BANDS["D1"]) for p in profiles])
    rows = []
    for s0, s1, a, b in zip(seg.start, seg.end, seg.first + start, seg.stop + start):
        covering = [k for k in range(profiles.shape[0]) if np.isfinite(d1[k, a:b]).sum() >= MIN_COVER * (b - a)]
        row = {"segment_start": float(s0), "segment_end": float(s1), "passes": len(covering)}
        if len(covering) >= 2:
            parts = [d1[k, a:b] for k in covering]
            stds = np.array([np.nanstd(p) for p in parts])
            peaks = np.array([np.nanmax(np.abs(p - np.nanmean(p))) for p in parts])
            diff = max(np.nanmax(np.abs(p - q)) for p, q in itertools.combinations(parts, 2))
            row.update(D1_std_mean=_MM * stds.mean(), D1_std_range=_MM * np.ptp(stds), D1_max_mean=_MM * peaks.mean(),
                       D1_max_range=_MM * np.ptp(peaks), max_difference=_MM * float(diff),
                       within_tolerance=bool(diff <= tolerance))
            for band in COHERENCE_BANDS:
                values = []
                for i, j in itertools.combinations(covering, 2):
                    both = np.isfinite(profiles[i, a:b]) & np.isfinite(profiles[j, a:b])
                    if both.sum() >= 2:
                        values.append(_coherence(profiles[i, a:b][both], profiles[j, a:b][both], spacing,
                                                 LEVEL_BANDS[band]))
                finite = [v for v in values if math.isfinite(v)]  # NaN: a segment shorter than the band's window
                row[f"coherence_{band}"] = float(np.mean(finite)) if finite else math.nan
        rows.append(row)
    out = pd.DataFrame(rows)
    for name in REPEATABILITY_COLUMNS:
        if name not in out:
            out[name] = math.nan
    return out[list(REPEATABILITY_COLUMNS)]
