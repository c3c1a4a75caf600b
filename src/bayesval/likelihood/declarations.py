"""What a likelihood family declares, apart from the kernels that compute with it.

* :class:`Param` — a native (scipy keyword) parameter: its constraint, whether the maximum-
  likelihood fit holds it fixed, and when a fitted value is *degenerate* (a spread collapsed to a
  spike, a shape run off to a limit the family only reaches in a degenerate case).
* :class:`PriorRule` — a nuisance prior as a rule on the data, with its printed form.
* :class:`Nuisance` — an unknown nuisance parameter with its prior under each prior scheme
  (``"default"`` and ``"thesis"``) and, where they differ, why the default deviates.

Prior schemes. ``"thesis"`` is the thesis's statistical model: Eq. 5.2 (Beta: σ = std(d)
constant), Eq. 5.3 (asymmetric Laplace: b ~ U(0, 5), κ ~ U(0, 50)), and for the other unknown
parameters "non-informative priors, and specifically uniform prior distributions" (§5.4.2.1, whose
bounds the thesis does not print). Where the default already is uniform, the thesis scheme uses
it. Where the default is a half-normal HalfNormal(s), the thesis scheme uses U(0, 4s): the range
the half-normal covers (4s lies beyond its 99.99 % quantile 3.89s), flat as §5.4.2.1 asks, and
scaled to the data as the default is. ``"default"`` is the one the hypothesis tests use unless told
otherwise; :meth:`Family.prior_deviations` lists where it differs from the thesis and why.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from bayesval.likelihood.base import Prior
from bayesval.likelihood.constraints import Constraint

__all__ = ["Param", "PriorRule", "Nuisance", "PRIOR_SCHEMES", "SHAPE_BOUND", "SPREAD_FLOOR",
           "EXTREME_TOL", "sd", "halfnormal_rule", "uniform_rule", "halfnormal_nuisance", "scale_nuisance",
           "SCALE_REASON"]

#: the prior schemes a family can carry (``Family.priors``).
PRIOR_SCHEMES: tuple[str, ...] = ("default", "thesis")
#: a dimensionless shape whose fitted |value| exceeds this (or falls below its inverse, where the
#: declaration says so) has run off to a degenerate limit (e.g. skew normal α → ∞: a half-normal
#: whose location is min(y)).
SHAPE_BOUND = 1e6
#: a fitted spread (a scale in the units of y) below SPREAD_FLOOR·sd(y) is a spike, not a fit.
SPREAD_FLOOR = 1e-6
#: a fitted θ_l sits at a sample extreme when at most one datum lies more than
#: EXTREME_TOL·(max y − min y) below it (or above it).
EXTREME_TOL = 1e-6


def sd(y: np.ndarray) -> float:
    """Population standard deviation of the data (ddof = 0), the σ of Eq. 4.4 and Eq. 5.2."""
    return float(np.std(y))


@dataclass(frozen=True)
class Param:
    """A native scipy parameter of a family.

    ``fixed``: the value the maximum-likelihood fit holds it at (e.g. Beta loc = 0, scale = 1).
    ``spread``: it is a width in the units of y; a fitted value below SPREAD_FLOOR·sd(y) is
    degenerate. ``healthy``: the range of fitted values that are not degenerate (outside it the
    family has reached a limit in which θ_l loses its meaning).
    """

    name: str
    constraint: Constraint
    fixed: float | None = None
    spread: bool = False
    healthy: tuple[float, float] | None = None


@dataclass(frozen=True)
class PriorRule:
    """A nuisance prior as a function of the data, with its printed form (e.g. "HalfNormal(5·sd(y))")."""

    text: str
    build: Callable[[np.ndarray], Prior]

    def __call__(self, y: np.ndarray) -> Prior:
        return self.build(np.asarray(y, dtype=float))

    def __str__(self) -> str:
        return self.text


def halfnormal_rule(text: str, scale: Callable[[np.ndarray], float]) -> PriorRule:
    """HalfNormal(scale(y)), printed as ``HalfNormal(text)``."""
    return PriorRule(f"HalfNormal({text})", lambda y: Prior("halfnormal", scale=float(scale(y))))


def uniform_rule(lower: float | str, upper: float | str,
                 bounds: Callable[[np.ndarray], tuple[float, float]] | None = None) -> PriorRule:
    """U(lower, upper): fixed numbers, or printed forms with ``bounds(y) → (lower, upper)``."""
    if bounds is None:
        lo, hi = float(lower), float(upper)
        return PriorRule(f"U({lo:g}, {hi:g})", lambda y: Prior("uniform", lower=lo, upper=hi))

    def build(y):
        lo, hi = bounds(y)
        return Prior("uniform", lower=float(lo), upper=float(hi))

    return PriorRule(f"U({lower}, {upper})", build)


def _thesis_uniform(text: str, scale: Callable[[np.ndarray], float]) -> PriorRule:
    """U(0, 4·s(y)), printed as ``U(0, text)``: the thesis-scheme counterpart of HalfNormal(s)."""
    return uniform_rule(0, text, lambda y: (0.0, 4.0 * float(scale(y))))


#: why a half-normal default deviates from the thesis's uniform prior (§5.4.2.1).
SCALE_REASON = ("the thesis prints no bounds for this uniform prior; the half-normal, scaled to the "
                "data, is nearly flat where the likelihood lives whatever the data's magnitude and "
                "has no hard upper edge for the posterior to pile against")
_UNIFORM_SOURCE = "§5.4.2.1: uniform, non-informative (bounds chosen here: U(0, 4·s) for HalfNormal(s))"


@dataclass(frozen=True)
class Nuisance:
    """An unknown nuisance parameter: its prior under each scheme (``thesis`` None: the thesis
    scheme uses the default, which is then already what the thesis says) and, where the default
    deviates from the thesis, ``reason`` and the thesis's clause ``source``."""

    name: str
    default: PriorRule
    thesis: PriorRule | None = None
    reason: str = ""
    source: str = ""

    def prior(self, scheme: str) -> PriorRule:
        return self.thesis if scheme == "thesis" and self.thesis is not None else self.default


def halfnormal_nuisance(name: str, default_text: str, thesis_text: str,
                        scale: Callable[[np.ndarray], float], reason: str = SCALE_REASON,
                        source: str = _UNIFORM_SOURCE) -> Nuisance:
    """A nuisance with the default HalfNormal(scale(y)) (printed ``HalfNormal(default_text)``) and
    the thesis scheme's U(0, 4·scale(y)) (printed ``U(0, thesis_text)``)."""
    return Nuisance(name, halfnormal_rule(default_text, scale), _thesis_uniform(thesis_text, scale),
                    reason, source)


def scale_nuisance(name: str) -> Nuisance:
    """A scale-type nuisance (units of y): HalfNormal(5·sd(y)) by default, U(0, 20·sd(y)) in the
    thesis scheme."""
    return halfnormal_nuisance(name, "5·sd(y)", "20·sd(y)", lambda y: 5.0 * max(sd(y), 1e-12))
