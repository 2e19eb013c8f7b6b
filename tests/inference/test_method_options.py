"""Each method's options declared once (railmc.params): infer(), study files and the command line agree."""
import inspect

import pytest
import xarray as xr

import railmc
from railmc.params import (
    METHOD_OPTIONS,
    METHOD_PARAMS,
    METHODS,
    CEParams,
    DoubleIntegrationParams,
    LSParams,
    check_method_options,
    method_options,
    option_declarations,
)
from railmc.studies.methods import MethodSpec

#: infer()'s keywords that every method takes.
COMMON = {"measured", "method", "vehicle", "track", "contact", "sim", "seed", "progress", "settling", "start"}


def test_every_method_has_one_parameter_class_declaring_its_options():
    assert tuple(METHOD_PARAMS) == METHODS
    assert {METHOD_PARAMS[m] for m in METHODS} == {CEParams, LSParams, DoubleIntegrationParams}
    for method, cls in METHOD_PARAMS.items():
        assert cls.METHOD == method and cls.OPTIONS == method_options(method)
        assert all(o.method == method for o in cls.OPTIONS)
    names = [o.name for o in option_declarations()]
    assert len(names) == len(set(names)), "an option name belongs to one method"


def test_infer_takes_exactly_the_declared_options_with_their_unset_defaults():
    parameters = inspect.signature(railmc.infer).parameters
    declared = {o.name: o for o in option_declarations()}
    assert set(parameters) - COMMON == set(declared)
    for name, option in declared.items():
        assert parameters[name].kind is inspect.Parameter.KEYWORD_ONLY
        assert parameters[name].default == option.unset, name
        # "unset" is the declared default, or None standing for it
        assert option.unset is None or option.unset == option.default, name


def test_method_options_table_is_the_declarations():
    assert METHOD_OPTIONS == {m: {o.name: o.unset for o in method_options(m)} for m in METHODS}
    assert METHOD_OPTIONS["double_integration"] == {"band": (1.0, 50.0)}
    assert set(METHOD_OPTIONS["ce"]) == {"ce", "evaluator", "history"}


def test_an_option_of_another_method_is_refused_and_an_unset_one_is_not():
    check_method_options("ce", {"ends": "open", "band": (1.0, 50.0), "channels": None})
    with pytest.raises(ValueError, match="band is an option of method 'double_integration', not of 'ce'"):
        check_method_options("ce", {"band": (2.0, 40.0)})
    with pytest.raises(ValueError, match="method must be one of"):
        method_options("kalman")


def test_study_tables_take_the_declared_options_of_study_files():
    study = {o.name for o in option_declarations() if o.study}
    assert set(MethodSpec.model_fields) == study | {"method"}
    assert {"history", "estimate_uncertainty"}.isdisjoint(study)


# (method, option, bad value, what the message says): each refused alike by infer() and by a study file's table
BAD = [
    ("least_squares", "ends", "closed", r"ends must be one of \['open', 'known'\]"),
    ("least_squares", "solver", "lsqr", r"solver must be one of \['cg', 'dense'\]"),
    ("least_squares", "regularisation", "aic", r"regularisation must be one of \['ml', 'gcv', 'discrepancy'\]"),
    ("least_squares", "regularisation", -2.0, "regularisation must be one of .* or a number > 0"),
    ("least_squares", "assumed_noise", 0.0, "assumed_noise must be > 0"),
    ("least_squares", "assumed_noise", 1.5, "assumed_noise must be a finite number >= 0 and <= 1"),
    ("least_squares", "channels", ["wheel_acceleration"], r"unknown channel\(s\) \['wheel_acceleration'\]"),
    ("least_squares", "channels", [], "channels must name at least one of"),
    ("least_squares", "channels", "bogie_acceleration", "channels must be a list of names"),
    ("least_squares", "estimate", ["stiffness"], r"unknown property name\(s\) \['stiffness'\]"),
    ("ce", "evaluator", "magic", r"evaluator must be one of \['superposition', 'brute'\]"),
    ("double_integration", "band", (50.0, 1.0), r"band must be two wavelengths 0 < min < max \(m\)"),
    ("double_integration", "band", (0.0, 10.0), "band must be two wavelengths"),
]


@pytest.mark.parametrize("method, name, value, message", BAD, ids=lambda v: str(v))
def test_infer_and_study_tables_refuse_the_same_values_by_name(method, name, value, message):
    # infer() checks a method's options before it looks at the measurement: refused before any work
    with pytest.raises((ValueError, TypeError), match=message):
        railmc.infer(xr.Dataset(), method=method, **{name: value})
    with pytest.raises(ValueError, match=message):
        MethodSpec(method=method, **{name: value})


def test_settings_are_objects_for_infer_and_tables_in_study_files():
    with pytest.raises(TypeError, match="ls must be a LSParams or None, got dict"):
        railmc.infer(xr.Dataset(), method="least_squares", ls={"max_iterations": 5})
    with pytest.raises(ValueError, match="LSParams.max_iterations must be >= 1"):
        MethodSpec(method="least_squares", ls={"max_iterations": 0})
    with pytest.raises(ValueError, match="CEParams.population must be >= 1"):
        MethodSpec(method="ce", ce={"population": 0})
    with pytest.raises(ValueError, match=r"unknown field\(s\) \['populaton'\]"):
        MethodSpec(method="ce", ce={"populaton": 50})
    assert MethodSpec(method="ce", ce={"population": 50}).options() == {"ce": {"population": 50}}


def test_infer_refuses_settings_of_the_wrong_kind():
    with pytest.raises(TypeError, match="ls must be a LSParams"):
        railmc.infer(xr.Dataset(), method="least_squares", ls=CEParams())
    with pytest.raises(TypeError, match="history must be True or False"):
        railmc.infer(xr.Dataset(), method="ce", history="yes")


def test_declarations_give_the_command_line_its_flags():
    flags = {o.flag: o for o in option_declarations() if o.help}
    assert {"--evaluator", "--channels", "--ends", "--regularisation", "--assumed-noise", "--solver",
            "--band", "--samples", "--property-uncertainty"} == set(flags)
    assert flags["--samples"].parse("16") == 16 and flags["--property-uncertainty"].parse("0.05") == 0.05
    with pytest.raises(ValueError, match="samples"):
        flags["--samples"].parse("-1")
    assert flags["--ends"].choices == ("open", "known") and flags["--ends"].default == "open"
    assert flags["--channels"].parse(" bogie_acceleration, body_acceleration ") == ["bogie_acceleration",
                                                                                  "body_acceleration"]
    assert flags["--regularisation"].parse("0.5") == 0.5 and flags["--regularisation"].parse("gcv") == "gcv"
    assert flags["--band"].parse("2,40") == (2.0, 40.0)
    assert flags["--assumed-noise"].parse("0.03") == 0.03
    with pytest.raises(ValueError, match="ends must be one of"):
        flags["--ends"].parse("closed")
    assert "least_squares" in flags["--ends"].help and flags["--ends"].method == "least_squares"


@pytest.fixture(scope="module")
def noisy10():
    return railmc.add_noise(railmc.simulate(railmc.fra_profile(10.0, track_class=4, seed=2)), 0.03, seed=1)


def test_least_squares_says_whether_it_converged(noisy10):
    result = railmc.infer(noisy10, method="least_squares", seed=1)
    assert bool(result["converged"]) is True and result.attrs["convergence_note"] == ""
    assert result["converged"].dtype == bool and result["converged"].ndim == 0
    capped = railmc.infer(noisy10, method="least_squares", seed=1, ls=LSParams(max_iterations=1))
    assert bool(capped["converged"]) is False
    assert "max_iterations" in capped.attrs["convergence_note"] or "cap" in capped.attrs["convergence_note"]


def test_ce_says_how_many_phases_were_capped(noisy10):
    result = railmc.infer(noisy10, method="ce", seed=1, ce=CEParams(max_iterations=2))
    capped = int((~result["phase_converged"]).sum())
    assert capped > 0 and bool(result["converged"]) is False
    assert f"{capped} of {result.sizes['phase']} CE phases" in result.attrs["convergence_note"]
    # a threshold every phase meets at once: all converged, nothing to note
    easy = railmc.infer(noisy10, method="ce", seed=1, ce=CEParams(max_iterations=2, threshold_mm=10.0))
    assert bool(easy["phase_converged"].all()) and bool(easy["converged"]) is True
    assert easy.attrs["convergence_note"] == ""


def test_double_integration_always_converges(noisy10):
    result = railmc.infer(noisy10, method="double_integration", band=(1.0, 5.0))
    assert bool(result["converged"]) is True and result.attrs["convergence_note"] == ""
