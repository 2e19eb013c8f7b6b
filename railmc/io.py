"""Reading and writing railmc datasets: NetCDF (``.nc``) or Zarr (``.zarr``) by suffix."""
from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import xarray as xr

SUFFIXES = (".nc", ".zarr")
#: Zarr format written: version 2 has a stable specification for fixed-width strings.
ZARR_FORMAT = 2


def check_output_path(path) -> str:
    """The format of an output path by its suffix; refuses any other suffix."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise ValueError(f"output path must end in one of {SUFFIXES}, got {str(path)!r}")
    return suffix


def write_dataset(ds: xr.Dataset, path) -> Path:
    """Write ``ds`` to ``path`` atomically: a failed write leaves nothing at ``path``."""
    path = Path(path)
    suffix = check_output_path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", dir=path.parent))
    try:
        target = tmp / path.name
        if suffix == ".nc":
            ds.to_netcdf(target, engine="netcdf4")
        else:
            ds.to_zarr(target, mode="w", consolidated=False, zarr_format=ZARR_FORMAT)
        if path.exists():
            shutil.rmtree(path) if path.is_dir() else path.unlink()
        os.replace(target, path)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return path


def read_dataset(path) -> xr.Dataset:
    """Open a dataset written by :func:`write_dataset` (loaded into memory)."""
    path = Path(path)
    suffix = check_output_path(path)
    if not path.exists():
        raise FileNotFoundError(f"no such file: {str(path)!r}")
    if suffix == ".nc":
        with xr.open_dataset(path, engine="netcdf4") as ds:
            return ds.load()
    with xr.open_zarr(path, consolidated=False) as ds:
        return ds.load()
