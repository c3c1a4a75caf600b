"""The whole study end to end on a small sample: CLI → campaign → analysis → results.json → report.html.

One run of ``bayesval run`` on the packaged thesis study with 60 samples (in this process, no Dask),
then checks of invariants that tie the outputs together: the final decisions follow from the
per-metric decisions and exclusions, HDI decisions follow from HDI vs ε, the ε scan contains the
configured ε, every InferenceData file opens, the report renders in headless Chromium.
"""

from __future__ import annotations

import json
import shutil
from importlib import resources
from pathlib import Path

import pytest
from typer.testing import CliRunner

from bayesval.hypothesis.decisions import final_decision, interval_decision, rope_decision
from bayesval.study import load_results

pytestmark = pytest.mark.slow
N = 60


#: the metrics kept in the small end-to-end study (a peak value and the rearward amplification).
METRICS = ("peak_yaw_rate_tractor", "rearward_amplification")


def small_study(path: Path) -> Path:
    """The packaged thesis study restricted to :data:`METRICS` (same vehicle, manoeuvre, test cases)."""
    text = resources.files("bayesval").joinpath("studies", "thesis_90deg_turn.toml").read_text()
    head, rest = text.split("[metrics]", 1)
    body, tail = rest.split("\n\n", 1)
    kept = [line for line in body.splitlines() if line.split("=")[0].strip() in METRICS]
    path.write_text(head + "[metrics]\n" + "\n".join(kept) + "\n\n" + tail)
    return path


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    from bayesval.cli import app

    tmp = tmp_path_factory.mktemp("e2e")
    study = small_study(tmp / "study.toml")
    out = tmp / "out"
    args = [
        "run",
        str(study),
        "--out",
        str(out),
        "--samples",
        str(N),
        "--workers",
        "0",
        "--draws",
        "300",
        "--tune",
        "300",
        "--validity-domain",
    ]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output + repr(res.exception)
    assert "Final decision" in res.output and "report.html" in res.output
    return out


@pytest.fixture(scope="module")
def doc(run_dir) -> dict:
    return load_results(run_dir / "results.json")  # validates against the schema


def test_outputs_exist(run_dir, doc):
    assert (run_dir / "report.html").stat().st_size > 10_000
    assert (run_dir / "campaign" / "manifest.json").exists()
    assert set(doc["test_cases"]) == {"TC1", "TC2", "TC3"}
    assert doc["study"]["samples"] == N
    for stage in ("campaign", "analysis", "report", "total"):
        assert doc["run"]["wall_seconds"][stage] > 0


def test_validity_domain_is_in_results_and_report(run_dir, doc):
    for name, tc in doc["test_cases"].items():
        for metric in METRICS:
            dom = tc["validity_domain"][metric]
            assert dom["method"].startswith("root finding")
            for lo, hi in dom["intervals"]["payload_fraction"]:
                assert 0.0 <= lo < hi <= 1.0
            total = sum(hi - lo for lo, hi in dom["intervals"]["payload_fraction"])
            assert abs(dom["valid_share"] - total) < 1e-12   # U(0, 1): the share is the length
        assert f"{name} is valid" in (run_dir / "report.html").read_text()
    assert doc["run"]["wall_seconds"]["validity_domain"] > 0


def test_every_metric_is_analysed_with_all_sections(doc):
    for tc in doc["test_cases"].values():
        assert list(tc["metrics"]) == list(METRICS)
        for m in tc["metrics"].values():
            assert m["data"]["n"] + m["data"]["n_excluded"] == N
            for section in ("likelihood", "parameter_estimation", "model_comparison", "ppc"):
                # a section is filled, or the step's failure is reported next to it
                assert m[section] or any(w.startswith(f"{section} failed:") for w in m["warnings"]), section
            # the best-ranked family that the PPC did not reject (the default likelihood selection)
            lik = m["likelihood"]
            passed_over = {r["family"] for r in lik["rejected"]}
            ranked = [r["family"] for r in lik["ranking"] if not r.get("skipped")]
            if lik["selected_by"] == "ppc":
                assert lik["family"] == next(f for f in ranked if f not in passed_over)
                assert set(ranked[: ranked.index(lik["family"])]) == passed_over
            else:
                assert lik["family"] == ranked[0]


def test_final_decisions_follow_from_included_metrics(doc):
    for tc in doc["test_cases"].values():
        inc = [m for m in tc["metrics"].values() if m["included_in_decision"]]
        for approach in ("parameter_estimation", "model_comparison"):
            assert tc["decision"][approach] == final_decision(m[approach]["decision"] for m in inc)
            assert all(m["decision"][approach] == m[approach]["decision"] for m in tc["metrics"].values())
            thesis = [m["thesis"] for m in tc["metrics"].values() if m["thesis"]["included_in_decision"]]
            assert tc["thesis_decision"][approach] == final_decision(t[approach]["decision"] for t in thesis)
        for key, m in tc["metrics"].items():
            # the family-free decision rests on no family: every metric counts; the thesis's decision
            # leaves out a biased statistical model (T = mean outside the PPC band, §5.3.2.2)
            assert m["included_in_decision"] and key not in tc["excluded_metrics"]
            lo, hi = m["ppc"]["band"]
            assert m["thesis"]["included_in_decision"] == (lo <= m["ppc"]["p_values"]["mean"] <= hi)


def test_pe_decision_is_hdi_against_rope(doc):
    for tc in doc["test_cases"].values():
        for m in tc["metrics"].values():
            thesis = m["thesis"]["parameter_estimation"]
            # a result whose numbers cannot carry a decision is inconclusive, whatever its HDI says
            failed = thesis.get("numerical") == "failed"
            expected = "inconclusive" if failed else rope_decision(thesis["hdi"], m["eps"])
            assert thesis["decision"] == expected
            pe = m["parameter_estimation"]                 # coverage: the HDI of P(d ≤ ε) against [c, 1]
            assert pe["functional"] == "coverage" and pe["family"] == "none"
            assert pe["decision"] == interval_decision(pe["hdi"], (0.95, 1.0))


def test_eps_scan_contains_the_configured_eps(doc):
    for tc in doc["test_cases"].values():
        for m in tc["metrics"].values():
            for scan, pe, mc in ((m["eps_scan"], m["parameter_estimation"], m["model_comparison"]),
                                 (m["thesis"]["eps_scan"], m["thesis"]["parameter_estimation"],
                                  m["thesis"]["model_comparison"])):
                i = min(range(len(scan["eps"])), key=lambda k: abs(scan["eps"][k] - m["eps"]))
                assert scan["eps"][i] == pytest.approx(m["eps"])
                assert scan["pe_decision"][i] == pe["decision"]
                assert scan["mc_decision"][i] == mc["decision"]
                lb, lb0 = scan["log10_bf01"][i], mc["log10_bf01"]
                err = mc.get("log10_bf01_error") or 0.0
                assert lb == pytest.approx(lb0, abs=max(0.05, 4 * err))


def test_inference_data_files_open(run_dir, doc):
    import arviz as az

    for tc in doc["test_cases"].values():
        for m in tc["metrics"].values():
            idata = az.from_netcdf(run_dir / m["inference_data"])
            assert "posterior" in idata.groups()


def test_wrong_front_axle_cornering_is_rejected(doc):
    """TC2 (double Ccy11) and TC3 (half Ccy11) are rejected by both approaches, as in the thesis: the
    family-free coverage test rests on no quadrature, so nothing can leave it undecided. The thesis's
    test beside it is never "accepted" (a numerical failure leaves it inconclusive, never valid)."""
    for name in ("TC2", "TC3"):
        tc = doc["test_cases"][name]
        assert tc["decision"] == {"parameter_estimation": "rejected", "model_comparison": "rejected"}
        assert "accepted" not in tc["thesis_decision"].values()
        assert tc["verdict"].startswith(f"{name} rejected by")


@pytest.mark.skipif(
    not Path("/usr/bin/chromium").exists() and shutil.which("chromium") is None,
    reason="Debian's chromium is not installed (.ci/run installs it)",
)
def test_report_renders_in_headless_chromium(run_dir, tmp_path):
    from test_report_synthetic import open_in_chromium

    rec = open_in_chromium(run_dir / "report.html", tmp_path)
    assert rec["errors"] == []
    assert len(rec["widths"]) >= 3 * 6 + 4 and all(w > 0 for w in rec["widths"])
    text = (run_dir / "report.html").read_text()
    assert json.loads((run_dir / "results.json").read_text())["study"]["name"] in text
