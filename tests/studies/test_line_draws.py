"""A line's posterior draws: stored per segment as a serial inference draws them, stitched as the means are.

A 420 m FRA class 4 recording (150 km/h, 3 % noise) in two segments of 300 m (settling 30 m, overlap 60 m),
four draws each, on the session's cluster.
"""
import numpy as np
import pytest

import railmc
from railmc.inference.entry import DRAWS_PER_MODEL
from railmc.reporting.survey import survey_segments
from railmc.studies.line import (
    LineSettings,
    infer_line,
    infer_segment,
    line_fingerprint,
    line_profile,
    open_line,
    plan_segments,
)
from railmc.studies.schema import LINE, line_schema

#: the surveys' strip maps and pages are placeholders: these tests read the surveys' tables and text
pytestmark = pytest.mark.usefixtures("survey_figures_not_drawn")

K = 4
SETTINGS = LineSettings(segment_length=300.0, settling=30.0, samples=K, seed=3)


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    simulation = railmc.simulate(railmc.fra_profile(420.0, track_class=4, seed=5))
    path = tmp_path_factory.mktemp("draws") / "rec.csv"
    return railmc.read_recording(railmc.write_recording(railmc.add_noise(simulation, 0.03, seed=2), path))


@pytest.fixture(scope="module")
def store(recording, tmp_path_factory, dask_client):
    path = tmp_path_factory.mktemp("draws_store") / "line.zarr"
    run = infer_line(recording, path, settings=SETTINGS, client=dask_client)
    assert run.ok, run.failed
    return path


def test_the_store_holds_each_segments_draws_as_a_serial_inference(store, recording):
    ds = open_line(store)
    assert ds["segment_profile_samples"].dims == ("segment", "sample", "offset")
    assert ds.sizes["sample"] == K and ds.attrs["samples"] == K
    plan = plan_segments(recording["x"].values, 300.0, 60.0, 30.0)
    k = plan.n_segments - 1  # the second, whose seed is not the line's first
    serial = infer_segment(recording, SETTINGS, plan, k)["profile_samples"]
    n = serial.shape[1]
    np.testing.assert_array_equal(ds["segment_profile_samples"].values[k][:, :n], serial)


def test_the_draws_are_stitched_as_the_means(store):
    ds = open_line(store)
    line = line_profile(ds)
    drawn = line["inferred_profile_samples"]
    assert drawn.dims == ("sample", "x") and line.attrs["samples"] == K
    np.testing.assert_array_equal(np.isnan(drawn.values), np.broadcast_to(np.isnan(line["inferred_profile"].values),
                                                                          drawn.shape))
    # where one segment alone is kept (past the blend), each draw's deviation from the mean is the segment's own
    first, keep_first, keep_last = (ds[v].values for v in ("segment_first_scan", "keep_first_scan",
                                                           "keep_last_scan"))
    x = ds["x"].values
    blend = 60.0 / 3
    for k in range(ds.sizes["segment"]):
        a = int(np.searchsorted(x, x[keep_first[k]] + blend)) if k else int(keep_first[k])
        b = int(keep_last[k])
        rows = ds["segment_profile_samples"].values[k][:, a - first[k]:b - first[k] + 1]
        mean = ds["segment_profile"].values[k][a - first[k]:b - first[k] + 1]
        stitched = drawn.values[:, a:b + 1] - line["inferred_profile"].values[a:b + 1]
        finite = np.isfinite(stitched[0])
        np.testing.assert_allclose(stitched[:, finite], (rows - mean)[:, finite], rtol=1e-12, atol=1e-15)


def test_a_line_without_draws_keeps_its_layout_and_fingerprint(recording):
    assert line_schema(0) is LINE
    assert "samples" not in LineSettings(segment_length=300.0, settling=30.0).to_attrs()
    assert SETTINGS.to_attrs()["samples"] == K


def test_a_line_with_drawn_models_says_how_many_draws_share_each(recording):
    """Draws under drawn vehicles and tracks depend on how they are grouped: its fingerprint holds it, one under the
    believed model's does not (and keeps its fingerprint)."""
    assert "draws_per_property_draw" not in SETTINGS.to_attrs()
    drawn = LineSettings(segment_length=300.0, settling=30.0, samples=K, seed=3, property_uncertainty=0.05)
    assert drawn.to_attrs()["draws_per_property_draw"] == DRAWS_PER_MODEL
    assert line_fingerprint(recording, drawn) != line_fingerprint(
        recording, LineSettings(segment_length=300.0, settling=30.0, samples=K, seed=3))


@pytest.mark.parametrize("kwargs, message", [(dict(samples=-1), "samples must be an integer >= 0"),
                                             (dict(samples=2.0), "samples must be an integer >= 0"),
                                             (dict(property_uncertainty=0.05), "give samples > 0"),
                                             (dict(samples=2, property_uncertainty=2.0), "property_uncertainty")])
def test_bad_draw_settings_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        LineSettings(**kwargs)


def test_the_survey_of_a_line_with_draws(store):
    segments = survey_segments(line_profile(store), risk=0.5)
    for name in ("P_alert", "P_intervention", "D1_std_lo", "D1_std_hi", "en_13848_6_class", "at_risk"):
        assert name in segments
    lo, hi, estimate = (segments[n].values for n in ("D1_std_lo", "D1_std_hi", "D1_std"))
    assert np.all(lo <= hi) and np.all(lo > 0)
    # four draws of 150 km/h FRA class 4: the estimate is a draw of the same posterior, within a few widths
    assert np.all(np.abs(estimate - 0.5 * (lo + hi)) < 3 * (hi - lo) + 0.1e-3)


def test_railmc_report_flags_the_segments_at_risk(store, tmp_path, capsys):
    """railmc report LINE.zarr --risk P: segments.csv's at_risk is the survey's at that risk; a bad P is refused in one
    line before anything is written."""
    import pandas as pd

    from railmc.cli import main

    out = tmp_path / "report"
    assert main(["report", str(store), "--out", str(out), "--risk", "0.5"]) == 0
    table = pd.read_csv(out / "segments.csv")
    expected = survey_segments(line_profile(store), risk=0.5)
    assert list(table["at_risk"]) == [bool(v) for v in expected["at_risk"].values]
    assert list(table["risk_class"].fillna("")) == [str(v) for v in expected["risk_class"].values]
    capsys.readouterr()
    assert main(["report", str(store), "--out", str(tmp_path / "bad"), "--risk", "2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["railmc report: error: --risk must be a probability 0 < risk <= 1, got 2.0"]
    assert not (tmp_path / "bad").exists()
