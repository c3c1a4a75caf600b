"""``report.html``: one self-contained page (figures as inline PNG, no external URL) per study.

Sections follow chapter 5 of the thesis: inputs (Tables 5.1, 5.2, 5.4, Fig. 5.2), vehicle responses
at zero payload (Figs. 5.3–5.5, B.1–B.3), then per test case the likelihood (Fig. 5.6, Tables
5.3/5.8/5.12 and the full rankings), posterior predictive checks (Fig. 5.7, Table 5.5), parameter
estimation (Fig. 5.8, Table 5.6), model comparison (Fig. 5.9, Table 5.7), and beyond the thesis d
against the sampled parameter with the ε line and the decisions as functions of ε. Warnings
(diagnostics, excluded metrics, near-tie likelihoods) stand next to the numbers they qualify.
"""

from __future__ import annotations

import html
import time
import warnings
from collections.abc import Callable
from concurrent.futures import Executor, Future
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from bayesval.parallel import InProcessExecutor
from bayesval.report import figures, tables

if TYPE_CHECKING:
    from bayesval.study import MetricAnalysis, StudyResult

N_PREDICTIVE_DRAWS = 30

CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;margin:1.5em auto;
max-width:1250px;color:#222;line-height:1.35;padding:0 1em}
h1{font-size:1.6em}h2{border-bottom:2px solid #ccc;padding-bottom:.2em;margin-top:2em}h3{margin-top:1.5em}
table{border-collapse:collapse;margin:.6em 0 1.2em;font-size:.86em}caption{text-align:left;font-weight:600;
padding:.3em 0}th,td{border:1px solid #ccc;padding:.22em .5em;text-align:left;vertical-align:top}
th{background:#f3f3f3}td.ok{color:#17661f;font-weight:600}td.bad{color:#a31515;font-weight:600}
td.maybe{color:#8a6d00;font-weight:600}tr.note td{background:#fff8e1;color:#6b5200;font-size:.92em}
img{max-width:100%;display:block;margin:.4em 0 1em}.warn{background:#fff8e1;border-left:4px solid #e6b800;
padding:.4em .7em;margin:.5em 0;font-size:.9em}.footnote{font-size:.82em;color:#555}
details{margin:.3em 0}summary{cursor:pointer}.grid{display:flex;flex-wrap:wrap;gap:1.2em}
.grid>div{flex:1 1 380px}code{background:#f3f3f3;padding:0 .2em}
"""


# ----- data extraction from the in-memory result ---------------------------------------------
def _posterior_var(ma: MetricAnalysis):
    idata = ma.idata
    post = getattr(idata, "posterior", None) if idata is not None else None
    if post is None:
        return None
    fam = ma.objects.get("family")
    for name in ("theta", "theta_l", getattr(fam, "location", None)):
        if name and name in post:
            return post[name]
    names = list(post.data_vars)
    return post[names[0]] if names else None


def theta_draws(ma: MetricAnalysis) -> np.ndarray | None:
    """Posterior draws of θ_l of one metric (from its result object or InferenceData)."""
    pe = ma.objects.get("pe")
    for attr in ("theta_draws", "draws", "theta"):
        v = getattr(pe, attr, None)
        if isinstance(v, np.ndarray) and v.size:
            return v.ravel()
    var = _posterior_var(ma)
    return None if var is None else np.asarray(var.values, dtype=float).ravel()


def predictive_draws(ma: MetricAnalysis, n: int = N_PREDICTIVE_DRAWS) -> np.ndarray | None:
    """Up to ``n`` posterior predictive datasets (rows) of one metric."""
    for obj in (ma.objects.get("ppc"), ma.objects.get("pe")):
        for attr in ("y_rep", "predictive", "draws_predictive"):
            v = getattr(obj, attr, None)
            if isinstance(v, np.ndarray) and v.ndim >= 2:
                return v.reshape(-1, v.shape[-1])[:n]
    idata = ma.idata
    pp = getattr(idata, "posterior_predictive", None) if idata is not None else None
    if pp is not None and list(pp.data_vars):
        v = np.asarray(pp[list(pp.data_vars)[0]].values, dtype=float)
        return v.reshape(-1, v.shape[-1])[:n]
    return None


def zero_payload_runs(result: StudyResult) -> dict[str, Any]:
    """Nominal-run (zero-payload) time series: ``{"reference": ds, "<TC>": ds, ...}``.

    Read from the campaign's stored nominal run; if it is not there (e.g. a campaign that kept no
    time series), re-simulated here — one reference run and one abstract run per test case.
    """
    from bayesval.campaign import load_timeseries

    out_dir = result.out_dir / "campaign"
    runs: dict[str, Any] = {}
    try:
        runs["reference"] = load_timeseries(out_dir, "reference", nominal=True)
        for tc in result.analyses:
            runs[tc] = load_timeseries(out_dir, tc, nominal=True)
        return runs
    except Exception:  # not stored: simulate the nominal run now (cheap: one sample)
        runs = {}
    study = getattr(result, "study_obj", None)
    if study is None:
        return {}
    from bayesval.campaign.runner import run_nominal

    res = run_nominal(study)
    return {k: v.isel(sample=0) for k, v in res.timeseries.items()}


# ----- figure items ---------------------------------------------------------------------------
def _label(doc: dict, key: str) -> str:
    return tables.metric_label(doc, key)


def _figures_for_test_case(
    doc: dict, tc: str, per_metric: dict[str, MetricAnalysis], prior_h0: float, covariate: str | None
) -> dict[str, tuple[Callable[..., bytes], tuple]]:
    """The figure grids of one test case as (figure function, its arguments), to be rendered."""
    items = list(per_metric.items())
    hist, ppc, post, mi, dvx, scan = [], [], [], [], [], []
    for key, ma in items:
        lab = _label(doc, key)
        lik = ma.likelihood or {}
        hist.append(
            {
                "label": lab,
                "d": ma.d,
                "family": ma.objects.get("family"),
                "params": lik.get("params"),
                "family_name": lik.get("family", ""),
            }
        )
        ppc.append(
            {
                "label": lab,
                "d": ma.d,
                "predictive": predictive_draws(ma) if ma.objects else None,
                "p_values": (ma.ppc or {}).get("p_values"),
                "biased": (ma.ppc or {}).get("biased"),
            }
        )
        pe = ma.parameter_estimation or {}
        post.append(
            {
                "label": lab,
                "theta": theta_draws(ma) if ma.objects or ma.idata is not None else None,
                "hdi": pe.get("hdi"),
                "hdi_prob": pe.get("hdi_prob", 0.95),
                "eps": ma.eps,
                "decision": pe.get("decision", ""),
            }
        )
        mc = ma.model_comparison or {}
        mi.append(
            {
                "label": lab,
                "log10_bf01": mc.get("log10_bf01"),
                "error": mc.get("log10_bf01_error"),
                "decision": mc.get("decision", ""),
            }
        )
        if covariate:
            dvx.append({"label": lab, "d": ma.d, "x": ma.covariates.get(covariate), "eps": ma.eps})
        scan.append({"label": lab, "scan": ma.eps_scan, "eps": ma.eps})
    out = {
        "hist": (figures.d_histograms, (hist,)),
        "ppc": (figures.ppc_grid, (ppc,)),
        "posterior": (figures.posterior_grid, (post,)),
        "model_index": (figures.model_index_grid, (mi, prior_h0)),
        "eps_scan": (figures.eps_scan_grid, (scan,)),
    }
    if covariate:
        out["d_vs_x"] = (figures.d_vs_covariate, (dvx, covariate))
    return out


# ----- HTML -------------------------------------------------------------------------------------
def _img(png: bytes, alt: str) -> str:
    return f'<img alt="{html.escape(alt)}" src="{figures.png_data_uri(png)}">'


def _warn(lines: list[str]) -> str:
    return "".join(f'<div class="warn">⚠ {html.escape(w)}</div>' for w in lines)


def _p(text: str) -> str:
    return f"<p>{html.escape(text)}</p>"


def _covariate(doc: dict) -> str | None:
    """The sampled parameter the report plots d against: the study's first uncertain parameter."""
    return next(iter(doc["study"].get("uncertain") or {}), None)


def _submit_figures(
    executor: Executor, result: StudyResult, doc: dict, runs: dict[str, Any]
) -> dict[Any, Future]:
    """Start rendering every figure of the report on ``executor``; futures of PNG bytes by key
    ("inputs", ("responses", TC), ("test_case", TC, grid name))."""
    prior_h0 = float(doc["run"]["options"].get("prior_h0", 0.5))
    covariate = _covariate(doc)
    jobs: dict[Any, tuple[Callable[..., bytes], tuple]] = {}
    for tc in doc["test_cases"]:  # the big grids first: they take longest
        for name, job in _figures_for_test_case(doc, tc, result.analyses[tc], prior_h0, covariate).items():
            jobs[("test_case", tc, name)] = job
    unc = {
        name: np.asarray(result.campaign[name].values, float)
        for name in doc["study"].get("uncertain", {})
        if name in result.campaign
    }
    if unc:
        jobs["inputs"] = (figures.uncertain_histograms, (unc,))
    if "reference" in runs:
        nominal = result.study.config.get("timeseries", {}).get("nominal") or {}
        nom_txt = ", ".join(f"{k} = {v:g}" for k, v in nominal.items())
        nom_txt = nom_txt or "uncertain parameters at their medians"
        for tc in doc["test_cases"]:
            if tc in runs:
                title = f"{tc}: abstract vs reference, {nom_txt}"
                jobs[("responses", tc)] = (figures.vehicle_responses, (runs["reference"], runs[tc], title))
    return {key: executor.submit(fn, *args) for key, (fn, args) in jobs.items()}


def render(
    result: StudyResult, doc: dict, timings: dict[str, float] | None = None, executor: Executor | None = None
) -> str:
    """The report page as a string (``doc`` is the results.json document of ``result``); the figures
    are rendered on ``executor`` (default: in this process)."""
    timings = timings if timings is not None else {}
    covariate = _covariate(doc)
    parts: list[str] = []
    s = doc["study"]
    t = time.perf_counter()
    runs_error = None
    try:
        runs = zero_payload_runs(result)
    except Exception as exc:  # the report still renders; the reason is shown
        runs, runs_error = {}, f"nominal-run time series unavailable: {type(exc).__name__}: {exc}"
    timings["nominal_run"] = time.perf_counter() - t
    t_fig = time.perf_counter()
    figs = _submit_figures(executor or InProcessExecutor(), result, doc, runs)
    rank_by = str(doc["run"]["options"].get("rank_by", "sse"))
    select = doc["run"]["options"].get("select", "rank")
    parts.append(f"<h1>Validation report: {html.escape(s['name'])}</h1>")
    parts.append(
        _p(
            f"{s['samples']} Monte Carlo samples, seed {s['seed']}, config SHA-256 {s['config_hash'][:16]}…, "
            f"bayesval {doc['run']['versions'].get('bayesval')}, started {doc['run'].get('started', '')}. "
            "Method: Dineff (2021), chapters 4–5: relative differences d = |x_A − x_I| / |x_I| of each "
            f"metric, likelihood ranked by {rank_by.upper()} "
            + (
                "(the best-ranked family whose posterior predictive check passes), "
                if select == "ppc"
                else "(the best one, as the thesis), "
            )
            + "hypotheses H0: θ_l ≤ ε vs H1: θ_l > ε."
        )
    )
    parts.append(tables.to_html(tables.summary_table(doc)))
    excluded = [
        f"{tc}: {k} — {r}" for tc, t in doc["test_cases"].items() for k, r in t["excluded_metrics"].items()
    ]
    if excluded:
        parts.append(_warn(excluded))

    # inputs
    t = time.perf_counter()
    parts.append("<h2>Inputs</h2>")
    parts.append(
        '<div class="grid"><div>'
        + tables.to_html(tables.abstract_params_table(doc))
        + "</div><div>"
        + tables.to_html(tables.test_cases_table(doc))
        + tables.to_html(tables.limits_table(doc))
        + tables.to_html(tables.uncertain_table(doc))
        + "</div></div>"
    )
    if "inputs" in figs:
        parts.append("<h3>Sampled uncertain parameters (Fig. 5.2)</h3>")
        parts.append(_img(figs["inputs"].result(), "histogram of the sampled uncertain parameters"))

    # zero payload responses
    parts.append("<h2>Vehicle responses of the nominal run (Figs. 5.3–5.5, B.1–B.3)</h2>")
    if runs_error:
        parts.append(_warn([runs_error]))
    if "reference" not in runs:
        parts.append(
            _warn(
                [
                    "no nominal-run time series: the campaign stored none and the study is not "
                    "at hand to re-simulate it"
                ]
            )
        )
    else:
        for tc in doc["test_cases"]:
            if ("responses", tc) in figs:
                descr = doc["test_cases"][tc].get("description", "")
                parts.append(f"<h3>{html.escape(tc)} — {html.escape(descr)}</h3>")
                parts.append(_img(figs[("responses", tc)].result(), f"{tc} responses and trajectories"))

    # per test case
    for tc, tcdoc in doc["test_cases"].items():
        fig = {key[2]: f.result() for key, f in figs.items() if key[:2] == ("test_case", tc)}
        dec = tcdoc["decision"]
        parts.append(
            f"<h2>{html.escape(tc)}: {html.escape(tcdoc.get('description', ''))} — parameter estimation "
            f"{html.escape(dec['parameter_estimation'])}, model comparison "
            f"{html.escape(dec['model_comparison'])}</h2>"
        )
        metric_warn = [f"{_label(doc, k)}: {w}" for k, m in tcdoc["metrics"].items() for w in m["warnings"]]
        parts.append("<h3>Likelihood of d (§4.3; Fig. 5.6, Tables 5.3/5.8/5.12)</h3>")
        parts.append(_img(fig["hist"], f"{tc} histograms of d with the chosen likelihood"))
        parts.append(tables.to_html(tables.likelihood_table(doc, tc)))
        parts.append("<details><summary>Full likelihood rankings per metric (SSE, AIC, BIC, KS)</summary>")
        for key, m in tcdoc["metrics"].items():
            if m.get("likelihood"):
                parts.append(tables.to_html(tables.ranking_table(doc, tc, key)))
        parts.append("</details>")
        parts.append("<h3>Posterior predictive checks (§2.1.5; Fig. 5.7, Table 5.5)</h3>")
        parts.append(_img(fig["ppc"], f"{tc} posterior predictive checks"))
        parts.append(tables.to_html(tables.ppc_table(doc, tc)))
        parts.append(
            "<h3>Parameter estimation: posterior of θ_l, HDI and ROPE (§4.4; Fig. 5.8, Table 5.6)</h3>"
        )
        parts.append(_img(fig["posterior"], f"{tc} posteriors of the location parameter"))
        parts.append(tables.to_html(tables.pe_decision_table(doc, tc)))
        parts.append("<h3>Model comparison: model index and Bayes factor (§4.5; Fig. 5.9, Table 5.7)</h3>")
        parts.append(_img(fig["model_index"], f"{tc} prior and posterior of the model index"))
        parts.append(tables.to_html(tables.mc_decision_table(doc, tc)))
        if "d_vs_x" in fig:
            parts.append(f"<h3>d against {html.escape(covariate)} with the limit ε (beyond the thesis)</h3>")
            parts.append(_img(fig["d_vs_x"], f"{tc} d against {covariate}"))
        parts.append("<h3>log10 B01 and the decisions as functions of ε (beyond the thesis)</h3>")
        parts.append(
            _p(
                "Markers below each curve: decision at that ε (green valid, yellow inconclusive, red "
                "invalid); circles model comparison, squares parameter estimation; dotted line: the "
                "configured ε."
            )
        )
        parts.append(_img(fig["eps_scan"], f"{tc} decisions against epsilon"))
        if metric_warn:
            parts.append("<h3>Warnings</h3>" + _warn(metric_warn))
    timings["figures"] = time.perf_counter() - t_fig

    # run information
    parts.append("<h2>Run</h2>")
    wall = doc["run"]["wall_seconds"]
    parts.append(
        tables.to_html(
            tables.Table(
                "Wall time per stage [s]",
                ["Stage", "Seconds"],
                [[k, tables.fmt(v, 3)] for k, v in wall.items()],
            )
        )
    )
    parts.append(
        tables.to_html(
            tables.Table(
                "Versions", ["Package", "Version"], [[k, v] for k, v in doc["run"]["versions"].items()]
            )
        )
    )
    opts = doc["run"]["options"]
    parts.append(
        tables.to_html(
            tables.Table(
                "Analysis options", ["Option", "Value"], [[k, tables.fmt(v)] for k, v in opts.items()]
            )
        )
    )
    body = "\n".join(parts)
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>bayesval report: {html.escape(s['name'])}</title><style>{CSS}</style></head>"
        f"<body>\n{body}\n</body></html>\n"
    )


def write_report(
    result: StudyResult,
    path: str | Path,
    timings: dict[str, float] | None = None,
    executor: Executor | None = None,
) -> Path:
    """Render ``report.html`` for ``result`` (re-reading its results.json document) to ``path``."""
    from bayesval.report.results_json import build_results

    doc = build_results(result)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        text = render(result, doc, timings, executor)
    path = Path(path)
    path.write_text(text, encoding="utf-8")
    return path
