"""The affine response of a record and the priors of least squares, against independent computations."""
import math

import numpy as np
import pytest

import railmc
from railmc.inference.response import RecordResponse, fra_prior_band, second_difference_band
from railmc.model.coupled import VTIModel
from railmc.model.irregularity import fra_profile
from railmc.model.vehicle import CHANNELS
from railmc.params import SimulationParams
from railmc.simulation import prepare_run, resolve_params

ALL = tuple(CHANNELS)


def record(length=6.0, **sim_overrides):
    """A short simulated record and the response of its profiled scans (every channel)."""
    sim = SimulationParams.from_kmh(150.0, **sim_overrides)
    profile = fra_profile(length, track_class=4, seed=3)
    vehicle, track, contact, sim = resolve_params(None, None, None, sim)
    run = prepare_run(profile, vehicle, track, contact, sim)
    scans = run.layout.profile_scans
    first, last = int(scans[0]), int(scans[-1])
    model = VTIModel(run.layout, vehicle, track, contact, sim)
    response = RecordResponse(model, np.zeros(run.layout.n_scans), first, last, run.layout.n_scans - 1, ALL)
    return profile, sim, run, response


@pytest.mark.parametrize("overrides", [{}, {"substeps": 3}, {"integrator": "newmark"}, {"track_window": "full"}])
def test_adjoint_is_the_transpose_of_the_forward_run(overrides):
    _, _, _, response = record(**overrides)
    rng = np.random.default_rng(4)
    x = rng.normal(size=response.n_unknowns)
    y = rng.normal(size=(len(ALL), response.n_steps))
    lhs = float(np.sum(response.matvec(x) * y))
    rhs = float(x @ response.rmatvec(y))
    assert abs(lhs - rhs) <= 1e-12 * (abs(lhs) + abs(rhs))


def test_a_response_of_some_channels_is_those_channels_of_every_one():
    """A response over some channels records them alone (less memory): the same numbers as every channel's run.

    Bitwise for the forward runs (the kernel copies the same accelerations); the adjoint of a few
    channels equals that of every channel with zero weights elsewhere to round-off.
    """
    _, _, _, every = record(length=3.0)
    some = ("axle_box_acceleration_2", "bogie_acceleration")
    response = RecordResponse(every.model, every.known, every.first, every.last, every.data_last, some)
    rows = [ALL.index(c) for c in some]
    rng = np.random.default_rng(5)
    x = rng.normal(size=response.n_unknowns)
    assert np.array_equal(response.matvec(x), every.matvec(x)[rows])
    assert np.array_equal(response.offset(), every.offset()[rows])
    y = rng.normal(size=(len(some), response.n_steps))
    padded = np.zeros((len(ALL), every.n_steps))
    padded[rows] = y
    np.testing.assert_allclose(response.rmatvec(y), every.rmatvec(padded), rtol=1e-13, atol=0)
    with pytest.raises(ValueError, match="record must name columns"):
        every.model.linear_response(x[None], every.start, 5, every.start, record=(len(ALL),))


def test_offset_plus_response_equals_the_reference_simulation():
    """a0 + G x, from the fast kernel's linear runs, is the per-step sparse assembly's simulation.

    To 1e-8 of each channel's largest value: the car body moves little, and the two paths'
    own static solves already differ by 3e-9 of its largest acceleration.
    """
    profile, sim, run, response = record(length=4.0)
    reference = railmc.simulate(profile, sim=sim, method="reference")
    x = run.elevations[response.first:response.last + 1]
    predicted = response.offset() + response.matvec(x)
    for row, name in enumerate(ALL):
        actual = reference[name].values[response.first:]
        np.testing.assert_allclose(predicted[row], actual, rtol=0, atol=1e-8 * np.abs(actual).max())


def test_dense_matrix_columns_are_unit_responses():
    _, _, _, response = record(length=3.0)
    G = response.dense(batch=17)
    k = response.n_unknowns // 2
    unit = np.zeros(response.n_unknowns)
    unit[k] = 1.0
    np.testing.assert_allclose(G[:, k], response.matvec(unit).ravel(), rtol=0, atol=1e-12 * np.abs(G[:, k]).max())
    # causal: no channel moves before the leading wheel meets the elevation
    assert np.all(response.matvec(unit)[:, :k] == 0.0)


def dense_band(band):
    n = band.shape[1]
    out = np.zeros((n, n))
    for k in range(3):
        out += np.diag(band[2 - k, k:], k) + (np.diag(band[2 - k, k:], -k) if k else 0)
    return out


def test_second_difference_prior_is_the_gram_of_second_differences():
    n = 12
    D = np.zeros((n, n))  # anchored: the first two rows reach back into the known zeros
    for r in range(n):
        for a, wgt in enumerate((1.0, -2.0, 1.0)):
            col = r - 2 + a
            if 0 <= col < n:
                D[r, col] = wgt
    np.testing.assert_allclose(dense_band(second_difference_band(n, True)), D.T @ D, atol=1e-14)
    inner = D[2:]  # rows wholly on the unknowns
    np.testing.assert_allclose(dense_band(second_difference_band(n, False)), inner.T @ inner, atol=1e-14)


def test_fra_prior_open_end_is_the_marginal_of_a_long_track():
    """The open end's precision equals the Schur complement of the same prior over a much longer track."""
    dx, corner, length = 0.25, 0.8245, 20.0
    n, extra = 30, 1000  # extra: 250 m beyond, over 12 prior lengths
    long = dense_band(fra_prior_band(n + extra, True, dx, corner, length, end="known"))
    S, B = slice(0, n), slice(n, n + extra)  # the section and what lies beyond it
    marginal = long[S, S] - long[S, B] @ np.linalg.solve(long[B, B], long[B, S])
    open_end = dense_band(fra_prior_band(n, True, dx, corner, length, end="open"))
    np.testing.assert_allclose(open_end, marginal, rtol=1e-8, atol=1e-12 * np.abs(marginal).max())


def test_fra_prior_spectrum_follows_the_fra_shape():
    """Inside a long record the prior's covariance has the PSD shape 1 / ((W^2 + WL^2)(W^2 + Wc^2))."""
    dx, corner, length = 0.1, 0.8245, 30.0
    band = fra_prior_band(4000, False, dx, corner, length, end="known")
    column = band[:, 2000]
    omega = np.array([0.05, 0.2, 0.8, 3.0])  # rad/m
    symbol = column[2] + 2 * column[1] * np.cos(omega * dx) + 2 * column[0] * np.cos(2 * omega * dx)
    omega_l = 2 * math.pi / length
    expected = (omega**2 + omega_l**2) * (omega**2 + corner**2) * dx**4
    np.testing.assert_allclose(symbol, expected, rtol=0.02)


def test_response_refuses_scans_outside_the_record():
    _, _, run, response = record(length=2.0)
    with pytest.raises(ValueError, match="do not fit"):
        RecordResponse(response.model, np.zeros(run.layout.n_scans), 0, 10, 20, ALL)
    with pytest.raises(ValueError, match="unknown channel"):
        RecordResponse(response.model, np.zeros(run.layout.n_scans), 5, 10, 20, ("wheel_acceleration",))


def test_linear_runs_refuse_hertz_contact():
    profile, sim, run, _ = record(length=2.0)
    vehicle, track, contact, sim = resolve_params(None, None, railmc.ContactParams(law="hertz"), sim)
    model = VTIModel(run.layout, vehicle, track, contact, sim)
    with pytest.raises(ValueError, match="linear contact"):
        model.linear_response(np.zeros((1, 40)), 1, 10, 0)
