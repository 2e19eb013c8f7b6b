"""Trends of a line's segments over repeated passes: how fast each degrades, and when it reaches a limit.

A history (:class:`railmc.History`) holds every surveyed pass's segments. Per segment (its
start on the line's chainage) and statistic (D1 standard deviation, D1 mean-to-peak), the
values over the passes' dates are fitted by a straight line, ordinary least squares,
``value = a + b t`` (t in days): the slope with its two-sided ``confidence`` interval
(Student's t with n - 2 degrees of freedom), and the date the fitted line reaches each limit
of the statistic (EN 13848-5, :class:`railmc.QualityLimits`: the alert limit of the D1
standard deviation; the alert, intervention and immediate-action limits of the D1 peak),
with the earliest and latest dates at which the fit's confidence band of the mean reaches it
(the band's upper edge reaches a limit first), both searched from the first pass on. A date
already past is the fit's own (the line's crossing, before the last pass); a limit the band's
lower edge does not reach within :data:`HORIZON_YEARS` leaves the latest date empty, and a
slope not above zero every date.

This assumes what a linear trend does: a steady rate of degradation between the passes and
beyond them, independent errors of the passes (the survey's own error, about 0.01-0.1 mm
per segment, well below a year's growth on a degrading line), and no maintenance between the
passes (a tamped segment starts a new trend: give ``since`` to fit after it).
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

__all__ = ["TREND_STATISTICS", "TREND_LIMITS", "HORIZON_YEARS", "MIN_PASSES", "TREND_COLUMNS", "segment_trends",
           "fit_trend"]

#: The statistics trended (columns of ``segments.csv``, mm).
TREND_STATISTICS = ("D1_std", "D1_max")
#: The limits of each statistic, by name: the :class:`railmc.QualityLimits` field (m).
TREND_LIMITS = {"D1_std": {"alert": "d1_std_alert"},
                "D1_max": {"alert": "d1_alert", "intervention": "d1_intervention",
                           "immediate_action": "d1_immediate_action"}}
#: How far past the last pass (years) a limit is looked for.
HORIZON_YEARS = 30.0
#: The fewest passes a trend is fitted from (two give a line through them, with no interval).
MIN_PASSES = 2
#: The columns of :func:`segment_trends`, before the limits' (``<limit>_limit``, ``<limit>_date``,
#: ``<limit>_date_early``, ``<limit>_date_late`` for each limit of the row's statistic).
TREND_COLUMNS = ("segment_start", "segment_end", "statistic", "passes", "first_date", "last_date", "last_value",
                 "fitted_last", "slope_per_year", "slope_per_year_lo", "slope_per_year_hi", "residual_std")
_DAYS_PER_YEAR = 365.25
_MM = 1e3
_GRID = 4096  # dates (days past the last pass) on which the confidence band's crossing is found


def fit_trend(days: np.ndarray, values: np.ndarray, confidence: float = 0.9) -> dict:
    """The least-squares line ``a + b t`` of ``values`` over ``days`` and its confidence band of the mean.

    Returns ``a``, ``b`` (per day), ``b_lo``, ``b_hi`` (NaN with fewer than three points),
    ``s`` (the residual std, NaN with two points), ``t_mean``, ``sxx``, ``n`` and ``quantile`` (the
    t-quantile of the interval), from which :func:`band` evaluates the band.
    """
    from scipy import stats

    t, v = np.asarray(days, dtype=float), np.asarray(values, dtype=float)
    n = t.size
    t_mean = float(t.mean())
    sxx = float(np.sum((t - t_mean) ** 2))
    if n < MIN_PASSES or sxx == 0.0:
        raise ValueError(f"a trend needs at least {MIN_PASSES} passes on different dates, got {n} on "
                         f"{np.unique(t).size} date(s)")
    b = float(np.sum((t - t_mean) * (v - v.mean())) / sxx)
    a = float(v.mean() - b * t_mean)
    if n > 2:
        s = float(np.sqrt(np.sum((v - a - b * t) ** 2) / (n - 2)))
        q = float(stats.t.ppf(0.5 + confidence / 2.0, n - 2))
        half = q * s / math.sqrt(sxx)
    else:
        s = q = half = math.nan
    return {"a": a, "b": b, "b_lo": b - half, "b_hi": b + half, "s": s, "t_mean": t_mean, "sxx": sxx, "n": n,
            "quantile": q}


def band(fit: dict, days: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The fitted mean and its confidence band's lower and upper edges at ``days``."""
    days = np.asarray(days, dtype=float)
    mean = fit["a"] + fit["b"] * days
    if not math.isfinite(fit["s"]):
        return mean, mean, mean
    half = fit["quantile"] * fit["s"] * np.sqrt(1.0 / fit["n"] + (days - fit["t_mean"]) ** 2 / fit["sxx"])
    return mean, mean - half, mean + half


def _first_reach(days: np.ndarray, curve: np.ndarray, limit: float) -> float:
    """The first day of ``days`` (increasing) at which ``curve`` reaches ``limit``, linear between; NaN if never."""
    above = np.flatnonzero(curve >= limit)
    if above.size == 0:
        return math.nan
    k = int(above[0])
    if k == 0:
        return float(days[0])
    d0, d1, c0, c1 = days[k - 1], days[k], curve[k - 1], curve[k]
    return float(d0 + (limit - c0) * (d1 - d0) / (c1 - c0))


def _limit_dates(fit: dict, limit_mm: float, first: float, last: float) -> tuple[float, float, float]:
    """The days (from the first pass) at which the fit, its band's upper edge (early) and its lower edge (late)
    reach ``limit_mm``: NaN where they do not within the horizon, or for a slope not above zero."""
    if not fit["b"] > 0:
        return math.nan, math.nan, math.nan
    days = np.linspace(first, last + HORIZON_YEARS * _DAYS_PER_YEAR, _GRID)
    mean, lower, upper = band(fit, days)
    reach = (limit_mm - fit["a"]) / fit["b"]
    return (reach if reach <= days[-1] else math.nan, _first_reach(days, upper, limit_mm),
            _first_reach(days, lower, limit_mm))


def segment_trends(segments: pd.DataFrame, limits, *, confidence: float = 0.9, since=None) -> pd.DataFrame:
    """Each segment's trend per statistic over the passes' dates, and when it reaches each limit.

    Parameters
    ----------
    segments : pandas.DataFrame
        Segments of several passes of one line: :meth:`railmc.History.segments` (``date``,
        ``segment_start``, ``segment_end``, ``D1_std``, ``D1_max`` in mm as ``segments.csv``).
        A segment is named by its start (m, to the centimetre): the passes' segments on one grid.
    limits : railmc.QualityLimits
        The limits (m) the dates are projected to (:data:`TREND_LIMITS`).
    confidence : float
        Of the slope's interval and of the band the early and late dates come from.
    since : date-like, optional
        Only the passes on or after it (a segment maintained then starts a new trend).

    Returns
    -------
    pandas.DataFrame
        One row per segment and statistic with at least :data:`MIN_PASSES` passes on different
        dates, the columns of :data:`TREND_COLUMNS` (``slope_per_year`` and its interval in mm
        a year, ``last_value`` the last pass's, ``fitted_last`` the line's there) and, for each
        limit of the statistic, ``<limit>_limit`` (mm) and the dates ``<limit>_date``,
        ``<limit>_date_early``, ``<limit>_date_late`` (NaT where not reached).
    """
    if not isinstance(segments, pd.DataFrame):
        raise TypeError(f"segments must be a pandas.DataFrame (History.segments), got {type(segments).__name__}")
    missing = [c for c in ("date", "segment_start", "segment_end", *TREND_STATISTICS) if c not in segments]
    if missing:
        raise ValueError(f"segments lacks the column(s) {missing}: give History.segments() of a line")
    if not (isinstance(confidence, float) and 0.0 < confidence < 1.0):
        raise ValueError(f"confidence must be a float between 0 and 1, got {confidence!r}")
    if "line" in segments and segments["line"].nunique() > 1:
        raise ValueError(f"segments of {segments['line'].nunique()} lines: trends are of one line (give line=)")
    frame = segments.copy()
    frame["date"] = pd.to_datetime(frame["date"])
    if since is not None:
        frame = frame[frame["date"] >= pd.Timestamp(since)]
    if frame.empty:
        return pd.DataFrame(columns=list(TREND_COLUMNS))
    origin = frame["date"].min()
    frame["day"] = (frame["date"] - origin).dt.days.astype(float)
    frame["key"] = np.round(frame["segment_start"].astype(float), 2)
    rows = []
    for key, group in frame.groupby("key", sort=True):
        for statistic in TREND_STATISTICS:
            g = group[np.isfinite(group[statistic].astype(float))].sort_values("day")
            if g["day"].nunique() < MIN_PASSES:
                continue
            days, values = g["day"].to_numpy(), g[statistic].to_numpy(dtype=float)
            fit = fit_trend(days, values, confidence)
            first, last = float(days.min()), float(days.max())
            row = {"segment_start": float(key), "segment_end": float(g["segment_end"].max()),
                   "statistic": statistic, "passes": int(len(g)), "first_date": origin + pd.Timedelta(days=first),
                   "last_date": origin + pd.Timedelta(days=last), "last_value": float(values[-1]),
                   "fitted_last": fit["a"] + fit["b"] * last, "slope_per_year": fit["b"] * _DAYS_PER_YEAR,
                   "slope_per_year_lo": fit["b_lo"] * _DAYS_PER_YEAR,
                   "slope_per_year_hi": fit["b_hi"] * _DAYS_PER_YEAR, "residual_std": fit["s"]}
            for name, field in TREND_LIMITS[statistic].items():
                limit_mm = _MM * float(getattr(limits, field))
                row[f"{name}_limit"] = limit_mm
                for suffix, day in zip(("date", "date_early", "date_late"),
                                       _limit_dates(fit, limit_mm, first, last)):
                    row[f"{name}_{suffix}"] = origin + pd.Timedelta(days=day) if math.isfinite(day) else pd.NaT
            rows.append(row)
    out = pd.DataFrame(rows)
    if out.empty:
        return pd.DataFrame(columns=list(TREND_COLUMNS))
    for column in out.columns:
        if column.endswith(("_date", "_date_early", "_date_late")):
            out[column] = pd.to_datetime(out[column]).dt.floor("D")
    return out
