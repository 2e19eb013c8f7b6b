"""survey.html, the survey's page to zoom into: its decimation, the data it embeds, its bytes, and a browser's view.

The page's content is read back from the document JSON Bokeh embeds in it (no browser): the segment source
must hold segments.csv's text cell by cell (read from the CSV file itself), the hover every column of it,
the profile source the line's extremes. Then headless Chromium loads the page (tests/headless_chromium.py):
it must render with no console error, fetch nothing but the file itself and data: URLs, and give a
screenshot that is not blank.
"""
import base64
import gzip
import io
import json
import logging
import os
import re

import numpy as np
import pandas as pd
import pytest
import xarray as xr
from headless_chromium import file_url, find_chromium, load_page

import railmc
from railmc.reporting import survey as S
from railmc.reporting import survey_html as H

X = np.arange(0.0, 1000.0 + 1e-9, 0.1)  # five 200 m segments
N_DRAWS = 10


def dip(x, start, length=10.0, depth=1.0):
    """A sine-shaped dip: one period of ``-depth (1 - cos(2 pi (x - start) / length)) / 2``."""
    inside = (x >= start) & (x <= start + length)
    return np.where(inside, -0.5 * depth * (1 - np.cos(2 * np.pi * (x - start) / length)), 0.0)


def rough(x=X, seed=0):
    """A gentle profile of two waves (D1 std well below every limit)."""
    return 0.2e-3 * np.sin(2 * np.pi * x / 11.0 + seed) + 0.1e-3 * np.sin(2 * np.pi * x / 5.3 + 2 * seed)


def make_line(x, mean, draws=None, actual=None, std=0.3e-3, speed=150 / 3.6, **attrs):
    data = {"inferred_profile": ("x", mean), "inferred_profile_std": ("x", np.where(np.isfinite(mean), std, np.nan)),
            "speed": ("x", np.full(x.size, speed))}
    if draws is not None:
        data["inferred_profile_samples"] = (("sample", "x"), draws)
    if actual is not None:
        data["actual_profile"] = ("x", actual)
    return xr.Dataset(data, coords={"x": x}, attrs=attrs)


def synthetic_line(length, spacing=0.0667, settling=150.0):
    """Random waves with a 13 mm dip at 700 m and a 25 mm hump at 1700 m, inferred with a long-wave error but for
    the first ``settling`` metres (as tests/reporting/test_survey.py's line)."""
    rng = np.random.default_rng(0)
    x = np.arange(0.0, length + 1e-9, spacing)
    wavelengths = rng.uniform(3.0, 70.0, 40)
    phases = rng.uniform(0, 2 * np.pi, 40)
    actual = (0.3e-3 * wavelengths[:, None] / 20 * np.sin(2 * np.pi * x / wavelengths[:, None]
                                                          + phases[:, None])).sum(0)
    actual += dip(x, 700.0, depth=0.013) + dip(x, 1700.0, depth=-0.025)
    inferred = actual + 0.5e-3 * np.sin(2 * np.pi * x / 60.0)
    inferred[x < settling] = np.nan
    return make_line(x, inferred, actual=actual, std=0.8e-3, speed=140 / 3.6, settling_length=settling)


# Bokeh's document, fully rendered (every root idle)
BOKEH_READY = "window.Bokeh !== undefined && Bokeh.documents.length > 0 && Bokeh.documents[0].is_idle"


def documents(page: str) -> dict:
    """The document JSON Bokeh embeds in a page (the one ``<script type="application/json">``)."""
    found = re.findall(r'<script type="application/json" id="[^"]+">\s*(.*?)\s*</script>', page, re.S)
    assert len(found) == 1
    return json.loads(found[0])


def models(node, name: str) -> list[dict]:
    """Every serialized model of type ``name`` in the document JSON."""
    out = []
    if isinstance(node, dict):
        if node.get("type") == "object" and node.get("name") == name:
            out.append(node)
        for value in node.values():
            out += models(value, name)
    elif isinstance(node, list):
        for value in node:
            out += models(value, name)
    return out


def decoded(value):
    """A column of a serialized ColumnDataSource: a list, or an ndarray (base64, maybe gzipped)."""
    if isinstance(value, dict) and value.get("type") == "ndarray":
        raw = base64.b64decode(value["array"]["data"])
        if raw[:2] == b"\x1f\x8b":
            raw = gzip.decompress(raw)
        return np.frombuffer(raw, dtype=value["dtype"])
    return value


def source(page: str, name: str) -> dict:
    """The columns of the ColumnDataSource called ``name`` in a page."""
    found = [m for m in models(documents(page), "ColumnDataSource") if m["attributes"].get("name") == name]
    assert len(found) == 1, name
    return {key: decoded(value) for key, value in found[0]["attributes"]["data"]["entries"]}


def unit(column: str) -> str:
    """The unit the hover gives a column of segments.csv (README's table: positions m, lengths mm)."""
    if column in ("segment_start", "segment_end"):
        return " m"
    if column.startswith("P_") or column.endswith("_class") or column in ("inferred_fraction", "at_risk"):
        return ""
    return " mm"


@pytest.fixture(scope="module")
def drawn_line():
    """Five segments of 200 m with posterior draws: segment 2's dip in 3 of 10 draws, segment 4's in 1."""
    draws = np.stack([rough() for _ in range(N_DRAWS)])
    draws[:3] += dip(X, 495.0, depth=18e-3)
    draws[9] += dip(X, 895.0, depth=40e-3)
    return make_line(X, rough(), draws)


@pytest.fixture(scope="module")
def drawn_page(drawn_line):
    segments = S.survey_segments(drawn_line, risk=0.3)
    return segments, H.survey_page(drawn_line, segments)


# -- the decimation ------------------------------------------------------------------------------------------------

def test_min_max_bins_keeps_each_bins_extremes_in_their_order():
    rng = np.random.default_rng(3)
    x = np.arange(1001) * 0.25
    y = rng.normal(size=x.size)
    y[137], y[502] = 9.0, -7.0  # a peak and a dip
    k = 21  # 1001 samples > 2 x 50: bins of ceil(1001 / 50) = 21 samples, 48 of them (the last of 14)
    y[30 * k:31 * k] = np.nan  # a gap: bin 30 all NaN
    y[31 * k:31 * k + 5] = np.nan  # bin 31 partly
    xs, ys = H.min_max_bins(x, y, bins=50)
    assert xs.size == ys.size == 2 * 48
    for b in range(48):  # by hand, bin by bin
        part, at = y[b * k:(b + 1) * k], x[b * k:(b + 1) * k]
        assert (xs[2 * b], xs[2 * b + 1]) == (at[0], at[-1])
        if np.isnan(part).all():
            assert np.isnan(ys[2 * b:2 * b + 2]).all()
            continue
        lo, hi = np.nanargmin(part), np.nanargmax(part)
        assert tuple(ys[2 * b:2 * b + 2]) == ((part[lo], part[hi]) if lo <= hi else (part[hi], part[lo]))
    assert np.nanmax(ys) == 9.0 and np.nanmin(ys) == -7.0
    assert 137 * 0.25 - k * 0.25 <= xs[np.nanargmax(ys)] <= 137 * 0.25 + k * 0.25  # within one bin
    assert np.isnan(ys).sum() == 2  # the gap's bin alone


def test_min_max_bins_leaves_a_short_profile_as_it_is_and_refuses_bad_input():
    x, y = np.arange(100.0), np.sin(np.arange(100.0))
    xs, ys = H.min_max_bins(x, y, bins=50)
    np.testing.assert_array_equal(xs, x)
    np.testing.assert_array_equal(ys, y)
    for bins in (0, 2.5, True):
        with pytest.raises(ValueError, match="bins must be an integer >= 1"):
            H.min_max_bins(x, y, bins=bins)
    with pytest.raises(ValueError, match="same length"):
        H.min_max_bins(x, y[:-1])


# -- the page's content -------------------------------------------------------------------------------------------

def test_the_page_holds_every_segment_with_its_csv_row_as_the_hover(tmp_path, drawn_page):
    segments, page = drawn_page
    csv = S.write_segments_csv(segments, tmp_path / "segments.csv")
    table = pd.read_csv(csv, dtype=str, keep_default_na=False)  # the file's text, cell by cell
    assert {"P_alert", "en_13848_6_class", "at_risk"} <= set(table.columns)
    data = source(page, "segments")
    assert all(len(data[c]) == len(table) == 5 for c in table.columns)
    for column in table.columns:
        assert list(data[column]) == list(table[column]), column
    tooltips = [tool["attributes"]["tooltips"] for tool in models(documents(page), "HoverTool")]
    assert tooltips and all(t == [[c, f"@{{{c}}}{unit(c)}"] for c in table.columns] for t in tooltips)
    # the bars and the classes are drawn from the same rows: positions in km, lengths in mm
    np.testing.assert_allclose(data["_left"], 1e-3 * table["segment_start"].astype(float), rtol=1e-6)
    np.testing.assert_allclose(data["_D1_max"], table["D1_max"].astype(float), atol=1e-3)
    np.testing.assert_allclose(data["_P_intervention"], [0, 0, 0.3, 0, 0.1], atol=1e-6)
    rows = [r["attributes"]["factors"] for r in models(documents(page), "FactorRange")]
    assert rows == [["at risk (P ≥ 0.3)", "EN 13848-6", "EN 13848-5"]]  # from the bottom up
    filters = models(documents(page), "BooleanFilter")
    assert [f["attributes"]["booleans"] for f in filters] == [[False, False, True, False, False]] * 2  # the
    # segments at risk: marked in the overview, and their row of e)


@pytest.mark.parametrize("bins", [H.HTML_BINS, 1000])
def test_the_draws_d1_band_spans_the_draws(drawn_line, bins):
    """Panel b)'s band of the draws: per sample (10 001 samples, drawn as they are) and per bin of 11 samples, from
    the 5 % quantile over the draws of each draw's min to the 95 % of its max (the draws' D1 by track_quality)."""
    segments = S.survey_segments(drawn_line)
    profile = source(H.survey_page(drawn_line, segments, bins=bins), "profile")
    draws = np.asarray(drawn_line["inferred_profile_samples"].values)
    d1 = np.stack([1e3 * railmc.track_quality(xr.DataArray(row, dims="x", coords={"x": X}))["D1"].values
                   for row in draws])
    k = 1 if bins == H.HTML_BINS else 11
    n = -(-X.size // k)
    padded = np.full((d1.shape[0], n * k), np.nan)
    padded[:, :X.size] = d1
    low = np.nanmin(padded.reshape(d1.shape[0], n, k), axis=2)
    high = np.nanmax(padded.reshape(d1.shape[0], n, k), axis=2)
    lower, upper = np.quantile(low, 0.05, axis=0), np.quantile(high, 0.95, axis=0)
    if k > 1:
        lower, upper = np.repeat(lower, 2), np.repeat(upper, 2)
    np.testing.assert_allclose(profile["D1_draws_lower"], lower, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(profile["D1_draws_upper"], upper, rtol=1e-6, atol=1e-6)
    assert np.nanmin(lower) < -5 and np.nanmin(profile["D1"]) > -1  # the dip of 3 draws in 10, not in the mean


def test_the_page_is_self_contained_and_names_the_limits(drawn_page):
    _, page = drawn_page
    assert "<script src=" not in page and "cdn.bokeh.org" not in page and "<link " not in page
    assert "EN 13848-5 limits for 150 km/h" in page


def test_a_10_km_page_is_small_and_keeps_the_profiles_extremes(caplog):
    line = synthetic_line(10000.0, settling=300.0)
    segments = S.survey_segments(line)
    with caplog.at_level(logging.WARNING, logger="bokeh"):
        page = H.survey_page(line, segments)
    assert [r.getMessage() for r in caplog.records] == []  # Bokeh's validation (e.g. a column a glyph lacks)
    assert len(page.encode()) < 3e6  # 10 km of 150 001 samples
    profile = source(page, "profile")
    assert profile["x"].size <= 2 * H.HTML_BINS and profile["x"].dtype == np.float32
    for name, values in (("inferred", line["inferred_profile"]), ("actual", line["actual_profile"])):
        mm = 1e3 * np.asarray(values.values)
        assert np.nanmax(profile[name]) == np.float32(np.nanmax(mm)), name
        assert np.nanmin(profile[name]) == np.float32(np.nanmin(mm)), name
    # the hump at 1700-1710 m: its peak drawn within one bin of where it is
    peak_km = profile["x"][np.nanargmax(profile["actual"])]
    assert 1.700 <= peak_km <= 1.710 + 0.002
    assert len(source(page, "segments")["limit_class"]) == segments.sizes["segment"] == 49  # the first: settling


def test_the_same_survey_gives_the_same_bytes(drawn_line, drawn_page):
    segments, page = drawn_page
    assert H.survey_page(drawn_line, segments) == page  # Bokeh's counter has run on since: renamed
    body = page[page.rindex("</head>"):]
    assert not re.search(r"[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}", body)  # no random UUID left
    assert 'data-root-id="p1000"' in body


def test_write_survey_html_refuses_an_existing_file_and_writes_whole(tmp_path, drawn_line, drawn_page):
    segments, page = drawn_page
    path = H.write_survey_html(drawn_line, segments, tmp_path / "survey.html")
    assert path.read_text(encoding="utf-8") == page
    path.write_text("older", encoding="utf-8")
    with pytest.raises(FileExistsError, match="--overwrite"):
        H.write_survey_html(drawn_line, segments, path)
    assert path.read_text(encoding="utf-8") == "older"
    H.write_survey_html(drawn_line, segments, path, overwrite=True)
    assert path.read_text(encoding="utf-8") == page
    assert [p.name for p in tmp_path.iterdir()] == ["survey.html"]  # no temporary file left beside it


def test_write_survey_refuses_an_existing_page_before_writing_anything(tmp_path):
    out = tmp_path / "survey"
    out.mkdir()
    (out / "survey.html").write_text("an older page\n", encoding="utf-8")
    with pytest.raises(FileExistsError, match="survey.html"):
        railmc.write_survey(synthetic_line(500.0), out)
    assert [p.name for p in out.iterdir()] == ["survey.html"]


# -- in a browser -------------------------------------------------------------------------------------------------

def browser_or_skip():
    """Chromium's path; skipped without one unless RAILMC_REQUIRE_CHROMIUM is set (.ci/run sets it where apt-get
    can install it), then failed."""
    browser = find_chromium()
    if browser is None:
        if os.environ.get("RAILMC_REQUIRE_CHROMIUM"):
            pytest.fail("RAILMC_REQUIRE_CHROMIUM is set but no Chromium is on PATH (apt-get install chromium)")
        pytest.skip("no Chromium on PATH (Debian: apt-get install chromium; .ci/run installs it where apt-get is)")
    return browser


def test_the_browser_check_sees_console_errors(tmp_path):
    """The check itself: a page that logs an error and throws is caught twice (else a passing check proves
    nothing)."""
    browser_or_skip()
    path = tmp_path / "broken.html"
    path.write_text("<html><body><p>x</p><script>console.log('fine'); console.error('bad');"
                    "not_a_function();</script></body></html>", encoding="utf-8")
    load = load_page(file_url(path), width=400, height=300, settle=0.1)
    assert load.ready and len(load.errors) == 2, load.errors
    assert "console.error: bad" in load.errors[0] and "not_a_function" in load.errors[1]


def rgb_of(png: bytes) -> np.ndarray:
    from matplotlib import image

    return np.round(255 * image.imread(io.BytesIO(png), format="png")[..., :3]).astype(int)


def pixels_of(rgb: np.ndarray, hex_colour: str) -> np.ndarray:
    """Where a screenshot shows a colour (within 2 of 255 per channel)."""
    wanted = np.array([int(hex_colour[i:i + 2], 16) for i in (1, 3, 5)])
    return np.abs(rgb - wanted).max(axis=-1) <= 2


# every text node of the page, through the shadow roots Bokeh draws its tooltips in, joined by "|"
PAGE_TEXT = """(() => { const out = []; const walk = (n) => { if (n.shadowRoot) walk(n.shadowRoot);
    for (const c of n.childNodes) { if (c.nodeType === 3) out.push(c.textContent); else walk(c); } };
    walk(document.body); return out.join('|'); })()"""


def hover_the_at_risk_row(page):
    """The mouse onto the middle of the widest orange band of the last screenshot: the at-risk row of e)."""
    rows = np.flatnonzero(pixels_of(rgb_of(page.load.screenshots[-1]), "#ff7f00").mean(axis=1) > 0.5)
    assert rows.size > 5, "no orange row across the zoomed page"
    page.mouse(600, float(np.median(rows)))


def test_survey_html_renders_in_headless_chromium_without_console_errors(tmp_path, drawn_page):
    browser_or_skip()
    segments, page = drawn_page
    path = tmp_path / "survey.html"
    path.write_text(page, encoding="utf-8")  # as write_survey_html writes it (tested above)
    zoom = f"Bokeh.documents[0].get_model_by_name('{H.X_RANGE_NAME}').setv({{start: 0.45, end: 0.55}})"
    load = load_page(file_url(path), ready=BOKEH_READY, actions=[zoom, hover_the_at_risk_row, PAGE_TEXT],
                     width=1200, height=1300)
    assert load.ready, "Bokeh's document never became idle (rendered)"
    assert load.errors == []
    assert [u for u in load.requests if not u.startswith(("data:", file_url(path)))] == []  # no CDN, no network
    shot, zoomed = rgb_of(load.screenshots[0]), rgb_of(load.screenshots[1])
    colours = np.unique(shot[..., 0] * 65536 + shot[..., 1] * 256 + shot[..., 2])
    not_white = (shot < 245).any(axis=-1).mean()
    assert shot.shape[:2] == (1300, 1200)
    assert len(colours) > 50 and not_white > 0.05, (len(colours), not_white)
    # the class colours are on screen: ok green, and the orange of segment 2 (400-600 m) at risk of intervention
    orange = int(pixels_of(shot, "#ff7f00").sum())
    assert pixels_of(shot, "#4daf4a").sum() > 1000 and orange > 100
    # zoomed to 450-550 m, within segment 2: every panel follows the one range, so its orange (the at-risk row,
    # the P_intervention step) spans the width of the panels instead of a fifth of it
    assert pixels_of(zoomed, "#ff7f00").sum() > 3 * orange
    # hovering it shows segment 2's row of segments.csv, column by column as the file holds it
    table = pd.read_csv(S.write_segments_csv(segments, tmp_path / "segments.csv"), dtype=str, keep_default_na=False)
    shown = "| |".join(f"{name}: |{table[name][2]}{unit(name)}" for name in table.columns) + "|"  # rows apart
    assert shown.startswith("segment_start: |400.0 m|") and shown in load.results[2]
