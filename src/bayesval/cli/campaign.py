"""`bayesval campaign`: run a study's Monte Carlo campaign and summarise d per test case and metric."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
import xarray as xr
from rich.table import Table

from bayesval.cli._app import command, stdout_console
from bayesval.cli.options import Resume, Samples, Scheduler, ShowProgress, Workers, out_folder
from bayesval.progress import reporting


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


@command("campaign")
def campaign(
    out: Annotated[Path, out_folder("Output folder (chunks, manifest, time series).")],
    study: Annotated[
        Path | None, typer.Argument(help="Study TOML file (default: the packaged thesis study).")
    ] = None,
    samples: Samples = None,
    workers: Workers = None,
    scheduler: Scheduler = None,
    resume: Resume = False,
    chunk_size: Annotated[
        int | None, typer.Option("--chunk-size", help="Samples per task (default: the study's).")
    ] = None,
    threads: Annotated[
        bool, typer.Option("--threads", help="Local workers as threads, not processes.")
    ] = False,
    progress: ShowProgress = True,
) -> None:
    """Monte Carlo campaign (thesis §4.2, §5.2): reference, then every test case's abstract model;
    stores x_I, x_A and d = |x_A − x_I|/|x_I| per sample, test case and metric in --out."""
    from bayesval.campaign import run_campaign

    with reporting(progress, warnings=True) as bars:
        ds = run_campaign(study, out, samples=samples, workers=workers, scheduler=scheduler, resume=resume,
                          progress=bars, chunk_size=chunk_size, processes=not threads)
    console = stdout_console(120)
    for table in summary_tables(ds):
        console.print(table)
    console.print(f"{ds.sizes['sample']} samples × {ds.sizes['test_case']} test cases stored in {out}",
                  markup=False, highlight=False)
