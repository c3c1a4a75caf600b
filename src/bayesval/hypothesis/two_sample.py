"""Two-sample (non-parallel) validation: the relative difference of a functional of two groups.

The thesis compares the models sample by sample (§4.2); measured runs are not paired with simulations
(§6.3, "non-parallel data"): a test track gives some runs at payloads known only roughly, the abstract
model a distribution over the uncertain conditions. The question becomes a two-sample one:

    H0: r = |F(A) − F(M)| / |F(M)| ≤ ε,

for a functional F (mean, median or a quantile) of the metric in group A (the abstract model) and
group M (the measured or reference runs). Each group's posterior of F is computed alone — the groups
are independent — by the Bayesian bootstrap (Rubin 1981, ``family = "none"``, the default), a
likelihood family, or the family average; the posterior of r is that of the two posteriors' draws
combined pairwise. Parameter estimation: the HDI of r against [0, ε]; model comparison: κ = P(H0 | y)
against the threshold (§4.5). B01 is not defined: the Bayesian bootstrap has no proper prior, and a
family's prior of r is not computed here.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from bayesval.errors import ParameterError
from bayesval.hypothesis._inputs import as_eps, check_count, check_probabilities
from bayesval.hypothesis.bootstrap import DEFAULT_DRAWS, bayesian_bootstrap
from bayesval.hypothesis.decisions import DEFAULT_THRESHOLD
from bayesval.hypothesis.functionals import (
    Functional,
    FunctionalResult,
    H0Probability,
    checked_data,
    parse_functional,
    summarise,
)
from bayesval.hypothesis.hdi import hdi_of_draws

__all__ = ["GROUP_FUNCTIONALS", "group_draws", "two_sample_hypothesis"]

#: the functionals a two-sample test compares: each is defined for one group alone (coverage and θ_l
#: are functionals of the paired d, not of a group)
GROUP_FUNCTIONALS = ("mean", "median", "quantile")

NO_PRIOR_R = ("B01 is not defined: the prior of the relative difference r is not computed (the Bayesian "
              "bootstrap has none); κ = P(H0 | y)")


def group_draws(y, f: Functional, family, draws: int, random_seed: int | None, source: str) -> np.ndarray:
    """Posterior draws of F for one group: Bayesian bootstrap (``"none"``) or the functional's
    posterior under a family or the family average (:func:`bayesval.hypothesis.inference`)."""
    if isinstance(family, str) and family == "none":
        return bayesian_bootstrap(y, f, draws, random_seed)
    from bayesval.hypothesis.inference import functional_hypothesis

    # ε does not enter the posterior of F; any valid value gives the same draws
    result = functional_hypothesis(y, f, 0.5, family, random_seed=random_seed, source=source)
    if result.draws is None or result.draws.size < 100:
        raise ParameterError("family", getattr(family, "name", family), "its posterior of "
                             f"{f} has too few draws for a two-sample test", source)
    rng = np.random.default_rng(random_seed)
    return rng.choice(np.asarray(result.draws, dtype=float), size=draws, replace=True)


def two_sample_hypothesis(a, m, functional: str | Functional, eps: float, *, family="none",
                          draws: int = DEFAULT_DRAWS, hdi_prob: float = 0.95,
                          threshold: float = DEFAULT_THRESHOLD, random_seed: int | None = None,
                          source: str = "argument", against_source: str = "argument") -> FunctionalResult:
    """H0: |F(a) − F(m)| / |F(m)| ≤ ε from the two groups' independent posteriors of F (module
    docstring). ``a``: the abstract model's metric values; ``m``: the measured (or reference) ones,
    not paired with ``a``. The result has the keys of a functional's result; ``name`` is
    ``relative_difference:F``."""
    f = parse_functional(functional, source)
    if f.kind not in GROUP_FUNCTIONALS:
        raise ParameterError("functional", str(f), "a two-sample test compares the mean, the median or a "
                             "quantile of the two groups", source)
    a = checked_data(a, source)
    m = checked_data(m, against_source)
    eps = as_eps(eps, source)
    hdi_prob, threshold = check_probabilities(source, hdi_prob=hdi_prob, threshold=threshold)
    draws = check_count("draws", draws, 100, source)
    seeds = np.random.SeedSequence(random_seed).generate_state(2)
    fa = group_draws(a, f, family, int(draws), int(seeds[0]), source)
    fm = group_draws(m, f, family, int(draws), int(seeds[1]), against_source)
    if np.any(fm == 0.0):
        raise ParameterError("against", against_source, f"{f} of the measured group is 0 in some posterior "
                             "draws: the relative difference is undefined", against_source)
    r = np.abs(fa - fm) / np.abs(fm)
    mean_a, mean_m = float(np.mean(fa)), float(np.mean(fm))
    how = "bayesian-bootstrap" if family == "none" else "posterior draws"
    symbol = f.symbol.replace("(d)", "(x)").replace("[d]", "[x]")
    result = summarise(f, getattr(family, "name", family), eps, a.size + m.size,
                       posterior=H0Probability.from_draws(r <= eps), prior=None, no_prior_reason=NO_PRIOR_R,
                       hdi=hdi_of_draws(r, hdi_prob), posterior_mean=float(np.mean(r)), draws=r,
                       method=f"two-sample {how}",
                       hdi_prob=hdi_prob, prior_h0=0.5, threshold=threshold,
                       notes=[f"{symbol}: posterior mean {mean_a:.6g} (n = {a.size}) "
                              f"against {mean_m:.6g} (n = {m.size}); groups independent, not paired"])
    return dataclasses.replace(result, name=f"relative_difference:{f}",
                               h0=f"|F(A) − F(M)| / |F(M)| ≤ {eps:g}, F = {f}")
