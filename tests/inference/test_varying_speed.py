"""Least squares at a varying speed: the per-wheel model of the record's response, against the exact run.

The oracles are the exact response (one run of the believed model, :meth:`RecordResponse.matvec`)
and the dense solve (G itself, factored). The record: 10 m of FRA class 4 inside 40 m of track
run at 110 km/h rising to 150 km/h, written as a recording and read back (607 unknowns), so that
the trailing wheels' offsets in scans change by a third along it. On it, before the per-wheel
model, conjugate gradients took 63 iterations and the ML weight came out 61x the dense one's.
Its start is taken at rest (``start="rest"``), so that the unknowns are the ones the data cover;
the last tests infer it with the default open start, whose unknowns also run 40 m behind it.
"""
import numpy as np
import pytest

import railmc
from railmc.inference import InferenceProblem
from railmc.inference.approximations import StationaryModel, WheelModel
from railmc.inference.least_squares import WHEEL_BAND_LAGS, least_squares, prior_precision, uses_wheel_model
from railmc.inference.recording_problem import recording_problem
from railmc.params import LSParams, SimulationParams, SpeedProfile

LENGTH = 10.0


def recorded(tmp_path_factory, kmh, start="rest"):
    """The recording's response and its weighted data, at ``kmh`` (a pair: the speed from the first to the last)."""
    speed = SpeedProfile.from_kmh("position", [-10.0, LENGTH + 10.0], list(kmh))
    sim = railmc.simulate(railmc.fra_profile(LENGTH, track_class=4, seed=2), sim=SimulationParams(speed=speed))
    path = railmc.write_recording(railmc.add_noise(sim, 0.03, seed=1), tmp_path_factory.mktemp("vspeed") / "r.nc")
    problem = recording_problem(railmc.read_recording(path), None, None, None, None, start=start)
    response = problem.record_response()
    return response, response.weigh(problem.acceleration[None, response.first:response.data_last + 1])


@pytest.fixture(scope="module")
def varying(tmp_path_factory):
    return recorded(tmp_path_factory, (110.0, 150.0))


@pytest.fixture(scope="module")
def dense_ml(varying):
    response, data = varying
    return least_squares(response, data, anchored=False, solver="dense")


def test_the_record_is_at_a_varying_speed_and_leans_on_the_per_wheel_model(varying):
    response, _ = varying
    speeds = response.scan_speeds() * 3.6
    assert speeds.min() == pytest.approx(110.0, abs=0.5) and speeds.max() == pytest.approx(150.0, abs=0.5)
    assert response.speed_varies() and uses_wheel_model(response)


def test_conjugate_gradients_converge_in_few_iterations_at_a_varying_speed(varying):
    response, data = varying
    result = least_squares(response, data, anchored=False)
    assert result.converged and result.stopped_short == ()
    assert result.iterations <= 10, result.iterations  # 3 (63 with the one stationary kernel)


def test_the_solve_at_a_given_weight_equals_the_dense_oracle(varying):
    response, data = varying
    cg, dense = (least_squares(response, data, anchored=False, solver=s, regularisation=1e5) for s in ("cg", "dense"))
    assert cg.converged and cg.iterations <= 10, cg.iterations  # 6
    difference = np.sqrt(np.mean((cg.estimate - dense.estimate) ** 2)) / np.sqrt(np.mean(dense.estimate**2))
    assert difference < 1e-2, difference  # 2.4e-3 (conjugate gradients stop at a relative residual of 1e-5)


def test_the_ml_weight_lands_within_a_decade_of_the_dense_oracles(varying, dense_ml):
    response, data = varying
    result = least_squares(response, data, anchored=False)
    ratio = result.weight / dense_ml.weight
    assert 0.1 < ratio < 10.0, ratio  # 2.45 (61 with the one stationary kernel; 2.25 at a steady 110 km/h)


def per_wheel_model(response):
    n = response.n_unknowns
    Q, _ = prior_precision(LSParams(), n, response.model.layout.dx, False, "open")
    tables = response.wheel_tables(WHEEL_BAND_LAGS, 7)
    return WheelModel(*response.wheel_terms(tables), np.ones(1), n, response.n_steps, Q,
                      row_weight=response.row_weight), Q


def test_the_per_wheel_model_reproduces_the_exact_response_where_one_kernel_cannot(varying):
    response, _ = varying
    model, Q = per_wheel_model(response)
    x = np.random.default_rng(0).standard_normal(response.n_unknowns)
    exact = response.matvec(x)
    error = np.linalg.norm(model.forward(x) - exact) / np.linalg.norm(exact)
    assert error < 0.02, error  # 0.75 % (0.6 % at a constant speed: the places between sleepers averaged)
    n = response.n_unknowns
    one = StationaryModel(response.stationary_kernels(pool_start=n // 2), np.ones(1), n, response.n_steps, Q,
                          row_weight=response.row_weight)
    assert np.linalg.norm(one.forward(x) - exact) / np.linalg.norm(exact) > 0.3  # 0.81
    # its adjoint is its transpose
    y = np.random.default_rng(1).standard_normal((1, response.n_steps))
    assert float(np.sum(model.forward(x) * y)) == pytest.approx(float(x @ model.adjoint(y)), rel=1e-10)


def test_the_four_isolated_wheels_add_up_to_the_whole_run():
    """At a constant speed wheel j reads grid point k at scans ``k + o_j`` and ``k + o_j + 1`` (o_j its offset in
    scans, weights ``1 - f_j`` and ``f_j``): those impulses, each read by its wheel alone, are the whole run's."""
    sim = railmc.simulate(railmc.fra_profile(5.0, track_class=4, seed=2))
    model = InferenceProblem.from_measurement(sim).model
    whole_scans, fraction = model.layout.wheel_offset_scans()
    start, k, n_steps = 5, 20, 400
    stretch = n_steps + 2
    unit = np.zeros((1, n_steps + 2))
    unit[0, k - start] = 1.0
    isolated = np.zeros((1, 4 * stretch))
    for j in range(4):
        at = j * stretch + k + int(whole_scans[j]) - start
        isolated[0, at] += 1.0 - fraction[j]
        isolated[0, at + 1] += fraction[j]
    whole = model.linear_response(unit, start, n_steps, grid_offset=start)
    added = model.isolated_wheel_response(isolated, start, n_steps, stretch)
    assert np.abs(whole).max() > 0
    np.testing.assert_allclose(added, whole, rtol=0, atol=1e-9 * np.abs(whole).max())


def test_a_steady_speed_keeps_the_stationary_model(tmp_path_factory):
    response, _ = recorded(tmp_path_factory, (130.0, 130.0))
    assert response.model.layout.varies and not response.speed_varies() and not uses_wheel_model(response)
    simulation = InferenceProblem.from_measurement(railmc.simulate(railmc.fra_profile(5.0, seed=2)))
    assert not uses_wheel_model(simulation.record_response())


@pytest.fixture(scope="module")
def varying_open(tmp_path_factory):
    return recorded(tmp_path_factory, (110.0, 150.0), start="open")


def test_an_open_start_at_a_varying_speed_converges_and_weighs_as_the_dense_oracle(varying_open):
    """The same record with its default open start: 1164 unknowns, the first 557 behind its first sample.

    Measured: 5 iterations at the ML weight, the weight 0.86 of the dense oracle's; at a given weight
    of 1e5 (a sixteenth of the ML one) 12 iterations (6 at rest), 1.5e-3 from the dense estimate.
    """
    response, data = varying_open
    assert not response.observed.all()
    ml, dense_ml = (least_squares(response, data, anchored=False, solver=s) for s in ("cg", "dense"))
    assert ml.converged and ml.iterations <= 10, ml.iterations
    assert 0.1 < ml.weight / dense_ml.weight < 10.0, ml.weight / dense_ml.weight
    cg, dense = (least_squares(response, data, anchored=False, solver=s, regularisation=1e5) for s in ("cg", "dense"))
    difference = np.sqrt(np.mean((cg.estimate - dense.estimate) ** 2)) / np.sqrt(np.mean(dense.estimate**2))
    print(f"\nopen start: {ml.iterations} iterations at the ML weight ({ml.weight / dense_ml.weight:.3g} of the "
          f"dense one's), {cg.iterations} at 1e5, {difference:.2g} from the dense estimate")
    assert cg.converged and difference < 1e-2, difference


@pytest.fixture(scope="module")
def longer_open(tmp_path_factory):
    """60 m of FRA class 4 inside 80 m at 110 -> 150 km/h, open start: 1866 unknowns."""
    speed = SpeedProfile.from_kmh("position", [-10.0, 70.0], [110.0, 150.0])
    sim = railmc.simulate(railmc.fra_profile(60.0, track_class=4, seed=2), sim=SimulationParams(speed=speed))
    path = railmc.write_recording(railmc.add_noise(sim, 0.03, seed=1), tmp_path_factory.mktemp("vspeed") / "l.nc")
    problem = recording_problem(railmc.read_recording(path), None, None, None, None, start="open")
    response = problem.record_response()
    return response, response.weigh(problem.acceleration[None, response.first:response.data_last + 1])


def test_the_posterior_draws_spread_as_the_factored_model_at_a_varying_speed(longer_open):
    """The draws' standard deviations (perturb-then-solve, conjugate gradients) against the same model factored.

    Forced to draw (``dense_unknowns=0``), the per-wheel model's samples must spread as its exact
    inverse's diagonal does (``dense_unknowns`` above the unknowns). Stopped at a relative residual
    of 1e-2 (the circulant's tolerance) they were 0.78 of it here in the median (0.29 on 600 m);
    at WheelModel.sample_tolerance = 1e-3 measured 0.918 (1.004 on 600 m), and no closer at 1e-4
    (0.920): what is left is not the solve's (128 draws).
    """
    response, data = longer_open
    assert uses_wheel_model(response)
    factored, sampled = (least_squares(response, data, anchored=False, regularisation=3e5,
                                       settings=LSParams(dense_unknowns=d)) for d in (10**5, 0))
    ratio = np.median(sampled.std / factored.std)
    print(f"\nsampled / factored std, median {ratio:.3f}")
    assert 0.9 < ratio < 1.1, ratio


def test_a_gyro_s_rate_takes_the_per_wheel_model_at_a_varying_speed(varying):
    """The bounce and the leading bogie's pitch rate (an integral in time of every run): the per-wheel model's
    kernels, the preconditioner's and the posterior samples', hold the rate as the exact run does (measured 0.75 %
    and 0.74 % off), and conjugate gradients converge on it."""
    from railmc.inference.response import RecordResponse

    bounce, _ = varying
    channels = ("bogie_acceleration", "bogie_pitch_rate")
    response = RecordResponse(bounce.model, bounce.known, bounce.first, bounce.last, bounce.data_last, channels,
                              bounce.row_weight)
    model, _ = per_wheel_model(response)
    rng = np.random.default_rng(0)
    x = rng.standard_normal(response.n_unknowns)
    exact = response.matvec(x)
    np.testing.assert_array_equal(exact[0], bounce.matvec(x)[0])  # the bounce's row as the bounce alone gives it
    error = np.linalg.norm(model.forward(x) - exact, axis=1) / np.linalg.norm(exact, axis=1)
    assert np.all(error < 0.02), error
    y = rng.standard_normal((2, response.n_steps))
    assert float(np.sum(exact * y)) == pytest.approx(float(x @ response.rmatvec(y)), rel=1e-10)
    # data from the exact response, 3 % noise: preconditioned by the per-wheel model, conjugate gradients converge
    # in as few iterations as for the bounce alone (the dense oracle of the solve itself is the exact G^T G, which
    # the adjoint's transpose above and test_response's dense columns give)
    clean = response.offset() + response.matvec(1e-3 * np.sin(np.arange(response.n_unknowns) / 15.0))
    data = response.weigh(clean + 0.03 * clean.std(axis=1, keepdims=True) * rng.standard_normal(clean.shape))
    result = least_squares(response, data, anchored=False, regularisation=1e5)
    assert result.converged and result.iterations <= 10, result.iterations


def test_a_logger_s_filter_and_drift_treatment_take_the_per_wheel_model_at_a_varying_speed(varying):
    """The per-wheel model's kernels hold the logger's low-pass and the drift high-pass as the exact run does (its
    start and level corrections aside), and conjugate gradients converge on the exact filtered problem."""
    import dataclasses

    from railmc import LoggerParams
    from railmc.model.logger import drift_sos, level_samples, model_filter

    bounce, _ = varying
    dt, speed = bounce.model.sim.dt, bounce.model.sim.speed
    logger = LoggerParams(order=4, cutoff_hz=60.0)
    response = dataclasses.replace(bounce, time_filter=model_filter(logger, dt, speed),
                                   drift_filter=drift_sos(logger, dt, speed),
                                   drift_level=level_samples(logger, dt, speed))
    model, _ = per_wheel_model(response)
    rng = np.random.default_rng(0)
    x = rng.standard_normal(response.n_unknowns)
    exact = response.matvec(x)
    error = np.linalg.norm(model.forward(x) - exact) / np.linalg.norm(exact)
    assert error < 0.02, error
    assert np.linalg.norm(exact - bounce.matvec(x)) > 0.1 * np.linalg.norm(exact)  # the filter matters here
    clean = response.offset() + response.matvec(1e-3 * np.sin(np.arange(response.n_unknowns) / 15.0))
    data = clean + 0.03 * clean.std(axis=1, keepdims=True) * rng.standard_normal(clean.shape)
    result = least_squares(response, data, anchored=False, regularisation=1e5)
    # 15 (13 unfiltered, 13 with the low-pass alone): the preconditioner leaves out the level and the start
    assert result.converged and result.iterations <= 25, result.iterations
