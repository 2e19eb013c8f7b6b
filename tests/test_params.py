"""Parameter sets: the model specification's defaults, validation, round trips."""
import dataclasses
import math

import pytest

from railmc import ContactParams, SimulationParams, TrackParams, VehicleParams, hertz_stiffness

# Table 2 and Table 3 of the paper, as the model specification reads them.
TABLE2 = dict(mw=1844, mb=5631, mv=59364, Ib=9487, Iv=1.7e6, kpw=4.8e6, cpw=60e3, ks=1.8e6,
              cs=90e3, Lv=11.46, Lb=3.0, side_fraction=0.5)
TABLE3 = dict(Er=20.6e10, Ar=7.7e-3, Ir=32.2e-6, mu_r=60.64, kp=65e6, cp=75e3, ms=251, Ls=0.545,
              kba=138e6, cba=59e3, mba=531.4, ksb=78e6, csb=31.1e3)


def test_defaults_are_the_papers_tables():
    assert VehicleParams().to_dict() == TABLE2
    assert TrackParams().to_dict() == TABLE3
    sim = SimulationParams()
    assert sim.dt == 0.002 and sim.theta == 1.420815
    assert sim.speed == pytest.approx(150 / 3.6)
    assert sim.lead_in == 30 and sim.lead_out == 30
    assert sim.scan_spacing == pytest.approx(0.08333, abs=1e-4)
    assert ContactParams().wheel_radius == 0.43


def test_wheel_offsets():
    assert VehicleParams().wheel_offsets == pytest.approx((0, 3, 11.46, 14.46))


def test_hertz_stiffness_is_about_1_3e9():
    # static load of one wheel on one rail: half the car's weight over four wheels
    P0 = 0.5 * (59364 + 2 * 5631 + 4 * 1844) * 9.81 / 4
    G = 4.57e-8 * 0.43 ** (-0.149)
    expected = 1.5 * P0 ** (1 / 3) / G
    assert hertz_stiffness() == pytest.approx(expected, rel=1e-12)
    assert 1.25e9 < expected < 1.35e9
    assert hertz_stiffness(contact=ContactParams(k_hertz=2e9)) == 2e9


@pytest.mark.parametrize("cls,field", [(VehicleParams, "kpw"), (VehicleParams, "mv"),
                                       (TrackParams, "kp"), (TrackParams, "Ls"),
                                       (SimulationParams, "dt"), (ContactParams, "wheel_radius")])
@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf])
def test_non_positive_or_non_finite_refused(cls, field, bad):
    with pytest.raises(ValueError, match=field):
        cls(**{field: bad})


def test_damping_may_be_zero_but_not_negative():
    assert VehicleParams(cs=0.0).cs == 0.0
    with pytest.raises(ValueError, match="cs"):
        VehicleParams(cs=-1.0)


def test_theta_below_stability_limit_refused():
    SimulationParams(theta=1.37)
    with pytest.raises(ValueError, match="theta"):
        SimulationParams(theta=1.3)


def test_side_fraction_above_one_refused():
    with pytest.raises(ValueError, match="side_fraction"):
        VehicleParams(side_fraction=1.5)


def test_wrong_type_refused():
    with pytest.raises(TypeError, match="kpw"):
        VehicleParams(kpw="4.8e6")
    with pytest.raises(TypeError, match="dt"):
        SimulationParams(dt=True)


def test_replace_and_round_trip():
    v = dataclasses.replace(VehicleParams(), kpw=5e6)
    assert v.kpw == 5e6 and v.mw == 1844
    assert VehicleParams.from_dict(v.to_dict()) == v
    for cls in (TrackParams, ContactParams, SimulationParams):
        assert cls.from_dict(cls().to_dict()) == cls()
    with pytest.raises(ValueError, match="kpw"):
        dataclasses.replace(v, kpw=-1)
    with pytest.raises(ValueError, match="unknown field"):
        VehicleParams.from_dict({"kpw": 1e6, "bogus": 1})


def test_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        VehicleParams().kpw = 1.0


def test_speed_constructor():
    assert SimulationParams.from_kmh(150).speed == pytest.approx(41.6667, rel=1e-5)
    assert SimulationParams.from_kmh(90, dt=0.001).speed_kmh == pytest.approx(90)


def test_parameter_helpers_moved_to_params_keep_their_old_import_path():
    import railmc.params as params
    import railmc.simulation as simulation

    for name in ("resolve_params", "params_attrs", "params_from_attrs"):
        assert getattr(simulation, name) is getattr(params, name) and name in simulation.__all__
    sets = params.resolve_params(sim=SimulationParams.from_kmh(100.0))
    assert params.params_from_attrs(params.params_attrs(*sets)) == sets
    with pytest.raises(TypeError, match="track must be a TrackParams"):
        params.resolve_params(track=VehicleParams())


def test_seed_purposes_keep_the_spawn_keys_past_results_were_drawn_with():
    from railmc import seeding
    from railmc.studies import sensitivity

    assert (seeding.CHANNEL_NOISE_KEY, seeding.LINE_SEGMENT_KEY, seeding.SENSITIVITY_KEY) == (1000, 7000, 2**20)
    assert sensitivity.SENSITIVITY_KEY is seeding.SENSITIVITY_KEY
