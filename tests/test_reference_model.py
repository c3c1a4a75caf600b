"""The open reference model: calibration, equilibrium, symmetry, convergence, reduction to the
abstract model, and the TC1/TC2/TC3 ordering of §5.2.2."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from bayesval.errors import ParameterError
from bayesval.manoeuvres import ConstantSteer, Manoeuvre, NinetyDegreeTurn
from bayesval.metrics import METRIC_KEYS, compute_metrics
from bayesval.vehicles import protocol
from bayesval.vehicles.inputs import DriveInputs
from bayesval.vehicles.outputs import AXLES, VARIABLES
from bayesval.vehicles.params import AbstractParams, G
from bayesval.vehicles.reference import IR1, ReferenceModel
from bayesval.vehicles.reference_params import ReferenceParams
from bayesval.vehicles.single_track import simulate_abstract
from bayesval.vehicles.tyres import cornering_stiffness

TURN = NinetyDegreeTurn()
PAYLOADS = np.array([0.0, 0.5, 1.0])
#: the reduction switches: rigid roll, no relaxation, constant (linear) cornering stiffness, the
#: abstract model's small-angle slip, and none of the longitudinal forces it neglects (§3.2.1)
REDUCED = dict(rigid_roll=True, linear_tyres=True, relaxation_length=0.0, small_angle_slip=True,
               rolling_resistance=0.0, drag_area=0.0)


@pytest.fixture(scope="module")
def model() -> ReferenceModel:
    return ReferenceModel()


@pytest.fixture(scope="module")
def turn_run(model) -> object:
    return model.simulate({"payload_fraction": PAYLOADS}, TURN)


# --------------------------------------------------------------------------------- schema, protocol
def test_satisfies_the_protocol_and_the_output_schema(model, turn_run):
    assert isinstance(model, protocol.ReferenceModel)
    assert "payload_fraction" in model.uncertain and len(model.uncertain) >= 3
    for name in (*VARIABLES, "m_add1", "m_add2", "roll1", "roll2", "ltr_steer", "ltr_drive", "ltr_tridem",
                 "failed", "failure_reason", "validity", "validity_time", "validity_reason"):
        assert name in turn_run, name
    assert turn_run["yaw_rate1"].dims == ("sample", "time")
    assert turn_run["m_add1"].dims == ("sample",)
    assert all(turn_run[v].attrs["units"] for v in (*VARIABLES, "roll1", "m_add1"))
    assert not turn_run["failed"].any()
    inputs = DriveInputs.from_run(turn_run)
    assert inputs.fz.shape == (3, 5, turn_run.sizes["time"])


# --------------------------------------------------------------------------------- calibration, loads
def test_zero_payload_axle_cornering_coefficients_equal_table_5_1(turn_run):
    p = ReferenceParams()
    target = {"11": 5.32, "12": 6.13, "21": 6.15, "22": 6.15, "23": 6.15}
    fz = p.static_axle_loads(0.0)
    lky = p.ky_scales()
    for j, a in enumerate(AXLES):
        assert float(turn_run[f"ccy_{a}"][0]) == pytest.approx(target[a], rel=1e-12)
        n = 2 * p.TYRES_PER_SIDE[j]           # recompute from the tyre model itself
        ky_axle = n * cornering_stiffness(fz[j] / n, p.tyre, lky=lky[j])
        assert ky_axle / fz[j] == pytest.approx(target[a], rel=1e-12)
    # the scale factors stay physical (the measured tyre is a little stiffer than Table 5.1)
    assert np.all((lky > 0.6) & (lky < 1.0))


def test_static_loads_sum_to_the_total_weight_and_match_table_5_1_masses(turn_run):
    p = ReferenceParams()
    fz = p.static_axle_loads(np.linspace(0, 1, 11))
    total = (p.m1 + p.m2 + np.linspace(0, 1, 11) * p.payload_max) * G
    np.testing.assert_allclose(fz.sum(-1), total, rtol=1e-12)
    fz0 = p.static_axle_loads(0.0)
    assert fz0.sum() / G == pytest.approx(p.m1 + p.m2, rel=1e-12)
    # tractor carries its own weight plus the king-pin load; the tridem shares equally
    assert fz0[:2].sum() == pytest.approx(p.m1 * G + p.fifth_wheel_load(0.0), rel=1e-12)
    assert fz0[2] == fz0[3] == fz0[4]
    for j, a in enumerate(AXLES):
        np.testing.assert_allclose(turn_run[f"fz_{a}"].values, p.static_axle_loads(PAYLOADS)[:, j:j + 1]
                                   * np.ones(turn_run.sizes["time"]), rtol=1e-12)


def test_payload_moves_load_onto_the_tractor(turn_run):
    p = ReferenceParams()
    fz = p.static_axle_loads(np.linspace(0, 1, 11))
    assert np.all(np.diff(fz[:, 0]) > 0) and np.all(np.diff(fz[:, 1]) > 0)
    m_add1 = turn_run["m_add1"].values
    m_add2 = turn_run["m_add2"].values
    assert m_add1[0] == 0 and m_add2[0] == 0
    assert np.all(np.diff(m_add1) > 0)
    np.testing.assert_allclose(m_add1 + m_add2, PAYLOADS * 24000.0, rtol=1e-12)
    # full payload: a plausible European 40 t combination (drive axle below the 11.5 t limit)
    assert 10000 < fz[-1, 1] / G < 11500


# --------------------------------------------------------------------------------- invariants
def test_zero_steer_drives_a_straight_line(model):
    run = model.simulate({"payload_fraction": PAYLOADS}, Manoeuvre(duration=5.0))
    for v in ("yaw_rate1", "yaw_rate2", "ay1", "ay2", "articulation", "y_front_axle", "y_rear_axle",
              "roll1", "roll2", "ltr_steer", "ltr_drive", "ltr_tridem", "vy1"):
        assert np.all(run[v].values == 0.0), v
    x = run["x_front_axle"].values
    assert np.all(np.diff(x, axis=1) > 0)
    vx = run["vx1"].values
    assert np.abs(vx - vx[:, :1]).max() < 1e-9 * vx.max()      # starts at the controller's equilibrium


def test_mirror_symmetry(model, turn_run):
    mirrored = model.simulate({"payload_fraction": PAYLOADS}, NinetyDegreeTurn(amplitude=-0.07))
    for v in ("steer", "yaw_rate1", "yaw_rate2", "ay1", "ay2", "articulation", "y_front_axle",
              "y_rear_axle", "vy1", "roll1", "roll2", "ltr_steer", "ltr_drive", "ltr_tridem"):
        scale = np.abs(turn_run[v].values).max()
        np.testing.assert_allclose(mirrored[v].values, -turn_run[v].values, atol=1e-10 * scale, err_msg=v)
    for v in ("vx1", "x_front_axle", "x_rear_axle", "fz_11"):
        np.testing.assert_allclose(mirrored[v].values, turn_run[v].values, rtol=1e-12, err_msg=v)


def test_left_turn_rolls_outward_and_transfers_load_to_the_right(turn_run):
    i = int(np.argmax(turn_run["ay1"].values[0]))
    assert turn_run["ay1"].values[0, i] > 0
    assert np.all(turn_run["roll1"].values[:, i] > 0) and np.all(turn_run["roll2"].values[:, i] > 0)
    for group in ("steer", "drive", "tridem"):
        assert np.all(turn_run[f"ltr_{group}"].values[:, i] > 0), group
    # a higher, heavier payload rolls the semitrailer further
    assert np.all(np.diff(np.abs(turn_run["roll2"].values).max(1)) > 0)
    assert np.all(np.isnan(turn_run["wheel_lift_time"].values))


def test_speed_is_held_near_30_kmh(turn_run):
    vx = turn_run["vx1"].values
    assert np.all(np.abs(vx - 30 / 3.6) < 0.05)


def _kinematic_articulation(p: ReferenceParams, delta: float) -> float:
    """Steady low-speed articulation [rad] of a tractor-semitrailer without tyre slip: drive axle on
    radius R = (l11 + l12)/tan(delta), fifth wheel e = l12 - lc12 ahead of it, trailer axle
    L2 = lc21 + l22 behind the king pin. The king-pin velocity leads the tractor heading by
    atan(e/R) and the semitrailer heading by asin(L2 / hypot(R, e)), so theta is their difference."""
    r12 = (p.l11 + p.l12) / math.tan(delta)
    e = p.l12 - p.lc12
    return math.asin((p.lc21 + p.l22) / math.hypot(r12, e)) - math.atan(e / r12)


LOW_SPEED = ConstantSteer(amplitude=0.1, speed=0.5, duration=160.0, t_start=1.0, ramp=2.0)


def test_low_speed_steady_turn_matches_kinematic_articulation():
    # the tridem collapsed onto its centre (no scrub), vanishing track widths (no scrub of the
    # parallel-steered front wheels) and no longitudinal resistances make the low-speed turn
    # kinematic up to slip angles of ay/(g Ccy) ~ 1e-4 rad (ay = v^2/R = 0.007 m/s^2)
    p = ReferenceParams().with_overrides(l21=2.65, l22=2.66, l23=2.67, rolling_resistance=0.0, drag_area=0.0,
                                         track11=1e-3, track12=1e-3, track2=1e-3)
    run = ReferenceModel(p).simulate({"payload_fraction": np.array([0.0, 1.0])}, LOW_SPEED, dt=0.02)
    np.testing.assert_allclose(run["articulation"].values[:, -1], _kinematic_articulation(p, 0.1), rtol=1e-3)


def test_tridem_scrub_increases_the_low_speed_articulation(model):
    # the outer tridem axles slip in opposite directions; their couple, which resists the
    # semitrailer's yaw, is reacted by an outward king-pin force that the tractor's drive axle must
    # balance with an outward slip angle -- a "rear steer" that tightens the tractor's turn, so the
    # combination articulates more than the kinematic value
    run = model.simulate({"payload_fraction": np.array([0.0])}, LOW_SPEED, dt=0.02)
    theta = float(run["articulation"].values[0, -1])
    kinematic = _kinematic_articulation(ReferenceParams(), 0.1)
    assert 1.01 * kinematic < theta < 1.1 * kinematic


# --------------------------------------------------------------------------------- numerics
def test_step_halving_changes_every_metric_by_less_than_0_1_percent(model):
    samples = {"payload_fraction": np.array([0.0, 1.0])}
    m1 = compute_metrics(model.simulate(samples, TURN, dt=0.01), TURN)
    m2 = compute_metrics(model.simulate(samples, TURN, dt=0.005), TURN)
    for k in METRIC_KEYS:
        rel = np.abs(m1[k].values - m2[k].values) / np.abs(m2[k].values)
        assert np.all(rel < 1e-3), (k, rel)


def test_compiled_rk4_matches_an_adaptive_solve_ivp_of_the_same_rhs(model, turn_run):
    f, x0 = model.rhs_callable({"payload_fraction": 0.5}, TURN)
    t = turn_run["time"].values
    sol = solve_ivp(f, (0.0, t[-1]), x0, method="DOP853", rtol=1e-9, atol=1e-11, t_eval=t[::50])
    assert sol.success
    np.testing.assert_allclose(sol.y[IR1], turn_run["yaw_rate1"].values[1, ::50], atol=2e-8)  # measured 2e-9


# --------------------------------------------------------------------------------- reduction
def _rel_metric_diff(ref_run, abs_run) -> dict[str, float]:
    mr = compute_metrics(ref_run, TURN)
    ma = compute_metrics(abs_run, TURN)
    return {k: float(np.max(np.abs(ma[k].values - mr[k].values) / np.abs(mr[k].values))) for k in METRIC_KEYS}


def test_reduced_reference_reproduces_the_abstract_model():
    # with a vanishing track width the reduced reference is the single-track model: the two
    # independent implementations must agree to the integration accuracy
    params = ReferenceParams().with_overrides(**REDUCED, track11=1e-3, track12=1e-3, track2=1e-3)
    ref = ReferenceModel(params).simulate({"payload_fraction": np.array([0.0])}, TURN)
    ab = simulate_abstract(AbstractParams(), TURN, inputs=DriveInputs.from_run(ref))
    diff = _rel_metric_diff(ref, ab)
    assert max(diff.values()) < 1e-5, diff
    np.testing.assert_allclose(ab["yaw_rate1"].values, ref["yaw_rate1"].values, atol=1e-8)


def test_reduction_residual_with_real_track_widths_is_the_two_track_slip_effect():
    # left and right wheels see longitudinal speeds u -/+ (T/2) r, which scales the axle's mean
    # kinematic angle (v + x r)/u by 1/(1 - (T r / 2u)^2) ~ 1 + 3.5e-4; on the steer axle that
    # angle (~0.06 rad) is 2.4x the slip, so the front force changes by ~0.08 % -- below 0.2 %
    ref = ReferenceModel(ReferenceParams().with_overrides(**REDUCED)).simulate(
        {"payload_fraction": np.array([0.0])}, TURN)
    ab = simulate_abstract(AbstractParams(), TURN, inputs=DriveInputs.from_run(ref))
    diff = _rel_metric_diff(ref, ab)
    assert max(diff.values()) < 2e-3, diff


# --------------------------------------------------------------------------------- §5.2.2 test cases
@pytest.fixture(scope="module")
def zero_payload_comparison(turn_run):
    ref = turn_run.isel(sample=[0])
    inputs = DriveInputs.from_run(ref)
    mr = compute_metrics(ref, TURN)
    out = {}
    for name, ccy11 in (("TC1", 5.32), ("TC2", 10.64), ("TC3", 2.66)):
        ab = simulate_abstract(AbstractParams(Ccy11=ccy11), TURN, inputs=inputs)
        out[name] = compute_metrics(ab, TURN)
    return mr, out


def test_calibrated_abstract_model_is_within_a_few_percent_at_zero_payload(zero_payload_comparison):
    mr, out = zero_payload_comparison
    tol = {k: 0.03 for k in METRIC_KEYS}
    tol.update(rise_time_lat_acc_tractor=0.05, rise_time_lat_acc_trailer=0.05,
               peak_low_speed_offtracking=0.08)   # small (0.45 m) and sensitive: see the docs
    for k in METRIC_KEYS:
        rel = abs(float(out["TC1"][k][0]) / float(mr[k][0]) - 1)
        assert rel < tol[k], (k, rel)


@pytest.mark.parametrize("key", ["peak_yaw_rate_tractor", "peak_yaw_rate_trailer", "peak_lat_acc_tractor",
                                 "peak_lat_acc_trailer"])
def test_doubled_ccy11_overestimates_and_halved_underestimates(zero_payload_comparison, key):
    mr, out = zero_payload_comparison
    ref = float(mr[key][0])
    assert float(out["TC2"][key][0]) > 1.1 * ref
    assert float(out["TC3"][key][0]) < 0.9 * ref


# --------------------------------------------------------------------------------- bad input, failures
@pytest.mark.parametrize("samples, field", [
    ({"payload_fraction": [0.2, 1.2]}, "payload_fraction[1]"),
    ({"payload_fraction": [-0.1]}, "payload_fraction[0]"),
    ({"payload_fraction": [0.1, np.nan]}, "payload_fraction[1]"),
    ({"payload": [0.5]}, "payload"),
    ({"payload_fraction": [0.5], "mu_road": [0.0]}, "mu_road[0]"),
    ({"payload_fraction": [0.5, 0.2], "mu_road": [0.8]}, "mu_road"),
    ({}, "samples"),
])
def test_bad_samples_raise_parameter_error_before_integration(model, samples, field):
    with pytest.raises(ParameterError) as err:
        model.simulate(samples, TURN)
    assert err.value.field == field


class _BrokenSteer(Manoeuvre):
    def steer(self, t):
        return np.where(np.asarray(t) > 3.0, np.nan, 0.0)


def test_non_finite_steering_is_rejected_before_integration(model):
    with pytest.raises(ParameterError) as err:
        model.simulate({"payload_fraction": [0.5]}, _BrokenSteer(duration=5.0))
    assert err.value.field == "steer" and "t = 3.005 s" in err.value.reason


def test_bad_parameters_name_the_field():
    with pytest.raises(ParameterError) as err:
        ReferenceParams().with_overrides(source="study.toml", m1=-5.0)
    assert err.value.field == "m1" and err.value.source == "study.toml" and "m1 = -5.0" in str(err.value)
    with pytest.raises(ParameterError) as err:
        ReferenceParams().with_overrides(k_rol11=1.0)
    assert err.value.field == "k_rol11"
    with pytest.raises(ParameterError):
        ReferenceParams(relaxation_length=-0.1)
    assert ReferenceParams().with_overrides(relaxation_length=0, rigid_roll=1).rigid_roll is True


def test_a_rolling_over_sample_is_flagged_and_the_others_complete(model):
    run = model.simulate({"payload_fraction": np.array([0.5, 1.0, 0.0]),
                          "payload_cog_height": np.array([2.0, 40.0, 2.0])}, TURN)
    failed = run["failed"].values
    assert failed.tolist() == [False, True, False]
    assert "rolled over" in run["failure_reason"].values[1]
    assert run["failure_reason"].values[0] == ""
    assert np.isfinite(run["yaw_rate1"].values[[0, 2]]).all()
    assert np.isnan(run["yaw_rate1"].values[1, -1])
    assert np.isfinite(run["wheel_lift_time"].values[1])     # a wheel lifts before it rolls over


def test_an_unstable_integration_is_reported_as_diverged_with_its_time():
    # a 0.1 mm relaxation length makes the slip lag far too stiff for RK4 at dt = 0.01 s
    run = ReferenceModel(ReferenceParams(relaxation_length=1e-4)).simulate(
        {"payload_fraction": np.array([0.0, 1.0])}, TURN)
    assert run["failed"].values.all()
    for reason in run["failure_reason"].values:
        assert reason.startswith("non-finite state") and "t = " in reason
    assert np.isnan(run["yaw_rate1"].values[:, -1]).all() and np.isnan(run["fz_11"].values[:, -1]).all()


def test_per_sample_payload_position_and_friction_act_as_expected(model):
    run = model.simulate({"payload_fraction": np.array([1.0, 1.0, 1.0, 1.0]),
                          "payload_position": np.array([3.0, 6.0, 5.2, 5.2]),
                          "mu_road": np.array([0.8, 0.8, 0.8, 0.3])}, TURN)
    m_add1 = run["m_add1"].values
    assert m_add1[0] > m_add1[2] > m_add1[1]                # load further back: less on the tractor
    np.testing.assert_allclose(run["m_add1"].values + run["m_add2"].values, 24000.0, rtol=1e-12)
    np.testing.assert_allclose(run["mu_road"].values, [0.8, 0.8, 0.8, 0.3])
    # on a low-friction road the tyres saturate: smaller peak lateral acceleration for the same steer
    peak = np.abs(run["ay1"].values).max(1)
    assert peak[3] < peak[2]


def test_the_off_tracking_difference_is_mostly_the_tyre_curve_not_relaxation_or_roll():
    """The attribution in docs/reference-model.md and docs/thesis-comparison.md, as the script that
    measures it (scripts/reference_ablation.py) computes it."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "scripts" / "reference_ablation.py"
    spec = importlib.util.spec_from_file_location("reference_ablation", path)
    ablation = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ablation)
    from bayesval.campaign import load_study

    study = load_study()
    base = ReferenceParams()
    key = "peak_low_speed_offtracking"
    full = ablation.differences(study, base)[key]
    share = {name: full - ablation.differences(study, dataclasses.replace(base, **change))[key]
             for name, change in ablation.VARIANTS.items() if change}
    saturation = share["without tyre saturation (mu_road = 1000)"]
    assert np.all((5.0 < saturation) & (saturation < 7.0))
    others = [s for name, s in share.items()
              if not name.startswith(("without tyre saturation", "linear tyres"))]
    assert all(np.all(saturation > np.abs(s)) for s in others)
    relaxation = share["without relaxation (relaxation_length = 0)"]
    assert np.all((relaxation < 0) & (relaxation > -0.3))
    assert 0 < share["without roll (rigid_roll)"][0] < 0.25                  # at zero payload
    degressive = share["without load-degressive stiffness (PKY2 = 1000)"]
    assert degressive[0] < 0.2 and 3.0 < degressive[-1] < 4.5 and np.all(np.diff(degressive) > 0)
    slips = ablation.largest_slips(study, 1.0)
    assert max(slips, key=lambda a: slips[a]["slip"]) == "23"
    assert 0.045 < slips["23"]["slip"] < 0.05 and slips["11"]["slip"] < 0.032
