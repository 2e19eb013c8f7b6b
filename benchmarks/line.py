"""A whole line surveyed on Dask: a 10 km recording inferred in segments on 1 and on 2 workers.

Run: ``python benchmarks/line.py [--repeat 1] [--length 10000] [--speed varying|constant]``.
A 10 km FRA class-4 line is simulated (at a speed varying between 110 and 150 km/h, or at a
constant 130 km/h), written as a recording with 3 % noise and read back; then the line is
inferred (``railmc.studies.line.infer_line``, 600 m segments, 60 m settling) on a local
cluster of 1 and of 2 single-threaded workers. Prints the medians of the runs: the whole
run, its segments (cluster start excluded), the 2-worker speed-up against the 1-worker run
of the same segments, the segments' own work, and the peak resident memory of each worker
(``ru_maxrss`` of the worker processes) and of this process.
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


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def make_recording(path: Path, length: float, speed: str) -> None:
    import railmc
    from railmc.params import SimulationParams, SpeedProfile

    profile = railmc.fra_profile(length, track_class=4, seed=1)
    if speed == "varying":
        knots = np.linspace(0.0, length, int(length // 1000) + 1)
        kmh = 130.0 + 20.0 * np.sin(np.arange(knots.size) * 1.3)
        sim = SimulationParams(speed=SpeedProfile.from_kmh("position", knots, kmh))
    else:
        sim = SimulationParams.from_kmh(130.0)
    measured = railmc.add_noise(railmc.simulate(profile, sim=sim), 0.03, seed=1)
    railmc.write_recording(measured, path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--length", type=float, default=10_000.0, help="line length (m)")
    parser.add_argument("--speed", choices=("varying", "constant"), default="varying")
    args = parser.parse_args()

    from distributed import Client, LocalCluster

    import railmc
    from railmc.studies.line import LineSettings, infer_line, open_line

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        t0 = time.perf_counter()
        make_recording(tmp / "line.parquet", args.length, args.speed)
        recording = railmc.read_recording(tmp / "line.parquet")
        t_make = time.perf_counter() - t0
        settings = LineSettings()
        runs = {1: [], 2: []}
        memory = {1: [], 2: []}
        work = {1: [], 2: []}
        for k in range(args.repeat):
            for workers in (1, 2):
                t0 = time.perf_counter()
                with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                                  silence_logs=logging.ERROR) as cluster, Client(cluster) as client:
                    t_cluster = time.perf_counter() - t0
                    out = tmp / f"w{workers}-{k}.zarr"
                    run = infer_line(recording, out, settings=settings, client=client)
                    assert run.ok, run.failed
                    rss = client.run(lambda: resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0)
                run.wall_time += t_cluster
                runs[workers].append(run)
                memory[workers].append(max(rss.values()))
                work[workers].append(float(np.nansum(open_line(out)["wall_time"].values)))
        n_segments = open_line(tmp / "w1-0.zarr").sizes["segment"]
        iterations = open_line(tmp / "w1-0.zarr")["iterations"].values
    med = {w: {f: statistics.median(getattr(r, f) for r in rs) for f in ("wall_time", "compute_time")}
           for w, rs in runs.items()}
    print(f"railmc line benchmark: {args.length / 1e3:g} km FRA class 4, speed {args.speed}, 3 % noise, "
          f"{n_segments} segments of {settings.segment_length:g} m (settling {settings.settling:g} m); "
          f"medians of {args.repeat}")
    print(f"  recording made and read back       {t_make:7.1f} s")
    print(f"  conjugate-gradient iterations      median {np.median(iterations):.0f}, max {iterations.max():.0f} "
          "per segment")
    for w in (1, 2):
        print(f"  {w} worker(s): whole run           {med[w]['wall_time']:7.1f} s   segments "
              f"{med[w]['compute_time']:7.1f} s   segments' own work {statistics.median(work[w]):7.1f} s   "
              f"peak worker memory {max(memory[w]):6.0f} MB")
    print(f"  speed-up 2 workers vs 1 (segments)    {med[1]['compute_time'] / med[2]['compute_time']:.2f}x")
    print(f"  speed-up 2 workers vs 1 (whole run)   {med[1]['wall_time'] / med[2]['wall_time']:.2f}x")
    print(f"  peak memory of this process          {peak_rss_mb():6.0f} MB")


if __name__ == "__main__":
    main()
