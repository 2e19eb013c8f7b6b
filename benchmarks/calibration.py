"""Calibration on a reference section: a line surveyed under every real condition at once, before and after.

Run: ``python benchmarks/calibration.py [--length 2000] [--reference 600] [--workers 2]
[--true-model]``: 8 minutes on two cores (the calibration 28 s, each survey 3-4 minutes), 11 with
``--true-model``; ``--length 800 --reference 400`` in about 3.

FRA class 5 at 110-150 km/h (a speed profile, knots every 500 m) over ``--length`` m plus
60 m before and after, with ``--dips`` (8 m cosine dips, depth mm, at positions along the
recording, so that the line has segments at the intervention limit), run by a vehicle and
track whose eight Monte Carlo properties are drawn 5 % off railmc's believed ones
(:func:`railmc.perturb`, seed ``--vehicle-seed``); 3 % white noise on the bounce, the
sensor's gain +2 %, bias 0.02 m s-2 and 1 % pink noise, the logger of
``benchmarks/logger.py`` (a causal Butterworth of order 2 at 110 Hz and 16-bit
quantisation, stated in the file), the odometer of ``benchmarks/_odometer.py`` (10 Hz,
0.1 m/s noise, held) 0.5 % long. The recording is cut 60 m in (an open start), written and
read back. The reference: the true longitudinal level over the recording's first
``--reference`` m, in a chainage ``--chainage-shift`` m ahead of the recording's positions.

The recording is calibrated on the reference (:func:`railmc.calibrate`, properties chosen
by sensitivity) and surveyed as a line (:func:`railmc.infer_line`, 600 m segments, on
``--workers`` local workers) twice: as read under the believed vehicle and track, and with
the calibration applied (:meth:`railmc.Calibration.apply`, its vehicle and track), and with
``--true-model`` a third time, calibrated under the true vehicle and track (what a perfect
estimate of the properties would give). Printed:
the calibration against the truth, and per survey, over the 200 m segments past the
reference: the D1 standard deviation's bias and its mean absolute error, how low the D1
peaks read on average and at worst, and the intervention (or worse) segments found, missed
and falsely flagged, each such segment's D1 peak read and actual.
"""
from __future__ import annotations

import argparse
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
from _odometer import held_odometer

import railmc
from railmc import LoggerParams
from railmc.params import GRAVITY, SimulationParams, SpeedProfile
from railmc.recording import pink_noise
from railmc.reporting.survey import survey_segments
from railmc.studies.line import LineSettings, infer_line, line_profile, open_line

MARGIN = 60.0
LOGGER = LoggerParams(order=2, cutoff_hz=110.0, quantisation_step=2 * 2 * GRAVITY / 2**16)
GAIN, BIAS, PINK, ODOMETER_LONG = 1.02, 0.02, 0.01, 1.005
WORST = ("intervention", "immediate_action")


def make_line(args):
    """The simulation, its recording's dataset (before writing) and the measuring vehicle's draw."""
    total = args.length + 2 * MARGIN
    profile = railmc.fra_profile(total, track_class=5, seed=args.seed)
    x = profile["x"].values
    values = profile.values.copy()
    for part in args.dips.split(","):
        at, depth = (float(v) for v in part.split(":"))
        start = MARGIN + at
        inside = (x >= start) & (x <= start + 8.0)
        values[inside] -= 1e-3 * depth * 0.5 * (1.0 - np.cos(2.0 * np.pi * (x[inside] - start) / 8.0))
    profile = profile.copy(data=values)
    vehicle, track, drawn = railmc.perturb(uncertainty=0.05, seed=args.vehicle_seed)
    knots = np.linspace(0.0, total, max(2, int(total // 500) + 1))
    kmh = 130.0 + 20.0 * np.sin(np.arange(knots.size) * 1.3)
    sim = railmc.simulate(profile, vehicle=vehicle, track=track,
                          sim=SimulationParams(speed=SpeedProfile.from_kmh("position", knots, kmh)))
    noisy = railmc.add_noise(sim, 0.03, seed=args.seed + 100, channels=["bogie_acceleration"])
    rng = np.random.default_rng(args.seed + 200)
    bounce = noisy["bogie_acceleration"].values
    dt = float(np.median(np.diff(sim["time"].values)))
    sensed = GAIN * bounce + BIAS + pink_noise(bounce.size, dt, PINK * float(np.std(bounce)), rng)
    data = noisy.copy()
    data["bogie_acceleration"] = data["bogie_acceleration"].copy(data=sensed)
    data = railmc.log_channels(data, LOGGER)
    data = held_odometer(data)
    data["speed"] = data["speed"] * ODOMETER_LONG
    return sim, data, drawn


def truth_at(recording, sim) -> np.ndarray:
    """The true elevation under the leading wheel at each scan's time."""
    at = np.interp(recording["time"].values, sim["time"].values, sim["x"].values)
    return np.interp(at, sim["x"].values, sim["profile"].values)


def survey(recording, truth, store: Path, settings: LineSettings, workers: int, past: float):
    """The line's whole 200 m segments (nine tenths inferred at least) starting at or after ``past`` (m, the line's
    x; 1 m before it too, for the odometer's adjustment)."""
    run = infer_line(recording, store, settings=settings, workers=workers, truth=truth)
    assert run.ok, run.failed
    segments = survey_segments(line_profile(open_line(store)))
    length = segments["segment_end"].values - segments["segment_start"].values
    keep = ((segments["segment_start"].values >= past - 1.0) & (length >= 0.99 * segments.attrs.get(
        "limit_std_segment_length", 200.0)) & (segments["inferred_fraction"].values >= 0.9))
    return segments.isel(segment=np.flatnonzero(keep))


def describe(name: str, segments) -> None:
    std, actual = 1e3 * segments["D1_std"].values, 1e3 * segments["actual_D1_std"].values
    peak, actual_peak = 1e3 * segments["D1_max"].values, 1e3 * segments["actual_D1_max"].values
    low = actual_peak - peak
    truly = np.isin(segments["actual_limit_class"].values, WORST)
    read = np.isin(segments["limit_class"].values, WORST)
    print(f"{name:>12}: {std.size} segments of 200 m: D1 std bias {np.mean(std - actual):+.3f} mm (mean |error| "
          f"{np.mean(np.abs(std - actual)):.3f} mm); D1 peaks low by {np.mean(low):+.3f} mm on average "
          f"({np.max(low):+.3f} at worst); intervention or worse: {int((truly & read).sum())} of {int(truly.sum())} "
          f"found, {int((read & ~truly).sum())} false alarm(s)", flush=True)
    for k in np.flatnonzero(truly | read):
        print(f"{'':>14}{segments['segment_start'].values[k]:7.1f}-{segments['segment_end'].values[k]:7.1f} m: D1 max "
              f"{peak[k]:.2f} mm read, {actual_peak[k]:.2f} mm actual; class {segments['limit_class'].values[k]} "
              f"read, {segments['actual_limit_class'].values[k]} actual")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--length", type=float, default=2000.0, help="the recording (m)")
    parser.add_argument("--reference", type=float, default=600.0, help="the reference section, from its start (m)")
    parser.add_argument("--chainage-shift", type=float, default=2.0,
                        help="the reference's chainage less the recording's position at its first sample (m)")
    parser.add_argument("--dips", default="700:13,1100:14,1500:13,1700:15",
                        help="dips 'at:depth_mm,...' along the recording (8 m long)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--vehicle-seed", type=int, default=2)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--true-model", action="store_true",
                        help="survey the calibrated recording under the true vehicle and track as well (the bound)")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    args.dips = ",".join(d for d in args.dips.split(",") if float(d.split(":")[0]) < args.length - 20.0)

    t0 = time.perf_counter()
    sim, data, drawn = make_line(args)
    x = sim["x"].values
    a, b = (int(i) for i in np.searchsorted(x, [x[0] + MARGIN, x[0] + MARGIN + args.length]))
    off = drawn.values / drawn["nominal"].values - 1.0
    print("measuring vehicle and track against the believed: "
          + ", ".join(f"{p} {100 * v:+.1f} %" for p, v in zip(drawn["property"].values, off)))
    with tempfile.TemporaryDirectory() as tmp:
        path = railmc.write_recording(data.isel(scan=slice(a, b)), Path(tmp) / "rec.csv")
        recording = railmc.read_recording(path)
        truth = truth_at(recording, sim)
        inside = (x >= x[a] - 5.0) & (x <= x[a] + args.reference)
        reference = (x[inside] - x[a] + args.chainage_shift, sim["profile"].values[inside])
        print(f"simulated and recorded in {time.perf_counter() - t0:.0f} s", flush=True)

        t0 = time.perf_counter()
        calibration = railmc.calibrate(recording, reference)
        print(f"calibrated in {time.perf_counter() - t0:.0f} s", flush=True)
        print(calibration.table())
        gain = calibration.gain["bogie_acceleration"]
        scale = calibration.odometer_scale
        print(f"against the truth: gain {100 * (gain / GAIN - 1):+.3f} %, bias "
              f"{calibration.bias['bogie_acceleration'] - BIAS:+.4f} m s-2, odometer scale "
              f"{100 * (scale * ODOMETER_LONG - 1):+.4f} % (the sleeper-passing line's "
              f"{100 * (calibration.sleeper_scale * ODOMETER_LONG - 1):+.4f} %), offset "
              f"{calibration.odometer_offset - args.chainage_shift:+.3f} m; properties (estimate / truth - 1): "
              + ", ".join(
                  f"{p} {100 * (v / float(drawn.sel(property=p)) - 1):+.1f} %" if p in drawn["property"].values
                  else f"{p} {100 * (v / getattr(railmc.VehicleParams(), p, 1.0) - 1):+.1f} % (truth believed)"
                  for p, v in calibration.properties.items()), flush=True)

        past = args.reference
        t0 = time.perf_counter()
        before = survey(recording, truth, Path(tmp) / "before.zarr", LineSettings(), args.workers, past)
        print(f"surveyed as read in {time.perf_counter() - t0:.0f} s", flush=True)
        t0 = time.perf_counter()
        applied = calibration.apply(recording)
        after = survey(applied, truth, Path(tmp) / "after.zarr",
                       LineSettings(vehicle=calibration.vehicle, track=calibration.track), args.workers,
                       past + args.chainage_shift)
        print(f"surveyed calibrated in {time.perf_counter() - t0:.0f} s", flush=True)
        bound = None
        if args.true_model:
            vehicle, track, _ = railmc.perturb(uncertainty=0.05, seed=args.vehicle_seed)
            bound = survey(applied, truth, Path(tmp) / "bound.zarr", LineSettings(vehicle=vehicle, track=track),
                           args.workers, past + args.chainage_shift)
    print(f"the survey past the reference's {args.reference:g} m, {args.length:g} m of FRA class 5 at 110-150 km/h:")
    describe("as read", before)
    describe("calibrated", after)
    if bound is not None:
        describe("true model", bound)


if __name__ == "__main__":
    main()
