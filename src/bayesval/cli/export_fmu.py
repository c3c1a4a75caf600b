"""`bayesval export-fmu`: the open reference model as an FMI 2.0 co-simulation FMU."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from bayesval.cli._app import command, stdout_console
from bayesval.cli.options import out_file
from bayesval.errors import ParameterError

EXPORTABLE = ("reference",)


@command("export-fmu")
def export_fmu(
    out: Annotated[Path, out_file("Output FMU file (.fmu).")],
    model: Annotated[str, typer.Option("--model", help="Model to export: reference.")] = "reference",
) -> None:
    """Export the open reference model as an FMI 2.0 co-simulation FMU (pythonfmu).

    Parameter payload_fraction and the reference parameters; inputs steer [rad] and vx_target [m/s];
    outputs the time series of `bayesval simulate --model reference` and m_add1, m_add2 [kg], SI units.
    The FMU needs a Python with bayesval installed."""
    if model not in EXPORTABLE:
        raise ParameterError("--model", model, f"choose one of {list(EXPORTABLE)}", "command line")
    from bayesval.vehicles.reference_fmu import export_reference_fmu

    path = export_reference_fmu(out)
    stdout_console().print(f"wrote {path} (FMI 2.0 co-simulation, model {model})", markup=False,
                           highlight=False)
