"""The ``railmc`` command line: one sub-command a job.

Bad input is refused with exit status 2 and one line on stderr naming the field, file or
flag; nothing is written over an existing path without ``--overwrite`` (and never over a
job's own input); Ctrl-C stops with exit status 130 and one line saying what was kept.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130


class UsageError(Exception):
    """Bad input from the user: reported on stderr with exit status 2."""


class Interrupted(Exception):
    """Ctrl-C, with the line that says what was kept."""


class _Parser(argparse.ArgumentParser):
    """argparse with its errors on one line (no usage block), exit status 2."""

    def error(self, message):
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}")
    return value


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None


def _speeds(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a speed in km/h or speeds separated by commas, got {text!r}") from None
    if not values:
        raise argparse.ArgumentTypeError(f"must be a speed in km/h or speeds separated by commas, got {text!r}")
    return values


def _sim_params(args, length: float | None = None):
    from .params import SimulationParams, SpeedProfile

    speeds = args.speed_kmh
    if speeds is None:
        return SimulationParams()
    speeds = speeds if isinstance(speeds, list) else [speeds]
    bad = [v for v in speeds if not (math.isfinite(v) and v > 0)]
    if bad:
        raise UsageError(f"--speed-kmh must be finite speeds > 0 km/h, got {bad[0]:g} km/h")
    if len(speeds) == 1:
        return SimulationParams.from_kmh(speeds[0])
    # several speeds: knots spread evenly over the profiled section, linear between them
    knots = np.linspace(0.0, float(length), len(speeds))
    return SimulationParams(speed=SpeedProfile.from_kmh("position", knots, speeds))


def _check_out(path, overwrite: bool, protect=()):
    from .io import check_output_path

    try:
        check_output_path(path, overwrite=overwrite, protect=protect)
    except FileExistsError as exc:
        raise UsageError(str(exc)) from None


#: Suffixes of recording files (``railmc simulate --out`` writes one, ``infer`` and ``survey`` read one).
RECORDING_SUFFIXES = (".csv", ".parquet")


def _is_recording_file(path) -> bool:
    """A recording by its suffix (.csv, .parquet), or a NetCDF file that is not a railmc simulation."""
    suffix = Path(path).suffix.lower()
    if suffix in RECORDING_SUFFIXES:
        return True
    if suffix == ".nc" and Path(path).is_file():
        import xarray as xr

        try:
            with xr.open_dataset(path, engine="netcdf4") as ds:
                return "sim" not in ds.attrs
        except Exception:
            return False
    return False


def cmd_simulate(args) -> int:
    from .inference.measurement import add_noise
    from .model.irregularity import fra_profile
    from .params import check_fraction
    from .simulation import simulate

    recording = args.out is not None and Path(args.out).suffix.lower() in RECORDING_SUFFIXES
    try:
        noise = check_fraction("--noise", args.noise)
        if args.out and recording:
            if Path(args.out).exists() and not args.overwrite:
                raise UsageError(f"{args.out} exists: replace it with --overwrite")
        elif args.out:
            _check_out(args.out, args.overwrite)
        sim = _sim_params(args, args.length)
        profile = fra_profile(args.length, track_class=args.track_class, seed=args.seed)
        t0 = time.perf_counter()
        ds = simulate(profile, sim=sim, method=args.method)
        wall = time.perf_counter() - t0
        if noise > 0:
            ds = add_noise(ds, level=noise, seed=args.seed)
    except (ValueError, TypeError) as exc:
        raise UsageError(str(exc)) from None
    ds.attrs.update(track_class=args.track_class, profile_seed=args.seed)
    if args.out and recording:
        from .recording import write_recording

        write_recording(ds, args.out, overwrite=args.overwrite)
    elif args.out:
        from .io import write_dataset

        write_dataset(ds, args.out, overwrite=args.overwrite)
    acc = ds["bogie_acceleration"].values
    force = ds["contact_force"].values
    prof = ds["profile"].values
    speed = (f"{sim.speed_kmh:g} km/h" if not sim.varies else
             f"{3.6 * sim.speed.minimum:g}..{3.6 * sim.speed.maximum:g} km/h")
    print(f"railmc simulate: FRA class {args.track_class}, {args.length:g} m profile (seed {args.seed}), "
          f"{speed}, method {args.method}" + (f", noise {100 * noise:g} %" if noise else ""))
    print(f"  scans            {ds.sizes['scan']} ({ds['x'].values[0]:.2f} m to {ds['x'].values[-1]:.2f} m, dt {sim.dt} s)")
    if recording:
        print("  recording        time (s), acceleration (m s-2, the leading bogie's), speed (m/s)")
    print(f"  profile          std {1e3 * prof.std():.2f} mm, range {1e3 * prof.min():.2f} .. {1e3 * prof.max():.2f} mm")
    print(f"  bogie accel.     rms {np.sqrt(np.mean(acc ** 2)):.4f} m/s^2, peak {np.abs(acc).max():.4f} m/s^2")
    print(f"  contact force    {force.min() / 1e3:.1f} .. {force.max() / 1e3:.1f} kN (static {force[0].mean() / 1e3:.1f} kN)")
    if ds.attrs["contact_tension_scans"]:
        print(f"  warning          the contact force is negative at {ds.attrs['contact_tension_scans']} scan(s) "
              f"(min {ds.attrs['min_contact_force'] / 1e3:.1f} kN): the linear contact lets the wheel pull the rail")
    print(f"  wall time        {wall:.2f} s")
    if args.out:
        print(f"  written          {args.out}")
    return 0


@contextmanager
def _progress(description: str, failed: bool = False):
    """A rich progress bar on stderr (off when stderr is not a terminal): yields (progress, task)."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    columns = [TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn()]
    if failed:
        columns.append(TextColumn("{task.fields[failed]} failed"))
    with Progress(*columns, TimeRemainingColumn(), console=Console(stderr=True), transient=True,
                  disable=not sys.stderr.isatty()) as prog:
        yield prog, prog.add_task(description, total=None, failed=0)


def _load_study(path):
    from .studies.spec import StudyError, load_study

    try:
        return load_study(path)
    except StudyError as exc:
        raise UsageError(str(exc)) from None


def _method_options(args) -> dict:
    """The options of ``railmc infer`` that the chosen method takes; refuse the others."""
    options = {}
    if args.evaluator is not None:
        options["evaluator"] = args.evaluator
    if args.channels is not None:
        options["channels"] = [c.strip() for c in args.channels.split(",") if c.strip()]
    if args.ends is not None:
        options["ends"] = args.ends
    if args.regularisation is not None:
        try:
            options["regularisation"] = float(args.regularisation)
        except ValueError:
            options["regularisation"] = args.regularisation
    given = {"--evaluator": "evaluator", "--channels": "channels", "--ends": "ends",
             "--regularisation": "regularisation"}
    allowed = {"ce": {"evaluator"}, "least_squares": {"channels", "ends", "regularisation"}, "double_integration": set()}
    wrong = [flag for flag, name in given.items() if name in options and name not in allowed[args.method]]
    if wrong:
        raise UsageError(f"{', '.join(wrong)} not taken by --method {args.method}")
    return options


def cmd_infer(args) -> int:
    if _is_recording_file(args.simulation):
        return _infer_recording(args)
    if args.vehicle or args.track:
        raise UsageError("--vehicle and --track are for recordings; a simulation carries its own model")
    from .inference import DEFAULT_PROPERTIES, add_noise, infer, perturb
    from .io import read_dataset
    from .params import check_fraction
    from .seeding import PURPOSES, child_seed
    from .simulation import params_from_attrs

    try:
        noise = check_fraction("--noise", args.noise)
        uncertainty = check_fraction("--uncertainty", args.uncertainty, high_open=True)
        if args.out:
            _check_out(args.out, args.overwrite, protect=(args.simulation,))
        sim_ds = read_dataset(args.simulation)
        vehicle, track, contact, sim = params_from_attrs(sim_ds.attrs)
        seeds = {purpose: child_seed(args.seed, key) for purpose, key in PURPOSES.items()}
        measured = add_noise(sim_ds, level=noise, seed=seeds["noise"]) if noise > 0 else sim_ds
        properties = tuple(args.properties.split(",")) if args.properties else DEFAULT_PROPERTIES
        believed_vehicle, believed_track, drawn = perturb(vehicle, track, uncertainty, properties,
                                                          seed=seeds["properties"])
        options = _method_options(args)
        with _progress("CE phases" if args.method == "ce" else "inference") as (prog, task):
            result = infer(measured, method=args.method, vehicle=believed_vehicle, track=believed_track,
                           contact=contact, seed=seeds["ce" if args.method == "ce" else "posterior"],
                           progress=lambda done, total: prog.update(task, completed=done, total=total), **options)
    except (ValueError, TypeError, KeyError) as exc:
        raise UsageError(str(exc)) from None
    result["property_value"] = drawn
    result.attrs.update(noise_level=noise, uncertainty_level=uncertainty, seed=args.seed)
    if args.out:
        from .io import write_dataset

        write_dataset(result, args.out, overwrite=args.overwrite)
    how = f"evaluator {result.attrs['evaluator']}" if args.method == "ce" else f"method {args.method}"
    print(f"railmc infer: {args.simulation}, noise {100 * noise:g} %, uncertainty "
          f"{100 * uncertainty:g} %, seed {args.seed}, {how}")
    if "ssd_error" in result:
        print(f"  SSD error        {float(result['ssd_error']):.4g} mm^2/m")
        print(f"  RMS error        {float(result['rms_error']):.4g} mm (drift {float(result['drift']):.3g} mm/m, "
              f"detrended RMS {float(result['rms_detrended']):.4g} mm)")
        print(f"  D1 (3-25 m) SD   {float(result['D1_error_std']):.4g} mm of error")
    if args.method == "ce":
        it = result["phase_iterations"].values
        print(f"  phases           {result.sizes['phase']} ({int(result['phase_converged'].sum())} converged, "
              f"{int((~result['phase_converged']).sum())} capped)")
        print(f"  iterations       {it.sum()} in all, {it.mean():.1f} per phase (min {it.min()}, max {it.max()})")
    elif args.method == "least_squares":
        first, last = result.attrs["first_profile_scan"], result.attrs["last_profile_scan"]
        std = 1e3 * result["inferred_profile_std"].values[first:last + 1]
        print(f"  channels         {result.attrs['channels']}; ends {result.attrs['ends']}")
        print(f"  weight           {float(result['regularisation_weight']):.4g} ({result.attrs['regularisation']}); "
              f"noise {', '.join(f'{100 * v:.2f} %' for v in result['noise_level_estimate'].values)} (estimated)")
        print(f"  posterior std    median {np.median(std):.3g} mm, last scan {std[-1]:.3g} mm")
    print(f"  wall time        {result.attrs['wall_time']:.2f} s")
    if args.out:
        print(f"  written          {args.out}")
    return 0


def _read_recording(args):
    from .errors import DataFileError
    from .recording import read_recording

    options = dict(time=args.time_column, acceleration=args.acceleration_column,
                   acceleration_units=args.acceleration_units, spacing=args.spacing)
    if args.speed_column:
        options["speed"] = args.speed_column
    if args.position_column:
        options["position"] = args.position_column
    try:
        return read_recording(args.simulation if hasattr(args, "simulation") else args.recording, **options)
    except (DataFileError, ValueError, TypeError) as exc:
        raise UsageError(str(exc)) from None


def _line_settings(args):
    from .errors import DataFileError
    from .io import read_params
    from .params import TrackParams, VehicleParams
    from .studies.line import LineSettings

    try:
        vehicle = read_params(args.vehicle, VehicleParams) if args.vehicle else VehicleParams()
        track = read_params(args.track, TrackParams) if args.track else TrackParams()
        options = {name: getattr(args, name) for name in ("segment_length", "overlap", "settling")
                   if getattr(args, name) is not None}
        return LineSettings(vehicle=vehicle, track=track, seed=args.seed, **options)
    except (DataFileError, ValueError, TypeError) as exc:
        raise UsageError(str(exc)) from None


def _run_line(args, store, description: str, job):
    """Run ``job`` (an infer_line-like call taking the cluster options) with progress, Ctrl-C and errors handled."""
    from .errors import RailmcError

    try:
        with _progress(description, failed=True) as (prog, task):
            run = job(scheduler=args.scheduler, workers=args.workers, resume=args.resume, overwrite=args.overwrite,
                      connect_timeout=args.connect_timeout,
                      progress=lambda done, failed, total: prog.update(task, completed=done, total=total,
                                                                       failed=failed),
                      on_start=lambda link: print(f"Dask dashboard: {link}", flush=True))
    except KeyboardInterrupt:
        raise Interrupted(_stored_line(store, "segments")) from None
    except (RailmcError, ValueError, TypeError, OSError) as exc:
        raise UsageError(str(exc)) from None
    for note in run.notes:
        print(f"note: {note}")
    return run


def _infer_line_job(recording, store, settings):
    from .studies.line import infer_line

    return lambda **cluster: infer_line(recording, store, settings=settings, **cluster)


def _describe_line(run, store) -> None:
    from .studies.line import open_line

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


def _infer_recording(args) -> int:
    if args.out is None or Path(args.out).suffix != ".zarr":
        raise UsageError("a recording is inferred into a line store: give --out LINE.zarr")
    if args.method != "least_squares" or args.uncertainty or args.properties:
        raise UsageError("a recording is inferred by least squares with the given --vehicle and --track; "
                         "--method, --uncertainty and --properties are for simulations")
    recording = _read_recording(args)
    settings = _line_settings(args)
    run = _run_line(args, args.out, "segments", _infer_line_job(recording, args.out, settings))
    print(f"railmc infer: {args.simulation} (a recording, {recording.sizes['scan']} scans, "
          f"{recording.attrs.get('scan_spacing', float('nan')):.4g} m apart)")
    _describe_line(run, args.out)
    return 0 if run.ok else 1


def _survey_limits(args):
    from .errors import DataFileError
    from .inference.quality import quality_limits

    if args.limits is None and args.line_speed_kmh is None:
        return None
    try:
        return quality_limits(args.line_speed_kmh or 150.0, args.limits)
    except (DataFileError, ValueError) as exc:
        raise UsageError(str(exc)) from None


def _write_survey(store, out, args) -> dict:
    from .errors import RailmcError
    from .reporting.survey import write_survey
    from .studies.line import line_profile

    try:
        line = line_profile(store)
        limits = _survey_limits(args)
        return write_survey(line, out, limits=limits, overwrite=args.overwrite)
    except (RailmcError, ValueError, TypeError, OSError) as exc:
        raise UsageError(str(exc)) from None


def _print_survey(paths) -> None:
    import pandas as pd

    table = pd.read_csv(paths["segments"])
    counts = table["limit_class"].value_counts()
    print(f"  segments         {len(table)} of 200 m: " + ", ".join(
        f"{counts.get(c, 0)} {c}" for c in ("ok", "alert", "intervention", "immediate_action")))
    for name, path in paths.items():
        print(f"  written          {path}")


def cmd_survey(args) -> int:
    out = Path(args.out)
    store = Path(args.store) if args.store else out / "line.zarr"
    for name in ("segments.csv", "strip_map.png", "survey.md"):
        if (out / name).exists() and not args.overwrite:
            raise UsageError(f"{out / name} exists: replace it with --overwrite")
    recording = _read_recording(args)
    settings = _line_settings(args)
    run = _run_line(args, store, "segments", _infer_line_job(recording, store, settings))
    print(f"railmc survey: {args.recording} ({recording.sizes['scan']} scans)")
    _describe_line(run, store)
    paths = _write_survey(store, out, args)
    _print_survey(paths)
    return 0 if run.ok else 1


def _stored_line(path, what: str = "cases") -> str:
    from .studies.store import count_status

    try:
        if what == "segments":
            from .studies.line import open_line

            status = [str(v) for v in open_line(path)["status"].values]
            counts = {"ok": status.count("ok"), "other": len(status) - status.count("ok")}
        else:
            counts = count_status(path)
    except Exception:  # the store was not created yet
        return f"interrupted before {path} was created: nothing written"
    total = sum(counts.values())
    return f"interrupted: {counts['ok']} of {total} {what} stored in {path}; continue with --resume"


def _run_line_study(args) -> int:
    from .errors import RailmcError
    from .studies.line_study import load_line_study, run_line_study

    try:
        study = load_line_study(args.study)
    except RailmcError as exc:
        raise UsageError(str(exc)) from None
    store = Path(args.out) if args.out else Path(study.output)
    if args.out:
        study = study.model_copy(update={"output": str(store)})
    run = _run_line(args, store, study.name, lambda **cluster: run_line_study(study, **cluster))
    print(f"railmc run {study.name}: a {study.line.length / 1e3:g} km line, recording {study.recording}")
    _describe_line(run, store)
    return 0 if run.ok else 1


def cmd_run(args) -> int:
    from .errors import RailmcError
    from .studies.line_study import is_line_study
    from .studies.runner import describe, run_study

    if is_line_study(args.study):
        if args.perturb_measurement:
            raise UsageError("--perturb-measurement is for Monte Carlo studies, not line studies")
        return _run_line_study(args)
    study = _load_study(args.study)
    out = Path(args.out) if args.out else study.output_path
    try:
        with _progress(study.name, failed=True) as (prog, task):
            run = run_study(study, scheduler=args.scheduler, workers=args.workers, resume=args.resume,
                            out=out, overwrite=args.overwrite, perturbation=args.perturb_measurement,
                            connect_timeout=args.connect_timeout,
                            progress=lambda done, failed, total: prog.update(task, completed=done, total=total,
                                                                             failed=failed),
                            on_start=lambda link: print(f"Dask dashboard: {link}", flush=True))
    except KeyboardInterrupt:
        raise Interrupted(_stored_line(out)) from None
    except (RailmcError, ValueError, TypeError, OSError) as exc:
        raise UsageError(str(exc)) from None
    for note in run.notes:
        print(f"note: {note}")
    print(describe(run, study))
    return 0 if run.ok else 1


def cmd_sensitivity(args) -> int:
    from .errors import RailmcError
    from .studies.sensitivity import open_sensitivity, run_sensitivity

    study = _load_study(args.study)
    t0 = time.perf_counter()
    try:
        with _progress("sensitivity tasks") as (prog, task):
            path = run_sensitivity(study, scheduler=args.scheduler, workers=args.workers, out=args.out,
                                   connect_timeout=args.connect_timeout,
                                   progress=lambda done, total: prog.update(task, completed=done, total=total),
                                   overwrite=args.overwrite)
    except KeyboardInterrupt:
        raise Interrupted("interrupted: the sensitivity store is written only when complete; nothing written") from None
    except (RailmcError, ValueError, TypeError, OSError) as exc:
        raise UsageError(str(exc)) from None
    ds = open_sensitivity(path)
    order = np.argsort(ds["oat_rank"].values)
    print(f"railmc sensitivity {study.name}: {time.perf_counter() - t0:.1f} s -> {path}")
    print(f"  one-at-a-time, +/-{100 * ds.attrs['step']:g} % (normalised RMS change of the bogie acceleration):")
    for k in order[:10]:
        p = ds["property"].values[k]
        print(f"    {int(ds['oat_rank'].values[k]):2d}. {p:6s} ({ds['owner'].values[k]:7s}) "
              f"{ds['oat_rms_difference'].sel(property=p).mean().item():.4f}  elasticity "
              f"{ds['oat_elasticity'].sel(property=p).item():+.3f}")
    print(f"  Sobol indices within +/-{100 * ds.attrs['level']:g} % (N = {ds.attrs['n_samples']}):")
    for p in ds["sobol_property"].values:
        sp = ds.sel(sobol_property=p)
        print(f"    {p:6s} S1 {sp['sobol_S1'].item():+.3f} +/- {sp['sobol_S1_conf'].item():.3f}   "
              f"ST {sp['sobol_ST'].item():.3f} +/- {sp['sobol_ST_conf'].item():.3f}")
    return 0


def _is_line_store(path) -> bool:
    import xarray as xr

    try:
        with xr.open_zarr(path, consolidated=False) as ds:
            return "line_store_version" in ds.attrs
    except Exception:
        return False


def cmd_report(args) -> int:
    from .errors import RailmcError
    from .reporting.report import write_report

    t0 = time.perf_counter()
    if _is_line_store(args.store):
        paths = _write_survey(args.store, args.out, args)
        print(f"railmc report: {args.store} (a line) -> {args.out} ({time.perf_counter() - t0:.1f} s)")
        _print_survey(paths)
        return 0
    try:
        path = write_report(args.store, args.out, sensitivity=args.sensitivity, roundoff=args.roundoff)
    except KeyboardInterrupt:
        raise Interrupted(f"interrupted: the report is moved into {args.out} only when complete; nothing written") from None
    except (RailmcError, ValueError, OSError) as exc:
        raise UsageError(str(exc)) from None
    print(f"railmc report: {args.store} -> {path} ({time.perf_counter() - t0:.1f} s)")
    return 0


#: Relative perturbation of the measurement in the round-off run of ``railmc reproduce``.
ROUNDOFF_PERTURBATION = 1e-12


def cmd_reproduce(args) -> int:
    """Run a study, its round-off twin, its sensitivity and its report, replacing earlier ones."""
    study = _load_study(args.study)
    common = ["--workers", str(args.workers)] if args.workers else []
    if args.scheduler:
        common = ["--scheduler", args.scheduler]
    store = study.output_path
    roundoff = store.with_name(f"{store.stem}_roundoff.zarr")
    status = main(["run", args.study, "--overwrite", *common])
    if status in (EXIT_USAGE, EXIT_INTERRUPTED):
        return status
    steps = [["run", args.study, "--overwrite", "--out", str(roundoff),
              "--perturb-measurement", repr(ROUNDOFF_PERTURBATION), *common],
             ["sensitivity", args.study, "--overwrite", *common],
             ["report", str(store), "--out", args.out or str(store.parent), "--roundoff", str(roundoff)]]
    for step in steps:
        code = main(step)
        if code not in (0, 1):
            return code
    return status


def build_parser() -> argparse.ArgumentParser:
    from . import __version__
    from .params import ENDS, EVALUATORS, METHODS, SIMULATION_METHODS

    parser = _Parser(prog="railmc", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"railmc {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    def cluster_args(p, store: str):
        p.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler (default: a local cluster)")
        p.add_argument("--workers", type=_positive_int, default=None,
                       help="worker processes of the local cluster (default: cores)")
        p.add_argument("--connect-timeout", type=_number, default=10.0, metavar="SECONDS",
                       help="how long to wait for --scheduler (default 10 s)")
        p.add_argument("--overwrite", action="store_true", help="replace an existing store")
        p.add_argument("--out", default=None, help=f"the store (.zarr); default {store}")

    p = sub.add_parser("simulate", help="simulate the car over a random FRA profile")
    p.add_argument("--track-class", type=int, default=4, help="FRA track class 1..6 (default 4)")
    p.add_argument("--length", type=_number, default=50.0, help="profile length (m, default 50)")
    p.add_argument("--seed", type=int, default=0, help="profile seed (default 0)")
    p.add_argument("--method", choices=SIMULATION_METHODS, default=SIMULATION_METHODS[0])
    p.add_argument("--speed-kmh", type=_speeds, default=None,
                   help="vehicle speed (km/h), default 150; several (e.g. 110,150,120): a speed varying linearly "
                        "between them, spread evenly over the profile")
    p.add_argument("--noise", type=_number, default=0.0, help="sensor noise level of the written channels (default 0)")
    p.add_argument("--out", default=None, help="output file: .nc (NetCDF) or .zarr (a dataset), or .csv or "
                                               ".parquet (a recording: time, acceleration, speed)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output")
    p.set_defaults(func=cmd_simulate)

    def recording_args(p):
        p.add_argument("--vehicle", default=None, help="the car's properties (TOML, VehicleParams fields; default the paper's)")
        p.add_argument("--track", default=None, help="the track's properties (TOML, TrackParams fields; default the paper's)")
        p.add_argument("--time-column", default="time", help="recording: time column (default time)")
        p.add_argument("--acceleration-column", default="acceleration", help="recording: acceleration column")
        p.add_argument("--speed-column", default=None, help="recording: speed column (default speed, if present)")
        p.add_argument("--position-column", default=None, help="recording: position column, instead of a speed")
        p.add_argument("--acceleration-units", default=None, help="recording: 'm s-2' or 'g' (default: the file's)")
        p.add_argument("--spacing", type=_number, default=None, help="recording: scan spacing (m; default speed x dt)")
        p.add_argument("--segment-length", type=_number, default=None, help="line: segment length (m, default 600)")
        p.add_argument("--overlap", type=_number, default=None, help="line: overlap of segments (m, default 2 x settling)")
        p.add_argument("--settling", type=_number, default=None,
                       help="line: each segment's first metres, not inferred (default 60)")
        p.add_argument("--resume", action="store_true", help="line: run only the segments of the store not yet ok")
        p.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler (default: a local cluster)")
        p.add_argument("--workers", type=_positive_int, default=None, help="worker processes of the local cluster")
        p.add_argument("--connect-timeout", type=_number, default=10.0, metavar="SECONDS",
                       help="how long to wait for --scheduler (default 10 s)")

    p = sub.add_parser("infer", help="infer the profile from a simulation's or a recording's bogie acceleration")
    p.add_argument("simulation", help="output of 'railmc simulate' (.nc or .zarr), or a recording (.csv, .parquet, "
                                      ".nc): a recording is inferred segment by segment on Dask into --out LINE.zarr")
    p.add_argument("--noise", type=_number, default=0.03, help="noise level (fraction of the signal's std, default 0.03)")
    p.add_argument("--uncertainty", type=_number, default=0.0, help="relative std of the drawn properties (default 0)")
    p.add_argument("--properties", default=None, help="comma-separated properties to draw (default the eight of the paper)")
    p.add_argument("--method", choices=METHODS, default=METHODS[0],
                   help=f"inference method (default {METHODS[0]}; 'ce' is the paper's)")
    p.add_argument("--evaluator", choices=EVALUATORS, default=None,
                   help="ce: how the CE evaluates its candidates (default superposition)")
    p.add_argument("--channels", default=None,
                   help="least_squares: comma-separated channels to stack (default bogie_acceleration)")
    p.add_argument("--ends", choices=ENDS, default=None,
                   help="least_squares: 'open' (default) or 'known' (the flat lead-out as known: optimistic)")
    p.add_argument("--regularisation", default=None,
                   help="least_squares: ml (default), gcv, discrepancy, or a number")
    p.add_argument("--seed", type=int, default=0, help="root seed of noise, property draws and the method (default 0)")
    p.add_argument("--out", default=None, help="output file, .nc or .zarr (for a recording: the line store, .zarr)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output (never the input)")
    recording_args(p)
    p.set_defaults(func=cmd_infer)

    p = sub.add_parser("survey", help="a recording's track-quality map: infer the line on Dask, classify its segments")
    p.add_argument("recording", help="a recording (.csv, .parquet or .nc: time, acceleration, speed or position)")
    p.add_argument("--out", required=True, help="output directory: segments.csv, strip_map.png, survey.md")
    p.add_argument("--store", default=None, help="the line store (default OUT/line.zarr)")
    p.add_argument("--limits", default=None, help="a limits file (TOML, as railmc's track_quality_limits.toml)")
    p.add_argument("--line-speed-kmh", type=_number, default=None,
                   help="the line speed the limits are taken for (default the recording's top speed)")
    p.add_argument("--seed", type=int, default=0, help="root seed of the posterior samples (default 0)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing store and survey files")
    recording_args(p)
    p.set_defaults(func=cmd_survey)

    p = sub.add_parser("run", help="run a Monte Carlo study file on Dask")
    p.add_argument("study", help="study definition (.toml), e.g. studies/quick.toml")
    p.add_argument("--resume", action="store_true", help="run only the cases of the store that are not ok")
    p.add_argument("--perturb-measurement", type=_number, default=0.0, metavar="FRACTION",
                   help="perturb every measurement by this fraction of its std (1e-12: a round-off twin)")
    cluster_args(p, "the study's output")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("sensitivity", help="sensitivity of the bogie signal to every property (one-at-a-time and Sobol)")
    p.add_argument("study", help="study definition (.toml) with an optional [sensitivity] table")
    cluster_args(p, "<study output>_sensitivity.zarr")
    p.set_defaults(func=cmd_sensitivity)

    p = sub.add_parser("report", help="figures, tables and report.md/report.html from a study's store, or a "
                                      "line store's survey")
    p.add_argument("store", help="a study's store (.zarr), as written by 'railmc run', or a line store")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--limits", default=None, help="line: a limits file (TOML)")
    p.add_argument("--line-speed-kmh", type=_number, default=None, help="line: the speed the limits are taken for")
    p.add_argument("--overwrite", action="store_true", help="line: replace existing survey files")
    p.add_argument("--sensitivity", default=None,
                   help="sensitivity store (default: <store stem>_sensitivity.zarr beside the store, if any)")
    p.add_argument("--roundoff", default=None,
                   help="the study's round-off twin (default: <store stem>_roundoff.zarr beside the store, if any)")
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("reproduce", help="run a study, its round-off twin, its sensitivity and its report")
    p.add_argument("study", help="study definition (.toml), e.g. studies/paper.toml")
    p.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler")
    p.add_argument("--workers", type=_positive_int, default=None, help="worker processes of the local cluster")
    p.add_argument("--out", default=None, help="report directory (default: the study store's directory)")
    p.set_defaults(func=cmd_reproduce)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, or a usage error already printed on one line
        return exc.code if isinstance(exc.code, int) else EXIT_USAGE
    try:
        return args.func(args)
    except (UsageError, FileNotFoundError) as exc:
        print(f"railmc {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except Interrupted as exc:
        print(f"railmc {args.command}: {exc}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except KeyboardInterrupt:
        print(f"railmc {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
