"""A designed study's cost: cases of 50 m (least squares) over factors, a profile per case, on 2 workers.

Run: ``python benchmarks/study_design.py [--cases 2000] [--repeat 1]``. The study crosses
noise x speed (3 x 3 cells), three uncertainty levels and as many tests as make ``--cases``,
with a new profile per case and the property draws on a Sobol' design. Prints the wall
time, the cases per minute, the store's size on disk (and per case), and the same cases'
serial in-process time per case as the baseline (a sample of them), so that the ratio says
what the cluster and the store add or save.
"""
from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from threadpoolctl import threadpool_limits

from railmc.studies.runner import cell_simulations, run_cell_case, run_study
from railmc.studies.spec import study_from_dict

CELLS = 9
LEVELS = ("0.0", "0.05", "0.10")


def design(cases: int) -> dict:
    tests = max(1, round(cases / (CELLS * len(LEVELS))))
    return {"name": "design_bench", "seed": 1, "design": "sobol",
            "properties": ["kpw", "cpw", "ks", "cs", "kp", "kba", "ksb", "mba"],
            "profile": {"length": 50.0, "vary": True}, "levels": {lv: tests for lv in LEVELS},
            "factors": {"noise": [0.01, 0.03, 0.10], "speed_kmh": [80.0, 120.0, 160.0]}}


def store_bytes(path: Path) -> int:
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--cases", type=int, default=2000)
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--serial-sample", type=int, default=9, help="cases timed serially as the baseline")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    study = study_from_dict(design(args.cases))
    cases = study.cases()
    n = len(cases)

    cleans = cell_simulations(study)
    sample = cases[:: max(1, n // args.serial_sample)][: args.serial_sample]
    serial = []
    with threadpool_limits(limits=1):  # one BLAS thread, as a study worker runs, so the baseline is fair
        run_cell_case(study, cleans, 0.0, cases[0])  # warm the kernels
        for case in sample:
            t0 = time.perf_counter()
            run_cell_case(study, cleans, 0.0, case)
            serial.append(time.perf_counter() - t0)
    per_case = statistics.median(serial)

    walls, sizes = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeat):
            path = Path(tmp) / f"design-{k}.zarr"
            run = run_study(study, workers=args.workers, out=path)
            assert run.ok, list(run.failed.items())[:3]
            walls.append(run.wall_time)
            sizes.append(store_bytes(path))
    wall = statistics.median(walls)
    size = statistics.median(sizes)
    print(f"railmc designed study: {n} cases of 50 m (least squares), {CELLS} cells x {len(LEVELS)} levels, "
          f"a profile per case, Sobol' design; medians of {args.repeat}")
    print(f"  serial in-process, per case (median of {len(sample)})   {per_case:7.2f} s")
    print(f"  {args.workers} workers, whole study                    {wall:7.1f} s   ({60 * n / wall:.0f} cases/min)")
    print(f"  per case on the cluster vs serial in-process       {wall * args.workers / n / per_case:7.2f}x "
          f"(1.00x: the cluster adds nothing per worker)")
    print(f"  store on disk                                      {size / 1e6:7.1f} MB "
          f"({size / n / 1e3:.1f} kB per case)")


if __name__ == "__main__":
    main()
