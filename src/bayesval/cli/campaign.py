"""`bayesval campaign`: run a study's Monte Carlo campaign and summarise d per test case and metric."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import typer
import xarray as xr
from rich.markup import escape
from rich.table import Table

from bayesval.cli._app import command, stdout_console
from bayesval.cli.options import Resume, Samples, Scheduler, ShowProgress, Workers, out_folder
from bayesval.progress import reporting


def validity_table(ds: xr.Dataset) -> Table:
    """Samples whose reference run left its model's validity envelope, per condition, with the first
    time any of them met it, and whether the study excludes them from d or keeps them."""
    from bayesval.campaign.differences import FLAG_OUTSIDE_VALIDITY, FLAG_OUTSIDE_VALIDITY_KEPT
    from bayesval.vehicles.reference.validity import CONDITIONS, counts

    flags = np.asarray(ds["validity_reference"].values).astype(np.int64)
    time = np.asarray(ds["validity_time_reference"].values, float)
    d_flags = np.asarray(ds["flags"].values).astype(np.int64)
    treatment = ("kept in d" if (d_flags & FLAG_OUTSIDE_VALIDITY_KEPT).any() else
                 "excluded from d" if (d_flags & FLAG_OUTSIDE_VALIDITY).any() else "none met")
    t = Table(title=f"{ds.attrs.get('study_name', 'campaign')} — reference runs outside the model's "
                    f"validity envelope ({treatment})", title_justify="left")
    for col in ("condition", "samples", escape("first t [s]")):
        t.add_column(col, justify="left" if col == "condition" else "right", no_wrap=True)
    for (bit, _), (words, n) in zip(CONDITIONS.items(), counts(flags).items(), strict=True):
        first = time[(flags & bit) != 0]
        t.add_row(words, str(n), f"{np.nanmin(first):.3g}" if first.size else "–")
    t.add_row("any", str(int((flags != 0).sum())), f"{np.nanmin(time):.3g}" if (flags != 0).any() else "–")
    return t


def summary_tables(ds: xr.Dataset) -> list[Table]:
    """One rich table per test case: ε and d over the included samples (mean, sd, min, max) in %,
    with the counts of included, excluded (non-finite or outside the reference's validity envelope),
    outside-validity, d > 1 and absolute-fallback samples; then the outside-validity samples per
    condition (:func:`validity_table`)."""
    from bayesval.campaign.differences import summarise

    s = summarise(ds["d"], ds["flags"])
    tables = []
    for tc in ds["test_case"].values:
        t = Table(
            title=f"{ds.attrs.get('study_name', 'campaign')} — {tc}: relative difference d [%]",
            title_justify="left",
        )
        for col in ("metric", "eps", "mean", "sd", "min", "max", "n", "excluded", "invalid", "d>1", "abs"):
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
                str(int(row["outside_validity"])),
                str(int(row["above_one"])),
                str(int(row["absolute"])),
            )
        tables.append(t)
    if "validity_reference" in ds:
        tables.append(validity_table(ds))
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
    export: Annotated[
        Path | None, typer.Option("--export", help="Also write the tidy table (one row per sample × test "
                                  "case × metric: parameters, x_A, x_I, d) to this .csv or .parquet file.")
    ] = None,
) -> None:
    """Monte Carlo campaign (thesis §4.2, §5.2): reference, then every test case's abstract model;
    stores x_I, x_A and d = |x_A − x_I|/|x_I| per sample, test case and metric in --out."""
    from bayesval.campaign import run_campaign
    from bayesval.campaign.export import check_export_path, export_table

    if export is not None:
        check_export_path(export)  # before the campaign runs
    with reporting(progress, warnings=True) as bars:
        ds = run_campaign(study, out, samples=samples, workers=workers, scheduler=scheduler, resume=resume,
                          progress=bars, chunk_size=chunk_size, processes=not threads)
    console = stdout_console(120)
    for table in summary_tables(ds):
        console.print(table)
    from bayesval.campaign.recorded import resampled_note

    note = resampled_note(ds)
    if note:
        console.print(note, markup=False, highlight=False, soft_wrap=True)
    console.print(f"{ds.sizes['sample']} samples × {ds.sizes['test_case']} test cases stored in {out}",
                  markup=False, highlight=False)
    if export is not None:
        export_table(ds, export)
        console.print(f"tidy table ({ds.sizes['sample'] * ds.sizes['test_case'] * ds.sizes['metric']} rows) "
                      f"written to {export}", markup=False, highlight=False)
