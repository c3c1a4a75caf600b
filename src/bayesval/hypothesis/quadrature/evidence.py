"""The evidence of one dataset under one likelihood family, computed once and shared.

:class:`DatasetEvidence` holds the exact integrals of the statistical model (§4.4: θ_l ~ U(0, 1),
nuisance with the family's priors) for one dataset. Parameter estimation (§4.4), model comparison
at any ε (§4.5), the ε scan and family averaging all read the same object:

* ``integral(a, b)`` — log ∫_a^b m(θ) dθ with its error estimate;
* ``split(eps)`` — the H0 and H1 integrals at ε, log10 B01 (Eq. 2.8) and P(θ ≤ ε | y);
* ``log_evidence`` — log p(y | family) = log ∫_0^1 m(θ) dθ (θ ~ U(0, 1): prior density 1);
* ``posterior(hdi_prob)`` — the tabulated marginal posterior of θ, refined until its HDI is
  resolved, and ``joint_draws`` from p(θ, η | y).

Each integral is computed on first use and kept on the object (no module-level caches); the panels
they are computed on are shared, so a second ε costs little more than the panels next to it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bayesval.errors import ParameterError
from bayesval.hypothesis._inputs import as_data, as_eps, as_family
from bayesval.hypothesis.quadrature.draws import JointDraws, joint_draws
from bayesval.hypothesis.quadrature.nuisance import NuisanceIntegral
from bayesval.hypothesis.quadrature.panels import LogIntegral, ThetaPanels, mode_and_scale, seed_breakpoints
from bayesval.hypothesis.quadrature.posterior import TabulatedPosterior
from bayesval.hypothesis.quadrature.transforms import StatisticalModel
from bayesval.likelihood.base import Family, Parameterisation

LN10 = math.log(10.0)
#: at most this many nuisance parameters are integrated by quadrature
MAX_QUADRATURE_NUISANCE = 3
#: relative accuracy of every integral (θ rule and nuisance rule each)
RTOL = 1e-3
#: a float64 density is at most ~1.8e308 and its scale at least ~5e-324: no log-density of one
#: observation exceeds log(1/5e-324) ≈ 744.4 nats; more is a numerical failure of the density
MAX_LOG_DENSITY = 745.0
#: the HDI bounds are refined until their error estimate is below this share of the HDI's width
HDI_RTOL = 1e-3
MAX_HDI_ROUNDS = 6


#: distances (in θ) from an end of the family's θ support inside (0, 1) at which panels start: m(θ)
#: may peak against that end, at any scale (the beta's second peak lies 1e-5 inside it)
SUPPORT_STEPS = 10.0 ** -np.arange(1, 13)


def support_breakpoints(lower: float, upper: float) -> np.ndarray:
    """Panel edges at the ends of the θ support (:meth:`Family.theta_support`) and, for an end
    inside (0, 1), approaching it geometrically (:data:`SUPPORT_STEPS`), so that a peak against it
    is seen by some node; none for the whole of [0, 1]."""
    out = []
    if lower > 0.0:
        out += [lower, *(lower + SUPPORT_STEPS[SUPPORT_STEPS < upper - lower])]
    if upper < 1.0:
        out += [upper, *(upper - SUPPORT_STEPS[SUPPORT_STEPS < upper - lower])]
    return np.asarray(out, dtype=float)


def family_kinks(family: Family, y: np.ndarray, constants: dict, parameterisation: Parameterisation):
    """θ values where log m(θ) has a kink (:meth:`Family.kinks`, e.g. the data points of the Laplace
    families), or None where m(θ) is smooth."""
    kinks = np.asarray(family.kinks(y, constants, parameterisation), dtype=float)
    return kinks if kinks.size else None


@dataclass(frozen=True)
class Split:
    """The two hypotheses of §4.5 at one ε: H0: θ ∈ [0, ε], H1: θ ∈ (ε, 1]."""

    eps: float
    h0: LogIntegral               # log ∫_0^ε m(θ) dθ
    h1: LogIntegral               # log ∫_ε^1 m(θ) dθ

    @property
    def log_marginal_h0(self) -> float:
        """ln p(y | H0) with θ ~ U(0, ε)."""
        return self.h0.log_value - math.log(self.eps)

    @property
    def log_marginal_h1(self) -> float:
        """ln p(y | H1) with θ ~ U(ε, 1)."""
        return self.h1.log_value - math.log1p(-self.eps)

    @property
    def log10_bf01(self) -> float:
        """log10 B01 = log10 p(y | H0) − log10 p(y | H1) (Eq. 2.8)."""
        return (self.log_marginal_h0 - self.log_marginal_h1) / LN10

    @property
    def log10_bf01_error(self) -> float:
        """Error estimate of :attr:`log10_bf01` (the two integrals' errors added)."""
        return (self.h0.error + self.h1.error) / LN10

    @property
    def log_p_h0(self) -> float:
        """ln P(θ ≤ ε | y) under θ ~ U(0, 1)."""
        return float(self.h0.log_value - np.logaddexp(self.h0.log_value, self.h1.log_value))

    @property
    def p_h0_error(self) -> float:
        """Error estimate of P(θ ≤ ε | y): p(1 − p) times the two integrals' relative errors."""
        p = math.exp(self.log_p_h0)
        return float(p * (1.0 - p) * (self.h0.error + self.h1.error))


class DatasetEvidence:
    """Exact integrals of one dataset's statistical model (§4.4), computed once and shared by
    parameter estimation, model comparison at any ε, the ε scan and family averaging.

    ``DatasetEvidence(y, family, parameterisation="location")``; ``family`` is a
    :class:`~bayesval.likelihood.base.Family` or its scipy.stats name. Nothing is computed until
    an integral is asked for.
    """

    def __init__(self, y, family: Family | str, parameterisation: Parameterisation = "location", *,
                 rtol: float = RTOL, source: str = "argument") -> None:
        self.family = as_family(family)
        self.y = as_data(y, source)
        if parameterisation not in ("location", "mean"):
            raise ParameterError("parameterisation", parameterisation, "must be 'location' or 'mean'", source)
        self.parameterisation: Parameterisation = parameterisation
        self.rtol = float(rtol)
        self.model = StatisticalModel(self.family, self.y, parameterisation)
        if self.model.n_nuisance > MAX_QUADRATURE_NUISANCE:
            raise ParameterError("family", self.family.name,
                                 f"quadrature handles at most {MAX_QUADRATURE_NUISANCE} nuisance parameters; "
                                 f"{self.family.name} has {self.model.names}", source)
        self._panels: ThetaPanels | None = None
        self._integrals: dict[tuple[float, float], LogIntegral] = {}
        self._posteriors: dict[float, TabulatedPosterior] = {}
        self.mode: float | None = None
        self.scale: float | None = None

    def __repr__(self) -> str:
        return (f"DatasetEvidence({self.family.name}, n={self.y.size}, {self.parameterisation}, "
                f"{len(self._integrals)} integrals)")

    # -- identity ------------------------------------------------------------------------------------
    def describes(self, y, family: Family | str, parameterisation: Parameterisation = "location") -> bool:
        """Whether this object is the evidence of dataset ``y`` under ``family``."""
        name = family.name if isinstance(family, Family) else str(family)
        priors = getattr(family, "priors", "default") if isinstance(family, Family) else "default"
        y = np.asarray(y, dtype=float)
        return (name == self.family.name and priors == getattr(self.family, "priors", "default")
                and parameterisation == self.parameterisation
                and y.shape == self.y.shape and bool(np.array_equal(y, self.y)))

    def check(self, y, family: Family | str, parameterisation: Parameterisation, source: str) -> None:
        """ParameterError unless :meth:`describes` (the shared object belongs to other data)."""
        if not self.describes(y, family, parameterisation):
            name = family.name if isinstance(family, Family) else str(family)
            raise ParameterError("evidence", repr(self), f"is not the evidence of these data under {name} "
                                 f"({parameterisation} parameterisation)", source)

    # -- integrals -----------------------------------------------------------------------------------
    @property
    def nuisance(self) -> NuisanceIntegral:
        return self.panels.nuisance

    @property
    def panels(self) -> ThetaPanels:
        """The shared θ panels (built on first use: mode and scale of θ, seeded panel edges)."""
        if self._panels is None:
            nuisance = NuisanceIntegral(self.model)
            self.mode, self.scale = mode_and_scale(nuisance)
            kinks = family_kinks(self.family, self.y, self.model.constants, self.parameterisation)
            support = self.family.theta_support(self.y, self.model.constants, self.parameterisation)
            edges = np.concatenate([seed_breakpoints(self.mode, self.scale), support_breakpoints(*support)])
            self._panels = ThetaPanels(nuisance, edges, kinks)
        return self._panels

    def integral(self, a: float, b: float) -> LogIntegral:
        """log ∫_a^b m(θ) dθ (0 ≤ a < b ≤ 1) with its error estimate, computed once."""
        return self.integrals([(a, b)])[0]

    def integrals(self, intervals) -> list[LogIntegral]:
        """:meth:`integral` over several intervals; those not computed yet are computed together."""
        keys = [(float(a), float(b)) for a, b in intervals]
        for key in keys:
            if not (0.0 <= key[0] < key[1] <= 1.0):
                raise ParameterError("interval", key, "must satisfy 0 ≤ a < b ≤ 1")
        todo = list(dict.fromkeys(k for k in keys if k not in self._integrals))
        if todo:
            for key, value in zip(todo, self.panels.integrate_many(todo, rtol=self.rtol), strict=True):
                self._integrals[key] = value
        return [self._integrals[k] for k in keys]

    def total(self) -> LogIntegral:
        """log p(y | family) = log ∫_0^1 m(θ) dθ, θ ~ U(0, 1), with its error estimate."""
        return self.integral(0.0, 1.0)

    @property
    def log_evidence(self) -> float:
        """ln p(y | family) under θ ~ U(0, 1) and the family's nuisance priors (nats)."""
        return self.total().log_value

    @property
    def log_evidence_error(self) -> float:
        """Error estimate of :attr:`log_evidence` (nats)."""
        return self.total().error

    def split(self, eps: float) -> Split:
        """The H0/H1 integrals at ε (Eq. 4.3), computed together with the total evidence."""
        return self.scan([eps])[0]

    def scan(self, eps_values) -> list[Split]:
        """:meth:`split` at every ε of ``eps_values``, ascending, duplicates dropped; all the integrals
        (and the total evidence) are computed in one pass."""
        eps = sorted({as_eps(e) for e in eps_values})
        intervals = [(0.0, 1.0)] + [iv for e in eps for iv in ((0.0, e), (e, 1.0))]
        self.integrals(intervals)
        return [Split(e, *self.integrals([(0.0, e), (e, 1.0)])) for e in eps]

    # -- the posterior of θ ------------------------------------------------------------------------
    def posterior(self, hdi_prob: float = 0.95) -> TabulatedPosterior:
        """The tabulated marginal posterior of θ, its panels refined at the bounds of the HDI of
        ``hdi_prob`` (and of its highest-density region) until their error estimate is below
        ``HDI_RTOL`` of the HDI's width."""
        key = float(hdi_prob)
        if key in self._posteriors:
            return self._posteriors[key]
        total = self.total()
        if not math.isfinite(total.log_value):
            raise FloatingPointError(f"the likelihood of {self.family.name} is zero on all of [0, 1]")
        panels = self.panels
        post = TabulatedPosterior.from_panels(panels, key)
        for _ in range(MAX_HDI_ROUNDS):
            lo, hi = post.hdi(key)
            parts = post.hdi_error_parts(key)
            target = HDI_RTOL * max(hi - lo, 1e-300)
            # new likelihood nodes help the interpolation and the nuisance parts; the grid part is
            # already at N_FOCUS points, the mass part follows the θ rule's own error
            resolvable = parts["interpolation"] + parts["nuisance"]
            points = [b for b, e in zip((lo, hi), resolvable, strict=True) if not e <= target]
            if not points:
                break
            region = post.region(key)
            if len(region) > 1:
                points += [b for iv in region for b in iv]
            i = post.panels_at(points)
            idx = np.flatnonzero(np.isin(panels.edges[:, 0], post.edges[i, 0]))
            panels.bisect(idx)
            panels.integrate(0.0, 1.0, rtol=self.rtol)
            post = TabulatedPosterior.from_panels(panels, key)
        self._posteriors[key] = post
        return post

    def joint_draws(self, n: int, rng: np.random.Generator, hdi_prob: float = 0.95,
                    **kw) -> JointDraws:
        """``n`` draws of (θ, η) from p(θ, η | y) (sampling-importance-resampling, :mod:`.draws`)."""
        return joint_draws(self.nuisance, self.posterior(hdi_prob), n, rng, **kw)

    def likelihood_failure(self) -> str:
        """Why the log-likelihood values integrated so far cannot be a density's, or '': above
        MAX_LOG_DENSITY nats per observation (plus the nuisance priors' share), or +∞ — the false
        maxima of a log-density that cancels catastrophically, for instance."""
        if self._panels is None:
            return ""
        v = self._panels.v[np.isfinite(self._panels.v) | (self._panels.v > 0)]
        if v.size == 0:
            return ""
        peak = float(np.max(v))
        limit = MAX_LOG_DENSITY * self.y.size + 50.0 * self.model.n_nuisance
        if not peak <= limit:
            return (f"the log-likelihood of {self.family.name} reaches {peak:.3g} nats on these "
                    f"{self.y.size} values, more than any float64 density can reach "
                    f"({MAX_LOG_DENSITY:g} nats per value): a numerical failure of its log-density, "
                    "not evidence")
        return ""

    @property
    def n_evaluations(self) -> int:
        """Likelihood evaluations so far (each one a sum over the data)."""
        return self.model.n_evals


class EvidenceSet:
    """The :class:`DatasetEvidence` of one dataset under several families (and prior schemes and
    parameterisations), each built the first time it is asked for, so that the likelihood selection,
    the thesis's tests, the ε scan, the functionals and the family average of one metric share them.
    An explicit object, made by its caller for one dataset and dropped with it."""

    def __init__(self, y, source: str = "argument") -> None:
        self.y = as_data(y, source)
        self.source = source
        self._members: dict[tuple[str, str, str], DatasetEvidence] = {}

    def of(self, family: Family | str, parameterisation: Parameterisation = "location") -> DatasetEvidence:
        """The evidence of the dataset under ``family`` (built on first use)."""
        fam = as_family(family)
        key = (fam.name, getattr(fam, "priors", "default"), parameterisation)
        if key not in self._members:
            self._members[key] = DatasetEvidence(self.y, fam, parameterisation, source=self.source)
        return self._members[key]

    def __len__(self) -> int:
        return len(self._members)
