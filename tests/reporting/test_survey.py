"""The survey of a line: limit classes of hand-made profiles, the CSV, detection counts, defects, files."""
import json
import time

import numpy as np
import pandas as pd
import pytest
import xarray as xr
from scipy import signal

import railmc
import railmc.reporting
from railmc.reporting import survey as S
from railmc.reporting import survey_report as SR

LIMITS = railmc.quality_limits(150)
# a 1000 m profile on a 0.05 m grid: five 200 m segments
X = np.arange(0.0, 1000.0 + 1e-9, 0.05)


def dip(x, start, length=10.0, depth=1.0):
    """A sine-shaped dip: one period of ``-depth (1 - cos(2 pi (x - start) / length)) / 2``."""
    inside = (x >= start) & (x <= start + length)
    return np.where(inside, -0.5 * depth * (1 - np.cos(2 * np.pi * (x - start) / length)), 0.0)


def make_line(x, inferred, actual=None, std=0.5e-3, **attrs):
    data = {"inferred_profile": ("x", inferred),
            "inferred_profile_std": ("x", np.where(np.isfinite(inferred), std, np.nan))}
    if actual is not None:
        data["actual_profile"] = ("x", actual)
    return xr.Dataset(data, coords={"x": x}, attrs=attrs)


def d1_peak_of(profile, x, segment):
    """D1 mean to peak of one 200 m segment, by railmc.track_quality (the reference the dips are scaled by)."""
    q = railmc.track_quality(xr.DataArray(profile, dims="x", coords={"x": x}))
    return float(q["D1_max"].values[segment])


@pytest.fixture(scope="module")
def reference_peak():
    """D1 peak of a 1 m deep 10 m dip in the middle of segment 2, checked against scipy's own band-pass."""
    ref = dip(X, 495.0)
    peak = d1_peak_of(ref, X, 2)
    # the gain the test relies on, measured independently of railmc: the same Butterworth by scipy
    sos = signal.butter(4, [1 / 25, 1 / 3], "bandpass", fs=1 / 0.05, output="sos")
    d1 = signal.sosfiltfilt(sos, ref)
    part = d1[(X >= 400) & (X < 600)]
    assert peak == pytest.approx(np.abs(part - part.mean()).max(), rel=1e-4)
    assert 0.4 < peak < 0.9  # a 10 m dip sits in D1 (its mean is not)
    return peak


@pytest.mark.parametrize("limit, below, above", [("d1_alert", "ok", "alert"),
                                                 ("d1_intervention", "alert", "intervention"),
                                                 ("d1_immediate_action", "intervention", "immediate_action")])
def test_an_isolated_dip_just_below_and_just_above_a_limit(reference_peak, limit, below, above):
    value = getattr(LIMITS, limit)
    for factor, expected in ((0.98, below), (1.02, above)):
        profile = dip(X, 495.0, depth=factor * value / reference_peak)
        seg = S.survey_segments(make_line(X, profile), limits=LIMITS)
        assert seg["D1_max"].values[2] == pytest.approx(factor * value, rel=1e-6)
        if limit == "d1_alert":
            assert seg["D1_std"].values[2] < LIMITS.d1_std_alert  # the std limit plays no part here
        assert list(seg["limit_class"].values) == ["ok", "ok", expected, "ok", "ok"], (limit, factor)


def test_waves_whose_d1_std_sits_just_below_and_just_above_the_std_limit():
    rng = np.random.default_rng(7)
    wavelengths = rng.uniform(5.0, 15.0, 40)
    phases = rng.uniform(0, 2 * np.pi, 40)
    waves = np.sin(2 * np.pi * X[None, :] / wavelengths[:, None] + phases[:, None]).sum(axis=0)
    ref = railmc.track_quality(xr.DataArray(waves, dims="x", coords={"x": X}))
    ref_std = ref["D1_std"].values
    for factor in (0.98, 1.02):
        scale = factor * LIMITS.d1_std_alert / ref_std.max()
        seg = S.survey_segments(make_line(X, scale * waves), limits=LIMITS)
        assert np.all(seg["D1_max"].values < LIMITS.d1_alert)  # only the std limit decides
        np.testing.assert_allclose(seg["D1_std"].values, scale * ref_std, rtol=1e-9)
        expected = np.where(scale * ref_std >= LIMITS.d1_std_alert, "alert", "ok")
        assert list(seg["limit_class"].values) == list(expected)
        assert seg["limit_class"].values[np.argmax(ref_std)] == ("ok" if factor < 1 else "alert")
    assert "ok" in expected  # the other segments stay below it


def test_partly_inferred_segments_are_classified_from_their_inferred_part(reference_peak):
    profile = dip(X, 345.0, depth=1.02 * LIMITS.d1_intervention / reference_peak)
    # the truth has an immediate-action dip at 250 m, where nothing was inferred
    actual = profile + dip(X, 245.0, depth=2 * LIMITS.d1_immediate_action / reference_peak)
    inferred = np.where(X >= 300.0, profile, np.nan)
    inferred[X > 950.0] = np.nan
    seg = S.survey_segments(make_line(X, inferred, actual), limits=LIMITS)
    assert list(seg["segment"].values) == [1, 2, 3, 4]  # segment 0 not inferred at all: left out
    assert list(seg["segment_start"].values) == [200.0, 400.0, 600.0, 800.0]
    np.testing.assert_allclose(seg["inferred_fraction"].values, [0.5, 1.0, 1.0, 0.75], atol=1e-3)
    assert list(seg["limit_class"].values) == ["intervention", "ok", "ok", "ok"]
    # the actual statistics are taken over the same (inferred) samples: the dip at 250 m is not counted
    assert list(seg["actual_limit_class"].values) == ["intervention", "ok", "ok", "ok"]
    q = railmc.track_quality(xr.DataArray(inferred, dims="x", coords={"x": X}))
    d1 = q["D1"].values[(X >= 300) & (X < 400)]
    assert seg["D1_max"].values[0] == pytest.approx(np.abs(d1 - d1.mean()).max(), rel=1e-12)
    assert seg["D1_std"].values[0] == pytest.approx(np.std(d1), rel=1e-12)
    assert set(seg["limit_class"].values) <= set(railmc.inference.quality.LIMIT_CLASSES)


def test_a_whole_segment_agrees_with_track_quality():
    rng = np.random.default_rng(3)
    profile = np.cumsum(rng.normal(0, 1e-4, X.size))
    seg = S.survey_segments(make_line(X, profile, profile), limits=LIMITS)
    q = railmc.track_quality(xr.DataArray(profile, dims="x", coords={"x": X}), limits=LIMITS)
    for name in ("D1_std", "D2_std", "D1_max", "D2_max", "limit_class"):
        np.testing.assert_array_equal(seg[name].values, q[name].values)
        np.testing.assert_array_equal(seg[f"actual_{name}"].values, q[name].values)
    np.testing.assert_allclose(seg["chord_max"].values, [np.nanmax(np.abs(q["chord_mid_ordinate"].values[
        (X >= s) & (X < s + 200 if s < 800 else X <= 1000)])) for s in (0, 200, 400, 600, 800)])
    np.testing.assert_allclose(seg["profile_std"].values, 0.5e-3)
    assert np.all(seg["D1_std_error"].values == 0)


# -- a line with known segments: detection counts -------------------------------------------

X2 = np.arange(0.0, 2000.0 + 1e-9, 0.1)
# D1 peak (mm) of the dip in the middle of each of the ten 200 m segments; 0: none
ACTUAL_PEAKS = [0, 8, 16, 30, 0, 8, 0, 16, 0, 0]
INFERRED_PEAKS = [0, 8, 8, 30, 8, 0, 16, 16, 0, 0]
ACTUAL_CLASSES = ["ok", "alert", "intervention", "immediate_action", "ok", "alert", "ok", "intervention", "ok", "ok"]
INFERRED_CLASSES = ["ok", "alert", "alert", "immediate_action", "alert", "ok", "intervention", "intervention", "ok",
                    "ok"]


def profile_of(peaks_mm):
    ref_peak = d1_peak_of(dip(X2, 95.0), X2, 0)
    out = np.zeros(X2.size)
    for k, peak in enumerate(peaks_mm):
        out += dip(X2, 200.0 * k + 95.0, depth=peak * 1e-3 / ref_peak)
    return out


@pytest.fixture(scope="module")
def known_segments():
    line = make_line(X2, profile_of(INFERRED_PEAKS), profile_of(ACTUAL_PEAKS))
    return S.survey_segments(line, limits=LIMITS)


def test_detection_table_counts_hits_misses_and_false_alarms(known_segments):
    assert list(known_segments["actual_limit_class"].values) == ACTUAL_CLASSES
    assert list(known_segments["limit_class"].values) == INFERRED_CLASSES
    table = S.detection_table(known_segments).set_index("limit_class")
    # by hand from the two lists above
    expected = pd.DataFrame({"segments": [10, 10, 10], "actual": [5, 3, 1], "inferred": [6, 3, 1],
                             "hits": [4, 2, 1], "misses": [1, 1, 0], "false_alarms": [2, 1, 0]},
                            index=pd.Index(["alert", "intervention", "immediate_action"], name="limit_class"))
    pd.testing.assert_frame_equal(table, expected, check_dtype=False)
    np.testing.assert_allclose(known_segments["D1_max_error"].values,
                               known_segments["D1_max"].values - known_segments["actual_D1_max"].values)


def test_detection_table_needs_the_truth():
    seg = S.survey_segments(make_line(X2, profile_of(INFERRED_PEAKS)), limits=LIMITS)
    assert "actual_limit_class" not in seg
    with pytest.raises(ValueError, match="actual_limit_class"):
        S.detection_table(seg)


# -- the CSV -----------------------------------------------------------------------------

def test_segments_csv_in_mm_one_row_per_segment(known_segments, tmp_path):
    path = S.write_segments_csv(known_segments, tmp_path / "segments.csv")
    text = path.read_text(encoding="utf-8")
    assert not text.startswith("#")
    df = pd.read_csv(path)
    assert list(df.columns[:7]) == ["segment_start", "segment_end", "D1_std", "D2_std", "D1_max", "D2_max",
                                    "limit_class"]
    assert {"chord_max", "profile_std", "inferred_fraction", "actual_D1_std", "actual_limit_class",
            "D1_std_error"} <= set(df.columns)
    assert len(df) == known_segments.sizes["segment"] == 10
    np.testing.assert_allclose(df["segment_start"], known_segments["segment_start"].values)
    np.testing.assert_allclose(df["segment_end"], known_segments["segment_end"].values)
    for name in ("D1_std", "D2_std", "D1_max", "D2_max", "chord_max", "profile_std", "actual_D1_max",
                 "D1_std_error"):
        np.testing.assert_allclose(df[name], 1e3 * known_segments[name].values, atol=5e-4, err_msg=name)
    assert list(df["limit_class"]) == INFERRED_CLASSES
    assert list(df["actual_limit_class"]) == ACTUAL_CLASSES
    assert df["D1_max"].iloc[3] == pytest.approx(30.0, abs=1e-3)  # the designed 30 mm peak, in mm


def test_segments_csv_refuses_to_overwrite_without_the_flag(known_segments, tmp_path):
    path = tmp_path / "segments.csv"
    path.write_text("keep me\n", encoding="utf-8")
    with pytest.raises(FileExistsError, match="--overwrite"):
        S.write_segments_csv(known_segments, path)
    assert path.read_text(encoding="utf-8") == "keep me\n"
    S.write_segments_csv(known_segments, path, overwrite=True)
    assert path.read_text(encoding="utf-8").startswith("segment_start,segment_end,")
    assert [p.name for p in tmp_path.iterdir()] == ["segments.csv"]  # nothing left beside it


# -- defects -------------------------------------------------------------------------------

def test_defect_detection_of_known_dips(tmp_path):
    ref_peak = d1_peak_of(dip(X, 495.0), X, 2)
    depth = {"alert": 8e-3 / ref_peak, "intervention": 12e-3 / ref_peak, "joint": 2e-3}
    defects = [{"kind": "dip", "start": 300.0, "length": 10.0, "amplitude": -depth["alert"]},
               {"kind": "joint", "start": 500.0, "length": 10.0, "amplitude": -depth["joint"]},
               {"kind": "joint", "start": 600.0, "length": 10.0, "amplitude": -depth["joint"]},
               {"kind": "dip", "start": 700.0, "length": 10.0, "amplitude": -depth["intervention"]},
               {"kind": "hump", "start": 40.0, "length": 10.0, "amplitude": depth["alert"]}]
    parts = [dip(X, d["start"], d["length"], -d["amplitude"]) for d in defects]
    actual = sum(parts)
    # inferred: 90 % of the first two, 40 % of the second joint, the intervention dip missed, the hump not inferred
    inferred = 0.9 * parts[0] + 0.9 * parts[1] + 0.4 * parts[2]
    inferred[X < 100.0] = np.nan
    line = make_line(X, inferred, actual, defects=json.dumps(defects))
    seg = S.survey_segments(line, limits=LIMITS)
    table = S.defect_detection(line, seg, LIMITS)
    assert list(table["kind"]) == ["dip", "joint", "joint", "dip", "hump"]
    np.testing.assert_allclose(table["amplitude_mm"], [1e3 * d["amplitude"] for d in defects])
    # the local peak by hand: mean to peak of D1 within 12.5 m of the defect
    d1 = railmc.track_quality(xr.DataArray(actual, dims="x", coords={"x": X}))["D1"].values
    for k, d in enumerate(defects):
        part = d1[(X >= d["start"] - 12.5) & (X <= d["start"] + d["length"] + 12.5)]
        assert table["actual_D1_peak_mm"][k] == pytest.approx(1e3 * np.abs(part - part.mean()).max(), rel=1e-9)
    assert table["actual_D1_peak_mm"][0] == pytest.approx(8.0, rel=0.05)
    assert list(table["actual_class"]) == ["alert", "ok", "ok", "intervention", "alert"]
    assert list(table["inferred_class"]) == ["alert", "ok", "ok", "ok", "not_inferred"]
    assert table["inferred_D1_peak_mm"][0] == pytest.approx(0.9 * table["actual_D1_peak_mm"][0], rel=1e-3)
    assert list(table["found"]) == [True, True, False, False, False]
    assert list(table["segment_class"]) == ["alert", "ok", "ok", "ok", "ok"]
    assert S.defect_detection(make_line(X, inferred, actual), seg).empty  # no defects: no row


def test_bad_defects_are_refused_by_name():
    line = make_line(X, dip(X, 495.0, depth=1e-3), dip(X, 495.0, depth=1e-3),
                     defects=json.dumps([{"kind": "crack", "start": 1.0, "length": 1.0, "amplitude": -0.001}]))
    seg = S.survey_segments(line, limits=LIMITS)
    with pytest.raises(ValueError, match=r"defects'\]\[0\]\.kind must be one of \['dip', 'hump', 'joint'\]"):
        S.defect_detection(line, seg)
    line.attrs["defects"] = json.dumps([{"kind": "dip", "start": 1.0, "length": 1.0}])
    with pytest.raises(ValueError, match="no 'amplitude'"):
        S.defect_detection(line, seg)


# -- limits and input --------------------------------------------------------------------

@pytest.mark.parametrize("speed_ms, expected", [(150 / 3.6, 150.0), (141 / 3.6, 150.0), (None, 150.0)])
def test_limits_follow_the_lines_top_speed(speed_ms, expected):
    line = make_line(X, dip(X, 495.0, depth=1e-3))
    if speed_ms is not None:
        line["speed"] = ("x", np.linspace(20.0, speed_ms, X.size))
    seg = S.survey_segments(line)
    assert seg.attrs["limit_speed_kmh"] == expected
    assert seg.attrs["limit_d1_alert"] == LIMITS.d1_alert


def test_limits_and_input_errors_name_the_field():
    line = make_line(X, dip(X, 495.0, depth=1e-3))
    line["speed"] = ("x", np.full(X.size, 100 / 3.6))
    with pytest.raises(railmc.DataFileError, match="100 km/h.*pass speed_kmh or limits"):
        S.survey_segments(line)  # the limits file covers 120 < V <= 160 km/h only
    assert S.survey_segments(line, speed_kmh=130).attrs["limit_speed_kmh"] == 130
    # 120 km/h, stored in m/s, is 120.00000000000001 km/h: still 120, not rounded up to 130
    line["speed"] = ("x", np.full(X.size, 120 / 3.6))
    with pytest.raises(railmc.DataFileError, match="for 120 km/h"):
        S.survey_segments(line)
    with pytest.raises(ValueError, match="not both"):
        S.survey_segments(line, limits=LIMITS, speed_kmh=150)
    with pytest.raises(ValueError, match="segment_length must be the limits' std_segment_length, 200 m"):
        S.survey_segments(line, limits=LIMITS, segment_length=100.0)
    with pytest.raises(ValueError, match="inferred_profile_std"):
        S.survey_segments(line.drop_vars("inferred_profile_std"), limits=LIMITS)


@pytest.mark.parametrize("speeds_kmh, expected", [
    ([60.0, 104.3], 110.0), ([120.0], 120.0), ([150.0, 120.0001], 150.0), ([80.0, 160.01], 170.0), (None, 150.0)])
def test_the_limits_speed_is_the_top_speed_rounded_up_to_10_kmh(speeds_kmh, expected):
    # a recording over scans gives the limits speed of the line inferred from it
    recording = xr.Dataset(coords={"scan": np.arange(3)})
    if speeds_kmh is not None:
        recording["speed"] = ("scan", np.resize(np.asarray(speeds_kmh) / 3.6, 3))
    speed, origin = S.limits_speed_kmh(recording)
    assert speed == expected and f"for {expected:g} km/h" in origin
    with pytest.raises(ValueError, match="never above 0"):
        S.limits_speed_kmh(recording.assign(speed=("scan", np.zeros(3))))


def test_a_survey_by_limits_without_the_fra_table(tmp_path):
    source = railmc.quality.LIMITS_FILE.read_text(encoding="utf-8")
    start, end = source.index("\n[fra_213_63]\n"), source.index("\n[[en_13848_5]]\n")
    path = tmp_path / "no_fra.toml"
    path.write_text(source[:start] + source[end:], encoding="utf-8")
    limits = railmc.quality_limits(150, path)
    line = make_line(X, dip(X, 495.0, depth=1e-3))
    seg = S.survey_segments(line, limits=limits)
    assert S.segments_limits(seg) == limits and "limit_chord_class_4" not in seg.attrs
    assert seg["limit_class"].values.tolist() == S.survey_segments(line, limits=LIMITS)["limit_class"].values.tolist()
    report = S.write_survey(line, tmp_path / "survey", limits=limits)["report"].read_text(encoding="utf-8")
    assert "no FRA limits in the limits file" in report and "49 CFR 213.63" not in report


# -- the figure and the files --------------------------------------------------------------

def synthetic_line(length=2000.0, spacing=0.0667, settling=150.0, seed=0):
    """A line of random waves with three defects, inferred but for a settling length and a long-wave error."""
    rng = np.random.default_rng(seed)
    x = np.arange(0.0, length + 1e-9, spacing)
    wavelengths = rng.uniform(3.0, 70.0, 40)
    amplitudes = 0.3e-3 * wavelengths / 20
    phases = rng.uniform(0, 2 * np.pi, 40)
    actual = (amplitudes[:, None] * np.sin(2 * np.pi * x[None, :] / wavelengths[:, None] + phases[:, None])).sum(0)
    defects = [{"kind": "dip", "start": 700.0, "length": 10.0, "amplitude": -0.013},
               {"kind": "joint", "start": 1300.0, "length": 2.0, "amplitude": -0.002},
               {"kind": "hump", "start": 1700.0, "length": 10.0, "amplitude": 0.025}]
    for d in defects:
        actual += dip(x, d["start"], d["length"], -d["amplitude"])
    inferred = actual + 0.5e-3 * np.sin(2 * np.pi * x / 60.0)
    inferred[x < settling] = np.nan
    line = make_line(x, inferred, actual, std=0.8e-3, defects=json.dumps(defects), settling_length=settling)
    line["speed"] = ("x", np.full(x.size, 140 / 3.6))
    return line.assign_coords(time=("x", x / (140 / 3.6)))


def test_write_survey_writes_its_four_files_and_refuses_to_overwrite(tmp_path):
    line = synthetic_line()
    out = tmp_path / "survey"
    start = time.perf_counter()
    paths = S.write_survey(line, out)
    assert time.perf_counter() - start < 10
    assert sorted(p.name for p in out.iterdir()) == ["segments.csv", "strip_map.png", "survey.html", "survey.md"]
    assert paths == {"segments": out / "segments.csv", "strip_map": out / "strip_map.png",
                     "html": out / "survey.html", "report": out / "survey.md"}
    assert paths["html"].read_text(encoding="utf-8").startswith("<!DOCTYPE html>")
    assert "[survey.html](survey.html)" in paths["report"].read_text(encoding="utf-8")
    assert paths["strip_map"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    report = paths["report"].read_text(encoding="utf-8")
    segments = S.survey_segments(line)
    classes = list(segments["limit_class"].values)
    counts = {c: classes.count(c) for c in ("ok", "alert", "intervention", "immediate_action")}
    assert counts["alert"] >= 1 and counts["intervention"] >= 1  # the line's dip and hump
    for c, n in counts.items():
        assert f"| {c} | {n} |" in report
    assert "for 140 km/h, the line's maximum speed (140.0 km/h)" in report
    assert "EN 13848-5" in report and "Settling length (not inferred): 150 m" in report
    assert "## Detection against the actual profile" in report and "## Known defects" in report
    assert "3 of 3 defects found" in report
    assert f"Recording time {2000.0 / (140 / 3.6):.1f} s" in report
    pd.testing.assert_frame_equal(pd.read_csv(paths["segments"]), pd.read_csv(
        S.write_segments_csv(segments, tmp_path / "alone.csv")))
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    with pytest.raises(FileExistsError, match="--overwrite"):
        S.write_survey(line, out)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    S.write_survey(line, out, overwrite=True)
    assert sorted(p.name for p in out.iterdir()) == ["segments.csv", "strip_map.png", "survey.html", "survey.md"]


@pytest.mark.parametrize("attrs, says", [
    ({}, "The line does not record whether its inference converged"),
    ({"segments_stopped_short": "", "segments_convergence_unknown": ""},
     "No inference segment's solve stopped short of convergence."),
    ({"segments_stopped_short": "2 (540-840 m); 5 (1350-1650 m)", "segments_convergence_unknown": ""},
     "The solve of inference segment(s) 2 (540-840 m); 5 (1350-1650 m) stopped short of convergence"),
])
def test_the_survey_says_which_segments_stopped_short(tmp_path, attrs, says):
    line = synthetic_line()
    line.attrs.update(attrs)
    report = S.write_survey(line, tmp_path / "survey")["report"].read_text(encoding="utf-8")
    assert says in report
    others = {"The line does not record", "No inference segment's solve", "The solve of inference segment(s)"}
    assert not any(text in report for text in others if not says.startswith(text))


def test_write_survey_refuses_before_writing_anything(tmp_path):
    out = tmp_path / "survey"
    out.mkdir()
    (out / "survey.md").write_text("an older survey\n", encoding="utf-8")
    with pytest.raises(FileExistsError, match="survey.md"):
        S.write_survey(synthetic_line(500.0), out)
    assert [p.name for p in out.iterdir()] == ["survey.md"]


def test_strip_map_of_a_long_line_is_small_fast_and_keeps_the_extremes(tmp_path):
    line = synthetic_line(10000.0, settling=300.0)
    assert line.sizes["x"] > 100_000
    segments = S.survey_segments(line)
    start = time.perf_counter()
    path = S.strip_map(line, segments, tmp_path / "strip_map.png")
    assert time.perf_counter() - start < 10
    assert path.stat().st_size < 1_000_000
    with pytest.raises(FileExistsError, match="--overwrite"):
        S.strip_map(line, segments, path)
    fig = S.fig_strip_map(line, segments)
    profile_axes = fig.axes[0]
    inferred = next(line for line in profile_axes.get_lines() if line.get_label() == "inferred")
    y = inferred.get_ydata()
    assert y.size <= 2 * SR.PLOT_BINS
    # min/max decimation keeps the profile's extremes (a stride would miss the 2 m joint)
    assert np.nanmax(y) == pytest.approx(1e3 * np.nanmax(line["inferred_profile"].values))
    assert np.nanmin(y) == pytest.approx(1e3 * np.nanmin(line["inferred_profile"].values))
    for ax in fig.axes[:3]:
        assert ax.get_ylabel()
    assert fig.axes[2].get_xlabel() == "Position along the line (km)"


def test_a_line_without_truth_or_speed_is_surveyed_without_the_detection_tables(tmp_path):
    line = synthetic_line(1000.0).drop_vars(["actual_profile", "speed", "time"])
    paths = railmc.reporting.write_survey(line, tmp_path / "bare")
    report = paths["report"].read_text(encoding="utf-8")
    assert "for 150 km/h, the default (the line has no speed)" in report
    assert "Detection" not in report and "## Known defects" not in report
    assert "lists 3 defects but holds no actual profile" in report
    df = pd.read_csv(paths["segments"])
    assert not [c for c in df.columns if c.startswith("actual_") or c.endswith("_error")]
    assert railmc.reporting.write_survey is SR.write_survey is S.write_survey


def test_the_survey_names_the_vehicle_and_track_it_assumes(tmp_path):
    from dataclasses import fields

    from railmc.params import params_attrs

    line = synthetic_line()
    report = S.write_survey(line, tmp_path / "none")["report"].read_text(encoding="utf-8")
    assert "## Assumed vehicle and track" in report and "Unknown: the line holds no vehicle and track" in report
    vehicle, track = railmc.VehicleParams(kpw=5.2e6, Lb=2.5), railmc.TrackParams()
    line.attrs.update(params_attrs(vehicle, track, railmc.ContactParams(), railmc.SimulationParams()))
    report = S.write_survey(line, tmp_path / "given")["report"].read_text(encoding="utf-8")
    section = report.split("## Assumed vehicle and track")[1].split("\n## ")[0]
    assert "- Vehicle: given with the inference (--vehicle FILE" in section
    assert "differs from railmc's defaults in kpw, Lb." in section
    assert "- Track: railmc's defaults, the paper's track (its Table 3): `TrackParams()`." in section
    rows = [row for row in section.splitlines() if row.startswith("| vehicle |") or row.startswith("| track |")]
    assert len(rows) == len(fields(railmc.VehicleParams)) + len(fields(railmc.TrackParams))
    assert "| vehicle | kpw | primary stiffness per axle | 5.2e+06 | N/m | 4.8e+06 |" in rows
    assert "| vehicle | Lb | axle spacing | 2.5 | m | 3 |" in rows
    assert "| vehicle | mv | car body mass | 59364 | kg |  |" in rows
    assert "| track | Ir | rail second moment of area | 3.22e-05 | m^4 |  |" in rows
    for f in fields(railmc.TrackParams):  # every field, with its meaning and unit from the dataclass
        assert any(row.startswith(f"| track | {f.name} | {f.metadata['doc']} |") and f"| {f.metadata['unit']} |" in row
                   for row in rows), f.name


def test_the_survey_repeats_the_recording_s_plausibility_findings(tmp_path):
    from railmc.recording.plausibility import Finding, PlausibilityReport, plausibility_attrs

    found = PlausibilityReport("rec.csv", [
        Finding("logger_rate", "warning", "the logger's rate 35 Hz is below 41.7 Hz"),
        Finding("acceleration", "error", "looks like g read as m s-2")])
    line = synthetic_line()
    line.attrs.update(plausibility_attrs(found, "accept"))
    report = S.write_survey(line, tmp_path / "a")["report"].read_text(encoding="utf-8")
    assert "## Plausibility" in report and report.index("## Plausibility") < report.index("## Limits")
    assert "- Warning: the logger's rate 35 Hz is below 41.7 Hz." in report
    assert "- Error, inferred all the same (--accept-implausible): looks like g read as m s-2." in report
    line.attrs.update(plausibility_attrs(PlausibilityReport("rec.csv"), "check"))  # clean: nothing to say
    assert "Plausibility" not in S.write_survey(line, tmp_path / "b")["report"].read_text(encoding="utf-8")


def test_the_survey_names_the_wavelengths_its_channels_barely_see(tmp_path):
    import re

    from railmc.params import params_attrs

    line = synthetic_line(600.0)
    del line.attrs["defects"]  # they lie past its 600 m
    line.attrs.update(params_attrs(railmc.VehicleParams(), railmc.TrackParams(), railmc.ContactParams(),
                                   railmc.SimulationParams()), noise_level_estimate=0.05)
    report = S.write_survey(line, tmp_path / "bounce")["report"].read_text(encoding="utf-8")
    found = [row for row in report.splitlines() if row.startswith("Wavelengths the channels barely see")]
    assert len(found) == 1, found
    assert ("(posterior std above 0.5 of the prior's, railmc.observability of bogie_acceleration at 140 km/h, the "
            "line's median speed, noise 5 % of the signal's std): ") in found[0]
    spans = [(float(a), float(b)) for a, b in re.findall(r"([\d.]+)-([\d.]+) m", found[0].split("): ")[1])]
    # the axle comb of a bounce sensor, 2 Lb / (2 k + 1) for the car's Lb = 3 m: 6 and 2 m among them
    for wave in (6.0, 2.0):
        assert any(lo <= wave <= hi for lo, hi in spans), spans
    from railmc.reporting.survey_model import observability_text

    assert observability_text(line) == found[0]
    line.attrs["channels"] = "bogie_acceleration,bogie_pitch_acceleration"  # the pitch sees the comb
    text = observability_text(line)
    assert "of bogie_acceleration, bogie_pitch_acceleration at 140 km/h" in text
    assert text.endswith("noise 5 % of the signal's std): none.")


def test_the_survey_names_the_logger_its_segments_modelled(tmp_path):
    """A line whose recording stated a logger (its store keeps it as ``recording_logger``; the stitched line as
    ``logger``): survey.md says the filter and the drift treatment; a line of no logger says nothing of one."""
    import json

    import numpy as np
    import xarray as xr

    import railmc
    from railmc.reporting import survey as S

    x = np.arange(0.0, 400.0 + 1e-9, 0.1)
    line = xr.Dataset({"inferred_profile": ("x", 0.2e-3 * np.sin(2 * np.pi * x / 11.0)),
                       "inferred_profile_std": ("x", np.full(x.size, 0.3e-3)),
                       "speed": ("x", np.full(x.size, 130 / 3.6))}, coords={"x": x})
    assert S.logger_text(line) is None
    plain = railmc.write_survey(line, tmp_path / "plain")["report"].read_text(encoding="utf-8")
    assert "logger" not in plain
    logged = line.assign_attrs(logger=json.dumps({"filter": "butterworth", "order": 2, "cutoff_hz": 110.0,
                                                  "phase": "causal", "drift": "high-pass",
                                                  "drift_wavelength": 80.0}))
    report = railmc.write_survey(logged, tmp_path / "logged")["report"].read_text(encoding="utf-8")
    assert ("causal Butterworth low-pass of order 2 at 110 Hz; bias and drift high-passed out of data and model "
            "alike below 80 m") in report
