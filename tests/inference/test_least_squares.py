"""Regularised least squares (model specification, section 10) against exact and dense answers."""
import dataclasses

import numpy as np
import pytest

import railmc
from railmc.inference import InferenceProblem
from railmc.inference.approximations import DenseProblem
from railmc.inference.least_squares import least_squares, prior_precision
from railmc.inference.quality import band_pass
from railmc.model.coupled import VTIModel
from railmc.model.irregularity import fra_profile
from railmc.params import LSParams, SimulationParams, TrackParams, VehicleParams

SIM = SimulationParams.from_kmh(150.0)


def measurement(length, seed=2, noise=None, noise_seed=0):
    clean = railmc.simulate(fra_profile(length, track_class=4, seed=seed), sim=SIM)
    return clean if noise is None else railmc.add_noise(clean, noise, seed=noise_seed)


def section(result):
    first, last = result.attrs["first_profile_scan"], result.attrs["last_profile_scan"]
    error = (result["inferred_profile"] - result["actual_profile"]).values[first:last + 1]
    std = result["inferred_profile_std"].values[first:last + 1] if "inferred_profile_std" in result else None
    return error, std, result["x"].values[first:last + 1]


def rms(v):
    return float(np.sqrt(np.mean(np.square(v))))


@pytest.fixture(scope="module")
def clean20():
    return measurement(20.0)


@pytest.mark.parametrize("solver", ["dense", "cg"])
def test_noise_free_record_is_recovered_exactly_with_known_ends(clean20, solver):
    result = railmc.infer(clean20, method="least_squares", ends="known", regularisation=1e-9, solver=solver)
    error, _, _ = section(result)
    assert rms(error) < 1e-6  # 1 um


def test_a_wheel_off_by_one_scan_spoils_the_recovery(clean20):
    """The same solve through a model whose second wheel stands one scan too far back."""
    problem = InferenceProblem.from_measurement(clean20)
    lay = problem.model.layout
    offsets = list(lay.wheel_offsets)
    offsets[1] += lay.dx
    shifted = VTIModel(dataclasses.replace(lay, wheel_offsets=tuple(offsets)), problem.model.vehicle,
                       problem.model.track, problem.model.contact, problem.model.sim)
    truth = clean20["profile"].values[problem.first:problem.last + 1]
    for model, bound in ((problem.model, 1e-6), (shifted, None)):
        response = dataclasses.replace(problem, model=model).record_response(ends="known")
        data = clean20["bogie_acceleration"].values[None, problem.first:response.data_last + 1]
        x = least_squares(response, data, regularisation=1e-9, end="known", solver="dense").estimate
        if bound is not None:
            assert rms(x - truth) < bound
        else:
            assert rms(x - truth) > 1e-4  # 0.1 mm: a hundred times the exact solve's bound


def test_linear_cost_solve_equals_the_dense_oracle():
    measured = measurement(20.0, noise=0.03, noise_seed=4)
    dense = railmc.infer(measured, method="least_squares", solver="dense")
    lam = float(dense["regularisation_weight"])
    cg = railmc.infer(measured, method="least_squares", solver="cg", regularisation=lam)
    scale = rms(measured["profile"].values)
    difference = section(cg)[0] - section(dense)[0]
    assert np.abs(difference).max() <= 1e-6 * scale
    # the weight searched on the banded approximation is the dense criterion's to a few per cent
    searched = float(railmc.infer(measured, method="least_squares", solver="cg")["regularisation_weight"])
    assert abs(np.log10(searched / lam)) < 0.05
    # posterior std: the stationary model's against the exact one
    ratio = section(cg)[1] / section(dense)[1]
    assert np.all(np.abs(ratio - 1) < 0.1), (ratio.min(), ratio.max())


def test_no_growth_where_the_causal_ce_blows_up():
    """The belief with the fastest CE error growth found (ksb +10 %, mba -10 %): CE grows, least squares does not.

    The growth lives at the response's zero near 0.87 m wavelength: fitted on the error below
    3 m, block by block (5 m blocks from 10 m on, past the known start's reach), as a rate per
    metre.
    """
    measured = measurement(50.0, seed=1, noise=0.03, noise_seed=7)
    nominal = TrackParams()
    track = dataclasses.replace(nominal, ksb=1.1 * nominal.ksb, mba=0.9 * nominal.mba)

    def rate(result):
        error, _, x = section(result)
        short = band_pass(error, x[1] - x[0], (0.0, 3.0))
        centres = np.arange(12.5, 50.0, 5.0)
        block = [rms(short[(x >= c - 2.5) & (x < c + 2.5)]) for c in centres]
        return float(np.polyfit(centres, np.log(block), 1)[0])

    ls = rate(railmc.infer(measured, method="least_squares", track=track))
    ce = rate(railmc.infer(measured, method="ce", track=track, seed=1))
    assert ce > 0.05, ce  # the CE's error grows by e^(0.05 x) or faster
    assert abs(ls) < 0.01, ls


def test_no_drift_over_a_kilometre():
    """1 km, 3 % noise: the D1 (3-25 m) error per 100 m block wanders but does not grow.

    The block just before the open end's last 20 m against the median block beyond the first
    (which the known start helps): at most twice it. The CE's error grows as e^(0.1 x) or
    faster, by orders of magnitude over 100 m.
    """
    length = 1000.0
    measured = measurement(length, seed=1, noise=0.03, noise_seed=10)
    result = railmc.infer(measured)
    error, _, x = section(result)
    d1 = band_pass(1e3 * error, float(x[1] - x[0]), (3.0, 25.0))
    blocks = np.array([rms(d1[(x >= a) & (x < a + 100.0)]) for a in np.arange(100.0, length - 120.0, 100.0)])
    last = rms(d1[(x >= length - 120.0) & (x < length - 20.0)])
    assert np.median(blocks) <= 0.3, blocks  # mm: the accuracy target for D1 on the paper's cases
    assert last <= 2.0 * np.median(blocks), (last, blocks)
    assert result.attrs["converged"] == 1


@pytest.mark.parametrize("draws", [12, pytest.param(24, marks=pytest.mark.slow)])
def test_posterior_band_holds_the_truth_at_about_its_nominal_rate(draws):
    """0 %, 12 or 24 noise seeds: the +-1.96 std band holds 85-99 % of the elevations (nominal 95 %).

    One draw's share ranges from 7 % to 100 %, so fewer than 12 draws leave the mean outside
    the bounds (6 or 8: 99.5 %); 12 give 94.6 % and 66 % within one std (24: 90.8 %, 63 %),
    and with the std 30 % too small (0.79) or 40 % too large (0.999) the 12-draw test fails.
    """
    clean = measurement(20.0, seed=3)
    inside, inside_1 = [], []
    for s in range(draws):
        result = railmc.infer(railmc.add_noise(clean, 0.03, seed=100 + s), method="least_squares")
        error, std, _ = section(result)
        inside.append(np.mean(np.abs(error) <= 1.96 * std))
        inside_1.append(np.mean(np.abs(error) <= std))
    assert 0.85 <= np.mean(inside) <= 0.99, np.mean(inside)
    assert 0.55 <= np.mean(inside_1) <= 0.85, np.mean(inside_1)


@pytest.mark.parametrize("seed", [1, pytest.param(2, marks=pytest.mark.slow), pytest.param(3, marks=pytest.mark.slow)])
def test_ml_and_gcv_land_within_a_decade_of_the_best_weight(seed):
    """The oracle knows the truth: the weights minimising the error about its linear trend.

    (The trend itself the accelerations hardly see: it is the profile's level and slope,
    which only the known start pins; section 10 of the model specification.) Near its
    minimum that error is flat over decades of weight, so the argmin alone is decided by
    differences far below the error's own spread from one noise draw to the next: the
    oracle is every weight whose error is within 2 % of the least, and the chosen weight
    must lie within a decade of that set. One record in CI (seed 1: ML 30 times too large
    fails it), the other two marked slow.
    """
    measured = measurement(30.0, seed=seed, noise=0.03, noise_seed=20 + seed)
    problem = InferenceProblem.from_measurement(measured)
    response = problem.record_response()
    data = measured["bogie_acceleration"].values[None, problem.first:response.data_last + 1]
    residual = data - response.offset()
    weights = 1.0 / residual.std(axis=1)
    settings = LSParams()
    Q, rank = prior_precision(settings, response.n_unknowns, problem.model.layout.dx, True, "open")
    dense = DenseProblem(response, residual, weights, Q, rank)
    truth = measured["profile"].values[problem.first:problem.last + 1]
    n = truth.size
    x = np.arange(n)
    log_grid = np.arange(2.0, 9.01, 0.125)
    errors = []
    for lam in 10.0 ** log_grid:
        estimate = dense.factor(lam).solve(dense.c)[:n]
        error = estimate - truth
        errors.append(rms(error - np.polyval(np.polyfit(x, error, 1), x)))
    errors = np.array(errors)
    best = log_grid[errors <= 1.02 * errors.min()]
    # the least error is an interior minimum: the oracle is not cut by the grid's ends
    assert log_grid[0] < best.min() and best.max() < log_grid[-1]
    for criterion in ("ml", "gcv"):
        chosen = np.log10(least_squares(response, data, regularisation=criterion, solver="dense").weight)
        distance = max(best.min() - chosen, chosen - best.max(), 0.0)
        assert distance <= 1.0, (criterion, chosen, best.min(), best.max())


def test_tiny_perturbation_of_the_measurement_leaves_the_estimate_unchanged():
    measured = measurement(30.0, seed=1, noise=0.03, noise_seed=3)
    a = measured["bogie_acceleration"]
    perturbed = measured.copy()
    rng = np.random.default_rng(8)
    perturbed["bogie_acceleration"] = a + 1e-12 * float(a.std()) * rng.standard_normal(a.shape)
    one = railmc.infer(measured, method="least_squares")
    two = railmc.infer(perturbed, method="least_squares")
    scale = rms(measured["profile"].values)
    assert np.abs(section(one)[0] - section(two)[0]).max() <= 1e-9 * scale


def test_more_channels_pin_the_long_waves():
    """With the car body's bounce the level and slope the bogie cannot see come back."""
    clean = measurement(50.0, seed=1)
    measured = railmc.add_noise(clean, 0.03, seed=5)
    one = railmc.infer(measured, method="least_squares")
    two = railmc.infer(measured, method="least_squares", channels=["bogie_acceleration", "body_acceleration"])
    assert float(two["rms_error"]) < 0.5 * float(one["rms_error"])
    assert two.sizes["channel"] == 2 and list(two["channel"].values) == ["bogie_acceleration", "body_acceleration"]
    np.testing.assert_allclose(two["noise_level_estimate"].values, 0.03, rtol=0.5)


def test_known_noise_level_by_the_discrepancy_principle():
    measured = measurement(20.0, noise=0.03, noise_seed=2)
    result = railmc.infer(measured, method="least_squares", regularisation="discrepancy", assumed_noise=0.03)
    ml = railmc.infer(measured, method="least_squares")
    assert float(result["rms_error"]) < 2 * float(ml["rms_error"])
    # the weights are reported on one scale whatever chose them: a known noise agrees with ML
    assert abs(np.log10(float(result["regularisation_weight"]) / float(ml["regularisation_weight"]))) < 1.5


def test_output_contract(clean20):
    measured = railmc.add_noise(clean20, 0.03, seed=1)
    result = railmc.infer(measured, method="least_squares")
    assert result["inferred_profile"].dims == ("scan",)
    np.testing.assert_array_equal(result["x"].values, measured["x"].values)
    std = result["inferred_profile_std"]
    assert std.attrs["units"] == "m"
    first, last = result.attrs["first_profile_scan"], result.attrs["last_profile_scan"]
    assert np.all(np.isfinite(std.values[first:last + 1])) and np.all(std.values[first:last + 1] > 0)
    assert np.all(np.isnan(std.values[:first])) and np.all(np.isnan(std.values[last + 1:]))
    # the open end's last metres are the least certain
    assert std.values[last] > 2 * np.median(std.values[first:last + 1])
    assert float(result["regularisation_weight"]) > 0
    assert 0.015 < float(result["noise_level_estimate"][0]) < 0.045
    assert result.attrs["ends"] == "open" and "ends_note" not in result.attrs
    known = railmc.infer(measured, method="least_squares", ends="known")
    assert "optimistic" in known.attrs["ends_note"]


@pytest.mark.parametrize("kwargs, match", [
    (dict(regularisation="aic"), "regularisation must be one of"),
    (dict(regularisation=-1.0), "regularisation must be one of"),
    (dict(ends="closed"), "ends must be one of"),
    (dict(solver="lsqr"), "solver must be one of"),
    (dict(regularisation="discrepancy"), "needs the noise assumed"),
    (dict(channels=["wheel_acceleration"]), "unknown channel"),
    (dict(assumed_noise=0.0), "assumed_noise must be > 0"),
    (dict(ce=railmc.CEParams()), "ce is an option of method 'ce'"),
])
def test_bad_options_are_refused_by_name(clean20, kwargs, match):
    with pytest.raises(ValueError, match=match):
        railmc.infer(clean20, method="least_squares", **kwargs)


def test_options_of_least_squares_are_refused_for_the_ce(clean20):
    with pytest.raises(ValueError, match="ends is an option of method 'least_squares'"):
        railmc.infer(clean20, method="ce", ends="known")


def test_hertz_contact_is_refused_with_what_to_use_instead(clean20):
    with pytest.raises(ValueError, match="linear contact law.*method 'ce'"):
        railmc.infer(clean20, method="least_squares", contact=railmc.ContactParams(law="hertz"))


def test_substeps_and_newmark_models_are_inverted_exactly():
    for overrides in ({"substeps": 4}, {"integrator": "newmark"}):
        sim = SimulationParams.from_kmh(150.0, **overrides)
        clean = railmc.simulate(fra_profile(10.0, track_class=4, seed=2), sim=sim)
        result = railmc.infer(clean, method="least_squares", ends="known", regularisation=1e-9)
        assert rms(section(result)[0]) < 1e-6, overrides


def test_vehicle_mismatch_is_a_bias_not_a_blow_up():
    measured = measurement(30.0, seed=1, noise=0.03, noise_seed=9)
    vehicle = dataclasses.replace(VehicleParams(), kpw=1.1 * VehicleParams().kpw)
    result = railmc.infer(measured, method="least_squares", vehicle=vehicle)
    assert float(result["rms_error"]) < 3.0


@pytest.mark.parametrize("regularisation", ["ml", 1e-3])
def test_a_constant_channel_is_refused_by_name_not_a_crash(clean20, regularisation):
    """A dead sensor: each channel is weighed by its spread, which is 0 (the weight search crashed in np.arange)."""
    dead = clean20.copy(deep=True)
    dead["bogie_acceleration"].values[:] = 0.0
    with pytest.raises(ValueError, match="channel 0 is constant.*dead sensor"):
        railmc.infer(dead, method="least_squares", regularisation=regularisation)


@pytest.fixture(scope="module")
def clean5():
    return measurement(5.0)


@pytest.mark.parametrize("solver", ["cg", "dense"])
def test_the_solve_runs_on_one_blas_thread_whatever_the_process_has(clean5, solver, monkeypatch):
    """A small solve is single-threaded, as a study's workers run it, even in a process given two threads."""
    from threadpoolctl import threadpool_info, threadpool_limits

    from railmc.inference import least_squares as module

    seen = []
    inner = getattr(module, f"_solve_{solver}")

    def spy(*args, **kwargs):
        seen.append({p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"})
        return inner(*args, **kwargs)

    monkeypatch.setattr(module, f"_solve_{solver}", spy)
    with threadpool_limits(limits=2, user_api="blas"):
        railmc.infer(clean5, method="least_squares", solver=solver, regularisation=1e-6)
        after = {p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"}
    assert seen == [{1}] and after == {2}


def test_largest_matrix_of_a_solve():
    from railmc.inference.least_squares import largest_matrix

    settings = LSParams()
    assert largest_matrix(50_000, "dense", settings) == 50_000
    # conjugate gradients factor the searched unknowns and, up to dense_unknowns, the stationary model
    assert largest_matrix(1000, "cg", settings) == 1000
    assert largest_matrix(settings.dense_unknowns, "cg", settings) == settings.dense_unknowns
    assert largest_matrix(50_000, "cg", settings) == settings.search_unknowns
