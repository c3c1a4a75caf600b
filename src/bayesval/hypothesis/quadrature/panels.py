"""∫_a^b m(θ) dθ by adaptive Gauss–Kronrod in log space, on one set of panels per dataset.

The panels cover [0, 1] and are shared by every integral of the dataset — H0 and H1 at any ε, the
total evidence, the tabulated posterior — so that what one integral has refined, the next reuses.
An integral over [a, b] first makes a and b panel edges, then

1. bisects the panels whose |Kronrod − Gauss| difference dominates until the relative θ-error is
   below ``rtol`` (the difference is a conservative error estimate of each panel);
2. splits the panels that carry mass at the family's kinks of log m(θ) inside them
   (``Family.kinks``: the data points for the Laplace families) wherever the polynomials through
   their 15 and their 7 nodes disagree (a kink a polynomial cannot follow; many small kinks it can);
   bisection, too, splits at a kink near the middle of a panel;
3. improves the nuisance integral at the nodes that carry the integral while its error estimate
   is too large: the Gauss–Hermite order raised first, then the adaptive rule
   (:meth:`.NuisanceIntegral.adaptive`), until the weighted nuisance errors are below ``rtol`` too.

Units: θ in the units of the family's location; log values in nats.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from bayesval.hypothesis.quadrature.nuisance import NodeValues, NuisanceIntegral
from bayesval.hypothesis.quadrature.rules import (
    GAUSS_IDX,
    KRONROD_NODES,
    LOG_KRONROD_WEIGHTS,
    apply_rows,
    logsumexp,
    panel_logs,
    panel_nodes,
    relative_gap,
)

#: error of a Gauss–Hermite node whose orders did not agree, as a multiple of their difference
#: (the difference understates the error of a rule that has not converged)
UNCONVERGED_FACTOR = 10.0
#: a panel holding kinks is split at them when its 15- and 7-node interpolants of log m differ by
#: more than this (nats) where the panel's density is within e^20 of its maximum
KINK_TOL = 1e-3
#: at most this many kinks per panel and round (spread over its kinks)
MAX_KINKS_PER_PANEL = 8
#: panels with less than this share of an integral are not refined at kinks
BULK_TAIL = 1e-12
#: nodes of a panel (of its 15 Kronrod nodes) where the adaptive nuisance rule is evaluated first; the
#: correction to Gauss–Hermite is interpolated to the others (checked against the 3 nodes CHECK_NODES)
SAMPLE_NODES = np.array([0, 4, 7, 10, 14])
CHECK_NODES = np.array([0, 7, 14])
#: largest interpolation error (nats) of a correction accepted without evaluating the node itself
INTERPOLATION_TOL = 1e-5
#: relative rounding error of one log-likelihood term (float64 sums over n terms)
ROUNDING = 4.0 * np.finfo(float).eps


@dataclass
class LogIntegral:
    """log ∫_a^b m(θ) dθ with its error estimates (natural-log units)."""

    a: float
    b: float
    log_value: float
    theta_error: float            # Σ over panels of |Kronrod − Gauss| / value (θ rule)
    nuisance_error: float         # nodes' nuisance-quadrature errors, weighted by their share
    rounding_error: float         # float64 rounding of the log-likelihood sums, weighted by share
    n_panels: int

    @property
    def error(self) -> float:
        """Error estimate of ``log_value`` (nats): θ rule, nuisance rule and rounding."""
        return float(self.theta_error + self.nuisance_error + self.rounding_error)


class ThetaPanels:
    """The panels over [0, 1] of one dataset with log m(θ) at their 15 Kronrod nodes."""

    def __init__(self, nuisance: NuisanceIntegral, breakpoints, kinks=None) -> None:
        self.nuisance = nuisance
        self.kinks = np.unique(np.asarray(kinks if kinks is not None else [], dtype=float))
        self.kinks = self.kinks[(self.kinks > 0.0) & (self.kinks < 1.0)]
        edges = np.unique(np.clip(np.concatenate([[0.0, 1.0], np.asarray(breakpoints, float)]), 0.0, 1.0))
        D = nuisance.D
        self.edges = np.empty((0, 2))
        self.v = np.empty((0, 15))
        self.low = np.empty((0, 15))
        self.err = np.empty((0, 15))
        self.final = np.empty((0, 15), dtype=bool)
        self.base = np.empty((0, 15))
        self.raised = np.empty((0, 15), dtype=bool)      # the GH sequence has been continued
        self.z = np.empty((0, 15, D))
        self.hess = np.empty((0, 15, D, D))
        self.lk = np.empty(0)
        self.lg = np.empty(0)
        self._add(np.stack([edges[:-1], edges[1:]], axis=1))

    # -- storage -----------------------------------------------------------------------------------
    @property
    def n_panels(self) -> int:
        return self.edges.shape[0]

    def _add(self, new: np.ndarray) -> None:
        new = new[new[:, 1] > new[:, 0]]
        if new.size == 0:
            return
        nodes = panel_nodes(new)
        r = self.nuisance.gauss_hermite(nodes.ravel())
        P, D = new.shape[0], self.nuisance.D
        self.edges = np.concatenate([self.edges, new])
        self.v = np.concatenate([self.v, r.value.reshape(P, 15)])
        self.low = np.concatenate([self.low, r.low.reshape(P, 15)])
        self.err = np.concatenate([self.err, r.error.reshape(P, 15)])
        self.final = np.concatenate([self.final, r.final.reshape(P, 15)])
        self.base = np.concatenate([self.base, r.base.reshape(P, 15)])
        self.raised = np.concatenate([self.raised, np.zeros((P, 15), dtype=bool)])
        self.z = np.concatenate([self.z, r.z.reshape(P, 15, D)])
        self.hess = np.concatenate([self.hess, r.hess.reshape(P, 15, D, D)])
        lk, lg = panel_logs(new, r.value.reshape(P, 15))
        self.lk, self.lg = np.concatenate([self.lk, lk]), np.concatenate([self.lg, lg])
        order = np.argsort(self.edges[:, 0], kind="stable")
        for name in ("edges", "v", "low", "err", "final", "base", "raised", "z", "hess", "lk", "lg"):
            setattr(self, name, getattr(self, name)[order])

    def _drop(self, idx: np.ndarray) -> None:
        keep = np.ones(self.n_panels, dtype=bool)
        keep[idx] = False
        for name in ("edges", "v", "low", "err", "final", "base", "raised", "z", "hess", "lk", "lg"):
            setattr(self, name, getattr(self, name)[keep])

    def split_at(self, points) -> None:
        """Make every point of ``points`` a panel edge (panels containing them are re-evaluated)."""
        pts = np.unique(np.asarray(points, dtype=float))
        inside = [(i, pts[(pts > a) & (pts < b)]) for i, (a, b) in enumerate(self.edges)]
        inside = [(i, p) for i, p in inside if p.size]
        if not inside:
            return
        new = []
        for i, p in inside:
            e = np.concatenate([[self.edges[i, 0]], p, [self.edges[i, 1]]])
            new.append(np.stack([e[:-1], e[1:]], axis=1))
        self._drop(np.array([i for i, _ in inside]))
        self._add(np.concatenate(new))

    def bisect(self, idx: np.ndarray) -> None:
        """Halve the panels ``idx`` — at the kink nearest the middle where one lies in the middle
        half of the panel, so that the pieces are smooth."""
        if len(idx) == 0:
            return
        sp = self.edges[idx]
        mid = 0.5 * (sp[:, 0] + sp[:, 1])
        if self.kinks.size:
            j = np.clip(np.searchsorted(self.kinks, mid), 1, self.kinks.size - 1)
            near = np.where(np.abs(self.kinks[j] - mid) < np.abs(self.kinks[j - 1] - mid),
                            self.kinks[j], self.kinks[j - 1])
            mid = np.where(np.abs(near - mid) < 0.25 * (sp[:, 1] - sp[:, 0]), near, mid)
        self._drop(np.asarray(idx))
        self._add(np.concatenate([np.stack([sp[:, 0], mid], 1), np.stack([mid, sp[:, 1]], 1)]))

    def within(self, a: float, b: float) -> np.ndarray:
        """Indices of the panels inside [a, b] (a and b must be edges)."""
        return np.flatnonzero((self.edges[:, 0] >= a) & (self.edges[:, 1] <= b))

    def nodes(self) -> np.ndarray:
        """θ at the Kronrod nodes of every panel, (P, 15)."""
        return panel_nodes(self.edges)

    # -- errors ------------------------------------------------------------------------------------
    def _node_shares(self, idx: np.ndarray) -> np.ndarray:
        """Share of each Kronrod node in its panel's Kronrod sum, (len(idx), 15)."""
        lw = self.v[idx] + LOG_KRONROD_WEIGHTS
        with np.errstate(invalid="ignore", over="ignore"):
            s = np.exp(lw - logsumexp(lw, axis=1, keepdims=True))
        return np.nan_to_num(s, nan=0.0)

    def _node_error(self, idx: np.ndarray) -> np.ndarray:
        """Error (nats) of each node of panels ``idx``, inflated where the GH orders disagreed."""
        factor = np.where(self.final[idx], 1.0, UNCONVERGED_FACTOR)
        return self.err[idx] * factor

    def errors(self, idx: np.ndarray, total: float) -> tuple[np.ndarray, np.ndarray]:
        """Relative θ-rule error and nuisance error of each panel of ``idx`` in an integral ``total``."""
        with np.errstate(invalid="ignore", over="ignore"):
            share = np.where(np.isfinite(self.lk[idx]), np.exp(self.lk[idx] - total), 0.0)
        theta = share * relative_gap(self.lk[idx], self.lg[idx])
        with np.errstate(over="ignore"):
            node = self._node_shares(idx) * np.expm1(np.minimum(self._node_error(idx), 50.0))
        return theta, share * node.sum(axis=1), share[:, None] * node

    def rounding(self, idx: np.ndarray, total: float) -> float:
        """Rounding error (nats) of an integral ``total`` over the panels ``idx``: each node's
        log-likelihood sum is off by up to δ = ROUNDING·|log m|·√n, so the integral by at most
        log(1 + Σ share·(e^δ − 1)) with each node's share of it — a node that carries none
        (log m = −10⁹³ in a far tail) moves it by nothing. Summed in logs: no cap on δ."""
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            log_share = (self.lk[idx] - total)[:, None] + np.log(self._node_shares(idx))
        root_n = max(self.nuisance.model.y.size, 1) ** 0.5
        delta = ROUNDING * np.abs(self.v[idx]) * root_n
        carried = np.isfinite(log_share) & np.isfinite(delta) & (delta > 0)
        d = delta[carried]
        with np.errstate(divide="ignore"):
            log_expm1 = np.where(d > 1.0, d + np.log(-np.expm1(-np.maximum(d, 1.0))),
                                 np.log(np.expm1(np.minimum(d, 1.0))))
        return float(np.logaddexp(0.0, logsumexp(log_share[carried] + log_expm1)))

    # -- the integral --------------------------------------------------------------------------------
    def _adaptive_at(self, panel_idx: np.ndarray, node_idx: np.ndarray) -> None:
        theta = self.nodes()[panel_idx, node_idx]
        r: NodeValues = self.nuisance.adaptive(theta, self.z[panel_idx, node_idx],
                                               self.hess[panel_idx, node_idx])
        self.v[panel_idx, node_idx] = r.value
        self.low[panel_idx, node_idx] = r.low
        self.err[panel_idx, node_idx] = r.error
        self.final[panel_idx, node_idx] = True
        self.raised[panel_idx, node_idx] = True

    def _escalate(self, panel_idx: np.ndarray, node_idx: np.ndarray) -> None:
        """Better nuisance integrals at the nodes given: the Gauss–Hermite sequence continued where it
        has not been yet, else the adaptive rule (:meth:`_adaptive`)."""
        first = ~self.raised[panel_idx, node_idx]
        if first.any():
            p, k = panel_idx[first], node_idx[first]
            theta = self.nodes()[p, k]
            v, low, err, ok = self.nuisance.raise_order(theta, self.z[p, k], self.hess[p, k], self.v[p, k])
            self.v[p, k], self.low[p, k], self.err[p, k] = v, low, err
            self.final[p, k] = ok
            self.raised[p, k] = True
            q = np.unique(p)
            self.lk[q], self.lg[q] = panel_logs(self.edges[q], self.v[q])
        if (~first).any():
            self._adaptive(panel_idx[~first], node_idx[~first])

    def _adaptive(self, panel_idx: np.ndarray, node_idx: np.ndarray) -> None:
        """The adaptive nuisance rule at the nodes given: in each of their panels at SAMPLE_NODES
        first; the correction to the base Gauss–Hermite value is smooth within a panel (panels end at
        kinks), so at the panel's other open nodes it is interpolated where the 5- and 3-node
        interpolants agree within INTERPOLATION_TOL, and evaluated where they do not."""
        panels = np.unique(panel_idx)
        sample = np.zeros((panels.size, 15), dtype=bool)
        sample[:, SAMPLE_NODES] = True
        todo = sample & ~self.final[panels]
        p, k = np.nonzero(todo)
        if p.size:
            self._adaptive_at(panels[p], k)
        # correction c = adaptive − base at the sampled nodes, interpolated to the rest
        c = self.v[panels][:, SAMPLE_NODES] - self.base[panels][:, SAMPLE_NODES]
        c3 = self.v[panels][:, CHECK_NODES] - self.base[panels][:, CHECK_NODES]
        ok_panel = np.isfinite(c).all(axis=1) & np.isfinite(self.base[panels]).all(axis=1)
        c5 = apply_rows(np.where(ok_panel[:, None], c, 0.0), _lagrange(SAMPLE_NODES))
        c3 = apply_rows(np.where(ok_panel[:, None], c3, 0.0), _lagrange(CHECK_NODES))
        gap = np.abs(c5 - c3)
        open_ = ~self.final[panels]
        take = open_ & ok_panel[:, None] & (gap <= INTERPOLATION_TOL)
        sampled_err = self.err[panels][:, SAMPLE_NODES].max(axis=1)
        pi, ki = np.nonzero(take)
        self.v[panels[pi], ki] = self.base[panels[pi], ki] + c5[pi, ki]
        self.low[panels[pi], ki] = self.base[panels[pi], ki] + c3[pi, ki]
        self.err[panels[pi], ki] = sampled_err[pi] + gap[pi, ki]
        self.final[panels[pi], ki] = True
        # the nodes asked for that could not be interpolated: the adaptive rule at each
        rest = ~self.final[panel_idx, node_idx]
        if rest.any():
            self._adaptive_at(panel_idx[rest], node_idx[rest])
        self.lk[panels], self.lg[panels] = panel_logs(self.edges[panels], self.v[panels])

    def _kink_points(self, idx: np.ndarray, total: float) -> np.ndarray:
        """Kinks at which to split the panels ``idx`` of an integral ``total``: those inside the
        panels that carry mass and whose log m the 15-node and the 7-node interpolants disagree on by
        more than KINK_TOL (a kink inside makes a polynomial a poor fit; many small kinks do not)."""
        if self.kinks.size == 0:
            return np.empty(0)
        a, b = self.edges[idx, 0], self.edges[idx, 1]
        lo = np.searchsorted(self.kinks, a, side="right")
        hi = np.searchsorted(self.kinks, b, side="left")
        with np.errstate(invalid="ignore", over="ignore"):
            share = np.where(np.isfinite(self.lk[idx]), np.exp(self.lk[idx] - total), 0.0)
        cand = np.flatnonzero((hi > lo) & (share > BULK_TAIL) & np.isfinite(self.v[idx]).all(axis=1))
        if cand.size == 0:
            return np.empty(0)
        v = self.v[idx[cand]]
        f15 = apply_rows(v, _interpolation(False))
        f7 = apply_rows(v[:, GAUSS_IDX], _interpolation(True))
        top = f15.max(axis=1, keepdims=True)
        gap = np.where(f15 > top - 20.0, np.abs(f15 - f7), 0.0).max(axis=1)
        bad = cand[gap > KINK_TOL]
        out = []
        for p in bad:                         # all its kinks, or MAX_KINKS_PER_PANEL spread over them
            k = self.kinks[lo[p]:hi[p]]
            if k.size > MAX_KINKS_PER_PANEL:
                k = k[np.linspace(0, k.size - 1, MAX_KINKS_PER_PANEL).astype(int)]
            out.append(k)
        return np.concatenate(out) if out else np.empty(0)

    def integrate(self, a: float, b: float, rtol: float = 1e-3, max_rounds: int = 80) -> LogIntegral:
        """log ∫_a^b m(θ) dθ to a relative error ``rtol`` in θ and ``rtol`` in the nuisance."""
        return self.integrate_many([(a, b)], rtol, max_rounds)[0]

    def integrate_many(self, intervals, rtol: float = 1e-3, max_rounds: int = 80) -> list[LogIntegral]:
        """:meth:`integrate` for several intervals at once: every round gathers the panels to bisect,
        the kinks to add and the nodes to escalate of all intervals not yet converged, and evaluates
        them in one batch (a likelihood call costs mostly its fixed overhead)."""
        intervals = [(float(a), float(b)) for a, b in intervals]
        self.split_at([x for iv in intervals for x in iv])
        active = list(range(len(intervals)))
        for _ in range(max_rounds):
            bisect_left: set[float] = set()
            kinks: list[np.ndarray] = []
            escalate: dict[tuple[float, int], float] = {}
            still = []
            for n in active:
                a, b = intervals[n]
                idx = self.within(a, b)
                total = float(logsumexp(self.lk[idx])) if idx.size else -np.inf
                if not np.isfinite(total):
                    continue
                theta_err, _, node_err = self.errors(idx, total)
                if theta_err.sum() > rtol:
                    worst = theta_err > max(rtol / (4 * idx.size), 0.05 * theta_err.max())
                    bisect_left.update(self.edges[idx[worst], 0].tolist())
                    still.append(n)
                    continue
                k = self._kink_points(idx, total)
                if k.size:
                    kinks.append(k)
                    still.append(n)
                    continue
                open_ = ~self.final[idx]
                if node_err.sum() <= rtol or not open_.any():
                    continue
                # the open nodes carrying most of the error, until what is left is below rtol / 2
                flat = np.where(open_, node_err, 0.0).ravel()
                order = np.argsort(flat)[::-1]
                n_pick = int(np.searchsorted(np.cumsum(flat[order]), node_err.sum() - 0.5 * rtol)) + 1
                pick = order[:n_pick][flat[order[:n_pick]] > 0]
                if pick.size == 0:
                    continue
                for p, j in zip(idx[pick // 15], pick % 15, strict=True):
                    escalate[(float(self.edges[p, 0]), int(j))] = float(self.edges[p, 1])
                still.append(n)
            if not still:
                break
            active = still
            if kinks:
                self.split_at(np.concatenate(kinks))
            if bisect_left:
                self.bisect(np.flatnonzero(np.isin(self.edges[:, 0], list(bisect_left))))
            if escalate:                         # panels unchanged by this round's splits only
                left = np.array([k[0] for k in escalate])
                right = np.array(list(escalate.values()))
                node = np.array([k[1] for k in escalate])
                p = np.searchsorted(self.edges[:, 0], left)
                ok = (p < self.n_panels) & (self.edges[np.minimum(p, self.n_panels - 1), 0] == left) \
                    & (self.edges[np.minimum(p, self.n_panels - 1), 1] == right)
                if ok.any():
                    self._escalate(p[ok], node[ok])
        return [self.summary(a, b) for a, b in intervals]

    def summary(self, a: float, b: float) -> LogIntegral:
        """The integral over [a, b] from the panels as they stand (a and b must be edges)."""
        idx = self.within(a, b)
        total = float(logsumexp(self.lk[idx])) if idx.size else -np.inf
        if not np.isfinite(total):
            return LogIntegral(a, b, total, 0.0, 0.0, 0.0, int(idx.size))
        theta_err, nuis_err, _ = self.errors(idx, total)
        return LogIntegral(a, b, total, float(np.log1p(theta_err.sum())), float(np.log1p(nuis_err.sum())),
                           self.rounding(idx, total), int(idx.size))


@lru_cache(maxsize=2)
def _interpolation(gauss: bool, n: int = 33) -> np.ndarray:
    """Matrix (n, nodes): Lagrange interpolation from the 15 Kronrod (or 7 Gauss) nodes of [−1, 1]
    onto n equispaced points."""
    x = KRONROD_NODES[GAUSS_IDX] if gauss else KRONROD_NODES
    t = np.linspace(-1.0, 1.0, n)
    B = np.empty((n, x.size))
    for j in range(x.size):
        others = np.delete(x, j)
        B[:, j] = np.prod((t[:, None] - others[None, :]) / (x[j] - others)[None, :], axis=1)
    return B


@lru_cache(maxsize=4)
def _lagrange_cached(nodes: tuple[int, ...]) -> np.ndarray:
    x = KRONROD_NODES[list(nodes)]
    B = np.empty((15, x.size))
    for j in range(x.size):
        others = np.delete(x, j)
        B[:, j] = np.prod((KRONROD_NODES[:, None] - others[None, :]) / (x[j] - others)[None, :], axis=1)
    return B


def _lagrange(nodes: np.ndarray) -> np.ndarray:
    """Matrix (15, len(nodes)): Lagrange interpolation from a subset of the Kronrod nodes to all 15."""
    return _lagrange_cached(tuple(int(i) for i in nodes))


def mode_and_scale(nuisance: NuisanceIntegral, lower: float = 0.0, upper: float = 1.0,
                   n_grid: int = 17, n_zoom: int = 9, rounds: int = 4) -> tuple[float, float]:
    """Approximate mode of m(θ) on [lower, upper] and the posterior scale there (1/√curvature),
    from the Laplace approximation of log m(θ): the best of ``n_grid`` points, then ``rounds`` of
    ``n_zoom`` points over the bracket around the best (each round shrinks it fourfold)."""
    g = np.linspace(lower, upper, n_grid)
    v = nuisance.laplace(g)
    k = int(np.argmax(v))
    lo, hi = g[max(k - 1, 0)], g[min(k + 1, g.size - 1)]
    for _ in range(rounds):
        g = np.linspace(lo, hi, n_zoom)
        gv = nuisance.laplace(g)
        k = int(np.argmax(gv))
        lo, hi = g[max(k - 1, 0)], g[min(k + 1, g.size - 1)]
        if hi - lo < 1e-7:
            break
    mode = float(g[k])
    h = max((hi - lo), 1e-10)
    pts = np.clip(np.array([mode - h, mode, mode + h]), lower, upper)
    pv = nuisance.laplace(pts)
    d2 = (pv[0] - 2 * pv[1] + pv[2]) / max(((pts[2] - pts[0]) / 2) ** 2, 1e-300)
    scale = float(1.0 / np.sqrt(-d2)) if np.isfinite(d2) and d2 < 0 else float(hi - lo)
    return mode, float(np.clip(scale, 1e-9, upper - lower))


def seed_breakpoints(mode: float, scale: float) -> np.ndarray:
    """Panel edges at mode ± scale·4^k (k = 0 … 8): fine near the mode, coarse in the tails."""
    steps = scale * 4.0 ** np.arange(0, 9)
    return np.concatenate([[mode], mode - steps, mode + steps])
