"""The marginal posterior of θ tabulated from the evidence panels, and its HDI with an error estimate.

Within each panel, log m(θ) is the polynomial through its 15 Kronrod nodes (barycentric Lagrange
interpolation; a panel ends at every kink, so the polynomial only has to follow smooth pieces).
Each panel's mass is its Gauss–Kronrod integral; within the panel the CDF follows the interpolant
on a fine grid. The HDI is computed three more times — from the polynomial through the 7 Gauss
nodes only, from the second ("low") nuisance estimate at the nodes, and on a grid of half the
resolution — and the differences are the error estimate of its bounds (conservative: the 15-node
interpolant is far more accurate than the 7-node one).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from bayesval.hypothesis.hdi import highest_density_region, shortest_interval
from bayesval.hypothesis.quadrature.panels import ThetaPanels
from bayesval.hypothesis.quadrature.rules import GAUSS_IDX, KRONROD_NODES, KRONROD_WEIGHTS, apply_rows

#: fine-grid points per panel (both ends included), and in the panels that hold a bound of the HDI
#: or of the highest-density region (the interpolant is evaluated, no new likelihood evaluations)
N_FINE = 65
N_FOCUS = 2049
#: panels with less than this share of the mass at either end of [0, 1] are left off the grid
GRID_TAIL = 1e-15


@lru_cache(maxsize=8)
def _barycentric(n_fine: int, gauss: bool) -> np.ndarray:
    """Matrix (n_fine, nodes) of Lagrange interpolation from the Kronrod (or Gauss) nodes of
    [−1, 1] onto n_fine equispaced points, in barycentric form."""
    x = KRONROD_NODES[GAUSS_IDX] if gauss else KRONROD_NODES
    w = np.array([1.0 / np.prod(x[j] - np.delete(x, j)) for j in range(x.size)])
    t = np.linspace(-1.0, 1.0, n_fine)
    d = t[:, None] - x[None, :]
    exact = np.isclose(d, 0.0, atol=1e-15)
    with np.errstate(divide="ignore", invalid="ignore"):
        c = w[None, :] / d
        B = c / c.sum(axis=1, keepdims=True)
    rows = exact.any(axis=1)
    B[rows] = exact[rows].astype(float)
    return B


@dataclass
class GridPosterior:
    """Normalised density and CDF of θ on a grid (several points per panel, edges repeated)."""

    theta: np.ndarray
    density: np.ndarray
    cdf: np.ndarray

    def draws(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """iid draws by inverse-CDF interpolation."""
        return np.interp(rng.random(n), self.cdf, self.theta)

    def region(self, prob: float) -> list[tuple[float, float]]:
        """The highest-density region holding ``prob``, as disjoint intervals."""
        return highest_density_region(self.theta, self.density, self.cdf, prob)

    def hdi(self, prob: float) -> tuple[float, float]:
        """The shortest interval holding ``prob``. Where the highest-density region is one interval it
        *is* the shortest interval, and better conditioned (its bounds are level crossings, while
        the width of an interval barely changes as it slides near the optimum): it is used then."""
        region = self.region(prob)
        if len(region) == 1:
            return region[0]
        return shortest_interval(self.theta, self.cdf, prob)


def _grid(edges: np.ndarray, logv: np.ndarray, mass: np.ndarray, gauss: bool,
          n_fine: np.ndarray) -> GridPosterior:
    """Posterior on ``n_fine[p]`` points in panel p from log m at the panel's nodes and its mass."""
    start = np.concatenate([[0.0], np.cumsum(mass)[:-1]])
    total = float(np.sum(mass))
    thetas, dens, cdfs = [], [], []
    for n in np.unique(n_fine):
        sel = np.flatnonzero(n_fine == n)
        t, d, c = _panel_grid(edges[sel], logv[sel], mass[sel], start[sel], gauss, int(n))
        thetas.append((sel, t))
        dens.append(d)
        cdfs.append(c)
    order = np.argsort(np.concatenate([sel for sel, _ in thetas]), kind="stable")
    rows_t = [row for _, t in thetas for row in t]
    rows_d = [row for d in dens for row in d]
    rows_c = [row for c in cdfs for row in c]
    theta = np.concatenate([rows_t[i] for i in order])
    density = np.concatenate([rows_d[i] for i in order])
    cdf = np.concatenate([rows_c[i] for i in order])
    return GridPosterior(theta, density / total, np.minimum(cdf / total, 1.0))


def _panel_grid(edges, logv, mass, start, gauss: bool, n_fine: int):
    """Per-panel arrays (P, n_fine) of θ, unnormalised density and CDF."""
    nodes = logv[:, GAUSS_IDX] if gauss else logv
    finite = np.isfinite(nodes).all(axis=1)
    t = np.linspace(-1.0, 1.0, n_fine)
    mid, half = 0.5 * (edges[:, 0] + edges[:, 1]), 0.5 * (edges[:, 1] - edges[:, 0])
    theta = mid[:, None] + half[:, None] * t[None, :]
    logd = np.full(theta.shape, -np.inf)
    if finite.any():
        logd[finite] = apply_rows(nodes[finite], _barycentric(n_fine, gauss))
    x_nodes = KRONROD_NODES[GAUSS_IDX] if gauss else KRONROD_NODES
    for p in np.flatnonzero(~finite):          # a support edge inside: linear in the density
        ok = np.isfinite(nodes[p])
        if ok.any():
            top = np.max(nodes[p][ok])
            d = np.interp(t, x_nodes[ok], np.exp(nodes[p][ok] - top), left=0.0, right=0.0)
            with np.errstate(divide="ignore"):
                logd[p] = np.log(d) + top
    top = np.max(logd, axis=1, keepdims=True)
    top = np.where(np.isfinite(top), top, 0.0)
    dens = np.exp(np.minimum(logd - top, 50.0))
    steps = 0.5 * (dens[:, 1:] + dens[:, :-1]) * np.diff(theta, axis=1)
    cum = np.concatenate([np.zeros((dens.shape[0], 1)), np.cumsum(steps, axis=1)], axis=1)
    scale = np.where(cum[:, -1] > 0, mass / np.where(cum[:, -1] > 0, cum[:, -1], 1.0), 0.0)
    return theta, dens * scale[:, None], start[:, None] + cum * scale[:, None]


@dataclass
class TabulatedPosterior:
    """Marginal posterior of θ from the evidence panels, with the conditional nuisance mode z*(θ)
    and Hessian at every node (for the joint draws)."""

    edges: np.ndarray                     # (P, 2) panels on the grid
    grid: GridPosterior                   # 15-node interpolant, N_FINE points per panel
    grid_gauss: GridPosterior             # 7-node interpolant
    grid_low: GridPosterior               # second nuisance estimate at the nodes
    grid_coarse: GridPosterior            # half the grid resolution
    mean: float                           # posterior mean of θ (Gauss–Kronrod)
    mass_error: float                     # relative error estimate of the panel masses (θ rule)
    node_theta: np.ndarray                # (K,) sorted nodes of the grid's panels
    node_z: np.ndarray                    # (K, D)
    node_hess: np.ndarray                 # (K, D, D)
    _cache: dict = field(default_factory=dict, repr=False)

    @classmethod
    def from_panels(cls, panels: ThetaPanels, prob: float | None = None) -> TabulatedPosterior:
        """The posterior on the panels; with ``prob``, at N_FOCUS points in the panels that hold the
        bounds of its HDI and highest-density region."""
        whole = panels.summary(0.0, 1.0)
        log_z = whole.log_value
        with np.errstate(invalid="ignore", over="ignore"):
            mass = np.where(np.isfinite(panels.lk), np.exp(panels.lk - log_z), 0.0)
        c = np.cumsum(mass)
        i0 = int(np.searchsorted(c, GRID_TAIL * c[-1]))
        i1 = int(min(np.searchsorted(c, (1.0 - GRID_TAIL) * c[-1]), len(c) - 1))
        sel = np.arange(i0, i1 + 1)
        edges, v, low, m = panels.edges[sel], panels.v[sel], panels.low[sel], mass[sel]
        n_fine = np.full(sel.size, N_FINE)
        if prob is not None:
            rough = _grid(edges, v, m, False, n_fine)
            points = [b for iv in rough.region(prob) for b in iv] + list(rough.hdi(prob))
            i = np.clip(np.searchsorted(edges[:, 0], points, side="right") - 1, 0, sel.size - 1)
            n_fine[np.unique(i)] = N_FOCUS
        grids = (_grid(edges, v, m, False, n_fine), _grid(edges, v, m, True, n_fine),
                 _grid(edges, low, m, False, n_fine), _grid(edges, v, m, False, (n_fine + 1) // 2))
        nodes = panels.nodes()
        half = 0.5 * (panels.edges[:, 1] - panels.edges[:, 0])
        with np.errstate(invalid="ignore", over="ignore"):
            w = np.where(np.isfinite(panels.v), np.exp(panels.v - log_z), 0.0)
        w = w * KRONROD_WEIGHTS * half[:, None]
        mean = float(np.sum(w * nodes) / np.sum(w))
        th = nodes[sel].ravel()
        order = np.argsort(th)
        D = panels.z.shape[-1]
        return cls(edges, *grids, mean, float(np.expm1(whole.theta_error)), th[order],
                   panels.z[sel].reshape(th.size, D)[order], panels.hess[sel].reshape(th.size, D, D)[order])

    # -- the HDI -----------------------------------------------------------------------------------
    def hdi(self, prob: float) -> tuple[float, float]:
        """The shortest interval holding ``prob`` of the posterior (the thesis's HDI, §2.1.4)."""
        key = ("hdi", prob)
        if key not in self._cache:
            self._cache[key] = self.grid.hdi(prob)
        return self._cache[key]

    def hdi_error_parts(self, prob: float) -> dict[str, np.ndarray]:
        """The parts of :meth:`hdi_error`: ``interpolation`` (against the 7-node interpolant),
        ``nuisance`` (the second nuisance estimate), ``grid`` (half the grid resolution) and ``mass``
        (a bound moved by the error of the panel masses, δθ = δF / p(θ))."""
        ref = np.array(self.hdi(prob))
        parts = {name: np.abs(np.array(g.hdi(prob)) - ref) for name, g in
                 (("interpolation", self.grid_gauss), ("nuisance", self.grid_low),
                  ("grid", self.grid_coarse))}
        g = self.grid
        inside = (ref > g.theta.min()) & (ref < g.theta.max())
        dens = np.interp(ref, g.theta, g.density)
        with np.errstate(divide="ignore", invalid="ignore"):
            shift = self.mass_error / np.where(dens > 0, dens, 1.0)
        parts["mass"] = np.where(inside & (dens > 0), shift, 0.0)
        return parts

    def hdi_error(self, prob: float) -> tuple[float, float]:
        """Error estimate of the bounds of :meth:`hdi`: the sum of :meth:`hdi_error_parts`."""
        err = sum(self.hdi_error_parts(prob).values())
        return float(err[0]), float(err[1])

    def region(self, prob: float) -> list[tuple[float, float]]:
        """The highest-density region {p(θ) ≥ c} holding ``prob``: one interval per mode it keeps."""
        key = ("region", prob)
        if key not in self._cache:
            self._cache[key] = self.grid.region(prob)
        return self._cache[key]

    def modes(self) -> np.ndarray:
        """θ of the local maxima of the tabulated density (on the fine grid)."""
        x, p = self.grid.theta, self.grid.density
        order = np.argsort(x, kind="stable")
        x, p = x[order], p[order]
        inner = (p[1:-1] > p[:-2]) & (p[1:-1] >= p[2:]) & (p[1:-1] > 1e-3 * p.max())
        m = x[1:-1][inner]
        if p[0] > p[1]:
            m = np.concatenate([[x[0]], m])
        if p[-1] > p[-2]:
            m = np.concatenate([m, [x[-1]]])
        return np.unique(m)

    def panels_at(self, points) -> np.ndarray:
        """Indices (into ``edges``) of the panels containing ``points``."""
        pts = np.atleast_1d(np.asarray(points, dtype=float))
        i = np.searchsorted(self.edges[:, 0], pts, side="right") - 1
        return np.unique(np.clip(i, 0, self.edges.shape[0] - 1))

    # -- densities for the joint draws -------------------------------------------------------------
    def log_density(self, theta: np.ndarray) -> np.ndarray:
        """Log of the normalised tabulated density at ``theta`` (−∞ outside the tabulated range)."""
        g = self.grid
        with np.errstate(divide="ignore"):
            return np.log(np.interp(theta, g.theta, g.density, left=0.0, right=0.0))

    def conditional(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """z*(θ) and a Cholesky factor of Σ(θ) = (−∇²_z log p)⁻¹, linearly interpolated between nodes."""
        from bayesval.hypothesis.quadrature.nuisance import sqrt_cov

        theta = np.asarray(theta, dtype=float)
        D = self.node_z.shape[1]
        z = np.stack([np.interp(theta, self.node_theta, self.node_z[:, d]) for d in range(D)], axis=-1)
        L, _ = sqrt_cov(self.node_hess)
        node_cov = np.einsum("kij,klj->kil", L, L)
        cov = np.empty((theta.size, D, D))
        for i in range(D):
            for j in range(D):
                cov[:, i, j] = np.interp(theta, self.node_theta, node_cov[:, i, j])
        return z, np.linalg.cholesky(cov + 1e-12 * np.eye(D))

