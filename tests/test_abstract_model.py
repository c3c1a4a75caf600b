"""Your own abstract model (``[abstract] model``): a user class driven by the reference's DriveInputs
gives the numbers of the built-in model it wraps, moves d as its change of the model says, runs
through ``bayesval run`` with test-case overrides, and every bad input is a one-line error naming
the study key and value."""

from __future__ import annotations

import re
import shutil
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from bayesval.campaign.config import load_study, loads_study
from bayesval.campaign.runner import run_chunk
from bayesval.errors import ParameterError, SimulationError

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
DATA = ROOT / "tests" / "data"
N = 8


def thesis_text() -> str:
    return resources.files("bayesval").joinpath("studies", "thesis_90deg_turn.toml").read_text()


def user_study(model: str, *, params: str = "", test_cases: str = '[[test_cases]]\nname = "TC1"\n',
               extra: str = "", base_dir: Path = DATA):
    """The packaged thesis study with ``[abstract] model = model`` and ``test_cases`` (its [vehicle]
    left as it is)."""
    text = thesis_text()
    if test_cases:
        head, _, rest = text.partition("[[test_cases]]")
        rest = rest[rest.index("[uncertain."):]
        text = head + test_cases + "\n" + rest
    text += f'\n[abstract]\nmodel = "{model}"\n' + (f"[abstract.params]\n{params}\n" if params else "")
    text += extra
    return loads_study(text, source="study.toml", base_dir=base_dir)


def d_of(study, n: int = N) -> np.ndarray:
    return run_chunk(study, 0, n).results["d"].values  # (sample, test_case, metric)


def _same(a: np.ndarray, b: np.ndarray) -> None:
    """The same d: bitwise in practice; 1e-12 relative (1e-14 absolute where d is near 0) allows a
    compiled kernel's last-bit difference between its first and later runs (seen once, 1e-15), far
    below any modelling difference."""
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)


@pytest.fixture(scope="module")
def builtin_d() -> np.ndarray:
    return d_of(load_study(None))


def test_the_example_wrapping_the_builtin_model_gives_its_d_exactly(builtin_d):
    # TC1: front_gain 1; TC2: factor 2 on its default 1 -> Ccy11 10.64; TC3: override 0.5 -> 2.66,
    # the thesis's TC1-TC3 of the built-in model
    study = load_study(EXAMPLES / "custom_abstract_study.toml")
    assert study.test_case_changes() == {"TC1": {}, "TC2": {"front_gain": 2.0}, "TC3": {"front_gain": 0.5}}
    _same(d_of(study), builtin_d)


def test_the_builtin_kind_given_explicitly_is_todays_model(builtin_d):
    study = loads_study(thesis_text() + '\n[abstract]\nmodel = "builtin"\n')
    _same(d_of(study), builtin_d)


def test_a_deliberately_different_model_moves_d_as_its_change_says(builtin_d):
    # Ccy11 doubled inside the class: every test case is the built-in model's TC2 (Ccy11 = 10.64)
    study = user_study("abstract_models.py:DoubledFront", test_cases='[[test_cases]]\nname = "A"\n')
    d = d_of(study)
    _same(d[:, 0, :], builtin_d[:, 1, :])
    assert not np.allclose(d[:, 0, :], builtin_d[:, 0, :])


def test_factors_scale_abstract_params_and_overrides_replace_them():
    study = load_study(EXAMPLES / "custom_abstract_study.toml")
    from bayesval.campaign.abstract import make_abstract_models, test_case_arguments

    args = test_case_arguments(study)
    assert args["TC2"]["front_gain"] == 2.0 and args["TC3"]["front_gain"] == 0.5
    assert args["TC1"]["Ccy11"] == 5.32  # [abstract.params] passed to every test case
    models = make_abstract_models(study)
    assert [m.front_gain for m in models.values()] == [1.0, 2.0, 0.5]
    text = (EXAMPLES / "custom_abstract_study.toml").read_text().replace(
        'factors = { front_gain = 2.0 }', 'factors = { Ccy12 = 2.0 }')
    scaled = loads_study(text, base_dir=EXAMPLES)
    assert test_case_arguments(scaled)["TC2"]["Ccy12"] == pytest.approx(2 * 6.13)


def test_the_fingerprint_covers_the_user_class_source(tmp_path):
    shutil.copy(EXAMPLES / "custom_abstract.py", tmp_path / "custom_abstract.py")
    shutil.copy(EXAMPLES / "custom_abstract_study.toml", tmp_path / "study.toml")
    before = load_study(tmp_path / "study.toml").fingerprint()
    assert load_study(tmp_path / "study.toml").fingerprint() == before
    with open(tmp_path / "custom_abstract.py", "a") as f:
        f.write("\n# an edit\n")
    assert load_study(tmp_path / "study.toml").fingerprint() != before


def one_line_error(make, field: str, value, pattern: str) -> ParameterError:
    with pytest.raises(ParameterError) as info:
        make()
    exc = info.value
    assert exc.field == field and exc.value == value, str(exc)
    assert re.search(pattern, exc.reason), exc.reason
    assert "\n" not in str(exc) and "study.toml" in str(exc)
    return exc


@pytest.mark.parametrize(("model", "pattern"), [
    ("abstract_models.py:Nope", r"has no class Nope"),
    ("no_such_file.py:Model", r"does not exist"),
    ("no_such_package.models:Model", r"cannot import no_such_package\.models"),
    ("abstract_models.py:NoSimulate", r"does not satisfy the AbstractModel protocol"),
    ("abstract_models.py:ReferenceShaped", r"simulate must take \(samples, manoeuvre, dt, inputs\)"),
])
def test_a_class_that_does_not_load_or_fit_the_protocol(model, pattern):
    one_line_error(lambda: user_study(model), "abstract.model", model, pattern)


def test_the_model_must_be_builtin_or_module_class():
    one_line_error(lambda: user_study("mymodel"), "abstract.model", "mymodel", r"'module:Class'")


def test_an_override_the_class_does_not_take():
    tcs = '[[test_cases]]\nname = "A"\noverrides = { bogus = 1.0 }\n'
    one_line_error(lambda: user_study("abstract_models.py:Tagged", params='label = "x"', test_cases=tcs),
                   "test_cases[0].overrides.bogus", 1.0, r"not a keyword argument of Tagged; it takes "
                   r"\['gain', 'label'\]")


def test_an_abstract_param_the_class_does_not_take():
    one_line_error(lambda: user_study("abstract_models.py:Tagged", params='label = "x"\nwidth = 2.5'),
                   "abstract.params.width", 2.5, r"not a keyword argument of Tagged")


def test_a_factor_without_a_number_to_scale():
    tcs = '[[test_cases]]\nname = "A"\nfactors = { label = 2.0 }\n'
    one_line_error(lambda: user_study("abstract_models.py:Tagged", test_cases=tcs),
                   "test_cases[0].factors.label", 2.0,
                   r"no number to multiply: give label in \[abstract.params\]")


def test_a_value_the_class_refuses_is_named_at_its_key():
    example = (EXAMPLES / "custom_abstract_study.toml").read_text()
    text = example.replace("front_gain = 0.5", "front_gain = -1.0")
    exc = one_line_error(lambda: loads_study(text, source="study.toml", base_dir=EXAMPLES),
                         "test_cases[2].overrides.front_gain", -1.0,
                         r"refuses it: must be a finite number > 0")
    line = next(i for i, row in enumerate(text.splitlines(), 1) if "front_gain = -1.0" in row)
    assert f"line {line}" in str(exc)
    text = (EXAMPLES / "custom_abstract_study.toml").read_text().replace(
        "name = \"TC3\"", "name = \"TC3\"\nfactors = { Ccx = 2.0 }")
    one_line_error(lambda: loads_study(text, source="study.toml", base_dir=EXAMPLES),
                   "test_cases[2].factors.Ccx", 2.0, r"a factor multiplies")


def test_an_unknown_vehicle_parameter_of_a_kwargs_class():
    text = (EXAMPLES / "custom_abstract_study.toml").read_text().replace("front_gain = 0.5", "Ccy99 = 1.0")
    one_line_error(lambda: loads_study(text, source="study.toml", base_dir=EXAMPLES),
                   "test_cases[2].overrides.Ccy99", 1.0, r"refuses it: unknown")


def test_a_class_that_fails_when_built():
    one_line_error(lambda: user_study("abstract_models.py:Broken"), "test_cases[0]", {},
                   r"does not accept the arguments of test case TC1: RuntimeError: licence server")


def test_abstract_params_of_the_builtin_model():
    one_line_error(lambda: user_study("builtin", params="Ccy11 = 5.0"), "abstract.params.Ccy11", 5.0,
                   r"only for a user abstract model; .* \[vehicle\]")


def test_an_uncertain_parameter_neither_model_takes():
    text = thesis_text().replace("[uncertain.payload_fraction]", "[uncertain.front_gain]\ndistribution = "
                                 '"uniform"\n[uncertain.payload_fraction]')
    text += '\n[abstract]\nmodel = "custom_abstract.py:SingleTrackWithGain"\n'
    study = loads_study(text, source="study.toml", base_dir=EXAMPLES)
    one_line_error(lambda: run_chunk(study, 0, 2), "uncertain.front_gain", "front_gain",
                   r"abstract model \(uncertain: \[\]\)")


def test_a_run_without_flags_is_a_simulation_error():
    study = user_study("abstract_models.py:NoFlags")
    with pytest.raises(SimulationError, match=r"abstract_models.py:NoFlags \(TC1\) returned no failed or "
                                              r"failure_reason"):
        run_chunk(study, 0, 2)


def test_calibrate_refuses_a_user_abstract_model():
    from bayesval.calibration import make_design

    study = load_study(EXAMPLES / "custom_abstract_study.toml")
    with pytest.raises(ParameterError) as info:
        make_design(study)
    assert info.value.field == "abstract.model"
    assert "calibrate estimates the built-in single-track model's parameters" in info.value.reason


@pytest.mark.slow
def test_bayesval_run_on_a_user_abstract_model_end_to_end(tmp_path):
    from typer.testing import CliRunner

    from bayesval.campaign.storage import load_campaign
    from bayesval.cli import app
    from bayesval.study import load_results

    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["run", str(EXAMPLES / "custom_abstract_study.toml"), "--out", str(out),
                                   "--samples", "30", "--workers", "0", "--draws", "200", "--tune", "200",
                                   "--no-progress"])
    assert res.exit_code == 0, res.output + repr(res.exception)
    assert "Final decision" in res.output and (out / "report.html").is_file()
    doc = load_results(out / "results.json")
    overrides = {name: tc["overrides"] for name, tc in doc["test_cases"].items()}
    assert overrides == {"TC1": {}, "TC2": {"front_gain": 2.0}, "TC3": {"front_gain": 0.5}}
    assert doc["study"]["abstract_params"]["Ccy11"] == 5.32  # the class's [abstract.params]
    # the campaign's d: the wrapped built-in model's, sample by sample
    d = load_campaign(out / "campaign")["d"].transpose("sample", "test_case", "metric").values
    _same(d, d_of(load_study(None), 30))
