"""The coupled simulation: equilibrium, sleeper passing, fast path against the reference path."""
import numpy as np
import pytest
import xarray as xr

import railmc
from railmc import SimulationParams, TrackParams, VehicleParams, simulate
from railmc.model.integrate import reference_vti
from railmc.simulation import as_profile, prepare_run, resolve_params

G = 9.81


def car_weight_on_rail(v=None):
    v = VehicleParams() if v is None else v
    return v.side_fraction * (v.mv + 2 * v.mb + 4 * v.mw) * G


def test_static_equilibrium_stays_at_rest():
    ds = simulate(np.zeros(40), spacing=0.5, sim=SimulationParams(speed=0.0), duration=0.2)
    assert np.abs(ds["bogie_acceleration"]).max() < 1e-9
    assert np.abs(ds["body_acceleration"]).max() < 1e-9
    total = ds["contact_force"].sum("wheel")
    np.testing.assert_allclose(total, car_weight_on_rail(), rtol=1e-9)


def test_start_is_static_under_an_elevated_first_scan():
    # scan 0 exactly on a 1 mm plateau: the static start must include the elevation, or the
    # leading wheel's force jumps at the first step
    need = VehicleParams().length + SimulationParams().end_clearance
    sim = SimulationParams(taper_length=0.0, lead_in=need + 1e-7)
    ds = simulate(np.full(41, 1e-3), spacing=0.25, sim=sim)
    assert float(ds["profile"][0]) == pytest.approx(1e-3)
    force = ds["contact_force"].sel(wheel=1).values[:10]
    np.testing.assert_allclose(force, force[0], rtol=0.1)
    assert force[0] == pytest.approx(VehicleParams().static_wheel_load, rel=0.01)


def test_side_fraction_halves_wheel_loads():
    sim = SimulationParams(speed=0.0)
    half = simulate(np.zeros(40), spacing=0.5, sim=sim, duration=0.01)
    full = simulate(np.zeros(40), spacing=0.5, sim=sim, duration=0.01,
                    vehicle=VehicleParams(side_fraction=1.0))
    np.testing.assert_allclose(half["contact_force"].isel(scan=0),
                               0.5 * full["contact_force"].isel(scan=0), rtol=1e-6)


def dominant_frequency(signal, dt, low=10.0):
    from scipy.signal import periodogram

    f, P = periodogram(signal - signal.mean(), 1 / dt, window="hann", nfft=1 << 16)
    band = f > low
    return f[band][np.argmax(P[band])]


def smooth_run(vehicle=None):
    ds = simulate(np.zeros(301), spacing=0.5, vehicle=vehicle)
    return ds.isel(scan=slice(250, None))  # past the start from static equilibrium


def test_sleeper_passing_frequency_in_contact_force():
    ds = smooth_run()
    sim = SimulationParams()
    f_sleeper = sim.speed / TrackParams().Ls
    f = dominant_frequency(ds["contact_force"].sel(wheel=1).values, sim.dt)
    assert f == pytest.approx(f_sleeper, rel=0.02)


def test_sleeper_passing_in_bogie_acceleration():
    # The two axles of a bogie stand Lb / Ls = 5.5 sleeper spacings apart, so their odd
    # sleeper-passing harmonics cancel in the bogie's bounce and the second one dominates.
    # With a whole number of spacings between the axles the fundamental dominates.
    sim = SimulationParams()
    f_sleeper = sim.speed / TrackParams().Ls
    f = dominant_frequency(smooth_run()["bogie_acceleration"].values, sim.dt)
    assert f == pytest.approx(2 * f_sleeper, rel=0.02)
    in_phase = VehicleParams(Lb=6 * TrackParams().Ls)
    f = dominant_frequency(smooth_run(in_phase)["bogie_acceleration"].values, sim.dt)
    assert f == pytest.approx(f_sleeper, rel=0.02)


def harmonic_profile(length=12.0, wavelength=3.7, amplitude=3e-3):
    x = np.linspace(0, length, 2401)
    return xr.DataArray(amplitude * np.sin(2 * np.pi * x / wavelength), dims="x", coords={"x": x})


def test_fast_path_equals_reference_path():
    prof = harmonic_profile()
    fast = simulate(prof, method="fast")
    ref = simulate(prof, method="reference")
    for name in ("bogie_acceleration", "body_acceleration", "contact_force"):
        scale = np.abs(ref[name]).max()
        np.testing.assert_allclose(fast[name], ref[name], rtol=0, atol=1e-9 * float(scale))


def test_batch_from_a_stored_state_equals_reference():
    vehicle, track, contact, sim = resolve_params()
    run = prepare_run(as_profile(harmonic_profile()), vehicle, track, contact, sim)
    model = run.model
    u0 = model.static_state()
    # advance to a scan inside the profile, then branch into three different profiles
    start = int(run.layout.profile_scans[40])
    U = u0[None].copy()
    V, A = np.zeros_like(U), np.zeros_like(U)
    D = model.compression(u0, None, 0)[None].copy()
    model.run(U, V, A, D, run.elevations[None], 0, start)
    rng = np.random.default_rng(5)
    n_steps = 12
    batch = np.repeat(run.elevations[None], 3, axis=0)
    batch[:, start + 1:start + 1 + n_steps] += rng.normal(0, 1e-3, (3, n_steps))
    Ub, Vb, Ab, Db = (np.repeat(X, 3, axis=0) for X in (U, V, A, D))
    acc, force = model.run(Ub, Vb, Ab, Db, batch, start, n_steps)
    for c in range(3):
        acc_r, force_r, (u_r, v_r, a_r, _) = reference_vti(model, batch[c], U[0], n_steps, start_scan=start,
                                                           v0=V[0], a0=A[0], comp0=D[0])
        np.testing.assert_allclose(acc[c], acc_r, rtol=0, atol=1e-9 * np.abs(acc_r).max())
        np.testing.assert_allclose(force[c], force_r, rtol=0, atol=1e-9 * np.abs(force_r).max())
        np.testing.assert_allclose(Ub[c], u_r, rtol=0, atol=1e-9 * np.abs(u_r).max())
        np.testing.assert_allclose(Ab[c], a_r, rtol=0, atol=1e-9 * np.abs(a_r).max())
    # a different candidate gives a different response
    assert np.abs(acc[0, :, 0] - acc[1, :, 0]).max() > 1e-3


def test_dataset_layout():
    prof = railmc.fra_profile(20.0, seed=3)
    ds = simulate(prof)
    assert ds["bogie_acceleration"].dims == ("scan",)
    assert ds["contact_force"].dims == ("scan", "wheel")
    assert ds["bogie_acceleration"].attrs["units"] == "m s-2"
    assert ds["x"].attrs["units"] == "m" and ds["time"].attrs["units"] == "s"
    dx = SimulationParams().scan_spacing
    np.testing.assert_allclose(np.diff(ds["x"]), dx)
    np.testing.assert_allclose(np.diff(ds["time"]), 0.002)
    # the profile under the leading wheel is the given one inside (away from the tapers)
    inner = (ds["x"] > 4) & (ds["x"] < 16)
    np.testing.assert_allclose(ds["profile"].where(inner, drop=True),
                               np.interp(ds["x"].where(inner, drop=True), prof["x"], prof), atol=1e-12)
    assert float(ds["profile"].where(ds["x"] < 0, drop=True).max()) == 0.0
    for key in ("vehicle", "track", "contact", "sim"):
        assert key in ds.attrs
    # a scan falls exactly on the start of the profile
    assert np.isclose(ds["x"].values, 0.0, atol=1e-9).any()


def test_profile_frame_is_kept():
    prof = harmonic_profile()
    shifted = prof.assign_coords(x=prof["x"] + 100.0)
    a, b = simulate(prof), simulate(shifted)
    np.testing.assert_allclose(b["x"], a["x"] + 100.0)
    # equal up to the round-off of shifting the coordinate by 100 m
    scale = float(np.abs(a["bogie_acceleration"]).max())
    np.testing.assert_allclose(a["bogie_acceleration"], b["bogie_acceleration"], rtol=0, atol=1e-9 * scale)


def test_plain_array_with_spacing():
    prof = harmonic_profile()
    a = simulate(prof)
    b = simulate(prof.values, spacing=float(prof["x"][1] - prof["x"][0]))
    np.testing.assert_allclose(a["bogie_acceleration"], b["bogie_acceleration"], atol=1e-12)


@pytest.mark.parametrize("kwargs,error,match", [
    (dict(profile=np.array([0.0, np.nan, 0.0]), spacing=1.0), ValueError, "non-finite"),
    (dict(profile=np.zeros(10)), ValueError, "spacing"),
    (dict(profile="flat"), TypeError, "profile"),
    (dict(profile=np.zeros(10), spacing=1.0, method="magic"), ValueError, "method"),
    (dict(profile=np.zeros(10), spacing=1.0, vehicle="car"), TypeError, "vehicle"),
    (dict(profile=np.zeros(10), spacing=1.0, sim=SimulationParams(lead_in=15.0)), ValueError, "lead_in"),
    (dict(profile=np.zeros(10), spacing=1.0, sim=SimulationParams(lead_out=4.0)), ValueError, "lead_out"),
    (dict(profile=np.zeros(10), spacing=1.0, sim=SimulationParams(speed=0.0)), ValueError, "duration"),
    (dict(profile=np.zeros(10), spacing=1.0, duration=100.0), ValueError, "duration"),
])
def test_bad_input(kwargs, error, match):
    profile = kwargs.pop("profile")
    with pytest.raises(error, match=match):
        simulate(profile, **kwargs)


# -- beyond the paper's step: schemes, sub-steps, contact forces, the nonlinear law, the window --

P0 = VehicleParams().static_wheel_load


@pytest.mark.parametrize("integrator", ["wilson", "newmark"])
def test_mean_contact_force_on_smooth_track_is_the_static_load(integrator):
    # the wheel loads, averaged over a run on a perfectly smooth track, carry exactly the car's
    # weight: a quarter of it each (read from the interpolated displacements instead, Wilson's
    # forces sat 1.5-4.5 % high)
    ds = simulate(np.zeros(401), spacing=0.5, sim=SimulationParams(integrator=integrator))
    mean = ds["contact_force"].isel(scan=slice(200, None)).mean("scan").values
    np.testing.assert_allclose(mean, P0, rtol=0.005)
    assert "interpolated" in ds["contact_force"].attrs["computed_as"]


@pytest.mark.parametrize("sim", [SimulationParams(integrator="newmark"), SimulationParams(substeps=3),
                                 SimulationParams(integrator="newmark", substeps=2, track_window=40.0)],
                         ids=["newmark", "wilson-substeps", "newmark-substeps-window"])
@pytest.mark.parametrize("law", ["linear", "hertz"])
def test_fast_path_equals_reference_path_for_every_option(sim, law):
    prof = harmonic_profile(length=30.0, amplitude=4e-3)
    contact = railmc.ContactParams(law=law)
    fast = simulate(prof, sim=sim, contact=contact)
    ref = simulate(prof, sim=sim, contact=contact, method="reference", duration=0.25 if sim.substeps == 1 else 0.12)
    n = ref.sizes["scan"]
    for name in ("bogie_acceleration", "trailing_bogie_acceleration", "bogie_pitch_acceleration", "contact_force"):
        scale = float(np.abs(ref[name]).max())
        np.testing.assert_allclose(fast[name].isel(scan=slice(0, n)), ref[name], rtol=0, atol=1e-8 * scale,
                                   err_msg=name)


@pytest.mark.parametrize("integrator", ["wilson", "newmark"])
def test_track_window_equals_the_full_line(integrator):
    prof = railmc.fra_profile(200.0, track_class=4, seed=1)
    full = simulate(prof, sim=SimulationParams(integrator=integrator, track_window=None))
    window = simulate(prof, sim=SimulationParams(integrator=integrator))
    assert window.attrs["track_window"] < window.attrs["track_length"]  # the window is in use
    for name in ("bogie_acceleration", "contact_force"):
        gap = float(np.abs(window[name] - full[name]).max() / np.abs(full[name]).max())
        assert gap < 1e-6, (name, gap)


def test_window_shorter_than_the_car_is_refused():
    with pytest.raises(ValueError, match="track_window"):
        simulate(np.zeros(50), spacing=1.0, sim=SimulationParams(track_window=20.0))


def test_cost_per_scan_does_not_grow_with_the_track():
    # the window's matrices are those of any window: the same DOFs for 0.5 km as for 5 km
    from railmc.simulation import prepare_run

    sizes = {}
    for length in (500.0, 5000.0):
        run = prepare_run(as_profile(np.zeros(11), spacing=length / 10), *resolve_params())
        sizes[length] = run.model.n_dof
    assert sizes[500.0] == sizes[5000.0] < 1000


def hertz_difference(amplitude):
    prof = harmonic_profile(length=30.0, wavelength=2.0, amplitude=amplitude)
    lin = simulate(prof)
    her = simulate(prof, contact=railmc.ContactParams(law="hertz"))
    dynamic = float(np.abs(lin["contact_force"] - P0).max())
    return dynamic, float(np.abs(her["contact_force"] - lin["contact_force"]).max())


def test_hertz_agrees_with_the_linear_spring_to_second_order():
    # (d0 + delta)^(3/2) against its tangent at the static compression d0: for the same
    # compression the two laws differ by dP^2 / (6 P0), dP = kH delta the linear dynamic force.
    # In the coupled run the contact, 15 times stiffer than the track, hardly sets the forces,
    # so their difference stays below that bound; and being of second order it must grow with
    # the square of the irregularity: 16 times for 4 times the amplitude (a first-order error
    # would give 4, third order 64; sleeper passing, the same for both, mixes in a little).
    dp_small, small = hertz_difference(4e-4)
    dp_large, large = hertz_difference(1.6e-3)
    assert dp_large < 0.5 * P0  # wheels well in contact: the linearisation's regime
    for dp, diff in ((dp_small, small), (dp_large, large)):
        assert diff < dp**2 / (6 * P0)
    assert 10 < large / small < 20


def test_wheel_leaves_the_rail_over_a_deep_dip():
    x = np.linspace(0, 20, 801)
    dip = np.where((x > 8) & (x < 10), -0.015 * (1 - np.cos(np.pi * (x - 8))), 0.0)  # 30 mm deep, 2 m long
    prof = xr.DataArray(dip, dims="x", coords={"x": x})
    for law, loses in (("hertz", True), ("linear", False)):
        ds = simulate(prof, contact=railmc.ContactParams(law=law))
        force = ds["contact_force"].values
        assert np.isfinite(force).all() and np.isfinite(ds["bogie_acceleration"]).all()
        if loses:
            out = force == 0.0
            assert out.any(axis=0).all()  # every wheel leaves the rail ...
            np.testing.assert_allclose(ds["contact_loss"], out.mean(axis=0))
            assert (force >= 0).all()  # ... and the force is exactly 0 out of contact, never tension
        else:
            assert (ds["contact_loss"] == 0).all() and force.min() < 0  # the linear spring pulls the rail


def dropped_wheel_model(gap):
    """A wheel lifted ``gap`` m clear of an (almost) rigid rail, its suspension a constant preload.

    The primary spring is so soft that its force, the wheel's share of the car's weight, stays
    constant to 1e-5 over the wheel's travel; the track is so stiff that the rail moves by 1e-8 m.
    """
    vehicle = VehicleParams(kpw=1e3, cpw=0.0)
    track = TrackParams(kp=1e13, kba=1e13, ksb=1e13, Er=2e15)
    contact = railmc.ContactParams(law="hertz")
    sim = SimulationParams(speed=0.0, substeps=16, track_window=None)
    from railmc.simulation import prepare_run

    run = prepare_run(as_profile(np.zeros(11), spacing=0.5), vehicle, track, contact, sim, duration=0.04)
    model = run.model
    u = model.static_state(run.elevations)
    w1 = model.wheel_dofs[0]
    u[w1] += model.compression_offset + gap  # the static compression released, then the gap
    a = np.zeros_like(u)
    m = vehicle.side_fraction * vehicle.mw
    a[w1] = -P0 / m  # free of the rail, the wheel falls under its load
    return run, model, u, a, m


def test_dropped_wheel_against_solve_ivp_with_separation_event():
    from scipy.integrate import solve_ivp

    gap = 2e-4
    run, model, u, a, m = dropped_wheel_model(gap)
    U, V, A = u[None].copy(), np.zeros((1, u.size)), a[None].copy()
    D = model.compression(u, run.elevations, 0)[None].copy()
    n = run.layout.n_scans - 1
    _, force = model.run(U, V, A, D, run.elevations[None], 0, n)
    force = force[0, :, 0]
    t = model.sim.dt * np.arange(1, n + 1)

    # the oracle: m z'' = P(d0 - z) - P0, z from the static position, P the Hertz law
    G, d0 = model.contact.G, model.compression_offset
    law = lambda d: (max(d, 0.0) / G) ** 1.5  # noqa: E731
    rhs = lambda _, y: [y[1], (law(d0 - y[0]) - P0) / m]  # noqa: E731
    touch = lambda _, y: d0 - y[0]  # noqa: E731  (compression: 0 at contact and at separation)
    touch.direction = 0
    sol = solve_ivp(rhs, (0, t[-1]), [d0 + gap, 0.0], method="DOP853", rtol=1e-11, atol=1e-14,
                    events=touch, dense_output=True)
    contact, separation = sol.t_events[0][:2]
    f_ode = np.array([law(d0 - sol.sol(ti)[0]) for ti in t])
    # free fall from the gap under the load, then the impact: both reach the rail at the same time
    assert contact == pytest.approx(np.sqrt(2 * gap * m / P0), rel=1e-6)
    # the first impact in railmc's record: from the first scan in contact to the first out of it again
    on = np.flatnonzero(force > 0)[0]
    off = on + np.flatnonzero(force[on:] == 0)[0]
    assert abs(t[on] - contact) < model.sim.dt and abs(t[off] - separation) < model.sim.dt
    h = model.sim.dt / model.sim.substeps
    assert separation - contact > 5 * h  # the impact is resolved by the sub-steps
    # the force through the first impact (measured: within 0.5 % of the oracle's peak) and its peak
    impact = t < separation + model.sim.dt
    assert np.abs(force[impact] - f_ode[impact]).max() < 0.02 * f_ode[impact].max()
    assert force[impact].max() == pytest.approx(f_ode[impact].max(), rel=0.02)
    # in the air again, the force is exactly 0 until the oracle's wheel lands a second time
    second = sol.t_events[0][2] if sol.t_events[0].size > 2 else t[-1]
    assert (force[(t > separation + model.sim.dt) & (t < second - model.sim.dt)] == 0.0).all()


def test_recorded_channels():
    ds = simulate(harmonic_profile())
    for name, units in (("bogie_acceleration", "m s-2"), ("trailing_bogie_acceleration", "m s-2"),
                        ("bogie_pitch_acceleration", "rad s-2"), ("trailing_bogie_pitch_acceleration", "rad s-2"),
                        ("body_acceleration", "m s-2"), ("body_pitch_acceleration", "rad s-2"),
                        *((f"axle_box_acceleration_{k}", "m s-2") for k in range(1, 5))):
        assert ds[name].dims == ("scan",) and ds[name].attrs["units"] == units
        assert np.abs(ds[name]).max() > 0
    assert ds["contact_loss"].dims == ("wheel",)


def test_elevations_in_millimetres_are_refused_or_converted():
    x = np.linspace(0, 10, 101)
    mm = xr.DataArray(3.0 * np.sin(x), dims="x", coords={"x": x})  # 3 mm, written in mm
    with pytest.raises(ValueError, match="millimetres"):
        simulate(mm)
    as_mm = simulate(mm.assign_attrs(units="mm"))
    as_m = simulate(mm * 1e-3)
    np.testing.assert_allclose(as_mm["profile"], as_m["profile"], rtol=1e-15, atol=0)
    with pytest.raises(ValueError, match="units"):
        simulate(mm.assign_attrs(units="inch"))


def test_negative_contact_force_is_recorded():
    # class 1 at 200 km/h: the linear spring goes into tension
    ds = simulate(railmc.fra_profile(20.0, track_class=1, seed=3), sim=SimulationParams.from_kmh(200.0))
    assert ds.attrs["min_contact_force"] == pytest.approx(float(ds["contact_force"].min()))
    assert ds.attrs["contact_tension_scans"] == int((ds["contact_force"] < 0).any("wheel").sum()) > 0
    smooth = simulate(np.zeros(41), spacing=0.5)
    assert smooth.attrs["contact_tension_scans"] == 0


def test_huge_runs_are_refused_before_allocating():
    with pytest.raises(ValueError, match="GiB"):
        railmc.fra_profile(1e9)
    with pytest.raises(ValueError, match="GiB"):
        simulate(np.zeros(3), spacing=5e8)
