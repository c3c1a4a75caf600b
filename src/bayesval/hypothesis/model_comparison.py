"""Hypothesis testing as model comparison: Bayes factor B01 of H0: θ_l ≤ ε vs H1: θ_l > ε (§2.2.3, §4.5).

* ``method="default"``: the marginal likelihoods of the H0- and H1-restricted models (θ_l ~ U(0, ε)
  and U(ε, 1), nuisance as in §4.4), p(y | H) = (1/|I_H|)∫_{I_H} m(θ) dθ, by exact integration in log
  space (:mod:`bayesval.hypothesis.marginal`); B01 = p(y | H0)/p(y | H1) (Eq. 2.8). Finite at any
  strength of evidence; the error estimate sums the Gauss–Kronrod and Gauss–Hermite estimates.
* ``method="model-index"``: the thesis's hierarchical model (Eqs. 4.5, 5.4, 5.5) — a categorical model
  index m with Pr(m = 0) = prior_h0, one θ and one set of nuisance parameters per sub-model, a shared
  likelihood — sampled by PyMC (NUTS + a Gibbs step for m); B01 from the posterior odds (Eq. 2.13).
  Where the chains never visit one model, only a bound is supported ("B01 > N").

Confidence κ (Eqs. 2.9/2.10), category (Table 2.1) and decision (κ ≥ threshold) come from
:mod:`bayesval.hypothesis.evidence`.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

from bayesval.errors import ParameterError
from bayesval.hypothesis import diagnostics as diag
from bayesval.hypothesis._inputs import as_data, as_eps, as_family
from bayesval.hypothesis.evidence import (
    DEFAULT_THRESHOLD,
    bf01_float,
    category,
    check_probability,
    confidence,
    decide,
)
from bayesval.hypothesis.marginal import split_evidence, split_evidence_scan
from bayesval.hypothesis.results import Diagnostics, ModelComparisonResult
from bayesval.likelihood.base import Family, Parameterisation

Method = Literal["default", "model-index"]
LN10 = math.log(10.0)
#: error estimate of log10 B01 above which the default method warns (the category bounds are 0.48 apart)
MAX_QUADRATURE_ERROR = 0.05


def _finish(fam, eps, method, log10_bf01, err, bound, prior_h0, threshold, d, warnings, **extra):
    kappa = confidence(log10_bf01, prior_h0)
    decision = decide(kappa, threshold)
    if decision == "valid" and not d.passed:
        warnings.append("decision 'valid' comes from a run that failed its diagnostics")
    return ModelComparisonResult(family=fam.name, eps=eps, method=method, log10_bf01=float(log10_bf01),
                                 log10_bf01_error=float(err), bf01=None if bound else bf01_float(log10_bf01),
                                 bf01_bound=bound, confidence=kappa, category=category(log10_bf01),
                                 decision=decision, prior_h0=prior_h0, threshold=threshold, diagnostics=d,
                                 warnings=warnings, **extra)


def model_comparison(y, family: Family | str, eps: float, prior_h0: float = 0.5, *,
                     method: Method = "default", threshold: float = DEFAULT_THRESHOLD,
                     parameterisation: Parameterisation = "location", draws: int = 1000, tune: int = 1000,
                     chains: int = 4, random_seed: int | None = None,
                     source: str = "argument") -> ModelComparisonResult:
    """Bayes factor B01, confidence κ, Table 2.1 category and decision for H0: θ_l ≤ ε (Eq. 4.3).

    ``prior_h0`` is Pr(H0) (0.5 in the thesis); ``threshold`` the κ needed for ``valid`` (§4.5).
    ``draws``/``tune``/``chains``/``random_seed`` apply to ``method="model-index"`` only.
    """
    fam = as_family(family)
    y = as_data(y, source)
    eps = as_eps(eps, source)
    prior_h0 = check_probability("prior_h0", prior_h0, source)
    threshold = check_probability("threshold", threshold, source)
    if method == "default":
        return _from_split(fam, y, eps, split_evidence(fam, y, eps, parameterisation), prior_h0, threshold,
                           source)
    if method == "model-index":
        return _model_index(fam, y, eps, prior_h0, threshold, parameterisation, draws, tune, chains,
                            random_seed)
    raise ParameterError("method", method, "must be 'default' or 'model-index'", source)


def model_comparison_scan(y, family: Family | str, eps_values, prior_h0: float = 0.5, *,
                          threshold: float = DEFAULT_THRESHOLD,
                          parameterisation: Parameterisation = "location",
                          source: str = "argument") -> list[ModelComparisonResult]:
    """:func:`model_comparison` (default method) at each ε of ``eps_values``, ascending.

    One pass of quadrature over [0, 1] serves every ε (:func:`~bayesval.hypothesis.marginal.
    split_evidence_scan`); each result equals a separate call to ``rtol`` of the evidence.
    """
    fam = as_family(family)
    y = as_data(y, source)
    eps = sorted({as_eps(e, source) for e in eps_values})
    prior_h0 = check_probability("prior_h0", prior_h0, source)
    threshold = check_probability("threshold", threshold, source)
    splits = split_evidence_scan(fam, y, eps, parameterisation)
    return [_from_split(fam, y, e, s, prior_h0, threshold, source) for e, s in zip(eps, splits, strict=True)]


def _from_split(fam: Family, y: np.ndarray, eps: float, split, prior_h0: float, threshold: float,
                source: str) -> ModelComparisonResult:
    """B01 = p(y | H0)/p(y | H1) (Eq. 2.8) from the two restricted integrals of m(θ)."""
    ln_h0 = split.h0.log_value - math.log(eps)
    ln_h1 = split.h1.log_value - math.log1p(-eps)
    log10_bf01 = (ln_h0 - ln_h1) / LN10
    err = (split.h0.error + split.h1.error) / LN10
    d = Diagnostics(method="quadrature", quadrature_error=float(split.h0.error + split.h1.error))
    warnings: list[str] = []
    if err > MAX_QUADRATURE_ERROR:
        d.passed = False
        d.messages.append(f"quadrature error estimate of log10 B01 is {err:.3g} "
                          f"(> {MAX_QUADRATURE_ERROR})")
        warnings.extend(d.messages)
    if not (math.isfinite(ln_h0) or math.isfinite(ln_h1)):
        raise ParameterError("y", f"{y.size} values", f"the likelihood of {fam.name} is zero on all of "
                             f"[0, 1]; B01 is undefined", source)
    if not (math.isfinite(ln_h0) and math.isfinite(ln_h1)):
        # one hypothesis is impossible under the data (a bounded support excludes all of it):
        # B01 is exactly 0 or infinite, not an overflow
        empty, value = (f"[0, {eps:g}]", "0") if not math.isfinite(ln_h0) else (f"[{eps:g}, 1]", "∞")
        log10_bf01, err = (-math.inf if value == "0" else math.inf), 0.0
        warnings.append(f"the likelihood of {fam.name} is zero on all of {empty}: B01 = {value} exactly")
    return _finish(fam, eps, "default", log10_bf01, err, None, prior_h0, threshold, d, warnings,
                   log_marginal_h0=float(ln_h0), log_marginal_h1=float(ln_h1))


def build_model_index(family: Family, y, eps: float, prior_h0: float = 0.5,
                      parameterisation: Parameterisation = "location"):
    """The hierarchical model of Eqs. 4.5/5.4/5.5 as a PyMC model (variables m, theta_0, theta_1, …)."""
    import pymc as pm

    constants = family.constants(y)
    priors = dict(family.nuisance_priors(y))
    with pm.Model() as model:
        m = pm.Categorical("m", p=np.array([prior_h0, 1.0 - prior_h0]))
        t0 = pm.Uniform("theta_0", lower=0.0, upper=eps)
        t1 = pm.Uniform("theta_1", lower=eps, upper=1.0)
        is0 = pm.math.eq(m, 0)
        theta = pm.math.switch(is0, t0, t1)
        nuisance = {}
        for name, p in priors.items():
            sub = [p.pymc(f"{name}_{k}") for k in (0, 1)]
            nuisance[name] = pm.math.switch(is0, sub[0], sub[1])
        family.pymc_dist("y_obs", theta, nuisance, constants, parameterisation, observed=np.asarray(y))
    return model, priors


def _model_index(fam, y, eps, prior_h0, threshold, parameterisation, draws, tune, chains, random_seed):
    import arviz as az
    import pymc as pm

    model, priors = build_model_index(fam, y, eps, prior_h0, parameterisation)
    with model:
        idata = pm.sample(draws=draws, tune=tune, chains=chains, cores=1, random_seed=random_seed,
                          progressbar=False, compute_convergence_checks=False)
    m = idata.posterior["m"].values
    n = m.size
    n0 = int(np.sum(m == 0))
    prior_log10_odds = math.log10(prior_h0 / (1.0 - prior_h0))
    sub_priors = {f"{k}_{i}": p for k, p in priors.items() for i in (0, 1)}
    d = diag.check_idata(idata, ["theta_0", "theta_1", *sub_priors], {}, method="model-index")
    warnings: list[str] = []
    bound = None
    if n0 == n or n0 == 0:
        # all N draws in one model: posterior odds ≥ N (had one draw fallen in the other, N−1 : 1)
        log10_post = math.log10(n) if n0 == n else -math.log10(n)
        log10_bf01 = log10_post - prior_log10_odds
        rel = ">" if n0 == n else "<"
        value = 10 ** abs(log10_bf01)
        bound = f"B01 {rel} {value:.0f}" if n0 == n else f"B01 < 1/{value:.0f}"
        err = float("nan")
        warnings.append(f"all {n} draws of the model index are in M{0 if n0 == n else 1}: only the bound "
                        f"{bound} is supported (use method='default' for a finite value)")
        # the sub-model never visited has no posterior draws worth diagnosing
        d.messages = [msg for msg in d.messages if "R-hat" not in msg and "ESS" not in msg]
        d.passed = not d.messages
    else:
        p0 = n0 / n
        log10_bf01 = math.log10(p0 / (1.0 - p0)) - prior_log10_odds
        ind = (m == 0).astype(float)
        ess = float(az.ess(ind)) if np.std(ind) > 0 else float(n)
        se_p = math.sqrt(p0 * (1 - p0) / max(ess, 1.0))
        err = se_p / (p0 * (1 - p0) * LN10)
    if not d.passed:
        warnings.extend(d.messages)
    result = _finish(fam, eps, "model-index", log10_bf01, err, bound, prior_h0, threshold, d, warnings)
    result.idata = idata
    return result
