"""The calibration posterior, its mode and Laplace approximation, and the plain least-squares fit.

Likelihood (``docs/calibration.md``): the reference's channel c at the compared points, y_c (N
points), is the abstract model's prediction f_c(θ) plus independent Gaussian errors of one scale σ_c
per channel, y_c − f_c(θ) ~ N(0, σ_c²). The scales are estimated too, with a conjugate prior
σ_c² ~ InvGamma(α, β_c), α = 1, β_c = (10⁻³ · rms(y_c))² (weak: it only keeps the posterior proper
where the abstract model reproduces the reference exactly). Integrating σ_c out gives

    log p(y | θ) = Σ_c −(α + N/2) · log(β_c + SSE_c(θ)/2) + const,   SSE_c = ||y_c − f_c(θ)||²,

and σ_c² | θ, y ~ InvGamma(α + N/2, β_c + SSE_c/2), from which each posterior draw of θ gets its σ.

Coordinates: the sampler works in u = log θ for positive parameters and u = θ for the load
sensitivities k (whose support is the interval where every coefficient of the data stays > 0,
:meth:`CalibrationData.k_bounds`); the log-density in u includes the Jacobian Σ log θ.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares, minimize_scalar

from bayesval.calibration.data import CalibrationData
from bayesval.calibration.design import Parameter
from bayesval.calibration.forward import ForwardModel
from bayesval.errors import SimulationError

#: shape α of the inverse-gamma prior of σ_c², and its scale as a fraction of the channel's rms
NOISE_ALPHA = 1.0
NOISE_FLOOR = 1e-3
#: finite-difference step in u (relative for log-parameters)
FD_STEP = 1e-5


class Posterior:
    """log p(u | y) up to a constant, vectorised over parameter sets (rows of ``U``)."""

    def __init__(self, forward: ForwardModel, data: CalibrationData, parameters: tuple[Parameter, ...]):
        self.forward = forward
        self.parameters = parameters
        self.y = data.observed  # (C, N)
        n = self.y.shape[1]
        rms = np.sqrt(np.mean(self.y ** 2, axis=1))
        self.rms = np.where(rms > 0, rms, 1.0)
        self.a = NOISE_ALPHA + 0.5 * n
        self.b = (NOISE_FLOOR * self.rms) ** 2
        self.positive = np.array([p.positive for p in parameters])
        kb = data.k_bounds()
        lo, hi = np.zeros(len(parameters)), np.full(len(parameters), np.inf)
        for j, p in enumerate(parameters):
            if not p.positive:
                lo[j] = max(kb[m][0] for m in p.members)
                hi[j] = min(kb[m][1] for m in p.members)
        self.lower, self.upper = lo, hi  # open support in θ
        modes = [self._prior_mode(j) for j in range(len(parameters))]
        self._prior_argmin = np.array([m[0] for m in modes])
        self._prior_min = np.array([m[1] for m in modes])

    # -- coordinates
    def theta(self, u: np.ndarray) -> np.ndarray:
        u = np.asarray(u, dtype=float)
        return np.where(self.positive, np.exp(np.where(self.positive, u, 0.0)), u)

    def u(self, theta: np.ndarray) -> np.ndarray:
        theta = np.asarray(theta, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(self.positive, np.log(np.where(self.positive, theta, 1.0)), theta)

    def u_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Support in u, shrunk by a hair so that a bounded optimiser never reaches a zero coefficient."""
        with np.errstate(invalid="ignore"):
            lo = np.where(self.positive | ~np.isfinite(self.lower), -np.inf,
                          self.lower + 1e-6 * (1.0 + np.abs(self.lower)))
            hi = np.where(self.positive | ~np.isfinite(self.upper), np.inf,
                          self.upper - 1e-6 * (1.0 + np.abs(self.upper)))
        return lo, hi

    # -- prior
    def _nlp(self, j: int, u: float | np.ndarray) -> np.ndarray:
        """−log prior density of parameter j in u (with the Jacobian for log-parameters)."""
        p = self.parameters[j]
        u = np.asarray(u, dtype=float)
        if p.positive:
            return -(p.prior.logpdf(np.exp(u)) + u)
        return -p.prior.logpdf(u)

    def _prior_mode(self, j: int) -> tuple[float, float]:
        """(argmin, min) of :meth:`_nlp`, the prior's mode in u (for the pseudo-residuals of the mode fit)."""
        p = self.parameters[j]
        u0 = float(np.log(p.start)) if p.positive else p.start
        res = minimize_scalar(lambda x: float(self._nlp(j, x)), bracket=(u0 - 0.5, u0 + 0.5))
        if not np.isfinite(res.fun) or res.fun > self._nlp(j, u0):
            return u0, float(self._nlp(j, u0))
        return float(res.x), float(res.fun)

    def log_prior(self, U: np.ndarray) -> np.ndarray:
        U = np.atleast_2d(U)
        theta = self.theta(U)
        inside = np.all((theta > self.lower) & (theta < self.upper), axis=1) & np.all(np.isfinite(U), axis=1)
        out = np.full(U.shape[0], -np.inf)
        if inside.any():
            out[inside] = -sum(self._nlp(j, U[inside, j]) for j in range(U.shape[1]))
        return out

    # -- likelihood
    def sse(self, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(SSE (m, C), predictions (C, m, N)); NaN rows where a run failed."""
        pred = self.forward(self.theta(np.atleast_2d(U)))
        r = pred - self.y[:, None, :]
        return np.einsum("cmn,cmn->mc", r, r), pred

    def log_likelihood(self, sse: np.ndarray) -> np.ndarray:
        ll = -np.sum(self.a * np.log(self.b + 0.5 * sse), axis=-1)
        return np.where(np.isfinite(ll), ll, -np.inf)

    def log_prob(self, U: np.ndarray) -> np.ndarray:
        """(m, 1 + C): log posterior density and, as emcee blobs, the SSE per channel."""
        U = np.atleast_2d(U)
        lp = self.log_prior(U)
        sse = np.full((U.shape[0], self.y.shape[0]), np.inf)
        ok = np.isfinite(lp)
        if ok.any():
            sse[ok] = self.sse(U[ok])[0]
            lp[ok] = lp[ok] + self.log_likelihood(sse[ok])
        return np.column_stack([lp, sse])

    def noise_draws(self, sse: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """σ_c (…, C) drawn from σ_c² | θ, y ~ InvGamma(a, β_c + SSE_c/2) for each row of ``sse``."""
        return np.sqrt((self.b + 0.5 * sse) / rng.gamma(self.a, 1.0, size=sse.shape))

    # -- mode fit helpers
    def prior_residuals(self, u: np.ndarray) -> np.ndarray:
        """ρ_j with ρ_j²/2 = −log p_j(u_j) − min: the prior as pseudo-observations."""
        d = np.array([float(self._nlp(j, u[j])) for j in range(u.size)]) - self._prior_min
        return np.sign(u - self._prior_argmin) * np.sqrt(2.0 * np.maximum(d, 0.0))

    def prior_curvature(self, u: np.ndarray) -> np.ndarray:
        """d²(−log p_j)/du_j² at ``u`` (central differences)."""
        h = 1e-4
        nlp = self._nlp
        return np.array([float((nlp(j, u[j] + h) - 2 * nlp(j, u[j]) + nlp(j, u[j] - h)) / h**2)
                         for j in range(u.size)])


@dataclass(frozen=True)
class LaplaceFit:
    """The posterior mode in u, the Laplace covariance there, and its cost."""

    u: np.ndarray
    theta: np.ndarray
    cov: np.ndarray
    sse: np.ndarray
    log_prob: float
    evaluations: int
    iterations: int
    seconds: float


def jacobian(post: Posterior, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(predictions (C, N) at u, d predictions / du (C, N, p)) by forward differences, in one batched
    run of p + 1 parameter sets."""
    p = u.size
    lo, hi = post.u_bounds()
    h = np.where(u + FD_STEP < hi, FD_STEP, -FD_STEP)
    U = np.vstack([u, u + np.diag(h)])
    pred = post.forward(post.theta(U))  # (C, p + 1, N)
    f0 = pred[:, 0, :]
    J = (pred[:, 1:, :] - f0[:, None, :]) / h[None, :, None]
    return f0, J.transpose(0, 2, 1).reshape(f0.shape[0], f0.shape[1], p)


def fit_mode(post: Posterior, start: np.ndarray | None = None, *, max_outer: int = 10) -> LaplaceFit:
    """Posterior mode by iteratively reweighted least squares (``scipy.optimize.least_squares``): at
    fixed weights W_c = a / (β_c + SSE_c/2) the objective ½ Σ W_c SSE_c + ½ Σ ρ_j² majorises −log p
    (log is concave), so each outer step descends; then the Laplace covariance
    (Σ_c W_c J_cᵀJ_c − a/(β_c + SSE_c/2)² g_c g_cᵀ + prior curvature)⁻¹ with g_c = J_cᵀ r_c."""
    t0 = time.perf_counter()
    n0 = post.forward.evaluations
    u = post.u(np.array([p.start for p in post.parameters])) if start is None else np.asarray(start, float)
    lo, hi = post.u_bounds()
    u = np.clip(u, lo, hi)
    memo: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

    def at(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = x.tobytes()
        if key not in memo:
            memo.clear()
            memo[key] = jacobian(post, x)
        return memo[key]

    sse = post.sse(u)[0][0]
    if not np.all(np.isfinite(sse)):
        raise SimulationError("calibration: the abstract model fails at the [vehicle] values it starts from")
    iterations = 0
    prev = -np.inf
    for _ in range(max_outer):
        w = np.sqrt(post.a / (post.b + 0.5 * sse))

        def fun(x: np.ndarray, w=w) -> np.ndarray:
            f0, _ = at(x)
            r = (f0 - post.y) * w[:, None]
            return np.concatenate([np.nan_to_num(r.ravel(), nan=1e6), post.prior_residuals(x)])

        def jac(x: np.ndarray, w=w) -> np.ndarray:
            _, J = at(x)
            Jd = (J * w[:, None, None]).reshape(-1, x.size)
            hh = 1e-6
            Jp = np.stack([(post.prior_residuals(x + hh * e) - post.prior_residuals(x - hh * e)) / (2 * hh)
                           for e in np.eye(x.size)], axis=1)
            return np.vstack([np.nan_to_num(Jd), Jp])

        sol = least_squares(fun, u, jac=jac, bounds=(lo, hi), method="trf", x_scale="jac",
                            ftol=1e-10, xtol=1e-10, gtol=1e-10, max_nfev=50)
        iterations += int(sol.nfev)
        u = sol.x
        sse = np.einsum("cn,cn->c", at(u)[0] - post.y, at(u)[0] - post.y)
        lp = float(post.log_prior(u[None])[0] + post.log_likelihood(sse))
        if abs(lp - prev) < 1e-8 * max(1.0, abs(lp)):
            break
        prev = lp
    f0, J = at(u)
    r = f0 - post.y
    denom = post.b + 0.5 * sse
    H = np.einsum("cnp,cnq,c->pq", J, J, post.a / denom)
    g = np.einsum("cnp,cn->cp", J, r)
    H_full = H - np.einsum("cp,cq,c->pq", g, g, post.a / denom**2)
    curv = np.diag(post.prior_curvature(u))
    cov = None
    for Hc in (H_full + curv, H + curv):
        vals, vecs = np.linalg.eigh(0.5 * (Hc + Hc.T))
        if vals.min() > 0:
            cov = (vecs / vals) @ vecs.T
            break
    if cov is None:  # not even the prior makes it definite (an improper flat prior): regularise
        vals, vecs = np.linalg.eigh(0.5 * (H + curv + (H + curv).T))
        vals = np.maximum(vals, 1e-12 * max(vals.max(), 1.0))
        cov = (vecs / vals) @ vecs.T
    lp = float(post.log_prior(u[None])[0] + post.log_likelihood(sse))
    return LaplaceFit(u=u, theta=post.theta(u), cov=cov, sse=sse, log_prob=lp,
                      evaluations=post.forward.evaluations - n0, iterations=iterations,
                      seconds=time.perf_counter() - t0)


@dataclass(frozen=True)
class LeastSquaresFit:
    """A plain least-squares fit: θ minimising Σ_c SSE_c / rms_c² (no priors, no error model)."""

    theta: np.ndarray
    sse: np.ndarray
    evaluations: int
    seconds: float
    success: bool
    message: str


def least_squares_fit(post: Posterior, start: np.ndarray | None = None) -> LeastSquaresFit:
    """The yardstick of the benchmark: ``scipy.optimize.least_squares`` of the same parameters on the
    same data, residuals scaled by each channel's rms, the same batched forward-difference Jacobian,
    positivity and k bounds only."""
    t0 = time.perf_counter()
    n0 = post.forward.evaluations
    theta0 = np.array([p.start for p in post.parameters]) if start is None else np.asarray(start, float)
    lo_u, hi_u = post.u_bounds()  # the k's support shrunk by a hair; positive parameters above 0
    lo = np.where(post.positive, 1e-6 * np.abs(theta0), lo_u)
    hi = np.where(post.positive, np.inf, hi_u)
    scale = post.rms[:, None]

    def pred_jac(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        h = FD_STEP * np.maximum(np.abs(x), 1.0)
        h = np.where(x + h < hi, h, -h)
        pred = post.forward(np.vstack([x, x + np.diag(h)]))
        f0 = pred[:, 0, :]
        J = (pred[:, 1:, :] - f0[:, None, :]) / h[None, :, None]
        return f0, J

    def fun(x: np.ndarray) -> np.ndarray:
        return np.nan_to_num(((post.forward(x[None])[:, 0, :] - post.y) / scale).ravel(), nan=1e6)

    def jac(x: np.ndarray) -> np.ndarray:
        _, J = pred_jac(x)
        return np.nan_to_num((J / scale[:, :, None]).transpose(0, 2, 1).reshape(-1, x.size))

    sol = least_squares(fun, np.clip(theta0, lo, hi), jac=jac, bounds=(lo, hi), method="trf", x_scale="jac")
    r = post.forward(sol.x[None])[:, 0, :] - post.y
    return LeastSquaresFit(theta=sol.x, sse=np.einsum("cn,cn->c", r, r),
                           evaluations=post.forward.evaluations - n0, seconds=time.perf_counter() - t0,
                           success=bool(sol.success), message=str(sol.message))
