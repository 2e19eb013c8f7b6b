"""The figure of what the usual sensor sets see of each wavelength (:func:`railmc.observability`).

:data:`SENSOR_SETS` are the sets a vehicle usually carries: the leading bogie's bounce
alone (the paper's sensor), with its pitch, with a gyro's pitch rate, with the trailing
bogie's bounce, and all four accelerometer channels. :func:`sensor_sets` computes them,
:func:`fig_observability` draws each channel's gain and each set's posterior std relative
to the prior's, and :func:`write_observability` writes the PNG
(``benchmarks/observability.py`` draws the README's).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ..inference.observability import SEEN_RATIO, comb_wavelengths, observability
from ..io import atomic_output
from .figures import PNG_DPI, new_figure

__all__ = ["SENSOR_SETS", "sensor_sets", "fig_observability", "write_observability"]

#: The usual sensor sets: label -> channels.
SENSOR_SETS = {
    "bounce alone": ("bogie_acceleration",),
    "bounce + pitch": ("bogie_acceleration", "bogie_pitch_acceleration"),
    "bounce + gyro": ("bogie_acceleration", "bogie_pitch_rate"),
    "bounce + trailing bogie": ("bogie_acceleration", "trailing_bogie_acceleration"),
    "all": ("bogie_acceleration", "bogie_pitch_acceleration", "trailing_bogie_acceleration", "body_acceleration"),
}


def sensor_sets(sets=None, **options) -> dict:
    """:func:`railmc.observability` of each sensor set (label -> Dataset); ``options`` go to it."""
    return {label: observability(channels, **options) for label, channels in (sets or SENSOR_SETS).items()}


def fig_observability(datasets: dict) -> Figure:
    """Gain of each channel (top, from the set holding the most channels) and posterior ratio of each set (bottom).

    The axle comb's wavelengths (bounce notches ``2 Lb / (2 k + 1)``, dashed; pitch notches
    ``Lb / k``, dotted) and the ``seen_ratio`` line are marked.
    """
    import json

    fig, axes = new_figure(2, 1, figsize=(8.0, 7.0), sharex=True)
    top, bottom = axes[0, 0], axes[1, 0]
    widest = max(datasets.values(), key=lambda ds: ds.sizes["channel"])
    lam = widest["wavelength"].values
    for name in widest["channel"].values:
        units = str(widest["gain_units"].sel(channel=name).values)
        top.loglog(lam, widest["gain"].sel(channel=name).values, lw=0.9, label=f"{name} ({units})")
    top.set_ylabel("gain (channel units per m)")
    top.legend(fontsize=7, loc="lower left")
    for label, ds in datasets.items():
        bottom.semilogx(ds["wavelength"].values, ds["posterior_ratio"].values, lw=0.9, label=label)
    ratio = float(widest.attrs.get("seen_ratio", SEEN_RATIO))
    bottom.axhline(ratio, color="0.5", lw=0.6, ls="-")
    bottom.set_ylim(-0.02, 1.02)
    bottom.set_ylabel("posterior std / prior std")
    bottom.set_xlabel("wavelength (m)")
    bottom.legend(fontsize=7, loc="upper left")
    lb = float(json.loads(widest.attrs["vehicle"])["Lb"])
    for wave in comb_wavelengths(lb, float(lam.min()), float(lam.max())):
        odd = np.isclose((2.0 * lb / wave) % 2.0, 1.0)
        for ax in (top, bottom):
            ax.axvline(wave, color="0.75", lw=0.5, ls="--" if odd else ":", zorder=0)
    noise = json.loads(widest.attrs["noise"])
    level = ", ".join(sorted({f"{100 * v:.3g} %" for v in noise.values()}))
    top.set_title(f"What the channels see at {widest.attrs['speed_kmh']:.0f} km/h (noise {level} of each "
                  f"channel's std; prior FRA class {widest.attrs['track_class']})", fontsize=9)
    return fig


def write_observability(path, datasets: dict | None = None, *, overwrite: bool = False, **options) -> Path:
    """Write :func:`fig_observability` of ``datasets`` (default :func:`sensor_sets` with ``options``) as a PNG."""
    path = Path(path)
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path} exists: pass overwrite=True (--overwrite) to replace it")
    fig = fig_observability(datasets if datasets is not None else sensor_sets(**options))
    import matplotlib

    with atomic_output(path, overwrite=overwrite) as target:
        fig.savefig(target, format="png", dpi=PNG_DPI, metadata={"Software": f"matplotlib {matplotlib.__version__}"})
    return path
