"""`bayesval test`: decision table on the terminal and the JSON sections."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from bayesval.cli import app


def _csv(tmp_path, values, name="d"):
    p = tmp_path / "d.csv"
    p.write_text(f"{name},other\n" + "".join(f"{v},1\n" for v in values))
    return p


def test_cli_writes_the_json_sections(tmp_path):
    y = np.random.default_rng(0).beta(3.0, 90.0, 300)
    out = tmp_path / "r.json"
    res = CliRunner().invoke(app, ["test", str(_csv(tmp_path, y)), "--column", "d", "--family", "beta",
                                   "--eps", "0.06", "--json", str(out), "--seed", "1"])
    assert res.exit_code == 0, res.output
    assert "parameter estimation" in res.output and "valid" in res.output
    doc = json.loads(out.read_text())
    pe, mc, ppc = doc["parameter_estimation"], doc["model_comparison"], doc["ppc"]
    assert {"hdi", "hdi_prob", "p_h0", "decision", "diagnostics"} <= set(pe)
    assert {"log10_bf01", "log10_bf01_error", "bf01", "confidence", "category", "decision",
            "method"} <= set(mc)
    assert {"p_values", "biased"} <= set(ppc)
    assert pe["decision"] == "valid" and mc["decision"] == "valid" and mc["method"] == "default"
    assert mc["log10_bf01"] > 10


def test_cli_names_file_column_and_row_on_bad_data(tmp_path):
    p = tmp_path / "bad.csv"
    p.write_text("d\n0.01\nnan\n0.02\n")
    res = CliRunner().invoke(app, ["test", str(p), "--column", "d", "--family", "beta", "--eps", "0.06"])
    assert res.exit_code == 2
    assert "row 2" in res.output and "bad.csv" in res.output


def test_cli_rejects_unknown_method(tmp_path):
    p = _csv(tmp_path, [0.01, 0.02, 0.03])
    res = CliRunner().invoke(app, ["test", str(p), "--family", "beta", "--eps", "0.06", "--method", "bridge"])
    assert res.exit_code == 2 and "--method" in res.output


def _run(tmp_path, values, *args):
    res = CliRunner().invoke(app, ["test", str(_csv(tmp_path, values)), *args])
    return res


def test_three_points_are_an_error_not_extreme_evidence(tmp_path):
    res = _run(tmp_path, [0.01, 0.02, 0.03], "--family", "beta", "--eps", "0.06")
    assert res.exit_code == 2 and "at least 10 samples" in res.output and "evidence for H0" not in res.output


@pytest.mark.parametrize("eps", [0.001, 0.06, 0.5])
def test_a_perfect_model_passes_for_every_eps(tmp_path, eps):
    out = tmp_path / "r.json"
    res = _run(tmp_path, [0.0] * 50, "--family", "none", "--functional", "coverage", "--eps", str(eps),
               "--json", str(out))
    assert res.exit_code == 0, res.output
    f = json.loads(out.read_text())["functional"]
    assert f["decision_pe"] == f["decision_mc"] == "valid" and f["p_h0"] == 1.0
    assert f["log10_bf01"] is None and "constant" in f["log10_bf01_reason"]


OUTSIDE = [([-0.01] + [0.02] * 30, "beta"), ([0.5, 1.2] + [0.02] * 30, "beta"),
           ([-0.5] + [0.02] * 30, "gamma")]


@pytest.mark.parametrize("values, family", OUTSIDE)
def test_data_outside_the_support_is_one_clear_line_before_any_sampler(tmp_path, values, family):
    res = _run(tmp_path, values, "--family", family, "--eps", "0.06")
    assert res.exit_code == 2 and "outside the support" in res.output
    assert "Traceback" not in res.output and "panick" not in res.output


def test_family_auto_lists_each_family_with_its_evidence_and_weight(tmp_path):
    y = np.random.default_rng(3).beta(3.0, 90.0, 200)
    out = tmp_path / "r.json"
    res = _run(tmp_path, y, "--family", "auto", "--functional", "quantile:0.95", "--eps", "0.06",
               "--seed", "2", "--json", str(out))
    assert res.exit_code == 0, res.output
    doc = json.loads(out.read_text())
    f = doc["functional"]
    assert {"name", "family", "posterior_mean", "hdi", "p_h0", "log10_bf01", "log10_bf01_reason",
            "decision_pe", "decision_mc"} <= set(f)
    assert f["family"] == "auto" and f["name"] == "quantile:0.95"
    weights = [w["weight"] for w in f["families"]]
    assert len(weights) >= 2 and abs(sum(weights) - 1) < 1e-9
    assert {"family", "log_evidence", "weight", "p_h0"} <= set(f["families"][0])
    assert doc["parameter_estimation"]["decision"] in ("valid", "invalid", "inconclusive")  # today's keys


def test_location_cannot_be_family_free(tmp_path):
    res = _run(tmp_path, np.linspace(0.01, 0.02, 20), "--family", "none", "--eps", "0.06")
    assert res.exit_code == 2 and "θ_l" in res.output


def test_columns_are_tested_jointly_on_the_same_rows(tmp_path):
    rng = np.random.default_rng(4)
    a = rng.uniform(0.0, 0.05, 200)
    b = a + rng.uniform(0.0, 0.01, 200)                       # b > a on every row: H0 of b implies a's
    p = tmp_path / "ab.csv"
    p.write_text("a,b\n" + "".join(f"{x},{y}\n" for x, y in zip(a, b, strict=True)))
    out = tmp_path / "j.json"
    args = ["--columns", "a,b", "--eps", "0.045,0.045", "--family", "none", "--functional", "coverage:0.85"]
    res = CliRunner().invoke(app, ["test", str(p), *args, "--json", str(out), "--seed", "2"])
    assert res.exit_code == 0, res.output
    doc = json.loads(out.read_text())
    j = doc["joint"]
    assert set(doc["columns"]) == {"a", "b"} and doc["eps"] == [0.045, 0.045]
    assert {"p_h0", "kappa", "decision", "marginal_p_h0"} <= set(j)
    # comonotone columns: P(all) is the smaller marginal exactly
    assert j["p_h0"] == min(j["marginal_p_h0"].values()) == j["marginal_p_h0"]["b"]
    # each column's own test is there with its keys
    assert doc["columns"]["a"]["functional"]["name"] == "coverage:0.85"
    assert "jointly" in res.output


@pytest.mark.parametrize("args, needle", [
    (["--columns", "a", "--eps", "0.05"], "--columns"),
    (["--columns", "a,b", "--eps", "0.05,0.04,0.03"], "--eps"),
    (["--columns", "a,zz", "--eps", "0.05"], "zz"),
])
def test_bad_joint_options_are_one_line(tmp_path, args, needle):
    p = tmp_path / "ab.csv"
    p.write_text("a,b\n" + "".join(f"{0.01 * (i % 5)},{0.02}\n" for i in range(20)))
    res = CliRunner().invoke(app, ["test", str(p), "--family", "none", "--functional", "mean", *args])
    assert res.exit_code == 2 and needle in res.output and "Traceback" not in res.output


def test_against_measured_runs_is_a_two_sample_test(tmp_path):
    rng = np.random.default_rng(6)
    a, m = tmp_path / "a.csv", tmp_path / "m.csv"
    a.write_text("x\n" + "".join(f"{v}\n" for v in rng.normal(1.01, 0.05, 300)))
    m.write_text("x\n" + "".join(f"{v}\n" for v in rng.normal(1.0, 0.05, 12)))     # 12 test-track runs
    out = tmp_path / "t.json"
    res = CliRunner().invoke(app, ["test", str(a), "--against", str(m), "--column", "x", "--eps", "0.1",
                                   "--family", "none", "--json", str(out), "--seed", "3"])
    assert res.exit_code == 0, res.output
    t = json.loads(out.read_text())["two_sample"]
    assert t["name"] == "relative_difference:mean" and t["decision_pe"] == "valid"
    assert {"family", "posterior_mean", "hdi", "p_h0", "log10_bf01", "decision_pe", "decision_mc"} <= set(t)
    bad = CliRunner().invoke(app, ["test", str(a), "--against", str(m), "--column", "x", "--eps", "0.1",
                                   "--family", "none", "--functional", "coverage"])
    assert bad.exit_code == 2 and "functional" in bad.output and "Traceback" not in bad.output


def test_prior_sensitivity_goes_into_the_json(tmp_path):
    y = np.random.default_rng(0).beta(3.0, 90.0, 300)
    out = tmp_path / "r.json"
    res = CliRunner().invoke(app, ["test", str(_csv(tmp_path, y)), "--family", "beta", "--eps", "0.06",
                                   "--prior-sensitivity", "--json", str(out), "--seed", "1"])
    assert res.exit_code == 0, res.output
    rows = json.loads(out.read_text())["prior_sensitivity"]
    assert [r["prior"] for r in rows][:4] == ["thesis's θ ~ U(0, 1)", "θ ~ U(0, 0.5)", "θ ~ Beta(1, 5)",
                                              "θ ~ half-normal(0, 0.1)"]
    assert all({"prior", "log10_bf01", "kappa", "decision"} <= set(r) for r in rows)
    mc = json.loads(out.read_text())["model_comparison"]
    assert rows[0]["log10_bf01"] == pytest.approx(mc["log10_bf01"], abs=1e-6)
    assert "prior sensitivity" in res.output
