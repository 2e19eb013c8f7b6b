"""Inference speed: the CE's two evaluators, least squares against the CE, and least squares' cost in length.

Run: ``python benchmarks/inference.py [--repeat 5] [--brute-length 3] [--lengths 100 1000 10000]``.

- CE: brute force and superposition timed in the same run; the full brute-force inference
  runs over a shorter profile and is scaled to 50 m by its number of phases (said in the
  output).
- Least squares against the CE on one 50 m case (error and wall time side by side), and
  the conjugate-gradient solve against the dense one (the oracle: a plain numpy/scipy
  Cholesky of the whole normal matrix) on the same case.
- Least squares on longer records, each in a fresh process on one core (Numba and BLAS
  threads 1) reading a record simulated beforehand: wall time of ``infer`` and the process's
  peak resident memory (import, record and inference). Ratios are against the 100 m run of
  the same invocation.

Everything runs on one core (Numba and BLAS threads 1, set before numpy loads unless the
environment says otherwise), as a study's workers do. Medians of repeated runs.
"""
from __future__ import annotations

import os

for _name in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from _timing import timed  # noqa: E402

import railmc  # noqa: E402
from railmc import add_noise, infer  # noqa: E402
from railmc.inference import AffineWindowResponse, Window, WindowSimulator  # noqa: E402
from railmc.model import RunLayout, VTIModel  # noqa: E402
from railmc.simulation import params_from_attrs  # noqa: E402


def one_phase(measured, n_iterations=20):
    """Seconds per CE iteration of one mid-profile phase, (brute, superposition)."""
    vehicle, track, contact, sim = params_from_attrs(measured.attrs)
    layout = RunLayout.build(measured.attrs["profile_length"], vehicle, track, sim).with_grid(
        float(measured["x"][0]), measured.sizes["scan"])
    model = VTIModel(layout, vehicle, track, contact, sim)
    estimate = measured["profile"].values.copy()
    simulator = WindowSimulator.from_static(model, np.zeros_like(estimate))
    simulator.estimate[:] = estimate
    w = int(layout.profile_scans[300])
    simulator.advance(w - 1, 0)
    phase = Window(w, 10)
    rng = np.random.default_rng(0)
    X = estimate[w:w + 10] + 1e-3 * rng.standard_normal((100, 10))
    simulator.accelerations(phase, X)  # warm the kernel and the column cache

    def brute():
        for _ in range(n_iterations):
            simulator.accelerations(phase, X)

    def superposition():
        evaluate = AffineWindowResponse(simulator, phase)  # its m + 1 simulations count too
        for _ in range(n_iterations):
            evaluate(X)

    return timed(brute, 3) / n_iterations, timed(superposition, 5) / n_iterations


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--brute-length", type=float, default=3.0, help="profile length (m) of the brute-force run")
    parser.add_argument("--lengths", type=float, nargs="*", default=[100.0, 1000.0, 10000.0],
                        help="record lengths (m) of the least-squares runs in length")
    args = parser.parse_args()

    sim50 = railmc.simulate(railmc.fra_profile(50.0, track_class=4, seed=1))
    measured = add_noise(sim50, 0.03, seed=1)
    t_brute_it, t_sup_it = one_phase(measured)
    print("railmc CE inference benchmark (FRA class 4, 150 km/h, 3 % noise, 0 % uncertainty)")
    print("  one phase, per iteration (100 candidates x 10 elevations; superposition includes its "
          "11 window simulations spread over 20 iterations):")
    print(f"    brute force     {1e3 * t_brute_it:8.3f} ms")
    print(f"    superposition   {1e3 * t_sup_it:8.3f} ms   ratio {t_brute_it / t_sup_it:.0f}x")

    infer(measured, method="ce", seed=0)  # warm-up
    results = []
    t_sup = timed(lambda: results.append(infer(measured, method="ce", seed=0)), args.repeat)
    r = results[-1]
    it = r["phase_iterations"].values
    print(f"  full 50 m inference, superposition: {t_sup:.2f} s (median of {args.repeat}); "
          f"SSD {float(r['ssd_error']):.3g} mm^2/m, RMS {float(r['rms_error']):.3g} mm, "
          f"{r.sizes['phase']} phases, iterations per phase mean {it.mean():.1f} (min {it.min()}, max {it.max()})")

    short = add_noise(railmc.simulate(railmc.fra_profile(args.brute_length, track_class=4, seed=1)), 0.03, seed=1)
    t0 = time.perf_counter()
    rb = infer(short, method="ce", evaluator="brute", seed=0)
    t_b = time.perf_counter() - t0
    rs = infer(short, method="ce", evaluator="superposition", seed=0)
    scale = r.sizes["phase"] / rb.sizes["phase"]
    print(f"  brute force over {args.brute_length:g} m: {t_b:.1f} s for {rb.sizes['phase']} phases "
          f"({rb['phase_iterations'].values.mean():.1f} iterations per phase); scaled to 50 m "
          f"({r.sizes['phase']} phases): {t_b * scale:.0f} s, {t_b * scale / t_sup:.0f}x the superposition run")
    print(f"    same {args.brute_length:g} m by superposition: SSD {float(rs['ssd_error']):.3g} vs brute "
          f"{float(rb['ssd_error']):.3g} mm^2/m")

    least_squares_against_ce(measured, r, t_sup, args.repeat)
    least_squares_in_length(args.lengths, args.repeat)


def least_squares_against_ce(measured, ce_result, t_ce, repeat):
    """One 50 m case: least squares (CG and dense) beside the CE's superposition run."""
    infer(measured)  # warm-up
    runs = {}
    for solver in ("cg", "dense"):
        out = []
        elapsed = timed(lambda out=out, solver=solver: out.append(infer(measured, solver=solver)), repeat)
        runs[solver] = (elapsed, out[-1])
    t_cg, ls = runs["cg"]
    t_dense, dense = runs["dense"]
    first, last = ls.attrs["first_profile_scan"], ls.attrs["last_profile_scan"]
    # the oracle check at one weight: each solver's ML search works on its own approximation
    same = infer(measured, solver="cg", regularisation=float(dense["regularisation_weight"]))
    gap = np.abs(same["inferred_profile"] - dense["inferred_profile"]).values[first:last + 1].max()
    scale = float(np.sqrt(np.mean(np.square(measured["profile"].values[first:last + 1]))))
    print("  least squares against the CE, same 50 m case (one channel, open ends, ML weight):")
    print(f"    {'method':<26} {'wall s':>8} {'RMS mm':>8} {'D1 SD mm':>9} {'sub-1 m mm':>10}")
    for name, t, res in (("ce (superposition)", t_ce, ce_result), ("least squares, cg", t_cg, ls),
                         ("least squares, dense", t_dense, dense)):
        print(f"    {name:<26} {t:8.2f} {float(res['rms_error']):8.3f} {float(res['D1_error_std']):9.3f} "
              f"{float(res['sub_metre_error_std']):10.3f}")
    print(f"    CE / least squares wall time {t_ce / t_cg:.1f}x; dense / cg {t_dense / t_cg:.2f}x; "
          f"at the dense solve's weight, cg - dense max {gap / scale:.1e} of the profile's RMS")


_CHILD = """
import json, resource, sys, time
import numpy as np
import xarray as xr
import railmc
measured = xr.open_dataset(sys.argv[1]).load()
times, result = [], None
for _ in range(int(sys.argv[2])):
    t0 = time.perf_counter()
    result = railmc.infer(measured)
    times.append(time.perf_counter() - t0)
print(json.dumps({"times": times, "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "rms_mm": float(result["rms_error"]), "iterations": int(result["iterations"]),
                  "scans": int(measured.sizes["scan"]), "unknowns": int(result.attrs["last_profile_scan"]
                                                                       - result.attrs["first_profile_scan"] + 1)}))
"""


def least_squares_in_length(lengths, repeat):
    """Least squares on records of the given lengths, one fresh single-core process each."""
    env = {**os.environ, "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
           "MKL_NUM_THREADS": "1"}
    print("  least squares in length (one core; a fresh process per length; first call includes loading "
          "the cached kernels, so the median is of the later calls where repeat > 1):")
    print(f"    {'length m':>9} {'scans':>8} {'wall s':>8} {'per km s':>9} {'x 100 m':>8} {'peak MB':>8} "
          f"{'CG it':>6} {'RMS mm':>7}")
    base = None
    with tempfile.TemporaryDirectory() as tmp:
        for length in lengths:
            path = Path(tmp) / f"record_{length:g}.nc"
            record = add_noise(railmc.simulate(railmc.fra_profile(length, track_class=4, seed=1)), 0.03, seed=1)
            record.to_netcdf(path)
            del record
            n = max(repeat if length <= 1000 else 2, 1)
            done = subprocess.run([sys.executable, "-c", _CHILD, str(path), str(n)], env=env, check=True,
                                  capture_output=True, text=True)
            out = json.loads(done.stdout.strip().splitlines()[-1])
            times = out["times"][1:] if len(out["times"]) > 1 else out["times"]
            t = float(np.median(times))
            base = base or (t, length)
            ratio = (t / base[0]) / (length / base[1])
            print(f"    {length:9g} {out['scans']:8d} {t:8.2f} {t / length * 1e3:9.2f} {ratio:8.2f} "
                  f"{out['peak_mb']:8.0f} {out['iterations']:6d} {out['rms_mm']:7.3f}")
    print("    (x 100 m: time per metre relative to the first length's; 1.0 is linear cost)")


if __name__ == "__main__":
    main()
