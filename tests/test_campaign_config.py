"""Study configs: the packaged thesis study, and errors that name the key, the file and the line."""

from __future__ import annotations

import re

import pytest

from bayesval.campaign.config import StudyConfigError, key_lines, load_study, loads_study
from bayesval.errors import ParameterError

MINIMAL = """\
name = "mini"
seed = 7
samples = 40

[[test_cases]]
name = "TC1"

[[test_cases]]
name = "TC2"
overrides = { Ccy11 = 10.64 }

[uncertain.payload_fraction]
distribution = "uniform"

[metrics]
peak_yaw_rate_tractor = { epsilon = 0.06 }
"""


def _error(text: str, tmp_path, name: str = "study.toml") -> StudyConfigError:
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(StudyConfigError) as info:
        load_study(path)
    return info.value


def _line_of(text: str, needle: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if needle in line)


def test_packaged_study_is_the_thesis_setup():
    study = load_study()
    assert study.n_samples == 1000
    assert study.test_case_names == ("TC1", "TC2", "TC3")
    ccy = {k: p.Ccy11 for k, p in study.test_case_params().items()}
    assert ccy == {"TC1": 5.32, "TC2": 10.64, "TC3": 2.66}  # Table 5.2
    eps = [round(100 * e) for e in study.epsilon.values()]
    assert eps == [6, 6, 3, 6, 3, 3, 8, 6]  # Table 5.4, in its order
    base = study.abstract_params()
    assert (base.m1, base.m2, base.Izz1, base.Izz2, base.lc21) == (7318.2, 7030.0, 26264.0, 82661.0, 5.44)
    u = study.spec.uncertain["payload_fraction"].frozen()
    assert u.support() == (0.0, 1.0)  # U(0, 1), Fig. 5.2
    assert study.nominal_values() == {"payload_fraction": 0.0}  # zero-payload run of Figs. 5.3–5.5
    man = study.manoeuvre
    assert (man.amplitude, man.t0, man.t1, man.t2, man.t3, man.duration) == (0.07, 2.0, 4.5, 12.5, 15.0, 17.0)
    assert man.speed == pytest.approx(30 / 3.6)


def test_minimal_study_uses_defaults():
    study = loads_study(MINIMAL)
    assert study.spec.dt == 0.01 and study.spec.chunk_size > 0
    assert study.spec.reference.model == "builtin"
    assert study.test_case_params()["TC1"] == study.abstract_params()


def test_unknown_key_names_key_file_and_line(tmp_path):
    text = MINIMAL.replace('distribution = "uniform"', 'distribution = "uniform"\nshape = 3')
    err = _error(text, tmp_path)
    assert err.field == "uncertain.payload_fraction.shape"
    assert err.line == _line_of(text, "shape = 3")
    assert "study.toml" in str(err) and f"line {err.line}" in str(err) and "unknown key" in str(err)


def test_unknown_top_level_key(tmp_path):
    text = MINIMAL + "\n[execution]\nworkers = 2\n"
    err = _error(text, tmp_path)
    assert err.field == "execution" and err.line == _line_of(text, "[execution]")


def test_wrong_type_names_key_and_line(tmp_path):
    text = MINIMAL.replace("seed = 7", 'seed = "seven"')
    err = _error(text, tmp_path)
    assert err.field == "seed" and err.line == 2 and err.value == "seven"
    assert "integer" in err.reason


def test_negative_sample_count(tmp_path):
    text = MINIMAL.replace("samples = 40", "samples = -5")
    err = _error(text, tmp_path)
    assert err.field == "samples" and err.line == 3 and err.value == -5
    assert "greater than 0" in err.reason


def test_unknown_distribution(tmp_path):
    text = MINIMAL.replace('"uniform"', '"unifrom"')
    err = _error(text, tmp_path)
    assert err.field == "uncertain.payload_fraction.distribution"
    assert err.value == "unifrom" and err.line == _line_of(text, "unifrom")
    assert "scipy.stats" in err.reason


def test_bad_distribution_arguments(tmp_path):
    text = MINIMAL.replace('distribution = "uniform"', 'distribution = "beta"\nargs = [2.0]')
    err = _error(text, tmp_path)
    assert err.field == "uncertain.payload_fraction.args" and err.line == _line_of(text, "args = [2.0]")


def test_bad_override_in_array_of_tables_points_at_its_line(tmp_path):
    text = MINIMAL.replace("Ccy11 = 10.64", "Ccy11 = -1.0")
    err = _error(text, tmp_path)
    assert err.field == "test_cases[1].overrides.Ccy11" and err.value == -1.0
    assert err.line == _line_of(text, "Ccy11 = -1.0")
    unknown = _error(MINIMAL.replace("Ccy11 = 10.64", "Cyy11 = 10.64"), tmp_path)
    assert unknown.field == "test_cases[1].overrides.Cyy11" and "unknown parameter" in unknown.reason


def test_unknown_vehicle_parameter_and_metric(tmp_path):
    text = MINIMAL + "\n[vehicle]\nm3 = 1000.0\n"
    err = _error(text, tmp_path)
    assert err.field == "vehicle.m3" and err.line == _line_of(text, "m3 = ")
    text = MINIMAL.replace("peak_yaw_rate_tractor", "peak_yaw")
    pytest.importorskip("bayesval.metrics")
    err = _error(text, tmp_path)
    assert err.field == "metrics.peak_yaw" and "unknown metric" in err.reason


def test_missing_required_key_and_epsilon_range(tmp_path):
    err = _error(MINIMAL.replace("seed = 7\n", ""), tmp_path)
    assert err.field == "seed" and "missing" in err.reason
    err = _error(MINIMAL.replace("epsilon = 0.06", "epsilon = 6"), tmp_path)
    assert err.field == "metrics.peak_yaw_rate_tractor.epsilon" and err.line == _line_of(MINIMAL, "epsilon")


def test_duplicate_test_case_and_bad_manoeuvre(tmp_path):
    err = _error(MINIMAL.replace('name = "TC2"', 'name = "TC1"'), tmp_path)
    assert err.field == "test_cases[1].name" and err.line == 9
    text = MINIMAL + '\n[manoeuvre]\nname = "ninety-degree-turn"\namplitud = 0.07\n'
    err = _error(text, tmp_path)
    assert err.field == "manoeuvre.amplitud" and err.line == _line_of(text, "amplitud")
    text = MINIMAL + '\n[manoeuvre]\nname = "u-turn"\n'
    err = _error(text, tmp_path)
    assert err.field == "manoeuvre.name" and err.value == "u-turn"


def test_invalid_toml_reports_line(tmp_path):
    err = _error(MINIMAL.replace("seed = 7", "seed = = 7"), tmp_path)
    assert err.line == 2 and "TOML" in err.reason


def test_errors_are_parameter_errors_and_missing_file(tmp_path):
    assert issubclass(StudyConfigError, ParameterError)
    with pytest.raises(ParameterError, match="cannot read"):
        load_study(tmp_path / "nope.toml")


def test_key_lines_scanner():
    text = "a = 1\n[t]\nb.c = 2\n[[arr]]\nx = { y = 1, z = 2 }\n[[arr]]\nx = 3\n[arr.sub]\nq = 1\n"
    lines = key_lines(text)
    assert lines[("a",)] == 1 and lines[("t", "b", "c")] == 3
    assert lines[("arr", 0, "x", "z")] == 5 and lines[("arr", 1, "x")] == 7
    assert lines[("arr", 1, "sub", "q")] == 9


def test_with_samples_and_fingerprint():
    study = loads_study(MINIMAL)
    small = study.with_samples(10)
    assert small.n_samples == 10 and study.n_samples == 40
    assert small.fingerprint() == study.fingerprint()  # sample count is not part of it
    other = loads_study(MINIMAL.replace("seed = 7", "seed = 8"))
    assert other.fingerprint() != study.fingerprint()
    with pytest.raises(ParameterError, match=re.escape("samples")):
        study.with_samples(0)
