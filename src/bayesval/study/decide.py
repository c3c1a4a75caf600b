"""Which metrics count, and the final decision of each test case (thesis §5.3.2.2, §5.4.2.3).

A metric counts for the final decision unless its statistical model is *biased for the decision*:
the Bayesian p-value of one of ``options.bias_statistics`` (default T = mean, as the thesis's Tables
5.5/5.9/5.13) leaves the PPC band, and ``options.exclude_biased`` is set (§5.3.2.2 recommends it).
p-values of the other statistics outside the band become notes. The decision rules themselves live
in :mod:`bayesval.hypothesis.decisions`.
"""

from __future__ import annotations

from bayesval.hypothesis.decisions import final_decision
from bayesval.study.options import AnalysisOptions
from bayesval.study.records import APPROACHES, MetricRecord, Note, TestCaseRecord
from bayesval.study.select import bias_outside


def inclusion(ppc, options: AnalysisOptions) -> tuple[bool, str | None, list[Note]]:
    """Whether a metric with this PPC counts for the final decision, the reason if not, and notes."""
    if ppc is None:
        return True, None, []
    lo, hi = ppc.band
    deciding = bias_outside(ppc, options)
    other = {k: v for k, v in ppc.p_values.items() if k not in deciding and not lo <= v <= hi}
    notes = []
    if other:
        text = (", ".join(f"p({k}) = {v:.2f}" for k, v in other.items())
                + f" outside [{lo:g}, {hi:g}]: the likelihood misses this aspect of d (the decision uses "
                f"T = {', '.join(options.bias_statistics)}, §5.3.2.2)")
        notes.append(Note(text, "posterior predictive check"))
    if options.exclude_biased and deciding:
        which = ", ".join(f"p({k}) = {v:.2f}" for k, v in deciding.items())
        return False, (f"excluded from the decision: biased statistical model ({which} outside "
                       f"[{lo:g}, {hi:g}], §5.3.2.2)"), notes
    return True, None, notes


def diagnostic_notes(result, step: str) -> list[Note]:
    """The warnings of a hypothesis result and of its sampler diagnostics."""
    if result is None:
        return []
    notes = [Note(w, step) for w in result.warnings]
    d = result.diagnostics
    if not d.passed and not notes:
        messages = "; ".join(map(str, d.messages)) or "see diagnostics"
        notes.append(Note(f"sampler diagnostics failed ({messages})", step))
    if d.retried:
        notes.append(Note("diagnostics failed at first and the sampler was re-run with more tuning", step))
    return list(dict.fromkeys(notes))


def fill_record(record: MetricRecord, analysis, options: AnalysisOptions) -> None:
    """Put one metric's analysis, its inclusion and its notes into ``record``."""
    included, reason, ppc_notes = inclusion(analysis.ppc, options)
    record.likelihood = analysis.likelihood
    record.parameter_estimation = analysis.parameter_estimation
    record.model_comparison = analysis.model_comparison
    record.ppc = analysis.ppc
    record.eps_scan, record.seconds, record.figures = analysis.eps_scan, analysis.seconds, analysis.figures
    record.failures = dict(analysis.failures)
    record.included, record.exclusion_reason = included, reason
    lik = [Note(n, "likelihood") for n in (analysis.likelihood.notes if analysis.likelihood else ())]
    record.notes = [*record.notes, *ppc_notes, *lik,
                    *diagnostic_notes(analysis.parameter_estimation, "parameter estimation"),
                    *diagnostic_notes(analysis.model_comparison, "model comparison")]


def decide_test_case(case: TestCaseRecord) -> None:
    """Final decision per approach over the metrics included in the decision (§5.4.2.3)."""
    included = [m for m in case.metrics.values() if m.included]
    case.decision = {a: final_decision(m.decision(a) for m in included) for a in APPROACHES}
