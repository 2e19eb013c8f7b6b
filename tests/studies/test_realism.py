"""Realism studies: the line study's truth tables, the runs of a realism study, their scores and the report.

Oracles: the definitions of the scores under a known distortion of a hand-made line (an exact
profile scores zero; half the profile halves every band statistic, the D1 band being linear),
the study file's own tables for the runs, and a small real study run through the command line.
"""
import numpy as np
import pandas as pd
import pytest
import xarray as xr
from cli_errors import one_line_error

import railmc
from railmc.cli import main
from railmc.errors import StudyError
from railmc.reporting.realism import realism_scores
from railmc.studies.line_study import LineTruthSpec, line_study_from_dict, recorded_by
from railmc.studies.realism import TREATMENTS, realism_runs, realism_study_from_dict

LINE = {"length": 200.0, "track_class": 5, "seed": 2, "speed_kmh": [130.0], "noise": 0.03}
TRUTH = {"sensor": {"gain": 1.02, "bias": 0.02}, "logger": {"order": 2, "cutoff_hz": 110.0},
         "odometer": {"scale": 1.005, "offset": 2.0, "rate_hz": 10.0}, "vehicle": {"kpw": 5.04e6}}


def study(**changes):
    data = {"kind": "realism", "name": "r", "output": "out", "line": {**LINE, "length": 800.0}, "truth": TRUTH,
            "conditions": {"ideal": [], "sensor": ["sensor"], "all": ["sensor", "logger", "odometer", "vehicle"]}}
    data.update(changes)
    return data


@pytest.mark.parametrize("data, message", [
    (study(truth={"sensor": {"gain": 1.02}}, conditions={"all": ["sensor", "logger"]}),
     r"conditions.all applies \['logger'\], which \[truth\] does not give: add \[truth.logger\]"),
    (study(conditions={"all": ["gyro"]}), "conditions.all.0"),
    (study(treatments=["tamped"]), "treatments.0"),
    (study(reference_length=850.0), "reference_length 850 m leaves nothing of the 800 m line"),
    (study(survey={"reference_length": 50.0}), "survey.reference_length: a realism study calibrates by its"),
    (study(treatments=["corrected", "corrected"]), "treatments must not repeat"),
    (study(conditions={"a/b": []}), "a condition's name must be letters"),
    (study(truth={"sensor": {"gian": 1.0}}), r"truth.sensor: unknown field\(s\) \['gian'\]"),
    (study(truth={"odometer": {"scale": 0.0}}), "truth.odometer: OdometerParams.scale must be > 0"),
    (study(survey={"logger": {"order": 2}}), "survey.logger: a realism study states the logger by its treatments"),
])
def test_a_bad_realism_study_is_refused_naming_the_field(data, message):
    with pytest.raises(StudyError, match=message):
        realism_study_from_dict(data)


def test_each_condition_runs_with_its_tables_alone_under_each_treatment():
    s = realism_study_from_dict(study())
    runs = realism_runs(s)
    assert list(runs) == [(c, t) for c in ("ideal", "sensor", "all") for t in TREATMENTS]
    ideal, sensor, every = runs["ideal", "corrected"], runs["sensor", "uncorrected"], runs["all", "corrected"]
    assert not ideal.truth.differs and ideal.survey.logger == {"filter": "none"}
    assert sensor.truth.sensor == TRUTH["sensor"] and not sensor.truth.logger and sensor.survey.logger is None
    assert every.truth == LineTruthSpec(**TRUTH) and every.survey.logger == TRUTH["logger"]
    assert every.output == "out/all/corrected/line.zarr" and every.recording == "out/all/corrected/recording.parquet"
    calibrated = runs["sensor", "calibrated"]
    assert calibrated.survey.reference_length == 600.0 and calibrated.survey.logger == {"filter": "none"}
    assert every.survey.reference_length is None and s.scored_from == 600.0
    assert len({r.output for r in runs.values()}) == len(runs)


def test_a_line_study_s_truth_tables_are_checked():
    base = {"kind": "line", "name": "l", "output": "l.zarr", "recording": "r.csv", "line": LINE}
    with pytest.raises(StudyError, match=r"truth.vehicle: unknown field\(s\) \['kp'\]"):
        line_study_from_dict({**base, "truth": {"vehicle": {"kp": 1.0}}})
    with pytest.raises(StudyError, match="survey.logger: LoggerParams.order must be"):
        line_study_from_dict({**base, "survey": {"logger": {"order": 0}}})
    assert not line_study_from_dict(base).truth.differs


def test_the_truth_records_through_sensor_logger_and_odometer_in_that_order():
    simulation = railmc.simulate(railmc.fra_profile(10.0, track_class=5, seed=1))
    measured, odometer = recorded_by(simulation, LineTruthSpec(**TRUTH), seed=3)
    logger = railmc.LoggerParams(order=2, cutoff_hz=110.0)
    expected = railmc.log_channels(railmc.sense_channels(simulation, railmc.SensorParams(gain=1.02, bias=0.02),
                                                         seed=3 + 101), logger)
    np.testing.assert_array_equal(measured["bogie_acceleration"].values, expected["bogie_acceleration"].values)
    assert "logger" not in measured.attrs  # filtered, not stated: the survey's logger says what is stated
    assert odometer == railmc.OdometerParams(scale=1.005, offset=2.0, rate_hz=10.0)
    assert measured["speed"].values[0] == pytest.approx(150 / 3.6 / 1.005, rel=1e-12)  # simulate: 150 km/h


def hand_line(scale):
    """A 1 km line whose inferred profile is ``scale`` times a 10 mm dip in an FRA class 5 profile."""
    profile = railmc.fra_profile(1000.0, track_class=5, seed=4)
    x = profile["x"].values
    actual = profile.values - 10e-3 * np.where((x > 500) & (x < 508), np.sin(np.pi * (x - 500) / 8) ** 2, 0.0)
    return xr.Dataset({"inferred_profile": ("x", scale * actual), "inferred_profile_std": ("x", np.full(x.size, 1e-4)),
                       "actual_profile": ("x", actual)}, coords={"x": x})


def test_an_exact_survey_scores_zero_and_finds_every_segment():
    scores = realism_scores(hand_line(1.0))
    assert scores["D1_error"] == 0 and scores["D1_std_bias"] == 0 and scores["D1_max_low"] == 0
    assert scores["segments"] == 5 and scores["intervention_actual"] >= 1
    for name in ("alert", "intervention", "immediate_action"):
        assert scores[f"{name}_hits"] == scores[f"{name}_actual"]
        assert scores[f"{name}_misses"] == scores[f"{name}_false_alarms"] == 0


def test_half_the_profile_reads_half_the_d1_statistics_low():
    exact, half = realism_scores(hand_line(1.0)), realism_scores(hand_line(0.5))
    segments = railmc.reporting.survey.survey_segments(hand_line(1.0))
    assert half["D1_std_bias"] == pytest.approx(-0.5e3 * float(segments["actual_D1_std"].mean()), rel=1e-9)
    assert half["D1_max_low"] == pytest.approx(0.5e3 * float(segments["actual_D1_max"].mean()), rel=1e-9)
    assert half["D1_max_low_worst"] == pytest.approx(0.5e3 * float(segments["actual_D1_max"].max()), rel=1e-9)
    assert half["intervention_misses"] >= 1 and exact["intervention_misses"] == 0


def test_a_small_realism_study_runs_and_reports(tmp_path, dask_client, monkeypatch, capsys):
    """Two conditions, one treatment, 200 m each: a run, its report, and a second run refused."""
    import tomli_w

    monkeypatch.chdir(tmp_path)
    data = study(conditions={"ideal": [], "sensor": ["sensor"]}, treatments=["uncorrected"], output="res", line=LINE)
    (tmp_path / "r.toml").write_text(tomli_w.dumps(data), encoding="utf-8")
    address = ["--scheduler", dask_client.scheduler.address]
    assert main(["run", "r.toml", *address]) == 0
    out = capsys.readouterr().out
    assert "2 surveys of a 0.2 km line" in out and "realism.md" in out
    table = pd.read_csv(tmp_path / "res" / "realism.csv")
    assert list(table["condition"]) == ["ideal", "sensor"] and list(table["treatment"]) == ["uncorrected"] * 2
    assert np.all(table["D1_error"] > 0) and np.all(table["D1_error"] < 2.0)  # mm: a real, reasonable survey
    for condition in ("ideal", "sensor"):
        assert (tmp_path / "res" / condition / "uncorrected" / "line.zarr").is_dir()
    md = (tmp_path / "res" / "realism.md").read_text()
    assert "| sensor | uncorrected |" in md and "[truth.sensor] gain = 1.02, bias = 0.02" in md
    assert "Surveys made by railmc at commit" in md
    before = (tmp_path / "res" / "realism.csv").read_bytes()
    assert main(["run", "r.toml", *address]) == 2
    one_line_error(capsys, r"^railmc run: error: .*exists: .*--overwrite")
    assert (tmp_path / "res" / "realism.csv").read_bytes() == before
