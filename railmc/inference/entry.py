"""``infer()``: the one validated entry of every inference method.

It checks the measurement, the method's options (declared in :mod:`railmc.params`, see
:func:`railmc.params.method_options`) and the believed model, lays the model on the
measurement (:mod:`.problem` for a simulation, :mod:`.recording_problem` for a recording)
and hands the problem to one ``_solve_<method>`` function per method, then returns one
output contract for every method: the inferred profile on the measurement's scans, the
measured signal, whether the method converged and, when the actual profile is known, the
errors of :func:`railmc.profile_errors`.
"""
from __future__ import annotations

import json
import math
import time
from collections.abc import Callable

import numpy as np
import xarray as xr

from ..deprecation import renamed_keywords
from ..model.vehicle import CHANNELS
from ..numerics import POSITION_TOLERANCE
from ..params import (
    FORMER_OPTION_NAMES,
    METHOD_OPTIONS,
    METHODS,
    CEParams,
    LSParams,
    SimulationParams,
    SpeedProfile,
    check_method_options,
    is_unset,
    method_options,
    params_attrs,
)
from ..seeding import as_generator
from .ce import cross_entropy
from .least_squares import least_squares
from .measurement import measured_noise
from .metrics import profile_errors
from .problem import LS_CHANNEL, InferenceProblem, check_measurement, simulation_problem
from .recording_problem import (
    MIN_INFERRED_LENGTH,
    RECORDING_LEAD_IN,
    SETTLING_LENGTH,
    STARTS,
    check_recording,
    check_start,
    is_recording,
    recording_channels,
    recording_problem,
    samples_at_steps,
    settling_length,
)
from .uncertainty import PROPERTY_OWNER, property_units, with_properties

__all__ = ["METHODS", "METHOD_OPTIONS", "DRAWS_PER_MODEL", "property_groups",
           "LS_CHANNEL", "SETTLING_LENGTH", "RECORDING_LEAD_IN", "MIN_INFERRED_LENGTH",
           "STARTS", "InferenceProblem", "samples_at_steps", "is_recording", "check_method_options", "infer"]


def _problem(measured, vehicle, track, contact, sim, start: str = STARTS[0]) -> InferenceProblem:
    if is_recording(measured):
        return recording_problem(measured, vehicle, track, contact, sim, start=start)
    return simulation_problem(measured, vehicle, track, contact, sim)


def _solve_ce(problem: InferenceProblem, *, ce: CEParams, evaluator: str, history: bool,
              seed, progress) -> tuple[np.ndarray, dict, dict]:
    """The paper's phased Cross Entropy: the estimate, per-phase records and attributes."""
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
    data: dict[str, tuple] = {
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
    capped = int(np.count_nonzero(~np.asarray(rec["converged"], dtype=bool)))
    stopped = () if not capped else (
        f"{capped} of {len(rec['converged'])} CE phases stopped at CEParams.max_iterations ({ce.max_iterations}) "
        f"before their largest sigma fell below CEParams.threshold_mm ({ce.threshold_mm:g} mm)",)
    data["converged"] = _converged(stopped)
    return rec["estimate"], data, {"ce": json.dumps(ce.to_dict()), "evaluator": evaluator,
                                   "convergence_note": "; ".join(stopped)}


def _solve_double_integration(problem: InferenceProblem, *, band) -> tuple[np.ndarray, dict, dict]:
    """The naive baseline: the leading bogie's acceleration band-passed and integrated twice."""
    from .double_integration import double_integration

    sim = problem.model.sim
    speed = sim.speed
    assert not isinstance(speed, SpeedProfile), "check_measurement refuses a simulation at a varying speed"
    profile = double_integration(problem.acceleration, sim.dt, speed, band=band)
    estimate = np.zeros(problem.acceleration.size)
    estimate[problem.first:problem.last + 1] = profile[problem.first:problem.last + 1]
    return estimate, {"converged": _converged(())}, {"band": json.dumps(list(band)), "convergence_note": ""}


def _solve_least_squares(problem: InferenceProblem, *, measured: xr.Dataset, channels, regularisation, assumed_noise,
                         ends, solver, settings, seed, estimate=None, estimate_uncertainty=None,
                         samples: int = 0, property_uncertainty: float = 0.0, properties=None,
                         problem_for=None, settling: float = 0.0) -> tuple[np.ndarray, dict, dict]:
    """Regularised least squares over the whole record (:mod:`railmc.inference.least_squares`).

    The options arrive checked (:func:`railmc.params.method_options`); ``channels`` a list.
    """
    model = problem.model
    if model.hertz:
        raise ValueError("method 'least_squares' assumes the linear contact law (the record's response is then "
                         "affine in the elevations); with ContactParams.law = 'hertz' use method 'ce' with "
                         "evaluator 'brute'")
    missing = [c for c in channels if c not in measured]
    if missing:
        raise ValueError(f"measured dataset lacks the channel(s) {missing}; it has "
                         f"{[c for c in CHANNELS if c in measured]}")
    n_scans = problem.acceleration.size

    recording = problem.recording

    def data_for(response):
        if recording:  # each channel at the model's steps, as the bounce is (samples_at_steps)
            data = problem.data(channels, response.first, response.data_last)
        else:
            data = np.stack([measured[c].values[response.first:response.data_last + 1].astype(float)
                             for c in channels])
        return response.weigh(data)

    skip = 0
    if recording:
        lead_x = problem.model.layout.lead_x
        assert lead_x is not None, "a recording's layout carries its motion (RunLayout.with_motion)"
        skip = int(np.searchsorted(lead_x, settling)) - problem.first

    if estimate and estimate_uncertainty is None:  # refused before any solve
        raise ValueError("estimate needs estimate_uncertainty: the relative std of the properties' prior")

    def solve(problem):
        response = problem.record_response(channels, ends)
        return least_squares(response, data_for(response), regularisation=regularisation, assumed_noise=assumed_noise,
                             anchored=not recording, end=ends, solver=solver, settings=settings, seed=seed,
                             search_skip=max(skip, 0))

    result = solve(problem)
    found = None
    if estimate and estimate_uncertainty > 0:
        from .properties import estimate_properties

        found = estimate_properties(problem_for, model.vehicle, model.track, estimate, estimate_uncertainty,
                                    data_for, channels=channels, ends=ends, settings=settings, weight=result.weight,
                                    anchored=not recording, search_skip=max(skip, 0))
        problem = problem_for(*with_properties(model.vehicle, model.track, found.names, found.estimate))
        result = solve(problem)
    draws = None
    if samples:
        draws = _posterior_draws(problem, result, data_for, channels=channels, ends=ends, settings=settings,
                                 seed=seed, samples=samples, property_uncertainty=property_uncertainty,
                                 properties=properties, problem_for=problem_for)
    section = slice(0, problem.last - problem.first + 1)
    profile = np.zeros(n_scans)
    profile[problem.first:problem.last + 1] = result.estimate[section]
    std = np.full(n_scans, np.nan)
    std[problem.first:problem.last + 1] = result.std[section]
    units = [measured[c].attrs.get("units", "") for c in channels]
    out: dict[str, tuple] = {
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
    if problem.logger is not None:  # the recording path the model passed its channels through
        attrs["logger"] = json.dumps(problem.logger.to_dict())
    stopped = tuple(result.stopped_short) + (tuple(found.stopped_short) if found is not None else ())
    if draws is not None:
        estimates, iterations, draws_stopped, drawn = draws
        stopped += draws_stopped
        rows = np.zeros((samples, n_scans))
        rows[:, problem.first:problem.last + 1] = estimates[:, section]
        out["_draws"] = ((), rows, {})  # laid on the scans by infer() as the estimate is
        out["sample_iterations"] = ("sample", iterations, {
            "units": "1", "long_name": "conjugate-gradient iterations of each posterior draw from the mean"})
        if drawn is not None:
            out["sample_property_value"] = (("sample", "drawn_property"), drawn.values, {
                "long_name": "the property value each posterior draw ran under",
                "units": "per property: see the drawn_property_units coordinate"})
            out["drawn_property"] = ("drawn_property", list(drawn.columns))
            out["drawn_property_units"] = ("drawn_property", property_units(list(drawn.columns)))
            sizes = property_groups(samples)
            out["sample_model"] = ("sample", np.repeat(np.arange(len(sizes)), sizes), {
                "units": "1", "long_name": "the drawn vehicle and track each posterior draw ran under (0, 1, ...)"})
            attrs.update(property_draws=len(sizes), draws_per_property_draw=DRAWS_PER_MODEL)
        attrs.update(samples=int(samples), property_uncertainty=float(property_uncertainty),
                     samples_note=_SAMPLES_NOTE if drawn is None else _SAMPLES_NOTE + _MIXTURE_NOTE)
    out["converged"] = _converged(stopped)
    attrs["convergence_note"] = "; ".join(stopped)
    if ends == "known":
        attrs["ends_note"] = ("the lead-out after the section taken as known and flat: an optimistic bound, true of "
                              "a simulation and of no real line")
    if estimate:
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


#: What ``inferred_profile_samples`` are, in the result's attrs.
_SAMPLES_NOTE = ("each sample is one solve at the mean's prior weight and noise, warm-started from the mean, of the "
                 "data perturbed by their estimated (or assumed) noise and the prior's mean by a prior draw: an exact "
                 "posterior draw of the believed model (perturb-then-optimise); with property_uncertainty > 0 each "
                 "runs under a vehicle and track drawn from N(believed, (u believed)^2)")
#: What the draws under property uncertainty are, after :data:`_SAMPLES_NOTE`.
_MIXTURE_NOTE = ("; the draws come in groups that share one vehicle and track (property_draws of them, "
                 "draws_per_property_draw draws each, the last groups one fewer where samples do not divide; "
                 "sample_model says which): each draw is then a draw of the mixture over the drawn models of "
                 "each model's exact posterior, and draws of one group share their model")


#: Posterior draws that share one draw of the vehicle and track (``property_uncertainty`` > 0): each model drawn
#: carries this many draws of the data's noise and the prior, solved as one batch of its model's runs. 16 draws at
#: u = 0.05 on 200 m at 150 km/h cost 4.6, 4.2 and 3.5 times one inference of a simulation with 1, 2 and 4 draws a
#: model, 7.9, 5.6 and 3.7 times of a recording (benchmarks/draws.py): 2 keeps 8 drawn models for 16 draws.
DRAWS_PER_MODEL = 2


def property_groups(samples: int, per_model: int | None = None) -> list[int]:
    """How ``samples`` draws share their drawn models: the number of draws under each, in order.

    ``ceil(samples / per_model)`` models (default :data:`DRAWS_PER_MODEL`), the draws split as
    evenly as they go, the larger groups first: 16 draws 4 x 4, 10 draws 4, 3, 3.
    """
    per_model = DRAWS_PER_MODEL if per_model is None else int(per_model)
    models = -(-int(samples) // per_model)
    return [len(part) for part in np.array_split(np.arange(int(samples)), models)] if models else []


def _posterior_draws(problem: InferenceProblem, result, data_for, *, channels, ends, settings, seed, samples: int,
                     property_uncertainty: float, properties, problem_for):
    """The posterior draws of a least-squares estimate (:func:`~.least_squares.posterior_draws`).

    Under the believed model (``property_uncertainty`` 0) one group of ``samples``; else
    one draw per vehicle and track from :func:`~.uncertainty.perturb` (the Monte Carlo
    study's draw) of the ``properties``. Returns the estimates, each draw's iterations, the
    messages of what stopped short and the drawn values (a DataFrame, or None).
    """
    import pandas as pd

    from ..seeding import POSTERIOR_DRAWS_KEY, child_seed
    from .least_squares import posterior_draws
    from .uncertainty import DEFAULT_PROPERTIES, perturb

    if isinstance(seed, np.random.Generator):
        noise_rng = property_rng = seed
    else:
        noise_rng = as_generator(child_seed(seed, POSTERIOR_DRAWS_KEY, 0))
        property_rng = as_generator(child_seed(seed, POSTERIOR_DRAWS_KEY, 1))
    assert result.state is not None and result.state.response is not None, "least squares keeps its solve state"
    response = result.state.response  # the mean's: its preconditioner fits it
    drawn = None
    if property_uncertainty > 0:
        names = tuple(properties) if properties is not None else DEFAULT_PROPERTIES
        groups, values = [], []
        for size in property_groups(samples):
            vehicle, track, record = perturb(problem.model.vehicle, problem.model.track, property_uncertainty,
                                             names, seed=property_rng)
            drawn_response = problem_for(vehicle, track).record_response(channels, ends)
            groups.append((drawn_response, data_for(drawn_response), size))
            values += [record.values] * size
        drawn = pd.DataFrame(np.asarray(values), columns=list(names))
    else:
        groups = [(response, data_for(response), samples)]
    found = posterior_draws(result, groups, settings=settings, seed=noise_rng)
    return found.estimates, found.iterations, found.stopped_short, drawn


def _converged(stopped: tuple[str, ...]) -> tuple:
    """The ``converged`` variable of every method's result: True iff no stage stopped short."""
    return ((), not stopped, {"long_name": "whether every stage of the method met its convergence criterion "
                                           "(else see the convergence_note attribute)"})


@renamed_keywords(**FORMER_OPTION_NAMES)
def infer(measured: xr.Dataset, *, method: str = METHODS[0], vehicle=None, track=None, contact=None,
          sim: SimulationParams | None = None, seed=0, progress: Callable[[int, int], None] | None = None,
          ce: CEParams | None = None, evaluator: str | None = None, history: bool = False,
          channels=None, regularisation="ml", assumed_noise: float | None = None, ends: str = "open",
          solver: str = "cg", ls: LSParams | None = None, estimate=None, estimate_uncertainty: float | None = None,
          band=(1.0, 50.0), settling: float | None = None, start: str | None = None, samples: int | None = None,
          property_uncertainty: float | None = None, properties=None) -> xr.Dataset:
    """Infer the rail profile from a measured train's accelerations.

    The options of a method are declared in its parameter class (:func:`railmc.params.method_options`),
    which checks them; an option of another method is refused.

    Parameters
    ----------
    measured : xarray.Dataset
        A :func:`railmc.simulate` output, usually through :func:`railmc.add_noise`; or a
        recording (:func:`railmc.read_recording`: scans on a uniform position grid, with
        their times), which starts anywhere, in motion, and is inferred by least squares
        alone: the believed model runs in steps of ``sim.dt`` as the recording moves (see
        ``start``).
    method : {"ce", "least_squares", "double_integration"}
        ``"ce"``: the paper's phased Cross Entropy; ``"least_squares"``: regularised least
        squares over the whole record (:mod:`railmc.inference.least_squares`);
        ``"double_integration"``: the naive baseline, the leading bogie's acceleration
        band-passed and integrated twice.
    vehicle, track, contact : parameter sets, optional
        The model the inference believes (perhaps perturbed); by default the ones that
        made the measurement (from its attrs): a simulation is then inferred with no
        mismatch at all. A recording carries no model: by default railmc's
        (``VehicleParams()``, ``TrackParams()``), as a line's (:class:`railmc.LineSettings`).
        To compare a simulation's inference with its recording's under a mismatch, give
        both the same believed model: inferred so, their D1 standard deviations per 200 m
        agree within 0.02 mm (to a few micrometres on 1 km), and a mismatch moves both alike.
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
        bogie's bounce, the paper's sensor; for a recording every channel it holds, e.g. the
        bounce and the axle boxes or a gyro's ``bogie_pitch_rate``, rad/s; see
        :data:`railmc.model.vehicle.CHANNELS`). Each
        channel's noise is estimated on its own (``noise_std`` over ``channel``).
    regularisation : {"ml", "gcv", "discrepancy"} or float
        Least squares: how the prior's weight is chosen from the data, or the weight.
    assumed_noise : float, optional
        Least squares: the noise std assumed, as a fraction of each channel's std (needed
        by ``"discrepancy"``; otherwise estimated). Formerly ``noise_level`` (still taken,
        deprecated).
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
    samples : int, optional
        Least squares: posterior draws of the profile, ``inferred_profile_samples`` over
        (``sample``, ``scan``) (m): each one solve at the mean's weight and noise, warm-started
        from the mean, of the data perturbed by their noise (each channel's, estimated or
        assumed) and the prior's mean by a prior draw, an exact posterior draw of the
        believed model (perturb-then-optimise; MODEL.md section 12). Reproducible from
        ``seed``. Default 0 (none); the other methods cannot draw and refuse it.
    property_uncertainty : float, optional
        Least squares with ``samples``: each draw also runs under a vehicle and track drawn
        from N(believed, (u believed)^2), truncated to positive values
        (:func:`railmc.perturb`, the Monte Carlo study's draw), so that the draws carry
        what the model does not know; the values in ``sample_property_value``. The draws
        share their drawn models :data:`DRAWS_PER_MODEL` at a time (:func:`property_groups`;
        ``sample_model`` says which, the attrs ``property_draws`` and
        ``draws_per_property_draw`` how many): each is a draw of the mixture over the drawn
        models of each one's exact posterior. Default 0.
    properties : list of str, optional
        The properties drawn with ``property_uncertainty`` (default
        :data:`railmc.inference.DEFAULT_PROPERTIES`, the study's eight); ones that change the
        record's geometry (axle spacing, car length) are refused.
    band : (float, float)
        Double integration: the wavelengths (m) kept.
    settling : float, optional
        A recording's first stretch (m) reported as not inferred (NaN), where its unknown
        start still shows in the error. Default :data:`SETTLING_LENGTH` (30 m) for a
        recording with an open start, ``REST_SETTLING_LENGTH`` (60 m) with a start at rest;
        a simulation's start is known (0).
    start : {"open", "rest"}, optional
        A recording's start (:mod:`railmc.inference.recording_problem`): ``"open"`` (the
        default) takes the track behind the first sample and the vehicle's state there as
        unknowns, as the open end does after the last; ``"rest"`` assumes the train stood at
        rest on level track at the first sample (railmc's former start). A simulation's
        start is known (its flat lead-in): not given for one.

    Returns
    -------
    xarray.Dataset
        Over ``scan`` (coords as the measurement's): ``inferred_profile`` (m, NaN outside the
        inferred section), ``actual_profile`` and ``measured_acceleration``; the method's own
        records (CE: over ``phase``, ``phase_first_scan``, ``phase_length``,
        ``phase_iterations``, ``phase_max_sigma`` (mm), ``phase_converged``,
        ``phase_wall_time`` (s); least squares: ``inferred_profile_std`` (m),
        ``regularisation_weight``, over ``channel`` ``noise_std`` and
        ``noise_level_estimate``, ``iterations``); ``converged``, True iff no stage of the
        method stopped at its cap, and the attr ``convergence_note`` saying which did (empty
        when none did; at the paper's settings every CE phase converges well within
        ``CEParams.max_iterations``); the errors of :func:`railmc.profile_errors` as scalars when the
        actual profile is known.
    """
    given = dict(ce=ce, evaluator=evaluator, history=history, channels=channels, regularisation=regularisation,
                 assumed_noise=assumed_noise, ends=ends, solver=solver, ls=ls, estimate=estimate,
                 estimate_uncertainty=estimate_uncertainty, band=band, samples=samples,
                 property_uncertainty=property_uncertainty, properties=properties)
    check_method_options(method, given)
    options = {o.name: o.resolve(given[o.name]) for o in method_options(method)}
    if method == "least_squares" and not options["samples"]:
        for name in ("property_uncertainty", "properties"):
            if not is_unset(given[name], None) and (name != "property_uncertainty" or given[name]):
                raise ValueError(f"{name} is for the posterior draws: give samples > 0 with it")
    recording = is_recording(measured)
    if recording:
        check_recording(measured)
        if method == "least_squares" and channels is None:  # every channel the recording holds
            options["channels"] = recording_channels(measured)
        if method != "least_squares":
            raise ValueError(f"a recording is inferred by method 'least_squares' only, got {method!r}: the "
                             "others need a railmc simulation's scans (constant speed, a known flat lead-in)")
        start = check_start(STARTS[0] if start is None else start)
        settling = settling_length(start) if settling is None else settling
    else:
        check_measurement(measured)
        if start is not None:
            raise ValueError(f"start is for recordings (one of {list(STARTS)}): a simulation starts at rest on its "
                             "known flat lead-in")
        start = STARTS[0]
        settling = 0.0 if settling is None else settling
    if isinstance(settling, bool) or not isinstance(settling, (int, float)) or not (
            math.isfinite(settling) and settling >= 0):
        raise ValueError(f"settling must be a finite length >= 0 m, got {settling!r}")
    if settling and not recording:
        raise ValueError("settling is for recordings: a simulation starts at rest on its known flat lead-in")
    settling = float(settling)
    problem = _problem(measured, vehicle, track, contact, sim, start)
    if recording:
        lead_x = problem.model.layout.lead_x
        assert lead_x is not None, "a recording's layout carries its motion (RunLayout.with_motion)"
        length = float(lead_x[-1])
        if length < settling + MIN_INFERRED_LENGTH:
            raise ValueError(f"the recording covers {length:.4g} m: less than its settling ({settling:g} m) plus the "
                             f"{MIN_INFERRED_LENGTH:g} m an inference needs past it; give a shorter settling or a "
                             "longer recording")
    if problem.logger is not None and method != "least_squares":
        raise ValueError(f"a logger's channels (the measurement's 'logger' attribute) are inferred by method "
                         f"'least_squares' only, got {method!r}: the others do not model its filter")
    t_start = time.perf_counter()
    if method == "ce":
        estimate, data, method_attrs = _solve_ce(problem, ce=options["ce"], evaluator=options["evaluator"],
                                                 history=options["history"], seed=seed, progress=progress)
    elif method == "least_squares":
        settings = options.pop("ls")
        estimate, data, method_attrs = _solve_least_squares(
            problem, measured=measured, **options, settings=settings, seed=seed,
            problem_for=lambda v, t: _problem(measured, v, t, contact, sim, start), settling=settling)
    else:
        estimate, data, method_attrs = _solve_double_integration(problem, band=options["band"])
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
        assert lead is not None, "a recording's layout carries its motion (RunLayout.with_motion)"
        inside = (along >= lead[first]) & (along <= lead[last])
        settled = along < settling - POSITION_TOLERANCE  # a scan on the boundary is inferred, as a line's plan keeps it

        def to_scans(values):
            out = np.full(along.size, np.nan)
            out[inside] = np.interp(along[inside], lead[first:last + 1], values[first:last + 1])
            out[settled] = np.nan
            return out

        inferred = to_scans(inferred)
        if "_draws" in data:
            data["_draws"] = ((), np.stack([to_scans(row) for row in data["_draws"][1]]), {})
        if "inferred_profile_std" in data:
            dims, std, attrs = data["inferred_profile_std"]
            data["inferred_profile_std"] = (dims, to_scans(std), attrs)
        acceleration = measured["bogie_acceleration"].values.astype(float)
        inside_scans = np.flatnonzero(inside & ~settled)
        first, last = (int(inside_scans[0]), int(inside_scans[-1])) if inside_scans.size else (0, -1)
    coords = {c: measured.coords[c] for c in ("scan", "x", "time") if c in measured.coords}
    if "_draws" in data:
        rows = data.pop("_draws")[1]
        rows[:, ~np.isfinite(inferred)] = np.nan
        data["inferred_profile_samples"] = (("sample", "scan"), rows, {
            "units": "m", "long_name": "posterior draws of the inferred rail elevation"})
    data = {
        "inferred_profile": ("scan", inferred, {"units": "m", "long_name": "inferred rail elevation"}),
        "measured_acceleration": ("scan", acceleration,
                                  {"units": "m s-2", "long_name": "measured leading bogie acceleration"}),
        **data,
    }
    ds = xr.Dataset(data, coords=coords)
    ds = ds.set_coords([c for c in ("channel", "property", "property_units", "drawn_property", "drawn_property_units")
                       if c in ds.data_vars])
    if "profile" in measured:
        ds["actual_profile"] = ("scan", measured["profile"].values,
                                {"units": "m", "long_name": "actual rail elevation"})
        ds = ds.merge(profile_errors(ds["inferred_profile"], ds["actual_profile"]))
    model = problem.model
    ds.attrs.update(params_attrs(model.vehicle, model.track, model.contact, model.sim))
    ds.attrs.update(method=method, **method_attrs, wall_time=wall, first_profile_scan=first,
                    last_profile_scan=last, noise=measured_noise(measured))
    if recording:
        believed = ("the track behind the first scan and the vehicle's state there are unknowns (an open start)"
                    if start == "open" else "the believed model starts at rest on level track at the first scan")
        ds.attrs.update(start="unknown", recording_start=start, settling_length=settling,
                        start_note=f"{believed}; the first {settling:g} m are reported as not inferred")
        if "speed" in measured:
            ds["speed"] = measured["speed"]
    return ds
