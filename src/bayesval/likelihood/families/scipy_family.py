"""The machinery shared by the 24 families: a family *declares* its data support, its native
parameters with their constraints, its nuisance parameters with their priors under each scheme,
its θ → native mapping (once, against an array namespace) and its PyMC counterpart; this class
turns those declarations into the :class:`~bayesval.likelihood.base.Family` contract.

* ``native`` (NumPy) and ``pymc_dist`` (PyTensor) both call the one mapping ``_to_native``.
  ``native`` returns NaN wherever a native value breaks its declared constraint (or the family's
  ``_invalid`` condition holds), so ``loglike`` gives −inf there.
* ``fit`` checks the data against ``domain`` first (ParameterError naming the value), then runs
  the family's ``_mle``.
* ``loglike_function`` uses the family's prepared statistics (``_prepare``) and direct formula
  (``_loglike_native``) where it has them, else the reference ``loglike``.
* ``degeneracy`` reads the ``Param`` declarations and ``theta_native``.
"""

from __future__ import annotations

import time
from abc import abstractmethod
from typing import ClassVar

import numpy as np
from scipy import optimize, stats

from bayesval.errors import BayesvalError, ParameterError
from bayesval.likelihood.base import Family, FitResult, Parameterisation, Prior
from bayesval.likelihood.constraints import Constraint
from bayesval.likelihood.declarations import (
    EXTREME_TOL,
    SPREAD_FLOOR,
    Nuisance,
    Param,
    sd,
)
from bayesval.likelihood.namespace import NUMPY, PYTENSOR

__all__ = ["FitFailure", "ScipyFamily", "minimise", "skewness"]


class FitFailure(BayesvalError, RuntimeError):
    """A maximum-likelihood fit did not converge or gave a non-finite likelihood."""


def minimise(nll, starts, jac: bool = False) -> np.ndarray:
    """Deterministic minimisation from each start (BFGS when ``nll`` also returns its gradient,
    else Nelder–Mead); the best optimum (raises FitFailure if no start gives a finite value)."""
    best = None
    for x0 in starts:
        if jac:
            res = optimize.minimize(nll, np.asarray(x0, dtype=float), jac=True, method="BFGS",
                                    options={"gtol": 1e-6, "maxiter": 150})
        else:
            res = optimize.minimize(nll, np.asarray(x0, dtype=float), method="Nelder-Mead",
                                    options={"xatol": 1e-7, "fatol": 1e-8, "maxiter": 3000})
        if np.isfinite(res.fun) and res.fun < 1e299 and (best is None or res.fun < best.fun):
            best = res
    if best is None:
        raise FitFailure("no start gave a finite likelihood")
    return best.x


def skewness(y: np.ndarray) -> float:
    return float(stats.skew(y))


def _as_f64(x):
    """A PyTensor variable unchanged; a number or array as a float64 PyTensor constant."""
    import pytensor.tensor as pt
    from pytensor.graph.basic import Variable

    if isinstance(x, Variable):
        return x
    return pt.as_tensor_variable(np.asarray(x, dtype="float64"))


class ScipyFamily(Family):
    """A family built from its declarations (module docstring)."""

    #: number of parameters estimated by :meth:`_mle` (for AIC/BIC).
    n_free: ClassVar[int]
    #: the native scipy parameters, with constraints and degeneracy bounds.
    params: ClassVar[tuple[Param, ...]]
    #: the unknown nuisance parameters and their priors under each scheme.
    nuisance: ClassVar[tuple[Nuisance, ...]] = ()
    #: what the fit fixes, e.g. "loc = 0, scale = 1".
    fixed_doc: ClassVar[str] = "nothing fixed"
    #: the native parameter that is θ_l in the location parameterisation; None: θ_l = E[y].
    theta_native: ClassVar[str | None] = "loc"
    #: the PyMC distribution and its arguments by native parameter (see :meth:`_pymc_kwargs`).
    pymc_name: ClassVar[str]
    pymc_args: ClassVar[dict[str, str]] = {}

    # ----- declarations, derived ------------------------------------------------------------
    @property
    def nuisance_names(self) -> tuple[str, ...]:
        """Names of the unknown nuisance parameters (keys of :meth:`nuisance_priors`)."""
        return tuple(n.name for n in self.nuisance)

    #: ``arg_constraints`` as built from ``params`` when the class is defined.
    _constraint_of: ClassVar[dict[str, Constraint]] = {}

    def __init_subclass__(cls, **kwargs) -> None:
        super().__init_subclass__(**kwargs)
        if "params" in cls.__dict__:
            cls._constraint_of = {p.name: p.constraint for p in cls.params}

    @property
    def arg_constraints(self) -> dict[str, Constraint]:
        """Constraint of each native parameter, by scipy keyword (numpyro's ``arg_constraints``)."""
        return dict(self._constraint_of)

    @property
    def data_support(self) -> tuple[float, float, bool, bool]:
        """:attr:`domain` as (lower, upper, lower_open, upper_open)."""
        d = self.domain
        return d.lower, d.upper, not d.lower_closed, not d.upper_closed

    def nuisance_priors(self, y: np.ndarray) -> dict[str, Prior]:
        """The nuisance priors of this instance's scheme (:attr:`priors`), built from the data."""
        return {n.name: n.prior(self.priors)(y) for n in self.nuisance}

    def prior_deviations(self) -> list[dict[str, str]]:
        return [{"parameter": n.name, "default": str(n.default), "thesis": str(n.thesis),
                 "reason": n.reason, "thesis_source": n.source}
                for n in self.nuisance if n.thesis is not None and str(n.thesis) != str(n.default)]

    # ----- fitting (§4.3) ---------------------------------------------------------------------
    @abstractmethod
    def _mle(self, y: np.ndarray) -> dict[str, float]:
        """Native scipy parameters maximising the likelihood of ``y`` (support already checked)."""

    def _check_support(self, y: np.ndarray) -> None:
        self.check_support(y)

    def fit(self, y: np.ndarray) -> FitResult:
        """Maximum-likelihood fit (§4.3); raises ParameterError (support) or FitFailure."""
        t0 = time.perf_counter()
        y = self.check_support(y)
        try:
            with np.errstate(all="ignore"):
                params = {k: float(v) for k, v in self._mle(y).items()}
        except (ValueError, RuntimeError, FloatingPointError, ZeroDivisionError) as exc:
            if isinstance(exc, BayesvalError):
                raise
            raise FitFailure(f"{self.name}: fit failed: {exc}") from exc
        with np.errstate(all="ignore"):
            loglik = float(np.sum(self.logpdf(y, **params)))
        if not all(np.isfinite(list(params.values()))) or not np.isfinite(loglik):
            raise FitFailure(f"{self.name}: fit gave non-finite parameters or log-likelihood "
                             f"(params={params}, loglik={loglik})")
        return FitResult(self.name, params, loglik, self.n_free, time.perf_counter() - t0)

    def fitted_theta(self, params: dict[str, float]) -> float:
        """θ_l (location parameterisation) of the fitted distribution with native ``params``."""
        if self.theta_native is None:
            return float(self.scipy_dist.mean(**params))
        return float(params[self.theta_native])

    def degeneracy(self, params: dict[str, float], y: np.ndarray) -> str | None:
        """A fitted spread below SPREAD_FLOOR·sd(y), a value outside its declared ``healthy``
        range, or θ_l at a sample extreme: at most one datum lies beyond it (more than
        EXTREME_TOL·range(y) away) — an order-statistic MLE such as the asymmetric Laplace's
        cannot sit on the extreme itself, only next to it (declarations module)."""
        y = np.asarray(y, dtype=float)
        spread = sd(y)
        reasons = []
        for p in self.params:
            if p.fixed is not None or p.name not in params:
                continue
            v = float(params[p.name])
            if p.spread and v < SPREAD_FLOOR * spread:
                reasons.append(f"{p.name} = {v:.3g} < {SPREAD_FLOOR:g}·sd(y) (a spike)")
            if p.healthy is not None and not p.healthy[0] <= v <= p.healthy[1]:
                reasons.append(f"{p.name} = {v:.3g} outside [{p.healthy[0]:g}, {p.healthy[1]:g}]")
        with np.errstate(all="ignore"):
            theta = self.fitted_theta(params)
        tol = EXTREME_TOL * float(np.ptp(y))
        if not np.isfinite(theta):
            reasons.append(f"θ_l = {theta} (the fitted distribution has no finite θ_l)")
        else:
            beyond_each = (("min", int(np.sum(y < theta - tol))), ("max", int(np.sum(y > theta + tol))))
            for label, beyond in beyond_each:
                if beyond <= 1:
                    reasons.append(f"θ_l = {theta:.6g} at or beyond the sample {label} "
                                   f"({beyond} of {y.size} data beyond it)")
        return "; ".join(reasons) or None

    # ----- the statistical model (§4.4): θ → native -------------------------------------------
    @abstractmethod
    def _to_native(self, xp, theta, nuisance: dict, constants: dict,
                   parameterisation: Parameterisation) -> dict:
        """Native scipy parameters from θ (location or mean) and the nuisance, written against the
        array namespace ``xp`` (NumPy for :meth:`native`, PyTensor for :meth:`pymc_dist`)."""

    def _invalid(self, theta, nuisance: dict, constants: dict, parameterisation: Parameterisation,
                 native: dict):
        """Where θ and the nuisance are invalid beyond the native parameters' constraints
        (NumPy boolean array), or None. E.g. Pareto θ ≤ m."""
        return None

    def _validate(self, nuisance: dict, parameterisation: str) -> None:
        if parameterisation not in ("location", "mean"):
            raise ParameterError("parameterisation", parameterisation, "must be 'location' or 'mean'",
                                 source=self.name)
        missing = set(self.nuisance_names) - set(nuisance)
        if missing:
            raise ParameterError("nuisance", sorted(nuisance),
                                 f"missing {sorted(missing)} for {self.name}", source=self.name)

    def native(self, theta, nuisance: dict[str, np.ndarray], constants: dict[str, float],
               parameterisation: Parameterisation = "location") -> dict[str, np.ndarray]:
        self._validate(nuisance, parameterisation)
        theta = np.asarray(theta, dtype=float)
        nuisance = {k: np.asarray(v, dtype=float) for k, v in nuisance.items()}
        with np.errstate(all="ignore"):
            out = {k: np.asarray(v, dtype=float)
                   for k, v in self._to_native(NUMPY, theta, nuisance, constants, parameterisation).items()}
            shape = np.broadcast_shapes(theta.shape, *(v.shape for v in out.values()))
            invalid = self._invalid(theta, nuisance, constants, parameterisation, out)
            constraints = self._constraint_of
            for k, v in out.items():                      # on each value's own shape, then broadcast
                bad = ~constraints[k].member(v)
                invalid = bad if invalid is None else invalid | bad
            invalid = np.broadcast_to(invalid, shape)
            return {k: np.where(invalid, np.nan, v) for k, v in out.items()}

    def pymc_dist(self, name, theta, nuisance, constants, parameterisation="location", observed=None):
        """The PyMC counterpart (inside a ``pm.Model``) of the same mapping; numbers are made
        float64 tensors first, because PyTensor would store a Python float such as 20.0 as a
        float32 constant."""
        self._validate(nuisance, parameterisation)
        nuisance = {k: _as_f64(v) for k, v in nuisance.items()}
        constants = {k: np.float64(v) for k, v in (constants or {}).items()}
        native = self._to_native(PYTENSOR, _as_f64(theta), nuisance, constants, parameterisation)
        return self._pymc_distribution(name, native, constants, observed)

    def _pymc_distribution(self, name: str, native: dict, constants: dict, observed):
        """The PyMC distribution ``pymc_name`` with :meth:`_pymc_kwargs` (families whose PyMC
        counterpart is not a built-in distribution override this)."""
        import pymc as pm

        return getattr(pm, self.pymc_name)(name, **self._pymc_kwargs(native, constants), observed=observed)

    def _pymc_kwargs(self, native: dict, constants: dict) -> dict:
        """Arguments of the PyMC distribution from the native parameters (tensors): by default the
        renaming ``pymc_args`` (PyMC argument → native parameter)."""
        return {arg: native[src] for arg, src in self.pymc_args.items()}

    # ----- fast log-likelihood (the quadrature's hot loop) -----------------------------------
    def _prepare(self, y: np.ndarray, constants: dict[str, float]) -> dict | None:
        """Statistics of ``y`` for :meth:`_loglike_native`, or None to use the reference loglike."""
        return None

    def _loglike_native(self, d: dict, **native) -> np.ndarray:
        """Σ_i log pdf(y_i) for valid native parameters (arrays), from prepared data ``d``; −inf
        where the data leave the support. Invalid parameters arrive as NaN (see :meth:`native`)."""
        raise NotImplementedError

    def _inside_support(self, y: np.ndarray) -> bool:
        return bool(np.all(self.domain.interior(y)))

    def loglike_function(self, y: np.ndarray, constants: dict[str, float] | None = None,
                         parameterisation: Parameterisation = "location"):
        """Fast ``f(theta, nuisance)`` equal to :meth:`loglike`: sufficient statistics (O(1) per
        value of θ), sorted data with prefix sums (O(log n)) or compiled sums (O(n), without
        scipy's argument handling). Data on or outside the support's boundary use the reference."""
        y = np.asarray(y, dtype=float)
        constants = self.constants(y) if constants is None else constants
        d = self._prepare(y, constants) if y.size and self._inside_support(y) else None
        if d is None:
            return super().loglike_function(y, constants, parameterisation)

        def loglike(theta, nuisance: dict[str, np.ndarray] | None = None) -> np.ndarray:
            kw = self.native(theta, nuisance or {}, constants, parameterisation)
            with np.errstate(all="ignore"):
                lp = self._loglike_native(d, **kw)
            shape = next(iter(kw.values())).shape if kw else np.shape(theta)
            lp = np.broadcast_to(lp, shape)
            return np.where(np.isfinite(lp), lp, -np.inf)

        return loglike
