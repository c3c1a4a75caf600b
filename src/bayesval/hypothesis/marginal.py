"""Exact integration of the statistical model: marginal posterior of θ_l and marginal likelihoods.

For the statistical model of §4.4 (Eqs. 4.4, 5.2, 5.3) — θ_l with a uniform prior, nuisance
parameters η either constant or with the family's priors — this module computes

    log m(θ) = log ∫ p(y | θ, η) p(η) dη            (nuisance integrated out),
    log Z(a, b) = log ∫_a^b m(θ) dθ                  (unnormalised evidence of θ ∈ [a, b]),

entirely in log space, so that evidence ratios of 10^±1000 (Eq. 2.8) stay finite.

* θ: adaptive Gauss–Kronrod (7/15 points) on panels seeded at the posterior mode ± powers of two
  of the posterior scale, bisecting the panels whose |Kronrod − Gauss| difference dominates. That
  difference is the (conservative) error estimate of each panel.
* η (0 … a few dimensions): adaptive Gauss–Hermite quadrature (Liu & Pierce 1994) in an
  unbounded parameterisation z of η (log for (0, ∞), logit for (l, u)), centred on the conditional
  mode z*(θ) with the conditional curvature. It is evaluated at two orders; their difference is the
  error estimate of the nuisance integration.

Units: θ and η in the units of the family's parameters (relative differences for θ).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from itertools import product

import numpy as np
from scipy import special

from bayesval.likelihood.base import Family, Parameterisation, Prior

# Gauss–Kronrod 15-point rule with its embedded 7-point Gauss rule (QUADPACK qk15), on [−1, 1].
_XGK = np.array([0.991455371120812639206854697526329, 0.949107912342758524526189684047851,
                 0.864864423359769072789712788640926, 0.741531185599394439863864773280788,
                 0.586087235467691130294144845693013, 0.405845151377397166906606412076961,
                 0.207784955007898467600689403773245, 0.0])
_WGK = np.array([0.022935322010529224963732008058970, 0.063092092629978553290700663189204,
                 0.104790010322250183839876322541518, 0.140653259715525918745189590510238,
                 0.169004726639267902826583426598550, 0.190350578064785409913256402421014,
                 0.204432940075298892414161999234649, 0.209482141084727828012999174891714])
_WG = np.array([0.129484966168869693270611432679082, 0.279705391489276667901467771423780,
                0.381830050505118944950369775488975, 0.417959183673469387755102040816327])
KRONROD_NODES = np.concatenate([-_XGK[:-1], _XGK[::-1]])                 # 15 nodes, ascending
KRONROD_WEIGHTS = np.concatenate([_WGK[:-1], _WGK[::-1]])
CHUNK = 2_000_000                                                         # values per loglike call
_GAUSS_IDX = np.array([1, 3, 5, 7, 9, 11, 13])                           # positions of the 7 Gauss nodes
GAUSS_WEIGHTS = np.concatenate([_WG[:-1], _WG[::-1]])
#: Newton steps in the unbounded nuisance coordinates z below this count as converged. The
#: conditional posterior sd of z is ~1/√n (0.03 at n = 1000); adaptive Gauss–Hermite is insensitive
#: to a centre that far off, and the finite-difference gradient (step 1e-3) is not accurate below it.
NEWTON_TOL = 1e-5


# --------------------------------------------------------------------------------------------
# Unbounded parameterisation of the nuisance parameters
# --------------------------------------------------------------------------------------------
def _to_native(prior: Prior, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """η(z) and log|dη/dz| for a prior's support: logit for (l, u), log for (l, ∞)."""
    lo, hi = float(prior.lower), float(prior.upper)
    if prior.kind == "halfnormal":
        lo, hi = 0.0, np.inf
    if np.isfinite(hi):
        width = hi - lo
        eta = lo + width * special.expit(z)
        logjac = np.log(width) + special.log_expit(z) + special.log_expit(-z)
    else:
        eta = lo + np.exp(z)
        logjac = z
    return eta, logjac


def _to_unbounded(prior: Prior, eta: np.ndarray) -> np.ndarray:
    lo, hi = float(prior.lower), float(prior.upper)
    if prior.kind == "halfnormal":
        lo, hi = 0.0, np.inf
    if np.isfinite(hi):
        return special.logit((eta - lo) / (hi - lo))
    return np.log(eta - lo)


def _prior_centre(prior: Prior) -> float:
    if prior.kind == "halfnormal":
        return float(prior.scale) * 0.6744897501960817   # the median
    if np.isfinite(prior.upper):
        return 0.5 * (prior.lower + prior.upper)
    return prior.lower + 1.0


@dataclass
class StatisticalModel:
    """One dataset's statistical model (§4.4): family, data, constants and nuisance priors."""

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
        #: nuisance integrated out in closed form by the family (then nothing is left for quadrature)
        self.collapsed = self.family.collapsed_nuisance(self.y, self.constants, self.parameterisation) \
            if self.priors else None
        if self.collapsed is not None:
            self.names = []
            self._ll = lambda theta, nuisance=None: self.collapsed.log_marginal(theta)
        else:
            self.names = list(self.priors)
            self._ll = self.family.loglike_function(self.y, self.constants, self.parameterisation)

    @property
    def n_nuisance(self) -> int:
        return len(self.names)

    def log_joint_z(self, theta: np.ndarray, z: np.ndarray) -> np.ndarray:
        """log p(y | θ, η(z)) + log p(η(z)) + log|dη/dz|; ``theta`` (...), ``z`` (..., D)."""
        theta = np.asarray(theta, dtype=float)
        nuisance, extra = {}, np.zeros(np.broadcast_shapes(theta.shape, z.shape[:-1]))
        for i, name in enumerate(self.names):
            prior = self.priors[name]
            eta, logjac = _to_native(prior, z[..., i])
            nuisance[name] = eta
            with np.errstate(all="ignore"):
                extra = extra + prior.logpdf(eta) + logjac
        with np.errstate(all="ignore"):
            ll = self._ll(theta, nuisance)
        out = ll + extra
        return np.where(np.isfinite(out), out, -np.inf)

    def nuisance_from_z(self, z: np.ndarray) -> dict[str, np.ndarray]:
        return {name: _to_native(self.priors[name], z[..., i])[0] for i, name in enumerate(self.names)}


def _newton_step(H: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Saddle-free Newton step −H⁻¹g with |eigenvalues| floored (batched over the first axis)."""
    H = np.where(np.isfinite(H), H, 0.0)
    g = np.where(np.isfinite(g), g, 0.0)
    lam, V = np.linalg.eigh(-0.5 * (H + np.swapaxes(H, 1, 2)))
    lam = np.maximum(np.abs(lam), 1.0)
    return np.einsum("kij,kj->ki", V, np.einsum("kji,kj->ki", V, g) / lam)


def _sqrt_cov(H: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A square root L of (−H)⁻¹ and log|L| (batched); non-concave directions get unit curvature."""
    H = np.where(np.isfinite(H), H, -1.0)
    lam, V = np.linalg.eigh(-0.5 * (H + np.swapaxes(H, 1, 2)))
    lam = np.where(lam > 0, lam, 1.0)
    L = V / np.sqrt(lam)[:, None, :]
    return L, -0.5 * np.sum(np.log(lam), axis=1)


# --------------------------------------------------------------------------------------------
# log m(θ): nuisance integrated out by adaptive Gauss–Hermite quadrature
# --------------------------------------------------------------------------------------------
class MarginalTheta:
    """log m(θ) for a :class:`StatisticalModel`, with warm-started conditional modes.

    ``gh_orders`` are the two Gauss–Hermite orders (per nuisance dimension; default (6, 12) for one
    nuisance parameter, (3, 5) for two); the higher order is the value, the difference between the
    two is the error estimate.
    """

    def __init__(self, model: StatisticalModel, gh_orders: tuple[int, int] | None = None,
                 fd_step: float = 1e-3) -> None:
        self.model = model
        self.D = model.n_nuisance
        if gh_orders is None:       # cost per θ node: order^D evaluations
            gh_orders = {1: (6, 12), 2: (3, 5)}.get(self.D, (2, 3))
        self.h = fd_step
        self.gh = []
        for order in (gh_orders if self.D else ()):
            x, w = np.polynomial.hermite.hermgauss(order)
            nodes = np.array(list(product(x, repeat=self.D))).reshape(-1, self.D)
            logw = np.array([np.sum(np.log(c)) for c in product(w, repeat=self.D)]) if self.D else np.zeros(1)
            self.gh.append((nodes, logw + np.sum(nodes**2, axis=1)))
        self._theta_seen = np.empty(0)
        self._z_seen = np.empty((0, self.D))
        self.n_evals = 0
        if self.D:
            self._z_start = self._initial_z()

    # -- conditional mode z*(θ) --------------------------------------------------------------
    def _f(self, theta, z):
        """log_joint_z, evaluated in chunks so that no temporary exceeds ~``CHUNK`` values."""
        shape = np.broadcast_shapes(np.shape(theta), z.shape[:-1])
        n = int(np.prod(shape))
        self.n_evals += n
        th = np.broadcast_to(theta, shape).reshape(-1)
        zz = np.broadcast_to(z, (*shape, self.D)).reshape(n, self.D)
        rows = max(1, CHUNK // max(self.model.y.size, 1))
        out = np.empty(n)
        for i in range(0, n, rows):
            out[i:i + rows] = self.model.log_joint_z(th[i:i + rows], zz[i:i + rows])
        return out.reshape(shape)

    def _initial_z(self) -> np.ndarray:
        """A starting nuisance point: coordinate grid search at a few θ, from the prior centres."""
        z = np.array([_to_unbounded(p, np.array(_prior_centre(p))) for p in self.model.priors.values()],
                     dtype=float)
        thetas = np.linspace(0.02, 0.98, 25)
        grid = np.linspace(-12.0, 12.0, 49)
        best_val, best_z = -np.inf, z
        zs = np.repeat(z[None, :], thetas.size, axis=0)
        for _ in range(2):
            for d in range(self.D):
                trial = np.repeat(zs[:, None, :], grid.size, axis=1)
                trial[:, :, d] = zs[:, d:d + 1] + grid[None, :]
                vals = self._f(thetas[:, None], trial)
                k = np.argmax(vals, axis=1)
                zs = trial[np.arange(thetas.size), k]
                i = int(np.argmax(vals[np.arange(thetas.size), k]))
                if vals[i, k[i]] > best_val:
                    best_val, best_z = vals[i, k[i]], zs[i].copy()
        return best_z

    def _grad_hess(self, theta, z):
        """Central finite-difference gradient and Hessian of log_joint_z in z (vectorised over θ).

        All 1 + 2D + D(D − 1) stencil points of every θ go to the likelihood in one call: the cost
        of a call is mostly fixed overhead, not the number of rows."""
        K, D, h = theta.size, self.D, self.h
        eye = np.eye(D) * h
        pairs = [(i, j) for i in range(D) for j in range(i + 1, D)]
        offsets = [np.zeros(D)] + [eye[i] for i in range(D)] + [-eye[i] for i in range(D)] \
            + [eye[i] + eye[j] for i, j in pairs] + [-eye[i] - eye[j] for i, j in pairs]
        stencil = z[:, None, :] + np.array(offsets)[None, :, :]            # (K, P, D)
        vals = self._f(theta[:, None], stencil)                             # (K, P)
        f0, fp, fm = vals[:, 0], vals[:, 1:1 + D], vals[:, 1 + D:1 + 2 * D]
        g = (fp - fm) / (2 * h)
        H = np.empty((K, D, D))
        idx = np.arange(D)
        H[:, idx, idx] = (fp - 2 * f0[:, None] + fm) / h**2
        n_p = len(pairs)
        for k, (i, j) in enumerate(pairs):
            fpp, fmm = vals[:, 1 + 2 * D + k], vals[:, 1 + 2 * D + n_p + k]
            H[:, i, j] = H[:, j, i] = (fpp - fp[:, i] - fp[:, j] + 2 * f0 - fm[:, i] - fm[:, j] + fmm) \
                / (2 * h**2)
        return f0, g, H

    def conditional_mode(self, theta: np.ndarray, max_iter: int = 60) -> tuple[np.ndarray, np.ndarray]:
        """z*(θ) and the Hessian there, by damped Newton warm-started from nearby solved θ."""
        theta = np.atleast_1d(np.asarray(theta, dtype=float))
        K, D = theta.size, self.D
        if self._theta_seen.size:
            order = np.argsort(self._theta_seen)
            ts, zs = self._theta_seen[order], self._z_seen[order]
            z = np.stack([np.interp(theta, ts, zs[:, d]) for d in range(D)], axis=-1)
        else:
            z = np.repeat(self._z_start[None, :], K, axis=0)
        H = np.zeros((K, D, D))
        active = np.ones(K, dtype=bool)
        for _ in range(max_iter):
            idx = np.flatnonzero(active)
            if idx.size == 0:
                break
            f0, g, Hs = self._grad_hess(theta[idx], z[idx])
            H[idx] = Hs
            step = _newton_step(Hs, g)
            step = np.clip(step, -4.0, 4.0)
            # backtracking: accept the largest of 1, 1/2, ... 1/64 that increases f
            accepted = np.zeros(idx.size, dtype=bool)
            t = 1.0
            for _ in range(7):
                todo = ~accepted
                if not todo.any():
                    break
                cand = z[idx[todo]] + t * step[todo]
                fc = self._f(theta[idx[todo]], cand)
                good = np.isfinite(fc) & (fc >= f0[todo] - 1e-9)
                sel = np.flatnonzero(todo)[good]
                z[idx[sel]] = cand[good]
                accepted[sel] = True
                t *= 0.5
            converged = (np.max(np.abs(step), axis=1) < NEWTON_TOL) | ~accepted
            active[idx[converged]] = False
        _, _, H = self._grad_hess(theta, z)
        self._theta_seen = np.concatenate([self._theta_seen, theta])
        self._z_seen = np.concatenate([self._z_seen, z])
        return z, H

    # -- log m(θ) -------------------------------------------------------------------------------
    def __call__(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """log m(θ) at the higher Gauss–Hermite order and at the lower one (arrays like θ)."""
        theta = np.atleast_1d(np.asarray(theta, dtype=float))
        if self.D == 0:
            v = self._f(theta, np.zeros((theta.size, 0)))
            return v, v
        z, H = self.conditional_mode(theta)
        L, logdet = _sqrt_cov(H)
        out = []
        for nodes, logw in self.gh:
            pts = z[:, None, :] + np.sqrt(2.0) * np.einsum("kij,mj->kmi", L, nodes)
            vals = self._f(np.broadcast_to(theta[:, None], pts.shape[:2]), pts)
            res = special.logsumexp(vals + logw[None, :], axis=1) + logdet + 0.5 * self.D * np.log(2.0)
            out.append(np.where(np.isfinite(res), res, -np.inf))
        return out[-1], out[0]

    def laplace(self, theta: np.ndarray) -> np.ndarray:
        """Laplace approximation of log m(θ) (cheap; used only to locate the mode and scale)."""
        theta = np.atleast_1d(np.asarray(theta, dtype=float))
        if self.D == 0:
            return self._f(theta, np.zeros((theta.size, 0)))
        z, H = self.conditional_mode(theta)
        _, logdet = _sqrt_cov(H)
        return self._f(theta, z) + logdet + 0.5 * self.D * np.log(2 * np.pi)


# --------------------------------------------------------------------------------------------
# ∫ m(θ) dθ over an interval: adaptive Gauss–Kronrod in log space
# --------------------------------------------------------------------------------------------
@dataclass
class LogIntegral:
    """log ∫_a^b m(θ) dθ with its error estimates (absolute, in natural-log units)."""

    log_value: float
    log_value_low: float          # with the lower Gauss–Hermite order (nuisance error estimate)
    kronrod_error: float          # |Kronrod − Gauss| summed over panels, relative to the value
    panels: np.ndarray            # (P, 2) panel edges
    panel_log_values: np.ndarray  # (P,)
    n_rounds: int

    @property
    def error(self) -> float:
        """Error estimate of ``log_value`` (natural log): quadrature in θ plus in the nuisance."""
        return float(self.kronrod_error + abs(self.log_value - self.log_value_low))


def _panel_nodes(panels: np.ndarray) -> np.ndarray:
    mid = 0.5 * (panels[:, 0] + panels[:, 1])
    half = 0.5 * (panels[:, 1] - panels[:, 0])
    return mid[:, None] + half[:, None] * KRONROD_NODES[None, :]


def _panel_logs(panels, vals, vals_low):
    half = 0.5 * (panels[:, 1] - panels[:, 0])
    lh = np.log(half)
    with np.errstate(divide="ignore"):
        lk = special.logsumexp(vals + np.log(KRONROD_WEIGHTS), axis=1) + lh
        lg = special.logsumexp(vals[:, _GAUSS_IDX] + np.log(GAUSS_WEIGHTS), axis=1) + lh
        lkl = special.logsumexp(vals_low + np.log(KRONROD_WEIGHTS), axis=1) + lh
    return lk, lg, lkl


def integrate_log(logm: MarginalTheta, a: float, b: float, breakpoints=(), rtol: float = 1e-3,
                  max_rounds: int = 80) -> LogIntegral:
    """log ∫_a^b m(θ) dθ by adaptive Gauss–Kronrod with log-space panel sums."""
    edges = np.unique(np.clip(np.concatenate([[a, b], np.asarray(breakpoints, float)]), a, b))
    panels = np.stack([edges[:-1], edges[1:]], axis=1)
    panels = panels[panels[:, 1] > panels[:, 0]]
    vals, vals_low = logm(_panel_nodes(panels).ravel())
    vals, vals_low = vals.reshape(-1, 15), vals_low.reshape(-1, 15)
    lk, lg, lkl = _panel_logs(panels, vals, vals_low)
    rounds = 0
    while True:
        total = special.logsumexp(lk)
        if not np.isfinite(total):
            break
        with np.errstate(over="ignore", invalid="ignore"):
            rel = np.exp(lk - total) * np.abs(np.expm1(np.nan_to_num(lg - lk, nan=0.0, neginf=-50.0)))
        rel = np.nan_to_num(rel, nan=1.0)
        if rel.sum() < rtol or rounds >= max_rounds:
            break
        worst = (rel > max(rtol / (4 * len(rel)), 0.05 * rel.max()))
        if not worst.any():
            break
        split = panels[worst]
        mid = 0.5 * (split[:, 0] + split[:, 1])
        new = np.concatenate([np.stack([split[:, 0], mid], 1), np.stack([mid, split[:, 1]], 1)])
        nv, nvl = logm(_panel_nodes(new).ravel())
        nk, ng, nkl = _panel_logs(new, nv.reshape(-1, 15), nvl.reshape(-1, 15))
        keep = ~worst
        panels = np.concatenate([panels[keep], new])
        lk, lg, lkl = (np.concatenate([lk[keep], nk]), np.concatenate([lg[keep], ng]),
                       np.concatenate([lkl[keep], nkl]))
        order = np.argsort(panels[:, 0])
        panels, lk, lg, lkl = panels[order], lk[order], lg[order], lkl[order]
        rounds += 1
    total = float(special.logsumexp(lk))
    with np.errstate(over="ignore", invalid="ignore"):
        rel = np.exp(lk - total) * np.abs(np.expm1(np.nan_to_num(lg - lk, nan=0.0, neginf=-50.0)))
    return LogIntegral(total, float(special.logsumexp(lkl)), float(np.nan_to_num(rel, nan=1.0).sum()),
                       panels, lk, rounds)


# --------------------------------------------------------------------------------------------
# Posterior mode and scale of θ, used to seed the panels
# --------------------------------------------------------------------------------------------
def mode_and_scale(logm: MarginalTheta, lower: float = 0.0, upper: float = 1.0) -> tuple[float, float]:
    """Approximate mode of m(θ) on [lower, upper] and the posterior scale there (1/√curvature)."""
    grid = np.linspace(lower, upper, 33)
    v = logm.laplace(grid)
    k = int(np.argmax(v))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    # shrink the bracket around the best point, 17 points at a time (factor 8 per round)
    for _ in range(3):
        g = np.linspace(lo, hi, 17)
        gv = logm.laplace(g)
        k = int(np.argmax(gv))
        lo, hi = g[max(k - 1, 0)], g[min(k + 1, g.size - 1)]
        if hi - lo < 1e-7:
            break
    mode = float(g[k])
    h = max((hi - lo), 1e-10)
    pts = np.clip(np.array([mode - h, mode, mode + h]), lower, upper)
    pv = logm.laplace(pts)
    d2 = (pv[0] - 2 * pv[1] + pv[2]) / max(((pts[2] - pts[0]) / 2) ** 2, 1e-300)
    if np.isfinite(d2) and d2 < 0:
        scale = float(1.0 / np.sqrt(-d2))
    else:
        scale = float(hi - lo)
    return mode, float(np.clip(scale, 1e-9, upper - lower))


def seed_breakpoints(mode: float, scale: float) -> np.ndarray:
    """Panel edges at mode ± scale·4^k (k = 0 … 8): fine near the mode, coarse in the tails."""
    steps = scale * 4.0 ** np.arange(0, 9)
    return np.concatenate([[mode], mode - steps, mode + steps])


# --------------------------------------------------------------------------------------------
# Marginal posterior of θ on a grid (for HDI, P(θ ≤ ε | y) and iid draws)
# --------------------------------------------------------------------------------------------
@dataclass
class GridPosterior:
    """Normalised marginal posterior density of θ on a fine grid over its bulk."""

    theta: np.ndarray
    density: np.ndarray
    cdf: np.ndarray

    def draws(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """iid draws by inverse-CDF interpolation."""
        u = rng.random(n)
        return np.interp(u, self.cdf, self.theta)

    def hdi(self, prob: float) -> tuple[float, float]:
        """Highest-density interval: the level set {p ≥ c} holding ``prob`` (bisection on c; the
        crossings are interpolated linearly and the mass read off the CDF). One interval, spanning
        the level set (exact for unimodal posteriors, as in the thesis)."""
        x, p, F = self.theta, self.density, self.cdf

        def interval(c):
            idx = np.flatnonzero(p >= c)
            i0, i1 = idx[0], idx[-1]
            L = x[0] if i0 == 0 else x[i0 - 1] + (c - p[i0 - 1]) / (p[i0] - p[i0 - 1]) * (x[i0] - x[i0 - 1])
            U = x[-1] if i1 == x.size - 1 else \
                x[i1] + (p[i1] - c) / (p[i1] - p[i1 + 1]) * (x[i1 + 1] - x[i1])
            return L, U, np.interp(U, x, F) - np.interp(L, x, F)

        lo, hi = 0.0, float(p.max())
        for _ in range(100):
            c = 0.5 * (lo + hi)
            if interval(c)[2] >= prob:
                lo = c
            else:
                hi = c
        L, U, _ = interval(lo)
        return float(L), float(U)


def grid_posterior(logm: MarginalTheta, panels: np.ndarray, panel_logs: np.ndarray,
                   n_grid: int = 1601, tail: float = 1e-13) -> GridPosterior:
    """Tabulate the normalised posterior of θ over the panels holding all but ``tail`` of the mass."""
    order = np.argsort(panels[:, 0])
    panels, panel_logs = panels[order], panel_logs[order]
    w = np.exp(panel_logs - special.logsumexp(panel_logs))
    c = np.cumsum(w)
    i0 = int(np.searchsorted(c, tail))
    i1 = int(min(np.searchsorted(c, 1 - tail), len(c) - 1))
    lo, hi = panels[i0, 0], panels[i1, 1]
    for _ in range(2):   # second pass: the same number of points over the bulk found by the first
        theta = np.linspace(lo, hi, n_grid)
        v, _ = logm(theta)
        dens = np.exp(v - np.max(v))
        cdf = np.concatenate([[0.0], np.cumsum(0.5 * (dens[1:] + dens[:-1]) * np.diff(theta))])
        dens /= cdf[-1]
        cdf /= cdf[-1]
        j0 = max(int(np.searchsorted(cdf, tail)) - 1, 0)
        j1 = min(int(np.searchsorted(cdf, 1 - tail)) + 1, n_grid - 1)
        lo, hi = theta[j0], theta[j1]
    return GridPosterior(theta, dens, cdf)


# --------------------------------------------------------------------------------------------
# The two restricted integrals of one dataset, cached (PE and MC on the same data share them)
# --------------------------------------------------------------------------------------------
@dataclass
class SplitEvidence:
    """∫_0^ε m(θ) dθ and ∫_ε^1 m(θ) dθ for one dataset, with the objects that produced them."""

    model: StatisticalModel
    logm: MarginalTheta
    h0: LogIntegral
    h1: LogIntegral
    mode: float
    scale: float

    @property
    def log_p_h0(self) -> float:
        """ln P(θ ≤ ε | y) under θ ~ U(0, 1)."""
        return float(self.h0.log_value - np.logaddexp(self.h0.log_value, self.h1.log_value))

    def grid(self, n_grid: int = 1601) -> GridPosterior:
        return grid_posterior(self.logm, np.concatenate([self.h0.panels, self.h1.panels]),
                              np.concatenate([self.h0.panel_log_values, self.h1.panel_log_values]), n_grid)


_MODEL_CACHE: dict[tuple, tuple[StatisticalModel, MarginalTheta, float, float]] = {}
_SPLIT_CACHE: dict[tuple, SplitEvidence] = {}
_CACHE_SIZE = 64


def _remember(cache: dict, key, value) -> None:
    if len(cache) >= _CACHE_SIZE:
        cache.pop(next(iter(cache)))
    cache[key] = value


def split_evidence(family: Family, y: np.ndarray, eps: float,
                   parameterisation: Parameterisation = "location", rtol: float = 1e-3) -> SplitEvidence:
    """Integrate m(θ) over [0, ε] and [ε, 1] (cached by family, data, ε and parameterisation; the
    marginal m(θ), its mode and scale are shared between values of ε)."""
    y = np.ascontiguousarray(y, dtype=float)
    data_key = (id(family), family.name, parameterisation, y.size, hash(y.tobytes()))
    key = (*data_key, float(eps), float(rtol))
    hit = _SPLIT_CACHE.get(key)
    if hit is not None:
        return hit
    if data_key not in _MODEL_CACHE:
        model = StatisticalModel(family, y, parameterisation)
        logm = MarginalTheta(model)
        _remember(_MODEL_CACHE, data_key, (model, logm, *mode_and_scale(logm)))
    model, logm, mode, scale = _MODEL_CACHE[data_key]
    bp = np.concatenate([seed_breakpoints(mode, scale), [eps]])
    h0 = integrate_log(logm, 0.0, eps, bp, rtol=rtol)
    h1 = integrate_log(logm, eps, 1.0, bp, rtol=rtol)
    out = SplitEvidence(model, logm, h0, h1, mode, scale)
    _remember(_SPLIT_CACHE, key, out)
    return out


def combine_integrals(parts: list[LogIntegral]) -> LogIntegral:
    """∫ over the union of adjacent intervals from the integrals over each: log values add in log
    space; the relative θ-quadrature errors add weighted by each part's share of the total."""
    logs = np.array([p.log_value for p in parts])
    total = float(special.logsumexp(logs)) if parts else -np.inf
    with np.errstate(over="ignore", invalid="ignore"):
        share = np.exp(logs - total) if np.isfinite(total) else np.zeros(len(parts))
    return LogIntegral(
        log_value=total,
        log_value_low=float(special.logsumexp([p.log_value_low for p in parts])) if parts else -np.inf,
        kronrod_error=float(np.nansum(share * np.array([p.kronrod_error for p in parts]))),
        panels=np.concatenate([p.panels for p in parts]) if parts else np.empty((0, 2)),
        panel_log_values=np.concatenate([p.panel_log_values for p in parts]) if parts else np.empty(0),
        n_rounds=int(sum(p.n_rounds for p in parts)),
    )


def split_evidence_scan(family: Family, y: np.ndarray, eps_values,
                        parameterisation: Parameterisation = "location",
                        rtol: float = 1e-3) -> list[SplitEvidence]:
    """:func:`split_evidence` at every ε of ``eps_values`` (ascending, duplicates dropped) from one
    pass over [0, 1].

    m(θ) is integrated once over each segment between consecutive ε (each segment to ``rtol`` of
    its own value, so every sum of segments meets ``rtol`` too); the split at ε_k sums the segments
    below and above it. The mode of m(θ) is integrated once, not once per ε: the ε scan of the
    report costs about as much as two values of ε instead of one per value.
    """
    y = np.ascontiguousarray(y, dtype=float)
    eps = np.asarray(sorted({float(e) for e in eps_values}), dtype=float)
    if eps.size == 0 or eps[0] <= 0.0 or eps[-1] >= 1.0:
        raise ValueError(f"eps values must lie in (0, 1), got {eps_values!r}")
    data_key = (id(family), family.name, parameterisation, y.size, hash(y.tobytes()))
    if data_key not in _MODEL_CACHE:
        model = StatisticalModel(family, y, parameterisation)
        logm = MarginalTheta(model)
        _remember(_MODEL_CACHE, data_key, (model, logm, *mode_and_scale(logm)))
    model, logm, mode, scale = _MODEL_CACHE[data_key]
    edges = np.concatenate([[0.0], eps, [1.0]])
    bp = np.concatenate([seed_breakpoints(mode, scale), eps])
    segments = [integrate_log(logm, a, b, bp, rtol=rtol) for a, b in zip(edges[:-1], edges[1:], strict=True)]
    return [SplitEvidence(model, logm, combine_integrals(segments[:k]), combine_integrals(segments[k:]),
                          mode, scale) for k in range(1, eps.size + 1)]


# --------------------------------------------------------------------------------------------
# Tabulated marginal posterior of θ for families with nuisance parameters (PE without sampling)
# --------------------------------------------------------------------------------------------
#: at most this many nuisance parameters are integrated by quadrature (cost: order^D per θ node)
MAX_QUADRATURE_NUISANCE = 3


@dataclass
class TabulatedPosterior:
    """Marginal posterior of θ from log m(θ) at a few nodes, interpolated by a cubic spline in log
    space, with the conditional nuisance mode z*(θ) and covariance Σ(θ) = (−∇²_z log p)⁻¹ there.

    ``grid`` holds the normalised density on a fine grid (HDI and inverse-CDF draws);
    ``grid_low`` the same from the lower Gauss–Hermite order; ``grid_coarse`` from every other
    node. Their HDI differences are the error estimate of the HDI bounds (:meth:`hdi_error`).
    """

    nodes: np.ndarray             # (K,) θ nodes
    log_m: np.ndarray             # (K,) log m(θ) at the higher Gauss–Hermite order
    z_mode: np.ndarray            # (K, D) z*(θ)
    cov: np.ndarray               # (K, D, D) conditional covariance of z at z*(θ)
    grid: GridPosterior
    grid_low: GridPosterior
    grid_coarse: GridPosterior

    def hdi_error(self, prob: float) -> tuple[float, float]:
        """Error estimate of the HDI bounds: |Δ| against the lower Gauss–Hermite order plus |Δ|
        against the spline through every other node (conservative: the spline error falls like h⁴)."""
        ref = np.array(self.grid.hdi(prob))
        low = np.abs(np.array(self.grid_low.hdi(prob)) - ref)
        coarse = np.abs(np.array(self.grid_coarse.hdi(prob)) - ref)
        err = low + coarse
        return float(err[0]), float(err[1])

    def log_density(self, theta: np.ndarray) -> np.ndarray:
        """Log of the normalised tabulated density at ``theta`` (−∞ outside the tabulated range)."""
        g = self.grid
        with np.errstate(divide="ignore"):
            out = np.log(np.interp(theta, g.theta, g.density, left=0.0, right=0.0))
        return out

    def conditional(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """z*(θ) and a Cholesky factor of Σ(θ), linearly interpolated between the nodes."""
        theta = np.asarray(theta, dtype=float)
        D = self.z_mode.shape[1]
        z = np.stack([np.interp(theta, self.nodes, self.z_mode[:, d]) for d in range(D)], axis=-1)
        cov = np.empty((theta.size, D, D))
        for i in range(D):
            for j in range(D):
                cov[:, i, j] = np.interp(theta, self.nodes, self.cov[:, i, j])
        return z, np.linalg.cholesky(cov + 1e-12 * np.eye(D))


def _grid_from_spline(x: np.ndarray, logv: np.ndarray, n_grid: int) -> GridPosterior:
    from scipy.interpolate import CubicSpline

    spline = CubicSpline(x, logv - np.max(logv))
    theta = np.linspace(x[0], x[-1], n_grid)
    dens = np.exp(np.minimum(spline(theta), 50.0))
    cdf = np.concatenate([[0.0], np.cumsum(0.5 * (dens[1:] + dens[:-1]) * np.diff(theta))])
    return GridPosterior(theta, dens / cdf[-1], cdf / cdf[-1])


def _finite_range(logm: MarginalTheta, lo: float, hi: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Laplace log m(θ) on ``n`` nodes over [lo, hi] shrunk to where it is finite (the edges of the
    support found by bisection); returns the nodes and the values."""
    x = np.linspace(lo, hi, n)
    v = logm.laplace(x)
    ok = np.isfinite(v)
    if ok.all() or not ok.any():
        return x, v
    i0, i1 = int(np.flatnonzero(ok)[0]), int(np.flatnonzero(ok)[-1])
    a, b = x[i0], x[i1]
    if i0 > 0:                          # edge between x[i0-1] (−∞) and x[i0] (finite)
        bad, good = x[i0 - 1], x[i0]
        for _ in range(30):
            mid = 0.5 * (bad + good)
            bad, good = (bad, mid) if np.isfinite(logm.laplace(np.array([mid]))[0]) else (mid, good)
        a = good
    if i1 < n - 1:
        good, bad = x[i1], x[i1 + 1]
        for _ in range(30):
            mid = 0.5 * (bad + good)
            good, bad = (mid, bad) if np.isfinite(logm.laplace(np.array([mid]))[0]) else (good, mid)
        b = good
    x = np.linspace(a, b, n)
    return x, logm.laplace(x)


def tabulate_posterior(split: SplitEvidence, n_nodes: int = 65, n_grid: int = 2001,
                       tail: float = 1e-10) -> TabulatedPosterior:
    """Tabulate the marginal posterior of θ on ``n_nodes`` equispaced nodes over its bulk, cached
    per :class:`SplitEvidence`. The bulk (all but ``tail`` of the mass on each side, within the
    support) is located on the evidence panels with the Laplace approximation of log m(θ); the
    nodes then carry the adaptive Gauss–Hermite values used for the model comparison.

    An odd ``n_nodes`` keeps both ends in the every-other-node spline of the error estimate.
    """
    hit = _TABLE_CACHE.get(id(split))
    if hit is not None and hit[0] is split:
        return hit[1]
    logm = split.logm
    panels = np.concatenate([split.h0.panels, split.h1.panels])
    plogs = np.concatenate([split.h0.panel_log_values, split.h1.panel_log_values])
    order = np.argsort(panels[:, 0])
    panels, plogs = panels[order], plogs[order]
    c = np.cumsum(np.exp(plogs - special.logsumexp(plogs)))
    i0 = int(np.searchsorted(c, tail))
    i1 = int(min(np.searchsorted(c, 1 - tail), len(c) - 1))
    x, v = _finite_range(logm, float(panels[i0, 0]), float(panels[i1, 1]), 33)
    for _ in range(2):                   # bulk of the Laplace approximation, with a margin
        rough = _grid_from_spline(x[np.isfinite(v)], v[np.isfinite(v)], n_grid)
        j0 = max(int(np.searchsorted(rough.cdf, 0.01 * tail)) - 1, 0)
        j1 = min(int(np.searchsorted(rough.cdf, 1 - 0.01 * tail)) + 1, n_grid - 1)
        x = np.linspace(rough.theta[j0], rough.theta[j1], 33)
        v = logm.laplace(x)
    n_nodes = n_nodes + (1 - n_nodes % 2)
    x = np.linspace(x[0], x[-1], n_nodes)
    v, v_low = logm(x)
    if not np.all(np.isfinite(v)):
        raise ValueError("log m(θ) is not finite over the posterior bulk")
    D = logm.D
    if D:
        z, H = logm.conditional_mode(x)
        L, _ = _sqrt_cov(H)
        cov = np.einsum("kij,klj->kil", L, L)
    else:
        z, cov = np.zeros((x.size, 0)), np.zeros((x.size, 0, 0))
    table = TabulatedPosterior(x, v, z, cov, _grid_from_spline(x, v, n_grid),
                               _grid_from_spline(x, v_low, n_grid),
                               _grid_from_spline(x[::2], v[::2], n_grid))
    _remember(_TABLE_CACHE, id(split), (split, table))
    return table


_TABLE_CACHE: dict[int, tuple[SplitEvidence, TabulatedPosterior]] = {}


# --------------------------------------------------------------------------------------------
# Joint posterior draws (θ, η): inverse CDF for θ, Gaussian η | θ, sampling-importance-resampling
# --------------------------------------------------------------------------------------------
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


def joint_draws(split: SplitEvidence, table: TabulatedPosterior, n: int, rng: np.random.Generator,
                n_proposals: int | None = None, proposal_scale: float = 1.0) -> JointDraws:
    """``n`` draws of (θ, η) from the joint posterior by sampling-importance-resampling (Rubin 1988).

    Proposal: θ ~ the tabulated marginal posterior (inverse CDF); z | θ ~ N(z*(θ),
    proposal_scale²·Σ(θ)) in the unbounded parameterisation z of η. Weights
    w ∝ p(y | θ, η(z)) p(η(z)) |dη/dz| / (q(θ) q(z | θ)) are exact-joint / proposal; ``n`` draws are
    resampled systematically. ``ess`` = (Σw)²/Σw² (Kish) measures how well the proposal fits.
    """
    logm, model = split.logm, split.model
    m = int(n_proposals or 2 * n)
    theta = table.grid.draws(m, rng)
    D = logm.D
    if D == 0:  # θ's posterior is exact; a collapsed nuisance is drawn exactly given θ
        nuisance = model.collapsed.sample(theta[:n], rng) if model.collapsed is not None else {}
        return JointDraws(theta[:n], nuisance, float(n), n, 1.0 / n)   # iid: ESS = n
    z0, chol = table.conditional(theta)
    chol = chol * proposal_scale
    xi = rng.standard_normal((m, D))
    z = z0 + np.einsum("kij,kj->ki", chol, xi)
    logdet = np.sum(np.log(np.abs(np.diagonal(chol, axis1=1, axis2=2))), axis=1)
    log_q = -0.5 * np.sum(xi**2, axis=1) - logdet - 0.5 * D * np.log(2 * np.pi) + table.log_density(theta)
    log_f = logm._f(theta, z)
    logw = np.where(np.isfinite(log_f), log_f - log_q, -np.inf)
    w = np.exp(logw - np.max(logw))
    w /= w.sum()
    ess = float(1.0 / np.sum(w**2))
    # systematic resampling: one uniform, n evenly spaced points through the weight CDF
    pos = (rng.random() + np.arange(n)) / n
    idx = np.minimum(np.searchsorted(np.cumsum(w), pos), m - 1)
    rng.shuffle(idx)
    nuisance = model.nuisance_from_z(z[idx])
    return JointDraws(theta[idx], nuisance, ess, m, float(w.max()))
