"""Samples on which only the abstract model gives no value count against it (study/decide.py):
a model that diverges, or whose free response does not decay, where the reference runs is not valid
there; excluding those samples would let the others accept it."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr
from scipy import stats

from bayesval.campaign.differences import FLAG_NONFINITE_ABS, FLAG_NONFINITE_REF, FLAG_OUTSIDE_VALIDITY
from bayesval.hypothesis.functionals import parse_functional
from bayesval.study import AnalysisOptions, StudyInfo, analyse_campaign
from bayesval.study.analyse import abstract_only_failures
from bayesval.study.decide import abstract_failures
from bayesval.study.records import AbstractFailures, DataSummary, MetricRecord
from bayesval.study.results_json import metric_document


@pytest.mark.parametrize(("n_failed", "n_usable", "functional", "expected"), [
    (300, 0, "coverage", "invalid"),
    (15, 85, "coverage", "invalid"),        # 15 % failing against 1 - c = 5 %
    (6, 94, "coverage", "inconclusive"),    # 6 %: not enough to rule the 5 % out
    (60, 40, "median", "invalid"),
    (45, 55, "median", "inconclusive"),
    (30, 70, "quantile:0.9", "invalid"),
    (5, 95, "mean", "inconclusive"),        # the mean is undefined, not shown to be above ε
    (100, 0, "mean", "invalid"),
    (3, 0, "coverage", "inconclusive"),     # fewer than min_samples: too few to say
])
def test_the_cap_follows_the_functionals_cdf_level(n_failed, n_usable, functional, expected):
    cap = abstract_failures(n_failed, n_usable, parse_functional(functional), min_samples=10)
    assert cap.decision == expected and cap.n == n_failed and cap.n_defined == n_failed + n_usable
    assert f"{n_failed} of the {n_failed + n_usable} samples" in cap.reason


def test_the_invalid_cap_is_the_beta_posterior_of_the_failure_share():
    f = parse_functional("coverage")
    level = 1 - f.c
    # find the smallest failure count of 200 whose Beta posterior puts 95 % above 1 - c, independently
    n = 200
    first = next(k for k in range(n) if stats.beta(k + 1, n - k + 1).sf(level) >= 0.95)
    assert abstract_failures(first, n - first, f, 10).decision == "invalid"
    assert abstract_failures(first - 1, n - first + 1, f, 10).decision == "inconclusive"


def test_no_failures_no_cap():
    assert abstract_failures(0, 100, parse_functional("coverage"), 10) is None


def _record(decision_pe: str, cap: str | None) -> MetricRecord:
    from types import SimpleNamespace

    r = MetricRecord("TC1", "m", "m", 0.05, DataSummary.of(np.full(50, 0.01), np.ones(50, bool)))
    r.decisive = SimpleNamespace(decision_pe=decision_pe, decision_mc=decision_pe)
    if cap is not None:
        r.abstract_failures = AbstractFailures(5, 55, cap, "because")
    return r


@pytest.mark.parametrize(("found", "cap", "expected"), [
    ("valid", None, "valid"), ("valid", "inconclusive", "inconclusive"), ("valid", "invalid", "invalid"),
    ("inconclusive", "inconclusive", "inconclusive"), ("inconclusive", "invalid", "invalid"),
    ("invalid", "inconclusive", "invalid"),
])
def test_a_record_decision_is_capped(found, cap, expected):
    r = _record(found, cap)
    assert r.decision("parameter_estimation") == expected == r.decision("model_comparison")


def _campaign(flags_col: np.ndarray, d_col: np.ndarray) -> xr.Dataset:
    n = d_col.size
    return xr.Dataset(
        {"d": (("sample", "test_case", "metric"), d_col[:, None, None]),
         "flags": (("sample", "test_case", "metric"), flags_col.astype(np.int8)[:, None, None]),
         "payload_fraction": ("sample", np.linspace(0, 1, n))},
        coords={"sample": np.arange(n), "test_case": ["TC1"], "metric": ["m"]})


def test_only_abstract_failures_inside_the_validity_envelope_count():
    flags = np.array([0, FLAG_NONFINITE_ABS, FLAG_NONFINITE_ABS | FLAG_NONFINITE_REF,
                      FLAG_NONFINITE_ABS | FLAG_OUTSIDE_VALIDITY, FLAG_NONFINITE_ABS, FLAG_NONFINITE_REF])
    d = np.where(flags == 0, 0.01, np.nan)
    assert abstract_only_failures(_campaign(flags, d), "TC1", "m") == 2


def _info(metric_eps: float) -> StudyInfo:
    from bayesval.campaign import load_study

    info = StudyInfo.from_study(load_study())
    return StudyInfo(**{**info.__dict__, "test_cases": {"TC1": {}}, "metrics": {"m": metric_eps}})


def test_an_abstract_model_failing_everywhere_is_invalid_not_excluded(tmp_path):
    n = 40
    flags = np.full(n, FLAG_NONFINITE_ABS)
    cases = analyse_campaign(_campaign(flags, np.full(n, np.nan)), _info(0.05), tmp_path, workers=0)
    m = cases["TC1"].metrics["m"]
    assert m.included and m.exclusion_reason is None
    assert m.decision("parameter_estimation") == "invalid" == m.decision("model_comparison")
    assert cases["TC1"].decision == {"parameter_estimation": "rejected", "model_comparison": "rejected"}
    assert "rejected by m" in cases["TC1"].verdict
    doc = metric_document(m)
    assert doc["abstract_failures"]["n"] == n and doc["decision"]["parameter_estimation"] == "invalid"


def test_failures_turn_an_acceptance_on_the_other_samples_into_invalid(tmp_path):
    """200 samples all well within ε would be accepted; 40 more where only the abstract model failed
    (20 %, against 1 - c = 5 %) make it invalid."""
    rng = np.random.default_rng(3)
    d = np.concatenate([rng.uniform(0.001, 0.01, 200), np.full(40, np.nan)])
    flags = np.concatenate([np.zeros(200, int), np.full(40, FLAG_NONFINITE_ABS)])
    options = AnalysisOptions(eps_scan=False)
    alone = analyse_campaign(_campaign(np.zeros(200, int), d[:200]), _info(0.05), tmp_path / "a",
                             options=options, workers=0)
    assert alone["TC1"].metrics["m"].decision("parameter_estimation") == "valid"
    both = analyse_campaign(_campaign(flags, d), _info(0.05), tmp_path / "b", options=options, workers=0)
    m = both["TC1"].metrics["m"]
    assert m.data.n == 200 and m.abstract_failures.n == 40
    assert m.decision("parameter_estimation") == "invalid"
    assert any("no value on 40 of the 240" in str(n) and n.affects_decision for n in m.notes)
