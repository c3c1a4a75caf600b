"""The open reference model exported as an FMI 2.0 co-simulation FMU (pythonfmu).

:func:`export_reference_fmu` packs :mod:`bayesval.vehicles.reference_fmu.truck_reference_slave` into
an FMU; it runs in any FMI 2.0 importer on a machine whose Python (the interpreter pythonfmu
embeds) has bayesval, and so numpy and numba, installed. Variables, units and the input
reconstruction within a step are described in the slave's module docstring.
"""

from __future__ import annotations

import contextlib
import io
import logging
from pathlib import Path

from bayesval.errors import ParameterError

SLAVE = Path(__file__).resolve().parent / "truck_reference_slave.py"

#: model identifier of the exported FMU (its binaries and the FMI function prefix)
MODEL_IDENTIFIER = "TruckReference"


def export_reference_fmu(out: str | Path) -> Path:
    """Build the reference-model FMU at ``out`` (a ``.fmu`` file; its folder is created); returns it."""
    from pythonfmu import FmuBuilder

    out = Path(out)
    if out.suffix.lower() != ".fmu":
        raise ParameterError("--out", str(out), "the FMU file name must end in .fmu", "export-fmu")
    out.parent.mkdir(parents=True, exist_ok=True)
    # pythonfmu logs every file it packs
    with contextlib.redirect_stdout(io.StringIO()):
        logging.getLogger("pythonfmu").setLevel(logging.WARNING)
        return Path(FmuBuilder.build_FMU(SLAVE, dest=out, needsExecutionTool="true"))
