"""EN 13848-6 quality classes A to E of the D1 standard deviation, with their source.

The boundaries are data (``railmc/data/en_13848_6_classes.toml``, :data:`QUALITY_CLASSES_FILE`),
as commonly quoted and not checked against the standard's text, for two speed bands:
80 < V <= 120 km/h (0.75 / 1.1 / 1.8 / 2.5 mm) and 120 < V <= 160 km/h (0.65 / 0.85 / 1.4 /
1.85 mm). A standard deviation at or past a boundary is in the worse class (as a limit is
reached "at or past" it, :func:`railmc.quality.limit_class`). A speed outside both bands has
no classes (:func:`quality_class_bounds` gives None): the survey leaves the column empty.
"""
from __future__ import annotations

import importlib.resources
import math
import sys
from dataclasses import dataclass

import numpy as np

from ..errors import DataFileError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["QUALITY_CLASSES", "QUALITY_CLASSES_FILE", "QualityClassBounds", "quality_class_bounds",
           "quality_class"]

#: The EN 13848-6 classes, from the best to the worst.
QUALITY_CLASSES = ("A", "B", "C", "D", "E")
#: The boundaries shipped with railmc (a :class:`importlib.resources.abc.Traversable`).
QUALITY_CLASSES_FILE = importlib.resources.files("railmc") / "data" / "en_13848_6_classes.toml"


@dataclass(frozen=True)
class QualityClassBounds:
    """The four boundaries (m, increasing) between classes A-E of one speed band, and their source."""

    boundaries: tuple[float, float, float, float]
    speed_above_kmh: float
    speed_up_to_kmh: float
    source: str

    def as_attrs(self) -> dict:
        return {"en_13848_6_boundaries_mm": ", ".join(f"{1e3 * b:g}" for b in self.boundaries),
                "en_13848_6_band_kmh": f"{self.speed_above_kmh:g} < V <= {self.speed_up_to_kmh:g}",
                "en_13848_6_source": self.source}


def _entries(path=None) -> list[QualityClassBounds]:
    where = str(path) if path is not None else "railmc's en_13848_6_classes.toml"
    try:
        if path is None:
            text = QUALITY_CLASSES_FILE.read_text(encoding="utf-8")
        else:
            with open(path, encoding="utf-8") as f:
                text = f.read()
        table = tomllib.loads(text)
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise DataFileError(f"{where}: {exc}") from None
    out = []
    for i, entry in enumerate(table.get("en_13848_6", [])):
        try:
            bounds = tuple(float(b) / 1e3 for b in entry["boundaries_mm"])
            above, up_to = float(entry["speed_above_kmh"]), float(entry["speed_up_to_kmh"])
            source = str(entry["source"])
        except (KeyError, TypeError, ValueError) as exc:
            raise DataFileError(f"{where}: en_13848_6[{i}] needs boundaries_mm, speed_above_kmh, speed_up_to_kmh "
                                f"and source ({type(exc).__name__}: {exc})") from None
        if len(bounds) != 4 or not all(math.isfinite(b) and b > 0 for b in bounds) or list(bounds) != sorted(bounds):
            raise DataFileError(f"{where}: en_13848_6[{i}].boundaries_mm must be four increasing lengths > 0 (mm)")
        out.append(QualityClassBounds(bounds, above, up_to, source))
    return out


def quality_class_bounds(speed_kmh: float, path=None) -> QualityClassBounds | None:
    """The EN 13848-6 boundaries of the band ``speed_above_kmh < speed_kmh <= speed_up_to_kmh``, or None."""
    for entry in _entries(path):
        if entry.speed_above_kmh < speed_kmh <= entry.speed_up_to_kmh:
            return entry
    return None


def quality_class(d1_std, bounds: QualityClassBounds) -> np.ndarray:
    """The class A-E of each D1 standard deviation (m); "" where it is NaN."""
    values = np.asarray(d1_std, dtype=float)
    index = np.searchsorted(np.asarray(bounds.boundaries), values, side="right")
    out = np.asarray(QUALITY_CLASSES, dtype=object)[np.minimum(index, 4)]
    out[~np.isfinite(values)] = ""
    return out.astype(str)
