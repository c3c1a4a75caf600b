"""The exponentially modified normal down to K = ν/σ = 1e-12 against an mpmath reference.

scipy's log-density −log(Kσ) + 1/(2K²) − z/K + log Φ(z − 1/K) cancels catastrophically for small K
(it returns ~+1e17 at K = 1e-16), so scipy cannot be the reference here: the reference is the same
formula evaluated by mpmath with 80 significant digits, written in the test.
"""

from __future__ import annotations

import mpmath as mp
import numpy as np
import pytest
from scipy import stats

from bayesval.likelihood.families import get_family

KS = [1e-12, 1e-9, 1e-6, 1e-3, 0.05, 1.0, 10.0, 1e3]
LOC, SCALE = 0.03, 0.004


def mp_logpdf(y: float, K: float, loc: float, scale: float) -> float:
    """log f of the exponnorm in 80-digit arithmetic (scipy's formula, evaluated exactly)."""
    with mp.workdps(80):
        y, K, loc, scale = (mp.mpf(v) for v in (y, K, loc, scale))
        z = (y - loc) / scale
        return float(-mp.log(K * scale) + 1 / (2 * K**2) - z / K + mp.log(mp.ncdf(z - 1 / K)))


def mp_cdf(y: float, K: float, loc: float, scale: float) -> float:
    """F(y) = Φ(z) − exp(1/(2K²) − z/K + log Φ(z − 1/K)) in 80-digit arithmetic."""
    with mp.workdps(80):
        y, K, loc, scale = (mp.mpf(v) for v in (y, K, loc, scale))
        z = (y - loc) / scale
        return float(mp.ncdf(z) - mp.exp(1 / (2 * K**2) - z / K + mp.log(mp.ncdf(z - 1 / K))))


def data(K: float, n: int = 40, seed: int = 11) -> np.ndarray:
    """Draws of the exponnorm(K, LOC, SCALE), widened by a few far points on both sides."""
    rng = np.random.default_rng(seed)
    y = LOC + SCALE * (rng.standard_normal(n) + K * rng.standard_exponential(n))
    return np.concatenate([y, LOC + SCALE * np.array([-30.0, -8.0, 8.0, 30.0])])


@pytest.mark.parametrize("K", KS + [1e-16])
def test_logpdf_matches_mpmath_down_to_tiny_K(K):
    fam = get_family("exponnorm")
    y = data(K)
    want = np.array([mp_logpdf(v, K, LOC, SCALE) for v in y])
    got = fam.logpdf(y, K=K, loc=LOC, scale=SCALE)
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-12)


def test_scipy_is_wrong_where_the_family_is_right():
    """The reason for the family's own logpdf: scipy's cancels (issue: +1.4e17 at ν = 1e-16)."""
    y, K = data(1e-9), 1e-9
    want = np.array([mp_logpdf(v, K, LOC, SCALE) for v in y])
    assert np.max(np.abs(stats.exponnorm.logpdf(y, K, LOC, SCALE) - want)) > 1.0
    assert np.max(np.abs(get_family("exponnorm").logpdf(y, K=K, loc=LOC, scale=SCALE) - want)) < 1e-11


@pytest.mark.parametrize("K", KS)
def test_quadrature_loglike_function_matches_mpmath_across_K(K):
    """The fast ``loglike_function`` (compiled table sum) — what the quadrature integrates —
    against Σ of the mpmath reference, at θ and (σ, ν) on both sides of the data."""
    fam = get_family("exponnorm")
    y = data(K, n=300)
    f = fam.loglike_function(y)
    sigma = SCALE * np.array([1.0, 0.7, 1.5])
    theta = LOC + SCALE * np.array([0.0, -2.0, 1.5])
    nu = K * sigma
    got = f(theta, {"sigma": sigma, "nu": nu})
    want = [sum(mp_logpdf(v, K, t, s) for v in y) for t, s in zip(theta, sigma, strict=True)]
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-9)
    ref = fam.loglike(y, theta, {"sigma": sigma, "nu": nu})          # the reference path too
    np.testing.assert_allclose(ref, want, rtol=1e-12, atol=1e-9)


def test_quadrature_loglike_in_the_mean_parameterisation_at_small_K():
    fam = get_family("exponnorm")
    K = 1e-10
    y = data(K, n=200)
    f = fam.loglike_function(y, parameterisation="mean")
    theta_mean = LOC + K * SCALE                                   # E[y] = μ + ν
    got = float(f(np.array(theta_mean), {"sigma": SCALE, "nu": K * SCALE}))
    assert got == pytest.approx(sum(mp_logpdf(v, K, LOC, SCALE) for v in y), rel=1e-12)


def test_loglike_function_beyond_the_table_and_at_invalid_parameters():
    """u = z − 1/K below −40 (every term exact), K in the normal limit, and K ≤ 0 or σ ≤ 0 (−inf)."""
    fam = get_family("exponnorm")
    y = data(0.5, n=100)
    f = fam.loglike_function(y)
    sigma = np.array([SCALE, SCALE, SCALE, -SCALE, SCALE])
    nu = np.array([SCALE / 60.0, 1e-110 * SCALE, 0.0, SCALE, -SCALE])
    got = f(np.full(5, LOC), {"sigma": sigma, "nu": nu})
    want0 = sum(mp_logpdf(v, 1 / 60.0, LOC, SCALE) for v in y)
    # K = 1e-110: the normal limit log φ(z) − log σ (the O(K) term is below double precision)
    want1 = float(np.sum(stats.norm.logpdf(y, LOC, SCALE)))
    assert got[0] == pytest.approx(want0, rel=1e-12)
    assert got[1] == pytest.approx(want1, rel=1e-13)
    assert np.all(got[2:] == -np.inf)


@pytest.mark.parametrize("K", [1e-12, 1e-6, 0.05, 2.0, 100.0])
def test_cdf_matches_mpmath(K):
    fam = get_family("exponnorm")
    y = np.sort(data(K, n=20))
    want = np.array([mp_cdf(v, K, LOC, SCALE) for v in y])
    np.testing.assert_allclose(fam.cdf(y, K=K, loc=LOC, scale=SCALE), want, rtol=1e-10, atol=1e-13)


@pytest.mark.parametrize("K", [1e-12, 1e-3, 2.0])
def test_pymc_logp_matches_mpmath(K):
    """The PyMC counterpart (a CustomDist on the same formula) is as accurate as the NumPy one;
    PyMC's own ExGaussian switches to the normal density below ν = 0.05σ, an approximation."""
    import pymc as pm

    fam = get_family("exponnorm")
    y = data(K, n=50)
    with pm.Model() as model:
        fam.pymc_dist("y", LOC, {"sigma": SCALE, "nu": K * SCALE}, {}, observed=y)
    got = float(model.compile_logp(mode="FAST_COMPILE")({}))
    assert got == pytest.approx(sum(mp_logpdf(v, K, LOC, SCALE) for v in y), rel=1e-12)


def test_fit_of_nearly_normal_data_is_finite_and_not_worse_than_the_normal():
    """Normal data drive the fitted K towards 0; the fit stays finite and its likelihood is at
    least the normal fit's (the normal is the K → 0 limit), up to the optimiser's tolerance."""
    y = stats.norm.rvs(0.03, 0.004, size=1000, random_state=np.random.default_rng(2))
    fit = get_family("exponnorm").fit(y)
    normal = float(np.sum(stats.norm.logpdf(y, np.mean(y), np.std(y))))
    assert np.isfinite(fit.loglik) and fit.params["K"] > 0
    assert fit.loglik >= normal - 1e-3
    p = fit.params
    assert fit.loglik == pytest.approx(sum(mp_logpdf(v, p["K"], p["loc"], p["scale"]) for v in y), rel=1e-12)


def test_fit_recovers_a_skewed_exponnorm():
    truth = {"K": 2.0, "loc": 0.03, "scale": 0.004}
    y = stats.exponnorm.rvs(**truth, size=2000, random_state=np.random.default_rng(4))
    est = get_family("exponnorm").fit(y).params
    assert est["K"] == pytest.approx(2.0, rel=0.15)
    assert est["loc"] == pytest.approx(0.03, abs=0.001)


@pytest.mark.parametrize("K", [1e-9, 1e-3, 0.5, 20.0])
def test_fit_score_sums_match_finite_differences_of_the_log_likelihood(K):
    """The compiled pass behind the fit: Σ log f equals the pointwise logpdf's sum, and the score
    ∂/∂loc = Σ(z − g')/σ, ∂/∂log σ = Σ z(z − g') − n equal central differences."""
    from bayesval.likelihood import kernels

    fam = get_family("exponnorm")
    y = data(K, n=300)
    ll, sg, szg, sz, sz2 = kernels.exponnorm_fit_sums(y, K, LOC, SCALE)
    assert ll == pytest.approx(float(np.sum(fam.logpdf(y, K=K, loc=LOC, scale=SCALE))), rel=1e-13)

    def total(loc, scale):
        return float(np.sum(fam.logpdf(y, K=K, loc=loc, scale=scale)))

    h = 1e-6
    d_loc = (total(LOC + h * SCALE, SCALE) - total(LOC - h * SCALE, SCALE)) / (2 * h * SCALE)
    d_log_s = (total(LOC, SCALE * np.exp(h)) - total(LOC, SCALE * np.exp(-h))) / (2 * h)
    n = y.size
    assert (sz - sg) / SCALE == pytest.approx(d_loc, rel=1e-5, abs=1e-3 / SCALE)
    assert sz2 - szg - n == pytest.approx(d_log_s, rel=1e-5, abs=1e-3)
