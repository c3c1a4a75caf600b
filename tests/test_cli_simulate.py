"""`bayesval simulate`, `bayesval metrics` and `bayesval compare`, and the run CSV round trip."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from bayesval.cli import app
from bayesval.manoeuvres import NinetyDegreeTurn, StepSteer, TabulatedSteer
from bayesval.metrics import METRIC_KEYS, compute_metrics
from bayesval.vehicles.csvio import infer_plateau, read_run_csv, write_run_csv
from bayesval.vehicles.outputs import VARIABLES
from bayesval.vehicles.params import AbstractParams
from bayesval.vehicles.single_track import simulate_abstract

runner = CliRunner()
COLUMNS = ["t", "steer", "vx1", "yaw_rate1", "yaw_rate2", "ay1", "ay2", "articulation", "x_front_axle",
           "y_front_axle", "x_rear_axle", "y_rear_axle", "fz_11", "fz_12", "fz_21", "fz_22", "fz_23"]


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


def header(path):
    return next(line for line in path.read_text().splitlines() if not line.startswith("#")).split(",")


def test_abstract_simulate_then_metrics_json(tmp_path):
    out = tmp_path / "run.csv"
    res = invoke("simulate", "--model", "abstract", "--out", out)
    assert res.exit_code == 0, res.output
    assert header(out)[: len(COLUMNS)] == COLUMNS
    res = invoke("metrics", out, "--json", tmp_path / "m.json")
    assert res.exit_code == 0, res.output
    values = json.loads((tmp_path / "m.json").read_text())
    assert list(values)[:8] == list(METRIC_KEYS)
    direct = compute_metrics(simulate_abstract(AbstractParams(), NinetyDegreeTurn()), NinetyDegreeTurn())
    for key in METRIC_KEYS:
        assert values[key] == pytest.approx(float(direct[key][0]), rel=1e-6)


def test_manoeuvre_options_and_set_reach_the_model(tmp_path):
    out = tmp_path / "step.csv"
    res = invoke("simulate", "--model", "abstract", "--manoeuvre", "step-steer", "--steer-rad", "-0.02",
                 "--speed-kmh", "50", "--duration", "6", "--set", "Ccy11=10.64", "--out", out)
    assert res.exit_code == 0, res.output
    run, man = read_run_csv(out)
    assert isinstance(man, StepSteer) and man.amplitude == -0.02 and man.duration == 6.0
    np.testing.assert_allclose(run.vx1, 50 / 3.6)
    direct = simulate_abstract(AbstractParams(Ccy11=10.64), man)
    np.testing.assert_allclose(run.yaw_rate1, direct.yaw_rate1, rtol=1e-8, atol=1e-12)


def test_payload_adds_semitrailer_mass_without_inputs(tmp_path):
    light, heavy = tmp_path / "p0.csv", tmp_path / "p1.csv"
    assert invoke("simulate", "--model", "abstract", "--out", light).exit_code == 0
    assert invoke("simulate", "--model", "abstract", "--payload", "1", "--out", heavy).exit_code == 0
    r0, _ = read_run_csv(light)
    r1, _ = read_run_csv(heavy)
    w0 = sum(float(r0[f"fz_{a}"][0, 0]) for a in ("11", "12", "21", "22", "23"))
    w1 = sum(float(r1[f"fz_{a}"][0, 0]) for a in ("11", "12", "21", "22", "23"))
    assert w1 - w0 == pytest.approx(24000 * 9.81, rel=1e-8)


@pytest.mark.parametrize("args, needle", [
    (["--payload", "1.5"], "payload"),
    (["--payload", "-0.1"], "payload"),
    (["--set", "Cyy11=3"], "Cyy11"),
    (["--set", "m1=-5"], "m1"),
    (["--set", "m1"], "NAME=VALUE"),
    (["--steer-rad", "nan"], "steer"),
    (["--manoeuvre", "slalom"], "manoeuvre"),
])
def test_bad_input_fails_before_integration_with_a_clear_message(tmp_path, args, needle):
    out = tmp_path / "x.csv"
    res = invoke("simulate", "--model", "abstract", *args, "--out", out)
    assert res.exit_code == 2
    assert needle in res.output
    assert not out.exists()


def test_unknown_model_and_missing_file_are_reported(tmp_path):
    res = invoke("simulate", "--model", "bicycle", "--out", tmp_path / "x.csv")
    assert res.exit_code == 2 and "--model" in res.output
    res = invoke("metrics", tmp_path / "missing.csv")
    assert res.exit_code == 2 and "missing.csv" in res.output


def test_csv_round_trip_keeps_values_manoeuvre_and_failures(tmp_path):
    man = NinetyDegreeTurn(amplitude=0.05)
    run = simulate_abstract(AbstractParams(), man, per_sample={"m2": np.array([7030.0, 20000.0])})
    run["failed"].values[1] = True
    run["failure_reason"].values[1] = "state became non-finite at t = 3 s"
    write_run_csv(run, tmp_path / "r.csv", man)
    back, man_back = read_run_csv(tmp_path / "r.csv")
    assert man_back == man
    assert back.failed.values.tolist() == [False, True]
    assert back.failure_reason.values[1] == "state became non-finite at t = 3 s"
    for v in VARIABLES:
        np.testing.assert_allclose(back[v], run[v], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(back.m_add2, run.m_add2)


def test_csv_without_metadata_infers_the_plateau(tmp_path):
    man = NinetyDegreeTurn()
    run = simulate_abstract(AbstractParams(), man)
    write_run_csv(run, tmp_path / "r.csv")  # no manoeuvre line
    back, tab = read_run_csv(tmp_path / "r.csv")
    assert isinstance(tab, TabulatedSteer) and tab.plateau == pytest.approx((4.5, 12.5))
    a, b = compute_metrics(back, tab), compute_metrics(run, man)
    for key in METRIC_KEYS:
        assert float(a[key][0]) == pytest.approx(float(b[key][0]), rel=1e-6)
    assert infer_plateau(np.arange(3.0), np.zeros(3)) is None


def test_bad_csv_names_the_column(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("t,steer\n0,0\n1,0\n")
    res = invoke("metrics", path)
    assert res.exit_code == 2 and "vx1" in res.output and "bad.csv" in res.output


def test_reference_drives_the_abstract_model_through_csv(tmp_path):
    pytest.importorskip("bayesval.vehicles.reference")
    ref, abs_ = tmp_path / "ref.csv", tmp_path / "abs.csv"
    res = invoke("simulate", "--model", "reference", "--payload", "0.5", "--out", ref)
    assert res.exit_code == 0, res.output
    assert "m_add1" in header(ref) and "m_add2" in header(ref)
    res = invoke("simulate", "--model", "abstract", "--inputs-from", ref, "--out", abs_)
    assert res.exit_code == 0, res.output
    r_ref, _ = read_run_csv(ref)
    r_abs, _ = read_run_csv(abs_)
    np.testing.assert_allclose(r_abs.vx1, r_ref.vx1)
    np.testing.assert_allclose(r_abs.fz_21, r_ref.fz_21)
    np.testing.assert_allclose(r_abs.m_add2, r_ref.m_add2)
    assert float(r_ref.m_add2[0]) > 0
    res = invoke("simulate", "--model", "abstract", "--inputs-from", ref, "--payload", "0.2", "--out", abs_)
    assert res.exit_code == 2 and "--payload" in res.output


@pytest.mark.slow
def test_compare_prints_both_models(tmp_path):
    pytest.importorskip("bayesval.vehicles.reference")
    res = invoke("compare", "--set", "Ccy11=10.64")
    assert res.exit_code == 0, res.output
    assert "peak_low_speed_offtracking" in res.output and "Ccy11=10.64" in res.output
