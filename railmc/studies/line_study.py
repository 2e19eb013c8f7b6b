"""Line studies: a simulated line surveyed as a recording, scored against its truth.

A line study file (``kind = "line"``, see ``studies/line.toml``) describes a line: an FRA
profile with isolated defects added, a speed that varies along it, the sensor's noise,
and how the survey cuts it into segments. :func:`run_line_study` simulates the car over
it, writes the leading bogie's signal as a recording file (what a logger gives; with
``[survey] channels``, those channels too, each segment stacking them), reads
it back with :func:`railmc.read_recording` and infers the line on Dask
(:func:`railmc.studies.line.infer_line`), keeping the truth in the line store so that
``railmc report`` scores the survey against it (hits and false alarms per limit class,
the defects found).
"""
from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any, Literal

import numpy as np
import xarray as xr
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from ..errors import StudyError
from ..inference.recording_problem import REST_SETTLING_LENGTH, SETTLING_LENGTH
from ..io import read_utf8
from ..params import LoggerParams, OdometerParams, SensorParams, TrackParams, VehicleParams
from .spec import overrides_of

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["DEFECT_KINDS", "DefectSpec", "LineTruthSpec", "LineStudy", "is_line_study", "load_line_study",
           "line_study_from_dict", "validation_message", "read_study_toml", "line_profile_with_defects", "recorded_by",
           "run_line_study"]

#: Isolated defects a line study may add: a dip, a hump (raised cosines over their length), a rail-joint dip.
DEFECT_KINDS = ("dip", "hump", "joint")


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class DefectSpec(_Strict):
    """An isolated defect: a raised-cosine dip or hump of ``depth_mm`` over ``length`` m from ``start``."""

    kind: Literal["dip", "hump", "joint"] = Field(description="dip, hump or joint (a short dip at a rail joint)")
    start: float = Field(ge=0, description="where the defect starts (m along the line)")
    length: float = Field(gt=0, le=50, description="its length (m)")
    depth_mm: float = Field(gt=0, le=50, description="its depth (dip, joint) or height (hump), mm")

    @property
    def amplitude(self) -> float:
        """Signed amplitude (m): negative for a dip."""
        return (self.depth_mm if self.kind == "hump" else -self.depth_mm) * 1e-3


class LineSpec(_Strict):
    length: float = Field(gt=0, le=100_000, description="line length (m)")
    track_class: int = Field(4, ge=1, le=6, description="FRA track class of the line's profile")
    seed: int = Field(1, ge=0, description="seed of the random profile")
    speed_kmh: list[float] = Field(description="speeds (km/h) at knots spread evenly along the line, linear between")
    noise: float = Field(0.03, ge=0, lt=1, description="sensor noise (fraction of the signal's std)")
    defects: list[DefectSpec] = Field(default_factory=list, description="isolated defects added to the profile")

    @field_validator("speed_kmh")
    @classmethod
    def _speeds(cls, v):
        if not v or any(not (math.isfinite(s) and 0 < s <= 500) for s in v):
            raise ValueError(f"speed_kmh must be speeds in (0, 500] km/h, got {v}")
        return v

    @model_validator(mode="after")
    def _defects_inside(self):
        for k, d in enumerate(self.defects):
            if d.start + d.length > self.length:
                raise ValueError(f"defects[{k}] runs past the line's end ({d.start + d.length:g} > {self.length:g} m)")
        return self


class SurveySpec(_Strict):
    segment_length: float = Field(600.0, gt=0, description="segment length (m)")
    settling: float | None = Field(None, ge=0, description="each segment's first metres, not inferred (default the "
                                   f"start's: {SETTLING_LENGTH:g} m open, {REST_SETTLING_LENGTH:g} m at rest)")
    overlap: float | None = Field(None, ge=0, description="overlap of segments (m), default 2 x settling")
    start: Literal["open", "rest"] = Field("open", description="what each segment's inference takes at its start: "
                                           "the track behind it unknown (open) or at rest on level track (rest)")
    channels: list[str] | None = Field(None, description="the channels the logger records and each segment stacks "
                                       "(railmc.model.vehicle.CHANNELS; default the leading bogie's bounce alone)")
    logger: dict[str, Any] | None = Field(None, description="the logger the recording states, which the survey's "
                                          "model then passes its channels through (railmc.LoggerParams fields; "
                                          "default none stated: the channels inferred as they are)")

    reference_length: float | None = Field(None, gt=0, description="calibrate the recording (railmc.calibrate: "
                                           "gain, bias, odometer, sensitive properties) on the line's first metres, "
                                           "their true geometry the reference (default none: the survey as read)")

    _logger = field_validator("logger")(lambda cls, v: v if v is None else overrides_of(LoggerParams)(v))

    @field_validator("channels")
    @classmethod
    def _channels(cls, v):
        from .methods import check_channels

        return check_channels(v)

    @model_validator(mode="before")
    @classmethod
    def _settling_of_the_start(cls, data):
        """No settling given: the start's own, as railmc.LineSettings and railmc.infer take it (a start not known is
        left for its own field's message)."""
        from ..inference.recording_problem import STARTS, settling_length

        if isinstance(data, dict) and data.get("settling") is None and data.get("start", "open") in STARTS:
            data = {**data, "settling": settling_length(data.get("start", "open"))}
        return data


class LineTruthSpec(_Strict):
    """The ``[truth]`` tables of a line study: what the measured train does that the survey does not believe.

    ``[truth.vehicle]`` and ``[truth.track]`` override the simulated car's and track's properties
    (the survey believes railmc's defaults); ``[truth.sensor]`` (:class:`railmc.SensorParams`),
    ``[truth.logger]`` (:class:`railmc.LoggerParams`) and ``[truth.odometer]``
    (:class:`railmc.OdometerParams`) make the recording as a real sensor, logger and odometer
    would, in that order (the odometer on the speed). Empty tables: the ideal recording.
    """

    vehicle: dict[str, Any] = Field(default_factory=dict)
    track: dict[str, Any] = Field(default_factory=dict)
    sensor: dict[str, Any] = Field(default_factory=dict)
    logger: dict[str, Any] = Field(default_factory=dict)
    odometer: dict[str, Any] = Field(default_factory=dict)

    _vehicle = field_validator("vehicle")(lambda cls, v: overrides_of(VehicleParams)(v))
    _track = field_validator("track")(lambda cls, v: overrides_of(TrackParams)(v))
    _sensor = field_validator("sensor")(lambda cls, v: overrides_of(SensorParams)(v))
    _logger = field_validator("logger")(lambda cls, v: overrides_of(LoggerParams)(v))
    _odometer = field_validator("odometer")(lambda cls, v: overrides_of(OdometerParams)(v))

    @property
    def differs(self) -> bool:
        """Whether any table is given (the recording is not the ideal one)."""
        return any((self.vehicle, self.track, self.sensor, self.logger, self.odometer))


class LineStudy(_Strict):
    """A line study file (see the module's documentation)."""

    kind: Literal["line"]
    name: str = Field(min_length=1, description="the study's name")
    seed: int = Field(0, ge=0, description="root seed of the noise and the posterior samples")
    output: str = Field(description="the line store (.zarr)")
    recording: str = Field(description="the recording file written and read back (.csv, .parquet or .nc)")
    line: LineSpec
    survey: SurveySpec = Field(default_factory=SurveySpec)
    truth: LineTruthSpec = Field(default_factory=LineTruthSpec)

    @field_validator("output")
    @classmethod
    def _zarr(cls, v):
        if not v.endswith(".zarr"):
            raise ValueError(f"output must be a .zarr store, got {v!r}")
        return v

    @field_validator("recording")
    @classmethod
    def _recording(cls, v):
        if Path(v).suffix.lower() not in (".csv", ".parquet", ".nc"):
            raise ValueError(f"recording must end in .csv, .parquet or .nc, got {v!r}")
        return v


def validation_message(exc: ValidationError, source: str, kind: str = "line study") -> str:
    """A study file's validation errors as railmc words them: ``<source>: invalid <kind>`` then one line per field
    (``loc: message``; an unknown key as such). Shared by the line and the realism study files."""
    lines = [f"{source}: invalid {kind}"]
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"]) or "(top level)"
        msg = err["msg"].removeprefix("Value error, ")
        if err["type"] == "extra_forbidden":
            msg = "unknown key"
        lines.append(f"  {loc}: {msg}")
    return "\n".join(lines)


def line_study_from_dict(data: dict, source: str = "line study") -> LineStudy:
    try:
        return LineStudy.model_validate(data)
    except ValidationError as exc:
        raise StudyError(validation_message(exc, source)) from None


def read_study_toml(path) -> dict:
    """A study file's TOML as a dict: a missing file or bad TOML refused as a :class:`railmc.StudyError` naming it."""
    path = Path(path)
    if not path.is_file():
        raise StudyError(f"no such study file: {str(path)!r}")
    try:
        return tomllib.loads(read_utf8(path, StudyError))
    except tomllib.TOMLDecodeError as exc:
        raise StudyError(f"{path}: not valid TOML: {exc}") from None


def is_line_study(path) -> bool:
    """Whether a study file is a line study (``kind = "line"``)."""
    try:
        return read_study_toml(path).get("kind") == "line"
    except StudyError:
        return False


def load_line_study(path) -> LineStudy:
    return line_study_from_dict(read_study_toml(path), str(path))


def line_profile_with_defects(spec: LineSpec) -> tuple[xr.DataArray, list[dict]]:
    """The line's actual profile: an FRA profile with the defects added; and the defects as the survey reads them."""
    from ..model.irregularity import fra_profile

    profile = fra_profile(spec.length, track_class=spec.track_class, seed=spec.seed)
    x = profile["x"].values
    values = profile.values.copy()
    defects = []
    for d in spec.defects:
        inside = (x >= d.start) & (x <= d.start + d.length)
        values[inside] += d.amplitude * 0.5 * (1.0 - np.cos(2.0 * np.pi * (x[inside] - d.start) / d.length))
        defects.append({"kind": d.kind, "start": d.start, "length": d.length, "amplitude": d.amplitude})
    return profile.copy(data=values), defects


#: The spacing (m) of the reference a calibrated line study gives railmc.calibrate: its true profile's samples.
REFERENCE_SPACING = 0.05
#: Offsets of the line study's seed for the draws of the truth's sensor and odometer (beside the noise's, the seed).
SENSOR_SEED_OFFSET, ODOMETER_SEED_OFFSET = 101, 202


def recorded_by(measured: xr.Dataset, truth: LineTruthSpec, *, seed: int) -> tuple[xr.Dataset, OdometerParams | None]:
    """A measurement as the truth's sensor, logger and odometer record it, in that order; and the odometer.

    The logger's filter is applied (:func:`railmc.log_channels`) but not stated: what the recording
    states is the survey's ``logger`` (:class:`SurveySpec`), as a user states it or not.
    """
    from ..recording import log_channels, odometer_speed, sense_channels

    if truth.sensor:
        measured = sense_channels(measured, SensorParams(**truth.sensor), seed=seed + SENSOR_SEED_OFFSET)
    if truth.logger:
        measured = log_channels(measured, LoggerParams(**truth.logger))
        measured.attrs.pop("logger")
    odometer = OdometerParams(**truth.odometer) if truth.odometer else None
    if odometer is not None:
        measured = odometer_speed(measured, odometer, seed=seed + ODOMETER_SEED_OFFSET)
    return measured, odometer


def run_line_study(study: LineStudy, *, client=None, scheduler=None, workers=None, resume: bool = False,
                   overwrite: bool = False, progress=None, on_start=None, connect_timeout: float = 10.0):
    """Simulate the line, write and read back its recording, infer it on Dask; returns the :class:`LineRun`.

    The measured train is the ``[truth]``'s (:func:`recorded_by`); the survey believes railmc's
    defaults. ``client`` (a :class:`distributed.Client`), ``scheduler`` or ``workers``: the cluster,
    as for :func:`railmc.studies.line.infer_line`. With an odometer the store's positions are
    the odometer's (``(chainage - offset) / scale``) while the defects keep their chainage, so
    that the survey's defect table counts the odometer's error of place; the actual profile is
    the one under the wheel at each sample's time.
    """
    from ..inference.measurement import add_noise
    from ..params import SimulationParams, SpeedProfile
    from ..recording import odometer_positions, read_recording, write_recording
    from ..simulation import simulate
    from .line import LineSettings, check_line_target, infer_line

    out = Path(study.output)
    check_line_target(out, resume, overwrite)
    recording_path = Path(study.recording)
    if not resume and recording_path.exists() and not overwrite:
        raise StudyError(f"{recording_path} exists: replace it with --overwrite (or continue the line with --resume)")
    spec = study.line
    profile, defects = line_profile_with_defects(spec)
    knots = np.linspace(0.0, spec.length, len(spec.speed_kmh))
    speed = (SpeedProfile.from_kmh("position", knots, spec.speed_kmh) if len(spec.speed_kmh) > 1
             else spec.speed_kmh[0] / 3.6)
    t = study.truth
    sim = simulate(profile, vehicle=VehicleParams(**t.vehicle), track=TrackParams(**t.track),
                   sim=SimulationParams(speed=speed))
    measured = add_noise(sim, noise=spec.noise, seed=study.seed) if spec.noise > 0 else sim
    measured, odometer = recorded_by(measured, t, seed=study.seed)
    recording_path.parent.mkdir(parents=True, exist_ok=True)
    s = study.survey
    if not resume:  # the logger records the channels the survey stacks (the bounce in the acceleration column)
        others = None if s.channels is None else [c for c in s.channels if c != "bogie_acceleration"]
        write_recording(measured, recording_path, overwrite=overwrite, channels=others,
                        logger=None if s.logger is None else LoggerParams(**s.logger))
    # the recording's x starts at its first sample, the simulation's first scan: 0 on the line's chainage, or the
    # odometer's own position there
    recording = read_recording(recording_path, start_chainage=None if odometer is None
                               else float(odometer_positions(0.0, odometer)))
    vehicle, track = VehicleParams(), TrackParams()  # what the survey believes: railmc's, or the calibration's
    if s.reference_length is not None:  # calibrated on the line's first metres, their geometry known
        from ..inference.calibration import calibrate

        x0 = float(sim["x"].values[0])
        x_ref = np.arange(0.0, s.reference_length + 1e-9, REFERENCE_SPACING)
        reference = (x_ref, np.interp(x_ref + x0, sim["x"].values, sim["profile"].values))
        calibration = calibrate(recording, reference, reference_name=f"the line's first {s.reference_length:g} m")
        recording = calibration.apply(recording)
        vehicle, track = calibration.vehicle, calibration.track
    if odometer is None and s.reference_length is None:
        truth = np.interp(recording["x"].values + float(sim["x"].values[0]), sim["x"].values, sim["profile"].values)
    else:  # under the wheel at each sample's time: the positions are the odometer's (or the calibration's)
        at = np.interp(recording["time"].values, sim["time"].values, sim["x"].values)
        truth = np.interp(at, sim["x"].values, sim["profile"].values)
    frame = [dict(d, start=d["start"] - float(sim["x"].values[0])) for d in defects]
    settings = LineSettings(segment_length=s.segment_length, settling=s.settling, overlap=s.overlap, seed=study.seed,
                            start=s.start, channels=None if s.channels is None else tuple(s.channels),
                            vehicle=vehicle, track=track)
    out.parent.mkdir(parents=True, exist_ok=True)
    return infer_line(recording, out, settings=settings, client=client, scheduler=scheduler, workers=workers,
                      resume=resume, overwrite=overwrite, progress=progress, on_start=on_start,
                      connect_timeout=connect_timeout, truth=truth, defects=frame)
