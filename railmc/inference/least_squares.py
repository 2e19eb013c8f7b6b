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
  that about six iterations converge whatever the length. At a speed that changes along
  the record (:func:`uses_wheel_model`) one kernel no longer fits it (the trailing wheels'
  offsets in scans and the response change with the speed: 30-200 iterations, and a weight
  up to 100 times the dense oracle's), and the :class:`~.approximations.WheelModel` of
  each wheel's response at the record's speeds takes the stationary model's place in the
  preconditioner, the samples and the weight's search: 2-3 iterations on 200-600 m at
  110-150 km/h, 7 to a relative residual of 1e-11. Why this way: a dense G is N^2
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
``search_unknowns`` unknowns (at a varying speed, of the per-wheel model's columns). The
posterior standard deviations: exact with ``"dense"``; with ``"cg"`` the spread of
``posterior_samples`` draws from the stationary (or per-wheel) model's posterior (its error
is that of the sample, about 1 / sqrt(2 n) relative).

No stage stops short silently: conjugate gradients at ``max_iterations``, the stationary
model's solves (the preconditioner's and the samples') at their cap, a weight search whose
best weight is an end of its grid of decades (its optimum may lie beyond), a discrepancy
principle that never crosses over that grid: each is named in the result's ``stopped_short``
with its cap and how far it got, and warned of as :class:`~railmc.errors.ConvergenceWarning`.
"""
from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from ..deprecation import renamed_keywords
from ..errors import ConvergenceWarning
from ..model.irregularity import FRA_CLASSES
from ..params import LS_SOLVERS, LSParams
from ..resources import blas_threads_for
from .approximations import (
    DenseProblem,
    SearchProblem,
    StationaryModel,
    WheelModel,
    band_matvec,
    upper_banded_t_matvec,
)
from .response import RecordResponse, fra_prior_band, second_difference_band

__all__ = ["LeastSquaresResult", "SolveState", "PosteriorDraws", "DRAW_TOLERANCE", "posterior_draws", "least_squares",
           "check_regularisation", "prior_precision", "search_problem",
           "largest_matrix", "uses_wheel_model", "WHEEL_BAND_LAGS", "flexible_cg"]


@dataclass
class SolveState:
    """What the final solve of :func:`least_squares` ran with, for its posterior draws (:func:`posterior_draws`)."""

    lam: float  #: the weight on the solve's scale (the channels weighed by ``weights``)
    weights: np.ndarray  #: each channel's weight, 1 / its noise std (its units) up to the common ``s2``
    s2: float  #: the noise variance in weighted units (1 when the noise was assumed)
    Q: np.ndarray  #: the prior's precision (upper banded)
    solver: str  #: "cg" or "dense"
    preconditioner: StationaryModel | None = None  #: the conjugate gradients' (None for the dense solver)
    #: the response the mean was solved on: draws on another (a drawn vehicle and track) get their own preconditioner
    response: RecordResponse | None = field(default=None, repr=False, compare=False)


@dataclass
class LeastSquaresResult:
    """What :func:`least_squares` found."""

    estimate: np.ndarray  #: elevations (m) at the unknown scans
    std: np.ndarray  #: posterior standard deviation (m) of each
    weight: float  #: the regularisation weight lam, on the scale of :func:`least_squares` (its ``regularisation``)
    noise_std: np.ndarray  #: estimated noise std of each channel (its units)
    noise_level: np.ndarray  #: the same as a fraction of the channel's std
    iterations: int  #: conjugate-gradient iterations of the final solve (0 for the dense solver)
    converged: bool  #: every stage reached its target: True exactly when ``stopped_short`` is empty
    search: dict = field(default_factory=dict)  #: the weights tried and their criterion
    #: one message for each stage that ended at its cap (naming the stage, the cap and how far it got)
    stopped_short: tuple[str, ...] = ()
    #: the final solve's weight, channel weights, noise variance and preconditioner (for the posterior draws)
    state: SolveState | None = field(default=None, repr=False, compare=False)


def check_regularisation(regularisation):
    """``"ml"``, ``"gcv"``, ``"discrepancy"`` or a positive finite number (the declared option's check)."""
    return next(o for o in LSParams.OPTIONS if o.name == "regularisation").check(regularisation)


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


#: Lags (scans) of the per-wheel model's band that preconditions its own solve beyond ``LSParams.dense_unknowns``:
#: 600 m at 110-150 km/h solved in 6.3 s with 360, 7.0 s with 300, 8.3 s with 480 (3 iterations each).
WHEEL_BAND_LAGS = 360


def uses_wheel_model(response: RecordResponse) -> bool:
    """Whether conjugate gradients lean on the per-wheel model (:class:`~.approximations.WheelModel`).

    At a speed that changes along the record (:meth:`RecordResponse.speed_varies`), one step
    per scan: the stationary model's one kernel misses the trailing wheels' offsets there.
    """
    return response.model.sim.substeps == 1 and response.speed_varies()


def largest_matrix(n_unknowns: int, solver: str, settings: LSParams) -> int:
    """The rows of the largest matrix a solve of ``n_unknowns`` factors, which sets its BLAS threads.

    The dense solver's normal matrix is ``n_unknowns`` square; conjugate gradients factor
    the weight's banded search problem (at most ``settings.search_unknowns``) and, up to
    ``settings.dense_unknowns``, the stationary model's dense matrix (beyond, FFTs), so
    their matrices are small whatever the record's length
    (:func:`railmc.resources.blas_threads_for`).
    """
    if solver == "dense":
        return int(n_unknowns)
    searched = min(n_unknowns, settings.search_unknowns)
    return max(searched, n_unknowns if n_unknowns <= settings.dense_unknowns else 0)


def search_problem(response: RecordResponse, residual: np.ndarray, weights: np.ndarray, settings: LSParams,
                   anchored: bool, end: str, table=None, skip: int = 0) -> SearchProblem:
    """The banded problem on which the weight is chosen: ``search_unknowns`` unknowns of the record.

    ``residual`` is the measurement minus the response's offset, ``weights`` the channels'
    (1 / scale); ``table`` the response's phase table when already made. The unknowns
    searched are the first ones, or those after the first ``skip`` (a recording's settling
    stretch, where the believed start is wrong), as far as the record allows. A record cut
    short has an open end whatever ``end`` says, and one entered after ``skip`` an open start.

    Entered after ``skip``, the stretch's first data (``kernel_length`` scans) still hold the
    response to the elevations just before it, which the problem leaves out: read as noise,
    they raise the weight a recording's search finds (FRA class 5, 3 % noise: 1.1 to 10 times
    that of the same stretch with them among its unknowns and its data from ``skip``, which
    gives 0.84 to 1.09 times a known start's). They stay out: that higher weight holds down
    the error an unknown start on rough track leaves in the waves near 6 m (twice the axle
    spacing, which one bogie-bounce channel hardly sees, so that the error lasts the whole
    segment). With them in, the weight of the second 600 m segment of a 1 km line (150 km/h,
    the model exact) fell 4.7 times and its D1 error rose from 0.19 to 0.49 mm RMS on FRA
    class 4 (0.048 to 0.124 mm on class 6); its D1 standard deviation per 200 m moved by up
    to 0.02 mm.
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


def _search(problem, regularisation: str, decades: float) -> tuple[float, dict, str | None]:
    """The weight by the criterion: a grid of decades, then golden sections (discrepancy: bisection).

    Also the message, if any, of a search that ended at an edge of its grid, where the
    criterion's optimum may lie beyond it (``None`` when it lies inside).
    """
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
        note = _discrepancy_edge(problem, grid, at, above, decades)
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
        note = _criterion_edge(regularisation, grid, values, best, decades)
    order = sorted(tried)
    return 10.0**best, {"log10_weight": np.array(order), "criterion": np.array([tried[g][key] for g in order])}, note


def _grid_edge(grid: np.ndarray, lower: bool, decades: float) -> str:
    """Which end of the weight's grid, in words, with what sets it."""
    if lower:
        return (f"the lower edge of its grid, lam = {10.0**grid[0]:.3g} (LSParams.search_decades = {decades:g} "
                f"decades below the grid's top)")
    return f"the upper edge of its grid, lam = {10.0**grid[-1]:.3g} (two decades above the data's own scale)"


def _criterion_edge(regularisation: str, grid: np.ndarray, values: np.ndarray, best: float,
                    decades: float) -> str | None:
    """The message of a minimised criterion whose best weight is an end of the grid itself."""
    if best != grid[0] and best != grid[-1]:
        return None
    if grid.size == 1:
        return (f"the weight search ({regularisation!r}) had one weight to try, lam = {10.0**best:.3g} "
                f"(LSParams.search_decades = {decades:g} < 1): its optimum is unknown")
    lower = best == grid[0]
    edge, inner = (values[0], values[1]) if lower else (values[-1], values[-2])
    return (f"the weight search ({regularisation!r}) ended at {_grid_edge(grid, lower, decades)}: the criterion "
            f"still falls towards it ({edge:.6g} there, {inner:.6g} one decade in), so its optimum may lie beyond")


def _discrepancy_edge(problem, grid: np.ndarray, at, above: np.ndarray, decades: float) -> str | None:
    """The message of a discrepancy principle that does not cross over the grid (the grid's end is taken)."""
    if above.size and above[0] > 0:
        return None
    lower = above.size > 0
    point = at(grid[0] if lower else grid[-1])
    target = problem.n_data - point["trace_h"]
    side = "above" if lower else "below"
    cause = "lower" if lower else "higher"
    return (f"the weight search ('discrepancy') never crossed its target and took {_grid_edge(grid, lower, decades)}:"
            f" the residual's sum of squares there is {point['rss'] / target:.3g} times its target n - tr(H) = "
            f"{target:.6g}, still {side} it; the noise level given may be {cause} than the data's")


def flexible_cg(normal, precondition, c: np.ndarray, tolerance: float, max_iterations: int):
    """Flexible (Polak-Ribiere) preconditioned conjugate gradients for ``normal(x) = c``: the preconditioner may be an
    inexact solve (itself iterative). Stops once ``|r| <= tolerance |c|`` or after ``max_iterations``.

    Returns ``(x, iterations, |r|)``. Least squares' solve (:func:`_pcg`) and the joint solve of repeated
    passes (:func:`railmc.inference.passes.joint_least_squares`) both run it.
    """
    x = precondition(c)
    r = c - normal(x)
    target = tolerance * float(np.linalg.norm(c))
    z = precondition(r)
    p = z.copy()
    rz = float(r @ z)
    iterations = max_iterations
    for it in range(max_iterations):
        if float(np.linalg.norm(r)) <= target:
            iterations = it
            break
        Np = normal(p)
        alpha = rz / float(p @ Np)
        x += alpha * p
        r_new = r - alpha * Np
        z_new = precondition(r_new)
        beta = float(r_new @ (z_new - z)) / rz
        p = z_new + beta * p
        r, z, rz = r_new, z_new, float(r_new @ z_new)
    return x, iterations, float(np.linalg.norm(r))


def _pcg(response: RecordResponse, c: np.ndarray, weights: np.ndarray, Q: np.ndarray, lam: float,
         settings: LSParams, preconditioner: StationaryModel) -> tuple[np.ndarray, int, list[str]]:
    """Conjugate gradients on the exact normal equations, preconditioned by the stationary model's solve.

    The preconditioner is itself an inexact solve, so the flexible (Polak-Ribiere) update.
    Returns the solution, the iterations and the messages of what stopped at its cap.
    """
    w2 = (weights**2)[:, None]
    inner = []

    def normal(x):
        return response.rmatvec(w2 * response.matvec(x)) + lam * band_matvec(Q, x)

    def precondition(r):
        z, info = preconditioner.solve(r, tolerance=settings.inner_tolerance, full_output=True)
        inner.append(info)
        return z[0]

    varies = response.model.layout.varies
    tolerance = settings.varying_tolerance if varies else settings.tolerance
    x, iterations, residual = flexible_cg(normal, precondition, c, tolerance, settings.max_iterations)
    notes = []
    if residual > tolerance * float(np.linalg.norm(c)):
        relative = residual / float(np.linalg.norm(c))
        name = "LSParams.varying_tolerance" if varies else "LSParams.tolerance"
        notes.append(f"conjugate gradients stopped at LSParams.max_iterations = {settings.max_iterations} with a "
                     f"relative residual of {relative:.2g} (target {name} = {tolerance:.2g})")
    capped = [info for info in inner if info.capped]
    if capped:
        notes.append(f"the preconditioner's solve (the stationary model's conjugate gradients) stopped at its cap "
                     f"of {capped[0].max_iterations} iterations in {len(capped)} of its {len(inner)} applications, "
                     f"with a relative residual up to {max(i.relative_residual for i in capped):.2g} "
                     f"(target LSParams.inner_tolerance = {settings.inner_tolerance:.2g})")
    return x, iterations, notes


def _channel_weights(channel_std: np.ndarray, assumed_noise) -> np.ndarray:
    """Each channel's first weight: 1 / its noise std, known from ``assumed_noise`` or taken as its std."""
    return 1.0 / (assumed_noise * channel_std) if assumed_noise is not None else 1.0 / channel_std


def _channel_passes(settings: LSParams, n_channels: int, assumed_noise) -> int:
    """Solves that re-estimate each channel's noise: only stacked channels of unknown noise need more than one."""
    return settings.channel_passes if (n_channels > 1 and assumed_noise is None) else 1


def _weight(problem, regularisation, weights: np.ndarray, channel_std: np.ndarray,
            settings: LSParams) -> tuple[float, dict, list[str]]:
    """The weight lam on the solve's scale: the given one rescaled, or the criterion's search on ``problem``."""
    if isinstance(regularisation, float):
        return regularisation * float(weights[0] * channel_std[0]) ** 2, {}, []
    lam, search, note = _search(problem, regularisation, settings.search_decades)
    return lam, search, [note] if note else []


def _noise(weighted_residual: np.ndarray, trace_h: float, weights: np.ndarray,
           assumed_noise, n_data: int) -> tuple[float, np.ndarray]:
    """The noise variance s2 (weighted units) and each channel's noise std (its units) from a fit's residual.

    s2 over the degrees of freedom the fit leaves (1 when ``assumed_noise`` gave the weights);
    each channel's noise is its share of the residual, scaled to s2. Only the ``n_data``
    scans that hold data count (:attr:`RecordResponse.n_observed`).
    """
    size = weighted_residual.shape[0] * n_data
    rss_c = np.sum(weighted_residual**2, axis=1)
    rss = float(rss_c.sum())
    s2 = rss / max(size - trace_h, 1.0)
    if assumed_noise is not None:
        s2 = 1.0  # the weights are the known noise
    return s2, np.sqrt(s2 * (rss_c / n_data) / (rss / size)) / weights


def _in_pass(notes: list[str], done: int, passes: int) -> list[str]:
    """The messages of one channel pass, labelled by it when there are several."""
    return notes if passes == 1 else [f"channel pass {done} of {passes}: {note}" for note in notes]


def _result(x, variance, s2, lam, weights, channel_std, noise_std, iterations, search,
            notes: list[str]) -> LeastSquaresResult:
    """The result, its weight on the user's scale (the first channel divided by its own std)."""
    std = np.sqrt(s2 * np.maximum(variance, 0.0))
    reported = float(lam) / float(weights[0] * channel_std[0]) ** 2
    stopped_short = tuple(dict.fromkeys(notes))
    return LeastSquaresResult(x, std, reported, noise_std, noise_std / channel_std, iterations, not stopped_short,
                              search, stopped_short)


def _solve_dense(response: RecordResponse, residual: np.ndarray, channel_std: np.ndarray, Q: np.ndarray,
                 rank_Q: int, *, regularisation, assumed_noise, settings: LSParams) -> LeastSquaresResult:
    """The exact solve: G itself (N unit responses), factored; the weight's criteria on the same matrix."""
    n = response.n_unknowns
    weights = _channel_weights(channel_std, assumed_noise)
    passes = _channel_passes(settings, residual.shape[0], assumed_noise)
    notes = []
    for done in range(1, passes + 1):
        problem = DenseProblem(response, residual, weights, Q, rank_Q)
        lam, search, found = _weight(problem, regularisation, weights, channel_std, settings)
        notes += _in_pass(found, done, passes)
        factor = problem.factor(lam)
        x = factor.solve(problem.c)
        weighted_residual = (weights[:, None] * residual) - (problem.G @ x).reshape(residual.shape)
        s2, noise_std = _noise(weighted_residual, n - lam * factor.trace_Q_inverse(Q), weights, assumed_noise,
                               response.n_observed)
        if done < passes:
            weights = 1.0 / noise_std
    result = _result(x, factor.diag_inverse(), s2, lam, weights, channel_std, noise_std, 0, search, notes)
    result.state = SolveState(lam, weights, s2, Q, "dense", response=response)
    return result


@dataclass
class _PreconditionerParts:
    """What a record's preconditioner is built from, whatever its weights: its kernels or its per-wheel terms."""

    long_kernels: np.ndarray | None = None  #: the stationary model's kernels (constant speed)
    wheel_terms: tuple[np.ndarray, list] | None = None  #: the per-wheel model's kernels and reads (varying speed)
    columns: np.ndarray | None = None  #: the per-wheel model's columns (and their phase table's lo, w)
    lo: np.ndarray | None = None
    w: np.ndarray | None = None


def _preconditioner_parts(response: RecordResponse, settings: LSParams) -> _PreconditionerParts:
    """The stationary model's kernels of ``response``, or at a varying speed (:func:`uses_wheel_model`) the
    per-wheel model's terms and columns."""
    if uses_wheel_model(response):
        # at a varying speed no one kernel fits the record: the per-wheel model follows the wheels
        tables = response.wheel_tables(max(settings.kernel_length, WHEEL_BAND_LAGS), settings.kernel_phases)
        columns, lo, w = response.wheel_columns(tables)
        return _PreconditionerParts(wheel_terms=response.wheel_terms(tables), columns=columns, lo=lo, w=w)
    # a recording's preconditioner's one kernel is the middle's
    n = response.n_unknowns
    return _PreconditionerParts(long_kernels=response.stationary_kernels(
        pool_start=n // 2 if response.model.layout.varies else 0))


def _preconditioner(parts: _PreconditionerParts, weights: np.ndarray, n: int, n_data: int, Q: np.ndarray,
                    lam: float, settings: LSParams, row_weight) -> StationaryModel:
    """The conjugate gradients' preconditioner (the stationary or per-wheel model) at its weights and ``lam``."""
    stationary: StationaryModel
    if parts.wheel_terms is not None:
        kernels, reads = parts.wheel_terms
        stationary = WheelModel(kernels, reads, weights, n, n_data, Q, dense_limit=settings.dense_unknowns,
                                row_weight=row_weight, columns=parts.columns)
    else:
        assert parts.long_kernels is not None, "the stationary model's parts hold its kernels"
        stationary = StationaryModel(parts.long_kernels, weights, n, n_data, Q, dense_limit=settings.dense_unknowns,
                                     row_weight=row_weight)
    stationary.set_weight(lam)
    return stationary


def _solve_cg(response: RecordResponse, residual: np.ndarray, channel_std: np.ndarray, Q: np.ndarray, *,
              regularisation, assumed_noise, anchored: bool, end: str, settings: LSParams, seed,
              search_skip: int) -> LeastSquaresResult:
    """Conjugate gradients on the exact normal equations, the weight searched on the banded approximation."""
    from ..seeding import as_generator

    n, n_data = response.n_unknowns, residual.shape[1]
    n_observed = response.n_observed
    weights = _channel_weights(channel_std, assumed_noise)
    passes = _channel_passes(settings, residual.shape[0], assumed_noise)
    parts = _preconditioner_parts(response, settings)
    if parts.wheel_terms is not None:
        assert parts.columns is not None, "the per-wheel model's parts hold its columns"
        table = (np.ascontiguousarray(parts.columns[:, :, :settings.kernel_length]), parts.lo, parts.w)
    else:
        # the weight is searched where the record's kernels are tabled
        table = response.phase_table(settings.kernel_length, settings.kernel_phases, pool_start=search_skip)
    notes = []
    for done in range(1, passes + 1):
        problem = search_problem(response, residual, weights, settings, anchored, end, table, search_skip)
        lam, search, found = _weight(problem, regularisation, weights, channel_std, settings)
        stationary = _preconditioner(parts, weights, n, n_data, Q, lam, settings, response.row_weight)
        c = response.rmatvec((weights**2)[:, None] * residual)
        x, iterations, capped = _pcg(response, c, weights, Q, lam, settings, stationary)
        notes += _in_pass(found + capped, done, passes)
        weighted_residual = weights[:, None] * (residual - response.matvec(x))
        # the searched stretch's degrees of freedom per unknown, over the unknowns the data see
        trace_h = problem.evaluate(lam)["trace_h"] * min(n, n_observed) / problem.n
        s2, noise_std = _noise(weighted_residual, trace_h, weights, assumed_noise, n_observed)
        if done < passes:
            weights = 1.0 / noise_std
    if stationary.is_dense:
        variance = stationary.variance()
    else:
        samples, info = stationary.posterior_samples(settings.posterior_samples, as_generator(seed), full_output=True)
        variance = np.mean(samples**2, axis=0)
        if info.capped:
            notes.append(f"the posterior samples' solve (the stationary model's conjugate gradients) stopped at its "
                         f"cap of {info.max_iterations} iterations with a relative residual up to "
                         f"{info.relative_residual:.2g} (target {info.tolerance:.2g}): the standard deviations are "
                         f"those of inexact draws")
    result = _result(x, variance, s2, lam, weights, channel_std, noise_std, iterations, search, notes)
    result.state = SolveState(lam, weights, s2, Q, "cg", stationary, response)
    return result


#: Relative residual at which each posterior draw's solve stops: the norm of the normal equations' residual over that
#: of the draw's own perturbation (its right side less the mean's). Measured on 200 m at 150 km/h (FRA class 4, 3 %
#: noise, 64 draws, the same noise at each tolerance): 1e-4 leaves the draws within 1e-4 of 1e-10's relative, and
#: their per-scan std within 1e-4; 2 to 4 iterations from the mean.
DRAW_TOLERANCE = 1e-4


@dataclass
class PosteriorDraws:
    """What :func:`posterior_draws` drew."""

    estimates: np.ndarray  #: (n_draws, n) elevations (m) at the unknown scans, one draw per row
    iterations: np.ndarray  #: conjugate-gradient iterations of each draw (0 for the dense solver)
    stopped_short: tuple[str, ...] = ()  #: messages of the draws' solves that ended at their cap


def _prior_factor(Q: np.ndarray) -> np.ndarray:
    """``U`` (upper banded) with ``Q = U^T U``; a prior whose precision is singular (the second difference of an
    open record) is factored with its diagonal raised by 1e-12 of its largest, which leaves its draws' null
    directions to the data."""
    try:
        return sla.cholesky_banded(Q, lower=False, check_finite=False)
    except np.linalg.LinAlgError:
        raised = Q.copy()
        raised[-1] += 1e-12 * float(np.max(Q[-1]))
        return sla.cholesky_banded(raised, lower=False, check_finite=False)


def _perturbations(response: RecordResponse, state: SolveState, noise: np.ndarray, prior: np.ndarray,
                   U: np.ndarray) -> np.ndarray:
    """The right sides' perturbations ``G^T W e + sqrt(lam) U^T z`` (n_draws, n) from standard normal ``noise``
    (n_draws, n_channels, n_steps) and ``prior`` (n_draws, n): e the data's noise (weighted variance ``s2``),
    ``U^T z`` the prior's, ``z`` the prior's standard normal times ``sqrt(s2)``."""
    data = response.rmatvec(state.weights[None, :, None] * (math.sqrt(state.s2) * noise))
    return data + math.sqrt(state.lam) * upper_banded_t_matvec(U, math.sqrt(state.s2) * prior)


def _pcg_draws(response: RecordResponse, rhs: np.ndarray, x0: np.ndarray, state: SolveState, settings: LSParams,
               tolerance: float, scale: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Conjugate gradients on the exact normal equations for a batch of right sides, each from ``x0``, each with
    its own steps (the mean solve's, :func:`_pcg`, row by row); a row stops when its residual is ``tolerance``
    times its ``scale``. Returns the solutions, each row's iterations and the messages of what stopped at its
    cap."""
    w2 = (state.weights**2)[None, :, None]
    Q, lam, pre = state.Q, state.lam, state.preconditioner
    assert pre is not None, "conjugate gradients' draws need the mean solve's preconditioner"
    inner = []

    def normal(x):
        return response.rmatvec(w2 * response.matvec(x)) + lam * band_matvec(Q, x)

    def precondition(r):
        z, info = pre.solve(r, tolerance=settings.inner_tolerance, full_output=True)
        inner.append(info)
        return z

    x = np.array(np.broadcast_to(x0, rhs.shape), dtype=float)
    r = rhs - normal(x)
    target = tolerance * scale
    z = precondition(r)
    p = z.copy()
    rz = np.sum(r * z, axis=1)
    iterations = np.full(rhs.shape[0], settings.max_iterations)
    active = np.ones(rhs.shape[0], dtype=bool)
    for it in range(settings.max_iterations):
        done = active & (np.linalg.norm(r, axis=1) <= target)
        iterations[done] = it
        active &= ~done
        if not active.any():
            break
        rows = np.flatnonzero(active)
        Np = normal(p[rows])
        alpha = rz[rows] / np.sum(p[rows] * Np, axis=1)
        x[rows] += alpha[:, None] * p[rows]
        r_new = r[rows] - alpha[:, None] * Np
        z_new = precondition(r_new)
        beta = np.sum(r_new * (z_new - z[rows]), axis=1) / rz[rows]
        p[rows] = z_new + beta[:, None] * p[rows]
        r[rows], z[rows], rz[rows] = r_new, z_new, np.sum(r_new * z_new, axis=1)
    notes = []
    if active.any():
        relative = float(np.max(np.linalg.norm(r[active], axis=1) / scale[active]))
        notes.append(f"the posterior draws' conjugate gradients stopped at LSParams.max_iterations = "
                     f"{settings.max_iterations} in {int(active.sum())} of {rhs.shape[0]} draws, with a relative "
                     f"residual up to {relative:.2g} (target {tolerance:.2g})")
    capped = [info for info in inner if info.capped]
    if capped:
        notes.append(f"the draws' preconditioner (the stationary model's conjugate gradients) stopped at its cap of "
                     f"{capped[0].max_iterations} iterations in {len(capped)} of its {len(inner)} applications")
    return x, iterations, notes


def posterior_draws(result: LeastSquaresResult, draws, *, settings: LSParams | None = None, seed=0,
                    tolerance: float = DRAW_TOLERANCE) -> PosteriorDraws:
    """Exact draws from the posterior of a least-squares estimate, by perturb-then-optimise.

    Draw ``s`` solves, at the weight, channel weights and noise variance of the mean's
    final solve (:attr:`LeastSquaresResult.state`),

        x_s = argmin  sum_c |(b_c + e_c - a0_c - G_c x) / s_c|^2  +  lam (x - p_s)^T Q (x - p_s)

    with ``e`` drawn from the data's noise (each channel's, as the posterior assumes it) and
    ``p_s`` from the prior: with the model the mean's, ``x_s`` is an exact draw from the
    posterior ``N(x, s2 (G^T W^2 G + lam Q)^-1)`` (model specification, section 12),
    whatever the solver. Each is warm-started from the mean and solved by the mean's solver:
    the dense factor of the draw's own matrix, or conjugate gradients on the exact normal
    equations (a batch of draws of one model in one run of the model per product),
    preconditioned by the mean's preconditioner, or under a drawn model by that model's own
    of the same kind: the mean's fits a model drawn 5 % off so badly that a draw took 13-14
    iterations where its own takes 2 (200 m recording at 150 km/h, open start; its own costs
    0.35 s to build, about two of the model's iterations).

    Parameters
    ----------
    result : LeastSquaresResult
        The mean (:func:`least_squares`).
    draws : sequence of (RecordResponse, measured, n)
        Groups of ``n`` draws, each with the model's response and the measured channels as
        :func:`least_squares` takes them (weighted by that response's rows): the mean's
        response and data for draws of the posterior alone, or one group per drawn vehicle
        and track (the same data laid on another model), whose unknowns and steps must be
        the mean's.
    settings : LSParams, optional
    seed : int, SeedSequence or Generator
        The source of the perturbations' standard normals, every draw's at once in the
        groups' order: the same seed gives draws under drawn models the same normals as the
        same number of draws under the believed model, however they are grouped.
    tolerance : float
        Each conjugate-gradient draw stops at this relative residual (:data:`DRAW_TOLERANCE`).

    Returns
    -------
    PosteriorDraws
    """
    from ..seeding import as_generator

    state = result.state
    if state is None:
        raise ValueError("result holds no solve state: draw from the result of least_squares itself")
    settings = settings or LSParams()
    rng = as_generator(seed)
    U = _prior_factor(state.Q)
    n = result.estimate.size
    draws = [(response, measured, int(count)) for response, measured, count in draws]
    for response, _, _ in draws:
        if response.n_unknowns != n or response.n_steps != draws[0][0].n_steps:
            raise ValueError(f"a draw's model has {response.n_unknowns} unknowns and {response.n_steps} steps "
                             f"where the mean's has {n} and {draws[0][0].n_steps}: draw properties that keep the "
                             "record's geometry (its wheels' spacing and the car's length)")
    # every draw's standard normals at once, whatever its group: draws under drawn models pair with the believed's
    total = sum(count for _, _, count in draws)
    noise = rng.standard_normal((total, state.weights.size, draws[0][0].n_steps)) if draws else None
    prior = rng.standard_normal((total, n)) if draws else None
    out, iterations, notes = [], [], []
    done = 0
    for response, measured, count in draws:
        measured = np.atleast_2d(np.asarray(measured, dtype=float))
        assert noise is not None and prior is not None
        delta = _perturbations(response, state, noise[done:done + count], prior[done:done + count], U)
        done += count
        with blas_threads_for(largest_matrix(n, state.solver, settings)):
            if state.solver == "dense":
                residual = measured - response.offset()
                problem = DenseProblem(response, residual, state.weights, state.Q, n)
                factor = problem.factor(state.lam)
                out.append(factor.solve(problem.c[:, None] + delta.T).T)
                iterations.append(np.zeros(int(count), dtype=int))
                continue
            own = state
            if response is not state.response:  # a drawn vehicle and track: its own preconditioner
                own = dataclasses.replace(state, preconditioner=_preconditioner(
                    _preconditioner_parts(response, settings), state.weights, n, measured.shape[1], state.Q,
                    state.lam, settings, response.row_weight))
            c = response.rmatvec((state.weights**2)[:, None] * (measured - response.offset()))
            x, its, found = _pcg_draws(response, c[None] + delta, result.estimate, own, settings, tolerance,
                                       np.linalg.norm(delta, axis=1))
        out.append(x)
        iterations.append(its)
        notes += found
    estimates = np.concatenate(out) if out else np.empty((0, n))
    stopped = tuple(dict.fromkeys(notes))
    for message in stopped:
        warnings.warn(message, ConvergenceWarning, stacklevel=2)
    return PosteriorDraws(estimates, np.concatenate(iterations) if iterations else np.empty(0, dtype=int), stopped)


@renamed_keywords(noise_level="assumed_noise")
def least_squares(response: RecordResponse, measured: np.ndarray, *, regularisation="ml", assumed_noise=None,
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
    assumed_noise : float, optional
        The noise std assumed, as a fraction of each channel's std; needed by
        ``"discrepancy"``, and when given it sets the channels' weights instead of
        estimating them. Formerly ``noise_level`` (still taken, deprecated).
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

    Notes
    -----
    The solve runs on one BLAS thread when its largest matrix is small
    (:func:`largest_matrix`, :func:`railmc.resources.blas_threads_for`), as a study's
    workers run it: the same bits, and no fight with another process's BLAS threads.

    Raises
    ------
    ValueError
        A measured channel that is constant (a dead sensor), which no weight fits.

    Warns
    -----
    ConvergenceWarning
        Once for each stage that ended at its cap (conjugate gradients, the preconditioner's
        or the posterior samples' solve, a weight search at its grid's edge), with the
        message the result's ``stopped_short`` records.
    """
    settings = settings or LSParams()
    regularisation = check_regularisation(regularisation)
    if solver not in LS_SOLVERS:
        raise ValueError(f"solver must be one of {LS_SOLVERS}, got {solver!r}")
    if regularisation == "discrepancy" and assumed_noise is None:
        raise ValueError("regularisation 'discrepancy' needs the noise assumed (assumed_noise, a fraction of "
                         "the signal's std)")
    measured = np.atleast_2d(np.asarray(measured, dtype=float))
    residual = measured - response.offset()
    channel_std = measured[:, response.observed].std(axis=1)
    flat = np.flatnonzero(~(channel_std > 0))
    if flat.size:
        raise ValueError(f"measured channel {int(flat[0])} is constant ({measured[flat[0], 0]:.6g} at every step): "
                         "least squares weighs each channel by its spread and has nothing to fit (a dead sensor?)")
    Q, rank_Q = prior_precision(settings, response.n_unknowns, response.model.layout.dx, anchored, end)
    with blas_threads_for(largest_matrix(response.n_unknowns, solver, settings)):
        if solver == "dense":
            result = _solve_dense(response, residual, channel_std, Q, rank_Q, regularisation=regularisation,
                                  assumed_noise=assumed_noise, settings=settings)
        else:
            result = _solve_cg(response, residual, channel_std, Q, regularisation=regularisation,
                               assumed_noise=assumed_noise, anchored=anchored, end=end, settings=settings, seed=seed,
                               search_skip=search_skip)
    for message in result.stopped_short:
        warnings.warn(message, ConvergenceWarning, stacklevel=3)  # past renamed_keywords' wrapper, to the caller
    return result
