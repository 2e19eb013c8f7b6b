"""Line study files: validation by name, and the defects they add to the line's profile."""
import numpy as np
import pytest

from railmc import StudyError
from railmc.inference.recording_problem import SETTLING_LENGTH
from railmc.studies.line_study import is_line_study, line_profile_with_defects, line_study_from_dict, load_line_study

LINE = {"kind": "line", "name": "t", "output": "out/line.zarr", "recording": "out/rec.csv",
        "line": {"length": 400.0, "track_class": 6, "speed_kmh": [120.0, 140.0],
                 "defects": [{"kind": "dip", "start": 100.0, "length": 8.0, "depth_mm": 15.0},
                             {"kind": "hump", "start": 250.0, "length": 3.0, "depth_mm": 10.0}]}}


def with_line(**line):
    return {**LINE, "line": {**LINE["line"], **line}}


@pytest.mark.parametrize("data, field", [
    ({**LINE, "colour": 1}, "colour"),
    (with_line(speed_kmh=[]), "line.speed_kmh"),
    (with_line(speed_kmh=[120.0, -5.0]), "line.speed_kmh"),
    (with_line(defects=[{"kind": "pothole", "start": 1.0, "length": 1.0, "depth_mm": 1.0}]), "line.defects.0.kind"),
    (with_line(defects=[{"kind": "dip", "start": 395.0, "length": 8.0, "depth_mm": 5.0}]), "line"),
    ({**LINE, "output": "out/line.nc"}, "output"),
    ({**LINE, "recording": "out/rec.txt"}, "recording"),
])
def test_bad_fields_are_named(data, field):
    with pytest.raises(StudyError, match=rf"\n  {field.replace('.', r'[.]')}"):
        line_study_from_dict(data)


def test_kind_tells_a_line_study_apart(tmp_path):
    line = tmp_path / "line.toml"
    line.write_text('kind = "line"\nname = "t"\noutput = "a.zarr"\nrecording = "r.csv"\n'
                    '[line]\nlength = 100.0\nspeed_kmh = [130.0]\n')
    other = tmp_path / "study.toml"
    other.write_text('name = "s"\n')
    assert is_line_study(line) and not is_line_study(other) and not is_line_study(tmp_path / "missing.toml")
    study = load_line_study(line)
    assert study.survey.settling == SETTLING_LENGTH and study.survey.start == "open"
    assert study.line.noise == 0.03 and study.line.defects == []
    # a start at rest without a settling: the rest start's own 60 m (its longer transient), as LineSettings takes it
    line.write_text(line.read_text() + '[survey]\nstart = "rest"\n')
    assert load_line_study(line).survey.settling == 60.0
    line.write_text(line.read_text() + 'settling = 40.0\n')
    assert load_line_study(line).survey.settling == 40.0


def test_defects_are_raised_cosines_of_their_depth():
    spec = line_study_from_dict(LINE).line
    plain, _ = line_profile_with_defects(spec.model_copy(update={"defects": []}))
    profile, defects = line_profile_with_defects(spec)
    x = profile["x"].values
    added = profile.values - plain.values
    assert np.array_equal(plain["x"].values, x)
    # nothing added outside the defects; at each defect's middle the full depth, signed
    outside = ~(((x >= 100.0) & (x <= 108.0)) | ((x >= 250.0) & (x <= 253.0)))
    assert np.abs(added[outside]).max() == 0.0
    for start, length, amplitude in ((100.0, 8.0, -15e-3), (250.0, 3.0, 10e-3)):
        inside = (x >= start) & (x <= start + length)
        expected = amplitude * np.sin(np.pi * (x[inside] - start) / length) ** 2  # (1 - cos 2a) / 2 = sin^2 a
        np.testing.assert_allclose(added[inside], expected, rtol=0, atol=1e-15)
    assert [d["kind"] for d in defects] == ["dip", "hump"]
    assert defects[0]["amplitude"] == pytest.approx(-0.015) and defects[1]["amplitude"] == pytest.approx(0.010)
