"""The layout of railmc's two Zarr stores, declared once: the study store and the line store.

Each store is a :class:`StoreSchema`: the version (an attribute of the store, checked on
opening), the dims that index one record (a study's case ``(uncertainty, test)``, a line's
``segment``), its variables (:class:`Variable`: dims, units, long name, what a record
writes) and its attributes. The stores (:mod:`railmc.studies.store`,
:mod:`railmc.studies.line`) build their templates and write their records from it
(:class:`RecordWriter`), and the reports read the names it declares.

:data:`STUDY`
    The results of a Monte Carlo study (:func:`railmc.run_study`): dims ``method`` (the
    study's methods, labelled, the primary first), ``uncertainty``, ``test``, ``scan`` and
    ``property``; one case owns the chunk ``(uncertainty, test)`` of every per-case variable.
:data:`LINE`
    A line inferred in segments (:func:`railmc.infer_line`): dims ``scan`` (the
    recording's), ``segment`` and ``offset`` (a scan within a segment); one segment owns
    the chunk ``segment`` of every per-segment variable.

A record is a dict: a variable's value under its ``key`` (its name unless told), and
``status``. The variables ``written="ok"`` are written only when the record's status is
``ok``; ``written="always"`` whatever it is; ``written="present"`` when the record holds
them. ``status`` is written last, so that a run killed in the middle of a record's write
leaves that record pending, never ``ok`` with half its data.

A store of another version is refused by name (:meth:`StoreSchema.check_version`); an
older one may still be replaced by a new run with ``--overwrite``.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ..errors import StoreError
from ..io import ZARR_FORMAT
from ..model.vehicle import CHANNELS

__all__ = ["Variable", "StoreSchema", "STUDY", "LINE", "STATUS", "SEGMENT_STATUS", "RecordWriter", "study_schema",
           "line_schema",
           "CELL_FIXED"]

#: Status of a study's case: ``unused`` cells of a level with fewer tests than the largest.
STATUS = ("unused", "pending", "ok", "failed")
#: Status of a line's segment.
SEGMENT_STATUS = ("pending", "ok", "failed")
#: The dtype of a stored status (the longest status fits).
STATUS_DTYPE = "<U8"
#: Kinds of a stored variable: float (NaN when not written), text (Python strings, "" when not written),
#: status (fixed-width strings), fixed (written when the store is made: never by a record).
KINDS = ("float", "text", "status", "fixed")
WRITTEN = ("ok", "always", "present", "never")


@dataclass(frozen=True)
class Variable:
    """One variable of a store: its dims, units and long name, and what a record writes into it."""

    dims: tuple[str, ...]
    long_name: str
    units: str | None = None
    kind: str = "float"
    written: str = "ok"  #: which records write it (see the module's documentation)
    key: str | None = None  #: the record's key of its value, when not the variable's name
    extra: dict = field(default_factory=dict)  #: further attributes (e.g. ``flag_meanings``)

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, got {self.kind!r}")
        if self.written not in WRITTEN:
            raise ValueError(f"written must be one of {WRITTEN}, got {self.written!r}")

    def attrs(self) -> dict:
        """The variable's attributes in the store: ``units`` (when it has one), ``long_name`` and the rest."""
        out = {"units": self.units} if self.units is not None else {}
        return {**out, "long_name": self.long_name, **self.extra}


@dataclass(frozen=True)
class StoreSchema:
    """The layout of one kind of store: version, record dims, variables and attributes."""

    kind: str  #: how messages name the store ("railmc store", "line store")
    version_attr: str  #: the attribute holding the version
    version: int
    record_dims: tuple[str, ...]  #: the dims that index one record
    variables: dict  #: name -> Variable, every data variable a store of this kind holds (optional ones included)
    attrs: dict  #: attribute name -> what it holds
    redo: str  #: what to do with a store of another version

    def __post_init__(self):
        written = [name for name, v in self.variables.items() if v.written != "never"]
        if written and written[-1] != "status":
            raise ValueError(f"status must be the last variable a record writes, got {written[-1]!r}")

    def names(self, *, written=None) -> tuple[str, ...]:
        """The variables' names (in the order a record writes them), or those ``written`` so."""
        return tuple(name for name, v in self.variables.items()
                     if (v.written != "never" if written is None else v.written == written))

    def record_names(self) -> tuple[str, ...]:
        """The variables a record writes, ``status`` last."""
        return self.names()

    def chunks(self, name: str, sizes: Mapping) -> tuple[int, ...]:
        """The chunks of a record variable: one record along the record dims, whole along the others."""
        return tuple(1 if d in self.record_dims else int(sizes[d]) for d in self.variables[name].dims)

    def empty(self, name: str, sizes: Mapping, *, lazy: bool = True):
        """A record variable as ``(dims, values, attrs)`` before any record: NaN, "" or ``pending``.

        ``lazy``: float values as a Dask array of the variable's chunks (nothing computed
        until the store is written).
        """
        v = self.variables[name]
        shape = tuple(int(sizes[d]) for d in v.dims)
        if v.kind == "float":
            if lazy:
                import dask.array as da

                values = da.full(shape, np.nan, chunks=self.chunks(name, sizes), dtype=float)
            else:
                values = np.full(shape, np.nan)
        elif v.kind == "text":
            values = np.full(shape, "", dtype=object)
        elif v.kind == "status":
            values = np.full(shape, "pending", dtype=STATUS_DTYPE)
        else:
            raise ValueError(f"{name} is written when the store is made, not by a record")
        return v.dims, values, v.attrs()

    def encoding(self, sizes: Mapping, names=None) -> dict:
        """The Zarr chunks of the record variables (``names``, default all): one record per chunk."""
        names = self.record_names() if names is None else names
        return {name: {"chunks": self.chunks(name, sizes)} for name in names}

    def version_of(self, ds, what: str) -> int:
        """The store's version; StoreError, naming it as ``what``, if it is not a store of this kind."""
        version = ds.attrs.get(self.version_attr)
        if version is None:
            raise StoreError(f"{what} is not a railmc {self.kind} (no {self.version_attr} attribute)")
        return int(version)

    def check_version(self, ds, what: str) -> None:
        """Refuse, naming the Dataset as ``what``, anything but a store of this kind and version."""
        version = self.version_of(ds, what)
        if version != self.version:
            raise StoreError(f"{what} is a railmc {self.kind} of version {version}; this railmc reads version "
                             f"{self.version}{': ' + self.redo if self.redo else ''}")


def _scalars(dims, table: dict, **kw) -> dict:
    return {name: Variable(dims, long_name, units, **kw) for name, (units, long_name) in table.items()}


#: Per-method scalars of a case, over (method, uncertainty, test): name -> (units, long_name).
METHOD_SCALARS = {
    "ssd_error": ("mm2 m-1", "sum of squared differences per unit length (paper Eq. 2)"),
    "mse": ("mm2", "mean-square error of the inferred profile"),
    "rms_error": ("mm", "RMS error of the inferred profile"),
    "drift": ("mm m-1", "linear drift of the error"),
    "rms_detrended": ("mm", "RMS error about its linear trend"),
    "correlation": ("1", "correlation of inferred with actual profile"),
    "D1_error_std": ("mm", "standard deviation of the D1 (3-25 m) error"),
    "D2_error_std": ("mm", "standard deviation of the D2 (25-70 m) error (NaN on a section under 70 m)"),
    "long_wave_error_std": ("mm", "standard deviation of the error at waves from 25 m to the section's length"),
    "chord_error_rms": ("mm", "RMS error of the 62 ft chord mid-ordinate"),
    "sub_metre_error_std": ("mm", "standard deviation of the error below 1 m wavelength"),
    "coverage": ("1", "fraction of the section whose actual elevation lies in the +-1.96 std posterior band"),
    "regularisation_weight": ("m-2", "least squares' weight of the prior (channels divided by their std)"),
    "inference_wall_time": ("s", "wall time of the method's inference"),
    "iterations": ("1", "CE iterations over all phases, or conjugate-gradient iterations"),
    "converged": ("1", "1 when no solver stage of the method stopped at its cap, 0 when one did "
                       "(see convergence_note; NaN: no result)"),
    "phases_capped": ("1", "CE phases stopped by the iteration cap"),
}
#: Per-method profiles of a case, over (method, uncertainty, test, scan): name -> (units, long_name).
METHOD_SERIES = {
    "inferred_profile": ("m", "inferred rail elevation"),
    "inferred_profile_std": ("m", "posterior standard deviation of the inferred elevation (least squares)"),
}
#: Per-case scalars, over (uncertainty, test): name -> (units, long_name).
CASE_SCALARS = {
    "wall_time": ("s", "wall time of the case (noise, draws and every method)"),
    "finished_at": ("s", "time the case finished (seconds since 1970-01-01 UTC)"),
}
#: Per-case profiles over scan: name -> (units, long_name).
CASE_SERIES = {
    "measured_acceleration": ("m s-2", "measured (noisy) leading bogie acceleration"),
}
_PER_PROPERTY = "per property: see the units coordinate"
_METHOD, _CASE = ("method", "uncertainty", "test"), ("uncertainty", "test")

#: The study store (version 3 added ``converged`` and ``convergence_note``; version 4 named the dim of the
#: uncertainty levels ``uncertainty``, formerly ``level``).
STUDY = StoreSchema(
    kind="store", version_attr="railmc_store_version", version=4, record_dims=_CASE,
    variables={
        "actual_profile": Variable(("scan",), "actual rail elevation", "m", kind="fixed", written="never"),
        "clean_acceleration": Variable(("scan",), "noise-free leading bogie acceleration", "m s-2", kind="fixed",
                                       written="never"),
        "n_tests": Variable(("uncertainty",), "tests at the uncertainty level", kind="fixed", written="never"),
        **_scalars(_CASE, CASE_SCALARS, written="always"),
        **_scalars(_METHOD, METHOD_SCALARS),
        **_scalars(_METHOD + ("scan",), METHOD_SERIES),
        "estimated_property_value": Variable(
            _METHOD + ("property",), "property value the method estimated with the profile (NaN: not estimated)",
            _PER_PROPERTY),
        **_scalars(_CASE + ("scan",), CASE_SERIES),
        "method_error": Variable(_METHOD, "error message of a method that failed on an ok case (its values NaN)",
                                 kind="text"),
        "convergence_note": Variable(_METHOD, "which solver stages of the method stopped at their cap (empty: none)",
                                     kind="text"),
        "property_value": Variable(_CASE + ("property",), "property value drawn for the optimiser's model",
                                   _PER_PROPERTY, written="present"),
        "error": Variable(_CASE, "error message of a failed case", kind="text", written="always"),
        "status": Variable(_CASE, "case status", kind="status", written="always",
                           extra={"flag_meanings": " ".join(STATUS)}),
    },
    attrs={
        "title": "railmc study <name>",
        "railmc_store_version": "the layout's version",
        "study": "the resolved study file (JSON)",
        "study_name": "the study's name",
        "fingerprint": "hash of what the results depend on (a store is resumed only by its study)",
        "provenance": "versions, commit and machine that made the store (JSON)",
        "first_profile_scan": "first scan of the inferred section",
        "last_profile_scan": "last scan of the inferred section",
        "profile_length": "length of the inferred section (m)",
        "measurement_perturbation": "relative perturbation of every measurement (a round-off twin's)",
        "methods": "each method's label -> its resolved options (JSON)",
        "Conventions": "CF-1.10",
        "vehicle": "the truth's vehicle (JSON, as a simulation's attrs)",
        "track": "the truth's track (JSON)",
        "contact": "the truth's contact (JSON)",
        "sim": "the truth's simulation settings (JSON)",
        "truth_model": "the model that made the measurement (JSON)",
        "belief_model": "the model the inference believes (JSON)",
    },
    redo="railmc.open_results and railmc report read version 3 still; to continue or replace the store, "
         "re-run the study with --overwrite",
)

#: A study's per-cell values, variables over the factor dims in a factored store (attributes in a plain one).
CELL_FIXED = {
    "first_profile_scan": ("1", "first scan of the inferred section"),
    "last_profile_scan": ("1", "last scan of the inferred section"),
    "profile_length": ("m", "length of the inferred section"),
    "cell_scans": ("1", "scans of the cell's simulation (the rest of dim scan is NaN padding)"),
}


def study_schema(factor_dims: tuple[str, ...] = (), vary_profile: bool = False) -> StoreSchema:
    """The layout of a study's store: :data:`STUDY`, with factor dims and a profile per case where a study has them.

    A factored store puts ``factor_dims`` before every per-case dim (the record dims become
    ``(*factor_dims, uncertainty, test)``); its actual profile, clean acceleration and the
    :data:`CELL_FIXED` values are per cell. With ``vary_profile`` each case holds its own
    ``profile`` (the actual profile it measured) and ``clean_acceleration``, over the case's
    dims and ``scan``, in place of the store's one ``actual_profile``.
    """
    factor_dims = tuple(factor_dims)
    if not factor_dims and not vary_profile:
        return STUDY
    variables: dict[str, Variable] = {}
    for name, v in STUDY.variables.items():
        if name in ("actual_profile", "clean_acceleration"):
            if vary_profile:
                dims = factor_dims + _CASE + ("scan",)
                label = "profile" if name == "actual_profile" else name
                long_name = "actual rail elevation of the case" if name == "actual_profile" else v.long_name
                variables[label] = Variable(dims, long_name, v.units, written="present")
            else:
                variables[name] = Variable(factor_dims + v.dims, v.long_name, v.units, kind="fixed", written="never")
            continue
        if "uncertainty" in v.dims:
            v = Variable(factor_dims + v.dims, v.long_name, v.units, v.kind, v.written, v.key, v.extra)
        variables[name] = v
    for name, (units, long_name) in CELL_FIXED.items():
        variables[name] = Variable(factor_dims, long_name, units, kind="fixed", written="never")
    # status stays the last a record writes
    variables = {**{k: v for k, v in variables.items() if k != "status"}, "status": variables["status"]}
    attrs = {**STUDY.attrs, "factor_dims": "the factor dims, each with its factors (JSON)",
             "profile_vary": "1 when every case measured a profile of its own"}
    return StoreSchema(kind=STUDY.kind, version_attr=STUDY.version_attr, version=STUDY.version,
                       record_dims=factor_dims + _CASE, variables=variables, attrs=attrs, redo=STUDY.redo)


_SEGMENT = ("segment",)
#: The line store (version 2 added ``converged`` and ``convergence_note``).
LINE = StoreSchema(
    kind="line store", version_attr="line_store_version", version=2, record_dims=_SEGMENT,
    variables={
        "bogie_acceleration": Variable(("scan",), "the recording's leading bogie acceleration (as read)", "m s-2",
                                       kind="fixed", written="never"),
        **{name: Variable(("scan",), f"the recording's {long_name} (as read)", units, kind="fixed", written="never")
           for name, (_, units, long_name) in CHANNELS.items() if name != "bogie_acceleration"},
        "speed": Variable(("scan",), "the recording's speed (as read)", "m s-1", kind="fixed", written="never"),
        "actual_profile": Variable(("scan",), "actual rail elevation", "m", kind="fixed", written="never"),
        "segment_first_scan": Variable(_SEGMENT, "first scan of the segment", kind="fixed", written="never"),
        "segment_last_scan": Variable(_SEGMENT, "last scan of the segment", kind="fixed", written="never"),
        "keep_first_scan": Variable(_SEGMENT, "first scan the stitched line takes", kind="fixed", written="never"),
        "keep_last_scan": Variable(_SEGMENT, "last scan the stitched line takes", kind="fixed", written="never"),
        "segment_profile": Variable(_SEGMENT + ("offset",), "inferred rail elevation of the segment", "m",
                                    key="profile"),
        "segment_profile_std": Variable(_SEGMENT + ("offset",), "posterior standard deviation of the elevation", "m",
                                        key="profile_std"),
        "regularisation_weight": Variable(_SEGMENT, "weight of the profile's prior"),
        "noise_level_estimate": Variable(_SEGMENT, "estimated noise std over the signal's std", "1"),
        "iterations": Variable(_SEGMENT, "conjugate-gradient iterations"),
        "converged": Variable(_SEGMENT, "1 when no solver stage of the segment's inference stopped at its cap, 0 "
                                        "when one did (see convergence_note; NaN: not known)", "1"),
        "convergence_note": Variable(_SEGMENT, "which solver stages stopped at their cap (empty: none)", kind="text"),
        "wall_time": Variable(_SEGMENT, "wall time of the segment", "s"),
        "error": Variable(_SEGMENT, "why the segment failed", kind="text", written="always"),
        "status": Variable(_SEGMENT, "pending, ok or failed", kind="status", written="always"),
    },
    attrs={
        "vehicle": "the believed vehicle (JSON)", "track": "the believed track (JSON)",
        "contact": "the believed contact (JSON)", "sim": "the simulation settings (JSON)",
        "ls": "least squares' settings (JSON)", "segment_length": "segment length (m)",
        "overlap": "overlap of consecutive segments (m)", "settling_length": "length not inferred at a start (m)",
        "seed": "the line's root seed", "regularisation": "how each segment's prior weight is chosen, or the weight",
        "segment_start": "what each segment's inference takes at its start: open or rest (see railmc.infer's start)",
        "align_comb": "whether the stitched line aligns the segments' axle comb through their overlaps (absent: yes)",
        "channels": "the channels each segment stacks, comma-separated, when the recording holds more than the "
                    "leading bogie's bounce (absent: the bounce alone)",
        "recording_*": "the recording's own attributes, prefixed",
        "line_store_version": "the layout's version",
        "fingerprint": "hash of the recording and the settings (a store is resumed only by them)",
        "provenance": "versions, commit and machine that made the store (JSON)",
        "defects": "isolated defects of a simulated line (JSON list; optional)",
        "plausibility": "how the recording's plausibility was checked: check, accept or skip",
        "plausibility_findings": "the plausibility checks' findings (JSON list of check, severity, message)",
    },
    redo="infer the line again with --overwrite",
)


def line_schema(samples: int = 0) -> StoreSchema:
    """The layout of a line store: :data:`LINE`, and with ``samples`` > 0 each segment's posterior draws.

    ``segment_profile_samples`` over (segment, sample, offset) (m), each segment's draws
    (:func:`railmc.infer`'s ``samples``) as its ``segment_profile`` is stored: the store
    grows by ``samples`` times the segments' elevations. A store without draws is :data:`LINE`
    itself, of the same version.
    """
    if not samples:
        return LINE
    variables = dict(LINE.variables)
    status = variables.pop("status")
    error = variables.pop("error")
    variables["segment_profile_samples"] = Variable(_SEGMENT + ("sample", "offset"), "posterior draws of the "
                                                    "segment's rail elevation", "m", key="profile_samples")
    variables.update(error=error, status=status)
    attrs = {**LINE.attrs, "samples": "posterior draws of each segment (absent: none)",
             "property_uncertainty": "relative std of the properties each draw ran under (absent: 0)"}
    return StoreSchema(kind=LINE.kind, version_attr=LINE.version_attr, version=LINE.version, record_dims=_SEGMENT,
                       variables=variables, attrs=attrs, redo=LINE.redo)


class RecordWriter:
    """Writes records (a study's cases, a line's segments) into their chunks of a store, through zarr directly.

    A record is a handful of chunk writes, and the one writer (the process that holds the
    store's lock) must keep up with every worker, so the arrays are opened once. Each
    variable is written at the record's index along the schema's record dims and whole
    along the others (a row shorter than its array, a short last segment, is padded with
    NaN); ``status`` is written last.
    """

    def __init__(self, path, schema: StoreSchema):
        import zarr

        self.schema = schema
        group = zarr.open_group(str(path), mode="r+", zarr_format=ZARR_FORMAT)
        self._arrays: dict[str, zarr.Array] = {}
        for name in schema.record_names():
            array = group[name]
            if not isinstance(array, zarr.Array):
                raise StoreError(f"{path} is not a railmc {schema.kind}: {name} is a group, not an array")
            self._arrays[name] = array

    def _target(self, name: str, index: tuple):
        dims = self.schema.variables[name].dims
        at = dict(zip(self.schema.record_dims, index))
        shape = self._arrays[name].shape
        where = tuple(at[d] if d in at else slice(None) for d in dims)
        return where, tuple(n for d, n in zip(dims, shape) if d not in at)

    def _value(self, name: str, value, shape: tuple):
        if self.schema.variables[name].kind in ("text", "status"):
            if not shape:
                return str(value)
            texts = [str(v) for v in np.ravel(np.asarray(value, dtype=object))]
            if len(texts) == 1 and math.prod(shape) > 1:
                texts = texts * math.prod(shape)
            return np.asarray(texts, dtype=object).reshape(shape)
        if not shape:
            return float(value)
        values = np.asarray(value, dtype=float)
        if values.ndim == 0:
            return np.full(shape, float(values))
        if values.ndim == len(shape) and values.shape[:-1] == shape[:-1] and values.shape[-1] < shape[-1]:
            padded = np.full(shape, np.nan)
            padded[..., :values.shape[-1]] = values
            return padded
        return values.reshape(shape)

    def write(self, index, record: dict) -> None:
        """Write one record at ``index`` (a tuple along the record dims, or an int for one dim)."""
        index = tuple(int(i) for i in np.atleast_1d(index))
        ok = record["status"] == "ok"
        for name in self.schema.record_names():
            v = self.schema.variables[name]
            key = v.key or name
            if v.written == "ok" and not ok or v.written == "present" and key not in record:
                continue
            default = "" if v.kind == "text" else np.nan
            where, shape = self._target(name, index)
            self._arrays[name][where] = self._value(name, record.get(key, default), shape)
