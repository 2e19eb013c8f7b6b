"""Cross Entropy inference of the rail profile, phase by phase (the paper's method).

The paper's section 3, Table 1 and Eq. 1, as the model specification fixes them: the
unknowns are the elevations at the leading wheel's scans over the profiled section,
inferred phase by phase in overlapping windows of ``ce.window`` elevations. A phase starts
from the stored state of the system at the scan before its window, with every elevation
behind the window fixed at its estimate; each elevation is ranked by its own sub-objective
``(a_meas,t - a_trial,t)^2`` at its scan (plus ``ce.lag``), and its elite gives its new mean
and sigma.

Two evaluators give the candidates' accelerations: ``"brute"`` simulates every candidate
over the window (the paper's method, valid for any contact law) and ``"superposition"``
uses :class:`~railmc.inference.window.AffineWindowResponse`.
"""
from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from ..model.coupled import VTIModel
from ..params import EVALUATORS, CEParams
from .window import AffineWindowResponse, Window, WindowSimulator

__all__ = ["EVALUATORS", "phase_windows", "cross_entropy"]


def phase_windows(first: int, last: int, ce: CEParams) -> list[Window]:
    """Windows of ``ce.window`` elevations every ``ce.stride`` scans over scans first..last.

    The last windows are shortened so that none reaches past ``last``.
    """
    phases = []
    w = first
    while True:
        m = min(ce.window, last - w + 1)
        phases.append(Window(w, m))
        if w + m - 1 >= last:
            return phases
        w += ce.stride


def cross_entropy(model: VTIModel, acceleration: np.ndarray, first: int, last: int, ce: CEParams,
                  evaluator: str, rng: np.random.Generator, history: bool = False,
                  progress: Callable[[int, int], None] | None = None) -> dict:
    """The phased CE over scans ``first..last`` of a measured leading-bogie ``acceleration``.

    The run starts from the static equilibrium on flat track at scan 0 and is advanced over
    the (known, flat) elevations before ``first``.

    Returns
    -------
    dict
        ``estimate`` (n_scans,) elevations (m; zero outside first..last), per phase
        ``first``, ``length``, ``iterations``, ``sigma`` (final max sigma, mm),
        ``converged``, ``wall`` (s); ``capped_phases``, how many phases ended at
        ``ce.max_iterations`` with their max sigma still at or above the threshold; with
        ``history`` also ``mean_history`` and ``sigma_history`` (phase, iteration, window
        index) in m.

    Notes
    -----
    A phase is ``converged`` when its largest sigma fell below ``ce.threshold_mm`` within
    ``ce.max_iterations`` iterations, else capped: it keeps the means of its last iteration.
    With the paper's settings the elite's sigmas collapse in a few tens of iterations (20 m
    of FRA class 4 at 3 % noise: all 48 phases within 17 to 37 of the 100 allowed); a smaller
    cap or threshold caps phases, which is a choice, not a fault. So no warning is given for a
    capped phase: the record holds each phase's ``converged`` and the count.
    """
    n_scans = acceleration.size
    estimate = np.zeros(n_scans)
    simulator = WindowSimulator.from_static(model, estimate, ce.lag)
    if first > 1:
        simulator.advance(first - 1, 0)  # over the flat lead-in to the scan before the first window

    phases = phase_windows(first, last, ce)
    n_ph = len(phases)
    rec: dict[str, Any] = {k: np.zeros(n_ph, dtype=t) for k, t in (("first", np.int64), ("length", np.int64),
                                                    ("iterations", np.int64), ("sigma", float),
                                                    ("converged", bool), ("wall", float))}
    if history:
        rec["mean_history"] = np.full((n_ph, ce.max_iterations + 1, ce.window), np.nan)
        rec["sigma_history"] = np.full_like(rec["mean_history"], np.nan)
    threshold = ce.threshold_mm * 1e-3
    sigma0 = ce.initial_sigma_mm * 1e-3
    mu = np.full(phases[0].length, ce.initial_mean_mm * 1e-3)
    for k, phase in enumerate(phases):
        t_phase = time.perf_counter()
        w, m = phase.first_scan, phase.length
        if k > 0:  # seed from the previous phase: overlap at its means, new ones at its last
            prev = phases[k - 1]
            overlap = prev.first_scan + prev.length - w
            seeded = np.full(m, estimate[prev.first_scan + prev.length - 1])
            seeded[:overlap] = estimate[w:w + overlap]
            mu = seeded
        sigma = np.full(m, sigma0)
        judge = acceleration[w + ce.lag:w + ce.lag + m]
        evaluate = (AffineWindowResponse(simulator, phase) if evaluator == "superposition"
                    else lambda X, phase=phase: simulator.accelerations(phase, X))
        if history:
            rec["mean_history"][k, 0, :m], rec["sigma_history"][k, 0, :m] = mu, sigma
        converged = False
        it = 0
        for it in range(1, ce.max_iterations + 1):
            X = mu + sigma * rng.standard_normal((ce.population, m))
            objective = (judge - evaluate(X)) ** 2
            elite = np.argsort(objective, axis=0, kind="stable")[:ce.n_elite]
            E = np.take_along_axis(X, elite, axis=0)
            mu, sigma = E.mean(axis=0), E.std(axis=0)
            if history:
                rec["mean_history"][k, it, :m], rec["sigma_history"][k, it, :m] = mu, sigma
            if sigma.max() < threshold:
                converged = True
                break
        estimate[w:w + m] = mu
        if k + 1 < n_ph:
            simulator.advance(phases[k + 1].first_scan - w, w - 1)
        rec["first"][k], rec["length"][k], rec["iterations"][k] = w, m, it
        rec["sigma"][k], rec["converged"][k] = 1e3 * sigma.max(), converged
        rec["wall"][k] = time.perf_counter() - t_phase
        if progress is not None:
            progress(k + 1, n_ph)
    rec["estimate"] = estimate
    rec["capped_phases"] = int(np.count_nonzero(~rec["converged"]))
    return rec
