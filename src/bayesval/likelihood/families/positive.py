"""Families on the positive half-line with scipy ``loc`` fixed at 0: half-normal, exponential,
gamma, inverse gamma, Weibull, log-normal, χ², Wald, Pareto (Appendix A.2.3) and Rice.

They have no location parameter, so θ_l is the mean E[y], as the thesis does for Pareto (§5.4.1,
Eq. 5.6); the Rice's θ_l is ν, the distance of its 2-D normal's centre.
"""

from __future__ import annotations

import numpy as np
from scipy import optimize, special, stats

from bayesval.likelihood import constraints as C
from bayesval.likelihood import kernels
from bayesval.likelihood.declarations import (
    Nuisance,
    Param,
    halfnormal_nuisance,
    scale_nuisance,
    uniform_rule,
)
from bayesval.likelihood.families.scipy_family import FitFailure, ScipyFamily, minimise

__all__ = ["HalfNorm", "Expon", "Gamma", "InvGamma", "WeibullMin", "LogNorm", "Chi2", "Wald", "Pareto",
           "Rice"]

_LOC0 = Param("loc", C.real, fixed=0.0)
_SCALE = Param("scale", C.positive)


def _shape_nuisance(name: str, estimate_text: str, estimate, lower: float = 0.0) -> Nuisance:
    """A dimensionless shape, U(lower, lower + 10·max(estimate(y), 1)) with a moment estimate:
    weakly informative, uniform already (so the same under the thesis scheme, §5.4.2.1)."""
    upper = f"{lower:g} + 10·max({estimate_text}, 1)" if lower else f"10·max({estimate_text}, 1)"
    return Nuisance(name, uniform_rule(f"{lower:g}", upper,
                                       lambda y: (lower, lower + 10.0 * max(float(estimate(y)), 1.0))))


class _Positive(ScipyFamily):
    """θ_l = E[y]; loc = 0 fixed; data in (0, ∞)."""

    domain = C.positive
    fixed_doc = "loc = 0"
    theta_native = None

    def constants(self, y):
        return {}

    def _prepare(self, y, constants):
        return kernels.positive_stats(y)


class HalfNorm(_Positive):
    """Half-normal with loc = 0; θ_l = E[y] = σ√(2/π), so σ = θ√(π/2); no nuisance."""

    name = "halfnorm"
    scipy_dist = stats.halfnorm
    location = "mean"
    location_doc = "θ_l = E[y] (loc = 0 fixed); σ = θ·√(π/2)"
    n_free = 1
    domain = C.nonnegative
    fixed_doc = "loc = 0 (analytic MLE σ = √mean(y²))"
    params = (_LOC0, _SCALE)
    pymc_name = "HalfNormal"
    pymc_args = {"sigma": "scale"}

    def _mle(self, y):
        return {"loc": 0.0, "scale": float(np.sqrt(np.mean(y**2)))}

    def _to_native(self, xp, theta, nuisance, constants, parameterisation):
        return {"scale": theta * np.sqrt(np.pi / 2)}

    def _prepare(self, y, constants):
        return {"n": y.size, "y2": float(np.sum(y * y))}

    def _loglike_native(self, d, scale):
        n = d["n"]
        return n * (0.5 * np.log(2.0 / np.pi) - np.log(scale)) - 0.5 * d["y2"] / scale**2


class Expon(_Positive):
    """Exponential with loc = 0; θ_l = E[y] = scale; no nuisance."""

    name = "expon"
    scipy_dist = stats.expon
    location = "mean"
    location_doc = "θ_l = E[y] = scale (loc = 0 fixed)"
    n_free = 1
    domain = C.nonnegative
    fixed_doc = "loc = 0 (analytic MLE scale = mean y)"
    params = (_LOC0, _SCALE)
    pymc_name = "Exponential"
    pymc_args = {"scale": "scale"}

    def _mle(self, y):
        return {"loc": 0.0, "scale": float(np.mean(y))}

    def _to_native(self, xp, theta, nuisance, constants, parameterisation):
        return {"scale": theta}

    def _prepare(self, y, constants):
        return {"n": y.size, "y": float(np.sum(y))}

    def _loglike_native(self, d, scale):
        return -d["y"] / scale - d["n"] * np.log(scale)


class Gamma(_Positive):
    """Gamma(a, scale) with loc = 0; θ_l = E[y] = a·scale; shape a unknown; PyMC Gamma(α = a,
    β = 1/scale)."""

    name = "gamma"
    scipy_dist = stats.gamma
    location = "mean"
    location_doc = "θ_l = E[y] (loc = 0 fixed); shape a ~ U(0, 10·max(mean²/var, 1)) unknown"
    n_free = 2
    params = (Param("a", C.positive), _LOC0, _SCALE)
    nuisance = (_shape_nuisance("a", "mean(y)²/var(y)", lambda y: np.mean(y) ** 2 / np.var(y)),)
    pymc_name = "Gamma"

    def _mle(self, y):
        a, _, scale = stats.gamma.fit(y, floc=0.0)
        return {"a": a, "loc": 0.0, "scale": scale}

    def _to_native(self, xp, theta, nuisance, constants, parameterisation):
        a = nuisance["a"]
        return {"a": a, "scale": theta / a}

    def _pymc_kwargs(self, native, constants):
        return {"alpha": native["a"], "beta": 1.0 / native["scale"]}

    def _loglike_native(self, d, a, scale):
        n, log_s = d["n"], np.log(scale)
        return (a - 1.0) * (d["log_y"] - n * log_s) - d["y"] / scale - n * (special.gammaln(a) + log_s)


class InvGamma(_Positive):
    """Inverse gamma(a, scale) with loc = 0; θ_l = E[y] = scale/(a − 1), so a > 1; shape a unknown;
    PyMC InverseGamma(α = a, β = scale)."""

    name = "invgamma"
    scipy_dist = stats.invgamma
    location = "mean"
    location_doc = "θ_l = E[y] (loc = 0 fixed); shape a ~ U(1, 1 + 10·max(mean²/var + 2, 1)) unknown"
    n_free = 2
    fixed_doc = "loc = 0 (profile MLE: scale = a·n/Σ(1/y), 1-D in a)"
    params = (Param("a", C.positive), _LOC0, _SCALE)
    nuisance = (_shape_nuisance("a", "mean(y)²/var(y) + 2", lambda y: np.mean(y) ** 2 / np.var(y) + 2.0,
                                lower=1.0),)
    pymc_name = "InverseGamma"
    pymc_args = {"alpha": "a", "beta": "scale"}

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

    def _to_native(self, xp, theta, nuisance, constants, parameterisation):
        a = nuisance["a"]
        return {"a": a, "scale": theta * (a - 1.0)}                  # a ≤ 1: scale ≤ 0, invalid

    def _loglike_native(self, d, a, scale):
        n, log_s = d["n"], np.log(scale)
        return -(a + 1.0) * (d["log_y"] - n * log_s) - scale * d["inv_y"] - n * (special.gammaln(a) + log_s)


class WeibullMin(_Positive):
    """Weibull(c, scale) with loc = 0; θ_l = E[y] = scale·Γ(1 + 1/c); shape c unknown; PyMC
    Weibull(α = c, β = scale)."""

    name = "weibull_min"
    scipy_dist = stats.weibull_min
    location = "mean"
    location_doc = "θ_l = E[y] (loc = 0 fixed); shape c ~ U(0, 10·max(mean/sd, 1)) unknown"
    n_free = 2
    fixed_doc = "loc = 0 (profile MLE: root of the shape equation)"
    params = (Param("c", C.positive), _LOC0, _SCALE)
    nuisance = (_shape_nuisance("c", "mean(y)/sd(y)", lambda y: np.mean(y) / np.std(y)),)
    pymc_name = "Weibull"
    pymc_args = {"alpha": "c", "beta": "scale"}

    def _mle(self, y):
        z = y / np.max(y)
        log_z = np.log(z)

        def score(c):  # d/dc of the profile log-likelihood / n; decreasing in c
            w = z**c
            return 1.0 / c + np.mean(log_z) - np.sum(w * log_z) / np.sum(w)

        c = optimize.brentq(score, 1e-3, 1e3, xtol=1e-12)
        scale = float(np.max(y) * np.mean(z**c) ** (1.0 / c))
        return {"c": c, "loc": 0.0, "scale": scale}

    def _to_native(self, xp, theta, nuisance, constants, parameterisation):
        c = nuisance["c"]
        return {"c": c, "scale": theta / xp.gamma(1.0 + 1.0 / c)}

    def _prepare(self, y, constants):
        return {**kernels.positive_stats(y), "ln": np.log(y)}

    def _loglike_native(self, d, c, scale):
        n, log_s = d["n"], np.log(scale)
        pow_sum = np.sum(np.exp(c[..., None] * (d["ln"] - log_s[..., None])), axis=-1)   # Σ (y/λ)^c
        return n * np.log(c) + (c - 1.0) * (d["log_y"] - n * log_s) - pow_sum - n * log_s


class LogNorm(_Positive):
    """Log-normal with loc = 0: log y ~ N(log scale, s²); θ_l = E[y] = scale·exp(s²/2); s unknown;
    PyMC LogNormal(mu = log scale, sigma = s)."""

    name = "lognorm"
    scipy_dist = stats.lognorm
    location = "mean"
    location_doc = "θ_l = E[y] (loc = 0 fixed); log-sd s ~ HalfNormal(5·sd(log y)) unknown"
    n_free = 2
    fixed_doc = "loc = 0 (analytic MLE from log y)"
    params = (Param("s", C.positive), _LOC0, _SCALE)
    nuisance = (halfnormal_nuisance("s", "5·sd(log y)", "20·sd(log y)",
                                    lambda y: 5.0 * max(float(np.std(np.log(y))), 1e-6)),)
    pymc_name = "LogNormal"

    def _mle(self, y):
        ly = np.log(y)
        return {"s": float(np.std(ly)), "loc": 0.0, "scale": float(np.exp(np.mean(ly)))}

    def _to_native(self, xp, theta, nuisance, constants, parameterisation):
        s = nuisance["s"]
        return {"s": s, "scale": theta * xp.exp(-(s**2) / 2)}

    def _pymc_kwargs(self, native, constants):
        import pytensor.tensor as pt

        return {"mu": pt.log(native["scale"]), "sigma": native["s"]}

    def _prepare(self, y, constants):
        ln = np.log(y)
        mean = float(np.mean(ln))
        return {"n": y.size, "log_y": float(np.sum(ln)), "mean": mean, "m2": float(np.sum((ln - mean) ** 2))}

    def _loglike_native(self, d, s, scale):
        n = d["n"]
        ss = d["m2"] + n * (d["mean"] - np.log(scale)) ** 2                        # Σ log²(y/scale)
        return -0.5 * ss / s**2 - n * (np.log(s) + kernels.HALF_LOG_2PI) - d["log_y"]


class Chi2(_Positive):
    """χ²(ν) with loc = 0 and scale = 1 (PyMC's ChiSquared has no scale); θ_l = E[y] = ν."""

    name = "chi2"
    scipy_dist = stats.chi2
    location = "nu"
    location_doc = "θ_l = E[y] = ν (loc = 0, scale = 1 fixed)"
    n_free = 1
    fixed_doc = "loc = 0, scale = 1 (MLE: ψ(ν/2) = mean(log y) − log 2)"
    params = (Param("df", C.positive), _LOC0, Param("scale", C.positive, fixed=1.0))
    pymc_name = "ChiSquared"
    pymc_args = {"nu": "df"}

    def _mle(self, y):
        target = float(np.mean(np.log(y)) - np.log(2.0))
        half = optimize.brentq(lambda x: special.digamma(x) - target, 1e-12, 1e12, xtol=1e-14)
        return {"df": 2.0 * half, "loc": 0.0, "scale": 1.0}

    def _to_native(self, xp, theta, nuisance, constants, parameterisation):
        return {"df": theta}

    def _loglike_native(self, d, df):
        n = d["n"]
        return ((df / 2.0 - 1.0) * d["log_y"] - d["y"] / 2.0
                - n * (special.gammaln(df / 2.0) + np.log(2.0) * df / 2.0))


class Wald(_Positive):
    """Wald with loc = 0: scipy ``wald(scale = s)`` is the inverse Gaussian with mean s and shape
    λ = s; θ_l = E[y] = s; PyMC Wald(mu = θ, lam = θ)."""

    name = "wald"
    scipy_dist = stats.wald
    location = "mean"
    location_doc = "θ_l = E[y] = scale (loc = 0 fixed; shape λ = scale)"
    n_free = 1
    fixed_doc = "loc = 0 (analytic MLE: s = (n + √(n² + 4·Σy·Σ1/y)) / (2·Σ1/y))"
    params = (_LOC0, _SCALE)
    pymc_name = "Wald"
    pymc_args = {"mu": "scale", "lam": "scale"}

    def _mle(self, y):
        n, sy, sinv = y.size, float(np.sum(y)), float(np.sum(1.0 / y))
        return {"loc": 0.0, "scale": (n + np.sqrt(n * n + 4.0 * sy * sinv)) / (2.0 * sinv)}

    def _to_native(self, xp, theta, nuisance, constants, parameterisation):
        return {"scale": theta}

    def _loglike_native(self, d, scale):
        # log f(x) = −½log 2π − 1.5 log x − (x − 1)²/(2x), x = y/s; Σ (x − 1)²/x = Σy/s − 2n + s·Σ1/y
        n, log_s = d["n"], np.log(scale)
        quad = d["y"] / scale - 2.0 * n + scale * d["inv_y"]
        return -n * kernels.HALF_LOG_2PI - 1.5 * (d["log_y"] - n * log_s) - 0.5 * quad - n * log_s


class Pareto(_Positive):
    """Pareto(α, m) with scipy ``pareto(b=α, loc=0, scale=m)`` (Appendix A.2.3); θ_l = the mean μ.

    α = μ/(μ − m) (Eq. 5.6), m unknown with m ~ U(0, min(y)) (the likelihood is zero for m > min y;
    uniform as §5.4.2.1 says); invalid where μ ≤ m. The location is the mean, so both
    parameterisations coincide.
    """

    name = "pareto"
    scipy_dist = stats.pareto
    location = "mu"
    location_doc = "θ_l = μ = E[y]; α = μ/(μ − m) (Eq. 5.6), m ~ U(0, min y) unknown"
    n_free = 2
    fixed_doc = "loc = 0 (analytic MLE: m = min y, α = n/Σ log(y/m))"
    params = (Param("b", C.positive), _LOC0, _SCALE)
    nuisance = (Nuisance("m", uniform_rule(0, "min y", lambda y: (0.0, float(np.min(y))))),)
    pymc_name = "Pareto"
    pymc_args = {"alpha": "b", "m": "scale"}

    def _mle(self, y):
        m = float(np.min(y))
        s = float(np.sum(np.log(y / m)))
        if s <= 0:
            raise FitFailure(f"{self.name}: data are constant")
        return {"b": y.size / s, "loc": 0.0, "scale": m}

    def _to_native(self, xp, theta, nuisance, constants, parameterisation):
        m = nuisance["m"]
        return {"b": theta / (theta - m), "scale": m}

    def _invalid(self, theta, nuisance, constants, parameterisation, native):
        return theta <= nuisance["m"]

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
        return np.where(support, ll, -np.inf)


def _rice_mean(xp, nu, sigma):
    """E[y] = σ√(π/2)·L½(−ν²/(2σ²)), in exponentially scaled Bessel functions."""
    q = nu**2 / (2 * sigma**2)
    return sigma * np.sqrt(np.pi / 2) * ((1 + q) * xp.ive(0, q / 2) + q * xp.ive(1, q / 2))


def _rice_nu_low(xp, target, sigma):
    return 0.0 * target


def _rice_nu_high(xp, target, sigma):
    return np.abs(target) + 10 * sigma


class Rice(_Positive):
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
    domain = C.nonnegative
    params = (Param("b", C.nonnegative), _LOC0, Param("scale", C.positive, spread=True))
    nuisance = (scale_nuisance("sigma"),)
    pymc_name = "Rice"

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
        x = minimise(nll, [(nu0 / sig0, np.log(sig0))], jac=True)
        return {"b": float(abs(x[0])), "loc": 0.0, "scale": float(np.exp(x[1]))}

    def fitted_theta(self, params):
        return float(params["b"] * params["scale"])

    def _to_native(self, xp, theta, nuisance, constants, parameterisation):
        sigma = nuisance["sigma"]
        if parameterisation == "location":
            nu = theta
        else:
            nu = xp.invert_increasing(_rice_mean, theta, (sigma,), _rice_nu_low, _rice_nu_high)
        return {"b": nu / sigma, "scale": sigma}

    def _pymc_kwargs(self, native, constants):
        return {"nu": native["b"] * native["scale"], "sigma": native["scale"]}

    def _prepare(self, y, constants):
        return {"n": y.size, "y": y}

    def _loglike_native(self, d, b, scale):
        x = d["y"] / scale[..., None]
        bb = b[..., None]
        # scipy's log of the pdf (not a log-density): −inf where the pdf underflows, as the reference
        lp = np.log(x * np.exp(-0.5 * (x - bb) ** 2) * special.i0e(x * bb))
        return np.sum(lp, axis=-1) - d["n"] * np.log(scale)
