"""`bayesval fit DATA.csv [--column d]`: rank the likelihood families on one column of data (§4.3)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.table import Table

from bayesval.cli._app import command, stdout_console
from bayesval.cli.options import Column, json_file
from bayesval.errors import ParameterError

if TYPE_CHECKING:
    from bayesval.likelihood.ranking import Ranking


def _fmt(x: float | None, spec: str) -> str:
    return "—" if x is None else format(x, spec)


def ranking_table(ranking: Ranking, title: str) -> Table:
    """The ranking as a rich table; near-ties (ΔAIC < 2, SSE within the histogram noise) flagged."""
    table = Table(title=title, caption=f"ranked by {ranking.by}; N = {ranking.n}, {ranking.bins} bins; "
                  f"≈ marks a near-tie with the best (ΔAIC < 2, or ΔSSE < {ranking.sse_noise:.3g})")
    for name, justify in (("#", "right"), ("family", "left"), ("SSE", "right"), ("AIC", "right"),
                          ("BIC", "right"), ("KS", "right"), ("parameters", "left"), ("fit s", "right"),
                          ("note", "left")):
        table.add_column(name, justify=justify, no_wrap=name not in ("parameters", "note"))
    for i, r in enumerate(ranking.rows, start=1):
        if r.skipped is not None:
            table.add_row("", r.family, "", "", "", "", "", f"{r.fit_seconds:.3f}",
                          f"[yellow]skipped: {r.skipped}[/yellow]")
            continue
        notes = [m for m, flag in (("≈SSE", r.sse_tie), ("≈AIC", r.aic_tie)) if flag]
        params = ", ".join(f"{k}={v:.3g}" for k, v in r.params.items())
        table.add_row(str(i), r.family, _fmt(r.sse, ".4g"), _fmt(r.aic, ".2f"), _fmt(r.bic, ".2f"),
                      _fmt(r.ks, ".4f"), params, f"{r.fit_seconds:.3f}", " ".join(notes))
    return table


@command("fit")
def fit(
    data: Annotated[Path, typer.Argument(help="CSV file with a header line.")],
    column: Column = "d",
    rank: Annotated[str, typer.Option("--rank", help="Ranking metric: sse (Eq. 4.2), aic, bic, ks.")] = "sse",
    families: Annotated[str | None, typer.Option(
        "--families", help="Comma-separated scipy.stats names (default: all 24).")] = None,
    json_out: Annotated[Path | None, json_file("Write the rows, in rank order, as JSON.")] = None,
    bins: Annotated[int, typer.Option("--bins", help="Histogram bins of the SSE.")] = 100,
    time_budget: Annotated[float, typer.Option(
        "--time-budget", help="Seconds one family's fit may take.")] = 5.0,
) -> None:
    """Fit the likelihood families to one column of DATA by maximum likelihood and rank them."""
    # imported here: scipy.stats and the families take seconds to import, and every other
    # command would pay for it at start-up
    from bayesval.likelihood.data import read_column
    from bayesval.likelihood.ranking import METRICS, rank_families

    if rank not in METRICS:
        raise ParameterError("--rank", rank, f"must be one of {', '.join(METRICS)}", "command line")
    names = None if families is None else [f.strip() for f in families.split(",") if f.strip()]
    y = read_column(data, column)
    ranking = rank_families(y, families=names, by=rank, time_budget=time_budget, bins=bins,
                            source=f"{data}:{column}")
    if json_out is not None:
        json_out.write_text(json.dumps(ranking.to_json(), indent=2) + "\n")
    stdout_console(150).print(ranking_table(ranking, f"Likelihood families for {data.name}:{column}"))
