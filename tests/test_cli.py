"""The railmc command: simulate and infer, their outputs and their errors."""
import numpy as np
import pytest

from railmc.cli import main
from railmc.io import read_dataset


def test_simulate_writes_netcdf_and_zarr(tmp_path, capsys):
    for name in ("sim.nc", "sim.zarr"):
        out = tmp_path / name
        assert main(["simulate", "--track-class", "4", "--length", "12", "--seed", "1", "--out", str(out)]) == 0
        ds = read_dataset(out)
        assert ds.sizes["scan"] > 100 and "bogie_acceleration" in ds
        assert ds.attrs["track_class"] == 4
    text = capsys.readouterr().out
    assert "bogie accel." in text and "written" in text


def test_infer_reads_simulate_output(tmp_path, capsys):
    sim = tmp_path / "sim.nc"
    out = tmp_path / "inferred.nc"
    assert main(["simulate", "--length", "12", "--seed", "2", "--out", str(sim)]) == 0
    args = ["infer", str(sim), "--noise", "0.03", "--uncertainty", "0.05", "--seed", "3", "--out", str(out)]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "SSD error" in text and "iterations" in text and "wall time" in text
    result = read_dataset(out)
    assert np.isfinite(float(result["ssd_error"]))
    assert result["property_value"].sizes["property"] == 8
    # the same seed gives the same result
    again = tmp_path / "again.nc"
    assert main(args[:-1] + [str(again)]) == 0
    np.testing.assert_array_equal(read_dataset(again)["inferred_profile"], result["inferred_profile"])


@pytest.mark.parametrize("argv,match", [
    (["simulate", "--track-class", "9", "--length", "12"], "track_class"),
    (["simulate", "--length", "-5"], "length"),
    (["simulate", "--length", "12", "--out", "sim.txt"], "suffix|end in"),
])
def test_simulate_errors_exit_2_and_write_nothing(tmp_path, monkeypatch, capsys, argv, match):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert pytest.importorskip("re").search(match, capsys.readouterr().err)
    assert list(tmp_path.iterdir()) == []


def test_infer_errors_exit_2(tmp_path, capsys):
    assert main(["infer", str(tmp_path / "missing.nc")]) == 2
    sim = tmp_path / "sim.nc"
    assert main(["simulate", "--length", "12", "--out", str(sim)]) == 0
    out = tmp_path / "bad.nc"
    assert main(["infer", str(sim), "--properties", "kpw,bogus", "--uncertainty", "0.1", "--out", str(out)]) == 2
    assert "allowed" in capsys.readouterr().err
    assert not out.exists()


def test_report_refuses_what_is_not_a_store(tmp_path, capsys):
    (tmp_path / "fake.zarr").mkdir()
    assert main(["report", str(tmp_path / "fake.zarr"), "--out", str(tmp_path / "rep")]) == 2
    assert "not a railmc store" in capsys.readouterr().err
    assert not (tmp_path / "rep").exists()
    assert main(["report", str(tmp_path / "none.zarr"), "--out", str(tmp_path / "rep")]) == 2
