"""`bayesval run` and `bayesval demo`: the whole validation study, with stage-by-stage progress,
the decision tables at the end and the path of the HTML report."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from bayesval.cli._app import app
from bayesval.errors import BayesvalError

#: options shared by ``run`` and ``demo``
SelectOption = Annotated[
    str,
    typer.Option(
        "--select-likelihood",
        help="ppc: the best-ranked family whose posterior predictive check passes; "
        "rank: the best by SSE, as the thesis.",
    ),
]
AnalysisWorkersOption = Annotated[
    int | None,
    typer.Option(
        "--analysis-workers",
        "-j",
        min=0,
        help="Processes for the analyses and figures (default: one per core; 0: in this process).",
    ),
]

console = Console()
if not console.is_terminal:  # files and pipes: wide enough for the decision tables
    console.width = max(console.width, 140)


class RichStageProgress:
    """Renders the study's stages (campaign, analysis, report) as rich progress bars."""

    def __init__(self, con: Console) -> None:
        self.console = con
        self._bar: Progress | None = None
        self._task = None

    def start(self, stage: str, total: int | None = None) -> None:
        if stage == "campaign":  # the campaign draws its own bar
            self.console.print(f"[bold]▶ campaign[/] ({total} samples)")
            return
        self._bar = Progress(
            TextColumn("[bold]▶ {task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("{task.fields[note]}"),
            TimeElapsedColumn(),
            console=self.console,
            transient=False,
        )
        self._bar.start()
        self._task = self._bar.add_task(stage, total=total, note="")

    def advance(self, stage: str, n: int = 1, note: str = "") -> None:
        if self._bar is not None:
            self._bar.update(self._task, advance=n, note=note)

    def finish(self, stage: str, seconds: float) -> None:
        if self._bar is not None:
            self._bar.stop()
            self._bar = None
        self.console.print(f"[green]✓[/] {stage} [dim]{seconds:.1f} s[/]")


def _print_results(result) -> None:
    from bayesval.report import tables

    for case in result.test_cases.values():
        console.print(tables.to_rich(tables.pe_decision_table(case)))
        console.print(tables.to_rich(tables.mc_decision_table(case)))
    console.print(tables.to_rich(tables.summary_table(result)))
    wall = result.timings
    stages = ", ".join(f"{k} {wall[k]:.1f} s" for k in ("campaign", "analysis", "report", "total")
                       if k in wall)
    console.print(f"[dim]wall time: {stages}[/]")
    if result.report_path:
        console.print(f"Report: [bold]{result.report_path.resolve()}[/]")
        console.print(f"Results: {Path(result.results_path).resolve()}")


def _run(
    study,
    out: Path,
    *,
    samples,
    workers,
    scheduler,
    resume,
    include_biased: bool,
    mc_method: str | None,
    draws: int | None = None,
    tune: int | None = None,
    select: str = "ppc",
    analysis_workers: int | None = None,
) -> None:
    from bayesval.study import AnalysisOptions, run_study

    t0 = time.perf_counter()
    try:
        opts = AnalysisOptions(
            exclude_biased=not include_biased, mc_method=mc_method, draws=draws, tune=tune, select=select
        )
        result = run_study(
            study,
            out,
            samples=samples,
            workers=workers,
            scheduler=scheduler,
            resume=resume,
            options=opts,
            progress=RichStageProgress(console),
            campaign_progress=True,
            analysis_workers=analysis_workers,
        )
    except BayesvalError as exc:
        console.print(f"[red]error:[/] {exc}")
        raise typer.Exit(2) from None
    _print_results(result)
    console.print(f"[dim]done in {time.perf_counter() - t0:.1f} s[/]")


@app.command("run")
def run_command(
    study: Path = typer.Argument(..., exists=True, dir_okay=False, help="Study config (TOML)."),  # noqa: B008
    out: Path = typer.Option(  # noqa: B008
        ..., "--out", "-o", help="Output folder (campaign data, results.json, report.html)."
    ),
    samples: int | None = typer.Option(
        None, "--samples", "-n", min=1, help="Override the number of samples."
    ),
    workers: int | None = typer.Option(
        None, "--workers", "-w", min=0, help="Local Dask workers (0: run in this process)."
    ),
    scheduler: str | None = typer.Option(
        None, "--scheduler", help="Existing Dask scheduler, tcp://HOST:PORT."
    ),
    resume: bool = typer.Option(False, "--resume", help="Finish an interrupted campaign in OUT."),
    include_biased: bool = typer.Option(
        False, "--include-biased", help="Keep metrics with a biased statistical model in the decision."
    ),
    mc_method: str | None = typer.Option(
        None, "--mc-method", help="Model-comparison method: default (exact) or model-index."
    ),
    draws: int | None = typer.Option(None, "--draws", min=50, help="NUTS draws per chain (default 1000)."),
    tune: int | None = typer.Option(
        None, "--tune", min=50, help="NUTS tuning steps per chain (default 1000)."
    ),
    select: SelectOption = "ppc",
    analysis_workers: AnalysisWorkersOption = None,
) -> None:
    """Run a validation study end to end: campaign, likelihoods, hypothesis tests, report."""
    _run(
        study,
        out,
        samples=samples,
        workers=workers,
        scheduler=scheduler,
        resume=resume,
        include_biased=include_biased,
        mc_method=mc_method,
        draws=draws,
        tune=tune,
        select=select,
        analysis_workers=analysis_workers,
    )


@app.command("demo")
def demo_command(
    out: Path = typer.Option("bayesval-demo", "--out", "-o", help="Output folder."),  # noqa: B008
    samples: int | None = typer.Option(
        None, "--samples", "-n", min=1, help="Number of samples (default: the study's 1000)."
    ),
    workers: int | None = typer.Option(None, "--workers", "-w", min=0, help="Local Dask workers."),
    select: SelectOption = "ppc",
    analysis_workers: AnalysisWorkersOption = None,
) -> None:
    """The thesis study (90° turn, TC1–TC3, Table 5.4 limits) end to end, with its HTML report.

    Re-running into the same folder reuses the campaign there if this version of the models
    computed it; otherwise the campaign is run again."""
    resume = _same_campaign(out / "campaign")
    _run(
        None,
        out,
        samples=samples,
        workers=workers,
        scheduler=None,
        resume=resume,
        include_biased=False,
        mc_method=None,
        select=select,
        analysis_workers=analysis_workers,
    )


def _same_campaign(folder: Path) -> bool:
    """Whether ``folder`` holds a campaign of the built-in study by this version of the models."""
    from bayesval.campaign import load_study

    manifest = folder / "manifest.json"
    if not manifest.exists():
        return False
    try:
        stored = json.loads(manifest.read_text()).get("fingerprint")
    except (OSError, ValueError):
        stored = None
    if stored == load_study(None).fingerprint():
        return True
    # keep it (nothing computed is deleted) and start afresh beside it
    aside = folder.with_name(f"{folder.name}.stale-{time.strftime('%Y%m%d-%H%M%S')}")
    folder.rename(aside)
    console.print(
        f"[yellow]{folder} held a campaign of other settings or another version of the models; "
        f"moved to {aside.name}, running the campaign again[/]"
    )
    return False
