"""Track-quality metrics, now at home in :mod:`railmc.quality`; this module passes its public names on."""
from ..quality.filters import BAND_FILTER_ORDER, CHORD_HALF_LENGTH, LEVEL_BANDS, band_pass, chord_mid_ordinate
from ..quality.limits import BOUNDS, LIMIT_CLASSES, LIMITS_FILE, QualityLimits, limit_class, quality_limits
from ..quality.profile import SPACING_TOLERANCE, track_quality, uniform_spacing

__all__ = ["LEVEL_BANDS", "BAND_FILTER_ORDER", "CHORD_HALF_LENGTH", "SPACING_TOLERANCE", "LIMIT_CLASSES",
           "BOUNDS", "LIMITS_FILE", "band_pass", "chord_mid_ordinate", "uniform_spacing", "track_quality",
           "QualityLimits", "quality_limits", "limit_class"]
