"""The Monte Carlo convergence of a study's estimates: running statistics, bootstrap intervals, tests needed.

Oracles: numpy's cumulative mean and median, scipy's t-interval of a normal mean, the
normal approximation of the tests a relative half-width needs, and the cases listed by hand.
"""
import math
import time

import numpy as np
import pytest
import xarray as xr
from scipy import stats

from railmc.studies import convergence as MC  # not its names: pytest would collect tests_needed as a test
from railmc.studies.convergence import DEFAULT_METRICS, MIN_TESTS, estimates_converged, running_statistics


def results(values, status=None, dims=("method", "uncertainty", "test"), status_dims=None, name="rms_error",
            **more):
    """A Dataset holding what the functions read of a store: a metric and ``status``."""
    values = np.asarray(values, dtype=float)
    status_dims = status_dims or tuple(d for d in dims if d != "method")
    if status is None:
        status = np.full([values.shape[dims.index(d)] for d in status_dims], "ok", dtype="<U8")
    data = {name: (dims, values, {"units": "mm"}), "status": (status_dims, np.asarray(status, dtype="<U8"))}
    data.update({k: (dims, np.asarray(v, dtype=float)) for k, v in more.items()})
    coords = {"test": np.arange(values.shape[-1])}
    if "method" in dims:
        coords["method"] = [f"m{i}" for i in range(values.shape[dims.index("method")])]
    return xr.Dataset(data, coords=coords)


def test_running_mean_and_median_are_numpys():
    x = np.random.default_rng(0).lognormal(0, 0.4, (3, 2, 15))
    ds = results(x)
    mean = running_statistics(ds, bootstrap=50)
    median = running_statistics(ds, statistic="median", bootstrap=50)
    n = np.arange(1, 16)
    np.testing.assert_allclose(mean["statistic"].values, np.cumsum(x, axis=-1) / n, rtol=1e-12)
    by_hand = np.stack([np.median(x[..., :k], axis=-1) for k in n], axis=-1)
    np.testing.assert_array_equal(median["statistic"].values, by_hand)
    assert mean["statistic"].dims == ("method", "uncertainty", "n_tests")
    assert list(mean["n_tests"].values) == list(n) and (mean["tests"] == 15).all()
    # the interval holds the statistic and narrows with the tests (on average)
    for run in (mean, median):
        assert (run["lo"] <= run["statistic"]).all() and (run["statistic"] <= run["hi"]).all()
        width = run["relative_half_width"].mean(("method", "uncertainty")).values
        assert width[-1] < width[4]
    np.testing.assert_allclose(mean["relative_half_width"], (mean["hi"] - mean["lo"]) / 2 / mean["statistic"])


@pytest.mark.parametrize("n", [50, 100])
def test_bootstrap_interval_of_a_normal_mean_is_the_t_interval(n):
    """The 90 % percentile bootstrap of a normal sample's mean against scipy's t-interval.

    The percentile bootstrap of the mean tends to ``mean +- z s_pop / sqrt(n)`` (s_pop with
    ddof=0), the t-interval is ``mean +- t_{n-1} s / sqrt(n)``: the bootstrap is narrower by
    ``z sqrt((n-1)/n) / t_{n-1}``, 2.9 % at n = 50 and 1.4 % at 100. Its own Monte Carlo
    error with 4000 resamples: a 5 % quantile's standard error is
    ``sqrt(0.05 * 0.95 / 4000) / phi(1.645) = 0.034`` of the resampled means' std, so
    ``0.034 / sqrt(2) / 1.645 = 1.4 %`` of the half-width. Allowed: the systematic part
    plus four standard errors, 8 %; the centre within 10 % of the half-width (4 errors).
    """
    x = np.random.default_rng(3).normal(10.0, 2.0, 100)
    run = running_statistics(results(x[None, None]), bootstrap=4000, seed=1)
    sample = x[:n]
    t_lo, t_hi = stats.t.interval(0.9, n - 1, loc=sample.mean(), scale=stats.sem(sample))
    lo, hi = (float(run[end].sel(n_tests=n).squeeze()) for end in ("lo", "hi"))
    t_half = (t_hi - t_lo) / 2
    assert (hi - lo) / 2 == pytest.approx(t_half, rel=0.08)
    assert abs((lo + hi) / 2 - sample.mean()) < 0.10 * t_half
    assert float(run["statistic"].sel(n_tests=n).squeeze()) == pytest.approx(sample.mean(), rel=1e-12)


def test_unusable_cases_are_left_out():
    rng = np.random.default_rng(4)
    x = rng.normal(5.0, 1.0, (2, 3, 12))
    status = np.full((3, 12), "ok", dtype="<U8")
    status[0, 8:] = "unused"  # a level with 8 tests
    status[1, [2, 5]] = "failed"
    status[2, 11] = "pending"
    x[:, 1, [2, 5]] = np.nan  # a failed case holds nothing
    x[1, 2, 3] = np.nan  # a method that failed on an ok case
    x[:, 0, 8:] = 99.0  # never read
    ds = results(x, status)
    run = running_statistics(ds, bootstrap=200, seed=7)
    for m in range(2):
        for i in range(3):
            kept = [x[m, i, j] for j in range(12) if status[i, j] == "ok" and np.isfinite(x[m, i, j])]
            cell = run.isel(method=m, uncertainty=i)
            assert int(cell["tests"]) == len(kept)
            assert int(cell["cases"]) == int((status[i] == "ok").sum())
            k = len(kept)
            np.testing.assert_allclose(cell["statistic"].values[:k], np.cumsum(kept) / np.arange(1, k + 1))
            assert np.isnan(cell["statistic"].values[k:]).all() and np.isnan(cell["lo"].values[k:]).all()
            # the same values alone, in a Dataset of one cell, give the same intervals: the unusable
            # cases and the other cells change nothing
            alone = running_statistics(results(np.asarray(kept)[None, None]), bootstrap=200, seed=7)
            np.testing.assert_array_equal(cell["lo"].values[:k], alone["lo"].values[0, 0])
            np.testing.assert_array_equal(cell["hi"].values[:k], alone["hi"].values[0, 0])
    assert run.sizes["n_tests"] == 11  # the most usable tests of any cell
    needed = MC.tests_needed(ds, bootstrap=200, seed=7)
    assert (needed["tests"].values == run["tests"].values).all()


def test_extra_leading_dims_are_kept():
    rng = np.random.default_rng(5)
    dims = ("noise", "speed_kmh", "method", "uncertainty", "test")
    x = rng.lognormal(0, 0.2, (2, 3, 2, 2, 9))
    status = np.full((2, 3, 2, 9), "ok", dtype="<U8")
    status[1, 2, 0, :4] = "failed"  # one factor cell's cases only
    ds = results(x, status, dims=dims)
    ds = ds.assign_coords(noise=[0.01, 0.03], speed_kmh=[100.0, 120.0, 150.0], uncertainty=[0.0, 0.1])
    run = running_statistics(ds, bootstrap=100)
    assert run["statistic"].dims == ("noise", "speed_kmh", "method", "uncertainty", "n_tests")
    assert list(run["speed_kmh"].values) == [100.0, 120.0, 150.0] and list(run["method"].values) == ["m0", "m1"]
    assert int(run["tests"].sel(noise=0.03, speed_kmh=150.0, uncertainty=0.0).min()) == 5
    assert (run["tests"].sum() == 2 * (2 * 3 * 2 * 9 - 4))
    one = dict(noise=1, speed_kmh=2, method=1, uncertainty=0)
    alone = running_statistics(ds.isel(one), bootstrap=100)  # a cell of no dim at all
    assert alone["statistic"].dims == ("n_tests",)
    np.testing.assert_array_equal(alone["hi"].values, run["hi"].isel(one).values[:5])
    np.testing.assert_allclose(alone["statistic"].values, np.cumsum(x[1, 2, 1, 0, 4:]) / np.arange(1, 6))
    needed = MC.tests_needed(ds, bootstrap=100)
    assert needed["tests_needed"].dims == ("noise", "speed_kmh", "method", "uncertainty")
    # a status without the factor dims applies to every factor cell
    flat = results(x, status[0, 0], dims=dims, status_dims=("uncertainty", "test"))
    assert (running_statistics(flat, bootstrap=10)["tests"] == 9).all()


def normal_cells(cells: int, tests: int, cv: float, seed: int) -> xr.Dataset:
    """``cells`` independent normal samples of mean 1 and std ``cv``, as a factor dim of one method and level."""
    x = np.random.default_rng(seed).normal(1.0, cv, (cells, 1, 1, tests))
    return results(x, dims=("noise", "method", "uncertainty", "test"))


def test_tests_needed_is_the_normal_approximation():
    """With std ``sigma`` and mean ``mu`` the half-width reaches ``h mu`` at ``n* = (z sigma / (h mu))^2``.

    n* = 24.3 here (z = 1.645, sigma/mu = 0.3, h = 0.1). A cell's crossing scatters with its
    sample's std and mean: ``n (s/sigma)^2 / (m/mu)^2``, a relative std of
    ``2 sqrt(1/(2n) + 0.09/n) = 0.31`` at n = 24, so the median of 100 cells has a standard
    error of ``1.2533 * 0.31 / 10 = 3.9 %``. The percentile bootstrap is narrower by
    ``sqrt((n-1)/n)`` (n* 4 % lower) and the tests needed are those from the last crossing on
    (higher): allowed 15 %, three errors and those biases.
    """
    ds = normal_cells(100, 80, 0.3, seed=10)
    n_star = (stats.norm.ppf(0.95) * 0.3 / 0.1) ** 2
    run = running_statistics(ds)
    needed = MC.tests_needed_from(run, half_width=0.1)
    assert needed["met"].all() and not needed["estimated"].any()
    assert float(needed["tests_needed"].median()) == pytest.approx(n_star, rel=0.15)
    # met from tests_needed on, at every n up to the tests the study has; not at the n just before
    for c in range(0, 100, 9):
        n = int(needed["tests_needed"].isel(noise=c).squeeze())
        width = run["relative_half_width"].isel(noise=c).squeeze().values
        assert (width[n - 1:] <= 0.1).all() and (n == MIN_TESTS or width[n - 2] > 0.1)
    assert all(str(note).startswith("met from") for note in needed["note"].values.ravel())


def test_tests_needed_extrapolates_when_the_target_is_not_met():
    """12 tests of the cells above: the estimate is ``ceil(12 (reached/h)^2)`` and its median about n*.

    Its expected median is n* times the bootstrap's ``(n-1)/n = 0.917`` and the median of
    ``chi2_11 / 11``, 0.94: 0.86 n*. A cell's estimate scatters by ``sqrt(2/11 + 4 * 0.09/12)
    = 0.46``; the median of 100, by 5.8 %: allowed 20 % (3.4 errors). Extrapolating
    ``(reached/h)`` unsquared would give 0.65 n*.
    """
    ds = normal_cells(100, 12, 0.3, seed=11)
    n_star = (stats.norm.ppf(0.95) * 0.3 / 0.1) ** 2
    needed = MC.tests_needed(ds, half_width=0.1)
    guessed = needed["estimated"].values
    assert guessed.sum() > 50 and not (guessed & needed["met"].values).any()
    reached = needed["relative_half_width"].values[guessed]
    np.testing.assert_array_equal(needed["tests_needed"].values[guessed], np.ceil(12 * (reached / 0.1) ** 2))
    assert (needed["tests_needed"].values[guessed] > 12).all()
    assert float(needed["tests_needed"].median()) == pytest.approx(0.86 * n_star, rel=0.20)
    notes = needed["note"].values[guessed]
    assert all(str(note).startswith("estimate: 12 tests reach") for note in notes)


def test_tests_needed_of_few_tests_and_of_none():
    x = np.array([[[1.0, 1.0, 1.0, np.nan, np.nan]]])
    status = np.array([["ok", "ok", "ok", "failed", "unused"]])
    needed = MC.tests_needed(results(x, status), bootstrap=50)
    cell = needed.isel(method=0, uncertainty=0)
    # three identical values: a half-width of 0, but fewer than MIN_TESTS
    assert float(cell["relative_half_width"]) == 0 and not bool(cell["met"]) and bool(cell["estimated"])
    assert float(cell["tests_needed"]) == MIN_TESTS and f"fewer than {MIN_TESTS} tests" in str(cell["note"].values)
    status[0, :3] = "failed"
    cell = MC.tests_needed(results(x, status), bootstrap=50).isel(method=0, uncertainty=0)
    assert int(cell["tests"]) == 0 and np.isnan(float(cell["tests_needed"])) and not bool(cell["met"])
    assert str(cell["note"].values) == "no usable test"
    # the target is met once MIN_TESTS tests have it: identical values need just those
    same = results(np.full((1, 1, 8), 2.0))
    assert float(MC.tests_needed(same, bootstrap=20)["tests_needed"].squeeze()) == MIN_TESTS
    assert float(MC.tests_needed(same, bootstrap=20, min_tests=2)["tests_needed"].squeeze()) == 2


def test_estimates_converged():
    rng = np.random.default_rng(12)
    tight = rng.normal(1.0, 0.02, (2, 3, 10))
    loose = rng.normal(1.0, 0.5, (2, 3, 10))
    ds = results(tight, ssd_error=tight**2, D1_error_std=np.full(tight.shape, np.nan))
    assert estimates_converged(ds, ["rms_error", "ssd_error"])
    # D1 is defined on no case (a short section): it does not hold the study back
    assert estimates_converged(ds, DEFAULT_METRICS)
    assert estimates_converged(ds, "rms_error", half_width=0.1, bootstrap=100)
    assert not estimates_converged(results(tight, ssd_error=loose), ["rms_error", "ssd_error"])
    assert not estimates_converged(ds, ["rms_error"], half_width=0.001)
    status = np.full((3, 10), "ok", dtype="<U8")
    status[2] = "failed"  # a level without any ok case needs tests
    assert not estimates_converged(results(tight, status), ["rms_error"])
    status[2, :2] = "pending"
    assert not estimates_converged(results(tight, status), ["rms_error"])


@pytest.mark.parametrize("call, match", [
    (lambda ds: running_statistics(ds, statistic="mode"), r"^statistic must be one of mean, median, got 'mode'$"),
    (lambda ds: running_statistics(ds, confidence=1.0), r"^confidence must be a number in \(0, 1\), got 1.0$"),
    (lambda ds: running_statistics(ds, bootstrap=0), r"^bootstrap \(resamples\) must be an int >= 1, got 0$"),
    (lambda ds: running_statistics(ds, "rms"), r"^metric must be a variable of the Dataset over 'test' "
                                               r"\(rms_error\), got 'rms'$"),
    (lambda ds: MC.tests_needed(ds, half_width=0), r"^half_width \(the target relative half-width\) must be a number "
                                                r"> 0, got 0$"),
    (lambda ds: MC.tests_needed(ds, min_tests=0), r"^min_tests must be an int >= 1, got 0$"),
    (lambda ds: estimates_converged(ds, []), r"^metrics must name at least one metric of the Dataset$"),
    (lambda ds: running_statistics(ds.drop_vars("status")), r"^the Dataset has no status over 'test'"),
])
def test_bad_options_are_refused_in_one_line(call, match):
    with pytest.raises(ValueError, match=match):
        call(results(np.ones((1, 1, 4))))


def test_running_is_reused_and_costs_little():
    """3 levels x 20 tests x 6 methods, three metrics: well under a second each way (measured 0.07 s and 0.01 s)."""
    rng = np.random.default_rng(13)
    x = rng.lognormal(0, 0.05, (6, 3, 20))  # every cell met: nothing cut short
    ds = results(x, ssd_error=x**2, D1_error_std=0.5 * x)
    start = time.perf_counter()
    needed = [MC.tests_needed(ds, metric) for metric in DEFAULT_METRICS]
    assert time.perf_counter() - start < 1.0 and all(n["met"].all() for n in needed)
    start = time.perf_counter()
    assert estimates_converged(ds)
    assert time.perf_counter() - start < 1.0
    running = running_statistics(ds, "ssd_error", seed=2)
    direct = MC.tests_needed(ds, "ssd_error", seed=2, half_width=0.2)
    xr.testing.assert_identical(MC.tests_needed_from(running, 0.2), direct)
    assert direct.attrs["metric"] == "ssd_error" and direct.attrs["half_width"] == 0.2
    assert math.isclose(direct.attrs["confidence"], 0.9)


def test_estimates_converged_is_every_cell_met():
    """Drawing the last interval alone gives what the running statistics' tests_needed say, cell by cell."""
    rng = np.random.default_rng(14)
    for trial in range(6):
        x = rng.lognormal(0, 0.08 + 0.02 * trial, (3, 2, 16))
        status = np.where(rng.random((2, 16)) < 0.15, "failed", "ok")
        ds = results(x, status)
        for half_width in (0.03, 0.05, 0.08):
            needed = MC.tests_needed(ds, half_width=half_width, seed=trial)
            assert estimates_converged(ds, "rms_error", half_width, seed=trial) == bool(needed["met"].all())
    short = results(rng.lognormal(0, 0.01, (1, 1, 4)))  # narrow, but fewer than MIN_TESTS
    assert not estimates_converged(short, "rms_error") and estimates_converged(short, "rms_error", min_tests=4)


@pytest.mark.parametrize("statistic", ["mean", "median"])
def test_the_interval_is_that_of_the_documented_resamples(statistic):
    """Each n's resamples, drawn as the docstring says and taken by brute force, give the same interval."""
    from railmc.seeding import child_seed

    x = np.random.default_rng(15).lognormal(0, 0.5, 9)
    x[3] = x[5]  # a tie
    run = running_statistics(results(x[None, None]), statistic=statistic, bootstrap=300, seed=4)
    stat = np.mean if statistic == "mean" else np.median
    for n in range(1, 10):
        draws = np.random.default_rng(child_seed(4, n)).integers(0, n, size=(300, n))
        resampled = stat(np.sort(x[:n])[draws], axis=1)
        lo, hi = np.quantile(resampled, [0.05, 0.95])
        assert float(run["lo"].sel(n_tests=n).squeeze()) == pytest.approx(lo, rel=1e-12)
        assert float(run["hi"].sel(n_tests=n).squeeze()) == pytest.approx(hi, rel=1e-12)
    # the order of the tests moves the running statistic, not the interval of all of them
    back = running_statistics(results(x[::-1][None, None]), statistic=statistic, bootstrap=300, seed=4)
    np.testing.assert_allclose(back["hi"].isel(n_tests=-1), run["hi"].isel(n_tests=-1), rtol=1e-12)
