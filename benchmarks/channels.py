"""Channels stacked against the bounce alone, on recordings cut from the middle of a simulated line.

Run: ``python benchmarks/channels.py [--seeds 1-5] [--shortest 0.3] [--sets bounce,gyro]``.

For each profile seed: FRA class 4 over ``--total`` m (waves from ``--shortest`` m to 50 m),
simulated at 150 km/h, 3 % noise on every channel (:func:`railmc.add_noise`, noise seed
``seed + 100``), cut ``--cut`` m into it for ``--length`` m (the car in motion on rough track at
its first sample, as a real line gives it), written with every channel of the sets
(:func:`railmc.write_recording`) and read back (:func:`railmc.read_recording`: an unknown
start), then inferred by least squares from each set of :data:`SETS` (``railmc.infer(rec,
channels=...)``, the default open start and settling). Printed per seed and set: the D1 error
(the std of the error band-passed to 3-25 m, past the settling, mm), its part at the axle
comb's 6 m and 2 m waves (5.5-6.5 m, 1.9-2.1 m), each channel's noise estimate and the prior's
weight; then the range of the D1 error per set. The README's numbers of a gyro's pitch rate
(``--seeds 1-8``; ``--shortest 1 --seeds 1-3`` for railmc's default profile band) came from it.
"""
from __future__ import annotations

import argparse
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

import railmc
from railmc.model.vehicle import CHANNELS
from railmc.quality.filters import band_pass

#: The channel sets compared, by name.
SETS = {
    "bounce": ("bogie_acceleration",),
    "gyro": ("bogie_acceleration", "bogie_pitch_rate"),
    "gyros": ("bogie_acceleration", "bogie_pitch_rate", "trailing_bogie_pitch_rate"),
    "pitch": ("bogie_acceleration", "bogie_pitch_acceleration"),
    "axle_boxes": ("bogie_acceleration", "axle_box_acceleration_1", "axle_box_acceleration_2",
                   "axle_box_acceleration_3", "axle_box_acceleration_4"),
}


def seeds_of(text: str) -> list[int]:
    if "-" in text:
        a, b = (int(v) for v in text.split("-"))
        return list(range(a, b + 1))
    return [int(v) for v in text.split(",")]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", default="1-5", help="profile seeds: 'a-b' or 'a,b,...'")
    parser.add_argument("--sets", default="bounce,gyro", help=f"comma-separated, of {', '.join(SETS)}")
    parser.add_argument("--shortest", type=float, default=0.3, help="the profile's shortest wave (m)")
    parser.add_argument("--total", type=float, default=520.0, help="the simulated line (m)")
    parser.add_argument("--cut", type=float, default=60.0, help="where the recording starts on it (m)")
    parser.add_argument("--length", type=float, default=400.0, help="the recording's length (m)")
    parser.add_argument("--noise", type=float, default=0.03, help="fraction of each channel's std")
    args = parser.parse_args()
    sets = {name: SETS[name] for name in args.sets.split(",")}
    written = sorted({c for chosen in sets.values() for c in chosen if c != "bogie_acceleration"},
                     key=list(CHANNELS).index)
    d1: dict[str, list[float]] = {name: [] for name in sets}
    with tempfile.TemporaryDirectory() as tmp:
        for seed in seeds_of(args.seeds):
            t0 = time.perf_counter()
            sim = railmc.simulate(railmc.fra_profile(args.total, track_class=4, seed=seed,
                                                     band=(args.shortest, 50.0)))
            noisy = railmc.add_noise(sim, args.noise, seed=seed + 100)
            x = sim["x"].values
            a, b = (int(i) for i in np.searchsorted(x, [args.cut, args.cut + args.length]))
            path = railmc.write_recording(noisy.isel(scan=slice(a, b)), Path(tmp) / f"rec{seed}.csv",
                                          channels=written)
            rec = railmc.read_recording(path)
            actual = np.interp(rec["x"].values + x[a], x, sim["profile"].values)
            dx = float(rec["x"].values[1] - rec["x"].values[0])
            for name, chosen in sets.items():
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    result = railmc.infer(rec, channels=list(chosen))
                inferred = result["inferred_profile"].values
                ok = np.isfinite(inferred)
                error = 1e3 * (inferred - actual)[ok]
                parts = [float(np.std(band_pass(error, dx, band))) for band in ((3.0, 25.0), (5.5, 6.5), (1.9, 2.1))]
                d1[name].append(parts[0])
                noise = ", ".join(f"{v:.3f}" for v in result["noise_level_estimate"].values)
                print(f"seed {seed} {name:>10}: D1 {parts[0]:.3f} mm (6 m {parts[1]:.3f}, 2 m {parts[2]:.3f}); "
                      f"noise {noise}; weight {float(result['regularisation_weight']):.3g}", flush=True)
            print(f"seed {seed}: {time.perf_counter() - t0:.0f} s", flush=True)
    for name, values in d1.items():
        print(f"{name:>10}: D1 error {min(values):.3f}-{max(values):.3f} mm over {len(values)} profiles")


if __name__ == "__main__":
    main()
