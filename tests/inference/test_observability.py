"""railmc.observability: the channels' gains against independent oracles, the axle comb, the posterior."""
import json
import math

import numpy as np
import pytest
from scipy import signal

import railmc
from railmc.inference.observability import (
    barely_seen,
    channel_kernels,
    comb_wavelengths,
    default_range,
    format_spans,
    observability,
)

SPEED = 150 / 3.6
FOUR = ("bogie_acceleration", "bogie_pitch_acceleration", "trailing_bogie_acceleration", "body_acceleration")
#: DOF of each of FOUR in the 10-DOF car (model specification, section 1)
DOFS = (2, 3, 4, 0)


@pytest.fixture(scope="module")
def four():
    return railmc.observability(FOUR, speed=SPEED)


def rigid_track_gain(vehicle, wavelengths, speed):
    """Each of FOUR's steady-state gain with the wheels following a rigid rail: the car's own frequency response.

    The wheels' displacements are prescribed (wheel j reads r(x - o_j)); the sprung DOFs solve
    ``(-w^2 M + i w C + K)_ss z = -(i w C + K)_sw z_w``. No track, no contact spring, no time
    stepping: an oracle where the track's flexibility does not matter (long waves).
    """
    M, C, K = railmc.vehicle_matrices(vehicle)
    s, w = slice(0, 6), slice(6, 10)
    out = []
    for lam in wavelengths:
        k = 2 * np.pi / lam
        om = k * speed
        zw = np.exp(-1j * k * np.array(vehicle.wheel_offsets))
        z = np.linalg.solve(-om**2 * M[s, s] + 1j * om * C[s, s] + K[s, s], -(1j * om * C[s, w] + K[s, w]) @ zw)
        out.append(np.abs(-om**2 * z[list(DOFS)]))
    return np.array(out).T


def test_public_and_shaped_as_documented(four):
    assert railmc.observability is observability and "observability" in railmc.__all__
    assert four["gain"].dims == ("channel", "wavelength")
    assert list(four["channel"].values) == list(FOUR)
    lam = four["wavelength"].values
    assert four["wavelength"].attrs["units"] == "m" and np.all(np.diff(lam) > 0)
    assert lam[0] == pytest.approx(0.5) and lam[-1] == pytest.approx(200.0)
    assert {6.0, 2.0, 3.0} <= set(np.round(lam, 12))  # the comb's own wavelengths are on the grid
    assert list(four["gain_units"].values) == ["m s-2 per m", "rad s-2 per m", "m s-2 per m", "m s-2 per m"]
    assert four.attrs["speed"] == pytest.approx(SPEED) and four.attrs["speed_kmh"] == pytest.approx(150.0)
    assert json.loads(four.attrs["noise"]) == dict.fromkeys(FOUR, 0.03)
    assert json.loads(four.attrs["vehicle"]) == railmc.VehicleParams().to_dict()
    assert list(four["band"].values) == ["D1", "D2", "D3"]


def test_gain_at_long_waves_is_the_rigid_track_frequency_response(four):
    lam = np.array([20.0, 33.0, 60.0, 100.0, 200.0])
    got = railmc.observability(FOUR, speed=SPEED, wavelengths=lam)["gain"].values
    np.testing.assert_allclose(got, rigid_track_gain(railmc.VehicleParams(), lam, SPEED), rtol=0.01)


@pytest.mark.parametrize("wavelength", [2.5, 10.0])
def test_gain_is_the_steady_state_amplitude_of_a_simulated_sinusoid(wavelength):
    """railmc.simulate of a 1 mm sinusoid, less a flat run, fitted by sin, cos and a constant past the transients."""
    length, amplitude = 300.0, 1e-3
    x = np.arange(0.0, length + 1e-9, 0.05)
    run = railmc.simulate(amplitude * np.sin(2 * np.pi * x / wavelength), spacing=0.05)
    flat = railmc.simulate(np.zeros(x.size), spacing=0.05)
    xs = run["x"].values
    keep = (xs > 120.0) & (xs < length - 20.0)
    basis = np.column_stack([np.sin(2 * np.pi * xs[keep] / wavelength), np.cos(2 * np.pi * xs[keep] / wavelength),
                             np.ones(keep.sum())])
    measured = []
    for name in FOUR:
        coef = np.linalg.lstsq(basis, (run[name].values - flat[name].values)[keep], rcond=None)[0]
        measured.append(math.hypot(coef[0], coef[1]) / amplitude)
    got = railmc.observability(FOUR, speed=SPEED, wavelengths=[wavelength])["gain"].values[:, 0]
    np.testing.assert_allclose(got, measured, rtol=0.01)


def test_gain_is_the_kernels_frequency_response_by_scipy(four):
    lam = four["wavelength"].values[::37]
    kernels = channel_kernels(FOUR, sim=railmc.SimulationParams(speed=SPEED))
    omega = 2 * np.pi * SPEED * 0.002 / lam
    for c, kernel in enumerate(kernels):
        _, h = signal.freqz(kernel, worN=omega)
        np.testing.assert_allclose(four["gain"].values[c, ::37], np.abs(h), rtol=1e-9)


@pytest.mark.parametrize("axle_spacing", [3.0, 2.5])
def test_the_axle_comb_notches_bounce_and_pitch_fills_them(axle_spacing):
    """Rigid track: bounce carries 1 + e^(-i k Lb), zero at 2 Lb / (2 k + 1); pitch 1 - e^(-i k Lb), zero at Lb / k."""
    vehicle = railmc.VehicleParams(Lb=axle_spacing)
    # the track's flexibility fills a notch more the shorter the wave (the higher its frequency)
    for wave, notched, other, depth in ((2 * axle_spacing, 0, 1, 1e-3), (2 * axle_spacing / 3, 0, 1, 1e-2),
                                        (axle_spacing, 1, 0, 1e-2)):
        lam = wave * np.linspace(0.95, 1.05, 401)
        ds = railmc.observability(FOUR[:2], vehicle, speed=SPEED, wavelengths=np.concatenate([lam, [wave / 1.2,
                                                                                                    wave * 1.2]]))
        gain = ds["gain"].values
        deepest = int(np.argmin(gain[notched, :401]))
        assert lam[deepest] == pytest.approx(wave, rel=0.005), (wave, notched)
        sides = gain[notched, 401:].mean()
        assert gain[notched, deepest] < depth * sides  # a deep notch: only the track's flexibility is left
        assert gain[other, deepest] > 0.2 * gain[other, 401:].mean()  # the other channel sees it


def test_pitch_brings_back_what_bounce_alone_barely_sees():
    alone = railmc.observability("bogie_acceleration", speed=SPEED)
    both = railmc.observability(FOUR[:2], speed=SPEED)
    for wave in (6.0, 2.0):
        assert float(alone["posterior_ratio"].sel(wavelength=wave)) > 0.99
        assert float(both["posterior_ratio"].sel(wavelength=wave)) < 0.05
    spans = barely_seen(alone)
    for wave in (6.0, 2.0):
        assert any(lo <= wave <= hi for lo, hi in spans), (wave, spans)
    assert all(hi - lo < 0.05 * hi for lo, hi in spans)  # narrow notches, not whole bands
    assert barely_seen(both) == []
    assert float(both["band_posterior_std"].sel(band="D1")) < 0.5 * float(alone["band_posterior_std"].sel(band="D1"))
    assert format_spans([(5.98, 6.02), (1.99, 2.01)]) == "5.98-6.02 m, 1.99-2.01 m"
    assert format_spans([(78.0, 200.0)]) == "78-200 m" and format_spans([]) == "none"


def test_the_posterior_is_the_stationary_linear_gaussian_one(four):
    """1 / (sum |H|^2 / N_c + 1 / S), S the FRA PSD, N_c the white noise of std noise_std per scan, dx apart."""
    lam = four["wavelength"].values
    dx = SPEED * 0.002
    prior = railmc.fra_psd(2 * np.pi / lam, 4)
    np.testing.assert_allclose(four["prior_psd"].values, prior, rtol=1e-12)
    noise_density = four["noise_std"].values ** 2 * dx / np.pi
    expected = 1 / (np.sum(four["gain"].values ** 2 / noise_density[:, None], axis=0) + 1 / prior)
    np.testing.assert_allclose(four["posterior_psd"].values, expected, rtol=1e-9)
    np.testing.assert_allclose(four["posterior_ratio"].values, np.sqrt(expected / prior), rtol=1e-9)
    np.testing.assert_allclose(four["noise_std"].values, 0.03 * four["signal_std"].values, rtol=1e-12)
    # the prior's band std is the FRA profile's, in closed form
    for band, (lo, hi) in railmc.quality.LEVEL_BANDS.items():
        assert float(four["band_prior_std"].sel(band=band)) == pytest.approx(
            railmc.model.irregularity.profile_std(4, (lo, hi)), rel=2e-3)
    assert np.all(four["band_posterior_std"].values < four["band_prior_std"].values)


def test_noise_is_a_fraction_of_the_std_a_default_fra_profile_gives():
    """signal_std is the std of the channel simulated over railmc.fra_profile (class 4, its default band)."""
    profile = railmc.fra_profile(1500.0, track_class=4, seed=5)
    run = railmc.simulate(profile)
    inside = (run["x"].values > 0) & (run["x"].values < 1500.0)
    ds = railmc.observability(("bogie_acceleration", "body_acceleration"), speed=SPEED, wavelengths=[10.0])
    for name in ("bogie_acceleration", "body_acceleration"):
        assert float(ds["signal_std"].sel(channel=name)) == pytest.approx(float(run[name][inside].std()), rel=0.08)


def test_the_ratio_does_not_depend_on_the_class_and_the_noise_per_channel():
    lam = [2.0, 6.0, 20.0]
    a = railmc.observability(FOUR[:2], speed=SPEED, wavelengths=lam, track_class=4)
    b = railmc.observability(FOUR[:2], speed=SPEED, wavelengths=lam, track_class=6)
    np.testing.assert_allclose(a["posterior_ratio"].values, b["posterior_ratio"].values, rtol=1e-9)
    scale = math.sqrt(railmc.model.irregularity.FRA_CLASSES[6][0] / railmc.model.irregularity.FRA_CLASSES[4][0])
    np.testing.assert_allclose(b["band_posterior_std"].values, scale * a["band_posterior_std"].values, rtol=1e-9)
    quiet = railmc.observability(FOUR[:2], speed=SPEED, wavelengths=lam,
                                 noise={"bogie_acceleration": 0.03, "bogie_pitch_acceleration": 0.3})
    assert np.all(quiet["posterior_ratio"].values >= a["posterior_ratio"].values - 1e-12)
    assert quiet["noise_std"].values[1] == pytest.approx(0.3 * quiet["signal_std"].values[1])


@pytest.mark.parametrize("kwargs, message", [
    ({"channels": ["bogie_velocity"]}, "channels must name one or more of"),
    ({"noise": 0.0}, "noise must be > 0"),
    ({"noise": 1.5}, "noise must be a finite number >= 0 and <= 1"),
    ({"noise": {"bogie_acceleration": 0.03, "body_acceleration": 0.03}}, "must name exactly the channels"),
    ({"speed": 0.0}, "speed must be a finite number > 0 m/s"),
    ({"wavelengths": [0.1]}, "wavelengths must be longer than two scans"),
    ({"track_class": 7}, "track_class must be one of"),
])
def test_bad_options_are_refused_by_name(kwargs, message):
    kwargs = {"channels": "bogie_acceleration", "speed": SPEED, **kwargs}
    with pytest.raises(ValueError, match=message):
        railmc.observability(**kwargs)


def test_the_default_range_and_the_comb():
    assert default_range(SPEED * 0.002) == (0.5, 200.0)
    assert default_range(0.25) == (0.75, 200.0)  # 450 km/h at 2 ms: three scans, above the Nyquist wavelength
    np.testing.assert_allclose(comb_wavelengths(3.0, 0.9, 10.0), [1.0, 1.2, 1.5, 2.0, 3.0, 6.0])


def test_a_gyro_s_gain_is_its_pitch_acceleration_s_divided_by_omega():
    """A rate is the time integral of its acceleration: gain / omega, omega = 2 pi v / wavelength (rad/s).

    The model's rate is the integrator's velocity, the trapezoid of its accelerations, whose
    transfer function is ``dt / (2 tan(omega dt / 2))``: 1 / omega to 0.6 % at 2 m and longer at
    150 km/h (measured 0.9943-1.0), 9 % under it at 0.5 m (three scans a wave). Then the gyro
    fills the bounce's comb as the pitch acceleration does.
    """
    pairs = (("bogie_pitch_rate", "bogie_pitch_acceleration"),
             ("trailing_bogie_pitch_rate", "trailing_bogie_pitch_acceleration"))
    ds = railmc.observability([c for pair in pairs for c in pair], speed=SPEED)
    lam = ds["wavelength"].values
    omega = 2.0 * math.pi * SPEED / lam
    dt = ds.attrs["dt"]
    assert list(ds["channel_units"].values[::2]) == ["rad/s", "rad/s"]
    for rate, acceleration in pairs:
        ratio = ds["gain"].sel(channel=rate).values / (ds["gain"].sel(channel=acceleration).values / omega)
        long = lam >= 2.0
        assert np.all((ratio[long] > 0.993) & (ratio[long] < 1.0 + 1e-6)), (ratio[long].min(), ratio[long].max())
        np.testing.assert_allclose(ratio, (omega * dt / 2) / np.tan(omega * dt / 2), rtol=1e-6)
    alone = railmc.observability("bogie_acceleration", speed=SPEED)
    gyro = railmc.observability(["bogie_acceleration", "bogie_pitch_rate"], speed=SPEED)
    for wave in (6.0, 2.0):
        assert float(alone["posterior_ratio"].sel(wavelength=wave)) > 0.99
        assert float(gyro["posterior_ratio"].sel(wavelength=wave)) < 0.1  # measured 0.004 and 0.06
    # D1 posterior std: 0.18 mm from the bounce alone, 0.039 mm with the gyro (FRA class 4, 3 % noise)
    assert float(gyro["band_posterior_std"].sel(band="D1")) < 0.3 * float(alone["band_posterior_std"].sel(band="D1"))
