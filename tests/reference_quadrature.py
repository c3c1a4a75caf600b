"""Independent dense quadratures of the statistical model of §4.4, for the tests only.

Written from the densities alone (none of bayesval's quadrature code): the nuisance parameters are
integrated in their native coordinates by dense tensor rules, θ by Gauss–Legendre on the intervals
between consecutive data points (where the Laplace likelihoods have their kinks) inside the region
that holds the mass. Slow (seconds) but simple enough to trust.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import special

GL_THETA = np.polynomial.legendre.leggauss(6)


def _gl(edges: np.ndarray, nodes_weights=GL_THETA) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and weights of a composite Gauss–Legendre rule on consecutive ``edges``."""
    x, w = nodes_weights
    a, b = edges[:-1], edges[1:]
    mid, half = 0.5 * (a + b), 0.5 * (b - a)
    return (mid[:, None] + half[:, None] * x).ravel(), (half[:, None] * w).ravel()


# ------------------------------------------------------------------------------------------------
# asymmetric Laplace: ln L = n ln(b/(κ + 1/κ)) − b(κ S₊(μ) + S₋(μ)/κ), b ~ HalfNormal(s), κ ~ U(0, K)
# ------------------------------------------------------------------------------------------------
def _al_kappa_integrand(n, s_plus, s_minus, kap, b_scale, kappa_upper):
    """log ∫ L p(b) db · p(κ) for arrays of (S₊, S₋) (M, 1) and κ (M, K): b = e^u, 25-point
    trapezoid over ±12 sd of the Gamma-shaped conditional (spectrally accurate)."""
    A = kap * s_plus + s_minus / kap
    du = np.linspace(-12.0, 12.0, 25) / math.sqrt(n + 1.0)
    u = np.log((n + 1.0) / A)[..., None] + du
    b = np.exp(u)
    log_pb = 0.5 * math.log(2 / math.pi) - math.log(b_scale) - 0.5 * (b / b_scale) ** 2
    lb = special.logsumexp((n + 1) * u - b * A[..., None] + log_pb, axis=-1) + math.log(du[1] - du[0])
    return lb - n * np.log(kap + 1 / kap) - math.log(kappa_upper)


def al_log_m(y: np.ndarray, mu: np.ndarray, b_scale: float, kappa_upper: float = 50.0,
             chunk: int = 500, n_scan: int = 241) -> np.ndarray:
    """log m(μ) = log ∫∫ L(μ, b, κ) p(b) p(κ) db dκ.

    κ: a geometric scan of (10⁻⁴, K] locates, for each μ, the window where the integrand is within
    45 nats of its maximum; composite Gauss–Legendre (12 panels × 8) on that window.
    """
    y = np.sort(np.asarray(y, dtype=float))
    n = y.size
    csum = np.concatenate([[0.0], np.cumsum(y)])
    mu = np.atleast_1d(np.asarray(mu, dtype=float))
    k = np.searchsorted(y, mu)
    s_minus = k * mu - csum[k]
    s_plus = (csum[-1] - csum[k]) - (n - k) * mu
    coarse = np.geomspace(1e-4, kappa_upper, n_scan)
    x8, w8 = np.polynomial.legendre.leggauss(8)
    t = (np.arange(12)[:, None] + 0.5 * (x8[None, :] + 1.0)).ravel() / 12.0        # in (0, 1)
    wt = np.tile(w8 / 24.0, 12)
    out = np.empty(mu.size)
    for c0 in range(0, mu.size, chunk):
        sl = slice(c0, c0 + chunk)
        sp, sm = s_plus[sl, None], s_minus[sl, None]
        v = _al_kappa_integrand(n, sp, sm, np.broadcast_to(coarse, (sp.shape[0], coarse.size)), b_scale,
                                kappa_upper)
        keep = v > v.max(axis=1, keepdims=True) - 45.0
        first = np.maximum(np.argmax(keep, axis=1) - 1, 0)
        last = np.minimum(coarse.size - 1 - np.argmax(keep[:, ::-1], axis=1) + 1, coarse.size - 1)
        lo, hi = np.log(coarse[first]), np.log(coarse[last])          # window in log κ
        logk = lo[:, None] + (hi - lo)[:, None] * t[None, :]
        kap = np.exp(logk)
        f = _al_kappa_integrand(n, sp, sm, kap, b_scale, kappa_upper) + logk       # dκ = κ d log κ
        out[sl] = special.logsumexp(f + np.log(wt)[None, :], axis=1) + np.log(hi - lo)
    return out


def _windows(log_m, a: float, b: float, drop: float = 60.0, n_coarse: int = 801):
    """[a, b] cut down to where log m is within ``drop`` nats of its maximum (two scans, the second
    over the window of the first)."""
    for _ in range(2):
        x = np.linspace(a, b, n_coarse)
        v = log_m(x)
        keep = np.flatnonzero(v > np.max(v) - drop)
        a, b = float(x[max(keep[0] - 1, 0)]), float(x[min(keep[-1] + 1, x.size - 1)])
    return a, b


def log_integral(log_m, y: np.ndarray, a: float, b: float, pieces: int = 200, n_coarse: int = 801) -> float:
    """log ∫_a^b m(θ) dθ: Gauss–Legendre between the data points (kinks) inside the mass window,
    with the window also cut into ``pieces`` equal parts (the window located on ``n_coarse`` points)."""
    lo, hi = _windows(log_m, a, b, n_coarse=n_coarse)
    edges = np.unique(np.concatenate([np.linspace(lo, hi, pieces + 1), y[(y > lo) & (y < hi)]]))
    x, w = _gl(edges)
    return float(special.logsumexp(log_m(x) + np.log(w)))


def posterior_mean(log_m, y: np.ndarray, a: float = 0.0, b: float = 1.0, pieces: int = 200) -> float:
    """E[θ | y] on [a, b]: Gauss–Legendre between the data points inside the mass window."""
    lo, hi = _windows(log_m, a, b)
    edges = np.unique(np.concatenate([np.linspace(lo, hi, pieces + 1), y[(y > lo) & (y < hi)]]))
    x, w = _gl(edges)
    v = log_m(x)
    p = np.exp(v - v.max()) * w
    return float(np.sum(x * p) / np.sum(p))


def log10_bf01(log_m, y: np.ndarray, eps: float, n_coarse: int = 801) -> float:
    """log10 B01 (Eq. 2.8) with θ ~ U(0, ε) under H0 and U(ε, 1) under H1."""
    z0 = log_integral(log_m, y, 0.0, eps, n_coarse=n_coarse)
    z1 = log_integral(log_m, y, eps, 1.0, n_coarse=n_coarse)
    return ((z0 - math.log(eps)) - (z1 - math.log1p(-eps))) / math.log(10.0)


def posterior_grid(log_m, y: np.ndarray, a: float = 0.0, b: float = 1.0, per_piece: int = 24,
                   pieces: int = 2000) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """θ, normalised density and CDF on a fine grid over the posterior's mass window, with grid
    points at every data point inside it (cumulative trapezoid: the CDF is exact for the grid)."""
    lo, hi = _windows(log_m, a, b, drop=40.0)
    edges = np.unique(np.concatenate([np.linspace(lo, hi, pieces + 1), y[(y > lo) & (y < hi)]]))
    t = np.linspace(0.0, 1.0, per_piece + 1)[:-1]
    x = np.concatenate([(edges[:-1, None] + np.diff(edges)[:, None] * t[None, :]).ravel(), [edges[-1]]])
    v = log_m(x)
    d = np.exp(v - v.max())
    cdf = np.concatenate([[0.0], np.cumsum(0.5 * (d[1:] + d[:-1]) * np.diff(x))])
    return x, d / cdf[-1], cdf / cdf[-1]


def shortest(x: np.ndarray, cdf: np.ndarray, prob: float) -> tuple[float, float]:
    """Shortest [x_i, U] with F(U) − F(x_i) = prob, U by linear interpolation of the CDF (brute
    force over the grid points x_i; the CDF is strictly increasing where the density is positive)."""
    ok = cdf + prob <= cdf[-1]
    upper = np.interp(cdf[ok] + prob, cdf, x)
    k = int(np.argmin(upper - x[ok]))
    return float(x[ok][k]), float(upper[k])


# ------------------------------------------------------------------------------------------------
# skew normal: ln L = Σ [ln 2 − ln σ + ln φ(z) + ln Φ(α z)], z = (y − μ)/σ; σ ~ HalfNormal(s), α ~ U(−A, A)
# ------------------------------------------------------------------------------------------------
def _sn_loglike(y: np.ndarray, mu: float, sigma: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """Σ_i log f(y_i | μ, σ, α) for σ, α broadcast (direct formula, O(n) per value)."""
    z = (y[None, :] - mu) / sigma.reshape(-1, 1)
    ll = np.log(2.0) - np.log(sigma.reshape(-1, 1)) - 0.5 * z**2 - 0.5 * math.log(2 * math.pi) \
        + special.log_ndtr(alpha.reshape(-1, 1) * z)
    return ll.sum(axis=1).reshape(np.shape(sigma))


def sn_log_m(y: np.ndarray, mu: np.ndarray, sigma_scale: float, alpha_bound: float = 20.0) -> np.ndarray:
    """log m(μ) = log ∫∫ L(μ, σ, α) p(σ) p(α) dσ dα.

    α: a 21-point scan of [−A, A] locates the window within 45 nats of the maximum (the window
    reaches the bound when the posterior piles there), then composite Gauss–Legendre (24 × 4) on it
    (48 panels change log m by < 1e-6);
    σ: for each α, the maximum of the integrand in ln σ (a 17-point scan, then two parabolic
    refinements), and a 33-point trapezoid rule over ±8 conditional sd around it (spectrally
    accurate for a smooth peak).
    """
    y = np.asarray(y, dtype=float)
    sd = float(np.std(y))
    x4, w4 = np.polynomial.legendre.leggauss(4)
    t = (np.arange(24)[:, None] + 0.5 * (x4[None, :] + 1.0)).ravel() / 24.0
    wt = np.tile(w4 / 48.0, 24)
    log_scan = np.linspace(math.log(1e-3 * sd), math.log(100 * sd), 17)

    def log_integrand(m, log_s, alpha):
        s = np.exp(log_s)
        lp = 0.5 * math.log(2 / math.pi) - math.log(sigma_scale) - 0.5 * (s / sigma_scale) ** 2
        ll = _sn_loglike(y, m, s.ravel(), np.broadcast_to(alpha, s.shape).ravel()).reshape(s.shape)
        return ll + lp + log_s

    def vertex(x, f):
        """Vertex of the parabola through three points (rows), x (rows, 3) equally spaced."""
        h = x[:, 1] - x[:, 0]
        d = f[:, 0] - 2 * f[:, 1] + f[:, 2]
        return x[:, 1] + np.where(d < 0, 0.5 * h * (f[:, 0] - f[:, 2]) / np.where(d < 0, d, -1.0), 0.0), d

    def over_sigma(m, alpha):          # log ∫ L p(σ) dσ for each α
        A = alpha[:, None]
        v = log_integrand(m, np.broadcast_to(log_scan, (alpha.size, log_scan.size)), A)
        k = np.clip(np.argmax(v, axis=1), 1, log_scan.size - 2)
        r = np.arange(alpha.size)
        c, _ = vertex(log_scan[np.stack([k - 1, k, k + 1], 1)], v[r[:, None], np.stack([k - 1, k, k + 1], 1)])
        for step in (0.05, 0.01):
            x = c[:, None] + np.array([-step, 0.0, step])[None, :]
            c, d = vertex(x, log_integrand(m, x, A))
        width = np.where(d < 0, np.sqrt(-(0.01 ** 2) / np.where(d < 0, d, -1.0)), 1.0 / math.sqrt(2 * y.size))
        lu = c[:, None] + width[:, None] * np.linspace(-8.0, 8.0, 33)[None, :]
        v = log_integrand(m, lu, A)
        return special.logsumexp(v, axis=1) + np.log(width * 0.5)

    out = np.empty(np.size(mu))
    for i, m in enumerate(np.atleast_1d(mu)):
        scan = np.linspace(-alpha_bound, alpha_bound, 21)
        v = over_sigma(m, scan)
        keep = np.flatnonzero(v > v.max() - 45.0)
        lo, hi = scan[max(keep[0] - 1, 0)], scan[min(keep[-1] + 1, scan.size - 1)]
        a = lo + (hi - lo) * t
        out[i] = special.logsumexp(over_sigma(m, a) + np.log(wt)) + math.log(hi - lo) \
            - math.log(2 * alpha_bound)
    return out


def smooth_log10_bf01(log_m, eps: float, windows, pieces: int = 8) -> float:
    """log10 B01 for a log m(θ) without kinks, by Gauss–Legendre (6 nodes) on ``pieces`` parts of a
    window inside each hypothesis that holds its mass, given by the caller as (a, b), (a, b, end) or
    (a, b, "m", c): with ``end`` ("a" or "b") the parts shrink geometrically towards that end, where
    the mass of a far hypothesis hugs ε; with "m", towards c from both sides (a peak at c). The
    integrand at the window's open ends must be negligible (checked)."""
    g = (np.geomspace(1.0, 1e4, pieces + 1) - 1.0) / (1e4 - 1.0)             # 0 … 1, dense at 0
    logs = []
    for w, bounds in zip(windows, ((0.0, eps), (eps, 1.0)), strict=True):
        a, b = w[0], w[1]
        if len(w) == 2:
            edges = np.linspace(a, b, pieces + 1)
        elif w[2] == "m":
            c = w[3]
            edges = np.unique(np.concatenate([c - (c - a) * g, c + (b - c) * g]))
        else:
            edges = a + (b - a) * (1.0 - g[::-1] if w[2] == "b" else g)
        x, wts = _gl(edges)
        v = log_m(x)
        for end, fixed in ((a, bounds[0]), (b, bounds[1])):
            if end != fixed:
                assert log_m(np.array([end]))[0] < v.max() - 30.0, (end, "window does not hold the mass")
        logs.append(float(special.logsumexp(v + np.log(wts))))
    return ((logs[0] - math.log(eps)) - (logs[1] - math.log1p(-eps))) / math.log(10.0)


def unimodal_hdi(log_m, y: np.ndarray, a: float, b: float, prob: float, pieces: int = 200,
                 fine: int = 2001) -> tuple[float, float]:
    """The shortest interval holding ``prob`` of a unimodal posterior on [a, b].

    Masses of the pieces between the data points (Gauss–Legendre); around each bound of a rough
    interval, ``fine`` points over five pieces with the trapezoid CDF rescaled to those masses; then
    L = a if the density falls from a (mode on the prior bound), else the root of p(L) = p(U(L))
    with U(L) = F⁻¹(F(L) + prob) — the condition of a shortest interval, well conditioned where
    minimising the width is not.
    """
    lo, hi = _windows(log_m, a, b, drop=40.0)
    edges = np.unique(np.concatenate([np.linspace(lo, hi, pieces + 1), y[(y > lo) & (y < hi)]]))
    x, w = _gl(edges)
    v = log_m(x)
    top = v.max()
    mass = (np.exp(v - top) * w).reshape(-1, GL_THETA[0].size).sum(axis=1)
    cum = np.concatenate([[0.0], np.cumsum(mass)]) / mass.sum()
    mass = mass / mass.sum()

    def window(k0: int, k1: int):
        k0, k1 = max(k0, 0), min(k1, edges.size - 1)
        parts = []
        for k in range(k0, k1):
            t = np.linspace(edges[k], edges[k + 1], max(fine // max(k1 - k0, 1), 8))
            d = np.exp(log_m(t) - top)
            c = np.concatenate([[0.0], np.cumsum(0.5 * (d[1:] + d[:-1]) * np.diff(t))])
            s = mass[k] / c[-1] if c[-1] > 0 else 0.0
            parts.append((t, d * s, cum[k] + c * s))
        t, d, c = (np.concatenate(p) for p in zip(*parts, strict=True))
        return t, d, c

    # rough interval from the piece masses, then the fine windows around its bounds
    xs, cs = edges, cum
    i = np.flatnonzero(cs + prob <= 1.0)
    ups = np.interp(cs[i] + prob, cs, xs)
    k = int(np.argmin(ups - xs[i]))
    kl = int(i[k])
    ku = int(np.searchsorted(edges, ups[k]) - 1)
    tl, dl, cl = window(kl - 2, kl + 3)
    tu, du, cu = window(ku - 2, ku + 3)
    upper = np.interp(cl + prob, cu, tu)
    g = dl - np.interp(upper, tu, du)
    if kl == 0 and lo == a and g[0] >= 0:        # the interval cannot reach below the prior bound a
        return float(tl[0]), float(upper[0])
    j = np.flatnonzero((g[:-1] < 0) & (g[1:] >= 0))
    assert j.size, "no crossing p(L) = p(U) in the window"
    j = int(j[0])
    f = -g[j] / (g[j + 1] - g[j])
    L = tl[j] + f * (tl[j + 1] - tl[j])
    return float(L), float(np.interp(np.interp(L, tl, cl) + prob, cu, tu))


# ------------------------------------------------------------------------------------------------
# exponentially modified normal: N(μ, σ²) + Exp(mean ν); σ, ν ~ HalfNormal(s)
# ------------------------------------------------------------------------------------------------
def emg_loglike(y: np.ndarray, mu: float, sigma: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """Σ_i log f(y_i | μ, σ, ν) in a form without cancellation: with z = (y − μ)/σ and
    t = (σ/ν − z)/√2, log f = −log(2ν) + log erfcx(t) − z²/2 for t ≥ 0 (erfc(t) = erfcx(t)e^{−t²}
    cancels the exponent σ²/(2ν²) − zσ/ν exactly), the direct form for t < 0."""
    s = sigma.reshape(-1, 1)
    v = nu.reshape(-1, 1)
    z = (y[None, :] - mu) / s
    t = (s / v - z) / math.sqrt(2.0)
    with np.errstate(over="ignore", invalid="ignore"):
        stable = np.log(special.erfcx(np.maximum(t, 0.0))) - 0.5 * z**2
        direct = s**2 / (2 * v**2) - z * s / v + np.log(special.erfc(np.minimum(t, 0.0)))
    ll = -np.log(2 * v) + np.where(t >= 0, stable, direct)
    return ll.sum(axis=1).reshape(np.shape(sigma))


def emg_log_m(y: np.ndarray, mu: np.ndarray, scale: float) -> np.ndarray:
    """log m(μ) = log ∫∫ L(μ, σ, ν) p(σ) p(ν) dσ dν, both priors HalfNormal(``scale``).

    In (ln σ, ln ν): ln ν on 161 points over (10⁻⁸·sd, 10·sd) (the normal limit ν → 0 is a tail
    in ln ν with the Jacobian e^{ln ν}); for each ν, the maximum in ln σ by a scan and two parabolic
    refinements, and a 33-point trapezoid rule over ±8 conditional sd around it.
    """
    y = np.asarray(y, dtype=float)
    sd = float(np.std(y))
    log_nu = np.linspace(math.log(1e-8 * sd), math.log(10 * sd), 161)
    log_scan = np.linspace(math.log(1e-3 * sd), math.log(10 * sd), 25)

    def log_prior(s):
        return 0.5 * math.log(2 / math.pi) - math.log(scale) - 0.5 * (s / scale) ** 2

    def integrand(m, ls, lv):
        s, v = np.exp(ls), np.exp(np.broadcast_to(lv, ls.shape))
        ll = emg_loglike(y, m, s.ravel(), v.ravel()).reshape(ls.shape)
        return ll + log_prior(s) + log_prior(v) + ls + lv

    def vertex(x, f):
        h = x[:, 1] - x[:, 0]
        d = f[:, 0] - 2 * f[:, 1] + f[:, 2]
        return x[:, 1] + np.where(d < 0, 0.5 * h * (f[:, 0] - f[:, 2]) / np.where(d < 0, d, -1.0), 0.0), d

    out = np.empty(np.size(mu))
    for i, m in enumerate(np.atleast_1d(mu)):
        lv = log_nu[:, None]
        v = integrand(m, np.broadcast_to(log_scan, (log_nu.size, log_scan.size)), lv)
        k = np.clip(np.argmax(v, axis=1), 1, log_scan.size - 2)
        r = np.arange(log_nu.size)
        idx = np.stack([k - 1, k, k + 1], 1)
        c, _ = vertex(log_scan[idx], v[r[:, None], idx])
        for step in (0.05, 0.01):
            x = c[:, None] + np.array([-step, 0.0, step])[None, :]
            c, d = vertex(x, integrand(m, x, lv))
        width = np.where(d < 0, np.sqrt(-(0.01 ** 2) / np.where(d < 0, d, -1.0)), 0.1)
        ls = c[:, None] + width[:, None] * np.linspace(-8.0, 8.0, 33)[None, :]
        per_nu = special.logsumexp(integrand(m, ls, lv), axis=1) + np.log(0.5 * width)
        out[i] = special.logsumexp(per_nu) + math.log(log_nu[1] - log_nu[0])
    return out
