"""What a set of channels can see of the profile, wavelength by wavelength (model specification, section 12).

With linear contact the believed model's channels are, away from a record's ends, the
profile convolved with one kernel per channel: the stationary response to one unit
elevation that least squares leans on (:meth:`RecordResponse.stationary_kernels`, averaged
over the elevation's place between sleepers, :data:`~railmc.inference.response.STATIONARY_LAGS`
scans long). Its Fourier transform at the wavenumber ``1 / wavelength`` is the channel's
steady-state transfer function ``H_c``: a sinusoidal rail elevation of amplitude 1 m and
that wavelength gives the channel a sinusoid of amplitude ``|H_c|`` (the ``gain``).

For a stationary linear-Gaussian problem (an infinite record, white noise, a stationary
prior) the posterior spectral density of the profile at a wavenumber is

    P = 1 / (sum_c |H_c|^2 / N_c + 1 / S),

``S`` the prior's spectral density and ``N_c`` the channel's noise spectral density. The
Wiener filter attains it; least squares on a long record approaches it away from the ends.
:func:`observability` gives it relative to the prior, ``sqrt(P / S)``: 0 where the channels
see the wave perfectly, 1 where they see nothing of it and only the prior holds it.

The axle comb: every vertical force on a bogie or on the body carries ``r(x) + r(x - Lb)``,
so waves of wavelength ``2 Lb / (2 k + 1)`` (6, 2, 1.2 m for Lb = 3 m) reach the bounce
channels only through the track's flexibility (a notch of about 1e-4 of the gain beside
it), while the bogie's pitch (``r(x) - r(x - Lb)``) sees them at full gain and has its own
notches at ``Lb / k``; so does its rate (a gyro's), whose gain is the pitch acceleration's
over the angular frequency ``2 pi v / wavelength``.
"""
from __future__ import annotations

import dataclasses
import functools
import json
import math
import numbers
from collections.abc import Mapping

import numpy as np
import scipy.fft as fft
import xarray as xr

from ..model.coupled import VTIModel
from ..model.irregularity import FRA_CLASSES, PROFILE_BAND, fra_psd
from ..model.layout import RunLayout
from ..model.vehicle import CHANNELS
from ..params import SimulationParams, check_fraction, params_attrs, resolve_params
from ..quality.filters import LEVEL_BANDS
from ..resources import blas_threads_for
from .response import STATIONARY_LAGS, RecordResponse

__all__ = ["observability", "channel_kernels", "comb_wavelengths", "default_range", "barely_seen", "format_spans",
           "WAVELENGTH_RANGE",
           "N_WAVELENGTHS", "SEEN_RATIO", "DEFAULT_NOISE", "SPECTRUM_SIZE"]

#: Wavelengths (m) the Dataset covers by default: from the shortest railmc's model resolves well to past D3.
WAVELENGTH_RANGE = (0.5, 200.0)
#: Wavelengths of the default grid (log-spaced over :data:`WAVELENGTH_RANGE`).
N_WAVELENGTHS = 600
#: Posterior std above this share of the prior's: a wavelength the channels barely see.
SEEN_RATIO = 0.5
#: The noise assumed by default: railmc.add_noise's default, 3 % of each channel's std.
DEFAULT_NOISE = 0.03
#: Points of the FFT of the kernels on which the band integrals and the barely seen spans are read
#: (2**19: about 80 points per notch of the comb at 150 km/h, 0.5 % apart in wavelength at 200 m).
SPECTRUM_SIZE = 1 << 19
#: Unit responses averaged over the place between sleepers (as least squares' stationary model).
_PHASES = 4
#: Unknowns of the pool the kernels are tabled from (RecordResponse.phase_table's default).
_POOL = 64


@functools.lru_cache(maxsize=8)
def _all_kernels(vehicle, track, contact, sim) -> np.ndarray:
    """The stationary kernel of every channel of :data:`CHANNELS` (in its order), (n_channels, L)."""
    dx = sim.scan_spacing
    length = (STATIONARY_LAGS + _POOL + 8) * dx
    layout = RunLayout.build(length, vehicle, track, sim)
    model = VTIModel(layout, vehicle, track, contact, sim)
    first = int(round(-layout.first_x / dx)) + 1  # the first scan past the profile's start
    last = layout.n_scans - 1
    response = RecordResponse(model, np.zeros(layout.n_scans), first, last, last, tuple(CHANNELS))
    kernels = response.stationary_kernels(STATIONARY_LAGS, n_phases=_PHASES)
    kernels.setflags(write=False)
    return kernels


def _constant_speed(sim: SimulationParams, speed) -> SimulationParams:
    if speed is None:
        if sim.varies:
            raise ValueError("speed must be given (m/s, > 0) when sim's speed varies: observability is of one speed")
        speed = sim.speed
    if isinstance(speed, bool) or not isinstance(speed, numbers.Real) or not (
            math.isfinite(float(speed)) and float(speed) > 0):
        raise ValueError(f"speed must be a finite number > 0 m/s, got {speed!r}")
    return dataclasses.replace(sim, speed=float(speed))


def _check_channels(channels) -> tuple[str, ...]:
    if isinstance(channels, str):
        channels = (channels,)
    channels = tuple(channels)
    unknown = [c for c in channels if c not in CHANNELS]
    if not channels or unknown:
        raise ValueError(f"channels must name one or more of {list(CHANNELS)}, got {list(channels)}")
    if len(set(channels)) != len(channels):
        raise ValueError(f"channels must name each channel once, got {list(channels)}")
    return channels


def channel_kernels(channels, vehicle=None, track=None, contact=None, sim=None) -> np.ndarray:
    """The stationary response of each channel to one unit elevation (channel units per m), (n_channels, L).

    Lag by lag (scans ``sim.dt`` apart) from the scan the leading wheel meets the elevation
    on: :meth:`RecordResponse.stationary_kernels` of the believed model at ``sim``'s
    (constant) speed, as least squares' stationary model takes it. Cached per parameter
    sets (about 0.3 s each, the channels at once).
    """
    channels = _check_channels(channels)
    vehicle, track, contact, sim = resolve_params(vehicle, track, contact, sim)
    sim = _constant_speed(sim, None)
    kernels = _all_kernels(vehicle, track, contact, sim)
    return kernels[[list(CHANNELS).index(c) for c in channels]]


def _transfer(kernels: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """The kernels' DTFT ``sum_n g[n] e^(-i omega n)`` at ``omega`` (rad per scan): (n_channels, n_omega)."""
    lags = np.arange(kernels.shape[1], dtype=float)
    out = np.empty((kernels.shape[0], omega.size), dtype=complex)
    with blas_threads_for(kernels.shape[0]):  # products of a few rows: one thread, no fight over the cores
        for k0 in range(0, omega.size, 256):
            phase = np.outer(lags, omega[k0:k0 + 256])
            out[:, k0:k0 + 256] = kernels @ np.cos(phase) - 1j * (kernels @ np.sin(phase))
    return out


def _noise_fractions(noise, channels) -> np.ndarray:
    if isinstance(noise, Mapping):
        missing = [c for c in channels if c not in noise]
        extra = [c for c in noise if c not in channels]
        if missing or extra:
            raise ValueError(f"noise given per channel must name exactly the channels {list(channels)}, got "
                             f"{list(noise)}")
        values = [noise[c] for c in channels]
    else:
        values = [noise] * len(channels)
    out = np.array([check_fraction("noise", v) for v in values])
    if np.any(out <= 0):
        raise ValueError(f"noise must be > 0 (a fraction of each channel's std): a channel without noise sees "
                         f"every wave perfectly; got {noise!r}")
    return out


def comb_wavelengths(axle_spacing: float, lo: float = WAVELENGTH_RANGE[0], hi: float = WAVELENGTH_RANGE[1]):
    """The axle comb's wavelengths (m) within ``lo .. hi``: ``2 Lb / (2 k + 1)`` (bounce) and ``Lb / k`` (pitch)."""
    n = int(math.ceil(2.0 * axle_spacing / lo)) + 1
    waves = [2.0 * axle_spacing / m for m in range(1, n + 1)]  # odd m: bounce's notches, even: pitch's
    return np.array(sorted(w for w in waves if lo <= w <= hi))


def default_range(dx: float) -> tuple[float, float]:
    """:data:`WAVELENGTH_RANGE`, its shortest raised to three scans (``dx`` m apart) where the speed needs it."""
    return max(WAVELENGTH_RANGE[0], 3.0 * dx), WAVELENGTH_RANGE[1]


def _check_wavelengths(wavelengths, dx: float, axle_spacing: float) -> np.ndarray:
    if wavelengths is None:  # log-spaced, with the comb's wavelengths themselves: the notches are narrower than a step
        lo, hi = default_range(dx)
        wavelengths = np.union1d(np.geomspace(lo, hi, N_WAVELENGTHS), comb_wavelengths(axle_spacing, lo, hi))
    lam = np.asarray(wavelengths, dtype=float)
    if lam.ndim != 1 or lam.size < 1 or not np.all(np.isfinite(lam) & (lam > 0)):
        raise ValueError("wavelengths must be a 1-D array of finite positive wavelengths (m)")
    if not np.all(lam > 2.0 * dx):
        raise ValueError(f"wavelengths must be longer than two scans ({2.0 * dx:.4g} m at this speed and dt: the "
                         f"Nyquist wavelength), got {lam.min():.4g} m")
    return lam


def observability(channels=("bogie_acceleration",), vehicle=None, track=None, *, contact=None, sim=None,
                  speed: float | None = None, noise=DEFAULT_NOISE, track_class: int = 4,
                  wavelengths=None, seen_ratio: float = SEEN_RATIO) -> xr.Dataset:
    """What ``channels`` see of the profile, wavelength by wavelength, at one speed.

    Parameters
    ----------
    channels : str or sequence of str
        Channels of :data:`railmc.model.vehicle.CHANNELS` (e.g. ``bogie_acceleration``,
        ``bogie_pitch_acceleration``, ``trailing_bogie_acceleration``,
        ``body_acceleration``, a gyro's ``bogie_pitch_rate``), stacked as least squares
        stacks them. A rate's kernel is its pitch acceleration's integrated as the model's
        runs integrate it (:func:`railmc.model.vehicle.rate_from_rest`), so its gain is the
        pitch acceleration's over ``omega = 2 pi v / wavelength`` to the trapezoid's
        ``(omega dt / 2) / tan(omega dt / 2)`` (0.6 % at 2 m and 150 km/h).
    vehicle, track, contact, sim : parameter sets, optional
        The believed model (railmc's defaults when None); ``sim`` gives the scan interval
        ``dt`` (the noise's sample rate) and the integrator.
    speed : float, optional
        Running speed (m/s, > 0); default ``sim.speed``.
    noise : float or mapping of channel to float
        Each channel's sensor noise as a fraction of its standard deviation, as
        :func:`railmc.add_noise` defines it (``a + noise * std(a) * N(0, 1)``, white, one draw
        per scan): ``std(a)`` is the channel's standard deviation when the car runs over a
        profile of the FRA PSD of ``track_class`` over :data:`railmc.model.irregularity.PROFILE_BAND`
        (1-50 m, :func:`railmc.fra_profile`'s default band), i.e. what ``add_noise`` takes on a
        simulation of a default FRA profile. So ``noise_std = noise * signal_std`` per
        scan, a noise spectral density ``noise_std^2 * dx / pi`` (m^2 of the channel per
        rad/m, one-sided; ``dx`` the distance per scan). Default 3 % (``add_noise``'s).
        Must be > 0.
    track_class : int
        FRA class (1-6) of the prior ``S`` (:func:`railmc.fra_psd`) and of the signal the
        noise is a fraction of. Since the class only scales the PSD (its corner is the
        same for every class) and the noise scales with it, ``posterior_ratio`` does not
        depend on it; the band standard deviations (m) do.
    wavelengths : array_like, optional
        Wavelengths (m) of the Dataset; default :data:`N_WAVELENGTHS` log-spaced over
        :data:`WAVELENGTH_RANGE` (0.5-200 m; from three scans at a speed where 0.5 m is
        shorter: above 225 km/h at 2 ms) and the axle comb's own wavelengths within it
        (:func:`comb_wavelengths`: the notches are narrower than a step of the grid). Each
        must exceed two scans.
    seen_ratio : float
        ``posterior_ratio`` above which a wavelength counts as barely seen (the
        ``barely_seen`` attr; default :data:`SEEN_RATIO` = 0.5).

    Returns
    -------
    xarray.Dataset
        Over ``wavelength`` (m), ``channel`` and ``band`` (D1, D2, D3 of EN 13848-1):

        - ``gain`` (channel, wavelength): ``|H_c|``, the amplitude of the channel per metre
          of a sinusoidal elevation's amplitude (``gain_units``, e.g. m s-2 per m);
        - ``signal_std``, ``noise_std`` (channel): the channel's std under the prior and its
          noise's std per scan (``channel_units``);
        - ``prior_psd``, ``posterior_psd`` (wavelength): ``S`` and ``P`` (m^2/(rad/m),
          one-sided, as :func:`railmc.fra_psd`); ``posterior_std``: ``sqrt(P)``, the
          posterior amplitude spectral density (m (rad/m)^-1/2);
        - ``posterior_ratio`` (wavelength): ``sqrt(P / S)``, 0 seen perfectly, 1 not at all;
        - ``band_prior_std``, ``band_posterior_std`` (band): the std (m) of the profile's
          part in the band (an ideal band-pass, not railmc's Butterworth) under the prior
          and the posterior, ``sqrt(integral of S (or P) over the band)``: a long record's
          error of the Wiener filter there, with the model exact.

        Attrs: ``speed`` (m/s), ``speed_kmh``, ``dt`` (s), ``scan_spacing`` (m), ``noise``
        (JSON: the fraction per channel), ``track_class``, ``signal_band``, ``seen_ratio``,
        ``barely_seen`` (JSON list of [shortest, longest] wavelength spans, m, longest
        first, where ``posterior_ratio`` exceeds ``seen_ratio``, read on the
        :data:`SPECTRUM_SIZE`-point FFT of the kernels over the default grid's range),
        ``channels``, ``kernel_lags``, ``prior``, and the parameter sets as JSON (``vehicle``,
        ``track``, ``contact``, ``sim``).
    """
    channels = _check_channels(channels)
    vehicle, track, contact, sim = resolve_params(vehicle, track, contact, sim)
    sim = _constant_speed(sim, speed)
    if isinstance(track_class, bool) or track_class not in FRA_CLASSES:
        raise ValueError(f"track_class must be one of {sorted(FRA_CLASSES)} (FRA classes), got {track_class!r}")
    seen_ratio = check_fraction("seen_ratio", seen_ratio)
    fractions = _noise_fractions(noise, channels)
    dx = sim.scan_spacing
    lam = _check_wavelengths(wavelengths, dx, vehicle.Lb)
    kernels = channel_kernels(channels, vehicle, track, contact, sim)

    # the spectrum on the FFT's grid: omega_j = 2 pi j / size rad per scan, Omega = omega / dx rad/m
    size = SPECTRUM_SIZE
    spectra = np.abs(fft.rfft(kernels, size, axis=-1)) ** 2  # (n_channels, size // 2 + 1)
    big_omega = 2.0 * math.pi * np.arange(1, size // 2 + 1) / (size * dx)
    spectra = spectra[:, 1:]
    d_omega = 2.0 * math.pi / (size * dx)
    prior = fra_psd(big_omega, track_class)
    lo, hi = (2.0 * math.pi / w for w in PROFILE_BAND[::-1])
    inside = (big_omega >= lo) & (big_omega <= hi)
    signal_std = np.sqrt(np.sum(spectra[:, inside] * prior[inside], axis=1) * d_omega)
    noise_std = fractions * signal_std
    noise_density = noise_std**2 * dx / math.pi  # per rad/m, one-sided, as the PSD

    def posterior(power, s):
        return 1.0 / (np.sum(power / noise_density[:, None], axis=0) + 1.0 / s)

    fine_posterior = posterior(spectra, prior)
    fine_ratio = np.sqrt(fine_posterior / prior)
    band_prior, band_post = [], []
    for b_lo, b_hi in LEVEL_BANDS.values():
        sel = (big_omega >= 2.0 * math.pi / b_hi) & (big_omega <= 2.0 * math.pi / b_lo)
        band_prior.append(math.sqrt(float(np.sum(prior[sel])) * d_omega))
        band_post.append(math.sqrt(float(np.sum(fine_posterior[sel])) * d_omega))
    shortest, longest = default_range(dx)
    in_range = (big_omega >= 2.0 * math.pi / longest) & (big_omega <= 2.0 * math.pi / shortest)
    spans = _spans(2.0 * math.pi / big_omega[in_range], fine_ratio[in_range] > seen_ratio)

    # the Dataset's own wavelengths, exactly (the DTFT at each)
    transfer = _transfer(kernels, 2.0 * math.pi * dx / lam)
    omega_out = 2.0 * math.pi / lam
    prior_out = fra_psd(omega_out, track_class)
    post_out = posterior(np.abs(transfer) ** 2, prior_out)
    units = [CHANNELS[c][1] for c in channels]
    gain_units = [f"{u} per m" for u in units]
    common = gain_units[0] if len(set(gain_units)) == 1 else "gain_units (per channel)"
    ds = xr.Dataset(
        {"gain": (("channel", "wavelength"), np.abs(transfer),
                  {"units": common, "long_name": "steady-state gain to a sinusoidal rail elevation"}),
         "signal_std": ("channel", signal_std, {"units": "channel_units", "long_name":
                                                f"channel std under the FRA class {track_class} prior over "
                                                f"{PROFILE_BAND[0]:g}-{PROFILE_BAND[1]:g} m"}),
         "noise_std": ("channel", noise_std, {"units": "channel_units", "long_name": "sensor noise std per scan"}),
         "prior_psd": ("wavelength", prior_out, {"units": "m^2/(rad/m)", "long_name": "prior PSD (FRA, one-sided)"}),
         "posterior_psd": ("wavelength", post_out, {"units": "m^2/(rad/m)", "long_name": "posterior PSD"}),
         "posterior_std": ("wavelength", np.sqrt(post_out), {"units": "m (rad/m)^-1/2",
                                                             "long_name": "posterior amplitude spectral density"}),
         "posterior_ratio": ("wavelength", np.sqrt(post_out / prior_out),
                             {"units": "1", "long_name": "posterior std over prior std (0 seen, 1 not seen)"}),
         "band_prior_std": ("band", np.array(band_prior), {"units": "m", "long_name": "prior std in the band"}),
         "band_posterior_std": ("band", np.array(band_post), {"units": "m",
                                                              "long_name": "posterior std in the band"})},
        coords={"wavelength": ("wavelength", lam, {"units": "m", "long_name": "wavelength of the rail elevation"}),
                "channel": ("channel", list(channels)),
                "channel_units": ("channel", units),
                "gain_units": ("channel", gain_units),
                "band": ("band", list(LEVEL_BANDS)),
                "band_min": ("band", [b[0] for b in LEVEL_BANDS.values()], {"units": "m"}),
                "band_max": ("band", [b[1] for b in LEVEL_BANDS.values()], {"units": "m"})},
        attrs={"speed": float(sim.speed), "speed_kmh": float(sim.speed_kmh), "dt": float(sim.dt),
               "scan_spacing": float(dx), "noise": json.dumps(dict(zip(channels, map(float, fractions)))),
               "track_class": int(track_class), "signal_band": f"{PROFILE_BAND[0]:g}-{PROFILE_BAND[1]:g} m",
               "seen_ratio": float(seen_ratio), "barely_seen": json.dumps(spans), "channels": ",".join(channels),
               "kernel_lags": int(kernels.shape[1]),
               "prior": f"FRA PSD of class {track_class} (railmc.fra_psd), not least squares' own prior",
               **params_attrs(vehicle, track, contact, sim)})
    return ds


def _spans(lam: np.ndarray, mask: np.ndarray) -> list[list[float]]:
    """[shortest, longest] wavelength of each run of ``mask`` along ``lam`` (m, any order), longest first."""
    order = np.argsort(lam)[::-1]
    lam, mask = lam[order], mask[order]
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    return [[float(lam[b - 1]), float(lam[a])] for a, b in zip(edges[::2], edges[1::2])]


def barely_seen(ds: xr.Dataset) -> list[tuple[float, float]]:
    """The (shortest, longest) wavelength (m) of each span an :func:`observability` Dataset's channels barely see."""
    return [(float(a), float(b)) for a, b in json.loads(ds.attrs["barely_seen"])]


def _significant(value: float, digits: int) -> str:
    return f"{float(f'{value:.{digits}g}'):g}"


def _wavelength_text(lo: float, hi: float) -> str:
    for digits in range(2, 7):
        a, b = _significant(lo, digits), _significant(hi, digits)
        if a != b:
            return f"{a}-{b} m"
    return f"{_significant(lo, 6)} m"


def format_spans(spans) -> str:
    """Wavelength spans as text, e.g. ``"5.96-6.04 m, 1.99-2.01 m"`` (``"none"`` when empty)."""
    return ", ".join(_wavelength_text(lo, hi) for lo, hi in spans) if spans else "none"
