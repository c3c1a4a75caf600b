"""Closed-loop manoeuvres: the path-following driver in the reference, its steer fed to the abstract
model, and the PBS off-tracking metrics."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import cumulative_simpson

from bayesval.campaign.config import packaged_study
from bayesval.campaign.runner import run_chunk
from bayesval.errors import ParameterError
from bayesval.manoeuvres import MANOEUVRES, LaneChange, PbsLowSpeedTurn, make_manoeuvre
from bayesval.metrics import compute_metrics, steady_offtracking, transient_offtracking
from bayesval.vehicles.inputs import DriveInputs
from bayesval.vehicles.integration import cubic_to_stage_grid
from bayesval.vehicles.params import AbstractParams
from bayesval.vehicles.reference import ReferenceModel
from bayesval.vehicles.single_track import simulate_abstract

PAYLOADS = {"payload_fraction": np.array([0.0, 0.5, 1.0])}


def _outer_wheel(run, i, half_track):
    """Ground position of the right steer wheel: the front-axle midpoint moved half a track to the
    right of the tractor heading, the heading integrated from the yaw rate (Simpson's rule)."""
    t = run["time"].values
    psi = cumulative_simpson(run["yaw_rate1"].values[i], x=t, initial=0.0)
    x = run["x_front_axle"].values[i] + half_track * np.sin(psi)
    y = run["y_front_axle"].values[i] - half_track * np.cos(psi)
    return x, y


def test_closed_loop_manoeuvres_are_registered_and_have_no_steer_in_advance():
    assert MANOEUVRES["lane-change"] is LaneChange and MANOEUVRES["pbs-low-speed-turn"] is PbsLowSpeedTurn
    for name in ("lane-change", "pbs-low-speed-turn"):
        man = make_manoeuvre(name)
        assert man.closed_loop
        with pytest.raises(ParameterError) as err:
            man.steer(np.zeros(3))
        assert err.value.field == "steer"
    assert not make_manoeuvre("ninety-degree-turn").closed_loop
    with pytest.raises(ParameterError) as err:
        make_manoeuvre("pbs-low-speed-turn", angle=400.0)
    assert err.value.field == "angle"
    # without the reference's steer the abstract model has none to take
    with pytest.raises(ParameterError):
        simulate_abstract(AbstractParams(), make_manoeuvre("lane-change"), n_samples=1)


def test_pbs_turn_outer_steer_wheel_holds_the_radius():
    ref = ReferenceModel()
    man = make_manoeuvre("pbs-low-speed-turn")
    run = ref.simulate(PAYLOADS, man)
    half = 0.5 * ref.params.track11
    # the arc's centre: the wheel starts at (l11, -half) and turns left after `entry`
    cx, cy = ref.params.l11 + man.entry, -half + man.radius
    for i in range(3):
        x, y = _outer_wheel(run, i, half)
        angle = np.arctan2(x - cx, cy - y)        # 0 at the start of the arc, pi/2 at its end
        radius = np.hypot(x - cx, y - cy)
        in_turn = (angle > np.radians(15.0)) & (angle < np.radians(man.angle)) & (y < cy)
        assert in_turn.sum() > 500
        assert np.max(np.abs(radius[in_turn] - man.radius)) < 0.05


@pytest.mark.slow
def test_low_speed_offtracking_approaches_the_kinematic_closed_form():
    ref = ReferenceModel()
    p = ref.params
    man = make_manoeuvre("pbs-low-speed-turn", angle=360.0, duration=64.0)
    run = ref.simulate({"payload_fraction": np.array([0.0, 1.0])}, man)
    # kinematic steady turn (no tyre slip): the outer steer wheel on R_w, the drive axle's midpoint
    # on R_d with R_d + b/2 = sqrt(R_w^2 - L1^2), the front-axle midpoint on R_1^2 = R_d^2 + L1^2, the
    # king pin c = l12 - lc12 ahead of the drive axle, the semitrailer turning about the tridem's
    # centre L2 = lc21 + l22 behind the king pin, the rearmost axle l23 - l22 behind that centre
    b, L1 = p.track11, p.l11 + p.l12
    r_drive = np.sqrt(man.radius**2 - L1**2) - 0.5 * b
    r_front = np.hypot(r_drive, L1)
    r_king2 = r_drive**2 + (p.l12 - p.lc12) ** 2
    r_centre2 = r_king2 - (p.lc21 + p.l22) ** 2
    r_rear = np.sqrt(r_centre2 + (p.l23 - p.l22) ** 2)
    closed_form = r_front - r_rear
    got = compute_metrics(run, man, keys=["peak_low_speed_offtracking"])
    got = got["peak_low_speed_offtracking"].values
    # the reference's tyres slip (the tridem scrubs in the turn, so the semitrailer does not turn
    # exactly about the tridem's centre): 1.5-2.3 % above the kinematic value, within 3 %
    np.testing.assert_allclose(got, closed_form, rtol=0.03)
    assert np.all(got > closed_form)


def test_lane_change_ends_on_the_offset_and_the_abstract_model_takes_the_drivers_steer():
    ref = ReferenceModel()
    man = make_manoeuvre("lane-change")
    run = ref.simulate(PAYLOADS, man)
    # the transition ends after (x_start + length)/speed = 4.5 s; 7.5 s later the driver's residual
    # (a decaying oscillation of the semitrailer's yaw mode) is a few millimetres: 2 cm
    np.testing.assert_allclose(run["y_front_axle"].values[:, -1], man.offset, atol=0.02)
    np.testing.assert_allclose(run["y_rear_axle"].values[:, -1], man.offset, atol=0.02)
    steer = run["steer"].values
    assert np.all(np.isfinite(steer)) and not np.array_equal(steer[0], steer[2])   # per sample
    inputs = DriveInputs.from_run(run, closed_loop=True)
    abstract = simulate_abstract(AbstractParams(), man, inputs=inputs)
    assert np.array_equal(abstract["steer"].values, steer)
    assert not abstract["failed"].values.any()
    # the metrics read the run's own steer: the onset is where the driver starts steering
    m = compute_metrics(run, man, keys=["high_speed_transient_offtracking", "peak_time_lat_acc_tractor"])
    assert np.all(m["high_speed_transient_offtracking"].values > 0.05)
    assert np.all(np.isfinite(m["peak_time_lat_acc_tractor"].values))


def test_cubic_midpoints_are_exact_for_cubics():
    t = np.linspace(0.0, 2.0, 21)
    def f(s):
        return 1.0 - 2.0 * s + 0.5 * s**2 + 0.3 * s**3
    stage = cubic_to_stage_grid(np.stack([f(t), 2.0 * f(t)]))
    mid = 0.5 * (t[:-1] + t[1:])
    np.testing.assert_array_equal(stage[:, 0::2], np.stack([f(t), 2.0 * f(t)]))
    # interior midpoints from four points: exact for a cubic; the end intervals from three points
    np.testing.assert_allclose(stage[0, 3:-3:2], f(mid[1:-1]), rtol=0, atol=1e-13)
    np.testing.assert_allclose(stage[0, [1, -2]], f(mid[[0, -1]]), rtol=0, atol=1e-3)


def test_transient_offtracking_is_how_far_the_rear_tracks_outside_the_fronts_path():
    x = np.linspace(0.0, 100.0, 1001)
    yf = 3.5 * 0.5 * (1.0 - np.cos(np.pi * np.clip((x - 20.0) / 60.0, 0.0, 1.0)))   # a lane change
    bump = 0.3 * np.exp(-((x - 85.0) / 4.0) ** 2)                                 # 0.3 m outside, at x = 85
    # the rear point 10 m behind on the same path but 0.3 m outside it at x = 85: the path's own
    # shape is no off-tracking, only the bump is
    xr, yr = x - 10.0, np.interp(x - 10.0, x, yf) + np.interp(x - 10.0, x, bump)
    got = transient_offtracking(x[None], yf[None], xr[None], yr[None])
    np.testing.assert_allclose(got, [0.3], rtol=1e-3)
    # mirrored (a lane change to the right): the same; the rear inside the path: 0
    np.testing.assert_allclose(transient_offtracking(x[None], -yf[None], xr[None], -yr[None]), got)
    inside = np.interp(x - 10.0, x, yf) - np.interp(x - 10.0, x, bump)
    np.testing.assert_array_equal(transient_offtracking(x[None], yf[None], xr[None], inside[None]), [0.0])
    # a steer axle drifting laterally after the lane change, the rear on its path: no off-tracking,
    # where an overshoot beyond its final position would count the drift
    drift = yf - 0.01 * np.maximum(x - 80.0, 0.0)
    on_path = np.interp(x - 10.0, x, drift)
    np.testing.assert_allclose(transient_offtracking(x[None], drift[None], xr[None], on_path[None]), [0.0],
                               atol=1e-12)
    assert np.max(on_path - drift[-1]) > 0.1
    # a front point that does not move forward: no trace as a function of x
    assert np.isnan(transient_offtracking(x[None, ::-1], yf[None], xr[None], yr[None])[0])


def test_steady_offtracking_of_concentric_circles():
    # a left turn: the front point on radius 400 m, the rear on 400.3 m (outside: positive) and
    # on 399.5 m (inside: negative), the rear trailing the front by 0.04 rad
    phi = np.linspace(0.0, 1.0, 2001)
    for r_rear, expected in ((400.3, 0.3), (399.5, -0.5)):
        xf, yf = 400.0 * np.sin(phi), 400.0 * (1 - np.cos(phi))
        xr, yr = r_rear * np.sin(phi - 0.04), 400.0 - r_rear * np.cos(phi - 0.04)
        got = steady_offtracking(xf[None], yf[None], xr[None], yr[None], np.full((1, phi.size), 0.1),
                                 phi.size - 1)
        np.testing.assert_allclose(got, [expected], atol=1e-4)
        mirrored = steady_offtracking(xf[None], -yf[None], xr[None], -yr[None],
                                      np.full((1, phi.size), -0.1), phi.size - 1)
        np.testing.assert_allclose(mirrored, [expected], atol=1e-4)


def test_closed_loop_manoeuvres_of_the_suite_give_finite_differences():
    study = packaged_study("iso_pbs_suite.toml").with_samples(3)
    results = run_chunk(study, 0, 3).results
    for key in ("lane-change/high_speed_transient_offtracking",
                "constant-steer/high_speed_steady_offtracking",
                "pbs-low-speed-turn/peak_low_speed_offtracking", "pbs-low-speed-turn/swept_path_width",
                "pbs-low-speed-turn/frontal_swing", "pbs-low-speed-turn/tail_swing",
                "pbs-low-speed-turn/steer_tyre_friction_demand"):
        d = results["d"].sel(metric=key).values
        assert np.all(np.isfinite(d)), key
        assert np.all(np.isfinite(results["x_I"].sel(metric=key).values)), key


def test_recorded_reference_of_a_closed_loop_manoeuvre_needs_its_steer_channel(tmp_path):
    import importlib.resources

    from bayesval.campaign import loads_study
    from bayesval.campaign.plugins import make_reference
    from bayesval.campaign.recorded_export import TRUCKSIM_STYLE, channels_toml, export_runs

    man = make_manoeuvre("lane-change", duration=4.0)
    values = {"payload_fraction": np.array([0.2, 0.7])}
    run = ReferenceModel().simulate(values, man)
    export_runs(run, values, tmp_path / "runs", formats=("csv",))
    base = importlib.resources.files("bayesval").joinpath("studies", "thesis_90deg_turn.toml").read_text()
    builtin = '[reference]\nmodel = "builtin"\n\n[reference.params]\n'
    assert builtin in base

    def load(channels):
        ref = '[reference]\nmodel = "recorded"\nindex = "runs/index.csv"\n' + channels_toml(channels)
        study = loads_study(base.replace(builtin, ref).replace("samples = 1000", "samples = 2"),
                            base_dir=tmp_path)
        return make_reference(study).load(np.arange(2), man, 0.01)

    np.testing.assert_allclose(load(TRUCKSIM_STYLE)["steer"].values, run["steer"].values, rtol=1e-12)
    with pytest.raises(ParameterError) as err:
        load({k: v for k, v in TRUCKSIM_STYLE.items() if k != "steer"})
    assert err.value.field == "reference.channels.steer"
