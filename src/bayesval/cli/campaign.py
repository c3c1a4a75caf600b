"""`bayesval campaign`: run a study's Monte Carlo campaign and summarise d per test case and metric."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
import xarray as xr
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from bayesval.cli._app import app
from bayesval.errors import BayesvalError


def summary_tables(ds: xr.Dataset) -> list[Table]:
    """One rich table per test case: ε and d over the included samples (mean, sd, min, max) in %,
    with the counts of included, excluded (non-finite), d > 1 and absolute-fallback samples."""
    from bayesval.campaign.differences import summarise

    s = summarise(ds["d"], ds["flags"])
    tables = []
    for tc in ds["test_case"].values:
        t = Table(
            title=f"{ds.attrs.get('study_name', 'campaign')} — {tc}: relative difference d [%]",
            title_justify="left",
        )
        for col in ("metric", "eps", "mean", "sd", "min", "max", "n", "excluded", "d>1", "abs"):
            t.add_column(col, justify="left" if col == "metric" else "right", no_wrap=col == "metric")
        for m in ds["metric"].values:
            row = s.sel(test_case=tc, metric=m)
            eps = float(ds["epsilon"].sel(metric=m)) if "epsilon" in ds else float("nan")
            pct = [f"{100 * float(row[k]):.3g}" for k in ("mean", "sd", "min", "max")]
            t.add_row(
                str(m),
                f"{100 * eps:g}",
                *pct,
                str(int(row["n"])),
                str(int(row["excluded"])),
                str(int(row["above_one"])),
                str(int(row["absolute"])),
            )
        tables.append(t)
    return tables


@app.command("campaign")
def campaign(
    study: Annotated[
        Path | None, typer.Argument(help="study TOML file (default: the packaged thesis study)")
    ] = None,
    out: Annotated[Path, typer.Option("--out", help="output folder (chunks, manifest, time series)")] = ...,
    samples: Annotated[
        int | None, typer.Option("--samples", help="Monte Carlo samples (overrides the study)")
    ] = None,
    workers: Annotated[
        int | None,
        typer.Option("--workers", help="local Dask worker processes (default: none, run in this process)"),
    ] = None,
    scheduler: Annotated[
        str | None, typer.Option("--scheduler", help="existing Dask scheduler, tcp://HOST:PORT")
    ] = None,
    resume: Annotated[
        bool, typer.Option("--resume", help="continue an interrupted campaign in --out")
    ] = False,
    chunk_size: Annotated[
        int | None, typer.Option("--chunk-size", help="samples per task (default: the study's)")
    ] = None,
    threads: Annotated[
        bool, typer.Option("--threads", help="local workers as threads, not processes")
    ] = False,
    progress: Annotated[bool, typer.Option("--progress/--no-progress", help="show the progress bar")] = True,
) -> None:
    """Monte Carlo campaign (thesis §4.2, §5.2): reference, then every test case's abstract model;
    stores x_I, x_A and d = |x_A − x_I|/|x_I| per sample, test case and metric in --out."""
    from bayesval.campaign import run_campaign

    console = Console()
    if not console.is_terminal:  # files and pipes: wide enough for full metric names
        console.width = max(console.width, 120)
    try:
        ds = run_campaign(
            study,
            out,
            samples=samples,
            workers=workers,
            scheduler=scheduler,
            resume=resume,
            progress=progress,
            chunk_size=chunk_size,
            processes=not threads,
        )
    except BayesvalError as exc:
        Console(stderr=True).print(f"[red]error:[/red] {escape(str(exc))}", highlight=False)
        raise typer.Exit(2) from None
    for table in summary_tables(ds):
        console.print(table)
    console.print(f"{ds.sizes['sample']} samples × {ds.sizes['test_case']} test cases stored in {out}")
