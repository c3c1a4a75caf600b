"""Hypothesis tests against closed forms: Normal likelihood with known σ and θ ~ U(0, 1).

The posterior of θ is then N(ȳ, σ/√n) truncated to [0, 1], so the HDI, P(θ ≤ ε | y) and
B01 = [P(θ ≤ ε | y)/ε] / [P(θ > ε | y)/(1 − ε)] (Eq. 2.8 with the uniform priors of Eq. 4.5)
have closed forms, at any strength of evidence (log-space normal tails).
"""

from __future__ import annotations

import math

import arviz as az
import numpy as np
import pytest
from scipy import special, stats

from bayesval.errors import ParameterError
from bayesval.hypothesis import model_comparison, model_comparison_scan, parameter_estimation
from bayesval.hypothesis.parameter_estimation import hdi_mcse, hdi_of_draws
from bayesval.likelihood.base import Family


class KnownSigmaNormal(Family):
    """N(θ, σ) with σ fixed by the test (not computed from the data): the closed-form case."""

    name = "test_norm_known_sigma"
    scipy_dist = stats.norm
    location = "mu"
    location_doc = "θ_l = μ; σ known"

    def __init__(self, sigma: float) -> None:
        self.sigma = sigma

    def fit(self, y):  # pragma: no cover  (not needed here)
        raise NotImplementedError

    def constants(self, y):
        return {"sigma": self.sigma}

    def nuisance_priors(self, y):
        return {}

    def native(self, theta, nuisance, constants, parameterisation="location"):
        theta = np.asarray(theta, dtype=float)
        return {"loc": theta, "scale": np.full_like(theta, constants["sigma"])}

    def pymc_dist(self, name, theta, nuisance, constants, parameterisation="location", observed=None):
        import pymc as pm

        return pm.Normal(name, mu=theta, sigma=float(constants["sigma"]), observed=observed)


def _log_phi_diff(a: float, b: float) -> float:
    """ln(Φ(b) − Φ(a)) for a < b, stable in both tails."""
    if a > 0:
        a, b = -b, -a
    lb, la = special.log_ndtr(b), special.log_ndtr(a)
    return float(lb + np.log1p(-np.exp(la - lb)))


def closed_form(ybar: float, s: float, eps: float):
    """(log10 B01, P(θ ≤ ε | y)) for the truncated-normal posterior N(ybar, s) on [0, 1]."""
    l0 = _log_phi_diff(-ybar / s, (eps - ybar) / s)
    l1 = _log_phi_diff((eps - ybar) / s, (1 - ybar) / s)
    log10_bf = (l0 - math.log(eps) - l1 + math.log1p(-eps)) / math.log(10)
    p_h0 = math.exp(l0 - np.logaddexp(l0, l1))
    return log10_bf, p_h0


def closed_form_hdi(ybar: float, s: float, prob: float):
    """HDI of N(ybar, s) truncated to [0, 1] (ybar inside, upper bound 1 far away)."""
    z = stats.norm.cdf(1, ybar, s) - stats.norm.cdf(0, ybar, s)
    c = s * stats.norm.ppf(0.5 + 0.5 * prob * z)
    if ybar - c >= 0:
        return ybar - c, ybar + c
    f0 = stats.norm.cdf(0, ybar, s)
    return 0.0, float(stats.norm.ppf(f0 + prob * z, ybar, s))


def data(ybar: float, sigma: float, n: int, seed: int = 0) -> np.ndarray:
    """n values with sample mean exactly ``ybar`` (so the closed form uses the known ȳ)."""
    x = np.random.default_rng(seed).normal(0.0, sigma, n)
    return x - x.mean() + ybar


SIGMA, N = 0.05, 1000
S = SIGMA / math.sqrt(N)


@pytest.mark.parametrize("ybar, eps", [
    (0.030, 0.06),     # strongly for H0
    (0.058, 0.06),     # moderate
    (0.0605, 0.06),    # anecdotal, near ε
    (0.070, 0.06),     # for H1
    (0.200, 0.06),     # log10 B01 ≈ −1600
    (0.005, 0.12),     # log10 B01 ≈ +... (mass at the lower bound), strong for H0
    (0.004, 0.20),     # H1 tail extremely far: log10 B01 in the thousands
])
def test_log10_bf01_matches_truncated_normal(ybar, eps):
    fam = KnownSigmaNormal(SIGMA)
    expected, _ = closed_form(ybar, S, eps)
    r = model_comparison(data(ybar, SIGMA, N), fam, eps)
    assert abs(r.log10_bf01 - expected) <= 0.02
    assert r.log10_bf01_error < 0.02
    assert math.isfinite(r.log10_bf01)
    if abs(expected) > 300:
        assert r.bf01 is None                       # B01 itself does not fit a float
    else:
        assert r.bf01 == pytest.approx(10 ** r.log10_bf01)


@pytest.mark.parametrize("ybar", [0.030, 0.0605, 0.200])
def test_eps_scan_matches_the_closed_form_and_separate_calls(ybar):
    fam = KnownSigmaNormal(SIGMA)
    y = data(ybar, SIGMA, N)
    grid = [0.015, 0.03, 0.045, 0.06, 0.09, 0.12, 0.24]
    scan = model_comparison_scan(y, fam, list(reversed(grid)))     # any order in, ascending out
    assert [r.eps for r in scan] == grid
    for r in scan:
        assert r.log10_bf01 == pytest.approx(closed_form(ybar, S, r.eps)[0], abs=0.02)
        single = model_comparison(y, fam, r.eps)
        assert r.log10_bf01 == pytest.approx(single.log10_bf01, abs=max(2e-3, 3 * r.log10_bf01_error))
        assert r.decision == single.decision


def test_eps_scan_of_a_family_with_nuisance_matches_separate_calls():
    from bayesval.likelihood.families import get_family

    fam = get_family("laplace_asymmetric")
    y = np.abs(stats.laplace_asymmetric.rvs(1.3, loc=0.03, scale=0.008, size=300,
                                            random_state=np.random.default_rng(6)))
    grid = [0.02, 0.028, 0.033, 0.05]
    for r in model_comparison_scan(y, fam, grid):
        single = model_comparison(y, fam, r.eps)
        tol = 3 * (r.log10_bf01_error + single.log10_bf01_error) + 1e-3
        assert r.log10_bf01 == pytest.approx(single.log10_bf01, abs=tol), r.eps


def test_extreme_evidence_reaches_thousands():
    """The parametrised cases cover |log10 B01| up to ≥ 1000 on both sides."""
    vals = [closed_form(yb, S, e)[0] for yb, e in [(0.2, 0.06), (0.004, 0.2)]]
    assert min(vals) < -1000 and max(vals) > 1000


@pytest.mark.parametrize("ybar, eps", [(0.030, 0.06), (0.0595, 0.06), (0.0025, 0.06)])
def test_quadrature_hdi_and_p_h0_match_closed_form(ybar, eps):
    fam = KnownSigmaNormal(SIGMA)
    r = parameter_estimation(data(ybar, SIGMA, N), fam, eps, random_seed=1)
    assert r.method == "quadrature"
    lo, hi = closed_form_hdi(ybar, S, 0.95)
    assert r.hdi[0] == pytest.approx(lo, abs=1e-3 * S)
    assert r.hdi[1] == pytest.approx(hi, abs=1e-3 * S)
    _, p_h0 = closed_form(ybar, S, eps)
    assert r.p_h0 == pytest.approx(p_h0, rel=1e-6, abs=1e-12)
    # the iid draws stored for the PPC follow the same posterior: their HDI within MC error
    th = r.idata.posterior["theta"].values
    se = hdi_mcse(th, 0.95)[1]
    assert abs(hdi_of_draws(th, 0.95)[1] - hi) < 4 * se


def test_rope_decisions_follow_fig_2_4():
    fam = KnownSigmaNormal(SIGMA)
    assert parameter_estimation(data(0.03, SIGMA, N), fam, 0.06).decision == "valid"
    assert parameter_estimation(data(0.06, SIGMA, N), fam, 0.06).decision == "inconclusive"
    assert parameter_estimation(data(0.09, SIGMA, N), fam, 0.06).decision == "invalid"


def test_hdi_of_draws_equals_arviz_hdi():
    rng = np.random.default_rng(3)
    for draws in (rng.gamma(2.0, 1.0, 4001), rng.normal(size=1000), rng.beta(0.5, 3, 777)):
        assert hdi_of_draws(draws, 0.95) == pytest.approx(tuple(az.hdi(draws, hdi_prob=0.95)), abs=0)


def test_hdi_mcse_matches_replicate_spread():
    """Batch-means MCSE of the HDI bounds ≈ the sd of the bounds over independent replicates."""
    rng = np.random.default_rng(4)
    reps = np.array([hdi_of_draws(rng.normal(size=4000), 0.95) for _ in range(400)])
    spread = reps.std(axis=0)           # ± 3.5 % (400 replicates)
    est = np.mean([hdi_mcse(rng.normal(size=(4, 1000)), 0.95) for _ in range(100)], axis=0)
    assert est == pytest.approx(spread, rel=0.2)


def test_beta_log10_bf01_matches_brute_force_quadrature():
    from scipy import integrate

    from bayesval.likelihood.families import get_family

    fam = get_family("beta")
    y = np.random.default_rng(5).beta(3.0, 80.0, 400)           # mean ≈ 0.036, sd ≈ 0.02
    for eps in (0.035, 0.038, 0.045):
        c = fam.constants(y)
        mode = float(np.mean(y))
        ref = fam.loglike(y, mode, {}, c)
        f = lambda t, c=c, ref=ref: float(np.exp(fam.loglike(y, t, {}, c) - ref))  # noqa: E731
        pts = [mode + k * 0.002 for k in range(-5, 6)]
        z0 = integrate.quad(f, 1e-9, eps, points=[p for p in pts if 0 < p < eps], limit=500, epsabs=0)[0]
        z1 = integrate.quad(f, eps, 1 - 1e-9, points=[p for p in pts if eps < p < 1], limit=500,
                            epsabs=0)[0]
        expected = math.log10(z0 / eps) - math.log10(z1 / (1 - eps))
        assert model_comparison(y, fam, eps).log10_bf01 == pytest.approx(expected, abs=0.05)


def _al_brute_force_log10_bf01(y, eps, priors):
    """3-D tensor-product trapezoid over (μ, ln b, κ) with the asymmetric-Laplace likelihood
    ln L = n ln(b/(κ + 1/κ)) − b(κ S₊(μ) + S₋(μ)/κ), S± the sums of positive/negative residuals."""
    n = y.size
    ys = np.sort(y)
    csum = np.concatenate([[0.0], np.cumsum(ys)])

    def sums(mu):
        k = np.searchsorted(ys, mu)
        s_minus = k * mu - csum[k]
        s_plus = (csum[-1] - csum[k]) - (n - k) * mu
        return s_plus, s_minus

    sd = float(np.std(y))
    logb = np.linspace(np.log(0.3 / sd), np.log(30 / sd), 240)
    kap = np.linspace(0.05, 6.0, 300)
    B, K = np.meshgrid(np.exp(logb), kap, indexing="ij")
    lp_nuis = priors["b"].logpdf(B) + priors["kappa"].logpdf(K) + np.log(B)    # d b = b d ln b

    def log_m(mu):
        sp, sm = sums(mu)
        ll = n * np.log(B / (K + 1 / K)) - B * (K * sp + sm / K) + lp_nuis
        mx = ll.max()
        inner = np.trapezoid(np.trapezoid(np.exp(ll - mx), kap, axis=1), logb)
        return mx + np.log(inner)

    def log_z(a, b, npts):
        mus = np.linspace(a, b, npts)
        v = np.array([log_m(m) for m in mus])
        mx = v.max()
        return mx + np.log(np.trapezoid(np.exp(v - mx), mus))

    lo_bulk = max(0.0, np.quantile(y, 0.01) - 0.02)
    z0 = log_z(max(lo_bulk, 0.0), eps, 700) if lo_bulk < eps else -np.inf
    z1 = log_z(eps, min(1.0, np.quantile(y, 0.99) + 0.05), 700)
    return (z0 - math.log(eps) - z1 + math.log1p(-eps)) / math.log(10)


def test_asymmetric_laplace_log10_bf01_matches_brute_force_quadrature():
    from bayesval.likelihood.families import get_family

    fam = get_family("laplace_asymmetric")
    rng = np.random.default_rng(6)
    y = np.abs(stats.laplace_asymmetric.rvs(1.3, loc=0.03, scale=0.008, size=150, random_state=rng))
    # the closed-form residual sums reproduce the family's own log-likelihood
    pri = fam.nuisance_priors(y)
    ll = fam.loglike(y, 0.031, {"b": 120.0, "kappa": 1.2})
    sp, sm = np.clip(y - 0.031, 0, None).sum(), np.clip(0.031 - y, 0, None).sum()
    assert ll == pytest.approx(y.size * np.log(120 / (1.2 + 1 / 1.2)) - 120 * (1.2 * sp + sm / 1.2))
    for eps in (0.028, 0.033):
        expected = _al_brute_force_log10_bf01(y, eps, pri)
        got = model_comparison(y, fam, eps).log10_bf01
        assert got == pytest.approx(expected, abs=0.05), (eps, got, expected)


def test_bad_inputs_name_the_field():
    fam = KnownSigmaNormal(SIGMA)
    with pytest.raises(ParameterError, match="eps"):
        model_comparison(data(0.03, SIGMA, 50), fam, 1.5)
    with pytest.raises(ParameterError, match=r"y\[2\]"):
        parameter_estimation([0.1, 0.2, float("nan")], fam, 0.06)
    with pytest.raises(ParameterError, match="prior_h0"):
        model_comparison(data(0.03, SIGMA, 50), fam, 0.06, prior_h0=1.0)
    with pytest.raises(ParameterError, match="method"):
        model_comparison(data(0.03, SIGMA, 50), fam, 0.06, method="bridge")


@pytest.mark.slow
def test_nuts_hdi_within_monte_carlo_error_of_closed_form():
    fam = KnownSigmaNormal(SIGMA)
    ybar, eps = 0.03, 0.06
    r = parameter_estimation(data(ybar, SIGMA, N), fam, eps, method="nuts", random_seed=7)
    lo, hi = closed_form_hdi(ybar, S, 0.95)
    assert r.diagnostics.passed, r.diagnostics.messages
    # 4 standard errors (the tolerance follows from the number of draws through the MCSE)
    assert abs(r.hdi[0] - lo) < 4 * r.hdi_mcse[0]
    assert abs(r.hdi[1] - hi) < 4 * r.hdi_mcse[1]
    assert r.decision == "valid"


@pytest.mark.slow
def test_model_index_agrees_with_default_at_moderate_evidence():
    """The categorical model index mixes slowly (the idle sub-model's θ wanders over its prior), so
    the tolerance is the larger of 0.25 and four Monte Carlo standard errors."""
    fam = KnownSigmaNormal(SIGMA)
    for ybar in (0.0605, 0.062):                   # log10 B01 ≈ 0.97 and 0.25
        y = data(ybar, SIGMA, N)
        exact = model_comparison(y, fam, 0.06)
        assert abs(exact.log10_bf01) < 1.5
        mi = model_comparison(y, fam, 0.06, method="model-index", draws=2000, tune=1000, chains=4,
                              random_seed=11)
        assert mi.bf01_bound is None
        assert abs(mi.log10_bf01 - exact.log10_bf01) < max(0.25, 4 * mi.log10_bf01_error)


def test_a_hypothesis_excluded_by_the_support_gives_an_exact_bayes_factor():
    """Uniform data on [0.10, 0.14]: a uniform likelihood centred at θ ≤ ε = 0.06 cannot cover them,
    so p(y | H0) = 0 exactly and B01 = 0 (κ = 0, invalid); mirrored for data below ε."""
    from bayesval.hypothesis import model_comparison

    high = np.random.default_rng(1).uniform(0.10, 0.14, 400)
    r = model_comparison(high, "uniform", 0.06)
    assert r.log10_bf01 == -np.inf and r.bf01 == 0.0 and r.confidence == 0.0
    assert r.decision == "invalid" and any("B01 = 0 exactly" in w for w in r.notes)
    low = np.random.default_rng(2).uniform(0.01, 0.03, 400)
    r = model_comparison(low, "uniform", 0.06)
    assert r.log10_bf01 == np.inf and r.confidence == 1.0 and r.decision == "valid"


def test_uniform_width_is_integrated_out_exactly():
    """The uniform family's width has a hard lower edge (the data's range) that Gauss–Hermite
    quadrature cannot follow; it is integrated out in closed form (m(θ) ∝ w₀^(1−n) − W^(1−n))."""
    from scipy import integrate

    from bayesval.likelihood.families import get_family

    fam = get_family("uniform")
    y = np.random.default_rng(2).uniform(0.01, 0.05, 300)
    n, W = y.size, fam.nuisance_priors(y)["width"].upper
    collapsed = fam.collapsed_nuisance(y)
    for theta in (0.0295, 0.03, 0.031, 0.035):
        w0 = 2 * max(theta - y.min(), y.max() - theta)
        ref = n * np.log(w0)            # scale the integrand to order one at its edge

        def integrand(w, theta=theta, ref=ref):
            return np.exp(fam.loglike(y, theta, {"width": w}) - np.log(W) + ref)

        val = integrate.quad(integrand, w0, W, points=[w0 * (1 + 1 / n)], limit=500, epsabs=0)[0]
        assert collapsed.log_marginal(np.array([theta]))[0] == pytest.approx(np.log(val) - ref, abs=1e-8)
    # exact conditional draws of the width: the mean of the density ∝ w^(−n) on [w0, W]
    w = collapsed.sample(np.full(200_000, 0.03), np.random.default_rng(0))["width"]
    w0 = 2 * max(0.03 - y.min(), y.max() - 0.03)
    mean = (n - 1) / (n - 2) * w0 * (1 - (w0 / W) ** (n - 2)) / (1 - (w0 / W) ** (n - 1))
    assert w.min() >= w0 and w.max() <= W
    assert w.mean() == pytest.approx(mean, rel=1e-4)


def test_uniform_bayes_factor_is_accurate_and_its_joint_draws_exact():
    from scipy import integrate

    from bayesval.likelihood.families import get_family

    fam = get_family("uniform")
    y = np.random.default_rng(2).uniform(0.01, 0.05, 300)
    log_m = fam.collapsed_nuisance(y).log_marginal
    peak = float(np.max(log_m(np.linspace(0.02, 0.04, 4001))))

    def z(a, b):
        pts = [0.5 * (y.min() + y.max())]
        f = lambda t: float(np.exp(log_m(np.array([t]))[0] - peak))  # noqa: E731
        return integrate.quad(f, a, b, points=[p for p in pts if a < p < b], limit=500, epsabs=0)[0]

    for eps in (0.0299, 0.0302):
        expected = math.log10(z(0.0, eps) / eps) - math.log10(z(eps, 1.0) / (1 - eps))
        r = model_comparison(y, fam, eps)
        assert r.log10_bf01 == pytest.approx(expected, abs=0.01)
        assert r.log10_bf01_error < 0.01
    pe = parameter_estimation(y, fam, 0.03, random_seed=1)
    assert pe.diagnostics.ess_bulk_min == pe.diagnostics.draws      # exact draws, no resampling
    assert "width" in pe.idata.posterior
