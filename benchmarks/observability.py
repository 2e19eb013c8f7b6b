"""What the usual sensor sets see of each wavelength: the README's figure and the axle comb's notch depths.

Run: ``python benchmarks/observability.py [--speed-kmh 150] [--noise 0.03] [--out results/observability]
[--overwrite]``.

For each of :data:`railmc.reporting.observability.SENSOR_SETS` (bounce alone, bounce +
pitch, bounce + a gyro's pitch rate, bounce + trailing bogie, all four accelerometers)
:func:`railmc.observability` with railmc's default car and track writes
``observability.png`` into ``--out`` (each channel's gain; each set's posterior std
relative to the prior's) and prints, for the comb's wavelengths 6 and 2 m
(``2 Lb / (2 k + 1)``, Lb = 3 m), the bounce channel's gain there against its gain 20 %
either side, each set's posterior ratio there, its D1/D2/D3 posterior std (mm, FRA class 4)
and the wavelengths it barely sees.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from railmc.inference.observability import barely_seen, format_spans
from railmc.reporting.observability import sensor_sets, write_observability


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--speed-kmh", type=float, default=150.0)
    parser.add_argument("--noise", type=float, default=0.03, help="fraction of each channel's std")
    parser.add_argument("--out", default="results/observability")
    parser.add_argument("--overwrite", action="store_true")
    args = parser.parse_args()
    sets = sensor_sets(speed=args.speed_kmh / 3.6, noise=args.noise)
    path = write_observability(Path(args.out) / "observability.png", sets, overwrite=args.overwrite)
    print(f"wrote {path}")
    bounce = sets["bounce alone"]["gain"].sel(channel="bogie_acceleration")
    for wave in (6.0, 2.0):
        here = float(bounce.sel(wavelength=wave))
        sides = [float(bounce.sel(wavelength=w, method="nearest")) for w in (wave / 1.2, wave * 1.2)]
        print(f"bounce gain at {wave:g} m: {here:.4g} m s-2 per m, {here / np.mean(sides):.2e} of its mean at "
              f"{wave / 1.2:.3g} and {wave * 1.2:.3g} m ({sides[0]:.4g}, {sides[1]:.4g})")
    for label, ds in sets.items():
        ratio = ", ".join(f"{float(ds['posterior_ratio'].sel(wavelength=w)):.3g} at {w:g} m" for w in (6.0, 2.0))
        bands = ", ".join(f"{b} {1e3 * float(v):.3g} mm" for b, v in zip(ds["band"].values,
                                                                          ds["band_posterior_std"].values))
        print(f"{label}: posterior ratio {ratio}; posterior std {bands}; barely seen: {format_spans(barely_seen(ds))}")


if __name__ == "__main__":
    main()
