"""Parameter estimation by quadrature for families with nuisance parameters, and its SIR joint draws.

Closed form: y ~ N(θ, σ) with θ ~ U(0, 1) and σ ~ U(0, U) (U ≫ the data's spread, θ's prior wide
around ȳ). With both priors flat over the bulk, S(θ) = (n − 1)s² + n(θ − ȳ)² gives

    p(θ | y) ∝ S(θ)^{−(n−1)/2}   → θ | y ~ t_{n−2}(ȳ, √((n − 1)s² / (n(n − 2)))),
    p(σ² | y)                    → Inv-Gamma(n/2 − 1, (n − 1)s²/2), E[σ² | y] = (n − 1)s²/(n − 4).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from bayesval.errors import ParameterError
from bayesval.hypothesis import DatasetEvidence, parameter_estimation, posterior_predictive_check
from bayesval.likelihood.base import Family, Prior
from bayesval.likelihood.families import get_family

SIGMA_UPPER = 0.5


class UnknownSigmaNormal(Family):
    """N(θ, σ) with σ ~ U(0, SIGMA_UPPER): the closed-form case with one nuisance parameter."""

    name = "test_norm_unknown_sigma"
    scipy_dist = stats.norm
    location = "mu"
    location_doc = "θ_l = μ; σ ~ U(0, 0.5)"

    def fit(self, y):  # pragma: no cover  (not needed here)
        raise NotImplementedError

    def constants(self, y):
        return {}

    def nuisance_priors(self, y):
        return {"sigma": Prior("uniform", 0.0, SIGMA_UPPER)}

    def native(self, theta, nuisance, constants, parameterisation="location"):
        theta = np.asarray(theta, dtype=float)
        return {"loc": theta, "scale": np.broadcast_to(nuisance["sigma"], theta.shape)}

    def pymc_dist(self, name, theta, nuisance, constants, parameterisation="location", observed=None):
        import pymc as pm

        return pm.Normal(name, mu=theta, sigma=nuisance["sigma"], observed=observed)


class FourNuisanceNormal(UnknownSigmaNormal):
    """Four nuisance priors: beyond what quadrature integrates."""

    name = "test_norm_four_nuisance"

    def nuisance_priors(self, y):
        return {f"eta{i}": Prior("uniform", 0.0, 1.0) for i in range(4)}


def normal_data(n: int = 60, seed: int = 3) -> np.ndarray:
    return stats.norm.rvs(0.3, 0.05, size=n, random_state=np.random.default_rng(seed))


def student_t_posterior(y: np.ndarray):
    n, ybar, s2 = y.size, y.mean(), y.var(ddof=1)
    return stats.t(df=n - 2, loc=ybar, scale=math.sqrt((n - 1) * s2 / (n * (n - 2))))


def test_quadrature_hdi_and_p_h0_match_student_t_closed_form():
    y = normal_data()
    post = student_t_posterior(y)
    eps = float(post.ppf(0.3))                        # P(θ ≤ ε | y) = 0.3 in closed form
    r = parameter_estimation(y, UnknownSigmaNormal(), eps, random_seed=1)
    assert r.method == "quadrature"
    lo, hi = post.interval(0.95)                      # symmetric: the equal-tailed interval is the HDI
    scale = post.std()
    # the reported error estimate bounds the actual error (plus the fine-grid resolution)
    assert abs(r.hdi[0] - lo) <= r.hdi_mcse[0] + 1e-4 * scale
    assert abs(r.hdi[1] - hi) <= r.hdi_mcse[1] + 1e-4 * scale
    assert max(r.hdi_mcse) < 1e-3 * scale
    assert r.p_h0 == pytest.approx(0.3, abs=1e-4)
    assert r.posterior_mean == pytest.approx(post.mean(), abs=1e-4 * scale)


def test_sir_draws_reproduce_closed_form_moments_of_theta_and_sigma():
    y = normal_data()
    n, s2 = y.size, y.var(ddof=1)
    post = student_t_posterior(y)
    r = parameter_estimation(y, UnknownSigmaNormal(), 0.2, draws=2000, chains=4, random_seed=5)
    theta = r.idata.posterior["theta"].values.ravel()
    sigma2 = r.idata.posterior["sigma"].values.ravel() ** 2
    assert r.idata.posterior["sigma"].shape == (4, 2000)
    ess = min(r.diagnostics.ess_bulk_min, theta.size)
    assert ess > 0.9 * theta.size                     # the Gaussian conditional fits this posterior
    ig = stats.invgamma(n / 2 - 1, scale=(n - 1) * s2 / 2)
    # 4 Monte Carlo standard errors; resampled duplicates are covered by the ESS of the weights
    assert abs(theta.mean() - post.mean()) < 4 * post.std() / math.sqrt(ess)
    assert abs(theta.std() - post.std()) < 4 * post.std() / math.sqrt(2 * ess) * 1.5
    assert abs(sigma2.mean() - ig.mean()) < 4 * ig.std() / math.sqrt(ess)
    assert abs(np.median(sigma2) - ig.median()) < 4 * 1.25 * ig.std() / math.sqrt(ess)
    # dependence: σ² is larger where θ is far from ȳ, E[σ² | θ] = S(θ)/(n − 3)
    far = np.abs(theta - y.mean()) > post.std()
    assert sigma2[far].mean() > sigma2[~far].mean()


def test_low_ess_of_a_bad_proposal_is_reported_as_a_note(monkeypatch):
    y = normal_data()
    fam = UnknownSigmaNormal()
    ev = DatasetEvidence(y, fam)
    good = ev.joint_draws(2000, np.random.default_rng(0))
    bad = ev.joint_draws(2000, np.random.default_rng(0), proposal_scale=40.0)
    assert good.ess_fraction > 0.9
    assert bad.ess_fraction < 0.1
    plain = DatasetEvidence.joint_draws
    monkeypatch.setattr(DatasetEvidence, "joint_draws",
                        lambda self, n, rng, hdi_prob=0.95, **kw: plain(self, n, rng, hdi_prob,
                                                                        proposal_scale=40.0))
    r = parameter_estimation(y, fam, 0.2, random_seed=0)
    # the PPC rests on few draws, the decision does not: a note, not a warning
    assert any("effective sample size" in w for w in r.notes)
    assert not any("effective sample size" in w for w in r.warnings)
    assert r.diagnostics.ess_bulk_min < 400
    # the HDI does not rest on the draws: unchanged by the bad proposal
    monkeypatch.undo()
    assert parameter_estimation(y, fam, 0.2, random_seed=0).hdi == r.hdi


def test_auto_uses_quadrature_with_nuisance_draws_for_the_ppc():
    rng = np.random.default_rng(11)
    y = np.abs(stats.laplace_asymmetric.rvs(1.3, loc=0.02, scale=0.005, size=200, random_state=rng))
    r = parameter_estimation(y, "laplace_asymmetric", 0.03, draws=500, chains=2, random_seed=2)
    assert r.method == "quadrature"
    post = r.idata.posterior
    assert {"theta", "b", "kappa"} <= set(post.data_vars)
    assert post["kappa"].shape == (2, 500)
    assert np.all(post["b"].values > 0)
    assert r.diagnostics.ess_bulk_min > 400 and not r.warnings
    assert r.hdi_mcse[0] >= 0 and r.hdi_mcse[1] >= 0
    ppc = posterior_predictive_check(y, "laplace_asymmetric", r, random_seed=2)
    assert set(ppc.p_values) == {"mean", "sd", "median", "q95"}


def test_truncating_thesis_prior_is_flagged_on_the_quadrature_path():
    """b ~ U(0, 5) (Eq. 5.3) truncates the asymmetric-Laplace rate (b ≈ 100 here): exact quadrature
    integrates the truncated posterior, and the draws carry the same bound warning as NUTS."""
    base = get_family("laplace_asymmetric")

    class ThesisPriorLaplace(type(base)):
        def nuisance_priors(self, y):
            return {"b": Prior("uniform", lower=0.0, upper=5.0),
                    "kappa": Prior("uniform", lower=0.0, upper=50.0)}

    y = np.abs(stats.laplace_asymmetric.rvs(1.2, loc=0.02, scale=0.01, size=300, random_state=3))
    r = parameter_estimation(y, ThesisPriorLaplace(), 0.03, draws=300, chains=2, random_seed=4)
    assert r.method == "quadrature"
    assert not r.diagnostics.passed
    assert r.diagnostics.bound_fraction["b"] > 0.05
    assert any("against a bound" in w for w in r.warnings)
    if r.decision == "valid":
        assert any("failed its diagnostics" in w for w in r.warnings)


def test_likelihood_support_bound_is_not_flagged():
    """Pareto: the scale m is bounded by min y through the likelihood, not by the prior."""
    y = stats.pareto.rvs(4.0, scale=0.01, size=300, random_state=np.random.default_rng(8))
    r = parameter_estimation(y, "pareto", 0.06, draws=500, chains=2, random_seed=1)
    assert r.method == "quadrature"
    assert not any("against a bound" in w for w in r.warnings)


def test_quadrature_refuses_too_many_nuisance_parameters():
    y = normal_data()
    with pytest.raises(ParameterError, match="method"):
        parameter_estimation(y, FourNuisanceNormal(), 0.2, method="quadrature")
    with pytest.raises(ParameterError, match="method"):
        parameter_estimation(y, UnknownSigmaNormal(), 0.2, method="bogus")


def _thesis_like(family: str, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    if family == "laplace_asymmetric":
        return np.abs(stats.laplace_asymmetric.rvs(1.3, loc=0.02, scale=0.005, size=n, random_state=rng))
    return np.abs(stats.skewnorm.rvs(4.0, loc=0.01, scale=0.01, size=n, random_state=rng))


@pytest.mark.slow
@pytest.mark.parametrize("family", ["laplace_asymmetric", "skewnorm"])
def test_quadrature_agrees_with_nuts_within_monte_carlo_error(family):
    import arviz as az

    y = _thesis_like(family, 300, 21)
    fam = get_family(family)
    probe = parameter_estimation(y, fam, 0.5, random_seed=0)
    eps = probe.posterior_mean                       # puts P(θ ≤ ε | y) near ½, where it is informative
    quad = parameter_estimation(y, fam, eps, random_seed=0)
    nuts = parameter_estimation(y, fam, eps, method="nuts", random_seed=7)
    assert quad.method == "quadrature" and nuts.method == "nuts"
    # a stray divergence (skew normal's α) does not bias the reference; mixing and ESS must hold
    assert nuts.diagnostics.rhat_max <= 1.01 and nuts.diagnostics.ess_tail_min >= 400, nuts.diagnostics
    for k in range(2):
        tol = 4 * math.hypot(nuts.hdi_mcse[k], quad.hdi_mcse[k])
        assert abs(quad.hdi[k] - nuts.hdi[k]) < tol, (k, quad.hdi, nuts.hdi, nuts.hdi_mcse)
    ind = (nuts.idata.posterior["theta"].values <= eps).astype(float)
    se = math.sqrt(quad.p_h0 * (1 - quad.p_h0) / float(az.ess(ind)))
    assert abs(nuts.p_h0 - quad.p_h0) < 4 * se
    # the SIR draws of the nuisance parameters agree with NUTS's marginals too
    for name in fam.nuisance_priors(y):
        a = quad.idata.posterior[name].values.ravel()
        b = nuts.idata.posterior[name].values.ravel()
        se = math.hypot(a.std() / math.sqrt(quad.diagnostics.ess_bulk_min),
                        b.std() / math.sqrt(float(az.ess(nuts.idata.posterior[name].values))))
        assert abs(a.mean() - b.mean()) < 4 * se, name


def test_joint_draws_follow_the_ridge_of_the_asymmetric_laplace():
    """TC1 rearward amplification, asymmetric Laplace (b, κ): the posterior of the nuisance given θ is a
    curved ridge; one Gaussian around its mode left an effective sample size of 2 to 1500 of 8000
    proposals, by seed. Independent check of the proposal's density: E_q[p(y, θ, η)/q] is the
    evidence, which the quadrature computes without draws."""
    from pathlib import Path

    from scipy import special

    from bayesval.hypothesis.quadrature.draws import _propose_along_ridge

    y = np.load(Path(__file__).parent / "data" / "demo_d.npz")["TC1/rearward_amplification"]
    ev = DatasetEvidence(y, "laplace_asymmetric")
    for seed in range(3):
        assert ev.joint_draws(4000, np.random.default_rng(seed)).ess_fraction > 0.6
    post = ev.posterior()
    rng = np.random.default_rng(0)
    theta = post.grid.draws(8000, rng)
    z0, chol = post.conditional(theta)
    z, log_q = _propose_along_ridge(ev.nuisance, theta, z0, chol, 1.0, rng)
    log_w = ev.model.log_joint(theta, z) - log_q - post.log_density(theta)
    w = np.exp(log_w - log_w.max())
    ess = w.sum() ** 2 / np.sum(w**2)
    estimate = special.logsumexp(log_w) - math.log(theta.size)
    assert abs(estimate - ev.log_evidence) < 4.0 / math.sqrt(ess)       # 4 Monte Carlo errors
