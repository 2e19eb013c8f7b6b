"""The tables of a study with factors (or a profile per case): its cases, and their statistics per cell and factor.

A factored store (:mod:`railmc.studies.factors`) holds a dim per factor (a ``zip`` group's
factors share one) before the usual ``method``, ``uncertainty`` and ``test``; its attribute
``factor_dims`` lists them (:func:`factor_layout`). :func:`factor_cases` flattens the store
to one row per case and method; the tables group those rows:

- :func:`factor_summary` (``factors.csv``): per cell, level and method;
- :func:`factor_table` (``factor_<dim>.csv``): per value of one factor dim, level and
  method, every other factor pooled;
- :func:`methods_side_by_side`: per cell and level, each method's median RMS error.

Every statistic is over the ok cases on which the method has a result (a method that
failed on an ok case has NaN values and a ``method_error``; it does not count there).
"""
from __future__ import annotations

import json

import numpy as np
import pandas as pd
import xarray as xr

__all__ = ["FACTOR_METRICS", "SUMMARY_COLUMNS", "TABLE_VARIABLES", "is_factor_store", "factor_layout",
           "factor_names", "value_text", "factor_cases", "factor_summary", "factor_table", "methods_side_by_side",
           "factor_tables"]

#: Per-case metrics the tables summarise (store variables).
FACTOR_METRICS = ("rms_error", "D1_error_std", "ssd_error", "coverage")
#: Columns of the statistics of a group of cases (:func:`factor_summary`, :func:`factor_table`).
SUMMARY_COLUMNS = ("tests", "ok", "failed", "method_failed", "rms_error_median", "rms_error_mean", "rms_error_iqr",
                   "D1_error_std_median", "ssd_error_median", "coverage_median", "stopped_short")
#: Variables the tables read (the profiles stay in the store).
TABLE_VARIABLES = ("status", "error", "method_error", "converged", "n_tests", "profile_length", *FACTOR_METRICS)


# -- the store's factors and cases -----------------------------------------------------------

def is_factor_store(ds: xr.Dataset) -> bool:
    """Whether a study store has factors or a profile per case (the attribute ``factor_dims``): this report's kind."""
    return "factor_dims" in ds.attrs


def factor_layout(ds: xr.Dataset) -> list[tuple[str, list[str]]]:
    """The factor dims of a store: each dim's name and the factors along it (a zip group's several, its own first)."""
    return [(str(dim), [str(n) for n in names]) for dim, names in json.loads(ds.attrs.get("factor_dims", "[]"))]


def factor_names(layout) -> list[str]:
    """Every factor of a layout (:func:`factor_layout`), dim by dim."""
    return [name for _, names in layout for name in names]


def value_text(value) -> str:
    """A factor's value as the report writes it."""
    if isinstance(value, (float, np.floating)):
        return f"{float(value):g}"
    return str(value.item() if isinstance(value, np.generic) else value)


def _finite(values) -> np.ndarray:
    v = np.asarray(values, dtype=float)
    return v[np.isfinite(v)]


def factor_cases(ds) -> pd.DataFrame:
    """Every case of a factored store (status other than ``unused``), one row per method.

    Parameters
    ----------
    ds : xarray.Dataset
        A study store with ``factor_dims`` (:func:`is_factor_store`), every method.

    Returns
    -------
    pandas.DataFrame
        Columns: each factor (the coordinate's value; a zip group's factors each), ``uncertainty``
        (relative std), ``method``, ``test``, ``status``, ``method_error`` (``""`` when the
        method has a result), ``result`` (the case is ok and the method has a result), the
        metrics of :data:`FACTOR_METRICS` (mm; SSD mm²/m; coverage a fraction) and
        ``converged`` (1, 0 when a solver stage stopped short, NaN: not recorded). Rows in
        the order of the factor dims, then level, method and test.
    """
    layout = factor_layout(ds)
    dims = [dim for dim, _ in layout]
    order = (*dims, "uncertainty", "method", "test")
    shape = tuple(int(ds.sizes[d]) for d in order)
    index = np.indices(shape).reshape(len(order), -1)
    ref = ds["rms_error"]

    def along(name, dtype=None):
        da = ds[name]
        values = da.broadcast_like(ref).transpose(*order).values
        return np.asarray(values, dtype=dtype).ravel()

    columns: dict[str, np.ndarray] = {}
    for (_, names), k in zip(layout, index):
        for name in names:
            columns[name] = np.asarray(ds[name].values)[k]
    columns["uncertainty"] = np.asarray(ds["uncertainty"].values, dtype=float)[index[-3]]
    columns["method"] = np.asarray([str(m) for m in ds["method"].values], dtype=object)[index[-2]]
    columns["test"] = np.asarray(ds["test"].values)[index[-1]]
    status = along("status").astype(str)
    columns["status"] = status
    errors = (np.array([str(v) for v in along("method_error")], dtype=object) if "method_error" in ds
              else np.full(status.size, "", dtype=object))
    columns["method_error"] = errors
    columns["result"] = (status == "ok") & (errors == "")
    for name in (*FACTOR_METRICS, "converged"):
        columns[name] = along(name, float) if name in ds else np.full(status.size, np.nan)
    cases = pd.DataFrame(columns)
    return cases[cases["status"] != "unused"].reset_index(drop=True)


def _statistics(group: pd.DataFrame) -> dict:
    """The statistics of :data:`SUMMARY_COLUMNS` over one group of cases (rows of :func:`factor_cases`)."""
    has = group["result"].to_numpy(dtype=bool)
    rms = _finite(group["rms_error"].to_numpy()[has])
    q1, q3 = np.percentile(rms, [25, 75]) if rms.size else (np.nan, np.nan)

    def median(name):
        v = _finite(group[name].to_numpy()[has])
        return float(np.median(v)) if v.size else np.nan

    status = group["status"].to_numpy()
    return {"tests": int(len(group)), "ok": int(has.sum()), "failed": int((status == "failed").sum()),
            "method_failed": int(((status == "ok") & ~has).sum()),
            "rms_error_median": float(np.median(rms)) if rms.size else np.nan,
            "rms_error_mean": float(np.mean(rms)) if rms.size else np.nan,
            "rms_error_iqr": float(q3 - q1),
            "D1_error_std_median": median("D1_error_std"), "ssd_error_median": median("ssd_error"),
            "coverage_median": median("coverage"),
            "stopped_short": int((group["converged"].to_numpy()[has] == 0).sum())}


def _grouped(cases: pd.DataFrame, keys: list[str]) -> pd.DataFrame:
    rows = []
    for values, group in cases.groupby(keys, sort=False):
        rows.append({**dict(zip(keys, values)), **_statistics(group)})
    return pd.DataFrame(rows, columns=[*keys, *SUMMARY_COLUMNS])


def factor_summary(ds, cases: pd.DataFrame | None = None) -> pd.DataFrame:
    """``factors.csv``: one row per (cell, uncertainty level, method), the statistics of :data:`SUMMARY_COLUMNS`.

    ``tests`` counts the cell's cases at the level, ``ok`` those ok on which the method has a
    result, ``failed`` the failed cases, ``method_failed`` the ok cases the method failed on;
    the RMS error's median, mean and IQR (``numpy.percentile``, linear), the medians of
    ``D1_error_std``, ``ssd_error`` and ``coverage`` are over the ``ok`` cases' finite values;
    ``stopped_short`` counts the ``ok`` cases on which a solver stage stopped at its cap.
    ``cases``: :func:`factor_cases` of ``ds``, when already made.
    """
    cases = factor_cases(ds) if cases is None else cases
    return _grouped(cases, [*factor_names(factor_layout(ds)), "uncertainty", "method"])


def factor_table(ds, dim: str, cases: pd.DataFrame | None = None) -> pd.DataFrame:
    """``factor_<dim>.csv``: per value of one factor dim, level and method, the statistics over every other factor.

    The cases of every cell at that value (whatever the other factors' values) are pooled:
    each metric's median is over all of them. A zip group's factors are the table's first
    columns.
    """
    layout = dict(factor_layout(ds))
    if dim not in layout:
        raise ValueError(f"{dim!r} is not a factor dim of the store; its factor dims are {list(layout)}")
    cases = factor_cases(ds) if cases is None else cases
    return _grouped(cases, [*layout[dim], "uncertainty", "method"])


def methods_side_by_side(summary: pd.DataFrame, factors: list[str], methods: list[str]) -> pd.DataFrame:
    """Per cell and level (rows), each method's median RMS error (mm, a column per method), and the lowest's label.

    ``summary`` is :func:`factor_summary`; ``factors`` its factor columns; ``methods`` the
    labels in the store's order. ``lowest`` is empty where no method has a result.
    """
    keys = [*factors, "uncertainty"]
    rows = []
    for values, group in summary.groupby(keys, sort=False):
        medians = dict(zip(group["method"], group["rms_error_median"]))
        row = {**dict(zip(keys, values)), **{m: float(medians.get(m, np.nan)) for m in methods}}
        finite = {m: v for m, v in row.items() if m in methods and np.isfinite(v)}
        row["lowest"] = min(finite, key=lambda m: (finite[m], methods.index(m))) if finite else ""
        rows.append(row)
    return pd.DataFrame(rows, columns=[*keys, *methods, "lowest"])


def factor_tables(ds, cases: pd.DataFrame | None = None) -> dict[str, pd.DataFrame]:
    """Every table of the report by file stem: ``factors``, ``factor_<dim>`` per factor dim and
    ``methods_side_by_side``."""
    cases = factor_cases(ds) if cases is None else cases
    layout = factor_layout(ds)
    summary = factor_summary(ds, cases)
    tables = {"factors": summary}
    for dim, _ in layout:
        tables[f"factor_{dim}"] = factor_table(ds, dim, cases)
    tables["methods_side_by_side"] = methods_side_by_side(summary, factor_names(layout),
                                                          [str(m) for m in np.atleast_1d(ds["method"].values)])
    return tables
