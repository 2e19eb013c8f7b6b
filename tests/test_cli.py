"""The railmc command: simulate and infer, their outputs, and every refused input (exit 2, one line)."""
import re

import numpy as np
import pytest
from cli_errors import one_line_error

import railmc
from railmc.cli import main
from railmc.io import read_dataset

#: the surveys' strip maps and pages are placeholders: these tests read the surveys' tables and text
pytestmark = pytest.mark.usefixtures("survey_figures_not_drawn")


@pytest.fixture(scope="module")
def sim_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("cli") / "sim.nc"
    assert main(["simulate", "--length", "12", "--seed", "2", "--out", str(path)]) == 0
    return path


def test_version(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"railmc {railmc.__version__}"


def test_simulate_writes_netcdf_and_zarr(tmp_path, capsys):
    for name in ("sim.nc", "sim.zarr"):
        out = tmp_path / name
        assert main(["simulate", "--track-class", "4", "--length", "12", "--seed", "1", "--out", str(out)]) == 0
        ds = read_dataset(out)
        assert ds.sizes["scan"] > 100 and "bogie_acceleration" in ds
        assert ds.attrs["track_class"] == 4
    text = capsys.readouterr().out
    assert "bogie accel." in text and "written" in text


def test_simulate_never_overwrites_without_the_flag(tmp_path, capsys):
    out = tmp_path / "sim.nc"
    assert main(["simulate", "--length", "5", "--out", str(out)]) == 0
    before = out.read_bytes()
    capsys.readouterr()
    assert main(["simulate", "--length", "6", "--out", str(out)]) == 2
    one_line_error(capsys, re.escape(str(out)), "--overwrite")
    assert out.read_bytes() == before
    store = tmp_path / "study.zarr"
    store.mkdir()
    (store / "keep").write_text("a store")
    assert main(["simulate", "--length", "5", "--out", str(store)]) == 2
    one_line_error(capsys, "--overwrite")
    assert (store / "keep").read_text() == "a store"
    assert main(["simulate", "--length", "6", "--out", str(out), "--overwrite"]) == 0
    assert out.read_bytes() != before


def test_infer_reads_simulate_output(sim_file, tmp_path, capsys):
    out = tmp_path / "inferred.nc"
    args = ["infer", str(sim_file), "--noise", "0.03", "--uncertainty", "0.05", "--seed", "3", "--out", str(out)]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "SSD error" in text and "posterior std" in text and "wall time" in text  # least squares, the default
    result = read_dataset(out)
    assert result.attrs["method"] == "least_squares" and "inferred_profile_std" in result
    assert np.isfinite(float(result["ssd_error"]))
    assert result["property_value"].sizes["property"] == 8
    # the same seed gives the same result
    again = tmp_path / "again.nc"
    assert main(args[:-1] + [str(again)]) == 0
    np.testing.assert_array_equal(read_dataset(again)["inferred_profile"], result["inferred_profile"])
    # an existing output needs --overwrite; the input, never
    capsys.readouterr()
    assert main(args) == 2
    one_line_error(capsys, re.escape(str(out)), "--overwrite")
    before = sim_file.read_bytes()
    for extra in ([], ["--overwrite"]):
        assert main(["infer", str(sim_file), "--out", str(sim_file), *extra]) == 2
        one_line_error(capsys, "input")
    assert sim_file.read_bytes() == before


def test_infer_runs_each_method_and_refuses_another_method_s_flags(sim_file, capsys):
    assert main(["infer", str(sim_file), "--method", "ce"]) == 0
    assert "iterations" in capsys.readouterr().out
    assert main(["infer", str(sim_file), "--method", "double_integration"]) == 2  # 47.5 m: too short for 50 m waves
    one_line_error(capsys, "band's longest wavelength")
    assert main(["infer", str(sim_file), "--channels", "bogie_acceleration,body_acceleration", "--ends", "known"]) == 0
    assert "bogie_acceleration body_acceleration" in capsys.readouterr().out
    assert main(["infer", str(sim_file), "--method", "ce", "--ends", "known"]) == 2
    one_line_error(capsys, "--ends", "--method ce")


@pytest.mark.parametrize("argv,match", [
    (["simulate", "--track-class", "9", "--length", "12"], "track_class"),
    (["simulate", "--length", "-5"], "length"),
    (["simulate", "--length", "12", "--out", "sim.txt"], "suffix|end in"),
    (["simulate", "--length", "1e9"], r"GiB"),
    (["simulate", "--length", "12", "--speed-kmh", "-5"], "km/h"),
    (["simulate", "--length", "12", "--speed-kmh", "nan"], "km/h"),
    (["simulate", "--length", "abc"], "--length"),
])
def test_simulate_errors_exit_2_and_write_nothing(tmp_path, monkeypatch, capsys, argv, match):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    one_line_error(capsys, match)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("argv,match", [
    (["--noise", "-0.1"], "--noise"), (["--noise", "nan"], "--noise"), (["--noise", "1.5"], "--noise"),
    (["--uncertainty", "1.5"], "--uncertainty"), (["--uncertainty", "1.0"], "--uncertainty"),
    (["--properties", "kpw,bogus", "--uncertainty", "0.1"], "allowed"),
    (["--evaluator", "magic"], "evaluator"),
])
def test_infer_refuses_what_study_files_refuse(sim_file, tmp_path, capsys, argv, match):
    out = tmp_path / "bad.nc"
    assert main(["infer", str(sim_file), *argv, "--out", str(out)]) == 2
    one_line_error(capsys, match)
    assert not out.exists()


def test_infer_refuses_missing_corrupt_and_foreign_files(sim_file, tmp_path, capsys):
    assert main(["infer", str(tmp_path / "missing.nc")]) == 2
    one_line_error(capsys, "missing.nc")
    text = tmp_path / "notes.nc"
    text.write_text("these are notes, not NetCDF\n")
    truncated = tmp_path / "truncated.nc"
    truncated.write_bytes(sim_file.read_bytes()[:2000])
    for bad in (text, truncated):
        assert main(["infer", str(bad)]) == 2
        one_line_error(capsys, re.escape(bad.name), "not a readable NetCDF")


def test_report_refuses_what_is_not_a_store(tmp_path, capsys):
    (tmp_path / "fake.zarr").mkdir()
    assert main(["report", str(tmp_path / "fake.zarr"), "--out", str(tmp_path / "rep")]) == 2
    one_line_error(capsys, "not a railmc store")
    assert not (tmp_path / "rep").exists()
    assert main(["report", str(tmp_path / "none.zarr"), "--out", str(tmp_path / "rep")]) == 2
    one_line_error(capsys, "none.zarr")
    text = tmp_path / "notes.zarr"
    text.write_text("not a store")
    assert main(["report", str(text), "--out", str(tmp_path / "rep")]) == 2
    one_line_error(capsys, "not a railmc store")


def test_report_refuses_a_file_as_its_directory(small_store, tmp_path, capsys):
    target = tmp_path / "report.txt"
    target.write_text("keep me")
    assert main(["report", str(small_store), "--out", str(target)]) == 2
    one_line_error(capsys, re.escape(str(target)), "not a directory")
    assert target.read_text() == "keep me"


def test_study_file_not_utf8(tmp_path, capsys):
    path = tmp_path / "latin1.toml"
    path.write_bytes('name = "caf\xe9"\n[levels]\n"0.0" = 1\n'.encode("latin-1"))
    assert main(["run", str(path)]) == 2
    one_line_error(capsys, "latin1.toml", "UTF-8")


def test_simulate_warns_when_the_wheel_pulls_the_rail(tmp_path, capsys):
    # class 1 at 200 km/h: the linear contact goes into tension
    assert main(["simulate", "--track-class", "1", "--length", "20", "--seed", "3", "--speed-kmh", "200"]) == 0
    out = capsys.readouterr().out
    assert "negative" in out and "pull the rail" in out


def test_report_replaces_an_earlier_report_only_with_overwrite(small_store, tmp_path, monkeypatch, capsys,
                                                              figures_not_drawn):
    out = tmp_path / "report"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert main(["report", str(small_store), "--out", str(out)]) == 0  # other files: written beside them
    assert (out / "report.md").exists() and (out / "notes.txt").read_text() == "mine"
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    capsys.readouterr()
    with monkeypatch.context() as m:  # the refusal comes before the store is read
        m.setattr("railmc.reporting.report.as_results", lambda *a, **k: pytest.fail("the report was begun"))
        assert main(["report", str(small_store), "--out", str(out)]) == 2
    one_line_error(capsys, re.escape(str(out / "report.md")), "--overwrite")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    # a figure of an earlier report, alone: refused too, and nothing moved in
    lone = tmp_path / "lone"
    lone.mkdir()
    (lone / "profiles.png").write_bytes(b"an older figure")
    assert main(["report", str(small_store), "--out", str(lone)]) == 2
    one_line_error(capsys, re.escape(str(lone / "profiles.png")), "--overwrite")
    assert [p.name for p in lone.iterdir()] == ["profiles.png"]
    assert (lone / "profiles.png").read_bytes() == b"an older figure"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    (out / "report.md").write_text("stale")
    assert main(["report", str(small_store), "--out", str(out), "--overwrite"]) == 0
    assert (out / "report.md").read_text() != "stale" and (out / "notes.txt").read_text() == "mine"
