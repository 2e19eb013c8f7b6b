"""A recording's plausibility: every check fires on a recording made wrong on purpose, and on none of the plain ones.

The plain recordings are railmc's own: the default car over 300 m of FRA class 1, 4 or 6 track
at 120 to 150 km/h with 3 % noise, written to a CSV file and read back. The wrong ones are
the same made wrong as a user would: the acceleration in g labelled m s-2, the time in ms
labelled s, a dead sensor, km/h read as m/s, a slow logger. The ranges the tests hold the
checks to are worked out here from their definitions (the Nyquist rate of a 3 m wave at the
top speed, 400 km/h, 1.5 m), not read from the code under test.
"""
import argparse
import json
import math
import time
import warnings

import numpy as np
import pandas as pd
import pytest

import railmc
from railmc import PlausibilityError, PlausibilityWarning, check_plausibility
from railmc.cli import main
from railmc.cli.plausibility import check_recording
from railmc.params import GRAVITY, SimulationParams, SpeedProfile
from railmc.recording.plausibility import (
    expected_rms,
    findings_of,
    plausibility_attrs,
    survey_lines,
)
from railmc.studies.line import LineSettings, check_line_plausibility, infer_line

#: the surveys' strip maps and pages are placeholders: these tests read the surveys' tables and text
pytestmark = pytest.mark.usefixtures("survey_figures_not_drawn")

LENGTH = 300.0
KMH = (120.0, 150.0)


def simulated(track_class: int, seed: int = 5):
    """The default car over FRA track of ``track_class`` at 120 to 150 km/h, 3 % noise (a simulation's Dataset)."""
    profile = railmc.fra_profile(LENGTH, track_class=track_class, seed=seed)
    sim = SimulationParams(speed=SpeedProfile.from_kmh("position", [0.0, LENGTH], KMH))
    return railmc.add_noise(railmc.simulate(profile, sim=sim), 0.03, seed=seed)


def csv_of(ds, path, *, time_factor=1.0, acceleration_factor=1.0, speed_factor=1.0, every=1):
    """A recording file of a simulation as a logger would write it, its columns scaled (units a user got wrong)."""
    frame = pd.DataFrame({"time": ds["time"].values * time_factor,
                          "acceleration": ds["bogie_acceleration"].values * acceleration_factor,
                          "speed": ds["speed"].values * speed_factor}).iloc[::every]
    with open(path, "w", encoding="utf-8") as fh:
        fh.write("# units: time=s; acceleration=m s-2; speed=m/s\n")
        frame.to_csv(fh, index=False)
    return path


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    return tmp_path_factory.mktemp("plausibility")


@pytest.fixture(scope="module")
def class4(files):
    return simulated(4)


@pytest.fixture(scope="module")
def recording(files, class4):
    return railmc.read_recording(railmc.write_recording(class4, files / "class4.csv"))


@pytest.fixture(scope="module")
def g_file(files, class4):
    return csv_of(class4, files / "in_g.csv", acceleration_factor=1.0 / GRAVITY)


def checks(report, severity=None):
    return [f.check for f in report.findings if severity is None or f.severity == severity]


# -- the plain recordings pass ---------------------------------------------------------------------------------

def test_a_class_4_recording_at_120_to_150_kmh_passes_without_a_warning(recording):
    report = check_plausibility(recording)
    assert report.findings == [] and report.notes == []
    stats = report.statistics
    assert stats["speed_kmh"][0] == pytest.approx(120, abs=3) and stats["speed_kmh"][1] == pytest.approx(150, abs=1)
    # the expectation is the model's own response to class-4 track: the recording is one, of another seed
    assert stats["d1_rms"] == pytest.approx(stats["expected_d1_rms"][4], rel=0.25)
    assert stats["expected_d1_rms"][6] < stats["d1_rms"] < stats["expected_d1_rms"][1]


@pytest.mark.parametrize("track_class", [1, 6])
def test_the_roughest_and_the_smoothest_fra_class_pass_too(files, track_class):
    rec = railmc.read_recording(railmc.write_recording(simulated(track_class), files / f"class{track_class}.csv"))
    report = check_plausibility(rec)
    assert report.findings == []
    assert report.statistics["d1_rms"] == pytest.approx(report.statistics["expected_d1_rms"][track_class], rel=0.25)


def test_the_classes_expected_rms_scale_as_the_root_of_their_psd_level():
    """The model is linear: class 6's run gives class 4's times sqrt(A_v6 / A_v4) (0.0339 / 0.5376 cm^2 rad/m)."""
    d6, whole6 = expected_rms(150.0, 6)
    d4, whole4 = expected_rms(150.0, 4)
    assert d6 == pytest.approx(d4 * math.sqrt(0.0339 / 0.5376), rel=1e-5)
    assert whole6 == pytest.approx(whole4 * math.sqrt(0.0339 / 0.5376), rel=1e-5)
    assert 0 < d4 < whole4  # the D1 band is a part of the signal


# -- units read wrong ------------------------------------------------------------------------------------------

def test_acceleration_in_g_read_as_m_s2_is_an_error_naming_the_units(g_file):
    report = check_plausibility(railmc.read_recording(g_file))
    assert checks(report) == ["acceleration"] and checks(report, "error") == ["acceleration"]
    assert "looks like g read as m s-2" in report.errors[0].message
    assert "--acceleration-units g" in report.errors[0].message
    with pytest.raises(PlausibilityError, match=r"in_g\.csv: implausible recording: .*acceleration_units='g'"):
        report.raise_errors()
    # read in g, as the file's units now say, it passes
    assert check_plausibility(railmc.read_recording(g_file, acceleration_units="g")).findings == []


def test_acceleration_in_g_on_class_2_track_is_a_warning(files):
    """Class 2 in g is 1/9.81 of sqrt(1.0181 / 0.0339) = 0.56 of class 6's RMS: below it by less than 2."""
    rec = railmc.read_recording(csv_of(simulated(2), files / "class2_g.csv", acceleration_factor=1.0 / GRAVITY))
    report = check_plausibility(rec)
    assert checks(report, "warning") == ["acceleration"] and report.errors == []
    assert "looks like g read as m s-2" in report.warnings[0].message


def test_m_s2_read_as_g_is_an_error_naming_the_units(files, class4):
    path = csv_of(class4, files / "m_s2.csv")
    report = check_plausibility(railmc.read_recording(path, acceleration_units="g"))
    assert checks(report, "error") == ["acceleration"]
    assert "looks like m s-2 read as g" in report.errors[0].message


def test_speed_above_400_kmh_is_an_error(files, class4):
    """km/h read as m/s: 120 to 150 km/h are read as 432 to 540 km/h (the reading refuses rows above 540)."""
    rec = railmc.read_recording(csv_of(class4, files / "kmh.csv", speed_factor=2.9, time_factor=1 / 2.9))
    assert rec["speed"].values.max() * 3.6 > 400
    report = check_plausibility(rec)
    assert checks(report, "error") == ["speed"]
    assert "above 400 km/h" in report.errors[0].message and "'m/s'" in report.errors[0].message
    below = rec.copy()
    below["speed"] = below["speed"] * (399.0 / 3.6 / float(rec["speed"].values.max()))
    assert "speed" not in checks(check_plausibility(below))


def test_time_in_ms_read_as_s_is_one_error_before_any_work(files, class4, tmp_path):
    rec = railmc.read_recording(csv_of(class4, files / "ms.csv", time_factor=1e3))
    report = check_plausibility(rec)
    assert [(f.check, f.severity) for f in report.findings] == [("logger_rate", "error")]
    assert "time_units='ms'" in report.errors[0].message
    # infer_line refuses it before a cluster starts or a store is made
    out = tmp_path / "line.zarr"
    t0 = time.perf_counter()
    with pytest.raises(PlausibilityError, match="logger's rate 0.5 Hz"):
        infer_line(rec, out, workers=1)
    assert time.perf_counter() - t0 < 30 and not out.exists()


# -- the logger's rate and the grid --------------------------------------------------------------------------

def with_rate(recording, rate):
    out = recording.copy()
    out.attrs = {**recording.attrs, "sample_rate": float(rate)}
    return out


def test_the_logger_rate_against_the_nyquist_rate_of_3_m_at_the_top_speed(recording):
    top = float(recording["speed"].values.max())
    nyquist = 2 * top / 3.0  # Hz: two samples a 3 m wave at the top speed
    assert nyquist == pytest.approx(2 * 150 / 3.6 / 3, rel=1e-3)  # 27.8 Hz at 150 km/h
    assert checks(check_plausibility(with_rate(recording, 0.99 * nyquist)), "error") == ["logger_rate"]
    assert checks(check_plausibility(with_rate(recording, 1.01 * nyquist))) == ["logger_rate"]  # a warning
    assert checks(check_plausibility(with_rate(recording, 1.01 * nyquist)), "error") == []
    assert checks(check_plausibility(with_rate(recording, 1.51 * nyquist))) == []  # past 2 m's Nyquist rate
    assert checks(check_plausibility(with_rate(recording, 6e4)), "warning") == ["logger_rate"]  # s read as ms?


def test_a_half_hertz_logger_is_refused(files):
    n = 40
    t = 2.0 * np.arange(n)  # 0.5 Hz
    frame = pd.DataFrame({"time": t, "acceleration": np.random.default_rng(1).normal(0, 2, n),
                          "speed": np.full(n, 40.0)})
    path = files / "half_hertz.csv"
    with open(path, "w", encoding="utf-8") as fh:
        fh.write("# units: time=s; acceleration=m s-2; speed=m/s\n")
        frame.to_csv(fh, index=False)
    report = check_plausibility(railmc.read_recording(path, spacing=0.5))
    assert checks(report, "error") == ["logger_rate"]
    assert "0.5 Hz is below 26.67 Hz" in report.errors[0].message  # 2 x 40 m/s / 3 m


@pytest.mark.parametrize("spacing, severity", [(1.5, "error"), (1.2, "warning"), (0.9, None)])
def test_a_grid_that_cannot_resolve_3_m(files, class4, spacing, severity):
    rec = railmc.read_recording(railmc.write_recording(class4, files / "spacing.csv", overwrite=True),
                                spacing=spacing)
    report = check_plausibility(rec)
    found = [f.severity for f in report.findings if f.check == "spacing"]
    assert found == ([severity] if severity else [])


# -- a flat channel --------------------------------------------------------------------------------------------

def with_samples(recording, values):
    out = recording.copy(deep=True)
    out["sample_acceleration"].values[:] = values
    return out


def test_a_dead_sensor_is_an_error_not_a_crash(files, class4, tmp_path):
    rec = railmc.read_recording(csv_of(class4, files / "zero.csv", acceleration_factor=0.0))
    report = check_plausibility(rec)
    assert [(f.check, f.severity) for f in report.findings] == [("flat", "error")]
    assert "every sample 0 m s-2" in report.errors[0].message
    with pytest.raises(PlausibilityError, match="flat"):
        infer_line(rec, tmp_path / "line.zarr", workers=1)


def test_flat_held_and_clipped_channels(recording):
    a = recording["sample_acceleration"].values
    n = a.size
    rng = np.random.default_rng(3)
    cases = {
        "constant": (np.full(n, 0.7), "error"),
        "below the floor": (rng.normal(0.0, 0.005, n), "error"),  # 0.005 m s-2 < 0.01
        "held ten samples": (np.repeat(a[::10], 10)[:n], "error"),  # 90 % repeat the one before
        "held four samples": (np.repeat(a[::4], 4)[:n], "warning"),  # 75 %
        "clipped": (np.clip(a, -3.0, 3.0), "warning"),
    }
    for name, (values, severity) in cases.items():
        found = [f.severity for f in check_plausibility(with_samples(recording, values)).findings if f.check == "flat"]
        assert found == [severity], name
    assert np.mean(np.abs(a) >= 3.0) > 0.01  # the clipped case clips more than 1 % of the samples


# -- the line's checks, the store, the survey and the command line ----------------------------------------------

def test_infer_line_checks_accepts_or_skips(recording, g_file):
    wrong = railmc.read_recording(g_file)
    settings = LineSettings()
    with pytest.raises(PlausibilityError, match="accept"):
        check_line_plausibility(wrong, settings, "check")
    with pytest.warns(PlausibilityWarning, match="looks like g"):
        report = check_line_plausibility(wrong, settings, "accept")
    assert checks(report, "error") == ["acceleration"]
    assert check_line_plausibility(wrong, settings, "skip") is None
    with pytest.raises(ValueError, match="plausibility must be one of"):
        check_line_plausibility(recording, settings, "maybe")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert check_line_plausibility(recording, settings).findings == []
    # what the store keeps, and what the survey repeats of it
    attrs = plausibility_attrs(report, "accept")
    mode, found = findings_of(json.loads(json.dumps(attrs)))
    assert mode == "accept" and found == report.findings
    lines = survey_lines(attrs)
    assert len(lines) == 1 and lines[0].startswith("Error, inferred all the same (--accept-implausible)")
    assert survey_lines(plausibility_attrs(check_line_plausibility(recording, settings), "check")) == []
    assert "not checked" in survey_lines(plausibility_attrs(None, "skip"))[0]
    assert survey_lines({}) == []  # a store made before the checks


def test_the_command_prints_each_warning_once(files, capsys):
    rec = railmc.read_recording(csv_of(simulated(2), files / "class2_g_cli.csv", acceleration_factor=1.0 / GRAVITY))
    args = argparse.Namespace(accept_implausible=False)
    assert check_recording(args, rec, LineSettings()) == "check"
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("warning: class2_g_cli.csv: the acceleration's RMS")


def test_survey_of_a_recording_in_g_exits_2_in_seconds_naming_the_units(g_file, tmp_path, capsys):
    out = tmp_path / "survey"
    t0 = time.perf_counter()
    assert main(["survey", str(g_file), "--out", str(out), "--workers", "1"]) == 2
    assert time.perf_counter() - t0 < 30
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("railmc survey: error: in_g.csv: implausible recording")
    assert "--acceleration-units g" in lines[0] and "--accept-implausible" in lines[0]
    assert not out.exists()
    capsys.readouterr()
    assert main(["infer", str(g_file), "--out", str(tmp_path / "line.zarr"), "--workers", "1"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "--acceleration-units g" in lines[0]
