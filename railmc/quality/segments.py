"""Cutting a record into consecutive segments of one length along ``x``.

Segment ``k`` holds the samples with ``start_k <= x < start_k + segment_length``,
``start_k = x[0] + k segment_length``; the last one ends at the last sample and may be
shorter, and a record shorter than one segment is one segment. The per-segment statistics
of :func:`railmc.quality.segment_statistics` are taken over these segments.
"""
from __future__ import annotations

import math
import numbers
from typing import NamedTuple

import numpy as np

from ..numerics import WHOLE_NUMBER_TOLERANCE, whole_intervals

__all__ = ["Segments", "cut_segments"]


class Segments(NamedTuple):
    """Consecutive segments of a record, by :func:`cut_segments`."""

    #: Position of each segment's start (m).
    start: np.ndarray
    #: Position of each segment's end (m): the next one's start, the record's last sample for the last.
    end: np.ndarray
    #: Index of each segment's first sample.
    first: np.ndarray
    #: Index one past each segment's last sample (``x[first[k]:stop[k]]`` are its samples).
    stop: np.ndarray


def cut_segments(x, segment_length: float) -> Segments:
    """Consecutive segments of ``segment_length`` from the first sample of ``x`` (see the module).

    Parameters
    ----------
    x : array_like
        1-D positions (m), finite and increasing.
    segment_length : float
        Length of the segments (m), finite and > 0.

    Returns
    -------
    Segments
        Each segment's ``start`` and ``end`` (m) and the indices ``first`` and ``stop`` of
        its samples.
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or x.size < 1 or not np.all(np.isfinite(x)) or not np.all(np.diff(x) > 0):
        raise ValueError("x must be 1-D finite positions (m), increasing, with at least one sample")
    if isinstance(segment_length, bool) or not isinstance(segment_length, numbers.Real) or not (
            math.isfinite(segment_length) and segment_length > 0):
        raise ValueError(f"segment_length must be a finite number of metres > 0, got {segment_length!r}")
    span = x[-1] - x[0]
    # a rounding error in x must not open an extra segment nor move a sample on a boundary into the one before
    n_segments = max(1, whole_intervals(span, segment_length))
    starts = x[0] + segment_length * np.arange(n_segments)
    ends = np.append(starts[1:], x[-1])
    index = np.minimum(np.floor((x - x[0]) / segment_length + WHOLE_NUMBER_TOLERANCE).astype(int), n_segments - 1)
    bounds = np.searchsorted(index, np.arange(1, n_segments))
    return Segments(starts, ends, np.concatenate([[0], bounds]), np.concatenate([bounds, [x.size]]))
