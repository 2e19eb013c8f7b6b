"""Coverage of the survey's draws: a line measured by a vehicle whose properties are off the believed ones.

Run: ``python benchmarks/draws_coverage.py [--length 2000] [--track-class 5] [--samples 16]
[--uncertainty 0.05] [--off 0.05] [--workers 2]``.

An FRA profile with dips (``--dips``: depth_mm at positions along the recording) is run over
by a vehicle and track drawn ``--off`` from railmc's default ones (:func:`railmc.perturb` of
the Monte Carlo study's properties, seed ``--vehicle-seed``) at a constant 150 km/h, with 3 %
noise; a recording of ``--length`` m is cut from the middle of it (the car in motion on
rough track at its first sample: an unknown, open start), written and read back, and
inferred as a line on ``--workers`` local workers under the believed (default) vehicle and
track, with ``--samples`` posterior draws per segment under vehicles and tracks drawn
``--uncertainty`` off (:class:`railmc.studies.line.LineSettings`). The survey then grades
it per 200 m (:func:`railmc.reporting.survey.survey_segments`, risk 0.1).

Printed: the share of segments whose 90 % interval of the D1 standard deviation
(``D1_std_lo`` .. ``D1_std_hi``) holds the actual value (issue's target >= 80 %), where the
misses fall (the actual below or above the interval), the estimate's mean bias and the
interval's mean half-width; and for each truly intervention (or worse) segment its
``P_intervention``, ``P_immediate_action`` and whether it is at risk.
"""
from __future__ import annotations

import argparse
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

import railmc
from railmc.params import SimulationParams
from railmc.reporting.survey import survey_segments
from railmc.studies.line import LineSettings, infer_line, line_profile, open_line

SPEED_KMH = 150.0


def dips_of(text: str) -> list[tuple[float, float]]:
    """'at:depth_mm,...' (positions along the recording, m) as pairs."""
    return [tuple(float(v) for v in part.split(":")) for part in text.split(",") if part]  # type: ignore[misc]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--length", type=float, default=2000.0, help="the recording (m)")
    parser.add_argument("--cut", type=float, default=150.0, help="where the recording starts on the simulated line")
    parser.add_argument("--track-class", type=int, default=5)
    parser.add_argument("--profile-seed", type=int, default=4)
    parser.add_argument("--dips", default="500:12,1300:18", help="dips 'at:depth_mm,...' (8 m long)")
    parser.add_argument("--off", type=float, default=0.05, help="relative std of the measuring vehicle's draw")
    parser.add_argument("--vehicle-seed", type=int, default=2)
    parser.add_argument("--samples", type=int, default=16)
    parser.add_argument("--uncertainty", type=float, default=0.05, help="property_uncertainty of the draws")
    parser.add_argument("--segment-length", type=float, default=600.0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=7)
    args = parser.parse_args()
    warnings.simplefilter("ignore")

    total = args.length + 2 * args.cut
    profile = railmc.fra_profile(total, track_class=args.track_class, seed=args.profile_seed)
    x = profile["x"].values
    values = profile.values.copy()
    for at, depth in dips_of(args.dips):
        start = args.cut + at
        inside = (x >= start) & (x <= start + 8.0)
        values[inside] -= 1e-3 * depth * 0.5 * (1.0 - np.cos(2.0 * np.pi * (x[inside] - start) / 8.0))
    profile = profile.copy(data=values)
    vehicle, track, drawn = railmc.perturb(uncertainty=args.off, seed=args.vehicle_seed)
    off = drawn.values / drawn["nominal"].values - 1.0
    print("measuring vehicle and track against the believed: "
          + ", ".join(f"{p} {100 * v:+.1f} %" for p, v in zip(drawn["property"].values, off)), flush=True)
    t0 = time.perf_counter()
    sim = railmc.simulate(profile, vehicle=vehicle, track=track, sim=SimulationParams(speed=SPEED_KMH / 3.6))
    noisy = railmc.add_noise(sim, 0.03, seed=args.seed)
    xs = sim["x"].values
    a, b = (int(i) for i in np.searchsorted(xs, [xs[0] + args.cut, xs[0] + args.cut + args.length]))
    settings = LineSettings(segment_length=args.segment_length, samples=args.samples,
                            property_uncertainty=args.uncertainty, seed=args.seed)
    with tempfile.TemporaryDirectory() as tmp:
        path = railmc.write_recording(noisy.isel(scan=slice(a, b)), Path(tmp) / "rec.csv")
        recording = railmc.read_recording(path)
        truth = np.interp(recording["x"].values + float(xs[a]), xs, sim["profile"].values)
        print(f"simulated and recorded in {time.perf_counter() - t0:.0f} s", flush=True)
        t0 = time.perf_counter()
        run = infer_line(recording, Path(tmp) / "line.zarr", settings=settings, workers=args.workers, truth=truth)
        print(f"line inferred in {time.perf_counter() - t0:.0f} s on {args.workers} workers "
              f"({len(run.ran)} segments, failed {run.failed})", flush=True)
        segments = survey_segments(line_profile(open_line(Path(tmp) / "line.zarr")), speed_kmh=SPEED_KMH, risk=0.1)
    lo, hi = (1e3 * segments[v].values for v in ("D1_std_lo", "D1_std_hi"))
    actual, estimate = 1e3 * segments["actual_D1_std"].values, 1e3 * segments["D1_std"].values
    inside = (lo <= actual) & (actual <= hi)
    n = inside.size
    print(f"D1 std 90 % interval holds the truth in {int(inside.sum())} of {n} segments ({100 * inside.mean():.0f} %; "
          f"actual below {int((actual < lo).sum())}, above {int((actual > hi).sum())})")
    print(f"D1 std: estimate - actual {np.mean(estimate - actual):+.3f} mm mean ({np.min(estimate - actual):+.3f} to "
          f"{np.max(estimate - actual):+.3f}), interval half-width {np.mean(hi - lo) / 2:.3f} mm mean; actual "
          f"{np.min(actual):.3f}-{np.max(actual):.3f} mm")
    for k in range(n):
        print(f"  {segments['segment_start'].values[k]:6.0f}-{segments['segment_end'].values[k]:6.0f} m: actual "
              f"{actual[k]:.3f}, estimate {estimate[k]:.3f}, interval {lo[k]:.3f}-{hi[k]:.3f} mm"
              f"{'' if inside[k] else '  MISS'}; actual class {segments['actual_limit_class'].values[k]}, "
              f"P_intervention {segments['P_intervention'].values[k]:.2f}")
    worst = np.isin(segments["actual_limit_class"].values, ["intervention", "immediate_action"])
    if worst.any():
        p = segments["P_intervention"].values[worst]
        print(f"truly intervention or worse: {int(worst.sum())} segments, P_intervention "
              + ", ".join(f"{v:.2f}" for v in p) + f"; at risk 0.1: {int(segments['at_risk'].values[worst].sum())}")
    else:
        print("no segment is truly intervention or worse")


if __name__ == "__main__":
    main()
