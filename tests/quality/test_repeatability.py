"""Repeatability of passes: identical passes agree exactly, independent errors lower the coherence to S / (S + N),
a local step beyond 3.2 mm is caught; oracles written out from the definitions (numpy, scipy.signal)."""
import numpy as np
import pytest
import xarray as xr
from scipy import signal

import railmc
from railmc.quality.filters import band_pass
from railmc.quality.repeatability import REPEATABILITY_COLUMNS, REPEATABILITY_TOLERANCE, pass_repeatability

SPACING = 0.1


#: The fused profile is inferred from 30 m to 570 m (as infer_passes' is past the passes' settling), each pass's own
#: over the whole 600 m: its D1 band, less 25 m at either end (the filter's transients), covers the fused stretch.
FUSED = (300, 5700)


def passes_of(profiles):
    profiles = np.asarray(profiles)
    x = SPACING * np.arange(profiles.shape[1])
    fused = np.full(x.size, np.nan)
    fused[FUSED[0]:FUSED[1]] = profiles[0, FUSED[0]:FUSED[1]]
    return xr.Dataset({"pass_profile": (("pass", "x"), profiles), "inferred_profile": ("x", fused)},
                      coords={"x": x, "pass": [f"p{k}" for k in range(profiles.shape[0])]})


@pytest.fixture(scope="module")
def profile():
    return railmc.fra_profile(600.0, track_class=5, seed=3, spacing=SPACING).values[:6000]


def test_identical_passes_agree_exactly(profile):
    table = pass_repeatability(passes_of([profile, profile, profile]))
    assert list(table.columns) == list(REPEATABILITY_COLUMNS)
    assert list(table["segment_start"]) == pytest.approx([30.0, 230.0, 430.0])
    assert (table["passes"] == 3).all() and table["within_tolerance"].all()
    assert np.allclose(table[["D1_std_range", "D1_max_range", "max_difference"]], 0.0, atol=1e-12)
    assert np.allclose(table["coherence_D1"], 1.0, atol=1e-9) and np.allclose(table["coherence_D2"][:2], 1.0)
    assert np.isnan(table["coherence_D2"][2])  # 140 m: fewer than four half-overlapping 70 m windows
    d1 = band_pass(profile, SPACING, (3.0, 25.0))[300:2300]  # segment 0, D1 as track_quality gives it
    assert table["D1_std_mean"][0] == pytest.approx(1e3 * d1.std(), rel=1e-9)
    assert table["D1_max_mean"][0] == pytest.approx(1e3 * np.abs(d1 - d1.mean()).max(), rel=1e-9)


def test_independent_errors_lower_the_coherence_as_scipy_measures_it(profile):
    rng = np.random.default_rng(1)
    noisy = [profile + 0.5e-3 * rng.standard_normal(profile.size) for _ in range(2)]
    table = pass_repeatability(passes_of(noisy))
    a, b = noisy[0][300:2300], noisy[1][300:2300]
    n = int(25.0 / SPACING)
    f, c = signal.coherence(a, b, fs=1 / SPACING, nperseg=n, noverlap=n // 2, detrend="linear")
    expected = c[(f >= 1 / 25.0 - 1e-12) & (f <= 1 / 3.0 + 1e-12)].mean()
    assert table["coherence_D1"][0] == pytest.approx(expected, rel=1e-12)
    assert 0.2 < table["coherence_D1"][0] < 0.99  # white noise of 0.5 mm against class 5's D1 band
    d1 = [band_pass(p, SPACING, (3.0, 25.0))[300:2300] for p in noisy]
    assert table["max_difference"][0] == pytest.approx(1e3 * np.abs(d1[0] - d1[1]).max(), rel=1e-9)


def test_a_pass_off_by_a_local_dip_is_past_the_tolerance_there(profile):
    other = profile.copy()
    x = SPACING * np.arange(profile.size)
    inside = (x > 300.0) & (x < 308.0)
    other[inside] -= 8e-3 * np.sin(np.pi * (x[inside] - 300.0) / 8.0) ** 2
    table = pass_repeatability(passes_of([profile, other]))
    assert list(table["within_tolerance"]) == [True, False, True]
    assert table["max_difference"][1] > 1e3 * REPEATABILITY_TOLERANCE
    assert table["D1_max_range"][1] > 1.0


def test_a_segment_covered_by_one_pass_is_not_compared(profile):
    short = profile.copy()
    short[3000:] = np.nan  # the second pass settles over the first 300 m only
    table = pass_repeatability(passes_of([profile, short]))
    assert list(table["passes"]) == [2, 1, 1]
    assert np.isnan(table["max_difference"][1]) and np.isnan(table["coherence_D1"][2])
    with pytest.raises(ValueError, match="infer_passes' result"):
        pass_repeatability(xr.Dataset())
    with pytest.raises(ValueError, match="tolerance must be"):
        pass_repeatability(passes_of([profile, profile]), tolerance=0.0)
