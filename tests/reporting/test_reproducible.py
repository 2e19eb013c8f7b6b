"""Reports of the same results are byte-identical; a store compared with its round-off twin."""
import json
import os

import numpy as np
import pandas as pd
import pytest
from report_helpers import write_placeholder_figures

from railmc import run_study
from railmc.reporting import report as R
from railmc.reporting.reproducibility import roundoff_comparison
from railmc.reporting.results import as_results  # a store, its primary method selected
from railmc.reporting.sections import roundoff_finding
from railmc.studies.spec import study_from_dict

SPEC = {"name": "repro", "seed": 7, "profile": {"length": 6.0, "seed": 2}, "levels": {"0.0": 2, "0.1": 2}}
#: Another study (another fingerprint), of one case: a twin that is no twin of SPEC's store.
OTHER = {**SPEC, "name": "other", "seed": 8, "levels": {"0.0": 1}}


@pytest.fixture(scope="module")
def runs(tmp_path_factory, dask_client):
    """Two runs of one study, each with its report; then a round-off twin beside the first, and its report; and a
    store of another study."""
    base = tmp_path_factory.mktemp("reproducible")
    out = {}
    for name in ("a", "b"):
        store = base / name / "repro.zarr"
        run_study(study_from_dict(SPEC), dask_client, out=store)
        out[name] = store
        out[f"report_{name}"] = R.write_report(store, base / name / "report").parent
    twin = base / "a" / "repro_roundoff.zarr"
    run_study(study_from_dict(SPEC), dask_client, out=twin, perturbation=1e-12)
    out["twin"] = twin
    out["other"] = base / "other" / "other.zarr"
    run_study(study_from_dict(OTHER), dask_client, out=out["other"])
    with pytest.MonkeyPatch.context() as patch:  # its text and tables are read, not its figures
        write_placeholder_figures(patch)
        out["report_twin"] = R.write_report(out["a"], base / "a" / "report_twin").parent
    return out


def test_reports_of_two_runs_are_byte_identical(runs):
    a, b = as_results(runs["a"]), as_results(runs["b"])
    assert not np.array_equal(a["wall_time"].values, b["wall_time"].values)  # the runs did differ in time
    np.testing.assert_array_equal(a["ssd_error"].values, b["ssd_error"].values)
    files_a = sorted(p.name for p in runs["report_a"].iterdir())
    files_b = sorted(p.name for p in runs["report_b"].iterdir())
    assert files_a == files_b and "timings.json" in files_a and "report.md" in files_a
    differing = [name for name in files_a if name != "timings.json"
                 and (runs["report_a"] / name).read_bytes() != (runs["report_b"] / name).read_bytes()]
    assert differing == []
    timings = json.loads((runs["report_a"] / "timings.json").read_text())
    assert timings["wall_time_total_s"] == pytest.approx(float(np.nansum(a["wall_time"].values)), abs=1e-5)


def test_store_path_printed_relative(runs):
    md = (runs["report_a"] / "report.md").read_text()
    assert "Store: `../repro.zarr`" in md
    base = str(runs["a"].parent.parent)
    for path in runs["report_a"].iterdir():
        if path.suffix in (".md", ".html", ".csv", ".json"):
            assert base not in path.read_text(), path.name


def test_without_twin_the_section_says_how_to_make_one(runs):
    md = (runs["report_a"] / "report.md").read_text()
    assert "## Reproducibility across machines" in md
    assert "No round-off twin was found" in md
    assert "`railmc run STUDY --perturb-measurement 1e-12 --out repro_roundoff.zarr`" in md
    assert "`railmc reproduce STUDY`" in md
    assert not (runs["report_a"] / "roundoff_comparison.csv").exists()


def by_hand(store, twin):
    """Independently: per level, the comparison over the cases ok in both, from the stores' arrays."""
    a, b = as_results(store).compute(), as_results(twin).compute()
    rows = {}
    for i, level in enumerate(a["uncertainty"].values):
        ok = (a["status"].values[i].astype(str) == "ok") & (b["status"].values[i].astype(str) == "ok")
        x, y = a["ssd_error"].values[i][ok], b["ssd_error"].values[i][ok]
        ratio = np.array([max(p / q, q / p) for p, q in zip(x, y)])
        diff = np.abs(a["rms_error"].values[i][ok] - b["rms_error"].values[i][ok])
        rows[float(level)] = {"n": int(ok.sum()), "ssd_mean": x.mean(), "ssd_mean_twin": y.mean(),
                              "ssd_ratio_median": np.median(ratio), "ssd_ratio_max": ratio.max(),
                              "rms_difference_median": np.median(diff), "rms_difference_max": diff.max(),
                              "test_max_ratio": int(a["test"].values[ok][np.argmax(ratio)])}
    return rows


def test_roundoff_comparison_by_hand(runs):
    expected = by_hand(runs["a"], runs["twin"])
    table = roundoff_comparison(runs["a"], runs["twin"])
    csv = pd.read_csv(runs["report_twin"] / "roundoff_comparison.csv", index_col="level")
    for level, row in expected.items():
        for got in (table.loc[level], csv.loc[level]):
            assert got["n"] == row["n"] == 2
            for name in ("ssd_mean", "ssd_mean_twin", "ssd_ratio_median", "ssd_ratio_max",
                         "rms_difference_median", "rms_difference_max"):
                assert got[name] == pytest.approx(row[name], rel=1e-12), name
            assert got["test_max_ratio"] == row["test_max_ratio"]
    assert as_results(runs["twin"]).attrs["measurement_perturbation"] == 1e-12


def test_roundoff_section_in_report(runs):
    md = (runs["report_twin"] / "report.md").read_text()
    section = md[md.index("## Reproducibility across machines"):]
    section = section[:section.index("\n## ", 4)]
    # the study's method is least squares: the section says it is stable, and the twin shows it
    for text in ("whole record at once", "round-off differences between machines stay round-off",
                 "agree case by case"):
        assert text in section, text
    # the paper's CE gets its own finding
    for text in ("causal inversion", "zero outside the unit circle", "0.87 m", "e^(0.10 x)",
                 "another CPU, Numba target or BLAS", "several times", "not a bug"):
        assert text in roundoff_finding("ce"), text
    assert "`../repro_roundoff.zarr`" in section and "1e-12 times its std" in section
    assert ("| uncertainty | cases | mean SSD | mean SSD, twin | median SSD ratio | largest SSD ratio | "
            "median RMS error difference (mm) | largest RMS error difference (mm) | test of the largest ratio |"
            in section)
    expected = by_hand(runs["a"], runs["twin"])
    for level, row in expected.items():
        assert (f"| {100 * level:g} % | 2 | {row['ssd_mean']:.4g} | {row['ssd_mean_twin']:.4g} | "
                f"{row['ssd_ratio_median']:.4g} | {row['ssd_ratio_max']:.4g} | {row['rms_difference_median']:.4g} | "
                f"{row['rms_difference_max']:.4g} | {row['test_max_ratio']} |") in section
    assert all(row["ssd_ratio_max"] < 1 + 1e-6 for row in expected.values())  # least squares: round-off stays
    worst = max(expected, key=lambda v: expected[v]["ssd_ratio_max"])
    assert (f"at most {expected[worst]['ssd_ratio_max']:.3g} (test {expected[worst]['test_max_ratio']} at "
            f"{100 * worst:g} %)") in section
    machine = json.loads(as_results(runs["a"]).attrs["provenance"])["machine"]
    assert f"Machine of this store: CPU {machine['cpu']}" in section
    assert f"Numba target {machine['numba_target']}" in section and "BLAS " in section
    blas = section[section.index("BLAS ", section.index("Machine of this store")):]
    assert all(library in blas for library in machine["blas"].split("; "))
    assert "The twin was made on the same machine." in section


def test_twin_given_explicitly(runs, tmp_path, figures_not_drawn):
    twin = as_results(runs["twin"])
    md = R.write_report(runs["b"], tmp_path / "given", roundoff=twin).read_text()
    assert "repro (a Dataset)" in md and "| largest SSD ratio |" in md
    md = R.write_report(runs["b"], tmp_path / "path", roundoff=runs["twin"]).read_text()
    relative = os.path.relpath(runs["twin"].resolve(), (tmp_path / "path").resolve())
    assert relative.startswith("..") and f"the round-off twin `{relative}`" in md and "largest SSD ratio" in md
    md = R.write_report(runs["b"], tmp_path / "other", roundoff=runs["other"]).read_text()
    assert "was not compared: the round-off twin holds another study" in md
    assert "largest SSD ratio" not in md
