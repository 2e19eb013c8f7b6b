"""The written report of a study with factors: its blocks (:mod:`railmc.reporting.document`), texts and timings.

:func:`factor_blocks` lays out ``report.md`` / ``report.html``: what was run (the provenance
helpers of :mod:`railmc.reporting.sections`), the factors, the tables of
:mod:`railmc.reporting.factor_tables`, the figures of :mod:`railmc.reporting.factor_figures`
and, per factor dim, :func:`factor_text`, computed from its table. :func:`factor_timings`
holds the run-dependent wall times, per cell.
"""
from __future__ import annotations

import json

import numpy as np
import pandas as pd

from ..studies.store import cell_view, converged_counts
from . import sections as S
from .document import Block
from .factor_tables import factor_layout, factor_names, value_text
from .methods import method_timings
from .results import level_label, study_info
from .statistics import run_timings, trend

__all__ = ["SHOWN_COLUMNS", "TIMINGS_FILE", "TIMING_VARIABLES", "SHOWN_ROWS", "factor_text", "factor_blocks",
           "factor_timings"]

#: The statistics as the written report heads them.
SHOWN_COLUMNS = {"tests": "tests", "ok": "ok", "failed": "failed", "method_failed": "method failed",
                 "rms_error_median": "RMS median (mm)", "rms_error_mean": "RMS mean (mm)",
                 "rms_error_iqr": "RMS IQR (mm)", "D1_error_std_median": "D1 error SD median (mm)",
                 "ssd_error_median": "SSD median (mm²/m)", "coverage_median": "coverage median",
                 "stopped_short": "stopped short"}
#: The report's one run-dependent file (as the plain report's).
TIMINGS_FILE = "timings.json"
#: Variables of the run-dependent numbers (:func:`factor_timings`).
TIMING_VARIABLES = ("wall_time", "finished_at", "inference_wall_time")
#: Rows of ``factors.csv`` up to which report.md shows it whole (beyond, the file and the side-by-side table).
SHOWN_ROWS = 100


def _finite(values) -> np.ndarray:
    v = np.asarray(values, dtype=float)
    return v[np.isfinite(v)]


def _value_label(row, names: list[str]) -> str:
    """A dim's value in a text: ``noise 0.01`` or, for a zip group, ``noise 0.01 with speed_kmh 80``."""
    return " with ".join(f"{name} {value_text(row[name])}" for name in names)


def _trend_words(how: str, first: float, last: float, steps: int) -> str:
    if how == "increasing":
        return "rising" + (" at every step" if steps > 1 else "")
    if how == "decreasing":
        return "falling" + (" at every step" if steps > 1 else "")
    if how == "flat":
        return "unchanged"
    return ("higher at the last value, but not rising at every step" if last > first
            else "lower at the last value, but not falling at every step")


def _lowest(rows: pd.DataFrame, levels: list) -> list[tuple[float, str, float]]:
    """Per level: the method of the lowest finite median RMS error among ``rows`` and that median ("" and NaN: none)."""
    best = []
    for level in levels:
        at = rows[(rows["uncertainty"] == level) & np.isfinite(rows["rms_error_median"].to_numpy(dtype=float))]
        if len(at):
            k = int(np.argmin(at["rms_error_median"].to_numpy(dtype=float)))
            best.append((level, str(at["method"].iloc[k]), float(at["rms_error_median"].iloc[k])))
        else:
            best.append((level, "", np.nan))
    return best


def factor_text(table: pd.DataFrame, names: list[str], methods: list[str]) -> str:
    """What one factor dim's table (:func:`factor_table`) says, computed from it.

    With two or more methods: per value of the dim, the method of the lowest median RMS
    error at each level (one sentence when one method is lowest at every value and level),
    and the methods without any ok result. Then, per level, how the primary method's
    (``methods[0]``) median RMS error moves from the dim's first value to its last
    (:func:`railmc.reporting.statistics.trend`). ``names``: the dim's factors (none: the
    table of a store without factors).
    """
    levels = list(dict.fromkeys(table["uncertainty"]))
    parts = []
    values = list(table.groupby(names, sort=False)) if names else [((), table)]
    what = " and ".join(names)
    if len(methods) > 1:
        lowest = [(_value_label(rows.iloc[0], names), _lowest(rows, levels)) for _, rows in values]
        winners = {m for _, best in lowest for _, m, _ in best}
        if len(winners) == 1 and "" not in winners:
            parts.append(f"{winners.pop()} has the lowest median RMS error at every "
                         + (f"value of {what} and every level." if names else "level."))
        else:
            for label, best in lowest:
                head = f"At {label}" if names else "Over the cases"
                found = [b for b in best if b[1]]
                if not found:
                    parts.append(f"{head} no method has an ok result.")
                elif len(found) == len(best) and len({b[1] for b in best}) == 1:
                    parts.append(f"{head} {found[0][1]} has the lowest median RMS error at every level ("
                                 + ", ".join(f"{v:.3g} mm at {level_label(lv)}" for lv, _, v in best) + ").")
                else:
                    parts.append(f"{head} the lowest median RMS error is "
                                 + ", ".join(f"{m}'s at {level_label(lv)} ({v:.3g} mm)" if m else
                                             f"no method's at {level_label(lv)} (no ok result)"
                                             for lv, m, v in best) + ".")
        medians = table.groupby("method", sort=False)["rms_error_median"].apply(
            lambda v: bool(np.isfinite(v.to_numpy(dtype=float)).any()))
        without = [m for m in methods if not medians.get(m, False)]
        if without:
            parts.append(f"No ok result of {', '.join(without)} at any "
                         + (f"value of {what}." if names else "level."))
    primary = methods[0]
    if len(values) > 1:
        first, last = _value_label(values[0][1].iloc[0], names), _value_label(values[-1][1].iloc[0], names)
        clauses = []
        for level in levels:
            rows = table[(table["uncertainty"] == level) & (table["method"] == primary)]
            medians = rows["rms_error_median"].to_numpy(dtype=float)
            how = trend(medians)
            if how == "n/a":
                clauses.append(f"at {level_label(level)} too few values with ok results to tell")
                continue
            finite = medians[np.isfinite(medians)]
            gap = "" if finite.size == medians.size else " (over the values with ok results)"
            clauses.append(f"from {finite[0]:.3g} mm to {finite[-1]:.3g} mm at {level_label(level)} "
                           f"({_trend_words(how, finite[0], finite[-1], finite.size - 1)}{gap})")
        parts.append(f"From {first} to {last} the median RMS error of the primary method, {primary}, goes "
                     + ", ".join(clauses) + ".")
    elif not names:
        rows = table[table["method"] == primary]
        parts.append(f"The median RMS error of the primary method, {primary}: " + ", ".join(
            f"{v:.3g} mm at {level_label(lv)}" if np.isfinite(v) else f"no ok result at {level_label(lv)}"
            for lv, v in zip(rows["uncertainty"], rows["rms_error_median"])) + ".")
    return " ".join(parts)


# -- the written report ----------------------------------------------------------------------

def _shown(table: pd.DataFrame, drop=()) -> pd.DataFrame:
    shown = table.drop(columns=[c for c in drop if c in table]).rename(columns=SHOWN_COLUMNS)
    if "uncertainty" in shown:
        shown["uncertainty"] = [level_label(v) for v in shown["uncertainty"]]
    return shown


def _cell_count_table(ds, cases: pd.DataFrame, names: list[str]) -> pd.DataFrame:
    """Per cell and level: the tests, and the ok, failed and pending cases."""
    first = cases[cases["method"] == cases["method"].iloc[0]] if len(cases) else cases
    rows = []
    for values, group in first.groupby([*names, "uncertainty"], sort=False):
        status = group["status"].to_numpy()
        rows.append({**dict(zip([*names, "uncertainty"], values)), "tests": int(len(group)),
                     "ok": int((status == "ok").sum()), "failed": int((status == "failed").sum()),
                     "pending": int((status == "pending").sum())})
    return pd.DataFrame(rows, columns=[*names, "uncertainty", "tests", "ok", "failed", "pending"])


def _study_items(ds, info: dict, store_text: str | None, names: list[str]) -> list[str]:
    items = [f"Study **{ds.attrs.get('study_name', info.get('name', '?'))}**, fingerprint "
             f"`{ds.attrs.get('fingerprint', '?')}`, root seed {info.get('seed', '?')}"]
    if store_text is not None:
        items.append(f"Store: `{store_text}`")
    factor = " (a factor: see below)"
    profile = info.get("profile", {})
    vary = bool(int(ds.attrs.get("profile_vary", 0)))
    if profile.get("file"):
        items.append(f"Actual profile: read from `{profile['file']}`")
    elif profile:
        band = profile.get("band", ["?", "?"])
        klass = "(a factor)" if "track_class" in names else profile.get("track_class", "?")
        length = "length (a factor)" if "length" in names else f"{profile.get('length', '?')} m"
        seed = "seeded by each case" if vary else f"seed {profile.get('seed', '?')}"
        items.append(f"Actual profile: {'a random FRA profile per case' if vary else 'random FRA'}, class {klass}, "
                     f"{length}, wavelengths {band[0]}-{band[1]} m, {seed}")
    lengths = _finite(ds["profile_length"].values) if "profile_length" in ds else np.array([])
    if lengths.size:
        items.append(f"Inferred length {lengths.min():g} m" if lengths.min() == lengths.max()
                     else f"Inferred length from {lengths.min():g} m to {lengths.max():g} m over the cells")
    if "speed_kmh" in info:
        items.append("Speed" + (factor if "speed_kmh" in names else f" {info['speed_kmh']:g} km/h"))
    if "noise" in info:
        items.append("Measurement noise" + (factor if "noise" in names else
                                            f" {100 * info['noise']:g} % of the bogie acceleration's std"))
    props = [str(p) for p in ds["property"].values]
    owners = [str(o) for o in ds["owner"].values] if "owner" in ds.coords else [""] * len(props)
    items.append("Uncertain properties: " + (", ".join(f"{n} ({o})" for n, o in zip(props, owners)) or "none"))
    methods = dict(info.get("methods", {}))
    labels = [str(m) for m in np.atleast_1d(ds["method"].values)]
    for k, label in enumerate(labels):
        if label in methods:
            items.append(("Primary method: " if k == 0 else "Also run on the same cases: ")
                         + S.method_text(label, methods[label]))
    return items + S.provenance_items(ds)


def _factors_section(ds, info: dict, layout, n_cells: int) -> list[Block]:
    levels = [level_label(v) for v in np.asarray(ds["uncertainty"].values, dtype=float)]
    labels = [str(m) for m in np.atleast_1d(ds["method"].values)]
    options = info.get("factors") or {}
    vary = bool(int(ds.attrs.get("profile_vary", 0)))
    items = []
    for dim, names in layout:
        if len(names) == 1:
            items.append(f"`{dim}`: " + ", ".join(value_text(v) for v in ds[dim].values))
        else:
            pairs = zip(*(ds[n].values for n in names))
            items.append(" and ".join(f"`{n}`" for n in names) + " together (a zip group, the store's dim "
                         f"`{dim}`): " + ", ".join("(" + ", ".join(value_text(v) for v in p) + ")" for p in pairs))
    items.append("`method`: " + ", ".join(labels) + " (the store's dim `method`: every method runs on every case"
                 + (", given as a factor)" if "method" in options else ")"))
    blocks: list[Block] = [("h2", "Factors")]
    if layout:
        zipped = any(len(names) > 1 for _, names in layout)
        blocks.append(("p", f"{n_cells} cells, every combination of the factors' values"
                            + (" (the factors of a zip group varying together)" if zipped else "")
                            + f", each run at every uncertainty level ({', '.join(levels)}) with every method:"))
    else:
        blocks.append(("p", f"No factors: one cell, run at every uncertainty level ({', '.join(levels)}) with "
                            "every method:"))
    blocks.append(("list", items))
    text = []
    if layout:
        text.append("Every cell draws the same noise, property values and seeds for a level's test (common draws), "
                    "so the cells differ by their factors alone and their differences are read case by case."
                    if options.get("common_draws", True) else
                    "Each cell draws its own noise, property values and seeds (common_draws = false): the cells "
                    "differ by their factors and by their random draws.")
    if vary:
        text.append("Each case measured a profile of its own (`[profile] vary = true`), drawn from the case's seed.")
    if text:
        blocks.append(("p", " ".join(text)))
    return blocks


def _method_failure_text(cases: pd.DataFrame) -> str:
    failed = cases[(cases["status"] == "ok") & (cases["method_error"] != "")]
    if not len(failed):
        return ""
    parts = []
    for method, rows in failed.groupby("method", sort=False):
        ok = int((cases[cases["method"] == method]["status"] == "ok").sum())
        message = str(rows["method_error"].iloc[0]).splitlines()[-1]
        parts.append(f"{method} on {len(rows)} of the {ok} ok case(s) (first message: {message})")
    return ("Methods that failed on ok cases (their values are missing; `ok` counts the cases each method "
            "finished): " + "; ".join(parts) + ".")


def _failed_table(cases: pd.DataFrame, names: list[str], ds) -> pd.DataFrame:
    first = cases[cases["method"] == cases["method"].iloc[0]] if len(cases) else cases
    failed = first[first["status"] == "failed"]
    if not len(failed):
        return pd.DataFrame(columns=[*names, "level", "test", "error"])
    dims = [d for d, _ in factor_layout(ds)]
    errors = ds["error"].transpose(*dims, "uncertainty", "test")
    rows = []
    for _, row in failed.iterrows():
        where = {dim: row[dim] for dim in dims}
        text = str(errors.sel(where).sel(uncertainty=row["uncertainty"], test=row["test"]).values)
        rows.append({**{n: row[n] for n in names}, "level": float(row["uncertainty"]), "test": int(row["test"]),
                     "error": text})
    return pd.DataFrame(rows, columns=[*names, "level", "test", "error"])


def factor_blocks(ds, tables: dict[str, pd.DataFrame], cases: pd.DataFrame, figure_stems, *,
                  store_text: str | None = None, notes=(), convergence: list[Block] | tuple = ()) -> list[Block]:
    """The blocks of ``report.md`` / ``report.html`` (:mod:`railmc.reporting.document`).

    ``ds`` is the store (every method), ``tables`` :func:`factor_tables`, ``cases``
    :func:`factor_cases`, ``figure_stems`` the figures' file stems, ``store_text`` the
    store's path as the report names it and ``notes`` paragraphs put first.
    """
    layout = factor_layout(ds)
    names = factor_names(layout)
    labels = [str(m) for m in np.atleast_1d(ds["method"].values)]
    info = study_info(ds)
    summary = tables["factors"]
    n_cells = int(np.prod([ds.sizes[d] for d, _ in layout])) if layout else 1
    name = ds.attrs.get("study_name", "study")
    blocks: list[Block] = [
        ("h1", f"railmc report: study {name}"),
        ("p", "A study with factors, or a profile per case: the report compares its cells. Every statistic is over "
              "the ok cases on which the method has a result. The wall times, which differ from run to run, are "
              f"kept to [{TIMINGS_FILE}]({TIMINGS_FILE}): every other file depends on the results alone."),
        *[("p", note) for note in notes],
        ("h2", "What was run"), ("list", _study_items(ds, info, store_text, names))]
    counts = _cell_count_table(ds, cases, names)
    blocks.append(("table", _shown(counts), False))
    pending = int(counts["pending"].sum())
    if pending:
        blocks.append(("p", f"{pending} case(s) are still pending: the run did not finish (continue it with "
                            "`railmc run STUDY --resume`); the report uses the ok cases."))
    blocks.append(("p", S.solver_convergence_text(converged_counts(ds))))
    blocks += S.failed_section(_failed_table(cases, names, ds))
    blocks += _factors_section(ds, info, layout, n_cells)
    blocks += [("h2", "Every cell, level and method"),
               ("p", "Per cell, level and method: the cases, the ok ones the method has a result on, the cases that "
                     "failed and the ok ones the method failed on; the median, mean and interquartile range (IQR) of "
                     "the RMS error of the inferred profile, the medians of the D1 (3-25 m) error SD, of the SSD "
                     "(paper Eq. 2) and of the coverage of the 95 % posterior band (least squares only), and the "
                     "cases on which a solver stage stopped at its iteration cap. Table: [factors.csv](factors.csv)"
                     + (f" ({len(summary)} rows, not shown here: the medians are side by side below)."
                        if len(summary) > SHOWN_ROWS else "."))]
    if len(summary) <= SHOWN_ROWS:
        blocks.append(("table", _shown(summary), False))
    failures = _method_failure_text(cases)
    if failures:
        blocks.append(("p", failures))
    if len(labels) > 1:
        blocks += [("h2", "Methods side by side"),
                   ("p", "Median RMS error (mm) of each method per cell and level, and the method of the lowest. "
                         "Table: [methods_side_by_side.csv](methods_side_by_side.csv)."),
                   ("table", _shown(tables["methods_side_by_side"]), False)]
    for dim, dim_names in layout:
        table = tables[f"factor_{dim}"]
        title = " and ".join(dim_names)
        blocks += [("h2", f"By {title}"),
                   ("p", f"Per value of {title}, level and method, over the cases of every value of the other "
                         f"factors pooled. Table: [factor_{dim}.csv](factor_{dim}.csv)."),
                   ("table", _shown(table, drop=("tests",)), False),
                   ("p", factor_text(table, dim_names, labels))]
        if f"rms_by_{dim}" in figure_stems:
            blocks.append(("figure", f"rms_by_{dim}", f"RMS error by {title}: a column per uncertainty level, "
                                                      "median (point) and IQR (bar) per method, the cases as dots"))
    if len(layout) >= 2:
        (first, first_names), (second, second_names) = layout[0], layout[1]
        stem = f"rms_{first}_{second}"
        if stem in figure_stems:
            blocks += [("h2", f"{' and '.join(first_names)} crossed with {' and '.join(second_names)}"),
                       ("figure", stem, f"RMS error by level: a row per {' / '.join(first_names)}, a column per "
                                        f"{' / '.join(second_names)}, the other factors pooled")]
    if not layout and "rms_by_level" in figure_stems:
        table = tables["factors"]
        blocks += [("h2", "By uncertainty level"), ("p", factor_text(table, [], labels)),
                   ("figure", "rms_by_level", "RMS error by uncertainty level: median (point) and IQR (bar) per "
                                              "method, the cases as dots")]
    blocks += list(convergence)  # the Monte Carlo estimates' convergence section, per cell
    blocks += [("h2", "Files"),
               ("list", [f"[{f}.png]({f}.png), [{f}.svg]({f}.svg)" for f in figure_stems]
                + [f"[{t}.csv]({t}.csv)" for t in tables]
                + [f"[{TIMINGS_FILE}]({TIMINGS_FILE}) (wall times, the one file that differs from run to run)"])]
    return blocks


def factor_timings(ds) -> dict:
    """The run-dependent numbers per cell (:func:`railmc.reporting.statistics.run_timings` and the methods' median
    times of :func:`railmc.reporting.methods.method_timings`), their total and the last case's finish; JSON-ready."""
    layout = factor_layout(ds)
    cells = []
    total, finished = 0.0, None
    for index in np.ndindex(*[ds.sizes[d] for d, _ in layout]):
        cell = cell_view(ds, tuple(int(i) for i in index)) if layout else ds
        timings = run_timings(cell)
        coordinates = json.loads(cell.attrs.get("cell", "{}"))
        cells.append({"cell": coordinates, **timings, "methods": method_timings(cell)})
        total += timings["wall_time_total_s"]
        if timings["last_case_finished"] is not None:
            finished = max(finished or "", timings["last_case_finished"])
    return {"cells": cells, "wall_time_total_s": round(total, 6), "last_case_finished": finished}
