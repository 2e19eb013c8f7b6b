"""Recordings: an accelerometer's file from a train in service, made railmc's input.

A recording holds time stamps at the logger's rate, a vertical acceleration channel and
the train's motion from an odometer or GNSS, the speed or the position, over any length.
:func:`read_recording` checks it, converts it to SI and resamples it onto a uniform grid
in position, as railmc's simulations are laid out; :func:`write_recording` writes one
from a simulation.

Formats (by suffix, or ``format=``): CSV ``.csv``, NetCDF ``.nc``, Parquet ``.parquet``.
The default CSV layout::

    # any comment lines (ignored)
    # units: time=s; acceleration=m s-2; speed=m/s
    time,acceleration,speed
    0.000,0.0132,41.67
    0.002,-0.0871,41.67
    ...

optional ``#`` comment lines, one of which may state the columns' units (``# units:`` then
``column=unit`` pairs separated by semicolons, before the header); one header row naming
the columns; then one numeric row per sample. The columns are ``time`` (s),
``acceleration`` (m s-2) and either ``speed`` (m/s) or ``position`` (m); other names are
given to :func:`read_recording`, and other columns are ignored. NetCDF files hold the
columns as 1-D variables of one dimension with a ``units`` attribute each; Parquet files
as columns whose field metadata ``units`` names the unit (or a file-level metadata key
``units`` holding ``column=unit; ...``).

Units (a call's ``*_units`` override the file's): time ``s``, ``ms``; acceleration ``m s-2``
(also ``m/s^2``, ``m/s2``, ``m s^-2``) or ``g`` (9.81 m s-2, :data:`railmc.params.GRAVITY`);
speed ``m/s`` (``m s-1``), ``km/h``; position ``m``, ``km``.

The position ``x`` of the result is the file's position column as it is, or the speed
integrated from 0 at the first row (of each piece, with ``split_at_gaps``: a gap leaves
the distance across it unknown). With a position column the speed is its time derivative
(``numpy.gradient``), and a stop is any row at which it, or the speed over a step next to
the row, is below ``min_speed``: an odometer whose counts are coarse against the logger's
step reads as stops; give its speed instead.
"""
from __future__ import annotations

import csv
import json
import math
import warnings
from pathlib import Path

import numpy as np
import xarray as xr

from .errors import DataFileError
from .io import atomic_output, read_utf8
from .params import GRAVITY

__all__ = ["RECORDING_FORMATS", "SUFFIX_FORMATS", "UNITS", "MIN_ROWS", "MIN_PIECE_LENGTH", "MAX_SPEED",
           "MAX_ACCELERATION", "GAP_FACTOR", "ANTI_ALIAS_FRACTION", "ANTI_ALIAS_ORDER", "COINCIDENT",
           "UNIFORM_STEPS", "read_recording", "write_recording", "resample_in_time"]

#: Formats of a recording file.
RECORDING_FORMATS = ("csv", "netcdf", "parquet")
#: The format of a recording by its file's suffix.
SUFFIX_FORMATS = {".csv": "csv", ".nc": "netcdf", ".parquet": "parquet"}
#: Accepted units of each quantity and their factor to SI (s, m s-2, m/s, m); the first is the SI one.
UNITS = {
    "time": {"s": 1.0, "ms": 1e-3},
    "acceleration": {"m s-2": 1.0, "m/s^2": 1.0, "m/s2": 1.0, "m s^-2": 1.0, "g": GRAVITY},
    "speed": {"m/s": 1.0, "m s-1": 1.0, "km/h": 1.0 / 3.6},
    "position": {"m": 1.0, "km": 1000.0},
}
#: Fewest data rows of a recording, and of a piece of one cut by ``split_at_gaps``.
MIN_ROWS = 16
#: Shortest piece (m) that ``split_at_gaps`` keeps.
MIN_PIECE_LENGTH = 2.0
#: Largest plausible speed (m/s, 540 km/h): above it the speed's units are almost surely wrong.
MAX_SPEED = 150.0
#: Default largest plausible |acceleration| (m s-2): 50 g.
MAX_ACCELERATION = 50 * GRAVITY
#: Default largest time step, as a multiple of the median step, before a step is a gap.
GAP_FACTOR = 1.5
#: Anti-alias cut-off as a fraction of the position grid's lowest Nyquist rate in time.
ANTI_ALIAS_FRACTION = 0.8
#: Order of the anti-alias Butterworth low-pass (applied forward and backward: twice this in effect).
ANTI_ALIAS_ORDER = 8
#: Relative tolerance (of the spacing) within which the position grid is taken to coincide with
#: the samples, which are then kept as they are (no filter, no interpolation).
COINCIDENT = 1e-9
#: Relative spread of the time steps (of the median step) above which samples are first
#: interpolated onto uniform time steps before the anti-alias filter.
UNIFORM_STEPS = 1e-6

_ROLES = ("time", "acceleration", "speed", "position")
_UNIT_HINT = {
    "csv": "a '# units: {name}=...' comment line before the header",
    "netcdf": "the variable's 'units' attribute",
    "parquet": "the field's 'units' metadata",
}


def _normal_unit(unit) -> str:
    return " ".join(str(unit).split())


def _allowed(role) -> str:
    return ", ".join(repr(u) for u in UNITS[role])


def _format_of(path: Path, format, error) -> str:
    if format is not None:
        if format not in RECORDING_FORMATS:
            raise error(f"{path}: unknown recording format {format!r}; the formats are {RECORDING_FORMATS}")
        return format
    suffix = path.suffix.lower()
    if suffix not in SUFFIX_FORMATS:
        raise error(f"{path}: cannot tell a recording's format from the suffix {suffix!r}: use one of "
                    f"{tuple(SUFFIX_FORMATS)} or name the format with format= (one of {RECORDING_FORMATS})")
    return SUFFIX_FORMATS[suffix]


def _parse_units_text(text: str, where: str, into: dict) -> None:
    """``col=unit; col=unit`` pairs into ``into`` (a column given twice with two units is refused)."""
    for pair in text.split(";"):
        if not pair.strip():
            continue
        name, sep, unit = pair.partition("=")
        name, unit = name.strip(), _normal_unit(unit)
        if not sep or not name or not unit:
            raise DataFileError(f"{where}: units must be 'column=unit' pairs separated by ';', got {pair.strip()!r}")
        if name in into and into[name] != unit:
            raise DataFileError(f"{where}: column {name!r} given two units, {into[name]!r} and {unit!r}")
        into[name] = unit


class _Table:
    """A recording file's columns as read: raw values by name, units stated in the file, row labels."""

    def __init__(self, path: Path, format: str, columns: dict, units: dict, lines=None, dims=None):
        self.path, self.format, self.columns, self.units = path, format, columns, units
        self.lines, self.dims = lines, dims  # CSV line of each data row; NetCDF dimension of each column

    def where(self, row: int) -> str:
        """The file and 0-based data row ``row`` as error messages name them (1-based; CSV: the line too)."""
        if self.lines is not None:
            return f"{self.path}:{self.lines[row]}: data row {row + 1}"
        return f"{self.path}: data row {row + 1}"

    def numbers(self, name: str) -> np.ndarray:
        """Column ``name`` as finite floats; the first value that is not is refused with its row."""
        raw = self.columns[name]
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


def _read_csv(path: Path) -> _Table:
    text = read_utf8(path, DataFileError)
    lines = text.splitlines()
    units: dict = {}
    names = None
    for index, line in enumerate(lines):
        stripped = line.strip()
        if not stripped:
            continue
        if stripped.startswith("#"):
            if _is_units_line(stripped):
                _parse_units_text(stripped[1:].strip()[len("units:"):], f"{path}:{index + 1}", units)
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
        return _Table(path, "csv", dict(zip(names, fast)), units, lines=np.asarray(numbers))
    rows = list(csv.reader(kept))
    for row, fields in enumerate(rows):
        if len(fields) != len(names):
            raise DataFileError(f"{path}:{numbers[row]}: data row {row + 1} has {len(fields)} field(s), the header "
                                f"(line {header_line}) names {len(names)}: {kept[row].strip()!r}")
    columns = {name: [fields[j] for fields in rows] for j, name in enumerate(names)}
    return _Table(path, "csv", columns, units, lines=np.asarray(numbers))


def _read_netcdf(path: Path) -> _Table:
    try:
        with xr.open_dataset(path, engine="netcdf4", decode_times=False, decode_timedelta=False) as ds:
            ds = ds.load()
    except Exception as exc:  # the engine raises many kinds for a bad file
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise DataFileError(f"{path} is not a readable NetCDF file ({type(exc).__name__}: {reason})") from None
    variables = {name: var for name, var in ds.variables.items() if var.ndim == 1}
    units = {name: _normal_unit(var.attrs["units"]) for name, var in variables.items() if "units" in var.attrs}
    return _Table(path, "netcdf", {name: var.values for name, var in variables.items()}, units,
                  dims={name: var.dims[0] for name, var in variables.items()})


def _read_parquet(path: Path) -> _Table:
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
            units[field.name] = _normal_unit(field.metadata[b"units"].decode("utf-8", "replace"))
    columns = {name: data.column(name).to_numpy() for name in data.column_names}
    return _Table(path, "parquet", columns, units)


_READERS = {"csv": _read_csv, "netcdf": _read_netcdf, "parquet": _read_parquet}


def _check_positive(name, value, allow_none=True):
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) or not (
            math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return float(value)


def _choose_motion(table: _Table, speed, position):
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


def _unit_factor(table: _Table, role: str, name: str, given) -> tuple[str, float]:
    if given is not None:
        unit, origin = _normal_unit(given), f"{role}_units="
    elif name in table.units:
        unit, origin = table.units[name], "the file"
    else:
        hint = _UNIT_HINT[table.format].format(name=name)
        raise DataFileError(f"{table.path}: no units for column {name!r} (the {role}): give {role}_units= (one of "
                            f"{_allowed(role)}) or state them in the file ({hint})")
    if unit not in UNITS[role]:
        raise DataFileError(f"{table.path}: column {name!r} (the {role}) has units {unit!r} (from {origin}); the "
                            f"{role} units allowed are {_allowed(role)}")
    return unit, UNITS[role][unit]


def _first(mask) -> int | None:
    found = np.flatnonzero(mask)
    return int(found[0]) if found.size else None


def resample_in_time(t, a, times, cutoff: float | None = None, step: float | None = None):
    """Samples ``a`` at times ``t`` (s) read at ``times`` by a cubic spline, first low-passed when ``cutoff`` is given.

    The low-pass is a Butterworth of order :data:`ANTI_ALIAS_ORDER` at ``cutoff`` Hz, run
    forward and backward (``scipy.signal.sosfiltfilt``), on the samples, or on a cubic
    spline of them at uniform steps when their steps vary by more than :data:`UNIFORM_STEPS`.
    ``step`` is the samples' typical step (s; default their median). Returns the values and
    the rate (Hz) of those uniform steps (None: the samples' own).
    """
    from scipy.interpolate import make_interp_spline
    from scipy.signal import butter, sosfiltfilt

    knots, values, uniform_rate = t, a, None
    if cutoff is not None:
        step = float(np.median(np.diff(t))) if step is None else float(step)
        rate = 1.0 / step
        if np.max(np.abs(np.diff(t) - step)) > UNIFORM_STEPS * step:
            m = int(math.ceil((t[-1] - t[0]) / step)) + 1
            knots = np.linspace(t[0], t[-1], m)
            values = make_interp_spline(t, a, k=3)(knots)
            rate = uniform_rate = (m - 1) / (t[-1] - t[0])
        sos = butter(ANTI_ALIAS_ORDER, cutoff, btype="low", fs=rate, output="sos")
        values = sosfiltfilt(sos, values, padlen=min(3 * (2 * len(sos) + 1), values.size - 1))
    return make_interp_spline(knots, values, k=3)(times), uniform_rate


def _resample(t, a, x, v, v_min, spacing, step):
    """One piece onto the position grid ``x[0] + k spacing``: (x, time, acceleration, speed, attrs)."""
    n_scans = int(np.floor((x[-1] - x[0]) / spacing + COINCIDENT)) + 1
    grid = x[0] + spacing * np.arange(n_scans)
    if n_scans == t.size and np.max(np.abs(grid - x)) <= COINCIDENT * spacing:
        note = "none: the grid coincides with the samples"
        return grid, t.copy(), a.copy(), v.copy(), {"anti_alias": note, "anti_alias_cutoff": 0.0,
                                                     "resampling": note}
    tau = np.interp(grid, x, t)
    cutoff = ANTI_ALIAS_FRACTION * v_min / (2 * spacing)
    logger_nyquist = 0.5 / step
    if cutoff >= logger_nyquist:
        acc, _ = resample_in_time(t, a, tau)
        anti_alias, applied = "none: upsampled", 0.0
    else:
        acc, rate = resample_in_time(t, a, tau, cutoff, step)
        uniform = ("" if rate is None else f"; the samples first interpolated (cubic spline) onto uniform time "
                   f"steps of {1e3 / rate:.6g} ms")
        anti_alias = (f"Butterworth low-pass of order {ANTI_ALIAS_ORDER}, zero-phase (scipy.signal.sosfiltfilt), "
                      f"cut-off {cutoff:.6g} Hz = {ANTI_ALIAS_FRACTION} x the grid's lowest Nyquist rate in time "
                      f"({cutoff / ANTI_ALIAS_FRACTION:.6g} Hz at {v_min:.6g} m/s){uniform}")
        applied = float(cutoff)
    return grid, tau, acc, np.interp(tau, t, v), {
        "anti_alias": anti_alias, "anti_alias_cutoff": applied,
        "resampling": "acceleration by cubic spline in time (scipy make_interp_spline, k=3) at the scan times "
                      "t(x_k), speed linear in time"}


def read_recording(path, *, time: str = "time", acceleration: str = "acceleration", speed: str | None = None,
                   position: str | None = None, time_units: str | None = None,
                   acceleration_units: str | None = None, speed_units: str | None = None,
                   position_units: str | None = None, spacing: float | None = None, split_at_gaps: bool = False,
                   max_gap: float | None = None, min_speed: float = 1.0, max_acceleration: float | None = None,
                   format: str | None = None):
    """A recording file as railmc's input: its acceleration on a uniform position grid.

    The file is checked row by row, converted to SI, its position taken from the position
    column or integrated from the speed (trapezoidal, from 0), and the acceleration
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
    spacing : float, optional
        The grid's spacing (m); default: the mean speed x the median time step.
    split_at_gaps : bool
        Cut the record at gaps and stops (dropping the stopped rows) and return a list of
        pieces instead of refusing them; pieces of fewer than :data:`MIN_ROWS` rows or
        :data:`MIN_PIECE_LENGTH` m are dropped with a warning.
    max_gap : float, optional
        Largest time step (s) that is not a gap; default :data:`GAP_FACTOR` x the median step.
    min_speed : float
        Slowest speed (m/s) that is not a stop (for a position column, its time derivative).
    max_acceleration : float, optional
        Largest plausible absolute acceleration (m s-2); default :data:`MAX_ACCELERATION` (50 g).
    format : {"csv", "netcdf", "parquet"}, optional
        The file's format; default: by its suffix.

    Returns
    -------
    xarray.Dataset, or a list of them with ``split_at_gaps``
        Over dim ``scan`` (coords ``scan``, ``x``, m, uniform, and ``time``, s, at each
        scan): ``bogie_acceleration`` (m s-2) and ``speed`` (m/s); over dim ``sample``
        the logger's own samples in SI units, ``sample_time`` (s), ``sample_acceleration``
        (m s-2) and ``sample_position`` (m, the frame of ``x``), which the inference reads
        in time (:func:`railmc.infer`). Attrs:
        ``recording_source`` (the file's name), ``recording_format``,
        ``recording_columns`` and ``recording_units`` (as read), ``motion`` ("speed" or
        "position"), ``scan_spacing`` (m), ``sample_rate`` (Hz, the logger's, from the
        median step), ``mean_speed`` (m/s), ``anti_alias`` (the filter and its cut-off, or
        "none: upsampled", or "none: the grid coincides with the samples"),
        ``anti_alias_cutoff`` (Hz, 0 for none), ``resampling``, ``max_gap`` (s),
        ``min_speed`` (m/s), ``start`` ("unknown": a recording begins anywhere, in
        motion), ``source_rows`` ("first-last" data rows, 1-based), ``railmc_version``;
        with ``split_at_gaps``, ``piece`` (0-based).

    Raises
    ------
    DataFileError
        A file that cannot be used; the message names the file, the data row (1-based)
        and for CSV the line: a missing column or unit, a value that is not a finite
        number, time not strictly increasing, a gap, a stop, a position that decreases, a
        speed below 0 or above :data:`MAX_SPEED`, an acceleration above
        ``max_acceleration``, fewer than :data:`MIN_ROWS` rows.
    """
    from . import __version__

    path = Path(path)
    fmt = _format_of(path, format, DataFileError)
    for name, value in (("time", time), ("acceleration", acceleration), ("speed", speed), ("position", position)):
        if value is not None and not (isinstance(value, str) and value):
            raise TypeError(f"{name}= must name a column (a non-empty string), got {value!r}")
    spacing = _check_positive("spacing", spacing)
    max_gap = _check_positive("max_gap", max_gap)
    min_speed = _check_positive("min_speed", min_speed, allow_none=False)
    max_acceleration = _check_positive("max_acceleration", max_acceleration)
    if max_acceleration is None:
        max_acceleration = MAX_ACCELERATION
    if not path.is_file():
        raise FileNotFoundError(f"no such file: {str(path)!r}")
    table = _READERS[fmt](path)

    motion, motion_name = _choose_motion(table, speed, position)
    other = "position" if motion == "speed" else "speed"
    if (speed_units if other == "speed" else position_units) is not None:
        raise ValueError(f"{other}_units= given, but the motion column is the {motion} {motion_name!r}")
    names = {"time": time, "acceleration": acceleration, motion: motion_name}
    for role, name in names.items():
        if name not in table.columns:
            raise DataFileError(f"{path}: no column {name!r} (the {role}, named by {role}=); the file's columns "
                                f"are {list(table.columns)}")
    if table.dims is not None and len({table.dims[n] for n in names.values()}) > 1:
        raise DataFileError(f"{path}: the columns {list(names.values())} lie along different dimensions "
                            f"{[table.dims[n] for n in names.values()]}: a recording's columns share one")
    given = {"time": time_units, "acceleration": acceleration_units, "speed": speed_units,
             "position": position_units}
    units = {role: _unit_factor(table, role, name, given[role]) for role, name in names.items()}
    values = {role: table.numbers(name) * units[role][1] for role, name in names.items()}
    t, a, m = values["time"], values["acceleration"], values[motion]
    n = t.size
    where = table.where
    if n < MIN_ROWS:
        raise DataFileError(f"{path}: {n} data row(s), fewer than the {MIN_ROWS} a recording needs")

    row = _first(np.diff(t) <= 0)
    if row is not None:
        raise DataFileError(f"{where(row + 1)}: time {t[row + 1]:.9g} s is not after the previous row's "
                            f"{t[row]:.9g} s: time must be strictly increasing (non-monotonic time)")
    steps = np.diff(t)
    step = float(np.median(steps))
    if motion == "speed":
        v = m
        row = _first(v < 0)
        if row is not None:
            raise DataFileError(f"{where(row)}: speed {v[row]:.6g} m/s is negative: a recording runs in the "
                                "direction of travel")
        low = v
    else:
        row = _first(np.diff(m) < 0)
        if row is not None:
            raise DataFileError(f"{where(row + 1)}: position {m[row + 1]:.9g} m is behind the previous row's "
                                f"{m[row]:.9g} m: the position must not decrease")
        v = np.gradient(m, t)
        segment = np.diff(m) / steps
        low = np.minimum(v, np.minimum(np.r_[segment, np.inf], np.r_[np.inf, segment]))
    row = _first(v > MAX_SPEED)
    if row is not None:
        what = "speed" if motion == "speed" else "speed (the position's time derivative)"
        raise DataFileError(f"{where(row)}: {what} {v[row]:.6g} m/s is above {MAX_SPEED:g} m/s "
                            f"({MAX_SPEED * 3.6:g} km/h): check the {motion}'s units (read as {units[motion][0]!r})")
    row = _first(np.abs(a) > max_acceleration)
    if row is not None:
        raise DataFileError(f"{where(row)}: acceleration {a[row]:.6g} m s-2 is beyond max_acceleration = "
                            f"{max_acceleration:.6g} m s-2 ({max_acceleration / GRAVITY:.4g} g) in magnitude: "
                            f"check its units (read as {units['acceleration'][0]!r}) or raise max_acceleration=")

    gap_limit = GAP_FACTOR * step if max_gap is None else max_gap
    gap_text = f"{GAP_FACTOR} x the median step {step:.6g} s" if max_gap is None else "given"
    gap = steps > gap_limit  # between rows i and i + 1
    stopped = low < min_speed
    if not split_at_gaps:
        first_gap, first_stop = _first(gap), _first(stopped)
        if first_gap is not None and (first_stop is None or first_gap + 1 <= first_stop):
            row = first_gap + 1
            raise DataFileError(f"{where(row)}: a gap of {steps[first_gap]:.6g} s since the previous row, more "
                                f"than max_gap = {gap_limit:.6g} s ({gap_text}): cut the record there with "
                                "split_at_gaps=True, or accept it with a larger max_gap=")
        if first_stop is not None:
            row = first_stop
            raise DataFileError(f"{where(row)}: speed {low[row]:.6g} m/s, below min_speed = {min_speed:g} m/s "
                                "(a stop): cut the record there with split_at_gaps=True, or lower min_speed=")
        spans = [(0, n - 1)]
    else:
        keep = ~stopped
        after_gap = np.r_[False, gap]
        starts = np.flatnonzero(keep & (np.r_[True, ~keep[:-1]] | after_gap))
        ends = np.flatnonzero(keep & (np.r_[~keep[1:], True] | np.r_[after_gap[1:], False]))
        spans = list(zip(starts.tolist(), ends.tolist()))

    pieces, dropped = [], []
    for first, last in spans:
        sl = slice(first, last + 1)
        tp, ap = t[sl], a[sl]
        if motion == "speed":
            from scipy.integrate import cumulative_trapezoid

            vp = v[sl]
            xp = cumulative_trapezoid(vp, tp, initial=0.0)
            v_min = float(vp.min())
        else:
            xp = m[sl]
            if xp.size > 1:  # the piece's own speeds: at its rows, and over its steps
                vp = np.gradient(xp, tp)
                v_min = float(min(vp.min(), (np.diff(xp) / np.diff(tp)).min()))
            else:
                vp, v_min = np.zeros(1), 0.0
        if split_at_gaps and (xp.size < MIN_ROWS or xp[-1] - xp[0] < MIN_PIECE_LENGTH):
            dropped.append((first, last, xp[-1] - xp[0]))
            continue
        pieces.append((first, last, tp, ap, xp, vp, v_min))
    if split_at_gaps and dropped:
        listed = ", ".join(f"{f + 1}-{l + 1} ({length:.3g} m)" for f, l, length in dropped)
        warnings.warn(f"{path}: dropped {len(dropped)} piece(s) shorter than {MIN_ROWS} rows or "
                      f"{MIN_PIECE_LENGTH:g} m between gaps and stops: data rows {listed}", stacklevel=2)
    if not pieces:
        raise DataFileError(f"{path}: no piece of at least {MIN_ROWS} rows and {MIN_PIECE_LENGTH:g} m between "
                            "its gaps and stops")
    distance = sum(p[4][-1] - p[4][0] for p in pieces)
    duration = sum(p[2][-1] - p[2][0] for p in pieces)
    if spacing is None:
        spacing = distance / duration * step

    out = []
    for index, (first, last, tp, ap, xp, vp, v_min) in enumerate(pieces):
        if xp[-1] - xp[0] < spacing:
            raise DataFileError(f"{path}: data rows {first + 1}-{last + 1} cover {xp[-1] - xp[0]:.6g} m, less than "
                                f"one spacing of {spacing:.6g} m: no two scans to resample onto")
        grid, tau, acc, speed_k, how = _resample(tp, ap, xp, vp, v_min, spacing, step)
        attrs = {
            "recording_source": path.name,
            "recording_format": fmt,
            "recording_columns": "; ".join(f"{role}={name}" for role, name in names.items()),
            "recording_units": "; ".join(f"{role}={unit}" for role, (unit, _) in units.items()),
            "motion": motion,
            "scan_spacing": float(spacing),
            "sample_rate": 1.0 / step,
            "mean_speed": float((xp[-1] - xp[0]) / (tp[-1] - tp[0])),
            **how,
            "max_gap": float(gap_limit),
            "min_speed": float(min_speed),
            "start": "unknown",
            "source_rows": f"{first + 1}-{last + 1}",
            "railmc_version": __version__,
        }
        if split_at_gaps:
            attrs["piece"] = index
        out.append(xr.Dataset(
            {
                "bogie_acceleration": ("scan", acc, {"units": "m s-2",
                                                     "long_name": "measured leading bogie acceleration"}),
                "speed": ("scan", speed_k, {"units": "m/s", "long_name": "train speed"}),
                # the logger's own samples (SI, as validated), which the inference reads in time
                "sample_time": ("sample", tp, {"units": "s", "long_name": "time of the logger's sample"}),
                "sample_acceleration": ("sample", ap, {"units": "m s-2", "long_name": "logged acceleration"}),
                "sample_position": ("sample", xp, {"units": "m", "long_name": "position at the logger's sample"}),
            },
            coords={
                "scan": ("scan", np.arange(grid.size)),
                "x": ("scan", grid, {"units": "m", "long_name": "position of the accelerometer (the leading wheel)"}),
                "time": ("scan", tau, {"units": "s", "long_name": "time"}),
            },
            attrs=attrs,
        ))
    return out if split_at_gaps else out[0]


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
    from . import __version__

    path = Path(path)
    fmt = _format_of(path, format, ValueError)
    if not isinstance(simulation, xr.Dataset):
        raise TypeError(f"simulation must be an xarray.Dataset (a railmc simulation), got {type(simulation).__name__}")
    if motion not in ("speed", "position"):
        raise ValueError(f"motion must be 'speed' or 'position', got {motion!r}")
    if channel not in simulation.data_vars or simulation[channel].dims != ("scan",):
        over_scan = [n for n, v in simulation.data_vars.items() if v.dims == ("scan",)]
        raise ValueError(f"channel {channel!r} is not a variable of the simulation over 'scan'; those are {over_scan}")
    unit = _normal_unit(acceleration_units)
    if unit not in UNITS["acceleration"]:
        raise ValueError(f"acceleration_units {acceleration_units!r} unknown; allowed: {_allowed('acceleration')}")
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
