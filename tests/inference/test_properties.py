"""Joint estimation of properties with the profile (``infer(..., estimate=[...])``)."""
import dataclasses

import numpy as np
import pytest

import railmc
from railmc.model.irregularity import fra_profile
from railmc.model.vehicle import CHANNELS
from railmc.params import SimulationParams, VehicleParams

SIM = SimulationParams.from_kmh(150.0)
TRUE = VehicleParams()


def measurement(length):
    clean = railmc.simulate(fra_profile(length, track_class=4, seed=1), sim=SIM)
    return railmc.add_noise(clean, 0.03, seed=4)


@pytest.fixture(scope="module")
def measured():
    """10 m: what these tests claim holds at any length, and each inference costs half a 20 m one's."""
    return measurement(10.0)


def test_is_off_unless_asked(measured):
    result = railmc.infer(measured)
    assert "estimated_property" not in result and "property" not in result.dims


@pytest.mark.parametrize("length", [10.0, pytest.param(20.0, marks=pytest.mark.slow)])
def test_with_all_channels_a_wrong_bogie_mass_is_found_and_the_profile_improves(length):
    """The bogie believed 20 % heavy: the marginal likelihood of six channels moves it back.

    Found within 10 % from 10 m (measured 5.0 %; 4.7 % from 20 m); believed all but certain
    (estimate_uncertainty 0.001) it stays 20 % off and the test fails.
    """
    measured = measurement(length)
    believed = dataclasses.replace(TRUE, mb=1.2 * TRUE.mb)
    plain = railmc.infer(measured, vehicle=believed, channels=list(CHANNELS))
    joint = railmc.infer(measured, vehicle=believed, channels=list(CHANNELS), estimate=["mb"],
                         estimate_uncertainty=0.2)
    assert list(joint["property"].values) == ["mb"] and joint["property_units"].values[0] == "kg"
    assert float(joint["believed_property"][0]) == pytest.approx(1.2 * TRUE.mb)
    found = float(joint["estimated_property"][0]) / TRUE.mb
    assert abs(found - 1.0) < 0.1, found  # from 20 % off to within 10 %
    assert float(joint["rms_error"]) < 0.6 * float(plain["rms_error"])
    assert joint.attrs["estimate_evaluations"] > 1


def test_at_zero_uncertainty_nothing_moves(measured):
    result = railmc.infer(measured, estimate=["mb", "ksb"], estimate_uncertainty=0.0)
    np.testing.assert_array_equal(result["estimated_property"].values, result["believed_property"].values)
    assert result.attrs["estimate_evaluations"] == 0
    plain = railmc.infer(measured)
    np.testing.assert_array_equal(result["inferred_profile"].values, plain["inferred_profile"].values)


@pytest.mark.parametrize("kwargs, message", [
    ({"estimate": ["mb"]}, "estimate_uncertainty"),
    ({"estimate": ["wheel_size"], "estimate_uncertainty": 0.1}, "allowed"),
    ({"estimate": ["mb", "mb"], "estimate_uncertainty": 0.1}, "repeat"),
    ({"estimate": ["mb"], "estimate_uncertainty": 1.5}, "estimate_uncertainty"),
    ({"method": "ce", "estimate": ["mb"], "estimate_uncertainty": 0.1}, "estimate"),
])
def test_bad_requests_are_refused_by_name(measured, kwargs, message):
    with pytest.raises(ValueError, match=message):
        railmc.infer(measured, **kwargs)
