"""The calibrated demo (``bayesval demo``): its packaged study, the calibration before the campaign, and
what a calibration that does not converge does (it never becomes TC1)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from bayesval.calibration import CalibrationError
from bayesval.campaign import load_study, packaged_study, run_campaign
from bayesval.campaign.config import CALIBRATED_STUDY, Study
from bayesval.cli import app
from bayesval.study import calibrate_study, load_results
from bayesval.vehicles.params import CORNERING, LOAD_SENSITIVITY

DATA = Path(__file__).parent / "data"
TABLE_5_1 = {"Ccy11": 5.32, "Ccy12": 6.13, "Ccy21": 6.15, "Ccy22": 6.15, "Ccy23": 6.15}


def _study(**calibration) -> Study:
    """The packaged calibrated study with some ``[calibration]`` entries replaced."""
    study = packaged_study(CALIBRATED_STUDY)
    spec = study.spec
    cal = spec.calibration.model_copy(update=calibration)
    return Study(spec.model_copy(update={"calibration": cal}), source=study.source)


def test_the_packaged_study_relates_its_test_cases_to_the_vehicle_values_and_keeps_table_5_1():
    study = packaged_study(CALIBRATED_STUDY)
    # a stand-in for posterior means: the relations must hold for any calibrated values
    spec = study.spec.model_copy(update={"vehicle": {**study.spec.vehicle, "Ccy11": 4.2, "k11": -0.3}})
    params = Study(spec, source="test").test_case_params()
    assert list(params) == ["TC1", "TC2", "TC3", "thesis-table-5.1"]
    assert params["TC1"].Ccy11 == 4.2 and params["TC1"].k11 == -0.3
    assert params["TC2"].Ccy11 == pytest.approx(8.4) and params["TC3"].Ccy11 == pytest.approx(2.1)
    assert params["TC2"].k11 == params["TC3"].k11 == -0.3
    literal = params["thesis-table-5.1"].as_dict()
    assert {k: literal[k] for k in CORNERING} == TABLE_5_1
    assert all(literal[k] == 0.0 for k in LOAD_SENSITIVITY)
    assert params["thesis-table-5.1"] == load_study(None).test_case_params()["TC1"]   # the thesis's TC1
    assert study.spec.seed == load_study(None).spec.seed                              # its samples too


def test_the_packaged_study_never_calibrates_on_the_validated_turn():
    from bayesval.calibration import make_design

    design = make_design(packaged_study(CALIBRATED_STUDY))
    study = packaged_study(CALIBRATED_STUDY)
    assert all(m.manoeuvre != study.manoeuvre for m in design.manoeuvres)
    assert {m.manoeuvre.name for m in design.manoeuvres}.isdisjoint({"ninety-degree-turn"})


@pytest.mark.slow
def test_its_table_5_1_case_gives_the_thesis_studys_d_of_tc1(tmp_path):
    ds = run_campaign(packaged_study(CALIBRATED_STUDY), tmp_path / "c", workers=0, progress=False)
    pinned = np.load(DATA / "demo_d.npz")
    np.testing.assert_array_equal(ds["payload_fraction"].values, pinned["payload_fraction"])
    for key in (k for k in pinned.files if k.startswith("TC1/")):
        got = ds["d"].sel(test_case="thesis-table-5.1", metric=key.split("/")[1]).values
        # last bits of another machine's libm: 1e-9 relative, 1e-12 absolute where d is near 0
        np.testing.assert_allclose(got, pinned[key], rtol=1e-9, atol=1e-12, err_msg=key)


@pytest.mark.slow
def test_a_calibration_that_does_not_converge_is_never_the_model(tmp_path):
    # a limit no sampler meets: the result must be refused, its files kept, no calibrated.toml
    study = _study(max_rhat=1.0 + 1e-9, draws=320, burn=10)
    with pytest.raises(CalibrationError, match="did not converge"):
        calibrate_study(study, tmp_path)
    doc = json.loads((tmp_path / "calibration" / "calibration.json").read_text())
    assert doc["converged"] is False and doc["diagnostics"]["rhat_failures"]
    assert not (tmp_path / "calibration" / "calibrated.toml").exists()


@pytest.mark.slow
def test_the_demo_stops_with_one_error_line_when_its_calibration_does_not_converge(tmp_path, monkeypatch):
    import bayesval.campaign

    monkeypatch.setattr(bayesval.campaign, "packaged_study",
                        lambda name: _study(max_rhat=1.0 + 1e-9, draws=320, burn=10))
    res = CliRunner().invoke(app, ["demo", "--out", str(tmp_path / "d"), "--samples", "5", "--no-progress"])
    assert res.exit_code == 1
    assert res.stderr.startswith("error: ") and "did not converge" in res.stderr
    assert "Traceback" not in res.output
    assert not (tmp_path / "d" / "campaign").exists()        # nothing validated
    assert (tmp_path / "d" / "calibration" / "calibration.json").exists()


@pytest.mark.slow
def test_the_demo_validates_the_calibrated_model_and_records_its_calibration(tmp_path):
    out = tmp_path / "d"
    res = CliRunner().invoke(app, ["demo", "--out", str(out), "--samples", "8", "--no-progress"])
    assert res.exit_code == 0, res.output
    assert "calibration" in res.stdout.split("wall time:")[1].split("\n")[0]    # printed as a stage
    doc = load_results(out / "results.json")                                     # schema-valid
    cal = doc["calibration"]
    assert cal["converged"] is True and cal["diagnostics"]["rhat_max"] <= 1.01
    assert set(cal["parameters"]) == set(CORNERING + LOAD_SENSITIVITY)
    for p in cal["parameters"].values():
        assert p["hdi"][0] <= p["mean"] <= p["hdi"][1] and p["sd"] > 0 and p["identifiable"] is True
    # TC1 is the posterior means; the tridem's tied coefficients share one value
    vehicle = doc["study"]["abstract_params"]
    assert all(vehicle[k] == cal["parameters"][k]["mean"] for k in cal["parameters"])
    assert vehicle["Ccy21"] == vehicle["Ccy22"] == vehicle["Ccy23"]
    assert doc["test_cases"]["TC2"]["overrides"]["Ccy11"] == pytest.approx(2 * vehicle["Ccy11"])
    assert doc["test_cases"]["TC3"]["overrides"]["Ccy11"] == pytest.approx(0.5 * vehicle["Ccy11"])
    assert list(doc["test_cases"]) == ["TC1", "TC2", "TC3", "thesis-table-5.1"]
    calibrated = load_study(out / "calibration" / "calibrated.toml")     # ready for `bayesval run`
    assert calibrated.abstract_params().as_dict() == pytest.approx(vehicle)
    wall = doc["run"]["wall_seconds"]
    assert wall["calibration"] >= cal["seconds"] > 0
    assert wall["total"] >= wall["calibration"] + wall["campaign"] + wall["analysis"]
    report = (out / "report.html").read_text()
    assert "Calibration of the abstract model" in report and "Ccy21=Ccy22=Ccy23" in report
    assert "Fit against the reference on the calibration manoeuvres" in report
