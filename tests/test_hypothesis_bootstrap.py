"""Family-free inference: the Bayesian bootstrap against independent Dirichlet computations and the
normal approximation, and the binomial coverage test against direct integration."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy import integrate, stats

from bayesval.errors import ParameterError
from bayesval.hypothesis.bootstrap import (
    bayesian_bootstrap,
    beta_hdi,
    bootstrap_functional,
    discrete_hdi,
    quantile_distribution,
)

DEMO = np.load(Path(__file__).parent / "data" / "demo_d.npz")
B = 4000


def _dirichlet_reference(y, q, draws, seed):
    """Weighted mean and weighted inverted-cdf quantile of each Dirichlet(1, …, 1) draw, one by one."""
    w = np.random.default_rng(seed).dirichlet(np.ones(y.size), size=draws)
    order = np.argsort(y)
    ys = y[order]
    means, quants = w @ y, np.empty(draws)
    for i in range(draws):
        cw = np.cumsum(w[i, order])
        quants[i] = ys[np.searchsorted(cw, q * cw[-1])]       # first sorted value with F_w ≥ q
    return means, quants


@pytest.fixture(scope="module")
def skewed():
    return stats.gamma.rvs(2.0, scale=0.01, size=300, random_state=np.random.default_rng(4))


def test_mean_and_quantile_match_an_independent_dirichlet_computation(skewed):
    y, q = skewed, 0.9
    means, quants = _dirichlet_reference(y, q, B, seed=99)
    for spec, ref in (("mean", means), (f"quantile:{q}", quants)):
        eps = float(np.quantile(ref, 0.3))                    # P(H0 | y) ≈ 0.3: not at a bound
        r = bootstrap_functional(y, spec, eps, draws=B, random_seed=1)
        p_ref = float(np.mean(ref <= eps))
        se = math.sqrt(p_ref * (1 - p_ref) / B) * (math.sqrt(2) if spec == "mean" else 1)
        assert abs(r.p_h0 - p_ref) < 4 * se, spec
        assert r.posterior_mean == pytest.approx(ref.mean(), abs=4 * ref.std() / math.sqrt(B))
        assert r.log10_bf01 is None and "no proper prior" in r.log10_bf01_reason
        assert r.kappa == r.p_h0
    draws = bayesian_bootstrap(y, f"quantile:{q}", B, rng=2)            # the exact distribution's draws
    assert stats.ks_2samp(draws, quants).pvalue > 1e-3


def test_quantile_distribution_is_exact():
    """P(J ≤ j) = P(Beta(j, n − j) ≥ q), checked against a large Dirichlet Monte Carlo of J."""
    n, q = 20, 0.75
    pmf = quantile_distribution(n, q)
    assert pmf.sum() == pytest.approx(1.0) and np.all(pmf >= 0)
    w = np.random.default_rng(0).dirichlet(np.ones(n), size=200_000)
    j = np.count_nonzero(np.cumsum(w, axis=1) < q, axis=1)              # 0-based index of the quantile
    freq = np.bincount(j, minlength=n) / j.size
    assert np.max(np.abs(freq - pmf)) < 4 * math.sqrt(0.25 / j.size)


def test_large_n_approaches_the_normal_approximation_of_the_sample_mean():
    y = stats.lognorm.rvs(0.5, scale=0.02, size=20_000, random_state=np.random.default_rng(8))
    sd = math.sqrt(np.sum((y - y.mean()) ** 2) / (y.size * (y.size + 1)))   # sd of Σ w y, w ~ Dir(1)
    for z in (-1.0, 0.5, 1.5):
        eps = float(y.mean() + z * sd)
        r = bootstrap_functional(y, "mean", eps, draws=B, random_seed=3)
        p = stats.norm.cdf(z)
        assert abs(r.p_h0 - p) < 4 * math.sqrt(p * (1 - p) / B) + 0.01


def test_binomial_coverage_matches_direct_integration():
    """B01 of H0: F ≥ c, with the restricted priors U(c, 1) and U(0, c) (the thesis's interval test)."""
    n, k, c, eps = 60, 56, 0.9, 0.05
    y = np.concatenate([np.full(k, 0.01), np.full(n - k, 0.08)]) + np.linspace(0, 1e-3, n)
    r = bootstrap_functional(y, f"coverage:{c}", eps)
    like = lambda F: F**k * (1 - F) ** (n - k)  # noqa: E731
    z0, z1 = integrate.quad(like, c, 1)[0], integrate.quad(like, 0, c)[0]
    assert r.method == "binomial"
    assert r.p_h0 == pytest.approx(z0 / (z0 + z1), rel=1e-8)
    assert r.log10_bf01 == pytest.approx(math.log10((z0 / (1 - c)) / (z1 / c)), abs=1e-8)
    assert r.model_prior_p_h0 == pytest.approx(1 - c)
    assert r.posterior_mean == pytest.approx((k + 1) / (n + 2))


def test_binomial_coverage_stays_finite_in_the_extreme():
    y = DEMO["TC1/peak_low_speed_offtracking"]                # 18 of 1000 samples within 6 %
    r = bootstrap_functional(y, "coverage", 0.06)
    assert r.log10_bf01 is not None and -2000 < r.log10_bf01 < -1000
    assert r.decision_pe == r.decision_mc == "invalid"
    assert r.hdi[1] < 0.05


@pytest.mark.parametrize("a, b", [(3.0, 40.0), (95.0, 7.0), (1.0, 30.0), (300.0, 1.0)])
def test_beta_hdi_is_the_shortest_interval(a, b):
    lo, hi = beta_hdi(a, b, 0.95)
    dist = stats.beta(a, b)
    assert dist.cdf(hi) - dist.cdf(lo) == pytest.approx(0.95, abs=1e-8)
    if a > 1 and b > 1:
        assert dist.pdf(lo) == pytest.approx(dist.pdf(hi), rel=1e-4)
    else:
        assert lo == 0.0 or hi == 1.0


def test_discrete_hdi_holds_the_mass_and_is_shortest():
    rng = np.random.default_rng(1)
    v = np.sort(rng.random(30))
    pmf = rng.random(30)
    pmf /= pmf.sum()
    lo, hi = discrete_hdi(v, pmf, 0.8)
    inside = (v >= lo) & (v <= hi)
    assert pmf[inside].sum() >= 0.8 - 1e-12
    widths = [v[e] - v[i] for i in range(30) for e in range(i, 30) if pmf[i:e + 1].sum() >= 0.8 - 1e-12]
    assert hi - lo == pytest.approx(min(widths))


def test_demo_datasets():
    off, yaw = DEMO["TC1/peak_low_speed_offtracking"], DEMO["TC1/peak_yaw_rate_tractor"]
    for spec in ["mean", "median", "quantile:0.95", "coverage"]:
        bad = bootstrap_functional(off, spec, 0.06, random_seed=0)
        good = bootstrap_functional(yaw, spec, 0.06, random_seed=0)
        assert (bad.decision_pe, bad.decision_mc) == ("invalid", "invalid"), spec
        assert (good.decision_pe, good.decision_mc) == ("valid", "valid"), spec
        assert bad.family == good.family == "none"


def test_location_needs_a_family():
    with pytest.raises(ParameterError) as info:
        bootstrap_functional(DEMO["TC1/peak_yaw_rate_tractor"], "location", 0.06)
    assert info.value.field == "functional"


def test_seeded_and_reproducible(skewed):
    a = bootstrap_functional(skewed, "mean", 0.02, random_seed=5)
    b = bootstrap_functional(skewed, "mean", 0.02, random_seed=5)
    assert np.array_equal(a.draws, b.draws) and a.hdi == b.hdi
