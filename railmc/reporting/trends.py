"""Trends of a line's segments over repeated passes: ``trends.csv`` and ``trends.png`` (and ``.svg``).

Reads a history's segments (:meth:`railmc.History.segments`) and their trends
(:func:`railmc.quality.trends.segment_trends`), never the inference: the table as it is, and a
figure of the segments that reach a limit first, each with its passes' values over the dates,
the fitted line and its confidence band of the mean carried to the latest projected date, and
the limits.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..io import atomic_output
from ..quality.trends import TREND_LIMITS, band, fit_trend
from .figures import new_figure, no_data, save_figure

__all__ = ["TREND_FILES", "FIGURE_SEGMENTS", "first_to_reach", "fig_trends", "write_trends"]

#: The files :func:`write_trends` writes.
TREND_FILES = ("trends.csv", "trends.png", "trends.svg")
#: How many segments the figure draws: those that reach a limit first.
FIGURE_SEGMENTS = 6
_LIMIT_COLOURS = {"alert": "#e6a700", "intervention": "#d9480f", "immediate_action": "#a50f15"}


def first_to_reach(trends: pd.DataFrame, statistic: str = "D1_max", n: int = FIGURE_SEGMENTS) -> pd.DataFrame:
    """The ``n`` rows of ``statistic`` whose fit reaches its lowest limit not yet reached first (then the steepest)."""
    rows = trends[trends["statistic"] == statistic].copy()
    if rows.empty:
        return rows
    names = list(TREND_LIMITS[statistic])
    reached = [rows[f"{name}_date"].where(rows[f"{name}_date"] > rows["last_date"]) for name in names]
    rows["_next"] = pd.concat(reached, axis=1).min(axis=1)
    return (rows.sort_values(["_next", "slope_per_year"], ascending=[True, False], na_position="last")
            .head(n).drop(columns="_next"))


def fig_trends(segments: pd.DataFrame, trends: pd.DataFrame, statistic: str = "D1_max",
               n: int = FIGURE_SEGMENTS):
    """The passes' ``statistic`` of the segments that reach a limit first, with their fits and bands."""
    chosen = first_to_reach(trends, statistic, n)
    cols = 3 if len(chosen) > 2 else max(len(chosen), 1)
    rows = max(int(np.ceil(len(chosen) / cols)), 1)
    fig, axes = new_figure(rows, cols, figsize=(4.0 * cols, 2.8 * rows))
    frame = segments.assign(date=pd.to_datetime(segments["date"]))
    origin = frame["date"].min()
    for ax in axes.flat[len(chosen):]:
        ax.set_axis_off()
    if chosen.empty:
        no_data(axes[0, 0], f"no segment with {statistic} on two dates or more")
        return fig
    for ax, (_, row) in zip(axes.flat, chosen.iterrows()):
        own = frame[np.round(frame["segment_start"].astype(float), 2) == row["segment_start"]]
        own = own[np.isfinite(own[statistic].astype(float))]
        days = (own["date"] - origin).dt.days.to_numpy(dtype=float)
        fit = fit_trend(days, own[statistic].to_numpy(dtype=float))
        ends = [row[f"{name}_date"] for name in TREND_LIMITS[statistic] if pd.notna(row[f"{name}_date"])]
        last = max([row["last_date"], *[d for d in ends if d > row["last_date"]]][:2])
        grid = np.linspace(days.min(), max((last - origin).days, days.max()), 200)
        mean, lower, upper = band(fit, grid)
        when = origin + pd.to_timedelta(grid, unit="D")
        ax.fill_between(when, lower, upper, color="C0", alpha=0.2, lw=0, label="90 % band of the trend")
        ax.plot(when, mean, color="C0", lw=1.2, label="trend")
        ax.plot(own["date"], own[statistic], "o", color="k", ms=3, label="passes")
        for name in TREND_LIMITS[statistic]:
            limit = row[f"{name}_limit"]
            if limit <= 1.3 * max(float(np.nanmax(upper)), float(own[statistic].max())):
                ax.axhline(limit, color=_LIMIT_COLOURS[name], lw=1, ls="--", label=f"{name.replace('_', ' ')} limit")
        ax.set_title(f"{row['segment_start']:g}-{row['segment_end']:g} m: {row['slope_per_year']:+.2f} mm/year",
                     fontsize=9)
        ax.set_ylabel(f"{statistic.replace('_', ' ')} (mm)")
        ax.tick_params(axis="x", labelrotation=30, labelsize=7)
    axes.flat[0].legend(fontsize=7, loc="upper left")
    fig.suptitle(f"{statistic.replace('_', ' ')} of the segments that reach a limit first", fontsize=10)
    return fig


def write_trends(segments: pd.DataFrame, trends: pd.DataFrame, out_dir, *, overwrite: bool = False) -> dict:
    """Write ``trends.csv`` (dates as YYYY-MM-DD) and the figure into ``out_dir``; returns their paths.

    Written beside ``out_dir`` first and moved in together (:func:`railmc.io.atomic_output`
    with ``merge=True``); existing files of these names are refused (FileExistsError) unless
    ``overwrite``.
    """
    out_dir = Path(out_dir)
    existing = [str(out_dir / name) for name in TREND_FILES if (out_dir / name).exists()]
    if existing and not overwrite:
        raise FileExistsError(f"{', '.join(existing)} exist{'s' if len(existing) == 1 else ''}: replace with "
                              "--overwrite")
    with atomic_output(out_dir, merge=True) as tmp:
        trends.to_csv(tmp / "trends.csv", index=False, date_format="%Y-%m-%d", float_format="%.6g")
        save_figure(fig_trends(segments, trends), tmp, "trends")
    return {name: out_dir / name for name in TREND_FILES}
