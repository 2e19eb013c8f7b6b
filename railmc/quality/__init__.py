"""Track quality: the level bands and chord of a profile, its segments, their statistics and limits.

- :mod:`.filters`: the EN 13848-1 level bands (:func:`band_pass`), the chord mid-ordinate
  (:func:`chord_mid_ordinate`) and the anti-alias resampler in time (:func:`resample_in_time`);
- :mod:`.segments`: cutting a record into consecutive segments (:func:`cut_segments`);
- :mod:`.statistics`: :func:`segment_statistics`, the one per-segment statistics routine of
  :func:`track_quality` and of a line's survey (``segments.csv``);
- :mod:`.limits`: the EN 13848-5 and 49 CFR 213.63 limits (:func:`quality_limits`,
  :class:`QualityLimits`; a whole limits file checked by :func:`read_limits_file`, a
  :class:`LimitsTable` of speed bands) and each segment's class (:func:`limit_class`);
- :mod:`.profile`: :func:`track_quality`, all of it for one profile;
- :mod:`.classes`: the EN 13848-6 quality classes A-E of the D1 standard deviation
  (:func:`quality_class_bounds`, :func:`quality_class`; boundaries as data with their source);
- :mod:`.repeatability`: how repeated passes' own profiles agree per segment
  (:func:`pass_repeatability`, EN 13848-2's comparison and 49 CFR 213.333's 3.2 mm);
- :mod:`.trends`: each segment's trend over the passes' dates and when it reaches a limit
  (:func:`segment_trends`, from a history's segments).

Importing this package loads no scipy (the filters import it on first use).
"""
from .classes import QUALITY_CLASSES, QUALITY_CLASSES_FILE, QualityClassBounds, quality_class, quality_class_bounds
from .filters import (
    ANTI_ALIAS_FRACTION,
    ANTI_ALIAS_ORDER,
    BAND_FILTER_ORDER,
    CHORD_HALF_LENGTH,
    LEVEL_BANDS,
    UNIFORM_STEPS,
    band_pass,
    chord_mid_ordinate,
    resample_in_time,
)
from .limits import (
    BOUNDS,
    LIMIT_CLASSES,
    LIMITS_FILE,
    LimitsTable,
    QualityLimits,
    limit_class,
    quality_limits,
    read_limits_file,
)
from .profile import SPACING_TOLERANCE, track_quality, uniform_spacing
from .repeatability import REPEATABILITY_TOLERANCE, pass_repeatability
from .segments import Segments, cut_segments
from .statistics import SEGMENT_EXTENTS, SEGMENT_STATISTICS, segment_statistics
from .trends import TREND_STATISTICS, segment_trends

__all__ = [
    # filters
    "LEVEL_BANDS", "BAND_FILTER_ORDER", "CHORD_HALF_LENGTH", "band_pass", "chord_mid_ordinate",
    "ANTI_ALIAS_FRACTION", "ANTI_ALIAS_ORDER", "UNIFORM_STEPS", "resample_in_time",
    # segments
    "Segments", "cut_segments",
    # statistics
    "SEGMENT_STATISTICS", "SEGMENT_EXTENTS", "segment_statistics",
    # limits
    "LIMIT_CLASSES", "BOUNDS", "LIMITS_FILE", "QualityLimits", "LimitsTable", "read_limits_file", "quality_limits",
    "limit_class",
    # profiles
    "SPACING_TOLERANCE", "uniform_spacing", "track_quality",
    # EN 13848-6 classes
    "QUALITY_CLASSES", "QUALITY_CLASSES_FILE", "QualityClassBounds", "quality_class_bounds", "quality_class",
    # repeated passes: repeatability and trends
    "REPEATABILITY_TOLERANCE", "pass_repeatability", "TREND_STATISTICS", "segment_trends",
]
