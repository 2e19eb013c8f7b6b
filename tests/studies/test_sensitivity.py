"""Sensitivity: the Sobol and one-at-a-time wrappers on models with known answers, and the VTI."""
import numpy as np
import pytest

from railmc.cli import main
from railmc.studies.runner import actual_profile, clean_simulation
from railmc.studies.sensitivity import oat, open_sensitivity, profile_section, signal_response, sobol
from railmc.studies.spec import study_from_dict

NAMES = ["kpw", "cs", "kp", "mba"]


def test_sobol_single_active_property():
    def response(factors):
        return np.array([(f["kp"] - 1.0) ** 2 + 0.5 * f["kp"] for f in factors])

    ds = sobol(NAMES, response, uncertainty=0.1, n_samples=512, seed=1)
    S1, ST = ds["sobol_S1"].to_series(), ds["sobol_ST"].to_series()
    assert S1["kp"] == pytest.approx(1.0, abs=0.05) and ST["kp"] == pytest.approx(1.0, abs=0.05)
    for name in ("kpw", "cs", "mba"):
        assert abs(S1[name]) < 0.05 and ST[name] < 0.05


def test_sobol_is_reproducible_from_its_seed():
    def response(factors):
        return np.array([f["kpw"] * f["cs"] ** 2 for f in factors])

    a, b = (sobol(["kpw", "cs"], response, uncertainty=0.1, n_samples=64, seed=0) for _ in range(2))
    np.random.seed(123)  # global state must not matter
    c = sobol(["kpw", "cs"], response, uncertainty=0.1, n_samples=64, seed=0)
    for name in ("sobol_S1_conf", "sobol_ST_conf", "sobol_ST"):
        np.testing.assert_array_equal(a[name], b[name])
        np.testing.assert_array_equal(a[name], c[name])


def test_sobol_additive_model_matches_analytic_indices():
    # y = 3 x_kpw + x_cs with both uniform on the same interval: S1 = ST = a^2 / sum a^2
    def response(factors):
        return np.array([3.0 * f["kpw"] + 1.0 * f["cs"] for f in factors])

    ds = sobol(["kpw", "cs"], response, uncertainty=0.2, n_samples=1024, seed=2)
    assert ds["sobol_S1"].sel(sobol_property="kpw").item() == pytest.approx(0.9, abs=0.03)
    assert ds["sobol_S1"].sel(sobol_property="cs").item() == pytest.approx(0.1, abs=0.03)
    assert ds["sobol_ST"].sel(sobol_property="kpw").item() == pytest.approx(0.9, abs=0.03)


def test_oat_ranks_the_larger_effect_first():
    weights = {"kpw": 0.2, "cs": 2.0, "kp": 0.5, "mba": 0.0}

    def response(changes):
        rows = []
        for change in changes:
            [(name, factor)] = change.items()
            rows.append((weights[name] * abs(factor - 1), 1 + weights[name] * (factor - 1)))
        return np.array(rows)

    ds = oat(NAMES, response, step=0.1)
    assert list(ds["property"][np.argsort(ds["oat_rank"].values)].values) == ["cs", "kp", "kpw", "mba"]
    assert ds["oat_elasticity"].sel(property="cs").item() == pytest.approx(2.0)
    assert ds["oat_rms_difference"].sel(property="mba").values.tolist() == [0.0, 0.0]


def test_vti_response():
    study = study_from_dict({"name": "s", "profile": {"length": 8.0}, "levels": {"0.0": 1}})
    profile = actual_profile(study)
    nominal = profile_section(clean_simulation(study))
    out = signal_response(study, profile, nominal, [{"Ar": 1.1}, {"kpw": 1.1}, {"kpw": 1.0}])
    # the rail's section area does not enter the Euler-Bernoulli bending model
    assert out[0, 0] == 0.0 and out[0, 1] == 1.0
    assert out[1, 0] > 1e-3
    assert out[2, 0] == 0.0


def test_railmc_sensitivity_command(tmp_path, capsys, study_toml, dask_client):
    path = study_toml({"name": "s", "profile": {"length": 6.0}, "levels": {"0.0": 1, "0.1": 1},
                       "sensitivity": {"properties": ["kpw", "cs", "Ar"], "sobol_samples": 8, "chunk": 8}})
    out = tmp_path / "s_sens.zarr"
    assert main(["sensitivity", str(path), "--scheduler", dask_client.scheduler.address, "--out", str(out)]) == 0
    ds = open_sensitivity(out)
    assert ds.sizes["property"] == 3 and ds.sizes["sobol_property"] == 8
    assert ds["oat_rank"].sel(property="Ar").item() == 3
    assert "Sobol" in capsys.readouterr().out
    assert main(["sensitivity", str(path), "--workers", "1", "--out", str(out)]) == 2  # exists
    assert "--overwrite" in capsys.readouterr().err


def test_bad_sensitivity_table(capsys, study_toml):
    path = study_toml({"name": "s", "levels": {"0.0": 1}, "sensitivity": {"sobol_samples": 10}})
    assert main(["sensitivity", str(path)]) == 2
    assert "sensitivity.sobol_samples" in capsys.readouterr().err


def test_run_sensitivity_reports_progress_as_done_failed_total(tmp_path, dask_client):
    from railmc.studies.sensitivity import run_sensitivity

    study = study_from_dict({"name": "s", "profile": {"length": 6.0}, "levels": {"0.0": 1, "0.1": 1},
                             "sensitivity": {"properties": ["kpw", "cs"], "sobol_samples": 4, "chunk": 4}})
    calls = []
    run_sensitivity(study, dask_client, out=tmp_path / "s.zarr", progress=lambda *args: calls.append(args))
    assert calls and all(len(c) == 3 for c in calls)
    # batches of chunks: each counts 1 .. total, none failed
    ends = [k for k, (done, failed, total) in enumerate(calls) if done == total]
    assert ends[-1] == len(calls) - 1 and all(failed == 0 for _, failed, _ in calls)
    assert all(1 <= done <= total for done, _, total in calls)
    legacy = []
    with pytest.warns(DeprecationWarning, match="progress"):
        run_sensitivity(study, dask_client, out=tmp_path / "t.zarr",
                        progress=lambda done, total: legacy.append((done, total)))
    assert legacy == [(done, total) for done, _, total in calls]
