"""The report's tables as plain rows, rendered both as HTML and as rich terminal tables.

Each builder returns a :class:`Table` (title, column headers, rows of strings, and per-row notes
for warnings that qualify a row). They read the ``results.json`` document (a plain dict), so the
terminal, the HTML report and any later tool show the same numbers. Thesis tables: 5.1 (abstract
parameters), 5.2 (test cases), 5.3/5.8/5.12 (likelihood per metric and ranking), 5.4 (limits ε),
5.5/5.9/5.13 (Bayesian p-values), 5.6/5.10/5.14 (parameter estimation decisions), 5.7/5.11/5.15
(Bayes factor, confidence κ, decision).
"""

from __future__ import annotations

import html
import math
from dataclasses import dataclass, field

#: thesis symbols and names of the metrics of §3.3 / Table 5.4, by stable metric key.
METRIC_LABELS: dict[str, str] = {
    "peak_yaw_rate_tractor": "M_p,ψ̇1 peak tractor yaw rate",
    "peak_yaw_rate_trailer": "M_p,ψ̇2 peak semitrailer yaw rate",
    "peak_lat_acc_tractor": "M_p,ay1 peak tractor lateral acc.",
    "peak_lat_acc_trailer": "M_p,ay2 peak semitrailer lateral acc.",
    "rearward_amplification": "RWA_ay rearward amplification",
    "rise_time_lat_acc_tractor": "t_r,ay1 rise time tractor lateral acc.",
    "rise_time_lat_acc_trailer": "t_r,ay2 rise time semitrailer lateral acc.",
    "peak_low_speed_offtracking": "M_p,LSOT peak low-speed off-tracking",
}


@dataclass
class Table:
    """A titled table of strings; ``notes[i]`` holds warnings shown next to row ``i``."""

    title: str
    columns: list[str]
    rows: list[list[str]]
    notes: dict[int, list[str]] = field(default_factory=dict)
    footer: list[str] | None = None


def fmt(value: object, digits: int = 4) -> str:
    """Format a number compactly (``None`` → "–", bools as yes/no, floats with ``digits`` significant)."""
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            return "∞" if value > 0 else ("−∞" if value < 0 else "NaN")
        if value == 0:
            return "0"
        if abs(value) >= 1e5 or abs(value) < 1e-3:
            return f"{value:.{max(digits - 1, 1)}e}"
        return f"{value:.{digits}g}"
    return str(value)


def percent(value: float | None, digits: int = 1) -> str:
    """A fraction as a percentage string (0.06 → "6 %")."""
    if value is None:
        return "–"
    return f"{100.0 * value:.{digits}f} %".replace(".0 %", " %")


def metric_label(doc: dict, key: str) -> str:
    """The human label of a metric (from ``results.json`` ``study.metrics``), else its key."""
    return doc.get("study", {}).get("metrics", {}).get(key, {}).get("label") or key


# ----- inputs ---------------------------------------------------------------------------------
def abstract_params_table(doc: dict) -> Table:
    """Table 5.1: calibrated abstract-model parameters (with units)."""
    params = doc["study"].get("abstract_params", {})
    units = doc["study"].get("abstract_param_units", {})
    rows = [[f"{k} [{units.get(k, '')}]" if units.get(k) else k, fmt(v, 6)] for k, v in params.items()]
    return Table("Abstract-model parameters after calibration (Table 5.1)", ["Parameter", "Value"], rows)


def test_cases_table(doc: dict) -> Table:
    """Table 5.2: the test cases as overrides of the calibrated abstract parameters."""
    rows = []
    for name, tc in doc["test_cases"].items():
        over = tc.get("overrides") or {}
        text = ", ".join(f"{k} = {fmt(v, 6)}" for k, v in over.items()) or "calibrated (no override)"
        rows.append([name, tc.get("description") or "", text])
    return Table("Test cases (Table 5.2)", ["Test case", "Description", "Abstract-model overrides"], rows)


def limits_table(doc: dict) -> Table:
    """Table 5.4: maximum allowed relative difference ε per metric."""
    rows = [[metric_label(doc, k), k, percent(m.get("eps"))] for k, m in doc["study"]["metrics"].items()]
    return Table("Maximum allowed relative difference (Table 5.4)", ["Metric", "Key", "Limit ε"], rows)


def uncertain_table(doc: dict) -> Table:
    """The uncertain parameters of the reference model and their distributions (§5.2.1)."""
    rows = []
    for name, spec in doc["study"].get("uncertain", {}).items():
        args = spec.get("args") if isinstance(spec, dict) else None
        dist = spec.get("distribution") if isinstance(spec, dict) else str(spec)
        rows.append([name, str(dist), fmt(args) if args is not None else ""])
    return Table("Uncertain parameters (Fig. 5.2)", ["Parameter", "Distribution", "Arguments"], rows)


# ----- per test case ------------------------------------------------------------------------
def likelihood_table(doc: dict, tc: str) -> Table:
    """Tables 5.3/5.8/5.12: the chosen likelihood family per metric and its fitted parameters."""
    rows, notes = [], {}
    for i, (key, m) in enumerate(doc["test_cases"][tc]["metrics"].items()):
        lik = m.get("likelihood") or {}
        params = ", ".join(f"{k}={fmt(v, 4)}" for k, v in (lik.get("params") or {}).items())
        rows.append(
            [metric_label(doc, key), str(lik.get("family", "–")), str(lik.get("location") or ""), params]
        )
        if lik.get("warnings"):
            notes[i] = list(lik["warnings"])
    return Table(
        f"{tc}: likelihood of d per metric (Tables 5.3/5.8/5.12)",
        ["Metric", "Family", "θ_l", "Fitted parameters (MLE)"],
        rows,
        notes,
    )


def ranking_table(doc: dict, tc: str, metric: str, top: int = 6) -> Table:
    """The family ranking of one metric (SSE as the thesis, AIC/BIC/KS beside it)."""
    lik = doc["test_cases"][tc]["metrics"][metric].get("likelihood") or {}
    rows = []
    ranking = lik.get("ranking") or []
    passed_over = {x["family"] for x in lik.get("rejected") or []}
    for r in [r for r in ranking if not r.get("skipped")][:top]:
        name = str(r.get("family"))
        if name == lik.get("family"):
            name += " (chosen)"
        elif name in passed_over:
            name += " (passed over: PPC)"
        rows.append(
            [
                name,
                fmt(r.get("sse")),
                fmt(r.get("aic"), 6),
                fmt(r.get("bic"), 6),
                fmt(r.get("ks")),
            ]
        )
    skipped = [r for r in ranking if r.get("skipped")]
    footer = (
        [
            f"{len(skipped)} families skipped: "
            + "; ".join(f"{r['family']} ({r['skipped']})" for r in skipped[:6])
        ]
        if skipped
        else None
    )
    return Table(
        f"{tc} · {metric_label(doc, metric)}: likelihood ranking by {lik.get('ranked_by', 'sse')}",
        ["Family", "SSE", "AIC", "BIC", "KS"],
        rows,
        footer=footer,
    )


def ppc_table(doc: dict, tc: str) -> Table:
    """Tables 5.5/5.9/5.13: Bayesian p-values Pr(T_sim ≥ T_obs | y) and the bias verdict."""
    rows, notes = [], {}
    stats_order: list[str] = []
    for m in doc["test_cases"][tc]["metrics"].values():
        for s in (m.get("ppc") or {}).get("p_values") or {}:
            if s not in stats_order:
                stats_order.append(s)
    for i, (key, m) in enumerate(doc["test_cases"][tc]["metrics"].items()):
        ppc = m.get("ppc") or {}
        pv = ppc.get("p_values") or {}
        rows.append(
            [
                metric_label(doc, key),
                *[fmt(pv.get(s), 2) for s in stats_order],
                "biased" if ppc.get("biased") else "ok",
                "yes" if m.get("included_in_decision") else "no",
            ]
        )
        if m.get("exclusion_reason"):
            notes[i] = [m["exclusion_reason"]]
    return Table(
        f"{tc}: posterior predictive checks, Bayesian p-values (Tables 5.5/5.9/5.13)",
        ["Metric", *[f"p ({s})" for s in stats_order], "Model", "In decision"],
        rows,
        notes,
    )


def _failures(m: dict, steps: tuple[str, ...]) -> list[str]:
    """The metric's analysis errors of the given steps (its decision is then inconclusive)."""
    return [
        w + " (decision: inconclusive)"
        for w in m.get("warnings") or []
        if any(w.startswith(f"{s} failed:") for s in steps)
    ]


def pe_decision_table(doc: dict, tc: str) -> Table:
    """Tables 5.6/5.10/5.14: HDI vs ROPE decision per metric and the final decision."""
    rows, notes = [], {}
    for i, (key, m) in enumerate(doc["test_cases"][tc]["metrics"].items()):
        pe = m.get("parameter_estimation") or {}
        hdi = pe.get("hdi") or [None, None]
        rows.append(
            [
                metric_label(doc, key),
                percent(m.get("eps")),
                f"[{fmt(hdi[0], 3)}, {fmt(hdi[1], 3)}]",
                fmt(pe.get("p_h0"), 3),
                str(pe.get("decision", "–")).capitalize(),
                "yes" if m.get("included_in_decision") else "no",
            ]
        )
        warn = list(pe.get("warnings") or []) + ([m["exclusion_reason"]] if m.get("exclusion_reason") else [])
        warn += _failures(m, ("likelihood", "parameter_estimation"))
        if warn:
            notes[i] = warn
    final = doc["test_cases"][tc]["decision"]["parameter_estimation"]
    rows.append(["Final decision", "", "", "", final.capitalize(), ""])
    return Table(
        f"{tc}: parameter estimation, 95 % HDI vs ROPE [0, ε] (Tables 5.6/5.10/5.14)",
        ["Metric", "ε", "HDI of θ_l", "P(θ_l ≤ ε | d)", "Decision", "In decision"],
        rows,
        notes,
    )


def mc_decision_table(doc: dict, tc: str) -> Table:
    """Tables 5.7/5.11/5.15: log10 B01, confidence κ, evidence category, decision per metric."""
    rows, notes = [], {}
    for i, (key, m) in enumerate(doc["test_cases"][tc]["metrics"].items()):
        mc = m.get("model_comparison") or {}
        err = mc.get("log10_bf01_error")
        lb = fmt(mc.get("log10_bf01"), 4) + (f" ± {fmt(err, 2)}" if err is not None else "")
        rows.append(
            [
                metric_label(doc, key),
                percent(m.get("eps")),
                lb,
                fmt(mc.get("bf01"), 3) if mc.get("bf01") is not None else str(mc.get("bf01_bound") or "–"),
                percent(mc.get("confidence"), 1),
                str(mc.get("category") or "–"),
                str(mc.get("decision", "–")).capitalize(),
                "yes" if m.get("included_in_decision") else "no",
            ]
        )
        warn = list(mc.get("warnings") or []) + ([m["exclusion_reason"]] if m.get("exclusion_reason") else [])
        warn += _failures(m, ("likelihood", "model_comparison"))
        if warn:
            notes[i] = warn
    final = doc["test_cases"][tc]["decision"]["model_comparison"]
    rows.append(["Final decision", "", "", "", "", "", final.capitalize(), ""])
    return Table(
        f"{tc}: model comparison, Bayes factor and confidence (Tables 5.7/5.11/5.15)",
        ["Metric", "ε", "log10 B01", "B01", "Confidence κ", "Evidence", "Decision", "In decision"],
        rows,
        notes,
    )


def summary_table(doc: dict) -> Table:
    """Final decision per test case and approach."""
    rows = []
    for name, tc in doc["test_cases"].items():
        dec = tc["decision"]
        excluded = [k for k, m in tc["metrics"].items() if not m.get("included_in_decision")]
        rows.append(
            [
                name,
                dec["parameter_estimation"].capitalize(),
                dec["model_comparison"].capitalize(),
                ", ".join(excluded) or "none",
            ]
        )
    return Table(
        "Final decision per test case",
        ["Test case", "Parameter estimation", "Model comparison", "Metrics excluded"],
        rows,
    )


# ----- renderers ----------------------------------------------------------------------------
_DECISION_CLASS = {
    "valid": "ok",
    "accepted": "ok",
    "invalid": "bad",
    "rejected": "bad",
    "inconclusive": "maybe",
}


def to_html(table: Table) -> str:
    """An HTML ``<table>`` with a caption; decision words are coloured, notes become warning lines."""
    out = [f"<table><caption>{html.escape(table.title)}</caption><thead><tr>"]
    out += [f"<th>{html.escape(c)}</th>" for c in table.columns]
    out.append("</tr></thead><tbody>")
    for i, row in enumerate(table.rows):
        cells = []
        for cell in row:
            cls = _DECISION_CLASS.get(cell.strip().lower())
            cells.append(
                f'<td class="{cls}">{html.escape(cell)}</td>' if cls else f"<td>{html.escape(cell)}</td>"
            )
        out.append("<tr>" + "".join(cells) + "</tr>")
        for note in table.notes.get(i, []):
            out.append(f'<tr class="note"><td colspan="{len(table.columns)}">⚠ {html.escape(note)}</td></tr>')
    out.append("</tbody></table>")
    for line in table.footer or []:
        out.append(f'<p class="footnote">{html.escape(line)}</p>')
    return "".join(out)


def to_rich(table: Table):
    """A ``rich.table.Table`` of the same content (decisions coloured, notes as dim rows)."""
    from rich.markup import escape
    from rich.table import Table as RichTable

    style = {"ok": "green", "bad": "red", "maybe": "yellow"}
    t = RichTable(title=table.title, title_justify="left")
    for c in table.columns:
        t.add_column(c)
    for i, row in enumerate(table.rows):
        t.add_row(
            *[
                f"[{style[_DECISION_CLASS[c.strip().lower()]]}]{escape(c)}[/]"
                if c.strip().lower() in _DECISION_CLASS
                else escape(c)
                for c in row
            ]
        )
        for note in table.notes.get(i, []):
            t.add_row(f"[yellow]⚠ {escape(note)}[/]", *[""] * (len(table.columns) - 1))
    return t
