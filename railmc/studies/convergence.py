"""How many tests a Monte Carlo study's answers need: the convergence of its estimates.

A study's answer at one uncertainty level is a statistic (the mean or the median) of a
metric over that level's tests, one per method; the store's leading factor dims, if any,
make more such cells. How many tests an answer needs is itself a result: this module
gives, per cell (every dim of the metric but ``test``), the statistic of the first ``n``
usable tests for every ``n``, its percentile-bootstrap interval, the interval's relative
half-width, and the tests the study needs for that half-width to reach a target.

This is not the solvers' convergence. A store's ``converged`` and ``convergence_note``
variables (and :func:`railmc.studies.runner.convergence_summary`, the report's "solver
convergence" line) say whether one inference's solver stopped at its iteration cap on one
case; nothing here reads them. Here a cell's estimate has converged when its interval is
narrow enough (:func:`estimates_converged`).

- :func:`running_statistics`: the running statistic of a metric and its interval, over a
  dim ``n_tests``;
- :func:`tests_needed` (:func:`tests_needed_from` of a running Dataset): per cell, the
  usable tests, the half-width they reach, whether the target is met and the tests needed
  (met: the first ``n`` from which it stays met; not met: an extrapolation, flagged as an
  estimate);
- :func:`estimates_converged`: whether every cell of every metric meets the target (drawing
  the interval of all the tests alone, for a run that asks after each batch of tests).

Cost: the running statistics draw ``bootstrap`` resamples of every ``n``, so they grow with
the square of the tests (a metric of 6 methods x 3 levels: about 0.03 s with 20 tests, 1 s
with 200, on one core); :func:`estimates_converged` grows with the tests alone (0.01 s for
three metrics of 20 tests, 0.05 s of 200).

A test is usable in a cell when its case's ``status`` is ``ok`` and the metric is finite
there (a method that failed on an ok case leaves NaN): failed, pending and unused cases and
NaN values are left out, and the usable tests are taken in test order. The functions are
pure: they read ``status`` and the metric from a Dataset (a study's store, see
:data:`railmc.studies.schema.STUDY`, or any Dataset holding both with a dim ``test``) and
return new Datasets.
"""
from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np
import xarray as xr

from ..seeding import check_seed, child_seed, describe_seed

__all__ = ["DEFAULT_METRICS", "DEFAULT_HALF_WIDTH", "DEFAULT_CONFIDENCE", "DEFAULT_BOOTSTRAP", "MIN_TESTS",
           "STATISTICS", "TEST_DIM", "RUNNING_DIM", "running_statistics", "tests_needed", "tests_needed_from",
           "estimates_converged"]

#: The metrics whose estimates a study is asked to converge, the report's primary one first.
DEFAULT_METRICS = ("rms_error", "D1_error_std", "ssd_error")
#: The target relative half-width of an estimate's interval: (hi - lo) / 2 / |statistic|.
DEFAULT_HALF_WIDTH = 0.10
#: The confidence of the percentile-bootstrap interval.
DEFAULT_CONFIDENCE = 0.90
#: Bootstrap resamples per cell and number of tests.
DEFAULT_BOOTSTRAP = 1000
#: Fewest usable tests whose interval may count as met: the percentile bootstrap of fewer tests is
#: too narrow to trust (at 90 %, that of 2 tests is the interval between them, that of 1 a point).
MIN_TESTS = 5
#: The statistics of a cell's tests.
STATISTICS = ("mean", "median")
#: The dim of the tests in a store, and the dim of the number of tests in a running Dataset.
TEST_DIM, RUNNING_DIM = "test", "n_tests"


def _check(ds: xr.Dataset, metric: str, statistic: str, confidence: float, bootstrap: int) -> None:
    if not isinstance(ds, xr.Dataset):
        raise TypeError(f"expected an xarray.Dataset (a study's store), got {type(ds).__name__}")
    if "status" not in ds or TEST_DIM not in ds["status"].dims:
        raise ValueError(f"the Dataset has no status over {TEST_DIM!r}: it is not a study's results")
    if metric not in ds.data_vars or TEST_DIM not in ds[metric].dims:
        names = sorted(str(n) for n, v in ds.data_vars.items() if TEST_DIM in v.dims and v.dtype.kind == "f")
        raise ValueError(f"metric must be a variable of the Dataset over {TEST_DIM!r} ({', '.join(names)}), "
                         f"got {metric!r}")
    if statistic not in STATISTICS:
        raise ValueError(f"statistic must be one of {', '.join(STATISTICS)}, got {statistic!r}")
    if not (isinstance(confidence, (int, float)) and 0 < confidence < 1):
        raise ValueError(f"confidence must be a number in (0, 1), got {confidence!r}")
    if isinstance(bootstrap, bool) or not isinstance(bootstrap, (int, np.integer)) or bootstrap < 1:
        raise ValueError(f"bootstrap (resamples) must be an int >= 1, got {bootstrap!r}")


def _check_target(half_width: float, min_tests: int) -> None:
    if not (isinstance(half_width, (int, float)) and not isinstance(half_width, bool) and half_width > 0
            and math.isfinite(half_width)):
        raise ValueError(f"half_width (the target relative half-width) must be a number > 0, got {half_width!r}")
    if isinstance(min_tests, bool) or not isinstance(min_tests, (int, np.integer)) or min_tests < 1:
        raise ValueError(f"min_tests must be an int >= 1, got {min_tests!r}")


def _usable(ds: xr.Dataset, metric: str) -> tuple[xr.DataArray, xr.DataArray, xr.DataArray]:
    """The metric, its ok cases and its usable tests (ok and finite), broadcast to one another, ``test`` last."""
    values = ds[metric].astype(float)
    ok = ds["status"].astype(str) == "ok"
    values, ok = xr.broadcast(values, ok)
    dims = [d for d in values.dims if d != TEST_DIM] + [TEST_DIM]
    values, ok = values.transpose(*dims), ok.transpose(*dims)
    return values, ok, ok & np.isfinite(values)


def _cell_coords(values: xr.DataArray) -> dict:
    """The coordinates of the cells: every coordinate of ``values`` not along ``test``."""
    return {name: coord.variable for name, coord in values.coords.items() if TEST_DIM not in coord.dims}


def _bootstrap(ordered: np.ndarray, draws: np.ndarray, statistic: str) -> np.ndarray:
    """The statistic of each resample: ``ordered`` (cells, n) sorted along n, ``draws`` (resamples, n) indices into
    it -> (cells, resamples).

    Both statistics need only how often each value is drawn, the same for every cell: the
    means are one product with those counts, and the medians are the values at the middle
    ranks of each resample, found once for all cells from the counts' running sums.
    """
    resamples, n = draws.shape
    counts = np.bincount((draws + n * np.arange(resamples)[:, None]).ravel(), minlength=resamples * n)
    counts = counts.reshape(resamples, n)
    if statistic == "mean":
        # einsum, not matmul: a multi-threaded BLAS is many times slower on a busy machine at these sizes
        return np.einsum("cn,rn->cr", ordered, counts.astype(float)) / n
    at_or_below = np.cumsum(counts, axis=1)  # drawn values at or below each of the ordered ones
    low = np.argmax(at_or_below >= (n + 1) // 2, axis=1)  # the middle ranks (the same one when n is odd)
    high = np.argmax(at_or_below >= n // 2 + 1, axis=1)
    return (ordered[:, low] + ordered[:, high]) / 2


def _compacted(ds: xr.Dataset, metric: str) -> tuple[xr.DataArray, xr.DataArray, np.ndarray, np.ndarray]:
    """The metric, its ok cases, each cell's usable values first in test order (cells, most usable; NaN after) and
    their counts."""
    values, ok, usable = _usable(ds, metric)
    v = np.asarray(values.values, dtype=float).reshape(-1, values.shape[-1])
    m = np.asarray(usable.values, dtype=bool).reshape(v.shape)
    order = np.argsort(~m, axis=1, kind="stable")  # the usable tests first, in test order
    count = m.sum(axis=1)
    n_max = int(count.max()) if count.size else 0
    have = np.arange(1, n_max + 1)[None, :] <= count[:, None]
    return values, ok, np.where(have, np.take_along_axis(v, order, axis=1)[:, :n_max], np.nan), count


def _interval(sample: np.ndarray, statistic: str, confidence: float, bootstrap: int,
              seed) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The statistic of each row of ``sample`` (cells, n) and its bootstrap interval, drawn by ``(seed, n)``."""
    k = sample.shape[1]
    point = sample.mean(axis=1) if statistic == "mean" else np.median(sample, axis=1)
    draws = np.random.default_rng(child_seed(seed, k)).integers(0, k, size=(bootstrap, k))
    alpha = (1 - confidence) / 2
    lo, hi = np.quantile(_bootstrap(np.sort(sample, axis=1), draws, statistic), [alpha, 1 - alpha], axis=1)
    return point, lo, hi


def running_statistics(ds: xr.Dataset, metric: str = DEFAULT_METRICS[0], statistic: str = "mean",
                       confidence: float = DEFAULT_CONFIDENCE, bootstrap: int = DEFAULT_BOOTSTRAP,
                       seed=0) -> xr.Dataset:
    """The statistic of a metric over the first ``n`` usable tests of each cell, for every ``n``, with its interval.

    Parameters
    ----------
    ds : xarray.Dataset
        A study's results (:func:`railmc.open_results`): ``status`` over (..., uncertainty,
        test) and ``metric`` over (..., method, uncertainty, test); any further leading dims
        are kept.
    metric : str
        The variable, e.g. ``rms_error`` (mm); see :data:`DEFAULT_METRICS`.
    statistic : {"mean", "median"}
        The statistic of a cell's tests.
    confidence : float
        Confidence of the percentile-bootstrap interval, in (0, 1).
    bootstrap : int
        Resamples (with replacement) of the first ``n`` usable tests, for each ``n``.
    seed : int or numpy.random.SeedSequence
        The resamples of ``n`` tests are ``numpy.random.default_rng(child_seed(seed,
        n)).integers(0, n, size=(bootstrap, n))`` (:func:`railmc.seeding.child_seed`),
        indices into a cell's first ``n`` usable values sorted ascending, the same draws in
        every cell: a cell's interval at ``n`` depends on those values and the seed alone,
        not on their order, the other cells nor the tests that follow (a study that adds
        tests keeps its earlier intervals).

    Returns
    -------
    xarray.Dataset
        Over the metric's dims but ``test``, and ``n_tests`` (1 to the most usable tests of
        any cell):

        - ``statistic``: the statistic of the first ``n`` usable tests (the metric's units);
        - ``lo``, ``hi``: the ``(1 -/+ confidence) / 2`` quantiles of the resampled
          statistics (linear interpolation);
        - ``relative_half_width``: ``(hi - lo) / 2 / |statistic|`` (1; inf at a statistic of 0);
        - ``tests``: the usable tests of each cell, and ``cases`` its ok cases, the metric
          finite or not (both without ``n_tests``).

        All four are NaN at an ``n`` beyond a cell's usable tests. Attributes ``metric``,
        ``statistic``, ``confidence``, ``bootstrap``, ``seed`` and ``units``.

    Raises
    ------
    ValueError
        A Dataset without ``status`` over ``test``, a metric it does not hold over
        ``test``, or an option out of range (naming it and its allowed values).
    """
    _check(ds, metric, statistic, confidence, bootstrap)
    seed = check_seed(seed)
    values, ok, compact, count = _compacted(ds, metric)
    cell_dims = list(values.dims[:-1])
    cell_shape = values.shape[:-1]
    n_max = compact.shape[1]
    n = np.arange(1, n_max + 1)
    point, lo, hi = (np.full(compact.shape, np.nan) for _ in range(3))
    for k in n:
        rows = np.flatnonzero(count >= k)
        point[rows, k - 1], lo[rows, k - 1], hi[rows, k - 1] = _interval(compact[rows, :k], statistic, confidence,
                                                                          bootstrap, seed)
    with np.errstate(divide="ignore", invalid="ignore"):
        relative = (hi - lo) / 2 / np.abs(point)

    dims = (*cell_dims, RUNNING_DIM)
    shape = (*cell_shape, n_max)
    units = ds[metric].attrs.get("units", "")
    where = f"the first n usable tests of {metric}"
    out = xr.Dataset(
        {"statistic": (dims, point.reshape(shape), {"units": units, "long_name": f"{statistic} of {where}"}),
         "lo": (dims, lo.reshape(shape), {"units": units, "long_name": f"{100 * confidence:g} % percentile-bootstrap "
                                                                       f"interval's lower end, {where}"}),
         "hi": (dims, hi.reshape(shape), {"units": units, "long_name": f"{100 * confidence:g} % percentile-bootstrap "
                                                                       f"interval's upper end, {where}"}),
         "relative_half_width": (dims, relative.reshape(shape),
                                 {"units": "1", "long_name": "(hi - lo) / 2 / |statistic|"}),
         "tests": (cell_dims, count.reshape(cell_shape), {"long_name": f"usable tests (ok, {metric} finite)"}),
         "cases": (cell_dims, np.asarray(ok.values, dtype=bool).sum(axis=-1),
                   {"long_name": f"ok cases (with {metric} finite or not)"})},
        coords={**_cell_coords(values), RUNNING_DIM: (RUNNING_DIM, n, {"long_name": "number of usable tests"})},
        attrs={"metric": metric, "statistic": statistic, "confidence": float(confidence), "bootstrap": int(bootstrap),
               "seed": describe_seed(seed), "units": units})
    return out


def tests_needed_from(running: xr.Dataset, half_width: float = DEFAULT_HALF_WIDTH, *,
                      min_tests: int = MIN_TESTS) -> xr.Dataset:
    """:func:`tests_needed` of a Dataset of :func:`running_statistics` (for a caller that also needs the latter)."""
    _check_target(half_width, min_tests)
    count = np.asarray(running["tests"].values, dtype=int)
    relative = np.asarray(running["relative_half_width"].values, dtype=float).reshape(count.size, -1)
    flat = count.ravel()
    n = np.asarray(running[RUNNING_DIM].values, dtype=int)
    last = np.maximum(flat - 1, 0)

    def at_all_tests(name):
        if n.size == 0:
            return np.full(flat.shape, np.nan)
        values = np.asarray(running[name].values, dtype=float).reshape(flat.size, -1)
        return np.where(flat > 0, values[np.arange(flat.size), last], np.nan)

    reached = at_all_tests("relative_half_width")
    # an n breaks the target when its interval is too wide or its tests too few; the tests needed are the
    # first n after the last that breaks it (a lucky narrow interval of a few tests does not count)
    breaks = ((~(relative <= half_width)) | (n[None, :] < min_tests)) & (n[None, :] <= flat[:, None])
    last_break = np.where(breaks.any(axis=1), n.size - np.argmax(breaks[:, ::-1], axis=1), 0) if n.size else \
        np.zeros(flat.shape, dtype=int)
    met = (flat >= 1) & (last_break < flat)
    needed = np.full(flat.shape, np.nan)
    needed[met] = last_break[met] + 1
    estimated = (flat >= 1) & ~met & np.isfinite(reached)
    with np.errstate(over="ignore", invalid="ignore"):
        guess = np.ceil(flat * (reached / half_width) ** 2)
    needed[estimated] = np.maximum(np.maximum(guess, flat + 1), min_tests)[estimated]
    notes = np.empty(flat.shape, dtype=object)
    for i in range(flat.size):
        if flat[i] == 0:
            notes[i] = "no usable test"
        elif met[i]:
            notes[i] = f"met from {int(needed[i])} tests on"
        elif estimated[i]:
            few = f"fewer than {min_tests} tests; " if flat[i] < min_tests else ""
            notes[i] = (f"estimate: {few}{flat[i]} tests reach {reached[i]:.3g}; {flat[i]} x ({reached[i]:.3g} / "
                        f"{half_width:g})^2, the half-width taken to fall as 1/sqrt(n)")
        else:
            notes[i] = "no estimate: the statistic is 0 or its interval not finite"
    shape = count.shape
    cell_dims = running["tests"].dims
    coords = {name: c.variable for name, c in running.coords.items() if RUNNING_DIM not in c.dims}
    units = running.attrs.get("units", "")
    out = xr.Dataset(
        {"cases": running["cases"].variable, "tests": running["tests"].variable,
         "statistic": (cell_dims, at_all_tests("statistic").reshape(shape), running["statistic"].attrs),
         "lo": (cell_dims, at_all_tests("lo").reshape(shape), running["lo"].attrs),
         "hi": (cell_dims, at_all_tests("hi").reshape(shape), running["hi"].attrs),
         "relative_half_width": (cell_dims, reached.reshape(shape),
                                 {"units": "1", "long_name": "relative half-width reached with every usable test"}),
         "met": (cell_dims, met.reshape(shape), {"long_name": f"relative half-width at most {half_width:g} with "
                                                              f"every usable test (and at least {min_tests})"}),
         "tests_needed": (cell_dims, needed.reshape(shape),
                          {"long_name": "usable tests needed for the target (NaN: no estimate)"}),
         "estimated": (cell_dims, estimated.reshape(shape),
                       {"long_name": "tests_needed is extrapolated, not reached: an estimate"}),
         "note": (cell_dims, notes.reshape(shape), {"long_name": "how tests_needed was found"})},
        coords=coords,
        attrs={**running.attrs, "half_width": float(half_width), "min_tests": int(min_tests), "units": units})
    return out


def tests_needed(ds: xr.Dataset, metric: str = DEFAULT_METRICS[0], half_width: float = DEFAULT_HALF_WIDTH, *,
                 statistic: str = "mean", confidence: float = DEFAULT_CONFIDENCE, bootstrap: int = DEFAULT_BOOTSTRAP,
                 seed=0, min_tests: int = MIN_TESTS) -> xr.Dataset:
    """Per cell: the usable tests, the relative half-width they reach, and the tests needed for ``half_width``.

    Parameters
    ----------
    ds, metric, statistic, confidence, bootstrap, seed
        As for :func:`running_statistics`.
    half_width : float
        The target relative half-width of the interval, ``(hi - lo) / 2 / |statistic|``
        (0.10: the statistic known to +-10 % at ``confidence``).
    min_tests : int
        Fewest usable tests whose interval may meet the target (:data:`MIN_TESTS`).

    Returns
    -------
    xarray.Dataset
        Over the metric's dims but ``test``:

        - ``cases``: the ok cases; ``tests``: the usable ones among them (the metric finite);
        - ``statistic``, ``lo``, ``hi``, ``relative_half_width``: those of every usable test;
        - ``met``: the target is met with every usable test (and at least ``min_tests``);
        - ``tests_needed``: when met, the first ``n`` from which the running interval meets
          the target at every ``n`` up to the tests the study has; when not, the estimate
          ``ceil(tests * (reached / half_width)^2)`` (at least ``tests + 1`` and
          ``min_tests``), from the half-width's fall as ``1/sqrt(n)``; NaN without any usable
          test, or at a statistic of 0;
        - ``estimated``: ``tests_needed`` is such an extrapolation;
        - ``note``: how ``tests_needed`` was found, in words.

        The attributes of :func:`running_statistics`, and ``half_width`` and ``min_tests``.
    """
    return tests_needed_from(running_statistics(ds, metric, statistic, confidence, bootstrap, seed), half_width,
                             min_tests=min_tests)


def estimates_converged(ds: xr.Dataset, metrics: Iterable[str] = DEFAULT_METRICS,
                        half_width: float = DEFAULT_HALF_WIDTH, *, statistic: str = "mean",
                        confidence: float = DEFAULT_CONFIDENCE, bootstrap: int = DEFAULT_BOOTSTRAP, seed=0,
                        min_tests: int = MIN_TESTS) -> bool:
    """Whether every cell of every metric meets the target half-width: the study has tests enough.

    Parameters
    ----------
    ds : xarray.Dataset
        A study's results (see :func:`running_statistics`).
    metrics : str or iterable of str
        The metrics (:data:`DEFAULT_METRICS`).
    half_width, statistic, confidence, bootstrap, seed, min_tests
        As for :func:`tests_needed`.

    Returns
    -------
    bool
        True when :func:`tests_needed` meets the target in every cell of every metric
        (``met``): a cell's interval of all its usable tests, at least ``min_tests``, is
        within ``half_width``. Only that interval is drawn (the same draws as there), so
        the cost grows with the tests, not with their square as the running statistics'.
        A cell without any ok case is not met (it needs tests); a cell whose ok cases all
        leave the metric NaN (a metric the study does not define, e.g. ``D1_error_std`` on
        a section shorter than 25 m) is passed over, since more tests would not define it.
        Not the solvers' convergence (the store's ``converged``): see the module.
    """
    metrics = [metrics] if isinstance(metrics, str) else list(metrics)
    if not metrics:
        raise ValueError("metrics must name at least one metric of the Dataset")
    _check_target(half_width, min_tests)
    seed = check_seed(seed)
    for metric in metrics:
        _check(ds, metric, statistic, confidence, bootstrap)
        _, ok, compact, count = _compacted(ds, metric)
        cases = np.asarray(ok.values, dtype=bool).reshape(count.size, -1).any(axis=1)
        if ((count == 0) & ~cases).any() or ((count > 0) & (count < min_tests)).any():
            return False
        for k in np.unique(count[count > 0]):
            point, lo, hi = _interval(compact[count == k, :k], statistic, confidence, bootstrap, seed)
            with np.errstate(divide="ignore", invalid="ignore"):
                if not ((hi - lo) / 2 / np.abs(point) <= half_width).all():
                    return False
    return True
