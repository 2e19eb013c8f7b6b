"""A study's own property draws: distributions, Gaussian copula, designs, and their refusals.

The oracles are independent of the code under test: the moments of each distribution from
its definition (a truncated normal's by numerical integration of the normal density), the
copula's Spearman correlation from (6/pi) asin(rho/2), stratification counted by hand.
"""
import math
import warnings

import numpy as np
import pytest
from scipy.integrate import trapezoid

from railmc import TrackParams, VehicleParams
from railmc.inference.uncertainty import (
    PropertyDistribution,
    apply_properties,
    correlation_matrix,
    design_points,
    design_row,
    draw_properties,
    perturb,
)

N = 4000
P = 1.0e6  # a nominal value (N/m)


def draws(dist, uncertainty=0.1, nominal=P, seed=3):
    points = design_points("random", N, 1, seed)
    return draw_properties(points, [dist], [nominal], uncertainty)[:, 0]


def assert_moments(x, mean, std, rel_std=0.05):
    """Sample mean within 4 standard errors, sample std within ``rel_std`` (4000 draws: ~1-2 % sampling error)."""
    assert abs(x.mean() - mean) < 4 * std / math.sqrt(x.size), (x.mean(), mean)
    assert x.std() == pytest.approx(std, rel=rel_std)


def truncated_normal_moments(mean, std, low, high):
    """Mean and std of N(mean, std^2) truncated to [low, high], by integrating the density on a fine grid."""
    lo, hi = max(low, mean - 12 * std), min(high, mean + 12 * std)
    x = np.linspace(lo, hi, 200_001)
    w = np.exp(-0.5 * ((x - mean) / std) ** 2)
    m = trapezoid(x * w, x) / trapezoid(w, x)
    v = trapezoid((x - m) ** 2 * w, x) / trapezoid(w, x)
    return m, math.sqrt(v)


def test_normal_is_the_levels_relative_normal_truncated_to_positive_values():
    x = draws(PropertyDistribution(), uncertainty=0.1)
    assert_moments(x, P, 0.1 * P)
    # at a wide level the truncation at 0 shows: the oracle integrates the truncated density
    wide = draws(PropertyDistribution(), uncertainty=0.6)
    assert (wide > 0).all()
    assert_moments(wide, *truncated_normal_moments(P, 0.6 * P, 0.0, np.inf))
    # an own std, relative or absolute (in the property's units), whatever the level
    assert_moments(draws(PropertyDistribution(std=0.2), uncertainty=0.05), P, 0.2 * P)
    assert_moments(draws(PropertyDistribution(std=5e4, relative=False), uncertainty=0.3), P, 5e4)


def test_lognormal_has_its_mean_at_the_nominal_value():
    s = 0.3
    x = draws(PropertyDistribution("lognormal", std=s), uncertainty=0.05)
    assert (x > 0).all()
    assert_moments(x, P, s * P, rel_std=0.08)  # heavier tail: a wider sampling error of the std
    # its median is below: P / sqrt(1 + s^2) (4.3 % below P, many standard errors of the median)
    assert np.median(x) == pytest.approx(P / math.sqrt(1 + s**2), rel=0.015)
    assert abs(np.median(x) - P) > 0.03 * P
    # without an own std: the level's
    assert_moments(draws(PropertyDistribution("lognormal"), uncertainty=0.1), P, 0.1 * P)


def test_uniform_within_its_bounds():
    x = draws(PropertyDistribution("uniform", low=0.8, high=1.2), uncertainty=0.05)
    assert x.min() >= 0.8 * P and x.max() <= 1.2 * P
    assert x.min() < 0.801 * P and x.max() > 1.199 * P  # it fills them
    assert_moments(x, P, 0.4 * P / math.sqrt(12))
    # absolute bounds, and bounds derived from a std: mean +- sqrt(3) std, the same std
    a = draws(PropertyDistribution("uniform", low=9e5, high=1.3e6, relative=False))
    assert a.min() >= 9e5 and a.max() <= 1.3e6
    assert_moments(a, 1.1e6, 4e5 / math.sqrt(12))
    b = draws(PropertyDistribution("uniform"), uncertainty=0.1)
    assert b.min() >= (1 - math.sqrt(3) * 0.1) * P and b.max() <= (1 + math.sqrt(3) * 0.1) * P
    assert_moments(b, P, 0.1 * P)


@pytest.mark.parametrize("low,high", [(0.9, 1.1), (None, 1.02), (0.97, None)])
def test_truncated_normal_within_its_bounds(low, high):
    x = draws(PropertyDistribution("truncated_normal", std=0.05, low=low, high=high))
    lo, hi = (low or 0.0) * P, (high or np.inf) * P
    assert x.min() >= lo and x.max() <= hi
    assert_moments(x, *truncated_normal_moments(P, 0.05 * P, lo, hi))


def test_level_zero_keeps_the_nominal_values_and_an_own_spread_is_the_same_at_every_level():
    dists = [PropertyDistribution("lognormal", std=0.2), PropertyDistribution(), PropertyDistribution("uniform")]
    points = design_points("lhs", 16, 3, 8)
    nominal = [1.0, 2.0, 3.0]
    np.testing.assert_array_equal(draw_properties(points, dists, nominal, 0.0), np.tile(nominal, (16, 1)))
    at5, at10 = (draw_properties(points, dists, nominal, u) for u in (0.05, 0.10))
    np.testing.assert_array_equal(at5[:, 0], at10[:, 0])  # its own std
    assert not np.allclose(at5[:, 1:], at10[:, 1:])  # the level's


def test_the_gaussian_copula_gives_the_spearman_correlation_of_its_rho():
    from scipy.stats import spearmanr

    names = ["kpw", "ks", "mb"]
    corr = correlation_matrix(names, [["kpw", "ks", 0.6], ["mb", "kpw", -0.4]])
    np.testing.assert_array_equal(corr, [[1, 0.6, -0.4], [0.6, 1, 0], [-0.4, 0, 1]])
    dists = [PropertyDistribution("lognormal", std=0.3), PropertyDistribution("uniform", low=0.5, high=1.5),
             PropertyDistribution("truncated_normal", std=0.1, high=1.05)]
    x = draw_properties(design_points("random", N, 3, 21), dists, [1.0, 2.0, 3.0], 0.1, correlation=corr,
                        properties=names)
    rho_s = spearmanr(x).statistic
    target = 6 / np.pi * np.arcsin(corr / 2)  # the copula's rank correlation, whatever the margins
    np.testing.assert_allclose(rho_s, target, atol=0.05)  # sampling error of Spearman's rho ~ 1/sqrt(N)
    # the margins are still their own: uniform within its bounds, truncated normal below its high
    assert 1.0 <= x[:, 1].min() and x[:, 1].max() <= 3.0 and x[:, 2].max() <= 3.15
    assert_moments(x[:, 1], 2.0, 2.0 / math.sqrt(12))


def test_latin_hypercube_one_point_per_stratum_per_dimension():
    n, dims = 12, 4
    points = design_points("lhs", n, dims, np.random.SeedSequence(5))
    for k in range(dims):
        np.testing.assert_array_equal(np.sort(np.floor(points[:, k] * n)), np.arange(n))
    # rows of a level: its declared tests are this block; the next batch of n tests another whole LHS
    rows = np.array([design_row("lhs", j, n, dims, np.random.SeedSequence(5)) for j in range(2 * n)])
    np.testing.assert_array_equal(rows[:n], points)
    assert not np.allclose(rows[n:], points)
    for k in range(dims):
        np.testing.assert_array_equal(np.sort(np.floor(rows[n:, k] * n)), np.arange(n))
    # a block differs with its seed
    assert not np.allclose(design_points("lhs", n, dims, 6), points)


def test_sobol_rows_are_one_sequence_whatever_the_number_of_tests():
    seed = np.random.SeedSequence(9)
    first = design_points("sobol", 8, 3, seed)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no balance warning for a number of tests that is not a power of 2
        more = design_points("sobol", 40, 3, seed)
    np.testing.assert_array_equal(more[:8], first)
    rows = np.array([design_row("sobol", j, 8, 3, seed) for j in range(40)])
    np.testing.assert_array_equal(rows, more)
    # 2^m points of a (scrambled) Sobol' net: one in each of the 2^m strata of every dimension
    for k in range(3):
        np.testing.assert_array_equal(np.sort(np.floor(more[:32, k] * 32)), np.arange(32))
    assert not np.allclose(design_points("sobol", 8, 3, np.random.SeedSequence(10)), first)
    # a seed that has spawned before gives the same points (the engine spawns from a copy)
    seed.spawn(3)
    np.testing.assert_array_equal(design_points("sobol", 8, 3, seed), first)


def test_apply_properties_sets_the_values_and_records_them_as_perturb_does():
    vehicle, track = VehicleParams(), TrackParams()
    v, t, rec = perturb(vehicle, track, 0.1, ["kpw", "kp"], seed=4)
    v2, t2, rec2 = apply_properties(vehicle, track, ["kpw", "kp"], rec.values, 0.1)
    assert (v2, t2) == (v, t)
    assert rec2.identical(rec)
    with pytest.raises(ValueError, match="one value per property"):
        apply_properties(vehicle, track, ["kpw", "kp"], [1.0])


@pytest.mark.parametrize("kwargs,message", [
    ({"distribution": "gamma"},
     r"distribution must be one of \['normal', 'lognormal', 'uniform', 'truncated_normal'\], got 'gamma'"),
    ({"std": 0.0}, "std must be > 0"),
    ({"std": float("inf")}, "std must be a finite number"),
    ({"std": "0.1"}, "std must be a number"),
    ({"relative": "yes"}, "relative must be true or false"),
    ({"distribution": "uniform", "low": -0.1, "high": 1.0}, r"low must be >= 0 \(drawn values are positive\)"),
    ({"distribution": "uniform", "low": 1.2, "high": 0.8}, "low must be < high"),
    ({"distribution": "uniform", "low": 0.8}, "takes both low and high, or neither"),
    ({"distribution": "uniform", "low": 0.8, "high": 1.2, "std": 0.1}, "low and high, or std, not both"),
    ({"distribution": "lognormal", "high": 1.2}, "low and high bound a 'uniform' or 'truncated_normal'"),
    ({"distribution": "normal", "low": 0.5}, "not 'normal'"),
    ({"distribution": "truncated_normal"}, "takes low, high or both"),
    ({"relative": False}, "relative = false applies to std, low and high"),
])
def test_a_bad_distribution_is_refused_naming_the_field(kwargs, message):
    with pytest.raises((ValueError, TypeError), match=message):
        PropertyDistribution(**kwargs)


@pytest.mark.parametrize("dist,nominal,message", [
    (PropertyDistribution("lognormal", std=10.0, relative=False), 0.0, "a lognormal needs a nominal value > 0"),
    (PropertyDistribution(), 0.0, "the level's relative std"),
    (PropertyDistribution("uniform", std=0.7), 1.0, r"reaches .* < 0: give low and high"),
    (PropertyDistribution("truncated_normal", std=0.01, low=2.0), 1.0, "hold no probability"),
])
def test_a_distribution_the_nominal_value_cannot_carry_is_refused_naming_the_property(dist, nominal, message):
    with pytest.raises(ValueError, match=f"kpw: .*{message}"):
        draw_properties([[0.5]], [dist], [nominal], 0.1, properties=["kpw"])


@pytest.mark.parametrize("pairs,message", [
    ([["kpw", "mb", 0.5]], r"names 'mb', which is not drawn; drawn: \['kpw', 'ks', 'cs'\]"),
    ([["kpw", "kpw", 0.5]], "pairs 'kpw' with itself"),
    ([["kpw", "ks", 1.0]], "rho of entry .* must be > -1 and < 1"),
    ([["kpw", "ks", -1.5]], "must be > -1 and < 1"),
    ([["kpw", "ks", 0.2], ["ks", "kpw", 0.2]], "a second time"),
    ([["kpw", "ks", 0.9], ["ks", "cs", 0.9], ["kpw", "cs", -0.9]], "not positive definite"),
    ([["kpw", "ks"]], r"a correlation entry is \[name, name, rho\]"),
])
def test_a_bad_correlation_is_refused(pairs, message):
    with pytest.raises(ValueError, match=message):
        correlation_matrix(["kpw", "ks", "cs"], pairs)


def test_bad_designs_and_points_are_refused():
    with pytest.raises(ValueError, match=r"design must be one of \['random', 'lhs', 'sobol'\]"):
        design_points("grid", 4, 2, 0)
    with pytest.raises(ValueError, match="n must be an int >= 1"):
        design_points("lhs", 0, 2, 0)
    with pytest.raises(ValueError, match="its block must be 0"):
        design_points("sobol", 4, 2, 0, block=1)
    with pytest.raises(ValueError, match="block_size must be an int >= 1"):
        design_row("lhs", 3, 0, 2, 0)
    with pytest.raises(ValueError, match="unit cube"):
        draw_properties([[1.5]], [PropertyDistribution()], [1.0], 0.1)
    with pytest.raises(ValueError, match=r"points must be \(n, 2\)"):
        draw_properties([[0.5]], [PropertyDistribution()] * 2, [1.0, 1.0], 0.1)
    with pytest.raises(ValueError, match="positive definite"):
        draw_properties([[0.5, 0.5]], [PropertyDistribution()] * 2, [1.0, 1.0], 0.1, correlation=[[1, 2], [2, 1]])
    with pytest.raises(ValueError, match="uncertainty"):
        draw_properties([[0.5]], [PropertyDistribution()], [1.0], 1.0)
