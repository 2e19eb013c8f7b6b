"""The report of a study with factors, or with a profile per case: its cells, levels and methods side by side.

A study with a ``[factors]`` table (:mod:`railmc.studies.factors`) runs a cell per
combination of the factors' values, each a study of its own over the same uncertainty
levels and methods; a study with ``[profile] vary = true`` measures a profile of its own in
every case. Their stores have the attribute ``factor_dims``, and
:func:`railmc.reporting.report.write_report` writes this report for them in place of the
plain one (:func:`factor_report`). Its parts: :mod:`railmc.reporting.factor_tables` (the
tables), :mod:`railmc.reporting.factor_figures` (the figures) and
:mod:`railmc.reporting.factor_sections` (the text). It writes:

- ``factors.csv`` (:func:`~railmc.reporting.factor_tables.factor_summary`): one row per
  cell (every factor's value), level and method: the cases, the ok ones the method has a
  result on, the median, mean and IQR of the RMS error, the medians of the D1 error SD, the
  SSD and the coverage, and the cases on which a solver stage stopped short of convergence;
- ``factor_<dim>.csv``, one per factor dim (a ``zip`` group's factors share one): the same
  statistics per value of that dim, level and method, over the cases of every value of the
  other factors pooled;
- ``methods_side_by_side.csv``: per cell and level, each method's median RMS error and the
  method of the lowest;
- the figures (seaborn point plots of the median and IQR over the per-case RMS errors, the
  cases as dots): ``rms_by_<dim>`` per factor dim, columns the levels, hue the method;
  ``rms_<dim1>_<dim2>`` with two or more factor dims, rows and columns the first two dims'
  values, x the level; ``rms_by_level`` for a store with a profile per case and no factors;
- ``report.md`` / ``report.html``: what was run, the factors, the tables and figures, and
  per factor dim a text computed from its table (the method of the lowest median RMS error
  at each value, and how the primary method's error moves over the values);
- ``timings.json``: the wall times per cell, the one run-dependent file.

Every statistic is over the ok cases on which the method has a result (a method that
failed on an ok case has NaN values and a ``method_error``; it does not count there).
"""
from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import xarray as xr

from ..studies.schema import CELL_FIXED
from . import convergence as C
from . import figures as F
from .document import render_html, render_markdown
from .factor_figures import factor_figures
from .factor_sections import TIMING_VARIABLES, TIMINGS_FILE, factor_blocks, factor_timings
from .factor_tables import TABLE_VARIABLES, factor_cases, factor_tables, is_factor_store
from .reproducibility import twin_path
from .results import as_results

__all__ = ["factor_report"]


def _siblings(store_path: Path | None) -> list[str]:
    if store_path is None:
        return []
    notes = []
    sibling = store_path.with_name(f"{store_path.stem}_sensitivity.zarr")
    if sibling.exists():
        notes.append(f"The sensitivity store `{sibling.name}` beside the store is not drawn: the report of a study "
                     "with factors compares its cells only.")
    twin = twin_path(store_path)
    if twin.exists():
        notes.append(f"The round-off twin `{twin.name}` beside the store is not compared: the report of a study "
                     "with factors compares its cells only.")
    return notes


#: The most (cell, level) panels the convergence figure of a factor report draws (beyond, the table alone).
MAX_CONVERGENCE_PANELS = 12


def factor_report(store, sensitivity=None, roundoff=None, *,
                  store_text: str | None = None) -> Callable[[Path], None] | None:
    """What writes the report of a store with factors or a profile per case; None for any other store.

    Parameters
    ----------
    store : path or xarray.Dataset
        A study's store (see :func:`railmc.open_results`).
    sensitivity, roundoff : optional
        Must be None for a store of this kind: its report draws no sensitivity analysis and
        compares no round-off twin (ValueError, before any work). Such stores beside it are
        named in a note.
    store_text : str, optional
        The store's path as the report names it (relative to the report's directory).

    Returns
    -------
    callable or None
        ``write(directory)`` writing every file of the report (figures PNG and SVG, the CSV
        tables, report.md, report.html and timings.json) into ``directory``; the store is
        read before it returns. None when ``store`` is a plain store (no ``factor_dims``).

    Raises
    ------
    railmc.store.StoreError
        ``store`` is not a railmc store of this version.
    ValueError
        ``sensitivity`` or ``roundoff`` given for a store of this kind.
    """
    ds = as_results(store, all_methods=True)
    if not is_factor_store(ds):
        return None
    for option, what in (("sensitivity", "sensitivity analysis"), ("roundoff", "round-off twin")):
        if {"sensitivity": sensitivity, "roundoff": roundoff}[option] is not None:
            raise ValueError(f"{option}= is for the store of a study without factors: the report of a study with "
                             f"factors or a profile per case compares its cells, with no {what}")
    store_path = Path(store) if isinstance(store, (str, Path)) else None
    notes = _siblings(store_path)
    read = [name for name in dict.fromkeys((*TABLE_VARIABLES, *TIMING_VARIABLES, *CELL_FIXED)) if name in ds]
    small = ds[read].drop_vars(["x", "time"], errors="ignore").compute()  # read once; the profiles stay in the store
    described = _described(ds, small)
    cases = factor_cases(small)
    tables = factor_tables(small, cases)
    convergence = C.convergence_results(small)
    tables[C.STEM] = C.convergence_table(convergence)
    timings = factor_timings(described)

    def write(directory: Path) -> None:
        directory = Path(directory)
        figures = factor_figures(small, cases)
        primary = C.primary_metric(convergence)
        panels = int(np.prod([small.sizes[d] for d in small["status"].dims if d != "test"]))
        study_name = ds.attrs.get("study_name", "")
        if primary is not None and panels <= MAX_CONVERGENCE_PANELS:
            figures[C.STEM] = C.fig_convergence(*convergence[primary], study_name=study_name)
        elif primary is not None:
            figures[C.NEEDED_STEM] = C.fig_tests_needed(tables[C.STEM], study_name=study_name)
        for stem, fig in figures.items():
            F.save_figure(fig, directory, stem)
        for name, table in tables.items():
            table.to_csv(directory / f"{name}.csv", index=False)
        (directory / TIMINGS_FILE).write_text(json.dumps(timings, indent=2) + "\n", encoding="utf-8")
        section = C.convergence_section(convergence, tables[C.STEM])
        if C.STEM not in figures:  # too many cells to draw a panel each: the tests needed at a glance instead
            section = [b for b in section if not (b[0] == "figure" and b[1] == C.STEM)]
            if C.NEEDED_STEM in figures:
                section.insert(-2, ("figure", C.NEEDED_STEM,
                                    "Tests each estimate needs for the target, per level and method, a point per "
                                    "cell of the factors (hollow: an estimate beyond the tests run)"))
            section.append(("p", f"The figure of the running means is drawn for at most "
                                 f"{MAX_CONVERGENCE_PANELS} (cell, level)s; this study has {panels}: the figure "
                                 "above gives the tests each needs instead."))
        blocks = factor_blocks(described, tables, cases, list(figures), store_text=store_text, notes=notes,
                               convergence=section)
        name = ds.attrs.get("study_name", "study")
        (directory / "report.md").write_text(render_markdown(blocks), encoding="utf-8")
        (directory / "report.html").write_text(render_html(blocks, f"railmc report: study {name}"), encoding="utf-8")

    return write


def _described(ds: xr.Dataset, small: xr.Dataset) -> xr.Dataset:
    """The store with the variables the texts read already in memory (the rest left in the store, lazily)."""
    return ds.assign({name: small[name] for name in small.data_vars})
