"""The logger in the forward model: every least-squares path takes its filter, checked against oracles.

Oracles: ``scipy.signal.lfilter`` of the Butterworth's transfer function (``butter(..., "ba")``)
run over the unfiltered model's own output (the exact run), the adjoint identity
``<F G x, y> = <x, G^T F^T y>``, and the dense solve (G itself, built column by column).
"""
import dataclasses

import numpy as np
import pytest
from scipy.signal import butter, lfilter

import railmc
from railmc import LoggerParams
from railmc.inference.least_squares import least_squares
from railmc.inference.recording_problem import recording_problem
from railmc.inference.response import RecordResponse
from railmc.model.coupled import VTIModel
from railmc.model.irregularity import fra_profile
from railmc.model.logger import drift_sos, model_filter
from railmc.params import SimulationParams
from railmc.quality.filters import band_pass
from railmc.simulation import prepare_run, resolve_params

CHANNELS = ("bogie_acceleration", "bogie_pitch_rate", "axle_box_acceleration_1")
#: a low cut-off (its delay 10 ms, 42 cm at 150 km/h) so that the filter's mark on every kernel is large
LOGGER = LoggerParams(order=4, cutoff_hz=40.0, drift="none")


@pytest.fixture(scope="module")
def pair():
    """A short simulated record's response over three channels (a rate among them), unfiltered and filtered."""
    sim = SimulationParams.from_kmh(150.0)
    vehicle, track, contact, sim = resolve_params(None, None, None, sim)
    run = prepare_run(fra_profile(3.0, track_class=4, seed=3), vehicle, track, contact, sim)
    scans = run.layout.profile_scans
    model = VTIModel(run.layout, vehicle, track, contact, sim)
    plain = RecordResponse(model, np.zeros(run.layout.n_scans), int(scans[0]), int(scans[-1]),
                           run.layout.n_scans - 1, CHANNELS)
    sos = model_filter(LOGGER, sim.dt, sim.speed)
    return plain, dataclasses.replace(plain, time_filter=sos)


def in_time(values, axis=-1):
    b, a = butter(LOGGER.order, LOGGER.cutoff_hz, fs=1.0 / 0.002)
    return lfilter(b, a, values, axis=axis)


def test_the_filtered_response_is_the_exact_run_filtered_in_time(pair):
    plain, filtered = pair
    x = np.random.default_rng(0).standard_normal(plain.n_unknowns)
    exact = plain.matvec(x)
    np.testing.assert_allclose(filtered.matvec(x), in_time(exact), rtol=0, atol=1e-12 * np.abs(exact).max())
    # a0 from the run's start: the car already rings over the sleepers on the flat lead-in, so the oracle filters
    # the whole run (the same run's rows from scan 1, every elevation 0) and keeps the data's rows
    whole = dataclasses.replace(plain, first=1).offset()
    a0 = in_time(whole)[:, plain.first - 1:]
    np.testing.assert_allclose(filtered.offset(), a0, rtol=0, atol=1e-12 * np.abs(a0).max())
    G, Gf = plain.dense(), filtered.dense()
    n = plain.n_steps
    for row in range(len(CHANNELS)):
        block = slice(row * n, (row + 1) * n)
        np.testing.assert_allclose(Gf[block], in_time(G[block], axis=0), rtol=0, atol=1e-12 * np.abs(G).max())
    assert not np.allclose(Gf, G, atol=0.1 * np.abs(G).max())  # the filter matters here


def test_the_filtered_adjoint_is_the_transpose_of_the_filtered_forward_run(pair):
    _, filtered = pair
    rng = np.random.default_rng(1)
    x = rng.standard_normal(filtered.n_unknowns)
    y = rng.standard_normal((len(CHANNELS), filtered.n_steps))
    lhs = float(np.sum(filtered.matvec(x) * y))
    rhs = float(x @ filtered.rmatvec(y))
    assert abs(lhs - rhs) <= 1e-12 * (abs(lhs) + abs(rhs))


def test_the_approximations_kernels_are_the_exact_kernels_filtered(pair):
    """The phase table (the banded search and preconditioner), the stationary kernels and the per-wheel kernels."""
    plain, filtered = pair
    table, lo, w = plain.phase_table(60, 4)
    table_f, lo_f, w_f = filtered.phase_table(60, 4)
    assert np.array_equal(lo, lo_f) and np.array_equal(w, w_f)
    np.testing.assert_allclose(table_f, in_time(table), rtol=0, atol=1e-12 * np.abs(table).max())
    k, k_f = plain.stationary_kernels(80), filtered.stationary_kernels(80)
    np.testing.assert_allclose(k_f, in_time(k), rtol=0, atol=1e-12 * np.abs(k).max())
    wk, wk_f = plain.wheel_kernels(50, 2), filtered.wheel_kernels(50, 2)
    np.testing.assert_allclose(wk_f, in_time(wk), rtol=0, atol=1e-12 * np.abs(wk).max())


def test_the_drift_treatment_s_adjoint_is_its_transpose_and_takes_a_bias_out_exactly(pair):
    """``D``: rows without data masked, each channel's level taken out, the high-pass from the first data row."""
    plain, _ = pair
    weight = np.ones(plain.n_steps)
    weight[:40] = 0.0  # an open start's rows before the first sample
    weight[40:60] = np.linspace(0.0, 1.0, 20)
    sos = model_filter(LOGGER, 0.002, 41.7)
    drifting = dataclasses.replace(plain, row_weight=weight, time_filter=sos,
                                   drift_filter=drift_sos(LoggerParams(), 0.002, 41.7), drift_level=100)
    rng = np.random.default_rng(2)
    x = rng.standard_normal(drifting.n_unknowns)
    y = rng.standard_normal((len(CHANNELS), drifting.n_steps))
    lhs = float(np.sum(drifting.matvec(x) * y))
    rhs = float(x @ drifting.rmatvec(y))
    assert abs(lhs - rhs) <= 1e-12 * (abs(lhs) + abs(rhs))
    bias = np.full((len(CHANNELS), drifting.n_steps), 0.02)
    assert np.max(np.abs(drifting.weigh(bias))) < 1e-15
    # oracle of D on the data: scipy's high-pass of the observed rows less their mean over the first 100
    b, a = butter(2, 41.7 / LoggerParams().drift_wavelength, btype="high", fs=500.0)
    observed = np.flatnonzero(weight > 0)
    data = rng.standard_normal((len(CHANNELS), drifting.n_steps))
    expected = np.zeros_like(data)
    rows = data[:, observed] - data[:, observed[:100]].mean(axis=1, keepdims=True)
    expected[:, observed[0]:] = lfilter(b, a, rows, axis=-1)
    np.testing.assert_allclose(drifting.weigh(data), expected * weight, rtol=0, atol=1e-12)


@pytest.fixture(scope="module")
def logged_recording(tmp_path_factory):
    """20 m of FRA class 4 (80 m of record with its flat lead-in and lead-out) logged through a causal 40 Hz filter
    (and the drift high-pass in the model), 2 % noise after the logger: white where least squares takes it to be
    (noise before it is coloured by it, which the likelihood does not model; its cut-off here leaves 84 % of the
    band without any)."""
    sim = railmc.simulate(railmc.fra_profile(20.0, track_class=4, seed=5))
    logger = LoggerParams(order=4, cutoff_hz=40.0)
    noisy = railmc.add_noise(railmc.log_channels(sim, logger), 0.02, seed=3)
    path = railmc.write_recording(noisy, tmp_path_factory.mktemp("logged") / "r.csv")
    return sim, railmc.read_recording(path)


def test_dense_and_conjugate_gradients_agree_with_the_filter_on(logged_recording):
    _, rec = logged_recording
    problem = recording_problem(rec, None, None, None, None, start="rest")
    response = problem.record_response()
    assert response.time_filter.shape == (2, 6) and response.drift_filter.shape == (1, 6)  # low-pass, high-pass
    data = response.weigh(problem.acceleration[None, response.first:response.data_last + 1])
    cg, dense = (least_squares(response, data, anchored=False, solver=s, regularisation=1e4) for s in ("cg", "dense"))
    assert cg.converged
    difference = np.sqrt(np.mean((cg.estimate - dense.estimate) ** 2)) / np.sqrt(np.mean(dense.estimate ** 2))
    assert difference < 1e-3, difference
    ml_cg, ml_dense = (least_squares(response, data, anchored=False, solver=s) for s in ("cg", "dense"))
    assert 0.5 < ml_cg.weight / ml_dense.weight < 2.0, (ml_cg.weight, ml_dense.weight)


def test_a_logged_recording_is_read_without_the_filter_s_shift_when_the_logger_is_modelled(logged_recording):
    sim, rec = logged_recording
    x = rec["x"].values
    actual = np.interp(x + sim["x"].values[0], sim["x"].values, sim["profile"].values)
    ignored = rec.copy()
    ignored.attrs = {k: v for k, v in rec.attrs.items() if not k.startswith("logger")}
    errors = {}
    for name, recording in (("modelled", rec), ("ignored", ignored)):
        inferred = railmc.infer(recording)["inferred_profile"].values
        ok = np.isfinite(inferred)
        errors[name] = float(np.std(band_pass(1e3 * (inferred - actual)[ok], x[1] - x[0], (3.0, 25.0))))
    print(errors)
    # measured 0.27 mm modelled, 0.59 mm ignored (on 120 m of record 0.18 and 1.15 mm)
    assert errors["modelled"] < 0.6 * errors["ignored"], errors
