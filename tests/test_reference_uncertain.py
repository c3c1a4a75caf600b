"""The open reference's per-sample parameters beyond the payload: tyre cornering-stiffness scale,
test speed and fifth-wheel position (their defaults leave the numbers as they were; each acts as its
physics says), and a study can draw them."""

from __future__ import annotations

import textwrap

import numpy as np
import pytest

from bayesval.campaign import loads_study
from bayesval.campaign.runner import sample_values, simulate_batch
from bayesval.errors import ParameterError
from bayesval.manoeuvres import NinetyDegreeTurn
from bayesval.vehicles.params import G
from bayesval.vehicles.reference import ReferenceModel
from bayesval.vehicles.reference_params import ReferenceParams

TURN = NinetyDegreeTurn(t0=0.5, t1=1.5, t2=3.0, t3=4.0, duration=5.0)
P = np.array([0.0, 0.6])


@pytest.fixture(scope="module")
def model():
    return ReferenceModel()


@pytest.fixture(scope="module")
def base(model):
    return model.simulate({"payload_fraction": P}, TURN)


def test_the_defaults_change_no_number(model, base):
    p = ReferenceParams()
    run = model.simulate({"payload_fraction": P, "cornering_stiffness_scale": [1.0, 1.0],
                          "speed": [TURN.speed] * 2, "lc12": [p.lc12] * 2}, TURN)
    for name in ("yaw_rate1", "ay2", "articulation", "x_rear_axle", "y_rear_axle", "vx1", "roll2"):
        np.testing.assert_array_equal(run[name].values, base[name].values, err_msg=name)


def test_cornering_stiffness_scale_scales_every_axle_coefficient(model, base):
    run = model.simulate({"payload_fraction": P, "cornering_stiffness_scale": [1.1, 0.9]}, TURN)
    for axle in ("11", "12", "21", "22", "23"):
        ratio = run[f"ccy_{axle}"].values / base[f"ccy_{axle}"].values
        np.testing.assert_allclose(ratio, [1.1, 0.9], rtol=1e-12)
    # stiffer tyres: less slip, so less yaw-rate lag behind the steering in the ramp-in
    assert not np.array_equal(run["yaw_rate1"].values, base["yaw_rate1"].values)


def test_speed_is_the_controllers_target(model):
    speeds = np.array([25.0, 35.0]) / 3.6
    run = model.simulate({"payload_fraction": [0.3, 0.3], "speed": speeds}, TURN)
    vx0 = run["vx1"].values[:, 0]
    # equilibrium of the P controller: K m (v_ref - u) = f_r m g + 0.5 rho CdA u^2, solved here by Newton
    p = ReferenceParams()
    m = p.m1 + p.m2 + 0.3 * p.payload_max
    u = speeds.copy()
    for _ in range(30):
        drag = 0.5 * p.air_density * p.drag_area * u**2
        f = p.speed_gain * m * (speeds - u) - p.rolling_resistance * m * G - drag
        df = -p.speed_gain * m - p.air_density * p.drag_area * u
        u = u - f / df
    np.testing.assert_allclose(vx0, u, rtol=1e-9)


def test_fifth_wheel_position_moves_the_tractor_axle_loads_and_the_hitch(model, base):
    p = ReferenceParams()
    lc12 = np.array([1.9, 2.4])
    run = model.simulate({"payload_fraction": P, "lc12": lc12}, TURN)
    f5 = p.fifth_wheel_load(P)
    # lever rule on the tractor, written out: steer axle carries its share of m1 g and of the king-pin load
    f11 = (p.m1 * G * p.l12 + f5 * (p.l12 - lc12)) / (p.l11 + p.l12)
    np.testing.assert_allclose(run["fz_11"].values[:, 0], f11, rtol=1e-12)
    np.testing.assert_allclose(run["fz_11"].values[:, 0] + run["fz_12"].values[:, 0],
                               base["fz_11"].values[:, 0] + base["fz_12"].values[:, 0], rtol=1e-12)
    # straight running at t = 0: the rear axle lies lc12 + lc21 + l23 behind O1
    np.testing.assert_allclose(run["x_rear_axle"].values[:, 0], -(lc12 + p.lc21 + p.l23), atol=1e-12)


@pytest.mark.parametrize("name, value", [("lc12", 2.8), ("speed", 0.0), ("cornering_stiffness_scale", -1.0)])
def test_values_outside_the_admissible_range_are_refused(model, name, value):
    with pytest.raises(ParameterError) as err:
        model.simulate({"payload_fraction": [0.0], name: [value]}, TURN)
    assert err.value.field == f"{name}[0]"


def test_a_study_draws_them_and_lc12_goes_to_both_models():
    study = loads_study(textwrap.dedent("""\
        name = "several"
        seed = 3
        samples = 4
        [manoeuvre]
        name = "ninety-degree-turn"
        t0 = 0.5
        t1 = 1.5
        t2 = 3.0
        t3 = 4.0
        duration = 5.0
        [[test_cases]]
        name = "TC1"
        [uncertain.payload_fraction]
        distribution = "uniform"
        [uncertain.cornering_stiffness_scale]
        distribution = "uniform"
        loc = 0.85
        scale = 0.3
        [uncertain.speed]
        distribution = "uniform"
        loc = 6.94
        scale = 2.78
        [uncertain.lc12]
        distribution = "uniform"
        loc = 1.9
        scale = 0.5
        [metrics]
        peak_yaw_rate_tractor = { epsilon = 0.05 }
        peak_low_speed_offtracking = { epsilon = 0.1 }
        """))
    labels = np.arange(4)
    values = sample_values(study, labels)
    res = simulate_batch(study, values, labels).results
    assert np.isfinite(res["d"].values).all()
    np.testing.assert_array_equal(res["lc12"].values, values["lc12"])
    # the abstract model gets the same lc12: with the sample's value its off-tracking moves with it
    other = {**values, "lc12": np.full(4, 2.12)}
    res2 = simulate_batch(study, other, labels).results
    assert not np.allclose(res["x_A"].values, res2["x_A"].values)
