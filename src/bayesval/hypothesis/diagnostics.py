"""MCMC diagnostics that are acted on: R-hat, bulk/tail ESS, divergences, mass piled at a prior bound.

Thresholds (Vehtari et al. 2021 for R-hat/ESS) are module constants so reports can quote them. A
failed check triggers one retry with more tuning (:mod:`bayesval.hypothesis.sampling`); a run that
still fails carries the messages as warnings on its result.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from bayesval.hypothesis.results import Diagnostics
from bayesval.likelihood.base import Prior

RHAT_MAX = 1.01            #: largest acceptable rank-normalised split R-hat
ESS_MIN = 400.0            #: smallest acceptable bulk and tail effective sample size
DIVERGENCES_MAX = 0        #: divergent transitions tolerated after tuning
BOUND_ZONE = 0.01          #: a draw is "at a bound" within this fraction of the prior range
BOUND_FRACTION_MAX = 0.05  #: share of draws at a bound above which the prior truncates the posterior


def bound_fraction(draws: np.ndarray, prior: Prior) -> float:
    """Share of ``draws`` within BOUND_ZONE of a *finite, truncating* bound of ``prior``.

    The zone is a fraction of the prior range (uniform priors) or of the posterior's 99th
    percentile above the lower bound (half-normal / open-ended priors). A rate whose prior upper
    bound is too low (the thesis's U(0, 5) on the asymmetric-Laplace b) shows up here.
    """
    x = np.asarray(draws, dtype=float).ravel()
    x = x[np.isfinite(x)]
    if x.size == 0:
        return 1.0
    lo = 0.0 if prior.kind == "halfnormal" else float(prior.lower)
    hi = np.inf if prior.kind == "halfnormal" else float(prior.upper)
    width = (hi - lo) if np.isfinite(hi) else (np.quantile(x, 0.99) - lo)
    zone = BOUND_ZONE * max(width, 1e-300)
    near = np.zeros(x.size, dtype=bool)
    if np.isfinite(lo):
        near |= x <= lo + zone
    if np.isfinite(hi):
        near |= x >= hi - zone
    return float(near.mean())


def _piled_bound(draws: np.ndarray, prior: Prior) -> float | None:
    """The finite bound of ``prior`` nearest the posterior median, or None."""
    lo = 0.0 if prior.kind == "halfnormal" else float(prior.lower)
    hi = np.inf if prior.kind == "halfnormal" else float(prior.upper)
    med = float(np.median(draws))
    cands = [b for b in (lo, hi) if np.isfinite(b)]
    return min(cands, key=lambda b: abs(b - med)) if cands else None


def check_idata(idata, var_names: list[str], priors: dict[str, Prior], method: str = "nuts",
                support_bound: Callable[[str, float], bool] | None = None) -> Diagnostics:
    """Compute the diagnostics of a sampled posterior and whether every check passes.

    ``support_bound(name, bound)`` tells whether a prior bound is also a bound of the likelihood's
    support (e.g. the Pareto scale m ≤ min y): mass piled there is the likelihood's doing, not a
    truncation by the prior, and is not flagged.
    """
    import arviz as az

    post = idata.posterior
    names = [v for v in var_names if v in post]
    rhat = az.rhat(post[names])
    ess_b = az.ess(post[names], method="bulk")
    ess_t = az.ess(post[names], method="tail")
    rhat_max = float(max(np.nanmax(rhat[v].values) for v in names))
    ess_bulk_min = float(min(np.nanmin(ess_b[v].values) for v in names))
    ess_tail_min = float(min(np.nanmin(ess_t[v].values) for v in names))
    div = 0
    if hasattr(idata, "sample_stats") and "diverging" in idata.sample_stats:
        div = int(np.asarray(idata.sample_stats["diverging"]).sum())
    fractions = {n: bound_fraction(post[n].values, p) for n, p in priors.items() if n in post}
    d = Diagnostics(method=method, rhat_max=rhat_max, ess_bulk_min=ess_bulk_min, ess_tail_min=ess_tail_min,
                    divergences=div, draws=int(post.sizes["chain"] * post.sizes["draw"]),
                    bound_fraction=fractions)
    if not np.isfinite(rhat_max) or rhat_max > RHAT_MAX:
        d.messages.append(f"R-hat {rhat_max:.3f} > {RHAT_MAX}: chains disagree")
    if not np.isfinite(ess_bulk_min) or ess_bulk_min < ESS_MIN:
        d.messages.append(f"bulk ESS {ess_bulk_min:.0f} < {ESS_MIN:.0f}")
    if not np.isfinite(ess_tail_min) or ess_tail_min < ESS_MIN:
        d.messages.append(f"tail ESS {ess_tail_min:.0f} < {ESS_MIN:.0f}: HDI bounds unreliable")
    if div > DIVERGENCES_MAX:
        d.messages.append(f"{div} divergent transitions")
    for n, f in fractions.items():
        if f > BOUND_FRACTION_MAX:
            p = priors[n]
            if support_bound is not None and _piled_bound(post[n].values, p) is not None \
                    and support_bound(n, _piled_bound(post[n].values, p)):
                continue
            d.messages.append(f"{f:.0%} of the posterior of {n} lies against a bound of its prior "
                              f"({p.kind}, lower={p.lower:g}, upper={p.upper:g}, scale={p.scale:g}): "
                              "the prior truncates the posterior")
    d.passed = not d.messages
    return d
