"""Writing a simulation's channel as a recording file, as a logger on the train would: :func:`write_recording`."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import xarray as xr

from ..io import atomic_output
from .read import UNITS, allowed_units, format_of, normal_unit

__all__ = ["write_recording"]


def _write_csv(target: Path, columns: dict, note: str) -> None:
    import pandas as pd

    units = "; ".join(f"{name}={unit}" for name, (_, unit) in columns.items())
    with open(target, "w", encoding="utf-8", newline="") as fh:
        fh.write(f"# railmc recording: {note}\n# units: {units}\n")
        pd.DataFrame({name: values for name, (values, _) in columns.items()}).to_csv(
            fh, index=False, lineterminator="\n")


def _write_netcdf(target: Path, columns: dict, note: str) -> None:
    ds = xr.Dataset({name: ("sample", values, {"units": unit}) for name, (values, unit) in columns.items()},
                    attrs={"title": "railmc recording", "source": note})
    ds.to_netcdf(target, engine="netcdf4")


def _write_parquet(target: Path, columns: dict, note: str) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    fields = [pa.field(name, pa.float64(), metadata={"units": unit}) for name, (_, unit) in columns.items()]
    units = "; ".join(f"{name}={unit}" for name, (_, unit) in columns.items())
    schema = pa.schema(fields, metadata={"units": units, "railmc": f"railmc recording: {note}"})
    table = pa.table([pa.array(values, type=pa.float64()) for values, _ in columns.values()], schema=schema)
    pq.write_table(table, target)


_WRITERS = {"csv": _write_csv, "netcdf": _write_netcdf, "parquet": _write_parquet}


def write_recording(simulation: xr.Dataset, path, *, motion: str = "speed", channel: str = "bogie_acceleration",
                    acceleration_units: str = "m s-2", overwrite: bool = False, format: str | None = None) -> Path:
    """Write a simulation's channel as a recording file, as a logger on the train would.

    Parameters
    ----------
    simulation : xarray.Dataset
        Output of :func:`railmc.simulate` (or of :func:`railmc.add_noise`).
    path : str or Path
        The file, ``.csv``, ``.nc`` or ``.parquet`` (or any name with ``format``).
    motion : {"speed", "position"}
        The motion column: the speed (m/s; the dataset's ``speed`` over ``scan`` if it has
        one, else the constant speed of its ``sim`` attribute) or the position (m; ``x``).
    channel : str
        The acceleration written (column ``acceleration``).
    acceleration_units : str
        The acceleration's units in the file (:data:`UNITS`), e.g. ``"g"``.
    overwrite : bool
        Replace an existing file.
    format : {"csv", "netcdf", "parquet"}, optional
        Default: by the suffix.

    Returns
    -------
    Path
        The file written, with columns ``time`` (s), ``acceleration`` and ``speed`` or
        ``position`` and their units (CSV: a ``# units:`` line; NetCDF: ``units``
        attributes; Parquet: field metadata ``units``). Written atomically.
    """
    from .. import __version__

    path = Path(path)
    fmt = format_of(path, format, ValueError)
    if not isinstance(simulation, xr.Dataset):
        raise TypeError(f"simulation must be an xarray.Dataset (a railmc simulation), got {type(simulation).__name__}")
    if motion not in ("speed", "position"):
        raise ValueError(f"motion must be 'speed' or 'position', got {motion!r}")
    if channel not in simulation.data_vars or simulation[channel].dims != ("scan",):
        over_scan = [n for n, v in simulation.data_vars.items() if v.dims == ("scan",)]
        raise ValueError(f"channel {channel!r} is not a variable of the simulation over 'scan'; those are {over_scan}")
    unit = normal_unit(acceleration_units)
    if unit not in UNITS["acceleration"]:
        raise ValueError(f"acceleration_units {acceleration_units!r} unknown; allowed: {allowed_units('acceleration')}")
    for coord in ("time", "x"):
        if coord not in simulation.coords or simulation[coord].dims != ("scan",):
            raise ValueError(f"simulation has no {coord!r} coordinate over 'scan': not a railmc simulation")
    columns = {"time": (np.asarray(simulation["time"].values, dtype=float), "s"),
               "acceleration": (np.asarray(simulation[channel].values, dtype=float) / UNITS["acceleration"][unit],
                                unit)}
    if motion == "position":
        columns["position"] = (np.asarray(simulation["x"].values, dtype=float), "m")
    elif "speed" in simulation.data_vars and simulation["speed"].dims == ("scan",):
        columns["speed"] = (np.asarray(simulation["speed"].values, dtype=float), "m/s")
    else:
        try:
            constant = float(json.loads(simulation.attrs["sim"])["speed"])
        except (KeyError, TypeError, ValueError):
            raise ValueError("simulation has neither a 'speed' variable over 'scan' nor a 'sim' attribute naming "
                             "its speed: write motion='position' instead") from None
        columns["speed"] = (np.full(simulation.sizes["scan"], constant), "m/s")
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path} exists: choose another path, or replace it with overwrite=True")
    note = f"written by railmc {__version__} from a simulation's {channel}"
    with atomic_output(path, overwrite=overwrite) as target:
        _WRITERS[fmt](target, columns, note)
    return path

