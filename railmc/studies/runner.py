"""Running a study: every inference of a Monte Carlo study as a Dask task, into one store.

By default the study runs on a :class:`dask.distributed.LocalCluster` of this machine
(worker processes, one thread each, so Numba and BLAS do not compete); given a scheduler
address it runs on an existing Dask cluster instead. The actual profile and its clean
simulation are computed once and sent to every worker; each case adds its own noise,
draws its own properties (:meth:`Study.case_properties`) and runs its own inference, every draw
seeded from ``(root seed, uncertainty, test, purpose)`` (a property design's from its level's
``(root seed, uncertainty, 0, "design")``), so a case's result does not depend on where, when
or beside what it ran. The process that runs the study is the store's only writer.
"""
from __future__ import annotations

import json
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from ..errors import StoreError
from . import store as _store
from .cluster import CONNECT_TIMEOUT, check_workers, client_for, map_parts, scatter
from .factors import coordinate_value
from .progress import Progress
from .spec import Study

__all__ = ["StudyRun", "actual_profile", "clean_simulation", "run_case", "run_study", "run_serial", "describe",
           "tests_still_needed", "more_tests", "check_until", "MAX_TESTS", "run_cell_case", "case_profile",
           "cell_simulations",
           "convergence_summary"]


@dataclass
class StudyRun:
    """What a run did: the store and the cases that ran, succeeded and failed."""

    path: Path
    ran: list = field(default_factory=list)
    failed: dict = field(default_factory=dict)  # (level index, test index) -> message
    wall_time: float = 0.0  #: the whole run (s)
    startup_time: float = 0.0  #: cluster start, worker set-up and data scatter (s)
    compute_time: float = 0.0  #: first submission to last result written (s)
    dashboard: str | None = None
    notes: list = field(default_factory=list)  #: things the user should know (a stale lock taken over)
    batches: int = 0  #: batches of tests a run until a half-width added
    until: float | None = None  #: the target half-width of a run that added tests until it was met

    @property
    def ok(self) -> bool:
        return not self.failed


def actual_profile(study: Study) -> xr.DataArray:
    """The study's actual profile: random FRA, or read from the user's file."""
    from ..model.irregularity import fra_profile

    spec = study.profile
    if spec.file is None:
        return fra_profile(spec.length, track_class=spec.track_class, seed=spec.seed, band=spec.band)
    from ..io import read_dataset, read_profile_csv

    path = Path(spec.file)
    if not path.is_file():
        raise ValueError(f"profile.file: no such file {str(path)!r}")
    if path.suffix.lower() == ".csv":
        return read_profile_csv(path)
    ds = read_dataset(path)
    if "profile" not in ds:
        raise ValueError(f"profile.file: {path} has no variable 'profile'")
    return ds["profile"]


def clean_simulation(study: Study, profile: xr.DataArray | None = None) -> xr.Dataset:
    """The noise-free measurement of the actual profile (made if not given) by the study's truth model.

    The truth is the study's nominal model unless its ``[truth]`` table says otherwise.
    """
    from ..simulation import simulate

    vehicle, track, contact, sim = study.truth_params
    return simulate(actual_profile(study) if profile is None else profile, vehicle=vehicle, track=track,
                    contact=contact, sim=sim)


def run_case(study: Study, clean: xr.Dataset | None, level_index: int, test_index: int,
             perturbation: float = 0.0) -> dict:
    """One case of the study: noise and property draws seeded by the case, then every method on them.

    ``clean``: the study's clean simulation; a study whose profile varies simulates the
    case's own (``clean`` is not used, and may be None).

    ``perturbation`` adds seeded Gaussian noise of that fraction of each signal's std to the
    measurement (1e-12: a run that differs from the plain one by round-off only). Returns
    the case's record: per method (in the study's order) the errors of
    :data:`railmc.studies.store.METHOD_SCALARS` and the inferred profile and its band; the
    case's measurement, drawn properties and wall time.
    """
    from ..inference import add_noise, infer

    t0 = time.perf_counter()
    level = study.levels[level_index].uncertainty
    own: dict[str, Any] = {}
    if study.profile.vary:  # the case measures a profile of its own
        profile = case_profile(study, level_index, test_index)
        clean = clean_simulation(study, profile)
        own = {"profile": clean["profile"].values, "clean_acceleration": clean["bogie_acceleration"].values}
    elif clean is None:
        raise ValueError("run_case needs the study's clean simulation (only a varying profile makes its own)")
    measured = add_noise(clean, study.noise, seed=study.case_seed(level_index, test_index, "noise"))
    if perturbation:
        rng = np.random.default_rng(study.case_seed(level_index, test_index, "roundoff"))
        for name in _store.recorded_channels(measured):
            a = measured[name]
            measured[name] = a + perturbation * float(a.std()) * rng.standard_normal(a.shape)
    vehicle, track, contact, sim = study.belief_params
    vehicle, track, drawn = study.case_properties(level_index, test_index, vehicle, track)
    per_method, method_errors = [], []
    for k, variant in enumerate(study.variants):
        seed = study.case_seed(level_index, test_index, "ce" if variant.method == "ce" else "posterior")
        options = dict(variant.options)
        if options.get("estimate"):
            options["estimate_uncertainty"] = level
        try:
            result = infer(measured, method=variant.method, vehicle=vehicle, track=track, contact=contact, sim=sim,
                           seed=seed, **options)
        except Exception as exc:
            failure = _failure(exc)
            failure["error"] = f"method {variant.label}: {failure['error']}"
            if k == 0:  # the primary method makes the case; keep the drawn values: they are often why
                return {**failure, "property_value": drawn.values, "wall_time": time.perf_counter() - t0}
            # another method failing leaves the case, and the other methods' results, standing
            per_method.append(_store.failed_method_record(measured.sizes["scan"], study.properties))
            method_errors.append(failure["error"])
            continue
        per_method.append(_store.method_record(result, study.properties))
        method_errors.append("")
    names = {name for m in per_method for name in m}
    out: dict[str, Any] = {name: np.array([m.get(name, np.nan) for m in per_method]) for name in sorted(names)}
    out.update(own)
    out.update(
        status="ok", error="", method_error=method_errors,
        measured_acceleration=measured["bogie_acceleration"].values,
        property_value=drawn.values,
        wall_time=time.perf_counter() - t0,
        finished_at=time.time(),
    )
    return out


def run_case_guarded(study: Study, clean: xr.Dataset | None, perturbation: float, case: tuple[int, ...]) -> dict:
    """:func:`run_case` of one ``(level index, test index)``, a failure returned rather than raised."""
    try:
        level_index, test_index = case
        return run_case(study, clean, level_index, test_index, perturbation=perturbation)
    except Exception as exc:
        return _failure(exc)


def run_cell_case(study: Study, cleans: dict, perturbation: float, case: tuple[int, ...]) -> dict:
    """:func:`run_case_guarded` of one case of any study: ``case`` is the cell's index along each factor dim,
    then (level index, test index); ``cleans`` maps a cell's index to its clean simulation."""
    cell = study.cell(case[:-2])
    return run_case_guarded(cell, cleans[case[:-2]], perturbation, case[-2:])


def case_profile(study: Study, level_index: int, test_index: int) -> xr.DataArray:
    """The actual profile of one case of a study whose profile varies (``[profile] vary = true``)."""
    from ..model.irregularity import fra_profile

    spec = study.profile
    return fra_profile(spec.length, track_class=spec.track_class, band=spec.band,
                       seed=study.case_seed(level_index, test_index, "profile"))


def cell_simulations(study: Study) -> dict:
    """Each cell's clean simulation (its index -> the simulation), made once for the cells that share one."""
    made: dict[str, xr.Dataset] = {}
    out = {}
    for index, _, cell in study.cells():
        key = json.dumps([[p.to_dict() for p in cell.truth_params], cell.profile.model_dump(mode="json")],
                         sort_keys=True)
        if key not in made:
            made[key] = clean_simulation(cell)
        out[index] = made[key]
    return out


def _failure(exc: BaseException) -> dict:
    text = "".join(traceback.format_exception_only(type(exc), exc)).strip()
    return {"status": "failed", "error": text[:2000], "finished_at": time.time()}


#: The most tests of one (cell, level) a run ``until`` a half-width adds up to, unless told.
MAX_TESTS = 100


def check_until(study: Study, until: float | None, max_tests: int | None) -> int | None:
    """Check ``until`` and ``max_tests`` of :func:`run_study`; returns the most tests of one (cell, level)."""
    if until is None:
        if max_tests is not None:
            raise ValueError("max_tests (--max-tests) caps the tests that until (--until) adds; give until too")
        return None
    if isinstance(until, bool) or not (isinstance(until, (int, float)) and 0 < until < 1):
        raise ValueError(f"until (--until) is a relative half-width, a number between 0 and 1 (0.1: +-10 %), "
                         f"got {until!r}")
    max_tests = MAX_TESTS if max_tests is None else max_tests
    if isinstance(max_tests, bool) or not isinstance(max_tests, int) or max_tests < max(study.n_tests):
        raise ValueError(f"max_tests (--max-tests) must be a whole number at least the study's largest level "
                         f"({max(study.n_tests)} tests), got {max_tests!r}")
    return max_tests


def tests_still_needed(ds: xr.Dataset, until: float) -> tuple[np.ndarray, np.ndarray]:
    """Per (cell, level) of a store: the tests it has, and the tests it still needs to meet ``until`` (0: met).

    A (cell, level) meets ``until`` when every method's estimate of every metric of
    :data:`railmc.studies.convergence.DEFAULT_METRICS` does (a metric no ok case defines is
    passed over); one that does not still needs the extrapolated tests beyond those it has,
    at least one, the most any method and metric needs.
    """
    from .convergence import DEFAULT_METRICS, tests_needed

    status = np.asarray(ds["status"].values).astype(str)
    present = (status != "unused").sum(axis=-1)  # tests of each (cell, level) so far
    dims = [d for d in ds["status"].dims if d != "test"]
    need = np.zeros(present.shape, dtype=int)
    for metric in DEFAULT_METRICS:
        if metric not in ds:
            continue
        needed = tests_needed(ds, metric, until)
        undefined = (needed["cases"] > 0) & (needed["tests"] == 0)
        short = (~(needed["met"] | undefined)).transpose(..., *dims)
        wanted = needed["tests_needed"].fillna(0).transpose(..., *dims)
        # over the methods: the most any of them still needs
        gap = np.where(short.values, np.maximum(wanted.values - present, 1), 0)
        need = np.maximum(need, gap.reshape((-1,) + present.shape).max(axis=0))
    return present, need


def more_tests(study: Study, path: Path, until: float, max_tests: int) -> list[tuple[int, ...]]:
    """The next batch of tests of a run ``until`` a half-width: each (cell, level) not converged gets the tests
    :func:`tests_still_needed` says, at most its level's declared tests, up to ``max_tests`` in all."""
    present, need = tests_still_needed(_store.open_results(path), until)
    batch = np.asarray(study.n_tests)
    need = np.minimum(np.minimum(need, batch), max_tests - present)
    cases: list[tuple[int, ...]] = []
    for index in np.ndindex(present.shape):
        first = int(present[index])
        cases.extend(tuple(int(k) for k in index) + (j,) for j in range(first, first + max(int(need[index]), 0)))
    return cases


def _cases_to_resume(study: Study, path: Path, perturbation: float,
                     max_tests: int | None = None) -> list[tuple[int, ...]]:
    ds = _store.open_results(path)
    if ds.attrs.get("fingerprint") != study.fingerprint():
        raise StoreError(
            f"{path} holds another study (fingerprint {ds.attrs.get('fingerprint')}, this study's is "
            f"{study.fingerprint()}): it cannot be resumed with this study file")
    if float(ds.attrs.get("measurement_perturbation", 0.0)) != perturbation:
        raise StoreError(f"{path} was run with measurement perturbation "
                         f"{ds.attrs.get('measurement_perturbation', 0.0)}, not {perturbation}")
    if max_tests is not None and max_tests > ds.sizes["test"]:
        raise StoreError(f"{path} has room for {ds.sizes['test']} tests of a level; --max-tests {max_tests} "
                         f"needs a new store (--overwrite)")
    status = ds["status"].values.astype(str)
    # every case the store holds that is not done: the declared ones, and those a run until a half-width added
    return [tuple(int(k) for k in case) for case in np.argwhere((status == "pending") | (status == "failed"))]


def run_study(study: Study, client=None, *, scheduler: str | None = None, workers: int | None = None,
              resume: bool = False, out=None, progress: Progress | None = None, overwrite: bool = False,
              on_start=None, perturbation: float = 0.0, connect_timeout: float = CONNECT_TIMEOUT,
              until: float | None = None, max_tests: int | None = None) -> StudyRun:
    """Run every case of a study (or, with ``resume``, every case not yet ok) into its store.

    Nothing is written until the cluster is up; the store holds a lock while it is written,
    so that a second writer is refused (see :mod:`railmc.studies.store`).

    Parameters
    ----------
    study : Study
    client : distributed.Client, optional
        Run on this client's cluster; else ``scheduler`` or a new local cluster.
    scheduler : str, optional
        Address of an existing Dask scheduler.
    workers : int, optional
        Worker processes of the local cluster (default: the machine's cores, up to 8).
    resume : bool
        Reopen the study's store and run only the cases that are not ok (taking over a
        stale lock left by a killed run).
    out : path, optional
        The store (default the study's ``output``).
    progress : Progress, optional
        ``progress(done, failed, total)`` after each case (:data:`railmc.studies.progress.Progress`), and
        ``progress(0, 0, total)`` once the cases are about to be submitted.
    overwrite : bool
        Replace an existing store (not one that a live process writes).
    on_start : callable(dashboard_link), optional
        Called once the cluster is up, with its dashboard's address (or None).
    perturbation : float
        Relative perturbation of every measurement (see :func:`run_case`), recorded in the store.
    connect_timeout : float
        Seconds to wait for ``scheduler`` before giving up (ConnectionError naming it).
    until : float, optional
        Add tests in batches until every estimate's relative interval half-width is at most
        this (:func:`railmc.studies.convergence.estimates_converged` of
        :data:`~railmc.studies.convergence.DEFAULT_METRICS`, per cell, level and method):
        after the declared tests, each (cell, level) not yet converged gets up to its
        level's declared number of tests more (fewer where the extrapolated need is fewer),
        until it converges or reaches ``max_tests``.
    max_tests : int, optional
        With ``until``: the most tests of one (cell, level) (default :data:`MAX_TESTS`); the
        store is made with room for them.
    """
    path = Path(out) if out is not None else study.output_path
    check_workers(workers)
    max_tests = check_until(study, until, max_tests)
    if not (perturbation >= 0 and np.isfinite(perturbation)):
        raise ValueError(f"perturbation must be a finite number >= 0, got {perturbation!r}")
    _store.check_target(path, resume, overwrite)
    t0 = time.perf_counter()
    cases = _cases_to_resume(study, path, perturbation, max_tests) if resume else study.cases()
    cleans = cell_simulations(study)
    run = StudyRun(path, until=until)
    if resume and not cases and until is None:
        with _store.store_lock(path, take_over_stale=True) as stale:
            if stale is not None:
                run.notes.append(f"took over the stale lock of {stale.describe()}")
        return run
    t_cluster = time.perf_counter()
    with client_for(client, scheduler, workers, connect_timeout) as c:
        run.dashboard = getattr(c, "dashboard_link", None)
        if on_start is not None:
            on_start(run.dashboard)
        study_f, clean_f = scatter(c, study, cleans)
        with _store.store_lock(path, take_over_stale=resume or overwrite) as stale:
            if stale is not None:
                run.notes.append(f"took over the stale lock of {stale.describe()}")
            if not resume:
                _store.create_store(path, study, list(cleans.values()), overwrite=overwrite,
                                    perturbation=perturbation, max_tests=max_tests)
            if until is not None:
                _store.record_until(path, until)
            t_submit = time.perf_counter()
            run.startup_time = t_submit - t_cluster
            writer = _store.CaseWriter(path)
            total, done = len(cases), 0
            if progress is not None:
                progress(0, 0, total)
            while True:
                parts = map_parts(c, run_cell_case, (study_f, clean_f, perturbation), cases,
                                  key=f"railmc-case-{study.fingerprint()}-{done}")
                for k, result in parts:
                    case = cases[k]
                    if isinstance(result, BaseException):  # the worker itself failed (e.g. it died)
                        result = _failure(result)
                    if result["status"] != "ok":
                        run.failed[case] = result["error"]
                    writer.write_case(case, result)
                    run.ran.append(case)
                    done += 1
                    if progress is not None:
                        progress(done, len(run.failed), total)
                cases = [] if until is None or max_tests is None else more_tests(study, path, until, max_tests)
                if not cases:
                    break
                _store.add_cases(path, cases)
                total += len(cases)
                run.batches += 1
            run.compute_time = time.perf_counter() - t_submit
    run.wall_time = time.perf_counter() - t0
    return run


def run_serial(study: Study, clean: xr.Dataset | None = None) -> list[dict]:
    """Every case in this process, one after the other (the baseline of the scaling benchmark)."""
    if study.factored:
        cleans = cell_simulations(study)
        return [run_cell_case(study, cleans, 0.0, case) for case in study.cases()]
    clean = clean if clean is not None else clean_simulation(study)
    return [run_case_guarded(study, clean, 0.0, case) for case in study.cases()]


def convergence_summary(counts: dict[str, dict[str, int]]) -> str:
    """One line: how many cases of each method stopped short of convergence, or that none did.

    ``counts`` is :func:`railmc.studies.store.converged_counts` of a store.
    """
    short = {label: c for label, c in counts.items() if c["stopped_short"]}
    unknown = {label: c["unknown"] for label, c in counts.items() if c["unknown"]}
    if short:
        text = "solver stopped short of convergence (a stage at its iteration cap): " + ", ".join(
            f"{label} on {c['stopped_short']} of {sum(c.values())} case(s)" for label, c in short.items())
    else:
        text = "no solver stopped short of convergence"
    if unknown:
        text += "; not recorded for " + ", ".join(f"{label} on {n} case(s)" for label, n in unknown.items())
    return text


def describe(run: StudyRun, study: Study) -> str:
    """A short text summary of a finished run, with the SSD per level (per cell of a factored study)."""
    ds = _store.open_results(run.path)
    lines = [f"railmc run {study.name}: {len(run.ran)} case(s) in {run.wall_time:.1f} s -> {run.path}"]
    for index, values, _ in study.cells():
        cell = _store.cell_view(ds, index)
        indent = "  "
        if values:
            lines.append("  cell " + ", ".join(f"{k} = {coordinate_value(k, v)}" for k, v in values.items()))
            indent = "    "
        lines.extend(indent + line for line in _describe_levels(cell))
    lines.append("  " + convergence_summary(_store.converged_counts(ds)))
    if run.until is not None:
        lines.append("  " + _until_summary(ds, run))
    if run.failed:
        lines.append(f"  {len(run.failed)} case(s) failed:")
        for case, msg in sorted(run.failed.items()):
            last = msg.splitlines()[-1] if msg else ""
            where = ", ".join(f"{d.name} {ds[d.name].values[k]}" for d, k in zip(study.factor_dims, case[:-2]))
            lines.append(f"    {where + ', ' if where else ''}uncertainty {ds['uncertainty'].values[case[-2]]:g} "
                         f"test {case[-1]}: {last}")
    return "\n".join(lines)


def _until_summary(ds: xr.Dataset, run: StudyRun) -> str:
    until = float(run.until or 0.0)
    tests, need = tests_still_needed(ds, until)
    met = need == 0
    text = (f"estimates within +-{100 * until:g} %: {int(met.sum())} of {met.size} (cell, level)s, after "
            f"{run.batches} added batch(es); tests per level {int(tests.min())}-{int(tests.max())}")
    capped = int((~met & (tests >= ds.sizes["test"])).sum())
    if capped:
        text += f"; {capped} stopped at the cap of {ds.sizes['test']} tests (--max-tests) short of the target"
    return text


def _describe_levels(ds: xr.Dataset) -> list[str]:
    lines = []
    ok = (ds["status"] == "ok").values
    labels = [str(m) for m in ds["method"].values]
    method_errors = _store.method_error_text(ds)
    for i, level in enumerate(ds["uncertainty"].values):
        n = int(ds["n_tests"].values[i])
        lines.append(f"uncertainty {100 * level:5.1f} %: {int(ok[i].sum())}/{n} ok")
        for m, label in enumerate(labels):
            ssd = ds["ssd_error"].values[m, i][ok[i]]
            rms = ds["rms_error"].values[m, i][ok[i]]
            ssd, rms = ssd[np.isfinite(ssd)], rms[np.isfinite(rms)]
            stat = (f"SSD mean {ssd.mean():.4g}, median {np.median(ssd):.4g} mm^2/m; RMS error mean {rms.mean():.3g}, "
                    f"median {np.median(rms):.3g} mm" if ssd.size else "no case ok")
            if method_errors is not None:
                errors = method_errors[m, i][ok[i]]
                failed = errors[errors != ""]
                if failed.size:
                    stat += f"; failed on {failed.size} case(s): {failed[0].splitlines()[-1]}"
            lines.append(f"  {label:<20s} {stat}")
    return lines
