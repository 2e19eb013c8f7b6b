"""A study's truth side: a sensor's gain, bias and pink noise, and an odometer's scale, offset, updates and noise.

Oracles: the definitions written out by hand (``gain x + bias``, the true speed over the scale
held between updates), the 1/f slope of the pink noise's periodogram (scipy.signal.welch), and
the positions read back from a written recording against ``(chainage - offset) / scale``.
"""
import json

import numpy as np
import pytest
from scipy.signal import welch

import railmc
from railmc import OdometerParams, SensorParams
from railmc.params import SimulationParams, SpeedProfile
from railmc.recording import odometer_positions, pink_noise


@pytest.fixture(scope="module")
def simulation():
    speed = SpeedProfile.from_kmh("position", [0.0, 60.0], [110.0, 140.0])
    return railmc.simulate(railmc.fra_profile(60.0, track_class=4, seed=1), sim=SimulationParams(speed=speed))


def test_the_params_check_their_fields():
    with pytest.raises(ValueError, match="SensorParams.gain must be > 0"):
        SensorParams(gain=0.0)
    with pytest.raises(ValueError, match="SensorParams.pink must be >= 0 and < 1"):
        SensorParams(pink=1.0)
    with pytest.raises(ValueError, match="OdometerParams.scale must be > 0"):
        OdometerParams(scale=-1.0)
    with pytest.raises(ValueError, match="OdometerParams.noise must be >= 0"):
        OdometerParams(noise=-0.1)
    with pytest.raises(ValueError, match=r"unknown field\(s\) \['drift'\]"):
        SensorParams.from_dict({"drift": 1.0})


def test_a_sensor_scales_and_shifts_every_channel(simulation):
    sensed = railmc.sense_channels(simulation, SensorParams(gain=1.02, bias=0.02))
    for name in ("bogie_acceleration", "body_acceleration", "bogie_pitch_acceleration"):
        np.testing.assert_allclose(sensed[name].values, 1.02 * simulation[name].values + 0.02, rtol=0, atol=1e-12)
    assert json.loads(sensed.attrs["sensor"]) == {"gain": 1.02, "bias": 0.02, "pink": 0.0}
    np.testing.assert_array_equal(sensed["x"].values, simulation["x"].values)
    with pytest.raises(ValueError, match="apply the sensor before the logger"):
        railmc.sense_channels(railmc.log_channels(simulation, railmc.LoggerParams()), SensorParams())


def test_pink_noise_has_its_std_and_a_one_over_f_spectrum():
    rng = np.random.default_rng(4)
    noise = pink_noise(2**16, 0.002, 0.3, rng)
    assert noise.std() == pytest.approx(0.3, rel=1e-12) and abs(noise.mean()) < 1e-12
    f, p = welch(noise, fs=500.0, nperseg=2**12)
    band = (f > 1.0) & (f < 100.0)
    slope = np.polyfit(np.log(f[band]), np.log(p[band]), 1)[0]
    assert -1.15 < slope < -0.85, slope
    # reproducible from the generator's seed; another seed, another draw
    np.testing.assert_array_equal(pink_noise(100, 0.002, 1.0, np.random.default_rng(1)),
                                  pink_noise(100, 0.002, 1.0, np.random.default_rng(1)))
    assert not np.array_equal(pink_noise(100, 0.002, 1.0, np.random.default_rng(1)),
                              pink_noise(100, 0.002, 1.0, np.random.default_rng(2)))


def test_pink_noise_of_a_sensor_is_its_fraction_of_each_channel_s_std(simulation):
    sensed = railmc.sense_channels(simulation, SensorParams(pink=0.05), seed=3)
    for name in ("bogie_acceleration", "axle_box_acceleration_1"):
        added = sensed[name].values - simulation[name].values
        assert added.std() == pytest.approx(0.05 * simulation[name].values.std(), rel=1e-9)


def test_an_odometer_holds_the_true_speed_over_its_scale_between_updates(simulation):
    odometer = OdometerParams(scale=1.005, rate_hz=10.0)
    read = railmc.odometer_speed(simulation, odometer)
    t = simulation["time"].values - simulation["time"].values[0]
    update = np.floor(t * 10.0 + 1e-9)
    speed = read["speed"].values
    for k in np.unique(update):  # one value per update: the true speed at its first sample, over the scale
        at = np.flatnonzero(update == k)
        assert np.all(speed[at] == speed[at[0]])
        assert speed[at[0]] == pytest.approx(simulation["speed"].values[at[0]] / 1.005, rel=1e-12)
    noisy = railmc.odometer_speed(simulation, OdometerParams(rate_hz=10.0, noise=0.1), seed=2)
    steps = np.unique(noisy["speed"].values - read["speed"].values * 1.005)
    assert 0.05 < steps.std() < 0.2  # one noise draw per update (about 5 of them: not a precise std)
    every = railmc.odometer_speed(simulation, OdometerParams(scale=2.0))  # every sample its own update
    np.testing.assert_allclose(every["speed"].values, simulation["speed"].values / 2.0, rtol=1e-12)


def test_a_recording_s_positions_are_the_odometer_s(simulation, tmp_path):
    """Written with the odometer's speed and read from its start position, each sample's position is
    (chainage - offset) / scale of the wheel's true position at the sample's time."""
    odometer = OdometerParams(scale=1.005, offset=5.0)
    path = railmc.write_recording(railmc.odometer_speed(simulation, odometer), tmp_path / "rec.csv")
    recording = railmc.read_recording(path, start_chainage=float(odometer_positions(0.0, odometer)))
    x0 = simulation["x"].values[0]
    chainage = np.interp(recording["time"].values, simulation["time"].values, simulation["x"].values) - x0
    np.testing.assert_allclose(recording["x"].values, (chainage - 5.0) / 1.005, rtol=0, atol=1e-4)
    assert recording["x"].values[0] == pytest.approx(-5.0 / 1.005, abs=1e-9)


def test_a_held_odometer_s_positions_wander_by_centimetres(tmp_path):
    """Updated at 10 Hz, held between, on a train gaining 5 km/h over 60 m: read back (railmc.recording.smoothing)
    within 0.1 m of (chainage - offset) / scale (measured 0.048 m; 0.29 m at 30 km/h over the same 60 m)."""
    speed = SpeedProfile.from_kmh("position", [0.0, 60.0], [130.0, 135.0])
    simulation = railmc.simulate(railmc.fra_profile(60.0, track_class=4, seed=1), sim=SimulationParams(speed=speed))
    odometer = OdometerParams(scale=1.005, offset=5.0, rate_hz=10.0)
    path = railmc.write_recording(railmc.odometer_speed(simulation, odometer), tmp_path / "rec.csv")
    recording = railmc.read_recording(path, start_chainage=float(odometer_positions(0.0, odometer)))
    x0 = simulation["x"].values[0]
    chainage = np.interp(recording["time"].values, simulation["time"].values, simulation["x"].values) - x0
    assert np.max(np.abs(recording["x"].values - (chainage - 5.0) / 1.005)) < 0.1
    assert "steps of a held speed" in recording.attrs["speed_smoothing"]
