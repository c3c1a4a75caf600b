"""Hypotheses on functionals of the distribution of d that mean the same in every family (thesis §6.3).

The thesis tests the location parameter θ_l of the chosen family (§4.4), which is the mean for beta,
the mode for the asymmetric Laplace, a bound for uniform …; a verdict on it says little about how
many conditions are within the limit ε. The functionals here are properties of the distribution of
d itself, spelled as in a study file (:func:`parse_functional`):

* ``location`` — θ_l of the family (thesis §4.4), H0: θ_l ≤ ε; kept, but never the only basis;
* ``mean`` — H0: E[d] ≤ ε (thesis §6.3, "hypotheses on the expected value");
* ``median``, ``quantile:q`` — H0: Q_q(d) ≤ ε, q ∈ (0, 1);
* ``coverage``, ``coverage:c`` — F = P(d ≤ ε), H0: F ≥ c (default c = 0.95: "at least 95 % of the
  conditions within the limit", the statement an engineer signs).

Every result carries both approaches of the thesis:

* PE (§2.1.4): the posterior of the functional, its HDI against the region of H0 (the ROPE
  (−∞, ε] or [c, 1]) through :func:`bayesval.hypothesis.decisions.interval_decision`;
* MC (§2.2.3): P(H0 | y); the Bayes factor B01 = posterior odds / prior odds of H0 within one
  model — the encompassing-prior Bayes factor (Klugkist, Kato & Hoijtink 2005), which for θ_l with
  θ_l ~ U(0, 1) is exactly the thesis's B01 of the restricted models U(0, ε) vs U(ε, 1) (Eq. 2.8);
  κ = p(H0 | y) at the prior probability ``prior_h0`` (Eq. 2.9) where B01 is defined, else the
  posterior probability itself; the decision κ ≥ threshold (:func:`~bayesval.hypothesis.decisions.decide`).

Three ways to the posterior (:func:`bayesval.hypothesis.inference.functional_hypothesis` dispatches on
``family``):

* a named family (:func:`family_functional`, here): exact quadrature where the functional is the
  model's parameter θ (θ_l; E[d] where θ_l is the mean, or in the ``"mean"`` parameterisation
  θ = E[d] ~ U(0, 1)), otherwise the functional of every joint posterior draw (θ, η), with its prior
  probability of H0 from draws of the prior (B01 then rests on draws; a bound where they all fall
  on one side);
* ``"none"``: family-free, the Bayesian bootstrap and the binomial coverage test
  (:mod:`bayesval.hypothesis.bootstrap`);
* ``"auto"``: averaged over the top-K families by their exact evidence
  (:mod:`bayesval.hypothesis.averaging`).

Guards: fewer than :data:`MIN_SAMPLES` samples is a :class:`~bayesval.errors.ParameterError`, not
extreme evidence; constant data are a point mass, for which every functional is known exactly
(d ≡ 0 is valid for every ε).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from bayesval.errors import ParameterError
from bayesval.hypothesis._inputs import as_data, as_eps, as_family, check_probabilities
from bayesval.hypothesis.decisions import DEFAULT_THRESHOLD, Decision, decide, interval_decision
from bayesval.hypothesis.evidence import confidence
from bayesval.hypothesis.hdi import hdi_of_draws
from bayesval.hypothesis.quadrature import DatasetEvidence, EvidenceSet
from bayesval.likelihood.base import Family, Parameterisation, Prior
from bayesval.serialize import jsonable

__all__ = ["DEFAULT_COVERAGE", "DEFAULT_PRIOR_DRAWS", "MIN_SAMPLES", "FamilyWeight", "Functional",
           "FunctionalResult", "H0Probability", "checked_data", "distribution_quantile",
           "family_functional", "family_h0", "functional_values",
           "parse_functional",
           "point_mass"]

#: fewer samples than this are refused: a handful of points cannot support a verdict
MIN_SAMPLES = 10
#: c of ``coverage`` when not spelled out: at least 95 % of the conditions within ε
DEFAULT_COVERAGE = 0.95
#: draws of the prior behind the prior probability of H0 of a draws-based functional
DEFAULT_PRIOR_DRAWS = 4000
LN10 = math.log(10.0)

Kind = Literal["location", "mean", "median", "quantile", "coverage"]
Bound = Literal["lower", "upper"]
KINDS: tuple[str, ...] = ("location", "mean", "median", "quantile", "coverage")
SPELLINGS = "location, mean, median, quantile:q (0 < q < 1) or coverage[:c] (0 < c < 1)"


# --------------------------------------------------------------------------------------------
# The functionals
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Functional:
    """A functional of the distribution of d and the region where its H0 holds.

    ``q`` is the probability of a quantile (0.5 for the median); ``c`` the coverage level.
    """

    kind: Kind
    q: float | None = None
    c: float | None = None

    def __str__(self) -> str:
        """The study-file spelling: ``mean``, ``quantile:0.95``, ``coverage`` (c = 0.95), ``coverage:0.9``."""
        if self.kind == "quantile":
            return f"quantile:{self.q:g}"
        if self.kind == "coverage" and self.c != DEFAULT_COVERAGE:
            return f"coverage:{self.c:g}"
        return self.kind

    @property
    def symbol(self) -> str:
        if self.kind == "quantile":
            return f"Q_{self.q:g}(d)"
        return {"location": "θ_l", "mean": "E[d]", "median": "median(d)", "coverage": "P(d ≤ ε)"}[self.kind]

    def h0_region(self, eps: float) -> tuple[float, float]:
        """The closed interval of the functional's values where H0 holds (the ROPE of the PE):
        (−∞, ε] for θ_l, E[d] and quantiles, [c, ∞) for the coverage F = P(d ≤ ε) ∈ [0, 1]."""
        if self.kind == "coverage":
            return (float(self.c), math.inf)
        return (-math.inf, float(eps))

    def h0(self, values: np.ndarray, eps: float) -> np.ndarray:
        """Whether H0 holds at each value of the functional (NaN → False)."""
        lo, hi = self.h0_region(eps)
        values = np.asarray(values, dtype=float)
        return (values >= lo) & (values <= hi)

    def h0_text(self, eps: float) -> str:
        """H0 in words, e.g. ``Q_0.95(d) ≤ 0.06`` or ``P(d ≤ 0.06) ≥ 0.95``."""
        if self.kind == "coverage":
            return f"P(d ≤ {eps:g}) ≥ {self.c:g}"
        return f"{self.symbol} ≤ {eps:g}"

    @property
    def cdf_level(self) -> float | None:
        """For quantiles and the coverage H0 is one event of the cdf F at ε: Q_q(d) ≤ ε ⟺ F(ε) ≥ q
        (Q_q = inf{x : F(x) ≥ q}) and P(d ≤ ε) ≥ c ⟺ F(ε) ≥ c. The level (q or c), else None."""
        return self.c if self.kind == "coverage" else self.q

    @property
    def exact_parameterisation(self) -> Parameterisation | None:
        """The family parameterisation in which θ *is* this functional (exact quadrature), if any:
        θ_l in ``"location"``, E[d] in ``"mean"`` (θ = E[y], thesis §6.3)."""
        return {"location": "location", "mean": "mean"}.get(self.kind)


def parse_functional(spec: str | Functional, source: str = "argument") -> Functional:
    """``"location"``, ``"mean"``, ``"median"``, ``"quantile:q"`` or ``"coverage"`` /
    ``"coverage:c"`` as a :class:`Functional`; anything else is a ParameterError."""
    if isinstance(spec, Functional):
        return spec
    text = str(spec).strip().lower()
    name, sep, arg = text.partition(":")
    name = name.strip()
    if name not in KINDS:
        raise ParameterError("functional", spec, f"must be one of {SPELLINGS}", source)
    if name in ("location", "mean", "median"):
        if sep:
            raise ParameterError("functional", spec, f"'{name}' takes no argument; {SPELLINGS}", source)
        return Functional(name, q=0.5 if name == "median" else None)  # type: ignore[arg-type]
    if not sep and name == "quantile":
        raise ParameterError("functional", spec, "needs its probability, e.g. 'quantile:0.95'", source)
    value = DEFAULT_COVERAGE
    if sep:
        try:
            value = float(arg)
        except ValueError:
            raise ParameterError("functional", spec, f"'{arg.strip()}' is not a number; {SPELLINGS}",
                                 source) from None
        if not 0.0 < value < 1.0:
            raise ParameterError("functional", spec, f"the {name} level must lie in (0, 1)", source)
    return Functional("quantile", q=value) if name == "quantile" else Functional("coverage", c=value)


# --------------------------------------------------------------------------------------------
# The probability of H0 (exact or from draws) and the Bayes factor
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class H0Probability:
    """P(H0) and P(H1) as natural logs, exact or estimated from draws.

    ``bound`` says that the value is only a bound on P(H0) (all draws on one side: "lower" means
    P(H0) ≥ the value); ``se_log_odds`` is the Monte Carlo standard error of ln(P(H0)/P(H1));
    ``n_eff`` the effective sample size of the ``n_draws`` draws (importance-resampled draws carry
    fewer independent ones than their count)."""

    log_p0: float
    log_p1: float
    bound: Bound | None = None
    se_log_odds: float = 0.0
    n_draws: int | None = None
    n_eff: float | None = None

    @classmethod
    def exact(cls, log_a0: float, log_a1: float) -> H0Probability:
        """From the unnormalised log masses of H0 and H1 (e.g. the two evidence integrals)."""
        total = float(np.logaddexp(log_a0, log_a1))
        return cls(float(log_a0 - total), float(log_a1 - total))

    @classmethod
    def from_draws(cls, in_h0: np.ndarray, n_eff: float | None = None) -> H0Probability:
        """The share of draws in H0; with ``n_eff`` effective draws (default: all). Where every draw
        falls on one side the value is the bound n_eff/(n_eff + 1) (or 1/(n_eff + 1))."""
        in_h0 = np.asarray(in_h0, dtype=bool).ravel()
        n = in_h0.size
        n_eff = float(n if n_eff is None else min(max(n_eff, 1.0), n))
        k = int(in_h0.sum())
        bound: Bound | None = None
        if k == n:
            p, bound = n_eff / (n_eff + 1.0), "lower"
        elif k == 0:
            p, bound = 1.0 / (n_eff + 1.0), "upper"
        else:
            p = k / n
        se = 1.0 / math.sqrt(n_eff * p * (1.0 - p))          # delta method for ln(p/(1 − p))
        return cls(math.log(p), math.log1p(-p), bound, se, n, n_eff)

    @property
    def p0(self) -> float:
        """P(H0), clipped to [0, 1] (its log may round a hair above 0)."""
        return float(min(1.0, math.exp(self.log_p0)))

    @property
    def log_odds(self) -> float:
        return float(self.log_p0 - self.log_p1)

    def describe(self) -> str:
        """How the value was obtained, for the notes."""
        if self.n_draws is None:
            return "exact"
        side = {"lower": "all satisfy H0", "upper": "none satisfies H0", None: ""}[self.bound]
        size = f"from {self.n_draws} draws"
        if self.n_eff is not None and self.n_eff < 0.99 * self.n_draws:
            size += f" of effective sample size {self.n_eff:.0f}"
        return size + (f" ({side}: a {self.bound} bound)" if self.bound else "")


def bayes_factor(posterior: H0Probability, prior: H0Probability) -> tuple[float | None, str | None,
                                                                          float | None, Bound | None]:
    """log10 B01 = log10 posterior odds − log10 prior odds of H0 (encompassing prior; for θ_l the
    thesis's Eq. 2.8), with the reason where it is a bound or not determined, its Monte Carlo
    error and the direction of the bound."""
    sign = {"lower": 1, "upper": -1, None: 0}
    signs = {sign[posterior.bound], -sign[prior.bound]} - {0}
    if len(signs) > 1:
        return None, ("the posterior and the prior probability of H0 both rest on draws that fall on "
                      "one side; B01 is not determined"), None, None
    log10 = (posterior.log_odds - prior.log_odds) / LN10
    err = math.hypot(posterior.se_log_odds, prior.se_log_odds) / LN10
    bound: Bound | None = {1: "lower", -1: "upper"}[signs.pop()] if signs else None
    reason = None
    if bound:
        reason = (f"a {bound} bound: the posterior probability of H0 is {posterior.describe()}, "
                  f"the prior probability {prior.describe()}")
    elif log10 == -math.inf:
        reason = "B01 = 0 exactly: the likelihood is zero throughout H0"
    elif log10 == math.inf:
        reason = "B01 = ∞ exactly: the likelihood is zero throughout H1"
    return float(log10), reason, float(err), bound


# --------------------------------------------------------------------------------------------
# The result record
# --------------------------------------------------------------------------------------------
@dataclass
class FamilyWeight:
    """One family of a family-averaged result: its log evidence (natural log), posterior model
    probability and P(H0 | y) under it."""

    family: str
    log_evidence: float
    weight: float
    p_h0: float

    def to_dict(self) -> dict:
        return jsonable({"family": self.family, "log_evidence": self.log_evidence, "weight": self.weight,
                         "p_h0": self.p_h0})


@dataclass
class FunctionalResult:
    """PE and MC on one functional of one dataset (the pinned keys of results.json first)."""

    name: str                                  # the study-file spelling, e.g. "quantile:0.95"
    family: str                                # family name, "none" (family-free) or "auto"
    posterior_mean: float
    hdi: tuple[float, float]
    p_h0: float                                # P(H0 | y) under the analysis's own prior
    log10_bf01: float | None                   # None only where no proper prior defines it
    log10_bf01_reason: str | None              # why it is None, a bound, or exactly ±∞
    decision_pe: Decision                      # HDI against the region of H0
    decision_mc: Decision                      # κ against the threshold
    kappa: float                               # κ (Eq. 2.9 at prior_h0), or P(H0 | y) without B01
    eps: float
    h0: str                                    # H0 in words, e.g. "P(d ≤ 0.06) ≥ 0.95"
    method: str                                # quadrature, draws, bayesian-bootstrap, binomial, ...
    n: int
    hdi_prob: float
    prior_h0: float                            # Pr(H0) behind κ (0.5 in the thesis)
    threshold: float
    model_prior_p_h0: float | None = None      # P(H0) under the model's own prior (ε for θ_l)
    p_h0_bound: Bound | None = None            # P(H0 | y), κ and B01 are bounds in this direction
    log10_bf01_error: float | None = None      # quadrature or Monte Carlo error estimate
    parameterisation: str | None = None        # of a family-based result
    families: list[FamilyWeight] | None = None  # family = "auto"
    notes: list[str] = field(default_factory=list)
    draws: np.ndarray | None = field(default=None, repr=False)        # posterior draws (figures)
    posterior: H0Probability | None = field(default=None, repr=False)
    prior: H0Probability | None = field(default=None, repr=False)
    members: list[FunctionalResult] = field(default_factory=list, repr=False)

    def to_dict(self) -> dict:
        out = {"name": self.name, "family": self.family, "posterior_mean": self.posterior_mean,
               "hdi": list(self.hdi), "p_h0": self.p_h0, "log10_bf01": self.log10_bf01,
               "log10_bf01_reason": self.log10_bf01_reason, "decision_pe": self.decision_pe,
               "decision_mc": self.decision_mc, "kappa": self.kappa, "eps": self.eps, "h0": self.h0,
               "method": self.method, "n": self.n, "hdi_prob": self.hdi_prob, "prior_h0": self.prior_h0,
               "threshold": self.threshold, "model_prior_p_h0": self.model_prior_p_h0,
               "p_h0_bound": self.p_h0_bound, "log10_bf01_error": self.log10_bf01_error,
               "parameterisation": self.parameterisation, "notes": list(self.notes)}
        if self.families is not None:
            out["families"] = [f.to_dict() for f in self.families]
        return jsonable(out)


def summarise(functional: Functional, family: str, eps: float, n: int, *, posterior: H0Probability,
              prior: H0Probability | None, no_prior_reason: str | None, hdi: tuple[float, float],
              posterior_mean: float, draws: np.ndarray | None, method: str, hdi_prob: float,
              prior_h0: float, threshold: float, notes: list[str] | None = None,
              log10_bf01_error: float | None = None, **extra) -> FunctionalResult:
    """The record from the posterior of a functional: decisions by the shared rules, B01 by
    :func:`bayes_factor` where a prior probability of H0 exists, κ from it (else κ = P(H0 | y))."""
    notes = list(notes or [])
    if prior is None:
        log10, reason, bound = None, no_prior_reason, posterior.bound
        kappa = posterior.p0
    else:
        log10, reason, mc_err, bound = bayes_factor(posterior, prior)
        kappa = confidence(log10, prior_h0) if log10 is not None else posterior.p0
        if posterior.n_draws is not None or prior.n_draws is not None:
            log10_bf01_error = mc_err
        if log10 is None:
            bound = posterior.bound
    if posterior.n_draws is not None:
        notes.append(f"P(H0 | y) {posterior.describe()}")
    hdi = (float(hdi[0]), float(hdi[1]))
    return FunctionalResult(
        name=str(functional), family=family, posterior_mean=float(posterior_mean), hdi=hdi,
        p_h0=posterior.p0, log10_bf01=log10, log10_bf01_reason=reason,
        decision_pe=interval_decision(hdi, functional.h0_region(eps)),
        decision_mc=decide(kappa, threshold), kappa=float(kappa), eps=float(eps), h0=functional.h0_text(eps),
        method=method, n=int(n), hdi_prob=float(hdi_prob), prior_h0=float(prior_h0),
        threshold=float(threshold), model_prior_p_h0=None if prior is None else prior.p0, p_h0_bound=bound,
        log10_bf01_error=log10_bf01_error, notes=notes, draws=draws, posterior=posterior, prior=prior,
        **extra)


# --------------------------------------------------------------------------------------------
# Guards shared by every approach
# --------------------------------------------------------------------------------------------
def checked_data(y, source: str = "argument") -> np.ndarray:
    """``y`` as finite 1-D floats with at least :data:`MIN_SAMPLES` values, else ParameterError."""
    y = as_data(y, source)
    if y.size < MIN_SAMPLES:
        raise ParameterError("y", f"{y.size} values", f"a test needs at least {MIN_SAMPLES} samples: "
                             f"so few cannot support a verdict, let alone extreme evidence", source)
    return y


def is_point_mass(y: np.ndarray) -> bool:
    """Constant data: the distribution of d is a point mass (no family can be fitted to it)."""
    return bool(np.ptp(y) == 0.0)


def point_mass(y0: float, functional: Functional, eps: float, family: str, n: int, *,
               hdi_prob: float = 0.95, prior_h0: float = 0.5,
               threshold: float = DEFAULT_THRESHOLD) -> FunctionalResult:
    """The exact answer for constant data d ≡ y0: every functional is known (y0 for θ_l, E[d] and
    the quantiles; 1[y0 ≤ ε] for the coverage), so H0 holds or fails with certainty (B01 = ∞ or 0)."""
    value = float(y0 <= eps) if functional.kind == "coverage" else float(y0)
    holds = bool(functional.h0(np.array([value]), eps)[0])
    reason = (f"the data are constant (d ≡ {y0:g}): the distribution of d is a point mass, H0 "
              f"{'holds' if holds else 'fails'} with certainty (B01 = {'∞' if holds else '0'})")
    posterior = H0Probability(0.0 if holds else -math.inf, -math.inf if holds else 0.0)
    return FunctionalResult(
        name=str(functional), family=family, posterior_mean=value, hdi=(value, value),
        p_h0=float(holds), log10_bf01=None, log10_bf01_reason=reason,
        decision_pe=interval_decision((value, value), functional.h0_region(eps)),
        decision_mc=decide(float(holds), threshold), kappa=float(holds), eps=float(eps),
        h0=functional.h0_text(eps), method="point-mass", n=int(n), hdi_prob=float(hdi_prob),
        prior_h0=float(prior_h0), threshold=float(threshold), notes=[reason],
        families=[] if family == "auto" else None, draws=np.full(1, value), posterior=posterior)


# --------------------------------------------------------------------------------------------
# The quadrature of one dataset under one family (shared through an EvidenceSet)
# --------------------------------------------------------------------------------------------
def evidence_of(family: Family, y: np.ndarray, parameterisation: Parameterisation,
                evidences: EvidenceSet | None, source: str = "argument") -> DatasetEvidence:
    """The dataset's evidence object under ``family``: from ``evidences`` where the caller shares one
    (the study shares it between the thesis's tests, the functionals and the family average)."""
    if evidences is not None:
        return evidences.of(family, parameterisation)
    return DatasetEvidence(y, family, parameterisation, source=source)


def _evidence_split(ev: DatasetEvidence, eps: float) -> tuple[float, float, float]:
    """(ln ∫_0^ε m(θ) dθ, ln ∫_ε^1 m(θ) dθ, error estimate in nats): the evidence of θ ≤ ε and
    θ > ε under θ ~ U(0, 1), nuisance integrated out (§4.4)."""
    split = ev.split(eps)
    return float(split.h0.log_value), float(split.h1.log_value), float(split.h0.error + split.h1.error)


@dataclass
class _Posterior:
    hdi: tuple[float, float]
    mean: float
    theta: np.ndarray
    nuisance: dict[str, np.ndarray]
    ess: float
    quadrature_error: float | None
    warnings: list[str]


def _posterior(ev: DatasetEvidence, eps: float, hdi_prob: float, draws: int, chains: int,
               random_seed: int | None) -> _Posterior:
    """The posterior of θ (HDI, mean) and ``chains × draws`` joint draws (θ, η)."""
    from bayesval.hypothesis.parameter_estimation import parameter_estimation
    from bayesval.hypothesis.sampling import THETA

    fam, y = ev.family, ev.y
    pe = parameter_estimation(y, fam, eps, hdi_prob, parameterisation=ev.parameterisation, draws=draws,
                              chains=chains, random_seed=random_seed, evidence=ev)
    if pe.numerical == "failed":
        raise FloatingPointError(f"the quadrature of {fam.name} failed: {pe.numerical_reason}")
    post = pe.idata.posterior
    theta = post[THETA].values.ravel()
    nuisance = {k: post[k].values.ravel() for k in fam.nuisance_priors(y) if k in post}
    ess = pe.diagnostics.ess_bulk_min
    return _Posterior(tuple(pe.hdi), float(pe.posterior_mean), theta, nuisance,
                      float(theta.size if ess is None or not np.isfinite(ess) else ess),
                      pe.diagnostics.quadrature_error, list(pe.warnings))


def _same_model(family: Family, y: np.ndarray, a: Parameterisation, b: Parameterisation) -> bool:
    """Whether two parameterisations are one model (θ_l *is* E[y] for norm, beta, the positive
    families, …): the same native parameters at a few draws of the prior. Then the evidence and the
    posterior computed for one serve the other."""
    if a == b:
        return True
    rng = np.random.default_rng(0)
    theta = rng.uniform(0.0, 1.0, 16)
    eta = {k: _prior_draws(p, 16, rng) for k, p in family.nuisance_priors(y).items()}
    constants = family.constants(y)
    try:
        na, nb = (family.native(theta, eta, constants, p) for p in (a, b))
    except ParameterError:
        return False
    return all(np.allclose(na[k], nb[k], rtol=1e-12, atol=0.0, equal_nan=True) for k in na)


def _prior_draws(prior: Prior, size: int, rng: np.random.Generator) -> np.ndarray:
    """Draws of a nuisance prior (uniform(lower, upper) or halfnormal(scale))."""
    if prior.kind == "uniform":
        return rng.uniform(prior.lower, prior.upper, size)
    return np.abs(rng.normal(0.0, prior.scale, size))


# --------------------------------------------------------------------------------------------
# Functionals of a family's parameters
# --------------------------------------------------------------------------------------------
def distribution_quantile(dist, q: float, native: dict[str, np.ndarray],
                          start: tuple[float, float], cdf=None) -> np.ndarray:
    """The q-quantile of the scipy distribution ``dist`` (its cdf, or ``cdf`` where a family has a
    faster or more accurate one) at each parameter set of ``native``, by
    inverting its cdf elementwise: the bracket ``start`` (clipped to the support) is widened until
    it holds the root, then Chandrupatla's method (``scipy.optimize.elementwise``). scipy's own
    ``ppf`` inverts element by element for several families (von Mises, exponnorm: minutes for 4000
    parameter sets). NaN where the parameters are invalid or the inversion fails."""
    from scipy.optimize import elementwise

    cdf = dist.cdf if cdf is None else cdf
    keys = list(native)
    arrays = np.broadcast_arrays(*(np.asarray(native[k], dtype=float) for k in keys))
    shape = arrays[0].shape
    out = np.full(shape, np.nan)
    with np.errstate(all="ignore"):
        ok = np.all([np.isfinite(a) for a in arrays], axis=0)
        if not ok.any():
            return out
        args = [a[ok] for a in arrays]
        kw = dict(zip(keys, args, strict=True))
        lo_s, hi_s = (np.broadcast_to(np.asarray(v, dtype=float), args[0].shape) for v in dist.support(**kw))
        width = max(float(start[1] - start[0]), 1e-12)
        xl = np.where(np.isfinite(lo_s), lo_s, np.minimum(start[0], hi_s - width))
        xr = np.where(np.isfinite(hi_s), hi_s, np.maximum(start[1], lo_s + width))

        def f(x, *p):
            return cdf(x, **dict(zip(keys, p, strict=True))) - q

        bracket = elementwise.bracket_root(f, xl, xr, xmin=lo_s, xmax=hi_s, args=tuple(args))
        root = elementwise.find_root(f, bracket.bracket, args=tuple(args))
        good = bracket.success & root.success
        out[ok] = np.where(good, root.x, np.nan)
    return out


def _cdf(family: Family, x: float, native: dict[str, np.ndarray]) -> np.ndarray:
    """The family's cdf at ``x`` for native parameter sets (NaN where invalid)."""
    with np.errstate(all="ignore"):
        return np.asarray(family.cdf(x, **native), dtype=float)


def functional_values(functional: Functional, family: Family, theta: np.ndarray,
                      nuisance: dict[str, np.ndarray], constants: dict[str, float], eps: float,
                      parameterisation: Parameterisation = "location",
                      start: tuple[float, float] = (0.0, 1.0)) -> np.ndarray:
    """The functional at each parameter set (θ, η) of ``family`` (NaN where invalid): θ itself for
    θ_l, E[y] (the family's ``mean``), the quantile (:func:`distribution_quantile`, ``start`` a
    bracket to begin from, e.g. empirical quantiles of the data) or the cdf at ε."""
    theta = np.asarray(theta, dtype=float)
    if functional.kind == "location":
        if parameterisation != "location":
            raise ParameterError("parameterisation", parameterisation, "θ_l is defined in 'location'")
        return theta
    if functional.kind == "mean":
        with np.errstate(all="ignore"):
            return np.asarray(family.mean(theta, nuisance, constants, parameterisation), dtype=float)
    native = family.native(theta, nuisance, constants, parameterisation)
    if functional.kind == "coverage":
        return _cdf(family, eps, native)
    return distribution_quantile(family.scipy_dist, float(functional.q), native, start, cdf=family.cdf)


def family_h0(functional: Functional, family: Family, theta: np.ndarray, nuisance: dict[str, np.ndarray],
              constants: dict[str, float], eps: float, values: np.ndarray | None = None,
              parameterisation: Parameterisation = "location") -> np.ndarray:
    """Whether H0 holds at each parameter set (NaN where it is undefined): for quantiles and the
    coverage from the cdf at ε (:attr:`Functional.cdf_level`, no inversion), else from ``values``."""
    if functional.cdf_level is None or (functional.kind == "coverage" and values is not None):
        values = functional_values(functional, family, theta, nuisance, constants, eps,
                                   parameterisation) if values is None else values
        return np.where(np.isfinite(values), functional.h0(values, eps), np.nan)
    F = _cdf(family, eps, family.native(theta, nuisance, constants, parameterisation))
    return np.where(np.isfinite(F), F >= functional.cdf_level, np.nan)


def _start_bracket(y: np.ndarray, functional: Functional) -> tuple[float, float]:
    """A bracket around the empirical quantile to begin the inversion from (the posterior's
    quantiles lie near it; starting far out in a tail costs scipy's slow tail cdf)."""
    q = functional.q if functional.q is not None else 0.5
    lo, hi = np.quantile(y, [max(q - 0.1, 0.0), min(q + 0.1, 1.0)])
    if not hi > lo:
        lo, hi = lo - np.std(y), hi + np.std(y)
    return float(lo), float(hi)


# --------------------------------------------------------------------------------------------
# Inference under one family
# --------------------------------------------------------------------------------------------
def family_functional(y, family: Family | str, functional: str | Functional, eps: float, *,
                      parameterisation: Parameterisation = "location", hdi_prob: float = 0.95,
                      prior_h0: float = 0.5, threshold: float = DEFAULT_THRESHOLD, draws: int = 1000,
                      chains: int = 4, prior_draws: int = DEFAULT_PRIOR_DRAWS, random_seed: int | None = None,
                      source: str = "argument", evidences: EvidenceSet | None = None) -> FunctionalResult:
    """PE and MC on ``functional`` under one likelihood family (its quadrature from ``evidences`` where
    the caller shares one for the dataset).

    The model is the family's statistical model of §4.4 with θ ~ U(0, 1) in ``parameterisation``
    ("location": the thesis model, θ = θ_l; "mean": θ = E[d], thesis §6.3), one model for every
    functional, so that a family's evidence and weight do not depend on the question asked.

    * The functional is the model's θ (θ_l in "location"; E[d] in "mean", or in "location" where θ_l
      *is* the mean — norm, beta, the positive families, …): exact — P(H0 | y) and B01 from the two
      evidence integrals, the HDI from the tabulated posterior (method ``"quadrature"``).
    * Otherwise: the functional of each of the ``chains × draws`` joint posterior draws (θ, η);
      P(H0 | y) is their share in H0 (over the effective sample size of the draws), the prior
      probability of H0 the share of ``prior_draws`` draws of (θ, η) from the prior — restricted,
      as the posterior is, to parameters that define a distribution (method ``"draws"``).
    """
    f = parse_functional(functional, source)
    fam = as_family(family)
    y = checked_data(y, source)
    eps = as_eps(eps, source)
    hdi_prob, prior_h0, threshold = check_probabilities(source, hdi_prob=hdi_prob, prior_h0=prior_h0,
                                                        threshold=threshold)
    if parameterisation not in ("location", "mean"):
        raise ParameterError("parameterisation", parameterisation, "must be 'location' or 'mean'", source)
    if is_point_mass(y):
        return point_mass(float(y[0]), f, eps, fam.name, y.size, hdi_prob=hdi_prob, prior_h0=prior_h0,
                          threshold=threshold)
    common = dict(hdi_prob=hdi_prob, prior_h0=prior_h0, threshold=threshold,
                  parameterisation=parameterisation)
    try:
        exact = f.exact_parameterisation is not None and _same_model(fam, y, f.exact_parameterisation,
                                                                     parameterisation)
        if f.kind == "location" and not exact:
            raise ParameterError("functional", "location", f"θ_l of {fam.name} is not a parameter of its "
                                 f"'{parameterisation}' model", source)
        ev = evidence_of(fam, y, parameterisation, evidences, source)
        if exact:
            return _exact(f, ev, eps, draws, chains, random_seed, source, common)
        return _from_draws(f, ev, eps, draws, chains, prior_draws, random_seed, source, common)
    except ParameterError as exc:
        if exc.field == "parameterisation":       # e.g. the Cauchy has no mean
            raise ParameterError("functional", str(f), f"undefined for {fam.name} in the "
                                 f"'{parameterisation}' model: {exc.reason}", source) from None
        raise


def _exact(f: Functional, ev: DatasetEvidence, eps: float, draws: int, chains: int, random_seed: int | None,
           source: str, common: dict) -> FunctionalResult:
    """The functional is θ: P(H0 | y) = ∫_0^ε m / ∫_0^1 m, prior probability ε, B01 their odds ratio."""
    fam, y, parameterisation = ev.family, ev.y, ev.parameterisation
    log_a0, log_a1, qerr = _evidence_split(ev, eps)
    if log_a0 == log_a1 == -math.inf:
        raise ParameterError("y", f"{y.size} values", f"the likelihood of {fam.name} is zero for every θ "
                             f"in [0, 1]", source)
    failure = ev.likelihood_failure()
    if failure:
        raise FloatingPointError(f"the quadrature of {fam.name} failed: {failure}")
    post = _posterior(ev, eps, common["hdi_prob"], draws, chains, random_seed)
    notes = [f"exact quadrature: {f.symbol} is θ ~ U(0, 1) of the '{parameterisation}' model"]
    return summarise(f, fam.name, eps, y.size, posterior=H0Probability.exact(log_a0, log_a1),
                     prior=H0Probability(math.log(eps), math.log1p(-eps)), no_prior_reason=None,
                     hdi=post.hdi, posterior_mean=post.mean, draws=post.theta, method="quadrature",
                     notes=notes + post.warnings, log10_bf01_error=qerr / LN10, **common)


def _from_draws(f: Functional, ev: DatasetEvidence, eps: float, draws: int, chains: int, prior_draws: int,
                random_seed: int | None, source: str, common: dict) -> FunctionalResult:
    """The functional of the joint posterior draws; its prior probability of H0 from prior draws."""
    fam, y, parameterisation = ev.family, ev.y, ev.parameterisation
    post = _posterior(ev, eps, common["hdi_prob"], draws, chains, random_seed)
    constants = fam.constants(y)
    values = functional_values(f, fam, post.theta, post.nuisance, constants, eps, parameterisation,
                               _start_bracket(y, f))
    in_h0 = family_h0(f, fam, post.theta, post.nuisance, constants, eps, values, parameterisation)
    notes = list(post.warnings)
    keep = np.isfinite(values) & np.isfinite(in_h0)
    if not keep.all():
        notes.append(f"{int((~keep).sum())} of {keep.size} posterior draws give no value of "
                     f"{f.symbol}; left out")
    if not keep.any():
        raise ParameterError("functional", str(f), f"no posterior draw of {fam.name} gives a finite "
                             f"{f.symbol}", source)
    values, in_h0 = values[keep], in_h0[keep].astype(bool)
    posterior = H0Probability.from_draws(in_h0, post.ess * keep.mean())

    prior, no_prior, prior_notes = prior_h0_probability(f, fam, y, eps, parameterisation, prior_draws,
                                                        random_seed)
    notes += prior_notes
    return summarise(f, fam.name, eps, y.size, posterior=posterior, prior=prior, no_prior_reason=no_prior,
                     hdi=hdi_of_draws(values, common["hdi_prob"]), posterior_mean=float(np.mean(values)),
                     draws=values, method="draws", notes=notes, **common)


def prior_h0_probability(f: Functional, fam: Family, y: np.ndarray, eps: float,
                         parameterisation: Parameterisation = "location",
                         prior_draws: int = DEFAULT_PRIOR_DRAWS, random_seed: int | None = None,
                         ) -> tuple[H0Probability | None, str | None, list[str]]:
    """The prior probability of H0 under the family's model (θ ~ U(0, 1), the nuisance priors): exact
    (ε) where the functional is θ, else the share of ``prior_draws`` draws of the prior in H0 —
    restricted, as the posterior is, to parameters that define a distribution. Returns (the
    probability or None, the reason where None, notes). Needs no posterior."""
    exact = f.exact_parameterisation is not None and _same_model(fam, y, f.exact_parameterisation,
                                                                 parameterisation)
    if exact:
        return H0Probability(math.log(eps), math.log1p(-eps)), None, []
    rng = np.random.default_rng(None if random_seed is None else [random_seed, 1])
    theta0 = rng.uniform(0.0, 1.0, prior_draws)
    eta0 = {k: _prior_draws(p, prior_draws, rng) for k, p in fam.nuisance_priors(y).items()}
    prior_in_h0 = family_h0(f, fam, theta0, eta0, fam.constants(y), eps, None, parameterisation)
    valid = np.isfinite(prior_in_h0)
    if valid.sum() < 2:
        return None, f"the prior of {fam.name} gives no value of {f.symbol} in {prior_draws} draws", []
    notes = []
    if not valid.all():
        notes.append(f"{100 * (1 - valid.mean()):.2g} % of the prior draws define no distribution "
                     "(zero likelihood); P(H0) is taken over the rest, as the posterior is")
    return H0Probability.from_draws(prior_in_h0[valid].astype(bool)), None, notes
