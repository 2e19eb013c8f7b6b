"""The track quality of a surveyed line, per segment: statistics, classes, the CSV, detection counts.

A *line* is an :class:`xarray.Dataset` over dim ``x`` (coordinate ``x``, m along the line,
uniformly spaced): ``inferred_profile`` (m; NaN over what was not inferred, the settling
length at the start and possibly the very end), ``inferred_profile_std`` (m, posterior
standard deviation), optionally ``actual_profile`` (m, the truth of a simulated line),
``speed`` (m/s) and a ``time`` coordinate (s); its attrs may hold ``defects`` (a JSON list,
see :mod:`~railmc.reporting.survey_defects`) and ``settling_length`` (m).

Segments
    Segments of ``L`` = the limits' ``std_segment_length`` (200 m) anchored at ``x[0]``,
    whatever was inferred: segment ``k`` holds ``x[0] + k L <= x < x[0] + (k + 1) L``, the
    last ends at the last sample and may be shorter (the rule of
    :func:`railmc.track_quality`). D1, D2 and the chord are those of
    :func:`railmc.track_quality` of the whole inferred section; each segment's statistics
    (population std; mean to peak, ``max |D - mean(D)|``) are those of
    :func:`railmc.quality.segment_statistics` (``extent="record"``), the routine of
    :func:`railmc.track_quality` too, taken over its inferred samples only, so a partly
    inferred segment is classified from its inferred part by the same limits
    (``inferred_fraction`` says how much), and a segment with no inferred sample is left out.
    The actual profile is band-passed over the whole line and its statistics taken over the
    same samples, so that ``*_error`` measures the inference, not the coverage.

Posterior band
    ``profile_std`` is the mean posterior std of the elevations in a segment. From the
    marginal std alone no interval of ``D1_std`` can be given: the spread of a band-passed
    level depends on the posterior correlation of elevations 3 to 25 m apart.

Posterior draws
    A line with ``inferred_profile_samples`` (over ``sample``, ``x``: posterior draws, which
    carry that correlation, :func:`railmc.infer`'s ``samples``) is graded draw by draw: each
    draw's D1 and its statistics per segment by the same routines as the estimate's
    (:func:`railmc.track_quality`, :func:`railmc.quality.segment_statistics`,
    :func:`railmc.limit_class`). ``P_alert``, ``P_intervention`` and ``P_immediate_action``
    are the shares of draws at or past each class; ``D1_std_lo``/``_hi`` and
    ``D1_max_lo``/``_hi`` the 5 % and 95 % quantiles of the draws (a 90 % interval);
    ``en_13848_6_class`` the EN 13848-6 class A-E of the estimate's D1 std
    (:mod:`railmc.quality.classes`, for the limits' speed; empty outside its bands 80-120
    and 120-160 km/h) and ``P_en_13848_6_class`` the share of draws in that class. With a
    ``risk`` level, ``risk_class`` is the worst class whose probability reaches it and
    ``at_risk`` whether there is one (a segment to visit: better a visit than a miss).

:func:`~railmc.reporting.survey_defects.defect_detection` and the strip map and report of
:mod:`~railmc.reporting.survey_report` are importable from here too.
"""
from __future__ import annotations

import math
import numbers
from pathlib import Path

import numpy as np
import pandas as pd
import xarray as xr

from ..io import atomic_output
from ..numerics import RELATIVE_TOLERANCE
from ..quality.filters import CHORD_HALF_LENGTH, LEVEL_BANDS
from ..quality.limits import LIMIT_CLASSES, QualityLimits, limit_class
from ..quality.profile import track_quality
from ..quality.statistics import segment_statistics
from .survey_draws import (
    DETECTION_CLASSES,
    DRAW_COLUMNS,
    INTERVAL_QUANTILES,
    add_draw_columns,
    check_risk,
    class_rank,
)
from .survey_limits import DEFAULT_SPEED_KMH, limits_speed_kmh, segments_limits, speed_range_kmh, survey_limits
from .survey_text import comb_text, convergence_text, logger_text

__all__ = ["CSV_COLUMNS", "DRAW_COLUMNS", "INTERVAL_QUANTILES", "check_risk",
           "DETECTION_CLASSES", "DEFAULT_SPEED_KMH", "MM_PER_M", "NOT_INFERRED", "check_line",
           "line_quality", "segments_limits", "class_rank", "check_new_files", "survey_segments", "segments_frame",
           "write_segments_csv", "detection_table", "survey_limits", "limits_speed_kmh", "convergence_text",
           "comb_text", "logger_text", "mm_table"]

#: First columns of ``segments.csv``, in this order (positions in m, lengths in mm).
CSV_COLUMNS = ("segment_start", "segment_end", "D1_std", "D2_std", "D1_max", "D2_max", "limit_class")
#: Millimetres per metre: the unit of the tables.
MM_PER_M = 1e3
#: The class of something not inferred at all (never a segment's: those are left out).
NOT_INFERRED = "not_inferred"
# the names this module passes on from the survey's other modules (imported on first use)
_ELSEWHERE = {"defect_detection": "survey_defects", "fig_strip_map": "survey_report", "strip_map": "survey_report",
              "write_survey": "survey_report"}

_RANK = {name: rank for rank, name in enumerate(LIMIT_CLASSES)}
_STATS = ("D1_std", "D2_std", "D1_max", "D2_max", "chord_max")
_DESCRIPTIONS = {
    "D1_std": "standard deviation of D1 (3-25 m) in the segment",
    "D2_std": "standard deviation of D2 (25-70 m) in the segment",
    "D1_max": "mean to peak of D1 in the segment, max |D1 - mean(D1)|",
    "D2_max": "mean to peak of D2 in the segment, max |D2 - mean(D2)|",
    "chord_max": f"largest |mid-ordinate| of a {2 * CHORD_HALF_LENGTH:g} m chord in the segment",
}


def __getattr__(name):
    if name in _ELSEWHERE:
        from importlib import import_module

        return getattr(import_module(f".{_ELSEWHERE[name]}", __package__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# -- the line --------------------------------------------------------------------------

def check_line(line) -> None:
    """Refuse a line that breaks the contract (see the module), naming the variable."""
    if not isinstance(line, xr.Dataset):
        raise TypeError(f"line must be an xarray.Dataset, got {type(line).__name__}")
    if "x" not in line.dims or "x" not in line.coords:
        raise ValueError(f"line must have a dim 'x' with an 'x' coordinate (m), got dims {tuple(line.dims)}")
    for name in ("inferred_profile", "inferred_profile_std"):
        if name not in line.data_vars:
            raise ValueError(f"line has no {name!r}; a line holds inferred_profile and inferred_profile_std "
                             "(m over x), optionally actual_profile and speed")
    for name in ("inferred_profile", "inferred_profile_std", "actual_profile", "speed"):
        if name in line.variables and line[name].dims != ("x",):
            raise ValueError(f"line's {name!r} must lie over dim 'x' alone, got dims {line[name].dims}")


def _array(line, name) -> np.ndarray:
    return np.asarray(line[name].values, dtype=float)


def _profile(line, name) -> xr.DataArray:
    return xr.DataArray(_array(line, name), dims="x", coords={"x": _array(line, "x")}, name=name)


def line_quality(line, name) -> xr.Dataset:
    """:func:`railmc.track_quality` of one of the line's profiles; its errors name the variable."""
    try:
        return track_quality(_profile(line, name))
    except ValueError as exc:
        raise ValueError(f"line's {name}: {exc}") from None


def _classes(stats: xr.Dataset, limits: QualityLimits) -> np.ndarray:
    """:func:`railmc.limit_class` of segment statistics."""
    return np.asarray(limit_class(stats, limits).values).astype(str)


def survey_segments(line, *, limits=None, speed_kmh=None, segment_length=None, risk=None) -> xr.Dataset:
    """Track quality per segment of a surveyed line, inferred (and actual when known).

    Parameters
    ----------
    line : xarray.Dataset
        A line (see the module): ``inferred_profile``, ``inferred_profile_std`` over ``x``,
        optionally ``actual_profile`` and ``speed``.
    limits : QualityLimits, optional
        Limits to classify against. By default ``railmc.quality_limits(speed_kmh)``.
    speed_kmh : float, optional
        Running speed the limits are looked up for (only without ``limits``); by default the
        line's maximum ``speed`` in km/h rounded up to a whole 10 km/h, or
        :data:`DEFAULT_SPEED_KMH` for a line without speed.
    segment_length : float, optional
        Length of the segments (m); must be the limits' ``std_segment_length`` (the default),
        the segment the D1 standard-deviation limit applies to.

    Returns
    -------
    xarray.Dataset
        Over dim ``segment`` (the index of the segment along the line; coords
        ``segment_start`` and ``segment_end``, m), only the segments with an inferred
        sample: ``D1_std``, ``D2_std``, ``D1_max``, ``D2_max``, ``chord_max`` (m),
        ``profile_std`` (m, mean posterior std), ``inferred_fraction`` and ``limit_class``
        (strings of :data:`railmc.quality.LIMIT_CLASSES`). With an
        ``actual_profile``, also ``actual_<name>`` of the same five, ``actual_limit_class``
        and ``<name>_error`` = inferred - actual of D1/D2 std and max. The attrs hold the
        limits (``limit_*``, :meth:`QualityLimits.as_attrs`), ``limits_origin`` and the
        line's extent. A line with posterior draws adds :data:`DRAW_COLUMNS` (without
        ``risk_class`` and ``at_risk`` when no ``risk`` is given). See the module for the
        segments, the posterior band and the draws.
    risk : float, optional
        A probability 0 < risk <= 1: with posterior draws, each segment whose probability of
        a class reaches it is ``at_risk`` (refused for a line without draws).
    """
    check_line(line)
    risk = check_risk(risk)
    if risk is not None and "inferred_profile_samples" not in line.variables:
        raise ValueError("risk needs a line with posterior draws (inferred_profile_samples): infer it with samples")
    limits, origin = survey_limits(line, limits, speed_kmh)
    if segment_length is None:
        segment_length = limits.std_segment_length
    if isinstance(segment_length, bool) or not isinstance(segment_length, numbers.Real) or not math.isclose(
            segment_length, limits.std_segment_length, rel_tol=RELATIVE_TOLERANCE):
        raise ValueError(f"segment_length must be the limits' std_segment_length, {limits.std_segment_length:g} m "
                         f"(the segment the D1 standard-deviation limit applies to), got {segment_length!r}")
    segment_length = float(segment_length)
    x = _array(line, "x")
    inferred = line_quality(line, "inferred_profile")
    if not np.isfinite(np.asarray(inferred["D1"].values)).any():
        raise ValueError(f"line's inferred_profile: D1 is not defined (the inferred section is shorter than "
                         f"{LEVEL_BANDS['D1'][1]:g} m): the segments cannot be classified")
    mask = np.isfinite(np.asarray(inferred["D1"].values))
    # the line's segments from its first sample, the statistics over the inferred samples alone
    every = segment_statistics(inferred, segment_length, where=mask, extent="record",
                               means={"profile_std": _array(line, "inferred_profile_std")})
    keep = np.asarray(every["samples_used"].values) > 0
    stats = every.isel(segment=np.flatnonzero(keep))
    ds = xr.Dataset(coords={"segment": ("segment", np.asarray(stats["segment"].values)),
                            "segment_start": ("segment", np.asarray(stats["segment_start"].values),
                                              {"units": "m", "long_name": "segment start"}),
                            "segment_end": ("segment", np.asarray(stats["segment_end"].values),
                                            {"units": "m", "long_name": "segment end"})})
    for name in _STATS:
        ds[name] = ("segment", stats[name].values, {"units": "m", "long_name": f"inferred: {_DESCRIPTIONS[name]}"})
    ds["profile_std"] = ("segment", stats["profile_std"].values, {
        "units": "m", "long_name": "mean posterior standard deviation of the inferred elevations in the segment"})
    ds["inferred_fraction"] = ("segment", stats["samples_used"].values / stats["samples"].values, {
        "units": "1", "long_name": "share of the segment's samples inferred"})
    ds["limit_class"] = ("segment", _classes(stats, limits), {
        "long_name": "EN 13848-5 class of the inferred D1 (of the segment's inferred part)"})
    if "actual_profile" in line.variables:
        actual = line_quality(line, "actual_profile")
        pick = mask & np.isfinite(np.asarray(actual["D1"].values))
        truth = segment_statistics(actual, segment_length, where=pick, extent="record").isel(
            segment=np.flatnonzero(keep))
        for name in _STATS:
            ds[f"actual_{name}"] = ("segment", truth[name].values, {
                "units": "m", "long_name": f"actual: {_DESCRIPTIONS[name]} (over the inferred samples)"})
        if not np.all(np.isfinite(truth["D1_max"].values)):
            raise ValueError("line's actual_profile: D1 is not defined over every inferred segment: the actual "
                             "classes cannot be computed")
        ds["actual_limit_class"] = ("segment", _classes(truth, limits), {
            "long_name": "EN 13848-5 class of the actual D1 over the segment's inferred part"})
        for name in _STATS[:4]:
            ds[f"{name}_error"] = ("segment", stats[name].values - truth[name].values, {
                "units": "m", "long_name": f"{name} inferred - actual"})
    if "inferred_profile_samples" in line.variables:
        add_draw_columns(ds, line, segment_length, mask, keep, limits, risk)
    inferred_x = x[mask]
    speeds = speed_range_kmh(line)
    ds.attrs.update(limits.as_attrs())
    ds.attrs.update(
        limits_origin=origin, segment_length=segment_length, line_start=float(x[0]), line_end=float(x[-1]),
        line_spacing=float((x[-1] - x[0]) / (x.size - 1)), inferred_start=float(inferred_x[0]),
        inferred_end=float(inferred_x[-1]), segments_on_line=int(keep.size), segments_not_inferred=int((~keep).sum()),
        band_filter=inferred.attrs.get("band_filter", ""))
    if speeds is not None:
        ds.attrs.update(speed_min_kmh=speeds[0], speed_max_kmh=speeds[1])
    if "settling_length" in line.attrs:
        ds.attrs["settling_length"] = float(line.attrs["settling_length"])
    return ds


# -- the segment table -------------------------------------------------------------------

def segments_frame(segments: xr.Dataset) -> pd.DataFrame:
    """The segment table as in ``segments.csv``: positions in m, lengths in mm, rounded."""
    if not isinstance(segments, xr.Dataset) or "limit_class" not in segments or "segment_start" not in segments.coords:
        raise ValueError("segments must be the output of survey_segments (with segment_start and limit_class)")
    columns = list(CSV_COLUMNS) + ["chord_max", "profile_std", "inferred_fraction"]
    columns += [f"actual_{n}" for n in _STATS] + ["actual_limit_class"] + [f"{n}_error" for n in _STATS[:4]]
    columns += list(DRAW_COLUMNS)
    df = pd.DataFrame(index=range(segments.sizes["segment"]))
    for name in columns:
        if name not in segments.variables:
            if name in CSV_COLUMNS:
                raise ValueError(f"segments has no {name!r}: use the output of survey_segments")
            continue
        values = np.asarray(segments[name].values)
        if name.endswith("limit_class") or name.endswith("_class") and not name.startswith("P_"):
            df[name] = values.astype(str)
        elif name == "at_risk":
            df[name] = values.astype(bool)
        elif name.startswith("P_"):
            df[name] = np.round(values.astype(float), 3) + 0.0
        elif name in ("segment_start", "segment_end"):
            df[name] = np.round(values.astype(float), 1) + 0.0  # + 0.0: no "-0.0"
        elif name == "inferred_fraction":
            df[name] = np.round(values.astype(float), 3) + 0.0
        else:
            df[name] = np.round(MM_PER_M * values.astype(float), 3) + 0.0
    return df


def mm_table(df: pd.DataFrame, rename: dict) -> pd.DataFrame:
    """The columns of ``rename`` that ``df`` (a :func:`segments_frame`) holds, renamed for a report's table."""
    return df[[c for c in rename if c in df]].rename(columns=rename)


def check_new_files(paths) -> None:
    """Refuse paths that exist (FileExistsError naming them and the ``--overwrite`` flag)."""
    existing = [str(p) for p in paths if Path(p).exists() or Path(p).is_symlink()]
    if existing:
        raise FileExistsError(f"{', '.join(existing)} exist{'s' if len(existing) == 1 else ''}: choose another "
                              "output, or replace with --overwrite (overwrite=True)")


def write_segments_csv(segments, path, *, overwrite: bool = False) -> Path:
    """Write the segment table as a plain CSV, atomically.

    Parameters
    ----------
    segments : xarray.Dataset
        Output of :func:`survey_segments`.
    path : str or path-like
        The CSV file; an existing one is refused unless ``overwrite``.
    overwrite : bool
        Replace an existing file.

    Returns
    -------
    Path
        One row per segment, a header row, no comment: ``segment_start``, ``segment_end``
        (m, 1 decimal), ``D1_std``, ``D2_std``, ``D1_max``, ``D2_max`` (mm, 3 decimals),
        ``limit_class``, then ``chord_max``, ``profile_std`` (mm), ``inferred_fraction``
        (3 decimals) and, when the truth is known, the ``actual_*`` columns and the
        ``*_error`` (mm). A value that is not defined is an empty cell.
    """
    path = Path(path)
    if not overwrite:
        check_new_files([path])
    frame = segments_frame(segments)
    with atomic_output(path, overwrite=overwrite) as target:
        frame.to_csv(target, index=False, na_rep="")
    return path


def detection_table(segments) -> pd.DataFrame:
    """Segments at or above each class, by the actual and by the inferred profile.

    Parameters
    ----------
    segments : xarray.Dataset
        Output of :func:`survey_segments` of a line with an ``actual_profile``.

    Returns
    -------
    pandas.DataFrame
        One row per class of :data:`DETECTION_CLASSES` ("alert", "intervention",
        "immediate_action"): ``limit_class``, ``segments`` (all), ``actual`` (segments whose
        actual class is at or above it), ``inferred`` (inferred at or above), ``hits``
        (both), ``misses`` (actual at or above, inferred below) and ``false_alarms``
        (inferred at or above, actual below).
    """
    if not isinstance(segments, xr.Dataset) or "actual_limit_class" not in segments or "limit_class" not in segments:
        raise ValueError("detection_table needs segments with limit_class and actual_limit_class: the output of "
                         "survey_segments of a line with an actual_profile")
    inferred, actual = class_rank(segments["limit_class"].values), class_rank(segments["actual_limit_class"].values)
    rows = []
    for name in DETECTION_CLASSES:
        a, i = actual >= _RANK[name], inferred >= _RANK[name]
        rows.append({"limit_class": name, "segments": int(a.size), "actual": int(a.sum()), "inferred": int(i.sum()),
                     "hits": int((a & i).sum()), "misses": int((a & ~i).sum()), "false_alarms": int((~a & i).sum())})
    return pd.DataFrame(rows)
