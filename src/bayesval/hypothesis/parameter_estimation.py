"""Hypothesis testing as parameter estimation: 95 % HDI of θ_l against the ROPE [0, ε] (§2.1.4, §4.4).

Statistical model (Eqs. 4.4, 5.2, 5.3): θ_l ~ U(0, 1), nuisance parameters constant (computed from
the data) or with the family's priors, likelihood from the family. Decision (Fig. 2.4): ``valid``
if the HDI lies inside [0, ε], ``invalid`` if it lies wholly above ε, ``inconclusive`` otherwise.

Two ways to the posterior, chosen by ``method="auto"``:

* ``"quadrature"`` when the family has no unknown nuisance parameter: the marginal posterior of θ is
  tabulated exactly (:mod:`bayesval.hypothesis.marginal`); HDI and P(θ ≤ ε | y) are exact up to the
  grid, and iid draws by inverse CDF fill the InferenceData (for the posterior predictive check);
* ``"nuts"`` otherwise (:mod:`bayesval.hypothesis.sampling`), with diagnostics and one retry.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from bayesval.errors import ParameterError
from bayesval.hypothesis._inputs import as_data, as_eps, as_family
from bayesval.hypothesis.evidence import check_probability
from bayesval.hypothesis.marginal import split_evidence
from bayesval.hypothesis.results import Diagnostics, ParameterEstimationResult
from bayesval.hypothesis.sampling import THETA, sample_nuts
from bayesval.likelihood.base import Family, Parameterisation

Method = Literal["auto", "quadrature", "nuts"]


def hdi_of_draws(draws: np.ndarray, hdi_prob: float) -> tuple[float, float]:
    """Shortest interval holding ``hdi_prob`` of the draws (the same as ``arviz.hdi``)."""
    x = np.sort(np.asarray(draws, dtype=float).ravel())
    n = x.size
    k = int(np.floor(hdi_prob * n))
    widths = x[k:] - x[: n - k]
    i = int(np.argmin(widths))
    return float(x[i]), float(x[i + k])


def hdi_mcse(draws: np.ndarray, hdi_prob: float, n_batches_per_chain: int = 2) -> tuple[float, float]:
    """Monte Carlo standard error of the HDI bounds by batch means over contiguous batches within
    each chain (draws shaped (chain, draw)).

    The endpoints of a shortest interval converge at the rate n^(−1/3) (Kim & Pollard 1990, the
    "shorth"), not n^(−1/2): the full-sample standard error is the sd of the B batch HDIs times
    B^(−1/3). Checked against the spread of independent replicates in the tests (slightly
    conservative for skewed posteriors)."""
    x = np.asarray(draws, dtype=float)
    if x.ndim == 1:
        x = x[None, :]
    size = x.shape[1] // n_batches_per_chain
    if size < 50:
        return float("nan"), float("nan")
    bounds = np.array([hdi_of_draws(x[c, b * size:(b + 1) * size], hdi_prob)
                       for c in range(x.shape[0]) for b in range(n_batches_per_chain)])
    se = bounds.std(axis=0, ddof=1) / bounds.shape[0] ** (1.0 / 3.0)
    return float(se[0]), float(se[1])


def rope_decision(hdi: tuple[float, float], eps: float) -> str:
    """Fig. 2.4: HDI inside [0, ε] → valid; wholly above ε → invalid; overlapping → inconclusive."""
    lo, hi = hdi
    if hi <= eps:
        return "valid"
    if lo > eps:
        return "invalid"
    return "inconclusive"


def parameter_estimation(y, family: Family | str, eps: float, hdi_prob: float = 0.95, *,
                         method: Method = "auto", parameterisation: Parameterisation = "location",
                         draws: int = 1000, tune: int = 1000, chains: int = 4, random_seed: int | None = None,
                         source: str = "argument") -> ParameterEstimationResult:
    """Posterior of θ_l, its HDI, P(θ_l ≤ ε | y) and the ROPE decision (§4.4).

    Parameters
    ----------
    y : relative differences d_x (1-D).
    family : a :class:`~bayesval.likelihood.base.Family` or its scipy.stats name.
    eps : upper limit ε of the ROPE [0, ε] (Table 5.4).
    hdi_prob : probability mass of the HDI (0.95 in the thesis).
    method : "auto" (quadrature when there is no unknown nuisance parameter, else NUTS),
        "quadrature" or "nuts".
    draws, tune, chains, random_seed : sampler settings (for quadrature: the number of iid draws kept).
    """
    import arviz as az

    fam = as_family(family)
    y = as_data(y, source)
    eps = as_eps(eps, source)
    hdi_prob = check_probability("hdi_prob", hdi_prob, source)
    constants = fam.constants(y)
    priors = dict(fam.nuisance_priors(y))
    if method == "auto":
        method = "quadrature" if not priors else "nuts"
    if method not in ("quadrature", "nuts"):
        raise ParameterError("method", method, "must be 'auto', 'quadrature' or 'nuts'", source)
    if method == "quadrature" and priors:
        raise ParameterError("method", method, f"quadrature needs a family without unknown nuisance "
                             f"parameters; {fam.name} has {sorted(priors)}", source)
    warnings: list[str] = []
    if method == "quadrature":
        split = split_evidence(fam, y, eps, parameterisation)
        grid = split.grid()
        hdi = grid.hdi(hdi_prob)
        mcse = (0.0, 0.0)
        p_h0 = float(np.exp(split.log_p_h0))
        rng = np.random.default_rng(random_seed)
        theta = grid.draws(chains * draws, rng).reshape(chains, draws)
        idata = az.from_dict(posterior={THETA: theta})
        err = float(split.h0.error + split.h1.error)
        d = Diagnostics(method="quadrature", draws=chains * draws, quadrature_error=err,
                        rhat_max=None, ess_bulk_min=float(chains * draws), ess_tail_min=float(chains * draws),
                        divergences=0)
        post_mean = float(np.trapezoid(grid.theta * grid.density, grid.theta))
    else:
        idata, d = sample_nuts(fam, y, constants, priors, parameterisation=parameterisation, draws=draws,
                               tune=tune, chains=chains, random_seed=random_seed)
        theta = idata.posterior[THETA].values
        hdi = tuple(float(v) for v in az.hdi(theta.ravel(), hdi_prob=hdi_prob))
        mcse = hdi_mcse(theta, hdi_prob)
        p_h0 = float(np.mean(theta <= eps))
        post_mean = float(theta.mean())
        if not d.passed:
            warnings.extend(d.messages)
    decision = rope_decision(hdi, eps)
    if decision == "valid" and warnings:
        warnings.append("decision 'valid' comes from a run that failed its diagnostics")
    return ParameterEstimationResult(family=fam.name, eps=eps, hdi=hdi, hdi_prob=hdi_prob, hdi_mcse=mcse,
                                     p_h0=p_h0, decision=decision, method=method, diagnostics=d,
                                     posterior_mean=post_mean, warnings=warnings, idata=idata)
