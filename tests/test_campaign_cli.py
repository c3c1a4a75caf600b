"""`bayesval campaign`: the summary of d per test case and metric, and errors with exit code 2."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from typer.testing import CliRunner

from bayesval.campaign import load_campaign, load_study
from bayesval.cli import app

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_campaign_run import EXAMPLE, study_text  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def test_cli_runs_and_prints_the_summary(tmp_path):
    study = tmp_path / "s.toml"
    study.write_text(study_text(samples=6))
    out = tmp_path / "out"
    res = CliRunner().invoke(
        app,
        ["campaign", str(study), "--out", str(out), "--workers", "0", "--no-progress", "--chunk-size", "4"],
    )
    assert res.exit_code == 0, res.output
    for word in ("TC1", "TC2", "peak_yaw_rate_tractor", "rearward_amplification", "excluded", "mean", "sd"):
        assert word in res.output
    ds = load_campaign(out)
    assert ds.sizes["sample"] == 6
    # resume of a complete campaign recomputes nothing and prints the same summary
    again = CliRunner().invoke(
        app, ["campaign", str(study), "--out", str(out), "--resume", "--workers", "0", "--no-progress"]
    )
    assert again.exit_code == 0 and "TC2" in again.output


def test_cli_errors_name_key_file_and_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(study_text(samples=6).replace("samples = 6", "samples = -6"))
    res = CliRunner().invoke(app, ["campaign", str(bad), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2
    assert "samples = -6" in res.output and "bad.toml, line 3" in res.output
    res = CliRunner().invoke(
        app, ["campaign", str(bad), "--out", str(tmp_path / "o"), "--scheduler", "localhost"]
    )
    assert res.exit_code == 2


def test_example_study_with_the_user_reference(tmp_path):
    study = load_study(ROOT / "examples" / "custom_reference_study.toml")
    assert study.spec.reference.model.endswith("custom_reference.py:SingleTrackReference")
    assert (ROOT / "examples" / "custom_reference.py") == EXAMPLE
    res = CliRunner().invoke(
        app,
        [
            "campaign",
            str(ROOT / "examples" / "custom_reference_study.toml"),
            "--out",
            str(tmp_path / "o"),
            "--samples",
            "4",
            "--no-progress",
        ],
    )
    assert res.exit_code == 0, res.output
    ds = load_campaign(tmp_path / "o")
    assert ds.sizes == {"sample": 4, "test_case": 3, "metric": 8}
    assert np.all(ds["d"].sel(test_case="TC1").values == 0.0)
    assert np.all(ds["d"].sel(test_case=["TC2", "TC3"], metric="peak_yaw_rate_tractor").values > 0.01)
