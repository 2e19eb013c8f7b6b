"""``railmc survey`` and ``railmc infer RECORDING``: the reading options, every check before the work, the
library's keywords spoken as flags, and a recording with a stop surveyed piece by piece (--split-at-gaps).

The refusals run with the cluster's start replaced by a failure: each must exit 2 with one line on stderr
before any cluster starts, writing nothing. The survey of a stop infers two short pieces on the session's
cluster (--scheduler), the only test here that infers.
"""
import re
import time

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from cli_errors import one_line_error

import railmc
import railmc.recording
import railmc.studies.cluster
import railmc.studies.line
from railmc.cli import EXIT_USAGE, build_parser, main
from railmc.cli.messages import cli_message
from railmc.cli.parser import subparser
from railmc.studies.line import LineRun, infer_pieces, line_profile, open_line, piece_path

#: the surveys' strip maps and pages are placeholders: these tests read the surveys' tables and text
pytestmark = pytest.mark.usefixtures("survey_figures_not_drawn")

#: The library's keywords, which a message of the command line must not name (it names the flags).
API_WORDS = re.compile(r"\b(split_at_gaps|max_gap|min_speed|max_acceleration|start_chainage|speed_kmh|speed_smoothing|"
                       r"(time|speed|position|acceleration)_units|overwrite)\b|\b\w+=(True\b|\s|$)")
UNITS = "time=s; acceleration=m s-2; speed=m/s"
N, DT, SPEED = 400, 0.002, 20.0


def write_csv(path, columns: dict, units: str = UNITS):
    with open(path, "w", encoding="utf-8", newline="") as fh:
        fh.write(f"# units: {units}\n")
        pd.DataFrame(columns).to_csv(fh, index=False, lineterminator="\n")
    return path


def good_columns():
    t = np.arange(N) * DT
    return {"time": t, "acceleration": np.sin(2 * np.pi * 7 * t), "speed": np.full(N, SPEED)}


@pytest.fixture(scope="module")
def d(tmp_path_factory):
    """The inputs of the refusals: good and bad recordings, a file where a directory belongs, a store."""
    d = tmp_path_factory.mktemp("reading")
    write_csv(d / "good.csv", good_columns())
    write_csv(d / "good.txt", good_columns())
    moving = {"time": good_columns()["time"], "acceleration": good_columns()["acceleration"],
              "position": SPEED * good_columns()["time"]}
    write_csv(d / "position.csv", moving, "time=s; acceleration=m s-2; position=m")
    stop = good_columns()
    stop["speed"][200:260] = 0.0
    write_csv(d / "stop.csv", stop)
    gap = good_columns()
    gap["time"][200:] += 1.0
    write_csv(d / "gap.csv", gap)
    columns = good_columns()
    stamps = np.datetime64("2024-05-01T06:30:00", "ns") + (columns["time"] * 1e9).round().astype("timedelta64[ns]")
    for name, time_column in (("stamps", pa.array(stamps)), ("ns", pa.array(stamps.astype(np.int64)))):
        pq.write_table(pa.table({"time": time_column, "acceleration": columns["acceleration"],
                                 "speed": columns["speed"]}), d / f"{name}.parquet")
    (d / "dir.csv").mkdir()
    for name in ("afile", "afile.zarr"):
        (d / name).write_text("a file, not a directory")
    (d / "bad.toml").write_text("bogus = 1.0\n")
    (d / "store.zarr").mkdir()
    return d


@pytest.fixture
def no_cluster(monkeypatch):
    """A cluster's start, or a line's, fails the test."""
    def fail(*args, **kwargs):
        pytest.fail("a cluster was started")

    monkeypatch.setattr(railmc.studies.line, "client_for", fail)
    monkeypatch.setattr(railmc.studies.cluster, "client_for", fail)
    monkeypatch.setattr("distributed.LocalCluster", fail)


#: A command line ({d}: the inputs' directory) and the one line it is refused with.
REFUSED = [
    ("survey {d}/good.csv --out {d}/afile", r"--out \S*afile is a file, not a directory$"),
    ("survey {d}/good.csv --out {d}/afile/survey", r"--out \S*afile/survey: \S*afile is a file, not a directory$"),
    ("survey {d}/dir.csv --out {d}/o", r"\S*dir\.csv is a directory, not a recording file$"),
    ("infer {d}/dir.csv --out {d}/o.zarr", r"\S*dir\.csv is a directory, not a recording file$"),
    ("survey {d}/none.csv --out {d}/o", r"no such file: '\S*none\.csv'$"),
    ("survey {d}/good.csv --out {d}/o --store {d}/afile", r"--store \S*afile is a file, not a line store"),
    ("infer {d}/good.csv --out {d}/afile.zarr", r"--out \S*afile\.zarr is a file, not a line store"),
    ("infer {d}/good.csv --out {d}/afile/line.zarr", r"line\.zarr: \S*afile is a file, not a directory$"),
    ("survey {d}/good.csv --out {d}/o --store {d}/store.zarr",
     r"store\.zarr exists: continue it with --resume, or replace it with --overwrite$"),
    ("survey {d}/good.csv --out {d}/o --vehicle {d}/none.toml", r"--vehicle: no such file: '\S*none\.toml'$"),
    ("survey {d}/good.csv --out {d}/o --track {d}/dir.csv", r"--track \S*dir\.csv is a directory, not a TOML"),
    ("survey {d}/good.csv --out {d}/o --vehicle {d}/bad.toml", r"bad\.toml: .*unknown field\(s\) \['bogus'\]"),
    ("survey {d}/good.csv --out {d}/o --time-units h", r"--time-units: invalid choice: 'h' \(choose from 's', 'ms'\)$"),
    ("survey {d}/good.csv --out {d}/o --max-gap 0", r"--max-gap: must be a finite number > 0, got '0'$"),
    ("survey {d}/good.csv --out {d}/o --start-chainage nan", r"--start-chainage: must be a finite number"),
    ("survey {d}/good.csv --out {d}/o --speed-smoothing -1", r"--speed-smoothing: must be a finite number >= 0, got "
                                                             r"'-1'$"),
    ("infer {d}/position.csv --out {d}/o.zarr --speed-smoothing 1",
     r"--speed-smoothing given, but the motion column is the position 'position': it smooths a speed column$"),
    ("infer {d}/good.csv --out {d}/o.zarr --format xlsx", r"--format: invalid choice: 'xlsx'"),
    ("survey {d}/good.txt --out {d}/o", r"suffix '\.txt': use one of .* or name the format with --format \(one"),
    ("survey {d}/good.csv --out {d}/o --position-column pos",
     r"no column 'pos' \(the position, named by --position-column\); the file's columns are"),
    ("survey {d}/good.csv --out {d}/o --position-units km",
     r"--position-units given, but the motion column is the speed 'speed'$"),
    ("survey {d}/stop.csv --out {d}/o", r"stop\.csv:\d+: data row 201: speed 0 m/s, below --min-speed 1 m/s \(a "
                                        r"stop\): cut the record there with --split-at-gaps, or lower --min-speed$"),
    ("infer {d}/gap.csv --out {d}/o.zarr", r"a gap of 1\.002 s since the previous row, more than --max-gap 0\.003 s "
                                           r".*with --split-at-gaps, or accept it with a larger --max-gap$"),
    ("survey {d}/gap.csv --out {d}/o --split-at-gaps",
     r"piece 1 \(data rows 201-400\) starts its positions at data row 201, after a gap of 1\.002 s in time, .*its "
     r"place on the chainage is unknown; give the position instead \(--position-column\), or cut the file at the "
     r"gap and survey each part with its own --start-chainage$"),
    ("survey {d}/good.csv --out {d}/o --max-acceleration 0.5",
     r"beyond --max-acceleration 0\.5 m s-2 .*or raise --max-acceleration$"),
    ("survey {d}/stamps.parquet --out {d}/o --time-units s",
     r"column 'time' \(the time\) holds timestamps \(datetime64\[ns\]\), which carry their own unit: give no time "
     r"units$"),
    # the timestamps of a logger read as nanoseconds taken for seconds: a line of 16 million km
    ("survey {d}/ns.parquet --out {d}/o --time-units s --acceleration-units g --speed-units m/s",
     r"ns\.parquet: the record covers 1\.596e\+07 km in 7\.98e\+08 s, more than the 2000 km of the longest line "
     r"railmc reads: check the time's units \(read as 's'\) and the speed's \(read as 'm/s'\)$"),
    ("survey {d}/ns.parquet --out {d}/o --acceleration-units g --speed-units m/s",
     r"no units for column 'time' \(the time\): give --time-units \(one of 's', 'ms'\)"),
]


@pytest.mark.parametrize("argv,pattern", REFUSED, ids=[a.replace("{d}/", "") for a, _ in REFUSED])
def test_every_refusal_comes_before_the_work_on_one_line_with_the_flags(d, no_cluster, capsys, argv, pattern):
    before = sorted(p.name for p in d.iterdir())
    t0 = time.perf_counter()
    assert main(argv.format(d=d).split()) == EXIT_USAGE
    print(f"\nrefused in {time.perf_counter() - t0:.2f} s")
    line = one_line_error(capsys, pattern)
    assert not API_WORDS.search(re.sub(r"--[\w-]+", "", line)), line
    assert sorted(p.name for p in d.iterdir()) == before  # nothing written: no --out, no store
    assert not any((d / "store.zarr").iterdir())


@pytest.mark.parametrize("argv", [["--store", "{d}/store.zarr"], ["--vehicle", "{d}/bad.toml"],
                                  ["--track", "{d}/none.toml"], ["--out", "{d}/afile"],
                                  ["--store", "{d}/afile"], ["--split-at-gaps", "--resume"]])
def test_outputs_and_model_files_are_refused_before_the_recording_is_read(d, no_cluster, monkeypatch, capsys, argv):
    monkeypatch.setattr(railmc.recording, "read_recording", lambda *a, **k: pytest.fail("the recording was read"))
    argv = [a.format(d=d) for a in argv]
    out = [] if "--out" in argv else ["--out", str(d / "o")]
    assert main(["survey", str(d / "good.csv"), *out, *argv]) == EXIT_USAGE
    one_line_error(capsys, re.escape(argv[-1]))
    assert not (d / "o").exists()


def test_the_reading_options_reach_read_recording(d, monkeypatch, capsys):
    """Each option as read_recording's keyword (its own allowed values, not a copy of them)."""
    seen = {}

    def read(path, **kwargs):
        seen.update(kwargs)
        raise railmc.DataFileError("read")

    monkeypatch.setattr(railmc.recording, "read_recording", read)
    assert main(["survey", str(d / "good.csv"), "--out", str(d / "o"), "--format", "csv", "--time-units", "ms",
                 "--acceleration-units", "m/s^2", "--speed-units", "km/h", "--spacing", "0.25", "--max-gap", "0.01",
                 "--min-speed", "0.5", "--max-acceleration", "80", "--split-at-gaps",
                 "--start-chainage", "-1000.5", "--speed-smoothing", "1.5",
                 "--units", "axle_box_acceleration_1=g; bogie_pitch_acceleration=rad  s-2"]) == 2
    assert seen == {"time": "time", "acceleration": "acceleration", "format": "csv", "time_units": "ms",
                    "acceleration_units": "m/s^2", "speed_units": "km/h", "spacing": 0.25, "max_gap": 0.01,
                    "units": {"axle_box_acceleration_1": "g", "bogie_pitch_acceleration": "rad s-2"},
                    "min_speed": 0.5, "max_acceleration": 80.0, "split_at_gaps": True, "start_chainage": -1000.5,
                    "speed_smoothing": 1.5}
    help_text = subparser(build_parser(), "survey").format_help()
    for role in railmc.recording.COLUMN_ROLES:
        units = railmc.recording.UNITS[role]
        assert f"--{role}-units" in help_text
        assert all(repr(u) in " ".join(help_text.split()) for u in units), role
    assert "{" + ",".join(railmc.recording.RECORDING_FORMATS) + "}" in help_text


def test_a_recording_named_by_format_is_read_as_one(d, no_cluster, capsys):
    # good.txt is a recording by --format; a simulation's .nc with --format is refused as a simulation's option
    assert main(["infer", str(d / "good.txt"), "--out", str(d / "o.zarr"), "--format", "csv",
                 "--position-column", "pos"]) == 2
    one_line_error(capsys, "no column 'pos'")


@pytest.mark.parametrize("text,expected", [
    ("x: cut the record there with split_at_gaps=True, or accept it with a larger max_gap=",
     "x: cut the record there with --split-at-gaps, or accept it with a larger --max-gap"),
    ("more than max_gap = 0.003 s (given)", "more than --max-gap 0.003 s (given)"),
    ("choose one with speed='speed' or position='position'",
     "choose one with --speed-column 'speed' or --position-column 'position'"),
    ("a exists: choose another output, or replace with --overwrite (overwrite=True)",
     "a exists: choose another output, or replace with --overwrite"),
    ("the limits were looked up for 150 km/h: pass speed_kmh or limits",
     "the limits were looked up for 150 km/h: pass --line-speed-kmh or limits"),
    ("segment_length (300 m) must exceed the overlap", "--segment-length (300 m) must exceed the overlap"),
    # quoted text, a file's name, words that are no option's, and apostrophes are left as they are
    ("rec.csv: got 'time=s; speed_units=1' in the recording's units (see track_quality_limits.toml)",
     "rec.csv: got 'time=s; speed_units=1' in the recording's units (see track_quality_limits.toml)"),
    ("the speed is low; inferred_profile has noise_level_estimate=3", "the speed is low; inferred_profile has "
                                                                        "noise_level_estimate=3"),
])
def test_the_library_s_keywords_become_the_sub_command_s_flags(text, expected):
    assert cli_message(text, subparser(build_parser(), "survey")) == expected


def test_a_simulate_message_is_left_as_it_is(tmp_path, capsys):
    assert main(["simulate", "--track-class", "9", "--length", "12", "--out", str(tmp_path / "s.nc")]) == 2
    assert "track_class" in one_line_error(capsys)


# -- the pieces of a recording: infer_pieces' checks -----------------------------------------------------------

def test_piece_path():
    assert piece_path("out/line.zarr", 3).as_posix() == "out/line_piece3.zarr"


@pytest.fixture(scope="module")
def pieces(tmp_path_factory):
    path = write_csv(tmp_path_factory.mktemp("pieces") / "stop.csv", {**good_columns(), "speed": np.where(
        (np.arange(N) >= 200) & (np.arange(N) < 260), 0.0, SPEED)})
    return railmc.read_recording(path, split_at_gaps=True)


def test_infer_pieces_refuses_before_any_cluster(pieces, tmp_path, no_cluster, monkeypatch):
    out = tmp_path / "line.zarr"
    assert [p.attrs["piece"] for p in pieces] == [0, 1]
    anonymous = pieces[0].copy()
    del anonymous.attrs["piece"]
    simulation = pieces[0].copy()
    del simulation.attrs["start"]
    for given, match in (([], "no pieces"), ([anonymous], "a piece has no 'piece' attr"),
                         ([simulation], "from a recording"), ([pieces[0], pieces[0]], r"pieces given twice: \[0, 0\]")):
        with pytest.raises(ValueError, match=match):
            infer_pieces(given, out)
    (tmp_path / "line_piece1.zarr").mkdir()
    with pytest.raises(railmc.StoreError, match="line_piece1.zarr exists: continue it with --resume"):
        infer_pieces(pieces, out)
    with pytest.raises(railmc.StoreError, match="no line store to resume at .*line_piece0.zarr"):
        infer_pieces(pieces, out, resume=True)
    import psutil

    class Little:
        available = 1000

    monkeypatch.setattr(psutil, "virtual_memory", lambda: Little)
    with pytest.raises(ValueError, match=r"a line of 0\.00796 km in 1 segments would need about .* GiB, more than"):
        infer_pieces(pieces[:1], tmp_path / "other.zarr")
    with pytest.raises(ValueError, match="a line of .* would need about"):
        railmc.infer_line(pieces[0], tmp_path / "other.zarr")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["line_piece1.zarr"]


def test_infer_pieces_runs_each_piece_into_its_store_on_one_cluster(pieces, tmp_path, monkeypatch):
    ran, clusters, progress = [], [], []

    class Cluster:
        pass

    import contextlib

    @contextlib.contextmanager
    def client_for(*args, **kwargs):
        clusters.append(args)
        yield Cluster()

    def infer_line(recording, out, *, client, resume, progress, **kwargs):
        ran.append((recording.attrs["piece"], out.name, type(client).__name__, resume))
        progress(1, 0, 2)
        progress(2, 1, 2)
        return LineRun(path=out, ran=[0, 1], failed={1: "failed"})

    monkeypatch.setattr(railmc.studies.line, "client_for", client_for)
    monkeypatch.setattr(railmc.studies.line, "infer_line", infer_line)
    monkeypatch.setattr(railmc.studies.line, "plan_segments", lambda *a, **k: railmc.studies.line.SegmentPlan(
        *(np.array([0, 1]),) * 4))
    runs = infer_pieces(pieces, tmp_path / "line.zarr", progress=lambda *a: progress.append(a))
    assert len(clusters) == 1
    assert ran == [(0, "line_piece0.zarr", "Cluster", False), (1, "line_piece1.zarr", "Cluster", False)]
    assert [r.path.name for r in runs] == ["line_piece0.zarr", "line_piece1.zarr"]
    # done, failed and total over the segments of both pieces
    assert progress == [(1, 0, 4), (2, 1, 4), (3, 1, 4), (4, 2, 4)]


# -- a recording with a stop, surveyed --------------------------------------------------------------------------

def stop_recording(path, simulation, n_stop=1000):
    """The simulation's recording (position column) with the train standing for ``n_stop`` rows at its middle."""
    railmc.write_recording(simulation, path.with_suffix(".tmp.csv"), motion="position", format="csv")
    df = pd.read_csv(path.with_suffix(".tmp.csv"), comment="#")
    t, a, x = df["time"].values, df["acceleration"].values, df["position"].values
    c, dt = len(t) // 2, t[1] - t[0]
    columns = {"time": np.r_[t[:c], t[c - 1] + dt * np.arange(1, n_stop + 1), t[c:] + n_stop * dt],
               "acceleration": np.r_[a[:c], np.zeros(n_stop), a[c:]],
               "position": np.r_[x[:c], np.full(n_stop, x[c - 1]), x[c:]]}
    write_csv(path, columns, "time=s; acceleration=m s-2; position=m")
    # the pieces' first and last rows: the rows next to the stop stand still over a step and are dropped
    return x, [(0, c - 2), (c, len(t) - 1)]


def test_a_recording_with_a_stop_is_surveyed_piece_by_piece_in_chainage(tmp_path, dask_client, capsys):
    simulation = railmc.add_noise(railmc.simulate(railmc.fra_profile(150.0, track_class=4, seed=3)), 0.03, seed=2)
    x, rows = stop_recording(tmp_path / "stop.csv", simulation)
    out, chainage = tmp_path / "survey", 25_000.0
    args = ["survey", str(tmp_path / "stop.csv"), "--out", str(out), "--split-at-gaps", "--start-chainage",
            str(chainage), "--segment-length", "90", "--settling", "10", "--scheduler", dask_client.scheduler.address]
    t0 = time.perf_counter()
    assert main(args) == 0
    print(f"\nsurvey of two pieces: {time.perf_counter() - t0:.1f} s")
    text = capsys.readouterr().out
    assert "2 pieces, 2 inferred" in text
    assert not (out / "line.zarr").exists()
    spans = [(chainage + x[first] - x[0], chainage + x[last] - x[0]) for first, last in rows]
    table = pd.read_csv(out / "segments.csv")
    for k, (start, end) in enumerate(spans):
        store = open_line(out / f"line_piece{k}.zarr")
        grid = store["x"].values
        spacing = float(store.attrs["recording_scan_spacing"])
        assert grid[0] == pytest.approx(start, abs=1e-6) and end - spacing < grid[-1] <= end + 1e-6
        assert (store["status"].values == "ok").all()
        line = line_profile(store)
        inferred = np.isfinite(line["inferred_profile"].values)
        assert not inferred[grid < start + 10.0 - 1e-6].any() and inferred[grid > start + 10.0 + spacing].all()
        # the piece's own survey, and its rows in the whole survey's table, inside the piece in chainage
        own = pd.read_csv(out / f"piece{k}" / "segments.csv")
        assert (out / f"piece{k}" / "strip_map.png").is_file() and (out / f"piece{k}" / "survey.md").is_file()
        mine = table[table["piece"] == k].drop(columns="piece").reset_index(drop=True)
        pd.testing.assert_frame_equal(mine, own)
        assert (mine["segment_start"] >= round(start, 1) - 0.05).all() and (mine["segment_end"] <= end + 0.05).all()
    assert sorted(set(table["piece"])) == [0, 1] and (np.diff(table["segment_start"]) > 0).all()
    # the stores are those of the pieces read by the library, placed at the start chainage
    read = railmc.read_recording(tmp_path / "stop.csv", split_at_gaps=True, start_chainage=chainage)
    for k, piece in enumerate(read):
        np.testing.assert_array_equal(open_line(out / f"line_piece{k}.zarr")["x"].values, piece["x"].values)
    # a second survey into the same place is refused before the recording is read
    assert main(args) == 2
    one_line_error(capsys, r"line_piece0\.zarr exists: continue it with --resume, or replace it with --overwrite$")


def test_the_logger_option_reaches_read_recording_and_a_bad_one_is_refused_on_one_line(d, monkeypatch, capsys):
    """``--logger FILE.toml``: LoggerParams fields, read before the recording; an unknown value names the allowed."""
    seen = {}

    def read(path, **kwargs):
        seen.update(kwargs)
        raise railmc.DataFileError("read")

    monkeypatch.setattr(railmc.recording, "read_recording", read)
    good = d / "logger.toml"
    good.write_text("order = 2\ncutoff_hz = 110.0\ndrift = \"none\"\n")
    assert main(["survey", str(d / "good.csv"), "--out", str(d / "o"), "--logger", str(good)]) == 2
    assert seen["logger"] == railmc.LoggerParams(order=2, cutoff_hz=110.0, drift="none")
    capsys.readouterr()
    bad = d / "bad_logger.toml"
    bad.write_text("filter = \"bessel\"\n")
    assert main(["infer", str(d / "good.csv"), "--out", str(d / "o.zarr"), "--logger", str(bad)]) == EXIT_USAGE
    one_line_error(capsys, r"--logger: .*bad_logger\.toml: LoggerParams\.filter must be one of \['butterworth', "
                           r"'none'\], got 'bessel'$")
