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
        text = (", ".join(f"{k} = {fmt(v, 6)}" for k, v in tc.overrides.items())
                or "the [vehicle] values (no change)")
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
        family = m.thesis.family if m.thesis else "–"
        rows.append([m.label, family, *[fmt(pv.get(s), 2) for s in stats_order], verdict, _in_thesis(m)])
        if m.thesis is not None and m.thesis.exclusion_reason:
            notes[i] = [f"thesis's decision: {m.thesis.exclusion_reason}"]
    return Table(f"{case.name}: posterior predictive checks of the thesis's family, Bayesian p-values "
                 "(Tables 5.5/5.9/5.13)",
                 ["Metric", "Family", *[f"p ({s})" for s in stats_order], "Model", "In thesis decision"],
                 rows, notes)


def _failures(m: MetricRecord, steps: tuple[str, ...]) -> list[str]:
    """The metric's analysis errors of the given steps (a decision resting on them is inconclusive)."""
    return [text + " (decision: inconclusive)" for step, text in m.failures.items() if step in steps]


def _thesis_notes(m: MetricRecord, result, steps: tuple[str, ...]) -> list[str]:
    warn = list(result.warnings) if result is not None else []
    if m.thesis is not None and m.thesis.exclusion_reason:
        warn.append(f"thesis's decision: {m.thesis.exclusion_reason}")
    return warn + _failures(m, steps)


def _in_thesis(m: MetricRecord) -> str:
    return yes_no(m.thesis is not None and m.thesis.included)


def _decides(case: TestCaseRecord) -> str:
    rule = next(iter(case.metrics.values())).rule if case.metrics else "functional"
    return "deciding" if rule == "thesis" else "beside the decision"


def pe_decision_table(case: TestCaseRecord) -> Table:
    """Tables 5.6/5.10/5.14: the thesis's HDI of θ_l vs the ROPE [0, ε] per metric and its final decision."""
    rows, notes = [], {}
    for i, m in enumerate(case.metrics.values()):
        pe = m.parameter_estimation
        hdi = pe.hdi if pe else (None, None)
        decision = pe.decision if pe else "inconclusive"
        rows.append([m.label, percent(m.eps), m.thesis.family if m.thesis else "–",
                     f"[{fmt(hdi[0], 3)}, {fmt(hdi[1], 3)}]", fmt(pe.p_h0 if pe else None, 3),
                     decision.capitalize(), _in_thesis(m)])
        warn = _thesis_notes(m, pe, ("likelihood", "parameter_estimation"))
        if warn:
            notes[i] = warn
    rows.append(["Final decision (thesis)", "", "", "", "",
                 case.thesis_decision.get("parameter_estimation", "inconclusive").capitalize(), ""])
    return Table(f"{case.name}: thesis (θ_l), parameter estimation, 95 % HDI vs ROPE [0, ε] "
                 f"(Tables 5.6/5.10/5.14; {_decides(case)})",
                 ["Metric", "ε", "Family", "HDI of θ_l", "P(θ_l ≤ ε | d)", "Decision", "In thesis decision"],
                 rows, notes)


def mc_decision_table(case: TestCaseRecord) -> Table:
    """Tables 5.7/5.11/5.15: the thesis's log10 B01, confidence κ, evidence category, decision per metric."""
    rows, notes = [], {}
    for i, m in enumerate(case.metrics.values()):
        mc = m.model_comparison
        if mc is None:
            rows.append([m.label, percent(m.eps), "–", "–", "–", "–", "Inconclusive", _in_thesis(m)])
        else:
            err = mc.log10_bf01_error
            shown = err is not None and math.isfinite(err)
            lb = fmt(mc.log10_bf01, 4) + (f" ± {fmt(err, 2)}" if shown else "")
            bf = fmt(mc.bf01, 3) if mc.bf01 is not None else (mc.bf01_bound or "–")
            rows.append([m.label, percent(m.eps), lb, bf, percent(mc.confidence, 1), mc.category,
                         mc.decision.capitalize(), _in_thesis(m)])
        warn = _thesis_notes(m, mc, ("likelihood", "model_comparison"))
        if warn:
            notes[i] = warn
    rows.append(["Final decision (thesis)", "", "", "", "", "",
                 case.thesis_decision.get("model_comparison", "inconclusive").capitalize(), ""])
    return Table(f"{case.name}: thesis (θ_l), model comparison, Bayes factor and confidence "
                 f"(Tables 5.7/5.11/5.15; {_decides(case)})",
                 ["Metric", "ε", "log10 B01", "B01", "Confidence κ", "Evidence", "Decision",
                  "In thesis decision"], rows, notes)


def bound_text(p: float, bound: str | None, digits: int = 3) -> str:
    """A probability, or a bound on it ("≥ 0.9997" rounded down, "≤ 1.25e-04" up, so that rounding
    never claims more than the bound): ``bound`` is "lower", "upper" or None."""
    if bound is None:
        return fmt(p, digits)
    if bound == "lower":
        return "≥ " + (f"{math.floor(p * 1e4) / 1e4:.4f}" if p > 0.999 else fmt(p, digits))
    return "≤ " + fmt(p, digits)


def _p_text(f) -> str:
    return bound_text(f.p_h0, f.p_h0_bound)


def _bf_text(f) -> str:
    if f.log10_bf01 is None:
        return "–"
    text = fmt(f.log10_bf01, 4)
    if f.log10_bf01_error is not None and math.isfinite(f.log10_bf01_error) and f.log10_bf01_error > 0:
        text += f" ± {fmt(f.log10_bf01_error, 2)}"
    return {"lower": "≥ ", "upper": "≤ "}.get(f.p_h0_bound or "", "") + text


def _inference(family: str) -> str:
    return {"none": "family-free", "auto": "family-averaged"}.get(family, family)


def _thesis_final(case: TestCaseRecord) -> str:
    """The thesis's final decisions "PE / MC"; "–" on measured runs (no paired d, no θ_l)."""
    if any(m.measured is not None for m in case.metrics.values()):
        return "–"
    return " / ".join(case.thesis_decision.get(a, "inconclusive") for a in ("parameter_estimation",
                                                                            "model_comparison"))


def verdict_table(case: TestCaseRecord) -> Table:
    """The deciding test per metric: H0 on the functional, the samples' own share within ε and mean
    (the guard), the posterior's HDI and P(H0 | d) (parameter estimation), log10 B01 and κ (model
    comparison), the thesis's decisions beside them, and the final decisions."""
    rows, notes = [], {}
    for i, m in enumerate(case.metrics.values()):
        f = m.decisive
        g = m.guard
        thesis = (f"{m.thesis.decision('parameter_estimation')} / {m.thesis.decision('model_comparison')}"
                  if m.thesis else "–")
        rows.append([
            m.label,
            f.h0 if f is not None else m.functional,
            percent(g.share_within_eps) if g else "–",
            fmt(g.sample_mean, 3) if g else "–",
            f"[{fmt(f.hdi[0], 3)}, {fmt(f.hdi[1], 3)}]" if f else "–",
            _p_text(f) if f else "–",
            m.decision("parameter_estimation").capitalize(),
            _bf_text(f) if f else "–",
            percent(f.kappa, 1) if f else "–",
            m.decision("model_comparison").capitalize(),
            "agrees" if g is None or g.agrees else "DISAGREES",
            thesis + ("" if g is None or g.thesis_agrees else " (guard DISAGREES)"),
            yes_no(m.included),
        ])
        warn = [str(n) for n in m.warnings if n.affects_decision]
        if m.exclusion_reason:
            warn.append(m.exclusion_reason)
        if warn:
            notes[i] = list(dict.fromkeys(warn))
    first = next(iter(case.metrics.values()), None)
    how = (f"{_inference(first.decisive.family)}, {first.decisive.method}" if first and first.decisive
           else "")
    thesis_final = _thesis_final(case)
    j = case.joint
    if j is not None:
        bound = {"lower": "≥ ", "upper": "≤ "}.get(j.posterior.bound or "", "")
        p_all = bound_text(j.p_h0, j.posterior.bound)
        rows.append(["Jointly: every metric in the decision", "all of the above", percent(j.share_all_within),
                     "–", "–", p_all, "–", "–", bound + percent(j.kappa, 1),
                     j.decision.capitalize(), "", "", "beside"])
        notes[len(rows) - 1] = [
            f"P(every H0 | d) {p_all if bound else '= ' + p_all} on the {j.n} samples usable in all "
            f"{len(j.names)} metrics (Bayesian bootstrap, one weight vector for all): against "
            f"{fmt(j.product, 3)} if they were independent and {fmt(j.smallest_marginal, 3)} for the "
            "weakest alone; shown beside the final decision, which §5.4.2.3 takes metric by metric"]
    rows.append(["Final decision", "", "", "", "", "", case.decision["parameter_estimation"].capitalize(),
                 "", "", case.decision["model_comparison"].capitalize(), "", thesis_final, ""])
    rule = first.rule if first else "functional"
    title = (f"{case.name}: verdict by the thesis's test on θ_l (rule = thesis)" if rule == "thesis" else
             f"{case.name}: verdict on the measured runs, x_A against x_M ({how})"
             if first is not None and first.measured is not None else
             f"{case.name}: verdict on the functional of d ({how})")
    return Table(title, ["Metric", "H0", "d ≤ ε", "mean d", "HDI", "P(H0 | d)", "Parameter estimation",
                         "log10 B01", "κ", "Model comparison", "Guard", "Thesis θ_l (PE / MC)",
                         "In decision"], rows, notes)


def _sensitivity_cell(row) -> str:
    if row.log10_bf01 is None:
        return "–"
    return f"{fmt(row.log10_bf01, 4)} ({row.decision}{', FLIPS' if row.flips else ''})"


def prior_sensitivity_table(case: TestCaseRecord) -> Table:
    """The thesis's log10 B01 (and decision) per metric under each prior of the sensitivity study
    (:mod:`bayesval.hypothesis.prior_sensitivity`), a decision that flips marked; no rows where it was
    not computed."""
    rows, notes, columns = [], {}, None
    for m in case.metrics.values():
        s = m.thesis.prior_sensitivity if m.thesis is not None else None
        if s is None:
            continue
        columns = columns or [r.prior for r in s.rows]
        rows.append([m.label, s.family] + [_sensitivity_cell(r) for r in s.rows])
        if s.flips:
            notes[len(rows) - 1] = [f"the decision flips under {', '.join(s.flips)}"]
    return Table(f"{case.name}: prior sensitivity of the thesis's log10 B01 (decision at κ ≥ threshold)",
                 ["Metric", "Family", *(columns or [])], rows, notes)


def beside_table(case: TestCaseRecord) -> Table:
    """The same functional by the other inference (family-averaged beside family-free, or the reverse),
    with the families' log evidence and weights."""
    rows = []
    for m in case.metrics.values():
        for f in m.beside:
            fams = ", ".join(f"{w.family} {percent(w.weight, 1)}" for w in (f.families or [])
                             if w.weight >= 1e-3)
            rows.append([m.label, _inference(f.family), f.h0, f"[{fmt(f.hdi[0], 3)}, {fmt(f.hdi[1], 3)}]",
                         _p_text(f), f.decision_pe.capitalize(), _bf_text(f), percent(f.kappa, 1),
                         f.decision_mc.capitalize(), fams or "–"])
    return Table(f"{case.name}: the same hypothesis by the other inference (beside the decision)",
                 ["Metric", "Inference", "H0", "HDI", "P(H0 | d)", "Parameter estimation", "log10 B01", "κ",
                  "Model comparison", "Families (weight ≥ 0.1 %)"], rows)


def theta_doc_table(case: TestCaseRecord) -> Table:
    """How to read θ_l: what the location parameter is in each family the thesis's test uses here, and
    where its priors differ from the thesis's (with the reason)."""
    seen: dict[str, list[str]] = {}
    for m in case.metrics.values():
        if m.thesis is not None and m.thesis.family not in seen:
            devs = [f"{d['parameter']}: {d['default']} instead of {d['thesis']} ({d['reason']})"
                    for d in m.thesis.prior_deviations]
            same = "the thesis's priors" if m.thesis.priors == "thesis" else "as the thesis"
            seen[m.thesis.family] = [m.thesis.location_doc or "", "; ".join(devs) or same]
    rows = [[fam, doc, dev] for fam, (doc, dev) in seen.items()]
    return Table(f"{case.name}: how to read θ_l — the location parameter of each family, and its priors",
                 ["Family", "θ_l and the nuisance parameters", "Priors against the thesis's (Eq. 5.2, 5.3)"],
                 rows)


def summary_table(result: StudyResult) -> Table:
    """Final decision per test case and approach, the thesis's beside it, and the verdict line."""
    approaches = ("parameter_estimation", "model_comparison")
    rows = [[name, *(tc.decision[a].capitalize() for a in approaches),
             _thesis_final(tc),
             ", ".join(tc.excluded_metrics) or "none"] for name, tc in result.test_cases.items()]
    notes = {i: [f"{tc.name}: an acceptance the samples disagree with: {', '.join(tc.guard_objections)}"]
             for i, tc in enumerate(result.test_cases.values())
             if tc.guard_objections and "accepted" in tc.decision.values()}
    return Table("Final decision per test case", ["Test case", "Parameter estimation", "Model comparison",
                                                   "Thesis θ_l (PE / MC)", "Metrics excluded"], rows,
                 notes=notes, footer=[tc.verdict for tc in result.test_cases.values()])


def _both(decisions: dict[str, str]) -> str:
    """"valid" where both approaches agree, else "valid / inconclusive" (PE / MC)."""
    pe, mc = decisions["parameter_estimation"], decisions["model_comparison"]
    return pe if pe == mc else f"{pe} / {mc}"


def manoeuvre_table(case: TestCaseRecord) -> Table:
    """Multi-manoeuvre studies: the decision of every metric, manoeuvre by manoeuvre (rows) and metric
    (columns), with the share of samples within ε, and each manoeuvre's final decision over its
    included metrics; empty for a single-manoeuvre study."""
    groups = case.manoeuvres
    names = list(dict.fromkeys(key.rpartition("/")[2] for keys in groups.values() for key in keys))
    symbols = {}     # a metric's symbol (the first word of its label, e.g. "RWA_ay"), else its key
    for keys in groups.values():
        for key in keys:
            name = key.rpartition("/")[2]
            label = case.metrics[key].label.partition(": ")[2]
            symbols.setdefault(name, label.split(" ")[0] if " " in label else name)
    rows = []
    for manoeuvre, keys in groups.items():
        cells = dict.fromkeys(names, "")
        for key in keys:
            m = case.metrics[key]
            share = (f" ({percent(m.guard.share_within_eps)} ≤ ε)" if m.guard is not None else
                     f" (no value on {m.abstract_failures.n} of {m.abstract_failures.n_defined})"
                     if m.abstract_failures is not None else "")
            word = _both({a: m.decision(a) for a in ("parameter_estimation", "model_comparison")})
            cells[key.rpartition("/")[2]] = (word if m.included else f"excluded ({word})") + share
        rows.append([manoeuvre, *cells.values(), _both(case.manoeuvre_decision[manoeuvre])])
    return Table(f"{case.name}: decisions by manoeuvre and metric (parameter estimation / model "
                 "comparison where they differ)", ["Manoeuvre", *(symbols[n] for n in names),
                                                    "Manoeuvre decision"], rows)


def run_tables(result: StudyResult) -> list[Table]:
    """Wall time per stage, versions and the analysis options of the run."""
    return [
        Table("Wall time per stage [s]", ["Stage", "Seconds"],
              [[k, fmt(v, 3)] for k, v in result.timings.items()]),
        Table("Versions", ["Package", "Version"], [[k, v] for k, v in result.metadata["versions"].items()]),
        Table("Analysis options", ["Option", "Value"], [[k, fmt(v)] for k, v in result.options.items()]),
    ]


# ----- calibration --------------------------------------------------------------------------------
def calibration_table(result: StudyResult) -> Table:
    """The calibration's posterior per estimated quantity (a tied group once): the value before, the
    posterior mean, sd, 95 % HDI, R-hat, bulk ESS and whether the manoeuvres identify it (why not)."""
    cal = result.calibration
    rows, notes = [], {}
    for i, (label, p) in enumerate((cal.estimated() if cal else {}).items()):
        hdi = p.get("hdi") or [None, None]
        units = f" [{p['units']}]" if p.get("units") else ""
        rows.append([label + units, fmt(p.get("start")), fmt(p.get("mean")), fmt(p.get("sd"), 3),
                     f"[{fmt(hdi[0])}, {fmt(hdi[1])}]", fmt(p.get("rhat")), fmt(p.get("ess_bulk"), 3),
                     yes_no(bool(p.get("identifiable")))])
        why = p.get("not_identifiable_because") or []
        if why:
            notes[i] = [f"{label} not identifiable: " + "; ".join(why)]
    columns = ["Parameter", "Before", "Mean", "sd", "95 % HDI", "R-hat", "ESS bulk", "Identifiable"]
    return Table("Calibrated parameters: posterior mean, sd and 95 % HDI", columns, rows, notes)


def calibration_facts(result: StudyResult) -> list[str]:
    """Convergence, sampler, draws and wall time of the calibration, one sentence each."""
    cal = result.calibration
    if cal is None:
        return []
    d = cal.diagnostics
    status = "converged" if cal.converged else "NOT converged"
    return [f"Sampler {status}: R-hat max {fmt(d.get('rhat_max'))} (limit {fmt(d.get('rhat_limit'))}), "
            f"bulk ESS min {fmt(d.get('ess_bulk_min'), 3)}; {d.get('walkers')} walkers × {d.get('steps')} "
            f"steps after {d.get('burn_in_steps')} burn-in steps, acceptance "
            f"{fmt(d.get('acceptance_mean'), 2)}.",
            f"{d.get('sampler', '')}.",
            f"Wall time of the calibration {cal.seconds:.1f} s ({d.get('parameter_sets_evaluated')} "
            f"parameter sets, {d.get('model_runs_per_parameter_set')} abstract-model runs each)."]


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
