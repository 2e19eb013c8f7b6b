"""Study files: the shipped ones load; each kind of bad file is refused, naming the field."""
from pathlib import Path
from typing import get_args

import numpy as np
import pytest

from railmc.cli import main
from railmc.errors import StudyError
from railmc.inference.uncertainty import DESIGNS, PropertyDistribution, perturb
from railmc.params import EVALUATORS, METHODS
from railmc.studies.methods import MethodSpec
from railmc.studies.spec import Study, load_study, study_from_dict

STUDIES = Path(__file__).resolve().parents[2] / "studies"

GOOD = """
name = "t"
[levels]
"0.0" = 1
"""


def test_shipped_studies_load():
    paper = load_study(STUDIES / "paper.toml")
    assert paper.uncertainty_levels == [0.0, 0.05, 0.10]
    assert paper.n_tests == [10, 20, 20]
    assert paper.profile.track_class == 4 and paper.speed_kmh == 150 and paper.noise == 0.03
    assert paper.properties == ["kpw", "cpw", "ks", "cs", "kp", "kba", "ksb", "mba"]
    quick = load_study(STUDIES / "quick.toml")
    assert len(quick.cases()) <= 20


def test_study_files_name_the_declared_methods_and_evaluators():
    # the schema's Literal types (what mypy reads) are the declared tuples, value for value
    assert get_args(MethodSpec.model_fields["method"].annotation) == METHODS
    assert get_args(Study.model_fields["evaluator"].annotation) == EVALUATORS
    assert get_args(Study.model_fields["design"].annotation) == DESIGNS


def test_methods_as_names_and_labelled_tables():
    study = study_from_dict({
        "name": "t", "levels": {"0.0": 1}, "method": ["ce", "ls_all", "least_squares", "double_integration"],
        "channels": ["bogie_acceleration"], "ls": {"prior_length": 50.0}, "ce": {"population": 50},
        "methods": {"ls_all": {"method": "least_squares", "channels": ["bogie_acceleration", "body_acceleration"],
                               "ends": "known", "ls": {"kernel_length": 120}}}})
    ce, ls_all, ls, di = study.variants
    assert [v.label for v in study.variants] == ["ce", "ls_all", "least_squares", "double_integration"]
    assert ce.method == "ce" and ce.options["ce"].population == 50 and ce.options["evaluator"] == "superposition"
    assert ls_all.options["channels"] == ["bogie_acceleration", "body_acceleration"]
    assert ls_all.options["ends"] == "known"
    assert ls_all.options["ls"].kernel_length == 120 and ls_all.options["ls"].prior_length == 50.0  # over the study's
    assert ls.options["channels"] == ["bogie_acceleration"] and "ends" not in ls.options
    assert di.method == "double_integration" and di.options == {}
    # the default of a new study file is least squares; the method list is part of what results depend on
    plain = study_from_dict({"name": "t", "levels": {"0.0": 1}})
    assert [v.method for v in plain.variants] == ["least_squares"]
    assert plain.fingerprint() != study_from_dict({"name": "t", "levels": {"0.0": 1}, "method": "ce"}).fingerprint()


def test_levels_as_tables_or_quoted_keys():
    a = study_from_dict({"name": "t", "levels": {"0.0": 2, "0.05": 3}})
    b = study_from_dict({"name": "t", "levels": [{"uncertainty": 0.0, "tests": 2},
                                                 {"uncertainty": 0.05, "tests": 3}]})
    assert a.fingerprint() == b.fingerprint()
    assert a.cases() == [(0, 0), (0, 1), (1, 0), (1, 1), (1, 2)]


def test_fingerprint_follows_what_results_depend_on():
    base = study_from_dict({"name": "t", "levels": {"0.0": 2}})
    assert base.fingerprint() == study_from_dict({"name": "t", "levels": {"0.0": 2}, "output": "x.zarr"}).fingerprint()
    assert base.fingerprint() != study_from_dict({"name": "t", "levels": {"0.0": 2}, "seed": 1}).fingerprint()
    other_vehicle = {"name": "t", "levels": {"0.0": 2}, "vehicle": {"kpw": 5e6}}
    assert base.fingerprint() != study_from_dict(other_vehicle).fingerprint()


def test_case_seeds_are_independent_of_order():
    s = study_from_dict({"name": "t", "seed": 5, "levels": {"0.0": 2, "0.1": 2}})
    a = s.case_seed(1, 0, "noise").generate_state(4)
    assert (a == s.case_seed(1, 0, "noise").generate_state(4)).all()
    assert not (a == s.case_seed(1, 1, "noise").generate_state(4)).all()
    assert not (a == s.case_seed(1, 0, "ce").generate_state(4)).all()


@pytest.mark.parametrize("extra,field", [
    ('colour = "red"\n', "colour"),
    ('seed = "one"\n', "seed"),
    ("noise = -0.1\n", "noise"),
    ('properties = ["kpw", "stiffness"]\n', "properties"),
    ('evaluator = "magic"\n', "evaluator"),
    ("[profile]\ntrack_class = 9\n", "profile.track_class"),
    ("[profile]\nlenght = 5.0\n", "profile.lenght"),
    ("[vehicle]\nkpw = -1.0\n", "vehicle"),
    ("[vehicle]\nwheels = 4\n", "vehicle"),
    ("[ce]\npopulation = 0\n", "ce"),
    ('output = "results/x.nc"\n', "output"),
    ("[simulation]\nlead_in = 10.0\n", "lead_in"),
    ('method = "magic"\n', "method entry 'magic'"),
    ('method = ["ce", "ce"]\n', "twice"),
    ('channels = ["wheel_acceleration"]\n', "channels"),
    ("[ls]\nprior = \"flat\"\n", "ls"),
    ('[methods.x]\nmethod = "ce"\nends = "known"\n', "ends is a key for method 'least_squares'"),
    ('[methods.x]\nmethod = "least_squares"\nchannels = []\n', "methods.x.channels"),
    ('[methods.x]\nmethod = "least_squares"\nregularisation = -2.0\n', "regularisation"),
    ('[methods.ce]\nmethod = "ce"\n', "label 'ce'"),
    ('[methods.x]\nmethod = "ce"\nestimate = ["kpw"]\n', "estimate is a key for method 'least_squares'"),
    ('[methods.x]\nmethod = "least_squares"\nestimate = ["stiffness"]\n', "methods.x.estimate"),
    ('[methods.x]\nmethod = "least_squares"\n', "not run: add them to method"),
    ('[properties.kpw]\ndistribution = "gamma"\n', "properties.kpw.distribution: Input should be 'normal', "
                                                   "'lognormal', 'uniform' or 'truncated_normal' (got 'gamma')"),
    ("[properties.kpw]\nspread = 0.1\n", "properties.kpw.spread: unknown key; allowed: ['distribution', 'std', "
                                          "'relative', 'low', 'high']"),
    ("[properties.kpw]\nstd = -0.1\n", "properties.kpw: std must be > 0"),
    ("[properties.kpw]\nstd = 0.1\nrelative = 3\n", "properties.kpw.relative"),
    ('[properties.ks]\ndistribution = "uniform"\nlow = 0.8\n', "properties.ks: a uniform distribution takes both"),
    ('[properties.mb]\ndistribution = "truncated_normal"\n', "properties.mb: a truncated_normal distribution takes"),
    ("[properties.stiffness]\n", "properties: unknown property name(s) ['stiffness']"),
    ("properties = 3\n", "properties must be a list of property names or a table"),
    ('correlation = [["kpw", "mb", 0.5]]\n', "correlation: entry ['kpw', 'mb', 0.5] names 'mb', which is not drawn"),
    ('correlation = [["kpw", "ks", 1.0]]\n', "correlation: rho of entry ['kpw', 'ks', 1.0] must be > -1 and < 1"),
    ('correlation = [["kpw", "ks"]]\n', "correlation.0.2"),
    ('design = "grid"\n', "design: Input should be 'random', 'lhs' or 'sobol' (got 'grid')"),
])
def test_bad_study_exit_2_names_the_field(tmp_path, monkeypatch, capsys, extra, field):
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "bad.toml"
    top, tables = (extra, "") if not extra.startswith("[") else ("", extra)
    path.write_text(top + GOOD + tables)
    assert main(["run", str(path)]) == 2
    err = capsys.readouterr().err
    assert field in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]  # nothing written


def test_a_variant_estimates_only_what_the_study_draws(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text('method = ["x"]\nproperties = ["kpw"]\n' + GOOD + '[methods.x]\nmethod = "least_squares"\n'
                    'estimate = ["mb"]\n')
    assert main(["run", str(path)]) == 2
    assert "method 'x' estimates ['mb'], which the study does not draw" in capsys.readouterr().err
    path.write_text('method = ["x"]\nproperties = ["kpw", "mb"]\n' + GOOD + '[methods.x]\nmethod = "least_squares"\n'
                    'estimate = ["mb"]\n')
    assert load_study(path).variants[0].options["estimate"] == ["mb"]


def test_unquoted_level_keys_are_explained(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text('name = "t"\n[levels]\n0.05 = 2\n')
    assert main(["run", str(path)]) == 2
    assert "quoted" in capsys.readouterr().err


def test_missing_and_invalid_files(tmp_path, capsys):
    assert main(["run", str(tmp_path / "none.toml")]) == 2
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n")
    assert main(["run", str(bad)]) == 2
    assert "TOML" in capsys.readouterr().err


def test_truth_table_overrides_the_belief():
    base = {"name": "t", "levels": {"0.0": 1}, "simulation": {"lead_out": 35.0}}
    plain = study_from_dict(base)
    assert not plain.truth_differs and plain.truth_params == plain.belief_params
    study = study_from_dict({**base, "truth": {"simulation": {"substeps": 8, "integrator": "newmark"},
                                               "contact": {"law": "hertz"}, "vehicle": {"kpw": 5e6}}})
    vehicle, _, contact, sim = study.truth_params
    assert (sim.substeps, sim.integrator, sim.lead_out, contact.law, vehicle.kpw) == (8, "newmark", 35.0, "hertz", 5e6)
    b_vehicle, _, b_contact, b_sim = study.belief_params
    assert (b_sim.substeps, b_sim.integrator, b_contact.law, b_vehicle.kpw) == (1, "wilson", "linear", 4.8e6)
    assert study.truth_differs and study.fingerprint() != plain.fingerprint()
    assert study.resolved()["truth"]["simulation"]["substeps"] == 8


@pytest.mark.parametrize("truth,field", [
    ('[truth.simulation]\ndt = 0.001\n', "truth.simulation"),
    ('[truth.simulation]\nintegrator = "euler"\n', "truth.simulation"),
    ('[truth.contact]\nlaw = "glue"\n', "truth.contact"),
    ('[truth]\nmodel = "x"\n', "truth.model"),
])
def test_bad_truth_table_names_the_field(tmp_path, capsys, truth, field):
    path = tmp_path / "bad.toml"
    path.write_text(GOOD + truth)
    assert main(["run", str(path)]) == 2
    assert field in capsys.readouterr().err


def test_paper_and_fidelity_studies_name_their_models():
    paper = load_study(STUDIES / "paper.toml")
    assert paper.method == "ce" and not paper.truth_differs
    fidelity = load_study(STUDIES / "fidelity.toml")
    _, _, contact, sim = fidelity.truth_params
    assert contact.law == "hertz" and sim.substeps == 8
    assert fidelity.belief_params == paper.belief_params  # the paper's 2 ms linear model believed


TABLES = {"kpw": {"distribution": "lognormal"}, "ks": {"distribution": "uniform", "low": 0.8, "high": 1.2},
          "mb": {"distribution": "truncated_normal", "std": 0.05, "low": 0.9, "high": 1.1}, "cpw": {}}


def test_properties_as_tables_of_distributions():
    study = study_from_dict({"name": "t", "levels": {"0.0": 1, "0.1": 4}, "properties": TABLES})
    assert study.properties == ["kpw", "ks", "mb", "cpw"]  # in the order written
    assert study.property_distributions["ks"] == PropertyDistribution("uniform", low=0.8, high=1.2)
    assert study.property_distributions["cpw"].is_plain
    assert not study.draws_as_perturb
    # a dump reads back as the same study
    assert study_from_dict(study.model_dump(mode="json")) == study
    resolved = study.resolved()
    assert resolved["properties"] == ["kpw", "ks", "mb", "cpw"]
    assert resolved["distributions"] == {k: v for k, v in TABLES.items() if v}  # the plain one left out
    assert "correlation" not in resolved and "design" not in resolved


def test_fingerprint_takes_distributions_correlation_and_design_only_when_not_the_default():
    base = {"name": "t", "levels": {"0.0": 1, "0.1": 2}, "properties": ["kpw", "ks", "cs"]}
    plain = study_from_dict(base)
    # the same study written as tables of defaults
    as_tables = study_from_dict({**base, "properties": {"kpw": {}, "ks": {}, "cs": {"distribution": "normal"}}})
    assert as_tables.draws_as_perturb and as_tables.fingerprint() == plain.fingerprint()
    assert study_from_dict({**base, "design": "random", "correlation": []}).fingerprint() == plain.fingerprint()
    changed = [study_from_dict({**base, **extra}).fingerprint() for extra in (
        {"properties": {"kpw": {"std": 0.1}, "ks": {}, "cs": {}}},
        {"properties": {"kpw": {"distribution": "lognormal"}, "ks": {}, "cs": {}}},
        {"correlation": [["kpw", "ks", 0.3]]},
        {"design": "lhs"}, {"design": "sobol"})]
    assert len(set(changed + [plain.fingerprint()])) == 6
    # the order of the pairs, or of a pair's names, is no difference
    one = study_from_dict({**base, "correlation": [["kpw", "ks", 0.3], ["cs", "kpw", -0.2]]})
    two = study_from_dict({**base, "correlation": [["kpw", "cs", -0.2], ["ks", "kpw", 0.3]]})
    assert one.fingerprint() == two.fingerprint()


def test_random_design_of_plain_properties_draws_bitwise_as_before():
    study = study_from_dict({"name": "t", "seed": 7, "levels": {"0.0": 2, "0.05": 3, "0.3": 3},
                             "properties": ["kpw", "kp", "mba"]})
    vehicle, track, _, _ = study.belief_params
    nominal = [vehicle.kpw, track.kp, track.mba]
    for i, j in study.cases():
        u = study.uncertainty_levels[i]
        # the oracle: the paper's rejection draw from the case's own stream, written out
        rng = np.random.default_rng(np.random.SeedSequence(7, spawn_key=(i, j, 1)))
        expected = []
        for p in nominal:
            value = p
            while u > 0:
                value = p + u * p * rng.standard_normal()
                if value > 0:
                    break
            expected.append(value)
        v, t, drawn = study.case_properties(i, j, vehicle, track)
        np.testing.assert_array_equal(drawn.values, expected)
        assert (v.kpw, t.kp, t.mba) == tuple(expected)
        seed = study.case_seed(i, j, "properties")
        assert drawn.identical(perturb(vehicle, track, u, study.properties, seed=seed)[2])


def test_a_latin_hypercube_study_stratifies_each_level_over_its_tests():
    n = 6
    study = study_from_dict({"name": "t", "seed": 3, "design": "lhs", "levels": {"0.0": 2, "0.1": n, "0.2": n},
                             "properties": {"kpw": {"distribution": "uniform", "low": 0.8, "high": 1.2},
                                            "mb": {"distribution": "uniform", "low": 0.5, "high": 1.5}}})
    vehicle, track, _, _ = study.belief_params
    p = np.array([vehicle.kpw, vehicle.mb])
    lo, width = np.array([0.8, 0.5]) * p, np.array([0.4, 1.0]) * p
    for j in range(2):  # level 0: the model as believed
        np.testing.assert_array_equal(study.case_properties(0, j, vehicle, track)[2].values, p)
    levels = []
    for i in (1, 2):
        # the declared tests, and the next batch of as many (tests extended beyond the declared ones)
        rows = np.array([study.case_properties(i, j, vehicle, track)[2].values for j in range(2 * n)])
        strata = np.floor((rows - lo) / width * n)
        for block in (strata[:n], strata[n:]):
            for k in range(2):
                np.testing.assert_array_equal(np.sort(block[:, k]), np.arange(n))
        assert not np.array_equal(strata[:n], strata[n:])
        levels.append(rows)
    assert not np.array_equal(levels[0], levels[1])  # each level its own design (the same bounds at both)


def test_a_sobol_study_keeps_its_first_rows_when_the_tests_grow():
    spec = {"name": "t", "seed": 3, "design": "sobol", "properties": {"kpw": {"distribution": "lognormal"}, "ks": {}},
            "correlation": [["kpw", "ks", 0.5]]}
    few, many = (study_from_dict({**spec, "levels": {"0.1": n}}) for n in (4, 16))
    vehicle, track, _, _ = few.belief_params
    rows = [[s.case_properties(0, j, vehicle, track)[2].values for j in range(4)] for s in (few, many)]
    np.testing.assert_array_equal(rows[0], rows[1])


@pytest.mark.parametrize("extra,message", [
    ({"properties": {"kpw": {"distribution": "uniform", "std": 0.7}}},
     "properties.kpw at uncertainty 0.1: uniform on the nominal value +- sqrt(3) std reaches"),
    ({"properties": {"cp": {"distribution": "lognormal", "std": 100.0, "relative": False}}, "track": {"cp": 0.0}},
     "properties.cp at uncertainty 0.1: a lognormal needs a nominal value > 0"),
    ({"properties": {"cp": {}}, "track": {"cp": 0.0}, "design": "lhs"},
     "properties.cp at uncertainty 0.1: the level's relative std (0.1) times the nominal value 0"),
    ({"properties": {"kpw": {"distribution": "truncated_normal", "std": 0.01, "low": 2.0}}},
     "properties.kpw at uncertainty 0.1: the bounds hold no probability"),
    ({"properties": ["kpw", "ks", "cs"], "correlation": [["kpw", "ks", 0.9], ["ks", "cs", 0.9], ["kpw", "cs", -0.9]]},
     "correlation: the entries' correlation matrix is not positive definite"),
    ({"properties": ["kpw", "ks"], "correlation": [["kpw", "ks", 0.2], ["ks", "kpw", 0.2]]},
     "gives the pair 'ks', 'kpw' a second time"),
    ({"properties": ["kpw", "ks"], "correlation": [["kpw", "kpw", 0.2]]}, "pairs 'kpw' with itself"),
])
def test_a_distribution_the_study_cannot_draw_is_refused_when_it_loads(extra, message):
    with pytest.raises(StudyError) as err:
        study_from_dict({"name": "t", "levels": {"0.0": 1, "0.1": 1}, **extra})
    assert message in str(err.value)
