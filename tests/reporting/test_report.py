"""The report: figures with labelled axes, PNG/SVG/CSV/Markdown/HTML files, failures reported, bad input refused."""
import json
import math
import shutil

import numpy as np
import pandas as pd
import pytest
import xarray as xr
from matplotlib.figure import Figure

from railmc import StoreError
from railmc.inference import PROPERTY_OWNER
from railmc.reporting import convergence as C
from railmc.reporting import figures as F
from railmc.reporting import report as R
from railmc.reporting import sensitivity_figures as SF
from railmc.reporting.results import as_results  # a store, its primary method selected

TABLES = ("ssd_statistics", "error_statistics", "error_by_level", "kruskal_wallis", "property_correlations",
          "band_errors", "failed_cases", "cases", "convergence")


def sensitivity_dataset(selected, sobol_ssd=True):
    """A sensitivity Dataset as railmc.sensitivity writes it, with made-up numbers."""
    names = list(PROPERTY_OWNER)
    rng = np.random.default_rng(0)
    diff = rng.uniform(0, 0.3, (len(names), 2))
    rank = np.empty(len(names), dtype=int)
    rank[np.argsort(-diff.mean(axis=1))] = np.arange(1, len(names) + 1)
    data = {"oat_rms_difference": (("property", "direction"), diff),
            "oat_elasticity": ("property", rng.normal(0, 1, len(names))),
            "oat_rank": ("property", rank)}
    for prefix in ("sobol", "sobol_ssd") if sobol_ssd else ("sobol",):
        s1 = rng.uniform(0, 0.4, len(selected))
        data[f"{prefix}_S1"] = ("sobol_property", s1)
        data[f"{prefix}_ST"] = ("sobol_property", s1 + rng.uniform(0, 0.2, len(selected)))
        data[f"{prefix}_S1_conf"] = ("sobol_property", rng.uniform(0, 0.05, len(selected)))
        data[f"{prefix}_ST_conf"] = ("sobol_property", rng.uniform(0, 0.05, len(selected)))
    return xr.Dataset(data, coords={"property": names, "direction": ["-", "+"], "sobol_property": list(selected),
                                    "owner": ("property", [PROPERTY_OWNER[n] for n in names])},
                      attrs={"step": 0.1, "uncertainty": 0.1, "n_samples": 64, "railmc_sensitivity_version": 2})


def assert_labelled(fig: Figure):
    axes = [ax for ax in fig.axes if ax.has_data()]
    assert axes, "a figure without data"
    for ax in axes:
        assert ax.get_xlabel().strip() and ax.get_ylabel().strip(), (ax.get_title(), ax.get_xlabel(), ax.get_ylabel())
        has_title = ax.get_title().strip() or ax.get_title(loc="left").strip() or fig.get_suptitle().strip()
        assert has_title


def no_leftovers(directory):
    return not [p for p in directory.iterdir() if p.name.startswith(".")]


@pytest.fixture(scope="module")
def small_report(small_store, tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "small"
    sens = sensitivity_dataset(as_results(small_store)["property"].values.tolist())
    return R.write_report(small_store, out, sensitivity=sens)


def test_report_files(small_report):
    out = small_report.parent
    assert small_report == out / "report.md"
    stems = ["profiles", "ssd_by_level", "ssd_per_test_0pct", "properties_5pct", "properties_10pct",
             "band_errors", "sensitivity_oat", "sensitivity_sobol", "convergence"]
    md = small_report.read_text()
    html = (out / "report.html").read_text()
    for stem in stems:
        png, svg = out / f"{stem}.png", out / f"{stem}.svg"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", stem
        assert "<svg" in svg.read_text()[:2000], stem
        assert f"]({stem}.png)" in md and f'<img src="{stem}.png"' in html
    for name in TABLES + ("sensitivity_oat", "sensitivity_sobol"):
        assert (out / f"{name}.csv").stat().st_size > 0, name
    assert "study small" in md and "Kruskal-Wallis" in md and "| 10 % |" in md
    assert "<table>" in html and "</html>" in html
    assert "Failed cases" not in md
    assert no_leftovers(out.parent)
    timings = json.loads((out / "timings.json").read_text())
    assert [entry["level"] for entry in timings["levels"]] == pytest.approx([0.0, 0.05, 0.10])
    header = (out / "cases.csv").read_text().splitlines()[0].split(",")
    assert "wall_time" not in header and "finished_at" not in header and "ssd_error" in header


def test_figures_have_labelled_axes(small_store):
    ds = as_results(small_store)
    sens = sensitivity_dataset(ds["property"].values.tolist())
    figures = R.report_figures(ds, sens)
    assert {"profiles", "ssd_by_level", "band_errors", "sensitivity_oat", "sensitivity_sobol"} <= set(figures)
    for name, fig in figures.items():
        assert isinstance(fig, Figure), name
        assert_labelled(fig)
    fig = F.fig_profiles(ds)
    assert len([ax for ax in fig.axes if ax.has_data()]) == 3
    assert len(fig.axes[0].get_lines()) == 1 + 4  # the actual and four inferred profiles
    fig = F.fig_properties(ds, 0.05)
    assert len(fig.axes) == ds.sizes["property"] + 1
    # descriptions from the parameter fields, units from the store's units coordinate
    k = list(ds["property"].values).index("kpw")
    assert "primary stiffness per axle" in fig.axes[k].get_title(loc="left")
    assert fig.axes[k].get_ylabel() == "kpw (MN/m)"
    sobol = SF.fig_sobol(sensitivity_dataset(["kpw", "cs"], sobol_ssd=False))
    assert len(sobol.axes) == 1
    assert_labelled(sobol)
    with pytest.raises(ValueError, match="level"):
        F.fig_ssd_per_test(ds, level=0.5)


def test_failed_cases_are_reported(failing_store, tmp_path, figures_not_drawn):
    path = R.write_report(failing_store, tmp_path / "out")
    md = path.read_text()
    ds = as_results(failing_store)
    messages = [str(m) for m, s in zip(ds["error"].values.ravel(), ds["status"].values.astype(str).ravel())
                if s == "failed"]
    assert len(messages) == 2
    assert "## Failed cases" in md
    for message in messages:
        assert message in md
    assert (tmp_path / "out" / "failed_cases.csv").read_text().count("lead_in") == 2
    assert (tmp_path / "out" / "properties_10pct.png").exists()


def test_level_without_ok_case(failing_store, tmp_path, figures_not_drawn):
    ds = as_results(failing_store).compute()
    ds["status"].values[0, 0] = "failed"  # 0 %: its one case failed
    error = np.asarray(ds["error"].values).astype(object)
    error[0, 0] = "RuntimeError: an invented failure"
    ds["error"] = (("uncertainty", "test"), error)
    path = R.write_report(ds, tmp_path / "one")
    assert "an invented failure" in path.read_text()
    assert (tmp_path / "one" / "ssd_per_test_0pct.svg").exists()
    for fig in (F.fig_profiles(ds), F.fig_band_errors(ds), F.fig_ssd_by_level(ds), F.fig_ssd_per_test(ds, 0.0),
                C.fig_convergence(*C.convergence_results(ds)["rms_error"])):
        assert_labelled(fig)
    ds["status"].values[1] = np.where(ds["status"].values[1] == "ok", "failed", ds["status"].values[1])
    path = R.write_report(ds, tmp_path / "none")  # no ok case at all
    assert "n/a" in path.read_text()


def test_sibling_sensitivity_store(failing_store, tmp_path, figures_not_drawn):
    store = tmp_path / "failing.zarr"
    shutil.copytree(failing_store, store)
    sens = sensitivity_dataset(["Lv", "kpw"])
    sens.to_zarr(tmp_path / "failing_sensitivity.zarr", consolidated=False, zarr_format=2)
    path = R.write_report(store, tmp_path / "report")
    assert (tmp_path / "report" / "sensitivity_oat.png").exists()
    assert (tmp_path / "report" / "sensitivity_sobol.svg").exists()
    assert "sensitivity_oat.png" in path.read_text()
    # written again into the same directory: refused by default, replaced with overwrite, nothing left over
    with pytest.raises(FileExistsError, match="report.md"):
        R.write_report(store, tmp_path / "report")
    R.write_report(store, tmp_path / "report", overwrite=True)
    assert no_leftovers(tmp_path)


def test_failure_leaves_nothing(failing_store, tmp_path, monkeypatch):
    def broken(*args, **kwargs):
        raise RuntimeError("figure failed")

    monkeypatch.setattr(F, "fig_band_errors", broken)
    with pytest.raises(RuntimeError, match="figure failed"):
        R.write_report(failing_store, tmp_path / "out")
    assert not (tmp_path / "out").exists()
    assert no_leftovers(tmp_path)


def test_bad_input_is_refused(tmp_path, failing_store):
    (tmp_path / "plain").mkdir()
    (tmp_path / "plain" / "data.csv").write_text("1,2\n")
    with pytest.raises(StoreError):
        R.write_report(tmp_path / "plain", tmp_path / "out")
    with pytest.raises(StoreError):
        R.write_report(tmp_path / "absent.zarr", tmp_path / "out")
    copy = tmp_path / "old.zarr"
    shutil.copytree(failing_store, copy)
    attrs = json.loads((copy / ".zattrs").read_text())
    attrs["railmc_store_version"] = attrs["railmc_store_version"] + 1
    (copy / ".zattrs").write_text(json.dumps(attrs))
    with pytest.raises(StoreError, match="version"):
        R.write_report(copy, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_out_dir_that_is_a_file_is_refused(failing_store, tmp_path):
    target = tmp_path / "report"
    target.write_bytes(b"not a directory\n")
    with pytest.raises(FileExistsError, match="exists and is not a directory") as info:
        R.write_report(failing_store, target)
    assert str(target) in str(info.value)
    assert target.read_bytes() == b"not a directory\n"
    assert no_leftovers(tmp_path)


def md_row(*cells):
    return "| " + " | ".join(cells) + " |"


def test_kruskal_wallis_caveat_and_level_table(small_report, small_store):
    md = small_report.read_text()
    ds = as_results(small_store).compute()
    status = ds["status"].values.astype(str)
    n_ok = (status == "ok").sum(axis=1)
    assert "ok cases: " + ", ".join(f"{n} at {100 * v:g} %" for n, v in zip(n_ok, ds["uncertainty"].values)) in md
    assert "little power" in md and '"no evidence of a difference" is not evidence of no difference' in md
    # the level table: medians and IQRs of the RMS errors, by hand
    medians = {}
    for i, level in enumerate(ds["uncertainty"].values):
        cells = [f"{100 * level:g} %", str(n_ok[i])]
        for name in ("rms_error", "rms_detrended"):
            v = ds[name].values[i][status[i] == "ok"]
            q1, med, q3 = np.percentile(v, [25, 50, 75])
            medians.setdefault(name, []).append(med)
            cells += [f"{med:.4g}", f"{q3 - q1:.4g}"]
        assert any(line.startswith(md_row(*cells)) for line in md.splitlines()), cells  # band columns follow
    # the sentence on the trend says what the medians do, computed here
    med = medians["rms_detrended"]
    steps = np.diff(med)
    how = ("rising at every step" if (steps > 0).all() else "falling at every step" if (steps < 0).all()
           else "higher at the highest level, but not rising at every step" if med[-1] > med[0]
           else "lower at the highest level, but not falling at every step")
    assert f"the median detrended RMS error goes from {med[0]:.3g} mm to {med[-1]:.3g} mm ({how})" in md


def test_band_below_one_metre_in_report(small_report, small_store):
    md = small_report.read_text()
    ds = as_results(small_store)
    two_dx = 2 * np.mean(np.diff(ds["x"].values))
    assert "holds every component shorter than 1 m" in md and f"{two_dx:.3g} m here at 150 km/h" in md
    assert "instability ripple (about 0.86 m" in md
    for level in ("0 %", "5 %", "10 %"):
        assert f"| {level} | 0.1-1 m |" in md


def test_holm_count_in_report(small_report):
    md = small_report.read_text()
    corr = pd.read_csv(small_report.parent / "property_correlations.csv")
    pooled, per_level = corr[corr["scope"] == "pooled"], corr[corr["scope"] == "level"]
    assert (pooled["p_holm"] >= pooled["p_value"] - 1e-15).all()
    text = (f"Significant at 5 % after the correction: {(pooled['p_holm'] < 0.05).sum()} of the "
            f"{pooled['p_holm'].notna().sum()} pooled correlations and {(per_level['p_holm'] < 0.05).sum()} of the "
            f"{per_level['p_holm'].notna().sum()} per-level ones (before it: {(pooled['p_value'] < 0.05).sum()} "
            f"and {(per_level['p_value'] < 0.05).sum()})")
    assert text in md
    assert "| property | owner | n | rho | p_value | p_holm |" in md


def test_provenance_of_results_and_report(small_report, small_store):
    from railmc.provenance import provenance

    md = small_report.read_text()
    made = json.loads(as_results(small_store).attrs["provenance"])
    machine = made["machine"]
    for text in (machine["cpu"], f"Numba target {machine['numba_target']}", *machine["blas"].split("; ")):
        assert text in md
    # the BLAS libraries in one order, whichever order the process loaded them in
    assert "BLAS " + "; ".join(sorted(machine["blas"].split("; "))) in md
    now = provenance()
    if now["git_commit"] == made["git_commit"] and now["versions"]["railmc"] == made["versions"]["railmc"]:
        assert f"Results and this report made by railmc {made['versions']['railmc']}" in md
    else:
        assert f"Results made by railmc {made['versions']['railmc']}" in md and "this report by railmc" in md
    if made["git_commit"]:
        assert f"`{made['git_commit']}`" in md
    assert "Written" not in md


def test_store_of_an_older_railmc(failing_store, tmp_path, figures_not_drawn):
    ds = as_results(failing_store).compute()
    ds.attrs.pop("provenance")
    ds.attrs["versions"] = json.dumps({"railmc": "0.0.9", "numpy": "2.0"})
    md = R.write_report(ds, tmp_path / "old").read_text()
    assert "Results made by railmc 0.0.9 at an unknown commit" in md
    assert "not recorded (the store predates railmc's provenance record)" in md
    assert "numpy 2.0" in md


def test_figure_files_hold_no_date(small_report):
    import re
    import zlib

    import matplotlib

    out = small_report.parent
    salt = matplotlib.rcParams["svg.hashsalt"]
    for png in sorted(out.glob("*.png")):
        data = png.read_bytes()
        pos, texts = 8, []
        while pos < len(data):  # walk the PNG chunks and collect every text chunk
            length = int.from_bytes(data[pos:pos + 4], "big")
            kind, body = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + length]
            if kind == b"tEXt":
                texts.append(body.decode("latin-1"))
            elif kind == b"zTXt":
                key, _, rest = body.partition(b"\0")
                texts.append(key.decode("latin-1") + zlib.decompress(rest[1:]).decode("latin-1"))
            elif kind == b"iTXt":
                texts.append(body.decode("utf-8", "replace"))
            pos += 12 + length
        assert not any(re.search(r"date|time|\d{4}-\d\d-\d\d", t, re.I) for t in texts), (png.name, texts)
    for svg in sorted(out.glob("*.svg")):
        text = svg.read_text()
        assert "<dc:date>" not in text and not re.search(r"\d{4}-\d\d-\d\dT\d\d", text), svg.name
    assert matplotlib.rcParams["svg.hashsalt"] == salt  # the fixed salt was set in a context only


def test_store_path_is_relative(failing_store, tmp_path, figures_not_drawn):
    store = tmp_path / "studies" / "failing.zarr"
    shutil.copytree(failing_store, store)
    out = tmp_path / "reports" / "failing"
    md = R.write_report(store, out).read_text()
    assert "Store: `../../studies/failing.zarr`" in md
    for name in ("report.md", "report.html"):
        text = (out / name).read_text()
        assert str(tmp_path) not in text and str(tmp_path.resolve()) not in text


def test_convergence_of_the_estimates_in_report(small_report, small_store):
    """The section, its table and the solver's line apart, against the ok cases' values by hand."""
    md = small_report.read_text()
    out = small_report.parent
    ds = as_results(small_store)  # read lazily: the few variables the checks need
    status = ds["status"].values.astype(str)
    table = pd.read_csv(out / "convergence.csv")
    assert set(table["metric"]) == {"rms_error", "D1_error_std", "ssd_error"}
    assert "## Convergence of the Monte Carlo estimates" in md and "](convergence.png)" in md
    assert "Solver convergence: no solver stage" in md  # the solvers' line says which convergence it is
    head = md.index("## Convergence of the Monte Carlo estimates")
    section = md[head:md.index("\n## ", head + 1)]
    for i, level in enumerate(ds["uncertainty"].values):
        for metric in ("rms_error", "ssd_error"):
            v = ds[metric].values[i][status[i] == "ok"]
            row = table[(table["metric"] == metric) & np.isclose(table["uncertainty"], level)].iloc[0]
            assert row["tests"] == v.size == row["cases"] and row["method"] == "least_squares"
            assert row["value"] == pytest.approx(v.mean(), rel=1e-12)
            assert row["ci_low"] <= v.mean() <= row["ci_high"]
            assert row["ci_low"] >= v.min() and row["ci_high"] <= v.max()  # resampled means lie within the values
            assert row["relative_half_width"] == pytest.approx((row["ci_high"] - row["ci_low"]) / 2 / v.mean())
            # four tests: fewer than the five asked, so never met, and the tests needed an estimate
            assert not row["met"] and row["estimated"]
            assert row["tests_needed"] == max(5, math.ceil(v.size * (row["relative_half_width"] / 0.1) ** 2))
        row = table[(table["metric"] == "rms_error") & np.isclose(table["uncertainty"], level)].iloc[0]
        v = ds["rms_error"].values[i][status[i] == "ok"]
        assert (f"| {100 * level:g} % | least_squares | {v.size} | {v.mean():.4g} | {row['ci_low']:.4g} to "
                f"{row['ci_high']:.4g} | {100 * row['relative_half_width']:.3g} % | about "
                f"{int(row['tests_needed'])} (estimate) |") in section
    # D1 needs 25 m of section; this one has 10: no value, said so
    assert (table[table["metric"] == "D1_error_std"]["tests"] == 0).all()
    assert "The D1 error SD has no value on any ok case" in section
