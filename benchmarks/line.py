"""A whole line surveyed on Dask: a recording inferred in segments on 1 and on 2 workers, at three speeds.

Run: ``python benchmarks/line.py [--repeat 1] [--length 10000] [--speed constant varying odometer]
[--workers 1 2]``, or ``python benchmarks/line.py --quick`` (0.8 km on 2 workers: 1 min 52 s on 2 cores,
the segments' conjugate gradients 2 iterations at each speed; 12 min with 100-200 iterations at the
varying speeds when one stationary model stood for their records).
A FRA class-4 line is simulated with 3 % noise, written as a recording and read back, at
each speed asked for:

- ``constant``: 130 km/h, the baseline;
- ``varying``: between 110 and 150 km/h (knots every 1 km, at least two), the true speed at every
  sample;
- ``odometer``: the same run with its speed as a 10 Hz odometer gives it, the true speed at
  each update plus 0.1 m/s of noise, held between updates (``railmc.read_recording``
  smooths it, :mod:`railmc.recording.smoothing`; its report is printed).

Each line is inferred (``railmc.studies.line.infer_line``, ``LineSettings()``: 600 m segments, 30 m settling)
on a local cluster of 1 and of 2 single-threaded workers. Prints, per speed, the medians of
the runs: the whole run, its segments (cluster start excluded), the 2-worker speed-up
against the 1-worker run of the same segments, the segments' own work, the peak resident
memory of each worker (``ru_maxrss`` of the worker processes) and of this process, and the
stitched line's D1-band (3-25 m) RMS error against the truth under the wheel at each scan's
time; then each speed's times, iterations and error as ratios against the constant speed's
of the same run.
"""
from __future__ import annotations

import argparse
import logging
import resource
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from _odometer import ODOMETER_NOISE, ODOMETER_RATE, held_odometer

SPEEDS = ("constant", "varying", "odometer")
#: ``--quick``: the line's length (m) and the worker counts.
QUICK_LENGTH = 800.0
QUICK_WORKERS = (2,)
D1 = (3.0, 25.0)


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def make_recording(path: Path, length: float, speed: str):
    """Write the line's recording at ``speed``; returns the simulation it was written from."""
    import railmc
    from railmc.params import SimulationParams, SpeedProfile

    profile = railmc.fra_profile(length, track_class=4, seed=1)
    if speed in ("varying", "odometer"):
        knots = np.linspace(0.0, length, max(2, int(length // 1000) + 1))
        kmh = 130.0 + 20.0 * np.sin(np.arange(knots.size) * 1.3)
        sim = SimulationParams(speed=SpeedProfile.from_kmh("position", knots, kmh))
    else:
        sim = SimulationParams.from_kmh(130.0)
    measured = railmc.add_noise(railmc.simulate(profile, sim=sim), 0.03, seed=1)
    railmc.write_recording(held_odometer(measured) if speed == "odometer" else measured, path)
    return measured


def d1_error(recording, simulation, stitched) -> float:
    """The stitched line's D1-band RMS error (m) against the truth under the wheel at each scan's time."""
    from railmc.inference.quality import band_pass

    at = np.interp(recording["time"].values, simulation["time"].values, simulation["x"].values)
    truth = np.interp(at, simulation["x"].values, simulation["profile"].values)
    inferred = stitched["inferred_profile"].values
    inside = np.isfinite(inferred)
    error = band_pass(inferred[inside] - truth[inside], float(recording.attrs["scan_spacing"]), D1)
    return float(np.sqrt(np.mean(error**2)))


def run_speed(tmp: Path, speed: str, args) -> dict:
    """Every run of one speed: its medians, as the report prints them."""
    from distributed import Client, LocalCluster

    import railmc
    from railmc.studies.line import LineSettings, infer_line, line_profile, open_line

    t0 = time.perf_counter()
    simulation = make_recording(tmp / f"{speed}.parquet", args.length, speed)
    recording = railmc.read_recording(tmp / f"{speed}.parquet")
    t_make = time.perf_counter() - t0
    settings = LineSettings()
    runs: dict = {w: [] for w in args.workers}
    memory: dict = {w: [] for w in args.workers}
    work: dict = {w: [] for w in args.workers}
    first_store = None
    for k in range(args.repeat):
        for workers in args.workers:
            t0 = time.perf_counter()
            with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                              silence_logs=logging.ERROR) as cluster, Client(cluster) as client:
                t_cluster = time.perf_counter() - t0
                out = tmp / f"{speed}-w{workers}-{k}.zarr"
                run = infer_line(recording, out, settings=settings, client=client)
                assert run.ok, run.failed
                rss = client.run(lambda: resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0)
            run.wall_time += t_cluster
            runs[workers].append(run)
            memory[workers].append(max(rss.values()))
            work[workers].append(float(np.nansum(open_line(out)["wall_time"].values)))
            first_store = first_store or out
    store = open_line(first_store)
    med = {w: {f: statistics.median(getattr(r, f) for r in rs) for f in ("wall_time", "compute_time")}
           for w, rs in runs.items()}
    return dict(speed=speed, settings=settings, t_make=t_make, n_segments=store.sizes["segment"],
                iterations=store["iterations"].values, med=med, work={w: statistics.median(v) for w, v in work.items()},
                memory={w: max(v) for w, v in memory.items()}, d1=d1_error(recording, simulation, line_profile(store)),
                smoothing=recording.attrs)


def print_speed(r: dict, args) -> None:
    settings, med, iterations = r["settings"], r["med"], r["iterations"]
    print(f"railmc line benchmark: {args.length / 1e3:g} km FRA class 4, speed {r['speed']}, 3 % noise, "
          f"{r['n_segments']} segments of {settings.segment_length:g} m (settling {settings.settling:g} m); "
          f"medians of {args.repeat}")
    print(f"  recording made and read back       {r['t_make']:7.1f} s")
    if r["speed"] == "odometer":
        a = r["smoothing"]
        print(f"  speed: {ODOMETER_RATE:g} Hz odometer, {ODOMETER_NOISE:g} m/s noise; smoothed "
              f"{a['speed_smoothing_length']:g} s: {a['speed_steps']} steps, positions moved "
              f"{a['speed_smoothing_shift_max']:.3f} m at most, {a['speed_smoothing_shift_rms']:.3f} m RMS")
    print(f"  conjugate-gradient iterations      median {np.median(iterations):.0f}, max {iterations.max():.0f} "
          "per segment")
    for w in args.workers:
        print(f"  {w} worker(s): whole run           {med[w]['wall_time']:7.1f} s   segments "
              f"{med[w]['compute_time']:7.1f} s   segments' own work {r['work'][w]:7.1f} s   "
              f"peak worker memory {r['memory'][w]:6.0f} MB")
    if 1 in args.workers and 2 in args.workers:
        print(f"  speed-up 2 workers vs 1 (segments)    {med[1]['compute_time'] / med[2]['compute_time']:.2f}x")
        print(f"  speed-up 2 workers vs 1 (whole run)   {med[1]['wall_time'] / med[2]['wall_time']:.2f}x")
    print(f"  D1-band RMS error of the line         {r['d1'] * 1e3:.3f} mm")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--length", type=float, default=None, help="line length (m; default 10000)")
    parser.add_argument("--speed", choices=SPEEDS, nargs="+", default=list(SPEEDS))
    parser.add_argument("--workers", type=int, nargs="+", default=None, help="worker counts (default 1 2)")
    parser.add_argument("--quick", action="store_true",
                        help=f"a {QUICK_LENGTH / 1e3:g} km line on {' and '.join(map(str, QUICK_WORKERS))} workers")
    args = parser.parse_args()
    args.length = args.length or (QUICK_LENGTH if args.quick else 10_000.0)
    args.workers = args.workers or list(QUICK_WORKERS if args.quick else (1, 2))

    with tempfile.TemporaryDirectory() as tmp:
        results = [run_speed(Path(tmp), speed, args) for speed in args.speed]
    for r in results:
        print_speed(r, args)
    base = next((r for r in results if r["speed"] == "constant"), None)
    if base is not None and len(results) > 1:
        print("against the constant speed of this run (ratios)")
        for r in results:
            if r is base:
                continue
            ratio = {w: {f: r["med"][w][f] / base["med"][w][f] for f in ("wall_time", "compute_time")}
                     for w in args.workers}
            times = "   ".join(f"{w} worker(s): whole run {ratio[w]['wall_time']:5.2f}x segments "
                               f"{ratio[w]['compute_time']:5.2f}x" for w in args.workers)
            print(f"  {r['speed']:9s} {times}   iterations (median) "
                  f"{np.median(r['iterations']) / max(np.median(base['iterations']), 1):5.2f}x   D1 error "
                  f"{r['d1'] / base['d1']:5.2f}x")
    print(f"  peak memory of this process          {peak_rss_mb():6.0f} MB")


if __name__ == "__main__":
    main()
