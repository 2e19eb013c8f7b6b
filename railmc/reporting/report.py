"""The written report of a study's results (and of its sensitivity analysis and round-off twin).

:func:`write_report` writes every figure (PNG and SVG, :mod:`railmc.reporting.figures` and
:mod:`railmc.reporting.sensitivity_figures`), the tables (CSV,
:mod:`railmc.reporting.statistics`) and ``report.md`` / ``report.html`` (the sections of
:mod:`railmc.reporting.sections`, rendered by :mod:`railmc.reporting.document`) into a
directory, atomically. Two reports of the same results are byte for byte the same, except
``timings.json``, the one file of the numbers that differ from run to run (wall times).
A store with factors or a profile per case gets the report over its cells of
:mod:`railmc.reporting.factors` instead.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

from matplotlib.figure import Figure

from ..io import atomic_output
from ..studies.store import converged_counts
from . import convergence as C
from . import figures as F
from . import sections as S
from .document import Block, render_html, render_markdown
from .factors import factor_report
from .methods import estimation_table, fig_method_errors, method_timings, methods_section, methods_table
from .reproducibility import roundoff_comparison, twin_path
from .results import as_results, level_label, levels
from .sensitivity_figures import as_sensitivity, fig_sensitivity, fig_sobol
from .statistics import kruskal_wallis, run_timings, summary_tables

#: Files of a report besides the figures and the CSV tables.
REPORT_FILES = ("report.md", "report.html", "timings.json")
#: The one file of a report that may differ between two runs of the same study.
RUN_DEPENDENT_FILE = "timings.json"


def report_figures(ds, sensitivity=None, tables: dict | None = None) -> dict[str, Figure]:
    """Every figure of the report, by file stem."""
    ds = as_results(ds)
    tables = tables if tables is not None else summary_tables(ds)
    kw = tables["kruskal_wallis"].iloc[0].to_dict()
    kw = {"statistic": kw["statistic"], "p_value": kw["p_value"], "note": kw["note"]}
    lv = levels(ds)
    figures = {
        "profiles": F.fig_profiles(ds),
        "ssd_by_level": F.fig_ssd_by_level(ds, kruskal=kw),
        f"ssd_per_test_{F.level_stem(lv.min())}": F.fig_ssd_per_test(ds, float(lv.min())),
    }
    if ds.sizes.get("property", 0):
        for level in lv[lv > 0]:
            figures[f"properties_{F.level_stem(level)}"] = F.fig_properties(ds, float(level))
    figures["band_errors"] = F.fig_band_errors(ds, table=tables["band_errors"])
    if sensitivity is not None:
        if "oat_rms_difference" in sensitivity:
            figures["sensitivity_oat"] = fig_sensitivity(sensitivity)
        if "sobol_S1" in sensitivity or "sobol_ssd_S1" in sensitivity:
            figures["sensitivity_sobol"] = fig_sobol(sensitivity)
    return figures


def _relative(path, out_dir: Path) -> str:
    """``path`` relative to the report directory (as the report's links need), never absolute."""
    path = Path(path).resolve()
    try:
        return Path(os.path.relpath(path, out_dir)).as_posix()
    except ValueError:  # another drive: no relative path exists
        return path.name


def _input_or_sibling(given, sibling: Path | None, open_, what: str, notes: list, out_dir: Path):
    """An input given by the caller (opened, errors raised), else the store's sibling if it exists and reads.

    Returns the opened input and where it came from (None, None when there is none).
    """
    if given is not None:
        return open_(given), given
    if sibling is None or not sibling.exists():
        return None, None
    try:
        return open_(sibling), sibling
    except Exception as exc:  # an unreadable sibling must not stop the study's report
        shown = _relative(sibling, out_dir)
        reason = str(exc).replace(str(sibling), shown)
        notes.append(f"The {what} `{shown}` could not be read ({type(exc).__name__}: {reason}).")
        return None, None


def _sensitivity_tables(sens) -> dict:
    tables = {}
    if sens is not None and "oat_rms_difference" in sens:
        oat = sens["oat_rms_difference"].to_pandas()
        oat.columns = [f"rms_difference_{c}" for c in oat.columns]
        for name in ("oat_elasticity", "oat_rank"):
            if name in sens:
                oat[name.removeprefix("oat_")] = sens[name].to_pandas()
        if "owner" in sens.coords:
            oat.insert(0, "owner", [str(o) for o in sens["owner"].values])
        tables["sensitivity_oat"] = (oat.sort_values("rank") if "rank" in oat else oat, True)
    if sens is not None and "sobol_property" in sens.dims:
        # a store lists them in any order
        names = sorted(v for v in sens.data_vars if sens[v].dims == ("sobol_property",))
        if names:
            tables["sensitivity_sobol"] = (sens[names].to_dataframe(), True)
    return tables


def _sensitivity_section(ds, sens, figures) -> list[Block]:
    blocks: list[Block] = [("h2", "Sensitivity of the bogie acceleration")]
    text = []
    if sens.attrs.get("fingerprint") and sens.attrs.get("fingerprint") != ds.attrs.get("fingerprint"):
        text.append("Note: the sensitivity analysis was made for another study (fingerprint "
                    f"`{sens.attrs.get('fingerprint')}`).")
    if sens.attrs.get("response"):
        text.append(f"Response: {sens.attrs['response']}.")
    if text:
        blocks.append(("p", " ".join(text)))
    if "sensitivity_oat" in figures:
        blocks += [("figure", "sensitivity_oat", "One-at-a-time sensitivity, ranked, coloured by owner"),
                   ("p", "Table: [sensitivity_oat.csv](sensitivity_oat.csv).")]
    if "sensitivity_sobol" in figures:
        blocks += [("figure", "sensitivity_sobol", "Sobol first-order and total indices"),
                   ("p", "Table: [sensitivity_sobol.csv](sensitivity_sobol.csv).")]
    return blocks


def _ssd_section(tables: dict, kw: dict) -> list:
    stats = tables["ssd_statistics"].copy()
    stats.index = [level_label(v) for v in stats.index]
    stats.index.name = "uncertainty"
    errors = tables["error_statistics"]
    show = {"n_ok": "ok", "mse_mean": "MSE (mm²)", "rms_error_mean": "RMS error (mm)",
            "drift_mean": "drift (mm/m)", "drift_std": "drift std (mm/m)",
            "rms_detrended_mean": "detrended RMS (mm)", "correlation_mean": "correlation",
            "iterations_mean": "CE iterations"}
    errors = errors[[c for c in show if c in errors]].rename(columns=show)
    errors.index = [level_label(v) for v in errors.index]
    errors.index.name = "uncertainty"
    return [("h2", "SSD error by uncertainty level"),
            ("p", "SSD error (paper Eq. 2, mm²/m) of the ok cases per level; "
                  f"{100 * stats.attrs.get('confidence', 0.95):g} % "
                  f"percentile bootstrap interval of the mean ({stats.attrs.get('n_boot', 2000)} resamples, "
                  f"seed {stats.attrs.get('seed', 0)}). Table: [ssd_statistics.csv](ssd_statistics.csv)."),
            ("table", stats, True),
            ("p", S.kruskal_text(kw)),
            ("figure", "ssd_by_level", "SSD error by uncertainty level (box and strip plot)"),
            *S.level_trend_section(tables["error_by_level"], kw),
            ("h3", "Other errors (means over the ok cases)"),
            ("p", "The SSD as printed scales with the scan density; the mean-square and RMS errors do not. "
                  "Table: [error_statistics.csv](error_statistics.csv); every case: [cases.csv](cases.csv)."),
            ("table", errors, True)]


def _build(ds, inputs: dict, tmp: Path) -> None:
    """Write every file of the report into the directory ``tmp``."""
    sens, twin = inputs["sensitivity"], inputs["twin"]
    tables = summary_tables(ds)
    figures = report_figures(ds, sens, tables)
    every = inputs["all_methods"]
    if every is not None:
        tables["methods"] = methods_table(every)
        tables["estimation"] = estimation_table(every)
        figures["method_errors"] = fig_method_errors(every)
    convergence = C.convergence_results(every if every is not None else ds)
    tables[C.STEM] = C.convergence_table(convergence)
    primary = C.primary_metric(convergence)
    if primary is not None:
        figures[C.STEM] = C.fig_convergence(*convergence[primary], study_name=ds.attrs.get("study_name", ""))
    for stem, fig in figures.items():
        F.save_figure(fig, tmp, stem)
    csv_tables = {name: (tables[name], name in ("ssd_statistics", "error_statistics", "error_by_level"))
                  for name in ("ssd_statistics", "error_statistics", "error_by_level", "kruskal_wallis",
                               "property_correlations", "band_errors", "failed_cases", "cases")}
    if every is not None:
        csv_tables["methods"] = (tables["methods"], False)
        if tables["estimation"] is not None:
            csv_tables["estimation"] = (tables["estimation"], False)
    comparison = None
    notes = list(inputs["notes"])
    twin_notes = []
    if twin is not None:
        try:
            comparison = roundoff_comparison(ds, twin)
        except ValueError as exc:  # a twin of another study: say so, compare nothing
            twin_notes.append(f"The round-off twin `{inputs['twin_text']}` was not compared: {exc}.")
            twin = None
    if primary is not None:
        csv_tables[C.STEM] = (tables[C.STEM], False)
    if comparison is not None:
        csv_tables["roundoff_comparison"] = (comparison, True)
    csv_tables.update(_sensitivity_tables(sens))
    for name, (df, index) in csv_tables.items():
        df.to_csv(tmp / f"{name}.csv", index=index)
    timings = run_timings(ds)
    if every is not None:
        timings["methods"] = method_timings(every)
    (tmp / RUN_DEPENDENT_FILE).write_text(json.dumps(timings, indent=2) + "\n", encoding="utf-8")

    name = ds.attrs.get("study_name", "study")
    kw = kruskal_wallis(ds)
    blocks: list[Block] = [("h1", f"railmc report: study {name}"),
              ("p", "Every figure and table uses the cases whose status is ok. The wall times of the cases, which "
                    f"differ from run to run, are kept to [{RUN_DEPENDENT_FILE}]({RUN_DEPENDENT_FILE}): every "
                    "other file of the report depends on the results alone.")]
    blocks += [("p", note) for note in notes]
    blocks += [("h2", "What was run"), *S.run_description(ds, inputs["store_text"]),
               ("p", S.solver_convergence_text(converged_counts(every if every is not None else ds)))]
    blocks += S.failed_section(tables["failed_cases"])
    if every is not None:
        blocks += methods_section(every, tables["methods"], tables["estimation"])
    blocks += _ssd_section(tables, kw)
    blocks += C.convergence_section(convergence, tables[C.STEM])
    blocks += S.figure_sections(ds, figures)
    blocks += S.correlation_section(tables["property_correlations"])
    blocks += S.band_section(ds, tables["band_errors"])
    blocks += S.reproducibility_section(ds, twin, comparison, inputs["twin_text"], inputs["store_stem"], twin_notes)
    if sens is not None:
        blocks += _sensitivity_section(ds, sens, figures)
    blocks += [("h2", "Files"),
               ("list", [f"[{f}.png]({f}.png), [{f}.svg]({f}.svg)" for f in figures]
                + [f"[{t}.csv]({t}.csv)" for t in csv_tables]
                + [f"[{RUN_DEPENDENT_FILE}]({RUN_DEPENDENT_FILE}) "
                   "(wall times, the one file that differs from run to run)"])]
    (tmp / "report.md").write_text(render_markdown(blocks), encoding="utf-8")
    (tmp / "report.html").write_text(render_html(blocks, f"railmc report: study {name}"), encoding="utf-8")


def write_report(store, out_dir, sensitivity=None, roundoff=None, *, overwrite: bool = False) -> Path:
    """Write the report of a study: figures (PNG and SVG), tables (CSV), report.md and report.html.

    Parameters
    ----------
    store : path or xarray.Dataset
        The study's store (see :func:`railmc.open_results`). A store with factors or a
        profile per case gets :func:`railmc.reporting.factors.factor_report`'s report (its
        cells side by side), which takes no ``sensitivity`` or ``roundoff`` (ValueError).
    out_dir : path
        Directory of the report, written through :func:`railmc.io.atomic_output` with
        ``merge=True``: everything is written beside it first and moved into place only
        when complete, so a failure leaves nothing half-written; a missing or empty
        ``out_dir`` is replaced as a whole, an existing one receives the files (same-named
        files replaced when ``overwrite``, others left).
    sensitivity : path or xarray.Dataset, optional
        A sensitivity analysis (:mod:`railmc.sensitivity`) to draw. When None and ``store``
        is a path, ``<store stem>_sensitivity.zarr`` beside the store is used if it exists.
    roundoff : path or xarray.Dataset, optional
        The study's round-off twin (:mod:`railmc.reporting.reproducibility`). When None and
        ``store`` is a path, ``<store stem>_roundoff.zarr`` beside the store is used if it
        exists.
    overwrite : bool
        Replace the files of the same names in an existing ``out_dir``. When False (the
        default, as for :func:`railmc.write_survey` and every command), such files are
        refused (FileExistsError naming them): those every report writes
        (:data:`REPORT_FILES`) before any work, the others before anything is moved in.

    Returns
    -------
    Path of ``report.md``.

    Raises
    ------
    railmc.store.StoreError
        ``store`` (or a given ``roundoff``) is not a railmc store, or one of another version.
    FileExistsError
        ``out_dir`` exists and is not a directory, or holds files of the report's names
        and not ``overwrite`` (it is left untouched).
    """
    store_path = Path(store) if isinstance(store, (str, Path)) else None
    out_dir = Path(out_dir).resolve()
    if out_dir.exists() and not out_dir.is_dir():
        raise FileExistsError(f"{out_dir} exists and is not a directory")
    if not overwrite:
        _refuse_existing(out_dir, REPORT_FILES)
    factored = factor_report(store, sensitivity, roundoff,
                             store_text=_relative(store_path, out_dir) if store_path is not None else None)
    if factored is not None:  # factors or a profile per case: the report over the cells (railmc.reporting.factors)
        with atomic_output(out_dir, merge=True) as tmp:
            factored(tmp)
            if not overwrite:
                _refuse_existing(out_dir, sorted(item.name for item in tmp.iterdir()))
        return out_dir / "report.md"
    with_methods = as_results(store, all_methods=True)
    every = with_methods.compute() if with_methods.sizes.get("method", 1) > 1 else None
    ds = as_results(store)
    notes: list[str] = []
    sibling_sensitivity = store_path.with_name(f"{store_path.stem}_sensitivity.zarr") if store_path else None
    sens, _ = _input_or_sibling(sensitivity, sibling_sensitivity, as_sensitivity, "sensitivity store", notes,
                                out_dir)
    twin, twin_source = _input_or_sibling(roundoff, twin_path(store_path) if store_path else None, as_results,
                                          "round-off twin", notes, out_dir)
    twin_text = None
    if twin is not None:
        twin = twin.compute()
        twin_text = (_relative(twin_source, out_dir) if isinstance(twin_source, (str, Path))
                     else f"{twin.attrs.get('study_name', 'study')} (a Dataset)")
    inputs = {"sensitivity": sens, "twin": twin, "twin_text": twin_text, "notes": notes, "all_methods": every,
              "store_text": _relative(store_path, out_dir) if store_path is not None else None,
              "store_stem": store_path.stem if store_path is not None else ds.attrs.get("study_name", "<store stem>")}
    ds = ds.compute()  # read the store once
    with atomic_output(out_dir, merge=True) as tmp:
        _build(ds, inputs, tmp)
        if not overwrite:
            _refuse_existing(out_dir, sorted(item.name for item in tmp.iterdir()))
    return out_dir / "report.md"


def _refuse_existing(out_dir: Path, names) -> None:
    existing = [str(out_dir / name) for name in names if (out_dir / name).exists()]
    if existing:
        raise FileExistsError(f"{', '.join(existing)} exist{'s' if len(existing) == 1 else ''}: replace "
                              f"{'it' if len(existing) == 1 else 'them'} with --overwrite")
