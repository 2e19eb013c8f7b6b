"""Writing a simulation's channels as a recording file, as a logger on the train would: :func:`write_recording`."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import xarray as xr

from ..io import atomic_output
from .read import BOUNCE_CHANNEL, UNITS, allowed_units, channel_role, format_of, normal_unit

__all__ = ["write_recording"]


def _write_csv(target: Path, columns: dict, note: str, logger: str | None) -> None:
    import pandas as pd

    units = "; ".join(f"{name}={unit}" for name, (_, unit) in columns.items())
    with open(target, "w", encoding="utf-8", newline="") as fh:
        fh.write(f"# railmc recording: {note}\n# units: {units}\n")
        if logger is not None:
            fh.write(f"# logger: {logger}\n")
        pd.DataFrame({name: values for name, (values, _) in columns.items()}).to_csv(
            fh, index=False, lineterminator="\n")


def _write_netcdf(target: Path, columns: dict, note: str, logger: str | None) -> None:
    attrs = {"title": "railmc recording", "source": note}
    if logger is not None:
        attrs["logger"] = logger
    ds = xr.Dataset({name: ("sample", values, {"units": unit}) for name, (values, unit) in columns.items()},
                    attrs=attrs)
    ds.to_netcdf(target, engine="netcdf4")


def _write_parquet(target: Path, columns: dict, note: str, logger: str | None) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    fields = [pa.field(name, pa.float64(), metadata={"units": unit}) for name, (_, unit) in columns.items()]
    units = "; ".join(f"{name}={unit}" for name, (_, unit) in columns.items())
    metadata = {"units": units, "railmc": f"railmc recording: {note}"}
    if logger is not None:
        metadata["logger"] = logger
    schema = pa.schema(fields, metadata=metadata)
    table = pa.table([pa.array(values, type=pa.float64()) for values, _ in columns.values()], schema=schema)
    pq.write_table(table, target)


def _logger_text(simulation: xr.Dataset, logger) -> str | None:
    """The logger's ``field=value; ...`` to state in the file: ``logger`` if given, else the simulation's, else None."""
    from ..params import LoggerParams

    if logger is None:
        if "logger" not in simulation.attrs:
            return None
        logger = LoggerParams.from_dict(json.loads(simulation.attrs["logger"]))
    if not isinstance(logger, LoggerParams):
        raise TypeError(f"logger must be a LoggerParams or None, got {type(logger).__name__}")
    return logger.to_text()


_WRITERS = {"csv": _write_csv, "netcdf": _write_netcdf, "parquet": _write_parquet}


def _channels_written(simulation: xr.Dataset, channel: str, channels, units) -> list[tuple[str, str]]:
    """The channels written besides ``channel`` (the acceleration column), each with its unit in the file."""
    from ..model.vehicle import CHANNELS  # here: railmc.model loads scipy, which writing does not need

    if channels is None:
        chosen: list = []
    elif isinstance(channels, str):
        if channels != "all":
            raise ValueError(f"channels must be 'all' or a list of channels of railmc.model.vehicle.CHANNELS, got "
                             f"{channels!r}")
        chosen = [c for c in CHANNELS if c in simulation.data_vars]
    else:
        chosen = list(channels)
        unknown = [c for c in chosen if c not in CHANNELS]
        if unknown:
            raise ValueError(f"unknown channel(s) {unknown} in channels=; the channels are {list(CHANNELS)}")
        missing = [c for c in chosen if c not in simulation.data_vars]
        if missing:
            raise ValueError(f"the simulation lacks the channel(s) {missing}; it has "
                             f"{[c for c in CHANNELS if c in simulation.data_vars]}")
        if len(set(chosen)) != len(chosen):
            raise ValueError(f"channels= names a channel twice: {chosen}")
    others = [c for c in chosen if c != channel]
    if BOUNCE_CHANNEL in others:
        raise ValueError(f"{BOUNCE_CHANNEL} is written as the column 'acceleration' alone: with channel={channel!r} "
                         f"in that column, leave it out of channels=")
    units = {} if units is None else dict(units)
    if not all(isinstance(k, str) and isinstance(v, str) for k, v in units.items()):
        raise TypeError(f"units= must map channels to units (str to str), got {units!r}")
    extra = [c for c in units if c not in others]
    if extra:
        raise ValueError(f"units= names channel(s) {extra} not written by name; those are {others} (the "
                         "acceleration column's unit is acceleration_units=)")
    out = []
    for c in others:
        role = channel_role(c)
        unit = normal_unit(units.get(c, CHANNELS[c][1]))
        if unit not in UNITS[role]:
            raise ValueError(f"units of {c} {unit!r} unknown; allowed: {allowed_units(role)}")
        out.append((c, unit))
    return out


def write_recording(simulation: xr.Dataset, path, *, motion: str = "speed", channel: str = "bogie_acceleration",
                    acceleration_units: str = "m s-2", overwrite: bool = False, format: str | None = None,
                    channels=None, units: dict | None = None, logger=None) -> Path:
    """Write a simulation's channels as a recording file, as a logger on the train would.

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
        The acceleration written in the column ``acceleration``, which :func:`railmc.read_recording`
        reads as the leading bogie's bounce (default ``bogie_acceleration``).
    acceleration_units : str
        The acceleration's units in the file (:data:`UNITS`), e.g. ``"g"``.
    channels : "all" or list of str, optional
        The channels written: ``channel`` in the column ``acceleration`` and every other one
        in a column of its own name (e.g. ``axle_box_acceleration_1``), which
        :func:`railmc.read_recording` reads as that channel; ``"all"``: every channel of
        :data:`railmc.model.vehicle.CHANNELS` the dataset has. Default: ``channel`` alone.
    units : dict, optional
        The units of the channels written by name (:data:`UNITS`: ``m s-2`` or ``g`` for an
        acceleration, ``rad s-2`` for a pitch acceleration, ``rad/s`` for a pitch rate);
        default their SI units.
    logger : LoggerParams, optional
        The logger stated in the file (:data:`railmc.recording.read.LOGGER_WHERE`), which
        :func:`railmc.read_recording` reads back; default the simulation's own (its
        ``logger`` attribute, :func:`railmc.log_channels`), else none. It states what the
        channels passed through: it does not filter them (:func:`railmc.log_channels` does).
    overwrite : bool
        Replace an existing file.
    format : {"csv", "netcdf", "parquet"}, optional
        Default: by the suffix.

    Returns
    -------
    Path
        The file written, with columns ``time`` (s), ``acceleration``, the other channels and
        ``speed`` or ``position`` and their units (CSV: a ``# units:`` line; NetCDF: ``units``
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
    written = _channels_written(simulation, channel, channels, units)
    unit = normal_unit(acceleration_units)
    if unit not in UNITS["acceleration"]:
        raise ValueError(f"acceleration_units {acceleration_units!r} unknown; allowed: {allowed_units('acceleration')}")
    for coord in ("time", "x"):
        if coord not in simulation.coords or simulation[coord].dims != ("scan",):
            raise ValueError(f"simulation has no {coord!r} coordinate over 'scan': not a railmc simulation")
    columns = {"time": (np.asarray(simulation["time"].values, dtype=float), "s"),
               "acceleration": (np.asarray(simulation[channel].values, dtype=float) / UNITS["acceleration"][unit],
                                unit)}
    for name, name_unit in written:
        columns[name] = (np.asarray(simulation[name].values, dtype=float) / UNITS[channel_role(name)][name_unit],
                         name_unit)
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
    note = f"written by railmc {__version__} from a simulation's {' '.join([channel] + [c for c, _ in written])}"
    stated = _logger_text(simulation, logger)
    with atomic_output(path, overwrite=overwrite) as target:
        _WRITERS[fmt](target, columns, note, stated)
    return path

