"""``infer()``: the one validated entry of every inference method.

It checks the measurement and the believed model, lays the model on the measurement's
scan grid and hands the problem to one ``_solve_<method>`` function per method (the
paper's Cross Entropy today), then returns one output contract for every method: the
inferred profile on the measurement's scans, the measured signal and, when the actual
profile is known, the errors of :func:`railmc.profile_errors`.
"""
from __future__ import annotations


import dataclasses
import json
import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np
import xarray as xr

from ..model.coupled import VTIModel
from ..model.layout import RunLayout
from ..model.vehicle import CHANNELS
from ..params import ENDS, METHODS, CEParams, LSParams, SimulationParams, check_fraction
from ..seeding import as_generator
from ..simulation import params_attrs, params_from_attrs, resolve_params
from .ce import EVALUATORS, cross_entropy
from .least_squares import check_regularisation, least_squares
from .response import RecordResponse
from .metrics import profile_errors
from .uncertainty import PROPERTY_OWNER, check_properties, with_properties

__all__ = ["METHODS", "METHOD_OPTIONS", "LS_CHANNEL", "SETTLING_LENGTH", "RECORDING_LEAD_IN", "MIN_INFERRED_LENGTH",
           "InferenceProblem", "samples_at_steps",
           "is_recording", "check_method_options", "infer"]

_REQUIRED = ("bogie_acceleration",)
#: The channel of the paper's sensor, the default of least squares.
LS_CHANNEL = "bogie_acceleration"
_REQUIRED_ATTRS = ("sim", "profile_length", "profile_start", "first_profile_scan", "last_profile_scan")
#: The stretch (m) at a recording's start reported as not inferred by default: the believed model starts
#: from rest on level track there while the train was running on rough track.
SETTLING_LENGTH = 60.0
#: A recording must run on this far (m) past its settling: D1's longest wave, and room for the weight's search.
MIN_INFERRED_LENGTH = 25.0
#: The data of a recording's first metres are brought in over this length (m, a raised cosine from 0): there
#: the believed start (at rest on level track) is wrong by far more than the noise.
START_TAPER = 20.0
#: Track (m) the believed model of a recording lays behind its rear wheel at the first scan, so that the
#: free end of the meshed track lies far from the car.
RECORDING_LEAD_IN = 25.0


def is_recording(measured) -> bool:
    """Whether a measurement is a recording (:func:`railmc.read_recording`): it starts anywhere, in motion."""
    return isinstance(measured, xr.Dataset) and measured.attrs.get("start") == "unknown"


@dataclass
class InferenceProblem:
    """A measurement laid on the believed model: what every method solves."""

    model: VTIModel
    acceleration: np.ndarray  #: measured leading-bogie acceleration at every scan (m/s^2)
    first: int  #: first scan of the inferred section
    last: int  #: last scan of the inferred section
    #: a recording's weight of each datum from scan ``first`` (None: all 1)
    row_weight: np.ndarray | None = None
    #: whether the measurement is a recording: then the problem's scans are the model's time steps
    recording: bool = False

    @classmethod
    def from_measurement(cls, measured: xr.Dataset, vehicle=None, track=None, contact=None,
                         sim: SimulationParams | None = None) -> "InferenceProblem":
        """A measurement (a :func:`railmc.simulate` output) laid on the believed model (by default its own)."""
        _check_measured(measured)
        return _problem(measured, vehicle, track, contact, sim)

    def record_response(self, channels=(LS_CHANNEL,), ends: str = "open") -> RecordResponse:
        """The affine response ``a0 + G x`` that least squares inverts (:mod:`railmc.inference.response`).

        ``ends="open"``: the unknowns are every elevation the leading wheel meets from the
        section's start to the record's end, and the data every scan from the section's
        start, so that what the wheels see after the section counts without being assumed;
        ``"known"``: the unknowns stop at the section's end (the lead-out after it is known
        and flat), the data still run to the record's end.
        """
        if ends not in ENDS:
            raise ValueError(f"ends must be one of {ENDS}, got {ends!r}")
        if self.recording:
            if ends != "open":
                raise ValueError("a recording's ends are open: nothing is known beyond it (ends='open')")
            if tuple(channels) != (LS_CHANNEL,):
                raise ValueError(f"a recording has one channel, {LS_CHANNEL!r}")
            return RecordResponse(self.model, np.zeros(self.acceleration.size), self.first, self.last, self.last,
                                  tuple(channels), self.row_weight)
        n_scans = self.acceleration.size
        data_last = n_scans - 1
        last_unknown = data_last if ends == "open" else self.last
        return RecordResponse(self.model, np.zeros(n_scans), self.first, last_unknown, data_last, tuple(channels))


def _check_measured(measured) -> None:
    if not isinstance(measured, xr.Dataset):
        raise TypeError(f"measured must be an xarray.Dataset, got {type(measured).__name__}")
    missing = [v for v in _REQUIRED if v not in measured] + [c for c in ("x",) if c not in measured.coords]
    missing += [a for a in _REQUIRED_ATTRS if a not in measured.attrs]
    if missing:
        raise ValueError(f"measured dataset lacks {missing}: pass the output of railmc.simulate "
                         "(with railmc.add_noise for a noisy measurement)")
    a = measured["bogie_acceleration"]
    if a.dims != ("scan",):
        raise ValueError(f"bogie_acceleration must be over dim 'scan', got {a.dims}")
    bad = int(np.count_nonzero(~np.isfinite(a.values)))
    if bad:
        raise ValueError(f"bogie_acceleration has {bad} non-finite value(s)")


def _check_recording(measured) -> None:
    if not isinstance(measured, xr.Dataset):
        raise TypeError(f"measured must be an xarray.Dataset, got {type(measured).__name__}")
    missing = [v for v in _REQUIRED if v not in measured] + [c for c in ("x", "time") if c not in measured.coords]
    if missing:
        raise ValueError(f"recording lacks {missing}: read it with railmc.read_recording")
    for name in ("bogie_acceleration", "x", "time"):
        values = measured[name]
        if values.dims != ("scan",):
            raise ValueError(f"{name} must be over dim 'scan', got {values.dims}")
        bad = int(np.count_nonzero(~np.isfinite(values.values)))
        if bad:
            raise ValueError(f"{name} has {bad} non-finite value(s)")
    if measured.sizes["scan"] < 16:
        raise ValueError(f"the recording has {measured.sizes['scan']} scans: too short to infer")
    if not np.all(np.diff(measured["time"].values) > 0):
        raise ValueError("the recording's time must increase from scan to scan")


def samples_at_steps(t, a, steps) -> np.ndarray:
    """A logger's samples ``a`` at times ``t`` read at the model's time steps ``steps`` (s).

    Samples that fall on the steps (a logger at the model's rate) are taken as they are;
    otherwise a cubic spline in time (:func:`railmc.recording.resample_in_time`), after the
    recording's anti-alias low-pass at :data:`railmc.recording.ANTI_ALIAS_FRACTION` of the
    steps' Nyquist rate when the logger samples faster than the model steps.
    """
    from ..recording import ANTI_ALIAS_FRACTION, resample_in_time

    t, a, steps = (np.asarray(v, dtype=float) for v in (t, a, steps))
    dt = steps[1] - steps[0] if steps.size > 1 else 1.0
    index = np.rint((steps - t[0]) / dt).astype(np.int64)
    if (steps.size <= t.size and index[-1] < t.size and np.allclose(np.diff(t), dt, rtol=1e-9, atol=0)
            and np.allclose(t[index], steps, rtol=0, atol=1e-9 * dt)):
        return a[index].copy()
    faster = float(np.median(np.diff(t))) < dt
    return resample_in_time(t, a, steps, ANTI_ALIAS_FRACTION * 0.5 / dt if faster else None)[0]


def _recording_problem(measured, vehicle, track, contact, sim, sleeper_phase: float = 0.0) -> InferenceProblem:
    """A recording laid on the believed model: the model runs in steps of ``sim.dt`` as the recording moves.

    The problem's scans are the model's time steps, and its profile grid the leading wheel's
    positions at them; the data are the logger's samples read at the steps
    (:func:`samples_at_steps`). ``sleeper_phase`` (m, in ``[0, Ls)``) is where the first
    sleeper lies after the recording's first sample.
    """
    if sim is not None and not isinstance(sim, SimulationParams):
        raise TypeError(f"sim must be a SimulationParams or None, got {type(sim).__name__}")
    if sim is not None and sim.varies:
        raise ValueError("sim.speed must not be a SpeedProfile for a recording: the recording gives the motion")
    vehicle, track, contact, sim = resolve_params(vehicle, track, contact, sim)
    if "sample_time" in measured:
        t = measured["sample_time"].values.astype(float)
        a = measured["sample_acceleration"].values.astype(float)
        x = measured["sample_position"].values.astype(float)
    else:  # a recording given by its scans alone
        t = measured["time"].values.astype(float)
        a = measured["bogie_acceleration"].values.astype(float)
        x = measured["x"].values.astype(float)
    if not (np.all(np.diff(t) > 0) and np.all(np.diff(x) >= 0)):
        raise ValueError("the recording's samples must move forward: time increasing, position not decreasing")
    n_steps = int(math.floor((t[-1] - t[0]) / sim.dt + 1e-9)) + 1
    steps = t[0] + sim.dt * np.arange(n_steps)
    lead = np.interp(steps, t, x) - x[0]
    if not np.all(np.diff(lead) > 0):
        raise ValueError("the recording stands still between two of the model's steps: cut its stops out "
                         "(railmc.read_recording(..., split_at_gaps=True))")
    mean_speed = float(lead[-1] / (steps[-1] - steps[0]))
    spacing = mean_speed * sim.dt
    lead_in = vehicle.length + sim.end_clearance + RECORDING_LEAD_IN
    # sleepers lie at whole bays from the track's start: put the first one sleeper_phase after the first sample
    lead_in += (-(lead_in + sleeper_phase)) % track.Ls
    geometry = dataclasses.replace(sim, speed=mean_speed, lead_in=lead_in, lead_out=sim.end_clearance + 1.0)
    layout = RunLayout.build(float(lead[-1]), vehicle, track, geometry)
    layout = dataclasses.replace(layout, dx=float(spacing)).with_motion(lead, grid=lead)
    model = VTIModel(layout, vehicle, track, contact, dataclasses.replace(sim, speed=mean_speed))
    data = samples_at_steps(t, a, steps)
    first, last = 1, n_steps - 1
    along = lead[first:last + 1]
    row_weight = np.where(along < START_TAPER, 0.5 * (1.0 - np.cos(np.pi * np.clip(along / START_TAPER, 0, 1))), 1.0)
    return InferenceProblem(model, data, first, last, row_weight, recording=True)


def _problem(measured, vehicle, track, contact, sim) -> InferenceProblem:
    if is_recording(measured):
        return _recording_problem(measured, vehicle, track, contact, sim)
    m_vehicle, m_track, m_contact, m_sim = params_from_attrs(measured.attrs)
    vehicle, track, contact, sim = resolve_params(vehicle or m_vehicle, track or m_track,
                                                  contact or m_contact, sim or m_sim)
    if m_sim.varies:
        raise ValueError("the measurement was simulated at a varying speed: write it as a recording "
                         "(railmc.write_recording) and read it back (railmc.read_recording), which puts it on a "
                         "uniform position grid, to infer it")
    if sim.varies or not (math.isclose(sim.dt, m_sim.dt) and math.isclose(sim.speed, m_sim.speed)):
        raise ValueError(f"sim must have the measurement's dt ({m_sim.dt} s) and speed ({m_sim.speed} m/s), "
                         f"got {sim.dt} s and {sim.speed} m/s")
    attrs = measured.attrs
    n_scans = measured.sizes["scan"]
    first, last = int(attrs["first_profile_scan"]), int(attrs["last_profile_scan"])
    if not (0 < first <= last < n_scans):
        raise ValueError(f"measured dataset's profile scans {first}..{last} do not fit its {n_scans} scans")
    x = measured["x"].values
    layout = RunLayout.build(float(attrs["profile_length"]), vehicle, track, sim)
    layout = layout.with_grid(float(x[0] - attrs["profile_start"]), n_scans)
    model = VTIModel(layout, vehicle, track, contact, sim)
    return InferenceProblem(model, measured["bogie_acceleration"].values.astype(float), first, last)


def _solve_ce(problem: InferenceProblem, *, ce: CEParams | None, evaluator: str | None, history: bool,
              seed, progress) -> tuple[np.ndarray, dict, dict]:
    """The paper's phased Cross Entropy: the estimate, per-phase records and attributes."""
    ce = ce if ce is not None else CEParams()
    if not isinstance(ce, CEParams):
        raise TypeError(f"ce must be a CEParams or None, got {type(ce).__name__}")
    evaluator = evaluator or EVALUATORS[0]
    if evaluator not in EVALUATORS:
        raise ValueError(f"evaluator must be one of {EVALUATORS}, got {evaluator!r}")
    if evaluator == "superposition" and problem.model.hertz:
        raise ValueError("evaluator 'superposition' assumes the linear contact law (ContactParams.law = 'linear'); "
                         "with the 'hertz' law use evaluator='brute'")
    first, last, n_scans = problem.first, problem.last, problem.acceleration.size
    if last - first + 1 < ce.window:
        raise ValueError(f"CEParams.window ({ce.window}) is longer than the signal's "
                         f"{last - first + 1} inferred scans")
    if last + ce.lag > n_scans - 1:
        raise ValueError(f"CEParams.lag ({ce.lag}) reaches past the end of the signal")
    rec = cross_entropy(problem.model, problem.acceleration, first, last, ce, evaluator, as_generator(seed),
                        history=history, progress=progress)
    data = {
        "phase_first_scan": ("phase", rec["first"], {"long_name": "first scan of the phase window"}),
        "phase_length": ("phase", rec["length"], {"long_name": "elevations in the phase window"}),
        "phase_iterations": ("phase", rec["iterations"], {"long_name": "CE iterations of the phase"}),
        "phase_max_sigma": ("phase", rec["sigma"], {"units": "mm", "long_name": "largest final sigma of the phase"}),
        "phase_converged": ("phase", rec["converged"],
                            {"long_name": "max sigma fell below the threshold (else capped)"}),
        "phase_wall_time": ("phase", rec["wall"], {"units": "s", "long_name": "wall time of the phase"}),
    }
    if history:
        dims = ("phase", "iteration", "window_index")
        data["mean_history"] = (dims, rec["mean_history"], {"units": "m", "long_name": "CE mean by iteration"})
        data["sigma_history"] = (dims, rec["sigma_history"], {"units": "m", "long_name": "CE sigma by iteration"})
    return rec["estimate"], data, {"ce": json.dumps(ce.to_dict()), "evaluator": evaluator}


def _solve_double_integration(problem: InferenceProblem, *, band) -> tuple[np.ndarray, dict, dict]:
    """The naive baseline: the leading bogie's acceleration band-passed and integrated twice."""
    from .double_integration import double_integration

    sim = problem.model.sim
    profile = double_integration(problem.acceleration, sim.dt, sim.speed, band=band)
    estimate = np.zeros(problem.acceleration.size)
    estimate[problem.first:problem.last + 1] = profile[problem.first:problem.last + 1]
    return estimate, {}, {"band": json.dumps(list(band))}


def _solve_least_squares(problem: InferenceProblem, *, measured: xr.Dataset, channels, regularisation, noise_level,
                         ends, solver, settings, seed, estimate=None, estimate_uncertainty=None,
                         problem_for=None, settling: float = 0.0) -> tuple[np.ndarray, dict, dict]:
    """Regularised least squares over the whole record (:mod:`railmc.inference.least_squares`)."""
    model = problem.model
    if model.hertz:
        raise ValueError("method 'least_squares' assumes the linear contact law (the record's response is then "
                         "affine in the elevations); with ContactParams.law = 'hertz' use method 'ce' with "
                         "evaluator 'brute'")
    channels = list(channels) if channels is not None else [LS_CHANNEL]
    missing = [c for c in channels if c not in measured]
    if missing:
        raise ValueError(f"measured dataset lacks the channel(s) {missing}; it has "
                         f"{[c for c in CHANNELS if c in measured]}")
    if ends not in ENDS:
        raise ValueError(f"ends must be one of {ENDS}, got {ends!r}")
    if noise_level is not None:
        noise_level = check_fraction("noise_level", noise_level)
        if noise_level == 0:
            raise ValueError("noise_level must be > 0: it sets the channels' weights")
    n_scans = problem.acceleration.size

    recording = problem.recording

    def data_for(response):
        if recording:
            data = problem.acceleration[None, response.first:response.data_last + 1]
        else:
            data = np.stack([measured[c].values[response.first:response.data_last + 1].astype(float)
                             for c in channels])
        return response.weigh(data)

    skip = 0
    if recording:
        skip = int(np.searchsorted(problem.model.layout.lead_x, settling)) - problem.first

    if estimate:  # refused before any solve
        if estimate_uncertainty is None:
            raise ValueError("estimate needs estimate_uncertainty: the relative std of the properties' prior")
        estimate_uncertainty = check_fraction("estimate_uncertainty", estimate_uncertainty, high_open=True)

    def solve(problem):
        response = problem.record_response(channels, ends)
        return least_squares(response, data_for(response), regularisation=regularisation, noise_level=noise_level,
                             anchored=not recording, end=ends, solver=solver, settings=settings, seed=seed,
                             search_skip=max(skip, 0))

    result = solve(problem)
    found = None
    if estimate and estimate_uncertainty > 0:
        from .properties import estimate_properties

        found = estimate_properties(problem_for, model.vehicle, model.track, estimate, estimate_uncertainty,
                                    data_for, channels=channels, ends=ends, settings=settings, weight=result.weight)
        problem = problem_for(*with_properties(model.vehicle, model.track, found.names, found.estimate))
        result = solve(problem)
    section = slice(0, problem.last - problem.first + 1)
    profile = np.zeros(n_scans)
    profile[problem.first:problem.last + 1] = result.estimate[section]
    std = np.full(n_scans, np.nan)
    std[problem.first:problem.last + 1] = result.std[section]
    units = [measured[c].attrs.get("units", "") for c in channels]
    out = {
        "inferred_profile_std": ("scan", std, {"units": "m", "long_name": "posterior standard deviation of the "
                                              "inferred elevation"}),
        "regularisation_weight": ((), result.weight, {"units": "m-2 (channels divided by their std)",
                                                      "long_name": "weight lam of the profile's prior"}),
        "channel": ("channel", list(channels), {"long_name": "measured channel stacked in the solve"}),
        "noise_std": ("channel", result.noise_std, {"long_name": "estimated noise std of each channel (its units)",
                                                    "channel_units": " ".join(units)}),
        "noise_level_estimate": ("channel", result.noise_level,
                                 {"units": "1", "long_name": "estimated noise std as a fraction of the channel's std"}),
        "iterations": ((), result.iterations, {"units": "1", "long_name": "conjugate-gradient iterations"}),
    }
    attrs = {"regularisation": regularisation if isinstance(regularisation, str) else float(regularisation),
             "ends": ends, "solver": solver, "channels": " ".join(channels), "ls": json.dumps(settings.to_dict()),
             "converged": int(result.converged)}
    if ends == "known":
        attrs["ends_note"] = ("the lead-out after the section taken as known and flat: an optimistic bound, true of "
                              "a simulation and of no real line")
    if estimate:
        from .uncertainty import property_units

        names = list(estimate)
        believed = [float(getattr(model.vehicle if PROPERTY_OWNER[n] == "vehicle" else model.track, n)) for n in names]
        values = found.estimate if found is not None else np.asarray(believed)
        out["estimated_property"] = ("property", np.asarray(values, dtype=float),
                                     {"long_name": "property estimated with the profile (marginal likelihood)",
                                      "units": "per property: see the units coordinate"})
        out["believed_property"] = ("property", np.asarray(believed, dtype=float),
                                    {"long_name": "believed property value (the prior's mean)"})
        out["property"] = ("property", names)
        out["property_units"] = ("property", property_units(names))
        attrs["estimate_uncertainty"] = float(estimate_uncertainty)
        attrs["estimate_evaluations"] = int(found.evaluations) if found is not None else 0
    return profile, out, attrs


def _is_unset(value, unset) -> bool:
    """Whether an option holds the value that means "not given" (arrays and odd types never do)."""
    try:
        return bool(value == unset) if not isinstance(value, np.ndarray) else False
    except (TypeError, ValueError):
        return False


#: Options of infer() that belong to one method, with the value that means "not given".
METHOD_OPTIONS = {
    "ce": {"ce": None, "evaluator": None, "history": False},
    "least_squares": {"channels": None, "regularisation": "ml", "noise_level": None, "ends": "open",
                      "solver": "cg", "ls": None, "estimate": None, "estimate_uncertainty": None},
    "double_integration": {"band": (1.0, 50.0)},
}


def check_method_options(method: str, given: dict) -> None:
    """Refuse options of :func:`infer` given (not at their "unset" value) that belong to another method."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    for other, options in METHOD_OPTIONS.items():
        if other == method:
            continue
        for name, unset in options.items():
            if name in given and name not in METHOD_OPTIONS[method] and not _is_unset(given[name], unset):
                raise ValueError(f"{name} is an option of method {other!r}, not of {method!r}")


def infer(measured: xr.Dataset, *, method: str = METHODS[0], vehicle=None, track=None, contact=None,
          sim: SimulationParams | None = None, seed=0, progress: Callable[[int, int], None] | None = None,
          ce: CEParams | None = None, evaluator: str | None = None, history: bool = False,
          channels=None, regularisation="ml", noise_level: float | None = None, ends: str = "open",
          solver: str = "cg", ls: LSParams | None = None, estimate=None, estimate_uncertainty: float | None = None,
          band=(1.0, 50.0), settling: float | None = None) -> xr.Dataset:
    """Infer the rail profile from a measured train's accelerations.

    Parameters
    ----------
    measured : xarray.Dataset
        A :func:`railmc.simulate` output, usually through :func:`railmc.add_noise`; or a
        recording (:func:`railmc.read_recording`: scans on a uniform position grid, with
        their times), which starts anywhere, in motion, and is inferred by least squares
        alone: the believed model runs in steps of ``sim.dt`` as the recording moves, from
        rest on level track at its first scan.
    method : {"ce", "least_squares", "double_integration"}
        ``"ce"``: the paper's phased Cross Entropy; ``"least_squares"``: regularised least
        squares over the whole record (:mod:`railmc.inference.least_squares`);
        ``"double_integration"``: the naive baseline, the leading bogie's acceleration
        band-passed and integrated twice.
    vehicle, track, contact : parameter sets, optional
        The model the inference believes (perhaps perturbed); by default the ones that
        made the measurement (from its attrs).
    sim : SimulationParams, optional
        Must have the measurement's speed and dt; default the measurement's.
    seed : int, SeedSequence or Generator
        Source of the method's random draws (the CE's candidates).
    progress : callable(done, total), optional
        Called as the method advances (after each CE phase).
    ce, evaluator, history
        CE only: its settings (CEParams); how it evaluates its candidates
        (``"superposition"``, the default, or ``"brute"``); whether to return every
        iteration's means and sigmas.
    channels : list of str, optional
        Least squares: the measured channels stacked in the solve (default the leading
        bogie's bounce, the paper's sensor; see :data:`railmc.model.vehicle.CHANNELS`).
    regularisation : {"ml", "gcv", "discrepancy"} or float
        Least squares: how the prior's weight is chosen from the data, or the weight.
    noise_level : float, optional
        Least squares: the noise std as a fraction of each channel's std (needed by
        ``"discrepancy"``; otherwise estimated).
    ends : {"open", "known"}
        Least squares: ``"open"`` assumes nothing beyond the inferred section (the data stop
        where the leading wheel leaves it); ``"known"`` also uses the record after it, the
        lead-out taken as known and flat (an optimistic bound for simulations).
    solver : {"cg", "dense"}
        Least squares: conjugate gradients (linear cost) or the dense matrix (the oracle).
    ls : LSParams, optional
        Least squares: its settings.
    estimate : list of str, optional
        Least squares: vehicle and track properties estimated jointly with the profile
        (:mod:`railmc.inference.properties`), their prior centred on the believed values
        with relative std ``estimate_uncertainty`` (a study's uncertainty level; at 0 nothing
        is estimated). Off by default.
    estimate_uncertainty : float, optional
    band : (float, float)
        Double integration: the wavelengths (m) kept.
    settling : float, optional
        A recording's first stretch (m) reported as not inferred (NaN): the believed start
        (at rest on level track) is wrong there, and the error it causes settles out over it.
        Default :data:`SETTLING_LENGTH` for a recording; a simulation's start is known (0).

    Returns
    -------
    xarray.Dataset
        Over ``scan`` (coords as the measurement's): ``inferred_profile`` (m, NaN outside the
        inferred section), ``actual_profile`` and ``measured_acceleration``; the method's own
        records (CE: over ``phase``, ``phase_first_scan``, ``phase_length``,
        ``phase_iterations``, ``phase_max_sigma`` (mm), ``phase_converged``,
        ``phase_wall_time`` (s); least squares: ``inferred_profile_std`` (m),
        ``regularisation_weight``, over ``channel`` ``noise_std`` and
        ``noise_level_estimate``, ``iterations``); the errors of :func:`railmc.profile_errors`
        as scalars when the actual profile is known.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    check_method_options(method, dict(ce=ce, evaluator=evaluator, history=history, channels=channels,
                                      regularisation=regularisation, noise_level=noise_level, ends=ends, solver=solver,
                                      ls=ls, estimate=estimate, estimate_uncertainty=estimate_uncertainty, band=band))
    recording = is_recording(measured)
    if recording:
        _check_recording(measured)
        if method != "least_squares":
            raise ValueError(f"a recording is inferred by method 'least_squares' only, got {method!r}: the "
                             "others need a railmc simulation's scans (constant speed, a known flat lead-in)")
        settling = SETTLING_LENGTH if settling is None else settling
    else:
        _check_measured(measured)
        settling = 0.0 if settling is None else settling
    if isinstance(settling, bool) or not isinstance(settling, (int, float)) or not (
            math.isfinite(settling) and settling >= 0):
        raise ValueError(f"settling must be a finite length >= 0 m, got {settling!r}")
    if settling and not recording:
        raise ValueError("settling is for recordings: a simulation starts at rest on its known flat lead-in")
    settling = float(settling)
    problem = _problem(measured, vehicle, track, contact, sim)
    if recording:
        length = float(problem.model.layout.lead_x[-1])
        if length < settling + MIN_INFERRED_LENGTH:
            raise ValueError(f"the recording covers {length:.4g} m: less than its settling ({settling:g} m) plus the "
                             f"{MIN_INFERRED_LENGTH:g} m an inference needs past it; give a shorter settling or a "
                             "longer recording")
    t_start = time.perf_counter()
    if method == "ce":
        estimate, data, method_attrs = _solve_ce(problem, ce=ce, evaluator=evaluator, history=history,
                                                 seed=seed, progress=progress)
    elif method == "least_squares":
        estimate, data, method_attrs = _solve_least_squares(
            problem, measured=measured, channels=channels, regularisation=check_regularisation(regularisation),
            noise_level=noise_level, ends=ends, solver=solver, settings=ls if ls is not None else LSParams(), seed=seed,
            estimate=None if estimate is None else list(check_properties(estimate)),
            estimate_uncertainty=estimate_uncertainty,
            problem_for=lambda v, t: _problem(measured, v, t, contact, sim), settling=settling)
    else:
        estimate, data, method_attrs = _solve_double_integration(problem, band=band)
    wall = time.perf_counter() - t_start

    first, last = problem.first, problem.last
    inferred = np.full(problem.acceleration.size, np.nan)
    inferred[first:last + 1] = estimate[first:last + 1]
    acceleration = problem.acceleration
    if recording:
        # from the model's steps (the leading wheel's positions then) to the recording's uniform scans
        x0 = measured["sample_position"].values[0] if "sample_position" in measured else measured["x"].values[0]
        along = measured["x"].values - x0
        lead = problem.model.layout.lead_x
        inside = (along >= lead[first]) & (along <= lead[last])
        settled = along < settling

        def to_scans(values):
            out = np.full(along.size, np.nan)
            out[inside] = np.interp(along[inside], lead[first:last + 1], values[first:last + 1])
            out[settled] = np.nan
            return out

        inferred = to_scans(inferred)
        if "inferred_profile_std" in data:
            dims, std, attrs = data["inferred_profile_std"]
            data["inferred_profile_std"] = (dims, to_scans(std), attrs)
        acceleration = measured["bogie_acceleration"].values.astype(float)
        inside_scans = np.flatnonzero(inside & ~settled)
        first, last = (int(inside_scans[0]), int(inside_scans[-1])) if inside_scans.size else (0, -1)
    coords = {c: measured.coords[c] for c in ("scan", "x", "time") if c in measured.coords}
    data = {
        "inferred_profile": ("scan", inferred, {"units": "m", "long_name": "inferred rail elevation"}),
        "measured_acceleration": ("scan", acceleration,
                                  {"units": "m s-2", "long_name": "measured leading bogie acceleration"}),
        **data,
    }
    ds = xr.Dataset(data, coords=coords)
    ds = ds.set_coords([c for c in ("channel", "property", "property_units") if c in ds.data_vars])
    if "profile" in measured:
        ds["actual_profile"] = ("scan", measured["profile"].values, {"units": "m", "long_name": "actual rail elevation"})
        ds = ds.merge(profile_errors(ds["inferred_profile"], ds["actual_profile"]))
    model = problem.model
    ds.attrs.update(params_attrs(model.vehicle, model.track, model.contact, model.sim))
    ds.attrs.update(method=method, **method_attrs, wall_time=wall, first_profile_scan=first,
                    last_profile_scan=last, noise_level=float(measured.attrs.get("noise_level", 0.0)))
    if recording:
        ds.attrs.update(start="unknown", settling_length=settling,
                        start_note="the believed model starts at rest on level track at the first scan; the first "
                                   f"{settling:g} m are reported as not inferred")
        if "speed" in measured:
            ds["speed"] = measured["speed"]
    return ds
