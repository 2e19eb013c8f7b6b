"""The ``railmc`` command line: one sub-command a job."""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np

EXIT_USAGE = 2


class UsageError(Exception):
    """Bad input from the user: reported on stderr with exit status 2."""


def _add_params(p: argparse.ArgumentParser) -> None:
    p.add_argument("--speed-kmh", type=float, default=None, help="vehicle speed (km/h), default 150")


def _sim_params(args):
    from .params import SimulationParams

    return SimulationParams() if args.speed_kmh is None else SimulationParams.from_kmh(args.speed_kmh)


def cmd_simulate(args) -> int:
    from .io import write_dataset
    from .irregularity import fra_profile
    from .simulate import simulate

    try:
        sim = _sim_params(args)
        profile = fra_profile(args.length, track_class=args.track_class, seed=args.seed)
        t0 = time.perf_counter()
        ds = simulate(profile, sim=sim, method=args.method)
        wall = time.perf_counter() - t0
    except (ValueError, TypeError) as exc:
        raise UsageError(str(exc)) from None
    ds.attrs.update(track_class=args.track_class, profile_seed=args.seed)
    if args.out:
        write_dataset(ds, args.out)
    acc = ds["bogie_acceleration"].values
    force = ds["contact_force"].values
    prof = ds["profile"].values
    print(f"railmc simulate: FRA class {args.track_class}, {args.length:g} m profile (seed {args.seed}), "
          f"{sim.speed_kmh:g} km/h, method {args.method}")
    print(f"  scans            {ds.sizes['scan']} ({ds['x'].values[0]:.2f} m to {ds['x'].values[-1]:.2f} m, dt {sim.dt} s)")
    print(f"  profile          std {1e3 * prof.std():.2f} mm, range {1e3 * prof.min():.2f} .. {1e3 * prof.max():.2f} mm")
    print(f"  bogie accel.     rms {np.sqrt(np.mean(acc ** 2)):.4f} m/s^2, peak {np.abs(acc).max():.4f} m/s^2")
    print(f"  contact force    {force.min() / 1e3:.1f} .. {force.max() / 1e3:.1f} kN (static {force[0].mean() / 1e3:.1f} kN)")
    print(f"  wall time        {wall:.2f} s")
    if args.out:
        print(f"  written          {args.out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="railmc", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("simulate", help="simulate the car over a random FRA profile")
    p.add_argument("--track-class", type=int, default=4, help="FRA track class 1..6 (default 4)")
    p.add_argument("--length", type=float, default=50.0, help="profile length (m, default 50)")
    p.add_argument("--seed", type=int, default=0, help="profile seed (default 0)")
    p.add_argument("--method", choices=("fast", "reference"), default="fast")
    p.add_argument("--out", default=None, help="output file, .nc (NetCDF) or .zarr")
    _add_params(p)
    p.set_defaults(func=cmd_simulate)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except UsageError as exc:
        print(f"railmc {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except FileNotFoundError as exc:
        print(f"railmc {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
