"""Which metrics count, the guard beside each decision, and the final decision of each test case.

* **Inclusion** (§5.3.2.2): a decision that rests on a likelihood family (the thesis's test on θ_l, or
  a functional under the selected family) leaves out a metric whose statistical model the posterior
  predictive check flags as biased — the Bayesian p-value of one of ``options.bias_statistics``
  (default T = mean, as the thesis's Tables 5.5/5.9/5.13) outside the PPC band. A family-free or
  family-averaged decision does not rest on that family, so its metrics stay in.
* **Guard**: the share of samples with d ≤ ε and their mean, set against the decision; where they
  disagree the first note of the metric says so (:func:`guard`; on measured runs the plug-in relative
  difference of the two groups, :func:`two_sample_guard`).
* **Abstract-model failures**: samples on which only the abstract model gives no value cap the
  decision (:func:`abstract_failures`): a model that fails where the reference runs is not valid there.
* **Final decision** (§5.4.2.3) per approach over the included metrics, by the study's rule, and
  the thesis's own final decision beside it. The rules are :mod:`bayesval.hypothesis.decisions`.
"""

from __future__ import annotations

from bayesval.hypothesis.decisions import final_decision
from bayesval.study.options import AnalysisOptions
from bayesval.study.records import APPROACHES, AbstractFailures, Guard, MetricRecord, Note, TestCaseRecord
from bayesval.study.select import bias_outside


def ppc_inclusion(ppc, options: AnalysisOptions) -> tuple[bool, str | None, list[Note]]:
    """Whether a family-based decision with this PPC counts, the reason if not, and notes."""
    if ppc is None:
        return True, None, []
    lo, hi = ppc.band
    deciding = bias_outside(ppc, options)
    other = {k: v for k, v in ppc.p_values.items() if k not in deciding and not lo <= v <= hi}
    notes = []
    if other:
        text = (", ".join(f"p({k}) = {v:.2f}" for k, v in other.items())
                + f" outside [{lo:g}, {hi:g}]: the likelihood misses this aspect of d (the thesis's "
                f"inclusion uses T = {', '.join(options.bias_statistics)}, §5.3.2.2)")
        notes.append(Note(text, "posterior predictive check"))
    if options.exclude_biased and deciding:
        which = ", ".join(f"p({k}) = {v:.2f}" for k, v in deciding.items())
        return False, (f"excluded: biased statistical model ({which} outside [{lo:g}, {hi:g}], "
                       "§5.3.2.2)"), notes
    return True, None, notes


def diagnostic_notes(result, step: str, affects: bool) -> list[Note]:
    """The warnings of a hypothesis result and of its sampler diagnostics."""
    if result is None:
        return []
    notes = [Note(w, step, affects) for w in result.warnings]
    d = result.diagnostics
    if not d.passed and not notes:
        messages = "; ".join(map(str, d.messages)) or "see diagnostics"
        notes.append(Note(f"sampler diagnostics failed ({messages})", step, affects))
    if d.retried:
        notes.append(Note("diagnostics failed at first and the sampler was re-run with more tuning", step))
    return list(dict.fromkeys(notes))


def _disagreements(decisions: dict[str, str], looks_invalid: bool) -> list[str]:
    out = []
    for a, decision in decisions.items():
        if decision == "valid" and looks_invalid:
            out.append(f"{a.replace('_', ' ')} says valid")
        elif decision == "invalid" and not looks_invalid:
            out.append(f"{a.replace('_', ' ')} says invalid")
    return out


def guard(record: MetricRecord, coverage: float) -> Guard | None:
    """The samples' own word on the metric's decisions (by either approach, the deciding ones and the
    thesis's): the share of usable samples with d ≤ ε and their mean. A "valid" disagrees where the
    share is below c or the mean above ε; an "invalid" where the share is at least c and the mean
    within ε."""
    y = record.d
    if y.size == 0:
        return None
    share, mean = float((y <= record.eps).mean()), float(y.mean())
    looks_invalid = share < coverage or mean > record.eps
    facts = (f"but {100 * share:.1f} % of the samples have d ≤ ε = {record.eps:g} (c = {100 * coverage:g} %) "
             f"and their mean is {mean:.4g}")
    deciding = _disagreements({a: record.decision(a) for a in APPROACHES}, looks_invalid)
    thesis = _disagreements({a: record.thesis.decision(a) for a in APPROACHES} if record.thesis else {},
                            looks_invalid)
    return Guard(share, mean, coverage, agrees=not deciding,
                 reason=f"{' and '.join(deciding)}, {facts}" if deciding else None, thesis_agrees=not thesis,
                 thesis_reason=f"thesis (θ_l): {' and '.join(thesis)}, {facts}" if thesis else None)


def two_sample_guard(record: MetricRecord) -> Guard | None:
    """The groups' own word on a two-sample decision (measured runs, §6.3): the plug-in relative
    difference |F̂(A) − F̂(M)| / |F̂(M)| of the sample functionals (``sample_mean``) against ε; beside it
    the share of the abstract model's samples within ε of the measured mean (``record.d``), shown but
    held against no level (``coverage`` 0: the abstract model's spread over the uncertain conditions is
    not an error). A "valid" disagrees where the plug-in exceeds ε, an "invalid" where it is within."""
    g = record.measured
    if g is None or g.plug_in is None or record.d.size == 0:
        return None
    share, r = float((record.d <= record.eps).mean()), float(g.plug_in)
    looks_invalid = not r <= record.eps
    facts = (f"but the sample {record.functional} of the abstract model is {r:.4g} (relative) from that of "
             f"the {g.measured.size} measured runs, against ε = {record.eps:g}")
    deciding = _disagreements({a: record.decision(a) for a in APPROACHES}, looks_invalid)
    return Guard(share, r, 0.0, agrees=not deciding,
                 reason=f"{' and '.join(deciding)}, {facts}" if deciding else None)


def abstract_failures(n_failed: int, n_usable: int, functional, min_samples: int,
                      probability: float = 0.95) -> AbstractFailures | None:
    """The cap on a metric's decision from ``n_failed`` samples on which only the abstract model gives
    no value (``n_usable`` samples have d). Counted as d > ε they alone rule H0 out where the share π of
    such samples exceeds 1 − L, L the functional's cdf level (coverage c, quantile q, median 0.5): the
    cap is "invalid" where P(π > 1 − L) ≥ ``probability`` under π ~ Beta(n_failed + 1, n_usable + 1)
    (uniform prior) on at least ``min_samples`` samples; the mean and θ_l are undefined with any such
    sample, so only all of them rule those out. Otherwise a "valid" becomes "inconclusive"."""
    if n_failed <= 0:
        return None
    from scipy.stats import beta

    total = n_failed + n_usable
    level = functional.cdf_level if functional.cdf_level is not None else (
        0.5 if functional.kind == "median" else 1.0)
    p_beyond = (float(beta.sf(1.0 - level, n_failed + 1, n_usable + 1)) if level < 1.0
                else float(n_usable == 0))
    what = (f"the abstract model gives no value on {n_failed} of the {total} samples where the reference "
            "does (its run failed or diverged, or the metric is undefined on it)")
    if total >= min_samples and p_beyond >= probability:
        why = (f"P(their share > {1 - level:g}) {'> 0.999' if p_beyond > 0.999 else f'= {p_beyond:.3f}'}"
               if level < 1.0 else "no sample has a value")
        return AbstractFailures(n_failed, total, "invalid",
                                f"{what}; counted as d > ε they alone rule out H0 ({why}): invalid")
    return AbstractFailures(n_failed, total, "inconclusive",
                            f"{what}; a \"valid\" on the other samples cannot stand (inconclusive)")


def fill_record(record: MetricRecord, analysis, options: AnalysisOptions) -> None:
    """Put one metric's analysis, its inclusion, its guard and its notes into ``record``."""
    record.functional = analysis.functional
    record.likelihood, record.ppc, record.thesis = analysis.likelihood, analysis.ppc, analysis.thesis
    record.decisive, record.beside = analysis.decisive, list(analysis.beside)
    record.eps_scan, record.seconds, record.figures = analysis.eps_scan, analysis.seconds, analysis.figures
    record.failures = dict(analysis.failures)
    thesis_decides = options.rule == "thesis"
    on_family = thesis_decides or options.family not in ("none", "auto")
    included, reason, ppc_notes = ppc_inclusion(analysis.ppc, options)
    if record.thesis is not None:
        record.thesis.included, record.thesis.exclusion_reason = included, reason
    record.included = included if on_family else True
    record.exclusion_reason = None if record.included else f"excluded from the decision: {reason}"
    lik = [Note(n, "likelihood", thesis_decides) for n in (analysis.likelihood.notes if analysis.likelihood
                                                          else ())]
    functional_notes = [Note(n, "decision") for n in (record.decisive.notes if record.decisive else ())]
    thesis_notes = [note for result, step in ((record.parameter_estimation, "parameter estimation"),
                                              (record.model_comparison, "model comparison"))
                    for note in diagnostic_notes(result, f"thesis (θ_l) {step}", thesis_decides)]
    side = [Note(text, "side step") for text in analysis.side_failures]
    sensitivity = record.thesis.prior_sensitivity if record.thesis is not None else None
    if sensitivity is not None and sensitivity.flips:
        text = (f"prior sensitivity: the thesis's model comparison says {sensitivity.rows[0].decision} "
                f"under its priors but not under {', '.join(sensitivity.flips)}")
        side.insert(0, Note(text, "thesis (θ_l) model comparison", thesis_decides))
    notes = [*record.notes, *ppc_notes, *lik, *functional_notes, *thesis_notes, *side]
    record.guard = (two_sample_guard(record) if record.measured is not None
                    else guard(record, coverage=_coverage_level(record, options)))
    if record.guard is not None and not record.guard.agrees:
        notes.insert(0, Note(f"the guard disagrees: {record.guard.reason}", "guard", True))
    if record.guard is not None and not record.guard.thesis_agrees:
        text = f"the guard disagrees with the thesis's test: {record.guard.thesis_reason}"
        notes.insert(0 if thesis_decides else len(notes), Note(text, "guard", thesis_decides))
    record.notes = list(dict.fromkeys(notes))


def _coverage_level(record: MetricRecord, options: AnalysisOptions) -> float:
    """The c the guard's share is held against: the deciding functional's, else the study's."""
    f = options.functional_for(record.functional) if record.functional else None
    return float(f.c) if f is not None and f.kind == "coverage" else float(options.coverage)


def decide_test_case(case: TestCaseRecord) -> None:
    """Final decision per approach over the included metrics (§5.4.2.3), by the study's rule, and the
    thesis's final decision over the metrics its own inclusion keeps."""
    included = [m for m in case.metrics.values() if m.included]
    case.decision = {a: final_decision(m.decision(a) for m in included) for a in APPROACHES}
    case.manoeuvre_decision = {
        manoeuvre: {a: final_decision(case.metrics[k].decision(a) for k in keys if case.metrics[k].included)
                    for a in APPROACHES}
        for manoeuvre, keys in case.manoeuvres.items()}
    thesis = [m.thesis for m in case.metrics.values() if m.thesis is not None and m.thesis.included]
    case.thesis_decision = {a: final_decision(t.decision(a) for t in thesis) for a in APPROACHES}
