"""The axle comb aligned across segments (railmc.inference.comb), on lines built here with known comb errors.

Each line: a smooth truth (sinusoids away from the comb), cut into overlapping segments as a line is; each
segment's estimate is the truth plus its own level and slope, its own comb error (random cos and sin
amplitudes at 6, 2 and 1.2 m, the comb of an axle spacing of 3 m, in the line's x) and white noise, NaN over
its settling. The comb errors and everything else are known, so each test's oracle is built from them,
not from the code under test.
"""
import numpy as np
import pytest

from railmc.inference.comb import COMB_SHORTEST, CombAlignment, comb_corrections

AXLE_SPACING = 3.0
COMB = np.array([6.0, 2.0, 1.2])  # 2 Lb / (1, 3, 5)
SPACING = 0.1
SEGMENT, OVERLAP, SETTLING = 200.0, 60.0, 30.0
OFFSET = 2e-4  # std of each comb amplitude (m)
NOISE = 2e-5  # white noise (m)


def truth_at(x):
    """A smooth truth: sinusoids at wavelengths none of which is within 20 % of a comb line."""
    return sum(a * np.sin(2 * np.pi * x / w + p) for a, w, p in
               ((2e-3, 17.3, 0.3), (1e-3, 8.9, 1.1), (5e-4, 4.1, 2.0), (3e-4, 1.6, 0.7), (1e-4, 0.83, 0.2)))


def comb_design(x):
    """cos and sin of each comb line at x, (n, 6), built here independently of the module."""
    return np.column_stack([f(2 * np.pi * x / w) for w in COMB for f in (np.cos, np.sin)])


def make_line(n_segments, rng, offset=OFFSET, noise=NOISE):
    stride = SEGMENT - OVERLAP
    n = int(round((stride * (n_segments - 1) + SEGMENT) / SPACING)) + 1
    x = 1000.0 + SPACING * np.arange(n)  # a line starting at chainage 1 km
    first = np.round(stride * np.arange(n_segments) / SPACING).astype(int)
    last = np.minimum(first + int(round(SEGMENT / SPACING)), n - 1)
    last[-1] = n - 1
    usable = first + int(round(SETTLING / SPACING))
    width = int((last - first).max()) + 1
    truth = truth_at(x)
    combs = offset * rng.standard_normal((n_segments, COMB.size * 2))
    rows = np.full((n_segments, width), np.nan)
    for k in range(n_segments):
        xs = x[first[k]:last[k] + 1]
        level = 1e-3 * rng.standard_normal() + 1e-6 * rng.standard_normal() * (xs - xs[0])
        rows[k, :xs.size] = truth[first[k]:last[k] + 1] + level + comb_design(xs) @ combs[k] + (
            noise * rng.standard_normal(xs.size))
        rows[k, :usable[k] - first[k]] = np.nan  # the settling: not inferred
    return dict(x=x, rows=rows, first=first, last=last, usable_first=usable, truth=truth, combs=combs)


def corrected(line, alignment: CombAlignment):
    rows = line["rows"].copy()
    for k in range(rows.shape[0]):
        a, b = line["first"][k], line["last"][k]
        rows[k, :b - a + 1] -= alignment.correction(k, line["x"][a:b + 1])
    return rows


def comb_content(line, rows, k):
    """The comb amplitudes (m) of segment k's error over its inferred part (a level and a slope fitted beside)."""
    a, b = line["usable_first"][k], line["last"][k]
    xs = line["x"][a:b + 1]
    error = rows[k, a - line["first"][k]:b - line["first"][k] + 1] - line["truth"][a:b + 1]
    design = np.column_stack([comb_design(xs), np.ones(xs.size), xs - xs.mean()])
    return np.linalg.lstsq(design, error, rcond=None)[0][:COMB.size * 2]


def stitched_error(line, rows, remove_common=False):
    """RMS (m) of the stitched line's error, each segment taken from the middle of its overlap with the one before;
    the common comb error (the mean of the segments' true comb errors, which no overlap sees) removed on request.
    The error's level and slope per segment are removed as well: the comb is what is scored."""
    x, first, last = line["x"], line["first"], line["last"]
    cuts = list(first[1:] + int(round(OVERLAP / 2 / SPACING))) + [last[-1] + 1]
    start = line["usable_first"][0]
    squares, count = 0.0, 0
    common = line["combs"].mean(axis=0) if remove_common else np.zeros(COMB.size * 2)
    for k, end in enumerate(cuts):
        xs = x[start:end]
        error = rows[k, start - first[k]:end - first[k]] - line["truth"][start:end] - comb_design(xs) @ common
        level = np.polyval(np.polyfit(xs - xs.mean(), error, 1), xs - xs.mean())
        squares += float(np.sum((error - level) ** 2))
        count += xs.size
        start = end
    return np.sqrt(squares / count)


def run(line, **kwargs):
    return comb_corrections(line["x"], line["rows"], line["first"], line["last"], line["usable_first"],
                            AXLE_SPACING, **kwargs)


@pytest.mark.parametrize("n_segments", [4, 60])
def test_each_segments_comb_error_is_aligned_to_the_common_one(n_segments):
    rng = np.random.default_rng(n_segments)
    line = make_line(n_segments, rng)
    alignment = run(line)
    assert alignment.method == "map" and alignment.overlaps == n_segments - 1
    np.testing.assert_allclose(sorted(alignment.wavelengths), sorted(COMB))
    rows = corrected(line, alignment)
    common = line["combs"].mean(axis=0)
    spread = line["combs"].std()
    before = np.array([comb_content(line, line["rows"], k) for k in range(n_segments)])
    np.testing.assert_allclose(before, line["combs"], atol=0.05 * OFFSET)  # the test's own projection: sound
    after = np.array([comb_content(line, rows, k) for k in range(n_segments)])
    assert np.abs(after - common).max() < 0.1 * spread, np.abs(after - common).max() / spread
    # the sigmas: a segment's comb error (OFFSET) and a difference's noise, far below it
    assert 0.5 * OFFSET < alignment.sigma_segment < 2 * OFFSET
    assert alignment.sigma_difference < 0.1 * OFFSET
    # the stitched line's comb error, but for the common part no overlap sees, falls several times
    assert stitched_error(line, rows, remove_common=True) < 0.2 * stitched_error(line, line["rows"],
                                                                                remove_common=True)
    if n_segments == 60:  # and on a long line the common part is small: the whole error falls several times
        assert stitched_error(line, rows) < 0.25 * stitched_error(line, line["rows"])


def test_without_comb_errors_the_correction_is_small():
    rng = np.random.default_rng(7)
    line = make_line(12, rng, offset=0.0)
    alignment = run(line)
    assert alignment.method == "map"
    x = line["x"]
    largest = max(np.abs(alignment.correction(k, x[line["first"][k]:line["last"][k] + 1])).max() for k in range(12))
    assert largest < 0.05 * OFFSET  # a twentieth of the comb errors the other tests align
    assert largest < NOISE
    assert stitched_error(line, corrected(line, alignment)) < 1.05 * stitched_error(line, line["rows"])
    # the sigma of a segment's comb error is then no more than the differences' noise: a coefficient of the white
    # noise of two segments over the 300 points of an overlap, NOISE * sqrt(2 * 2 / 300) = 0.12 NOISE (more where
    # the fit's waves are close)
    assert alignment.sigma_segment == alignment.sigma_difference < 0.25 * NOISE


def test_a_segment_not_ok_breaks_the_chain():
    rng = np.random.default_rng(3)
    line = make_line(5, rng)
    ok = np.array([True, True, False, True, True])
    alignment = run(line, ok=ok)
    assert alignment.overlaps == 2  # (0, 1) and (3, 4)
    assert not alignment.coefficients[2].any()  # left as it is
    rows = corrected(line, alignment)
    after = np.array([comb_content(line, rows, k) for k in range(5)])
    # each chain aligned within itself, to the mean of its own segments' comb errors
    for chain in ([0, 1], [3, 4]):
        mean = line["combs"][chain].mean(axis=0)
        assert np.abs(after[chain] - mean).max() < 0.1 * OFFSET
    # segment 2's rows are still finite: it is ok, not NaN, that broke the chain
    assert np.isfinite(line["rows"][2, line["usable_first"][2] - line["first"][2]:]).any()


def test_a_single_segment_or_none_ok_is_left_as_it_is():
    rng = np.random.default_rng(4)
    line = make_line(3, rng)
    for ok in ([True, False, True], [False, False, False]):
        alignment = run(line, ok=np.array(ok))
        assert alignment.method == "none" and alignment.overlaps == 0
        assert not alignment.coefficients.any() and np.isnan(alignment.sigma_segment)
    one = {k: v[:1] if k in ("rows", "first", "last", "usable_first") else v for k, v in line.items()}
    assert run(one).method == "none"


def test_an_overlap_too_short_is_not_used():
    rng = np.random.default_rng(5)
    line = make_line(4, rng)
    whole = line["rows"].copy()
    # segment 2 usable only over the last 11 m of segment 1: shorter than two of the comb's longest wave (12 m)
    line["usable_first"][2] = line["last"][1] - int(round(11.0 / SPACING))
    line["rows"][2, :line["usable_first"][2] - line["first"][2]] = np.nan
    alignment = run(line)
    assert alignment.overlaps == 2
    rows = corrected(line, alignment)
    after = np.array([comb_content(line, rows, k) for k in range(4)])
    for chain in ([0, 1], [2, 3]):
        assert np.abs(after[chain] - line["combs"][chain].mean(axis=0)).max() < 0.1 * OFFSET
    # 13 m is used
    line["rows"] = whole
    line["usable_first"][2] = line["last"][1] - int(round(13.0 / SPACING))
    assert run(line).overlaps == 3


def test_an_overlap_with_too_few_finite_points_is_not_used():
    rng = np.random.default_rng(6)
    line = make_line(3, rng)
    a, b = line["usable_first"][1], line["last"][0]
    keep = np.zeros(b - a + 1, dtype=bool)
    keep[::40] = True  # 4 m apart: 8 points over the 30 m, fewer than the fit's unknowns
    row = line["rows"][1, a - line["first"][1]:b - line["first"][1] + 1]
    row[~keep] = np.nan
    assert run(line).overlaps == 1


def test_the_shortest_line_aligned():
    rng = np.random.default_rng(8)
    line = make_line(2, rng)
    assert sorted(run(line).wavelengths) == [1.2, 2.0, 6.0] and COMB_SHORTEST == 1.0
    assert sorted(run(line, shortest=1.5).wavelengths) == [2.0, 6.0]
    assert list(run(line, shortest=6.0).wavelengths) == [6.0]


def bad(line, **changes):
    args = {k: line[k] for k in ("x", "rows", "first", "last", "usable_first")}
    kwargs = {k: changes.pop(k) for k in ("ok", "shortest") if k in changes}
    axle = changes.pop("axle_spacing", AXLE_SPACING)
    args.update(changes)
    return lambda: comb_corrections(args["x"], args["rows"], args["first"], args["last"], args["usable_first"],
                                    axle, **kwargs)


@pytest.fixture(scope="module")
def small():
    return make_line(3, np.random.default_rng(9))


@pytest.mark.parametrize("name, change", [
    ("x", lambda d: {"x": d["x"] ** 1.01}),  # not uniform
    ("x", lambda d: {"x": d["x"][::-1]}),
    ("rows", lambda d: {"rows": d["rows"][0]}),
    ("rows", lambda d: {"rows": d["rows"][:, :100]}),  # narrower than a segment
    ("first", lambda d: {"first": d["first"][:2]}),
    ("first", lambda d: {"first": d["first"][::-1].copy()}),
    ("first", lambda d: {"first": d["first"] + 0.5}),
    ("first", lambda d: {"last": d["last"] + d["x"].size}),
    ("usable_first", lambda d: {"usable_first": d["first"] - 1}),
    ("ok", lambda d: {"ok": np.array([1, 1, 1])}),
    ("ok", lambda d: {"ok": np.array([True, True])}),
    ("axle_spacing", lambda d: {"axle_spacing": 0.0}),
    ("axle_spacing", lambda d: {"axle_spacing": True}),
    ("shortest", lambda d: {"shortest": float("nan")}),
    ("shortest", lambda d: {"shortest": 7.0}),
])
def test_bad_inputs_are_refused(small, name, change):
    with pytest.raises(ValueError, match=rf"^{name}\b") as info:
        bad(small, **change(small))()
    assert "\n" not in str(info.value)
