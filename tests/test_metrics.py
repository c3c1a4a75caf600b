"""Every metric on analytic signals with known values (thesis §3.3, Eqs. 3.20–3.22)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from bayesval.manoeuvres import NinetyDegreeTurn, StepSteer
from bayesval.metrics import (
    EXTRA_KEYS,
    METRIC_KEYS,
    PBS_KEYS,
    STANDARD_KEYS,
    UNITS,
    compute_metrics,
    max_offtracking,
)
from bayesval.vehicles.outputs import AXLES, make_dataset


def synthetic_run(t, *, ay1, ay2=None, r1=None, r2=None, steer=None, front=None, rear=None, failed=None):
    """A (sample, time) run with the given signals (rows = samples); unspecified ones are simple."""
    ay1 = np.atleast_2d(ay1)
    zeros = np.zeros_like(ay1)
    xf = np.broadcast_to(t, ay1.shape) if front is None else front[0]
    yf = zeros if front is None else front[1]
    xr = xf - 10.0 if rear is None else rear[0]
    yr = zeros if rear is None else rear[1]
    data = {"steer": np.broadcast_to(steer if steer is not None else np.zeros_like(t), ay1.shape),
            "vx1": zeros + 8.0, "yaw_rate1": ay1 / 8.0 if r1 is None else r1,
            "yaw_rate2": ay1 / 8.0 if r2 is None else r2, "ay1": ay1, "ay2": ay1 if ay2 is None else ay2,
            "articulation": zeros, "x_front_axle": xf, "y_front_axle": yf, "x_rear_axle": xr,
            "y_rear_axle": yr, **{f"fz_{a}": zeros + 1e4 for a in AXLES}}
    return make_dataset(t, data, model="synthetic", failed=failed,
                        failure_reason=None if failed is None else ["x" if f else "" for f in failed])


def smoothstep(u):
    u = np.clip(u, 0, 1)
    return u * u * (3 - 2 * u)


def test_metric_keys_are_table_5_4_in_order_with_units():
    assert METRIC_KEYS == ("peak_yaw_rate_tractor", "peak_yaw_rate_trailer", "peak_lat_acc_tractor",
                           "peak_lat_acc_trailer", "rearward_amplification", "rise_time_lat_acc_tractor",
                           "rise_time_lat_acc_trailer", "peak_low_speed_offtracking")
    assert set(UNITS) == set(METRIC_KEYS) | set(EXTRA_KEYS) | set(STANDARD_KEYS) | set(PBS_KEYS)


def test_cubic_ramp_rise_time_peak_and_rwa():
    """y = A·(3u² − 2u³), u = (t − t0)/T: z = 1/2 + sin(asin(2z − 1)/3)-inverse gives
    t_r = 2T·sin(asin(0.8)/3) for 10 %→90 %."""
    man = NinetyDegreeTurn()
    t = man.time_grid(0.01)
    ramp = man.steer(t) / man.amplitude  # the turn's own cubic ramp, T = 2.5 s
    ay1 = np.stack([1.3 * ramp, -0.7 * ramp])
    run = synthetic_run(t, ay1=ay1, ay2=1.2 * ay1, steer=man.steer(t))
    m = compute_metrics(run, man)
    t_r = 2 * 2.5 * np.sin(np.arcsin(0.8) / 3)
    np.testing.assert_allclose(m.rise_time_lat_acc_tractor, t_r, rtol=1e-4)
    np.testing.assert_allclose(m.rise_time_lat_acc_trailer, t_r, rtol=1e-4)
    np.testing.assert_allclose(m.peak_lat_acc_tractor, [1.3, 0.7], rtol=1e-12)
    np.testing.assert_allclose(m.peak_lat_acc_trailer, [1.56, 0.84], rtol=1e-12)
    np.testing.assert_allclose(m.rearward_amplification, 1.2, rtol=1e-12)
    np.testing.assert_allclose(m.peak_yaw_rate_tractor, [1.3 / 8, 0.7 / 8], rtol=1e-12)
    np.testing.assert_allclose(m.overshoot_lat_acc_tractor, 0.0, atol=1e-9)
    assert m.peak_lat_acc_tractor.attrs["units"] == "m/s^2"


def second_order_step(t, zeta, wn):
    """Unit step response of ω²/(s² + 2ζωs + ω²) (underdamped)."""
    wd = wn * np.sqrt(1 - zeta**2)
    t = np.maximum(t, 0.0)
    return 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / np.sqrt(1 - zeta**2) * np.sin(wd * t))


@pytest.mark.parametrize("zeta", [0.2, 0.5])
def test_damped_second_order_step_overshoot_peak_time_settling_time(zeta):
    wn = 4.0
    man = StepSteer(amplitude=0.05, t_step=1.0, rise=0.001, duration=20.0)  # M_f settled to 1e-6
    t = man.time_grid(0.001)
    y = 2.5 * second_order_step(t - 1.0, zeta, wn)
    run = synthetic_run(t, ay1=np.stack([y, -y]), steer=man.steer(t))
    m = compute_metrics(run, man)
    wd = wn * np.sqrt(1 - zeta**2)
    overshoot = 100 * np.exp(-np.pi * zeta / np.sqrt(1 - zeta**2))
    np.testing.assert_allclose(m.overshoot_lat_acc_tractor, overshoot, rtol=1e-4)
    np.testing.assert_allclose(m.peak_time_lat_acc_tractor, np.pi / wd, atol=1e-5)
    # settling time: the last time |y − 1| = 2 %, found by root bracketing on the dense analytic signal
    dense = np.linspace(0, 19, 1900001)
    err = np.abs(second_order_step(dense, zeta, wn) - 1) - 0.02
    k = np.flatnonzero(err > 0)[-1]
    t_s = brentq(lambda s: abs(second_order_step(s, zeta, wn) - 1) - 0.02, dense[k], dense[k + 1])
    np.testing.assert_allclose(m.settling_time_lat_acc_tractor, t_s, atol=2e-3)
    # 10 %→90 % rise time of the same signal by root bracketing
    t10 = brentq(lambda s: second_order_step(s, zeta, wn) - 0.1, 0, np.pi / wd)
    t90 = brentq(lambda s: second_order_step(s, zeta, wn) - 0.9, 0, np.pi / wd)
    np.testing.assert_allclose(m.rise_time_lat_acc_tractor, t90 - t10, rtol=1e-4)


def test_offtracking_on_concentric_circles_is_the_radius_difference():
    """Front axle on R_f = 20 m, rear axle on R_r = 17.5 m, same centre: LSOT = R_f − R_r (Eq. 3.22)."""
    theta = np.linspace(0, 1.5 * np.pi, 2001)
    lag = 0.5
    front = (20 * np.sin(theta), 20 * (1 - np.cos(theta)))
    rear = (17.5 * np.sin(theta - lag), 20 - 17.5 * np.cos(theta - lag))
    got = max_offtracking(front[0][None], front[1][None], rear[0][None], rear[1][None])
    sagitta = 20 * (1 - np.cos(0.5 * theta[1]))
    assert got[0] == pytest.approx(2.5, abs=sagitta + 1e-9)


def test_offtracking_uses_segments_not_just_vertices():
    """A sparse straight front path and a rear point offset by 1 m midway between vertices."""
    xf = np.array([[0.0, 10.0, 20.0, 30.0]])
    yf = np.zeros((1, 4))
    xr = np.array([[-5.0, 5.0, 15.0, 25.0]])
    yr = np.array([[0.0, 1.0, 0.5, 0.0]])
    assert max_offtracking(xf, yf, xr, yr)[0] == pytest.approx(1.0, rel=1e-12)


def _brute_force_max_distance(px, py, qx, qy):
    ax, ay, bx, by = px[:-1], py[:-1], px[1:], py[1:]
    dx, dy = bx - ax, by - ay
    u = np.clip(((qx[:, None] - ax) * dx + (qy[:, None] - ay) * dy) / (dx * dx + dy * dy), 0, 1)
    d = np.hypot(ax + u * dx - qx[:, None], ay + u * dy - qy[:, None]).min(axis=1)
    return d.max()


def test_offtracking_equals_brute_force_on_winding_paths():
    rng = np.random.default_rng(3)
    n = 400
    for _ in range(5):
        heading = np.cumsum(rng.normal(0, 0.08, n))
        xf = np.cumsum(np.cos(heading)) * 0.5
        yf = np.cumsum(np.sin(heading)) * 0.5
        k = 20  # the rear point trails 20 samples behind, with a lateral wobble
        xr = np.concatenate([xf[0] - (xf[1] - xf[0]) * np.arange(k, 0, -1), xf[:-k]])
        yr = np.concatenate([yf[0] - (yf[1] - yf[0]) * np.arange(k, 0, -1), yf[:-k]]) + rng.normal(0, 0.3, n)
        ax, ay = xf[0] - xr[0], yf[0] - yr[0]
        px = np.concatenate([[xf[0] - 2 * ax], xf])
        py = np.concatenate([[yf[0] - 2 * ay], yf])
        want = _brute_force_max_distance(px, py, xr, yr)
        got = max_offtracking(xf[None], yf[None], xr[None], yr[None])[0]
        assert got == pytest.approx(want, rel=1e-12, abs=1e-12)


def test_straight_run_has_zero_offtracking_and_nan_rise_time():
    man = NinetyDegreeTurn(amplitude=0.0)
    t = man.time_grid(0.01)
    m = compute_metrics(synthetic_run(t, ay1=np.zeros((1, t.size))), man)
    assert float(m.peak_low_speed_offtracking[0]) == pytest.approx(0.0, abs=1e-12)
    assert np.isnan(m.rise_time_lat_acc_tractor[0])


def test_failed_samples_give_nan_metrics():
    man = NinetyDegreeTurn()
    t = man.time_grid(0.01)
    ramp = man.steer(t) / man.amplitude
    run = synthetic_run(t, ay1=np.stack([ramp, ramp]), steer=man.steer(t), failed=np.array([False, True]))
    m = compute_metrics(run, man)
    for key in METRIC_KEYS:
        assert np.isfinite(m[key][0]) and np.isnan(m[key][1]), key
