"""The grouped arguments of the VTI kernels, :func:`~railmc.kernels.vti.vti_run` and its adjoint.

Each group is a :class:`typing.NamedTuple` of arrays and scalars, which Numba passes into
compiled functions as a typed tuple (its fields read as fast as separate arguments). The
groups say what their fields are of: the wheels' motion over the track, the track's
matrices, the vehicle's, the static loads, the integration scheme and the contact law.
A model builds them once and hands the same arrays to every run; the arrays a kernel
updates (the inverse-column cache) are noted. :class:`VTIInputs` holds one of each.

Every field's type must stay the same between calls (float64 arrays, ``float`` or ``int``
scalars as noted), or Numba compiles the kernel again for the new types.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["WheelMotion", "TrackSystem", "VehicleSystem", "StaticLoads", "StepScheme", "ContactLaw", "VTIInputs"]


class WheelMotion(NamedTuple):
    """Where the wheels stand on the track and read the profile, and the track window that follows them.

    Attributes
    ----------
    x0_track : float
        Leading wheel position on the full track (m) at scan 0.
    dx : float
        Distance per scan (m) at a constant speed: grid point ``i`` lies at ``x0_track + i dx``.
    lead_track : (n_scans,) or (0,) float64
        At a varying speed, the leading wheel's track position (m) at every scan (linear
        between scans); empty at a constant speed.
    wheel_grid : (n_edges, 4) or (0, 4) float64
        At a varying speed, each wheel's fractional grid point at every sub-step edge (edge
        ``s * substeps + sub`` at fractional scan ``s + sub / substeps``, for the
        :attr:`StepScheme.substeps` of the run); empty at a constant speed.
    wheel_offsets : (4,) float64
        Distance (m) of each wheel behind the leading wheel.
    wheel_offset_int : (4,) int64
        Whole scans of each wheel behind the leading wheel at a constant speed: wheel ``j``
        reads the profile at fractional scan ``s - wheel_offset_int[j] - wheel_offset_frac[j]``.
    wheel_offset_frac : (4,) float64
        The fractional scans of the same.
    element_length : float
        Length of a track element (m).
    n_elements : int
        Elements of the window (the track the matrices hold).
    n_full_elements : int
        Elements of the full track (equal to ``n_elements`` without a window).
    window_ahead : float
        Track (m) the window keeps in front of the leading wheel (see
        :func:`~railmc.kernels.vti.window_origin`).
    """

    x0_track: float
    dx: float
    lead_track: np.ndarray
    wheel_grid: np.ndarray
    wheel_offsets: np.ndarray
    wheel_offset_int: np.ndarray
    wheel_offset_frac: np.ndarray
    element_length: float
    n_elements: int
    n_full_elements: int
    window_ahead: float


class TrackSystem(NamedTuple):
    """The track window's mass and damping, and its factored effective stiffness.

    Attributes
    ----------
    m_offsets : (n_m,) int64
        Offsets of the non-zero diagonals of the track mass: ``M[i, i + k] = m_diagonals[d, i]``
        for ``k = m_offsets[d]`` (kg, kg m, kg m^2 by DOF).
    m_diagonals : (n_m, n_track) float64
        Those diagonals.
    c_offsets : (n_c,) int64
        Offsets of the non-zero diagonals of the track damping (as for the mass).
    c_diagonals : (n_c, n_track) float64
        Those diagonals (N s/m, N s, N m s by DOF).
    chol_ab : (bw + 1, n_track) float64
        Upper banded Cholesky factor of the track's effective stiffness ``K + c1 M + c3 C``
        (:func:`scipy.linalg.cholesky_banded` layout).
    chol_diag_inv : (n_track,) float64
        Reciprocals of the factor's diagonal.
    column_cache : (n_slots, n_track) float64
        Columns of the inverse effective stiffness at rail DOFs, computed on demand;
        updated in place by the kernels.
    cache_owner : (n_slots,) int64
        The DOF whose column each slot holds (-1: empty); updated in place.
    """

    m_offsets: np.ndarray
    m_diagonals: np.ndarray
    c_offsets: np.ndarray
    c_diagonals: np.ndarray
    chol_ab: np.ndarray
    chol_diag_inv: np.ndarray
    column_cache: np.ndarray
    cache_owner: np.ndarray


class VehicleSystem(NamedTuple):
    """The car's matrices, its effective stiffness's inverse, and the DOFs its sensors record.

    Attributes
    ----------
    mass : (10, 10) float64
        Vehicle mass matrix (kg, kg m^2).
    damping : (10, 10) float64
        Vehicle damping matrix (N s/m, N m s).
    effective_inverse : (10, 10) float64
        Inverse of the vehicle's effective stiffness ``K + c1 M + c3 C`` (m/N, rad/(N m)).
    record_dofs : (n_rec,) int64
        DOFs of the coupled system (track DOFs first) whose acceleration is recorded at every scan.
    """

    mass: np.ndarray
    damping: np.ndarray
    effective_inverse: np.ndarray
    record_dofs: np.ndarray


class StaticLoads(NamedTuple):
    """The loads of a run besides the profile: gravity, and the weight a moving window carries.

    All zero for a run linear in the elevations.

    Attributes
    ----------
    gravity : (n_dof,) float64
        Gravity loads (N, N m) of every DOF of the coupled system.
    node_static : (4,) float64
        The state (m, rad, m, m) of a node entering the window, static under the track's own weight.
    end_loads : (2, 2) float64
        Loads (N, N m) added to the (w, theta) of the window's first node while the window
        starts at the track's start (row 0), and of its last node while it ends at the
        track's end (row 1): ``gravity`` loads the window as the inside of a longer track.
    """

    gravity: np.ndarray
    node_static: np.ndarray
    end_loads: np.ndarray


class StepScheme(NamedTuple):
    """The time integration: one scheme's coefficients, used at every sub-step.

    Attributes
    ----------
    coefficients : (9,) float64
        :data:`~railmc.kernels.vti.COEFFICIENTS` of a sub-step (its length ``h`` in s first);
        see :func:`~railmc.kernels.vti.scheme_coefficients`.
    substeps : int
        Sub-steps per scan step.
    """

    coefficients: np.ndarray
    substeps: int


class ContactLaw(NamedTuple):
    """The wheel-rail contact law.

    Attributes
    ----------
    law : int
        :data:`~railmc.kernels.vti.LAW_LINEAR` (``P = k_hertz d``) or
        :data:`~railmc.kernels.vti.LAW_HERTZ` (``P = (max(d, 0) / hertz_G)^(3/2)``).
    k_hertz : float
        Linear contact stiffness (N/m); the adjoint's law.
    hertz_G : float
        Hertz flexibility constant (m/N^(2/3)).
    hertz_d0 : float
        Compression (m) the law adds to ``G^T u + r`` (the static compression under the
        Hertz law; 0 for the linear spring and for runs linear in the elevations).
    """

    law: int
    k_hertz: float
    hertz_G: float
    hertz_d0: float


class VTIInputs(NamedTuple):
    """Every group a run takes, in :func:`~railmc.kernels.vti.vti_run`'s order after the state.

    ``vti_run(u, v, a, comp, elev, grid_offset, start_scan, n_steps, *inputs)``; the
    adjoint takes the same groups but the loads.
    """

    motion: WheelMotion
    track: TrackSystem
    vehicle: VehicleSystem
    loads: StaticLoads
    scheme: StepScheme
    contact: ContactLaw

    def homogeneous(self) -> VTIInputs:
        """The same run with every load but the elevations' dropped: gravity, the window's weight, the law's offset.

        With the linear law such a run is linear in the state and the elevations.
        """
        loads = StaticLoads(np.zeros_like(self.loads.gravity), np.zeros_like(self.loads.node_static),
                            np.zeros_like(self.loads.end_loads))
        return self._replace(loads=loads, contact=self.contact._replace(hertz_d0=0.0))
