"""Repeated passes of one line by vehicles of different wheelbases: each pass alone against the joint solve.

Run: ``python benchmarks/passes.py [--length 800] [--seed 1] [--wheelbases 3.0,2.5,2.8]
[--speeds-kmh 150,120,135] [--cuts 40,65.37,52.71] [--odometer-errors 0,0,0]``; a speed ``a-b``
(km/h) runs from a at the line's start to b at its end (a varying speed).

One FRA class 4 profile (waves 1-50 m, railmc's default band) of ``--length`` m plus room
for the cuts; each pass simulated over it by railmc's default car with its own axle spacing
(``VehicleParams.Lb``) at its own constant speed, 3 % noise (:func:`railmc.add_noise`, seed
``seed + 100 + pass``), cut ``--cuts`` m into the line for ``--length`` m (the car in motion
on rough track at its first sample), written with its speed scaled by ``1 + odometer error``
(:func:`railmc.write_recording`) and read back (:func:`railmc.read_recording`: positions from
0, an unknown start). Then :func:`railmc.infer_passes` with each pass's believed vehicle (its
own, exact). Printed: each pass's offset and scale found against the truth (the cut's
chainage less the first's; 1 / (1 + odometer error)), its D1 error alone (the std of the
error band-passed to 3-25 m past its settling, mm) and its part at its own axle comb's waves
(2 Lb and 2 Lb / 3, +-8 %), the fused profile's D1 error over the same stretch and over the
stretch every pass covers, its posterior std there, and the times; with ``--weights 0.3,3`` also
the fused D1 error at those multiples of the pooled weight (how far the pooled rule lies from the
best weight for this truth).
"""
from __future__ import annotations

import argparse
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

import railmc
from railmc.quality.filters import LEVEL_BANDS, band_pass


def floats(text: str) -> list[float]:
    return [float(v) for v in text.split(",")]


def d1_error(error: np.ndarray, spacing: float, band=LEVEL_BANDS["D1"]) -> float:
    """The std (mm) of an error (m) band-passed, over its finite stretch (one piece)."""
    ok = np.isfinite(error)
    return 1e3 * float(np.std(band_pass(error[ok], spacing, band)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--length", type=float, default=800.0, help="each recording's length (m)")
    parser.add_argument("--seed", type=int, default=1, help="the profile's seed")
    parser.add_argument("--track-class", type=int, default=4)
    parser.add_argument("--wheelbases", default="3.0,2.5,2.8", help="each pass's VehicleParams.Lb (m)")
    parser.add_argument("--speeds-kmh", default="150,120,135")
    parser.add_argument("--cuts", default="40,65.37,52.71", help="where each recording starts on the line (m)")
    parser.add_argument("--odometer-errors", default=None, help="each pass's odometer scale error (default 0)")
    parser.add_argument("--noise", type=float, default=0.03, help="fraction of each channel's std")
    parser.add_argument("--weights", default=None,
                        help="also fuse at these multiples of the pooled weight, comma-separated (e.g. 0.3,3)")
    args = parser.parse_args()
    wheelbases, cuts = floats(args.wheelbases), floats(args.cuts)
    speeds = [tuple(float(v) for v in text.split("-")) for text in args.speeds_kmh.split(",")]
    n = len(wheelbases)
    errors = floats(args.odometer_errors) if args.odometer_errors else [0.0] * n
    if not (len(speeds) == len(cuts) == len(errors) == n):
        raise SystemExit("--wheelbases, --speeds-kmh, --cuts and --odometer-errors need one value per pass")
    total = args.length + max(cuts) + 40.0
    profile = railmc.fra_profile(total, track_class=args.track_class, seed=args.seed)
    vehicles = [railmc.VehicleParams(Lb=lb) for lb in wheelbases]
    recordings, starts, truth = [], [], None
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for i, (vehicle, kmh, cut, error) in enumerate(zip(vehicles, speeds, cuts, errors)):
            speed = kmh[0] / 3.6 if len(kmh) == 1 else railmc.SpeedProfile(
                over="position", at=(0.0, total), speed=(kmh[0] / 3.6, kmh[1] / 3.6))
            sim = railmc.simulate(profile, vehicle=vehicle, sim=railmc.SimulationParams(speed=speed))
            noisy = railmc.add_noise(sim, args.noise, seed=args.seed + 100 + i)
            noisy["speed"] = noisy["speed"] * (1.0 + error)
            x = sim["x"].values
            a, b = (int(k) for k in np.searchsorted(x, [cut, cut + args.length]))
            path = railmc.write_recording(noisy.isel(scan=slice(a, b)), Path(tmp) / f"pass{i}.csv")
            recordings.append(railmc.read_recording(path))
            starts.append(float(x[a]))
            truth = (x, sim["profile"].values)
    t_sim = time.perf_counter() - t0
    assert truth is not None
    print(f"simulated {n} passes of {args.length:g} m (FRA class {args.track_class}, seed {args.seed}) in "
          f"{t_sim:.0f} s", flush=True)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fused = railmc.infer_passes(recordings, vehicles=vehicles)
    wall = time.perf_counter() - t0
    grid = fused["x"].values
    dx = float(grid[1] - grid[0])
    actual = np.interp(grid + starts[0], *truth)
    error_fused = fused["inferred_profile"].values - actual
    every = np.all(np.isfinite(fused["pass_profile"].values), axis=0)
    singles = []
    for i in range(n):
        true_offset, true_scale = starts[i] - starts[0], 1.0 / (1.0 + errors[i])
        own = fused["pass_profile"].values[i] - actual
        inside = np.isfinite(own)
        lb = wheelbases[i]
        comb = [d1_error(own, dx, (w * 0.92, w * 1.08)) for w in (2 * lb, 2 * lb / 3)]
        fused_comb = [d1_error(np.where(inside, error_fused, np.nan), dx, (w * 0.92, w * 1.08))
                      for w in (2 * lb, 2 * lb / 3)]
        alone, joint = d1_error(own, dx), d1_error(np.where(inside, error_fused, np.nan), dx)
        singles.append(alone)
        print(f"pass {i} (Lb {lb:g} m, {'-'.join(f'{v:g}' for v in speeds[i])} km/h, cut {cuts[i]:g} m): offset "
              f"{float(fused['offset'][i]):.4f} m (true {true_offset:.4f}, off by "
              f"{float(fused['offset'][i]) - true_offset:+.4f}), scale {float(fused['scale'][i]):.6f} (true "
              f"{true_scale:.6f}), correlation {float(fused['alignment_correlation'][i]):.3f}; D1 error alone "
              f"{alone:.3f} mm ({2 * lb:g} m {comb[0]:.3f}, {2 * lb / 3:.3g} m {comb[1]:.3f}), fused over the same "
              f"stretch {joint:.3f} mm ({2 * lb:g} m {fused_comb[0]:.3f}, {2 * lb / 3:.3g} m {fused_comb[1]:.3f}); "
              f"noise {float(fused['noise_level_estimate'][i, 0]):.3f}; prior variance "
              f"{float(fused['prior_variance'][i]):.3g} m-1; {int(fused['pass_iterations'][i])} iterations",
              flush=True)
    common = d1_error(np.where(every, error_fused, np.nan), dx)
    common_singles = [d1_error(np.where(every, fused["pass_profile"].values[i] - actual, np.nan), dx)
                      for i in range(n)]
    std = 1e3 * float(np.nanmean(np.where(every, fused["inferred_profile_std"].values, np.nan)))
    print(f"over the {every.sum() * dx:.0f} m every pass covers: fused D1 error {common:.3f} mm, passes alone "
          + ", ".join(f"{v:.3f}" for v in common_singles) + f" mm (best {min(common_singles):.3f}: fused / best "
          f"{common / min(common_singles):.2f}); fused posterior std {std:.3f} mm (mean)")
    print(f"joint weight {fused.attrs['regularisation_weight']:.4g}, {fused.attrs['iterations']} iterations, "
          f"converged {bool(fused.attrs['converged'])}; times: single passes "
          f"{fused.attrs['single_pass_wall_time']:.1f} s, alignment {fused.attrs['alignment_wall_time']:.1f} s, "
          f"joint {wall - fused.attrs['single_pass_wall_time'] - fused.attrs['alignment_wall_time']:.1f} s, "
          f"all {wall:.1f} s")
    if fused.attrs["convergence_note"]:
        print(f"convergence: {fused.attrs['convergence_note']}")
    for factor in floats(args.weights) if args.weights else []:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            other = railmc.infer_passes(recordings, vehicles=vehicles,
                                        weight=factor * fused.attrs["regularisation_weight"])
        print(f"at {factor:g} x the pooled weight: fused D1 error "
              f"{d1_error(np.where(every, other['inferred_profile'].values - actual, np.nan), dx):.3f} mm over the "
              "stretch every pass covers", flush=True)


if __name__ == "__main__":
    main()
