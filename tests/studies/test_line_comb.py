"""The stitched line aligns its segments' axle comb (railmc.studies.line.line_profile), on a line store built in
memory: each segment the truth plus its own known comb error (6, 2 and 1.2 m) and white noise, no Dask."""
import numpy as np
import pytest
import xarray as xr

from railmc.reporting.survey import comb_text
from railmc.studies.line import LineSettings, line_profile, plan_segments

#: the surveys' strip maps and pages are placeholders: these tests read the surveys' tables and text
pytestmark = pytest.mark.usefixtures("survey_figures_not_drawn")

SETTINGS = LineSettings(segment_length=200.0, settling=30.0)  # overlap 60 m
SPACING = 0.1
COMB = (6.0, 2.0, 1.2)  # the default vehicle's axle spacing is 3 m
OFFSET = 2e-4  # std of each comb amplitude (m)


def truth_at(x):
    return sum(a * np.sin(2 * np.pi * x / w + p) for a, w, p in ((2e-3, 17.3, 0.3), (1e-3, 8.9, 1.1), (4e-4, 4.1, 2)))


def comb_wave(x, amplitudes):
    return sum(amplitudes[2 * j] * np.cos(2 * np.pi * x / w) + amplitudes[2 * j + 1] * np.sin(2 * np.pi * x / w)
               for j, w in enumerate(COMB))


@pytest.fixture(scope="module")
def store():
    """A line store's variables for a 1.3 km line of 9 segments, each with its own comb error (their mean 0, so that
    what no overlap sees is nothing here)."""
    rng = np.random.default_rng(11)
    x = 500.0 + SPACING * np.arange(13001)
    plan = plan_segments(x, SETTINGS.segment_length, SETTINGS.overlap, SETTINGS.settling)
    n, width = plan.n_segments, plan.max_scans
    combs = OFFSET * rng.standard_normal((n, 2 * len(COMB)))
    combs -= combs.mean(axis=0)
    truth = truth_at(x)
    rows = np.full((n, width), np.nan)
    for k in range(n):
        xs = x[plan.first[k]:plan.last[k] + 1]
        rows[k, :xs.size] = truth[plan.first[k]:plan.last[k] + 1] + comb_wave(xs, combs[k]) + (
            2e-5 * rng.standard_normal(xs.size))
        rows[k, :int(round(SETTINGS.settling / SPACING))] = np.nan
    ds = xr.Dataset(
        {"status": ("segment", np.array(["ok"] * n, dtype=object)),
         "segment_first_scan": ("segment", plan.first), "segment_last_scan": ("segment", plan.last),
         "keep_first_scan": ("segment", plan.keep_first), "keep_last_scan": ("segment", plan.keep_last),
         "segment_profile": (("segment", "offset"), rows),
         "segment_profile_std": (("segment", "offset"), np.where(np.isfinite(rows), 1e-4, np.nan)),
         "actual_profile": ("scan", truth)},
        coords={"x": ("scan", x), "time": ("scan", x / 40.0)}, attrs=SETTINGS.to_attrs())
    return ds, combs


def comb_error(line):
    """RMS (m) of the stitched line's error, where inferred."""
    error = line["inferred_profile"].values - line["actual_profile"].values
    return float(np.sqrt(np.nanmean(error ** 2)))


def test_the_stitched_line_aligns_the_comb_by_default(store):
    ds, combs = store
    assert SETTINGS.align_comb is True and ds.attrs["align_comb"] is True
    aligned = line_profile(ds)
    off = ds.copy()
    off.attrs = {**ds.attrs, "align_comb": False}
    plain = line_profile(off)
    n = ds.sizes["segment"]
    assert aligned.attrs["comb_alignment"] == "map" and aligned.attrs["comb_overlaps"] == n - 1
    assert 0.5 * OFFSET < aligned.attrs["comb_sigma_segment"] < 2 * OFFSET
    assert aligned.attrs["comb_sigma_difference"] < 0.1 * OFFSET
    assert plain.attrs["comb_alignment"] == "none" and plain.attrs["comb_overlaps"] == 0
    assert np.isnan(plain.attrs["comb_sigma_segment"]) and plain.attrs["align_comb"] is False
    # the unaligned line's error is the segments' comb errors; aligned, a small part of it
    rms_comb = OFFSET * np.sqrt(len(COMB))  # of a sum of 3 waves, each amplitude's std OFFSET
    assert 0.5 * rms_comb < comb_error(plain) < 2 * rms_comb
    assert comb_error(aligned) < 0.2 * comb_error(plain), (comb_error(aligned), comb_error(plain))
    # the std is left as the segments give it
    np.testing.assert_array_equal(aligned["inferred_profile_std"].values, plain["inferred_profile_std"].values)
    # and the survey says what was done
    assert f"aligned across {n - 1} overlaps" in comb_text(aligned)
    assert "not aligned" in comb_text(plain) and "turned off" in comb_text(plain)


def test_a_store_without_the_setting_is_aligned_and_a_failed_segment_breaks_the_chain(store):
    ds, _ = store
    old = ds.copy()
    old.attrs = {k: v for k, v in ds.attrs.items() if k != "align_comb"}  # a store made before the setting
    line = line_profile(old)
    assert line.attrs["align_comb"] is True and line.attrs["comb_alignment"] == "map"
    failed = old.copy()
    status = failed["status"].values.copy()
    status[[3, 4]] = "failed"
    failed["status"] = ("segment", status)
    line = line_profile(failed)
    assert line.attrs["comb_overlaps"] == ds.sizes["segment"] - 1 - 3  # (2, 3), (3, 4) and (4, 5) not used
    kept = slice(int(ds["keep_first_scan"].values[3]), int(ds["keep_last_scan"].values[4]) + 1)
    assert np.isnan(line["inferred_profile"].values[kept]).all()


def test_align_comb_is_written_with_the_settings():
    assert LineSettings(align_comb=False).to_attrs()["align_comb"] is False
    assert LineSettings(align_comb=np.bool_(True)).align_comb is True
    with pytest.raises(ValueError, match=r"^align_comb must be True or False, got 'yes'$"):
        LineSettings(align_comb="yes")


def test_survey_md_says_the_comb_was_aligned(store, tmp_path):
    import railmc

    line = line_profile(store[0])
    report = railmc.write_survey(line, tmp_path / "survey")["report"].read_text(encoding="utf-8")
    assert comb_text(line) in report and "were aligned across" in report


def test_channels_that_see_the_comb_are_not_aligned(store):
    """Axle boxes (or a bogie's pitch) see each wheel's track: their segments leave no comb error to align."""
    from railmc.inference.comb import COMB_BLIND_CHANNELS, blind_to_comb

    assert blind_to_comb(["bogie_acceleration"]) and blind_to_comb(COMB_BLIND_CHANNELS)
    assert not blind_to_comb(["bogie_acceleration", "axle_box_acceleration_1"])
    assert not blind_to_comb(["bogie_pitch_acceleration"])
    ds, _ = store
    seeing = ds.copy()
    seeing.attrs = {**ds.attrs, "channels": "bogie_acceleration,axle_box_acceleration_1,axle_box_acceleration_2"}
    line, plain = line_profile(seeing), line_profile(ds.assign_attrs(align_comb=False))
    assert line.attrs["comb_alignment"] == "none" and line.attrs["comb_blind"] == 0
    np.testing.assert_array_equal(line["inferred_profile"].values, plain["inferred_profile"].values)
    assert "see the comb themselves" in comb_text(line) and "axle_box_acceleration_1" in comb_text(line)
    assert line_profile(ds).attrs["comb_blind"] == 1
