"""The validation study end to end (thesis chapter 5, Fig. 4.1).

study config → Monte Carlo campaign (relative differences d per sample, test case and metric, §4.2)
→ per test case and metric: likelihood selection (§4.3), parameter estimation (§4.4), model
comparison (§4.5), posterior predictive checks (§2.1.5) → per-metric decisions → a final decision per
test case and approach (§5.4.2.3) → records → ``results.json`` and ``report.html``.

This package is the only one that knows both the vehicles (through the campaign) and the statistics;
the report receives the records and the nominal runs.
"""

from __future__ import annotations

import platform
import time
from concurrent.futures import Executor
from pathlib import Path
from typing import Any

import numpy as np

from bayesval.errors import ParameterError
from bayesval.parallel import local_pool, resolve_workers
from bayesval.progress import NullProgress, Progress
from bayesval.study.analyse import analyse_campaign
from bayesval.study.options import AnalysisOptions
from bayesval.study.records import CalibrationRecord, StudyInfo, StudyResult
from bayesval.study.results_json import write_results


def versions() -> dict[str, str]:
    """Versions of bayesval, Python and the numerical stack."""
    import importlib.metadata as md

    import bayesval

    out = {"bayesval": bayesval.__version__, "python": platform.python_version()}
    for pkg in ("numpy", "scipy", "xarray", "pymc", "pytensor", "arviz", "nutpie", "numba", "dask",
                "matplotlib"):
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            pass
    return out


def preload_analysis() -> None:
    """Import what the analyses and figures need (the hypothesis tests with ArviZ, the likelihood
    families, matplotlib): this process needs ArviZ to read the workers' results anyway, and workers
    forked afterwards inherit the modules instead of importing them each."""
    import arviz  # noqa: F401

    import bayesval.hypothesis  # noqa: F401
    import bayesval.likelihood.families  # noqa: F401
    import bayesval.likelihood.ranking  # noqa: F401
    import bayesval.report.figures  # noqa: F401


def outside_validity(campaign) -> dict[str, int] | None:
    """Samples whose reference run left the model's validity envelope, per condition (None for a
    reference model that does not report it)."""
    from bayesval.vehicles.reference.validity import counts

    if "validity_reference" not in campaign:
        return None
    return {k: v for k, v in counts(campaign["validity_reference"].values).items() if v}


def nominal_runs(study: Any, campaign_dir: Path, test_cases) -> dict[str, Any]:
    """Nominal-run time series ``{"reference": ds, "<TC>": ds, ...}`` for the report.

    Read from the campaign's stored nominal run; if it is not there (a campaign that kept no time
    series), simulated here — one reference run and one abstract run per test case.
    """
    from bayesval.campaign import load_timeseries

    try:
        runs = {"reference": load_timeseries(campaign_dir, "reference", nominal=True)}
        runs.update({tc: load_timeseries(campaign_dir, tc, nominal=True) for tc in test_cases})
        return runs
    except Exception:  # not stored: simulate the nominal run now (cheap: one sample)
        from bayesval.campaign.runner import run_nominal

        res = run_nominal(study)
        return {k: v.isel(sample=0) for k, v in res.timeseries.items()}


#: folder of the calibration's own files inside the study's output folder
CALIBRATION_DIR = "calibration"


def calibrate_study(study: Any, out_dir: str | Path, *, progress: Progress | None = None) -> tuple[Any, Any]:
    """Calibrate ``study``'s abstract model against its reference (its ``[calibration]`` table,
    ``docs/calibration.md``) and write the calibration's files to ``out_dir/calibration``. Returns the
    calibrated study (posterior means in ``[vehicle]``) and the :class:`CalibrationResult`, its
    ``timings["stage"]`` the stage's wall time with the files.

    A calibration whose sampler did not converge never becomes the study's model: its files are
    written (without ``calibrated.toml``) and :class:`bayesval.calibration.CalibrationError` is raised."""
    from bayesval.calibration import calibrate, write_calibration

    progress = progress or NullProgress()
    t = time.perf_counter()
    result = calibrate(study, progress=progress)  # reports its own steps (reference, fit, draws)
    folder = Path(out_dir) / CALIBRATION_DIR
    t_files = time.perf_counter()
    progress.start("calibration output", None)
    write_calibration(result, folder)
    progress.finish("calibration output", time.perf_counter() - t_files)
    calibrated = result.calibrated_study() if result.converged else None
    result.timings["stage"] = time.perf_counter() - t
    if calibrated is None:
        from bayesval.calibration import CalibrationError

        raise CalibrationError(
            f"the calibration of {study.name} did not converge (" + "; ".join(result.rhat_failures())
            + f"): its posterior means are not a calibrated model, so nothing was validated; see "
            f"{folder / 'calibration.html'} and tie or drop the parameters it names in [calibration] params")
    return calibrated, result


def run_study(
    study: Any = None,
    out_dir: str | Path = "bayesval-out",
    *,
    samples: int | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    options: AnalysisOptions | None = None,
    progress: Progress | None = None,
    report: bool = True,
    analysis_workers: int | None = None,
    calibration: Any = None,
    validity_domain: bool = False,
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
    progress:
        Told of the stages ``campaign``, ``analysis`` and ``report`` (:mod:`bayesval.progress`).
    options:
        The statistics (None: the study file's ``[analysis]`` section, else the defaults).
    analysis_workers:
        Processes for the per-metric analyses and the report's figures (:mod:`bayesval.parallel`;
        ``None``: one per core, ``0``/``1``: in this process). The numbers do not depend on it.
    calibration:
        The :class:`bayesval.calibration.CalibrationResult` ``study`` was calibrated by
        (:func:`calibrate_study`): recorded in ``results.json`` and the report, and its stage time
        counted as ``calibration`` in the timings and the total.
    validity_domain:
        Also find, by root finding on the models, the intervals of the (one) uncertain parameter where
        d ≤ ε per test case and metric (:mod:`bayesval.study.validity_domain`; about 3 s for the
        default study, timed as ``validity_domain``); with several uncertain parameters, the valid
        shares of a Gaussian-process metamodel (:mod:`bayesval.study.validity_metamodel`).
    """
    from bayesval.campaign import load_study, recorded, run_campaign

    if not (options is None or isinstance(options, AnalysisOptions)):
        raise ParameterError("options", type(options).__name__, "must be a bayesval.study.AnalysisOptions")
    progress = progress or NullProgress()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    started = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    timings: dict[str, float] = {}
    record = None
    if calibration is not None:
        record = CalibrationRecord.of(calibration, output=CALIBRATION_DIR)
        timings["calibration"] = float(calibration.timings.get("stage", calibration.seconds))

    t = time.perf_counter()
    if study is None or isinstance(study, str | Path):
        study = load_study(study)
    options = AnalysisOptions.from_study(study) if options is None else options
    info = StudyInfo.from_study(study)
    timings["config"] = time.perf_counter() - t

    t = time.perf_counter()
    campaign = run_campaign(study, out / "campaign", samples=samples, workers=workers, scheduler=scheduler,
                            resume=resume, progress=progress)
    timings["campaign"] = time.perf_counter() - t

    n_tasks = len(info.test_cases) * len(info.metrics)
    n_workers = resolve_workers(analysis_workers, n_tasks)
    t = time.perf_counter()
    preload_analysis()  # imported once here, inherited by forked workers
    with local_pool(n_workers, n_tasks) as pool:
        timings["analysis_start"] = time.perf_counter() - t  # imports and worker start-up
        cases = analyse_campaign(campaign, info, out, options=options, progress=progress, timings=timings,
                                 executor=pool, measured=getattr(study, "measured_runs", None))
        if validity_domain:
            from bayesval.study.validity_domain import study_validity_domain

            t_vd = time.perf_counter()
            progress.start("validity domain", None)
            for name, domain in study_validity_domain(study).items():
                cases[name].validity_domain = domain
            timings["validity_domain"] = time.perf_counter() - t_vd
            progress.finish("validity domain", timings["validity_domain"])
        result = StudyResult(
            info=info,
            test_cases=cases,
            options=options.to_dict(),
            timings=timings,
            samples={n: np.asarray(campaign[n].values, dtype=float) for n in info.uncertain if n in campaign},
            outside_validity=outside_validity(campaign),
            outside_validity_handling=study.spec.differences.outside_validity,
            resampled=recorded.resampled_note(campaign),
            calibration=record,
            out_dir=out,
            metadata={
                "started": started,
                "versions": versions(),
                "seed": info.seed,
                "samples": int(campaign.sizes.get("sample", 0)),
                "config_hash": info.config_hash,
                "workers": workers,
                "scheduler": scheduler,
                "resume": resume,
                "analysis_workers": n_workers,
                "platform": platform.platform(),
            },
        )
        if report:
            write_outputs(result, study, progress=progress, executor=pool)
    result.timings["total"] = time.perf_counter() - t_start + timings.get("calibration", 0.0)
    if result.results_path is not None:  # rewrite with the final total
        write_results(result, result.results_path)
    return result


def write_outputs(result: StudyResult, study: Any, progress: Progress | None = None,
                  executor: Executor | None = None) -> None:
    """Write ``results.json`` and ``report.html`` into the study's output folder (the report's
    figures rendered on ``executor`` if given)."""
    from bayesval.report.html import write_report

    progress = progress or NullProgress()
    progress.start("report", None)
    t = time.perf_counter()
    result.results_path = result.out_dir / "results.json"
    write_results(result, result.results_path)
    timings: dict[str, float] = {}
    t_runs = time.perf_counter()
    try:
        runs, runs_error = nominal_runs(study, result.out_dir / "campaign", result.test_cases), None
    except Exception as exc:  # the report still renders; the reason is shown
        runs, runs_error = {}, f"nominal-run time series unavailable: {type(exc).__name__}: {exc}"
    timings["nominal_run"] = time.perf_counter() - t_runs
    result.report_path = write_report(result, result.out_dir / "report.html", runs=runs,
                                      runs_error=runs_error, timings=timings, executor=executor)
    result.timings["report"] = time.perf_counter() - t
    result.timings.update({f"report.{k}": v for k, v in timings.items()})
    progress.finish("report", result.timings["report"])
