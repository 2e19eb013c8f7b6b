"""A recording laid on the believed model: the set-up of a recording's inference.

A recording (:func:`railmc.read_recording`) starts anywhere, in motion, on track nobody
knows. The believed model runs in steps of ``sim.dt`` as the recording moves, and its start
is one of :data:`STARTS`:

- ``"open"`` (the default): the track behind the first sample is unknown too. The model
  starts at rest on level track :data:`OPEN_START_RUN` m before the rear wheel reaches the
  first sample's position, moving at the recording's first speed, and every elevation it
  meets on the way is an unknown without data (its rows weigh 0): so the track under the
  trailing wheels at the first sample and the vehicle's state there (the response to that
  unknown track, under the prior) are inferred with the rest, not assumed. Measured on 300 m
  recordings cut from 800 m of FRA class 4 and 5 at 150 km/h (3 % noise, median of six), the
  D1 error over the first 5 m is 2.5 times the interior's (only the leading wheel has seen
  that track), 1.3 times over 20-30 m, 1.1 over 30-40 m, 1.02 beyond: hence a settling of
  :data:`SETTLING_LENGTH` = 30 m. Starting the model 25 or 40 m before the first sample changed
  no error by more than 0.01 of it.
- ``"rest"``: the model starts at rest on level track at the first sample; its first
  :data:`START_TAPER` m of data are brought in gradually. The same recordings: 14.6 times the
  interior's error over the first 5 m, 1.9 over 20-30 m, 1.27 still over 40-100 m; its
  settling :data:`REST_SETTLING_LENGTH`.

The first metres of either are reported as not inferred (the settling).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import xarray as xr

from ..model.coupled import VTIModel
from ..model.layout import RunLayout
from ..model.vehicle import CHANNELS, sample_variable
from ..numerics import RELATIVE_TOLERANCE, WHOLE_NUMBER_TOLERANCE, whole_steps
from ..params import SimulationParams, resolve_params
from .problem import InferenceProblem, logger_from_attrs

__all__ = ["STARTS", "SETTLING_LENGTH", "REST_SETTLING_LENGTH", "OPEN_START_RUN", "START_SPEED_TIME",
           "MIN_INFERRED_LENGTH", "START_TAPER", "RECORDING_LEAD_IN", "is_recording", "check_recording",
           "samples_at_steps", "recording_problem", "settling_length", "check_start", "recording_channels"]

_REQUIRED = ("bogie_acceleration",)
#: What a recording's inference takes of the track and the vehicle at its first sample (see the module's docs).
STARTS = ("open", "rest")
#: The stretch (m) at a recording's start reported as not inferred by default with an open start, where the
#: D1 error is still over 1.1 times the interior's (measured: see the module's docs).
SETTLING_LENGTH = 30.0
#: The same with a start at rest on level track, which the train was not: its error lasts longer.
REST_SETTLING_LENGTH = 60.0
#: Unknown track (m) an open start's model runs over before its rear wheel reaches the first sample: from rest,
#: the car's response has settled to the track it meets.
OPEN_START_RUN = 20.0
#: An open start's model runs at the recording's mean speed over its first this many seconds: short enough that
#: the speed does not jump where the data begin (a step in the wheels' advance per step slows conjugate gradients).
START_SPEED_TIME = 0.1
#: A recording must run on this far (m) past its settling: D1's longest wave, and room for the weight's search.
MIN_INFERRED_LENGTH = 25.0
#: With a start at rest, the data of a recording's first metres are brought in over this length (m, a raised
#: cosine from 0): there the believed start (at rest on level track) is wrong by far more than the noise.
START_TAPER = 20.0
#: Track (m) the believed model of a recording lays behind its rear wheel at the first scan, so that the
#: free end of the meshed track lies far from the car.
RECORDING_LEAD_IN = 25.0


def is_recording(measured) -> bool:
    """Whether a measurement is a recording (:func:`railmc.read_recording`): it starts anywhere, in motion."""
    return isinstance(measured, xr.Dataset) and measured.attrs.get("start") == "unknown"


def recording_channels(measured) -> list[str]:
    """The channels (:data:`railmc.model.vehicle.CHANNELS`, in its order) a recording holds over ``scan``."""
    return [c for c in CHANNELS if c in measured.data_vars and measured[c].dims == ("scan",)]


def check_recording(measured) -> None:
    """Refuse a recording that :func:`railmc.read_recording` would not give, naming what is wrong."""
    if not isinstance(measured, xr.Dataset):
        raise TypeError(f"measured must be an xarray.Dataset, got {type(measured).__name__}")
    missing = [v for v in _REQUIRED if v not in measured] + [c for c in ("x", "time") if c not in measured.coords]
    if missing:
        raise ValueError(f"recording lacks {missing}: read it with railmc.read_recording")
    for name in (*recording_channels(measured), "x", "time"):
        values = measured[name]
        if values.dims != ("scan",):
            raise ValueError(f"{name} must be over dim 'scan', got {values.dims}")
        bad = int(np.count_nonzero(~np.isfinite(values.values)))
        if bad:
            raise ValueError(f"{name} has {bad} non-finite value(s)")
    if measured.sizes["scan"] < 16:
        raise ValueError(f"the recording has {measured.sizes['scan']} scans: too short to infer")
    if not np.all(np.diff(measured["time"].values) > 0):
        raise ValueError("the recording's time must increase from scan to scan")


def samples_at_steps(t, a, steps) -> np.ndarray:
    """A logger's samples ``a`` at times ``t`` read at the model's time steps ``steps`` (s).

    Samples that fall on the steps (a logger at the model's rate) are taken as they are;
    otherwise a cubic spline in time (:func:`railmc.quality.filters.resample_in_time`), after the
    recording's anti-alias low-pass at :data:`railmc.quality.filters.ANTI_ALIAS_FRACTION` of the
    steps' Nyquist rate when the logger samples faster than the model steps.
    """
    from ..quality.filters import ANTI_ALIAS_FRACTION, resample_in_time

    t, a, steps = (np.asarray(v, dtype=float) for v in (t, a, steps))
    dt = steps[1] - steps[0] if steps.size > 1 else 1.0
    index = np.rint((steps - t[0]) / dt).astype(np.int64)
    if (steps.size <= t.size and index[-1] < t.size and np.allclose(np.diff(t), dt, rtol=RELATIVE_TOLERANCE, atol=0)
            and np.allclose(t[index], steps, rtol=0, atol=WHOLE_NUMBER_TOLERANCE * dt)):
        return a[index].copy()
    faster = float(np.median(np.diff(t))) < dt
    return resample_in_time(t, a, steps, ANTI_ALIAS_FRACTION * 0.5 / dt if faster else None)[0]


def settling_length(start: str) -> float:
    """The default settling (m) of a recording inferred with ``start`` (one of :data:`STARTS`)."""
    check_start(start)
    return SETTLING_LENGTH if start == "open" else REST_SETTLING_LENGTH


def check_start(start) -> str:
    """``start`` if it is one of :data:`STARTS`, else a ValueError naming the allowed values."""
    if not isinstance(start, str) or start not in STARTS:
        raise ValueError(f"start must be one of {list(STARTS)}, got {start!r}")
    return start


def recording_problem(measured, vehicle, track, contact, sim, sleeper_phase: float = 0.0,
                      start: str = STARTS[0]) -> InferenceProblem:
    """A recording laid on the believed model: the model runs in steps of ``sim.dt`` as the recording moves.

    The problem's scans are the model's time steps, and its profile grid the leading wheel's
    positions at them (m, 0 at the first sample); the data are the logger's samples read at
    the steps (:func:`samples_at_steps`), every channel it holds (:func:`recording_channels`)
    alike. With ``start="open"`` the steps begin ``vehicle.length + OPEN_START_RUN`` m before
    the first sample, at the speed of the recording's first :data:`START_SPEED_TIME` s, with no
    data there (row weight 0, every channel's); with ``"rest"`` at the first sample.
    ``sleeper_phase`` (m, in ``[0, Ls)``) is where the first sleeper lies after the
    recording's first sample.
    """
    check_start(start)
    if sim is not None and not isinstance(sim, SimulationParams):
        raise TypeError(f"sim must be a SimulationParams or None, got {type(sim).__name__}")
    if sim is not None and sim.varies:
        raise ValueError("sim.speed must not be a SpeedProfile for a recording: the recording gives the motion")
    vehicle, track, contact, sim = resolve_params(vehicle, track, contact, sim)
    channels = recording_channels(measured)
    if "sample_time" in measured:
        t = measured["sample_time"].values.astype(float)
        missing = [sample_variable(c) for c in channels if sample_variable(c) not in measured]
        if missing:
            raise ValueError(f"the recording has the channels {channels} over its scans but lacks the logger's samples "
                             f"{missing}: read it with railmc.read_recording")
        logged = {c: measured[sample_variable(c)].values.astype(float) for c in channels}
        x = measured["sample_position"].values.astype(float)
    else:  # a recording given by its scans alone
        t = measured["time"].values.astype(float)
        logged = {c: measured[c].values.astype(float) for c in channels}
        x = measured["x"].values.astype(float)
    if not (np.all(np.diff(t) > 0) and np.all(np.diff(x) >= 0)):
        raise ValueError("the recording's samples must move forward: time increasing, position not decreasing")
    n_steps = int(whole_steps(t[-1] - t[0], sim.dt)) + 1
    steps = t[0] + sim.dt * np.arange(n_steps)
    lead = np.interp(steps, t, x) - x[0]
    if not np.all(np.diff(lead) > 0):
        raise ValueError("the recording stands still between two of the model's steps: cut its stops out "
                         "(railmc.read_recording(..., split_at_gaps=True))")
    mean_speed = float(lead[-1] / (steps[-1] - steps[0]))
    n_before = 0
    if start == "open":  # the steps before the first sample, over unknown track at the speed the recording starts at
        k = min(max(1, int(round(START_SPEED_TIME / sim.dt))), lead.size - 1)
        first_speed = float(lead[k] / (steps[k] - steps[0]))
        n_before = int(math.ceil((vehicle.length + OPEN_START_RUN) / (first_speed * sim.dt)))
        lead = np.concatenate([-first_speed * sim.dt * np.arange(n_before, 0, -1), lead])
        n_steps += n_before
    spacing = mean_speed * sim.dt
    # the track reaches past the car's rear at its first step; x = 0 (the first sample) lies lead_in along it
    lead_in = vehicle.length + sim.end_clearance + RECORDING_LEAD_IN - float(lead[0])
    # sleepers lie at whole bays from the track's start: put the first one sleeper_phase after the first sample
    lead_in += (-(lead_in + sleeper_phase)) % track.Ls
    geometry = dataclasses.replace(sim, speed=mean_speed, lead_in=lead_in, lead_out=sim.end_clearance + 1.0)
    layout = RunLayout.build(float(lead[-1]), vehicle, track, geometry)
    layout = dataclasses.replace(layout, dx=float(spacing)).with_motion(lead, grid=lead)
    model = VTIModel(layout, vehicle, track, contact, dataclasses.replace(sim, speed=mean_speed))
    # every channel read at the steps as the bounce is; none before the first sample (those rows weigh 0)
    data = {c: np.concatenate([np.zeros(n_before), samples_at_steps(t, a, steps)]) for c, a in logged.items()}
    first, last = 1, n_steps - 1
    along = lead[first:last + 1]
    if start == "open":
        row_weight = np.where(along < 0.0, 0.0, 1.0)
    else:
        row_weight = np.where(along < START_TAPER, 0.5 * (1.0 - np.cos(np.pi * np.clip(along / START_TAPER, 0, 1))),
                              1.0)
    return InferenceProblem(model, data["bogie_acceleration"], first, last, row_weight, recording=True,
                            channel_data=data, logger=logger_from_attrs(measured.attrs))
