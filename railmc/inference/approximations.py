"""Approximations of a record's normal matrix that least squares leans on (the estimate itself is exact).

``N = G^T W^2 G + lam Q`` (:mod:`.least_squares`) costs two simulations a product and N^3 to
factor; two approximations of ``G^T W^2 G`` stand in for it where an exact one is not needed:

- :class:`SearchProblem`: the banded one of :mod:`railmc.kernels.normal`, each elevation's
  response tabled by its place between two sleepers and cut after ``kernel_length`` lags.
  Exact to about 3e-4 entry by entry, it gives what the weight's criteria need, the
  determinant, the trace and the residual, by one banded factorisation per weight. Cut
  short it misreads the longest waves, which few of a short record's modes are.
- :class:`StationaryModel`: the response to one elevation, averaged over the sleeper
  positions, over the whole record's length of lags, as a Toeplitz matrix applied by FFT.
  It reads the long waves to about 1e-3 (where the response is the car's slow modes,
  the same wherever an elevation lies) and the short to about 2e-4. Solved by conjugate
  gradients preconditioned by its circulant twin (no simulation at all), it preconditions
  the exact solve and draws the samples whose spread gives the posterior variances.
- :class:`WheelModel`: at a varying speed, in the stationary model's place, the sum over the
  wheels of each one's response at the record's own speeds to the elevations where it
  stands at every scan (within 1 % of the exact response where one kernel misses 80 %),
  solved through its own band.

:class:`DenseProblem` holds the exact matrix of a short record (the oracle).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.fft as fft
import scipy.linalg as sla

from ..kernels.banded import band_cholesky_solve, banded_inverse_band
from ..kernels.normal import phase_matvec, phase_normal_band, phase_rmatvec
from .response import RecordResponse

__all__ = ["band_matvec", "upper_banded_t_matvec", "BandedFactor", "DenseFactor", "SearchProblem", "DenseProblem",
           "StationaryModel", "WheelModel", "SolveInfo", "batched_cg"]


def band_matvec(band: np.ndarray, x: np.ndarray) -> np.ndarray:
    """A symmetric matrix in upper banded storage times x (the last axis of x)."""
    u = band.shape[0] - 1
    out = band[u] * x
    for k in range(1, u + 1):
        d = band[u - k, k:]
        out[..., :-k] += d * x[..., k:]
        out[..., k:] += d * x[..., :-k]
    return out


def _dense_from_band(band: np.ndarray) -> np.ndarray:
    u, n = band.shape[0] - 1, band.shape[1]
    out = np.zeros((n, n))
    for k in range(u + 1):
        i = np.arange(n - k)
        out[i, i + k] = band[u - k, k:]
        out[i + k, i] = band[u - k, k:]
    return out


class BandedFactor:
    """``A + lam Q`` (upper banded) factored: solves, log-determinant, band of its inverse."""

    def __init__(self, A: np.ndarray, Q: np.ndarray, lam: float):
        band = A.copy()
        band[-3:] += lam * Q
        self.U = sla.cholesky_banded(band, lower=False, check_finite=False)
        self.logdet = 2.0 * float(np.sum(np.log(self.U[-1])))
        self._inverse = None

    def solve(self, rhs):
        return sla.cho_solve_banded((self.U, False), rhs, check_finite=False)

    def inverse_band(self):
        if self._inverse is None:
            self._inverse = banded_inverse_band(self.U)
        return self._inverse

    def diag_inverse(self):
        return self.inverse_band()[-1].copy()

    def trace_Q_inverse(self, Q):
        """tr(P^-1 Q) with Q symmetric of half bandwidth 2 (upper banded storage (3, N))."""
        Z = self.inverse_band()
        u = Z.shape[0] - 1
        total = float(np.sum(Z[u] * Q[2]))
        for k in (1, 2):
            total += 2.0 * float(np.sum(Z[u - k, k:] * Q[2 - k, k:]))
        return total


class DenseFactor:
    """``G^T W^2 G + lam Q`` exact and factored (the dense solver)."""

    def __init__(self, GtG: np.ndarray, Q: np.ndarray, lam: float):
        self.Qd = _dense_from_band(Q)
        self.c_and_l = sla.cho_factor(GtG + lam * self.Qd, lower=False, check_finite=False)
        self.logdet = 2.0 * float(np.sum(np.log(np.diag(self.c_and_l[0]))))
        self._inverse = None

    def solve(self, rhs):
        return sla.cho_solve(self.c_and_l, rhs, check_finite=False)

    def inverse(self):
        if self._inverse is None:
            self._inverse = self.solve(np.eye(self.c_and_l[0].shape[0]))
        return self._inverse

    def diag_inverse(self):
        return np.diag(self.inverse()).copy()

    def trace_Q_inverse(self, Q):
        return float(np.sum(self.inverse() * self.Qd))


class _Criteria:
    """The weight's criteria at one weight, given a factorisation and a fit of the problem searched."""

    # set by a subclass's __init__
    n: int
    n_data: int
    rank_Q: int
    Q: np.ndarray
    b: np.ndarray
    c: np.ndarray

    def factor(self, lam: float) -> BandedFactor | DenseFactor:
        """The factorisation of the normal matrix at weight ``lam``."""
        raise NotImplementedError

    def fitted(self, x: np.ndarray) -> np.ndarray:
        """The weighted fit ``W G x``, flattened."""
        raise NotImplementedError

    def evaluate(self, lam: float, trace: bool = True) -> dict:
        f = self.factor(lam)
        x = f.solve(self.c)
        # the residual itself, not |b|^2 - c.x, which cancels catastrophically when the fit is close
        rss = float(np.sum((self.b - self.fitted(x)) ** 2))
        penalty = float(x @ band_matvec(self.Q, x))
        s = rss + lam * penalty
        n = self.n_data
        ml = n * math.log(s / n) + f.logdet - self.rank_Q * math.log(lam)
        out = dict(lam=lam, rss=rss, penalty=penalty, s=s, ml=ml, factor=f, x=x)
        if trace:
            trace_h = self.n - lam * f.trace_Q_inverse(self.Q)
            # where the fit interpolates the data, n - tr(H) is round-off and GCV says nothing
            gcv = n * rss / (n - trace_h) ** 2 if n - trace_h > 1e-6 * n else math.inf
            out.update(trace_h=trace_h, gcv=gcv)
        return out


class SearchProblem(_Criteria):
    """The banded approximation of one weighted problem, to search the weight on.

    Parameters
    ----------
    table : (kernels, lo, w)
        :meth:`RecordResponse.phase_table`, its ``lo`` and ``w`` cut to the unknowns searched.
    residual : (n_channels, n_data) array
        ``b - a0`` of the data searched.
    weights : (n_channels,) array
    Q : (3, n) array
        The prior's precision (upper banded).
    rank_Q : int
    """

    def __init__(self, table, residual: np.ndarray, weights: np.ndarray, Q: np.ndarray, rank_Q: int):
        kernels, lo, w = table
        self.table = (kernels, lo, w)
        self.weights = np.asarray(weights, dtype=float)
        self.residual = np.ascontiguousarray(residual)
        self.n, self.n_data = lo.size, residual.size
        self.Q, self.rank_Q = Q, rank_Q
        self.b = (self.weights[:, None] * residual).ravel()
        self.A = phase_normal_band(kernels, lo, w, self.weights, residual.shape[1])
        self.c = phase_rmatvec(kernels, lo, w, self.weights, self.residual)
        self.scale = float(np.sum(self.A[-1])) / float(np.sum(Q[-1]))

    def factor(self, lam: float) -> BandedFactor:
        return BandedFactor(self.A, self.Q, lam)

    def fitted(self, x: np.ndarray) -> np.ndarray:
        """The weighted fit ``W G x`` of the approximate G, flattened."""
        return (self.weights[:, None] * phase_matvec(*self.table, x, self.residual.shape[1])).ravel()


class DenseProblem(_Criteria):
    """The exact problem of a short record, G built column by column (the oracle)."""

    def __init__(self, response: RecordResponse, residual: np.ndarray, weights: np.ndarray, Q: np.ndarray,
                 rank_Q: int):
        self.weights = np.asarray(weights, dtype=float)
        self.n = response.n_unknowns
        self.n_data = residual.shape[0] * response.n_observed  # the scans with data
        self.Q, self.rank_Q = Q, rank_Q
        G = response.dense().reshape(len(self.weights), -1, self.n) * self.weights[:, None, None]
        self.G = G.reshape(-1, self.n)
        self.GtG = self.G.T @ self.G
        self.b = (self.weights[:, None] * residual).ravel()
        self.c = self.G.T @ self.b
        self.scale = float(np.trace(self.GtG)) / float(np.sum(Q[-1]))

    def factor(self, lam: float) -> DenseFactor:
        return DenseFactor(self.GtG, self.Q, lam)

    def fitted(self, x: np.ndarray) -> np.ndarray:
        return self.G @ x


@dataclass(frozen=True)
class SolveInfo:
    """How far an iterative solve got: its iterations, its cap, its worst relative residual and its target."""

    iterations: int
    max_iterations: int
    relative_residual: float  #: the largest over the right sides, |r| / |rhs|
    tolerance: float

    @property
    def capped(self) -> bool:
        """Whether it stopped at its cap short of the target."""
        return self.iterations >= self.max_iterations and self.relative_residual > self.tolerance


def batched_cg(normal, precondition, rhs: np.ndarray, tolerance: float, max_iterations: int):
    """Preconditioned conjugate gradients for right sides ``rhs`` (batch, n) at once: ``(x, SolveInfo)``.

    ``normal`` and ``precondition`` act on rows (the batch); every row iterates until all of
    them are within ``tolerance`` of their right side's norm, or ``max_iterations``. The
    stationary model's solve and the joint model of repeated passes
    (:mod:`railmc.inference.passes`) both run it.
    """
    x = precondition(rhs)
    r = rhs - normal(x)
    z = precondition(r)
    p = z.copy()
    rz = np.sum(r * z, axis=-1)
    target = tolerance * np.linalg.norm(rhs, axis=-1)
    iterations = max_iterations
    for it in range(max_iterations):
        if np.all(np.linalg.norm(r, axis=-1) <= target):
            iterations = it
            break
        Ap = normal(p)
        alpha = rz / np.sum(p * Ap, axis=-1)
        x += alpha[:, None] * p
        r -= alpha[:, None] * Ap
        z = precondition(r)
        rz_new = np.sum(r * z, axis=-1)
        p = z + (rz_new / rz)[:, None] * p
        rz = rz_new
    norm = np.linalg.norm(rhs, axis=-1)
    relative = np.linalg.norm(r, axis=-1) / np.where(norm > 0, norm, 1.0)
    return x, SolveInfo(iterations, max_iterations, float(relative.max()), tolerance)


class StationaryModel:
    """``G_s^T W^2 G_s + lam Q`` with G_s Toeplitz: one long kernel per channel, applied by FFT.

    Parameters
    ----------
    kernels : (n_channels, L) array
        The response to one unit elevation (averaged over its place between sleepers), lag
        by lag from the scan it is met on.
    weights : (n_channels,) array
    n_unknowns, n_data : int
        The unknowns, and the data rows from the first unknown's scan (column k's rows end
        there: the record's end).
    Q : (3, n_unknowns) array
        The prior's precision (upper banded).
    row_weight : (n_data,) array, optional
        A weight of each data row, as the exact response has them (a recording's start).
    """

    def __init__(self, kernels: np.ndarray, weights: np.ndarray, n_unknowns: int, n_data: int, Q: np.ndarray,
                 dense_limit: int = 0, row_weight=None):
        self.n, self.n_data = int(n_unknowns), int(n_data)
        self.row_weight = None if row_weight is None or np.all(np.asarray(row_weight) == 1.0) else (
            np.asarray(row_weight, dtype=float))
        self.Q = Q
        g = np.asarray(weights, dtype=float)[:, None] * np.asarray(kernels, dtype=float)
        self.kernels = g
        self.dense_limit = int(dense_limit)
        self._dense = None
        # long enough that neither product wraps round: rows reach max(n, n_data) + L lags
        self.size = fft.next_fast_len(max(self.n, self.n_data) + g.shape[1] + 1, real=True)
        self.spectra = fft.rfft(g, self.size, axis=-1)  # (n_channels, size // 2 + 1)
        column = Q[:, Q.shape[1] // 2]  # an inside column of the banded prior: its symbol
        omega = 2.0 * math.pi * np.arange(self.size // 2 + 1) / self.size
        self.prior_symbol = column[2] + 2.0 * column[1] * np.cos(omega) + 2.0 * column[0] * np.cos(2.0 * omega)
        self.lam: float | None = None  # set_weight() sets it
        self.U = sla.cholesky_banded(Q, lower=False, check_finite=False)  # Q = U^T U, for the samples

    def set_weight(self, lam: float) -> None:
        self.lam = float(lam)
        self.symbol = np.sum(np.abs(self.spectra) ** 2, axis=0) + lam * self.prior_symbol
        self._dense = None
        self._start_block: tuple | None = None
        self._start_block_built = False
        if self.n <= self.dense_limit:
            # few enough unknowns that the matrix itself is cheaper than iterating on it
            normal = self._data_normal() + self.lam * _dense_from_band(self.Q)
            self._dense = sla.cho_factor(normal, lower=False, check_finite=False)

    def _data_normal(self) -> np.ndarray:
        """``G_s^T W^2 G_s`` as a dense (n, n) matrix (for the dense model)."""
        normal = np.zeros((self.n, self.n))
        for g in self.kernels:
            column = np.zeros(self.n_data)
            m = min(g.size, self.n_data)
            column[:m] = g[:m]
            G = sla.toeplitz(column, np.zeros(self.n))
            if self.row_weight is not None:
                G *= self.row_weight[:, None]
            normal += G.T @ G
        return normal

    @property
    def is_dense(self) -> bool:
        """Whether the model is held as a factored matrix (at most ``dense_limit`` unknowns)."""
        return self._dense is not None

    def variance(self) -> np.ndarray:
        """The diagonal of ``(G_s^T W^2 G_s + lam Q)^-1`` exactly (dense models only)."""
        if self._dense is None:
            raise ValueError("the exact variance needs the dense model (n_unknowns <= dense_limit)")
        inverse = sla.cho_solve(self._dense, np.eye(self.n), check_finite=False)
        return np.diag(inverse).copy()

    def forward(self, x: np.ndarray) -> np.ndarray:
        """``W G_s x``: (n_channels, n_data) for x (n,), or (..., n_channels, n_data) for a batch."""
        X = fft.rfft(x, self.size, axis=-1)[..., None, :]
        out = fft.irfft(self.spectra * X, self.size, axis=-1)[..., :self.n_data]
        return out if self.row_weight is None else out * self.row_weight

    def adjoint(self, y: np.ndarray) -> np.ndarray:
        """``G_s^T W y`` for y (..., n_channels, n_data)."""
        if self.row_weight is not None:
            y = y * self.row_weight
        Y = fft.rfft(y, self.size, axis=-1)
        return fft.irfft(np.sum(np.conj(self.spectra) * Y, axis=-2), self.size, axis=-1)[..., :self.n]

    def normal(self, x: np.ndarray) -> np.ndarray:
        return self.adjoint(self.forward(x)) + self._weight() * band_matvec(self.Q, x)

    def _weight(self) -> float:
        assert self.lam is not None, "set_weight() comes before the solves"
        return self.lam

    def _circulant_solve(self, r: np.ndarray) -> np.ndarray:
        return fft.irfft(fft.rfft(r, self.size, axis=-1) / self.symbol, self.size, axis=-1)[..., :self.n]

    #: The start block of :meth:`_build_start_block` reaches this much past the last row weighted below 1
    #: (as a share of the rows up to it): on 300 m at 150 km/h with an open start (413 rows of weight 0)
    #: its conjugate gradients took 13 iterations with none, 8 with 25 % and 7 with 70 % (75 with the
    #: circulant alone).
    start_block_margin = 0.25
    #: The most unknowns of the start block (factored as a dense matrix).
    start_block_limit = 3000

    def _corrects_start(self) -> bool:
        """Whether :meth:`solve` amends its circulant preconditioner at a start of rows weighted below 1."""
        return True

    def _build_start_block(self) -> tuple | None:
        """The exact normal matrix at the record's start, where its rows weigh less than 1 (or None).

        The circulant weighs every data row as 1. A recording's open start gives its first rows
        (the track before the first sample) weight 0: there the unknowns are held by the prior
        and the later rows alone, which the circulant does not know, and its conjugate gradients
        took 3 to 7 times the iterations of a start at rest. The first ``m`` unknowns (past the
        last such row by :attr:`start_block_margin`) are then solved exactly, before and after
        the circulant (a symmetric block Gauss-Seidel step, :meth:`_precondition`). Returns
        ``(m, columns, factor)``: the normal matrix's first m columns cut where they end (the
        kernel's length and the prior's band past m), and the Cholesky factor of their top block.
        """
        if self.row_weight is None or self._dense is not None or not self._corrects_start():
            return None
        rows = np.flatnonzero(self.row_weight != 1.0)
        if rows.size == 0:
            return None
        m = min(self.n, int(math.ceil((1.0 + self.start_block_margin) * (rows[-1] + 1))))
        if m > self.start_block_limit:
            return None
        reach = min(self.n, m + self.kernels.shape[1] + self.Q.shape[0])
        columns = self.normal(np.eye(m, self.n))[:, :reach].T  # (reach, m): N[:reach, :m]
        try:
            factor = sla.cho_factor(columns[:m], lower=False, check_finite=False)
        except np.linalg.LinAlgError:
            return None
        return m, columns, factor

    def _start_block_at_weight(self) -> tuple | None:
        """:meth:`_build_start_block` at the weight set, built at its first use."""
        if not self._start_block_built:
            self._start_block = self._build_start_block()
            self._start_block_built = True
        return self._start_block

    def _precondition(self, r: np.ndarray) -> np.ndarray:
        """The preconditioner of :meth:`solve` applied to r (one right side per row).

        The circulant's inverse ``A``; at a start of rows weighted below 1, with ``B`` the exact
        inverse of the start block (:meth:`_build_start_block`), the symmetric block Gauss-Seidel
        ``B + (I - B N) A (I - N B)``: symmetric positive definite, exact on the start block.
        """
        block = self._start_block_at_weight()
        if block is None:
            return self._circulant_solve(r)
        m, columns, factor = block
        r = np.atleast_2d(r)
        reach = columns.shape[0]
        z1 = sla.cho_solve(factor, r[:, :m].T, check_finite=False).T  # (batch, m)
        r1 = r.copy()
        r1[:, :reach] -= z1 @ columns.T
        z = self._circulant_solve(r1)
        z[:, :m] += z1
        z[:, :m] += sla.cho_solve(factor, (r[:, :m] - z[:, :reach] @ columns).T, check_finite=False).T
        return z

    def solve(self, rhs: np.ndarray, tolerance: float = 1e-4, max_iterations: int = 500,
              full_output: bool = False):
        """Solve ``(G_s^T W^2 G_s + lam Q) x = rhs`` (one right side per row) by conjugate gradients.

        Preconditioned by the circulant matrix of the same symbol, which misses only the
        record's ends. With ``full_output`` also a :class:`SolveInfo` of how far it got.
        """
        rhs = np.atleast_2d(rhs)
        if self._dense is not None:
            x = sla.cho_solve(self._dense, rhs.T, check_finite=False).T
            return (x, SolveInfo(0, max_iterations, 0.0, tolerance)) if full_output else x
        x, info = batched_cg(self.normal, self._precondition, rhs, tolerance, max_iterations)
        return (x, info) if full_output else x

    #: Relative residual at which the draws' solve stops. Conjugate gradients reach the directions of
    #: least precision, which hold most of the posterior variance, last: a draw stopped early has too
    #: little spread. With the circulant preconditioner 1e-2 leaves the standard deviations within 0.2 %
    #: of 1e-4's (600 m at 130 km/h, open start: 8 iterations against 174).
    sample_tolerance = 1e-2
    #: The same with the start block's preconditioner (:meth:`_build_start_block`), which stops a loose
    #: solve earlier: on 300 m at 150 km/h with an open start the standard deviations were 0.975 of the
    #: converged ones at 1e-2 (2 iterations), 1.002 at 3e-3 (5), 1.0002 at 1e-3 (7).
    start_block_sample_tolerance = 1e-3

    def posterior_samples(self, n_samples: int, rng: np.random.Generator, tolerance: float | None = None,
                          full_output: bool = False):
        """Draws from ``N(0, (G_s^T W^2 G_s + lam Q)^-1)`` (n_samples, n): perturb, then solve.

        ``x = N^-1 (G_s^T W e1 + sqrt(lam) U^T e2)`` with e1, e2 standard normal and
        ``Q = U^T U`` has exactly that covariance. The solve stops at ``tolerance`` (default
        :attr:`sample_tolerance`, or :attr:`start_block_sample_tolerance` where the start block
        preconditions). With ``full_output`` also the solve's :class:`SolveInfo`.
        """
        if tolerance is None:
            tolerance = (self.sample_tolerance if self._start_block_at_weight() is None
                         else self.start_block_sample_tolerance)
        n_ch = self.spectra.shape[0]
        e1 = rng.standard_normal((n_samples, n_ch, self.n_data))
        e2 = rng.standard_normal((n_samples, self.n))
        rhs = self.adjoint(e1) + math.sqrt(self._weight()) * upper_banded_t_matvec(self.U, e2)
        return self.solve(rhs, tolerance=tolerance, full_output=full_output)


class WheelModel(StationaryModel):
    """``G_w^T W^2 G_w + lam Q`` with ``G_w = sum_q H_q P_q``: the per-wheel model of a record at a varying speed.

    Each term q is one wheel (at one tabled speed): ``P_q`` reads the unknowns where the
    wheel stands at every scan (sparse, the run's own linear reading, weighted by the
    interpolation between tabled speeds) and ``H_q`` is the Toeplitz matrix of that wheel's
    kernel (:meth:`~.response.RecordResponse.wheel_terms`). Unlike one stationary kernel, it
    follows the trailing wheels' fractional offsets and the speed as they change along the
    record. Applied by FFT; up to ``dense_limit`` unknowns held as a factored matrix, beyond
    solved by conjugate gradients preconditioned by its own banded part (``columns``), or
    without it by the circulant matrix of its column at the record's middle.

    Parameters
    ----------
    kernels : (n_terms, n_channels, L) array
        Each term's kernel: output at data row t of an input at scan row i is ``kernel[t + 1 - i]``.
    reads : list of n_terms sparse (n_steps + 1, n_unknowns) matrices
    weights, n_unknowns, n_data, Q, dense_limit, row_weight
        As for :class:`StationaryModel` (``n_data`` = ``n_steps``, data rows from the first unknown's scan).
    columns : (n_channels, n_unknowns, L) array, optional
        The model's columns cut to L lags (:meth:`~.response.RecordResponse.wheel_search_table`).
        Beyond ``dense_limit`` unknowns the banded matrix they make, factored, preconditions
        the model's own conjugate gradients instead of the circulant, which misses the
        wheels' changing offsets: the band holds them, the long lags it leaves out are the
        car's slow modes (at 360 lags, 0.72 s at 2 ms a scan: 27 iterations to 1e-4 on 400 m
        at 110-150 km/h, 19 at 480 lags; on 100 m the circulant left a relative residual of
        0.11 after 500).
    """


    def __init__(self, kernels: np.ndarray, reads, weights: np.ndarray, n_unknowns: int, n_data: int, Q: np.ndarray,
                 dense_limit: int = 0, row_weight=None, columns=None):
        weights = np.asarray(weights, dtype=float)
        self.band = None
        self._band_factor: BandedFactor | None = None
        if columns is not None and n_unknowns > dense_limit:
            columns = np.asarray(columns, dtype=float)
            if row_weight is not None:  # each column's rows weighted as the data are
                rows = np.arange(columns.shape[1])[:, None] + np.arange(columns.shape[2])[None, :]
                inside = rows < n_data
                rw = np.asarray(row_weight, dtype=float)[np.where(inside, rows, 0)]
                columns = columns * np.where(inside, rw, 0.0)[None]
            self.band = phase_normal_band(np.ascontiguousarray(columns), np.arange(columns.shape[1], dtype=np.int64),
                                          np.zeros(columns.shape[1]), weights, int(n_data))
        self.terms = weights[None, :, None] * np.asarray(kernels, dtype=float)  # (n_terms, n_ch, L)
        self.reads = [r.tocsr() for r in reads]
        self.reads_t = [r.T.tocsr() for r in self.reads]
        self.n_inputs = self.reads[0].shape[0]
        self.term_size = fft.next_fast_len(max(self.n_inputs, n_data + 1) + self.terms.shape[-1] + 1, real=True)
        self.term_spectra = fft.rfft(self.terms, self.term_size, axis=-1)  # (n_terms, n_ch, F)
        self.n, self.n_data = int(n_unknowns), int(n_data)
        self.row_weight = None if row_weight is None or np.all(np.asarray(row_weight) == 1.0) else (
            np.asarray(row_weight, dtype=float))
        # the circulant's kernel: the model's own column at the middle unknown, from its row on
        middle = self.n // 2
        unit = np.zeros(self.n)
        unit[middle] = 1.0
        column = self._forward_terms(unit)[:, middle:]
        super().__init__(column / weights[:, None], weights, n_unknowns, n_data, Q, dense_limit=dense_limit,
                         row_weight=row_weight)

    def _forward_terms(self, x: np.ndarray) -> np.ndarray:
        X = np.atleast_2d(x)
        Y = 0.0
        for spectrum, P in zip(self.term_spectra, self.reads):
            u = (P @ X.T).T  # (batch, n_inputs)
            Y = Y + spectrum[None] * fft.rfft(u, self.term_size, axis=-1)[:, None, :]
        out = fft.irfft(Y, self.term_size, axis=-1)[..., 1:self.n_data + 1]
        return out[0] if np.ndim(x) == 1 else out

    def forward(self, x: np.ndarray) -> np.ndarray:
        """``W G_w x``: (n_channels, n_data) for x (n,), or (batch, n_channels, n_data) for x (batch, n)."""
        out = self._forward_terms(x)
        return out if self.row_weight is None else out * self.row_weight

    def adjoint(self, y: np.ndarray) -> np.ndarray:
        """``G_w^T W y`` for y (n_channels, n_data) or (batch, n_channels, n_data)."""
        single = np.ndim(y) == 2
        Y = np.asarray(y, dtype=float)[None] if single else np.asarray(y, dtype=float)
        if self.row_weight is not None:
            Y = Y * self.row_weight
        shifted = np.zeros(Y.shape[:-1] + (self.n_data + 1,))
        shifted[..., 1:] = Y
        Z = fft.rfft(shifted, self.term_size, axis=-1)  # (batch, n_ch, F)
        out = np.zeros((Y.shape[0], self.n))
        for spectrum, Pt in zip(self.term_spectra, self.reads_t):
            v = fft.irfft(np.sum(np.conj(spectrum)[None] * Z, axis=1), self.term_size, axis=-1)[:, :self.n_inputs]
            out += (Pt @ v.T).T
        return out[0] if single else out

    def _circulant_solve(self, r: np.ndarray) -> np.ndarray:
        if self._band_factor is None:
            return super()._circulant_solve(r)
        r = np.atleast_2d(r)
        if r.shape[0] == 1:
            return self._band_factor.solve(r.T).T
        # many right sides (the posterior samples): the kernel's loop over them beats LAPACK's one by one
        x = np.ascontiguousarray(r.T)
        band_cholesky_solve(self._band_factor.U, 1.0 / self._band_factor.U[-1], x)
        return x.T

    #: The banded preconditioner brings the draws' residual under 1e-2 in one or two iterations, long
    #: before they spread as far as the posterior does: on 600 m at 110-150 km/h (a 10 Hz odometer) their
    #: standard deviations were 0.29 of the converged ones at 1e-2 (1 iteration), 1.004 at 1e-3 (10).
    sample_tolerance = 1e-3

    def _corrects_start(self) -> bool:
        return self._band_factor is None  # the band holds the rows' weights itself

    def set_weight(self, lam: float) -> None:
        super().set_weight(lam)
        self._band_factor = None
        if self.n > self.dense_limit and self.band is not None:
            self._band_factor = BandedFactor(self.band, self.Q, self._weight())

    def _data_normal(self) -> np.ndarray:
        """``G_w^T W^2 G_w`` as a dense (n, n) matrix (for the dense model)."""
        normal = np.zeros((self.n, self.n))
        for c in range(self.terms.shape[1]):
            G = np.zeros((self.n_data, self.n))
            for kernel, Pt in zip(self.terms[:, c], self.reads_t):
                column = np.zeros(self.n_data)
                m = min(kernel.size - 1, self.n_data)
                column[:m] = kernel[1:m + 1]
                row = np.zeros(self.n_inputs)
                row[:2] = kernel[1::-1][:2] if kernel.size > 1 else kernel[:1]
                T = sla.toeplitz(column, row)  # T[t, i] = kernel[t + 1 - i]
                G += (Pt @ T.T).T
            if self.row_weight is not None:
                G *= self.row_weight[:, None]
            normal += G.T @ G
        return normal


def upper_banded_t_matvec(U: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``U^T x`` for U upper triangular banded (storage ``U[u + i - j, j]``), x (..., n)."""
    u = U.shape[0] - 1
    out = U[u] * x
    for k in range(1, u + 1):
        # (U^T x)[j] += U[j - k, j] x[j - k]
        out[..., k:] += U[u - k, k:] * x[..., :-k]
    return out
