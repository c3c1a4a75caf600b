"""Figures of the sensitivity analysis and the validity domain, as PNG bytes (same layout machinery
as :mod:`bayesval.report.figures`).

- :func:`sensitivity_bars`: per test case and metric, the Sobol' indices of d (ST bars with their
  bootstrap interval, S1 as a dot with its interval) or Morris mu* with its interval, per parameter;
- :func:`validity_curves`: d against one uncertain parameter with ε and the intervals where d ≤ ε;
  :func:`sentence` and :func:`validity_html` put a test case's validity domain in words;
- :func:`validity_maps`: with several uncertain parameters, the metamodel's mean d over the two most
  influential ones (shortest GP length scales) with the boundary d = ε and P(d ≤ ε) = 0.9;
  :func:`share_sentence` says the valid shares in words.
"""

from __future__ import annotations

import html
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from bayesval.report.figures import COLOURS, _grid, _no_data, _png, _styled, _window, png_data_uri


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


def sentence(tc: str, parameter: str, domain: Mapping[str, Mapping[str, Any]], labels: Mapping[str, str]
             | None = None) -> str:
    """"TC1 is valid for payload_fraction in [0, 0.63] on the off-tracking; for all other metrics over
    the whole range" — one sentence of a test case's validity domain (``labels``: metric names)."""
    labels = labels or {}
    whole, nowhere, partly = [], [], []
    for m, v in domain.items():
        iv = v["intervals"][parameter]
        lo, hi = v["range"]
        if len(iv) == 1 and iv[0][0] == lo and iv[0][1] == hi:
            whole.append(m)
        elif not iv:
            nowhere.append(m)
        else:
            text = " ∪ ".join(f"[{a:.3g}, {b:.3g}]" for a, b in iv)
            partly.append(f"for {parameter} in {text} on {labels.get(m, m)}")
    parts = list(partly)
    if nowhere:
        parts.append("nowhere in the range on " + ", ".join(labels.get(m, m) for m in nowhere))
    if whole:
        everything = not partly and not nowhere
        parts.append(("for every metric" if everything else "for all other metrics" if len(whole) > 1
                      or not (partly or nowhere) else f"on {labels.get(whole[0], whole[0])}")
                     + " over the whole range")
    return f"{tc} is valid " + "; ".join(parts) + "."


def validity_maps(items: Sequence[dict[str, Any]]) -> bytes:
    """Per item ``label`` and ``map`` (:func:`bayesval.study.validity_metamodel.gp_validity_domain`):
    the metamodel's mean d over two parameters, the contour d = ε, P(d ≤ ε) = level dashed, the runs."""
    return _png(_maps_figure(items))


@_styled
def _maps_figure(items: Sequence[dict[str, Any]]):
    key = {"d = ε (mean)": Line2D([], [], color="black", lw=1.4),
           "P(d ≤ ε) = 0.9": Line2D([], [], color="black", lw=1.0, ls="--"),
           "model runs": Line2D([], [], ls="", marker=".", ms=3, color="0.3"),
           "d ≤ ε": Patch(color=COLOURS["rope"], alpha=0.25)}
    g = _grid([it["label"] for it in items], key=list(key))
    for ax, it in zip(g.axes, items, strict=False):
        mp = it["map"]
        x, y = np.asarray(mp["x"], float), np.asarray(mp["y"], float)
        mean, p, eps = np.asarray(mp["mean"], float), np.asarray(mp["p"], float), float(mp["eps"])
        if not np.isfinite(mean).any():
            _no_data(ax, "non-finite d")
            continue
        ax.pcolormesh(x, y, mean, cmap="Greys", shading="gouraud", alpha=0.5)
        ax.contourf(x, y, (mean <= eps).astype(float), levels=[0.5, 1.5], colors=[COLOURS["rope"]],
                    alpha=0.25)
        if mean.min() < eps < mean.max():
            ax.contour(x, y, mean, levels=[eps], colors="black", linewidths=1.4)
        level = float(it.get("level", 0.9))
        if p.min() < level < p.max():
            ax.contour(x, y, p, levels=[level], colors="black", linewidths=1.0, linestyles="--")
        px, py = mp["points"]
        ax.plot(px, py, ls="", marker=".", ms=2, color="0.3")
        ax.set_xlim(float(x.min()), float(x.max()))
        ax.set_ylim(float(y.min()), float(y.max()))
        ax.set_xlabel(mp["parameters"][0], fontsize=7)
        ax.set_ylabel(mp["parameters"][1], fontsize=7)
    g.key(key)
    return g.fig


def _percent(v: float) -> str:
    return f"{100 * v:.0f} %"


def share_sentence(tc: str, domain: Mapping[str, Mapping[str, Any]], labels: Mapping[str, str]
                   | None = None) -> str:
    """"TC1 is valid on 61 % of the parameter distribution (61 % with probability ≥ 0.9) on the rise
    time; on all other metrics over the whole distribution" — a test case's metamodel domain in words
    (whole: the predictive mean ≤ ε on every draw and P ≥ level on all of them)."""
    labels = labels or {}
    whole, nowhere, partly = [], [], []
    for m, v in domain.items():
        share, sure = v["valid_share"], v["p_valid_share"]
        if share == 1.0 and sure == 1.0:
            whole.append(m)
        elif share == 0.0:
            nowhere.append(m)
        else:
            partly.append(f"on {_percent(share)} of the parameter distribution ({_percent(sure)} with "
                          f"probability ≥ {v.get('level', 0.9):g}) on {labels.get(m, m)}")
    parts = list(partly)
    if nowhere:
        parts.append("nowhere in the parameter distribution on "
                     + ", ".join(labels.get(m, m) for m in nowhere))
    if whole:
        parts.append(("for every metric" if not (partly or nowhere) else "for all other metrics"
                      if len(whole) > 1 else f"on {labels.get(whole[0], whole[0])}")
                     + " over the whole distribution")
    return f"{tc} is valid " + "; ".join(parts) + "."


def _several(doms: Mapping[str, Mapping[str, Any]]) -> bool:
    return "intervals" not in next(iter(doms.values()))


def validity_figure(case) -> tuple:
    """(figure function, arguments) of a test case's validity domain (its ``validity_domain`` record)."""
    if _several(case.validity_domain):
        return validity_maps, ([{"label": case.metrics[k].label if k in case.metrics else k, "map": d["map"],
                                 "level": d.get("level", 0.9)} for k, d in case.validity_domain.items()],)
    items = []
    parameter = ""
    for key, dom in case.validity_domain.items():
        parameter = next(iter(dom["intervals"]))
        x, d = dom["curve"]
        items.append({"label": case.metrics[key].label if key in case.metrics else key, "x": x, "d": d,
                      "eps": dom["epsilon"], "intervals": dom["intervals"][parameter]})
    return validity_curves, (items, parameter)


def validity_html(name: str, case, png: bytes | None) -> str:
    """The validity-domain part of a test case's section: its sentence, the method, the figure."""
    doms = case.validity_domain
    if _several(doms):
        return _several_html(name, case, png)
    parameter = next(iter(next(iter(doms.values()))["intervals"]))
    labels = {k: m.label for k, m in case.metrics.items()}
    method = next(iter(doms.values()))["method"]
    out = [f"<h3>Validity domain: where d ≤ ε in {html.escape(parameter)}</h3>",
           f'<p class="verdict">{html.escape(sentence(name, parameter, doms, labels))}</p>',
           f"<p>{html.escape(method)}; the curves are the models' d on the grid, shaded where d ≤ ε.</p>"]
    if png is not None:
        out.append(f'<img alt="{html.escape(name)} d against {html.escape(parameter)} with the validity '
                   f'domain" src="{png_data_uri(png)}">')
    return "".join(out)


def _several_html(name: str, case, png: bytes | None) -> str:
    doms = case.validity_domain
    labels = {k: m.label for k, m in case.metrics.items()}
    first = next(iter(doms.values()))
    held = [f"{labels.get(k, k)} {d['holdout']['max_abs_error']:.2g} (ε {d['epsilon']:g})"
            for k, d in doms.items() if d["holdout"].get("max_abs_error") is not None]
    above = [labels.get(k, k) for k, d in doms.items() if d["holdout"].get("error_below_epsilon") is False]
    fixed = first["map"].get("fixed") or {}
    out = [f"<h3>Validity domain: where d ≤ ε over {html.escape(', '.join(first['parameters']))}</h3>",
           f'<p class="verdict">{html.escape(share_sentence(name, doms, labels))}</p>',
           f"<p>{html.escape(first['method'])}.</p>",
           "<p>" + html.escape("Held-out check, largest |metamodel − model| of d on "
                               f"{first['holdout']['runs']} runs not used in the fit: " + "; ".join(held)
                               + ". ")
           + (html.escape("Not below ε on: " + ", ".join(above) + " — the shares there are not to be "
                          "trusted.") if above else "Below ε on every metric.") + "</p>",
           "<p>" + html.escape("Maps: the metamodel's mean d over the two most influential parameters (the "
                               "shortest Gaussian-process length scales in quantile units), shaded where "
                               "d ≤ ε" + (", the others at their medians (" + ", ".join(
                                   f"{k} = {v:.3g}" for k, v in fixed.items()) + ")" if fixed else "")
                               + ".") + "</p>"]
    if png is not None:
        out.append(f'<img alt="{html.escape(name)} validity domain over two parameters" '
                   f'src="{png_data_uri(png)}">')
    return "".join(out)
