"""A simulation's speed as an odometer gives it, shared by the benchmarks: updates held between, with noise."""
from __future__ import annotations

import numpy as np

#: The odometer: updates per second, and the noise (m/s) of each update's value.
ODOMETER_RATE = 10.0
ODOMETER_NOISE = 0.1


def held_odometer(simulation, rate: float = ODOMETER_RATE, noise: float = ODOMETER_NOISE, seed: int = 3):
    """The simulation with its ``speed`` as an odometer gives it: the true speed at each update plus noise, held.

    The speed is a varying-speed simulation's ``speed`` over ``scan``; an update every
    ``1 / rate`` s from the first scan, its value held until the next.
    """
    t = simulation["time"].values - float(simulation["time"].values[0])
    update = np.floor(t * rate + 1e-9).astype(int)  # the update each sample holds
    first = np.r_[0, np.flatnonzero(np.diff(update)) + 1]  # the sample of each update
    values = simulation["speed"].values[first] + noise * np.random.default_rng(seed).standard_normal(first.size)
    return simulation.assign(speed=("scan", values[np.searchsorted(first, np.arange(t.size), side="right") - 1]))
