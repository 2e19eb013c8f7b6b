"""Study files: the shipped ones load; each kind of bad file is refused, naming the field."""
from pathlib import Path
from typing import get_args

import pytest

from railmc.cli import main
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
