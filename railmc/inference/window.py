"""Runs of the believed model over a window of scans, and its affine response.

:class:`WindowSimulator` holds the state of the system at the scan before a window and
the current estimate of every elevation; it simulates candidate windows from that state
and advances it. :class:`AffineWindowResponse` uses that, with linear contact, the window's
accelerations are affine in its elevations, ``a = a0 + G x`` for the stored start state: it
builds ``a0`` and the design matrix ``G`` from ``length + 1`` window simulations.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..model.coupled import VTIModel
from ..model.vehicle import BOGIE_BOUNCE, RECORDED_DOFS

__all__ = ["Window", "WindowSimulator", "AffineWindowResponse", "UNIT_STEP"]

#: Column of the leading bogie's bounce in a run's recorded accelerations.
BOGIE_CHANNEL = RECORDED_DOFS.index(BOGIE_BOUNCE)
#: Elevation step (m) of the unit responses; the response is exactly affine, so the step only
#: sets the round-off, smallest near the elevations' own scale.
UNIT_STEP = 1e-3


@dataclass(frozen=True)
class Window:
    """A window of consecutive elevations: its first scan and its number of elevations."""

    first_scan: int
    length: int


class WindowSimulator:
    """Runs the believed model over one window from the stored state.

    Parameters
    ----------
    model : VTIModel
        The model the inference believes.
    estimate : (n_scans,) array
        Current elevations (m) at every scan: fixed behind the window, seeds ahead; the
        simulator reads it (and the caller updates it in place).
    state : (u, v, a, comp)
        The state at the scan before the next window, each of shape (1, n_dof), and the wheels'
        compressions (1, 4); advanced in place.
    lag : int
        Scans between an elevation and the acceleration that judges it.
    """

    def __init__(self, model: VTIModel, estimate: np.ndarray,
                 state: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray], lag: int = 0):
        self.model = model
        self.estimate = estimate
        self.state = state
        self.lag = int(lag)
        lay = model.layout
        # scans of profile behind the leading wheel that the trailing wheels still read
        self.history = int(math.ceil(lay.wheel_offsets[-1] / lay.dx)) + 3 if lay.dx > 0 else 0

    @classmethod
    def from_static(cls, model: VTIModel, estimate: np.ndarray, lag: int = 0) -> WindowSimulator:
        """A simulator whose state is the static equilibrium at scan 0 under ``estimate``."""
        u0 = model.static_state(estimate)
        U = u0[None].copy()
        D = model.compression(u0, estimate, 0)[None].copy()
        return cls(model, estimate, (U, np.zeros_like(U), np.zeros_like(U), D), lag)

    def accelerations(self, window: Window, X: np.ndarray) -> np.ndarray:
        """Bogie accelerations (n_cand, m) judging each elevation of candidate windows X (n_cand, m)."""
        w, m = window.first_scan, window.length
        n_steps = m + self.lag
        offset = max(0, w - 1 - self.history)
        grid = np.repeat(self.estimate[None, offset:w + n_steps + 1], X.shape[0], axis=0)
        grid[:, w - offset:w - offset + m] = X
        if self.lag:  # elevations past the window hold its last one
            grid[:, w - offset + m:w - offset + n_steps] = X[:, -1:]
        U, V, A, D = (np.repeat(s, X.shape[0], axis=0) for s in self.state)
        # the bounce alone is recorded: the candidates' runs take a tenth of the memory of every channel's
        acc, _ = self.model.run(U, V, A, D, grid, w - 1, n_steps, grid_offset=offset, record=(BOGIE_CHANNEL,))
        return acc[:, self.lag:self.lag + m, 0]

    def advance(self, n_steps: int, start_scan: int) -> None:
        """Move the stored state ``n_steps`` scans on over the current estimate."""
        offset = max(0, start_scan - self.history)
        grid = self.estimate[None, offset:start_scan + n_steps + 1]
        self.model.run(*self.state, grid, start_scan, n_steps, grid_offset=offset, record=(BOGIE_CHANNEL,))


class AffineWindowResponse:
    """``a = a0 + G x`` for one window from the simulator's stored state.

    ``a0`` (m,) is the response to a flat window, ``G`` (m judged scans x m elevations)
    the design matrix; both come from ``m + 1`` simulations of the window.
    """

    def __init__(self, simulator: WindowSimulator, window: Window):
        if simulator.model.hertz:
            raise ValueError("the superposition evaluator assumes the linear contact law: the window's response is "
                             "not affine with ContactParams.law = 'hertz'; use evaluator='brute'")
        m = window.length
        basis = np.zeros((m + 1, m))
        basis[1:] = UNIT_STEP * np.eye(m)
        acc = simulator.accelerations(window, basis)
        self.a0 = acc[0]
        self.G = (acc[1:] - acc[0]).T / UNIT_STEP

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """Accelerations (n_cand, m) of candidate windows X (n_cand, m)."""
        return self.a0 + X @ self.G.T
