"""The report of a realism study: each condition's survey scored against its truth, as recorded and corrected.

Reads the line stores of :func:`railmc.studies.realism.run_realism_study` (their
``actual_profile``), never the kernels: per (condition, treatment) the D1-band (3-25 m) RMS
error of the stitched profile, the bias of the D1 standard deviation per segment, how low the
D1 peaks are read, and per class the hits, misses and false alarms
(:func:`railmc.reporting.survey.detection_table`), written as ``realism.csv`` and ``realism.md``.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..io import atomic_output
from ..provenance import git_commit
from ..quality.filters import band_pass
from .document import render_markdown
from .survey import DETECTION_CLASSES, detection_table, mm_table, survey_segments

__all__ = ["REALISM_FILES", "D1_BAND", "D2_BAND", "realism_scores", "stores_commits", "realism_table",
           "check_report_target", "write_realism_report"]

#: The report's files in the study's output directory.
REALISM_FILES = ("realism.csv", "realism.md")
#: The bands (m) of the RMS errors: D1 and D2 (the longer waves a bias and drift reach first).
D1_BAND, D2_BAND = (3.0, 25.0), (25.0, 70.0)
_MM = 1e3
#: How far before ``score_from`` (m) a scored segment may start.
SCORE_SLACK = 1.0


def realism_scores(line, limits=None, score_from: float = 0.0) -> dict:
    """One surveyed line's scores against its truth (lengths in mm).

    Parameters
    ----------
    line : xarray.Dataset
        A line with an ``actual_profile`` (:func:`railmc.line_profile` of a line study's store).
    limits : QualityLimits, optional
        As for :func:`railmc.reporting.survey.survey_segments`.
    score_from : float
        Where the scores start (m along the line): the samples past it, the segments that
        start there or later (less 1 m: a calibrated line's chainage starts a little off its
        recorded position).

    Returns
    -------
    dict
        ``D1_error`` and ``D2_error`` (RMS of the D1- and D2-band error over the inferred
        samples), ``D1_std_bias`` (mean of inferred minus actual D1 standard deviation per segment), ``D1_max_low`` and
        ``D1_max_low_worst`` (mean and largest of actual minus inferred D1 peak per segment),
        ``segments``, and per class of :data:`DETECTION_CLASSES` ``<class>_actual``,
        ``_hits``, ``_misses``, ``_false_alarms``.
    """
    segments = survey_segments(line, limits=limits)
    segments = segments.isel(segment=np.flatnonzero(segments["segment_start"].values >= score_from - SCORE_SLACK))
    inferred = np.asarray(line["inferred_profile"].values, dtype=float)
    actual = np.asarray(line["actual_profile"].values, dtype=float)
    x = np.asarray(line["x"].values, dtype=float)
    inside = np.isfinite(inferred) & (x >= score_from - SCORE_SLACK)
    error = band_pass(inferred[inside] - actual[inside], float(x[1] - x[0]), D1_BAND)
    error_d2 = band_pass(inferred[inside] - actual[inside], float(x[1] - x[0]), D2_BAND)
    std_error = np.asarray(segments["D1_std"].values - segments["actual_D1_std"].values, dtype=float)
    low = np.asarray(segments["actual_D1_max"].values - segments["D1_max"].values, dtype=float)
    out = {"D1_error": _MM * float(np.sqrt(np.mean(error**2))), "D2_error": _MM * float(np.sqrt(np.mean(error_d2**2))),
           "D1_std_bias": _MM * float(np.nanmean(std_error)),
           "D1_max_low": _MM * float(np.nanmean(low)), "D1_max_low_worst": _MM * float(np.nanmax(low)),
           "segments": int(segments.sizes["segment"])}
    for row in detection_table(segments).itertuples():
        for name in ("actual", "hits", "misses", "false_alarms"):
            out[f"{row.limit_class}_{name}"] = int(getattr(row, name))
    return out


def stores_commits(stores: dict) -> list[str]:
    """The commits of railmc that made the stores (their ``provenance``), each once, in the stores' order."""
    import json

    from ..studies.line import open_line

    commits: list[str] = []
    for store in stores.values():
        commit = json.loads(open_line(store).attrs.get("provenance", "{}")).get("git_commit") or "unknown"
        if commit not in commits:
            commits.append(commit)
    return commits


def realism_table(stores: dict, score_from: float = 0.0) -> pd.DataFrame:
    """Every run's :func:`realism_scores`: one row per (condition, treatment) of ``stores``
    (``{(condition, treatment): line store path}``), in that order; a calibrated run's
    calibration (``gain``, ``bias`` of the bounce, ``odometer_scale``, ``odometer_offset``) beside it."""
    import json

    from ..studies.line import line_profile, open_line

    rows = []
    for (condition, treatment), store in stores.items():
        ds = open_line(store)
        row = {"condition": condition, "treatment": treatment,
               **realism_scores(line_profile(ds), score_from=score_from)}
        if "recording_calibration" in ds.attrs:
            cal = json.loads(ds.attrs["recording_calibration"])
            row.update(gain=cal["gain"].get("bogie_acceleration", np.nan),
                       bias=cal["bias"].get("bogie_acceleration", np.nan), odometer_scale=cal["odometer_scale"],
                       odometer_offset=cal["odometer_offset"])
        rows.append(row)
    return pd.DataFrame(rows)


def check_report_target(out, *, overwrite: bool) -> None:
    """Refuse, before any run, a directory that holds the report's files already (unless ``overwrite``)."""
    from ..errors import StudyError

    existing = [name for name in REALISM_FILES if (Path(out) / name).exists()]
    if existing and not overwrite:
        raise StudyError(f"{Path(out) / existing[0]} exists: replace the study's report with --overwrite (or "
                         "continue the study with --resume)")


def _blocks(study, table: pd.DataFrame, commits=()) -> list:
    conditions = ", ".join(f"{name} ({' + '.join(tables) or 'none'})" for name, tables in study.conditions.items())
    t = study.truth
    given = [f"[truth.{name}] " + ", ".join(f"{k} = {v}" for k, v in getattr(t, name).items())
             for name in ("sensor", "logger", "odometer", "vehicle", "track") if getattr(t, name)]
    line = study.line
    speeds = f"{min(line.speed_kmh):g} to {max(line.speed_kmh):g} km/h"
    score_cols = {"condition": "condition", "treatment": "treatment", "D1_error": "D1 RMS error (mm)",
                  "D2_error": "D2 RMS error (mm)",
                  "D1_std_bias": "D1 std bias (mm)", "D1_max_low": "D1 peaks low (mm)",
                  "D1_max_low_worst": "worst peak low (mm)"}
    scores = mm_table(table[list(score_cols)], score_cols)
    detection = table[["condition", "treatment"]].copy()
    for name in DETECTION_CLASSES:
        detection[name] = [f"{h}/{a} hit, {f} false" for h, a, f in
                           zip(table[f"{name}_hits"], table[f"{name}_actual"], table[f"{name}_false_alarms"])]
    return [("h1", f"railmc realism study: {study.name}"),
            ("p", f"{line.length / 1e3:g} km of FRA class {line.track_class} at {speeds}, {100 * line.noise:g} % "
                  "white sensor noise, surveyed in segments of "
                  f"{study.survey.segment_length:g} m with an open start at each. Conditions: {conditions}."),
            ("list", given),
            ("p", f"Surveys made by railmc at commit {', '.join(f'`{c}`' for c in commits)}; this report at "
                  f"commit `{git_commit() or 'unknown'}`."),
            ("p", "Treatments: uncorrected, the recording states nothing and is inferred as it is; corrected, the "
                  "recording states its logger (the condition's filter, or none) with the drift high-pass of data "
                  "and model (railmc.LoggerParams), which the survey's model follows, but neither corrects a gain, "
                  "an odometer's scale or a vehicle not as believed; calibrated, corrected and first calibrated "
                  f"(railmc.calibrate) on the line's first {study.reference_length:g} m, their true geometry the "
                  "reference, the survey then believing the calibrated vehicle and track. "
                  f"Every run is scored from {study.scored_from:g} m on."),
            ("h2", "Errors against the truth"),
            ("p", "D1 (3-25 m) and D2 (25-70 m) RMS error of the stitched profile over its inferred samples; the "
                  "mean of the inferred minus the actual D1 standard deviation per segment; the mean and the largest "
                  "of the actual minus the inferred D1 peak (mean to peak) per segment. Scored at the actual profile "
                  "under the wheel at each sample's time."),
            ("table", scores, False),
            ("h2", "Segments found"),
            ("p", "Per class (EN 13848-5 limits for the line's speed): segments at or above it by both the actual "
                  "and the inferred profile, of those by the actual one, and false alarms (by the inferred only)."),
            ("table", detection, False),
            *_calibration_blocks(table),
            ("p", "Every number: [realism.csv](realism.csv).")]


def _calibration_blocks(table: pd.DataFrame) -> list:
    if "gain" not in table:
        return []
    rows = table.dropna(subset=["gain"])[["condition", "treatment", "gain", "bias", "odometer_scale",
                                          "odometer_offset"]]
    rename = {"condition": "condition", "treatment": "treatment", "gain": "gain (bounce)",
              "bias": "bias (m s-2)", "odometer_scale": "odometer scale", "odometer_offset": "odometer offset (m)"}
    return [("h2", "Calibrations"),
            ("p", "What each calibrated run's calibration found (railmc.calibrate): the bounce's gain and bias, the "
                  "odometer's scale and offset (chainage = offset + scale x recorded position)."),
            ("table", mm_table(rows, rename), False)]


def write_realism_report(study, stores: dict, out, *, overwrite: bool = False) -> dict:
    """Write ``realism.csv`` and ``realism.md`` of a realism study's stores into ``out``.

    Both are written beside ``out`` first and moved in together (:func:`railmc.io.atomic_output`
    with ``merge=True``); an existing report is replaced only with ``overwrite``.
    """
    check_report_target(out, overwrite=overwrite)
    table = realism_table(stores, score_from=study.scored_from)
    commits = stores_commits(stores)
    out = Path(out)
    with atomic_output(out, merge=True) as target:
        table.to_csv(target / "realism.csv", index=False, float_format="%.4f")
        (target / "realism.md").write_text(render_markdown(_blocks(study, table, commits)), encoding="utf-8")
    return {name: out / name for name in REALISM_FILES}
