"""A simulation's channels through a logger, as a study makes a recording of them: :func:`log_channels`."""
from __future__ import annotations

import json
import math

import xarray as xr

from ..params import LoggerParams

__all__ = ["log_channels"]


def log_channels(simulation: xr.Dataset, logger: LoggerParams) -> xr.Dataset:
    """A simulation's channels as a logger gives them: its anti-alias filter, then its quantisation.

    Every channel of :data:`railmc.model.vehicle.CHANNELS` the dataset holds over ``scan``
    passes through the logger at the simulation's steps (``sim.dt`` apart in time at every
    speed; :func:`railmc.model.logger.logger_pass`): the filter from the first scan as from
    rest (a simulation starts at rest on its flat lead-in), or forward and backward; then
    rounded to whole quantisation steps. A sensor's gain, bias and noise come before the
    logger (:func:`railmc.add_noise` for white noise), so apply them first.

    The result carries the logger in its ``logger`` attribute (JSON), which
    :func:`railmc.write_recording` writes into the file and :func:`railmc.read_recording`
    reads back, so that the inference's model passes its channels through the same filter;
    :func:`railmc.infer` of the dataset itself does so too.

    Parameters
    ----------
    simulation : xarray.Dataset
        Output of :func:`railmc.simulate` (or of :func:`railmc.add_noise`), not yet logged.
    logger : LoggerParams
        Its ``sample_rate``, if given, must be the simulation's ``1 / sim.dt``: the logger
        samples at the simulation's scans.

    Returns
    -------
    xarray.Dataset
        A copy, its channels logged (their attributes kept), attrs ``logger`` added.
    """
    from ..model.logger import logger_pass
    from ..model.vehicle import CHANNELS

    if not isinstance(simulation, xr.Dataset):
        raise TypeError(f"simulation must be an xarray.Dataset (a railmc simulation), got {type(simulation).__name__}")
    if not isinstance(logger, LoggerParams):
        raise TypeError(f"logger must be a LoggerParams, got {type(logger).__name__}")
    if "logger" in simulation.attrs:
        raise ValueError("the simulation's channels have been logged already (its 'logger' attribute)")
    try:
        dt = float(json.loads(simulation.attrs["sim"])["dt"])
    except (KeyError, TypeError, ValueError):
        raise ValueError("simulation has no 'sim' attribute naming its dt: not a railmc simulation") from None
    if logger.sample_rate is not None and not math.isclose(logger.sample_rate, 1.0 / dt, rel_tol=1e-9):
        raise ValueError(f"LoggerParams.sample_rate must be the simulation's rate 1 / sim.dt = {1.0 / dt:g} Hz (or "
                         f"None), got {logger.sample_rate!r}")
    out = simulation.copy()
    for name in CHANNELS:
        if name in out.data_vars and out[name].dims == ("scan",):
            out[name] = out[name].copy(data=logger_pass(out[name].values, logger, dt))
    out.attrs["logger"] = json.dumps(logger.to_dict())
    return out
