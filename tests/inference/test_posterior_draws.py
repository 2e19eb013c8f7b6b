"""Posterior draws of least squares (``infer(..., samples=K)``): perturb-then-optimise.

The oracle of the draws' spread is the dense solver's exact posterior std (its factored
normal matrix, no draw at all); the bounds are the sampling error of K draws: the sample
variance of K draws of one elevation is sigma^2 chi2(K - 1) / (K - 1), whose std is
sqrt(2 / (K - 1)) of sigma^2; averaged over correlated elevations it is no larger.
"""
import math

import numpy as np
import pytest

import railmc
from railmc.inference.entry import DRAWS_PER_MODEL, property_groups

K = 48


@pytest.fixture(scope="module")
def measured():
    return railmc.add_noise(railmc.simulate(railmc.fra_profile(20.0, track_class=4, seed=3)), 0.03, seed=1)


#: Least squares' conjugate gradients preconditioned by the circulant, as on a long record (a short one's stationary
#: model is a factored matrix), the posterior std from two samples (not read here)
CIRCULANT = railmc.LSParams(dense_unknowns=0, posterior_samples=2)


@pytest.fixture(scope="module")
def longer():
    return railmc.add_noise(railmc.simulate(railmc.fra_profile(40.0, track_class=4, seed=3)), 0.03, seed=1)


@pytest.fixture(scope="module")
def believed(longer):
    """Draws under the believed model, preconditioned by the circulant."""
    return railmc.infer(longer, method="least_squares", samples=2 * DRAWS_PER_MODEL, seed=5, ls=CIRCULANT)


@pytest.fixture(scope="module")
def dense(measured):
    """The exact posterior std, and the dense solver's own draws."""
    return railmc.infer(measured, method="least_squares", solver="dense", samples=K, seed=2)


@pytest.fixture(scope="module")
def drawn(measured):
    return railmc.infer(measured, method="least_squares", samples=K, seed=5)


def section(result):
    return slice(result.attrs["first_profile_scan"], result.attrs["last_profile_scan"] + 1)


def test_the_draws_spread_as_the_exact_posterior(drawn, dense):
    s = drawn["inferred_profile_samples"]
    assert s.dims == ("sample", "scan") and s.sizes["sample"] == K
    inside = section(drawn)
    rows = s.values[:, inside]
    exact = dense["inferred_profile_std"].values[inside]
    variance_ratio = rows.var(axis=0, ddof=1) / exact**2
    bound = 3.0 * math.sqrt(2.0 / (K - 1))  # 3 sampling std of one elevation's variance ratio
    assert abs(variance_ratio.mean() - 1.0) < bound, variance_ratio.mean()
    # a draw is centred on the mean: at each scan the draws' mean within 5 standard errors of it
    mean = drawn["inferred_profile"].values[inside]
    assert np.all(np.abs(rows.mean(axis=0) - mean) < 5.0 * exact / math.sqrt(K))
    # NaN where nothing is inferred, as the estimate
    nan = np.isnan(drawn["inferred_profile"].values)
    np.testing.assert_array_equal(np.isnan(s.values), np.broadcast_to(nan, s.shape))
    assert drawn.attrs["samples"] == K and drawn.attrs["property_uncertainty"] == 0.0
    assert (drawn["sample_iterations"].values >= 1).all()


def test_draws_of_the_dense_solver_spread_as_its_own_posterior(dense):
    inside = section(dense)
    ratio = dense["inferred_profile_samples"].values[:, inside].var(axis=0, ddof=1) / (
        dense["inferred_profile_std"].values[inside] ** 2)
    assert abs(ratio.mean() - 1.0) < 3.0 * math.sqrt(2.0 / (K - 1)), ratio.mean()


def test_draws_are_reproducible_from_the_seed(measured, drawn):
    again = railmc.infer(measured, method="least_squares", samples=K, seed=5)
    np.testing.assert_array_equal(again["inferred_profile_samples"].values, drawn["inferred_profile_samples"].values)
    other = railmc.infer(measured, method="least_squares", samples=4, seed=6)["inferred_profile_samples"].values
    assert not np.allclose(other[:, section(drawn)], drawn["inferred_profile_samples"].values[:4, section(drawn)])
    # the mean is the same with and without draws, bit for bit
    plain = railmc.infer(measured, method="least_squares", seed=5)
    np.testing.assert_array_equal(plain["inferred_profile"].values, drawn["inferred_profile"].values)


def test_property_uncertainty_widens_the_draws(measured):
    n = 12
    narrow = railmc.infer(measured, method="least_squares", samples=n, seed=5)
    wide = railmc.infer(measured, method="least_squares", samples=n, seed=5, property_uncertainty=0.1)
    inside = section(narrow)
    narrow_var = narrow["inferred_profile_samples"].values[:, inside].var(axis=0, ddof=1).mean()
    wide_var = wide["inferred_profile_samples"].values[:, inside].var(axis=0, ddof=1).mean()
    # the same perturbations of the data and the prior (the seed's): the properties alone widen them
    assert wide_var > 1.05 * narrow_var, (wide_var, narrow_var)
    values = wide["sample_property_value"]
    assert values.dims == ("sample", "drawn_property")
    assert list(values["drawn_property"].values) == list(railmc.inference.DEFAULT_PROPERTIES)
    nominal = np.array([getattr(railmc.VehicleParams(), p) if hasattr(railmc.VehicleParams(), p)
                        else getattr(railmc.TrackParams(), p) for p in values["drawn_property"].values])
    relative = values.values / nominal - 1.0
    assert 0.06 < relative.std() < 0.14  # drawn at 10 %: 8 properties x 12 draws


def test_draws_are_grouped_evenly_under_their_drawn_models():
    assert property_groups(16) == [DRAWS_PER_MODEL] * (16 // DRAWS_PER_MODEL)
    assert property_groups(16, 4) == [4, 4, 4, 4]
    assert property_groups(10, 4) == [4, 3, 3]  # ceil(10 / 4) models, the larger groups first
    assert property_groups(3, 4) == [3]
    assert property_groups(5, 1) == [1] * 5
    assert property_groups(0) == []


def test_draws_under_property_uncertainty_share_their_drawn_models(measured):
    n = 3 * DRAWS_PER_MODEL
    wide = railmc.infer(measured, method="least_squares", samples=n, seed=5, property_uncertainty=0.05)
    model = wide["sample_model"].values
    np.testing.assert_array_equal(model, np.repeat(np.arange(3), DRAWS_PER_MODEL))
    assert wide.attrs["property_draws"] == 3 and wide.attrs["draws_per_property_draw"] == DRAWS_PER_MODEL
    assert "mixture" in wide.attrs["samples_note"]
    values = wide["sample_property_value"].values
    for k in range(3):
        assert (values[model == k] == values[model == k][0]).all()  # one vehicle and track per group
    assert len({tuple(v) for v in values}) == 3  # each group its own
    # under the believed model no group is said
    narrow = railmc.infer(measured, method="least_squares", samples=2, seed=5)
    assert "sample_model" not in narrow and "property_draws" not in narrow.attrs


def test_a_vanishing_property_uncertainty_draws_what_the_believed_model_draws(longer, believed):
    """Drawn models 1e-9 off are the believed one: each group solved under its own preconditioner from the same
    standard normals (drawn at once, whatever the grouping) must give the believed model's draws, which take the
    mean's preconditioner in one group."""
    n = believed.sizes["sample"]
    drawn = railmc.infer(longer, method="least_squares", samples=n, seed=5, ls=CIRCULANT, property_uncertainty=1e-9)
    inside = section(believed)
    deviation = believed["inferred_profile_samples"].values[:, inside] - believed["inferred_profile"].values[inside]
    gap = drawn["inferred_profile_samples"].values[:, inside] - believed["inferred_profile_samples"].values[:, inside]
    # each solve stops at a relative residual of 1e-4 of its perturbation: far below 1e-2 of a draw's deviation
    assert np.sqrt(np.mean(gap**2)) < 1e-2 * np.sqrt(np.mean(deviation**2))
    assert drawn.attrs["property_draws"] == n // DRAWS_PER_MODEL


def test_draws_under_a_drawn_model_converge_as_fast_as_the_believed_models(longer, believed):
    """A model drawn 5 % off, preconditioned by its own stationary model, takes the believed draws' iterations (give
    or take one); preconditioned by the mean's it took 5-16 where the believed took 3."""
    drawn = railmc.infer(longer, method="least_squares", samples=believed.sizes["sample"], seed=5, ls=CIRCULANT,
                         property_uncertainty=0.05)
    assert drawn["sample_iterations"].values.max() <= believed["sample_iterations"].values.max() + 1, (
        drawn["sample_iterations"].values, believed["sample_iterations"].values)


def test_a_named_property_alone_is_drawn(measured):
    one = railmc.infer(measured, method="least_squares", samples=2, property_uncertainty=0.05, properties=["kp"])
    assert list(one["drawn_property"].values) == ["kp"]


@pytest.mark.parametrize("method", ["ce", "double_integration"])
def test_a_method_that_cannot_draw_refuses_samples(measured, method):
    with pytest.raises(ValueError, match=f"samples is an option of method 'least_squares', not of '{method}'"):
        railmc.infer(measured, method=method, samples=4)


@pytest.mark.parametrize("kwargs, message", [
    (dict(samples=-1), "samples must be an int >= 0"),
    (dict(samples=2.5), "samples must be an int >= 0"),
    (dict(property_uncertainty=0.05), "property_uncertainty is for the posterior draws: give samples > 0"),
    (dict(properties=["kp"]), "properties is for the posterior draws: give samples > 0"),
    (dict(samples=2, properties=["nonsense"]), "unknown property name"),
    (dict(samples=2, property_uncertainty=1.5), "property_uncertainty"),
])
def test_bad_draw_options_are_refused(measured, kwargs, message):
    with pytest.raises(ValueError, match=message):
        railmc.infer(measured, method="least_squares", **kwargs)
