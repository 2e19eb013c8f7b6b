"""railmc's coupled VTI against scipy's solve_ivp on the same ODE (MODEL.md sections 1-4).

The ODE (tests/oracles.py) is written from the model specification, sharing no code with railmc
beyond the uncoupled matrices (``track_matrices``, ``vehicle_matrices``, validated elsewhere):

    M u'' + C u' + K(t) u = F(t),   K(t) = K0 + kH sum_j g_j g_j^T,
    F(t) = gravity - kH sum_j r(x_j(t)) g_j,

with g_j = (cubic Hermite N(x_j) on the (w, theta) DOFs of both nodes of the element under
wheel j, -1 on z_wj), kH = 1.5 P0^(1/3) / G, x_j(t) the wheel positions moving at constant
speed and r the (tapered) harmonic rail profile. It starts from its own static equilibrium at
railmc's first leading-wheel position and is integrated by an explicit Runge-Kutta method,
4000 times more accurately than the smallest gap it measures.

Wilson-theta as specified evaluates the moving coupling at t + dt (not t + theta dt), an O(dt)
term, and reads the profile linearly between scans, an O(dx^2) = O(dt^2) term; so railmc's
gap to the ODE must shrink with an order between 1 and 2 as dt falls.

Configuration (chosen so that the oracle costs a few seconds; see the comments below):
72 km/h for 1 s, profile 2 mm x sin(2 pi x / 3 m) over 16 m tapered over 3 m, track of
71 elements (the whole car 2 m clear of both free ends), dt = 2, 1, 0.5, 0.25 ms.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import xarray as xr
from oracles import CoupledODE, harmonic_samples, tapered_harmonic

import railmc
from railmc import SimulationParams, VehicleParams
from railmc.model.vehicle import AXLE_BOX_CHANNELS, CHANNELS

# -- configuration --------------------------------------------------------------------
SPEED = 72.0 / 3.6  # m/s; 1 s covers 20 m of track, so the track stays short (n = 298 DOFs)
DURATION = 1.0  # s
DT_COARSE = 0.002  # s, the specification's scan interval
REFINEMENTS = (1, 2, 4, 8)  # dt = DT_COARSE / q
END_CLEARANCE = 2.0  # m between the outer wheels and the free track ends (railmc default 5)
SCANS_BEFORE = 2  # coarse scans of flat track before the profile starts
WAVELENGTH = 3.0  # m: 6.7 Hz at 72 km/h, near the bogie bounce on the primary suspension,
AMPLITUDE = 2e-3  # m    and equal to the axle spacing, so both axles of a bogie move in phase
PROFILE_LENGTH = 16.0  # m: the leading bogie passes all of it within DURATION
TAPER = 3.0  # m, sim.taper_length (railmc's raised cosine, reproduced in the ODE's r(x))
PROFILE_SPACING = 0.005  # m: every scan (40 mm apart at 2 ms, 5 mm at 0.25 ms) falls on a
#                          sample, so railmc's elevations at the scans are r(x) to round-off and
#                          its linear interpolation between scans is the only one

# Oracle: RK23. The coupled system's largest eigenvalue is |lambda| = 6.45e4 rad/s
# (undamped 10.6 kHz: the rail rotation DOFs under the 1.3e9 N/m contact springs), so every
# explicit method is held at h ~ 1.7 / |lambda| = 2.7e-5 s by stability, far below what
# accuracy needs; RK23 is the cheapest per unit time there (3 evaluations per step, about
# 1.25e5 per simulated second; DOP853 needs 2e5, RK45 3.5e5). Measured over the whole 1 s
# against DOP853 at rtol 1e-7 (8.1e5 evaluations): max |error| of the bogie acceleration
# 4.1e-7 m/s^2 at rtol 1e-3 (DOP853 at rtol 1e-3: 4.4e-8), i.e. 1/4000 of the smallest gap
# asserted below (1.7e-3 m/s^2). Implicit methods lose here: the moving wheels keep exciting
# the 10 kHz rail modes, so even with the analytic Jacobian Radau / BDF / LSODA needed 1.6e4 to
# 1.3e5 evaluations and 800 to 6500 dense LU factorisations (596 x 596) for the first 0.05 s
# at rtol 1e-4 .. 1e-8, i.e. 15-165 s, against 0.6 s for RK23.
# Integrating piecewise between element crossings (where the forcing is only C1 in time)
# changed nothing measurable for these stability-limited steps, so the ODE runs in one go.
ORACLE = dict(method="RK23", rtol=1e-3, atol=1e-8)

# -- what the gaps (railmc minus ODE) must show, bogie vertical acceleration over the whole 1 s --
# Refining dt (the scans with it): Wilson-theta as specified evaluates the moving coupling at
# t + dt, not t + theta dt, an O(dt) term, and the profile sampled at the scans is read linearly
# between them, an O(dx^2) = O(dt^2) term; so every halving of dt must shrink the gap by an
# order between 1 and 2 (PAIR_ORDERS), and the least-squares order must lie in FITTED_ORDER:
# below it an extra O(dt) error dominates (a one-scan bookkeeping slip gives 1.0-1.05), above
# it the O(dt) coupling term has gone (coupling at t + theta dt gives 1.94).
PAIR_ORDERS = (1.0, 2.0)
FITTED_ORDER = (1.1, 1.6)
# Accuracy asked of the finest step (0.25 ms): the largest gap below 0.1 % of the largest
# acceleration.
FINEST_MAX_GAP = 1e-3
# Sub-steps at the scan interval 2 ms (the profile stays linear between the 2 ms scans, and
# the ODE reads it so): Newmark's average acceleration holds the equations, the coupling and
# the loads at t + h, consistently, so it converges at second order (the forcing is only C1
# in time where a wheel crosses a node, which may cost a little); Wilson-theta keeps its O(h)
# coupling term.
SUBSTEPS = (1, 2, 4, 8, 16)
SUBSTEP_ORDER = {"newmark": (1.8, 2.3), "wilson": (1.1, 1.7)}
# Contact force at 8 sub-steps (0.25 ms): its dynamic part (minus its mean) within 10 % RMS of
# the ODE's (the physics issue's requirement), for both schemes.
FORCE_RMS_BOUND = 0.10

X_FIRST = -SCANS_BEFORE * SPEED * DT_COARSE  # m, leading wheel at t = 0 (profile frame)


def simulation_params(dt: float) -> SimulationParams:
    """Run settings whose first scan lies at the same place for every dt = DT_COARSE / q.

    railmc puts scan 0 a whole number of scans before x = 0, as many as fit in
    lead_in - (vehicle length + end clearance); with SCANS_BEFORE coarse scans (+ 0.1 um
    against round-off) there, every refinement starts at x = -SCANS_BEFORE * SPEED * DT_COARSE.
    """
    vehicle = VehicleParams()
    lead_in = vehicle.Lv + vehicle.Lb + END_CLEARANCE + SCANS_BEFORE * SPEED * DT_COARSE + 1e-7
    # the last scan (at DURATION) needs lead_out - clearance >= SPEED * DURATION - profile
    lead_out = SPEED * DURATION + END_CLEARANCE - PROFILE_LENGTH + 0.05
    return SimulationParams(speed=SPEED, dt=dt, lead_in=lead_in, lead_out=lead_out,
                            taper_length=TAPER, end_clearance=END_CLEARANCE)


def profile_samples() -> xr.DataArray:
    """The untapered harmonic profile as given to railmc (which tapers it itself)."""
    return harmonic_samples(AMPLITUDE, WAVELENGTH, PROFILE_LENGTH, PROFILE_SPACING)


# r(x) at profile-frame position x: the harmonic with railmc's raised-cosine taper over TAPER at both ends
elevation = tapered_harmonic(AMPLITUDE, WAVELENGTH, PROFILE_LENGTH, TAPER)


def scan_knots() -> tuple[float, float, np.ndarray]:
    """The profile as railmc represents it: r(x) at the coarse scans, linear between them.

    Returns the first scan's position, the scan spacing (m) and r at every coarse scan from
    well before the first scan (the trailing wheels start 14.46 m behind) to past the last.
    """
    dx = SPEED * DT_COARSE
    first = X_FIRST - math.ceil(20.0 / dx) * dx
    n = math.ceil((SPEED * DURATION + 40.0) / dx)
    return first, dx, np.array([elevation(first + k * dx) for k in range(n)])


KNOT_X0, KNOT_DX, KNOTS = scan_knots()


def elevation_linear(x: float) -> float:
    """r(x) linear between the coarse scans: what railmc integrates whatever its substeps."""
    p = (x - KNOT_X0) / KNOT_DX
    i = math.floor(p)
    w = p - i
    return (1.0 - w) * KNOTS[i] + w * KNOTS[i + 1]


def coupled_ode(x_first: float, profile=elevation) -> CoupledODE:
    """The ODE of the run at SPEED from x_first (profile frame), on the track of simulation_params."""
    sim = simulation_params(DT_COARSE)
    return CoupledODE(lead_in=sim.lead_in, lead_out=sim.lead_out, profile_length=PROFILE_LENGTH, x_first=x_first,
                      travel=lambda t: SPEED * t, duration=DURATION, end_clearance=END_CLEARANCE, profile=profile)


def railmc_run(dt: float) -> xr.Dataset:
    return railmc.simulate(profile_samples(), sim=simulation_params(dt), duration=DURATION)


@pytest.fixture(scope="module")
def coarse():
    return railmc_run(DT_COARSE)


@pytest.fixture(scope="module")
def ode(coarse):
    x_first = float(coarse["x"][0])
    return coupled_ode(x_first)


@pytest.fixture(scope="module")
def oracle(ode):
    """Bogie acceleration of the ODE at every scan of the finest dt (a superset of the others)."""
    dt_fine = DT_COARSE / REFINEMENTS[-1]
    t = dt_fine * np.arange(int(round(DURATION / dt_fine)) + 1)
    sol = ode.solve(t, **ORACLE)
    return t, ode.bogie_acceleration(sol.t, sol.y), sol


def test_layout_profile_and_static_state(coarse, ode):
    """Same first position for every dt; railmc's profile under the wheel is the ODE's r(x);
    the ODE's static state is an equilibrium carrying the car as railmc's does."""
    assert float(coarse["x"][0]) == pytest.approx(X_FIRST, abs=1e-9)
    for q in REFINEMENTS[1:]:
        ds = railmc.simulate(profile_samples(), sim=simulation_params(DT_COARSE / q), duration=0.01)
        assert float(ds["x"][0]) == pytest.approx(X_FIRST, abs=1e-9)
    # the taper reproduced: railmc's elevations at the scans, which fall on the samples, are
    # r(x) to round-off (measured 6e-18 m; 2 mm amplitude)
    r = np.array([elevation(x) for x in coarse["x"].values])
    assert np.abs(r).max() > 0.99 * AMPLITUDE
    np.testing.assert_allclose(coarse["profile"], r, rtol=0, atol=1e-12)
    u0 = ode.static_state()
    P0 = ode.contact_forces(0.0, u0)
    # the wheel loads are fixed by the car's statics: each carries a quarter of its weight
    # (this checks gravity and the sign of the contact terms, not the track)
    np.testing.assert_allclose(P0, ode.P0, rtol=1e-9)
    np.testing.assert_allclose(coarse["contact_force"].isel(scan=0), P0, rtol=1e-9)
    assert float(coarse.attrs["k_hertz"]) == pytest.approx(ode.kH, rel=1e-12)
    # at rest in equilibrium, the ODE starts with zero acceleration (round-off: 5e-9 m/s^2)
    a0 = ode.rhs(0.0, np.concatenate([u0, np.zeros(ode.n)]))[ode.n:]
    assert np.abs(a0).max() < 1e-6


def test_oracle_accuracy(ode, oracle):
    """The RK23 oracle against DOP853 at a 1000 x tighter tolerance over the first 50 ms.

    The start from static equilibrium is where RK23's error peaked over the whole second
    (4.1e-7 m/s^2 at t = 24 ms, against DOP853 at rtol 1e-7; DOP853 at rtol 1e-6 agrees with
    that to 1.4e-11). The bound 1e-5 m/s^2 is 1/170 of the smallest gap asserted (1.7e-3
    m/s^2, also found in this window).
    """
    t, a, _ = oracle
    window = t <= 0.05
    sol = ode.solve(t[window], method="DOP853", rtol=1e-6, atol=1e-11)
    a_ref = ode.bogie_acceleration(sol.t, sol.y)
    assert np.abs(a[window] - a_ref).max() < 1e-5


def test_bogie_acceleration_converges_to_the_ode(oracle):
    t, a_ode, _ = oracle
    max_a = np.abs(a_ode).max()
    assert max_a > 3.0  # the profile drives the bogie (4.28 m/s^2 measured)
    dts, max_rel = [], []
    for q in REFINEMENTS:
        dt = DT_COARSE / q
        ds = railmc_run(dt)
        step = REFINEMENTS[-1] // q
        a_ref = a_ode[::step]
        assert ds.sizes["scan"] == a_ref.size
        np.testing.assert_allclose(ds["time"], t[::step], rtol=0, atol=1e-12)
        # the leading wheel where the ODE has it: same start for every dt, same speed
        np.testing.assert_allclose(ds["x"], X_FIRST + SPEED * ds["time"], rtol=0, atol=1e-9)
        dts.append(dt)
        max_rel.append(np.abs(ds["bogie_acceleration"].values - a_ref).max() / max_a)
    max_rel = np.array(max_rel)
    report = ", ".join(f"dt {dt:.5f}: {100 * m:.3g} %" for dt, m in zip(dts, max_rel))
    orders = np.log2(max_rel[:-1] / max_rel[1:])
    assert np.all((orders >= PAIR_ORDERS[0]) & (orders <= PAIR_ORDERS[1])), f"orders {orders}; {report}"
    fitted = np.polyfit(np.log(dts), np.log(max_rel), 1)[0]
    assert FITTED_ORDER[0] <= fitted <= FITTED_ORDER[1], f"fitted order {fitted}; {report}"
    assert max_rel[-1] < FINEST_MAX_GAP, report


# -- the axle boxes (each wheelset's vertical acceleration), against the same solution ---------------
# The wheel rides the rail through the 1.3e9 N/m contact spring, so its acceleration carries the
# start's and the sleepers' high-frequency transients (its largest gap at 0.25 ms lies at the first
# scan): the gaps are measured as RMS over the whole 1 s, relative to the channel's RMS. Measured
# (wheelsets 1-4): 12.6, 11.3, 16.8, 19.0 % at 2 ms; 0.74, 0.71, 0.99, 1.21 % at 0.25 ms; orders
# per halving 1.23-1.43; fitted 1.3-1.4. The oracle's own error (RK23 against DOP853 at rtol 1e-6
# over the first 0.1 s) is 7e-4 m/s^2 at most, 1/20 of the smallest RMS gap (0.014 m/s^2).
AXLE_BOX_FINEST_RMS_GAP = 0.02
AXLE_BOX_DOFS = (6, 7, 8, 9)  # z_w1..z_w4 of MODEL.md section 1: the ODE's wheels, the leading one first


def test_axle_box_accelerations_converge_to_the_ode(oracle, ode):
    """The four axle-box channels are the ODE's wheel accelerations, in the wheels' order from the front."""
    t, _, sol = oracle
    a_ode = ode.accelerations(sol.t, sol.y, AXLE_BOX_DOFS)  # (n_t, 4)
    names = [f"axle_box_acceleration_{k}" for k in range(1, 5)]
    assert [c for c in CHANNELS if c.startswith("axle_box")] == names and AXLE_BOX_CHANNELS == tuple(names)
    rms_ode = np.sqrt(np.mean(a_ode**2, axis=0))
    assert np.all(rms_ode > 1.0)  # the profile drives every wheel (2.1-2.3 m/s^2 RMS measured)
    # the front wheelset meets the profile first, the others Lb, Lv and Lv + Lb later: numbered from the front
    # (past the start's transient, the first 50 ms)
    later = t > 0.05
    onset = np.array([t[later][np.argmax(np.abs(a_ode[later, j]) > 0.5 * np.abs(a_ode[later, j]).max())]
                      for j in range(4)])
    np.testing.assert_allclose(np.diff(onset), np.diff(VehicleParams().wheel_offsets) / SPEED, atol=0.02)
    dts, gaps = [], []
    for q in REFINEMENTS:
        ds = railmc_run(DT_COARSE / q)
        ref = a_ode[::REFINEMENTS[-1] // q]
        ours = np.stack([ds[n].values for n in names], axis=1)
        assert all(ds[n].attrs["units"] == "m s-2" for n in names)
        dts.append(DT_COARSE / q)
        gaps.append(np.sqrt(np.mean((ours - ref) ** 2, axis=0)) / rms_ode)
    gaps = np.array(gaps)  # (refinements, wheels)
    report = "; ".join(f"dt {dt:.5f}: " + ", ".join(f"{100 * g:.3g} %" for g in row) for dt, row in zip(dts, gaps))
    orders = np.log2(gaps[:-1] / gaps[1:])
    assert np.all((orders >= PAIR_ORDERS[0]) & (orders <= PAIR_ORDERS[1])), f"orders {orders}; {report}"
    for j in range(4):
        fitted = np.polyfit(np.log(dts), np.log(gaps[:, j]), 1)[0]
        assert FITTED_ORDER[0] <= fitted <= FITTED_ORDER[1], f"wheel {j + 1}: fitted order {fitted}; {report}"
    assert np.all(gaps[-1] < AXLE_BOX_FINEST_RMS_GAP), report


@pytest.fixture(scope="module")
def linear_profile_oracle(coarse):
    """The ODE with the profile linear between the 2 ms scans, at every 2 ms scan: bogie acceleration and forces."""
    ode = coupled_ode(float(coarse["x"][0]), profile=elevation_linear)
    t = DT_COARSE * np.arange(int(round(DURATION / DT_COARSE)) + 1)
    sol = ode.solve(t, **ORACLE)
    forces = np.array([ode.contact_forces(ti, yi[:ode.n]) for ti, yi in zip(sol.t, sol.y.T)])
    return t, ode.bogie_acceleration(sol.t, sol.y), forces


@pytest.mark.parametrize("integrator", ["newmark", "wilson"])
def test_substeps_converge_to_the_ode(linear_profile_oracle, integrator):
    t, a_ode, f_ode = linear_profile_oracle
    max_a = np.abs(a_ode).max()
    gaps = []
    for q in SUBSTEPS:
        sim = dataclasses.replace(simulation_params(DT_COARSE), substeps=q, integrator=integrator)
        ds = railmc.simulate(profile_samples(), sim=sim, duration=DURATION)
        assert ds.sizes["scan"] == t.size  # sub-steps leave the scans at dt
        gaps.append(np.abs(ds["bogie_acceleration"].values - a_ode).max() / max_a)
        if q == 8:
            dyn = ds["contact_force"].values - ds["contact_force"].values.mean(axis=0)
            dyn_ode = f_ode - f_ode.mean(axis=0)
            rms_err = np.sqrt(np.mean((dyn - dyn_ode) ** 2, axis=0)) / np.sqrt(np.mean(dyn_ode**2, axis=0))
            assert np.all(rms_err < FORCE_RMS_BOUND), rms_err
    gaps = np.array(gaps)
    report = ", ".join(f"{q} sub-steps: {100 * g:.3g} %" for q, g in zip(SUBSTEPS, gaps))
    assert np.all(np.diff(gaps) < 0), report
    fitted = -np.polyfit(np.log(SUBSTEPS), np.log(gaps), 1)[0]
    low, high = SUBSTEP_ORDER[integrator]
    assert low <= fitted <= high, f"fitted order {fitted:.2f}; {report}"


# -- the gyros (each bogie's pitch rate), against the ODE's own velocities ---------------------------
# The ODE integrates the state (u, u') itself: its pitch velocity is the oracle, not an integral of
# railmc's accelerations. railmc's rate is the cumulative trapezoid of its pitch acceleration from the
# run's start at rest, which Wilson-theta's velocity update is exactly. The harmonic (3 m, the axle
# spacing) leaves each bogie's pitch only the taper's and the sleepers' excitation: 0.017 and 0.012
# rad/s RMS. Measured (leading, trailing bogie): RMS gaps 0.79, 0.96 % at 2 ms; 0.032, 0.045 % at
# 0.25 ms; orders per halving 1.3-1.7 (the pitch accelerations' own gaps: 2.7, 3.7 % to 0.15, 0.21 %).
PITCH_RATE_FINEST_RMS_GAP = 1e-3
PITCH_DOFS = {"bogie_pitch_rate": 3, "trailing_bogie_pitch_rate": 5}  # phi_b1, phi_b2 of MODEL.md section 1


def test_pitch_rates_converge_to_the_ode_velocities(oracle, ode):
    from railmc.model.vehicle import RATE_CHANNELS

    _, _, sol = oracle
    assert set(PITCH_DOFS) == set(RATE_CHANNELS)
    v_ode = np.stack([sol.y[ode.n + ode.nt + dof] for dof in PITCH_DOFS.values()], axis=1)  # the state's velocity
    rms_ode = np.sqrt(np.mean(v_ode**2, axis=0))
    assert np.all(rms_ode > 5e-3)  # the bogies pitch (0.012-0.017 rad/s RMS measured)
    dts, gaps = [], []
    for q in REFINEMENTS:
        ds = railmc_run(DT_COARSE / q)
        ours = np.stack([ds[n].values for n in PITCH_DOFS], axis=1)
        assert all(ds[n].attrs["units"] == "rad/s" for n in PITCH_DOFS)
        assert np.all(ours[0] == 0.0)  # the run starts at rest
        dts.append(DT_COARSE / q)
        gaps.append(np.sqrt(np.mean((ours - v_ode[::REFINEMENTS[-1] // q]) ** 2, axis=0)) / rms_ode)
    gaps = np.array(gaps)
    report = "; ".join(f"dt {dt:.5f}: " + ", ".join(f"{100 * g:.3g} %" for g in row) for dt, row in zip(dts, gaps))
    orders = np.log2(gaps[:-1] / gaps[1:])
    assert np.all((orders >= PAIR_ORDERS[0]) & (orders <= PAIR_ORDERS[1])), f"orders {orders}; {report}"
    assert np.all(gaps[-1] < PITCH_RATE_FINEST_RMS_GAP), report
