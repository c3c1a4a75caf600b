"""The decision rules, each in one place; every output (results.json, report, CLI) reads their result.

* :func:`interval_decision` — parameter estimation (§2.1.4, Fig. 2.4): an HDI against a ROPE, the
  closed interval where H0 holds (either end may be infinite);
  :func:`rope_decision` the thesis's case, θ_l against [0, ε] (H0: θ_l ≤ ε).
* :func:`decide` — model comparison (§4.5): the confidence κ = p(H0 | y) against a threshold.
* :func:`final_decision` — a test case from its metrics' decisions (§5.4.2.3).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Literal

from bayesval.errors import ParameterError
from bayesval.hypothesis._inputs import check_probability

Decision = Literal["valid", "invalid", "inconclusive"]
FinalDecision = Literal["accepted", "rejected", "inconclusive"]
DECISIONS: tuple[Decision, ...] = ("valid", "invalid", "inconclusive")

#: κ at or above which the abstract model is valid (§4.5: "at least strong", κ ≥ ~90 %).
DEFAULT_THRESHOLD = 0.90


def interval_decision(hdi: tuple[float, float], rope: tuple[float, float]) -> Decision:
    """Fig. 2.4 with the ROPE [a, b] (the region of H0): HDI inside → valid; HDI disjoint from it →
    invalid; overlapping → inconclusive. ``(-inf, ε)`` is H0: x ≤ ε; ``(c, inf)`` is H0: x ≥ c."""
    lo, hi = float(hdi[0]), float(hdi[1])
    a, b = float(rope[0]), float(rope[1])
    if a <= lo and hi <= b:
        return "valid"
    if hi < a or lo > b:
        return "invalid"
    return "inconclusive"


def rope_decision(hdi: tuple[float, float], eps: float) -> Decision:
    """Fig. 2.4 with ROPE [0, ε]: HDI inside → valid; wholly above ε → invalid; overlapping → inconclusive."""
    return interval_decision(hdi, (-math.inf, eps))


def decide(kappa: float, threshold: float = DEFAULT_THRESHOLD) -> Decision:
    """``valid`` iff κ ≥ threshold (§4.5); ``invalid`` iff 1 − κ ≥ threshold; else ``inconclusive``."""
    threshold = check_probability("threshold", threshold)
    if kappa >= threshold:
        return "valid"
    if 1.0 - kappa >= threshold:
        return "invalid"
    return "inconclusive"


def final_decision(decisions: Iterable[str]) -> FinalDecision:
    """Combine the decisions of the metrics included in the decision (§5.4.2.3).

    ``rejected`` if any is ``invalid``; ``accepted`` if there is at least one and all are ``valid``;
    ``inconclusive`` otherwise (some inconclusive, or no metric left to decide on).
    """
    ds = [str(d).lower() for d in decisions]
    for d in ds:
        if d not in DECISIONS:
            raise ParameterError("decision", d, "must be one of valid, invalid, inconclusive")
    if any(d == "invalid" for d in ds):
        return "rejected"
    if ds and all(d == "valid" for d in ds):
        return "accepted"
    return "inconclusive"
