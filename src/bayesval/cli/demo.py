"""`bayesval demo`: the packaged thesis study end to end, with its HTML report."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Annotated

from rich.console import Console

from bayesval.cli._app import command
from bayesval.cli.options import (
    AnalysisWorkers,
    Coverage,
    Functional,
    Priors,
    Samples,
    SelectLikelihood,
    ShowProgress,
    StudyFamily,
    Thesis,
    Workers,
    analysis_options,
    out_folder,
)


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
    thesis: Thesis = False,
    analysis_workers: AnalysisWorkers = None,
    progress: ShowProgress = True,
) -> None:
    """The thesis study (90° turn, TC1–TC3, Table 5.4 limits) end to end, with its HTML report.

    Re-running into the same folder reuses the campaign there if this version of the models
    computed it (with --samples: that many samples); otherwise the campaign is run again."""
    from bayesval.campaign import load_study
    from bayesval.cli.run import run_and_print

    study = load_study(None)
    # checked before anything is computed or moved
    options = analysis_options(study, thesis=thesis, select=select, functional=functional, coverage=coverage,
                               family=family, priors=priors)
    resume = _same_campaign(out / "campaign", samples)
    run_and_print(study, out, options=options, progress=progress, samples=samples, workers=workers,
                  resume=resume, analysis_workers=analysis_workers)


def _same_campaign(folder: Path, samples: int | None = None) -> bool:
    """Whether ``folder`` holds a campaign of the built-in study by this version of the models (and
    of ``samples`` samples, if given); if it holds another, it is moved aside, never deleted."""
    from bayesval.campaign import load_study

    manifest = folder / "manifest.json"
    if not manifest.exists():
        return False
    try:
        stored = json.loads(manifest.read_text())
    except (OSError, ValueError):
        stored = {}
    stored = stored if isinstance(stored, dict) else {}
    same_models = stored.get("fingerprint") == load_study(None).fingerprint()
    if same_models and samples in (None, stored.get("n_samples")):
        return True
    aside = folder.with_name(f"{folder.name}.stale-{time.strftime('%Y%m%d-%H%M%S')}")
    folder.rename(aside)
    Console(stderr=True).print(
        f"{folder} held a campaign of other settings or another version of the models; "
        f"moved to {aside.name}, running the campaign again", style="yellow", markup=False, highlight=False
    )
    return False
