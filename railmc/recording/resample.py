"""A piece of a recording put on the uniform position grid of railmc's simulations."""
from __future__ import annotations

import numpy as np

from ..quality.filters import ANTI_ALIAS_FRACTION, ANTI_ALIAS_ORDER, resample_in_time

__all__ = ["COINCIDENT", "resample_piece"]

#: Relative tolerance (of the spacing) within which the position grid is taken to coincide with
#: the samples, which are then kept as they are (no filter, no interpolation).
COINCIDENT = 1e-9


def resample_piece(t, a, x, v, v_min, spacing, step):
    """One piece onto the position grid ``x[0] + k spacing``, as :func:`railmc.read_recording` tells.

    Parameters
    ----------
    t, a, x, v : numpy.ndarray
        The piece's time (s), acceleration (m s-2), position (m) and speed (m/s) at its rows.
    v_min : float
        Its lowest speed (m/s), which sets the anti-alias cut-off.
    spacing : float
        The grid's spacing (m).
    step : float
        The logger's median time step (s).

    Returns
    -------
    tuple
        The grid (m), the scan times (s), the acceleration (m s-2) and the speed (m/s) at
        them, and the attrs ``anti_alias``, ``anti_alias_cutoff`` (Hz) and ``resampling``.
    """
    n_scans = int(np.floor((x[-1] - x[0]) / spacing + COINCIDENT)) + 1
    grid = x[0] + spacing * np.arange(n_scans)
    if n_scans == t.size and np.max(np.abs(grid - x)) <= COINCIDENT * spacing:
        note = "none: the grid coincides with the samples"
        return grid, t.copy(), a.copy(), v.copy(), {"anti_alias": note, "anti_alias_cutoff": 0.0,
                                                     "resampling": note}
    tau = np.interp(grid, x, t)
    cutoff = ANTI_ALIAS_FRACTION * v_min / (2 * spacing)
    logger_nyquist = 0.5 / step
    if cutoff >= logger_nyquist:
        acc, _ = resample_in_time(t, a, tau)
        anti_alias, applied = "none: upsampled", 0.0
    else:
        acc, rate = resample_in_time(t, a, tau, cutoff, step)
        uniform = ("" if rate is None else f"; the samples first interpolated (cubic spline) onto uniform time "
                   f"steps of {1e3 / rate:.6g} ms")
        anti_alias = (f"Butterworth low-pass of order {ANTI_ALIAS_ORDER}, zero-phase (scipy.signal.sosfiltfilt), "
                      f"cut-off {cutoff:.6g} Hz = {ANTI_ALIAS_FRACTION} x the grid's lowest Nyquist rate in time "
                      f"({cutoff / ANTI_ALIAS_FRACTION:.6g} Hz at {v_min:.6g} m/s){uniform}")
        applied = float(cutoff)
    return grid, tau, acc, np.interp(tau, t, v), {
        "anti_alias": anti_alias, "anti_alias_cutoff": applied,
        "resampling": "acceleration by cubic spline in time (scipy make_interp_spline, k=3) at the scan times "
                      "t(x_k), speed linear in time"}

