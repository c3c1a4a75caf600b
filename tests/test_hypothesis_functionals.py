"""Hypotheses on functionals under one family: parser, shared rules, closed forms, guards, records."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from bayesval.errors import ParameterError
from bayesval.hypothesis import model_comparison, parameter_estimation
from bayesval.hypothesis.decisions import interval_decision, rope_decision
from bayesval.hypothesis.functionals import (
    MIN_SAMPLES,
    Functional,
    H0Probability,
    bayes_factor,
    distribution_quantile,
    family_functional,
    parse_functional,
)
from bayesval.hypothesis.inference import functional_hypothesis
from bayesval.likelihood.families import get_family

DEMO = np.load(Path(__file__).parent / "data" / "demo_d.npz")
PINNED = {"name", "family", "posterior_mean", "hdi", "p_h0", "log10_bf01", "log10_bf01_reason",
          "decision_pe", "decision_mc"}


# ----- parser and the shared rule ------------------------------------------------------------
@pytest.mark.parametrize("text, expected, spelled", [
    ("location", Functional("location"), "location"),
    ("mean", Functional("mean"), "mean"),
    (" Median ", Functional("median", q=0.5), "median"),
    ("quantile:0.95", Functional("quantile", q=0.95), "quantile:0.95"),
    ("coverage", Functional("coverage", c=0.95), "coverage"),
    ("coverage:0.9", Functional("coverage", c=0.9), "coverage:0.9"),
])
def test_parse_functional_round_trips(text, expected, spelled):
    f = parse_functional(text)
    assert f == expected
    assert str(f) == spelled
    assert parse_functional(str(f)) == f


@pytest.mark.parametrize("text", ["foo", "quantile:1.5", "quantile:0", "quantile", "quantile:x",
                                  "mean:0.5", "coverage:1", "coverage:-0.1", ""])
def test_parse_functional_rejects_bad_spellings(text):
    with pytest.raises(ParameterError) as info:
        parse_functional(text, source="study.toml")
    assert info.value.field == "functional" and info.value.source == "study.toml"


def test_h0_regions_and_interval_decision():
    eps = 0.06
    mean, cov = parse_functional("mean"), parse_functional("coverage")
    assert mean.h0_region(eps) == (-math.inf, eps) and cov.h0_region(eps) == (0.95, math.inf)
    assert list(mean.h0(np.array([-0.01, 0.06, 0.0601]), eps)) == [True, True, False]
    assert list(cov.h0(np.array([0.949, 0.95, 1.0]), eps)) == [False, True, True]
    assert cov.h0_text(eps) == "P(d ≤ 0.06) ≥ 0.95"
    # Fig. 2.4 on either side: inside → valid, disjoint → invalid, overlapping → inconclusive
    assert interval_decision((0.96, 0.99), cov.h0_region(eps)) == "valid"
    assert interval_decision((0.80, 0.949), cov.h0_region(eps)) == "invalid"
    assert interval_decision((0.90, 0.97), cov.h0_region(eps)) == "inconclusive"
    assert interval_decision((-0.01, 0.05), mean.h0_region(eps)) == "valid"   # a negative mean is ≤ ε
    for hdi in [(0.01, 0.05), (0.05, 0.07), (0.061, 0.08), (0.0, 0.06)]:   # the thesis's rule unchanged
        assert rope_decision(hdi, eps) == interval_decision(hdi, mean.h0_region(eps))


def test_bayes_factor_bounds_follow_the_draws():
    post = H0Probability.from_draws(np.ones(4000, bool))          # all draws in H0: P ≥ 4000/4001
    assert post.bound == "lower" and post.p0 == pytest.approx(4000 / 4001)
    prior = H0Probability.exact(math.log(0.1), math.log(0.9))
    log10, reason, _, bound = bayes_factor(post, prior)
    assert bound == "lower" and "lower bound" in reason
    assert log10 == pytest.approx(math.log10(4000) - math.log10(0.1 / 0.9))
    both = bayes_factor(post, H0Probability.from_draws(np.zeros(100, bool)))   # prior ≤ …: still ≥
    assert both[3] == "lower"
    undetermined = bayes_factor(post, H0Probability.from_draws(np.ones(100, bool)))
    assert undetermined[0] is None and "not determined" in undetermined[1]


# ----- quantiles of a family by cdf inversion --------------------------------------------------
@pytest.mark.parametrize("name, native", [
    ("norm", {"loc": [0.01, 0.05], "scale": [0.01, 0.002]}),
    ("gamma", {"a": [2.0, 30.0], "loc": [0.0, 0.0], "scale": [0.01, 0.001]}),
    ("beta", {"a": [3.0, 1.2], "b": [80.0, 30.0]}),
    ("skewnorm", {"a": [4.0, -3.0], "loc": [0.02, 0.05], "scale": [0.01, 0.004]}),
    ("laplace_asymmetric", {"kappa": [1.5, 0.4], "loc": [0.02, 0.03], "scale": [0.004, 0.01]}),
    ("triang", {"c": [0.05, 0.5]}),
])
@pytest.mark.parametrize("q", [0.05, 0.5, 0.95])
def test_distribution_quantile_matches_scipy_ppf(name, native, q):
    dist = get_family(name).scipy_dist
    native = {k: np.asarray(v, dtype=float) for k, v in native.items()}
    got = distribution_quantile(dist, q, native, (0.0, 0.05))
    assert np.allclose(got, dist.ppf(q, **native), rtol=1e-9, atol=1e-12)


# ----- closed forms: normal with σ = sd(y) fixed, θ = μ ~ U(0, 1) -------------------------------
def _normal_case(n=200, seed=11):
    y = stats.norm.rvs(0.05, 0.02, size=n, random_state=np.random.default_rng(seed))
    sigma, s = float(np.std(y)), float(np.std(y)) / math.sqrt(n)
    post = stats.truncnorm((0 - y.mean()) / s, (1 - y.mean()) / s, loc=y.mean(), scale=s)
    return y, sigma, s, post


def test_mean_of_normal_is_exact_and_matches_the_truncated_normal_posterior():
    y, _, s, post = _normal_case()
    eps = float(y.mean() + 0.7 * s)
    r = family_functional(y, "norm", "mean", eps, random_seed=1)
    assert r.method == "quadrature" and r.p_h0_bound is None
    p = post.cdf(eps)
    assert r.p_h0 == pytest.approx(p, abs=1e-5)
    assert r.log10_bf01 == pytest.approx(math.log10(p / (1 - p)) - math.log10(eps / (1 - eps)), abs=1e-4)
    assert r.kappa == pytest.approx(1 / (1 + 10 ** -r.log10_bf01))
    assert r.hdi == pytest.approx(tuple(post.interval(0.95)), abs=2e-3 * s + 1e-7)   # symmetric here
    assert r.posterior_mean == pytest.approx(y.mean(), abs=1e-6)


@pytest.mark.parametrize("spec", ["quantile:0.95", "coverage:0.9"])
def test_quantile_and_coverage_of_normal_from_draws_match_closed_form(spec):
    """Q_q = μ + σ z_q ≤ ε and Φ((ε − μ)/σ) ≥ c are both μ ≤ ε − σ z: a truncated-normal probability;
    under the prior μ ~ U(0, 1) its probability is ε − σ z."""
    y, sigma, s, post = _normal_case()
    f = parse_functional(spec)
    z = stats.norm.ppf(f.cdf_level)
    eps = float(y.mean() + sigma * z + 0.5 * s)
    r = family_functional(y, "norm", f, eps, random_seed=3)
    assert r.method == "draws" and r.p_h0_bound is None
    t = eps - sigma * z
    p, p_prior = post.cdf(t), t
    assert abs(r.p_h0 - p) < 4 * math.sqrt(p * (1 - p) / 4000)
    exact_log10 = math.log10(p / (1 - p)) - math.log10(p_prior / (1 - p_prior))
    assert r.log10_bf01_error is not None and r.log10_bf01_error < 0.2
    assert abs(r.log10_bf01 - exact_log10) < 4 * r.log10_bf01_error
    if f.kind == "quantile":      # the posterior of Q is that of μ shifted by σ z
        lo, hi = post.interval(0.95)
        assert r.hdi == pytest.approx((lo + sigma * z, hi + sigma * z), abs=0.25 * s)   # HDI of 4000 draws
        assert r.posterior_mean == pytest.approx(post.mean() + sigma * z, abs=0.1 * s)


def test_quantile_and_coverage_share_h0_at_the_same_level():
    """Q_q(d) ≤ ε ⟺ P(d ≤ ε) ≥ q: the same event, so the same P(H0 | y) and B01 on the same draws."""
    y = DEMO["TC1/rise_time_lat_acc_tractor"]
    a = family_functional(y, "gamma", "quantile:0.95", 0.03, random_seed=5)
    b = family_functional(y, "gamma", "coverage:0.95", 0.03, random_seed=5)
    assert a.p_h0 == b.p_h0 and a.log10_bf01 == b.log10_bf01
    assert a.decision_mc == b.decision_mc


def test_coverage_of_beta_matches_direct_integration_over_theta():
    """Beta with σ = sd(y) fixed: one parameter, so P(F(ε) ≥ c | y) is a 1-D integral of the posterior."""
    rng = np.random.default_rng(2)
    y = stats.beta.rvs(4.0, 120.0, size=300, random_state=rng)
    c = 0.9
    sigma = float(np.std(y))
    theta = np.linspace(1e-4, 0.2, 40001)
    kappa = theta * (1 - theta) / sigma**2 - 1
    ok = kappa > 0
    a, b = theta[ok] * kappa[ok], (1 - theta[ok]) * kappa[ok]
    ll = stats.beta.logpdf(y[:, None], a[None, :], b[None, :]).sum(axis=0)
    w = np.exp(ll - ll.max())

    def p_h0(eps):
        return float(np.sum(w * (stats.beta.cdf(eps, a, b) >= c)) / np.sum(w))

    eps = min(np.linspace(0.03, 0.08, 101), key=lambda e: abs(p_h0(e) - 0.5))   # a value not decided
    p, F = p_h0(eps), stats.beta.cdf(eps, a, b)
    assert 0.2 < p < 0.8
    r = family_functional(y, "beta", f"coverage:{c}", eps, random_seed=7)
    assert abs(r.p_h0 - p) < 4 * math.sqrt(p * (1 - p) / 4000) + 1e-3
    post_mean_F = float(np.sum(w * F) / np.sum(w))
    assert r.posterior_mean == pytest.approx(post_mean_F, abs=3e-3)


def test_location_is_the_thesis_test():
    y = DEMO["TC1/peak_yaw_rate_tractor"]
    r = family_functional(y, "laplace_asymmetric", "location", 0.006, random_seed=0)
    pe = parameter_estimation(y, "laplace_asymmetric", 0.006, random_seed=0)
    mc = model_comparison(y, "laplace_asymmetric", 0.006)
    assert r.method == "quadrature"
    assert r.p_h0 == pytest.approx(pe.p_h0, rel=1e-9, abs=1e-300)
    assert r.hdi == pytest.approx(pe.hdi) and r.decision_pe == pe.decision
    assert r.log10_bf01 == pytest.approx(mc.log10_bf01, rel=1e-9)
    assert r.kappa == pytest.approx(mc.confidence) and r.decision_mc == mc.decision


def test_functionals_mean_the_same_where_the_location_does_not():
    """Asymmetric Laplace: θ_l is the mode; the mean is not, and the mean is tested where it lies."""
    y = DEMO["TC1/peak_low_speed_offtracking"]
    r = family_functional(y, "laplace_asymmetric", "mean", 0.06, random_seed=0)
    assert r.method == "draws"
    assert r.posterior_mean == pytest.approx(y.mean(), rel=0.02)
    assert r.decision_pe == "invalid" and r.decision_mc == "invalid"


def test_demo_offtracking_is_invalid_and_yaw_rate_valid_under_every_functional():
    off, yaw = DEMO["TC1/peak_low_speed_offtracking"], DEMO["TC1/peak_yaw_rate_tractor"]
    for spec in ["mean", "median", "quantile:0.95", "coverage"]:
        bad = family_functional(off, "gumbel_r", spec, 0.06, random_seed=1)
        good = family_functional(yaw, "laplace_asymmetric", spec, 0.06, random_seed=1)
        assert (bad.decision_pe, bad.decision_mc) == ("invalid", "invalid"), spec
        assert (good.decision_pe, good.decision_mc) == ("valid", "valid"), spec
    cov = family_functional(off, "gumbel_r", "coverage", 0.06, random_seed=1)
    assert cov.hdi[1] < 0.1            # under 10 % of the conditions within ε, far from 95 %


def test_cauchy_has_no_mean():
    y = DEMO["TC1/peak_yaw_rate_tractor"]
    with pytest.raises(ParameterError) as info:
        family_functional(y, "cauchy", "mean", 0.06, parameterisation="mean")
    assert info.value.field == "functional" and "cauchy" in info.value.reason


# ----- guards and records ---------------------------------------------------------------------
@pytest.mark.parametrize("family", ["norm", "none", "auto"])
def test_too_few_samples_is_an_error_not_evidence(family):
    with pytest.raises(ParameterError) as info:
        functional_hypothesis([0.01, 0.02, 0.03], "mean", 0.06, family=family)
    assert str(MIN_SAMPLES) in info.value.reason


@pytest.mark.parametrize("family", ["beta", "laplace_asymmetric", "none", "auto"])
@pytest.mark.parametrize("spec", ["mean", "median", "quantile:0.95", "coverage"])
def test_constant_data_are_a_point_mass(family, spec):
    for eps in (0.001, 0.06, 0.5):
        r = functional_hypothesis(np.zeros(40), spec, eps, family=family)
        assert (r.decision_pe, r.decision_mc, r.p_h0, r.method) == ("valid", "valid", 1.0, "point-mass")
        assert r.log10_bf01 is None and "point mass" in r.log10_bf01_reason
    r = functional_hypothesis(np.full(40, 0.2), spec, 0.06, family=family)
    assert (r.decision_pe, r.decision_mc, r.p_h0) == ("invalid", "invalid", 0.0)


def test_record_carries_the_pinned_keys():
    y = DEMO["TC1/peak_yaw_rate_tractor"]
    d = family_functional(y, "norm", "quantile:0.95", 0.06, random_seed=0).to_dict()
    assert PINNED <= set(d)
    assert d["name"] == "quantile:0.95" and d["family"] == "norm"
    assert "families" not in d and "draws" not in d
    import json

    json.dumps(d, allow_nan=False)


@pytest.mark.slow
def test_the_issue_case_location_accepts_what_every_functional_rejects():
    """The first 400 off-tracking samples: 96.75 % above ε = 6 %. The skew normal's location sits at
    min d (κ ≈ 95 %, 'valid' by model comparison when this was written); the mean and the coverage
    are invalid by both approaches, per family, family-free and family-averaged."""
    y = DEMO["TC1/peak_low_speed_offtracking"][:400]
    assert np.mean(y > 0.06) == pytest.approx(0.9675)
    for family in ("skewnorm", "none", "auto"):
        for spec in ("mean", "coverage"):
            r = functional_hypothesis(y, spec, 0.06, family=family, random_seed=0)
            assert (r.decision_pe, r.decision_mc) == ("invalid", "invalid"), (family, spec)


def test_a_probability_from_draws_states_their_effective_sample_size():
    from bayesval.hypothesis.functionals import H0Probability

    p = H0Probability.from_draws(np.ones(4000, dtype=bool), n_eff=2.3)
    assert p.bound == "lower" and p.p0 == pytest.approx(2.3 / 3.3)
    assert "effective sample size 2" in p.describe() and "4000 draws" in p.describe()
    assert "effective" not in H0Probability.from_draws(np.ones(4000, dtype=bool)).describe()
