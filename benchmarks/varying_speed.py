"""Least squares on one recording at a constant speed, a varying one and a 10 Hz odometer's: iterations, time, weight.

Run: ``python benchmarks/varying_speed.py [--lengths 200 600] [--dense-length 80] [--repeat 1]``.

Each length (m) of FRA class 4 is simulated with 3 % noise at 130 km/h (``constant``), at
110 rising to 150 km/h over it (``varying``) and at the same with its speed as a 10 Hz
odometer gives it (``odometer``, :mod:`_odometer`, smoothed by ``railmc.read_recording``),
written as a recording and read back; least squares (conjugate gradients, ML weight) is
run on the whole recording (no settling), on one core. Prints per speed and length the
conjugate-gradient iterations, whether every stage converged, the solve's CPU time (median
of ``--repeat``), the ML weight, and whether the per-wheel model was used. On the records of
``--dense-length`` m (``0``: none) it also runs the dense oracle and prints the ratio of the
weights and the RMS difference of the estimates.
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
from _odometer import held_odometer  # noqa: E402

import railmc  # noqa: E402
from railmc.inference.least_squares import least_squares, uses_wheel_model  # noqa: E402
from railmc.inference.recording_problem import recording_problem  # noqa: E402
from railmc.params import SimulationParams, SpeedProfile  # noqa: E402

SPEEDS = ("constant", "varying", "odometer")


def recording(folder: Path, length: float, speed: str):
    """The recording's response and weighted data at ``speed``."""
    if speed == "constant":
        sim = SimulationParams.from_kmh(130.0)
    else:
        sim = SimulationParams(speed=SpeedProfile.from_kmh("position", [0.0, length], [110.0, 150.0]))
    measured = railmc.add_noise(railmc.simulate(railmc.fra_profile(length, track_class=4, seed=1), sim=sim), 0.03,
                                seed=1)
    path = railmc.write_recording(held_odometer(measured) if speed == "odometer" else measured,
                                  folder / f"{speed}-{length:g}.parquet")
    problem = recording_problem(railmc.read_recording(path), None, None, None, None)
    response = problem.record_response()
    return response, response.weigh(problem.acceleration[None, response.first:response.data_last + 1])


def solve(response, data, solver="cg"):
    t0 = time.process_time()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a stage stopped short is reported by the result's flag
        result = least_squares(response, data, anchored=False, end="open", solver=solver)
    return result, time.process_time() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--lengths", type=float, nargs="+", default=[200.0, 600.0])
    parser.add_argument("--dense-length", type=float, default=80.0, help="a length also solved densely (0: none)")
    parser.add_argument("--speed", choices=SPEEDS, nargs="+", default=list(SPEEDS))
    parser.add_argument("--repeat", type=int, default=1)
    args = parser.parse_args()
    lengths = sorted(set(args.lengths) | ({args.dense_length} if args.dense_length > 0 else set()))
    print("railmc least squares on one recording, FRA class 4, 3 % noise, ML weight, one core (CPU seconds)")
    with tempfile.TemporaryDirectory() as tmp:
        for length in lengths:
            for speed in args.speed:
                response, data = recording(Path(tmp), length, speed)
                runs = [solve(response, data) for _ in range(args.repeat)]
                result = runs[0][0]
                line = (f"  {length:6.0f} m {speed:9s} {response.n_unknowns:6d} unknowns  per-wheel model "
                        f"{'yes' if uses_wheel_model(response) else 'no ':3s}  iterations {result.iterations:3d}  "
                        f"converged {str(result.converged):5s}  {statistics.median(t for _, t in runs):6.1f} s  "
                        f"weight {result.weight:.3g}")
                if length == args.dense_length:
                    dense, t_dense = solve(response, data, "dense")
                    difference = np.sqrt(np.mean((result.estimate - dense.estimate) ** 2))
                    line += (f"  dense: weight {dense.weight:.3g} ({result.weight / dense.weight:.2f}x), estimates "
                             f"{difference * 1e3:.3f} mm RMS apart, {t_dense:.1f} s")
                print(line, flush=True)


if __name__ == "__main__":
    main()
