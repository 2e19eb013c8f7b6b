"""The study store against its declared layout, and solves that stop short shown in the store, the run's summary
and the report.

A solve is forced to stop short by a conjugate-gradient cap of one iteration (``[ls] max_iterations = 1``): one
step of conjugate gradients cannot bring the normal equations' residual to ``tolerance`` (1e-11 of the right side)
on a profile of hundreds of unknowns, so every case of that method must stop at the cap.
"""
import numpy as np
import pytest
import xarray as xr

from railmc import open_results, run_study, write_report
from railmc.errors import StoreError
from railmc.studies.runner import StudyRun, describe
from railmc.studies.schema import STUDY, StoreSchema, Variable
from railmc.studies.spec import study_from_dict
from railmc.studies.store import converged_counts

CAPPED = {"name": "capped", "seed": 11, "profile": {"length": 10.0, "seed": 2}, "levels": {"0.0": 2, "0.1": 2},
          "ls": {"max_iterations": 1}, "method": ["least_squares", "free"],
          "methods": {"free": {"method": "least_squares", "ls": {"max_iterations": 200}}}}


@pytest.fixture(scope="module")
def capped_store(tmp_path_factory, dask_client):
    path = tmp_path_factory.mktemp("capped") / "capped.zarr"
    study = study_from_dict(CAPPED)
    run = run_study(study, dask_client, out=path)
    assert run.ok
    return path, run, study


def test_store_holds_the_declared_layout(tiny_store):
    ds = xr.open_zarr(tiny_store, consolidated=False)
    assert ds.attrs[STUDY.version_attr] == STUDY.version
    assert set(ds.data_vars) == set(STUDY.variables)
    for name, declared in STUDY.variables.items():
        assert ds[name].dims == declared.dims, name
        for key, value in declared.attrs().items():
            assert ds[name].attrs[key] == value, (name, key)
    assert set(ds.attrs) == set(STUDY.attrs)


def test_a_store_of_another_version_is_refused_by_name(tiny_store):
    ds = xr.open_zarr(tiny_store, consolidated=False)
    ds.attrs[STUDY.version_attr] = STUDY.version - 1
    with pytest.raises(StoreError, match=f"of version {STUDY.version - 1}; this railmc reads version {STUDY.version}"):
        STUDY.check_version(ds, "old")
    del ds.attrs[STUDY.version_attr]
    with pytest.raises(StoreError, match="no railmc_store_version attribute"):
        STUDY.check_version(ds, "none")


def test_a_schema_must_write_the_status_last():
    with pytest.raises(ValueError, match="status must be the last"):
        StoreSchema("x", "v", 1, ("k",), {"status": Variable(("k",), "s", kind="status", written="always"),
                                          "a": Variable(("k",), "a")}, {}, "")


def test_a_capped_solve_is_stored_as_stopped_short(capped_store):
    path, _, study = capped_store
    ds = open_results(path)
    ok = ds["status"].values.astype(str) == "ok"
    labels = list(ds["method"].values)
    converged = ds["converged"].values
    iterations = ds["iterations"].values
    values = np.asarray(ds["convergence_note"].values)
    notes = np.array([str(v) for v in values.ravel()], dtype=object).reshape(values.shape)
    capped, free = (labels.index(m) for m in ("least_squares", "free"))
    # the capped method used its one iteration on every case and stopped there
    np.testing.assert_array_equal(iterations[capped][ok], 1.0)
    assert (converged[capped][ok] == 0).all() and all(notes[capped][ok])
    # the free one stopped short of its cap, by its tolerance
    assert (iterations[free][ok] < 200).all() and (converged[free][ok] == 1).all() and not any(notes[free][ok])
    assert np.isnan(converged[:, ~ok]).all()  # unused cells
    counts = converged_counts(ds)
    n = int(ok.sum())
    assert counts == {"least_squares": {"converged": 0, "stopped_short": n, "unknown": 0},
                      "free": {"converged": n, "stopped_short": 0, "unknown": 0}}


def test_the_run_summary_names_the_method_that_stopped_short(capped_store, tiny_store, tiny_spec):
    path, run, study = capped_store
    text = describe(run, study)
    n = 4
    assert f"solver stopped short of convergence (a stage at its iteration cap): least_squares on {n} of {n} case(s)" \
        in text
    assert "free on" not in text.split("stopped short")[-1]
    tiny = describe(StudyRun(tiny_store), study_from_dict(tiny_spec))
    assert "no solver stopped short of convergence" in tiny


def test_the_report_counts_the_cases_that_stopped_short(capped_store, tiny_store, tmp_path, figures_not_drawn):
    path, _, _ = capped_store
    report = write_report(path, tmp_path / "capped").read_text(encoding="utf-8")
    assert "Stopped short of convergence" in report
    assert "least_squares on 4 of its 4 case(s)" in report
    assert "No other method stopped short (free)." in report
    plain = write_report(tiny_store, tmp_path / "tiny").read_text(encoding="utf-8")
    assert "Solver convergence: no solver stage of any method stopped at its iteration cap on any case." in plain
    assert "Stopped short" not in plain


def test_the_reports_read_names_the_schema_declares():
    from railmc.reporting.results import REQUIRED
    from railmc.reporting.statistics import ERROR_VARIABLES, RUN_DEPENDENT

    for names in (REQUIRED, ERROR_VARIABLES, RUN_DEPENDENT):
        assert set(names) <= set(STUDY.variables), set(names) - set(STUDY.variables)
