"""Inferring a recording (railmc.read_recording): unknown start, settling, varying speed, against the truth.

The oracle throughout is the simulated truth, the ``profile`` under the leading wheel at each
scan; the known-start inference of the same noisy simulation is the reference the recording's
estimate is held to. Every bound below was set from the numbers measured over noise seeds 1-7
(1, 7, 2 for the varying speed), quoted next to it, with margin; the fixtures use seed 1.

A note on D1 (3-25 m) that several bounds rest on: with one bounce sensor on the leading bogie
a wave with r(x) = -r(x - 3 m) (the axle spacing) moves the bogie's centre not at all, so the
6 m wave of D1 is seen only through the prior and through where it is anchored; a simulation's
known flat start anchors it, a recording's open start does not. Nearly all of the difference
between the two estimates in D1 lies in 5-7.5 m; outside it they agree far more closely.
"""
import numpy as np
import pytest

import railmc
from railmc.inference.estimate import SETTLING_LENGTH, samples_at_steps
from railmc.inference.quality import band_pass
from railmc.params import SimulationParams, SpeedProfile

NOISE = 0.03
NOISE_SEED = 1
SETTLING = 60.0
D1, D2 = (3.0, 25.0), (25.0, 70.0)
OBSERVED_D1 = (7.5, 25.0)  # the rest of D1 that matters: well observed


def rms(v):
    return float(np.sqrt(np.mean(np.square(v))))


def band_rms(values, spacing, band):
    return rms(band_pass(values, spacing, band))


def errors(error, spacing):
    """Total, D1 and D2 RMS of an error stretch (every value finite), in m."""
    assert np.all(np.isfinite(error))
    return rms(error), band_rms(error, spacing, D1), band_rms(error, spacing, D2)


def check_settling(result, settling):
    """NaN over the first ``settling`` m of the recording, finite from there to the last inferred scan."""
    along = result["x"].values - result["x"].values[0]
    inferred = result["inferred_profile"].values
    last = result.attrs["last_profile_scan"]
    assert np.all(np.isnan(inferred[along < settling]))
    after = np.flatnonzero(along >= settling)
    assert after[0] == result.attrs["first_profile_scan"]
    assert np.all(np.isfinite(inferred[after[0]:last + 1]))
    assert np.all(np.isnan(inferred[last + 1:]))
    assert np.all(np.isfinite(result["inferred_profile_std"].values[after[0]:last + 1]))
    assert result.attrs["start"] == "unknown" and result.attrs["settling_length"] == settling


@pytest.fixture(scope="module")
def constant(tmp_path_factory):
    """300 m of FRA class 4 at 150 km/h with 3 % noise: inferred directly and as a recording of it."""
    sim = railmc.simulate(railmc.fra_profile(300.0, track_class=4, seed=1))
    noisy = railmc.add_noise(sim, NOISE, seed=NOISE_SEED)
    spacing = float(np.mean(np.diff(sim["x"].values)))
    path = railmc.write_recording(noisy, tmp_path_factory.mktemp("recordings") / "constant.csv")
    recording = railmc.read_recording(path, spacing=spacing)
    return {"sim": sim, "noisy": noisy, "spacing": spacing, "recording": recording,
            "direct": railmc.infer(noisy), "inferred": railmc.infer(recording, settling=SETTLING),
            "dir": path.parent}


def test_a_recording_of_a_simulation_infers_as_the_simulation_does(constant):
    sim, rec, spacing = constant["sim"], constant["recording"], constant["spacing"]
    assert rec.attrs["resampling"] == "none: the grid coincides with the samples"
    # the recording's scans are the simulation's, from 0 at its first scan (x = -10.5 m, on the lead-in)
    x = sim["x"].values
    assert rec.sizes["scan"] == sim.sizes["scan"]
    np.testing.assert_allclose(rec["x"].values + x[0], x, rtol=0, atol=1e-9)
    result = constant["inferred"]
    check_settling(result, SETTLING)

    truth = sim["profile"].values
    stretch = (x - x[0] >= SETTLING) & (x >= 0.0) & (x <= 300.0)  # settled, and on the profiled section
    direct = constant["direct"]["inferred_profile"].values
    inferred = result["inferred_profile"].values
    d_total, d_d1, d_d2 = errors((direct - truth)[stretch], spacing)
    r_total, r_d1, r_d2 = errors((inferred - truth)[stretch], spacing)
    # Seeds 1-7 (mm): total 0.72-2.04 (direct), 0.63-2.00 (recording), ratio 0.41-1.33; the total is the
    # drift of waves longer than D2, which one bogie accelerometer hardly sees and the prior (50 m) holds
    # near zero, so it scatters with the noise and the weight (the recording's is searched after its
    # settling stretch: 2x the direct one here). Bound: a factor 3 either way, and under 3.5 mm each
    # (the truth's RMS is 8.2 mm).
    assert 1 / 3 < r_total / d_total < 3, (r_total, d_total)
    assert max(r_total, d_total) < 3.5e-3, (r_total, d_total)
    # D2: ratio 0.95-1.08 (0.11-0.17 mm): both solve the same data; bound 25 %
    assert abs(r_d2 / d_d2 - 1) < 0.25, (r_d2, d_d2)
    # D1: ratio 0.90-1.86 (direct 0.08-0.20 mm, recording 0.15-0.19 mm): the recording's open start does
    # not anchor the 6 m wave (the module's note). Bound 0.5-2.5, and 0.3 mm (5 % of the truth's 5.55 mm)
    assert 0.5 < r_d1 / d_d1 < 2.5, (r_d1, d_d1)
    assert r_d1 < 3e-4, r_d1

    # the two estimates: they differ by the data taper and the open start (and the weight). Their D1
    # difference measured 0.047-0.13 mm, of which all but 0.02 mm lies in 5-7.5 m; a recording estimate
    # one scan (8 cm) out of place would differ by 0.26-0.29 mm in D1 and 0.19 mm in 7.5-25 m
    difference = (inferred - direct)[stretch]
    assert band_rms(difference, spacing, D1) < 2e-4
    assert band_rms(difference, spacing, OBSERVED_D1) < 5e-5  # measured 0.009-0.023 mm


def test_a_recording_that_starts_mid_profile_settles_to_the_known_start_estimate(constant):
    sim, noisy, spacing = constant["sim"], constant["noisy"], constant["spacing"]
    x = sim["x"].values
    keep = np.flatnonzero(x >= 100.0)
    path = railmc.write_recording(noisy.isel(scan=keep), constant["dir"] / "from_100m.csv")
    recording = railmc.read_recording(path, spacing=spacing)
    assert recording.attrs["resampling"] == "none: the grid coincides with the samples"
    assert recording.sizes["scan"] == keep.size
    result = railmc.infer(recording)  # the default: an open start, settling SETTLING_LENGTH
    check_settling(result, SETTLING_LENGTH)
    assert result.attrs["recording_start"] == "open"

    truth = sim["profile"].values[keep]
    stretch = (x[keep] - x[keep][0] >= SETTLING) & (x[keep] <= 300.0)  # 160-300 m in the profile's frame
    known = constant["direct"]["inferred_profile"].values[keep][stretch] - truth[stretch]
    unknown = result["inferred_profile"].values[stretch] - truth[stretch]
    k_total, k_d1, k_d2 = errors(known, spacing)
    u_total, u_d1, u_d2 = errors(unknown, spacing)
    # Seeds 1-7: total ratio (unknown / known start) 0.27-1.05 (0.33-1.01 mm unknown): the known start's
    # long-wave drift is no smaller 60 m into the stretch than the unknown start's; bound: no more than
    # 1.5x the known start's, and 2 mm
    assert u_total < 1.5 * k_total and u_total < 2e-3, (u_total, k_total)
    # D2 ratio 0.65-1.40 (0.055-0.19 mm): bound 0.5-2
    assert 0.5 < u_d2 / k_d2 < 2, (u_d2, k_d2)
    # D1 ratio 0.73-2.06 (0.16-0.21 mm unknown start): worse where the known start anchored the 6 m wave;
    # bound 3, and 0.35 mm (6 % of the truth's D1)
    assert u_d1 / k_d1 < 3 and u_d1 < 3.5e-4, (u_d1, k_d1)
    # ... and only there: in 7.5-25 m the ratio is 0.58-1.08 (0.038-0.059 mm), the 6 m band's 0.75-2.28;
    # bound 1.5x and 0.1 mm (an estimate one scan out of place would be 0.19 mm off in 7.5-25 m)
    u_observed, k_observed = band_rms(unknown, spacing, OBSERVED_D1), band_rms(known, spacing, OBSERVED_D1)
    assert u_observed < 1.5 * k_observed and u_observed < 1e-4, (u_observed, k_observed)


@pytest.fixture(scope="module")
def varying(tmp_path_factory):
    """400 m at 125 -> 135 km/h and at a constant 130 km/h, each written, read and inferred."""
    profile = railmc.fra_profile(400.0, track_class=4, seed=1)
    speeds = {"varying": SpeedProfile.from_kmh("position", [0, 400], [125, 135]), "constant": 130.0 / 3.6}
    folder = tmp_path_factory.mktemp("varying")
    out = {}
    for name, speed in speeds.items():
        sim = railmc.simulate(profile, sim=SimulationParams(speed=speed))
        path = railmc.write_recording(railmc.add_noise(sim, NOISE, seed=NOISE_SEED), folder / f"{name}.parquet")
        recording = railmc.read_recording(path)
        out[name] = (sim, recording, railmc.infer(recording, settling=SETTLING))
    return out


def test_a_varying_speed_recording_infers_as_well_as_a_constant_speed_one(varying):
    measured = {}
    for name, (sim, recording, result) in varying.items():
        check_settling(result, SETTLING)
        # the truth under the wheel at each scan's time (where the simulation had the wheel then)
        at = np.interp(recording["time"].values, sim["time"].values, sim["x"].values)
        truth = np.interp(at, sim["x"].values, sim["profile"].values)
        stretch = (recording["x"].values >= SETTLING) & (at <= 400.0)
        error = result["inferred_profile"].values[stretch] - truth[stretch]
        spacing = float(recording.attrs["scan_spacing"])
        measured[name] = errors(error, spacing) + (band_rms(error, spacing, OBSERVED_D1),)
    assert varying["varying"][1].attrs["resampling"].startswith("acceleration by cubic spline")
    # Seeds 7, 1, 2 (varying / constant): total 0.61-0.87 (0.61-0.71 mm), D1 1.06-1.10 (0.49 mm, nearly
    # all the 6 m wave of the open start), D2 1.09-1.19 (0.19-0.25 mm). Bound 1.5x each.
    for name, v, c in zip(("total", "D1", "D2"), measured["varying"], measured["constant"]):
        assert v < 1.5 * c, (name, v, c)
    assert measured["varying"][1] < 7e-4  # D1 below 0.7 mm (13 % of the truth's 5.5 mm)
    # 7.5-25 m, the well observed part of D1: 0.081 mm at seed 1, 1.03x the constant speed's (1.22-1.31x over
    # seeds 7, 1, 2 when one stationary kernel stood for the record: its search picked a weight about 7x the
    # constant one's). Bound 0.15 mm and 1.15x; data read one step late give 0.19 mm.
    assert measured["varying"][3] < 1.5e-4, measured
    assert measured["varying"][3] < 1.15 * measured["constant"][3], measured


@pytest.fixture(scope="module")
def short(tmp_path_factory):
    """A 60 m profile at 150 km/h: a simulation and its recording (96 m, from the lead-in's start)."""
    sim = railmc.add_noise(railmc.simulate(railmc.fra_profile(60.0, track_class=4, seed=2)), NOISE, seed=3)
    path = railmc.write_recording(sim, tmp_path_factory.mktemp("short") / "short.nc")
    return sim, railmc.read_recording(path)


@pytest.mark.parametrize("method", ["ce", "double_integration"])
def test_a_recording_is_inferred_by_least_squares_only(short, method):
    with pytest.raises(ValueError, match="least_squares"):
        railmc.infer(short[1], method=method)


@pytest.mark.parametrize("settling", [-1.0, float("nan"), float("inf"), True, "60"])
def test_settling_must_be_a_finite_length(short, settling):
    with pytest.raises(ValueError, match="settling must be a finite length"):
        railmc.infer(short[1], settling=settling)


def test_settling_is_refused_for_a_simulation(short):
    with pytest.raises(ValueError, match="settling is for recordings"):
        railmc.infer(short[0], settling=10.0)


def test_a_recording_whose_time_does_not_increase_is_refused(short):
    recording = short[1]
    time = recording["time"].values.copy()
    time[40] = time[39]
    with pytest.raises(ValueError, match="time must increase"):
        railmc.infer(recording.assign_coords(time=("scan", time)))
    samples = recording["sample_time"].values.copy()
    samples[40] = samples[39] - 1e-4
    with pytest.raises(ValueError, match="samples must move forward"):
        railmc.infer(recording.assign(sample_time=("sample", samples)))


def test_a_speed_profile_is_refused_for_a_recording(short):
    sim = SimulationParams(speed=SpeedProfile.from_kmh("position", [0, 20], [140, 150]))
    with pytest.raises(ValueError, match="must not be a SpeedProfile"):
        railmc.infer(short[1], sim=sim)


def test_a_recording_no_longer_than_its_settling_is_refused_clearly(short):
    recording = short[1].isel(scan=slice(0, 660), sample=slice(0, 660))  # 55 m: shorter than 60 m
    with pytest.raises(ValueError, match="settling"):
        railmc.infer(recording)


def test_samples_at_the_models_rate_are_taken_as_they_are():
    rng = np.random.default_rng(0)
    t = np.cumsum(np.full(1000, 2e-3)) + 1.0  # a logger's clock: 2 ms steps, rounding as they add up
    a = rng.standard_normal(t.size)
    # the model's steps as the recording's problem makes them, and the logger's own stamps
    for steps in (t[0] + 2e-3 * np.arange(1000), t[0] + 2e-3 * np.arange(700), t[100:800].copy()):
        got = samples_at_steps(t, a, steps)
        first = round(float(steps[0] - t[0]) / 2e-3)
        assert np.array_equal(got, a[first:first + steps.size])  # bitwise
        assert not np.shares_memory(got, a)


@pytest.mark.parametrize("offset", [0.0, 0.5e-3, 0.3e-3])
def test_a_faster_logger_is_read_at_the_steps_and_filtered_above_their_nyquist_rate(offset):
    t = 3.0 + 1e-3 * np.arange(2001)  # a 1 kHz logger over 2 s
    steps = t[0] + offset + 2e-3 * np.arange(990)  # the model's 2 ms steps: Nyquist 250 Hz
    low = samples_at_steps(t, np.sin(2 * np.pi * 20.0 * t + 0.3), steps)
    # a 20 Hz tone: measured within 2.4e-4 (steps on samples) to 6.3e-4 (between) at the very ends, 1e-6 inside
    assert np.abs(low - np.sin(2 * np.pi * 20.0 * steps + 0.3)).max() < 1e-3
    high = samples_at_steps(t, np.sin(2 * np.pi * 400.0 * t + 0.3), steps)
    # a 400 Hz tone (aliased to 100 Hz at the steps) removed: measured 5e-10 inside; the first and last
    # few steps keep up to 30 % of it (the zero-phase filter's odd padding keeps a record's end values),
    # so the bound holds from the 10th step from either end
    assert np.abs(high[10:-10]).max() < 0.01


# -- the open start: the track behind the first sample and the car's state there are unknowns -----------------

def cut(sim, noise, at, length, folder, name):
    """A recording of ``sim`` (with ``noise``) from its scan at ``at`` m for ``length`` m: a start on rough track."""
    x = sim["x"].values
    keep = np.flatnonzero((x >= at) & (x <= at + length))
    measured = railmc.add_noise(sim, noise, seed=NOISE_SEED) if noise else sim
    path = railmc.write_recording(measured.isel(scan=keep), folder / f"{name}.csv")
    return railmc.read_recording(path, spacing=float(np.mean(np.diff(x)))), keep


def test_an_open_start_explains_the_first_samples_that_a_start_at_rest_cannot(tmp_path):
    """The truth itself fits a noise-free recording that starts on rough track only if the start is open.

    The oracle is the simulation's own profile, laid on each problem's unknowns (the leading wheel's
    positions at the model's steps, the track behind the first sample among them for an open start):
    the residual ``data - (a0 + G truth)`` over the first 10 m of data is what the model's start gets
    wrong. Measured: 0.9 % of the data's RMS with an open start, 90 % at rest.
    """
    from railmc.inference.recording_problem import OPEN_START_RUN, recording_problem

    sim = railmc.simulate(railmc.fra_profile(160.0, track_class=4, seed=3))
    recording, keep = cut(sim, 0.0, 100.0, 50.0, tmp_path, "noise_free")
    x0 = float(sim["x"].values[keep[0]])
    share = {}
    for start in ("open", "rest"):
        problem = recording_problem(recording, None, None, None, None, start=start)
        response = problem.record_response()
        lead = problem.model.layout.lead_x
        unknowns = lead[response.first:response.last + 1]
        if start == "open":
            assert unknowns[0] < -(problem.model.vehicle.length + OPEN_START_RUN) + 0.1  # the track behind is unknown
            assert np.count_nonzero(~response.observed) == np.count_nonzero(unknowns < 0.0)
        else:
            assert response.observed.all() and unknowns[0] > 0.0
        truth = np.interp(unknowns + x0, sim["x"].values, sim["profile"].values)
        data = problem.acceleration[response.first:response.data_last + 1]
        fit = response.offset()[0] + response.matvec(truth)[0]
        first = response.observed & (unknowns >= 0.0) & (unknowns < 10.0)
        share[start] = rms((data - fit)[first]) / rms(data[first])
    print(f"\nresidual of the truth over the first 10 m: open {100 * share['open']:.2f} %, "
          f"rest {100 * share['rest']:.1f} %")
    assert share["open"] < 0.02 and share["rest"] > 0.2, share


def test_an_open_start_reads_the_d1_band_better_than_a_start_at_rest(tmp_path):
    """300 m recordings starting 200 m into FRA profiles (150 km/h, 3 % noise), past 30 m.

    Measured over profile seeds 10-17 (classes 4 and 5 alternately): the open start's D1 error
    0.30-0.93 of the start at rest's (median 0.60; 0.07-0.63 mm against 0.18-0.98 mm). The test
    takes the first two, shorter (150 m from 100 m of 300 m: measured 0.42 and 0.24 mm open, 0.94 and
    0.53 mm at rest); bound: the open start's error at most 0.8 times the rest's summed over both, and
    under the rest's on each.
    """
    errors_by_start = {"open": [], "rest": []}
    for seed, track_class in ((10, 4), (11, 5)):
        sim = railmc.simulate(railmc.fra_profile(300.0, track_class=track_class, seed=seed))
        recording, keep = cut(sim, NOISE, 100.0, 150.0, tmp_path, f"seed{seed}")
        truth = sim["profile"].values[keep]
        along = recording["x"].values - recording["x"].values[0]
        spacing = float(recording.attrs["scan_spacing"])
        for start in errors_by_start:
            result = railmc.infer(recording, start=start, settling=SETTLING_LENGTH)
            error = band_pass(np.nan_to_num(result["inferred_profile"].values - truth), spacing, D1)
            errors_by_start[start].append(rms(error[(along >= SETTLING_LENGTH) & (along < along[-1] - 20.0)]))
    o, r = (np.array(errors_by_start[s]) for s in ("open", "rest"))
    print(f"\nD1 error, open start {np.round(1e3 * o, 3)} mm, at rest {np.round(1e3 * r, 3)} mm")
    assert o.sum() < 0.8 * r.sum() and np.all(o < r), (o, r)


def test_a_simulation_has_no_start_to_choose():
    sim = railmc.simulate(railmc.fra_profile(40.0, track_class=4, seed=1))
    with pytest.raises(ValueError, match="start is for recordings"):
        railmc.infer(sim, start="open")


def test_an_unknown_start_is_refused_naming_the_allowed(tmp_path):
    sim = railmc.simulate(railmc.fra_profile(120.0, track_class=4, seed=1))
    recording, _ = cut(sim, 0.0, 0.0, 100.0, tmp_path, "any")
    with pytest.raises(ValueError, match=r"start must be one of \['open', 'rest'\], got 'flat'"):
        railmc.infer(recording, start="flat")


def test_a_scan_on_the_settling_boundary_is_inferred(tmp_path):
    """A line's plan keeps a scan within POSITION_TOLERANCE of a segment's settling; the inference infers it.

    The settling is put a hair (5e-10 m) past a scan's position, as a segment's own positions give it
    from a plan made on the line's: that scan must not be left NaN in the stitched line.
    """
    sim = railmc.simulate(railmc.fra_profile(80.0, track_class=4, seed=1))
    recording, _ = cut(sim, NOISE, 0.0, 80.0, tmp_path, "boundary")
    along = recording["x"].values - recording["x"].values[0]
    k = int(np.searchsorted(along, 20.0))
    result = railmc.infer(recording, settling=float(along[k]) + 5e-10)
    assert np.isfinite(result["inferred_profile"].values[k]) and np.isnan(result["inferred_profile"].values[k - 1])
    assert result.attrs["first_profile_scan"] == k
