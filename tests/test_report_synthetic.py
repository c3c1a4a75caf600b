"""Report stage on a synthetic study result: tables, results.json schema, report.html in Chromium.

The study result is assembled from a synthetic campaign Dataset and hand-written per-metric sections
of the documented shape, so these tests pin the report's behaviour independently of the sampler.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from scipy import stats

from bayesval.errors import ParameterError
from bayesval.hypothesis.decisions import rope_decision
from bayesval.hypothesis.inference import functional_hypothesis
from bayesval.hypothesis.results import (
    Diagnostics,
    ModelComparisonResult,
    ParameterEstimationResult,
    PPCResult,
)
from bayesval.report import figures, tables
from bayesval.report.html import write_report
from bayesval.serialize import jsonable
from bayesval.study.analyse import campaign_d, joint_of_case
from bayesval.study.decide import decide_test_case, guard
from bayesval.study.options import AnalysisOptions
from bayesval.study.records import (
    DataSummary,
    EpsScan,
    FigureData,
    LikelihoodChoice,
    MetricRecord,
    Note,
    RejectedFamily,
    StudyInfo,
    StudyResult,
    TestCaseRecord,
    ThesisTest,
)
from bayesval.study.results_json import document, load_results, validate_results, write_results

CHROMIUM = Path("/usr/bin/chromium")
METRICS = {"peak_yaw_rate_tractor": 0.06, "rearward_amplification": 0.03}


def _campaign(n: int = 80, seed: int = 1) -> xr.Dataset:
    rng = np.random.default_rng(seed)
    p = rng.uniform(0, 1, n)
    d = np.empty((n, 2, 2))
    d[:, 0, 0] = 0.01 + 0.02 * p + 0.002 * rng.standard_normal(n)  # TC1: well inside ε
    d[:, 0, 1] = 0.005 + 0.001 * rng.standard_normal(n)
    d[:, 1, 0] = 0.30 + 0.05 * p  # TC2: far outside ε
    d[:, 1, 1] = 0.02 + 0.01 * rng.standard_normal(n)
    d = np.abs(d)
    d[3, 1, 0] = np.nan  # one diverged run
    flags = np.where(np.isfinite(d), 0, 2).astype(np.int8)
    return xr.Dataset(
        {
            "d": (("sample", "test_case", "metric"), d),
            "flags": (("sample", "test_case", "metric"), flags),
            "payload_fraction": ("sample", p),
        },
        coords={"sample": np.arange(n), "test_case": ["TC1", "TC2"], "metric": list(METRICS)},
    )


def _info() -> StudyInfo:
    from bayesval.vehicles.params import UNITS, AbstractParams

    params = AbstractParams().as_dict()
    return StudyInfo(
        name="synthetic",
        seed=7,
        samples=80,
        test_cases={"TC1": {"Ccy11": 5.32}, "TC2": {"Ccy11": 10.64}},
        test_case_descriptions={"TC1": "calibrated", "TC2": "double"},
        metrics=dict(METRICS),
        metric_labels={"peak_yaw_rate_tractor": "peak tractor yaw rate"},
        metric_functionals={k: None for k in METRICS},
        uncertain={"payload_fraction": {"distribution": "uniform", "args": [], "loc": 0.0, "scale": 1.0}},
        abstract_params=params,
        abstract_param_units={k: UNITS[k] for k in params},
        manoeuvre={"name": "ninety-degree-turn"},
        config={"name": "synthetic", "seed": 7},
        source="synthetic.toml",
    )


def _record(tc: str, key: str, label: str, d: np.ndarray, usable: np.ndarray, p: np.ndarray, eps: float,
            biased: bool) -> MetricRecord:
    y = d[usable]
    rng = np.random.default_rng(0)
    # the posterior of a normal mean with known sd: a closed form, so the numbers here are honest
    se = y.std(ddof=1) / np.sqrt(y.size)
    theta = y.mean() + se * rng.standard_normal(2000)
    hdi = (float(y.mean() - 1.96 * se), float(y.mean() + 1.96 * se))
    p_h0 = float(stats.norm.cdf((eps - y.mean()) / se))
    log10_bf01 = float(
        np.log10(max(p_h0, 1e-300)) - np.log10(max(1 - p_h0, 1e-300)) + np.log10((1 - eps) / eps)
    )
    pe = ParameterEstimationResult(
        family="norm", eps=eps, hdi=hdi, hdi_prob=0.95, hdi_mcse=(0.0, 0.0), p_h0=p_h0,
        decision=rope_decision(hdi, eps), method="quadrature", diagnostics=Diagnostics("quadrature"),
        posterior_mean=float(y.mean()))
    mc = ModelComparisonResult(
        family="norm", eps=eps, method="default", log10_bf01=log10_bf01, log10_bf01_error=0.01,
        bf01=None if abs(log10_bf01) > 300 else 10**log10_bf01, bf01_bound=None, confidence=p_h0,
        category="extreme", decision="valid" if log10_bf01 > 0 else "invalid", prior_h0=0.5, threshold=0.9,
        diagnostics=Diagnostics("quadrature"))
    ppc = PPCResult(p_values={"mean": 0.02 if biased else 0.5, "sd": 0.4}, observed={"mean": float(y.mean())},
                    band=(0.1, 0.9), biased=biased, excluded_from_decision=biased, n_draws=20)
    params = {"loc": float(y.mean()), "scale": float(y.std())}
    ranking = (
        {"family": "norm", "sse": 1.0, "aic": -100.0, "bic": -95.0, "ks": 0.03, "params": params,
         "skipped": None},
        {"family": "pareto", "sse": None, "aic": None, "bic": None, "ks": None, "params": {},
         "skipped": "support excludes the data"},
    )
    lik = LikelihoodChoice(family="norm", params=params, location="mu", location_doc="θ_l = μ",
                           ranked_by="sse", selected_by="rank", rejected=(), ranking=ranking,
                           notes=("near tie with skewnorm (ΔAIC 1.2)",))
    grid = tuple(eps * f for f in (0.5, 1.0, 2.0))
    scan = EpsScan(eps=grid, log10_bf01=(log10_bf01 - 1, log10_bf01, log10_bf01 + 1),
                   mc_decision=("invalid", mc.decision, "valid"),
                   pe_decision=("invalid", pe.decision, "valid"))
    x = np.linspace(y.min(), y.max(), 50)
    figs = FigureData(theta=theta, predictive=rng.normal(y.mean(), y.std(), size=(20, y.size)),
                      density_x=x, density=stats.norm(**params).pdf(x))
    diverged = Note("1 samples with non-finite d (diverged runs) are not used", "data")
    notes = [diverged] if (~usable).any() else []
    reason = "excluded: biased statistical model (§5.3.2.2)" if biased else None
    thesis = ThesisTest(family="norm", priors="default", parameter_estimation=pe, model_comparison=mc,
                        included=not biased, exclusion_reason=reason, eps_scan=scan, location_doc="θ_l = μ")
    # the deciding test is the family-free coverage test itself: its numbers are the real ones
    decisive = functional_hypothesis(y, "coverage", eps, "none", random_seed=0)
    record = MetricRecord(tc, key, label, eps, DataSummary.of(d, usable), rule="thesis", likelihood=lik,
                          ppc=ppc, thesis=thesis, decisive=decisive, included=not biased,
                          exclusion_reason=f"excluded from the decision: {reason}" if biased else None,
                          notes=notes, d=y, covariates={"payload_fraction": p[usable]}, figures=figs)
    record.guard = guard(record, 0.95)
    return record


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory) -> StudyResult:
    out = tmp_path_factory.mktemp("synthetic")
    ds = _campaign()
    info = _info()
    cases = {}
    for tc in ("TC1", "TC2"):
        metrics = {}
        for key, eps in METRICS.items():
            d, usable, _ = campaign_d(ds, tc, key)
            biased = tc == "TC2" and key == "rearward_amplification"
            metrics[key] = _record(tc, key, info.label(key), d, usable, ds["payload_fraction"].values, eps,
                                   biased)
        cases[tc] = TestCaseRecord(tc, info.test_case_descriptions[tc], info.test_cases[tc], metrics)
        decide_test_case(cases[tc])
        joint_of_case(cases[tc], {k: campaign_d(ds, tc, k)[:2] for k in METRICS}, AnalysisOptions(), seed=3)
    res = StudyResult(
        info=info,
        test_cases=cases,
        timings={"campaign": 1.0, "analysis": 2.0},
        options=AnalysisOptions(rule="thesis").to_dict(),
        metadata={"versions": {"bayesval": "0", "python": "3"}, "seed": 7, "config_hash": info.config_hash,
                  "samples": 80},
        samples={"payload_fraction": ds["payload_fraction"].values},
        out_dir=out,
    )
    res.results_path = out / "results.json"
    write_results(res, res.results_path)
    res.report_path = write_report(res, out / "report.html")
    return res


def test_decisions_follow_the_included_metrics(synthetic):
    assert synthetic.decisions["TC1"] == {"parameter_estimation": "accepted", "model_comparison": "accepted"}
    assert synthetic.decisions["TC2"] == {"parameter_estimation": "rejected", "model_comparison": "rejected"}


def test_results_json_validates_and_names_exclusions(synthetic):
    doc = load_results(synthetic.results_path)
    tc2 = doc["test_cases"]["TC2"]
    assert tc2["included_metrics"] == ["peak_yaw_rate_tractor"]
    assert "biased" in tc2["excluded_metrics"]["rearward_amplification"]
    m = tc2["metrics"]["peak_yaw_rate_tractor"]
    assert m["data"]["n"] == 79 and m["data"]["n_excluded"] == 1
    assert doc["study"]["metrics"]["rearward_amplification"]["eps"] == 0.03


def test_schema_rejects_a_bad_decision_naming_the_path(synthetic):
    doc = document(synthetic)
    doc["test_cases"]["TC1"]["decision"]["model_comparison"] = "maybe"
    with pytest.raises(ParameterError, match="test_cases/TC1/decision/model_comparison"):
        validate_results(doc)
    doc = document(synthetic)
    del doc["test_cases"]["TC1"]["metrics"]["rearward_amplification"]["ppc"]
    with pytest.raises(ParameterError, match="ppc"):
        validate_results(doc)


def test_jsonable_turns_non_finite_into_null():
    assert jsonable({"a": np.float64(np.inf), "b": np.array([1.0, np.nan]), "c": np.int64(3)}) == {
        "a": None,
        "b": [1.0, None],
        "c": 3,
    }


def test_tables_show_final_decision_and_warnings(synthetic):
    pe = tables.pe_decision_table(synthetic.test_cases["TC2"])
    assert pe.rows[-1][0] == "Final decision (thesis)" and pe.rows[-1][5] == "Rejected"
    ra = [i for i, r in enumerate(pe.rows) if r[0] == "rearward_amplification"][0]
    assert any("biased" in n for n in pe.notes[ra])
    verdict = tables.verdict_table(synthetic.test_cases["TC2"])
    assert verdict.rows[-1][0] == "Final decision" and verdict.rows[-1][6] == "Rejected"
    assert verdict.rows[ra][-1] == "no" and any("biased" in n for n in verdict.notes[ra])
    html = tables.to_html(tables.mc_decision_table(synthetic.test_cases["TC1"]))
    assert 'class="ok"' in html and "log10 B01" in html


def test_posterior_h0_is_stable_at_extreme_evidence():
    assert figures.posterior_h0(2000.0, 0.5) == 1.0
    assert figures.posterior_h0(-2000.0, 0.5) == 0.0
    assert figures.posterior_h0(0.0, 0.5) == pytest.approx(0.5)
    assert figures.posterior_h0(1.0, 0.5) == pytest.approx(10 / 11)


def test_report_is_self_contained(synthetic):
    text = synthetic.report_path.read_text()
    assert not re.search(r'(src|href)="(https?:)?//', text)
    imgs = re.findall(r'<img [^>]*src="([^"]+)"', text)
    assert len(imgs) >= 7 and all(s.startswith("data:image/png;base64,") for s in imgs)
    for needle in (
        "Table 5.1",
        "Table 5.4",
        "Fig. 5.6",
        "Fig. 5.7",
        "Fig. 5.8",
        "Fig. 5.9",
        "near tie",
        "biased statistical model",
    ):
        assert needle in text


PROBE = """<script>
window.__errors = [];
window.addEventListener('error', function (e) {
  window.__errors.push('error: ' + (e.message || e.target.src)); }, true);
var _ce = console.error;
console.error = function () {
  window.__errors.push('console: ' + Array.from(arguments).join(' ')); _ce.apply(console, arguments); };
window.addEventListener('load', function () {
  var out = document.createElement('pre'); out.id = '__probe';
  var w = Array.from(document.images).map(function (i) { return i.naturalWidth; });
  out.textContent = JSON.stringify({widths: w, errors: window.__errors});
  document.body.appendChild(out);
});
</script>"""


def open_in_chromium(report: Path, tmp_path: Path) -> dict:
    """Open a copy of ``report`` (with a probe script) in headless Chromium; return the probe's record."""
    probe = tmp_path / "probe.html"
    probe.write_text(report.read_text().replace("<head>", "<head>" + PROBE, 1))
    cmd = [
        str(CHROMIUM),
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={tmp_path / 'profile'}",
        "--virtual-time-budget=5000",
        "--dump-dom",
        probe.as_uri(),
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    m = re.search(r'<pre id="__probe">(.*?)</pre>', proc.stdout, re.S)
    assert m, f"probe not found in the dumped DOM; chromium stderr: {proc.stderr[-2000:]}"
    import html as htmllib

    return json.loads(htmllib.unescape(m.group(1)))


@pytest.mark.skipif(
    not CHROMIUM.exists() and shutil.which("chromium") is None,
    reason="Debian's chromium is not installed (.ci/run installs it)",
)
def test_report_renders_in_headless_chromium(synthetic, tmp_path):
    rec = open_in_chromium(synthetic.report_path, tmp_path)
    assert rec["errors"] == []
    assert len(rec["widths"]) >= 7 and all(w > 0 for w in rec["widths"])


def test_binned_kde_matches_the_exact_gaussian_kde():
    from bayesval.report.figures import _kde

    rng = np.random.default_rng(0)
    x = rng.gamma(3.0, 0.01, size=(5, 1000))
    grid = np.linspace(np.quantile(x, 0.005), np.quantile(x, 0.995), 200)   # some points outside
    for row, got in zip(x, _kde(x, grid), strict=True):
        h = 1.06 * np.std(row) * row.size ** (-0.2)
        z = (grid[:, None] - row[None, :]) / h
        exact = np.exp(-0.5 * z * z).sum(axis=1) / (row.size * h * np.sqrt(2 * np.pi))
        assert np.max(np.abs(got - exact)) < 1e-3 * exact.max()
    assert _kde(x[0], grid).shape == grid.shape


def test_ranking_table_marks_the_chosen_and_the_passed_over_families():
    row = {"sse": 1.0, "aic": 1.0, "bic": 1.0, "ks": 0.1}
    lik = LikelihoodChoice(
        family="norm", params={}, location="mu", location_doc="", ranked_by="sse", selected_by="ppc",
        rejected=(RejectedFamily("uniform", "posterior predictive check p(mean) = 1.00"),),
        ranking=({"family": "uniform", **row}, {"family": "norm", **row}, {"family": "t", **row}), notes=())
    m = MetricRecord("TC1", "m", "m", 0.06, DataSummary.of(np.ones(3), np.ones(3, bool)), likelihood=lik)
    names = [r[0] for r in tables.ranking_table(TestCaseRecord("TC1", "", {}, {"m": m}), "m").rows]
    assert names == ["uniform (passed over: PPC)", "norm (chosen)", "t"]


def test_the_uncertain_table_shows_the_whole_distribution(synthetic):
    rows = tables.uncertain_table(synthetic).rows
    assert rows == [["payload_fraction", "uniform(loc=0, scale=1)"]]
    assert tables.distribution_text({"distribution": "beta", "args": [2.0, 5.0], "loc": 0.6, "scale": 0.4}) \
        == "beta(2, 5, loc=0.6, scale=0.4)"


def test_an_acceptance_never_stands_beside_samples_that_contradict_it(synthetic):
    import copy
    import dataclasses

    case = copy.deepcopy(synthetic.test_cases["TC1"])
    assert case.verdict == "TC1 accepted (both approaches)" and case.guard_objections == []
    m = case.metrics["rearward_amplification"]
    # the thesis's rule leaves a biased metric out; its samples still say 10 % within ε
    m.included, m.exclusion_reason = False, "excluded from the decision: biased"
    m.guard = dataclasses.replace(m.guard, share_within_eps=0.10)
    decide_test_case(case)
    assert case.decision == {"parameter_estimation": "accepted", "model_comparison": "accepted"}
    assert case.verdict == ("TC1 accepted (both approaches); but the samples disagree: "
                            "rearward_amplification 10.0 % within ε (excluded from the decision)")
    fake = copy.copy(synthetic)
    fake.test_cases = {"TC1": case, "TC2": synthetic.test_cases["TC2"]}
    summary = tables.summary_table(fake)
    assert summary.rows[0][1] == "Accepted" and summary.notes == {0: [
        "TC1: an acceptance the samples disagree with: rearward_amplification 10.0 % within ε "
        "(excluded from the decision)"]}
    rejected = synthetic.test_cases["TC2"]
    assert "disagree" not in rejected.verdict          # a rejection needs no such word


def test_the_verdict_table_shows_the_joint_test_beside_the_final_decision(synthetic):
    tc1, tc2 = synthetic.test_cases["TC1"], synthetic.test_cases["TC2"]
    # TC1: both metrics far inside ε on every sample
    assert tc1.joint.decision == "valid" and tc1.joint.posterior.bound == "lower"
    # TC2's rearward amplification is excluded as biased: one metric left, nothing to join
    assert tc2.joint is None and tc2.joint_reason == "1 metric(s) in the decision: nothing to join"
    table = tables.verdict_table(tc1)
    row = table.rows[-2]
    assert row[0] == "Jointly: every metric in the decision" and row[9] == "Valid" and row[5].startswith("≥ ")
    assert "independent" in table.notes[len(table.rows) - 2][0]
    doc = json.loads(synthetic.results_path.read_text())
    assert doc["test_cases"]["TC1"]["joint"]["decision"] == "valid"
    assert set(doc["test_cases"]["TC1"]["joint"]["marginal_p_h0"]) == set(METRICS) - set(
        tc1.excluded_metrics)
