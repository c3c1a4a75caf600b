"""Posterior draws with emcee: independence Metropolis–Hastings walkers around the Laplace fit, and
their convergence diagnostics (ArviZ rank-normalised split R-hat, bulk/tail ESS).

Each walker is an independent Metropolis–Hastings chain (``emcee.moves.MHMove``) whose proposal does
not depend on the walker's position: a multivariate Student t (ν = 5) centred at the posterior mode
with the Laplace covariance × 1.2², heavier-tailed than the target as an independence sampler needs
(Tierney 1994). All walkers' proposals are evaluated in one batched run of the abstract model per
step. A burn-in stage starts from proposal draws; its draws then re-centre and re-scale the proposal
(mean and covariance of the burn-in draws) for the stored stage, so that a posterior the Laplace
approximation misses (a skewed or banana-shaped one) is still proposed from well. Because the
walkers are independent chains, R-hat across walkers is the standard test of convergence.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy import stats

from bayesval.calibration.posterior import LaplaceFit, Posterior
from bayesval.errors import SimulationError
from bayesval.progress import NullProgress, Progress

DF = 8.0
INFLATION = 1.1


@dataclass(frozen=True)
class Chains:
    """Stored draws: ``u`` (steps, walkers, p) in sampler coordinates, ``theta`` likewise in parameter
    values, ``sse`` (steps, walkers, C), ``log_prob`` (steps, walkers), per-walker acceptance."""

    u: np.ndarray
    theta: np.ndarray
    sse: np.ndarray
    log_prob: np.ndarray
    acceptance: np.ndarray
    burn_acceptance: np.ndarray
    evaluations: int
    seconds: float

    @property
    def n_draws(self) -> int:
        return self.u.shape[0] * self.u.shape[1]


class _Proposal:
    """Independence proposal: multivariate t about ``mean`` with scale matrix ``cov``."""

    def __init__(self, mean: np.ndarray, cov: np.ndarray) -> None:
        self.dist = stats.multivariate_t(loc=mean, shape=cov * INFLATION**2, df=DF, allow_singular=True)

    def draw(self, n: int, random) -> np.ndarray:
        return np.atleast_2d(self.dist.rvs(size=n, random_state=random)).reshape(n, -1)

    def __call__(self, coords: np.ndarray, random) -> tuple[np.ndarray, np.ndarray]:
        new = self.draw(coords.shape[0], random)
        # log q(x) − log q(x') for the acceptance ratio of an independence sampler
        return new, self.dist.logpdf(coords) - self.dist.logpdf(new)


def _initial(post: Posterior, proposal: _Proposal, walkers: int, random) -> np.ndarray:
    """Proposal draws inside the prior's support, one per walker."""
    out = np.empty((0, proposal.dist.loc.size))
    for _ in range(50):
        x = proposal.draw(4 * walkers, random)
        out = np.vstack([out, x[np.isfinite(post.log_prior(x))]])
        if out.shape[0] >= walkers:
            return out[:walkers]
    raise SimulationError("calibration: the Laplace proposal puts almost no mass inside the prior's support "
                          "(a prior or bound far from the posterior mode)")


def _run(post: Posterior, proposal: _Proposal, start: np.ndarray, steps: int, seed: int,
         progress: Progress, stage: str):
    import emcee

    walkers, ndim = start.shape
    sampler = emcee.EnsembleSampler(walkers, ndim, post.log_prob, vectorize=True,
                                    moves=[emcee.moves.MHMove(proposal)])
    sampler.random_state = np.random.RandomState(seed).get_state()
    progress.start(stage, steps)
    for _ in sampler.sample(start, iterations=steps, skip_initial_state_check=True):
        progress.advance(stage)
    return sampler


def sample_posterior(post: Posterior, fit: LaplaceFit, *, walkers: int, draws: int, burn: int, seed: int,
                     progress: Progress | None = None) -> Chains:
    """``draws`` stored draws (rounded up to whole steps of ``walkers``) after ``burn`` steps."""
    progress = progress or NullProgress()
    t0 = time.perf_counter()
    n0 = post.forward.evaluations
    random = np.random.RandomState(seed)
    proposal = _Proposal(fit.u, fit.cov)
    start = _initial(post, proposal, walkers, random)
    burn_acceptance = np.full(walkers, np.nan)
    if burn > 0:
        t_burn = time.perf_counter()
        sampler = _run(post, proposal, start, burn, seed + 1, progress, "calibration burn-in")
        progress.finish("calibration burn-in", time.perf_counter() - t_burn)
        chain = sampler.get_chain()
        burn_acceptance = sampler.acceptance_fraction
        start = chain[-1]
        tail = chain[burn // 2:].reshape(-1, chain.shape[-1])
        if tail.shape[0] > 5 * chain.shape[-1]:
            proposal = _Proposal(tail.mean(axis=0), np.cov(tail, rowvar=False))
    steps = -(-draws // walkers)
    t_draws = time.perf_counter()
    sampler = _run(post, proposal, start, steps, seed + 2, progress, "calibration draws")
    progress.finish("calibration draws", time.perf_counter() - t_draws)
    u = sampler.get_chain()
    blobs = sampler.get_blobs()
    return Chains(u=u, theta=post.theta(u), sse=np.asarray(blobs, dtype=float),
                  log_prob=sampler.get_log_prob(),
                  acceptance=sampler.acceptance_fraction, burn_acceptance=burn_acceptance,
                  evaluations=post.forward.evaluations - n0, seconds=time.perf_counter() - t0)


def convergence(values: np.ndarray) -> dict[str, np.ndarray]:
    """R-hat (rank-normalised, split), bulk and tail ESS per column of ``values`` (steps, walkers, q),
    the walkers taken as chains (ArviZ)."""
    import warnings

    import arviz as az

    with warnings.catch_warnings():  # ArviZ's shape guess warns when there are more chains than draws
        warnings.filterwarnings("ignore", message="More chains", category=UserWarning)
        ds = az.convert_to_dataset({"x": np.moveaxis(values, 0, 1)})  # (chain, draw, q)
    return {"rhat": np.atleast_1d(az.rhat(ds)["x"].values),
            "ess_bulk": np.atleast_1d(az.ess(ds, method="bulk")["x"].values),
            "ess_tail": np.atleast_1d(az.ess(ds, method="tail")["x"].values)}
