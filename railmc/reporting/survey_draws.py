"""The survey's columns of a line with posterior draws: each draw graded by the estimate's own routines
(:func:`railmc.track_quality`, :func:`railmc.quality.segment_statistics`, :func:`railmc.limit_class`), then the
share of draws at or past each class, the draws' 90 % intervals, the EN 13848-6 class and the risk flag
(:func:`railmc.reporting.survey.survey_segments` adds them)."""
from __future__ import annotations

import numbers

import numpy as np
import xarray as xr

from ..quality.classes import quality_class, quality_class_bounds
from ..quality.limits import LIMIT_CLASSES, QualityLimits, limit_class
from ..quality.profile import track_quality
from ..quality.statistics import segment_statistics

__all__ = ["DRAW_COLUMNS", "INTERVAL_QUANTILES", "DETECTION_CLASSES", "check_risk", "class_rank", "draw_statistics",
           "add_draw_columns"]

#: Columns of ``segments.csv`` of a line with posterior draws (see the module), after the others.
DRAW_COLUMNS = ("P_alert", "P_intervention", "P_immediate_action", "D1_std_lo", "D1_std_hi", "D1_max_lo", "D1_max_hi",
                "en_13848_6_class", "P_en_13848_6_class", "risk_class", "at_risk")
#: The quantiles of the draws' interval columns (a 90 % interval).
INTERVAL_QUANTILES = (0.05, 0.95)
#: The classes past "ok": each draw's share at or past them (and what ``survey.detection_table`` counts).
DETECTION_CLASSES = LIMIT_CLASSES[1:]


def class_rank(classes) -> np.ndarray:
    """The rank of each class in :data:`railmc.quality.LIMIT_CLASSES` (0 for "ok")."""
    return np.array([LIMIT_CLASSES.index(str(c)) for c in np.asarray(classes).ravel()], dtype=int)


def check_risk(risk):
    """A risk level: None, or a probability 0 < risk <= 1 (ValueError naming ``risk`` otherwise)."""
    if risk is None:
        return None
    if isinstance(risk, bool) or not isinstance(risk, numbers.Real) or not (0 < float(risk) <= 1):
        raise ValueError(f"risk must be a probability 0 < risk <= 1, got {risk!r}")
    return float(risk)


def draw_statistics(line, segment_length: float, mask: np.ndarray, keep: np.ndarray,
                     limits: QualityLimits) -> tuple[dict, np.ndarray]:
    """Each draw's D1 std and D1 max per kept segment (draws, segments) and its class ranks, by the estimate's
    routines."""
    draws = np.asarray(line["inferred_profile_samples"].values, dtype=float)
    x = np.asarray(line["x"].values, dtype=float)
    stats: dict[str, list] = {"D1_std": [], "D1_max": []}
    ranks = []
    for row in draws:
        try:
            levels = track_quality(xr.DataArray(row, dims="x", coords={"x": x}))
        except ValueError as exc:
            raise ValueError(f"line's inferred_profile_samples: {exc}") from None
        pick = mask & np.isfinite(np.asarray(levels["D1"].values))
        every = segment_statistics(levels, segment_length, where=pick, extent="record").isel(
            segment=np.flatnonzero(keep))
        for name in stats:
            stats[name].append(np.asarray(every[name].values, dtype=float))
        ranks.append(class_rank(np.asarray(limit_class(every, limits).values).astype(str)))
    return {name: np.stack(values) for name, values in stats.items()}, np.stack(ranks)


def add_draw_columns(ds: xr.Dataset, line, segment_length: float, mask: np.ndarray, keep: np.ndarray,
               limits: QualityLimits, risk) -> None:
    """The draws' columns of the segments (see the module's Posterior draws)."""
    stats, ranks = draw_statistics(line, segment_length, mask, keep, limits)
    n_draws = ranks.shape[0]
    for name in DETECTION_CLASSES:
        ds[f"P_{name}"] = ("segment", np.mean(ranks >= LIMIT_CLASSES.index(name), axis=0), {
            "units": "1", "long_name": f"share of the {n_draws} posterior draws at or past {name}"})
    lo, hi = INTERVAL_QUANTILES
    for name, values in stats.items():
        for end, q in (("lo", lo), ("hi", hi)):
            ds[f"{name}_{end}"] = ("segment", np.quantile(values, q, axis=0), {
                "units": "m", "long_name": f"{100 * q:g} % quantile of {name} over the posterior draws"})
    bounds = quality_class_bounds(limits.speed_kmh)
    if bounds is not None:
        estimate = quality_class(ds["D1_std"].values, bounds)
        drawn = np.stack([quality_class(row, bounds) for row in stats["D1_std"]])
        ds["en_13848_6_class"] = ("segment", estimate, {
            "long_name": "EN 13848-6 class A-E of the inferred D1 standard deviation"})
        ds["P_en_13848_6_class"] = ("segment", np.mean(drawn == estimate[None], axis=0), {
            "units": "1", "long_name": "share of the posterior draws in that EN 13848-6 class"})
        ds.attrs.update(bounds.as_attrs())
    else:
        ds["en_13848_6_class"] = ("segment", np.full(ds.sizes["segment"], "", dtype=object).astype(str), {
            "long_name": "EN 13848-6 class (empty: no band of its boundaries covers the limits' speed)"})
        ds["P_en_13848_6_class"] = ("segment", np.full(ds.sizes["segment"], np.nan), {"units": "1"})
        ds.attrs["en_13848_6_note"] = (f"no EN 13848-6 class: its boundaries are shipped for 80 < V <= 120 and "
                                       f"120 < V <= 160 km/h, the limits' speed is {limits.speed_kmh:g} km/h")
    ds.attrs["samples"] = int(n_draws)
    if risk is not None:
        reached = np.stack([ds[f"P_{name}"].values >= risk for name in DETECTION_CLASSES])  # (class, segment)
        worst = np.where(reached.any(axis=0), len(DETECTION_CLASSES) - np.argmax(reached[::-1], axis=0), 0)
        ds["risk_class"] = ("segment", np.asarray(LIMIT_CLASSES)[worst].astype(str), {
            "long_name": f"the worst class whose probability reaches the risk level {risk:g}"})
        ds["at_risk"] = ("segment", worst > 0, {
            "long_name": f"a class's probability reaches the risk level {risk:g} (a segment to visit)"})
        ds.attrs["risk"] = float(risk)
