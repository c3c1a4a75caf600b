"""The contract every likelihood family fulfils (thesis §4.3, §4.4, Appendix A).

A family says all the hypothesis code needs to know about it, so that code never branches on a
family's name:

* how to **fit** it to data (maximum likelihood, for the ranking of §4.3 / Eq. 4.2),
* its **statistical model** for the hypothesis tests (§4.4): which parameter is the *location
  parameter* θ_l as the thesis defines it (``location``), which nuisance parameters are held
  constant at values computed from the data (``constants``), which are unknown with a prior
  (``nuisance_priors``), and how θ_l and the nuisance map onto the family's native parameters;
* the same model in two forms, NumPy (``loglike``, for quadrature and bridge sampling) and PyMC
  (``pymc_dist``, for NUTS and posterior predictive sampling), which must agree to float precision;
* the alternative parameterisation by the expected value E[y] (thesis §6.3, future work):
  ``parameterisation="mean"`` makes θ the mean of the distribution instead of its location;
* which data it can model (``domain``, a named constraint; ``check_support`` raises before any
  fit or sampler sees data outside it), where its log-likelihood has kinks in θ (``kinks``, for
  quadrature breakpoints), and when a fit is degenerate (``degeneracy``, for the ranking);
* its prior scheme (``priors``: ``"default"`` or ``"thesis"``, chosen when the family is made) and
  where the default priors deviate from the thesis's (``prior_deviations``).

Shapes: ``y`` is a 1-D array of observations; ``theta`` and each nuisance value are arrays that
broadcast against each other (a grid, or a vector of posterior draws); ``loglike`` sums over ``y``
and returns the broadcast shape.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar, Literal, Protocol

import numpy as np
from scipy import stats

from bayesval.errors import ParameterError
from bayesval.likelihood import constraints
from bayesval.likelihood.constraints import Constraint

Parameterisation = Literal["location", "mean"]
#: θ, nuisance dict → Σ_i log p(y_i | θ, nuisance) for one prepared dataset (see ``loglike_function``).
LoglikeFunction = Callable[..., np.ndarray]


@dataclass(frozen=True)
class Prior:
    """Prior of one nuisance parameter: ``uniform(lower, upper)`` or ``halfnormal(scale)``.

    ``lower``/``upper`` are also the parameter's admissible bounds (used by quadrature and by the
    diagnostic that flags posterior mass piled against a prior bound).
    """

    kind: Literal["uniform", "halfnormal"]
    lower: float = 0.0
    upper: float = np.inf
    scale: float = 1.0

    def logpdf(self, x: np.ndarray) -> np.ndarray:
        """log density at ``x`` (−inf outside the support, NaN for NaN), equal to scipy's
        ``uniform(lower, upper − lower).logpdf`` / ``halfnorm(scale=scale).logpdf`` (closed forms:
        building a frozen scipy distribution per call would dominate the quadrature's hot loop)."""
        x = np.asarray(x, dtype=float)
        with np.errstate(invalid="ignore"):
            if self.kind == "uniform":
                width = self.upper - self.lower
                if not width > 0:
                    return np.full(x.shape, np.nan)
                inside = (x >= self.lower) & (x <= self.upper)
                out = np.where(inside, -np.log(width), -np.inf)
            else:
                if not self.scale > 0:
                    return np.full(x.shape, np.nan)
                out = np.where(x >= 0, 0.5 * np.log(2.0 / np.pi) - np.log(self.scale)
                               - 0.5 * (x / self.scale) ** 2, -np.inf)
        return np.where(np.isnan(x), np.nan, out)

    def pymc(self, name: str):
        """Create this prior as a PyMC random variable (call inside a ``pm.Model`` context)."""
        import pymc as pm

        # np.float64: PyTensor would turn a whole-valued Python float into a float32 constant.
        if self.kind == "uniform":
            return pm.Uniform(name, lower=np.float64(self.lower), upper=np.float64(self.upper))
        return pm.HalfNormal(name, sigma=np.float64(self.scale))


@dataclass(frozen=True)
class FitResult:
    """Maximum-likelihood fit of a family: native scipy parameters and goodness of fit inputs."""

    family: str
    params: dict[str, float]      # keyword arguments of the scipy distribution, e.g. {"a":…, "loc":…}
    loglik: float                 # Σ log pdf(y) at the fitted parameters
    n_free: int                   # number of parameters actually estimated (for AIC/BIC)
    fit_seconds: float


class CollapsedNuisance(Protocol):
    """A family's nuisance parameters integrated out analytically for one dataset."""

    def log_marginal(self, theta: np.ndarray) -> np.ndarray:
        """log ∫ p(y | θ, η) p(η) dη for each θ (−inf where impossible)."""

    def sample(self, theta: np.ndarray, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """Exact draws of η | θ, y, one per entry of ``theta``, by nuisance name."""


class Family(ABC):
    """A likelihood family, keyed by its scipy.stats name (Appendix A.1)."""

    #: scipy.stats name, e.g. "beta", "laplace_asymmetric".
    name: ClassVar[str]
    #: the scipy.stats distribution object.
    scipy_dist: ClassVar[stats.rv_continuous]
    #: thesis name of the location parameter, e.g. "mu" (Beta mean, Eq. 5.2), "c" (triangular mode).
    location: ClassVar[str]
    #: one-line definition of θ_l and of the nuisance treatment, with the thesis equation.
    location_doc: ClassVar[str]
    #: the values y the family can model (numpyro's ``support``; :meth:`support` gives the
    #: support of one fitted distribution).
    domain: ClassVar[Constraint] = constraints.real
    #: the prior scheme of this instance, "default" or "thesis" (see ``nuisance_priors``).
    priors: str = "default"

    def __init__(self, priors: str = "default") -> None:
        if priors not in ("default", "thesis"):
            raise ParameterError("priors", priors, "must be 'default' or 'thesis'", source=self.name)
        self.priors = priors

    def __repr__(self) -> str:
        return f"{type(self).__name__}(priors={self.priors!r})"

    # ----- data -------------------------------------------------------------------------------
    def check_support(self, y, source: str = "argument") -> np.ndarray:
        """``y`` as a 1-D float array, or ParameterError naming the first value outside
        :attr:`domain` (NaN and ±inf included), its index, the family and its support."""
        y = np.asarray(y, dtype=float)
        if y.ndim != 1:
            raise ParameterError("y", f"shape {y.shape}", f"must be one-dimensional for {self.name}",
                                 source=source)
        bad = ~self.domain.check(y)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            what = "not a finite number" if not np.isfinite(y[i]) else "outside the support"
            raise ParameterError(f"y[{i}]", float(y[i]),
                                 f"{what}: the support of {self.name} is {self.domain} "
                                 f"({int(bad.sum())} of {y.size} values outside)", source=source)
        return y

    def logpdf(self, y, **native) -> np.ndarray:
        """log density at ``y`` for native parameters (broadcast); scipy's unless a family has a
        more accurate form. :meth:`loglike`, :meth:`fit` and the ranking use it."""
        return self.scipy_dist.logpdf(y, **native)

    def cdf(self, y, **native) -> np.ndarray:
        """CDF at ``y`` for native parameters (broadcast); scipy's unless a family has a more
        accurate form (the ranking's Kolmogorov–Smirnov statistic uses it)."""
        return self.scipy_dist.cdf(y, **native)

    def kinks(self, y: np.ndarray, constants: dict[str, float] | None = None,
              parameterisation: Parameterisation = "location",
              nuisance: dict[str, float] | None = None) -> np.ndarray:
        """Sorted θ values where θ ↦ log p(y | θ, η) is not smooth (a kink or a jump), for
        quadrature breakpoints: the data points of the Laplace, asymmetric Laplace and triangular
        families, the support edges where they move with θ. With scalar ``nuisance`` η: the kinks
        at that η; without: those of the marginal m(θ) = ∫ p(y | θ, η) p(η) dη (kinks whose place
        moves with η are smoothed out there). Empty by default (a smooth family)."""
        return np.empty(0)

    def theta_support(self, y: np.ndarray, constants: dict[str, float] | None = None,
                      parameterisation: Parameterisation = "location") -> tuple[float, float]:
        """The θ interval within [0, 1] where the model is defined (outside it the likelihood is
        zero). Its ends are quadrature panel edges from the start: m(θ) may peak against them, far
        from its main mode, where no panel of the main mode would look. [0, 1] by default."""
        return (0.0, 1.0)

    def prior_deviations(self) -> list[dict[str, str]]:
        """Where this family's default priors deviate from the thesis's: one dict per parameter
        with ``parameter``, ``default``, ``thesis``, ``reason`` (and ``thesis_source``, the clause).
        The same list whatever :attr:`priors` this instance carries. Empty by default."""
        return []

    def degeneracy(self, params: dict[str, float], y: np.ndarray) -> str | None:
        """Why the fit with native ``params`` to ``y`` is degenerate (a shape run off to a limit,
        a spread collapsed to a spike, θ_l at a sample extreme), or None if it is not (the default)."""
        return None

    # ----- fitting (§4.3) -------------------------------------------------------------------
    @abstractmethod
    def fit(self, y: np.ndarray) -> FitResult:
        """Maximum-likelihood fit to ``y`` (raises on failure; the ranking skips and reports it)."""

    def frozen(self, params: dict[str, float]):
        """The frozen scipy distribution for fitted native ``params``."""
        return self.scipy_dist(**params)

    def support(self, params: dict[str, float]) -> tuple[float, float]:
        """Support [a, b] of the distribution with native ``params``."""
        return tuple(float(v) for v in self.frozen(params).support())

    # ----- statistical model for hypothesis tests (§4.4, §4.5) ----------------------------
    @abstractmethod
    def constants(self, y: np.ndarray) -> dict[str, float]:
        """Nuisance parameters held constant, computed from the data (e.g. σ = std(y), Eq. 5.2)."""

    @abstractmethod
    def nuisance_priors(self, y: np.ndarray) -> dict[str, Prior]:
        """Unknown nuisance parameters and their priors (e.g. b, κ of Eq. 5.3) under this
        instance's prior scheme :attr:`priors`; may be empty."""

    @abstractmethod
    def native(self, theta, nuisance: dict[str, np.ndarray], constants: dict[str, float],
               parameterisation: Parameterisation = "location") -> dict[str, np.ndarray]:
        """Map θ (location or mean) and nuisance onto native scipy keyword arguments (broadcast).

        Where the combination is invalid (e.g. Beta σ ≥ √(μ(1−μ))), return NaN entries; ``loglike``
        then gives −inf there.
        """

    def loglike(self, y: np.ndarray, theta, nuisance: dict[str, np.ndarray] | None = None,
                constants: dict[str, float] | None = None,
                parameterisation: Parameterisation = "location") -> np.ndarray:
        """Σ_i log p(y_i | θ, nuisance) with NumPy/SciPy, broadcast over θ and nuisance."""
        y = np.asarray(y, dtype=float)
        nuisance = nuisance or {}
        constants = self.constants(y) if constants is None else constants
        theta = np.asarray(theta, dtype=float)
        shape = np.broadcast_shapes(theta.shape, *(np.shape(v) for v in nuisance.values()))
        kw = {k: np.broadcast_to(np.asarray(v, dtype=float), shape)[..., None]
              for k, v in self.native(theta, nuisance, constants, parameterisation).items()}
        with np.errstate(all="ignore"):
            lp = self.logpdf(y, **kw).sum(axis=-1)
        return np.where(np.isfinite(lp), lp, -np.inf)

    def loglike_function(self, y: np.ndarray, constants: dict[str, float] | None = None,
                         parameterisation: Parameterisation = "location") -> LoglikeFunction:
        """``f(theta, nuisance=None)`` equal to ``loglike(y, theta, nuisance, constants,
        parameterisation)``, prepared once per dataset and called many times (quadrature's hot loop).

        This default is a closure over :meth:`loglike`; families override it with sufficient
        statistics or direct formulas. ``loglike`` stays the reference implementation.
        """
        y = np.asarray(y, dtype=float)
        constants = self.constants(y) if constants is None else constants

        def loglike(theta, nuisance: dict[str, np.ndarray] | None = None) -> np.ndarray:
            return self.loglike(y, theta, nuisance, constants, parameterisation)

        return loglike

    def collapsed_nuisance(self, y: np.ndarray, constants: dict[str, float] | None = None,
                           parameterisation: Parameterisation = "location") -> CollapsedNuisance | None:
        """The nuisance parameters integrated out in closed form for dataset ``y``, or None (the
        default: quadrature integrates them). Families whose conditional posterior of the nuisance
        has a hard edge that Gauss–Hermite quadrature cannot follow (the uniform's width) provide it.
        """
        return None

    @abstractmethod
    def pymc_dist(self, name: str, theta, nuisance: dict, constants: dict[str, float],
                  parameterisation: Parameterisation = "location", observed=None):
        """The PyMC counterpart with θ (a PyTensor variable) and nuisance variables; call inside a
        ``pm.Model``. Must match :meth:`loglike` (tests compare them)."""

    def sample(self, theta, nuisance: dict[str, np.ndarray], constants: dict[str, float], size: int,
               rng: np.random.Generator, parameterisation: Parameterisation = "location") -> np.ndarray:
        """Posterior-predictive draws: one row of ``size`` values per (θ, nuisance) entry."""
        theta = np.asarray(theta, dtype=float)
        shape = np.broadcast_shapes(theta.shape, *(np.shape(v) for v in nuisance.values()))
        kw = {k: np.broadcast_to(np.asarray(v, dtype=float), shape)[..., None]
              for k, v in self.native(theta, nuisance, constants, parameterisation).items()}
        return self.scipy_dist.rvs(size=(*shape, size), random_state=rng, **kw)

    def mean(self, theta, nuisance: dict[str, np.ndarray], constants: dict[str, float],
             parameterisation: Parameterisation = "location") -> np.ndarray:
        """E[y] for the given θ and nuisance (equals θ when ``parameterisation == "mean"``)."""
        return self.scipy_dist.mean(**self.native(theta, nuisance, constants, parameterisation))
