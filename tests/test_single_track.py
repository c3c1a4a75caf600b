"""The abstract single-track model against closed forms and invariants (thesis §3.2)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from bayesval.errors import ParameterError
from bayesval.manoeuvres import KMH, ConstantSteer, Manoeuvre, NinetyDegreeTurn
from bayesval.metrics import EXTRA_KEYS, METRIC_KEYS, compute_metrics
from bayesval.vehicles.inputs import DriveInputs
from bayesval.vehicles.outputs import AXLES, VARIABLES
from bayesval.vehicles.params import AbstractParams, G
from bayesval.vehicles.single_track import make_rhs, simulate_abstract, static_axle_loads

P = AbstractParams()
LATERAL = ("steer", "yaw_rate1", "yaw_rate2", "ay1", "ay2", "articulation", "y_front_axle", "y_rear_axle")


def linear_steady_state(params: AbstractParams, speed: float, delta: float, fz: np.ndarray) -> dict:
    """Closed-form steady turn of the linearised model, written from the force and moment balances
    of a steady turn (r1 = r2 = r), independently of the simulator.

    Unknowns: tractor lateral velocity v1, yaw rate r, articulation phi, lateral king-pin force F on
    the semitrailer. Linear kinematics: v2 = v1 − (lc12 + lc21) r + u phi.
    """
    p = params
    u = speed
    c = np.array([p.Ccy11, p.Ccy12, p.Ccy21, p.Ccy22, p.Ccy23]) * fz  # cornering stiffness [N/rad]
    # axle force F = −C (a·v1 + b·r + e·phi)/u + forcing; coefficients per axle of (v1, r, phi)
    lever = np.array([p.l11, -p.l12, -p.l21, -p.l22, -p.l23])  # axle x in its unit frame
    geo = np.zeros((5, 3))
    geo[:2] = np.column_stack([np.ones(2), lever[:2], np.zeros(2)])
    geo[2:] = np.column_stack([np.ones(3), -(p.lc12 + p.lc21) + lever[2:], np.full(3, u)])
    force = -(c[:, None] * geo) / u  # (5, 3): d F_axle / d (v1, r, phi)
    f0 = np.array([c[0] * delta, 0, 0, 0, 0])  # front forcing +C11 δ
    # unknown vector z = (v1, r, phi, F)
    a = np.zeros((4, 4))
    b = np.zeros(4)
    # tractor lateral: m1 u r = F11 + F12 − F
    a[0, :3] = force[0] + force[1]
    a[0, 1] -= p.m1 * u
    a[0, 3] = -1.0
    b[0] = -(f0[0] + f0[1])
    # tractor yaw: 0 = l11 F11 − l12 F12 + lc12 F
    a[1, :3] = p.l11 * force[0] - p.l12 * force[1]
    a[1, 3] = p.lc12
    b[1] = -p.l11 * f0[0]
    # semitrailer lateral: m2 u r = F + ΣF2j
    a[2, :3] = force[2:].sum(axis=0)
    a[2, 1] -= p.m2 * u
    a[2, 3] = 1.0
    # semitrailer yaw: 0 = lc21 F − Σ l2j F2j
    a[3, :3] = -(np.array([p.l21, p.l22, p.l23])[:, None] * force[2:]).sum(axis=0)
    a[3, 3] = p.lc21
    v1, r, phi, f = np.linalg.solve(a, b)
    return {"v1": v1, "r": r, "phi": phi, "F": f}


# --- static loads ---------------------------------------------------------------------------


def test_static_axle_loads_sum_to_weight_and_balance_moments():
    fz = static_axle_loads(P)[0]
    assert fz.sum() == pytest.approx((P.m1 + P.m2) * G, rel=1e-12)
    assert fz[2] == fz[3] == fz[4]  # tridem shares equally (documented assumption)
    king_pin = P.m2 * G - fz[2:].sum()
    # semitrailer pitch about its CoG, tractor pitch about its CoG
    assert king_pin * P.lc21 - fz[2] * (P.l21 + P.l22 + P.l23) == pytest.approx(0, abs=1e-6)
    assert fz[0] * P.l11 - fz[1] * P.l12 + king_pin * P.lc12 == pytest.approx(0, abs=1e-6)
    assert np.all(fz > 0)


def test_static_axle_loads_follow_per_sample_masses():
    m2 = np.array([7030.0, 20000.0, 31030.0])
    fz = static_axle_loads(P, per_sample={"m2": m2})
    np.testing.assert_allclose(fz.sum(axis=1), (P.m1 + m2) * G, rtol=1e-12)
    assert np.all(np.diff(fz[:, 0]) > 0)  # payload moves load onto the tractor too


# --- closed forms ---------------------------------------------------------------------------


@pytest.mark.parametrize("speed_kmh", [30.0, 60.0, 80.0])
def test_steady_state_matches_linear_closed_form(speed_kmh):
    speed = speed_kmh * KMH
    delta = 0.002  # small: the linear solution is exact to O(delta^2)
    man = ConstantSteer(amplitude=delta, t_start=0.5, ramp=1.0, duration=40.0, speed=speed)
    run = simulate_abstract(P, man, dt=0.02).isel(sample=0)
    ss = linear_steady_state(P, speed, delta, static_axle_loads(P)[0])
    assert float(run.yaw_rate1[-1]) == pytest.approx(ss["r"], rel=2e-4)
    assert float(run.yaw_rate2[-1]) == pytest.approx(ss["r"], rel=2e-4)
    assert float(run.articulation[-1]) == pytest.approx(ss["phi"], rel=2e-4)
    assert float(run.ay1[-1]) == pytest.approx(ss["r"] * speed, rel=2e-4)


def _lsot_of_constant_turn(params: AbstractParams, delta: float = 0.2, speed: float = 0.5) -> float:
    man = ConstantSteer(amplitude=delta, t_start=1.0, ramp=4.0, duration=300.0, speed=speed)
    run = simulate_abstract(params, man, dt=0.01)
    return float(compute_metrics(run, man)["peak_low_speed_offtracking"][0])


def test_low_speed_offtracking_matches_geometry_with_effective_axle():
    """Kinematic turn: R_f − R_r with the semitrailer's effective axle at the cornering-stiffness-
    weighted centroid of its axle group. The group is made narrow (0.2 m spread) so that its scrub
    moment is negligible, and its stiffnesses unequal so that the weighting matters (~1 %)."""
    params = P.with_overrides(l21=2.56, l22=2.66, l23=2.76, Ccy21=2.0, Ccy22=6.15, Ccy23=12.0)
    delta = 0.2
    lsot = _lsot_of_constant_turn(params, delta)

    fz = static_axle_loads(params)[0]
    c = np.array([params.Ccy21, params.Ccy22, params.Ccy23]) * fz[2:]
    l_eff = float(np.dot(c, [params.l21, params.l22, params.l23]) / c.sum())
    wheelbase = params.l11 + params.l12
    r12 = wheelbase / delta  # Eq. 3.14 is linear in delta: the no-slip front wheel heads at atan(delta)
    r_front = np.hypot(r12, wheelbase)
    r_coupling = np.hypot(r12, params.l12 - params.lc12)
    r_eff = np.sqrt(r_coupling**2 - (params.lc21 + l_eff) ** 2)
    r_rear = np.hypot(r_eff, params.l23 - l_eff)
    assert lsot == pytest.approx(r_front - r_rear, rel=2e-3)
    r_centre = np.sqrt(r_coupling**2 - (params.lc21 + params.l22) ** 2)
    r_rear_centre_axle = np.hypot(r_centre, params.l23 - params.l22)
    assert abs(lsot - (r_front - r_rear_centre_axle)) > 5e-3  # the weighting is resolved


def quasi_static_offtracking(p: AbstractParams, delta: float, fz: np.ndarray) -> float:
    """Low-speed limit (no inertia) of a steady turn with linear tyres, solved from the force and
    moment balances of both units about a common turn centre O: the slip of an axle at x is
    (x − x_O)/y_O in its unit's frame, so a spread tridem scrubs and loads the king pin."""
    from scipy.optimize import fsolve

    c_axle = np.array([p.Ccy11, p.Ccy12, p.Ccy21, p.Ccy22, p.Ccy23]) * fz
    x2 = -np.array([p.l21, p.l22, p.l23])

    def solve_parts(z):
        xo, yo, phi, fk = z  # turn centre in the tractor frame, articulation, king-pin lateral force
        c, s = np.cos(phi), np.sin(phi)
        w = np.array([xo + p.lc12, yo])
        o2 = np.array([p.lc21 + c * w[0] - s * w[1], s * w[0] + c * w[1]])  # O in the semitrailer frame
        f11 = -c_axle[0] * ((p.l11 - xo) / yo - delta)
        f12 = -c_axle[1] * ((-p.l12 - xo) / yo)
        f2 = -c_axle[2:] * ((x2 - o2[0]) / o2[1])
        return o2, f11, f12, f2

    def equations(z):
        _, _, phi, fk = z
        _, f11, f12, f2 = solve_parts(z)
        cd = np.cos(delta)
        return [f11 * cd + f12 - np.cos(phi) * fk, p.l11 * f11 * cd - p.l12 * f12 + p.lc12 * np.cos(phi) * fk,
                fk + f2.sum(), p.lc21 * fk + np.dot(x2, f2)]

    z = fsolve(equations, [-p.l12, (p.l11 + p.l12) / delta, 0.4, 0.0], xtol=1e-13)
    o2 = solve_parts(z)[0]
    return float(np.hypot(p.l11 - z[0], z[1]) - np.hypot(-p.l23 - o2[0], o2[1]))


def test_low_speed_offtracking_of_the_tridem_matches_the_quasi_static_solution():
    """With the Table 5.1 tridem (1.3 m spacing) the scrub moment is not negligible: the off-tracking
    is ~6 % above the effective-axle geometry, and matches the no-inertia steady solution."""
    lsot = _lsot_of_constant_turn(P)
    assert lsot == pytest.approx(quasi_static_offtracking(P, 0.2, static_axle_loads(P)[0]), rel=2e-3)


# --- invariants -----------------------------------------------------------------------------


def test_mirror_symmetry_flips_every_lateral_signal():
    left = simulate_abstract(P, NinetyDegreeTurn(amplitude=0.07), n_samples=2,
                             per_sample={"m2": np.array([7030.0, 25000.0])})
    right = simulate_abstract(P, NinetyDegreeTurn(amplitude=-0.07), n_samples=2,
                              per_sample={"m2": np.array([7030.0, 25000.0])})
    for name in LATERAL:
        np.testing.assert_allclose(right[name], -left[name], atol=1e-12, rtol=1e-12)
    for name in ("vx1", "x_front_axle", "x_rear_axle", *(f"fz_{a}" for a in AXLES)):
        np.testing.assert_allclose(right[name], left[name], atol=1e-12, rtol=1e-12)
    ml = compute_metrics(left, NinetyDegreeTurn(amplitude=0.07))
    mr = compute_metrics(right, NinetyDegreeTurn(amplitude=-0.07))
    for key in METRIC_KEYS:
        np.testing.assert_allclose(mr[key], ml[key], rtol=1e-9)


def test_zero_steer_drives_a_straight_line():
    man = NinetyDegreeTurn(amplitude=0.0)
    run = simulate_abstract(P, man).isel(sample=0)
    for name in LATERAL:
        assert np.all(run[name].values == 0.0)
    np.testing.assert_allclose(run.x_front_axle, P.l11 + man.speed * run.time, rtol=1e-12)


def test_output_schema_and_units():
    run = simulate_abstract(P, NinetyDegreeTurn(), n_samples=3)
    assert dict(run.sizes) == {"sample": 3, "time": 1701}
    for name, (units, _) in VARIABLES.items():
        assert run[name].dims == ("sample", "time")
        assert run[name].attrs["units"] == units
    assert not run.failed.any()
    np.testing.assert_array_equal(run.m_add1, 0.0)


def test_turn_turns_left_by_about_ninety_degrees():
    run = simulate_abstract(P, NinetyDegreeTurn()).isel(sample=0)
    heading = float(np.trapezoid(run.yaw_rate1, run.time))
    assert 75 < np.degrees(heading) < 105
    assert float(run.y_front_axle[-1]) > 50  # left is +y


def test_constant_inputs_equal_static_loads_and_added_mass_at_cog_equals_heavier_semitrailer():
    """With added_mass_at="cog", DriveInputs with m_add,2 = X and the static loads of m2 + X reproduce
    the run with m2 + X."""
    man = NinetyDegreeTurn()
    t = man.time_grid(0.01)
    extra = np.array([0.0, 12000.0])
    heavy = simulate_abstract(P, man, per_sample={"m2": P.m2 + extra})
    fz = static_axle_loads(P, per_sample={"m2": P.m2 + extra})
    inputs = DriveInputs(t=t, vx=np.full((2, t.size), man.speed), fz=np.repeat(fz[:, :, None], t.size, 2),
                         m_add=np.column_stack([np.zeros(2), extra]))
    driven = simulate_abstract(P, man, inputs=inputs, added_mass_at="cog")
    for name in ("yaw_rate1", "ay2", "y_rear_axle"):
        np.testing.assert_allclose(driven[name], heavy[name], rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(driven.m_add2, extra)


def test_added_mass_at_fifth_wheel_equals_point_mass_at_king_pin_on_the_semitrailer():
    """A point mass X at the coupling point is one physical system whichever unit carries it: the
    tractor with m_add,1 = X placed at the fifth wheel ("load-points") must reproduce a semitrailer
    carrying X at its king pin (CoG moved forward, lever arms and yaw inertia by the parallel-axis
    rule), when both get the same axle loads and physical yaw inertias."""
    man = NinetyDegreeTurn()
    t = man.time_grid(0.01)
    X = 6000.0
    e2 = X * P.lc21 / (P.m2 + X)  # semitrailer CoG moves forward towards the king pin
    trailer_carries = {"m2": np.array([P.m2 + X]), "lc21": np.array([P.lc21 - e2]),
                       "Izz2": np.array([P.Izz2 + P.m2 * e2**2 + X * (P.lc21 - e2) ** 2]),
                       **{k: np.array([getattr(P, k) + e2]) for k in ("l21", "l22", "l23")}}
    fz = static_axle_loads(P, per_sample=trailer_carries)
    a = simulate_abstract(P, man, per_sample=trailer_carries)
    e1 = X * P.lc12 / (P.m1 + X)  # tractor CoG moves rearward towards the fifth wheel
    inputs = DriveInputs(t=t, vx=np.full((1, t.size), man.speed), fz=np.repeat(fz[:, :, None], t.size, 2),
                         m_add=np.array([[X, 0.0]]))
    b = simulate_abstract(P, man, inputs=inputs,
                          per_sample={"Izz1": np.array([P.Izz1 + P.m1 * e1**2 + X * (P.lc12 - e1) ** 2])})
    for name in ("yaw_rate1", "yaw_rate2", "ay1", "articulation", "x_front_axle", "y_front_axle",
                 "x_rear_axle", "y_rear_axle"):
        np.testing.assert_allclose(b[name], a[name], rtol=1e-9, atol=1e-9, err_msg=name)
    # the placement matters: the literal reading (m_add,1 at the tractor CoG) is another vehicle
    c = simulate_abstract(P, man, inputs=inputs, added_mass_at="cog")
    assert np.max(np.abs(c.yaw_rate1 - a.yaw_rate1)) > 1e-3


def test_speed_profile_input_changes_the_response():
    man = NinetyDegreeTurn()
    t = man.time_grid(0.01)
    fz = np.repeat(static_axle_loads(P)[:, :, None], t.size, 2)
    slow = DriveInputs(t=t, vx=np.full((1, t.size), man.speed * 0.8), fz=fz, m_add=np.zeros((1, 2)))
    ramp = DriveInputs(t=t, vx=(man.speed * (0.8 + 0.4 * t / t[-1]))[None, :], fz=fz, m_add=np.zeros((1, 2)))
    r_slow = simulate_abstract(P, man, inputs=slow)
    r_ramp = simulate_abstract(P, man, inputs=ramp)
    np.testing.assert_allclose(r_slow.vx1, man.speed * 0.8)
    assert float(np.abs(r_ramp.ay1).max()) > float(np.abs(r_slow.ay1).max())


# --- integrator -----------------------------------------------------------------------------


def test_rk4_converges_with_order_four():
    man = NinetyDegreeTurn()
    names = ("yaw_rate1", "articulation", "y_rear_axle", "ay2")
    ref = simulate_abstract(P, man, dt=0.0025).isel(sample=0)
    errors = []
    for dt in (0.04, 0.02, 0.01):
        run = simulate_abstract(P, man, dt=dt).isel(sample=0)
        errors.append(max(float(abs(run[n].sel(time=[10.0, 17.0]) - ref[n].sel(time=[10.0, 17.0])).max()
                                / float(abs(ref[n]).max())) for n in names))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > 3.6) and np.all(orders < 4.4), (errors, orders)


def test_halving_the_step_changes_every_metric_by_less_than_0p1_percent():
    man = NinetyDegreeTurn()
    ps = {"m2": np.array([7030.0, 19030.0, 31030.0]), "Ccy11": np.array([5.32, 10.64, 2.66])}
    coarse = compute_metrics(simulate_abstract(P, man, dt=0.01, per_sample=ps), man)
    fine = compute_metrics(simulate_abstract(P, man, dt=0.005, per_sample=ps), man)
    for key in (*METRIC_KEYS, *EXTRA_KEYS):
        if key.startswith("overshoot"):  # in percent, and 0 for this turn: compare in points
            assert np.all(np.abs(coarse[key].values - fine[key].values) < 1e-3), key
            continue
        rel = np.abs(coarse[key].values / fine[key].values - 1.0)
        assert np.all(rel < 1e-3), (key, rel)


def test_rhs_callable_matches_batched_run_with_solve_ivp():
    from scipy.integrate import solve_ivp

    man = NinetyDegreeTurn()
    f = make_rhs(P, man)
    sol = solve_ivp(f, (0.0, man.duration), np.zeros(7), t_eval=[12.5, 17.0], rtol=1e-9, atol=1e-9,
                    max_step=0.05)
    run = simulate_abstract(P, man, dt=0.005).isel(sample=0)
    np.testing.assert_allclose(sol.y[4], run.yaw_rate1.sel(time=[12.5, 17.0]), rtol=1e-5, atol=1e-8)
    np.testing.assert_allclose(sol.y[5], run.articulation.sel(time=[12.5, 17.0]), rtol=1e-5, atol=1e-8)


# --- failures and bad input -----------------------------------------------------------------


def test_a_diverging_sample_is_flagged_and_the_others_complete():
    man = NinetyDegreeTurn()
    t = man.time_grid(0.01)
    vx = np.full((3, t.size), man.speed)
    vx[1] = 0.02  # stiff tyre dynamics, far beyond RK4's stability limit at dt = 0.01 s
    fz = np.repeat(static_axle_loads(P)[:, :, None], t.size, 2).repeat(3, axis=0)
    run = simulate_abstract(P, man, inputs=DriveInputs(t=t, vx=vx, fz=fz, m_add=np.zeros((3, 2))))
    assert run.failed.values.tolist() == [False, True, False]
    assert "t =" in run.failure_reason.values[1] and run.failure_reason.values[0] == ""
    assert np.isnan(run.yaw_rate1[1, -1]) and np.isfinite(run.yaw_rate1[[0, 2]]).all()
    metrics = compute_metrics(run, man)
    peak = metrics.peak_yaw_rate_tractor.values
    assert np.isnan(peak[1]) and np.isfinite(peak[[0, 2]]).all()


@dataclass(frozen=True)
class _BrokenSteer(Manoeuvre):
    def steer(self, t):
        out = np.zeros_like(np.asarray(t, dtype=float))
        out[np.asarray(t) > 3.0] = np.nan
        return out


def test_non_finite_steering_is_rejected_before_integration():
    with pytest.raises(ParameterError, match="steer"):
        simulate_abstract(P, _BrokenSteer(duration=5.0))


@pytest.mark.parametrize("per_sample, field", [
    ({"m3": np.ones(2)}, "m3"),
    ({"Izz1": np.array([26264.0, -1.0])}, "Izz1[1]"),
    ({"Ccy11": np.array([5.0, np.nan])}, "Ccy11[1]"),
])
def test_bad_per_sample_values_name_the_field(per_sample, field):
    with pytest.raises(ParameterError) as exc:
        simulate_abstract(P, NinetyDegreeTurn(), per_sample=per_sample)
    assert exc.value.field == field


def test_bad_inputs_name_the_field():
    man = NinetyDegreeTurn()
    t = man.time_grid(0.01)
    fz = np.repeat(static_axle_loads(P)[:, :, None], t.size, 2)
    vx = np.full((1, t.size), man.speed)
    vx[0, 5] = 0.0
    with pytest.raises(ParameterError, match=r"inputs\.vx\[0, 5\]"):
        simulate_abstract(P, man, inputs=DriveInputs(t=t, vx=vx, fz=fz, m_add=np.zeros((1, 2))))
    with pytest.raises(ParameterError, match=r"inputs\.t"):
        simulate_abstract(P, man, dt=0.02, inputs=DriveInputs(t=t, vx=vx + 1, fz=fz, m_add=np.zeros((1, 2))))
    with pytest.raises(ParameterError, match="m2 \\+ m_add2"):
        simulate_abstract(P, man, inputs=DriveInputs(t=t, vx=vx + 1, fz=fz, m_add=np.array([[0.0, -1e5]])))


def test_non_positive_parameters_are_rejected():
    with pytest.raises(ParameterError, match="m1"):
        AbstractParams(m1=0.0)
    with pytest.raises(ParameterError, match="Ccy23"):
        P.with_overrides(Ccy23=-6.15)


# --- against the reference model (§5.2.2) ------------------------------------------------------


def test_calibrated_model_is_close_to_the_reference_and_tc2_tc3_bracket_it():
    reference = pytest.importorskip("bayesval.vehicles.reference")
    man = NinetyDegreeTurn()
    ref = reference.ReferenceModel().simulate({"payload_fraction": np.array([0.0, 1.0])}, man, 0.01)
    inputs = DriveInputs.from_run(ref)
    m_ref = compute_metrics(ref, man)
    peaks = ("peak_yaw_rate_tractor", "peak_yaw_rate_trailer", "peak_lat_acc_tractor", "peak_lat_acc_trailer")
    tc = {}
    for name, ccy11 in (("TC1", 5.32), ("TC2", 10.64), ("TC3", 2.66)):
        tc[name] = compute_metrics(simulate_abstract(P.with_overrides(Ccy11=ccy11), man, inputs=inputs), man)
    for key in (*peaks, "rearward_amplification", "rise_time_lat_acc_tractor", "rise_time_lat_acc_trailer"):
        np.testing.assert_allclose(tc["TC1"][key][0], m_ref[key][0], rtol=0.05, err_msg=key)
    for key in peaks:  # at zero payload by > 10 %; with the full payload still in the same direction
        assert tc["TC2"][key].values[0] > 1.1 * m_ref[key].values[0], key
        assert tc["TC3"][key].values[0] < 0.9 * m_ref[key].values[0], key
        assert np.all(tc["TC2"][key].values > m_ref[key].values), key
        assert np.all(tc["TC3"][key].values < m_ref[key].values), key
