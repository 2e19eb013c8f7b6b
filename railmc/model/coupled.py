"""The coupled vehicle-track system of one parameter set: matrices, factorisations, static state.

:class:`VTIModel` holds everything one parameter set needs on a :class:`RunLayout` (matrices,
the banded factor of the track's effective stiffness, the static equilibrium) and runs
the Numba kernel :func:`railmc.kernels.vti_run` on arrays. With a track window the matrices
are those of the window and every DOF index is local to the window's position at the scan.
"""
from __future__ import annotations

import math
from functools import cached_property

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..kernels.vti import LAW_HERTZ, LAW_LINEAR, scheme_coefficients, vti_adjoint, vti_run
from ..kernels.vti_inputs import ContactLaw, StaticLoads, StepScheme, TrackSystem, VehicleSystem, VTIInputs, WheelMotion
from ..numerics import FRACTION_TOLERANCE, WHOLE_NUMBER_TOLERANCE
from ..params import GRAVITY, ContactParams, SimulationParams, TrackParams, VehicleParams
from .contact import coupling_vectors, hertz_stiffness
from .layout import RunLayout
from .track import HALF_BANDWIDTH, n_track_dof, to_upper_banded, track_gravity, track_matrices
from .vehicle import N_VEHICLE_DOF, RECORDED_DOFS, WHEEL_DOFS, vehicle_gravity, vehicle_matrices

__all__ = ["VTIModel", "node_static_state", "diagonals"]


def node_static_state(track: TrackParams) -> np.ndarray:
    """(w, theta, z_s, z_ba) (m, rad) of a track node far from any load, under the track's own weight."""
    rail = track.mu_r * track.Ls * GRAVITY
    z_ba = -(rail + track.ms * GRAVITY + track.mba * GRAVITY) / track.ksb
    z_s = z_ba - (rail + track.ms * GRAVITY) / track.kba
    return np.array([z_s - rail / track.kp, 0.0, z_s, z_ba])


def diagonals(A) -> tuple[np.ndarray, np.ndarray]:
    """Non-zero diagonals of a sparse matrix: ``A[i, i + k] = diags[d, i]`` for ``k = offsets[d]``."""
    A = sp.csr_matrix(A)
    n = A.shape[0]
    coo = A.tocoo()
    offsets = np.unique((coo.col - coo.row)[coo.data != 0])
    diags = np.zeros((len(offsets), n))
    for d, k in enumerate(offsets):
        vals = A.diagonal(k)
        diags[d, max(0, -k):max(0, -k) + vals.size] = vals
    return np.asarray(offsets, dtype=np.int64), diags


class VTIModel:
    """One parameter set of the coupled model, ready to integrate.

    Parameters
    ----------
    layout : RunLayout
    vehicle, track, contact, sim : parameter sets (defaults when None)
    """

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
        self.k_hertz = hertz_stiffness(self.vehicle, self.contact)
        self.hertz = self.contact.law == "hertz"
        #: compression at the static wheel load that the law adds (0 for the linear spring)
        self.compression_offset = (self.contact.static_compression(self.vehicle.static_wheel_load)
                                   if self.hertz else 0.0)
        self.Mt, self.Ct, self.Kt = track_matrices(self.track, layout.n_elements)
        self.Mv, self.Cv, self.Kv = vehicle_matrices(self.vehicle)
        self.gravity = np.concatenate([track_gravity(self.track, layout.n_elements),
                                       vehicle_gravity(self.vehicle)])
        # A window carries the rail's weight as the inside of a longer track (full loads at
        # its end nodes), so that nodes leave and enter it at their static state without a
        # jump of load; where it reaches a true end of the track, end_loads restore that end.
        self.end_loads = np.zeros((2, 2))
        if layout.windowed:
            L, q = self.track.Ls, -self.track.mu_r * GRAVITY
            self.end_loads = np.array([[-q * L / 2, q * L**2 / 12], [-q * L / 2, -q * L**2 / 12]])
            self.gravity[[0, 1]] -= self.end_loads[0]
            self.gravity[[self.n_track - 4, self.n_track - 3]] -= self.end_loads[1]
        self.record_dofs = np.asarray(RECORDED_DOFS, dtype=np.int64) + self.n_track
        self.node_static = node_static_state(self.track)

    # -- the contact law --
    def contact_force(self, compression):
        """Contact force (N) of each wheel at a compression (m) of the model's law."""
        d = np.asarray(compression, dtype=float)
        if self.hertz:
            return np.where(d > 0, np.maximum(d, 0.0) / self.contact.G, 0.0) ** 1.5
        return self.k_hertz * d

    # -- matrices of the coupled system (used by the reference path and the static solve) --
    def coupling(self, scan: float, origin: int | None = None) -> sp.csr_matrix:
        """G (n_dof x 4) at a (fractional) scan: column j is g_j of wheel j, window-local.

        ``origin`` is the window's first element (default: the window at the scan, rounded up).
        """
        lay = self.layout
        if origin is None:
            origin = lay.window_origin(int(math.ceil(scan)))
        x = lay.wheel_x_track(scan) - origin * lay.element_length
        return coupling_vectors(x, lay.element_length, lay.n_elements, self.n_track, self.wheel_dofs)

    def global_matrices(self):
        """Uncoupled M, C, K of the whole (windowed) system (sparse, block-diagonal)."""
        M = sp.block_diag([self.Mt, sp.csr_matrix(self.Mv)], format="csr")
        C = sp.block_diag([self.Ct, sp.csr_matrix(self.Cv)], format="csr")
        K = sp.block_diag([self.Kt, sp.csr_matrix(self.Kv)], format="csr")
        return M, C, K

    def gravity_at(self, origin: int) -> np.ndarray:
        """Gravity loads (N) of the window starting at element ``origin``."""
        g = self.gravity.copy()
        if origin == 0:
            g[[0, 1]] += self.end_loads[0]
        if origin == self.layout.n_full_elements - self.layout.n_elements:
            g[[self.n_track - 4, self.n_track - 3]] += self.end_loads[1]
        return g

    def static_state(self, elevations=None, scan: int = 0) -> np.ndarray:
        """Static equilibrium displacement at a scan, under gravity and the profile.

        ``elevations`` (m) are the profile at the scan grid from scan 0 (None: flat); each
        wheel stands on them as the kernel reads them. With the nonlinear Hertz law the
        equilibrium is found by Newton's method from the linear one.
        """
        _, _, K = self.global_matrices()
        G = self.coupling(scan)
        gravity = self.gravity_at(self.layout.window_origin(scan))
        r = (self.wheel_elevations(np.asarray(elevations, dtype=float), scan) if elevations is not None
             else np.zeros(4))
        Kc = (K + self.k_hertz * (G @ G.T)).tocsc()
        u = spla.spsolve(Kc, gravity - self.k_hertz * (G @ r))
        if not self.hertz:
            return u
        for _ in range(50):  # K u + G P(G^T u + r + d0) = gravity
            d = G.T @ u + r + self.compression_offset
            P = self.contact_force(d)
            residual = K @ u + G @ P - gravity
            tangent = 1.5 * np.sqrt(np.maximum(d, 0.0)) / self.contact.G**1.5
            du = spla.spsolve((K + G @ sp.diags(tangent) @ G.T).tocsc(), -residual)
            u = u + du
            if np.abs(du).max() < 1e-15:
                break
        return u

    def compression(self, u: np.ndarray, elevations, scan: float) -> np.ndarray:
        """Each wheel's compression (m) in a state u at a scan: ``G^T u + r`` (+ the law's offset)."""
        r = self.wheel_elevations(np.asarray(elevations, dtype=float), scan) if elevations is not None else 0.0
        return self.coupling(scan).T @ np.asarray(u) + r + self.compression_offset

    # -- the fast path's arrays --
    @cached_property
    def kernel_inputs(self) -> VTIInputs:
        """The kernels' arrays of this model, grouped as :func:`railmc.kernels.vti_run` takes them; made once.

        The banded factor of the track's effective stiffness, the vehicle's block, the
        diagonals of the track's M and C, the wheels' motion and the window. The inverse-column
        cache in its track group belongs to this model (the kernels fill it in place).
        """
        sim, lay = self.sim, self.layout
        coefficients = scheme_coefficients(sim.integrator, sim.dt / sim.substeps, sim.theta)
        c1, c3 = coefficients[2], coefficients[5]
        A_t = (self.Kt + c1 * self.Mt + c3 * self.Ct).tocsr()
        factor = sla.cholesky_banded(to_upper_banded(A_t, HALF_BANDWIDTH), lower=False)
        m_offsets, m_diag = diagonals(self.Mt)
        c_offsets, c_diag = diagonals(self.Ct)
        # the cache must hold every rail DOF the wheels span at once, with room to spare
        span = 2 * (int(math.ceil(self.vehicle.length / lay.element_length)) + 3)
        n_slots = 1 << int(math.ceil(math.log2(span)))
        track = TrackSystem(m_offsets, m_diag, c_offsets, c_diag, np.ascontiguousarray(factor),
                            np.ascontiguousarray(1.0 / factor[-1]), np.zeros((n_slots, self.n_track)),
                            np.full(n_slots, -1, dtype=np.int64))
        vehicle = VehicleSystem(np.ascontiguousarray(self.Mv), np.ascontiguousarray(self.Cv),
                                np.ascontiguousarray(np.linalg.inv(self.Kv + c1 * self.Mv + c3 * self.Cv)),
                                self.record_dofs)
        if lay.varies:
            oi, of = np.zeros(4, dtype=np.int64), np.zeros(4)
        else:
            oi, of = lay.wheel_offset_scans()
        motion = WheelMotion(lay.x0_track, lay.dx, lay.kernel_motion, lay.wheel_grid_table(sim.substeps),
                             np.asarray(lay.wheel_offsets, dtype=np.float64), oi, of,
                             lay.element_length, lay.n_elements, lay.n_full_elements, lay.window_ahead)
        return VTIInputs(motion, track, vehicle, StaticLoads(self.gravity, self.node_static, self.end_loads),
                         StepScheme(coefficients, int(sim.substeps)),
                         ContactLaw(LAW_HERTZ if self.hertz else LAW_LINEAR, self.k_hertz, self.contact.G,
                                    self.compression_offset))

    @cached_property
    def _homogeneous_inputs(self) -> VTIInputs:
        return self.kernel_inputs.homogeneous()

    def _check_run(self, n_grid: int, start_scan: int, n_steps: int, grid_offset: int) -> None:
        lay = self.layout
        if lay.varies:
            need = int(math.floor(lay.grid_position(start_scan + n_steps) + WHOLE_NUMBER_TOLERANCE)) + 2 - grid_offset
        else:
            need = start_scan + n_steps - grid_offset + 1
        if n_grid < need:
            raise ValueError(f"elevations cover {n_grid} scans, the run needs {need}")
        if start_scan + n_steps > lay.n_scans - 1 and lay.dx > 0:
            raise ValueError(f"run to scan {start_scan + n_steps} leaves the layout's {lay.n_scans} scans")

    def _recording(self, inputs: VTIInputs, record) -> VTIInputs:
        """``inputs`` recording the columns ``record`` of :data:`RECORDED_DOFS` alone (None: every one)."""
        if record is None:
            return inputs
        columns = np.asarray(record, dtype=np.int64)
        if columns.ndim != 1 or columns.size == 0 or columns.min() < 0 or columns.max() >= self.record_dofs.size:
            raise ValueError(f"record must name columns 0..{self.record_dofs.size - 1} of the recorded DOFs, got "
                             f"{list(np.atleast_1d(record))}")
        vehicle = inputs.vehicle._replace(record_dofs=np.ascontiguousarray(self.record_dofs[columns]))
        return inputs._replace(vehicle=vehicle)

    def run(self, u, v, a, comp, elevations, start_scan: int, n_steps: int, grid_offset: int = 0, *,
            homogeneous: bool = False, record=None):
        """Advance states by the fast kernel (see :func:`railmc.kernels.vti_run`).

        ``u, v, a`` of shape (n_cand, n_dof) and the compressions ``comp`` (n_cand, 4) are
        updated in place; ``elevations`` has shape (n_cand, n_grid) with column 0 at scan
        ``grid_offset``. ``homogeneous`` drops every load but the elevations' (gravity, the
        weight of nodes entering the window): with the linear law the run is then linear in
        the state and the elevations. ``record``: the columns of
        :data:`railmc.model.vehicle.RECORDED_DOFS` whose accelerations are returned (None: all;
        fewer columns take less memory, the values are the same). The inverse-column cache
        belongs to this model (not thread-safe). Returns (acc (n_cand, n_steps, n_rec) of
        the recorded DOFs, force (n_cand, n_steps, 4)).
        """
        self._check_run(elevations.shape[1], start_scan, n_steps, grid_offset)
        inputs = self._recording(self._homogeneous_inputs if homogeneous else self.kernel_inputs, record)
        return vti_run(u, v, a, comp, np.ascontiguousarray(elevations, dtype=np.float64), int(grid_offset),
                       int(start_scan), int(n_steps), *inputs)

    def linear_response(self, elevations, start_scan: int, n_steps: int, grid_offset: int = 0, *,
                        record=None) -> np.ndarray:
        """``G x``: the recorded accelerations (n_cand, n_steps, n_rec) due to the elevations alone.

        A homogeneous run from rest at ``start_scan`` (see :meth:`run`, and its ``record``); linear contact only.
        """
        self._refuse_nonlinear("linear_response")
        elevations = np.atleast_2d(elevations)
        nc = elevations.shape[0]
        U = np.zeros((nc, self.n_dof))
        acc, _ = self.run(U, np.zeros_like(U), np.zeros_like(U), np.zeros((nc, 4)), elevations, start_scan,
                          n_steps, grid_offset, homogeneous=True, record=record)
        return acc

    def isolated_wheel_response(self, elevations, start_scan: int, n_steps: int, stretch: int, *,
                                record=None) -> np.ndarray:
        """:meth:`linear_response` with each wheel reading a stretch of the grid of its own.

        At scan ``s`` wheel j reads grid point ``start_scan + j * stretch + (s - start_scan)``
        (column 0 of ``elevations`` is grid point ``start_scan``), wherever it stands on the
        track: an elevation in wheel j's stretch is met by wheel j alone, at the scan its
        column says, while the track and the car move as the layout has them. Linear
        contact, one step per scan (``sim.substeps = 1``). Returns (n_cand, n_steps, n_rec) (``record`` as
        :meth:`run` takes it).
        """
        self._refuse_nonlinear("isolated_wheel_response")
        if self.sim.substeps != 1:
            raise ValueError("isolated_wheel_response reads the wheels at the scans: it needs substeps = 1")
        elevations = np.ascontiguousarray(np.atleast_2d(elevations), dtype=np.float64)
        if elevations.shape[1] < 4 * stretch or stretch < n_steps + 2:
            raise ValueError(f"elevations must hold four stretches of at least {n_steps + 2} grid points")
        self._check_run(elevations.shape[1], start_scan, n_steps, start_scan)
        inputs = self._recording(self._homogeneous_inputs, record)
        edges = np.arange(self.layout.n_scans, dtype=np.float64) - start_scan
        table = start_scan + edges[:, None] + float(stretch) * np.arange(4.0)[None, :]
        motion = inputs.motion._replace(wheel_grid=np.ascontiguousarray(table))
        nc = elevations.shape[0]
        U = np.zeros((nc, self.n_dof))
        acc, _ = vti_run(U, np.zeros_like(U), np.zeros_like(U), np.zeros((nc, 4)), elevations, int(start_scan),
                         int(start_scan), int(n_steps), motion, *inputs[1:])
        return acc

    def adjoint_response(self, weights, start_scan: int, n_steps: int, grid_offset: int, n_grid: int, *,
                         record=None) -> np.ndarray:
        """``G^T y``: the transpose of :meth:`linear_response` (see :func:`railmc.kernels.vti_adjoint`).

        ``weights`` (n_cand, n_steps, n_rec) weigh the recorded accelerations (the columns ``record`` of
        :data:`railmc.model.vehicle.RECORDED_DOFS`, None: all) at scans ``start_scan + 1 ..``; returns
        (n_cand, n_grid) over the elevations from ``grid_offset``.
        """
        self._refuse_nonlinear("adjoint_response")
        weights = np.ascontiguousarray(weights, dtype=np.float64)
        if weights.ndim == 2:
            weights = weights[None]
        self._check_run(n_grid, start_scan, n_steps, grid_offset)
        inputs = self._recording(self.kernel_inputs, record)
        if weights.shape[2] != inputs.vehicle.record_dofs.size:
            raise ValueError(f"weights must weigh the {inputs.vehicle.record_dofs.size} recorded accelerations, got "
                             f"{weights.shape[2]}")
        grad = np.zeros((weights.shape[0], int(n_grid)))
        vti_adjoint(weights, grad, int(grid_offset), int(start_scan), int(n_steps), inputs.motion, inputs.track,
                    inputs.vehicle, inputs.scheme, inputs.contact)
        return grad

    def wheel_grid(self, scan: float) -> tuple[np.ndarray, np.ndarray]:
        """Where each wheel reads the profile grid at a (fractional) scan: point ``i0``, weight ``w1`` of the next.

        The elevation under wheel j is ``(1 - w1[j]) elev[i0[j]] + w1[j] elev[i0[j] + 1]``, as the kernel reads it.
        """
        lay = self.layout
        i0 = np.zeros(4, dtype=np.int64)
        w = np.zeros(4)
        if lay.varies:
            for j in range(4):
                p = lay.grid_position(scan, lay.wheel_offsets[j])
                i0[j] = int(math.floor(p))
                w[j] = p - i0[j]
            return i0, w
        oi, of = lay.wheel_offset_scans()
        for j in range(4):
            p = scan - oi[j] - of[j]
            i0[j] = int(math.floor(p + FRACTION_TOLERANCE))
            w[j] = p - i0[j] if p - i0[j] > FRACTION_TOLERANCE else 0.0
        return i0, w

    def _refuse_nonlinear(self, what: str) -> None:
        if self.hertz:
            raise ValueError(f"{what} needs the linear contact law: with ContactParams.law = 'hertz' the response "
                             "is not linear in the elevations")

    def wheel_elevations(self, elevations: np.ndarray, scan: float) -> np.ndarray:
        """Elevation (m) under each wheel at a (fractional) scan, from elevations at the scan grid.

        The profile is linear between grid points; points before 0 or past the grid read 0.
        """
        index, weight = self.wheel_grid(scan)
        out = np.zeros(4)
        for j in range(4):
            i0, w1 = int(index[j]), float(weight[j])
            v0 = elevations[i0] if 0 <= i0 < elevations.size else 0.0
            v1 = elevations[i0 + 1] if 0 <= i0 + 1 < elevations.size else 0.0
            out[j] = (1 - w1) * v0 + w1 * v1
        return out
