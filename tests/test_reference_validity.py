"""The reference model's validity envelope: load-transfer and roll outputs, the four conditions (wheel
lift, rollover, tyre saturation on every axle of a unit, jack-knife), their exclusion from d, the
study option that keeps them, the campaign summary and the warning of ``bayesval simulate``."""

from __future__ import annotations

import math
import re
import textwrap

import numpy as np
import pytest
from scipy.optimize import brentq
from typer.testing import CliRunner

from bayesval.campaign import load_campaign, loads_study, run_campaign
from bayesval.campaign.differences import (
    FLAG_EXCLUDED,
    FLAG_OUTSIDE_VALIDITY,
    FLAG_OUTSIDE_VALIDITY_KEPT,
    summarise,
)
from bayesval.cli import app
from bayesval.errors import ParameterError
from bayesval.manoeuvres import KMH, ConstantSteer, NinetyDegreeTurn
from bayesval.study import campaign_d
from bayesval.vehicles.csvio import read_run_csv, write_run_csv
from bayesval.vehicles.reference import ReferenceModel
from bayesval.vehicles.reference.validity import (
    JACKKNIFE,
    JACKKNIFE_ARTICULATION,
    ROLLOVER,
    SATURATION_SLOPE,
    TYRE_SATURATION,
    WHEEL_LIFT,
    reason_lines,
)
from bayesval.vehicles.reference_params import ReferenceParams
from bayesval.vehicles.tyres import (
    MagicFormulaLateral,
    cornering_stiffness,
    lateral_force,
    saturated_nb,
    slope_ratio,
)

#: a laden truck at 80 km/h: `bayesval simulate --model reference --steer-rad 0.3 --speed-kmh 80
#: --payload 1` (the default manoeuvre, the 90° turn's steering profile at 0.3 rad)
LADEN_80 = NinetyDegreeTurn(amplitude=0.3, speed=80 * KMH)


def times(reason: str) -> list[float]:
    return [float(x) for x in re.findall(r"at t = ([0-9.]+) s", reason)]


@pytest.fixture(scope="module")
def model() -> ReferenceModel:
    return ReferenceModel()


# ------------------------------------------------------------------------------ outputs: LTR, roll
def test_load_transfer_ratio_per_axle_group_equals_the_suspension_roll_moment_in_a_steady_turn():
    # with the roll centres on the ground the load transfer of an axle is its suspension roll moment
    # over its track, k phi / T (roll rate ~0 in the steady turn), so LTR = 2 k phi / (T Fz)
    p = ReferenceParams(h_rc11=1e-9, h_rc12=1e-9, h_rc2=1e-9)
    payload = np.array([0.0, 1.0])
    run = ReferenceModel(p).simulate({"payload_fraction": payload}, ConstantSteer())
    fz = p.static_axle_loads(payload)
    roll1, roll2 = run["roll1"].values[:, -1], run["roll2"].values[:, -1]
    expected = {"steer": 2 * p.k_roll11 * roll1 / (p.track11 * fz[:, 0]),
                "drive": 2 * p.k_roll12 * roll1 / (p.track12 * fz[:, 1]),
                "tridem": 2 * 3 * p.k_roll2 * roll2 / (p.track2 * fz[:, 2:].sum(1))}
    for group, value in expected.items():
        assert np.all(value > 0.02)
        np.testing.assert_allclose(run[f"ltr_{group}"].values[:, -1], value, rtol=1e-6, err_msg=group)
    for name in ("roll1", "roll2", "ltr_steer", "ltr_drive", "ltr_tridem"):
        assert run[name].attrs["units"] in ("rad", "1")


def test_roll_and_load_transfer_reach_the_run_csv_with_the_validity_lines(model, tmp_path):
    run = model.simulate({"payload_fraction": np.array([1.0, 0.0])}, LADEN_80)
    path = tmp_path / "run.csv"
    write_run_csv(run, path, LADEN_80)
    back, _ = read_run_csv(path)
    for name in ("roll1", "roll2", "ltr_steer", "ltr_drive", "ltr_tridem"):
        np.testing.assert_allclose(back[name].values, run[name].values, rtol=1e-9, atol=1e-12, err_msg=name)
        assert back[name].attrs["units"] == run[name].attrs["units"]
    np.testing.assert_array_equal(back["validity"].values, run["validity"].values)
    np.testing.assert_allclose(back["validity_time"].values, run["validity_time"].values)
    assert list(back["validity_reason"].values) == list(run["validity_reason"].values)


# ------------------------------------------------------------------------------ the conditions
def test_a_laden_truck_at_80_kmh_lifts_its_drive_wheels_and_is_flagged(model):
    run = model.simulate({"payload_fraction": np.array([1.0])}, LADEN_80)
    assert not run["failed"].values[0]                       # the run completes …
    assert run["validity"].values[0] & WHEEL_LIFT            # … outside the envelope
    assert run["validity_time"].values[0] == pytest.approx(3.49, abs=0.05)
    first = reason_lines(run["validity_reason"].values[0])[0]
    assert first.startswith("wheel lift") and "drive" in first and times(first) == [3.49]
    k = int(round(3.49 / 0.01))
    assert abs(run["ltr_drive"].values[0, k]) == pytest.approx(1.0, abs=1e-9)
    assert abs(run["ltr_drive"].values[0, k - 1]) < 1.0
    # the same truck on a constant 0.3 rad steer lifts sooner (on the ramp)
    steady = model.simulate({"payload_fraction": np.array([1.0])},
                            ConstantSteer(amplitude=0.3, speed=80 * KMH))
    assert steady["validity"].values[0] & WHEEL_LIFT and 2.0 < steady["validity_time"].values[0] < 3.0


def test_the_thesis_turn_stays_inside_the_envelope_at_every_payload(model):
    run = model.simulate({"payload_fraction": np.linspace(0.0, 1.0, 11)}, NinetyDegreeTurn())
    assert np.all(run["validity"].values == 0)
    assert np.all(np.isnan(run["validity_time"].values))
    assert list(run["validity_reason"].values) == [""] * 11
    assert run["validity"].attrs["flag_meanings"] == "wheel_lift rollover tyre_saturation jackknife"
    assert np.abs(run["ltr_tridem"].values).max() < 0.5      # far from lift


def test_rollover_is_flagged_at_the_failure_time(model):
    run = model.simulate({"payload_fraction": np.array([1.0]), "payload_cog_height": np.array([40.0])},
                         NinetyDegreeTurn())
    assert run["failed"].values[0] and run["validity"].values[0] & ROLLOVER
    rollover = next(r for r in reason_lines(run["validity_reason"].values[0]) if r.startswith("rollover"))
    failure_time = float(re.search(r"t = ([0-9.]+) s", run["failure_reason"].values[0]).group(1))
    assert times(rollover) == [failure_time]
    assert run["validity"].values[0] & WHEEL_LIFT              # the wheels lifted before it rolled over
    assert run["validity_time"].values[0] < failure_time


def test_tyre_saturation_on_a_low_friction_road(model):
    run = model.simulate({"payload_fraction": np.array([0.0, 1.0, 0.0]),
                          "mu_road": np.array([0.1, 0.1, 0.8])}, NinetyDegreeTurn())
    flags = run["validity"].values
    assert flags.tolist() == [TYRE_SATURATION, TYRE_SATURATION, 0]
    for reason in run["validity_reason"].values[:2]:
        assert reason.startswith("tyre saturation on every axle of the tractor")
        assert 4.0 < times(reason)[0] < 5.0                  # on the 90° turn's ramp (2–4.5 s)
    # a linear tyre never saturates
    linear = ReferenceModel(ReferenceParams(linear_tyres=True)).simulate(
        {"payload_fraction": np.array([0.0]), "mu_road": np.array([0.1])}, NinetyDegreeTurn())
    assert linear["validity"].values[0] == 0


def test_jackknife_when_the_turn_is_tighter_than_the_semitrailer_can_follow(model):
    # 0.6 rad at 10 km/h: the king pin runs on a circle smaller than the 8.1 m king pin–tridem
    # distance, so the semitrailer has no steady state and folds onto the tractor
    man = ConstantSteer(amplitude=0.6, speed=10 * KMH, duration=20.0)
    run = model.simulate({"payload_fraction": np.array([0.0])}, man)
    assert run["validity"].values[0] & JACKKNIFE
    art = np.abs(run["articulation"].values[0])
    k = int(np.argmax(art > JACKKNIFE_ARTICULATION))
    assert art[k - 1] <= math.pi / 2 < art[k]
    jack = next(r for r in reason_lines(run["validity_reason"].values[0]) if r.startswith("jack-knife"))
    assert times(jack) == [pytest.approx(run["time"].values[k])]


# ------------------------------------------------------------------------------ the saturation rule
@pytest.mark.parametrize("pcy1", [0.54764, 1.3])
def test_slope_ratio_is_the_numerical_slope_of_the_force_curve_over_ky(pcy1):
    tyre = MagicFormulaLateral(PCY1=pcy1)
    alpha = np.linspace(-0.6, 0.6, 241)
    for fz, lky, lmu in ((16000.0, 0.79, 0.72), (34000.0, 0.78, 0.3)):
        h = 1e-6
        slope = (lateral_force(alpha + h, fz, tyre, lky=lky, lmu=lmu)
                 - lateral_force(alpha - h, fz, tyre, lky=lky, lmu=lmu)) / (2 * h)
        ky = cornering_stiffness(fz, tyre, lky=lky)
        np.testing.assert_allclose(slope_ratio(alpha, fz, tyre, lky=lky, lmu=lmu), slope / ky, atol=1e-6)
        # the fast test agrees with the ratio everywhere, also where its bound does not decide
        tp = tyre.packed()
        fast = [saturated_nb(a, fz, tp, lky, lmu, SATURATION_SLOPE) for a in alpha]
        assert fast == list(slope_ratio(alpha, fz, tyre, lky=lky, lmu=lmu) <= SATURATION_SLOPE)


def test_a_peaked_force_curve_saturates_before_its_peak_at_over_90_percent_of_its_force():
    tyre = MagicFormulaLateral(PCY1=1.3)
    fz, lky, lmu = 25000.0, 0.8, 0.7
    a = np.linspace(0.0, 0.8, 80001)
    peak = a[np.argmax(lateral_force(a, fz, tyre, lky=lky, lmu=lmu))]
    at_zero = brentq(lambda x: slope_ratio(x, fz, tyre, lky=lky, lmu=lmu), 0.01, 0.8)
    assert at_zero == pytest.approx(peak, abs=2e-5)
    onset = brentq(lambda x: slope_ratio(x, fz, tyre, lky=lky, lmu=lmu) - SATURATION_SLOPE, 0.01, peak)
    assert onset < peak
    force = lateral_force(np.array([onset, peak]), fz, tyre, lky=lky, lmu=lmu)
    assert 0.9 * force[1] < force[0] < force[1]


def test_the_default_tyre_has_no_peak_and_saturates_near_tan_alpha_0_2():
    p = ReferenceParams()
    lky, lmu = p.ky_scales(), p.mu_road / p.tyre.PDY1
    for fz, scale in ((27969.0, lky[0]), (16455.0, lky[4])):
        a = np.linspace(0.0, 3.0, 3001)
        assert np.all(np.diff(lateral_force(a, fz, lky=scale, lmu=lmu)) > 0)      # monotone: no peak
        onset = brentq(lambda x, fz=fz, s=scale: slope_ratio(x, fz, lky=s, lmu=lmu) - SATURATION_SLOPE,
                       0.01, 1.0)
        assert 0.19 < onset < 0.23


# ------------------------------------------------------------------------------ the campaign
def _study(samples: int = 12, option: str = "") -> str:
    return textwrap.dedent(f"""\
        name = "low-friction"
        seed = 7
        samples = {samples}
        chunk_size = {samples}
        [manoeuvre]
        name = "ninety-degree-turn"
        [[test_cases]]
        name = "TC1"
        [uncertain.payload_fraction]
        distribution = "uniform"
        [uncertain.mu_road]
        distribution = "uniform"
        loc = 0.05
        scale = 0.45
        [metrics]
        peak_yaw_rate_tractor = {{ epsilon = 0.06 }}
        peak_low_speed_offtracking = {{ epsilon = 0.06 }}
        [differences]
        {option}
        [timeseries]
        samples = "none"
        """)


@pytest.fixture(scope="module")
def campaigns(tmp_path_factory):
    out = {}
    for name, option in (("exclude", ""), ("keep", 'outside_validity = "keep"')):
        study = loads_study(_study(option=option), source=f"{name}.toml")
        out[name] = run_campaign(study, tmp_path_factory.mktemp(name), workers=0, progress=False)
    return out


def test_samples_outside_the_envelope_are_flagged_and_excluded_from_d(campaigns):
    ds = campaigns["exclude"]
    outside = ds["validity_reference"].values != 0
    assert 0 < outside.sum() < outside.size
    assert all(r.startswith("tyre saturation") for r in ds["validity_reason_reference"].values[outside])
    assert np.all(np.isfinite(ds["validity_time_reference"].values[outside]))
    flags = ds["flags"].values                                  # (sample, test_case, metric)
    assert np.all((flags[outside] & FLAG_OUTSIDE_VALIDITY) != 0)
    assert np.all((flags[outside] & FLAG_EXCLUDED) != 0)
    assert np.all((flags[~outside] & (FLAG_OUTSIDE_VALIDITY | FLAG_OUTSIDE_VALIDITY_KEPT)) == 0)
    assert np.all(np.isfinite(ds["d"].values[outside]))       # stored, not used
    s = summarise(ds["d"], ds["flags"])
    assert np.all(s["outside_validity"].values == outside.sum())
    assert np.all(s["n"].values == (~outside).sum())
    for metric in ds["metric"].values:
        d, usable, notes = campaign_d(ds, "TC1", str(metric))
        np.testing.assert_array_equal(usable, ~outside)
        assert any("excluded" in note for note in notes)
        inside = ds["d"].sel(test_case="TC1", metric=metric).values[~outside]
        assert s["mean"].sel(test_case="TC1", metric=metric) == pytest.approx(inside.mean(), rel=1e-12)


def test_the_keep_option_keeps_them_in_d_and_still_marks_them(campaigns):
    excl, keep = campaigns["exclude"], campaigns["keep"]
    outside = keep["validity_reference"].values != 0
    np.testing.assert_array_equal(outside, excl["validity_reference"].values != 0)
    np.testing.assert_array_equal(keep["d"].values, excl["d"].values)      # the same numbers
    flags = keep["flags"].values
    assert np.all((flags[outside] & FLAG_OUTSIDE_VALIDITY_KEPT) != 0)
    assert np.all((flags & FLAG_EXCLUDED) == 0)
    s = summarise(keep["d"], keep["flags"])
    assert np.all(s["n"].values == outside.size) and np.all(s["outside_validity"].values == outside.sum())
    d, usable, _ = campaign_d(keep, "TC1", "peak_yaw_rate_tractor")
    assert usable.all()


def test_the_option_is_checked_and_named():
    with pytest.raises(ParameterError) as err:
        loads_study(_study(option='outside_validity = "drop"'), source="s.toml")
    assert err.value.field == "differences.outside_validity" and "s.toml, line" in str(err.value)


def test_campaign_summary_counts_them_per_condition(tmp_path):
    study = tmp_path / "s.toml"
    study.write_text(_study(samples=6))
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["campaign", str(study), "--out", str(out), "--workers", "0",
                                   "--no-progress"])
    assert res.exit_code == 0, res.output
    n = int((load_campaign(out)["validity_reference"].values != 0).sum())
    assert n > 0
    assert "validity envelope (excluded from d)" in res.output
    rows = {line.split("│")[1].strip(): line.split("│")[2].strip() for line in res.output.splitlines()
            if line.count("│") == 4}
    assert rows["tyre saturation"] == str(n) and rows["wheel lift"] == "0" and rows["any"] == str(n)


# ------------------------------------------------------------------------------ bayesval simulate
def test_simulate_warns_on_stderr_naming_the_condition_and_its_time(tmp_path):
    out = tmp_path / "run.csv"
    res = CliRunner().invoke(app, ["simulate", "--model", "reference", "--out", str(out),
                                   "--steer-rad", "0.3", "--speed-kmh", "80", "--payload", "1"])
    assert res.exit_code == 0, res.output
    assert out.exists() and "wrote" in res.stdout and "warning" not in res.stdout
    lines = res.stderr.splitlines()
    assert lines and all(line.startswith("warning: ") for line in lines)
    assert "wheel lift" in lines[0] and "at t = 3.49 s" in lines[0]
    quiet = CliRunner().invoke(app, ["simulate", "--model", "reference", "--out", str(out), "--payload", "1"])
    assert quiet.exit_code == 0 and quiet.stderr == ""


@pytest.mark.slow
def test_the_default_study_is_inside_the_envelope_and_its_d_is_unchanged(tmp_path):
    from pathlib import Path

    ds = run_campaign(None, tmp_path / "demo", workers=0, progress=False)
    assert np.all(ds["validity_reference"].values == 0)
    assert np.all((ds["flags"].values & (FLAG_OUTSIDE_VALIDITY | FLAG_OUTSIDE_VALIDITY_KEPT)) == 0)
    pinned = np.load(Path(__file__).resolve().parent / "data" / "demo_d.npz")
    np.testing.assert_array_equal(ds["payload_fraction"].values, pinned["payload_fraction"])
    for key in pinned.files:
        if key != "payload_fraction":
            tc, metric = key.split("/")
            # the fixture was written on another machine; libm and CPU differ in the last bits (1.6e-11
            # relative measured; 2.4e-15 absolute on a d of 2e-6, 1.2e-9 relative), while an envelope
            # that changed d would move it by far more
            np.testing.assert_allclose(ds["d"].sel(test_case=tc, metric=metric).values, pinned[key],
                                       rtol=1e-9, atol=1e-12, err_msg=key)
