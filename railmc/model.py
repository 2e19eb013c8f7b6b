"""The coupled vehicle-track model: geometry of a run, matrices, factorisations, static state.

:class:`RunLayout` says where the track, the profile and the scans are. :class:`VTIModel`
holds everything one parameter set needs (matrices, the banded factor of the track's
effective stiffness, the static equilibrium) and runs the Numba kernel on arrays.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from . import contact as _contact
from .kernels import wilson_theta_vti
from .params import ContactParams, SimulationParams, TrackParams, VehicleParams
from .track import HALF_BANDWIDTH, n_track_dof, to_upper_banded, track_gravity, track_matrices
from .vehicle import BODY_BOUNCE, BOGIE_BOUNCE, N_VEHICLE_DOF, WHEEL_DOFS, vehicle_gravity, vehicle_matrices


@dataclass(frozen=True)
class RunLayout:
    """Where the track, the profiled section and the scans lie.

    Positions ``x`` are in the profile frame (0 at the start of the profiled section); the
    track runs from ``-lead_in`` to ``profile_length + lead_out``. Scan ``t`` puts the leading
    wheel at ``first_x + t * dx``; ``first_x`` is a whole number of scans before 0, so a scan
    falls exactly on the start of the profile.
    """

    profile_length: float
    lead_in: float
    lead_out: float
    dx: float
    first_x: float
    n_scans: int
    n_elements: int
    element_length: float
    wheel_offsets: tuple[float, float, float, float]

    @classmethod
    def build(cls, profile_length: float, vehicle: VehicleParams, track: TrackParams,
              sim: SimulationParams, duration: float | None = None) -> "RunLayout":
        if not (profile_length >= 0 and math.isfinite(profile_length)):
            raise ValueError(f"profile length must be finite and >= 0 m, got {profile_length!r}")
        dx = sim.scan_spacing
        need = vehicle.length + sim.end_clearance
        if sim.lead_in <= need:
            raise ValueError(
                f"SimulationParams.lead_in = {sim.lead_in} m is too short: the vehicle "
                f"({vehicle.length:.2f} m) and the end clearance ({sim.end_clearance} m) need "
                f"more than {need:.2f} m"
            )
        if sim.lead_out <= sim.end_clearance:
            raise ValueError(
                f"SimulationParams.lead_out = {sim.lead_out} m must exceed the end clearance "
                f"({sim.end_clearance} m)"
            )
        if dx > 0:
            n_before = math.floor((sim.lead_in - need) / dx)
            first_x = -n_before * dx
            last_x = profile_length + sim.lead_out - sim.end_clearance
            n_scans = math.floor((last_x - first_x) / dx + 1e-9) + 1
        else:
            first_x = -(sim.lead_in - need)
            n_scans = 0
        if duration is not None:
            if not (duration > 0 and math.isfinite(duration)):
                raise ValueError(f"duration must be > 0 s, got {duration!r}")
            n_dur = int(round(duration / sim.dt)) + 1
            if dx > 0 and n_dur > n_scans:
                raise ValueError(
                    f"duration {duration} s runs the vehicle off the track: at most "
                    f"{(n_scans - 1) * sim.dt:.3f} s fit"
                )
            n_scans = n_dur
        if n_scans < 2:
            raise ValueError("the run has fewer than two scans: give a duration at zero speed")
        track_length = sim.lead_in + profile_length + sim.lead_out
        n_elements = math.ceil(track_length / track.Ls - 1e-9)
        return cls(float(profile_length), sim.lead_in, sim.lead_out, dx, first_x, int(n_scans),
                   int(n_elements), track.Ls, vehicle.wheel_offsets)

    def with_grid(self, first_x: float, n_scans: int) -> "RunLayout":
        """The same track with another scan grid (e.g. a measurement's), checked to fit."""
        lay = dataclasses.replace(self, first_x=float(first_x), n_scans=int(n_scans))
        track_length = lay.n_elements * lay.element_length
        rear = lay.x0_track - lay.wheel_offsets[-1]
        front = lay.x0_track + (lay.n_scans - 1) * lay.dx
        if rear < 0 or front > track_length:
            raise ValueError(
                f"the scan grid puts wheels off the track ({rear:.2f} m to {front:.2f} m on a "
                f"{track_length:.2f} m track)"
            )
        return lay

    @property
    def scan_x(self) -> np.ndarray:
        """Leading wheel position (m, profile frame) at every scan."""
        return self.first_x + self.dx * np.arange(self.n_scans)

    @property
    def x0_track(self) -> float:
        """Leading wheel position on the track (m from its start) at scan 0."""
        return self.first_x + self.lead_in

    @property
    def profile_scans(self) -> np.ndarray:
        """Indices of the scans whose leading wheel stands on the profiled section."""
        x = self.scan_x
        return np.flatnonzero((x >= -1e-9) & (x <= self.profile_length + 1e-9))

    def wheel_offset_scans(self) -> tuple[np.ndarray, np.ndarray]:
        """Offsets of the wheels behind the leading one in scans, split in whole and fraction."""
        if self.dx == 0:
            # standing still: the trailing wheels stand on the flat lead-in
            return np.array([0, 10**9, 10**9, 10**9], dtype=np.int64), np.zeros(4)
        d = np.asarray(self.wheel_offsets) / self.dx
        whole = np.floor(d + 1e-12)
        return whole.astype(np.int64), np.clip(d - whole, 0.0, 1.0)

    def wheel_x_track(self, scan: int) -> np.ndarray:
        """Track positions (m) of the four wheels at a scan."""
        return self.x0_track + scan * self.dx - np.asarray(self.wheel_offsets)


class VTIModel:
    """One parameter set of the coupled model, ready to integrate.

    Parameters
    ----------
    layout : RunLayout
    vehicle, track, contact, sim : parameter sets (defaults when None)
    """

    record_dofs_names = ("bogie_acceleration", "body_acceleration")

    def __init__(self, layout: RunLayout, vehicle: VehicleParams | None = None,
                 track: TrackParams | None = None, contact: ContactParams | None = None,
                 sim: SimulationParams | None = None):
        self.layout = layout
        self.vehicle = vehicle or VehicleParams()
        self.track = track or TrackParams()
        self.contact = contact or ContactParams()
        self.sim = sim or SimulationParams()
        self.n_track = n_track_dof(layout.n_elements)
        self.n_dof = self.n_track + N_VEHICLE_DOF
        self.wheel_dofs = np.array(WHEEL_DOFS) + self.n_track
        self.k_hertz = _contact.hertz_stiffness(self.vehicle, self.contact)
        self.Mt, self.Ct, self.Kt = track_matrices(self.track, layout.n_elements)
        self.Mv, self.Cv, self.Kv = vehicle_matrices(self.vehicle)
        self.gravity = np.concatenate([track_gravity(self.track, layout.n_elements),
                                       vehicle_gravity(self.vehicle)])
        self.record_dofs = np.array([self.n_track + BOGIE_BOUNCE, self.n_track + BODY_BOUNCE],
                                    dtype=np.int64)

    # -- matrices of the coupled system (used by the reference path and the static solve) --
    @property
    def tau(self) -> float:
        return self.sim.theta * self.sim.dt

    def coupling(self, scan: int) -> sp.csr_matrix:
        """G (n_dof x 4) at a scan: column j is g_j of wheel j."""
        lay = self.layout
        return _contact.coupling_vectors(lay.wheel_x_track(scan), lay.element_length,
                                         lay.n_elements, self.n_track, self.wheel_dofs)

    def global_matrices(self):
        """Uncoupled M, C, K of the whole system (sparse, block-diagonal)."""
        M = sp.block_diag([self.Mt, sp.csr_matrix(self.Mv)], format="csr")
        C = sp.block_diag([self.Ct, sp.csr_matrix(self.Cv)], format="csr")
        K = sp.block_diag([self.Kt, sp.csr_matrix(self.Kv)], format="csr")
        return M, C, K

    def static_state(self, elevations=None, scan: int = 0) -> np.ndarray:
        """Static equilibrium displacement at a scan, under gravity and the profile.

        ``elevations`` (m) are the profile at the scan grid from scan 0 (None: flat); each
        wheel stands on them as the kernel reads them.
        """
        _, _, K = self.global_matrices()
        G = self.coupling(scan)
        Kc = (K + self.k_hertz * (G @ G.T)).tocsc()
        F = self.gravity.copy()
        if elevations is not None:
            F -= self.k_hertz * (G @ self.wheel_elevations(np.asarray(elevations, dtype=float), scan))
        return spla.spsolve(Kc, F)

    # -- the fast path's arrays --
    @cached_property
    def _fast_arrays(self) -> dict:
        tau = self.tau
        c1, c3 = 6.0 / tau**2, 3.0 / tau
        A_t = (self.Kt + c1 * self.Mt + c3 * self.Ct).tocsr()
        ab = to_upper_banded(A_t, HALF_BANDWIDTH)
        chol = sla.cholesky_banded(ab, lower=False)
        diag_inv = 1.0 / chol[-1]
        m_offsets, m_diag = self._diagonals(self.Mt)
        c_offsets, c_diag = self._diagonals(self.Ct)
        av0 = self.Kv + c1 * self.Mv + c3 * self.Cv
        # the cache must hold every rail DOF the wheels span at once, with room to spare
        span = 2 * (int(math.ceil(self.vehicle.length / self.layout.element_length)) + 3)
        n_slots = 1 << int(math.ceil(math.log2(span)))
        return dict(m_offsets=m_offsets.astype(np.int64), m_diagonals=m_diag,
                    c_offsets=c_offsets.astype(np.int64), c_diagonals=c_diag, chol_ab=chol, chol_diag_inv=diag_inv,
                    n_slots=n_slots, mv=np.ascontiguousarray(self.Mv),
                    cv=np.ascontiguousarray(self.Cv), av0_inv=np.linalg.inv(av0))

    @staticmethod
    def _diagonals(A):
        """Non-zero diagonals of A: ``A[i, i + k] = diags[d, i]`` for ``k = offsets[d]``."""
        A = sp.csr_matrix(A)
        n = A.shape[0]
        coo = A.tocoo()
        offsets = np.unique((coo.col - coo.row)[coo.data != 0])
        diags = np.zeros((len(offsets), n))
        for d, k in enumerate(offsets):
            vals = A.diagonal(k)
            diags[d, max(0, -k):max(0, -k) + vals.size] = vals
        return np.asarray(offsets), diags

    @cached_property
    def _column_cache(self):
        """Inverse-column cache of the kernel; it belongs to this model (not thread-safe)."""
        n_slots = self._fast_arrays["n_slots"]
        return np.zeros((n_slots, self.n_track)), np.full(n_slots, -1, dtype=np.int64)

    def run(self, u, v, a, elevations, start_scan: int, n_steps: int, grid_offset: int = 0):
        """Advance states by the fast kernel (see :func:`railmc.kernels.wilson_theta_vti`).

        ``u, v, a`` of shape (n_cand, n_dof) are updated in place; ``elevations`` has shape
        (n_cand, n_grid) with column 0 at scan ``grid_offset``.
        Returns (acc (n_cand, n_steps, 2) of bogie and body bounce, force (n_cand, n_steps, 4)).
        """
        lay = self.layout
        need = start_scan + n_steps - grid_offset + 1
        if elevations.shape[1] < need:
            raise ValueError(f"elevations cover {elevations.shape[1]} scans, the run needs {need}")
        if start_scan + n_steps > lay.n_scans - 1 and lay.dx > 0:
            raise ValueError(f"run to scan {start_scan + n_steps} leaves the layout's {lay.n_scans} scans")
        oi, of = lay.wheel_offset_scans()
        f = self._fast_arrays
        cache, owner = self._column_cache
        return wilson_theta_vti(
            u, v, a, np.ascontiguousarray(elevations, dtype=np.float64), int(grid_offset),
            int(start_scan), int(n_steps), lay.x0_track, lay.dx,
            np.asarray(lay.wheel_offsets, dtype=np.float64), oi, of, lay.element_length,
            lay.n_elements, f["m_offsets"], f["m_diagonals"], f["c_offsets"], f["c_diagonals"],
            f["chol_ab"], f["chol_diag_inv"], cache, owner, f["mv"], f["cv"],
            f["av0_inv"], self.gravity, self.k_hertz, self.sim.dt, self.sim.theta, self.record_dofs)

    def wheel_elevations(self, elevations: np.ndarray, scan: int) -> np.ndarray:
        """Elevation (m) under each wheel at a scan, from elevations at the scan grid (from scan 0)."""
        oi, of = self.layout.wheel_offset_scans()
        out = np.zeros(4)
        for j in range(4):
            i0 = scan - oi[j]
            v0 = elevations[i0] if 0 <= i0 < elevations.size else 0.0
            v1 = elevations[i0 - 1] if 0 <= i0 - 1 < elevations.size else 0.0
            out[j] = (1 - of[j]) * v0 + of[j] * v1
        return out
