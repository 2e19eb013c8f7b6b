"""A held odometer speed made smooth by read_recording, against an analytic train motion.

The oracle is a closed form: the speed ``V + A sin(2 pi t / P)`` and its integral, logged as
a 10 Hz odometer gives it (the true speed at each update plus noise, held between updates,
one update missing for a second), written to CSV with pandas. The speed as logged is
integrated here by numpy's own trapezoid sums.
"""
import math

import numpy as np
import pandas as pd
import pytest

from railmc import read_recording
from railmc.recording.smoothing import SPEED_SMOOTHING, TRAIN_ACCELERATION, smooth_speed

RATE = 200.0  # the logger's rows per second
DURATION = 40.0
V, A, P = 35.0, 3.0, 30.0  # m/s, m/s, s: acceleration up to 2 pi A / P = 0.63 m s-2
UPDATE = 0.1  # s, a 10 Hz odometer
NOISE = 0.1  # m/s on each update
DROPOUT = (20.0, 21.0)  # s: no update in between, the value held


def true_speed(t):
    return V + A * np.sin(2 * np.pi * t / P)


def true_position(t):
    return V * t + A * P / (2 * np.pi) * (1 - np.cos(2 * np.pi * t / P))


def trapezoid(v, t):
    return np.r_[0.0, np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))]


def odometer(t, noise=NOISE, seed=5):
    """The speed an odometer logs: updates every UPDATE s (none within DROPOUT), each value held."""
    updates = np.arange(0.0, DURATION, UPDATE)
    updates = updates[(updates < DROPOUT[0]) | (updates >= DROPOUT[1])]
    values = true_speed(updates) + noise * np.random.default_rng(seed).standard_normal(updates.size)
    return values[np.searchsorted(updates, t + 1e-9, side="right") - 1], updates.size


def write(path, t, speed):
    with open(path, "w", encoding="utf-8", newline="") as fh:
        fh.write("# units: time=s; acceleration=m s-2; speed=m/s\n")
        pd.DataFrame({"time": t, "acceleration": np.sin(2 * np.pi * 3 * t), "speed": speed}).to_csv(
            fh, index=False, lineterminator="\n")
    return path


@pytest.fixture(scope="module")
def held(tmp_path_factory):
    t = np.arange(int(DURATION * RATE)) / RATE
    speed, n_updates = odometer(t)
    path = write(tmp_path_factory.mktemp("held") / "held.csv", t, speed)
    return t, speed, n_updates, read_recording(path), read_recording(path, speed_smoothing=0)


def test_a_held_speed_is_smoothed_into_monotone_positions_near_the_truth(held):
    t, logged, n_updates, smoothed, raw = held
    x = smoothed["sample_position"].values
    assert np.all(np.diff(x) > 0)
    # the module's bound: the kernel's bias, smoothing^2 x the acceleration bound, plus the noise's random walk
    # (4 of its standard deviations, NOISE sqrt(UPDATE t)), which no smoothing takes out
    truth = true_position(t)
    bound = SPEED_SMOOTHING**2 * TRAIN_ACCELERATION + 4 * NOISE * np.sqrt(UPDATE * t)
    assert np.all(np.abs(x - truth) <= bound), np.max(np.abs(x - truth) - bound)
    # the speed: the noise of the updates, white at period UPDATE, through the kernel leaves an RMS of
    # NOISE sqrt(UPDATE / (2 sqrt(pi) smoothing)) = 0.024 m/s (0.019-0.034 over noise seeds 0-5), the kernel's
    # bias adds up to smoothing^2 / 2 x the speed's second derivative, 0.016 m/s: measured 0.034 in all, the
    # logged speed's error 0.11
    v_error = smoothed["speed"].values - true_speed(smoothed["time"].values)
    logged_error = logged - true_speed(t)
    noise = NOISE * math.sqrt(UPDATE / (2 * math.sqrt(math.pi) * SPEED_SMOOTHING))
    bias = SPEED_SMOOTHING**2 / 2 * A * (2 * math.pi / P) ** 2
    assert math.sqrt(np.mean(v_error**2)) < 1.5 * noise + bias < 0.5 * math.sqrt(np.mean(logged_error**2))
    assert np.max(np.abs(v_error)) < 0.15 < np.max(np.abs(logged_error))  # measured 0.093 and 0.43
    # the speed is the positions' derivative (central differences of the trapezoid rule's, to O(dt^2))
    speed = np.interp(t, smoothed["time"].values, smoothed["speed"].values)
    np.testing.assert_allclose(np.gradient(x, t)[1:-1], speed[1:-1], rtol=0, atol=1e-4)


def test_the_smoothing_reports_its_steps_and_how_far_it_moved_the_positions(held):
    t, logged, n_updates, smoothed, raw = held
    # as logged: the positions are the logged speed's trapezoid, and nothing is reported moved
    np.testing.assert_allclose(raw["sample_position"].values, trapezoid(logged, t), rtol=1e-12, atol=1e-9)
    assert raw.attrs["speed_smoothing"].startswith("off") and raw.attrs["speed_steps"] == 0
    assert raw.attrs["speed_smoothing_shift_max"] == 0.0
    moved = smoothed["sample_position"].values - trapezoid(logged, t)
    assert smoothed.attrs["speed_steps"] == n_updates - 1  # every update after the first changes the value
    assert smoothed.attrs["speed_smoothing_length"] == SPEED_SMOOTHING
    assert smoothed.attrs["speed_smoothing_shift_max"] == pytest.approx(np.max(np.abs(moved)), rel=1e-9)
    assert smoothed.attrs["speed_smoothing_shift_rms"] == pytest.approx(math.sqrt(np.mean(moved**2)), rel=1e-9)
    # the held speed lags by half an update: the positions move by about half an update times the speed's change
    assert smoothed.attrs["speed_smoothing_shift_max"] > 0.05
    assert "steps of a held speed" in smoothed.attrs["speed_smoothing"]


@pytest.mark.parametrize("kind", ["constant", "every row"])
def test_a_speed_that_is_not_held_is_left_as_it_is_bitwise(tmp_path, kind):
    t = np.arange(2000) / RATE
    speed = np.full(t.size, 30.0) if kind == "constant" else true_speed(t)
    path = write(tmp_path / "speed.csv", t, speed)
    on, off = read_recording(path), read_recording(path, speed_smoothing=0)
    for name in ("x", "time", "speed", "bogie_acceleration", "sample_position"):
        np.testing.assert_array_equal(on[name].values, off[name].values)
    assert on.attrs["speed_steps"] == 0 and on.attrs["speed_smoothing_shift_max"] == 0.0
    assert on.attrs["speed_smoothing"].startswith("none: the speed ")
    # the function itself hands back the very array
    assert smooth_speed(t, speed, SPEED_SMOOTHING).speed is speed


def test_a_constant_speed_with_steps_of_round_off_size_is_unchanged_to_round_off():
    t = np.arange(4000) / RATE
    speed = np.where((t * 10).astype(int) % 2 == 0, 30.0, np.nextafter(30.0, 31.0))  # held, a last bit apart
    out = smooth_speed(t, speed, SPEED_SMOOTHING)
    assert out.steps.size > 0
    np.testing.assert_allclose(out.speed, 30.0, rtol=1e-15, atol=0)


@pytest.mark.parametrize("value", [-0.5, math.nan, math.inf, True, "1"])
def test_a_bad_smoothing_length_is_refused_by_name(tmp_path, value):
    path = write(tmp_path / "r.csv", np.arange(100) / RATE, np.full(100, 30.0))
    with pytest.raises(ValueError, match=r"speed_smoothing must be a finite number of seconds >= 0 \(0: off\)"):
        read_recording(path, speed_smoothing=value)


def test_the_smoothing_is_refused_for_a_position_column(tmp_path):
    t = np.arange(100) / RATE
    path = tmp_path / "p.csv"
    pd.DataFrame({"time": t, "acceleration": np.zeros(100), "position": 30.0 * t}).to_csv(path, index=False)
    with pytest.raises(ValueError, match="speed_smoothing= given, but the motion column is the position"):
        read_recording(path, position_units="m", time_units="s", acceleration_units="m s-2", speed_smoothing=1.0)
    plain = read_recording(path, position_units="m", time_units="s", acceleration_units="m s-2")
    assert plain.attrs["speed_smoothing"].startswith("none: a position column")
