"""Joint estimation of vehicle and track properties with the profile, by marginal likelihood.

The believed model's properties ``p0`` are uncertain: ``p = p0 (1 + u z)``, ``z ~ N(0, I)``
with ``u`` the relative std (a study's uncertainty level). With the profile integrated out
under least squares' Gaussian prior, the evidence of the data for ``p`` is the marginal
likelihood of :mod:`.least_squares` (noise variance profiled out); the estimate maximises
``log p(data | p) - |z|^2 / 2``, and the profile is then least squares' with those
properties. Each evaluation needs the response of the model with ``p`` (one short batch of
unit responses and one run) and one banded factorisation, on the banded approximation that
chooses least squares' weight, its weight held at the believed model's.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy import optimize

from ..errors import ConvergenceWarning
from ..params import LSParams
from ..resources import blas_threads_for
from .least_squares import search_problem
from .uncertainty import PROPERTY_OWNER, check_properties, with_properties

__all__ = ["PropertyEstimate", "estimate_properties", "Z_BOUND", "EVALUATIONS_PER_PROPERTY"]

#: The search keeps each property within this many prior standard deviations of the belief.
Z_BOUND = 4.0
#: The optimiser's cap: this many evaluations of the criterion for each property estimated.
EVALUATIONS_PER_PROPERTY = 40


@dataclass
class PropertyEstimate:
    """What :func:`estimate_properties` found."""

    names: tuple
    believed: np.ndarray  #: the believed values p0
    estimate: np.ndarray  #: the estimated values
    z: np.ndarray  #: the estimate in prior standard deviations, (p / p0 - 1) / u
    criterion: float  #: -2 log posterior (up to a constant) at the estimate
    evaluations: int
    converged: bool = True  #: the optimiser reached its tolerances: True exactly when ``stopped_short`` is empty
    #: the optimiser's message when it ended at its cap of evaluations (or otherwise short of its tolerances)
    stopped_short: tuple[str, ...] = ()


def estimate_properties(problem_for, vehicle, track, names, uncertainty: float, data_for, *, channels, ends: str,
                        settings: LSParams, weight: float, anchored: bool = True,
                        search_skip: int = 0) -> PropertyEstimate:
    """The named properties that maximise the marginal likelihood under a Gaussian prior.

    Parameters
    ----------
    problem_for : callable(vehicle, track) -> InferenceProblem
        The measurement laid on a model with the given properties.
    vehicle, track : the believed parameter sets (the prior's means)
    names : sequence of str
        Properties to estimate (see :data:`railmc.inference.uncertainty.PROPERTY_OWNER`).
    uncertainty : float
        The prior's relative standard deviation, > 0.
    data_for : callable(RecordResponse) -> (n_channels, n_data) array
        The measured channels at a response's data scans.
    channels, ends : as :func:`railmc.infer`
    settings : LSParams
    weight : float
        Least squares' weight, on the scale of the channels divided by their std.
    anchored, search_skip
        As :func:`railmc.inference.least_squares.least_squares` takes them: whether the
        track before the first unknown is known (a simulation's), and the unknowns at the
        start left out of the criterion's stretch (a recording's settling).

    Warns
    -----
    ConvergenceWarning
        When the optimiser ends at its cap of evaluations (:data:`EVALUATIONS_PER_PROPERTY`) or otherwise
        short of its tolerances, with the message the result's ``stopped_short`` records.
    """
    names = check_properties(names)
    if not (uncertainty > 0 and math.isfinite(uncertainty)):
        raise ValueError(f"estimating properties needs a prior uncertainty > 0, got {uncertainty!r}")
    sets = {"vehicle": vehicle, "track": track}
    believed = np.array([getattr(sets[PROPERTY_OWNER[n]], n) for n in names], dtype=float)
    count = [0]

    def criterion(z):
        count[0] += 1
        values = believed * (1.0 + uncertainty * np.asarray(z))
        if np.any(values <= 0):
            return math.inf
        v, t = with_properties(vehicle, track, names, values)
        problem = problem_for(v, t)
        response = problem.record_response(channels, ends)
        measured = data_for(response)
        residual = measured - response.offset()
        with blas_threads_for(min(response.n_unknowns, settings.search_unknowns)):  # a banded factorisation
            search = search_problem(response, residual, 1.0 / measured[:, response.observed].std(axis=1), settings,
                                    anchored, ends, skip=search_skip)
            ml = float(search.evaluate(weight, trace=False)["ml"])
        return ml + float(np.dot(z, z))

    d = len(names)
    start = np.zeros(d)
    options = {"xtol": 1e-2, "ftol": 1e-4, "maxfev": EVALUATIONS_PER_PROPERTY * d}
    iterates = []  # the criterion after each of the optimiser's iterations, to say how far it had got

    def record(intermediate_result):
        iterates.append(float(intermediate_result.fun))

    result = optimize.minimize(criterion, start, method="Powell", bounds=[(-Z_BOUND, Z_BOUND)] * d,
                               options=options, callback=record)
    z = np.asarray(result.x, dtype=float)
    stopped_short = () if result.success else (_stopped_message(result, options, iterates, d),)
    for message in stopped_short:
        warnings.warn(message, ConvergenceWarning, stacklevel=2)
    return PropertyEstimate(tuple(names), believed, believed * (1.0 + uncertainty * z), z, float(result.fun),
                            count[0], not stopped_short, stopped_short)


def _stopped_message(result, options: dict, iterates: list, d: int) -> str:
    """What the optimiser's end short of its tolerances says: the cap, and its last iteration's gain."""
    if len(iterates) >= 2:
        before, after = iterates[-2], iterates[-1]
        gain = 2.0 * (before - after) / max(abs(before) + abs(after), 1e-300)
        progress = (f"its last complete iteration ({len(iterates)}) lowered the criterion by a relative {gain:.2g} "
                    f"(target ftol = {options['ftol']:g})")
    else:
        progress = f"it completed {len(iterates)} iteration(s) (target ftol = {options['ftol']:g})"
    if result.status == 1:
        cap = (f"stopped at its maximum of {options['maxfev']} criterion evaluations "
               f"({options['maxfev'] // d} per property)")
    else:
        cap = f"stopped short of its tolerances ({result.message})"
    return f"the property estimate's optimiser (Powell) {cap}: {progress}"
