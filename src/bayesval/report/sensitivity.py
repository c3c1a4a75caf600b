"""Figures of the sensitivity analysis and the validity domain, as PNG bytes (same layout machinery
as :mod:`bayesval.report.figures`).

- :func:`sensitivity_bars`: per test case and metric, the Sobol' indices of d (ST bars with their
  bootstrap interval, S1 as a dot with its interval) or Morris mu* with its interval, per parameter;
- :func:`validity_curves`: d against one uncertain parameter with ε and the intervals where d ≤ ε.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from bayesval.report.figures import COLOURS, _grid, _no_data, _png, _styled, _window


def sensitivity_bars(indices: Mapping[str, Mapping[str, Mapping[str, Any]]], method: str = "sobol") -> bytes:
    """``indices``: ``{TC: {metric: {parameter: {"S1", "S1_conf", "ST", "ST_conf"}}}}`` (Sobol') or
    ``{... {parameter: {"mu_star", "mu_star_conf", "sigma"}}}`` (Morris), as in ``sensitivity.json``."""
    return _png(_bars_figure(indices, method))


@_styled
def _bars_figure(indices, method: str):
    panels = [(tc, m, v) for tc, by_metric in indices.items() for m, v in by_metric.items()]
    sobol = method == "sobol"
    key = ({"ST (total)": Patch(color=COLOURS["reference"], alpha=0.7),
            "S1 (first order)": Line2D([], [], ls="", marker="o", ms=4, color="black"),
            "interval": Line2D([], [], color="black", lw=1)} if sobol else
           {"mu*": Patch(color=COLOURS["reference"], alpha=0.7),
            "interval": Line2D([], [], color="black", lw=1)})
    g = _grid([f"{tc} · {m}" for tc, m, _ in panels], key=list(key),
              ylabel="Sobol' index of d" if sobol else "Morris mu* of d")
    for ax, (_, _, values) in zip(g.axes, panels, strict=False):
        names = [n for n, v in values.items() if isinstance(v, Mapping)]
        if not names:
            _no_data(ax)
            continue
        x = np.arange(len(names))
        main = "ST" if sobol else "mu_star"
        h = np.array([values[n][main] for n in names], float)
        err = np.array([values[n][f"{main}_conf"] for n in names], float)
        if not np.isfinite(h).any():
            _no_data(ax, "non-finite d")
            continue
        ax.bar(x, np.nan_to_num(h), width=0.6, color=COLOURS["reference"], alpha=0.7)
        ax.errorbar(x, h, yerr=np.nan_to_num(err), ls="", color="black", lw=1, capsize=2)
        if sobol:
            s1 = np.array([values[n]["S1"] for n in names], float)
            s1e = np.array([values[n]["S1_conf"] for n in names], float)
            ax.errorbar(x + 0.2, s1, yerr=np.nan_to_num(s1e), ls="", marker="o", ms=3, color="black", lw=1)
            ax.set_ylim(-0.05, 1.1)
        ax.set_xticks(x, names, rotation=20, fontsize=6)
    g.key(key)
    return g.fig


def validity_curves(items: Sequence[dict[str, Any]], parameter: str) -> bytes:
    """d against ``parameter``: each item ``label``, ``x`` and ``d`` (the model's d on a grid of the
    parameter, sorted), ``eps`` and ``intervals`` (``[[lo, hi], ...]`` where d ≤ ε), shaded."""
    return _png(_curves_figure(items, parameter))


@_styled
def _curves_figure(items: Sequence[dict[str, Any]], parameter: str):
    key = {"d": Line2D([], [], color=COLOURS["abstract"], lw=1.2),
           "ε": Line2D([], [], color=COLOURS["eps"], lw=1.2),
           "d ≤ ε": Patch(color=COLOURS["rope"], alpha=0.25)}
    g = _grid([it["label"] for it in items], key=list(key), xlabel=parameter, ylabel="d")
    for ax, it in zip(g.axes, items, strict=False):
        x, d = np.asarray(it["x"], float), np.asarray(it["d"], float)
        ok = np.isfinite(d)
        if not ok.any():
            _no_data(ax, "non-finite d")
            continue
        eps = float(it["eps"])
        for lo, hi in it.get("intervals", ()):
            ax.axvspan(lo, hi, color=COLOURS["rope"], alpha=0.25, lw=0)
        ax.plot(x[ok], d[ok], color=COLOURS["abstract"], lw=1.2)
        ax.axhline(eps, color=COLOURS["eps"], lw=1.2)
        ax.set_xlim(float(x.min()), float(x.max()))
        ax.set_ylim(*_window(min(float(d[ok].min()), eps), max(float(d[ok].max()), eps)))
    g.key(key)
    return g.fig
