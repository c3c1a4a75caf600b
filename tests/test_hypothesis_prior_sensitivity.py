"""Prior sensitivity of the thesis's model comparison (bayesval.hypothesis.prior_sensitivity), and
the beta formulation's far peak, against a direct quadrature written here."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy import special, stats

from bayesval.hypothesis import model_comparison
from bayesval.hypothesis.prior_sensitivity import THETA_PRIORS, prior_sensitivity, scaled_priors
from bayesval.likelihood.families import get_family

DEMO = np.load(Path(__file__).parent / "data" / "demo_d.npz")


def _beta_log_m(y):
    """log Π beta(y_i; μκ, (1 − μ)κ), κ = μ(1 − μ)/σ² − 1, σ = sd(y) (Eq. 5.2), and the upper end of
    its support (κ = 0)."""
    sigma, n = float(np.std(y)), y.size
    ly, l1y = np.log(y).sum(), np.log1p(-y).sum()

    def log_m(mu):
        kappa = mu * (1 - mu) / sigma**2 - 1
        ok = kappa > 0
        a, b = mu[ok] * kappa[ok], (1 - mu[ok]) * kappa[ok]
        out = np.full(mu.size, -np.inf)
        out[ok] = (a - 1) * ly + (b - 1) * l1y - n * special.betaln(a, b)
        return out

    return log_m, 0.5 * (1 + math.sqrt(1 - 4 * sigma**2))


def _direct_log_integral(log_m, a, b, log_prior):
    """ln ∫_a^b m p by the trapezoid rule on a dense grid, refined geometrically toward both ends."""
    steps = (b - a) * np.logspace(-1, -14, 400_001)
    t = np.unique(np.concatenate([np.linspace(a, b, 2_000_001), a + steps, b - steps]))
    f = log_m(t) + log_prior(t)
    top = f.max()
    return float(top + np.log(np.trapezoid(np.exp(f - top), t)))


def _direct_log10_bf01(y, eps, prior):
    log_m, upper = _beta_log_m(y)
    l0 = _direct_log_integral(log_m, 1e-12, eps, prior.logpdf)
    l1 = _direct_log_integral(log_m, eps, min(upper, 1.0), prior.logpdf)
    return ((l0 - math.log(prior.mass(0, eps))) - (l1 - math.log(prior.mass(eps, 1)))) / math.log(10)


@pytest.mark.parametrize("y", [
    DEMO["TC1/peak_lat_acc_trailer"],                                    # σ = 0.0032: far peak 1e-5 from 1
    stats.beta.rvs(3.0, 80.0, size=400, random_state=np.random.default_rng(1)),
], ids=["demo-semitrailer-ay", "beta(3, 80)"])
def test_beta_bayes_factor_under_every_prior_equals_direct_quadrature(y):
    from bayesval.hypothesis.prior_sensitivity import UNIFORM

    eps = 0.06
    r = prior_sensitivity(y, get_family("beta", priors="thesis"), eps)
    by_name = {row.prior: row for row in r.rows}
    for prior in (UNIFORM, *THETA_PRIORS):
        expected = _direct_log10_bf01(y, eps, prior)
        row = by_name[prior.name]
        assert row.log10_bf01 == pytest.approx(expected, abs=max(0.01, 2 * row.log10_bf01_error)), prior.name
    # the beta has no nuisance parameter: those rows say so instead of a number
    assert all(row.log10_bf01 is None and "no nuisance" in row.reason for row in r.rows[-2:])


def test_the_thesis_test_sees_the_beta_peak_against_its_support_end():
    """m(μ) of the beta peaks again as κ → 0 (μ → 1 − 1.02e-5 on this dataset), 68 000 nats above m
    at ε: the H1 evidence is there, not next to ε. Missing it gave log10 B01 = 262 441 ± 2e-5."""
    y = DEMO["TC1/peak_lat_acc_trailer"]
    mc = model_comparison(y, get_family("beta"), 0.06)
    from bayesval.hypothesis.prior_sensitivity import UNIFORM

    assert mc.log10_bf01 == pytest.approx(_direct_log10_bf01(y, 0.06, UNIFORM), abs=0.01)


def test_nuisance_priors_scale_and_decisions_flip_where_they_do():
    y = DEMO["TC1/peak_yaw_rate_tractor"]
    fam = get_family("laplace_asymmetric", priors="thesis")
    wide = scaled_priors(fam, 10.0)
    assert {k: (p.lower, p.upper) for k, p in wide.nuisance_priors(y).items()} == {
        k: (10 * p.lower, 10 * p.upper) for k, p in fam.nuisance_priors(y).items()}
    r = prior_sensitivity(y, fam, 0.06)
    assert [row.prior for row in r.rows][0].startswith("thesis's")
    assert all(row.decision == "valid" and not row.flips for row in r.rows)
    # the same data at an ε next to the mean: some prior must move κ across the threshold or not;
    # a flip is marked exactly where the decision differs from the first row's
    r = prior_sensitivity(y, fam, 0.0065)
    ref = r.rows[0].decision
    assert all(row.flips == (row.decision is not None and row.decision != ref) for row in r.rows)
    assert len(r.to_dict()) == 6 and {"prior", "log10_bf01", "kappa", "decision"} <= set(r.to_dict()[0])
