"""Calibration against references whose true parameters are known (the single-track model itself under
other parameters, with and without measurement errors of known size), identifiability, the files
`bayesval calibrate` writes, and its errors for bad input."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from bayesval.calibration import CalibrationError, calibrate
from bayesval.calibration.design import make_design
from bayesval.campaign import load_study, loads_study
from bayesval.campaign.config import StudyConfigError
from bayesval.campaign.plugins import load_reference_class
from bayesval.cli import app
from bayesval.errors import ParameterError

HERE = Path(__file__).resolve().parent
REFS = HERE / "data" / "calibration_references.py"
TIED = ["Ccy11", "Ccy12", "Ccy21=Ccy22=Ccy23", "k11", "k12", "k21=k22=k23"]
NOISE_SD = sys.modules[load_reference_class(f"{REFS}:NoisyReference").__module__].NOISE_SD


def study_text(model: str = "NoisyReference", ref_params: str = "", calibration: str = "",
               manoeuvre: str = "") -> str:
    return f"""
name = "calibration-test"
seed = 7
samples = 10
{manoeuvre}
[reference]
model = "{REFS.as_posix()}:{model}"
[reference.params]
{ref_params}
[[test_cases]]
name = "TC1"
[[test_cases]]
name = "TC2"
factors = {{ Ccy11 = 2.0 }}
[uncertain.payload_fraction]
distribution = "uniform"
[metrics]
peak_yaw_rate_tractor = {{ epsilon = 0.06 }}
[calibration]
{calibration}
"""


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "study.toml"
    path.write_text(text)
    return path


# ------------------------------------------------------------------------------ recovery of known truth
@pytest.mark.slow
def test_known_parameters_are_recovered_within_2_percent_and_inside_the_95_percent_intervals(tmp_path):
    """Measurement errors of known sd on every channel; the tridem tied (what the manoeuvres identify)."""
    truth = {"Ccy11": 4.7, "Ccy12": 6.5, "Ccy21=Ccy22=Ccy23": 6.15, "k11": 0.0, "k12": -0.1,
             "k21=k22=k23": 0.0}
    refs = "Ccy11 = 4.7\nCcy12 = 6.5\nk12 = -0.1\nseed = 3"
    study = load_study(write(tmp_path, study_text(ref_params=refs)))
    result = calibrate(study, params=TIED)
    assert result.converged, result.rhat_failures()
    identified = [label for label in truth if result.parameters[label].identifiable]
    assert {"Ccy11", "Ccy12", "k12"} <= set(identified), {k: v.reasons for k, v in result.parameters.items()}
    for label, value in truth.items():
        s = result.parameters[label]
        assert s.hdi[0] <= value <= s.hdi[1], (label, s.hdi, value)
        if label not in identified:
            continue
        if label.startswith("Ccy"):
            assert abs(s.mean / value - 1) <= 0.02, (label, s.mean)
        else:  # a k: the coefficient factor 1 + k (r - 1) at its axle's largest load change within 2 %
            axle = ["11", "12", "21", "22", "23"].index(s.members[0][1:])
            spread = max(float(abs(e.load_ratio[:, axle] - 1).max()) for e in result.data.experiments)
            assert abs(s.mean - value) * spread <= 0.02, (label, s.mean, spread)
    # the error scales are those of the measurement errors added to the reference's series
    for channel, sd in NOISE_SD.items():
        n = result.noise[channel]
        assert n.hdi[0] <= sd <= n.hdi[1], (channel, n.hdi, sd)
    # the calibrated study: posterior means in [vehicle], test cases kept, factors on the calibrated value
    cal = result.calibrated_study()
    tcs = cal.test_case_params()
    assert tcs["TC1"].Ccy12 == pytest.approx(result.parameters["Ccy12"].mean)
    assert tcs["TC2"].Ccy11 == pytest.approx(2 * result.parameters["Ccy11"].mean)
    assert tcs["TC1"].k22 == tcs["TC1"].k23 == pytest.approx(result.parameters["k21=k22=k23"].mean)


@pytest.mark.slow
def test_the_three_tridem_coefficients_separately_are_reported_not_identifiable(tmp_path):
    """Exact data of the single-track model itself: the tractor's coefficients come out exactly, the
    tridem's split between its axles is collinear (the issue's example)."""
    study = load_study(write(tmp_path, study_text("SingleTrackReference", "Ccy11 = 4.7\nCcy12 = 6.5")))
    result = calibrate(study, draws=2000)  # the default: five Ccy and five k
    assert set(result.design.labels) == {"Ccy11", "Ccy12", "Ccy21", "Ccy22", "Ccy23",
                                         "k11", "k12", "k21", "k22", "k23"}
    for label, value in (("Ccy11", 4.7), ("Ccy12", 6.5)):
        s = result.parameters[label]
        assert s.identifiable and abs(s.mean / value - 1) < 1e-3 and s.hdi[0] <= value <= s.hdi[1]
    assert {"Ccy22", "Ccy23"} <= set(result.not_identifiable)
    groups = [set(g) for g, _ in result.collinear]
    assert any(g <= {"Ccy21", "Ccy22", "Ccy23"} for g in groups), result.collinear
    assert any("not identifiable" in w and "Ccy23" in w for w in result.warnings)
    d = result.to_dict()
    assert d["parameters"]["Ccy23"]["identifiable"] is False
    assert set(d["parameters"]["Ccy11"]) >= {"mean", "sd", "hdi", "identifiable"}
    assert "diagnostics" in d and d["seconds"] > 0


# -------------------------------------------------------------------------------------------- CLI
@pytest.mark.slow
def test_cli_writes_the_calibration_and_a_calibrated_study_ready_to_run(tmp_path):
    path = write(tmp_path, study_text("SingleTrackReference", "Ccy11 = 4.7"))
    out = tmp_path / "cal"
    res = CliRunner().invoke(app, ["calibrate", str(path), "--out", str(out), "--params", "Ccy11",
                                   "--samples", "1600", "--no-progress"])
    assert res.exit_code == 0, res.output
    names = {p.name for p in out.iterdir()}
    assert {"calibration.json", "calibrated.toml", "calibration.html", "trace.png", "pairs.png",
            "fit-step-steer.png", "fit-ramp-steer.png"} <= names
    d = json.loads((out / "calibration.json").read_text())
    p = d["parameters"]["Ccy11"]
    assert p["hdi"][0] <= 4.7 <= p["hdi"][1] and p["identifiable"] is True and d["converged"] is True
    assert [m["label"] for m in d["data"]["manoeuvres"]] == ["step-steer", "ramp-steer"]
    assert d["data"]["points"]["payload_fraction"] == [0.0, 0.5, 1.0]
    cal = load_study(out / "calibrated.toml")  # the relative reference path still resolves
    assert cal.abstract_params().Ccy11 == pytest.approx(p["mean"])
    assert cal.test_case_names == ("TC1", "TC2")
    assert cal.test_case_params()["TC2"].Ccy11 == pytest.approx(2 * p["mean"])
    assert "Ccy11" in (out / "calibration.html").read_text()


def test_a_calibration_that_does_not_converge_writes_no_calibrated_study(tmp_path):
    path = write(tmp_path, study_text("SingleTrackReference", calibration="max_rhat = 1.0000001\nburn = 4"))
    out = tmp_path / "cal"
    (out).mkdir()
    (out / "calibrated.toml").write_text("# from an earlier run\n")
    res = CliRunner().invoke(app, ["calibrate", str(path), "--out", str(out), "--params", "Ccy11",
                                   "--samples", "160", "--no-progress"])
    assert res.exit_code == 1, res.output
    assert "R-hat" in res.output and "not converged" in res.output
    assert not (out / "calibrated.toml").exists()
    assert json.loads((out / "calibration.json").read_text())["converged"] is False


def test_a_non_converged_result_refuses_to_give_a_calibrated_study(tmp_path):
    text = study_text("SingleTrackReference", calibration="max_rhat = 1.0000001")
    study = load_study(write(tmp_path, text))
    result = calibrate(study, params=["Ccy11"], draws=160)
    assert not result.converged
    with pytest.raises(CalibrationError, match="did not converge"):
        result.calibrated_study()
    assert result.calibrated_study(allow_unconverged=True).abstract_params().Ccy11 == pytest.approx(
        result.parameters["Ccy11"].mean)


# ------------------------------------------------------------------------------------------ bad input
def _error(text: str, **kwargs) -> ParameterError:
    study = loads_study(text, source="s.toml", base_dir=HERE)
    with pytest.raises(ParameterError) as err:
        make_design(study, **kwargs)
    return err.value


def test_a_parameter_the_abstract_model_does_not_have_is_named():
    e = _error(study_text(), params=["Ccy11", "Cyy12"])
    assert (e.field, e.value, e.source) == ("--params", "Cyy12", "command line")
    e = _error(study_text(calibration='params = ["Ccy11", "k99"]'))
    assert e.field == "calibration.params[1]" and e.value == "k99" and "line" in e.source
    e = _error(study_text(), params=["Ccy21=k21"])
    assert "cannot mix" in e.reason
    e = _error(study_text(), params=["payload_fraction"])
    assert "not a parameter" in e.reason


@pytest.mark.parametrize(("prior", "field", "needle"), [
    ('Ccy11 = { distribution = "lognorm", args = [1.0], scale = -2.0 }', "calibration.priors.Ccy11.scale",
     "greater than 0"),
    ('Ccy11 = { distribution = "lognorm", args = [1.0], scale = 0.0 }', "calibration.priors.Ccy11.scale",
     "greater than 0"),
    ('Ccy11 = { distribution = "lognorm", args = [-1.0], scale = 5.0 }', "calibration.priors.Ccy11",
     "invalid"),
    ('Ccy11 = { distribution = "uniform", loc = 10.0, scale = 1.0 }', "calibration.priors.Ccy11",
     "zero density"),
    ('Cyy11 = { distribution = "norm" }', "calibration.priors.Cyy11", "not a calibrated parameter"),
])
def test_a_bad_prior_is_named_with_its_field_value_and_line(prior, field, needle):
    text = study_text(calibration=f"[calibration.priors]\n{prior}")
    with pytest.raises(ParameterError) as err:
        make_design(loads_study(text, source="s.toml", base_dir=HERE))
    assert err.value.field == field and needle in err.value.reason and "line" in str(err.value)


def test_calibration_manoeuvres_are_checked_before_anything_runs():
    e = _error(study_text(), manoeuvres=["slalom"])
    assert (e.field, e.value) == ("--manoeuvres", "slalom") and "step-steer" in e.reason
    validation = ('[manoeuvre]\nname = "step-steer"\namplitude = 0.05\nt_step = 1.0\nrise = 0.2\n'
                  'duration = 6.0')
    e = _error(study_text(manoeuvre=validation, calibration='manoeuvres = [{ name = "step-steer", '
                          'amplitude = 0.05, t_step = 1.0, rise = 0.2, duration = 6.0 }]'))
    assert e.field == "calibration.manoeuvres[0]" and "validation manoeuvre" in e.reason
    e = _error(study_text(calibration='manoeuvres = [{ name = "step-steer", duration = 6.005 }]'))
    assert e.field == "calibration.manoeuvres[0]" and "divide" in e.reason
    e = _error(study_text(calibration='manoeuvres = [{ name = "step-steer", amplitud = 0.1 }]'))
    assert e.field == "calibration.manoeuvres[0].amplitud"
    e = _error(study_text(calibration='channels = ["yaw_rate1", "roll1"]'))
    assert (e.field, e.value) == ("calibration.channels[1]", "roll1")


def test_a_manoeuvre_the_reference_cannot_run_is_an_error_naming_it(tmp_path):
    text = study_text("LimitedReference", "max_steer = 0.06",
                      calibration='manoeuvres = [{ name = "step-steer", amplitude = 0.05, duration = 4.0 }, '
                                  '{ label = "big-step", name = "step-steer", amplitude = 0.2, '
                                  'duration = 4.0 }]')
    with pytest.raises(ParameterError) as err:
        calibrate(load_study(write(tmp_path, text)), params=["Ccy11"], draws=16)
    e = err.value
    assert e.field == "calibration.manoeuvres[1]" and e.value == "big-step"
    assert "cannot run it" in e.reason and "outside its validity" in e.reason


def test_the_calibration_table_is_checked_when_the_study_loads():
    with pytest.raises(StudyConfigError) as err:
        loads_study(study_text(calibration="levels = [0.0, 1.5]"), source="s.toml")
    assert err.value.field == "calibration.levels" and "[0, 1]" in err.value.reason
    with pytest.raises(StudyConfigError) as err:
        loads_study(study_text(calibration="interval = 0"), source="s.toml")
    assert err.value.field == "calibration.interval"
    # the calibration table does not change the campaign's numbers, so not the fingerprint either
    a = loads_study(study_text(), base_dir=HERE).fingerprint()
    b = loads_study(study_text(calibration="interval = 0.2"), base_dir=HERE).fingerprint()
    assert a == b
