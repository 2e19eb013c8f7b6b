"""A recording inferred as a line on Dask: ``railmc survey``, and the line branches of ``infer``, ``run`` and
``report``."""
from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from .common import (
    Interrupted,
    UsageError,
    add_cluster_args,
    cluster_options,
    dashboard_callback,
    finite,
    given,
    non_negative,
    number,
    positive,
    progress_bar,
    refuse_given,
    stored_line,
)
from .history import SurveyHistory, add_survey_history_args
from .methods import RECORDING_TAKES, flag_options, method_options
from .plausibility import add_plausibility_args, check_recording

#: read_recording's keywords given by options of the same name (the columns' are ``--<role>-column``).
READING_OPTIONS = ("format", "time_units", "acceleration_units", "speed_units", "position_units", "units", "spacing",
                   "max_gap", "min_speed", "max_acceleration", "split_at_gaps", "start_chainage", "speed_smoothing",
                   "logger")
#: The options of a recording and of its line; refused for a simulation.
RECORDING_OPTIONS = ("vehicle", "track", "calibration", "time_column", "acceleration_column", "speed_column",
                     "position_column",
                     *READING_OPTIONS, "segment_length", "overlap", "settling", "segment_start",
                     "no_comb_alignment", "resume", "scheduler", "workers", "connect_timeout")
#: The options of ``railmc infer`` for a simulation alone: a recording is measured, inferred with the given model.
SIMULATION_OPTIONS = ("noise", "uncertainty", "properties")


def add_recording_args(p) -> None:
    from ..inference.recording_problem import REST_SETTLING_LENGTH, SETTLING_LENGTH, STARTS
    from ..recording import (
        COLUMN_ROLES,
        GAP_FACTOR,
        MAX_ACCELERATION,
        MIN_SPEED,
        RECORDING_FORMATS,
        SPEED_SMOOTHING,
        SUFFIX_FORMATS,
        UNITS,
    )
    from ..recording.read import normal_unit

    p.add_argument("--vehicle", default=None,
                   help="the car's properties (TOML, VehicleParams fields; default the paper's)")
    p.add_argument("--track", default=None,
                   help="the track's properties (TOML, TrackParams fields; default the paper's)")
    p.add_argument("--time-column", default=None, help="recording: time column (default time)")
    p.add_argument("--acceleration-column", default=None, help="recording: acceleration column (default acceleration)")
    p.add_argument("--speed-column", default=None, help="recording: speed column (default speed, if present)")
    p.add_argument("--position-column", default=None, help="recording: position column, instead of a speed")
    suffixes = ", ".join(f"{suffix} {fmt}" for suffix, fmt in SUFFIX_FORMATS.items())
    p.add_argument("--format", choices=RECORDING_FORMATS, default=None,
                   help=f"recording: its format (default by its suffix: {suffixes})")
    for role in COLUMN_ROLES:
        p.add_argument(f"--{role}-units", type=normal_unit, choices=tuple(UNITS[role]), default=None, metavar="UNIT",
                       help=f"recording: the {role}'s units, one of {', '.join(map(repr, UNITS[role]))} "
                            "(default: the file's" + ("; a column of timestamps is read in s from its first sample"
                                                      if role == "time" else "") + ")")
    units_option(p)
    logger_option(p)
    p.add_argument("--calibration", default=None, metavar="FILE.toml",
                   help="recording: a calibration on a reference section ('railmc calibrate'): its gains and biases "
                        "taken out of the channels, its odometer's positions (the reference's chainage) and its "
                        "vehicle and track used (not with --vehicle or --track)")
    p.add_argument("--spacing", type=positive, default=None, metavar="METRES",
                   help="recording: scan spacing (m; default mean speed x the median time step)")
    p.add_argument("--max-gap", type=positive, default=None, metavar="SECONDS",
                   help=f"recording: the largest time step that is not a gap (s; default {GAP_FACTOR:g} x the median "
                        "step)")
    p.add_argument("--min-speed", type=positive, default=None, metavar="M/S",
                   help=f"recording: the slowest speed that is not a stop (m/s; default {MIN_SPEED:g})")
    p.add_argument("--max-acceleration", type=positive, default=None, metavar="M/S2",
                   help=f"recording: the largest plausible |acceleration| (m s-2; default {MAX_ACCELERATION:g}, 50 g)")
    p.add_argument("--split-at-gaps", action="store_true",
                   help="recording: cut it at its gaps and stops, each piece a line of its own in STORE_piece<k>.zarr "
                        "(a survey: OUT/piece<k>/, and every piece's segments in OUT/segments.csv); with a speed "
                        "column a piece after a gap in time is refused, its chainage being unknown")
    p.add_argument("--start-chainage", type=finite, default=None, metavar="METRES",
                   help="recording: the chainage (m) of its first sample; the store's x, segments.csv and the map "
                        "then read in chainage (default: the position column as it is, or 0)")
    p.add_argument("--speed-smoothing", type=non_negative, default=None, metavar="SECONDS",
                   help="recording: the smoothing length of a held speed column (an odometer's steps), the Gaussian's "
                        f"standard deviation in time (s; default {SPEED_SMOOTHING:g}; 0: the speed as logged)")
    p.add_argument("--segment-length", type=number, default=None, help="line: segment length (m, default 600)")
    p.add_argument("--overlap", type=number, default=None, help="line: overlap of segments (m, default 2 x settling)")
    p.add_argument("--settling", type=number, default=None,
                   help=f"line: each segment's first metres, not inferred (default the start's: {SETTLING_LENGTH:g} "
                        f"open, {REST_SETTLING_LENGTH:g} at rest)")
    p.add_argument("--segment-start", choices=STARTS, default=None,
                   help="line: what each segment's inference takes at its start: 'open' (default: the track behind "
                        "it and the vehicle's state there unknown) or 'rest' (at rest on level track, its "
                        f"settling {REST_SETTLING_LENGTH:g} m by default)")
    p.add_argument("--no-comb-alignment", action="store_true",
                   help="line: stitch the segments as inferred, their errors at the axle comb's wavelengths (6, 2, "
                        "1.2 m for a 3 m axle spacing) not aligned through their overlaps")
    p.add_argument("--resume", action="store_true", help="line: run only the segments of the store not yet ok")
    add_cluster_args(p)


def units_option(p) -> None:
    """``--units 'COLUMN=UNIT; ...'``: read_recording's ``units=``."""
    from ..recording.read import parse_units

    def units_type(text):
        try:
            return parse_units(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    p.add_argument("--units", type=units_type, default=None, metavar="'COLUMN=UNIT; ...'",
                   help="recording: the units of channel columns (a column named as a railmc channel, e.g. "
                        "axle_box_acceleration_1: 'm s-2' or 'g'; a pitch acceleration: 'rad s-2'; a pitch rate: "
                        "'rad/s'), over the file's")


def logger_option(p) -> None:
    """``--logger FILE.toml``: read_recording's ``logger=``."""
    def logger_type(text):
        from ..params import LoggerParams

        try:
            return LoggerParams.from_toml(text)
        except FileNotFoundError:
            raise argparse.ArgumentTypeError(f"no such file {text!r}") from None
        except (OSError, ValueError, TypeError) as exc:  # tomllib's decode error is a ValueError
            raise argparse.ArgumentTypeError(f"{text}: {exc}") from None

    p.add_argument("--logger", type=logger_type, default=None, metavar="FILE.toml",
                   help="recording: the logger its channels passed through (TOML of LoggerParams fields: filter "
                        "'butterworth' or 'none', order, cutoff_hz, phase 'causal', sample_rate, quantisation_step, "
                        "drift 'high-pass' or 'none', drift_wavelength), over the file's own '# logger:' line; the "
                        "model then passes its channels through the same filter")


def calibration_of(args):
    """The --calibration file (a :class:`railmc.Calibration`), read once; None when not given."""
    if getattr(args, "calibration", None) is None:
        return None
    if not hasattr(args, "_calibration"):
        from ..errors import DataFileError
        from ..inference.calibration import Calibration

        refuse_given(args, ("vehicle", "track"), "with --calibration, which holds the calibrated vehicle and track")
        try:
            args._calibration = Calibration.from_toml(args.calibration)
        except (DataFileError, FileNotFoundError) as exc:
            raise UsageError(f"--calibration: {exc}") from None
    return args._calibration


def add_survey_parser(sub) -> None:
    p = sub.add_parser("survey", help="a recording's track-quality map: infer the line on Dask, classify its segments")
    p.add_argument("recording", help="a recording (.csv, .parquet or .nc: time, acceleration, speed or position), "
                                     "or a manifest of repeated passes of one line (.toml), fused by "
                                     "railmc.infer_passes")
    p.add_argument("--out", required=True, help="output directory: segments.csv, strip_map.png, survey.md")
    p.add_argument("--store", default=None, help="the line store (default OUT/line.zarr)")
    add_limits_args(p)
    p.add_argument("--seed", type=int, default=0, help="root seed of the posterior samples (default 0)")
    p.add_argument("--samples", type=int, default=None, metavar="K",
                   help="posterior draws of each segment: segments.csv gains P_alert, P_intervention, "
                        "P_immediate_action, the 90 %% intervals of D1 std and D1 max and the EN 13848-6 class "
                        "(default none)")
    p.add_argument("--property-uncertainty", type=number, default=None, metavar="U",
                   help="with --samples: each draw runs under a vehicle and track drawn from N(believed, "
                        "(U believed)^2) (default 0)")
    p.add_argument("--risk", type=number, default=None, metavar="P",
                   help="with --samples: flag (at_risk) every segment whose probability of a class reaches P")
    p.add_argument("--overwrite", action="store_true", help="replace an existing store and survey files")
    p.add_argument("--channels", default=None, metavar="CHANNEL,...",
                   help="the recording's channels each segment stacks, comma-separated (default every channel it "
                        "holds: the bounce and each column named as a railmc channel)")
    add_recording_args(p)
    add_plausibility_args(p)
    add_survey_history_args(p)
    p.set_defaults(func=cmd_survey)


def survey_channels(args) -> dict:
    """``--channels`` of ``railmc survey`` as LineSettings' ``channels`` (checked as ``railmc infer`` checks it)."""
    if args.channels is None:
        return {}
    option = next(o for o in flag_options() if o.name == "channels")
    try:
        return {"channels": option.parse(args.channels)}
    except (TypeError, ValueError) as exc:
        raise UsageError(f"--channels {args.channels}: {exc}") from None


def check_channels_held(recording, settings) -> None:
    """Refuse channels the recording (or any of its pieces) does not hold, before a cluster starts."""
    from ..studies.line import segment_channels

    for piece in recording if isinstance(recording, list) else [recording]:
        try:
            segment_channels(piece, settings)
        except ValueError as exc:
            raise UsageError(f"--channels: {exc}") from None


def add_limits_args(p, prefix: str = "") -> None:
    p.add_argument("--limits", default=None,
                   help=f"{prefix}a limits file (TOML, as railmc's track_quality_limits.toml)")
    p.add_argument("--line-speed-kmh", type=number, default=None,
                   help=f"{prefix}the line speed the limits are taken for (default the line's top speed)")


def read_recording_file(args, path):
    """The recording as the reading options say: a Dataset, or with --split-at-gaps a list of its pieces."""
    import warnings

    from ..errors import DataFileError
    from ..recording import read_recording

    options = dict(time=args.time_column or "time", acceleration=args.acceleration_column or "acceleration")
    if args.speed_column:
        options["speed"] = args.speed_column
    if args.position_column:
        options["position"] = args.position_column
    options.update({name: getattr(args, name) for name in READING_OPTIONS if given(args, name)})
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", UserWarning)
            recording = read_recording(path, **options)
    except (DataFileError, ValueError, TypeError, FileNotFoundError) as exc:
        raise UsageError(str(exc)) from None
    for warning in caught:  # the pieces dropped, on one line each
        print(f"note: {warning.message}")
    calibration = calibration_of(args)
    if calibration is not None:
        try:
            recording = ([calibration.apply(piece) for piece in recording] if isinstance(recording, list)
                         else calibration.apply(recording))
        except (ValueError, TypeError) as exc:
            raise UsageError(f"--calibration {args.calibration}: {exc}") from None
    if args.split_at_gaps:
        unknown = [piece for piece in recording if piece.attrs.get("position_origin", "data row 1") != "data row 1"]
        if unknown:
            piece = unknown[0]
            raise UsageError(f"{path}: piece {piece.attrs['piece']} (data rows {piece.attrs['source_rows']}) starts "
                             f"its positions at {piece.attrs['position_origin']}: its place on the chainage is "
                             "unknown; give the position instead (--position-column), or cut the file at the gap and "
                             "survey each part with its own --start-chainage")
    return recording


def check_inputs(args, recording_path) -> None:
    """The recording and the --vehicle and --track files: each a file, checked before any output or cluster."""
    from ..errors import DataFileError
    from ..recording.read import check_recording_path

    try:
        check_recording_path(recording_path)
    except (DataFileError, FileNotFoundError) as exc:
        raise UsageError(str(exc)) from None
    for name in ("vehicle", "track"):
        value = getattr(args, name)
        if value is not None and Path(value).is_dir():
            raise UsageError(f"--{name} {value} is a directory, not a TOML file")
        if value is not None and not Path(value).is_file():
            raise UsageError(f"--{name}: no such file: {value!r}")


def check_directory(flag: str, path: Path) -> None:
    """Refuse an output directory that is a file, or lies in one."""
    if path.exists() and not path.is_dir():
        raise UsageError(f"{flag} {path} is a file, not a directory")
    above = next((p for p in path.parents if p.exists()), None)
    if above is not None and not above.is_dir():
        raise UsageError(f"{flag} {path}: {above} is a file, not a directory")


def piece_stores(store: Path) -> list[Path]:
    """The piece stores (``STORE_piece<k>.zarr``) that exist beside ``store``, by piece."""
    import re

    found = [(int(m.group(1)), p) for p in store.parent.glob(f"{store.stem}_piece*{store.suffix}")
             if (m := re.fullmatch(re.escape(store.stem) + r"_piece(\d+)", p.stem))]
    return [p for _, p in sorted(found)]


def check_store(flag: str, store: Path, args) -> None:
    """Refuse, before the recording is read, a line store (or with --split-at-gaps a piece's) that cannot be
    written: a file, one that exists without --resume or --overwrite, a locked one."""
    from ..errors import RailmcError
    from ..studies.line import check_line_target, piece_path

    if store.exists() and not store.is_dir():
        raise UsageError(f"{flag} {store} is a file, not a line store (a .zarr directory)")
    try:
        if not args.split_at_gaps:
            check_line_target(store, args.resume, args.overwrite)
            return
        existing = piece_stores(store)
        for path in existing or [piece_path(store, 0)]:  # a new one's path checked as well
            check_line_target(path, args.resume, args.overwrite)
    except (RailmcError, ValueError) as exc:
        raise UsageError(str(exc)) from None


def line_settings(args, method_options: dict | None = None):
    """The line's settings from the flags; ``method_options`` are least squares' (``regularisation``, ``channels``)."""
    from ..errors import DataFileError
    from ..io import read_params
    from ..params import TrackParams, VehicleParams
    from ..studies.line import LineSettings

    calibration = calibration_of(args)
    try:
        vehicle = read_params(args.vehicle, VehicleParams) if args.vehicle else VehicleParams()
        track = read_params(args.track, TrackParams) if args.track else TrackParams()
        if calibration is not None:
            vehicle, track = calibration.vehicle, calibration.track
        options = {name: getattr(args, name) for name in ("segment_length", "overlap", "settling")
                   if getattr(args, name) is not None}
        if args.segment_start is not None:
            options["start"] = args.segment_start
        if args.no_comb_alignment:
            options["align_comb"] = False
        for name in ("samples", "property_uncertainty"):  # the survey's flags (infer's come as method options)
            if getattr(args, name, None) is not None and name not in (method_options or {}):
                options[name] = getattr(args, name)
        options.update(method_options or {})
        return LineSettings(vehicle=vehicle, track=track, seed=args.seed, **options)
    except (DataFileError, ValueError, TypeError, FileNotFoundError) as exc:
        raise UsageError(str(exc)) from None


def run_line(args, store, description: str, job):
    """Run ``job`` (an infer_line-like call taking the cluster options) with progress, Ctrl-C and errors handled."""
    from ..errors import RailmcError

    cluster = cluster_options(args)
    try:
        with progress_bar(description, failed=True) as progress:
            run = job(**cluster, resume=args.resume, overwrite=args.overwrite, progress=progress,
                      on_start=dashboard_callback)
    except KeyboardInterrupt:
        raise Interrupted(stored_line(store, "segments")) from None
    except (RailmcError, ValueError, TypeError, OSError) as exc:
        raise UsageError(str(exc)) from None
    for note in run.notes:
        print(f"note: {note}")
    return run


def inferable_pieces(pieces, settings, path) -> list:
    """The pieces long enough to infer (the settling plus what an inference needs past it); the others noted."""
    from ..inference.recording_problem import MIN_INFERRED_LENGTH

    shortest = settings.settling + MIN_INFERRED_LENGTH
    kept = []
    for piece in pieces:
        x = piece["sample_position"].values if "sample_position" in piece else piece["x"].values
        length = float(x[-1] - x[0])
        if length < shortest:
            print(f"note: piece {piece.attrs['piece']} (data rows {piece.attrs['source_rows']}, {length:.4g} m) is "
                  f"not inferred: shorter than the settling ({settings.settling:g} m) plus the "
                  f"{MIN_INFERRED_LENGTH:g} m an inference needs past it")
        else:
            kept.append(piece)
    if not kept:
        raise UsageError(f"{path}: no piece between its gaps and stops is longer than the settling "
                         f"({settings.settling:g} m) plus {MIN_INFERRED_LENGTH:g} m: nothing to infer")
    return kept


def stored_pieces(store) -> str:
    """The line printed on Ctrl-C with --split-at-gaps: the segments kept in the pieces' stores."""
    from ..studies.line import open_line

    ok = total = 0
    for path in piece_stores(Path(store)):
        try:
            status = [str(v) for v in open_line(path)["status"].values]
        except Exception:  # a store not yet complete
            continue
        ok, total = ok + status.count("ok"), total + len(status)
    if not total:
        return "interrupted before any piece's store was created: nothing written"
    return (f"interrupted: {ok} of {total} segments stored in {piece_stores(Path(store))[0].parent}/"
            f"{Path(store).stem}_piece<k>.zarr; continue with --resume")


def check_pieces(args, pieces, settings) -> str:
    """Each piece's plausibility checked as :func:`check_recording` does a recording's; returns infer_pieces' mode."""
    return [check_recording(args, piece, settings) for piece in pieces][0]


def run_pieces(args, pieces, store, settings, plausibility: str = "check") -> list:
    """Infer the pieces, each into its own store (:func:`railmc.studies.line.infer_pieces`), with progress, Ctrl-C
    and errors handled as :func:`run_line`."""
    import warnings

    from ..errors import PlausibilityWarning, RailmcError
    from ..studies.line import infer_pieces

    cluster = cluster_options(args)
    try:
        with progress_bar("segments", failed=True) as progress:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", PlausibilityWarning)  # printed once, by check_recording
                runs = infer_pieces(pieces, store, settings=settings, **cluster, resume=args.resume,
                                    overwrite=args.overwrite, progress=progress, on_start=dashboard_callback,
                                    plausibility=plausibility)
    except KeyboardInterrupt:
        raise Interrupted(stored_pieces(store)) from None
    except (RailmcError, ValueError, TypeError, OSError) as exc:
        raise UsageError(str(exc)) from None
    for run in runs:
        for note in run.notes:
            print(f"note: {note}")
    stale = [p for p in piece_stores(Path(store)) if p not in {run.path for run in runs}]
    if stale:
        print(f"note: {', '.join(map(str, stale))} not of this recording's pieces: left from an earlier run")
    return runs


def describe_pieces(runs, pieces) -> None:
    for run, piece in zip(runs, pieces):
        x = piece["x"].values
        print(f"  piece {piece.attrs['piece']:<10d} data rows {piece.attrs['source_rows']}, "
              f"{x[0]:.1f}-{x[-1]:.1f} m")
        describe_line(run, run.path)


def infer_line_job(recording, store, settings, plausibility: str = "check"):
    from ..studies.line import infer_line

    def job(**cluster):
        import warnings

        from ..errors import PlausibilityWarning

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", PlausibilityWarning)  # printed once, by check_recording
            return infer_line(recording, store, settings=settings, plausibility=plausibility, **cluster)

    return job


def describe_line(run, store) -> None:
    from ..studies.line import open_line

    ds = open_line(store)
    status = [str(v) for v in ds["status"].values]
    wall = ds["wall_time"].values
    length = float(ds["x"].values[-1] - ds["x"].values[0])
    print(f"  line             {length / 1e3:.3f} km in {len(status)} segments of {ds.attrs['segment_length']:g} m "
          f"(overlap {ds.attrs['overlap']:g} m, settling {ds.attrs['settling_length']:g} m)")
    print(f"  segments         {status.count('ok')} ok, {status.count('failed')} failed, "
          f"{status.count('pending')} pending; ran {len(run.ran)} in {run.wall_time:.1f} s "
          f"(segments {np.nansum(wall):.1f} s of work)")
    for k, error in sorted(run.failed.items()):
        print(f"  failed           segment {k}: {error}")
    print(f"  store            {store}")


def infer_recording(args) -> int:
    """``railmc infer RECORDING --out LINE.zarr``: least squares, segment by segment, with the given model."""
    if args.method != "least_squares":
        raise UsageError(f"--method {args.method}: a recording is inferred by least squares alone")
    refuse_given(args, SIMULATION_OPTIONS, "for a simulation; a recording is measured, and inferred with the "
                                           "given --vehicle and --track")
    options = method_options(args, args.method, recording=True)
    if args.out is None or Path(args.out).suffix != ".zarr":
        raise UsageError("a recording is inferred into a line store: give --out LINE.zarr")
    taken = {name: options[name] for name in RECORDING_TAKES if name in options}
    # everything that can be refused before the recording is read and any cluster starts
    check_inputs(args, args.simulation)
    check_store("--out", Path(args.out), args)
    cluster_options(args)
    settings = line_settings(args, taken)
    recording = read_recording_file(args, args.simulation)
    check_channels_held(recording, settings)
    if args.split_at_gaps:
        pieces = inferable_pieces(recording, settings, args.simulation)
        plausibility = check_pieces(args, pieces, settings)
        runs = run_pieces(args, pieces, Path(args.out), settings, plausibility)
        print(f"railmc infer: {args.simulation} (a recording in {len(recording)} pieces, {len(pieces)} inferred, "
              f"{pieces[0].attrs.get('scan_spacing', float('nan')):.4g} m apart)")
        describe_pieces(runs, pieces)
        return 0 if all(run.ok for run in runs) else 1
    plausibility = check_recording(args, recording, settings)
    run = run_line(args, args.out, "segments", infer_line_job(recording, args.out, settings, plausibility))
    print(f"railmc infer: {args.simulation} (a recording, {recording.sizes['scan']} scans, "
          f"{recording.attrs.get('scan_spacing', float('nan')):.4g} m apart)")
    describe_line(run, args.out)
    return 0 if run.ok else 1


def survey_limits(args):
    """The limits table of --limits (railmc's by default), checked with --line-speed-kmh before any work.

    Refused here in one line, before a recording or line is read: a missing or bad limits
    file (the whole of it is checked), a --line-speed-kmh that is not a finite number > 0, and
    one that no speed band of the file covers. Without --line-speed-kmh the line's top speed
    picks the band: :func:`check_top_speed` checks it once the recording (or line) is read.
    """

    from ..errors import DataFileError
    from ..quality.limits import read_limits_file

    speed = args.line_speed_kmh
    if speed is not None and not (math.isfinite(speed) and speed > 0):
        raise UsageError(f"--line-speed-kmh must be a finite number > 0 (km/h), got {speed:g}")
    try:
        table = read_limits_file(args.limits)
    except DataFileError as exc:
        raise UsageError(f"--limits: {exc}" if args.limits is not None else str(exc)) from None
    if speed is not None and not table.covers(speed):
        raise UsageError(f"--line-speed-kmh {speed:g}: no EN 13848-5 band of {table.where} covers it (its bands: "
                         f"{table.bands_text}); give --limits FILE with a band that does")
    return table


def top_speed(data) -> float:
    """A recording's (or a piece's) top speed (m/s; 0 without a speed)."""
    return float(np.nanmax(data["speed"].values)) if "speed" in data else 0.0


def check_top_speed(data, table, args) -> None:
    """Without --line-speed-kmh, refuse a recording or line whose top speed no band of ``table`` covers.

    The speed is the one the survey looks its limits up for (the top speed rounded up to a
    whole 10 km/h, :func:`railmc.reporting.survey.limits_speed_kmh`); checked right after the
    recording is read, before the first segment is inferred.
    """
    from ..reporting.survey import limits_speed_kmh

    if args.line_speed_kmh is not None:
        return
    try:
        speed, origin = limits_speed_kmh(data)
    except ValueError as exc:
        raise UsageError(f"{exc}: give --line-speed-kmh") from None
    if not table.covers(speed):
        raise UsageError(f"the limits are looked up {origin}, which no EN 13848-5 band of {table.where} covers "
                         f"(its bands: {table.bands_text}): give --line-speed-kmh, or --limits FILE with a band "
                         "that covers it")


def line_limits(line, args):
    """The limits the survey of ``line`` classifies by (--limits and --line-speed-kmh, else the line's speed)."""
    from ..errors import DataFileError
    from ..reporting.survey import survey_limits as limits_of_line

    check_top_speed(line, survey_limits(args), args)
    try:
        return limits_of_line(line, None, args.line_speed_kmh, path=args.limits)[0]
    except (DataFileError, ValueError) as exc:
        raise UsageError(str(exc)) from None


def write_line_survey(store, out, args) -> tuple[dict, float]:
    """Write the survey of a line store; returns its paths and the segment length of the limits it took."""
    from ..errors import RailmcError
    from ..reporting.survey import write_survey
    from ..studies.line import line_profile

    try:
        line = line_profile(store)
        given = args.limits is not None or args.line_speed_kmh is not None
        limits = line_limits(line, args)
        paths = write_survey(line, out, limits=limits if given else None, overwrite=args.overwrite,
                             risk=getattr(args, "risk", None))
    except (RailmcError, ValueError, TypeError, OSError) as exc:
        raise UsageError(str(exc)) from None
    return paths, limits.std_segment_length


def print_survey(paths, segment_length: float) -> None:
    import pandas as pd

    table = pd.read_csv(paths["segments"])
    counts = table["limit_class"].value_counts()
    print(f"  segments         {len(table)} of {segment_length:g} m: " + ", ".join(
        f"{counts.get(c, 0)} {c}" for c in ("ok", "alert", "intervention", "immediate_action")))
    for path in paths.values():
        print(f"  written          {path}")


def check_survey_files(out: Path, overwrite: bool) -> None:
    from ..reporting.survey_files import SURVEY_FILES

    for name in SURVEY_FILES.values():
        if (out / name).exists() and not overwrite:
            raise UsageError(f"{out / name} exists: replace it with --overwrite")


def check_piece_surveys(out: Path, overwrite: bool) -> None:
    """With --split-at-gaps: OUT/segments.csv and every OUT/piece<k>/ survey file, refused unless --overwrite."""
    from ..reporting.survey_files import SURVEY_FILES

    if (out / SURVEY_FILES["segments"]).exists() and not overwrite:
        raise UsageError(f"{out / SURVEY_FILES['segments']} exists: replace it with --overwrite")
    for directory in sorted(out.glob("piece*")) if out.is_dir() else []:
        check_directory("--out", directory)
        check_survey_files(directory, overwrite)


def survey_pieces(args, runs, pieces, out: Path) -> bool:
    """The survey of each piece into OUT/piece<k>/, and of all of them in OUT/segments.csv (a ``piece`` column
    added); every piece classified by the same limits (the recording's top speed, or as given). A piece with a
    failed segment is not surveyed (noted). Returns whether every piece was surveyed."""
    import pandas as pd

    from ..errors import RailmcError
    from ..io import atomic_output
    from ..reporting.survey import write_survey
    from ..reporting.survey_files import SURVEY_FILES
    from ..studies.line import line_profile

    surveyed = []
    for run, piece in zip(runs, pieces):
        k = piece.attrs["piece"]
        if not run.ok:
            print(f"note: piece {k} not surveyed: {len(run.failed)} of its segments failed")
            continue
        try:
            surveyed.append((k, line_profile(run.path)))
        except (RailmcError, ValueError, OSError) as exc:
            print(f"note: piece {k} not surveyed: {exc}")
    if not surveyed:
        raise UsageError("no piece of the line could be surveyed")
    fastest = max(surveyed, key=lambda item: top_speed(item[1]))
    limits = line_limits(fastest[1], args)
    # every piece by the limits of the whole line (its top speed), as given or as looked up
    chosen = {"limits": limits} if args.limits is not None else {"speed_kmh": limits.speed_kmh}
    tables = []
    for k, line in surveyed:
        try:
            paths = write_survey(line, out / f"piece{k}", overwrite=args.overwrite, risk=args.risk, **chosen)
        except (RailmcError, ValueError, TypeError, OSError) as exc:
            print(f"note: piece {k} not surveyed: {exc}")
            continue
        table = pd.read_csv(paths["segments"])
        table["piece"] = k
        tables.append(table)
        print(f"  piece {k:<10d} {len(table)} segments of {limits.std_segment_length:g} m: " + ", ".join(
            f"{(table['limit_class'] == c).sum()} {c}" for c in ("ok", "alert", "intervention", "immediate_action")))
        for name in paths.values():
            print(f"  written          {name}")
    if not tables:
        raise UsageError("no piece of the line could be surveyed")
    target = out / SURVEY_FILES["segments"]
    with atomic_output(target, overwrite=True) as tmp:
        pd.concat(tables, ignore_index=True).to_csv(tmp, index=False, na_rep="")
    print(f"  segments         {sum(len(t) for t in tables)} in {len(tables)} pieces, by the limits for "
          f"{limits.speed_kmh:g} km/h")
    print(f"  written          {target}")
    return len(tables) == len(pieces)


def check_draw_flags(args) -> None:
    """--samples, --property-uncertainty and --risk, refused in one line before any work."""
    from ..reporting.survey import check_risk

    if args.samples is not None and args.samples < 0:
        raise UsageError(f"--samples must be an integer >= 0, got {args.samples}")
    for flag, value in (("--property-uncertainty", args.property_uncertainty), ("--risk", args.risk)):
        if value is not None and not args.samples:
            raise UsageError(f"{flag} is for the posterior draws: give --samples K (K > 0) with it")
    try:
        check_risk(args.risk)
    except ValueError as exc:
        raise UsageError(f"--{exc}") from None


def cmd_survey(args) -> int:
    from .passes import cmd_survey_passes, is_manifest

    if is_manifest(args.recording):  # a manifest of repeated passes, fused by railmc.infer_passes
        return cmd_survey_passes(args)
    out = Path(args.out)
    store = Path(args.store) if args.store else out / "line.zarr"
    # everything that can be refused before the recording is read and any cluster starts
    check_inputs(args, args.recording)
    check_directory("--out", out)
    check_store("--store" if args.store else "--out", store, args)
    limits = survey_limits(args)  # a bad limits file or line speed
    check_draw_flags(args)
    history = SurveyHistory.from_args(args)  # --history: the database, the line's name, a pass already there
    if args.split_at_gaps:
        check_piece_surveys(out, args.overwrite)
    else:
        check_survey_files(out, args.overwrite)
    cluster_options(args)
    settings = line_settings(args, survey_channels(args))
    recording = read_recording_file(args, args.recording)
    check_channels_held(recording, settings)
    # and a top speed no band covers, before the line is inferred
    check_top_speed(max(recording, key=top_speed) if args.split_at_gaps else recording, limits, args)
    if history is not None:
        history.describe(recording, settings, args)  # the pass's date
    if args.split_at_gaps:
        pieces = inferable_pieces(recording, settings, args.recording)
        plausibility = check_pieces(args, pieces, settings)
        runs = run_pieces(args, pieces, store, settings, plausibility)
        print(f"railmc survey: {args.recording} ({len(recording)} pieces, {len(pieces)} inferred)")
        describe_pieces(runs, pieces)
        complete = survey_pieces(args, runs, pieces, out)
        code = 0 if complete and all(run.ok for run in runs) else 1
        return history.append(out, code) if history is not None else code
    plausibility = check_recording(args, recording, settings)
    run = run_line(args, store, "segments", infer_line_job(recording, store, settings, plausibility))
    print(f"railmc survey: {args.recording} ({recording.sizes['scan']} scans)")
    describe_line(run, store)
    paths, segment_length = write_line_survey(store, out, args)
    print_survey(paths, segment_length)
    return history.append(out, 0 if run.ok else 1, paths["segments"]) if history is not None else 0 if run.ok else 1


def report_line(args, t0: float) -> int:
    """``railmc report LINE.zarr``: the line's survey."""
    import time

    from ..reporting.survey import check_risk

    refuse_given(args, ("sensitivity", "roundoff"), "for a study's store; this is a line store")
    survey_limits(args)  # a bad limits file or line speed is refused before the line is read
    try:
        check_risk(args.risk)
    except ValueError as exc:
        raise UsageError(f"--{exc}") from None
    check_survey_files(Path(args.out), args.overwrite)
    survey = write_line_survey(args.store, args.out, args)
    print(f"railmc report: {args.store} (a line) -> {args.out} ({time.perf_counter() - t0:.1f} s)")
    print_survey(*survey)
    return 0


def run_line_study(args) -> int:
    """``railmc run LINE_STUDY.toml``: the simulated line's recording inferred into its store."""
    from ..errors import RailmcError
    from ..studies.line_study import load_line_study
    from ..studies.line_study import run_line_study as run_study

    refuse_given(args, ("perturb_measurement", "until", "max_tests"), "for Monte Carlo studies, not line studies")
    try:
        study = load_line_study(args.study)
    except RailmcError as exc:
        raise UsageError(str(exc)) from None
    store = Path(args.out) if args.out else Path(study.output)
    if args.out:
        study = study.model_copy(update={"output": str(store)})
    run = run_line(args, store, study.name, lambda **cluster: run_study(study, **cluster))
    print(f"railmc run {study.name}: a {study.line.length / 1e3:g} km line, recording {study.recording}")
    describe_line(run, store)
    return 0 if run.ok else 1
