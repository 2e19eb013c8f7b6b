"""Runs at a varying speed: ``SimulationParams.speed`` a :class:`railmc.params.SpeedProfile`.

What is checked, and against what (every oracle is independent of the code it checks):

1. The fast kernel against the reference path on speed ramps over time and over position
   (and with Newmark sub-steps): both solve the same discrete equations, with their own
   code for the wheels' motion within a step and for reading the profile grid, so they
   must agree to round-off.
2. railmc against scipy's ``solve_ivp`` on the coupled ODE of tests/oracles.py (the one of
   tests/test_simulation_ivp.py, sharing no code with railmc beyond ``track_matrices``/``vehicle_matrices``)
   with the wheels at ``x_j(t) = x_0 + v0 t + a t^2 / 2 - offset_j``: a ramp of 60 -> 90 km/h
   over 1 s. The gap must shrink with dt at an order between 1 and 2, as at a constant speed.
3. The kinematics: the dataset's ``x`` is the closed-form integral of the speed profile at
   every scan, and ``speed`` the profile's speed there.
4. A profile of equal speeds reproduces the constant speed (another code path, the same grid).
5. The validation of SpeedProfile and the dictionary / JSON round trip.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
import xarray as xr
from oracles import BOGIE_BOUNCE, TRAILING_BOGIE_BOUNCE, CoupledODE, harmonic_samples, tapered_harmonic

import railmc
from railmc import SimulationParams, VehicleParams
from railmc.params import SpeedProfile
from railmc.simulation import params_from_attrs

KMH = 1 / 3.6


@pytest.fixture(scope="module")
def fra30() -> xr.DataArray:
    return railmc.fra_profile(30.0, track_class=4, seed=1)


# ======================================================================================
# 5. Validation and the round trip
# ======================================================================================

@pytest.mark.parametrize("args, error, match", [
    (("distance", [0, 1], [10, 20]), ValueError, r"SpeedProfile\.over must be one of \['time', 'position'\]"),
    (("time", [0, 1, 1], [10, 20, 30]), ValueError, r"SpeedProfile\.at must be strictly increasing"),
    (("time", [0, 2, 1], [10, 20, 30]), ValueError, r"SpeedProfile\.at must be strictly increasing"),
    (("position", [0, 1], [10, 0]), ValueError, r"SpeedProfile\.speed must be > 0"),
    (("position", [0, 1], [10, -5]), ValueError, r"SpeedProfile\.speed must be > 0"),
    (("time", [0, 1], [10, 20, 30]), ValueError, r"SpeedProfile needs as many speeds as knots.*2 knots and 3 speeds"),
    (("time", [0, 1, 2], [10]), ValueError, r"SpeedProfile needs as many speeds as knots.*3 knots and 1 speeds"),
    (("time", [], []), ValueError, r"SpeedProfile needs as many speeds as knots \(at least one\)"),
    (("time", [0, math.nan], [10, 20]), ValueError, r"SpeedProfile\.at must be finite"),
    (("time", [0, 1], [10, math.inf]), ValueError, r"SpeedProfile\.speed must be finite"),
    (("time", 1.0, [10]), TypeError, r"SpeedProfile\.at must be a sequence of numbers"),
    (("time", [0, 1], "fast"), TypeError, r"SpeedProfile\.speed must be a sequence of numbers"),
    (("time", [0, 1], [10, "x"]), TypeError, r"SpeedProfile\.speed must be a sequence of numbers"),
], ids=["over", "equal-knots", "decreasing-knots", "zero-speed", "negative-speed", "more-speeds", "more-knots",
        "empty", "nan-knot", "inf-speed", "scalar-knots", "string-speeds", "non-number"])
def test_speed_profile_refuses_bad_input(args, error, match):
    with pytest.raises(error, match=match):
        SpeedProfile(*args)


def test_speed_profile_refused_through_simulation_params():
    # a mapping is built into a SpeedProfile, so it is checked the same way ...
    with pytest.raises(ValueError, match=r"SpeedProfile\.speed must be > 0"):
        SimulationParams(speed={"over": "time", "at": [0, 1], "speed": [10, 0]})
    with pytest.raises(ValueError, match=r"SpeedProfile\.at must be strictly increasing"):
        SimulationParams(speed={"over": "position", "at": [3, 1], "speed": [10, 20]})
    # ... and a mapping with a field SpeedProfile does not have is refused, naming the field
    with pytest.raises(ValueError, match=r"SimulationParams\.speed: unknown SpeedProfile field\(s\) \['speeds'\]"):
        SimulationParams(speed={"over": "time", "at": [0, 1], "speeds": [10, 20]})


def test_speed_profile_values_and_kmh():
    sp_ = SpeedProfile.from_kmh("time", [0, 2], [72, 108])
    assert sp_.speed == (20.0, 30.0) and sp_.at == (0.0, 2.0)
    assert isinstance(sp_.at, tuple) and isinstance(sp_.speed, tuple)
    # linear between knots, held beyond
    np.testing.assert_allclose(sp_.speed_at([-1.0, 0.0, 0.5, 1.0, 2.0, 5.0]), [20, 20, 22.5, 25, 30, 30], rtol=1e-15)
    assert (sp_.minimum, sp_.maximum) == (20.0, 30.0)
    sim = SimulationParams(speed=sp_)
    assert sim.varies and not SimulationParams().varies
    # the grid spacing is the distance per scan at the lowest speed
    assert sim.reference_speed == 20.0 and sim.scan_spacing == pytest.approx(20.0 * 0.002, rel=1e-15)


@pytest.mark.parametrize("speed", [SpeedProfile.from_kmh("time", [0.0, 0.7, 1.9], [110, 150, 95]),
                                   SpeedProfile("position", [-3.5, 12.25], [30.0, 41.5]),
                                   SpeedProfile("time", [0.0], [33.3])], ids=["time", "position", "one-knot"])
def test_simulation_params_round_trip(speed):
    sim = SimulationParams(speed=speed, dt=0.001, substeps=2, integrator="newmark")
    data = json.loads(json.dumps(sim.to_dict()))
    assert data["speed"] == {"over": speed.over, "at": list(speed.at), "speed": list(speed.speed)}
    back = SimulationParams.from_dict(data)
    assert back == sim
    assert isinstance(back.speed, SpeedProfile) and back.speed == speed
    assert hash(back) == hash(sim)


def test_dataset_attrs_round_trip(fra30):
    speed = SpeedProfile.from_kmh("time", [0.0, 0.5], [110, 150])
    sim = SimulationParams(speed=speed)
    ds = railmc.simulate(fra30, sim=sim, duration=0.05)
    assert params_from_attrs(ds.attrs)[3] == sim


# ======================================================================================
# 3. The kinematics against the closed-form integral of the speed
# ======================================================================================

def analytic_motion(speed: SpeedProfile, x_first: float, t: np.ndarray):
    """Leading-wheel position (profile frame) and speed at times t of a two-knot profile, in closed form.

    Over time, knots (ta, tb), speeds (v0, v1): x = x_first + v0 t up to ta, then
    + v0 (t - ta) + a (t - ta)^2 / 2 with a = (v1 - v0) / (tb - ta), then + v1 (t - tb).
    Over position, knots (xa, xb) with x_first < xa: v = v0 + k (x - xa), k = (v1 - v0) / (xb - xa),
    so dt = dx / v gives t(x) = ta + ln(v(x) / v0) / k and x(t) = xa + v0 (exp(k (t - ta)) - 1) / k.
    """
    (a0, a1), (v0, v1) = speed.at, speed.speed
    t = np.asarray(t, dtype=float)
    if speed.over == "time":
        acc = (v1 - v0) / (a1 - a0)
        tr = np.clip(t - a0, 0.0, a1 - a0)  # time spent on the ramp
        x = x_first + v0 * np.minimum(t, a0) + v0 * tr + 0.5 * acc * tr**2 + v1 * np.maximum(t - a1, 0.0)
        return x, v0 + acc * tr
    assert x_first < a0
    k = (v1 - v0) / (a1 - a0)
    ta = (a0 - x_first) / v0
    tb = ta + math.log(v1 / v0) / k
    tr = np.clip(t - ta, 0.0, tb - ta)
    x = np.where(t <= ta, x_first + v0 * t, a0 + v0 * np.expm1(k * tr) / k + v1 * np.maximum(t - tb, 0.0))
    return x, v0 * np.exp(k * tr)


KINEMATIC_CASES = [
    pytest.param(SpeedProfile.from_kmh("time", [0.0, 1.5], [110, 150]), 0.0, id="time-ramp"),
    # a braking ramp starting after the run's start
    pytest.param(SpeedProfile.from_kmh("time", [0.3, 1.3], [150, 107]), 0.0, id="time-braking"),
    # over position, knots inside the profiled section of a profile that starts at x = 100 m:
    # the knots are in the profile frame (0 at the section's start), the dataset's x is not
    pytest.param(SpeedProfile.from_kmh("position", [5.0, 25.0], [110, 150]), 100.0, id="position-ramp"),
]


@pytest.mark.parametrize("speed, start", KINEMATIC_CASES)
def test_positions_are_the_integral_of_the_speed(fra30, speed, start):
    """``x`` at every scan is the closed-form integral of the speed to 1e-9 m; ``speed`` the profile's speed there."""
    prof = fra30.assign_coords(x=fra30["x"] + start)
    sim = SimulationParams(speed=speed)
    ds = railmc.simulate(prof, sim=sim)
    t = ds["time"].values
    np.testing.assert_allclose(np.diff(t), sim.dt, rtol=1e-12)  # scans stay dt apart in time
    assert ds.attrs["grid_spacing"] == pytest.approx(speed.minimum * sim.dt, rel=1e-15)
    x_first = float(ds["x"][0]) - start
    # scan 0 as at a constant speed: a whole number of grid steps before the section, as far
    # back as the lead-in lets the car stand
    need = VehicleParams().length + sim.end_clearance
    steps = x_first / sim.scan_spacing
    assert steps == pytest.approx(round(steps), abs=1e-9) and -sim.scan_spacing < need - sim.lead_in - x_first <= 0
    x_exact, v_exact = analytic_motion(speed, x_first, t)
    # the run ends at the last scan before the leading wheel passes lead_out - end_clearance
    last_x = ds.attrs["profile_length"] + sim.lead_out - sim.end_clearance
    assert x_exact[-1] <= last_x + 1e-9 < analytic_motion(speed, x_first, t[-1:] + sim.dt)[0][0]
    assert np.abs(v_exact - v_exact[0]).max() > 8.0  # the speed does vary over the run
    # the profile's speed at every scan: over time at the scan's time, over position at the
    # leading wheel's position (profile frame); and the closed form's (to 1e-8: the positions'
    # error below, times k = 0.56 /s, over 30 m/s, is 6e-10)
    at = t if speed.over == "time" else ds["x"].values - start
    np.testing.assert_allclose(ds["speed"], np.interp(at, speed.at, speed.speed), rtol=1e-12, atol=0)
    np.testing.assert_allclose(ds["speed"], v_exact, rtol=1e-8, atol=0)
    assert ds["speed"].attrs["units"] == "m s-1"
    gap = np.abs(ds["x"].values - start - x_exact)
    # a slip of one scan, the wrong frame or a wrong integral would be > 1e-3 m; an integral
    # read off a table between the scans is off by about a (dt / 16)^2 / 8, some 2e-8 m
    assert gap.max() < 1e-9, gap.max()


# ======================================================================================
# 4. Equal speeds against the constant speed
# ======================================================================================

V_EQUAL = 137.0 * KMH  # not one of the speeds whose grid falls on whole table steps


@pytest.fixture(scope="module")
def constant_run(fra30):
    return railmc.simulate(fra30, sim=SimulationParams(speed=V_EQUAL))


@pytest.mark.parametrize("speed", [SpeedProfile("time", [0.0, 1.0], [V_EQUAL, V_EQUAL]),
                                   SpeedProfile("position", [-10.0, 10.0, 40.0], [V_EQUAL] * 3),
                                   SpeedProfile("time", [0.4], [V_EQUAL])], ids=["time", "position", "one-knot"])
def test_equal_speeds_give_the_constant_speed(fra30, constant_run, speed):
    """At equal speeds the grid is the constant speed's scans and the wheels move uniformly: the same run to round-off.

    1e-8 relative: the varying path computes the wheels' grid positions from their track
    positions (a round-off of 1e-16 m over 0.076 m steps, i.e. 1e-15 in the weights), which
    the contact springs amplify by far less than 1e7.
    """
    ds = railmc.simulate(fra30, sim=SimulationParams(speed=speed))
    ref = constant_run
    assert ds.sizes == ref.sizes
    assert ds.attrs["grid_spacing"] == ref.attrs["grid_spacing"]
    np.testing.assert_allclose(ds["x"], ref["x"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(ds["time"], ref["time"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(ds["speed"], V_EQUAL, rtol=1e-15)
    np.testing.assert_allclose(ds["profile"], ref["profile"], rtol=0, atol=1e-9 * float(np.abs(ref["profile"]).max()))
    for name in ("bogie_acceleration", "trailing_bogie_acceleration", "body_acceleration", "contact_force"):
        scale = float(np.abs(ref[name]).max())
        np.testing.assert_allclose(ds[name], ref[name], rtol=0, atol=1e-8 * scale, err_msg=name)
    assert ds.attrs["first_profile_scan"] == ref.attrs["first_profile_scan"]
    assert ds.attrs["last_profile_scan"] == ref.attrs["last_profile_scan"]


# ======================================================================================
# 1. The fast kernel against the reference path
# ======================================================================================

REFERENCE_CASES = [
    pytest.param(SimulationParams(speed=SpeedProfile.from_kmh("time", [0.0, 1.5], [110, 150])), None, id="time"),
    pytest.param(SimulationParams(speed=SpeedProfile.from_kmh("position", [0.0, 30.0], [110, 150])), None,
                 id="position"),
    # braking over time, Newmark, 3 sub-steps (the wheels inside a scan step) on the whole track
    pytest.param(SimulationParams(speed=SpeedProfile.from_kmh("time", [0.2, 0.8], [150, 107]), integrator="newmark",
                                  substeps=3, track_window="full"), 0.9, id="braking-newmark-substeps"),
]


@pytest.mark.parametrize("sim, duration", REFERENCE_CASES)
def test_fast_path_equals_reference_path_at_a_varying_speed(fra30, sim, duration):
    """Fast and reference agree to 1e-9 of the largest bogie acceleration and of the largest dynamic contact force.

    Both solve the same discrete equations (the same layout and elevations; the kernel with
    the Woodbury identity on the banded track factor, the reference with the coupled sparse
    matrix assembled every step, each with its own code for the wheels' position inside a
    step and for reading the profile grid), so they differ by round-off only: measured
    3-4e-12 relative on the ramps, 9e-11 (accelerations) and 4e-11 (forces) with Newmark's
    three sub-steps. A mistake in either's motion (a wheel at the scan's
    start instead of its end, the grid at the wrong speed) shows at 1e-3 or more.
    """
    fast = railmc.simulate(fra30, sim=sim, duration=duration)
    ref = railmc.simulate(fra30, sim=sim, method="reference", duration=duration)
    assert fast.sizes == ref.sizes and fast.sizes["scan"] > 400
    np.testing.assert_array_equal(fast["x"], ref["x"])
    assert np.ptp(np.diff(fast["x"].values)) > 1e-3  # the scans are not uniform in x
    for name in ("bogie_acceleration", "trailing_bogie_acceleration"):
        scale = float(np.abs(ref[name]).max())
        assert scale > 0.5
        np.testing.assert_allclose(fast[name], ref[name], rtol=0, atol=1e-9 * scale, err_msg=name)
    static = ref["contact_force"].isel(scan=0).values
    scale = float(np.abs(ref["contact_force"].values - static).max())
    assert scale > 1e3  # the profile drives the wheels
    np.testing.assert_allclose(fast["contact_force"], ref["contact_force"], rtol=0, atol=1e-9 * scale)


# ======================================================================================
# 2. Against scipy's solve_ivp on a speed ramp
# ======================================================================================
# The ODE of tests/test_simulation_ivp.py (MODEL.md sections 1-4), with the wheels' motion
# at a constant acceleration:
#
#     M u'' + C u' + K(t) u = F(t),   K(t) = K0 + kH sum_j g_j g_j^T,
#     F(t) = gravity - kH sum_j r(x_j(t)) g_j,    x_j(t) = x_0 + v0 t + a t^2 / 2 - offset_j,
#
# integrated by RK23 from its own static equilibrium at railmc's first position. The system
# and its stiffness are the constant-speed file's, so is the oracle's accuracy argument there
# (RK23 at rtol 1e-3 is held by stability to h ~ 2.7e-5 s and 1/4000 of the smallest gap
# accurate); test_ramp_oracle_accuracy checks it again on the ramp's first 50 ms.

V0 = 60.0 * KMH  # m/s at t = 0 ...
V1 = 90.0 * KMH  # ... and at t = RAMP (held beyond, but the run ends there)
RAMP = 1.0  # s
ACCEL = (V1 - V0) / RAMP  # 8.33 m/s^2
DURATION = 1.0  # s: 20.8 m of track
DT_COARSE = 0.002
REFINEMENTS = (1, 2, 4, 8)  # dt = 2, 1, 0.5, 0.25 ms
END_CLEARANCE = 2.0
SCANS_BEFORE = 2
WAVELENGTH = 3.0  # m: 5.6 Hz at 60 km/h to 8.3 Hz at 90 km/h, across the bogie bounce
AMPLITUDE = 2e-3
PROFILE_LENGTH = 16.0
TAPER = 3.0
# the profile grid is V0 dt apart (33.3 mm at 2 ms, 4.17 mm at 0.25 ms) from a first point a
# whole number of grid steps before 0: samples every V0 * 0.25 ms = 1/240 m put every grid
# point of every dt on a sample, so railmc's grid holds r(x) to round-off
PROFILE_SPACING = V0 * DT_COARSE / REFINEMENTS[-1]
ORACLE = {"method": "RK23", "rtol": 1e-3, "atol": 1e-8}
X_FIRST = -SCANS_BEFORE * V0 * DT_COARSE

# What the gaps must show (bogie accelerations over the whole second, relative to the
# largest). Two error terms as at a constant speed: the coupling evaluated at t + dt (not
# t + theta dt), O(dt), and the profile read linearly between grid points, O(dx^2) = O(dt^2)
# (the grid is V0 dt apart). For gap = A dt + B dt^2 with A, B > 0 the order of a halving is
# 1 + B dt / (A + B dt): between 1 and 2 (PAIR_ORDERS), and falling as dt falls (the O(dt)
# term takes over), which the test asserts from the first pair to the last. At a varying
# speed the O(dt^2) term has a larger share than in the constant-speed file (72 km/h, where
# the leading wheel stands on a grid point at every scan and reads the profile exactly;
# here every wheel stands between grid points), so the least-squares order over 2 .. 0.25 ms
# lies higher: measured 1.63 (leading bogie) and 1.71 (trailing), pair orders 1.73, 1.66,
# 1.58 and 1.85, 1.76, 1.53 (down to 1.26 / 1.25 for 0.25 -> 0.125 ms), against 1.34 and
# 1.27, 1.41, 1.32 at a constant speed. FITTED_ORDER: below 1.1 an extra O(dt) error
# dominates (a one-scan slip gives 1.0-1.05); above 1.9 the O(dt) term has gone.
# FINEST_MAX_GAP: the constant-speed file measured 0.039 % at 0.25 ms and 72 km/h, where the
# O(dt) term dominates; that term grows with the speed, at most 90 / 72 = 1.25 times here,
# 0.049 %; the bound is the constant-speed file's 0.1 % (measured here: 0.021 % / 0.018 %).
PAIR_ORDERS = (1.0, 2.0)
FITTED_ORDER = (1.1, 1.9)
FINEST_MAX_GAP = 1e-3


def ramp_speed() -> SpeedProfile:
    return SpeedProfile("time", (0.0, RAMP), (V0, V1))


def lead_position(t):
    """The leading wheel's position (profile frame) at time t: x_0 + v0 t + a t^2 / 2 (t <= RAMP)."""
    return X_FIRST + V0 * t + 0.5 * ACCEL * t * t


def ramp_params(dt: float) -> SimulationParams:
    """Settings whose first scan lies at X_FIRST for every dt = DT_COARSE / q (see the constant-speed file)."""
    vehicle = VehicleParams()
    lead_in = vehicle.Lv + vehicle.Lb + END_CLEARANCE + SCANS_BEFORE * V0 * DT_COARSE + 1e-7
    distance = lead_position(DURATION) - X_FIRST
    lead_out = distance + END_CLEARANCE - PROFILE_LENGTH + 0.05
    return SimulationParams(speed=ramp_speed(), dt=dt, lead_in=lead_in, lead_out=lead_out,
                            taper_length=TAPER, end_clearance=END_CLEARANCE)


def profile_samples() -> xr.DataArray:
    return harmonic_samples(AMPLITUDE, WAVELENGTH, PROFILE_LENGTH, PROFILE_SPACING)


# r(x): the harmonic with railmc's raised-cosine taper over TAPER m at both ends, zero off the section
elevation = tapered_harmonic(AMPLITUDE, WAVELENGTH, PROFILE_LENGTH, TAPER)


def ramp_ode_for(sim: SimulationParams, x_first: float) -> CoupledODE:
    """The coupled ODE of tests/oracles.py with the car accelerating uniformly from x_first (profile frame)."""
    return CoupledODE(lead_in=sim.lead_in, lead_out=sim.lead_out, profile_length=PROFILE_LENGTH, x_first=x_first,
                      travel=lambda t: V0 * t + 0.5 * ACCEL * t * t,  # t <= RAMP throughout
                      duration=DURATION, end_clearance=END_CLEARANCE, profile=elevation)


def ramp_run(dt: float) -> xr.Dataset:
    return railmc.simulate(profile_samples(), sim=ramp_params(dt), duration=DURATION)


@pytest.fixture(scope="module")
def ramp_coarse():
    return ramp_run(DT_COARSE)


@pytest.fixture(scope="module")
def ramp_ode(ramp_coarse):
    return ramp_ode_for(ramp_params(DT_COARSE), float(ramp_coarse["x"][0]))


@pytest.fixture(scope="module")
def ramp_oracle(ramp_ode):
    """Both bogies' bounce accelerations of the ODE at every scan of the finest dt."""
    dt_fine = DT_COARSE / REFINEMENTS[-1]
    t = dt_fine * np.arange(round(DURATION / dt_fine) + 1)
    sol = ramp_ode.solve(t, **ORACLE)
    return t, ramp_ode.accelerations(sol.t, sol.y, (BOGIE_BOUNCE, TRAILING_BOGIE_BOUNCE))


def test_ramp_layout_and_static_state(ramp_coarse, ramp_ode):
    """railmc's scans where the ODE's wheels are; railmc's grid holds r(x); the same static start."""
    ds = ramp_coarse
    assert float(ds["x"][0]) == pytest.approx(X_FIRST, abs=1e-9)
    # 3e-8 m: lead_positions' table error (the bug of test_positions_are_the_integral_of_the_speed,
    # at most ACCEL (dt / 16)^2 / 8 = 1.6e-8 m at 2 ms, measured 1.6e-8; at 1 ms and below this
    # layout's table holds the scans, 3e-14), 1e-6 of a grid step: nothing the accelerations
    # could show; the ODE takes the exact positions
    np.testing.assert_allclose(ds["x"], lead_position(ds["time"].values), rtol=0, atol=3e-8)
    np.testing.assert_allclose(ds["speed"], V0 + ACCEL * ds["time"].values, rtol=1e-12)
    assert ds.attrs["grid_spacing"] == pytest.approx(V0 * DT_COARSE, rel=1e-12)
    # the grid points fall on samples, so the profile under the leading wheel at the scans is
    # r(x) up to the linear reading between grid points h = V0 dt apart: h^2 / 8 |r''| <= 1.2e-6 m
    # at 2 ms (x 1.5 for the taper's share of r'')
    r = np.array([elevation(x) for x in ds["x"].values])
    assert np.abs(r).max() > 0.99 * AMPLITUDE
    bound = 1.5 * (V0 * DT_COARSE) ** 2 / 8 * AMPLITUDE * (2 * np.pi / WAVELENGTH) ** 2
    np.testing.assert_allclose(ds["profile"], r, rtol=0, atol=bound)
    for q in REFINEMENTS[1:]:
        fine = railmc.simulate(profile_samples(), sim=ramp_params(DT_COARSE / q), duration=0.01)
        assert float(fine["x"][0]) == pytest.approx(X_FIRST, abs=1e-9)
    u0 = ramp_ode.static_state()
    P0 = ramp_ode.contact_forces(0.0, u0)
    np.testing.assert_allclose(P0, ramp_ode.P0, rtol=1e-9)
    np.testing.assert_allclose(ds["contact_force"].isel(scan=0), P0, rtol=1e-9)
    assert float(ds.attrs["k_hertz"]) == pytest.approx(ramp_ode.kH, rel=1e-12)


def test_ramp_oracle_accuracy(ramp_ode, ramp_oracle):
    """RK23 against DOP853 at a 1000 x tighter tolerance over the first 50 ms (where RK23 peaked at constant speed)."""
    t, a = ramp_oracle
    window = t <= 0.05
    sol = ramp_ode.solve(t[window], method="DOP853", rtol=1e-6, atol=1e-11)
    a_ref = ramp_ode.accelerations(sol.t, sol.y, (BOGIE_BOUNCE, TRAILING_BOGIE_BOUNCE))
    assert np.abs(a[window] - a_ref).max() < 1e-5


def test_ramp_converges_to_the_ode(ramp_oracle):
    t, a_ode = ramp_oracle
    max_a = np.abs(a_ode).max(axis=0)
    assert np.all(max_a > 2.0)  # the profile drives both bogies
    dts, gaps = [], []
    for q in REFINEMENTS:
        dt = DT_COARSE / q
        ds = ramp_run(dt)
        step = REFINEMENTS[-1] // q
        a_ref = a_ode[::step]
        assert ds.sizes["scan"] == a_ref.shape[0]
        np.testing.assert_allclose(ds["time"], t[::step], rtol=0, atol=1e-12)
        np.testing.assert_allclose(ds["x"], lead_position(ds["time"].values), rtol=0, atol=3e-8)
        ours = np.column_stack([ds["bogie_acceleration"].values, ds["trailing_bogie_acceleration"].values])
        dts.append(dt)
        gaps.append(np.abs(ours - a_ref).max(axis=0) / max_a)
    gaps = np.array(gaps)  # (refinement, bogie)
    report = "; ".join(f"dt {dt * 1e3:g} ms: {100 * g[0]:.3g} % / {100 * g[1]:.3g} %" for dt, g in zip(dts, gaps))
    orders = np.log2(gaps[:-1] / gaps[1:])  # (pair, bogie)
    assert np.all((orders >= PAIR_ORDERS[0]) & (orders <= PAIR_ORDERS[1])), f"orders {orders.T}; {report}"
    assert np.all(orders[-1] < orders[0]), f"the O(dt) term does not emerge: orders {orders.T}; {report}"
    for b in range(2):
        fitted = np.polyfit(np.log(dts), np.log(gaps[:, b]), 1)[0]
        assert FITTED_ORDER[0] <= fitted <= FITTED_ORDER[1], f"fitted order {fitted}; {report}"
    assert np.all(gaps[-1] < FINEST_MAX_GAP), report
