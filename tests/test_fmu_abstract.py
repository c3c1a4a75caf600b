"""FMUs of bayesval's models beyond the FMI 2.0 reference: the single-track abstract model exported as
an FMU (``bayesval export-fmu --model abstract``) and used as ``[abstract] model = "fmu"``, FMI 3.0
co-simulation FMUs (``--fmi-version 3``, pythonfmu3) of both models, and the FMI 3.0 model-exchange
FMU of the reference (``--model-exchange``), which bayesval integrates itself. The FMUs are built once
per session."""

from __future__ import annotations

import importlib.resources
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")

BIN = Path(sys.executable).parent


def _export(folder: Path, model: str, name: str, version: int) -> Path:
    subprocess.run([str(BIN / "bayesval"), "export-fmu", "--model", model, "--fmi-version", str(version),
                    "--out", name], cwd=folder, check=True, capture_output=True, text=True)
    return folder / name


@pytest.fixture(scope="session")
def fmus(tmp_path_factory) -> Path:
    """``single_track.fmu`` (FMI 2.0), ``single_track3.fmu``, ``truck_reference.fmu`` (2.0),
    ``truck_reference3.fmu`` (3.0) and ``truck_reference_me.fmu`` (3.0, model exchange) in one folder."""
    folder = tmp_path_factory.mktemp("fmus")
    subprocess.run([str(BIN / "bayesval"), "export-fmu", "--fmi-version", "3", "--model-exchange", "--out",
                    "truck_reference_me.fmu"], cwd=folder, check=True, capture_output=True, text=True)
    _export(folder, "abstract", "single_track.fmu", 2)
    _export(folder, "abstract", "single_track3.fmu", 3)
    _export(folder, "reference", "truck_reference.fmu", 2)
    _export(folder, "reference", "truck_reference3.fmu", 3)
    return folder


def _default_study_text() -> str:
    return importlib.resources.files("bayesval").joinpath("studies", "thesis_90deg_turn.toml").read_text()


def _study(folder: Path, abstract: str = "", reference: str = "", extra: str = ""):
    """The default study with ``abstract`` as its ``[abstract]`` table and ``reference`` as its
    ``[reference]`` table (if given), loaded from ``folder``."""
    from bayesval.campaign.config import loads_study

    text = _default_study_text()
    if reference:
        text = text.replace('[reference]\nmodel = "builtin"\n\n[reference.params]\n', reference)
        assert reference in text
    return loads_study(text + "\n" + abstract + extra, source="fmu_study.toml", base_dir=folder)


ABSTRACT = '[abstract]\nmodel = "fmu"\npath = "single_track.fmu"\n'


def _relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs(a - b) / np.abs(b)


# ------------------------------------------------------------------------------------------- export
def test_single_track_fmu_validates_and_has_the_inputs_of_the_drive_and_table_5_1_parameters(fmus):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    from bayesval.vehicles.params import AbstractParams
    from bayesval.vehicles.single_track import OUTPUTS

    for name, version in (("single_track.fmu", "2.0"), ("single_track3.fmu", "3.0")):
        assert validate_fmu(str(fmus / name)) == []
        md = read_model_description(str(fmus / name), validate=True)
        assert md.fmiVersion == version and md.coSimulation is not None
        by_name = {v.name: v for v in md.modelVariables}
        for field, value in AbstractParams().as_dict().items():
            assert by_name[field].causality == "parameter", field
            assert float(by_name[field].start) == pytest.approx(value, rel=1e-15), field
        for field in ("m_add1", "m_add2"):
            assert (by_name[field].causality, by_name[field].unit) == ("parameter", "kg")
        for field, unit in (("steer", "rad"), ("vx1", "m/s"), ("fz_11", "N"), ("fz_23", "N")):
            assert (by_name[field].causality, by_name[field].unit) == ("input", unit)
        for field in OUTPUTS:
            assert by_name[field].causality == "output", field


# ------------------------------------------------------------------------------ [abstract] model = "fmu"
def test_fmu_abstract_campaign_gives_the_built_in_abstract_d(fmus):
    """Same seed and samples, the test cases' Ccy11 overrides as FMU start values: d of the single-track
    FMU against d of the built-in abstract model. The FMU extrapolates its inputs over each step (it
    sees them at communication points only), which moves d by at most 1e-6 absolute, 1e-3 relative
    (measured: 5.6e-7 and 6.0e-4, the rearward amplification of small d)."""
    from bayesval.campaign.runner import run_chunk

    builtin = _study(fmus)
    fmu = _study(fmus, ABSTRACT)
    a, b = run_chunk(builtin, 0, 4).results, run_chunk(fmu, 0, 4).results
    assert not b.failed_abstract.values.any()
    assert np.array_equal(a.x_I.values, b.x_I.values)   # the same reference runs
    assert np.max(np.abs(b.d.values - a.d.values)) < 1e-6
    assert np.max(_relative(b.d.values, a.d.values)) < 1e-3
    # the overrides reach the FMU: the test cases differ as much as the built-in ones do
    spread = np.abs(a.x_A.values[:, 1] - a.x_A.values[:, 0])
    assert np.all(np.abs(b.x_A.values[:, 1] - b.x_A.values[:, 0]) > 0.5 * spread)


def test_fmu_abstract_factors_multiply_the_fmu_start_value(fmus):
    from bayesval.campaign.config import loads_study
    from bayesval.campaign.fmu import test_case_starts

    text = _default_study_text().replace("overrides = { Ccy11 = 10.64 }",
                                         "factors = { Ccy11 = 2.0, Ccy12 = 0.5 }")
    study = loads_study(text + "\n" + ABSTRACT + "[abstract.params]\nCcy12 = 6.0\n", source="s.toml",
                        base_dir=fmus)
    starts = test_case_starts(study)
    assert starts["TC2"] == {"Ccy12": 3.0, "Ccy11": 2.0 * 5.32}
    assert starts["TC1"] == {"Ccy12": 6.0, "Ccy11": 5.32}
    assert study.test_case_changes()["TC2"] == {"Ccy11": 2.0 * 5.32, "Ccy12": 3.0}


@pytest.mark.parametrize(("abstract", "old", "new", "field", "words"), [
    (ABSTRACT, "overrides = { Ccy11 = 10.64 }", "overrides = { Cy11 = 10.64 }",
     "test_cases[1].overrides.Cy11",
     ["test case TC2", "the abstract FMU has no parameter 'Cy11'", "its parameters:", "Ccy11"]),
    (ABSTRACT, "overrides = { Ccy11 = 2.66 }", "factors = { front = 0.5 }", "test_cases[2].factors.front",
     ["test case TC3", "no parameter 'front'", "Ccy11"]),
    (ABSTRACT + '[abstract.inputs.vx]\nname = "vx1"\n', "", "", "abstract.inputs.vx",
     ["not a drive input of the abstract model", "fz_11", "m_add1", "vx1"]),
    (ABSTRACT + '[abstract.inputs.m_add1]\nname = "vx1"\n', "", "", "abstract.inputs.m_add1",
     ["FMU variable 'vx1' has causality 'input', needs 'parameter'"]),
    (ABSTRACT + '[abstract.outputs.ay1]\nunit = "N"\n', "", "", "abstract.outputs.ay1.unit",
     ["FMU variable 'ay1'", "'N' cannot convert to 'm/s^2'"]),
    ('[abstract]\nmodel = "fmu"\npath = "truck_reference.fmu"\n', "", "", "abstract.inputs.vx1",
     ["FMU variable 'vx1' has causality 'output', needs 'input'"]),
    ('[abstract]\nmodel = "fmu"\n', "", "", "abstract.path", ['needs path = "file.fmu"']),
    ('[abstract]\npath = "single_track.fmu"\n', "", "", "abstract.path",
     ["only for model = 'fmu'"]),
])
def test_fmu_abstract_errors_name_the_study_field(fmus, abstract, old, new, field, words):
    from bayesval.campaign.config import StudyConfigError, loads_study

    text = _default_study_text().replace(old, new) if old else _default_study_text()
    with pytest.raises(StudyConfigError) as info:
        loads_study(text + "\n" + abstract, source="fmu_study.toml", base_dir=fmus)
    assert info.value.field == field
    message = str(info.value)
    assert "\n" not in message
    for w in words:
        assert w in message, (w, message)


def test_fmu_abstract_fingerprint_follows_the_fmu_file(fmus, tmp_path):
    import shutil

    shutil.copy(fmus / "single_track.fmu", tmp_path / "single_track.fmu")
    first = _study(tmp_path, ABSTRACT).fingerprint()
    shutil.copy(fmus / "single_track3.fmu", tmp_path / "single_track.fmu")
    assert _study(tmp_path, ABSTRACT).fingerprint() != first


# ------------------------------------------------------------------------------------------- FMI 3.0
def test_fmi3_reference_campaign_gives_the_fmi2_numbers(fmus):
    """The reference exported with pythonfmu3 runs the same slave as the FMI 2.0 one: the same d to
    rounding (measured: identical)."""
    from bayesval.campaign.runner import run_chunk

    two = _study(fmus, reference='[reference]\nmodel = "fmu"\npath = "truck_reference.fmu"\n')
    three = _study(fmus, reference='[reference]\nmodel = "fmu"\npath = "truck_reference3.fmu"\n')
    a, b = run_chunk(two, 0, 3).results, run_chunk(three, 0, 3).results
    assert not b.failed_reference.values.any()
    assert np.max(_relative(b.d.values, a.d.values)) < 1e-12
    assert np.allclose(b.m_add2.values, a.m_add2.values, rtol=1e-12)


def test_fmi3_abstract_fmu_gives_the_fmi2_numbers(fmus):
    from bayesval.campaign.runner import run_chunk

    two = _study(fmus, ABSTRACT)
    three = _study(fmus, ABSTRACT.replace("single_track.fmu", "single_track3.fmu"))
    a, b = run_chunk(two, 0, 2).results, run_chunk(three, 0, 2).results
    assert np.max(_relative(b.d.values, a.d.values)) < 1e-12


def test_fmi3_fmu_sample_that_fails_is_flagged_with_the_fmu_log(fmus):
    """A roll limit drawn below the roll of the turn: the FMI 3.0 FMU returns an error status, the
    sample is flagged with the FMU's message and the others complete."""
    from bayesval.campaign.runner import run_chunk

    reference = ('[reference]\nmodel = "fmu"\npath = "truck_reference3.fmu"\n'
                 '\n[reference.parameters.roll_limit]\nname = "roll_limit"\n')
    drawn = '\n[uncertain.roll_limit]\ndistribution = "uniform"\nloc = 0.0005\nscale = 0.02\n'
    res = run_chunk(_study(fmus, reference=reference, extra=drawn), 0, 6).results
    failed = res.failed_reference.values
    assert failed.any() and not failed.all()
    for ok, why in zip(failed, res.failure_reason_reference.values, strict=True):
        assert ("rolled over" in why) == ok


def test_fmi2_fmus_instantiate_many_times_in_one_process(fmus):
    """pythonfmu's loader drops a reference to the slave script's namespace per instance; the scripts
    pin it, so a worker that opens the FMU again (after a failed reset) keeps working."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    for name in ("truck_reference.fmu", "single_track.fmu"):
        md = read_model_description(str(fmus / name))
        for i in range(12):
            fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmus / name)),
                            modelIdentifier=md.coSimulation.modelIdentifier, instanceName=f"i{i}")
            fmu.instantiate()
            fmu.setupExperiment(startTime=0.0)
            fmu.enterInitializationMode()
            fmu.exitInitializationMode()
            fmu.doStep(0.0, 0.01)
            fmu.terminate()


# ----------------------------------------------------------------------------------- model exchange
ME = '[reference]\nmodel = "fmu"\npath = "truck_reference_me.fmu"\n'


def test_model_exchange_reference_gives_the_built_in_d_to_rounding(fmus):
    """A model-exchange FMU is integrated by bayesval with the built-in models' RK4, its inputs set at
    every stage time: d equals the built-in reference's to 1e-9 relative (measured: 2.3e-12), where the
    co-simulation FMU, which extrapolates steer within a step, gets 1.3e-3."""
    from fmpy import read_model_description

    from bayesval.campaign.runner import run_chunk

    md = read_model_description(str(fmus / "truck_reference_me.fmu"), validate=True)
    assert md.coSimulation is None and md.modelExchange is not None and md.numberOfContinuousStates == 22
    a = run_chunk(_study(fmus), 0, 4).results
    b = run_chunk(_study(fmus, reference=ME), 0, 4).results
    c = run_chunk(_study(fmus, reference=ME.replace("truck_reference_me", "truck_reference3")), 0, 4).results
    assert not b.failed_reference.values.any()
    assert np.max(_relative(b.x_I.values, a.x_I.values)) < 1e-9
    assert np.max(_relative(b.d.values, a.d.values)) < 1e-9
    assert np.max(_relative(c.d.values, a.d.values)) > 1e-5   # co-simulation: the extrapolated steer


def test_model_exchange_rollover_is_an_event_that_fails_the_sample_with_the_fmu_log(fmus):
    """The roll margin is the FMU's event indicator: where it changes sign the FMU logs the roll-over
    and terminates; those samples are flagged, and each fails where the built-in reference rolls over."""
    from bayesval.campaign.runner import run_chunk

    mapped = ME + '\n[reference.parameters.roll_limit]\nname = "roll_limit"\n'
    drawn = '\n[uncertain.roll_limit]\ndistribution = "uniform"\nloc = 0.0005\nscale = 0.02\n'
    res = run_chunk(_study(fmus, reference=mapped, extra=drawn), 0, 6).results
    failed = res.failed_reference.values
    assert failed.any() and not failed.all()
    for ok, why in zip(failed, res.failure_reason_reference.values, strict=True):
        assert ("rolled over" in why) == ok
    assert np.isnan(res.x_I.values[failed]).all() and np.isfinite(res.x_I.values[~failed]).all()


def test_fmi2_model_exchange_fmu_is_refused_at_its_path(fmus, tmp_path):
    """FMI 2.0 model exchange is not supported: the study stops at the FMU's path."""
    import re
    import zipfile

    from bayesval.campaign.config import StudyConfigError

    with zipfile.ZipFile(fmus / "truck_reference.fmu") as zin, \
            zipfile.ZipFile(tmp_path / "me2.fmu", "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = re.sub(rb'<CoSimulation[^>]*?modelIdentifier="(\w+)"[^>]*?/>',
                              rb'<ModelExchange modelIdentifier="\1"/>', data)
            zout.writestr(item, data)
    with pytest.raises(StudyConfigError) as info:
        _study(tmp_path, reference=ME.replace("truck_reference_me", "me2"))
    assert info.value.field == "reference.path"
    assert "need a co-simulation FMU (FMI 2.0 or 3.0) or an FMI 3.0 model-exchange FMU; this is FMI 2.0 " \
           "model exchange" in str(info.value)


def test_example_fmu_abstract_study_loads_next_to_the_exported_fmu(fmus):
    """examples/fmu_abstract_study.toml: the thesis study with the single-track FMU as abstract model."""
    import shutil

    from bayesval.campaign.config import load_study
    from bayesval.campaign.fmu import ABSTRACT as ROLE
    from bayesval.campaign.fmu import fmu_setup, test_case_starts

    example = Path(__file__).resolve().parents[1] / "examples" / "fmu_abstract_study.toml"
    copy = fmus / example.name
    shutil.copy(example, copy)
    study = load_study(copy)
    assert fmu_setup(study, ROLE) == fmu_setup(_study(fmus, ABSTRACT), ROLE)
    assert test_case_starts(study) == {"TC1": {"Ccy11": 5.32}, "TC2": {"Ccy11": 10.64},
                                       "TC3": {"Ccy11": 2.66}}
