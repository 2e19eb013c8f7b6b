"""The survey's limits are checked before the work: ``railmc survey`` and ``railmc report LINE.zarr``.

A bad ``--limits`` file, a ``--line-speed-kmh`` that is not a finite number > 0 or that no band
covers, are refused (exit 2, one line) before the recording or line is read; a recording whose
top speed no band covers, right after it is read and before the first segment is inferred. The
recording is read for real (a tiny CSV); the inference and the line are replaced by recorders.
"""
import re
import time

import numpy as np
import pytest
import xarray as xr

import railmc
import railmc.recording
import railmc.recording.plausibility
import railmc.studies.line
from railmc.cli import EXIT_USAGE, main
from railmc.quality import LIMITS_FILE

#: the surveys' strip maps and pages are placeholders: these tests read the surveys' tables and text
pytestmark = pytest.mark.usefixtures("survey_figures_not_drawn")

#: Where the inference is cut short once reached: its message, read back from stderr.
REACHED = "the inference was reached"


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("cli_limits")
    t = np.arange(0.0, 4.0, 0.02)
    rows = "".join(f"{v:.2f},{1e-3 * np.sin(v):.6f},30.0\n" for v in t)  # 30 m/s = 108 km/h throughout
    (tmp / "rec.csv").write_text("# units: time=s; acceleration=m s-2; speed=m/s\ntime,acceleration,speed\n" + rows)
    text = LIMITS_FILE.read_text(encoding="utf-8")
    slow = text.replace("speed_above_kmh = 120.0", "speed_above_kmh = 80.0").replace(
        "speed_up_to_kmh = 160.0", "speed_up_to_kmh = 120.0")
    assert slow != text
    (tmp / "slow.toml").write_text(slow, encoding="utf-8")  # the one band moved to 80 < V <= 120 km/h
    (tmp / "overlap.toml").write_text(text + text[text.index("\n[[en_13848_5]]\n"):], encoding="utf-8")
    (tmp / "bad.toml").write_text("en_13848_5 = [\n", encoding="utf-8")
    xr.Dataset(attrs={"line_store_version": 1}).to_zarr(tmp / "line.zarr", consolidated=False)
    return tmp


@pytest.fixture
def work(monkeypatch):
    """Calls of the recording's reading, the inference and the line's reading, in order."""
    calls = []
    read = railmc.recording.read_recording

    def read_recording(*args, **kwargs):
        calls.append("read_recording")
        return read(*args, **kwargs)

    def infer_line(*args, **kwargs):
        calls.append("infer_line")
        raise railmc.StoreError(REACHED)

    def line_profile(store):
        calls.append("line_profile")
        speed = np.full(5, 30.0)  # 108 km/h, as the recording
        return xr.Dataset({"speed": ("x", speed)}, coords={"x": np.arange(5.0)})

    monkeypatch.setattr(railmc.recording, "read_recording", read_recording)
    monkeypatch.setattr(railmc.studies.line, "infer_line", infer_line)
    monkeypatch.setattr(railmc.studies.line, "line_profile", line_profile)
    # the recording is a flat stand-in: what is tested here is the order of the limits' checks
    monkeypatch.setattr(railmc.recording.plausibility, "check_plausibility",
                        lambda *a, **k: railmc.recording.plausibility.PlausibilityReport("rec.csv"))
    return calls


def run(argv, capsys):
    capsys.readouterr()
    start = time.perf_counter()
    code = main(argv)
    return code, time.perf_counter() - start, capsys.readouterr().err.strip().splitlines()


def survey(files, *options):
    return ["survey", str(files / "rec.csv"), "--out", str(files / "out"), *options]


def report(files, *options):
    return ["report", str(files / "line.zarr"), "--out", str(files / "report"), *options]


BEFORE_ANYTHING = [
    (["--line-speed-kmh", "0"], r"--line-speed-kmh must be a finite number > 0 \(km/h\), got 0$"),
    (["--line-speed-kmh=-5"], r"--line-speed-kmh must be a finite number > 0 \(km/h\), got -5$"),
    (["--line-speed-kmh", "nan"], r"--line-speed-kmh must be a finite number > 0"),
    (["--line-speed-kmh", "inf"], r"--line-speed-kmh must be a finite number > 0"),
    (["--line-speed-kmh", "500"], r"--line-speed-kmh 500: no EN 13848-5 band of railmc's track_quality_limits\.toml "
                                  r"covers it \(its bands: 120 < V <= 160 km/h\); give --limits FILE"),
    (["--line-speed-kmh", "100"], r"--line-speed-kmh 100: .*120 < V <= 160 km/h.*--limits FILE"),
    (["--limits", "{tmp}/missing.toml"], r"--limits: no such limits file: '.*missing\.toml'"),
    (["--limits", "{tmp}/bad.toml"], r"--limits: .*bad\.toml: not valid TOML"),
    (["--limits", "{tmp}/overlap.toml"], r"--limits: .*en_13848_5\[0\] \(120 < V <= 160 km/h\) and en_13848_5\[1\] "
                                         r"\(120 < V <= 160 km/h\) overlap"),
    (["--limits", "{tmp}/slow.toml", "--line-speed-kmh", "150"], r"--line-speed-kmh 150: .*slow\.toml.*"
                                                                   r"80 < V <= 120 km/h"),
]


@pytest.mark.parametrize("command", [survey, report], ids=["survey", "report"])
@pytest.mark.parametrize("options, message", BEFORE_ANYTHING, ids=[" ".join(o) for o, _ in BEFORE_ANYTHING])
def test_bad_limits_or_line_speed_are_refused_before_anything_is_read(files, work, capsys, command, options,
                                                                       message):
    code, seconds, err = run(command(files, *(o.format(tmp=files) for o in options)), capsys)
    assert code == EXIT_USAGE and len(err) == 1, err
    assert err[0].startswith(f"railmc {command.__name__}: error: "), err
    assert re.search(message, err[0]), err[0]
    assert work == [], f"refused after {work}"
    assert seconds < 5.0


def test_a_recording_no_band_covers_is_refused_before_the_first_segment(files, work, capsys):
    # 108 km/h, looked up for 110 km/h: railmc's file has 120 < V <= 160 km/h only
    code, seconds, err = run(survey(files), capsys)
    assert code == EXIT_USAGE and len(err) == 1, err
    assert "for 110 km/h, the line's maximum speed (108.0 km/h)" in err[0], err
    assert "120 < V <= 160 km/h" in err[0] and "--limits FILE" in err[0] and "--line-speed-kmh" in err[0], err
    assert work == ["read_recording"]
    assert seconds < 10.0
    # the same top speed, in a line store: refused once the line is read, before the survey is written
    code, _, err = run(report(files), capsys)
    assert code == EXIT_USAGE and len(err) == 1 and "for 110 km/h" in err[0] and "120 < V <= 160" in err[0], err
    assert work == ["read_recording", "line_profile"]


@pytest.mark.parametrize("options", [["--limits", "{tmp}/slow.toml"], ["--line-speed-kmh", "150"],
                                     ["--limits", "{tmp}/slow.toml", "--line-speed-kmh", "100"]])
def test_a_covered_speed_reaches_the_inference(files, work, capsys, options):
    code, _, err = run(survey(files, *(o.format(tmp=files) for o in options)), capsys)
    assert code == EXIT_USAGE and err == [f"railmc survey: error: {REACHED}"], err
    assert work == ["read_recording", "infer_line"]
