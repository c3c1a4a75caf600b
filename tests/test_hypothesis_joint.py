"""Joint hypotheses over several metrics (bayesval.hypothesis.joint): invariants of P(all H0_j | y)
and an independent Dirichlet-weights computation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from bayesval.errors import ParameterError
from bayesval.hypothesis.joint import JOINT_DRAWS, joint_hypothesis

MC = 4 * 0.5 / np.sqrt(JOINT_DRAWS)      # four Monte Carlo standard errors of a probability (≤ 0.023)


def _borderline(rng, n=400):
    """Columns whose mean sits near ε = 0.05, so every marginal P(H0) lies well inside (0, 1)."""
    return rng.normal(0.05, 0.02, n).clip(0, None)


def test_independent_columns_give_the_product_of_the_marginals():
    rng = np.random.default_rng(1)
    # each column's sample mean placed at 0.05 − {0, 0.5, 1} standard errors of the mean
    cols = [x - x.mean() + 0.05 - 0.5 * k * x.std() / np.sqrt(x.size) for k, x in
            enumerate(_borderline(rng) for _ in range(3))]
    y = np.column_stack(cols)
    r = joint_hypothesis(y, "mean", 0.05, names=["a", "b", "c"], random_seed=2)
    marg = [r.marginals[k].p0 for k in "abc"]
    assert all(0.1 < p < 0.9 for p in marg), marg
    assert r.p_h0 <= min(marg)
    # independent columns: the posterior of the means factorises asymptotically (normal approximation)
    assert r.p_h0 == pytest.approx(np.prod(marg), abs=MC)
    assert r.product == pytest.approx(np.prod(marg))


def test_identical_columns_give_the_smallest_marginal():
    rng = np.random.default_rng(3)
    x = _borderline(rng)
    y = np.column_stack([x, x, x + 0.002])           # the third is shifted: its H0 is the hardest
    r = joint_hypothesis(y, "mean", 0.05, names=["a", "b", "c"], random_seed=4)
    assert r.marginals["a"].p0 == r.marginals["b"].p0
    # comonotone: H0 of c implies H0 of a and b in every draw, so P(all) = P(H0_c) exactly
    assert r.p_h0 == r.smallest_marginal == r.marginals["c"].p0


def test_joint_equals_an_independent_dirichlet_computation():
    rng = np.random.default_rng(5)
    n = 300
    a = _borderline(rng, n)
    b = 0.8 * a + 0.2 * _borderline(rng, n)          # correlated with a
    y = np.column_stack([a, b])
    eps = [0.05, 0.048]
    r = joint_hypothesis(y, ["mean", "coverage:0.5"], eps, names=["a", "b"], random_seed=6)
    w = stats.dirichlet.rvs(np.ones(n), size=20000, random_state=np.random.default_rng(7))
    held = (w @ a <= eps[0]) & (w @ (b <= eps[1]) >= 0.5)
    assert r.p_h0 == pytest.approx(held.mean(), abs=MC)
    k = int((b <= eps[1]).sum())
    assert r.marginals["b"].p0 == pytest.approx(stats.beta.sf(0.5, k, n - k), abs=MC)
    assert r.p_h0 < r.smallest_marginal                  # not comonotone
    assert r.p_h0 > r.product                            # positively correlated


def test_quantile_and_coverage_are_the_same_hypothesis():
    rng = np.random.default_rng(8)
    y = np.column_stack([_borderline(rng), _borderline(rng)])
    q = joint_hypothesis(y, "quantile:0.6", 0.055, random_seed=9)
    c = joint_hypothesis(y, "coverage:0.6", 0.055, random_seed=9)
    assert q.p_h0 == c.p_h0                             # Q_q ≤ ε  ⇔  F(ε) ≥ q, draw by draw


def test_all_samples_within_give_a_bound_and_a_valid_decision():
    y = np.full((50, 2), 0.01) + np.linspace(0, 0.001, 50)[:, None]
    r = joint_hypothesis(y, "coverage", 0.06, random_seed=0)
    assert r.posterior.bound == "lower" and r.decision == "valid" and r.share_all_within == 1.0
    d = r.to_dict()
    assert d["p_h0_bound"] == "lower" and d["log10_bf01"] is None and d["decision"] == "valid"


@pytest.mark.parametrize("kwargs, field", [
    (dict(y=np.zeros((5, 2)), functionals="mean", eps=0.05), "data"),
    (dict(y=np.zeros((50, 2)), functionals="location", eps=0.05), "functional"),
    (dict(y=np.zeros((50, 2)), functionals="mean", eps=[0.05, 0.05, 0.05]), "eps"),
    (dict(y=np.full((50, 2), np.nan), functionals="mean", eps=0.05), "data"),
])
def test_bad_input_names_the_field(kwargs, field):
    with pytest.raises(ParameterError) as exc:
        joint_hypothesis(**kwargs)
    assert exc.value.field == field
