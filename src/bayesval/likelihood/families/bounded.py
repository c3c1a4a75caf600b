"""Families on a bounded range: beta, truncated normal and triangular on [0, 1], the range of the
relative differences d (§4.2), and the von Mises on [−π, π] (thesis §5.3.1, §5.4.1, Appendix A.2)."""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
from scipy import special, stats

from bayesval.likelihood import constraints as C
from bayesval.likelihood import kernels
from bayesval.likelihood.declarations import Param, halfnormal_nuisance, scale_nuisance, sd
from bayesval.likelihood.families.scipy_family import ScipyFamily, minimise

__all__ = ["Beta", "TruncNorm", "Triang", "VonMises"]

_TRUNC_LOWER, _TRUNC_UPPER, _TRUNC_REACH = 0.0, 1.0, 8.0
_SQRT_HALF = float(np.sqrt(0.5))


def _data_points(y):
    return np.unique(np.asarray(y, dtype=float))


class Beta(ScipyFamily):
    """Beta on [0, 1] in the mean/sd form; θ_l = μ, σ = sd(y) constant (Eq. 5.2, Appendix A.2.2).

    α = μκ, β = (1 − μ)κ, κ = μ(1 − μ)/σ² − 1; invalid (NaN) where σ² ≥ μ(1 − μ). The same model
    under both prior schemes (the thesis's, exactly).
    """

    name = "beta"
    scipy_dist = stats.beta
    location = "mu"
    location_doc = "θ_l = μ (the mean); σ = sd(y) constant; α = μκ, β = (1−μ)κ (Eq. 5.2)"
    n_free = 2
    domain = C.open_unit_interval
    fixed_doc = "loc = 0, scale = 1"
    params = (Param("a", C.positive), Param("b", C.positive), Param("loc", C.real, fixed=0.0),
              Param("scale", C.positive, fixed=1.0))
    theta_native = None                                         # θ_l = E[y] = a/(a + b)
    pymc_name = "Beta"
    pymc_args = {"alpha": "a", "beta": "b"}

    def _mle(self, y):
        a, b, _, _ = stats.beta.fit(y, floc=0.0, fscale=1.0)
        return {"a": a, "b": b, "loc": 0.0, "scale": 1.0}

    def constants(self, y):
        return {"sigma": sd(y)}

    def _to_native(self, xp, theta, nuisance, constants, parameterisation):
        kappa = theta * (1.0 - theta) / constants["sigma"] ** 2 - 1.0
        return {"a": theta * kappa, "b": (1.0 - theta) * kappa}

    def theta_support(self, y, constants=None, parameterisation="location"):
        """μ with μ(1 − μ) > σ²: between the roots (1 ± √(1 − 4σ²))/2. As μ nears the upper root,
        κ → 0 and the beta turns U-shaped with a spike at 0, where small data have a large density:
        m(μ) has a second peak there (for the demo's semitrailer lateral acceleration, σ = 0.0032:
        at μ = 1 − 1.02e-5 it is 68 000 nats above m at ε = 0.06, and it decides the H1 evidence)."""
        sigma = (constants or self.constants(np.asarray(y, dtype=float)))["sigma"]
        if not 0.0 < sigma < 0.5:
            return (0.0, 1.0)
        root = math.sqrt(1.0 - 4.0 * sigma**2)
        return (0.5 * (1.0 - root), 0.5 * (1.0 + root))

    def _prepare(self, y, constants):
        return {"n": y.size, "log_y": float(np.sum(np.log(y))), "log_1my": float(np.sum(np.log1p(-y)))}

    def _loglike_native(self, d, a, b):
        return (a - 1.0) * d["log_y"] + (b - 1.0) * d["log_1my"] - d["n"] * special.betaln(a, b)


def _truncnorm_mean(xp, mu, sigma):
    """E[y] = μ + σ(φ(α) − φ(β))/(Φ(β) − Φ(α)), α = (0 − μ)/σ, β = (1 − μ)/σ; the mass from the
    tail that does not cancel."""
    a, b = (_TRUNC_LOWER - mu) / sigma, (_TRUNC_UPPER - mu) / sigma

    def pdf(z):
        return xp.exp(-0.5 * z**2) / np.sqrt(2 * np.pi)

    def sf(z):
        return 0.5 * xp.erfc(z * _SQRT_HALF)

    mass = xp.where(a > 0, sf(a) - sf(b), sf(-b) - sf(-a))
    return mu + sigma * (pdf(a) - pdf(b)) / mass


def _truncnorm_mu_low(xp, target, sigma):
    return _TRUNC_LOWER - _TRUNC_REACH * sigma


def _truncnorm_mu_high(xp, target, sigma):
    return _TRUNC_UPPER + _TRUNC_REACH * sigma


class TruncNorm(ScipyFamily):
    """Normal N(μ, σ²) truncated to [0, 1], the range of d (§4.2); scipy ``truncnorm(a = −μ/σ,
    b = (1 − μ)/σ, loc = μ, scale = σ)``, PyMC TruncatedNormal(mu, sigma, lower=0, upper=1).

    θ_l = μ (the parent normal's location); σ unknown. The mean parameterisation inverts
    E[y](μ, σ) numerically (it increases in μ), searching μ in [0 − 8σ, 1 + 8σ]; a mean outside
    the range this reaches (within ~σ/8 of a bound) is treated as invalid.
    """

    name = "truncnorm"
    scipy_dist = stats.truncnorm
    location = "mu"
    location_doc = "θ_l = μ (parent normal); bounds 0 and 1 fixed; σ ~ HalfNormal(5·sd(y)) unknown"
    n_free = 2
    domain = C.unit_interval
    fixed_doc = "lower = 0, upper = 1"
    params = (Param("a", C.real), Param("b", C.real), Param("loc", C.real),
              Param("scale", C.positive, spread=True))
    nuisance = (scale_nuisance("sigma"),)
    lower: ClassVar[float] = _TRUNC_LOWER
    upper: ClassVar[float] = _TRUNC_UPPER
    pymc_name = "TruncatedNormal"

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

        mu, log_s = minimise(nll, [(np.mean(y), np.log(np.std(y)))])
        return self._params(mu, np.exp(log_s))

    def constants(self, y):
        return {}

    def _to_native(self, xp, theta, nuisance, constants, parameterisation):
        sigma = nuisance["sigma"]
        if parameterisation == "location":
            mu = theta
        else:
            mu = xp.invert_increasing(_truncnorm_mean, theta, (sigma,), _truncnorm_mu_low, _truncnorm_mu_high)
        return self._params(mu, sigma)

    def _pymc_kwargs(self, native, constants):
        return {"mu": native["loc"], "sigma": native["scale"], "lower": self.lower, "upper": self.upper}

    def _prepare(self, y, constants):
        return kernels.moments(y)

    def _loglike_native(self, d, a, b, loc, scale):
        # log f(y_i) = log f(ȳ) − (x_i² − x̄²)/2 with x = (y − μ)/σ, and Σ(x_i² − x̄²) = Σ(y − ȳ)²/σ²
        lp_mean = self.scipy_dist.logpdf(d["mean"], a, b, loc=loc, scale=scale)
        return d["n"] * lp_mean - 0.5 * d["m2"] / scale**2


class Triang(ScipyFamily):
    """Triangular on [0, 1] with mode c (Appendix A.2.6): scipy ``triang(c, loc=0, scale=1)``.

    θ_l = c, lower = 0 and upper = 1 constant (§5.4.1). E[y] = (0 + 1 + c)/3, so the mean
    parameterisation is c = 3θ − 1 (valid for θ ∈ [1/3, 2/3]).
    """

    name = "triang"
    scipy_dist = stats.triang
    location = "c"
    location_doc = "θ_l = c (the mode); lower = 0, upper = 1 constant (§5.4.1)"
    n_free = 1
    domain = C.unit_interval
    fixed_doc = "loc = 0, scale = 1 (exact MLE of c at an order statistic)"
    params = (Param("c", C.unit_interval), Param("loc", C.real, fixed=0.0),
              Param("scale", C.positive, fixed=1.0))
    pymc_name = "Triangular"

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

    def fitted_theta(self, params):
        return float(params.get("loc", 0.0) + params["c"] * params.get("scale", 1.0))

    def constants(self, y):
        return {"lower": 0.0, "upper": 1.0}

    def _to_native(self, xp, theta, nuisance, constants, parameterisation):
        c = theta if parameterisation == "location" else 3.0 * theta - 1.0
        lower, upper = constants["lower"], constants["upper"]
        return {"c": (c - lower) / (upper - lower), "loc": lower, "scale": upper - lower}

    def _pymc_kwargs(self, native, constants):
        loc, scale = native["loc"], native["scale"]
        return {"lower": loc, "c": loc + native["c"] * scale, "upper": loc + scale}

    def kinks(self, y, constants=None, parameterisation="location", nuisance=None):
        """The data points (the density's slope jumps where the mode c passes a datum); in the
        mean parameterisation θ = (lower + upper + y_i)/3."""
        c = _data_points(y)
        if parameterisation == "location":
            return c
        constants = self.constants(y) if constants is None else constants
        return (constants["lower"] + constants["upper"] + c) / 3.0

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
        same = (loc == d["lower"]) & (scale == d["width"])
        return np.where(same, n * (np.log(2.0) - np.log(scale)) + left + right, np.nan)


class VonMises(ScipyFamily):
    """Von Mises on [−π, π] (scale = 1, as PyMC's ``VonMises(mu, kappa)``); θ_l = μ (the mean
    direction, = E[y] while μ ∈ [0, 1]); κ ~ HalfNormal(5/var(y)) (κ ≈ 1/var for concentrated data)."""

    name = "vonmises"
    scipy_dist = stats.vonmises
    location = "mu"
    location_doc = "θ_l = μ (scipy loc); scale = 1 fixed; κ ~ HalfNormal(5/var(y)) unknown"
    n_free = 2
    domain = C.circular
    fixed_doc = "scale = 1"
    params = (Param("kappa", C.positive), Param("loc", C.real), Param("scale", C.positive, fixed=1.0))
    nuisance = (halfnormal_nuisance("kappa", "5/var(y)", "20/var(y)",
                                    lambda y: 5.0 / max(float(np.var(y)), 1e-12)),)
    pymc_name = "VonMises"
    pymc_args = {"mu": "loc", "kappa": "kappa"}

    def _mle(self, y):
        kappa, loc, _ = stats.vonmises.fit(y, fscale=1.0)
        return {"kappa": kappa, "loc": loc, "scale": 1.0}

    def constants(self, y):
        return {}

    def _to_native(self, xp, theta, nuisance, constants, parameterisation):
        return {"kappa": nuisance["kappa"], "loc": theta}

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
        return kappa * s - n * (np.log(2 * np.pi) + np.log(special.i0e(kappa)))     # periodic: no support
