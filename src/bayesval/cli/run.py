"""`bayesval run STUDY.toml --out DIR`: the whole validation study, with stage-by-stage progress,
the decision tables at the end and the path of the HTML report."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer

from bayesval.cli._app import command, stdout_console
from bayesval.cli.options import (
    AnalysisWorkers,
    Coverage,
    Functional,
    McMethod,
    Priors,
    PriorSensitivity,
    Resume,
    Samples,
    Scheduler,
    SelectLikelihood,
    ShowProgress,
    StudyFamily,
    Thesis,
    Workers,
    analysis_options,
    out_folder,
)
from bayesval.progress import reporting


def print_results(result, console) -> None:
    """The verdict table per test case, the summary, the wall times and the output paths."""
    from bayesval.report import tables

    for case in result.test_cases.values():
        console.print(tables.to_rich(tables.verdict_table(case)))
        by_manoeuvre = tables.manoeuvre_table(case)
        if by_manoeuvre.rows:
            console.print(tables.to_rich(by_manoeuvre))
    summary = tables.summary_table(result)
    console.print(tables.to_rich(summary))
    for line in summary.footer or []:
        console.print(line, markup=False, highlight=False)
    wall = result.timings
    shown = [k for k in ("calibration", "campaign", "analysis", "report", "total") if k in wall]
    stages = ", ".join(f"{k} {wall[k]:.1f} s" for k in shown)
    console.print(f"[dim]wall time: {stages}[/]")
    if result.report_path:
        console.print(f"Report: [bold]{result.report_path.resolve()}[/]", highlight=False)
        console.print(f"Results: {Path(result.results_path).resolve()}", markup=False, highlight=False)


def run_and_print(study, out: Path, *, options, progress: bool, started: float | None = None,
                  **run_kwargs) -> None:
    """:func:`bayesval.study.run_study` with progress bars on stderr, then :func:`print_results`
    (``started``: the ``time.perf_counter()`` the command began at, if earlier work counts)."""
    from bayesval.study import run_study

    t0 = time.perf_counter() if started is None else started
    with reporting(progress, warnings=True) as bars:
        result = run_study(study, out, options=options, progress=bars, **run_kwargs)
    console = stdout_console(140)
    print_results(result, console)
    console.print(f"[dim]done in {time.perf_counter() - t0:.1f} s[/]")


@command("run")
def run(
    study: Annotated[Path, typer.Argument(exists=True, dir_okay=False, help="Study config (TOML).")],
    out: Annotated[Path, out_folder("Output folder (campaign data, results.json, report.html).")],
    samples: Samples = None,
    workers: Workers = None,
    scheduler: Scheduler = None,
    resume: Resume = False,
    include_biased: Annotated[bool, typer.Option(
        "--include-biased", help="Keep metrics with a biased statistical model in the decision.")] = False,
    mc_method: McMethod = None,
    draws: Annotated[int | None, typer.Option(
        "--draws", min=50, help="NUTS draws per chain (default 1000).")] = None,
    tune: Annotated[int | None, typer.Option(
        "--tune", min=50, help="NUTS tuning steps per chain (default 1000).")] = None,
    select: SelectLikelihood = None,
    functional: Functional = None,
    coverage: Coverage = None,
    family: StudyFamily = None,
    priors: Priors = None,
    thesis: Thesis = False,
    prior_sensitivity: PriorSensitivity = False,
    analysis_workers: AnalysisWorkers = None,
    progress: ShowProgress = True,
    validity_domain: Annotated[bool, typer.Option(
        "--validity-domain", help="Also where d <= eps, per test case and metric: with one uncertain "
        "parameter its intervals by root finding on the models; with several the valid shares by a "
        "Gaussian-process metamodel.")] = False,
) -> None:
    """Run a validation study end to end: campaign, likelihoods, hypothesis tests, report."""
    from bayesval.campaign import load_study

    loaded = load_study(study)
    options = analysis_options(loaded, thesis=thesis, exclude_biased=not include_biased,
                               mc_method=mc_method, draws=draws, tune=tune, select=select,
                               functional=functional, coverage=coverage, family=family, priors=priors,
                               prior_sensitivity=prior_sensitivity or None)   # else the study file's
    run_and_print(loaded, out, options=options, progress=progress, samples=samples, workers=workers,
                  scheduler=scheduler, resume=resume, analysis_workers=analysis_workers,
                  validity_domain=validity_domain)
