"""Calibration on a reference section: a recording's gain, bias, odometer and a property against the truth put in.

The recording is simulated here with a known vehicle (kpw 8 % above the believed), its
bounce given a gain and a bias, its odometer made long (the speed column scaled) and the
reference given in a chainage shifted by a known amount: the oracles are those numbers,
not railmc's output. The posterior std is checked against the scatter of the estimates
over noise seeds; ``apply`` against the affine maps written out by hand.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import xarray as xr

import railmc
from railmc import Calibration, DataFileError, calibrate, read_reference
from railmc.cli import EXIT_USAGE, main

GAIN, BIAS, LONG, SHIFT = 1.03, 0.03, 1.004, 1.25
KPW = 1.08 * railmc.VehicleParams().kpw
MARGIN, LENGTH = 40.0, 150.0


@pytest.fixture(scope="module")
def line():
    """The simulation (noise-free, kpw 8 % above the believed) and the scans of the recording's stretch."""
    vehicle = dataclasses.replace(railmc.VehicleParams(), kpw=KPW)
    sim = railmc.simulate(railmc.fra_profile(LENGTH + 2 * MARGIN, track_class=5, seed=3), vehicle=vehicle,
                          sim=railmc.SimulationParams.from_kmh(130.0))
    x = sim["x"].values
    a, b = (int(i) for i in np.searchsorted(x, [x[0] + MARGIN, x[0] + MARGIN + LENGTH]))
    return sim, a, b


def recording_of(line, tmp_path, seed: int, name: str = "rec.csv"):
    """The recording of ``line`` with 3 % noise of ``seed``, the sensor's gain and bias and the long odometer."""
    sim, a, b = line
    noisy = railmc.add_noise(sim, 0.03, seed=seed, channels=["bogie_acceleration"])
    cut = noisy.isel(scan=slice(a, b)).copy()
    cut["bogie_acceleration"] = GAIN * cut["bogie_acceleration"] + BIAS
    cut["speed"] = cut["speed"] * LONG
    return railmc.read_recording(railmc.write_recording(cut, tmp_path / name, overwrite=True))


def reference_of(line):
    """The true level over the recording's stretch (and 10 m before), in the recording's chainage + SHIFT."""
    sim, a, b = line
    x = sim["x"].values
    inside = (x >= x[a] - 10.0) & (x <= x[b])
    return x[inside] - x[a] + SHIFT, sim["profile"].values[inside]


@pytest.fixture(scope="module")
def calibrated(line, tmp_path_factory):
    recording = recording_of(line, tmp_path_factory.mktemp("calibration"), seed=11)
    return recording, calibrate(recording, reference_of(line), properties=["kpw"])


def test_calibrate_recovers_the_gain_bias_odometer_and_property_put_in(calibrated):
    _, cal = calibrated
    c = "bogie_acceleration"
    assert cal.converged
    assert abs(cal.gain[c] / GAIN - 1) < 0.005
    assert abs(cal.bias[c] - BIAS) < 0.005
    assert abs(cal.odometer_scale * LONG - 1) < 1e-4  # chainage = scale x recorded, recorded = LONG x true
    assert abs(cal.odometer_offset - SHIFT) < 0.02
    assert abs(cal.properties["kpw"] / KPW - 1) < 0.02
    assert cal.vehicle.kpw == cal.properties["kpw"] and cal.vehicle.cs == railmc.VehicleParams().cs
    # each estimate within four posterior stds of the truth
    for value, truth, std in ((cal.gain[c], GAIN, cal.gain_std[c]), (cal.bias[c], BIAS, cal.bias_std[c]),
                              (cal.odometer_scale, 1 / LONG, cal.odometer_scale_std),
                              (cal.odometer_offset, SHIFT, cal.odometer_offset_std),
                              (cal.properties["kpw"], KPW, cal.property_std["kpw"])):
        assert abs(value - truth) < 4 * std, (value, truth, std)
    # the residual is the noise put in: 3 % of the channel's std (before the gain)
    assert 0.025 < cal.residual_fraction[c] < 0.035
    assert cal.priors["kpw"] == (railmc.VehicleParams().kpw, 0.1)


def test_the_default_properties_are_chosen_by_sensitivity(calibrated, line):
    from railmc.inference.calibration import CANDIDATE_PROPERTIES

    recording, _ = calibrated
    cal = calibrate(recording, reference_of(line), max_iterations=1)  # chosen in the first iteration
    assert "kpw" in cal.properties and set(cal.properties) <= set(CANDIDATE_PROPERTIES)
    assert not cal.converged and cal.iterations == 1


def test_the_posterior_std_matches_the_scatter_over_noise_seeds(line, tmp_path):
    # under the true vehicle, so that the residual is the noise alone (a model's error is the same in every draw)
    reference = reference_of(line)
    vehicle = dataclasses.replace(railmc.VehicleParams(), kpw=KPW)
    found = [calibrate(recording_of(line, tmp_path, seed), reference, vehicle, properties=[], align=False,
                       odometer_scale=1 / LONG, odometer_offset=SHIFT, max_iterations=2) for seed in (21, 22, 23, 24)]
    for name in ("gain", "bias"):
        values = np.array([getattr(cal, name)["bogie_acceleration"] for cal in found])
        std = np.mean([getattr(cal, f"{name}_std")["bogie_acceleration"] for cal in found])
        # 4 draws: their sample std lies within 0.3-1.8 times the true one with 95 % probability
        assert 0.25 * std < np.std(values, ddof=1) < 2.0 * std, (name, values, std)
    offsets = np.array([cal.odometer_offset for cal in found])
    std = np.mean([cal.odometer_offset_std for cal in found])
    assert 0.25 * std < np.std(offsets, ddof=1) < 2.0 * std, (offsets, std)


def test_the_correlation_length_of_white_and_ar1_noise():
    from railmc.inference.calibration import correlation_length

    rng = np.random.default_rng(1)
    white = rng.standard_normal(20000)
    assert 0.9 < correlation_length(white) < 1.1
    ar = np.zeros(white.size)
    for i in range(1, ar.size):
        ar[i] = 0.8 * ar[i - 1] + white[i]
    # AR(1): 1 + 2 sum 0.8^k = (1 + 0.8) / (1 - 0.8) = 9
    assert 8.0 < correlation_length(ar) < 10.0


def test_the_toml_round_trip_gives_the_calibration_back(calibrated, tmp_path):
    _, cal = calibrated
    path = cal.to_toml(tmp_path / "calibration.toml")
    np.testing.assert_equal(dataclasses.asdict(Calibration.from_toml(path)), dataclasses.asdict(cal))  # NaN == NaN
    with pytest.raises(FileExistsError):
        cal.to_toml(path)
    text = path.read_text().replace("\nscale = ", "\nscale_was = ", 1)
    (tmp_path / "bad.toml").write_text(text)
    with pytest.raises(DataFileError, match=r"bad.toml: lacks \[odometer\] scale"):
        Calibration.from_toml(tmp_path / "bad.toml")
    report = cal.report()
    assert "| gain bogie_acceleration | 1 |" in report and "## Fit residual" in report


def test_apply_removes_the_gain_and_bias_and_maps_the_positions():
    n = 50
    x = np.linspace(0.0, 10.0, n)
    rec = xr.Dataset({"bogie_acceleration": ("scan", np.linspace(-1.0, 2.0, n)),
                      "axle_box_acceleration_1": ("scan", np.linspace(3.0, 1.0, n)),
                      "speed": ("scan", np.full(n, 40.0)),
                      "sample_acceleration": ("sample", np.arange(n, dtype=float)),
                      "sample_position": ("sample", x + 0.1)},
                     coords={"x": ("scan", x), "time": ("scan", x / 40.0)},
                     attrs={"start": "unknown", "scan_spacing": float(x[1] - x[0])})
    cal = Calibration(railmc.VehicleParams(), railmc.TrackParams(), ("bogie_acceleration", "axle_box_acceleration_1"),
                      {"bogie_acceleration": 1.25, "axle_box_acceleration_1": 0.5},
                      {"bogie_acceleration": 0.5, "axle_box_acceleration_1": -1.0}, 0.99, 100.0)
    out = cal.apply(rec)
    np.testing.assert_allclose(out["bogie_acceleration"].values, (np.linspace(-1.0, 2.0, n) - 0.5) / 1.25)
    np.testing.assert_allclose(out["axle_box_acceleration_1"].values, (np.linspace(3.0, 1.0, n) + 1.0) / 0.5)
    np.testing.assert_allclose(out["sample_acceleration"].values, (np.arange(n) - 0.5) / 1.25)
    np.testing.assert_allclose(out["x"].values, 100.0 + 0.99 * x)
    np.testing.assert_allclose(out["sample_position"].values, 100.0 + 0.99 * (x + 0.1))
    np.testing.assert_allclose(out["speed"].values, 0.99 * 40.0)
    assert math.isclose(out.attrs["scan_spacing"], 0.99 * (x[1] - x[0]))
    np.testing.assert_array_equal(out["time"].values, rec["time"].values)
    np.testing.assert_array_equal(rec["bogie_acceleration"].values, np.linspace(-1.0, 2.0, n))  # not changed
    with pytest.raises(ValueError, match="lacks the calibrated channel"):
        cal.apply(rec.drop_vars("axle_box_acceleration_1"))
    with pytest.raises(ValueError, match="calibrated already"):
        cal.apply(out)


def test_the_sleeper_passing_line_reads_the_odometer_scale(line):
    """An axle box's channel over positions 0.4 % long: the line at Ls x 1.004 recorded metres."""
    from railmc.inference.calibration import sleeper_line_scale

    sim, a, b = line
    noisy = railmc.add_noise(sim, 0.03, seed=5, channels=["axle_box_acceleration_1"]).isel(scan=slice(a, b))
    long = noisy.assign_coords(x=LONG * (noisy["x"] - noisy["x"][0]))
    found = sleeper_line_scale(long, channel="axle_box_acceleration_1")
    assert abs(found.scale * LONG - 1) < 2e-4 and found.prominence > 100
    assert math.isclose(found.wavelength, railmc.TrackParams().Ls * LONG, rel_tol=2e-4)
    flat = long.assign(axle_box_acceleration_1=long["axle_box_acceleration_1"] * 0
                       + np.random.default_rng(0).standard_normal(long.sizes["scan"]))
    assert math.isnan(sleeper_line_scale(flat, channel="axle_box_acceleration_1").scale)  # white noise: no line


def test_calibrate_refuses_geometry_properties_and_channels_not_held(calibrated, line):
    recording, _ = calibrated
    with pytest.raises(ValueError, match=r"properties \['Lb'\] lay out the record"):
        calibrate(recording, reference_of(line), properties=["kpw", "Lb"])
    with pytest.raises(ValueError, match="channels must name channels the recording holds"):
        calibrate(recording, reference_of(line), channels=["body_acceleration"])
    with pytest.raises(ValueError, match="unknown property"):
        calibrate(recording, reference_of(line), properties=["stiffness"])


def write_reference(path, x, e, units="# units: x=m; elevation=mm\n"):
    with open(path, "w") as fh:
        fh.write(units + "x,elevation,note\n")
        for xi, ei in zip(x, e):
            fh.write(f"{float(xi)!r},{float(ei)!r},a\n")
    return path


def test_read_reference_takes_units_and_names_what_is_wrong(tmp_path):
    x = np.arange(20) * 0.25
    e = np.sin(x)
    got = read_reference(write_reference(tmp_path / "mm.csv", x, e))
    np.testing.assert_allclose(got[0], x)
    np.testing.assert_allclose(got[1], 1e-3 * e)
    got = read_reference(write_reference(tmp_path / "km.csv", x / 1000, 1e-3 * e, "# units: x=km\n"))
    np.testing.assert_allclose(got[0], x)
    np.testing.assert_allclose(got[1], 1e-3 * e)
    with pytest.raises(DataFileError, match=r"mm_as_m.csv: elevation varies by .* state '# units: elevation=mm'"):
        read_reference(write_reference(tmp_path / "mm_as_m.csv", x, 10 * e, ""))
    bad = write_reference(tmp_path / "bad.csv", x, e)
    bad.write_text(bad.read_text().replace("0.25,", "oops,", 1))
    with pytest.raises(DataFileError, match=r"bad.csv:4: x is not a finite number: 'oops'"):
        read_reference(bad)
    with pytest.raises(DataFileError, match=r"back.csv:\d+: x must increase"):
        read_reference(write_reference(tmp_path / "back.csv", x[::-1], e))
    with pytest.raises(DataFileError, match=r"units.csv: column 'elevation' has units 'in'"):
        read_reference(write_reference(tmp_path / "units.csv", x, e, "# units: elevation=in\n"))


def test_cli_calibrate_writes_the_calibration_refuses_a_bad_reference_and_an_existing_out(line, tmp_path, capsys):
    recording_of(line, tmp_path, seed=11)
    x, e = reference_of(line)
    ref = write_reference(tmp_path / "ref.csv", x, 1e3 * e)
    out = tmp_path / "cal" / "calibration.toml"
    argv = ["calibrate", str(tmp_path / "rec.csv"), "--reference", str(ref), "--out", str(out), "--properties", "kpw"]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "odometer_scale" in printed and "gain bogie_acceleration" in printed
    cal = Calibration.from_toml(out)
    assert abs(cal.gain["bogie_acceleration"] / GAIN - 1) < 0.005 and list(cal.properties) == ["kpw"]
    assert (tmp_path / "cal" / "calibration.md").read_text() == cal.report()
    # an existing --out: refused, unchanged
    before = out.read_text()
    assert main(argv) == EXIT_USAGE
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "calibration.toml exists: replace it with --overwrite" in err[0]
    assert out.read_text() == before
    # a bad reference: one line naming the file and the field, nothing written
    bad = tmp_path / "bad_ref.csv"
    bad.write_text("x,level\n0,1\n")
    other = tmp_path / "other.toml"
    assert main(["calibrate", str(tmp_path / "rec.csv"), "--reference", str(bad), "--out", str(other)]) == EXIT_USAGE
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad_ref.csv" in err[0] and "elevation" in err[0], err
    assert not other.exists() and not other.with_suffix(".md").exists()
