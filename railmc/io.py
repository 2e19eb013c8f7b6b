"""Files: railmc datasets (NetCDF ``.nc`` or Zarr ``.zarr`` by suffix), profile CSVs, atomic writes.

Every writer goes through :func:`atomic_output`: the data is written beside the target
first and moved into place only once complete, so a failure leaves nothing half-written,
and an existing path is replaced only when the caller says so.
"""
from __future__ import annotations

import contextlib
import csv
import math
import os
import shutil
import tempfile
from pathlib import Path
from typing import Final, Literal

import numpy as np
import xarray as xr

from .errors import DataFileError

__all__ = ["SUFFIXES", "ZARR_FORMAT", "check_output_path", "atomic_output", "write_dataset", "read_dataset",
           "read_utf8", "read_toml", "read_profile_csv", "read_reference", "REFERENCE_UNITS", "read_params",
           "params_toml"]

SUFFIXES = (".nc", ".zarr")
#: Zarr format written: version 2 has a stable specification for fixed-width strings.
ZARR_FORMAT: Final[Literal[2, 3]] = 2


def check_output_path(path, *, overwrite: bool = False, protect=(), flag: str = "--overwrite") -> str:
    """The format of an output path by its suffix, after checking it may be written.

    Refuses another suffix, an existing path unless ``overwrite`` (the message names
    ``flag``), and any path in ``protect`` (an input of the same job) whatever the flag.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise ValueError(f"output path must end in one of {SUFFIXES}, got {str(path)!r}")
    for other in protect:
        if other is not None and Path(other).resolve() == path.resolve():
            raise ValueError(f"output {str(path)!r} is this job's input: write the result elsewhere")
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path} exists: choose another output, or replace it with {flag}")
    return suffix


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    elif path.exists() or path.is_symlink():
        path.unlink()


@contextlib.contextmanager
def atomic_output(path, *, overwrite: bool = False, merge: bool = False):
    """Yield a temporary path to write ``path``'s content into; move it into place on success.

    The temporary path lies in a hidden directory beside ``path`` (same file system), is
    removed on any failure, and replaces ``path`` only at the end: an existing ``path`` is
    replaced when ``overwrite``, else refused (FileExistsError). With ``merge`` the
    temporary path is a directory whose entries are moved into an existing directory
    ``path`` (entries of the same name replaced), and an empty or missing ``path`` is
    replaced as a whole.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.exists() and not (overwrite or merge):
        raise FileExistsError(f"{path} exists")
    if merge and path.exists() and not path.is_dir():
        raise FileExistsError(f"{path} exists and is not a directory")
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", dir=path.parent))
    try:
        target = tmp / path.name
        if merge:
            target.mkdir()
        yield target
        mask = os.umask(0o022)
        os.umask(mask)
        if target.is_dir():
            os.chmod(target, 0o777 & ~mask)
        if merge and path.is_dir() and any(path.iterdir()):
            for item in sorted(target.iterdir()):
                dest = path / item.name
                if dest.is_dir() and not dest.is_symlink():
                    shutil.rmtree(dest)
                os.replace(item, dest)
        else:
            if path.exists() or path.is_symlink():
                old = tmp / ".replaced"
                os.replace(path, old)
            os.replace(target, path)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def write_dataset(ds: xr.Dataset, path, *, overwrite: bool = False) -> Path:
    """Write ``ds`` to ``path`` (.nc or .zarr) atomically; an existing path needs ``overwrite``."""
    path = Path(path)
    suffix = check_output_path(path, overwrite=overwrite, flag="overwrite=True")
    with atomic_output(path, overwrite=overwrite) as target:
        if suffix == ".nc":
            ds.to_netcdf(target, engine="netcdf4")
        else:
            ds.to_zarr(target, mode="w", consolidated=False, zarr_format=ZARR_FORMAT)
    return path


def read_dataset(path) -> xr.Dataset:
    """Open a dataset written by :func:`write_dataset` (loaded into memory).

    Raises FileNotFoundError for a missing path and :class:`DataFileError` for a file
    that is not a readable NetCDF or Zarr dataset (truncated, corrupt, another format).
    """
    path = Path(path)
    suffix = Path(path).suffix.lower()
    if suffix not in SUFFIXES:
        raise DataFileError(f"{path}: a railmc dataset ends in one of {SUFFIXES}")
    if not path.exists():
        raise FileNotFoundError(f"no such file: {str(path)!r}")
    kind = "NetCDF" if suffix == ".nc" else "Zarr"
    try:
        if suffix == ".nc":
            with xr.open_dataset(path, engine="netcdf4") as ds:
                return ds.load()
        with xr.open_zarr(path, consolidated=False) as ds:
            return ds.load()
    except Exception as exc:  # the engines raise many kinds for a bad file
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise DataFileError(f"{path} is not a readable {kind} dataset ({type(exc).__name__}: {reason})") from None


def read_utf8(path, error=DataFileError) -> str:
    """The text of a file, or ``error`` naming it and the first byte that is not UTF-8."""
    try:
        return Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not UTF-8 text (byte {exc.object[exc.start]:#04x} at offset {exc.start}); "
                    "save it as UTF-8") from None


def read_profile_csv(path) -> xr.DataArray:
    """A rail profile from a CSV file of two columns, x (m) and elevation (m).

    Lines starting with ``#`` are comments. One header line is accepted when it names the
    columns ``x`` and ``elevation`` (in that order, units in brackets allowed, e.g.
    ``x [m], elevation [m]``). Any other non-numeric line is refused with its line number.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no such file: {str(path)!r}")
    text = read_utf8(path, DataFileError)
    rows = []
    header_seen = False
    for number, fields in enumerate(csv.reader(text.splitlines()), start=1):
        if not fields or not "".join(fields).strip() or fields[0].lstrip().startswith("#"):
            continue
        if len(fields) != 2:
            raise DataFileError(f"{path}:{number}: expected two columns, x (m) and elevation (m); "
                                f"got {len(fields)}: {','.join(fields)!r}")
        try:
            rows.append((float(fields[0]), float(fields[1])))
        except ValueError:
            names = [f.split("[")[0].split("(")[0].strip().lower() for f in fields]
            if not rows and not header_seen and names == ["x", "elevation"]:
                header_seen = True
                continue
            raise DataFileError(f"{path}:{number}: not two numbers (x m, elevation m): {','.join(fields)!r}"
                                + ("" if rows or header_seen else "; a header line must name 'x' and 'elevation'")
                                ) from None
    if len(rows) < 2:
        raise DataFileError(f"{path}: needs at least two rows of x (m) and elevation (m), found {len(rows)}")
    data = np.asarray(rows)
    return xr.DataArray(data[:, 1], dims="x", coords={"x": data[:, 0]}, name="profile", attrs={"units": "m"})


#: Units of a reference section's columns (:func:`read_reference`) and their factor to m; the first is the default.
REFERENCE_UNITS = {"x": {"m": 1.0, "km": 1000.0}, "elevation": {"m": 1.0, "mm": 1e-3}}
#: A reference's elevation varying by more than this (m) about its median is refused (millimetres read as metres).
REFERENCE_MAX_ELEVATION = 1.0


def read_reference(path) -> tuple[np.ndarray, np.ndarray]:
    """A reference section's longitudinal level from a CSV file: ``(x m, elevation m)``.

    A header row names the columns; ``x`` (the reference's own chainage) and ``elevation``
    are read, any other is ignored. A ``# units: x=m; elevation=mm`` comment line before the
    header states their units (:data:`REFERENCE_UNITS`: x in m or km, the elevation in m or
    mm), as a recording's file states them (:func:`railmc.read_recording`); by default m.
    Other lines starting with ``#`` are comments. Refused (DataFileError, one line naming
    the file, the line and the field): a missing column, a unit not allowed, a value that is
    not a finite number, a row of the wrong length, x not increasing, fewer than 16 rows, an
    elevation varying by more than :data:`REFERENCE_MAX_ELEVATION` (millimetres read as metres).
    """
    path = Path(path)
    if path.is_dir():
        raise DataFileError(f"{path} is a directory, not a reference CSV file")
    if not path.is_file():
        raise FileNotFoundError(f"no such file: {str(path)!r}")
    units: dict[str, str] = {}
    names = None
    rows: list[list[float]] = []
    lines: list[int] = []
    for number, line in enumerate(read_utf8(path, DataFileError).splitlines(), start=1):
        stripped = line.strip()
        if not stripped:
            continue
        if stripped.startswith("#"):
            body = stripped[1:].strip()
            if body.lower().startswith("units:"):
                if names is not None:
                    raise DataFileError(f"{path}:{number}: a '# units:' line must come before the header")
                for pair in body[len("units:"):].split(";"):
                    if not pair.strip():
                        continue
                    name, sep, unit = pair.partition("=")
                    if not sep or not name.strip() or not unit.strip():
                        raise DataFileError(f"{path}:{number}: units must be 'column=unit' pairs separated by ';', "
                                            f"got {pair.strip()!r}")
                    units[name.strip()] = " ".join(unit.split())
            continue
        fields = [f.strip() for f in next(csv.reader([stripped]))]
        if names is None:
            names = fields
            missing = [n for n in ("x", "elevation") if n not in names]
            if missing:
                raise DataFileError(f"{path}:{number}: the header must name the columns x and elevation, got "
                                    f"{fields} (missing {missing})")
            continue
        if len(fields) != len(names):
            raise DataFileError(f"{path}:{number}: {len(fields)} field(s), the header names {len(names)}")
        values = []
        for name in ("x", "elevation"):
            text = fields[names.index(name)]
            try:
                value = float(text)
            except ValueError:
                value = math.nan
            if not math.isfinite(value):
                raise DataFileError(f"{path}:{number}: {name} is not a finite number: {text!r}")
            values.append(value)
        rows.append(values)
        lines.append(number)
    if names is None:
        raise DataFileError(f"{path}: no header row naming the columns x and elevation")
    factors = []
    for name in ("x", "elevation"):
        unit = units.get(name, next(iter(REFERENCE_UNITS[name])))
        if unit not in REFERENCE_UNITS[name]:
            raise DataFileError(f"{path}: column {name!r} has units {unit!r}; allowed: "
                                f"{', '.join(map(repr, REFERENCE_UNITS[name]))}")
        factors.append(REFERENCE_UNITS[name][unit])
    if len(rows) < 16:
        raise DataFileError(f"{path}: {len(rows)} data row(s) of x and elevation, at least 16 are needed")
    data = np.asarray(rows) * np.asarray(factors)
    step = np.diff(data[:, 0])
    if not np.all(step > 0):
        row = int(np.flatnonzero(step <= 0)[0]) + 1
        raise DataFileError(f"{path}:{lines[row]}: x must increase from row to row, got {data[row, 0]:.6g} m after "
                            f"{data[row - 1, 0]:.6g} m")
    e = data[:, 1]
    if np.max(np.abs(e - np.median(e))) > REFERENCE_MAX_ELEVATION:
        raise DataFileError(f"{path}: elevation varies by {np.ptp(e):.4g} m: a longitudinal level in mm? state "
                            "'# units: elevation=mm' before the header")
    return data[:, 0].copy(), e.copy()


def read_toml(path) -> dict:
    """A TOML file as a dict: a missing file refused (FileNotFoundError), bad UTF-8 or TOML as
    :class:`railmc.DataFileError`, each naming the file. Parameter sets and calibrations are read by it."""
    import sys

    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no such file: {str(path)!r}")
    try:
        return tomllib.loads(read_utf8(path, DataFileError))
    except tomllib.TOMLDecodeError as exc:
        raise DataFileError(f"{path}: not valid TOML: {exc}") from None


def read_params(path, cls):
    """A parameter set (:mod:`railmc.params`) from a TOML file: its fields, flat or in one table.

    The file holds the fields of ``cls`` at its top level (``kpw = 4.8e6``), or in a table
    named after the set (``[vehicle]``, ``[track]``, ``[contact]``, ``[simulation]``); fields it
    leaves out keep their defaults. Unknown fields and bad values are refused by name.
    """
    path = Path(path)
    data = read_toml(path)
    table = _params_table(cls)
    if set(data) == {table} and isinstance(data[table], dict):
        data = data[table]
    try:
        return cls.from_dict(data)
    except (TypeError, ValueError) as exc:
        raise DataFileError(f"{path}: {exc}") from None


def _params_table(cls) -> str:
    """The table a parameter set's TOML file may hold its fields in: ``[vehicle]``, ``[track]``, ..."""
    return cls.__name__.replace("Params", "").lower()


def _toml_number(value) -> str:
    """A number as TOML that reads back to the same float: the shortest digits, in exponent form when large or
    small (``4.8e6``, ``3.22e-5``)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    value = float(value)
    if value != 0 and not 1e-3 <= abs(value) < 1e5:
        digits = next(p for p in range(17) if float(f"{value:.{p}e}") == value)
        mantissa, exponent = f"{value:.{digits}e}".split("e")
        return f"{mantissa}e{int(exponent)}"
    return repr(value)


def _toml_value(value) -> str:
    import json

    from .params import SpeedProfile

    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string
    if isinstance(value, SpeedProfile):
        return (f"{{ over = {json.dumps(value.over)}, at = [{', '.join(map(_toml_number, value.at))}], "
                f"speed = [{', '.join(map(_toml_number, value.speed))}] }}")
    return _toml_number(value)


def params_toml(params) -> str:
    """A parameter set as a TOML file for :func:`read_params`: every field, with its unit and meaning.

    Parameters
    ----------
    params : VehicleParams, TrackParams, ContactParams or SimulationParams
        The set to write (:mod:`railmc.params`).

    Returns
    -------
    str
        The class's description as comments, then its table (``[vehicle]``, ``[track]``,
        ...) holding every field in its declared order as ``name = value``, each followed by
        a comment giving its meaning, unit and allowed range (from the field's metadata) and,
        when the value is not railmc's default, the default. Numbers are written so that
        they read back to the same floats; a field that is not set (None) is a comment. The
        text depends on ``params`` alone: :func:`read_params` of it gives ``params`` back.
    """
    import dataclasses
    import inspect

    from .params import parameter_range

    if not dataclasses.is_dataclass(params) or isinstance(params, type) or not hasattr(params, "field_names"):
        raise TypeError(f"params must be a parameter set of railmc.params (VehicleParams, ...), got "
                        f"{type(params).__name__}")
    cls = type(params)
    default = cls()
    rows = []
    for f in dataclasses.fields(cls):
        value = getattr(params, f.name)
        unit = f.metadata["unit"]
        comment = f"{f.metadata['doc']} ({'dimensionless' if unit == '-' else unit})"
        bounds = parameter_range(f.name, cls)
        if bounds:
            comment += f", {bounds}"
        if value != getattr(default, f.name):
            theirs = getattr(default, f.name)
            comment += f"; railmc's default {'not set' if theirs is None else _toml_value(theirs)}"
        rows.append((f"{f.name} = {_toml_value(value)}" if value is not None else f"# {f.name} not set", comment))
    width = max(len(assignment) for assignment, _ in rows) + 2
    doc = inspect.cleandoc(cls.__doc__ or cls.__name__)
    lines = [f"# {cls.__name__}: {doc.splitlines()[0]}"] + [f"# {line}".rstrip() for line in doc.splitlines()[1:]]
    table = _params_table(cls)
    lines += ["#", f"# Every field of {cls.__name__} (written by railmc.io.params_toml), as railmc.io.read_params "
              "reads them:", "# a field left out keeps railmc's default."]
    if table in ("vehicle", "track"):
        lines.append(f"# `railmc survey` and `railmc infer` of a recording take such a file as --{table} FILE.")
    lines.append(f"[{table}]")
    lines += [f"{assignment.ljust(width)}# {comment}" for assignment, comment in rows]
    return "\n".join(lines) + "\n"
