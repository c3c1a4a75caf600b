"""Posterior predictive checks (§2.1.5): Bayesian p-values Pr(T_sim ≥ T_obs | y) (Eq. 2.5).

ArviZ's ``plot_bpv`` reports the other tail, Pr(T_sim ≤ T_obs); here the thesis's convention holds,
so p < 0.5 means the observed statistic is larger than the model predicts (Table 5.5).

Statistics T: the mean (as the thesis), the standard deviation, the median and the 95 % quantile.
The model is ``biased`` when any p-value leaves the band. Default band [0.1, 0.9]: "close to zero
or one" (§2.1.5) while keeping false alarms rare with four statistics — on correctly specified
synthetic beta data the band [0.2, 0.8] flagged 2 of 13 datasets. The thesis's own, stricter
judgement (TC1 rejects RWA at p = 0.15 for the mean, Table 5.5; TC2 accepts p ≈ 0.8 as "slight
bias", §5.4.2.2) corresponds to ``band=(0.2, 0.8)``. By default a biased metric is excluded from
the final decision, as §5.3.2.2 recommends; the result says so.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from bayesval.errors import ParameterError
from bayesval.hypothesis._inputs import as_data, as_family
from bayesval.hypothesis.results import PPCResult
from bayesval.hypothesis.sampling import THETA
from bayesval.likelihood.base import Family, Parameterisation

DEFAULT_BAND = (0.1, 0.9)

#: summary statistics T(y) along the last axis.
STATISTICS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "mean": lambda x: np.mean(x, axis=-1),
    "sd": lambda x: np.std(x, axis=-1),
    "median": lambda x: np.median(x, axis=-1),
    "q95": lambda x: np.quantile(x, 0.95, axis=-1),
}


def bayesian_p_value(t_sim: np.ndarray, t_obs: float) -> float:
    """Pr(T_sim ≥ T_obs | y) (Eq. 2.5) from simulated statistics."""
    t_sim = np.asarray(t_sim, dtype=float)
    return float(np.mean(t_sim >= t_obs))


def posterior_predictive_check(y, family: Family | str, idata, *,
                               band: tuple[float, float] = DEFAULT_BAND, n_draws: int = 500,
                               exclude_biased: bool = True, random_seed: int | None = None,
                               parameterisation: Parameterisation = "location",
                               statistics: dict[str, Callable] | None = None) -> PPCResult:
    """Bayesian p-values of ``statistics`` from ``n_draws`` posterior predictive datasets of len(y).

    ``idata`` is an :class:`arviz.InferenceData`, or a parameter-estimation result (its ``.idata``),
    holding ``theta`` and the family's nuisance parameters.
    """
    fam = as_family(family)
    y = as_data(y)
    lo, hi = (float(band[0]), float(band[1]))
    if not (0.0 <= lo < hi <= 1.0):
        raise ParameterError("band", band, "must satisfy 0 ≤ lower < upper ≤ 1")
    idata = getattr(idata, "idata", idata)
    post = idata.posterior
    constants = fam.constants(y)
    names = list(fam.nuisance_priors(y))
    missing = [n for n in [THETA, *names] if n not in post]
    if missing:
        raise ParameterError("posterior", sorted(post.data_vars), f"lacks {missing} for {fam.name}")
    rng = np.random.default_rng(random_seed)
    theta = post[THETA].values.ravel()
    pick = rng.choice(theta.size, size=min(n_draws, theta.size), replace=False)
    nuisance = {n: post[n].values.ravel()[pick] for n in names}
    sims = fam.sample(theta[pick], nuisance, constants, y.size, rng, parameterisation)
    stats = statistics or STATISTICS
    p_values, observed = {}, {}
    for name, fn in stats.items():
        t_obs = float(fn(y))
        observed[name] = t_obs
        p_values[name] = bayesian_p_value(fn(sims), t_obs)
    biased = any(not (lo <= p <= hi) for p in p_values.values())
    excluded = bool(biased and exclude_biased)
    if biased:
        out = [f"{k} (p = {v:.2f})" for k, v in p_values.items() if not (lo <= v <= hi)]
        note = (f"statistical model biased: {', '.join(out)} outside [{lo:g}, {hi:g}]; "
                + ("excluded from the final decision (§5.3.2.2)" if excluded else
                   "kept in the final decision on request"))
    else:
        note = f"all p-values within [{lo:g}, {hi:g}]"
    return PPCResult(p_values=p_values, observed=observed, band=(lo, hi), biased=biased,
                     excluded_from_decision=excluded, n_draws=int(pick.size), note=note)
