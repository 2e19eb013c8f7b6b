"""The known defects of a surveyed line: each one's local D1 peak and class, actual and inferred, found or not.

A line's ``attrs["defects"]`` is a JSON list (or a list) of
``{"kind": "dip" | "hump" | "joint", "start": m, "length": m, "amplitude": m}``, the
amplitude signed (negative for a dip): isolated defects added to a simulated line. Other
keys are ignored. See :mod:`railmc.reporting.survey` for the line.
"""
from __future__ import annotations

import json
import math
import numbers

import numpy as np
import pandas as pd

from ..quality.filters import LEVEL_BANDS
from ..quality.limits import QualityLimits
from .survey import MM_PER_M, NOT_INFERRED, check_line, class_rank, line_quality, segments_limits

__all__ = ["DEFECT_KINDS", "DEFECT_MARGIN", "line_defects", "defect_detection"]

#: Kinds of defect a line's ``defects`` attr may name.
DEFECT_KINDS = ("dip", "hump", "joint")
#: Half the longest D1 wavelength (m): the neighbourhood of a defect its local D1 peak is taken over.
DEFECT_MARGIN = LEVEL_BANDS["D1"][1] / 2


def line_defects(line) -> list[dict]:
    """The line's ``defects`` attr as a list of checked dicts (empty without it)."""
    raw = line.attrs.get("defects")
    if raw is None:
        return []
    if isinstance(raw, (str, bytes)):
        try:
            raw = json.loads(raw)
        except json.JSONDecodeError as exc:
            raise ValueError(f"line's attrs['defects'] is not valid JSON: {exc}") from None
    if not isinstance(raw, list):
        raise ValueError(f"line's attrs['defects'] must be a JSON list of defects, got {type(raw).__name__}")
    out = []
    for i, d in enumerate(raw):
        where = f"line's attrs['defects'][{i}]"
        if not isinstance(d, dict):
            raise ValueError(f"{where} must be an object with kind, start, length and amplitude, got {d!r}")
        missing = [k for k in ("kind", "start", "length", "amplitude") if k not in d]
        if missing:
            raise ValueError(f"{where} has no {missing[0]!r}; a defect has kind, start, length and amplitude (m)")
        if d["kind"] not in DEFECT_KINDS:
            raise ValueError(f"{where}.kind must be one of {list(DEFECT_KINDS)}, got {d['kind']!r}")
        for key in ("start", "length", "amplitude"):
            v = d[key]
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v) or (
                    key == "length" and v < 0):
                raise ValueError(f"{where}.{key} must be a finite number of m{' >= 0' if key == 'length' else ''}, "
                                 f"got {v!r}")
        out.append({"kind": d["kind"], "start": float(d["start"]), "length": float(d["length"]),
                    "amplitude": float(d["amplitude"])})
    return out


def _local_peak(d1, x, lo, hi) -> float:
    """Mean to peak of the finite D1 in ``lo <= x <= hi`` (NaN when there is none)."""
    part = d1[(x >= lo) & (x <= hi)]
    part = part[np.isfinite(part)]
    return float(np.abs(part - part.mean()).max()) if part.size else float("nan")


def _peak_class(peak: float, limits: QualityLimits) -> str:
    """Class of an isolated-defect peak (m) against the D1 isolated-defect limits."""
    if not np.isfinite(peak):
        return NOT_INFERRED
    if peak >= limits.d1_immediate_action:
        return "immediate_action"
    if peak >= limits.d1_intervention:
        return "intervention"
    return "alert" if peak >= limits.d1_alert else "ok"


def defect_detection(line, segments, limits=None) -> pd.DataFrame:
    """Each known defect of a line: its local D1 peak and class, actual and inferred, and whether it was found.

    The local peak is the mean to peak of D1 (``max |D1 - mean(D1)|``, D1 of
    :func:`railmc.track_quality` of the whole profile) over the defect widened by
    :data:`DEFECT_MARGIN` (12.5 m, half the longest D1 wavelength) on either side, the
    inferred one over the inferred samples there; its class applies the isolated-defect
    limits alone (``d1_alert``, ``d1_intervention``, ``d1_immediate_action``; no
    standard-deviation limit), ``"not_inferred"`` when no sample there was inferred.

    Found: when the actual class is "alert" or above, the inferred class is "alert" or
    above too (``same_class`` says whether it is the same class); when the actual class
    is "ok" (a defect below every limit, e.g. a 2 mm joint), the inferred peak is within
    50 % of the actual one. A defect not inferred at all is not found.

    Parameters
    ----------
    line : xarray.Dataset
        A line (see :mod:`railmc.reporting.survey`) with an ``actual_profile`` and
        ``attrs["defects"]``.
    segments : xarray.Dataset
        Its :func:`~railmc.reporting.survey.survey_segments`: gives the class of the segment holding each defect.
    limits : QualityLimits, optional
        By default the limits ``segments`` was classified with.

    Returns
    -------
    pandas.DataFrame
        One row per defect: ``kind``, ``start_m``, ``length_m``, ``amplitude_mm``,
        ``actual_D1_peak_mm``, ``inferred_D1_peak_mm``, ``actual_class``,
        ``inferred_class``, ``segment_class`` (the inferred class of the segment holding the
        defect's start, "not_inferred" for a segment left out), ``same_class``, ``found``.
        No row for a line without defects.
    """
    check_line(line)
    if "actual_profile" not in line.variables:
        raise ValueError("defect_detection needs the line's actual_profile (the truth the defects are judged by)")
    limits = segments_limits(segments) if limits is None else limits
    if not isinstance(limits, QualityLimits):
        raise TypeError(f"limits must be a QualityLimits (see railmc.quality_limits), got {type(limits).__name__}")
    columns = ["kind", "start_m", "length_m", "amplitude_mm", "actual_D1_peak_mm", "inferred_D1_peak_mm",
               "actual_class", "inferred_class", "segment_class", "same_class", "found"]
    defects = line_defects(line)
    if not defects:
        return pd.DataFrame(columns=columns)
    x = np.asarray(line["x"].values, dtype=float)
    d1_inferred = np.asarray(line_quality(line, "inferred_profile")["D1"].values)
    d1_actual = np.asarray(line_quality(line, "actual_profile")["D1"].values)
    starts = np.asarray(segments["segment_start"].values, dtype=float)
    ends = np.asarray(segments["segment_end"].values, dtype=float)
    rows = []
    for i, d in enumerate(defects):
        lo, hi = d["start"] - DEFECT_MARGIN, d["start"] + d["length"] + DEFECT_MARGIN
        if hi < x[0] or lo > x[-1]:
            raise ValueError(f"line's attrs['defects'][{i}] ({d['start']:g} m, {d['length']:g} m long) lies off the "
                             f"line ({x[0]:g} to {x[-1]:g} m)")
        actual, inferred = _local_peak(d1_actual, x, lo, hi), _local_peak(d1_inferred, x, lo, hi)
        actual_class, inferred_class = _peak_class(actual, limits), _peak_class(inferred, limits)
        if inferred_class == NOT_INFERRED or actual_class == NOT_INFERRED:
            found = False
        elif class_rank([actual_class])[0] >= 1:
            found = bool(class_rank([inferred_class])[0] >= 1)
        else:
            found = bool(abs(inferred - actual) <= 0.5 * actual)
        k = int(np.searchsorted(starts, d["start"], side="right")) - 1  # segment k: start_k <= x < end_k
        held = k >= 0 and (d["start"] < ends[k] or d["start"] == ends[k] == segments.attrs.get("line_end"))
        segment_class = str(segments["limit_class"].values[k]) if held else NOT_INFERRED
        rows.append({"kind": d["kind"], "start_m": d["start"], "length_m": d["length"],
                     "amplitude_mm": MM_PER_M * d["amplitude"], "actual_D1_peak_mm": MM_PER_M * actual,
                     "inferred_D1_peak_mm": MM_PER_M * inferred, "actual_class": actual_class,
                     "inferred_class": inferred_class, "segment_class": segment_class,
                     "same_class": inferred_class == actual_class, "found": bool(found)})
    return pd.DataFrame(rows, columns=columns)
