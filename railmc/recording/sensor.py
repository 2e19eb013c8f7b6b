"""A simulation's channels and speed as a real sensor and odometer give them (the truth side of a study).

:func:`sense_channels` applies a sensor's gain, bias and pink noise to every channel
(:class:`railmc.SensorParams`); :func:`odometer_speed` replaces the speed by an odometer's
reading (:class:`railmc.OdometerParams`: a scale error, updates held between, noise). A study
applies them in the order a train's measurement chain does: the sensor (with
:func:`railmc.add_noise`'s white noise), then the logger (:func:`railmc.log_channels`), and
the odometer on the speed beside them. MODEL.md section 12 defines each.
"""
from __future__ import annotations

import json

import numpy as np
import xarray as xr

from ..params import OdometerParams, SensorParams

__all__ = ["pink_noise", "sense_channels", "odometer_speed", "odometer_positions"]


def pink_noise(n: int, dt: float, std: float, rng: np.random.Generator) -> np.ndarray:
    """1/f noise of standard deviation ``std`` over ``n`` samples ``dt`` s apart.

    White Gaussian noise shaped in frequency by ``1 / sqrt(f)`` (so its power falls as 1/f),
    its mean removed, scaled to ``std``.
    """
    if n < 2 or std == 0.0:
        return np.zeros(n)
    f = np.fft.rfftfreq(n, dt)
    spectrum = rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size)
    spectrum[1:] /= np.sqrt(f[1:])
    spectrum[0] = 0.0
    out = np.fft.irfft(spectrum, n)
    return std * out / out.std()


def _check_simulation(simulation) -> float:
    if not isinstance(simulation, xr.Dataset):
        raise TypeError(f"simulation must be an xarray.Dataset (a railmc simulation), got {type(simulation).__name__}")
    try:
        return float(json.loads(simulation.attrs["sim"])["dt"])
    except (KeyError, TypeError, ValueError):
        raise ValueError("simulation has no 'sim' attribute naming its dt: not a railmc simulation") from None


def sense_channels(simulation: xr.Dataset, sensor: SensorParams, *, seed=0) -> xr.Dataset:
    """A simulation's channels as a sensor gives them: ``gain x channel + bias + pink noise``.

    Every channel of :data:`railmc.model.vehicle.CHANNELS` the dataset holds over ``scan``
    is changed alike, each with pink noise of its own (``sensor.pink`` times its standard
    deviation, drawn from ``seed``). Apply it before :func:`railmc.log_channels` (a logger
    filters what the sensor gives).

    Returns
    -------
    xarray.Dataset
        A copy, attrs ``sensor`` (JSON of the sensor) added.
    """
    from ..model.vehicle import CHANNELS

    dt = _check_simulation(simulation)
    if not isinstance(sensor, SensorParams):
        raise TypeError(f"sensor must be a SensorParams, got {type(sensor).__name__}")
    if "logger" in simulation.attrs:
        raise ValueError("the simulation's channels have been logged already: apply the sensor before the logger")
    rng = np.random.default_rng(seed)
    out = simulation.copy()
    for name in CHANNELS:
        if name in out.data_vars and out[name].dims == ("scan",):
            values = np.asarray(out[name].values, dtype=float)
            noise = pink_noise(values.size, dt, sensor.pink * float(np.std(values)), rng)
            out[name] = out[name].copy(data=sensor.gain * values + sensor.bias + noise)
    out.attrs["sensor"] = json.dumps(sensor.to_dict())
    return out


def _true_speed(simulation: xr.Dataset) -> np.ndarray:
    n = simulation.sizes["scan"]
    if "speed" in simulation.data_vars:
        return np.asarray(simulation["speed"].values, dtype=float)
    return np.full(n, float(json.loads(simulation.attrs["sim"])["speed"]))


def odometer_speed(simulation: xr.Dataset, odometer: OdometerParams, *, seed=0) -> xr.Dataset:
    """The simulation with its ``speed`` as an odometer reads it.

    The true speed over ``odometer.scale`` at each update (every ``1 / rate_hz`` s from the
    first scan, or every scan), plus Gaussian ``noise`` (m/s) drawn from ``seed``, held until
    the next update; :func:`railmc.write_recording` writes it as the recording's speed. The
    positions a reader integrates from it start at 0 at the first sample, ``odometer.offset``
    m behind its chainage (:func:`odometer_positions`).

    Returns
    -------
    xarray.Dataset
        A copy with ``speed`` over ``scan`` (m/s), attrs ``odometer`` (JSON) added.
    """
    _check_simulation(simulation)
    if not isinstance(odometer, OdometerParams):
        raise TypeError(f"odometer must be an OdometerParams, got {type(odometer).__name__}")
    t = np.asarray(simulation["time"].values, dtype=float)
    t = t - t[0]
    if odometer.rate_hz is None:
        first = np.arange(t.size)
    else:
        update = np.floor(t * odometer.rate_hz + 1e-9).astype(int)  # 1e-9: an update on a scan's time is that scan's
        first = np.r_[0, np.flatnonzero(np.diff(update)) + 1]
    rng = np.random.default_rng(seed)
    values = _true_speed(simulation)[first] / odometer.scale + odometer.noise * rng.standard_normal(first.size)
    held = values[np.searchsorted(first, np.arange(t.size), side="right") - 1]
    out = simulation.assign(speed=("scan", held, {"units": "m/s", "long_name": "speed as the odometer reads it"}))
    out.attrs["odometer"] = json.dumps(odometer.to_dict())
    return out


def odometer_positions(chainage, odometer: OdometerParams) -> np.ndarray:
    """Recorded positions (m) of true chainages: ``(chainage - offset) / scale`` (the odometer's definition)."""
    return (np.asarray(chainage, dtype=float) - odometer.offset) / odometer.scale
