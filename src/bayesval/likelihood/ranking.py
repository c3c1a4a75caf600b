"""Ranking of likelihood families on data by SSE (thesis §4.3, Eq. 4.2), with AIC, BIC and the
Kolmogorov–Smirnov statistic beside it.

Definitions (N observations, k = parameters the fit estimates, L̂ the maximised likelihood):

* **SSE** (Eq. 4.2): SSe = Σ_i (ŷ_i − h_i)² / df over a density histogram of the data — ``bins``
  equal-width bins (default 100, as the ``fitter`` package) spanning [min y, max y], h_i the
  histogram density (counts / (N·width)) and ŷ_i the fitted pdf at the bin centre. ``df = bins − k``,
  the residual degrees of freedom of the histogram after k fitted parameters. Units: (1/units of y)².
* **AIC** = 2k − 2 ln L̂;  **BIC** = k ln N − 2 ln L̂;  **KS** = sup |F_N(y) − F̂(y)|.

Near-ties, flagged because a single number over-states the evidence (SSE on a histogram is known
to rank skew normal above beta on data that really are beta):

* AIC near-tie: ΔAIC = AIC − min AIC < 2 (Burnham & Anderson: "substantial support").
* SSE near-tie: SSE − min SSE < σ_SSE, the standard deviation of the SSE that the *true* density
  would itself score: each bin's density has the (Poisson) variance v_i = f_i/(N·width), so the
  true density's SSE averages E₀ = Σ v_i / df and spreads by σ_SSE = √(2·Σ v_i²) / df (a sum of
  scaled χ²₁ terms), with f_i estimated by the histogram h_i. A difference smaller than σ_SSE is
  within the histogram's own noise.

A family whose fit fails, whose support excludes the data, that exceeds its time budget or whose
metrics are not finite is kept as a *skipped* row with the reason; skipped rows come last.
Results are deterministic (no random starts).

Degenerate fits: a fitted family whose shape ran off to a limit (e.g. skew normal |α| > 10⁶, a
half-normal in disguise), whose spread collapsed below 10⁻⁶·sd(y), or whose θ_l sits at a sample
extreme (at most one datum beyond it) keeps its rank, with the reason in
``RankRow.degenerate``; ``Ranking.candidates`` are the ranked families that are not degenerate,
the ones a verdict may rest on. Each family declares what degenerate means for it
(:meth:`bayesval.likelihood.base.Family.degeneracy`; bounds in
:mod:`bayesval.likelihood.declarations`).
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from bayesval.errors import ParameterError
from bayesval.likelihood.base import Family, FitResult
from bayesval.likelihood.families import FAMILIES, get_family

__all__ = ["RankRow", "Ranking", "rank_families", "goodness_of_fit", "ks_statistic", "sse_noise",
           "validate_data", "METRICS"]

Metric = Literal["sse", "aic", "bic", "ks"]
METRICS: tuple[str, ...] = ("sse", "aic", "bic", "ks")
AIC_TIE = 2.0


@dataclass(frozen=True)
class RankRow:
    """One family's line of the ranking table (goodness-of-fit metrics are None when skipped)."""

    family: str
    sse: float | None
    aic: float | None
    bic: float | None
    ks: float | None
    params: dict[str, float]
    fit_seconds: float
    skipped: str | None = None
    aic_tie: bool = False          # within ΔAIC < 2 of the best AIC (and not the best)
    sse_tie: bool = False          # within the histogram noise σ_SSE of the best SSE (and not the best)
    degenerate: str | None = None  # why the fit is degenerate (module docstring), None if it is not

    @property
    def is_degenerate(self) -> bool:
        return self.degenerate is not None

    def to_dict(self) -> dict:
        """The JSON row: ``{family, sse, aic, bic, ks, params, fit_seconds, skipped}`` (callers add
        ``degenerate`` and the tie flags where their output has them)."""
        return {"family": self.family, "sse": self.sse, "aic": self.aic, "bic": self.bic, "ks": self.ks,
                "params": dict(self.params), "fit_seconds": self.fit_seconds, "skipped": self.skipped}


@dataclass(frozen=True)
class Ranking:
    """Families in rank order by ``by`` (ascending), skipped families last."""

    rows: tuple[RankRow, ...]
    by: str
    n: int
    bins: int
    sse_noise: float               # σ_SSE of the near-tie rule
    fits: dict[str, FitResult] = field(default_factory=dict, repr=False)

    @property
    def best(self) -> RankRow:
        """The first-ranked family that was not skipped."""
        for row in self.rows:
            if row.skipped is None:
                return row
        raise ParameterError("families", [r.family for r in self.rows],
                             "every family was skipped: " + "; ".join(f"{r.family}: {r.skipped}"
                                                                      for r in self.rows))

    @property
    def ranked(self) -> tuple[RankRow, ...]:
        return tuple(r for r in self.rows if r.skipped is None)

    @property
    def candidates(self) -> tuple[RankRow, ...]:
        """The ranked (fitted) families whose fit is not degenerate, in rank order."""
        return tuple(r for r in self.ranked if r.degenerate is None)

    @property
    def degenerate(self) -> tuple[RankRow, ...]:
        """The ranked families whose fit is degenerate, in rank order."""
        return tuple(r for r in self.ranked if r.degenerate is not None)

    @property
    def skipped(self) -> tuple[RankRow, ...]:
        return tuple(r for r in self.rows if r.skipped is not None)

    def order(self, by: Metric) -> list[str]:
        """Names of the fitted families ordered by another metric."""
        return [r.family for r in sorted(self.ranked, key=lambda r: (getattr(r, by), r.family))]

    def to_json(self) -> list[dict]:
        return [r.to_dict() for r in self.rows]


def validate_data(y, source: str = "argument") -> np.ndarray:
    """A 1-D float array of at least 3 finite values, else ParameterError naming the first bad entry."""
    y = np.asarray(y, dtype=float)
    if y.ndim != 1:
        raise ParameterError("y", f"shape {y.shape}", "must be one-dimensional", source=source)
    bad = ~np.isfinite(y)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ParameterError(f"y[{i}]", float(y[i]), "must be finite (no NaN or inf)", source=source)
    if y.size < 3 or np.ptp(y) == 0:
        raise ParameterError("y", f"{y.size} values, range {np.ptp(y) if y.size else 0:g}",
                             "needs at least 3 values that are not all equal", source=source)
    return y


def _histogram(y: np.ndarray, bins: int) -> tuple[np.ndarray, np.ndarray, float]:
    density, edges = np.histogram(y, bins=bins, density=True)
    return density, 0.5 * (edges[1:] + edges[:-1]), float(edges[1] - edges[0])


def ks_statistic(y_sorted: np.ndarray, cdf) -> float:
    """Kolmogorov–Smirnov statistic sup |F_N − F| of sorted data against the fitted ``cdf``."""
    n = y_sorted.size
    F = cdf(y_sorted)
    i = np.arange(1, n + 1)
    return float(max(np.max(i / n - F), np.max(F - (i - 1) / n)))


def goodness_of_fit(family: Family, fit: FitResult, y: np.ndarray, bins: int = 100,
                    histogram: tuple[np.ndarray, np.ndarray, float] | None = None,
                    y_sorted: np.ndarray | None = None) -> dict[str, float]:
    """SSE (Eq. 4.2), AIC, BIC and KS of a fit to ``y`` (definitions in the module docstring);
    ``histogram`` and ``y_sorted`` may be passed to share them between families."""
    density, centres, _ = _histogram(y, bins) if histogram is None else histogram
    params = fit.params                                   # unfrozen: freezing costs ~ms per call
    with np.errstate(all="ignore"):
        pdf = np.exp(family.logpdf(centres, **params))
        ks = ks_statistic(np.sort(y) if y_sorted is None else y_sorted, lambda x: family.cdf(x, **params))
    df = bins - fit.n_free
    k, n = fit.n_free, y.size
    return {"sse": float(np.sum((pdf - density) ** 2) / df),
            "aic": 2.0 * k - 2.0 * fit.loglik,
            "bic": k * np.log(n) - 2.0 * fit.loglik,
            "ks": ks}


def sse_noise(y: np.ndarray, bins: int = 100, k: int = 2) -> tuple[float, float]:
    """(E₀, σ_SSE): mean and standard deviation of the SSE the true density scores on a
    ``bins``-bin histogram of ``y`` (module docstring), with df = bins − k."""
    density, _, width = _histogram(y, bins)
    v = density / (y.size * width)
    return float(np.sum(v) / (bins - k)), float(np.sqrt(2.0 * np.sum(v**2)) / (bins - k))


def rank_families(y, families: Iterable[str] | None = None, by: Metric = "sse",
                  time_budget: float = 5.0, bins: int = 100, source: str = "argument") -> Ranking:
    """Fit every family (default: all 24) to ``y`` by maximum likelihood and rank them.

    Parameters
    ----------
    y: observations (e.g. the relative differences d_x of one metric, Eq. 4.1).
    families: scipy.stats names; unknown names raise ParameterError.
    by: the ranking metric, one of "sse" (the thesis's choice, §4.3), "aic", "bic", "ks".
    time_budget: seconds a single family's fit may take; a slower fit is skipped (the check is
        made when the fit returns; every fit is bounded by its optimiser's iteration limit).
    bins: histogram bins of the SSE (Eq. 4.2).
    """
    if by not in METRICS:
        raise ParameterError("by", by, f"must be one of {', '.join(METRICS)}", source=source)
    if not (isinstance(bins, int | np.integer) and bins >= 5):
        raise ParameterError("bins", bins, "must be an integer ≥ 5", source=source)
    if not time_budget > 0:
        raise ParameterError("time_budget", time_budget, "must be > 0 seconds", source=source)
    y = validate_data(y, source)
    names = list(FAMILIES) if families is None else list(dict.fromkeys(families))
    chosen = [get_family(n) for n in names]
    if not chosen:
        raise ParameterError("families", names, "at least one family is needed", source=source)

    rows: list[RankRow] = []
    fits: dict[str, FitResult] = {}
    histogram, y_sorted = _histogram(y, bins), np.sort(y)
    for fam in chosen:
        t0 = time.perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                fit = fam.fit(y)
                elapsed = time.perf_counter() - t0
                if elapsed > time_budget:
                    raise TimeoutError(f"fit took {elapsed:.2f} s > time budget {time_budget:g} s")
                gof = goodness_of_fit(fam, fit, y, bins, histogram, y_sorted)
            if not all(np.isfinite(v) for v in gof.values()):
                raise FloatingPointError(f"non-finite goodness of fit {gof}")
        except Exception as exc:  # one bad family never stops the ranking
            reason = exc.reason if isinstance(exc, ParameterError) else str(exc)
            if isinstance(exc, ParameterError) and exc.field.startswith("y["):
                reason = f"{exc.field} = {exc.value!r}: {exc.reason}"
            rows.append(RankRow(fam.name, None, None, None, None, {}, time.perf_counter() - t0,
                                skipped=f"{type(exc).__name__}: {reason}"))
            continue
        fits[fam.name] = fit
        rows.append(RankRow(fam.name, gof["sse"], gof["aic"], gof["bic"], gof["ks"], dict(fit.params),
                            fit.fit_seconds, degenerate=fam.degeneracy(fit.params, y)))

    ok = [r for r in rows if r.skipped is None]
    noise = sse_noise(y, bins)[1]
    if ok:
        best_aic = min(r.aic for r in ok)
        best_sse = min(r.sse for r in ok)
        rows = [r if r.skipped else _with_ties(r, best_aic, best_sse, noise) for r in rows]
    ranked = sorted((r for r in rows if r.skipped is None), key=lambda r: (getattr(r, by), r.family))
    skipped = sorted((r for r in rows if r.skipped is not None), key=lambda r: r.family)
    return Ranking(tuple(ranked + skipped), by, int(y.size), bins, noise, fits)


def _with_ties(r: RankRow, best_aic: float, best_sse: float, noise: float) -> RankRow:
    from dataclasses import replace

    return replace(r, aic_tie=bool(0 < r.aic - best_aic < AIC_TIE),
                   sse_tie=bool(0 < r.sse - best_sse < noise))
