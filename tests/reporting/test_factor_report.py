"""The report of a study with factors or a profile per case: its tables against the store, texts, figures, refusals."""
import itertools

import numpy as np
import pandas as pd
import pytest
from cli_errors import one_line_error
from report_helpers import write_placeholder_figures

from railmc import run_study
from railmc.cli import main
from railmc.reporting import figures as F
from railmc.reporting.factor_figures import factor_figures
from railmc.reporting.factor_sections import factor_text
from railmc.reporting.factor_tables import factor_cases
from railmc.reporting.factors import factor_report
from railmc.reporting.report import write_report
from railmc.studies.spec import study_from_dict
from railmc.studies.store import converged_counts, open_results

BASE = {"seed": 9, "profile": {"length": 8.0, "seed": 3}, "properties": ["kpw", "ks"]}
NOISE, SPEED = [0.01, 0.1], [100.0, 150.0]
# double integration needs a section of 50 m: on 8 m it fails on every case (NaN values and a method_error)
CROSSED = {**BASE, "name": "crossed", "levels": {"0.0": 1, "0.1": 2},
           "factors": {"noise": NOISE, "speed_kmh": SPEED, "method": ["least_squares", "double_integration"]}}
ZIPPED = {**BASE, "name": "zipped", "profile": {**BASE["profile"], "vary": True}, "levels": {"0.0": 1, "0.1": 1},
          "factors": {"noise": NOISE, "speed_kmh": SPEED, "zip": [["noise", "speed_kmh"]]}}
VARIED = {**BASE, "name": "varied", "profile": {**BASE["profile"], "vary": True}, "levels": {"0.0": 1, "0.1": 1}}
METHODS = ["least_squares", "double_integration"]


def make_store(tmp_path_factory, client, spec):
    path = tmp_path_factory.mktemp(spec["name"]) / f"{spec['name']}.zarr"
    run_study(study_from_dict(spec), client, out=path)
    return path


def placeholder_report(store, out, **kw):
    """The report with placeholder figures (a module fixture cannot take the function-scoped fixture)."""
    with pytest.MonkeyPatch.context() as mp:
        write_placeholder_figures(mp)
        return write_report(store, out, **kw)


@pytest.fixture(scope="module")
def crossed_store(tmp_path_factory, dask_client):
    return make_store(tmp_path_factory, dask_client, CROSSED)


@pytest.fixture(scope="module")
def crossed_report(crossed_store):
    return placeholder_report(crossed_store, crossed_store.parent / "report").parent


@pytest.fixture(scope="module")
def zipped_store(tmp_path_factory, dask_client):
    return make_store(tmp_path_factory, dask_client, ZIPPED)


def store_values(path):
    """The store's variables the oracles read, in memory (selecting from the few is fast)."""
    names = ["status", "method_error", "rms_error", "D1_error_std", "ssd_error", "coverage", "converged"]
    return open_results(path)[names].compute()


def ok_values(ds, variable, method, **where):
    """The finite values of a variable over the ok cases on which ``method`` has a result, at ``where`` (pooled)."""
    at = ds.sel({"method": method, **where})
    status = at["status"]
    values = at[variable].transpose(*status.dims).values.astype(float)
    errors = np.vectorize(str)(at["method_error"].transpose(*status.dims).values)
    has = (status.values.astype(str) == "ok") & (errors == "")
    return values[has & np.isfinite(values)], int(has.sum())


def expected_row(ds, method, **where):
    rms, ok = ok_values(ds, "rms_error", method, **where)
    converged, _ = ok_values(ds, "converged", method, **where)

    def median(name):
        v, _ = ok_values(ds, name, method, **where)
        return np.median(v) if v.size else np.nan

    return {"ok": ok, "rms_error_median": np.median(rms) if rms.size else np.nan,
            "rms_error_mean": rms.mean() if rms.size else np.nan,
            "rms_error_iqr": np.subtract(*np.percentile(rms, [75, 25])) if rms.size else np.nan,
            "D1_error_std_median": median("D1_error_std"), "ssd_error_median": median("ssd_error"),
            "coverage_median": median("coverage"), "stopped_short": int((converged == 0).sum())}


def check_rows(table, ds, keys):
    for _, row in table.iterrows():
        where = {k: row[k] for k in keys}
        expected = expected_row(ds, row["method"], uncertainty=row["uncertainty"], **where)
        for column, value in expected.items():
            np.testing.assert_allclose(row[column], value, rtol=1e-12, equal_nan=True, err_msg=f"{column} {where}")


def test_factors_csv_is_every_cell_level_and_method_as_the_store_holds_them(crossed_report, crossed_store):
    ds = store_values(crossed_store)
    table = pd.read_csv(crossed_report / "factors.csv")
    assert list(table.columns[:4]) == ["noise", "speed_kmh", "uncertainty", "method"]
    expected_keys = set(itertools.product(NOISE, SPEED, [0.0, 0.1], METHODS))
    assert set(map(tuple, table[["noise", "speed_kmh", "uncertainty", "method"]].to_numpy().tolist())) == expected_keys
    assert len(table) == len(expected_keys)
    check_rows(table, ds, ["noise", "speed_kmh"])
    one = table[(table["noise"] == 0.1) & (table["speed_kmh"] == 150.0) & (table["uncertainty"] == 0.1)
                & (table["method"] == "least_squares")].iloc[0]
    assert one["tests"] == 2 and one["ok"] == 2 and one["rms_error_median"] > 0


def test_a_table_per_factor_pools_the_other_factors(crossed_report, crossed_store):
    ds = store_values(crossed_store)
    for name, values in (("noise", NOISE), ("speed_kmh", SPEED)):
        table = pd.read_csv(crossed_report / f"factor_{name}.csv")
        assert sorted(set(table[name])) == values
        assert len(table) == len(values) * 2 * len(METHODS)
        assert set(table["tests"]) == {2, 4}  # a level's cases over the other factor's two values
        check_rows(table, ds, [name])


def test_the_methods_side_by_side_and_a_second_method_that_failed(crossed_report, crossed_store):
    ds = store_values(crossed_store)
    ok = ds["status"].values.astype(str) == "ok"
    errors = np.vectorize(str)(ds["method_error"].sel({"method": "double_integration"}).values)
    assert (errors[ok] != "").all() and np.isnan(ds["rms_error"].sel({"method": "double_integration"}).values).all()
    side = pd.read_csv(crossed_report / "methods_side_by_side.csv")
    assert list(side.columns) == ["noise", "speed_kmh", "uncertainty", *METHODS, "lowest"]
    assert len(side) == 8 and (side["lowest"] == "least_squares").all() and side["double_integration"].isna().all()
    for _, row in side.iterrows():
        rms, _ = ok_values(ds, "rms_error", "least_squares", noise=row["noise"], speed_kmh=row["speed_kmh"],
                           uncertainty=row["uncertainty"])
        assert row["least_squares"] == pytest.approx(np.median(rms), rel=1e-12)
    table = pd.read_csv(crossed_report / "factors.csv")
    failed = table[table["method"] == "double_integration"]
    assert (failed["ok"] == 0).all() and (failed["method_failed"] == failed["tests"]).all()
    assert failed["rms_error_median"].isna().all()
    md = (crossed_report / "report.md").read_text(encoding="utf-8")
    assert f"double_integration on {int(ok.sum())} of the {int(ok.sum())} ok case(s)" in md
    assert "No ok result of double_integration at any value of noise." in md
    assert "least_squares has the lowest median RMS error at every value of speed_kmh and every level." in md


def test_the_report_names_the_factors_and_its_files(crossed_report):
    md = (crossed_report / "report.md").read_text(encoding="utf-8")
    html = (crossed_report / "report.html").read_text(encoding="utf-8")
    assert "- `noise`: 0.01, 0.1" in md and "- `speed_kmh`: 100, 150" in md
    assert "`method`: least_squares, double_integration" in md and "4 cells" in md
    for stem in ("rms_by_noise", "rms_by_speed_kmh", "rms_noise_speed_kmh"):
        assert f"]({stem}.png)" in md and f'<img src="{stem}.png"' in html and (crossed_report / f"{stem}.svg").exists()
    for name in ("factors", "factor_noise", "factor_speed_kmh", "methods_side_by_side"):
        assert f"[{name}.csv]({name}.csv)" in md
    assert "Study **crossed**" in md and "Machine of the results" in md and "Convergence" in md
    assert "Kruskal" not in md and (crossed_report / "timings.json").exists()


def test_text_names_the_method_of_the_lowest_median_at_each_value():
    rows = []
    medians = {(0.01, 0.0): (1.0, 2.0), (0.01, 0.1): (3.0, 4.0), (0.1, 0.0): (5.0, 2.5), (0.1, 0.1): (6.0, np.nan)}
    for (noise, level), (a, b) in medians.items():
        rows += [{"noise": noise, "uncertainty": level, "method": "a", "rms_error_median": a},
                 {"noise": noise, "uncertainty": level, "method": "b", "rms_error_median": b}]
    text = factor_text(pd.DataFrame(rows), ["noise"], ["a", "b"])
    assert "At noise 0.01 a has the lowest median RMS error at every level (1 mm at 0 %, 3 mm at 10 %)." in text
    assert "At noise 0.1 the lowest median RMS error is b's at 0 % (2.5 mm), a's at 10 % (6 mm)." in text
    assert "from 1 mm to 5 mm at 0 % (rising), from 3 mm to 6 mm at 10 % (rising)" in text
    same = pd.DataFrame([{**r, "rms_error_median": 1.0 if r["method"] == "b" else 9.0} for r in rows]
                        + [{**r, "method": "c", "rms_error_median": np.nan} for r in rows[::2]])
    text = factor_text(same, ["noise"], ["a", "b", "c"])
    assert text.startswith("b has the lowest median RMS error at every value of noise and every level. "
                           "No ok result of c at any value of noise. From noise 0.01 to noise 0.1")


def test_a_zip_group_and_a_profile_per_case(zipped_store, tmp_path, figures_not_drawn):
    out = write_report(zipped_store, tmp_path / "zip").parent
    assert not (out / "factor_speed_kmh.csv").exists() and not (out / "rms_noise_speed_kmh.png").exists()
    table = pd.read_csv(out / "factor_noise.csv")
    assert list(table.columns[:2]) == ["noise", "speed_kmh"]
    assert set(zip(table["noise"], table["speed_kmh"])) == set(zip(NOISE, SPEED))
    ds = store_values(zipped_store)
    assert "profile" in open_results(zipped_store) and "actual_profile" not in open_results(zipped_store)
    check_rows(table, ds, ["noise"])
    check_rows(pd.read_csv(out / "factors.csv"), ds, ["noise"])
    md = (out / "report.md").read_text(encoding="utf-8")
    assert "`noise` and `speed_kmh` together (a zip group, the store's dim `noise`): (0.01, 100), (0.1, 150)" in md
    assert "a profile of its own" in md and "a random FRA profile per case" in md
    assert "## Methods side by side" not in md  # one method


def test_a_profile_per_case_without_factors(tmp_path_factory, dask_client, tmp_path, figures_not_drawn):
    store = make_store(tmp_path_factory, dask_client, VARIED)
    out = write_report(store, tmp_path / "varied").parent
    assert (out / "rms_by_level.png").exists() and not list(out.glob("factor_*.csv"))
    ds = store_values(store)
    check_rows(pd.read_csv(out / "factors.csv"), ds, [])
    md = (out / "report.md").read_text(encoding="utf-8")
    assert "No factors: one cell" in md and "The median RMS error of the primary method, least_squares:" in md


def test_the_report_refuses_to_overwrite_and_writes_nothing_half(crossed_store, crossed_report, tmp_path,
                                                                  figures_not_drawn):
    before = (crossed_report / "report.md").read_bytes()
    with pytest.raises(FileExistsError, match="report.md"):
        write_report(crossed_store, crossed_report)
    assert (crossed_report / "report.md").read_bytes() == before
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "factors.csv").write_text("mine", encoding="utf-8")
    with pytest.raises(FileExistsError, match="factors.csv"):
        write_report(crossed_store, mine)
    assert [p.name for p in mine.iterdir()] == ["factors.csv"] and (mine / "factors.csv").read_text() == "mine"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    write_report(crossed_store, mine, overwrite=True)
    assert (mine / "factors.csv").read_text() != "mine" and (mine / "report.md").exists()
    with pytest.raises(ValueError, match="sensitivity= is for the store of a study without factors"):
        write_report(crossed_store, tmp_path / "sens", sensitivity=crossed_store)
    assert not (tmp_path / "sens").exists()


def test_the_command_refuses_a_twin_for_a_factored_store(crossed_store, tmp_path, capsys):
    assert main(["report", str(crossed_store), "--out", str(tmp_path / "r"), "--roundoff", str(crossed_store)]) == 2
    one_line_error(capsys, r"^railmc report: error: --roundoff is for the store of a study without factors")
    assert not (tmp_path / "r").exists()


def test_failed_cases_are_counted_and_listed_per_cell(tmp_path_factory, dask_client, failing_spec, tmp_path,
                                                     figures_not_drawn):
    spec = {**failing_spec, "name": "failing_factors", "factors": {"noise": NOISE}}
    store = make_store(tmp_path_factory, dask_client, spec)
    ds = open_results(store).compute()
    status = ds["status"].values.astype(str)
    assert (status == "failed").any() and (status == "ok").any()
    out = write_report(store, tmp_path / "failing").parent
    table = pd.read_csv(out / "factors.csv")
    for _, row in table.iterrows():
        at = ds["status"].sel(noise=row["noise"], uncertainty=row["uncertainty"]).values.astype(str)
        assert row["failed"] == (at == "failed").sum() and row["tests"] == (at != "unused").sum()
    check_rows(table, store_values(store), ["noise"])
    md = (out / "report.md").read_text(encoding="utf-8")
    assert f"{int((status == 'failed').sum())} case(s) failed" in md
    k = np.argwhere(status == "failed")[0]
    error = str(ds["error"].values[tuple(k)]).splitlines()[0]
    assert f"| {NOISE[k[0]]:g} | {100 * ds['uncertainty'].values[k[1]]:g} % | {k[2]} |" in md and error[:30] in md


def test_a_plain_store_is_not_a_factor_report(tiny_store):
    assert factor_report(tiny_store) is None


def test_stopped_short_counts_each_method_where_its_cases_are(crossed_store, tmp_path, figures_not_drawn):
    ds = open_results(crossed_store).compute()
    # a case at noise index 1: the factor dims before dim method must not be read as the method
    ds["converged"].loc[{"noise": 0.1, "speed_kmh": 150.0, "method": "least_squares", "uncertainty": 0.1,
                         "test": 1}] = 0.0
    counts = converged_counts(ds)
    for method in METHODS:
        converged, has = ok_values(ds, "converged", method)
        assert counts[method] == {"converged": int((converged == 1).sum()),
                                  "stopped_short": int((converged == 0).sum()), "unknown": has - converged.size}
    assert counts["least_squares"]["stopped_short"] >= 1
    out = write_report(ds, tmp_path / "capped").parent
    table = pd.read_csv(out / "factors.csv")
    row = table[(table["noise"] == 0.1) & (table["speed_kmh"] == 150.0) & (table["uncertainty"] == 0.1)
                & (table["method"] == "least_squares")].iloc[0]
    assert row["stopped_short"] == expected_row(ds, "least_squares", noise=0.1, speed_kmh=150.0,
                                                uncertainty=0.1)["stopped_short"] >= 1
    short = counts["least_squares"]["stopped_short"]
    assert f"least_squares on {short} of its 12 case(s)" in (out / "report.md").read_text(encoding="utf-8")


def test_the_figures_facet_the_factors_and_draw_the_same_bytes(crossed_store, tmp_path):
    ds = store_values(crossed_store)
    figures = factor_figures(ds)
    assert list(figures) == ["rms_by_noise", "rms_by_speed_kmh", "rms_noise_speed_kmh"]
    by_noise = [ax for ax in figures["rms_by_noise"].axes if ax.get_title()]
    assert [ax.get_title() for ax in by_noise] == ["uncertainty 0 %", "uncertainty 10 %"]
    for ax, level in zip(by_noise, (0.0, 0.1)):
        assert [t.get_text() for t in ax.get_xticklabels()] == ["0.01", "0.1"] and ax.get_xlabel() == "noise"
        drawn = np.concatenate([np.asarray(line.get_ydata(), dtype=float) for line in ax.lines])
        for noise in NOISE:  # the point of each median is drawn
            rms, _ = ok_values(ds, "rms_error", "least_squares", noise=noise, uncertainty=level)
            assert np.isclose(drawn, np.median(rms), rtol=1e-9).any()
    crossed = [ax for ax in figures["rms_noise_speed_kmh"].axes if ax.get_title()]
    assert [ax.get_title() for ax in crossed] == [f"noise {n:g}; speed_kmh {s:g}" for n in NOISE for s in SPEED]
    assert all(ax.get_ylabel() for ax in crossed[::2]) and figures["rms_by_noise"].axes[0].get_ylabel()
    first = F.save_figure(figures["rms_noise_speed_kmh"], tmp_path, "a")
    again = F.save_figure(factor_figures(ds, factor_cases(ds))["rms_noise_speed_kmh"], tmp_path, "b")
    for one, two in zip(first, again):
        assert one.read_bytes() == two.read_bytes()


def test_many_cells_draw_the_tests_needed_instead_of_a_panel_each(crossed_store, tmp_path, monkeypatch,
                                                                   figures_not_drawn):
    from railmc.reporting import factors as RF

    monkeypatch.setattr(RF, "MAX_CONVERGENCE_PANELS", 1)
    out = write_report(crossed_store, tmp_path / "many").parent
    md = (out / "report.md").read_text(encoding="utf-8")
    assert "](tests_needed.png)" in md and "](convergence.png)" not in md and (out / "tests_needed.svg").exists()
    assert "the figure above gives the tests each needs instead" in md
