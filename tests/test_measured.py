"""Measured runs as a study's reference (``[reference] model = "measured"``): the abstract model's
campaign against a table of measured metric values by the two-sample test, and the table's checks."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from bayesval.campaign import load_study, run_campaign
from bayesval.campaign.measured import MIN_RUNS
from bayesval.errors import ParameterError

METRICS = {"peak_yaw_rate_tractor": 0.06, "peak_lat_acc_tractor": 0.03}


def study_text(reference: str, *, samples: int, seed: int, analysis: str = "", metrics=None) -> str:
    """The thesis's turn with TC1 (its Ccy11) and TC2 (Ccy11 doubled) and two metrics."""
    metrics = METRICS if metrics is None else metrics
    lines = "\n".join(f"{k} = {{ epsilon = {e} }}" for k, e in metrics.items())
    return f"""
name = "measured-test"
samples = {samples}
seed = {seed}
chunk_size = 100
[reference]
{reference}
[[test_cases]]
name = "TC1"
[[test_cases]]
name = "TC2"
factors = {{ Ccy11 = 2.0 }}
[uncertain.payload_fraction]
distribution = "uniform"
[metrics]
{lines}
[timeseries]
samples = "none"
{analysis}
"""


def write_table(path: Path, header: list[str], rows: list[list[object]]) -> Path:
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)
    return path


@pytest.fixture(scope="module")
def reference_runs(tmp_path_factory) -> tuple[Path, dict[str, np.ndarray]]:
    """80 "measured" runs: the built-in reference's own metric values (no noise) of a campaign over
    the payload, written as a measured-runs table with the payload known for every other run."""
    folder = tmp_path_factory.mktemp("measured")
    study_file = folder / "reference.toml"
    study_file.write_text(study_text('model = "builtin"', samples=80, seed=11))
    ds = run_campaign(load_study(study_file), folder / "reference-campaign", progress=False)
    x_i = {k: np.asarray(ds["x_I"].sel(metric=k).values, float) for k in METRICS}
    payload = np.asarray(ds["payload_fraction"].values, float)
    rows = [[f"run{i}", f"{payload[i]:.3f}" if i % 2 else "", *(repr(float(x_i[k][i])) for k in METRICS)]
            for i in range(payload.size)]
    return write_table(folder / "runs.csv", ["run", "payload_fraction", *METRICS], rows), x_i


@pytest.fixture(scope="module")
def measured_result(reference_runs, tmp_path_factory):
    from bayesval.study import run_study

    table, _ = reference_runs
    study_file = table.parent / "study.toml"
    study_file.write_text(study_text('model = "measured"\nruns = "runs.csv"', samples=150, seed=2024))
    out = tmp_path_factory.mktemp("measured-out")
    return run_study(study_file, out, progress=None, report=True, analysis_workers=0), out


def test_agreement_is_accepted_and_a_doubled_ccy11_rejected(measured_result):
    result, _ = measured_result
    assert result.decisions["TC1"] == {"parameter_estimation": "accepted", "model_comparison": "accepted"}
    assert result.decisions["TC2"] == {"parameter_estimation": "rejected", "model_comparison": "rejected"}
    for m in result.records():
        assert m.decisive.name == "relative_difference:mean"
        assert m.thesis is None and m.functional == "mean"


def test_the_groups_are_the_campaigns_x_a_and_the_tables_column(measured_result, reference_runs):
    from bayesval.campaign import load_campaign

    result, out = measured_result
    _, x_i = reference_runs
    ds = load_campaign(out / "campaign")
    for m in result.records():
        x_a = np.asarray(ds["x_A"].sel(test_case=m.test_case, metric=m.metric).values, float)
        np.testing.assert_allclose(np.sort(m.measured.measured), np.sort(x_i[m.metric]), rtol=1e-12)
        np.testing.assert_allclose(np.sort(m.measured.abstract), np.sort(x_a), rtol=0)
        plug_in = abs(x_a.mean() - x_i[m.metric].mean()) / abs(x_i[m.metric].mean())
        assert m.measured.plug_in == pytest.approx(plug_in, rel=1e-9)
        assert m.guard.sample_mean == pytest.approx(plug_in, rel=1e-9)
        # the guard's share: abstract samples within ε of the measured mean
        share = np.mean(np.abs(x_a - x_i[m.metric].mean()) / abs(x_i[m.metric].mean()) <= m.eps)
        assert m.guard.share_within_eps == pytest.approx(share)
        assert m.guard.agrees
        # the posterior of r is centred near the plug-in (TC2: ~0.2, far from ε)
        assert m.decisive.hdi[0] <= plug_in + 0.01 and m.decisive.hdi[1] >= plug_in - 0.01


def test_results_json_keeps_its_shape_and_the_verdict_table_shows_the_two_sample_result(measured_result):
    from bayesval.report.tables import verdict_table
    from bayesval.study.results_json import load_results

    result, out = measured_result
    doc = load_results(out / "results.json")       # validated against the schema
    entry = doc["test_cases"]["TC2"]["metrics"]["peak_yaw_rate_tractor"]
    assert entry["parameter_estimation"]["functional"] == "relative_difference:mean"
    assert entry["model_comparison"]["functional"] == "relative_difference:mean"
    assert entry["decision"] == {"parameter_estimation": "invalid", "model_comparison": "invalid"}
    assert entry["measured"]["measured"]["n"] == 80 and entry["measured"]["abstract"]["n"] == 150
    tc1 = doc["test_cases"]["TC1"]
    assert tc1["joint"] is None and "measured" in tc1["joint_reason"]
    table = verdict_table(result.test_cases["TC2"])
    assert "F(M)" in table.rows[0][1] and table.rows[0][6] == "Invalid"
    assert "measured" in table.title
    assert (out / "report.html").is_file()


# ----- bad input ------------------------------------------------------------------------------------
def _study(tmp_path: Path, header, rows, analysis: str = "", metrics=None):
    write_table(tmp_path / "runs.csv", header, rows)
    (tmp_path / "study.toml").write_text(study_text('model = "measured"\nruns = "runs.csv"', samples=20,
                                                    seed=1, analysis=analysis, metrics=metrics))
    return load_study(tmp_path / "study.toml")


def _one_line(exc) -> str:
    text = str(exc.value)
    assert "\n" not in text
    return text


GOOD = [[0.155 + 0.001 * i, 1.3 + 0.01 * i] for i in range(12)]


def test_a_missing_metric_column_names_the_file_and_the_column(tmp_path):
    with pytest.raises(ParameterError) as exc:
        _study(tmp_path, ["run", "peak_yaw_rate_tractor"], [[f"r{i}", r[0]] for i, r in enumerate(GOOD)])
    text = _one_line(exc)
    assert "runs.csv" in text and "peak_lat_acc_tractor" in text


def test_a_non_numeric_cell_names_file_column_and_row(tmp_path):
    rows = [list(r) for r in GOOD]
    rows[4][1] = "1,3 g"
    with pytest.raises(ParameterError) as exc:
        _study(tmp_path, list(METRICS), rows)
    text = _one_line(exc)
    assert "runs.csv" in text and "peak_lat_acc_tractor (row 5, line 6)" in text and "1,3 g" in text


def test_too_few_runs_are_refused(tmp_path):
    with pytest.raises(ParameterError) as exc:
        _study(tmp_path, list(METRICS), GOOD[:MIN_RUNS - 1])
    text = _one_line(exc)
    assert "runs.csv" in text and "peak_yaw_rate_tractor" in text and f"at least {MIN_RUNS}" in text
    # an empty cell is a metric not measured in that run: it counts for nothing
    rows = [list(r) for r in GOOD[:MIN_RUNS]]
    rows[0][1] = ""
    with pytest.raises(ParameterError, match="peak_lat_acc_tractor"):
        _study(tmp_path, list(METRICS), rows)
    study = _study(tmp_path, list(METRICS), GOOD[:MIN_RUNS])
    assert study.measured_runs.of("peak_lat_acc_tractor").size == MIN_RUNS


@pytest.mark.parametrize(("analysis", "field"), [
    ('[analysis]\nfunctional = "coverage"', "analysis.functional"),
    ('[analysis]\nfunctional = "location"\nfamily = "norm"', "analysis.functional"),
    ('[analysis]\nrule = "thesis"', "analysis.rule"),
    ('[analysis]\nfamily = "selected"', "analysis.family"),
])
def test_functionals_of_the_paired_d_are_refused_naming_the_field(tmp_path, analysis, field):
    from bayesval.study import AnalysisOptions

    study = _study(tmp_path, list(METRICS), GOOD, analysis=analysis)
    with pytest.raises(ParameterError) as exc:
        AnalysisOptions.from_study(study)
    assert _one_line(exc).startswith(field) and "study.toml, line" in str(exc.value)


def test_the_mean_is_the_default_and_a_quantile_is_respected(tmp_path):
    from bayesval.study import AnalysisOptions

    assert AnalysisOptions.from_study(_study(tmp_path, list(METRICS), GOOD)).functional == "mean"
    opts = AnalysisOptions.from_study(_study(tmp_path, list(METRICS), GOOD,
                                             analysis='[analysis]\nfunctional = "quantile:0.9"'))
    assert opts.functional == "quantile:0.9"


def test_runs_belong_to_measured_references_only(tmp_path):
    text = study_text('model = "builtin"\nruns = "runs.csv"', samples=20, seed=1)
    (tmp_path / "study.toml").write_text(text)
    with pytest.raises(ParameterError, match="reference.runs"):
        load_study(tmp_path / "study.toml")


def test_the_shipped_example_loads_and_its_table_is_the_scripts(tmp_path):
    import importlib.util

    root = Path(__file__).resolve().parents[1]
    study = load_study(root / "examples" / "measured" / "study.toml")
    assert study.measured_runs.n_runs == 12
    script = root / "scripts" / "make_measured_example.py"
    spec = importlib.util.spec_from_file_location("make_measured", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    header, rows = module.measured_runs(2)            # the first two runs, regenerated
    with (root / "examples" / "measured" / "runs.csv").open() as fh:
        shipped = list(csv.reader(fh))
    assert shipped[0] == header and shipped[1:3] == rows
    json.dumps(study.spec.model_dump(mode="json"))


def test_the_documented_study_file_is_the_example():
    root = Path(__file__).resolve().parents[1]
    doc = (root / "docs" / "references.md").read_text(encoding="utf-8").split("## Measured runs", 1)[1]
    block = doc.split("```toml\n", 1)[1].split("```", 1)[0]
    assert block.strip() == (root / "examples" / "measured" / "study.toml").read_text().strip()
    assert f"at least **{MIN_RUNS}**" in doc
