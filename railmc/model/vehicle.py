"""The 2D car: 10 degrees of freedom on primary and secondary suspensions.

DOF order: car body bounce and pitch (z_c, phi_c), front bogie (z_b1, phi_b1), rear bogie
(z_b2, phi_b2), wheelsets z_w1..z_w4 (w1 leading). z is upward, pitch positive when the
front rises, so a point at offset ``a`` (forward positive) of a body moves ``z + a phi``.
"""
from __future__ import annotations

import numpy as np

from ..params import GRAVITY, VehicleParams

#: Names of the vehicle DOFs in matrix order.
VEHICLE_DOFS = ("z_c", "phi_c", "z_b1", "phi_b1", "z_b2", "phi_b2", "z_w1", "z_w2", "z_w3", "z_w4")
N_VEHICLE_DOF = len(VEHICLE_DOFS)
#: Index of the leading bogie's bounce DOF.
BOGIE_BOUNCE = 2
#: Index of the car body bounce DOF.
BODY_BOUNCE = 0
#: Indices of the four wheelset DOFs.
WHEEL_DOFS = (6, 7, 8, 9)
#: DOFs whose accelerations a run records: the car body's and both bogies' bounce and pitch, then the four
#: wheelsets' bounce (the axle boxes' vertical accelerations, the leading wheelset first).
RECORDED_DOFS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 9)
#: The recorded channels as dataset variables: name -> (DOF, units, long name): the DOFs' accelerations, and the
#: bogies' pitch rates (:data:`RATE_CHANNELS`), their pitch DOF's velocity.
CHANNELS = {
    "bogie_acceleration": (2, "m s-2", "leading bogie vertical acceleration"),
    "trailing_bogie_acceleration": (4, "m s-2", "trailing bogie vertical acceleration"),
    "bogie_pitch_acceleration": (3, "rad s-2", "leading bogie pitch acceleration"),
    "trailing_bogie_pitch_acceleration": (5, "rad s-2", "trailing bogie pitch acceleration"),
    "body_acceleration": (0, "m s-2", "car body vertical acceleration"),
    "body_pitch_acceleration": (1, "rad s-2", "car body pitch acceleration"),
    "axle_box_acceleration_1": (6, "m s-2", "axle box vertical acceleration, wheelset 1 (the leading)"),
    "axle_box_acceleration_2": (7, "m s-2", "axle box vertical acceleration, wheelset 2"),
    "axle_box_acceleration_3": (8, "m s-2", "axle box vertical acceleration, wheelset 3"),
    "axle_box_acceleration_4": (9, "m s-2", "axle box vertical acceleration, wheelset 4 (the trailing)"),
    "bogie_pitch_rate": (3, "rad/s", "leading bogie pitch rate"),
    "trailing_bogie_pitch_rate": (5, "rad/s", "trailing bogie pitch rate"),
}
#: The gyros' channels, each a bogie's pitch rate (rad/s: a gyro measures the rate, not the acceleration), by the
#: channel whose acceleration it integrates. Both integrators step the velocity by the trapezoid of the
#: accelerations, ``v' = v + h (a + a') / 2`` (model specification, section 4), and every run starts at rest, so the
#: rate at a run's scans is the cumulative trapezoid of the pitch acceleration recorded there
#: (:func:`rate_from_rest`): exactly the integrator's velocity with one step per scan (``sim.substeps = 1``, the
#: default), its trapezoid over the scans with sub-steps.
RATE_CHANNELS = {"bogie_pitch_rate": "bogie_pitch_acceleration",
                 "trailing_bogie_pitch_rate": "trailing_bogie_pitch_acceleration"}
#: The variable of a recording (:func:`railmc.read_recording`) holding the logger's own samples of the leading
#: bogie's bounce; every other channel's is ``sample_<channel>`` (:func:`sample_variable`).
BOUNCE_SAMPLES = "sample_acceleration"


def rate_from_rest(acc: np.ndarray, dt: float, axis: int = 0) -> np.ndarray:
    """The rate of a run from rest: the cumulative trapezoid of its accelerations ``acc`` along ``axis``.

    ``acc`` holds the accelerations at the scans ``1 .. n`` (``dt`` s apart) after a start
    at rest (rate 0, acceleration 0 at scan 0; a row of zeros for scan 0 itself changes
    nothing): ``v_k = dt * sum_{i <= k} (a_{i-1} + a_i) / 2 = dt * (sum_{i <= k} a_i - a_k / 2)``.
    A linear operator in time, whose transpose is :func:`rate_from_rest_adjoint`.
    """
    acc = np.asarray(acc, dtype=float)
    return dt * (np.cumsum(acc, axis=axis) - 0.5 * acc)


def rate_from_rest_adjoint(weights: np.ndarray, dt: float, axis: int = 0) -> np.ndarray:
    """The transpose of :func:`rate_from_rest`: weights on the rates as weights on the accelerations.

    ``(T^T w)_i = dt * (sum_{k >= i} w_k - w_i / 2)``, a reverse cumulative sum along ``axis``.
    """
    w = np.asarray(weights, dtype=float)
    reverse = np.flip(np.cumsum(np.flip(w, axis=axis), axis=axis), axis=axis)
    return dt * (reverse - 0.5 * w)


def is_rate(channel: str) -> bool:
    """Whether a channel (a key of :data:`CHANNELS`) is a rate (:data:`RATE_CHANNELS`), not an acceleration."""
    return channel in RATE_CHANNELS


def sample_variable(channel: str) -> str:
    """The variable of a recording holding the logger's own samples of ``channel`` (a key of :data:`CHANNELS`)."""
    return BOUNCE_SAMPLES if channel == "bogie_acceleration" else f"sample_{channel}"


#: The axle boxes' channels, wheelset 1 (the leading, ``z_w1``, :data:`WHEEL_DOFS`' first) to 4: each wheel's
#: vertical acceleration, which sees the track under that wheel directly.
AXLE_BOX_CHANNELS = tuple(f"axle_box_acceleration_{k}" for k in range(1, 5))


def _suspension_elements(vehicle: VehicleParams):
    """Yield (a, k, c) for every spring-damper: deformation ``d = a @ u``."""
    half_v, half_b = vehicle.Lv / 2, vehicle.Lb / 2
    for bogie, offset in ((2, half_v), (4, -half_v)):
        a = np.zeros(N_VEHICLE_DOF)
        a[bogie] = 1.0
        a[0] = -1.0
        a[1] = -offset
        yield a, vehicle.ks, vehicle.cs
    for wheel, bogie, offset in ((6, 2, half_b), (7, 2, -half_b), (8, 4, half_b), (9, 4, -half_b)):
        a = np.zeros(N_VEHICLE_DOF)
        a[wheel] = 1.0
        a[bogie] = -1.0
        a[bogie + 1] = -offset
        yield a, vehicle.kpw, vehicle.cpw


def vehicle_matrices(vehicle: VehicleParams | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mass, damping and stiffness matrices of the car (10 x 10, SI).

    The wheelsets are free here: their contact with the rail is added by the coupling.

    Parameters
    ----------
    vehicle : VehicleParams, optional
        Defaults to the paper's car.

    Returns
    -------
    M, C, K : numpy.ndarray
        Symmetric 10 x 10 matrices in :data:`VEHICLE_DOFS` order, scaled by
        ``vehicle.side_fraction``.
    """
    vehicle = vehicle or VehicleParams()
    s = vehicle.side_fraction
    mw, mb = vehicle.mw, vehicle.mb
    M = s * np.diag([vehicle.mv, vehicle.Iv, mb, vehicle.Ib, mb, vehicle.Ib, mw, mw, mw, mw])
    C = np.zeros((N_VEHICLE_DOF, N_VEHICLE_DOF))
    K = np.zeros((N_VEHICLE_DOF, N_VEHICLE_DOF))
    for a, k, c in _suspension_elements(vehicle):
        aa = np.outer(a, a)
        K += s * k * aa
        C += s * c * aa
    return M, C, K


def vehicle_gravity(vehicle: VehicleParams | None = None) -> np.ndarray:
    """Gravity load vector (N) on the vehicle DOFs (downward = negative)."""
    M, _, _ = vehicle_matrices(vehicle)
    g = np.zeros(N_VEHICLE_DOF)
    bounce = [0, 2, 4, 6, 7, 8, 9]
    g[bounce] = -GRAVITY * np.diag(M)[bounce]
    return g
