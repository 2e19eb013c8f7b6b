"""VTI speed: the fast Numba path against the reference path, the track window against the full line.

Run: ``python benchmarks/vti.py [--repeat 5] [--quick]``. Prints medians of repeated runs and
ratios measured in the same run, since the machine is shared and noisy:

- the fast path against the reference (per-step sparse assembly) path on the paper's 50 m case;
- a batch of 100 candidates x 10 scans from a stored state (what the CE evaluates);
- the cost per scan of 100 m, 1 km and 10 km profiles with the default track window, and of
  the full line (up to 800 m) beside it;
- sub-steps 1, 4 and 8, and linear against Hertz contact, on 1 km.
"""
from __future__ import annotations

import argparse
import time

import numpy as np
from _timing import timed

import railmc
from railmc.model.integrate import reference_vti
from railmc.params import ContactParams, SimulationParams
from railmc.simulation import as_profile, prepare_run, resolve_params


def prepared(length, sim=None, contact=None):
    vehicle, track, contact, sim = resolve_params(None, None, contact, sim)
    run = prepare_run(as_profile(railmc.fra_profile(length, track_class=4, seed=1)), vehicle, track, contact, sim)
    model = run.model
    u0 = model.static_state(run.elevations)
    return run, model, u0, model.compression(u0, run.elevations, 0)


def kernel_time(run, model, u0, d0, repeat):
    """Median seconds of the kernel over the whole run (after a first call that fills the caches)."""
    n = run.layout.n_scans - 1

    def fast():
        U = u0[None].copy()
        model.run(U, np.zeros_like(U), np.zeros_like(U), d0[None].copy(), run.elevations[None], 0, n)

    fast()
    return timed(fast, repeat), n


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--reference-steps", type=int, default=300,
                        help="steps of the reference path timed (its rate is per step)")
    parser.add_argument("--quick", action="store_true", help="leave out the 10 km run and the 800 m full line")
    args = parser.parse_args()

    t0 = time.perf_counter()
    run, model, u0, d0 = prepared(50.0)
    t_setup0 = time.perf_counter()
    _ = model.kernel_inputs  # factorisation of the track's effective stiffness
    t_factor = time.perf_counter() - t_setup0
    t_fast, n = kernel_time(run, model, u0, d0, args.repeat)
    t_import = time.perf_counter() - t0
    n_ref = min(args.reference_steps, n)
    t_ref = timed(lambda: reference_vti(model, run.elevations, u0, n_ref), max(3, args.repeat // 2))

    # a batch of 100 candidate profiles x 10 scans from a stored state inside the profile
    start = int(run.layout.profile_scans[100])
    U = u0[None].copy()
    V, A, D = np.zeros_like(U), np.zeros_like(U), d0[None].copy()
    model.run(U, V, A, D, run.elevations[None], 0, start)
    rng = np.random.default_rng(0)
    batch = np.repeat(run.elevations[None], 100, axis=0)
    batch[:, start + 1:start + 11] += rng.normal(0, 1e-3, (100, 10))

    def batch_run():
        Ub, Vb, Ab, Db = (np.repeat(X, 100, axis=0) for X in (U, V, A, D))
        model.run(Ub, Vb, Ab, Db, batch, start, 10)

    batch_run()
    t_batch = timed(batch_run, args.repeat)
    print(f"railmc VTI benchmark: FRA class 4, 150 km/h; medians of {args.repeat}")
    meshed = (f"a {model.layout.n_elements * model.layout.element_length:.0f} m window of the "
              f"{model.layout.n_full_elements * model.layout.element_length:.0f} m track meshed")
    print(f"  50 m profile ({n + 1} scans, {model.n_dof} DOFs, {meshed}):")
    print(f"    fast path       {n / t_fast:10.0f} coupled steps/s   ({t_fast * 1e3:.1f} ms per run)")
    print(f"    reference path  {n_ref / t_ref:10.0f} coupled steps/s   ({n_ref} steps timed)")
    print(f"    ratio fast/reference   {(n / t_fast) / (n_ref / t_ref):.1f}x")
    print(f"    batch 100 x 10  {1000 / t_batch:10.0f} candidate-steps/s ({t_batch * 1e3:.2f} ms per batch)")
    print(f"    set-up: factorisation {t_factor * 1e3:.1f} ms; import + kernel load + first runs {t_import:.2f} s")

    print("  cost per scan with the length (default track window, and the full line beside it):")
    lengths = (100.0, 1000.0) if args.quick else (100.0, 1000.0, 10000.0)
    for length in lengths:
        repeat = args.repeat if length < 5000 else 1
        t_window, n = kernel_time(*prepared(length), repeat)
        t_sim = timed(lambda length=length: railmc.simulate(railmc.fra_profile(length, track_class=4, seed=1)), 1)
        line = (f"    {length:7.0f} m: window {1e6 * t_window / n:6.1f} us/scan ({n / t_window:8.0f} steps/s, "
                f"{t_window:.2f} s; simulate() with the profile {t_sim:.2f} s)")
        full_length = min(length, 100.0 if args.quick else 800.0)
        if full_length == length or length == lengths[-1]:
            t_full, n_full = kernel_time(*prepared(full_length, SimulationParams(track_window=None)), repeat)
            line += (f"; full line over {full_length:.0f} m {1e6 * t_full / n_full:6.1f} us/scan, "
                     f"{(t_full / n_full) / (t_window / n):.1f}x the window's per scan")
        print(line)

    print("  options on a 1 km profile (cost per scan against the default's in the same run):")
    t_base, n = kernel_time(*prepared(1000.0), args.repeat)
    for label, sim, contact in (("substeps 4", SimulationParams(substeps=4), None),
                                ("substeps 8", SimulationParams(substeps=8), None),
                                ("newmark", SimulationParams(integrator="newmark"), None),
                                ("hertz contact", None, ContactParams(law="hertz"))):
        t, n = kernel_time(*prepared(1000.0, sim, contact), max(1, args.repeat // 2))
        print(f"    {label:14s} {1e6 * t / n:6.1f} us/scan, {t / t_base:.2f}x linear Wilson-theta at the scan step")


if __name__ == "__main__":
    main()
