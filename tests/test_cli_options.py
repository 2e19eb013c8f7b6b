"""Every option of every sub-command either reaches the work or is refused (exit 2, one line naming it).

The options are walked from ``build_parser()``'s sub-parsers, so a new one cannot escape: it
needs a value in :data:`VALUES` (or is a switch or a choice) and every sub-command a branch in
:data:`BRANCHES`. The jobs (``simulate``, ``infer``, ``infer_line``, ``run_study``,
``write_report``, ``write_survey``, ...) are replaced by fakes that record their arguments; an
option reaches the work when the recorded calls differ from those of the same command without it.
"""
from __future__ import annotations

import argparse
import dataclasses
import re
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import xarray as xr

import railmc.history
import railmc.inference
import railmc.inference.calibration
import railmc.inference.measurement
import railmc.io
import railmc.model.irregularity
import railmc.recording
import railmc.recording.plausibility
import railmc.reporting.report
import railmc.reporting.survey
import railmc.simulation
import railmc.studies.line
import railmc.studies.line_study
import railmc.studies.runner
import railmc.studies.sensitivity
from railmc.cli import EXIT_USAGE, build_parser, main
from railmc.params import ContactParams, SimulationParams, TrackParams, VehicleParams
from railmc.studies.line import LineRun
from railmc.studies.runner import StudyRun

REPO = Path(__file__).resolve().parents[1]
ADDRESS = "tcp://127.0.0.1:1"

#: A non-default value of each option that takes one (switches and choices are found by themselves).
VALUES = {
    "track_class": "5", "length": "30", "seed": "7", "speed_kmh": "120", "noise": "0.05", "out": "{tmp}/other",
    "uncertainty": "0.1", "properties": "kpw", "evaluator": "brute", "channels": "bogie_acceleration,body_acceleration",
    "ends": "known", "regularisation": "gcv", "vehicle": "{tmp}/vehicle.toml", "track": "{tmp}/track.toml",
    "time_column": "t", "acceleration_column": "acc", "speed_column": "v", "position_column": "pos",
    "acceleration_units": "g", "spacing": "0.5", "segment_length": "300", "overlap": "150", "settling": "40",
    "scheduler": ADDRESS, "workers": "2", "connect_timeout": "3", "store": "{tmp}/other.zarr",
    "limits": "{tmp}/limits.toml", "line_speed_kmh": "140", "perturb_measurement": "1e-12",
    "sensitivity": "{tmp}/sens.zarr", "roundoff": "{tmp}/twin.zarr", "assumed_noise": "0.05", "solver": "dense",
    "band": "2,40", "max_gap": "0.01", "min_speed": "2", "max_acceleration": "100", "start_chainage": "1000",
    "until": "0.2", "max_tests": "40",
    "speed_smoothing": "1.5", "segment_start": "rest", "units": "axle_box_acceleration_1=g",
    "history": "{tmp}/history.sqlite", "line_name": "Down Main", "date": "2024-05-01", "vehicle_name": "DMU 101",
    "line": "Down Main", "since_date": "2024-01-01", "until_date": "2024-12-31", "chainage_from": "100",
    "chainage_to": "900", "export": "{tmp}/export.csv",
    "samples": "4", "property_uncertainty": "0.05", "risk": "0.2", "logger": "{tmp}/logger.toml",
    "trends": "{tmp}/trends",
    "calibration": "{tmp}/calibration.toml", "reference": "{tmp}/other_ref.csv", "odometer_scale": "0.995",
    "odometer_offset": "3.5", "scale_std": "0.002", "offset_std": "5",
}
#: A survey's history that the options of the history change.
SURVEY_HISTORY = ["--history", "{tmp}/history.sqlite", "--line-name", "Up Main", "--date", "2023-01-01"]
#: Options that act only beside another: given to the command with and without the option.
CONTEXT = {"evaluator": ["--method", "ce"], "band": ["--method", "double_integration"],
           "connect_timeout": ["--scheduler", ADDRESS], "max_tests": ["--until", "0.2"],
           **{dest: SURVEY_HISTORY for dest in ("line_name", "date", "vehicle_name", "replace")},
           "property_uncertainty": ["--samples", "4"], "risk": ["--samples", "4"]}
#: An output's suffix by branch, for --out.
OUT_SUFFIX = {"simulate": ".nc", "infer simulation": ".nc", "infer recording": ".zarr", "run study": ".zarr",
              "run line study": ".zarr", "sensitivity": ".zarr", "calibrate": ".toml"}
#: The branches of each sub-command: its arguments before any option.
BRANCHES = {
    "simulate": ("simulate", []),
    "infer simulation": ("infer", ["{tmp}/sim.nc", "--out", "{tmp}/inferred.nc"]),
    "infer recording": ("infer", ["{tmp}/rec.csv", "--out", "{tmp}/line.zarr"]),
    "survey": ("survey", ["{tmp}/rec.csv", "--out", "{tmp}/survey"]),
    "run study": ("run", [str(REPO / "studies" / "quick.toml")]),
    "run line study": ("run", [str(REPO / "studies" / "line.toml")]),
    "sensitivity": ("sensitivity", [str(REPO / "studies" / "quick.toml")]),
    "report study": ("report", ["{tmp}/study.zarr", "--out", "{tmp}/report"]),
    "report line": ("report", ["{tmp}/line_store.zarr", "--out", "{tmp}/report"]),
    "reproduce": ("reproduce", [str(REPO / "studies" / "quick.toml")]),
    "history": ("history", ["{tmp}/history.sqlite"]),
    "calibrate": ("calibrate", ["{tmp}/rec.csv", "--reference", "{tmp}/ref.csv", "--out",
                                "{tmp}/cal/calibration.toml"]),
}


def subparsers() -> dict[str, argparse.ArgumentParser]:
    action = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def options_of(command: str) -> list[argparse.Action]:
    return [a for a in subparsers()[command]._actions
            if a.option_strings and not isinstance(a, (argparse._HelpAction, argparse._VersionAction))]


def argv_for(branch: str, action: argparse.Action) -> list[str]:
    """The option with a value other than its default."""
    flag = action.option_strings[0]
    if isinstance(action, argparse._StoreTrueAction):
        return [flag]
    if action.dest in VALUES:
        value = VALUES[action.dest]
        if action.dest == "out" and branch in OUT_SUFFIX:
            value += OUT_SUFFIX[branch]
        return [flag, value]
    if action.choices:
        return [flag, next(str(c) for c in action.choices if c != action.default)]
    raise AssertionError(f"{flag}: give it a non-default value in VALUES")


CASES = [(branch, action.dest) for branch, (command, _) in BRANCHES.items() for action in options_of(command)]


def test_every_sub_command_has_a_branch_and_every_option_a_value():
    assert set(subparsers()) == {command for command, _ in BRANCHES.values()}
    for branch, (command, _) in BRANCHES.items():
        for action in options_of(command):
            assert argv_for(branch, action)


def _normalise(value):
    if isinstance(value, xr.Dataset):
        return ("Dataset", dict(value.sizes), sorted((k, repr(v)) for k, v in value.attrs.items()),
                sorted(value.data_vars))
    if isinstance(value, dict):
        return {k: _normalise(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_normalise(v) for v in value]
    if callable(value) and not isinstance(value, type):
        return "<callable>"
    return repr(value)


def _sim_dataset() -> xr.Dataset:
    n = 20
    attrs = railmc.simulation.params_attrs(VehicleParams(), TrackParams(), ContactParams(), SimulationParams())
    return xr.Dataset({"bogie_acceleration": ("scan", np.linspace(-1.0, 1.0, n)),
                       "contact_force": (("scan", "wheel"), np.full((n, 4), 8e4)),
                       "profile": ("scan", np.zeros(n))},
                      coords={"scan": np.arange(n), "x": ("scan", np.linspace(0.0, 10.0, n))},
                      attrs={**attrs, "contact_tension_scans": 0, "min_contact_force": 8e4})


def _result() -> xr.Dataset:
    return xr.Dataset({"inferred_profile_std": ("scan", np.full(10, 1e-4)), "regularisation_weight": 1.0,
                       "noise_level_estimate": ("channel", [0.03]), "phase_iterations": ("phase", [3, 4]),
                       "phase_converged": ("phase", [True, False])},
                      attrs={"first_profile_scan": 0, "last_profile_scan": 9, "channels": "bogie_acceleration",
                             "ends": "open", "regularisation": "ml", "wall_time": 0.1, "evaluator": "superposition"})


def _sensitivity() -> xr.Dataset:
    return xr.Dataset({"oat_rank": ("property", [1]), "owner": ("property", ["vehicle"]),
                       "oat_rms_difference": ("property", [0.1]), "oat_elasticity": ("property", [0.2]),
                       "sobol_S1": ("sobol_property", [0.5]), "sobol_S1_conf": ("sobol_property", [0.1]),
                       "sobol_ST": ("sobol_property", [0.6]), "sobol_ST_conf": ("sobol_property", [0.1])},
                      coords={"property": ["kpw"], "sobol_property": ["kpw"]},
                      attrs={"step": 0.1, "level": 0.1, "n_samples": 8})


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("options")
    _sim_dataset().to_netcdf(tmp / "sim.nc", engine="netcdf4")
    (tmp / "rec.csv").write_text("time,acceleration,speed\n0,0,40\n")
    (tmp / "vehicle.toml").write_text("mw = 1900.0\n")
    (tmp / "track.toml").write_text("mu_r = 61.0\n")
    (tmp / "logger.toml").write_text('filter = "butterworth"\norder = 2\ncutoff_hz = 110.0\n')
    shutil.copy(REPO / "railmc" / "data" / "track_quality_limits.toml", tmp / "limits.toml")
    xr.Dataset(attrs={"line_store_version": 1}).to_zarr(tmp / "line_store.zarr", consolidated=False)
    for name, step in (("ref.csv", 0.25), ("other_ref.csv", 0.5)):
        x = np.arange(40) * step
        pd.DataFrame({"x": x, "elevation": 1e-3 * np.sin(x)}).to_csv(tmp / name, index=False)
    _calibration().to_toml(tmp / "calibration.toml")
    return tmp


def _calibration():
    from railmc.inference.calibration import Calibration

    priors = {"gain.bogie_acceleration": (1.0, 0.05), "bias.bogie_acceleration": (0.0, 0.1),
              "odometer_scale": (1.0, 0.01), "odometer_offset": (0.0, 2.0)}
    return Calibration(VehicleParams(mb=5700.0), TrackParams(), ("bogie_acceleration",), {"bogie_acceleration": 1.02},
                       {"bogie_acceleration": 0.02}, 0.995, 1.5, priors=priors,
                       residual_rms={"bogie_acceleration": 0.05}, residual_fraction={"bogie_acceleration": 0.03})


@pytest.fixture
def work(monkeypatch, files):
    """The jobs replaced by fakes; returns the list of recorded calls."""
    calls = []
    elsewhere = files / "elsewhere"  # the fakes' outputs, away from the outputs the commands check
    elsewhere.mkdir(exist_ok=True)
    shutil.rmtree(files / "survey", ignore_errors=True)  # what a survey of pieces wrote itself (its segments.csv)

    def fake(name, result=None):
        def job(*args, **kwargs):
            calls.append((name, _normalise(list(args)), _normalise(kwargs)))
            return result(*args, **kwargs) if callable(result) else result
        return job

    def segments_csv(*args, **kwargs):
        path = elsewhere / "segments.csv"
        path.write_text("segment_start,segment_end,limit_class\n0,200,ok\n200,400,alert\n")
        return {"segments": path}

    def read_recording(*args, split_at_gaps=False, **kwargs):
        recording = xr.Dataset({"bogie_acceleration": ("scan", np.zeros(5)),
                                "body_acceleration": ("scan", np.zeros(5))},
                               coords={"scan": np.arange(5), "x": ("scan", np.linspace(0.0, 600.0, 5))},
                               attrs={"scan_spacing": 0.3})
        if not split_at_gaps:
            return recording
        return [recording.assign_attrs(piece=0, source_rows="1-5", position_origin="data row 1")]

    line_store = xr.Dataset({"status": ("segment", ["ok"]), "wall_time": ("segment", [1.0])},
                            coords={"x": ("scan", [0.0, 600.0])},
                            attrs={"segment_length": 600.0, "overlap": 120.0, "settling_length": 60.0})
    real_perturb = railmc.inference.perturb

    class History:
        """The history's reads and appends, recorded; a database of no pass."""

        def __init__(self, target, create=True):
            self.target = self.name = target

        def close(self):
            pass

        def find_pass(self, recording_sha256, line):
            return None

        def append(self, segments, info, replace=False):
            calls.append(("History.append", _normalise(segments.to_dict("list")), repr(info), replace))
            return 1

        def passes(self, **filters):
            """Two passes of one line on two dates (what --trends needs)."""
            calls.append(("History.passes", _normalise(filters)))
            table = pd.DataFrame({name: [None, None] for name in railmc.history.PASS_COLUMNS})
            return table.assign(pass_id=[1, 2], line="Up Main", date=pd.to_datetime(["2024-01-01", "2024-07-01"]),
                                max_speed_kmh=[140.0, 130.0], mean_speed_kmh=[130.0, 120.0], segments=[1, 1])

        def segments(self, **filters):
            calls.append(("History.segments", _normalise(filters)))
            return pd.DataFrame({"pass_id": [1, 2], "line": "Up Main", "date": pd.to_datetime(["2024-01-01",
                                                                                                "2024-07-01"]),
                                 "segment_start": 0.0, "segment_end": 200.0, "D1_std": [0.5, 0.6],
                                 "D1_max": [3.0, 3.5]})

        def export(self, path, **options):
            calls.append(("History.export", str(path), _normalise(options)))
            return path
    patches = {
        (railmc.simulation, "simulate"): fake("simulate", lambda *a, **k: _sim_dataset()),
        (railmc.model.irregularity, "fra_profile"): fake("fra_profile", "profile"),
        (railmc.inference.measurement, "add_noise"): fake("add_noise", lambda ds, **k: ds),
        (railmc.inference, "add_noise"): fake("add_noise", lambda ds, **k: ds),
        (railmc.inference, "perturb"): fake("perturb", real_perturb),
        (railmc.inference, "infer"): fake("infer", lambda *a, **k: _result()),
        (railmc.io, "read_dataset"): fake("read_dataset", lambda *a, **k: _sim_dataset()),
        (railmc.io, "write_dataset"): fake("write_dataset"),
        (railmc.recording, "write_recording"): fake("write_recording"),
        (railmc.recording, "read_recording"): fake("read_recording", read_recording),
        (railmc.recording.plausibility, "check_plausibility"): fake(
            "check_plausibility", lambda *a, **k: railmc.recording.plausibility.PlausibilityReport("rec.csv")),
        (railmc.studies.line, "infer_line"): fake("infer_line", lambda recording, out, **k: LineRun(path=out)),
        (railmc.studies.line, "infer_pieces"): fake("infer_pieces", lambda pieces, out, **k: [
            LineRun(path=railmc.studies.line.piece_path(out, p.attrs["piece"])) for p in pieces]),
        (railmc.studies.line, "open_line"): fake("open_line", line_store),
        (railmc.studies.line, "line_profile"): fake("line_profile", xr.Dataset({"speed": ("scan", [36.0, 38.0])})),
        (railmc.reporting.survey, "write_survey"): fake("write_survey", segments_csv),
        (railmc.studies.line_study, "run_line_study"): fake("run_line_study",
                                                            lambda study, **k: LineRun(path=Path(study.output))),
        (railmc.studies.runner, "run_study"): fake("run_study", lambda study, out=None, **k: StudyRun(path=out)),
        (railmc.studies.runner, "describe"): fake("describe", "described"),
        (railmc.studies.sensitivity, "run_sensitivity"): fake("run_sensitivity", "sensitivity.zarr"),
        (railmc.studies.sensitivity, "open_sensitivity"): fake("open_sensitivity", lambda *a: _sensitivity()),
        (railmc.reporting.report, "write_report"): fake("write_report",
                                                        lambda store, out, **k: Path(out) / "report.md"),
        (railmc.history, "History"): History,
        (railmc.inference.calibration, "calibrate"): fake("calibrate", lambda *a, **k: _calibration()),
        (railmc.inference.calibration.Calibration, "to_toml"): fake("Calibration.to_toml"),
        (railmc.inference.calibration.Calibration, "write_report"): fake("Calibration.write_report"),
    }
    for (module, name), replacement in patches.items():
        monkeypatch.setattr(module, name, replacement)
    return calls


def _run(argv, work, capsys):
    work.clear()
    capsys.readouterr()
    code = main(argv)
    return code, list(work), capsys.readouterr().err


@pytest.mark.parametrize("branch,dest", CASES, ids=[f"{b}:{d}" for b, d in CASES])
def test_an_option_reaches_the_work_or_is_refused(branch, dest, files, work, capsys):
    command, base = BRANCHES[branch]
    base = [command, *(a.format(tmp=files) for a in base)]
    action = next(a for a in options_of(command) if a.dest == dest)
    option = [a.format(tmp=files) for a in argv_for(branch, action)]
    context = [a.format(tmp=files) for a in CONTEXT.get(dest, [])]
    code, baseline, err = _run(base + context, work, capsys)
    if code == EXIT_USAGE:  # the context itself is refused here: the option alone
        context = []
        code, baseline, err = _run(base, work, capsys)
    assert code in (0, 1), f"{branch}: the command without {option[0]} fails: {err}"
    assert baseline, f"{branch}: no job called"
    code, calls, err = _run(base + context + option, work, capsys)
    if code == EXIT_USAGE:
        lines = err.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in err, err
        assert re.search(re.escape(option[0]), lines[0]), lines[0]
        assert calls == [], f"{option[0]} refused after the work started: {calls}"
    else:
        assert code in (0, 1), err
        assert calls != baseline, f"{branch}: {' '.join(option)} is accepted and ignored"


def test_a_recording_takes_the_regularisation_and_refuses_a_simulation_s_options(files, work, capsys):
    rec, line = str(files / "rec.csv"), str(files / "line.zarr")
    assert main(["infer", rec, "--out", line, "--regularisation", "1e-3"]) == 0
    settings = railmc.studies.line.LineSettings(regularisation=1e-3)
    assert [c for c in work if c[0] == "infer_line"][0][2]["settings"] == repr(settings)
    # the channels each segment stacks, of those the recording holds
    assert main(["infer", rec, "--out", line, "--channels", "bogie_acceleration", "--overwrite"]) == 0
    settings = railmc.studies.line.LineSettings(channels=("bogie_acceleration",))
    assert [c for c in work if c[0] == "infer_line"][-1][2]["settings"] == repr(settings)
    for argv, pattern in ((["--noise", "0.03"], "--noise.*simulation"), (["--method", "ce"], "least squares"),
                          (["--ends", "known"], "--ends.*open"), (["--regularisation", "discrepancy"], "noise level"),
                          (["--channels", "bogie_pitch_rate"], r"--channels: channels names \['bogie_pitch_rate'\], "
                                                               r"which the recording does not hold; it holds "
                                                               r"\['bogie_acceleration', 'body_acceleration'\]"),
                          (["--channels", "nope"], r"--channels nope: unknown channel")):
        capsys.readouterr()
        assert main(["infer", rec, "--out", line, *argv]) == EXIT_USAGE
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and re.search(pattern, lines[0]), lines


def test_reproduce_replaces_its_report(files, work):
    assert main(["reproduce", str(REPO / "studies" / "quick.toml")]) == 0
    reports = [c for c in work if c[0] == "write_report"]
    assert len(reports) == 1 and reports[0][2]["overwrite"] == "True"


def test_the_survey_prints_the_limits_segment_length(files, work, capsys):
    limits = files / "limits_100.toml"
    limits.write_text((files / "limits.toml").read_text().replace("std_segment_length_m = 200.0",
                                                                    "std_segment_length_m = 100.0"))
    capsys.readouterr()
    assert main(["report", str(files / "line_store.zarr"), "--out", str(files / "r100"), "--limits", str(limits),
                 "--line-speed-kmh", "140"]) == 0
    assert "2 of 100 m" in capsys.readouterr().out
    assert main(["report", str(files / "line_store.zarr"), "--out", str(files / "r200")]) == 0
    assert "2 of 200 m" in capsys.readouterr().out
    # a limits file alone is looked up for the line's top speed (38 m/s: 136.8 km/h, within 120 < V <= 160)
    assert main(["report", str(files / "line_store.zarr"), "--out", str(files / "r100b"), "--limits",
                 str(limits)]) == 0
    assert "2 of 100 m" in capsys.readouterr().out


def test_a_limits_file_alone_is_looked_up_for_the_line_s_top_speed(files, work, capsys):
    limits = files / "limits_slow.toml"
    text = (files / "limits.toml").read_text()
    limits.write_text(text.replace("speed_above_kmh = 120.0", "speed_above_kmh = 130.0"))
    # 150 km/h is covered, the line's 136.8 km/h too: no refusal, and the limits are the file's
    assert main(["report", str(files / "line_store.zarr"), "--out", str(files / "slow"), "--limits",
                 str(limits)]) == 0
    limits.write_text(text.replace("speed_above_kmh = 120.0", "speed_above_kmh = 140.0"))
    capsys.readouterr()
    work.clear()
    assert main(["report", str(files / "line_store.zarr"), "--out", str(files / "slow2"), "--limits",
                 str(limits)]) == EXIT_USAGE
    err = capsys.readouterr().err.strip().splitlines()
    # the line's 140 km/h is not above the file's one band: refused naming it, before the survey is written
    assert len(err) == 1 and "for 140 km/h" in err[0] and "140 < V <= 160 km/h" in err[0], err
    assert "--limits FILE" in err[0] and "--line-speed-kmh" in err[0], err
    assert [c[0] for c in work] == ["line_profile"]


def test_line_settings_of_another_regularisation_are_another_fingerprint():
    a, b = railmc.studies.line.LineSettings(), railmc.studies.line.LineSettings(regularisation="gcv")
    assert a.to_attrs() != b.to_attrs() and dataclasses.replace(b, regularisation="ml") == a
    with pytest.raises(ValueError, match="regularisation"):
        railmc.studies.line.LineSettings(regularisation="magic")
