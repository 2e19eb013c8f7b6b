"""Time integration of the coupled vehicle-track system, a batch of candidates at once.

One step of either implicit scheme solves ``K^ u = F^`` with the effective matrix
``K^ = K + c1 M + c3 C`` of the coupled system, split as ``K0 + G D G^T``: ``K0`` is
block-diagonal (the constant banded track block, factored once, and the constant 10 x 10
vehicle block) and ``G D G^T`` carries the four moving wheel couplings. The track part of
the solve is ``y = K0^-1 F^`` (the loads without the contact); the four contact forces ``P``
then follow from the four compressions ``d = G^T u + r``: ``u = y - K0^-1 G P``, so

    d + H P(d) = G^T y + r,   H = G^T K0^-1 G  (4 x 4),

linear for the linear Hertz spring (``P = kH d``: the Woodbury identity) and solved by
Newton's method for the nonlinear law ``P = (max(d, 0) / G_h)^(3/2)`` (loss of contact).

``K0^-1 G`` needs the columns of the inverse track matrix at the rail DOFs under the wheels;
they are computed on demand (one banded solve each) into a small cache indexed by rail DOF
modulo its size. Every candidate shares the wheel positions, hence ``K0^-1 G`` and ``H``; only
right-hand sides differ, so their banded solves are batched, candidate innermost.

The track may be a window that moves with the car by whole elements: before the step to
scan ``s`` the state is shifted so that its first element is :func:`window_origin` of ``s``
(the last nodes enter at the track's static state under its own weight, the first leave).
The window's matrices are those of every window, so the factor and the cache stay valid.

Schemes (coefficients per step, see :data:`COEFFICIENTS`): Wilson-theta (the model
specification, section 4: equations at ``t + theta h``, the coupling and the load vectors'
shape functions at ``t + h``) and Newmark's average acceleration (``gamma = 1/2``,
``beta = 1/4``, equations and coupling at ``t + h``). A scan step may be split into
``substeps`` equal steps; the profile is linear between scans.

The contact state ``comp`` is each wheel's compression at the current scan, interpolated
from the solved compression at ``t + theta h`` as Wilson-theta interpolates accelerations
(for Newmark, ``theta = 1``: the solved one). The reported force is the law at it: reading
the force from the interpolated displacements instead amplifies their error by the contact
spring's stiffness (about 15 times the track's).

Besides the states, the kernels take their arrays in the named groups of
:mod:`railmc.kernels.vti_inputs` (:class:`WheelMotion`, :class:`TrackSystem`,
:class:`VehicleSystem`, :class:`StaticLoads`, :class:`StepScheme`, :class:`ContactLaw`).

State arrays have shape ``(n_candidates, n_dof)``: track DOFs first (node by node,
``[w, theta, z_s, z_ba]``), then the 10 vehicle DOFs.
"""
from __future__ import annotations

import math

import numpy as np

from .banded import band_cholesky_solve_rows, band_cholesky_solve_vector, diagonal_matvec_add
from .decorators import kernel
from .shape import hermite_shape
from .vti_inputs import ContactLaw, StaticLoads, StepScheme, TrackSystem, VehicleSystem, VTIInputs, WheelMotion

__all__ = ["COEFFICIENTS", "LAW_LINEAR", "LAW_HERTZ", "scheme_coefficients", "window_origin", "vti_run", "vti_adjoint",
           "WheelMotion", "TrackSystem", "VehicleSystem", "StaticLoads", "StepScheme", "ContactLaw", "VTIInputs"]

#: Order of the per-step scheme coefficients: sub-step h, theta, c1, c2, ca, c3, cb, cc, beta.
#: ``K^ = K + c1 M + c3 C``; ``F^ = F_tau + M (c1 u + c2 v + ca a) + C (c3 u + cb v + cc a)``;
#: ``a' = a + (a_s - a) / theta`` with ``a_s = c1 (u_s - u) - c2 v - ca a``;
#: ``v' = v + h (a' + a) / 2``; ``u' = u + h v + h^2 (beta a' + (1/2 - beta) a)``.
COEFFICIENTS = ("h", "theta", "c1", "c2", "ca", "c3", "cb", "cc", "beta")
#: Contact laws of :func:`vti_run`.
LAW_LINEAR = 0
LAW_HERTZ = 1
#: Newton iterations of the nonlinear contact, and the compression tolerance (m).
NEWTON_ITERATIONS = 50
NEWTON_TOLERANCE = 1e-15
#: railmc.numerics.WHOLE_NUMBER_TOLERANCE, restated: kernels import nothing else of railmc.
WHOLE_NUMBER_TOLERANCE = 1e-9


def scheme_coefficients(scheme: str, h: float, theta: float) -> np.ndarray:
    """The :data:`COEFFICIENTS` of a step of ``h`` seconds by ``"wilson"`` or ``"newmark"``."""
    if scheme == "wilson":
        tau = theta * h
        return np.array([h, theta, 6.0 / tau**2, 6.0 / tau, 2.0, 3.0 / tau, 2.0, tau / 2.0, 1.0 / 6.0])
    if scheme == "newmark":
        return np.array([h, 1.0, 4.0 / h**2, 4.0 / h, 1.0, 2.0 / h, 1.0, 0.0, 0.25])
    raise ValueError(f"scheme must be 'wilson' or 'newmark', got {scheme!r}")


@kernel
def window_origin(x_lead, ahead, element_length, n_window, n_full):
    """First element of the track window when the leading wheel is at ``x_lead`` (m on the track).

    The window of ``n_window`` elements keeps at least ``ahead`` m of track in front of the
    leading wheel, within the full track of ``n_full`` elements.
    """
    o = int(math.ceil((x_lead + ahead) / element_length - WHOLE_NUMBER_TOLERANCE)) - n_window
    if o > n_full - n_window:
        o = n_full - n_window
    if o < 0:
        o = 0
    return o


@kernel
def _lead(motion, s, t):
    """Leading wheel position on the track (m) at fractional scan ``s + t`` (``0 <= t <= 1``).

    At a constant speed (``motion.lead_track`` empty) ``x0_track + (s + t) dx``; otherwise
    linear between the positions ``lead_track`` gives at every scan.
    """
    lead_track = motion.lead_track
    if lead_track.shape[0] == 0:
        return motion.x0_track + (s + t) * motion.dx
    if t == 0.0:
        return lead_track[s]
    return lead_track[s] + t * (lead_track[s + 1] - lead_track[s])


@kernel
def _origin(motion, s):
    """First element of the track window at scan ``s``."""
    return window_origin(_lead(motion, s, 0.0), motion.window_ahead, motion.element_length, motion.n_elements,
                         motion.n_full_elements)


@kernel
def _wheel_grid(motion, s, t, edge, base, frac):
    """Where each wheel reads the profile at fractional scan ``s + t``: grid point ``base[j] + frac[j]``.

    At a constant speed (``motion.wheel_grid`` empty) the grid points are the scans: the
    wheels stand whole and fractional scans behind the leading one. Otherwise
    ``wheel_grid[edge]`` holds each wheel's fractional grid point at that sub-step edge.
    """
    wheel_grid = motion.wheel_grid
    if wheel_grid.shape[0] == 0:
        for j in range(4):
            base[j] = s - motion.wheel_offset_int[j]
            frac[j] = t - motion.wheel_offset_frac[j]
        return
    for j in range(4):
        g = wheel_grid[edge, j]
        b = int(math.floor(g))
        base[j] = b
        frac[j] = g - b


@kernel
def _elevation(elev, c, base, t, grid_offset):
    """Elevation of candidate ``c`` at fractional scan ``base + t`` (``-1 < t <= 1``), linear between scans."""
    if t > 0.0:
        i0 = base - grid_offset
        w1 = t
    else:
        i0 = base - 1 - grid_offset
        w1 = 1.0 + t
    v0 = elev[c, i0] if i0 >= 0 else 0.0
    v1 = elev[c, i0 + 1] if i0 + 1 >= 0 else 0.0
    return (1.0 - w1) * v0 + w1 * v1


@kernel
def _inverse_column(dof, ab, diag_inv, cache, cache_owner):
    """Row of ``cache`` holding column ``dof`` (a rail DOF) of the inverse track matrix."""
    rail_index = 2 * (dof // 4) + dof % 4
    slot = rail_index % cache.shape[0]
    if cache_owner[slot] != dof:
        col = cache[slot]
        col[:] = 0.0
        col[dof] = 1.0
        band_cholesky_solve_vector(ab, diag_inv, col)
        cache_owner[slot] = dof
    return slot


@kernel
def _invert4(S, Sinv):
    """Sinv = S^-1 of a small non-singular matrix by Gauss-Jordan (S is overwritten)."""
    n = S.shape[0]
    for i in range(n):
        for j in range(n):
            Sinv[i, j] = 1.0 if i == j else 0.0
    for k in range(n):
        piv = 1.0 / S[k, k]
        for j in range(n):
            S[k, j] *= piv
            Sinv[k, j] *= piv
        for i in range(n):
            if i != k:
                f = S[i, k]
                for j in range(n):
                    S[i, j] -= f * S[k, j]
                    Sinv[i, j] -= f * Sinv[k, j]


@kernel
def _hertz_contact(H, b, d, P, J, Jinv, hertz_G):
    """Solve ``d + H P(d) = b`` for the four compressions ``d`` (start: ``d`` as given); write P.

    ``P(d) = (max(d, 0) / hertz_G)^(3/2)``. The left side is the gradient of a convex
    function (H is symmetric positive definite, P increasing), so Newton's method from
    any start is well posed; a step is halved while it does not reduce the residual.
    """
    g15 = hertz_G ** 1.5
    r = np.empty(4)
    dp = np.empty(4)
    trial = np.empty(4)
    for _ in range(NEWTON_ITERATIONS):
        for j in range(4):
            dj = d[j]
            P[j] = (dj ** 1.5) / g15 if dj > 0.0 else 0.0
            dp[j] = 1.5 * math.sqrt(dj) / g15 if dj > 0.0 else 0.0
        norm = 0.0
        for i in range(4):
            acc = d[i] - b[i]
            for j in range(4):
                acc += H[i, j] * P[j]
            r[i] = acc
            norm += acc * acc
        if math.sqrt(norm) < NEWTON_TOLERANCE:
            return
        for i in range(4):
            for j in range(4):
                J[i, j] = H[i, j] * dp[j] + (1.0 if i == j else 0.0)
        _invert4(J, Jinv)
        step = 1.0
        for _ in range(30):
            for i in range(4):
                acc = 0.0
                for j in range(4):
                    acc += Jinv[i, j] * r[j]
                trial[i] = d[i] - step * acc
            tnorm = 0.0
            for i in range(4):
                acc = trial[i] - b[i]
                for j in range(4):
                    tj = trial[j]
                    acc += H[i, j] * ((tj ** 1.5) / g15 if tj > 0.0 else 0.0)
                tnorm += acc * acc
            if tnorm < norm or step < 1e-6:
                break
            step *= 0.5
        for i in range(4):
            d[i] = trial[i]
    for j in range(4):
        P[j] = (d[j] ** 1.5) / g15 if d[j] > 0.0 else 0.0


@kernel
def _couplings(x_lead, wheel_offsets, element_length, n_elements, ab, dinv, cache, owner, avi, inv_k,
               shape, dofs, h, Hm, S):
    """The wheels' couplings with the leading wheel at window-local ``x_lead`` (m).

    Writes each wheel's shape functions ``shape`` and element DOFs ``dofs``, ``h`` (4, n_track)
    the track part of ``K0^-1 g_j``, ``Hm = G^T K0^-1 G`` and ``S = Hm + I / kH``.
    """
    nt = h.shape[1]
    for j in range(4):
        x = x_lead - wheel_offsets[j]
        e = int(x // element_length)
        if e > n_elements - 1:
            e = n_elements - 1
        if e < 0:
            e = 0
        hermite_shape(x - e * element_length, element_length, shape[j])
        dofs[j, 0] = 4 * e
        dofs[j, 1] = 4 * e + 1
        dofs[j, 2] = 4 * e + 4
        dofs[j, 3] = 4 * e + 5
    for j in range(4):
        s0 = _inverse_column(dofs[j, 0], ab, dinv, cache, owner)
        s1 = _inverse_column(dofs[j, 1], ab, dinv, cache, owner)
        s2 = _inverse_column(dofs[j, 2], ab, dinv, cache, owner)
        s3 = _inverse_column(dofs[j, 3], ab, dinv, cache, owner)
        n0, n1, n2, n3 = shape[j, 0], shape[j, 1], shape[j, 2], shape[j, 3]
        col0, col1, col2, col3 = cache[s0], cache[s1], cache[s2], cache[s3]
        hj = h[j]
        for i in range(nt):
            hj[i] = n0 * col0[i] + n1 * col1[i] + n2 * col2[i] + n3 * col3[i]
    for i in range(4):
        for j in range(4):
            acc_s = avi[6 + i, 6 + j]
            for ia in range(4):
                acc_s += shape[i, ia] * h[j, dofs[i, ia]]
            Hm[i, j] = acc_s
            S[i, j] = acc_s + (inv_k if i == j else 0.0)


@kernel
def _shift_window(u, v, a, nt, k_nodes, node_static):
    """Move the track window ``k_nodes`` nodes on: drop the first nodes, add last ones at rest."""
    shift = 4 * k_nodes
    keep = max(0, nt - shift)
    for c in range(u.shape[0]):
        uc, vc, ac = u[c], v[c], a[c]
        for i in range(keep):
            uc[i] = uc[i + shift]
            vc[i] = vc[i + shift]
            ac[i] = ac[i + shift]
        for i in range(keep, nt):
            uc[i] = node_static[(i - keep) % 4]
            vc[i] = 0.0
            ac[i] = 0.0


@kernel
def vti_run(u, v, a, comp, elev, grid_offset, start_scan, n_steps, motion, track, vehicle, loads, scheme, contact):
    """Advance a batch of coupled states ``n_steps`` scans.

    Parameters
    ----------
    u, v, a : (n_cand, n_dof) float64
        State at scan ``start_scan`` (track window at its origin for that scan); updated in
        place to the state at the last scan.
    comp : (n_cand, 4) float64
        Each wheel's contact compression (m) at ``start_scan``; updated in place.
    elev : (n_cand, n_grid) float64
        Profile elevations (m) at the grid points (the leading wheel's scan positions at a
        constant speed); column 0 is grid point ``grid_offset``; points before it read 0.
    grid_offset, start_scan, n_steps : int
        The grid point of ``elev``'s column 0, the scan the states are at, and the scans to advance.
    motion : WheelMotion
        The wheels' positions over the track and the profile, and the track window.
    track : TrackSystem
        The window's matrices and factored effective stiffness (its column cache updated in place).
    vehicle : VehicleSystem
        The car's matrices and the recorded DOFs.
    loads : StaticLoads
        Gravity and the window's weight (zeros for a run linear in the elevations).
    scheme : StepScheme
        The integration's coefficients and sub-steps per scan.
    contact : ContactLaw
        The contact law.

    Returns
    -------
    acc : (n_cand, n_steps, n_rec) float64
        Accelerations of ``vehicle.record_dofs`` at scans ``start_scan + 1 ..``.
    force : (n_cand, n_steps, 4) float64
        Wheel-rail contact forces (N, compression positive) at the same scans.
    """
    nc, n_dof = u.shape
    nt = n_dof - 10
    record_dofs = vehicle.record_dofs
    n_rec = record_dofs.shape[0]
    m_offsets, m_diagonals, c_offsets, c_diagonals, ab, dinv, cache, owner = track
    wheel_offsets, element_length = motion.wheel_offsets, motion.element_length
    mv, cv, avi = vehicle.mass, vehicle.damping, vehicle.effective_inverse
    gravity, end_loads = loads.gravity, loads.end_loads
    n_elements, n_full_elements = motion.n_elements, motion.n_full_elements
    substeps = scheme.substeps
    co = scheme.coefficients
    hs, theta, c1, c2, ca, c3, cb, cc, beta = co[0], co[1], co[2], co[3], co[4], co[5], co[6], co[7], co[8]
    hh = hs * hs
    law, k_hertz, hertz_G, hertz_d0 = contact.law, contact.k_hertz, contact.hertz_G, contact.hertz_d0
    acc = np.empty((nc, n_steps, n_rec))
    force = np.empty((nc, n_steps, 4))

    p = np.empty(n_dof)
    q = np.empty(n_dof)
    y = np.empty((nc, nt))
    yt = np.empty((nt, nc)) if nc > 1 else np.empty((1, 1))
    wv = np.empty(10)
    yv = np.empty((nc, 10))
    b = np.empty(4)
    d = np.empty(4)
    P = np.empty(4)
    r_tau = np.empty((nc, 4))
    h = np.empty((4, nt))  # K0^-1 g_j on the track
    shape = np.empty((4, 4))
    dofs = np.empty((4, 4), dtype=np.int64)
    S = np.empty((4, 4))
    Sinv = np.empty((4, 4))
    Hm = np.empty((4, 4))
    J = np.empty((4, 4))
    Jinv = np.empty((4, 4))
    inv_k = 1.0 / k_hertz
    base0 = np.empty(4, dtype=np.int64)
    base1 = np.empty(4, dtype=np.int64)
    frac0 = np.empty(4)
    frac1 = np.empty(4)

    origin = _origin(motion, start_scan)
    for step in range(n_steps):
        s = start_scan + step
        new_origin = _origin(motion, s + 1)
        if new_origin != origin:
            _shift_window(u, v, a, nt, new_origin - origin, loads.node_static)
            origin = new_origin
        for sub in range(substeps):
            t1 = (sub + 1.0) / substeps  # the sub-step ends at fractional scan s + t1
            t0 = sub / substeps
            _couplings(_lead(motion, s, t1) - origin * element_length, wheel_offsets, element_length, n_elements,
                       ab, dinv, cache, owner, avi, inv_k, shape, dofs, h, Hm, S)
            if law == LAW_LINEAR:
                _invert4(S, Sinv)
            _wheel_grid(motion, s, t0, s * substeps + sub, base0, frac0)
            _wheel_grid(motion, s, t1, s * substeps + sub + 1, base1, frac1)

            # effective load without the contact: F^ = g + M (c1 u + c2 v + ca a) + C (c3 u + cb v + cc a)
            for c in range(nc):
                uc, vc, ac, yc = u[c], v[c], a[c], y[c]
                for i in range(n_dof):
                    p[i] = c1 * uc[i] + c2 * vc[i] + ca * ac[i]
                    q[i] = c3 * uc[i] + cb * vc[i] + cc * ac[i]
                for i in range(nt):
                    yc[i] = gravity[i]
                if origin == 0:
                    yc[0] += end_loads[0, 0]
                    yc[1] += end_loads[0, 1]
                if origin == n_full_elements - n_elements:
                    yc[nt - 4] += end_loads[1, 0]
                    yc[nt - 3] += end_loads[1, 1]
                diagonal_matvec_add(m_offsets, m_diagonals, p, yc)
                diagonal_matvec_add(c_offsets, c_diagonals, q, yc)
                for i in range(10):
                    acc_v = gravity[nt + i]
                    for kk in range(10):
                        acc_v += mv[i, kk] * p[nt + kk] + cv[i, kk] * q[nt + kk]
                    wv[i] = acc_v
                for i in range(10):
                    acc_v = 0.0
                    for kk in range(10):
                        acc_v += avi[i, kk] * wv[kk]
                    yv[c, i] = acc_v
                # irregularity under the wheels at the equations' time: the profile's values at the
                # sub-step's start and end, blended by theta as Wilson-theta blends the loads
                for j in range(4):
                    r0 = _elevation(elev, c, base0[j], frac0[j], grid_offset)
                    r1 = _elevation(elev, c, base1[j], frac1[j], grid_offset)
                    r_tau[c, j] = r0 + theta * (r1 - r0)

            band_cholesky_solve_rows(ab, dinv, y, yt)

            for c in range(nc):
                uc, vc, ac, yc, yvc = u[c], v[c], a[c], y[c], yv[c]
                # compressions without contact forces, then the forces
                for j in range(4):
                    gy = -yvc[6 + j]
                    for ia in range(4):
                        gy += shape[j, ia] * yc[dofs[j, ia]]
                    b[j] = gy + r_tau[c, j] + hertz_d0
                if law == LAW_LINEAR:
                    for j in range(4):
                        P[j] = Sinv[j, 0] * b[0] + Sinv[j, 1] * b[1] + Sinv[j, 2] * b[2] + Sinv[j, 3] * b[3]
                        d[j] = P[j] * inv_k
                else:
                    for j in range(4):
                        d[j] = comp[c, j]
                    _hertz_contact(Hm, b, d, P, J, Jinv, hertz_G)
                for j in range(4):
                    comp[c, j] += (d[j] - comp[c, j]) / theta
                l0, l1, l2, l3 = P[0], P[1], P[2], P[3]
                h0, h1, h2, h3 = h[0], h[1], h[2], h[3]
                for i in range(nt):
                    us = yc[i] - (h0[i] * l0 + h1[i] * l1 + h2[i] * l2 + h3[i] * l3)
                    a_old = ac[i]
                    a_s = c1 * (us - uc[i]) - c2 * vc[i] - ca * a_old
                    a_new = a_old + (a_s - a_old) / theta
                    uc[i] += hs * vc[i] + hh * (beta * a_new + (0.5 - beta) * a_old)
                    vc[i] += 0.5 * hs * (a_new + a_old)
                    ac[i] = a_new
                for i in range(10):
                    us = yvc[i] + avi[i, 6] * l0 + avi[i, 7] * l1 + avi[i, 8] * l2 + avi[i, 9] * l3
                    kd = nt + i
                    a_old = ac[kd]
                    a_s = c1 * (us - uc[kd]) - c2 * vc[kd] - ca * a_old
                    a_new = a_old + (a_s - a_old) / theta
                    uc[kd] += hs * vc[kd] + hh * (beta * a_new + (0.5 - beta) * a_old)
                    vc[kd] += 0.5 * hs * (a_new + a_old)
                    ac[kd] = a_new
        for c in range(nc):
            for kr in range(n_rec):
                acc[c, step, kr] = a[c, record_dofs[kr]]
            for j in range(4):
                dj = comp[c, j]
                if law == LAW_LINEAR:
                    force[c, step, j] = k_hertz * dj
                else:
                    force[c, step, j] = (dj / hertz_G) ** 1.5 if dj > 0.0 else 0.0
    return acc, force


@kernel
def _elevation_adjoint(grad, c, base, t, grid_offset, value):
    """Add ``value`` times the weights :func:`_elevation` reads at fractional scan ``base + t`` into ``grad[c]``."""
    if t > 0.0:
        i0 = base - grid_offset
        w1 = t
    else:
        i0 = base - 1 - grid_offset
        w1 = 1.0 + t
    if i0 >= 0:
        grad[c, i0] += (1.0 - w1) * value
    if i0 + 1 >= 0:
        grad[c, i0 + 1] += w1 * value


@kernel
def vti_adjoint(ybar, grad, grid_offset, start_scan, n_steps, motion, track, vehicle, scheme, contact):
    """The transpose of :func:`vti_run`'s map from elevations to recorded accelerations (linear law).

    :func:`vti_run` from a zero state with no gravity is linear in the elevations:
    ``acc = G elev``. This returns ``G^T ybar`` by running every (sub-)step's transpose
    backwards: the adjoint state (of u, v, a) starts at zero after the last scan, takes
    ``ybar`` at every recorded scan, and each step hands back the elevations' share of it.

    Parameters
    ----------
    ybar : (n_cand, n_steps, n_rec) float64
        Weights of the recorded accelerations at scans ``start_scan + 1 ..``.
    grad : (n_cand, n_grid) float64
        Accumulates ``G^T ybar`` over the elevations, column 0 at grid point ``grid_offset``.
    grid_offset, start_scan, n_steps, motion, track, vehicle, scheme
        As for :func:`vti_run` (the same layout, matrices and scheme).
    contact : ContactLaw
        The contact law; the adjoint is of the linear spring ``contact.k_hertz``.
    """
    nc = ybar.shape[0]
    m_offsets, m_diagonals, c_offsets, c_diagonals, ab, dinv, cache, owner = track
    wheel_offsets, element_length, n_elements = motion.wheel_offsets, motion.element_length, motion.n_elements
    nt = ab.shape[1]
    n_dof = nt + 10
    record_dofs = vehicle.record_dofs
    n_rec = record_dofs.shape[0]
    mv, cv, avi = vehicle.mass, vehicle.damping, vehicle.effective_inverse
    substeps = scheme.substeps
    co = scheme.coefficients
    hs, theta, c1, c2, ca, c3, cb, cc, beta = co[0], co[1], co[2], co[3], co[4], co[5], co[6], co[7], co[8]
    hh = hs * hs
    k_hertz = contact.k_hertz
    ub = np.zeros((nc, n_dof))  # adjoints of the state after the current (sub-)step
    vb = np.zeros((nc, n_dof))
    ab_ = np.zeros((nc, n_dof))
    fb = np.empty((nc, nt))
    ft = np.empty((nt, nc)) if nc > 1 else np.empty((1, 1))
    fbv = np.empty((nc, 10))
    usb = np.empty(n_dof)
    pb = np.empty(n_dof)
    qb = np.empty(n_dof)
    Pb = np.empty(4)
    bb = np.empty((nc, 4))
    h = np.empty((4, nt))
    shape = np.empty((4, 4))
    dofs = np.empty((4, 4), dtype=np.int64)
    S = np.empty((4, 4))
    Sinv = np.empty((4, 4))
    Hm = np.empty((4, 4))
    inv_k = 1.0 / k_hertz
    base0 = np.empty(4, dtype=np.int64)
    base1 = np.empty(4, dtype=np.int64)
    frac0 = np.empty(4)
    frac1 = np.empty(4)

    for step in range(n_steps - 1, -1, -1):
        s = start_scan + step
        origin = _origin(motion, s + 1)
        for c in range(nc):  # the accelerations recorded at scan s + 1
            for kr in range(n_rec):
                ab_[c, record_dofs[kr]] += ybar[c, step, kr]
        for sub in range(substeps - 1, -1, -1):
            t1 = (sub + 1.0) / substeps
            t0 = sub / substeps
            _couplings(_lead(motion, s, t1) - origin * element_length, wheel_offsets, element_length, n_elements,
                       ab, dinv, cache, owner, avi, inv_k, shape, dofs, h, Hm, S)
            _invert4(S, Sinv)
            _wheel_grid(motion, s, t0, s * substeps + sub, base0, frac0)
            _wheel_grid(motion, s, t1, s * substeps + sub + 1, base1, frac1)
            for c in range(nc):
                ubc, vbc, abc = ub[c], vb[c], ab_[c]
                # v' = v + h (a' + a) / 2 and u' = u + h v + h^2 (beta a' + (1/2 - beta) a)
                # a' = (1 - 1/theta) a + a_s / theta; a_s = c1 (u_s - u) - c2 v - ca a
                for i in range(n_dof):
                    a_new_b = abc[i] + 0.5 * hs * vbc[i] + hh * beta * ubc[i]
                    a_old_b = 0.5 * hs * vbc[i] + hh * (0.5 - beta) * ubc[i] + (1.0 - 1.0 / theta) * a_new_b
                    asb = a_new_b / theta
                    usb[i] = c1 * asb
                    vbc[i] = vbc[i] + hs * ubc[i] - c2 * asb
                    ubc[i] = ubc[i] - c1 * asb
                    abc[i] = a_old_b - ca * asb
                # u_s = y - K0^-1 G P: the forces' adjoint, then P = Sinv b
                for j in range(4):
                    acc_p = 0.0
                    hj = h[j]
                    for i in range(nt):
                        acc_p -= hj[i] * usb[i]
                    for i in range(10):
                        acc_p += avi[i, 6 + j] * usb[nt + i]
                    Pb[j] = acc_p
                fbc = fb[c]
                for i in range(nt):
                    fbc[i] = usb[i]
                for j in range(4):
                    bj = Sinv[0, j] * Pb[0] + Sinv[1, j] * Pb[1] + Sinv[2, j] * Pb[2] + Sinv[3, j] * Pb[3]
                    bb[c, j] = bj
                    for ia in range(4):
                        fbc[dofs[j, ia]] += shape[j, ia] * bj
                    usb[nt + 6 + j] -= bj
                for i in range(10):
                    acc_v = 0.0
                    for kk in range(10):
                        acc_v += avi[kk, i] * usb[nt + kk]
                    fbv[c, i] = acc_v
                # the irregularity's share: r_tau = (1 - theta) r0 + theta r1 under each wheel
                for j in range(4):
                    _elevation_adjoint(grad, c, base0[j], frac0[j], grid_offset, (1.0 - theta) * bb[c, j])
                    _elevation_adjoint(grad, c, base1[j], frac1[j], grid_offset, theta * bb[c, j])
            # y = K0^-1 F: the transposed solve (K0 is symmetric)
            band_cholesky_solve_rows(ab, dinv, fb, ft)
            for c in range(nc):
                ubc, vbc, abc, fbc = ub[c], vb[c], ab_[c], fb[c]
                # F = M p + C q (symmetric) and p = c1 u + c2 v + ca a, q = c3 u + cb v + cc a
                for i in range(n_dof):
                    pb[i] = 0.0
                    qb[i] = 0.0
                diagonal_matvec_add(m_offsets, m_diagonals, fbc, pb[:nt])
                diagonal_matvec_add(c_offsets, c_diagonals, fbc, qb[:nt])
                for i in range(10):
                    acc_p = 0.0
                    acc_q = 0.0
                    for kk in range(10):
                        acc_p += mv[kk, i] * fbv[c, kk]
                        acc_q += cv[kk, i] * fbv[c, kk]
                    pb[nt + i] = acc_p
                    qb[nt + i] = acc_q
                for i in range(n_dof):
                    ubc[i] += c1 * pb[i] + c3 * qb[i]
                    vbc[i] += c2 * pb[i] + cb * qb[i]
                    abc[i] += ca * pb[i] + cc * qb[i]
        # the window's move before this step: the kept nodes' adjoints go back where they came from
        previous = _origin(motion, s)
        if previous != origin:
            shift = 4 * (origin - previous)
            keep = max(0, nt - shift)
            for c in range(nc):
                for X in (ub, vb, ab_):
                    row = X[c]
                    for i in range(nt - 1, -1, -1):
                        row[i] = row[i - shift] if i >= shift and i - shift < keep else 0.0
