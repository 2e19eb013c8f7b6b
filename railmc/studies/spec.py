"""Study files: what a Monte Carlo uncertainty study runs, validated with pydantic.

A study is a TOML file (see ``studies/``). Unknown keys, wrong types, out-of-range values
and unknown property names are refused with a message naming the field and what it allows.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
from pathlib import Path
from typing import Any, Literal, get_args, get_origin

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PrivateAttr,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from ..deprecation import renamed_keys
from ..errors import StudyError
from ..inference.uncertainty import (
    DEFAULT_PROPERTIES,
    PROPERTY_OWNER,
    DesignName,
    PropertyDistribution,
    apply_properties,
    check_properties,
    correlation_matrix,
    design_points,
    design_row,
    draw_properties,
    nominal_values,
    perturb,
)
from ..io import read_utf8
from ..params import (
    EVALUATORS,
    METHODS,
    CEParams,
    ContactParams,
    EvaluatorName,
    LSParams,
    SimulationParams,
    TrackParams,
    VehicleParams,
    check_fraction,
)
from ..seeding import PURPOSES, child_seed
from .factors import (
    FactorDim,
    cell_coordinates,
    cell_overrides,
    cell_seed_key,
    coordinate_value,
    factor_dims,
    parse_factors,
)
from .methods import MethodSpec, MethodVariant, check_channels, resolve_variants

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib



class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class ProfileSpec(_Strict):
    """The actual profile: a random FRA profile, or a user's own file."""

    track_class: int = Field(4, ge=1, le=6, description="FRA track class 1..6")
    length: float = Field(50.0, gt=0, le=10_000, description="profile length (m)")
    band: tuple[float, float] = Field((1.0, 50.0), description="wavelength band (m), min < max")
    seed: int = Field(1, ge=0, description="seed of the random profile")
    file: str | None = Field(None, description="a user's profile: .csv (x m, elevation m) or .nc/.zarr DataArray "
                                                "'profile'")
    vary: bool = Field(False, description="a new random profile for every case, seeded by the case (stored with it)")

    @field_validator("band")
    @classmethod
    def _band(cls, v):
        if not (0 < v[0] < v[1]):
            raise ValueError(f"band must be two wavelengths 0 < min < max (m), got {list(v)}")
        return v

    @model_validator(mode="after")
    def _vary_random(self):
        if self.vary and self.file is not None:
            raise ValueError("vary = true draws a random profile per case; it cannot vary a user's profile.file")
        return self


class LevelSpec(_Strict):
    uncertainty: float = Field(description="relative std of the drawn properties, 0 <= u < 1")
    tests: int = Field(ge=1, le=100_000, description="number of tests at this level")

    _uncertainty = field_validator("uncertainty")(
        lambda cls, v: check_fraction("uncertainty level", v, high_open=True))


def overrides_of(cls):
    """A pydantic check of a table of overrides against the fields of a parameter dataclass ``cls``.

    Shared by the study files and the line-study files (:mod:`railmc.studies.line_study`): unknown fields
    and values the dataclass refuses are refused with its message.
    """

    def check(value: dict[str, Any]) -> dict[str, Any]:
        allowed = cls.field_names()
        unknown = sorted(set(value) - set(allowed))
        if unknown:
            raise ValueError(f"unknown field(s) {unknown}; allowed: {list(allowed)}")
        try:
            cls(**value)
        except (TypeError, ValueError) as exc:
            raise ValueError(str(exc)) from None
        return value

    return check


def _zarr_path(v: str | None) -> str | None:
    if v is not None and not v.endswith(".zarr"):
        raise ValueError(f"output must be a .zarr store path, got {v!r}")
    return v


class SensitivitySpec(_Strict):
    """The ``[sensitivity]`` table: one-at-a-time steps and Sobol indices (railmc.sensitivity)."""

    step: float = Field(0.10, gt=0, lt=1, description="relative step of the one-at-a-time moves")
    properties: list[str] | Literal["all"] = Field("all", description="properties moved one at a time")
    uncertainty: float | None = Field(None, gt=0, lt=1, description="Sobol bounds: nominal +/- uncertainty "
                                      "(default the study's largest uncertainty level)")
    sobol_samples: int = Field(64, ge=4, le=65536, description="Saltelli base samples N (a power of 2)")
    sobol_ssd: bool = Field(False, description="also Sobol indices of the inference's SSD error (slow)")
    seed: int = Field(0, ge=0)
    chunk: int = Field(16, ge=1, le=10_000, description="simulations per Dask task")
    output: str | None = Field(None, description="store (.zarr); default <study output>_sensitivity.zarr")

    @model_validator(mode="before")
    @classmethod
    def _former_level(cls, data):
        return renamed_keys(data, {"level": "uncertainty"}, "[sensitivity]")

    @field_validator("sobol_samples")
    @classmethod
    def _power_of_two(cls, v):
        if v & (v - 1):
            raise ValueError(f"sobol_samples must be a power of 2, got {v}")
        return v

    @field_validator("properties")
    @classmethod
    def _known(cls, v):
        return v if v == "all" else list(check_properties(v))

    _output = field_validator("output")(lambda cls, v: _zarr_path(v))


def _simulation_overrides(v: dict[str, Any]) -> dict[str, Any]:
    if "speed" in v:
        raise ValueError("give the speed as the study's speed_kmh, not simulation.speed")
    return overrides_of(SimulationParams)(v)


class TruthSpec(_Strict):
    """The ``[truth]`` table: the model that makes the measurement, where it differs from the belief.

    Each sub-table overrides, on top of the study's own ``[vehicle]``, ``[track]``,
    ``[contact]`` and ``[simulation]``, what the measured system does differently (say
    ``[truth.simulation] substeps = 8`` and ``[truth.contact] law = "hertz"``); the
    inference keeps the study's model. The truth samples at the belief's speed and ``dt``.
    """

    vehicle: dict[str, Any] = Field(default_factory=dict)
    track: dict[str, Any] = Field(default_factory=dict)
    contact: dict[str, Any] = Field(default_factory=dict)
    simulation: dict[str, Any] = Field(default_factory=dict)

    _vehicle = field_validator("vehicle")(lambda cls, v: overrides_of(VehicleParams)(v))
    _track = field_validator("track")(lambda cls, v: overrides_of(TrackParams)(v))
    _contact = field_validator("contact")(lambda cls, v: overrides_of(ContactParams)(v))

    @field_validator("simulation")
    @classmethod
    def _simulation(cls, v):
        if "dt" in v:
            raise ValueError("the truth samples at the study's dt (the measurement's scan interval); "
                             "give substeps to integrate it more finely")
        return _simulation_overrides(v)


class Study(_Strict):
    """A Monte Carlo uncertainty study (the paper's: ``studies/paper.toml``).

    Each case (uncertainty level u, test j) draws the believed value of every property of
    ``properties`` (:meth:`case_properties`):

    - ``properties`` is a list of names, or a table of one ``[properties.<name>]`` table per
      drawn property, in the order written, each a :class:`~railmc.inference.uncertainty.PropertyDistribution`
      (``distribution``, ``std``, ``relative``, ``low``, ``high``); an empty table, or a name
      of the list, is the plain draw: N(p, (u p)^2) truncated to positive values.
    - At uncertainty level 0 every property keeps its nominal value p (the model as believed).
      At a level u > 0 a property without its own ``std`` has the level's relative std u p;
      one with its own ``std`` (or a uniform one with its own ``low`` and ``high``) is drawn
      alike at every level > 0.
    - ``correlation = [["kpw", "ks", 0.5], ...]`` correlates drawn properties through a
      Gaussian copula (:func:`~railmc.inference.uncertainty.correlation_matrix`: |rho| < 1,
      the matrix positive definite; the properties' Spearman correlation is
      ``(6/pi) asin(rho/2)``).
    - ``design`` lays a level's draws out: ``"random"`` (default) draws each case from its own
      seed, ``"lhs"`` a Latin hypercube over the level's ``tests``, ``"sobol"`` a scrambled
      Sobol' sequence (:func:`~railmc.inference.uncertainty.design_points` and
      :func:`~railmc.inference.uncertainty.design_row`: rows stay the same when a level's
      tests are extended beyond its declared ``tests``).

    A study whose properties are all plain, uncorrelated and drawn by the ``"random"`` design
    draws each case with :func:`~railmc.inference.uncertainty.perturb`, as every study did
    before distributions and designs existed; its results and its fingerprint are theirs.
    """

    # a dump names ``properties`` as a study file does (the field behind it is property_distributions)
    model_config = ConfigDict(extra="forbid", frozen=True, serialize_by_alias=True)

    name: str = Field(min_length=1, max_length=100, pattern=r"^[A-Za-z0-9_.-]+$")
    seed: int = Field(0, ge=0, description="root seed of every case's noise, property draws and CE")
    profile: ProfileSpec = ProfileSpec()
    speed_kmh: float = Field(150.0, gt=0, le=600)
    noise: float = Field(0.03, description="noise level, fraction of the signal's std, 0..1")
    levels: list[LevelSpec] = Field(min_length=1)
    # the study file's ``properties`` (a list of names or a table of distributions): see the ``properties`` property
    property_distributions: dict[str, PropertyDistribution] = Field(
        default_factory=lambda: {name: PropertyDistribution() for name in DEFAULT_PROPERTIES}, alias="properties",
        description="drawn properties: a list of names, or [properties.<name>] tables of their distributions")
    correlation: list[tuple[str, str, float]] = Field(
        default_factory=list, description="[name, name, rho] entries: the Gaussian copula's correlations")
    design: DesignName = Field("random", description="the design of a level's property draws")
    method: str | list[str] = Field(METHODS[0], description="a method, a [methods.<label>] label, or a list of them")
    methods: dict[str, MethodSpec] = Field(default_factory=dict, description="labelled method variants")
    channels: list[str] | None = Field(None, description="channels least squares stacks (default the leading bogie)")
    evaluator: EvaluatorName = EVALUATORS[0]
    ce: dict[str, Any] = Field(default_factory=dict)
    ls: dict[str, Any] = Field(default_factory=dict)
    vehicle: dict[str, Any] = Field(default_factory=dict)
    track: dict[str, Any] = Field(default_factory=dict)
    contact: dict[str, Any] = Field(default_factory=dict)
    simulation: dict[str, Any] = Field(default_factory=dict)
    truth: TruthSpec = TruthSpec()
    output: str | None = Field(None, description="output store (.zarr); default results/<name>.zarr")
    sensitivity: SensitivitySpec = SensitivitySpec()
    factors: dict[str, Any] = Field(default_factory=dict, description="study fields swept over lists of values "
                                    "(see railmc.studies.factors)")
    _seed_key: tuple[int, ...] = PrivateAttr(default=())
    _cells: list = PrivateAttr(default_factory=list)

    @field_validator("levels", mode="before")
    @classmethod
    def _levels(cls, v):
        if isinstance(v, dict):  # {"0.05" = 20} with quoted keys
            out = []
            for key, tests in v.items():
                if isinstance(tests, dict):
                    raise ValueError("uncertainty levels as keys must be quoted in TOML, e.g. \"0.05\" = 20 "
                                     "(unquoted 0.05 is a dotted key)")
                try:
                    level = float(key)
                except ValueError:
                    raise ValueError(f"level key {key!r} is not a number") from None
                out.append({"uncertainty": level, "tests": tests})
            return out
        return v

    @field_validator("levels")
    @classmethod
    def _unique_levels(cls, v):
        values = [lv.uncertainty for lv in v]
        if len(set(values)) != len(values):
            raise ValueError(f"uncertainty levels repeat: {values}")
        return v

    @field_validator("property_distributions", mode="before")
    @classmethod
    def _properties(cls, v):
        if isinstance(v, (list, tuple)):
            return {name: PropertyDistribution() for name in check_properties(v)}
        if isinstance(v, dict):
            check_properties(list(v))
            return v
        raise ValueError(f"properties must be a list of property names or a table of [properties.<name>] tables, "
                         f"got {v!r}")

    @field_validator("correlation")
    @classmethod
    def _correlation(cls, v, info: ValidationInfo):
        if v and "property_distributions" in info.data:  # (a bad properties is reported by its own field)
            correlation_matrix(list(info.data["property_distributions"]), v)
        return v

    _vehicle = field_validator("vehicle")(lambda cls, v: overrides_of(VehicleParams)(v))
    _track = field_validator("track")(lambda cls, v: overrides_of(TrackParams)(v))
    _contact = field_validator("contact")(lambda cls, v: overrides_of(ContactParams)(v))
    _ce = field_validator("ce")(lambda cls, v: overrides_of(CEParams)(v))
    _ls = field_validator("ls")(lambda cls, v: overrides_of(LSParams)(v))
    _channels = field_validator("channels")(lambda cls, v: check_channels(v))

    @field_validator("methods")
    @classmethod
    def _labels(cls, v):
        import re

        for label in v:
            if not re.match(r"^[A-Za-z][A-Za-z0-9_]*$", label) or label in METHODS:
                raise ValueError(f"method label {label!r} must be a name (letters, digits, _) other than a "
                                 f"method's {list(METHODS)}")
        return v

    _simulation = field_validator("simulation")(lambda cls, v: _simulation_overrides(v))

    _output = field_validator("output")(lambda cls, v: _zarr_path(v))
    _noise = field_validator("noise")(lambda cls, v: check_fraction("noise level", v))

    @model_validator(mode="after")
    def _consistent(self):
        try:
            for variant in self.variants:  # every method entry resolves, with valid options
                extra = sorted(set(variant.options.get("estimate") or ()) - set(self.properties))
                if extra:
                    raise ValueError(f"method {variant.label!r} estimates {extra}, which the study does not draw "
                                     f"(properties: {self.properties})")
            if not self.draws_as_perturb:  # every distribution can be drawn at every level
                nominal = nominal_values(self.vehicle_params, self.track_params, self.properties)
                for u in self.uncertainty_levels:
                    draw_properties(np.full((1, len(nominal)), 0.5), self.property_distributions.values(), nominal, u,
                                    properties=[f"properties.{p} at uncertainty {u:g}" for p in self.properties])
            for prefix, (vehicle, _, _contact, sim) in (("", self.belief_params), ("truth.", self.truth_params)):
                layout_need = vehicle.length + sim.end_clearance
                if sim.lead_in <= layout_need:
                    raise ValueError(f"{prefix}simulation.lead_in ({sim.lead_in} m) must exceed the vehicle length "
                                     f"plus end clearance ({layout_need:.2f} m)")
        except (TypeError, ValueError) as exc:
            raise ValueError(str(exc)) from None
        return self

    @model_validator(mode="before")
    @classmethod
    def _method_factor(cls, data):
        # a method factor is the study's list of methods (the store's dim method), as ``method = [...]`` writes it
        factors = data.get("factors") if isinstance(data, dict) else None
        if isinstance(factors, dict) and "method" in factors:
            if "method" in data and data["method"] != factors["method"]:
                raise ValueError("give the methods once: as method = [...] or as factors.method, not both")
            data = {**data, "method": factors["method"]}
        return data

    @field_validator("factors")
    @classmethod
    def _factors(cls, v):
        parse_factors(v)
        return v

    @model_validator(mode="after")
    def _cells_valid(self):
        if self.factors:
            self._cells = self._make_cells()
        return self

    def _make_cells(self) -> list[tuple[tuple[int, ...], dict[str, Any], Study]]:
        factors, zips, common = parse_factors(self.factors)
        data = self.model_dump(mode="python", exclude_unset=True)
        cells = []
        for index, values in cell_coordinates(factor_dims(factors, zips)):
            where = ", ".join(f"{k}={coordinate_value(k, v)}" for k, v in values.items())
            try:
                cell = Study.model_validate(cell_overrides(data, values))
            except ValidationError as exc:
                first = exc.errors()[0]
                loc = ".".join(str(p) for p in first["loc"]) or "(top level)"
                raise ValueError(f"the cell {where}: {loc}: {first['msg'].removeprefix('Value error, ')}") from None
            cell._seed_key = () if common else cell_seed_key(values)
            cells.append((index, values, cell))
        return cells

    # -- factors --
    @property
    def factored(self) -> bool:
        """Whether the study has factors (a ``[factors]`` table): its store has a dim per factor."""
        return bool(self.factors)

    @property
    def factor_dims(self) -> list[FactorDim]:
        """The store's factor dims (none for a study without factors)."""
        if not self.factors:
            return []
        factors, zips, _ = parse_factors(self.factors)
        return factor_dims(factors, zips)

    def cells(self) -> list[tuple[tuple[int, ...], dict[str, Any], Study]]:
        """Every cell: its index along the factor dims, its factors' values, and the study it runs.

        A study without factors is its own one cell, ``((), {}, self)``.
        """
        if not self.factors:
            return [((), {}, self)]
        return list(self._cells)

    def cell(self, index: tuple[int, ...]) -> Study:
        """The study one cell runs, by its index along the factor dims (``()``: a study without factors)."""
        for at, _, cell in self.cells():
            if at == tuple(index):
                return cell
        raise ValueError(f"no cell {tuple(index)!r}; the factor dims have sizes {[d.size for d in self.factor_dims]}")

    # -- the drawn properties --
    @property
    def properties(self) -> list[str]:
        """The names of the drawn properties, in their order (a study file's list, or its tables' names)."""
        return list(self.property_distributions)

    @property
    def draws_as_perturb(self) -> bool:
        """Whether every case draws with :func:`~railmc.inference.uncertainty.perturb`: plain, uncorrelated, random."""
        return (self.design == "random" and not self.correlation
                and all(d.is_plain for d in self.property_distributions.values()))

    def case_properties(self, level_index: int, test_index: int, vehicle: VehicleParams, track: TrackParams):
        """The drawn properties of one case: ``(vehicle, track, drawn)``, as :func:`~railmc.inference.perturb` returns.

        ``vehicle`` and ``track`` hold the nominal values (the study's belief in a run).
        Every seed is the case's (:meth:`case_seed`): a ``"random"`` design draws from the
        case's ``"properties"`` seed; ``"lhs"`` and ``"sobol"`` take row ``test_index`` of the
        level's design, seeded by ``case_seed(level_index, 0, "design")``
        (:func:`~railmc.inference.uncertainty.design_row`, blocks of the level's ``tests``).
        ``test_index`` may pass the level's declared tests: its earlier rows stay the same.
        """
        level = self.levels[level_index]
        if self.draws_as_perturb:
            return perturb(vehicle, track, level.uncertainty, self.properties,
                           seed=self.case_seed(level_index, test_index, "properties"))
        d = len(self.properties)
        if self.design == "random":
            point = design_points("random", 1, d, self.case_seed(level_index, test_index, "properties"))[0]
        else:
            point = design_row(self.design, test_index, level.tests, d, self.case_seed(level_index, 0, "design"))
        correlation = correlation_matrix(self.properties, self.correlation) if self.correlation else None
        values = draw_properties(point[None, :], self.property_distributions.values(),
                                 nominal_values(vehicle, track, self.properties), level.uncertainty,
                                 correlation=correlation, properties=self.properties)[0]
        return apply_properties(vehicle, track, self.properties, values, level.uncertainty)

    # -- resolved parameter sets --
    @property
    def vehicle_params(self) -> VehicleParams:
        return VehicleParams(**self.vehicle)

    @property
    def track_params(self) -> TrackParams:
        return TrackParams(**self.track)

    @property
    def contact_params(self) -> ContactParams:
        return ContactParams(**self.contact)

    @property
    def simulation_params(self) -> SimulationParams:
        return SimulationParams.from_kmh(self.speed_kmh, **self.simulation)

    @property
    def ce_params(self) -> CEParams:
        return CEParams(**self.ce)

    @property
    def ls_params(self) -> LSParams:
        return LSParams(**self.ls)

    @property
    def variants(self) -> list[MethodVariant]:
        """The methods every case runs, the primary first (see :mod:`railmc.studies.methods`)."""
        return resolve_variants(self.method, self.methods, ce=self.ce, evaluator=self.evaluator, ls=self.ls,
                                channels=self.channels)

    @property
    def method_labels(self) -> list[str]:
        return [v.label for v in self.variants]

    @property
    def belief_params(self) -> tuple[VehicleParams, TrackParams, ContactParams, SimulationParams]:
        """The nominal model the inference believes: (vehicle, track, contact, sim)."""
        return self.vehicle_params, self.track_params, self.contact_params, self.simulation_params

    @property
    def truth_params(self) -> tuple[VehicleParams, TrackParams, ContactParams, SimulationParams]:
        """The model that makes the measurement: the belief with the ``[truth]`` overrides."""
        t = self.truth
        return (VehicleParams(**{**self.vehicle, **t.vehicle}), TrackParams(**{**self.track, **t.track}),
                ContactParams(**{**self.contact, **t.contact}),
                SimulationParams.from_kmh(self.speed_kmh, **{**self.simulation, **t.simulation}))

    @property
    def truth_differs(self) -> bool:
        """Whether the measurement's model differs from the believed one."""
        return self.truth_params != self.belief_params

    def nominal(self, name: str) -> float:
        """Nominal value of a vehicle or track property of the study's model."""
        owner = self.vehicle_params if PROPERTY_OWNER[name] == "vehicle" else self.track_params
        return float(getattr(owner, name))

    @property
    def uncertainty_levels(self) -> list[float]:
        return [lv.uncertainty for lv in self.levels]

    @property
    def n_tests(self) -> list[int]:
        return [lv.tests for lv in self.levels]

    @property
    def output_path(self) -> Path:
        return Path(self.output) if self.output else Path("results") / f"{self.name}.zarr"

    @property
    def sensitivity_path(self) -> Path:
        if self.sensitivity.output:
            return Path(self.sensitivity.output)
        out = self.output_path
        return out.with_name(f"{out.stem}_sensitivity.zarr")

    def cases(self) -> list[tuple[int, ...]]:
        """Every case's index in the store: (level index, test index), after the cell's index along each factor dim."""
        return [index + (i, j) for index, _, cell in self.cells()
                for i, lv in enumerate(cell.levels) for j in range(lv.tests)]

    def resolved(self) -> dict[str, Any]:
        """The study with every default filled in: what the results depend on."""
        data = self.model_dump(mode="json", exclude={"output", "sensitivity", "truth", "method", "methods",
                                                      "channels", "evaluator", "ce", "ls", "property_distributions",
                                                      "correlation", "design"})
        data["properties"] = self.properties
        # how the properties are drawn, where it is not the default (so that a study of the default keeps its hash)
        distributions = {name: d.to_dict() for name, d in self.property_distributions.items() if not d.is_plain}
        if distributions:
            data["distributions"] = distributions
        if self.correlation:
            order = self.properties.index
            pairs = [sorted((a, b), key=order) + [rho] for a, b, rho in self.correlation]
            data["correlation"] = sorted(pairs, key=lambda e: (order(e[0]), order(e[1])))
        if self.design != "random":
            data["design"] = self.design
        data.update(vehicle=self.vehicle_params.to_dict(), track=self.track_params.to_dict(),
                    contact=self.contact_params.to_dict(), simulation=self.simulation_params.to_dict(),
                    methods={v.label: v.describe() for v in self.variants},
                    method=self.method_labels)
        if not self.profile.vary:  # the key came later: a study without it keeps its fingerprint
            data["profile"].pop("vary")
        if not self.factors:
            data.pop("factors")
        else:
            data["cells"] = [cell.fingerprint() for _, _, cell in self.cells()]
        if self.truth_differs:
            data["truth"] = {name: p.to_dict() for name, p in zip(("vehicle", "track", "contact", "simulation"),
                                                                   self.truth_params)}
        return data

    def fingerprint(self) -> str:
        """Hash of :meth:`resolved`: a store answers one study only."""
        text = json.dumps(self.resolved(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def case_seed(self, level_index: int, test_index: int, purpose: str) -> np.random.SeedSequence:
        """The seed of one random draw of one case, independent of where and when it runs."""
        return child_seed(self.seed, level_index, test_index, PURPOSES[purpose], *self._seed_key)



def _format_errors(exc: ValidationError, source: str) -> str:
    lines = [f"{source}: invalid study"]
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"]) or "(top level)"
        msg = err["msg"].removeprefix("Value error, ")
        if err["type"] in ("extra_forbidden", "unexpected_keyword_argument"):
            parent = err["loc"][:-1]
            allowed = _allowed_keys(parent)
            msg = f"unknown key; allowed: {allowed}"
        elif err["type"] == "literal_error":
            msg = f"{msg} (got {err.get('input')!r})"
        lines.append(f"  {loc}: {msg}")
    return "\n".join(lines)


def _allowed_keys(loc) -> list[str]:
    """The keys of the table at ``loc`` (a study file's names: a field's alias where it has one)."""
    node: Any = Study
    for part in loc:
        if isinstance(node, type) and issubclass(node, BaseModel):
            fields = {f.alias or name: f for name, f in node.model_fields.items()}
            node = fields[part].annotation if part in fields else None
        elif get_origin(node) in (dict, list):  # a table's key or a list's index: its value's type
            node = get_args(node)[-1]
    if isinstance(node, type) and issubclass(node, BaseModel):
        return sorted(f.alias or name for name, f in node.model_fields.items())
    if isinstance(node, type) and dataclasses.is_dataclass(node):
        return [f.name for f in dataclasses.fields(node)]
    return []


def study_from_dict(data: dict[str, Any], source: str = "study") -> Study:
    """Validate a study given as a dictionary; raises :class:`StudyError`."""
    try:
        return Study.model_validate(data)
    except ValidationError as exc:
        raise StudyError(_format_errors(exc, source)) from None


def load_study(path) -> Study:
    """Read and validate a TOML study file; raises :class:`StudyError` naming the bad field."""
    path = Path(path)
    if not path.is_file():
        raise StudyError(f"no such study file: {str(path)!r}")
    text = read_utf8(path, StudyError)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise StudyError(f"{path}: not valid TOML: {exc}") from None
    return study_from_dict(data, str(path))
