"""Result records of the hypothesis tests, each with ``to_dict()`` giving plain JSON types.

Every test result says whether its numbers can carry a decision (``numerical``: ``"ok"`` or
``"failed"`` with ``numerical_reason``; a failed result's ``decision`` is ``"inconclusive"``) and
sorts its messages: ``warnings`` can change the decision, ``notes`` cannot.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from bayesval.serialize import jsonable


@dataclass
class Diagnostics:
    """Sampler diagnostics and whether they passed (thresholds in :mod:`bayesval.hypothesis.diagnostics`)."""

    method: str                                   # "nuts", "quadrature", "model-index"
    passed: bool = True
    retried: bool = False
    rhat_max: float | None = None
    ess_bulk_min: float | None = None
    ess_tail_min: float | None = None
    divergences: int | None = None
    draws: int | None = None
    bound_fraction: dict[str, float] = field(default_factory=dict)   # share of draws piled at a bound
    quadrature_error: float | None = None        # natural-log error estimate of the quadrature
    switches: int | None = None                   # model-index: changes of model along the chains
    messages: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        return jsonable(asdict(self))


@dataclass
class ParameterEstimationResult:
    """HDI-vs-ROPE test (§2.1.4, §4.4): decision valid / invalid / inconclusive."""

    family: str
    eps: float
    hdi: tuple[float, float]                      # the shortest interval holding hdi_prob (§2.1.4)
    hdi_prob: float
    hdi_mcse: tuple[float, float]                 # error of the bounds: quadrature estimate, or MC s.e.
    p_h0: float                                   # P(θ_l ≤ ε | y)
    decision: str
    method: str
    diagnostics: Diagnostics
    posterior_mean: float
    warnings: list[str] = field(default_factory=list)      # can change the decision
    idata: Any = field(default=None, repr=False)  # arviz.InferenceData (posterior draws)
    hdi_region: list[tuple[float, float]] = field(default_factory=list)  # {p ≥ c} of mass hdi_prob
    region_decision: str | None = None            # the ROPE rule applied to hdi_region
    modes: list[float] = field(default_factory=list)       # local maxima of the marginal posterior
    knife_edge: bool = False                      # the decision rests on a choice the data do not make
    knife_edge_reason: str | None = None
    p_h0_error: float | None = None               # error estimate of p_h0
    numerical: str = "ok"                         # "ok" | "failed": can the numbers carry a decision
    numerical_reason: str | None = None
    notes: list[str] = field(default_factory=list)         # cannot change the decision
    evidence: Any = field(default=None, repr=False)        # the DatasetEvidence (quadrature), reusable

    def __getstate__(self) -> dict:
        """Pickled without ``evidence`` (a reusable cache, no part of the result sent between processes)."""
        return dict(self.__dict__, evidence=None)

    @property
    def multimodal(self) -> bool:
        """Whether the highest-density region has more than one interval."""
        return len(self.hdi_region) > 1

    def to_dict(self) -> dict:
        return jsonable({"family": self.family, "eps": self.eps, "hdi": list(self.hdi),
                       "hdi_prob": self.hdi_prob, "hdi_mcse": list(self.hdi_mcse), "p_h0": self.p_h0,
                       "p_h0_error": self.p_h0_error, "posterior_mean": self.posterior_mean,
                       "decision": self.decision, "hdi_region": [list(iv) for iv in self.hdi_region],
                       "region_decision": self.region_decision, "multimodal": self.multimodal,
                       "modes": list(self.modes), "knife_edge": self.knife_edge,
                       "knife_edge_reason": self.knife_edge_reason, "numerical": self.numerical,
                       "numerical_reason": self.numerical_reason, "method": self.method,
                       "diagnostics": self.diagnostics.to_dict(), "warnings": list(self.warnings),
                       "notes": list(self.notes)})


@dataclass
class ModelComparisonResult:
    """Bayes-factor test (§2.2.3, §4.5) with confidence κ, Table 2.1 category and decision."""

    family: str
    eps: float
    method: str
    log10_bf01: float                             # finite; a bound when ``bf01_bound`` is set
    log10_bf01_error: float                       # error estimate (quadrature) or MC standard error
    bf01: float | None                            # only where it fits a float
    bf01_bound: str | None                        # e.g. "B01 > 4000" when a chain never left one model
    confidence: float                             # κ as a fraction (Eq. 2.9)
    category: str
    decision: str
    prior_h0: float
    threshold: float
    diagnostics: Diagnostics
    log_marginal_h0: float | None = None          # ln p(y | H0) (default method)
    log_marginal_h1: float | None = None
    warnings: list[str] = field(default_factory=list)      # can change the decision
    idata: Any = field(default=None, repr=False)
    confidence_range: tuple[float, float] | None = None    # κ at log10 B01 ∓ its error
    log_evidence: float | None = None             # ln p(y | family), θ ~ U(0, 1) (default method)
    log_evidence_error: float | None = None
    numerical: str = "ok"                         # "ok" | "failed": can the numbers carry a decision
    numerical_reason: str | None = None
    notes: list[str] = field(default_factory=list)         # cannot change the decision
    evidence: Any = field(default=None, repr=False)        # the DatasetEvidence (default method)

    def __getstate__(self) -> dict:
        """Pickled without ``evidence`` (a reusable cache, no part of the result sent between processes)."""
        return dict(self.__dict__, evidence=None)

    def to_dict(self) -> dict:
        return jsonable({"family": self.family, "eps": self.eps, "method": self.method,
                       "log10_bf01": self.log10_bf01, "log10_bf01_error": self.log10_bf01_error,
                       "bf01": self.bf01, "bf01_bound": self.bf01_bound, "confidence": self.confidence,
                       "confidence_range": self.confidence_range and list(self.confidence_range),
                       "category": self.category, "decision": self.decision, "prior_h0": self.prior_h0,
                       "threshold": self.threshold, "log_marginal_h0": self.log_marginal_h0,
                       "log_marginal_h1": self.log_marginal_h1, "log_evidence": self.log_evidence,
                       "log_evidence_error": self.log_evidence_error, "numerical": self.numerical,
                       "numerical_reason": self.numerical_reason,
                       "diagnostics": self.diagnostics.to_dict(), "warnings": list(self.warnings),
                       "notes": list(self.notes)})


@dataclass
class PPCResult:
    """Posterior predictive check (§2.1.5, Eq. 2.5): Bayesian p-values Pr(T_sim ≥ T_obs | y)."""

    p_values: dict[str, float]
    observed: dict[str, float]
    band: tuple[float, float]
    biased: bool
    excluded_from_decision: bool
    n_draws: int
    note: str = ""

    def to_dict(self) -> dict:
        return jsonable(asdict(self))
