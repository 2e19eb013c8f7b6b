"""The cost of posterior draws: ``infer(..., samples=16)`` against one inference, without and with property draws.

Run: ``python benchmarks/draws.py [--repeat 3] [--samples 16] [--uncertainty 0.05] [--per-model 1 2 4]``.

Two records of 200 m of FRA class 4 at 150 km/h with 3 % noise: a simulation (known start)
and a recording cut from the middle of a simulated line (written and read back: an unknown,
open start). For each, the median wall time of ``repeat`` inferences without draws, then of
``samples`` draws under the believed model and under vehicles and tracks drawn
``uncertainty`` off, the draws sharing each drawn model ``--per-model`` at a time
(:data:`railmc.inference.entry.DRAWS_PER_MODEL`, set for the run); ratios against the
inference without draws, with the draws' conjugate-gradient iterations and their mean
per-scan spread beside the mean posterior std of the estimate.

Everything runs on one core (Numba and BLAS threads 1), as a line's workers do; the first
inference of each record warms the kernel cache and is not timed.
"""
from __future__ import annotations

import os

for _name in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import argparse  # noqa: E402
import statistics  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

import railmc  # noqa: E402
import railmc.inference.entry as entry  # noqa: E402


def records(tmp: Path, length: float = 200.0, cut: float = 60.0):
    """The simulation of ``length`` m and a recording of ``length`` m cut ``cut`` m into a longer simulated line."""
    simulation = railmc.add_noise(railmc.simulate(railmc.fra_profile(length, track_class=4, seed=3)), 0.03, seed=1)
    line = railmc.simulate(railmc.fra_profile(length + 2 * cut, track_class=4, seed=3))
    x = line["x"].values
    a, b = (int(i) for i in np.searchsorted(x, [cut, cut + length]))
    path = railmc.write_recording(railmc.add_noise(line, 0.03, seed=1).isel(scan=slice(a, b)), tmp / "rec.csv")
    return {"simulation": simulation, "recording": railmc.read_recording(path)}


def timed(measured, repeat: int, **kwargs):
    """The median wall time (s) of ``repeat`` inferences and the last result."""
    times, result = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = railmc.infer(measured, method="least_squares", **kwargs)
        times.append(time.perf_counter() - t0)
    return statistics.median(times), result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--samples", type=int, default=16)
    parser.add_argument("--uncertainty", type=float, default=0.05, help="property_uncertainty of the drawn models")
    parser.add_argument("--per-model", type=int, nargs="*", default=[entry.DRAWS_PER_MODEL],
                        help="draws per drawn model to compare (default railmc's)")
    parser.add_argument("--records", nargs="*", default=["simulation", "recording"])
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    with tempfile.TemporaryDirectory() as tmp:
        made = records(Path(tmp))
        for name in args.records:
            measured = made[name]
            railmc.infer(measured, method="least_squares")  # warm
            base, _ = timed(measured, args.repeat)
            print(f"{name}: one inference {base:.2f} s (median of {args.repeat})", flush=True)
            runs = [(0.0, entry.DRAWS_PER_MODEL)] + [(args.uncertainty, m) for m in args.per_model]
            for u, per_model in runs:
                entry.DRAWS_PER_MODEL = per_model
                wall, result = timed(measured, args.repeat, samples=args.samples, property_uncertainty=u)
                rows = result["inferred_profile_samples"].values
                inside = np.isfinite(rows[0])
                spread = 1e3 * float(rows[:, inside].std(axis=0, ddof=1).mean())
                std = 1e3 * float(np.nanmean(result["inferred_profile_std"].values))
                its = result["sample_iterations"].values
                grouping = f", {per_model} per drawn model" if u else ""
                print(f"  {args.samples} draws, u = {u:g}{grouping}: {wall:.2f} s = {wall / base:.2f}x; "
                      f"iterations {its.min()}-{its.max()} (median {np.median(its):g}); draws' spread {spread:.3f} mm,"
                      f" posterior std {std:.3f} mm", flush=True)


if __name__ == "__main__":
    main()
