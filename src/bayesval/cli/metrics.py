"""`bayesval metrics RUN.csv`: the performance metrics of one run (thesis §3.3), optionally as JSON."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from bayesval.cli._app import command, stdout_console
from bayesval.cli.options import json_file


@command("metrics")
def metrics(
    run_csv: Annotated[Path, typer.Argument(
        metavar="RUN.csv", help="A run CSV written by `bayesval simulate`.")],
    json_out: Annotated[Path | None, json_file("Write {metric key: value} (SI units) here.")] = None,
    outline: Annotated[list[str] | None, typer.Option(
        "--outline", help="Body outline of the PBS metrics, NAME=VALUE [m], e.g. front_overhang=1.5 "
                          "(repeatable; fields and defaults in docs/metrics.md).")] = None,
) -> None:
    """Print the performance metrics of one run (thesis §3.3, and the standard manoeuvres' and PBS
    low-speed metrics) and optionally write them as JSON."""
    from bayesval.metrics import UNITS, compute_metrics
    from bayesval.vehicles.csvio import read_run_csv
    from bayesval.vehicles.outline import BodyOutline
    from bayesval.vehicles.params import parse_assignments

    body = BodyOutline().with_overrides(source="--outline", **parse_assignments(outline, "--outline"))
    run, man = read_run_csv(run_csv)
    m = compute_metrics(run, man, outline=body)
    n = run.sizes["sample"]
    if json_out is not None:
        values = {k: (float(m[k].values[0]) if n == 1 else [float(x) for x in m[k].values])
                  for k in m.data_vars}
        json_out.write_text(json.dumps(values, indent=2, allow_nan=True) + "\n", encoding="utf-8")
    table = Table(title=f"metrics of {run_csv.name} ({run.attrs.get('model') or 'run'}, {man.name})")
    table.add_column("metric")
    table.add_column("units")
    for i in range(n):
        table.add_column("value" if n == 1 else f"sample {i}", justify="right")
    for key in m.data_vars:
        table.add_row(key, UNITS[key], *(f"{float(m[key].values[i]):.6g}" for i in range(n)))
    stdout_console().print(table)
