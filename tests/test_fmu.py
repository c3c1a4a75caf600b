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


# ------------------------------------------------------------------------------ [reference] model = "fmu"
def _default_study_text() -> str:
    import importlib.resources

    return importlib.resources.files("bayesval").joinpath("studies", "thesis_90deg_turn.toml").read_text()


def _fmu_study(folder: Path, reference: str, extra: str = ""):
    """The default study with ``reference`` as its ``[reference]`` table, loaded from ``folder``."""
    from bayesval.campaign.config import loads_study

    text = _default_study_text().replace('[reference]\nmodel = "builtin"\n\n[reference.params]\n',
                                         reference)
    assert reference in text
    return loads_study(text + extra, source="fmu_study.toml", base_dir=folder)


MINIMAL = '[reference]\nmodel = "fmu"\npath = "truck_reference.fmu"\n'


def test_fmu_campaign_gives_the_built_in_reference_numbers(reference_fmu):
    """Same seed, samples and step: x_I of the FMU to 1e-6 relative, so d to 1e-6 (absolute; d is a
    relative difference, so this is its error relative to x_I)."""
    from bayesval.campaign.config import loads_study
    from bayesval.campaign.runner import run_chunk

    builtin = loads_study(_default_study_text(), source="builtin.toml")
    fmu = _fmu_study(reference_fmu.parent, MINIMAL)
    a, b = run_chunk(builtin, 0, 4).results, run_chunk(fmu, 0, 4).results
    assert not b.failed_reference.values.any()
    assert np.max(np.abs(b.x_I.values - a.x_I.values) / np.abs(a.x_I.values)) < 1e-6
    assert np.max(np.abs(b.d.values - a.d.values)) < 1e-6
    assert np.allclose(b.m_add1.values, a.m_add1.values, rtol=1e-12)


def test_fmu_sample_that_fails_is_flagged_with_the_fmu_log_and_the_others_complete(reference_fmu):
    """An uncertain roll limit mapped onto the FMU: the samples drawn below the roll the turn reaches
    roll over inside the FMU (fmi2Error), flagged with the FMU's message; the others complete."""
    from bayesval.campaign.runner import run_chunk

    mapped = MINIMAL + '\n[reference.parameters.roll_limit]\nname = "roll_limit"\n'
    drawn = '\n[uncertain.roll_limit]\ndistribution = "uniform"\nloc = 0.0005\nscale = 0.02\n'
    study = _fmu_study(reference_fmu.parent, mapped, extra=drawn)
    res = run_chunk(study, 0, 6).results
    failed = res.failed_reference.values
    reasons = res.failure_reason_reference.values
    assert failed.any() and not failed.all()
    for ok, why in zip(failed, reasons, strict=True):
        assert ("rolled over" in why) == ok
    assert np.isnan(res.x_I.values[failed]).all() and np.isfinite(res.x_I.values[~failed]).all()


@pytest.mark.parametrize(("reference", "field", "words"), [
    (MINIMAL + '\n[reference.outputs.yaw_rate1]\nname = "r1"\n', "reference.outputs.yaw_rate1",
     ["the FMU has no variable 'r1'", "its outputs:", "yaw_rate2"]),
    (MINIMAL + '\n[reference.parameters.payload_fraction]\nname = "yaw_rate1"\n',
     "reference.parameters.payload_fraction.name",
     ["'yaw_rate1' has causality 'output', needs 'parameter'", "its parameters:", "payload_fraction"]),
    (MINIMAL + '\n[reference.outputs.ay1]\nunit = "kg"\n', "reference.outputs.ay1.unit",
     ["FMU variable 'ay1'", "'kg' cannot convert to 'm/s^2'"]),
    (MINIMAL + '\n[reference.inputs.steer]\nname = "vx1"\n', "reference.inputs.steer",
     ["'vx1' has causality 'output', needs 'input'"]),
    ('[reference]\nmodel = "fmu"\npath = "missing.fmu"\n', "reference.path", ["does not exist"]),
])
def test_model_description_errors_name_the_study_field_and_the_fmu_variable(reference_fmu, reference, field,
                                                                           words):
    from bayesval.campaign.config import StudyConfigError

    with pytest.raises(StudyConfigError) as info:
        _fmu_study(reference_fmu.parent, reference)
    assert info.value.field == field
    for w in words:
        assert w in str(info.value), (w, str(info.value))


def test_fmu_maps_convert_units_and_apply_the_affine_parameter_map(reference_fmu):
    """Output units declared in the study convert with pint; the affine parameter map
    (payload_mass = 24000 · p here as payload_fraction = 0.5 · q) reaches the FMU."""
    from bayesval.campaign.fmu import conversion
    from bayesval.campaign.plugins import make_reference

    assert conversion("deg/s", "rad/s") == pytest.approx((np.pi / 180, 0.0))
    assert conversion("km/h", "m/s") == pytest.approx((1 / 3.6, 0.0))
    study = _fmu_study(reference_fmu.parent,
                       MINIMAL + '\n[reference.parameters.payload_fraction]\nscale = 0.5\n')
    ref = make_reference(study)
    from bayesval.manoeuvres import NinetyDegreeTurn
    from bayesval.vehicles.reference import ReferenceModel

    man = NinetyDegreeTurn(duration=3.0, t1=2.5, t2=2.7, t3=2.9)
    run = ref.simulate({"payload_fraction": np.array([0.8])}, man, 0.01)
    built = ReferenceModel().simulate({"payload_fraction": np.array([0.4])}, man, 0.01)
    assert float(run.m_add2.values[0]) == pytest.approx(float(built.m_add2.values[0]), rel=1e-12)


def test_example_fmu_study_loads_and_needs_only_model_and_path(reference_fmu):
    """examples/fmu_reference_study.toml next to the built FMU; its maps are the defaults spelled out."""
    import shutil

    from bayesval.campaign.config import load_study
    from bayesval.campaign.fmu import fmu_setup

    example = Path(__file__).resolve().parents[1] / "examples" / "fmu_reference_study.toml"
    copy = reference_fmu.parent / example.name
    shutil.copy(example, copy)
    spelled = fmu_setup(load_study(copy))
    minimal = fmu_setup(_fmu_study(reference_fmu.parent, MINIMAL))
    assert spelled == minimal


def test_closed_loop_manoeuvre_with_an_fmu_reference_is_an_error_naming_the_manoeuvre(reference_fmu):
    """The FMU takes its steer as an input: no driver closes the loop of a path-following manoeuvre."""
    from bayesval.campaign.plugins import make_reference
    from bayesval.errors import ParameterError
    from bayesval.manoeuvres import make_manoeuvre

    ref = make_reference(_fmu_study(reference_fmu.parent, MINIMAL))
    with pytest.raises(ParameterError) as err:
        ref.simulate({"payload_fraction": np.array([0.5])}, make_manoeuvre("lane-change"), 0.01)
    assert err.value.field == "manoeuvre" and err.value.value == "lane-change"
