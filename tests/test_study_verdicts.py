"""Verdicts a careful engineer would sign, on the counter-examples of the location-parameter test.

* the packaged study with 400 samples: the TC1 off-tracking has 96.75 % of its samples above ε = 6 %,
  and the thesis's rule accepted it through a degenerate skew-normal fit (shape ≈ 1.8·10¹⁰, location
  = min d);
* a step-steer study: the TC1 settling time of the tractor's yaw rate has a mean d of 22 % and 83 % of
  its samples above ε = 10 %;
* the example plug-in reference validated against itself: d ≡ 0, a perfect model, must pass.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bayesval.study import AnalysisOptions, analyse_metric
from bayesval.study.decide import fill_record
from bayesval.study.records import DataSummary, MetricRecord

DATA = Path(__file__).parent / "data"
CASES = np.load(DATA / "counter_examples_d.npz")


def decide(y: np.ndarray, eps: float, options: AnalysisOptions) -> MetricRecord:
    summary = DataSummary.of(y, np.ones(y.size, bool))
    record = MetricRecord("TC1", "m", "m", eps, summary, rule=options.rule, d=y)
    fill_record(record, analyse_metric(y, eps, options, rng_seed=7), options)
    return record


@pytest.mark.slow
@pytest.mark.parametrize("key, eps", [("thesis400/TC1/peak_low_speed_offtracking", 0.06),
                                      ("step_steer/TC1/settling_time_yaw_rate_tractor", 0.10)])
def test_mostly_outside_the_limit_is_never_valid(key, eps):
    y = CASES[key]
    assert np.mean(y > eps) > 0.8
    default = decide(y, eps, AnalysisOptions())
    assert default.decision("parameter_estimation") == default.decision("model_comparison") == "invalid"
    assert default.guard.agrees and default.included
    for f in (default.decisive, *default.beside):          # family-free and family-averaged alike
        assert f.decision_pe == f.decision_mc == "invalid"
    thesis = decide(y, eps, AnalysisOptions.thesis())
    if "valid" in (thesis.decision("parameter_estimation"), thesis.decision("model_comparison")):
        assert not thesis.guard.agrees                     # never "valid" without the guard saying why
        assert thesis.warnings[0].step == "guard" and thesis.warnings[0].affects_decision


@pytest.mark.slow
def test_the_thesis_rule_no_longer_stands_on_a_degenerate_fit():
    y = CASES["thesis400/TC1/peak_low_speed_offtracking"]
    record = decide(y, 0.06, AnalysisOptions.thesis())
    assert record.likelihood.family != "skewnorm"
    assert any(r.family == "skewnorm" and "degenerate" in r.reason for r in record.likelihood.rejected)


def test_a_perfect_model_passes():
    y = np.zeros(200)
    record = decide(y, 0.06, AnalysisOptions())
    assert record.decision("parameter_estimation") == record.decision("model_comparison") == "valid"
    assert record.guard.agrees and record.guard.share_within_eps == 1.0


@pytest.mark.slow
def test_the_plug_in_reference_against_itself_accepts_tc1(tmp_path):
    from bayesval.study import run_study

    study = Path(__file__).resolve().parents[1] / "examples" / "custom_reference_study.toml"
    result = run_study(study, tmp_path / "out", samples=40, workers=0, analysis_workers=0, report=False)
    tc1 = result.test_cases["TC1"]
    assert all(np.all(m.d == 0) for m in tc1.metrics.values())
    assert tc1.decision == {"parameter_estimation": "accepted", "model_comparison": "accepted"}
