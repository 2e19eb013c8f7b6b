"""Reading a study's store for the analysis: the results Dataset, its cases, levels and provenance.

Every function takes the store as a path (opened with :func:`railmc.open_results`) or as
the xarray Dataset it opens to.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import xarray as xr

from ..errors import StoreError
from ..numerics import POSITION_TOLERANCE
from ..studies.store import check_store_version

#: Variables a railmc store must hold for the analysis.
REQUIRED = ("status", "error", "n_tests", "ssd_error", "inferred_profile", "actual_profile", "property_value")
#: Keys of a machine description (see :func:`railmc.provenance.machine_info`).
MACHINE_KEYS = ("cpu", "machine", "numba_target", "blas", "python")


def as_results(store, *, all_methods: bool = False) -> xr.Dataset:
    """The results Dataset of a store given as a path or as an already opened Dataset.

    A study runs one or more methods on every case (dim ``method``, the primary first); the
    analysis of the paper's kind describes the primary one, so unless ``all_methods`` the
    Dataset returned is that method's (``method`` a scalar coordinate).

    Raises :class:`railmc.store.StoreError` for anything that is not a railmc store of this
    version (a path that does not exist, a directory that is not a Zarr store, a Dataset
    without the railmc attributes and variables).
    """
    if isinstance(store, (str, Path)):
        from ..studies.store import open_results

        return _primary(open_results(store), all_methods)
    if not isinstance(store, xr.Dataset):
        raise StoreError(f"expected a railmc store (path or xarray.Dataset), got {type(store).__name__}")
    check_store_version(store, "the Dataset")
    # a store of a profile per case holds each case's ``profile`` in place of the one ``actual_profile``
    vary = bool(int(store.attrs.get("profile_vary", 0)))
    required = [("profile" if vary and name == "actual_profile" else name) for name in REQUIRED]
    missing = [name for name in required if name not in store.variables]
    if missing:
        raise StoreError(f"the Dataset is not a complete railmc store: missing {missing}")
    return _primary(store, all_methods)


def _primary(ds: xr.Dataset, all_methods: bool) -> xr.Dataset:
    return ds if all_methods or "method" not in ds.dims else ds.isel(method=0)


def method_labels(ds) -> list[str]:
    """The labels of a store's methods, the primary first."""
    ds = as_results(ds, all_methods=True)
    return [str(m) for m in np.atleast_1d(ds["method"].values)]


def study_info(ds) -> dict:
    """The resolved study stored in the ``study`` attribute (empty dict if unreadable)."""
    ds = as_results(ds)
    try:
        return json.loads(ds.attrs.get("study", "{}"))
    except (TypeError, ValueError):
        return {}


def store_provenance(ds) -> dict:
    """Where a store's results come from: ``versions``, ``git_commit``, ``machine`` and ``source``.

    Read from the JSON attribute ``provenance`` (see :func:`railmc.provenance.provenance`).
    A store made before railmc recorded it has only a ``versions`` attribute: then
    ``git_commit`` is None and ``machine`` empty. ``source`` names the attribute read
    (``"provenance"``, ``"versions"`` or ``"none"``); an unreadable attribute counts as absent.
    The BLAS libraries of ``machine["blas"]`` are sorted, so that the same machine reads the
    same whatever order a process loaded them in.
    """
    attrs = as_results(ds).attrs

    def parsed(name):
        try:
            value = json.loads(attrs[name])
        except (KeyError, TypeError, ValueError):
            return None
        return value if isinstance(value, dict) else None

    record = parsed("provenance")
    if record is not None:
        machine = record.get("machine") if isinstance(record.get("machine"), dict) else {}
        machine = {k: str(v) for k, v in machine.items()}
        if "blas" in machine:  # the BLAS libraries are listed in the order they were loaded: sort them
            machine["blas"] = "; ".join(sorted(machine["blas"].split("; ")))
        versions = record.get("versions") if isinstance(record.get("versions"), dict) else {}
        return {"versions": versions, "git_commit": record.get("git_commit"), "machine": machine,
                "source": "provenance"}
    versions = parsed("versions")
    if versions is not None:
        return {"versions": versions, "git_commit": None, "machine": {}, "source": "versions"}
    return {"versions": {}, "git_commit": None, "machine": {}, "source": "none"}


def status(ds) -> np.ndarray:
    """The case status (level x test) as an array of str."""
    return np.asarray(as_results(ds)["status"].values).astype(str)


def ok_mask(ds) -> np.ndarray:
    """Boolean (level x test): the cases with status ``"ok"``."""
    return status(ds) == "ok"


def levels(ds) -> np.ndarray:
    """The uncertainty levels (relative std) of the store."""
    return np.asarray(as_results(ds)["uncertainty"].values, dtype=float)


def level_label(level: float) -> str:
    """A level as the paper writes it: ``0.05 -> '5 %'``."""
    return f"{100 * float(level):g} %"


def level_index(ds, level: float) -> int:
    """Index of an uncertainty level in the store (matched to :data:`railmc.numerics.POSITION_TOLERANCE`).

    ValueError if absent.
    """
    values = levels(ds)
    hit = np.flatnonzero(np.isclose(values, float(level), rtol=0, atol=POSITION_TOLERANCE))
    if hit.size == 0:
        raise ValueError(f"uncertainty level {level!r} is not in the store; its levels are {values.tolist()}")
    return int(hit[0])


def ok_values(ds, variable: str = "ssd_error") -> list[np.ndarray]:
    """Per level, the finite values of a per-case scalar over the ok cases."""
    ds = as_results(ds)
    values = np.asarray(ds[variable].values, dtype=float)
    ok = ok_mask(ds)
    return [values[i][ok[i] & np.isfinite(values[i])] for i in range(values.shape[0])]


def scan_spacing(ds) -> float:
    """Mean distance (m) between scans of the store's ``x`` coordinate (NaN for fewer than two)."""
    x = np.asarray(as_results(ds)["x"].values, dtype=float)
    return float(np.mean(np.diff(x))) if x.size > 1 else float("nan")
