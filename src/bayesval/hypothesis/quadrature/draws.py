"""Joint posterior draws (θ, η) by sampling-importance-resampling (Rubin 1988).

Proposal: θ from the tabulated marginal posterior (inverse CDF); z | θ ~ N(z*(θ), s²·Σ(θ)) in the
unbounded nuisance coordinates z. Weights w ∝ p(y | θ, η(z)) p(η(z)) |dη/dz| / (q(θ) q(z | θ))
are exact joint over proposal; ``n`` draws are resampled systematically. ``ess`` = (Σw)²/Σw²
(Kish) measures how well the proposal fits. The draws feed the posterior predictive check only:
the HDI and P(θ ≤ ε | y) come from quadrature, not from them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bayesval.hypothesis.quadrature.posterior import TabulatedPosterior
from bayesval.hypothesis.quadrature.transforms import StatisticalModel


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


def joint_draws(model: StatisticalModel, posterior: TabulatedPosterior, n: int, rng: np.random.Generator,
                n_proposals: int | None = None, proposal_scale: float = 1.0) -> JointDraws:
    """``n`` draws of (θ, η) from the joint posterior (see the module doc); ``2n`` proposals by default."""
    m = int(n_proposals or 2 * n)
    theta = posterior.grid.draws(m, rng)
    D = model.n_nuisance
    if D == 0:  # θ's posterior is exact; a collapsed nuisance is drawn exactly given θ
        nuisance = model.collapsed.sample(theta[:n], rng) if model.collapsed is not None else {}
        return JointDraws(theta[:n], nuisance, float(n), n, 1.0 / n)   # iid: ESS = n
    z0, chol = posterior.conditional(theta)
    chol = chol * proposal_scale
    xi = rng.standard_normal((m, D))
    z = z0 + np.einsum("kij,kj->ki", chol, xi)
    logdet = np.sum(np.log(np.abs(np.diagonal(chol, axis1=1, axis2=2))), axis=1)
    log_q = -0.5 * np.sum(xi**2, axis=1) - logdet - 0.5 * D * np.log(2 * np.pi) + posterior.log_density(theta)
    log_f = model.log_joint(theta, z)
    logw = np.where(np.isfinite(log_f) & np.isfinite(log_q), log_f - log_q, -np.inf)
    w = np.exp(logw - np.max(logw))
    w /= w.sum()
    ess = float(1.0 / np.sum(w**2))
    pos = (rng.random() + np.arange(n)) / n          # systematic resampling
    idx = np.minimum(np.searchsorted(np.cumsum(w), pos), m - 1)
    rng.shuffle(idx)
    return JointDraws(theta[idx], model.nuisance_from_z(z[idx]), ess, m, float(w.max()))
