"""The survey of a line with posterior draws: class probabilities, intervals, EN 13848-6 classes, the risk flag.

The lines are made by hand: draws that are the estimate plus a dip in a known share of them, so that
each probability is known by construction (the share of draws given the dip), and the classes of
the EN 13848-6 boundaries are checked at and either side of each boundary.
"""
import numpy as np
import pytest
import xarray as xr
from cli_errors import one_line_error

import railmc
from railmc.cli import main
from railmc.quality import QualityLimits, quality_class, quality_class_bounds
from railmc.reporting import survey as S
from railmc.reporting import survey_report as SR

LIMITS = railmc.quality_limits(150)
X = np.arange(0.0, 1000.0 + 1e-9, 0.1)  # five 200 m segments
N_DRAWS = 10


def dip(x, start, length=10.0, depth=1.0):
    inside = (x >= start) & (x <= start + length)
    return np.where(inside, -0.5 * depth * (1 - np.cos(2 * np.pi * (x - start) / length)), 0.0)


def rough(seed=0):
    """A gentle random profile (D1 std well below every limit)."""
    return 0.2e-3 * np.sin(2 * np.pi * X / 11.0 + seed) + 0.1e-3 * np.sin(2 * np.pi * X / 5.3 + 2 * seed)


def make_line(mean, draws, speed=150 / 3.6):
    finite = np.isfinite(mean)
    return xr.Dataset({"inferred_profile": ("x", mean),
                       "inferred_profile_std": ("x", np.where(finite, 0.3e-3, np.nan)),
                       "inferred_profile_samples": (("sample", "x"), draws),
                       "speed": ("x", np.full(X.size, speed))}, coords={"x": X})


@pytest.fixture(scope="module")
def dipped():
    """Segment 2 (400-600 m) holds an 18 mm dip (intervention) in 3 of 10 draws, segment 4 a 40 mm one (immediate
    action) in 1; the estimate has neither."""
    mean = rough()
    draws = np.stack([rough() for _ in range(N_DRAWS)])
    draws[:3] += dip(X, 495.0, depth=18e-3)
    draws[9] += dip(X, 895.0, depth=40e-3)
    return make_line(mean, draws)


def test_probabilities_are_the_shares_of_draws_at_or_past_each_class(dipped):
    seg = S.survey_segments(dipped, risk=0.3)
    assert list(seg["limit_class"].values) == ["ok"] * 5
    np.testing.assert_allclose(seg["P_intervention"].values, [0, 0, 0.3, 0, 0.1])
    np.testing.assert_allclose(seg["P_alert"].values, [0, 0, 0.3, 0, 0.1])
    np.testing.assert_allclose(seg["P_immediate_action"].values, [0, 0, 0, 0, 0.1])
    assert list(seg["risk_class"].values) == ["ok", "ok", "intervention", "ok", "ok"]
    assert list(seg["at_risk"].values) == [False, False, True, False, False]
    # just above the share: nothing reaches it
    assert not S.survey_segments(dipped, risk=0.31)["at_risk"].values.any()
    assert list(S.survey_segments(dipped, risk=0.1)["risk_class"].values) == [
        "ok", "ok", "intervention", "ok", "immediate_action"]


def test_intervals_are_the_draws_quantiles(dipped):
    seg = S.survey_segments(dipped)
    assert "at_risk" not in seg  # no risk level given
    # segment 0: every draw equals the estimate, so its interval collapses onto it
    for name in ("D1_std", "D1_max"):
        assert seg[f"{name}_lo"].values[0] == pytest.approx(seg[name].values[0], rel=1e-9)
        assert seg[f"{name}_hi"].values[0] == pytest.approx(seg[name].values[0], rel=1e-9)
    # segment 2: 3 of 10 draws hold the dip, so the 95 % quantile is a dipped draw's, the 5 % an undipped one's
    peak = railmc.track_quality(xr.DataArray(rough() + dip(X, 495.0, depth=18e-3), dims="x", coords={"x": X}))
    assert seg["D1_max_hi"].values[2] == pytest.approx(float(peak["D1_max"].values[2]), rel=1e-9)
    assert seg["D1_max_lo"].values[2] == pytest.approx(seg["D1_max"].values[2], rel=1e-9)
    frame = S.segments_frame(seg)
    for column in ("P_alert", "P_intervention", "P_immediate_action", "D1_std_lo", "D1_std_hi", "D1_max_lo",
                   "D1_max_hi", "en_13848_6_class", "P_en_13848_6_class"):
        assert column in frame
    assert frame["D1_max_hi"].iloc[2] == pytest.approx(1e3 * float(peak["D1_max"].values[2]), abs=1e-3)


@pytest.mark.parametrize("speed_kmh, boundaries_mm", [(150.0, (0.65, 0.85, 1.4, 1.85)),
                                                      (160.0, (0.65, 0.85, 1.4, 1.85)),
                                                      (100.0, (0.75, 1.1, 1.8, 2.5)),
                                                      (120.0, (0.75, 1.1, 1.8, 2.5))])
def test_en_13848_6_classes_at_and_either_side_of_each_boundary(speed_kmh, boundaries_mm):
    bounds = quality_class_bounds(speed_kmh)
    assert bounds is not None and "not checked against the standard" in bounds.source
    values, expected = [], []
    for k, b in enumerate(boundaries_mm):
        values += [0.999 * b / 1e3, b / 1e3, 1.001 * b / 1e3]
        expected += ["ABCDE"[k], "ABCDE"[k + 1], "ABCDE"[k + 1]]
    assert list(quality_class(values, bounds)) == expected
    assert list(quality_class([np.nan, 0.0], bounds)) == ["", "A"]


@pytest.mark.parametrize("speed_kmh", [80.0, 60.0, 160.5, 200.0])
def test_no_en_13848_6_class_outside_its_bands(speed_kmh):
    assert quality_class_bounds(speed_kmh) is None


def test_the_survey_leaves_the_en_13848_6_class_empty_outside_its_bands(dipped):
    limits = QualityLimits(**{**{f: getattr(LIMITS, f) for f in ("d1_alert", "d1_intervention",
                                                                 "d1_immediate_action", "d1_std_alert",
                                                                 "std_segment_length", "bound", "source")},
                              "speed_kmh": 200.0})
    seg = S.survey_segments(dipped, limits=limits)
    assert (seg["en_13848_6_class"].values == "").all() and np.isnan(seg["P_en_13848_6_class"].values).all()
    assert "200 km/h" in seg.attrs["en_13848_6_note"]
    seg = S.survey_segments(dipped)
    assert list(seg["en_13848_6_class"].values) == list(quality_class(seg["D1_std"].values,
                                                                      quality_class_bounds(150.0)))
    np.testing.assert_allclose(seg["P_en_13848_6_class"].values[[0, 1, 3]], 1.0)


def test_risk_needs_draws_and_a_probability(dipped):
    plain = dipped.drop_vars("inferred_profile_samples")
    with pytest.raises(ValueError, match="risk needs a line with posterior draws"):
        S.survey_segments(plain, risk=0.1)
    for bad in (0.0, 1.5, "0.1", True):
        with pytest.raises(ValueError, match="risk must be a probability 0 < risk <= 1"):
            S.survey_segments(dipped, risk=bad)
    seg = S.survey_segments(plain)
    assert "P_alert" not in seg and "P_alert" not in S.segments_frame(seg)


def test_the_written_survey_lists_the_segments_at_risk(dipped, tmp_path):
    paths = SR.write_survey(dipped, tmp_path / "out", risk=0.3)
    text = paths["report"].read_text()
    assert "Probabilities from the posterior draws" in text and "1 of 5 segments at risk" in text
    assert "not checked against the standard's text" in text
    import pandas as pd

    table = pd.read_csv(paths["segments"])
    assert list(table["at_risk"]) == [False, False, True, False, False]
    assert table["P_intervention"].iloc[2] == 0.3


@pytest.mark.parametrize("args, pattern", [
    (["--risk", "0.1"], "--risk is for the posterior draws: give --samples"),
    (["--property-uncertainty", "0.05"], "--property-uncertainty is for the posterior draws"),
    (["--samples", "4", "--risk", "2"], "--risk must be a probability"),
    (["--samples", "-1"], "--samples must be an integer >= 0"),
])
def test_the_survey_command_refuses_bad_draw_flags(tmp_path, capsys, args, pattern):
    recording = tmp_path / "rec.csv"
    recording.write_text("time,acceleration,speed\n0,0,40\n0.01,0.1,40\n")
    assert main(["survey", str(recording), "--out", str(tmp_path / "out"), *args]) == 2
    one_line_error(capsys, "railmc survey: error: " + pattern.replace("-", r"\-"))
