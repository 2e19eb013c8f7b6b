"""The naive baseline of the model specification (section 10): double integration.

No vehicle model at all: the leading bogie's vertical acceleration is band-passed to the
wavelengths 1-50 m at the running speed and integrated twice in time (here integrated first
and band-passed after, the same away from the ends, see below), and the result is read as
the rail profile at the leading wheel. A bogie follows the rail at long
wavelengths (its suspension and the wheels' contact hold it to the rail there), so the
double integral of its acceleration approximates the rail elevation in that band; both are
positive upward (``z`` up, as everywhere in railmc), so a rail rising under the bogie gives
a positive elevation. What the reading ignores is why it is naive: the bogie's centre lies
half the axle spacing behind the leading wheel and averages the two wheels' rails, and the
suspension's dynamics colour the response.

Method
    - The acceleration's mean is removed first: it lies outside the band, and a constant
      offset (a sensor reading gravity, a bias) would otherwise integrate to a parabola.
    - Integrated twice in time by the trapezoidal rule (``scipy.integrate.
      cumulative_trapezoid``), from zero velocity and elevation. Its gain at frequency
      ``f`` is ``(pi f dt / tan(pi f dt))^2``: 1 - 4e-4 for a 10 m wave at 40 m/s sampled
      every 2 ms, 0.955 for a 1 m wave at 150 km/h.
    - Band-passed zero-phase to the wavelengths ``band`` at the running speed (frequencies
      ``speed / longest`` to ``speed / shortest``) by :func:`railmc.quality.filters.band_pass`
      in time: the Butterworth of the level bands (order 4, forward and backward, 1 in
      mid-band and 1/2 at the edges; a high-pass when the upper edge reaches the Nyquist
      frequency), on the elevation rather than on the acceleration. That is what makes it
      drift-free: the unknown starting elevation and velocity add a straight line, which
      the band-pass removes, and the filter's odd padding continues a straight line as
      itself, so the line leaves no trace at the ends either. Band-passing the
      acceleration before integrating would leave its filter's end transients to be
      integrated into a drift.
    - Within about one longest wavelength of either end the result carries the filter's
      end error (see :mod:`railmc.quality.filters`): a record should run well beyond the
      stretch of interest.
"""
from __future__ import annotations

import math
import numbers

import numpy as np
from scipy.integrate import cumulative_trapezoid

from ..params import method_options
from ..quality.filters import band_pass

__all__ = ["DOUBLE_INTEGRATION_BAND", "double_integration"]

#: Default band of :func:`double_integration`: (shortest, longest) wavelength (m), the ``band`` option's default.
DOUBLE_INTEGRATION_BAND = next(o.default for o in method_options("double_integration") if o.name == "band")


def _positive(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (
            math.isfinite(value) and float(value) > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return float(value)


def double_integration(acceleration, dt: float, speed: float, band=DOUBLE_INTEGRATION_BAND) -> np.ndarray:
    """Rail profile read from the bogie acceleration by band-passing it and integrating twice.

    Parameters
    ----------
    acceleration : array_like
        The leading bogie's vertical acceleration (m/s^2, upward positive) at every scan:
        1-D, finite, uniformly sampled.
    dt : float
        Sampling interval (s), > 0.
    speed : float
        Running speed (m/s), > 0.
    band : (float, float)
        ``(shortest, longest)`` wavelength (m) kept, ``0 < shortest < longest``; the record,
        ``(n - 1) dt speed``, must be at least ``longest`` long.

    Returns
    -------
    numpy.ndarray
        The profile (m) at the leading wheel, one value per sample: at ``x0 + speed t``
        for the sample at time ``t``. See the module's documentation for the method.
    """
    a = np.asarray(getattr(acceleration, "values", acceleration), dtype=float)
    if a.ndim != 1:
        raise ValueError(f"acceleration must be 1-D, got shape {a.shape}")
    bad = int(np.count_nonzero(~np.isfinite(a)))
    if bad:
        raise ValueError(f"acceleration has {bad} non-finite sample(s)")
    dt = _positive("dt", dt)
    speed = _positive("speed", speed)
    try:
        shortest, longest = band
    except (TypeError, ValueError):
        raise ValueError(f"band must be two wavelengths (shortest, longest) in m, got {band!r}") from None
    shortest = _positive("band's shortest wavelength", shortest)
    longest = _positive("band's longest wavelength", longest)
    if not shortest < longest:
        raise ValueError(f"band must be (shortest, longest) with shortest < longest, got {band!r}")
    if (a.size - 1) * dt < longest / speed:
        raise ValueError(f"the record covers {(a.size - 1) * dt * speed:g} m at {speed:g} m/s, shorter than the "
                         f"band's longest wavelength ({longest:g} m)")
    if longest / speed <= 2.0 * dt:
        raise ValueError(f"the band's longest wavelength ({longest:g} m) passes in {longest / speed:g} s, within "
                         f"two samples (dt = {dt:g} s): the band lies beyond the sampling")

    velocity = cumulative_trapezoid(a - a.mean(), dx=dt, initial=0.0)
    elevation = cumulative_trapezoid(velocity, dx=dt, initial=0.0)
    return band_pass(elevation, dt, (shortest / speed, longest / speed))
