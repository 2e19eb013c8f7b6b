"""Simulate the vehicle over a rail profile: the public entry of the VTI."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import xarray as xr

from .model.coupled import VTIModel
from .model.integrate import reference_vti
from .model.layout import RunLayout
from .model.vehicle import CHANNELS, RECORDED_DOFS, is_rate, rate_from_rest
from .numerics import FRACTION_TOLERANCE
from .params import (
    SIMULATION_METHODS,
    ContactParams,
    SimulationParams,
    SpeedProfile,
    TrackParams,
    VehicleParams,
    params_attrs,
    params_from_attrs,
    resolve_params,
)
from .resources import check_memory

__all__ = ["METHODS", "MAX_ELEVATION", "resolve_params", "as_profile", "simulate", "params_attrs",
           "params_from_attrs"]

METHODS = SIMULATION_METHODS
#: Largest plausible rail elevation (m): a profile beyond it is almost surely in millimetres.
MAX_ELEVATION = 0.1


def as_profile(profile, spacing: float | None = None) -> xr.DataArray:
    """Validate a user profile (DataArray over ``x`` in m, or a 1-D array with ``spacing``)."""
    if isinstance(profile, xr.DataArray):
        if profile.ndim != 1 or "x" not in profile.dims:
            raise ValueError(f"profile must be 1-D over dim 'x', got dims {profile.dims}")
        if spacing is not None:
            raise ValueError("spacing is only for plain arrays; a DataArray carries its x coordinate")
        if "x" not in profile.coords:
            raise ValueError("profile has no 'x' coordinate (m)")
        x = np.asarray(profile["x"].values, dtype=float)
        values = np.asarray(profile.values)
        units = str(profile.attrs.get("units", "m")).strip()
        if units not in ("m", "mm"):
            raise ValueError(f"profile units must be 'm' or 'mm', got {units!r}")
        if units == "mm" and np.issubdtype(values.dtype, np.number):
            values = values * 1e-3
    elif isinstance(profile, (np.ndarray, list, tuple)):
        values = np.asarray(profile)
        if values.ndim != 1:
            raise ValueError(f"profile must be 1-D, got shape {values.shape}")
        if spacing is None:
            raise ValueError("a plain-array profile needs spacing= (m between samples)")
        if not (np.isfinite(spacing) and spacing > 0):
            raise ValueError(f"spacing must be > 0 m, got {spacing!r}")
        x = spacing * np.arange(values.size)
    else:
        raise TypeError(f"profile must be an xarray.DataArray or a 1-D array, got {type(profile).__name__}")
    if not np.issubdtype(values.dtype, np.number):
        raise TypeError(f"profile values must be numbers, got dtype {values.dtype}")
    values = values.astype(float)
    if values.size < 2:
        raise ValueError("profile needs at least two samples")
    if not np.all(np.isfinite(values)):
        raise ValueError(f"profile has {np.count_nonzero(~np.isfinite(values))} non-finite value(s)")
    if not (np.all(np.isfinite(x)) and np.all(np.diff(x) > 0)):
        raise ValueError("profile x coordinate must be finite and strictly increasing")
    peak = float(np.abs(values).max())
    if peak > MAX_ELEVATION:
        raise ValueError(f"profile elevations reach {peak:.4g} m, more than a rail's {MAX_ELEVATION} m: they are "
                         "almost surely in millimetres; give metres, or set the DataArray's units attribute to 'mm'")
    return xr.DataArray(values, dims="x", coords={"x": x}, name="profile", attrs={"units": "m"})


def taper_window(xi: np.ndarray, length: float, taper: float) -> np.ndarray:
    """Raised-cosine weights bringing the profile in over ``taper`` m at both ends."""
    w = np.ones_like(xi)
    if taper > 0:
        t = min(taper, length / 2)
        for d in (xi, length - xi):
            ramp = d < t
            w[ramp] *= 0.5 * (1 - np.cos(np.pi * np.clip(d[ramp], 0, None) / t))
    return w


@dataclass
class PreparedRun:
    """A profile laid on the scan grid of a run, with the model that runs it."""

    layout: RunLayout
    model: VTIModel
    elevations: np.ndarray  # (n_grid,) m at the profile grid (the scans at a constant speed)
    x_start: float  # profile-frame x of the profiled section's start

    @property
    def scan_x(self) -> np.ndarray:
        return self.x_start + self.layout.scan_x


def prepare_run(profile: xr.DataArray, vehicle, track, contact, sim, duration=None) -> PreparedRun:
    x = profile["x"].values
    x_start, length = float(x[0]), float(x[-1] - x[0])
    layout = RunLayout.build(length, vehicle, track, sim, duration)
    n_dof = 4 * (layout.n_elements + 1) + 10
    # outputs (10 recorded accelerations, 4 forces, their dataset's copies) and elevations per scan; matrices,
    # factor and inverse-column cache per DOF
    check_memory(280.0 * layout.n_scans + 8.0 * layout.n_grid + 800.0 * n_dof, f"a run over {length:g} m of profile")
    xi = layout.grid_x
    inside = (xi >= -FRACTION_TOLERANCE) & (xi <= length + FRACTION_TOLERANCE)
    elev = np.zeros(layout.n_grid)
    tapered = profile.values * taper_window(x - x_start, length, sim.taper_length)
    elev[inside] = np.interp(xi[inside], x - x_start, tapered)
    return PreparedRun(layout, VTIModel(layout, vehicle, track, contact, sim), elev, x_start)


def simulate(profile, *, vehicle: VehicleParams | None = None, track: TrackParams | None = None,
             contact: ContactParams | None = None, sim: SimulationParams | None = None,
             method: str = "fast", spacing: float | None = None,
             duration: float | None = None) -> xr.Dataset:
    """Run the vehicle over a rail profile and return its responses scan by scan.

    The profile is laid between flat lead-in and lead-out track, tapered in and out over
    ``sim.taper_length``, sampled at the leading wheel's scan positions (linear between
    them); the run starts from the static equilibrium of the coupled system. At a speed
    that varies (``sim.speed`` a :class:`railmc.params.SpeedProfile`) the scans stay ``dt``
    apart in time, the leading wheel's positions follow the speed, and the profile is
    sampled on a grid of the distance per scan at the lowest speed.

    Parameters
    ----------
    profile : xarray.DataArray or array_like
        Elevations (m) over dim ``x`` (m); a plain array needs ``spacing`` (m).
    vehicle, track, contact, sim : parameter sets, optional
        Defaults of :mod:`railmc.params` when None.
    method : {"fast", "reference"}
        The Numba kernel, or the per-step sparse assembly (slow; the oracle).
    duration : float, optional
        Simulated time (s); default: until the vehicle reaches the lead-out's end.

    Returns
    -------
    xarray.Dataset
        Over dim ``scan`` (coords ``x``: leading wheel position in the profile's frame, m;
        ``time``, s) and ``wheel``: every channel of :data:`railmc.model.vehicle.CHANNELS`
        (``bogie_acceleration``, ``body_acceleration``, the axle boxes'
        ``axle_box_acceleration_1`` .. ``_4``, m/s^2, numbered from the front, and the
        pitch accelerations, rad/s^2, and the gyros' ``bogie_pitch_rate`` and
        ``trailing_bogie_pitch_rate``, rad/s, the pitch accelerations' cumulative trapezoid
        in time from the run's start at rest, :func:`railmc.model.vehicle.rate_from_rest`:
        the integrator's own velocity), ``profile`` (m, under the leading wheel), ``speed``
        (m/s), ``contact_force`` (N).
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    vehicle, track, contact, sim = resolve_params(vehicle, track, contact, sim)
    prof = as_profile(profile, spacing)
    run = prepare_run(prof, vehicle, track, contact, sim, duration)
    model, n = run.model, run.layout.n_scans
    u0 = model.static_state(run.elevations)
    comp0 = model.compression(u0, run.elevations, 0)
    acc = np.zeros((n, len(model.record_dofs)))
    force = np.zeros((n, 4))
    force[0] = model.contact_force(comp0)
    if method == "fast":
        U = u0[None, :].copy()
        V, A = np.zeros_like(U), np.zeros_like(U)
        a_run, f_run = model.run(U, V, A, comp0[None, :].copy(), run.elevations[None, :], 0, n - 1)
        acc[1:], force[1:] = a_run[0], f_run[0]
    else:
        acc[1:], force[1:], _ = reference_vti(model, run.elevations, u0, n - 1, comp0=comp0)
    return simulation_dataset(run, acc, force, method)


#: How ``contact_force`` is computed, as the dataset's attrs say.
CONTACT_FORCE_READING = (
    "the contact law at each wheel's compression, interpolated from the compression solved at the "
    "scheme's equation time (t + theta h for Wilson-theta, t + h for Newmark) as the scheme interpolates "
    "accelerations; not kH (w_r + r - z_w) of the interpolated displacements, whose error the contact "
    "spring amplifies")


def simulation_dataset(run: PreparedRun, acc, force, method: str) -> xr.Dataset:
    from . import __version__

    model, lay = run.model, run.layout
    n = lay.n_scans
    first = lay.profile_scans
    sim = model.sim
    # a gyro's rate: the pitch acceleration's cumulative trapezoid from the run's start at rest (its first row, 0)
    channels = {name: ("scan", rate_from_rest(acc[:, RECORDED_DOFS.index(dof)], sim.dt) if is_rate(name)
                       else acc[:, RECORDED_DOFS.index(dof)], {"units": units, "long_name": long_name})
                for name, (dof, units, long_name) in CHANNELS.items()}
    times = sim.dt * np.arange(n)
    if lay.varies:
        under_lead = np.interp(lay.scan_x, lay.grid_x, run.elevations, left=0.0, right=0.0)
        speed_profile = sim.speed
        assert isinstance(speed_profile, SpeedProfile), "prepare_run's layout varies only at a SpeedProfile"
        speed = speed_profile.speed_at(times if speed_profile.over == "time" else lay.scan_x)
    else:
        under_lead = run.elevations
        speed = np.full(n, sim.speed)
    out_of_contact = (force <= 0).mean(axis=0) if model.hertz else np.zeros(4)
    ds = xr.Dataset(
        {
            **channels,
            "profile": ("scan", under_lead, {"units": "m", "long_name": "rail elevation under the leading wheel"}),
            "speed": ("scan", speed, {"units": "m s-1", "long_name": "vehicle speed"}),
            "contact_force": (("scan", "wheel"), force,
                              {"units": "N", "long_name": "wheel-rail contact force (compression positive)",
                               "computed_as": CONTACT_FORCE_READING}),
            "contact_loss": ("wheel", out_of_contact, {"units": "1", "long_name": "fraction of scans out of contact"}),
        },
        coords={
            "scan": ("scan", np.arange(n)),
            "x": ("scan", run.scan_x, {"units": "m", "long_name": "leading wheel position"}),
            "time": ("scan", times, {"units": "s", "long_name": "time"}),
            "wheel": ("wheel", np.arange(1, 5)),
            "wheel_offset": ("wheel", np.asarray(lay.wheel_offsets),
                             {"units": "m", "long_name": "distance behind the leading wheel"}),
        },
        attrs={
            **params_attrs(model.vehicle, model.track, model.contact, model.sim),
            "method": method,
            "k_hertz": model.k_hertz,
            "profile_length": lay.profile_length,
            "track_length": lay.n_full_elements * lay.element_length,
            "track_window": lay.n_elements * lay.element_length,
            "profile_start": run.x_start,
            "grid_spacing": lay.dx,
            "first_profile_scan": int(first[0]) if first.size else -1,
            "last_profile_scan": int(first[-1]) if first.size else -1,
            "min_contact_force": float(force.min()),
            "contact_tension_scans": int(np.count_nonzero((force < 0).any(axis=1))),
            "railmc_version": __version__,
        },
    )
    return ds
