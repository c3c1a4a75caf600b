"""Likelihood selection for one metric (thesis §4.3, §5.3.2.2).

The families are ranked by ``options.rank_by`` (SSE, Eq. 4.2, as the thesis). ``options.select``:

Only non-degenerate fits are candidates (a shape parameter at 10⁶ or a scale at its floor, or θ_l at
a sample extreme: :attr:`~bayesval.likelihood.ranking.Ranking.candidates`): their location parameter
is then a sample extreme, not a property of the distribution of d.

* ``"rank"`` — the best candidate by the ranking (the thesis);
* ``"ppc"`` — the best-ranked of the first ``options.max_candidates`` families whose posterior
  predictive check keeps the p-values of ``options.bias_statistics`` inside the band, computed from
  at least :data:`MIN_PPC_EFFECTIVE_DRAWS` effective posterior draws. A family that fits the
  histogram best but whose posterior cannot reproduce the observed mean would only be excluded from
  the decision later (§5.3.2.2). If none passes, the best by the ranking is kept (and its PPC
  excludes it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from bayesval.study.options import AnalysisOptions
from bayesval.study.records import LikelihoodChoice, RejectedFamily
from bayesval.study.steps import Steps

#: a likelihood candidate's PPC counts only with at least this many effective posterior draws
MIN_PPC_EFFECTIVE_DRAWS = 100


@dataclass
class Selection:
    """The chosen family with its parameter estimation and PPC (None where a step failed)."""

    choice: LikelihoodChoice
    family: Any
    pe: Any
    ppc: Any


def ranking_notes(ranking) -> list[str]:
    """Near ties by SSE (within the histogram noise) and AIC (ΔAIC < 2), and the best by AIC."""
    best = ranking.best
    notes = []
    sse_ties = [r.family for r in ranking.ranked if r.sse_tie]
    aic_ties = [r.family for r in ranking.ranked if r.aic_tie]
    if sse_ties:
        notes.append(f"near tie by SSE (within the histogram noise) with {', '.join(sse_ties[:4])}")
    if aic_ties:
        notes.append(f"near tie by AIC (ΔAIC < 2) with {', '.join(aic_ties[:4])}")
    by_aic = ranking.order("aic")
    if ranking.by != "aic" and by_aic and by_aic[0] != best.family:
        notes.append(f"best by AIC is {by_aic[0]}, not {best.family}")
    return notes


def _ranking_rows(ranking) -> tuple[dict[str, Any], ...]:
    return tuple({**r.to_dict(), "sse_tie": bool(r.sse_tie), "aic_tie": bool(r.aic_tie)}
                 for r in ranking.rows)


def bias_outside(ppc, options: AnalysisOptions) -> dict[str, float]:
    """The p-values of ``options.bias_statistics`` outside the PPC band: the statistical model is
    biased for the decision (§5.3.2.2)."""
    lo, hi = ppc.band
    return {k: v for k, v in ppc.p_values.items()
            if k in options.bias_statistics and math.isfinite(v) and not lo <= v <= hi}


def posterior_ess(pe) -> float:
    """Smallest effective sample size of a parameter-estimation result's posterior draws."""
    ess = pe.diagnostics.ess_bulk_min
    return float(ess) if ess is not None and math.isfinite(ess) else math.inf


def select_likelihood(y: np.ndarray, eps: float, ranking, options: AnalysisOptions, seed: int | None,
                      steps: Steps, evidences=None) -> Selection:
    """Choose the likelihood family of ``y`` from ``ranking`` and run its parameter estimation and
    posterior predictive check (their times and, for the chosen family, their failures go to ``steps``;
    the quadrature of each candidate from ``evidences``, the metric's shared
    :class:`~bayesval.hypothesis.quadrature.EvidenceSet`)."""
    from bayesval.hypothesis import parameter_estimation, posterior_predictive_check
    from bayesval.likelihood.families import get_family

    rejected: list[RejectedFamily] = []
    candidates = [r.family for r in ranking.candidates] or [r.family for r in ranking.ranked]
    names = candidates[: options.max_candidates] if options.select == "ppc" else candidates[:1]
    tried = []
    for i, name in enumerate(names):
        family = get_family(name, priors=options.priors)
        # the last candidate's failures are the metric's; earlier ones are reasons to pass it over
        failures: list[str] | None = None if i == len(names) - 1 else []
        pe = steps.run("parameter_estimation", lambda family=family: parameter_estimation(
            y, family, eps, hdi_prob=options.hdi_prob, random_seed=seed, **options.sampler_kwargs(),
            evidence=None if evidences is None else evidences.of(family)), failures=failures)
        ppc = None
        if pe is not None:
            ppc = steps.run("ppc", lambda family=family, pe=pe: posterior_predictive_check(
                y, family, pe, exclude_biased=options.exclude_biased, random_seed=seed), failures=failures)
        tried.append((family, pe, ppc))
        outside = bias_outside(ppc, options) if ppc is not None else {}
        ess = posterior_ess(pe) if pe is not None else 0.0
        if options.select != "ppc" or (ppc is not None and not outside and ess >= MIN_PPC_EFFECTIVE_DRAWS):
            return _selection(ranking, options, family, pe, ppc, options.select, rejected)
        if pe is None or ppc is None:
            why = "; ".join(failures or []) or "failed"
        elif not outside:
            why = (f"posterior predictive check rests on {ess:.0f} effective posterior draws "
                   f"(< {MIN_PPC_EFFECTIVE_DRAWS})")
        else:
            lo, hi = ppc.band
            why = ("posterior predictive check " + ", ".join(f"p({k}) = {v:.2f}" for k, v in outside.items())
                   + f" outside [{lo:g}, {hi:g}]")
        rejected.append(RejectedFamily(name, why, dict(ppc.p_values) if ppc is not None else None))
    # none passed: the best-ranked family with a posterior (its PPC will exclude it from the decision)
    family, pe, ppc = next((t for t in tried if t[1] is not None), tried[0])
    return _selection(ranking, options, family, pe, ppc, "rank", rejected)


def _selection(ranking, options: AnalysisOptions, family, pe, ppc, selected_by: str,
               rejected: list[RejectedFamily]) -> Selection:
    ranked = [r.family for r in ranking.ranked]
    above = ranking.ranked[: ranked.index(family.name)] if family.name in ranked else ()
    rejected = [RejectedFamily(r.family, f"degenerate fit: {r.degenerate}") for r in above
                if r.is_degenerate] + rejected
    notes = ranking_notes(ranking)
    best = ranking.best.family
    if selected_by == "rank" and options.select == "ppc":
        notes.append(f"none of the {len(rejected)} best-ranked families passes the posterior predictive "
                     f"check; kept {best}, the best by {options.rank_by.upper()}")
    elif family.name != best:
        k = [r.family for r in ranking.ranked].index(family.name) + 1
        notes.append(f"{family.name} is rank {k} by {options.rank_by.upper()}; passed over: "
                     + "; ".join(f"{r.family} ({r.reason})" for r in rejected))
    choice = LikelihoodChoice(
        family=family.name, params=dict(ranking.fits[family.name].params), location=family.location,
        location_doc=family.location_doc, ranked_by=options.rank_by, selected_by=selected_by,
        rejected=tuple(rejected), ranking=_ranking_rows(ranking), notes=tuple(notes))
    return Selection(choice, family, pe, ppc)
