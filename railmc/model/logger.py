"""The recording path in time: a logger's anti-alias filter and railmc's drift high-pass as operators.

Model specification, section 12: a logger low-passes each channel before it samples it,
so the forward model of a recording is ``F (a0 + G x)``, ``F`` a linear time-invariant
operator in time on each channel (:class:`railmc.LoggerParams`). Here ``F`` is a cascade
of second-order sections (``scipy.signal`` "sos"), run causally from a run's start at rest
(zero state: nothing moves before), on a model's steps ``dt`` apart:

- the anti-alias low-pass (:func:`anti_alias_sos`): the Butterworth of the logger's order
  and cut-off, discretised at ``dt`` by the bilinear transform;
- the drift high-pass (:func:`drift_sos`), which railmc applies to data and model alike
  when ``LoggerParams.drift = "high-pass"``: a Butterworth of order
  :data:`railmc.params.DRIFT_ORDER` at the mean speed over ``drift_wavelength``, run from
  the first data row after each channel's level (its mean over :func:`level_samples` rows)
  is taken out (:meth:`railmc.inference.response.RecordResponse.weigh`).

:func:`causal_filter` applies a cascade along one axis (the lower-triangular Toeplitz
matrix of its impulse response on a finite run), :func:`causal_filter_adjoint` its
transpose: the time-reversed filter, ``J F J`` with ``J`` the reversal.
"""
from __future__ import annotations

import numpy as np

from ..params import DRIFT_ORDER, LoggerParams

__all__ = ["anti_alias_sos", "drift_sos", "model_filter", "causal_filter", "causal_filter_adjoint",
           "logger_pass", "drift_cutoff", "level_samples"]


def _check_logger(logger) -> LoggerParams:
    if not isinstance(logger, LoggerParams):
        raise TypeError(f"logger must be a LoggerParams, got {type(logger).__name__}")
    return logger


def anti_alias_sos(logger: LoggerParams, dt: float) -> np.ndarray | None:
    """The logger's anti-alias low-pass at steps ``dt`` (s) as second-order sections (None: it has none)."""
    from scipy.signal import butter

    _check_logger(logger)
    if logger.filter == "none":
        return None
    nyquist = 0.5 / dt
    if logger.cutoff_hz >= nyquist:
        raise ValueError(f"LoggerParams.cutoff_hz must be below the steps' Nyquist rate {nyquist:g} Hz (steps of "
                         f"{dt:g} s), got {logger.cutoff_hz!r}: give filter='none' (a cut-off that far above the "
                         "band barely acts on it) or a finer SimulationParams.dt")
    return np.asarray(butter(logger.order, logger.cutoff_hz, btype="low", fs=1.0 / dt, output="sos"))


def drift_sos(logger: LoggerParams, dt: float, speed: float) -> np.ndarray | None:
    """The drift high-pass at steps ``dt`` (s) and mean speed ``speed`` (m/s), as second-order sections (or None)."""
    from scipy.signal import butter

    _check_logger(logger)
    if logger.drift == "none":
        return None
    cutoff = drift_cutoff(logger, speed)
    if not (0.0 < cutoff < 0.5 / dt):
        raise ValueError(f"the drift high-pass's cut-off {cutoff:g} Hz (speed {speed:g} m/s over LoggerParams."
                         f"drift_wavelength {logger.drift_wavelength:g} m) must lie in (0, {0.5 / dt:g}) Hz")
    return np.asarray(butter(DRIFT_ORDER, cutoff, btype="high", fs=1.0 / dt, output="sos"))


def model_filter(logger: LoggerParams | None, dt: float, speed: float) -> np.ndarray | None:
    """The logger's filter in a recording's forward model: its anti-alias low-pass, causal (None: identity).

    A zero-phase anti-alias filter is refused: it is not causal, so the least-squares
    approximations' kernels (which start at the scan an elevation is met on) cannot hold it.
    ``speed`` (m/s) is not used by the low-pass; it is the drift high-pass's
    (:func:`drift_sos`), which :class:`railmc.inference.response.RecordResponse` applies from
    the first data row rather than the run's start.
    """
    if logger is None:
        return None
    _check_logger(logger)
    if logger.filter != "none" and logger.phase != "causal":
        raise ValueError(f"LoggerParams.phase={logger.phase!r} is not modelled by the inference (its filter is not "
                         "causal): give phase='causal', or filter='none' where its cut-off lies far above the band")
    drift_sos(logger, dt, speed)  # its cut-off checked with the rest
    return anti_alias_sos(logger, dt)


def causal_filter(sos: np.ndarray | None, values: np.ndarray, axis: int = -1) -> np.ndarray:
    """The cascade ``sos`` run along ``axis`` from rest (zero state); None: ``values`` as they are."""
    from scipy.signal import sosfilt

    if sos is None:
        return values
    return sosfilt(sos, np.asarray(values, dtype=float), axis=axis)


def causal_filter_adjoint(sos: np.ndarray | None, weights: np.ndarray, axis: int = -1) -> np.ndarray:
    """The transpose of :func:`causal_filter` on the same run: the filter run backward in time."""
    if sos is None:
        return weights
    w = np.flip(np.asarray(weights, dtype=float), axis=axis)
    return np.flip(causal_filter(sos, w, axis=axis), axis=axis)


def drift_cutoff(logger: LoggerParams, speed: float) -> float:
    """The drift high-pass's cut-off (Hz): the mean speed (m/s) over ``logger.drift_wavelength``."""
    return float(speed) / _check_logger(logger).drift_wavelength


def level_samples(logger: LoggerParams | None, dt: float, speed: float) -> int:
    """The data rows over which the drift treatment takes each channel's level: one period of the high-pass's cut-off,
    over which the car's own acceleration averages out and a bias remains (1 without a high-pass)."""
    if logger is None or logger.drift == "none":
        return 1
    return max(1, int(round(1.0 / (drift_cutoff(logger, speed) * dt))))


def logger_pass(values: np.ndarray, logger: LoggerParams, dt: float, axis: int = -1) -> np.ndarray:
    """What the logger makes of a channel at steps ``dt`` (s): its anti-alias filter, then its quantisation.

    The filter runs from the first value as from rest (causal) or forward and backward
    (``scipy.signal.sosfiltfilt``, zero-phase); the quantisation rounds to whole steps of
    ``logger.quantisation_step`` (0: none). The drift high-pass is railmc's treatment of the
    data, not the logger's, and is not applied here.
    """
    from scipy.signal import sosfiltfilt

    _check_logger(logger)
    out = np.asarray(values, dtype=float)
    sos = anti_alias_sos(logger, dt)
    if sos is not None:
        out = causal_filter(sos, out, axis=axis) if logger.phase == "causal" else sosfiltfilt(sos, out, axis=axis)
    if logger.quantisation_step > 0.0:
        out = logger.quantisation_step * np.round(out / logger.quantisation_step)
    return out
