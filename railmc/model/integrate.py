"""Time integration: the schemes as written, and the reference VTI path.

:func:`wilson_theta_step` is Wilson-theta exactly as the model specification writes it
(section 4) and :func:`newmark_step` Newmark's average acceleration, for any (dense or
sparse) matrices. :func:`reference_vti` assembles the coupled sparse system of every step
and applies it; it is slow and obviously right, the oracle of the fast kernel.
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla


def _solve(A, b):
    if sp.issparse(A):
        return spla.spsolve(A.tocsc(), b)
    return np.linalg.solve(A, b)


def wilson_theta_step(M, C, K_next, F_t, F_next, u, v, a, dt: float, theta: float):
    """One Wilson-theta step of ``M u'' + C u' + K u = F``.

    ``K_next`` is the stiffness at t + dt (time-varying systems evaluate it there).
    Returns the new (u, v, a).
    """
    tau = theta * dt
    K_hat = K_next + (6.0 / tau**2) * M + (3.0 / tau) * C
    F_hat = (F_t + theta * (F_next - F_t)
             + M @ (6.0 / tau**2 * u + 6.0 / tau * v + 2.0 * a)
             + C @ (3.0 / tau * u + 2.0 * v + tau / 2.0 * a))
    u_tau = _solve(K_hat, F_hat)
    a_tau = 6.0 / tau**2 * (u_tau - u) - 6.0 / tau * v - 2.0 * a
    a_new = a + (a_tau - a) / theta
    v_new = v + dt / 2.0 * (a_new + a)
    u_new = u + dt * v + dt**2 / 6.0 * (a_new + 2.0 * a)
    return u_new, v_new, a_new


def wilson_theta(M, C, K, load: Callable[[float], np.ndarray], dt: float, theta: float,
                 n_steps: int, u0, v0):
    """Integrate a linear time-invariant system from (u0, v0) over ``n_steps`` steps.

    ``load(t)`` returns the load vector at time t. The initial acceleration solves the
    equation of motion at t = 0. Returns arrays u, v, a of shape (n_steps + 1, n).
    """
    M, C, K = (np.atleast_2d(np.asarray(X, dtype=float)) for X in (M, C, K))
    u = np.atleast_1d(np.asarray(u0, dtype=float))
    v = np.atleast_1d(np.asarray(v0, dtype=float))
    F = np.atleast_1d(load(0.0))
    a = np.linalg.solve(M, F - C @ v - K @ u)
    out = np.empty((3, n_steps + 1, u.size))
    out[:, 0] = u, v, a
    for k in range(n_steps):
        F_next = np.atleast_1d(load((k + 1) * dt))
        u, v, a = wilson_theta_step(M, C, K, F, F_next, u, v, a, dt, theta)
        F = F_next
        out[:, k + 1] = u, v, a
    return out[0], out[1], out[2]


def newmark_step(M, C, K_next, F_next, u, v, a, dt: float):
    """One step of Newmark's average acceleration (gamma = 1/2, beta = 1/4) of ``M u'' + C u' + K u = F``.

    The equations hold at t + dt with the stiffness and loads there. Returns the new (u, v, a).
    """
    K_hat = K_next + (4.0 / dt**2) * M + (2.0 / dt) * C
    F_hat = F_next + M @ (4.0 / dt**2 * u + 4.0 / dt * v + a) + C @ (2.0 / dt * u + v)
    u_new = _solve(K_hat, F_hat)
    a_new = 4.0 / dt**2 * (u_new - u) - 4.0 / dt * v - a
    v_new = v + dt / 2.0 * (a + a_new)
    return u_new, v_new, a_new


def newmark(M, C, K, load: Callable[[float], np.ndarray], dt: float, n_steps: int, u0, v0):
    """:func:`wilson_theta`'s companion for Newmark's average acceleration."""
    M, C, K = (np.atleast_2d(np.asarray(X, dtype=float)) for X in (M, C, K))
    u = np.atleast_1d(np.asarray(u0, dtype=float))
    v = np.atleast_1d(np.asarray(v0, dtype=float))
    a = np.linalg.solve(M, np.atleast_1d(load(0.0)) - C @ v - K @ u)
    out = np.empty((3, n_steps + 1, u.size))
    out[:, 0] = u, v, a
    for k in range(n_steps):
        u, v, a = newmark_step(M, C, K, np.atleast_1d(load((k + 1) * dt)), u, v, a, dt)
        out[:, k + 1] = u, v, a
    return out[0], out[1], out[2]


def _shift(x: np.ndarray, n_track: int, k_nodes: int, fill) -> np.ndarray:
    """A state moved ``k_nodes`` track nodes on (a track window advancing), new nodes at ``fill``."""
    out = x.copy()
    shift = 4 * k_nodes
    out[:n_track - shift] = x[shift:n_track]
    out[n_track - shift:n_track] = np.tile(fill, k_nodes)
    return out


def reference_vti(model, elevations: np.ndarray, u0: np.ndarray, n_steps: int, start_scan: int = 0,
                  v0=None, a0=None, comp0=None):
    """Integrate the coupled system by assembling it at every (sub-)step (scipy.sparse).

    The same scheme as the fast kernel (:mod:`railmc.kernels.vti`), written on the whole
    coupled matrices: ``K^ = K + c1 M + c3 C + G D G^T`` assembled and solved every step
    (the nonlinear Hertz law by Newton's method on the whole system), the window shifted
    by rebuilding the state. Slow and plain: the oracle of the fast path.

    Parameters
    ----------
    model : railmc.model.VTIModel
    elevations : (n_scans,) profile elevations (m) at the scan grid from scan 0
    u0, v0, a0 : state at ``start_scan`` (v0, a0 default to rest)
    comp0 : (4,) compressions at ``start_scan`` (default: read from u0)

    Returns
    -------
    acc (n_steps, n_rec) of the recorded DOFs, force (n_steps, 4), final (u, v, a, comp).
    """
    from ..kernels.vti import scheme_coefficients

    M, C, K = model.global_matrices()
    sim, lay = model.sim, model.layout
    kH = model.k_hertz
    h, theta, c1, c2, ca, c3, cb, cc, beta = scheme_coefficients(sim.integrator, sim.dt / sim.substeps, sim.theta)
    K_eff = (K + c1 * M + c3 * C).tocsr()
    u = np.array(u0, dtype=float)
    v = np.zeros_like(u) if v0 is None else np.array(v0, dtype=float)
    a = np.zeros_like(u) if a0 is None else np.array(a0, dtype=float)
    comp = model.compression(u, elevations, start_scan) if comp0 is None else np.array(comp0, dtype=float)
    acc = np.empty((n_steps, len(model.record_dofs)))
    force = np.empty((n_steps, 4))
    nt = model.n_track
    origin = lay.window_origin(start_scan)
    for step in range(n_steps):
        s = start_scan + step
        new_origin = lay.window_origin(s + 1)
        if new_origin != origin:
            k = new_origin - origin
            u, v, a = (_shift(u, nt, k, model.node_static), _shift(v, nt, k, np.zeros(4)),
                       _shift(a, nt, k, np.zeros(4)))
            origin = new_origin
        for sub in range(sim.substeps):
            t0, t1 = sub / sim.substeps, (sub + 1) / sim.substeps
            G = model.coupling(s + t1, origin)  # wheel positions at the sub-step's end
            r0 = model.wheel_elevations(elevations, s + t0)
            r1 = model.wheel_elevations(elevations, s + t1)
            r_tau = r0 + theta * (r1 - r0)
            F_hat = model.gravity_at(origin) + M @ (c1 * u + c2 * v + ca * a) + C @ (c3 * u + cb * v + cc * a)
            if model.hertz:
                u_s = _hertz_solve(model, K_eff, G, F_hat, r_tau, u)
            else:
                u_s = spla.spsolve((K_eff + kH * (G @ G.T)).tocsc(), F_hat - kH * (G @ r_tau))
            d_s = G.T @ u_s + r_tau + model.compression_offset
            a_s = c1 * (u_s - u) - c2 * v - ca * a
            a_new = a + (a_s - a) / theta
            u = u + h * v + h * h * (beta * a_new + (0.5 - beta) * a)
            v = v + 0.5 * h * (a_new + a)
            a = a_new
            comp = comp + (d_s - comp) / theta
        acc[step] = a[model.record_dofs]
        force[step] = model.contact_force(comp)
    return acc, force, (u, v, a, comp)


def _hertz_solve(model, K_eff, G, F_hat, r_tau, u_start):
    """Solve ``K^ u + G P(G^T u + r + d0) = F^`` for u by Newton's method on the whole system."""
    u = u_start.copy()
    Gh = model.contact.G
    for _ in range(100):
        d = G.T @ u + r_tau + model.compression_offset
        P = model.contact_force(d)
        residual = K_eff @ u + G @ P - F_hat
        tangent = 1.5 * np.sqrt(np.maximum(d, 0.0)) / Gh**1.5
        du = spla.spsolve((K_eff + G @ sp.diags(tangent) @ G.T).tocsc(), -residual)
        u = u + du
        if np.abs(du).max() < 1e-14:
            break
    return u
