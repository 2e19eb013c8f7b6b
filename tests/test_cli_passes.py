"""``railmc survey PASSES.toml --out DIR``: a manifest of repeated passes, fused and surveyed."""
import numpy as np
import pandas as pd
import pytest
import xarray as xr
from cli_errors import one_line_error

import railmc
from railmc.cli import main
from railmc.quality.repeatability import REPEATABILITY_COLUMNS, pass_repeatability

#: Two passes of one line: (axle spacing (m), speed (km/h), where the recording starts on it (m)).
PASSES = ((3.0, 150.0, 20.0), (2.5, 130.0, 31.37))
LENGTH = 130.0


@pytest.fixture(scope="module")
def manifest(tmp_path_factory):
    folder = tmp_path_factory.mktemp("passes")
    profile = railmc.fra_profile(200.0, track_class=4, seed=3)
    starts = []
    for i, (lb, kmh, cut) in enumerate(PASSES):
        sim = railmc.simulate(profile, vehicle=railmc.VehicleParams(Lb=lb),
                              sim=railmc.SimulationParams(speed=kmh / 3.6))
        noisy = railmc.add_noise(sim, 0.03, seed=300 + i)
        x = sim["x"].values
        a, b = (int(k) for k in np.searchsorted(x, [cut, cut + LENGTH]))
        railmc.write_recording(noisy.isel(scan=slice(a, b)), folder / f"pass{i}.csv")
        starts.append(float(x[a]))
    (folder / "car_b.toml").write_text("Lb = 2.5\n")
    path = folder / "passes.toml"
    path.write_text('[[pass]]\nfile = "pass0.csv"\ndate = "2026-01-05"\n\n'
                    '[[pass]]\nfile = "pass1.csv"\ndate = "2026-02-05"\nname = "february"\nvehicle = "car_b.toml"\n')
    return path, starts


def test_a_manifest_of_passes_is_fused_and_surveyed(manifest, tmp_path, capsys):
    path, starts = manifest
    out = tmp_path / "survey"
    assert main(["survey", str(path), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "2 passes fused" in printed and "february" in printed
    for name in ("segments.csv", "strip_map.png", "survey.md", "passes.csv", "repeatability.csv", "passes.nc"):
        assert (out / name).is_file(), name
    table = pd.read_csv(out / "passes.csv")
    assert list(table["pass"]) == ["pass0", "february"] and list(table["date"]) == ["2026-01-05", "2026-02-05"]
    assert list(table["wheelbase_m"]) == [3.0, 2.5]  # the second pass's own vehicle file
    assert abs(table["offset_m"][1] - (starts[1] - starts[0])) < 0.05
    segments = pd.read_csv(out / "segments.csv")
    assert len(segments) >= 1 and segments["segment_start"][0] == pytest.approx(0.0, abs=0.1)
    with xr.open_dataset(out / "passes.nc") as fused:
        assert fused["pass_profile"].dims == ("pass", "x")
        fused = fused.load()
    expected = pass_repeatability(fused)
    # 130 m passes cover no 200 m segment whole: compared over 15 m segments instead, two good passes agree (too short
    # for a coherence: tests/quality/test_repeatability.py checks it)
    short = pass_repeatability(fused, segment_length=15.0)
    both = short[short["passes"] == 2]
    assert len(both) >= 2 and both["max_difference"].max() < 3.2 and both["within_tolerance"].all()  # mm
    # repeatability: the table of the passes' own profiles, and its section of survey.md
    repeat = pd.read_csv(out / "repeatability.csv")
    assert list(repeat.columns) == list(REPEATABILITY_COLUMNS)
    assert list(repeat["passes"]) == list(expected["passes"]) and (repeat["passes"] < 2).all()
    md = (out / "survey.md").read_text(encoding="utf-8")
    assert "## Repeatability between the passes" in md and "No segment is covered by two passes" in md
    assert md.index("## Repeatability") < md.index("## Files") and "[passes.nc](passes.nc)" in md
    # a second run refuses to overwrite
    assert main(["survey", str(path), "--out", str(out)]) == 2
    one_line_error(capsys, "exists: replace it with --overwrite")


@pytest.mark.parametrize("text,match", [
    ("", r"pass: give at least one \[\[pass\]\] table"),
    ('[[pass]]\nfile = "missing.csv"\n', r"pass\[0\]\.file: no such file"),
    ('[[pass]]\nfile = "pass0.csv"\nspeed = 3\n', r"pass\[0\]: unknown key\(s\) \['speed'\]"),
    ('[[pass]]\nfile = "pass0.csv"\nvehicle = "none.toml"\n', r"pass\[0\]\.vehicle: no such file"),
    ('[[pass]]\nfile = "pass0.csv"\n[[pass]]\nfile = "pass0.csv"\n', "pass names must be distinct"),
    ('lines = 3\n[[pass]]\nfile = "pass0.csv"\n', r"unknown key\(s\) \['lines'\]"),
    ('channels = "bogie_acceleration"\n[[pass]]\nfile = "pass0.csv"\n', "channels must be a list"),
    ("[[pass]\n", "not a TOML manifest"),
])
def test_a_bad_manifest_is_refused_naming_the_field(manifest, tmp_path, capsys, text, match):
    path, _ = manifest
    bad = path.parent / "bad.toml"
    bad.write_text(text)
    assert main(["survey", str(bad), "--out", str(tmp_path / "out")]) == 2
    one_line_error(capsys, match)
    assert not (tmp_path / "out").exists()


def test_a_single_recording_s_options_are_refused_for_a_manifest(manifest, tmp_path, capsys):
    path, _ = manifest
    assert main(["survey", str(path), "--out", str(tmp_path / "out"), "--samples", "4"]) == 2
    one_line_error(capsys, "--samples: for a single recording's survey")
