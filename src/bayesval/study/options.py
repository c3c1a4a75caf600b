"""The statistical options of a study, validated when they are built (defaults: the thesis's choices).

Every field is checked at construction: a bad value raises :class:`~bayesval.errors.ParameterError`
naming the field, the value and the source (``"argument"`` for the Python API, the option or file
for the CLI), so nothing fails later, per metric, deep inside an analysis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

from bayesval.errors import ParameterError

RANK_METRICS = ("sse", "aic", "bic", "ks")          # §4.3, Eq. 4.2 and beside it
SELECT_RULES = ("ppc", "rank")
MC_METHODS = (None, "default", "model-index")
PPC_STATISTICS = ("mean", "sd", "median", "q95")     # bayesval.hypothesis.ppc.STATISTICS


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
        for name, low in (("max_candidates", 1), ("min_samples", 2), ("n_predictive", 0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < low:
                fail(name, f"must be an integer >= {low}")
        for name in ("draws", "tune", "chains"):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < 1):
                fail(name, "must be None or an integer >= 1")
        for name in ("hdi_prob", "prior_h0"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not (0.0 < v < 1.0) \
                    or not math.isfinite(v):
                fail(name, "must be a number in the open interval (0, 1)")
        if self.mc_method not in MC_METHODS:
            fail("mc_method", "must be None, 'default' or 'model-index'")
        for name in ("exclude_biased", "eps_scan"):
            if not isinstance(getattr(self, name), bool):
                fail(name, "must be true or false")
        stats = tuple(self.bias_statistics) if not isinstance(self.bias_statistics, str) \
            else (self.bias_statistics,)
        if not stats or any(s not in PPC_STATISTICS for s in stats):
            fail("bias_statistics", f"must be a non-empty subset of {', '.join(PPC_STATISTICS)}")
        object.__setattr__(self, "bias_statistics", stats)

    def sampler_kwargs(self) -> dict[str, int]:
        """The NUTS settings that were set, as keyword arguments of the hypothesis functions."""
        return {k: v for k in ("draws", "tune", "chains") if (v := getattr(self, k)) is not None}

    def to_dict(self) -> dict[str, Any]:
        """The options as results.json ``run.options`` (the source is not part of them)."""
        out = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "source"}
        for k in ("families", "bias_statistics"):
            out[k] = list(out[k]) if out[k] is not None else None
        return out
