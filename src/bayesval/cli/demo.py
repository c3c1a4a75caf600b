"""`bayesval demo`: the packaged 90° turn study end to end — its abstract model calibrated first, then
validated — with its HTML report; `--thesis`: the thesis's own study (Table 5.1/5.2), uncalibrated."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from bayesval.cli._app import command
from bayesval.cli.options import (
    AnalysisWorkers,
    Coverage,
    DemoThesis,
    Functional,
    Priors,
    Samples,
    SelectLikelihood,
    ShowProgress,
    StudyFamily,
    Workers,
    analysis_options,
    out_folder,
)

#: exit code of a demo whose calibration did not converge (as `bayesval calibrate`'s)
EXIT_NOT_CONVERGED = 1


@command("demo")
def demo(
    out: Annotated[Path, out_folder("Output folder.")] = Path("bayesval-demo"),
    samples: Samples = None,
    workers: Workers = None,
    select: SelectLikelihood = None,
    functional: Functional = None,
    coverage: Coverage = None,
    family: StudyFamily = None,
    priors: Priors = None,
    thesis: DemoThesis = False,
    analysis_workers: AnalysisWorkers = None,
    progress: ShowProgress = True,
) -> None:
    """The 90° turn (payload U(0, 1), Table 5.4 limits) end to end, with its HTML report: the abstract
    model is first calibrated against the reference on a step and a ramp steer (never on the turn;
    OUT/calibration/), then TC1 = calibrated, TC2/TC3 = its Ccy11 doubled/halved and thesis-table-5.1
    = the thesis's literal values are validated. A calibration that does not converge stops the demo
    (exit code 1). --thesis: the thesis's own study, uncalibrated.

    Re-running into the same folder reuses the campaign there if this version of the models
    computed it with the same parameters (with --samples: that many samples); otherwise the campaign is
    run again."""
    from bayesval.calibration import CalibrationError
    from bayesval.campaign import load_study, packaged_study
    from bayesval.campaign.config import CALIBRATED_STUDY
    from bayesval.cli.errors import describe, print_error
    from bayesval.cli.run import run_and_print
    from bayesval.progress import reporting
    from bayesval.study import calibrate_study

    started = time.perf_counter()
    study = load_study(None) if thesis else packaged_study(CALIBRATED_STUDY)
    # checked before anything is computed or moved
    options = analysis_options(study, thesis=thesis, select=select, functional=functional, coverage=coverage,
                               family=family, priors=priors)
    calibration = None
    if not thesis:
        try:
            with reporting(progress, warnings=True) as bars:
                study, calibration = calibrate_study(study, out, progress=bars)
        except CalibrationError as exc:
            print_error(describe(exc))
            raise typer.Exit(EXIT_NOT_CONVERGED) from None
    resume = _same_campaign(out / "campaign", samples, study)
    run_and_print(study, out, options=options, progress=progress, samples=samples, workers=workers,
                  resume=resume, analysis_workers=analysis_workers, calibration=calibration, started=started)


def _same_campaign(folder: Path, samples: int | None = None, study=None) -> bool:
    """Whether ``folder`` holds a campaign of ``study`` (default: the built-in study) by this version
    of the models (and of ``samples`` samples, if given); if it holds another, it is moved aside, never
    deleted."""
    from bayesval.campaign import load_study

    manifest = folder / "manifest.json"
    if not manifest.exists():
        return False
    try:
        stored = json.loads(manifest.read_text())
    except (OSError, ValueError):
        stored = {}
    stored = stored if isinstance(stored, dict) else {}
    study = load_study(None) if study is None else study
    same_models = stored.get("fingerprint") == study.fingerprint()
    if same_models and samples in (None, stored.get("n_samples")):
        return True
    aside = folder.with_name(f"{folder.name}.stale-{time.strftime('%Y%m%d-%H%M%S')}")
    folder.rename(aside)
    Console(stderr=True).print(
        f"{folder} held a campaign of other settings or another version of the models; "
        f"moved to {aside.name}, running the campaign again", style="yellow", markup=False, highlight=False
    )
    return False
