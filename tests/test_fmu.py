"""The open reference exported as an FMU (``bayesval export-fmu``) and FMU references in a study
(``[reference] model = "fmu"``): model-description checks, per-sample failures and equality with the
built-in reference. The FMU is built once per session."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")

BIN = Path(sys.executable).parent


@pytest.fixture(scope="session")
def reference_fmu(tmp_path_factory) -> Path:
    """``bayesval export-fmu --model reference --out truck_reference.fmu``, run once."""
    folder = tmp_path_factory.mktemp("fmu")
    subprocess.run([str(BIN / "bayesval"), "export-fmu", "--model", "reference", "--out",
                    "truck_reference.fmu"], cwd=folder, check=True, capture_output=True, text=True)
    return folder / "truck_reference.fmu"


def _max_relative(a: np.ndarray, b: np.ndarray) -> float:
    """max |a − b| over max |b| (a signal's relative error at the scale of the signal)."""
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


# ------------------------------------------------------------------------------------------- export
def test_exported_fmu_validates_with_fmpy_and_has_the_pinned_interface(reference_fmu):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    from bayesval.vehicles.outputs import VARIABLES

    assert validate_fmu(str(reference_fmu)) == []
    md = read_model_description(str(reference_fmu), validate=True)
    assert md.fmiVersion == "2.0" and md.coSimulation is not None
    by_name = {v.name: v for v in md.modelVariables}
    assert by_name["payload_fraction"].causality == "parameter"
    for name in ("mu_road", "payload_cog_height", "payload_position", "m1", "speed_gain"):
        assert by_name[name].causality == "parameter"
    assert (by_name["steer"].causality, by_name["steer"].unit) == ("input", "rad")
    assert (by_name["vx_target"].causality, by_name["vx_target"].unit) == ("input", "m/s")
    for name, (unit, _) in VARIABLES.items():
        if name != "steer":
            assert (by_name[name].causality, by_name[name].unit) == ("output", unit), name
    for name in ("m_add1", "m_add2"):
        assert (by_name[name].causality, by_name[name].unit) == ("output", "kg")


def test_simulate_fmu_outside_bayesval_reproduces_bayesval_simulate(reference_fmu, tmp_path):
    """FMPy's own master on the FMU against the CSV of ``bayesval simulate --model reference``.

    FMPy samples the outputs right after ``doStep``, before it sets the next input, so the lateral
    acceleration of the tractor (which feeds through from the steer angle) is read at the angle the
    FMU extrapolated; that differs from the exact one only where the steer ramp starts and ends."""
    from bayesval.manoeuvres import NinetyDegreeTurn
    from bayesval.vehicles.csvio import read_run_csv

    csv = tmp_path / "ref.csv"
    subprocess.run([str(BIN / "bayesval"), "simulate", "--model", "reference", "--payload", "0.6",
                    "--dt", "0.01", "--out", str(csv)], check=True, capture_output=True)
    run, _ = read_run_csv(csv)
    man = NinetyDegreeTurn()
    t = man.time_grid(0.01)
    signals = np.array(list(zip(t, man.steer(t), np.full(t.size, man.speed), strict=True)),
                       dtype=[("time", float), ("steer", float), ("vx_target", float)])
    names = ["yaw_rate1", "yaw_rate2", "ay1", "ay2", "m_add1"]
    res = fmpy.simulate_fmu(str(reference_fmu), stop_time=float(t[-1]), output_interval=0.01,
                            input=signals, start_values={"payload_fraction": 0.6}, output=names)
    assert np.allclose(res["time"], t, rtol=0, atol=1e-9)
    for name in ("yaw_rate1", "yaw_rate2", "ay2"):
        assert _max_relative(res[name], run[name].values[0]) < 1e-6, name
    assert _max_relative(res["ay1"], run["ay1"].values[0]) < 1e-5
    assert res["m_add1"][0] == pytest.approx(float(run["m_add1"].values[0]), rel=1e-9)
