"""The built-in abstract model (single-track) exported as a co-simulation FMU, FMI 2.0 (pythonfmu) or
3.0 (pythonfmu3), to be driven by a reference run (``[abstract] model = "fmu"``).

:func:`export_single_track_fmu` packs the slave script of the version into an FMU; it runs on a
machine whose Python (the interpreter pythonfmu embeds) has bayesval installed. Variables, units and
the input reconstruction within a step are described in :mod:`bayesval.vehicles.single_track_fmu.slave`.
"""

from __future__ import annotations

from pathlib import Path

from bayesval.vehicles.fmu_export import build_fmu

HERE = Path(__file__).resolve().parent
#: the slave script per FMI major version
SLAVES = {2: HERE / "single_track_slave.py", 3: HERE / "single_track_slave3.py"}

#: model identifier of the exported FMU (its binaries and the FMI function prefix)
MODEL_IDENTIFIER = "SingleTrack"


def export_single_track_fmu(out: str | Path, fmi_version: int = 2) -> Path:
    """Build the single-track FMU (FMI ``fmi_version``.0) at ``out`` (a ``.fmu`` file; its folder is
    created); returns it."""
    return build_fmu(SLAVES, out, fmi_version)
