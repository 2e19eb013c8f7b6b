"""``railmc survey PASSES.toml --out DIR``: repeated passes of one line, fused (:func:`railmc.infer_passes`).

The manifest (TOML) lists the passes, the first setting the frame::

    channels = ["bogie_acceleration"]      # optional: the channels stacked in every pass

    [[pass]]
    file = "2026-01-05.csv"                # the recording, relative to the manifest
    date = "2026-01-05"                    # optional: the pass's date (a label)
    name = "monday"                        # optional: default the file's stem
    vehicle = "car_a.toml"                 # optional: its believed vehicle (VehicleParams), else --vehicle's
    track = "track.toml"                   # optional: its believed track (TrackParams), else --track's

    [[pass]]
    file = "2026-02-05.csv"
    vehicle = "car_b.toml"

Every recording is read with the reading flags (``--speed-column``, ``--spacing``, ...) and
inferred together: the survey of the fused profile is written as a single recording's
(``segments.csv``, ``strip_map.png``, ``survey.md``, :func:`railmc.write_survey`, the line's
speed the fastest pass's), with ``passes.csv`` (each pass's offset, scale, noise, speed,
wheelbase and date), ``repeatability.csv`` (per segment, how the passes' own profiles agree:
:func:`railmc.quality.repeatability.pass_repeatability`, a section of ``survey.md``) and
``passes.nc`` (:func:`railmc.infer_passes`' whole result, with each pass's own profile).
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from ..reporting.repeatability import REPEATABILITY_FILE
from .common import UsageError, refuse_given

__all__ = ["MANIFEST_KEYS", "PASS_KEYS", "PASSES_FILES", "is_manifest", "read_manifest", "cmd_survey_passes"]

#: The manifest's top-level keys, and each ``[[pass]]``'s.
MANIFEST_KEYS = ("pass", "channels")
PASS_KEYS = ("file", "date", "name", "vehicle", "track")
#: The files a survey of passes writes beside the survey's own.
PASSES_FILES = {"passes": "passes.csv", "repeatability": REPEATABILITY_FILE, "result": "passes.nc"}
#: ``railmc survey``'s options that are for a single recording's line (on Dask, its store and history).
SINGLE_ONLY = ("store", "samples", "property_uncertainty", "risk", "split_at_gaps", "resume", "history", "line_name",
               "date", "vehicle_name", "replace", "scheduler", "workers", "connect_timeout", "segment_length",
               "overlap", "segment_start", "no_comb_alignment")


def is_manifest(path) -> bool:
    """Whether ``railmc survey``'s input is a manifest of passes (a ``.toml`` file)."""
    return Path(path).suffix.lower() == ".toml"


def _load(path: Path) -> dict:
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover - Python 3.10
        import tomli as tomllib
    if not path.is_file():
        raise UsageError(f"no such manifest: {str(path)!r}")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise UsageError(f"{path}: not a TOML manifest: {exc}") from None


def read_manifest(path) -> tuple[list[dict], list[str] | None]:
    """The passes of a manifest (each with its ``file``, ``name``, ``date``, ``vehicle``, ``track``; paths resolved
    against the manifest's folder) and its ``channels``; a bad manifest refused in one line naming the field."""
    path = Path(path)
    data = _load(path)
    unknown = [k for k in data if k not in MANIFEST_KEYS]
    if unknown:
        raise UsageError(f"{path}: unknown key(s) {unknown}; a manifest holds {list(MANIFEST_KEYS)}")
    passes = data.get("pass")
    if not isinstance(passes, list) or not passes or not all(isinstance(p, dict) for p in passes):
        raise UsageError(f"{path}: pass: give at least one [[pass]] table with its file")
    channels = data.get("channels")
    if channels is not None and (not isinstance(channels, list) or not channels
                                 or not all(isinstance(c, str) for c in channels)):
        raise UsageError(f"{path}: channels must be a list of channel names, got {channels!r}")
    out = []
    for i, entry in enumerate(passes):
        where = f"{path}: pass[{i}]"
        wrong = [k for k in entry if k not in PASS_KEYS]
        if wrong:
            raise UsageError(f"{where}: unknown key(s) {wrong}; a pass holds {list(PASS_KEYS)}")
        if not isinstance(entry.get("file"), str):
            raise UsageError(f"{where}.file: give the recording's file (a string), got {entry.get('file')!r}")
        resolved = {}
        for key in ("file", "vehicle", "track"):
            if key in entry:
                if not isinstance(entry[key], str):
                    raise UsageError(f"{where}.{key} must be a file name, got {entry[key]!r}")
                file = path.parent / entry[key]
                if not file.is_file():
                    raise UsageError(f"{where}.{key}: no such file: {str(file)!r}")
                resolved[key] = file
        name = entry.get("name", resolved["file"].stem)
        date = entry.get("date", "")
        if not isinstance(name, str) or not name:
            raise UsageError(f"{where}.name must be a non-empty string, got {name!r}")
        out.append({"file": resolved["file"], "name": name, "date": str(date), "vehicle": resolved.get("vehicle"),
                    "track": resolved.get("track")})
    names = [p["name"] for p in out]
    if len(set(names)) != len(names):
        raise UsageError(f"{path}: pass names must be distinct, got {names} (give each pass its name)")
    return out, channels


def _params(file, default, cls, where: str):
    from ..errors import DataFileError
    from ..io import read_params

    if file is None:
        return default
    try:
        return read_params(file, cls)
    except (DataFileError, ValueError, TypeError) as exc:
        raise UsageError(f"{where}: {exc}") from None


def cmd_survey_passes(args) -> int:
    """``railmc survey PASSES.toml --out DIR``."""
    import warnings

    import pandas as pd
    import xarray as xr

    from ..errors import ConvergenceWarning, RailmcError
    from ..inference.passes import infer_passes
    from ..io import atomic_output
    from ..params import TrackParams, VehicleParams
    from ..quality.repeatability import pass_repeatability
    from ..reporting.repeatability import repeatability_blocks
    from ..reporting.survey_report import write_survey
    from .line import (
        check_directory,
        check_survey_files,
        line_limits,
        print_survey,
        read_recording_file,
        survey_channels,
        survey_limits,
    )

    refuse_given(args, SINGLE_ONLY, "for a single recording's survey; a manifest of passes is fused in one process")
    out = Path(args.out)
    check_directory("--out", out)
    check_survey_files(out, args.overwrite)
    for name in PASSES_FILES.values():
        if (out / name).exists() and not args.overwrite:
            raise UsageError(f"{out / name} exists: replace it with --overwrite")
    survey_limits(args)  # a bad limits file or line speed, before any recording is read
    passes, channels = read_manifest(args.recording)
    flag_channels = survey_channels(args).get("channels")
    if flag_channels is not None and channels is not None and list(flag_channels) != list(channels):
        raise UsageError(f"--channels {','.join(flag_channels)} differs from the manifest's channels {channels}")
    channels = list(flag_channels) if flag_channels is not None else channels
    vehicle = _params(args.vehicle, VehicleParams(), VehicleParams, "--vehicle")
    track = _params(args.track, TrackParams(), TrackParams, "--track")
    vehicles = [_params(p["vehicle"], vehicle, VehicleParams, f"pass {p['name']}: vehicle") for p in passes]
    tracks = [_params(p["track"], track, TrackParams, f"pass {p['name']}: track") for p in passes]
    recordings = []
    for p in passes:
        recording = read_recording_file(args, p["file"])
        recordings.append(recording)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", ConvergenceWarning)
            fused = infer_passes(recordings, vehicles, tracks, channels=channels, names=[p["name"] for p in passes],
                                 dates=[p["date"] for p in passes], settling=args.settling, seed=args.seed)
    except (RailmcError, ValueError, TypeError) as exc:
        raise UsageError(str(exc)) from None
    for warning in caught:
        print(f"note: {warning.message}")
    speed = float(np.max(fused["speed"].values))
    line = xr.Dataset({"inferred_profile": fused["inferred_profile"],
                       "inferred_profile_std": fused["inferred_profile_std"],
                       "speed": ("x", np.full(fused.sizes["x"], speed), {"units": "m/s"})},
                      coords={"x": fused["x"]}, attrs={"settling_length": fused.attrs["settling_length"],
                                                      "channels": fused.attrs["channels"].replace(" ", ",")})
    limits = line_limits(line, args)
    given = args.limits is not None or args.line_speed_kmh is not None
    repeatability = pass_repeatability(fused, segment_length=limits.std_segment_length)
    try:
        paths = write_survey(line, out, limits=limits if given else None, overwrite=args.overwrite,
                             sections=repeatability_blocks(repeatability),
                             files=[PASSES_FILES["repeatability"], PASSES_FILES["passes"], PASSES_FILES["result"]])
    except (RailmcError, ValueError, TypeError, OSError) as exc:
        raise UsageError(str(exc)) from None
    table = pd.DataFrame({
        "pass": fused["pass"].values, "date": fused["date"].values, "file": [str(p["file"]) for p in passes],
        "offset_m": fused["offset"].values, "scale": fused["scale"].values,
        "alignment_correlation": fused["alignment_correlation"].values, "speed_kmh": 3.6 * fused["speed"].values,
        "wheelbase_m": fused["wheelbase"].values,
        **{f"noise_level_{c}": fused["noise_level_estimate"].sel(channel=c).values for c in fused["channel"].values},
    })
    with atomic_output(out / PASSES_FILES["passes"], overwrite=True) as tmp:
        table.to_csv(tmp, index=False)
    with atomic_output(out / PASSES_FILES["repeatability"], overwrite=True) as tmp:
        repeatability.to_csv(tmp, index=False, float_format="%.4f")
    with atomic_output(out / PASSES_FILES["result"], overwrite=True) as tmp:
        fused.to_netcdf(tmp)
    print(f"railmc survey: {args.recording} ({len(passes)} passes fused, {fused.attrs['iterations']} iterations, "
          f"{fused.attrs['wall_time']:.1f} s)")
    for i, name in enumerate(fused["pass"].values):
        print(f"  {name:<16} offset {float(fused['offset'][i]):.3f} m, scale {float(fused['scale'][i]):.6f}, "
              f"{3.6 * float(fused['speed'][i]):.0f} km/h, Lb {float(fused['wheelbase'][i]):g} m, correlation "
              f"{float(fused['alignment_correlation'][i]):.3f}")
    print_survey(paths, limits.std_segment_length)
    print(f"  written          {out / PASSES_FILES['passes']}")
    print(f"  written          {out / PASSES_FILES['result']}")
    return 0 if fused.attrs["converged"] else 1
