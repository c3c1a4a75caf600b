"""Bayes factor → confidence κ, evidence category (Table 2.1) and the model-comparison decision.

Everything works from log10 B01 so that extreme evidence (|log10 B01| in the thousands) never
overflows: κ = p(H0 | y) = expit(ln B01 + logit p(H0))  (Eq. 2.9; Eq. 2.10 for p(H0) = 0.5).
"""

from __future__ import annotations

import math

from scipy import special

from bayesval.errors import ParameterError
from bayesval.hypothesis._inputs import check_probability
from bayesval.hypothesis.decisions import DEFAULT_THRESHOLD, decide

__all__ = ["DEFAULT_THRESHOLD", "bf01_float", "category", "check_probability", "confidence", "decide",
           "log10_posterior_odds"]

#: Table 2.1: lower bounds of B01 for each strength of evidence for H0; mirrored (1/B01) for H1.
CATEGORIES: tuple[tuple[float, str], ...] = ((100.0, "extreme"), (30.0, "very strong"), (10.0, "strong"),
                                             (3.0, "moderate"), (1.0, "anecdotal"))





def confidence(log10_bf01: float, prior_h0: float = 0.5) -> float:
    """κ = p(H0 | y) as a fraction (Eq. 2.9), computed stably from log10 B01."""
    prior_h0 = check_probability("prior_h0", prior_h0)
    return float(special.expit(log10_bf01 * math.log(10.0) + special.logit(prior_h0)))


def log10_posterior_odds(log10_bf01: float, prior_h0: float = 0.5) -> float:
    """log10 of p(H0 | y)/p(H1 | y) = log10 B01 + log10 prior odds (Eq. 2.7)."""
    return float(log10_bf01 + math.log10(prior_h0 / (1.0 - prior_h0)))


def category(log10_bf01: float) -> str:
    """Strength of evidence (Table 2.1) and the hypothesis it favours, e.g. "strong evidence for H0".

    The mirror for H1 uses 1/B01 on the same bounds (1/3–1 anecdotal for H1, 1/10–1/3 moderate, ...).
    """
    if math.isnan(log10_bf01):  # ±inf is exact (one hypothesis impossible): extreme evidence
        raise ParameterError("log10_bf01", log10_bf01, "must be a number")
    favours = "H0" if log10_bf01 >= 0 else "H1"
    mag = abs(log10_bf01)
    if mag == 0.0:
        return "no evidence either way"
    name = next(n for bound, n in CATEGORIES if mag >= math.log10(bound))
    return f"{name} evidence for {favours}"




def bf01_float(log10_bf01: float) -> float | None:
    """B01 itself where it fits a float (|log10 B01| ≤ 300, or exactly 0), else None."""
    if log10_bf01 == -math.inf:
        return 0.0
    return float(10.0 ** log10_bf01) if abs(log10_bf01) <= 300 else None
