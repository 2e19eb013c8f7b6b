"""The "measured" signals: the simulated accelerations with sensor noise."""
from __future__ import annotations

import numpy as np
import xarray as xr

from ..deprecation import renamed_keywords
from ..model.vehicle import CHANNELS
from ..params import check_fraction
from ..seeding import CHANNEL_NOISE_KEY, as_generator, child_seed, describe_seed

__all__ = ["add_noise", "measured_noise", "PAPER_CHANNEL"]

#: The paper's sensor: its noise is drawn first from the seed (as before other channels were recorded).
PAPER_CHANNEL = "bogie_acceleration"


def _channel_seed(seed, index: int):
    """The seed of channel ``index`` (of :data:`CHANNELS`) other than the paper's sensor: a child of ``seed``."""
    if isinstance(seed, np.random.Generator):
        return seed  # a generator given by the caller draws every channel in turn
    return child_seed(seed, CHANNEL_NOISE_KEY + index)


@renamed_keywords(level="noise")
def add_noise(simulation: xr.Dataset, noise: float = 0.03, seed=0, channels=None) -> xr.Dataset:
    """Add Gaussian sensor noise to a simulation's recorded channels (accelerations and pitch rates), each its own.

    ``a_meas = a + noise * std(a) * N(0, 1)``, std over the whole record, channel by channel.

    Parameters
    ----------
    simulation : xarray.Dataset
        Output of :func:`railmc.simulate`.
    noise : float
        Noise level as a fraction of each signal's standard deviation (0.03 = 3 %); the
        keyword was ``level`` (still taken, deprecated).
    seed : int, SeedSequence or Generator
        Source of the noise. The leading bogie's (the paper's sensor) is drawn from it
        directly; every other channel from its own child seed (``SeedSequence(seed,
        spawn_key=(CHANNEL_NOISE_KEY + i,))``, :data:`railmc.seeding.CHANNEL_NOISE_KEY`
        = 1000, i its place in :data:`railmc.model.vehicle.CHANNELS`), so
        that adding or dropping a channel changes no other channel's noise.
    channels : list of str, optional
        The channels to noise (default: every recorded channel the simulation has).

    Returns
    -------
    xarray.Dataset
        A copy whose channels are noisy (``noise`` and ``noise_seed`` in their attrs, and
        ``noise`` in the Dataset's)
        and whose ``<channel>_clean`` keep the noise-free signals.
    """
    if not isinstance(simulation, xr.Dataset) or PAPER_CHANNEL not in simulation:
        raise ValueError("simulation must be a railmc simulation Dataset with 'bogie_acceleration'")
    present = [c for c in CHANNELS if c in simulation]
    if channels is None:
        channels = present
    channels = list(channels)
    unknown = [c for c in channels if c not in CHANNELS]
    if unknown:
        raise ValueError(f"unknown channel(s) {unknown}; the channels are {list(CHANNELS)}")
    missing = [c for c in channels if c not in simulation]
    if missing:
        raise ValueError(f"the simulation has no channel(s) {missing}; it has {present}")
    noisy_already = [c for c in channels if f"{c}_clean" in simulation]
    if noisy_already:
        raise ValueError(f"simulation already carries noise (it has {[f'{c}_clean' for c in noisy_already]})")
    noise = check_fraction("noise", noise)
    out = simulation.copy()
    rng = as_generator(seed)
    for index, name in enumerate(CHANNELS):
        if name not in channels:
            continue
        clean = simulation[name]
        a = clean.values
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name} has non-finite values")
        own = rng if name == PAPER_CHANNEL else as_generator(_channel_seed(seed, index))
        noisy = a + noise * a.std() * own.standard_normal(a.shape)
        out[f"{name}_clean"] = clean.copy()
        out[name] = (clean.dims, noisy, {
            **clean.attrs, "long_name": f"measured {clean.attrs.get('long_name', name)}",
            "noise": float(noise),
            "noise_seed": describe_seed(seed) if name == PAPER_CHANNEL else describe_seed(_channel_seed(seed, index)),
        })
    out.attrs["noise"] = float(noise)
    return out


def measured_noise(measured: xr.Dataset) -> float:
    """The sensor noise a measurement says :func:`add_noise` gave it (0 when none).

    Read from its ``noise`` attribute; a file written before railmc named it so carries
    ``noise_level``, which is read instead.
    """
    return float(measured.attrs.get("noise", measured.attrs.get("noise_level", 0.0)))
