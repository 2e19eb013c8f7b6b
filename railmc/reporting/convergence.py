"""The report's convergence of the Monte Carlo estimates: how many tests each answer needs.

From :mod:`railmc.studies.convergence`, for every metric of
:data:`~railmc.studies.convergence.DEFAULT_METRICS` the store holds: the running mean over
the ok tests and its 90 % bootstrap interval, and per level and method the tests the study
has, the relative half-width they reach and the tests needed for +-10 %. Not the solvers'
convergence, which the report's "What was run" says in one line
(:func:`railmc.reporting.sections.solver_convergence_text`).

- :func:`convergence_results`: the running and tests-needed Datasets of each metric;
- :func:`convergence_table`: ``convergence.csv``, a row per metric, level and method;
- :func:`fig_convergence`: the running mean and its interval against the number of tests,
  a panel per level (per cell of the other dims but ``method``), a line per method, and
  below each the relative half-width against the target;
- :func:`convergence_section`: the report's section.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import xarray as xr
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, LogLocator, MaxNLocator, NullFormatter

from ..studies.convergence import (
    DEFAULT_HALF_WIDTH,
    DEFAULT_METRICS,
    RUNNING_DIM,
    running_statistics,
    tests_needed_from,
)
from ..studies.store import UNTIL_ATTR
from .document import Block
from .figures import new_figure, no_data
from .results import level_label

__all__ = ["METRIC_LABELS", "convergence_results", "convergence_table", "fig_convergence", "fig_tests_needed",
           "convergence_section"]

#: How the report names the metrics of :data:`~railmc.studies.convergence.DEFAULT_METRICS`, with their units.
METRIC_LABELS = {"rms_error": ("RMS error", "mm"), "D1_error_std": ("D1 error SD", "mm"),
                 "ssd_error": ("SSD error", "mm²/m")}
#: The report's file stem of the figure and of the table.
STEM = "convergence"
#: The stem of :func:`fig_tests_needed`, drawn where a study has too many cells for a panel each.
NEEDED_STEM = "tests_needed"
#: A panel's running statistics are drawn on a log scale when its intervals span more than this factor.
SPAN = 10.0


def _label(metric: str, units: str = "") -> tuple[str, str]:
    return METRIC_LABELS.get(metric, (metric, units))


def convergence_results(ds: xr.Dataset) -> dict[str, tuple[xr.Dataset, xr.Dataset]]:
    """Per metric of :data:`~railmc.studies.convergence.DEFAULT_METRICS` the store holds: (running, tests needed).

    ``ds`` is the store's Dataset with every method (or one, its ``method`` a scalar
    coordinate, which is made a dim of one); the defaults of
    :func:`~railmc.studies.convergence.running_statistics` and
    :func:`~railmc.studies.convergence.tests_needed_from`, whose target half-width is the
    one the store's run was told (``railmc run --until``: the store's ``until_half_width``
    attribute), or the default where it was not.
    """
    half_width = float(ds.attrs.get(UNTIL_ATTR, DEFAULT_HALF_WIDTH))
    if "method" not in ds.dims and "method" in ds.coords:
        ds = ds.expand_dims("method")
    out = {}
    for metric in DEFAULT_METRICS:
        if metric in ds:
            running = running_statistics(ds, metric)
            out[metric] = (running, tests_needed_from(running, half_width))
    return out


def _rows_dims(needed: xr.Dataset) -> list[str]:
    """The cell dims in the table's order: the factors, then ``uncertainty``, then ``method``."""
    dims = [str(d) for d in needed["tests"].dims]
    last = [d for d in ("uncertainty", "method") if d in dims]
    return [d for d in dims if d not in last] + last


def convergence_table(results: dict[str, tuple[xr.Dataset, xr.Dataset]]) -> pd.DataFrame:
    """``convergence.csv``: a row per metric and cell (the factors, the level, the method).

    Columns ``metric``, ``units``, the cell's dims (``uncertainty`` as the relative std),
    ``cases`` (ok), ``tests`` (ok, the metric finite), ``statistic`` (its name), ``value``,
    ``ci_low``, ``ci_high`` (the interval of every test), ``relative_half_width`` reached,
    ``target``, ``met``, ``tests_needed`` (empty where no estimate) and ``estimated`` (the
    tests needed are extrapolated).
    """
    frames = []
    for metric, (_, needed) in results.items():
        dims = _rows_dims(needed)
        cells = needed.transpose(*dims)
        index = pd.MultiIndex.from_product([cells[d].values for d in dims], names=dims) if dims else None
        columns = {"metric": metric, "units": needed.attrs.get("units", "")}
        frame = pd.DataFrame(index=index if index is not None else [0])
        for name, value in columns.items():
            frame[name] = value
        frame = frame.reset_index() if dims else frame.reset_index(drop=True)
        for name in ("cases", "tests"):
            frame[name] = cells[name].values.ravel()
        frame["statistic"] = needed.attrs.get("statistic", "")
        for column, name in (("value", "statistic"), ("ci_low", "lo"), ("ci_high", "hi"),
                             ("relative_half_width", "relative_half_width")):
            frame[column] = cells[name].values.ravel()
        frame["target"] = needed.attrs.get("half_width")
        frame["met"] = cells["met"].values.ravel()
        frame["tests_needed"] = pd.array([None if not np.isfinite(v) else int(v)
                                          for v in cells["tests_needed"].values.ravel()], dtype="Int64")
        frame["estimated"] = cells["estimated"].values.ravel()
        frames.append(frame[["metric", "units", *dims] + [c for c in frame if c not in ("metric", "units", *dims)]])
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def primary_metric(results: dict[str, tuple[xr.Dataset, xr.Dataset]]) -> str | None:
    """The first metric of the results defined on some case (None when there is none)."""
    defined = [m for m, (_, needed) in results.items() if int(needed["tests"].sum()) > 0]
    return defined[0] if defined else (next(iter(results)) if results else None)


def _panel_title(running: xr.Dataset, dims: list[str], index: tuple) -> str:
    parts = []
    for d, i in zip(dims, index):
        value = running[d].values[i]
        parts.append(f"{level_label(value)} uncertainty" if d == "uncertainty" else f"{d} = {value}")
    return ", ".join(parts)


def _log_axis(ax) -> None:
    """A log y axis labelled in plain numbers (0.2, 1, 5, not powers of ten)."""
    ax.set_yscale("log")
    ax.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda value, _: f"{value:g}"))
    ax.yaxis.set_minor_formatter(NullFormatter())


def fig_convergence(running: xr.Dataset, needed: xr.Dataset, study_name: str = "") -> Figure:
    """The running statistic and its interval against the number of ok tests, a panel per level, a line per method.

    Below each panel, the interval's relative half-width (%, log scale, from 2 tests: that
    of one test is 0) with the target dashed and, where it is met, a dot at the tests
    needed. ``running`` and ``needed`` are those of one metric
    (:func:`convergence_results`).
    """
    dims = [str(d) for d in running["tests"].dims if d != "method"]
    panels = list(np.ndindex(*[running.sizes[d] for d in dims]))
    ncols = min(len(panels), 3)
    prows = math.ceil(len(panels) / ncols)
    fig, axes = new_figure(2 * prows, ncols, figsize=(4.4 * ncols, 0.9 + 5.2 * prows), sharex=True)
    metric = running.attrs.get("metric", "")
    name, units = _label(metric, running.attrs.get("units", ""))
    statistic = running.attrs.get("statistic", "mean")
    confidence = 100 * float(running.attrs.get("confidence", 0.9))
    target = 100 * float(needed.attrs.get("half_width", 0.1))
    methods = [str(m) for m in np.atleast_1d(running["method"].values)] if "method" in running.coords else [""]
    n = np.asarray(running[RUNNING_DIM].values, dtype=float)
    legend = False
    for p, index in enumerate(panels):
        top, bottom = axes[2 * (p // ncols), p % ncols], axes[2 * (p // ncols) + 1, p % ncols]
        panel = running.isel(dict(zip(dims, index)))
        needs = needed.isel(dict(zip(dims, index)))
        drawn = False
        for m, label in enumerate(methods):
            cell = panel.isel(method=m) if "method" in panel.dims else panel
            need = needs.isel(method=m) if "method" in needs.dims else needs
            value = np.asarray(cell["statistic"].values, dtype=float)
            if not np.isfinite(value).any():
                continue
            drawn = True
            colour = f"C{m % 10}"
            top.plot(n, value, color=colour, lw=1.4, label=label or None)
            top.fill_between(n, cell["lo"].values, cell["hi"].values, color=colour, alpha=0.18, lw=0)
            width = 100 * np.asarray(cell["relative_half_width"].values, dtype=float)
            width[n < 2] = np.nan
            width[width <= 0] = np.nan  # identical values: nothing to draw on a log scale
            bottom.plot(n, width, color=colour, lw=1.2, label=label or None)
            k = float(need["tests_needed"])
            if bool(need["met"]) and np.isfinite(width[int(k) - 1]):
                bottom.plot([k], [width[int(k) - 1]], "o", color=colour, ms=5)
        title = _panel_title(running, dims, index)
        top.set_title(f"{chr(97 + p) if p < 26 else p}) {title}", loc="left", fontsize="medium")
        top.set_ylabel(f"{statistic} {name} ({units})" if units else f"{statistic} {name}")
        bottom.set_ylabel(f"{confidence:g} % interval half-width (% of the {statistic})")
        bottom.set_xlabel("Number of ok tests n")
        top.set_xlabel("Number of ok tests n")
        bottom.axhline(target, color="k", ls="--", lw=1, label=f"target {target:g} %")
        for ax in (top, bottom):
            ax.grid(alpha=0.3)
            ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        values = np.asarray(panel["lo"].values, dtype=float)
        values = values[np.isfinite(values)]
        if values.size and values.min() > 0 and np.nanmax(panel["hi"].values) > SPAN * values.min():
            _log_axis(top)  # methods of errors orders of magnitude apart
        widths = 100 * np.asarray(panel["relative_half_width"].values, dtype=float)[..., 1:]
        widths = widths[np.isfinite(widths) & (widths > 0)]
        if drawn and widths.size:
            _log_axis(bottom)  # from half the target to twice it at least: the target in sight, a few labels
            bottom.set_ylim(min(widths.min(), target / 2) / 1.2, max(widths.max(), 2 * target) * 1.2)
        if not drawn:
            no_data(top)
            no_data(bottom)
        if drawn and not legend:  # the first panel with lines names them
            top.legend(fontsize="small", loc="best")
            bottom.legend(fontsize="small", loc="best")
            legend = True
    for p in range(len(panels), prows * ncols):
        axes[2 * (p // ncols), p % ncols].remove()
        axes[2 * (p // ncols) + 1, p % ncols].remove()
    fig.suptitle("Convergence of the Monte Carlo estimates" + (f", study {study_name}" if study_name else "")
                 + f"\nrunning {statistic} of the {name} over the first n ok tests and its {confidence:g} % bootstrap "
                   "interval")
    return fig


def fig_tests_needed(table: pd.DataFrame, study_name: str = "") -> Figure:
    """The tests each (cell, level, method) needs for the target, a panel per metric: a study of many cells at a glance.

    A column of points per level and method, a point per cell of the factors: filled where
    the study's tests met the target (the tests needed, as measured), hollow where the tests
    needed are an estimate; the tests the study ran as a dotted line. ``table`` is
    :func:`convergence_table`.
    """
    metrics = list(dict.fromkeys(table["metric"]))
    fig, axes = new_figure(1, max(1, len(metrics)), figsize=(4.6 * max(1, len(metrics)), 4.6), sharey=True)
    methods = list(dict.fromkeys(table["method"])) if "method" in table else [""]
    levels = list(dict.fromkeys(table["uncertainty"]))
    width = 0.8 / len(methods)
    for ax, metric in zip(axes[0], metrics):
        rows = table[(table["metric"] == metric) & table["tests_needed"].notna()]
        for m, method in enumerate(methods):
            mine = rows[rows["method"] == method] if method else rows
            colour = f"C{m % 10}"
            for i, level in enumerate(levels):
                cells = mine[mine["uncertainty"] == level]
                if cells.empty:
                    continue
                # the cells spread evenly across the method's slot, in the table's order (deterministic)
                x = i - 0.4 + width * (m + 0.5) + width * 0.7 * (np.linspace(-0.5, 0.5, len(cells))
                                                                  if len(cells) > 1 else np.zeros(1))
                need = cells["tests_needed"].astype(float).to_numpy()
                met = cells["met"].to_numpy(dtype=bool)
                ax.scatter(x[met], need[met], s=16, color=colour, label=method if i == 0 else None)
                ax.scatter(x[~met], need[~met], s=16, facecolors="none", edgecolors=colour,
                           label=f"{method} (estimate)" if i == 0 and method else None)
        ran = table.loc[table["metric"] == metric, "tests"]
        if len(ran):
            ax.axhline(float(ran.max()), color="k", ls=":", lw=1, label=f"tests run ({int(ran.max())})")
        ax.set_xticks(range(len(levels)), [level_label(float(v)) for v in levels])
        ax.set_xlabel("Uncertainty level")
        ax.set_title(f"{_label(metric)[0]}", loc="left", fontsize="medium")
        ax.grid(alpha=0.3)
        if rows["tests_needed"].notna().any():
            _log_axis(ax)
        else:
            no_data(ax)
    axes[0, 0].set_ylabel("Tests needed for the target")
    if axes[0, 0].get_legend_handles_labels()[0]:
        axes[0, 0].legend(fontsize="small", loc="best")
    target = 100 * float(table["target"].iloc[0]) if len(table) else 100 * DEFAULT_HALF_WIDTH
    fig.suptitle(f"Tests each estimate needs for ±{target:g} %" + (f", study {study_name}" if study_name else "")
                 + "\na point per cell of the factors; hollow: an estimate beyond the tests run")
    return fig


def _needed_text(row) -> str:
    if pd.isna(row["tests_needed"]):
        return "n/a"
    return f"about {int(row['tests_needed'])} (estimate)" if row["estimated"] else str(int(row["tests_needed"]))


def _cell_columns(table: pd.DataFrame) -> list[str]:
    """The columns of the cells' dims: those between ``units`` and ``cases``."""
    columns = list(table.columns)
    return columns[columns.index("units") + 1:columns.index("cases")]


def _cell_text(row, dims) -> str:
    return ", ".join(level_label(row[d]) if d == "uncertainty" else str(row[d]) for d in dims)


def _shown(table: pd.DataFrame, metric: str) -> pd.DataFrame:
    """The rows of one metric as the report prints them."""
    rows = table[table["metric"] == metric]
    name, units = _label(metric, str(rows["units"].iloc[0]))
    statistic, target = str(rows["statistic"].iloc[0]), float(rows["target"].iloc[0])
    out = pd.DataFrame({d: [level_label(v) for v in rows[d]] if d == "uncertainty" else rows[d].to_numpy()
                        for d in _cell_columns(table)})
    out["tests"] = rows["tests"].to_numpy()
    out[f"{statistic} ({units})"] = rows["value"].to_numpy()
    out[f"interval ({units})"] = [f"{lo:.4g} to {hi:.4g}" if np.isfinite(lo) else "n/a"
                                  for lo, hi in zip(rows["ci_low"], rows["ci_high"])]
    out["half-width"] = [f"{100 * r:.3g} %" if np.isfinite(r) else "n/a" for r in rows["relative_half_width"]]
    out[f"tests for {100 * target:g} %"] = [_needed_text(row) for _, row in rows.iterrows()]
    return out


def _summary(table: pd.DataFrame, metric: str) -> str:
    """In how many cells one metric meets the target, and the most tests it needs (and where)."""
    rows = table[(table["metric"] == metric) & (table["tests"] > 0)]
    name = _label(metric)[0]
    if not len(rows):
        return (f"The {name} has no value on any ok case (a band longer than the section, or a method that failed on "
                "every case): it has nothing to converge.")
    dims = _cell_columns(table)
    met = rows[rows["met"]]
    if len(met) == len(rows):
        worst = rows.loc[rows["tests_needed"].astype(float).idxmax()]
        return (f"The {name} meets the target in all {len(rows)} cells, from {int(worst['tests_needed'])} tests at "
                f"most ({_cell_text(worst, dims)}).")
    text = f"The {name} meets the target in {len(met)} of {len(rows)} cells"
    needing = rows[~rows["met"] & rows["tests_needed"].notna()]
    if len(needing):
        worst = needing.loc[needing["tests_needed"].astype(float).idxmax()]
        text += (f"; the most tests needed are about {int(worst['tests_needed'])} (an estimate; "
                 f"{_cell_text(worst, dims)})")
    return text + "."


def convergence_section(results: dict[str, tuple[xr.Dataset, xr.Dataset]], table: pd.DataFrame) -> list[Block]:
    """The report's section: how the tests needed are found, the figure, the primary metric's table, a summary.

    ``results`` are :func:`convergence_results`, ``table`` their :func:`convergence_table`.
    """
    blocks: list[Block] = [("h2", "Convergence of the Monte Carlo estimates")]
    primary = primary_metric(results)
    if primary is None:
        return blocks + [("p", "The store holds none of the metrics whose convergence the report measures "
                               f"({', '.join(DEFAULT_METRICS)}).")]
    attrs = results[primary][1].attrs
    target, statistic = 100 * float(attrs["half_width"]), str(attrs["statistic"])
    confidence = 100 * float(attrs["confidence"])
    name = _label(primary)[0]
    metrics = list(dict.fromkeys(table["metric"]))
    blocks += [
        ("p", "How many tests a level's answer needs is itself a result. For each level and method: the running "
              f"{statistic} of the {name} over the first n ok tests (in test order; failed cases and missing values "
              f"left out) and its {confidence:g} % percentile-bootstrap interval ({attrs['bootstrap']} resamples, "
              f"seeded by {attrs['seed']} and n, so that the interval at n depends on those n values alone, not on "
              f"the tests that follow). The answer is known to ±{target:g} % when the interval's half-width is at "
              f"most {target:g} % of the {statistic}; the tests needed are the first n from which it is so at every "
              f"n up to the study's tests (at least {attrs['min_tests']}). Where the study's tests do not reach it, "
              f"the tests needed are an estimate, marked so: n (reached / {target / 100:g})², the half-width taken "
              "to fall as 1/√n. This is the convergence of the study's estimates, not of a solver (for which see "
              f"What was run). Table, with every metric ({', '.join(f'`{m}`' for m in metrics)}): "
              f"[{STEM}.csv]({STEM}.csv)."),
        ("figure", STEM, f"Running {statistic} of the {name} and its {confidence:g} % interval against the number "
                         f"of ok tests, per level and method; below, the interval's half-width against the "
                         f"{target:g} % target"),
        ("table", _shown(table, primary), False),
        ("p", " ".join(_summary(table, m) for m in metrics)),
    ]
    return blocks
