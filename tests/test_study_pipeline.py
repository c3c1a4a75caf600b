"""The study pipeline's own rules: decisions (§2.1.4, §5.4.2.3), data selection, config view."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

from bayesval.errors import ParameterError
from bayesval.hypothesis.decisions import final_decision, rope_decision
from bayesval.study import AnalysisOptions, StudyInfo, analyse_campaign, analyse_metric, campaign_d
from bayesval.study.decide import decide_test_case
from bayesval.study.records import DataSummary, MetricRecord, TestCaseRecord, ThesisTest
from bayesval.study.select import MIN_PPC_EFFECTIVE_DRAWS


@pytest.mark.parametrize(
    ("decisions", "expected"),
    [
        (["valid", "valid"], "accepted"),
        (["valid", "invalid", "valid"], "rejected"),
        (["invalid", "inconclusive"], "rejected"),
        (["valid", "inconclusive"], "inconclusive"),
        ([], "inconclusive"),
        (["VALID"], "accepted"),
    ],
)
def test_final_decision(decisions, expected):
    assert final_decision(decisions) == expected


def test_final_decision_rejects_unknown_words():
    with pytest.raises(ParameterError, match="decision"):
        final_decision(["valid", "maybe"])


@pytest.mark.parametrize(
    ("hdi", "eps", "expected"),
    [
        ((0.01, 0.05), 0.06, "valid"),
        ((0.07, 0.09), 0.06, "invalid"),
        ((0.05, 0.07), 0.06, "inconclusive"),
        ((0.01, 0.06), 0.06, "valid"),
    ],
)
def test_hdi_rope_rule(hdi, eps, expected):
    assert rope_decision(hdi, eps) == expected


def _ds() -> xr.Dataset:
    d = np.array([[[0.01]], [[np.nan]], [[1.5]], [[0.02]]])
    flags = np.array([[[0]], [[2]], [[4]], [[0]]], dtype=np.int8)
    return xr.Dataset(
        {
            "d": (("sample", "test_case", "metric"), d),
            "flags": (("sample", "test_case", "metric"), flags),
            "payload_fraction": ("sample", [0.1, 0.2, 0.3, 0.4]),
        },
        coords={"sample": np.arange(4), "test_case": ["TC1"], "metric": ["m"]},
    )


def _info(study, **changes) -> StudyInfo:
    """The thesis study's info with one test case TC1 and the given changes."""
    info = StudyInfo.from_study(study)
    return StudyInfo(**{**info.__dict__, "test_cases": {"TC1": {}}, **changes})


def test_campaign_d_excludes_non_finite_and_keeps_d_above_one():
    d, usable, notes = campaign_d(_ds(), "TC1", "m")
    assert usable.tolist() == [True, False, True, True]
    assert any("non-finite" in n for n in notes) and any("d > 1" in n for n in notes)
    s = DataSummary.of(d, usable)
    assert s.n == 3 and s.n_excluded == 1 and s.n_above_one == 1
    assert s.max == 1.5 and s.mean == pytest.approx((0.01 + 1.5 + 0.02) / 3)


def test_metric_with_too_few_samples_is_excluded_and_leaves_the_case_inconclusive(tmp_path):
    from bayesval.campaign import load_study

    info = _info(load_study(), metrics={"m": 0.06})
    cases = analyse_campaign(_ds(), info, tmp_path, options=AnalysisOptions(min_samples=10))
    m = cases["TC1"].metrics["m"]
    assert not m.included and "only 3 usable samples" in m.exclusion_reason
    assert set(cases["TC1"].decision.values()) == {"inconclusive"}


def test_campaign_metric_without_eps_is_an_error(tmp_path):
    from bayesval.campaign import load_study

    with pytest.raises(ParameterError, match="eps"):
        analyse_campaign(_ds(), _info(load_study()), tmp_path)


def test_decide_ignores_excluded_metrics():
    from types import SimpleNamespace

    def record(key, decision, included, thesis_decision):
        summary = DataSummary.of(np.ones(3), np.ones(3, bool))
        test = SimpleNamespace(decision=thesis_decision)
        return MetricRecord("TC1", key, key, 0.06, summary, included=included,
                            decisive=SimpleNamespace(decision_pe=decision, decision_mc=decision),
                            thesis=ThesisTest("beta", "default", test, test, included=included))

    metrics = {"a": record("a", "valid", True, "invalid"), "b": record("b", "invalid", False, "invalid")}
    case = TestCaseRecord("TC1", "", {}, metrics)
    decide_test_case(case)
    assert case.decision == {"parameter_estimation": "accepted", "model_comparison": "accepted"}
    assert case.thesis_decision == {"parameter_estimation": "rejected", "model_comparison": "rejected"}


def test_study_view_of_the_thesis_study():
    from bayesval.campaign import load_study

    v = StudyInfo.from_study(load_study())
    assert list(v.test_cases) == ["TC1", "TC2", "TC3"]
    assert v.test_cases["TC2"] == {"Ccy11": 10.64} and v.test_cases["TC3"] == {"Ccy11": 2.66}
    assert list(v.metrics.values()) == [0.06, 0.06, 0.03, 0.06, 0.03, 0.03, 0.08, 0.06]  # Table 5.4
    assert v.abstract_params["Izz2"] == 82661.0 and v.samples == 1000
    assert len(v.config_hash) == 64 and v.config_hash == StudyInfo.from_study(load_study()).config_hash


# ----- likelihood selection (beyond the thesis: the PPC guards the choice) ----------------------
def _uniform_looking() -> np.ndarray:
    """d = 0.06 + 0.04·u^1.3, u ~ U(0, 1): the uniform wins by SSE, but its posterior puts E[d] at
    the mid-range 0.08 while the sample mean is 0.0774, so its PPC of the mean fails."""
    u = np.random.default_rng(3).random(1000)
    return 0.06 + 0.04 * u**1.3


def test_ppc_selection_passes_over_a_family_whose_ppc_fails():
    opts = AnalysisOptions(families=("uniform", "norm", "truncnorm"), eps_scan=False)
    res = analyse_metric(_uniform_looking(), 0.06, opts, rng_seed=1)
    lik = res.likelihood
    assert [r["family"] for r in lik.ranking][0] == "uniform"
    assert lik.family != "uniform" and lik.selected_by == "ppc"
    assert [r.family for r in lik.rejected] == ["uniform"]
    assert lik.rejected[0].p_values["mean"] in (0.0, 1.0)
    assert 0.1 <= res.ppc.p_values["mean"] <= 0.9
    assert any("passed over: uniform" in w for w in lik.notes)
    # the chosen family's fitted parameters, not the best-ranked family's
    chosen_row = next(r for r in lik.ranking if r["family"] == lik.family)
    assert lik.params == chosen_row["params"]


def test_rank_selection_keeps_the_best_by_sse_as_the_thesis():
    opts = AnalysisOptions(families=("uniform", "norm", "truncnorm"), eps_scan=False, select="rank")
    res = analyse_metric(_uniform_looking(), 0.06, opts, rng_seed=1)
    assert res.likelihood.family == "uniform" and res.likelihood.selected_by == "rank"
    assert not 0.1 <= res.ppc.p_values["mean"] <= 0.9       # ... and the PPC then flags it


def test_when_no_candidate_passes_the_best_by_sse_is_kept():
    opts = AnalysisOptions(families=("uniform", "norm"), eps_scan=False, max_candidates=1)
    lik = analyse_metric(_uniform_looking(), 0.06, opts, rng_seed=1).likelihood
    assert lik.family == "uniform" and lik.selected_by == "rank"
    assert any("none of the 1 best-ranked families passes" in w for w in lik.notes)


@pytest.mark.parametrize("field, value", [
    ("select", "best"), ("max_candidates", 0), ("rank_by", "foo"), ("hdi_prob", 1.5), ("hdi_prob", 0.0),
    ("prior_h0", float("nan")), ("families", ("beta", "nosuch")), ("mc_method", "exact"),
    ("bias_statistics", ("mean", "kurtosis")), ("min_samples", 1), ("draws", 0), ("exclude_biased", "yes"),
    ("max_candidates", 2.5), ("n_predictive", -1),
])
def test_bad_analysis_options_are_refused_at_construction_naming_field_and_value(field, value):
    with pytest.raises(ParameterError, match=field) as err:
        AnalysisOptions(**{field: value}, source="study.toml")
    assert repr(value) in str(err.value) or str(value) in str(err.value)
    assert "study.toml" in str(err.value)


# ----- parallel analysis -------------------------------------------------------------------
@pytest.mark.slow
def test_analyses_in_worker_processes_equal_the_in_process_ones(tmp_path):
    from bayesval.campaign import load_study

    rng = np.random.default_rng(11)
    n = 200
    d = np.stack([rng.beta(3, 80, n), 0.02 + 0.03 * rng.random(n)], axis=-1)[:, None, :]
    ds = xr.Dataset(
        {"d": (("sample", "test_case", "metric"), d), "payload_fraction": ("sample", rng.random(n))},
        coords={"sample": np.arange(n), "test_case": ["TC1"], "metric": ["a", "b"]},
    )
    from bayesval.study.results_json import metric_document

    info = _info(load_study(), metrics={"a": 0.05, "b": 0.03})
    opts = AnalysisOptions(families=("beta", "truncnorm", "uniform", "norm"))
    serial = analyse_campaign(ds, info, tmp_path / "serial", options=opts, workers=0)
    pooled = analyse_campaign(ds, info, tmp_path / "pooled", options=opts, workers=2)
    assert serial["TC1"].decision == pooled["TC1"].decision
    for m in ("a", "b"):
        a, b = (metric_document(c["TC1"].metrics[m]) for c in (serial, pooled))
        for doc in (a, b):  # wall times differ, nothing else may
            doc.pop("seconds")
            for row in doc["likelihood"]["ranking"]:
                row.pop("fit_seconds")
        assert a == b, m
        assert (tmp_path / "pooled" / b["inference_data"]).exists()


# ----- CLI around the study ---------------------------------------------------------------------
def test_demo_moves_a_campaign_of_other_models_aside_and_keeps_a_matching_one(tmp_path):
    import json

    from bayesval.campaign import load_study
    from bayesval.cli.demo import _same_campaign

    folder = tmp_path / "campaign"
    folder.mkdir()
    (folder / "manifest.json").write_text(json.dumps({"fingerprint": "computed-by-other-models"}))
    (folder / "chunk.nc").write_bytes(b"data")
    assert _same_campaign(folder) is False
    moved = [p for p in tmp_path.iterdir() if p.name.startswith("campaign.stale-")]
    assert len(moved) == 1 and (moved[0] / "chunk.nc").read_bytes() == b"data"   # nothing lost
    assert not folder.exists()

    folder.mkdir()
    (folder / "manifest.json").write_text(json.dumps({"fingerprint": load_study(None).fingerprint()}))
    assert _same_campaign(folder) is True and folder.exists()
    assert _same_campaign(tmp_path / "missing") is False


def test_unknown_likelihood_selection_is_a_clear_cli_error(tmp_path):
    from typer.testing import CliRunner

    from bayesval.cli import app

    res = CliRunner().invoke(app, ["demo", "--out", str(tmp_path / "d"), "--samples", "5",
                                   "--select-likelihood", "best"])
    assert res.exit_code == 2
    assert "select" in res.output and "best" in res.output
    assert not (tmp_path / "d" / "campaign").exists()          # rejected before any work


def test_a_ppc_on_too_few_effective_draws_does_not_count(monkeypatch):
    import bayesval.hypothesis as hyp

    real = hyp.parameter_estimation

    def degenerate_for_uniform(y, family, eps, **kw):
        res = real(y, family, eps, **kw)
        if getattr(family, "name", family) == "uniform":
            res.diagnostics.ess_bulk_min = 5.0       # as a collapsed importance resampling would give
        return res

    monkeypatch.setattr(hyp, "parameter_estimation", degenerate_for_uniform)
    y = np.random.default_rng(2).uniform(0.01, 0.05, 300)    # uniform data: its PPC of the mean passes
    opts = AnalysisOptions(families=("uniform", "norm"), eps_scan=False)
    assert 0.1 <= analyse_metric(y, 0.06, AnalysisOptions(families=("uniform",), eps_scan=False),
                                 rng_seed=1).ppc.p_values["mean"] <= 0.9
    lik = analyse_metric(y, 0.06, opts, rng_seed=1).likelihood
    assert lik.family == "norm"
    assert lik.rejected[0].family == "uniform"
    assert f"5 effective posterior draws (< {MIN_PPC_EFFECTIVE_DRAWS})" in lik.rejected[0].reason


def test_prior_sensitivity_enters_the_record_json_and_report_table(tmp_path):
    from bayesval.campaign import load_study
    from bayesval.report import tables
    from bayesval.study.results_json import metric_document

    rng = np.random.default_rng(3)
    n = 200
    d = np.stack([rng.beta(3, 80, n), rng.beta(6, 200, n)], axis=-1)[:, None, :]
    ds = xr.Dataset(
        {"d": (("sample", "test_case", "metric"), d), "payload_fraction": ("sample", rng.random(n))},
        coords={"sample": np.arange(n), "test_case": ["TC1"], "metric": ["a", "b"]},
    )
    info = _info(load_study(), metrics={"a": 0.05, "b": 0.03})
    opts = AnalysisOptions(families=("beta", "truncnorm"), prior_sensitivity=True, eps_scan=False)
    case = analyse_campaign(ds, info, tmp_path, options=opts, workers=0)["TC1"]
    for key in ("a", "b"):
        m = case.metrics[key]
        s = m.thesis.prior_sensitivity
        assert s is not None
        assert s.rows[0].log10_bf01 == pytest.approx(m.model_comparison.log10_bf01, abs=1e-6)
        doc = metric_document(m)["thesis"]["prior_sensitivity"]
        assert len(doc) == 6 and doc[0]["prior"].startswith("thesis's")
        flagged = [n for n in m.notes if n.text.startswith("prior sensitivity")]
        assert bool(flagged) == bool(s.flips)
    table = tables.prior_sensitivity_table(case)
    assert len(table.rows) == 2 and table.columns[2].startswith("thesis's")
    off = analyse_campaign(ds, info, tmp_path / "off", options=AnalysisOptions(families=("beta",),
                                                                              eps_scan=False), workers=0)
    assert off["TC1"].metrics["a"].thesis.prior_sensitivity is None
    assert tables.prior_sensitivity_table(off["TC1"]).rows == []
