"""The report's methods section: several methods on the same cases, one estimating a property."""
import json

import numpy as np
import pandas as pd
import pytest
from report_helpers import write_placeholder_figures

from railmc.reporting import report as R
from railmc.reporting.methods import estimation_table, methods_table
from railmc.reporting.results import as_results
from railmc.studies.runner import run_study
from railmc.studies.spec import study_from_dict

SPEC = {"name": "trio", "seed": 9, "profile": {"length": 16.0, "seed": 2}, "properties": ["kpw", "ksb"],
        "levels": {"0.0": 1, "0.1": 2}, "method": ["least_squares", "double_integration", "ls_ksb"],
        "methods": {"ls_ksb": {"method": "least_squares", "estimate": ["ksb"]}}}


@pytest.fixture(scope="module")
def trio(tmp_path_factory, dask_client):
    root = tmp_path_factory.mktemp("trio")
    store = root / "trio.zarr"
    run_study(study_from_dict(SPEC), dask_client, out=store)
    with pytest.MonkeyPatch.context() as patch:  # its text and tables are read, not its figures
        write_placeholder_figures(patch)
        return store, R.write_report(store, root / "report")


def test_methods_table_summarises_each_method_from_the_store(trio):
    store, _ = trio
    ds = as_results(store, all_methods=True).compute()
    table = methods_table(ds)
    assert list(table["method"]) == ["least_squares", "double_integration", "ls_ksb"] * 2
    assert list(table["uncertainty"]) == ["0 %"] * 3 + ["10 %"] * 3
    for (level, label), row in table.set_index(["uncertainty", "method"]).iterrows():
        i = ["0 %", "10 %"].index(level)
        ok = ds["status"].isel(uncertainty=i).values == "ok"
        rms = ds["rms_error"].sel({"method": label}).isel(uncertainty=i).values[ok]
        assert row["RMS error (mm)"] == pytest.approx(np.median(rms))
        assert row["worst RMS (mm)"] == pytest.approx(np.max(rms))
    di = table[table["method"] == "double_integration"]
    assert di["95 % band coverage"].isna().all()  # no posterior band
    ls = table[table["method"] == "least_squares"]
    assert ((ls["95 % band coverage"] > 0) & (ls["95 % band coverage"] <= 1)).all()
    assert "wall time (s)" not in table  # run-dependent: timings.json


def test_estimation_table_against_the_truth(trio):
    store, _ = trio
    ds = as_results(store, all_methods=True).compute()
    table = estimation_table(ds)
    assert set(table["method"]) == {"ls_ksb"} and set(table["property"]) == {"ksb"}
    zero = table[table["uncertainty"] == "0 %"].iloc[0]
    assert zero["drawn error (%)"] == 0 and zero["estimated error (%)"] == 0  # nothing moves at 0 %
    ten = table[table["uncertainty"] == "10 %"].iloc[0]
    ok = ds["status"].isel(uncertainty=1).values == "ok"
    values = ds["estimated_property_value"].sel({"method": "ls_ksb", "property": "ksb"}).isel(uncertainty=1).values[ok]
    true = float(ds["nominal"].sel(property="ksb"))
    assert ten["estimated error (%)"] == pytest.approx(100 * np.median(np.abs(values / true - 1)))
    assert ten["cases"] == 2


def test_report_has_the_methods_section_and_its_tables(trio):
    store, report = trio
    out = report.parent
    md = report.read_text()
    assert "## Methods side by side" in md and "### Properties estimated with the profile" in md
    assert "](method_errors.png)" in md
    assert "Primary method (the figures and tables below, unless they say otherwise): `least_squares`" in md
    csv = pd.read_csv(out / "methods.csv")
    assert len(csv) == 6 and "D1 error SD (mm)" in csv
    assert len(pd.read_csv(out / "estimation.csv")) == 2
    # the convergence of the estimates: a row per metric, level and method, each method's own ok values
    conv = pd.read_csv(out / "convergence.csv")
    assert len(conv) == 3 * 2 * 3 and list(conv["method"][:3]) == SPEC["method"]
    ds = as_results(store, all_methods=True).compute()
    for _, row in conv[conv["metric"] == "rms_error"].iterrows():
        i = [0.0, 0.1].index(row["uncertainty"])
        ok = ds["status"].isel(uncertainty=i).values == "ok"
        values = ds["rms_error"].sel({"method": row["method"]}).isel(uncertainty=i).values[ok]
        assert row["tests"] == values.size and row["value"] == pytest.approx(values.mean(), rel=1e-12)
    assert "## Convergence of the Monte Carlo estimates" in md and "](convergence.png)" in md
    timings = json.loads((out / "timings.json").read_text())
    assert {(t["method"], t["level"]) for t in timings["methods"]} == {
        (m, lv) for m in SPEC["method"] for lv in (0.0, 0.1)}
    assert all(t["inference_wall_time_median_s"] > 0 for t in timings["methods"])
