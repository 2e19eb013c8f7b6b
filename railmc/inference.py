"""Cross Entropy inference of the rail profile from a measured bogie acceleration.

The paper's method (its section 3, Table 1, Eq. 1) as the model specification fixes it:
the unknowns are the elevations at the leading wheel's scans over the profiled section,
inferred phase by phase in overlapping windows of ``ce.window`` elevations. A phase starts
from the stored state of the system at the scan before its window, with every elevation
behind the window fixed at its estimate; each elevation is ranked by its own sub-objective
``(a_meas,t - a_trial,t)^2`` at its scan (plus ``ce.lag``), and its elite gives its new mean
and sigma.

Two evaluators give the candidates' accelerations: ``"brute"`` simulates every candidate
over the window (the paper's method, valid for any contact law) and ``"superposition"``
uses that, with linear contact, the window's accelerations are affine in its elevations,
``a = a0 + G x``, with ``a0`` and ``G`` from ``window + 1`` simulations.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np
import xarray as xr

from .metrics import profile_errors
from .model import RunLayout, VTIModel
from .params import CEParams, SimulationParams
from .seeding import as_generator
from .simulation import params_attrs, params_from_attrs, resolve_params

EVALUATORS = ("superposition", "brute")
#: Elevation step (m) of the superposition's unit responses; the response is exactly affine,
#: so the step only sets the round-off, smallest near the elevations' own scale.
_UNIT_STEP = 1e-3
_REQUIRED = ("bogie_acceleration",)
_REQUIRED_ATTRS = ("sim", "profile_length", "profile_start", "first_profile_scan", "last_profile_scan")


@dataclass(frozen=True)
class Phase:
    """One window: its first scan and its number of elevations."""

    first_scan: int
    length: int


def phase_windows(first: int, last: int, ce: CEParams) -> list[Phase]:
    """Windows of ``ce.window`` elevations every ``ce.stride`` scans over scans first..last.

    The last windows are shortened so that none reaches past ``last``.
    """
    phases = []
    w = first
    while True:
        m = min(ce.window, last - w + 1)
        phases.append(Phase(w, m))
        if w + m - 1 >= last:
            return phases
        w += ce.stride


class _WindowSimulator:
    """Runs the believed model over one window from the stored state."""

    def __init__(self, model: VTIModel, estimate: np.ndarray, state, ce: CEParams):
        self.model = model
        self.estimate = estimate  # (n_scans,) current elevations: fixed past, seeds ahead
        self.state = state  # (u, v, a), each (1, n_dof), at the scan before the window
        self.lag = ce.lag
        lay = model.layout
        self.history = int(math.ceil(lay.wheel_offsets[-1] / lay.dx)) + 3 if lay.dx > 0 else 0

    def accelerations(self, phase: Phase, X: np.ndarray) -> np.ndarray:
        """Bogie accelerations (n_cand, m) judging each elevation of candidate windows X (n_cand, m)."""
        w, m = phase.first_scan, phase.length
        n_steps = m + self.lag
        offset = max(0, w - 1 - self.history)
        grid = np.repeat(self.estimate[None, offset:w + n_steps + 1], X.shape[0], axis=0)
        grid[:, w - offset:w - offset + m] = X
        if self.lag:  # elevations past the window hold its last one
            grid[:, w - offset + m:w - offset + n_steps] = X[:, -1:]
        U, V, A = (np.repeat(s, X.shape[0], axis=0) for s in self.state)
        acc, _ = self.model.run(U, V, A, grid, w - 1, n_steps, grid_offset=offset)
        return acc[:, self.lag:self.lag + m, 0]

    def advance(self, n_steps: int, start_scan: int) -> None:
        """Move the stored state ``n_steps`` scans on over the current estimate."""
        offset = max(0, start_scan - self.history)
        grid = self.estimate[None, offset:start_scan + n_steps + 1]
        self.model.run(*self.state, grid, start_scan, n_steps, grid_offset=offset)


class _Superposition:
    """``a = a0 + G x`` for one phase, from ``m + 1`` simulations of the window."""

    def __init__(self, sim: _WindowSimulator, phase: Phase):
        m = phase.length
        basis = np.zeros((m + 1, m))
        basis[1:] = _UNIT_STEP * np.eye(m)
        acc = sim.accelerations(phase, basis)
        self.a0 = acc[0]
        self.G = (acc[1:] - acc[0]).T / _UNIT_STEP  # (m judged scans, m elevations)

    def __call__(self, X: np.ndarray) -> np.ndarray:
        return self.a0 + X @ self.G.T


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


def infer(measured: xr.Dataset, *, vehicle=None, track=None, contact=None, sim: SimulationParams | None = None,
          ce: CEParams | None = None, evaluator: str = "superposition", seed=0, history: bool = False,
          progress: Callable[[int, int], None] | None = None) -> xr.Dataset:
    """Infer the rail profile from a measured leading-bogie acceleration by Cross Entropy.

    Parameters
    ----------
    measured : xarray.Dataset
        A :func:`railmc.simulate` output, usually through :func:`railmc.add_noise`.
    vehicle, track, contact : parameter sets, optional
        The model the optimiser believes (perhaps perturbed); by default the ones that
        made the measurement (from its attrs).
    sim : SimulationParams, optional
        Must have the measurement's speed and dt; default the measurement's.
    ce : CEParams, optional
    evaluator : {"superposition", "brute"}
    seed : int, SeedSequence or Generator
        Source of the candidate draws.
    history : bool
        Also return every iteration's means and sigmas.
    progress : callable(done, total), optional
        Called after each phase.

    Returns
    -------
    xarray.Dataset
        Over ``scan`` (coords as the measurement's): ``inferred_profile`` (m, NaN outside the
        inferred section), ``actual_profile`` and ``measured_acceleration``; over ``phase``:
        ``phase_first_scan``, ``phase_length``, ``phase_iterations``, ``phase_max_sigma``
        (mm), ``phase_converged``, ``phase_wall_time`` (s); the errors of
        :func:`railmc.profile_errors` as scalars when the actual profile is known.
    """
    if evaluator not in EVALUATORS:
        raise ValueError(f"evaluator must be one of {EVALUATORS}, got {evaluator!r}")
    _check_measured(measured)
    ce = ce if ce is not None else CEParams()
    if not isinstance(ce, CEParams):
        raise TypeError(f"ce must be a CEParams or None, got {type(ce).__name__}")
    rng = as_generator(seed)
    m_vehicle, m_track, m_contact, m_sim = params_from_attrs(measured.attrs)
    vehicle, track, contact, sim = resolve_params(vehicle or m_vehicle, track or m_track,
                                                  contact or m_contact, sim or m_sim)
    if not (math.isclose(sim.dt, m_sim.dt) and math.isclose(sim.speed, m_sim.speed)):
        raise ValueError(f"sim must have the measurement's dt ({m_sim.dt} s) and speed ({m_sim.speed} m/s), "
                         f"got {sim.dt} s and {sim.speed} m/s")
    attrs = measured.attrs
    n_scans = measured.sizes["scan"]
    x = measured["x"].values
    first, last = int(attrs["first_profile_scan"]), int(attrs["last_profile_scan"])
    if not (0 < first <= last < n_scans):
        raise ValueError(f"measured dataset's profile scans {first}..{last} do not fit its {n_scans} scans")
    if last - first + 1 < ce.window:
        raise ValueError(f"CEParams.window ({ce.window}) is longer than the signal's "
                         f"{last - first + 1} inferred scans")
    if last + ce.lag > n_scans - 1:
        raise ValueError(f"CEParams.lag ({ce.lag}) reaches past the end of the signal")
    layout = RunLayout.build(float(attrs["profile_length"]), vehicle, track, sim)
    layout = layout.with_grid(float(x[0] - attrs["profile_start"]), n_scans)
    model = VTIModel(layout, vehicle, track, contact, sim)
    a_meas = measured["bogie_acceleration"].values.astype(float)

    t_start = time.perf_counter()
    estimate = np.zeros(n_scans)
    U = model.static_state(estimate)[None].copy()
    state = (U, np.zeros_like(U), np.zeros_like(U))
    simulator = _WindowSimulator(model, estimate, state, ce)
    if first > 1:
        simulator.advance(first - 1, 0)  # over the flat lead-in to the scan before the first window

    phases = phase_windows(first, last, ce)
    n_ph = len(phases)
    rec = {k: np.zeros(n_ph, dtype=t) for k, t in (("first", np.int64), ("length", np.int64),
                                                    ("iterations", np.int64), ("sigma", float),
                                                    ("converged", bool), ("wall", float))}
    if history:
        mean_hist = np.full((n_ph, ce.max_iterations + 1, ce.window), np.nan)
        sigma_hist = np.full_like(mean_hist, np.nan)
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
        judge = a_meas[w + ce.lag:w + ce.lag + m]
        evaluate = (_Superposition(simulator, phase) if evaluator == "superposition"
                    else lambda X: simulator.accelerations(phase, X))
        if history:
            mean_hist[k, 0, :m], sigma_hist[k, 0, :m] = mu, sigma
        converged = False
        it = 0
        for it in range(1, ce.max_iterations + 1):
            X = mu + sigma * rng.standard_normal((ce.population, m))
            objective = (judge - evaluate(X)) ** 2
            elite = np.argsort(objective, axis=0, kind="stable")[:ce.n_elite]
            E = np.take_along_axis(X, elite, axis=0)
            mu, sigma = E.mean(axis=0), E.std(axis=0)
            if history:
                mean_hist[k, it, :m], sigma_hist[k, it, :m] = mu, sigma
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
    wall = time.perf_counter() - t_start

    inferred = np.full(n_scans, np.nan)
    inferred[first:last + 1] = estimate[first:last + 1]
    coords = {c: measured.coords[c] for c in ("scan", "x", "time") if c in measured.coords}
    data = {
        "inferred_profile": ("scan", inferred, {"units": "m", "long_name": "inferred rail elevation"}),
        "measured_acceleration": ("scan", a_meas, {"units": "m s-2", "long_name": "measured leading bogie acceleration"}),
        "phase_first_scan": ("phase", rec["first"], {"long_name": "first scan of the phase window"}),
        "phase_length": ("phase", rec["length"], {"long_name": "elevations in the phase window"}),
        "phase_iterations": ("phase", rec["iterations"], {"long_name": "CE iterations of the phase"}),
        "phase_max_sigma": ("phase", rec["sigma"], {"units": "mm", "long_name": "largest final sigma of the phase"}),
        "phase_converged": ("phase", rec["converged"], {"long_name": "max sigma fell below the threshold (else capped)"}),
        "phase_wall_time": ("phase", rec["wall"], {"units": "s", "long_name": "wall time of the phase"}),
    }
    if history:
        data["mean_history"] = (("phase", "iteration", "window_index"), mean_hist, {"units": "m", "long_name": "CE mean by iteration"})
        data["sigma_history"] = (("phase", "iteration", "window_index"), sigma_hist, {"units": "m", "long_name": "CE sigma by iteration"})
    ds = xr.Dataset(data, coords={**coords, "phase": np.arange(n_ph)})
    if "profile" in measured:
        ds["actual_profile"] = ("scan", measured["profile"].values, {"units": "m", "long_name": "actual rail elevation"})
        errors = profile_errors(ds["inferred_profile"], ds["actual_profile"])
        ds = ds.merge(errors)
    ds.attrs.update(params_attrs(vehicle, track, contact, sim))
    ds.attrs.update(ce=json.dumps(ce.to_dict()), evaluator=evaluator, wall_time=wall,
                    first_profile_scan=first, last_profile_scan=last,
                    noise_level=float(measured.attrs.get("noise_level", 0.0)))
    return ds
