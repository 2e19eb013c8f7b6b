"""A held odometer speed, raw and smoothed, against the true speed: the D1-band error and the inference's time.

Run: ``python benchmarks/speed_smoothing.py [--length 1000] [--repeat 1] [--smoothing 0.25 0.5 1 2]``.

A line of FRA class 5 (seed 1) is simulated at a speed varying between 110 and 150 km/h
(linear in position between knots every 500 m: 110, 150, 120, ... km/h, accelerations up to
0.8 m s-2) with 3 % sensor noise, and written as a recording (``railmc.write_recording``) in
three ways: with the true speed at every sample; with the speed as a 10 Hz odometer gives
it, the true speed at each update plus noise of 0.1 m/s, held between updates (read with
``speed_smoothing=0``, as logged, and with each smoothing length asked for); and, as the
baseline, the same line at a constant 130 km/h. Each is read back and inferred whole by
least squares (``railmc.infer``, the default settling). Prints, for each, the median wall
time of the inference and its ratio to the constant speed's, the conjugate-gradient
iterations, the D1-band (3-25 m) RMS error of the inferred profile against the truth under
the wheel at each scan's time and its ratio to the constant speed's, and how far the
recording's positions lie from the true ones (max and RMS), with the smoothing's own report
(its steps detected and how far it moved the positions from the logged speed's).
"""
from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from _odometer import ODOMETER_NOISE, ODOMETER_RATE, held_odometer

D1 = (3.0, 25.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--length", type=float, default=1000.0, help="line length (m)")
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--smoothing", type=float, nargs="*", default=None,
                        help="smoothing lengths (s) of the held speed (default: railmc's)")
    args = parser.parse_args()

    import railmc
    from railmc.inference.quality import band_pass
    from railmc.params import SimulationParams, SpeedProfile
    from railmc.recording.smoothing import SPEED_SMOOTHING

    lengths = args.smoothing or [SPEED_SMOOTHING]
    profile = railmc.fra_profile(args.length, track_class=5, seed=1)
    knots = np.arange(0.0, args.length + 1e-9, 500.0)
    kmh = np.resize([110.0, 150.0, 120.0, 140.0], knots.size)
    varying = railmc.add_noise(railmc.simulate(profile, sim=SimulationParams(
        speed=SpeedProfile.from_kmh("position", knots, kmh))), 0.03, seed=1)
    constant = railmc.add_noise(railmc.simulate(profile, sim=SimulationParams.from_kmh(130.0)), 0.03, seed=1)
    cases = [("constant 130 km/h", constant, {}), ("varying, true speed", varying, {}),
             ("varying, 10 Hz odometer as logged", held_odometer(varying), {"speed_smoothing": 0.0})]
    cases += [(f"varying, 10 Hz odometer smoothed {s:g} s", held_odometer(varying), {"speed_smoothing": s})
              for s in lengths]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for k, (name, simulation, options) in enumerate(cases):
            path = railmc.write_recording(simulation, Path(tmp) / f"case{k}.parquet")
            recording = railmc.read_recording(path, **options)
            times = []
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                result = railmc.infer(recording)
                times.append(time.perf_counter() - t0)
            # the truth under the wheel at each scan's time, where the simulation had it then
            at = np.interp(recording["time"].values, simulation["time"].values, simulation["x"].values)
            truth = np.interp(at, simulation["x"].values, simulation["profile"].values)
            inferred = result["inferred_profile"].values
            inside = np.isfinite(inferred)
            error = band_pass(inferred[inside] - truth[inside], float(recording.attrs["scan_spacing"]), D1)
            # the recording's positions against the true ones at the logger's samples
            true_x = np.interp(recording["sample_time"].values, simulation["time"].values,
                               simulation["x"].values) - float(simulation["x"].values[0])
            off = recording["sample_position"].values - true_x
            rows.append((name, statistics.median(times), int(result["iterations"]), float(np.sqrt(np.mean(error**2))),
                         float(np.max(np.abs(off))), float(np.sqrt(np.mean(off**2))), recording.attrs))
    base_time, base_d1 = rows[0][1], rows[0][3]
    print(f"railmc speed smoothing benchmark: {args.length:g} m FRA class 5, 110-150 km/h, 3 % noise, odometer "
          f"{ODOMETER_RATE:g} Hz with {ODOMETER_NOISE:g} m/s noise; medians of {args.repeat}, ratios against the "
          "constant speed")
    print(f"  {'case':42s} {'infer':>8s} {'ratio':>7s} {'CG it.':>6s} {'D1 RMS':>8s} {'ratio':>6s}   "
          "positions off the truth (max / RMS)   smoothing's report (steps, moved max / RMS)")
    for name, wall, iterations, d1, off_max, off_rms, attrs in rows:
        report = (f"{attrs['speed_steps']:5d} steps, {attrs['speed_smoothing_shift_max']:.3f} / "
                  f"{attrs['speed_smoothing_shift_rms']:.3f} m") if attrs["speed_steps"] else "-"
        print(f"  {name:42s} {wall:7.1f}s {wall / base_time:6.2f}x {iterations:6d} {d1 * 1e3:6.3f}mm "
              f"{d1 / base_d1:5.2f}x   {off_max:8.3f} / {off_rms:.3f} m                 {report}")


if __name__ == "__main__":
    main()
