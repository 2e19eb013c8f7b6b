"""A logger's filter and a sensor's gain, bias and pink noise on a recording cut mid-line, uncorrected and corrected.

Run: ``python benchmarks/logger.py [--length 600] [--seed 1]`` (``--length 2000`` for the
2 km of the measurement: about 4 minutes in all on two cores).

FRA class 5 at 130 km/h over ``--length`` m plus 60 m before and after, simulated once; 3 %
white noise on the bounce (:func:`railmc.add_noise`) in every condition; the recording cut
60 m in (the car in motion on rough track at its first sample, its start unknown), written
(:func:`railmc.write_recording`) and read back (:func:`railmc.read_recording`), inferred by
least squares (:func:`railmc.infer`, the open start, the default settling). Conditions:

- ``ideal``: the model's own channel;
- ``logger``: a causal anti-alias Butterworth (order 2 at 110 Hz: a 2.05 ms delay, 7.4 cm
  at 130 km/h) and 16-bit quantisation over +-2 g (:func:`railmc.log_channels`);
- ``sensor``: gain +2 %, a bias of 0.02 m s-2 and pink (1/f) noise of ``--pink`` of the
  channel's std (from 1 / duration to the Nyquist rate), added before the logger would be;
- ``all``: both.

Each is inferred uncorrected (the recording read without logger settings: today's railmc) and
corrected: read with :class:`railmc.LoggerParams` of its logger (``filter="none"`` where there
is none) and the default drift treatment (each channel's level out, the data and the model
high-passed below 70 m; ``--drift-wavelength``, ``--drift`` to try others).
Printed (ratios to the ideal recording uncorrected and corrected): the RMS error of the
whole profile past the settling (mm), its D1 (3-25 m) part, its part at waves longer than
70 m, and the shift of the inferred D1 profile against the truth (cm, positive: the inferred
features further along the line; the lag of their cross-correlation, interpolated between
scans).
"""
from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

import railmc
from railmc import LoggerParams
from railmc.params import GRAVITY
from railmc.quality.filters import band_pass
from railmc.recording import pink_noise

SPEED_KMH = 130.0
MARGIN = 60.0  # m simulated before the recording's first sample and after its last
SETTLING = 30.0  # m: railmc's default settling of an open start (not scored)
#: The logger of the measurement: a 2 ms delay (7.4 cm at 130 km/h) and 16 bits over +-2 g.
LOGGER = LoggerParams(order=2, cutoff_hz=110.0, quantisation_step=2 * 2 * GRAVITY / 2**16)
GAIN, BIAS = 1.02, 0.02


def shift_cm(inferred: np.ndarray, actual: np.ndarray, dx: float) -> float:
    """How far (cm) ``inferred`` lies ahead of ``actual``, further along the line (their D1 parts' cross-correlation
    peak): a delay in time reads the profile late, its features further along."""
    a, b = band_pass(actual, dx, (3.0, 25.0)), band_pass(inferred, dx, (3.0, 25.0))
    lags = np.arange(-20, 21)
    c = np.array([np.sum(a[20:-20] * np.roll(b, -k)[20:-20]) for k in lags])
    k = int(np.argmax(c))
    frac = 0.0
    if 0 < k < lags.size - 1:
        frac = 0.5 * (c[k - 1] - c[k + 1]) / (c[k - 1] - 2 * c[k] + c[k + 1])
    return 100.0 * (lags[k] + frac) * dx


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--length", type=float, default=600.0, help="the recording's length (m)")
    parser.add_argument("--seed", type=int, default=1, help="the profile's seed")
    parser.add_argument("--pink", type=float, default=0.01, help="pink noise, a fraction of the channel's std")
    parser.add_argument("--conditions", default="ideal,logger,sensor,all")
    parser.add_argument("--drift-wavelength", type=float, default=LoggerParams().drift_wavelength,
                        help="LoggerParams.drift_wavelength of the corrected runs (m)")
    parser.add_argument("--profile-errors", action="store_true", help="print the RMS error by 50 m too")
    parser.add_argument("--drift", default=LoggerParams().drift, help="LoggerParams.drift of the corrected runs")
    args = parser.parse_args()
    sim = railmc.simulate(railmc.fra_profile(args.length + 2 * MARGIN, track_class=5, seed=args.seed),
                          sim=railmc.SimulationParams.from_kmh(SPEED_KMH))
    noisy = railmc.add_noise(sim, 0.03, seed=args.seed + 100, channels=["bogie_acceleration"])
    x = sim["x"].values
    a, b = (int(i) for i in np.searchsorted(x, [MARGIN, MARGIN + args.length]))
    dt = 0.002
    rng = np.random.default_rng(args.seed + 200)
    bounce = noisy["bogie_acceleration"].values
    sensed = GAIN * bounce + BIAS + pink_noise(bounce.size, dt, args.pink * float(np.std(bounce)), rng)
    rms_ideal: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        for condition in args.conditions.split(","):
            data = noisy.copy()
            if condition in ("sensor", "all"):
                data["bogie_acceleration"] = data["bogie_acceleration"].copy(data=sensed)
            logger = LoggerParams(filter="none", drift=args.drift, drift_wavelength=args.drift_wavelength)
            if condition in ("logger", "all"):
                data = railmc.log_channels(data, LOGGER)
                logger = dataclasses.replace(LOGGER, drift=args.drift, drift_wavelength=args.drift_wavelength)
            data.attrs.pop("logger", None)  # the file states no logger: read as today unless one is given
            path = railmc.write_recording(data.isel(scan=slice(a, b)), Path(tmp) / f"{condition}.csv")
            for corrected in (False, True):
                t0 = time.perf_counter()
                rec = railmc.read_recording(path, logger=logger if corrected else None)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    result = railmc.infer(rec)
                xr_ = rec["x"].values
                dx = float(xr_[1] - xr_[0])
                actual = np.interp(xr_ + x[a], x, sim["profile"].values)
                inferred = result["inferred_profile"].values
                ok = np.isfinite(inferred) & (xr_ >= SETTLING)
                error = 1e3 * (inferred - actual)
                rms = float(np.sqrt(np.mean(error[ok] ** 2)))
                d1 = float(np.std(band_pass(error[ok], dx, (3.0, 25.0))))
                long = float(np.std(error[ok] - band_pass(error[ok], dx, (1.0, 70.0))))
                shift = shift_cm(inferred[ok], actual[ok], dx)
                if condition == "ideal":
                    rms_ideal[corrected] = rms
                ratio = "" if len(rms_ideal) < 2 else (
                    f" ({rms / rms_ideal[False]:.2f}x / {rms / rms_ideal[True]:.2f}x ideal)")
                if args.profile_errors:
                    edges = np.arange(0.0, xr_[-1] + 50.0, 50.0)
                    pieces = [float(np.sqrt(np.mean(error[ok & (xr_ >= lo) & (xr_ < lo + 50.0)] ** 2)))
                              for lo in edges[:-1] if np.any(ok & (xr_ >= lo) & (xr_ < lo + 50.0))]
                    print("   RMS by 50 m:", " ".join(f"{v:.2f}" for v in pieces))
                print(f"{condition:>7} {'corrected' if corrected else 'as today':>10}: RMS {rms:.3f} mm{ratio}, "
                      f"D1 {d1:.3f} mm, >70 m {long:.3f} mm, shift {shift:+.1f} cm, weight "
                      f"{float(result['regularisation_weight']):.3g} ({time.perf_counter() - t0:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
