"""Hypothesis testing as parameter estimation: 95 % HDI of θ_l against the ROPE [0, ε] (§2.1.4, §4.4).

Statistical model (Eqs. 4.4, 5.2, 5.3): θ_l ~ U(0, 1), nuisance parameters constant (computed from
the data) or with the family's priors, likelihood from the family. Decision (Fig. 2.4): ``valid``
if the HDI lies inside [0, ε], ``invalid`` if it lies wholly above ε, ``inconclusive`` otherwise.

Two ways to the posterior:

* ``"quadrature"`` (chosen by ``method="auto"`` whenever the family has at most
  :data:`~bayesval.hypothesis.marginal.MAX_QUADRATURE_NUISANCE` nuisance parameters with priors — all
  families of the thesis): the marginal posterior of θ is tabulated from the same exact integrals as
  the model comparison (:func:`~bayesval.hypothesis.marginal.split_evidence`, cached per dataset),
  nuisance parameters integrated out by adaptive Gauss–Hermite quadrature. P(θ ≤ ε | y) is the ratio
  of the two integrals; the HDI comes from the tabulated density, and ``hdi_mcse`` holds the
  *quadrature* error estimate of its bounds (Gauss–Hermite order and node spacing), not a Monte
  Carlo error. Joint draws (θ, η) for the InferenceData — θ by inverse CDF, η | θ from the Gaussian
  conditional corrected by sampling-importance-resampling against the exact joint density — feed
  the posterior predictive check; a low effective sample size of the SIR weights is warned about.
  No sampler, no compilation.
* ``"nuts"`` (:mod:`bayesval.hypothesis.sampling`): nutpie NUTS with diagnostics and one retry;
  ``hdi_mcse`` is the batch-means Monte Carlo error of the HDI bounds.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from bayesval.errors import ParameterError
from bayesval.hypothesis import diagnostics as diag
from bayesval.hypothesis._inputs import as_data, as_eps, as_family, check_probability
from bayesval.hypothesis.decisions import rope_decision
from bayesval.hypothesis.hdi import hdi_mcse, hdi_of_draws
from bayesval.hypothesis.marginal import (
    MAX_QUADRATURE_NUISANCE,
    joint_draws,
    split_evidence,
    tabulate_posterior,
)
from bayesval.hypothesis.results import Diagnostics, ParameterEstimationResult
from bayesval.hypothesis.sampling import THETA, likelihood_bounded_at, sample_nuts
from bayesval.likelihood.base import Family, Parameterisation

Method = Literal["auto", "quadrature", "nuts"]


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
    method : "auto" (quadrature when there are at most ``MAX_QUADRATURE_NUISANCE`` nuisance
        parameters with priors — every thesis family — else NUTS), "quadrature" or "nuts".
    draws, tune, chains, random_seed : sampler settings; for quadrature ``chains × draws`` joint
        draws are kept in the InferenceData (``tune`` is unused) and ``random_seed`` seeds them.
    """

    fam = as_family(family)
    y = as_data(y, source)
    eps = as_eps(eps, source)
    hdi_prob = check_probability("hdi_prob", hdi_prob, source)
    constants = fam.constants(y)
    priors = dict(fam.nuisance_priors(y))
    auto = method == "auto"
    if auto:
        method = "quadrature" if len(priors) <= MAX_QUADRATURE_NUISANCE else "nuts"
    if method not in ("quadrature", "nuts"):
        raise ParameterError("method", method, "must be 'auto', 'quadrature' or 'nuts'", source)
    if method == "quadrature" and len(priors) > MAX_QUADRATURE_NUISANCE:
        raise ParameterError("method", method, f"quadrature handles at most {MAX_QUADRATURE_NUISANCE} "
                             f"nuisance parameters; {fam.name} has {sorted(priors)}", source)
    warnings: list[str] = []
    if method == "quadrature":
        try:
            idata, d, hdi, mcse, p_h0, post_mean = _quadrature(fam, y, eps, hdi_prob, parameterisation,
                                                               chains, draws, random_seed, warnings)
            if not all(np.isfinite(hdi)):
                raise FloatingPointError(f"non-finite HDI {hdi}")
        except (FloatingPointError, IndexError, ValueError, ZeroDivisionError) as exc:
            if not auto:
                raise
            # the tabulated posterior broke down (e.g. log m(θ) non-finite at every node): sample it
            warnings.append(f"quadrature failed ({type(exc).__name__}: {exc}); sampled with NUTS instead")
            method = "nuts"
    if method == "nuts":
        idata, d = sample_nuts(fam, y, constants, priors, parameterisation=parameterisation, draws=draws,
                               tune=tune, chains=chains, random_seed=random_seed)
        theta = idata.posterior[THETA].values
        hdi = hdi_of_draws(theta, hdi_prob)
        mcse = hdi_mcse(theta, hdi_prob)
        p_h0 = float(np.mean(theta <= eps))
        post_mean = float(theta.mean())
        if not d.passed:
            warnings.extend(d.messages)
    decision = rope_decision(hdi, eps)
    if decision == "valid" and not d.passed:
        warnings.append("decision 'valid' comes from a run that failed its diagnostics")
    return ParameterEstimationResult(family=fam.name, eps=eps, hdi=hdi, hdi_prob=hdi_prob, hdi_mcse=mcse,
                                     p_h0=p_h0, decision=decision, method=method, diagnostics=d,
                                     posterior_mean=post_mean, warnings=warnings, idata=idata)


def _quadrature(fam: Family, y: np.ndarray, eps: float, hdi_prob: float, parameterisation: Parameterisation,
                chains: int, draws: int, random_seed: int | None, warnings: list[str]):
    """PE from the tabulated marginal posterior of θ, plus SIR joint draws for the InferenceData."""
    import arviz as az

    split = split_evidence(fam, y, eps, parameterisation)
    table = tabulate_posterior(split)
    grid = table.grid
    hdi = grid.hdi(hdi_prob)
    mcse = table.hdi_error(hdi_prob)
    p_h0 = float(np.exp(split.log_p_h0))
    rng = np.random.default_rng(random_seed)
    joint = joint_draws(split, table, chains * draws, rng)
    posterior = {THETA: joint.theta.reshape(chains, draws)}
    posterior.update({k: v.reshape(chains, draws) for k, v in joint.nuisance.items()})
    idata = az.from_dict(posterior=posterior)
    d = Diagnostics(method="quadrature", draws=chains * draws,
                    quadrature_error=float(split.h0.error + split.h1.error), rhat_max=None,
                    ess_bulk_min=joint.ess, ess_tail_min=joint.ess, divergences=0)
    priors = dict(fam.nuisance_priors(y))
    if priors:       # a prior that truncates the posterior is flagged as on the NUTS path
        constants = fam.constants(y)

        def support_bound(name: str, bound: float) -> bool:
            return likelihood_bounded_at(fam, y, constants, priors, parameterisation, idata.posterior,
                                         name, bound)

        checked = diag.check_idata(idata, list(priors), priors, method="quadrature",
                                   support_bound=support_bound)
        d.bound_fraction = checked.bound_fraction
        d.messages.extend(m for m in checked.messages if "against a bound" in m)
        d.passed = not d.messages
        warnings.extend(d.messages)
    if joint.ess < min(diag.ESS_MIN, 0.5 * chains * draws):
        msg = (f"importance-resampled joint draws have an effective sample size of {joint.ess:.0f} "
               f"of {joint.n_proposals} proposals (largest weight {joint.max_weight:.2g}); the HDI and "
               f"P(θ ≤ ε) are unaffected, the posterior predictive check rests on few distinct draws")
        d.messages.append(msg)
        warnings.append(msg)
    post_mean = float(np.trapezoid(grid.theta * grid.density, grid.theta))
    return idata, d, hdi, mcse, p_h0, post_mean
