"""Track-quality limits with their sources, and the class of each segment against them.

:func:`quality_limits` reads limits with their sources from a TOML file: by default
``railmc/data/track_quality_limits.toml`` (:data:`LIMITS_FILE`), which holds the
EN 13848-5 D1 limits for 120 < V <= 160 km/h as commonly quoted (not checked against the
standard's text) and the 49 CFR 213.63 chord limits of FRA classes 4 and 5. Where a
standard gives a range of values, the default takes its lower, stricter end
(``bound="lower"``); ``bound="upper"`` takes the other. :func:`limit_class` classifies each
segment against them.
"""
from __future__ import annotations

import importlib.resources
import math
import numbers
import sys
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np
import xarray as xr

from ..errors import DataFileError
from ..numerics import RELATIVE_TOLERANCE
from .filters import LEVEL_BANDS

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["LIMIT_CLASSES", "BOUNDS", "LIMITS_FILE", "QualityLimits", "quality_limits", "limit_class"]

#: Classes of :func:`limit_class`, from the best to the worst.
LIMIT_CLASSES = ("ok", "alert", "intervention", "immediate_action")
#: Which end of a standard's range of limits :func:`quality_limits` may take.
BOUNDS = ("lower", "upper")
#: The limits file shipped with railmc (a :class:`importlib.resources.abc.Traversable`).
LIMITS_FILE = importlib.resources.files("railmc") / "data" / "track_quality_limits.toml"


def _length_meta(doc: str) -> dict[str, str]:
    return {"unit": "m", "doc": doc}


@dataclass(frozen=True)
class QualityLimits:
    """Track-quality limits (m) with where they come from; built by :func:`quality_limits`.

    Each field's unit and description are in its ``metadata``. Validated on construction:
    lengths finite and > 0, ``d1_alert <= d1_intervention <= d1_immediate_action``.
    """

    d1_alert: float = field(metadata=_length_meta("EN 13848-5 D1 isolated defect, mean to peak: alert limit"))
    d1_intervention: float = field(metadata=_length_meta(
        "EN 13848-5 D1 isolated defect, mean to peak: intervention limit"))
    d1_immediate_action: float = field(metadata=_length_meta(
        "EN 13848-5 D1 isolated defect, mean to peak: immediate action limit"))
    d1_std_alert: float = field(metadata=_length_meta("EN 13848-5 D1 standard deviation: alert limit"))
    std_segment_length: float = field(metadata=_length_meta("segment the standard-deviation limit applies to"))
    chord_class_4: float = field(metadata=_length_meta("49 CFR 213.63 62 ft chord mid-ordinate limit, FRA class 4"))
    chord_class_5: float = field(metadata=_length_meta("49 CFR 213.63 62 ft chord mid-ordinate limit, FRA class 5"))
    speed_kmh: float = field(metadata={"unit": "km/h", "doc": "running speed the EN 13848-5 limits were taken for"})
    bound: str = field(metadata={"unit": "", "doc": "end of each EN 13848-5 range used: 'lower' or 'upper'"})
    source: str = field(metadata={"unit": "", "doc": "where the numbers come from"})

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("bound", "source"):
                continue
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (
                    math.isfinite(value) and float(value) > 0):
                raise ValueError(f"QualityLimits.{f.name} must be a finite number > 0 ({f.metadata['unit']}), "
                                 f"got {value!r}")
            object.__setattr__(self, f.name, float(value))
        if self.bound not in BOUNDS:
            raise ValueError(f"QualityLimits.bound must be one of {list(BOUNDS)}, got {self.bound!r}")
        if not isinstance(self.source, str):
            raise TypeError(f"QualityLimits.source must be a string, got {type(self.source).__name__}")
        if not self.d1_alert <= self.d1_intervention <= self.d1_immediate_action:
            raise ValueError("QualityLimits must have d1_alert <= d1_intervention <= d1_immediate_action, got "
                             f"{self.d1_alert!r}, {self.d1_intervention!r}, {self.d1_immediate_action!r} m")

    def as_attrs(self) -> dict:
        """The limits as dataset attributes: ``limit_<field>`` (numbers in m, speed in km/h, strings)."""
        return {f"limit_{f.name}": getattr(self, f.name) for f in fields(self)}


# Layout of a limits file: table -> {key: required}.
_FRA_KEYS = {"source": True, "class_4_mm": True, "class_5_mm": True}
_EN_KEYS = {"source": True, "speed_above_kmh": True, "speed_up_to_kmh": True, "d1_alert_mm": True,
            "d1_intervention_mm": True, "d1_immediate_action_mm": True, "d1_std_alert_mm": True,
            "std_segment_length_m": True}
_TABLES = ("fra_213_63", "en_13848_5")


def _check_keys(where: str, table, allowed: dict, name: str) -> None:
    if not isinstance(table, dict):
        raise DataFileError(f"{where}: {name} must be a table, got {type(table).__name__}")
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise DataFileError(f"{where}: unknown key {name}.{unknown[0]}; allowed: {sorted(allowed)}")
    missing = [k for k, required in allowed.items() if required and k not in table]
    if missing:
        raise DataFileError(f"{where}: missing key {name}.{missing[0]}")
    if not isinstance(table["source"], str) or not table["source"].strip():
        raise DataFileError(f"{where}: {name}.source must be a non-empty string")


def _positive(where: str, key: str, value, *, zero: bool = False) -> float:
    """A finite number > 0 (>= 0 with ``zero``) read from a limits file."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (
            math.isfinite(value) and (float(value) >= 0 if zero else float(value) > 0)):
        raise DataFileError(f"{where}: {key} must be a finite number {'>=' if zero else '>'} 0, got {value!r}")
    return float(value)


def _range(where: str, key: str, value, bound: str) -> float:
    """One end of a value that is a number or a ``[low, high]`` range."""
    if isinstance(value, list):
        if len(value) != 2:
            raise DataFileError(f"{where}: {key} must be a number or a range [low, high], got {value!r}")
        low, high = (_positive(where, key, v) for v in value)
        if low > high:
            raise DataFileError(f"{where}: {key} must be a range [low, high] with low <= high, got {value!r}")
        return low if bound == "lower" else high
    return _positive(where, key, value)


def quality_limits(speed_kmh: float = 150.0, path=None, *, bound: str = "lower") -> QualityLimits:
    """Track-quality limits for a running speed, from railmc's limits file or the user's.

    Parameters
    ----------
    speed_kmh : float
        Running speed (km/h): the EN 13848-5 entry with ``speed_above_kmh < speed_kmh <=
        speed_up_to_kmh`` is used.
    path : str or path-like, optional
        A TOML file read instead of railmc's own (:data:`LIMITS_FILE`, which shows the
        layout: a ``[fra_213_63]`` table and ``[[en_13848_5]]`` entries by speed, lengths
        in mm, each with its ``source``). Unknown, missing or bad keys are refused by name.
    bound : {"lower", "upper"}
        End of each range of the standard used: "lower", the default, is the stricter.

    Returns
    -------
    QualityLimits
        The limits in m, with the sources of the entries used (and the file, for a user's).
    """
    if isinstance(speed_kmh, bool) or not isinstance(speed_kmh, numbers.Real) or not (
            math.isfinite(speed_kmh) and speed_kmh > 0):
        raise ValueError(f"speed_kmh must be a finite number > 0, got {speed_kmh!r}")
    if bound not in BOUNDS:
        raise ValueError(f"bound must be one of {list(BOUNDS)}, got {bound!r}")
    if path is None:
        where, text = "railmc's track_quality_limits.toml", LIMITS_FILE.read_text(encoding="utf-8")
    else:
        where = str(path)
        if not Path(path).is_file():
            raise DataFileError(f"no such limits file: {where!r}")
        try:
            text = Path(path).read_text(encoding="utf-8")
        except UnicodeDecodeError as exc:
            raise DataFileError(f"{where}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise DataFileError(f"{where}: not valid TOML: {exc}") from None

    unknown = sorted(set(data) - set(_TABLES))
    if unknown:
        raise DataFileError(f"{where}: unknown key {unknown[0]}; allowed: {list(_TABLES)}")
    missing = [t for t in _TABLES if t not in data]
    if missing:
        raise DataFileError(f"{where}: missing key {missing[0]}")
    fra = data["fra_213_63"]
    _check_keys(where, fra, _FRA_KEYS, "fra_213_63")
    entries = data["en_13848_5"]
    if not isinstance(entries, list) or not entries:
        raise DataFileError(f"{where}: en_13848_5 must be an array of tables ([[en_13848_5]]), one per speed range")
    chosen = []
    for i, entry in enumerate(entries):
        name = f"en_13848_5[{i}]"
        _check_keys(where, entry, _EN_KEYS, name)
        above = _positive(where, f"{name}.speed_above_kmh", entry["speed_above_kmh"], zero=True)
        up_to = _positive(where, f"{name}.speed_up_to_kmh", entry["speed_up_to_kmh"])
        if not above < up_to:
            raise DataFileError(f"{where}: {name}.speed_above_kmh must be < {name}.speed_up_to_kmh, "
                                f"got {above!r} and {up_to!r}")
        if above < speed_kmh <= up_to:
            chosen.append((name, entry))
    if not chosen:
        covered = ", ".join(f"{e['speed_above_kmh']:g} < V <= {e['speed_up_to_kmh']:g}" for e in entries)
        raise DataFileError(f"{where}: no en_13848_5 entry covers {speed_kmh:g} km/h (entries: {covered})")
    if len(chosen) > 1:
        raise DataFileError(f"{where}: {chosen[0][0]} and {chosen[1][0]} both cover {speed_kmh:g} km/h")
    name, en = chosen[0]
    mm_per_m = 1e3
    values = {
        key: _range(where, f"{name}.{key}_mm", en[f"{key}_mm"], bound) / mm_per_m
        for key in ("d1_alert", "d1_intervention", "d1_immediate_action", "d1_std_alert")
    }
    order = ("d1_alert", "d1_intervention", "d1_immediate_action")
    for lower, higher in zip(order, order[1:]):
        if values[lower] > values[higher]:
            raise DataFileError(f"{where}: {name}.{lower}_mm must not exceed {name}.{higher}_mm "
                                f"(with bound={bound!r}: {values[lower] * mm_per_m:g} > "
                                f"{values[higher] * mm_per_m:g} mm)")
    values["std_segment_length"] = _positive(where, f"{name}.std_segment_length_m", en["std_segment_length_m"])
    values["chord_class_4"] = _positive(where, "fra_213_63.class_4_mm", fra["class_4_mm"]) / mm_per_m
    values["chord_class_5"] = _positive(where, "fra_213_63.class_5_mm", fra["class_5_mm"]) / mm_per_m
    source = f"{en['source'].strip()} | {fra['source'].strip()}"
    if path is not None:
        source = f"{where}: {source}"
    return QualityLimits(**values, speed_kmh=float(speed_kmh), bound=bound, source=source)


def limit_class(quality_ds: xr.Dataset, limits: QualityLimits) -> xr.DataArray:
    """Class of each segment against the EN 13848-5 D1 limits.

    ``immediate_action`` when ``D1_max >= d1_immediate_action``; else ``intervention`` when
    ``D1_max >= d1_intervention``; else ``alert`` when ``D1_max >= d1_alert`` or ``D1_std >=
    d1_std_alert``; else ``ok``. A last segment shorter than the others is judged by the same
    limits.

    Parameters
    ----------
    quality_ds : xarray.Dataset
        Output of :func:`railmc.track_quality` (or of :func:`railmc.quality.segment_statistics`),
        whose segments must be as long as the one the standard-deviation limit applies to
        (``limits.std_segment_length``).
    limits : QualityLimits
        See :func:`quality_limits`.

    Returns
    -------
    xarray.DataArray
        Strings of :data:`LIMIT_CLASSES` over ``segment``, named ``limit_class``.

    Raises
    ------
    ValueError
        When D1 is not defined (a record shorter than 25 m) or the segments are not as long
        as ``limits.std_segment_length``.
    """
    if not isinstance(quality_ds, xr.Dataset) or not {"D1_max", "D1_std"} <= set(quality_ds.data_vars):
        raise ValueError("quality_ds must be the output of railmc.track_quality (with D1_max and D1_std)")
    if not isinstance(limits, QualityLimits):
        raise TypeError(f"limits must be a QualityLimits (see railmc.quality_limits), got {type(limits).__name__}")
    segment_length = quality_ds.attrs.get("segment_length")
    if segment_length is not None and not math.isclose(segment_length, limits.std_segment_length,
                                                       rel_tol=RELATIVE_TOLERANCE):
        raise ValueError(f"the standard-deviation limit applies per {limits.std_segment_length:g} m, but the "
                         f"segments are {segment_length:g} m long: run track_quality with "
                         f"segment_length={limits.std_segment_length:g}")
    peak = quality_ds["D1_max"].values
    std = quality_ds["D1_std"].values
    if not (np.all(np.isfinite(peak)) and np.all(np.isfinite(std))):
        raise ValueError(f"D1 is not defined (the record is shorter than its longest wavelength, "
                         f"{LEVEL_BANDS['D1'][1]:g} m): the segments cannot be classified")
    classes = np.select(
        [peak >= limits.d1_immediate_action, peak >= limits.d1_intervention,
         (peak >= limits.d1_alert) | (std >= limits.d1_std_alert)],
        ["immediate_action", "intervention", "alert"], default="ok")
    coords = {name: c for name, c in quality_ds["D1_max"].coords.items()}
    return xr.DataArray(classes.astype(str), dims=quality_ds["D1_max"].dims, coords=coords, name="limit_class",
                        attrs={"long_name": "EN 13848-5 class of the segment's D1", "limit_source": limits.source})
