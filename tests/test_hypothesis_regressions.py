"""Regression cases of the exact inference, each against an independent dense quadrature
(``reference_quadrature.py``, written from the densities alone) or a closed property.

Campaign data: the default study's datasets of d (``tests/data/demo_d.npz``); the families the
cases name are applied whatever family the study would select. Synthetic data have fixed seeds.

* asymmetric Laplace, TC1 peak tractor yaw rate: κ → 50 under H1 (the former error estimate, two
  Gauss–Hermite orders both too low, was 0.05 for an error of 0.25);
* skew normal, TC2 peak yaw rate, and synthetic skew-normal data: α piled against ±20;
* asymmetric Laplace, TC1 rise time: a kink at every data point inside the HDI;
* asymmetric Laplace, TC1 off-tracking: multimodal, the decision on a knife edge;
* the model-index mode on a beta dataset and on TC1 off-tracking: chains that never mix;
* exponnorm: skipped while its log-density cancels catastrophically as ν/σ → 0.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import reference_quadrature as ref
from scipy import stats

from bayesval.hypothesis import DatasetEvidence, model_comparison, parameter_estimation
from bayesval.likelihood.families import get_family

DEMO = np.load(Path(__file__).parent / "data" / "demo_d.npz")
pytestmark = pytest.mark.slow


def _within(value: float, reference: float, error: float, slack: float = 0.0) -> bool:
    return abs(value - reference) <= error + slack


def _al(y):
    fam = get_family("laplace_asymmetric")
    scale = fam.nuisance_priors(y)["b"].scale
    return fam, (lambda mu: ref.al_log_m(y, mu, scale))


def _sn(y):
    fam = get_family("skewnorm")
    scale = fam.nuisance_priors(y)["sigma"].scale
    return fam, (lambda mu: ref.sn_log_m(y, mu, scale))


def test_asymmetric_laplace_tc1_peak_yaw_rate():
    y = DEMO["TC1/peak_yaw_rate_tractor"]
    fam, log_m = _al(y)
    ev = DatasetEvidence(y, fam)
    mc = model_comparison(y, fam, 0.06, evidence=ev)
    pe = parameter_estimation(y, fam, 0.06, random_seed=0, evidence=ev)
    expected = ref.log10_bf01(log_m, y, 0.06)
    assert _within(mc.log10_bf01, expected, mc.log10_bf01_error), (mc.log10_bf01, mc.log10_bf01_error,
                                                                   expected)
    assert mc.numerical == "ok" and mc.decision == "valid" and not mc.warnings
    lo, hi = ref.unimodal_hdi(log_m, y, 0.0, 1.0, 0.95)
    slack = 1e-6 * (hi - lo)                          # the reference's own grid
    assert _within(pe.hdi[0], lo, pe.hdi_mcse[0], slack) and _within(pe.hdi[1], hi, pe.hdi_mcse[1], slack)
    assert pe.decision == "valid" and pe.numerical == "ok" and not pe.knife_edge


def test_skew_normal_tc2_peak_yaw_rate():
    y = DEMO["TC2/peak_yaw_rate_tractor"]
    fam, log_m = _sn(y)
    mc = model_comparison(y, fam, 0.06)
    # H0's mass hugs ε from below (α → +20 there); H1's bulk lies near 0.2307
    expected = ref.smooth_log10_bf01(log_m, 0.06, ((0.05, 0.06, "b"), (0.2302, 0.2313)), pieces=6)
    assert _within(mc.log10_bf01, expected, mc.log10_bf01_error), (mc.log10_bf01, mc.log10_bf01_error,
                                                                   expected)
    assert mc.decision == "invalid" and mc.numerical == "ok"


def test_synthetic_skew_normal_with_alpha_against_its_bound():
    """|SN(4, 0.01, 0.01)|, n = 300: under H1 (θ > 0.05, above nearly all data) α piles at −20."""
    y = np.abs(stats.skewnorm.rvs(4.0, loc=0.01, scale=0.01, size=300, random_state=np.random.default_rng(2)))
    fam, log_m = _sn(y)
    mc = model_comparison(y, fam, 0.05)
    expected = ref.smooth_log10_bf01(log_m, 0.05, ((0.0, 0.03, "m", 0.0105), (0.05, 0.055, "a")), pieces=8)
    assert _within(mc.log10_bf01, expected, mc.log10_bf01_error), (mc.log10_bf01, mc.log10_bf01_error,
                                                                   expected)
    assert mc.log10_bf01_error < 0.01 and mc.decision == "valid"


def test_asymmetric_laplace_tc1_rise_time_hdi_resolves_its_kinks():
    """The posterior of μ piles against θ = 0 and has a kink at every data point inside the HDI."""
    y = DEMO["TC1/rise_time_lat_acc_tractor"]
    fam, log_m = _al(y)
    pe = parameter_estimation(y, fam, 0.03, random_seed=0)
    lo, hi = ref.unimodal_hdi(log_m, y, 0.0, 1.0, 0.95)
    assert lo == 0.0 and pe.hdi[0] == 0.0
    assert _within(pe.hdi[1], hi, pe.hdi_mcse[1], 1e-6 * hi), (pe.hdi, pe.hdi_mcse, hi)
    assert pe.posterior_mean == pytest.approx(ref.posterior_mean(log_m, y), rel=1e-4)   # was off by 24 %
    assert pe.decision == "valid" and pe.numerical == "ok"


def test_asymmetric_laplace_tc1_offtracking_shortest_interval():
    y = DEMO["TC1/peak_low_speed_offtracking"]
    fam, log_m = _al(y)
    pe = parameter_estimation(y, fam, 0.06, random_seed=0)
    x, _, cdf = ref.posterior_grid(log_m, y, pieces=600, per_piece=8)
    lo, hi = ref.shortest(x, cdf, 0.95)
    step = float(np.max(np.diff(x)))                  # the reference's resolution
    assert _within(pe.hdi[0], lo, pe.hdi_mcse[0], step) and _within(pe.hdi[1], hi, pe.hdi_mcse[1], step)
    # P(θ > ε | y) > 95 %: a 95 % interval wholly above ε exists, the shortest one does not lie there
    assert 1.0 - np.interp(0.06, x, cdf) > 0.95
    assert pe.decision == "inconclusive" and pe.knife_edge


@pytest.mark.parametrize("case", ["beta mean 0.055", "TC1/peak_low_speed_offtracking"])
def test_model_index_does_not_claim_a_bound_its_chains_cannot_support(case):
    """Under the asymmetric Laplace the index rarely leaves its starting model: the former code
    reported 'B01 < 1/4000, invalid' for both (the exact values are +24.3 and −0.17)."""
    if case.startswith("beta"):
        y = stats.beta.rvs(5.5, 94.5, size=1000, random_state=np.random.default_rng(7))   # mean 0.055
    else:
        y = DEMO[case]
    exact = model_comparison(y, "laplace_asymmetric", 0.06)
    mi = model_comparison(y, "laplace_asymmetric", 0.06, method="model-index", draws=200, tune=200, chains=2,
                          random_seed=3)
    if mi.numerical == "failed":
        assert mi.decision == "inconclusive" and mi.bf01_bound is None
        assert "method='default'" in mi.numerical_reason
        assert mi.diagnostics.switches is not None
    else:                                             # it mixed: then it must agree with the exact value
        assert mi.diagnostics.rhat_max <= 1.01 and mi.diagnostics.switches >= 10
        if mi.bf01_bound is None:
            assert abs(mi.log10_bf01 - exact.log10_bf01) <= mi.log10_bf01_error + 0.25
        else:
            assert (mi.log10_bf01 > 0) == (exact.log10_bf01 > 0)
    assert not (mi.decision == "invalid" and exact.decision != "invalid")


def _exponnorm_cancels() -> bool:
    """Whether exponnorm's log-likelihood still loses the normal limit ν/σ → 0 to cancellation."""
    fam = get_family("exponnorm")
    y = np.random.default_rng(0).normal(0.03, 0.004, 300)
    ll = fam.loglike(y, 0.03, {"sigma": 0.004, "nu": 4e-11})
    return not abs(ll - stats.norm.logpdf(y, 0.03, 0.004).sum()) < 1e-3


@pytest.mark.skipif(_exponnorm_cancels(), reason="exponnorm's log-density still cancels as ν/σ → 0 (false "
                    "maxima); this case waits for the fixed density")
def test_exponnorm_near_its_normal_limit():
    """Nearly normal data (ν ≪ σ): the region where the former density gave false maxima."""
    rng = np.random.default_rng(5)
    y = rng.normal(0.03, 0.004, 300) + rng.exponential(2e-4, 300)
    fam = get_family("exponnorm")
    scale = fam.nuisance_priors(y)["sigma"].scale
    mc = model_comparison(y, fam, 0.031)
    expected = ref.smooth_log10_bf01(lambda mu: ref.emg_log_m(y, mu, scale), 0.031,
                                     ((0.0, 0.031, "b"), (0.031, 0.037)), pieces=24)
    if mc.numerical == "ok":
        assert _within(mc.log10_bf01, expected, mc.log10_bf01_error), (mc.log10_bf01, expected)
    else:
        assert mc.decision == "inconclusive"
