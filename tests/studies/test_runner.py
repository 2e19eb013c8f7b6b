"""Studies on Dask: worker-count independence, kill and resume, failures, locks, an existing scheduler."""
import asyncio
import json
import logging
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from interrupted_runs import cli_in_subprocess, kill_once_ok, wait_for_ok

from railmc import StoreError, StoreLockedError, open_results, run_study
from railmc.cli import main
from railmc.studies.cluster import TORNADO_CALLBACK_LOGGER, client_for
from railmc.studies.spec import study_from_dict
from railmc.studies.store import STORE_VERSION, StoreLock, lock_path, read_lock, store_lock

COMPARED = ("inferred_profile", "measured_acceleration", "ssd_error", "rms_error", "property_value")


def assert_same_results(a, b):
    np.testing.assert_array_equal(a["status"].values, b["status"].values)
    for name in COMPARED:
        np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)


@pytest.fixture(scope="module")
def tiny_study(tiny_spec):
    return study_from_dict(tiny_spec)


@pytest.mark.slow
def test_one_and_two_workers_agree(tiny_study, tiny_store, tmp_path):
    """The study on a local cluster of one worker of its own; tiny_store ran on the session's two workers.

    In CI, test_kill_and_resume compares the cases its run stored on a local cluster of one worker with tiny_store.
    """
    run = run_study(tiny_study, workers=1, out=tmp_path / "w1.zarr")
    assert run.ok and len(run.ran) == 8
    assert_same_results(open_results(tiny_store), open_results(tmp_path / "w1.zarr"))


def test_store_layout(tiny_store, tiny_study):
    ds = xr.open_zarr(tiny_store, consolidated=False)
    assert dict(ds.sizes) == {"method": 1, "uncertainty": 2, "test": 5, "scan": ds.sizes["scan"], "property": 8}
    assert list(ds["method"].values) == ["least_squares"]  # a study file's default method
    assert ds["inferred_profile"].dims == ("method", "uncertainty", "test", "scan")
    assert ds["ssd_error"].dims == ("method", "uncertainty", "test")
    assert ds["measured_acceleration"].dims == ("uncertainty", "test", "scan")
    assert ds["inferred_profile_std"].attrs["units"] == "m"
    assert ds["property_value"].dims == ("uncertainty", "test", "property")
    assert ds["ssd_error"].attrs["units"] == "mm2 m-1"
    assert ds["rms_error"].attrs["units"] == "mm"
    assert ds["actual_profile"].attrs["units"] == "m" and ds["x"].attrs["units"] == "m"
    assert all("long_name" in ds[v].attrs for v in ds.data_vars)
    # one unit per property: stiffness, damping, mass
    units = dict(zip(ds["property"].values, ds["units"].values))
    assert units["kpw"] == "N/m" and units["cpw"] == "N s/m" and units["mba"] == "kg"
    assert "units" in ds["property_value"].attrs and "units" in ds["nominal"].attrs
    assert ds.attrs["fingerprint"] == tiny_study.fingerprint()
    assert json.loads(ds.attrs["study"])["seed"] == 11
    prov = json.loads(ds.attrs["provenance"])
    assert {"railmc", "numpy", "dask", "zarr", "numba"} <= set(prov["versions"])
    assert {"cpu", "numba_target", "blas"} <= set(prov["machine"])
    assert isinstance(ds.attrs["first_profile_scan"], int) and isinstance(ds.attrs["profile_length"], float)
    status = ds["status"].values.astype(str)
    assert (status[0, :3] == "ok").all() and (status[0, 3:] == "unused").all()
    assert (status[1] == "ok").all()
    assert not lock_path(tiny_store).exists()  # released at the end of the run
    # level 0: the drawn properties are the nominal ones
    np.testing.assert_array_equal(ds["property_value"].isel(uncertainty=0, test=0), ds["nominal"])
    assert not np.array_equal(ds["property_value"].isel(uncertainty=1, test=0), ds["nominal"])


def test_existing_store_refused_and_other_study_not_resumed(tiny_study, tiny_store, tmp_path, dask_client):
    with pytest.raises(StoreError, match="exists.*--resume.*--overwrite"):
        run_study(tiny_study, dask_client, out=tiny_store)
    other = study_from_dict({**tiny_study.model_dump(mode="json", exclude={"sensitivity"}), "seed": 12})
    with pytest.raises(StoreError, match="another study"):
        run_study(other, dask_client, out=tiny_store, resume=True)
    with pytest.raises(StoreError, match="not a railmc store"):
        open_results(tmp_path)
    with pytest.raises(ValueError, match="--resume and --overwrite"):
        run_study(tiny_study, dask_client, out=tiny_store, resume=True, overwrite=True)


def test_a_store_of_an_older_version_is_replaced_with_overwrite_only(tiny_study, tiny_store, tmp_path, dask_client):
    import zarr

    old = copy_store(tiny_store, tmp_path / "old.zarr")
    # version 3 is still read (tests/test_deprecation.py); version 2 is not
    zarr.open_group(str(old), mode="r+").attrs["railmc_store_version"] = STORE_VERSION - 2
    with pytest.raises(StoreError, match=f"of version {STORE_VERSION - 2}"):
        open_results(old)
    with pytest.raises(StoreError, match="exists.*--overwrite"):
        run_study(tiny_study, dask_client, out=old)
    run_study(tiny_study, dask_client, out=old, overwrite=True)
    assert open_results(old).attrs["railmc_store_version"] == STORE_VERSION
    # anything else is never replaced
    (tmp_path / "other.zarr").mkdir()
    with pytest.raises(StoreError, match="not a railmc store"):
        run_study(tiny_study, dask_client, out=tmp_path / "other.zarr", overwrite=True)
    assert (tmp_path / "other.zarr").is_dir()


def dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def copy_store(src, dst):
    import shutil

    shutil.copytree(src, dst)
    return dst


def test_live_lock_refuses_a_second_writer_and_overwrite(tiny_study, tiny_store, tmp_path, dask_client):
    path = copy_store(tiny_store, tmp_path / "locked.zarr")
    before = open_results(path).load()
    with store_lock(path):  # this process writes the store
        lock = read_lock(path)
        assert lock.pid == os.getpid() and lock.live
        for kwargs in ({"overwrite": True}, {"resume": True}, {}):
            with pytest.raises(StoreLockedError, match=f"process {os.getpid()}"):
                run_study(tiny_study, dask_client, out=path, **kwargs)
    assert_same_results(open_results(path), before)  # nothing of the first writer's work was lost
    assert read_lock(path) is None


def test_stale_lock_is_named_and_taken_over_by_resume(tiny_study, tiny_store, tmp_path, dask_client):
    path = copy_store(tiny_store, tmp_path / "stale.zarr")
    pid = dead_pid()
    stale = StoreLock(socket.gethostname(), pid, 1.0, time.time())
    lock_path(path).write_text(json.dumps(stale.__dict__))
    assert not read_lock(path).live
    with pytest.raises(StoreError, match=f"stale.*{pid}|{pid}.*stale"):
        run_study(tiny_study, dask_client, out=path)
    run = run_study(tiny_study, dask_client, out=path, resume=True)
    assert any(str(pid) in note for note in run.notes)
    assert read_lock(path) is None


def test_a_run_that_cannot_start_writes_nothing(tiny_study, tmp_path, capsys, study_toml, tiny_spec):
    out = tmp_path / "never.zarr"
    with pytest.raises(ValueError, match="workers"):
        run_study(tiny_study, workers=-2, out=out)
    port = free_port()
    with pytest.raises(ConnectionError, match=f"127.0.0.1:{port}"):
        run_study(tiny_study, scheduler=f"tcp://127.0.0.1:{port}", out=out, connect_timeout=1.0)
    assert not out.exists()
    path = study_toml(tiny_spec)
    for argv in (["--workers", "0"], ["--workers", "-2"], ["--resume", "--overwrite"],
                 ["--scheduler", f"tcp://127.0.0.1:{port}", "--connect-timeout", "1"]):
        assert main(["run", str(path), "--out", str(out), *argv]) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
        assert not out.exists()
    assert "127.0.0.1" in err


def run_in_subprocess(study_file, out, *extra):
    return cli_in_subprocess("run", study_file, "--workers", "1", "--out", out, *extra)


def test_kill_and_resume(tiny_study, tiny_store, tmp_path, study_toml, tiny_spec, dask_client):
    """Killed on one worker of its own local cluster, resumed on the session's two: the same results as tiny_store
    (so one and two workers agree too)."""
    out = tmp_path / "killed.zarr"
    with run_in_subprocess(study_toml(tiny_spec), out) as proc:
        ok_before = kill_once_ok(proc, open_results, out, 2)
    assert ok_before is not None, "the run ended before it could be killed"
    ok_before = open_results(out)["status"].values.astype(str) == "ok"  # a case may land before the kill
    assert ok_before.sum() < 8, "every case finished before the kill"
    assert read_lock(out) is not None and not read_lock(out).live  # the killed run's lock is stale
    before = open_results(out).load()
    calls = []
    run = run_study(tiny_study, dask_client, out=out, resume=True, progress=lambda *args: calls.append(args))
    assert run.ok
    assert len(run.ran) == 8 - ok_before.sum()  # the finished cases are not run again
    todo = len(run.ran)  # the progress counts the cases run: first 0 of them, as they are submitted, then each
    assert calls == [(done, 0, todo) for done in range(todo + 1)]
    after = open_results(out).load()
    np.testing.assert_array_equal(after["finished_at"].values[ok_before], before["finished_at"].values[ok_before])
    assert_same_results(after, open_results(tiny_store))


def test_ctrl_c_stops_with_one_line_and_keeps_the_stored_cases(tmp_path, study_toml, tiny_spec):
    out = tmp_path / "interrupted.zarr"
    with run_in_subprocess(study_toml(tiny_spec), out) as proc:
        assert wait_for_ok(proc, open_results, out, 2) is not None, "the run ended before it could be interrupted"
        os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C sends to the terminal's process group
        _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130
    *progress, last = [line for line in err.strip().splitlines() if line.strip()]
    # stderr is a pipe: the progress lines of a log (see test_progress), then the one line of the interruption
    assert progress and all(line.startswith("tiny cases: ") for line in progress), err
    stored = int((open_results(out)["status"].values.astype(str) == "ok").sum())
    assert last == f"railmc run: interrupted: {stored} of 8 cases stored in {out}; continue with --resume"
    assert read_lock(out) is None


def waits_in_sync(thread_id) -> bool:
    """Whether the thread waits in distributed's ``sync`` for its coroutine (in sync's own ``wait``)."""
    frame = sys._current_frames().get(thread_id)
    while frame is not None:
        code = frame.f_code
        if code.co_name == "wait" and Path(code.co_filename).parts[-2:] == ("distributed", "utils.py"):
            return True
        frame = frame.f_back
    return False


def sync_interrupted_before_it_starts(client):
    """Interrupt (SIGINT to this thread) distributed's ``sync`` of a coroutine while the client's event loop is held,
    so that the loop runs sync's cancel before the coroutine: the race of a Ctrl-C. Raises the KeyboardInterrupt
    once the loop has run the cancel."""
    from distributed.utils import sync

    me, release = threading.get_ident(), threading.Event()

    def hold():  # on the loop: interrupt the waiting thread, then hold the loop until it has taken the interrupt
        deadline = time.monotonic() + 30.0
        while not waits_in_sync(me) and time.monotonic() < deadline:
            time.sleep(0.005)
        signal.pthread_kill(me, signal.SIGINT)
        release.wait(30.0)

    client.loop.add_callback(hold)
    try:
        sync(client.loop, asyncio.sleep, 0)
    except KeyboardInterrupt:
        release.set()
        sync(client.loop, asyncio.sleep, 0)  # queued after the cancel: returns once the loop has run it
        raise
    release.set()
    pytest.fail("the sync was not interrupted")


class Records(logging.Handler):
    def __init__(self):
        super().__init__()
        self.records = []

    def emit(self, record):
        self.records.append(record)


@pytest.mark.skipif(threading.current_thread() is not threading.main_thread(), reason="SIGINT reaches the main thread")
def test_an_interrupted_client_leaves_no_traceback_of_distributeds_sync(dask_client):
    """The race of test_ctrl_c_stops_with_one_line..., made certain: a Ctrl-C that stops a run while distributed's
    sync waits for a coroutine the loop has not started. Tornado then logs sync's cancel failing (a NameError, with
    its traceback, on stderr beside the interruption's one line); within client_for that record is dropped, and no
    other."""
    logger = logging.getLogger(TORNADO_CALLBACK_LOGGER)
    caught, kept = Records(), list(logger.filters)
    logger.addHandler(caught)
    try:
        for f in kept:  # as before any interruption of this process
            logger.removeFilter(f)
        with pytest.raises(KeyboardInterrupt):
            sync_interrupted_before_it_starts(dask_client)
        assert [(r.exc_info[0], r.getMessage().split("(")[0]) for r in caught.records] == [
            (NameError, "Exception in callback functools.partial")], "the race was not made: nothing to mend"
        caught.records.clear()
        with pytest.raises(KeyboardInterrupt), client_for(dask_client):
            sync_interrupted_before_it_starts(dask_client)
        assert caught.records == []
        # another NameError, and another error, still pass
        for error in (NameError("name 'x' is not defined"), ValueError("x")):
            try:
                raise error
            except type(error):
                logger.error("Exception in callback", exc_info=True)
        assert [r.exc_info[0] for r in caught.records] == [NameError, ValueError]
    finally:
        logger.removeHandler(caught)
        for f in kept:
            if f not in logger.filters:
                logger.addFilter(f)


def test_failed_cases_are_recorded_and_the_rest_finish(failing_store, capsys):
    ds = open_results(failing_store)
    status = ds["status"].values.astype(str)
    assert (status == "failed").sum() == 2 and (status == "ok").sum() == 3
    errors = [str(e) for e in ds["error"].values[status == "failed"]]
    assert all("lead_in" in e for e in errors)
    ssd = ds["ssd_error"].isel(method=0).values
    assert np.isfinite(ssd[status == "ok"]).all()
    assert np.isnan(ssd[status == "failed"]).all()
    # a failed case keeps its drawn values: a car fits only while Lv + Lb + 5 m < lead_in
    lv = ds["property_value"].sel(property="Lv").values
    assert (lv[status == "failed"] >= 20.0 - 5.0 - 3.0).all()
    assert (lv[status == "ok"] < 20.0 - 5.0 - 3.0).all()


def test_failed_cases_exit_1_and_are_listed(tmp_path, capsys, study_toml, failing_spec, dask_client):
    path = study_toml(failing_spec)
    out = tmp_path / "f.zarr"
    assert main(["run", str(path), "--scheduler", dask_client.scheduler.address, "--out", str(out)]) == 1
    text = capsys.readouterr().out
    assert "failed" in text and "lead_in" in text and "RMS error" in text


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_an_existing_scheduler(tiny_store, tmp_path, study_toml, tiny_spec, dask_client):
    """The command line's run on a scheduler it did not start (the session cluster's): the same results.

    test_existing_scheduler (slow) does the same on a scheduler and workers of their own processes."""
    out, address = tmp_path / "remote.zarr", dask_client.scheduler.address
    assert main(["run", "--scheduler", address, "--out", str(out), str(study_toml(tiny_spec))]) == 0
    assert_same_results(open_results(out), open_results(tiny_store))


@pytest.mark.slow
def test_existing_scheduler(tiny_store, tmp_path, study_toml, tiny_spec):
    """A scheduler and two workers started from distributed's command line, as on a cluster of machines."""
    from distributed import Client

    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                               "--port", str(port), "--no-dashboard"], env=env, start_new_session=True,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address,
                                       "--nworkers", "2", "--nthreads", "1", "--no-dashboard"], env=env,
                                      start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        deadline = time.time() + 60
        while True:
            try:
                with Client(address, timeout=5) as c:
                    c.wait_for_workers(2, timeout=60)
                break
            except OSError:
                if time.time() > deadline:
                    raise
                time.sleep(0.5)
        out = tmp_path / "remote.zarr"
        assert main(["run", "--scheduler", address, "--out", str(out), str(study_toml(tiny_spec))]) == 0
        assert_same_results(open_results(out), open_results(tiny_store))
    finally:
        for p in procs:
            os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)


def test_truth_and_belief_are_both_recorded(dask_client, tmp_path):
    from railmc import simulate
    from railmc.studies.runner import actual_profile

    spec = {"name": "truth", "seed": 4, "profile": {"length": 6.0, "seed": 3}, "levels": {"0.0": 1, "0.1": 1},
            "truth": {"simulation": {"substeps": 2}, "contact": {"law": "hertz"}}}
    study = study_from_dict(spec)
    out = tmp_path / "truth.zarr"
    assert run_study(study, dask_client, out=out).ok
    ds = open_results(out)
    truth, belief = json.loads(ds.attrs["truth_model"]), json.loads(ds.attrs["belief_model"])
    assert truth["sim"]["substeps"] == 2 and truth["contact"]["law"] == "hertz"
    assert belief["sim"]["substeps"] == 1 and belief["contact"]["law"] == "linear"
    # the measurement comes from the truth, not from the model the inference believes
    vehicle, track, contact, sim = study.truth_params
    clean = simulate(actual_profile(study), vehicle=vehicle, track=track, contact=contact, sim=sim)
    np.testing.assert_array_equal(ds["clean_acceleration"].values, clean["bogie_acceleration"].values)
    believed = simulate(actual_profile(study))
    assert not np.array_equal(ds["clean_acceleration"].values, believed["bogie_acceleration"].values)


def test_a_method_failing_beside_the_primary_leaves_the_case_and_its_results(tmp_path, dask_client):
    """Double integration refuses a record shorter than its band; least squares, the primary, stands."""
    from railmc.reporting.methods import method_failures, methods_table
    from railmc.studies.store import method_error_text

    spec = {"name": "mixed", "seed": 9, "profile": {"length": 10.0, "seed": 2}, "levels": {"0.0": 2},
            "method": ["least_squares", "double_integration"]}
    store = tmp_path / "mixed.zarr"
    run = run_study(study_from_dict(spec), dask_client, out=store)
    assert not run.failed
    ds = open_results(store)
    assert (ds["status"].values[0, :2].astype(str) == "ok").all()
    rms = ds["rms_error"].values[:, 0, :2]
    assert np.isfinite(rms[0]).all() and np.isnan(rms[1]).all()
    errors = method_error_text(ds)
    assert all(e == "" for e in errors[0, 0, :2])
    assert all("double_integration" in e and "shorter than the band" in e for e in errors[1, 0, :2])
    table = methods_table(store)
    assert list(table["ok"]) == [2, 0]
    failures = method_failures(store)
    assert list(failures["method"]) == ["double_integration"] and list(failures["failed"]) == [2]
    # the primary failing still fails the case
    spec = {**spec, "name": "primary", "method": ["double_integration", "least_squares"]}
    run = run_study(study_from_dict(spec), dask_client, out=tmp_path / "primary.zarr")
    assert len(run.failed) == 2


def test_a_case_draws_its_properties_with_the_studys_design(monkeypatch):
    # the case's noise and inference faked away: the primary method failing keeps the drawn values
    import railmc.inference
    from railmc.studies.runner import run_case

    def no_inference(*args, **kwargs):
        raise RuntimeError("no inference here")

    monkeypatch.setattr(railmc.inference, "add_noise", lambda clean, noise, seed: clean)
    monkeypatch.setattr(railmc.inference, "infer", no_inference)
    study = study_from_dict({"name": "t", "seed": 3, "design": "lhs", "levels": {"0.1": 4},
                             "properties": {"kpw": {"distribution": "uniform", "low": 0.8, "high": 1.2}, "ks": {}}})
    vehicle, track, _, _ = study.belief_params
    for j in range(4):
        out = run_case(study, xr.Dataset(), 0, j)
        assert out["status"] == "failed" and "no inference here" in out["error"]
        np.testing.assert_array_equal(out["property_value"], study.case_properties(0, j, vehicle, track)[2].values)
