"""Families on the whole real line: normal, skew normal, exponentially modified normal, Laplace,
asymmetric Laplace, Student t, Cauchy, logistic, Gumbel and uniform (thesis §5.3.1, §5.4.1,
Appendix A.2). θ_l is the scipy ``loc`` (the uniform's centre)."""

from __future__ import annotations

import numpy as np
from scipy import special, stats

from bayesval.errors import ParameterError
from bayesval.likelihood import constraints as C
from bayesval.likelihood import kernels
from bayesval.likelihood.declarations import (
    SHAPE_BOUND,
    Nuisance,
    Param,
    halfnormal_rule,
    scale_nuisance,
    sd,
    uniform_rule,
)
from bayesval.likelihood.families.scipy_family import FitFailure, ScipyFamily, minimise, skewness
from bayesval.likelihood.namespace import NUMPY, PYTENSOR

__all__ = ["Norm", "SkewNorm", "ExponNorm", "Laplace", "LaplaceAsymmetric", "StudentT", "Cauchy",
           "Logistic", "GumbelR", "Uniform"]

_LOC = Param("loc", C.real)
_SPREAD = Param("scale", C.positive, spread=True)


def _data_points(y: np.ndarray) -> np.ndarray:
    return np.unique(np.asarray(y, dtype=float))


class Norm(ScipyFamily):
    """Normal N(μ, σ); θ_l = μ with σ = sd(y) held constant (Eq. 4.4)."""

    name = "norm"
    scipy_dist = stats.norm
    location = "mu"
    location_doc = "θ_l = μ (the mean); σ = sd(y) constant (Eq. 4.4)"
    n_free = 2
    fixed_doc = "nothing fixed (analytic MLE: mean, sd)"
    params = (_LOC, _SPREAD)
    pymc_name = "Normal"
    pymc_args = {"mu": "loc", "sigma": "scale"}

    def _mle(self, y):
        return {"loc": np.mean(y), "scale": np.std(y)}

    def constants(self, y):
        return {"sigma": sd(y)}

    def _to_native(self, xp, theta, nuisance, constants, parameterisation):
        return {"loc": theta, "scale": constants["sigma"]}

    def _prepare(self, y, constants):
        return kernels.moments(y)

    def _loglike_native(self, d, loc, scale):
        n = d["n"]
        ss = (d["m2"] + n * (d["mean"] - loc) ** 2) / scale**2
        return -0.5 * ss - n * (np.log(scale) + kernels.HALF_LOG_2PI)


class LaplaceAsymmetric(ScipyFamily):
    """Asymmetric Laplace AL(μ, b, κ) (Eq. 5.3, Appendix A.2.1); θ_l = μ, b and κ unknown.

    The thesis/PyMC density is f = b/(κ + 1/κ)·exp(−(y − μ)·b·s·κ^s), s = sgn(y − μ): ``b`` is a
    *rate* (1/units of y). scipy's ``laplace_asymmetric(kappa, loc, scale)`` is the same density with
    ``loc = μ``, ``scale = 1/b`` and the same κ. E[y] = μ − (κ − 1/κ)/b.

    Priors: the thesis's b ~ U(0, 5) is a poor prior for a rate: relative differences with a spread
    of ~0.01 have b ≈ √2/sd ≈ 140, so the posterior piles up against the bound 5. The default is
    b ~ HalfNormal(20/sd(y)): since b·sd(y) = √(1 + κ⁴)/κ ≥ √2, the likely rates lie well inside
    the prior's bulk whatever the magnitude of y, and the prior is nearly flat there. κ is
    dimensionless; the thesis's κ ~ U(0, 50) is kept. ``priors="thesis"`` gives Eq. 5.3 exactly.
    """

    name = "laplace_asymmetric"
    scipy_dist = stats.laplace_asymmetric
    location = "mu"
    location_doc = "θ_l = μ; rate b ~ HalfNormal(20/sd(y)) (thesis: U(0, 5)), κ ~ U(0, 50) unknown (Eq. 5.3)"
    n_free = 3
    fixed_doc = "nothing fixed (exact MLE: profile over μ at the order statistics)"
    params = (Param("kappa", C.positive, healthy=(1.0 / SHAPE_BOUND, SHAPE_BOUND)), _LOC, _SPREAD)
    nuisance = (
        Nuisance("b", halfnormal_rule("20/sd(y)", lambda y: 20.0 / max(sd(y), 1e-12)), uniform_rule(0, 5),
                 reason="b is a rate (1/units of d): data with a spread of ~0.01 have b ≈ √2/sd(d) ≈ 140, "
                        "so under U(0, 5) the posterior piles against the bound 5; HalfNormal(20/sd(y)) "
                        "holds the likely rates (b·sd(y) = √(1 + κ⁴)/κ ≥ √2) inside its nearly flat bulk "
                        "whatever the magnitude of y",
                 source="Eq. 5.3"),
        Nuisance("kappa", uniform_rule(0, 50)),
    )
    pymc_name = "AsymmetricLaplace"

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

    @staticmethod
    def _mean_shift(b, kappa):
        return (kappa - 1.0 / kappa) / b                  # μ − E[y]

    def _to_native(self, xp, theta, nuisance, constants, parameterisation):
        b, kappa = nuisance["b"], nuisance["kappa"]
        mu = theta if parameterisation == "location" else theta + self._mean_shift(b, kappa)
        return {"kappa": kappa, "loc": mu, "scale": 1.0 / b}

    def _pymc_kwargs(self, native, constants):
        return {"b": 1.0 / native["scale"], "kappa": native["kappa"], "mu": native["loc"]}

    def kinks(self, y, constants=None, parameterisation="location", nuisance=None):
        """The data points (μ = y_i); in the mean parameterisation they move with (b, κ):
        θ = y_i − (κ − 1/κ)/b at the given nuisance, none without it."""
        if parameterisation == "location":
            return _data_points(y)
        if nuisance is None:
            return np.empty(0)
        return _data_points(y) - self._mean_shift(float(nuisance["b"]), float(nuisance["kappa"]))

    def _prepare(self, y, constants):
        return kernels.sorted_prefix(y)

    def _loglike_native(self, d, kappa, loc, scale):
        below, above, _ = kernels.split_sums(d, loc)          # Σ (y − μ) over y < μ (≤ 0) and y ≥ μ (≥ 0)
        return ((below / kappa - kappa * above) / scale
                - d["n"] * (np.log(kappa + 1.0 / kappa) + np.log(scale)))


class SkewNorm(ScipyFamily):
    """Skew normal SN(μ, σ, α) (Appendix A.2.4); θ_l = μ, σ and α unknown (§5.4.1).

    E[y] = μ + σ·δ·√(2/π), δ = α/√(1 + α²) (Appendix A.2.4 prints √(1/π); √(2/π) is the correct
    factor, as in PyMC and scipy). A fit with |α| > SHAPE_BOUND is a half-normal whose location is
    the sample minimum (or maximum): degenerate.
    """

    name = "skewnorm"
    scipy_dist = stats.skewnorm
    location = "mu"
    location_doc = "θ_l = μ (scipy loc); σ ~ HalfNormal(5·sd(y)), α ~ U(−20, 20) unknown (§5.4.1)"
    n_free = 3
    fixed_doc = "nothing fixed"
    params = (Param("a", C.real, healthy=(-SHAPE_BOUND, SHAPE_BOUND)), _LOC, _SPREAD)
    nuisance = (scale_nuisance("sigma"), Nuisance("alpha", uniform_rule(-20, 20)))
    pymc_name = "SkewNormal"
    pymc_args = {"mu": "loc", "sigma": "scale", "alpha": "a"}

    def _mle(self, y):
        # log f = log 2 − log σ + log φ(z) + log Φ(αz), z = (y − μ)/σ; start: method of moments
        # (skewness → δ = α/√(1+α²); the normal, α = 0, is a saddle point and no use as a start)
        def nll(x):
            a, loc, s = x[0], x[1], np.exp(x[2])
            z = (y - loc) / s
            ll = np.sum(special.log_ndtr(a * z) - 0.5 * z**2) - y.size * (np.log(s) + 0.5 * np.log(np.pi / 2))
            if not np.isfinite(ll):
                return 1e300, np.zeros(3)
            h = kernels.mills(a * z)
            grad = [np.sum(h * z), np.sum(z - a * h) / s, np.sum(z**2 - a * h * z) - y.size]
            return -ll, -np.asarray(grad)

        g = min(abs(skewness(y)), 0.99) ** (2 / 3)
        delta = np.sign(skewness(y)) * np.sqrt(np.pi / 2 * g / (g + ((4 - np.pi) / 2) ** (2 / 3)))
        delta = float(np.clip(delta, -0.995, 0.995))
        s0 = np.std(y) / np.sqrt(1 - 2 * delta**2 / np.pi)
        starts = [(delta / np.sqrt(1 - delta**2), np.mean(y) - s0 * delta * np.sqrt(2 / np.pi), np.log(s0))]
        a, loc, log_s = minimise(nll, starts, jac=True)
        return {"a": a, "loc": loc, "scale": np.exp(log_s)}

    def constants(self, y):
        return {}

    def cdf(self, y, a, loc=0.0, scale=1.0):
        """F(y) = Φ(z) − 2·T(z, α), z = (y − μ)/σ, with Owen's T function (Azzalini 1985, §2): scipy's
        skewnorm.cdf integrates the density numerically in the left tail (ms per value)."""
        with np.errstate(all="ignore"):
            a, loc, scale = (np.asarray(v, dtype=float) for v in (a, loc, scale))
            z = (np.asarray(y, dtype=float) - loc) / scale
            F = np.clip(special.ndtr(z) - 2.0 * special.owens_t(z, a), 0.0, 1.0)
        return np.where(scale > 0, F, np.nan)

    def _to_native(self, xp, theta, nuisance, constants, parameterisation):
        sigma, alpha = nuisance["sigma"], nuisance["alpha"]
        if parameterisation == "location":
            mu = theta
        else:
            mu = theta - sigma * alpha / xp.sqrt(1.0 + alpha**2) * np.sqrt(2.0 / np.pi)
        return {"a": alpha, "loc": mu, "scale": sigma}

    def _prepare(self, y, constants):
        return kernels.moments(y)

    def _loglike_native(self, d, a, loc, scale):
        n = d["n"]
        ss = (d["m2"] + n * (d["mean"] - loc) ** 2) / scale**2
        return (kernels.sum_log_ndtr(d["y"], loc, a / scale) - 0.5 * ss                  # Σ log Φ(α(y − μ)/σ)
                + n * (np.log(2.0) - kernels.HALF_LOG_2PI - np.log(scale)))


class StudentT(ScipyFamily):
    """Student's t(μ, σ, ν) (Appendix A.2.5); θ_l = μ, σ and ν unknown (§5.4.1).

    ν ~ U(1, 100): the lower bound keeps E[y] = μ defined (so both parameterisations coincide);
    beyond ν ≈ 100 the family is indistinguishable from the normal.
    """

    name = "t"
    scipy_dist = stats.t
    location = "mu"
    location_doc = "θ_l = μ (= E[y]); σ ~ HalfNormal(5·sd(y)), ν ~ U(1, 100) unknown (§5.4.1)"
    n_free = 3
    fixed_doc = "nothing fixed"
    params = (Param("df", C.positive), _LOC, _SPREAD)
    nuisance = (scale_nuisance("sigma"), Nuisance("nu", uniform_rule(1, 100)))
    pymc_name = "StudentT"
    pymc_args = {"nu": "df", "mu": "loc", "sigma": "scale"}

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
        x = minimise(nll, [(np.log(3.0), med, log_s0), (np.log(30.0), med, log_s0)], jac=True)
        return {"df": float(np.exp(x[0])), "loc": float(x[1]), "scale": float(np.exp(x[2]))}

    def constants(self, y):
        return {}

    def _to_native(self, xp, theta, nuisance, constants, parameterisation):
        return {"df": nuisance["nu"], "loc": theta, "scale": nuisance["sigma"]}

    def _invalid(self, theta, nuisance, constants, parameterisation, native):
        return (native["df"] <= 1) if parameterisation == "mean" else None       # E[y] needs ν > 1

    def _prepare(self, y, constants):
        return {"n": y.size, "y": y}

    def _loglike_native(self, d, df, loc, scale):
        n = d["n"]
        return (n * (np.log(special.poch(0.5 * df, 0.5)) - 0.5 * np.log(df * np.pi) - np.log(scale))
                - 0.5 * (df + 1.0) * kernels.sum_log1p_square(d["y"], loc, 1.0 / (scale * np.sqrt(df))))


# ----- location–scale families with an unknown scale -----------------------------------------
class _LocScale(ScipyFamily):
    """Location–scale family: θ_l = scipy ``loc``; the scale (``nuisance[0]``) is unknown,
    HalfNormal(5·sd(y)). ``mean_offset`` is E[y] − loc in units of the scale (0 if symmetric)."""

    n_free = 2
    params = (_LOC, _SPREAD)
    mean_offset = 0.0

    def constants(self, y):
        return {}

    def _mle(self, y):
        loc, scale = self.scipy_dist.fit(y)
        return {"loc": loc, "scale": scale}

    def _to_native(self, xp, theta, nuisance, constants, parameterisation):
        scale = nuisance[self.nuisance[0].name]
        loc = theta if parameterisation == "location" else theta - self.mean_offset * scale
        return {"loc": loc, "scale": scale}


class Laplace(_LocScale):
    """Laplace(μ, b), b a scale; θ_l = μ (= E[y]); pm.Laplace(mu, b)."""

    name = "laplace"
    scipy_dist = stats.laplace
    location = "mu"
    location_doc = "θ_l = μ (= E[y]); scale b ~ HalfNormal(5·sd(y)) unknown"
    fixed_doc = "nothing fixed (analytic MLE: median, mean absolute deviation)"
    nuisance = (scale_nuisance("b"),)
    pymc_name = "Laplace"
    pymc_args = {"mu": "loc", "b": "scale"}

    def _mle(self, y):
        med = float(np.median(y))
        return {"loc": med, "scale": float(np.mean(np.abs(y - med)))}

    def kinks(self, y, constants=None, parameterisation="location", nuisance=None):
        """The data points (μ = y_i), in both parameterisations (E[y] = μ)."""
        return _data_points(y)

    def _prepare(self, y, constants):
        return kernels.sorted_prefix(y)

    def _loglike_native(self, d, loc, scale):
        below, above, _ = kernels.split_sums(d, loc)
        return (below - above) / scale - d["n"] * np.log(2.0 * scale)


class Logistic(_LocScale):
    """Logistic(μ, s); θ_l = μ (= E[y]); pm.Logistic(mu, s)."""

    name = "logistic"
    scipy_dist = stats.logistic
    location = "mu"
    location_doc = "θ_l = μ (= E[y]); scale s ~ HalfNormal(5·sd(y)) unknown"
    nuisance = (scale_nuisance("s"),)
    pymc_name = "Logistic"
    pymc_args = {"mu": "loc", "s": "scale"}

    def _prepare(self, y, constants):
        return {"n": y.size, "y": y}

    def _loglike_native(self, d, loc, scale):
        x = -np.abs(d["y"] - loc[..., None]) / scale[..., None]
        return np.sum(x - 2.0 * np.log1p(np.exp(x)), axis=-1) - d["n"] * np.log(scale)


class GumbelR(_LocScale):
    """Gumbel (right-skewed) G(μ, β); θ_l = μ (the mode); E[y] = μ + γβ (γ Euler's constant)."""

    name = "gumbel_r"
    scipy_dist = stats.gumbel_r
    location = "mu"
    location_doc = "θ_l = μ (scipy loc, the mode); scale β ~ HalfNormal(5·sd(y)) unknown; E[y] = μ + γβ"
    nuisance = (scale_nuisance("beta"),)
    mean_offset = float(np.euler_gamma)
    pymc_name = "Gumbel"
    pymc_args = {"mu": "loc", "beta": "scale"}

    def _prepare(self, y, constants):
        return kernels.moments(y)

    def _loglike_native(self, d, loc, scale):
        n = d["n"]
        e = np.sum(np.exp((loc[..., None] - d["y"]) / scale[..., None]), axis=-1)   # Σ exp(−x)
        return -n * (d["mean"] - loc) / scale - e - n * np.log(scale)


class Cauchy(_LocScale):
    """Cauchy(α, β); θ_l = α (the median). The mean does not exist: ``"mean"`` is refused."""

    name = "cauchy"
    scipy_dist = stats.cauchy
    location = "alpha"
    location_doc = "θ_l = α (scipy loc, the median); scale β ~ HalfNormal(5·sd(y)); no mean exists"
    nuisance = (scale_nuisance("beta"),)
    pymc_name = "Cauchy"
    pymc_args = {"alpha": "loc", "beta": "scale"}

    def _to_native(self, xp, theta, nuisance, constants, parameterisation):
        if parameterisation == "mean":
            raise ParameterError("parameterisation", "mean", "the Cauchy distribution has no mean",
                                 source=self.name)
        return super()._to_native(xp, theta, nuisance, constants, parameterisation)

    def _prepare(self, y, constants):
        return {"n": y.size, "y": y}

    def _loglike_native(self, d, loc, scale):
        return -kernels.sum_log1p_square(d["y"], loc, 1.0 / scale) - d["n"] * (np.log(np.pi) + np.log(scale))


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


class Uniform(ScipyFamily):
    """Uniform on [θ − w/2, θ + w/2]; θ_l = the centre (= E[y]; scipy's loc is the lower bound, not a
    location), width w ~ U(0, 4·range(y)) unknown."""

    name = "uniform"
    scipy_dist = stats.uniform
    location = "centre"
    location_doc = "θ_l = centre (= E[y]); width w ~ U(0, 4·(max y − min y)) unknown"
    n_free = 2
    fixed_doc = "nothing fixed (analytic MLE: min, max)"
    params = (_LOC, _SPREAD)
    theta_native = None                                    # θ_l = E[y] = loc + scale/2
    nuisance = (Nuisance("width", uniform_rule(0, "4·(max y − min y)",
                                               lambda y: (0.0, 4.0 * float(np.ptp(y))))),)
    pymc_name = "Uniform"

    def _mle(self, y):
        lo, hi = float(np.min(y)), float(np.max(y))
        if hi <= lo:
            raise FitFailure(f"{self.name}: data are constant")
        return {"loc": lo, "scale": hi - lo}

    def constants(self, y):
        return {}

    def _to_native(self, xp, theta, nuisance, constants, parameterisation):
        w = nuisance["width"]
        return {"loc": theta - w / 2, "scale": w}

    def _pymc_kwargs(self, native, constants):
        return {"lower": native["loc"], "upper": native["loc"] + native["scale"]}

    def kinks(self, y, constants=None, parameterisation="location", nuisance=None):
        """At width w the support edges θ = max y − w/2 and θ = min y + w/2 (the likelihood jumps
        from 0); without w, the midrange, where the marginal over w (``collapsed_nuisance``) kinks."""
        lo, hi = float(np.min(y)), float(np.max(y))
        if nuisance is None:
            return np.array([0.5 * (lo + hi)])
        w = float(nuisance["width"])
        return np.sort(np.array([hi - w / 2, lo + w / 2]))

    def _prepare(self, y, constants):
        return {"n": y.size, "y_min": float(np.min(y)), "y_max": float(np.max(y))}

    def collapsed_nuisance(self, y, constants=None, parameterisation="location"):
        """The width w ~ U(0, W) integrated out exactly: the data need w ≥ w₀(θ) = 2·max(θ − min y,
        max y − θ), so m(θ) = ∫_{w₀}^{W} w^(−n)/W dw = (w₀^(1−n) − W^(1−n)) / ((n − 1) W), and
        w | θ, y has the density ∝ w^(−n) on [w₀, W] (drawn by inverse CDF)."""
        return _UniformWidth(np.asarray(y, dtype=float), self.nuisance_priors(y)["width"].upper)

    def _loglike_native(self, d, loc, scale):
        inside = ((d["y_min"] - loc) / scale >= 0) & ((d["y_max"] - loc) / scale <= 1)
        return np.where(inside, -d["n"] * np.log(scale), -np.inf)


# ----- the exponentially modified normal ------------------------------------------------------
def _exponnorm_logp(value, k, loc, scale):
    """PyMC logp of the exponnorm: :func:`~bayesval.likelihood.kernels.exponnorm_logpdf` in PyTensor."""
    return kernels.exponnorm_logpdf(PYTENSOR, value, k, loc, scale)


def _exponnorm_random(k, loc, scale, rng=None, size=None):
    """Draws N(loc, scale²) + Exp(mean K·scale), for PyMC's forward sampling."""
    rng = np.random.default_rng() if rng is None else rng
    return loc + scale * (rng.standard_normal(size) + k * rng.standard_exponential(size))


class ExponNorm(ScipyFamily):
    """Exponentially modified normal: N(μ, σ²) + Exp(mean ν); scipy ``exponnorm(K = ν/σ, loc = μ,
    scale = σ)``. θ_l = μ; E[y] = μ + ν.

    Every path — ``logpdf`` (reference ``loglike``, ``fit``, the ranking), ``loglike_function`` (the
    quadrature) and ``pymc_dist`` (a ``CustomDist``) — uses the log-density of
    :mod:`bayesval.likelihood.kernels` that does not cancel for small K (scipy's, and PyMC's
    ExGaussian below ν = 0.05σ, do).
    """

    name = "exponnorm"
    scipy_dist = stats.exponnorm
    location = "mu"
    location_doc = "θ_l = μ (the normal component's mean); σ, ν ~ HalfNormal(5·sd(y)); E[y] = μ + ν"
    n_free = 3
    fixed_doc = "nothing fixed"
    params = (Param("K", C.positive, healthy=(0.0, SHAPE_BOUND)), _LOC, _SPREAD)
    nuisance = (scale_nuisance("sigma"), scale_nuisance("nu"))

    def logpdf(self, y, K, loc=0.0, scale=1.0):
        K, scale = np.asarray(K, dtype=float), np.asarray(scale, dtype=float)
        with np.errstate(all="ignore"):
            lp = kernels.exponnorm_logpdf(NUMPY, np.asarray(y, dtype=float), K, loc, scale)
        return np.where((K > 0) & (scale > 0), lp, np.nan)

    def cdf(self, y, K, loc=0.0, scale=1.0):
        return kernels.exponnorm_cdf(y, K, loc, scale)

    def _mle(self, y):
        # log f = log r − log σ − z²/2 + g(z − r), r = 1/K, g(u) = log Φ(u) + u²/2 (kernels module);
        # the score is ∂/∂z = −z + g'(u), ∂/∂r = 1/r − g'(u). Start from the moments: skewness
        # γ = 2ν³/(σ² + ν²)^{3/2}.
        n = y.size

        def nll(x):                                      # value and score in one compiled pass
            k, loc, s = np.exp(x[0]), x[1], np.exp(x[2])
            if not (k > kernels.EXPONNORM_NORMAL_K and np.isfinite(loc) and 0 < s < np.inf):
                return 1e300, np.zeros(3)
            ll, sg, szg, sz, sz2 = kernels.exponnorm_fit_sums(y, k, loc, s)
            if not np.isfinite(ll):
                return 1e300, np.zeros(3)
            return -ll, -np.array([sg / k - n, (sz - sg) / s, sz2 - szg - n])

        sd_y, r = np.std(y), float(np.clip((max(skewness(y), 1e-3) / 2) ** (1 / 3), 0.05, 0.95))
        tau, sig = sd_y * r, sd_y * np.sqrt(1 - r**2)
        log_k, loc, log_s = minimise(nll, [(np.log(tau / sig), np.mean(y) - tau, np.log(sig))], jac=True)
        return {"K": np.exp(log_k), "loc": loc, "scale": np.exp(log_s)}

    def constants(self, y):
        return {}

    def _to_native(self, xp, theta, nuisance, constants, parameterisation):
        sigma, nu = nuisance["sigma"], nuisance["nu"]
        mu = theta if parameterisation == "location" else theta - nu
        return {"K": nu / sigma, "loc": mu, "scale": sigma}

    def _pymc_distribution(self, name, native, constants, observed):
        import pymc as pm

        return pm.CustomDist(name, native["K"], native["loc"], native["scale"], logp=_exponnorm_logp,
                             random=_exponnorm_random, observed=observed)

    def _prepare(self, y, constants):
        return {"n": y.size, "y": y}

    def _loglike_native(self, d, K, loc, scale):
        return kernels.sum_exponnorm(d["y"], K, loc, scale)
