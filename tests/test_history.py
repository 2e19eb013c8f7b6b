"""The history of surveyed passes against a real SQLite file: append, refuse a duplicate, replace, filter, export,
extra columns, atomic appends, the schema's version; ``railmc history``, and ``railmc survey --history``'s refusals
before any work.

The oracles are the frames appended (pandas filtering them for the filters), the file's bytes hashed here, and the
database read with Python's own ``sqlite3`` module, not through the code under test. The survey that appends a real
pass is tested beside the line it surveys (tests/studies/test_line.py).
"""
import datetime as dt
import hashlib
import io
import json
import re
import sqlite3

import numpy as np
import pandas as pd
import pytest
import xarray as xr
from cli_errors import one_line_error

import railmc
import railmc.recording
import railmc.recording.plausibility
import railmc.studies.line
from railmc import DuplicatePassError, History, HistoryError, PassInfo
from railmc.cli import EXIT_USAGE, main
from railmc.history import SCHEMA_VERSION, SEGMENT_COLUMNS, file_sha256, params_fingerprint, recording_date
from railmc.provenance import git_commit

#: the surveys' strip maps and pages are placeholders: these tests read the surveys' tables and text
pytestmark = pytest.mark.usefixtures("survey_figures_not_drawn")

#: Columns a later survey adds (issue 19, item 2), none of them a typed column of the history.
EXTRA = ("P_alert", "P_intervention", "P_immediate_action", "D1_std_lo", "D1_std_hi", "en13848_6_class")


def segments_table(n: int, start: float = 0.0, seed: int = 0, extra: bool = True) -> pd.DataFrame:
    """A survey's segments as pandas reads them from a ``segments.csv`` (200 m, the last shorter), made-up values."""
    rng = np.random.default_rng(seed)
    ends = np.minimum(start + 200.0 * np.arange(1, n + 1), start + 200.0 * (n - 1) + 35.4)
    d1 = np.round(rng.uniform(0.3, 3.0, n), 3)
    table = pd.DataFrame({
        "segment_start": np.round(start + 200.0 * np.arange(n), 1), "segment_end": np.round(ends, 1),
        "D1_std": d1, "D2_std": np.round(rng.uniform(0.5, 4.0, n), 3),
        "D1_max": np.round(3 * d1, 3), "D2_max": np.round(rng.uniform(1.0, 9.0, n), 3),
        "limit_class": rng.choice(["ok", "alert", "intervention", "immediate_action"], n),
        "chord_max": np.round(rng.uniform(1.0, 20.0, n), 3), "profile_std": np.round(rng.uniform(0.1, 1.0, n), 3),
        "inferred_fraction": np.r_[0.95, np.ones(n - 1)],
    })
    table.loc[n // 2, "D2_std"] = np.nan  # an empty cell
    if extra:
        p = np.sort(rng.uniform(0, 1, (n, 3)), axis=1)[:, ::-1]
        table["P_alert"], table["P_intervention"], table["P_immediate_action"] = p.T
        table["D1_std_lo"], table["D1_std_hi"] = d1 - 0.1 - rng.uniform(0, 0.1, n) / 3, d1 + 1 / 3
        table["en13848_6_class"] = rng.choice(list("ABCDE"), n).astype(object)
        table.loc[0, "en13848_6_class"] = np.nan
    return pd.read_csv(io.StringIO(table.to_csv(index=False)))


@pytest.fixture
def recordings(tmp_path):
    """Three small files standing for recordings: what names a pass is their bytes' checksum."""
    paths = []
    for k in range(3):
        path = tmp_path / f"rec{k}.csv"
        path.write_text(f"# a recording\ntime,acceleration,speed\n0,{k},30\n", encoding="utf-8")
        paths.append(path)
    return paths


def info(path, line="Down Main", date="2024-05-01", **fields):
    return PassInfo(line=line, date=date, recording_sha256=hashlib.sha256(path.read_bytes()).hexdigest(),
                    recording=path.name, **fields)


def rows(db, sql):
    with sqlite3.connect(db) as conn:
        return conn.execute(sql).fetchall()


def own_columns(frame, appended):
    """The frame's segment columns, as the appended table had them."""
    return frame[list(appended.columns)].reset_index(drop=True)


def test_a_pass_appended_reads_back_as_it_was_with_its_extra_columns(tmp_path, recordings):
    db = tmp_path / "history.sqlite"
    table = segments_table(6).assign(piece=[0, 0, 0, 1, 1, 1])  # a survey of pieces (--split-at-gaps) numbers them
    vehicle = railmc.VehicleParams(Lb=2.5)
    with History(db) as history:
        pass_id = history.append(table, info(recordings[0], vehicle_name="DMU 101", vehicle=vehicle,
                                             mean_speed_kmh=120.5, max_speed_kmh=150.0,
                                             info={"limits": None, "segment_length": 600.0}))
        back = history.segments()
        passes = history.passes()
    assert back["pass_id"].tolist() == [pass_id] * 6 and back["segment"].tolist() == list(range(6))
    assert (back["line"] == "Down Main").all() and (back["date"] == pd.Timestamp("2024-05-01")).all()
    assert (back["vehicle_name"] == "DMU 101").all()
    pd.testing.assert_frame_equal(own_columns(back, table), table)
    assert back["piece"].dtype == np.int64
    assert len(passes) == 1
    row = passes.iloc[0]
    assert row["recording_sha256"] == hashlib.sha256(recordings[0].read_bytes()).hexdigest()
    assert row["recording"] == "rec0.csv" and row["segments"] == 6
    assert row["mean_speed_kmh"] == 120.5 and row["max_speed_kmh"] == 150.0
    assert row["vehicle"] == vehicle.to_dict() and row["vehicle"]["Lb"] == 2.5
    assert row["vehicle_fingerprint"] == params_fingerprint(vehicle) != params_fingerprint(railmc.VehicleParams())
    assert row["railmc_version"] == railmc.__version__
    assert row["git_commit"] == git_commit()
    assert row["info"] == {"limits": None, "segment_length": 600.0}
    # in the file: the typed columns in their own columns, the later survey's in the JSON column, by name
    stored = rows(db, "SELECT segment, segment_start, D1_std, limit_class, extra FROM railmc_segments ORDER BY segment")
    assert [r[1] for r in stored] == table["segment_start"].tolist()
    assert [r[2] for r in stored] == table["D1_std"].tolist()
    assert [r[3] for r in stored] == table["limit_class"].tolist()
    extra = [json.loads(r[4]) for r in stored]
    assert all(set(e) == set(EXTRA) for e in extra)
    assert [e["P_alert"] for e in extra] == table["P_alert"].tolist()  # floats kept to the bit
    assert extra[0]["en13848_6_class"] is None
    assert rows(db, "SELECT schema_version FROM railmc_history_schema") == [(SCHEMA_VERSION,)]


def test_the_typed_columns_are_those_of_todays_segments_csv():
    from railmc.reporting.survey import CSV_COLUMNS

    assert set(CSV_COLUMNS) <= set(SEGMENT_COLUMNS)
    assert not set(EXTRA) & set(SEGMENT_COLUMNS)


def test_the_same_pass_twice_is_refused_and_replaced_only_when_asked(tmp_path, recordings):
    db = tmp_path / "history.sqlite"
    first, second = segments_table(4, seed=1), segments_table(5, seed=2, extra=False)
    history = History(db)
    pass_id = history.append(first, info(recordings[0]))
    before = rows(db, "SELECT * FROM railmc_segments")
    with pytest.raises(DuplicatePassError, match=r"rec0\.csv .*pass 1 of line 'Down Main'.*replace=True") as caught:
        history.append(second, info(recordings[0], date="2024-06-01"))
    assert caught.value.pass_id == pass_id
    assert rows(db, "SELECT * FROM railmc_segments") == before
    assert rows(db, "SELECT count(*) FROM railmc_passes") == [(1,)]
    # the same recording on another line is another pass; another recording on the same line too
    assert history.append(second, info(recordings[0], line="Up Main")) == 2
    assert history.append(second, info(recordings[1])) == 3
    assert history.find_pass(info(recordings[0]).recording_sha256, "Down Main") == pass_id
    # replaced: its segments are the new ones, its old ones gone, under a new id (never reused)
    new_id = history.append(second, info(recordings[0], date="2024-06-01"), replace=True)
    assert new_id == 4
    passes = history.passes(line="Down Main")
    assert passes["pass_id"].tolist() == [3, 4]
    assert passes.set_index("pass_id").loc[4, "date"] == pd.Timestamp("2024-06-01")
    back = history.segments(line="Down Main")
    pd.testing.assert_frame_equal(own_columns(back[back["pass_id"] == 4], second), second)
    assert rows(db, "SELECT count(*) FROM railmc_segments WHERE pass_id = 1") == [(0,)]
    assert rows(db, "SELECT count(*) FROM railmc_segments") == [(15,)]


def test_an_append_that_fails_midway_leaves_the_history_as_it_was(tmp_path, recordings):
    """The database refuses the last segment (a trigger): the pass's row, written before, and the replaced pass's
    removal are rolled back with it."""
    db = tmp_path / "history.sqlite"
    history = History(db)
    history.append(segments_table(3), info(recordings[0]))
    before = {t: rows(db, f"SELECT * FROM {t}") for t in ("railmc_passes", "railmc_segments")}
    with sqlite3.connect(db) as conn:
        conn.execute("CREATE TRIGGER refuse BEFORE INSERT ON railmc_segments WHEN NEW.segment_start = 800.0 "
                     "BEGIN SELECT RAISE(ABORT, 'refused by the test'); END")
    for replace in (False, True):
        with pytest.raises(Exception, match="refused by the test"):
            history.append(segments_table(5, seed=3), info(recordings[0 if replace else 1]), replace=replace)
        assert {t: rows(db, f"SELECT * FROM {t}") for t in before} == before


@pytest.mark.parametrize("bad, message", [
    ({"D1_std": ["a", "b", "c"]}, r"column 'D1_std' must hold numbers"),
    ({"limit_class": [1.0, 2.0, 3.0]}, r"column 'limit_class' must hold text"),
    ({"P_alert": [0.1, np.inf, 0.2]}, r"column 'P_alert' holds inf"),
    ({"segment": [0, 1, 2]}, r"\['segment'\] are names the history keeps"),
    ({"when": [pd.Timestamp("2024-01-01")] * 3}, r"column 'when' holds a Timestamp"),
])
def test_a_column_the_history_cannot_keep_is_refused_naming_it(tmp_path, recordings, bad, message):
    db = tmp_path / "history.sqlite"
    table = segments_table(3, extra=False)
    for name, values in bad.items():
        table[name] = values
    history = History(db)
    with pytest.raises(ValueError, match=message):
        history.append(table, info(recordings[0]))
    assert rows(db, "SELECT count(*) FROM railmc_passes") == [(0,)]
    with pytest.raises(ValueError, match="no 'segment_end'"):
        history.append(table[["segment_start"]], info(recordings[0]))


def test_filters_by_line_dates_and_chainage(tmp_path, recordings):
    history = History(tmp_path / "history.sqlite")
    appended = [("Down Main", "2024-03-01", segments_table(5, seed=4)),
                ("Down Main", "2024-05-01", segments_table(6, start=100.0, seed=5, extra=False)),
                ("Up Main", "2024-04-15", segments_table(4, seed=6))]
    for path, (line, date, table) in zip(recordings, appended):
        history.append(table, info(path, line=line, date=date))
    every = pd.concat([t.assign(line=line, date=pd.Timestamp(date)) for line, date, t in appended],
                      ignore_index=True)

    def expected(line=None, since=None, until=None, low=None, high=None):
        keep = np.ones(len(every), bool)
        if line is not None:
            keep &= every["line"] == line
        if since is not None:
            keep &= every["date"] >= pd.Timestamp(since)
        if until is not None:
            keep &= every["date"] <= pd.Timestamp(until)
        if low is not None:
            keep &= every["segment_end"] > low
        if high is not None:
            keep &= every["segment_start"] < high
        return every[keep].sort_values(["date", "segment_start"], kind="stable").reset_index(drop=True)

    cases = [{}, {"line": "Down Main"}, {"since": "2024-04-01"}, {"until": dt.date(2024, 4, 15)},
             {"line": "Down Main", "since": "2024-03-02", "until": "2024-12-31"},
             {"low": 350.0, "high": 700.0}, {"line": "Up Main", "low": 600.0}, {"high": 100.0},
             {"line": "Nowhere"}]
    for case in cases:
        chainage = (case.get("low"), case.get("high")) if "low" in case or "high" in case else None
        got = history.segments(line=case.get("line"), since=case.get("since"), until=case.get("until"),
                               chainage=chainage)
        want = expected(**case)
        assert len(got) == len(want), case
        for name in ("line", "segment_start", "segment_end", "D1_std", "limit_class"):
            assert got[name].tolist() == want[name].tolist(), (case, name)
        assert got["date"].tolist() == want["date"].tolist(), case
        passes = history.passes(line=case.get("line"), since=case.get("since"), until=case.get("until"))
        assert set(passes["pass_id"]) >= set(got["pass_id"]), case
    # a pass without the extra columns has NaN in them; the columns come in the order of first appearance
    both = history.segments(line="Down Main")
    assert list(both.columns[5:]) == list(appended[0][2].columns)
    assert both.loc[both["date"] == pd.Timestamp("2024-05-01"), list(EXTRA)].isna().all().all()
    with pytest.raises(ValueError, match=r"since \(2024-05-02\) is after until \(2024-05-01\)"):
        history.segments(since="2024-05-02", until="2024-05-01")
    with pytest.raises(ValueError, match="since must be a date YYYY-MM-DD"):
        history.passes(since="1 May 2024")
    with pytest.raises(ValueError, match="chainage from"):
        history.segments(chainage=(500.0, 100.0))


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_an_export_reads_back_as_appended(tmp_path, recordings, suffix):
    history = History(tmp_path / "history.sqlite")
    tables = [segments_table(5, seed=7), segments_table(3, start=1000.0, seed=8)]
    for path, table, date in zip(recordings, tables, ("2024-05-01", "2024-06-01")):
        history.append(table, info(path, date=date))
    out = tmp_path / f"segments{suffix}"
    assert history.export(out, segments=True) == out
    read = pd.read_csv(out) if suffix == ".csv" else pd.read_parquet(out)
    assert read["date"].astype(str).str[:10].tolist() == ["2024-05-01"] * 5 + ["2024-06-01"] * 3
    for k, table in enumerate(tables):
        mine = read[read["pass_id"] == k + 1]
        pd.testing.assert_frame_equal(own_columns(mine, table), table, check_dtype=suffix == ".parquet")
    passes = tmp_path / f"passes{suffix}"
    history.export(passes)
    listed = pd.read_csv(passes) if suffix == ".csv" else pd.read_parquet(passes)
    assert listed["recording"].tolist() == ["rec0.csv", "rec1.csv"]
    assert json.loads(listed["provenance"].iloc[0])["versions"]["railmc"] == railmc.__version__
    with pytest.raises(FileExistsError, match="overwrite=True"):
        history.export(out, segments=True)
    history.export(out, segments=True, overwrite=True, chainage=(None, 500.0))
    assert len(pd.read_csv(out) if suffix == ".csv" else pd.read_parquet(out)) == 3
    with pytest.raises(ValueError, match=r"\.csv \(CSV\), \.parquet \(Parquet\), got '.*out\.xlsx'"):
        history.export(tmp_path / "out.xlsx")
    assert not (tmp_path / "out.xlsx").exists()


def test_a_database_that_is_not_a_history_of_this_version_is_refused(tmp_path, recordings):
    missing = tmp_path / "missing.sqlite"
    with pytest.raises(HistoryError, match="no such history database"):
        History(missing, create=False)
    assert not missing.exists()
    other = tmp_path / "other.sqlite"
    with sqlite3.connect(other) as conn:
        conn.execute("CREATE TABLE things (a INTEGER)")
    with pytest.raises(HistoryError, match="holds no railmc history"):
        History(other, create=False)
    db = tmp_path / "history.sqlite"
    History(db).append(segments_table(2), info(recordings[0]))
    with sqlite3.connect(db) as conn:
        conn.execute("UPDATE railmc_history_schema SET schema_version = ?", (SCHEMA_VERSION + 1,))
    with pytest.raises(HistoryError, match=f"schema version {SCHEMA_VERSION + 1}, written by a later railmc"):
        History(db)
    text = tmp_path / "notes.sqlite"
    text.write_text("not a database\n" * 100, encoding="utf-8")
    with pytest.raises(HistoryError, match="cannot be read as a database"):
        History(text)
    assert History(f"sqlite:///{tmp_path / 'by_url.sqlite'}").url.endswith("by_url.sqlite")
    with pytest.raises(HistoryError, match="not a database URL"):
        History("nosuchdialect://somewhere/db")
    # a server's URL is passed on as it is (no server here: refused, its password left out of the message)
    with pytest.raises(HistoryError, match=r"postgresql://bob:\*\*\*@127\.0\.0\.1:1/rail") as caught:
        History("postgresql://bob:secret@127.0.0.1:1/rail", create=False)
    assert "secret" not in str(caught.value)


def test_a_pass_s_date_is_the_recording_s_when_it_states_one(tmp_path):
    t = pd.date_range("2024-05-01 23:59:58", periods=400, freq="10ms")
    frame = pd.DataFrame({"time": t, "acceleration": np.sin(np.arange(400) / 5.0), "speed": 30.0})
    frame.to_parquet(tmp_path / "stamped.parquet")
    recording = railmc.read_recording(tmp_path / "stamped.parquet", acceleration_units="m s-2", speed_units="m/s")
    assert recording_date(recording) == dt.date(2024, 5, 1)  # the first sample's day
    assert recording_date([recording]) == dt.date(2024, 5, 1)
    # "<first value> <unit> since <date>", as a time column in such units gives it
    assert recording_date(xr.Dataset(attrs={"time_origin": "36 hours since 2024-02-28 13:00"})) == dt.date(2024, 3, 1)
    assert recording_date(xr.Dataset(attrs={"time_origin": "0 s since 2023-12-31"})) == dt.date(2023, 12, 31)
    assert recording_date(xr.Dataset()) is None
    assert recording_date(xr.Dataset(attrs={"time_origin": "5 fortnights since 2024-01-01"})) is None
    path = tmp_path / "stamped.parquet"
    made = PassInfo.from_recording(path, recording, line="Down Main", vehicle_name="DMU 101")
    assert made.date == dt.date(2024, 5, 1) and made.recording_sha256 == file_sha256(path)
    assert made.mean_speed_kmh == pytest.approx(108.0) and made.max_speed_kmh == pytest.approx(108.0)
    with pytest.raises(ValueError, match="states no date.*date='YYYY-MM-DD'"):
        PassInfo.from_recording(path, xr.Dataset(), line="Down Main")
    for bad, message in [({"line": " "}, "line must be"), ({"date": "2024-5-1"}, "date must be a date YYYY-MM-DD"),
                         ({"recording_sha256": "abc"}, "recording_sha256 must be"),
                         ({"mean_speed_kmh": -1.0}, "mean_speed_kmh must be"),
                         ({"info": {"x": float("nan")}}, "info must hold JSON")]:
        fields = {"line": "L", "date": "2024-05-01", "recording_sha256": "0" * 64, **bad}
        with pytest.raises(ValueError, match=message):
            PassInfo(**fields)


# -- railmc history --------------------------------------------------------------------------------------------

@pytest.fixture
def db(tmp_path, recordings):
    path = tmp_path / "history.sqlite"
    history = History(path)
    history.append(segments_table(5, seed=9), info(recordings[0], date="2024-03-01", vehicle_name="DMU 101"))
    history.append(segments_table(4, seed=10), info(recordings[1], date="2024-05-01"))
    history.append(segments_table(3, seed=11), info(recordings[2], line="Up Main", date="2024-04-01"))
    return path


def test_the_history_command_lists_filters_and_exports(db, tmp_path, capsys):
    assert main(["history", str(db)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == f"railmc history: {db}: 3 passes on 2 lines, 2024-03-01 to 2024-05-01"
    assert re.match(r"\s*pass_id\s+date\s+line", out[1]) and len(out) == 5
    assert [line.split()[1] for line in out[2:]] == ["2024-03-01", "2024-04-01", "2024-05-01"]
    assert main(["history", str(db), "--segments", "--line", "Down Main", "--since", "2024-04-01", "--from", "250",
                 "--to", "700"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == (f"railmc history: {db}: 3 segments (line 'Down Main', since 2024-04-01, from 250 m, to 700 m) "
                      "of 1 pass on 1 line, 2024-05-01 to 2024-05-01")
    assert len(out) == 5 and "P_alert" in out[1]
    export = tmp_path / "down.csv"
    assert main(["history", str(db), "--segments", "--line", "Down Main", "--export", str(export)]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == f"  written          {export} (9 rows)"
    read = pd.read_csv(export)
    expected = pd.concat([segments_table(5, seed=9), segments_table(4, seed=10)], ignore_index=True)
    pd.testing.assert_frame_equal(own_columns(read, expected), expected, check_dtype=False)
    assert main(["history", str(db), "--line", "Nowhere"]) == 0
    assert capsys.readouterr().out.splitlines() == [f"railmc history: {db}: 0 passes (line 'Nowhere')"]


@pytest.mark.parametrize("argv, pattern", [
    (["--export", "{tmp}/out.xlsx"], r"--export .*out\.xlsx: the file's suffix must be one of \.csv, \.parquet"),
    (["--export", "{tmp}/existing.csv"], r"--export .*existing\.csv exists: replace it with --overwrite"),
    (["--export", "{tmp}/no/such/dir.csv"], r"its directory .* does not exist"),
    (["--overwrite"], r"--overwrite: replaces an existing --export file, and none is given"),
    (["--from", "10"], r"--from: a chainage filters the segments: give --segments"),
    (["--segments", "--from", "10", "--to", "5"], r"--from 10 is past --to 5"),
    (["--since", "2024-02-30"], r"argument --since: must be a date YYYY-MM-DD, got '2024-02-30'"),
    (["--since", "2024-05-02", "--until", "2024-05-01"], r"--since 2024-05-02 is after --until 2024-05-01"),
])
def test_the_history_command_refuses_on_one_line(db, tmp_path, capsys, argv, pattern):
    (tmp_path / "existing.csv").write_text("kept\n", encoding="utf-8")
    assert main(["history", str(db), *(a.format(tmp=tmp_path) for a in argv)]) == EXIT_USAGE
    line = one_line_error(capsys, pattern)
    assert line.startswith("railmc history: error: ")
    assert (tmp_path / "existing.csv").read_text(encoding="utf-8") == "kept\n"
    assert not (tmp_path / "out.xlsx").exists()


def test_the_history_command_refuses_a_missing_database_and_creates_none(tmp_path, capsys):
    assert main(["history", str(tmp_path / "none.sqlite")]) == EXIT_USAGE
    one_line_error(capsys, r"none\.sqlite: no such history database")
    assert not (tmp_path / "none.sqlite").exists()


# -- railmc survey --history: what is refused before the work -----------------------------------------------------

REACHED = "the inference was reached"


@pytest.fixture
def survey_files(tmp_path):
    t = np.arange(0.0, 4.0, 0.02)
    rows_ = "".join(f"{v:.2f},{1e-3 * np.sin(v):.6f},40.0\n" for v in t)  # 144 km/h
    (tmp_path / "rec.csv").write_text("# units: time=s; acceleration=m s-2; speed=m/s\ntime,acceleration,speed\n"
                                      + rows_, encoding="utf-8")
    stamped = pd.DataFrame({"time": pd.date_range("2024-05-01 08:00", periods=t.size, freq="20ms"),
                            "acceleration": 1e-3 * np.sin(t), "speed": 40.0})
    stamped.to_parquet(tmp_path / "stamped.parquet")
    return tmp_path


@pytest.fixture
def work(monkeypatch):
    """The calls of the recording's reading and of the inference (cut short), in order."""
    calls = []
    read = railmc.recording.read_recording

    def read_recording(*args, **kwargs):
        calls.append("read_recording")
        return read(*args, **kwargs)

    def infer_line(*args, **kwargs):
        calls.append("infer_line")
        raise railmc.StoreError(REACHED)

    monkeypatch.setattr(railmc.recording, "read_recording", read_recording)
    monkeypatch.setattr(railmc.studies.line, "infer_line", infer_line)
    monkeypatch.setattr(railmc.recording.plausibility, "check_plausibility",
                        lambda *a, **k: railmc.recording.plausibility.PlausibilityReport("rec.csv"))
    return calls


def survey(files, recording="rec.csv", *options):
    units = ["--acceleration-units", "m s-2", "--speed-units", "m/s"] if recording.endswith(".parquet") else []
    return ["survey", str(files / recording), "--out", str(files / "out"), "--workers", "1", *units, *options]


@pytest.mark.parametrize("options, pattern, reached", [
    (["--line-name", "Down Main"], r"--line-name: for the history of passes: give --history DB", []),
    (["--date", "2024-05-01", "--replace"], r"--date, --replace: for the history of passes: give --history DB", []),
    (["--history", "{tmp}/h.sqlite"], r"--history needs --line-name NAME", []),
    (["--history", "{tmp}/no/dir/h.sqlite", "--line-name", "L"], r"--history .*h\.sqlite: its directory .* does not "
                                                                 r"exist", []),
    (["--history", "{tmp}", "--line-name", "L"], r"--history .* is a directory, not a database file", []),
    (["--history", "{tmp}/h.sqlite", "--line-name", "L", "--date", "1/5/2024"], r"argument --date: must be a date "
                                                                                r"YYYY-MM-DD", []),
    # plain seconds state no date: refused once the recording is read, before the inference
    (["--history", "{tmp}/h.sqlite", "--line-name", "L"], r"--date: the recording states no date .*give --date "
                                                          r"YYYY-MM-DD$", ["read_recording"]),
])
def test_the_survey_refuses_a_history_it_cannot_append_to_before_the_work(survey_files, work, capsys, options,
                                                                           pattern, reached):
    argv = survey(survey_files, "rec.csv", *(o.format(tmp=survey_files) for o in options))
    assert main(argv) == EXIT_USAGE
    one_line_error(capsys, r"^railmc survey: error: ", pattern)
    assert work == reached
    assert not (survey_files / "h.sqlite").exists() and not (survey_files / "out").exists()


def test_a_survey_with_a_date_or_a_stamped_recording_reaches_the_work(survey_files, work, capsys):
    db = survey_files / "h.sqlite"
    for recording, options in [("rec.csv", ["--date", "2024-05-01"]), ("stamped.parquet", [])]:
        work.clear()
        argv = survey(survey_files, recording, "--history", str(db), "--line-name", "Down Main", *options)
        assert main(argv) == EXIT_USAGE
        assert capsys.readouterr().err.strip() == f"railmc survey: error: {REACHED}"
        assert work == ["read_recording", "infer_line"]
    assert not db.exists()  # made only when a pass is appended


def test_a_survey_of_a_pass_already_in_the_history_is_refused_before_the_recording_is_read(survey_files, work,
                                                                                          capsys):
    db = survey_files / "h.sqlite"
    History(db).append(segments_table(2), info(survey_files / "rec.csv", line="Down Main"))
    before = db.read_bytes()
    assert main(survey(survey_files, "rec.csv", "--history", str(db), "--line-name", "Down Main")) == EXIT_USAGE
    one_line_error(capsys, r"--history .*h\.sqlite: this recording is pass 1 of line 'Down Main' already: replace it "
                           r"with --replace$")
    assert work == [] and db.read_bytes() == before
    # another line, or --replace, goes on to the work
    for options in (["--line-name", "Up Main"], ["--line-name", "Down Main", "--replace"]):
        work.clear()
        assert main(survey(survey_files, "rec.csv", "--history", str(db), "--date", "2024-05-01", *options)) == 2
        assert capsys.readouterr().err.strip() == f"railmc survey: error: {REACHED}"
        assert work == ["read_recording", "infer_line"]
    assert db.read_bytes() == before


def test_a_listing_piped_into_a_reader_that_stops_ends_quietly(tmp_path, recordings):
    """``railmc history DB --segments | head -1``: the reader closes the pipe after its line; railmc stops with no
    traceback (exit 141, as a shell reports SIGPIPE) instead of Python's BrokenPipeError."""
    import subprocess
    import sys

    db = tmp_path / "long.sqlite"
    with History(db) as history:
        history.append(segments_table(3000, extra=False), info(recordings[0]))  # a listing far past a pipe's buffer
    proc = subprocess.Popen([sys.executable, "-m", "railmc.cli", "history", str(db), "--segments"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    first = proc.stdout.readline()
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 141, err
    assert first.startswith(b"railmc history:") and "Traceback" not in err and "BrokenPipe" not in err, err
