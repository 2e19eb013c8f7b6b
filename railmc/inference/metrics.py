"""Errors of an inferred profile against the actual one, over the inferred section."""
from __future__ import annotations

import numpy as np
import xarray as xr

from ..quality.filters import LEVEL_BANDS, band_pass, chord_mid_ordinate
from ..quality.profile import uniform_spacing

#: Band of the sub-metre error: wavelengths below this (m), down to the Nyquist wavelength.
SUB_METRE_WAVELENGTH = 1.0
#: Shortest wave of the long-wave error (m): D2's, up to the section's own length however short.
LONG_WAVE = 25.0


def _section(inferred, actual):
    inf = np.asarray(getattr(inferred, "values", inferred), dtype=float)
    act = np.asarray(getattr(actual, "values", actual), dtype=float)
    if inf.shape != act.shape or inf.ndim != 1:
        raise ValueError(f"inferred and actual must be 1-D of one shape, got {inf.shape} and {act.shape}")
    keep = np.isfinite(inf)
    if keep.sum() < 2:
        raise ValueError("the inferred profile has fewer than two inferred scans")
    if isinstance(inferred, xr.DataArray) and "x" in inferred.coords:
        x = np.asarray(inferred["x"].values, dtype=float)
    elif isinstance(actual, xr.DataArray) and "x" in actual.coords:
        x = np.asarray(actual["x"].values, dtype=float)
    else:
        raise ValueError("inferred or actual must be a DataArray with an 'x' coordinate (m)")
    return inf[keep], act[keep], x[keep]


def ssd_error(inferred, actual) -> float:
    """Sum of squared differences per unit length (paper Eq. 2 as printed), in mm^2/m.

    ``SSD = (1/L) sum_t (x_inf,t - x_act,t)^2`` over the inferred scans (NaN elsewhere),
    elevations in mm and L the inferred length in m. It scales with the scan density.
    """
    inf, act, x = _section(inferred, actual)
    length = x[-1] - x[0]
    return float(np.sum((1e3 * (inf - act)) ** 2) / length)


def profile_errors(inferred, actual) -> xr.Dataset:
    """SSD, mean-square, RMS, drift and detrended RMS error, correlation, and the errors by band.

    Parameters
    ----------
    inferred, actual : xarray.DataArray
        Elevations (m) over the same scans; scans outside the inferred section are NaN in
        ``inferred``.

    Returns
    -------
    xarray.Dataset of scalars: ``ssd_error`` (mm^2/m), ``mse`` (mm^2), ``rms_error`` (mm),
    ``drift`` (mm/m, slope of the least-squares line through the error), ``rms_detrended``
    (mm, RMS once that line is removed), ``correlation`` (-); and the errors in the terms of
    :func:`railmc.track_quality`, of the error ``inferred - actual`` on the inferred section:
    ``D1_error_std``, ``D2_error_std``, ``D3_error_std`` (mm, standard deviation of the
    band-passed error; NaN when the section is shorter than the band's longest
    wavelength), ``chord_error_rms`` (mm, RMS of the error's 62 ft chord mid-ordinate where
    the chord lies on the section) and ``sub_metre_error_std`` (mm, standard deviation of
    the error high-passed at 1 m wavelength, down to the Nyquist wavelength; NaN when the
    spacing is 0.5 m or more) and ``long_wave_error_std`` (mm, the error band-passed from
    25 m to the section's own length: the long waves of a section too short for D2). These are NaN when the section
    is not uniformly spaced
    (an inferred profile with NaN inside it) or ``actual`` is not finite on it.
    """
    inf, act, x = _section(inferred, actual)
    err = 1e3 * (inf - act)
    slope, intercept = np.polyfit(x - x[0], err, 1)
    detrended = err - (slope * (x - x[0]) + intercept)
    corr = float(np.corrcoef(inf, act)[0, 1]) if np.std(inf) > 0 and np.std(act) > 0 else float("nan")
    values = {
        "ssd_error": (ssd_error(inferred, actual), "mm2 m-1", "sum of squared differences per unit length (Eq. 2)"),
        "mse": (float(np.mean(err**2)), "mm2", "mean-square error"),
        "rms_error": (float(np.sqrt(np.mean(err**2))), "mm", "RMS error"),
        "drift": (float(slope), "mm m-1", "linear drift of the error"),
        "rms_detrended": (float(np.sqrt(np.mean(detrended**2))), "mm", "RMS error about its linear trend"),
        "correlation": (corr, "1", "correlation of inferred with actual"),
    }
    values.update(_band_errors(inf - act, x))
    return xr.Dataset({k: ((), v, {"units": u, "long_name": n}) for k, (v, u, n) in values.items()})


def _band_errors(error, x) -> dict:
    """The error (m) on the section in the terms of track quality: name -> (mm, units, long name)."""
    spacing = uniform_spacing(x)
    usable = spacing is not None and bool(np.all(np.isfinite(error)))
    step = spacing if spacing is not None else float("nan")  # read only where usable
    terms = {}
    for name, band in LEVEL_BANDS.items():
        std = 1e3 * float(np.std(band_pass(error, step, band))) if usable else float("nan")
        terms[f"{name}_error_std"] = (std, "mm", f"standard deviation of the {name} ({band[0]:g}-{band[1]:g} m) error")
    length = (error.size - 1) * step if usable else 0.0
    long_wave = (1e3 * float(np.std(band_pass(error, step, (LONG_WAVE, length))))
                 if usable and length > LONG_WAVE else float("nan"))
    terms["long_wave_error_std"] = (long_wave, "mm", f"standard deviation of the error at waves from {LONG_WAVE:g} m "
                                    "to the section's length")
    chord = chord_mid_ordinate(error, x) if usable else np.full(1, np.nan)
    chord = chord[np.isfinite(chord)]
    terms["chord_error_rms"] = (1e3 * float(np.sqrt(np.mean(chord**2))) if chord.size else float("nan"), "mm",
                                "RMS error of the 62 ft chord mid-ordinate")
    sub_metre = 1e3 * float(np.std(band_pass(error, step, (0.0, SUB_METRE_WAVELENGTH)))) if usable else float("nan")
    terms["sub_metre_error_std"] = (sub_metre, "mm", "standard deviation of the error below 1 m wavelength")
    return terms
