"""A whole line on Dask: the segment plan, stitched equals serial, worker-count independence, kill and resume,
refusals, the stitched line's accuracy against the truth, and the survey and report commands.

One small recording (a 900 m FRA class 4 profile at 150 km/h, 3 % noise, written to a CSV file and read
back) is cut into four segments of 300 m (settling 30 m, overlap 60 m); its line store is inferred once on
the session's two-worker cluster and reused.
"""
import re
import shutil
import time

import numpy as np
import pandas as pd
import pytest
from cli_errors import one_line_error
from interrupted_runs import cli_in_subprocess, kill_once_ok

import railmc
from railmc import StoreError
from railmc.cli import main
from railmc.inference import comb_corrections
from railmc.inference.quality import band_pass
from railmc.model.vehicle import CHANNELS
from railmc.numerics import POSITION_TOLERANCE
from railmc.params import LSParams
from railmc.studies.line import (
    LineSettings,
    SegmentPlan,
    infer_line,
    infer_segment,
    line_profile,
    open_line,
    plan_segments,
    segment_recording,
)
from railmc.studies.schema import LINE, RecordWriter
from railmc.studies.store import read_lock, solver_converged, solver_note

SEGMENT_LENGTH, SETTLING = 300.0, 30.0
SETTINGS = LineSettings(segment_length=SEGMENT_LENGTH, settling=SETTLING)  # overlap 60 m
LINE_ARGS = ["--segment-length", str(SEGMENT_LENGTH), "--settling", str(SETTLING)]
#: What a segment stores; compared bit for bit between runs (wall_time, the only other field, is a clock).
SEGMENT_FIELDS = ("status", "segment_profile", "segment_profile_std", "regularisation_weight",
                  "noise_level_estimate", "iterations")
D1_BAND = (3.0, 25.0)


def assert_bitwise(actual, expected, what=""):
    """Equal bit for bit: the same shape, NaN at the same places, every other value's bits equal (no tolerance)."""
    actual, expected = np.asarray(actual), np.asarray(expected)
    assert actual.shape == expected.shape, f"{what}: shape {actual.shape} != {expected.shape}"
    if actual.dtype.kind != "f":
        np.testing.assert_array_equal(actual.astype(str), expected.astype(str), err_msg=what)
        return
    nan = np.isnan(actual)
    np.testing.assert_array_equal(nan, np.isnan(expected), err_msg=f"{what}: NaN at other places")
    a = np.ascontiguousarray(actual[~nan], dtype=np.float64).view(np.uint64)
    b = np.ascontiguousarray(expected[~nan], dtype=np.float64).view(np.uint64)
    differ = np.flatnonzero(a != b)
    assert differ.size == 0, (f"{what}: {differ.size} value(s) differ, the first at flat index {differ[0]}: "
                              f"{actual[~nan][differ[0]]!r} != {expected[~nan][differ[0]]!r}")


def assert_same_segments(store, reference):
    a, b = open_line(store), open_line(reference)
    for name in SEGMENT_FIELDS:
        assert_bitwise(a[name].values, b[name].values, name)
    for name in ("inferred_profile", "inferred_profile_std"):
        assert_bitwise(line_profile(a)[name].values, line_profile(b)[name].values, name)


def with_segments_to_run(store, segments):
    """Segments of a line store made pending, their stored results first blanked (NaN, iterations too), so that only
    a run that infers them again can match the store they were copied from."""
    writer = RecordWriter(store, LINE)
    for k in segments:
        writer.write(k, {"status": "ok", "error": ""})  # every result NaN (or empty)
        writer.write(k, {"status": "pending", "error": ""})
    ds = open_line(store)
    for k in segments:
        assert str(ds["status"].values[k]) == "pending"
        assert np.isnan(ds["segment_profile"].values[k]).all() and np.isnan(ds["iterations"].values[k])
    return store


def head(recording, metres):
    """The recording's first ``metres`` as a recording of its own."""
    x = recording["x"].values
    a, b = np.array([0]), np.array([int(np.searchsorted(x - x[0], metres))])
    return segment_recording(recording, SegmentPlan(a, b, a, b), 0)


# -- the recording and its line store, made once ---------------------------------------------------------------

@pytest.fixture(scope="module")
def line_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("line")


@pytest.fixture(scope="module")
def simulation():
    return railmc.simulate(railmc.fra_profile(900.0, track_class=4, seed=2))  # 150 km/h, constant


@pytest.fixture(scope="module")
def rec_file(line_dir, simulation):
    return railmc.write_recording(railmc.add_noise(simulation, 0.03, seed=1), line_dir / "rec.csv")


@pytest.fixture(scope="module")
def recording(rec_file):
    return railmc.read_recording(rec_file)


@pytest.fixture(scope="module")
def truth(recording, simulation):
    """The actual elevation at each scan: the recording's x starts at the simulation's first scan."""
    x = simulation["x"].values
    return np.interp(recording["x"].values + float(x[0]), x, simulation["profile"].values)


@pytest.fixture(scope="module")
def plan(recording):
    return plan_segments(recording["x"].values, SETTINGS.segment_length, SETTINGS.overlap, SETTINGS.settling)


@pytest.fixture(scope="module")
def line_store(line_dir, recording, truth, dask_client):
    """The line inferred on the session's two workers, with its truth."""
    path = line_dir / "line.zarr"
    t0 = time.perf_counter()
    run = infer_line(recording, path, settings=SETTINGS, client=dask_client, truth=truth)
    print(f"\n2-worker line store: {time.perf_counter() - t0:.1f} s")
    assert run.ok and sorted(run.ran) == list(range(open_line(path).sizes["segment"]))
    assert read_lock(path) is None
    return path


def serial_segments(recording, plan, segments):
    """The given segments inferred serially in this process, by segment."""
    t0 = time.perf_counter()
    records = {k: infer_segment(recording, SETTINGS, plan, k) for k in segments}
    print(f"\nserial segments {list(segments)}: {time.perf_counter() - t0:.1f} s")
    return records


@pytest.fixture(scope="module")
def serial(recording, plan):
    """The first segment (the line's settling) and the last (the short one) inferred serially in this process; every
    segment in the slow test_every_stored_segment_equals_serial_inference."""
    return serial_segments(recording, plan, (0, plan.n_segments - 1))


# -- 1. the plan ---------------------------------------------------------------------------------------------

def check_plan(x, plan, segment_length, overlap, settling):
    x = np.asarray(x, dtype=float)
    h = float(x[1] - x[0])
    along = x - x[0]
    first, last, keep_first, keep_last = plan.first, plan.last, plan.keep_first, plan.keep_last
    n = plan.n_segments
    assert all(a.shape == (n,) for a in (first, last, keep_first, keep_last))
    # the segments cover the record: segment k from its first scan at or after k (length - overlap) to its last
    # at or before k (length - overlap) + length, the last one to the record's end
    starts = (segment_length - overlap) * np.arange(n)
    assert first[0] == 0 and last[-1] == x.size - 1
    assert ((along[first] >= starts - 1e-9) & (along[first] < starts + h - 1e-9)).all(), along[first]
    ends = starts[:-1] + segment_length
    assert ((along[last[:-1]] <= ends + 1e-9) & (along[last[:-1]] > ends - h + 1e-9)).all(), along[last]
    # so consecutive ones overlap by the overlap (to within the grid: less by under two scans)
    assert (first[1:] <= last[:-1]).all()
    shared = along[last[:-1]] - along[first[1:]]
    assert ((shared <= overlap + 1e-9) & (shared > overlap - 2 * h)).all(), shared
    # the kept parts tile the record: no gap, no overlap, from its first scan to its last
    assert keep_first[0] == 0 and keep_last[-1] == x.size - 1
    np.testing.assert_array_equal(keep_first[1:], keep_last[:-1] + 1)
    assert (keep_first <= keep_last).all()
    assert (first <= keep_first).all() and (keep_last <= last).all()
    # each kept part lies past its own segment's settling (the first segment's is the line's own, NaN) ...
    assert (along[keep_first[1:]] - along[first[1:]] >= settling - 1e-9).all(), along[keep_first] - along[first]
    # ... and ends at least half the overlap before its segment's open end (within a scan), except the last
    assert (along[last[:-1]] - along[keep_last[:-1]] >= overlap / 2 - h - 1e-9).all(), along[last] - along[keep_last]
    # it is cut in the middle of the overlap (or past the settling, if that is later), to within a scan
    if n > 1:
        cut = along[keep_first[1:]] - (starts[1:] + max(overlap / 2, settling))
        assert ((cut > -1e-9) & (cut < 2 * h)).all(), cut


def test_the_plan_of_the_recording(recording, plan):
    x = recording["x"].values
    check_plan(x, plan, SEGMENT_LENGTH, SETTINGS.overlap, SETTLING)
    # 935.5 m: segments start at 0, 240, 480 and 720 m; the last (215.5 m) is kept, being over half a segment
    assert plan.n_segments == 4
    np.testing.assert_allclose(x[plan.first], [0.0, 240.0, 480.0, 720.0], atol=1e-6)
    # cut in the middle of each overlap (a scan later here: the settling test along[first] + 30 m has no
    # round-off tolerance, and x = k * 0.0833.. m puts 270 m a hair below 240 m + 30 m)
    h = float(x[1] - x[0])
    cuts = x[plan.keep_first[1:]] - np.array([270.0, 510.0, 750.0])
    assert ((cuts > -1e-6) & (cuts < h + 1e-6)).all(), cuts
    assert plan.max_scans == int(plan.last[0] - plan.first[0]) + 1


@pytest.mark.parametrize("spacing", [0.25, 0.7, 1 / 12])
@pytest.mark.parametrize("total, segment_length, overlap, settling, n", [
    (935.5, 300.0, 60.0, 30.0, 4),
    (3000.0, 600.0, 120.0, 60.0, 6),  # studies/line.toml's survey (settling 60 m): the last segment a full one
    (1000.0, 300.0, 80.0, 25.0, 4),  # an overlap past twice the settling
    (650.0, 300.0, 60.0, 30.0, 3),  # the last segment 170 m: kept
    (250.0, 300.0, 60.0, 30.0, 1),  # shorter than one segment
    (300.0, 300.0, 60.0, 30.0, 1),  # exactly one segment
    (40.0, 300.0, 60.0, 30.0, 1),  # shorter than the overlap
])
def test_plan_segments(total, segment_length, overlap, settling, n, spacing):
    x = 12.5 + spacing * np.arange(int(np.floor(total / spacing + 1e-9)) + 1)
    plan = plan_segments(x, segment_length, overlap, settling)
    check_plan(x, plan, segment_length, overlap, settling)
    assert plan.n_segments == n


@pytest.mark.parametrize("total, n", [(310.0, 1), (600.0, 2), (620.0, 2), (1100.0, 4)])
def test_a_short_last_remainder_is_merged(total, n):
    """A last segment shorter than half a segment is merged into the one before, which runs to the end."""
    x = 0.5 * np.arange(int(total / 0.5) + 1)
    plan = plan_segments(x, 300.0, 60.0, 30.0)
    assert plan.n_segments == n
    assert plan.last[-1] == x.size - 1 and plan.keep_last[-1] == x.size - 1
    length = x[plan.last[-1]] - x[plan.first[-1]]
    assert 0.5 * 300.0 <= length < 1.5 * 300.0 and (n == 1 or length > 300.0)
    check_plan(x, plan, 300.0, 60.0, 30.0)


# -- 2. stitched equals serial; 3. one and two workers agree --------------------------------------------------

def test_stored_segments_equal_serial_inference(line_store, serial, plan, recording):
    check_stored_segments(line_store, serial, plan, recording)


@pytest.mark.slow
def test_every_stored_segment_equals_serial_inference(line_store, plan, recording):
    """The middle segments too (in CI the first and the last: test_stored_segments_equal_serial_inference)."""
    check_stored_segments(line_store, serial_segments(recording, plan, range(1, plan.n_segments - 1)), plan,
                          recording)


def check_stored_segments(line_store, serial, plan, recording):
    ds = open_line(line_store)
    assert list(ds["status"].values.astype(str)) == ["ok"] * plan.n_segments
    for name, value in (("segment_first_scan", plan.first), ("segment_last_scan", plan.last),
                        ("keep_first_scan", plan.keep_first), ("keep_last_scan", plan.keep_last)):
        np.testing.assert_array_equal(ds[name].values, value, err_msg=name)
    rows, rows_std = ds["segment_profile"].values, ds["segment_profile_std"].values
    for k, record in serial.items():
        size = int(plan.last[k] - plan.first[k]) + 1
        assert record["profile"].shape == (size,)
        assert segment_recording(recording, plan, k).sizes["scan"] == size
        assert_bitwise(rows[k, :size], record["profile"], f"segment {k} profile")
        assert_bitwise(rows_std[k, :size], record["profile_std"], f"segment {k} profile_std")
        assert np.isnan(rows[k, size:]).all() and np.isnan(rows_std[k, size:]).all()
        for name in ("regularisation_weight", "noise_level_estimate", "iterations"):
            assert_bitwise(ds[name].values[k], record[name], f"segment {k} {name}")


def stitch(profiles, stds, plan, x):
    """Each segment's kept part, the previous segment passing into it by a raised cosine over a third of the overlap."""
    profile, std = np.full(plan.keep_last[-1] + 1, np.nan), np.full(plan.keep_last[-1] + 1, np.nan)
    for k in range(len(profiles)):
        a, b, f = int(plan.keep_first[k]), int(plan.keep_last[k]), int(plan.first[k])
        profile[a:b + 1] = profiles[k][a - f:b - f + 1]
        std[a:b + 1] = stds[k][a - f:b - f + 1]
        if k == 0:
            continue
        end = int(np.flatnonzero(x <= x[a] + SETTINGS.overlap / 3.0)[-1])
        assert end < plan.last[k - 1]  # the previous segment reaches over the whole blend
        w = 0.5 * (1.0 - np.cos(np.pi * (x[a:end + 1] - x[a]) / (x[end] - x[a])))
        fp = int(plan.first[k - 1])
        profile[a:end + 1] = (1.0 - w) * profiles[k - 1][a - fp:end - fp + 1] + w * profile[a:end + 1]
        std[a:end + 1] = (1.0 - w) * stds[k - 1][a - fp:end - fp + 1] + w * std[a:end + 1]
    return profile, std


def test_line_profile_is_the_stored_segments_stitched(line_store, serial, plan, truth, recording):
    """The stored segments (those inferred serially too: bitwise the same, test_stored_segments_equal_serial_inference)
    stitched, their axle comb aligned by railmc.inference.comb_corrections first (and not when the store says so)."""
    x = recording["x"].values
    ds = open_line(line_store)
    sizes = [int(plan.last[k] - plan.first[k]) + 1 for k in range(plan.n_segments)]
    profiles = [ds["segment_profile"].values[k, :n] for k, n in enumerate(sizes)]
    stds = [ds["segment_profile_std"].values[k, :n] for k, n in enumerate(sizes)]
    for k, record in serial.items():
        assert_bitwise(profiles[k], record["profile"], f"segment {k}")
    rows = np.full((plan.n_segments, plan.max_scans), np.nan)
    for k, p in enumerate(profiles):
        rows[k, :p.size] = p
    usable = np.searchsorted(x, x[plan.first] + SETTLING - 1e-9)
    alignment = comb_corrections(x, rows, plan.first, plan.last, usable, railmc.VehicleParams().Lb)
    assert alignment.overlaps == plan.n_segments - 1
    aligned = [p - alignment.correction(k, x[plan.first[k]:plan.last[k] + 1]) for k, p in enumerate(profiles)]
    profile, std = stitch(aligned, stds, plan, x)
    line = line_profile(line_store)
    assert_bitwise(line["inferred_profile"].values, profile, "inferred_profile")
    assert_bitwise(line["inferred_profile_std"].values, std, "inferred_profile_std")  # the segments', as they are
    assert line.attrs["comb_alignment"] == "map" and line.attrs["comb_overlaps"] == plan.n_segments - 1
    assert line.attrs["comb_sigma_segment"] == alignment.sigma_segment > 0
    assert line.attrs["comb_sigma_difference"] == alignment.sigma_difference > 0
    print(f"\ncomb: sigma_d {1e3 * alignment.sigma_difference:.4f} mm, sigma_c {1e3 * alignment.sigma_segment:.4f} "
          f"mm; corrections {np.round(1e3 * np.abs(alignment.coefficients).max(axis=1), 4)} mm")
    unaligned = open_line(line_store)
    unaligned.attrs["align_comb"] = False
    plain = line_profile(unaligned)
    assert plain.attrs["comb_alignment"] == "none" and plain.attrs["comb_overlaps"] == 0
    profile, std = stitch(profiles, stds, plan, x)
    assert_bitwise(plain["inferred_profile"].values, profile, "inferred_profile")
    assert_bitwise(plain["inferred_profile_std"].values, std, "inferred_profile_std")
    # only the line's own settling is left NaN: every later segment's settling lies outside its kept part
    assert np.isnan(profile).sum() == np.isnan(profiles[0]).sum() > 0
    assert np.isnan(profile[:int(np.isnan(profile).sum())]).all()
    assert line.attrs["segments_ok"] == line.attrs["segments"] == plan.n_segments
    # the noise the survey's observability line assumes: the median of the segments' own estimates
    assert line.attrs["noise_level_estimate"] == np.median(ds["noise_level_estimate"].values)
    np.testing.assert_array_equal(line["actual_profile"].values, truth)
    assert line["speed"].dims == ("x",)


@pytest.mark.slow
def test_one_and_two_workers_agree(line_store, recording, tmp_path):
    """The first and the last segment of the two-worker store inferred again, one after the other, on a local cluster
    of one worker of its own (the first with the line's settling, the last the short one).

    In CI, test_kill_and_resume compares the segment its killed run stored on one worker of its own bit for bit with
    the two-worker store, and test_stored_segments_equal_serial_inference the first and the last segment inferred
    in this process."""
    path = with_segments_to_run(shutil.copytree(line_store, tmp_path / "one_worker.zarr"), [0, 3])
    t0 = time.perf_counter()
    run = infer_line(recording, path, settings=SETTINGS, workers=1, resume=True)
    print(f"\n2 segments on 1 worker (a fresh cluster): {time.perf_counter() - t0:.1f} s")
    assert run.ok and sorted(run.ran) == [0, 3]
    assert_same_segments(path, line_store)


# -- 4. kill and resume ----------------------------------------------------------------------------------------

def test_kill_and_resume(line_store, rec_file, recording, tmp_path, dask_client):
    """The CLI runs the line's two middle segments (the others stored), one after the other on one worker, and is
    killed with its worker once the first is stored; the run resumed stores the same line as one never killed."""
    path = with_segments_to_run(shutil.copytree(line_store, tmp_path / "killed.zarr"), [1, 2])
    with cli_in_subprocess("infer", rec_file, "--out", path, "--resume", *LINE_ARGS, "--workers", "1") as proc:
        ok = kill_once_ok(proc, open_line, path, 3)
    if ok is None:
        err = proc.stderr.read() if proc.stderr else ""
        pytest.fail(f"the run ended (exit {proc.returncode}) before it could be killed: {err.strip()[-500:]}")
    before = open_line(path).load()
    ok_before = before["status"].values.astype(str) == "ok"
    n = ok_before.size
    assert ok_before.sum() == 3, f"{ok_before.sum()} of {n} segments stored before the kill"
    assert (before["status"].values.astype(str)[~ok_before] == "pending").all()
    lock = read_lock(path)
    assert lock is not None and not lock.live, "the killed run's lock should be left behind, stale"
    with pytest.raises(StoreError, match="stale.*--resume.*--overwrite"):
        infer_line(recording, path, settings=SETTINGS, client=dask_client)
    t0 = time.perf_counter()
    calls = []
    run = infer_line(recording, path, settings=SETTINGS, client=dask_client, resume=True,
                     progress=lambda *args: calls.append(args))
    todo = int(n - ok_before.sum())  # the progress counts the segments run: first 0, as they are submitted
    assert calls == [(done, 0, todo) for done in range(todo + 1)]
    print(f"\nkilled with {int(ok_before.sum())} of {n} segments ok; resumed in {time.perf_counter() - t0:.1f} s")
    assert run.ok
    assert len(run.ran) == n - ok_before.sum()
    assert sorted(run.ran) == list(np.flatnonzero(~ok_before))  # the finished segments are not run again
    assert any(str(lock.pid) in note and "stale" in note for note in run.notes), run.notes
    assert read_lock(path) is None
    after = open_line(path)
    assert_bitwise(after["wall_time"].values[ok_before], before["wall_time"].values[ok_before], "kept wall_time")
    assert_same_segments(path, line_store)


def test_the_cli_says_the_estimated_run_time_at_the_start(line_store, rec_file, recording, plan, tmp_path,
                                                           dask_client, capsys, monkeypatch):
    """A resumed line with its first segment to run: the log's start line says the estimate of a real trial."""
    import railmc.studies.line as line_module

    monkeypatch.setattr(line_module, "TRIAL_LENGTH", 2 * SETTLING)  # a trial of 60 m: short beside one segment
    store = with_segments_to_run(shutil.copytree(line_store, tmp_path / "line.zarr"), [0])
    capsys.readouterr()
    assert main(["infer", str(rec_file), "--out", str(store), "--resume", *LINE_ARGS,
                 "--scheduler", dask_client.scheduler.address]) == 0
    lines = capsys.readouterr().err.strip().splitlines()  # capsys's stderr is no terminal
    # the estimate "41 s", or "1 min 7 s" on a slow machine (progress.duration_text)
    start = re.fullmatch(r"segments: 1 to run on 2 workers, estimated (?:(\d+) min )?(\d+) s "
                         r"\(from a (\d+\.\d) s trial of 60 m\)", lines[0])
    assert start, lines
    estimate = 60 * int(start.group(1) or 0) + int(start.group(2))
    # the 300 m segment costs (its scans over the trial's) ** TIME_EXPONENT trials: the trial's time said to 0.1 s,
    # the estimate to 1 s
    spacing = float(recording["x"][1] - recording["x"][0])
    trials = ((plan.last[0] - plan.first[0] + 1) / (round(2 * SETTLING / spacing) + 1)) ** line_module.TIME_EXPONENT
    assert 4 ** line_module.TIME_EXPONENT < trials < 5 ** line_module.TIME_EXPONENT
    assert abs(estimate - trials * float(start.group(3))) <= 0.5 + trials * 0.05, lines[0]
    assert lines[-1].startswith("segments: 1/1 done, 0 failed"), lines
    assert_same_segments(store, line_store)


# -- 5. refusals -----------------------------------------------------------------------------------------------

def test_existing_store_refused_without_resume_or_overwrite(line_store, recording, dask_client):
    before = open_line(line_store).load()
    with pytest.raises(StoreError, match="exists.*--resume.*--overwrite"):
        infer_line(recording, line_store, settings=SETTINGS, client=dask_client)
    with pytest.raises(ValueError, match="--resume and --overwrite"):
        infer_line(recording, line_store, settings=SETTINGS, client=dask_client, resume=True, overwrite=True)
    for name in SEGMENT_FIELDS:
        assert_bitwise(open_line(line_store)[name].values, before[name].values, name)


@pytest.mark.parametrize("other", [LineSettings(segment_length=SEGMENT_LENGTH, settling=SETTLING, seed=1),
                                   LineSettings(segment_length=320.0, settling=SETTLING)],
                         ids=["seed", "segment_length"])
def test_a_store_of_other_settings_is_not_resumed(line_store, recording, tmp_path, dask_client, other):
    path = shutil.copytree(line_store, tmp_path / "copy.zarr")
    with pytest.raises(StoreError, match="another recording or other settings.*--overwrite"):
        infer_line(recording, path, settings=other, client=dask_client, resume=True)
    # another recording: the same settings over other data
    shifted = recording.copy(deep=True)
    shifted["bogie_acceleration"].values[100] += 1e-3
    with pytest.raises(StoreError, match="another recording"):
        infer_line(shifted, path, settings=SETTINGS, client=dask_client, resume=True)
    assert read_lock(path) is None
    assert_same_segments(path, line_store)


def test_a_simulation_or_a_bad_path_is_refused(simulation, recording, tmp_path, dask_client):
    out = tmp_path / "sim.zarr"
    with pytest.raises(ValueError, match="recording.*not from a simulation"):
        infer_line(simulation, out, settings=SETTINGS, client=dask_client)
    with pytest.raises(ValueError, match=r"\.zarr"):
        infer_line(recording, tmp_path / "line.nc", settings=SETTINGS, client=dask_client)
    with pytest.raises(StoreError, match="no line store to resume"):
        infer_line(recording, out, settings=SETTINGS, client=dask_client, resume=True)
    assert not out.exists() and not (tmp_path / "line.nc").exists()


@pytest.mark.parametrize("kwargs, field", [
    ({"settling": 30.0, "overlap": 59.9}, "overlap"),
    ({"settling": 30.0, "overlap": 0.0}, "overlap"),
    ({"settling": 30.0, "segment_length": 90.0}, "segment_length"),  # = overlap + settling
    ({"settling": 30.0, "overlap": 100.0, "segment_length": 120.0}, "segment_length"),
    ({"settling": -1.0}, "settling"),
    ({"segment_length": float("nan")}, "segment_length"),
    ({"overlap": float("inf")}, "overlap"),
    ({"seed": -1}, "seed"),
    ({"align_comb": 1}, "align_comb"),
    ({"align_comb": "no"}, "align_comb"),
])
def test_line_settings_refused(kwargs, field):
    with pytest.raises(ValueError, match=rf"^{field}\b"):
        LineSettings(**kwargs)


def test_a_line_s_settling_follows_its_start_unless_given():
    """As railmc.infer's: 30 m after an open start, 60 m after a start at rest (its longer transient); a settling
    given is kept whatever the start, and the overlap follows the settling."""
    assert LineSettings().settling == 30.0 and LineSettings().overlap == 60.0
    rest = LineSettings(start="rest")
    assert rest.settling == 60.0 and rest.overlap == 120.0
    assert LineSettings(start="rest", settling=30.0).settling == 30.0
    assert LineSettings(start="open", settling=45.0).settling == 45.0
    with pytest.raises(ValueError, match="start"):
        LineSettings(start="known")


def test_line_settings_at_the_limits():
    assert LineSettings(settling=30.0).overlap == 60.0  # the default overlap: twice the settling
    assert LineSettings(settling=30.0, overlap=60.0, segment_length=90.5).segment_length == 90.5
    assert LineSettings(settling=0.0, overlap=0.0, segment_length=1.0).overlap == 0.0


# -- 6. accuracy against the truth -----------------------------------------------------------------------------

#: The stitched line's D1 error should exceed the segment-free inference's by this factor at most. The module's
#: design: each kept part lies past its segment's settling and half an overlap (30 m, more than the car's length
#: and the D1 band's longest wave) before its open end, so that neither transient enters it, and the parts are
#: cut from the same data with the same model. What stitching may then honestly add is that each segment
#: chooses its own prior weight and noise level from 300 m instead of 935 m; that moves the D1 error by a few
#: per cent (the whole record inferred with the first segment's weight, 2.42e5 instead of 2.06e5: 0.098 against
#: 0.095 mm over 60..240 m). 30 % leaves room for that and for the sampling of a 4-segment line, and no more;
#: a stitch off by a scan or a kept transient costs far more. Each segment's open start (the track behind it
#: unknown, not level) and the comb's alignment across the overlaps (railmc.inference.comb) are what meet it:
#: measured 1.04; 2.45 with neither, 2.12 with the alignment alone, 2.27 with the open start alone.
STITCH_ERROR_FACTOR = 1.3


@pytest.fixture(scope="module")
def whole(recording):
    """The recording inferred as one segment, with the line's settling, from its known start.

    The recording begins where the simulation did, at rest on its flat lead-in: there a start at rest is
    the truth, the reference (the known start) a line of segments with unknown starts is held to.
    """
    t0 = time.perf_counter()
    result = railmc.infer(recording, method="least_squares", settling=SETTLING, start="rest")
    print(f"\nsegment-free inference: {time.perf_counter() - t0:.1f} s")
    return result


@pytest.fixture(scope="module")
def errors(line_store, recording, truth, whole):
    """D1 (3..25 m) RMS of the truth, and of the errors of the whole-record inference and the stitched line (m)."""
    line = line_profile(line_store)
    stitched, actual = line["inferred_profile"].values, line["actual_profile"].values
    np.testing.assert_array_equal(actual, truth)
    spacing = float(recording.attrs["scan_spacing"])
    start = int(whole.attrs["first_profile_scan"])  # past the line's settling
    assert recording["x"].values[start] >= SETTLING - POSITION_TOLERANCE  # a scan on the boundary is inferred
    assert np.isnan(stitched[:start]).all() and np.isfinite(stitched[start:]).all()

    def d1_rms(values):
        return float(np.sqrt(np.mean(band_pass(np.asarray(values[start:]), spacing, D1_BAND) ** 2)))

    out = {"signal": d1_rms(actual), "whole": d1_rms(whole["inferred_profile"].values - actual),
           "line": d1_rms(stitched - actual)}
    print(f"\nD1 RMS: actual {1e3 * out['signal']:.4f} mm; error of the whole record {1e3 * out['whole']:.4f} mm, "
          f"of the stitched line {1e3 * out['line']:.4f} mm (ratio {out['line'] / out['whole']:.3f})")
    return out


def test_stitched_line_recovers_the_d1_band(errors):
    """A coarse bound that holds today: the line's D1 error is a small part of the D1 signal (measured 8 %)."""
    assert errors["whole"] < 0.1 * errors["signal"], "the segment-free inference should recover the D1 band"
    assert errors["line"] < 0.15 * errors["signal"]


def test_stitched_line_is_as_accurate_as_the_whole_record(errors):
    assert errors["line"] <= STITCH_ERROR_FACTOR * errors["whole"], (
        f"stitched D1 error {1e3 * errors['line']:.4f} mm > {STITCH_ERROR_FACTOR} x the whole record's "
        f"{1e3 * errors['whole']:.4f} mm")


def test_no_level_step_at_the_cuts(line_store, whole, truth, plan, recording):
    """A cut is no worse a step than any point of the segment-free inference.

    The step error at scan c: the mean over the metre after c less the mean over the metre before,
    of the inferred profile less the truth. The bound: the largest such error of the whole-record
    inference at 100 points spread over the line (measured 0.43 mm; at the cuts it is 0.04..0.13 mm).
    """
    stitched = line_profile(line_store)["inferred_profile"].values
    w = whole["inferred_profile"].values
    m = round(1.0 / float(recording.attrs["scan_spacing"]))

    def step_error(p, c):
        return (p[c:c + m].mean() - p[c - m:c].mean()) - (truth[c:c + m].mean() - truth[c - m:c].mean())

    start = int(whole.attrs["first_profile_scan"]) + m
    bound = max(abs(step_error(w, c)) for c in np.linspace(start, w.size - m, 100).astype(int))
    cuts = [abs(step_error(stitched, int(c))) for c in plan.keep_first[1:]]
    print(f"\nstep errors at the cuts {np.round(1e3 * np.array(cuts), 3)} mm; the whole record's largest "
          f"{1e3 * bound:.3f} mm")
    assert max(cuts) <= bound, f"the line steps by {1e3 * max(cuts):.2f} mm at a cut (bound {1e3 * bound:.2f} mm)"


# -- 7. the survey and report commands ---------------------------------------------------------------------------

SEGMENT_COLUMNS = ["segment_start", "segment_end", "D1_std", "D2_std", "D1_max", "D2_max", "limit_class"]
SURVEY_FILES = ("segments.csv", "strip_map.png", "survey.html", "survey.md")


def check_survey(out):
    for name in SURVEY_FILES:
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    table = pd.read_csv(out / "segments.csv")
    assert list(table.columns[:len(SEGMENT_COLUMNS)]) == SEGMENT_COLUMNS
    assert len(table) >= 4 and (np.diff(table["segment_start"]) > 0).all()
    assert table["segment_start"].iloc[0] >= 0.0 and table["segment_end"].iloc[-1] <= 935.5 + 0.1
    assert set(table["limit_class"]) <= {"ok", "alert", "intervention", "immediate_action"}
    assert (out / "strip_map.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    return table


def test_line_store_holds_the_declared_layout(line_store):
    ds = open_line(line_store)
    assert ds.attrs[LINE.version_attr] == LINE.version
    assert set(ds.data_vars) <= set(LINE.variables)
    for name in LINE.variables:
        declared = LINE.variables[name]
        if name in (*CHANNELS, "speed"):  # the recording's (those it holds), with the attributes it was read with
            continue
        assert ds[name].dims == declared.dims, name
        assert {k: ds[name].attrs[k] for k in declared.attrs()} == declared.attrs(), name
    assert {k for k in ds.attrs if not k.startswith("recording_")} <= set(LINE.attrs)
    # the recording (FRA class 4 at 150 km/h, 3 % noise) was checked and found plausible
    assert ds.attrs["plausibility"] == "check" and ds.attrs["plausibility_findings"] == "[]"


def test_a_line_store_of_another_version_is_refused_and_replaced_with_overwrite(line_store, recording, tmp_path,
                                                                              dask_client):
    import zarr

    old = shutil.copytree(line_store, tmp_path / "old.zarr")
    zarr.open_group(str(old), mode="r+").attrs[LINE.version_attr] = LINE.version - 1
    with pytest.raises(StoreError, match=f"line store of version {LINE.version - 1}.*--overwrite"):
        open_line(old)
    with pytest.raises(StoreError, match="line store of version"):
        infer_line(recording, old, settings=SETTINGS, client=dask_client, resume=True)
    # replaced by a line of the recording's first 100 m (one segment)
    short = head(recording, 100.0)
    assert infer_line(short, old, settings=SETTINGS, client=dask_client, overwrite=True).ok
    replaced = open_line(old)
    assert replaced.attrs[LINE.version_attr] == LINE.version
    assert replaced.sizes["segment"] == 1 and replaced.sizes["scan"] == short.sizes["scan"]


@pytest.mark.usefixtures("survey_figures_not_drawn")
def test_a_segment_that_stops_short_is_stored_and_named_by_the_survey(line_store, recording, plan, tmp_path):
    """Segment 1 inferred again with one conjugate-gradient iteration: one step cannot bring the residual of the
    normal equations of a few thousand unknowns to the solver's relative tolerance, so it must stop at the cap."""
    store = shutil.copytree(line_store, tmp_path / "line.zarr")
    part = segment_recording(recording, plan, 1)
    result = railmc.infer(part, method="least_squares", ls=LSParams(max_iterations=1), settling=SETTLING, seed=0)
    assert int(result["iterations"]) == 1
    record = {"status": "ok", "error": "", "profile": result["inferred_profile"].values,
              "profile_std": result["inferred_profile_std"].values,
              "regularisation_weight": float(result["regularisation_weight"]),
              "noise_level_estimate": float(result["noise_level_estimate"].values[0]),
              "iterations": float(result["iterations"]), "wall_time": 0.0,
              "converged": solver_converged(result), "convergence_note": solver_note(result)}
    assert record["converged"] is False and record["convergence_note"]
    writer = RecordWriter(store, LINE)
    writer.write(1, record)
    ds = open_line(store)
    assert ds["converged"].values[1] == 0 and str(ds["convergence_note"].values[1]) == record["convergence_note"]
    n = ds.sizes["segment"]
    width = int(plan.last[1] - plan.first[1]) + 1
    np.testing.assert_array_equal(ds["segment_profile"].values[1, :width], record["profile"])
    assert np.isnan(ds["segment_profile"].values[1, width:]).all()
    # the other segments, converged (as inferred with the default cap: their iterations short of it)
    assert (ds["iterations"].values[[0, 2, 3]] < LSParams().max_iterations).all()
    import zarr

    stored = zarr.open_group(str(store), mode="r+")["converged"]
    for k in (0, 2, 3):
        stored[k] = 1.0
    x = recording["x"].values
    named = f"1 ({x[plan.first[1]]:.0f}-{x[plan.last[1]]:.0f} m)"
    line = line_profile(store)
    assert line.attrs["segments_stopped_short"] == named and line.attrs["segments_converged"] == n - 1
    assert line.attrs["segments_convergence_unknown"] == ""
    report = railmc.write_survey(line, tmp_path / "survey")["report"].read_text(encoding="utf-8")
    assert f"The solve of inference segment(s) {named} stopped short of convergence" in report
    # and when every segment converged, the survey says so
    stored[1] = 1.0
    line = line_profile(store)
    assert line.attrs["segments_stopped_short"] == "" and line.attrs["segments_converged"] == n
    report = railmc.write_survey(line, tmp_path / "survey", overwrite=True)["report"].read_text(encoding="utf-8")
    assert "No inference segment's solve stopped short of convergence." in report


def test_infer_line_stores_each_segments_convergence(recording, tmp_path, dask_client):
    """The recording's first 300 m in segments of 100 m (settling 10 m), each solve capped at one conjugate-gradient
    iteration: one step cannot solve the normal equations of a segment's some 700 to 1200 unknowns (a segment takes 2 to
    8 at the default tolerance), so every segment stops short."""
    capped = LineSettings(segment_length=100.0, settling=10.0, ls=LSParams(max_iterations=1))
    assert infer_line(head(recording, 300.0), tmp_path / "capped.zarr", settings=capped, client=dask_client).ok
    ds = open_line(tmp_path / "capped.zarr")
    assert ds.sizes["segment"] == 4  # from 0, 80, 160 and 240 m, the last 60 m long: over half a segment, kept
    np.testing.assert_array_equal(ds["iterations"].values, 1.0)
    np.testing.assert_array_equal(ds["converged"].values, 0.0)
    assert line_profile(ds).attrs["segments_converged"] == 0


def test_survey_and_report(line_store, rec_file, tmp_path, capsys, dask_client):
    store = shutil.copytree(line_store, tmp_path / "line.zarr")
    before = open_line(store).load()
    out = tmp_path / "survey"
    t0 = time.perf_counter()
    assert main(["survey", str(rec_file), "--out", str(out), "--store", str(store), "--resume", *LINE_ARGS,
                 "--scheduler", dask_client.scheduler.address]) == 0
    wall = time.perf_counter() - t0
    text = capsys.readouterr().out
    assert "4 ok, 0 failed, 0 pending; ran 0" in text, text  # a completed store resumed runs nothing
    table = check_survey(out)
    for name in SEGMENT_FIELDS:
        assert_bitwise(open_line(store)[name].values, before[name].values, name)
    # the report of the line store gives the same survey
    t1 = time.perf_counter()
    assert main(["report", str(store), "--out", str(tmp_path / "report")]) == 0
    print(f"\nsurvey (resumed, nothing to run) {wall:.1f} s, report {time.perf_counter() - t1:.1f} s")
    assert "(a line)" in capsys.readouterr().out
    pd.testing.assert_frame_equal(check_survey(tmp_path / "report"), table)
    # the page to zoom into as well, byte for byte (Bokeh's ids renamed: its counter ran on between the two)
    assert (tmp_path / "report" / "survey.html").read_bytes() == (out / "survey.html").read_bytes()
    assert "segment" in (tmp_path / "report" / "survey.md").read_text(encoding="utf-8").lower()
    # a second survey into the same directory, or a second report, is refused before any work
    stamps = {name: (out / name).read_bytes() for name in SURVEY_FILES}
    assert main(["survey", str(rec_file), "--out", str(out), "--store", str(store), "--resume", *LINE_ARGS,
                 "--workers", "1"]) == 2
    one_line_error(capsys, re.escape(str(out / "segments.csv")), "--overwrite")
    assert {name: (out / name).read_bytes() for name in SURVEY_FILES} == stamps
    assert main(["report", str(store), "--out", str(out)]) == 2
    one_line_error(capsys, "exist", "--overwrite")
    # and so is inferring into an existing line store
    assert main(["infer", str(rec_file), "--out", str(store), *LINE_ARGS, "--workers", "1"]) == 2
    one_line_error(capsys, re.escape(str(store)), "--resume", "--overwrite")


@pytest.mark.usefixtures("survey_figures_not_drawn")
def test_the_survey_appends_its_pass_to_the_history(line_store, rec_file, tmp_path, capsys, dask_client):
    """``survey --history``: the pass's rows are its ``segments.csv`` (read back through railmc.History, and counted in
    the file with sqlite3); the same pass again is refused before any work, and replaced with ``--replace``."""
    import hashlib
    import sqlite3

    store = shutil.copytree(line_store, tmp_path / "line.zarr")
    db = tmp_path / "history.sqlite"
    survey = ["survey", str(rec_file), "--store", str(store), "--resume", *LINE_ARGS,
              "--scheduler", dask_client.scheduler.address]
    history = ["--history", str(db), "--line-name", "Down Main", "--date", "2024-05-01"]
    assert main([*survey, "--out", str(tmp_path / "a"), *history, "--vehicle-name", "DMU 101"]) == 0
    assert "  history          pass 1 of line 'Down Main' on 2024-05-01 (" in capsys.readouterr().out
    table = pd.read_csv(tmp_path / "a" / "segments.csv")
    assert {"actual_D1_std", "D1_std_error"} <= set(table.columns)  # a simulated line's truth is kept too
    with railmc.History(db, create=False) as h:
        passes, segments = h.passes(), h.segments()
    pd.testing.assert_frame_equal(segments[list(table.columns)], table)
    row = passes.iloc[0]
    assert row["recording_sha256"] == hashlib.sha256(rec_file.read_bytes()).hexdigest()
    assert (row["line"], row["date"], row["vehicle_name"]) == ("Down Main", pd.Timestamp("2024-05-01"), "DMU 101")
    assert row["mean_speed_kmh"] == pytest.approx(150.0, abs=0.5)  # simulated at 150 km/h throughout
    assert row["vehicle"] == railmc.VehicleParams().to_dict() and row["info"]["segment_length"] == SEGMENT_LENGTH
    with sqlite3.connect(db) as conn:
        assert conn.execute("SELECT count(*), sum(D1_std) FROM railmc_segments").fetchone() == (
            len(table), pytest.approx(table["D1_std"].sum(), rel=1e-12))
    # the same pass again: refused before the recording is read
    assert main([*survey, "--out", str(tmp_path / "b"), *history]) == 2
    one_line_error(capsys, r"this recording is pass 1 of line 'Down Main' already: replace it with --replace$")
    assert not (tmp_path / "b").exists()
    assert main([*survey, "--out", str(tmp_path / "b"), *history, "--replace"]) == 0
    assert "  history          pass 2 of line 'Down Main'" in capsys.readouterr().out
    with railmc.History(db, create=False) as h:
        passes, segments = h.passes(), h.segments()
    assert passes["pass_id"].tolist() == [2] and pd.isna(passes["vehicle_name"].iloc[0])
    pd.testing.assert_frame_equal(segments[list(table.columns)], pd.read_csv(tmp_path / "b" / "segments.csv"))


def test_the_stitched_line_carries_the_recording_s_logger(line_store, tmp_path):
    """A store of a recording that stated its logger keeps it as ``recording_logger`` (the recording's attrs, prefixed):
    the stitched line gives it to the survey as ``logger``; a store of none gives none."""
    import zarr

    assert "logger" not in line_profile(line_store).attrs
    store = shutil.copytree(line_store, tmp_path / "logged.zarr")
    logger = '{"filter": "butterworth", "order": 2, "cutoff_hz": 110.0}'
    zarr.open_group(str(store), mode="r+").attrs["recording_logger"] = logger
    assert line_profile(store).attrs["logger"] == logger
