"""A study's factors: cells, their seeds, the factored store, and a profile per case."""
import numpy as np
import pytest

from railmc import run_study, simulate
from railmc.errors import StudyError
from railmc.model.irregularity import fra_profile
from railmc.studies import store as study_store
from railmc.studies.runner import case_profile, run_case, run_serial
from railmc.studies.spec import study_from_dict

BASE = {"name": "factored", "seed": 7, "profile": {"length": 8.0, "seed": 3},
        "levels": {"0.0": 1, "0.1": 2}, "properties": ["kpw", "ks"]}
FACTORS = {"noise": [0.01, 0.1], "speed_kmh": [100.0, 150.0]}


def factored(**factors):
    return study_from_dict({**BASE, "factors": factors or FACTORS})


def plain(**fields):
    return study_from_dict({**BASE, **fields})


@pytest.fixture(scope="module")
def factored_store(tmp_path_factory, dask_client):
    path = tmp_path_factory.mktemp("factors") / "factored.zarr"
    run_study(factored(), dask_client, out=path)
    return path


def test_cells_are_the_full_factorial_in_the_order_written():
    study = factored(**FACTORS, track_class=[4, 6])
    values = [v for _, v, _ in study.cells()]
    assert len(values) == 8
    assert values[0] == {"noise": 0.01, "speed_kmh": 100.0, "track_class": 4}
    assert values[-1] == {"noise": 0.1, "speed_kmh": 150.0, "track_class": 6}
    assert [d.name for d in study.factor_dims] == ["noise", "speed_kmh", "track_class"]
    cell = study.cell((1, 0, 1))
    assert (cell.noise, cell.speed_kmh, cell.profile.track_class) == (0.1, 100.0, 6)
    assert len(study.cases()) == 8 * 3


def test_zip_pairs_factors_on_one_dim():
    study = factored(**FACTORS, zip=[["noise", "speed_kmh"]])
    assert [(v["noise"], v["speed_kmh"]) for _, v, _ in study.cells()] == [(0.01, 100.0), (0.1, 150.0)]
    assert [d.name for d in study.factor_dims] == ["noise"]


def test_vehicle_and_track_factors_set_the_model_and_method_sets_the_methods():
    study = factored(Lb=[2.5, 3.0], kp=[1.5e8], method=["least_squares", "double_integration"])
    cells = study.cells()
    assert [c.vehicle_params.Lb for _, _, c in cells] == [2.5, 3.0]
    assert {c.track_params.kp for _, _, c in cells} == {1.5e8}
    assert study.method_labels == ["least_squares", "double_integration"]
    assert all(c.method_labels == study.method_labels for _, _, c in cells)
    assert "method" not in [d.name for d in study.factor_dims]


@pytest.mark.parametrize("factors, message", [
    ({"colour": [1, 2]}, "factors.colour: not a factor"),
    ({"noise": 0.1}, "non-empty list"),
    ({"noise": []}, "non-empty list"),
    ({"noise": [0.1, 0.1]}, "values repeat"),
    ({"noise": [0.1, 0.2], "zip": [["noise", "speed_kmh"]]}, "'speed_kmh' is not one of the factors"),
    ({"noise": [0.1, 0.2], "speed_kmh": [80.0], "zip": [["noise", "speed_kmh"]]}, "as many values each"),
    ({"noise": [0.1, 0.2], "zip": [["noise"]]}, "two or more"),
    ({"noise": [0.1, 2.0]}, "the cell noise=2.0: noise: noise level must be"),
    ({"track_class": [4, 9]}, "the cell track_class=9: profile.track_class"),
    ({"noise": [0.1], "common_draws": "yes"}, "common_draws must be true or false"),
])
def test_bad_factors_are_refused_naming_the_key(factors, message):
    with pytest.raises(StudyError, match=message.replace("(", r"\(").replace(".", r"\.")):
        study_from_dict({**BASE, "factors": factors})


def test_methods_given_twice_are_refused():
    with pytest.raises(StudyError, match="give the methods once"):
        study_from_dict({**BASE, "method": "ce", "factors": {"method": ["least_squares"]}})


def test_a_study_without_factors_keeps_its_fingerprint_and_seeds():
    assert plain().fingerprint() == study_from_dict({**BASE, "factors": {}}).fingerprint()
    assert plain().fingerprint() == study_from_dict({**BASE, "profile": {**BASE["profile"], "vary": False}}
                                                    ).fingerprint()
    a, b = plain().case_seed(1, 0, "noise"), np.random.SeedSequence(7, spawn_key=(1, 0, 0))
    assert a.generate_state(4).tolist() == b.generate_state(4).tolist()


def test_common_draws_share_seeds_and_independent_draws_follow_the_coordinates():
    common = factored()
    seeds = {c.case_seed(1, 0, "properties").generate_state(2).tolist().__repr__() for _, _, c in common.cells()}
    assert len(seeds) == 1
    own = factored(**FACTORS, common_draws=False)
    seeds = [c.case_seed(1, 0, "properties").generate_state(2).tolist() for _, _, c in own.cells()]
    assert len({repr(s) for s in seeds}) == 4
    # another value of a factor leaves the draws of the cells that were there
    wider = factored(noise=[0.01, 0.1, 0.2], speed_kmh=[100.0, 150.0], common_draws=False)
    again = {repr(v): c.case_seed(1, 0, "properties").generate_state(2).tolist() for _, v, c in wider.cells()}
    for (_, v, _), s in zip(own.cells(), seeds):
        assert again[repr(v)] == s


def test_a_cell_gives_what_the_same_study_without_factors_gives(factored_store):
    """Each cell of the factored store against a plain study of the cell's values, run case by case in this process."""
    ds = study_store.open_results(factored_store)
    assert dict(ds.sizes)["noise"] == 2 and dict(ds.sizes)["speed_kmh"] == 2
    study = factored()
    for index, values, _ in study.cells():
        twin = plain(**values)
        cell = study_store.cell_view(ds, index)
        records = run_serial(twin)
        for (i, j), record in zip(twin.cases(), records):
            assert record["status"] == "ok"
            # the workers' one BLAS thread against this process's own: equal to round-off, not bitwise
            np.testing.assert_allclose(cell["rms_error"].values[:, i, j], record["rms_error"], rtol=1e-7)
            np.testing.assert_array_equal(cell["measured_acceleration"].values[i, j], record["measured_acceleration"])
            np.testing.assert_array_equal(cell["property_value"].values[i, j], record["property_value"])
        assert cell.sizes["scan"] == record["measured_acceleration"].size


def test_the_store_selects_cells_by_factor_values(factored_store):
    ds = study_store.open_results(factored_store)
    cell = ds.sel(noise=0.1, speed_kmh=150.0)
    assert (cell["status"].values == "ok").sum() == 3
    n_slow, n_fast = (int(ds["cell_scans"].sel(noise=0.01, speed_kmh=v)) for v in (100.0, 150.0))
    assert n_slow > n_fast  # a slower train takes more scans over the same track
    padding = ds["measured_acceleration"].sel(noise=0.01, speed_kmh=150.0).values[..., n_fast:]
    assert np.isnan(padding).all()
    x = ds["x"].sel(noise=0.01, speed_kmh=150.0).values[:n_fast]
    assert np.allclose(np.diff(x), 150 / 3.6 * 0.002)


def test_a_zip_groups_other_factor_selects_too(tmp_path, dask_client):
    study = study_from_dict({**BASE, "levels": {"0.0": 1},
                             "factors": {**FACTORS, "zip": [["noise", "speed_kmh"]]}})
    run_study(study, dask_client, out=tmp_path / "zip.zarr")
    ds = study_store.open_results(tmp_path / "zip.zarr")
    assert float(ds.sel(speed_kmh=150.0)["noise"]) == 0.1
    assert ds["rms_error"].dims[0] == "noise"


def test_a_factored_store_resumes_only_its_unfinished_cases(factored_store, tmp_path, dask_client):
    """A copy of the factored store with one case made pending: only it runs again, to the same values."""
    import shutil

    import zarr

    path = shutil.copytree(factored_store, tmp_path / "resume.zarr")
    group = zarr.open_group(str(path), mode="r+")
    group["status"][1, 0, 1, 1] = "pending"  # noise 0.1, 100 km/h, 10 %, its second test
    before = study_store.open_results(path)
    used = before["status"].values != "unused"  # 0 %: one test of the two slots
    before = before["rms_error"].values.copy()
    run = run_study(factored(), dask_client, out=path, resume=True)
    assert run.ran == [(1, 0, 1, 1)]
    after = study_store.open_results(path)
    assert (after["status"].values[used] == "ok").all()
    np.testing.assert_array_equal(after["rms_error"].values, before)


def test_a_profile_per_case_is_drawn_from_the_case_seed_and_stored_with_it(tmp_path, dask_client):
    spec = {**BASE, "levels": {"0.0": 2, "0.1": 1},
            "profile": {**BASE["profile"], "vary": True}}
    study = study_from_dict(spec)
    path = tmp_path / "vary.zarr"
    run_study(study, dask_client, out=path)
    ds = study_store.open_results(path)
    assert "actual_profile" not in ds and ds["profile"].dims == ("uncertainty", "test", "scan")
    first, last = ds.attrs["first_profile_scan"], ds.attrs["last_profile_scan"]
    for i, j in study.cases():
        expected = fra_profile(8.0, track_class=4, band=(1.0, 50.0), seed=study.case_seed(i, j, "profile"))
        # the profile under the leading wheel of a simulation of that profile (tapered in at its start)
        np.testing.assert_array_equal(ds["profile"].values[i, j], simulate(expected)["profile"].values)
        assert np.isfinite(ds["rms_error"].values[0, i, j])
    profiles = ds["profile"].values[:, :, first:last + 1]
    assert not np.allclose(profiles[0, 0], profiles[0, 1])
    # the case's clean acceleration is that of its own profile
    clean = run_case(study, None, 0, 1)["clean_acceleration"]
    np.testing.assert_array_equal(ds["clean_acceleration"].values[0, 1], clean)
    assert case_profile(study, 0, 1).equals(case_profile(study, 0, 1))


def test_vary_refuses_a_user_profile_file():
    with pytest.raises(StudyError, match="cannot vary a user's profile.file"):
        study_from_dict({**BASE, "profile": {"file": "p.csv", "vary": True}})


def test_a_run_until_a_half_width_adds_batches_until_each_level_meets_it_or_the_cap(tmp_path, dask_client):
    from railmc.studies.convergence import tests_needed

    study = study_from_dict({**BASE, "levels": {"0.0": 2, "0.1": 2}})
    path = tmp_path / "until.zarr"
    run = run_study(study, dask_client, out=path, until=0.3, max_tests=7)
    ds = study_store.open_results(path)
    status = ds["status"].values.astype(str)
    assert ds.sizes["test"] == 7 and (status != "pending").all()
    present = (status != "unused").sum(axis=-1)
    np.testing.assert_array_equal(ds["n_tests"].values, present)
    assert run.batches >= 1 and len(run.ran) == present.sum()
    assert (present >= 5).all()  # the fewest tests whose interval may count as met
    for metric in ("rms_error", "ssd_error"):
        needed = tests_needed(ds, metric, 0.3)
        for i in range(2):  # each level either met the target or stopped at the cap
            assert bool(needed["met"].values[0, i]) or present[i] == 7
    assert ds.attrs[study_store.UNTIL_ATTR] == 0.3  # the report's convergence target
    # resumed with the same target: nothing left to add, nothing run again
    again = run_study(study, dask_client, out=path, resume=True, until=0.3, max_tests=7)
    assert again.ran == []


@pytest.mark.parametrize("options, message", [
    ({"max_tests": 10}, "give until too"),
    ({"until": 1.5}, "between 0 and 1"),
    ({"until": 0.1, "max_tests": 1}, "at least the study's largest level"),
])
def test_bad_until_options_are_refused_before_any_work(tmp_path, options, message):
    with pytest.raises(ValueError, match=message):
        run_study(plain(), out=tmp_path / "x.zarr", **options)
    assert not (tmp_path / "x.zarr").exists()


@pytest.mark.parametrize("spec", [{"factors": FACTORS}, {"profile": {"length": 8.0, "vary": True}}])
def test_the_sensitivity_analysis_refuses_many_models_or_profiles(tmp_path, spec):
    from railmc.studies.sensitivity import run_sensitivity

    with pytest.raises(ValueError, match="one model over one profile"):
        run_sensitivity(study_from_dict({**BASE, **spec}), out=tmp_path / "s.zarr")
    assert not (tmp_path / "s.zarr").exists()
