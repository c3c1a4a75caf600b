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

from bayesval.parallel import InProcessExecutor
from bayesval.report import figures, tables
from bayesval.report.sensitivity import validity_figure, validity_html

if TYPE_CHECKING:
    from bayesval.study.records import StudyResult, TestCaseRecord

CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;margin:1.5em auto;
max-width:1250px;color:#222;line-height:1.35;padding:0 1em}
h1{font-size:1.6em}h2{border-bottom:2px solid #ccc;padding-bottom:.2em;margin-top:2em}h3{margin-top:1.5em}
table{border-collapse:collapse;margin:.6em 0 1.2em;font-size:.86em}caption{text-align:left;font-weight:600;
padding:.3em 0}th,td{border:1px solid #ccc;padding:.22em .5em;text-align:left;vertical-align:top}
th{background:#f3f3f3}td.ok{color:#17661f;font-weight:600}td.bad{color:#a31515;font-weight:600}
td.maybe{color:#8a6d00;font-weight:600}tr.note td{background:#fff8e1;color:#6b5200;font-size:.92em}
img{max-width:100%;display:block;margin:.4em 0 1em}
p.verdict{font-weight:600;font-size:1.05em;background:#f3f6fb;border-left:4px solid #4a6fa5;padding:.4em .7em}
.warn{background:#fff8e1;border-left:4px solid #e6b800;
padding:.4em .7em;margin:.5em 0;font-size:.9em}.footnote{font-size:.82em;color:#555}
details{margin:.3em 0}summary{cursor:pointer}.grid{display:flex;flex-wrap:wrap;gap:1.2em}
.grid>div{flex:1 1 380px}code{background:#f3f3f3;padding:0 .2em}
"""


# ----- figure items ---------------------------------------------------------------------------
def _functional_item(m) -> dict[str, Any]:
    """The deciding functional's posterior of one metric for :func:`figures.functional_grid`."""
    f = m.decisive
    if f is None or f.draws is None:
        return {"label": m.label, "draws": None}
    coverage = f.name.startswith("coverage")
    level = float(f.h0.rsplit("≥", 1)[1]) if coverage else m.eps
    item = {"label": m.label, "draws": f.draws, "hdi": f.hdi, "hdi_prob": f.hdi_prob,
            "h0": (level, 1.0) if coverage else (0.0, m.eps), "threshold": level,
            "decision": f.decision_pe, "xlabel": "P(d ≤ ε)" if coverage else f.h0.split(" ≤ ")[0]}
    other = next((b for b in m.beside if b.draws is not None), None)
    if other is not None:
        item.update(reference=other.draws, reference_label={"auto": "family-averaged", "none": "family-free"}
                    .get(other.family, other.family))
    return item


def _figures_for_test_case(case: TestCaseRecord, prior_h0: float,
                           covariate: str | None) -> dict[str, tuple[Callable[..., bytes], tuple]]:
    """The figure grids of one test case as (figure function, its arguments), to be rendered."""
    hist, ppc, post, mi, dvx, scan, fun, sens = [], [], [], [], [], [], [], []
    for m in case.metrics.values():
        f = m.figures
        fun.append(_functional_item(m))
        hist.append({"label": m.label, "d": m.d, "density_x": f.density_x, "density": f.density,
                     "family_name": m.likelihood.family if m.likelihood else ""})
        ppc.append({"label": m.label, "d": m.d, "predictive": f.predictive,
                    "p_values": m.ppc.p_values if m.ppc else None, "biased": bool(m.ppc and m.ppc.biased)})
        pe = m.parameter_estimation
        post.append({"label": m.label, "theta": f.theta, "hdi": pe.hdi if pe else None,
                     "hdi_prob": pe.hdi_prob if pe else 0.95, "eps": m.eps,
                     "decision": pe.decision if pe else "inconclusive"})
        mc = m.model_comparison
        mi.append({"label": m.label, "log10_bf01": mc.log10_bf01 if mc else None,
                   "error": mc.log10_bf01_error if mc else None,
                   "decision": mc.decision if mc else "inconclusive"})
        if covariate:
            dvx.append({"label": m.label, "d": m.d, "x": m.covariates.get(covariate), "eps": m.eps})
        sensitivity = m.thesis.prior_sensitivity if m.thesis else None
        sens.append({"label": m.label, "rows": sensitivity.to_dict() if sensitivity else None})
        thesis_scan = m.thesis.eps_scan if m.thesis else None
        scan.append({"label": m.label, "scan": thesis_scan.to_dict() if thesis_scan else None, "eps": m.eps})
    out = {
        "functional": (figures.functional_grid, (fun,)),
        "hist": (figures.d_histograms, (hist,)),
        "ppc": (figures.ppc_grid, (ppc,)),
        "posterior": (figures.posterior_grid, (post,)),
        "model_index": (figures.model_index_grid, (mi, prior_h0)),
        "eps_scan": (figures.eps_scan_grid, (scan,)),
    }
    if covariate:
        out["d_vs_x"] = (figures.d_vs_covariate, (dvx, covariate))
    if any(s["rows"] for s in sens):
        out["prior_sensitivity"] = (figures.prior_sensitivity_grid, (sens,))
    if case.validity_domain:
        out["validity_domain"] = validity_figure(case)
    if any(m.measured is not None for m in case.metrics.values()):
        groups = [{"label": m.label, "abstract": m.measured.abstract if m.measured else None,
                   "measured": m.measured.measured if m.measured else None} for m in case.metrics.values()]
        out["groups"] = (figures.group_histograms, (groups,))
    return out


# ----- HTML -------------------------------------------------------------------------------------
def _img(png: bytes, alt: str) -> str:
    return f'<img alt="{html.escape(alt)}" src="{figures.png_data_uri(png)}">'


def _warn(lines: list[str]) -> str:
    return "".join(f'<div class="warn">⚠ {html.escape(w)}</div>' for w in lines)


def _p(text: str) -> str:
    return f"<p>{html.escape(text)}</p>"


def _covariate(result: StudyResult) -> str | None:
    """The sampled parameter the report plots d against: the study's first uncertain parameter."""
    return next(iter(result.info.uncertain), None)


def _submit_figures(executor: Executor, result: StudyResult, runs: dict[str, Any]) -> dict[Any, Future]:
    """Start rendering every figure of the report on ``executor``; futures of PNG bytes by key
    ("inputs", ("responses", TC), ("test_case", TC, grid name))."""
    prior_h0 = float(result.options.get("prior_h0", 0.5))
    covariate = _covariate(result)
    jobs: dict[Any, tuple[Callable[..., bytes], tuple]] = {}
    for name, case in result.test_cases.items():  # the big grids first: they take longest
        for grid, job in _figures_for_test_case(case, prior_h0, covariate).items():
            jobs[("test_case", name, grid)] = job
    if result.samples:
        jobs["inputs"] = (figures.uncertain_histograms, (result.samples,))
    if result.calibration is not None and result.calibration.fits:
        jobs["calibration"] = (figures.calibration_fits, (list(result.calibration.fits),))
    if "reference" in runs:
        nom_txt = ", ".join(f"{k} = {v:g}" for k, v in result.info.nominal.items())
        nom_txt = nom_txt or "uncertain parameters at their medians"
        for name in result.test_cases:
            if name in runs:
                manoeuvre = runs["reference"].attrs.get("manoeuvre")
                where = f" in the {manoeuvre}" if manoeuvre else ""
                title = f"{name}: abstract vs reference{where}, {nom_txt}"
                args = (runs["reference"], runs[name], title)
                jobs[("responses", name)] = (figures.vehicle_responses, args)
    return {key: executor.submit(fn, *args) for key, (fn, args) in jobs.items()}


def _warnings_html(case: TestCaseRecord) -> str:
    """The warnings of a test case, grouped per metric and deduplicated: those that can change a
    decision first and highlighted, the notes after them in a collapsed list."""
    out = ["<h3>Warnings</h3>"]
    for m in case.metrics.values():
        grave = [str(n) for n in m.warnings if n.affects_decision]
        minor = [str(n) for n in m.warnings if not n.affects_decision]
        if not grave and not minor:
            continue
        out.append(f"<h4>{html.escape(m.label)}</h4>")
        out.append(_warn([f"can change the decision: {w}" for w in grave]))
        if minor:
            plural = "s" if len(minor) > 1 else ""
            items = "".join(f"<li>{html.escape(w)}</li>" for w in minor)
            out.append(f"<details><summary>{len(minor)} note{plural} that cannot change the decision"
                       "</summary>"
                       f"<ul>{items}</ul></details>")
    return "".join(out) if len(out) > 1 else ""


INFERENCE = {"none": "family-free", "auto": "family-averaged", "selected": "the selected family"}


def _method_line(result: StudyResult) -> str:
    info, opts = result.info, result.options
    select = ("(the best-ranked family whose posterior predictive check passes), "
              if opts.get("select") == "ppc" else "(the best one, as the thesis), ")
    rank_by = str(opts.get("rank_by", "sse")).upper()
    inference = INFERENCE.get(opts.get("family"), opts.get("family"))
    if opts.get("rule") == "thesis":
        decide = "the thesis's test on θ_l deciding (rule = thesis)"
    else:
        decide = (f"the decision on the {opts.get('functional')} of d ({inference}; coverage: H0 "
                  f"P(d ≤ ε) ≥ {opts.get('coverage')}), the thesis's test on θ_l beside it")
    return (f"{result.metadata.get('samples')} Monte Carlo samples, seed {info.seed}, config SHA-256 "
            f"{info.config_hash[:16]}…, bayesval {result.metadata['versions'].get('bayesval')}, started "
            f"{result.metadata.get('started', '')}. Relative differences d = |x_A − x_I| / |x_I| of each "
            f"metric (Dineff 2021, chapters 4–5); {decide}; the thesis's likelihood ranked by {rank_by} "
            + select + f"priors: {opts.get('priors')}.")


def _calibration_html(result: StudyResult, figs: dict[Any, Future]) -> str:
    """The calibration the abstract model's parameters come from: posterior, convergence, fit."""
    cal = result.calibration
    files = f" (its own files: {cal.output}/calibration.json, calibration.html)." if cal.output else "."
    out = ["<h2>Calibration of the abstract model (beyond the thesis; §6.3)</h2>",
           _p("The [vehicle] values above are the posterior means of a Bayesian calibration against the "
              "reference on calibration manoeuvres, not on the validated manoeuvre" + files)]
    if not cal.converged:
        out.append(_warn(["the calibration did NOT converge: its posterior means are not a calibrated "
                          "model"]))
    out.extend(_p(line) for line in tables.calibration_facts(result))
    out.append(tables.to_html(tables.calibration_table(result)))
    if cal.not_identifiable:
        out.append(_warn([f"not identifiable from these manoeuvres: {', '.join(cal.not_identifiable)}"]))
    out.append(_warn(list(cal.warnings)))
    if "calibration" in figs:
        out.append("<h3>Fit against the reference on the calibration manoeuvres</h3>")
        out.append(_img(figs["calibration"].result(), "calibration fit against the reference"))
    return "".join(out)


def render(result: StudyResult, runs: dict[str, Any] | None = None, runs_error: str | None = None,
           timings: dict[str, float] | None = None, executor: Executor | None = None) -> str:
    """The report page of ``result`` as a string. ``runs``: the nominal-run time series
    (``{"reference": ds, "<TC>": ds}``) for the response figures; ``runs_error`` why they are missing.
    The figures are rendered on ``executor`` (default: in this process)."""
    timings = timings if timings is not None else {}
    runs = runs or {}
    covariate = _covariate(result)
    parts: list[str] = []
    t_fig = time.perf_counter()
    figs = _submit_figures(executor or InProcessExecutor(), result, runs)
    parts.append(f"<h1>Validation report: {html.escape(result.info.name)}</h1>")
    parts.append(_p(_method_line(result)))
    parts.append(tables.to_html(tables.summary_table(result)))
    excluded = [f"{name}: {k} — {r}" for name, tc in result.test_cases.items()
                for k, r in tc.excluded_metrics.items()]
    if excluded:
        parts.append(_warn(excluded))

    # inputs
    parts.append("<h2>Inputs</h2>")
    parts.append('<div class="grid"><div>' + tables.to_html(tables.abstract_params_table(result))
                 + "</div><div>" + tables.to_html(tables.test_cases_table(result))
                 + tables.to_html(tables.limits_table(result))
                 + tables.to_html(tables.uncertain_table(result))
                 + "</div></div>")
    if result.outside_validity:
        what = ("excluded from d" if result.outside_validity_handling == "exclude" else
                "kept in d ([differences] outside_validity = \"keep\")")
        parts.append(_warn([f"reference runs outside the model's validity envelope ({what}): "
                            + ", ".join(f"{k} {v}" for k, v in result.outside_validity.items())]))
    elif result.outside_validity is not None:
        parts.append(_p("Every reference run stayed inside the model's validity envelope (no wheel lift, "
                        "rollover, saturation of all tyres of a unit or jack-knife)."))
    else:
        parts.append(_p("The reference model does not report a validity envelope."))
    if result.resampled:
        parts.append(_warn([result.resampled]))
    if "inputs" in figs:
        parts.append("<h3>Sampled uncertain parameters (Fig. 5.2)</h3>")
        parts.append(_img(figs["inputs"].result(), "histogram of the sampled uncertain parameters"))

    if result.calibration is not None:
        parts.append(_calibration_html(result, figs))

    # nominal-run responses
    parts.append("<h2>Vehicle responses of the nominal run (Figs. 5.3–5.5, B.1–B.3)</h2>")
    if runs_error:
        parts.append(_warn([runs_error]))
    if "reference" not in runs:
        parts.append(_warn(["no nominal-run time series: the campaign stored none and the study is not "
                            "at hand to simulate it"]))
    else:
        manoeuvres = next((list(c.manoeuvres) for c in result.test_cases.values() if c.manoeuvres), [])
        if len(manoeuvres) > 1:
            parts.append(_p(f"Time series are kept for the study's first manoeuvre, {manoeuvres[0]}; the "
                            f"others ({', '.join(manoeuvres[1:])}) enter through their metrics."))
        for name, case in result.test_cases.items():
            if ("responses", name) in figs:
                parts.append(f"<h3>{html.escape(name)} — {html.escape(case.description)}</h3>")
                parts.append(_img(figs[("responses", name)].result(), f"{name} responses and trajectories"))

    # per test case
    for name, case in result.test_cases.items():
        fig = {key[2]: f.result() for key, f in figs.items() if key[:2] == ("test_case", name)}
        parts.append(f"<h2>{html.escape(name)}: {html.escape(case.description)}</h2>")
        parts.append(f'<p class="verdict">{html.escape(case.verdict)}</p>')
        first = next(iter(case.metrics.values()), None)
        if first is not None and first.rule == "thesis":
            parts.append(_p("The thesis's test on the chosen family's location parameter θ_l decides "
                            "(rule = thesis); the functional of d stands beside it."))
        parts.append("<h3>Verdict: the hypothesis on the functional of d, the guard and the thesis's test "
                     "beside it</h3>")
        by_manoeuvre = tables.manoeuvre_table(case)
        if by_manoeuvre.rows:
            parts.append(tables.to_html(by_manoeuvre))
        parts.append(tables.to_html(tables.verdict_table(case)))
        parts.append(_img(fig["functional"], f"{name} posteriors of the deciding functional"))
        if "groups" in fig:
            parts.append("<h3>Measured runs: the abstract model's distribution and the measured values "
                         "(not paired)</h3>")
            parts.append(_img(fig["groups"], f"{name} abstract model against the measured runs"))
        beside = tables.beside_table(case)
        if beside.rows:
            parts.append(tables.to_html(beside))
        if case.validity_domain:
            parts.append(validity_html(name, case, fig.get("validity_domain")))
        if "d_vs_x" in fig:
            parts.append(f"<h3>d against {html.escape(covariate)} with the limit ε: what the samples "
                         "say</h3>")
            parts.append(_img(fig["d_vs_x"], f"{name} d against {covariate}"))
        parts.append("<h3>The thesis's test on θ_l: likelihood of d (§4.3; Fig. 5.6, "
                     "Tables 5.3/5.8/5.12)</h3>")
        parts.append(_img(fig["hist"], f"{name} histograms of d with the chosen likelihood"))
        parts.append(tables.to_html(tables.likelihood_table(case)))
        parts.append(tables.to_html(tables.theta_doc_table(case)))
        parts.append("<details><summary>Full likelihood rankings per metric (SSE, AIC, BIC, KS)</summary>")
        for key, m in case.metrics.items():
            if m.likelihood is not None:
                parts.append(tables.to_html(tables.ranking_table(case, key)))
        parts.append("</details>")
        parts.append("<h3>Posterior predictive checks (§2.1.5; Fig. 5.7, Table 5.5)</h3>")
        parts.append(_img(fig["ppc"], f"{name} posterior predictive checks"))
        parts.append(tables.to_html(tables.ppc_table(case)))
        parts.append("<h3>Parameter estimation: posterior of θ_l, HDI and ROPE (§4.4; Fig. 5.8, "
                     "Table 5.6)</h3>")
        parts.append(_img(fig["posterior"], f"{name} posteriors of the location parameter"))
        parts.append(tables.to_html(tables.pe_decision_table(case)))
        parts.append("<h3>Model comparison: model index and Bayes factor (§4.5; Fig. 5.9, Table 5.7)</h3>")
        parts.append(_img(fig["model_index"], f"{name} prior and posterior of the model index"))
        parts.append(tables.to_html(tables.mc_decision_table(case)))
        sensitivity = tables.prior_sensitivity_table(case)
        if sensitivity.rows:
            parts.append(tables.to_html(sensitivity))
            n_priors = len(sensitivity.columns) - 2
            parts.append(_p(f"Markers: log10 B01 under priors 1 … {n_priors}, the table's columns in "
                            "order (1: the thesis's), coloured by the decision; a cross where it differs "
                            "from the decision under the thesis's priors."))
            parts.append(_img(fig["prior_sensitivity"], f"{name} prior sensitivity"))
        parts.append("<h3>The thesis's log10 B01 and decisions as functions of ε (beyond the thesis)</h3>")
        parts.append(_p("Markers below each curve: decision at that ε (green valid, yellow inconclusive, red "
                        "invalid); circles model comparison, squares parameter estimation; dotted line: the "
                        "configured ε."))
        parts.append(_img(fig["eps_scan"], f"{name} decisions against epsilon"))
        parts.append(_warnings_html(case))
    timings["figures"] = time.perf_counter() - t_fig

    parts.append("<h2>Run</h2>")
    parts.extend(tables.to_html(t) for t in tables.run_tables(result))
    body = "\n".join(parts)
    return ('<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
            f"<title>bayesval report: {html.escape(result.info.name)}</title><style>{CSS}</style></head>"
            f"<body>\n{body}\n</body></html>\n")


def write_report(result: StudyResult, path: str | Path, *, runs: dict[str, Any] | None = None,
                 runs_error: str | None = None, timings: dict[str, float] | None = None,
                 executor: Executor | None = None) -> Path:
    """Render ``report.html`` for ``result`` (with the nominal-run time series ``runs``) to ``path``."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        text = render(result, runs, runs_error, timings, executor)
    path = Path(path)
    path.write_text(text, encoding="utf-8")
    return path
