"""``railmc calibrate``: a recording's sensors, odometer and model from a reference section of known geometry."""
from __future__ import annotations

from pathlib import Path

from .common import UsageError, finite, given, positive

#: read_recording's keywords given by options of ``railmc calibrate`` (the columns' are ``--<role>-column``).
CALIBRATE_READING = ("units", "logger")


def add_parser(sub) -> None:
    from ..inference.calibration import CANDIDATE_PROPERTIES, OFFSET_STD, SCALE_STD

    p = sub.add_parser("calibrate", help="calibrate a recording's sensors, odometer and model on a reference section")
    p.add_argument("recording", help="a recording (.csv, .parquet or .nc) running over the reference section")
    p.add_argument("--reference", required=True, metavar="REF.csv",
                   help="the reference's longitudinal level: CSV of columns x (m, its own chainage) and elevation "
                        "(m; '# units: x=m; elevation=mm' before the header for mm or km)")
    p.add_argument("--out", required=True, metavar="CALIBRATION.toml",
                   help="the calibration (TOML, for survey/infer --calibration); its report beside it (.md)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out and its report")
    p.add_argument("--properties", default=None, metavar="NAME,...",
                   help="vehicle and track properties estimated, comma-separated, or 'none' (default: chosen by "
                        f"sensitivity among {','.join(CANDIDATE_PROPERTIES)})")
    p.add_argument("--channels", default=None, metavar="CHANNEL,...",
                   help="the recording's channels fitted, each with its gain and bias (default every channel it "
                        "holds)")
    p.add_argument("--odometer-scale", type=positive, default=None, metavar="S",
                   help="the believed odometer scale: chainage = offset + scale x recorded position (default 1)")
    p.add_argument("--odometer-offset", type=finite, default=None, metavar="METRES",
                   help="the believed odometer offset (m, default 0: the recording's positions are the reference's "
                        "chainage)")
    p.add_argument("--scale-std", type=positive, default=None, metavar="FRACTION",
                   help=f"the prior std of the odometer's scale, relative (default {SCALE_STD:g})")
    p.add_argument("--offset-std", type=positive, default=None, metavar="METRES",
                   help=f"the prior std of the odometer's offset (m, default {OFFSET_STD:g})")
    p.add_argument("--vehicle", default=None, help="the believed car (TOML, VehicleParams fields; default the paper's)")
    p.add_argument("--track", default=None, help="the believed track (TOML, TrackParams fields; default the paper's)")
    p.add_argument("--time-column", default=None, help="recording: time column (default time)")
    p.add_argument("--acceleration-column", default=None, help="recording: acceleration column (default acceleration)")
    p.add_argument("--speed-column", default=None, help="recording: speed column (default speed, if present)")
    p.add_argument("--position-column", default=None, help="recording: position column, instead of a speed")
    from .line import logger_option, units_option

    units_option(p)
    logger_option(p)
    p.set_defaults(func=cmd_calibrate)


def report_path(out) -> Path:
    """The calibration report written beside ``--out``: the same name, ``.md``."""
    return Path(out).with_suffix(".md")


def cmd_calibrate(args) -> int:
    from ..errors import DataFileError
    from ..inference import calibration
    from ..io import read_params, read_reference
    from ..params import TrackParams, VehicleParams
    from ..recording import read_recording

    out = Path(args.out)
    if out.suffix.lower() != ".toml":
        raise UsageError(f"--out {args.out}: a calibration is a TOML file (.toml)")
    report = report_path(out)
    inputs = {Path(p).resolve() for p in (args.recording, args.reference)}
    for target in (out, report):
        if target.resolve() in inputs:
            raise UsageError(f"--out {args.out}: would replace the input {target}")
        if target.is_dir():
            raise UsageError(f"--out {args.out}: {target} is a directory")
        if target.exists() and not args.overwrite:
            raise UsageError(f"{target} exists: replace it with --overwrite")
    if args.properties is None:
        properties = None
    elif args.properties.strip().lower() == "none":
        properties = []
    else:
        properties = [p.strip() for p in args.properties.split(",") if p.strip()]
    channels = None if args.channels is None else [c.strip() for c in args.channels.split(",") if c.strip()]
    try:
        x, elevation = read_reference(args.reference)
        vehicle = read_params(args.vehicle, VehicleParams) if args.vehicle else VehicleParams()
        track = read_params(args.track, TrackParams) if args.track else TrackParams()
    except (DataFileError, ValueError, FileNotFoundError) as exc:
        raise UsageError(str(exc)) from None
    options: dict = dict(time=args.time_column or "time", acceleration=args.acceleration_column or "acceleration")
    if args.speed_column:
        options["speed"] = args.speed_column
    if args.position_column:
        options["position"] = args.position_column
    options.update({name: getattr(args, name) for name in CALIBRATE_READING if given(args, name)})
    priors = {name: getattr(args, name) for name in ("odometer_scale", "odometer_offset", "scale_std", "offset_std")
              if getattr(args, name) is not None}
    try:
        recording = read_recording(args.recording, **options)
        found = calibration.calibrate(recording, (x, elevation), vehicle, track, properties, channels=channels,
                                      reference_name=Path(args.reference).name, **priors)
    except (DataFileError, ValueError, TypeError, FileNotFoundError) as exc:
        raise UsageError(str(exc)) from None
    # both files or neither: the report first, then the calibration (a failure removes the report again)
    found.write_report(report, overwrite=args.overwrite)
    try:
        found.to_toml(out, overwrite=args.overwrite)
    except BaseException:
        report.unlink(missing_ok=True)
        raise
    print(f"railmc calibrate: {args.recording} on {args.reference}")
    print(found.table())
    print(f"  written          {out}")
    print(f"  written          {report}")
    return 0
