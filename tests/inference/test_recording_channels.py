"""A recording's inference from every channel it holds: the bounce and the four axle boxes stacked.

The oracle is the simulated truth: a recording made by railmc.simulate -> add_noise -> write_recording
-> read_recording (an unknown start), its D1 error (3-25 m) measured against the profile simulated.
"""
import numpy as np
import pytest

import railmc
from railmc.inference.recording_problem import recording_problem
from railmc.model.vehicle import AXLE_BOX_CHANNELS
from railmc.quality.filters import band_pass

CHANNELS = ("bogie_acceleration", *AXLE_BOX_CHANNELS)
LENGTH = 400.0  # m of FRA class 4 at 150 km/h (the default speed), 3 % noise on every channel
SEED = 4
#: The profile's wavelengths (m). Axle boxes see each wheel's track down to sub-metre waves, where the FRA prior
#: puts the class's PSD; railmc's default profile (1-50 m) has nothing there, so the axle boxes read "smoother than
#: the prior" and the ML weight rises: measured on seed 1, D1 error 0.17 mm stacked (against 0.076 mm with the
#: profile down to 0.3 m, as a real track's is).
BAND = (0.3, 50.0)
#: Measured, D1 error std past the 30 m settling (mm), profile seeds 1-5 (noise seeds 101-105): the bounce alone
#: 0.468, 0.402, 0.190, 0.196, 0.285 (seeds 1-5); the bounce and the four axle boxes 0.076, 0.099, 0.075, 0.082,
#: 0.080. Target (the issue): 0.1 mm. (On the default profile, seed 1: the 6 m comb's error 0.45 -> 0.035 mm, the
#: 8-25 m waves' 0.06 -> 0.15 mm as the ML weight rose 60-fold.)
STACKED_D1_BOUND = 0.1


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    sim = railmc.simulate(railmc.fra_profile(LENGTH, track_class=4, seed=SEED, band=BAND))
    noisy = railmc.add_noise(sim, 0.03, seed=SEED + 100)
    path = railmc.write_recording(noisy, tmp_path_factory.mktemp("channels") / "rec.csv", channels=list(CHANNELS))
    rec = railmc.read_recording(path)
    x = rec["x"].values
    actual = np.interp(x + sim["x"].values[0], sim["x"].values, sim["profile"].values)
    return rec, actual


def test_a_recording_is_inferred_from_every_channel_it_holds(recorded):
    """The D1 error with the axle boxes stacked, from an unknown start, within the issue's 0.1 mm."""
    rec, actual = recorded
    result = railmc.infer(rec)
    assert list(result["channel"].values) == list(CHANNELS)  # by default, every channel the recording holds
    # each channel's noise estimated on its own: the 3 % given and what the model misses (measured 0.034 for the
    # bounce, 0.041-0.044 for the axle boxes, whose wheels also ring at the sleepers, whose place is not known)
    noise = result["noise_level_estimate"].values
    assert np.all((noise > 0.025) & (noise < 0.05)), noise
    assert result.attrs["channels"] == " ".join(CHANNELS)
    inferred = result["inferred_profile"].values
    ok = np.isfinite(inferred)
    x = rec["x"].values
    assert x[ok][0] >= 30.0 - 1.0  # the settling is left out
    error = 1e3 * (inferred - actual)[ok]
    d1 = float(np.std(band_pass(error, x[1] - x[0], (3.0, 25.0))))
    assert d1 <= STACKED_D1_BOUND, d1


def test_the_open_start_weighs_every_channel_zero_before_the_first_sample(recorded):
    rec, _ = recorded
    problem = recording_problem(rec, None, None, None, None)
    assert list(problem.channel_data) == list(CHANNELS)
    response = problem.record_response(CHANNELS)
    data = response.weigh(problem.data(CHANNELS, response.first, response.data_last))
    observed = response.observed
    assert (~observed).sum() > 100 and observed[-1]  # the steps before the first sample, then data
    assert np.all(data[:, ~observed] == 0.0)
    # from the first sample on, each channel is its logger's samples (the logger steps as the model: taken as they are)
    first = int(np.argmax(observed))  # the first sample's step
    for row, name in enumerate(CHANNELS):
        samples = rec["sample_acceleration" if name == "bogie_acceleration" else f"sample_{name}"].values
        np.testing.assert_array_equal(data[row, first:], samples[:data.shape[1] - first])


def test_a_channel_the_recording_lacks_is_refused_naming_those_it_holds(recorded):
    rec, _ = recorded
    with pytest.raises(ValueError, match=r"lacks the channel\(s\) \['bogie_pitch_acceleration'\]; it has "
                                         r"\['bogie_acceleration', 'axle_box_acceleration_1'"):
        railmc.infer(rec, channels=["bogie_acceleration", "bogie_pitch_acceleration"])
    problem = recording_problem(rec.drop_vars(["axle_box_acceleration_2", "sample_axle_box_acceleration_2"]),
                                None, None, None, None)
    with pytest.raises(ValueError, match=r"the recording lacks the channel\(s\) \['axle_box_acceleration_2'\]; it "
                                         r"holds \['bogie_acceleration', 'axle_box_acceleration_1', "):
        problem.record_response(["axle_box_acceleration_2"])


def test_a_line_s_segments_keep_the_recording_s_channels(recorded):
    """A segment of a line is a recording of its own with every channel and its logger's samples."""
    from railmc.studies.line import plan_segments, segment_recording

    rec, _ = recorded
    plan = plan_segments(rec["x"].values, 200.0, 60.0, 30.0)
    part = segment_recording(rec, plan, 1)
    for name in CHANNELS[1:]:
        assert part[name].sizes == part["bogie_acceleration"].sizes
        assert part[f"sample_{name}"].sizes == part["sample_acceleration"].sizes
        np.testing.assert_array_equal(part[name].values, rec[name].values[plan.first[1]:plan.last[1] + 1])


#: A gyro beside the bounce, on a recording cut from the middle of a simulated line (the car in motion on rough
#: track at its first sample, as a real line gives it), 3 % noise on both channels.
GYRO = ("bogie_acceleration", "bogie_pitch_rate")
GYRO_CUT, GYRO_LENGTH = 60.0, 200.0  # m into 300 m of FRA class 4 (waves down to 0.3 m), and the recording's length


@pytest.fixture(scope="module")
def gyro_recorded(tmp_path_factory):
    sim = railmc.simulate(railmc.fra_profile(300.0, track_class=4, seed=7, band=BAND))
    noisy = railmc.add_noise(sim, 0.03, seed=107)
    x = sim["x"].values
    a, b = np.searchsorted(x, [GYRO_CUT, GYRO_CUT + GYRO_LENGTH])
    path = railmc.write_recording(noisy.isel(scan=slice(int(a), int(b))), tmp_path_factory.mktemp("gyro") / "r.csv",
                                  channels=["bogie_pitch_rate"])
    rec = railmc.read_recording(path)
    actual = np.interp(rec["x"].values + x[a], x, sim["profile"].values)
    return rec, actual


def test_a_gyro_s_pitch_rate_sees_the_axle_comb_the_bounce_misses(gyro_recorded):
    """Bounce and pitch rate from an unknown start read the D1 band within the issue's 0.1 mm.

    Measured on 400 m recordings cut so (profile seeds 1-8): the bounce alone 0.15-0.61 mm, the bounce and the
    gyro 0.032-0.053 mm; here (200 m, seed 7) 0.048 mm, against 0.53 mm from the bounce alone, which leaves the
    comb's 6 and 2 m waves to the prior; the pitch, ``r(x) - r(x - Lb)``, sees them.
    """
    rec, actual = gyro_recorded
    assert rec.attrs["recording_channels"] == " ".join(GYRO)
    result = railmc.infer(rec)
    assert list(result["channel"].values) == list(GYRO)
    inferred = result["inferred_profile"].values
    ok = np.isfinite(inferred)
    x = rec["x"].values
    error = 1e3 * (inferred - actual)[ok]
    d1 = float(np.std(band_pass(error, x[1] - x[0], (3.0, 25.0))))
    assert d1 <= STACKED_D1_BOUND, d1
