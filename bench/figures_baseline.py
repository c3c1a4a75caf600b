"""Yardstick of bench_figures.py: the report figures module as it was before the fixed-layout rewrite
(commit 25eb7df), kept verbatim below (not used by the package).

The report's figures (thesis Figs. 5.2–5.9, B.1–B.3, and two beyond the thesis), as PNG bytes.

Matplotlib with the Agg backend; small DPI; one figure per grid of metrics so that the whole report
renders in a few seconds. Every function takes plain arrays/dicts (from the study result) and
returns PNG bytes; :func:`png_data_uri` turns them into an inline ``data:`` URI for the HTML.
"""

from __future__ import annotations

import base64
import io
import math
from collections.abc import Mapping, Sequence
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.ticker  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402

DPI = 72
COLOURS = {
    "reference": "#1f77b4",
    "abstract": "#d62728",
    "eps": "#ff7f0e",
    "rope": "#2ca02c",
    "hdi": "black",
    "data": "0.35",
}
NCOLS = 4


def png_data_uri(png: bytes) -> str:
    """``data:image/png;base64,...`` for an ``<img src=...>``."""
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def _png(fig) -> bytes:
    """Render and close ``fig`` (fixed margins: text-extent layout is the slow part of matplotlib)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)
    plt.close(fig)
    return buf.getvalue()


def _layout(fig, top: float = 0.8) -> None:
    """Fixed subplot spacing for the metric grids (instead of tight_layout)."""
    nrows = fig.axes[0].get_gridspec().nrows if fig.axes else 1
    fig.subplots_adjust(
        left=0.05, right=0.985, bottom=0.16 / nrows, top=1 - (1 - top) / nrows, wspace=0.28, hspace=0.8
    )


def _hist(ax, x: np.ndarray, bins: int, colour: str, alpha: float, density: bool = True) -> None:
    """A filled histogram drawn as one artist (``ax.hist`` draws one patch per bin, which is slow)."""
    counts, edges = np.histogram(x, bins=bins, density=density)
    ax.stairs(counts, edges, fill=True, color=colour, alpha=alpha)


def _grid(n: int, height: float = 2.5, width: float = 12.0):
    ncols = min(NCOLS, max(n, 1))
    nrows = math.ceil(max(n, 1) / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(width, height * nrows), squeeze=False)
    flat = axes.ravel()
    for ax in flat[n:]:
        ax.set_visible(False)
    return fig, flat


def _title(ax, label: str, extra: str = "") -> None:
    ax.set_title(label + (f"\n{extra}" if extra else ""), fontsize=8)
    ax.tick_params(labelsize=7)
    if ax.get_xscale() == "linear":
        ax.locator_params(axis="x", nbins=4)
    if ax.get_yscale() == "linear":
        ax.locator_params(axis="y", nbins=4)
    ax.minorticks_off()


def _no_data(ax, text: str = "no analysis") -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, fontsize=8, color="0.4")
    ax.set_xticks([])
    ax.set_yticks([])


# ----- inputs ---------------------------------------------------------------------------------
def uncertain_histograms(values: Mapping[str, np.ndarray]) -> bytes:
    """Fig. 5.2: histogram of each sampled uncertain parameter (e.g. payload fraction ~ U(0, 1))."""
    names = list(values)
    fig, axes = _grid(len(names), height=2.6, width=4.0 * min(len(names), NCOLS) + 0.5)
    for ax, name in zip(axes, names, strict=False):
        v = np.asarray(values[name], dtype=float)
        v = v[np.isfinite(v)]
        _hist(ax, v, min(30, max(5, int(np.sqrt(v.size)))), COLOURS["reference"], 0.8, density=False)
        ax.set_xlabel(name, fontsize=8)
        ax.set_ylabel("count", fontsize=8)
        _title(ax, f"{name} (N = {v.size})")
    _layout(fig)
    return _png(fig)


_SERIES = (
    ("ay1", "tractor lateral acceleration a_y1 [m/s²]"),
    (None, "trajectory"),
    ("yaw_rate1", "tractor yaw rate [rad/s]"),
    ("yaw_rate2", "semitrailer yaw rate [rad/s]"),
    ("ay2", "semitrailer lateral acceleration a_y2 [m/s²]"),
    ("articulation", "articulation angle [rad]"),
)


def _one_sample(ds):
    return ds.isel(sample=0) if "sample" in ds.dims else ds


def vehicle_responses(reference, abstract, title: str) -> bytes:
    """Figs. 5.3–5.5 and B.1–B.3: zero-payload responses and trajectories, abstract vs reference.

    ``reference`` and ``abstract`` are (time,) or one-sample (sample, time) Datasets with the
    variables of :data:`bayesval.vehicles.outputs.VARIABLES`.
    """
    ref, ab = _one_sample(reference), _one_sample(abstract)
    fig, axes = plt.subplots(2, 3, figsize=(12, 5.2))
    for ax, (var, label) in zip(axes.ravel(), _SERIES, strict=True):
        if var is None:
            for ds, name, c in (
                (ref, "reference (I.M.)", COLOURS["reference"]),
                (ab, "abstract (A.M.)", COLOURS["abstract"]),
            ):
                if "x_front_axle" in ds:
                    ax.plot(
                        ds["x_front_axle"], ds["y_front_axle"], color=c, lw=1.2, label=f"{name} front axle"
                    )
                if "x_rear_axle" in ds:
                    ax.plot(
                        ds["x_rear_axle"],
                        ds["y_rear_axle"],
                        color=c,
                        lw=1.0,
                        ls="--",
                        label=f"{name} rear axle",
                    )
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_xlabel("x [m]", fontsize=8)
            ax.set_ylabel("y [m]", fontsize=8)
            ax.legend(fontsize=6, loc="best")
        else:
            for ds, name, c in (
                (ref, "reference (I.M.)", COLOURS["reference"]),
                (ab, "abstract (A.M.)", COLOURS["abstract"]),
            ):
                if var in ds:
                    ax.plot(ds["time"], ds[var], color=c, lw=1.2, label=name)
            ax.set_xlabel("time [s]", fontsize=8)
            if var == "ay1":
                ax.legend(fontsize=7)
        _title(ax, label)
    fig.suptitle(title, fontsize=10)
    fig.subplots_adjust(left=0.06, right=0.985, bottom=0.09, top=0.88, wspace=0.3, hspace=0.45)
    return _png(fig)


# ----- per test case ------------------------------------------------------------------------
def d_histograms(items: Sequence[dict[str, Any]]) -> bytes:
    """Fig. 5.6: histogram (density) of d per metric with the chosen likelihood's fitted pdf.

    Each item: ``label``, ``d`` (array), ``density_x`` and ``density`` (the fitted pdf on a grid, or
    None), ``family_name``.
    """
    fig, axes = _grid(len(items))
    for ax, it in zip(axes, items, strict=False):
        d = np.asarray(it.get("d") if it.get("d") is not None else [], dtype=float)
        if d.size == 0:
            _no_data(ax, "no usable samples")
            _title(ax, it["label"])
            continue
        _hist(ax, d, min(50, max(10, int(np.sqrt(d.size)))), COLOURS["data"], 0.55)
        if it.get("density") is not None:
            ax.plot(it["density_x"], it["density"], color=COLOURS["abstract"], lw=1.4,
                    label=it.get("family_name", ""))
            ax.legend(fontsize=7)
        ax.set_xlabel("d", fontsize=8)
        _title(ax, it["label"], f"N = {d.size}")
    _layout(fig)
    return _png(fig)


def _kde(x: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Gaussian KDE with Scott's bandwidth on an equispaced ``grid``, per row of ``x`` (a 1-D ``x``
    gives one curve). Each row is binned linearly onto the grid extended by 4 bandwidths on both
    sides and convolved with the kernel — O(n + grid²) per row instead of O(n·grid); the binning
    error is far below a figure's resolution."""
    one = np.ndim(x) == 1
    x = np.atleast_2d(np.asarray(x, dtype=float))
    out = np.zeros((x.shape[0], grid.size))
    dx = grid[1] - grid[0]
    for k, row in enumerate(x):
        row = row[np.isfinite(row)]
        if row.size < 2 or np.std(row) == 0:
            continue
        h = 1.06 * np.std(row) * row.size ** (-0.2)
        pad = int(np.ceil(4 * h / dx))
        m = grid.size + 2 * pad
        pos = (row - grid[0]) / dx + pad
        pos = pos[(pos >= 0) & (pos <= m - 1)]
        i = np.minimum(pos.astype(int), m - 2)
        w = pos - i
        counts = np.bincount(i, 1.0 - w, m) + np.bincount(i + 1, w, m)
        offsets = (np.arange(grid.size)[:, None] + pad - np.arange(m)[None, :]) * dx
        out[k] = np.exp(-0.5 * (offsets / h) ** 2) @ counts / (row.size * h * np.sqrt(2 * np.pi))
    return out[0] if one else out


def ppc_grid(items: Sequence[dict[str, Any]]) -> bytes:
    """Fig. 5.7: KDE of observed d (black), of posterior predictive draws (thin blue) and their mean
    (dashed), with the Bayesian p-values Pr(T_sim ≥ T_obs | d) in the title.

    Each item: ``label``, ``d``, ``predictive`` (draws × n array or None), ``p_values``, ``biased``.
    """
    fig, axes = _grid(len(items))
    for ax, it in zip(axes, items, strict=False):
        d = np.asarray(it.get("d") if it.get("d") is not None else [], dtype=float)
        pred = it.get("predictive")
        if d.size == 0 or pred is None:
            _no_data(ax, "no posterior predictive draws")
            _title(ax, it["label"])
            continue
        pred = np.asarray(pred, dtype=float)
        lo = min(np.nanquantile(pred, 0.005), d.min())
        hi = max(np.nanquantile(pred, 0.995), d.max())
        grid = np.linspace(lo, hi, 200)
        dens = _kde(pred, grid)
        segs = np.stack([np.broadcast_to(grid, dens.shape), dens], axis=-1)
        ax.add_collection(LineCollection(segs, colors=COLOURS["reference"], alpha=0.15, linewidths=0.7))
        ax.plot(grid, dens.mean(axis=0), color=COLOURS["reference"], ls="--", lw=1.2, label="mean predictive")
        ax.plot(grid, _kde(d, grid), color="black", lw=1.4, label="observed d")
        pv = it.get("p_values") or {}
        ptxt = ", ".join(f"p_{k}={v:.2f}" for k, v in pv.items() if isinstance(v, int | float))
        _title(ax, it["label"] + (" — BIASED" if it.get("biased") else ""), ptxt)
        ax.set_xlabel("d", fontsize=8)
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(fontsize=6)
    _layout(fig)
    return _png(fig)


def posterior_grid(items: Sequence[dict[str, Any]]) -> bytes:
    """Fig. 5.8: posterior of θ_l with its HDI (black bar) and the ROPE [0, ε] (green band).

    Each item: ``label``, ``theta`` (posterior draws), ``hdi`` (lo, hi), ``hdi_prob``, ``eps``,
    ``decision``.
    """
    fig, axes = _grid(len(items))
    for ax, it in zip(axes, items, strict=False):
        th = it.get("theta")
        if th is None or np.size(th) == 0:
            _no_data(ax, "no posterior draws")
            _title(ax, it["label"])
            continue
        th = np.asarray(th, dtype=float).ravel()
        eps = float(it["eps"])
        _hist(ax, th, 60, COLOURS["reference"], 0.6)
        ax.axvspan(0.0, eps, color=COLOURS["rope"], alpha=0.15, label="ROPE [0, ε]")
        ax.axvline(eps, color=COLOURS["eps"], lw=1.2, label=f"ε = {eps:g}")
        hdi = it.get("hdi")
        if hdi:
            ymax = ax.get_ylim()[1]
            ax.plot(
                hdi,
                [0.05 * ymax] * 2,
                color=COLOURS["hdi"],
                lw=3,
                label=f"{100 * it.get('hdi_prob', 0.95):.0f} % HDI",
            )
        lo, hi = float(np.min(th)), float(np.max(th))
        span = hi - lo or abs(hi) or 1e-3
        ax.set_xlim(
            min(lo - 0.3 * span, eps - 0.1 * span) if eps < lo else max(0.0, lo - 0.3 * span),
            max(hi + 0.3 * span, eps + 0.1 * span) if eps > hi else hi + 0.3 * span,
        )
        _title(
            ax,
            it["label"],
            f"{str(it.get('decision', '')).upper()}  HDI [{hdi[0]:.4g}, {hdi[1]:.4g}]" if hdi else "",
        )
        ax.set_xlabel("θ_l", fontsize=8)
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(fontsize=6)
    _layout(fig)
    return _png(fig)


def posterior_h0(log10_bf01: float | None, prior_h0: float) -> float | None:
    """Pr(H0 | d) = Pr(m = 0 | d) from log10 B01 and the prior (Eq. 2.13), without overflow."""
    if log10_bf01 is None:
        return None
    lo = log10_bf01 + math.log10(prior_h0 / (1.0 - prior_h0))
    if lo > 300:
        return 1.0
    if lo < -300:
        return 0.0
    return 1.0 / (1.0 + 10.0 ** (-lo))


def model_index_grid(items: Sequence[dict[str, Any]], prior_h0: float = 0.5) -> bytes:
    """Fig. 5.9: prior vs posterior probability of the model index m (0: θ_l ≤ ε, 1: θ_l > ε),
    with log10 B01 in the title. Each item: ``label``, ``log10_bf01``, ``error``, ``decision``."""
    fig, axes = _grid(len(items), height=2.3)
    for ax, it in zip(axes, items, strict=False):
        p0 = posterior_h0(it.get("log10_bf01"), prior_h0)
        if p0 is None:
            _no_data(ax, "no model comparison")
            _title(ax, it["label"])
            continue
        x = np.array([0, 1])
        ax.bar(x - 0.18, [prior_h0, 1 - prior_h0], width=0.36, color="0.7", label="prior")
        ax.bar(x + 0.18, [p0, 1 - p0], width=0.36, color=COLOURS["reference"], label="posterior")
        ax.set_xticks(x, ["m=0 (H0)", "m=1 (H1)"])
        ax.set_ylim(0, 1.05)
        err = it.get("error")
        lb = f"log10 B01 = {it['log10_bf01']:.4g}" + (f" ± {err:.2g}" if err is not None else "")
        _title(ax, it["label"], f"{lb}  {str(it.get('decision', '')).upper()}")
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(fontsize=6)
    _layout(fig)
    return _png(fig)


def d_vs_covariate(items: Sequence[dict[str, Any]], covariate: str) -> bytes:
    """Beyond the thesis: d against a sampled parameter (e.g. payload fraction) with the ε line —
    where in the parameter range the abstract model stops being within its limit.

    Each item: ``label``, ``d``, ``x`` (covariate values of the same samples), ``eps``.
    """
    fig, axes = _grid(len(items))
    for ax, it in zip(axes, items, strict=False):
        d, x = it.get("d"), it.get("x")
        if d is None or x is None or np.size(d) == 0:
            _no_data(ax)
            _title(ax, it["label"])
            continue
        d, x = np.asarray(d, float), np.asarray(x, float)
        above = d > it["eps"]
        ax.scatter(x[~above], d[~above], s=3, color=COLOURS["rope"], alpha=0.6)
        ax.scatter(x[above], d[above], s=3, color=COLOURS["abstract"], alpha=0.6)
        ax.axhline(it["eps"], color=COLOURS["eps"], lw=1.2)
        ax.set_xlabel(covariate, fontsize=8)
        ax.set_ylabel("d", fontsize=8)
        _title(ax, it["label"], f"{100 * above.mean():.0f} % of samples above ε = {it['eps']:g}")
    _layout(fig)
    return _png(fig)


_DEC_Y = {"valid": 0, "inconclusive": 1, "invalid": 2}


def eps_scan_grid(items: Sequence[dict[str, Any]]) -> bytes:
    """Beyond the thesis: log10 B01 against ε (left axis) and both decisions against ε (markers:
    green valid, yellow inconclusive, red invalid; circles model comparison, squares parameter
    estimation). Each item: ``label``, ``scan`` (the results.json ``eps_scan``), ``eps``."""
    fig, axes = _grid(len(items))
    colour = {"valid": "#2ca02c", "inconclusive": "#e6b800", "invalid": "#d62728"}
    for ax, it in zip(axes, items, strict=False):
        scan = it.get("scan")
        if not scan:
            _no_data(ax, "no ε scan")
            _title(ax, it["label"])
            continue
        e = np.asarray(scan["eps"], float)
        lb = np.array([np.nan if v is None else v for v in scan["log10_bf01"]], float)
        ax.plot(e, lb, color="black", lw=1.2)
        ax.axhline(0, color="0.6", lw=0.6)
        ax.axvline(it["eps"], color=COLOURS["eps"], lw=1.0, ls=":")
        for k, (key, marker) in enumerate((("mc_decision", "o"), ("pe_decision", "s"))):
            decs = list(scan.get(key) or [])
            ok = np.array([dec in colour for dec in decs], dtype=bool)
            if ok.any():  # a strip of decision markers along the bottom (y in axes fraction)
                ax.scatter(
                    e[: len(decs)][ok],
                    np.full(ok.sum(), 0.06 + 0.09 * k),
                    marker=marker,
                    s=14,
                    c=[colour[dec] for dec in decs if dec in colour],
                    transform=ax.get_xaxis_transform(),
                    clip_on=False,
                    zorder=3,
                )
        ax.set_xscale("log")
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_xlabel("ε", fontsize=8)
        ax.set_ylabel("log10 B01", fontsize=8)
        ax.set_yscale("symlog", linthresh=1.0)
        _title(
            ax,
            it["label"],
            f"log10 B01 at ε = {it['eps']:g}: {np.interp(np.log(it['eps']), np.log(e), lb):.3g}"
            if np.isfinite(lb).all()
            else "",
        )
    _layout(fig)
    return _png(fig)
