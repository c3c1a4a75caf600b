"""Prior sensitivity of the thesis's model comparison: log10 B01 and κ under other priors.

B01 of the interval test (Eq. 2.8, §4.5) depends on the prior of θ — U(0, 1) in the thesis (§4.5) —
and on the priors of the nuisance parameters (e.g. U(0, 5) and U(0, 50) of the asymmetric Laplace,
Eq. 5.3). A verdict that flips under another reasonable prior is not a verdict. For one dataset and
family this module gives log10 B01, κ (Eq. 2.9 at Pr(H0) = 0.5) and the decision under:

* θ ~ U(0, 0.5), θ ~ Beta(1, 5) and θ ~ half-normal(0, 0.1) truncated to [0, 1]: with the prior p,
  B01 = [∫_0^ε m p / ∫_0^ε p] / [∫_ε^1 m p / ∫_ε^1 p], m(θ) = ∫ L(y | θ, η) p(η) dη the θ-marginal of
  the shared quadrature (:class:`~bayesval.hypothesis.quadrature.DatasetEvidence`): the integrals of
  m·p use the same panels and nodes as those of m (each panel's Kronrod–Gauss gap is the error
  estimate, added to the quadrature's own), with a panel edge at every jump of p;
* the nuisance priors 10× wider and 10× narrower (a uniform prior's bounds scaled about 0 where they
  straddle it, its width where its lower bound is positive; a half-normal's scale): a new quadrature.

``flips`` marks a prior under which the decision differs from the thesis's priors'.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

from bayesval.hypothesis._inputs import as_eps
from bayesval.hypothesis.decisions import DEFAULT_THRESHOLD, Decision, decide
from bayesval.hypothesis.evidence import confidence
from bayesval.hypothesis.quadrature import DatasetEvidence
from bayesval.hypothesis.quadrature.rules import logsumexp, panel_logs, relative_gap
from bayesval.likelihood.base import Family, Prior
from bayesval.serialize import jsonable

__all__ = ["NUISANCE_FACTORS", "THETA_PRIORS", "PriorSensitivity", "prior_sensitivity", "scaled_priors"]

LOG10 = math.log(10.0)


@dataclass(frozen=True)
class ThetaPrior:
    """A prior of θ on [0, 1]: a scipy distribution truncated to [0, 1], with the points where its
    density jumps (panel edges)."""

    name: str
    dist: object
    jumps: tuple[float, ...] = ()

    def logpdf(self, theta: np.ndarray) -> np.ndarray:
        return self.dist.logpdf(theta)

    def mass(self, a: float, b: float) -> float:
        return float(self.dist.cdf(b) - self.dist.cdf(a))


#: the thesis's prior of θ (§4.5), the reference row
UNIFORM = ThetaPrior("thesis's θ ~ U(0, 1)", stats.uniform(0.0, 1.0))
#: the documented alternatives to it
THETA_PRIORS = (
    ThetaPrior("θ ~ U(0, 0.5)", stats.uniform(0.0, 0.5), (0.5,)),
    ThetaPrior("θ ~ Beta(1, 5)", stats.beta(1.0, 5.0)),
    ThetaPrior("θ ~ half-normal(0, 0.1)", stats.truncnorm(0.0, 10.0, loc=0.0, scale=0.1)),
)
#: the nuisance priors scaled by these factors
NUISANCE_FACTORS = {"nuisance priors 10× wider": 10.0, "nuisance priors 10× narrower": 0.1}


@dataclass
class SensitivityRow:
    prior: str
    log10_bf01: float | None
    log10_bf01_error: float | None
    kappa: float | None
    decision: Decision | None
    flips: bool = False
    reason: str | None = None

    def to_dict(self) -> dict:
        return jsonable(dataclasses.asdict(self))


@dataclass
class PriorSensitivity:
    """log10 B01, κ and the decision of one dataset and family under each prior; the first row is
    the analysis's own priors (θ ~ U(0, 1))."""

    family: str
    eps: float
    rows: list[SensitivityRow] = field(default_factory=list)

    @property
    def flips(self) -> list[str]:
        return [r.prior for r in self.rows if r.flips]

    def to_dict(self) -> list[dict]:
        return [r.to_dict() for r in self.rows]


def _scaled(prior: Prior, factor: float) -> Prior:
    """``prior`` made ``factor`` times wider (module docstring)."""
    if prior.kind == "halfnormal":
        return dataclasses.replace(prior, scale=prior.scale * factor)
    if prior.lower <= 0.0 <= prior.upper:
        return dataclasses.replace(prior, lower=prior.lower * factor, upper=prior.upper * factor)
    return dataclasses.replace(prior, upper=prior.lower + (prior.upper - prior.lower) * factor)


def scaled_priors(family: Family, factor: float) -> Family:
    """A copy of ``family`` whose nuisance priors are ``factor`` times wider (everything else its own)."""
    base = type(family)

    def nuisance_priors(self, y):
        return {k: _scaled(p, factor) for k, p in base.nuisance_priors(self, y).items()}

    cls = type(f"{base.__name__}Priors×{factor:g}", (base,), {"nuisance_priors": nuisance_priors})
    return cls(priors=family.priors)


def _weighted(ev: DatasetEvidence, a: float, b: float, prior: ThetaPrior) -> tuple[float, float]:
    """(ln ∫_a^b m(θ) p(θ) dθ, its θ-rule error in nats) on the evidence's panels (a, b edges)."""
    panels = ev.panels
    idx = panels.within(a, b)
    logf = panels.v[idx] + prior.logpdf(panels.nodes()[idx])
    lk, lg = panel_logs(panels.edges[idx], logf)
    total = float(logsumexp(lk))
    if not math.isfinite(total):
        return total, 0.0
    share = np.exp(lk - total)
    return total, float(np.log1p(np.sum(share * relative_gap(lk, lg))))


def _row(name: str, log10: float | None, err: float, prior_h0: float, threshold: float,
         reference: Decision | None) -> SensitivityRow:
    if log10 is None or not math.isfinite(log10):
        return SensitivityRow(name, None, None, None, None, reason="no evidence under this prior: the "
                              "likelihood is zero wherever the prior has mass (B01 undefined)")
    kappa = confidence(log10, prior_h0)
    decision = decide(kappa, threshold)
    return SensitivityRow(name, log10, err, kappa, decision, reference is not None and decision != reference)


def prior_sensitivity(y, family: Family, eps: float, *, evidence: DatasetEvidence | None = None,
                      parameterisation: str = "location", prior_h0: float = 0.5,
                      threshold: float = DEFAULT_THRESHOLD, source: str = "argument") -> PriorSensitivity:
    """log10 B01, κ and the decision of H0: θ ≤ ε under the analysis's priors and each alternative
    (module docstring); ``evidence`` is the dataset's shared quadrature where the caller has one."""
    eps = as_eps(eps, source)
    ev = evidence if evidence is not None else DatasetEvidence(y, family, parameterisation, source=source)
    jumps = sorted({j for p in THETA_PRIORS for j in p.jumps if 0.0 < j < 1.0 and j != eps})
    cuts = sorted({0.0, eps, 1.0, *jumps})
    ev.integrals([(0.0, eps), (eps, 1.0), *zip(cuts[:-1], cuts[1:], strict=True)])   # edges at ε, jumps
    nuisance_error = ev.split(eps).log10_bf01_error
    out = PriorSensitivity(family.name, eps)
    reference: Decision | None = None
    for prior in (UNIFORM, *THETA_PRIORS):   # every row from the same panels, the reference first
        parts = [(a, *_weighted(ev, a, b, prior)) for a, b in zip(cuts[:-1], cuts[1:], strict=True)]
        p0, p1 = prior.mass(0.0, eps), prior.mass(eps, 1.0)
        if p0 <= 0.0 or p1 <= 0.0:
            empty = 0 if p0 <= 0 else 1
            out.rows.append(SensitivityRow(prior.name, None, None, None, None,
                                           reason=f"the prior gives H{empty} no mass at ε = {eps:g}"))
            continue
        l0 = float(logsumexp(np.array([v for a, v, _ in parts if a < eps])))
        l1 = float(logsumexp(np.array([v for a, v, _ in parts if a >= eps])))
        log10 = ((l0 - math.log(p0)) - (l1 - math.log(p1))) / LOG10
        err = sum(e for _, _, e in parts) / LOG10 + nuisance_error
        row = _row(prior.name, log10, err, prior_h0, threshold, reference)
        reference = reference or row.decision
        out.rows.append(row)
    for name, factor in NUISANCE_FACTORS.items():
        if not family.nuisance_priors(np.asarray(y, dtype=float)):
            out.rows.append(SensitivityRow(name, None, None, None, None,
                                           reason=f"{family.name} has no nuisance parameter to vary here"))
            continue
        with np.errstate(invalid="ignore"):          # a prior that excludes the data has no evidence
            s = DatasetEvidence(y, scaled_priors(family, factor), parameterisation, source=source).split(eps)
        out.rows.append(_row(name, s.log10_bf01, s.log10_bf01_error, prior_h0, threshold, reference))
    return out
