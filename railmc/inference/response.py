"""The affine response of a record to its elevations: ``a = a0 + G x``, and its approximations.

With linear contact and a given start state, every recorded channel of a run is affine in
the elevations at the leading wheel's scans (model specification, section 10). For a record
whose unknowns are the elevations at scans ``first .. last`` and whose data are the scans
``first .. data_last``, :class:`RecordResponse` gives

- ``a0``: the channels with every unknown elevation at 0 (one run from the static state);
- ``G x`` and ``G^T y`` matrix-free, one forward and one adjoint (transposed) run each,
  exact to round-off and linear in cost;
- ``dense()``: G itself, one unit response per unknown (the oracle of tests; N^2 in cost);
- ``phase_table()``: the response to one elevation by the elevation's place between two
  sleepers, on which alone it depends to 1e-4 (the track window moves by whole sleeper
  bays, so the system repeats with them); the basis of the banded approximation of
  ``G^T G`` (:func:`railmc.kernels.normal.phase_normal_band`) that preconditions the exact
  solve and approximates the determinant, the trace and the inverse it would cost N^3 to get.
- at a varying speed, where the trailing wheels' offsets in scans and the response itself
  change along the record and no one table fits it, the per-wheel model ``G ~ sum_j H_j P_j``:
  ``wheel_reads()`` (where each wheel reads the unknowns at every scan, exactly as the run
  does), ``wheel_tables()`` (each wheel's response to an elevation under it alone, by speed
  and place between sleepers), ``wheel_terms()`` and ``wheel_columns()`` (the model's terms
  and its columns cut short, for :class:`~.approximations.WheelModel` and the weight's search).

Rows of the data are laid out channel by channel: ``(n_channels, n_data_scans)``.

A gyro's channel (a pitch rate, :data:`railmc.model.vehicle.RATE_CHANNELS`) is its pitch
acceleration's run integrated in time from the run's start at rest
(:func:`railmc.model.vehicle.rate_from_rest`, the integrator's own velocity): every run
here records the acceleration's column and integrates it, and the adjoint run is given the
rate's weights through the operator's transpose (a reverse cumulative sum). So ``G x``,
``G^T y``, the dense G, the phase table, the stationary kernels and the per-wheel kernels
all hold the rate exactly as :func:`railmc.simulate` records it, and every least-squares
path (dense, conjugate gradients, the banded search, the stationary and per-wheel models of
the preconditioner and the posterior samples) takes it as it takes an acceleration.

The recording path's filter ``F`` (``time_filter``, :mod:`railmc.model.logger`: a logger's
anti-alias low-pass and the drift high-pass) is the same kind of operator on every channel,
composed after the rate: each run's channels are integrated (the rates), then filtered,
from the run's start at rest, and the adjoint run is given ``R^T F^T`` of its weights (the
filter run backward in time, then the rate's transpose). It is causal and time-invariant,
so the filtered kernels (phase table, stationary, per-wheel) are the kernels of the
filtered response, and every least-squares path takes it as it takes the rate.
"""
from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import scipy.linalg as sla

from ..model.coupled import VTIModel
from ..model.logger import causal_filter, causal_filter_adjoint
from ..model.vehicle import CHANNELS, RECORDED_DOFS, is_rate, rate_from_rest, rate_from_rest_adjoint

__all__ = ["RecordResponse", "channel_columns", "second_difference_band", "fra_prior_band", "KERNEL_PHASES",
           "SPEED_STEP", "STEADY_SPEED", "WheelTables"]

#: Phases between two sleepers at which the unit response is tabled (interpolated between).
KERNEL_PHASES = 16
#: Speeds (m/s) at most this far apart are tabled for the per-wheel model of a record at a varying speed
#: (:meth:`RecordResponse.wheel_tables`): 110-150 km/h in two. Measured on 600 m at 110-150 km/h, 5 m/s
#: (four speeds) saved one of three iterations and cost 40 % more time; on 80 m at 110-150 km/h the ML
#: weight moved by 0.1 % from 12 to 5 m/s, by 4 % to 2 m/s.
SPEED_STEP = 12.0
#: A record whose advance per scan changes by less than this fraction of its mean is at a steady speed.
STEADY_SPEED = 1e-6
#: Lags of the stationary kernel at most: by then the response has decayed to 1e-7 of its peak.
STATIONARY_LAGS = 6000


class WheelTables(NamedTuple):
    """The kernels of :meth:`RecordResponse.wheel_tables`."""

    speeds: np.ndarray  #: (M,) the speeds tabled (m/s), increasing
    short: np.ndarray  #: (M, 4, n_channels, n_phases, L_short) each wheel's kernel by speed and place
    long: np.ndarray  #: (4, n_channels, L_long) each wheel's kernel at the middle speed, places averaged


def channel_columns(channels) -> np.ndarray:
    """Columns of a run's recorded accelerations for the named dataset channels (a rate: its pitch acceleration's)."""
    out = []
    for name in channels:
        if name not in CHANNELS:
            raise ValueError(f"unknown channel {name!r}; the channels are {list(CHANNELS)}")
        out.append(RECORDED_DOFS.index(CHANNELS[name][0]))
    return np.asarray(out, dtype=np.int64)


@dataclass
class RecordResponse:
    """The affine map from a record's unknown elevations to its channels.

    Parameters
    ----------
    model : VTIModel
        The believed model, laid on the record's scans (linear contact).
    known : (n_scans,) array
        Elevations (m) at every scan; those outside ``first .. last`` are taken as known
        (the flat lead-in, or a known lead-out), those inside are the unknowns.
    first, last : int
        Scans of the first and last unknown elevation.
    data_last : int
        Last scan of the data (``>= last``); the data start at ``first``.
    channels : sequence of str
        Dataset names of the recorded channels (see :data:`railmc.model.vehicle.CHANNELS`).
    row_weight : (data_last - first + 1,) array, optional
        A weight of each datum, the same for every channel (default 1): a recording's first
        data, where the believed start is wrong by far more than the noise, are brought in
        gradually. :meth:`weigh` applies the same weights to the measurement.
    time_filter : (n_sections, 6) array, optional
        The recording path's filter ``F`` in second-order sections
        (:func:`railmc.model.logger.model_filter`), applied to every channel after its rate,
        causally from each run's start; None (the default): none.
    drift_filter : (n_sections, 6) array, optional
        The drift high-pass ``D`` (:func:`railmc.model.logger.drift_sos`), applied to the data
        and the model alike (:meth:`weigh`, :meth:`offset`, :meth:`matvec`): the rows
        without data set to 0, every channel's level (its mean over its first ``drift_level``
        rows with data) taken out, then the high-pass from the first data row at rest. So
        a constant bias leaves the data exactly, and data and model see the same operator
        from the same start. The approximations' kernels take the high-pass alone (the
        level and the start are a rank-one and a start correction they leave out).
    """

    model: VTIModel
    known: np.ndarray
    first: int
    last: int
    data_last: int
    channels: tuple
    row_weight: np.ndarray | None = None
    time_filter: np.ndarray | None = None
    drift_filter: np.ndarray | None = None
    drift_level: int = 1

    def __post_init__(self):
        if not (0 < self.first <= self.last <= self.data_last < self.model.layout.n_scans):
            raise ValueError(f"unknown scans {self.first}..{self.last} and data up to {self.data_last} do not fit "
                             f"the record's {self.model.layout.n_scans} scans")
        self.columns = channel_columns(self.channels)
        self.channels = tuple(self.channels)
        #: which channels are rates, integrated from each run's start at rest (:meth:`_rates`)
        self.rates = np.array([is_rate(c) for c in self.channels], dtype=bool)
        self.start = self.first - 1  # the linear runs start from rest here: nothing moves before
        self.n_steps = self.data_last - self.start
        self.n_unknowns = self.last - self.first + 1
        self.table_start = 0
        if self.row_weight is not None:
            self.row_weight = np.asarray(self.row_weight, dtype=float)
            if self.row_weight.shape != (self.n_steps,):
                raise ValueError(f"row_weight must have one weight per datum ({self.n_steps}), got "
                                 f"{self.row_weight.shape}")
            if np.all(self.row_weight == 1.0):
                self.row_weight = None
            else:  # the kernels are tabled where the data have their full weight
                full = np.flatnonzero(self.row_weight >= 1.0)
                self.table_start = int(full[0]) if full.size else 0

    @property
    def observed(self) -> np.ndarray:
        """Whether each data scan holds data: its row weight is not 0 (an open start's steps before the first
        sample have none)."""
        if self.row_weight is None:
            return np.ones(self.n_steps, dtype=bool)
        return self.row_weight > 0.0

    @property
    def n_observed(self) -> int:
        """The data scans that hold data (:attr:`observed`)."""
        return self.n_steps if self.row_weight is None else int(np.count_nonzero(self.row_weight > 0.0))

    def weigh(self, data: np.ndarray) -> np.ndarray:
        """The measurement's data (n_channels, n_data) through the drift high-pass and weighted row by row, as the
        response is."""
        return self._weighted(self._drift(np.asarray(data, dtype=float), axis=-1))

    def _level_rows(self) -> np.ndarray:
        """The data rows whose mean is each channel's level (:attr:`drift_filter`): the first ``drift_level`` with
        data."""
        return np.flatnonzero(self.observed)[:max(1, int(self.drift_level))]

    def _drift(self, values: np.ndarray, axis: int) -> np.ndarray:
        """``D`` of the data rows (``n_steps`` along ``axis``): masked, less their level, high-passed from rest."""
        if self.drift_filter is None:
            return values
        v = np.moveaxis(np.asarray(values, dtype=float), axis, -1)
        level = v[..., self._level_rows()].mean(axis=-1, keepdims=True)
        v = (v - level) * self.observed
        return np.moveaxis(causal_filter(self.drift_filter, v, axis=-1), -1, axis)

    def _drift_adjoint(self, weights: np.ndarray, axis: int) -> np.ndarray:
        """The transpose of :meth:`_drift`."""
        if self.drift_filter is None:
            return weights
        u = np.moveaxis(causal_filter_adjoint(self.drift_filter, weights, axis=axis), axis, -1) * self.observed
        rows = self._level_rows()
        u[..., rows] -= u.sum(axis=-1, keepdims=True) / rows.size
        return np.moveaxis(u, -1, axis)

    def _kernel_drift(self, acc: np.ndarray) -> np.ndarray:
        """A unit response's run (..., n_steps, n_channels) through the drift high-pass alone (the kernels)."""
        return causal_filter(self.drift_filter, acc, axis=-2)

    def _weighted(self, out: np.ndarray) -> np.ndarray:
        return out if self.row_weight is None else out * self.row_weight

    def _rates(self, acc: np.ndarray) -> np.ndarray:
        """A run's recorded columns (..., n_steps, n_channels), from its start at rest, as the channels: the rates'
        integrated, then every channel through the recording path's filter (``time_filter``)."""
        if self.rates.any():
            acc = np.array(acc, dtype=float)
            acc[..., self.rates] = rate_from_rest(acc[..., self.rates], self.model.sim.dt, axis=-2)
        return causal_filter(self.time_filter, acc, axis=-2)

    def _rates_adjoint(self, weights: np.ndarray) -> np.ndarray:
        """Weights (..., n_steps, n_channels) on the channels as weights on the run's accelerations (the transpose of
        :meth:`_rates`: the filter's, then the rates')."""
        weights = causal_filter_adjoint(self.time_filter, weights, axis=-2)
        if not self.rates.any():
            return weights
        weights = np.array(weights, dtype=float)
        weights[..., self.rates] = rate_from_rest_adjoint(weights[..., self.rates], self.model.sim.dt, axis=-2)
        return weights

    @property
    def shape(self) -> tuple[int, int]:
        """(number of data, number of unknowns)."""
        return len(self.columns) * self.n_steps, self.n_unknowns

    @property
    def _n_grid(self) -> int:
        lay = self.model.layout
        if lay.varies:  # the wheels may read a grid point or two past the last scan's
            return max(self.n_steps + 2, lay.n_grid - self.start)
        return self.n_steps + 2

    def _grid(self, x: np.ndarray) -> np.ndarray:
        """Elevation grids from scan ``start`` (one row per column of x) holding x at the unknowns."""
        x = np.atleast_2d(x)
        grid = np.zeros((x.shape[0], self._n_grid))
        grid[:, 1:1 + self.n_unknowns] = x
        return grid

    def offset(self) -> np.ndarray:
        """``a0`` (n_channels, n_data): the channels with every unknown elevation at 0."""
        model = self.model
        elev = np.array(self.known, dtype=float)
        elev[self.first:self.last + 1] = 0.0
        u0 = model.static_state(elev)
        U = u0[None].copy()
        D = model.compression(u0, elev, 0)[None].copy()
        n_grid = self.start + self._n_grid  # from scan 0
        if elev.size < n_grid:
            elev = np.concatenate([elev, np.zeros(n_grid - elev.size)])
        acc, _ = model.run(U, np.zeros_like(U), np.zeros_like(U), D, elev[None, :n_grid], 0, self.data_last,
                           record=self.columns)
        return self._weighted(self._drift(self._rates(acc[0])[self.first - 1:], axis=0).T.copy())

    def matvec(self, x: np.ndarray) -> np.ndarray:
        """``G x`` (n_channels, n_data) for unknowns x (N,); (n_cand, n_channels, n_data) for x (n_cand, N)."""
        acc = self.model.linear_response(self._grid(x), self.start, self.n_steps, grid_offset=self.start,
                                         record=self.columns)
        out = self._weighted(np.transpose(self._drift(self._rates(acc), axis=-2), (0, 2, 1)))
        return out[0] if np.ndim(x) == 1 else out

    def rmatvec(self, y: np.ndarray) -> np.ndarray:
        """``G^T y`` (N,) for data weights y (n_channels, n_data); (n_cand, N) for y (n_cand, n_channels, n_data)."""
        y = self._weighted(np.asarray(y, dtype=float))
        weights = self._drift_adjoint(np.swapaxes(y, -1, -2) if y.ndim == 3 else y.T[None], axis=-2)
        weights = np.ascontiguousarray(self._rates_adjoint(weights))
        grad = self.model.adjoint_response(weights, self.start, self.n_steps, self.start, self._n_grid,
                                           record=self.columns)
        out = grad[:, 1:1 + self.n_unknowns]
        return out if y.ndim == 3 else out[0]

    def dense(self, batch: int = 256) -> np.ndarray:
        """G itself, (n_channels * n_data, N) channel by channel: one unit response per unknown.

        Built once per response (one run per ``batch`` unknowns) and kept, read-only, while the
        response's rows, channels and weights stay as they were: least squares' later passes
        and solves of the same record read the same matrix.
        """
        key = (self.first, self.last, self.data_last, self.channels,
               None if self.row_weight is None else self.row_weight.tobytes())
        kept = getattr(self, "_dense_matrix", None)
        if kept is not None and kept[0] == key:
            return kept[1]
        G = np.empty(self.shape)
        for k0 in range(0, self.n_unknowns, batch):
            k1 = min(self.n_unknowns, k0 + batch)
            unit = np.zeros((k1 - k0, self.n_unknowns))
            unit[np.arange(k1 - k0), np.arange(k0, k1)] = 1.0
            G[:, k0:k1] = self.matvec(unit).reshape(k1 - k0, -1).T
        G.flags.writeable = False
        self._dense_matrix = (key, G)
        return G

    def phases(self) -> np.ndarray:
        """Each unknown's place between two sleepers, as a fraction of the sleeper spacing."""
        lay = self.model.layout
        if lay.varies:
            x = lay.grid_x[self.first:self.last + 1] + lay.lead_in
        else:
            x = lay.x0_track + np.arange(self.first, self.last + 1) * lay.dx
        return np.mod(x / lay.element_length, 1.0)

    def stationary_kernels(self, length: int = STATIONARY_LAGS, n_phases: int = 4, pool_start: int = 0) -> np.ndarray:
        """The response of each channel to one unit elevation, averaged over its place between sleepers.

        Over ``length`` lags, or as many as the record has: (n_channels, L). Its long lags are
        the car's slow modes, the same wherever the elevation lies.
        """
        table, _, _ = self.phase_table(length, n_phases, pool_start=pool_start)
        return table.mean(axis=1)

    def phase_table(self, length: int, n_phases: int = KERNEL_PHASES, pool: int = 64, pool_start: int = 0):
        """Unit responses tabled by phase, and where each unknown falls in the table.

        For each of ``n_phases`` phases ``b / n_phases`` the unknown among the ``pool`` from
        ``pool_start`` (or from the first datum of full weight, if later) whose phase is
        nearest is given a unit elevation; its response over ``length`` lags
        (from the scan the elevation is met on; past the data where the record goes on) is
        the kernel of that phase.

        Returns
        -------
        table : (n_channels, n_phases, length) array
        lo : (N,) int array
            Each unknown's lower table entry.
        w : (N,) array
            The weight of the next entry (periodic) in its kernel.
        """
        phases = self.phases()
        offset = min(max(self.table_start, int(pool_start)), max(0, self.n_unknowns - pool))
        pool = max(1, min(pool, self.n_unknowns - offset))
        room = self.model.layout.n_scans - 1 - self.start - offset  # steps the record allows from the pool
        length = max(1, min(length, room - pool + 1))
        centres = np.arange(n_phases) / n_phases
        gap = np.abs(phases[offset:offset + pool, None] - centres[None, :])
        chosen = offset + np.argmin(np.minimum(gap, 1.0 - gap), axis=0)
        n_steps = int(chosen.max()) + length
        grid = np.zeros((n_phases, max(n_steps + 2, self._n_grid)))
        grid[np.arange(n_phases), 1 + chosen] = 1.0
        acc = self._kernel_drift(self._rates(self.model.linear_response(grid, self.start, n_steps,
                                                                        grid_offset=self.start, record=self.columns)))
        table = np.stack([acc[b][chosen[b]:chosen[b] + length].T for b in range(n_phases)],
                         axis=1)
        position = phases * n_phases
        lo = np.floor(position).astype(np.int64) % n_phases
        return np.ascontiguousarray(table), lo, position - np.floor(position)


    # -- the per-wheel model of a record at a varying speed --
    def wheel_reads(self):
        """Where each wheel reads the unknowns at every scan from ``start`` to ``data_last``: the matrices P_j.

        The run gives each wheel the profile linearly between grid points (the kernel's
        reading, :meth:`RunLayout.wheel_grid_table`): row ``i`` (scan ``start + i``) of
        ``P_j`` holds the weights of the two unknowns around wheel j's grid point there
        (none for the known elevations). Returns a list of four sparse
        ``(n_steps + 1, n_unknowns)`` matrices. One scan per step only (``sim.substeps = 1``).
        """
        import scipy.sparse as sparse

        lay = self.model.layout
        if self.model.sim.substeps != 1:
            raise ValueError("the per-wheel model reads the wheels at the scans: it needs "
                             "SimulationParams.substeps = 1")
        table = lay.wheel_grid_table(1)[self.start:self.data_last + 1]  # (n_steps + 1, 4) grid points
        rows = np.arange(table.shape[0])
        out = []
        for j in range(4):
            g = table[:, j] - self.first  # in unknowns
            lo = np.floor(g)
            frac = g - lo
            lo = lo.astype(np.int64)
            r = np.concatenate([rows, rows])
            c = np.concatenate([lo, lo + 1])
            w = np.concatenate([1.0 - frac, frac])
            keep = (c >= 0) & (c < self.n_unknowns) & (w != 0.0)
            out.append(sparse.csr_matrix((w[keep], (r[keep], c[keep])), shape=(table.shape[0], self.n_unknowns)))
        return out

    def wheel_kernels(self, length: int, n_phases: int = 4, pool: int = 64, pool_start: int = 0,
                      speed: float | None = None) -> np.ndarray:
        """Each wheel's response to a unit elevation under it alone, at one scan, tabled by its place between sleepers.

        The run of the believed model with wheel j alone reading a profile that holds one
        unit at one scan (the others read level track): the response, lag by lag from that
        scan, of the recorded channels to the elevation under wheel j there. With linear
        contact a record's G is ``sum_j H_j P_j`` (:meth:`wheel_reads`), H_j lower
        triangular and, but for where the wheels stand among the sleepers and for the
        speed, Toeplitz: its column is this kernel. Wheel j's kernel of phase ``b / n_phases``
        starts at the scan of the ``pool`` from ``pool_start`` (or from the first datum of
        full weight) where the wheel's place between sleepers is nearest. All four wheels in
        one run: wheel j reads its own stretch of the profile grid.

        ``speed`` (m/s): the kernels of the same track and car at that constant speed (the
        record's layout moved uniformly from its first scan), not at the record's own motion.

        Returns
        -------
        (4, n_channels, n_phases, L) array, L = ``length`` or as many lags as the record allows.
        """
        lay = self.model.layout
        offset = min(max(self.table_start, int(pool_start)), max(0, self.n_unknowns - pool))
        pool = max(1, min(pool, self.n_unknowns - offset))
        model = self.model
        if speed is None:
            room = lay.n_scans - 1 - self.start - offset  # steps the record allows from the pool
            length = max(1, min(length, room - pool + 1))
        else:
            model = self._constant_speed_model(float(speed), offset + pool + length + 2)
            lay = model.layout
        s0 = self.first + offset + np.arange(pool)  # candidate scans of the impulse (>= start + 1)
        lead = lay.scan_x[s0] + lay.lead_in
        centres = np.arange(n_phases) / n_phases
        n_steps = int(s0[-1] - self.start) - 1 + length
        stretch = n_steps + 2  # each wheel's stretch of the grid
        chosen = np.empty((4, n_phases), dtype=np.int64)
        for j, off in enumerate(lay.wheel_offsets):
            phase = np.mod((lead - off) / lay.element_length, 1.0)
            gap = np.abs(phase[:, None] - centres[None, :])
            chosen[j] = s0[np.argmin(np.minimum(gap, 1.0 - gap), axis=0)]
        grid = np.zeros((4 * n_phases, 4 * stretch))
        for j in range(4):
            for b in range(n_phases):
                grid[j * n_phases + b, j * stretch + chosen[j, b] - self.start] = 1.0
        acc = self._kernel_drift(self._rates(model.isolated_wheel_response(grid, self.start, n_steps, stretch,
                                                                           record=self.columns)))
        out = np.empty((4, len(self.columns), n_phases, length))
        for j in range(4):
            for b in range(n_phases):
                a0 = chosen[j, b] - self.start - 1  # acc[i] is scan start + 1 + i
                out[j, :, b] = acc[j * n_phases + b, a0:a0 + length].T
        return out

    def speed_varies(self) -> bool:
        """Whether the leading wheel's advance per scan changes along the record (by more than :data:`STEADY_SPEED`)."""
        lay = self.model.layout
        if not lay.varies:
            return False
        advance = np.diff(lay.scan_x[self.start:self.data_last + 1])
        return bool(advance.size > 1 and np.ptp(advance) > STEADY_SPEED * float(np.mean(advance)))

    def scan_speeds(self) -> np.ndarray:
        """The leading wheel's speed (m/s) at every scan from ``start`` to ``data_last`` (central differences)."""
        lay, dt = self.model.layout, self.model.sim.dt
        x = lay.scan_x[self.start:self.data_last + 1]
        return np.gradient(x, dt) if x.size > 1 else np.full(x.size, self.model.sim.speed)

    def wheel_tables(self, short_length: int, n_phases: int, long_length: int = STATIONARY_LAGS,
                     speed_step: float = SPEED_STEP, long_phases: int = 1) -> WheelTables:
        """The per-wheel kernels a record at a varying speed is modelled by (:meth:`wheel_kernels`).

        At speeds ``speed_step`` m/s apart at most over the record's range (at least two, its
        lowest and highest), ``short_length`` lags at ``n_phases`` places between sleepers,
        where the response depends on the speed (the wheel on a rail still ringing from the
        elevation: at 10-100 lags, 20 % of the kernel's norm changes between 110 and 150 km/h);
        and at the middle of the range, ``long_length`` lags averaged over ``long_phases``
        places, the car's slow modes, the same at every speed (1e-4 beyond 300 lags).
        Lags past the record's end are left out (they never count).
        """
        long_length = max(1, min(int(long_length), self.n_steps + 1))
        short_length = max(1, min(int(short_length), long_length))
        v = self.scan_speeds()
        lo, hi = float(v.min()), float(v.max())
        n_speeds = max(2, int(math.ceil((hi - lo) / speed_step)) + 1)
        speeds = np.linspace(lo, hi, n_speeds)
        short = np.stack([self.wheel_kernels(short_length, n_phases, speed=s) for s in speeds])
        middle = self.wheel_kernels(long_length, long_phases, speed=0.5 * (lo + hi)).mean(axis=2)
        return WheelTables(speeds, short, middle)

    def wheel_terms(self, tables: WheelTables, phases: bool = False) -> tuple[np.ndarray, list]:
        """The per-wheel model of G at the record's own speeds: ``G ~ sum_q H_q P_q``.

        Each term q is one wheel at one of the speeds tabled (and with ``phases`` one of its
        places between sleepers): its kernel is the table's (without ``phases`` averaged
        over the places, and continued by the long kernel past the short one's lags), and
        its read ``P_q`` is the wheel's :meth:`wheel_reads` weighted, scan by scan, by the
        linear interpolation between the tabled speeds at the scan's speed (and between the
        tabled places at the wheel's place there, periodic). Its output at data row t is
        ``sum_i kernel[t + 1 - i] (P_q x)[i]``.

        Returns
        -------
        kernels : (n_terms, n_channels, L) array
        reads : list of n_terms sparse (n_steps + 1, n_unknowns) matrices
        """
        import scipy.sparse as sparse

        speeds, short, long = tables
        n_phases, n_short = short.shape[3], short.shape[4]
        by_speed = self._interpolation(self.scan_speeds(), speeds, periodic=False)
        reads = self.wheel_reads()
        lay = self.model.layout
        x = lay.scan_x[self.start:self.data_last + 1] + lay.lead_in
        kernels, out = [], []
        for m in range(speeds.size):
            for j in range(4):
                base = sparse.diags(by_speed[m]) @ reads[j]
                if not phases:
                    kernel = long[j].copy()
                    kernel[:, :n_short] = short[m, j].mean(axis=1)
                    kernels.append(kernel)
                    out.append(base.tocsr())
                    continue
                phase = np.mod((x - lay.wheel_offsets[j]) / lay.element_length, 1.0) * n_phases
                by_phase = self._interpolation(phase, np.arange(n_phases + 1.0), periodic=True)
                for b in range(n_phases):
                    kernels.append(short[m, j, :, b])
                    out.append((sparse.diags(by_phase[b]) @ base).tocsr())
        return np.ascontiguousarray(np.stack(kernels)), out

    @staticmethod
    def _interpolation(values: np.ndarray, nodes: np.ndarray, periodic: bool) -> np.ndarray:
        """Weights (n_nodes, n_values) of linear interpolation at ``values`` between ``nodes`` (periodic: the last
        node is the first again)."""
        n_out = nodes.size - 1 if periodic else nodes.size
        position = np.clip(np.interp(values, nodes, np.arange(nodes.size, dtype=float)), 0, nodes.size - 1)
        lo = np.minimum(np.floor(position).astype(np.int64), nodes.size - 2)
        w = position - lo
        out = np.zeros((n_out, values.size))
        cols = np.arange(values.size)
        np.add.at(out, (lo % n_out, cols), 1.0 - w)
        np.add.at(out, ((lo + 1) % n_out, cols), w)
        return out

    def wheel_columns(self, tables: WheelTables):
        """The per-wheel model's columns cut to the short table's lags from each unknown's scan, as a phase table.

        ``(columns (n_channels, N, L), arange(N), zeros(N))``: the form of
        :meth:`phase_table` with one "phase" per unknown, for
        :func:`railmc.kernels.normal.phase_normal_band` and the weight's search problem.
        """
        from ..kernels.normal import term_columns

        kernels, reads = self.wheel_terms(tables, phases=True)
        rows, cols, terms, weights = [], [], [], []
        for q, P in enumerate(reads):
            coo = P.tocoo()
            rows.append(coo.row)
            cols.append(coo.col)
            terms.append(np.full(coo.nnz, q, dtype=np.int64))
            weights.append(coo.data)
        columns = term_columns(kernels, np.concatenate(terms), np.concatenate(rows).astype(np.int64),
                               np.concatenate(cols).astype(np.int64), np.concatenate(weights), self.n_unknowns,
                               int(kernels.shape[-1]))
        n = self.n_unknowns
        return columns, np.arange(n, dtype=np.int64), np.zeros(n)

    def _constant_speed_model(self, speed: float, n_steps: int) -> VTIModel:
        """The believed model on the record's track, moving at ``speed`` (m/s) from its first scan for ``n_steps``."""
        model = self.model
        lay = model.layout
        dx = speed * model.sim.dt
        n_scans = self.start + n_steps + 1
        room = (lay.n_full_elements * lay.element_length - lay.lead_in - lay.first_x) / dx
        if n_scans > room:  # the record's track is too short: make it longer at its far end
            extra = int(math.ceil((n_scans - room) * dx / lay.element_length)) + 1
            lay = dataclasses.replace(lay, n_full_elements=lay.n_full_elements + extra,
                                      profile_length=lay.profile_length + extra * lay.element_length)
            if not lay.windowed:
                lay = dataclasses.replace(lay, n_elements=lay.n_full_elements,
                                          window_ahead=float(lay.n_full_elements * lay.element_length))
        lay = dataclasses.replace(lay, dx=dx, lead_x=None, grid=None).with_grid(lay.first_x, int(n_scans))
        return VTIModel(lay, model.vehicle, model.track, model.contact, model.sim)


def _difference_gram(n: int, weights, anchored: bool, anchored_end: bool = False) -> np.ndarray:
    """``D^T D`` (upper banded, (3, n)) of the difference whose rows are ``sum_a weights[a] x[s + a]``.

    ``anchored`` keeps the rows that reach back into known zero elevations before the first
    unknown (a known flat lead-in), ``anchored_end`` those reaching on into known zeros after
    the last; otherwise only the rows wholly on the unknowns are kept.
    """
    order = len(weights) - 1
    band = np.zeros((3, n))
    starts = range(-order if anchored else 0, n if anchored_end else n - order)
    for first in starts:
        for a in range(order + 1):
            for b in range(a, order + 1):
                i, j = first + a, first + b
                if 0 <= i < n and 0 <= j < n:
                    band[2 + i - j, j] += weights[a] * weights[b]
    return band


def second_difference_band(n: int, anchored: bool, end: str = "open") -> np.ndarray:
    """``D^T D`` of the second differences of n unknowns in upper banded storage (3, n).

    The integrated random walk of the model specification (section 10). ``anchored`` adds
    the two differences that reach back into known zero elevations before the first unknown
    (a known flat lead-in), which ties the level and slope at the start; ``end = "known"``
    those reaching into a known flat track after the last.
    """
    return _difference_gram(n, (1.0, -2.0, 1.0), anchored, end == "known")


def _fra_rows(dx: float, corner: float, length: float):
    """The FRA-shaped prior's rows: (difference weights, scale) of each of its three terms."""
    omega_l = 2.0 * math.pi / length
    return (((1.0, -2.0, 1.0), 1.0), ((-1.0, 1.0), (corner**2 + omega_l**2) * dx**2),
            ((1.0,), (corner * omega_l) ** 2 * dx**4))


def _rows_gram(n: int, rows, anchored: bool, anchored_end: bool = False) -> np.ndarray:
    band = np.zeros((3, n))
    for w, scale in rows:
        band += scale * _difference_gram(n, w, anchored, anchored_end)
    return band


@functools.lru_cache(maxsize=16)
def _open_end_correction(dx: float, corner: float, length: float) -> np.ndarray:
    """What the marginal of the stationary prior adds to the precision of the last two unknowns (2, 2).

    The track beyond the last unknown is integrated out: over the last two unknowns and a
    stretch of eight correlation lengths beyond, ``Q_SS - Q_SO Q_OO^-1 Q_OS`` less the rows
    that lie wholly on the two unknowns (those the cut-off precision already holds).
    """
    rows = _fra_rows(dx, corner, length)
    outside = int(math.ceil(8.0 * length / dx))
    small = _rows_gram(2 + outside, rows, False)
    # the 2 x 2 block of the two unknowns and their coupling to the first outside nodes
    block = np.array([[small[2, 0], small[1, 1]], [small[1, 1], small[2, 1]]])
    coupling = np.zeros((outside, 2))  # Q_OS: outside node o (index 2 + o) with unknown i
    for i in range(2):
        for o in range(2):
            k = (2 + o) - i
            if k <= 2:
                coupling[o, i] = small[2 - k, 2 + o]
    solved = sla.solveh_banded(small[:, 2:], coupling)
    own = _rows_gram(2, rows, False)
    own_block = np.array([[own[2, 0], own[1, 1]], [own[1, 1], own[2, 1]]])
    return block - own_block - coupling.T @ solved


def fra_prior_band(n: int, anchored: bool, dx: float, corner: float, length: float, end: str = "open") -> np.ndarray:
    """The precision of a prior shaped like the FRA PSD, held flat at waves longer than ``length``.

    The FRA PSD falls as ``1 / (Omega^2 (Omega^2 + Omega_c^2))``: as a random walk of the
    elevation at long waves, as an integrated one at short. Its precision, made finite below
    ``Omega_L = 2 pi / length`` (m), is ``(Omega^2 + Omega_L^2)(Omega^2 + Omega_c^2)``, i.e.
    the quadratic form ``|r''|^2 + (Omega_c^2 + Omega_L^2) |r'|^2 + Omega_c^2 Omega_L^2 |r|^2``,
    discretised on the scans (``dx`` m apart) and scaled by ``dx^4``: second differences,
    first differences and the elevations themselves. Upper banded storage (3, n).

    The process is stationary, so at an ``"open"`` end the unknowns get its marginal: the
    track beyond is integrated out (a Schur complement over a long stretch of it) rather
    than cut off, which would leave the last elevations free and their error reaching far
    back along the record through the long waves. A ``"known"`` end (known flat track after
    the last unknown) keeps the rows that reach into it, as ``anchored`` does at the start.
    """
    band = _rows_gram(n, _fra_rows(dx, corner, length), anchored, end == "known")
    if not anchored and n >= 2:  # an open start: the track before it integrated out, as at an open end
        c = _open_end_correction(float(dx), float(corner), float(length))
        band[2, 0] += c[1, 1]
        band[2, 1] += c[0, 0]
        band[1, 1] += c[0, 1]
    if end == "open" and n >= 2:
        c = _open_end_correction(float(dx), float(corner), float(length))
        band[2, n - 2] += c[0, 0]
        band[2, n - 1] += c[1, 1]
        band[1, n - 1] += c[0, 1]
    return band
