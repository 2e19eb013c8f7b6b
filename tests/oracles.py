"""Independent references the tests check railmc against: the coupled vehicle-track ODE for scipy's solve_ivp.

The ODE is written here from the model specification (MODEL.md sections 1-4), sharing no code
with railmc beyond the uncoupled matrices (``track_matrices``, ``vehicle_matrices``, validated
elsewhere):

    M u'' + C u' + K(t) u = F(t),   K(t) = K0 + kH sum_j g_j g_j^T,
    F(t) = gravity - kH sum_j r(x_j(t)) g_j,

with g_j = (cubic Hermite N(x_j) on the (w, theta) DOFs of both nodes of the element under
wheel j, -1 on z_wj), kH = 1.5 P0^(1/3) / G, x_j(t) = x_j(0) + travel(t) the wheel positions and
r the rail profile. It starts from its own static equilibrium at railmc's first leading-wheel
position. How accurately it is integrated, and why so, is each test file's business.
"""
from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import xarray as xr
from scipy.integrate import solve_ivp
from scipy.linalg import lapack

import railmc
from railmc import TrackParams, VehicleParams

GRAVITY = 9.81  # m/s^2 (MODEL.md: gravity acts on every mass)
# vehicle DOFs (MODEL.md section 1): z_c, phi_c, z_b1, phi_b1, z_b2, phi_b2, z_w1..z_w4
BOGIE_BOUNCE, TRAILING_BOGIE_BOUNCE, FIRST_WHEEL = 2, 4, 6


def harmonic_samples(amplitude: float, wavelength: float, length: float, spacing: float) -> xr.DataArray:
    """amplitude sin(2 pi x / wavelength) sampled every spacing over [0, length], untapered, as given to railmc."""
    x = np.linspace(0.0, length, int(round(length / spacing)) + 1)
    return xr.DataArray(amplitude * np.sin(2 * np.pi * x / wavelength), dims="x", coords={"x": x})


def tapered_harmonic(amplitude: float, wavelength: float, length: float, taper: float) -> Callable[[float], float]:
    """r(x) (m) at profile-frame position x: the harmonic with railmc's raised-cosine taper.

    Weight 0.5 (1 - cos(pi d / taper)) at distance d < taper from either end of the profiled
    section (length >= 2 taper, so at most one end tapers), zero off the section.
    """

    def elevation(x: float) -> float:
        if x < 0.0 or x > length:
            return 0.0
        d = min(x, length - x)
        weight = 0.5 * (1.0 - math.cos(math.pi * d / taper)) if d < taper else 1.0
        return amplitude * math.sin(2.0 * math.pi * x / wavelength) * weight

    return elevation


def hermite(s: float, L: float) -> tuple[float, float, float, float]:
    """Cubic Hermite shape functions of a beam element of length L at s = xi / L."""
    s2, s3 = s * s, s * s * s
    return 1 - 3 * s2 + 2 * s3, L * (s - 2 * s2 + s3), 3 * s2 - 2 * s3, L * (s3 - s2)


class CoupledODE:
    """The coupled vehicle-track ODE in first-order form y = (u, u'), u = (track, vehicle).

    Track DOFs node by node (w, theta, z_s, z_ba), then the 10 vehicle DOFs. The right-hand
    side is one sparse product (K0 | C) y, the four contact forces added onto their element
    and wheel DOFs, and one banded Cholesky solve with M (bandwidth 5).

    Parameters
    ----------
    lead_in, lead_out : float
        Flat track before and after the profiled section (m), as in railmc's settings.
    profile_length : float
        Length of the profiled section (m).
    x_first : float
        Leading wheel's position at t = 0 (m, profile frame: 0 at the section's start).
    travel : callable
        Distance (m) every wheel has moved at time t (s).
    duration : float
        Length of the run (s): the wheels must stay end_clearance clear of the track's ends.
    end_clearance : float
        Least distance (m) between the outer wheels and the free track ends.
    profile : callable
        r(x) (m) at profile-frame position x.
    vehicle, track : optional
        The parameters (the defaults if None).
    """

    def __init__(self, *, lead_in: float, lead_out: float, profile_length: float, x_first: float,
                 travel: Callable[[float], float], duration: float, end_clearance: float,
                 profile: Callable[[float], float], vehicle: VehicleParams | None = None,
                 track: TrackParams | None = None):
        self.profile = profile
        self.travel = travel
        self.vehicle = vehicle = vehicle or VehicleParams()
        self.track = track = track or TrackParams()
        self.lead_in = lead_in  # the track starts lead_in before the profile
        Ls = self.Ls = track.Ls
        # one element per sleeper spacing over lead-in + profile + lead-out (MODEL.md 2)
        self.n_elements = n_el = math.ceil((lead_in + profile_length + lead_out) / Ls - 1e-9)
        Mt, Ct, Kt = railmc.track_matrices(track, n_el)
        Mv, Cv, Kv = railmc.vehicle_matrices(vehicle)
        self.nt = nt = Mt.shape[0]
        self.n = n = nt + Mv.shape[0]
        M = sp.block_diag([Mt, sp.csr_matrix(Mv)], format="csr")
        C = sp.block_diag([Ct, sp.csr_matrix(Cv)], format="csr")
        self.K0 = sp.block_diag([Kt, sp.csr_matrix(Kv)], format="csr")
        self.KC = sp.hstack([self.K0, C], format="csr")
        # M in upper banded storage for LAPACK's dpbtrs
        coo = M.tocoo()
        bw = int(np.abs(coo.col - coo.row).max())
        upper = coo.col >= coo.row
        ab = np.zeros((bw + 1, n))
        ab[bw + coo.row[upper] - coo.col[upper], coo.col[upper]] = coo.data[upper]
        self.M_chol = sla.cholesky_banded(ab, lower=False)
        # gravity: consistent rail self-weight, sleeper and ballast masses, vehicle bounce DOFs
        q = -track.mu_r * GRAVITY
        g = np.zeros(n)
        for e in range(n_el):
            g[[4 * e, 4 * e + 1, 4 * e + 4, 4 * e + 5]] += q * np.array([Ls / 2, Ls**2 / 12, Ls / 2, -Ls**2 / 12])
        g[2:nt:4] -= track.ms * GRAVITY
        g[3:nt:4] -= track.mba * GRAVITY
        s = vehicle.side_fraction
        masses = s * np.array([vehicle.mv, vehicle.mb, vehicle.mb, vehicle.mw, vehicle.mw, vehicle.mw, vehicle.mw])
        g[nt + np.array([0, 2, 4, 6, 7, 8, 9])] -= masses * GRAVITY
        self.gravity = g
        # linear Hertz spring about the static wheel load (MODEL.md 3)
        self.P0 = s * (vehicle.mv + 2 * vehicle.mb + 4 * vehicle.mw) * GRAVITY / 4
        self.kH = 1.5 * self.P0 ** (1 / 3) / (4.57e-8 * 0.43 ** -0.149)
        offsets = np.array([0.0, vehicle.Lb, vehicle.Lv, vehicle.Lv + vehicle.Lb])
        self.xw0 = lead_in + x_first - offsets  # track positions (m from its start) at t = 0
        self.wheel_dofs = (nt + FIRST_WHEEL + np.arange(4)).tolist()
        # the wheels stay on the track and clear of its ends over the run
        assert self.xw0.min() >= end_clearance - 1e-9
        assert self.xw0.max() + travel(duration) <= n_el * Ls - end_clearance
        self.xw0 = self.xw0.tolist()

    def wheels(self, t: float):
        """Per wheel at time t: first DOF of its element, the 4 shape functions, profile-frame x."""
        Ls = self.Ls
        travel = self.travel(t)
        out = []
        for x0 in self.xw0:
            x = x0 + travel
            e = math.floor(x / Ls)
            out.append((4 * e, hermite(x / Ls - e, Ls), x - self.lead_in))
        return out

    def rhs(self, t: float, y: np.ndarray) -> np.ndarray:
        # scalar Python for the four wheels: 33 us a call against 80 us for small numpy arrays
        F = self.gravity - self.KC @ y
        for (i, (N1, N2, N3, N4), x), w in zip(self.wheels(t), self.wheel_dofs):
            # element DOFs i, i + 1, i + 4, i + 5: w_a, theta_a, w_b, theta_b
            P = self.kH * (N1 * y.item(i) + N2 * y.item(i + 1) + N3 * y.item(i + 4) + N4 * y.item(i + 5)
                           - y.item(w) + self.profile(x))
            F[i] -= P * N1  # the wheel pushes the rail down ...
            F[i + 1] -= P * N2
            F[i + 4] -= P * N3
            F[i + 5] -= P * N4
            F[w] += P  # ... and the rail pushes the wheel up
        a, _ = lapack.dpbtrs(self.M_chol, F)
        return np.concatenate([y[self.n:], a])

    def coupling(self, t: float):
        """G (n x 4), column j = g_j, and the elevations r_j under the wheels at time t."""
        G = np.zeros((self.n, 4))
        r = np.zeros(4)
        for j, ((i, N, x), w) in enumerate(zip(self.wheels(t), self.wheel_dofs)):
            G[[i, i + 1, i + 4, i + 5], j] = N
            G[w, j] = -1.0
            r[j] = self.profile(x)
        return G, r

    def contact_forces(self, t: float, u: np.ndarray) -> np.ndarray:
        """P_j = kH (w_r(x_j) + r(x_j) - z_wj) = kH (g_j^T u + r_j) (N, compression positive)."""
        G, r = self.coupling(t)
        return self.kH * (G.T @ u + r)

    def static_state(self) -> np.ndarray:
        """Static equilibrium of the coupled system at t = 0: K(0) u = F(0)."""
        G, r = self.coupling(0.0)
        K = self.K0.toarray() + self.kH * G @ G.T
        return np.linalg.solve(K, self.gravity - self.kH * G @ r)

    def accelerations(self, t: np.ndarray, Y: np.ndarray, dofs) -> np.ndarray:
        """Accelerations (len(t), len(dofs)) of vehicle DOFs along a solution."""
        idx = [self.n + self.nt + d for d in dofs]
        return np.array([self.rhs(ti, yi)[idx] for ti, yi in zip(t, Y.T)])

    def bogie_acceleration(self, t: np.ndarray, Y: np.ndarray) -> np.ndarray:
        """The leading bogie's bounce acceleration along a solution."""
        return self.accelerations(t, Y, (BOGIE_BOUNCE,))[:, 0]

    def solve(self, t_eval: np.ndarray, **oracle):
        """Integrate from the static state over [0, t_eval[-1]]; oracle: solve_ivp's method and tolerances."""
        y0 = np.concatenate([self.static_state(), np.zeros(self.n)])
        sol = solve_ivp(self.rhs, (0.0, float(t_eval[-1])), y0, t_eval=t_eval, **oracle)
        assert sol.status == 0, sol.message
        return sol
