"""Regularised least squares over the whole record (model specification, section 10).

The estimate of the elevations x (m) at the unknown scans is

    x = argmin  sum_c |(b_c - a0_c - G_c x) / s_c|^2  +  lam x^T Q x,

``b_c`` the measured channel c, ``a0 + G x`` its affine response (:mod:`.response`), ``s_c``
the channel's scale (its noise level, re-estimated from the residuals when several channels
are stacked) and Q the precision of a Gaussian prior on the profile, so that ``lam`` is the
ratio of the (weighted) noise variance to the prior's. The solve is over the whole record at
once, not causal, hence stable where the phased CE is not.

The prior (``LSParams.prior``): ``"second_difference"`` is the model specification's,
``Q = D^T D`` with D the second difference, an integrated random walk whose variance grows
without bound at long waves, so that over a long record the unobservable long waves wander
(by tens of mm over 1 km). ``"fra"`` (the default) follows the FRA PSD's shape, a random walk
of the elevation at long waves rather than of its slope, held flat beyond ``prior_length``,
and gives the record's open end the stationary process's marginal: on 50 m it gives the
same errors, on 1 km a bounded error where the integrated random walk's grows. Its
``prior_length`` (default 50 m, the longest wave of railmc's default FRA profiles) is what the
solve assumes of waves that one bogie accelerometer hardly sees: a longer one (150 m, the end
of D3) lets noise into them (on the paper's cases the median RMS error rises from about
0.6 to 0.85 mm), more channels see them for real.

How it is solved (``solver``):

- ``"cg"`` (the default): conjugate gradients on the normal equations
  ``(G^T W^2 G + lam Q) x = G^T W^2 (b - a0)``, ``G x`` and ``G^T y`` by a forward and an
  adjoint (transposed) run each, exact and linear in the record's length; preconditioned by
  a solve of the :class:`~.approximations.StationaryModel`, which needs no simulation, so
  that about six iterations converge whatever the length. Why this way: a dense G is N^2
  in memory and N^3 to factor; overlapping blocks change the answer (each fixes what came
  before it, and the long waves depend on far data); a Kalman smoother of the state-space
  form carries the whole track window's state, cubic in its size at every scan.
- ``"dense"``: G itself (N unit responses), factored; everything exact. The oracle.

The weight ``lam`` (``regularisation``): ``"ml"`` maximises the marginal likelihood with the
noise variance profiled out, ``"gcv"`` minimises generalised cross-validation,
``"discrepancy"`` matches the residual to a known noise level (its sum of squares, in units
of the noise variance, to ``n - tr(H)``, what a fit of ``tr(H)`` degrees of freedom leaves:
the plain ``n`` over-smooths a square system by decades); or a number. With ``"cg"`` the
criteria are evaluated on the :class:`~.approximations.SearchProblem` of the first
``search_unknowns`` unknowns. The posterior standard deviations: exact with ``"dense"``;
with ``"cg"`` the spread of ``posterior_samples`` draws from the stationary model's
posterior (its error is that of the sample, about 1 / sqrt(2 n) relative).
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

import numpy as np

from ..model.irregularity import FRA_CLASSES
from ..params import LS_SOLVERS, REGULARISATIONS, LSParams
from .approximations import DenseProblem, SearchProblem, StationaryModel, band_matvec
from .response import RecordResponse, fra_prior_band, second_difference_band

__all__ = ["LeastSquaresResult", "least_squares", "check_regularisation", "prior_precision", "search_problem"]


@dataclass
class LeastSquaresResult:
    """What :func:`least_squares` found."""

    estimate: np.ndarray  #: elevations (m) at the unknown scans
    std: np.ndarray  #: posterior standard deviation (m) of each
    weight: float  #: the regularisation weight lam, on the scale of :func:`least_squares` (its ``regularisation``)
    noise_std: np.ndarray  #: estimated noise std of each channel (its units)
    noise_level: np.ndarray  #: the same as a fraction of the channel's std
    iterations: int  #: conjugate-gradient iterations of the final solve (0 for the dense solver)
    converged: bool
    search: dict = field(default_factory=dict)  #: the weights tried and their criterion


def check_regularisation(regularisation):
    """``"ml"``, ``"gcv"``, ``"discrepancy"`` or a positive finite number."""
    if isinstance(regularisation, str):
        if regularisation not in REGULARISATIONS:
            raise ValueError(f"regularisation must be one of {REGULARISATIONS} or a number > 0, got {regularisation!r}")
        return regularisation
    if isinstance(regularisation, bool) or not isinstance(regularisation, numbers.Real) or not (
            math.isfinite(regularisation) and regularisation > 0):
        raise ValueError(f"regularisation must be one of {REGULARISATIONS} or a number > 0, got {regularisation!r}")
    return float(regularisation)


def prior_precision(settings: LSParams, n: int, dx: float, anchored: bool, end: str) -> tuple[np.ndarray, int]:
    """The prior's precision Q (upper banded, (3, n)) and its rank.

    ``anchored``: the elevations before the first unknown are known zeros; ``end``:
    ``"open"`` (nothing known after the last) or ``"known"`` (known zeros after it).
    """
    if settings.prior == "second_difference":
        Q = second_difference_band(n, anchored, end)
        return Q, n if (anchored or end == "known") else n - 2
    corner = FRA_CLASSES[4][1]  # the FRA corner wavenumber, the same for every class
    return fra_prior_band(n, anchored, dx, corner, settings.prior_length, end), n


def search_problem(response: RecordResponse, residual: np.ndarray, weights: np.ndarray, settings: LSParams,
                   anchored: bool, end: str, table=None, skip: int = 0) -> SearchProblem:
    """The banded problem on which the weight is chosen: ``search_unknowns`` unknowns of the record.

    ``residual`` is the measurement minus the response's offset, ``weights`` the channels'
    (1 / scale); ``table`` the response's phase table when already made. The unknowns
    searched are the first ones, or those after the first ``skip`` (a recording's settling
    stretch, where the believed start is wrong), as far as the record allows. A record cut
    short has an open end whatever ``end`` says, and one entered after ``skip`` an open start.
    """
    n = response.n_unknowns
    k = min(n, settings.search_unknowns)
    skip = max(0, min(int(skip), n - k))
    if table is None:
        table = response.phase_table(settings.kernel_length, settings.kernel_phases)
    Q, rank = prior_precision(settings, k, response.model.layout.dx, anchored and skip == 0,
                              end if skip + k == n else "open")
    n_data = residual.shape[1]
    rows = residual[:, skip:n_data if skip + k == n else min(n_data, skip + k)]
    return SearchProblem((table[0], table[1][skip:skip + k], table[2][skip:skip + k]), rows, weights, Q, rank)


def _search(problem, regularisation: str, decades: float) -> tuple[float, dict]:
    """The weight by the criterion: a grid of decades, then golden sections (discrepancy: bisection)."""
    top = math.log10(problem.scale) + 2.0
    grid = np.arange(top - decades, top + 0.5, 1.0)
    tried = {}

    def at(log_lam):
        if log_lam not in tried:
            tried[log_lam] = problem.evaluate(10.0**log_lam, trace=regularisation in ("gcv", "discrepancy"))
        return tried[log_lam]

    if regularisation == "discrepancy":
        # weights 1 / sigma: the residual the fit leaves has expected sum of squares n - tr(H)
        def gap(g):
            point = at(g)
            return point["rss"] - (problem.n_data - point["trace_h"])

        values = np.array([gap(g) for g in grid])
        above = np.flatnonzero(values > 0)
        if above.size == 0:
            best = grid[-1]
        elif above[0] == 0:
            best = grid[0]
        else:
            lo, hi = grid[above[0] - 1], grid[above[0]]
            for _ in range(30):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if gap(mid) < 0 else (lo, mid)
            best = 0.5 * (lo + hi)
        key = "rss"
    else:
        key = regularisation
        values = np.array([at(g)[key] for g in grid])
        k = int(np.argmin(values))
        lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
        ratio = (math.sqrt(5.0) - 1.0) / 2.0
        a, b = hi - ratio * (hi - lo), lo + ratio * (hi - lo)
        for _ in range(8):  # the bracket of two decades shrinks to 0.04
            if at(a)[key] < at(b)[key]:
                hi, b = b, a
                a = hi - ratio * (hi - lo)
            else:
                lo, a = a, b
                b = lo + ratio * (hi - lo)
        best = min(tried, key=lambda g: tried[g][key])
    order = sorted(tried)
    return 10.0**best, {"log10_weight": np.array(order), "criterion": np.array([tried[g][key] for g in order])}


def _pcg(response: RecordResponse, c: np.ndarray, weights: np.ndarray, Q: np.ndarray, lam: float,
         settings: LSParams, preconditioner: StationaryModel) -> tuple[np.ndarray, int, bool]:
    """Conjugate gradients on the exact normal equations, preconditioned by the stationary model's solve.

    The preconditioner is itself an inexact solve, so the flexible (Polak-Ribiere) update.
    """
    w2 = (weights**2)[:, None]

    def normal(x):
        return response.rmatvec(w2 * response.matvec(x)) + lam * band_matvec(Q, x)

    def precondition(r):
        return preconditioner.solve(r, tolerance=settings.inner_tolerance)[0]

    x = precondition(c)
    r = c - normal(x)
    tolerance = settings.varying_tolerance if response.model.layout.varies else settings.tolerance
    target = tolerance * float(np.linalg.norm(c))
    z = precondition(r)
    p = z.copy()
    rz = float(r @ z)
    for it in range(settings.max_iterations):
        if float(np.linalg.norm(r)) <= target:
            return x, it, True
        Np = normal(p)
        alpha = rz / float(p @ Np)
        x += alpha * p
        r_new = r - alpha * Np
        z_new = precondition(r_new)
        beta = float(r_new @ (z_new - z)) / rz
        p = z_new + beta * p
        r, z, rz = r_new, z_new, float(r_new @ z_new)
    return x, settings.max_iterations, float(np.linalg.norm(r)) <= target


def least_squares(response: RecordResponse, measured: np.ndarray, *, regularisation="ml", noise_level=None,
                  anchored: bool = True, end: str = "open", solver: str = "cg",
                  settings: LSParams | None = None, seed=0, search_skip: int = 0) -> LeastSquaresResult:
    """The regularised least-squares estimate of a record's unknown elevations.

    Parameters
    ----------
    response : RecordResponse
        The believed model's affine response (unknowns, data scans, channels).
    measured : (n_channels, n_data) array
        The measured channels at the data scans.
    regularisation : {"ml", "gcv", "discrepancy"} or float
        How the weight is chosen, or the weight: ``lam`` of the objective with every channel
        divided by its own standard deviation (elevations in m), the scale on which the
        chosen weight is also reported.
    noise_level : float, optional
        The noise std as a fraction of each channel's std; needed by ``"discrepancy"``, and
        when given it sets the channels' weights instead of estimating them.
    anchored : bool
        The elevations before the first unknown are known (a flat lead-in): the prior's
        differences reach into them.
    end : {"open", "known"}
        What lies after the last unknown: nothing known (the prior's marginal there), or a
        known flat track (the prior's differences reach into it).
    solver : {"cg", "dense"}
    settings : LSParams, optional
    seed : int, SeedSequence or Generator
        Source of the posterior samples (``"cg"``).
    search_skip : int
        Unknowns at the record's start left out of the weight's search (see :func:`search_problem`).
    """
    from ..seeding import as_generator

    settings = settings or LSParams()
    regularisation = check_regularisation(regularisation)
    if solver not in LS_SOLVERS:
        raise ValueError(f"solver must be one of {LS_SOLVERS}, got {solver!r}")
    if regularisation == "discrepancy" and noise_level is None:
        raise ValueError("regularisation 'discrepancy' needs the noise level (noise_level, a fraction of the "
                         "signal's std)")
    measured = np.atleast_2d(np.asarray(measured, dtype=float))
    n_ch, n_data = measured.shape
    n = response.n_unknowns
    residual = measured - response.offset()
    channel_std = measured.std(axis=1)
    weights = 1.0 / (noise_level * channel_std) if noise_level is not None else 1.0 / channel_std
    dx = response.model.layout.dx
    Q, rank_Q = prior_precision(settings, n, dx, anchored, end)
    if solver == "cg":
        # the weight is searched where the record's kernels are tabled; at a varying speed the record is
        # not stationary, and the preconditioner's one kernel is the middle's, nearest to most of it
        table = response.phase_table(settings.kernel_length, settings.kernel_phases, pool_start=search_skip)
        long_kernels = response.stationary_kernels(pool_start=n // 2 if response.model.layout.varies else 0)
    passes = settings.channel_passes if (n_ch > 1 and noise_level is None) else 1
    for done in range(1, passes + 1):
        if solver == "dense":
            problem = DenseProblem(response, residual, weights, Q, rank_Q)
        else:
            problem = search_problem(response, residual, weights, settings, anchored, end, table, search_skip)
        if isinstance(regularisation, float):
            lam, search = regularisation * float(weights[0] * channel_std[0]) ** 2, {}
        else:
            lam, search = _search(problem, regularisation, settings.search_decades)
        if solver == "dense":
            factor = problem.factor(lam)
            x, iterations, converged = factor.solve(problem.c), 0, True
            res = (weights[:, None] * residual) - (problem.G @ x).reshape(residual.shape)
        else:
            stationary = StationaryModel(long_kernels, weights, n, n_data, Q, dense_limit=settings.dense_unknowns,
                                         row_weight=response.row_weight)
            stationary.set_weight(lam)
            c = response.rmatvec((weights**2)[:, None] * residual)
            x, iterations, converged = _pcg(response, c, weights, Q, lam, settings, stationary)
            res = weights[:, None] * (residual - response.matvec(x))
        rss_c = np.sum(res**2, axis=1)
        rss = float(rss_c.sum())
        # the noise variance (weighted units) from the residual, over the degrees of freedom the fit leaves
        if solver == "dense":
            trace_h = n - lam * factor.trace_Q_inverse(Q)
        else:
            trace_h = problem.evaluate(lam)["trace_h"] * n / problem.n
        s2 = rss / max(residual.size - trace_h, 1.0)
        if noise_level is not None:
            s2 = 1.0  # the weights are the known noise
        # each channel's own noise: its share of the residual, scaled to s2 (weighted units)
        noise_std = np.sqrt(s2 * (rss_c / n_data) / (rss / residual.size)) / weights
        if done < passes:
            weights = 1.0 / noise_std
    if solver == "dense":
        variance = factor.diag_inverse()
    else:
        if stationary.is_dense:
            variance = stationary.variance()
        else:
            samples = stationary.posterior_samples(settings.posterior_samples, as_generator(seed))
            variance = np.mean(samples**2, axis=0)
    std = np.sqrt(s2 * np.maximum(variance, 0.0))
    # the weight on the scale a user gives it: the first channel divided by its own std
    reported = float(lam) / float(weights[0] * channel_std[0]) ** 2
    return LeastSquaresResult(x, std, reported, noise_std, noise_std / channel_std, iterations, converged,
                              search)
