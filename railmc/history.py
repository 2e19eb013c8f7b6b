"""A history of surveyed passes: each pass's ``segments.csv`` rows, with its date, line and vehicle, in a database.

A train in service passes the same line again and again; a history keeps every pass's
segment table so that its grades can be compared over dates and vehicles (trends read it
instead of re-inferring every pass). :class:`History` writes and reads it through
SQLAlchemy Core: an embedded SQLite file by default (a path), any SQLAlchemy URL
(``postgresql://user@host/db``, ...) where a team shares one. A URL is passed to
:func:`sqlalchemy.create_engine` as it is; only SQLite is tested here.

Tables
    ``railmc_history_schema`` (one row: ``schema_version``, :data:`SCHEMA_VERSION`, and the
    railmc version that created the database), ``railmc_passes`` (one row per pass: the
    fields of :class:`PassInfo`, the railmc version and commit that appended it, when, and
    its segment columns in order) and ``railmc_segments`` (one row per segment: ``pass_id``,
    ``segment``, its 0-based row in the pass, the columns of :data:`SEGMENT_COLUMNS` and
    ``extra``). The ``railmc_`` prefix keeps them apart from a shared database's other tables.

Columns a later survey adds
    The columns ``segments.csv`` has at schema version 1 (:data:`SEGMENT_COLUMNS`) are typed,
    nullable columns: filters (chainage, class) run in the database, and a pass without the
    truth's columns leaves them NULL. Every other column (``P_alert``, ``D1_std_lo``,
    ``en13848_6_class``, ...) is kept in the one JSON column ``extra``, per segment, under its
    name: a survey that adds columns needs no ``ALTER TABLE`` (which a shared server may not
    allow, and which two writers of different railmc versions would race over), no migration
    and no new schema version, and every row stays one segment (a table of
    ``(segment, name, value)`` rows would lose the values' types and multiply the rows).
    JSON keeps numbers (a float exactly, as its shortest repr), text, booleans and null; a
    column found worth a filter of its own becomes a typed column at a later schema version.
    A pass records its columns in order, so that :meth:`History.segments` gives back each
    pass's table as it was appended (NaN where a pass lacks a column another pass has).

Passes
    A pass is named by its recording's checksum (SHA-256 of the file's bytes) and its line:
    the same recording appended twice to the same line is refused (:class:`DuplicatePassError`)
    unless replaced. Everything a pass appends is written in one transaction: a failure
    leaves the history as it was.
"""
from __future__ import annotations

import dataclasses
import datetime as dt
import hashlib
import json
import math
import numbers
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .errors import RailmcError

__all__ = ["SCHEMA_VERSION", "SEGMENT_COLUMNS", "PASS_COLUMNS", "EXPORT_SUFFIXES", "History", "PassInfo",
           "HistoryError", "DuplicatePassError", "file_sha256", "params_fingerprint", "recording_date",
           "parse_date", "database_url", "database_name"]

#: The version of the tables' layout; a database of a later version is refused, not misread.
SCHEMA_VERSION = 1
#: The typed segment columns (those of ``segments.csv`` at schema version 1) and their kind: ``float`` (positions in
#: m, lengths in mm, as ``segments.csv``), ``text`` or ``int``. Any other column is kept in ``extra`` (JSON).
SEGMENT_COLUMNS: dict[str, str] = {
    "segment_start": "float", "segment_end": "float",
    "D1_std": "float", "D2_std": "float", "D1_max": "float", "D2_max": "float", "limit_class": "text",
    "chord_max": "float", "profile_std": "float", "inferred_fraction": "float",
    "actual_D1_std": "float", "actual_D2_std": "float", "actual_D1_max": "float", "actual_D2_max": "float",
    "actual_chord_max": "float", "actual_limit_class": "text",
    "D1_std_error": "float", "D2_std_error": "float", "D1_max_error": "float", "D2_max_error": "float",
    "piece": "int",
}
#: The columns of :meth:`History.passes`, in order.
PASS_COLUMNS = ("pass_id", "line", "date", "vehicle_name", "vehicle_fingerprint", "mean_speed_kmh", "max_speed_kmh",
                "segments", "recording", "recording_sha256", "railmc_version", "git_commit", "appended_at",
                "vehicle", "track", "info", "provenance")
#: The pass fields that :meth:`History.segments` puts before each segment's columns.
SEGMENT_PASS_FIELDS = ("pass_id", "line", "date", "vehicle_name")
#: Suffixes :meth:`History.export` writes, and their formats.
EXPORT_SUFFIXES = {".csv": "CSV", ".parquet": "Parquet"}
#: The segment-table names a history keeps for itself.
RESERVED = ("pass_id", "segment", "extra", *SEGMENT_PASS_FIELDS)

_SCHEMA_TABLE, _PASSES_TABLE, _SEGMENTS_TABLE = "railmc_history_schema", "railmc_passes", "railmc_segments"
_DATE = re.compile(r"\d{4}-\d{2}-\d{2}")


class HistoryError(RailmcError):
    """A history database that cannot be used: none there, not railmc's, or of a later schema version."""


class DuplicatePassError(HistoryError):
    """A pass already in the history (the same recording's checksum on the same line); ``pass_id`` is its id."""

    def __init__(self, message: str, pass_id: int = 0) -> None:
        super().__init__(message)
        self.pass_id = pass_id

    def __reduce__(self):
        return type(self), (str(self), self.pass_id)


# -- a pass's description --------------------------------------------------------------------------------------

def file_sha256(path) -> str:
    """The SHA-256 of a file's bytes, as 64 hex digits."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def params_fingerprint(params) -> str | None:
    """16 hex digits of the SHA-256 of a parameter set's fields (a ``VehicleParams``, ``TrackParams`` or their
    ``to_dict()``), sorted by name: the same values give the same fingerprint whatever their order; None for None."""
    if params is None:
        return None
    fields = params.to_dict() if hasattr(params, "to_dict") else dict(params)
    return hashlib.sha256(json.dumps(fields, sort_keys=True).encode()).hexdigest()[:16]


def parse_date(value, what: str = "date") -> dt.date:
    """A date from ``YYYY-MM-DD`` text, a :class:`datetime.date` or datetime, or a pandas/numpy timestamp (its day).

    Raises ValueError naming ``what`` for anything else.
    """
    if isinstance(value, str):
        if not _DATE.fullmatch(value.strip()):
            raise ValueError(f"{what} must be a date YYYY-MM-DD, got {value!r}")
        try:
            return dt.date.fromisoformat(value.strip())
        except ValueError:
            raise ValueError(f"{what} must be a date YYYY-MM-DD, got {value!r}") from None
    if isinstance(value, (pd.Timestamp, np.datetime64)):
        value = pd.Timestamp(value)
        if pd.isna(value):
            raise ValueError(f"{what} must be a date YYYY-MM-DD, got {value!r}")
        return value.date()
    if isinstance(value, dt.datetime):
        return value.date()
    if isinstance(value, dt.date):
        return value
    raise ValueError(f"{what} must be a date YYYY-MM-DD, got {value!r}")


def recording_date(recording) -> dt.date | None:
    """The day a recording (or its first piece) starts, from its ``time_origin`` attribute, or None.

    ``railmc.read_recording`` sets ``time_origin`` for a time column of timestamps (the first
    one, ISO 8601) or in units ``"<unit> since <date>"`` (``"<first value> <unit> since
    <date>"``: the date plus the first value in that unit). A recording of plain seconds
    states no date.
    """
    from .recording import TIME_SINCE_UNITS

    if isinstance(recording, (list, tuple)):
        recording = recording[0] if recording else None
    origin = str(getattr(recording, "attrs", {}).get("time_origin", "")).strip()
    if not origin:
        return None
    try:
        return pd.Timestamp(origin).date()
    except (ValueError, TypeError):
        pass
    first, _, unit = origin.partition(" ")
    word, sep, since = unit.partition(" since ")
    factor = TIME_SINCE_UNITS.get(word.strip().lower())
    try:
        if not sep or factor is None:
            return None
        return (pd.Timestamp(since.strip()) + pd.Timedelta(seconds=float(first) * factor)).date()
    except (ValueError, TypeError, OverflowError):
        return None


def _speeds_kmh(recording) -> tuple[float | None, float | None]:
    pieces = list(recording) if isinstance(recording, (list, tuple)) else [recording]
    speed = [np.asarray(p["speed"].values, dtype=float) for p in pieces if "speed" in p]
    if not speed:
        return None, None
    values = np.concatenate(speed)
    values = values[np.isfinite(values)]
    if not values.size:
        return None, None
    return float(3.6 * values.mean()), float(3.6 * values.max())


@dataclasses.dataclass(frozen=True)
class PassInfo:
    """What a pass is, beside its segments: the line, the date, the recording and the vehicle.

    Parameters
    ----------
    line : str
        The line or route surveyed (its name as the team uses it); with the recording's
        checksum it names the pass.
    date : datetime.date or str
        The day of the pass (``YYYY-MM-DD``).
    recording_sha256 : str
        SHA-256 of the recording file's bytes (:func:`file_sha256`), 64 hex digits.
    recording : str, optional
        The recording's file name.
    vehicle_name : str, optional
        The vehicle's name (a fleet number, say).
    vehicle, track : VehicleParams, TrackParams or dict, optional
        The properties the inference believed; kept as their fields, the vehicle's also as
        its fingerprint (:func:`params_fingerprint`).
    mean_speed_kmh, max_speed_kmh : float, optional
        The pass's mean and top speed (km/h).
    info : dict, optional
        Anything else worth keeping with the pass (JSON-serialisable: the survey's options, say).
    railmc_version, git_commit : str, optional
        The railmc that made the segments; by default the one appending them
        (``railmc.__version__`` and :func:`railmc.provenance.git_commit`), with its
        provenance (:func:`railmc.provenance.provenance`).

    :meth:`from_recording` fills the recording's fields from its file and its dataset.
    """

    line: str
    date: dt.date
    recording_sha256: str
    recording: str | None = None
    vehicle_name: str | None = None
    vehicle: Any = None
    track: Any = None
    mean_speed_kmh: float | None = None
    max_speed_kmh: float | None = None
    info: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    railmc_version: str | None = None
    git_commit: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.line, str) or not self.line.strip():
            raise ValueError(f"line must be a non-empty name of the line or route, got {self.line!r}")
        object.__setattr__(self, "line", self.line.strip())
        object.__setattr__(self, "date", parse_date(self.date))
        if not (isinstance(self.recording_sha256, str) and re.fullmatch(r"[0-9a-f]{64}", self.recording_sha256)):
            raise ValueError(f"recording_sha256 must be 64 lowercase hex digits (file_sha256), "
                             f"got {self.recording_sha256!r}")
        if self.vehicle_name is not None and (not isinstance(self.vehicle_name, str) or not self.vehicle_name.strip()):
            raise ValueError(f"vehicle_name must be a non-empty name or None, got {self.vehicle_name!r}")
        for name in ("vehicle", "track"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, value.to_dict() if hasattr(value, "to_dict") else dict(value))
        for name in ("mean_speed_kmh", "max_speed_kmh"):
            value = getattr(self, name)
            if value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (math.isfinite(value)
                                                                                        and float(value) >= 0):
                raise ValueError(f"{name} must be a finite speed >= 0 (km/h) or None, got {value!r}")
            object.__setattr__(self, name, float(value))
        object.__setattr__(self, "info", dict(self.info))
        try:
            json.dumps(self.info, allow_nan=False)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"info must hold JSON values (numbers, text, lists, dicts): {exc}") from None

    @classmethod
    def from_recording(cls, path, recording=None, *, line: str, date=None, vehicle_name: str | None = None,
                       vehicle=None, track=None, info: Mapping[str, Any] | None = None,
                       recording_sha256: str | None = None) -> PassInfo:
        """The pass of a recording file: its checksum and name, its date and speeds from ``recording``.

        Parameters
        ----------
        path : path-like
            The recording file (its bytes' checksum names the pass).
        recording : xarray.Dataset or list of them, optional
            The file as :func:`railmc.read_recording` read it (its pieces with
            ``split_at_gaps``): the date (:func:`recording_date`) and the speeds (km/h) are
            taken from it.
        line, vehicle_name, vehicle, track, info
            As :class:`PassInfo`.
        date : date or str, optional
            The day of the pass; by default the recording's (:func:`recording_date`).
        recording_sha256 : str, optional
            The file's checksum when already known (:func:`file_sha256`), not read again.

        Raises
        ------
        ValueError
            No ``date`` given and the recording states none.
        """
        if date is None:
            date = recording_date(recording) if recording is not None else None
            if date is None:
                raise ValueError(f"{Path(path).name}: the recording states no date (its time is not in timestamps "
                                 "nor in units '<unit> since <date>'): give date='YYYY-MM-DD'")
        mean, top = _speeds_kmh(recording) if recording is not None else (None, None)
        checksum = recording_sha256 if recording_sha256 is not None else file_sha256(path)
        return cls(line=line, date=date, recording_sha256=checksum, recording=Path(path).name,
                   vehicle_name=vehicle_name, vehicle=vehicle, track=track, mean_speed_kmh=mean, max_speed_kmh=top,
                   info=dict(info or {}))


# -- the database ----------------------------------------------------------------------------------------------

def database_url(target) -> str:
    """The SQLAlchemy URL of a history: ``target`` itself when it is a URL (``dialect://...``), else an SQLite file
    at that path (made absolute)."""
    text = str(target)
    if re.match(r"^[A-Za-z][A-Za-z0-9+.\-]*://", text):
        return text
    return f"sqlite:///{Path(text).expanduser().resolve()}"


def database_name(target) -> str:
    """``target`` as messages name it: a URL with its password hidden (``***``), a path as given."""
    text = str(target)
    if database_url(text) != text:
        return text
    import sqlalchemy as sa

    try:
        return sa.engine.make_url(text).render_as_string(hide_password=True)
    except sa.exc.ArgumentError:
        return text


def _tables(sa):
    meta = sa.MetaData()
    schema = sa.Table(_SCHEMA_TABLE, meta,
                      sa.Column("schema_version", sa.Integer, nullable=False),
                      sa.Column("created_by", sa.String(64), nullable=False),
                      sa.Column("created_at", sa.DateTime, nullable=False))
    passes = sa.Table(_PASSES_TABLE, meta,
                      sa.Column("pass_id", sa.Integer, primary_key=True, autoincrement=True),
                      sa.Column("line", sa.String(200), nullable=False),
                      sa.Column("date", sa.Date, nullable=False),
                      sa.Column("vehicle_name", sa.String(200)),
                      sa.Column("vehicle_fingerprint", sa.String(16)),
                      sa.Column("mean_speed_kmh", sa.Float),
                      sa.Column("max_speed_kmh", sa.Float),
                      sa.Column("segments", sa.Integer, nullable=False),
                      sa.Column("recording", sa.String(500)),
                      sa.Column("recording_sha256", sa.String(64), nullable=False),
                      sa.Column("railmc_version", sa.String(64), nullable=False),
                      sa.Column("git_commit", sa.String(64)),
                      sa.Column("appended_at", sa.DateTime, nullable=False),
                      sa.Column("vehicle", sa.JSON),
                      sa.Column("track", sa.JSON),
                      sa.Column("info", sa.JSON, nullable=False),
                      sa.Column("provenance", sa.JSON, nullable=False),
                      sa.Column("columns", sa.JSON, nullable=False),
                      sa.UniqueConstraint("recording_sha256", "line", name="railmc_passes_recording_line"),
                      sqlite_autoincrement=True)  # a pass's id is never reused, not even by a replaced pass's
    kinds = {"float": sa.Float, "text": lambda: sa.String(64), "int": sa.Integer}
    segments = sa.Table(_SEGMENTS_TABLE, meta,
                        sa.Column("pass_id", sa.Integer, sa.ForeignKey(f"{_PASSES_TABLE}.pass_id"), primary_key=True),
                        sa.Column("segment", sa.Integer, primary_key=True),
                        *[sa.Column(name, kinds[kind]()) for name, kind in SEGMENT_COLUMNS.items()],
                        sa.Column("extra", sa.JSON, nullable=False))
    sa.Index("railmc_segments_chainage", segments.c.segment_start, segments.c.segment_end)
    sa.Index("railmc_passes_line_date", passes.c.line, passes.c.date)
    return meta, schema, passes, segments


def _json_value(value, column: str):
    """A segment's value as JSON keeps it: None for a missing one (NaN, None, NaT)."""
    if isinstance(value, np.generic):
        value = value.item()
    if value is None or (isinstance(value, float) and math.isnan(value)) or value is pd.NA or value is pd.NaT:
        return None
    if isinstance(value, bool):
        return value
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real):
        if not math.isfinite(value):
            raise ValueError(f"column {column!r} holds {value!r}, which the history's JSON cannot keep: give a finite "
                             "number or leave the value empty")
        return float(value)
    if isinstance(value, str):
        return value
    raise ValueError(f"column {column!r} holds a {type(value).__name__} ({value!r}): the history keeps numbers, text "
                     "and booleans")


def _typed_value(value, column: str, kind: str):
    value = _json_value(value, column)
    if value is None:
        return None
    if kind == "text":
        if not isinstance(value, str):
            raise ValueError(f"column {column!r} must hold text (a class name), got {value!r}")
        return value
    if isinstance(value, (bool, str)):
        raise ValueError(f"column {column!r} must hold numbers, got {value!r}")
    if kind == "int":
        if float(value) != int(value):
            raise ValueError(f"column {column!r} must hold whole numbers, got {value!r}")
        return int(value)
    return float(value)


def _segment_rows(segments: pd.DataFrame) -> tuple[list[str], list[dict]]:
    """The frame's columns and its rows as the segments table takes them (pass_id left out)."""
    if not isinstance(segments, pd.DataFrame):
        raise ValueError(f"segments must be a pandas DataFrame (segments.csv as pandas reads it), got "
                         f"{type(segments).__name__}")
    columns = list(segments.columns)
    bad = [c for c in columns if not isinstance(c, str) or not c]
    if bad:
        raise ValueError(f"segments' columns must be non-empty names, got {bad!r}")
    if len(set(columns)) != len(columns):
        raise ValueError(f"segments has a column twice: {sorted(c for c in set(columns) if columns.count(c) > 1)}")
    reserved = [c for c in columns if c in RESERVED]
    if reserved:
        raise ValueError(f"segments' column(s) {reserved} are names the history keeps for itself "
                         f"({', '.join(RESERVED)}): rename them")
    missing = [c for c in ("segment_start", "segment_end") if c not in columns]
    if missing:
        raise ValueError(f"segments has no {', '.join(map(repr, missing))}: give the segments.csv of a survey")
    if segments.empty:
        raise ValueError("segments has no row: a pass appends its segments")
    known = [c for c in columns if c in SEGMENT_COLUMNS]
    extra = [c for c in columns if c not in SEGMENT_COLUMNS]
    data = {c: segments[c].tolist() for c in columns}
    rows = []
    for k in range(len(segments)):
        row: dict[str, Any] = {c: _typed_value(data[c][k], c, SEGMENT_COLUMNS[c]) for c in known}
        row["segment"] = k
        row["extra"] = {c: _json_value(data[c][k], c) for c in extra}
        rows.append(row)
    return columns, rows


def _frame_column(values: list, kind: str | None) -> pd.Series:
    """A column read back as pandas reads it from ``segments.csv``: floats with NaN, whole numbers as int64 when
    none is missing, text as pandas infers it (NaN where missing), a column of nothing but missing values as NaN."""
    if kind == "float" or all(v is None for v in values):
        return pd.Series([np.nan if v is None else v for v in values], dtype=float)
    if kind == "int":
        if any(v is None for v in values):
            return pd.Series([np.nan if v is None else v for v in values], dtype=float)
        return pd.Series(values, dtype=np.int64)
    series = pd.Series(values, dtype=object).infer_objects()
    if series.dtype == object:
        series = series.where(series.notna(), np.nan)
    return series


class History:
    """A history of surveyed passes in a database (see :mod:`railmc.history`).

    Parameters
    ----------
    target : str or path-like
        An SQLite file (a path; made on first use) or any SQLAlchemy URL
        (``postgresql://user@host/db``, ``sqlite:///path``), passed to
        :func:`sqlalchemy.create_engine` as it is.
    create : bool
        Make the tables where there are none (and the SQLite file where there is none). False:
        a target that holds no history is refused (:class:`HistoryError`), so that reading a
        mistyped path creates nothing.

    Attributes
    ----------
    url : str
        The SQLAlchemy URL.
    name : str
        The database as messages name it: the path, or the URL with its password hidden.

    Raises
    ------
    HistoryError
        With ``create=False``, no history there; a database whose tables are not railmc's,
        or of a later schema version than this railmc's :data:`SCHEMA_VERSION`.

    Examples
    --------
    >>> history = railmc.History("history.sqlite")                          # doctest: +SKIP
    >>> info = railmc.PassInfo.from_recording("rec.csv", rec, line="Down Main", date="2024-05-01")  # doctest: +SKIP
    >>> history.append(pd.read_csv("survey/segments.csv"), info)           # doctest: +SKIP
    >>> history.segments(line="Down Main", since="2024-01-01", chainage=(1000, 3000))  # doctest: +SKIP
    """

    def __init__(self, target, *, create: bool = True) -> None:
        import sqlalchemy as sa

        self.url = database_url(target)
        self.name = database_name(target)
        self._sa = sa
        if self.url.startswith("sqlite:///") and not create:
            path = Path(self.url[len("sqlite:///"):])
            if not path.is_file():
                raise HistoryError(f"{self.name}: no such history database (a railmc history is made by "
                                   "railmc survey --history, or railmc.History)")
        if self.url.startswith("sqlite:///") and create:
            parent = Path(self.url[len("sqlite:///"):]).parent
            if not parent.is_dir():
                raise HistoryError(f"{self.name}: its directory {parent} does not exist")
        try:
            self._engine = sa.create_engine(self.url)
        except (sa.exc.ArgumentError, sa.exc.NoSuchModuleError, ImportError) as exc:
            raise HistoryError(f"{self.name}: not a database URL SQLAlchemy can open: {exc}") from None
        self._meta, self._schema, self._passes, self._segments = _tables(sa)
        self._target = database_name(target)
        self._check(create)

    def __repr__(self) -> str:
        return f"History({self._target!r})"

    def __enter__(self) -> History:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Close the database's connections."""
        self._engine.dispose()

    def _check(self, create: bool) -> None:
        sa = self._sa
        try:
            with self._engine.begin() as conn:
                names = set(sa.inspect(conn).get_table_names())
                ours = {_SCHEMA_TABLE, _PASSES_TABLE, _SEGMENTS_TABLE}
                if not names & ours:
                    if not create:
                        raise HistoryError(f"{self._target}: holds no railmc history (no {_SCHEMA_TABLE} table)")
                    self._meta.create_all(conn)
                    conn.execute(self._schema.insert().values(schema_version=SCHEMA_VERSION,
                                                              created_by=f"railmc {_version()}",
                                                              created_at=_now()))
                    return
                if _SCHEMA_TABLE not in names or not ours <= names:
                    raise HistoryError(f"{self._target}: tables {sorted(names & ours)} but not all of {sorted(ours)}: "
                                       "not a railmc history (or a damaged one)")
                versions = [row[0] for row in conn.execute(sa.select(self._schema.c.schema_version))]
        except sa.exc.DatabaseError as exc:
            raise HistoryError(f"{self._target}: cannot be read as a database: {_first_line(exc)}") from None
        if len(versions) != 1:
            raise HistoryError(f"{self._target}: {_SCHEMA_TABLE} must hold one row, holds {len(versions)}")
        if versions[0] > SCHEMA_VERSION:
            raise HistoryError(f"{self._target}: a history of schema version {versions[0]}, written by a later "
                               f"railmc; this one ({_version()}) reads versions up to {SCHEMA_VERSION}: upgrade railmc")
        if versions[0] < 1:
            raise HistoryError(f"{self._target}: schema version {versions[0]} is not one railmc wrote")

    @property
    def schema_version(self) -> int:
        """The database's schema version."""
        with self._engine.connect() as conn:
            return int(conn.execute(self._sa.select(self._schema.c.schema_version)).scalar_one())

    # -- writing -----------------------------------------------------------------------------------------------

    def find_pass(self, recording_sha256: str, line: str) -> int | None:
        """The ``pass_id`` of the pass of this recording on this line, or None."""
        p = self._passes.c
        with self._engine.connect() as conn:
            found = conn.execute(self._sa.select(p.pass_id).where(p.recording_sha256 == recording_sha256,
                                                                  p.line == line.strip())).scalar()
        return None if found is None else int(found)

    def append(self, segments: pd.DataFrame, info: PassInfo, *, replace: bool = False) -> int:
        """Append a pass: its segment table and what it is, in one transaction.

        Parameters
        ----------
        segments : pandas.DataFrame
            The pass's segments as ``segments.csv`` holds them (``pd.read_csv`` of it): at least
            ``segment_start`` and ``segment_end`` (m); the columns of :data:`SEGMENT_COLUMNS`
            typed, any other kept as it is in ``extra`` (numbers, text, booleans; NaN as
            missing). One row per segment, in order.
        info : PassInfo
            The pass.
        replace : bool
            Replace the pass of the same recording and line (its segments removed) instead of
            refusing it.

        Returns
        -------
        int
            The new pass's ``pass_id``.

        Raises
        ------
        DuplicatePassError
            The same recording (``info.recording_sha256``) is in the history for the same line,
            and not ``replace``.
        ValueError
            A column that cannot be kept (a typed column of other values, an infinite value in
            ``extra``, a name of :data:`RESERVED`), no row, or no chainage columns.
        """
        if not isinstance(info, PassInfo):
            raise ValueError(f"info must be a PassInfo, got {type(info).__name__}")
        columns, rows = _segment_rows(segments)
        from .provenance import provenance

        made = provenance()
        record = {
            "line": info.line, "date": info.date, "vehicle_name": info.vehicle_name,
            "vehicle_fingerprint": params_fingerprint(info.vehicle), "mean_speed_kmh": info.mean_speed_kmh,
            "max_speed_kmh": info.max_speed_kmh, "segments": len(rows), "recording": info.recording,
            "recording_sha256": info.recording_sha256,
            "railmc_version": info.railmc_version or made["versions"]["railmc"],
            "git_commit": info.git_commit if info.railmc_version or info.git_commit else made["git_commit"],
            "appended_at": _now(), "vehicle": info.vehicle, "track": info.track, "info": dict(info.info),
            "provenance": made, "columns": columns,
        }
        sa, p, s = self._sa, self._passes.c, self._segments
        try:
            with self._engine.begin() as conn:
                existing = conn.execute(sa.select(p.pass_id).where(p.recording_sha256 == info.recording_sha256,
                                                                   p.line == info.line)).scalar()
                if existing is not None:
                    if not replace:
                        raise DuplicatePassError(
                            f"the recording {info.recording or info.recording_sha256[:12]} (SHA-256 "
                            f"{info.recording_sha256[:12]}...) is pass {existing} of line {info.line!r} in "
                            f"{self._target} already: replace it with replace=True", int(existing))
                    conn.execute(s.delete().where(s.c.pass_id == existing))
                    conn.execute(self._passes.delete().where(p.pass_id == existing))
                key = conn.execute(self._passes.insert().values(**record)).inserted_primary_key
                assert key is not None
                pass_id = int(key[0])
                conn.execute(s.insert(), [{"pass_id": pass_id, **row} for row in rows])
        except sa.exc.IntegrityError as exc:  # another writer appended the same pass meanwhile
            raise DuplicatePassError(f"the recording {info.recording or info.recording_sha256[:12]} is a pass of "
                                     f"line {info.line!r} in {self._target} already: {_first_line(exc)}") from None
        return pass_id

    # -- reading -----------------------------------------------------------------------------------------------

    def _where(self, line=None, since=None, until=None):
        p = self._passes.c
        clauses = []
        if line is not None:
            clauses.append(p.line == str(line).strip())
        if since is not None:
            clauses.append(p.date >= parse_date(since, "since"))
        if until is not None:
            clauses.append(p.date <= parse_date(until, "until"))
        if since is not None and until is not None and parse_date(since) > parse_date(until):
            raise ValueError(f"since ({parse_date(since)}) is after until ({parse_date(until)}): no day between them")
        return clauses

    def passes(self, *, line: str | None = None, since=None, until=None) -> pd.DataFrame:
        """The passes, by date then ``pass_id``: one row each, the columns of :data:`PASS_COLUMNS`.

        Parameters
        ----------
        line : str, optional
            Only this line's passes.
        since, until : date or str ``YYYY-MM-DD``, optional
            Only the passes on or after ``since`` and on or before ``until``.

        Returns
        -------
        pandas.DataFrame
            ``date`` as datetime64 (the day), ``appended_at`` (UTC), ``vehicle``, ``track``,
            ``info`` and ``provenance`` as dicts (None where not given).
        """
        p = self._passes
        query = self._sa.select(*[p.c[name] for name in PASS_COLUMNS]).where(*self._where(line, since, until))
        with self._engine.connect() as conn:
            rows = conn.execute(query.order_by(p.c.date, p.c.pass_id)).mappings().all()
        frame = pd.DataFrame([dict(r) for r in rows], columns=list(PASS_COLUMNS))
        frame["date"] = pd.to_datetime(frame["date"])
        frame["appended_at"] = pd.to_datetime(frame["appended_at"])
        for name in ("pass_id", "segments"):
            frame[name] = frame[name].astype(np.int64)
        for name in ("mean_speed_kmh", "max_speed_kmh"):
            frame[name] = frame[name].astype(float)
        return frame

    def segments(self, *, line: str | None = None, since=None, until=None, chainage=None) -> pd.DataFrame:
        """The segments of the passes, by date, pass and segment.

        Parameters
        ----------
        line, since, until
            As :meth:`passes`.
        chainage : (float, float), optional
            Only the segments that overlap ``from <= x <= to`` (m, along the line):
            ``segment_end > from`` and ``segment_start < to``. Either end may be None (open).

        Returns
        -------
        pandas.DataFrame
            ``pass_id``, ``line``, ``date`` (datetime64, the day), ``vehicle_name`` and
            ``segment`` (its row in its pass, from 0), then the passes' own columns in the order
            they were appended (the union over the passes, in order of first appearance; NaN
            where a pass lacks one), as ``pd.read_csv`` reads them from ``segments.csv``. No
            segment: an empty table of these columns and of :data:`SEGMENT_COLUMNS`.
        """
        sa, p, s = self._sa, self._passes.c, self._segments.c
        clauses = self._where(line, since, until)
        if chainage is not None:
            low, high = _chainage(chainage)
            if low is not None:
                clauses.append(s.segment_end > low)
            if high is not None:
                clauses.append(s.segment_start < high)
        columns = [p[name] for name in SEGMENT_PASS_FIELDS if name != "pass_id"]
        query = (sa.select(s.pass_id, *columns, s.segment, *[s[name] for name in SEGMENT_COLUMNS], s.extra)
                 .join_from(self._segments, self._passes, s.pass_id == p.pass_id).where(*clauses)
                 .order_by(p.date, s.pass_id, s.segment))
        with self._engine.connect() as conn:
            rows = conn.execute(query).mappings().all()
            ids = sorted({r["pass_id"] for r in rows})
            order = {int(r[0]): r[1] for r in conn.execute(sa.select(p.pass_id, p.columns)
                                                           .where(p.pass_id.in_(ids)))} if ids else {}
        names: list[str] = [] if rows else list(SEGMENT_COLUMNS)  # none: an empty table of the typed columns
        for pass_id in dict.fromkeys(r["pass_id"] for r in rows):  # the passes in the order of their rows
            names += [c for c in order[pass_id] if c not in names]
        data: dict[str, list] = {name: [] for name in (*SEGMENT_PASS_FIELDS, "segment", *names)}
        for r in rows:
            own = set(order[r["pass_id"]])
            for name in (*SEGMENT_PASS_FIELDS, "segment"):
                data[name].append(r[name])
            for name in names:
                if name not in own:
                    data[name].append(None)
                elif name in SEGMENT_COLUMNS:
                    data[name].append(r[name])
                else:
                    data[name].append((r["extra"] or {}).get(name))
        frame = pd.DataFrame({name: _frame_column(values, SEGMENT_COLUMNS.get(name))
                              for name, values in data.items() if name not in (*SEGMENT_PASS_FIELDS, "segment")})
        head = pd.DataFrame({"pass_id": pd.Series(data["pass_id"], dtype=np.int64),
                             "line": pd.Series(data["line"], dtype=object),
                             "date": pd.to_datetime(pd.Series(data["date"], dtype=object)),
                             "vehicle_name": pd.Series(data["vehicle_name"], dtype=object),
                             "segment": pd.Series(data["segment"], dtype=np.int64)})
        return pd.concat([head, frame], axis=1)

    def export(self, path, *, segments: bool = False, overwrite: bool = False, line: str | None = None,
               since=None, until=None, chainage=None) -> Path:
        """Write :meth:`passes` (or with ``segments`` :meth:`segments`) to a CSV or Parquet file, atomically.

        Parameters
        ----------
        path : path-like
            The file, its format by its suffix (:data:`EXPORT_SUFFIXES`); an existing one is
            refused unless ``overwrite``.
        segments : bool
            The segments instead of the passes.
        overwrite : bool
            Replace an existing file.
        line, since, until, chainage
            As :meth:`segments` (``chainage`` only with ``segments``).

        Returns
        -------
        Path
            The file. The passes' ``vehicle``, ``track``, ``info`` and ``provenance`` are
            written as JSON text; dates as ``YYYY-MM-DD``.
        """
        from .io import atomic_output

        path = Path(path)
        suffix = path.suffix.lower()
        if suffix not in EXPORT_SUFFIXES:
            allowed = ", ".join(f"{s} ({f})" for s, f in EXPORT_SUFFIXES.items())
            raise ValueError(f"an export's path must end in one of {allowed}, got {str(path)!r}")
        if path.is_dir():
            raise ValueError(f"{path} is a directory, not a file to export to")
        if (path.exists() or path.is_symlink()) and not overwrite:
            raise FileExistsError(f"{path} exists: choose another file, or replace it with overwrite=True")
        if segments:
            frame = self.segments(line=line, since=since, until=until, chainage=chainage)
        else:
            if chainage is not None:
                raise ValueError("chainage filters segments: give segments=True")
            frame = self.passes(line=line, since=since, until=until)
            for name in ("vehicle", "track", "info", "provenance"):
                frame[name] = [None if v is None else json.dumps(v, sort_keys=True) for v in frame[name]]
        with atomic_output(path, overwrite=overwrite) as target:
            if suffix == ".csv":
                frame.to_csv(target, index=False, na_rep="", date_format="%Y-%m-%d")
            else:
                frame.to_parquet(target, index=False)
        return path


def _chainage(chainage) -> tuple[float | None, float | None]:
    try:
        low, high = chainage
    except (TypeError, ValueError):
        raise ValueError(f"chainage must be (from, to) in m, got {chainage!r}") from None
    ends = []
    for name, value in (("from", low), ("to", high)):
        if value is not None and not (isinstance(value, numbers.Real) and math.isfinite(value)):
            raise ValueError(f"chainage's {name} must be a finite number (m) or None, got {value!r}")
        ends.append(None if value is None else float(value))
    if ends[0] is not None and ends[1] is not None and ends[0] > ends[1]:
        raise ValueError(f"chainage from ({ends[0]:g} m) is past its to ({ends[1]:g} m)")
    return ends[0], ends[1]


def _version() -> str:
    from . import __version__

    return __version__


def _now() -> dt.datetime:
    """The time now in UTC, without its zone (SQLite keeps none)."""
    return dt.datetime.now(dt.timezone.utc).replace(tzinfo=None)


def _first_line(exc: BaseException) -> str:
    return str(getattr(exc, "orig", exc)).splitlines()[0] if str(exc) else type(exc).__name__
