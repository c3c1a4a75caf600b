"""Typed records of a study's results, from one metric up to the whole study.

The analysis fills them, the decision rules read them, and every output is made from them: the
``results.json`` document (:mod:`bayesval.study.results_json`, one serializer), the HTML report and
the terminal tables. The hypothesis results inside (:class:`~bayesval.hypothesis.results.
ParameterEstimationResult`, ``ModelComparisonResult``, ``PPCResult``) stay typed to the end.

Units: d, ε, θ_l and HDI bounds are fractions (0.06 = 6 %); times in seconds.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from bayesval.hypothesis.decisions import Decision, FinalDecision
from bayesval.hypothesis.functionals import FunctionalResult
from bayesval.hypothesis.joint import JointResult
from bayesval.hypothesis.prior_sensitivity import PriorSensitivity
from bayesval.hypothesis.results import ModelComparisonResult, ParameterEstimationResult, PPCResult
from bayesval.serialize import jsonable

APPROACHES = ("parameter_estimation", "model_comparison")


# ----- the study as run -------------------------------------------------------------------------
def _metric_label(key: str, labels: dict[str, str]) -> str:
    """A metric's label; ``<manoeuvre>/<metric>`` (multi-manoeuvre studies) as ``<manoeuvre>: label``."""
    manoeuvre, _, metric = key.rpartition("/")
    label = labels.get(metric, metric)
    return f"{manoeuvre}: {label}" if manoeuvre else label



@dataclass(frozen=True)
class StudyInfo:
    """What the analysis and the outputs need from a study config, in plain types."""

    name: str
    seed: int | None
    samples: int | None
    test_cases: dict[str, dict[str, float]]          # name -> changed abstract parameters (absolute values)
    test_case_descriptions: dict[str, str]
    metrics: dict[str, float]                        # stable metric key -> ε (fraction)
    metric_labels: dict[str, str]
    metric_functionals: dict[str, str | None]        # a metric's own functional (None: the study's)
    uncertain: dict[str, dict]                       # parameter -> {"distribution": ..., "args": ...}
    abstract_params: dict[str, float]
    abstract_param_units: dict[str, str]
    manoeuvre: dict[str, Any]
    config: dict[str, Any]                           # the whole validated config, JSON-able
    source: str | None = None

    @classmethod
    def from_study(cls, study: Any) -> StudyInfo:
        """The plain view of a loaded :class:`bayesval.campaign.config.Study`."""
        from bayesval.metrics import LABELS
        from bayesval.vehicles.params import UNITS

        spec = study.spec
        params = study.abstract_params().as_dict()
        if spec.abstract.model != "builtin":  # a user abstract model: its numeric keyword arguments
            params = {k: float(v) for k, v in spec.abstract.params.items()
                      if isinstance(v, int | float) and not isinstance(v, bool)}
        return cls(
            name=spec.name,
            seed=int(spec.seed),
            samples=int(spec.samples),
            test_cases=study.test_case_changes(),
            test_case_descriptions={tc.name: tc.description for tc in spec.test_cases},
            metrics=dict(study.epsilon),
            metric_labels={k: _metric_label(k, LABELS) for k in study.metric_specs},
            metric_functionals={k: m.functional for k, m in study.metric_specs.items()},
            uncertain={k: v.model_dump(mode="json") for k, v in spec.uncertain.items()},
            abstract_params=params,
            abstract_param_units={k: UNITS.get(k, "") for k in params},
            manoeuvre=(dict(spec.manoeuvre) if not spec.manoeuvres
                       else {"manoeuvres": [m.model_dump(mode="json") for m in spec.manoeuvres]}),
            config=spec.model_dump(mode="json"),
            source=study.source,
        )

    @property
    def config_hash(self) -> str:
        """SHA-256 of the canonical JSON of the validated config (samples count included)."""
        blob = json.dumps(jsonable(self.config), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(blob.encode()).hexdigest()

    @property
    def nominal(self) -> dict[str, float]:
        """The uncertain-parameter values of the stored nominal run (empty: their medians)."""
        return dict((self.config.get("timeseries") or {}).get("nominal") or {})

    def label(self, metric: str) -> str:
        return self.metric_labels.get(metric) or metric


# ----- one metric ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class DataSummary:
    """The relative differences d of one metric over its usable samples."""

    n: int
    n_excluded: int                 # non-finite d (diverged runs) or samples the campaign flagged
    mean: float | None
    sd: float | None                # ddof = 1
    min: float | None
    max: float | None
    median: float | None
    q95: float | None
    n_above_one: int                # d > 1, kept

    @classmethod
    def of(cls, d_all: np.ndarray, usable: np.ndarray) -> DataSummary:
        y = np.asarray(d_all, dtype=float)[usable]
        n_excl = int((~usable).sum())
        if y.size == 0:
            return cls(0, n_excl, None, None, None, None, None, None, 0)
        return cls(n=int(y.size), n_excluded=n_excl, mean=float(y.mean()),
                   sd=float(y.std(ddof=1)) if y.size > 1 else 0.0, min=float(y.min()), max=float(y.max()),
                   median=float(np.median(y)), q95=float(np.quantile(y, 0.95)),
                   n_above_one=int((y > 1).sum()))

    def to_dict(self) -> dict[str, Any]:
        return jsonable(self.__dict__)


@dataclass(frozen=True)
class Note:
    """A warning attached to one metric: what it says, which step it comes from, and whether it can
    change the metric's decision (a failed step, a guard that disagrees, a numerical failure) or is a
    note on the side (a near tie, a PPC statistic the decision does not use)."""

    text: str
    step: str                       # "data", "guard", "likelihood", "thesis", "decision", ...
    affects_decision: bool = False

    def __str__(self) -> str:
        return self.text if self.step in ("data", "") else f"{self.step}: {self.text}"

    def to_dict(self) -> dict[str, Any]:
        return {"text": self.text, "step": self.step, "affects_decision": self.affects_decision}


@dataclass(frozen=True)
class RejectedFamily:
    """A better-ranked likelihood family the selection passed over, and why."""

    family: str
    reason: str
    p_values: dict[str, float] | None = None

    def to_dict(self) -> dict[str, Any]:
        return jsonable({"family": self.family, "reason": self.reason, "p_values": self.p_values})


@dataclass(frozen=True)
class LikelihoodChoice:
    """The likelihood family chosen for one metric (§4.3) and the ranking it was chosen from."""

    family: str
    params: dict[str, float]        # maximum-likelihood native parameters
    location: str | None            # the thesis's name of θ_l for this family
    location_doc: str | None
    ranked_by: str
    selected_by: str                # "ppc" or "rank"
    rejected: tuple[RejectedFamily, ...]
    ranking: tuple[dict[str, Any], ...]   # rows in rank order (RankRow.to_dict() with the tie flags)
    notes: tuple[str, ...]          # near ties, the family passed over

    def to_dict(self) -> dict[str, Any]:
        return jsonable({"family": self.family, "params": self.params, "location": self.location,
                         "location_doc": self.location_doc, "ranked_by": self.ranked_by,
                         "selected_by": self.selected_by, "rejected": [r.to_dict() for r in self.rejected],
                         "ranking": list(self.ranking), "warnings": list(self.notes)})


@dataclass(frozen=True)
class EpsScan:
    """log10 B01 and both decisions over a grid of ε (multiples of the configured ε)."""

    eps: tuple[float, ...]
    log10_bf01: tuple[float | None, ...]
    mc_decision: tuple[str | None, ...]
    pe_decision: tuple[str | None, ...]

    def to_dict(self) -> dict[str, Any]:
        return jsonable({"eps": self.eps, "log10_bf01": self.log10_bf01, "mc_decision": self.mc_decision,
                         "pe_decision": self.pe_decision})


@dataclass
class ThesisTest:
    """The thesis's test on the chosen family's location parameter θ_l, H0: θ_l ≤ ε: parameter
    estimation (§4.4) and model comparison (§4.5), with the inclusion rule of §5.3.2.2 (a metric whose
    statistical model the PPC flags as biased leaves the thesis's decision)."""

    family: str
    priors: str                                 # "default" or "thesis" (Eq. 5.2, 5.3)
    parameter_estimation: ParameterEstimationResult | None = None
    model_comparison: ModelComparisonResult | None = None
    included: bool = True
    exclusion_reason: str | None = None
    eps_scan: EpsScan | None = None
    location_doc: str | None = None             # what θ_l is in this family
    prior_deviations: tuple[dict[str, str], ...] = ()   # where the priors differ from the thesis's, and why
    prior_sensitivity: PriorSensitivity | None = None   # log10 B01 and κ under other priors

    def decision(self, approach: str) -> Decision:
        result = getattr(self, approach)
        return result.decision if result is not None else "inconclusive"


@dataclass(frozen=True)
class Guard:
    """What the samples themselves say, set beside a decision: the share of usable samples with
    d ≤ ε and their mean. ``agrees`` is False where a deciding decision says "valid" while the share is
    below c (or the mean above ε), or "invalid" while the share is at least c and the mean within ε;
    ``thesis_agrees`` the same for the thesis's decisions on θ_l."""

    share_within_eps: float
    sample_mean: float
    coverage: float                 # the c the share is held against
    agrees: bool                    # with the deciding decisions
    reason: str | None = None
    thesis_agrees: bool = True      # with the thesis's decisions on θ_l
    thesis_reason: str | None = None

    def to_dict(self) -> dict[str, Any]:
        return jsonable({"share_within_eps": self.share_within_eps, "sample_mean": self.sample_mean,
                         "coverage": self.coverage, "agrees": self.agrees, "reason": self.reason,
                         "thesis_agrees": self.thesis_agrees, "thesis_reason": self.thesis_reason})


@dataclass(frozen=True)
class MeasuredGroup:
    """The two groups of a metric decided on measured runs (§6.3, not paired): the measured values
    ``measured`` (from ``source``, the runs that measured the metric) and the abstract model's
    ``abstract`` over the campaign's usable samples, in the metric's SI unit; ``plug_in`` is the
    functional's sample relative difference |F̂(A) − F̂(M)| / |F̂(M)| the guard holds against ε."""

    source: str
    measured: np.ndarray = field(repr=False)
    abstract: np.ndarray = field(repr=False)
    plug_in: float | None = None

    @staticmethod
    def _summary(y: np.ndarray) -> dict[str, Any]:
        return {"n": int(y.size), "mean": float(y.mean()), "sd": float(y.std(ddof=1)) if y.size > 1 else 0.0,
                "median": float(np.median(y)), "min": float(y.min()), "max": float(y.max())}

    def to_dict(self) -> dict[str, Any]:
        """``results.json``'s ``measured`` entry of a metric: both groups summarised, the measured
        values themselves, and the plug-in relative difference."""
        return jsonable({"source": self.source, "measured": {**self._summary(self.measured),
                                                             "values": self.measured.tolist()},
                         "abstract": self._summary(self.abstract),
                         "plug_in_relative_difference": self.plug_in})


@dataclass(frozen=True)
class AbstractFailures:
    """Samples on which the abstract model gives no value of the metric while the reference does (its
    run diverged or failed, or the metric is undefined on it, e.g. a free response that does not decay
    has no damping ratio): evidence against the model, not missing data, so they cap the decision.

    ``decision`` is "invalid" where they alone rule H0 out (their share exceeds 1 − L for a functional
    at cdf level L: the coverage's c, the quantile's q, the median's 0.5, every sample for the mean and
    θ_l), else "inconclusive" (a "valid" on the other samples cannot stand)."""

    n: int                          # such samples
    n_defined: int                  # samples where the reference gives a value (these + the usable)
    decision: str                   # "invalid" or "inconclusive"
    reason: str

    def to_dict(self) -> dict[str, Any]:
        return jsonable(self.__dict__)


@dataclass
class FigureData:
    """Arrays the report draws for one metric (kept in memory, not written to results.json)."""

    theta: np.ndarray | None = None            # posterior draws of θ_l (the thesis's test)
    predictive: np.ndarray | None = None       # (datasets, n) posterior predictive draws of d
    density_x: np.ndarray | None = None        # grid over the data and the fitted likelihood's pdf
    density: np.ndarray | None = None


@dataclass
class MetricRecord:
    """Everything the study found for one (test case, metric)."""

    test_case: str
    metric: str
    label: str
    eps: float
    data: DataSummary
    functional: str = "coverage"               # the deciding functional, as the study file spells it
    rule: str = "functional"                   # "functional" or "thesis": which result decides
    likelihood: LikelihoodChoice | None = None
    ppc: PPCResult | None = None
    thesis: ThesisTest | None = None
    decisive: FunctionalResult | None = None   # the deciding functional's result
    beside: list[FunctionalResult] = field(default_factory=list)   # the same functional, other inference
    guard: Guard | None = None
    included: bool = False
    exclusion_reason: str | None = None
    notes: list[Note] = field(default_factory=list)
    failures: dict[str, str] = field(default_factory=dict)      # step -> "<step> failed: <error>"
    eps_scan: EpsScan | None = None
    seconds: dict[str, float] = field(default_factory=dict)
    inference_data: str | None = None          # path of the InferenceData, relative to the output folder
    d: np.ndarray = field(default_factory=lambda: np.empty(0), repr=False)
    covariates: dict[str, np.ndarray] = field(default_factory=dict, repr=False)
    figures: FigureData = field(default_factory=FigureData, repr=False)
    #: the groups of a two-sample decision on measured runs (None: the thesis's paired d decides)
    measured: MeasuredGroup | None = None
    #: samples where only the abstract model gives no value; they cap the decision (see the class)
    abstract_failures: AbstractFailures | None = None

    def decision(self, approach: str) -> Decision:
        """This metric's decision by ``approach`` under its rule ("inconclusive" where the step failed),
        capped by the samples on which only the abstract model failed (:class:`AbstractFailures`)."""
        if self.rule == "thesis":
            found = self.thesis.decision(approach) if self.thesis is not None else "inconclusive"
        elif self.decisive is None:
            found = "inconclusive"
        else:
            found = (self.decisive.decision_pe if approach == "parameter_estimation"
                     else self.decisive.decision_mc)
        cap = self.abstract_failures
        if cap is None or found == "invalid":
            return found
        return "invalid" if cap.decision == "invalid" else "inconclusive" if found == "valid" else found

    @property
    def parameter_estimation(self) -> ParameterEstimationResult | None:
        """The thesis's parameter estimation on θ_l (shorthand)."""
        return self.thesis.parameter_estimation if self.thesis is not None else None

    @property
    def model_comparison(self) -> ModelComparisonResult | None:
        """The thesis's model comparison on θ_l (shorthand)."""
        return self.thesis.model_comparison if self.thesis is not None else None

    @property
    def warnings(self) -> list[Note]:
        """Failed steps first, then the notes that can change the decision, then the others
        (deduplicated, in order)."""
        failed = [Note(text, "", True) for text in self.failures.values()]
        ordered = failed + [n for n in self.notes if n.affects_decision] + [n for n in self.notes
                                                                             if not n.affects_decision]
        return list(dict.fromkeys(ordered))


# ----- the calibration the study's abstract model came from ---------------------------------------
@dataclass(frozen=True)
class CalibrationFit:
    """One calibration manoeuvre's time series (``docs/calibration.md``): ``reference``, ``calibrated``
    (the abstract model at the posterior means) and ``start`` (at the ``[vehicle]`` values before
    calibration), each (channel, point, time) on the grid ``t`` [s]; ``points`` names each point (e.g.
    "payload_fraction 0.5")."""

    label: str
    t: np.ndarray
    channels: tuple[str, ...]
    units: tuple[str, ...]
    points: tuple[str, ...]
    reference: np.ndarray
    calibrated: np.ndarray
    start: np.ndarray


@dataclass(frozen=True)
class CalibrationRecord:
    """The Bayesian calibration that gave the study's ``[vehicle]`` values: ``parameters`` per
    abstract-model parameter as in ``calibration.json`` (mean, sd, hdi, identifiable, rhat, ess_bulk,
    estimated_as, ...), its ``diagnostics``, wall time ``seconds``, ``converged``, its ``warnings``, the
    fits for the report and ``output``, the folder of its own files relative to the study's output."""

    parameters: dict[str, dict[str, Any]]
    diagnostics: dict[str, Any]
    seconds: float
    converged: bool
    warnings: tuple[str, ...] = ()
    not_identifiable: tuple[str, ...] = ()
    fits: tuple[CalibrationFit, ...] = ()
    output: str | None = None

    @classmethod
    def of(cls, result: Any, output: str | None = None) -> CalibrationRecord:
        """The record of a :class:`bayesval.calibration.CalibrationResult`."""
        doc = result.to_dict()
        points = result.data.points
        n = len(next(iter(points.values()))) if points else 1
        names = tuple(", ".join(f"{k} {float(v[i]):.3g}" for k, v in points.items()) for i in range(n))
        channels = tuple(result.data.channels)
        units = tuple(result.noise[c].units if c in result.noise else "" for c in channels)
        fits = tuple(CalibrationFit(f.label, np.asarray(f.t), channels, units, names, np.asarray(f.reference),
                                    np.asarray(f.calibrated), np.asarray(f.start)) for f in result.fit_series)
        return cls(parameters=doc["parameters"], diagnostics=doc["diagnostics"],
                   seconds=float(doc["seconds"]),
                   converged=bool(doc["converged"]), warnings=tuple(doc["warnings"]),
                   not_identifiable=tuple(doc["not_identifiable"]), fits=fits, output=output)

    def estimated(self) -> dict[str, dict[str, Any]]:
        """One entry per estimated quantity (a tied group once, under its label ``A=B=C``)."""
        out: dict[str, dict[str, Any]] = {}
        for name, p in self.parameters.items():
            out.setdefault(p.get("estimated_as", name), p)
        return out

    def to_dict(self) -> dict[str, Any]:
        """The ``calibration`` section of ``results.json`` (the keys of ``calibration.json``)."""
        return jsonable({"parameters": self.parameters, "diagnostics": self.diagnostics,
                         "seconds": self.seconds,
                         "converged": self.converged, "warnings": list(self.warnings),
                         "not_identifiable": list(self.not_identifiable), "output": self.output})


# ----- test cases and the study --------------------------------------------------------------------
@dataclass
class TestCaseRecord:
    """One test case: its metrics and the final decision per approach (§5.4.2.3)."""

    __test__ = False                 # not a pytest test class

    name: str
    description: str
    overrides: dict[str, float]
    metrics: dict[str, MetricRecord]
    decision: dict[str, FinalDecision] = field(default_factory=dict)          # by the study's rule
    thesis_decision: dict[str, FinalDecision] = field(default_factory=dict)   # by the thesis's test
    #: multi-manoeuvre studies: the final decision per approach over each manoeuvre's included
    #: metrics (keys ``<manoeuvre>/<metric>``); empty for a single-manoeuvre study
    manoeuvre_decision: dict[str, dict[str, FinalDecision]] = field(default_factory=dict)
    #: P(every included metric's H0 | d), family-free on the same samples (shown beside the decision)
    joint: JointResult | None = None
    joint_reason: str | None = None                                            # why there is none
    #: where d ≤ ε in the uncertain parameter, per metric (:mod:`bayesval.study.validity_domain`)
    validity_domain: dict[str, dict] | None = None

    @property
    def manoeuvres(self) -> dict[str, list[str]]:
        """Metric keys by manoeuvre, in study order (``{}`` for a single-manoeuvre study)."""
        groups: dict[str, list[str]] = {}
        for key in self.metrics:
            manoeuvre, _, _ = key.rpartition("/")
            if manoeuvre:
                groups.setdefault(manoeuvre, []).append(key)
        return groups

    @property
    def included_metrics(self) -> list[str]:
        return [k for k, m in self.metrics.items() if m.included]

    @property
    def excluded_metrics(self) -> dict[str, str | None]:
        return {k: m.exclusion_reason for k, m in self.metrics.items() if not m.included}

    def deciding(self, decision: str) -> dict[str, list[str]]:
        """The included metrics whose decision is ``decision``, by approach."""
        return {a: [k for k, m in self.metrics.items() if m.included and m.decision(a) == decision]
                for a in APPROACHES}

    @property
    def verdict(self) -> str:
        """One line: the final decision and the metrics that caused a rejection (or, where nothing was
        rejected, the ones that left it open), per approach, merged where both approaches agree."""
        said = {}
        for a in APPROACHES:
            final = self.decision.get(a, "inconclusive")
            if final == "rejected":
                said[a] = f"rejected by {', '.join(self.deciding('invalid')[a])}"
            elif final == "inconclusive":
                open_ = self.deciding("inconclusive")[a]
                said[a] = ("inconclusive: " + ", ".join(open_) + " undecided" if open_ else
                           "inconclusive: no metric left to decide on")
            else:
                said[a] = "accepted"
        pe, mc = (said[a] for a in APPROACHES)
        text = f"{pe} (both approaches)" if pe == mc else f"parameter estimation {pe}; model comparison {mc}"
        objections = self.guard_objections if "accepted" in (pe, mc) else []
        if objections:
            text += "; but the samples disagree: " + ", ".join(objections)
        return f"{self.name} {text}"

    @property
    def guard_objections(self) -> list[str]:
        """Metrics whose samples contradict an acceptance — share within ε below c, or mean above ε —,
        included or not: an acceptance never stands beside them unsaid (a metric left out as biased
        still holds the samples' word)."""
        out = []
        for key, m in self.metrics.items():
            g = m.guard
            if g is None or not (g.share_within_eps < g.coverage or g.sample_mean > m.eps):
                continue
            why = "" if m.included else " (excluded from the decision)"
            out.append(f"{key} {100 * g.share_within_eps:.1f} % within ε{why}")
        return out


@dataclass
class StudyResult:
    """The whole study: its config, campaign samples, per-metric records, decisions, run facts."""

    info: StudyInfo
    test_cases: dict[str, TestCaseRecord]
    options: dict[str, Any]
    metadata: dict[str, Any]
    timings: dict[str, float]
    samples: dict[str, np.ndarray] = field(default_factory=dict, repr=False)   # sampled uncertain params
    #: reference runs outside the model's validity envelope, per condition, and what d does with them
    outside_validity: dict[str, int] | None = None
    outside_validity_handling: str = "exclude"
    #: recorded reference runs resampled onto the study's grid: how many, from which steps ("" none)
    resampled: str = ""
    #: the calibration the abstract model's ``[vehicle]`` values come from (None: not calibrated here)
    calibration: CalibrationRecord | None = None
    out_dir: Path | None = None
    results_path: Path | None = None
    report_path: Path | None = None

    def records(self) -> Iterator[MetricRecord]:
        """Every metric record, test case by test case."""
        for tc in self.test_cases.values():
            yield from tc.metrics.values()

    @property
    def decisions(self) -> dict[str, dict[str, FinalDecision]]:
        return {name: dict(tc.decision) for name, tc in self.test_cases.items()}

    def summary(self) -> xr.Dataset:
        """The study's numbers as an :class:`xarray.Dataset` indexed by (test_case, metric).

        Variables: ``eps``, ``n``, ``mean`` and ``share_within_eps`` (of d), ``functional``, the deciding
        functional's ``hdi_lower``/``hdi_upper``, ``p_h0``, ``log10_bf01``, ``kappa``, ``pe_decision``,
        ``mc_decision``; the thesis's ``family``, ``thesis_hdi_lower``/``thesis_hdi_upper``,
        ``thesis_log10_bf01``, ``thesis_pe_decision``, ``thesis_mc_decision``; ``included``. Missing
        entries are NaN (numbers) or "" (strings).
        """
        tcs = list(self.test_cases)
        metrics = list(dict.fromkeys(k for tc in self.test_cases.values() for k in tc.metrics))
        shape = (len(tcs), len(metrics))
        numbers = ("eps", "n", "mean", "share_within_eps", "hdi_lower", "hdi_upper", "p_h0", "log10_bf01",
                   "kappa", "thesis_hdi_lower", "thesis_hdi_upper", "thesis_log10_bf01")
        words = ("functional", "family", "pe_decision", "mc_decision", "thesis_pe_decision",
                 "thesis_mc_decision")
        num = {k: np.full(shape, np.nan) for k in numbers}
        txt = {k: np.full(shape, "", dtype=object) for k in words}
        included = np.zeros(shape, dtype=bool)

        def put(table, key, i, j, value):
            if value is not None:
                table[key][i, j] = value

        for i, tc in enumerate(tcs):
            for j, key in enumerate(metrics):
                m = self.test_cases[tc].metrics.get(key)
                if m is None:
                    continue
                included[i, j] = m.included
                put(num, "eps", i, j, m.eps)
                put(num, "n", i, j, m.data.n)
                put(num, "mean", i, j, m.data.mean)
                put(txt, "functional", i, j, m.functional)
                txt["pe_decision"][i, j] = m.decision("parameter_estimation")
                txt["mc_decision"][i, j] = m.decision("model_comparison")
                if m.guard is not None:
                    put(num, "share_within_eps", i, j, m.guard.share_within_eps)
                if m.likelihood is not None:
                    put(txt, "family", i, j, m.likelihood.family)
                f = m.decisive
                if f is not None:
                    num["hdi_lower"][i, j], num["hdi_upper"][i, j] = f.hdi
                    put(num, "p_h0", i, j, f.p_h0)
                    put(num, "log10_bf01", i, j, f.log10_bf01)
                    put(num, "kappa", i, j, f.kappa)
                pe, mc = m.parameter_estimation, m.model_comparison
                if pe is not None:
                    num["thesis_hdi_lower"][i, j], num["thesis_hdi_upper"][i, j] = pe.hdi
                    txt["thesis_pe_decision"][i, j] = pe.decision
                if mc is not None:
                    num["thesis_log10_bf01"][i, j] = mc.log10_bf01
                    txt["thesis_mc_decision"][i, j] = mc.decision
        dims = ("test_case", "metric")
        data = {k: (dims, v) for k, v in {**num, **{k: v.astype(str) for k, v in txt.items()}}.items()}
        data["included"] = (dims, included)
        return xr.Dataset(data, coords={"test_case": tcs, "metric": metrics},
                          attrs={"study": self.info.name, "config_hash": self.info.config_hash})
