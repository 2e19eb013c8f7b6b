"""Realism studies: one line surveyed under each real condition alone and all together, as recorded and corrected.

A realism study file (``kind = "realism"``, see ``studies/realism.toml``) holds a line study's
``[line]``, ``[survey]`` and ``[truth]`` tables (:mod:`railmc.studies.line_study`) and a
``[conditions]`` table naming, for each condition, the truth tables it applies (``ideal = []``,
``sensor = ["sensor"]``, ``all = ["sensor", "logger", "odometer", "vehicle", "track"]``): each
condition is the line recorded with those tables alone, the others ideal. Each condition runs
under every ``treatments`` entry:

- ``"uncorrected"``: the recording states nothing; the survey infers the channels as they are;
- ``"corrected"``: the recording states its logger (the truth's ``[truth.logger]``, or no
  filter where the condition has none) with its drift treatment (a high-pass of data and
  model, :class:`railmc.LoggerParams`), so that the survey models the filter and takes out
  the bias and slow drift;
- ``"calibrated"``: corrected, and first calibrated (:func:`railmc.calibrate`: the sensor's
  gain and bias, the odometer's scale and offset, the sensitive properties) on the line's
  first ``reference_length`` metres, whose true geometry is the reference a track recording
  car would give; the survey then believes the calibrated vehicle and track.

Every run is scored from ``score_from`` (default the reference's end when a treatment is
calibrated, else the line's start): the rest of the line, where no run knew the geometry.

Each (condition, treatment) is a line study of its own, its store at
``<output>/<condition>/<treatment>/line.zarr`` (resumed as a line's), all on one cluster; the
scores of every run against its truth are then written as ``<output>/realism.csv`` and
``realism.md`` (:mod:`railmc.reporting.realism`).
"""
from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Literal, get_args

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from ..errors import StudyError
from .line_study import (
    LineSpec,
    LineStudy,
    LineTruthSpec,
    SurveySpec,
    read_study_toml,
    run_line_study,
    validation_message,
)

__all__ = ["TRUTH_TABLES", "TREATMENTS", "RealismStudy", "realism_study_from_dict", "load_realism_study",
           "is_realism_study", "realism_runs", "run_realism_study"]

#: The truth tables a condition may apply (:class:`railmc.studies.line_study.LineTruthSpec`).
TruthTable = Literal["vehicle", "track", "sensor", "logger", "odometer"]
TRUTH_TABLES: tuple[TruthTable, ...] = get_args(TruthTable)
#: How a condition's recording is surveyed (see the module), in the order the report lists them.
Treatment = Literal["uncorrected", "corrected", "calibrated"]
TREATMENTS: tuple[Treatment, ...] = get_args(Treatment)


class RealismStudy(BaseModel):
    """A realism study file (see the module's documentation)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    kind: Literal["realism"]
    name: str = Field(min_length=1, pattern=r"^[A-Za-z0-9_.-]+$", description="the study's name")
    seed: int = Field(0, ge=0, description="root seed of the noise, the sensor's and odometer's draws")
    output: str = Field(description="the directory of the runs' stores and the report")
    line: LineSpec
    survey: SurveySpec = Field(default_factory=SurveySpec)
    truth: LineTruthSpec
    conditions: dict[str, list[TruthTable]] = Field(min_length=1, description="condition name -> the truth tables "
                                                    "it applies (an empty list: the ideal recording)")
    treatments: list[Treatment] = Field(default_factory=lambda: list(TREATMENTS), min_length=1,
                                        description="how each condition's recording is surveyed")
    reference_length: float = Field(600.0, gt=0, description="the calibrated treatment's reference: the line's "
                                    "first metres, their geometry known (m)")
    score_from: float | None = Field(None, ge=0, description="where the scores start (m along the line; default "
                                     "reference_length with a calibrated treatment, else 0)")

    @property
    def scored_from(self) -> float:
        """Where every run's scores start (m)."""
        if self.score_from is not None:
            return self.score_from
        return self.reference_length if "calibrated" in self.treatments else 0.0

    @field_validator("conditions")
    @classmethod
    def _names(cls, v):
        for name in v:
            if not name or not all(c.isalnum() or c in "_-" for c in name):
                raise ValueError(f"a condition's name must be letters, digits, '_' or '-' (a directory), got {name!r}")
        return v

    @field_validator("treatments")
    @classmethod
    def _unique(cls, v):
        if len(set(v)) != len(v):
            raise ValueError(f"treatments must not repeat, got {v}")
        return v

    @model_validator(mode="after")
    def _tables_given(self):
        for name, tables in self.conditions.items():
            missing = [t for t in tables if not getattr(self.truth, t)]
            if missing:
                raise ValueError(f"conditions.{name} applies {missing}, which [truth] does not give: add "
                                 f"{', '.join(f'[truth.{t}]' for t in missing)}")
        if self.survey.logger is not None:
            raise ValueError("survey.logger: a realism study states the logger by its treatments, not in [survey]")
        if self.survey.reference_length is not None:
            raise ValueError("survey.reference_length: a realism study calibrates by its treatments (give "
                             "reference_length at the top level)")
        if "calibrated" in self.treatments and self.reference_length >= self.line.length:
            raise ValueError(f"reference_length {self.reference_length:g} m leaves nothing of the "
                             f"{self.line.length:g} m line to survey")
        return self


def realism_study_from_dict(data: dict, source: str = "realism study") -> RealismStudy:
    try:
        return RealismStudy.model_validate(data)
    except ValidationError as exc:
        raise StudyError(validation_message(exc, source, "realism study")) from None


def is_realism_study(path) -> bool:
    """Whether a study file is a realism study (``kind = "realism"``)."""
    try:
        return read_study_toml(path).get("kind") == "realism"
    except StudyError:
        return False


def load_realism_study(path) -> RealismStudy:
    return realism_study_from_dict(read_study_toml(path), str(path))


def _stated_logger(study: RealismStudy, tables, treatment: str) -> dict | None:
    if treatment == "uncorrected":
        return None
    return dict(study.truth.logger) if "logger" in tables else {"filter": "none"}


def realism_runs(study: RealismStudy) -> dict[tuple[str, str], LineStudy]:
    """The line study of each (condition, treatment), in the order they run."""
    out = Path(study.output)
    runs: dict[tuple[str, str], LineStudy] = {}
    for condition, tables in study.conditions.items():
        truth = LineTruthSpec(**{t: getattr(study.truth, t) for t in tables})
        for treatment in study.treatments:
            where = out / condition / treatment
            survey = study.survey.model_copy(update={
                "logger": _stated_logger(study, tables, treatment),
                "reference_length": study.reference_length if treatment == "calibrated" else None})
            runs[condition, treatment] = LineStudy(
                kind="line", name=f"{study.name}-{condition}-{treatment}", seed=study.seed,
                output=(where / "line.zarr").as_posix(), recording=(where / "recording.parquet").as_posix(),
                line=study.line, survey=survey, truth=truth)
    return runs


def run_realism_study(study: RealismStudy, *, scheduler=None, workers=None, resume: bool = False,
                      overwrite: bool = False, progress_for=None, connect_timeout: float = 10.0):
    """Run every (condition, treatment) of the study on one cluster, then write its report.

    Parameters
    ----------
    study : RealismStudy
    scheduler, workers, connect_timeout
        The cluster, as for :func:`railmc.run_study`.
    resume, overwrite
        As for a line study, for each run's store and recording (resumed, a run not yet
        stored starts, replacing a recording of its own left by a stopped run); the report's
        files are replaced only with ``overwrite`` or ``resume`` (a resumed study rewrites its
        report).
    progress_for : callable(condition, treatment, k, n), optional
        Called as run ``k`` of ``n`` starts: a context manager that gives the run's segment
        progress (:func:`railmc.studies.line.infer_line`'s ``progress``) and closes it after.

    Returns
    -------
    dict
        ``{(condition, treatment): LineRun}`` and the report's paths under ``"report"``.
    """
    from ..reporting.realism import check_report_target, write_realism_report
    from .cluster import client_for

    runs = realism_runs(study)
    out = Path(study.output)
    check_report_target(out, overwrite=overwrite or resume)
    results: dict = {}
    with client_for(scheduler=scheduler, workers=workers, connect_timeout=connect_timeout) as client:
        for k, ((condition, treatment), line_study) in enumerate(runs.items()):
            context = (contextlib.nullcontext() if progress_for is None
                       else progress_for(condition, treatment, k, len(runs)))
            # resumed: a run with a store continues it, one without starts (its recording, this study's, replaced)
            stored = Path(line_study.output).exists()
            with context as progress:
                results[condition, treatment] = run_line_study(
                    line_study, client=client, resume=resume and stored,
                    overwrite=overwrite or (resume and not stored), progress=progress)
    stores = {key: Path(s.output) for key, s in runs.items()}
    results["report"] = write_realism_report(study, stores, out, overwrite=overwrite or resume)
    return results
