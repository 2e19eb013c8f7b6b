"""Repeated passes of one line: their alignment and one joint least squares (model specification, section 12).

A line is passed again and again, by vehicles of different wheelbases, at their own speeds,
each recording with its own start point and odometer. Pass p measures

    y_p = a0_p + G_p S_p x  (+ noise),

x the common profile on a uniform grid in the first pass's frame (its recording's
positions, m), ``G_p`` pass p's affine response (:class:`~.response.RecordResponse`, its own
vehicle, speed, channels and logger) and ``S_p`` (:func:`shift_matrix`) the shift and stretch
of x into pass p's positions: linear interpolation of the grid at ``offset_p + scale_p u``,
u pass p's own position.

How it is done (:func:`infer_passes`):

1. each pass is inferred alone, as :func:`railmc.infer` infers a recording by least squares
   (its own ML weight, noise estimate and open start): :func:`single_pass`;
2. the passes are aligned on the first (:func:`align_passes`): the D1 band (3-25 m,
   :data:`railmc.quality.filters.LEVEL_BANDS`) of each pass's profile, cross-correlated with
   the first pass's over a grid of scales (:data:`ALIGN_SCALE_STEP` apart, within
   ``max_scale_error``) for a first offset and scale, then refined by the local offsets of
   windows along the pass (each the peak of a window's correlation, interpolated between
   lags) fitted by least squares with a line: ``offset`` and ``scale``;
3. one least squares over every pass's data (:func:`joint_least_squares`): each pass weighed
   by its own noise, channel by channel (1 / its noise std, estimated as the single pass
   estimates it), the prior of a single pass (:func:`~.least_squares.prior_precision`, an
   open start and end) on the common grid.

The weight. The prior's weight of a single pass is its ML estimate of ``s2 / lam``, the
profile's prior variance, a property of the track and not of the pass; on grids of spacing
dx the prior's precision scales as dx^3 (its differences of a smooth profile), so each pass
estimates ``q = s2 / (lam dx^3)`` of one track. The joint weight is the geometric mean of the
passes' q (on the common grid: ``lam = 1 / (q dx0^3)``, the data in units of their noise std):
the passes' own ML estimates pooled, rather than a new search, which on the joint problem
would need the determinant of a matrix no banded approximation holds (the passes' grids do not
line up). The passes' q are returned (``prior_variance``), so their spread can be judged.

The solve: conjugate gradients on the exact joint normal equations
``(sum_p S_p^T G_p^T W_p^2 G_p S_p + lam Q) x = sum_p S_p^T G_p^T W_p^2 (y_p - a0_p)``, one
forward and one adjoint run of every pass's model per iteration, preconditioned by the joint
stationary model: each pass's own (:attr:`~.least_squares.SolveState.preconditioner`, the
stationary or per-wheel model of its single solve) through its ``S_p``, itself solved by
conjugate gradients preconditioned by a circulant whose symbol is the sum of the passes'
symbols, each read at its own spacing, with an exact block at the grid's start (the earliest
pass's open start), as a single pass's stationary model has. The posterior standard deviations as the single pass
gives them: the spread of ``LSParams.posterior_samples`` draws from the joint stationary
model's posterior (stopped at :data:`JOINT_SAMPLE_TOLERANCE`), or up to
``LSParams.dense_unknowns`` its factored matrix's exact inverse. ``solver="dense"``: every
pass's G itself, the joint normal matrix factored, everything exact (the oracle; small
problems only).
"""
from __future__ import annotations

import json
import math
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.fft as fft
import scipy.linalg as sla
import scipy.sparse as sparse
import xarray as xr

from ..errors import ConvergenceWarning
from ..params import LS_SOLVERS, LSParams, TrackParams, VehicleParams
from ..quality.filters import LEVEL_BANDS, band_pass
from .approximations import SolveInfo, StationaryModel, band_matvec, batched_cg, upper_banded_t_matvec
from .least_squares import LeastSquaresResult, flexible_cg, least_squares, prior_precision
from .recording_problem import (
    MIN_INFERRED_LENGTH,
    check_recording,
    check_start,
    is_recording,
    recording_channels,
    recording_problem,
    settling_length,
)
from .response import RecordResponse

__all__ = ["PassData", "Alignment", "JointResult", "shift_matrix", "single_pass", "align_passes",
           "joint_least_squares", "joint_weight", "infer_passes", "WEIGHT_RULE", "ALIGN_SPACING", "ALIGN_SCALE_STEP",
           "ALIGN_WINDOW", "ALIGN_SEARCH", "MIN_CORRELATION", "MIN_OVERLAP", "MAX_SCALE_ERROR",
           "SCALE_MIN_OVERLAP", "JOINT_SAMPLE_TOLERANCE"]

#: The spacing (m) on which the passes' D1 profiles are correlated; the peak is interpolated between its lags.
ALIGN_SPACING = 0.05
#: The scales tried by the coarse alignment lie this far apart (over 800 m: 0.4 m from one to the next).
ALIGN_SCALE_STEP = 5e-4
#: The odometer's scale error searched by default, either side of 1.
MAX_SCALE_ERROR = 5e-3
#: The windows (m) whose local offsets refine the alignment (shorter passes: a quarter of their overlap, >= 25 m).
ALIGN_WINDOW = 100.0
#: Each window's local offset is searched this far (m) either side of the coarse alignment's.
ALIGN_SEARCH = 1.0
#: Two passes overlap when they share at least this much track (m), and half the shorter of the two ...
MIN_OVERLAP = 50.0
#: ... and their D1 profiles correlate at least this well there. Aligned passes correlate at 0.97-0.998 (200-800 m
#: of FRA class 4, 3 % noise); the best of unrelated track over 200 m at about 0.5-0.6.
MIN_CORRELATION = 0.8
#: An odometer's scale is searched only where two passes overlap by at least this much (m): on 200 m the windows'
#: offsets fitted a scale 1e-3 off (0.2 m at the pass's ends), on 800 m 2e-6-8e-5.
SCALE_MIN_OVERLAP = 400.0
#: Relative residual at which the joint model's posterior draws stop, as a single pass's stop where its start block
#: preconditions (``StationaryModel.start_block_sample_tolerance``): conjugate gradients reach the directions of least
#: precision last, and draws stopped early spread too little. One 40 m pass alone (S = I, 64 draws each): at 1e-2 the
#: joint std fell to 0.1-0.5 of the single pass's over the record's last fifth (12 iterations), at 3e-3 and 1e-3
#: within the draws' spread of it (46 and 49). Three 800 m passes: the joint solve 20 s at 1e-2, 41 s at 1e-3.
JOINT_SAMPLE_TOLERANCE = 1e-3
#: A position on the common grid lies inside when it is at most this far (in grid spacings) outside its ends.
_GRID_SLACK = 1e-6


@dataclass
class PassData:
    """One pass laid on its believed model and inferred alone (:func:`single_pass`)."""

    response: RecordResponse  #: the pass's affine response (its unknowns: the leading wheel's positions)
    data: np.ndarray  #: its measured channels at the model's steps, weighed as the response is
    result: LeastSquaresResult  #: the single pass's least squares
    positions: np.ndarray  #: (n_unknowns,) each unknown's position (m) in the pass's own frame (its recording's x)
    start: float  #: the pass's first sample (m, own frame)
    end: float  #: its last (m, own frame)
    settling: float  #: its first stretch (m) reported as not inferred
    spacing: float  #: the model's mean step (m) along the line
    channels: tuple  #: the channels stacked
    vehicle: VehicleParams = field(repr=False)
    track: TrackParams = field(repr=False)


@dataclass
class Alignment:
    """Where each pass lies on the first's positions: ``x_first = offset + scale x_own`` (:func:`align_passes`)."""

    offset: np.ndarray  #: (n_passes,) m
    scale: np.ndarray  #: (n_passes,)
    correlation: np.ndarray  #: (n_passes,) the D1 profiles' correlation over their overlap once aligned
    overlap: np.ndarray  #: (n_passes,) the track (m) each shares with the first


@dataclass
class JointResult:
    """What :func:`joint_least_squares` found."""

    estimate: np.ndarray  #: (n_grid,) the common profile (m)
    std: np.ndarray  #: (n_grid,) its posterior standard deviation (m)
    iterations: int  #: conjugate-gradient iterations (0 for the dense solver)
    stopped_short: tuple[str, ...] = ()  #: messages of the stages that ended at their cap

    @property
    def converged(self) -> bool:
        return not self.stopped_short


def shift_matrix(positions, grid_start: float, spacing: float, n_grid: int) -> sparse.csr_matrix:
    """``S``: the values of a uniform grid linearly interpolated at ``positions`` (a sparse matrix).

    Parameters
    ----------
    positions : (n,) array
        Where (m, in the grid's frame) the grid is read.
    grid_start, spacing : float
        The grid's first position and its spacing (m).
    n_grid : int
        Its points (>= 2).

    Returns
    -------
    scipy.sparse.csr_matrix, (n, n_grid)
        Row i holds the two weights of linear interpolation at ``positions[i]``. Its
        transpose is the adjoint: ``<S x, y> = <x, S^T y>``.

    Raises
    ------
    ValueError
        A position outside the grid.
    """
    u = (np.asarray(positions, dtype=float) - float(grid_start)) / float(spacing)
    n_grid = int(n_grid)
    if n_grid < 2:
        raise ValueError(f"n_grid must be at least 2, got {n_grid}")
    outside = (u < -_GRID_SLACK) | (u > n_grid - 1 + _GRID_SLACK)
    if outside.any():
        i = int(np.flatnonzero(outside)[0])
        raise ValueError(f"position {positions[i]:.6g} m lies outside the grid {grid_start:.6g} .. "
                         f"{grid_start + (n_grid - 1) * spacing:.6g} m")
    u = np.clip(u, 0.0, n_grid - 1)
    lo = np.minimum(np.floor(u).astype(np.int64), n_grid - 2)
    w = u - lo
    rows = np.arange(u.size)
    return sparse.csr_matrix((np.concatenate([1.0 - w, w]), (np.concatenate([rows, rows]),
                                                             np.concatenate([lo, lo + 1]))), shape=(u.size, n_grid))


def single_pass(recording, vehicle=None, track=None, contact=None, sim=None, *, channels=None,
                settling: float | None = None, start: str = "open", solver: str = "cg",
                settings: LSParams | None = None, seed=0) -> PassData:
    """A recording inferred alone by least squares, as :func:`railmc.infer` infers it, with what the joint solve needs.

    The same set-up as :func:`railmc.infer` (``method="least_squares"``, ML weight, estimated
    noise): :func:`~.recording_problem.recording_problem`, the response with open ends, the
    weight searched past the settling; its profile at the unknowns equals ``infer``'s before
    it is laid on the recording's scans.
    """
    check_recording(recording)
    settings = settings or LSParams()
    start = check_start(start)
    settling = settling_length(start) if settling is None else float(settling)
    problem = recording_problem(recording, vehicle, track, contact, sim, start=start)
    if problem.model.hertz:
        raise ValueError("passes are inferred by least squares, which assumes the linear contact law "
                         "(ContactParams.law = 'linear')")
    held = recording_channels(recording)
    channels = tuple(held if channels is None else channels)
    missing = [c for c in channels if c not in held]
    if missing:
        raise ValueError(f"the recording lacks the channel(s) {missing}; it holds {held}")
    lead_x = problem.model.layout.lead_x
    assert lead_x is not None, "a recording's layout carries its motion (RunLayout.with_motion)"
    if float(lead_x[-1]) < settling + MIN_INFERRED_LENGTH:
        raise ValueError(f"the recording covers {float(lead_x[-1]):.4g} m: less than its settling ({settling:g} m) "
                         f"plus the {MIN_INFERRED_LENGTH:g} m an inference needs past it")
    response = problem.record_response(channels, "open")
    data = response.weigh(problem.data(channels, response.first, response.data_last))
    skip = max(0, int(np.searchsorted(lead_x, settling)) - problem.first)
    result = least_squares(response, data, regularisation="ml", anchored=False, end="open", solver=solver,
                           settings=settings, seed=seed, search_skip=skip)
    x0 = float(recording["sample_position"].values[0] if "sample_position" in recording else recording["x"].values[0])
    positions = x0 + lead_x[problem.first:problem.last + 1]
    return PassData(response, data, result, positions, x0, x0 + float(lead_x[-1]), settling,
                    float(problem.model.layout.dx), channels, problem.model.vehicle, problem.model.track)


# ----------------------------------------------------------------------------------------------------- alignment

def _d1_on_grid(x, values, spacing: float, band) -> tuple[float, np.ndarray]:
    """A profile (finite values at increasing x) resampled every ``spacing`` m and band-passed: (first x, values).

    The filter's ends, the band's longest wave at each, are cut off where the profile is
    four times longer: there the band-passed profile is the filter's padding as much as the
    track (left in, they pulled a fitted scale 1.2e-4 off on 600 m).
    """
    x = np.asarray(x, dtype=float)
    first = math.ceil(x[0] / spacing) * spacing
    grid = first + spacing * np.arange(int(math.floor((x[-1] - first) / spacing)) + 1)
    filtered = band_pass(np.interp(grid, x, values), spacing, band)
    trim = int(math.ceil(float(band[1]) / spacing))
    if filtered.size > 4 * trim:
        return first + trim * spacing, filtered[trim:-trim]
    return first, filtered


def _peak(values: np.ndarray, k: int) -> float:
    """The peak of ``values`` near its sample k, interpolated by the parabola through k - 1 .. k + 1."""
    if 0 < k < values.size - 1:
        a, b, c = values[k - 1], values[k], values[k + 1]
        curvature = a - 2.0 * b + c
        if curvature < 0:
            return k + 0.5 * (a - c) / curvature
    return float(k)


def _coarse(ref: tuple[float, np.ndarray], own: tuple[float, np.ndarray], spacing: float, scales, min_overlap: float):
    """The best (correlation, offset, scale, overlap) of the normalised cross-correlation over a grid of scales.

    Only lags whose overlap reaches ``min_overlap`` m and half the shorter profile count.
    """
    from scipy import signal

    r0, r = ref
    q0, q = own
    q_x = q0 + spacing * np.arange(q.size)
    ones_r = np.ones(r.size)
    min_overlap = max(min_overlap, 0.5 * spacing * min(r.size, q.size))
    best = (-np.inf, 0.0, 1.0, 0.0)
    for s in scales:
        # pass p's D1 as a function of the first pass's position (offset 0): q(u / s)
        u0 = math.ceil(s * q_x[0] / spacing) * spacing
        u = u0 + spacing * np.arange(int(math.floor((s * q_x[-1] - u0) / spacing)) + 1)
        qs = np.interp(u / s, q_x, q)
        num = signal.correlate(r, qs, mode="full", method="fft")
        er = signal.correlate(r**2, np.ones(qs.size), mode="full", method="fft")
        eq = signal.correlate(ones_r, qs**2, mode="full", method="fft")
        count = signal.correlate(ones_r, np.ones(qs.size), mode="full", method="fft")
        lags = signal.correlation_lags(r.size, qs.size, mode="full")
        coef = np.where((count * spacing >= min_overlap) & (er > 0) & (eq > 0),
                        num / np.sqrt(np.maximum(er * eq, 1e-300)), -np.inf)
        k = int(np.argmax(coef))
        if coef[k] > best[0]:
            lag = lags[0] + _peak(np.where(np.isfinite(coef), coef, -1.0), k)
            best = (float(coef[k]), r0 + lag * spacing - u0, float(s), float(count[k] * spacing))
    return best


def _refine(ref: tuple[float, np.ndarray], own: tuple[float, np.ndarray], spacing: float, offset: float,
            scale: float, window: float, search: float, fit_scale: bool):
    """The offset and scale fitted to the local offsets of windows along the overlap (and their mean correlation)."""
    r0, r = ref
    q0, q = own
    r_x = r0 + spacing * np.arange(r.size)
    q_x = q0 + spacing * np.arange(q.size)
    lo = max(q_x[0], (r_x[0] - offset) / scale) + search
    hi = min(q_x[-1], (r_x[-1] - offset) / scale) - search
    if hi - lo < 2.0 * search:
        return offset, scale, -1.0, 0.0
    length = min(window, max(25.0, 0.25 * (hi - lo)))
    n_windows = max(1, int((hi - lo) // length))
    edges = np.linspace(lo, hi, n_windows + 1)
    shifts = spacing * np.arange(-int(round(search / spacing)), int(round(search / spacing)) + 1)
    centres, found, weights = [], [], []
    for a, b in zip(edges[:-1], edges[1:]):
        inside = (q_x >= a) & (q_x <= b)
        qw, xw = q[inside], q_x[inside]
        if qw.size < 8 or not np.any(qw):
            continue
        coef = np.empty(shifts.size)
        for i, d in enumerate(shifts):
            rw = np.interp(offset + scale * xw + d, r_x, r)
            denominator = math.sqrt(float(rw @ rw) * float(qw @ qw))
            coef[i] = float(rw @ qw) / denominator if denominator > 0 else -1.0
        k = int(np.argmax(coef))
        centres.append(0.5 * (a + b))
        found.append(offset + scale * 0.5 * (a + b) + spacing * (_peak(coef, k) - (shifts.size - 1) / 2))
        weights.append(max(float(coef[k]), 0.0))
    if not centres:
        return offset, scale, -1.0, 0.0
    c, y, w = np.array(centres), np.array(found), np.array(weights)
    if fit_scale and c.size >= 2 and np.ptp(c) > 0:
        A = np.stack([np.ones_like(c), c], axis=1) * w[:, None]
        new_offset, new_scale = np.linalg.lstsq(A, y * w, rcond=None)[0]
    else:
        new_offset, new_scale = float(np.sum(w * (y - scale * c)) / max(np.sum(w), 1e-300)), scale
    return float(new_offset), float(new_scale), float(np.mean(w)), float(hi - lo + 2.0 * search)


def align_passes(profiles, *, spacing: float = ALIGN_SPACING, band=LEVEL_BANDS["D1"],
                 max_scale_error: float = MAX_SCALE_ERROR, window: float = ALIGN_WINDOW, search: float = ALIGN_SEARCH,
                 min_overlap: float = MIN_OVERLAP, min_correlation: float = MIN_CORRELATION,
                 names=None) -> Alignment:
    """Each profile's offset and scale against the first's, from their D1 bands: ``x_first = offset + scale x``.

    Parameters
    ----------
    profiles : sequence of (x, values)
        Each pass's profile (m) at increasing positions x (m, its own frame), finite.
    spacing : float
        The grid (m) on which they are correlated (:data:`ALIGN_SPACING`).
    band : (float, float)
        The wavelengths (m) compared; default D1, 3-25 m.
    max_scale_error : float
        The scales searched lie within ``1 +- max_scale_error`` (:data:`ALIGN_SCALE_STEP`
        apart); 0 holds every scale at 1.
    window, search : float
        The refining windows' length (m) and how far (m) each one's local offset is
        searched either side of the coarse alignment.
    min_overlap, min_correlation : float
        A pass overlaps the first when their best alignment shares at least ``min_overlap``
        m and half the shorter profile, and correlates at least ``min_correlation`` there.
    names : sequence of str, optional
        The passes' names in the messages (default ``pass 0``, ``pass 1``, ...).
        The scale is searched only where they may share :data:`SCALE_MIN_OVERLAP` m (the
        shorter profile's length), else held at 1.

    Returns
    -------
    Alignment
        The first pass's offset 0 and scale 1.

    Raises
    ------
    ValueError
        A pass that does not overlap the first (naming it, its best correlation and overlap).
    """
    if len(profiles) < 1:
        raise ValueError("profiles must hold at least one pass")
    if not (math.isfinite(max_scale_error) and 0.0 <= max_scale_error < 0.5):
        raise ValueError(f"max_scale_error must be in [0, 0.5), got {max_scale_error!r}")
    grids = [_d1_on_grid(x, v, spacing, band) for x, v in profiles]
    for i, (_, values) in enumerate(grids):
        if not np.all(np.isfinite(values)):
            raise ValueError(f"pass {i}'s profile is shorter than the band's longest wave ({band[1]:g} m): "
                             "nothing to align")
    n_scales = int(round(max_scale_error / ALIGN_SCALE_STEP))
    scales = 1.0 + ALIGN_SCALE_STEP * np.arange(-n_scales, n_scales + 1)
    offsets, factors, correlations, overlaps = [0.0], [1.0], [1.0], [float(profiles[0][0][-1] - profiles[0][0][0])]
    for i in range(1, len(grids)):
        shorter = spacing * min(grids[0][1].size, grids[i][1].size)
        fit_scale = max_scale_error > 0 and shorter >= SCALE_MIN_OVERLAP
        coef, offset, scale, overlap = _coarse(grids[0], grids[i], spacing, scales if fit_scale else [1.0],
                                               min_overlap)
        if not (coef >= min_correlation):
            label = f"pass {i}" if names is None else f"pass {i} ({names[i]})"
            raise ValueError(f"{label} does not overlap the first: its D1 profile correlates with the first's at "
                             f"{coef:.2f} at best (at least {min_correlation:g} needed, over at least "
                             f"{max(min_overlap, 0.5 * shorter):.0f} m)"
                             + (f", over {overlap:.0f} m" if np.isfinite(coef) else ""))
        for _ in range(3):
            offset, scale, coef, overlap = _refine(grids[0], grids[i], spacing, offset, scale, window, search,
                                                   fit_scale)
        offsets.append(offset)
        factors.append(scale)
        correlations.append(coef)
        overlaps.append(overlap)
    return Alignment(np.array(offsets), np.array(factors), np.array(correlations), np.array(overlaps))


# ------------------------------------------------------------------------------------------------- joint solve

def joint_weight(passes: Sequence[PassData], grid_spacing: float, scales=None) -> tuple[float, np.ndarray]:
    """The joint prior's weight on the common grid and each pass's estimate of the profile's prior variance.

    Each pass's ML weight ``lam_p`` and noise variance ``s2_p`` estimate the profile's prior
    variance ``s2_p / lam_p`` on its own grid; per ``dx^3`` (the prior's precision scales
    so), ``q_p = s2_p / (lam_p dx_p^3)`` (m-1), one property of one track. The joint weight,
    the data in units of their noise std: ``1 / (q dx0^3)``, q the passes' geometric mean.
    ``scales``: each pass's odometer scale (its spacing in the first pass's metres).
    """
    scales = np.ones(len(passes)) if scales is None else np.asarray(scales, dtype=float)
    q = []
    for p, s in zip(passes, scales):
        state = p.result.state
        assert state is not None, "least_squares keeps its solve state"
        q.append(state.s2 / (state.lam * (s * p.spacing) ** 3))
    q_arr = np.array(q)
    return 1.0 / (float(np.exp(np.mean(np.log(q_arr)))) * grid_spacing**3), q_arr


class _JointStationaryModel:
    """``sum_p S_p^T F_p^T F_p S_p + lam Q`` with each pass's stationary (or per-wheel) model F_p, by FFT.

    Solved by conjugate gradients preconditioned by the circulant whose symbol is the passes'
    symbols (each probed from its model's normal matrix, read at the common grid's
    wavenumbers through its own spacing) plus the prior's, amended at the grid's start by an
    exact block (``start_block`` unknowns, as a single pass's :class:`StationaryModel`'s):
    there the earliest pass's open start leaves the unknowns to the prior and the trailing
    wheels, which the circulant does not know. On two 250 m passes its inner solves took
    24-33 iterations with the block, 220-300 without, the draws 9 against 64. Up to
    ``dense_limit`` unknowns the model is held as a factored matrix instead (as a single
    pass's stationary model is).
    """

    def __init__(self, models, factors, shifts, ratios, n: int, Q: np.ndarray, lam: float, dense_limit: int = 0,
                 start_block: int = 0):
        self.models, self.factors, self.shifts = models, factors, shifts
        self.n, self.Q, self.lam = int(n), Q, float(lam)
        self.size = fft.next_fast_len(2 * self.n, real=True)
        kappa = 2.0 * math.pi * np.arange(self.size // 2 + 1) / self.size  # rad per grid spacing
        column = Q[:, Q.shape[1] // 2]
        symbol = lam * (column[2] + 2.0 * column[1] * np.cos(kappa) + 2.0 * column[0] * np.cos(2.0 * kappa))
        for model, f, ratio in zip(models, factors, ratios):
            symbol = symbol + np.maximum(self._pass_symbol(model, f, ratio, kappa), 0.0)
        self.symbol = symbol
        self.U = sla.cholesky_banded(Q, lower=False, check_finite=False)
        self._dense = None
        if self.n <= dense_limit:
            normal = np.empty((self.n, self.n))
            for k0 in range(0, self.n, 256):
                k1 = min(self.n, k0 + 256)
                normal[k0:k1] = self.normal(np.eye(self.n)[k0:k1])
            self._dense = sla.cho_factor(0.5 * (normal + normal.T), lower=False, check_finite=False)
        self._block = None
        m = min(int(start_block), self.n)
        if self._dense is None and 0 < m <= StationaryModel.start_block_limit:
            # the normal matrix's first m columns, cut where they end (the kernels' reach): (reach, m)
            parts, reach = [], m
            for k0 in range(0, m, 64):
                unit = np.zeros((min(m, k0 + 64) - k0, self.n))
                unit[np.arange(unit.shape[0]), np.arange(k0, k0 + unit.shape[0])] = 1.0
                rows = self.normal(unit)
                big = np.flatnonzero(np.max(np.abs(rows), axis=0) > 1e-12 * np.max(np.abs(rows)))
                end = max(m, int(big[-1]) + 1 if big.size else m)
                reach = max(reach, end)
                parts.append(rows[:, :end])
            columns = np.zeros((reach, m))
            k0 = 0
            for rows in parts:
                columns[:rows.shape[1], k0:k0 + rows.shape[0]] = rows.T
                k0 += rows.shape[0]
            try:
                self._block = (m, columns, sla.cho_factor(0.5 * (columns[:m] + columns[:m].T), lower=False,
                                                          check_finite=False))
            except np.linalg.LinAlgError:
                self._block = None

    @property
    def is_dense(self) -> bool:
        """Whether the model is held as a factored matrix."""
        return self._dense is not None

    def variance(self) -> np.ndarray:
        """The diagonal of the model's inverse, exactly (dense models only)."""
        assert self._dense is not None, "the exact variance needs the dense model"
        return np.diag(sla.cho_solve(self._dense, np.eye(self.n), check_finite=False)).copy()

    #: Places along a pass where its symbol is probed (and averaged): at a varying speed each place has its own step.
    probes = 5

    @classmethod
    def _pass_symbol(cls, model, f, ratio, kappa: np.ndarray) -> np.ndarray:
        """A pass's data symbol on the common grid; ``ratio`` its step over the grid's, one or one per unknown.

        The model's normal matrix probed by unit elevations at :attr:`probes` places of the
        pass's latter nine tenths (past an open start's run-in), each column's symbol read at
        the common grid's wavenumbers through the step there, averaged.
        """
        n = model.n
        ratio = np.broadcast_to(np.asarray(ratio, dtype=float), (n,))
        reach = max(1, min(n // 4, 4000))
        places = np.unique(np.clip((0.1 + 0.9 * (np.arange(cls.probes) + 0.5) / cls.probes) * n, reach,
                                   n - reach - 1).astype(np.int64))
        unit = np.zeros((places.size, n))
        unit[np.arange(places.size), places] = 1.0
        columns = model.adjoint((f**2)[:, None] * model.forward(unit))
        size = fft.next_fast_len(4 * (reach + 1), real=True)
        omega = 2.0 * math.pi * np.arange(size // 2 + 1) / size
        out = np.zeros_like(kappa)
        for column, k in zip(columns, places):
            h = 0.5 * (column[k:k + reach + 1] + column[k - reach:k + 1][::-1])  # symmetric about the place
            sequence = np.zeros(size)
            sequence[:reach + 1] = h
            sequence[-reach:] = h[1:][::-1]
            own = fft.rfft(sequence).real
            at = kappa * ratio[k]  # the common grid's wavenumbers in rad per pass step
            out += np.where(at <= math.pi, np.interp(at, omega, own) / ratio[k], 0.0)
        return out / places.size

    def data_normal(self, x: np.ndarray) -> np.ndarray:
        out = np.zeros_like(x)
        for model, f, S in zip(self.models, self.factors, self.shifts):
            u = (S @ x.T).T
            out += (S.T @ model.adjoint((f**2)[:, None] * model.forward(u)).T).T
        return out

    def normal(self, x: np.ndarray) -> np.ndarray:
        return self.data_normal(x) + self.lam * band_matvec(self.Q, x)

    def _circulant(self, r: np.ndarray) -> np.ndarray:
        return fft.irfft(fft.rfft(r, self.size, axis=-1) / self.symbol, self.size, axis=-1)[..., :self.n]

    def precondition(self, r: np.ndarray) -> np.ndarray:
        """The circulant's solve; with a start block B (the grid's first unknowns, where the first pass's open start
        leaves them to the prior and the trailing wheels), the symmetric block Gauss-Seidel
        ``B + (I - B N) C^-1 (I - N B)`` of :meth:`StationaryModel._precondition`."""
        if self._block is None:
            return self._circulant(r)
        m, columns, factor = self._block
        r = np.atleast_2d(r)
        reach = columns.shape[0]
        z1 = sla.cho_solve(factor, r[:, :m].T, check_finite=False).T
        r1 = r.copy()
        r1[:, :reach] -= z1 @ columns.T
        z = self._circulant(r1)
        z[:, :m] += z1
        z[:, :m] += sla.cho_solve(factor, (r[:, :m] - z[:, :reach] @ columns).T, check_finite=False).T
        return z

    def solve(self, rhs: np.ndarray, tolerance: float, max_iterations: int = 500) -> tuple[np.ndarray, SolveInfo]:
        """Conjugate gradients on this model for right sides (batch, n) (the dense model: its factor)."""
        rhs = np.atleast_2d(rhs)
        if self._dense is not None:
            return sla.cho_solve(self._dense, rhs.T, check_finite=False).T, SolveInfo(0, max_iterations, 0.0, tolerance)
        return batched_cg(self.normal, self.precondition, rhs, tolerance, max_iterations)

    def posterior_samples(self, n_samples: int, rng: np.random.Generator, tolerance: float):
        """Draws from ``N(0, model^-1)`` (perturb, then solve), as :meth:`StationaryModel.posterior_samples`."""
        rhs = math.sqrt(self.lam) * upper_banded_t_matvec(self.U, rng.standard_normal((n_samples, self.n)))
        for model, f, S in zip(self.models, self.factors, self.shifts):
            e = rng.standard_normal((n_samples, f.size, model.n_data))
            rhs += (S.T @ model.adjoint(f[:, None] * e).T).T
        return self.solve(rhs, tolerance)


def joint_least_squares(passes: Sequence[PassData], shifts: Sequence[sparse.spmatrix], noise_std: Sequence,
                        Q: np.ndarray, lam: float, *, solver: str = "cg", settings: LSParams | None = None,
                        seed=0, spacings=None, sample_tolerance: float = JOINT_SAMPLE_TOLERANCE) -> JointResult:
    """The common profile x of every pass's data: ``argmin sum_p |W_p (y_p - a0_p - G_p S_p x)|^2 + lam x^T Q x``.

    Parameters
    ----------
    passes : sequence of PassData
        Each pass's response and data (:func:`single_pass`).
    shifts : sequence of sparse (n_unknowns_p, n_grid) matrices
        Each pass's ``S_p`` (:func:`shift_matrix`).
    noise_std : sequence of (n_channels,) arrays
        Each pass's noise std by channel (its units): ``W_p`` is their inverse.
    Q : (3, n_grid) array
        The prior's precision on the common grid (upper banded).
    lam : float
        The prior's weight, the data in units of their noise std (:func:`joint_weight`).
    solver : {"cg", "dense"}
        Conjugate gradients on the exact normal equations (each pass's single solve must
        have been ``"cg"``: its preconditioner is reused), or the dense oracle.
    spacings : sequence of float or arrays, optional
        Each pass's step on the common grid over the grid's spacing (the circulant's
        reading of its symbol): one number, or one per unknown (a varying speed); default 1.
    sample_tolerance : float
        The relative residual at which the posterior draws stop (:data:`JOINT_SAMPLE_TOLERANCE`).

    Returns
    -------
    JointResult
    """
    from ..seeding import as_generator

    if solver not in LS_SOLVERS:
        raise ValueError(f"solver must be one of {LS_SOLVERS}, got {solver!r}")
    settings = settings or LSParams()
    n = Q.shape[1]
    weights = [1.0 / np.asarray(s, dtype=float) for s in noise_std]
    residuals = [p.data - p.response.offset() for p in passes]
    c = np.zeros(n)
    for p, S, w, r in zip(passes, shifts, weights, residuals):
        c += S.T @ p.response.rmatvec((w**2)[:, None] * r)
    if solver == "dense":
        H = _dense_band(Q) * lam
        for p, S, w in zip(passes, shifts, weights):
            G = p.response.dense() * np.repeat(w, p.response.n_steps)[:, None]
            GS = (S.T @ G.T).T
            H += GS.T @ GS
        factor = sla.cho_factor(H, lower=False, check_finite=False)
        x = sla.cho_solve(factor, c, check_finite=False)
        variance = np.diag(sla.cho_solve(factor, np.eye(n), check_finite=False))
        return JointResult(x, np.sqrt(np.maximum(variance, 0.0)), 0)
    models, factors = [], []
    for p, w in zip(passes, weights):
        state = p.result.state
        if state is None or state.preconditioner is None:
            raise ValueError("solver 'cg' reuses each pass's preconditioner: infer every pass with solver 'cg'")
        models.append(state.preconditioner)
        factors.append(w / state.weights)
    ratios = [1.0] * len(passes) if spacings is None else list(spacings)
    # the grid's first unknowns, up to where every pass's data have their full weight (and a quarter more): there
    # the prior and the trailing wheels hold them, which the circulant does not know (StationaryModel's start block)
    full = [np.flatnonzero(np.asarray(p.response.row_weight if p.response.row_weight is not None else [1.0]) >= 1.0)
            for p in passes]
    reach = [int(S[int(k[0]) if k.size else 0].indices.max()) if S.shape[0] else 0 for S, k in zip(shifts, full)]
    joint = _JointStationaryModel(models, factors, shifts, ratios, n, Q, lam, settings.dense_unknowns,
                                  start_block=int(math.ceil((1.0 + StationaryModel.start_block_margin)
                                                            * (min(reach) + 1))))
    inner: list[SolveInfo] = []

    def normal(v):
        out = lam * band_matvec(Q, v)
        for p, S, w in zip(passes, shifts, weights):
            out += S.T @ p.response.rmatvec((w**2)[:, None] * p.response.matvec(S @ v))
        return out

    def precondition(r):
        z, info = joint.solve(r, settings.inner_tolerance)
        inner.append(info)
        return z[0]

    varies = any(p.response.model.layout.varies for p in passes)
    tolerance = settings.varying_tolerance if varies else settings.tolerance
    x, iterations, residual = flexible_cg(normal, precondition, c, tolerance, settings.max_iterations)
    notes = []
    if residual > tolerance * float(np.linalg.norm(c)):
        notes.append(f"the joint conjugate gradients stopped at LSParams.max_iterations = {settings.max_iterations} "
                     f"with a relative residual of {residual / float(np.linalg.norm(c)):.2g} "
                     f"(target {tolerance:.2g})")
    capped = [info for info in inner if info.capped]
    if capped:
        notes.append(f"the joint preconditioner's solve stopped at its cap of {capped[0].max_iterations} iterations "
                     f"in {len(capped)} of its {len(inner)} applications")
    if joint.is_dense:
        variance = joint.variance()
    else:
        samples, info = joint.posterior_samples(settings.posterior_samples, as_generator(seed), sample_tolerance)
        variance = np.mean(samples**2, axis=0)
        if info.capped:
            notes.append(f"the posterior samples' solve stopped at its cap of {info.max_iterations} iterations with "
                         f"a relative residual of {info.relative_residual:.2g}")
    return JointResult(x, np.sqrt(variance), iterations, tuple(notes))


def _dense_band(band: np.ndarray) -> np.ndarray:
    """A symmetric matrix in upper banded storage as a dense one."""
    u, n = band.shape[0] - 1, band.shape[1]
    out = np.zeros((n, n))
    for k in range(u + 1):
        i = np.arange(n - k)
        out[i, i + k] = band[u - k, k:]
        out[i + k, i] = band[u - k, k:]
    return out


# ------------------------------------------------------------------------------------------------------- entry

def _per_pass(value, kind, name: str, n: int) -> list:
    """One parameter set per pass: None (railmc's), one for every pass, or a sequence of n."""
    if value is None or isinstance(value, kind):
        return [value] * n
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
        raise TypeError(f"{name} must be a {kind.__name__}, a list of one per recording ({n}) or None, "
                        f"got {type(value).__name__}")
    if len(value) != n:
        raise ValueError(f"{name} must hold one {kind.__name__} per recording ({n}), got {len(value)}")
    for i, v in enumerate(value):
        if v is not None and not isinstance(v, kind):
            raise TypeError(f"{name}[{i}] must be a {kind.__name__} or None, got {type(v).__name__}")
    return list(value)


def _labels(values, name: str, n: int, default) -> list:
    if values is None:
        return [default(i) for i in range(n)]
    values = list(values)
    if len(values) != n:
        raise ValueError(f"{name} must hold one per recording ({n}), got {len(values)}")
    return values


#: What the result's attrs say of the weight (:func:`joint_weight`).
WEIGHT_RULE = ("the geometric mean over the passes of their single-pass ML estimates of the profile's prior variance "
               "per cubed grid spacing, q = s2 / (lam dx^3), on the common grid: lam = 1 / (q dx0^3), the data in "
               "units of each pass's noise std")


def infer_passes(recordings, vehicles=None, tracks=None, *, contact=None, sim=None, channels=None, names=None,
                 dates=None, settling: float | None = None, start: str = "open", solver: str = "cg",
                 ls: LSParams | None = None, seed=0, max_scale_error: float = MAX_SCALE_ERROR,
                 sample_tolerance: float = JOINT_SAMPLE_TOLERANCE, weight: float | None = None) -> xr.Dataset:
    """Repeated passes of one line: aligned on the first and inferred by one joint least squares.

    Parameters
    ----------
    recordings : sequence of xarray.Dataset
        The passes (:func:`railmc.read_recording`), each over the same line by its own
        vehicle at its own speed (constant or varying), from its own start point, by its
        own odometer. The first sets the frame.
    vehicles, tracks : VehicleParams / TrackParams, or a list of one per pass, optional
        The believed model of each pass (default railmc's, as :func:`railmc.infer`'s of a
        recording).
    contact, sim : optional
        The contact law (linear) and the model's step, common to every pass.
    channels : list of str, optional
        The channels stacked in every pass (default every channel the recordings hold,
        which must then be the same set in each).
    names, dates : sequences, optional
        Each pass's name (default ``pass0``, ``pass1``, ...) and date (any label, e.g. an
        ISO date), coordinates of the ``pass`` dim.
    settling : float, optional
        Each recording's first stretch (m) reported as not inferred (default as
        :func:`railmc.infer`'s: 30 m after an open start).
    start : {"open", "rest"}
        Each recording's start (:mod:`railmc.inference.recording_problem`).
    solver : {"cg", "dense"}
        Conjugate gradients (linear cost), or the dense oracle (small passes only).
    ls : LSParams, optional
        Least squares' settings (every single pass's and the joint solve's).
    seed : int, SeedSequence or Generator
        Source of the posterior samples.
    max_scale_error : float
        The odometers' scale error searched (:func:`align_passes`); 0 holds every scale at 1.
    sample_tolerance : float
        Where the posterior draws of the joint model stop (:data:`JOINT_SAMPLE_TOLERANCE`,
        1e-3); 1e-2 halves the joint solve's time and spreads the draws too little near the
        passes' ends.
    weight : float, optional
        The joint prior's weight, the data in units of their noise std (the result's
        ``regularisation_weight``); default the passes' pooled ML weight (:func:`joint_weight`).

    Returns
    -------
    xarray.Dataset
        Over ``x`` (m, the first pass's positions, on its model's step, from the earliest
        pass's first sample to the latest's last): ``inferred_profile`` and
        ``inferred_profile_std`` (m, NaN where no pass has settled data); over ``pass``
        (coords ``pass``: the names, ``date``): ``offset`` (m) and ``scale``
        (``x_first = offset + scale x_own``), ``alignment_correlation``, ``overlap`` (m),
        ``pass_start`` and ``pass_end`` (m, its settled stretch in the first pass's frame),
        ``speed`` (mean, m/s), ``wheelbase`` (the vehicle's ``Lb``, m), ``pass_weight`` (the
        single pass's ML weight), ``prior_variance`` (its estimate of ``q``, see
        :func:`joint_weight`), ``pass_iterations``; over (``pass``, ``channel``) ``noise_std``
        and ``noise_level_estimate``; over (``pass``, ``x``) ``pass_profile`` and
        ``pass_profile_std`` (each pass inferred alone, laid on the common frame; NaN outside
        its settled stretch). Attrs: the method, the weight's rule, ``regularisation_weight``,
        ``iterations``, ``converged`` and ``convergence_note``, wall times.

    Raises
    ------
    ValueError
        No recordings; a pass that is not a recording, whose channels differ from the
        first's, or that does not overlap the first; parameter lists of the wrong length.
    """
    t0 = time.perf_counter()
    if isinstance(recordings, xr.Dataset) or not isinstance(recordings, Sequence) or isinstance(recordings, str):
        raise TypeError(f"recordings must be a list of recordings (railmc.read_recording), got "
                        f"{type(recordings).__name__}")
    n = len(recordings)
    if n < 1:
        raise ValueError("recordings must hold at least one pass (railmc.read_recording's datasets)")
    for i, rec in enumerate(recordings):
        if not is_recording(rec):
            raise ValueError(f"recordings[{i}] is not a recording: read it with railmc.read_recording")
        check_recording(rec)
    settings = ls or LSParams()
    if weight is not None and (isinstance(weight, bool) or not isinstance(weight, (int, float))
                               or not (math.isfinite(weight) and weight > 0)):
        raise ValueError(f"weight must be a finite number > 0 (the joint prior's weight) or None, got {weight!r}")
    if solver not in LS_SOLVERS:
        raise ValueError(f"solver must be one of {LS_SOLVERS}, got {solver!r}")
    vehicle_list = _per_pass(vehicles, VehicleParams, "vehicles", n)
    track_list = _per_pass(tracks, TrackParams, "tracks", n)
    labels = [str(v) for v in _labels(names, "names", n, lambda i: f"pass{i}")]
    if len(set(labels)) != n:
        raise ValueError(f"names must be distinct, got {labels}")
    date_list = _labels(dates, "dates", n, lambda i: "")
    held = [recording_channels(rec) for rec in recordings]
    if channels is None:
        for i in range(1, n):
            if held[i] != held[0]:
                raise ValueError(f"recordings[{i}] holds the channels {held[i]} where recordings[0] holds {held[0]}: "
                                 "give channels=[...] that every pass holds")
        channels = held[0]
    else:
        channels = list(channels)
        for i in range(n):
            missing = [c for c in channels if c not in held[i]]
            if missing:
                raise ValueError(f"recordings[{i}] lacks the channel(s) {missing} of channels; it holds {held[i]}")
    passes = []
    for i, rec in enumerate(recordings):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", ConvergenceWarning)
            passes.append(single_pass(rec, vehicle_list[i], track_list[i], contact, sim, channels=channels,
                                      settling=settling, start=start, solver=solver, settings=settings, seed=seed))
        for w in caught:
            warnings.warn(f"{labels[i]}: {w.message}", ConvergenceWarning, stacklevel=2)
    t_single = time.perf_counter() - t0
    settled = [(p.positions >= p.start + p.settling) & (p.positions <= p.end) for p in passes]
    alignment = align_passes([(p.positions[s], p.result.estimate[s]) for p, s in zip(passes, settled)],
                             max_scale_error=max_scale_error, names=labels)
    offsets, scales = alignment.offset, alignment.scale
    t_align = time.perf_counter() - t0 - t_single
    dx0 = passes[0].spacing
    origin = float(passes[0].positions[0])
    mapped = [o + s * p.positions for p, o, s in zip(passes, offsets, scales)]
    k_lo = int(math.floor((min(float(m.min()) for m in mapped) - origin) / dx0 + 1e-9))
    k_hi = int(math.ceil((max(float(m.max()) for m in mapped) - origin) / dx0 - 1e-9))
    grid = origin + dx0 * np.arange(k_lo, k_hi + 1)
    n_grid = grid.size
    shifts = [shift_matrix(m, float(grid[0]), dx0, n_grid) for m in mapped]
    Q, _ = prior_precision(settings, n_grid, dx0, False, "open")
    lam, q = joint_weight(passes, dx0, scales)
    if weight is not None:
        lam = float(weight)
    noise = [p.result.noise_std for p in passes]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        joint = joint_least_squares(passes, shifts, noise, Q, lam, solver=solver, settings=settings, seed=seed,
                                    spacings=[np.gradient(m) / dx0 for m in mapped], sample_tolerance=sample_tolerance)
    for message in joint.stopped_short:
        warnings.warn(message, ConvergenceWarning, stacklevel=2)
    # the grid from the earliest first sample to the latest last: the open starts' run-in before it holds no data
    lo = min(o + s * p.start for p, o, s in zip(passes, offsets, scales))
    hi = max(o + s * p.end for p, o, s in zip(passes, offsets, scales))
    keep = (grid >= lo - _GRID_SLACK * dx0) & (grid <= hi + _GRID_SLACK * dx0)
    grid, n_grid = grid[keep], int(np.count_nonzero(keep))
    joint = JointResult(joint.estimate[keep], joint.std[keep], joint.iterations, joint.stopped_short)
    covered = np.zeros(n_grid, dtype=bool)
    pass_profile = np.full((n, n_grid), np.nan)
    pass_std = np.full((n, n_grid), np.nan)
    for i, (p, o, s) in enumerate(zip(passes, offsets, scales)):
        own = (grid - o) / s
        inside = (own >= p.start + p.settling) & (own <= p.end)
        covered |= inside
        pass_profile[i, inside] = np.interp(own[inside], p.positions, p.result.estimate)
        pass_std[i, inside] = np.interp(own[inside], p.positions, p.result.std)
    profile = np.where(covered, joint.estimate, np.nan)
    std = np.where(covered, joint.std, np.nan)
    units = [recordings[0][c].attrs.get("units", "") for c in channels]
    ds = xr.Dataset(
        {
            "inferred_profile": ("x", profile, {"units": "m", "long_name": "inferred rail elevation, every pass"}),
            "inferred_profile_std": ("x", std, {"units": "m", "long_name": "posterior standard deviation of the "
                                                "inferred elevation, every pass"}),
            "offset": ("pass", offsets, {"units": "m", "long_name": "the pass's offset on the first's positions "
                                         "(x_first = offset + scale x_own)"}),
            "scale": ("pass", scales, {"units": "1", "long_name": "the pass's odometer scale on the first's"}),
            "alignment_correlation": ("pass", alignment.correlation, {
                "units": "1", "long_name": "correlation of the pass's D1 profile with the first's, aligned"}),
            "overlap": ("pass", alignment.overlap, {"units": "m", "long_name": "track shared with the first pass"}),
            "pass_start": ("pass", [o + s * (p.start + p.settling) for p, o, s in zip(passes, offsets, scales)], {
                "units": "m", "long_name": "where the pass's settled data begin, on the first pass's positions"}),
            "pass_end": ("pass", [o + s * p.end for p, o, s in zip(passes, offsets, scales)], {
                "units": "m", "long_name": "where the pass's data end, on the first pass's positions"}),
            "speed": ("pass", [p.spacing / p.response.model.sim.dt for p in passes],
                      {"units": "m/s", "long_name": "the pass's mean speed"}),
            "wheelbase": ("pass", [p.vehicle.Lb for p in passes],
                          {"units": "m", "long_name": "the believed vehicle's axle spacing (VehicleParams.Lb)"}),
            "pass_weight": ("pass", [p.result.weight for p in passes], {
                "units": "m-2 (channels divided by their std)", "long_name": "the single pass's ML weight"}),
            "prior_variance": ("pass", q, {"units": "m-1", "long_name": "the single pass's ML estimate of the "
                                           "profile's prior variance per cubed grid spacing, s2 / (lam dx^3)"}),
            "pass_iterations": ("pass", [p.result.iterations for p in passes],
                                {"units": "1", "long_name": "the single pass's conjugate-gradient iterations"}),
            "noise_std": (("pass", "channel"), np.stack(noise), {
                "long_name": "estimated noise std of each pass's channel (its units)",
                "channel_units": " ".join(units)}),
            "noise_level_estimate": (("pass", "channel"), np.stack([p.result.noise_level for p in passes]),
                                     {"units": "1", "long_name": "the same as a fraction of the channel's std"}),
            "pass_profile": (("pass", "x"), pass_profile, {
                "units": "m", "long_name": "the pass inferred alone, on the first pass's positions"}),
            "pass_profile_std": (("pass", "x"), pass_std, {
                "units": "m", "long_name": "posterior standard deviation of the pass inferred alone"}),
        },
        coords={"x": ("x", grid, {"units": "m", "long_name": "position on the first pass's recording"}),
                "pass": ("pass", labels), "date": ("pass", [str(d) for d in date_list]),
                "channel": ("channel", list(channels))},
    )
    ds.attrs.update(
        method="joint least squares over repeated passes", solver=solver, channels=" ".join(channels),
        regularisation="pooled ml" if weight is None else "given", weight_rule=WEIGHT_RULE,
        regularisation_weight=float(lam),
        iterations=int(joint.iterations), converged=int(joint.converged and all(p.result.converged for p in passes)),
        convergence_note="; ".join(joint.stopped_short), start="unknown", recording_start=start,
        settling_length=float(passes[0].settling),
        alignment_note=("offset and scale from the passes' D1 profiles (3-25 m): cross-correlated with the first's "
                        f"over scales within 1 +- {max_scale_error:g}, refined by windowed local offsets fitted by "
                        "a line"),
        wall_time=time.perf_counter() - t0, single_pass_wall_time=t_single, alignment_wall_time=t_align,
        ls=json.dumps(settings.to_dict()))
    return ds
