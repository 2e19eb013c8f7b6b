"""Studies: ``railmc run``, ``sensitivity``, ``reproduce``, and ``report`` of a study's store."""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from . import line, realism
from .common import (
    EXIT_INTERRUPTED,
    EXIT_USAGE,
    Interrupted,
    UsageError,
    add_cluster_args,
    cluster_options,
    dashboard_callback,
    load_study,
    number,
    positive_int,
    progress_bar,
    stored_line,
)

#: Relative perturbation of the measurement in the round-off run of ``railmc reproduce``.
ROUNDOFF_PERTURBATION = 1e-12


def add_parsers(sub) -> None:
    from ..studies.runner import MAX_TESTS

    def store_args(p, store: str):
        add_cluster_args(p)
        p.add_argument("--overwrite", action="store_true", help="replace an existing store")
        p.add_argument("--out", default=None, help=f"the store (.zarr); default {store}")

    p = sub.add_parser("run", help="run a Monte Carlo study file on Dask")
    p.add_argument("study", help="study definition (.toml), e.g. studies/quick.toml")
    p.add_argument("--resume", action="store_true", help="run only the cases of the store that are not ok")
    p.add_argument("--perturb-measurement", type=number, default=0.0, metavar="FRACTION",
                   help="perturb every measurement by this fraction of its std (1e-12: a round-off twin)")
    p.add_argument("--until", type=number, default=None, metavar="HALF_WIDTH",
                   help="add tests in batches until every estimate's relative interval half-width is at most "
                        "this (0.1: +-10 %% at 90 %% confidence), per cell, level and method")
    p.add_argument("--max-tests", type=positive_int, default=None, metavar="N",
                   help=f"with --until: the most tests of one level of one cell (default {MAX_TESTS})")
    store_args(p, "the study's output")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("sensitivity",
                       help="sensitivity of the bogie signal to every property (one-at-a-time and Sobol)")
    p.add_argument("study", help="study definition (.toml) with an optional [sensitivity] table")
    store_args(p, "<study output>_sensitivity.zarr")
    p.set_defaults(func=cmd_sensitivity)

    p = sub.add_parser("report", help="figures, tables and report.md/report.html from a study's store, or a "
                                      "line store's survey")
    p.add_argument("store", help="a study's store (.zarr), as written by 'railmc run', or a line store")
    p.add_argument("--out", required=True, help="output directory")
    line.add_limits_args(p, prefix="line: ")
    p.add_argument("--risk", type=number, default=None, metavar="P",
                   help="line: flag (at_risk) every segment whose probability of a class reaches P (a line "
                        "inferred with --samples)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the files of an earlier report or survey in --out")
    p.add_argument("--sensitivity", default=None,
                   help="sensitivity store (default: <store stem>_sensitivity.zarr beside the store, if any)")
    p.add_argument("--roundoff", default=None,
                   help="the study's round-off twin (default: <store stem>_roundoff.zarr beside the store, if any)")
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("reproduce", help="run a study, its round-off twin, its sensitivity and its report")
    p.add_argument("study", help="study definition (.toml), e.g. studies/paper.toml")
    add_cluster_args(p, connect_timeout=False)
    p.add_argument("--out", default=None, help="report directory (default: the study store's directory)")
    p.set_defaults(func=cmd_reproduce)


def cmd_run(args) -> int:
    from ..errors import RailmcError
    from ..studies.line_study import is_line_study
    from ..studies.realism import is_realism_study
    from ..studies.runner import describe, run_study

    if is_line_study(args.study):
        return line.run_line_study(args)
    if is_realism_study(args.study):
        return realism.run_realism_study(args)
    study = load_study(args.study)
    out = Path(args.out) if args.out else study.output_path
    cluster = cluster_options(args)
    try:
        with progress_bar(f"{study.name} cases", failed=True) as progress:
            run = run_study(study, **cluster, resume=args.resume, out=out, overwrite=args.overwrite,
                            perturbation=args.perturb_measurement, progress=progress, on_start=dashboard_callback,
                            until=args.until, max_tests=args.max_tests)
    except KeyboardInterrupt:
        raise Interrupted(stored_line(out)) from None
    except (RailmcError, ValueError, TypeError, OSError) as exc:
        raise UsageError(str(exc)) from None
    for note in run.notes:
        print(f"note: {note}")
    print(describe(run, study))
    return 0 if run.ok else 1


def cmd_sensitivity(args) -> int:
    from ..errors import RailmcError
    from ..studies.sensitivity import open_sensitivity, run_sensitivity, sobol_bound

    study = load_study(args.study)
    cluster = cluster_options(args)
    t0 = time.perf_counter()
    try:
        with progress_bar("sensitivity tasks") as progress:
            path = run_sensitivity(study, **cluster, out=args.out, progress=progress, overwrite=args.overwrite)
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
    print(f"  Sobol indices within +/-{100 * (sobol_bound(ds) or 0):g} % (N = {ds.attrs['n_samples']}):")
    for p in ds["sobol_property"].values:
        sp = ds.sel(sobol_property=p)
        print(f"    {p:6s} S1 {sp['sobol_S1'].item():+.3f} +/- {sp['sobol_S1_conf'].item():.3f}   "
              f"ST {sp['sobol_ST'].item():.3f} +/- {sp['sobol_ST_conf'].item():.3f}")
    return 0


def is_line_store(path) -> bool:
    import xarray as xr

    try:
        with xr.open_zarr(path, consolidated=False) as ds:
            return "line_store_version" in ds.attrs
    except Exception:
        return False


def cmd_report(args) -> int:
    from ..errors import RailmcError
    from ..reporting.report import write_report

    t0 = time.perf_counter()
    if is_line_store(args.store):
        return line.report_line(args, t0)
    if args.limits is not None or args.line_speed_kmh is not None or args.risk is not None:
        flags = [f for f, v in (("--limits", args.limits), ("--line-speed-kmh", args.line_speed_kmh),
                                ("--risk", args.risk)) if v is not None]
        raise UsageError(f"{', '.join(flags)}: for a line store; {args.store} is not one")
    try:
        path = write_report(args.store, args.out, sensitivity=args.sensitivity, roundoff=args.roundoff,
                            overwrite=args.overwrite)
    except KeyboardInterrupt:
        raise Interrupted(f"interrupted: the report is moved into {args.out} only when complete; "
                          "nothing written") from None
    except (RailmcError, ValueError, OSError) as exc:
        raise UsageError(str(exc)) from None
    print(f"railmc report: {args.store} -> {path} ({time.perf_counter() - t0:.1f} s)")
    return 0


def cmd_reproduce(args) -> int:
    """Run a study, its round-off twin, its sensitivity and its report, replacing earlier ones."""
    from .parser import main

    study = load_study(args.study)
    cluster_options(args)
    common = ["--scheduler", args.scheduler] if args.scheduler else []
    if args.workers:
        common += ["--workers", str(args.workers)]
    store = study.output_path
    roundoff = store.with_name(f"{store.stem}_roundoff.zarr")
    status = main(["run", args.study, "--overwrite", *common])
    if status in (EXIT_USAGE, EXIT_INTERRUPTED):
        return status
    # each step regenerates what an earlier reproduce made: the report too replaces its files
    steps = [["run", args.study, "--overwrite", "--out", str(roundoff),
              "--perturb-measurement", repr(ROUNDOFF_PERTURBATION), *common],
             ["sensitivity", args.study, "--overwrite", *common],
             ["report", str(store), "--out", args.out or str(store.parent), "--roundoff", str(roundoff),
              "--overwrite"]]
    if study.factored or study.profile.vary:  # many models and profiles: no one twin or sensitivity stands for them
        steps = [["report", str(store), "--out", args.out or str(store.parent), "--overwrite"]]
    for step in steps:
        code = main(step)
        if code not in (0, 1):
            return code
    return status
