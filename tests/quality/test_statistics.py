"""The one per-segment statistics routine: by hand, and what track_quality and segments.csv both report."""
import csv
import os
import subprocess
import sys

import numpy as np
import pytest
import xarray as xr

import railmc
import railmc.inference.quality
import railmc.quality.profile
import railmc.recording
import railmc.reporting.survey as survey
from railmc.quality import SEGMENT_STATISTICS, cut_segments, segment_statistics

LIMITS = railmc.quality_limits(150)
# a 1000 m line on a 0.05 m grid: five 200 m segments
X = np.arange(0.0, 1000.0 + 1e-9, 0.05)


def levels(x, where, seed=0):
    """Random D1, D2 and chord over ``x``, NaN outside ``where`` (the chord also over its first 10 m)."""
    rng = np.random.default_rng(seed)
    ds = xr.Dataset({name: ("x", np.where(where, rng.normal(0, 1e-3, x.size), np.nan))
                     for name in ("D1", "D2", "chord_mid_ordinate")}, coords={"x": x})
    ds["chord_mid_ordinate"][: int(10 / 0.05)] = np.nan
    return ds


def by_hand(ds, where, start, end, length):
    """Each statistic of the segments ``[s, s + length)`` from ``start`` (the last up to ``end``), over ``where``."""
    x = ds["x"].values
    starts = np.arange(start, end - 1e-6, length)
    out = {name: [] for name in SEGMENT_STATISTICS}
    for s in starts:
        inside = (x >= s - 1e-6) & ((x < s + length - 1e-6) if s + length < end - 1e-6 else (x <= end))
        pick = inside & where
        for band in ("D1", "D2"):
            part = ds[band].values[pick]
            out[f"{band}_std"].append(np.sqrt(np.mean((part - part.mean()) ** 2)) if part.size else np.nan)
            out[f"{band}_max"].append(np.max(np.abs(part - part.mean())) if part.size else np.nan)
        chord = np.abs(ds["chord_mid_ordinate"].values[pick])
        out["chord_max"].append(np.nanmax(chord) if np.isfinite(chord).any() else np.nan)
    return starts, out


@pytest.mark.parametrize("extent, start", [("where", 137.5), ("record", 0.0)])
def test_statistics_of_random_levels_by_hand(extent, start):
    where = (X >= 137.5) & (X <= 901.0)
    ds = levels(X, where)
    stats = segment_statistics(ds, 200.0, where=where, extent=extent)
    end = 901.0 if extent == "where" else 1000.0
    starts, expected = by_hand(ds, where, start, end, 200.0)
    np.testing.assert_allclose(stats["segment_start"].values, starts, rtol=0, atol=1e-9)
    assert stats["segment_end"].values[-1] == pytest.approx(end)
    for name, values in expected.items():
        np.testing.assert_allclose(stats[name].values, values, rtol=1e-12, atol=0, err_msg=name)
        assert stats[name].attrs["units"] == "m"
    assert stats.attrs == {"segment_length": 200.0, "segment_extent": extent}


def test_counts_and_means_over_the_samples_used():
    where = X >= 250.0
    std = np.where(where, 1e-3 + 1e-6 * X, np.nan)
    stats = segment_statistics(levels(X, where), 200.0, where=where, extent="record", means={"profile_std": std})
    # 200 m at 0.05 m: 4000 samples a segment, the last one also holds the sample at 1000 m
    assert list(stats["samples"].values) == [4000, 4000, 4000, 4000, 4001]
    assert list(stats["samples_used"].values) == [0, 3000, 4000, 4000, 4001]
    assert np.isnan(stats["D1_std"].values[0]) and np.isnan(stats["profile_std"].values[0])
    # the mean of a linear function over evenly spaced samples is its value at their middle: 250 .. 399.95 m,
    # 400 .. 599.95 m, 600 .. 799.95 m and 800 .. 1000 m
    middles = np.array([324.975, 499.975, 699.975, 900.0])
    np.testing.assert_allclose(stats["profile_std"].values[1:], 1e-3 + 1e-6 * middles, rtol=1e-12)


def test_bad_arguments_are_refused_by_name():
    ds = levels(X, np.ones(X.size, bool))
    with pytest.raises(ValueError, match=r"extent must be one of \['where', 'record'\], got 'line'"):
        segment_statistics(ds, 200.0, extent="line")
    with pytest.raises(ValueError, match="where must be booleans, one per sample"):
        segment_statistics(ds, 200.0, where=np.ones(3, bool))
    with pytest.raises(ValueError, match="where selects no sample"):
        segment_statistics(ds, 200.0, where=np.zeros(X.size, bool))
    with pytest.raises(ValueError, match=r"levels must be an xarray.Dataset holding \['D1', 'D2'"):
        segment_statistics(ds.drop_vars("D2"), 200.0)
    with pytest.raises(ValueError, match="segment_length must be a finite number of metres > 0"):
        segment_statistics(ds, 0.0)
    with pytest.raises(ValueError, match="means: 'D1_std' is a statistic's name"):
        segment_statistics(ds, 200.0, means={"D1_std": X})


def test_cut_segments_puts_a_sample_on_a_boundary_in_the_later_segment():
    x = 0.1 * np.arange(5001)  # 0 .. 500 m, with rounding errors at 200 m and 400 m
    seg = cut_segments(x, 200.0)
    np.testing.assert_allclose(seg.start, [0.0, 200.0, 400.0])
    np.testing.assert_allclose(seg.end, [200.0, 400.0, 500.0])
    assert list(seg.first) == [0, 2000, 4000] and list(seg.stop) == [2000, 4000, 5001]
    short = cut_segments(x[:10], 200.0)
    assert list(short.first) == [0] and list(short.stop) == [10] and short.end[0] == x[9]


# -- track_quality and the survey's segments.csv: one routine, one result ----------------------------

def test_segments_csv_equals_track_quality_where_the_line_starts_before_the_inferred_section(tmp_path):
    """The inferred section starts at 400 m, not at the line's first sample: the survey's segments 2-4
    are then track_quality's 0-2, and their statistics must be the same numbers."""
    rng = np.random.default_rng(11)
    profile = np.cumsum(rng.normal(0, 1e-4, X.size))
    inferred = np.where(X >= 400.0, profile, np.nan)
    line = xr.Dataset({"inferred_profile": ("x", inferred),
                       "inferred_profile_std": ("x", np.where(np.isfinite(inferred), 5e-4, np.nan))},
                      coords={"x": X})
    segments = survey.survey_segments(line, limits=LIMITS)
    quality = railmc.track_quality(xr.DataArray(inferred, dims="x", coords={"x": X}), limits=LIMITS)
    assert list(segments["segment"].values) == [2, 3, 4]
    np.testing.assert_array_equal(segments["segment_start"].values, quality["segment_start"].values)
    names = ("D1_std", "D2_std", "D1_max", "D2_max")
    for name in names + ("limit_class",):
        np.testing.assert_array_equal(segments[name].values, quality[name].values, err_msg=name)
    path = survey.write_segments_csv(segments, tmp_path / "segments.csv")
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    for name in names:  # mm, 3 decimals, as the file is documented
        written = np.array([float(row[name]) for row in rows])
        np.testing.assert_array_equal(written, np.round(1e3 * quality[name].values, 3) + 0.0, err_msg=name)
    assert [row["limit_class"] for row in rows] == list(quality["limit_class"].values)


def test_track_quality_and_the_survey_take_their_statistics_from_the_one_routine(monkeypatch):
    """A change of the routine shows in both, the same: neither has a copy of its own."""
    calls = []

    def shifted(levels, segment_length, **kwargs):
        calls.append(kwargs["extent"])
        stats = segment_statistics(levels, segment_length, **kwargs)
        return stats.assign(D1_std=stats["D1_std"] + 1.0)

    monkeypatch.setattr(railmc.quality.profile, "segment_statistics", shifted)
    monkeypatch.setattr(survey, "segment_statistics", shifted)
    profile = np.cumsum(np.random.default_rng(5).normal(0, 1e-4, X.size))
    line = xr.Dataset({"inferred_profile": ("x", profile), "inferred_profile_std": ("x", np.full(X.size, 5e-4))},
                      coords={"x": X})
    quality = railmc.track_quality(xr.DataArray(profile, dims="x", coords={"x": X}))
    segments = survey.survey_segments(line, limits=LIMITS)
    assert calls[0] == "where" and "record" in calls[1:]
    assert np.all(quality["D1_std"].values > 1.0)
    np.testing.assert_array_equal(segments["D1_std"].values, quality["D1_std"].values)
    assert set(segments["limit_class"].values) == {"alert"}  # classified from the shifted std


# -- the old paths, and a light import ----------------------------------------------------------------

def test_the_moved_names_keep_their_old_paths():
    for name in railmc.inference.quality.__all__:
        assert getattr(railmc.inference.quality, name) is getattr(railmc.quality, name)
    for name in ("resample_in_time", "ANTI_ALIAS_FRACTION", "ANTI_ALIAS_ORDER", "UNIFORM_STEPS"):
        assert getattr(railmc.recording, name) is getattr(railmc.quality, name)
    assert railmc.track_quality is railmc.quality.track_quality


def test_importing_the_recordings_and_track_quality_loads_no_scipy():
    code = ("import sys, railmc.recording, railmc.quality; "
            "print(sorted(m for m in sys.modules if m.startswith('scipy')))")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    assert out.stdout.strip() == "[]"
