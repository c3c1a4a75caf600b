"""The analysis of a campaign: per test case and metric, likelihood selection (§4.3), parameter
estimation (§4.4), model comparison (§4.5), posterior predictive check (§2.1.5) and the ε scan.

The 3 × 8 analyses of a study are independent; they run on a process pool
(:func:`bayesval.parallel.local_pool`) and do not depend on its size (each metric has its own seed).
Each worker writes its metric's InferenceData to ``inference/<TC>/<metric>.nc``.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Iterable
from concurrent.futures import Executor
from contextlib import nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from bayesval.errors import ParameterError
from bayesval.hypothesis.decisions import rope_decision
from bayesval.hypothesis.functionals import parse_functional
from bayesval.hypothesis.joint import joint_hypothesis
from bayesval.hypothesis.prior_sensitivity import prior_sensitivity
from bayesval.parallel import as_completed, local_pool
from bayesval.progress import NullProgress, Progress
from bayesval.study.decide import abstract_failures, decide_test_case, fill_record
from bayesval.study.options import AnalysisOptions
from bayesval.study.records import (
    DataSummary,
    EpsScan,
    FigureData,
    LikelihoodChoice,
    MeasuredGroup,
    MetricRecord,
    Note,
    StudyInfo,
    TestCaseRecord,
    ThesisTest,
)
from bayesval.study.select import select_likelihood
from bayesval.study.steps import Steps

#: default ε grid for the "decision as a function of ε" figure: multiples of the configured ε.
EPS_SCAN_FACTORS = (0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 4.0)
#: posterior predictive datasets the PPC figure draws
N_FIGURE_PREDICTIVE = 30
#: points of the fitted likelihood's pdf drawn over the histogram of d
N_DENSITY_POINTS = 300
#: analysis steps whose times results.json reports (summed over the metrics)
STAGES = ("likelihood", "parameter_estimation", "model_comparison", "ppc", "ppc_draws", "eps_scan",
          "prior_sensitivity", "inference_io")


@dataclass
class Analysis:
    """What the analysis of one metric's d found (the worker's answer)."""

    functional: str = "coverage"
    likelihood: LikelihoodChoice | None = None
    ppc: Any = None
    thesis: ThesisTest | None = None
    decisive: Any = None
    beside: list = field(default_factory=list)
    eps_scan: EpsScan | None = None
    figures: FigureData = field(default_factory=FigureData)
    seconds: dict[str, float] = field(default_factory=dict)
    failures: dict[str, str] = field(default_factory=dict)
    side_failures: list[str] = field(default_factory=list)     # of steps no decision rests on
    idata: Any = None


# ----- the campaign's data ---------------------------------------------------------------------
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
            notes.append(f"{int((flagged & np.isfinite(d)).sum())} samples flagged as excluded by the "
                         "campaign are not used")
        usable &= ~flagged
    n_nonfinite = int((~np.isfinite(d)).sum())
    if n_nonfinite:
        notes.append(f"{n_nonfinite} samples with non-finite d (diverged runs) are not used")
    n_big = int((d[usable] > 1).sum())
    if n_big:
        notes.append(f"{n_big} samples with d > 1 (kept, flagged)")
    return d, usable, notes


def abstract_only_failures(ds: xr.Dataset, test_case: str, metric: str) -> int:
    """Samples where the abstract model gives no value of the metric while the reference does (and its
    run is inside its validity envelope): the campaign's ``nonfinite_abstract`` flag without
    ``nonfinite_reference`` or ``outside_validity``."""
    if "flags" not in ds:
        return 0
    from bayesval.campaign.differences import FLAG_NONFINITE_ABS, FLAG_NONFINITE_REF, FLAG_OUTSIDE_VALIDITY

    flags = np.asarray(ds["flags"].sel(test_case=test_case, metric=metric).values).astype(int)
    only = ((flags & FLAG_NONFINITE_ABS) != 0) & ((flags & (FLAG_NONFINITE_REF | FLAG_OUTSIDE_VALIDITY)) == 0)
    return int(only.sum())


def covariates(ds: xr.Dataset, usable: np.ndarray, names: Iterable[str]) -> dict[str, np.ndarray]:
    """The sampled uncertain parameters ``names`` restricted to the usable samples."""
    return {n: np.asarray(ds[n].values, dtype=float)[usable] for n in names if n in ds}


# ----- one metric ------------------------------------------------------------------------------
def analyse_metric(y: np.ndarray, eps: float, options: AnalysisOptions | None = None, *,
                   rng_seed: int | None = None, functional: str | None = None) -> Analysis:
    """Everything the study asks of one array d:

    * the deciding functional (``functional``, else ``options.functional``) by ``options.family``
      (family-free, family-averaged or one family), and beside it the same functional by the other
      inference (``options.beside``);
    * the thesis's test: likelihood selection (§4.3), parameter estimation (§4.4) and model
      comparison (§4.5) on the chosen family's θ_l, its posterior predictive check and ε scan.

    A step that raises leaves its result None and its error in ``failures`` (a decision that rests on it
    is then inconclusive); the other steps still run.
    """
    from bayesval.hypothesis import model_comparison
    from bayesval.hypothesis.quadrature import EvidenceSet
    from bayesval.likelihood.ranking import rank_families

    options = options or AnalysisOptions()
    f = options.functional_for(functional)
    evidences = EvidenceSet(y)      # one quadrature per family, shared by every step below
    steps = Steps()
    out = Analysis(functional=str(f), seconds=steps.seconds, failures=steps.failures)
    seeds = np.random.SeedSequence(rng_seed).generate_state(4) if rng_seed is not None else [None] * 4
    kw = {"families": list(options.families)} if options.families else {}
    ranking = steps.run("likelihood", lambda: rank_families(y, by=options.rank_by, **kw))
    out.decisive = steps.run("functional", lambda: _functional(y, f, eps, options.family, options, ranking,
                                                               seeds[1], evidences))
    if options.beside:
        other = "auto" if options.family == "none" else "none"
        res = steps.run("functional", lambda: _functional(y, f, eps, other, options, ranking, seeds[2],
                                                          evidences), failures=(beside_failures := []))
        out.beside = [res] if res is not None else []
        out.failures.update({f"beside ({other})": t for t in beside_failures})
    if options.eps_scan and out.decisive is not None and options.family == "none":
        out.eps_scan = steps.run("eps_scan", lambda: functional_scan(y, f, eps, options))
    if ranking is None:
        return out
    sel = select_likelihood(y, eps, ranking, options, rng_seed, steps, evidences)
    family, pe = sel.family, sel.pe
    out.likelihood, out.ppc = sel.choice, sel.ppc
    mc_kw: dict[str, Any] = {"prior_h0": options.prior_h0, "threshold": options.threshold}
    if options.mc_method:
        mc_kw["method"] = options.mc_method
    if not options.mc_method or options.mc_method == "default":
        mc_kw["evidence"] = evidences.of(family)
    mc = steps.run("model_comparison", lambda: model_comparison(y, family, eps, **mc_kw))
    deviations = tuple(family.prior_deviations()) if options.priors == "default" else ()
    out.thesis = ThesisTest(family=family.name, priors=options.priors, parameter_estimation=pe,
                            model_comparison=mc, location_doc=family.location_doc,
                            prior_deviations=deviations)
    if options.prior_sensitivity and mc is not None:
        kw_ps = {"evidence": evidences.of(family), "prior_h0": options.prior_h0,
                 "threshold": options.threshold}
        out.thesis.prior_sensitivity = steps.run("prior_sensitivity", lambda: prior_sensitivity(
            y, family, eps, **kw_ps), failures=out.side_failures)
    out.figures.density_x, out.figures.density = _fitted_density(y, family, sel.choice.params)
    if pe is not None:
        out.figures.predictive = steps.run(
            "ppc_draws", lambda: add_predictive(pe.idata, y, family, options.n_predictive, rng_seed))
        if out.figures.predictive is not None:
            out.figures.predictive = out.figures.predictive[:N_FIGURE_PREDICTIVE]
        out.figures.theta = np.asarray(pe.idata.posterior["theta"].values, dtype=float).ravel()
        out.idata = pe.idata
    else:
        steps.failures.setdefault("ppc", "ppc failed: no posterior to predict from (parameter estimation "
                                         "failed)")
    if options.eps_scan and mc is not None:
        out.thesis.eps_scan = steps.run("eps_scan", lambda: eps_scan(y, family, eps, pe, options, at_eps=mc,
                                                                     evidence=evidences.of(family)))
    return out


def _functional(y: np.ndarray, f, eps: float, family: str, options: AnalysisOptions, ranking, seed,
                evidences=None):
    """The functional ``f`` of d by one inference: ``"none"`` family-free, ``"auto"`` averaged over the
    best-ranked families, ``"selected"`` the best non-degenerate family of the ranking, or a name."""
    from bayesval.hypothesis.inference import functional_hypothesis
    from bayesval.likelihood.families import get_family

    common = {"hdi_prob": options.hdi_prob, "prior_h0": options.prior_h0, "threshold": options.threshold,
              "random_seed": None if seed is None else int(seed)}
    if family == "auto":
        return functional_hypothesis(y, f, eps, "auto", k=options.top_families, ranking=ranking,
                                     priors=options.priors, evidences=evidences, **common)
    if family == "none":
        return functional_hypothesis(y, f, eps, "none", **common)
    if family == "selected":
        if ranking is None:
            raise ValueError("no likelihood ranking to select a family from")
        family = (ranking.candidates or ranking.ranked)[0].family
    return functional_hypothesis(y, f, eps, get_family(family, priors=options.priors), evidences=evidences,
                                 **common)


def functional_scan(y: np.ndarray, f, eps: float, options: AnalysisOptions) -> EpsScan:
    """The family-free test of the functional at every ε of :func:`eps_grid` (cheap: the binomial
    test and the Bayesian bootstrap need no quadrature)."""
    from bayesval.hypothesis.inference import functional_hypothesis

    grid = eps_grid(eps)
    res = [functional_hypothesis(y, f, e, "none", hdi_prob=options.hdi_prob, prior_h0=options.prior_h0,
                                 threshold=options.threshold, random_seed=0) for e in grid]
    return EpsScan(eps=tuple(grid), log10_bf01=tuple(r.log10_bf01 for r in res),
                   mc_decision=tuple(r.decision_mc for r in res),
                   pe_decision=tuple(r.decision_pe for r in res))


def _fitted_density(y: np.ndarray, family, params: dict) -> tuple[np.ndarray, np.ndarray | None]:
    """The fitted likelihood's pdf on a grid over the data (padded by 5 % of the range)."""
    lo, hi = float(y.min()), float(y.max())
    pad = 0.05 * (hi - lo or 1.0)
    x = np.linspace(max(lo - pad, 0.0), hi + pad, N_DENSITY_POINTS)
    try:
        with np.errstate(all="ignore"):
            return x, np.asarray(family.frozen(params).pdf(x), dtype=float)
    except Exception:  # a pdf that cannot be evaluated: the histogram is drawn without it
        return x, None


def add_predictive(idata, y: np.ndarray, family, n: int, seed: int | None) -> np.ndarray | None:
    """Draw ``n`` posterior predictive datasets of len(y) and add them (with the observed d) to
    ``idata`` as groups ``posterior_predictive`` / ``observed_data`` (variable ``d``)."""
    post = getattr(idata, "posterior", None)
    if post is None or "theta" not in post or n < 1:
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


def eps_grid(eps: float) -> list[float]:
    """The ε values of the scan: :data:`EPS_SCAN_FACTORS` × ε, inside (0, 1), rounded to 6 digits."""
    return sorted({round(min(max(f * eps, 1e-4), 0.999), 6) for f in EPS_SCAN_FACTORS})


def eps_scan(y: np.ndarray, family, eps: float, pe, options: AnalysisOptions, at_eps=None,
             evidence=None) -> EpsScan:
    """The thesis's log10 B01 and both decisions over :func:`eps_grid`.

    The parameter-estimation posterior does not depend on ε (prior U(0, 1)), so its decision at
    each ε follows from the HDI alone (inconclusive where the quadrature failed). Model comparison
    with the default method takes every ε from the dataset's one evidence object
    (:func:`~bayesval.hypothesis.model_comparison_scan`); other methods are recomputed at each ε.
    ``at_eps``: the result already computed at the configured ε, reused so that the scan shows the
    same number as the decision table.
    """
    from bayesval.hypothesis import model_comparison, model_comparison_scan

    grid = eps_grid(eps)
    if options.mc_method in (None, "default"):
        results = model_comparison_scan(y, family, grid, prior_h0=options.prior_h0,
                                        threshold=options.threshold, evidence=evidence)
    else:
        results = [model_comparison(y, family, e, prior_h0=options.prior_h0, threshold=options.threshold,
                                    method=options.mc_method) for e in grid]
    if at_eps is not None:
        results = [at_eps if e == round(eps, 6) else r for e, r in zip(grid, results, strict=True)]
    usable = pe is not None and getattr(pe, "numerical", "ok") != "failed"
    return EpsScan(eps=tuple(grid), log10_bf01=tuple(r.log10_bf01 for r in results),
                   mc_decision=tuple(r.decision for r in results),
                   pe_decision=tuple(rope_decision(pe.hdi, e) if usable else "inconclusive" for e in grid))


def write_inference(idata, path: Path) -> None:
    """Write an InferenceData to netCDF at ``path`` (folders created)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        idata.to_netcdf(str(path))


def _analysis_task(y: np.ndarray, eps: float, options: AnalysisOptions, seed: int | None,
                   functional: str | None, nc_path: Path) -> Analysis:
    """One metric's :func:`analyse_metric`, its InferenceData written to ``nc_path`` (runs in a worker;
    the InferenceData stays behind: the parent reads the path)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        warnings.simplefilter("ignore", RuntimeWarning)
        res = analyse_metric(y, eps, options, rng_seed=seed, functional=functional)
    t = time.perf_counter()
    if res.idata is not None:
        write_inference(res.idata, nc_path)
    res.seconds["inference_io"] = time.perf_counter() - t
    thesis = res.thesis
    for result in (thesis.parameter_estimation, thesis.model_comparison) if thesis else ():
        if result is not None:
            result.idata = None
    res.idata = None
    return res


# ----- two groups: measured runs -----------------------------------------------------------------
def plug_in(f, y: np.ndarray) -> float:
    """The sample value of the group functional ``f`` (mean, median or quantile) of ``y``."""
    return float(np.mean(y)) if f.kind == "mean" else float(np.quantile(y, 0.5 if f.q is None else f.q))


def measured_group(source: str, x_m: np.ndarray, x_a: np.ndarray, f) -> MeasuredGroup:
    """The two groups of one metric and their plug-in relative difference |F̂(A) − F̂(M)| / |F̂(M)|."""
    fm = plug_in(f, x_m)
    r = abs(plug_in(f, x_a) - fm) / abs(fm) if x_a.size and fm != 0 else None
    return MeasuredGroup(source, x_m, x_a, r)


def analyse_two_sample(x_a: np.ndarray, x_m: np.ndarray, eps: float, options: AnalysisOptions | None = None,
                       *, rng_seed: int | None = None, functional: str | None = None) -> Analysis:
    """One metric decided on measured runs (§6.3): H0: |F(A) − F(M)| / |F(M)| ≤ ε by the two-sample
    test (:func:`bayesval.hypothesis.two_sample.two_sample_hypothesis`) of the abstract model's values
    ``x_a`` against the measured ``x_m``, each group's posterior of F by ``options.family``. The
    thesis's test, the likelihood selection and the ε scan are of the paired d and are not made."""
    from bayesval.hypothesis.two_sample import two_sample_hypothesis
    from bayesval.likelihood.families import get_family

    options = options or AnalysisOptions()
    options.check_two_sample(functional)
    f = options.functional_for(functional)
    family = options.family if options.family in ("none", "auto") else get_family(options.family,
                                                                                   priors=options.priors)
    steps = Steps()
    out = Analysis(functional=str(f), seconds=steps.seconds, failures=steps.failures)
    out.decisive = steps.run("functional", lambda: two_sample_hypothesis(
        x_a, x_m, f, eps, family=family, hdi_prob=options.hdi_prob, threshold=options.threshold,
        random_seed=rng_seed, source="abstract model", against_source="measured runs"))
    return out


def _two_sample_task(x_a: np.ndarray, x_m: np.ndarray, eps: float, options: AnalysisOptions, seed: int | None,
                     functional: str | None) -> Analysis:
    """One metric's :func:`analyse_two_sample` (runs in a worker)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        warnings.simplefilter("ignore", RuntimeWarning)
        return analyse_two_sample(x_a, x_m, eps, options, rng_seed=seed, functional=functional)


def measured_notes(measured, uncertain: dict[str, dict]) -> list[str]:
    """What the measured runs' known conditions say beside the study's distributions: how many runs
    give each, their range, and those outside the distribution's support."""
    import scipy.stats

    out = []
    for name, values in measured.conditions.items():
        known = values[np.isfinite(values)]
        if known.size == 0:
            out.append(f"measured runs: {name} not known for any of the {values.size} runs")
            continue
        spec = uncertain[name]
        lo, hi = getattr(scipy.stats, spec["distribution"])(*spec["args"], loc=spec["loc"],
                                                            scale=spec["scale"]).support()
        outside = int(((known < lo) | (known > hi)).sum())
        text = (f"measured runs: {name} known for {known.size} of {values.size} runs, "
                f"{known.min():.4g} to {known.max():.4g}")
        if outside:
            text += (f"; {outside} outside [{lo:g}, {hi:g}], the support of the study's distribution: the "
                     "abstract model's campaign does not reach them")
        out.append(text)
    return out


# ----- the campaign -------------------------------------------------------------------------------
def analyse_campaign(campaign: xr.Dataset, info: StudyInfo, out: Path, *,
                     options: AnalysisOptions | None = None, progress: Progress | None = None,
                     timings: dict[str, float] | None = None, workers: int | None = None,
                     executor: Executor | None = None, measured=None) -> dict[str, TestCaseRecord]:
    """Analyse every (test case, metric) of a campaign and decide per test case and approach.

    The analyses run on ``executor`` if given, else in a local pool of ``workers`` processes
    (``None`` one per core, ``0``/``1`` in this process). ``measured``: the study's
    :class:`~bayesval.campaign.measured.MeasuredRuns`, against which each metric's abstract-model
    values ``x_A`` are tested by :func:`analyse_two_sample` instead of the paired d; the record's ``d``
    is then |x_A − mean(M)| / |mean(M)|, the abstract samples against the measured mean.
    """
    options = options or AnalysisOptions()
    progress = progress or NullProgress()
    timings = timings if timings is not None else {}
    tcs = [str(v) for v in campaign["test_case"].values]
    metrics = [str(v) for v in campaign["metric"].values]
    for tc in info.test_cases:
        if tc not in tcs:
            raise ParameterError("test_case", tc, f"not in the campaign data (has {tcs})",
                                 str(out / "campaign"))
    missing = [m for m in metrics if m not in info.metrics]
    if missing:
        raise ParameterError("metrics", missing, "campaign metrics without a limit eps in the study config",
                             info.source)
    tcs = [tc for tc in tcs if tc in info.test_cases] or tcs
    stage_t = dict.fromkeys(STAGES, 0.0)
    progress.start("analysis", len(tcs) * len(metrics))
    t0 = time.perf_counter()
    cases: dict[str, TestCaseRecord] = {
        tc: TestCaseRecord(tc, info.test_case_descriptions.get(tc, ""), dict(info.test_cases.get(tc, {})), {})
        for tc in tcs}
    seed = int(info.seed) if info.seed is not None else None
    pending = {}
    columns: dict[tuple[str, str], tuple[np.ndarray, np.ndarray]] = {}
    with local_pool(workers, len(tcs) * len(metrics)) if executor is None else nullcontext(executor) as pool:
        for i_tc, tc in enumerate(tcs):
            for i_m, metric in enumerate(metrics):
                eps = info.metrics[metric]
                d, usable, notes = campaign_d(campaign, tc, metric)
                own = info.metric_functionals.get(metric)
                f = options.functional_for(own, info.source)
                group = None
                if measured is not None:
                    options.check_two_sample(own)
                    x_a = np.asarray(campaign["x_A"].sel(test_case=tc, metric=metric).values, dtype=float)
                    x_m = measured.of(metric)
                    with np.errstate(divide="ignore", invalid="ignore"):
                        d = np.abs(x_a - x_m.mean()) / abs(x_m.mean())
                    group = measured_group(str(measured.path.name), x_m, x_a[usable], f)
                    notes = [*notes, *measured_notes(measured, info.uncertain)]
                columns[tc, metric] = (d, usable)
                y = d[usable]
                record = MetricRecord(tc, metric, info.label(metric), eps, DataSummary.of(d, usable),
                                      functional=str(f), rule=options.rule,
                                      notes=[Note(n, "data") for n in notes], d=y,
                                      covariates=covariates(campaign, usable, info.uncertain), measured=group)
                cases[tc].metrics[metric] = record
                if measured is None:
                    record.abstract_failures = abstract_failures(abstract_only_failures(campaign, tc, metric),
                                                                 y.size, f, options.min_samples)
                if record.abstract_failures is not None:
                    record.notes.append(Note(record.abstract_failures.reason, "data", True))
                if y.size < options.min_samples and (record.abstract_failures is None
                                                     or record.abstract_failures.decision != "invalid"):
                    record.exclusion_reason = (f"excluded from the decision: only {y.size} usable samples "
                                               f"(< {options.min_samples})")
                    progress.advance("analysis", 1, f"{tc} {metric}")
                    continue
                if y.size < options.min_samples:      # too few d to test, but the failures decide
                    record.included = True
                    progress.advance("analysis", 1, f"{tc} {metric}")
                    continue
                ma_seed = None if seed is None else seed + 1000 * i_tc + i_m
                rel = Path("inference") / tc / f"{metric}.nc"
                if group is not None:
                    job = pool.submit(_two_sample_task, group.abstract, group.measured, eps, options, ma_seed,
                                      own)
                else:
                    job = pool.submit(_analysis_task, y, eps, options, ma_seed, own, out / rel)
                pending[job] = (record, rel)
        for future in as_completed(pending):
            record, rel = pending[future]
            res = future.result()
            fill_record(record, res, options)
            for k, v in res.seconds.items():
                stage_t[k] = stage_t.get(k, 0.0) + v
            if res.thesis is not None and res.thesis.parameter_estimation is not None:
                record.inference_data = rel.as_posix()
            progress.advance("analysis", 1, f"{record.test_case} {record.metric}")
    timings["analysis"] = time.perf_counter() - t0
    timings.update({f"analysis.{k}": v for k, v in stage_t.items()})
    progress.finish("analysis", timings["analysis"])
    t_joint = time.perf_counter()
    for i_tc, case in enumerate(cases.values()):
        decide_test_case(case)
        joint_of_case(case, {m: columns[case.name, m] for m in case.metrics}, options,
                      None if seed is None else seed + 1000 * i_tc + 999)
    timings["analysis.joint"] = time.perf_counter() - t_joint
    return cases


def joint_of_case(case: TestCaseRecord, columns: dict[str, tuple[np.ndarray, np.ndarray]],
                  options: AnalysisOptions, seed: int | None) -> None:
    """P(every included metric's H0 | d) of one test case (:mod:`bayesval.hypothesis.joint`), on the
    samples usable in all of them, each metric with its own functional and ε; the reason where none."""
    included = [m for m in case.metrics.values() if m.included]
    if any(m.measured is not None for m in included):
        case.joint_reason = ("decided on measured runs: the joint test needs the metrics of the same runs "
                             "on both sides (paired samples)")
        return
    if len(included) < 2:
        case.joint_reason = f"{len(included)} metric(s) in the decision: nothing to join"
        return
    if any(parse_functional(m.functional).kind == "location" for m in included):
        case.joint_reason = "the deciding functional is θ_l of a family; the joint test is family-free"
        return
    usable = np.logical_and.reduce([columns[m.metric][1] for m in included])
    y = np.column_stack([columns[m.metric][0][usable] for m in included])
    try:
        case.joint = joint_hypothesis(y, [m.functional for m in included], [m.eps for m in included],
                                      names=[m.metric for m in included], threshold=options.threshold,
                                      random_seed=seed, source=f"test case {case.name}")
    except ParameterError as exc:
        case.joint_reason = exc.reason
