"""Two-sample (non-parallel) tests of the relative difference of a functional
(bayesval.hypothesis.two_sample), against the delta-method normal approximation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from bayesval.errors import ParameterError
from bayesval.hypothesis.two_sample import two_sample_hypothesis


def _delta_method(a, m, eps):
    """P(|ā − m̄| / |m̄| ≤ ε) with r = ā/m̄ − 1 normal by the delta method (independent sample means)."""
    ma, mm = a.mean(), m.mean()
    g = ma / mm - 1.0
    var = a.var(ddof=1) / (a.size * mm**2) + ma**2 * m.var(ddof=1) / (m.size * mm**4)
    s = np.sqrt(var)
    return stats.norm.cdf((eps - g) / s) - stats.norm.cdf((-eps - g) / s)


@pytest.mark.parametrize("shift, eps", [(1.02, 0.02), (1.0, 0.01), (1.04, 0.03)])
def test_large_normal_groups_match_the_delta_method(shift, eps):
    rng = np.random.default_rng(11)
    m = rng.normal(1.0, 0.2, 2000)
    a = rng.normal(shift, 0.25, 1500)
    r = two_sample_hypothesis(a, m, "mean", eps, draws=20000, random_seed=3)
    expected = _delta_method(a, m, eps)
    assert r.p_h0 == pytest.approx(expected, abs=0.02), (r.p_h0, expected)
    assert r.kappa == r.p_h0 and r.log10_bf01 is None and r.log10_bf01_reason
    assert r.name == "relative_difference:mean"


def test_identical_groups_are_valid_and_distant_ones_invalid():
    rng = np.random.default_rng(2)
    m = rng.gamma(20.0, 0.05, 400)
    same = two_sample_hypothesis(rng.permutation(m), m, "median", 0.1, random_seed=1)
    assert same.decision_pe == "valid" and same.decision_mc == "valid"
    far = two_sample_hypothesis(m * 1.3, m, "quantile:0.9", 0.05, random_seed=1)
    assert far.decision_pe == "invalid" and far.decision_mc == "invalid"
    assert far.posterior_mean == pytest.approx(0.3, abs=0.02) and far.hdi[0] > 0.05


def test_a_family_gives_draws_too():
    rng = np.random.default_rng(4)
    m = rng.normal(1.0, 0.1, 300).clip(0.5, None)
    a = rng.normal(1.01, 0.1, 300).clip(0.5, None)
    free = two_sample_hypothesis(a, m, "mean", 0.05, random_seed=5)
    fam = two_sample_hypothesis(a, m, "mean", 0.05, family="norm", random_seed=5)
    assert fam.family == "norm" and fam.method == "two-sample posterior draws"
    assert fam.posterior_mean == pytest.approx(free.posterior_mean, abs=0.01)


@pytest.mark.parametrize("functional", ["coverage", "location"])
def test_functionals_without_a_group_meaning_are_refused(functional):
    y = np.linspace(0.5, 1.5, 50)
    with pytest.raises(ParameterError) as exc:
        two_sample_hypothesis(y, y, functional, 0.05)
    assert exc.value.field == "functional"
