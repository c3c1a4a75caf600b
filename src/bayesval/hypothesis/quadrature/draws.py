"""Joint posterior draws (θ, η) by sampling-importance-resampling (Rubin 1988).

Proposal, in the unbounded nuisance coordinates z:

* θ from the tabulated marginal posterior (inverse CDF) — the quadrature's own posterior;
* one nuisance coordinate: z | θ ~ N(z*(θ), s²·Σ(θ)), the conditional mode and curvature;
* two or more: the conditional structure of the adaptive nuisance rule
  (:meth:`.NuisanceIntegral.adaptive`), which follows a curved ridge: the coordinate z_o with the
  widest conditional spread from a Student-t (``OUTER_DF`` degrees of freedom) around z*_o(θ) with
  its marginal scale s·√Σ_oo, the others from a Gaussian around *their own* conditional mode at that
  z_o, with their conditional curvature there. A single Gaussian around z*(θ) misses the ridge:
  on the asymmetric Laplace (b, κ) of the demo's data its weights ran to ξ = 20 standard deviations
  and left an effective sample size of 2 of 8000 proposals.

Weights w ∝ p(y | θ, η(z)) p(η(z)) |dη/dz| / (q(θ) q(z | θ)) are exact joint over proposal (the
inner modes are a deterministic function of θ and z_o); ``n`` draws are resampled systematically.
``ess`` = (Σw)²/Σw² (Kish) measures how well the proposal fits: the draws carry the information of
``ess`` independent draws, and the functionals estimated from them say so. The HDI and
P(θ ≤ ε | y) of θ itself come from quadrature, not from these draws.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import special

from bayesval.hypothesis.quadrature.nuisance import INNER_ITER, INNER_TOL, NuisanceIntegral, sqrt_cov
from bayesval.hypothesis.quadrature.posterior import TabulatedPosterior

#: degrees of freedom of the Student-t proposal of the outer nuisance coordinate (heavier tails
#: than the Laplace approximation: the weights stay bounded where the ridge is wider than its peak)
OUTER_DF = 4.0


@dataclass
class JointDraws:
    """Draws from p(θ, η | y) and the importance-sampling record they were resampled from."""

    theta: np.ndarray                     # (n,)
    nuisance: dict[str, np.ndarray]       # name -> (n,), native units
    ess: float                            # Kish effective sample size of the SIR weights
    n_proposals: int
    max_weight: float                     # largest normalised weight

    @property
    def ess_fraction(self) -> float:
        return self.ess / self.n_proposals


def _log_t(x: np.ndarray, df: float) -> np.ndarray:
    """log density of the standard Student-t with ``df`` degrees of freedom."""
    return (special.gammaln(0.5 * (df + 1.0)) - special.gammaln(0.5 * df) - 0.5 * np.log(df * np.pi)
            - 0.5 * (df + 1.0) * np.log1p(x**2 / df))


def _propose_gaussian(z0: np.ndarray, chol: np.ndarray,
                      rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """z ~ N(z0, chol·cholᵀ) and log q(z)."""
    m, D = z0.shape
    xi = rng.standard_normal((m, D))
    logdet = np.sum(np.log(np.abs(np.diagonal(chol, axis1=1, axis2=2))), axis=1)
    log_q = -0.5 * np.sum(xi**2, axis=1) - logdet - 0.5 * D * np.log(2 * np.pi)
    return z0 + np.einsum("kij,kj->ki", chol, xi), log_q


def _propose_along_ridge(nuisance: NuisanceIntegral, theta: np.ndarray, z0: np.ndarray, chol: np.ndarray,
                         scale: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """The outer coordinate from a Student-t, the inner ones from a Gaussian around their conditional
    mode and curvature at it (module doc); returns z and log q(z | θ)."""
    m, D = z0.shape
    cov = np.einsum("kij,klj->kil", chol, chol)
    outer = np.argmax(np.diagonal(cov, axis1=1, axis2=2), axis=1)
    r = np.arange(m)
    sd = np.sqrt(cov[r, outer, outer])
    slope = cov[r, :, outer] / (sd**2)[:, None]          # linear regression of z on z_o: the start
    xo = rng.standard_t(OUTER_DF, m)
    z = z0 + slope * (sd * xo)[:, None]
    log_q = _log_t(xo, OUTER_DF) - np.log(sd)
    for k in np.unique(outer):                             # same inner coordinates: one batched solve
        rows = np.flatnonzero(outer == k)
        free = [d for d in range(D) if d != k]
        zr, H = nuisance.maximise(theta[rows], z[rows], free=free, max_iter=INNER_ITER, tol=INNER_TOL)
        L, log_l = sqrt_cov(H)
        xi = rng.standard_normal((rows.size, D - 1))
        zr[:, free] += scale * np.einsum("kij,kj->ki", L, xi)
        z[rows] = zr
        log_q[rows] += (-0.5 * np.sum(xi**2, axis=1) - 0.5 * (D - 1) * np.log(2 * np.pi) - log_l
                        - (D - 1) * np.log(scale))
    return z, log_q


def joint_draws(nuisance: NuisanceIntegral, posterior: TabulatedPosterior, n: int, rng: np.random.Generator,
                n_proposals: int | None = None, proposal_scale: float = 1.0) -> JointDraws:
    """``n`` draws of (θ, η) from the joint posterior (see the module doc); ``2n`` proposals by default;
    ``proposal_scale`` widens (or narrows) every nuisance proposal by that factor."""
    model = nuisance.model
    m = int(n_proposals or 2 * n)
    theta = posterior.grid.draws(m, rng)
    D = model.n_nuisance
    if D == 0:  # θ's posterior is exact; a collapsed nuisance is drawn exactly given θ
        draws = model.collapsed.sample(theta[:n], rng) if model.collapsed is not None else {}
        return JointDraws(theta[:n], draws, float(n), n, 1.0 / n)   # iid: ESS = n
    z0, chol = posterior.conditional(theta)
    if D == 1:
        z, log_qz = _propose_gaussian(z0, chol * proposal_scale, rng)
    else:
        z, log_qz = _propose_along_ridge(nuisance, theta, z0, chol * proposal_scale, proposal_scale, rng)
    log_q = log_qz + posterior.log_density(theta)
    log_f = model.log_joint(theta, z)
    logw = np.where(np.isfinite(log_f) & np.isfinite(log_q), log_f - log_q, -np.inf)
    w = np.exp(logw - np.max(logw))
    w /= w.sum()
    ess = float(1.0 / np.sum(w**2))
    pos = (rng.random() + np.arange(n)) / n          # systematic resampling
    idx = np.minimum(np.searchsorted(np.cumsum(w), pos), m - 1)
    rng.shuffle(idx)
    return JointDraws(theta[idx], model.nuisance_from_z(z[idx]), ess, m, float(w.max()))
