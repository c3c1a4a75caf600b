"""One dataset's statistical model in an unbounded parameterisation of its nuisance parameters.

For the model of §4.4 (Eqs. 4.4, 5.2, 5.3) — θ_l ~ U(0, 1), nuisance parameters η either constant
or with the family's priors — quadrature works with z ∈ ℝ^D instead of η: z = logit((η − l)/(u − l))
for a prior on (l, u), z = log(η − l) for (l, ∞). The integrand is then

    log p(y | θ, η(z)) + log p(η(z)) + log |dη/dz|,

smooth and unbounded in z, so that Gauss–Hermite and Gauss–Kronrod rules over ℝ apply.
Units: θ and η in the units of the family's parameters (relative differences for θ).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import special

from bayesval.likelihood.base import Family, Parameterisation, Prior

#: values per log-likelihood call: no temporary array of the vectorised likelihood exceeds this
CHUNK = 2_000_000


def _support(prior: Prior) -> tuple[float, float]:
    if prior.kind == "halfnormal":
        return 0.0, np.inf
    return float(prior.lower), float(prior.upper)


def to_native(prior: Prior, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """η(z) and log|dη/dz| for a prior's support: logit for (l, u), log for (l, ∞)."""
    lo, hi = _support(prior)
    if np.isfinite(hi):
        width = hi - lo
        z = np.asarray(z, dtype=float)
        # η = l + (u − l)Φ(z), computed from the nearer bound so that both ends keep their precision
        eta = np.where(z < 0, lo + width * special.ndtr(z), hi - width * special.ndtr(-z))
        logjac = np.log(width) - 0.5 * z**2 - 0.5 * np.log(2 * np.pi)
    else:
        with np.errstate(over="ignore"):
            eta = lo + np.exp(z)
        logjac = z
    return eta, logjac


def to_unbounded(prior: Prior, eta: np.ndarray) -> np.ndarray:
    """z(η), the inverse of :func:`to_native`."""
    lo, hi = _support(prior)
    if np.isfinite(hi):
        return special.ndtri((eta - lo) / (hi - lo))
    return np.log(eta - lo)


def prior_centre(prior: Prior) -> float:
    """A central value of the prior (its median for a half-normal), where mode searches start."""
    if prior.kind == "halfnormal":
        return float(prior.scale) * 0.6744897501960817
    if np.isfinite(prior.upper):
        return 0.5 * (prior.lower + prior.upper)
    return prior.lower + 1.0


@dataclass
class StatisticalModel:
    """One dataset's statistical model (§4.4): family, data, constants and nuisance priors.

    A family may integrate its nuisance out in closed form (``Family.collapsed_nuisance``); nothing
    is then left for quadrature (``n_nuisance == 0``).
    """

    family: Family
    y: np.ndarray
    parameterisation: Parameterisation = "location"
    constants: dict[str, float] = field(default=None)       # type: ignore[assignment]
    priors: dict[str, Prior] = field(default=None)          # type: ignore[assignment]

    def __post_init__(self) -> None:
        self.y = np.asarray(self.y, dtype=float)
        if self.constants is None:
            self.constants = self.family.constants(self.y)
        if self.priors is None:
            self.priors = dict(self.family.nuisance_priors(self.y))
        self.n_evals = 0
        self._prepare()

    def __getstate__(self) -> dict:
        """Pickled without the prepared log-likelihood (a closure); it is prepared again on load."""
        return {k: v for k, v in self.__dict__.items() if k not in ("_ll", "collapsed")}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._prepare()

    def _prepare(self) -> None:
        """The log-likelihood of these data, prepared once (or the nuisance integrated out)."""
        self.collapsed = self.family.collapsed_nuisance(self.y, self.constants, self.parameterisation) \
            if self.priors else None
        if self.collapsed is not None:
            self.names: list[str] = []
            self._ll = lambda theta, nuisance=None: self.collapsed.log_marginal(theta)
        else:
            self.names = list(self.priors)
            self._ll = self.family.loglike_function(self.y, self.constants, self.parameterisation)

    @property
    def n_nuisance(self) -> int:
        return len(self.names)

    def _log_joint_z(self, theta: np.ndarray, z: np.ndarray) -> np.ndarray:
        nuisance, extra = {}, np.zeros(np.broadcast_shapes(theta.shape, z.shape[:-1]))
        for i, name in enumerate(self.names):
            prior = self.priors[name]
            eta, logjac = to_native(prior, z[..., i])
            nuisance[name] = eta
            with np.errstate(all="ignore"):
                extra = extra + prior.logpdf(eta) + logjac
        with np.errstate(all="ignore"):
            out = self._ll(theta, nuisance) + extra
        return np.where(np.isfinite(out), out, -np.inf)

    def log_joint(self, theta, z: np.ndarray) -> np.ndarray:
        """log p(y | θ, η(z)) + log p(η(z)) + log|dη/dz| for ``theta`` (...) and ``z`` (..., D),
        broadcast, evaluated in chunks of at most ``CHUNK`` likelihood terms; −∞ where impossible."""
        theta = np.asarray(theta, dtype=float)
        z = np.asarray(z, dtype=float)
        shape = np.broadcast_shapes(theta.shape, z.shape[:-1])
        n = int(np.prod(shape))
        self.n_evals += n
        th = np.broadcast_to(theta, shape).reshape(-1)
        zz = np.broadcast_to(z, (*shape, self.n_nuisance)).reshape(n, self.n_nuisance)
        rows = max(1, CHUNK // max(self.y.size, 1))
        out = np.empty(n)
        for i in range(0, n, rows):
            out[i:i + rows] = self._log_joint_z(th[i:i + rows], zz[i:i + rows])
        return out.reshape(shape)

    def nuisance_from_z(self, z: np.ndarray) -> dict[str, np.ndarray]:
        """η(z) by name, native units."""
        return {name: to_native(self.priors[name], z[..., i])[0] for i, name in enumerate(self.names)}

    def start_z(self) -> np.ndarray:
        """A starting nuisance point for mode searches: the prior centres in z."""
        return np.array([to_unbounded(self.priors[n], np.array(prior_centre(self.priors[n])))
                         for n in self.names], dtype=float)
