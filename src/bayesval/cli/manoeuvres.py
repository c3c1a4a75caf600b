"""`bayesval manoeuvres`: the manoeuvres, their parameters with units and defaults, and their standard."""

from __future__ import annotations

from typing import Annotated

import typer
from rich.table import Table

from bayesval.cli._app import command, stdout_console


@command("manoeuvres")
def manoeuvres(
    name: Annotated[str | None, typer.Argument(metavar="[NAME]", help="Show this manoeuvre only.")] = None,
) -> None:
    """List every manoeuvre with its parameters (SI units) and defaults, for `simulate --param` and the
    study file's `[manoeuvre]` / `[[manoeuvres]]`."""
    from bayesval.errors import ParameterError
    from bayesval.manoeuvres import MANOEUVRES, parameters

    if name is not None and name not in MANOEUVRES:
        raise ParameterError("NAME", name, f"unknown manoeuvre; choose one of {list(MANOEUVRES)}",
                             "command line")
    console = stdout_console()
    for key, cls in MANOEUVRES.items():
        if name is not None and key != name:
            continue
        doc = (cls.__doc__ or "").strip().split("\n\n")[0]
        console.print(f"{key}: {' '.join(doc.split())}", markup=False, highlight=False)
        table = Table()
        for col in ("parameter", "default", "units", "meaning"):
            table.add_column(col, justify="right" if col == "default" else "left")
        for field, default, units, meaning in parameters(key):
            table.add_row(field, "-" if default is None else f"{default:.6g}", units, meaning)
        console.print(table)
