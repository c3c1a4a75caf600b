"""Diagnostics that are acted on: R-hat, ESS, divergences, mass piled against a prior bound, retry."""

from __future__ import annotations

import arviz as az
import numpy as np
import pytest

from bayesval.hypothesis.diagnostics import BOUND_FRACTION_MAX, bound_fraction, check_idata
from bayesval.likelihood.base import Prior


def test_bound_fraction_flags_a_truncating_uniform_bound():
    rng = np.random.default_rng(0)
    prior = Prior("uniform", lower=0.0, upper=5.0)
    piled = 5.0 - rng.exponential(0.02, 4000)               # a rate pushed against b ≤ 5
    inside = rng.normal(2.0, 0.3, 4000)
    assert bound_fraction(piled, prior) > 0.9
    assert bound_fraction(inside, prior) < BOUND_FRACTION_MAX
    # half-normal: only the lower bound 0 can truncate
    hn = Prior("halfnormal", scale=1.0)
    assert bound_fraction(rng.normal(0.5, 0.05, 4000), hn) == 0.0
    assert bound_fraction(np.abs(rng.normal(0, 1, 4000)), hn) > 0.0


def test_check_idata_reports_disagreeing_chains_and_divergences():
    rng = np.random.default_rng(1)
    theta = rng.normal(0.03, 0.001, (4, 500))
    theta[0] += 0.01                                         # one chain elsewhere
    div = np.zeros((4, 500), dtype=bool)
    div[1, :3] = True
    idata = az.from_dict(posterior={"theta": theta, "b": rng.uniform(4.99, 5.0, (4, 500))},
                         sample_stats={"diverging": div})
    d = check_idata(idata, ["theta", "b"], {"b": Prior("uniform", lower=0.0, upper=5.0)})
    assert not d.passed
    text = " ".join(d.messages)
    assert "R-hat" in text and "3 divergent" in text and "against a bound" in text
    assert d.divergences == 3 and d.bound_fraction["b"] == 1.0


def test_check_idata_passes_good_draws():
    rng = np.random.default_rng(2)
    idata = az.from_dict(posterior={"theta": rng.normal(0.03, 0.001, (4, 1000))},
                         sample_stats={"diverging": np.zeros((4, 1000), dtype=bool)})
    d = check_idata(idata, ["theta"], {})
    assert d.passed and d.rhat_max < 1.01 and d.ess_bulk_min > 400


@pytest.mark.slow
def test_thesis_prior_on_the_laplace_rate_is_flagged_after_one_retry():
    """The thesis's b ~ U(0, 5) (Eq. 5.3) truncates the posterior of the asymmetric-Laplace rate
    (b ≈ 100 for data with a spread of 0.01): a NUTS run is retried once, then carries the warning
    (the quadrature path's counterpart is in test_hypothesis_quadrature_pe.py)."""
    from scipy import stats

    from bayesval.hypothesis import parameter_estimation
    from bayesval.likelihood.families import get_family

    base = get_family("laplace_asymmetric")

    class ThesisPriorLaplace(type(base)):
        def nuisance_priors(self, y):
            return {"b": Prior("uniform", lower=0.0, upper=5.0),
                    "kappa": Prior("uniform", lower=0.0, upper=50.0)}

    y = np.abs(stats.laplace_asymmetric.rvs(1.2, loc=0.02, scale=0.01, size=300, random_state=3))
    r = parameter_estimation(y, ThesisPriorLaplace(), 0.03, method="nuts", draws=300, tune=300, chains=2,
                             random_seed=4)
    assert r.method == "nuts"
    assert r.diagnostics.retried and not r.diagnostics.passed
    assert r.diagnostics.bound_fraction["b"] > BOUND_FRACTION_MAX
    assert any("against a bound" in w for w in r.warnings)
    if r.decision == "valid":
        assert any("failed its diagnostics" in w for w in r.warnings)
