"""The report's tables as plain rows, rendered both as HTML and as rich terminal tables.

Each builder reads the study's typed records (:mod:`bayesval.study.records`) and returns a
:class:`Table` (title, column headers, rows of strings, and per-row notes for warnings that qualify
a row), so the terminal and the HTML report show the same numbers. Thesis tables: 5.1 (abstract
parameters), 5.2 (test cases), 5.3/5.8/5.12 (likelihood per metric and ranking), 5.4 (limits ε),
5.5/5.9/5.13 (Bayesian p-values), 5.6/5.10/5.14 (parameter estimation decisions), 5.7/5.11/5.15
(Bayes factor, confidence κ, decision).
"""

from __future__ import annotations

import html
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from bayesval.study.records import MetricRecord, StudyResult, TestCaseRecord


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


def yes_no(flag: bool) -> str:
    return "yes" if flag else "no"


# ----- inputs ---------------------------------------------------------------------------------
def abstract_params_table(result: StudyResult) -> Table:
    """Table 5.1: calibrated abstract-model parameters (with units)."""
    units = result.info.abstract_param_units
    rows = [[f"{k} [{units[k]}]" if units.get(k) else k, fmt(v, 6)]
            for k, v in result.info.abstract_params.items()]
    return Table("Abstract-model parameters after calibration (Table 5.1)", ["Parameter", "Value"], rows)


def test_cases_table(result: StudyResult) -> Table:
    """Table 5.2: the test cases as overrides of the calibrated abstract parameters."""
    rows = []
    for name, tc in result.test_cases.items():
        text = ", ".join(f"{k} = {fmt(v, 6)}" for k, v in tc.overrides.items()) or "calibrated (no override)"
        rows.append([name, tc.description, text])
    return Table("Test cases (Table 5.2)", ["Test case", "Description", "Abstract-model overrides"], rows)


def limits_table(result: StudyResult) -> Table:
    """Table 5.4: maximum allowed relative difference ε per metric."""
    info = result.info
    rows = [[info.label(k), k, percent(eps)] for k, eps in info.metrics.items()]
    return Table("Maximum allowed relative difference (Table 5.4)", ["Metric", "Key", "Limit ε"], rows)


def distribution_text(spec: dict) -> str:
    """A study file's distribution as scipy spells it: ``uniform(loc=0.6, scale=0.4)``."""
    args = [fmt(a, 6) for a in spec.get("args") or []]
    args += [f"{k}={fmt(spec[k], 6)}" for k in ("loc", "scale") if spec.get(k) is not None]
    return f"{spec.get('distribution')}({', '.join(args)})"


def uncertain_table(result: StudyResult) -> Table:
    """The uncertain parameters of the reference model and their distributions (§5.2.1)."""
    rows = [[name, distribution_text(spec)] for name, spec in result.info.uncertain.items()]
    return Table("Uncertain parameters (Fig. 5.2), scipy.stats distributions", ["Parameter", "Distribution"],
                 rows)


# ----- per test case ------------------------------------------------------------------------
def likelihood_table(case: TestCaseRecord) -> Table:
    """Tables 5.3/5.8/5.12: the chosen likelihood family per metric and its fitted parameters."""
    rows, notes = [], {}
    for i, m in enumerate(case.metrics.values()):
        lik = m.likelihood
        if lik is None:
            rows.append([m.label, "–", "", ""])
            continue
        params = ", ".join(f"{k}={fmt(v, 4)}" for k, v in lik.params.items())
        rows.append([m.label, lik.family, lik.location or "", params])
        if lik.notes:
            notes[i] = list(lik.notes)
    return Table(f"{case.name}: likelihood of d per metric (Tables 5.3/5.8/5.12)",
                 ["Metric", "Family", "θ_l", "Fitted parameters (MLE)"], rows, notes)


def ranking_table(case: TestCaseRecord, metric: str, top: int = 6) -> Table:
    """The family ranking of one metric (SSE as the thesis, AIC/BIC/KS beside it)."""
    m = case.metrics[metric]
    lik = m.likelihood
    ranking = list(lik.ranking) if lik else []
    passed_over = {r.family for r in lik.rejected} if lik else set()
    rows = []
    for r in [r for r in ranking if not r.get("skipped")][:top]:
        name = str(r["family"])
        if lik and name == lik.family:
            name += " (chosen)"
        elif name in passed_over:
            name += " (passed over: PPC)"
        rows.append([name, fmt(r.get("sse")), fmt(r.get("aic"), 6), fmt(r.get("bic"), 6), fmt(r.get("ks"))])
    skipped = [r for r in ranking if r.get("skipped")]
    footer = ([f"{len(skipped)} families skipped: " + "; ".join(f"{r['family']} ({r['skipped']})"
                                                               for r in skipped[:6])] if skipped else None)
    return Table(f"{case.name} · {m.label}: likelihood ranking by {lik.ranked_by if lik else 'sse'}",
                 ["Family", "SSE", "AIC", "BIC", "KS"], rows, footer=footer)


def ppc_table(case: TestCaseRecord) -> Table:
    """Tables 5.5/5.9/5.13: Bayesian p-values Pr(T_sim ≥ T_obs | y) and the bias verdict."""
    stats_order = list(dict.fromkeys(s for m in case.metrics.values() if m.ppc for s in m.ppc.p_values))
    rows, notes = [], {}
    for i, m in enumerate(case.metrics.values()):
        pv = m.ppc.p_values if m.ppc else {}
        verdict = "–" if m.ppc is None else ("biased" if m.ppc.biased else "ok")
        rows.append([m.label, *[fmt(pv.get(s), 2) for s in stats_order], verdict, yes_no(m.included)])
        if m.exclusion_reason:
            notes[i] = [m.exclusion_reason]
    return Table(f"{case.name}: posterior predictive checks, Bayesian p-values (Tables 5.5/5.9/5.13)",
                 ["Metric", *[f"p ({s})" for s in stats_order], "Model", "In decision"], rows, notes)


def _failures(m: MetricRecord, steps: tuple[str, ...]) -> list[str]:
    """The metric's analysis errors of the given steps (its decision is then inconclusive)."""
    return [text + " (decision: inconclusive)" for step, text in m.failures.items() if step in steps]


def _row_notes(m: MetricRecord, result, steps: tuple[str, ...]) -> list[str]:
    warn = list(result.warnings) if result is not None else []
    warn += [m.exclusion_reason] if m.exclusion_reason else []
    return warn + _failures(m, steps)


def pe_decision_table(case: TestCaseRecord) -> Table:
    """Tables 5.6/5.10/5.14: HDI vs ROPE decision per metric and the final decision."""
    rows, notes = [], {}
    for i, m in enumerate(case.metrics.values()):
        pe = m.parameter_estimation
        hdi = pe.hdi if pe else (None, None)
        rows.append([m.label, percent(m.eps), f"[{fmt(hdi[0], 3)}, {fmt(hdi[1], 3)}]",
                     fmt(pe.p_h0 if pe else None, 3), m.decision("parameter_estimation").capitalize(),
                     yes_no(m.included)])
        warn = _row_notes(m, pe, ("likelihood", "parameter_estimation"))
        if warn:
            notes[i] = warn
    rows.append(["Final decision", "", "", "", case.decision["parameter_estimation"].capitalize(), ""])
    return Table(f"{case.name}: parameter estimation, 95 % HDI vs ROPE [0, ε] (Tables 5.6/5.10/5.14)",
                 ["Metric", "ε", "HDI of θ_l", "P(θ_l ≤ ε | d)", "Decision", "In decision"], rows, notes)


def mc_decision_table(case: TestCaseRecord) -> Table:
    """Tables 5.7/5.11/5.15: log10 B01, confidence κ, evidence category, decision per metric."""
    rows, notes = [], {}
    for i, m in enumerate(case.metrics.values()):
        mc = m.model_comparison
        if mc is None:
            rows.append([m.label, percent(m.eps), "–", "–", "–", "–", "Inconclusive", yes_no(m.included)])
        else:
            err = mc.log10_bf01_error
            shown = err is not None and math.isfinite(err)
            lb = fmt(mc.log10_bf01, 4) + (f" ± {fmt(err, 2)}" if shown else "")
            bf = fmt(mc.bf01, 3) if mc.bf01 is not None else (mc.bf01_bound or "–")
            rows.append([m.label, percent(m.eps), lb, bf, percent(mc.confidence, 1), mc.category,
                         mc.decision.capitalize(), yes_no(m.included)])
        warn = _row_notes(m, mc, ("likelihood", "model_comparison"))
        if warn:
            notes[i] = warn
    rows.append(["Final decision", "", "", "", "", "", case.decision["model_comparison"].capitalize(), ""])
    return Table(f"{case.name}: model comparison, Bayes factor and confidence (Tables 5.7/5.11/5.15)",
                 ["Metric", "ε", "log10 B01", "B01", "Confidence κ", "Evidence", "Decision", "In decision"],
                 rows, notes)


def summary_table(result: StudyResult) -> Table:
    """Final decision per test case and approach."""
    rows = [[name, *(tc.decision[a].capitalize() for a in ("parameter_estimation", "model_comparison")),
             ", ".join(tc.excluded_metrics) or "none"] for name, tc in result.test_cases.items()]
    return Table("Final decision per test case",
                 ["Test case", "Parameter estimation", "Model comparison", "Metrics excluded"], rows)


def run_tables(result: StudyResult) -> list[Table]:
    """Wall time per stage, versions and the analysis options of the run."""
    return [
        Table("Wall time per stage [s]", ["Stage", "Seconds"],
              [[k, fmt(v, 3)] for k, v in result.timings.items()]),
        Table("Versions", ["Package", "Version"], [[k, v] for k, v in result.metadata["versions"].items()]),
        Table("Analysis options", ["Option", "Value"], [[k, fmt(v)] for k, v in result.options.items()]),
    ]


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
