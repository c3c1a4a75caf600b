"""Recorded runs as the reference (``[reference] model = "recorded"``): the same d as the built-in
reference on its runs exported in TruckSim-style names and non-SI units (CSV, MDF4, Parquet), resampling,
every bad input with its message, and the campaign's tidy table (``--export``)."""

from __future__ import annotations

import importlib.resources
import json
import re

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from bayesval.campaign import load_campaign, loads_study, run_campaign
from bayesval.campaign.config import StudyConfigError
from bayesval.campaign.export import export_table, tidy_table
from bayesval.campaign.plugins import make_reference
from bayesval.campaign.recorded_export import TRUCKSIM_STYLE, channels_toml, export_runs
from bayesval.campaign.sampling import draw_samples
from bayesval.cli import app
from bayesval.errors import ParameterError
from bayesval.vehicles.outputs import AXLES
from bayesval.vehicles.reference import ReferenceModel

N = 6
BASE = importlib.resources.files("bayesval").joinpath("studies", "thesis_90deg_turn.toml").read_text()
BUILTIN_REF = '[reference]\nmodel = "builtin"\n\n[reference.params]\n'


def builtin_text(samples: int = N) -> str:
    text = BASE.replace("samples = 1000", f"samples = {samples}")
    return text.replace("chunk_size = 250", "chunk_size = 4")


def recorded_text(index: str = "runs/index.csv", channels: dict | None = None, samples: int | None = None,
                  ) -> str:
    text = builtin_text().replace(f"samples = {N}\n", "" if samples is None else f"samples = {samples}\n")
    assert BUILTIN_REF in text
    ref = f'[reference]\nmodel = "recorded"\nindex = "{index}"\n' + channels_toml(channels or TRUCKSIM_STYLE)
    return text.replace(BUILTIN_REF, ref)


@pytest.fixture(scope="module")
def reference():
    """The built-in study's first N samples and the built-in reference's runs of them (dt 0.01 s)."""
    study = loads_study(builtin_text())
    values = draw_samples(study.spec.uncertain, np.arange(N), study.spec.seed)
    run = ReferenceModel().simulate(values, study.manoeuvre, study.spec.dt)
    return study, values, run


@pytest.fixture(scope="module")
def builtin_campaign(reference, tmp_path_factory):
    return run_campaign(reference[0], tmp_path_factory.mktemp("builtin") / "out", progress=False)


def recorded_study(tmp_path, reference, **export):
    _, values, run = reference
    export_runs(run, values, tmp_path / "runs", **export)
    return loads_study(recorded_text(), source=str(tmp_path / "study.toml"), base_dir=tmp_path)


# ------------------------------------------------------------------------ same d as the built-in one
@pytest.mark.parametrize("formats", [("mf4", "csv"), ("parquet",)])
def test_recorded_runs_give_the_builtin_references_d(tmp_path, reference, builtin_campaign, formats):
    study = recorded_study(tmp_path, reference, formats=formats)
    assert study.n_samples == N  # the samples are the index rows
    rec = run_campaign(study, tmp_path / "out", progress=False)
    ref = builtin_campaign
    np.testing.assert_array_equal(rec["payload_fraction"].values, ref["payload_fraction"].values)
    for name in ("x_I", "x_A", "d"):
        a, b = rec[name].values, ref[name].values
        assert np.isfinite(b).all()
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=0, err_msg=name)
    np.testing.assert_allclose(rec["m_add1"].values, ref["m_add1"].values, rtol=1e-12)
    np.testing.assert_array_equal(rec["flags"].values & ~1, ref["flags"].values & ~1)
    assert np.allclose(rec["source_dt_reference"].values, 0.01)


def test_units_and_names_are_converted_not_copied(tmp_path, reference):
    """The files hold deg/s, g, km/h and kN under their own names (an independent conversion)."""
    _, values, run = reference
    export_runs(run, values, tmp_path / "runs", formats=("csv",))
    frame = pd.read_csv(tmp_path / "runs" / "run0000.csv")
    np.testing.assert_allclose(frame["AVz"], np.degrees(run["yaw_rate1"].values[0]), rtol=1e-14)
    np.testing.assert_allclose(frame["Ay"], run["ay1"].values[0] / 9.80665, rtol=1e-14)
    np.testing.assert_allclose(frame["Vx"], run["vx1"].values[0] * 3.6, rtol=1e-14)
    np.testing.assert_allclose(frame["Fz_A1"], run["fz_11"].values[0] / 1000.0, rtol=1e-14)


def test_runs_at_another_rate_are_resampled_onto_the_studys_grid(tmp_path, reference):
    """Runs exported at 50 Hz: on the study's 100 Hz grid the even points are the recorded ones and
    the odd ones their midpoints (linear interpolation); the campaign summary says so."""
    _, values, run = reference
    study = recorded_study(tmp_path, reference, formats=("csv", "mf4"), step=0.02)
    loaded = make_reference(study).load(np.arange(N), study.manoeuvre, study.spec.dt)
    y = run["yaw_rate1"].values
    got = loaded["yaw_rate1"].values
    np.testing.assert_allclose(got[:, ::2], y[:, ::2], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(got[:, 1::2], 0.5 * (y[:, :-1:2] + y[:, 2::2]), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(loaded["source_dt"].values, 0.02)
    (tmp_path / "study.toml").write_text(recorded_text())
    res = CliRunner().invoke(app, ["campaign", str(tmp_path / "study.toml"), "--out", str(tmp_path / "out"),
                                   "--no-progress", "--samples", "2"])
    assert res.exit_code == 0, res.output
    assert "2 of 2 recorded reference runs were sampled at another step (0.02 s) and resampled onto the " \
           "study's grid (dt = 0.01 s) by linear interpolation" in res.output


def test_added_masses_from_recorded_static_loads(tmp_path, reference):
    """Without m_add columns, m_add,i = (ΣF_zi recorded at t = 0 − ΣF_zi unladen)/g (§4.2): with the
    built-in reference's own unladen loads (its run at p = 0) that is the built-in's m_add; a study
    takes the abstract model's unladen loads ([vehicle])."""
    from bayesval.campaign.recorded import RecordedRuns
    from bayesval.vehicles.single_track import static_axle_loads

    study0, values, run = reference
    study = recorded_study(tmp_path, reference, formats=("csv",), masses=False)
    empty = ReferenceModel().simulate({"payload_fraction": np.zeros(1)}, study.manoeuvre, study.spec.dt)
    fz0 = np.array([float(empty[f"fz_{a}"].values[0, 0]) for a in AXLES])
    made = make_reference(study)
    own = RecordedRuns(made.index, made.channels, np.array([fz0[:2].sum(), fz0[2:].sum()]))
    loaded = own.load(np.arange(N), study.manoeuvre, study.spec.dt)
    np.testing.assert_allclose(loaded["m_add1"].values, run["m_add1"].values, rtol=1e-9)
    np.testing.assert_allclose(loaded["m_add2"].values, run["m_add2"].values, rtol=1e-9)
    abstract = static_axle_loads(study.abstract_params())[0]
    np.testing.assert_allclose(made.unladen, [abstract[:2].sum(), abstract[2:].sum()], rtol=1e-15)


def test_nominal_run_is_the_run_nearest_the_nominal_values(tmp_path, reference):
    _, values, _ = reference
    study = recorded_study(tmp_path, reference, formats=("csv",))
    ref = make_reference(study)
    k = ref.nearest_run({"payload_fraction": 0.0})
    assert k == int(np.argmin(values["payload_fraction"]))


# ------------------------------------------------------------------------------------ bad inputs
def test_samples_more_than_the_index_rows_is_an_error(tmp_path, reference):
    _, values, run = reference
    export_runs(run, values, tmp_path / "runs", formats=("csv",))
    with pytest.raises(StudyConfigError, match=r"samples = 7 .*line \d+.*lists 6 recorded runs.*at most 6"):
        loads_study(recorded_text(samples=7), source="study.toml", base_dir=tmp_path)
    fewer = loads_study(recorded_text(samples=4), base_dir=tmp_path)
    assert fewer.n_samples == 4
    with pytest.raises(ParameterError, match=r"samples = 9 \(in --samples\).*lists 6 recorded runs"):
        fewer.with_samples(9)


def _load_first(study):
    return make_reference(study).load(np.arange(1), study.manoeuvre, study.spec.dt)


def _rewrite(path, frame):
    frame.to_csv(path, index=False, float_format="%.17g")


@pytest.mark.parametrize("case, pattern", [
    ("missing channel", r"reference\.channels\.yaw_rate2 = 'AVz_2' \(in .*run0000\.csv\): the run file has "
                        r"no channel 'AVz_2'"),
    ("non-monotonic", r"reference\.channels\.t = 'Time' \(in .*run0000\.csv\): the time channel is not "
                      r"strictly increasing: t = 0\.52 s follows t = 0\.53 s \(row 53\)"),
    ("short", r"reference\.channels\.t = 'Time' \(in .*run0000\.csv\): the run spans t = 0 … 10 s, shorter "
              r"than the manoeuvre's 0 … 17 s"),
    ("not numeric", r"reference\.channels\.ay1 = 'Ay' \(in .*run0000\.csv\): the channel is not numeric"),
])
def test_bad_csv_run_files(tmp_path, reference, case, pattern):
    study = recorded_study(tmp_path, reference, formats=("csv",))
    path = tmp_path / "runs" / "run0000.csv"
    frame = pd.read_csv(path)
    if case == "missing channel":
        frame = frame.drop(columns="AVz_2")
    elif case == "non-monotonic":
        frame.loc[51, "Time"] = 0.53
    elif case == "short":
        frame = frame[frame["Time"] <= 10.0]
    elif case == "not numeric":
        frame["Ay"] = frame["Ay"].astype(object)
        frame.loc[3, "Ay"] = "overload"
    _rewrite(path, frame)
    with pytest.raises(ParameterError, match=pattern):
        _load_first(study)


def test_missing_channel_in_an_mdf4_file(tmp_path, reference):
    channels = {**TRUCKSIM_STYLE, "ay2": ("Ay_trailer", "g")}
    _, values, run = reference
    export_runs(run, values, tmp_path / "runs", formats=("mf4",))
    study = loads_study(recorded_text(channels=channels), base_dir=tmp_path)
    with pytest.raises(ParameterError, match=r"reference\.channels\.ay2 = 'Ay_trailer' \(in .*run0000\.mf4\)"
                                             r": the run file has no channel 'Ay_trailer' \(it has .*Ay_2"):
        _load_first(study)


def test_a_non_finite_value_flags_the_sample_and_the_others_complete(tmp_path, reference):
    study = recorded_study(tmp_path, reference, formats=("csv",))
    path = tmp_path / "runs" / "run0001.csv"
    frame = pd.read_csv(path)
    frame.loc[300, "AVz"] = np.nan
    _rewrite(path, frame)
    loaded = make_reference(study).load(np.arange(3), study.manoeuvre, study.spec.dt)
    assert loaded["failed"].values.tolist() == [False, True, False]
    assert loaded["failure_reason"].values[1] == ("recorded run run0001.csv: channel 'AVz' (yaw_rate1) is "
                                                   "not finite at t = 3 s")


@pytest.mark.parametrize("edit, pattern", [
    (lambda f: f.assign(file=f["file"].where(f.index != 2, "gone.csv")),
     r"file = 'gone\.csv' \(in .*index\.csv\): row 3 of the index: no such run file .*gone\.csv"),
    (lambda f: f.assign(file=f["file"].where(f.index != 1, "run0001.xlsx")),
     r"file = 'run0001\.xlsx' \(in .*index\.csv\): row 2 of the index: unknown run-file format \.xlsx"),
    (lambda f: f.drop(columns="payload_fraction"),
     r"payload_fraction = None \(in .*index\.csv\): the index has no column 'payload_fraction'"),
    (lambda f: f.drop(columns="m_add2"),
     r"m_add2 = None \(in .*index\.csv\): the index gives m_add1 but not m_add2"),
    (lambda f: f.assign(payload_fraction=f["payload_fraction"].astype(object).where(f.index != 4, "heavy")),
     r"payload_fraction = 'heavy' \(in .*index\.csv\): row 5 of the index \(file 'run0004\.csv'\): not a "
     r"finite number"),
])
def test_bad_index_rows(tmp_path, reference, edit, pattern):
    _, values, run = reference
    index = export_runs(run, values, tmp_path / "runs", formats=("csv",))
    edit(pd.read_csv(index)).to_csv(index, index=False)
    with pytest.raises(ParameterError, match=pattern):
        loads_study(recorded_text(), base_dir=tmp_path)


@pytest.mark.parametrize("channels, pattern", [
    ({**TRUCKSIM_STYLE, "ay1": ("Ay", "kg")},
     r"reference\.channels\.ay1\.unit = 'kg' \(in study\.toml, line \d+\): channel 'Ay' of ay1: cannot "
     r"convert 'kg' to m/s\^2"),
    ({**TRUCKSIM_STYLE, "vx1": ("Vx", "kmh")},
     r"reference\.channels\.vx1\.unit = 'kmh' .*cannot convert 'kmh' to m/s: 'kmh' is not defined"),
    ({**TRUCKSIM_STYLE, "yaw_rate3": ("AVz_3", "deg/s")},
     r"reference\.channels\.yaw_rate3 = 'AVz_3' .*not a bayesval variable"),
    ({k: v for k, v in TRUCKSIM_STYLE.items() if k not in ("t", "fz_23")},
     r"reference\.channels = None .*no channel for \['t', 'fz_23'\]"),
])
def test_bad_channel_maps(tmp_path, reference, channels, pattern):
    _, values, run = reference
    export_runs(run, values, tmp_path / "runs", formats=("csv",))
    with pytest.raises(StudyConfigError, match=pattern):
        loads_study(recorded_text(channels=channels), source="study.toml", base_dir=tmp_path)


def test_index_and_channels_belong_to_recorded_runs_only(tmp_path):
    text = builtin_text().replace(BUILTIN_REF, '[reference]\nmodel = "builtin"\nindex = "index.csv"\n')
    only = r"reference\.index = 'index\.csv' .*only for model = 'recorded'"
    with pytest.raises(StudyConfigError, match=only):
        loads_study(text, source="study.toml")
    missing = recorded_text(index="nowhere.csv")
    with pytest.raises(StudyConfigError, match=r"reference\.index = 'nowhere\.csv' .*no such index file"):
        loads_study(missing, source="study.toml", base_dir=tmp_path)


def test_cli_prints_a_bad_run_file_as_one_line_with_exit_code_2(tmp_path, reference):
    _, values, run = reference
    index = export_runs(run, values, tmp_path / "runs", formats=("csv",))
    frame = pd.read_csv(index)
    frame.loc[0, "file"] = "missing.mf4"
    frame.to_csv(index, index=False)
    (tmp_path / "study.toml").write_text(recorded_text())
    res = CliRunner().invoke(app, ["campaign", str(tmp_path / "study.toml"), "--out", str(tmp_path / "out"),
                                   "--no-progress"])
    assert res.exit_code == 2
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: file = 'missing.mf4'"), res.output
    assert "no such run file" in lines[0] and "Traceback" not in res.output


# ---------------------------------------------------------------------------------------- export
def test_tidy_table_has_one_row_per_sample_test_case_and_metric(builtin_campaign, tmp_path):
    ds = builtin_campaign
    table = tidy_table(ds)
    assert list(table.columns) == ["sample", "test_case", "metric", "payload_fraction", "x_A", "x_I", "d"]
    assert len(table) == ds.sizes["sample"] * ds.sizes["test_case"] * ds.sizes["metric"]
    for row in table.sample(20, random_state=1).itertuples(index=False):
        at = ds.sel(sample=row.sample)
        assert row.payload_fraction == float(at["payload_fraction"])
        assert row.x_I == float(at["x_I"].sel(metric=row.metric))
        assert row.x_A == float(at["x_A"].sel(test_case=row.test_case, metric=row.metric))
        assert row.d == float(at["d"].sel(test_case=row.test_case, metric=row.metric))
        assert row.d == pytest.approx(abs(row.x_A - row.x_I) / abs(row.x_I), rel=1e-12)
    for suffix in (".csv", ".parquet"):
        path = export_table(ds, tmp_path / f"d{suffix}")
        back = pd.read_csv(path) if suffix == ".csv" else pd.read_parquet(path)
        pd.testing.assert_frame_equal(back, table, check_dtype=False)


def test_cli_export_and_a_bad_extension(tmp_path, builtin_campaign):
    study = tmp_path / "s.toml"
    study.write_text(builtin_text(samples=2))
    out = tmp_path / "out"
    bad = CliRunner().invoke(app, ["campaign", str(study), "--out", str(out), "--export", "d.xlsx"])
    assert bad.exit_code == 2 and not out.exists()
    assert re.search(r"error: export = 'd\.xlsx' \(in --export\): unknown table format '\.xlsx': give a file "
                     r"ending in \.csv or \.parquet", bad.output)
    res = CliRunner().invoke(app, ["campaign", str(study), "--out", str(out), "--no-progress",
                                   "--export", str(tmp_path / "d.parquet")])
    assert res.exit_code == 0, res.output
    table = pd.read_parquet(tmp_path / "d.parquet")
    assert len(table) == 2 * 3 * 8
    np.testing.assert_array_equal(table["d"].to_numpy(), tidy_table(load_campaign(out))["d"].to_numpy())


# --------------------------------------------------------------------------------------- example
def test_the_example_study_runs_on_generated_runs(tmp_path):
    """examples/recorded/study.toml on runs of scripts/make_recorded_example.py (50 Hz, MDF4 and CSV)."""
    import importlib.util
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("make_recorded_example",
                                                  root / "scripts" / "make_recorded_example.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    script.make_runs(tmp_path / "runs", n_runs=4)
    (tmp_path / "study.toml").write_text((root / "examples" / "recorded" / "study.toml").read_text())
    res = CliRunner().invoke(app, ["campaign", str(tmp_path / "study.toml"), "--out", str(tmp_path / "out"),
                                   "--no-progress", "--export", str(tmp_path / "d.csv")])
    assert res.exit_code == 0, res.output
    assert "4 of 4 recorded reference runs were sampled at another step (0.02 s)" in res.output
    table = pd.read_csv(tmp_path / "d.csv")
    assert len(table) == 4 * 3 * 8 and np.isfinite(table["d"]).all()
    assert sorted(p.suffix for p in (tmp_path / "runs").glob("run*")) == [".csv", ".csv", ".mf4", ".mf4"]


def test_the_study_report_and_results_say_which_runs_were_resampled(tmp_path, reference):
    recorded_study(tmp_path, reference, formats=("csv",), step=0.02)
    (tmp_path / "study.toml").write_text(recorded_text())
    out = tmp_path / "run"
    res = CliRunner().invoke(app, ["run", str(tmp_path / "study.toml"), "--out", str(out), "--no-progress",
                                   "--samples", "3"])
    assert res.exit_code == 0, res.output
    said = ("3 of 3 recorded reference runs were sampled at another step (0.02 s) and resampled onto the "
            "study's grid (dt = 0.01 s) by linear interpolation")
    assert json.loads((out / "results.json").read_text())["campaign"]["resampled"] == said
    assert said.replace("'", "&#x27;") in (out / "report.html").read_text()
