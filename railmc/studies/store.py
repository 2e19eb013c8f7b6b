"""The results store of a study: one Zarr store, created up front, filled case by case.

Dims ``method`` (the study's methods, labelled, the primary first), ``uncertainty`` (the
uncertainty levels, relative std), ``test``, ``scan`` and ``property``. Each case owns the chunk
``(uncertainty, test)`` of every per-case variable (with every method of the case in it), written
once by the one writer (the process that runs the study), so nothing races and a killed run
loses only the cases in flight. ``status`` says which cases are ``ok``, ``failed``, ``pending`` or ``unused`` (a level
with fewer tests than the largest). The layout is declared in :data:`railmc.studies.schema.STUDY`;
``converged`` and ``convergence_note`` say, per method and case, whether a solver stage stopped
at its cap, and which.

While a process writes a store it holds the store's lock, ``<store>.lock`` beside it, a
small JSON file naming its host, process id and start time: a second writer is refused
while that process lives, and a lock whose process is gone (a killed run) is stale and
taken over by ``--resume``.
"""
from __future__ import annotations

import contextlib
import json
import os
import socket
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from ..errors import StoreError, StoreLockedError
from ..io import ZARR_FORMAT, atomic_output
from ..provenance import provenance
from .factors import coordinate_value
from .schema import (
    CASE_SCALARS,
    CASE_SERIES,
    CELL_FIXED,
    METHOD_SCALARS,
    METHOD_SERIES,
    STATUS,
    STATUS_DTYPE,
    STUDY,
    RecordWriter,
    StoreSchema,
    study_schema,
)

__all__ = ["STORE_VERSION", "STATUS", "METHOD_SCALARS", "METHOD_SERIES", "CASE_SCALARS", "CASE_SERIES", "LOCK_SUFFIX",
           "StoreLock", "lock_path", "read_lock", "check_unlocked", "store_lock", "create_store", "CaseWriter",
           "open_results", "check_target", "check_replaceable", "store_version", "check_store_version", "count_status",
           "method_record", "failed_method_record", "method_error_text", "recorded_channels", "solver_converged",
           "solver_note", "converged_counts", "READABLE_VERSIONS", "store_schema", "schema_of",
           "cell_view", "add_cases", "UNTIL_ATTR", "record_until"]

#: The store attribute holding the relative half-width a run was told to add tests until (``railmc run --until``).
UNTIL_ATTR = "until_half_width"

#: The study store's layout version (see :data:`railmc.studies.schema.STUDY`).
STORE_VERSION = STUDY.version
#: Suffix of a store's lock file, ``<store>.lock`` beside the store (zarr reads every file inside it).
LOCK_SUFFIX = ".lock"
#: Band of the posterior that ``coverage`` counts: +- this many standard deviations (95 %).
COVERAGE_Z = 1.96


def recorded_channels(ds: xr.Dataset) -> list[str]:
    """The recorded channels (:data:`railmc.model.vehicle.CHANNELS`) a simulation or measurement holds."""
    from ..model.vehicle import CHANNELS

    return [name for name in CHANNELS if name in ds.data_vars]


def solver_converged(result: xr.Dataset) -> bool:
    """Whether no solver stage of an inference stopped at its cap: :func:`railmc.infer`'s ``converged``."""
    return bool(np.asarray(result["converged"].values).all())


def solver_note(result: xr.Dataset) -> str:
    """Which solver stages of an inference stopped at their cap, in words ("" when none did): the result's
    ``convergence_note``."""
    return str(result.attrs["convergence_note"])


def failed_method_record(n_scans: int, properties=()) -> dict:
    """The record of a method that failed on a case whose primary method did not: NaN throughout."""
    out: dict[str, Any] = {name: np.nan for name in METHOD_SCALARS}
    out["estimated_property_value"] = np.full(len(properties), np.nan)
    for name in METHOD_SERIES:
        out[name] = np.full(n_scans, np.nan)
    out["convergence_note"] = ""
    return out


def method_record(result: xr.Dataset, properties=()) -> dict:
    """What the store keeps of one method's inference (:func:`railmc.infer`'s result).

    ``properties``: the study's drawn properties, the order of ``estimated_property_value``
    (NaN for those the method did not estimate).
    """
    out: dict[str, Any] = {}
    estimated = np.full(len(properties), np.nan)
    if "estimated_property" in result:
        found = dict(zip([str(p) for p in result["property"].values], result["estimated_property"].values))
        estimated = np.array([found.get(p, np.nan) for p in properties], dtype=float)
    out["estimated_property_value"] = estimated
    for name in METHOD_SCALARS:
        out[name] = float(result[name]) if name in result and result[name].ndim == 0 else np.nan
    out["inference_wall_time"] = float(result.attrs.get("wall_time", np.nan))
    out["converged"] = float(solver_converged(result))
    out["convergence_note"] = solver_note(result)
    if "phase_iterations" in result:
        out["iterations"] = float(result["phase_iterations"].sum())
        out["phases_capped"] = float((~result["phase_converged"]).sum())
    inferred = result["inferred_profile"].values
    out["inferred_profile"] = inferred
    std = result["inferred_profile_std"].values if "inferred_profile_std" in result else np.full(inferred.shape, np.nan)
    out["inferred_profile_std"] = std
    if "inferred_profile_std" in result and "actual_profile" in result:
        first, last = int(result.attrs["first_profile_scan"]), int(result.attrs["last_profile_scan"])
        error = (inferred - result["actual_profile"].values)[first:last + 1]
        out["coverage"] = float(np.mean(np.abs(error) <= COVERAGE_Z * std[first:last + 1]))
    return out


# -- the lock ---------------------------------------------------------------------------

@dataclass(frozen=True)
class StoreLock:
    """Who writes a store: host, process id, the process's start time and when the lock was taken."""

    host: str
    pid: int
    process_start: float  #: the process's creation time (s since 1970), which tells a reused pid apart
    taken_at: float  #: when the lock was taken (s since 1970)

    @classmethod
    def mine(cls) -> StoreLock:
        import psutil

        return cls(socket.gethostname(), os.getpid(), psutil.Process().create_time(), time.time())

    @property
    def live(self) -> bool:
        """Whether the holding process still runs (a lock of another host counts as live)."""
        import psutil

        if self.pid < 0:  # an unreadable lock: its writer died while writing it
            return False
        if self.host != socket.gethostname():
            return True
        try:
            return abs(psutil.Process(self.pid).create_time() - self.process_start) < 1.0
        except (psutil.NoSuchProcess, psutil.AccessDenied, ValueError):
            return False

    def describe(self) -> str:
        when = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(self.taken_at))
        return f"process {self.pid} on {self.host}, since {when}"


def lock_path(path) -> Path:
    """The lock file of a store: ``<store>.lock`` beside it."""
    path = Path(path)
    return path.with_name(path.name + LOCK_SUFFIX)


def read_lock(path) -> StoreLock | None:
    """The lock of a store, or None when no process holds it."""
    try:
        data = json.loads(lock_path(path).read_text(encoding="utf-8"))
        return StoreLock(str(data["host"]), int(data["pid"]), float(data["process_start"]), float(data["taken_at"]))
    except FileNotFoundError:
        return None
    except (OSError, ValueError, KeyError, TypeError):  # unreadable: its writer died while writing it
        return StoreLock("?", -1, 0.0, 0.0)


def check_unlocked(path) -> StoreLock | None:
    """Refuse a store that a live process writes; return its stale lock (or None)."""
    lock = read_lock(path)
    if lock is not None and lock.live:
        raise StoreLockedError(f"{path} is being written by {lock.describe()}: wait for that run to end "
                               f"(or stop it); if it is gone, remove {lock_path(path)}")
    return lock


def _write_lock(path: Path, lock: StoreLock, replace: bool) -> None:
    data = json.dumps({"host": lock.host, "pid": lock.pid, "process_start": lock.process_start,
                       "taken_at": lock.taken_at})
    target = lock_path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    if replace:
        tmp = target.with_name(f".{target.name}.{lock.pid}")
        tmp.write_text(data, encoding="utf-8")
        os.replace(tmp, target)
        return
    fd = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.write(data)


@contextlib.contextmanager
def store_lock(path, *, take_over_stale: bool = False):
    """Hold the lock of a store (existing or about to be made) while the block runs.

    A live lock of another process is refused (:class:`StoreLockedError`); a stale one is
    taken over when ``take_over_stale`` or when no store exists at ``path``, and refused
    otherwise. Yields the stale lock taken over, or None.
    """
    path = Path(path)
    stale = check_unlocked(path)
    if stale is not None and not (take_over_stale or not path.exists()):
        raise StoreLockedError(f"{path} holds a stale lock ({stale.describe()}, that process is gone): "
                               "continue the store with --resume")
    mine = StoreLock.mine()
    try:
        _write_lock(path, mine, replace=stale is not None)
    except FileExistsError:  # another process took it between the check and now
        check_unlocked(path)
        raise StoreLockedError(f"{path} was locked by another process just now") from None
    try:
        yield stale
    finally:
        with contextlib.suppress(OSError):
            if read_lock(path) == mine:
                lock_path(path).unlink()


def store_schema(study) -> StoreSchema:
    """The layout of a study's store (:func:`railmc.studies.schema.study_schema` of its factors and profile)."""
    return study_schema(tuple(d.name for d in study.factor_dims), study.profile.vary)


def schema_of(ds: xr.Dataset) -> StoreSchema:
    """The layout of an opened store, read from its attributes."""
    dims = tuple(name for name, _ in json.loads(ds.attrs.get("factor_dims", "[]")))
    return study_schema(dims, bool(int(ds.attrs.get("profile_vary", 0))))


def _template(study, cleans, perturbation: float = 0.0, max_tests: int | None = None) -> xr.Dataset:
    """The empty store of a study; ``cleans`` holds each cell's clean simulation, in :meth:`Study.cells`'s order."""
    schema = store_schema(study)
    cells = study.cells()
    clean = cleans[0]
    factor_dims = study.factor_dims
    fshape = tuple(d.size for d in factor_dims)
    fnames = tuple(d.name for d in factor_dims)
    levels = study.uncertainty_levels
    n_level, n_test = len(levels), max(study.n_tests) if max_tests is None else max_tests
    n_scan = max(c.sizes["scan"] for c in cleans)
    properties = list(study.properties)
    from ..inference.uncertainty import PROPERTY_OWNER, property_units

    nominal = [study.nominal(p) for p in properties]
    variants = study.variants
    sizes = {"method": len(variants), "uncertainty": n_level, "test": n_test, "scan": n_scan,
             "property": len(properties), **dict(zip(fnames, fshape))}

    def per_cell(get) -> np.ndarray:
        """A value of each cell's clean simulation over (*factor dims, ...), shorter rows padded."""
        first = np.asarray(get(clean))
        out = np.full(fshape + ((n_scan,) if first.ndim else ()), np.nan)
        for (index, _, _), c in zip(cells, cleans):
            value = np.asarray(get(c), dtype=float)
            if value.ndim:
                out[index + (slice(0, value.size),)] = value
            else:
                out[index] = value
        return out

    fixed = {"actual_profile": per_cell(lambda c: c["profile"].values),
             "clean_acceleration": per_cell(lambda c: c["bogie_acceleration"].values),
             "n_tests": np.broadcast_to(np.asarray(study.n_tests), fshape + (n_level,)).copy(),
             "first_profile_scan": per_cell(lambda c: c.attrs["first_profile_scan"]),
             "last_profile_scan": per_cell(lambda c: c.attrs["last_profile_scan"]),
             "profile_length": per_cell(lambda c: c.attrs["profile_length"]),
             "cell_scans": per_cell(lambda c: c.sizes["scan"])}
    data = {}
    for name, v in schema.variables.items():
        if v.kind == "fixed":
            data[name] = (v.dims, fixed[name], v.attrs())
        else:
            data[name] = schema.empty(name, sizes)
    status = np.full(fshape + (n_level, n_test), "unused", dtype=STATUS_DTYPE)
    for i, n in enumerate(study.n_tests):
        status[..., i, :n] = "pending"
    data["status"] = (data["status"][0], status, data["status"][2])
    scan_coords: dict[str, Any]
    if factor_dims:  # each cell its own grid (a speed factor changes it): coordinates over the factor dims too
        scan_coords = {
            "x": (fnames + ("scan",), per_cell(lambda c: c["x"].values),
                  {"units": "m", "long_name": "leading wheel position"}),
            "time": (fnames + ("scan",), per_cell(lambda c: c["time"].values), {"units": "s", "long_name": "time"})}
    else:
        scan_coords = {"x": ("scan", clean["x"].values, {"units": "m", "long_name": "leading wheel position"}),
                       "time": ("scan", clean["time"].values, {"units": "s", "long_name": "time"})}
    coords = {
        "method": ("method", [v.label for v in variants], {"long_name": "method (label of the study's method entry)"}),
        "method_name": ("method", [v.method for v in variants], {"long_name": "railmc.infer method"}),
        "uncertainty": ("uncertainty", np.asarray(levels, dtype=float),
                        {"units": "1", "long_name": "uncertainty level (relative std)"}),
        "test": ("test", np.arange(n_test), {"long_name": "test number"}),
        "scan": ("scan", np.arange(n_scan) if factor_dims else clean["scan"].values),
        **scan_coords,
        "property": ("property", properties),
        "nominal": ("property", np.asarray(nominal, dtype=float),
                    {"long_name": "nominal property value", "units": "per property: see the units coordinate"}),
        "owner": ("property", [PROPERTY_OWNER[p] for p in properties]),
        "units": ("property", property_units(properties), {"long_name": "unit of the property"}),
    }
    for d in factor_dims:
        for name, values in d.factors:
            coords[name] = (d.name, [coordinate_value(name, v) for v in values], {"long_name": f"factor {name}"})
    attrs = {
        "title": f"railmc study {study.name}",
        "railmc_store_version": STORE_VERSION,
        "study": json.dumps(study.resolved(), sort_keys=True),
        "study_name": study.name,
        "fingerprint": study.fingerprint(),
        "provenance": json.dumps(provenance(), sort_keys=True),
        "first_profile_scan": int(clean.attrs["first_profile_scan"]),
        "last_profile_scan": int(clean.attrs["last_profile_scan"]),
        "profile_length": float(clean.attrs["profile_length"]),
        "measurement_perturbation": float(perturbation),
        "methods": json.dumps({v.label: v.describe() for v in variants}, sort_keys=True),
        "Conventions": "CF-1.10",
    }
    if factor_dims or study.profile.vary:
        attrs["factor_dims"] = json.dumps([[d.name, [name for name, _ in d.factors]] for d in factor_dims])
        attrs["profile_vary"] = int(study.profile.vary)
    # the model that made the measurement (as a simulation's attrs), and both models by name (the first cell's)
    for key in ("vehicle", "track", "contact", "sim"):
        attrs[key] = clean.attrs[key]
    names = ("vehicle", "track", "contact", "sim")
    first = cells[0][2]
    attrs["truth_model"] = json.dumps({k: p.to_dict() for k, p in zip(names, first.truth_params)}, sort_keys=True)
    attrs["belief_model"] = json.dumps({k: p.to_dict() for k, p in zip(names, first.belief_params)}, sort_keys=True)
    ds = xr.Dataset(data, coords=coords, attrs=attrs)
    if not factor_dims:  # a plain store keeps the per-cell values as attributes only
        ds = ds.drop_vars([n for n in CELL_FIXED if n in ds])
    return ds


def create_store(path, study, clean, *, overwrite: bool = False, perturbation: float = 0.0,
                 max_tests: int | None = None) -> Path:
    """Create the store of a study, every case pending.

    ``clean``: the study's clean simulation, or, for a factored study, a list of each cell's
    (in :meth:`~railmc.studies.spec.Study.cells`'s order). ``max_tests``: room for that many
    tests of a level (a run until a half-width adds them; see :func:`add_cases`).

    The store is written beside ``path`` and moved into place whole, so a failure leaves
    nothing; an existing store is replaced only with ``overwrite``. The caller holds the
    store's lock (:func:`store_lock`) around this and the writes that follow.
    """
    path = Path(path)
    if path.exists():
        if not overwrite:
            raise StoreError(f"{path} exists: continue it with --resume, or replace it with --overwrite")
        check_replaceable(path)
    cleans = list(clean) if isinstance(clean, (list, tuple)) else [clean]
    template = _template(study, cleans, perturbation, max_tests)
    schema = store_schema(study)
    # the lazy variables carry their chunks; the others are given theirs
    encoding = schema.encoding(template.sizes,
                               [n for n in schema.record_names() if schema.variables[n].kind != "float"])
    with atomic_output(path, overwrite=overwrite) as target:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", category=UserWarning)
            template.to_zarr(target, compute=False, encoding=encoding, consolidated=False, zarr_format=ZARR_FORMAT)
    return path


class CaseWriter:
    """Writes cases into a study store's chunks, through a :class:`railmc.studies.schema.RecordWriter` of :data:`STUDY`.

    A case's record (:func:`railmc.studies.runner.run_case`) holds every variable of the
    store's layout by name; its status is written last, so a run killed in the middle of a
    case's write leaves that case pending, never "ok" with half its data.
    """

    def __init__(self, path):
        # a case is indexed by (level, test), not by RecordWriter's one index: it wraps a writer rather than being one
        self.schema = schema_of(_open_store(Path(path)))
        self.records = RecordWriter(path, self.schema)

    def write(self, level_index: int, test_index: int, result: dict) -> None:
        self.records.write((level_index, test_index), result)

    def write_case(self, index: tuple[int, ...], result: dict) -> None:
        """Write the case at ``index``: (level index, test index) after the cell's index along each factor dim."""
        self.records.write(tuple(index), result)


def add_cases(path, cases) -> None:
    """Make ``unused`` cases of a store ``pending`` (a run until a half-width adds them) and count them in ``n_tests``.

    The caller holds the store's lock. ``n_tests`` is written after the statuses, so a run
    killed between the two leaves pending cases that ``--resume`` runs.
    """
    import zarr

    group = zarr.open_group(str(path), mode="r+", zarr_format=ZARR_FORMAT)
    status, n_tests = group["status"], group["n_tests"]
    if not (isinstance(status, zarr.Array) and isinstance(n_tests, zarr.Array)):
        raise StoreError(f"{path} is not a railmc store: status and n_tests must be arrays")
    for case in cases:
        if str(status[tuple(case)]) != "unused":
            raise StoreError(f"{path}: case {tuple(case)} is {status[tuple(case)]!s}, not unused: it cannot be added")
        status[tuple(case)] = "pending"
    values = np.asarray(status[...]).astype(str)
    n_tests[...] = (values != "unused").sum(axis=-1)


def record_until(path, until: float) -> None:
    """Record in a store the relative half-width its run adds tests until (:data:`UNTIL_ATTR`).

    The report's convergence section reads it as its target. The caller holds the store's
    lock; a resumed run with another ``until`` records the new one.
    """
    import zarr

    group = zarr.open_group(str(path), mode="r+", zarr_format=ZARR_FORMAT)
    group.attrs[UNTIL_ATTR] = float(until)


def _method_first(da: xr.DataArray) -> xr.DataArray:
    """A per-method variable with dim ``method`` first (a factored store has the factor dims before it)."""
    return da.transpose("method", ...) if "method" in da.dims else da


def method_error_text(ds: xr.Dataset) -> np.ndarray | None:
    """The store's ``method_error`` as Python strings, shape (method, uncertainty, test) (after ``method``, a
    factored store's factor dims); None in a store without it."""
    if "method_error" not in ds:
        return None
    values = np.asarray(_method_first(ds["method_error"]).values)
    return np.array([str(v) for v in values.ravel()], dtype=object).reshape(values.shape)


def converged_counts(ds: xr.Dataset) -> dict[str, dict[str, int]]:
    """Per method (label, the primary first): of the cases it has a result on, how many ``converged``,
    ``stopped_short`` (a solver stage stopped at its cap) and ``unknown`` (not recorded).

    A method has a result on an ok case it did not fail on. ``ds`` is a study store's
    Dataset, with dim ``method`` or one method selected.
    """
    ok = np.asarray(ds["status"].values).astype(str) == "ok"
    labels = [str(m) for m in np.atleast_1d(ds["method"].values)]
    shape = (len(labels),) + ok.shape
    converged = (np.asarray(_method_first(ds["converged"]).values, dtype=float).reshape(shape) if "converged" in ds
                 else np.full(shape, np.nan))
    errors = method_error_text(ds)
    failed = (errors.reshape(shape) != "") if errors is not None else np.zeros(shape, dtype=bool)
    out = {}
    for m, label in enumerate(labels):
        has = ok & ~failed[m]
        values = converged[m][has]
        out[label] = {"converged": int((values == 1).sum()), "stopped_short": int((values == 0).sum()),
                      "unknown": int(np.isnan(values).sum())}
    return out


def count_status(path) -> dict[str, int]:
    """Cases of a store by status (``ok``, ``failed``, ``pending``; ``unused`` cells left out)."""
    status = np.asarray(open_results(path)["status"].values).astype(str)
    return {name: int((status == name).sum()) for name in STATUS if name != "unused"}


def store_version(ds: xr.Dataset, what: str) -> int:
    """The ``railmc_store_version`` of a Dataset; StoreError, naming it as ``what``, if it has none."""
    return STUDY.version_of(ds, what)


def check_store_version(ds: xr.Dataset, what: str) -> None:
    """Refuse, naming the Dataset as ``what``, anything but a railmc store of this version."""
    STUDY.check_version(ds, what)


def _open_store(path: Path) -> xr.Dataset:
    if not path.exists():
        raise StoreError(f"no such store: {str(path)!r}")
    try:
        return xr.open_zarr(path, consolidated=False, chunks=None)
    except Exception as exc:  # zarr raises several kinds for a non-store
        raise StoreError(f"{path} is not a railmc store ({type(exc).__name__}: {exc})") from None


def check_target(path, resume: bool, overwrite: bool, *, kind: str = "store", replaceable=None) -> None:
    """Refuse, before any work, a store path that would lose data or could not be resumed.

    ``kind`` names the store in the messages; ``replaceable(path)`` refuses an existing path
    that ``overwrite`` may not replace (default :func:`check_replaceable`).
    """
    path = Path(path)
    if path.suffix != ".zarr":
        raise ValueError(f"the {kind} must be a .zarr path, got {str(path)!r}")
    if path.exists() and not path.is_dir():
        raise StoreError(f"{path} is a file, not a {kind} (a .zarr directory)")
    above = next((p for p in path.parents if p.exists() or p.is_symlink()), None)
    if above is not None and not above.is_dir():
        raise StoreError(f"{path}: {above} is a file, not a directory")
    if resume and overwrite:
        raise ValueError("--resume and --overwrite together: --resume continues the store, --overwrite "
                         "replaces it; choose one")
    if resume and not path.exists():
        raise StoreError(f"no {kind} to resume at {path}: run without --resume to create it")
    stale = check_unlocked(path)
    if path.exists() and not resume:
        if not overwrite:
            extra = (f" (its lock from {stale.describe()} is stale: that process is gone)"
                     if stale is not None else "")
            raise StoreError(f"{path} exists{extra}: continue it with --resume, or replace it with --overwrite")
        (replaceable or check_replaceable)(path)


def check_replaceable(path) -> None:
    """Refuse to replace ``path`` unless it is a railmc store, of this version or an older one."""
    path = Path(path)
    store_version(_open_store(path), str(path))


#: Older study-store versions :func:`open_results` still reads, each with what brings it to this version's names.
READABLE_VERSIONS = {3: {"level": "uncertainty"}}


def open_results(path) -> xr.Dataset:
    """Open a study's store as an xarray Dataset (lazily: each variable read when first used).

    A store of an older version of :data:`READABLE_VERSIONS` is read with its names brought
    to this version's (version 3's dim ``level`` is ``uncertainty``), its
    ``railmc_store_version`` set to this one and ``read_from_store_version`` to its own; it
    can be reported, not continued.
    """
    path = Path(path)
    ds = _open_store(path)
    version = store_version(ds, str(path))
    if version in READABLE_VERSIONS:
        ds = ds.rename(READABLE_VERSIONS[version])
        ds.attrs.update(railmc_store_version=STORE_VERSION, read_from_store_version=version)
    check_store_version(ds, str(path))
    for _, factors in json.loads(ds.attrs.get("factor_dims", "[]")):
        for other in factors[1:]:  # a zip group's other factors: selectable by their own values too
            ds = ds.set_xindex(other)
    return ds


def cell_view(ds: xr.Dataset, index: tuple[int, ...] = ()) -> xr.Dataset:
    """One cell of a factored store as a store of a study without factors (its per-cell values as attributes).

    ``index``: the cell's position along each factor dim. A plain store is returned as it is.
    The scans past the cell's own (NaN padding of a shorter simulation) are dropped, so the
    reports of a plain study read a cell unchanged.
    """
    dims = [name for name, _ in json.loads(ds.attrs.get("factor_dims", "[]"))]
    if not dims:
        return ds
    if len(index) != len(dims):
        raise ValueError(f"a cell of this store has {len(dims)} indices (along {dims}), got {index!r}")
    cell = ds.isel(dict(zip(dims, index)))
    n_scan = int(cell["cell_scans"].values)
    cell = cell.isel(scan=slice(0, n_scan))
    attrs = dict(ds.attrs)
    for name in CELL_FIXED:
        value = float(cell[name].values)
        attrs[name] = value if name == "profile_length" else int(value)
    cell = cell.drop_vars([n for n in CELL_FIXED if n in cell])
    drop = [c for c in cell.coords if cell[c].ndim == 0 and c not in ("uncertainty", "test")]
    attrs["cell"] = json.dumps({c: cell[c].values.item() for c in drop})
    cell = cell.drop_vars(drop)
    attrs.pop("factor_dims", None)
    cell.attrs = attrs
    return cell
