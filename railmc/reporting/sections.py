"""The sections of a study's written report, each a list of blocks (:mod:`railmc.reporting.document`).

Each function takes the results Dataset (read once) and the tables of
:func:`railmc.reporting.statistics.summary_tables`, and states only what the data carry:
the texts that conclude something are computed from the tables they sit beside. Nothing
in them depends on the run beyond its results (no wall time, no date, no absolute path),
so that the report of the same results is the same file.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from ..provenance import provenance
from .document import Block
from .figures import level_stem
from .results import MACHINE_KEYS, level_label, levels, scan_spacing, status, store_provenance, study_info
from .statistics import trend

#: Significance level of the tests and corrected p-values quoted in the text.
ALPHA = 0.05
#: Wavelength (m) of the ripple that the CE's instability leaves in the inferred profile.
RIPPLE_WAVELENGTH = 0.86
#: The finding about the method behind the round-off spread (see :mod:`railmc.provenance`).
ROUNDOFF_FINDING = (
    "The paper's Cross Entropy inference is a causal inversion, scan after scan along the track, of a system "
    "whose response has a zero outside the unit circle (at a wavelength of about 0.87 m). Such an inversion "
    "amplifies whatever error it carries: at the nominal properties the errors grow about as e^(0.10 x), x "
    "the distance along the track in metres. So round-off differences (another CPU, Numba target or BLAS) "
    "grow along the track too, and single cases can differ by several times between two machines. This is a "
    "finding about the method, not a bug: results of two machines agree in their statistics over many "
    "cases, not case by case.")
LEAST_SQUARES_FINDING = (
    "Least squares solves for the whole record at once, not scan after scan: its estimate is a linear, "
    "well-conditioned function of the measurement (the prior bounds every direction the data leave free), so "
    "round-off differences between machines stay round-off, and results agree case by case. The round-off "
    "twin measures it below; the paper's Cross Entropy, a causal inversion of a response with a zero outside "
    "the unit circle, amplifies the same perturbation along the track.")


def roundoff_finding(method: str) -> str:
    """What the primary method makes of round-off: the CE's amplification, or least squares' stability."""
    if method == "least_squares":
        return LEAST_SQUARES_FINDING
    if method == "ce":
        return ROUNDOFF_FINDING
    return ("The primary method is a fixed linear filter of the measurement: round-off differences stay "
            "round-off. The round-off twin measures it below.")


MACHINE_NAMES = {"cpu": "CPU", "machine": "architecture", "numba_target": "Numba target", "blas": "BLAS",
                 "python": "Python"}


def _commit_text(commit) -> str:
    if not commit:
        return "an unknown commit (not run from a git checkout, or not recorded)"
    if str(commit).endswith("+dirty"):
        return f"commit `{commit}` (with uncommitted changes to the code or the studies)"
    return f"commit `{commit}`"


def machine_text(record: dict) -> str:
    """A store's machine (``store_provenance(ds)["machine"]``) in one line, or why it is unknown."""
    machine = record.get("machine") or {}
    if not machine:
        return "not recorded (the store predates railmc's provenance record)"
    return ", ".join(f"{MACHINE_NAMES[k]} {machine[k]}" for k in MACHINE_KEYS if machine.get(k))


def provenance_items(ds) -> list[str]:
    """List items: the railmc version and commit of the results and of this report, the machine, the versions.

    One item names both when the report is made by the same version and commit as the results.
    """
    made, now = store_provenance(ds), provenance()
    version_made = made["versions"].get("railmc", "?")
    version_now = now["versions"].get("railmc", "?")
    if made["source"] == "provenance" and (version_made, made["git_commit"]) == (version_now, now["git_commit"]):
        items = [f"Results and this report made by railmc {version_made} at {_commit_text(made['git_commit'])}"]
    else:
        items = [f"Results made by railmc {version_made} at {_commit_text(made['git_commit'])}; this report by "
                 f"railmc {version_now} at {_commit_text(now['git_commit'])}"]
    items.append(f"Machine of the results: {machine_text(made)}")
    if made["versions"]:
        items.append("Package versions of the results: "
                     + ", ".join(f"{k} {v}" for k, v in made["versions"].items() if k != "railmc"))
    return items


def run_description(ds, store_text: str | None) -> list:
    """What was run: the study, its store (``store_text``), profile, speed, noise, properties, CE, provenance and
    counts."""
    info = study_info(ds)
    st = status(ds)
    items = [f"Study **{ds.attrs.get('study_name', info.get('name', '?'))}**, fingerprint "
             f"`{ds.attrs.get('fingerprint', '?')}`, root seed {info.get('seed', '?')}"]
    if store_text is not None:
        items.append(f"Store: `{store_text}`")
    profile = info.get("profile", {})
    if profile.get("file"):
        items.append(f"Actual profile: read from `{profile['file']}`")
    elif profile:
        band = profile.get("band", ["?", "?"])
        items.append(f"Actual profile: random FRA class {profile.get('track_class', '?')}, "
                     f"{profile.get('length', '?')} m, wavelengths {band[0]}-{band[1]} m, "
                     f"seed {profile.get('seed', '?')}")
    items.append(f"Inferred length {ds.attrs.get('profile_length', '?')} m "
                 f"(scans {ds.attrs.get('first_profile_scan', '?')}"
                 f"-{ds.attrs.get('last_profile_scan', '?')})")
    sim = info.get("simulation", {})
    if "speed_kmh" in info:
        dx = (f", scans {sim['speed'] * sim['dt']:.4g} m apart (dt = {sim['dt']} s)" if {"speed", "dt"} <= set(sim)
              else "")
        items.append(f"Speed {info['speed_kmh']:g} km/h{dx}")
    if "noise" in info:
        items.append(f"Measurement noise {100 * info['noise']:g} % of the bogie acceleration's std")
    names = [str(p) for p in ds["property"].values]
    owners = [str(o) for o in ds["owner"].values] if "owner" in ds.coords else [""] * len(names)
    items.append("Uncertain properties: " + (", ".join(f"{n} ({o})" for n, o in zip(names, owners)) or "none"))
    methods = dict(info.get("methods", {}))
    primary = str(ds["method"].values) if "method" in ds.coords and ds["method"].ndim == 0 else None
    if primary in methods:  # the store keeps the methods by label: the primary goes first
        methods = {primary: methods.pop(primary), **methods}
    for k, (label, spec) in enumerate(methods.items()):
        items.append(("Primary method (the figures and tables below, unless they say otherwise): " if k == 0
                      else "Also run on the same cases: ") + method_text(label, spec))
    items += provenance_items(ds)
    counts = pd.DataFrame({
        "uncertainty (%)": [100 * float(v) for v in levels(ds)],
        "tests": [int(n) for n in np.asarray(ds["n_tests"].values)],
        "ok": (st == "ok").sum(axis=1), "failed": (st == "failed").sum(axis=1),
        "pending": (st == "pending").sum(axis=1),
    })
    blocks = [("list", items), ("table", counts, False)]
    n_pending = int((st == "pending").sum())
    if n_pending:
        blocks.append(("p", f"{n_pending} case(s) are still pending: the run did not finish "
                            "(continue it with `railmc run STUDY --resume`); the report uses the ok cases."))
    return blocks


def method_text(label: str, spec: dict) -> str:
    """One method of a study and its settings, in words."""
    method = spec.get("method", "?")
    head = f"`{label}`" + (f" ({method})" if label != method else "")
    if method == "ce":
        ce = spec.get("ce", {})
        return (f"{head}: Cross Entropy, {spec.get('evaluator', '?')} evaluator, population {ce.get('population')}, "
                f"elite fraction {ce.get('elite_fraction')}, window {ce.get('window')}, stride {ce.get('stride')}, "
                f"at most {ce.get('max_iterations')} iterations per phase")
    if method == "least_squares":
        ls = spec.get("ls", {})
        ends = spec.get("ends", "open")
        ends_text = ("open ends (nothing assumed after the section)" if ends == "open" else
                     "known ends (the flat lead-out taken as known: an optimistic bound, true of a simulation only)")
        return (f"{head}: regularised least squares over the whole record, channels "
                f"{', '.join(spec.get('channels', []))}; weight by {spec.get('regularisation', 'ml')}; {ends_text}; "
                f"prior {ls.get('prior')} (waves beyond {ls.get('prior_length')} m held near zero)")
    if method == "double_integration":
        band = spec.get("band", (1.0, 50.0))
        return f"{head}: the leading bogie's acceleration band-passed ({band[0]:g}-{band[1]:g} m) and integrated twice"
    return head


def kruskal_text(kw: dict) -> str:
    """The Kruskal-Wallis result in words, with what its power allows one to conclude."""
    if not np.isfinite(kw["p_value"]):
        return f"Kruskal-Wallis test of the SSD error between levels: {kw['note'] or 'not possible'}."
    sizes = ", ".join(f"{n} at {level_label(v)}" for v, n in zip(kw["levels"], kw["n"]))
    head = (f"Kruskal-Wallis test of the SSD error over the levels with at least two ok cases (ok cases: {sizes}): "
            f"H = {kw['statistic']:.3g}, p = {kw['p_value']:.3g}; at the {100 * kw['alpha']:g} % level, ")
    if kw["reject"]:
        return head + "the SSD error differs between the uncertainty levels (against the paper's claim)."
    return head + ("no evidence that the SSD error differs between the uncertainty levels. With these sample sizes "
                   "and a heavy-tailed SSD the test has little power: \"no evidence of a difference\" is not "
                   "evidence of no difference, so this does not show that the SSD is the same at every level "
                   "(the paper's claim); the medians below say more.")


def _trend_clause(name: str, first: float, last: float, how: str) -> str:
    words = {"increasing": "rising at every step", "decreasing": "falling at every step", "flat": "unchanged",
             "mixed": ("higher at the highest level, but not rising at every step" if last > first
                       else "lower at the highest level, but not falling at every step")}
    return f"the {name} goes from {first:.3g} mm to {last:.3g} mm ({words[how]})"


def level_trend_section(table: pd.DataFrame, kw: dict) -> list:
    """The table of :func:`railmc.reporting.statistics.error_by_level` and whether its measures rise with the level."""
    band_columns = [c for c in table.columns if c.startswith("band_error_std_")]
    measures = [("median RMS error", "rms_error_median"), ("median detrended RMS error", "rms_detrended_median")]
    measures += [(f"error std in the {c.split('_')[-2]}-{c.split('_')[-1]} m band", c) for c in band_columns]
    shown = table.rename(columns={"n_ok": "ok", "rms_error_median": "RMS error median (mm)",
                                  "rms_error_iqr": "RMS error IQR (mm)",
                                  "rms_detrended_median": "detrended RMS median (mm)",
                                  "rms_detrended_iqr": "detrended RMS IQR (mm)",
                                  **{c: f"error std {c.split('_')[-2]}-{c.split('_')[-1]} m (mm)"
                                     for c in band_columns}})
    shown.index = [level_label(v) for v in shown.index]
    shown.index.name = "uncertainty"
    with_data = table[table["n_ok"] > 0]
    if len(with_data) < 2:
        text = "Fewer than two levels have ok cases: there is no trend over the levels to describe."
    else:
        low, high = level_label(with_data.index[0]), level_label(with_data.index[-1])
        clauses, higher, rising, counted = [], 0, 0, 0
        for name, column in measures:
            values = with_data[column].to_numpy(dtype=float)
            if not np.isfinite(values).all():  # a band without components: no measure over every level
                continue
            how = trend(values)
            counted += 1
            higher += int(values[-1] > values[0])
            rising += int(how == "increasing")
            clauses.append(_trend_clause(name, values[0], values[-1], how))
        if not counted:
            verdict = "No measure has a value at every level with ok cases."
        elif higher == counted:
            verdict = "The errors do rise with the uncertainty level" + (
                ", although the Kruskal-Wallis test of the SSD found no significant difference."
                if kw.get("reject") is False else ".")
        elif higher == 0:
            verdict = "None of them is higher at the highest uncertainty level."
        else:
            verdict = "So not every measure of the error rises with the uncertainty level."
        text = (f"From the lowest level ({low}) to the highest ({high}), " + "; ".join(clauses) + ". "
                f"{higher} of these {counted} measures are higher at the highest level than at the lowest, "
                f"{rising} of them rising at every step. " + verdict) if counted else verdict
    return [("h3", "Errors by uncertainty level: medians and spread"),
            ("p", "Median and interquartile range (IQR) over the ok cases of the RMS error and of the RMS error "
                  "about its linear trend (the medians resist the heavy tails that move the means), and the std of "
                  "the error in each wavelength band (RMS over the ok cases; see below). Table: "
                  "[error_by_level.csv](error_by_level.csv)."),
            ("table", shown, True), ("p", text)]


def correlation_section(corr: pd.DataFrame) -> list:
    """The pooled Spearman correlations of the SSD with the properties, and the count significant after Holm."""
    pooled = corr[corr["scope"] == "pooled"]
    per_level = corr[corr["scope"] == "level"]

    def count(rows, column):
        return int((rows[column] < ALPHA).sum()), int(rows[column].notna().sum())

    (holm_pooled, tested_pooled), (holm_level, tested_level) = count(pooled, "p_holm"), count(per_level, "p_holm")
    raw_pooled, raw_level = count(pooled, "p_value")[0], count(per_level, "p_value")[0]
    n_props = pooled["property"].nunique()
    text = (f"With {n_props} properties tested in each scope, the p-values are corrected by Holm-Bonferroni within "
            f"each scope (the pooled cases, and each level's cases on their own; column p_holm). Significant at "
            f"{100 * ALPHA:g} % after the correction: {holm_pooled} of the {tested_pooled} pooled correlations and "
            f"{holm_level} of the {tested_level} per-level ones (before it: {raw_pooled} and {raw_level}).")
    return [("h3", "Correlation of the SSD error with the drawn properties"),
            ("p", "Spearman rank correlation of each case's SSD with the relative deviation value/nominal - 1 "
                  "of each drawn property, over the ok cases of the levels above 0 pooled (per level in "
                  "[property_correlations.csv](property_correlations.csv))."),
            ("table", pooled.drop(columns=["scope", "level"]), False), ("p", text)]


def band_section(ds, band_table: pd.DataFrame) -> list:
    """The error by wavelength band: how the bands are made, the first band's reach, the table and figure."""
    bands = band_table.copy()
    record = bands["record_length"].dropna()
    first = bands.loc[bands["lambda_min"].idxmin()] if len(bands) else None
    reach = ""
    two_dx = 2 * scan_spacing(ds)
    if first is not None and np.isfinite(two_dx):
        speed = study_info(ds).get("speed_kmh")
        at = f" at {speed:g} km/h" if speed is not None else ""
        lo, hi = float(first["lambda_min"]), float(first["lambda_max"])
        if lo <= two_dx:
            reach = (f" The first band, {first['band']}, holds every component shorter than {hi:g} m: the shortest "
                     f"wavelength of a record is twice the scan spacing, {two_dx:.3g} m here{at}.")
        else:
            reach = (f" The first band, {first['band']}, holds the components from {lo:g} m; the shorter ones, down "
                     f"to twice the scan spacing ({two_dx:.3g} m{at}), are in no band.")
        if lo <= RIPPLE_WAVELENGTH < hi:
            reach += (f" That is where the CE's instability ripple (about {RIPPLE_WAVELENGTH:g} m wavelength) "
                      "sits.")
    bands["level"] = [level_label(v) for v in bands["level"]]
    bands = bands.drop(columns=["lambda_min", "lambda_max", "record_length"]).rename(
        columns={"actual_std": "actual std (mm)", "inferred_std": "inferred std (mm)", "error_std": "error std (mm)",
                 "error_fraction": "share of error variance"})
    return [("h2", "Error by wavelength band"),
            ("p", "Standard deviation of the actual profile, the inferred profile and their difference within "
                  "each wavelength band, over the inferred section"
                  + (f" (a record of {record.iloc[0]:.4g} m)" if len(record) else "")
                  + ", by FFT masking of the mean-removed records (component k of N scans dx apart has "
                    "wavelength N dx / k; Parseval), combined over a level's ok tests as the RMS. A band longer "
                    "than the record holds no component (n/a). Drift of the inference shows as error in the "
                    "longest bands." + reach + " Table: [band_errors.csv](band_errors.csv)."),
            ("table", bands, False),
            ("figure", "band_errors", "Profile content and error by wavelength band")]


def reproducibility_section(ds, twin, comparison: pd.DataFrame | None, twin_text: str | None,
                            store_stem: str, notes=()) -> list[Block]:
    """Reproducibility across machines: the finding, the round-off twin's spread (or how to make one), the machine.

    ``comparison`` is :func:`railmc.reporting.reproducibility.roundoff_comparison` of the
    store and its ``twin`` (None without a twin), ``twin_text`` the twin's path as printed,
    ``store_stem`` the store's name without ``.zarr`` and ``notes`` why a twin was not used.
    """
    method = str(ds["method_name"].values) if "method_name" in ds.coords or "method_name" in ds else "ce"
    blocks: list[Block] = [("h2", "Reproducibility across machines"), ("p", roundoff_finding(method))]
    blocks += [("p", note) for note in notes]
    made = store_provenance(ds)
    if comparison is None:
        blocks.append(("p", f"No round-off twin was found (`{store_stem}_roundoff.zarr` beside the store), so the "
                            "spread is not measured here. Make one with `railmc run STUDY --perturb-measurement "
                            f"1e-12 --out {store_stem}_roundoff.zarr`, or with `railmc reproduce STUDY`, which makes "
                            "it; the report then compares the two case by case."))
    else:
        perturbation = float(twin.attrs.get("measurement_perturbation", float("nan")))
        shown = comparison.rename(columns={
            "n": "cases", "ssd_mean": "mean SSD", "ssd_mean_twin": "mean SSD, twin",
            "ssd_ratio_median": "median SSD ratio", "ssd_ratio_max": "largest SSD ratio",
            "rms_difference_median": "median RMS error difference (mm)",
            "rms_difference_max": "largest RMS error difference (mm)", "test_max_ratio": "test of the largest ratio"})
        shown.index = [level_label(v) for v in shown.index]
        shown.index.name = "uncertainty"
        blocks.append(("p", f"Measured spread: the round-off twin `{twin_text}` is the same study with every "
                            f"measurement perturbed by {perturbation:g} times its std. Over the cases ok in both, "
                            "per level: the mean SSD (mm²/m) of each, the median and the largest ratio "
                            "max(a/b, b/a) of the two SSDs a and b of a case, and the median and the largest "
                            "absolute difference of its two RMS errors. "
                            "Table: [roundoff_comparison.csv](roundoff_comparison.csv)."))
        blocks.append(("table", shown, True))
        with_cases = comparison[comparison["n"] > 0]
        if len(with_cases):
            worst = with_cases["ssd_ratio_max"].idxmax()
            blocks.append(("p", f"Over all {int(with_cases['n'].sum())} common ok cases the SSDs of a case differ "
                                f"by a factor of at most {with_cases.loc[worst, 'ssd_ratio_max']:.3g} (test "
                                f"{with_cases.loc[worst, 'test_max_ratio']} at {level_label(worst)}), although the "
                                f"inputs differ by {perturbation:g} of their std."))
        if perturbation == 0:
            blocks.append(("p", "Its measurement_perturbation is 0: the twin is a plain second run, so any "
                                "difference comes from the machines or libraries alone."))
    twin_machine = store_provenance(twin)["machine"] if twin is not None else None
    text = f"Machine of this store: {machine_text(made)}."
    if twin_machine is not None:
        text += (" The twin was made on the same machine." if twin_machine == made["machine"] and twin_machine
                 else f" Machine of the twin: {machine_text(store_provenance(twin))}.")
    blocks.append(("p", text))
    return blocks


def solver_convergence_text(counts: dict[str, dict[str, int]]) -> str:
    """How many cases of each method a solver stopped short of convergence on, or that none did.

    Not the convergence of the Monte Carlo estimates (:mod:`railmc.reporting.convergence`).

    ``counts`` is :func:`railmc.studies.store.converged_counts` of the store: per method,
    of the cases it has a result on, those ``converged``, ``stopped_short`` and ``unknown``.
    """
    short = {label: c for label, c in counts.items() if c["stopped_short"]}
    if short:
        text = ("Stopped short of convergence (a solver stage stopped at its iteration cap; the results are "
                "kept and counted in every table): " + "; ".join(
                    f"{label} on {c['stopped_short']} of its {sum(c.values())} case(s)" for label, c in short.items())
                + ". The store's convergence_note says which stage.")
        rest = [label for label in counts if label not in short]
        if rest:
            text += " No other method stopped short" + (f" ({', '.join(rest)})." if len(counts) > 1 else ".")
    else:
        text = "Solver convergence: no solver stage of any method stopped at its iteration cap on any case."
    unknown = {label: c["unknown"] for label, c in counts.items() if c["unknown"]}
    if unknown:
        text += " Not recorded for " + ", ".join(f"{label} on {n} case(s)" for label, n in unknown.items()) + "."
    return text


def failed_section(failed: pd.DataFrame) -> list:
    """The failed cases and their recorded messages (nothing when none failed)."""
    if not len(failed):
        return []
    return [("h2", "Failed cases"),
            ("p", f"{len(failed)} case(s) failed; they are left out of every figure and table. "
                  "Their recorded messages:"),
            ("table", failed.assign(level=[level_label(v) for v in failed["level"]]), False)]


def figure_sections(ds, figure_stems) -> list:
    """The sections of the profile, SSD-per-test and drawn-property figures (paper Figs 4 to 7)."""
    lv = levels(ds)
    stem = f"ssd_per_test_{level_stem(lv.min())}"
    blocks = [("h2", "Actual and inferred profiles (paper Fig. 4)"),
              ("figure", "profiles", "Actual profile (thick) and every inferred profile (thin), one panel per level"),
              ("h2", f"SSD error per test at {level_label(lv.min())} uncertainty (paper Fig. 5)"),
              ("figure", stem, f"SSD error per test at {level_label(lv.min())} uncertainty")]
    if any(s.startswith("properties_") for s in figure_stems):
        blocks.append(("h2", "Drawn properties per test (paper Figs 6 and 7)"))
        for level in lv[lv > 0]:
            blocks.append(("figure", f"properties_{level_stem(level)}",
                           f"Drawn property values and SSD per test at {level_label(level)} uncertainty"))
    return blocks
