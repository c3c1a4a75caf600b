"""Run CSVs carry their units in a ``# units:`` comment line, one per column in column order (the
column names stay bare); reading checks them, and files without the line still read as SI."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr
from typer.testing import CliRunner

from bayesval.cli import app
from bayesval.errors import ParameterError
from bayesval.manoeuvres import StepSteer
from bayesval.vehicles.csvio import read_run_csv, write_run_csv
from bayesval.vehicles.params import AbstractParams
from bayesval.vehicles.single_track import simulate_abstract

#: the units of the run variables, written out here (thesis notation, SI)
EXPECTED = {"sample": "1", "t": "s", "steer": "rad", "vx1": "m/s", "yaw_rate1": "rad/s", "yaw_rate2": "rad/s",
            "ay1": "m/s^2", "ay2": "m/s^2", "articulation": "rad", "x_front_axle": "m", "y_front_axle": "m",
            "x_rear_axle": "m", "y_rear_axle": "m", "fz_11": "N", "fz_12": "N", "fz_21": "N", "fz_22": "N",
            "fz_23": "N", "m_add1": "kg", "m_add2": "kg", "vy1": "m/s", "roll1": "rad", "roll2": "rad",
            "ltr_steer": "1", "ltr_drive": "1", "ltr_tridem": "1", "fy_11": "N"}


def invoke(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


def units_and_columns(path) -> tuple[list[str], list[str]]:
    lines = path.read_text().splitlines()
    units = [line for line in lines if line.startswith("# units: ")]
    columns = next(line for line in lines if not line.startswith("#")).split(",")
    assert len(units) == 1
    return units[0].removeprefix("# units: ").split(","), columns


@pytest.mark.parametrize("model", ["reference", "abstract"])
def test_simulate_writes_one_unit_per_column_and_bare_names(tmp_path, model):
    out = tmp_path / "run.csv"
    res = invoke("simulate", "--model", model, "--out", out, "--manoeuvre", "step-steer", "--duration", "3")
    assert res.exit_code == 0, res.output
    units, columns = units_and_columns(out)
    assert len(units) == len(columns) and all("[" not in c for c in columns)
    assert dict(zip(columns, units, strict=True)) == {c: EXPECTED[c] for c in columns}
    assert {"m_add1", "m_add2"} <= set(columns)  # a reference run can drive the abstract model
    res = invoke("metrics", out)  # read back
    assert res.exit_code == 0, res.output


def _run(n: int) -> xr.Dataset:
    return simulate_abstract(AbstractParams(), StepSteer(duration=2.0), dt=0.01, n_samples=n)


def test_several_samples_the_sample_column_is_a_count_and_files_without_units_still_read(tmp_path):
    run = _run(2)
    path = tmp_path / "two.csv"
    write_run_csv(run, path, StepSteer(duration=2.0))
    units, columns = units_and_columns(path)
    assert columns[0] == "sample" and units[0] == "1"
    with_units, _ = read_run_csv(path)
    bare = tmp_path / "bare.csv"
    bare.write_text("".join(line + "\n" for line in path.read_text().splitlines()
                            if not line.startswith("# units:")))
    without, _ = read_run_csv(bare)
    for v in ("steer", "vx1", "yaw_rate1", "fz_23"):
        np.testing.assert_array_equal(with_units[v].values, without[v].values)
        np.testing.assert_allclose(with_units[v].values, run[v].values, rtol=1e-9, atol=1e-12)  # %.10g


def _edit_units(path, column: str, unit: str) -> None:
    lines = path.read_text().splitlines()
    i = next(k for k, line in enumerate(lines) if line.startswith("# units: "))
    columns = next(line for line in lines if not line.startswith("#")).split(",")
    units = lines[i].removeprefix("# units: ").split(",")
    units[columns.index(column)] = unit
    lines[i] = "# units: " + ",".join(units)
    path.write_text("\n".join(lines) + "\n")


def test_a_column_in_other_units_is_refused_not_misread(tmp_path):
    path = tmp_path / "kmh.csv"
    write_run_csv(_run(1), path, StepSteer(duration=2.0))
    _edit_units(path, "vx1", "km/h")
    res = invoke("metrics", path)
    assert res.exit_code == 2 and res.stdout == "" and "Traceback" not in res.output
    line = res.stderr.strip()
    assert "\n" not in line and line.startswith("error: vx1 = 'km/h'")
    assert f"(in {path})" in line and "bayesval reads it in m/s" in line
    _edit_units(path, "vx1", "")  # an empty unit is taken as bayesval's
    read_run_csv(path)


def test_a_units_line_of_another_length_is_refused(tmp_path):
    path = tmp_path / "short.csv"
    write_run_csv(_run(1), path)
    text = path.read_text().replace("# units: s,", "# units: ")
    path.write_text(text)
    with pytest.raises(ParameterError, match="gives 19 units for 20 columns"):
        read_run_csv(path)
