"""Track-quality metrics: level bands, chord, segments, limits, and the errors in those terms."""
import dataclasses
import math
import sys

import numpy as np
import pytest
import xarray as xr

import railmc
from railmc import DataFileError, QualityLimits, limit_class, profile_errors, quality_limits, track_quality
from railmc.quality import LIMITS_FILE

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

SPACING = 0.05
MM = 1e-3


def grid(length, spacing=SPACING, start=0.0):
    return start + spacing * np.arange(round(length / spacing) + 1)


def profile(y, x, dim="x"):
    coords = {"x": x} if dim == "x" else {dim: np.arange(x.size), "x": (dim, x)}
    return xr.DataArray(y, dims=dim, coords=coords, attrs={"units": "m"})


def sine(x, wavelength, amplitude=MM, phase=0.0):
    return amplitude * np.sin(2 * np.pi * x / wavelength + phase)


def away_from_ends(x, margin):
    return (x >= x[0] + margin) & (x <= x[-1] - margin)


def test_public_names():
    assert railmc.track_quality is track_quality
    assert {"track_quality", "quality_limits", "limit_class", "double_integration"} <= set(railmc.__all__)


def test_a_10m_sine_lives_in_d1_only():
    x = grid(400.0)
    y = sine(x, 10.0)
    ds = track_quality(profile(y, x))
    inner = away_from_ends(x, 25.0)  # one D1 longest wavelength
    np.testing.assert_allclose(ds["D1"].values[inner], y[inner], rtol=0, atol=1e-3 * MM)
    # a 10 m wave is far outside D2 and D3: order-4 Butterworths keep ~4e-5 of it
    assert np.abs(ds["D2"].values).max() < 1e-3 * MM
    assert np.abs(ds["D3"].values).max() < 1e-3 * MM
    for name in ("D1", "D2", "D3", "chord_mid_ordinate"):
        assert ds[name].attrs["units"] == "m" and ds[name].attrs["long_name"]


def test_a_40m_sine_lives_in_d2_only():
    x = grid(400.0)
    y = sine(x, 40.0)
    ds = track_quality(profile(y, x))
    inner = away_from_ends(x, 70.0)
    np.testing.assert_allclose(ds["D2"].values[inner], y[inner], rtol=0, atol=1e-3 * MM)
    # the Butterworth's squared magnitude at 40 m in D1 is 1 / (1 + 1.733^8) ~ 0.012 (analog
    # band-pass formula, f0^2 = 1/75, B = 1/3 - 1/25); in D3 it is ~3e-4
    f, f0sq, bw = 1 / 40, 1 / 3 / 25, 1 / 3 - 1 / 25
    leak = 1 / (1 + ((f**2 - f0sq) / (f * bw)) ** 8)
    assert abs(np.abs(ds["D1"].values[inner]).max() / MM - leak) < 1e-3
    assert np.abs(ds["D3"].values[inner]).max() < 1e-2 * MM


@pytest.mark.parametrize("wavelength, lower, upper", [(25.0, "D1", "D2"), (70.0, "D2", "D3")])
def test_neighbouring_bands_share_a_wave_at_their_common_edge(wavelength, lower, upper):
    # a Butterworth is 1/sqrt(2) at its edge; forward and backward square it to 1/2
    x = grid(600.0)
    y = sine(x, wavelength)
    ds = track_quality(profile(y, x))
    inner = away_from_ends(x, 150.0)
    basis = np.c_[np.sin(2 * np.pi * x[inner] / wavelength), np.cos(2 * np.pi * x[inner] / wavelength)]
    for name in (lower, upper):
        (sin_part, cos_part), *_ = np.linalg.lstsq(basis, ds[name].values[inner], rcond=None)
        assert sin_part / MM == pytest.approx(0.5, abs=0.02)
        assert abs(cos_part) < 0.01 * MM


def test_segment_statistics_of_a_sine_by_hand():
    amplitude = 2 * MM
    x = grid(600.0)
    ds = track_quality(profile(sine(x, 10.0, amplitude), x))
    assert ds.sizes["segment"] == 3
    # 20 whole periods per segment: mean 0, standard deviation A / sqrt(2), a crest on the grid
    np.testing.assert_allclose(ds["D1_std"].values, amplitude / math.sqrt(2), rtol=1e-3)
    np.testing.assert_allclose(ds["D1_max"].values, amplitude, rtol=1e-3)
    assert np.all(ds["D2_std"].values < 1e-3 * amplitude)
    assert np.all(ds["D2_max"].values < 1e-3 * amplitude)
    for name in ("D1_std", "D2_std", "D1_max", "D2_max"):
        assert ds[name].dims == ("segment",) and ds[name].attrs["units"] == "m"


def test_segments_of_a_record_that_is_not_a_whole_number_of_segments():
    x = grid(500.0)
    ds = track_quality(railmc.fra_profile(500.0, track_class=4, seed=3), segment_length=200.0)
    np.testing.assert_allclose(ds["segment_start"].values, [0.0, 200.0, 400.0])
    np.testing.assert_allclose(ds["segment_end"].values, [200.0, 400.0, 500.0])
    assert ds["segment_start"].attrs["units"] == "m"
    masks = [x < 200.0 - 1e-9, (x >= 200.0 - 1e-9) & (x < 400.0 - 1e-9), x >= 400.0 - 1e-9]
    for name in ("D1", "D2"):
        level = ds[name].values
        for k, mask in enumerate(masks):
            part = level[mask]
            assert ds[f"{name}_std"].values[k] == pytest.approx(np.sqrt(np.mean((part - part.mean()) ** 2)), rel=1e-12)
            assert ds[f"{name}_max"].values[k] == pytest.approx(np.max(np.abs(part - part.mean())), rel=1e-12)


def test_a_record_shorter_than_one_segment_is_one_segment():
    x = grid(150.0, start=20.0)
    ds = track_quality(profile(sine(x, 10.0), x))
    assert ds.sizes["segment"] == 1
    assert ds["segment_start"].item() == pytest.approx(20.0)
    assert ds["segment_end"].item() == pytest.approx(170.0)


def test_chord_mid_ordinate_of_a_parabola():
    a, c = 2e-5, 9.45
    x = grid(100.0)  # 9.45 m is 189 samples: the chord ends fall on samples
    ds = track_quality(profile(a * x**2, x))
    chord = ds["chord_mid_ordinate"].values
    on = (x >= c - 1e-9) & (x <= x[-1] - c + 1e-9)
    # y(x) - (a (x - c)^2 + a (x + c)^2) / 2 = -a c^2
    np.testing.assert_allclose(chord[on], -a * c**2, rtol=1e-9)
    assert np.isnan(chord[~on]).all()
    assert ds["chord_mid_ordinate"].attrs["units"] == "m"


def test_chord_mid_ordinate_between_samples_interpolates_linearly():
    # with 9.45 / h not whole, each chord end reads the chord of the parabola between two
    # samples, above the parabola by at most a h^2 / 4, so the mid-ordinate lies in
    # [-a c^2 - a h^2 / 4, -a c^2]
    a, c, h = 2e-5, 9.45, 0.073
    x = grid(100.0, spacing=h)
    chord = track_quality(profile(a * x**2, x))["chord_mid_ordinate"].values
    on = np.isfinite(chord)
    assert on.sum() == np.count_nonzero((x >= c) & (x <= x[-1] - c))
    assert np.all(chord[on] <= -a * c**2 + 1e-15)
    assert np.all(chord[on] >= -a * c**2 - a * h**2 / 4 - 1e-15)
    assert np.any(chord[on] < -a * c**2 - a * h**2 / 100)


def test_d3_needs_a_record_longer_than_150m():
    short = grid(100.0)
    ds = track_quality(profile(sine(short, 10.0), short))
    assert np.isnan(ds["D3"].values).all()
    assert np.isfinite(ds["D1"].values).all() and np.isfinite(ds["D2"].values).all()
    long = grid(400.0)
    assert np.isfinite(track_quality(profile(sine(long, 100.0), long))["D3"].values).all()
    too_short_for_d2 = grid(60.0)
    ds = track_quality(profile(sine(too_short_for_d2, 10.0), too_short_for_d2))
    assert np.isnan(ds["D2"].values).all() and np.isnan(ds["D2_std"].values).all()


def test_nan_at_the_ends_are_left_out_and_the_coordinates_kept():
    x = grid(300.0, start=-10.0)
    y = railmc.fra_profile(300.0, track_class=4, seed=5).values
    inferred = y.copy()
    inferred[:200] = np.nan
    inferred[-150:] = np.nan
    ds = track_quality(profile(inferred, x, dim="scan"))
    section = track_quality(profile(y[200:-150], x[200:-150], dim="scan"))
    assert ds["D1"].dims == ("scan",)
    np.testing.assert_array_equal(ds["x"].values, x)
    for name in ("D1", "D2", "chord_mid_ordinate"):
        assert np.isnan(ds[name].values[:200]).all() and np.isnan(ds[name].values[-150:]).all()
        np.testing.assert_array_equal(ds[name].values[200:-150], section[name].values)
    np.testing.assert_array_equal(ds["segment_start"].values, section["segment_start"].values)
    assert ds["segment_start"].values[0] == pytest.approx(x[200])


def test_bad_profiles_are_refused():
    x = grid(100.0)
    y = sine(x, 10.0)
    holed = y.copy()
    holed[500] = np.nan
    with pytest.raises(ValueError, match="NaN elevation at x = 25"):
        track_quality(profile(holed, x))
    uneven = x.copy()
    uneven[1000:] += 0.01
    with pytest.raises(ValueError, match="uniformly spaced"):
        track_quality(profile(y, uneven))
    # uniform means every spacing within 1e-6 of the mean spacing, relative
    wobble = SPACING * np.sin(np.arange(x.size))
    with pytest.raises(ValueError, match="uniformly spaced"):
        track_quality(profile(y, x + 1e-5 * wobble))
    track_quality(profile(y, x + 1e-7 * wobble))
    with pytest.raises(TypeError):
        track_quality(y)
    with pytest.raises(ValueError, match="'x' coordinate"):
        track_quality(xr.DataArray(y, dims="scan"))
    with pytest.raises(ValueError, match="segment_length"):
        track_quality(profile(y, x), segment_length=0.0)


# --- limits ------------------------------------------------------------------------------

def test_limits_file_holds_the_numbers_with_their_sources():
    data = tomllib.loads(LIMITS_FILE.read_text(encoding="utf-8"))
    en, fra = data["en_13848_5"][0], data["fra_213_63"]
    assert (en["speed_above_kmh"], en["speed_up_to_kmh"]) == (120.0, 160.0)
    assert en["d1_alert_mm"] == [6.0, 10.0] and en["d1_intervention_mm"] == [10.0, 14.0]
    assert en["d1_immediate_action_mm"] == 23.0 and en["d1_std_alert_mm"] == [1.4, 2.4]
    assert "as commonly quoted, not checked against the standard's text" in en["source"]
    assert "EN 13848-5" in en["source"]
    assert (fra["class_4_mm"], fra["class_5_mm"]) == pytest.approx((2 * 25.4, 1.25 * 25.4))  # 2 in, 1 1/4 in
    assert "49 CFR 213.63" in fra["source"] and "62 ft" in fra["source"]


def test_limits_file_is_shipped_with_the_package(repo_root):
    pyproject = tomllib.loads((repo_root / "pyproject.toml").read_text(encoding="utf-8"))
    assert "data/*.toml" in pyproject["tool"]["setuptools"]["package-data"]["railmc"]
    assert LIMITS_FILE.is_file()


def test_quality_limits_in_metres_lower_end_by_default():
    lower = quality_limits()
    assert isinstance(lower, QualityLimits) and lower.bound == "lower" and lower.speed_kmh == 150.0
    assert (lower.d1_alert, lower.d1_intervention, lower.d1_immediate_action) == pytest.approx((6e-3, 10e-3, 23e-3))
    assert lower.d1_std_alert == pytest.approx(1.4e-3) and lower.std_segment_length == 200.0
    assert (lower.chord_class_4, lower.chord_class_5) == pytest.approx((0.0508, 0.03175))
    assert "not checked against the standard's text" in lower.source and "49 CFR 213.63" in lower.source
    upper = quality_limits(130.0, bound="upper")
    assert (upper.d1_alert, upper.d1_intervention, upper.d1_immediate_action) == pytest.approx((10e-3, 14e-3, 23e-3))
    assert upper.d1_std_alert == pytest.approx(2.4e-3)
    with pytest.raises(DataFileError, match="no en_13848_5 entry covers 200 km/h"):
        quality_limits(200.0)
    with pytest.raises(ValueError, match="bound"):
        quality_limits(bound="middle")
    with pytest.raises(dataclasses.FrozenInstanceError):
        lower.d1_alert = 1.0


def d1_bump(mean_to_peak, length=200.0):
    """A 10 m wave under a Gaussian envelope (sigma 10 m): all in D1, its crest at mid-record."""
    x = grid(length)
    centre = length / 2
    return x, mean_to_peak * np.cos(2 * np.pi * (x - centre) / 10.0) * np.exp(-0.5 * ((x - centre) / 10.0) ** 2)


def d1_wave_with_std(std, length=200.0):
    """A 10 m wave tapered in and out over 30 m, scaled to a standard deviation."""
    x = grid(length)
    envelope = np.ones_like(x)
    ramp = 30.0
    envelope[x < ramp] = np.sin(np.pi * x[x < ramp] / (2 * ramp)) ** 2
    envelope[x > length - ramp] = np.sin(np.pi * (length - x[x > length - ramp]) / (2 * ramp)) ** 2
    y = np.sin(2 * np.pi * x / 10.0) * envelope
    return x, std * y / np.std(y)


@pytest.mark.parametrize("bound, peak_mm, expected", [
    ("lower", 5.9, "ok"), ("lower", 6.1, "alert"),
    ("lower", 9.9, "alert"), ("lower", 10.1, "intervention"),
    ("lower", 22.9, "intervention"), ("lower", 23.1, "immediate_action"),
    ("upper", 9.9, "ok"), ("upper", 10.1, "alert"),
    ("upper", 13.9, "alert"), ("upper", 14.1, "intervention"),
])
def test_limit_class_of_an_isolated_defect(bound, peak_mm, expected):
    x, y = d1_bump(peak_mm * MM)
    limits = quality_limits(bound=bound)
    ds = track_quality(profile(y, x), limits=limits)
    # the bump passes D1 unchanged to 0.05 %, well inside the 1.7 % to the nearest limit
    assert ds["D1_max"].item() == pytest.approx(np.abs(y - y.mean()).max(), rel=5e-4)
    if abs(peak_mm * MM - limits.d1_alert) < 0.5 * MM:
        # near the alert limit the peak must decide, not the standard deviation
        assert ds["D1_std"].item() < limits.d1_std_alert
    assert ds["limit_class"].values.tolist() == [expected]
    assert limit_class(ds, limits).values.tolist() == [expected]


@pytest.mark.parametrize("bound, std_mm, expected", [
    ("lower", 1.35, "ok"), ("lower", 1.45, "alert"), ("upper", 2.35, "ok"), ("upper", 2.45, "alert")])
def test_limit_class_of_the_standard_deviation(bound, std_mm, expected):
    x, y = d1_wave_with_std(std_mm * MM)
    limits = quality_limits(bound=bound)
    ds = track_quality(profile(y, x))
    assert ds["D1_std"].item() == pytest.approx(std_mm * MM, rel=1e-3)
    assert ds["D1_max"].item() < limits.d1_alert
    cls = limit_class(ds, limits)
    assert cls.dims == ("segment",) and cls.values.tolist() == [expected]


def test_limit_class_per_segment_and_the_limits_in_the_attrs():
    # an ok segment, then one with a 12 mm defect
    _, bump = d1_bump(12 * MM, length=200.0)
    x = grid(400.0)
    y = np.concatenate([np.zeros(x.size - bump.size), bump])
    limits = quality_limits()
    ds = track_quality(profile(y, x), limits=limits)
    assert ds["limit_class"].values.tolist() == ["ok", "intervention"]
    np.testing.assert_allclose(ds["limit_class"]["segment_start"].values, [0.0, 200.0])
    assert ds.attrs["limit_d1_alert"] == limits.d1_alert == pytest.approx(0.006)
    assert ds.attrs["limit_d1_std_alert"] == pytest.approx(0.0014)
    assert ds.attrs["limit_chord_class_4"] == pytest.approx(0.0508)
    assert ds.attrs["limit_source"] == limits.source and ds.attrs["limit_bound"] == "lower"
    assert "limit_d1_alert" not in track_quality(profile(y, x)).attrs


def test_limit_class_refuses_segments_of_another_length():
    x, y = d1_bump(5 * MM, length=400.0)
    ds = track_quality(profile(y, x), segment_length=100.0)
    with pytest.raises(ValueError, match="per 200 m"):
        limit_class(ds, quality_limits())


def user_limits(tmp_path, old, new):
    text = LIMITS_FILE.read_text(encoding="utf-8")
    assert old in text
    path = tmp_path / "limits.toml"
    path.write_text(text.replace(old, new), encoding="utf-8")
    return path


def test_a_user_limits_file_overrides(tmp_path):
    path = user_limits(tmp_path, "d1_alert_mm = [6.0, 10.0]", "d1_alert_mm = [5.0, 9.0]")
    limits = quality_limits(path=path)
    assert limits.d1_alert == pytest.approx(5e-3) and limits.d1_intervention == pytest.approx(10e-3)
    assert str(path) in limits.source
    assert quality_limits(path=path, bound="upper").d1_alert == pytest.approx(9e-3)


@pytest.mark.parametrize("old, new, key", [
    ("d1_alert_mm = [6.0, 10.0]", 'd1_alert_mm = "six"', "en_13848_5[0].d1_alert_mm"),
    ("d1_alert_mm = [6.0, 10.0]", "d1_alert_mm = [10.0, 6.0]", "en_13848_5[0].d1_alert_mm"),
    ("d1_alert_mm = [6.0, 10.0]", "d1_alrt_mm = [6.0, 10.0]", "d1_alrt_mm"),
    ("d1_std_alert_mm = [1.4, 2.4]", "d1_std_alert_mm = [1.4, 2.4, 3.0]", "en_13848_5[0].d1_std_alert_mm"),
    ("d1_intervention_mm = [10.0, 14.0]", "d1_intervention_mm = [30.0, 34.0]", "en_13848_5[0].d1_intervention_mm"),
    ("class_5_mm = 31.75", "class_5_mm = -1.0", "fra_213_63.class_5_mm"),
    ("class_5_mm = 31.75", "", "fra_213_63.class_5_mm"),
    ("speed_up_to_kmh = 160.0", "speed_up_to_kmh = 100.0", "en_13848_5[0].speed_above_kmh"),
    ("[fra_213_63]", "[fra_213_36]", "fra_213_36"),
])
def test_a_bad_user_limits_file_names_the_key(tmp_path, old, new, key):
    path = user_limits(tmp_path, old, new)
    with pytest.raises(DataFileError) as info:
        quality_limits(path=path)
    assert key in str(info.value) and str(path) in str(info.value)


def test_an_unreadable_user_limits_file_is_refused(tmp_path):
    with pytest.raises(DataFileError, match="no such limits file"):
        quality_limits(path=tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("en_13848_5 = [\n", encoding="utf-8")
    with pytest.raises(DataFileError, match="not valid TOML"):
        quality_limits(path=bad)


# --- profile_errors in track-quality terms -----------------------------------------------

def inferred_and_actual(error, length=300.0, lead=200, tail=150):
    """An actual FRA profile over scans, and an inferred one off by ``error(x)`` on its section."""
    x = grid(length + (lead + tail) * SPACING, start=-lead * SPACING)
    actual = railmc.fra_profile(x[-1] - x[0], track_class=4, seed=8).values
    inferred = actual + error(x)
    inferred[:lead] = np.nan
    inferred[-tail:] = np.nan
    return profile(inferred, x, dim="scan"), profile(actual, x, dim="scan")


NEW_TERMS = ("D1_error_std", "D2_error_std", "D3_error_std", "long_wave_error_std", "chord_error_rms",
             "sub_metre_error_std")


def test_an_error_that_is_a_10m_sine_shows_in_d1_only():
    amplitude = 1 * MM
    inferred, actual = inferred_and_actual(lambda x: sine(x, 10.0, amplitude))
    r = profile_errors(inferred, actual)
    amp_mm = amplitude / MM
    assert r["D1_error_std"].item() == pytest.approx(amp_mm / math.sqrt(2), rel=2e-3)
    for name in ("D2_error_std", "D3_error_std", "sub_metre_error_std"):
        assert r[name].item() < 1e-3 * amp_mm
    # the chord of a sine of wavelength L is the sine times 1 - cos(2 pi c / L)
    chord_gain = 1 - math.cos(2 * math.pi * 9.45 / 10.0)
    assert r["chord_error_rms"].item() == pytest.approx(amp_mm * chord_gain / math.sqrt(2), rel=1e-2)
    for name in NEW_TERMS:
        assert r[name].attrs["units"] == "mm" and r[name].attrs["long_name"]


def test_an_error_that_is_a_half_metre_sine_shows_below_1m_only():
    amplitude = 0.2 * MM
    inferred, actual = inferred_and_actual(lambda x: sine(x, 0.5, amplitude))
    r = profile_errors(inferred, actual)
    amp_mm = amplitude / MM
    # 0.5 m is an octave below the 1 m edge: the order-4 high-pass keeps 1 / (1 + 2^-8) of it
    assert r["sub_metre_error_std"].item() == pytest.approx(amp_mm / math.sqrt(2), rel=1e-2)
    for name in ("D1_error_std", "D2_error_std", "D3_error_std"):
        assert r[name].item() < 1e-3 * amp_mm
    chord_gain = 1 - math.cos(2 * math.pi * 9.45 / 0.5)
    assert r["chord_error_rms"].item() == pytest.approx(amp_mm * chord_gain / math.sqrt(2), rel=1e-2)


def test_profile_errors_old_terms_unchanged():
    inferred, actual = inferred_and_actual(lambda x: sine(x, 10.0, 0.5 * MM) + 2e-5 * x + 0.3 * MM)
    r = profile_errors(inferred, actual)
    keep = np.isfinite(inferred.values)
    x = inferred["x"].values[keep]
    inf, act = inferred.values[keep], actual.values[keep]
    err = (inf - act) / MM
    # least-squares line by its closed form
    xc = x - x.mean()
    slope = np.sum(xc * (err - err.mean())) / np.sum(xc**2)
    detrended = err - err.mean() - slope * xc
    pearson = np.sum((inf - inf.mean()) * (act - act.mean())) / math.sqrt(
        np.sum((inf - inf.mean()) ** 2) * np.sum((act - act.mean()) ** 2))
    expected = {
        "ssd_error": (np.sum(err**2) / (x[-1] - x[0]), "mm2 m-1"),
        "mse": (np.mean(err**2), "mm2"),
        "rms_error": (math.sqrt(np.mean(err**2)), "mm"),
        "drift": (slope, "mm m-1"),
        "rms_detrended": (math.sqrt(np.mean(detrended**2)), "mm"),
        "correlation": (pearson, "1"),
    }
    assert set(r.data_vars) == set(expected) | set(NEW_TERMS)
    for name, (value, units) in expected.items():
        assert r[name].item() == pytest.approx(value, rel=1e-9), name
        assert r[name].attrs["units"] == units
    assert r["drift"].item() == pytest.approx(2e-2, rel=1e-2)


def test_profile_errors_bands_too_long_for_the_section_are_nan():
    inferred, actual = inferred_and_actual(lambda x: sine(x, 10.0), length=50.0)
    r = profile_errors(inferred, actual)
    assert np.isnan(r["D2_error_std"].item()) and np.isnan(r["D3_error_std"].item())
    assert np.isfinite(r["D1_error_std"].item()) and np.isfinite(r["chord_error_rms"].item())


def test_profile_errors_with_a_hole_in_the_section_keeps_the_old_terms():
    inferred, actual = inferred_and_actual(lambda x: sine(x, 10.0))
    inferred[1000] = np.nan
    r = profile_errors(inferred, actual)
    assert np.isfinite(r["rms_error"].item())
    assert all(np.isnan(r[name].item()) for name in NEW_TERMS)
