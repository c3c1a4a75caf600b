"""The numerical kernels behind the families' log-likelihoods: what computes, not what is declared.

* Prepared statistics of a dataset for the fast log-likelihoods (``loglike_function``):
  moments, the sufficient statistics of the positive families, sorted data with prefix sums.
* Σ_i log Φ(c·(y_i − m)) (skew normal) and Σ_i log(1 + (c·(y_i − m))²) (Student t, Cauchy):
  compiled loops over a cubic-Hermite table of log Φ, vectorised.
* The exponentially modified normal (exponnorm) log-density in a form that does not cancel
  (:func:`exponnorm_logpdf`), its CDF, its score and the compiled sum used by the quadrature.

Exponnorm, z = (y − μ)/σ, r = 1/K, u = z − r, g(u) = log Φ(u) + u²/2 = log(erfcx(−u/√2)/2):

    log f = −log(Kσ) + r²/2 − r·z + log Φ(u)          (scipy's form: for K ≲ 1e-9 the first
          = −log(Kσ) − z²/2 + g(u)                    terms are ~1/K² and cancel catastrophically)

The second form is used where u ≤ 0 (erfcx of a non-negative argument, exact for any K), the
first where u > 0 (no cancellation there: r·z > r²). Below K = 1e-100, where 1/K nears overflow,
the normal limit log f = log φ(z) − log σ − log(1 − Kz) (error O(K²)) is used.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from scipy import special

__all__ = ["HALF_LOG_2PI", "sum_log_ndtr", "sum_log1p_square", "sum_exponnorm", "exponnorm_logpdf",
           "exponnorm_cdf", "exponnorm_g_prime", "exponnorm_fit_sums", "mills", "moments", "positive_stats",
           "sorted_prefix", "split_sums"]

HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)
_SQRT_HALF = math.sqrt(0.5)
#: below this K the exponnorm log-density is the normal limit (1/K would near overflow).
EXPONNORM_NORMAL_K = 1e-100


# ----- prepared statistics --------------------------------------------------------------------
def moments(y: np.ndarray) -> dict:
    """n, mean, Σ(y − ȳ)² (so Σ(y − μ)² = Σ(y − ȳ)² + n(ȳ − μ)² without cancellation) and y."""
    mean = float(np.mean(y))
    return {"n": y.size, "mean": mean, "m2": float(np.sum((y - mean) ** 2)), "y": y}


def positive_stats(y: np.ndarray) -> dict:
    """Sufficient statistics of the loc = 0 positive families: n, Σ log y, Σ y, Σ 1/y."""
    return {"n": y.size, "log_y": float(np.sum(np.log(y))), "y": float(np.sum(y)),
            "inv_y": float(np.sum(1.0 / y))}


def sorted_prefix(y: np.ndarray) -> dict:
    """Sorted data and prefix sums of y − ȳ, for sums over y < μ and y ≥ μ in O(log n)."""
    ys = np.sort(y)
    mean = float(np.mean(y))
    return {"n": ys.size, "ys": ys, "mean": mean, "prefix": np.concatenate(([0.0], np.cumsum(ys - mean)))}


def split_sums(d: dict, mu):
    """(Σ_{y<μ} (y − μ), Σ_{y≥μ} (y − μ), #{y < μ}) from :func:`sorted_prefix` data, O(log n)."""
    n, prefix = d["n"], d["prefix"]
    k = np.searchsorted(d["ys"], np.where(np.isnan(mu), 0.0, mu), side="left")
    m = mu - d["mean"]
    below = prefix[k] - k * m
    above = (prefix[n] - prefix[k]) - (n - k) * m
    return below, above, k


def mills(u):
    """φ(u)/Φ(u), computed in logs (stable in both tails)."""
    return np.exp(-0.5 * u**2 - HALF_LOG_2PI - special.log_ndtr(u))


# ----- tables for cubic Hermite interpolation -------------------------------------------------
# Grid of step 1/256 over [−40, 9] (absolute interpolation error < 1e-12, branch-free so the sums
# vectorise); 0 is a grid node. Each table holds the values and the derivatives × step.
_LN_LO, _LN_PER_UNIT = -40.0, 256.0
_LN_N = int((9.0 - _LN_LO) * _LN_PER_UNIT)
_ln_grid = _LN_LO + np.arange(_LN_N + 1) / _LN_PER_UNIT
#: log Φ(u).
_LN_F = special.log_ndtr(_ln_grid)
_LN_DF = np.exp(-0.5 * _ln_grid**2 - HALF_LOG_2PI - _LN_F) / _LN_PER_UNIT
#: h(u) = log Φ(u) + min(u, 0)²/2: g(u) = log(erfcx(−u/√2)/2) for u ≤ 0, log Φ(u) above (C¹ at 0).
_left = _ln_grid <= 0.0
_w = -np.minimum(_ln_grid, 0.0) * _SQRT_HALF
_H_F = np.where(_left, np.log(0.5 * special.erfcx(_w)), _LN_F)
_H_DF = np.where(_left, np.minimum(_ln_grid, 0.0) + math.sqrt(2.0 / math.pi) / special.erfcx(_w),
                 _LN_DF * _LN_PER_UNIT) / _LN_PER_UNIT
del _left, _w


@numba.njit(cache=True, nogil=True, inline="always")
def _hermite(t, table_f, table_df):
    """Cubic Hermite interpolation at table position t ∈ [0, N)."""
    i = int(t)
    s = t - i
    r = 1.0 - s
    return (r * r * ((1.0 + 2.0 * s) * table_f[i] + s * table_df[i])
            + s * s * ((3.0 - 2.0 * s) * table_f[i + 1] - r * table_df[i + 1]))


@numba.njit(cache=True, nogil=True)
def _mills_series(u):
    """log of the asymptotic series Σ_k (−1)^k (2k − 1)!!/u^(2k) of the Mills ratio (u ≤ −40)."""
    inv2 = 1.0 / (u * u)
    series, term = 1.0, 1.0
    for k in range(1, 12):
        term *= -(2 * k - 1) * inv2
        series += term
    return math.log(series)


@numba.njit(cache=True, nogil=True)
def _log_ndtr_1(u, table_f, table_df):
    t = (u - _LN_LO) * _LN_PER_UNIT
    if t >= 0.0 and t < _LN_N:
        return _hermite(t, table_f, table_df)
    if u > 0.0:
        return -0.5 * math.erfc(u * 0.7071067811865476)
    return -0.5 * u * u - math.log(-u) - 0.9189385332046728 + _mills_series(u)


@numba.njit(cache=True, nogil=True)
def _h_1(u, table_f, table_df):
    """h(u) = log Φ(u) + min(u, 0)²/2 at one point (NaN for NaN)."""
    t = (u - _LN_LO) * _LN_PER_UNIT
    if t >= 0.0 and t < _LN_N:
        return _hermite(t, table_f, table_df)
    if u > 0.0:
        return -0.5 * math.erfc(u * 0.7071067811865476)
    return -math.log(-u) - 0.9189385332046728 + _mills_series(u)


@numba.njit(cache=True, nogil=True, fastmath={"reassoc", "nsz", "contract"})
def _sum_log_ndtr_table(y, m, c, table_f, table_df):
    """(Σ_i log Φ(c·(y_i − m)) from the table, #{u < −40 or NaN}): branch-free, so it vectorises.
    u ≥ 9 takes the table's last value log Φ(9) ≈ −1.1e-19 (absolute error < 1.2e-19)."""
    acc = 0.0
    outside = 0
    top = _LN_N - 1e-6
    for i in range(y.size):
        t = ((y[i] - m) * c - _LN_LO) * _LN_PER_UNIT
        outside += not t >= 0.0
        t = t if t > 0.0 else 0.0
        t = t if t < top else top
        acc += _hermite(t, table_f, table_df)
    return acc, outside


@numba.njit(cache=True, nogil=True)
def _sum_log_ndtr(y, loc, slope, table_f, table_df):
    """Σ_i log Φ(slope_j·(y_i − loc_j)) for each j (1-D float arrays)."""
    out = np.empty(loc.size)
    for j in range(loc.size):
        acc, outside = _sum_log_ndtr_table(y, loc[j], slope[j], table_f, table_df)
        if outside:                       # some u < −40 (or NaN): every term exactly, one by one
            acc = 0.0
            for i in range(y.size):
                acc += _log_ndtr_1((y[i] - loc[j]) * slope[j], table_f, table_df)
        out[j] = acc
    return out


@numba.njit(cache=True, nogil=True, fastmath={"reassoc", "nsz", "contract"})
def _sum_exponnorm_table(y, m, c, r, table_f, table_df):
    """(Σ_i [q_i + h(u_i)] from the table, #{u < −40 or NaN}), z = c·(y − m), u = z − r,
    q = −z²/2 for u ≤ 0 and (r/2 − z)·r above: branch-free, so it vectorises."""
    acc = 0.0
    outside = 0
    top = _LN_N - 1e-6
    for i in range(y.size):
        z = (y[i] - m) * c
        u = z - r
        t = (u - _LN_LO) * _LN_PER_UNIT
        outside += not t >= 0.0
        t = t if t > 0.0 else 0.0
        t = t if t < top else top
        q = -0.5 * z * z if u <= 0.0 else (0.5 * r - z) * r
        acc += q + _hermite(t, table_f, table_df)
    return acc, outside


@numba.njit(cache=True, nogil=True)
def _sum_exponnorm(y, loc, K, scale, table_f, table_df):
    """Σ_i log f(y_i; K_j, loc_j, scale_j) of the exponnorm for each j (1-D float arrays)."""
    out = np.empty(loc.size)
    n = y.size
    for j in range(loc.size):
        m, k, s = loc[j], K[j], scale[j]
        if not (k > 0.0 and s > 0.0):
            out[j] = np.nan
            continue
        c = 1.0 / s
        if k < EXPONNORM_NORMAL_K:           # normal limit, error O(K²)
            acc = 0.0
            for i in range(n):
                z = (y[i] - m) * c
                acc += -0.5 * z * z - 0.9189385332046728 - math.log1p(-k * z)
            out[j] = acc - n * math.log(s)
            continue
        r = 1.0 / k
        acc, outside = _sum_exponnorm_table(y, m, c, r, table_f, table_df)
        if outside:                          # some u < −40 (or NaN): every term exactly
            acc = 0.0
            for i in range(n):
                z = (y[i] - m) * c
                u = z - r
                q = -0.5 * z * z if u <= 0.0 else (0.5 * r - z) * r
                acc += q + _h_1(u, table_f, table_df)
        out[j] = acc - n * (math.log(k) + math.log(s))
    return out


@numba.njit(cache=True, nogil=True)
def _g_prime_1(u, table_f, table_df):
    """g'(u) = φ(u)/Φ(u) + u at one point: the derivative of the interpolant h (plus u above 0),
    the asymptotic series below the table."""
    t = (u - _LN_LO) * _LN_PER_UNIT
    if t >= 0.0 and t < _LN_N:
        i = int(t)
        s = t - i
        dp = ((6.0 * s * s - 6.0 * s) * (table_f[i] - table_f[i + 1])
              + (3.0 * s * s - 4.0 * s + 1.0) * table_df[i] + (3.0 * s * s - 2.0 * s) * table_df[i + 1])
        return dp * _LN_PER_UNIT + (u if u > 0.0 else 0.0)
    if u > 0.0:
        phi = math.exp(-0.5 * u * u - 0.9189385332046728)
        return u + phi / (1.0 - 0.5 * math.erfc(u * 0.7071067811865476))
    # g(u) = −log(−u) − ½ log 2π + log S(u), S = Σ_k (−1)^k (2k − 1)!!/u^(2k): g' = −1/u + S'/S
    inv2 = 1.0 / (u * u)
    series, term, dseries = 1.0, 1.0, 0.0
    for k in range(1, 12):
        term *= -(2 * k - 1) * inv2
        series += term
        dseries += -2.0 * k * term / u
    return -1.0 / u + dseries / series


@numba.njit(cache=True, nogil=True)
def _exponnorm_fit_sums(y, k, loc, scale, table_f, table_df):
    """(Σ log f, Σ g'(u), Σ z·g'(u), Σ z, Σ z²) of the exponnorm at one (K, loc, scale), for the
    maximum-likelihood fit's value and score (z = (y − loc)/scale, u = z − 1/K)."""
    r = 1.0 / k
    c = 1.0 / scale
    acc = sg = szg = sz = sz2 = 0.0
    for i in range(y.size):
        z = (y[i] - loc) * c
        u = z - r
        q = -0.5 * z * z if u <= 0.0 else (0.5 * r - z) * r
        acc += q + _h_1(u, table_f, table_df)
        g = _g_prime_1(u, table_f, table_df)
        sg += g
        szg += z * g
        sz += z
        sz2 += z * z
    return acc - y.size * (math.log(k) + math.log(scale)), sg, szg, sz, sz2


@numba.njit(cache=True, nogil=True, fastmath={"reassoc", "nsz", "contract"})
def _block_product(y, start, stop, m, c):
    """Π_{start ≤ i < stop} (1 + (c·(y_i − m))²): branch-free, so it vectorises."""
    p = 1.0
    for i in range(start, stop):
        u = (y[i] - m) * c
        p *= 1.0 + u * u
    return p


@numba.njit(cache=True, nogil=True)
def _sum_log1p_square(y, loc, slope):
    """Σ_i log(1 + (slope_j·(y_i − loc_j))²) for each j (1-D float arrays): one log per block of
    16 products (error ~16 ulp per block), log1p term by term where a product would overflow."""
    out = np.empty(loc.size)
    n = y.size
    for j in range(loc.size):
        m, c = loc[j], slope[j]
        acc = 0.0
        for start in range(0, n, 16):
            stop = min(start + 16, n)
            p = _block_product(y, start, stop, m, c)
            if p < 1e300:
                acc += math.log(p)
            else:                          # overflow, inf or NaN: term by term
                for i in range(start, stop):
                    u = (y[i] - m) * c
                    acc += math.log1p(u * u)
        out[j] = acc
    return out


def _flat(*arrays):
    out = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in arrays))
    return out[0].shape, [np.ascontiguousarray(a).ravel() for a in out]


def sum_log_ndtr(y: np.ndarray, loc, slope) -> np.ndarray:
    """Σ_i log Φ(slope·(y_i − loc)), broadcast over ``loc`` and ``slope`` (skew-normal, Appendix A.2.4)."""
    shape, (loc, slope) = _flat(loc, slope)
    return _sum_log_ndtr(y, loc, slope, _LN_F, _LN_DF).reshape(shape)


def sum_log1p_square(y: np.ndarray, loc, slope) -> np.ndarray:
    """Σ_i log(1 + (slope·(y_i − loc))²), broadcast over ``loc`` and ``slope`` (Student t, Cauchy)."""
    shape, (loc, slope) = _flat(loc, slope)
    return _sum_log1p_square(y, loc, slope).reshape(shape)


def sum_exponnorm(y: np.ndarray, K, loc, scale) -> np.ndarray:
    """Σ_i log f(y_i; K, loc, scale) of the exponnorm (module docstring), broadcast over the
    parameters; NaN where K ≤ 0 or scale ≤ 0. Absolute error < 1e-12 per datum."""
    shape, (K, loc, scale) = _flat(K, loc, scale)
    return _sum_exponnorm(np.asarray(y, dtype=float), loc, K, scale, _H_F, _H_DF).reshape(shape)


# ----- exponnorm, pointwise (NumPy or PyTensor) -----------------------------------------------
def exponnorm_logpdf(xp, y, K, loc, scale):
    """log f(y; K, loc, scale) of the exponnorm without cancellation (module docstring), written
    against the array namespace ``xp`` (:mod:`bayesval.likelihood.namespace`). Each branch sees
    only arguments inside its own range, so neither values nor gradients of the unused branch
    overflow. Callers check K > 0 and scale > 0."""
    z = (y - loc) / scale
    tiny = K < EXPONNORM_NORMAL_K
    k = xp.where(tiny, 1.0, K)                      # keeps 1/K finite where the normal limit is used
    r = 1.0 / k
    u = z - r
    left = u <= 0.0
    u_left = xp.where(left, u, 0.0)
    u_right = xp.where(left, 0.0, u)
    lp_left = -0.5 * z**2 + xp.log(0.5 * xp.erfcx(-_SQRT_HALF * u_left))
    lp_right = (0.5 * r - z) * r + xp.log1p(-0.5 * xp.erfc(_SQRT_HALF * u_right))
    lp = xp.where(left, lp_left, lp_right) - xp.log(k)
    k_tiny = xp.where(tiny, K, 0.0)
    lp_normal = -0.5 * z**2 - HALF_LOG_2PI - xp.log1p(-k_tiny * z)
    return xp.where(tiny, lp_normal, lp) - xp.log(scale)


def exponnorm_fit_sums(y: np.ndarray, K: float, loc: float, scale: float) -> tuple[float, ...]:
    """(Σ log f, Σ g'(u), Σ z·g'(u), Σ z, Σ z²) at one parameter point, for the exponnorm fit
    (K ≥ EXPONNORM_NORMAL_K; g' from the table's interpolant, absolute error < 1e-9)."""
    return _exponnorm_fit_sums(np.asarray(y, dtype=float), float(K), float(loc), float(scale), _H_F, _H_DF)


def exponnorm_g_prime(u: np.ndarray) -> np.ndarray:
    """g'(u) = φ(u)/Φ(u) + u, the derivative of g(u) = log Φ(u) + u²/2 (the exponnorm score)."""
    u = np.asarray(u, dtype=float)
    left = u <= 0.0
    w = -np.where(left, u, 0.0) * _SQRT_HALF
    return np.where(left, u + math.sqrt(2.0 / math.pi) / special.erfcx(w), mills(np.where(left, 0.0, u)) + u)


def exponnorm_cdf(y, K, loc, scale) -> np.ndarray:
    """F(y) = Φ(z) − exp(−z²/2 + g(u)) (u ≤ 0) or Φ(z) − exp(r²/2 − rz + log Φ(u)) (u > 0): scipy's
    CDF without its cancellation; the normal CDF Φ(z) below K = 1e-100."""
    z = (np.asarray(y, dtype=float) - loc) / scale
    K = np.asarray(K, dtype=float)
    with np.errstate(all="ignore"):
        tiny = K < EXPONNORM_NORMAL_K
        k = np.where(tiny, 1.0, K)
        r = 1.0 / k
        u = z - r
        left = u <= 0.0
        log_tail = np.where(left, -0.5 * z**2 + np.log(0.5 * special.erfcx(-_SQRT_HALF * np.minimum(u, 0.0))),
                            (0.5 * r - z) * r + special.log_ndtr(np.maximum(u, 0.0)))
        cdf = special.ndtr(z) - np.where(tiny, 0.0, np.exp(log_tail))
        return np.where((K > 0) & (np.asarray(scale) > 0), np.clip(cdf, 0.0, 1.0), np.nan)
