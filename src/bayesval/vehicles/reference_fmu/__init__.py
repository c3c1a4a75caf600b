"""The open reference model exported as a co-simulation FMU, FMI 2.0 (pythonfmu) or 3.0 (pythonfmu3).

:func:`export_reference_fmu` packs :mod:`~bayesval.vehicles.reference_fmu.truck_reference_slave` (FMI 2.0)
or :mod:`~bayesval.vehicles.reference_fmu.truck_reference_slave3` (FMI 3.0) into a co-simulation FMU,
or :mod:`~bayesval.vehicles.reference_fmu.truck_reference_me3` into an FMI 3.0 model-exchange FMU; it
runs in any importer of that version on a machine whose Python (the interpreter pythonfmu embeds) has
bayesval, and so numpy and numba, installed. Variables, units and the input reconstruction within a step are
described in :mod:`bayesval.vehicles.reference_fmu.slave`.
"""

from __future__ import annotations

from pathlib import Path

from bayesval.vehicles.fmu_export import build_fmu

HERE = Path(__file__).resolve().parent
#: the slave script per FMI major version
SLAVES = {2: HERE / "truck_reference_slave.py", 3: HERE / "truck_reference_slave3.py"}
SLAVE = SLAVES[2]
#: the FMI 3.0 model-exchange slave script
SLAVE_ME = HERE / "truck_reference_me3.py"

#: model identifier of the exported FMU (its binaries and the FMI function prefix)
MODEL_IDENTIFIER = "TruckReference"


def export_reference_fmu(out: str | Path, fmi_version: int = 2, model_exchange: bool = False) -> Path:
    """Build the reference-model FMU (FMI ``fmi_version``.0; co-simulation, or model exchange for FMI
    3.0) at ``out`` (a ``.fmu`` file; its folder is created); returns it."""
    return build_fmu({3: SLAVE_ME} if model_exchange else SLAVES, out, fmi_version)
