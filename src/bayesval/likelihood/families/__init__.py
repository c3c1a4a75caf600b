"""The 24 likelihood families of thesis Appendix A.1, keyed by their scipy.stats names.

Each family fulfils :class:`bayesval.likelihood.base.Family`: a maximum-likelihood ``fit`` (for the
ranking of §4.3, Eq. 4.2), and the statistical model of the hypothesis tests (§4.4, §4.5) — which
parameter is the location parameter θ_l as the thesis defines it, which nuisance parameters are
constant (computed from the data) or unknown with a prior, and the PyMC counterpart.

The declarations are grouped by the data they model — :mod:`.real_line`, :mod:`.bounded`
([0, 1] and the circle), :mod:`.positive` — on the machinery of :mod:`.scipy_family`; the numerical
kernels are in :mod:`bayesval.likelihood.kernels`.

Conventions shared by every family (units: those of the data y, a relative difference, §4.2):

* ``sd(y)`` is the population standard deviation ``np.std(y)`` (ddof = 0), as in Eq. 4.4 / Eq. 5.2.
* Default priors (``priors="default"``): scale-type nuisance parameters get ``HalfNormal(5·sd(y))``
  (weakly informative, scaled to the data so the prior is nearly flat where the likelihood lives,
  whatever the data's magnitude); the asymmetric Laplace's rate ``b`` gets ``HalfNormal(20/sd(y))``
  (see :class:`~.real_line.LaplaceAsymmetric`); the von Mises concentration κ ``HalfNormal(5/var(y))``.
  Dimensionless shape parameters get ``U(lower, lower + 10·max(estimate, 1))`` with a moment
  estimate of the shape (gamma, invgamma, weibull_min); skew-normal α ~ U(−20, 20), Student-t
  ν ~ U(1, 100), asymmetric-Laplace κ ~ U(0, 50) (thesis, Eq. 5.3).
* Thesis priors (``priors="thesis"``): Eq. 5.2 and 5.3 exactly, uniform priors elsewhere
  (§5.4.2.1; :mod:`bayesval.likelihood.declarations` gives the bounds and why);
  ``family.prior_deviations()`` lists where the default deviates.
* Each class's ``fixed_doc`` says which native parameters the maximum-likelihood fit holds fixed
  (e.g. beta and triang: loc = 0, scale = 1; the positive families: loc = 0).
* Families whose scipy ``loc`` is fixed at 0 (positive support: halfnorm, expon, gamma, invgamma,
  weibull_min, lognorm, chi2, wald, pareto, rice) have no location parameter; their θ_l is the mean
  E[y], as the thesis does for Pareto (§5.4.1, Eq. 5.6).
* Where a combination of θ and nuisance is invalid, ``native`` returns NaN there and ``loglike``
  gives −inf.
"""

from __future__ import annotations

from bayesval.errors import ParameterError
from bayesval.likelihood.base import Family
from bayesval.likelihood.declarations import PRIOR_SCHEMES
from bayesval.likelihood.families.bounded import Beta, Triang, TruncNorm, VonMises
from bayesval.likelihood.families.positive import (
    Chi2,
    Expon,
    Gamma,
    HalfNorm,
    InvGamma,
    LogNorm,
    Pareto,
    Rice,
    Wald,
    WeibullMin,
)
from bayesval.likelihood.families.real_line import (
    Cauchy,
    ExponNorm,
    GumbelR,
    Laplace,
    LaplaceAsymmetric,
    Logistic,
    Norm,
    SkewNorm,
    StudentT,
    Uniform,
)
from bayesval.likelihood.families.scipy_family import FitFailure, ScipyFamily
from bayesval.likelihood.kernels import sum_log1p_square, sum_log_ndtr

__all__ = ["FAMILIES", "FitFailure", "get_family", "ScipyFamily", "PRIOR_SCHEMES", "sum_log_ndtr",
           "sum_log1p_square"]

#: Appendix A.1 order.
_CLASSES: tuple[type[ScipyFamily], ...] = (
    Uniform, Norm, TruncNorm, HalfNorm, SkewNorm, Beta, Expon, Laplace, LaplaceAsymmetric, StudentT,
    Cauchy, Gamma, InvGamma, WeibullMin, LogNorm, Chi2, Wald, Pareto, ExponNorm, VonMises, Triang,
    GumbelR, Rice, Logistic)
#: one instance per family and prior scheme.
_BY_SCHEME: dict[str, dict[str, Family]] = {
    scheme: {cls.name: cls(priors=scheme) for cls in _CLASSES} for scheme in PRIOR_SCHEMES}
#: the families with the default priors, Appendix A.1 order.
FAMILIES: dict[str, Family] = _BY_SCHEME["default"]


def get_family(name: str, priors: str = "default") -> Family:
    """The family registered under the scipy.stats ``name``, carrying the prior scheme ``priors``
    ("default" or "thesis"; the same instance on every call); unknown name → ParameterError."""
    if priors not in _BY_SCHEME:
        raise ParameterError("priors", priors, f"must be one of {', '.join(PRIOR_SCHEMES)}",
                             source="bayesval.likelihood.families")
    try:
        return _BY_SCHEME[priors][name]
    except KeyError:
        raise ParameterError("family", name, f"unknown; known families: {', '.join(FAMILIES)}",
                             source="bayesval.likelihood.families") from None
