"""The methods a study runs on each of its cases: names of :func:`railmc.infer`'s methods, or labelled variants.

A study's ``method`` is one entry or a list. An entry is a method's name (``"ce"``,
``"least_squares"``, ``"double_integration"``) with the study's own settings, or the label of
a ``[methods.<label>]`` table: a method and its options, e.g.::

    method = ["ce", "ls_all", "double_integration"]

    [methods.ls_all]
    method = "least_squares"
    channels = ["bogie_acceleration", "body_acceleration"]

Every method of a case sees the same truth, noise and drawn properties. The first entry is
the study's primary method: the one the paper's figures of the report show. A least-squares
variant may ``estimate`` some of the study's properties with the profile, its prior's
relative std the case's uncertainty level (nothing is estimated at 0 %).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from ..inference.estimate import LS_CHANNEL, check_method_options
from ..inference.uncertainty import check_properties
from ..model.vehicle import CHANNELS
from ..params import ENDS, EVALUATORS, LS_SOLVERS, METHODS, REGULARISATIONS, CEParams, LSParams

__all__ = ["MethodSpec", "MethodVariant", "check_channels", "resolve_variants"]

_LABEL = r"^[A-Za-z][A-Za-z0-9_]*$"


def check_channels(v):
    """Channel names of :data:`railmc.model.vehicle.CHANNELS`, at least one, none twice."""
    if v is None:
        return v
    if not v:
        raise ValueError(f"channels must name at least one of {list(CHANNELS)}")
    unknown = [c for c in v if c not in CHANNELS]
    if unknown:
        raise ValueError(f"unknown channel(s) {unknown}; the channels are {list(CHANNELS)}")
    if len(set(v)) != len(v):
        raise ValueError(f"channels repeat: {v}")
    return list(v)


class MethodSpec(BaseModel):
    """A ``[methods.<label>]`` table: one method of :func:`railmc.infer` and its options."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    method: Literal[METHODS]
    # least squares
    channels: list[str] | None = Field(None, description="channels stacked (default the study's channels)")
    ends: Literal[ENDS] | None = None
    regularisation: Literal[REGULARISATIONS] | float | None = None
    noise_level: float | None = Field(None, gt=0, lt=1)
    solver: Literal[LS_SOLVERS] | None = None
    ls: dict[str, Any] = Field(default_factory=dict)
    estimate: list[str] | None = Field(None, description="properties estimated with the profile, their prior at "
                                                         "the case's uncertainty level")
    # ce
    ce: dict[str, Any] = Field(default_factory=dict)
    evaluator: Literal[EVALUATORS] | None = None
    # double integration
    band: tuple[float, float] | None = None

    _channels = field_validator("channels")(lambda cls, v: check_channels(v))

    @field_validator("regularisation")
    @classmethod
    def _positive(cls, v):
        if isinstance(v, float) and not v > 0:
            raise ValueError(f"regularisation must be one of {REGULARISATIONS} or a number > 0, got {v}")
        return v

    @field_validator("estimate")
    @classmethod
    def _estimate(cls, v):
        return None if v is None else list(check_properties(v))

    @field_validator("ls")
    @classmethod
    def _ls(cls, v):
        return _fields_of(LSParams, v)

    @field_validator("ce")
    @classmethod
    def _ce(cls, v):
        return _fields_of(CEParams, v)

    @field_validator("band")
    @classmethod
    def _band(cls, v):
        if v is not None and not (0 < v[0] < v[1]):
            raise ValueError(f"band must be two wavelengths 0 < min < max (m), got {list(v)}")
        return v

    @model_validator(mode="after")
    def _options_of_the_method(self):
        self.options()
        return self

    def options(self) -> dict[str, Any]:
        """The options given, by :func:`railmc.infer`'s names (``ls`` and ``ce`` as override tables)."""
        out = self.model_dump(exclude={"method"}, exclude_none=True)
        for table in ("ls", "ce"):
            if not out.get(table):
                out.pop(table, None)
        try:
            check_method_options(self.method, {k: v for k, v in out.items() if k not in ("ls", "ce", "estimate")}
                                 | {k: True for k in ("ls", "ce", "estimate") if k in out})
        except ValueError as exc:
            raise ValueError(str(exc).replace("an option of", "a key for")) from None
        return out


def _fields_of(cls, value: dict[str, Any]) -> dict[str, Any]:
    unknown = sorted(set(value) - set(cls.field_names()))
    if unknown:
        raise ValueError(f"unknown field(s) {unknown}; allowed: {list(cls.field_names())}")
    try:
        cls(**value)
    except (TypeError, ValueError) as exc:
        raise ValueError(str(exc)) from None
    return value


@dataclass(frozen=True)
class MethodVariant:
    """One method of a study as it runs: its label, the method, and :func:`railmc.infer`'s keyword arguments."""

    label: str
    method: str
    options: dict = field(default_factory=dict)

    def describe(self) -> dict[str, Any]:
        """The variant as plain data (what the results depend on)."""
        out = {"method": self.method}
        for key, value in self.options.items():
            out[key] = value.to_dict() if hasattr(value, "to_dict") else value
        return out


def resolve_variants(entries, tables: dict[str, MethodSpec], *, ce: dict, evaluator: str, ls: dict,
                     channels) -> list[MethodVariant]:
    """The variants of a study's ``method`` entries, each with every option filled in.

    A method's name runs with the study's own settings (``ce``, ``evaluator``, ``ls``,
    ``channels``); a label runs its table's, over the study's.
    """
    entries = [entries] if isinstance(entries, str) else list(entries)
    if not entries:
        raise ValueError("method must name at least one method")
    if len(set(entries)) != len(entries):
        raise ValueError(f"method lists an entry twice: {entries}")
    unused = sorted(set(tables) - set(entries))
    if unused:
        raise ValueError(f"[methods.<label>] table(s) {unused} are not run: add them to method (now {entries})")
    out = []
    for label in entries:
        if label in tables:
            spec = tables[label]
        elif label in METHODS:
            spec = MethodSpec(method=label)
        else:
            raise ValueError(f"method entry {label!r} is neither a method {list(METHODS)} nor a [methods.<label>] "
                             f"table {sorted(tables)}")
        given = spec.options()
        options: dict[str, Any] = {}
        if spec.method == "ce":
            options["ce"] = CEParams(**{**ce, **given.get("ce", {})})
            options["evaluator"] = given.get("evaluator", evaluator)
        elif spec.method == "least_squares":
            options["ls"] = LSParams(**{**ls, **given.get("ls", {})})
            options["channels"] = list(given.get("channels") or channels or [LS_CHANNEL])
            for key in ("ends", "regularisation", "noise_level", "solver", "estimate"):
                if key in given:
                    options[key] = given[key]
        else:
            if "band" in given:
                options["band"] = tuple(given["band"])
        out.append(MethodVariant(label, spec.method, options))
    return out
