"""The data survey.html draws (:mod:`railmc.reporting.survey_html`): a profile binned to its minimum and maximum,
the segments' columns as the page's hover shows them.

A profile of n samples is drawn sample by sample up to ``2 bins`` of them; beyond, as the
minimum and the maximum of each of ``bins`` bins in their order along the line
(:func:`min_max_bins`), which keeps every peak's value exactly and its position to within a bin.
"""
from __future__ import annotations

import io
import math
import warnings

import numpy as np
import pandas as pd
import xarray as xr

from ..quality.profile import track_quality
from .survey import MM_PER_M, line_quality, segments_frame
from .survey_draws import INTERVAL_QUANTILES

__all__ = ["HTML_BINS", "QUALITY_CLASS_COLOURS", "NO_CLASS_COLOUR", "KM_PER_M", "bin_count", "binned_rows",
           "min_max_bins", "bin_edges", "min_max_pairs", "binned_band", "float32", "profile_source", "draws_d1_band",
           "csv_text", "csv_unit", "segment_source"]

#: Largest number of bins a profile is drawn in on the page (two points each: see the module).
HTML_BINS = 20_000
#: Colour of each EN 13848-6 class A-E in the page (green to red); a segment without one is grey.
QUALITY_CLASS_COLOURS = {"A": "#1a9850", "B": "#91cf60", "C": "#fee08b", "D": "#fc8d59", "E": "#d73027"}
#: The grey of a segment without an EN 13848-6 class.
NO_CLASS_COLOUR = "#bdbdbd"
#: The page's positions are in km.
KM_PER_M = 1e-3


def bin_count(n: int, bins: int) -> int:
    """Samples per bin: 1 (sample by sample) for ``n <= 2 bins``, else ``ceil(n / bins)``."""
    if isinstance(bins, bool) or not isinstance(bins, int) or bins < 1:
        raise ValueError(f"bins must be an integer >= 1, got {bins!r}")
    return 1 if n <= 2 * bins else math.ceil(n / bins)


def binned_rows(v: np.ndarray, k: int, fill: float = np.nan) -> np.ndarray:
    """``v`` as rows of ``k`` samples, one row per bin, the last padded with ``fill``."""
    padded = np.full(math.ceil(v.size / k) * k, fill)
    padded[:v.size] = v
    return padded.reshape(-1, k)


def min_max_bins(x, values, bins: int = HTML_BINS):
    """A profile reduced for display: the min and max of each bin, in their order along the line.

    Parameters
    ----------
    x : (n,) array
        Positions (any unit), increasing.
    values : (n,) array
        The profile at ``x`` (any unit); NaN where not defined.
    bins : int
        How many bins at most (see the module's Decimation).

    Returns
    -------
    xs, ys : arrays
        ``x`` and ``values`` as they are when ``n <= 2 bins``; else two points per bin of
        ``k = ceil(n / bins)`` samples: at its first and last sample's position, its min
        and max (whichever comes first along the line first), NaN for a bin with no finite
        value.
    """
    x, values = np.asarray(x, dtype=float), np.asarray(values, dtype=float)
    if x.shape != values.shape or x.ndim != 1 or x.size == 0:
        raise ValueError(f"x and values must be two 1-D arrays of the same length >= 1, got shapes {x.shape} "
                         f"and {values.shape}")
    k = bin_count(x.size, bins)
    if k == 1:
        return x, values
    return bin_edges(x, k), min_max_pairs(values, k)


def bin_edges(x: np.ndarray, k: int) -> np.ndarray:
    """The first and last position of each bin of ``k`` samples (two per bin)."""
    first = x[::k]
    last = x[np.minimum(np.arange(k - 1, x.size + k - 1, k), x.size - 1)]
    return np.column_stack([first, last]).ravel()


def min_max_pairs(values: np.ndarray, k: int) -> np.ndarray:
    """Per bin of ``k`` samples its minimum and maximum, in their order along the line (NaN for an empty bin)."""
    grid = binned_rows(values, k)
    finite = np.isfinite(grid)
    low = np.argmin(np.where(finite, grid, np.inf), axis=1)
    high = np.argmax(np.where(finite, grid, -np.inf), axis=1)
    order = np.sort(np.stack([low, high], axis=1), axis=1)
    out = np.take_along_axis(grid, order, axis=1)
    out[~finite.any(axis=1)] = np.nan
    return out.ravel()


def binned_band(lower: np.ndarray, upper: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Per bin of ``k`` samples the min of ``lower`` and max of ``upper``, twice (the bins' two points)."""
    if k == 1:
        return lower, upper
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN bins: NaN, a gap
        low, high = np.nanmin(binned_rows(lower, k), axis=1), np.nanmax(binned_rows(upper, k), axis=1)
    return np.repeat(low, 2), np.repeat(high, 2)


def float32(values) -> np.ndarray:
    """Values as float32, the page's precision: half the bytes of float64 (positions to some 6 mm at 100 km)."""
    return np.asarray(values, dtype=np.float32)


# -- the data of the page ------------------------------------------------------------------------------------------

def profile_source(line, bins: int) -> dict:
    """The decimated profile, its band and D1 (km along the line, mm), one point list shared by every series."""
    x = np.asarray(line["x"].values, dtype=float)
    k = bin_count(x.size, bins)
    inferred = MM_PER_M * np.asarray(line["inferred_profile"].values, dtype=float)
    std = MM_PER_M * np.asarray(line["inferred_profile_std"].values, dtype=float)
    lower, upper = binned_band(inferred - 2 * std, inferred + 2 * std, k)
    data = {"x": float32(KM_PER_M * (x if k == 1 else bin_edges(x, k))), "lower": float32(lower),
            "upper": float32(upper)}
    series = {"inferred": inferred, "D1": MM_PER_M * np.asarray(line_quality(line, "inferred_profile")["D1"].values)}
    if "actual_profile" in line.variables:
        series["actual"] = MM_PER_M * np.asarray(line["actual_profile"].values, dtype=float)
        series["actual_D1"] = MM_PER_M * np.asarray(line_quality(line, "actual_profile")["D1"].values)
    for name, values in series.items():
        data[name] = float32(values if k == 1 else min_max_pairs(values, k))
    if "inferred_profile_samples" in line.variables:
        data["D1_draws_lower"], data["D1_draws_upper"] = (float32(v) for v in draws_d1_band(line, k))
    return data


def draws_d1_band(line, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The posterior draws' D1 per bin of ``k`` samples (mm): the 5 % quantile over the draws of each draw's
    min in the bin, and the 95 % quantile of its max (:data:`INTERVAL_QUANTILES`), twice per bin when ``k > 1``.
    Each draw's D1 is :func:`railmc.track_quality`'s, as the survey grades it; one draw at a time, so that a long
    line holds its bins alone."""
    x = np.asarray(line["x"].values, dtype=float)
    lows, highs = [], []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN bins (not inferred): NaN, a gap
        for row in np.asarray(line["inferred_profile_samples"].values, dtype=float):
            d1 = MM_PER_M * np.asarray(track_quality(xr.DataArray(row, dims="x", coords={"x": x}))["D1"].values)
            grid = binned_rows(d1, k)
            lows.append(np.nanmin(grid, axis=1))
            highs.append(np.nanmax(grid, axis=1))
        lo, hi = INTERVAL_QUANTILES
        lower, upper = np.nanquantile(np.stack(lows), lo, axis=0), np.nanquantile(np.stack(highs), hi, axis=0)
    return (lower, upper) if k == 1 else (np.repeat(lower, 2), np.repeat(upper, 2))


def csv_text(segments) -> pd.DataFrame:
    """``segments.csv`` as its text: every cell the string the file holds."""
    buffer = io.StringIO()
    segments_frame(segments).to_csv(buffer, index=False, na_rep="")
    buffer.seek(0)
    return pd.read_csv(buffer, dtype=str, keep_default_na=False)


def csv_unit(segments, name: str) -> str:
    """The unit of a column of ``segments.csv`` as the hover shows it after the value: " m" for the positions,
    " mm" for a length (a variable of ``segments`` in m), none for the rest (shares, classes, flags)."""
    if name in ("segment_start", "segment_end"):
        return " m"
    if name in segments.variables and segments[name].attrs.get("units") == "m":
        return " mm"
    return ""


def segment_source(segments, table: pd.DataFrame) -> dict:
    """One row per segment: its CSV row (text, for the hover) and what the glyphs draw (names starting ``_``)."""
    from .survey_report import CLASS_COLOURS, inferred_extent

    start, end = inferred_extent(segments)
    data: dict = {name: list(table[name]) for name in table.columns}
    data.update(_left=float32(KM_PER_M * start), _right=float32(KM_PER_M * end),
                _mid=float32(KM_PER_M * 0.5 * (start + end)), _width=float32(KM_PER_M * (end - start)))
    for name in ("limit_class", "actual_limit_class", "risk_class"):
        if name in segments:
            data[f"_colour_{name}"] = [CLASS_COLOURS[str(c)] for c in np.asarray(segments[name].values)]
    if "en_13848_6_class" in segments:
        data["_colour_en"] = [QUALITY_CLASS_COLOURS.get(str(c), NO_CLASS_COLOUR)
                              for c in np.asarray(segments["en_13848_6_class"].values)]
    for name in ("D1_std", "D1_max", "actual_D1_std", "actual_D1_max", "D1_std_lo", "D1_std_hi", "D1_max_lo",
                 "D1_max_hi"):
        if name in segments:
            data[f"_{name}"] = float32(MM_PER_M * np.asarray(segments[name].values, dtype=float))
    for name in ("P_alert", "P_intervention", "P_immediate_action"):
        if name in segments:
            data[f"_{name}"] = float32(np.asarray(segments[name].values, dtype=float))
    return data


# -- the page -----------------------------------------------------------------------------------------------------
