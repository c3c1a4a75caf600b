"""`bayesval test`: decision table on the terminal and the JSON sections."""

from __future__ import annotations

import json

import numpy as np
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
