"""Quadrature rules in log space: Gauss–Kronrod 7/15 panels, Gauss–Hermite product rules, and a
batched adaptive Gauss–Kronrod integrator over many independent intervals at once.

Every integrand here is given by its logarithm, and every sum is a ``logsumexp``, so that
integrals of e^{±1000} stay finite.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache
from itertools import product

import numpy as np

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
LOG_KRONROD_WEIGHTS = np.log(KRONROD_WEIGHTS)
GAUSS_IDX = np.array([1, 3, 5, 7, 9, 11, 13])                            # the 7 Gauss nodes among them
GAUSS_WEIGHTS = np.concatenate([_WG[:-1], _WG[::-1]])
LOG_GAUSS_WEIGHTS = np.log(GAUSS_WEIGHTS)


def logsumexp(a: np.ndarray, axis=None, keepdims: bool = False) -> np.ndarray:
    """log Σ exp(a) along ``axis`` (−∞ for an empty or all −∞ slice, NaN ignored as −∞): the lean
    counterpart of ``scipy.special.logsumexp`` for the quadrature's many small calls."""
    a = np.asarray(a, dtype=float)
    a = np.where(np.isnan(a), -np.inf, a)
    if a.size == 0:
        if axis is None:
            return np.float64(-np.inf)
        return np.full(np.sum(a, axis=axis, keepdims=keepdims).shape, -np.inf)
    top = np.max(a, axis=axis, keepdims=True)
    top = np.where(np.isfinite(top), top, 0.0)
    with np.errstate(divide="ignore"):
        out = np.log(np.sum(np.exp(a - top), axis=axis, keepdims=True)) + top
    return out if keepdims else (np.squeeze(out, axis=axis) if axis is not None else out.reshape(()))


def apply_rows(values: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """``values @ matrix.T`` for a small matrix (an interpolation rule applied to each row), by
    ``einsum``: numpy's own loop, not a BLAS call whose threads (outside the study's single-threaded
    workers) cost more than they save at these sizes on shared cores."""
    return np.einsum("pk,nk->pn", values, matrix)


def panel_nodes(panels: np.ndarray) -> np.ndarray:
    """The 15 Kronrod nodes of each panel [a, b] (P, 2) → (P, 15)."""
    mid = 0.5 * (panels[:, 0] + panels[:, 1])
    half = 0.5 * (panels[:, 1] - panels[:, 0])
    return mid[:, None] + half[:, None] * KRONROD_NODES[None, :]


def panel_logs(panels: np.ndarray, logf: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """log of the Kronrod and of the Gauss sums of each panel from log f at its 15 nodes."""
    lh = np.log(0.5 * (panels[:, 1] - panels[:, 0]))
    with np.errstate(divide="ignore", invalid="ignore"):
        lk = logsumexp(logf + LOG_KRONROD_WEIGHTS, axis=-1) + lh
        lg = logsumexp(logf[..., GAUSS_IDX] + LOG_GAUSS_WEIGHTS, axis=-1) + lh
    return np.where(np.isnan(lk), -np.inf, lk), np.where(np.isnan(lg), -np.inf, lg)


def relative_gap(lk: np.ndarray, lg: np.ndarray) -> np.ndarray:
    """|Kronrod − Gauss| / Kronrod of each panel (1 where undefined): the panel's error estimate."""
    with np.errstate(over="ignore", invalid="ignore"):
        gap = np.abs(np.expm1(np.nan_to_num(lg - lk, nan=0.0, neginf=-50.0, posinf=50.0)))
    undefined = np.where(np.isfinite(lg), 1.0, 0.0)
    return np.where(np.isfinite(lk), np.nan_to_num(gap, nan=1.0, posinf=1.0), undefined)


@lru_cache(maxsize=32)
def gauss_hermite_product(order: int, dim: int) -> tuple[np.ndarray, np.ndarray]:
    """Nodes (M, dim) and log weights (M,) of the ``order``^dim product Gauss–Hermite rule for
    ∫ f(x) dx over ℝ^dim, with the weight e^{−x²} folded in (log w + |x|²)."""
    x, w = np.polynomial.hermite.hermgauss(order)
    nodes = np.array(list(product(x, repeat=dim))).reshape(-1, dim)
    logw = np.array([np.sum(np.log(c)) for c in product(w, repeat=dim)]).reshape(-1)
    return nodes, logw + np.sum(nodes**2, axis=1)


def integrate_sinh_batched(logf: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]],
                           centre: np.ndarray, scale: np.ndarray, rtol: float, levels: int = 4,
                           reach: float = 16.0, max_reach: float = 1e6,
                           tail: float = 1e-9) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """∫_ℝ f_k(t) dt for K log-integrands at once, by the trapezoid rule in s with
    t = centre_k + scale_k·sinh(s) (step halving from h = 1/2).

    For an integrand analytic around the real axis and decaying at least exponentially in t, the
    trapezoid rule in s converges geometrically in 1/h, so |T_h − T_{h/2}| bounds the error of T_h
    and, a fortiori, of T_{h/2} (Trefethen & Weideman 2014). The range starts at |t − centre| ≤
    ``reach``·scale and is widened while a term at either end is not negligible (more than ``tail``
    of the sum).

    ``logf(owner, t)`` returns log f and the error (nats) of log f at nodes ``t`` of integrals
    ``owner``. Returns log ∫ f, its relative error estimate (step halving plus the weighted errors
    of log f) and the value at the previous step (a second estimate).
    """
    K = centre.size
    h_min = 0.5 / 2 ** (levels - 1)
    n_max = int(np.ceil(np.arcsinh(max_reach) / h_min))
    s = np.arange(-n_max, n_max + 1) * h_min
    val = np.full((K, s.size), np.nan)
    err = np.zeros((K, s.size))
    half = np.full(K, int(np.ceil(np.arcsinh(reach) / h_min)))      # range: |index| ≤ half
    mid = n_max

    def ensure(rows: np.ndarray, step: int) -> None:
        """Evaluate the lattice points of spacing ``step`` within each row's range."""
        cols = np.arange(s.size)
        need = np.isnan(val[rows]) & ((cols - mid) % step == 0)[None, :] \
            & (np.abs(cols - mid)[None, :] <= half[rows][:, None])
        r, c = np.nonzero(need)
        if r.size == 0:
            return
        owner = rows[r]
        t = centre[owner] + scale[owner] * np.sinh(s[c])
        v, e = logf(owner, t)
        val[owner, c] = np.where(np.isfinite(v), v, -np.inf)
        err[owner, c] = np.where(np.isfinite(v), e, 0.0)

    def trapezoid(rows: np.ndarray, step: int):
        cols = np.arange(s.size)
        on = ((cols - mid) % step == 0)[None, :] & (np.abs(cols - mid)[None, :] <= half[rows][:, None])
        lw = np.where(on, val[rows] + np.log(np.cosh(s))[None, :], -np.inf)
        with np.errstate(invalid="ignore"):
            total = logsumexp(lw, axis=1) + np.log(step * h_min * scale[rows])
            share = np.where(on & np.isfinite(lw), np.exp(lw - logsumexp(lw, axis=1, keepdims=True)), 0.0)
        inner = np.sum(share * np.expm1(np.minimum(err[rows], 50.0)), axis=1)
        r = np.arange(rows.size)
        end_share = np.maximum(share[r, mid - half[rows]], share[r, mid + half[rows]])
        return total, inner, (end_share > tail) & np.isfinite(total)

    rows = np.arange(K)
    step = 2 ** (levels - 1)
    while True:                                # the coarsest rule, widened until both ends are negligible
        ensure(rows, step)
        _, _, open_end = trapezoid(rows, step)
        grow = rows[open_end & (half[rows] < n_max)]
        if grow.size == 0:
            break
        half[grow] = np.minimum(n_max, half[grow] + int(round(2.0 / h_min)))     # reach × e²
    value, inner, _ = trapezoid(np.arange(K), step)
    low = value.copy()
    rel = np.ones(K)
    active = np.arange(K)
    while step > 1 and active.size:
        step //= 2
        ensure(active, step)
        new, new_inner, _ = trapezoid(active, step)
        with np.errstate(invalid="ignore", over="ignore"):
            change = np.abs(np.expm1(np.nan_to_num(value[active] - new, nan=0.0, posinf=50.0, neginf=-50.0)))
        low[active], value[active], inner[active] = value[active], new, new_inner
        rel[active] = np.where(np.isfinite(new), change, 0.0)
        active = active[rel[active] > rtol]
    return value, rel + inner, low
