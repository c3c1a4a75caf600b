"""Hypothesis testing as model comparison: Bayes factor B01 of H0: θ_l ≤ ε vs H1: θ_l > ε (§2.2.3, §4.5).

* ``method="default"``: the marginal likelihoods of the H0- and H1-restricted models (θ_l ~ U(0, ε)
  and U(ε, 1), nuisance as in §4.4), p(y | H) = (1/|I_H|)∫_{I_H} m(θ) dθ, by exact integration in log
  space (a :class:`~bayesval.hypothesis.quadrature.DatasetEvidence`, built here or passed in as
  ``evidence`` and shared with parameter estimation and the ε scan); B01 = p(y | H0)/p(y | H1)
  (Eq. 2.8). Finite at any strength of evidence; the error estimate adds the θ-rule, nuisance-rule
  and rounding estimates of both integrals.
* ``method="model-index"``: the thesis's hierarchical model (Eqs. 4.5, 5.4, 5.5) — a categorical model
  index m with Pr(m = 0) = prior_h0, one θ and one set of nuisance parameters per sub-model, a shared
  likelihood — sampled by PyMC (NUTS + a Gibbs step for m); B01 from the posterior odds (Eq. 2.13).
  Its estimate (or, where every draw is in one model, the bound "B01 > N") is reported only when
  the chains have mixed: the index changed model at least ``MIN_SWITCHES_PER_CHAIN`` times per
  chain (tuning included) and R-hat ≤ 1.01. Otherwise the result says it cannot decide.

Confidence κ (Eqs. 2.9/2.10), category (Table 2.1) and decision (κ ≥ threshold) come from
:mod:`bayesval.hypothesis.evidence`. A result whose error estimate could move κ across the threshold
is a numerical failure (``numerical = "failed"``, decision ``inconclusive``); one that cannot is a note.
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
from bayesval.hypothesis.quadrature import DatasetEvidence, Split
from bayesval.hypothesis.results import Diagnostics, ModelComparisonResult
from bayesval.likelihood.base import Family, Parameterisation

Method = Literal["default", "model-index"]
LN10 = math.log(10.0)
#: error estimate of log10 B01 above which the default method notes it (the category bounds are 0.48 apart)
MAX_QUADRATURE_ERROR = 0.05
#: the model index must change model at least this often per chain (tuning included) to have mixed
MIN_SWITCHES_PER_CHAIN = 5
#: Monte Carlo standard errors of the model-index estimate that must not move the decision
MC_ERRORS = 2.0


def _finish(fam, eps, method, log10_bf01, err, bound, prior_h0, threshold, d: Diagnostics, warnings, notes,
            failed: str = "", **extra) -> ModelComparisonResult:
    """κ, category and decision from log10 B01; a numerical failure when ``err`` could move κ across
    the threshold (or ``failed`` says why the estimate is unusable)."""
    kappa = confidence(log10_bf01, prior_h0)
    decision = decide(kappa, threshold)
    kappa_range = None
    if not failed and math.isfinite(log10_bf01):
        if math.isfinite(err):
            kappa_range = (confidence(log10_bf01 - err, prior_h0), confidence(log10_bf01 + err, prior_h0))
            if {decide(k, threshold) for k in kappa_range} != {decision}:
                failed = (f"the error estimate ± {err:.3g} of log10 B01 = {log10_bf01:.4g} could move κ "
                          f"across the threshold (κ from {kappa_range[0]:.4g} to {kappa_range[1]:.4g})")
            elif err > MAX_QUADRATURE_ERROR:
                lo_k, hi_k = kappa_range
                notes.append(f"error estimate of log10 B01 is {err:.3g} (> {MAX_QUADRATURE_ERROR}); it "
                             f"cannot change the decision (κ from {lo_k:.4g} to {hi_k:.4g})")
        elif bound is None:
            failed = "log10 B01 has no finite error estimate"
    cat = category(log10_bf01)
    if failed:
        warnings.append(f"numerical failure, cannot decide: {failed}")
        decision = "inconclusive"
        cat = f"undetermined ({cat} at face value)"
        d.passed = False
    if decision == "valid" and not d.passed:
        warnings.append("decision 'valid' comes from a run that failed its diagnostics")
    return ModelComparisonResult(family=fam.name, eps=eps, method=method, log10_bf01=float(log10_bf01),
                                 log10_bf01_error=float(err), bf01=None if bound else bf01_float(log10_bf01),
                                 bf01_bound=bound, confidence=kappa, category=cat, decision=decision,
                                 prior_h0=prior_h0, threshold=threshold, diagnostics=d, warnings=warnings,
                                 confidence_range=kappa_range, numerical="failed" if failed else "ok",
                                 numerical_reason=failed or None, notes=notes, **extra)


def model_comparison(y, family: Family | str, eps: float, prior_h0: float = 0.5, *,
                     method: Method = "default", threshold: float = DEFAULT_THRESHOLD,
                     parameterisation: Parameterisation = "location", draws: int = 1000, tune: int = 1000,
                     chains: int = 4, random_seed: int | None = None, source: str = "argument",
                     evidence: DatasetEvidence | None = None) -> ModelComparisonResult:
    """Bayes factor B01, confidence κ, Table 2.1 category and decision for H0: θ_l ≤ ε (Eq. 4.3).

    ``prior_h0`` is Pr(H0) (0.5 in the thesis); ``threshold`` the κ needed for ``valid`` (§4.5).
    ``draws``/``tune``/``chains``/``random_seed`` apply to ``method="model-index"`` only;
    ``evidence`` (default method) is the dataset's shared :class:`DatasetEvidence`.
    """
    fam = as_family(family)
    y = as_data(y, source)
    eps = as_eps(eps, source)
    prior_h0 = check_probability("prior_h0", prior_h0, source)
    threshold = check_probability("threshold", threshold, source)
    if method == "default":
        ev = _evidence(y, fam, parameterisation, evidence, source)
        return _from_split(ev, ev.split(eps), prior_h0, threshold, source)
    if method == "model-index":
        return _model_index(fam, y, eps, prior_h0, threshold, parameterisation, draws, tune, chains,
                            random_seed)
    raise ParameterError("method", method, "must be 'default' or 'model-index'", source)


def model_comparison_scan(y, family: Family | str, eps_values, prior_h0: float = 0.5, *,
                          threshold: float = DEFAULT_THRESHOLD,
                          parameterisation: Parameterisation = "location",
                          source: str = "argument",
                          evidence: DatasetEvidence | None = None) -> list[ModelComparisonResult]:
    """:func:`model_comparison` (default method) at each ε of ``eps_values``, ascending.

    Every ε reads the same :class:`DatasetEvidence` (its panels are shared): a result here equals a
    separate call with the same ``evidence``.
    """
    fam = as_family(family)
    y = as_data(y, source)
    eps = sorted({as_eps(e, source) for e in eps_values})
    prior_h0 = check_probability("prior_h0", prior_h0, source)
    threshold = check_probability("threshold", threshold, source)
    ev = _evidence(y, fam, parameterisation, evidence, source)
    return [_from_split(ev, s, prior_h0, threshold, source) for s in ev.scan(eps)]


def _evidence(y, fam, parameterisation, evidence, source) -> DatasetEvidence:
    if evidence is None:
        return DatasetEvidence(y, fam, parameterisation, source=source)
    evidence.check(y, fam, parameterisation, source)
    return evidence


def _from_split(ev: DatasetEvidence, split: Split, prior_h0: float, threshold: float,
                source: str) -> ModelComparisonResult:
    """B01 = p(y | H0)/p(y | H1) (Eq. 2.8) from the two restricted integrals of m(θ)."""
    fam, eps = ev.family, split.eps
    ln_h0, ln_h1 = split.log_marginal_h0, split.log_marginal_h1
    if not (math.isfinite(ln_h0) or math.isfinite(ln_h1)):
        raise ParameterError("y", f"{ev.y.size} values", f"the likelihood of {fam.name} is zero on all of "
                             f"[0, 1]; B01 is undefined", source)
    total = ev.total()
    d = Diagnostics(method="quadrature", quadrature_error=float(split.h0.error + split.h1.error))
    warnings: list[str] = []
    notes: list[str] = []
    if math.isfinite(ln_h0) and math.isfinite(ln_h1):
        log10_bf01, err = split.log10_bf01, split.log10_bf01_error
    else:
        # one hypothesis is impossible under the data (a bounded support excludes all of it):
        # B01 is exactly 0 or infinite, not an overflow
        empty, value = (f"[0, {eps:g}]", "0") if not math.isfinite(ln_h0) else (f"[{eps:g}, 1]", "∞")
        log10_bf01, err = (-math.inf if value == "0" else math.inf), 0.0
        notes.append(f"the likelihood of {fam.name} is zero on all of {empty}: B01 = {value} exactly")
    d.messages = [f"quadrature error estimate of log10 B01: {err:.3g}"]
    return _finish(fam, eps, "default", log10_bf01, err, None, prior_h0, threshold, d, warnings, notes,
                   failed=ev.likelihood_failure(), log_marginal_h0=float(ln_h0), log_marginal_h1=float(ln_h1),
                   log_evidence=float(total.log_value), log_evidence_error=float(total.error), evidence=ev)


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


def index_mixing(m_tune: np.ndarray | None, m_draws: np.ndarray) -> tuple[int, float]:
    """Changes of model along the chains (tuning included) and the R-hat of the indicator m = 0
    (NaN where every draw is in one model). Arrays shaped (chain, draw)."""
    import arviz as az

    chains = m_draws if m_tune is None else np.concatenate([m_tune, m_draws], axis=1)
    switches = int(np.sum(np.diff(chains, axis=1) != 0))
    ind = (m_draws == 0).astype(float)
    rhat = float(az.rhat(ind)) if np.std(ind) > 0 and m_draws.shape[0] > 1 else float("nan")
    return switches, rhat


def _model_index(fam, y, eps, prior_h0, threshold, parameterisation, draws, tune, chains, random_seed):
    import arviz as az
    import pymc as pm

    model, priors = build_model_index(fam, y, eps, prior_h0, parameterisation)
    with model:
        idata = pm.sample(draws=draws, tune=tune, chains=chains, cores=1, random_seed=random_seed,
                          progressbar=False, compute_convergence_checks=False, discard_tuned_samples=False)
    m = idata.posterior["m"].values
    m_tune = idata.warmup_posterior["m"].values if "warmup_posterior" in idata.groups() else None
    n = m.size
    n0 = int(np.sum(m == 0))
    prior_log10_odds = math.log10(prior_h0 / (1.0 - prior_h0))
    visited = [f"theta_{i}" for i in (0, 1) if (n0 > 0 if i == 0 else n0 < n)]
    visited += [f"{k}_{i}" for k in priors for i in (0, 1) if f"theta_{i}" in visited]
    d = diag.check_idata(idata, visited, {}, method="model-index")
    switches, rhat_m = index_mixing(m_tune, m)
    d.switches = switches
    if math.isfinite(rhat_m):
        d.rhat_max = max(d.rhat_max, rhat_m) if d.rhat_max is not None else rhat_m
    warnings: list[str] = list(d.messages)
    notes: list[str] = []
    need = MIN_SWITCHES_PER_CHAIN * chains
    mixed = switches >= need and (not math.isfinite(rhat_m) or rhat_m <= diag.RHAT_MAX) \
        and d.rhat_max is not None and d.rhat_max <= diag.RHAT_MAX
    bound, failed = None, ""
    if n0 in (0, n):
        # all N draws in one model: posterior odds ≥ N (had one draw fallen in the other, N−1 : 1)
        log10_post = math.log10(n) if n0 == n else -math.log10(n)
        log10_bf01 = log10_post - prior_log10_odds
        err = float("nan")
        if mixed:
            value = 10 ** abs(log10_bf01)
            bound = f"B01 > {value:.0f}" if n0 == n else f"B01 < 1/{value:.0f}"
            notes.append(f"all {n} draws of the model index are in M{0 if n0 == n else 1}: only the bound "
                         f"{bound} is supported (use method='default' for a finite value)")
    else:
        p0 = n0 / n
        log10_bf01 = math.log10(p0 / (1.0 - p0)) - prior_log10_odds
        ind = (m == 0).astype(float)
        ess = float(az.ess(ind))
        se_p = math.sqrt(p0 * (1 - p0) / max(ess, 1.0))
        err = MC_ERRORS * se_p / (p0 * (1 - p0) * LN10)
    if not mixed:
        failed = (f"the model index changed model {switches} times in {chains} chains (mixing needs at "
                  f"least {need}) with R-hat {d.rhat_max if d.rhat_max is not None else float('nan'):.3g}"
                  f"{'' if not math.isfinite(rhat_m) else f' (indicator {rhat_m:.3g})'}: its posterior odds "
                  f"are not estimated; use method='default' (exact integration)")
    result = _finish(fam, eps, "model-index", log10_bf01, err, bound, prior_h0, threshold, d, warnings, notes,
                     failed=failed)
    result.idata = idata
    return result
