"""A whole line on Dask: a long recording inferred in overlapping segments, stored, stitched.

The recording (:func:`railmc.read_recording`) is cut into segments of ``segment_length``
metres that overlap by ``overlap`` metres (:func:`plan_segments`). Each segment is a
recording of its own, inferred by least squares with an unknown start
(:func:`railmc.infer`), its first ``settling`` metres not inferred. The stitched profile
takes each segment up to the middle of its overlap with the next, so that every
segment's start transient and its open end's last metres lie in the part left out (the
default overlap is twice the settling length); over the next third of the overlap one
segment's estimate passes into the next's by a raised cosine. The open end of a segment
still reaches further back in one band: waves near 6 m (twice the axle spacing), which a
bogie-bounce sensor barely sees, are held by the prior over the whole segment, so a short
segment's error there exceeds a long record's (measured: 600 m segments 1.2-1.5 times the
D1 error of one inference of the whole record, 300 m segments about 2.5 times). The
segments see the same track in their overlaps, so the stitched line first aligns each
segment's error at the axle comb's wavelengths (2 Lb / (2 k + 1): 6, 2, 1.2 m) with its
neighbours' (:func:`railmc.inference.comb.comb_corrections`; ``LineSettings.align_comb``,
on by default, a setting of the stitching alone: a store is resumed whatever it is).

Before the cluster starts, the recording's plausibility is checked against the believed
vehicle and track (:func:`railmc.check_plausibility`: its speed, logger rate, grid spacing,
a flat channel, its acceleration against FRA class 1 to 6 track): an error refuses it
unless accepted, and the findings are kept in the store for the survey to repeat.

A recording cut at its gaps and stops (``read_recording(..., split_at_gaps=True)``, a list
of pieces) is inferred piece by piece by :func:`infer_pieces`, each piece a line of its own
in its own store (:func:`piece_path`: ``LINE_piece<k>.zarr`` beside ``LINE.zarr``, ``k`` the
piece's index in the recording), on one cluster: no segment spans a gap or a stop, and each
piece's ``x`` is its place on the recording's positions (see :mod:`railmc.recording`).

The segments run on the cluster (:mod:`railmc.studies.cluster`: the local default, or
``scheduler``) and are written one by one into the line's Zarr store as they finish
(``status`` per segment, the store locked while written), so that a killed run is resumed
where it stopped. A segment's result depends on its data and its index alone (its seed is
a child of the line's), so the result does not depend on the number of workers and equals
a serial inference of the same segments (:func:`infer_segment`).

Store layout (version :data:`LINE_STORE_VERSION`): dims ``scan`` (the recording's: coords
``x``, ``time``; ``bogie_acceleration``, each other channel the recording holds, ``speed``;
the ``channels`` attr names those each segment stacks when they are more than the bounce:
``LineSettings.channels``, by default every channel the recording holds),
``segment`` and ``offset`` (a scan within
a segment): ``segment_first_scan``, ``segment_last_scan``, ``keep_first_scan``,
``keep_last_scan``, ``status``, ``error``, ``segment_profile`` and ``segment_profile_std``
(segment, offset; m), ``regularisation_weight``, ``noise_level_estimate``, ``iterations``,
``converged`` and ``convergence_note`` (whether a solver stage stopped at its cap, and which),
``wall_time``; the settings, the believed model and the plausibility checks' mode and findings
(``plausibility``, ``plausibility_findings``, JSON) in the attrs. The layout is declared in
:data:`railmc.studies.schema.LINE`, and a segment's record written by its
:class:`~railmc.studies.schema.RecordWriter`.
"""
from __future__ import annotations

import hashlib
import json
import math
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from ..errors import PlausibilityWarning, StoreError
from ..inference.comb import CombAlignment, blind_to_comb, comb_corrections
from ..inference.entry import DRAWS_PER_MODEL, infer
from ..inference.least_squares import check_regularisation
from ..inference.recording_problem import (
    SETTLING_LENGTH,
    STARTS,
    check_start,
    is_recording,
    recording_channels,
    settling_length,
)
from ..io import ZARR_FORMAT, atomic_output
from ..numerics import POSITION_TOLERANCE, whole_intervals
from ..params import ContactParams, LSParams, SimulationParams, TrackParams, VehicleParams, params_attrs, resolve_params
from ..provenance import provenance
from ..recording.plausibility import PLAUSIBILITY_MODES, check_plausibility, plausibility_attrs
from ..seeding import LINE_SEGMENT_KEY, child_seed
from . import store as _store
from .cluster import CONNECT_TIMEOUT, check_workers, client_for, local_workers, map_parts, scatter
from .methods import check_channels
from .progress import Progress, RunEstimate, wants_estimate
from .schema import LINE, SEGMENT_STATUS, RecordWriter, line_schema

__all__ = ["LINE_STORE_VERSION", "SEGMENT_LENGTH", "BLEND_SHARE", "SEGMENT_STATUS", "LineSettings", "SegmentPlan",
           "plan_segments", "segment_recording", "infer_segment", "infer_line", "TRIAL_LENGTH", "TIME_EXPONENT",
           "estimate_line_time", "infer_pieces", "piece_path", "segment_channels",
           "line_fingerprint",
           "open_line", "line_profile", "line_channels", "LineRun", "check_line_plausibility", "check_line_target",
           "check_line_memory"]

#: The line store's layout version (see :data:`railmc.studies.schema.LINE`).
LINE_STORE_VERSION = LINE.version
#: Default segment length (m): long enough that the settling and the open end are a small share of it,
#: short enough that a worker holds it in well under a gigabyte.
SEGMENT_LENGTH = 600.0
#: Share of the overlap over which the stitched line passes from one segment to the next (see :func:`line_profile`).
BLEND_SHARE = 1.0 / 3.0
#: Length (m) of the trial that :func:`estimate_line_time` times (at most a segment's): a few seconds of work.
TRIAL_LENGTH = 200.0
#: A segment's time taken as the trial's times (segment scans / trial scans) ** TIME_EXPONENT. Conjugate gradients take
#: 2 to 8 iterations at any speed, and a segment's fixed costs (the weight search's band, the per-wheel runs at a
#: varying speed) are a large share of a short one, so the time grows less than the scans. Measured on
#: studies/line.toml, segments 0 and 4 alone in one process (one BLAS thread, medians of 2): 2.6 and 1.7 s on their
#: first 200 m, 4.8 and 4.6 s on 600 m, exponents 0.54 and 0.88.
TIME_EXPONENT = 0.8
#: No trial when the segments to run hold fewer than this many times the trial's scans: it would be a large share.
_TRIAL_SHARE = 4
#: A last segment shorter than this share of the segment length is merged into the one before.
_SHORTEST_LAST = 0.5
#: Settings of the stitching alone, left out of a store's fingerprint: the segments do not depend on them, so that a
#: store is resumed whatever they are (a resumed run sets them in the store).
_STITCHING_SETTINGS = ("align_comb",)


@dataclass(frozen=True)
class LineSettings:
    """How a line is cut and inferred: segment length, overlap and settling (m), the model, the seed, the
    regularisation of least squares and the recording's channels each segment stacks (``channels``, default every
    one it holds)."""

    vehicle: VehicleParams = field(default_factory=VehicleParams)
    track: TrackParams = field(default_factory=TrackParams)
    contact: ContactParams = field(default_factory=ContactParams)
    sim: SimulationParams = field(default_factory=SimulationParams)
    ls: LSParams = field(default_factory=LSParams)
    segment_length: float = SEGMENT_LENGTH
    overlap: float | None = None
    #: the first metres of each segment left to the start's transient, not inferred; None: the start's own
    #: (railmc.inference.recording_problem.settling_length: 30 m open, 60 m at rest)
    settling: float | None = None
    seed: int = 0
    #: how least squares chooses each segment's prior weight (see railmc.infer), or the weight
    regularisation: str | float = "ml"
    #: what each segment's inference takes at its start (railmc.infer's ``start``): the track behind it and the
    #: vehicle's state there unknown ("open"), or at rest on level track ("rest", with a settling of 60 m)
    start: str = STARTS[0]
    #: whether the stitched line aligns the segments' axle comb through their overlaps (see line_profile); the
    #: segments' inference does not depend on it
    align_comb: bool = True
    #: the recording's channels each segment stacks (names of railmc.model.vehicle.CHANNELS, stacked in that
    #: table's order whatever the order given); None: every channel the recording holds (segment_channels)
    channels: tuple[str, ...] | None = None
    #: posterior draws of each segment (railmc.infer's ``samples``; 0: none), stored and stitched as the means are
    samples: int = 0
    #: relative std of the vehicle and track each draw runs under (railmc.infer's ``property_uncertainty``)
    property_uncertainty: float = 0.0

    def __post_init__(self):
        check_start(self.start)
        if self.settling is None:
            object.__setattr__(self, "settling", settling_length(self.start))
        for name in ("segment_length", "settling"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"{name} must be a finite number of metres, got {value!r}")
        if self.settling < 0:
            raise ValueError(f"settling must be >= 0 m, got {self.settling!r}")
        if self.overlap is None:
            object.__setattr__(self, "overlap", 2.0 * float(self.settling))
        if isinstance(self.overlap, bool) or not isinstance(self.overlap, (int, float)) or not (
                math.isfinite(self.overlap) and self.overlap >= 0):
            raise ValueError(f"overlap must be a finite number of metres >= 0, got {self.overlap!r}")
        if self.overlap < 2.0 * self.settling:
            raise ValueError(f"overlap ({self.overlap:g} m) must be at least twice the settling length "
                             f"({self.settling:g} m): the stitched line takes each segment from the middle of "
                             "its overlap, which must lie past its settling")
        if not self.segment_length > self.overlap + self.settling:
            raise ValueError(f"segment_length ({self.segment_length:g} m) must exceed the overlap plus the settling "
                             f"({self.overlap + self.settling:g} m)")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")
        check_start(self.start)
        if not isinstance(self.align_comb, (bool, np.bool_)):
            raise ValueError(f"align_comb must be True or False, got {self.align_comb!r}")
        object.__setattr__(self, "align_comb", bool(self.align_comb))
        if self.channels is not None:
            if isinstance(self.channels, str):
                raise ValueError(f"channels must be a list of channel names, got {self.channels!r}")
            object.__setattr__(self, "channels", tuple(check_channels(list(self.channels))))
        if isinstance(self.samples, bool) or not isinstance(self.samples, (int, np.integer)) or self.samples < 0:
            raise ValueError(f"samples must be an integer >= 0, got {self.samples!r}")
        object.__setattr__(self, "samples", int(self.samples))
        from ..params import check_fraction

        object.__setattr__(self, "property_uncertainty",
                           check_fraction("property_uncertainty", self.property_uncertainty, high_open=True))
        if self.property_uncertainty and not self.samples:
            raise ValueError("property_uncertainty is for the posterior draws: give samples > 0 with it")
        resolve_params(self.vehicle, self.track, self.contact, self.sim)
        if not isinstance(self.ls, LSParams):
            raise TypeError(f"ls must be an LSParams, got {type(self.ls).__name__}")
        object.__setattr__(self, "regularisation", check_regularisation(self.regularisation))
        if self.regularisation == "discrepancy":
            raise ValueError("regularisation 'discrepancy' needs a known noise level, which a recording does not "
                             "give: choose 'ml', 'gcv' or a number")

    def to_attrs(self) -> dict:
        # __post_init__ resolved None to the start's settling and the overlap to twice the settling
        assert self.overlap is not None and self.settling is not None
        return {**params_attrs(self.vehicle, self.track, self.contact, self.sim), "ls": json.dumps(self.ls.to_dict()),
                "segment_length": float(self.segment_length), "overlap": float(self.overlap),
                "settling_length": float(self.settling), "seed": int(self.seed),
                "regularisation": self.regularisation, "segment_start": self.start,
                "align_comb": bool(self.align_comb),
                # only with draws: a store without them keeps its fingerprint
                **({"samples": self.samples, "property_uncertainty": self.property_uncertainty} if self.samples
                   else {}),
                # only with drawn models: how many draws share each (railmc.inference.entry.DRAWS_PER_MODEL)
                **({"draws_per_property_draw": DRAWS_PER_MODEL} if self.samples and self.property_uncertainty
                   else {})}


@dataclass(frozen=True)
class SegmentPlan:
    """Scans of each segment (``first .. last``) and of the part the stitched line keeps (``keep_first ..
    keep_last``)."""

    first: np.ndarray
    last: np.ndarray
    keep_first: np.ndarray
    keep_last: np.ndarray

    @property
    def n_segments(self) -> int:
        return int(self.first.size)

    @property
    def max_scans(self) -> int:
        return int((self.last - self.first).max()) + 1


def plan_segments(x, segment_length: float = SEGMENT_LENGTH, overlap: float = 2 * SETTLING_LENGTH,
                  settling: float = SETTLING_LENGTH) -> SegmentPlan:
    """Cut a recording's scan positions ``x`` (m, uniform) into overlapping segments.

    Segment ``k`` starts at ``k (segment_length - overlap)`` m from the first scan and runs
    ``segment_length`` m; the last runs to the recording's end (a last one shorter than half a
    segment is merged into the one before). The stitched line takes segment ``k`` from the
    middle of its overlap with segment ``k - 1`` (and never within its own first ``settling``
    metres) to the middle of its overlap with ``k + 1``.
    """
    x = np.asarray(x, dtype=float)
    along = x - x[0]
    total = float(along[-1])
    stride = segment_length - overlap
    if not stride > 0:
        raise ValueError(f"segment_length ({segment_length:g} m) must exceed the overlap ({overlap:g} m)")
    n = max(1, int(whole_intervals(total - overlap, stride)))
    starts = stride * np.arange(n)
    if n > 1 and total - starts[-1] < _SHORTEST_LAST * segment_length:
        n -= 1
        starts = starts[:n]
    ends = np.minimum(starts + segment_length, total)
    ends[-1] = total
    tol = POSITION_TOLERANCE  # a sample on a boundary belongs to both sides' segments
    first = np.searchsorted(along, starts - tol)
    last = np.searchsorted(along, ends + tol, side="right") - 1
    cut = np.searchsorted(along, starts[1:] + overlap / 2 - tol)  # the middle of each overlap
    settled = np.searchsorted(along, along[first[1:]] + settling - tol)  # past each segment's own settling
    cut = np.maximum(cut, settled)
    keep_first = np.concatenate([[first[0]], cut])
    keep_last = np.concatenate([cut - 1, [last[-1]]])
    return SegmentPlan(first.astype(np.int64), last.astype(np.int64), keep_first.astype(np.int64),
                       keep_last.astype(np.int64))


def segment_recording(recording: xr.Dataset, plan: SegmentPlan, k: int) -> xr.Dataset:
    """Segment ``k`` of a recording as a recording of its own: its scans from 0, the logger's samples that span
    them."""
    part = recording.isel(scan=slice(int(plan.first[k]), int(plan.last[k]) + 1))
    if "sample_time" in recording:
        t = recording["sample_time"].values
        a = max(0, int(np.searchsorted(t, part["time"].values[0], side="right")) - 1)
        b = min(t.size, int(np.searchsorted(t, part["time"].values[-1])) + 1)
        part = part.isel(sample=slice(a, b))
    part = part.assign_coords(scan=np.arange(part.sizes["scan"]))
    part.attrs = {**recording.attrs, "start": "unknown", "segment": int(k)}
    return part


def segment_channels(recording: xr.Dataset, settings: LineSettings) -> list[str]:
    """The channels each segment of ``recording`` stacks: ``settings.channels`` in the order of
    :data:`railmc.model.vehicle.CHANNELS`, or every channel the recording holds when None.

    A channel the recording does not hold is refused (ValueError) naming it and those it holds.
    """
    held = recording_channels(recording)
    if settings.channels is None:
        return held
    missing = [c for c in settings.channels if c not in held]
    if missing:
        raise ValueError(f"channels names {missing}, which the recording does not hold; it holds {held}")
    return [c for c in held if c in settings.channels]


def infer_segment(recording: xr.Dataset, settings: LineSettings, plan: SegmentPlan, k: int) -> dict:
    """Infer segment ``k`` (a serial run, the same a worker makes); returns its record for the store."""
    t0 = time.perf_counter()
    result = _infer_part(segment_recording(recording, plan, k), settings, k)
    drawn = {"profile_samples": result["inferred_profile_samples"].values} if settings.samples else {}
    return {"status": "ok", "error": "", "profile": result["inferred_profile"].values, **drawn,
            "profile_std": result["inferred_profile_std"].values,
            "regularisation_weight": float(result["regularisation_weight"]),
            "noise_level_estimate": float(result["noise_level_estimate"].values[0]),
            "iterations": float(result["iterations"]), "converged": float(_store.solver_converged(result)),
            "convergence_note": _store.solver_note(result), "wall_time": time.perf_counter() - t0}


def _infer_part(part: xr.Dataset, settings: LineSettings, k: int) -> xr.Dataset:
    """Least squares on one segment's recording ``part``, as every segment of a line is inferred: the channels of
    :func:`segment_channels` stacked (by default every channel the recording holds, ``infer``'s default for a
    recording)."""
    drawn: dict[str, Any] = (dict(samples=settings.samples, property_uncertainty=settings.property_uncertainty)
                             if settings.samples else {})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", category=RuntimeWarning)
        return infer(part, method="least_squares", vehicle=settings.vehicle, track=settings.track, **drawn,
                     contact=settings.contact, sim=settings.sim, ls=settings.ls, settling=settings.settling,
                     start=settings.start, channels=segment_channels(part, settings),
                     regularisation=settings.regularisation, seed=child_seed(settings.seed, LINE_SEGMENT_KEY + int(k)))


def _time_trial(part: xr.Dataset, settings: LineSettings) -> float:
    """Seconds that this process takes to infer ``part`` as a segment (warnings silenced)."""
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        _infer_part(part, settings, 0)
    return time.perf_counter() - t0


def estimate_line_time(recording: xr.Dataset, settings: LineSettings | None = None, workers: int = 1, *,
                       segments=None, time_trial=None) -> RunEstimate | None:
    """Estimate the time (s) a line's segments take on ``workers`` from one short trial inference, timed.

    The trial infers the first :data:`TRIAL_LENGTH` metres of the first segment to run (its
    whole if shorter) as a segment is inferred (the same settings, regularisation and open
    ends), in this process unless ``time_trial`` says otherwise: :func:`infer_line` runs it on
    every worker of its cluster at once and takes the mean time, so that it counts what
    segments side by side cost each other (on 2 cores, about 1.3 times a trial alone). Each
    segment's time is the trial's times ``(segment scans / trial scans) **``
    :data:`TIME_EXPONENT`; the segments are dealt in order to whichever of ``workers`` is
    free first, and the estimate is the time the last one ends. A segment's cost varies
    along a line (the profile, the speed), which one trial does not see, nor the kernels a
    first run compiles during the trial: the estimate gives the scale of the run, not its
    minute.

    Parameters
    ----------
    recording : xarray.Dataset
        From :func:`railmc.read_recording`.
    settings : LineSettings, optional
    workers : int
        The segments run side by side (the cluster's worker threads), >= 1.
    segments : sequence of int, optional
        The segments to run (default all; a resumed line the ones not yet ok).
    time_trial : callable(part, settings) -> float, optional
        Infers the trial's recording ``part`` and returns its seconds (default: timed with
        :func:`time.perf_counter` in this process; a test passes its own).

    Returns
    -------
    RunEstimate or None
        None when there is nothing to run, when the segments are too short for a trial to be
        a small share of them (fewer than 4 times its scans), or when the trial fails (the
        segments' own errors are then reported as they run).
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    settings = settings or LineSettings()
    plan = _plan(recording, settings)
    todo = list(range(plan.n_segments)) if segments is None else [int(k) for k in segments]
    if not todo:
        return None
    scans = (plan.last - plan.first + 1)[todo].astype(float)
    x = recording["x"].values
    spacing = float(x[-1] - x[0]) / (x.size - 1)
    n_trial = int(min(scans[0], round(TRIAL_LENGTH / spacing) + 1))
    if scans.sum() < _TRIAL_SHARE * n_trial:
        return None
    first = plan.first[todo[0]]
    a, b = np.array([first]), np.array([first + n_trial - 1])
    trial_plan = SegmentPlan(a, b, a, b)
    try:
        seconds = float((time_trial or _time_trial)(segment_recording(recording, trial_plan, 0), settings))
    except Exception:
        return None
    free = np.zeros(workers)
    for n in scans:  # each segment to the worker free first, in the order submitted
        free[np.argmin(free)] += seconds * (n / n_trial) ** TIME_EXPONENT
    return RunEstimate(float(free.max()), workers, f"a {seconds:.1f} s trial of {(n_trial - 1) * spacing:.0f} m")


def _cluster_threads(client) -> dict:
    """The parts each worker of a cluster runs side by side: its threads, by address."""
    try:
        return {address: max(1, int(n)) for address, n in client.nthreads().items()}
    except Exception:  # a client that cannot say
        return {}


def _cluster_trial(client, threads: dict):
    """A ``time_trial`` for :func:`estimate_line_time` run on every thread of the cluster at once: the mean of their
    times, which counts what segments side by side cost each other (shared memory and caches)."""

    def time_trial(part: xr.Dataset, settings: LineSettings) -> float:
        futures = [client.submit(_time_trial, part, settings, workers=[address], allow_other_workers=False,
                                 pure=False) for address, n in threads.items() for _ in range(n)]
        return float(np.mean(client.gather(futures)))

    return time_trial


def _infer_segment_guarded(recording, settings, plan, k) -> dict:
    try:
        return infer_segment(recording, settings, plan, k)
    except Exception as exc:  # a bad segment is recorded as failed; the others go on
        return {"status": "failed", "error": f"{type(exc).__name__}: {exc}"}


def line_fingerprint(recording: xr.Dataset, settings: LineSettings) -> str:
    """The fingerprint a line store of ``recording`` inferred with ``settings`` carries (its ``fingerprint`` attr),
    which a resumed run must match.

    It takes the recording's positions, times and channels and the settings the segments depend on: not those of
    the stitching alone (``align_comb``), and the channels stacked only when they are fewer than the recording
    holds (every one, the default, leaves the fingerprint as it was before the setting).
    """
    h = hashlib.sha256()
    # the other channels only where the recording has them: a store of the bounce alone keeps its fingerprint
    for name in ("x", "time", *recording_channels(recording)):
        h.update(np.ascontiguousarray(recording[name].values, dtype=np.float64).tobytes())
    inference = {k: v for k, v in settings.to_attrs().items() if k not in _STITCHING_SETTINGS}
    stacked = segment_channels(recording, settings)
    if stacked != recording_channels(recording):  # fewer than every channel held changes the segments' results
        inference["channels"] = stacked
    if "logger" in recording.attrs:  # its filter changes every segment's result (none: the fingerprint as before)
        h.update(str(recording.attrs["logger"]).encode())
    h.update(json.dumps(inference, sort_keys=True).encode())
    return h.hexdigest()[:16]


def _check_recording(recording) -> None:
    if not is_recording(recording):
        raise ValueError("a line is inferred from a recording (railmc.read_recording), not from a simulation")


def _template(recording: xr.Dataset, settings: LineSettings, plan: SegmentPlan, truth=None,
              defects=None) -> xr.Dataset:
    n, m = plan.n_segments, plan.max_scans
    schema = line_schema(settings.samples)
    # the recording's DataArrays, and (dims, values, attrs) tuples of the variables made here
    recorded: dict[str, Any] = {name: recording[name].drop_vars([c for c in recording[name].coords if c != "scan"])
                for name in (*recording_channels(recording), "speed") if name in recording}
    if truth is not None:
        truth = np.asarray(truth, dtype=float)
        if truth.shape != (recording.sizes["scan"],):
            raise ValueError(f"truth must give the actual elevation (m) at each of the recording's "
                             f"{recording.sizes['scan']} scans, got shape {truth.shape}")
        recorded["actual_profile"] = ("scan", truth, {"units": "m", "long_name": "actual rail elevation"})
    coords = {"scan": recording["scan"].values, "x": recording["x"], "time": recording["time"],
              "segment": np.arange(n), "offset": np.arange(m)}
    sizes = {"segment": n, "offset": m, "sample": settings.samples}
    if settings.samples:
        coords["sample"] = np.arange(settings.samples)
    plan_values = {"segment_first_scan": plan.first, "segment_last_scan": plan.last,
                   "keep_first_scan": plan.keep_first, "keep_last_scan": plan.keep_last}
    data = dict(recorded)  # the recording's variables keep the attributes they were read with
    data.update({name: ("segment", values, LINE.variables[name].attrs()) for name, values in plan_values.items()})
    # the draws (samples times the segments' elevations) lazily: written chunk by chunk, never held whole
    data.update({name: schema.empty(name, sizes, lazy=name == "segment_profile_samples")
                 for name in schema.record_names()})
    ds = xr.Dataset(data, coords=coords)
    ds.attrs.update(settings.to_attrs())
    ds.attrs.update({f"recording_{k}" if not k.startswith("recording") else k: v for k, v in recording.attrs.items()
                     if isinstance(v, (str, int, float))})
    ds.attrs.update({LINE.version_attr: LINE.version}, fingerprint=line_fingerprint(recording, settings),
                    provenance=json.dumps(provenance()))
    if defects is not None:
        ds.attrs["defects"] = json.dumps(list(defects))
    channels = segment_channels(recording, settings)
    if channels != ["bogie_acceleration"]:  # each segment stacks them (the survey's observability reads them)
        ds.attrs["channels"] = ",".join(channels)
    return ds


def _create(path: Path, template: xr.Dataset, overwrite: bool) -> None:
    encoding = line_schema(template.sizes.get("sample", 0)).encoding(template.sizes)
    with atomic_output(path, overwrite=overwrite) as target:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", category=UserWarning)
            template.to_zarr(target, encoding=encoding, consolidated=False, zarr_format=ZARR_FORMAT)


def _set_stitching(path: Path, existing: xr.Dataset, template: xr.Dataset) -> None:
    """A resumed store's stitching settings set to the run's (they are not in its fingerprint)."""
    changed = {k: template.attrs[k] for k in _STITCHING_SETTINGS if existing.attrs.get(k) != template.attrs[k]}
    if changed:
        import zarr

        zarr.open_group(str(path), mode="r+").attrs.update(changed)


def _texts(values) -> np.ndarray:
    return np.array([str(v) for v in np.asarray(values).ravel()], dtype=object)


def open_line(path) -> xr.Dataset:
    """A line store (lazily), refused if it is not one or of another version."""
    path = Path(path)
    if not path.exists():
        raise StoreError(f"no line store at {path}")
    try:
        ds = xr.open_zarr(path, consolidated=False, chunks=None)
    except Exception as exc:
        raise StoreError(f"{path} is not a railmc line store ({type(exc).__name__}: {exc})") from None
    LINE.check_version(ds, str(path))
    return ds


def line_profile(store) -> xr.Dataset:
    """The stitched line over ``x``: ``inferred_profile`` and ``inferred_profile_std`` (m, NaN where not inferred).

    ``store`` is a line store's path or the Dataset :func:`open_line` gives. Each segment
    gives the scans ``keep_first_scan .. keep_last_scan``, but for the first
    :data:`BLEND_SHARE` of the overlap there, where the previous segment's estimate is
    blended into it by a raised cosine (both segments are past their settling and short of
    their end there); a segment not ok leaves its scans NaN. The attr
    ``noise_level_estimate`` is the median of the ok segments' (a fraction of the signal's
    std), which the survey's observability line assumes.

    When the store's ``align_comb`` attr is true (a store without it: true), each segment's
    estimate is first moved by its error at the axle comb's wavelengths, which the bogie's
    bounce does not see and each segment's prior fills on its own, as the differences of
    consecutive ok segments in their overlaps (past the later one's settling) give it
    (:func:`railmc.inference.comb.comb_corrections`, with the store's vehicle's axle spacing).
    Channels that see the comb themselves (:func:`railmc.inference.comb.blind_to_comb`: a
    recording with axle boxes or a bogie's pitch) are not aligned. The attrs
    ``comb_alignment`` (``"map"``, or ``"none"`` when not aligned or no overlap could be used),
    ``comb_sigma_difference`` and ``comb_sigma_segment`` (m; NaN when none)
    and ``comb_overlaps`` say what was done. ``inferred_profile_std`` is the segments' as they
    give it: it does not count the alignment.

    A store with posterior draws (``LineSettings.samples``) gives ``inferred_profile_samples``
    over (``sample``, ``x``) (m): each draw stitched as the mean is, moved by the mean's comb
    correction, and the attr ``samples``.
    """
    ds = open_line(store) if not isinstance(store, xr.Dataset) else store
    status = _texts(ds["status"].values)
    first, last, keep_first, keep_last = (ds[v].values for v in ("segment_first_scan", "segment_last_scan",
                                                                 "keep_first_scan", "keep_last_scan"))
    rows = np.asarray(ds["segment_profile"].values, dtype=float)
    rows_std = ds["segment_profile_std"].values
    x = ds["x"].values
    channels = line_channels(ds)
    alignment = _comb_alignment(ds, x, rows, status, blind_to_comb(channels))
    if alignment is not None and alignment.overlaps:
        rows = rows.copy()
        for j in map(int, np.flatnonzero(status == "ok")):
            n = int(last[j] - first[j]) + 1
            rows[j, :n] -= alignment.correction(j, x[int(first[j]):int(last[j]) + 1])
    blend = float(ds.attrs.get("overlap", 0.0)) * BLEND_SHARE
    stitch = _Stitching(status, first, last, keep_first, keep_last, x, blend)
    profile, std = stitch(rows), stitch(rows_std)
    out = xr.Dataset(
        {"inferred_profile": ("x", profile, {"units": "m", "long_name": "inferred rail elevation"}),
         "inferred_profile_std": ("x", std, {"units": "m", "long_name": "posterior standard deviation"})},
        coords={"x": ("x", ds["x"].values, ds["x"].attrs), "time": ("x", ds["time"].values, ds["time"].attrs)},
        attrs={k: v for k, v in ds.attrs.items() if k != "provenance"})
    if "segment_profile_samples" in ds:
        # each draw stitched as the mean is, moved by the mean's comb correction (a draw is the mean plus the
        # posterior's deviation, whose comb error the overlaps do not align)
        drawn = np.asarray(ds["segment_profile_samples"].values, dtype=float)
        if alignment is not None and alignment.overlaps:
            drawn = drawn - (np.asarray(ds["segment_profile"].values, dtype=float) - rows)[:, None, :]
        out["inferred_profile_samples"] = (("sample", "x"), np.stack([stitch(drawn[:, j])
                                                                      for j in range(drawn.shape[1])]),
                                           {"units": "m", "long_name": "posterior draws of the rail elevation"})
        out.attrs["samples"] = int(drawn.shape[1])
    for name in ("speed", "actual_profile"):
        if name in ds:
            out[name] = ("x", ds[name].values, ds[name].attrs)
    try:
        out.attrs["git_commit"] = str(json.loads(ds.attrs.get("provenance", "{}")).get("git_commit") or "")
    except ValueError:
        out.attrs["git_commit"] = ""
    if "noise_level_estimate" in ds and (status == "ok").any():  # the survey's noise of its observability
        noise = np.asarray(ds["noise_level_estimate"].values, dtype=float)[status == "ok"]
        if np.isfinite(noise).any():
            out.attrs["noise_level_estimate"] = float(np.nanmedian(noise))
    out.attrs["segments_ok"] = int((status == "ok").sum())
    out.attrs["segments"] = int(status.size)
    out.attrs["align_comb"] = _align_comb(ds)
    out.attrs["channels"] = ",".join(channels)
    if ds.attrs.get("recording_logger"):  # the recording path every segment modelled (survey_report says it)
        out.attrs["logger"] = ds.attrs["recording_logger"]
    out.attrs["comb_blind"] = int(blind_to_comb(channels))  # 0: the channels see the comb, none aligned
    out.attrs.update(comb_alignment=alignment.method if alignment is not None else "none",
                     comb_sigma_difference=alignment.sigma_difference if alignment is not None else math.nan,
                     comb_sigma_segment=alignment.sigma_segment if alignment is not None else math.nan,
                     comb_overlaps=alignment.overlaps if alignment is not None else 0)
    out.attrs.update(_convergence_attrs(ds, status))
    return out


@dataclass(frozen=True)
class _Stitching:
    """How :func:`line_profile` stitches rows over (segment, offset) into one series over the line's scans: each ok
    segment's kept scans, the previous one's blended in over the first ``blend`` metres by a raised cosine."""

    status: np.ndarray
    first: np.ndarray
    last: np.ndarray
    keep_first: np.ndarray
    keep_last: np.ndarray
    x: np.ndarray
    blend: float

    def __call__(self, rows: np.ndarray) -> np.ndarray:
        status, first, last, x = self.status, self.first, self.last, self.x
        out = np.full(x.size, np.nan)
        for k in range(status.size):
            if status[k] != "ok":
                continue
            a, b = int(self.keep_first[k]), int(self.keep_last[k])
            out[a:b + 1] = rows[k, a - first[k]:b - first[k] + 1]
            if k == 0 or status[k - 1] != "ok" or self.blend <= 0:
                continue
            # from the previous segment to this one gradually: their levels differ (an unknown start leaves the
            # level and the longest waves to each segment's prior), and a step would read as a short wave
            end = min(b, int(last[k - 1]), int(np.searchsorted(x, x[a] + self.blend)) - 1)
            if end <= a:
                continue
            w = 0.5 * (1.0 - np.cos(np.pi * (x[a:end + 1] - x[a]) / (x[end] - x[a] if end > a else 1.0)))
            before = rows[k - 1, a - first[k - 1]:end - first[k - 1] + 1]
            here = out[a:end + 1]
            mixed = (1.0 - w) * before + w * here
            out[a:end + 1] = np.where(np.isfinite(mixed), mixed, here)
        return out


def line_channels(ds: xr.Dataset) -> list[str]:
    """The channels a line store's segments stack (its ``channels`` attr; a store without it: the bounce alone)."""
    return [c for c in str(ds.attrs.get("channels", "bogie_acceleration")).split(",") if c]


def _align_comb(ds: xr.Dataset) -> bool:
    """Whether a line store's stitching aligns the axle comb (a store made before the setting: yes)."""
    return bool(ds.attrs.get("align_comb", True))


def _comb_alignment(ds: xr.Dataset, x: np.ndarray, rows: np.ndarray, status: np.ndarray,
                    blind: bool) -> CombAlignment | None:
    """The segments' comb errors (:func:`~railmc.inference.comb.comb_corrections`), or None when not aligned (turned
    off, no segment ok, or channels that are not ``blind`` to the comb)."""
    ok = status == "ok"
    if not _align_comb(ds) or not ok.any() or not blind:
        return None
    first, last = (np.asarray(ds[v].values, dtype=np.int64) for v in ("segment_first_scan", "segment_last_scan"))
    settling = float(ds.attrs.get("settling_length", 0.0))
    usable = np.searchsorted(x, x[first] + settling - POSITION_TOLERANCE).astype(np.int64)
    vehicle = VehicleParams.from_dict(json.loads(ds.attrs["vehicle"])) if "vehicle" in ds.attrs else VehicleParams()
    return comb_corrections(x, rows, first, last, usable, vehicle.Lb, ok=ok)


def _convergence_attrs(ds: xr.Dataset, status: np.ndarray) -> dict:
    """How the ok segments' solves ended: ``segments_converged`` (a count), and ``segments_stopped_short`` and
    ``segments_convergence_unknown`` naming the others (``"<k> (<from>-<to> m)"``, joined by ``"; "``; "" for none)."""
    ok = status == "ok"
    converged = np.asarray(ds["converged"].values, dtype=float) if "converged" in ds else np.full(status.size, np.nan)
    x = np.asarray(ds["x"].values, dtype=float)
    first, last = (np.asarray(ds[v].values) for v in ("segment_first_scan", "segment_last_scan"))

    def named(mask):
        return "; ".join(f"{k} ({x[first[k]]:.0f}-{x[last[k]]:.0f} m)" for k in np.flatnonzero(mask))

    return {"segments_converged": int((ok & (converged == 1)).sum()),
            "segments_stopped_short": named(ok & (converged == 0)),
            "segments_convergence_unknown": named(ok & np.isnan(converged))}


@dataclass
class LineRun:
    """What :func:`infer_line` did: the store, the segments run and the failed ones (index -> error)."""

    path: Path
    ran: list = field(default_factory=list)
    failed: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)
    wall_time: float = 0.0
    startup_time: float = 0.0  #: the cluster's start and the store's creation (s)
    compute_time: float = 0.0  #: from the first segment's submission to the last one's write (s)
    dashboard: str | None = None
    #: the recording's plausibility checks (None when skipped)
    plausibility: Any = None

    @property
    def ok(self) -> bool:
        return not self.failed


def infer_line(recording: xr.Dataset, out, *, settings: LineSettings | None = None, client=None,
               scheduler: str | None = None, workers: int | None = None, resume: bool = False,
               overwrite: bool = False, progress: Progress | None = None, on_start=None,
               connect_timeout: float = CONNECT_TIMEOUT, truth=None, defects=None,
               plausibility: str = "check") -> LineRun:
    """Infer a long recording segment by segment on Dask into a line store (see the module's documentation).

    Parameters
    ----------
    recording : xarray.Dataset
        From :func:`railmc.read_recording`.
    out : path
        The line store (``.zarr``); an existing one is refused unless ``resume`` (run the
        segments not yet ok; the same recording and settings) or ``overwrite``.
    settings : LineSettings, optional
    client, scheduler, workers, connect_timeout
        The cluster, as for :func:`railmc.run_study`.
    progress : Progress, optional
        ``progress(done, failed, total)`` after each segment (:data:`railmc.studies.progress.Progress`), and
        ``progress(0, 0, total)`` once the segments are about to be submitted. A progress with an
        ``estimate`` attribute (:func:`~railmc.studies.progress.wants_estimate`: a
        :class:`~railmc.studies.progress.ProgressLog`, the command line's bar) is first given the
        run's estimated time (:func:`estimate_line_time`, its trial run on every worker of the
        cluster at once, a few seconds) or None; another is given none, and no trial runs.
    on_start : callable(dashboard_link), optional
    truth : (n_scans,) array, optional
        The actual elevation (m) at every scan (a simulated line), kept in the store as
        ``actual_profile`` for the survey to score the inference against.
    defects : list of dict, optional
        Isolated defects of a simulated line (``kind``, ``start``, ``length``, ``amplitude``
        in m), kept in the store's attrs.
    plausibility : {"check", "accept", "skip"}
        The recording's plausibility (:func:`railmc.check_plausibility`, with the settings'
        vehicle and track), checked before the cluster starts: ``"check"`` refuses it on an
        error (:class:`~railmc.errors.PlausibilityError`), ``"accept"`` infers it all the
        same, ``"skip"`` does not check. Each warning (and each error accepted) is issued as a
        :class:`~railmc.errors.PlausibilityWarning`; the mode and the findings are kept in the
        store's attrs (``plausibility``, ``plausibility_findings``), which the survey repeats.
    """
    _check_recording(recording)
    settings = settings or LineSettings()
    segment_channels(recording, settings)  # a channel the recording lacks, refused before anything runs
    path = Path(out)
    check_workers(workers)
    check_line_target(path, resume, overwrite)
    report = check_line_plausibility(recording, settings, plausibility)
    plan = _plan(recording, settings)
    check_line_memory(recording, plan, _local_copies(client, scheduler, workers), settings.samples)
    template = _template(recording, settings, plan, truth, defects)
    template.attrs.update(plausibility_attrs(report, plausibility))
    todo = list(range(plan.n_segments))
    if resume:
        existing = open_line(path)
        if existing.attrs.get("fingerprint") != template.attrs["fingerprint"]:
            raise StoreError(f"{path} holds another line (another recording or other settings): it cannot be "
                             "resumed with these; replace it with --overwrite")
        status = _texts(existing["status"].values)
        todo = [k for k in todo if status[k] != "ok"]
    run = LineRun(path, plausibility=report)
    t0 = time.perf_counter()
    with client_for(client, scheduler, workers, connect_timeout) as c:
        run.dashboard = getattr(c, "dashboard_link", None)
        if on_start is not None:
            on_start(run.dashboard)
        with _store.store_lock(path, take_over_stale=resume or overwrite) as stale:
            if stale is not None:
                run.notes.append(f"took over the stale lock of {stale.describe()}")
            if not resume:
                _create(path, template, overwrite)
            else:
                _set_stitching(path, existing, template)
            if not todo:
                run.wall_time = time.perf_counter() - t0
                return run
            writer = RecordWriter(path, line_schema(settings.samples))
            t_submit = time.perf_counter()
            run.startup_time = t_submit - t0
            if wants_estimate(progress):  # the trial only when its estimate is said
                threads = _cluster_threads(c)
                progress.estimate = estimate_line_time(recording, settings, max(1, sum(threads.values())),
                                                       segments=todo, time_trial=_cluster_trial(c, threads))
            shared = scatter(c, recording, settings, plan)
            if progress is not None:
                progress(0, 0, len(todo))
            for done, (i, record) in enumerate(map_parts(c, _infer_segment_guarded, shared, todo,
                                                         key=f"railmc-segment-{template.attrs['fingerprint']}"), 1):
                k = todo[i]
                if isinstance(record, BaseException):
                    record = {"status": "failed", "error": f"{type(record).__name__}: {record}"}
                if record["status"] != "ok":
                    run.failed[k] = record["error"]
                writer.write(k, record)
                run.ran.append(k)
                if progress is not None:
                    progress(done, len(run.failed), len(todo))
            run.compute_time = time.perf_counter() - t_submit
    run.wall_time = time.perf_counter() - t0
    return run


def check_line_plausibility(recording: xr.Dataset, settings: LineSettings, plausibility: str = "check"):
    """The recording's plausibility checks as :func:`infer_line` runs them (its ``plausibility``): the report, or
    None when skipped; an error refused unless accepted, every finding left issued a warning."""
    if plausibility not in PLAUSIBILITY_MODES:
        raise ValueError(f"plausibility must be one of {PLAUSIBILITY_MODES}, got {plausibility!r}")
    if plausibility == "skip":
        return None
    report = check_plausibility(recording, settings.vehicle, settings.track)
    if plausibility == "check":
        report.raise_errors()
    for finding in report.findings:
        warnings.warn(f"{report.source}: {finding.message}", PlausibilityWarning, stacklevel=3)
    return report


def _plan(recording: xr.Dataset, settings: LineSettings) -> SegmentPlan:
    # LineSettings.__post_init__ resolved None to the start's settling and the overlap to twice the settling
    assert settings.overlap is not None and settings.settling is not None
    return plan_segments(recording["x"].values, settings.segment_length, settings.overlap, settings.settling)


def _local_copies(client, scheduler, workers) -> int:
    """The recording's copies on this machine's workers: one per local worker (each is sent the recording)."""
    return 0 if client is not None or scheduler else local_workers(workers)


def check_line_memory(recording: xr.Dataset, plan: SegmentPlan, copies: int = 0, samples: int = 0) -> None:
    """Refuse (ValueError) a line whose store template and recording copies exceed this machine's free memory.

    The template holds each segment's profile and its std over the longest segment's scans
    (8 bytes each) and four variables over the line's scans; ``copies`` more recordings are
    held by local workers; with ``samples`` posterior draws per segment, the stitched line
    (:func:`line_profile`) holds that many more profiles over the line's scans (the store's
    draws are written chunk by chunk, one segment each, never held whole). Checked before
    the template is allocated (:func:`railmc.resources.check_memory`).
    """
    from ..resources import check_memory

    n_bytes = 8.0 * (2 * plan.n_segments * plan.max_scans + 4 * recording.sizes["scan"]) + copies * recording.nbytes
    n_bytes += 8.0 * samples * recording.sizes["scan"]  # the stitched draws (line_profile) over the line's scans
    x = recording["x"].values
    check_memory(n_bytes, f"a line of {(x[-1] - x[0]) / 1e3:.6g} km in {plan.n_segments} segments")


def piece_path(out, k: int) -> Path:
    """The line store of piece ``k`` of a recording cut at its gaps: ``LINE.zarr`` -> ``LINE_piece<k>.zarr``."""
    out = Path(out)
    return out.with_name(f"{out.stem}_piece{int(k)}{out.suffix}")


def infer_pieces(pieces, out, *, settings: LineSettings | None = None, client=None, scheduler: str | None = None,
                 workers: int | None = None, resume: bool = False, overwrite: bool = False,
                 progress: Progress | None = None, on_start=None, connect_timeout: float = CONNECT_TIMEOUT,
                 plausibility: str = "check") -> list[LineRun]:
    """Infer the pieces of a recording cut at its gaps, each a line of its own, into ``piece_path(out, k)``.

    Parameters
    ----------
    pieces : list of xarray.Dataset
        From :func:`railmc.read_recording` with ``split_at_gaps=True`` (or some of them):
        piece ``k`` (its ``piece`` attr) goes into :func:`piece_path` ``(out, k)``.
    out : path
        The line store the pieces' stores are named after (``.zarr``; not itself written).
    settings, client, scheduler, workers, connect_timeout, overwrite, on_start, plausibility
        As for :func:`infer_line`; one cluster runs every piece, and every piece's
        plausibility is checked before it starts.
    resume : bool
        Resume the pieces whose stores exist, and create the others (a run stopped between
        two pieces); the first piece's store must exist.
    progress : Progress, optional
        ``progress(done, failed, total)`` over the segments of every piece.

    Returns
    -------
    list of LineRun
        One per piece, in the order given. Every piece's store path, its recording and the
        memory of its line are checked before the cluster starts.
    """
    pieces = list(pieces)
    if not pieces:
        raise ValueError("no pieces to infer")
    settings = settings or LineSettings()
    check_workers(workers)
    indices = []
    for recording in pieces:
        _check_recording(recording)
        segment_channels(recording, settings)
        if "piece" not in recording.attrs:
            raise ValueError("pieces must be those of railmc.read_recording(..., split_at_gaps=True): a piece has no "
                             "'piece' attr")
        indices.append(int(recording.attrs["piece"]))
    if len(set(indices)) != len(indices):
        raise ValueError(f"pieces given twice: {indices}")
    paths = [piece_path(out, k) for k in indices]
    resumed = [resume and (i == 0 or path.exists()) for i, path in enumerate(paths)]
    plans = []
    for recording, path, again in zip(pieces, paths, resumed):
        check_line_target(path, again, overwrite)
        plans.append(_plan(recording, settings))
    copies = _local_copies(client, scheduler, workers)
    for recording, plan in zip(pieces, plans):
        check_line_memory(recording, plan, copies, settings.samples)
        check_line_plausibility(recording, settings, plausibility)
    total = sum(plan.n_segments for plan in plans)
    runs: list[LineRun] = []
    with client_for(client, scheduler, workers, connect_timeout) as c:
        if on_start is not None:
            on_start(getattr(c, "dashboard_link", None))
        before = failed = 0
        for recording, path, again, plan in zip(pieces, paths, resumed, plans):
            def piece_progress(done, bad, todo, _before=before, _failed=failed, _n=plan.n_segments):
                if progress is not None:
                    progress(_before + _n - todo + done, _failed + bad, total)

            with warnings.catch_warnings():
                warnings.simplefilter("ignore", PlausibilityWarning)  # issued once, before the cluster started
                run = infer_line(recording, path, settings=settings, client=c, resume=again, overwrite=overwrite,
                                 progress=piece_progress, plausibility=plausibility)
            runs.append(run)
            before += plan.n_segments
            failed += len(run.failed)
    return runs


def check_line_target(path: Path, resume: bool, overwrite: bool) -> None:
    """Refuse, before any work, a line store path that would lose data or could not be resumed.

    As :func:`railmc.studies.store.check_target`; ``--overwrite`` replaces only a line store.
    """
    _store.check_target(path, resume, overwrite, kind="line store", replaceable=_check_line_store)


def _check_line_store(path) -> None:
    """Refuse to replace ``path`` unless it is a line store (of any version: an older one is inferred again)."""
    path = Path(path)
    try:
        ds = xr.open_zarr(path, consolidated=False)
    except Exception as exc:
        raise StoreError(f"{path} is not a railmc line store ({type(exc).__name__}: {exc})") from None
    LINE.version_of(ds, str(path))
