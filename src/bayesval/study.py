"""The validation study end to end (thesis chapter 5, Fig. 4.1).

study config → Monte Carlo campaign (relative differences d per sample, test case and metric, §4.2)
→ per test case and metric: likelihood selection (§4.3) → parameter estimation (HDI vs ROPE, §4.4)
+ model comparison (Bayes factor, §4.5) + posterior predictive checks (§2.1.5) → per-metric
decisions → a final decision per test case and approach.

Final decision (§5.4.2.3): a test case is *rejected* if any metric included in the decision is
invalid, *accepted* only if all included metrics are valid, and *inconclusive* otherwise. Metrics
whose statistical model the posterior predictive check flags as biased are excluded from the decision
by default, as §5.3.2.2 recommends; the result says which and why.

This is the only module that knows both the vehicles (through the campaign) and the statistics.
"""

from __future__ import annotations

import hashlib
import json
import math
import platform
import time
import warnings
from collections.abc import Callable, Iterable, Mapping
from concurrent.futures import Executor
from contextlib import nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from bayesval.errors import ParameterError
from bayesval.hypothesis.decisions import Decision, FinalDecision, final_decision, rope_decision
from bayesval.parallel import as_completed, local_pool, resolve_workers
from bayesval.progress import NullProgress, Progress
from bayesval.serialize import jsonable

APPROACHES = ("parameter_estimation", "model_comparison")

#: default ε grid for the "decision as a function of ε" figure: multiples of the configured ε.
EPS_SCAN_FACTORS = (0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 4.0)


def pe_decision_at(hdi: tuple[float, float], eps: float) -> Decision:
    """HDI-vs-ROPE rule (§2.1.4, Fig. 2.4) with ROPE [0, ε]: valid if the HDI lies inside it,
    invalid if wholly outside, inconclusive otherwise."""
    lo, hi = float(hdi[0]), float(hdi[1])
    if hi <= eps:
        return "valid"
    if lo > eps:
        return "invalid"
    return "inconclusive"


# ----- the study as the pipeline sees it ------------------------------------------------------
@dataclass(frozen=True)
class StudyView:
    """What the pipeline and the report need from a study config, in plain types."""

    name: str
    seed: int | None
    samples: int | None
    test_cases: dict[str, dict[str, float]]  # name -> abstract-parameter overrides
    test_case_descriptions: dict[str, str]
    metrics: dict[str, float]  # stable metric key -> ε (fraction)
    metric_labels: dict[str, str]
    uncertain: dict[str, dict]  # parameter -> {"distribution": ..., "args": ...}
    abstract_params: dict[str, float]
    manoeuvre: dict[str, Any]
    config: dict[str, Any]  # the whole validated config, JSON-able
    source: str | None = None

    @property
    def config_hash(self) -> str:
        """SHA-256 of the canonical JSON of the validated config (samples count included)."""
        blob = json.dumps(jsonable(self.config), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(blob.encode()).hexdigest()


def _get(obj: Any, *names: str, default: Any = None) -> Any:
    """First attribute or mapping key of ``obj`` among ``names``."""
    for n in names:
        if isinstance(obj, Mapping) and n in obj:
            return obj[n]
        if not isinstance(obj, Mapping) and hasattr(obj, n):
            return getattr(obj, n)
    return default


def study_view(study: Any) -> StudyView:
    """Plain view of a loaded study (:class:`bayesval.campaign.config.Study`)."""
    spec = study.spec
    labels: dict[str, str] = {}
    try:
        from bayesval import metrics as metric_module

        known = getattr(metric_module, "METRIC_LABELS", None) or getattr(metric_module, "LABELS", None) or {}
        for k in spec.metrics:
            lab = known.get(k) if isinstance(known, Mapping) else None
            if lab is not None:
                labels[k] = lab if isinstance(lab, str) else str(_get(lab, "label", "name", default=k))
    except ImportError:
        pass
    from bayesval.report.tables import METRIC_LABELS

    for k in spec.metrics:
        labels.setdefault(k, METRIC_LABELS.get(k, k))
    return StudyView(
        name=spec.name,
        seed=int(spec.seed),
        samples=int(spec.samples),
        test_cases={tc.name: dict(tc.overrides) for tc in spec.test_cases},
        test_case_descriptions={tc.name: tc.description for tc in spec.test_cases},
        metrics=dict(study.epsilon),
        metric_labels=labels,
        uncertain={k: v.model_dump(mode="json") for k, v in spec.uncertain.items()},
        abstract_params=study.abstract_params().as_dict(),
        manoeuvre=dict(spec.manoeuvre),
        config=spec.model_dump(mode="json"),
        source=study.source,
    )


# ----- results ----------------------------------------------------------------------------
@dataclass
class MetricAnalysis:
    """Everything the study found for one (test case, metric); ``to_dict`` is its results.json entry."""

    test_case: str
    metric: str
    eps: float
    data: dict[str, Any]
    likelihood: dict[str, Any]
    parameter_estimation: dict[str, Any]
    model_comparison: dict[str, Any]
    ppc: dict[str, Any]
    included_in_decision: bool
    exclusion_reason: str | None
    warnings: list[str] = field(default_factory=list)
    eps_scan: dict[str, list] | None = None
    seconds: dict[str, float] = field(default_factory=dict)
    inference_data_path: str | None = None
    # in-memory objects for the figures (not serialised)
    d: np.ndarray | None = None
    covariates: dict[str, np.ndarray] = field(default_factory=dict)
    idata: Any = None
    objects: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return jsonable(
            {
                "eps": self.eps,
                "data": self.data,
                "likelihood": self.likelihood,
                "parameter_estimation": self.parameter_estimation,
                "model_comparison": self.model_comparison,
                "ppc": self.ppc,
                "included_in_decision": self.included_in_decision,
                "exclusion_reason": self.exclusion_reason,
                "warnings": self.warnings,
                "eps_scan": self.eps_scan,
                "seconds": self.seconds,
                "inference_data": self.inference_data_path,
            }
        )


@dataclass
class StudyResult:
    """The whole study: config view, campaign data, per-metric analyses, decisions, timings."""

    study: StudyView
    out_dir: Path
    campaign: xr.Dataset
    analyses: dict[str, dict[str, MetricAnalysis]]
    decisions: dict[str, dict[str, FinalDecision]]
    timings: dict[str, float]
    metadata: dict[str, Any]
    options: dict[str, Any]
    results_path: Path | None = None
    report_path: Path | None = None
    study_obj: Any = None  # the loaded Study (for re-simulating the nominal run)


# ----- helpers ----------------------------------------------------------------------------
def data_summary(d_all: np.ndarray, usable: np.ndarray) -> dict[str, Any]:
    """Summary of the relative differences of one metric: counts, moments, quantiles."""
    y = d_all[usable]
    n_excl = int((~usable).sum())
    if y.size == 0:
        return {
            "n": 0,
            "n_excluded": n_excl,
            "mean": None,
            "sd": None,
            "min": None,
            "max": None,
            "median": None,
            "q95": None,
            "n_above_one": 0,
        }
    return {
        "n": int(y.size),
        "n_excluded": n_excl,
        "mean": float(y.mean()),
        "sd": float(y.std(ddof=1)) if y.size > 1 else 0.0,
        "min": float(y.min()),
        "max": float(y.max()),
        "median": float(np.median(y)),
        "q95": float(np.quantile(y, 0.95)),
        "n_above_one": int((y > 1).sum()),
    }


def campaign_d(ds: xr.Dataset, test_case: str, metric: str) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Relative differences of one (test case, metric) from the campaign Dataset.

    Returns (d over all samples, usable mask, notes). Non-finite d (diverged runs) and samples the
    campaign flagged as excluded are not used; they are counted, never dropped silently.
    """
    d = np.asarray(ds["d"].sel(test_case=test_case, metric=metric).values, dtype=float)
    usable = np.isfinite(d)
    notes = []
    if "flags" in ds:
        from bayesval.campaign.differences import FLAG_EXCLUDED

        flags = np.asarray(ds["flags"].sel(test_case=test_case, metric=metric).values).astype(int)
        flagged = (flags & FLAG_EXCLUDED) != 0
        if (flagged & np.isfinite(d)).any():
            notes.append(
                f"{int((flagged & np.isfinite(d)).sum())} samples flagged as excluded by the campaign "
                "are not used"
            )
        usable &= ~flagged
    n_nonfinite = int((~np.isfinite(d)).sum())
    if n_nonfinite:
        notes.append(f"{n_nonfinite} samples with non-finite d (diverged runs) are not used")
    n_big = int((d[usable] > 1).sum())
    if n_big:
        notes.append(f"{n_big} samples with d > 1 (kept, flagged)")
    return d, usable, notes


def covariates(ds: xr.Dataset, usable: np.ndarray, names: Iterable[str]) -> dict[str, np.ndarray]:
    """The sampled uncertain parameters ``names`` restricted to the usable samples."""
    return {n: np.asarray(ds[n].values, dtype=float)[usable] for n in names if n in ds}


def versions() -> dict[str, str]:
    """Versions of bayesval, Python and the numerical stack."""
    import importlib.metadata as md

    import bayesval

    out = {"bayesval": bayesval.__version__, "python": platform.python_version()}
    for pkg in (
        "numpy",
        "scipy",
        "xarray",
        "pymc",
        "pytensor",
        "arviz",
        "nutpie",
        "numba",
        "dask",
        "matplotlib",
    ):
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            pass
    return out


def _idata_of(*objs: Any) -> Any:
    for o in objs:
        for name in ("idata", "inference_data", "trace"):
            v = getattr(o, name, None)
            if v is not None:
                return v
    return None


# ----- one metric ---------------------------------------------------------------------------
@dataclass(frozen=True)
class AnalysisOptions:
    """Statistical options of the study (defaults: the thesis's choices)."""

    rank_by: str = "sse"  # §4.3, Eq. 4.2
    families: tuple[str, ...] | None = None
    #: "rank": the best family by ``rank_by`` (the thesis); "ppc": the best-ranked of the first
    #: ``max_candidates`` whose posterior predictive check passes for ``bias_statistics``
    select: str = "ppc"
    max_candidates: int = 5
    hdi_prob: float = 0.95  # §2.1.4
    prior_h0: float = 0.5  # Eq. 4.5
    mc_method: str | None = None  # None: the hypothesis module's default (finite log10 B01)
    exclude_biased: bool = True  # §5.3.2.2
    bias_statistics: tuple[str, ...] = ("mean",)  # PPC statistics whose p-value decides "biased"
    eps_scan: bool = True
    min_samples: int = 10
    n_predictive: int = 100  # posterior predictive datasets kept for the PPC figure
    draws: int | None = None  # NUTS draws / tuning steps / chains per metric (None: defaults
    tune: int | None = None  # of bayesval.hypothesis.parameter_estimation)
    chains: int | None = None

    def __post_init__(self) -> None:
        if self.select not in ("ppc", "rank"):
            raise ParameterError("select", self.select, "must be 'ppc' or 'rank'")
        if not (isinstance(self.max_candidates, int) and self.max_candidates >= 1):
            raise ParameterError("max_candidates", self.max_candidates, "must be an integer >= 1")

    def sampler_kwargs(self) -> dict[str, int]:
        return {
            k: v
            for k, v in (("draws", self.draws), ("tune", self.tune), ("chains", self.chains))
            if v is not None
        }

    def to_dict(self) -> dict[str, Any]:
        return {
            "rank_by": self.rank_by,
            "families": list(self.families) if self.families else None,
            "select": self.select,
            "max_candidates": self.max_candidates,
            "hdi_prob": self.hdi_prob,
            "prior_h0": self.prior_h0,
            "mc_method": self.mc_method,
            "exclude_biased": self.exclude_biased,
            "bias_statistics": list(self.bias_statistics),
            "eps_scan": self.eps_scan,
            "min_samples": self.min_samples,
            "n_predictive": self.n_predictive,
            "draws": self.draws,
            "tune": self.tune,
            "chains": self.chains,
        }


def _ranking_dict(ranking: Any) -> tuple[str, dict, list[dict], list[str]]:
    """(best family, its fitted native params, ranking rows, near-tie warnings) of a likelihood
    :class:`~bayesval.likelihood.ranking.Ranking`."""
    best = ranking.best
    rows = []
    for r in ranking.rows:
        row = jsonable(r.to_dict())
        row["sse_tie"], row["aic_tie"] = bool(r.sse_tie), bool(r.aic_tie)
        rows.append(row)
    warn = []
    sse_ties = [r.family for r in ranking.ranked if r.sse_tie]
    aic_ties = [r.family for r in ranking.ranked if r.aic_tie]
    if sse_ties:
        warn.append(f"near tie by SSE (within the histogram noise) with {', '.join(sse_ties[:4])}")
    if aic_ties:
        warn.append(f"near tie by AIC (ΔAIC < 2) with {', '.join(aic_ties[:4])}")
    by_aic = ranking.order("aic")
    if ranking.by != "aic" and by_aic and by_aic[0] != best.family:
        warn.append(f"best by AIC is {by_aic[0]}, not {best.family}")
    return best.family, jsonable(dict(best.params)), rows, warn


def analyse_metric(
    y: np.ndarray, eps: float, options: AnalysisOptions = AnalysisOptions(), *, rng_seed: int | None = None
) -> dict[str, Any]:
    """Likelihood selection, parameter estimation, model comparison and PPC for one array ``d``.

    Returns a dict with the JSON-able sections (``likelihood``, ``parameter_estimation``,
    ``model_comparison``, ``ppc``, ``eps_scan``, ``seconds``, ``errors``) plus the result objects
    (``objects``) and the InferenceData (``idata``). A step that raises leaves its section empty
    and its error in ``errors`` (the metric's decision is then inconclusive); the others still run.
    """
    from bayesval.hypothesis import model_comparison
    from bayesval.likelihood.ranking import rank_families

    seconds: dict[str, float] = {}
    errors: list[str] = []
    out: dict[str, Any] = {
        "likelihood": {},
        "parameter_estimation": {},
        "model_comparison": {},
        "ppc": {},
        "eps_scan": None,
        "seconds": seconds,
        "errors": errors,
        "objects": {},
        "idata": None,
        "predictive": None,
    }

    def step(name: str, fn: Callable):
        t = time.perf_counter()
        try:
            return fn()
        except Exception as exc:  # one failing step is reported, never hides the other results
            errors.append(_failure(name, exc))
            return None
        finally:
            seconds[name] = seconds.get(name, 0.0) + time.perf_counter() - t

    kw = {"families": list(options.families)} if options.families else {}
    ranking = step("likelihood", lambda: rank_families(y, by=options.rank_by, **kw))
    if ranking is None:
        return out
    best, _, rows, lik_warn = _ranking_dict(ranking)
    family, pe, ppc, selection, rejected = _select_likelihood(
        y, eps, ranking, options, rng_seed, step, seconds
    )
    if selection == "rank" and options.select == "ppc":
        lik_warn.append(
            f"none of the {len(rejected)} best-ranked families passes the posterior predictive "
            f"check; kept {best}, the best by {options.rank_by.upper()}"
        )
    elif family.name != best:
        k = [r.family for r in ranking.ranked].index(family.name) + 1
        lik_warn.append(
            f"{family.name} is rank {k} by {options.rank_by.upper()}; passed over: "
            + "; ".join(f"{r['family']} ({r['reason']})" for r in rejected)
        )
    out["likelihood"] = {
        "family": family.name,
        "params": jsonable(dict(ranking.fits[family.name].params)),
        "location": getattr(family, "location", None),
        "location_doc": getattr(family, "location_doc", None),
        "ranked_by": options.rank_by,
        "selected_by": selection,
        "rejected": rejected,
        "ranking": rows,
        "warnings": lik_warn,
    }
    out["objects"] = {"ranking": ranking, "family": family}
    mc_kw: dict[str, Any] = {"prior_h0": options.prior_h0}
    if options.mc_method:
        mc_kw["method"] = options.mc_method
    mc = step("model_comparison", lambda: _call(model_comparison, y, family, eps, **mc_kw))
    if pe is not None:
        out["predictive"] = step(
            "ppc_draws", lambda: add_predictive(pe.idata, y, family, options.n_predictive, rng_seed)
        )
        out["parameter_estimation"] = jsonable(pe.to_dict())
        out["idata"] = _idata_of(pe)
    else:
        errors.append("ppc failed: no posterior to predict from (parameter estimation failed)")
    if mc is not None:
        out["model_comparison"] = jsonable(mc.to_dict())
    if ppc is not None:
        out["ppc"] = jsonable(ppc.to_dict())
    if options.eps_scan and mc is not None:
        out["eps_scan"] = step(
            "eps_scan",
            lambda: eps_scan(y, family, eps, out["parameter_estimation"], options, model_comparison,
                             at_eps=out["model_comparison"]),
        )
    out["objects"].update({"pe": pe, "mc": mc, "ppc": ppc})
    return out


def _select_likelihood(y, eps, ranking, options: AnalysisOptions, rng_seed, step, seconds):
    """Choose the likelihood family and run its parameter estimation and PPC.

    ``options.select == "rank"``: the best family by the ranking metric (§4.3, the thesis).
    ``"ppc"``: the best-ranked of the first ``options.max_candidates`` families whose posterior
    predictive check keeps the p-values of ``options.bias_statistics`` inside the band, computed
    from at least :data:`MIN_PPC_EFFECTIVE_DRAWS` effective posterior draws — a family
    that fits the histogram best but whose posterior cannot reproduce the observed mean would only
    be excluded from the decision later (§5.3.2.2). If none passes, the best by the ranking is kept
    (and its PPC excludes it). Returns (family, PE result, PPC result, "ppc" | "rank", the families
    passed over with their reasons).
    """
    from bayesval.hypothesis import parameter_estimation, posterior_predictive_check
    from bayesval.likelihood.families import get_family

    ranked = [r.family for r in ranking.ranked]
    names = ranked[: max(1, options.max_candidates)] if options.select == "ppc" else ranked[:1]
    rejected: list[dict[str, Any]] = []
    tried = []
    for i, name in enumerate(names):
        family = get_family(name)
        failures: list[str] = []
        # the last candidate's failures are the metric's errors; earlier ones are passed over
        run = step if i == len(names) - 1 else (lambda label, fn, f=failures: _try(seconds, label, fn, f))
        pe = run(
            "parameter_estimation",
            lambda family=family: _call(
                parameter_estimation,
                y,
                family,
                eps,
                hdi_prob=options.hdi_prob,
                random_seed=rng_seed,
                **options.sampler_kwargs(),
            ),
        )
        ppc = None
        if pe is not None:
            ppc = run(
                "ppc",
                lambda family=family, pe=pe: _call_ppc(
                    posterior_predictive_check, pe, y, family, rng_seed, options.exclude_biased
                ),
            )
        tried.append((family, pe, ppc))
        outside = _deciding_outside(jsonable(ppc.to_dict()), options) if ppc is not None else {}
        ess = _posterior_ess(pe)
        if options.select != "ppc" or (
            pe is not None and ppc is not None and not outside and ess >= MIN_PPC_EFFECTIVE_DRAWS
        ):
            return family, pe, ppc, options.select if options.select == "ppc" else "rank", rejected
        if pe is None or ppc is None:
            why = "; ".join(failures) or "failed"
        elif not outside:
            why = (
                f"posterior predictive check rests on {ess:.0f} effective posterior draws "
                f"(< {MIN_PPC_EFFECTIVE_DRAWS})"
            )
        else:
            lo, hi = ppc.band
            why = (
                "posterior predictive check "
                + ", ".join(f"p({k}) = {v:.2f}" for k, v in outside.items())
                + f" outside [{lo:g}, {hi:g}]"
            )
        rejected.append(
            {"family": name, "reason": why, "p_values": jsonable(ppc.p_values) if ppc is not None else None}
        )
    # none passed: the best-ranked family with a posterior (its PPC will exclude it from the decision)
    family, pe, ppc = next((t for t in tried if t[1] is not None), tried[0])
    return family, pe, ppc, "rank", rejected


def _failure(step: str, exc: Exception) -> str:
    """One-line description of a failed step."""
    return f"{step} failed: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"


#: a likelihood candidate's PPC counts only with at least this many effective posterior draws
MIN_PPC_EFFECTIVE_DRAWS = 100


def _posterior_ess(pe) -> float:
    """Smallest effective sample size of a parameter-estimation result's posterior draws."""
    ess = getattr(getattr(pe, "diagnostics", None), "ess_bulk_min", None)
    return float(ess) if ess is not None and math.isfinite(ess) else math.inf


def _try(seconds: dict[str, float], name: str, fn: Callable, failures: list[str]):
    """``fn()``, or None if it raises, with the error appended to ``failures`` (a likelihood
    candidate that fails is passed over, not an error of the metric); its time is added to
    ``seconds[name]``."""
    t = time.perf_counter()
    try:
        return fn()
    except Exception as exc:
        failures.append(_failure(name, exc))
        return None
    finally:
        seconds[name] = seconds.get(name, 0.0) + time.perf_counter() - t


def _call(fn: Callable, y, family, eps, **kw):
    """Call a hypothesis function, dropping keyword arguments it does not take (e.g. random_seed)."""
    import inspect

    sig = inspect.signature(fn)
    if not any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values()):
        kw = {k: v for k, v in kw.items() if k in sig.parameters}
    return fn(y, family, eps, **kw)


def _call_ppc(fn: Callable, pe, y, family, seed, exclude_biased: bool):
    """Posterior predictive check of a parameter-estimation result (Eq. 2.5)."""
    return fn(y, family, pe, exclude_biased=exclude_biased, random_seed=seed)


def add_predictive(idata, y: np.ndarray, family, n: int, seed: int | None) -> np.ndarray | None:
    """Draw ``n`` posterior predictive datasets of len(y) and add them (with the observed d) to
    ``idata`` as groups ``posterior_predictive`` / ``observed_data`` (variable ``d``)."""
    post = getattr(idata, "posterior", None)
    if post is None or "theta" not in post:
        return None
    rng = np.random.default_rng(seed)
    theta = np.asarray(post["theta"].values).ravel()
    pick = rng.choice(theta.size, size=min(n, theta.size), replace=False)
    names = [k for k in family.nuisance_priors(y) if k in post]
    nuisance = {k: np.asarray(post[k].values).ravel()[pick] for k in names}
    sims = np.asarray(family.sample(theta[pick], nuisance, family.constants(y), y.size, rng), dtype=float)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        idata.add_groups(
            posterior_predictive=xr.Dataset({"d": (("chain", "draw", "d_dim_0"), sims[None])}),
            observed_data=xr.Dataset({"d": (("d_dim_0",), y)}),
        )
    return sims


def eps_scan(
    y: np.ndarray,
    family,
    eps: float,
    pe_d: dict,
    options: AnalysisOptions,
    model_comparison: Callable,
    at_eps: dict | None = None,
) -> dict[str, list]:
    """log10 B01 and both decisions over a grid of ε (multiples of the configured ε).

    The parameter-estimation posterior does not depend on ε (prior U(0, 1)), so its decision at
    each ε follows from the HDI alone. Model comparison with the default method takes every ε from
    one pass of quadrature (:func:`~bayesval.hypothesis.model_comparison_scan`); other methods are
    recomputed at each ε. ``at_eps``: the result already computed at the configured ε, reused so that
    the scan shows the same number as the decision table.
    """
    grid = sorted({round(min(max(f * eps, 1e-4), 0.999), 6) for f in EPS_SCAN_FACTORS})
    hdi = pe_d.get("hdi")
    out: dict[str, list] = {"eps": grid, "log10_bf01": [], "mc_decision": [], "pe_decision": []}
    if options.mc_method in (None, "default"):
        from bayesval.hypothesis import model_comparison_scan

        scan = [r.to_dict() for r in model_comparison_scan(y, family, grid, prior_h0=options.prior_h0)]
    else:
        scan = [_call(model_comparison, y, family, e, prior_h0=options.prior_h0, method=options.mc_method)
                .to_dict() for e in grid]
    for e, r in zip(grid, scan, strict=True):
        if at_eps is not None and e == round(eps, 6):
            r = at_eps
        out["log10_bf01"].append(jsonable(r.get("log10_bf01")))
        out["mc_decision"].append(r.get("decision"))
        out["pe_decision"].append(rope_decision(hdi, e) if hdi else None)
    return out


def _outside(ppc_d: dict) -> dict[str, float]:
    """The PPC p-values outside the PPC band."""
    pv = ppc_d.get("p_values") or {}
    lo, hi = (ppc_d.get("band") or [0.0, 1.0])[:2]
    return {k: v for k, v in pv.items() if isinstance(v, int | float) and not lo <= v <= hi}


def _deciding_outside(ppc_d: dict, options: AnalysisOptions) -> dict[str, float]:
    """The p-values of ``options.bias_statistics`` outside the band: the model is biased for the
    decision (§5.3.2.2)."""
    return {k: v for k, v in _outside(ppc_d).items() if k in options.bias_statistics}


def _included(ppc_d: dict, options: AnalysisOptions) -> tuple[bool, str | None, list[str]]:
    """Whether a metric counts for the final decision, the reason if not, and PPC warnings.

    The statistical model is *biased for the decision* when the Bayesian p-value of one of
    ``options.bias_statistics`` (default T = mean, as the thesis's Tables 5.5/5.9/5.13) leaves the
    PPC band; p-values of the other statistics outside the band are reported as warnings.
    """
    lo, hi = (ppc_d.get("band") or [0.0, 1.0])[:2]
    outside = _outside(ppc_d)
    deciding = _deciding_outside(ppc_d, options)
    other = {k: v for k, v in outside.items() if k not in deciding}
    warn = []
    if other:
        warn.append(
            "posterior predictive check: "
            + ", ".join(f"p({k}) = {v:.2f}" for k, v in other.items())
            + f" outside [{lo:g}, {hi:g}]: the likelihood misses this aspect of d "
            f"(the decision uses T = {', '.join(options.bias_statistics)}, §5.3.2.2)"
        )
    if options.exclude_biased and deciding:
        which = ", ".join(f"p({k}) = {v:.2f}" for k, v in deciding.items())
        return (
            False,
            f"excluded from the decision: biased statistical model ({which} outside "
            f"[{lo:g}, {hi:g}], §5.3.2.2)",
            warn,
        )
    return True, None, warn


def _diag_warnings(section: dict, label: str) -> list[str]:
    """Warnings of a hypothesis result and of its sampler diagnostics (§ issue: diagnostics acted on)."""
    out = [f"{label}: {w}" for w in (section.get("warnings") or [])]
    diag = section.get("diagnostics") or {}
    if isinstance(diag, dict):
        if diag.get("passed") is False and not out:
            msgs = "; ".join(map(str, diag.get("messages") or [])) or "see diagnostics"
            out.append(f"{label}: sampler diagnostics failed ({msgs})")
        if diag.get("retried"):
            out.append(f"{label}: diagnostics failed at first and the sampler was re-run with more tuning")
    return list(dict.fromkeys(out))


# ----- the pipeline -------------------------------------------------------------------------
def run_study(
    study: Any = None,
    out_dir: str | Path = "bayesval-out",
    *,
    samples: int | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    options: AnalysisOptions = AnalysisOptions(),
    progress: Progress | None = None,
    campaign_progress: bool = False,
    report: bool = True,
    analysis_workers: int | None = None,
) -> StudyResult:
    """Run the whole study and write ``results.json``, the InferenceData files and ``report.html``.

    Parameters
    ----------
    study:
        A loaded study config, a path to a study TOML, or ``None`` for the built-in thesis study.
    out_dir:
        Output folder: ``campaign/`` (campaign data), ``inference/<TC>/<metric>.nc``,
        ``results.json``, ``report.html``.
    samples, workers, scheduler, resume:
        Passed to the campaign (§5.2.1; Dask execution and resumable storage).
    analysis_workers:
        Processes for the per-metric analyses and the report's figures (:mod:`bayesval.parallel`;
        ``None``: one per core, ``0``/``1``: in this process). The numbers do not depend on it.
    """
    from bayesval.campaign import load_study, run_campaign

    progress = progress or NullProgress()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    started = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    timings: dict[str, float] = {}

    t = time.perf_counter()
    if study is None or isinstance(study, str | Path):
        study = load_study(study)
    view = study_view(study)
    timings["config"] = time.perf_counter() - t

    t = time.perf_counter()
    progress.start("campaign", samples or view.samples)
    campaign = run_campaign(
        study,
        out / "campaign",
        samples=samples,
        workers=workers,
        scheduler=scheduler,
        resume=resume,
        progress=campaign_progress,
    )
    timings["campaign"] = time.perf_counter() - t
    progress.finish("campaign", timings["campaign"])

    n_tasks = len(view.test_cases) * len(view.metrics)
    n_workers = resolve_workers(analysis_workers, n_tasks)
    t = time.perf_counter()
    preload_analysis()  # imported once here, inherited by forked workers
    with local_pool(n_workers, n_tasks) as pool:
        timings["analysis_start"] = time.perf_counter() - t  # imports and worker start-up
        analyses, decisions = analyse_campaign(
            campaign, view, out, options=options, progress=progress, timings=timings, executor=pool
        )
        result = StudyResult(
            study=view,
            out_dir=out,
            campaign=campaign,
            analyses=analyses,
            decisions=decisions,
            timings=timings,
            options=options.to_dict(),
            study_obj=study,
            metadata={
                "started": started,
                "versions": versions(),
                "seed": view.seed,
                "samples": int(campaign.sizes.get("sample", 0)),
                "config_hash": view.config_hash,
                "workers": workers,
                "scheduler": scheduler,
                "resume": resume,
                "analysis_workers": n_workers,
                "platform": platform.platform(),
            },
        )
        if report:
            write_outputs(result, progress=progress, executor=pool)
    result.timings["total"] = time.perf_counter() - t_start
    if result.results_path is not None:  # rewrite with the final total
        from bayesval.report.results_json import write_results

        write_results(result, result.results_path)
    return result


def analyse_campaign(
    campaign: xr.Dataset,
    view: StudyView,
    out: Path,
    *,
    options: AnalysisOptions = AnalysisOptions(),
    progress: Progress | None = None,
    timings: dict[str, float] | None = None,
    workers: int | None = None,
    executor: Executor | None = None,
) -> tuple[dict[str, dict[str, MetricAnalysis]], dict[str, dict[str, FinalDecision]]]:
    """Analyse every (test case, metric) of a campaign and decide per test case and approach.

    The analyses are independent; they run on ``executor`` if given, else in a local pool of
    ``workers`` processes (:func:`bayesval.parallel.local_pool`: ``None`` one per core, ``0``/``1``
    in this process). Results do not depend on the number of processes (each metric has its own
    seed). Each worker writes its metric's InferenceData to ``inference/<TC>/<metric>.nc`` in ``out``.
    """
    progress = progress or NullProgress()
    timings = timings if timings is not None else {}
    tcs = [str(v) for v in campaign["test_case"].values]
    metrics = [str(v) for v in campaign["metric"].values]
    for tc in view.test_cases:
        if tc not in tcs:
            raise ParameterError(
                "test_case", tc, f"not in the campaign data (has {tcs})", str(out / "campaign")
            )
    missing = [m for m in metrics if m not in view.metrics]
    if missing:
        raise ParameterError(
            "metrics", missing, "campaign metrics without a limit eps in the study config", view.source
        )
    tcs = [tc for tc in tcs if tc in view.test_cases] or tcs
    stage_t = {
        "likelihood": 0.0,
        "parameter_estimation": 0.0,
        "model_comparison": 0.0,
        "ppc": 0.0,
        "eps_scan": 0.0,
        "inference_io": 0.0,
    }
    progress.start("analysis", len(tcs) * len(metrics))
    t0 = time.perf_counter()
    analyses: dict[str, dict[str, MetricAnalysis]] = {tc: {} for tc in tcs}
    seed = int(view.seed) if view.seed is not None else None
    pending = {}
    with local_pool(workers, len(tcs) * len(metrics)) if executor is None else nullcontext(executor) as pool:
        for i_tc, tc in enumerate(tcs):
            for i_m, metric in enumerate(metrics):
                eps = view.metrics[metric]
                d, usable, notes = campaign_d(campaign, tc, metric)
                y = d[usable]
                ma = MetricAnalysis(tc, metric, eps, data_summary(d, usable), {}, {}, {}, {}, False, None,
                                    notes, d=y, covariates=covariates(campaign, usable, view.uncertain))
                analyses[tc][metric] = ma
                if y.size < options.min_samples:
                    ma.exclusion_reason = (
                        f"excluded from the decision: only {y.size} usable samples (< {options.min_samples})"
                    )
                    progress.advance("analysis", 1, f"{tc} {metric}")
                    continue
                ma_seed = None if seed is None else seed + 1000 * i_tc + i_m
                rel = Path("inference") / tc / f"{metric}.nc"
                future = pool.submit(_analysis_task, y, eps, options, ma_seed, out / rel)
                pending[future] = (ma, rel)
        for future in as_completed(pending):
            ma, rel = pending[future]
            res = future.result()
            _fill(ma, res, options)
            for k, v in res["seconds"].items():
                stage_t[k] = stage_t.get(k, 0.0) + v
            if res["idata"] is not None:
                ma.inference_data_path = rel.as_posix()
            progress.advance("analysis", 1, f"{ma.test_case} {ma.metric}")
    timings["analysis"] = time.perf_counter() - t0
    timings.update({f"analysis.{k}": v for k, v in stage_t.items()})
    progress.finish("analysis", timings["analysis"])
    decisions = decide(analyses)
    return analyses, decisions


def preload_analysis() -> None:
    """Import what the analyses and figures need (the hypothesis tests with ArviZ, the likelihood
    families, matplotlib): this process needs ArviZ to read the workers' results anyway, and workers
    forked afterwards inherit the modules instead of importing them each."""
    import arviz  # noqa: F401

    import bayesval.hypothesis  # noqa: F401
    import bayesval.likelihood.families  # noqa: F401
    import bayesval.likelihood.ranking  # noqa: F401
    import bayesval.report.figures  # noqa: F401


def _analysis_task(y: np.ndarray, eps: float, options: AnalysisOptions, seed: int | None,
                   nc_path: Path) -> dict[str, Any]:
    """One metric's :func:`analyse_metric`, its InferenceData written to ``nc_path`` (runs in a worker)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        warnings.simplefilter("ignore", RuntimeWarning)
        res = analyse_metric(y, eps, options, rng_seed=seed)
    t = time.perf_counter()
    if res["idata"] is not None:
        write_inference(res["idata"], nc_path)
    res["seconds"]["inference_io"] = time.perf_counter() - t
    return res


def _fill(ma: MetricAnalysis, res: dict[str, Any], options: AnalysisOptions) -> None:
    """Put the sections of an :func:`analyse_metric` result, the inclusion and warnings into ``ma``."""
    included, reason, ppc_warn = _included(res["ppc"], options)
    warn = list(res["errors"]) + list(ma.warnings) + ppc_warn
    warn += [f"likelihood: {w}" for w in res["likelihood"].get("warnings", [])]
    warn += _diag_warnings(res["parameter_estimation"], "parameter estimation")
    warn += _diag_warnings(res["model_comparison"], "model comparison")
    ma.likelihood = res["likelihood"]
    ma.parameter_estimation = res["parameter_estimation"]
    ma.model_comparison = res["model_comparison"]
    ma.ppc = res["ppc"]
    ma.included_in_decision, ma.exclusion_reason, ma.warnings = included, reason, warn
    ma.eps_scan, ma.seconds = res["eps_scan"], res["seconds"]
    ma.idata, ma.objects = res["idata"], res["objects"]


def decide(analyses: Mapping[str, Mapping[str, MetricAnalysis]]) -> dict[str, dict[str, FinalDecision]]:
    """Final decision per test case and approach over the metrics included in the decision."""
    out: dict[str, dict[str, FinalDecision]] = {}
    for tc, per_metric in analyses.items():
        inc = [m for m in per_metric.values() if m.included_in_decision]
        out[tc] = {
            "parameter_estimation": final_decision(
                m.parameter_estimation.get("decision", "inconclusive") for m in inc
            ),
            "model_comparison": final_decision(
                m.model_comparison.get("decision", "inconclusive") for m in inc
            ),
        }
    return out


def write_inference(idata, path: Path) -> None:
    """Write an InferenceData to netCDF at ``path`` (folders created)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        idata.to_netcdf(str(path))


def write_outputs(
    result: StudyResult, progress: Progress | None = None, executor: Executor | None = None
) -> None:
    """Write ``results.json`` and ``report.html`` into the study's output folder (the report's
    figures rendered on ``executor`` if given)."""
    from bayesval.report.html import write_report
    from bayesval.report.results_json import write_results

    progress = progress or NullProgress()
    progress.start("report", None)
    t = time.perf_counter()
    result.results_path = result.out_dir / "results.json"
    write_results(result, result.results_path)
    timings: dict[str, float] = {}
    result.report_path = write_report(
        result, result.out_dir / "report.html", timings=timings, executor=executor
    )
    result.timings["report"] = time.perf_counter() - t
    result.timings.update({f"report.{k}": v for k, v in timings.items()})
    progress.finish("report", result.timings["report"])
