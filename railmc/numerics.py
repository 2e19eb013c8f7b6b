"""The floating-point guards of railmc, one named constant per purpose.

Counts of whole intervals, grid indices and boundary tests are computed from quotients of
lengths or times, which land a rounding error either side of the whole number or boundary
they mean; each guard says by how much such a value may miss and still count as on it. They
are far below any physical resolution (a nanometre of track, a nanosecond of time) and far
above double precision's round-off for the lengths railmc handles (up to thousands of km).
"""
from __future__ import annotations

import math

__all__ = [
    "WHOLE_NUMBER_TOLERANCE", "FRACTION_TOLERANCE", "POSITION_TOLERANCE", "RELATIVE_TOLERANCE",
    "whole_intervals", "whole_steps",
]

#: A quotient of two lengths or times (a count of intervals, a grid position in steps) within this of a
#: whole number is that whole number: the rounding of the division, not the user's data.
WHOLE_NUMBER_TOLERANCE = 1e-9
#: A fractional grid position whose fraction is below this (in steps), or a point this close (m) to the
#: ends of the profile's grid, is on the grid point: keeps a wheel from reading a neighbour with a
#: weight of round-off size.
FRACTION_TOLERANCE = 1e-12
#: A position (m) or a relative level within this of a boundary lies on it.
POSITION_TOLERANCE = 1e-9
#: Two lengths or levels relatively closer than this are the same value (``math.isclose``'s ``rel_tol``).
RELATIVE_TOLERANCE = 1e-9


def whole_intervals(length: float, step: float) -> int:
    """Intervals of ``step`` needed to cover ``length``: ``ceil(length / step)``, a rounding error above a
    whole number not counted as one more."""
    return math.ceil(length / step - WHOLE_NUMBER_TOLERANCE)


def whole_steps(length: float, step: float) -> int:
    """Whole steps of ``step`` within ``length``: ``floor(length / step)``, a rounding error below a whole
    number not counted as one fewer."""
    return math.floor(length / step + WHOLE_NUMBER_TOLERANCE)
