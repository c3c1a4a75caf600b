"""Family-averaged inference on a functional (``family = "auto"``): Bayesian model averaging over the
top-K families of the ranking (Hoeting, Madigan, Raftery & Volinsky 1999).

* Candidates: the families of :func:`bayesval.likelihood.ranking.rank_families` in rank order; the
  first ``k`` (default 5) for which the functional and its evidence can be computed are kept.
* Evidence: p(y | M_k) = ∫ p(y | θ, η) p(θ) p(η) dθ dη, the exact total evidence of each family's
  model under its full prior (θ ~ U(0, 1)), from the same quadrature as the thesis's model comparison
  (the sum of the evidence of θ ≤ ε and θ > ε). One model per family for every functional (the
  thesis model by default), so the weights of a dataset do not depend on the functional.
* Weights: P(M_k | y) ∝ p(y | M_k) P(M_k), P(M_k) uniform over the kept families.
* The averaged posterior of the functional is the mixture Σ_k P(M_k | y) p_k(functional | y):
  P(H0 | y) = Σ_k w_k P_k(H0 | y), the prior probability of H0 Σ_k P(M_k) P_k(H0), and B01 their
  odds ratio (defined where every member's prior is); the HDI from draws of the mixture.

A family is dropped, with the reason in the notes, where its evidence cannot be trusted: an error
estimate of the quadrature above :data:`MAX_EVIDENCE_ERROR` nats, or a log evidence above its
maximised log-likelihood (the ranking's fit) by more than :data:`EVIDENCE_SLACK` nats — for a proper
prior p(y | M) = ∫ L p ≤ max L, so such a value is a failed quadrature, not evidence.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import special

from bayesval.errors import BayesvalError, ParameterError
from bayesval.hypothesis._inputs import as_eps, check_count, check_probabilities
from bayesval.hypothesis.decisions import DEFAULT_THRESHOLD
from bayesval.hypothesis.functionals import (
    DEFAULT_PRIOR_DRAWS,
    Bound,
    FamilyWeight,
    Functional,
    FunctionalResult,
    H0Probability,
    checked_data,
    family_functional,
    is_point_mass,
    parse_functional,
    point_mass,
    prior_h0_probability,
    summarise,
)
from bayesval.hypothesis.hdi import hdi_of_draws
from bayesval.hypothesis.quadrature import EvidenceSet

__all__ = ["DEFAULT_TOP_K", "EVIDENCE_SLACK", "MAX_EVIDENCE_ERROR", "averaged_functional",
           "mixture_probability", "model_weights"]

#: families averaged over when not told otherwise
DEFAULT_TOP_K = 5
#: nats by which a log evidence may exceed the fit's maximised log-likelihood (optimiser tolerance)
EVIDENCE_SLACK = 2.0
#: error estimate (nats) of a log evidence above which the family is dropped (weights ∝ e^(log Z))
MAX_EVIDENCE_ERROR = 0.5
#: a family whose log evidence is bounded (by its best fit) this many nats below the best computed one
#: is not integrated: its weight is below e^−30 ≈ 1e-13, far under WEIGHT_FLOOR
NEGLIGIBLE_NATS = 30.0
#: a family whose weight is below this enters the average by its prior only (its posterior could move
#: P(H0 | y) by less than its weight); the weights at n = 1000 usually put all but 1e-10 on one family
WEIGHT_FLOOR = 1e-9


def model_weights(log_evidence: np.ndarray, log_prior: np.ndarray | None = None) -> np.ndarray:
    """Posterior model probabilities ∝ exp(log evidence) × prior (uniform by default), computed in logs."""
    log_evidence = np.asarray(log_evidence, dtype=float)
    log_prior = np.zeros_like(log_evidence) if log_prior is None else np.asarray(log_prior, dtype=float)
    lw = log_evidence + log_prior
    return np.exp(lw - special.logsumexp(lw))


def mixture_probability(probs: list[H0Probability], weights: np.ndarray) -> H0Probability:
    """P(H0) of a mixture with ``weights``: Σ_k w_k P_k(H0) (and P(H1) likewise) in logs; a bound
    where every member with a bound bounds it the same way; Monte Carlo error by the delta method."""
    w = np.asarray(weights, dtype=float)
    with np.errstate(divide="ignore"):
        lw = np.log(w)
    log_p0 = float(special.logsumexp(lw + np.array([p.log_p0 for p in probs])))
    log_p1 = float(special.logsumexp(lw + np.array([p.log_p1 for p in probs])))
    total = np.logaddexp(log_p0, log_p1)
    log_p0, log_p1 = log_p0 - total, log_p1 - total
    bounds = {p.bound for p, wk in zip(probs, w, strict=True) if p.bound and wk > 1e-12}
    bound: Bound | None = bounds.pop() if len(bounds) == 1 else None
    # se(P) = sqrt(Σ w_k² se_k(P)²), se_k(P) = se_k(log odds)·P_k(1 − P_k)
    var_p = sum((wk * p.se_log_odds * math.exp(p.log_p0 + p.log_p1)) ** 2
                for p, wk in zip(probs, w, strict=True))
    p0p1 = math.exp(log_p0 + log_p1)
    se = math.sqrt(var_p) / p0p1 if p0p1 > 0 else 0.0
    # the draws of the mixture are as good as those of its poorest member that carries weight
    sampled = [p for p, wk in zip(probs, w, strict=True) if p.n_draws is not None and wk > 1e-12] \
        or [p for p in probs if p.n_draws is not None]
    poorest = min(sampled, key=lambda p: p.n_draws if p.n_eff is None else p.n_eff, default=None)
    n_draws = None if poorest is None else poorest.n_draws
    return H0Probability(log_p0, log_p1, bound, se, n_draws, None if poorest is None else poorest.n_eff)


def _mixture_draws(members: list[FunctionalResult], weights: np.ndarray, n: int,
                   rng: np.random.Generator) -> np.ndarray:
    """``n`` draws of the mixture: systematic allocation of the draws to the members by weight."""
    pos = (rng.random() + np.arange(n)) / n
    counts = np.bincount(np.minimum(np.searchsorted(np.cumsum(weights), pos), len(members) - 1),
                         minlength=len(members))
    parts = [rng.choice(m.draws, size=c, replace=c > m.draws.size)
             for m, c in zip(members, counts, strict=True) if c]
    out = np.concatenate(parts)
    rng.shuffle(out)
    return out


def _loglik(ranking, family: str) -> float:
    fit = ranking.fits.get(family)
    return fit.loglik if fit is not None else -math.inf


def averaged_functional(y, functional: str | Functional, eps: float, *, k: int = DEFAULT_TOP_K,
                        ranking=None, families=None, priors: str = "default",
                        parameterisation: str = "location",
                        hdi_prob: float = 0.95, prior_h0: float = 0.5,
                        threshold: float = DEFAULT_THRESHOLD, draws: int = 1000, chains: int = 4,
                        prior_draws: int = DEFAULT_PRIOR_DRAWS, random_seed: int | None = None,
                        source: str = "argument", evidences: EvidenceSet | None = None) -> FunctionalResult:
    """PE and MC on ``functional`` averaged over the top-``k`` families (module docstring); the
    quadrature of each family from ``evidences`` where the caller shares one for the dataset.

    ``ranking`` — a :class:`~bayesval.likelihood.ranking.Ranking` of ``y`` to reuse (else computed,
    over ``families`` if given); ``priors`` the nuisance-prior scheme of every family (``"default"`` or
    ``"thesis"``); ``draws``/``chains``/``prior_draws`` as in
    :func:`~bayesval.hypothesis.functionals.family_functional`. The result's ``families`` lists each
    kept family's log evidence, weight and P(H0 | y); ``members`` holds their full results.
    """
    f = parse_functional(functional, source)
    y = checked_data(y, source)
    eps = as_eps(eps, source)
    hdi_prob, prior_h0, threshold = check_probabilities(source, hdi_prob=hdi_prob, prior_h0=prior_h0,
                                                        threshold=threshold)
    k = check_count("k", k, 1, source)
    if f.kind == "location":
        raise ParameterError("functional", "location", "θ_l means a different parameter in each family "
                             "(mean, mode, bound, …) and cannot be averaged; average mean, median, "
                             "quantile:q or coverage", source)
    if is_point_mass(y):
        return point_mass(float(y[0]), f, eps, "auto", y.size, hdi_prob=hdi_prob, prior_h0=prior_h0,
                          threshold=threshold)
    if ranking is None:
        from bayesval.likelihood.ranking import rank_families

        ranking = rank_families(y, families, source=source)
    from bayesval.likelihood.families import get_family

    evidences = EvidenceSet(y, source) if evidences is None else evidences
    seeds = np.random.SeedSequence(random_seed).generate_state(len(ranking.ranked) + 1)
    rank = {row.family: i for i, row in enumerate(ranking.ranked)}
    kept: list[tuple[int, object, float]] = []          # (rank, family, log evidence)
    bounded: list[tuple[int, object, float]] = []       # (rank, family, upper bound of its log evidence)
    skipped: list[str] = []
    queue = list(ranking.ranked)
    while queue and len(kept) + len(bounded) < k:
        # the next k − (done) candidates in rank order, the best fit first: its evidence bounds the others'
        batch = sorted(queue[: k - len(kept) - len(bounded)], key=lambda r: -_loglik(ranking, r.family))
        queue = queue[len(batch):]
        for row in batch:
            fam = get_family(row.family, priors=priors)
            fit = ranking.fits.get(row.family)
            best = max((lz for _, _, lz in kept), default=-math.inf)
            if fit is not None and fit.loglik + EVIDENCE_SLACK < best - NEGLIGIBLE_NATS:
                # p(y | M) = ∫ L p ≤ max L for a proper prior: its weight is below e^(−NEGLIGIBLE_NATS)
                bounded.append((rank[row.family], fam, fit.loglik + EVIDENCE_SLACK))
                continue
            try:
                ev = evidences.of(fam, parameterisation)
                failure = ev.likelihood_failure()
                lz, err = ev.log_evidence, ev.log_evidence_error
                if failure:
                    raise FloatingPointError(failure)
                if not math.isfinite(lz):
                    raise FloatingPointError(f"log evidence {lz}")
                if err > MAX_EVIDENCE_ERROR:
                    raise FloatingPointError(f"the quadrature's error estimate of the log evidence is "
                                             f"{err:.3g} nats (> {MAX_EVIDENCE_ERROR})")
                if fit is not None and lz > fit.loglik + EVIDENCE_SLACK:
                    raise FloatingPointError(f"log evidence {lz:.6g} exceeds the maximised log-likelihood "
                                             f"{fit.loglik:.6g}: the quadrature failed")
            except (BayesvalError, ArithmeticError, ValueError, IndexError) as exc:
                reason = exc.reason if isinstance(exc, ParameterError) else str(exc)
                skipped.append(f"{row.family}: {type(exc).__name__}: {reason}")
                continue
            kept.append((rank[row.family], fam, lz))
    if not kept:
        raise ParameterError("family", "auto", "no family of the ranking gives its evidence: "
                             + "; ".join(skipped), source)

    w_all = model_weights(np.array([lz for _, _, lz in kept]))
    members: list[FunctionalResult] = []
    log_z: list[float] = []
    priors_h0: list[H0Probability | None] = []
    rows: list[FamilyWeight] = []
    negligible = 0.0
    negligible_bounds: list[str] = []
    for j in np.argsort(-w_all, kind="stable"):         # the heaviest first; the table in rank order
        (i, fam, lz), wk = kept[j], w_all[j]
        if wk < WEIGHT_FLOOR and members:
            # its posterior changes P(H0 | y) by less than its weight: only its prior is needed
            prior, _, _ = prior_h0_probability(f, fam, y, eps, parameterisation, prior_draws, int(seeds[i]))
            priors_h0.append(prior)
            rows.append(FamilyWeight(fam.name, lz, float(wk), math.nan))
            negligible += float(wk)
            continue
        try:
            res = family_functional(y, fam, f, eps, parameterisation=parameterisation, hdi_prob=hdi_prob,
                                    prior_h0=prior_h0, threshold=threshold, draws=draws, chains=chains,
                                    prior_draws=prior_draws, random_seed=int(seeds[i]), source=source,
                                    evidences=evidences)
        except (BayesvalError, ArithmeticError, ValueError, IndexError) as exc:
            reason = exc.reason if isinstance(exc, ParameterError) else str(exc)
            skipped.append(f"{fam.name}: {type(exc).__name__}: {reason}")
            continue
        members.append(res)
        log_z.append(lz)
        priors_h0.append(res.prior)
        rows.append(FamilyWeight(fam.name, lz, float(wk), res.p_h0))
    if not members:
        raise ParameterError("family", "auto", "no family of the ranking gives the functional: "
                             + "; ".join(skipped), source)
    log_total = float(special.logsumexp([lz for _, _, lz in kept]))
    for i, fam, bound in bounded:
        prior, _, _ = prior_h0_probability(f, fam, y, eps, parameterisation, prior_draws, int(seeds[i]))
        priors_h0.append(prior)
        rows.append(FamilyWeight(fam.name, math.nan, 0.0, math.nan))
        weight_bound = math.exp(bound - log_total)
        negligible_bounds.append(f"{fam.name} (log evidence ≤ {bound:.6g}: weight < {weight_bound:.1g})")
    rows.sort(key=lambda r: rank[r.family])

    w = model_weights(np.array(log_z))                  # renormalised over the members computed
    posterior = mixture_probability([m.posterior for m in members], w)
    prior, no_prior = None, None
    if all(p is not None for p in priors_h0):
        prior = mixture_probability(priors_h0, np.full(len(priors_h0), 1.0 / len(priors_h0)))
    else:
        no_prior = "; ".join(f"{m.family}: {m.log10_bf01_reason}" for m in members if m.prior is None) \
            or "a family's prior gives no probability of H0"
    rng = np.random.default_rng(int(seeds[-1]))
    mixture = _mixture_draws(members, w, max(m.draws.size for m in members), rng)
    notes = [f"averaged over {len(rows)} families by their exact evidence (uniform model prior)"]
    if negligible:
        notes.append(f"families of weight < {WEIGHT_FLOOR:g} (together {negligible:.2g}) enter by their "
                     "prior only: their posteriors could move P(H0 | y) by less than that")
    if negligible_bounds:
        notes.append("evidence not computed where the best fit bounds it far below the others' (weight 0 in "
                     "the table; prior only): " + "; ".join(negligible_bounds))
    notes += [f"skipped {s}" for s in skipped]
    notes += [f"{m.family}: {n}" for m in members for n in m.notes
              if not n.startswith(("exact quadrature", "P(H0 | y) from"))]
    if posterior.n_draws is None:
        notes.append("P(H0 | y) exact for every family")
    methods = sorted({m.method for m in members})
    return summarise(f, "auto", eps, y.size, posterior=posterior, prior=prior, no_prior_reason=no_prior,
                     hdi=hdi_of_draws(mixture, hdi_prob),
                     posterior_mean=float(np.dot(w, [m.posterior_mean for m in members])), draws=mixture,
                     method="family-average (" + ", ".join(methods) + ")", hdi_prob=hdi_prob,
                     prior_h0=prior_h0, threshold=threshold, notes=notes, families=rows, members=members,
                     parameterisation=parameterisation)
