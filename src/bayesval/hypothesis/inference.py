"""One entry to the hypotheses on a functional of d, whatever the inference behind it.

:func:`functional_hypothesis` dispatches on ``family``: ``"none"`` → family-free
(:mod:`bayesval.hypothesis.bootstrap`), ``"auto"`` → family-averaged
(:mod:`bayesval.hypothesis.averaging`), a family → :func:`bayesval.hypothesis.functionals.family_functional`.
"""

from __future__ import annotations

from bayesval.hypothesis.averaging import averaged_functional
from bayesval.hypothesis.bootstrap import bootstrap_functional
from bayesval.hypothesis.functionals import Functional, FunctionalResult, family_functional
from bayesval.likelihood.base import Family

__all__ = ["functional_hypothesis"]


def functional_hypothesis(y, functional: str | Functional, eps: float, family: Family | str = "auto",
                          **options) -> FunctionalResult:
    """PE and MC on ``functional``: family ``"none"`` → the family-free Bayesian bootstrap
    (:func:`~bayesval.hypothesis.bootstrap.bootstrap_functional`), ``"auto"`` → averaged over the
    top-K families (:func:`~bayesval.hypothesis.averaging.averaged_functional`), a family name or
    :class:`Family` → :func:`family_functional`. ``options`` go to the chosen function."""
    if isinstance(family, str) and family.strip().lower() == "none":
        return bootstrap_functional(y, functional, eps, **options)
    if isinstance(family, str) and family.strip().lower() == "auto":
        return averaged_functional(y, functional, eps, **options)
    return family_functional(y, family, functional, eps, **options)

