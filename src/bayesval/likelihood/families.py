"""The 24 likelihood families of thesis Appendix A.1, keyed by their scipy.stats names.

Each family fulfils :class:`bayesval.likelihood.base.Family`: a maximum-likelihood ``fit`` (for the
ranking of §4.3, Eq. 4.2), and the statistical model of the hypothesis tests (§4.4, §4.5) — which
parameter is the location parameter θ_l as the thesis defines it, which nuisance parameters are
constant (computed from the data) or unknown with a prior, and the PyMC counterpart.

Conventions shared by every family (units: those of the data y, a relative difference, §4.2):

* ``sd(y)`` is the population standard deviation ``np.std(y)`` (ddof = 0), as in Eq. 4.4 / Eq. 5.2.
* Scale-type nuisance parameters get ``HalfNormal(5·sd(y))`` priors: weakly informative, and scaled
  to the data so the prior is nearly flat where the likelihood lives, whatever the data's magnitude.
* Rate-type nuisance parameters (asymmetric Laplace ``b``) get ``HalfNormal(20/sd(y))``: see
  :class:`LaplaceAsymmetric`; the von Mises concentration κ gets ``HalfNormal(5/var(y))``.
* Dimensionless shape parameters get ``U(lower, lower + 10·max(estimate, 1))`` with a moment
  estimate of the shape (gamma, invgamma, weibull_min); skew-normal α ~ U(−20, 20), Student-t
  ν ~ U(1, 100), asymmetric-Laplace κ ~ U(0, 50) (thesis, Eq. 5.3).
* Each class's ``fixed_doc`` says which native parameters the maximum-likelihood fit holds fixed
  (e.g. beta and triang: loc = 0, scale = 1; the positive families: loc = 0).
* Families whose scipy ``loc`` is fixed at 0 (positive support: halfnorm, expon, gamma, invgamma,
  weibull_min, lognorm, chi2, wald, pareto, rice) have no location parameter; their θ_l is the mean
  E[y], as the thesis does for Pareto (§5.4.1, Eq. 5.6).
* Where a combination of θ and nuisance is invalid, :meth:`native` returns NaN there and
  :meth:`loglike` gives −inf.
"""

from __future__ import annotations

import math
import time
from abc import abstractmethod
from typing import ClassVar

import numba
import numpy as np
from scipy import optimize, special, stats

from bayesval.errors import BayesvalError, ParameterError
from bayesval.likelihood.base import Family, FitResult, Parameterisation, Prior

__all__ = ["FAMILIES", "FitFailure", "get_family"]


class FitFailure(BayesvalError, RuntimeError):
    """A maximum-likelihood fit did not converge or gave a non-finite likelihood."""


def _sd(y: np.ndarray) -> float:
    """Population standard deviation of the data (ddof = 0), the σ of Eq. 4.4 and Eq. 5.2."""
    return float(np.std(y))


def _nan_where(invalid, value):
    """``value`` with NaN wherever ``invalid`` holds (broadcast)."""
    value = np.asarray(value, dtype=float)
    return np.where(invalid, np.nan, value)


def _scale_prior(y: np.ndarray) -> Prior:
    """Weakly informative, data-scaled prior of a scale parameter: HalfNormal(5·sd(y))."""
    return Prior("halfnormal", scale=5.0 * max(_sd(y), 1e-12))


def _mills(u):
    """φ(u)/Φ(u), computed in logs (stable in both tails)."""
    return np.exp(-0.5 * u**2 - 0.5 * np.log(2 * np.pi) - special.log_ndtr(u))


def _minimise(nll, starts, jac: bool = False) -> np.ndarray:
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


def _skewness(y: np.ndarray) -> float:
    return float(stats.skew(y))


def _as_f64(x):
    """A PyTensor variable unchanged; a number or array as a float64 PyTensor constant."""
    import pytensor.tensor as pt
    from pytensor.graph.basic import Variable

    if isinstance(x, Variable):
        return x
    return pt.as_tensor_variable(np.asarray(x, dtype="float64"))


# ----- fast log-likelihoods: sufficient statistics and direct formulas ------------------------
_HALF_LOG_2PI = 0.5 * np.log(2.0 * np.pi)


def _valid(ok, value, otherwise=np.nan):
    """``value`` where the scipy argument check ``ok`` holds, else NaN (→ −inf in the caller)."""
    return np.where(ok, value, otherwise)


def _moments(y: np.ndarray) -> dict:
    """n, mean, Σ(y − ȳ)² (so Σ(y − μ)² = Σ(y − ȳ)² + n(ȳ − μ)² without cancellation) and y."""
    mean = float(np.mean(y))
    return {"n": y.size, "mean": mean, "m2": float(np.sum((y - mean) ** 2)), "y": y}


def _positive_stats(y: np.ndarray) -> dict:
    """Sufficient statistics of the loc = 0 positive families: n, Σ log y, Σ y, Σ 1/y."""
    return {"n": y.size, "log_y": float(np.sum(np.log(y))), "y": float(np.sum(y)),
            "inv_y": float(np.sum(1.0 / y))}


def _sorted_prefix(y: np.ndarray) -> dict:
    """Sorted data and prefix sums of y − ȳ, for sums over y < μ and y ≥ μ in O(log n)."""
    ys = np.sort(y)
    mean = float(np.mean(y))
    return {"n": ys.size, "ys": ys, "mean": mean, "prefix": np.concatenate(([0.0], np.cumsum(ys - mean)))}


# log Φ(u) by cubic Hermite interpolation of (log Φ, (log Φ)' = φ/Φ) on a grid of step 1/256 over
# [−40, 9] (absolute error < 1e-12, and branch-free so the sum vectorises); above 9 the table's
# last value log Φ(9) ≈ −1.1e-19 (error < 1.2e-19), below −40 the asymptotic series of the Mills
# ratio, term by term.
_LN_LO, _LN_PER_UNIT = -40.0, 256.0
_LN_N = int((9.0 - _LN_LO) * _LN_PER_UNIT)
_ln_grid = _LN_LO + np.arange(_LN_N + 1) / _LN_PER_UNIT
_LN_F = special.log_ndtr(_ln_grid)
_LN_DF = np.exp(-0.5 * _ln_grid**2 - _HALF_LOG_2PI - _LN_F) / _LN_PER_UNIT     # derivative × step


@numba.njit(cache=True, nogil=True)
def _log_ndtr_1(u, table_f, table_df):
    t = (u - _LN_LO) * _LN_PER_UNIT
    if t >= 0.0 and t < _LN_N:
        i = int(t)
        s = t - i
        r = 1.0 - s
        return (r * r * ((1.0 + 2.0 * s) * table_f[i] + s * table_df[i])
                + s * s * ((3.0 - 2.0 * s) * table_f[i + 1] - r * table_df[i + 1]))
    if u > 0.0:
        return -0.5 * math.erfc(u * 0.7071067811865476)
    inv2 = 1.0 / (u * u)
    series, term = 1.0, 1.0
    for k in range(1, 12):
        term *= -(2 * k - 1) * inv2
        series += term
    return -0.5 * u * u - math.log(-u) - 0.9189385332046728 + math.log(series)


@numba.njit(cache=True, nogil=True, fastmath={"reassoc", "nsz", "contract"})
def _sum_log_ndtr_table(y, m, c, table_f, table_df):
    """(Σ_i log Φ(c·(y_i − m)) from the table, #{u < −40 or NaN}): branch-free, so it vectorises.
    u ≥ 9 takes the table's last value log Φ(9) ≈ −1.1e-19 (absolute error < 1.2e-19)."""
    acc = 0.0
    outside = 0
    top = _LN_N - 1e-6
    for i in range(y.size):
        t = ((y[i] - m) * c - _LN_LO) * _LN_PER_UNIT
        outside += not t >= 0.0
        t = t if t > 0.0 else 0.0
        t = t if t < top else top
        k = int(t)
        s = t - k
        r = 1.0 - s
        acc += (r * r * ((1.0 + 2.0 * s) * table_f[k] + s * table_df[k])
                + s * s * ((3.0 - 2.0 * s) * table_f[k + 1] - r * table_df[k + 1]))
    return acc, outside


@numba.njit(cache=True, nogil=True)
def _sum_log_ndtr(y, loc, slope, table_f, table_df):
    """Σ_i log Φ(slope_j·(y_i − loc_j)) for each j (1-D float arrays)."""
    out = np.empty(loc.size)
    for j in range(loc.size):
        acc, outside = _sum_log_ndtr_table(y, loc[j], slope[j], table_f, table_df)
        if outside:                       # some u < −40 (or NaN): every term exactly, one by one
            acc = 0.0
            for i in range(y.size):
                acc += _log_ndtr_1((y[i] - loc[j]) * slope[j], table_f, table_df)
        out[j] = acc
    return out


@numba.njit(cache=True, nogil=True, fastmath={"reassoc", "nsz", "contract"})
def _block_product(y, start, stop, m, c):
    """Π_{start ≤ i < stop} (1 + (c·(y_i − m))²): branch-free, so it vectorises."""
    p = 1.0
    for i in range(start, stop):
        u = (y[i] - m) * c
        p *= 1.0 + u * u
    return p


@numba.njit(cache=True, nogil=True)
def _sum_log1p_square(y, loc, slope):
    """Σ_i log(1 + (slope_j·(y_i − loc_j))²) for each j (1-D float arrays): one log per block of
    16 products (error ~16 ulp per block), log1p term by term where a product would overflow."""
    out = np.empty(loc.size)
    n = y.size
    for j in range(loc.size):
        m, c = loc[j], slope[j]
        acc = 0.0
        for start in range(0, n, 16):
            stop = min(start + 16, n)
            p = _block_product(y, start, stop, m, c)
            if p < 1e300:
                acc += math.log(p)
            else:                          # overflow, inf or NaN: term by term
                for i in range(start, stop):
                    u = (y[i] - m) * c
                    acc += math.log1p(u * u)
        out[j] = acc
    return out


def sum_log_ndtr(y: np.ndarray, loc, slope) -> np.ndarray:
    """Σ_i log Φ(slope·(y_i − loc)), broadcast over ``loc`` and ``slope`` (skew-normal, Appendix A.2.4)."""
    loc, slope = np.broadcast_arrays(np.asarray(loc, dtype=float), np.asarray(slope, dtype=float))
    out = _sum_log_ndtr(y, np.ascontiguousarray(loc).ravel(), np.ascontiguousarray(slope).ravel(),
                        _LN_F, _LN_DF)
    return out.reshape(loc.shape)


def sum_log1p_square(y: np.ndarray, loc, slope) -> np.ndarray:
    """Σ_i log(1 + (slope·(y_i − loc))²), broadcast over ``loc`` and ``slope`` (Student t, Cauchy)."""
    loc, slope = np.broadcast_arrays(np.asarray(loc, dtype=float), np.asarray(slope, dtype=float))
    out = _sum_log1p_square(y, np.ascontiguousarray(loc).ravel(), np.ascontiguousarray(slope).ravel())
    return out.reshape(loc.shape)


def _split_sums(d: dict, mu):
    """(Σ_{y<μ} (y − μ), Σ_{y≥μ} (y − μ), #{y < μ}) from :func:`_sorted_prefix` data, O(log n)."""
    n, prefix = d["n"], d["prefix"]
    k = np.searchsorted(d["ys"], np.where(np.isnan(mu), 0.0, mu), side="left")
    m = mu - d["mean"]
    below = prefix[k] - k * m
    above = (prefix[n] - prefix[k]) - (n - k) * m
    return below, above, k


class _ScipyFamily(Family):
    """Shared machinery: support check, timing and log-likelihood of the fit."""

    #: number of parameters estimated by :meth:`_mle` (for AIC/BIC).
    n_free: ClassVar[int]
    #: support of the *model as fitted* (with its fixed loc/scale): (lower, upper, lower_open, upper_open).
    data_support: ClassVar[tuple[float, float, bool, bool]] = (-np.inf, np.inf, True, True)
    #: what the fit fixes, e.g. "loc = 0, scale = 1".
    fixed_doc: ClassVar[str] = "nothing fixed"

    def _check_support(self, y: np.ndarray) -> None:
        lo, hi, lo_open, hi_open = self.data_support
        below = (y <= lo) if lo_open and np.isfinite(lo) else (y < lo)
        above = (y >= hi) if hi_open and np.isfinite(hi) else (y > hi)
        bad = below | above
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            lb = "(" if lo_open else "["
            ub = ")" if hi_open else "]"
            raise ParameterError(f"y[{i}]", float(y[i]),
                                 f"outside the support {lb}{lo:g}, {hi:g}{ub} of {self.name} "
                                 f"({int(bad.sum())} of {y.size} values)", source=self.name)

    @abstractmethod
    def _mle(self, y: np.ndarray) -> dict[str, float]:
        """Native scipy parameters maximising the likelihood of ``y`` (support already checked)."""

    def fit(self, y: np.ndarray) -> FitResult:
        """Maximum-likelihood fit (§4.3); raises ParameterError (support) or FitFailure."""
        t0 = time.perf_counter()
        y = np.asarray(y, dtype=float)
        self._check_support(y)
        try:
            with np.errstate(all="ignore"):
                params = {k: float(v) for k, v in self._mle(y).items()}
        except (ValueError, RuntimeError, FloatingPointError, ZeroDivisionError) as exc:
            if isinstance(exc, BayesvalError):
                raise
            raise FitFailure(f"{self.name}: fit failed: {exc}") from exc
        with np.errstate(all="ignore"):
            loglik = float(np.sum(self.scipy_dist.logpdf(y, **params)))
        if not all(np.isfinite(list(params.values()))) or not np.isfinite(loglik):
            raise FitFailure(f"{self.name}: fit gave non-finite parameters or log-likelihood "
                             f"(params={params}, loglik={loglik})")
        return FitResult(self.name, params, loglik, self.n_free, time.perf_counter() - t0)

    @abstractmethod
    def _native_np(self, theta, nuisance, constants, parameterisation):
        """Map θ and nuisance (float arrays, validated) to native scipy parameters (NumPy)."""

    def native(self, theta, nuisance: dict[str, np.ndarray], constants: dict[str, float],
               parameterisation: Parameterisation = "location") -> dict[str, np.ndarray]:
        if parameterisation not in ("location", "mean"):
            raise ParameterError("parameterisation", parameterisation, "must be 'location' or 'mean'",
                                 source=self.name)
        missing = set(self.nuisance_names) - set(nuisance)
        if missing:
            raise ParameterError("nuisance", sorted(nuisance),
                                 f"missing {sorted(missing)} for {self.name}", source=self.name)
        theta = np.asarray(theta, dtype=float)
        nuisance = {k: np.asarray(v, dtype=float) for k, v in nuisance.items()}
        with np.errstate(all="ignore"):
            return self._native_np(theta, nuisance, constants, parameterisation)

    # ----- fast log-likelihood (the quadrature's hot loop) -----------------------------------
    def _prepare(self, y: np.ndarray, constants: dict[str, float]) -> dict | None:
        """Statistics of ``y`` for :meth:`_loglike_native`, or None to use the reference loglike."""
        return None

    def _loglike_native(self, d: dict, **native) -> np.ndarray:
        """Σ_i log pdf(y_i) for native scipy parameters (arrays), from prepared data ``d``; NaN
        where scipy's argument check fails, −inf where the data leave the support."""
        raise NotImplementedError

    def _inside_support(self, y: np.ndarray) -> bool:
        lo, hi, _, _ = self.data_support
        return bool(np.all(np.isfinite(y)) and np.all(y > lo) and np.all(y < hi))

    def loglike_function(self, y: np.ndarray, constants: dict[str, float] | None = None,
                         parameterisation: Parameterisation = "location"):
        """Fast ``f(theta, nuisance)`` equal to :meth:`loglike`: sufficient statistics (O(1) per
        value of θ), sorted data with prefix sums (O(log n)) or direct NumPy formulas (O(n), without
        scipy's argument handling). Data on or outside the support's boundary use the reference."""
        y = np.asarray(y, dtype=float)
        constants = self.constants(y) if constants is None else constants
        d = self._prepare(y, constants) if y.size and self._inside_support(y) else None
        if d is None:
            return super().loglike_function(y, constants, parameterisation)

        def loglike(theta, nuisance: dict[str, np.ndarray] | None = None) -> np.ndarray:
            nuisance = nuisance or {}
            theta = np.asarray(theta, dtype=float)
            shape = np.broadcast_shapes(theta.shape, *(np.shape(v) for v in nuisance.values()))
            kw = {k: np.broadcast_to(np.asarray(v, dtype=float), shape)
                  for k, v in self.native(theta, nuisance, constants, parameterisation).items()}
            with np.errstate(all="ignore"):
                lp = np.broadcast_to(self._loglike_native(d, **kw), shape)
            return np.where(np.isfinite(lp), lp, -np.inf)

        return loglike

    #: names of the unknown nuisance parameters (keys of :meth:`nuisance_priors`).
    nuisance_names: ClassVar[tuple[str, ...]] = ()

    def pymc_dist(self, name, theta, nuisance, constants, parameterisation="location", observed=None):
        """The PyMC counterpart (inside a ``pm.Model``); numbers are made float64 tensors first,
        because PyTensor would store a Python float such as 20.0 as a float32 constant."""
        if parameterisation not in ("location", "mean"):
            raise ParameterError("parameterisation", parameterisation, "must be 'location' or 'mean'",
                                 source=self.name)
        missing = set(self.nuisance_names) - set(nuisance)
        if missing:
            raise ParameterError("nuisance", sorted(nuisance),
                                 f"missing {sorted(missing)} for {self.name}", source=self.name)
        nuisance = {k: _as_f64(v) for k, v in nuisance.items()}
        constants = {k: float(v) for k, v in (constants or {}).items()}
        return self._pymc(name, _as_f64(theta), nuisance, constants, parameterisation, observed)

    @abstractmethod
    def _pymc(self, name, theta, nuisance, constants, parameterisation, observed):
        """The PyMC distribution for float64 tensors θ and nuisance."""


# =============================================================================================
# The thesis's families (§5.3.1, §5.4.1, §5.5.1, Appendix A.2)
# =============================================================================================
class Norm(_ScipyFamily):
    """Normal N(μ, σ); θ_l = μ with σ = sd(y) held constant (Eq. 4.4)."""

    name = "norm"
    scipy_dist = stats.norm
    location = "mu"
    location_doc = "θ_l = μ (the mean); σ = sd(y) constant (Eq. 4.4)"
    n_free = 2
    fixed_doc = "nothing fixed (analytic MLE: mean, sd)"

    def _mle(self, y):
        return {"loc": np.mean(y), "scale": np.std(y)}

    def constants(self, y):
        return {"sigma": _sd(y)}

    def nuisance_priors(self, y):
        return {}

    def _native_np(self, theta, nuisance, constants, parameterisation):
        sigma = float(constants["sigma"])
        return {"loc": theta, "scale": _nan_where(sigma <= 0, np.full_like(theta, sigma))}

    def _prepare(self, y, constants):
        return _moments(y)

    def _loglike_native(self, d, loc, scale):
        n = d["n"]
        ss = (d["m2"] + n * (d["mean"] - loc) ** 2) / scale**2
        return _valid(scale > 0, -0.5 * ss - n * (np.log(scale) + _HALF_LOG_2PI))

    def _pymc(self, name, theta, nuisance, constants, parameterisation, observed):
        import pymc as pm

        return pm.Normal(name, mu=theta, sigma=np.float64(constants["sigma"]), observed=observed)


class Beta(_ScipyFamily):
    """Beta on [0, 1] in the mean/sd form; θ_l = μ, σ = sd(y) constant (Eq. 5.2, Appendix A.2.2).

    α = μκ, β = (1 − μ)κ, κ = μ(1 − μ)/σ² − 1; invalid (NaN) where σ² ≥ μ(1 − μ).
    """

    name = "beta"
    scipy_dist = stats.beta
    location = "mu"
    location_doc = "θ_l = μ (the mean); σ = sd(y) constant; α = μκ, β = (1−μ)κ (Eq. 5.2)"
    n_free = 2
    data_support = (0.0, 1.0, True, True)
    fixed_doc = "loc = 0, scale = 1"

    def _mle(self, y):
        a, b, _, _ = stats.beta.fit(y, floc=0.0, fscale=1.0)
        return {"a": a, "b": b, "loc": 0.0, "scale": 1.0}

    def constants(self, y):
        return {"sigma": _sd(y)}

    def nuisance_priors(self, y):
        return {}

    def _native_np(self, theta, nuisance, constants, parameterisation):
        sigma = float(constants["sigma"])
        kappa = theta * (1.0 - theta) / sigma**2 - 1.0
        invalid = (theta <= 0) | (theta >= 1) | (kappa <= 0)
        return {"a": _nan_where(invalid, theta * kappa), "b": _nan_where(invalid, (1.0 - theta) * kappa)}

    def _prepare(self, y, constants):
        return {"n": y.size, "log_y": float(np.sum(np.log(y))), "log_1my": float(np.sum(np.log1p(-y)))}

    def _loglike_native(self, d, a, b):
        ll = (a - 1.0) * d["log_y"] + (b - 1.0) * d["log_1my"] - d["n"] * special.betaln(a, b)
        return _valid((a > 0) & (b > 0), ll)

    def _pymc(self, name, theta, nuisance, constants, parameterisation, observed):
        import pymc as pm

        return pm.Beta(name, mu=theta, sigma=np.float64(constants["sigma"]), observed=observed)


class LaplaceAsymmetric(_ScipyFamily):
    """Asymmetric Laplace AL(μ, b, κ) (Eq. 5.3, Appendix A.2.1); θ_l = μ, b and κ unknown.

    The thesis/PyMC density is f = b/(κ + 1/κ)·exp(−(y − μ)·b·s·κ^s), s = sgn(y − μ): ``b`` is a
    *rate* (1/units of y). scipy's ``laplace_asymmetric(kappa, loc, scale)`` is the same density with
    ``loc = μ``, ``scale = 1/b`` and the same κ. E[y] = μ − (κ − 1/κ)/b.

    Priors: the thesis's b ~ U(0, 5) is a poor prior for a rate: relative differences with a spread
    of ~0.01 have b ≈ √2/sd ≈ 140, so the posterior piles up against the bound 5. Here
    b ~ HalfNormal(20/sd(y)): since b·sd(y) = √(1 + κ⁴)/κ ≥ √2, the likely rates lie well inside the
    prior's bulk whatever the magnitude of y, and the prior is nearly flat there. κ is
    dimensionless; the thesis's κ ~ U(0, 50) is kept.
    """

    name = "laplace_asymmetric"
    scipy_dist = stats.laplace_asymmetric
    location = "mu"
    location_doc = "θ_l = μ; rate b ~ HalfNormal(20/sd(y)), κ ~ U(0, 50) unknown (Eq. 5.3)"
    n_free = 3
    fixed_doc = "nothing fixed (exact MLE: profile over μ at the order statistics)"
    nuisance_names = ("b", "kappa")

    def _mle(self, y):
        # For fixed μ with A = mean((y−μ)+), B = mean((μ−y)+): κ = (B/A)^¼, scale = Aκ + B/κ and the
        # profile log-likelihood is −2n·log(√A + √B) − n, concave between order statistics, so the
        # MLE of μ is the order statistic minimising √A + √B.
        ys = np.sort(y)
        n = ys.size
        csum = np.cumsum(ys)
        k = np.arange(n)
        A = (csum[-1] - csum - (n - k - 1) * ys) / n
        B = ((k + 1) * ys - csum) / n
        ok = (A > 0) & (B > 0)
        if not ok.any():
            raise FitFailure(f"{self.name}: data are constant")
        score = np.where(ok, np.sqrt(np.maximum(A, 0)) + np.sqrt(np.maximum(B, 0)), np.inf)
        j = int(np.argmin(score))
        kappa = (B[j] / A[j]) ** 0.25
        return {"kappa": kappa, "loc": ys[j], "scale": A[j] * kappa + B[j] / kappa}

    def constants(self, y):
        return {}

    def nuisance_priors(self, y):
        return {"b": Prior("halfnormal", scale=20.0 / max(_sd(y), 1e-12)),
                "kappa": Prior("uniform", lower=0.0, upper=50.0)}

    def _native_np(self, theta, nuisance, constants, parameterisation):
        b, kappa = nuisance["b"], nuisance["kappa"]
        invalid = (b <= 0) | (kappa <= 0)
        mu = theta if parameterisation == "location" else theta + (kappa - 1.0 / kappa) / b
        return {"kappa": _nan_where(invalid, kappa), "loc": _nan_where(invalid, mu),
                "scale": _nan_where(invalid, 1.0 / b)}

    def _prepare(self, y, constants):
        return _sorted_prefix(y)

    def _loglike_native(self, d, kappa, loc, scale):
        below, above, _ = _split_sums(d, loc)          # Σ (y − μ) over y < μ (≤ 0) and y ≥ μ (≥ 0)
        ll = (below / kappa - kappa * above) / scale - d["n"] * (np.log(kappa + 1.0 / kappa) + np.log(scale))
        return _valid((kappa > 0) & (scale > 0), ll)

    def _pymc(self, name, theta, nuisance, constants, parameterisation, observed):
        import pymc as pm

        b, kappa = nuisance["b"], nuisance["kappa"]
        mu = theta if parameterisation == "location" else theta + (kappa - 1.0 / kappa) / b
        return pm.AsymmetricLaplace(name, b=b, kappa=kappa, mu=mu, observed=observed)


class SkewNorm(_ScipyFamily):
    """Skew normal SN(μ, σ, α) (Appendix A.2.4); θ_l = μ, σ and α unknown (§5.4.1).

    E[y] = μ + σ·δ·√(2/π), δ = α/√(1 + α²) (Appendix A.2.4 prints √(1/π); √(2/π) is the correct
    factor, as in PyMC and scipy).
    """

    name = "skewnorm"
    scipy_dist = stats.skewnorm
    location = "mu"
    location_doc = "θ_l = μ (scipy loc); σ ~ HalfNormal(5·sd(y)), α ~ U(−20, 20) unknown (§5.4.1)"
    n_free = 3
    nuisance_names = ("sigma", "alpha")

    def _mle(self, y):
        # log f = log 2 − log σ + log φ(z) + log Φ(αz), z = (y − μ)/σ; start: method of moments
        # (skewness → δ = α/√(1+α²); the normal, α = 0, is a saddle point and no use as a start)
        def nll(x):
            a, loc, s = x[0], x[1], np.exp(x[2])
            z = (y - loc) / s
            ll = np.sum(special.log_ndtr(a * z) - 0.5 * z**2) - y.size * (np.log(s) + 0.5 * np.log(np.pi / 2))
            if not np.isfinite(ll):
                return 1e300, np.zeros(3)
            h = _mills(a * z)
            grad = [np.sum(h * z), np.sum(z - a * h) / s, np.sum(z**2 - a * h * z) - y.size]
            return -ll, -np.asarray(grad)

        g = min(abs(_skewness(y)), 0.99) ** (2 / 3)
        delta = np.sign(_skewness(y)) * np.sqrt(np.pi / 2 * g / (g + ((4 - np.pi) / 2) ** (2 / 3)))
        delta = float(np.clip(delta, -0.995, 0.995))
        s0 = np.std(y) / np.sqrt(1 - 2 * delta**2 / np.pi)
        starts = [(delta / np.sqrt(1 - delta**2), np.mean(y) - s0 * delta * np.sqrt(2 / np.pi), np.log(s0))]
        a, loc, log_s = _minimise(nll, starts, jac=True)
        return {"a": a, "loc": loc, "scale": np.exp(log_s)}

    def constants(self, y):
        return {}

    def nuisance_priors(self, y):
        return {"sigma": _scale_prior(y), "alpha": Prior("uniform", lower=-20.0, upper=20.0)}

    @staticmethod
    def _shift(sigma, alpha, sqrt):
        return sigma * alpha / sqrt(1.0 + alpha**2) * np.sqrt(2.0 / np.pi)

    def _native_np(self, theta, nuisance, constants, parameterisation):
        sigma, alpha = nuisance["sigma"], nuisance["alpha"]
        mu = theta if parameterisation == "location" else theta - self._shift(sigma, alpha, np.sqrt)
        invalid = sigma <= 0
        return {"a": _nan_where(invalid, alpha), "loc": _nan_where(invalid, mu),
                "scale": _nan_where(invalid, sigma)}

    def _prepare(self, y, constants):
        return _moments(y)

    def _loglike_native(self, d, a, loc, scale):
        n = d["n"]
        ss = (d["m2"] + n * (d["mean"] - loc) ** 2) / scale**2
        ll = (sum_log_ndtr(d["y"], loc, a / scale) - 0.5 * ss                   # Σ log Φ(α(y − μ)/σ)
              + n * (np.log(2.0) - _HALF_LOG_2PI - np.log(scale)))
        return _valid(scale > 0, ll)

    def _pymc(self, name, theta, nuisance, constants, parameterisation, observed):
        import pymc as pm
        import pytensor.tensor as pt

        sigma, alpha = nuisance["sigma"], nuisance["alpha"]
        mu = theta if parameterisation == "location" else theta - self._shift(sigma, alpha, pt.sqrt)
        return pm.SkewNormal(name, mu=mu, sigma=sigma, alpha=alpha, observed=observed)


class Pareto(_ScipyFamily):
    """Pareto(α, m) with scipy ``pareto(b=α, loc=0, scale=m)`` (Appendix A.2.3); θ_l = the mean μ.

    α = μ/(μ − m) (Eq. 5.6), m unknown with m ~ U(0, min(y)) (the likelihood is zero for m > min y);
    invalid where μ ≤ m. The location is the mean, so both parameterisations coincide.
    """

    name = "pareto"
    scipy_dist = stats.pareto
    location = "mu"
    location_doc = "θ_l = μ = E[y]; α = μ/(μ − m) (Eq. 5.6), m ~ U(0, min y) unknown"
    n_free = 2
    data_support = (0.0, np.inf, True, True)
    fixed_doc = "loc = 0 (analytic MLE: m = min y, α = n/Σ log(y/m))"
    nuisance_names = ("m",)

    def _mle(self, y):
        m = float(np.min(y))
        s = float(np.sum(np.log(y / m)))
        if s <= 0:
            raise FitFailure(f"{self.name}: data are constant")
        return {"b": y.size / s, "loc": 0.0, "scale": m}

    def constants(self, y):
        return {}

    def nuisance_priors(self, y):
        return {"m": Prior("uniform", lower=0.0, upper=float(np.min(y)))}

    def _native_np(self, theta, nuisance, constants, parameterisation):
        m = nuisance["m"]
        invalid = (m <= 0) | (theta <= m)
        return {"b": _nan_where(invalid, theta / (theta - m)), "scale": _nan_where(invalid, m)}

    def _prepare(self, y, constants):
        y_min = float(np.min(y))
        return {"n": y.size, "y_min": y_min, "y_max": float(np.max(y)),
                "log_rel": float(np.sum(np.log(y / y_min)))}

    def _loglike_native(self, d, b, scale):
        n = d["n"]
        log_rel = d["log_rel"] + n * np.log(d["y_min"] / scale)     # Σ log(y/m)
        ll = n * np.log(b) - (b + 1.0) * log_rel - n * np.log(scale)
        # scipy takes the log of the pdf b·x^(−b−1), smallest at max y: −inf where that underflows
        underflow = b * (d["y_max"] / scale) ** (-b - 1.0) == 0
        support = (d["y_min"] / scale >= 1.0) & ~underflow
        return _valid((b > 0) & (scale > 0), np.where(support, ll, -np.inf))

    def _pymc(self, name, theta, nuisance, constants, parameterisation, observed):
        import pymc as pm

        m = nuisance["m"]
        return pm.Pareto(name, alpha=theta / (theta - m), m=m, observed=observed)


class Triang(_ScipyFamily):
    """Triangular on [0, 1] with mode c (Appendix A.2.6): scipy ``triang(c, loc=0, scale=1)``.

    θ_l = c, lower = 0 and upper = 1 constant (§5.4.1). E[y] = (0 + 1 + c)/3, so the mean
    parameterisation is c = 3θ − 1 (valid for θ ∈ [1/3, 2/3]).
    """

    name = "triang"
    scipy_dist = stats.triang
    location = "c"
    location_doc = "θ_l = c (the mode); lower = 0, upper = 1 constant (§5.4.1)"
    n_free = 1
    data_support = (0.0, 1.0, False, False)
    fixed_doc = "loc = 0, scale = 1 (exact MLE of c at an order statistic)"

    def _mle(self, y):
        # The MLE of the mode lies at an order statistic (Oliver 1972); evaluate all of them in O(n).
        ys = np.sort(y)
        n = ys.size
        with np.errstate(divide="ignore"):
            log_y = np.log(ys)
            log_1my = np.log1p(-ys)
        k = np.arange(n)
        left = np.concatenate(([0.0], np.cumsum(log_y)))[k]            # Σ_{i<k} log y_i
        right = np.cumsum(log_1my[::-1])[::-1]                         # Σ_{i≥k} log(1 − y_i)
        with np.errstate(divide="ignore", invalid="ignore"):
            ll = left - k * np.log(ys) + right - (n - k) * np.log1p(-ys)
        ll = np.where(np.isnan(ll), -np.inf, ll)
        return {"c": ys[int(np.argmax(ll))], "loc": 0.0, "scale": 1.0}

    def constants(self, y):
        return {"lower": 0.0, "upper": 1.0}

    def nuisance_priors(self, y):
        return {}

    def _native_np(self, theta, nuisance, constants, parameterisation):
        c = theta if parameterisation == "location" else 3.0 * theta - 1.0
        lower, upper = float(constants["lower"]), float(constants["upper"])
        c01 = (c - lower) / (upper - lower)
        invalid = (c01 < 0) | (c01 > 1)
        return {"c": _nan_where(invalid, c01), "loc": np.full_like(c01, lower),
                "scale": np.full_like(c01, upper - lower)}

    def _prepare(self, y, constants):
        lower, upper = float(constants["lower"]), float(constants["upper"])
        x = np.sort((y - lower) / (upper - lower))
        if not (x[0] > 0 and x[-1] < 1):
            return None
        return {"n": x.size, "x": x, "lower": lower, "width": upper - lower,
                "log_x": np.concatenate(([0.0], np.cumsum(np.log(x)))),                 # Σ_{i<k} log x_i
                "log_1mx": np.concatenate((np.cumsum(np.log1p(-x)[::-1])[::-1], [0.0]))}  # Σ_{i≥k}

    def _loglike_native(self, d, c, loc, scale):
        # pdf 2x/c below the mode, 2(1 − x)/(1 − c) from it on; k = #{x < c} by bisection, O(log n)
        n = d["n"]
        k = np.searchsorted(d["x"], np.where(np.isnan(c), 0.0, c), side="left")
        left = np.where(k > 0, d["log_x"][k] - k * np.log(c), 0.0)
        right = np.where(k < n, d["log_1mx"][k] - (n - k) * np.log1p(-c), 0.0)
        ok = (c >= 0) & (c <= 1) & (loc == d["lower"]) & (scale == d["width"])
        return _valid(ok, n * (np.log(2.0) - np.log(scale)) + left + right)

    def _pymc(self, name, theta, nuisance, constants, parameterisation, observed):
        import pymc as pm

        c = theta if parameterisation == "location" else 3.0 * theta - 1.0
        lower, upper = np.float64(constants["lower"]), np.float64(constants["upper"])
        return pm.Triangular(name, lower=lower, c=c, upper=upper, observed=observed)


class StudentT(_ScipyFamily):
    """Student's t(μ, σ, ν) (Appendix A.2.5); θ_l = μ, σ and ν unknown (§5.4.1).

    ν ~ U(1, 100): the lower bound keeps E[y] = μ defined (so both parameterisations coincide);
    beyond ν ≈ 100 the family is indistinguishable from the normal.
    """

    name = "t"
    scipy_dist = stats.t
    location = "mu"
    location_doc = "θ_l = μ (= E[y]); σ ~ HalfNormal(5·sd(y)), ν ~ U(1, 100) unknown (§5.4.1)"
    n_free = 3
    nuisance_names = ("sigma", "nu")

    def _mle(self, y):
        n = y.size

        def nll(x):  # x = (log ν, μ, log σ); value and analytic gradient
            nu, loc, s = np.exp(x[0]), x[1], np.exp(x[2])
            z = (y - loc) / s
            q = z * z / nu
            l1q = np.log1p(q)
            ll = (special.gammaln((nu + 1) / 2) - special.gammaln(nu / 2) - 0.5 * np.log(np.pi * nu)
                  - np.log(s)) * n - (nu + 1) / 2 * np.sum(l1q)
            if not np.isfinite(ll):
                return 1e300, np.zeros(3)
            r = 1.0 / (1.0 + q)
            d_nu = (n * (0.5 * special.digamma((nu + 1) / 2) - 0.5 * special.digamma(nu / 2) - 0.5 / nu)
                    - 0.5 * np.sum(l1q) + (nu + 1) / (2 * nu) * np.sum(q * r))
            d_loc = (nu + 1) / (nu * s) * np.sum(z * r)
            d_logs = -n + (nu + 1) * np.sum(q * r)
            return -ll, -np.array([d_nu * nu, d_loc, d_logs])

        med = float(np.median(y))
        iqr = float(np.subtract(*np.percentile(y, [75, 25])))
        log_s0 = np.log(max(iqr / 1.35, 1e-12))
        # heavy- and light-tailed starts
        x = _minimise(nll, [(np.log(3.0), med, log_s0), (np.log(30.0), med, log_s0)], jac=True)
        return {"df": float(np.exp(x[0])), "loc": float(x[1]), "scale": float(np.exp(x[2]))}

    def constants(self, y):
        return {}

    def nuisance_priors(self, y):
        return {"sigma": _scale_prior(y), "nu": Prior("uniform", lower=1.0, upper=100.0)}

    def _native_np(self, theta, nuisance, constants, parameterisation):
        sigma, nu = nuisance["sigma"], nuisance["nu"]
        invalid = (sigma <= 0) | (nu <= 0) | ((parameterisation == "mean") & (nu <= 1))
        return {"df": _nan_where(invalid, nu), "loc": _nan_where(invalid, theta),
                "scale": _nan_where(invalid, sigma)}

    def _prepare(self, y, constants):
        return {"n": y.size, "y": y}

    def _loglike_native(self, d, df, loc, scale):
        n = d["n"]
        ll = (n * (np.log(special.poch(0.5 * df, 0.5)) - 0.5 * np.log(df * np.pi) - np.log(scale))
              - 0.5 * (df + 1.0) * sum_log1p_square(d["y"], loc, 1.0 / (scale * np.sqrt(df))))
        return _valid((df > 0) & (scale > 0), ll)

    def _pymc(self, name, theta, nuisance, constants, parameterisation, observed):
        import pymc as pm

        return pm.StudentT(name, nu=nuisance["nu"], mu=theta, sigma=nuisance["sigma"], observed=observed)


# ----- location–scale families with an unknown scale -----------------------------------------
class _LocScale(_ScipyFamily):
    """Location–scale family: θ_l = scipy ``loc``; the scale is unknown, HalfNormal(5·sd(y)).

    ``mean_offset`` is E[y] − loc in units of the scale (0 for symmetric families).
    """

    n_free = 2
    scale_name: ClassVar[str] = "sigma"
    mean_offset: ClassVar[float] = 0.0

    @property
    def nuisance_names(self):  # type: ignore[override]
        return (self.scale_name,)

    def constants(self, y):
        return {}

    def nuisance_priors(self, y):
        return {self.scale_name: _scale_prior(y)}

    def _mle(self, y):
        loc, scale = self.scipy_dist.fit(y)
        return {"loc": loc, "scale": scale}

    def _loc(self, theta, scale, parameterisation):
        return theta if parameterisation == "location" else theta - self.mean_offset * scale

    def _native_np(self, theta, nuisance, constants, parameterisation):
        scale = nuisance[self.scale_name]
        invalid = scale <= 0
        return {"loc": _nan_where(invalid, self._loc(theta, scale, parameterisation)),
                "scale": _nan_where(invalid, scale)}


class Laplace(_LocScale):
    """Laplace(μ, b), b a scale; θ_l = μ (= E[y]); pm.Laplace(mu, b)."""

    name = "laplace"
    scipy_dist = stats.laplace
    location = "mu"
    location_doc = "θ_l = μ (= E[y]); scale b ~ HalfNormal(5·sd(y)) unknown"
    scale_name = "b"
    fixed_doc = "nothing fixed (analytic MLE: median, mean absolute deviation)"

    def _mle(self, y):
        med = float(np.median(y))
        return {"loc": med, "scale": float(np.mean(np.abs(y - med)))}

    def _prepare(self, y, constants):
        return _sorted_prefix(y)

    def _loglike_native(self, d, loc, scale):
        below, above, _ = _split_sums(d, loc)
        return _valid(scale > 0, (below - above) / scale - d["n"] * np.log(2.0 * scale))

    def _pymc(self, name, theta, nuisance, constants, parameterisation, observed):
        import pymc as pm

        return pm.Laplace(name, mu=theta, b=nuisance["b"], observed=observed)


class Logistic(_LocScale):
    """Logistic(μ, s); θ_l = μ (= E[y]); pm.Logistic(mu, s)."""

    name = "logistic"
    scipy_dist = stats.logistic
    location = "mu"
    location_doc = "θ_l = μ (= E[y]); scale s ~ HalfNormal(5·sd(y)) unknown"
    scale_name = "s"

    def _prepare(self, y, constants):
        return {"n": y.size, "y": y}

    def _loglike_native(self, d, loc, scale):
        x = -np.abs(d["y"] - loc[..., None]) / scale[..., None]
        ll = np.sum(x - 2.0 * np.log1p(np.exp(x)), axis=-1) - d["n"] * np.log(scale)
        return _valid(scale > 0, ll)

    def _pymc(self, name, theta, nuisance, constants, parameterisation, observed):
        import pymc as pm

        return pm.Logistic(name, mu=theta, s=nuisance["s"], observed=observed)


class GumbelR(_LocScale):
    """Gumbel (right-skewed) G(μ, β); θ_l = μ (the mode); E[y] = μ + γβ (γ Euler's constant)."""

    name = "gumbel_r"
    scipy_dist = stats.gumbel_r
    location = "mu"
    location_doc = "θ_l = μ (scipy loc, the mode); scale β ~ HalfNormal(5·sd(y)) unknown; E[y] = μ + γβ"
    scale_name = "beta"
    mean_offset = float(np.euler_gamma)

    def _prepare(self, y, constants):
        return _moments(y)

    def _loglike_native(self, d, loc, scale):
        n = d["n"]
        e = np.sum(np.exp((loc[..., None] - d["y"]) / scale[..., None]), axis=-1)   # Σ exp(−x)
        return _valid(scale > 0, -n * (d["mean"] - loc) / scale - e - n * np.log(scale))

    def _pymc(self, name, theta, nuisance, constants, parameterisation, observed):
        import pymc as pm

        beta = nuisance["beta"]
        return pm.Gumbel(name, mu=self._loc(theta, beta, parameterisation), beta=beta, observed=observed)


class Cauchy(_LocScale):
    """Cauchy(α, β); θ_l = α (the median). The mean does not exist: ``"mean"`` is refused."""

    name = "cauchy"
    scipy_dist = stats.cauchy
    location = "alpha"
    location_doc = "θ_l = α (scipy loc, the median); scale β ~ HalfNormal(5·sd(y)); no mean exists"
    scale_name = "beta"

    def _no_mean(self, parameterisation):
        if parameterisation == "mean":
            raise ParameterError("parameterisation", "mean", "the Cauchy distribution has no mean",
                                 source=self.name)

    def _native_np(self, theta, nuisance, constants, parameterisation):
        self._no_mean(parameterisation)
        return super()._native_np(theta, nuisance, constants, parameterisation)

    def _prepare(self, y, constants):
        return {"n": y.size, "y": y}

    def _loglike_native(self, d, loc, scale):
        ll = -sum_log1p_square(d["y"], loc, 1.0 / scale) - d["n"] * (np.log(np.pi) + np.log(scale))
        return _valid(scale > 0, ll)

    def _pymc(self, name, theta, nuisance, constants, parameterisation, observed):
        import pymc as pm

        self._no_mean(parameterisation)
        return pm.Cauchy(name, alpha=theta, beta=nuisance["beta"], observed=observed)


class _UniformWidth:
    """:class:`~bayesval.likelihood.base.CollapsedNuisance` of the uniform family (see
    :meth:`Uniform.collapsed_nuisance`)."""

    def __init__(self, y: np.ndarray, upper: float) -> None:
        self.n, self.lo, self.hi, self.upper = y.size, float(np.min(y)), float(np.max(y)), float(upper)

    def _w0(self, theta):
        return 2.0 * np.maximum(theta - self.lo, self.hi - theta)

    def log_marginal(self, theta):
        theta = np.asarray(theta, dtype=float)
        w0, n, W = self._w0(theta), self.n, self.upper
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = (n - 1) * (np.log(w0) - np.log(W))            # log (w0/W)^(n−1) ≤ 0
            out = -np.log(W) - np.log(n - 1) + (1 - n) * np.log(w0) + np.log(-np.expm1(ratio))
        return np.where((w0 > 0) & (w0 < W), out, -np.inf)

    def sample(self, theta, rng):
        theta = np.asarray(theta, dtype=float)
        w0, n = self._w0(theta), self.n
        r = np.exp((n - 1) * (np.log(w0) - np.log(self.upper)))   # (w0/W)^(n−1)
        u = rng.random(theta.shape)
        # inverse CDF of w^(−n) on [w0, W]: w = w0 · (1 − u (1 − r))^(−1/(n−1))
        return {"width": w0 * np.exp(-np.log1p(-u * (1.0 - r)) / (n - 1))}


class Uniform(_ScipyFamily):
    """Uniform on [θ − w/2, θ + w/2]; θ_l = the centre (= E[y]; scipy's loc is the lower bound, not a
    location), width w ~ U(0, 4·range(y)) unknown."""

    name = "uniform"
    scipy_dist = stats.uniform
    location = "centre"
    location_doc = "θ_l = centre (= E[y]); width w ~ U(0, 4·(max y − min y)) unknown"
    n_free = 2
    fixed_doc = "nothing fixed (analytic MLE: min, max)"
    nuisance_names = ("width",)

    def _mle(self, y):
        lo, hi = float(np.min(y)), float(np.max(y))
        if hi <= lo:
            raise FitFailure(f"{self.name}: data are constant")
        return {"loc": lo, "scale": hi - lo}

    def constants(self, y):
        return {}

    def nuisance_priors(self, y):
        return {"width": Prior("uniform", lower=0.0, upper=4.0 * float(np.ptp(y)))}

    def _native_np(self, theta, nuisance, constants, parameterisation):
        w = nuisance["width"]
        invalid = w <= 0
        return {"loc": _nan_where(invalid, theta - w / 2), "scale": _nan_where(invalid, w)}

    def _prepare(self, y, constants):
        return {"n": y.size, "y_min": float(np.min(y)), "y_max": float(np.max(y))}

    def collapsed_nuisance(self, y, constants=None, parameterisation="location"):
        """The width w ~ U(0, W) integrated out exactly: the data need w ≥ w₀(θ) = 2·max(θ − min y,
        max y − θ), so m(θ) = ∫_{w₀}^{W} w^(−n)/W dw = (w₀^(1−n) − W^(1−n)) / ((n − 1) W), and
        w | θ, y has the density ∝ w^(−n) on [w₀, W] (drawn by inverse CDF)."""
        return _UniformWidth(np.asarray(y, dtype=float), self.nuisance_priors(y)["width"].upper)

    def _loglike_native(self, d, loc, scale):
        inside = ((d["y_min"] - loc) / scale >= 0) & ((d["y_max"] - loc) / scale <= 1)
        return _valid(scale > 0, np.where(inside, -d["n"] * np.log(scale), -np.inf))

    def _pymc(self, name, theta, nuisance, constants, parameterisation, observed):
        import pymc as pm

        w = nuisance["width"]
        return pm.Uniform(name, lower=theta - w / 2, upper=theta + w / 2, observed=observed)


class ExponNorm(_ScipyFamily):
    """Exponentially modified normal: N(μ, σ²) + Exp(mean ν); scipy ``exponnorm(K = ν/σ, loc = μ,
    scale = σ)``, PyMC ``ExGaussian(mu, sigma, nu)``. θ_l = μ; E[y] = μ + ν."""

    name = "exponnorm"
    scipy_dist = stats.exponnorm
    location = "mu"
    location_doc = "θ_l = μ (the normal component's mean); σ, ν ~ HalfNormal(5·sd(y)); E[y] = μ + ν"
    n_free = 3
    nuisance_names = ("sigma", "nu")

    def _mle(self, y):
        # log f = −log(Kσ) + 1/(2K²) − z/K + log Φ(z − 1/K), z = (y − μ)/σ (scipy's density);
        # start from the moments: skewness γ = 2ν³/(σ² + ν²)^{3/2}
        def nll(x):
            K, loc, s = np.exp(x[0]), x[1], np.exp(x[2])
            z = (y - loc) / s
            ll = np.sum(special.log_ndtr(z - 1 / K) - z / K) + y.size * (1 / (2 * K**2) - np.log(K * s))
            if not np.isfinite(ll):
                return 1e300, np.zeros(3)
            h = _mills(z - 1 / K)
            d_K = np.sum(h + z) / K**2 - y.size * (1 / K**3 + 1 / K)
            grad = [K * d_K, np.sum(1 / K - h) / s, np.sum(z / K - h * z) - y.size]
            return -ll, -np.asarray(grad)

        sd, r = np.std(y), float(np.clip((max(_skewness(y), 1e-3) / 2) ** (1 / 3), 0.05, 0.95))
        tau, sig = sd * r, sd * np.sqrt(1 - r**2)
        log_K, loc, log_s = _minimise(nll, [(np.log(tau / sig), np.mean(y) - tau, np.log(sig))], jac=True)
        return {"K": np.exp(log_K), "loc": loc, "scale": np.exp(log_s)}

    def constants(self, y):
        return {}

    def nuisance_priors(self, y):
        return {"sigma": _scale_prior(y), "nu": _scale_prior(y)}

    def _native_np(self, theta, nuisance, constants, parameterisation):
        sigma, nu = nuisance["sigma"], nuisance["nu"]
        invalid = (sigma <= 0) | (nu <= 0)
        mu = theta if parameterisation == "location" else theta - nu
        return {"K": _nan_where(invalid, nu / sigma), "loc": _nan_where(invalid, mu),
                "scale": _nan_where(invalid, sigma)}

    def _prepare(self, y, constants):
        return _moments(y)

    def _loglike_native(self, d, K, loc, scale):
        n, inv_k = d["n"], 1.0 / K
        sum_x = n * (d["mean"] - loc) / scale
        log_cdf = sum_log_ndtr(d["y"], loc + scale * inv_k, 1.0 / scale)          # Σ log Φ(x − 1/K)
        ll = (n * inv_k * 0.5 * inv_k - inv_k * sum_x + log_cdf
              - n * (np.log(K) + np.log(scale)))
        return _valid((K > 0) & (scale > 0), ll)

    def _pymc(self, name, theta, nuisance, constants, parameterisation, observed):
        import pymc as pm

        sigma, nu = nuisance["sigma"], nuisance["nu"]
        mu = theta if parameterisation == "location" else theta - nu
        return pm.ExGaussian(name, mu=mu, sigma=sigma, nu=nu, observed=observed)


class VonMises(_ScipyFamily):
    """Von Mises on [−π, π] (scale = 1, as PyMC's ``VonMises(mu, kappa)``); θ_l = μ (the mean
    direction, = E[y] while μ ∈ [0, 1]); κ ~ HalfNormal(5/var(y)) (κ ≈ 1/var for concentrated data)."""

    name = "vonmises"
    scipy_dist = stats.vonmises
    location = "mu"
    location_doc = "θ_l = μ (scipy loc); scale = 1 fixed; κ ~ HalfNormal(5/var(y)) unknown"
    n_free = 2
    data_support = (-np.pi, np.pi, False, False)
    fixed_doc = "scale = 1"
    nuisance_names = ("kappa",)

    def _mle(self, y):
        kappa, loc, _ = stats.vonmises.fit(y, fscale=1.0)
        return {"kappa": kappa, "loc": loc, "scale": 1.0}

    def constants(self, y):
        return {}

    def nuisance_priors(self, y):
        return {"kappa": Prior("halfnormal", scale=5.0 / max(float(np.var(y)), 1e-12))}

    def _native_np(self, theta, nuisance, constants, parameterisation):
        kappa = nuisance["kappa"]
        invalid = kappa <= 0
        return {"kappa": _nan_where(invalid, kappa), "loc": _nan_where(invalid, theta)}

    def _prepare(self, y, constants):
        m = float(np.mean(y))
        dy = y - m
        return {"n": y.size, "mean": m, "cosm1": float(np.sum(special.cosm1(dy))),
                "sin": float(np.sum(np.sin(dy)))}

    def _loglike_native(self, d, kappa, loc):
        # Σ cosm1(y − μ) from Σ cosm1(y − ȳ) and Σ sin(y − ȳ), without cancellation:
        # cos(a − δ) − 1 = cm(a)(1 + cm(δ)) + cm(δ) + sin a · sin δ
        n, delta = d["n"], loc - d["mean"]
        cm = special.cosm1(delta)
        s = d["cosm1"] * (1.0 + cm) + n * cm + d["sin"] * np.sin(delta)
        ll = kappa * s - n * (np.log(2 * np.pi) + np.log(special.i0e(kappa)))     # periodic: no support
        return _valid(kappa > 0, ll)

    def _pymc(self, name, theta, nuisance, constants, parameterisation, observed):
        import pymc as pm

        return pm.VonMises(name, mu=theta, kappa=nuisance["kappa"], observed=observed)


# ----- positive families with loc = 0: θ_l = E[y] ---------------------------------------------
class HalfNorm(_ScipyFamily):
    """Half-normal with loc = 0; θ_l = E[y] = σ√(2/π), so σ = θ√(π/2); no nuisance."""

    name = "halfnorm"
    scipy_dist = stats.halfnorm
    location = "mean"
    location_doc = "θ_l = E[y] (loc = 0 fixed); σ = θ·√(π/2)"
    n_free = 1
    data_support = (0.0, np.inf, False, True)
    fixed_doc = "loc = 0 (analytic MLE σ = √mean(y²))"

    def _mle(self, y):
        return {"loc": 0.0, "scale": float(np.sqrt(np.mean(y**2)))}

    def constants(self, y):
        return {}

    def nuisance_priors(self, y):
        return {}

    def _native_np(self, theta, nuisance, constants, parameterisation):
        return {"scale": _nan_where(theta <= 0, theta * np.sqrt(np.pi / 2))}

    def _prepare(self, y, constants):
        return {"n": y.size, "y2": float(np.sum(y * y))}

    def _loglike_native(self, d, scale):
        n = d["n"]
        return _valid(scale > 0, n * (0.5 * np.log(2.0 / np.pi) - np.log(scale)) - 0.5 * d["y2"] / scale**2)

    def _pymc(self, name, theta, nuisance, constants, parameterisation, observed):
        import pymc as pm

        return pm.HalfNormal(name, sigma=theta * np.sqrt(np.pi / 2), observed=observed)


class Expon(_ScipyFamily):
    """Exponential with loc = 0; θ_l = E[y] = scale; no nuisance."""

    name = "expon"
    scipy_dist = stats.expon
    location = "mean"
    location_doc = "θ_l = E[y] = scale (loc = 0 fixed)"
    n_free = 1
    data_support = (0.0, np.inf, False, True)
    fixed_doc = "loc = 0 (analytic MLE scale = mean y)"

    def _mle(self, y):
        return {"loc": 0.0, "scale": float(np.mean(y))}

    def constants(self, y):
        return {}

    def nuisance_priors(self, y):
        return {}

    def _native_np(self, theta, nuisance, constants, parameterisation):
        return {"scale": _nan_where(theta <= 0, theta)}

    def _prepare(self, y, constants):
        return {"n": y.size, "y": float(np.sum(y))}

    def _loglike_native(self, d, scale):
        return _valid(scale > 0, -d["y"] / scale - d["n"] * np.log(scale))

    def _pymc(self, name, theta, nuisance, constants, parameterisation, observed):
        import pymc as pm

        return pm.Exponential(name, scale=theta, observed=observed)


def _shape_prior(estimate: float, lower: float = 0.0) -> Prior:
    """Weakly informative prior of a dimensionless shape: U(lower, lower + 10·max(estimate, 1))."""
    return Prior("uniform", lower=lower, upper=lower + 10.0 * max(float(estimate), 1.0))


class Gamma(_ScipyFamily):
    """Gamma(a, scale) with loc = 0; θ_l = E[y] = a·scale; shape a unknown; PyMC Gamma(α = a,
    β = a/θ)."""

    name = "gamma"
    scipy_dist = stats.gamma
    location = "mean"
    location_doc = "θ_l = E[y] (loc = 0 fixed); shape a ~ U(0, 10·max(mean²/var, 1)) unknown"
    n_free = 2
    data_support = (0.0, np.inf, True, True)
    fixed_doc = "loc = 0"
    nuisance_names = ("a",)

    def _mle(self, y):
        a, _, scale = stats.gamma.fit(y, floc=0.0)
        return {"a": a, "loc": 0.0, "scale": scale}

    def constants(self, y):
        return {}

    def nuisance_priors(self, y):
        return {"a": _shape_prior(np.mean(y) ** 2 / np.var(y))}

    def _native_np(self, theta, nuisance, constants, parameterisation):
        a = nuisance["a"]
        invalid = (a <= 0) | (theta <= 0)
        return {"a": _nan_where(invalid, a), "scale": _nan_where(invalid, theta / a)}

    def _prepare(self, y, constants):
        return _positive_stats(y)

    def _loglike_native(self, d, a, scale):
        n, log_s = d["n"], np.log(scale)
        ll = (a - 1.0) * (d["log_y"] - n * log_s) - d["y"] / scale - n * (special.gammaln(a) + log_s)
        return _valid((a > 0) & (scale > 0), ll)

    def _pymc(self, name, theta, nuisance, constants, parameterisation, observed):
        import pymc as pm

        a = nuisance["a"]
        return pm.Gamma(name, alpha=a, beta=a / theta, observed=observed)


class InvGamma(_ScipyFamily):
    """Inverse gamma(a, scale) with loc = 0; θ_l = E[y] = scale/(a − 1), so a > 1; shape a unknown;
    PyMC InverseGamma(α = a, β = θ(a − 1))."""

    name = "invgamma"
    scipy_dist = stats.invgamma
    location = "mean"
    location_doc = "θ_l = E[y] (loc = 0 fixed); shape a ~ U(1, 1 + 10·max(mean²/var + 2, 1)) unknown"
    n_free = 2
    data_support = (0.0, np.inf, True, True)
    fixed_doc = "loc = 0 (profile MLE: scale = a·n/Σ(1/y), 1-D in a)"
    nuisance_names = ("a",)

    def _mle(self, y):
        n, s_inv, s_log = y.size, float(np.sum(1.0 / y)), float(np.sum(np.log(y)))

        def nll(log_a):
            a = np.exp(log_a)
            s = a * n / s_inv
            return -(n * a * np.log(s) - n * special.gammaln(a) - (a + 1) * s_log - s * s_inv)

        res = optimize.minimize_scalar(nll, bounds=(-12.0, 12.0), method="bounded",
                                       options={"xatol": 1e-10})
        a = float(np.exp(res.x))
        return {"a": a, "loc": 0.0, "scale": a * n / s_inv}

    def constants(self, y):
        return {}

    def nuisance_priors(self, y):
        return {"a": _shape_prior(np.mean(y) ** 2 / np.var(y) + 2.0, lower=1.0)}

    def _native_np(self, theta, nuisance, constants, parameterisation):
        a = nuisance["a"]
        invalid = (a <= 1) | (theta <= 0)
        return {"a": _nan_where(invalid, a), "scale": _nan_where(invalid, theta * (a - 1.0))}

    def _prepare(self, y, constants):
        return _positive_stats(y)

    def _loglike_native(self, d, a, scale):
        n, log_s = d["n"], np.log(scale)
        ll = -(a + 1.0) * (d["log_y"] - n * log_s) - scale * d["inv_y"] - n * (special.gammaln(a) + log_s)
        return _valid((a > 0) & (scale > 0), ll)

    def _pymc(self, name, theta, nuisance, constants, parameterisation, observed):
        import pymc as pm

        a = nuisance["a"]
        return pm.InverseGamma(name, alpha=a, beta=theta * (a - 1.0), observed=observed)


class WeibullMin(_ScipyFamily):
    """Weibull(c, scale) with loc = 0; θ_l = E[y] = scale·Γ(1 + 1/c); shape c unknown; PyMC
    Weibull(α = c, β = scale)."""

    name = "weibull_min"
    scipy_dist = stats.weibull_min
    location = "mean"
    location_doc = "θ_l = E[y] (loc = 0 fixed); shape c ~ U(0, 10·max(mean/sd, 1)) unknown"
    n_free = 2
    data_support = (0.0, np.inf, True, True)
    fixed_doc = "loc = 0 (profile MLE: root of the shape equation)"
    nuisance_names = ("c",)

    def _mle(self, y):
        z = y / np.max(y)
        log_z = np.log(z)

        def score(c):  # d/dc of the profile log-likelihood / n; decreasing in c
            w = z**c
            return 1.0 / c + np.mean(log_z) - np.sum(w * log_z) / np.sum(w)

        c = optimize.brentq(score, 1e-3, 1e3, xtol=1e-12)
        scale = float(np.max(y) * np.mean(z**c) ** (1.0 / c))
        return {"c": c, "loc": 0.0, "scale": scale}

    def constants(self, y):
        return {}

    def nuisance_priors(self, y):
        return {"c": _shape_prior(np.mean(y) / np.std(y))}

    def _native_np(self, theta, nuisance, constants, parameterisation):
        c = nuisance["c"]
        invalid = (c <= 0) | (theta <= 0)
        return {"c": _nan_where(invalid, c), "scale": _nan_where(invalid, theta / special.gamma(1 + 1 / c))}

    def _prepare(self, y, constants):
        return {**_positive_stats(y), "ln": np.log(y)}

    def _loglike_native(self, d, c, scale):
        n, log_s = d["n"], np.log(scale)
        pow_sum = np.sum(np.exp(c[..., None] * (d["ln"] - log_s[..., None])), axis=-1)   # Σ (y/λ)^c
        ll = n * np.log(c) + (c - 1.0) * (d["log_y"] - n * log_s) - pow_sum - n * log_s
        return _valid((c > 0) & (scale > 0), ll)

    def _pymc(self, name, theta, nuisance, constants, parameterisation, observed):
        import pymc as pm
        import pytensor.tensor as pt

        c = nuisance["c"]
        return pm.Weibull(name, alpha=c, beta=theta / pt.gamma(1 + 1 / c), observed=observed)


class LogNorm(_ScipyFamily):
    """Log-normal with loc = 0: log y ~ N(log scale, s²); θ_l = E[y] = scale·exp(s²/2); s unknown;
    PyMC LogNormal(mu = log θ − s²/2, sigma = s)."""

    name = "lognorm"
    scipy_dist = stats.lognorm
    location = "mean"
    location_doc = "θ_l = E[y] (loc = 0 fixed); log-sd s ~ HalfNormal(5·sd(log y)) unknown"
    n_free = 2
    data_support = (0.0, np.inf, True, True)
    fixed_doc = "loc = 0 (analytic MLE from log y)"
    nuisance_names = ("s",)

    def _mle(self, y):
        ly = np.log(y)
        return {"s": float(np.std(ly)), "loc": 0.0, "scale": float(np.exp(np.mean(ly)))}

    def constants(self, y):
        return {}

    def nuisance_priors(self, y):
        return {"s": Prior("halfnormal", scale=5.0 * max(float(np.std(np.log(y))), 1e-6))}

    def _native_np(self, theta, nuisance, constants, parameterisation):
        s = nuisance["s"]
        invalid = (s <= 0) | (theta <= 0)
        return {"s": _nan_where(invalid, s), "scale": _nan_where(invalid, theta * np.exp(-s**2 / 2))}

    def _prepare(self, y, constants):
        ln = np.log(y)
        mean = float(np.mean(ln))
        return {"n": y.size, "log_y": float(np.sum(ln)), "mean": mean, "m2": float(np.sum((ln - mean) ** 2))}

    def _loglike_native(self, d, s, scale):
        n = d["n"]
        ss = d["m2"] + n * (d["mean"] - np.log(scale)) ** 2                        # Σ log²(y/scale)
        ll = -0.5 * ss / s**2 - n * (np.log(s) + _HALF_LOG_2PI) - d["log_y"]
        return _valid((s > 0) & (scale > 0), ll)

    def _pymc(self, name, theta, nuisance, constants, parameterisation, observed):
        import pymc as pm
        import pytensor.tensor as pt

        s = nuisance["s"]
        return pm.LogNormal(name, mu=pt.log(theta) - s**2 / 2, sigma=s, observed=observed)


class Chi2(_ScipyFamily):
    """χ²(ν) with loc = 0 and scale = 1 (PyMC's ChiSquared has no scale); θ_l = E[y] = ν."""

    name = "chi2"
    scipy_dist = stats.chi2
    location = "nu"
    location_doc = "θ_l = E[y] = ν (loc = 0, scale = 1 fixed)"
    n_free = 1
    data_support = (0.0, np.inf, True, True)
    fixed_doc = "loc = 0, scale = 1 (MLE: ψ(ν/2) = mean(log y) − log 2)"

    def _mle(self, y):
        target = float(np.mean(np.log(y)) - np.log(2.0))
        half = optimize.brentq(lambda x: special.digamma(x) - target, 1e-12, 1e12, xtol=1e-14)
        return {"df": 2.0 * half, "loc": 0.0, "scale": 1.0}

    def constants(self, y):
        return {}

    def nuisance_priors(self, y):
        return {}

    def _native_np(self, theta, nuisance, constants, parameterisation):
        return {"df": _nan_where(theta <= 0, theta)}

    def _prepare(self, y, constants):
        return _positive_stats(y)

    def _loglike_native(self, d, df):
        n = d["n"]
        ll = ((df / 2.0 - 1.0) * d["log_y"] - d["y"] / 2.0
              - n * (special.gammaln(df / 2.0) + np.log(2.0) * df / 2.0))
        return _valid(df > 0, ll)

    def _pymc(self, name, theta, nuisance, constants, parameterisation, observed):
        import pymc as pm

        return pm.ChiSquared(name, nu=theta, observed=observed)


class Wald(_ScipyFamily):
    """Wald with loc = 0: scipy ``wald(scale = s)`` is the inverse Gaussian with mean s and shape
    λ = s; θ_l = E[y] = s; PyMC Wald(mu = θ, lam = θ)."""

    name = "wald"
    scipy_dist = stats.wald
    location = "mean"
    location_doc = "θ_l = E[y] = scale (loc = 0 fixed; shape λ = scale)"
    n_free = 1
    data_support = (0.0, np.inf, True, True)
    fixed_doc = "loc = 0 (analytic MLE: s = (n + √(n² + 4·Σy·Σ1/y)) / (2·Σ1/y))"

    def _mle(self, y):
        n, sy, sinv = y.size, float(np.sum(y)), float(np.sum(1.0 / y))
        return {"loc": 0.0, "scale": (n + np.sqrt(n * n + 4.0 * sy * sinv)) / (2.0 * sinv)}

    def constants(self, y):
        return {}

    def nuisance_priors(self, y):
        return {}

    def _native_np(self, theta, nuisance, constants, parameterisation):
        return {"scale": _nan_where(theta <= 0, theta)}

    def _prepare(self, y, constants):
        return _positive_stats(y)

    def _loglike_native(self, d, scale):
        # log f(x) = −½log 2π − 1.5 log x − (x − 1)²/(2x), x = y/s; Σ (x − 1)²/x = Σy/s − 2n + s·Σ1/y
        n, log_s = d["n"], np.log(scale)
        quad = d["y"] / scale - 2.0 * n + scale * d["inv_y"]
        ll = -n * _HALF_LOG_2PI - 1.5 * (d["log_y"] - n * log_s) - 0.5 * quad - n * log_s
        return _valid(scale > 0, ll)

    def _pymc(self, name, theta, nuisance, constants, parameterisation, observed):
        import pymc as pm

        return pm.Wald(name, mu=theta, lam=theta, observed=observed)


# ----- families whose mean needs a numerical inversion ----------------------------------------
def _invert_increasing_np(fun, target, lo, hi, iters: int = 80):
    """Vectorised bisection: x with fun(x) = target for fun increasing on [lo, hi] (NaN outside)."""
    target = np.asarray(target, dtype=float)
    lo = np.broadcast_to(np.asarray(lo, dtype=float), target.shape).copy()
    hi = np.broadcast_to(np.asarray(hi, dtype=float), target.shape).copy()
    ok = (fun(lo) <= target) & (fun(hi) >= target)
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        up = fun(mid) < target
        lo = np.where(up, mid, lo)
        hi = np.where(up, hi, mid)
    return np.where(ok, 0.5 * (lo + hi), np.nan)


_SOLVE_OPS: dict = {}


def _numpy_solve_op(key: str, solve):
    """A PyTensor Op computing ``solve(target, sigma)`` in NumPy, without gradient (cached per key)."""
    if key in _SOLVE_OPS:
        return _SOLVE_OPS[key]
    import pytensor.tensor as pt
    from pytensor.graph.basic import Apply
    from pytensor.graph.op import Op

    class NumpySolve(Op):
        __props__ = ("key",)

        def __init__(self, key):
            self.key = key

        def make_node(self, target, sigma):
            target, sigma = pt.as_tensor_variable(target), pt.as_tensor_variable(sigma)
            out = pt.TensorType("float64", shape=(None,) * max(target.ndim, sigma.ndim))()
            return Apply(self, [target, sigma], [out])

        def perform(self, node, inputs, outputs):
            outputs[0][0] = np.asarray(solve(*inputs), dtype="float64")

        def grad(self, inputs, output_grads):
            return [pt.zeros_like(i) for i in inputs]

    _SOLVE_OPS[key] = NumpySolve(key)
    return _SOLVE_OPS[key]


def _invert_increasing_pt(key: str, fun, solve_np, target, sigma):
    """PyTensor inversion of an increasing ``fun(x)`` = target: NumPy bisection (``solve_np``, no
    gradient) followed by one Newton step, whose gradient is the implicit-function derivative
    ∂x/∂target = 1/fun'(x) (and likewise for σ), so NUTS sees the exact gradient."""
    import pytensor.tensor as pt
    from pytensor.gradient import zero_grad

    x0 = zero_grad(_numpy_solve_op(key, solve_np)(target, sigma))
    fx = fun(x0)
    dfx = pt.grad(pt.sum(fx), x0)
    return x0 - (fx - target) / dfx


class TruncNorm(_ScipyFamily):
    """Normal N(μ, σ²) truncated to [0, 1], the range of d (§4.2); scipy ``truncnorm(a = −μ/σ,
    b = (1 − μ)/σ, loc = μ, scale = σ)``, PyMC TruncatedNormal(mu, sigma, lower=0, upper=1).

    θ_l = μ (the parent normal's location); σ unknown. The mean parameterisation inverts
    E[y](μ, σ) = μ + σ(φ(α) − φ(β))/(Φ(β) − Φ(α)) numerically (it increases in μ).
    """

    name = "truncnorm"
    scipy_dist = stats.truncnorm
    location = "mu"
    location_doc = "θ_l = μ (parent normal); bounds 0 and 1 fixed; σ ~ HalfNormal(5·sd(y)) unknown"
    n_free = 2
    data_support = (0.0, 1.0, False, False)
    fixed_doc = "lower = 0, upper = 1"
    nuisance_names = ("sigma",)
    lower: ClassVar[float] = 0.0
    upper: ClassVar[float] = 1.0
    #: the mean parameterisation searches μ in [lower − reach·σ, upper + reach·σ]; a mean outside
    #: the range this reaches (within ~σ²/(reach·σ) of a bound) is treated as invalid.
    reach: ClassVar[float] = 8.0

    def _params(self, mu, sigma):
        return {"a": (self.lower - mu) / sigma, "b": (self.upper - mu) / sigma, "loc": mu, "scale": sigma}

    def _mle(self, y):
        sum_y, sum_y2 = float(np.sum(y)), float(np.sum(y**2))

        def nll(x):  # −Σ log φ(z)/σ + n·log(Φ(β) − Φ(α)), from sufficient statistics
            mu, s = x[0], np.exp(x[1])
            a, b = (self.lower - mu) / s, (self.upper - mu) / s
            mass = special.ndtr(-a) - special.ndtr(-b) if a > 0 else special.ndtr(b) - special.ndtr(a)
            ss = (sum_y2 - 2 * mu * sum_y + y.size * mu**2) / s**2
            v = 0.5 * ss + y.size * (np.log(s) + 0.5 * np.log(2 * np.pi) + np.log(mass))
            return v if np.isfinite(v) else 1e300

        mu, log_s = _minimise(nll, [(np.mean(y), np.log(np.std(y)))])
        return self._params(mu, np.exp(log_s))

    def constants(self, y):
        return {}

    def nuisance_priors(self, y):
        return {"sigma": _scale_prior(y)}

    def _mean_np(self, mu, sigma):
        return stats.truncnorm.mean(**self._params(mu, sigma))

    def _native_np(self, theta, nuisance, constants, parameterisation):
        sigma = nuisance["sigma"]
        theta, sigma = np.broadcast_arrays(theta, sigma)
        if parameterisation == "location":
            mu = theta
        else:
            mu = _invert_increasing_np(lambda m: self._mean_np(m, sigma), theta,
                                       self.lower - self.reach * sigma, self.upper + self.reach * sigma)
        invalid = sigma <= 0
        return {k: _nan_where(invalid, v) for k, v in self._params(mu, sigma).items()}

    def _prepare(self, y, constants):
        return _moments(y)

    def _loglike_native(self, d, a, b, loc, scale):
        # log f(y_i) = log f(ȳ) − (x_i² − x̄²)/2 with x = (y − μ)/σ, and Σ(x_i² − x̄²) = Σ(y − ȳ)²/σ²
        lp_mean = self.scipy_dist.logpdf(d["mean"], a, b, loc=loc, scale=scale)
        return d["n"] * lp_mean - 0.5 * d["m2"] / scale**2

    def _pymc(self, name, theta, nuisance, constants, parameterisation, observed):
        import pymc as pm
        import pytensor.tensor as pt

        sigma = nuisance["sigma"]
        if parameterisation == "location":
            mu = theta
        else:
            def mean(m):
                a, b = (self.lower - m) / sigma, (self.upper - m) / sigma
                pdf = lambda z: pt.exp(-0.5 * z**2) / np.sqrt(2 * np.pi)  # noqa: E731
                sf = lambda z: 0.5 * pt.erfc(z / np.sqrt(2))  # noqa: E731
                mass = pt.switch(pt.gt(a, 0), sf(a) - sf(b), sf(-b) - sf(-a))  # no cancellation
                return m + sigma * (pdf(a) - pdf(b)) / mass

            mu = _invert_increasing_pt(
                self.name, mean,
                lambda t, s: self._native_np(t, {"sigma": s}, {}, "mean")["loc"], theta, sigma)
        return pm.TruncatedNormal(name, mu=mu, sigma=sigma, lower=self.lower, upper=self.upper,
                                  observed=observed)


class Rice(_ScipyFamily):
    """Rice(ν, σ) with loc = 0; scipy ``rice(b = ν/σ, scale = σ)``, PyMC Rice(nu, sigma).

    θ_l = ν, the distance of the underlying 2-D normal's centre (Rice → N(ν, σ²) for ν ≫ σ); σ
    unknown. E[y] = σ√(π/2)·L½(−ν²/(2σ²)) increases in ν; the mean parameterisation inverts it
    numerically (valid for θ ≥ σ√(π/2), the mean at ν = 0).
    """

    name = "rice"
    scipy_dist = stats.rice
    location = "nu"
    location_doc = "θ_l = ν (loc = 0 fixed); σ ~ HalfNormal(5·sd(y)) unknown"
    n_free = 2
    data_support = (0.0, np.inf, False, True)
    fixed_doc = "loc = 0"
    nuisance_names = ("sigma",)

    def _mle(self, y):
        log_y, y2 = np.log(y), y**2
        n = y.size

        def nll(x):  # log f = log(y/σ²) − (y² + ν²)/(2σ²) + log I0(yν/σ²), ν = bσ; value and gradient
            b, s = x[0], np.exp(x[1])                   # the density is even in ν
            z = y * abs(b) / s
            i0 = special.i0e(z)
            ll = np.sum(log_y - 2 * np.log(s) - (y2 / s**2 + b**2) / 2 + np.log(i0) + z)
            if not np.isfinite(ll):
                return 1e300, np.zeros(2)
            ratio = special.i1e(z) / i0                 # d log I0(z) / dz
            d_b = -n * b + np.sign(b) * np.sum(ratio * y) / s
            d_logs = -2 * n + np.sum(y2) / s**2 - np.sum(ratio * z)
            return -ll, -np.array([d_b, d_logs])

        # start from the moments: E[y²] = ν² + 2σ², E[y] ≈ ν for ν ≫ σ
        m2, m1 = float(np.mean(y**2)), float(np.mean(y))
        nu0 = max((max(2 * m1**2 - m2, 0.0)) ** 0.5, 1e-3 * m1)
        sig0 = max(((m2 - nu0**2) / 2.0) ** 0.5, 1e-3 * m1)
        x = _minimise(nll, [(nu0 / sig0, np.log(sig0))], jac=True)
        return {"b": float(abs(x[0])), "loc": 0.0, "scale": float(np.exp(x[1]))}

    def constants(self, y):
        return {}

    def nuisance_priors(self, y):
        return {"sigma": _scale_prior(y)}

    @staticmethod
    def _mean_np(nu, sigma):
        q = nu**2 / (2 * sigma**2)
        return sigma * np.sqrt(np.pi / 2) * ((1 + q) * special.i0e(q / 2) + q * special.i1e(q / 2))

    def _native_np(self, theta, nuisance, constants, parameterisation):
        sigma = nuisance["sigma"]
        theta, sigma = np.broadcast_arrays(theta, sigma)
        if parameterisation == "location":
            nu = theta
        else:
            nu = _invert_increasing_np(lambda v: self._mean_np(v, sigma), theta, 0.0 * theta,
                                       np.abs(theta) + 10 * sigma)
        invalid = (sigma <= 0) | (nu < 0)
        return {"b": _nan_where(invalid, nu / sigma), "scale": _nan_where(invalid, sigma)}

    def _prepare(self, y, constants):
        return {"n": y.size, "y": y}

    def _loglike_native(self, d, b, scale):
        x = d["y"] / scale[..., None]
        bb = b[..., None]
        # scipy's log of the pdf (not a log-density): −inf where the pdf underflows, as the reference
        lp = np.log(x * np.exp(-0.5 * (x - bb) ** 2) * special.i0e(x * bb))
        return _valid((b >= 0) & (scale > 0), np.sum(lp, axis=-1) - d["n"] * np.log(scale))

    def _pymc(self, name, theta, nuisance, constants, parameterisation, observed):
        import pymc as pm
        import pytensor.tensor as pt

        sigma = nuisance["sigma"]
        if parameterisation == "location":
            nu = theta
        else:
            def mean(v):
                q = v**2 / (2 * sigma**2)
                return sigma * np.sqrt(np.pi / 2) * ((1 + q) * pt.ive(0, q / 2) + q * pt.ive(1, q / 2))

            def solve(t, s):
                kw = self._native_np(t, {"sigma": s}, {}, "mean")
                return kw["b"] * kw["scale"]

            nu = _invert_increasing_pt(self.name, mean, solve, theta, sigma)
        return pm.Rice(name, nu=nu, sigma=sigma, observed=observed)


# =============================================================================================
# Registry
# =============================================================================================
#: Appendix A.1 order.
FAMILIES: dict[str, Family] = {f.name: f for f in (
    Uniform(), Norm(), TruncNorm(), HalfNorm(), SkewNorm(), Beta(), Expon(), Laplace(),
    LaplaceAsymmetric(), StudentT(), Cauchy(), Gamma(), InvGamma(), WeibullMin(), LogNorm(), Chi2(),
    Wald(), Pareto(), ExponNorm(), VonMises(), Triang(), GumbelR(), Rice(), Logistic())}


def get_family(name: str) -> Family:
    """The family registered under the scipy.stats ``name``; unknown name → ParameterError."""
    try:
        return FAMILIES[name]
    except KeyError:
        raise ParameterError("family", name, f"unknown; known families: {', '.join(FAMILIES)}",
                             source="bayesval.likelihood.families") from None
