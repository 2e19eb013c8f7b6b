"""The per-segment statistics of a profile's level bands and chord: one routine for every table.

:func:`segment_statistics` is what :func:`railmc.track_quality` and the survey of a line
(:func:`railmc.reporting.survey.survey_segments`, so ``segments.csv``) both report per
segment, so that the two cannot differ. In each segment (:mod:`railmc.quality.segments`),
over the samples it is told to use (an inferred section):

- ``D1_std``, ``D2_std``: the standard deviation (population, ``ddof = 0``) of the band;
- ``D1_max``, ``D2_max``: the maximum absolute deviation from the segment's mean,
  ``max |D - mean(D)|`` ("mean to peak");
- ``chord_max``: the largest ``|chord mid-ordinate|`` of its samples where the chord is defined.

A band's statistic is NaN in a segment where the band is not defined at every sample used
(a band longer than the record is all NaN) or where no sample is used.
"""
from __future__ import annotations

import numpy as np
import xarray as xr

from .filters import CHORD_HALF_LENGTH
from .segments import cut_segments

__all__ = ["SEGMENT_STATISTICS", "SEGMENT_EXTENTS", "segment_statistics"]

#: The statistics :func:`segment_statistics` gives, by name (all in m).
SEGMENT_STATISTICS = {
    "D1_std": "standard deviation of D1 in the segment",
    "D2_std": "standard deviation of D2 in the segment",
    "D1_max": "maximum absolute deviation of D1 from its segment mean (mean to peak)",
    "D2_max": "maximum absolute deviation of D2 from its segment mean (mean to peak)",
    "chord_max": f"largest |mid-ordinate| of a {2 * CHORD_HALF_LENGTH:g} m chord in the segment",
}
#: What :func:`segment_statistics` cuts into segments: from the first to the last sample of
#: ``where`` (an inferred section on its own), or the whole record whatever was inferred.
SEGMENT_EXTENTS = ("where", "record")

_BANDS = ("D1", "D2")
_LEVELS = _BANDS + ("chord_mid_ordinate",)


def _finite_mean(values) -> float:
    values = values[np.isfinite(values)]
    return float(values.mean()) if values.size else float("nan")


def segment_statistics(levels: xr.Dataset, segment_length: float, *, where=None, extent: str = "where",
                       means=None) -> xr.Dataset:
    """Statistics of D1, D2 and the chord in consecutive segments of a profile (see the module).

    Parameters
    ----------
    levels : xarray.Dataset
        Over one dim with an ``x`` coordinate (m, increasing): ``D1``, ``D2`` and
        ``chord_mid_ordinate`` (m), as :func:`railmc.track_quality` gives them (NaN where
        not defined).
    segment_length : float
        Length of the segments (m), finite and > 0.
    where : array_like of bool, optional
        The samples the statistics are taken over (say, the inferred ones); default all.
    extent : {"where", "record"}
        What is cut into segments (:data:`SEGMENT_EXTENTS`): "where", from the first to
        the last sample of ``where``, so the first segment starts at the first sample used
        (:func:`railmc.track_quality` of an inferred section); "record", from the first to
        the last sample of ``x`` whatever ``where`` holds (the survey of a line, whose
        segments start at the line's first sample).
    means : mapping of str to array_like, optional
        Other per-sample values (e.g. a posterior std, m) whose mean over the finite ones
        of the samples used is given per segment under the same name (NaN for none).

    Returns
    -------
    xarray.Dataset
        Over dim ``segment`` (0, 1, ... along what was cut; coords ``segment_start`` and
        ``segment_end``, m): ``D1_std``, ``D2_std``, ``D1_max``, ``D2_max``, ``chord_max``
        (m, :data:`SEGMENT_STATISTICS`), ``samples`` (the segment's samples) and
        ``samples_used`` (of those, the ones in ``where``), and the ``means``. Attrs
        ``segment_length`` (m) and ``segment_extent``.
    """
    if not isinstance(levels, xr.Dataset) or not set(_LEVELS) <= set(levels.data_vars):
        raise ValueError(f"levels must be an xarray.Dataset holding {list(_LEVELS)} (as railmc.track_quality gives)")
    dims = {levels[name].dims for name in _LEVELS}
    if len(dims) != 1 or len(next(iter(dims))) != 1:
        raise ValueError(f"levels' {list(_LEVELS)} must lie over one and the same dim, got dims {sorted(dims)}")
    (dim,) = next(iter(dims))
    if "x" not in levels.coords or levels["x"].dims != (dim,):
        raise ValueError(f"levels needs an 'x' coordinate (m) along its dim {dim!r}")
    x = np.asarray(levels["x"].values, dtype=float)
    if extent not in SEGMENT_EXTENTS:
        raise ValueError(f"extent must be one of {list(SEGMENT_EXTENTS)}, got {extent!r}")
    if where is None:
        where = np.ones(x.shape, dtype=bool)
    else:
        where = np.asarray(where)
        if where.dtype != bool or where.shape != x.shape:
            raise ValueError(f"where must be booleans, one per sample of levels ({x.size}), got dtype {where.dtype} "
                             f"and shape {where.shape}")
    means = {name: np.asarray(values, dtype=float) for name, values in (means or {}).items()}
    for name, values in means.items():
        if name in SEGMENT_STATISTICS or name in ("samples", "samples_used"):
            raise ValueError(f"means: {name!r} is a statistic's name already; name the mean otherwise")
        if values.shape != x.shape:
            raise ValueError(f"means[{name!r}] must hold one value per sample of levels ({x.size}), got shape "
                             f"{values.shape}")
    if extent == "where":
        if not where.any():
            raise ValueError("where selects no sample: there is nothing to cut into segments")
        lo = int(np.argmax(where))
        hi = where.size - int(np.argmax(where[::-1]))
    else:
        lo, hi = 0, x.size
    segments = cut_segments(x[lo:hi], segment_length)
    first, stop = lo + segments.first, lo + segments.stop
    n_segments = first.size

    series = {band: np.asarray(levels[band].values, dtype=float) for band in _BANDS}
    chord = np.abs(np.asarray(levels["chord_mid_ordinate"].values, dtype=float))
    out = {name: np.full(n_segments, np.nan) for name in SEGMENT_STATISTICS}
    mean_out = {name: np.full(n_segments, np.nan) for name in means}
    for k, (a, b) in enumerate(zip(first, stop)):
        pick = where[a:b]
        for band, values in series.items():
            part = values[a:b][pick]
            if part.size and np.all(np.isfinite(part)):
                out[f"{band}_std"][k] = np.std(part)
                out[f"{band}_max"][k] = np.abs(part - part.mean()).max()
        c = chord[a:b][pick]
        c = c[np.isfinite(c)]
        if c.size:
            out["chord_max"][k] = c.max()
        for name, values in means.items():
            mean_out[name][k] = _finite_mean(values[a:b][pick])

    ds = xr.Dataset(coords={
        "segment": ("segment", np.arange(n_segments)),
        "segment_start": ("segment", segments.start, {"units": "m", "long_name": "segment start"}),
        "segment_end": ("segment", segments.end, {"units": "m", "long_name": "segment end"})})
    for name, description in SEGMENT_STATISTICS.items():
        ds[name] = ("segment", out[name], {"units": "m", "long_name": description})
    ds["samples"] = ("segment", stop - first, {"units": "1", "long_name": "samples in the segment"})
    used = np.concatenate([[0], np.cumsum(where, dtype=int)])
    ds["samples_used"] = ("segment", used[stop] - used[first], {
        "units": "1", "long_name": "samples of the segment the statistics are taken over"})
    for name, values in mean_out.items():
        ds[name] = ("segment", values, {"long_name": f"mean of {name} over the samples used"})
    ds.attrs.update(segment_length=float(segment_length), segment_extent=extent)
    return ds
