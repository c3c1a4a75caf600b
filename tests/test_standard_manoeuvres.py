"""Standard heavy-vehicle manoeuvres (ISO 14791 single sine, PBS pulse steer, ISO 14792/4138 steady
circle) and their metrics, against closed forms and independent computations."""

from __future__ import annotations

import numpy as np
import pytest

from bayesval.errors import ParameterError
from bayesval.manoeuvres import KMH, PulseSteer, SingleSine, SteadyCircle, make_manoeuvre, resolve_target
from bayesval.metrics import compute_metrics
from bayesval.vehicles.csvio import read_run_csv, write_run_csv
from bayesval.vehicles.params import AbstractParams
from bayesval.vehicles.single_track import make_rhs, simulate_abstract

P = AbstractParams()
G = 9.81


# ------------------------------------------------------------------------------------- single sine
def test_single_sine_is_one_full_period_at_the_set_frequency():
    m = SingleSine(frequency=0.5, amplitude=0.03, t_start=1.5, duration=8.0)
    t = m.time_grid(0.001)
    d = m.steer(t)
    period = 1.0 / 0.5
    inside = (t >= 1.5) & (t <= 1.5 + period)
    np.testing.assert_allclose(d[inside], 0.03 * np.sin(2 * np.pi * 0.5 * (t[inside] - 1.5)), atol=1e-15)
    assert np.all(d[~inside] == 0.0)
    # one full period: one positive and one negative half wave, zero crossings at 0, T/2, T
    nz = t[np.abs(d) > 1e-12]
    assert nz[0] == pytest.approx(1.5, abs=2e-3) and nz[-1] == pytest.approx(1.5 + period, abs=2e-3)
    assert t[np.argmax(d)] == pytest.approx(1.5 + period / 4, abs=1e-3)
    assert t[np.argmin(d)] == pytest.approx(1.5 + 3 * period / 4, abs=1e-3)
    assert np.sum(d) * 0.001 == pytest.approx(0.0, abs=1e-9)  # zero mean over the period


def test_single_sine_defaults_are_iso_14791():
    m = make_manoeuvre("single-sine")
    assert (m.frequency, m.speed, m.amplitude) == (0.4, pytest.approx(80 * KMH), None)
    assert m.target_ay == pytest.approx(0.15 * G)
    with pytest.raises(ParameterError, match="unresolved"):
        m.steer(np.zeros(3))
    with pytest.raises(ParameterError, match="not both"):
        SingleSine(amplitude=0.01, target_ay=1.0)
    with pytest.raises(ParameterError, match="t_start"):
        SingleSine(amplitude=0.01, t_start=8.0, duration=10.0)


def test_rwa_equals_the_ratio_of_peaks_in_the_exported_time_series(tmp_path):
    m = SingleSine(amplitude=0.02)
    run = simulate_abstract(P, m, per_sample={"m2": np.array([7030.0, 25000.0])})
    write_run_csv(run, tmp_path / "run.csv", m)
    back, man = read_run_csv(tmp_path / "run.csv")
    assert man == m
    metrics = compute_metrics(back, man)
    for i in range(2):
        ay1, ay2 = back["ay1"].values[i], back["ay2"].values[i]
        r1, r2 = back["yaw_rate1"].values[i], back["yaw_rate2"].values[i]
        assert float(metrics["rearward_amplification"][i]) == pytest.approx(
            np.max(np.abs(ay2)) / np.max(np.abs(ay1)), rel=1e-9)
        assert float(metrics["rearward_amplification_yaw_rate"][i]) == pytest.approx(
            np.max(np.abs(r2)) / np.max(np.abs(r1)), rel=1e-9)


def test_target_ay_sets_the_amplitude_that_reaches_it():
    m = SingleSine(target_ay=1.2)

    def peak(man):
        return float(np.max(np.abs(simulate_abstract(P, man)["ay1"].values)))

    resolved = resolve_target(m, peak)
    assert resolved.amplitude > 0 and resolved.target_ay is None
    assert peak(resolved) == pytest.approx(1.2, rel=1e-3)
    assert resolve_target(resolved, peak) is resolved


# ------------------------------------------------------------------------------------- pulse steer
def _linearised_damping(params: AbstractParams, speed: float) -> float:
    """ζ of the least-damped complex eigenvalue pair of the abstract model's state matrix, by central
    finite differences of its right-hand side about straight running (states vy1, r1, phi, r2)."""
    f = make_rhs(params, PulseSteer(amplitude=0.0, speed=speed))
    x0, h, idx = np.zeros(7), 1e-6, [3, 4, 5, 6]
    a = np.empty((4, 4))
    for col, j in enumerate(idx):
        e = np.zeros(7)
        e[j] = h
        a[:, col] = ((f(0.0, x0 + e) - f(0.0, x0 - e)) / (2 * h))[idx]
    ev = np.linalg.eigvals(a)
    ev = ev[np.abs(ev.imag) > 1e-9]
    return float(np.min(-ev.real / np.abs(ev)))


@pytest.mark.parametrize("speed_kmh, changes", [(100.0, {}), (80.0, {}), (100.0, {"Ccy11": 2.66})])
def test_pulse_steer_damping_equals_the_least_damped_eigenvalue_pair(speed_kmh, changes):
    """Where one oscillatory mode decays slowest (the empty combination); the log decrement of two modes
    that decay alike at other frequencies (a fully laden semitrailer) measures their beat instead."""
    params = P.with_overrides(**changes)
    m = PulseSteer(speed=speed_kmh * KMH)
    zeta = float(compute_metrics(simulate_abstract(params, m), m, keys=["yaw_damping_ratio"])
                 ["yaw_damping_ratio"][0])
    assert zeta == pytest.approx(_linearised_damping(params, speed_kmh * KMH), rel=0.05)


def test_log_decrement_of_a_damped_oscillation_is_its_damping_ratio():
    from bayesval.metrics import log_decrement_damping

    t = np.linspace(0.0, 20.0, 2001)
    rows = []
    for zeta in (0.05, 0.2, 0.4):
        wn = 2.0
        rows.append(np.exp(-zeta * wn * t) * np.sin(wn * np.sqrt(1 - zeta**2) * t))
    got = log_decrement_damping(t, np.array(rows), np.zeros(3, dtype=int))
    np.testing.assert_allclose(got, [0.05, 0.2, 0.4], rtol=2e-3)


# ------------------------------------------------------------------------------------ steady circle
def _closed_form_understeer(p: AbstractParams, u: float) -> float:
    """K_us of the linear single-track tractor-semitrailer in steady turning [rad/(m/s²)]:
    δ − L1/R = K a_y with the king-pin lateral force F_k = A_k m2 a_y + B_k/R from the semitrailer's
    force and moment balance (tridem S0 = ΣC, S1 = ΣC l, S2 = ΣC l²), the tractor's axle forces by
    the lever rule, C = Ccy F_z at static loads (tridem sharing equally) and 1/R = a_y/u²."""
    m1, m2, l11, l12, lc12, lc21 = p.m1, p.m2, p.l11, p.l12, p.lc12, p.lc21
    l2 = np.array([p.l21, p.l22, p.l23])
    big_l = l11 + l12
    lbar = l2.mean()
    fk0 = m2 * G * lbar / (lc21 + lbar)
    f2 = m2 * G * lc21 / (lc21 + lbar) / 3
    f11 = (m1 * G * l12 + fk0 * (l12 - lc12)) / big_l
    f12 = m1 * G + fk0 - f11
    c11, c12 = p.Ccy11 * f11, p.Ccy12 * f12
    c2 = np.array([p.Ccy21, p.Ccy22, p.Ccy23]) * f2
    s0, s1, s2 = c2.sum(), (c2 * l2).sum(), (c2 * l2**2).sum()
    ak = s1 / (lc21 * s0 + s1)
    bk = (s2 * s0 - s1**2) / (lc21 * s0 + s1)
    per_ay = ((m1 * l12 + ak * m2 * (l12 - lc12)) / (big_l * c11)
              - (m1 * l11 + ak * m2 * (l11 + lc12)) / (big_l * c12))
    per_curvature = bk * ((l12 - lc12) / (big_l * c11) - (l11 + lc12) / (big_l * c12))
    return per_ay + per_curvature / u**2


@pytest.mark.parametrize("changes", [{}, {"Ccy11": 10.64}, {"Ccy11": 2.66}, {"m2": 25000.0, "Izz2": 2.5e5}])
def test_understeer_gradient_equals_the_linear_closed_form(changes):
    params = P.with_overrides(**changes)
    m = SteadyCircle()
    k = float(compute_metrics(simulate_abstract(params, m), m, keys=["understeer_gradient_tractor"])
              ["understeer_gradient_tractor"][0])
    assert k == pytest.approx(_closed_form_understeer(params, m.speed), rel=0.02)


def test_understeer_gradient_approaches_the_closed_form_in_the_linear_range():
    m = SteadyCircle(steer_rate=0.0005, duration=40.0, ay_min=0.1, ay_max=0.4)
    k = float(compute_metrics(simulate_abstract(P, m), m, keys=["understeer_gradient_tractor"])
              ["understeer_gradient_tractor"][0])
    assert k == pytest.approx(_closed_form_understeer(P, m.speed), rel=3e-3)
    # without the semitrailer's tridem spread it is the two-axle (1/Ccy11 − 1/Ccy12)/g plus its term
    assert _closed_form_understeer(P, 1e6) == pytest.approx((1 / P.Ccy11 - 1 / P.Ccy12) / G, rel=1e-9)


def test_a_right_steady_circle_mirrors_the_gradient():
    left, right = SteadyCircle(), SteadyCircle(steer_rate=-0.002)
    kl = compute_metrics(simulate_abstract(P, left), left)["understeer_gradient_tractor"].values
    kr = compute_metrics(simulate_abstract(P, right), right)["understeer_gradient_tractor"].values
    np.testing.assert_allclose(kl, kr, rtol=1e-9)


# ----------------------------------------------------------------------------------------------- CLI
def _invoke(*args):
    from typer.testing import CliRunner

    from bayesval.cli import app

    return CliRunner().invoke(app, [str(a) for a in args])


def test_manoeuvres_command_lists_every_manoeuvre_with_parameters_and_defaults():
    from bayesval.manoeuvres import MANOEUVRES, parameters

    res = _invoke("manoeuvres")
    assert res.exit_code == 0, res.output
    for name in MANOEUVRES:
        assert f"{name}:" in res.output
        for field, _default, _, _ in parameters(name):
            assert field in res.output
    assert "22.2222" in res.output and "ISO 14791" in res.output


@pytest.mark.parametrize("model", ["abstract", "reference"])
def test_simulate_with_params_runs_the_named_manoeuvre(tmp_path, model):
    out = tmp_path / "run.csv"
    res = _invoke("simulate", "--model", model, "--manoeuvre", "single-sine", "--param", "frequency=0.5",
                  "--param", "target_ay=1.0", "--out", out)
    assert res.exit_code == 0, res.output
    run, man = read_run_csv(out)
    assert isinstance(man, SingleSine) and man.frequency == 0.5 and man.amplitude > 0
    assert float(np.max(np.abs(run["ay1"].values))) == pytest.approx(1.0, rel=5e-3)


@pytest.mark.parametrize("args, match", [
    (["--manoeuvre", "steady-circle", "--param", "foo=1"], "not a parameter of manoeuvre 'steady-circle'"),
    (["--manoeuvre", "steady-circle", "--steer-rad", "0.1"], "has no amplitude"),
    (["--manoeuvre", "pulse-steer", "--param", "width=abc"], "not a number"),
    (["--manoeuvre", "pulse-steer", "--param", "width=-1"], "width"),
    (["--manoeuvre", "single-sine", "--param", "amplitude=0.01", "--param", "target_ay=1"], "not both"),
])
def test_simulate_param_errors_name_the_parameter(tmp_path, args, match):
    res = _invoke("simulate", "--model", "abstract", *args, "--out", tmp_path / "x.csv")
    assert res.exit_code != 0 and match in res.output and "Traceback" not in res.output, res.output
