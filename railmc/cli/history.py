"""The history of surveyed passes: ``railmc history DB`` (list, filter, export) and ``railmc survey --history DB``.

A history is an SQLite file or any SQLAlchemy URL (:class:`railmc.History`). ``survey
--history DB --line-name NAME`` appends the pass once its survey has succeeded, in one
transaction; everything about the history that can be refused (the database, the line's
name, a pass already there) is refused before the recording is read, and a missing date
right after it is read, before any segment is inferred.
"""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from .common import UsageError, flag, refuse_given

if TYPE_CHECKING:
    from ..history import PassInfo

#: The survey's options of the history; refused without ``--history``.
SURVEY_HISTORY_OPTIONS = ("line_name", "date", "vehicle_name", "replace")


def date_text(text: str):
    """A ``YYYY-MM-DD`` option's value as a :class:`datetime.date`."""
    from ..history import parse_date

    try:
        return parse_date(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a date YYYY-MM-DD, got {text!r}") from None


def add_parser(sub) -> None:
    from ..history import EXPORT_SUFFIXES

    p = sub.add_parser("history", help="the history of surveyed passes: list, filter and export it")
    p.add_argument("db", metavar="DB",
                   help="the history: an SQLite file, or an SQLAlchemy URL (postgresql://user@host/db), as "
                        "railmc survey --history wrote it")
    p.add_argument("--segments", action="store_true", help="list the passes' segments instead of the passes")
    p.add_argument("--line", default=None, help="only the passes of this line")
    p.add_argument("--since", dest="since_date", type=date_text, default=None, metavar="YYYY-MM-DD",
                   help="only the passes on or after this day")
    p.add_argument("--until", dest="until_date", type=date_text, default=None, metavar="YYYY-MM-DD",
                   help="only the passes on or before this day")
    p.add_argument("--from", dest="chainage_from", type=_finite, default=None, metavar="METRES",
                   help="with --segments: only the segments that end past this chainage (m)")
    p.add_argument("--to", dest="chainage_to", type=_finite, default=None, metavar="METRES",
                   help="with --segments: only the segments that start before this chainage (m)")
    p.add_argument("--export", default=None, metavar="FILE",
                   help=f"write the table to FILE instead of listing it ({', '.join(EXPORT_SUFFIXES)} by its suffix)")
    p.add_argument("--trends", default=None, metavar="DIR",
                   help="write each segment's trend over the passes' dates and when it reaches each limit to "
                        "DIR/trends.csv, with a figure (trends.png, .svg) of the segments that reach one first; "
                        "the passes of one line (--line when the history holds several)")
    p.add_argument("--limits", default=None,
                   help="with --trends: a limits file (TOML, as railmc's track_quality_limits.toml)")
    p.add_argument("--line-speed-kmh", type=_finite, default=None,
                   help="with --trends: the line speed the limits are taken for (default the passes' top speed)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --export file or --trends files")
    p.set_defaults(func=cmd_history)


def _finite(text: str) -> float:
    from .common import finite

    return finite(text)


def open_history(target, create: bool):
    """:class:`railmc.History` of ``target``, its refusals as usage errors."""
    from ..history import History, HistoryError

    try:
        return History(target, create=create)
    except HistoryError as exc:
        raise UsageError(str(exc)) from None


def check_export(args) -> None:
    from ..history import EXPORT_SUFFIXES

    path = Path(args.export)
    if path.suffix.lower() not in EXPORT_SUFFIXES:
        raise UsageError(f"--export {path}: the file's suffix must be one of {', '.join(EXPORT_SUFFIXES)} "
                         f"({', '.join(EXPORT_SUFFIXES.values())})")
    if path.is_dir():
        raise UsageError(f"--export {path} is a directory, not a file")
    if (path.exists() or path.is_symlink()) and not args.overwrite:
        raise UsageError(f"--export {path} exists: replace it with --overwrite")
    if not path.parent.is_dir():
        raise UsageError(f"--export {path}: its directory {path.parent} does not exist")


def count(n: int, word: str) -> str:
    return f"{n} {word}" if n == 1 else f"{n} {word}es" if word.endswith("s") else f"{n} {word}s"


def filters_text(args) -> str:
    words = [f"line {args.line!r}" if args.line is not None else "",
             f"since {args.since_date}" if args.since_date is not None else "",
             f"until {args.until_date}" if args.until_date is not None else "",
             f"from {args.chainage_from:g} m" if args.chainage_from is not None else "",
             f"to {args.chainage_to:g} m" if args.chainage_to is not None else ""]
    return ", ".join(w for w in words if w)


def cmd_history(args) -> int:
    import pandas as pd

    chainage_flags = [name for name, dest in (("--from", "chainage_from"), ("--to", "chainage_to"))
                      if getattr(args, dest) is not None]
    if chainage_flags and not args.segments:
        raise UsageError(f"{', '.join(chainage_flags)}: a chainage filters the segments: give --segments")
    if args.trends is not None:
        return history_trends(args)
    refuse_given(args, ("limits", "line_speed_kmh"), "for the limits of --trends, and none is given")
    if args.export is None:
        refuse_given(args, ("overwrite",), "replaces an existing --export file, and none is given")
    if args.since_date is not None and args.until_date is not None and args.since_date > args.until_date:
        raise UsageError(f"--since {args.since_date} is after --until {args.until_date}: no day between them")
    if args.chainage_from is not None and args.chainage_to is not None and args.chainage_from > args.chainage_to:
        raise UsageError(f"--from {args.chainage_from:g} is past --to {args.chainage_to:g}")
    if args.export is not None:
        check_export(args)
    history = open_history(args.db, create=False)
    chainage = None if args.chainage_from is None and args.chainage_to is None else (args.chainage_from,
                                                                                     args.chainage_to)
    filters = {"line": args.line, "since": args.since_date, "until": args.until_date}
    try:
        if args.segments:
            table = history.segments(**filters, chainage=chainage)
        else:
            table = history.passes(**filters)
        where = f" ({filters_text(args)})" if filters_text(args) else ""
        span = (f", {table['date'].min():%Y-%m-%d} to {table['date'].max():%Y-%m-%d}" if len(table) else "")
        of = f" of {count(table['pass_id'].nunique(), 'pass')}" if args.segments else ""
        print(f"railmc history: {history.name}: {count(len(table), 'segment' if args.segments else 'pass')}{where}" +
              (f"{of} on {count(table['line'].nunique(), 'line')}{span}" if len(table) else ""))
        if args.export is not None:
            path = history.export(args.export, segments=args.segments, overwrite=args.overwrite, chainage=chainage,
                                  **filters)
            print(f"  written          {path} ({len(table)} rows)")
        elif len(table):
            if not args.segments:
                table = table[["pass_id", "date", "line", "vehicle_name", "mean_speed_kmh", "segments",
                               "recording", "railmc_version", "git_commit"]]
            shown = table.copy()
            shown["date"] = shown["date"].dt.strftime("%Y-%m-%d")
            with pd.option_context("display.width", None, "display.max_columns", None, "display.max_rows", None):
                print(shown.to_string(index=False, na_rep="", float_format=lambda v: f"{v:.6g}"))
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    finally:
        history.close()
    return 0


def history_trends(args) -> int:
    """``railmc history DB --trends DIR``: the trends of one line's segments and the figure."""
    import math

    from ..quality.trends import segment_trends
    from ..reporting.trends import TREND_FILES, write_trends
    from .line import survey_limits

    refuse_given(args, ("export",), "--trends writes its own files; export the table with a second call")
    out = Path(args.trends)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--trends {out} is a file, not a directory")
    if not args.overwrite:
        existing = [name for name in TREND_FILES if (out / name).exists()]
        if existing:
            raise UsageError(f"--trends {out}: {existing[0]} exists: replace the trends with --overwrite")
    table = survey_limits(args)  # a bad limits file or line speed, before the history is read
    history = open_history(args.db, create=False)
    try:
        passes = history.passes(line=args.line, since=args.since_date, until=args.until_date)
        lines = sorted(passes["line"].unique())
        if len(lines) > 1:
            raise UsageError(f"--trends: the history holds {len(lines)} lines ({', '.join(map(repr, lines))}): "
                             "choose one with --line")
        if passes["date"].nunique() < 2:
            raise UsageError(f"--trends: {count(len(passes), 'pass')} on {passes['date'].nunique()} date(s)"
                             f"{' of line ' + repr(args.line) if args.line else ''}: a trend needs passes on two "
                             "dates or more")
        segments = history.segments(line=args.line, since=args.since_date, until=args.until_date)
    finally:
        history.close()
    speed = args.line_speed_kmh
    if speed is None:
        top = float(passes["max_speed_kmh"].max())
        if not math.isfinite(top):
            raise UsageError("--trends: the passes hold no speed: give --line-speed-kmh")
        speed = 10.0 * math.ceil(top / 10.0)
    try:
        limits = table.limits(speed)
        trends = segment_trends(segments, limits)
        paths = write_trends(segments, trends, out, overwrite=args.overwrite)
    except (ValueError, FileExistsError) as exc:
        raise UsageError(str(exc)) from None
    dated = trends.filter(like="intervention_date").columns
    soon = trends.dropna(subset=["intervention_date"]) if "intervention_date" in dated else trends.iloc[:0]
    print(f"railmc history: {history.name}: trends of {trends['segment_start'].nunique()} segments over "
          f"{count(len(passes), 'pass')}, {passes['date'].min():%Y-%m-%d} to {passes['date'].max():%Y-%m-%d} "
          f"(limits for {speed:g} km/h)")
    if len(soon):
        first = soon.sort_values("intervention_date").iloc[0]
        print(f"  first to reach the intervention limit: {first['segment_start']:g}-{first['segment_end']:g} m "
              f"on {first['intervention_date']:%Y-%m-%d} ({first['intervention_date_early']:%Y-%m-%d} to "
              + (f"{first['intervention_date_late']:%Y-%m-%d})" if not pd_isna(first["intervention_date_late"])
                 else "beyond the horizon)"))
    for path in paths.values():
        print(f"  written          {path}")
    return 0


def pd_isna(value) -> bool:
    import pandas as pd

    return bool(pd.isna(value))


# -- railmc survey --history ----------------------------------------------------------------------------------

def add_survey_history_args(p) -> None:
    """The survey's options of the history of passes."""
    p.add_argument("--history", default=None, metavar="DB",
                   help="history: append the pass, once surveyed, to this history (an SQLite file, made if new, or "
                        "an SQLAlchemy URL); needs --line-name")
    p.add_argument("--line-name", default=None, metavar="NAME",
                   help="history: the line or route surveyed (with the recording's checksum it names the pass)")
    p.add_argument("--date", type=date_text, default=None, metavar="YYYY-MM-DD",
                   help="history: the day of the pass (default the recording's, from a time column of timestamps or "
                        "in units '<unit> since <date>')")
    p.add_argument("--vehicle-name", default=None, metavar="NAME", help="history: the vehicle's name")
    p.add_argument("--replace", action="store_true",
                   help="history: replace the pass of the same recording and line instead of refusing it")


class SurveyHistory:
    """The pass a survey appends to ``--history``: checked before the work, appended after it."""

    def __init__(self, args, recording_path) -> None:
        from ..history import database_name, database_url, file_sha256

        self.target, self.name, self.replace = args.history, database_name(args.history), bool(args.replace)
        self.info: PassInfo | None = None
        if args.line_name is None or not args.line_name.strip():
            raise UsageError("--history needs --line-name NAME: the line or route the pass surveyed (with the "
                             "recording's checksum it names the pass)")
        if args.vehicle_name is not None and not args.vehicle_name.strip():
            raise UsageError("--vehicle-name must be a non-empty name")
        self.line, self.date, self.vehicle_name = args.line_name.strip(), args.date, args.vehicle_name
        self.checksum = file_sha256(recording_path)
        url = database_url(args.history)
        if url.startswith("sqlite:///") and not Path(url[len("sqlite:///"):]).exists():
            parent = Path(url[len("sqlite:///"):]).parent
            if not parent.is_dir():
                raise UsageError(f"--history {args.history}: its directory {parent} does not exist")
            return  # made when the pass is appended
        if url.startswith("sqlite:///") and Path(url[len("sqlite:///"):]).is_dir():
            raise UsageError(f"--history {args.history} is a directory, not a database file")
        history = open_history(args.history, create=False if url.startswith("sqlite:///") else True)
        try:
            existing = history.find_pass(self.checksum, self.line)
        finally:
            history.close()
        if existing is not None and not self.replace:
            raise UsageError(f"--history {self.name}: this recording is pass {existing} of line {self.line!r} "
                             "already: replace it with --replace")

    @classmethod
    def from_args(cls, args) -> SurveyHistory | None:
        """None without ``--history`` (whose other options are then refused); else checked before any work."""
        if args.history is None:
            refuse_given(args, SURVEY_HISTORY_OPTIONS, "for the history of passes: give --history DB")
            return None
        return cls(args, args.recording)

    def describe(self, recording, settings, args) -> None:
        """The pass, from the recording as read: its date (refused when neither --date nor the recording gives it)."""
        from ..history import PassInfo, recording_date

        date = self.date or recording_date(recording)
        if date is None:
            raise UsageError("--date: the recording states no date (its time is neither timestamps nor in units "
                             "'<unit> since <date>'): give --date YYYY-MM-DD")
        info = {"command": "survey", "limits": args.limits, "line_speed_kmh": args.line_speed_kmh,
                "start_chainage": args.start_chainage, "split_at_gaps": bool(args.split_at_gaps),
                "segment_length": settings.segment_length, "overlap": settings.overlap,
                "settling": settings.settling}
        self.info = PassInfo.from_recording(args.recording, recording, line=self.line, date=date,
                                            vehicle_name=self.vehicle_name, vehicle=settings.vehicle,
                                            track=settings.track, info=info, recording_sha256=self.checksum)

    def append(self, out: Path, code: int, segments=None) -> int:
        """Append the survey's segment table (``segments``, by default ``OUT/segments.csv``) as the pass when the
        survey succeeded (``code`` 0); returns ``code``."""
        import pandas as pd

        from ..history import DuplicatePassError
        from ..reporting.survey_files import SURVEY_FILES

        if code != 0:
            print(f"note: the pass is not appended to {flag('history')} {self.name}: its survey is not complete; "
                  "survey it again (--resume) to append it")
            return code
        assert self.info is not None, "describe() comes first"
        table = pd.read_csv(segments if segments is not None else out / SURVEY_FILES["segments"])  # as a reader does
        history = open_history(self.target, create=True)
        try:
            pass_id = history.append(table, self.info, replace=self.replace)
        except DuplicatePassError as exc:
            raise UsageError(f"--history: {exc}") from None
        except ValueError as exc:
            raise UsageError(f"--history {self.name}: {exc}") from None
        finally:
            history.close()
        print(f"  history          pass {pass_id} of line {self.line!r} on {self.info.date} "
              f"({len(table)} segments) in {self.name}")
        return code
