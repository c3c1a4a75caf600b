"""`bayesval export-fmu`: the open reference model or the built-in abstract model as a co-simulation
FMU, FMI 2.0 or 3.0."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from bayesval.cli._app import command, stdout_console
from bayesval.cli.options import out_file
from bayesval.errors import ParameterError

EXPORTABLE = ("reference", "abstract")
FMI_VERSIONS = (2, 3)


@command("export-fmu")
def export_fmu(
    out: Annotated[Path, out_file("Output FMU file (.fmu).")],
    model: Annotated[str, typer.Option("--model",
                                       help="Model to export: reference or abstract.")] = "reference",
    fmi_version: Annotated[int, typer.Option("--fmi-version",
                                             help="FMI version: 2 (pythonfmu) or 3 (pythonfmu3).")] = 2,
    model_exchange: Annotated[bool, typer.Option(
        "--model-exchange", help="Model exchange instead of co-simulation (FMI 3, the reference).")] = False,
) -> None:
    """Export a model as a co-simulation FMU (FMI 2.0 with pythonfmu, 3.0 with pythonfmu3), or the
    reference as an FMI 3.0 model-exchange FMU (--model-exchange).

    reference: the open reference model; parameter payload_fraction and the reference parameters,
    inputs steer [rad] and vx_target [m/s], outputs the time series of `bayesval simulate --model
    reference` and m_add1, m_add2 [kg]. abstract: the single-track model; parameters those of Table 5.1
    (Ccy11, m1, ...) and m_add1, m_add2 [kg], inputs steer [rad], vx1 [m/s] and fz_11 ... fz_23 [N],
    outputs its time series. SI units. The FMU needs a Python with bayesval installed."""
    if model not in EXPORTABLE:
        raise ParameterError("--model", model, f"choose one of {list(EXPORTABLE)}", "command line")
    if fmi_version not in FMI_VERSIONS:
        raise ParameterError("--fmi-version", fmi_version, f"choose one of {list(FMI_VERSIONS)}",
                             "command line")
    if model_exchange and (model, fmi_version) != ("reference", 3):
        raise ParameterError("--model-exchange", True, "only for --model reference --fmi-version 3",
                             "command line")
    if model == "reference":
        from bayesval.vehicles.reference_fmu import export_reference_fmu

        path = export_reference_fmu(out, fmi_version, model_exchange)
    else:
        from bayesval.vehicles.single_track_fmu import export_single_track_fmu

        path = export_single_track_fmu(out, fmi_version)
    kind = "model exchange" if model_exchange else "co-simulation"
    stdout_console().print(f"wrote {path} (FMI {fmi_version}.0 {kind}, model {model})", markup=False,
                           highlight=False)
