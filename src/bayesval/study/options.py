"""The statistical options of a study, validated when they are built (defaults: the thesis's choices).

Every field is checked at construction: a bad value raises :class:`~bayesval.errors.ParameterError`
naming the field, the value and the source (``"argument"`` for the Python API, the option or file
for the CLI), so nothing fails later, per metric, deep inside an analysis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

from bayesval.campaign.config import MEASURED_REFERENCE
from bayesval.errors import ParameterError

RANK_METRICS = ("sse", "aic", "bic", "ks")          # §4.3, Eq. 4.2 and beside it
SELECT_RULES = ("ppc", "rank")
RULES = ("functional", "thesis")
PRIOR_SCHEMES = ("default", "thesis")
MC_METHODS = (None, "default", "model-index")
PPC_STATISTICS = ("mean", "sd", "median", "q95")     # bayesval.hypothesis.ppc.STATISTICS
#: the functional a study on measured runs decides on when ``[analysis] functional`` is not given
TWO_SAMPLE_FUNCTIONAL = "mean"


@dataclass(frozen=True)
class AnalysisOptions:
    """Statistical options of the study.

    rank_by: likelihood ranking criterion (§4.3; SSE as the thesis).
    families: the scipy.stats names of the families to rank (None: all 24 of Appendix A.1).
    select: ``"rank"`` the best family by ``rank_by`` (the thesis); ``"ppc"`` the best-ranked of the
        first ``max_candidates`` whose posterior predictive check passes for ``bias_statistics``.
    hdi_prob: mass of the HDI (§2.1.4; 0.95).  prior_h0: Pr(H0) (Eq. 4.5; 0.5).
    mc_method: model-comparison method (None: the finite log10 B01 by exact integration).
    exclude_biased: metrics whose statistical model the PPC flags as biased leave the decision (§5.3.2.2).
    bias_statistics: the PPC statistics whose p-value decides "biased" (the thesis: the mean).
    eps_scan: compute log10 B01 and the decisions over a grid of ε.
    min_samples: fewer usable samples than this and the metric is not tested.
    n_predictive: posterior predictive datasets kept for the PPC figure.
    draws, tune, chains: NUTS settings where a sampler runs (None: the hypothesis module's defaults).
    functional: the functional of d a metric's decision is made on unless its study-file entry names
        another (``coverage``: H0 P(d ≤ ε) ≥ ``coverage``; ``mean``, ``median``, ``quantile:q``,
        ``location``; :func:`bayesval.hypothesis.functionals.parse_functional`).
    coverage: c of ``coverage`` when the functional does not spell it (0.95).
    family: the inference the functional's decision rests on — ``"none"`` family-free (Bayesian
        bootstrap, binomial coverage test), ``"auto"`` averaged over the ``top_families`` best-ranked
        families by their exact evidence, or ``"selected"``: the family chosen by ``select``.
    beside: also compute the other of ``"none"``/``"auto"`` for the same functional, shown beside.
    top_families: K of the family average.
    rule: ``"functional"`` decides on the functional; ``"thesis"`` on the chosen family's location
        parameter θ_l as the thesis did (its results are in every table either way).
    priors: nuisance priors of the family-based tests: ``"default"`` or ``"thesis"`` (Eq. 5.2, 5.3).
    threshold: κ needed for "valid" by model comparison (§4.5; 0.9).
    prior_sensitivity: also give the thesis's log10 B01, κ and decision under the documented other
        priors (:mod:`bayesval.hypothesis.prior_sensitivity`; two more quadratures per metric).
    source: where the values came from, named in errors.
    """

    rank_by: str = "sse"
    families: tuple[str, ...] | None = None
    select: str = "ppc"
    max_candidates: int = 5
    hdi_prob: float = 0.95
    prior_h0: float = 0.5
    mc_method: str | None = None
    exclude_biased: bool = True
    bias_statistics: tuple[str, ...] = ("mean",)
    eps_scan: bool = True
    min_samples: int = 10
    n_predictive: int = 100
    draws: int | None = None
    tune: int | None = None
    chains: int | None = None
    functional: str = "coverage"
    coverage: float = 0.95
    family: str = "none"
    beside: bool = True
    top_families: int = 5
    rule: str = "functional"
    priors: str = "default"
    threshold: float = 0.9
    prior_sensitivity: bool = False
    source: str = "argument"

    def __post_init__(self) -> None:
        src = self.source

        def fail(name: str, reason: str) -> None:
            raise ParameterError(name, getattr(self, name), reason, src)

        if self.rank_by not in RANK_METRICS:
            fail("rank_by", f"must be one of {', '.join(RANK_METRICS)}")
        if self.families is not None:
            from bayesval.likelihood.families import FAMILIES

            names = tuple(self.families) if not isinstance(self.families, str) else (self.families,)
            unknown = [f for f in names if f not in FAMILIES]
            if not names or unknown:
                fail("families", f"unknown families {unknown}; known: {', '.join(sorted(FAMILIES))}")
            object.__setattr__(self, "families", names)
        if self.select not in SELECT_RULES:
            fail("select", "must be 'ppc' or 'rank'")
        lows = (("max_candidates", 1), ("min_samples", 2), ("n_predictive", 0), ("top_families", 1))
        for name, low in lows:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < low:
                fail(name, f"must be an integer >= {low}")
        for name in ("draws", "tune", "chains"):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < 1):
                fail(name, "must be None or an integer >= 1")
        for name in ("hdi_prob", "prior_h0", "coverage", "threshold"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not (0.0 < v < 1.0) \
                    or not math.isfinite(v):
                fail(name, "must be a number in the open interval (0, 1)")
        if self.mc_method not in MC_METHODS:
            fail("mc_method", "must be None, 'default' or 'model-index'")
        for name in ("exclude_biased", "eps_scan", "beside", "prior_sensitivity"):
            if not isinstance(getattr(self, name), bool):
                fail(name, "must be true or false")
        stats = tuple(self.bias_statistics) if not isinstance(self.bias_statistics, str) \
            else (self.bias_statistics,)
        if not stats or any(s not in PPC_STATISTICS for s in stats):
            fail("bias_statistics", f"must be a non-empty subset of {', '.join(PPC_STATISTICS)}")
        object.__setattr__(self, "bias_statistics", stats)
        if self.rule not in RULES:
            fail("rule", "must be 'functional' (decide on the functional) or 'thesis' (on θ_l, as the "
                 "thesis did)")
        if self.priors not in PRIOR_SCHEMES:
            fail("priors", "must be 'default' or 'thesis' (Eq. 5.2, 5.3)")
        from bayesval.likelihood.families import FAMILIES

        if self.family not in ("none", "auto", "selected") and self.family not in FAMILIES:
            fail("family", "must be 'none' (family-free), 'auto' (family-averaged), 'selected' or a family "
                 f"name ({', '.join(sorted(FAMILIES))})")
        self.functional_for(None)

    @classmethod
    def thesis(cls, **changes) -> AnalysisOptions:
        """The thesis's method exactly: the best family by SSE, the thesis's priors (Eq. 5.2, 5.3), and the
        test on its location parameter θ_l deciding (§4.4, §4.5)."""
        return cls(**{"rule": "thesis", "priors": "thesis", "select": "rank", **changes})

    @classmethod
    def from_study(cls, study, **changes) -> AnalysisOptions:
        """The options of a study file's ``[analysis]`` section with ``changes`` (e.g. command-line
        options) on top; a bad value in the file is an error naming its key and line."""
        spec = study.spec.analysis
        file_values = {k: getattr(spec, k) for k in type(spec).model_fields}
        try:
            from_file = cls(**file_values, source=study.source)
        except ParameterError as exc:
            raise study.error(("analysis", exc.field), exc.value, exc.reason) from None
        _each_metric_functional(study, from_file.functional_for)
        if study.spec.reference.model != MEASURED_REFERENCE:
            return cls(**{**file_values, **changes})
        # measured runs: the two-sample test decides, on the mean unless the file names a functional
        if "functional" not in spec.model_fields_set:
            file_values["functional"] = TWO_SAMPLE_FUNCTIONAL
        options = cls(**{**file_values, **changes})
        try:
            options.check_two_sample()
        except ParameterError as exc:
            if exc.field in changes:
                raise
            raise study.error(("analysis", exc.field), exc.value, exc.reason) from None
        _each_metric_functional(study, options.check_two_sample)
        return options

    def check_two_sample(self, spec: str | None = None) -> None:
        """Raise :class:`ParameterError` where these options cannot decide on measured runs: the rule
        (``thesis`` tests θ_l of the paired d), the family (``selected`` is chosen on d) or the
        functional (a metric's own ``spec``, else the study's): the two-sample test compares a
        functional of each group (:data:`~bayesval.hypothesis.two_sample.GROUP_FUNCTIONALS`)."""
        from bayesval.hypothesis.functionals import parse_functional
        from bayesval.hypothesis.two_sample import GROUP_FUNCTIONALS

        why = "with measured runs (reference model = 'measured') the two-sample test decides"
        if self.rule != "functional":
            raise ParameterError("rule", self.rule, f"{why}: rule must be 'functional' (the thesis's test "
                                 "is on θ_l of the paired differences d)", self.source)
        if self.family == "selected":
            raise ParameterError("family", self.family, f"{why}: family must be 'none', 'auto' or a family "
                                 "name ('selected' is chosen on the paired differences d)", self.source)
        f = parse_functional(self.functional if spec is None else spec, self.source)
        if f.kind not in GROUP_FUNCTIONALS:
            raise ParameterError("functional", str(f), f"{why} on the mean, the median or a quantile:q of "
                                 f"each group; {f.kind} is a functional of the paired differences d",
                                 self.source)

    def functional_for(self, spec: str | None, source: str | None = None):
        """The parsed functional of a metric: its own ``spec`` (a study-file entry) or the study's,
        with ``coverage`` as c where the spelling gives none."""
        from bayesval.hypothesis.functionals import Functional, parse_functional

        f = parse_functional(self.functional if spec is None else spec, source or self.source)
        if f.kind == "coverage" and ":" not in (self.functional if spec is None else spec):
            f = Functional("coverage", c=float(self.coverage))
        if f.kind == "location" and self.family in ("none", "auto"):
            raise ParameterError("functional", str(f), f"θ_l is a parameter of a family; with family = "
                                 f"{self.family!r} decide on mean, median, quantile:q or coverage "
                                 "(or set rule = 'thesis')", source or self.source)
        return f

    def sampler_kwargs(self) -> dict[str, int]:
        """The NUTS settings that were set, as keyword arguments of the hypothesis functions."""
        return {k: v for k in ("draws", "tune", "chains") if (v := getattr(self, k)) is not None}

    def to_dict(self) -> dict[str, Any]:
        """The options as results.json ``run.options`` (the source is not part of them)."""
        out = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "source"}
        for k in ("families", "bias_statistics"):
            out[k] = list(out[k]) if out[k] is not None else None
        return out


def _metric_path(study, key: str) -> tuple:
    """The study-file path of a metric: ``metrics.NAME``, or ``manoeuvres.I.metrics.NAME`` for a key
    ``<manoeuvre>/<metric>`` of a multi-manoeuvre study."""
    prefix, _, name = key.rpartition("/")
    if not prefix:
        return ("metrics", name)
    return ("manoeuvres", [m.key for m in study.spec.manoeuvres].index(prefix), "metrics", name)


def _each_metric_functional(study, check) -> None:
    """``check(spec)`` of every metric's own ``functional`` entry; a ParameterError becomes an error at
    that entry's key and line in the study file."""
    for key, metric in study.metric_specs.items():
        if metric.functional is not None:
            try:
                check(metric.functional)
            except ParameterError as exc:
                raise study.error((*_metric_path(study, key), "functional"), exc.value, exc.reason) from None
