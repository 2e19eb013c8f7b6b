"""Fixtures shared by the test files: one Dask cluster, study files from dicts, small real stores.

The test processes run BLAS on one thread, as distributed runs each Dask worker
(``distributed.nanny.pre-spawn-environ``): the suite runs in two processes on two cores
(README.md), beside the session cluster's workers, and OpenBLAS's threads, spinning while
they wait for a core, made the banded Cholesky factors of least squares (the prior weight's
search) two to ten times slower in a test process than on a worker. The thread count does
not change the results: with two threads in the test process too, the line's segments
inferred there equalled the workers' bit for bit (tests/studies/test_line.py).
"""
import logging
import os
import sys
import warnings
from pathlib import Path

# before numpy loads its BLAS (read when the library loads), and for the processes the tests start
for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_name] = "1"

import pytest  # noqa: E402
import tomli_w  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402

from railmc import run_study  # noqa: E402
from railmc.studies.spec import study_from_dict  # noqa: E402

# and for a BLAS loaded before this file (by a plugin that imports numpy)
threadpool_limits(limits=1, user_api="blas")

ROOT = Path(__file__).resolve().parent.parent
# the test files import the shared oracles and helpers of this folder by module name, which
# --import-mode=importlib (pyproject.toml) does not put on sys.path
TESTS = str(Path(__file__).resolve().parent)
if TESTS not in sys.path:
    sys.path.insert(0, TESTS)

SMALL = {"name": "small", "seed": 5, "profile": {"length": 10.0, "seed": 2},
         "levels": {"0.0": 4, "0.05": 4, "0.10": 4}}
# drawing the bogie spacing with a short lead-in makes some drawn cars too long to fit
FAILING = {"name": "failing", "seed": 3, "properties": ["Lv", "kpw"], "profile": {"length": 6.0},
           "simulation": {"lead_in": 20.0}, "levels": {"0.0": 1, "0.1": 4}}
TINY = {"name": "tiny", "seed": 11, "profile": {"length": 10.0, "seed": 2}, "levels": {"0.0": 3, "0.1": 5}}


def pytest_configure(config):
    """Compile every kernel once, in the process that starts the test processes, before they start.

    The kernels are cached on disk (railmc.kernels.decorators); on a fresh clone each test
    process and each worker of their clusters would otherwise compile the same kernels at the
    same time, each paying some 20 s of CPU, then load what one of them wrote. Here one process
    compiles them (a tiny simulation and a least-squares inference reach every kernel) and
    every later process loads them. An xdist test process (``workerinput``) does nothing.
    """
    if hasattr(config, "workerinput"):
        return
    from railmc import fra_profile, infer, simulate
    from railmc.studies.cluster import warm_up

    warm_up()
    with warnings.catch_warnings():  # 3 m: its weight search may end at its grid's edge
        warnings.simplefilter("ignore")
        infer(simulate(fra_profile(3.0, seed=1)), method="least_squares")


#: The test files that take longest, in the order they start (paths below tests/): the rest follow in their order.
#: With ``--dist loadfile`` each file runs whole in one process, taken from the queue as the process frees up;
#: started first, the long files run beside the many short ones instead of one of them ending the run alone.
LONGEST_FIRST = ("studies/test_line.py", "studies/test_runner.py", "reporting/test_report.py",
                 "inference/test_least_squares.py", "test_cli_reading.py", "studies/test_factors.py",
                 "reporting/test_factor_report.py", "reporting/test_reproducible.py", "reporting/test_survey.py",
                 "test_simulation_speed.py", "test_simulation_ivp.py", "test_cli.py",
                 "inference/test_recording_inference.py", "inference/test_passes.py")


def pytest_collection_modifyitems(config, items):
    """Put the files of :data:`LONGEST_FIRST` first, each file's tests in their order."""
    rank = {name: k for k, name in enumerate(LONGEST_FIRST)}

    def key(item):
        path = Path(str(item.path)).resolve()
        name = path.relative_to(ROOT / "tests").as_posix() if path.is_relative_to(ROOT / "tests") else ""
        return rank.get(name, len(rank))

    items.sort(key=key)  # stable: the other files, and the tests within a file, keep their order


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return ROOT


@pytest.fixture(scope="session")
def dask_client():
    """One local Dask cluster (2 single-threaded worker processes) for every test that needs any cluster.

    The studies are given the client; dask's own collections that a test process computes
    (a store's variables are read without dask, ``open_results``, ``open_line``) use dask's
    threads in this process, as ``railmc report`` would with no cluster, instead of a round trip
    through the cluster's scheduler and workers for each small computation.
    """
    import dask
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                      silence_logs=logging.ERROR) as cluster, Client(cluster) as client:
        with dask.config.set(scheduler="threads"):
            yield client


@pytest.fixture
def study_toml(tmp_path):
    """Write a study given as a dict to a TOML file in the test's directory; returns its path."""

    def write(spec: dict, name: str = "study.toml") -> Path:
        path = tmp_path / name
        path.write_text(tomli_w.dumps(spec), encoding="utf-8")
        return path

    return write


def study_store(tmp_path_factory, client, spec):
    """A real store of a study, made by the runner once per test session."""
    path = tmp_path_factory.getbasetemp() / "railmc_stores" / f"{spec['name']}.zarr"
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        run_study(study_from_dict(spec), client, out=path)
    return path


@pytest.fixture(scope="session")
def small_store(tmp_path_factory, dask_client):
    return study_store(tmp_path_factory, dask_client, SMALL)


@pytest.fixture(scope="session")
def failing_store(tmp_path_factory, dask_client):
    return study_store(tmp_path_factory, dask_client, FAILING)


@pytest.fixture(scope="session")
def tiny_spec():
    return dict(TINY)


@pytest.fixture(scope="session")
def failing_spec():
    return dict(FAILING)


@pytest.fixture(scope="session")
def small_spec():
    return dict(SMALL)


@pytest.fixture(scope="session")
def tiny_store(tmp_path_factory, dask_client):
    return study_store(tmp_path_factory, dask_client, TINY)


@pytest.fixture
def survey_figures_not_drawn(monkeypatch):
    """:func:`report_helpers.write_placeholder_survey_figures` for one test."""
    from report_helpers import write_placeholder_survey_figures

    write_placeholder_survey_figures(monkeypatch)


@pytest.fixture
def figures_not_drawn(monkeypatch):
    """:func:`report_helpers.write_placeholder_figures` for one test."""
    from report_helpers import write_placeholder_figures

    write_placeholder_figures(monkeypatch)
