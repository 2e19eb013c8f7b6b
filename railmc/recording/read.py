"""Reading a recording file: its formats and units, then :func:`read_recording`, railmc's input made of it.

See :mod:`railmc.recording` for the formats, the units and the position. The row checks
are :mod:`.checks`', the resampling onto the position grid :mod:`.resample`'s.
"""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import xarray as xr

from ..errors import DataFileError
from ..io import read_utf8
from ..params import GRAVITY, LoggerParams
from ..resources import check_memory
from .checks import MAX_ACCELERATION, MIN_SPEED, check_acceleration, check_length, check_rows, length_units
from .resample import resample_piece
from .smoothing import SPEED_SMOOTHING

__all__ = ["RECORDING_FORMATS", "SUFFIX_FORMATS", "UNITS", "TIME_SINCE_UNITS", "BOUNCE_CHANNEL", "channel_role",
           "COLUMN_ROLES", "normal_unit", "allowed_units", "parse_units",
           "format_of", "check_recording_path", "RecordingTable", "read_table", "check_reading_memory",
           "read_recording", "LOGGER_WHERE", "LOGGER_RATE_TOLERANCE", "logger_of"]

#: Where each format states the logger's settings (``field=value; ...`` of :class:`railmc.LoggerParams`).
LOGGER_WHERE = {"csv": "a '# logger: field=value; ...' comment line before the header",
                "netcdf": "the global attribute 'logger'", "parquet": "the file metadata 'logger'"}
#: A logger's stated sample rate and the file's (from its median step) may differ by this fraction at most.
LOGGER_RATE_TOLERANCE = 0.01


def logger_of(logger) -> LoggerParams | None:
    """``logger=`` of :func:`read_recording` as a :class:`railmc.LoggerParams`: one, a mapping of its fields, a TOML
    file's path (``.toml``), or ``"field=value; ..."``; None for None."""
    if logger is None or isinstance(logger, LoggerParams):
        return logger
    if isinstance(logger, dict):
        return LoggerParams.from_dict(logger)
    if isinstance(logger, Path) or (isinstance(logger, str) and logger.strip().lower().endswith(".toml")):
        return LoggerParams.from_toml(logger)
    if isinstance(logger, str):
        return LoggerParams.from_text(logger)
    raise TypeError(f"logger= must be a LoggerParams, a mapping of its fields, a .toml file or 'field=value; ...', "
                    f"got {type(logger).__name__}")


def _recording_logger(table, logger) -> tuple[LoggerParams | None, str | None]:
    """The recording's logger and where it came from: ``logger=`` if given (it replaces the file's), else the
    file's statement, else None."""
    given = logger_of(logger)
    if given is not None:
        return given, "logger="
    if table.logger is None:
        return None, None
    text, where = table.logger
    try:
        return LoggerParams.from_text(text), where
    except (TypeError, ValueError) as exc:
        raise DataFileError(f"{where}: {exc}") from None

#: Formats of a recording file.
RECORDING_FORMATS = ("csv", "netcdf", "parquet")
#: The format of a recording by its file's suffix.
SUFFIX_FORMATS = {".csv": "csv", ".nc": "netcdf", ".parquet": "parquet"}
#: Accepted units of each quantity and their factor to SI (s, m s-2, m/s, m); the first is the SI one.
UNITS = {
    "time": {"s": 1.0, "ms": 1e-3},
    "acceleration": {"m s-2": 1.0, "m/s^2": 1.0, "m/s2": 1.0, "m s^-2": 1.0, "g": GRAVITY},
    "angular_acceleration": {"rad s-2": 1.0, "rad/s^2": 1.0, "rad/s2": 1.0, "rad s^-2": 1.0},
    "angular_rate": {"rad/s": 1.0, "rad s-1": 1.0, "rad s^-1": 1.0},
    "speed": {"m/s": 1.0, "m s-1": 1.0, "km/h": 1.0 / 3.6},
    "position": {"m": 1.0, "km": 1000.0},
}
#: Time units of the form ``"<unit> since <date>"`` (CF conventions, as NetCDF files state them) and their factor
#: to s: such a column is read as the time from its first sample.
TIME_SINCE_UNITS = {"days": 86400.0, "day": 86400.0, "hours": 3600.0, "hour": 3600.0, "minutes": 60.0,
                    "minute": 60.0, "seconds": 1.0, "second": 1.0, "s": 1.0, "milliseconds": 1e-3,
                    "millisecond": 1e-3, "ms": 1e-3, "microseconds": 1e-6, "microsecond": 1e-6, "us": 1e-6,
                    "nanoseconds": 1e-9, "nanosecond": 1e-9, "ns": 1e-9}

#: The roles of a recording's columns, each with its ``<role>_units=`` keyword (the units of :data:`UNITS` but
#: the angular acceleration's and the angular rate's, which only a channel's column is in).
COLUMN_ROLES = ("time", "acceleration", "speed", "position")
#: The channel (:data:`railmc.model.vehicle.CHANNELS`) of a recording's acceleration column: the leading bogie's bounce.
BOUNCE_CHANNEL = "bogie_acceleration"
#: The units of each channel's SI unit (:data:`railmc.model.vehicle.CHANNELS`) as :data:`UNITS` names them.
_CHANNEL_ROLES = {"m s-2": "acceleration", "rad s-2": "angular_acceleration", "rad/s": "angular_rate"}


def channel_role(channel: str) -> str:
    """The quantity of :data:`UNITS` a channel is in: ``"acceleration"`` (m s-2), ``"angular_acceleration"``
    (rad s-2, a pitch acceleration) or ``"angular_rate"`` (rad/s, a gyro's pitch rate)."""
    from ..model.vehicle import CHANNELS  # here: railmc.model loads scipy, which reading does not need
    return _CHANNEL_ROLES[CHANNELS[channel][1]]


#: Memory (bytes) per byte of a CSV file while it is read: its text, its lines, the parser's copy and the columns
#: (measured: 9 for a file of 200 000 rows).
CSV_BYTES_PER_BYTE = 10
#: Memory (bytes) per byte of a Parquet file's columns, uncompressed, while it is read: pyarrow's and numpy's copies.
PARQUET_BYTES_PER_BYTE = 2
#: Memory (bytes) per scan of the grid while it is made: its position, time, acceleration and speed, the
#: spline's and the interpolation's temporaries.
GRID_BYTES_PER_SCAN = 12 * 8
_UNIT_HINT = {
    "csv": "a '# units: {name}=...' comment line before the header",
    "netcdf": "the variable's 'units' attribute",
    "parquet": "the field's 'units' metadata",
}


def normal_unit(unit) -> str:
    """A unit as the tables spell it: its words separated by one space."""
    return " ".join(str(unit).split())


def allowed_units(role) -> str:
    """The units of ``role`` accepted (:data:`UNITS`), for a message."""
    return ", ".join(repr(u) for u in UNITS[role])


def format_of(path: Path, format, error) -> str:
    """The format of a recording file: ``format``, or by its suffix; refused by raising ``error``."""
    if format is not None:
        if format not in RECORDING_FORMATS:
            raise error(f"{path}: unknown recording format {format!r}; the formats are {RECORDING_FORMATS}")
        return format
    suffix = path.suffix.lower()
    if suffix not in SUFFIX_FORMATS:
        raise error(f"{path}: cannot tell a recording's format from the suffix {suffix!r}: use one of "
                    f"{tuple(SUFFIX_FORMATS)} or name the format with format= (one of {RECORDING_FORMATS})")
    return SUFFIX_FORMATS[suffix]


def check_recording_path(path) -> Path:
    """``path`` as a Path if it names a file; a directory or a missing path is refused (DataFileError,
    FileNotFoundError)."""
    path = Path(path)
    if path.is_dir():
        raise DataFileError(f"{path} is a directory, not a recording file")
    if not path.is_file():
        raise FileNotFoundError(f"no such file: {str(path)!r}")
    return path


def _since(unit: str):
    """``(factor to s, date)`` of a unit ``"<unit> since <date>"`` (:data:`TIME_SINCE_UNITS`), or None."""
    word, sep, date = unit.partition(" since ")
    if not sep or word.strip().lower() not in TIME_SINCE_UNITS or not date.strip():
        return None
    return TIME_SINCE_UNITS[word.strip().lower()], date.strip()


def _parse_units_text(text: str, where: str, into: dict) -> None:
    """``col=unit; col=unit`` pairs into ``into`` (a column given twice with two units is refused)."""
    for pair in text.split(";"):
        if not pair.strip():
            continue
        name, sep, unit = pair.partition("=")
        name, unit = name.strip(), normal_unit(unit)
        if not sep or not name or not unit:
            raise DataFileError(f"{where}: units must be 'column=unit' pairs separated by ';', got {pair.strip()!r}")
        if name in into and into[name] != unit:
            raise DataFileError(f"{where}: column {name!r} given two units, {into[name]!r} and {unit!r}")
        into[name] = unit


def parse_units(text: str) -> dict:
    """``"column=unit; column=unit"`` as a mapping (``units=`` of :func:`read_recording`); ValueError if malformed."""
    out: dict = {}
    try:
        _parse_units_text(text, "units", out)
    except DataFileError as exc:
        raise ValueError(str(exc)) from None
    return out


class RecordingTable:
    """A recording file's columns as read: raw values by name, units stated in the file, row labels."""

    def __init__(self, path: Path, format: str, columns: dict, units: dict, lines=None, dims=None, logger=None):
        self.path, self.format, self.columns, self.units = path, format, columns, units
        self.lines, self.dims = lines, dims  # CSV line of each data row; NetCDF dimension of each column
        #: the logger's settings as the file states them (``field=value; ...``, :data:`LOGGER_WHERE`), or None
        self.logger = logger

    def where(self, row: int) -> str:
        """The file and 0-based data row ``row`` as error messages name them (1-based; CSV: the line too)."""
        if self.lines is not None:
            return f"{self.path}:{self.lines[row]}: data row {row + 1}"
        return f"{self.path}: data row {row + 1}"

    def numbers(self, name: str) -> np.ndarray:
        """Column ``name`` as finite floats; the first value that is not is refused with its row."""
        raw = self.columns[name]
        if self.is_timestamps(name):
            kind = "timestamps" if raw.dtype.kind == "M" else "durations"
            raise DataFileError(f"{self.path}: column {name!r} holds {kind} ({raw.dtype}), not numbers: only the "
                                "time may be one")
        if isinstance(raw, np.ndarray) and raw.dtype.kind in "iuf":
            values = raw.astype(float)
        else:
            try:
                values = np.array(raw, dtype=float)
            except (ValueError, TypeError):
                for row, item in enumerate(raw):
                    try:
                        float(item)
                    except (ValueError, TypeError):
                        raise DataFileError(f"{self.where(row)}: {name!r} is not a number: {item!r}") from None
                raise  # pragma: no cover - every item converted one by one
            if values.ndim != 1:
                raise DataFileError(f"{self.path}: column {name!r} is not one number per row")
        return self.finite(name, values)

    def is_timestamps(self, name: str) -> bool:
        """Whether column ``name`` holds datetimes or durations (numpy kinds ``M``, ``m``), not numbers."""
        raw = self.columns[name]
        return isinstance(raw, np.ndarray) and raw.dtype.kind in "Mm"

    def seconds(self, name: str, since=None) -> tuple[np.ndarray, str]:
        """Time column ``name`` in s, and the time of its first sample as read, from datetimes (the time from the
        first sample), durations (as they are) or numbers in a unit ``since`` = ``(factor to s, the unit)`` of the
        form ``"<unit> since <date>"`` (the time from the first sample)."""
        raw = self.columns[name]
        if isinstance(raw, np.ndarray) and raw.dtype.kind == "M":
            return self.finite(name, (raw - raw[0]) / np.timedelta64(1, "s")), str(raw[0])
        if isinstance(raw, np.ndarray) and raw.dtype.kind == "m":
            return self.finite(name, raw / np.timedelta64(1, "s")), str(raw[0])
        assert since is not None
        factor, unit = since
        if isinstance(raw, np.ndarray) and raw.dtype.kind in "iu":  # exact differences of large counts
            values = (raw.astype(np.int64) - np.int64(raw[0])).astype(float)
        else:
            values = self.numbers(name)
            values = values - values[0]
        return values * factor, f"{raw[0]} {unit}"

    def finite(self, name: str, values: np.ndarray) -> np.ndarray:
        """``values`` of column ``name``; the first that is not a finite number is refused with its row."""
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            row = int(bad[0])
            raise DataFileError(f"{self.where(row)}: {name!r} is {values[row]} ({bad.size} non-finite value(s) in "
                                "the column): every value must be a finite number")
        return values


def _is_units_line(stripped: str) -> bool:
    return stripped[1:].strip().lower().startswith("units:")


def _csv_numbers(kept: list, n_columns: int):
    """The data rows' columns as floats by pandas' C parser, or None unless every cell is a finite number.

    The fast path of a clean file: anything else (a ragged row, a cell that is not a
    number) is left to the row-by-row reading that names it.
    """
    import io

    import pandas as pd

    if not kept:
        return None
    # pandas 3 parses to the nearest double by default and deprecates the option that asked for it
    exact = {} if int(pd.__version__.split(".")[0]) >= 3 else {"float_precision": "round_trip"}
    try:
        frame = pd.read_csv(io.StringIO("\n".join(kept)), header=None, names=list(range(n_columns)), dtype=float,
                            na_filter=False, skip_blank_lines=False, engine="c", **exact)
    except (ValueError, pd.errors.ParserError):
        return None
    values = frame.to_numpy(dtype=float)
    if values.shape != (len(kept), n_columns) or not np.isfinite(values).all():
        return None
    return list(values.T.copy())


def _read_csv(path: Path) -> RecordingTable:
    text = read_utf8(path, DataFileError)
    lines = text.splitlines()
    units: dict = {}
    logger = None
    names = None
    for index, line in enumerate(lines):
        stripped = line.strip()
        if not stripped:
            continue
        if stripped.startswith("#"):
            if _is_units_line(stripped):
                _parse_units_text(stripped[1:].strip()[len("units:"):], f"{path}:{index + 1}", units)
            elif stripped[1:].strip().lower().startswith("logger:"):
                if logger is not None:
                    raise DataFileError(f"{path}:{index + 1}: a second '# logger:' line")
                logger = (stripped[1:].strip()[len("logger:"):].strip(), f"{path}:{index + 1}")
            continue
        names = [field.strip() for field in next(csv.reader([line]))]
        header_line = index + 1
        try:
            [float(field) for field in names]
        except ValueError:
            pass
        else:
            raise DataFileError(f"{path}:{header_line}: the first row must be a header naming the columns "
                                f"(e.g. time,acceleration,speed), got numbers: {stripped!r}")
        if len(set(names)) != len(names) or "" in names:
            raise DataFileError(f"{path}:{header_line}: the header must name every column once, got {names}")
        break
    if names is None:
        raise DataFileError(f"{path}: no header row naming the columns (e.g. time,acceleration,speed)")
    # the data rows: every later line but blank and comment lines
    numbers = [number for number, line in enumerate(lines[header_line:], start=header_line + 1)
               if line and not line.isspace() and line.lstrip()[0] != "#"]
    comments = [number for number, line in enumerate(lines[header_line:], start=header_line + 1)
                if line.lstrip()[:1] == "#" and _is_units_line(line.strip())]
    if comments:
        raise DataFileError(f"{path}:{comments[0]}: a '# units:' line must come before the header "
                            f"(line {header_line})")
    kept = [lines[number - 1] for number in numbers]
    fast = _csv_numbers(kept, len(names))
    if fast is not None:
        return RecordingTable(path, "csv", dict(zip(names, fast)), units, lines=np.asarray(numbers), logger=logger)
    rows = list(csv.reader(kept))
    for row, fields in enumerate(rows):
        if len(fields) != len(names):
            raise DataFileError(f"{path}:{numbers[row]}: data row {row + 1} has {len(fields)} field(s), the header "
                                f"(line {header_line}) names {len(names)}: {kept[row].strip()!r}")
    columns = {name: [fields[j] for fields in rows] for j, name in enumerate(names)}
    return RecordingTable(path, "csv", columns, units, lines=np.asarray(numbers), logger=logger)


def _read_netcdf(path: Path) -> RecordingTable:
    try:
        with xr.open_dataset(path, engine="netcdf4", decode_times=False, decode_timedelta=False) as ds:
            ds = ds.load()
    except Exception as exc:  # the engine raises many kinds for a bad file
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise DataFileError(f"{path} is not a readable NetCDF file ({type(exc).__name__}: {reason})") from None
    variables = {name: var for name, var in ds.variables.items() if var.ndim == 1}
    units = {name: normal_unit(var.attrs["units"]) for name, var in variables.items() if "units" in var.attrs}
    logger = ds.attrs.get("logger")
    return RecordingTable(path, "netcdf", {name: var.values for name, var in variables.items()}, units,
                          dims={name: var.dims[0] for name, var in variables.items()},
                          logger=None if logger is None else (str(logger), f"{path} (global attribute 'logger')"))


def _read_parquet(path: Path) -> RecordingTable:
    import pyarrow.parquet as pq

    try:
        data = pq.read_table(path)
    except Exception as exc:  # pyarrow raises several kinds for a bad file
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise DataFileError(f"{path} is not a readable Parquet file ({type(exc).__name__}: {reason})") from None
    units: dict = {}
    meta = data.schema.metadata or {}
    if b"units" in meta:
        _parse_units_text(meta[b"units"].decode("utf-8", "replace"), f"{path} (file metadata 'units')", units)
    for field in data.schema:
        if field.metadata and b"units" in field.metadata:
            units[field.name] = normal_unit(field.metadata[b"units"].decode("utf-8", "replace"))
    columns = {name: data.column(name).to_numpy() for name in data.column_names}
    logger = meta.get(b"logger")
    return RecordingTable(path, "parquet", columns, units, logger=None if logger is None else (
        logger.decode("utf-8", "replace"), f"{path} (file metadata 'logger')"))


_READERS = {"csv": _read_csv, "netcdf": _read_netcdf, "parquet": _read_parquet}


def read_table(path: Path, format: str) -> RecordingTable:
    """A recording file's columns as read, of one of :data:`RECORDING_FORMATS`, with the units it states.

    A CSV or Parquet file whose reading would need more memory than this machine has free is
    refused first (:data:`CSV_BYTES_PER_BYTE`, :data:`PARQUET_BYTES_PER_BYTE`; DataFileError).
    """
    check_reading_memory(path, format)
    return _READERS[format](path)


def check_reading_memory(path: Path, format: str) -> None:
    """Refuse (DataFileError) a file whose reading would need more memory than this machine has free."""
    if format == "csv":
        n_bytes, what = CSV_BYTES_PER_BYTE * path.stat().st_size, "its text"
    elif format == "parquet":
        import pyarrow.parquet as pq

        try:
            meta = pq.ParquetFile(path).metadata
        except Exception:  # not Parquet: refused by the reader, naming the file
            return
        n_bytes = PARQUET_BYTES_PER_BYTE * sum(meta.row_group(i).total_byte_size for i in range(meta.num_row_groups))
        what = "its columns"
    else:
        return
    try:
        check_memory(n_bytes, f"{path}: reading {what}")
    except ValueError as exc:
        raise DataFileError(f"{exc}: cut the file into parts and read each as a recording of its own") from None


def _check_positive(name, value, allow_none=True):
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) or not (
            math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return float(value)


def _choose_motion(table: RecordingTable, speed, position):
    if speed is not None and position is not None:
        raise ValueError("give one motion column, speed= or position=, not both")
    if speed is not None:
        return "speed", speed
    if position is not None:
        return "position", position
    have = [name for name in ("speed", "position") if name in table.columns]
    if len(have) == 2:
        raise DataFileError(f"{table.path}: has both a 'speed' and a 'position' column: choose one with "
                            "speed='speed' or position='position'")
    if not have:
        raise DataFileError(f"{table.path}: no motion column 'speed' or 'position': name one with speed= or "
                            f"position=; the file's columns are {list(table.columns)}")
    return have[0], have[0]


def _unit_factor(table: RecordingTable, role: str, name: str, given, given_by: str | None = None,
                 what: str | None = None) -> tuple[str, float]:
    """``(unit, factor to SI)`` of column ``name`` in units of ``role`` (:data:`UNITS`): ``given`` (by ``given_by``,
    default ``<role>_units=``), else the file's; ``what`` names the column's meaning (default the role)."""
    what = role if what is None else what
    given_by = f"{role}_units=" if given_by is None else given_by
    if given is not None:
        unit, origin = normal_unit(given), given_by
    elif name in table.units:
        unit, origin = table.units[name], "the file"
    else:
        hint = _UNIT_HINT[table.format].format(name=name)
        raise DataFileError(f"{table.path}: no units for column {name!r} (the {what}): give {given_by} (one of "
                            f"{allowed_units(role)}) or state them in the file ({hint})")
    if unit not in UNITS[role]:
        since = _since(unit) if role == "time" and given is None else None
        if since is not None:
            return unit, since[0]
        also = " (or, stated in the file, '<unit> since <date>')" if role == "time" else ""
        kind = role.replace("_", " ")
        raise DataFileError(f"{table.path}: column {name!r} (the {what}) has units {unit!r} (from {origin}); the "
                            f"{kind} units allowed are {allowed_units(role)}{also}")
    return unit, UNITS[role][unit]


def _time_seconds(table: RecordingTable, name: str, given) -> tuple[tuple[str, float], np.ndarray, str | None]:
    """The time column in s: ``((unit, factor), values, the first sample's time as read or None)``.

    Datetimes are read as the time from the first sample, durations as they are, both in the
    unit they carry (given units are refused); numbers in a unit ``"<unit> since <date>"``
    stated in the file as the time from the first sample; other numbers in their units.
    """
    if table.is_timestamps(name):
        kind = "timestamps" if table.columns[name].dtype.kind == "M" else "durations"
        if given is not None:
            raise DataFileError(f"{table.path}: column {name!r} (the time) holds {kind} "
                                f"({table.columns[name].dtype}), which carry their own unit: give no time units")
        values, first = table.seconds(name)
        unit = "s from the first timestamp" if kind == "timestamps" else "s (durations)"
        return (unit, 1.0), values, first
    unit, factor = _unit_factor(table, "time", name, given)
    if unit not in UNITS["time"]:  # "<unit> since <date>"
        values, first = table.seconds(name, (factor, unit))
        return (f"{unit.split(' since ')[0]} from the first sample", factor), values, first
    return (unit, factor), table.numbers(name) * factor, None



def _channel_columns(table: RecordingTable, acceleration: str, names: dict) -> dict:
    """The file's columns named as a channel (a key of :data:`railmc.model.vehicle.CHANNELS`) besides the
    acceleration column (the leading bogie's bounce), by channel, in the order of ``CHANNELS``."""
    from ..model.vehicle import CHANNELS
    out = {}
    for column in sorted(table.columns, key=lambda c: list(CHANNELS).index(c) if c in CHANNELS else -1):
        if column not in CHANNELS or column in names.values():
            continue
        if column == BOUNCE_CHANNEL:
            raise DataFileError(f"{table.path}: has both the column {acceleration!r} and {BOUNCE_CHANNEL!r}, both the "
                                f"leading bogie's bounce: name the one to read with acceleration=")
        out[column] = column
    if table.dims is not None:
        dims = {table.dims[n] for n in [*names.values(), *out.values()]}
        if len(dims) > 1:
            raise DataFileError(f"{table.path}: the columns {[*names.values(), *out.values()]} lie along different "
                                f"dimensions {sorted(dims)}: a recording's columns share one")
    return out


def _column_units(units, names: dict, channel_columns: dict, given: dict) -> dict:
    """The ``units=`` mapping (column -> unit) checked: it names columns the recording reads, and a column whose
    role's ``*_units=`` is given too only with the same unit."""
    if units is None:
        return {}
    if not isinstance(units, dict) or not all(isinstance(k, str) and isinstance(v, str) for k, v in units.items()):
        raise TypeError(f"units= must map column names to units (str to str), got {units!r}")
    read = [*names.values(), *channel_columns.values()]
    unknown = [c for c in units if c not in read]
    if unknown:
        raise ValueError(f"units= names column(s) {unknown} the recording does not read; it reads {read}")
    for role, name in names.items():
        if name in units and given[role] is not None and normal_unit(given[role]) != normal_unit(units[name]):
            raise ValueError(f"column {name!r} given two units, {role}_units={given[role]!r} and "
                             f"units={{{name!r}: {units[name]!r}}}")
    return {c: normal_unit(u) for c, u in units.items()}


def read_recording(path, *, time: str = "time", acceleration: str = "acceleration", speed: str | None = None,
                   position: str | None = None, time_units: str | None = None,
                   acceleration_units: str | None = None, speed_units: str | None = None,
                   position_units: str | None = None, spacing: float | None = None, split_at_gaps: bool = False,
                   max_gap: float | None = None, min_speed: float = MIN_SPEED, max_acceleration: float | None = None,
                   format: str | None = None, start_chainage: float | None = None,
                   speed_smoothing: float | None = None, units: dict | None = None, logger=None):
    """A recording file as railmc's input: its accelerations on a uniform position grid.

    The acceleration column is the leading bogie's bounce (``bogie_acceleration``); every
    column named as a channel of :data:`railmc.model.vehicle.CHANNELS` (e.g.
    ``axle_box_acceleration_1`` .. ``_4``, ``bogie_pitch_acceleration``, a gyro's
    ``bogie_pitch_rate``) is that channel, read, checked and resampled as the bounce is (a
    rate is not held to ``max_acceleration``); a column named as no channel is ignored (the
    result's ``recording_ignored_columns`` lists them).

    The file is checked row by row, converted to SI, its position taken from the position
    column or integrated from the speed (trapezoidal, from 0; a held speed, an odometer's
    steps, first made smooth, :mod:`railmc.recording.smoothing`), and the acceleration
    resampled onto ``x_k = x_0 + k spacing`` (``x_k <= x_end``) at the scan times
    ``t(x_k)`` (the position-time relation inverted linearly): first a zero-phase
    Butterworth low-pass in time (order :data:`ANTI_ALIAS_ORDER`, forward and backward) at
    :data:`ANTI_ALIAS_FRACTION` of the grid's lowest Nyquist rate in time, ``min speed /
    (2 spacing)`` with the record's (the piece's) lowest speed, skipped when that is at or
    above the logger's own Nyquist rate (upsampling); samples whose time steps are not
    uniform (:data:`UNIFORM_STEPS`) are first interpolated onto uniform ones for it. Then
    a cubic spline in time at the scan times; the speed linear in time. A grid that
    coincides with the samples (within :data:`COINCIDENT` of the spacing, e.g. at a
    constant speed with ``spacing`` = speed x step) keeps the samples as they are.

    Parameters
    ----------
    path : str or Path
        A ``.csv``, ``.nc`` or ``.parquet`` file (see the module's documentation).
    time, acceleration : str
        The names of the time and acceleration columns.
    speed, position : str, optional
        The name of the motion column, one of the two; default: the column ``speed`` if
        the file has one, else ``position``.
    time_units, acceleration_units, speed_units, position_units : str, optional
        The columns' units (:data:`UNITS`); default: those the file states.
    units : dict, optional
        Units by column name (a channel's above all, e.g. ``{"axle_box_acceleration_1": "g"}``):
        ``m s-2`` (and its spellings) or ``g`` for an acceleration, ``rad s-2`` (``rad/s^2``,
        ``rad/s2``, ``rad s^-2``) for a pitch acceleration, ``rad/s`` (``rad s-1``,
        ``rad s^-1``) for a pitch rate; they override the file's. A
        column the recording does not read is refused, and so is one given another unit by
        its ``*_units=`` keyword.
    spacing : float, optional
        The grid's spacing (m); default: the mean speed x the median time step.
    split_at_gaps : bool
        Cut the record at gaps and stops (dropping the stopped rows) and return a list of
        pieces instead of refusing them; pieces of fewer than :data:`MIN_ROWS` rows or
        :data:`MIN_PIECE_LENGTH` m are dropped with a warning.
    max_gap : float, optional
        Largest time step (s) that is not a gap; default :data:`GAP_FACTOR` x the median step.
    min_speed : float
        Slowest speed (m/s) that is not a stop (for a position column, its time derivative);
        default :data:`MIN_SPEED`.
    max_acceleration : float, optional
        Largest plausible absolute acceleration (m s-2); default :data:`MAX_ACCELERATION` (50 g).
    format : {"csv", "netcdf", "parquet"}, optional
        The file's format; default: by its suffix.
    start_chainage : float, optional
        The position (m) of the record's first data row on the line's chainage: ``x`` (and
        ``sample_position``) are then the file's positions shifted to put that row there, or
        the speed integrated from it; default: the positions as they are (the speed from 0).
    speed_smoothing : float, optional
        A speed column's smoothing length (s): the standard deviation in time of the Gaussian
        kernel that smooths a held speed (an odometer's value held between its updates) before
        the positions are integrated from it (:func:`railmc.recording.smoothing.smooth_speed`,
        which assumes the train's acceleration bounded by
        :data:`~railmc.recording.smoothing.TRAIN_ACCELERATION`); a speed that is not held
        (constant, or changing at nearly every row) is integrated as it is. 0 turns it off;
        default :data:`~railmc.recording.smoothing.SPEED_SMOOTHING` (0.5 s). Not for a
        position column.
    logger : LoggerParams, mapping, str or Path, optional
        The logger the channels passed through (:class:`railmc.LoggerParams`; a mapping of
        its fields, a ``.toml`` file of them, or ``"field=value; ..."``), which the
        inference's model then passes its channels through (:func:`railmc.infer`). It
        replaces the file's own statement (:data:`LOGGER_WHERE`); default: the file's, and
        none if it states none (the channels taken as the sensors gave them). A stated
        ``sample_rate`` off the file's by more than :data:`LOGGER_RATE_TOLERANCE` is refused.

    Returns
    -------
    xarray.Dataset, or a list of them with ``split_at_gaps``
        Over dim ``scan`` (coords ``scan``, ``x``, m, uniform, and ``time``, s, at each
        scan): ``bogie_acceleration`` (m s-2), every other channel the file holds (m s-2,
        rad s-2 or rad/s) and ``speed`` (m/s); over dim ``sample`` the logger's own samples in SI
        units, ``sample_time`` (s), ``sample_acceleration`` (the bounce, m s-2), each other
        channel's ``sample_<channel>`` (:func:`railmc.model.vehicle.sample_variable`) and
        ``sample_position`` (m, the frame of ``x``), which the inference reads in time
        (:func:`railmc.infer`). Attrs: ``recording_channels`` (the channels, the bounce
        first), ``recording_ignored_columns``,
        ``recording_source`` (the file's name), ``recording_format``,
        ``recording_columns`` and ``recording_units`` (as read), ``motion`` ("speed" or
        "position"), ``scan_spacing`` (m), ``sample_rate`` (Hz, the logger's, from the
        median step), ``mean_speed`` (m/s), ``anti_alias`` (the filter and its cut-off, or
        "none: upsampled", or "none: the grid coincides with the samples"),
        ``anti_alias_cutoff`` (Hz, 0 for none), ``resampling``, ``max_gap`` (s),
        ``min_speed`` (m/s), ``start`` ("unknown": a recording begins anywhere, in
        motion), ``source_rows`` ("first-last" data rows, 1-based), ``railmc_version``;
        with ``split_at_gaps``, ``piece`` (0-based) and ``position_origin``: ``"data row
        1"`` when the piece's positions are those of the record (its first row at 0, or at
        ``start_chainage``), else the data row after a gap in time at which a speed
        column's integral starts again (the distance across the gap being unknown); with
        ``start_chainage``, ``start_chainage`` (m); for a time column of timestamps or in
        units ``"<unit> since <date>"``, ``time_origin`` (its first sample as read); with a
        logger, ``logger`` (its fields as JSON) and ``logger_source`` (where it was stated). What the
        speed's smoothing did: ``speed_smoothing`` (in words, "none: ..." where nothing
        was smoothed), ``speed_smoothing_length`` (s, the length in force; 0 for a position
        column), ``speed_steps`` (the steps of a held speed detected in the piece) and
        ``speed_smoothing_shift_max`` and ``speed_smoothing_shift_rms`` (m): how far the
        positions moved from those of the speed as logged, at most and RMS over the rows
        (the speed over ``scan`` and ``sample_position`` are the smoothed ones).

    Raises
    ------
    DataFileError
        A file that cannot be used; the message names the file, the data row (1-based)
        and for CSV the line: a missing column or unit, a value that is not a finite
        number, time not strictly increasing, a gap, a stop, a position that decreases, a
        speed below 0 or above :data:`MAX_SPEED`, an acceleration above
        ``max_acceleration``, fewer than :data:`MIN_ROWS` rows; a directory; a record
        longer than :data:`MAX_LINE_LENGTH` (checked before the grid is allocated, as is
        the grid's memory against what this machine has free, :func:`railmc.resources.check_memory`).
    FileNotFoundError
        No such file.

    Notes
    -----
    A time column of datetimes (Parquet timestamps) is read as the time in s from its first
    sample, one of durations as the durations in s, and one whose units, stated in the file,
    are ``"<unit> since <date>"`` (NetCDF's CF convention; :data:`TIME_SINCE_UNITS`) as the
    time from its first sample; such a column takes no ``time_units``.
    """
    from .. import __version__

    path = Path(path)
    fmt = format_of(path, format, DataFileError)
    for name, value in (("time", time), ("acceleration", acceleration), ("speed", speed), ("position", position)):
        if value is not None and not (isinstance(value, str) and value):
            raise TypeError(f"{name}= must name a column (a non-empty string), got {value!r}")
    spacing = _check_positive("spacing", spacing)
    max_gap = _check_positive("max_gap", max_gap)
    min_speed = _check_positive("min_speed", min_speed, allow_none=False)
    max_acceleration = _check_positive("max_acceleration", max_acceleration)
    if max_acceleration is None:
        max_acceleration = MAX_ACCELERATION
    smoothing_given = speed_smoothing is not None
    smoothing = SPEED_SMOOTHING
    if speed_smoothing is not None:
        if isinstance(speed_smoothing, bool) or not isinstance(speed_smoothing, (int, float, np.integer, np.floating)) \
                or not (math.isfinite(speed_smoothing) and speed_smoothing >= 0):
            raise ValueError(f"speed_smoothing must be a finite number of seconds >= 0 (0: off), got "
                             f"{speed_smoothing!r}")
        smoothing = float(speed_smoothing)
    if start_chainage is not None and (isinstance(start_chainage, bool) or not isinstance(
            start_chainage, (int, float, np.integer, np.floating)) or not math.isfinite(start_chainage)):
        raise ValueError(f"start_chainage must be a finite number of metres, got {start_chainage!r}")
    path = check_recording_path(path)
    table = read_table(path, fmt)
    logger_params, logger_origin = _recording_logger(table, logger)

    motion, motion_name = _choose_motion(table, speed, position)
    other = "position" if motion == "speed" else "speed"
    if (speed_units if other == "speed" else position_units) is not None:
        raise ValueError(f"{other}_units= given, but the motion column is the {motion} {motion_name!r}")
    if motion == "position" and smoothing_given:
        raise ValueError(f"speed_smoothing= given, but the motion column is the position {motion_name!r}: it smooths "
                         "a speed column")
    names = {"time": time, "acceleration": acceleration, motion: motion_name}
    for role, name in names.items():
        if name not in table.columns:
            raise DataFileError(f"{path}: no column {name!r} (the {role}, named by {role}=); the file's columns "
                                f"are {list(table.columns)}")
    if table.dims is not None and len({table.dims[n] for n in names.values()}) > 1:
        raise DataFileError(f"{path}: the columns {list(names.values())} lie along different dimensions "
                            f"{[table.dims[n] for n in names.values()]}: a recording's columns share one")
    from ..model.vehicle import CHANNELS, sample_variable  # here: railmc.model loads scipy, which reading does not need

    given = {"time": time_units, "acceleration": acceleration_units, "speed": speed_units,
             "position": position_units}
    channel_columns = _channel_columns(table, acceleration, names)
    column_units = _column_units(units, names, channel_columns, given)
    for role, name in names.items():
        given[role] = column_units.get(name, given[role])
    time_unit, t, time_first = _time_seconds(table, time, given["time"])
    units = {"time": time_unit}  # from here the columns' (unit, factor to SI) by role; units= is consumed above
    units.update({role: _unit_factor(table, role, name, given[role]) for role, name in names.items() if role != "time"})
    a = table.numbers(acceleration) * units["acceleration"][1]
    m = table.numbers(motion_name) * units[motion][1]
    step, gap_limit, pieces = check_rows(t, a, m, motion=motion, units=units, where=table.where, path=path,
                                         max_gap=max_gap, min_speed=min_speed, max_acceleration=max_acceleration,
                                         split_at_gaps=split_at_gaps,
                                         speed_smoothing=smoothing if motion == "speed" else 0.0)
    # the other channels' columns, in SI, checked as the bounce is
    channels: dict[str, tuple[np.ndarray, str]] = {}
    for channel, column in channel_columns.items():
        role = channel_role(channel)
        unit, factor = _unit_factor(table, role, column, column_units.get(column), f"units={{{column!r}: ...}}",
                                    f"channel {channel}")
        values = table.numbers(column) * factor
        if role == "acceleration":
            check_acceleration(values, max_acceleration, unit, table.where, repr(column))
        channels[channel] = values, unit
    if start_chainage is not None:  # the record's first row at start_chainage
        shift = float(start_chainage) - (float(m[0]) if motion == "position" else 0.0)
        pieces = [p._replace(x=p.x + shift) for p in pieces]
    distance = sum(p.x[-1] - p.x[0] for p in pieces)
    duration = sum(p.t[-1] - p.t[0] for p in pieces)
    check_length(distance, duration, motion=motion, units=units, path=path)
    if logger_params is not None and logger_params.sample_rate is not None and not math.isclose(
            1.0 / step, logger_params.sample_rate, rel_tol=LOGGER_RATE_TOLERANCE):
        raise DataFileError(f"{path}: the logger's sample_rate {logger_params.sample_rate:g} Hz (from "
                            f"{logger_origin}) is not the file's {1.0 / step:.6g} Hz")
    if spacing is None:
        spacing = distance / duration * step
    n_scans = sum(math.floor((p.x[-1] - p.x[0]) / spacing) + 1 for p in pieces)
    try:
        check_memory(GRID_BYTES_PER_SCAN * n_scans, f"{path}: a grid of {n_scans:.4g} scans ({distance / 1e3:.6g} "
                                                    f"km at {spacing:.4g} m)")
    except ValueError as exc:
        raise DataFileError(f"{exc}: check the spacing and {length_units(motion, units)}") from None

    out = []
    for index, piece in enumerate(pieces):
        first, last, tp, ap, xp, vp, v_min, origin = piece[:8]
        if xp[-1] - xp[0] < spacing:
            raise DataFileError(f"{path}: data rows {first + 1}-{last + 1} cover {xp[-1] - xp[0]:.6g} m, less than "
                                f"one spacing of {spacing:.6g} m: no two scans to resample onto")
        grid, tau, acc, speed_k, how = resample_piece(tp, ap, xp, vp, v_min, spacing, step)
        others, other_samples = {}, {}
        for channel, (values, _) in channels.items():  # each channel resampled as the bounce is
            samples = values[first:last + 1]
            si, name = CHANNELS[channel][1], CHANNELS[channel][2]
            others[channel] = ("scan", resample_piece(tp, samples, xp, vp, v_min, spacing, step)[2],
                               {"units": si, "long_name": f"measured {name}"})
            other_samples[sample_variable(channel)] = ("sample", samples, {"units": si, "long_name": f"logged {name}"})
        attrs = {
            "recording_source": path.name,
            "recording_format": fmt,
            "recording_columns": "; ".join([f"{role}={name}" for role, name in names.items()]
                                           + [f"{c}={column}" for c, column in channel_columns.items()]),
            "recording_units": "; ".join([f"{role}={unit}" for role, (unit, _) in units.items()]
                                         + [f"{c}={unit}" for c, (_, unit) in channels.items()]),
            "recording_channels": " ".join([BOUNCE_CHANNEL, *channels]),
            "recording_ignored_columns": " ".join(c for c in table.columns if c not in names.values()
                                                  and c not in channel_columns.values()),
            "motion": motion,
            "scan_spacing": float(spacing),
            "sample_rate": 1.0 / step,
            "mean_speed": float((xp[-1] - xp[0]) / (tp[-1] - tp[0])),
            **how,
            "max_gap": float(gap_limit),
            "min_speed": float(min_speed),
            "speed_smoothing": piece.speed_note if motion == "speed" else "none: a position column is used as it is",
            "speed_smoothing_length": smoothing if motion == "speed" else 0.0,
            "speed_steps": piece.speed_steps,
            "speed_smoothing_shift_max": piece.shift_max,
            "speed_smoothing_shift_rms": piece.shift_rms,
            "start": "unknown",
            "source_rows": f"{first + 1}-{last + 1}",
            "railmc_version": __version__,
        }
        if split_at_gaps:
            attrs["piece"] = index
            attrs["position_origin"] = "data row 1" if origin == 0 else (
                f"data row {origin + 1}, after a gap of {t[origin] - t[origin - 1]:.6g} s in time, whose distance "
                "the speed does not give")
        if start_chainage is not None:
            attrs["start_chainage"] = float(start_chainage)
        if time_first is not None:
            attrs["time_origin"] = time_first
        if logger_params is not None:
            attrs["logger"] = json.dumps(logger_params.to_dict())
            attrs["logger_source"] = logger_origin
        out.append(xr.Dataset(
            {
                "bogie_acceleration": ("scan", acc, {"units": "m s-2",
                                                     "long_name": "measured leading bogie acceleration"}),
                **others,
                "speed": ("scan", speed_k, {"units": "m/s", "long_name": "train speed"}),
                # the logger's own samples (SI, as validated), which the inference reads in time
                "sample_time": ("sample", tp, {"units": "s", "long_name": "time of the logger's sample"}),
                "sample_acceleration": ("sample", ap, {"units": "m s-2", "long_name": "logged acceleration"}),
                "sample_position": ("sample", xp, {"units": "m", "long_name": "position at the logger's sample"}),
                **other_samples,
            },
            coords={
                "scan": ("scan", np.arange(grid.size)),
                "x": ("scan", grid, {"units": "m", "long_name": "position of the accelerometer (the leading wheel)"}),
                "time": ("scan", tau, {"units": "s", "long_name": "time"}),
            },
            attrs=attrs,
        ))
    return out if split_at_gaps else out[0]


