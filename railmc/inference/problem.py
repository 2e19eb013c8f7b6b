"""What every inference method solves: a measurement laid on the believed model (:class:`InferenceProblem`).

A simulation's measurement (:func:`railmc.simulate`) is laid here on its own scan grid; a
recording's set-up, on the model's time steps, is :mod:`railmc.inference.recording_problem`.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np
import xarray as xr

from ..model.coupled import VTIModel
from ..model.layout import RunLayout
from ..model.logger import drift_sos, level_samples, model_filter
from ..params import ENDS, LoggerParams, SimulationParams, method_options, params_from_attrs, resolve_params
from .response import RecordResponse

__all__ = ["LS_CHANNEL", "InferenceProblem", "check_measurement", "simulation_problem", "LOGGER_ATTR",
           "logger_from_attrs"]

_REQUIRED = ("bogie_acceleration",)
#: The channel of the paper's sensor, the default of least squares.
LS_CHANNEL = next(o.default for o in method_options("least_squares") if o.name == "channels")[0]
_REQUIRED_ATTRS = ("sim", "profile_length", "profile_start", "first_profile_scan", "last_profile_scan")


@dataclass
class InferenceProblem:
    """A measurement laid on the believed model: what every method solves."""

    model: VTIModel
    acceleration: np.ndarray  #: measured leading-bogie acceleration at every scan (m/s^2)
    first: int  #: first scan of the inferred section
    last: int  #: last scan of the inferred section
    #: a recording's weight of each datum from scan ``first`` (None: all 1)
    row_weight: np.ndarray | None = None
    #: whether the measurement is a recording: then the problem's scans are the model's time steps
    recording: bool = False
    #: a recording's channels at the model's steps, by name (the bounce's is ``acceleration``); None for a simulation
    channel_data: dict | None = None
    #: the recording path (:class:`railmc.LoggerParams`) the model passes its channels through (None: none)
    logger: LoggerParams | None = None

    def filters(self) -> dict:
        """The recording path's operators on the model's steps, as :class:`RecordResponse` takes them: the logger's
        ``time_filter`` (:func:`railmc.model.logger.model_filter`), the ``drift_filter`` and its ``drift_level``."""
        if self.logger is None:
            return {}
        dt, speed = self.model.sim.dt, self.model.sim.reference_speed
        return dict(time_filter=model_filter(self.logger, dt, speed), drift_filter=drift_sos(self.logger, dt, speed),
                    drift_level=level_samples(self.logger, dt, speed))

    @classmethod
    def from_measurement(cls, measured: xr.Dataset, vehicle=None, track=None, contact=None,
                         sim: SimulationParams | None = None) -> InferenceProblem:
        """A measurement (a :func:`railmc.simulate` output) laid on the believed model (by default its own)."""
        check_measurement(measured)
        return simulation_problem(measured, vehicle, track, contact, sim)

    def data(self, channels, first: int, last: int) -> np.ndarray:
        """A recording's channels (n_channels, last - first + 1) at the model's steps ``first .. last``."""
        held = self.channel_data if self.channel_data is not None else {LS_CHANNEL: self.acceleration}
        missing = [c for c in channels if c not in held]
        if missing:
            raise ValueError(f"the recording lacks the channel(s) {missing}; it holds {list(held)}")
        return np.stack([held[c][first:last + 1] for c in channels])

    def record_response(self, channels=(LS_CHANNEL,), ends: str = "open") -> RecordResponse:
        """The affine response ``a0 + G x`` that least squares inverts (:mod:`railmc.inference.response`).

        ``ends="open"``: the unknowns are every elevation the leading wheel meets from the
        section's start to the record's end, and the data every scan from the section's
        start, so that what the wheels see after the section counts without being assumed;
        ``"known"``: the unknowns stop at the section's end (the lead-out after it is known
        and flat), the data still run to the record's end.
        """
        if ends not in ENDS:
            raise ValueError(f"ends must be one of {ENDS}, got {ends!r}")
        if self.recording:
            if ends != "open":
                raise ValueError("a recording's ends are open: nothing is known beyond it (ends='open')")
            self.data(channels, self.first, self.first)  # refuses a channel the recording lacks
            return RecordResponse(self.model, np.zeros(self.acceleration.size), self.first, self.last, self.last,
                                  tuple(channels), self.row_weight, **self.filters())
        n_scans = self.acceleration.size
        data_last = n_scans - 1
        last_unknown = data_last if ends == "open" else self.last
        return RecordResponse(self.model, np.zeros(n_scans), self.first, last_unknown, data_last, tuple(channels),
                              **self.filters())



def check_measurement(measured) -> None:
    """Refuse a measurement that is not a railmc simulation's output (with its attrs), naming what it lacks."""
    if not isinstance(measured, xr.Dataset):
        raise TypeError(f"measured must be an xarray.Dataset, got {type(measured).__name__}")
    missing = [v for v in _REQUIRED if v not in measured] + [c for c in ("x",) if c not in measured.coords]
    missing += [a for a in _REQUIRED_ATTRS if a not in measured.attrs]
    if missing:
        raise ValueError(f"measured dataset lacks {missing}: pass the output of railmc.simulate "
                         "(with railmc.add_noise for a noisy measurement)")
    a = measured["bogie_acceleration"]
    if a.dims != ("scan",):
        raise ValueError(f"bogie_acceleration must be over dim 'scan', got {a.dims}")
    bad = int(np.count_nonzero(~np.isfinite(a.values)))
    if bad:
        raise ValueError(f"bogie_acceleration has {bad} non-finite value(s)")



def simulation_problem(measured, vehicle, track, contact, sim) -> InferenceProblem:
    """A simulation's measurement laid on the believed model (by default the one that made it, from its attrs)."""
    m_vehicle, m_track, m_contact, m_sim = params_from_attrs(measured.attrs)
    vehicle, track, contact, sim = resolve_params(vehicle or m_vehicle, track or m_track,
                                                  contact or m_contact, sim or m_sim)
    if m_sim.varies:
        raise ValueError("the measurement was simulated at a varying speed: write it as a recording "
                         "(railmc.write_recording) and read it back (railmc.read_recording), which puts it on a "
                         "uniform position grid, to infer it")
    if sim.varies or not (math.isclose(sim.dt, m_sim.dt) and math.isclose(sim.speed, m_sim.speed)):
        raise ValueError(f"sim must have the measurement's dt ({m_sim.dt} s) and speed ({m_sim.speed} m/s), "
                         f"got {sim.dt} s and {sim.speed} m/s")
    attrs = measured.attrs
    n_scans = measured.sizes["scan"]
    first, last = int(attrs["first_profile_scan"]), int(attrs["last_profile_scan"])
    if not (0 < first <= last < n_scans):
        raise ValueError(f"measured dataset's profile scans {first}..{last} do not fit its {n_scans} scans")
    x = measured["x"].values
    layout = RunLayout.build(float(attrs["profile_length"]), vehicle, track, sim)
    layout = layout.with_grid(float(x[0] - attrs["profile_start"]), n_scans)
    model = VTIModel(layout, vehicle, track, contact, sim)
    return InferenceProblem(model, measured["bogie_acceleration"].values.astype(float), first, last,
                            logger=logger_from_attrs(measured.attrs))


#: The attribute of a simulation (:func:`railmc.log_channels`) or a recording (:func:`railmc.read_recording`)
#: holding the logger its channels passed through, as JSON (:meth:`railmc.LoggerParams.to_dict`).
LOGGER_ATTR = "logger"


def logger_from_attrs(attrs) -> LoggerParams | None:
    """The logger a dataset's channels passed through (its :data:`LOGGER_ATTR` attribute), or None."""
    text = attrs.get(LOGGER_ATTR)
    if text is None:
        return None
    try:
        data = json.loads(text)
    except (TypeError, ValueError):
        raise ValueError(f"the dataset's {LOGGER_ATTR!r} attribute is not a logger's JSON: {text!r}") from None
    return LoggerParams.from_dict(data)

