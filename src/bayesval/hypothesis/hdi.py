"""Highest-density intervals (§2.1.4): of posterior draws with their Monte Carlo error, and of a
tabulated density — the shortest interval and the highest-density region (one interval per mode).

For a unimodal posterior the two coincide. For a multimodal one the shortest single interval
holding the mass (the thesis's HDI) may span a valley that the highest-density region leaves out.
"""

from __future__ import annotations

import numpy as np


def hdi_of_draws(draws: np.ndarray, hdi_prob: float) -> tuple[float, float]:
    """Shortest interval holding ``hdi_prob`` of the draws (the same as ``arviz.hdi``)."""
    x = np.sort(np.asarray(draws, dtype=float).ravel())
    n = x.size
    k = int(np.floor(hdi_prob * n))
    widths = x[k:] - x[: n - k]
    i = int(np.argmin(widths))
    return float(x[i]), float(x[i + k])


def hdi_mcse(draws: np.ndarray, hdi_prob: float, n_batches_per_chain: int = 2) -> tuple[float, float]:
    """Monte Carlo standard error of the HDI bounds by batch means over contiguous batches within
    each chain (draws shaped (chain, draw)).

    The endpoints of a shortest interval converge at the rate n^(−1/3) (Kim & Pollard 1990, the
    "shorth"), not n^(−1/2): the full-sample standard error is the sd of the B batch HDIs times
    B^(−1/3). Checked against the spread of independent replicates in the tests (slightly
    conservative for skewed posteriors)."""
    x = np.asarray(draws, dtype=float)
    if x.ndim == 1:
        x = x[None, :]
    size = x.shape[1] // n_batches_per_chain
    if size < 50:
        return float("nan"), float("nan")
    bounds = np.array([hdi_of_draws(x[c, b * size:(b + 1) * size], hdi_prob)
                       for c in range(x.shape[0]) for b in range(n_batches_per_chain)])
    se = bounds.std(axis=0, ddof=1) / bounds.shape[0] ** (1.0 / 3.0)
    return float(se[0]), float(se[1])


def _sorted(theta, *arrays):
    order = np.argsort(np.asarray(theta, dtype=float), kind="stable")
    return [np.asarray(theta, dtype=float)[order]] + [np.asarray(a, dtype=float)[order] for a in arrays]


def _first_at_least(x: np.ndarray, F: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The smallest θ with F(θ) = target, F piecewise linear through (x, F), non-decreasing."""
    j = np.clip(np.searchsorted(F, target, side="left"), 1, F.size - 1)
    f0, f1 = F[j - 1], F[j]
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(f1 > f0, (target - f0) / (f1 - f0), 1.0)
    return x[j - 1] + np.clip(t, 0.0, 1.0) * (x[j] - x[j - 1])


def _last_at_most(x: np.ndarray, F: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The largest θ with F(θ) = target (mirror of :func:`_first_at_least`)."""
    j = np.clip(np.searchsorted(F, target, side="right"), 1, F.size - 1)
    f0, f1 = F[j - 1], F[j]
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(f1 > f0, (target - f0) / (f1 - f0), 0.0)
    return x[j - 1] + np.clip(t, 0.0, 1.0) * (x[j] - x[j - 1])


def shortest_interval(theta, cdf, prob: float) -> tuple[float, float]:
    """The shortest [L, U] with F(U) − F(L) = ``prob`` for the piecewise-linear CDF through
    (``theta``, ``cdf``) (a normalised, non-decreasing CDF; repeated θ allowed).

    The width U(L) − L of that model is piecewise linear in L, so its minimum lies where L or U is a
    grid point: both families of candidates are searched, which makes the result exact for the model.
    """
    x, F = _sorted(theta, cdf)
    F = np.maximum.accumulate(F)
    total = F[-1]
    lo_ok = F + prob <= total
    L1 = x[lo_ok]
    U1 = _first_at_least(x, F, F[lo_ok] + prob)
    hi_ok = F - prob >= F[0]
    U2 = x[hi_ok]
    L2 = _last_at_most(x, F, F[hi_ok] - prob)
    L = np.concatenate([L1, L2])
    U = np.concatenate([U1, U2])
    if L.size == 0:
        return float(x[0]), float(x[-1])
    i = int(np.argmin(U - L))
    return float(L[i]), float(U[i])


def _level_mass(x0, x1, p0, p1, c):
    """Mass and extent of {p ≥ c} in each cell for p linear from p0 (at x0) to p1 (at x1)."""
    w = x1 - x0
    lo, hi = np.minimum(p0, p1), np.maximum(p0, p1)
    full = lo >= c
    none = hi < c
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.where(hi > lo, (hi - c) / (hi - lo), 0.0)        # share of the cell above c
    frac = np.where(full, 1.0, np.where(none, 0.0, np.clip(frac, 0.0, 1.0)))
    mass = np.where(full, 0.5 * (p0 + p1) * w, 0.5 * (hi + c) * frac * w)
    return np.where(none, 0.0, mass), frac


def highest_density_region(theta, density, cdf, prob: float) -> list[tuple[float, float]]:
    """{θ : p(θ) ≥ c} with the level c chosen so that it holds ``prob`` (density linear between the
    grid points; c bracketed by the piecewise-constant level, then regula falsi), as a list of
    disjoint intervals in ascending order."""
    x, p, F = _sorted(theta, density, cdf)
    total = F[-1] - F[0]
    x0, x1, p0, p1 = x[:-1], x[1:], p[:-1], p[1:]
    keep = x1 > x0
    x0, x1, p0, p1 = x0[keep], x1[keep], p0[keep], p1[keep]
    target = prob * total
    cmin, cmax = np.minimum(p0, p1), np.maximum(p0, p1)
    # the level of the piecewise-constant density (cells sorted by their mean) brackets the level
    mean = 0.5 * (p0 + p1)
    order = np.argsort(-mean, kind="stable")
    k = int(np.searchsorted(np.cumsum((mean * (x1 - x0))[order]), target))
    c0 = float(mean[order[min(k, order.size - 1)]])
    lo, hi = 0.5 * c0, min(2.0 * c0, float(p.max()))

    def mass(c, act, fixed):
        return _level_mass(x0[act], x1[act], p0[act], p1[act], c)[0].sum() + fixed

    every = np.arange(x0.size)
    if not (mass(lo, every, 0.0) >= target >= mass(hi, every, 0.0)):
        lo, hi = 0.0, float(p.max())
    # cells wholly above the bracket count in full, cells wholly below it not at all
    above = cmin >= hi
    fixed = float(np.sum(0.5 * (p0[above] + p1[above]) * (x1[above] - x0[above])))
    act = every[~above & (cmax >= lo)]
    # Illinois (regula falsi) on the mass above c − target: monotone and smooth in c
    g_lo, g_hi = mass(lo, act, fixed) - target, mass(hi, act, fixed) - target
    side = 0
    for _ in range(100):
        if hi - lo <= 1e-13 * hi or g_lo == 0.0:
            break
        c = hi - g_hi * (hi - lo) / (g_hi - g_lo) if g_hi != g_lo else 0.5 * (lo + hi)
        if not lo < c < hi:
            c = 0.5 * (lo + hi)
        g = mass(c, act, fixed) - target
        if g >= 0:
            lo, g_lo = c, g
            g_hi = 0.5 * g_hi if side == -1 else g_hi
            side = -1
        else:
            hi, g_hi = c, g
            g_lo = 0.5 * g_lo if side == 1 else g_lo
            side = 1
    _, frac = _level_mass(x0, x1, p0, p1, lo)
    inside = frac > 0
    out: list[tuple[float, float]] = []
    i = 0
    n = inside.size
    while i < n:
        if not inside[i]:
            i += 1
            continue
        j = i
        while j + 1 < n and inside[j + 1] and x0[j + 1] <= x1[j]:
            j += 1
        # crossings: the start of cell i and the end of cell j may be partial
        start = x0[i] if p0[i] >= lo else x1[i] - frac[i] * (x1[i] - x0[i])
        end = x1[j] if p1[j] >= lo else x0[j] + frac[j] * (x1[j] - x0[j])
        out.append((float(start), float(end)))
        i = j + 1
    return out
