"""Calibration on a reference section: a recording's sensors, odometer and model from a stretch of known geometry.

Model specification, section 12. Where a stretch's longitudinal level is known (a track
recording car's: ``r_ref`` over its own chainage), the recording over it pins what the
profile cannot be told apart from elsewhere: each channel's ``gain`` and ``bias``
(recorded = gain x true + bias), the odometer's ``odometer_scale`` and ``odometer_offset``
(chainage = offset + scale x recorded position) and the vehicle and track properties the
channels are most sensitive to. :func:`calibrate` minimises

    sum_c |y_c - g_c F(a0(theta) + G(theta) r_ref(offset + scale p)) - b_c|^2 / sigma_c^2
      + the Gaussian priors of every estimate at its believed value

over the recording's data rows whose wheels all stand on the reference (the response
``a0 + G x`` of :class:`railmc.inference.response.RecordResponse` on the recording laid on the
model with those properties and that odometer, :func:`~.recording_problem.recording_problem`,
its logger's anti-alias filter ``F`` included and no drift high-pass, which would take the
bias out of the data). Gauss-Newton: the properties on their logarithm, every Jacobian column
by a forward difference (one run of the model with the property moved) but the gains' and
biases' (exact: the prediction and 1) and the offset's (exact: ``G`` of the reference's slope);
``sigma_c`` each channel's residual RMS, re-estimated at every iteration. The posterior
covariance is the inverse of the Gauss-Newton Hessian at the estimate. The start is found
first by the odometer alone: the recording's bounce against the believed model's prediction,
cross-correlated window by window along the reference, gives the shift at each window, and a
straight line through the shifts the odometer's offset and scale to start from (a 0.5 % scale
error is 3 m at the end of 600 m of reference, far beyond the reach of Gauss-Newton on waves
of 3-25 m).

Why this and not the marginal likelihood of :mod:`.properties` (the profile unknown): with
the profile known, the misfit itself measures a gain (a profile read 2 % larger explains the
data as well as a 2 % gain when the profile is unknown; with it known, only the gain can),
the odometer (the reference's features must fall where the data show them) and the bias, and
each evaluation is two linear runs instead of a banded factorisation of the whole problem.

The residual is rarely white: the model's remaining error, a sensor's pink noise and the
odometer's own wander are correlated in time. The posterior std weighs each channel's rows by
the inverse of its residual's correlation length (:func:`correlation_length`, ``1 + 2 sum
rho_k`` to the autocorrelation's first zero; 1 for white noise), as many rows counting as one
independent one; the estimates themselves are unweighted. What remains unmodelled (the
odometer's wander is not an affine map) can still put an estimate several stds off: see
``benchmarks/calibration.py``.
"""
from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np
import xarray as xr

from ..errors import DataFileError
from ..io import REFERENCE_MAX_ELEVATION
from ..numerics import whole_steps
from ..params import ContactParams, LoggerParams, SimulationParams, TrackParams, VehicleParams, resolve_params
from .recording_problem import OPEN_START_RUN, recording_channels, recording_problem
from .uncertainty import PROPERTY_OWNER, check_properties, with_properties

__all__ = ["Calibration", "calibrate", "correlation_length", "CANDIDATE_PROPERTIES", "GEOMETRY_PROPERTIES",
           "MAX_PROPERTIES", "CALIBRATION_SETTLING", "GAIN_STD", "BIAS_STD", "SCALE_STD",
           "OFFSET_STD", "PROPERTY_STD", "MAX_ITERATIONS", "SleeperLine", "sleeper_line_scale", "SLEEPER_SEARCH",
           "SLEEPER_PROMINENCE"]

#: The properties :func:`calibrate` chooses among by their sensitivity when ``properties=None``: the Monte Carlo
#: study's eight and the bogie's mass.
CANDIDATE_PROPERTIES = ("kpw", "cpw", "ks", "cs", "mb", "kp", "kba", "ksb", "mba")
#: The most properties chosen by sensitivity: every candidate. Measured by ``benchmarks/calibration.py`` (2 km,
#: eight properties 5 % off), the gain came out 0.68 % and 0.35 % low (two draws) with the six most sensitive,
#: 0.38 % and 0.18 % low with all nine (the residual the same: the nine share the model's error more evenly), for
#: 18 s against 28 s on 600 m of reference.
MAX_PROPERTIES = len(CANDIDATE_PROPERTIES)
#: Properties that lay out the record (the wheels' spacing, the car's length, the sleepers'): refused, as the
#: posterior draws refuse them.
GEOMETRY_PROPERTIES = ("Lv", "Lb", "Ls")
#: A property is chosen by sensitivity when its prior std moves the fit's chi-square by at least this much.
SENSITIVITY_CHI2 = 1.0
#: Data rows are fitted from this far (m) past where the car's last wheel and the model's own run from rest
#: (``OPEN_START_RUN``) first stand on the reference: before, the model's start still shows.
CALIBRATION_SETTLING = 10.0
#: Rows are fitted up to this far (m) before the reference's end (room for the odometer's adjustment).
END_MARGIN = 2.0
#: Prior standard deviations: a gain (relative), a bias (m s-2, rad s-2 or rad/s: the channel's unit), the
#: odometer's scale (relative) and offset (m), a property (relative, on its logarithm).
GAIN_STD, BIAS_STD, SCALE_STD, OFFSET_STD, PROPERTY_STD = 0.05, 0.1, 0.01, 2.0, 0.1
#: The most Gauss-Newton iterations.
MAX_ITERATIONS = 10
#: Gauss-Newton stops when no estimate moved by more than this fraction of its prior std.
STEP_TOLERANCE = 1e-3
#: Forward-difference steps: a property's logarithm, the odometer's scale.
LOG_STEP, SCALE_STEP = 1e-3, 1e-4
#: The start's cross-correlation windows (m) of the bounce along the reference.
WINDOW = 60.0
#: The sleeper-passing line is searched within this fraction of ``1 / Ls`` (:func:`sleeper_line_scale`).
SLEEPER_SEARCH = 0.03
#: A sleeper-passing line must stand this many times above the median of the spectrum searched.
SLEEPER_PROMINENCE = 10.0
#: The start's search of the odometer's shift reaches this many prior stds of the offset and scale.
SEARCH_STDS = 3.0


def _reference_arrays(reference) -> tuple[np.ndarray, np.ndarray, str]:
    """``(x m, elevation m, where)`` of a reference given as a file, a pair of arrays, a DataArray over ``x`` or a
    Dataset/DataFrame with ``x`` and ``elevation``."""
    if isinstance(reference, (str, Path)):
        from ..io import read_reference

        x, e = read_reference(reference)  # checked there
        return x, e, str(reference)
    if isinstance(reference, xr.DataArray):
        x, e, where = reference["x"].values, reference.values, "the reference DataArray"
    elif isinstance(reference, tuple) and len(reference) == 2:
        x, e, where = reference[0], reference[1], "the reference (x, elevation)"
    else:
        try:
            x, e = reference["x"], reference["elevation"]
        except (KeyError, TypeError, IndexError):
            raise TypeError("reference must be a CSV file (x, elevation), a pair of arrays (x m, elevation m), a "
                            f"DataArray over x or a table with columns x and elevation, got {type(reference).__name__}"
                            ) from None
        where = "the reference table"
    x, e = np.asarray(x, dtype=float).ravel(), np.asarray(e, dtype=float).ravel()
    _check_reference(x, e, where, ValueError)
    return x, e, where


def _check_reference(x, e, where: str, error) -> None:
    if x.size != e.size:
        raise error(f"{where}: x has {x.size} values and elevation {e.size}")
    if x.size < 16:
        raise error(f"{where}: x has {x.size} rows, at least 16 are needed")
    for name, v in (("x", x), ("elevation", e)):
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            raise error(f"{where}: {name} is not finite at row {int(bad[0]) + 1}")
    step = np.diff(x)
    if not np.all(step > 0):
        raise error(f"{where}: x must increase from row to row (row {int(np.flatnonzero(step <= 0)[0]) + 2} does not)")
    if np.max(np.abs(e - np.median(e))) > REFERENCE_MAX_ELEVATION:
        raise error(f"{where}: elevation varies by {np.ptp(e):.4g} m: a longitudinal level in mm? state "
                    "'# units: elevation=mm' before the header")


@dataclass
class Calibration:
    """What :func:`calibrate` found: a recording's sensors, odometer and model, with posterior stds and priors.

    Written by :meth:`to_toml`, read back by :meth:`from_toml` (``railmc survey
    --calibration`` and ``railmc infer RECORDING --calibration`` read it), applied to a
    recording by :meth:`apply`; :meth:`table` and :meth:`report` set the estimates against
    their priors.

    Attributes
    ----------
    vehicle, track : VehicleParams, TrackParams
        The believed ones with the estimated properties set.
    channels : tuple of str
        The channels calibrated.
    gain, bias : dict
        By channel: recorded = gain x true + bias (bias in the channel's SI unit).
    odometer_scale, odometer_offset : float
        chainage = offset (m) + scale x recorded position.
    gain_std, bias_std, odometer_scale_std, odometer_offset_std
        Their posterior stds (the Gauss-Newton Hessian's).
    properties, property_std : dict
        The estimated properties (each in its own unit) and their posterior stds.
    priors : dict
        Every estimate's prior ``(mean, std)`` by name (``gain.<channel>``,
        ``bias.<channel>``, ``odometer_scale``, ``odometer_offset``, ``<property>``; a
        property's std relative, on its logarithm).
    residual_rms, residual_fraction : dict
        The fit's residual by channel: RMS (the channel's unit) and as a fraction of the
        channel's std over the rows fitted.
    residual_correlation : dict
        By channel, how many rows of its residual carry one row's worth of information
        (:func:`correlation_length`; 1 for white noise): the posterior stds weigh each
        channel's rows by its inverse, so that a residual correlated in time (the model's
        error, pink noise, the odometer's own wander) does not make them overconfident.
    fitted_length : float
        The stretch (m) of the reference the fitted rows cover.
    iterations, converged
        Gauss-Newton's iterations, and whether it met its tolerance.
    reference, reference_extent
        Where the reference came from, and its first and last x (m).
    sleeper_scale : float
        The odometer scale the bounce's sleeper-passing line reads over the whole recording
        (:func:`sleeper_line_scale`; NaN when no line stands out): a check of
        ``odometer_scale`` without the reference.
    """

    vehicle: VehicleParams
    track: TrackParams
    channels: tuple[str, ...]
    gain: dict
    bias: dict
    odometer_scale: float
    odometer_offset: float
    gain_std: dict = field(default_factory=dict)
    bias_std: dict = field(default_factory=dict)
    odometer_scale_std: float = math.nan
    odometer_offset_std: float = math.nan
    properties: dict = field(default_factory=dict)
    property_std: dict = field(default_factory=dict)
    priors: dict = field(default_factory=dict)
    residual_rms: dict = field(default_factory=dict)
    residual_fraction: dict = field(default_factory=dict)
    #: by channel, the rows of residual per independent one (:func:`correlation_length`), which the stds take in
    residual_correlation: dict = field(default_factory=dict)
    fitted_length: float = math.nan  #: m of the reference the fitted rows cover
    iterations: int = 0
    converged: bool = True
    reference: str = ""  #: where the reference came from
    reference_extent: tuple = (math.nan, math.nan)  #: (first, last) x of the reference (m)
    #: the odometer scale the sleeper-passing line reads (:func:`sleeper_line_scale`, NaN: no line), a check
    sleeper_scale: float = math.nan

    # ---------------------------------------------------------------- applying it
    def apply(self, recording: xr.Dataset) -> xr.Dataset:
        """The recording with its gains and biases removed and its positions in the reference's chainage.

        Every channel calibrated (``(recorded - bias) / gain``, its scans and its logger's
        samples), ``x`` and ``sample_position`` mapped to ``odometer_offset + odometer_scale x
        position``, the speed and ``scan_spacing`` scaled: a recording :func:`railmc.infer`
        and :func:`railmc.infer_line` take as they take one read by
        :func:`railmc.read_recording`. Attrs ``calibration`` (this calibration's numbers, JSON).
        """
        from ..model.vehicle import sample_variable

        if not isinstance(recording, xr.Dataset) or "x" not in recording.coords:
            raise TypeError("apply() takes a recording (railmc.read_recording's Dataset)")
        if "calibration" in recording.attrs:
            raise ValueError("the recording is calibrated already (its 'calibration' attribute): apply a calibration "
                             "to the recording as read")
        held = recording_channels(recording)
        missing = [c for c in self.channels if c not in held]
        if missing:
            raise ValueError(f"the recording lacks the calibrated channel(s) {missing}; it holds {held}")
        out = recording.copy()
        for c in self.channels:
            for name in (c, sample_variable(c)):
                if name in out:
                    out[name] = (out[name] - self.bias[c]) / self.gain[c]
                    out[name].attrs = dict(recording[name].attrs)
        s, o = float(self.odometer_scale), float(self.odometer_offset)
        out = out.assign_coords(x=("scan", o + s * recording["x"].values, dict(recording["x"].attrs)))
        if "sample_position" in out:
            out["sample_position"] = ("sample", o + s * recording["sample_position"].values,
                                      dict(recording["sample_position"].attrs))
        if "speed" in out:
            out["speed"] = out["speed"] * s
            out["speed"].attrs = dict(recording["speed"].attrs)
        attrs = dict(recording.attrs)
        for name in ("scan_spacing", "mean_speed"):
            if name in attrs:
                attrs[name] = float(attrs[name]) * s
        if "start_chainage" in attrs:
            attrs["start_chainage"] = o + s * float(attrs["start_chainage"])
        attrs["calibration"] = json.dumps(self.summary())
        out.attrs = attrs
        return out

    def summary(self) -> dict:
        """The calibration's numbers (no parameter sets) as plain types."""
        return {"channels": list(self.channels), "gain": dict(self.gain), "bias": dict(self.bias),
                "odometer_scale": self.odometer_scale, "odometer_offset": self.odometer_offset,
                "properties": dict(self.properties), "reference": self.reference}

    # ---------------------------------------------------------------- its report
    def rows(self) -> list[tuple]:
        """``(estimate, unit, value, posterior std, prior mean, prior std)`` of every estimate (a property's prior
        std in its own unit, at the prior mean)."""
        from ..model.vehicle import CHANNELS
        from .uncertainty import property_units

        out = []
        for c in self.channels:
            out.append((f"gain {c}", "1", self.gain[c], self.gain_std.get(c, math.nan), *self.priors[f"gain.{c}"]))
            out.append((f"bias {c}", CHANNELS[c][1], self.bias[c], self.bias_std.get(c, math.nan),
                        *self.priors[f"bias.{c}"]))
        out.append(("odometer_scale", "1", self.odometer_scale, self.odometer_scale_std,
                    *self.priors["odometer_scale"]))
        out.append(("odometer_offset", "m", self.odometer_offset, self.odometer_offset_std,
                    *self.priors["odometer_offset"]))
        names = list(self.properties)
        for name, unit in zip(names, property_units(names)):
            mean, rel = self.priors[name]
            out.append((name, unit, self.properties[name], self.property_std[name], mean, rel * mean))
        return out

    def table(self) -> str:
        """The estimates against their priors as a plain-text table, then the fit's residual."""
        lines = [f"{'estimate':<32} {'unit':<6} {'value':>13} {'std':>11} {'prior':>13} {'prior std':>11} "
                 f"{'z':>6}"]
        for name, unit, value, std, mean, prior_std in self.rows():
            z = (value - mean) / prior_std if prior_std > 0 else math.nan
            lines.append(f"{name:<32} {unit:<6} {value:>13.6g} {std:>11.3g} {mean:>13.6g} {prior_std:>11.3g} "
                         f"{z:>+6.2f}")
        for c in self.channels:
            lines.append(f"residual {c}: RMS {self.residual_rms[c]:.4g} ({100 * self.residual_fraction[c]:.2f} % of "
                         f"the channel's std; {self.residual_correlation.get(c, math.nan):.3g} rows per independent "
                         "one)")
        lines.append(f"odometer scale by the sleeper-passing line (a check without the reference): "
                     f"{self.sleeper_scale:.6g}")
        lines.append(f"fitted {self.fitted_length:.1f} m of the reference ({self.reference}); {self.iterations} "
                     f"Gauss-Newton iteration(s), {'converged' if self.converged else 'NOT converged'}")
        return "\n".join(lines)

    def report(self) -> str:
        """The calibration report in Markdown: the fit's residual and the estimates against their priors."""
        lines = ["# Calibration on a reference section", "",
                 f"Reference: {self.reference}, x {self.reference_extent[0]:.6g}-{self.reference_extent[1]:.6g} m; "
                 f"fitted over {self.fitted_length:.1f} m of it in {self.iterations} Gauss-Newton iteration(s) "
                 f"({'converged' if self.converged else 'not converged'}).", "",
                 "## Fit residual", "", "| channel | RMS | share of the channel's std | rows per independent one |",
                 "|---|---|---|---|"]
        lines += [f"| {c} | {self.residual_rms[c]:.4g} | {100 * self.residual_fraction[c]:.2f} % | "
                  f"{self.residual_correlation.get(c, math.nan):.3g} |" for c in self.channels]
        lines += ["", f"The odometer scale the sleeper-passing line reads over the whole recording, a check without "
                  f"the reference: {self.sleeper_scale:.6g}."]
        lines += ["", "## Estimates against priors", "",
                  "Posterior std from the Gauss-Newton Hessian, each channel's rows weighed by its residual's "
                  "correlation; z = (estimate - prior mean) / prior std.", "",
                  "| estimate | unit | value | posterior std | prior mean | prior std | z |",
                  "|---|---|---|---|---|---|---|"]
        for name, unit, value, std, mean, prior_std in self.rows():
            z = (value - mean) / prior_std if prior_std > 0 else math.nan
            lines.append(f"| {name} | {unit} | {value:.6g} | {std:.3g} | {mean:.6g} | {prior_std:.3g} | {z:+.2f} |")
        return "\n".join(lines) + "\n"

    def write_report(self, path, overwrite: bool = False) -> Path:
        """Write :meth:`report` (Markdown) to ``path``, atomically; an existing file only with ``overwrite``."""
        from ..io import atomic_output

        path = Path(path)
        with atomic_output(path, overwrite=overwrite) as tmp:
            tmp.write_text(self.report(), encoding="utf-8")
        return path

    # ---------------------------------------------------------------- TOML
    def to_toml(self, path, overwrite: bool = False) -> Path:
        """Write the calibration as TOML (read back by :meth:`from_toml`), atomically; an existing file only with
        ``overwrite``."""
        from ..io import atomic_output, params_toml

        q = _toml_float
        lines = ["# railmc calibration on a reference section (railmc.calibrate); read by Calibration.from_toml,",
                 "# `railmc survey --calibration` and `railmc infer RECORDING --calibration`.",
                 "[calibration]", f"reference = {json.dumps(self.reference)}",
                 f"reference_extent = [{q(self.reference_extent[0])}, {q(self.reference_extent[1])}]",
                 f"fitted_length = {q(self.fitted_length)}", f"iterations = {int(self.iterations)}",
                 f"converged = {'true' if self.converged else 'false'}",
                 f"channels = [{', '.join(json.dumps(c) for c in self.channels)}]",
                 f"sleeper_scale = {q(self.sleeper_scale)}", "",
                 "[odometer]  # chainage = offset + scale x recorded position",
                 f"scale = {q(self.odometer_scale)}", f"scale_std = {q(self.odometer_scale_std)}",
                 f"scale_prior = [{q(self.priors['odometer_scale'][0])}, {q(self.priors['odometer_scale'][1])}]",
                 f"offset = {q(self.odometer_offset)}", f"offset_std = {q(self.odometer_offset_std)}",
                 f"offset_prior = [{q(self.priors['odometer_offset'][0])}, {q(self.priors['odometer_offset'][1])}]"]
        for c in self.channels:
            lines += ["", f"[sensor.{c}]  # recorded = gain x true + bias", f"gain = {q(self.gain[c])}",
                      f"gain_std = {q(self.gain_std.get(c, math.nan))}",
                      f"gain_prior = [{q(self.priors[f'gain.{c}'][0])}, {q(self.priors[f'gain.{c}'][1])}]",
                      f"bias = {q(self.bias[c])}", f"bias_std = {q(self.bias_std.get(c, math.nan))}",
                      f"bias_prior = [{q(self.priors[f'bias.{c}'][0])}, {q(self.priors[f'bias.{c}'][1])}]",
                      f"residual_rms = {q(self.residual_rms.get(c, math.nan))}",
                      f"residual_fraction = {q(self.residual_fraction.get(c, math.nan))}",
                      f"residual_correlation = {q(self.residual_correlation.get(c, math.nan))}"]
        for name in self.properties:
            lines += ["", f"[properties.{name}]  # prior: mean and relative std (on the logarithm)",
                      f"value = {q(self.properties[name])}", f"std = {q(self.property_std[name])}",
                      f"prior = [{q(self.priors[name][0])}, {q(self.priors[name][1])}]"]
        text = "\n".join(lines) + "\n\n" + params_toml(self.vehicle) + "\n" + params_toml(self.track)
        path = Path(path)
        with atomic_output(path, overwrite=overwrite) as tmp:
            tmp.write_text(text, encoding="utf-8")
        return path

    @classmethod
    def from_toml(cls, path) -> Calibration:
        """A calibration from :meth:`to_toml`'s file; a missing or bad field refused in one line naming it."""
        from ..io import read_toml

        path = Path(path)
        data = read_toml(path)

        def get(table: str, key: str, where=None):
            holder = data if where is None else where
            try:
                return holder[table][key] if table else holder[key]
            except (KeyError, TypeError):
                raise DataFileError(f"{path}: lacks [{table}] {key}" if table else f"{path}: lacks {key}") from None

        try:
            channels = tuple(str(c) for c in get("calibration", "channels"))
            sensor = data.get("sensor", {})
            gain, bias, gain_std, bias_std, rms, frac, corr, priors = {}, {}, {}, {}, {}, {}, {}, {}
            for c in channels:
                if c not in sensor:
                    raise DataFileError(f"{path}: lacks [sensor.{c}] of the channel {c!r} it names")
                s = sensor[c]
                gain[c], bias[c] = float(get("", "gain", s)), float(get("", "bias", s))
                if not (math.isfinite(gain[c]) and gain[c] > 0):
                    raise DataFileError(f"{path}: [sensor.{c}] gain must be a finite number > 0, got {gain[c]!r}")
                if not math.isfinite(bias[c]):
                    raise DataFileError(f"{path}: [sensor.{c}] bias must be a finite number, got {bias[c]!r}")
                gain_std[c], bias_std[c] = float(s.get("gain_std", math.nan)), float(s.get("bias_std", math.nan))
                rms[c], frac[c] = float(s.get("residual_rms", math.nan)), float(s.get("residual_fraction", math.nan))
                corr[c] = float(s.get("residual_correlation", math.nan))
                priors[f"gain.{c}"] = tuple(float(v) for v in s.get("gain_prior", (1.0, math.nan)))
                priors[f"bias.{c}"] = tuple(float(v) for v in s.get("bias_prior", (0.0, math.nan)))
            odo = data.get("odometer", {})
            scale, offset = float(get("odometer", "scale")), float(get("odometer", "offset"))
            if not (math.isfinite(scale) and scale > 0):
                raise DataFileError(f"{path}: [odometer] scale must be a finite number > 0, got {scale!r}")
            if not math.isfinite(offset):
                raise DataFileError(f"{path}: [odometer] offset must be a finite number, got {offset!r}")
            priors["odometer_scale"] = tuple(float(v) for v in odo.get("scale_prior", (1.0, math.nan)))
            priors["odometer_offset"] = tuple(float(v) for v in odo.get("offset_prior", (0.0, math.nan)))
            props, prop_std = {}, {}
            for name, table in data.get("properties", {}).items():
                check_properties(name)
                props[name], prop_std[name] = float(get("", "value", table)), float(table.get("std", math.nan))
                priors[name] = tuple(float(v) for v in table.get("prior", (props[name], math.nan)))
            vehicle = VehicleParams.from_dict(data.get("vehicle", {}))
            track = TrackParams.from_dict(data.get("track", {}))
            meta = data.get("calibration", {})
            extent = tuple(float(v) for v in meta.get("reference_extent", (math.nan, math.nan)))
        except DataFileError:
            raise
        except (TypeError, ValueError) as exc:
            raise DataFileError(f"{path}: {exc}") from None
        return cls(vehicle, track, channels, gain, bias, scale, offset, gain_std, bias_std,
                   float(odo.get("scale_std", math.nan)), float(odo.get("offset_std", math.nan)), props, prop_std,
                   priors, rms, frac, corr, float(meta.get("fitted_length", math.nan)), int(meta.get("iterations", 0)),
                   bool(meta.get("converged", True)), str(meta.get("reference", "")), extent,
                   float(meta.get("sleeper_scale", math.nan)))


def _toml_float(value) -> str:
    value = float(value)
    if math.isnan(value):
        return "nan"
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return repr(value)


# -------------------------------------------------------------------- the fit
class _Fit:
    """The recording cut to the reference, laid on the model for each ``(properties, scale, offset)``."""

    def __init__(self, recording, x_ref, e_ref, vehicle, track, contact, sim, channels, names, scale0, offset0):
        from scipy.interpolate import CubicSpline

        from ..model.vehicle import sample_variable

        self.vehicle, self.track, self.contact, self.sim = vehicle, track, contact, sim
        self.channels, self.names = tuple(channels), tuple(names)
        self.x_ref = x_ref
        self.spline = CubicSpline(x_ref, e_ref - e_ref[0])
        self.slope = self.spline.derivative()
        if "sample_time" in recording:
            t = recording["sample_time"].values.astype(float)
            p = recording["sample_position"].values.astype(float)
            logged = {c: recording[sample_variable(c)].values.astype(float) for c in self.channels}
        else:
            t = recording["time"].values.astype(float)
            p = recording["x"].values.astype(float)
            logged = {c: recording[c].values.astype(float) for c in self.channels}
        # the samples whose believed chainage lies from where the car's last wheel stands on the reference
        chain = offset0 + scale0 * p
        keep = np.flatnonzero((chain >= x_ref[0] + vehicle.length) & (chain <= x_ref[-1] + 5.0))
        if keep.size < 16:
            raise ValueError(f"the recording (chainage {chain[0]:.6g}-{chain[-1]:.6g} m by the believed odometer) "
                             f"covers too little of the reference ({x_ref[0]:.6g}-{x_ref[-1]:.6g} m, less the car's "
                             f"{vehicle.length:g} m)")
        self.t, self.p = t[keep], p[keep]
        self.logged = {c: v[keep] for c, v in logged.items()}
        logger = LoggerParams.from_dict(json.loads(recording.attrs["logger"])) if "logger" in recording.attrs else None
        # the anti-alias filter modelled, but no drift high-pass: it would take the bias out of the data
        self.logger = None if logger is None else dataclasses.replace(logger, drift="none")
        self.dt = sim.dt
        self.steps = self.t[0] + self.dt * np.arange(int(whole_steps(self.t[-1] - self.t[0], self.dt)) + 1)
        self.runs = 0
        self._last: tuple | None = None  # the last model laid: (theta, problem, response, chain, step, prediction)

    def dataset(self, scale: float, offset: float) -> xr.Dataset:
        attrs = {"start": "unknown"}
        if self.logger is not None:
            attrs["logger"] = json.dumps(self.logger.to_dict())
        return xr.Dataset({c: ("scan", v) for c, v in self.logged.items()},
                          coords={"x": ("scan", offset + scale * self.p), "time": ("scan", self.t)}, attrs=attrs)

    def model(self, theta):
        """``(vehicle, track, scale, offset)`` of ``theta`` (log-properties, scale, offset)."""
        k = len(self.names)
        values = np.exp(theta[:k])
        vehicle, track = with_properties(self.vehicle, self.track, self.names, values) if k else (self.vehicle,
                                                                                                  self.track)
        return vehicle, track, float(theta[k]), float(theta[k + 1])

    def laid(self, theta):
        """The response on the model of ``theta``, the chainage of its unknowns and the steps of its data rows."""
        vehicle, track, scale, offset = self.model(theta)
        problem = recording_problem(self.dataset(scale, offset), vehicle, track, self.contact, self.sim, start="open")
        response = problem.record_response(self.channels, "open")
        lead = problem.model.layout.lead_x
        assert lead is not None
        n_before = int(np.searchsorted(lead, 0.0))
        chain = offset + scale * self.p[0] + lead[response.first:response.last + 1]
        # data row i is the model's step first + i, the recording's time step first + i - n_before
        step = response.first + np.arange(response.n_steps) - n_before
        return problem, response, chain, step

    def predict(self, theta, slope: bool = False):
        """The predicted channels (n_channels, n_time_steps) at the recording's time steps (NaN where the model has
        no row), and with ``slope`` their derivative in the offset."""
        theta = np.asarray(theta, dtype=float)
        if self._last is not None and np.array_equal(self._last[0], theta):
            problem, response, chain, step, out = self._last[1:]
        else:
            problem, response, chain, step = self.laid(theta)
            x = self.spline(np.clip(chain, self.x_ref[0], self.x_ref[-1]))
            a = response.offset() + response.matvec(x).reshape(len(self.channels), -1)
            self.runs += 2
            out = np.full((len(self.channels), self.steps.size), np.nan)
            inside = (step >= 0) & (step < self.steps.size)
            out[:, step[inside]] = a[:, inside]
            self._last = (theta.copy(), problem, response, chain, step, out)
        inside = (step >= 0) & (step < self.steps.size)
        if not slope:
            return out, problem
        d = self.slope(chain) * ((chain >= self.x_ref[0]) & (chain <= self.x_ref[-1]))
        g = response.matvec(d).reshape(len(self.channels), -1)
        self.runs += 1
        dout = np.full_like(out, np.nan)
        dout[:, step[inside]] = g[:, inside]
        return out, problem, dout

    def data(self, problem) -> np.ndarray:
        """The recording's channels at its time steps (n_channels, n_time_steps)."""
        lead = problem.model.layout.lead_x
        n_before = int(np.searchsorted(lead, 0.0))
        return problem.data(self.channels, n_before, n_before + self.steps.size - 1)


def correlation_length(residual: np.ndarray) -> float:
    """How many rows of ``residual`` carry one row's worth of information: ``1 + 2 sum_k rho_k`` over its
    autocorrelation ``rho_k`` up to its first lag at or below 0 (1 for white noise, at least 1)."""
    r = np.asarray(residual, dtype=float) - np.mean(residual)
    n = r.size
    spectrum = np.fft.rfft(r, 2 * n)
    acf = np.fft.irfft(np.abs(spectrum) ** 2, 2 * n)[:n]
    if acf[0] <= 0:
        return 1.0
    rho = acf / acf[0]
    stop = np.flatnonzero(rho[1:] <= 0.0)
    end = int(stop[0]) + 1 if stop.size else n
    return float(max(1.0, 1.0 + 2.0 * np.sum(rho[1:end])))


def _linear(y, p, w: float, g0, sg, b0, sb):
    """Gain and bias of ``y ~ g p + b`` (every row of weight ``w``, Gaussian priors): the 2 x 2 normal equations."""
    A = w * np.array([[np.sum(p * p), np.sum(p)], [np.sum(p), p.size]]) + np.diag([1 / sg**2, 1 / sb**2])
    r = w * np.array([np.sum(p * y), np.sum(y)]) + np.array([g0 / sg**2, b0 / sb**2])
    return np.linalg.solve(A, r)


def _align(fit: _Fit, theta, data, rows, scale_std: float, offset_std: float):
    """The odometer's scale and offset to start from: the bounce against the believed prediction, window by window
    (see the module)."""
    from ..quality.filters import band_pass

    pred, _ = fit.predict(theta)
    k = len(fit.names)
    scale, offset = float(theta[k]), float(theta[k + 1])
    c = 0  # the first channel (the bounce) aligns the odometer
    chain = offset + scale * np.interp(fit.steps, fit.t, fit.p)
    sel = rows & np.isfinite(pred[c])
    lo, hi = float(chain[sel][0]), float(chain[sel][-1])
    dx = 0.05
    grid = np.arange(lo, hi, dx)
    if grid.size < 64:
        return scale, offset, 0
    y = band_pass(np.interp(grid, chain[sel], data[c][sel]), dx, (1.0, 30.0))
    q = band_pass(np.interp(grid, chain[sel], pred[c][sel]), dx, (1.0, 30.0))
    reach = SEARCH_STDS * (offset_std + scale_std * max(abs(lo), abs(hi)))
    lags = int(math.ceil(reach / dx))
    n_win = max(1, int((hi - lo) // WINDOW))
    centres, shifts, weights = [], [], []
    for j in range(n_win):
        a = int(j * WINDOW / dx)
        b = min(grid.size, int((j + 1) * WINDOW / dx))
        if b - a < 64:
            continue
        best, at = -np.inf, 0
        corr = np.full(2 * lags + 1, -np.inf)
        for i, lag in enumerate(range(-lags, lags + 1)):
            a2, b2 = a + lag, b + lag
            if a2 < 0 or b2 > grid.size:
                continue
            u, v = y[a:b], q[a2:b2]
            corr[i] = float(np.dot(u, v) / math.sqrt(max(np.dot(u, u) * np.dot(v, v), 1e-300)))
            if corr[i] > best:
                best, at = corr[i], i
        frac = 0.0
        if 0 < at < corr.size - 1 and np.isfinite(corr[at - 1]) and np.isfinite(corr[at + 1]):
            den = corr[at - 1] - 2 * corr[at] + corr[at + 1]
            frac = 0.5 * (corr[at - 1] - corr[at + 1]) / den if den < 0 else 0.0
        # data at believed chainage c show what the prediction shows at c + shift: the true chainage is c + shift
        centres.append(grid[a:b].mean())
        shifts.append((at - lags + frac) * dx)
        weights.append(max(best, 0.0))
    if len(centres) < 2:
        return scale, offset + (shifts[0] if shifts else 0.0), len(centres)
    cx, sx, wx = (np.asarray(v) for v in (centres, shifts, weights))
    use = wx > 0.3
    for _ in range(2):  # a straight line through the shifts, windows far off it left out
        if use.sum() < 2:
            break
        slope, icpt = np.polyfit(cx[use], sx[use], 1, w=wx[use])
        off = np.abs(sx - (icpt + slope * cx))
        use = (wx > 0.3) & (off < max(0.3, 3 * float(np.median(off[use]))))
    if use.sum() < 2:
        return scale, offset, int(use.sum())
    slope, icpt = np.polyfit(cx[use], sx[use], 1, w=wx[use])
    # chainage_new = c + icpt + slope c, c = offset + scale p
    return scale * (1 + slope), offset * (1 + slope) + icpt, int(use.sum())


class SleeperLine(NamedTuple):
    """The sleeper-passing line of :func:`sleeper_line_scale`."""

    scale: float  #: the odometer scale it reads (chainage per recorded metre), NaN when no line stands out
    prominence: float  #: the line's power over the median of the spectrum searched
    wavelength: float  #: the line's period in recorded metres


def sleeper_line_scale(recording: xr.Dataset, track: TrackParams | None = None, channel: str = "bogie_acceleration",
                       search: float = SLEEPER_SEARCH) -> SleeperLine:
    """The odometer's scale from the sleeper-passing line, without a reference.

    The wheels pass a sleeper every ``track.Ls`` m of true distance, so a channel over the
    recording's (uniform) positions holds a line at ``Ls / scale`` recorded metres, whatever
    the speed: strongest in an axle box's channel (measured on 150 m of FRA class 5 at 130
    km/h with 3 % noise: 3000 times the spectrum's median, the scale read to 0.003 %), weak
    in the bounce (8 times there; 18 times on 2 km, the scale to 0.02 %). The line is the
    peak of the channel's periodogram over its positions (Hann window, zero-padded
    eightfold, the peak interpolated by a parabola in its logarithm) within ``search``
    (relative) of ``1 / Ls``; a line whose power is under :data:`SLEEPER_PROMINENCE` times
    the median there is reported as none (scale NaN).
    """
    track = track or TrackParams()
    if channel not in recording or recording[channel].dims != ("scan",):
        raise ValueError(f"the recording holds no channel {channel!r} over its scans")
    x = recording["x"].values.astype(float)
    a = recording[channel].values.astype(float)
    dx = float(np.median(np.diff(x)))
    n = a.size
    pad = 8 * n
    power = np.abs(np.fft.rfft((a - a.mean()) * np.hanning(n), pad)) ** 2
    f = np.fft.rfftfreq(pad, dx)
    inside = np.flatnonzero(np.abs(f * track.Ls - 1.0) <= search)
    if inside.size < 5:
        return SleeperLine(math.nan, math.nan, math.nan)
    k = int(inside[np.argmax(power[inside])])
    prominence = float(power[k] / np.median(power[inside]))
    peak = f[k]
    if 0 < k < f.size - 1 and np.all(power[k - 1:k + 2] > 0):
        lo, mid, hi = np.log(power[k - 1:k + 2])
        den = lo - 2 * mid + hi
        if den < 0:
            peak += 0.5 * (lo - hi) / den * (f[1] - f[0])
    if prominence < SLEEPER_PROMINENCE:
        return SleeperLine(math.nan, prominence, 1.0 / peak)
    return SleeperLine(float(peak * track.Ls), prominence, float(1.0 / peak))


def _sleeper_channel(channels) -> str:
    """The channel whose sleeper-passing line is clearest: an axle box's (a wheel on the rail), else the bounce."""
    boxes = [c for c in channels if c.startswith("axle_box_acceleration")]
    return boxes[0] if boxes else ("bogie_acceleration" if "bogie_acceleration" in channels else channels[0])


def calibrate(recording: xr.Dataset, reference, vehicle: VehicleParams | None = None,
              track: TrackParams | None = None, properties=None, *, channels=None,
              contact: ContactParams | None = None, sim: SimulationParams | None = None,
              gain_std: float = GAIN_STD, bias_std: float = BIAS_STD, odometer_scale: float = 1.0,
              odometer_offset: float = 0.0, scale_std: float = SCALE_STD, offset_std: float = OFFSET_STD,
              property_std: float = PROPERTY_STD, max_iterations: int = MAX_ITERATIONS, align: bool = True,
              reference_name: str | None = None) -> Calibration:
    """Calibrate a recording's sensors, odometer and model on a reference section of known geometry.

    Parameters
    ----------
    recording : xarray.Dataset
        A recording (:func:`railmc.read_recording`) covering the reference (at least
        partly: the rows fitted are those whose wheels all stand on it). Its logger, when it
        states one, is modelled (its anti-alias filter; not the drift high-pass).
    reference : str, Path, (x, elevation) arrays, DataArray over ``x`` or table
        The longitudinal level (m) over the reference's own chainage x (m): a CSV file of
        columns ``x`` and ``elevation`` (:func:`railmc.read_reference`; ``# units:`` allows km and mm).
    vehicle, track : parameter sets, optional
        The believed model (default railmc's); the priors' means of the properties.
    properties : list of str, optional
        The properties estimated; default: chosen among :data:`CANDIDATE_PROPERTIES` by
        sensitivity (those whose prior std moves the fit's chi-square by at least
        :data:`SENSITIVITY_CHI2`, :data:`MAX_PROPERTIES` at most, the most sensitive first);
        ``[]`` for none. Properties laying out the record (:data:`GEOMETRY_PROPERTIES`) are refused.
    channels : list of str, optional
        The channels fitted, each with its gain and bias (default every channel the recording holds).
    contact, sim : optional
        The contact law and the model's time step (as :func:`railmc.infer` takes them).
    gain_std, bias_std, scale_std, offset_std, property_std : float
        The priors' stds: a gain (relative to 1), a bias (the channel's SI unit, about 0),
        the odometer's scale (relative to ``odometer_scale``) and offset (m, about
        ``odometer_offset``), a property (relative, on its logarithm).
    odometer_scale, odometer_offset : float
        The believed odometer: chainage = offset + scale x recorded position (default 1, 0:
        the recording's positions are the reference's chainage).
    max_iterations : int
        Gauss-Newton's cap (:data:`MAX_ITERATIONS`).
    align : bool
        Start the odometer from the cross-correlation of the bounce with the believed model's
        prediction (see the module); False starts it at its prior mean.
    reference_name : str, optional
        How the report names the reference (default its file, or its kind).

    Returns
    -------
    Calibration
    """
    if not isinstance(recording, xr.Dataset) or recording.attrs.get("start") != "unknown":
        raise TypeError("recording must be a recording (railmc.read_recording's Dataset)")
    x_ref, e_ref, where = _reference_arrays(reference)
    vehicle, track, contact, sim = resolve_params(vehicle or VehicleParams(), track or TrackParams(), contact, sim)
    held = recording_channels(recording)
    channels = list(held) if channels is None else ([channels] if isinstance(channels, str) else list(channels))
    missing = [c for c in channels if c not in held]
    if missing or not channels:
        raise ValueError(f"channels must name channels the recording holds ({held}), got {channels}")
    for name, value in (("gain_std", gain_std), ("bias_std", bias_std), ("scale_std", scale_std),
                        ("offset_std", offset_std), ("property_std", property_std)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    for name, value in (("odometer_scale", odometer_scale), ("odometer_offset", odometer_offset)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ValueError(f"{name} must be a finite number, got {value!r}")
    if odometer_scale <= 0:
        raise ValueError(f"odometer_scale must be > 0, got {odometer_scale!r}")
    if isinstance(max_iterations, bool) or not isinstance(max_iterations, int) or max_iterations < 1:
        raise ValueError(f"max_iterations must be an integer >= 1, got {max_iterations!r}")
    choose = properties is None
    names = CANDIDATE_PROPERTIES if choose else check_properties(properties)
    geometry = [n for n in names if n in GEOMETRY_PROPERTIES]
    if geometry:
        raise ValueError(f"properties {geometry} lay out the record (the wheels' spacing, the car's length, the "
                         f"sleepers'): calibrate others; allowed: "
                         f"{sorted(n for n in PROPERTY_OWNER if n not in GEOMETRY_PROPERTIES)}")
    sets = {"vehicle": vehicle, "track": track}
    believed = np.array([float(getattr(sets[PROPERTY_OWNER[n]], n)) for n in names])
    fit = _Fit(recording, x_ref, e_ref, vehicle, track, contact, sim, channels, names, odometer_scale, odometer_offset)
    nc = len(channels)
    prior_theta = np.r_[np.log(believed), odometer_scale, odometer_offset]
    prior_theta_std = np.r_[np.full(len(names), property_std), scale_std * odometer_scale, offset_std]
    theta = prior_theta.copy()

    pred, problem = fit.predict(theta)
    data = fit.data(problem)

    def rows_of(theta):
        k = len(fit.names)
        chain = theta[k + 1] + theta[k] * np.interp(fit.steps, fit.t, fit.p)
        first = x_ref[0] + vehicle.length + OPEN_START_RUN + CALIBRATION_SETTLING
        return (chain >= first) & (chain <= x_ref[-1] - END_MARGIN)

    if align:
        rows = rows_of(theta) & np.all(np.isfinite(pred), axis=0)
        k = len(names)
        theta[k], theta[k + 1], _ = _align(fit, theta, data, rows, scale_std, offset_std)
        pred, _ = fit.predict(theta)
    rows = rows_of(theta) & np.all(np.isfinite(pred), axis=0)
    if rows.sum() < 64:
        raise ValueError(f"too few data rows on the reference ({x_ref[0]:.6g}-{x_ref[-1]:.6g} m) once the car and "
                         f"its settling ({vehicle.length + OPEN_START_RUN + CALIBRATION_SETTLING:g} m) stand on it: "
                         "a longer reference or a recording that covers more of it")
    y = data[:, rows]
    gains = np.ones(nc)
    biases = np.zeros(nc)

    def solve_linear(P, w):
        out = np.array([_linear(y[c], P[c], w[c], 1.0, gain_std, 0.0, bias_std) for c in range(nc)])
        return out[:, 0], out[:, 1]

    def cost(theta, gains, biases, P, w):
        r = y - gains[:, None] * P - biases[:, None]
        c = float(np.sum(w[:, None] * r * r)) + float(np.sum(((theta - prior_theta) / prior_theta_std) ** 2))
        return c + float(np.sum(((gains - 1) / gain_std) ** 2) + np.sum((biases / bias_std) ** 2))

    P = pred[:, rows]
    sigma = np.array([max(float(np.std(y[c] - P[c])), 1e-12) for c in range(nc)])
    w = 1.0 / sigma**2
    gains, biases = solve_linear(P, w)
    converged, iterations = False, 0
    H = None
    active = np.ones(theta.size, dtype=bool)
    for iterations in range(1, max_iterations + 1):
        r = y - gains[:, None] * P - biases[:, None]
        sigma = np.sqrt(np.mean(r * r, axis=1))
        w = 1.0 / np.maximum(sigma, 1e-12) ** 2
        k = len(names)
        # the Jacobian of the model g P + b in theta (columns), gains and biases
        J = np.zeros((nc, y.shape[1], theta.size + 2 * nc))
        _, _, dP = fit.predict(theta, slope=True)
        J[:, :, k + 1] = gains[:, None] * dP[:, rows]
        for j in range(k + 1):
            if not active[j]:
                continue
            h = LOG_STEP if j < k else SCALE_STEP * theta[k]
            moved = theta.copy()
            moved[j] += h
            Pj, _ = fit.predict(moved)
            J[:, :, j] = gains[:, None] * (Pj[:, rows] - P) / h
        for c in range(nc):
            J[c, :, theta.size + c] = P[c]
            J[c, :, theta.size + nc + c] = 1.0
        if iterations == 1 and choose:  # the properties the channels are sensitive to
            info = np.array([float(np.sum(w[:, None] * J[:, :, j] ** 2)) * prior_theta_std[j] ** 2 for j in range(k)])
            order = [j for j in np.argsort(-info) if info[j] >= SENSITIVITY_CHI2][:MAX_PROPERTIES]
            active[:k] = False
            active[order] = True
        cols = np.r_[np.flatnonzero(active), theta.size + np.arange(2 * nc)]
        Jw = (J[:, :, cols] * np.sqrt(w)[:, None, None]).reshape(-1, cols.size)
        prior_std = np.r_[prior_theta_std, np.full(nc, gain_std), np.full(nc, bias_std)][cols]
        q = np.r_[theta, gains, biases][cols]
        q0 = np.r_[prior_theta, np.ones(nc), np.zeros(nc)][cols]
        H = Jw.T @ Jw + np.diag(1.0 / prior_std**2)
        grad = Jw.T @ (r * np.sqrt(w)[:, None]).ravel() - (q - q0) / prior_std**2
        step = np.linalg.solve(H, grad)
        before = cost(theta, gains, biases, P, w)
        accepted = False
        for _ in range(4):
            full = np.r_[theta, gains, biases]
            full[cols] = q + step
            t_new, g_new, b_new = full[:theta.size], full[theta.size:theta.size + nc], full[theta.size + nc:]
            pred_new, _ = fit.predict(t_new)
            P_new = pred_new[:, rows]
            if np.all(np.isfinite(P_new)):
                g_new, b_new = solve_linear(P_new, w)
                if cost(t_new, g_new, b_new, P_new, w) <= before:
                    accepted = True
                    break
            step = 0.5 * step
        if not accepted:
            converged = True  # no step lowers the cost: at the minimum to the Jacobian's accuracy
            break
        theta, gains, biases, P = t_new, g_new, b_new, P_new
        if np.max(np.abs(step) / prior_std) < STEP_TOLERANCE:
            converged = True
            break
    assert H is not None
    r = y - gains[:, None] * P - biases[:, None]
    # the Hessian with each channel's rows weighed by its residual's correlation (white: 1)
    inflation = np.array([correlation_length(r[c]) for c in range(nc)])
    Jc = J[:, :, cols] * np.sqrt(w / inflation)[:, None, None]
    Jc = Jc.reshape(-1, cols.size)
    cov = np.linalg.inv(Jc.T @ Jc + np.diag(1.0 / prior_std**2))
    std_full = np.full(theta.size + 2 * nc, np.nan)
    std_full[cols] = np.sqrt(np.diag(cov))
    k = len(names)
    chosen = [j for j in range(k) if active[j]]
    values = np.exp(theta[:k])
    est_vehicle, est_track = with_properties(vehicle, track, [names[j] for j in chosen], values[chosen])
    priors: dict = {}
    for c in channels:
        priors[f"gain.{c}"] = (1.0, float(gain_std))
        priors[f"bias.{c}"] = (0.0, float(bias_std))
    priors["odometer_scale"] = (float(odometer_scale), float(scale_std * odometer_scale))
    priors["odometer_offset"] = (float(odometer_offset), float(offset_std))
    for j in chosen:
        priors[names[j]] = (float(believed[j]), float(property_std))
    chain = theta[k + 1] + theta[k] * np.interp(fit.steps[rows], fit.t, fit.p)
    return Calibration(
        vehicle=est_vehicle, track=est_track, channels=tuple(channels),
        gain={c: float(gains[i]) for i, c in enumerate(channels)},
        bias={c: float(biases[i]) for i, c in enumerate(channels)},
        odometer_scale=float(theta[k]), odometer_offset=float(theta[k + 1]),
        gain_std={c: float(std_full[theta.size + i]) for i, c in enumerate(channels)},
        bias_std={c: float(std_full[theta.size + nc + i]) for i, c in enumerate(channels)},
        odometer_scale_std=float(std_full[k]), odometer_offset_std=float(std_full[k + 1]),
        # a property's std: its logarithm's, as a std of the value (delta method)
        properties={names[j]: float(values[j]) for j in chosen},
        property_std={names[j]: float(values[j] * std_full[j]) for j in chosen},
        priors=priors,
        residual_rms={c: float(np.sqrt(np.mean(r[i] ** 2))) for i, c in enumerate(channels)},
        residual_fraction={c: float(np.sqrt(np.mean(r[i] ** 2)) / np.std(y[i])) for i, c in enumerate(channels)},
        residual_correlation={c: float(inflation[i]) for i, c in enumerate(channels)},
        fitted_length=float(chain[-1] - chain[0]), iterations=iterations, converged=converged,
        reference=reference_name or where, reference_extent=(float(x_ref[0]), float(x_ref[-1])),
        sleeper_scale=sleeper_line_scale(recording, track, _sleeper_channel(held)).scale)
