"""The report's convergence of the Monte Carlo estimates on made-up results: table, figure and section.

Made-up Datasets hold what the section reads (``status`` and the metrics), with a factor
dim before ``method`` as the stores to come will have; nothing here runs a study.
"""
import numpy as np
import pandas as pd
import xarray as xr

from railmc.reporting import convergence as RC
from railmc.reporting.document import render_html, render_markdown


def made_up(noises=(0.01, 0.03), methods=("least_squares", "ce"), levels=(0.0, 0.05, 0.1), tests=12, seed=0):
    """Lognormal metrics over (noise, method, uncertainty, test); the last level of the first noise has no ok case."""
    rng = np.random.default_rng(seed)
    shape = (len(noises), len(methods), len(levels), tests)
    rms = rng.lognormal(0, 0.15, shape) * np.array([1.0, 3.0])[None, :len(methods), None, None]
    status = np.full((len(noises), len(levels), tests), "ok", dtype="<U8")
    status[0, -1] = "failed"
    status[:, 0, 10:] = "unused"
    dims = ("noise", "method", "uncertainty", "test")
    return xr.Dataset({"rms_error": (dims, rms, {"units": "mm"}), "ssd_error": (dims, rms**2, {"units": "mm2 m-1"}),
                       "status": (("noise", "uncertainty", "test"), status)},
                      coords={"noise": list(noises), "method": list(methods), "uncertainty": list(levels),
                              "test": np.arange(tests)})


def test_table_has_a_row_per_metric_and_cell_factors_first():
    ds = made_up()
    results = RC.convergence_results(ds)
    assert list(results) == ["rms_error", "ssd_error"]  # the default metrics the Dataset holds
    table = RC.convergence_table(results)
    assert list(table.columns[:5]) == ["metric", "units", "noise", "uncertainty", "method"]
    assert len(table) == 2 * 2 * 3 * 2
    rows = table[(table["metric"] == "rms_error") & (table["noise"] == 0.03) & (table["uncertainty"] == 0.0)]
    assert list(rows["method"]) == ["least_squares", "ce"] and (rows["tests"] == 10).all()
    ok = ds["rms_error"].sel(noise=0.03, uncertainty=0.0).values[:, :10]
    np.testing.assert_allclose(rows["value"], ok.mean(axis=1), rtol=1e-12)
    none = table[(table["noise"] == 0.01) & (table["uncertainty"] == 0.1)]
    assert (none["cases"] == 0).all() and none["tests_needed"].isna().all() and not none["met"].any()
    assert table["tests_needed"].dtype == pd.Int64Dtype()


def test_the_target_is_the_half_width_the_run_was_told():
    from railmc.studies.convergence import tests_needed_from

    ds = made_up()
    assert RC.convergence_results(ds)["rms_error"][1].attrs["half_width"] == 0.1  # no run target: the default
    ds.attrs["until_half_width"] = 0.2
    running, needed = RC.convergence_results(ds)["rms_error"]
    assert needed.attrs["half_width"] == 0.2
    # the same verdicts as asked for directly at +-20 %, which differ from those at +-10 %
    direct = tests_needed_from(running, 0.2)
    np.testing.assert_array_equal(needed["met"].values, direct["met"].values)
    assert not np.array_equal(needed["tests_needed"].values, tests_needed_from(running, 0.1)["tests_needed"].values)
    table = RC.convergence_table(RC.convergence_results(ds))
    assert (table["target"] == 0.2).all()


def test_figure_has_a_panel_per_level_and_factor_and_a_line_per_method():
    ds = made_up()
    running, needed = RC.convergence_results(ds)["rms_error"]
    fig = RC.fig_convergence(running, needed, study_name="made-up")
    panels = [ax for ax in fig.axes if ax.get_title(loc="left")]
    assert len(panels) == 2 * 3  # the noises times the levels
    assert [ax.get_title(loc="left") for ax in panels[:2]] == ["a) noise = 0.01, 0 % uncertainty",
                                                              "b) noise = 0.01, 5 % uncertainty"]
    assert len(fig.axes) == 2 * len(panels)  # each with its half-width below
    first = panels[0]
    assert [line.get_label() for line in first.get_lines()] == ["least_squares", "ce"]
    np.testing.assert_allclose(first.get_lines()[1].get_ydata(), running["statistic"].isel(noise=0, uncertainty=0,
                                                                                           method=1))
    for ax in fig.axes:
        assert ax.get_xlabel() == "Number of ok tests n" and ax.get_ylabel()
    empty = panels[2]  # noise 0.01 at 10 %: no ok case
    assert not empty.get_lines() and any(t.get_text() == "no ok case" for t in empty.texts)
    assert "study made-up" in fig.get_suptitle()


def test_tests_needed_figure_has_a_point_per_cell_filled_where_met():
    table = RC.convergence_table(RC.convergence_results(made_up()))
    fig = RC.fig_tests_needed(table, study_name="made-up")
    assert [ax.get_title(loc="left") for ax in fig.axes] == ["RMS error", "SSD error"]
    for ax, metric in zip(fig.axes, ("rms_error", "ssd_error")):
        rows = table[(table["metric"] == metric) & table["tests_needed"].notna()]
        filled = hollow = 0
        drawn = []
        for points in ax.collections:
            offsets = points.get_offsets()
            if not len(offsets):
                continue
            drawn.extend(np.asarray(offsets)[:, 1])
            if len(points.get_facecolors()) and points.get_facecolors()[0][3] > 0:
                filled += len(offsets)
            else:
                hollow += len(offsets)
        assert filled == int(rows["met"].sum()) and hollow == int((~rows["met"]).sum())
        np.testing.assert_allclose(sorted(drawn), sorted(rows["tests_needed"].astype(float)))
        assert ax.get_yscale() == "log"
    assert "±10 %" in fig.get_suptitle()


def test_section_names_the_estimates_and_the_worst_cell():
    ds = made_up()
    results = RC.convergence_results(ds)
    table = RC.convergence_table(results)
    blocks = RC.convergence_section(results, table)
    assert blocks[0] == ("h2", "Convergence of the Monte Carlo estimates")
    md = render_markdown(blocks)
    assert "not of a solver" in md and "[convergence.csv](convergence.csv)" in md and "(convergence.png)" in md
    assert render_html(blocks, "t").count("<tr>") == 1 + 2 * 3 * 2  # the primary metric's rows
    # lognormal errors of log-std 0.15 need about (1.645 * 0.15 / 0.1)^2 = 6 tests, their squares 24:
    # the RMS errors meet the target everywhere, the SSDs nowhere
    rms = table[(table["metric"] == "rms_error") & (table["tests"] > 0)]
    assert rms["met"].all()
    most = rms["tests_needed"].max()
    assert any(f"The RMS error meets the target in all {len(rms)} cells, from {int(most)} tests at most "
               f"({row['noise']:g}, {100 * row['uncertainty']:g} %, {row['method']})" in md
               for _, row in rms[rms["tests_needed"] == most].iterrows())
    ssd = table[(table["metric"] == "ssd_error") & (table["tests"] > 0)]
    assert not ssd["met"].all() and ssd["estimated"].any()
    short = ssd[~ssd["met"]]
    most = short["tests_needed"].max()
    assert any(f"The SSD error meets the target in {int(ssd['met'].sum())} of {len(ssd)} cells; the most tests "
               f"needed are about {int(most)} (an estimate; {row['noise']:g}, {100 * row['uncertainty']:g} %, "
               f"{row['method']})" in md for _, row in short[short["tests_needed"] == most].iterrows())
    for _, row in rms.iterrows():  # the primary metric's table
        assert f"| {row['tests']} | {row['value']:.4g} | {row['ci_low']:.4g} to {row['ci_high']:.4g} |" in md
    # a store without any of the metrics: said, not failed
    assert "holds none of the metrics" in render_markdown(RC.convergence_section({}, pd.DataFrame()))


def test_one_method_as_a_scalar_coordinate():
    ds = made_up(methods=("least_squares",)).isel(method=0)  # as the report's primary-method Dataset holds it
    table = RC.convergence_table(RC.convergence_results(ds))
    assert set(table["method"]) == {"least_squares"} and len(table) == 2 * 2 * 3
