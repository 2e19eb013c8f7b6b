"""Track-quality metrics of a rail longitudinal profile (model specification, section 11).

:func:`track_quality` gives the level bands D1, D2, D3 and the chord mid-ordinate of a
profile (:mod:`railmc.quality.filters`), their statistics per segment
(:func:`railmc.quality.segment_statistics`, segments from the first inferred sample,
:mod:`railmc.quality.segments`) and, with limits, each segment's class
(:mod:`railmc.quality.limits`).

Profiles are in m, as everywhere in railmc. An inferred profile is NaN outside its inferred
section: NaN elevations at either end are left out of every metric (and stay NaN in the
output); a NaN between finite elevations is refused.
"""
from __future__ import annotations

import math
import numbers

import numpy as np
import xarray as xr

from .filters import BAND_FILTER_ORDER, CHORD_HALF_LENGTH, LEVEL_BANDS, band_pass, chord_mid_ordinate
from .limits import QualityLimits, limit_class
from .statistics import segment_statistics

__all__ = ["SPACING_TOLERANCE", "uniform_spacing", "track_quality"]

#: Largest relative departure of a sample spacing from the mean spacing of a "uniform" record.
SPACING_TOLERANCE = 1e-6
# the per-segment statistics track_quality reports (the chord's largest is the survey's alone)
_REPORTED = ("D1_std", "D1_max", "D2_std", "D2_max")


def uniform_spacing(x) -> float | None:
    """The spacing of increasing positions uniform within :data:`SPACING_TOLERANCE`, else None."""
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or x.size < 2 or not np.all(np.isfinite(x)):
        return None
    step = (x[-1] - x[0]) / (x.size - 1)
    if not step > 0 or np.abs(np.diff(x) - step).max() > SPACING_TOLERANCE * step:
        return None
    return float(step)


def _checked_profile(profile):
    """Elevations, positions, spacing and the finite section ``[first, last]`` of a profile."""
    if not isinstance(profile, xr.DataArray):
        raise TypeError(f"profile must be an xarray.DataArray, got {type(profile).__name__}")
    if profile.ndim != 1:
        raise ValueError(f"profile must be 1-D, got dims {profile.dims}")
    if "x" not in profile.coords or profile["x"].dims != profile.dims:
        raise ValueError(f"profile needs an 'x' coordinate (m) along its dim {profile.dims[0]!r}")
    if not np.issubdtype(profile.dtype, np.number):
        raise TypeError(f"profile values must be numbers, got dtype {profile.dtype}")
    y = np.asarray(profile.values, dtype=float)
    x = np.asarray(profile["x"].values, dtype=float)
    spacing = uniform_spacing(x)
    if spacing is None:
        raise ValueError(f"profile's x must be finite, increasing and uniformly spaced (within "
                         f"{SPACING_TOLERANCE:g} of the mean spacing, relative), with at least two samples")
    if np.isinf(y).any():
        raise ValueError(f"profile has an infinite elevation at x = {float(x[np.isinf(y)][0]):g} m")
    finite = np.isfinite(y)
    if finite.sum() < 2:
        raise ValueError("profile has fewer than two finite elevations")
    first = int(np.argmax(finite))
    last = y.size - 1 - int(np.argmax(finite[::-1]))
    inner = ~finite[first:last + 1]
    if inner.any():
        raise ValueError(f"profile has a NaN elevation at x = {float(x[first:last + 1][inner][0]):g} m between "
                         "finite ones; only NaN at the ends (outside an inferred section) are left out")
    return y, x, spacing, first, last


def track_quality(profile, *, segment_length: float = 200.0, limits: QualityLimits | None = None) -> xr.Dataset:
    """Track-quality metrics of a longitudinal profile: level bands, chord, per-segment statistics.

    Parameters
    ----------
    profile : xarray.DataArray
        Elevations (m), 1-D, with an ``x`` coordinate (m) along its dim, uniformly spaced
        within :data:`SPACING_TOLERANCE` relative. NaN at either end (outside an inferred
        section) are left out; a NaN between finite elevations is refused.
    segment_length : float
        Length of the segments (m), at least the sample spacing.
    limits : QualityLimits, optional
        Limits to classify the segments against (see :func:`railmc.quality.limit_class`).

    Returns
    -------
    xarray.Dataset
        Along the profile's dim, with its coordinates (NaN where the profile is): ``D1``,
        ``D2``, ``D3`` (the band-passed level, m; a band longer than the record is all NaN)
        and ``chord_mid_ordinate`` (m). Over dim ``segment`` (coords ``segment_start`` and
        ``segment_end``, m; segments from the first finite sample,
        :func:`railmc.quality.segment_statistics` with ``extent="where"``): ``D1_std``,
        ``D2_std`` and ``D1_max``, ``D2_max`` (mean to peak), m. With ``limits``, also
        ``limit_class`` over ``segment`` and the limits used in the attrs
        (:meth:`QualityLimits.as_attrs`: ``limit_d1_alert`` and the other lengths in m,
        ``limit_speed_kmh``, ``limit_bound``, ``limit_source``). See
        :mod:`railmc.quality.filters` for the filter and the chord.
    """
    y, x, spacing, first, last = _checked_profile(profile)
    if isinstance(segment_length, bool) or not isinstance(segment_length, numbers.Real) or not (
            math.isfinite(segment_length) and segment_length >= spacing):
        raise ValueError(f"segment_length must be a finite number of metres >= the sample spacing "
                         f"({spacing:g} m), got {segment_length!r}")
    if limits is not None and not isinstance(limits, QualityLimits):
        raise TypeError(f"limits must be a QualityLimits (see railmc.quality_limits), got {type(limits).__name__}")
    segment_length = float(segment_length)
    dim = profile.dims[0]
    ys, xs = y[first:last + 1], x[first:last + 1]

    def whole(section_values):
        out = np.full(y.shape, np.nan)
        out[first:last + 1] = section_values
        return out

    ds = xr.Dataset(coords=profile.coords)
    for name, (shortest, longest) in LEVEL_BANDS.items():
        ds[name] = (dim, whole(band_pass(ys, spacing, (shortest, longest))), {
            "units": "m", "long_name": f"longitudinal level {name} ({shortest:g}-{longest:g} m wavelength)",
            "band_min_wavelength": shortest, "band_max_wavelength": longest})
    ds["chord_mid_ordinate"] = (dim, whole(chord_mid_ordinate(ys, xs)), {
        "units": "m", "long_name": f"mid-ordinate of a {2 * CHORD_HALF_LENGTH:g} m (62 ft) chord",
        "chord_length": 2 * CHORD_HALF_LENGTH})

    stats = segment_statistics(ds, segment_length, where=np.isfinite(y), extent="where")
    ds = ds.assign_coords(segment=stats["segment"], segment_start=stats["segment_start"],
                          segment_end=stats["segment_end"])
    for name in _REPORTED:
        ds[name] = stats[name]
    ds.attrs.update(segment_length=segment_length, band_filter_order=BAND_FILTER_ORDER,
                    band_filter=f"Butterworth band-pass of order {BAND_FILTER_ORDER} over x, zero-phase "
                                "(scipy.signal.sosfiltfilt, odd padding); an approximation of EN 13848-1's filter")
    if limits is not None:
        ds["limit_class"] = limit_class(ds, limits)
        ds.attrs.update(limits.as_attrs())
    return ds
