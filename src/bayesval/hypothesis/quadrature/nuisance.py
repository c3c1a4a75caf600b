"""log m(θ) = log ∫ p(y | θ, η) p(η) dη: the nuisance parameters integrated out at each θ.

Two rules, both in the unbounded coordinates z of :mod:`.transforms`:

* **Gauss–Hermite** (adaptive GH, Liu & Pierce 1994): a product rule centred on the conditional
  mode z*(θ), scaled by the conditional curvature. Its order is raised node by node until two
  successive orders agree within ``tol``; their difference is the node's error estimate. Exact for
  a Gaussian conditional posterior, cheap (order^D evaluations), and blind to what lies beyond its
  outermost nodes.
* **Adaptive (nested) cubature**, for the nodes where the GH orders do not agree — typically a
  nuisance posterior piled against a prior bound (asymmetric-Laplace κ → 50, skew-normal α → ±20)
  or stretched along a ridge, whose tails GH cannot reach: the coordinate with the widest
  conditional spread is integrated over ℝ by the trapezoid rule after a sinh map (step halving
  until two steps agree to ``rtol``; the range widened until both ends are negligible), the others
  at each of its nodes by Gauss–Hermite around *their own* conditional mode, so the rule follows
  a curved ridge. Error: the step-halving difference of the outer rule plus the weighted GH
  differences of the inner one.

Both return, per node, the value, a second ("low") estimate and the error estimate in nats.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bayesval.hypothesis.quadrature.rules import gauss_hermite_product, integrate_sinh_batched, logsumexp
from bayesval.hypothesis.quadrature.transforms import StatisticalModel

#: Newton steps in z below this count as converged. The conditional posterior sd of z is ~1/√n
#: (0.03 at n = 1000); adaptive Gauss–Hermite is insensitive to a centre that far off, and the
#: finite-difference gradient (step 1e-3) is not accurate below it.
NEWTON_TOL = 1e-5
#: two successive Gauss–Hermite orders agreeing within this (nats) accept a node
GH_TOL = 1e-4
#: relative accuracy of the adaptive nuisance cubature
ADAPTIVE_RTOL = 3e-4
#: a Newton step gaining less than this (relative to |log p|) ends the search: a flat ridge, where
#: the exact centre does not matter (the GH orders then disagree and the adaptive rule takes over)
FLAT_GAIN = 1e-12
#: Newton tolerance for the inner modes of the adaptive rule (GH is insensitive to this offset)
INNER_TOL = 1e-4
#: Newton iterations for the inner modes: the rows that have not converged by then lie in the far
#: tails of the outer coordinate (a GH rule off its centre there shows in the GH order difference)
INNER_ITER = 8
#: default Gauss–Hermite order sequences, by number of nuisance parameters (cost: order^D per node)
GH_ORDERS = {1: (6, 12, 24), 2: (3, 5, 7, 9), 3: (2, 3, 4)}
#: inner Gauss–Hermite orders of the adaptive rule, by number of inner dimensions
INNER_ORDERS = {1: (4, 6), 2: (3, 5)}
_KEY_STRIDE = 1e7                     # > the span of the standardised outer coordinate


@dataclass
class NodeValues:
    """log m at a set of θ nodes: value, a second estimate, error (nats), whether it is final."""

    value: np.ndarray
    low: np.ndarray
    error: np.ndarray
    final: np.ndarray          # bool: converged GH orders, or the adaptive rule (nothing better left)
    base: np.ndarray           # the lowest Gauss–Hermite order (smooth in θ: corrections are relative to it)
    z: np.ndarray              # (K, D) conditional mode z*(θ)
    hess: np.ndarray           # (K, D, D) Hessian of the log integrand in z at z*(θ)


def _newton_step(H: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Saddle-free Newton step −H⁻¹g with |eigenvalues| floored (batched over the first axis)."""
    H = np.where(np.isfinite(H), H, 0.0)
    g = np.where(np.isfinite(g), g, 0.0)
    lam, V = np.linalg.eigh(-0.5 * (H + np.swapaxes(H, 1, 2)))
    lam = np.maximum(np.abs(lam), 1.0)
    return np.einsum("kij,kj->ki", V, np.einsum("kji,kj->ki", V, g) / lam)


def sqrt_cov(H: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A square root L of (−H)⁻¹ and log|L| (batched); non-concave directions get unit curvature."""
    H = np.where(np.isfinite(H), H, -1.0)
    lam, V = np.linalg.eigh(-0.5 * (H + np.swapaxes(H, 1, 2)))
    lam = np.where(lam > 0, lam, 1.0)
    L = V / np.sqrt(lam)[:, None, :]
    return L, -0.5 * np.sum(np.log(lam), axis=1)


class NuisanceIntegral:
    """log m(θ) for a :class:`StatisticalModel` (D = 0 … 3 nuisance dimensions in quadrature),
    with conditional modes warm-started from the θ already solved."""

    def __init__(self, model: StatisticalModel, gh_orders: tuple[int, ...] | None = None,
                 fd_step: float = 1e-3, tol: float = GH_TOL) -> None:
        self.model = model
        self.D = model.n_nuisance
        self.orders = tuple(gh_orders or GH_ORDERS.get(self.D, (2, 3)))
        self.h = fd_step
        self.tol = tol
        self._theta_seen = np.empty(0)
        self._z_seen = np.empty((0, self.D))
        self.n_adaptive = 0
        if self.D:
            self._z_start = self._initial_z()

    @property
    def n_evals(self) -> int:
        return self.model.n_evals

    def _f(self, theta, z):
        return self.model.log_joint(theta, z)

    # -- conditional modes ---------------------------------------------------------------------
    def _initial_z(self) -> np.ndarray:
        """A starting nuisance point: coordinate grid search at a few θ, from the prior centres."""
        z = self.model.start_z()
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

    def _grad_hess(self, theta, z, free):
        """Central finite-difference gradient and Hessian in the coordinates ``free`` of z (the
        others held), vectorised over rows: all stencil points go to the likelihood in one call."""
        K, D, h = theta.size, len(free), self.h
        eye = np.zeros((D, self.D))
        eye[np.arange(D), free] = h
        pairs = [(i, j) for i in range(D) for j in range(i + 1, D)]
        offsets = [np.zeros(self.D)] + [eye[i] for i in range(D)] + [-eye[i] for i in range(D)] \
            + [eye[i] + eye[j] for i, j in pairs] + [-eye[i] - eye[j] for i, j in pairs]
        stencil = z[:, None, :] + np.array(offsets)[None, :, :]
        vals = self._f(theta[:, None], stencil)
        f0, fp, fm = vals[:, 0], vals[:, 1:1 + D], vals[:, 1 + D:1 + 2 * D]
        with np.errstate(invalid="ignore"):
            g = (fp - fm) / (2 * h)
            H = np.empty((K, D, D))
            idx = np.arange(D)
            H[:, idx, idx] = (fp - 2 * f0[:, None] + fm) / h**2
            n_p = len(pairs)
            for k, (i, j) in enumerate(pairs):
                fpp, fmm = vals[:, 1 + 2 * D + k], vals[:, 1 + 2 * D + n_p + k]
                H[:, i, j] = H[:, j, i] = (fpp - fp[:, i] - fp[:, j] + 2 * f0 - fm[:, i] - fm[:, j]
                                           + fmm) / (2 * h**2)
        return f0, g, H

    def maximise(self, theta: np.ndarray, z: np.ndarray, free=None, max_iter: int = 60,
                 tol: float = NEWTON_TOL) -> tuple[np.ndarray, np.ndarray]:
        """Damped Newton from ``z`` in the coordinates ``free`` (default all), batched over θ;
        returns the maximiser and the Hessian (in ``free``) there.

        The finite-difference stencil is evaluated at the candidate point itself: an accepted step
        (the usual case) then costs one likelihood call and gives the next gradient and Hessian;
        a rejected one backtracks through 1/2 … 1/64."""
        free = list(range(self.D)) if free is None else list(free)
        z = np.array(z, dtype=float)
        K = theta.size
        f0, g, H = self._grad_hess(theta, z, free)
        fresh = np.ones(K, dtype=bool)            # g, H belong to the current z
        active = np.isfinite(f0)
        for _ in range(max_iter):
            stale = np.flatnonzero(active & ~fresh)
            if stale.size:
                f0[stale], g[stale], H[stale] = self._grad_hess(theta[stale], z[stale], free)
                fresh[stale] = True
            idx = np.flatnonzero(active)
            if idx.size == 0:
                break
            step = np.clip(_newton_step(H[idx], g[idx]), -4.0, 4.0)
            small = np.max(np.abs(step), axis=1) < tol
            active[idx[small]] = False                # converged: z stays where H was taken
            idx, step = idx[~small], step[~small]
            if idx.size == 0:
                break
            cand = z[idx].copy()
            cand[:, free] += step
            fc, gc, Hc = self._grad_hess(theta[idx], cand, free)
            good = np.isfinite(fc) & (fc >= f0[idx] - 1e-9)
            gain = np.where(good, fc - f0[idx], 0.0)
            take = idx[good]
            z[take], f0[take], g[take], H[take] = cand[good], fc[good], gc[good], Hc[good]
            flat = good & (gain < FLAT_GAIN * np.maximum(1.0, np.abs(fc)))
            active[idx[flat]] = False                 # a flat ridge: the exact centre does not matter
            back = idx[~good]
            t = 0.5
            while back.size and t >= 1.0 / 64:        # backtracking on the rejected steps
                cand = z[back].copy()
                cand[:, free] += t * step[~good][np.isin(idx[~good], back)]
                fc = self._f(theta[back], cand)
                ok = np.isfinite(fc) & (fc >= f0[back] - 1e-9)
                tiny = ok & (fc - f0[back] < FLAT_GAIN * np.maximum(1.0, np.abs(fc)))
                z[back[ok]], f0[back[ok]] = cand[ok], fc[ok]
                fresh[back[ok]] = False
                active[back[tiny]] = False
                back = back[~ok]
                t *= 0.5
            active[back] = False                      # no step up from here
        stale = np.flatnonzero(~fresh)
        if stale.size:
            _, _, H[stale] = self._grad_hess(theta[stale], z[stale], free)
        return z, H

    def conditional_mode(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """z*(θ) and the Hessian there, warm-started from the nearest θ already solved."""
        theta = np.atleast_1d(np.asarray(theta, dtype=float))
        if self._theta_seen.size:
            order = np.argsort(self._theta_seen)
            ts, zs = self._theta_seen[order], self._z_seen[order]
            z = np.stack([np.interp(theta, ts, zs[:, d]) for d in range(self.D)], axis=-1)
        else:
            z = np.repeat(self._z_start[None, :], theta.size, axis=0)
        z, H = self.maximise(theta, z)
        self._theta_seen = np.concatenate([self._theta_seen, theta])
        self._z_seen = np.concatenate([self._z_seen, z])
        return z, H

    def laplace(self, theta: np.ndarray) -> np.ndarray:
        """Laplace approximation of log m(θ) (cheap; used to locate the mode and scale of θ)."""
        theta = np.atleast_1d(np.asarray(theta, dtype=float))
        if self.D == 0:
            return self._f(theta, np.zeros((theta.size, 0)))
        z, H = self.conditional_mode(theta)
        _, logdet = sqrt_cov(H)
        return self._f(theta, z) + logdet + 0.5 * self.D * np.log(2 * np.pi)

    # -- Gauss–Hermite, order raised until two successive orders agree ---------------------------
    def _gh(self, theta, z, L, logdet, order, dim):
        nodes, logw = gauss_hermite_product(order, dim)
        pts = z[:, None, :] + np.sqrt(2.0) * np.einsum("kij,mj->kmi", L, nodes)
        vals = self._f(np.broadcast_to(theta[:, None], pts.shape[:2]), pts)
        with np.errstate(invalid="ignore"):
            res = logsumexp(vals + logw[None, :], axis=1) + logdet + 0.5 * dim * np.log(2.0)
        return np.where(np.isfinite(res), res, -np.inf)

    def gauss_hermite(self, theta: np.ndarray) -> NodeValues:
        """log m(θ) by adaptive Gauss–Hermite at the first two orders of ``orders`` (the first pass
        at every node; :meth:`raise_order` continues the sequence where it matters)."""
        theta = np.atleast_1d(np.asarray(theta, dtype=float))
        K = theta.size
        if self.D == 0:
            v = self._f(theta, np.zeros((K, 0)))
            return NodeValues(v, v, np.zeros(K), np.ones(K, bool), v, np.zeros((K, 0)), np.zeros((K, 0, 0)))
        z, H = self.conditional_mode(theta)
        base = self._gh_orders(theta, z, H, self.orders[:1])[0]
        value, low, err, final = self._continue(theta, z, H, base, self.orders[1:2])
        return NodeValues(value, low, err, final, base, z, H)

    def raise_order(self, theta: np.ndarray, z: np.ndarray, H: np.ndarray,
                    value: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Continue the Gauss–Hermite sequence past its second order at nodes whose value at that
        order is ``value``: (value, low, error, converged)."""
        return self._continue(np.atleast_1d(theta), z, H, value, self.orders[2:])

    def _gh_orders(self, theta, z, H, orders):
        L, logdet = sqrt_cov(H)
        return [self._gh(theta, z, L, logdet, n, self.D) for n in orders]

    def _continue(self, theta, z, H, value, orders):
        """Raise the order through ``orders`` from ``value`` until two successive orders agree."""
        K = theta.size
        value = np.array(value, dtype=float)
        low = np.full(K, np.nan)
        final = np.zeros(K, dtype=bool)
        L, logdet = sqrt_cov(H)
        for order in orders:
            todo = np.flatnonzero(~final)
            if todo.size == 0:
                break
            new = self._gh(theta[todo], z[todo], L[todo], logdet[todo], order, self.D)
            low[todo], value[todo] = value[todo], new
            with np.errstate(invalid="ignore"):
                agree = np.abs(new - low[todo]) <= self.tol
            final[todo[agree | ~np.isfinite(new)]] = True
        with np.errstate(invalid="ignore"):
            err = np.where(np.isfinite(value) & np.isfinite(low), np.abs(value - low), 0.0)
        return value, np.where(np.isfinite(low), low, value), err, final

    # -- adaptive nested cubature ----------------------------------------------------------------
    def adaptive(self, theta: np.ndarray, z: np.ndarray, H: np.ndarray,
                 rtol: float = ADAPTIVE_RTOL) -> NodeValues:
        """log m(θ) by adaptive Gauss–Kronrod over the widest nuisance coordinate, Gauss–Hermite
        over the others around their conditional mode at each of its nodes (see module doc)."""
        theta = np.atleast_1d(np.asarray(theta, dtype=float))
        K, D = theta.size, self.D
        self.n_adaptive += K
        L, _ = sqrt_cov(H)
        cov = np.einsum("kij,klj->kil", L, L)
        outer = np.argmax(np.diagonal(cov, axis1=1, axis2=2), axis=1)          # (K,)
        sd = np.sqrt(cov[np.arange(K), outer, outer])
        slope = cov[np.arange(K), :, outer] / (sd**2)[:, None]                  # (K, D) regression on z_o
        centre = z[np.arange(K), outer]
        inner_orders = INNER_ORDERS.get(D - 1, (3, 4))
        # inner modes already solved, keyed by owner and standardised outer coordinate (warm starts)
        solved_key, solved_res = np.empty(0), np.empty((0, D))
        solved_hess = np.empty((0, max(D - 1, 0), max(D - 1, 0)))

        def log_inner(owner: np.ndarray, t: np.ndarray):
            nonlocal solved_key, solved_res, solved_hess
            # start: the linear prediction along the conditional regression on z_o, corrected by the
            # residual of the nearest inner modes already solved for the same θ
            lin = z[owner] + slope[owner] * (t - centre[owner])[:, None]
            zz = lin.copy()
            key = owner * _KEY_STRIDE + (t - centre[owner]) / sd[owner]
            between = np.zeros(t.size, dtype=bool)
            if solved_key.size:
                order = np.argsort(solved_key)
                ks = solved_key[order]
                zz += np.stack([np.interp(key, ks, solved_res[order, d]) for d in range(D)], axis=-1)
                # a node between two solved nodes of its θ: their mode and curvature interpolate
                j = np.searchsorted(ks, key)
                inside = (j > 0) & (j < ks.size)
                jl, jr = np.clip(j - 1, 0, ks.size - 1), np.clip(j, 0, ks.size - 1)
                between = inside & (np.floor(ks[jl] / _KEY_STRIDE + 0.5) == owner) \
                    & (np.floor(ks[jr] / _KEY_STRIDE + 0.5) == owner)
            o = outer[owner]
            zz[np.arange(t.size), o] = t
            if D == 1:
                return self._f(theta[owner], zz), np.zeros(t.size)
            val, err = np.empty(t.size), np.empty(t.size)
            hess = np.empty((t.size, D - 1, D - 1))
            for k in np.unique(o):                # same inner coordinates: one batched solve
                rows = np.flatnonzero(o == k)
                free = [d for d in range(D) if d != k]
                solve = rows[~between[rows]]
                if solve.size:
                    zz[solve], hess[solve] = self.maximise(theta[owner[solve]], zz[solve], free=free,
                                                           max_iter=INNER_ITER, tol=INNER_TOL)
                near = rows[between[rows]]
                if near.size:
                    hs = solved_hess[order]
                    for a in range(D - 1):
                        for b in range(D - 1):
                            hess[near, a, b] = np.interp(key[near], ks, hs[:, a, b])
                Li, logdet = sqrt_cov(hess[rows])
                full = np.zeros((rows.size, D, D - 1))
                full[:, free, :] = Li
                v = [self._gh(theta[owner[rows]], zz[rows], full, logdet, n, D - 1) for n in inner_orders]
                val[rows] = v[-1]
                with np.errstate(invalid="ignore"):
                    err[rows] = np.where(np.isfinite(v[-1]) & np.isfinite(v[0]), np.abs(v[-1] - v[0]), 0.0)
            ok = np.isfinite(val) & ~between
            solved_key = np.concatenate([solved_key, key[ok]])
            solved_res = np.concatenate([solved_res, (zz - lin)[ok]])
            solved_hess = np.concatenate([solved_hess, hess[ok]])
            return val, err

        value, rel, low = integrate_sinh_batched(log_inner, centre, sd, rtol)
        err = np.where(np.isfinite(value), np.log1p(np.minimum(rel, 1e300)), 0.0)
        return NodeValues(value, np.where(np.isfinite(low), low, value), err, np.ones(K, bool), value, z, H)
