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

Rows of the data are laid out channel by channel: ``(n_channels, n_data_scans)``.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ..model.coupled import VTIModel
from ..model.vehicle import CHANNELS, RECORDED_DOFS

__all__ = ["RecordResponse", "channel_columns", "second_difference_band", "fra_prior_band", "KERNEL_PHASES"]

#: Phases between two sleepers at which the unit response is tabled (interpolated between).
KERNEL_PHASES = 16
#: Lags of the stationary kernel at most: by then the response has decayed to 1e-7 of its peak.
STATIONARY_LAGS = 6000


def channel_columns(channels) -> np.ndarray:
    """Columns of a run's recorded accelerations for the named dataset channels."""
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
    """

    model: VTIModel
    known: np.ndarray
    first: int
    last: int
    data_last: int
    channels: tuple
    row_weight: np.ndarray | None = None

    def __post_init__(self):
        if not (0 < self.first <= self.last <= self.data_last < self.model.layout.n_scans):
            raise ValueError(f"unknown scans {self.first}..{self.last} and data up to {self.data_last} do not fit "
                             f"the record's {self.model.layout.n_scans} scans")
        self.columns = channel_columns(self.channels)
        self.channels = tuple(self.channels)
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

    def weigh(self, data: np.ndarray) -> np.ndarray:
        """The measurement's data (n_channels, n_data) weighted row by row as the response is."""
        return self._weighted(np.asarray(data, dtype=float))

    def _weighted(self, out: np.ndarray) -> np.ndarray:
        return out if self.row_weight is None else out * self.row_weight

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
        acc, _ = model.run(U, np.zeros_like(U), np.zeros_like(U), D, elev[None, :n_grid], 0, self.data_last)
        return self._weighted(acc[0][self.first - 1:][:, self.columns].T.copy())

    def matvec(self, x: np.ndarray) -> np.ndarray:
        """``G x`` (n_channels, n_data) for unknowns x (N,); (n_cand, n_channels, n_data) for x (n_cand, N)."""
        acc = self.model.linear_response(self._grid(x), self.start, self.n_steps, grid_offset=self.start)
        out = self._weighted(np.transpose(acc[:, :, self.columns], (0, 2, 1)))
        return out[0] if np.ndim(x) == 1 else out

    def rmatvec(self, y: np.ndarray) -> np.ndarray:
        """``G^T y`` (N,) for data weights y (n_channels, n_data)."""
        weights = np.zeros((1, self.n_steps, len(RECORDED_DOFS)))
        weights[0][:, self.columns] = self._weighted(np.asarray(y, dtype=float)).T
        grad = self.model.adjoint_response(weights, self.start, self.n_steps, self.start, self._n_grid)
        return grad[0, 1:1 + self.n_unknowns]

    def dense(self, batch: int = 256) -> np.ndarray:
        """G itself, (n_channels * n_data, N) channel by channel: one unit response per unknown."""
        G = np.empty(self.shape)
        for k0 in range(0, self.n_unknowns, batch):
            k1 = min(self.n_unknowns, k0 + batch)
            unit = np.zeros((k1 - k0, self.n_unknowns))
            unit[np.arange(k1 - k0), np.arange(k0, k1)] = 1.0
            G[:, k0:k1] = self.matvec(unit).reshape(k1 - k0, -1).T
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
        acc = self.model.linear_response(grid, self.start, n_steps, grid_offset=self.start)
        table = np.stack([acc[b][chosen[b]:chosen[b] + length][:, self.columns].T for b in range(n_phases)],
                         axis=1)
        position = phases * n_phases
        lo = np.floor(position).astype(np.int64) % n_phases
        return np.ascontiguousarray(table), lo, position - np.floor(position)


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
