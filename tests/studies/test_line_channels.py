"""Which of a line recording's channels its segments stack: LineSettings.channels and a line study's
[survey] channels. A recording built by hand (no simulation, no cluster): the oracles are the channels it holds."""
import numpy as np
import pytest
import xarray as xr

from railmc.studies.line import (
    LineSettings,
    infer_line,
    infer_segment,
    line_fingerprint,
    plan_segments,
    segment_channels,
)
from railmc.studies.line_study import line_study_from_dict

HELD = ["bogie_acceleration", "axle_box_acceleration_1", "bogie_pitch_rate"]  # in railmc's order of channels
SETTINGS = LineSettings(segment_length=200.0, settling=30.0)


def recording(channels=HELD, n=4001, spacing=0.1):
    """A recording over 400 m (railmc.read_recording's layout, its scans alone) holding ``channels``."""
    rng = np.random.default_rng(3)
    x = spacing * np.arange(n)
    return xr.Dataset({**{c: ("scan", rng.standard_normal(n)) for c in channels}, "speed": ("scan", np.full(n, 40.0))},
                      coords={"scan": np.arange(n), "x": ("scan", x), "time": ("scan", x / 40.0)},
                      attrs={"start": "unknown", "scan_spacing": spacing})


def with_channels(channels):
    return LineSettings(segment_length=200.0, settling=30.0, channels=channels)


def test_the_segments_stack_every_channel_held_by_default_or_those_chosen_in_railmc_s_order():
    rec = recording()
    assert SETTINGS.channels is None and segment_channels(rec, SETTINGS) == HELD
    assert segment_channels(rec, with_channels(["bogie_pitch_rate", "bogie_acceleration"])) == [
        "bogie_acceleration", "bogie_pitch_rate"]
    assert with_channels(["bogie_pitch_rate"]).channels == ("bogie_pitch_rate",)  # a tuple: the settings are frozen


def test_a_channel_the_recording_lacks_or_no_channel_at_all_is_refused(tmp_path):
    rec = recording()
    message = (r"^channels names \['body_acceleration'\], which the recording does not hold; it holds "
               r"\['bogie_acceleration', 'axle_box_acceleration_1', 'bogie_pitch_rate'\]$")
    with pytest.raises(ValueError, match=message):
        segment_channels(rec, with_channels(["bogie_acceleration", "body_acceleration"]))
    # before any store is made or a cluster starts
    out = tmp_path / "line.zarr"
    with pytest.raises(ValueError, match=message):
        infer_line(rec, out, settings=with_channels(["body_acceleration"]))
    assert not out.exists()
    with pytest.raises(ValueError, match=r"unknown channel\(s\) \['gyro'\]"):
        with_channels(["gyro"])
    with pytest.raises(ValueError, match="^channels must be a list"):
        with_channels("bogie_acceleration")
    with pytest.raises(ValueError, match="channels"):
        with_channels([])


def test_the_fingerprint_takes_the_channels_only_where_they_change_the_segments():
    rec = recording()
    default = line_fingerprint(rec, SETTINGS)
    # every channel held, in any order: the segments' results are the default's, and so is the fingerprint
    assert line_fingerprint(rec, with_channels(list(reversed(HELD)))) == default
    fewer = line_fingerprint(rec, with_channels(["bogie_acceleration", "bogie_pitch_rate"]))
    assert fewer != default
    assert line_fingerprint(rec, with_channels(["bogie_acceleration"])) not in (default, fewer)
    # a recording of the bounce alone: the bounce named or not, one fingerprint
    bounce = recording(["bogie_acceleration"])
    assert line_fingerprint(bounce, with_channels(["bogie_acceleration"])) == line_fingerprint(bounce, SETTINGS)


class Stop(Exception):
    pass


def test_each_segment_is_inferred_from_the_channels_chosen(monkeypatch):
    import railmc.studies.line as line

    asked = []

    def infer(part, **kwargs):
        asked.append(kwargs["channels"])
        raise Stop

    monkeypatch.setattr(line, "infer", infer)
    rec = recording()
    plan = plan_segments(rec["x"].values, 200.0, 60.0, 30.0)
    for settings in (SETTINGS, with_channels(["bogie_pitch_rate", "bogie_acceleration"])):
        with pytest.raises(Stop):
            infer_segment(rec, settings, plan, 1)
    assert asked == [HELD, ["bogie_acceleration", "bogie_pitch_rate"]]


def test_a_line_study_s_survey_names_its_channels():
    base = {"kind": "line", "name": "gyro", "output": "line.zarr", "recording": "rec.csv",
            "line": {"length": 1000.0, "speed_kmh": [150.0]}}
    assert line_study_from_dict(base).survey.channels is None  # the bounce alone, as before
    study = line_study_from_dict({**base, "survey": {"channels": ["bogie_acceleration", "bogie_pitch_rate"]}})
    assert study.survey.channels == ["bogie_acceleration", "bogie_pitch_rate"]
    with pytest.raises(Exception, match=r"survey\.channels: unknown channel\(s\) \['gyro'\]"):
        line_study_from_dict({**base, "survey": {"channels": ["gyro"]}})
