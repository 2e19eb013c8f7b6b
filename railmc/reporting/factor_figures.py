"""The figures of a study with factors: seaborn point plots of the per-case RMS error against the factors.

Each takes :func:`railmc.reporting.factor_tables.factor_cases` of the store and draws, per
method (the hue), the median of the ok cases' RMS errors (point) and their interquartile
range (bar), each case a dot beside; a y axis spanning more than :data:`LOG_RATIO` is
logarithmic. They are drawn as :mod:`railmc.reporting.figures` draws (the Agg canvas, no
pyplot state, nothing random), so that a report of the same results is the same file.

- :func:`fig_rms_by_factor`: against one factor dim's values, a column per level;
- :func:`fig_rms_crossed`: against the level, a row per value of one dim and a column per
  value of another;
- :func:`fig_rms_by_level`: against the level (a store without factors);
- :func:`factor_figures`: the report's figures by file stem.
"""
from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from . import figures as F
from .factor_tables import factor_cases, factor_layout, value_text
from .results import level_label

__all__ = ["LOG_RATIO", "fig_rms_by_factor", "fig_rms_crossed", "fig_rms_by_level", "factor_figures"]

#: Ratio of the largest to the smallest RMS error of a figure beyond which its y axis is logarithmic.
LOG_RATIO = 30.0


def _finite(values) -> np.ndarray:
    v = np.asarray(values, dtype=float)
    return v[np.isfinite(v)]


def _labels(cases: pd.DataFrame, names: list[str], text) -> pd.Series:
    """Each case's value of a dim as ``text(values)``, made once per distinct value."""
    keys = list(zip(*(cases[n].tolist() for n in names)))
    made = {key: text(key) for key in dict.fromkeys(keys)}
    return pd.Series([made[key] for key in keys], index=cases.index, dtype=object)


def _dim_labels(cases: pd.DataFrame, names: list[str]) -> pd.Series:
    """Each case's value of a dim as a tick label (a zip group's values one per line)."""
    return _labels(cases, names, lambda key: "\n".join(value_text(v) for v in key))


def _panel_labels(cases: pd.DataFrame, names: list[str]) -> pd.Series:
    """Each case's value of a dim as a panel's title: ``noise 0.01, speed_kmh 80``."""
    return _labels(cases, names, lambda key: ", ".join(f"{n} {value_text(v)}" for n, v in zip(names, key)))


def _points(ax, data: pd.DataFrame, x: str, order: list[str], methods: list[str]) -> None:
    """Median and IQR of the RMS error per x and method (seaborn point plot), the cases as dots beside."""
    import seaborn as sns

    dodge = 0.4 if len(methods) > 1 else False
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        # jitter=False: seaborn's jitter draws from numpy's global state, which would change the file every run
        sns.stripplot(data=data, x=x, y="rms_error", hue="method", order=order, hue_order=methods, dodge=bool(dodge),
                      jitter=False, size=3, alpha=0.35, legend=False, ax=ax, palette="tab10")
        sns.pointplot(data=data, x=x, y="rms_error", hue="method", order=order, hue_order=methods,
                      estimator="median", errorbar=("pi", 50), dodge=dodge, capsize=0.12, markersize=5,
                      linewidth=1.2, ax=ax, palette="tab10", seed=0)


def _finish(fig: Figure, axes, data: pd.DataFrame, title: str) -> None:
    """Shared y scale (log when the errors span more than :data:`LOG_RATIO`), one legend beside the panels, the
    title."""
    values = _finite(data["rms_error"]) if len(data) else np.array([])
    values = values[values > 0]
    log = values.size > 1 and values.max() / values.min() > LOG_RATIO
    handles: list = []
    labels: list = []
    for ax in axes.ravel():
        if log and ax.has_data():
            ax.set_yscale("log")
        ax.grid(axis="y", alpha=0.3)
        if ax.get_legend() is not None:
            if not handles:
                handles, labels = ax.get_legend_handles_labels()
            ax.get_legend().remove()
    if handles:
        fig.legend(handles, labels, title="method", loc="outside right center", fontsize="small")
    fig.suptitle(title)


def _usable(cases: pd.DataFrame) -> pd.DataFrame:
    return cases[cases["result"] & np.isfinite(cases["rms_error"].to_numpy(dtype=float))]


def _methods(cases: pd.DataFrame) -> list[str]:
    return [str(m) for m in dict.fromkeys(cases["method"])]


def _panel(ax, at: pd.DataFrame, x: str, order: list, methods: list) -> None:
    """One panel: the cases' points per method along ``x`` in ``order``, or the axis saying it has no data."""
    if len(at):
        _points(ax, at, x, order, methods)
    else:
        ax.set_xticks(range(len(order)), order)
        F.no_data(ax)


def fig_rms_by_factor(cases: pd.DataFrame, names: list[str], study_name: str = "") -> Figure:
    """The per-case RMS error against one factor dim's values: a column per level, hue the method.

    ``cases`` is :func:`factor_cases`; ``names`` the dim's factors (a zip group's several).
    Points: the median over the ok cases with a result, bars their interquartile range,
    dots each case.
    """
    levels = list(dict.fromkeys(cases["uncertainty"]))
    methods = _methods(cases)
    x = _dim_labels(cases, names)
    order = list(dict.fromkeys(x))
    data = _usable(cases.assign(_x=x))
    fig, axes = F.new_figure(1, len(levels), figsize=(1.2 + 3.4 * len(levels), 4.4), sharey=True)
    for k, level in enumerate(levels):
        ax = axes[0, k]
        _panel(ax, data[data["uncertainty"] == level], "_x", order, methods)
        ax.set_title(f"uncertainty {level_label(level)}", fontsize="medium")
        ax.set_xlabel(" / ".join(names))
        ax.set_ylabel("RMS error (mm)" if k == 0 else "")
    _finish(fig, axes, data, f"RMS error by {' / '.join(names)}, study {study_name}\nmedian and IQR of the ok "
                             "cases per method")
    return fig


def fig_rms_crossed(cases: pd.DataFrame, rows: list[str], cols: list[str], study_name: str = "") -> Figure:
    """The per-case RMS error against the level, a row per value of one dim and a column per value of another.

    ``rows`` and ``cols``: the two dims' factors. Each panel pools the cases of every value
    of the other factors; hue the method.
    """
    methods = _methods(cases)
    levels = list(dict.fromkeys(cases["uncertainty"]))
    order = [level_label(v) for v in levels]
    data = cases.assign(_level=[level_label(v) for v in cases["uncertainty"]], _row=_panel_labels(cases, rows),
                        _col=_panel_labels(cases, cols))
    row_values, col_values = list(dict.fromkeys(data["_row"])), list(dict.fromkeys(data["_col"]))
    usable = _usable(data)
    fig, axes = F.new_figure(len(row_values), len(col_values),
                             figsize=(1.2 + 3.2 * len(col_values), 0.8 + 2.8 * len(row_values)), sharey=True)
    for r, row_value in enumerate(row_values):
        for c, col_value in enumerate(col_values):
            ax = axes[r, c]
            _panel(ax, usable[(usable["_row"] == row_value) & (usable["_col"] == col_value)], "_level", order,
                   methods)
            ax.set_title(f"{row_value}; {col_value}", fontsize="small")
            ax.set_xlabel("uncertainty level" if r == len(row_values) - 1 else "")
            ax.set_ylabel("RMS error (mm)" if c == 0 else "")
    _finish(fig, axes, usable, f"RMS error by {' / '.join(rows)} (rows) and {' / '.join(cols)} (columns), study "
                               f"{study_name}\nmedian and IQR of the ok cases per method")
    return fig


def fig_rms_by_level(cases: pd.DataFrame, study_name: str = "") -> Figure:
    """The per-case RMS error against the level, hue the method (a store without factors)."""
    methods = _methods(cases)
    levels = list(dict.fromkeys(cases["uncertainty"]))
    order = [level_label(v) for v in levels]
    data = _usable(cases.assign(_level=[level_label(v) for v in cases["uncertainty"]]))
    fig, axes = F.new_figure(figsize=(7, 4.4))
    ax = axes[0, 0]
    _panel(ax, data, "_level", order, methods)
    ax.set_xlabel("uncertainty level")
    ax.set_ylabel("RMS error (mm)")
    _finish(fig, axes, data, f"RMS error by uncertainty level, study {study_name}\nmedian and IQR of the ok cases "
                             "per method")
    return fig


def factor_figures(ds, cases: pd.DataFrame | None = None) -> dict[str, Figure]:
    """Every figure of the report by file stem: ``rms_by_<dim>`` per factor dim, ``rms_<dim1>_<dim2>`` with two
    or more, ``rms_by_level`` without factors."""
    cases = factor_cases(ds) if cases is None else cases
    layout = factor_layout(ds)
    name = str(ds.attrs.get("study_name", ""))
    if not layout:
        return {"rms_by_level": fig_rms_by_level(cases, name)}
    figures = {f"rms_by_{dim}": fig_rms_by_factor(cases, names, name) for dim, names in layout}
    if len(layout) >= 2:
        (first, first_names), (second, second_names) = layout[0], layout[1]
        figures[f"rms_{first}_{second}"] = fig_rms_crossed(cases, first_names, second_names, name)
    return figures
