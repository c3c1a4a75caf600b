"""Family-free inference on a functional: the Bayesian bootstrap and the binomial coverage test.

Neither needs a likelihood family; they are the yardstick the family-based answers are shown against.

* **Bayesian bootstrap** (Rubin 1981) for the mean, the median and the quantiles: the distribution
  of d is the discrete distribution Σ_i w_i δ_{y_i} on the observed samples with weights
  w ~ Dirichlet(1, …, 1) (drawn as normalised standard exponentials, Rubin 1981 §2); each draw
  of w gives one draw of the functional:

  - mean: Σ_i w_i y_i;
  - q-quantile: the left-continuous inverse of the weighted empirical cdf, Q_q = y_(j) with
    j = min{j : Σ_{i ≤ j} w_(i) ≥ q} over the sorted samples (definition 1 of Hyndman & Fan
    1996, "inverted cdf", with weights; numpy's ``quantile(..., weights=w, method="inverted_cdf")``).
    Its posterior is exact: a sum of j Dirichlet(1, …, 1) weights is Beta(j, n − j), so the index
    J of the quantile has P(J ≤ j) = P(Beta(j, n − j) ≥ q), a distribution over the order
    statistics (:func:`quantile_distribution`). Hence P(Q_q ≤ ε | y) = P(Beta(k, n − k) ≥ q) with
    k = #{y_i ≤ ε}, computed in logs as a binomial tail; the HDI is the shortest run of order
    statistics holding ``hdi_prob``. No Monte Carlo.

  The mean has no such closed form: P(H0 | y) is the share of the draws in H0 (a bound where all
  fall on one side). κ = P(H0 | y); B01 is not defined: the Dirichlet(1, …, 1) posterior is the limit
  of an improper Dirichlet(0, …, 0) prior, so there are no prior odds.
* **Binomial coverage test** for F = P(d ≤ ε): k of the n samples lie within ε; with F ~ U(0, 1)
  the posterior is Beta(k + 1, n − k + 1) exactly, H0: F ≥ c against H1: F < c has the prior
  probability 1 − c and a finite B01 — the interval test of the thesis (Eq. 2.8) on F:
  B01 = [∫_c^1 L(F) dF / (1 − c)] / [∫_0^c L(F) dF / c], L(F) = F^k (1 − F)^(n−k). (The Bayesian
  bootstrap of F is Beta(k, n − k), the same test under the improper prior.)
"""

from __future__ import annotations

import math

import numpy as np
from scipy import optimize, special, stats

from bayesval.errors import ParameterError
from bayesval.hypothesis._inputs import as_eps, check_count, check_probabilities
from bayesval.hypothesis.decisions import DEFAULT_THRESHOLD
from bayesval.hypothesis.functionals import (
    Functional,
    FunctionalResult,
    H0Probability,
    checked_data,
    is_point_mass,
    parse_functional,
    point_mass,
    summarise,
)
from bayesval.hypothesis.hdi import hdi_of_draws

__all__ = ["DEFAULT_DRAWS", "NO_PRIOR", "bayesian_bootstrap", "beta_hdi", "binomial_coverage",
           "bootstrap_functional", "discrete_hdi", "log_binomial_tails", "quantile_distribution"]

#: Dirichlet draws of the Bayesian bootstrap
DEFAULT_DRAWS = 4000
#: draws of the weights generated at once (bounds the memory: CHUNK × n floats)
CHUNK = 500
NO_PRIOR = ("the Bayesian bootstrap has no proper prior (its Dirichlet(1, …, 1) posterior is the limit "
            "of an improper Dirichlet(0, …, 0) prior): B01 is not defined; κ = P(H0 | y)")


def log_binomial_tails(m: int, p: float, k: int) -> tuple[float, float]:
    """(ln P(X ≤ k), ln P(X > k)) for X ~ Binomial(m, p), summed from the log pmf (no underflow:
    tails of 10^−1000 keep their logarithm)."""
    j = np.arange(m + 1)
    logpmf = stats.binom.logpmf(j, m, p)
    below = float(special.logsumexp(logpmf[: k + 1])) if k >= 0 else -math.inf
    above = float(special.logsumexp(logpmf[k + 1:])) if k < m else -math.inf
    return below, above


def quantile_distribution(n: int, q: float) -> np.ndarray:
    """Posterior probabilities of J = 1 … n, the order statistic y_(J) that is the q-quantile of d
    under the Bayesian bootstrap: P(J ≤ j) = P(Beta(j, n − j) ≥ q) (module docstring)."""
    j = np.arange(1, n)
    cdf = np.concatenate([[0.0], stats.beta.sf(q, j, n - j), [1.0]])
    return np.diff(np.maximum.accumulate(cdf))


def discrete_hdi(values_sorted: np.ndarray, pmf: np.ndarray, prob: float) -> tuple[float, float]:
    """Shortest interval [v_i, v_e] of sorted support points whose probabilities sum to ≥ ``prob``."""
    cdf = np.cumsum(pmf)
    before = np.concatenate([[0.0], cdf[:-1]])
    end = np.minimum(np.searchsorted(cdf, before + prob - 1e-12), cdf.size - 1)
    ok = cdf[end] - before >= prob - 1e-12
    width = np.where(ok, values_sorted[end] - values_sorted, np.inf)
    i = int(np.argmin(width))
    return float(values_sorted[i]), float(values_sorted[end[i]])


def bayesian_bootstrap(y, functional: str | Functional, draws: int = DEFAULT_DRAWS,
                       rng: np.random.Generator | int | None = None) -> np.ndarray:
    """``draws`` posterior draws of the mean or a quantile of d by the Bayesian bootstrap (module
    docstring): the mean from Dirichlet weights (drawn directly against the sorted samples: they
    are exchangeable), a quantile from its exact distribution over the order statistics."""
    f = parse_functional(functional)
    if f.kind not in ("mean", "median", "quantile"):
        raise ParameterError("functional", str(f), "the Bayesian bootstrap here draws the mean, the median "
                             "or a quantile (coverage: binomial_coverage)")
    rng = np.random.default_rng(rng)
    ys = np.sort(np.asarray(y, dtype=float))
    if f.kind != "mean":
        cdf = np.cumsum(quantile_distribution(ys.size, float(f.q)))
        return ys[np.minimum(np.searchsorted(cdf, rng.random(int(draws)) * cdf[-1]), ys.size - 1)]
    out = np.empty(int(draws))
    for start in range(0, out.size, CHUNK):
        g = rng.standard_exponential((min(CHUNK, out.size - start), ys.size))   # Dirichlet(1, …, 1) × Σg
        out[start:start + g.shape[0]] = (g @ ys) / g.sum(axis=1)
    return out


def beta_hdi(a: float, b: float, prob: float) -> tuple[float, float]:
    """Highest-density interval of Beta(a, b) for a, b ≥ 1: the shortest interval of mass ``prob``
    (one-sided at 0 or 1 where the density is monotone)."""
    dist = stats.beta(a, b)
    if a <= 1.0 and b <= 1.0:
        raise ParameterError("beta", (a, b), "needs a ≥ 1 or b ≥ 1 with a unimodal or monotone density")
    if a <= 1.0:
        return 0.0, float(dist.ppf(prob))
    if b <= 1.0:
        return float(dist.ppf(1.0 - prob)), 1.0
    res = optimize.minimize_scalar(lambda p: dist.ppf(p + prob) - dist.ppf(p), bounds=(0.0, 1.0 - prob),
                                   method="bounded", options={"xatol": 1e-12})
    return float(dist.ppf(res.x)), float(dist.ppf(res.x + prob))


def binomial_coverage(y, eps: float, c: float, *, draws: int = DEFAULT_DRAWS, hdi_prob: float = 0.95,
                      prior_h0: float = 0.5, threshold: float = DEFAULT_THRESHOLD,
                      rng: np.random.Generator | int | None = None, family: str = "none") -> FunctionalResult:
    """The binomial interval test of H0: F = P(d ≤ ε) ≥ c, F ~ U(0, 1) (module docstring): exact
    posterior Beta(k + 1, n − k + 1), its HDI, P(H0 | y), B01 and κ; ``draws`` draws for figures."""
    y = np.asarray(y, dtype=float)
    n, k = y.size, int(np.count_nonzero(y <= eps))
    a, b = k + 1.0, n - k + 1.0
    # P(Beta(k + 1, n − k + 1) ≥ c) = P(Binomial(n + 1, c) ≤ k)
    posterior = H0Probability(*log_binomial_tails(n + 1, c, k))
    prior = H0Probability(math.log1p(-c), math.log(c))
    return summarise(Functional("coverage", c=c), family, eps, n, posterior=posterior, prior=prior,
                     no_prior_reason=None, hdi=beta_hdi(a, b, hdi_prob), posterior_mean=a / (a + b),
                     draws=stats.beta.rvs(a, b, size=draws, random_state=np.random.default_rng(rng)),
                     method="binomial", hdi_prob=hdi_prob, prior_h0=prior_h0, threshold=threshold,
                     notes=[f"{k} of {n} samples within ε = {eps:g}; F ~ U(0, 1), "
                            f"posterior Beta({k + 1}, {n - k + 1})"])


def bootstrap_functional(y, functional: str | Functional, eps: float, *, draws: int = DEFAULT_DRAWS,
                         hdi_prob: float = 0.95, prior_h0: float = 0.5, threshold: float = DEFAULT_THRESHOLD,
                         random_seed: int | None = None, source: str = "argument") -> FunctionalResult:
    """Family-free PE and MC on ``functional`` (``family = "none"``): the Bayesian bootstrap for the
    mean, the median and the quantiles, the binomial test for the coverage. θ_l, a parameter of a
    family, is refused."""
    f = parse_functional(functional, source)
    y = checked_data(y, source)
    eps = as_eps(eps, source)
    hdi_prob, prior_h0, threshold = check_probabilities(source, hdi_prob=hdi_prob, prior_h0=prior_h0,
                                                        threshold=threshold)
    draws = check_count("draws", draws, 100, source)
    if f.kind == "location":
        raise ParameterError("functional", "location", "θ_l is a parameter of a likelihood family; "
                             "family-free inference needs mean, median, quantile:q or coverage", source)
    if is_point_mass(y):
        return point_mass(float(y[0]), f, eps, "none", y.size, hdi_prob=hdi_prob, prior_h0=prior_h0,
                          threshold=threshold)
    rng = np.random.default_rng(random_seed)
    if f.kind == "coverage":
        return binomial_coverage(y, eps, float(f.c), draws=draws, hdi_prob=hdi_prob, prior_h0=prior_h0,
                                 threshold=threshold, rng=rng)
    common = dict(prior=None, no_prior_reason=NO_PRIOR, method="bayesian-bootstrap", hdi_prob=hdi_prob,
                  prior_h0=prior_h0, threshold=threshold)
    values = bayesian_bootstrap(y, f, draws, rng)
    if f.kind == "mean":
        return summarise(f, "none", eps, y.size, posterior=H0Probability.from_draws(f.h0(values, eps)),
                         hdi=hdi_of_draws(values, hdi_prob), posterior_mean=float(np.mean(values)),
                         draws=values, **common)
    ys = np.sort(y)
    pmf = quantile_distribution(ys.size, float(f.q))
    k = int(np.count_nonzero(ys <= eps))
    # P(Q_q ≤ ε) = P(Beta(k, n − k) ≥ q) = P(Binomial(n − 1, q) ≤ k − 1)
    posterior = H0Probability(*log_binomial_tails(ys.size - 1, float(f.q), k - 1))
    return summarise(f, "none", eps, y.size, posterior=posterior, hdi=discrete_hdi(ys, pmf, hdi_prob),
                     posterior_mean=float(pmf @ ys), draws=values,
                     notes=[f"exact: {k} of {y.size} samples within ε; the quantile's posterior lies on the "
                            f"observed values"], **common)
