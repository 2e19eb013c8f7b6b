"""``railmc run REALISM_STUDY.toml``: a line under each real condition, as recorded and corrected (see
:mod:`railmc.studies.realism`)."""
from __future__ import annotations

import contextlib
from pathlib import Path

from .common import Interrupted, UsageError, cluster_options, progress_bar, refuse_given


def run_realism_study(args) -> int:
    """Run every (condition, treatment) of a realism study on one cluster and write its report."""
    from ..errors import RailmcError
    from ..studies.realism import load_realism_study, realism_runs
    from ..studies.realism import run_realism_study as run_study

    refuse_given(args, ("perturb_measurement", "until", "max_tests", "out"),
                 "for Monte Carlo studies and single stores, not realism studies (their output is the study's "
                 "'output' directory)")
    try:
        study = load_realism_study(args.study)
    except RailmcError as exc:
        raise UsageError(str(exc)) from None
    runs = realism_runs(study)
    print(f"railmc run {study.name}: {len(study.conditions)} conditions x {len(study.treatments)} treatments = "
          f"{len(runs)} surveys of a {study.line.length / 1e3:g} km line into {study.output}")
    current: dict = {}

    @contextlib.contextmanager
    def progress_for(condition, treatment, k, n):
        current["run"] = (condition, treatment)
        print(f"run {k + 1}/{n}: {condition}, {treatment}", flush=True)
        with progress_bar(f"{condition}, {treatment} segments", failed=True) as progress:
            # the first run's trial estimates the time of one run; the others (the same line) skip it
            yield progress if k == 0 else (lambda *counts: progress(*counts))

    try:
        results = run_study(study, **cluster_options(args), resume=args.resume, overwrite=args.overwrite,
                            progress_for=progress_for)
    except KeyboardInterrupt:
        where = current.get("run")
        raise Interrupted(f"stopped during {where[0]}, {where[1]}: continue with --resume" if where
                          else "stopped before the first run") from None
    except (RailmcError, ValueError, TypeError, OSError) as exc:
        raise UsageError(str(exc)) from None
    failed = [key for key, run in results.items() if key != "report" and not run.ok]
    for key in failed:
        print(f"  failed           {key[0]}, {key[1]}: segments {sorted(results[key].failed)}")
    for name, path in results["report"].items():
        print(f"  {name:<16} {Path(path)}")
    return 1 if failed else 0
