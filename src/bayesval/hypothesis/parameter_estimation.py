"""Hypothesis testing as parameter estimation: 95 % HDI of θ_l against the ROPE [0, ε] (§2.1.4, §4.4).

Statistical model (Eqs. 4.4, 5.2, 5.3): θ_l ~ U(0, 1), nuisance parameters constant (computed from
the data) or with the family's priors, likelihood from the family. Decision (Fig. 2.4): ``valid``
if the HDI lies inside [0, ε], ``invalid`` if it lies wholly above ε, ``inconclusive`` otherwise.

Two ways to the posterior:

* ``"quadrature"`` (chosen by ``method="auto"`` whenever the family has at most
  :data:`~bayesval.hypothesis.quadrature.MAX_QUADRATURE_NUISANCE` nuisance parameters with priors —
  all families of the thesis): the marginal posterior of θ is tabulated from the same exact
  integrals as the model comparison (a :class:`~bayesval.hypothesis.quadrature.DatasetEvidence`,
  built here or passed in as ``evidence``), refined at kinks and at the HDI's bounds. The HDI is the
  shortest interval holding ``hdi_prob``; ``hdi_region`` the highest-density region (one interval
  per mode it keeps); ``hdi_mcse`` the *quadrature* error estimate of the bounds. Joint draws
  (θ, η) for the InferenceData — θ by inverse CDF, η | θ by sampling-importance-resampling — feed
  the posterior predictive check. No sampler, no compilation.
* ``"nuts"`` (:mod:`bayesval.hypothesis.sampling`): nutpie NUTS with diagnostics and one retry;
  ``hdi_mcse`` is the batch-means Monte Carlo error of the HDI bounds.

The result says when its numbers cannot carry the decision (``numerical = "failed"``: a degenerate
HDI, an error estimate that could move the decision, a quadrature error too large to trust the
tabulated posterior; the decision is then ``inconclusive``) and when the decision rests on a choice
the data do not make (``knife_edge``: the shortest interval and the highest-density region decide
differently, the decision changes within the HDI's error, or an interval of the same mass almost as
short lies wholly on one side of ε).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

from bayesval.errors import ParameterError
from bayesval.hypothesis import diagnostics as diag
from bayesval.hypothesis._inputs import as_data, as_eps, as_family, check_probability
from bayesval.hypothesis.decisions import rope_decision
from bayesval.hypothesis.hdi import hdi_mcse, hdi_of_draws, shortest_interval
from bayesval.hypothesis.quadrature import MAX_QUADRATURE_NUISANCE, DatasetEvidence
from bayesval.hypothesis.results import Diagnostics, ParameterEstimationResult
from bayesval.hypothesis.sampling import THETA, likelihood_bounded_at, sample_nuts
from bayesval.likelihood.base import Family, Parameterisation

Method = Literal["auto", "quadrature", "nuts"]
#: an interval of the same mass at most this much longer than the HDI counts as "almost as short"
KNIFE_EDGE_WIDTH = 0.05
#: error estimate (nats) of the evidence above which the tabulated posterior is not trusted
MAX_LOG_ERROR = 0.5


def parameter_estimation(y, family: Family | str, eps: float, hdi_prob: float = 0.95, *,
                         method: Method = "auto", parameterisation: Parameterisation = "location",
                         draws: int = 1000, tune: int = 1000, chains: int = 4, random_seed: int | None = None,
                         source: str = "argument",
                         evidence: DatasetEvidence | None = None) -> ParameterEstimationResult:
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
    evidence : the :class:`~bayesval.hypothesis.quadrature.DatasetEvidence` of ``y`` under
        ``family``, shared with the model comparison (built here when not given).
    """
    fam = as_family(family)
    y = as_data(y, source)
    eps = as_eps(eps, source)
    hdi_prob = check_probability("hdi_prob", hdi_prob, source)
    if evidence is not None:
        evidence.check(y, fam, parameterisation, source)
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
    if method == "quadrature":
        try:
            ev = evidence or DatasetEvidence(y, fam, parameterisation, source=source)
            return _quadrature(ev, eps, hdi_prob, chains, draws, random_seed)
        except (FloatingPointError, IndexError, ValueError, ZeroDivisionError, np.linalg.LinAlgError) as exc:
            if not auto:
                raise
            # the tabulated posterior broke down (e.g. log m(θ) non-finite at every node): sample it
            fallback = f"quadrature failed ({type(exc).__name__}: {exc}); sampled with NUTS instead"
    else:
        fallback = None
    idata, d = sample_nuts(fam, y, constants, priors, parameterisation=parameterisation, draws=draws,
                           tune=tune, chains=chains, random_seed=random_seed)
    theta = idata.posterior[THETA].values
    hdi = hdi_of_draws(theta, hdi_prob)
    mcse = hdi_mcse(theta, hdi_prob)
    warnings = [fallback] if fallback else []
    warnings += list(d.messages) if not d.passed else []
    notes = list(d.messages) if d.passed else []
    decision = rope_decision(hdi, eps)
    # the Monte Carlo error is a standard error, not a bound: two of them may move the bounds
    moved = {rope_decision((hdi[0] + s * 2 * mcse[0], hdi[1] + t * 2 * mcse[1]), eps)
             for s in (-1, 1) for t in (-1, 1)} if all(map(math.isfinite, mcse)) else set()
    knife = len(moved | {decision}) > 1
    reason = "the decision changes within two Monte Carlo standard errors of the HDI bounds" \
        if knife else None
    if knife:
        warnings.append(f"knife edge: {reason}")
    if decision == "valid" and not d.passed:
        warnings.append("decision 'valid' comes from a run that failed its diagnostics")
    return ParameterEstimationResult(
        family=fam.name, eps=eps, hdi=hdi, hdi_prob=hdi_prob, hdi_mcse=mcse,
        p_h0=float(np.mean(theta <= eps)), decision=decision, method="nuts", diagnostics=d,
        posterior_mean=float(theta.mean()), warnings=warnings,
        idata=idata, hdi_region=[hdi], region_decision=decision, knife_edge=knife, knife_edge_reason=reason,
        notes=notes)


def _quadrature(ev: DatasetEvidence, eps: float, hdi_prob: float, chains: int, draws: int,
                random_seed: int | None) -> ParameterEstimationResult:
    """PE from the tabulated marginal posterior of θ, plus SIR joint draws for the InferenceData."""
    import arviz as az

    fam, y = ev.family, ev.y
    split = ev.split(eps)
    total = ev.total()
    post = ev.posterior(hdi_prob)
    hdi = post.hdi(hdi_prob)
    err = post.hdi_error(hdi_prob)
    region = post.region(hdi_prob)
    decision = rope_decision(hdi, eps)
    warnings: list[str] = []
    notes: list[str] = []
    rng = np.random.default_rng(random_seed)
    joint = ev.joint_draws(chains * draws, rng, hdi_prob)
    posterior = {THETA: joint.theta.reshape(chains, draws)}
    posterior.update({k: v.reshape(chains, draws) for k, v in joint.nuisance.items()})
    idata = az.from_dict(posterior=posterior)
    d = Diagnostics(method="quadrature", draws=chains * draws, quadrature_error=float(total.error),
                    rhat_max=None, ess_bulk_min=joint.ess, ess_tail_min=joint.ess, divergences=0)
    priors = ev.model.priors
    if priors and ev.model.n_nuisance:   # a prior that truncates the posterior, as on the NUTS path
        def support_bound(name: str, bound: float) -> bool:
            return likelihood_bounded_at(fam, y, ev.model.constants, priors, ev.parameterisation,
                                         idata.posterior, name, bound)

        checked = diag.check_idata(idata, list(priors), priors, method="quadrature",
                                   support_bound=support_bound)
        d.bound_fraction = checked.bound_fraction
        bound_msgs = [m for m in checked.messages if "against a bound" in m]
        d.messages.extend(bound_msgs)
        warnings.extend(bound_msgs)
    d.passed = not warnings
    if joint.ess < min(diag.ESS_MIN, 0.5 * chains * draws):
        msg = (f"importance-resampled joint draws have an effective sample size of {joint.ess:.0f} "
               f"of {joint.n_proposals} proposals (largest weight {joint.max_weight:.2g}); the HDI and "
               f"P(θ ≤ ε) are unaffected; the posterior predictive check and the functionals of (θ, η) "
               f"rest on few distinct draws")
        d.messages.append(msg)
        notes.append(msg)
    failed = ev.likelihood_failure() or _numerical_failure(hdi, err, total.error, decision, eps)
    knife, reasons = _knife_edge(post, hdi, err, region, eps, hdi_prob, decision)
    if knife:
        warnings.append("knife edge: " + "; ".join(reasons))
    if failed:
        warnings.append(f"numerical failure, cannot decide: {failed}")
        decision = "inconclusive"
    if decision == "valid" and not d.passed:
        warnings.append("decision 'valid' comes from a run that failed its diagnostics")
    return ParameterEstimationResult(
        family=fam.name, eps=eps, hdi=hdi, hdi_prob=hdi_prob, hdi_mcse=err,
        p_h0=float(min(1.0, math.exp(split.log_p_h0))),
        decision=decision, method="quadrature", diagnostics=d, posterior_mean=post.mean, warnings=warnings,
        idata=idata, hdi_region=region, region_decision=rope_decision((region[0][0], region[-1][1]), eps),
        modes=[float(m) for m in post.modes()], knife_edge=knife,
        knife_edge_reason="; ".join(reasons) or None,
        p_h0_error=split.p_h0_error, numerical="failed" if failed else "ok", numerical_reason=failed or None,
        notes=notes, evidence=ev)


def _numerical_failure(hdi, err, log_error: float, decision: str, eps: float) -> str:
    """Why the tabulated posterior cannot carry the decision, or ''."""
    lo, hi = hdi
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        return f"degenerate HDI [{lo:.6g}, {hi:.6g}]"
    if not all(math.isfinite(e) for e in err) or max(err) >= 0.5 * (hi - lo):
        return (f"the error estimate of the HDI bounds ({err[0]:.3g}, {err[1]:.3g}) is not small "
                "against its width")
    if not math.isfinite(log_error) or log_error > MAX_LOG_ERROR:
        return (f"the quadrature error estimate of the evidence is {log_error:.3g} nats "
                f"(> {MAX_LOG_ERROR}): the tabulated posterior is not reliable")
    moved = {rope_decision((lo + s * err[0], hi + t * err[1]), eps) for s in (-1, 1) for t in (-1, 1)}
    if moved != {decision}:
        return (f"the decision changes within the error estimate of the HDI bounds "
                f"([{lo:.6g} ± {err[0]:.2g}, {hi:.6g} ± {err[1]:.2g}] against ε = {eps:g})")
    return ""


def _knife_edge(post, hdi, err, region, eps: float, prob: float, decision: str) -> tuple[bool, list[str]]:
    """Whether the decision rests on a choice the data do not make, and why (module doc)."""
    reasons = []
    hull = (region[0][0], region[-1][1])
    region_decision = rope_decision(hull, eps)
    if region_decision != decision:
        parts = " ∪ ".join(f"[{a:.6g}, {b:.6g}]" for a, b in region)
        reasons.append(f"the highest-density region {parts} gives '{region_decision}', the shortest "
                       f"interval '{decision}'")
    moved = {rope_decision((hdi[0] + s * err[0], hdi[1] + t * err[1]), eps) for s in (-1, 1) for t in (-1, 1)}
    if len(moved | {decision}) > 1:
        reasons.append("the decision changes within the error estimate of the HDI bounds")
    if decision == "inconclusive":
        x, F = post.grid.theta, post.grid.cdf
        order = np.argsort(x, kind="stable")
        x, F = x[order], F[order]
        F_eps = float(np.interp(eps, x, F))
        width = hdi[1] - hdi[0]
        for side, label in (("above", "invalid"), ("below", "valid")):
            mass = 1.0 - F_eps if side == "above" else F_eps
            if mass < prob:
                continue
            keep = x > eps if side == "above" else x < eps
            xs = np.concatenate([[eps], x[keep]]) if side == "above" else np.concatenate([x[keep], [eps]])
            Fs = np.concatenate([[F_eps], F[keep]]) if side == "above" else np.concatenate([F[keep], [F_eps]])
            a, b = shortest_interval(xs, Fs, prob)
            if b - a <= (1.0 + KNIFE_EDGE_WIDTH) * width:
                reasons.append(f"[{a:.6g}, {b:.6g}] holds {prob:.0%} too, is only {(b - a) / width - 1:.1%} "
                               f"longer than the HDI and lies wholly {side} ε (decision '{label}')")
    return bool(reasons), reasons
