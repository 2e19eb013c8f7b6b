"""FRA vertical-profile PSD and random rail-profile generation.

The one-sided power spectral density of the vertical profile of the US Federal Railroad
Administration (FRA) track classes is

    S(Omega) = k * A_v * Omega_c**2 / (Omega**2 * (Omega**2 + Omega_c**2))   [cm^2/(rad/m)]

with Omega the angular wavenumber (rad/m), k = 0.25, A_v (cm^2 rad/m) and Omega_c (rad/m)
from :data:`FRA_CLASSES`. :func:`fra_psd` returns it in SI, m^2/(rad/m).

:func:`fra_profile` draws a stationary random profile by the spectral representation

    r(x) = sum_n sqrt(2 S(Omega_n) dOmega) cos(Omega_n x + phi_n),

phi_n uniform on [0, 2 pi), Omega_n the midpoints of N equal intervals covering the band
[2 pi / max_wavelength, 2 pi / min_wavelength]. :func:`profile_std` is the theoretical
standard deviation of such a profile, the square root of the integral of S over the band.
"""
from __future__ import annotations

import math
import numbers
import types
from collections.abc import Mapping

import numpy as np
import xarray as xr

from ..kernels.spectral import spectral_sum
from ..numerics import whole_intervals
from ..resources import check_memory
from ..seeding import check_seed, describe_seed

__all__ = ["FRA_CLASSES", "FRA_K", "PROFILE_BAND", "fra_psd", "fra_profile", "profile_std"]

#: Scale factor k of the FRA PSD (dimensionless).
FRA_K = 0.25

#: FRA vertical-profile parameters: track class -> (A_v in cm^2 rad/m, Omega_c in rad/m).
FRA_CLASSES: Mapping[int, tuple[float, float]] = types.MappingProxyType({
    1: (1.2107, 0.8245),
    2: (1.0181, 0.8245),
    3: (0.6816, 0.8245),
    4: (0.5376, 0.8245),
    5: (0.2095, 0.8245),
    6: (0.0339, 0.8245),
})

#: Default band (min_wavelength, max_wavelength) in m of a generated profile.
PROFILE_BAND = (1.0, 50.0)

#: cm^2 -> m^2.
_CM2_TO_M2 = 1.0e-4
#: Default sampling step of the generated profile (m).
_DEFAULT_SPACING = 0.05
#: Smallest default number of spectral lines.
_MIN_FREQUENCIES = 512


# --------------------------------------------------------------------------- validation

def _check_class(track_class) -> tuple[float, float]:
    allowed = f"{min(FRA_CLASSES)}..{max(FRA_CLASSES)}"
    if isinstance(track_class, bool) or not isinstance(track_class, numbers.Integral):
        raise TypeError(
            f"track_class must be an int in {allowed}, got {track_class!r} "
            f"({type(track_class).__name__})"
        )
    key = int(track_class)
    if key not in FRA_CLASSES:
        raise ValueError(f"track_class must be one of {allowed} (FRA classes), got {key!r}")
    return FRA_CLASSES[key]


def _check_positive(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(
            f"{name} must be a finite number > 0, got {value!r} ({type(value).__name__})"
        )
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return value


def _check_band(band) -> tuple[float, float]:
    msg = "band must be two finite positive wavelengths (min, max) in m with min < max"
    try:
        items = tuple(band)
    except TypeError:
        raise TypeError(f"{msg}, got {band!r} ({type(band).__name__})") from None
    if len(items) != 2:
        raise ValueError(f"{msg}, got {len(items)} value(s): {band!r}")
    if any(isinstance(v, bool) or not isinstance(v, numbers.Real) for v in items):
        raise TypeError(f"{msg}, got {band!r}")
    lo, hi = float(items[0]), float(items[1])
    if not (math.isfinite(lo) and math.isfinite(hi) and lo > 0.0 and hi > 0.0):
        raise ValueError(f"{msg}, got {band!r}")
    if not lo < hi:
        raise ValueError(f"{msg}, got min = {lo!r} >= max = {hi!r}")
    return lo, hi


# --------------------------------------------------------------------------- spectrum

def _psd_cm2(omega: np.ndarray, a_v: float, omega_c: float) -> np.ndarray:
    """FRA PSD in cm^2/(rad/m) at angular wavenumbers ``omega`` (rad/m), no checks."""
    w2 = omega * omega
    return FRA_K * a_v * omega_c**2 / (w2 * (w2 + omega_c**2))


def fra_psd(wavenumber, track_class: int = 4):
    """One-sided FRA vertical-profile PSD.

    Parameters
    ----------
    wavenumber : array_like
        Angular wavenumbers Omega (rad/m), finite and > 0.
    track_class : int
        FRA track class, 1..6.

    Returns
    -------
    numpy.ndarray
        S(Omega) in m^2/(rad/m), same shape as ``wavenumber`` (a numpy float for a scalar).
    """
    a_v, omega_c = _check_class(track_class)
    omega = np.asarray(wavenumber, dtype=float)
    if not np.all(np.isfinite(omega) & (omega > 0.0)):
        raise ValueError("wavenumber must be finite and > 0 (rad/m)")
    out = _psd_cm2(omega, a_v, omega_c) * _CM2_TO_M2
    return out[()] if out.ndim == 0 else out


def profile_std(track_class: int = 4, band=PROFILE_BAND) -> float:
    """Theoretical standard deviation of the FRA profile over a wavelength band.

    Parameters
    ----------
    track_class : int
        FRA track class, 1..6.
    band : (float, float)
        (min_wavelength, max_wavelength) in m.

    Returns
    -------
    float
        sqrt(integral of S(Omega) dOmega over [2 pi / max, 2 pi / min]) in m, in closed form.
    """
    a_v, c = _check_class(track_class)
    lam_min, lam_max = _check_band(band)
    w_lo, w_hi = 2.0 * math.pi / lam_max, 2.0 * math.pi / lam_min
    # c^2 * integral of 1/(W^2 (W^2 + c^2)) dW, the antiderivative being
    # (1/c^2) * (-1/W - (1/c) * arctan(W/c)).
    integral = (1.0 / w_lo - 1.0 / w_hi) - (math.atan(w_hi / c) - math.atan(w_lo / c)) / c
    return math.sqrt(FRA_K * a_v * integral * _CM2_TO_M2)


# --------------------------------------------------------------------------- generation

def _spectral_sum(step: float, n_points: int, omega: np.ndarray, amp: np.ndarray,
                  phase: np.ndarray) -> np.ndarray:
    """``sum_n amp_n cos(omega_n x_j + phase_n)`` at ``x_j = j * step``, j < n_points (m)."""
    out = np.zeros(n_points)
    spectral_sum(float(step), np.ascontiguousarray(omega, dtype=float), np.ascontiguousarray(amp, dtype=float),
                 np.ascontiguousarray(phase, dtype=float), out)
    return out


def fra_profile(length: float, *, track_class: int = 4, seed=0, band=PROFILE_BAND,
                spacing: float | None = None, n_frequencies: int | None = None) -> xr.DataArray:
    """Random rail vertical profile with the FRA PSD, by the spectral representation.

    Parameters
    ----------
    length : float
        Profile length (m), finite and > 0.
    track_class : int
        FRA track class, 1..6.
    seed : int or numpy.random.SeedSequence
        Seed (int >= 0) of ``numpy.random.default_rng`` drawing the phases.
    band : (float, float)
        (min_wavelength, max_wavelength) in m of the represented wavelengths.
    spacing : float, optional
        Sampling step (m), < min_wavelength / 4; default 0.05 m. The grid has
        ``ceil(length / spacing)`` equal intervals, so the step used is <= ``spacing``.
    n_frequencies : int, optional
        Number N of spectral lines. Default: the smallest N >= 512 with
        dOmega <= 2 pi / (4 length), so the profile does not repeat within its length.

    Returns
    -------
    xarray.DataArray
        Elevation (m) named ``"profile"`` over dim ``x`` (m, from 0 to ``length``).
    """
    length = _check_positive("length", length)
    a_v, omega_c = _check_class(track_class)
    lam_min, lam_max = _check_band(band)
    seed = check_seed(seed)
    if spacing is None:
        spacing = _DEFAULT_SPACING
    spacing = _check_positive("spacing", spacing)
    if not spacing < lam_min / 4.0:
        raise ValueError(
            f"spacing must be < min_wavelength / 4 = {lam_min / 4.0!r} m "
            f"(band = {(lam_min, lam_max)!r}), got {spacing!r}"
        )

    w_lo, w_hi = 2.0 * math.pi / lam_max, 2.0 * math.pi / lam_min
    if n_frequencies is None:
        d_max = 2.0 * math.pi / (4.0 * length)
        n_frequencies = max(_MIN_FREQUENCIES, math.ceil((w_hi - w_lo) / d_max))
    elif isinstance(n_frequencies, bool) or not isinstance(n_frequencies, numbers.Integral):
        raise TypeError(
            f"n_frequencies must be an int >= 1 or None, got {n_frequencies!r} "
            f"({type(n_frequencies).__name__})"
        )
    elif n_frequencies < 1:
        raise ValueError(f"n_frequencies must be an int >= 1 or None, got {n_frequencies!r}")
    n_frequencies = int(n_frequencies)
    n_points = max(1, whole_intervals(length, spacing)) + 1
    check_memory(8.0 * (4 * n_points + 4 * n_frequencies), f"fra_profile({length:g} m)")

    d_omega = (w_hi - w_lo) / n_frequencies
    omega = w_lo + (np.arange(n_frequencies) + 0.5) * d_omega
    amp = np.sqrt(2.0 * _psd_cm2(omega, a_v, omega_c) * _CM2_TO_M2 * d_omega)
    rng = np.random.default_rng(seed)
    phase = rng.uniform(0.0, 2.0 * math.pi, size=n_frequencies)

    n_intervals = max(1, whole_intervals(length, spacing))
    x = np.linspace(0.0, length, n_intervals + 1)
    values = _spectral_sum(length / n_intervals, n_intervals + 1, omega, amp, phase)

    seed_attr = seed if isinstance(seed, int) else describe_seed(seed)
    return xr.DataArray(
        values,
        dims=("x",),
        coords={"x": ("x", x, {"units": "m", "long_name": "track position"})},
        name="profile",
        attrs={
            "units": "m",
            "long_name": "rail vertical profile elevation",
            "track_class": int(track_class),
            "seed": seed_attr,
            "band_min_wavelength": lam_min,
            "band_max_wavelength": lam_max,
            "n_frequencies": n_frequencies,
        },
    )
